"""benchmarks/bench_env_stages.py on a 2-env CPU anymal_reach: every phase of the step timed, nothing lost or
counted twice, and the env left as it was."""

from __future__ import annotations

import math

import pytest
import torch
from conftest import load_benchmark, small_reach_cfg

from legged_badminton.envs import get_task


def test_the_phases_add_up_to_the_step_and_the_env_is_restored():
    bench = load_benchmark("bench_env_stages")
    env = get_task("anymal_reach").env_class(small_reach_cfg(num_envs=2), device="cpu")
    stepper = type(env).step_physics
    out = bench.bench_stages(env, steps=3, warmup=1)
    phases = out["phases"]
    assert list(phases) == [*bench.PHASES, "other"]
    assert all(phases[p]["device_ms"] > 0 for p in ("pre", "physics", "post", "after"))
    assert all(phases[p]["host_ms"] == phases[p]["device_ms"] for p in bench.PHASES)  # CPU: both are host time
    assert math.isclose(sum(r["share"] for r in phases.values()), 1.0, rel_tol=1e-6)
    assert math.isclose(sum(r["device_ms"] for r in phases.values()), out["step_ms"], rel_tol=1e-6)
    assert math.isclose(out["env_steps_per_s"], 2 * 1e3 / out["step_ms"], rel_tol=1e-9)
    # the wrappers are gone: the env steps through its own methods again
    assert env.step_physics.__func__ is stepper
    assert all(not getattr(env, a).__qualname__.endswith("timed") for a in bench.PHASE_ATTRS.values())

    rows = bench.top_kernels(env, steps=2, k=5)
    assert 0 < len(rows) <= 5 and all(r["ms_per_step"] > 0 for r in rows)
    assert {r["phase"] for r in rows} <= {*bench.PHASES, "other"} and rows[0]["phase"] != "other"
    assert [r["ms_per_step"] for r in rows] == sorted((r["ms_per_step"] for r in rows), reverse=True)
    # the task's own terms inside the phases (an eager env: the CPU's), each restored afterwards
    funcs = {n: t.func for n, t in env.reward_terms.items()}
    terms = bench.bench_terms(env, steps=2, warmup=1)
    names = [r["name"] for r in terms]
    assert "command/swing.update" in names and "refresh" in names and "reward/torques" in names
    assert any(n.startswith("obs/policy.") for n in names)
    assert [r["device_ms"] for r in terms] == sorted((r["device_ms"] for r in terms), reverse=True)
    by_name = {r["name"]: r for r in terms}
    assert by_name["refresh"]["calls_per_step"] >= 1 and by_name["reward/torques"]["calls_per_step"] == 1
    assert {n: t.func for n, t in env.reward_terms.items()} == funcs
    env.torch_compiled = True  # a compiled env is refused: timers inside its stages would break their graphs
    with pytest.raises(ValueError, match="torch_compile='never'"):
        bench.bench_terms(env, steps=1)
    env.torch_compiled = False
    env.step(torch.zeros(2, env.num_actions))
    env.close()


def test_the_cli_writes_its_json(tmp_path):
    """main() end to end (it once shadowed ``torch`` with a local import and failed only after the timing)."""
    import json

    bench = load_benchmark("bench_env_stages")
    out = tmp_path / "stages.json"
    bench.main(["--task", "anymal_reach", "--num_envs", "2", "--steps", "2", "--kernels", "0", "--device", "cpu",
                "--json", str(out)])
    data = json.loads(out.read_text())
    assert data["task"] == "anymal_reach" and data["compile_mode"] == "default" and data["cudagraph_skips"] == 0
    assert data["step_ms"] > 0 and not data["cuda_graphs"]
