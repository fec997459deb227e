"""train.py under torchrun with 2 gloo ranks on the CPU (tests/pm_task.py's point-mass N-P3O task): identical
parameters and kappa on both ranks although their data differ, rank 0 alone writes the run directory, and a resume
loads the checkpoint on every rank."""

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
    logs, dump = tmp_path / "logs", tmp_path / "dump"
    dump.mkdir()
    common = ["--task", "pm_np3o", "--device", "cpu", "--distributed", "--logs_root", str(logs)]
    env = {**os.environ, "PM_DUMP": str(dump), "OMP_NUM_THREADS": "1"}
    stderr = ""
    for i, extra in enumerate((["--max_iterations", "2"], ["--max_iterations", "1", "--resume"])):
        # one torchrun launch per run, as a user would (train, then resume)
        cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node=2", f"--master_port={_free_port()}",
               str(REPO / "tests" / "pm_task.py"), *common, *extra]
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=tmp_path,
                             env={**env, "PM_RUN_INDEX": str(i)})
        assert res.returncode == 0, res.stderr[-3000:]
        stderr += res.stderr
    r0, r1 = ({i: torch.load(dump / f"rank{r}_{i}.pt", weights_only=False) for i in (0, 1)} for r in (0, 1))
    # per-rank seeds: the envs (and so the rollouts) differ between the ranks ...
    assert (r0[0]["seed"], r1[0]["seed"]) == (0, 1) and not torch.equal(r0[0]["pos"], r1[0]["pos"])
    # ... but gradients, normalizers and the cost statistics are pooled: every parameter, the optimizer state,
    # the learning rate, kappa and the constraint's violation term stay identical after the updates
    for i in (0, 1):
        _same(r0[i]["state"], r1[i]["state"])
    assert r0[0]["state"]["num_updates"] == 2 and r0[1]["state"]["num_updates"] == 3
    assert not torch.equal(r0[0]["state"]["kappa"], torch.tensor([0.5]))  # the adaptive kappa did move
    # rank 0 alone wrote: one run directory per launch of main, none from rank 1
    assert r1[0]["log_dir"] is None and r1[1]["log_dir"] is None
    runs = sorted(d.name for d in (logs / "pm").iterdir())
    assert runs == sorted([r0[0]["log_dir"].name, r0[1]["log_dir"].name])
    assert sorted(p.name for p in r0[0]["log_dir"].glob("model_*.pt")) == ["model_0.pt", "model_1.pt"]
    # the resume loaded model_1.pt on both ranks: both continued at iteration 2
    assert r0[1]["next_iteration"] == r1[1]["next_iteration"] == 3
    assert sorted(p.name for p in r0[1]["log_dir"].glob("model_*.pt")) == ["model_2.pt"]
    assert "ranks=2" in stderr and stderr.count("[train] task=") == 2  # rank 0 reports, rank 1 is quiet
