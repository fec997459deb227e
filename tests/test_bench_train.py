"""benchmarks/bench_train.py for one iteration on the CPU (the task-free point-mass N-P3O task stands in for the
robot tasks; `python benchmarks/bench_train.py --task anymal_reach --device cpu --num_envs 4 --iterations 1` runs
the same code on the robot)."""

from __future__ import annotations

import json

from conftest import load_benchmark
from pm_task import register_tasks


def test_bench_train_reports_end_to_end_rate_and_phase_split(tmp_path, capsys):
    register_tasks()
    bench = load_benchmark("bench_train")
    out = tmp_path / "bench.json"
    result = bench.main(["--task", "pm_np3o", "--device", "cpu", "--num-envs", "8", "--iterations", "1",
                         "--warmup", "0", "--json", str(out)])
    assert json.loads(out.read_text()) == result
    assert result["num_envs"] == 8 and result["iterations"] == 1 and result["algorithm"].endswith(":NP3O")
    assert result["end_to_end"]["env_steps_per_s"] > 0 and result["split"]["env_steps_per_s"] > 0
    phases = result["split"]["ms_per_iteration"]
    assert set(phases) == {*bench.PHASES, "other"} and all(v >= 0 for v in phases.values())
    assert phases["env_step"] > 0 and phases["update"] > 0
    assert abs(sum(result["split"]["fraction"].values()) - 1.0) < 1e-3
    assert "| update |" in capsys.readouterr().out
