"""End to end on the CPU: 2 training iterations, then play (export JIT + ONNX, rerun recording), evaluate, resume."""

import json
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
    result = train_main(["--task", "anymal_reach", "--device", "cpu", "--num_envs", "4", "--max_iterations", "2",
                         "--logs_root", str(logs), "--run_name", "smoke"])
    return logs, result.log_dir


def test_training_writes_checkpoints_and_tensorboard(trained):
    logs, run = trained
    assert run.parent == logs / "anymal_reach" and run.name.endswith("_smoke")
    assert (run / "model_1.pt").exists()
    assert list(run.glob("events.out.tfevents.*"))
    ckpt = torch.load(run / "model_1.pt", weights_only=True)
    assert ckpt["iter"] == 1 and "actor_state_dict" in ckpt
    assert ckpt["infos"]["task"] == "anymal_reach" and ckpt["infos"]["algorithm"] == "legged_badminton.rl.ppo:PPO"


def test_run_directory_explains_itself(trained):
    """Resolved configs (term functions by name), the manifest and the project's git state beside the checkpoints."""
    import yaml

    _, run = trained
    env = yaml.safe_load((run / "params" / "env.yaml").read_text())
    assert env["num_envs"] == 4 and env["rewards"]["torques"]["func"] == "legged_badminton.envs.base.mdp:torques_l2"
    train = yaml.safe_load((run / "params" / "train.yaml").read_text())
    assert train["max_iterations"] == 2 and train["algorithm"]["class_name"] == "legged_badminton.rl.ppo:PPO"
    assert yaml.safe_load((run / "params" / "rsl_rl.yaml").read_text())["check_for_nan"] is False
    info = yaml.safe_load((run / "run.yaml").read_text())
    assert info["task"] == "anymal_reach" and info["seed"] == 1 and info["versions"]["rsl_rl"] == "5.5.1"
    diffs = list((run / "git").glob("*.diff"))
    assert len(diffs) == 1 and diffs[0].read_text().startswith("--- git commit ---")
    assert info["git"]["commit"] in diffs[0].read_text()


def test_resume_continues_at_the_next_iteration(trained):
    from legged_badminton.train import main as train_main

    logs, run = trained
    before = torch.load(run / "model_1.pt", weights_only=True)
    new = train_main(["--task", "anymal_reach", "--device", "cpu", "--num_envs", "4", "--max_iterations", "1",
                      "--logs_root", str(logs), "--resume", "--load_run", run.name])
    # model_1.pt holds iteration 1: the resumed run's first iteration is 2 (rsl-rl's own runner repeats 1)
    assert sorted(p.name for p in new.log_dir.glob("model_*.pt")) == ["model_2.pt"]
    after = torch.load(new.log_dir / "model_2.pt", weights_only=True)
    assert after["iter"] == 2
    assert after["infos"]["env_steps"] == before["infos"]["env_steps"] + 4 * 24
    assert [g["lr"] for g in new.runner.alg.optimizer.param_groups] == [new.runner.alg.learning_rate]
    step = {float(s["step"]) for s in after["optimizer_state_dict"]["state"].values()}
    assert step == {3 * 5 * 4.0}  # Adam continued: 3 updates of 5 epochs x 4 mini-batches
    assert yaml_load(new.log_dir / "run.yaml")["resumed_from"] == str(run / "model_1.pt")


def test_play_exports_and_records(trained):
    from legged_badminton.play import main as play_main

    logs, run = trained
    out = play_main(["--task", "anymal_reach", "--device", "cpu", "--num_envs", "2", "--steps", "5",
                     "--logs_root", str(logs), "--load_run", run.name, "--checkpoint", "1"])
    onnx_path = out["export_dir"] / "policy.onnx"
    onnx.checker.check_model(onnx.load(str(onnx_path)))
    # one self-contained file each, nothing half-written beside them
    assert sorted(p.name for p in out["export_dir"].iterdir()) == ["policy.json", "policy.onnx", "policy.pt"]
    assert not list(run.glob(".tmp-*"))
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


def test_a_fresh_clone_plays_evaluates_and_resumes_the_committed_policy(trained, tmp_path, monkeypatch):
    """With no run under logs/, play, evaluate and train --resume use the policy committed under
    resources/policies/<task>/; their outputs go under logs/, and the committed folder is left as it was."""
    from legged_badminton.evaluate import main as evaluate_main
    from legged_badminton.play import main as play_main
    from legged_badminton.train import main as train_main
    from legged_badminton.utils import checkpoint

    _, run = trained
    policies = tmp_path / "policies"
    shipped = policies / "anymal_reach"
    shipped.mkdir(parents=True)
    shutil.copy(run / "model_1.pt", shipped / "model_1.pt")
    (shipped / "README.md").write_text("committed for the test\n")
    monkeypatch.setattr(checkpoint, "committed_policies_root", lambda: policies)
    before = sorted(p.name for p in shipped.iterdir())
    logs = tmp_path / "fresh_logs"  # a fresh clone: nothing trained
    common = ["--task", "anymal_reach", "--device", "cpu", "--num_envs", "2", "--logs_root", str(logs)]

    out = play_main(common + ["--steps", "3"])  # with the recording: its folder under logs/ does not exist yet
    assert out["checkpoint"] == shipped / "model_1.pt"
    assert out["rrd"] == logs / "anymal_reach" / "committed_policy" / "play.rrd" and out["rrd"].stat().st_size > 0
    assert out["export_dir"] == logs / "anymal_reach" / "committed_policy" / "exported"
    assert (out["export_dir"] / "policy.onnx").is_file()
    metrics = evaluate_main(common + ["--steps", "3"])
    assert metrics["checkpoint"] == str(shipped / "model_1.pt") and metrics["steps"] == 3
    resumed = train_main(common + ["--max_iterations", "1", "--resume"])
    assert resumed.log_dir.parent == logs / "anymal_reach"
    assert torch.load(resumed.log_dir / "model_2.pt", weights_only=True)["iter"] == 2
    assert sorted(p.name for p in shipped.iterdir()) == before


def test_evaluate_untrained_needs_no_run_and_refuses_a_checkpoint(tmp_path, capsys):
    """The untrained baseline a trained policy is compared with: no run needed, and no checkpoint accepted."""
    from legged_badminton.evaluate import cli as evaluate_cli
    from legged_badminton.evaluate import main as evaluate_main

    common = ["--task", "anymal_reach", "--device", "cpu", "--num_envs", "2", "--steps", "3",
              "--logs_root", str(tmp_path / "empty"), "--untrained", "--seed", "5"]
    first = evaluate_main(common)
    assert first["checkpoint"] == "untrained" and first["seed"] == 5 and first["steps"] == 3
    assert evaluate_cli(common + ["--load_run", "x"]) == 2
    assert "--untrained evaluates no checkpoint" in capsys.readouterr().err


def yaml_load(path):
    import yaml

    return yaml.safe_load(Path(path).read_text())


def test_evaluate_prints_only_json_with_null_for_undefined_metrics(trained, tmp_path, capsys):
    from legged_badminton.evaluate import cli as evaluate_cli

    logs, run = trained
    out = tmp_path / "metrics.json"
    code = evaluate_cli(["--task", "anymal_reach", "--device", "cpu", "--num-envs", "2", "--steps", "3",
                         "--logs-root", str(logs), "--load_run", run.name, "--checkpoint", "1", "--out", str(out)])
    res = capsys.readouterr()
    assert code == 0, res.err
    metrics = json.loads(res.out)  # stdout is the JSON and nothing else (model printouts went to stderr)
    assert metrics["steps"] == 3 and metrics["swings"] == 0 and metrics["success_rate"] is None
    assert json.loads(out.read_text()) == metrics
    # evaluated in the play config unless asked otherwise
    assert metrics["training_randomization"] == {"noise": False, "domain_rand": False, "pushes": False}
    assert "Actor Model" in res.err and " load on device " not in res.err + res.out  # Warp's module lines are quiet


def test_cli_unknown_task_is_one_line_exit_2():
    res = subprocess.run([sys.executable, str(REPO / "legged_badminton" / "train.py"), "--task", "nope",
                          "--device", "cpu"], capture_output=True, text=True, timeout=300)
    assert res.returncode == 2
    assert res.stderr.strip().splitlines() == [
        res.stderr.strip().splitlines()[-1]] and "unknown task 'nope'; registered tasks: " in res.stderr and "anymal_reach" in res.stderr
