"""Training stopped by signals, exact resume and checkpoint fall-back, on the task-free point-mass task (tests/
pm_task.py): train.py's real code path in a second, no Newton env.

The signals are sent by the process to itself from an optimizer-step hook, in the middle of an update (the 13th of 20
mini-batches of iteration 1), where the old interrupt handler overwrote model_0.pt with a half-updated state.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from pm_task import (EPOCHS, MINI_BATCHES, PMEnv, algorithm_state, install_signal_plan, pm_env_cfg,
                     pm_np3o_train_cfg, pm_ppo_train_cfg, register_tasks)

from legged_badminton.rl.runner import Runner
from legged_badminton.utils.checkpoint import read_checkpoint

REPO = Path(__file__).resolve().parents[1]
STEPS_PER_UPDATE = EPOCHS * MINI_BATCHES  # 20 optimizer steps per iteration
ROLLOUT = 8 * 24  # envs x steps per env (CPU defaults)


@pytest.fixture(autouse=True)
def _tasks():
    register_tasks()


def _train(logs: Path, *args: str, signals: str = "", task: str = "pm_np3o"):
    """train.py's CLI in this process: (exit code, stderr lines, TrainResult or None)."""
    import contextlib
    import io

    from legged_badminton.train import main
    from legged_badminton.utils.cli import run_cli

    box = {}

    def keep(argv):
        box["result"] = main(argv)
        return box["result"]

    hook = install_signal_plan(signals)
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err):
            code = run_cli(keep, ["--task", task, "--device", "cpu", "--logs_root", str(logs), *args])
    finally:
        hook.remove()
    return code, err.getvalue().strip().splitlines(), box.get("result")


def _only_run(logs: Path) -> Path:
    runs = [d for d in (logs / "pm").iterdir() if d.is_dir()]
    assert len(runs) == 1, runs
    return runs[0]


def _consistent(ckpt: dict, iteration: int) -> None:
    """A checkpoint of iteration N holds the state after N + 1 complete updates, in every part."""
    updates = iteration + 1
    assert ckpt["iter"] == iteration
    steps = {float(s["step"]) for s in ckpt["optimizer_state_dict"]["state"].values()}
    assert steps == {float(updates * STEPS_PER_UPDATE)}  # Adam moments of whole updates only
    assert int(ckpt["actor_state_dict"]["obs_normalizer.count"]) == updates * ROLLOUT
    state = ckpt["np3o_state"]
    assert state["num_updates"] == updates
    cfg = pm_np3o_train_cfg()
    assert state["entropy_coef"] == pytest.approx(cfg.algorithm.entropy_coef * cfg.entropy_coef_decay ** updates)


def test_sigint_during_an_update_finishes_the_iteration_and_saves_it_beside_the_previous(tmp_path):
    code, err, result = _train(tmp_path, "--max_iterations", "5", signals=f"{STEPS_PER_UPDATE + 13}:SIGINT")
    assert code == 130
    run = _only_run(tmp_path)
    assert sorted(p.name for p in run.glob("model_*.pt")) == ["model_0.pt", "model_1.pt"]
    _consistent(read_checkpoint(run / "model_0.pt"), 0)  # untouched
    _consistent(read_checkpoint(run / "model_1.pt"), 1)  # the interrupted iteration, complete
    assert any("stopped by SIGINT after iteration 1" in line for line in err)
    assert not list(run.glob(".tmp-*"))


def test_second_sigint_stops_at_once_and_leaves_the_previous_checkpoint(tmp_path):
    code, err, _ = _train(tmp_path, "--max_iterations", "5",
                          signals=f"{STEPS_PER_UPDATE + 13}:SIGINT,{STEPS_PER_UPDATE + 15}:SIGINT")
    assert code == 130
    run = _only_run(tmp_path)
    assert sorted(p.name for p in run.glob("model_*.pt")) == ["model_0.pt"]
    _consistent(read_checkpoint(run / "model_0.pt"), 0)
    assert not list(run.glob(".tmp-*"))
    assert "stopped at once (second signal)" in err[-1] and err[-1].endswith("model_0.pt")


def test_sigterm_during_an_update_saves_like_sigint(tmp_path):
    code, err, _ = _train(tmp_path, "--max_iterations", "5", signals=f"{2 * STEPS_PER_UPDATE + 7}:SIGTERM")
    assert code == 143
    run = _only_run(tmp_path)
    assert sorted(p.name for p in run.glob("model_*.pt")) == ["model_0.pt", "model_2.pt"]
    _consistent(read_checkpoint(run / "model_2.pt"), 2)
    assert any("stopped by SIGTERM after iteration 2" in line for line in err)


def test_wall_clock_budget_saves_the_iteration_under_way_and_exits_0(tmp_path):
    """--max_wall_s counts from the start of train.py: a budget spent before the first iteration still runs and
    saves that one iteration, with no signal involved."""
    code, err, result = _train(tmp_path, "--max_iterations", "5", "--max_wall_s", "0.001")
    assert code == 0 and result.stopped_by == "max_wall_s"
    run = _only_run(tmp_path)
    assert sorted(p.name for p in run.glob("model_*.pt")) == ["model_0.pt"]
    _consistent(read_checkpoint(run / "model_0.pt"), 0)
    assert any("stopped by max_wall_s after iteration 0" in line for line in err)


def test_wall_clock_budget_timer_requests_a_stop():
    from legged_badminton.rl.stop import GracefulStop

    with GracefulStop(budget_s=0.05) as stop:
        assert not stop.requested
        deadline = time.time() + 10
        while not stop.requested and time.time() < deadline:
            time.sleep(0.01)
    assert stop.name == "max_wall_s"
    with GracefulStop(budget_s=30.0) as stop:  # leaving the context cancels the timer: no late stop
        pass
    assert stop._timer is None and not stop.requested


def test_sigterm_from_outside_the_process(tmp_path):
    """A plain `kill` / `timeout` on a real process: exit 143, every checkpoint complete, the last iteration saved."""
    proc = subprocess.Popen([sys.executable, str(REPO / "tests" / "pm_task.py"), "--task", "pm_np3o", "--device",
                             "cpu", "--max_iterations", "100000", "--logs_root", str(tmp_path)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 240
        while not list(tmp_path.glob("pm/*/model_0.pt")):
            assert proc.poll() is None and time.time() < deadline, "training did not start"
            time.sleep(0.2)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143, err
    run = _only_run(tmp_path)
    assert not list(run.glob(".tmp-*"))
    ckpts = sorted(int(p.stem.split("_")[1]) for p in run.glob("model_*.pt"))
    for n in ckpts:
        _consistent(read_checkpoint(run / f"model_{n}.pt"), n)
    assert f"stopped by SIGTERM after iteration {ckpts[-1]}: saved" in err


@pytest.mark.parametrize("make_cfg", [pm_np3o_train_cfg, pm_ppo_train_cfg], ids=["np3o", "ppo"])
def test_resume_continues_exactly_where_the_run_stopped(tmp_path, make_cfg):
    """4 iterations in one go == 2 iterations, a new runner that loads model_1.pt, 2 more iterations: weights,
    normalizers, Adam state, learning rate, entropy coefficient and (N-P3O) kappa, cost critic and cost statistics
    bit-identical. The env object is kept, standing in for an env that continues (a restarted env starts afresh)."""
    cfg = make_cfg()
    torch.manual_seed(0)
    full = Runner(PMEnv(pm_env_cfg()), cfg.to_rsl_rl(), str(tmp_path / "full"), "cpu")
    full.learn(4)
    torch.manual_seed(0)
    env = PMEnv(pm_env_cfg())
    first = Runner(env, cfg.to_rsl_rl(), str(tmp_path / "first"), "cpu")
    first.learn(2)
    torch.manual_seed(123)  # other initial weights and random stream: all that matters must come from the file
    resumed = Runner(env, cfg.to_rsl_rl(), str(tmp_path / "second"), "cpu")
    resumed.load(str(tmp_path / "first" / "model_1.pt"))
    assert resumed.next_iteration == 2
    resumed.learn(2)
    assert sorted(p.name for p in (tmp_path / "second").glob("model_*.pt")) == ["model_3.pt"]
    a, b = algorithm_state(full.alg), algorithm_state(resumed.alg)
    assert a.keys() == b.keys()
    for key in a:
        if isinstance(a[key], dict):
            torch.testing.assert_close(a[key], b[key], rtol=0, atol=0, msg=key)
        elif isinstance(a[key], torch.Tensor):
            assert torch.equal(a[key], b[key]), key
        else:
            assert a[key] == b[key], key
    assert read_checkpoint(tmp_path / "second" / "model_3.pt")["iter"] == 3


def test_cli_resume_continues_at_n_plus_1_and_falls_back_past_a_corrupt_checkpoint(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    code, _, first = _train(tmp_path, "--max_iterations", "3")
    assert code == 0
    run = first.log_dir
    assert sorted(p.name for p in run.glob("model_*.pt")) == ["model_0.pt", "model_2.pt"]
    code, err, second = _train(tmp_path, "--max_iterations", "1", "--resume")
    assert code == 0 and second.log_dir != run
    assert sorted(p.name for p in second.log_dir.glob("model_*.pt")) == ["model_3.pt"]
    assert any("continuing at iteration 3" in line for line in err)
    events = EventAccumulator(str(second.log_dir))
    events.Reload()
    assert [e.step for e in events.Scalars("Loss/learning_rate")] == [3]  # no TensorBoard step collides with run 1
    assert read_checkpoint(second.log_dir / "model_3.pt")["infos"]["env_steps"] == 4 * ROLLOUT
    # the newest run's only checkpoint is truncated: resume takes the newest good one (of that run), with a note
    data = (second.log_dir / "model_3.pt").read_bytes()
    (second.log_dir / "model_3.pt").write_bytes(data[: len(data) // 3])
    code, err, third = _train(tmp_path, "--max_iterations", "1", "--resume", "--load_run", run.name)
    assert code == 0 and sorted(p.name for p in third.log_dir.glob("model_*.pt")) == ["model_3.pt"]
    code, err, _ = _train(tmp_path, "--max_iterations", "1", "--resume", "--load_run", second.log_dir.name)
    assert code == 2 and err[-1].startswith("error: --resume: no usable checkpoint in")


def test_resume_rejects_another_tasks_checkpoint_before_building_the_env(tmp_path, monkeypatch):
    code, _, ppo = _train(tmp_path, "--max_iterations", "1", task="pm_ppo")  # same experiment "pm"
    assert code == 0
    built = []
    monkeypatch.setattr(PMEnv, "__init__", lambda self, *a, **k: built.append(1) or (_ for _ in ()).throw(AssertionError))
    code, err, _ = _train(tmp_path, "--max_iterations", "1", "--resume", task="pm_np3o")
    assert code == 2 and not built
    assert "a checkpoint of task 'pm_ppo', not of 'pm_np3o'" in err[-2] and "no usable checkpoint" in err[-1]
    assert len(list((tmp_path / "pm").iterdir())) == 1  # nothing new was left behind
