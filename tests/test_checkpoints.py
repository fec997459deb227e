"""Atomic outputs, checkpoint validation and fall-back, and which run counts as the newest (no env is built)."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest
import torch

from legged_badminton.errors import ConfigError
from legged_badminton.utils.atomic import atomic_path, atomic_torch_save, check_output_dir, check_output_file
from legged_badminton.utils.checkpoint import (CheckpointError, CheckpointSpec, list_checkpoints, newest_run,
                                               read_checkpoint, resolve_run, select_checkpoint)

SPEC = CheckpointSpec(task="t", algorithm="legged_badminton.rl.ppo:PPO", actor_hidden_dims=(8, 4),
                      critic_hidden_dims=(8,), needs_cost_critic=False)


def _mlp_state(dims: list[int]) -> dict:
    """An rsl-rl MLPModel-like state dict with these layer widths (input first, output last)."""
    out = {"obs_normalizer._mean": torch.zeros(1, dims[0])}
    for i, (a, b) in enumerate(zip(dims[:-1], dims[1:])):
        out[f"mlp.{2 * i}.weight"] = torch.zeros(b, a)
        out[f"mlp.{2 * i}.bias"] = torch.zeros(b)
    return out


def _ckpt(it: int = 3, task: str | None = "t", actor=(5, 8, 4, 2), critic=(5, 8, 1), cost: bool = False) -> dict:
    d = {"actor_state_dict": _mlp_state(list(actor)), "critic_state_dict": _mlp_state(list(critic)),
         "optimizer_state_dict": {"state": {}, "param_groups": []}, "iter": it,
         "infos": {"task": task} if task else None}
    if cost:
        d["cost_critic_state_dict"] = _mlp_state([5, 8, 1])
    return d


def test_atomic_save_interrupted_mid_write_keeps_the_previous_file(tmp_path, monkeypatch):
    path = tmp_path / "model_0.pt"
    atomic_torch_save({"iter": 0}, path)
    before = path.read_bytes()

    def half_write(obj, f):  # writes part of a file, then Ctrl-C arrives
        Path(f).write_bytes(b"PK\x03\x04 partial")
        raise KeyboardInterrupt

    monkeypatch.setattr(torch, "save", half_write)
    with pytest.raises(KeyboardInterrupt):
        atomic_torch_save({"iter": 99}, path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model_0.pt"]  # no temporary file left behind


def test_atomic_path_renames_only_on_success_and_keeps_normal_permissions(tmp_path):
    target = tmp_path / "policy.onnx"
    with atomic_path(target) as tmp:
        assert tmp.parent == tmp_path and tmp.name.endswith(".policy.onnx") and not target.exists()
        tmp.write_text("x")
    assert target.read_text() == "x"
    umask = os.umask(0)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask


def test_output_checks_fail_before_work(tmp_path):
    with pytest.raises(ConfigError, match=r"--out .*m\.json: directory .*missing does not exist"):
        check_output_file(tmp_path / "missing" / "m.json", "--out")
    with pytest.raises(ConfigError, match="is a directory"):
        check_output_file(tmp_path, "--out")
    with pytest.raises(ConfigError, match=r"expected a '\.png' file name"):
        check_output_file(tmp_path / "a.jpg", "--plot", suffix=".png")
    (tmp_path / "f").write_text("")
    with pytest.raises(ConfigError, match="not a directory"):
        check_output_dir(tmp_path / "f" / "sub", "--logs_root", create_ok=True)
    assert check_output_dir(tmp_path / "new" / "deeper", "--logs_root", create_ok=True)
    assert not (tmp_path / "new").exists()  # checked, not created
    if os.geteuid() != 0:  # root writes anywhere; the read-only case is then covered by a read-only mount only
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        with pytest.raises(ConfigError, match="not writable"):
            check_output_file(ro / "x.json", "--out")


@pytest.mark.parametrize("content, message", [
    (b"", "empty file"),
    (b"not a zip at all", "not a readable checkpoint"),
    (None, "not a readable checkpoint"),  # truncated: the first half of a real checkpoint
])
def test_unreadable_checkpoints_are_one_line_errors(tmp_path, content, message):
    path = tmp_path / "model_1.pt"
    if content is None:
        torch.save(_ckpt(), path)
        data = path.read_bytes()
        path.write_bytes(data[: len(data) // 2])
    else:
        path.write_bytes(content)
    with pytest.raises(CheckpointError, match=message) as e:
        read_checkpoint(path, SPEC)
    assert "\n" not in str(e.value) and str(path) in str(e.value)


def test_checkpoints_of_another_task_algorithm_or_size_are_rejected(tmp_path):
    cases = [
        (_ckpt(task="other"), "a checkpoint of task 'other', not of 't'"),
        (_ckpt(cost=True), "has a cost critic"),
        (_ckpt(actor=(5, 16, 4, 2)), r"actor hidden layers \[16, 4\], this config has \[8, 4\]"),
        ({"iter": 1}, "not an rsl-rl checkpoint, missing"),
        (torch.zeros(3), "not an rsl-rl checkpoint"),
        ({**_ckpt(), "iter": -2}, "'iter' expected an integer >= 0"),
    ]
    for i, (obj, message) in enumerate(cases):
        path = tmp_path / f"model_{i}.pt"
        torch.save(obj, path)
        with pytest.raises(CheckpointError, match=message):
            read_checkpoint(path, SPEC)
    torch.save(_ckpt(task=None), tmp_path / "old.pt")  # no infos (older checkpoints): shape checks only
    assert read_checkpoint(tmp_path / "old.pt", SPEC)["iter"] == 3


def test_corrupt_newest_checkpoint_falls_back_to_the_previous_good_one(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    torch.save(_ckpt(it=50), run / "model_50.pt")
    torch.save(_ckpt(it=100), run / "model_100.pt")
    (run / "model_150.pt").write_bytes((run / "model_100.pt").read_bytes()[:1000])  # truncated
    torch.save(_ckpt(it=200, task="other"), run / "model_200.pt")
    notes = []
    path, ckpt = select_checkpoint(run, -1, SPEC, note=notes.append)
    assert path.name == "model_100.pt" and ckpt["iter"] == 100
    assert len(notes) == 3 and "model_200.pt" in notes[0] and "model_150.pt" in notes[1]
    assert notes[2] == "falling back to model_100.pt"
    # an explicit number is taken as asked: no silent fall-back
    with pytest.raises(CheckpointError, match="model_150.pt: not a readable checkpoint"):
        select_checkpoint(run, 150, SPEC)
    with pytest.raises(ConfigError, match=r"model_7.pt not in .*have \[50, 100, 150, 200\]"):
        select_checkpoint(run, 7, SPEC)
    for p in run.glob("model_*.pt"):
        p.write_bytes(b"")
    with pytest.raises(CheckpointError, match=r"no usable checkpoint in .* \(4 tried"):
        select_checkpoint(run, -1, SPEC, note=lambda m: None)


def test_newest_run_is_the_one_with_the_newest_checkpoint_not_the_newest_directory(tmp_path):
    exp = tmp_path / "exp"
    old, new = exp / "2026-01-01_00-00-00", exp / "2026-01-02_00-00-00"
    for run, age in ((old, 2000), (new, 1000)):
        run.mkdir(parents=True)
        torch.save(_ckpt(), run / "model_0.pt")
        t = time.time() - age
        os.utime(run / "model_0.pt", (t, t))
    (exp / "2026-01-03_no_checkpoint").mkdir()  # a run that never saved
    assert newest_run(exp) == new
    # playing the old run writes into its directory (export, recording): it does not become the newest
    (old / "exported").mkdir()
    (old / "play.rrd").write_bytes(b"x")
    assert newest_run(exp) == new
    # temporary files of an unfinished save are not checkpoints
    (new / ".tmp-abc.model_5.pt").write_bytes(b"x")
    assert sorted(list_checkpoints(new)) == [0]


def test_missing_runs_name_the_experiment_not_load_run(tmp_path):
    with pytest.raises(ConfigError, match=r"no runs of experiment 'exp' under .*: train one first "
                                          r"\(python legged_badminton/train.py --task t\)"):
        resolve_run(tmp_path, "exp", None, "t")
    (tmp_path / "exp" / "r1").mkdir(parents=True)
    with pytest.raises(ConfigError, match="no run with a checkpoint of experiment 'exp'"):
        resolve_run(tmp_path, "exp", "-1", "t")
    with pytest.raises(ConfigError, match=r"--load_run: run 'nope' not found under .* \(runs there: r1\)"):
        resolve_run(tmp_path, "exp", "nope", "t")
