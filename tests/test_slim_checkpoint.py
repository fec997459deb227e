"""Evaluation-only ("slim") checkpoints (rl/slim_checkpoint.py) on the task-free point-mass tasks (tests/pm_task.py):
smaller, no optimizer, the same actions and values as the full file, refused by a resume, one-line CLI errors."""

from __future__ import annotations

import contextlib
import io
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from pm_task import PMEnv, pm_env_cfg, pm_np3o_train_cfg, pm_ppo_train_cfg, register_tasks

from legged_badminton.rl import slim_checkpoint
from legged_badminton.utils import checkpoint
from legged_badminton.utils.checkpoint import CheckpointError, EvaluationOnlyCheckpointError, read_checkpoint

REPO = Path(__file__).resolve().parents[1]
TRAIN_CFGS = {"pm_np3o": pm_np3o_train_cfg, "pm_ppo": pm_ppo_train_cfg}


@pytest.fixture(scope="module")
def ckpts(tmp_path_factory) -> dict[str, tuple[Path, Path]]:
    """{task: (full model_0.pt of a one-iteration run, its slim copy in logs/pm/slim_<task>/)}."""
    from legged_badminton.train import main as train_main

    register_tasks()
    logs = tmp_path_factory.mktemp("logs")
    out = {}
    for task in TRAIN_CFGS:
        with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
            run = train_main(["--task", task, "--device", "cpu", "--max_iterations", "1", "--logs_root", str(logs),
                              "--run_name", task]).log_dir
        slim_dir = logs / "pm" / f"slim_{task}"
        slim_dir.mkdir()
        slim_checkpoint.write_slim(run / "model_0.pt", slim_dir / "model_0.pt")
        out[task] = (run / "model_0.pt", slim_dir / "model_0.pt")
    return out


def _runner(task: str, seed: int):
    from legged_badminton.rl.loading import build_runner

    torch.manual_seed(seed)  # different initial weights: equal outputs come from the loaded checkpoint
    with contextlib.redirect_stdout(io.StringIO()):
        return build_runner(PMEnv(pm_env_cfg()), task, TRAIN_CFGS[task](), "cpu")


def _observations():
    """A batch of varied observations: the point-mass env after a few random steps."""
    env = PMEnv(pm_env_cfg())
    gen = torch.Generator().manual_seed(7)
    for _ in range(5):
        obs, *_ = env.step(torch.randn(env.num_envs, env.num_actions, generator=gen))
    return obs


def _outputs(actor, critics, obs) -> list[torch.Tensor]:
    with torch.inference_mode():
        return [actor(obs)] + [c.eval()(obs) for c in critics]


@pytest.mark.parametrize("task", list(TRAIN_CFGS))
def test_slim_copy_drops_only_the_optimizer_and_is_marked(ckpts, task):
    full_path, slim_path = ckpts[task]
    assert slim_path.stat().st_size < 0.7 * full_path.stat().st_size
    full, slim = read_checkpoint(full_path), read_checkpoint(slim_path)
    assert set(full) - set(slim) == {"optimizer_state_dict"} and set(slim) == set(full) - {"optimizer_state_dict"}
    assert checkpoint.is_evaluation_only(slim) and not checkpoint.is_evaluation_only(full)
    infos = {k: v for k, v in slim["infos"].items() if k != "rng"}
    assert infos == {**{k: v for k, v in full["infos"].items() if k != "rng"}, "evaluation_only": True}
    assert torch.equal(slim["infos"]["rng"]["torch"], full["infos"]["rng"]["torch"])
    assert slim["iter"] == full["iter"] == 0
    for key in ("actor_state_dict", "critic_state_dict") + (("cost_critic_state_dict",) if task == "pm_np3o" else ()):
        assert "obs_normalizer._mean" in slim[key]
        assert all(torch.equal(full[key][k], slim[key][k]) for k in full[key]), key
    assert not list(slim_path.parent.glob(".tmp-*"))


@pytest.mark.parametrize("task", list(TRAIN_CFGS))
def test_slim_checkpoint_acts_and_values_like_the_full_one(ckpts, task):
    """Play/evaluate's runner path and the suite's loader: identical deterministic actions and critic values."""
    from legged_badminton.evaluation.policies import PolicySpec, load_policy

    full_path, slim_path = ckpts[task]
    obs = _observations()
    full, slim = _runner(task, seed=1), _runner(task, seed=2)
    fresh = _outputs(slim.get_inference_policy("cpu"), [slim.alg.critic], obs)
    full.load_checkpoint(full_path, read_checkpoint(full_path))  # as a resume loads it
    slim.load_checkpoint(slim_path, read_checkpoint(slim_path), training=False)
    critics = lambda r: [r.alg.critic] + ([r.alg.cost_critic] if task == "pm_np3o" else [])  # noqa: E731
    want = _outputs(full.get_inference_policy("cpu"), critics(full), obs)
    got = _outputs(slim.get_inference_policy("cpu"), critics(slim), obs)
    assert not torch.equal(fresh[0], want[0])  # the comparison is not between two untrained networks
    for a, b in zip(want, got):
        assert torch.equal(a, b)
    if task == "pm_np3o":
        assert torch.equal(slim.alg.kappa, full.alg.kappa) and slim.alg.num_updates == full.alg.num_updates == 1
    for path in (full_path, slim_path):
        actor, critic, _ = load_policy(PolicySpec("main", task, path), PMEnv(pm_env_cfg()), "cpu", seed=3)
        for a, b in zip(want[:2], _outputs(actor, [critic], obs)):
            assert torch.equal(a, b), path


def test_the_committed_policy_fallback_accepts_a_slim_checkpoint(ckpts, tmp_path, monkeypatch):
    """A fresh clone (no run under logs/) evaluating a slim committed policy: chosen, checked and loaded."""
    from legged_badminton.rl.loading import choose_checkpoint

    shipped = tmp_path / "policies" / "pm_np3o"
    shipped.mkdir(parents=True)
    (shipped / "model_0.pt").write_bytes(ckpts["pm_np3o"][1].read_bytes())
    monkeypatch.setattr(checkpoint, "committed_policies_root", lambda: tmp_path / "policies")
    path, ckpt = choose_checkpoint(tmp_path / "fresh_logs", "pm_np3o", pm_np3o_train_cfg(), lambda m: None)
    assert path == shipped / "model_0.pt" and checkpoint.is_evaluation_only(ckpt)
    _runner("pm_np3o", seed=0).load_checkpoint(path, ckpt, training=False)


def test_a_checkpoint_without_optimizer_and_without_the_mark_is_still_incomplete(ckpts, tmp_path):
    ckpt = read_checkpoint(ckpts["pm_ppo"][0])
    del ckpt["optimizer_state_dict"]
    torch.save(ckpt, tmp_path / "model_0.pt")
    with pytest.raises(CheckpointError, match=r"missing \['optimizer_state_dict'\]"):
        read_checkpoint(tmp_path / "model_0.pt")


def test_resuming_from_a_slim_checkpoint_is_a_typed_error(ckpts):
    _, slim_path = ckpts["pm_np3o"]
    message = f"{slim_path} is an evaluation-only checkpoint (no optimizer state): it cannot resume training"
    runner = _runner("pm_np3o", seed=0)
    with pytest.raises(EvaluationOnlyCheckpointError) as e:
        runner.load_checkpoint(slim_path, read_checkpoint(slim_path))
    assert str(e.value) == message
    with pytest.raises(EvaluationOnlyCheckpointError):
        runner.load(str(slim_path))  # rsl-rl's signature, optimizer included by default
    runner.load(str(slim_path), load_cfg={"actor": True, "critic": True, "cost_critic": True})  # no optimizer asked


def test_train_resume_from_a_slim_checkpoint_is_one_line_before_the_env(ckpts, monkeypatch, capsys):
    from legged_badminton.train import main as train_main
    from legged_badminton.utils.cli import run_cli

    _, slim_path = ckpts["pm_ppo"]
    logs = slim_path.parents[2]
    runs_before = sorted((logs / "pm").iterdir())
    monkeypatch.setattr(PMEnv, "__init__", lambda *a, **k: pytest.fail("the env was built"))
    code = run_cli(train_main, ["--task", "pm_ppo", "--device", "cpu", "--logs_root", str(logs), "--max_iterations",
                                "1", "--resume", "--load_run", slim_path.parent.name])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert err[-1] == (f"error: {slim_path} is an evaluation-only checkpoint (no optimizer state): "
                       f"it cannot resume training")
    assert sorted((logs / "pm").iterdir()) == runs_before  # no run directory left behind


def _bad_inputs(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    not_dict, no_actor = tmp_path / "list.pt", tmp_path / "no_actor.pt"
    torch.save([1, 2, 3], not_dict)
    torch.save({"critic_state_dict": {}, "optimizer_state_dict": {}, "iter": 0}, no_actor)
    return {"missing": (tmp_path / "nope.pt", "cannot read (No such file or directory)"),
            "not a dict": (not_dict, "not an rsl-rl checkpoint (a list, expected a dict)"),
            "no actor": (no_actor, "not an rsl-rl checkpoint, missing ['actor_state_dict']")}


def test_cli_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys):
    for what, (src, problem) in _bad_inputs(tmp_path).items():
        out = tmp_path / "out.pt"
        assert slim_checkpoint.cli([str(src), str(out)]) == 2, what
        err = capsys.readouterr().err.strip().splitlines()
        assert err == [f"error: {src}: {problem}"], what
        assert not out.exists() and not list(tmp_path.glob(".tmp-*")), what


def test_cli_refuses_to_overwrite_its_input_or_write_into_a_missing_folder(ckpts, tmp_path, capsys):
    src = tmp_path / "model_0.pt"
    src.write_bytes(ckpts["pm_ppo"][0].read_bytes())
    assert slim_checkpoint.cli([str(src), str(src)]) == 2
    assert "is IN" in capsys.readouterr().err and "optimizer_state_dict" in read_checkpoint(src)
    assert slim_checkpoint.cli([str(src), str(tmp_path / "missing" / "out.pt")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_an_interrupted_write_leaves_no_output(ckpts, tmp_path, monkeypatch):
    def half_write(obj, f):
        Path(f).write_bytes(b"PK\x03\x04 partial")
        raise KeyboardInterrupt

    monkeypatch.setattr(torch, "save", half_write)
    with pytest.raises(KeyboardInterrupt):
        slim_checkpoint.write_slim(ckpts["pm_ppo"][0], tmp_path / "out.pt")
    assert list(tmp_path.iterdir()) == []


def test_cli_module_prints_the_sizes(ckpts, tmp_path):
    src, out = ckpts["pm_np3o"][0], tmp_path / "slim.pt"
    res = subprocess.run([sys.executable, "-m", "legged_badminton.rl.slim_checkpoint", str(src), str(out)],
                         capture_output=True, text=True, timeout=120, cwd=REPO)
    assert res.returncode == 0, res.stderr
    before, after = src.stat().st_size / 1e6, out.stat().st_size / 1e6
    assert res.stdout.strip() == (f"{src}: {before:.2f} MB -> {out}: {after:.2f} MB "
                                  f"(evaluation-only, optimizer state dropped)")
    assert checkpoint.is_evaluation_only(read_checkpoint(out))
