"""End to end on the CPU: 2 training iterations, then play (export JIT + ONNX, rerun recording)."""

import shutil
import subprocess
import sys
from pathlib import Path

import onnx
import pytest
import torch

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    from legged_badminton.train import main as train_main

    logs = tmp_path_factory.mktemp("logs")
    log_dir = train_main(["--task", "anymal_reach", "--device", "cpu", "--num_envs", "4", "--max_iterations", "2",
                          "--headless", "--logs_root", str(logs), "--run_name", "smoke"])
    return logs, Path(log_dir)


def test_training_writes_checkpoints_and_tensorboard(trained):
    logs, run = trained
    assert run.parent == logs / "anymal_reach" and run.name.endswith("_smoke")
    assert (run / "model_1.pt").exists()
    assert list(run.glob("events.out.tfevents.*"))
    ckpt = torch.load(run / "model_1.pt", weights_only=False)
    assert ckpt["iter"] == 1 and "actor_state_dict" in ckpt


def test_resume_continues_from_newest_run(trained):
    from legged_badminton.train import main as train_main

    logs, run = trained
    new = train_main(["--task", "anymal_reach", "--device", "cpu", "--num_envs", "4", "--max_iterations", "1",
                      "--headless", "--logs_root", str(logs), "--resume"])
    # a fresh 1-iteration run would write model_0.pt; resuming continues rsl-rl's iteration counter instead
    assert not (Path(new) / "model_0.pt").exists()
    ckpt = torch.load(Path(new) / "model_1.pt", weights_only=False)
    assert ckpt["iter"] == 1


def test_play_exports_and_records(trained):
    from legged_badminton.play import main as play_main

    logs, run = trained
    out = play_main(["--task", "anymal_reach", "--device", "cpu", "--num_envs", "2", "--steps", "5",
                     "--logs_root", str(logs), "--load_run", run.name, "--headless"])
    onnx_path = out["export_dir"] / "policy.onnx"
    onnx.checker.check_model(onnx.load(str(onnx_path)))
    jit = torch.jit.load(str(out["export_dir"] / "policy.pt"))
    assert jit(torch.zeros(1, 67)).shape == (1, 18)
    rrd = out["rrd"]
    assert rrd.stat().st_size > 0
    rerun = shutil.which("rerun") or str(Path(sys.executable).parent / "rerun")
    res = subprocess.run([rerun, "rrd", "verify", str(rrd)], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    dump = subprocess.run([rerun, "rrd", "print", str(rrd)], capture_output=True, text=True, timeout=120).stdout
    # the robot's geometry from Newton's viewer, the swing command's own visuals (docs/playback.md)
    assert "/model/shapes/" in dump and "env_0/swing/true/interception" in dump and "env_0/swing/racket" in dump


def test_cli_unknown_task_is_one_line_exit_2():
    res = subprocess.run([sys.executable, str(REPO / "legged_badminton" / "train.py"), "--task", "nope",
                          "--device", "cpu"], capture_output=True, text=True, timeout=300)
    assert res.returncode == 2
    assert res.stderr.strip().splitlines() == [
        res.stderr.strip().splitlines()[-1]] and "unknown task 'nope'; registered tasks: " in res.stderr and "anymal_reach" in res.stderr
