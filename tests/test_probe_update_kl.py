"""benchmarks/probe_update_kl.py: the KL split on hand-built Gaussians, and one probed update on the point-mass
N-P3O task (the robot tasks run the same code)."""

from __future__ import annotations

import json

import pytest
import torch

from conftest import load_benchmark
from pm_task import register_tasks


def test_kl_parts_add_up_to_the_gaussian_kl():
    probe = load_benchmark("probe_update_kl")
    g = torch.Generator().manual_seed(0)
    m1, m2 = torch.randn(5, 3, generator=g), torch.randn(5, 3, generator=g)
    s1, s2 = torch.rand(5, 3, generator=g) + 0.1, torch.rand(5, 3, generator=g) + 0.1
    parts = probe.kl_parts((m1, s1), (m2, s2))
    ref = torch.distributions.kl_divergence(torch.distributions.Normal(m1, s1), torch.distributions.Normal(m2, s2))
    torch.testing.assert_close(parts["mean"] + parts["std"], ref.sum(-1))
    torch.testing.assert_close(parts["mean"], ((m1 - m2) ** 2 / (2 * s2**2)).sum(-1))
    same = probe.kl_parts((m1, s1), (m1, s1))
    assert float(same["mean"].abs().max()) == 0.0 and float(same["std"].abs().max()) < 1e-6
    assert parts["per_dim_mean"].shape == (3,)


def test_probe_records_every_mini_batch_of_an_update(tmp_path):
    register_tasks()
    probe = load_benchmark("probe_update_kl")
    out = tmp_path / "kl.json"
    result = probe.main(["--task", "pm_np3o", "--device", "cpu", "--num-envs", "8", "--untrained", "--iterations", "1",
                         "--json", str(out)])
    assert json.loads(out.read_text()) == result
    rows = result["mini_batches"]
    assert len(rows) >= 2 and result["checkpoint"] == "untrained"
    assert rows[0]["kl"] == pytest.approx(0.0, abs=1e-7)  # the first mini-batch is still the rollout's policy
    assert all(r["kl"] == pytest.approx(r["kl_mean_part"] + r["kl_std_part"], rel=1e-4, abs=1e-7) for r in rows)
    assert any(r["kl"] > 0 for r in rows[1:])
    stds = rows[0]["per_dim_std"]
    assert len(stds) == 2 and sum(stds) / len(stds) == pytest.approx(rows[0]["std_mean"], rel=1e-3)
