"""train.py under torchrun with 2 gloo ranks on the CPU (tests/pm_task.py's point-mass N-P3O task): a resume loads
the checkpoint on every rank, parameters and kappa stay identical on both ranks although their data differ, and rank
0 alone writes the run directory."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

import torch

REPO = Path(__file__).resolve().parents[1]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _same(a, b, path="") -> None:
    if isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for k in a:
            _same(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _same(x, y, f"{path}[{i}]")
    elif isinstance(a, torch.Tensor):
        assert torch.equal(a, b), path
    else:
        assert a == b, path


def test_two_gloo_ranks_train_identically_and_only_rank_0_writes(tmp_path):
    from pm_task import register_tasks

    from legged_badminton.train import main

    register_tasks()
    logs, dump = tmp_path / "logs", tmp_path / "dump"
    dump.mkdir()
    first = main(["--task", "pm_np3o", "--device", "cpu", "--max_iterations", "1", "--logs_root", str(logs)])
    # one torchrun launch that resumes the single-process run's model_0.pt on both ranks and trains 2 iterations
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node=2", f"--master_port={_free_port()}",
           str(REPO / "tests" / "pm_task.py"), "--task", "pm_np3o", "--device", "cpu", "--distributed",
           "--logs_root", str(logs), "--max_iterations", "2", "--resume"]
    env = {**os.environ, "PM_DUMP": str(dump), "OMP_NUM_THREADS": "1"}
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=tmp_path, env=env)
    assert res.returncode == 0, res.stderr[-3000:]
    r0, r1 = (torch.load(dump / f"rank{r}.pt", weights_only=False) for r in (0, 1))
    # per-rank seeds: the envs (and so the rollouts) differ between the ranks ...
    assert (r0["seed"], r1["seed"]) == (0, 1) and not torch.equal(r0["pos"], r1["pos"])
    # ... but gradients, normalizers and the cost statistics are pooled: every parameter, the optimizer state, the
    # learning rate, kappa and the constraint's violation term stay identical after the updates
    _same(r0["state"], r1["state"])
    assert r0["state"]["num_updates"] == 3  # 1 update loaded from the checkpoint (on both ranks) + 2
    assert r0["next_iteration"] == r1["next_iteration"] == 3
    assert not torch.equal(r0["state"]["kappa"], torch.tensor([0.5]))  # the adaptive kappa did move
    # rank 0 alone wrote: one new run directory, none from rank 1
    assert r1["log_dir"] is None
    assert sorted(d.name for d in (logs / "pm").iterdir()) == sorted([first.log_dir.name, r0["log_dir"].name])
    assert sorted(p.name for p in r0["log_dir"].glob("model_*.pt")) == ["model_2.pt"]
    assert res.stderr.count("[train] task=") == 1 and "ranks=2" in res.stderr  # rank 0 reports, rank 1 is quiet
    assert "continuing at iteration 1" in res.stderr
