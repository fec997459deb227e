import math

import pytest
import torch
from scipy.stats import chi2

from legged_badminton.perception import (EKFConfig, PerceptionInputError, ShuttleEKF, ShuttleFlightModel,
                                         TimestampError)

F64 = torch.float64


def simulate(n, steps, gen, cfg=EKFConfig(), dt_range=(1 / 120, 1 / 30), process_noise=True):
    """Truth from the filter's own model (drag + its process noise) at random intervals, with measurements."""
    f = ShuttleFlightModel(cfg.L, cfg.g)
    p = torch.stack([6 + torch.rand(n, generator=gen, dtype=F64), 4 * torch.rand(n, generator=gen, dtype=F64) - 2,
                     1 + torch.rand(n, generator=gen, dtype=F64)], -1)
    v = torch.stack([-13 - 6 * torch.rand(n, generator=gen, dtype=F64), 6 * torch.rand(n, generator=gen, dtype=F64)
                     - 3, 9 + 6 * torch.rand(n, generator=gen, dtype=F64)], -1)
    t = torch.zeros(n, dtype=F64)
    ts, xs, zs = [], [], []
    for k in range(steps):
        if k > 0:
            dt = dt_range[0] + (dt_range[1] - dt_range[0]) * torch.rand(n, generator=gen, dtype=F64)
            p, v = f.step(p, v, dt, substeps=4)
            if process_noise:
                std = cfg.process_noise_std * torch.sqrt(dt / cfg.nominal_dt)[:, None]
                p = p + std * torch.randn(n, 3, generator=gen, dtype=F64)
                v = v + std * torch.randn(n, 3, generator=gen, dtype=F64)
            t = t + dt
        ts.append(t.clone())
        xs.append(torch.cat([p, v], -1))
        zs.append(p + cfg.measurement_noise_std * torch.randn(n, 3, generator=gen, dtype=F64))
    return ts, xs, zs


def test_nees_and_nis_within_chi2_95_bounds():
    n, steps = 200, 50
    gen = torch.Generator().manual_seed(0)
    ts, xs, zs = simulate(n, steps, gen)
    ekf = ShuttleEKF(n, dtype=F64)
    nees, nis = [], []
    for k in range(steps):
        info = ekf.step(ts[k], zs[k], torch.ones(n, dtype=torch.bool))
        if k >= 5:  # after initialisation transients
            assert ekf.tracking.all()
            e = ekf.x - xs[k]
            nees.append((e.unsqueeze(-2) @ torch.linalg.solve(ekf.P, e.unsqueeze(-1))).squeeze().mean())
            nis.append(info.nis.mean())
    nees, nis = torch.stack(nees), torch.stack(nis)
    lo6, hi6 = chi2.ppf(0.025, 6 * n) / n, chi2.ppf(0.975, 6 * n) / n
    lo3, hi3 = chi2.ppf(0.025, 3 * n) / n, chi2.ppf(0.975, 3 * n) / n
    # Per-step averages over the runs inside the two-sided 95 % chi-square bounds. Consecutive steps share the same
    # runs, so excursions come in runs of steps; across seeds 0-4 the in-bound fraction is 0.82-1.0.
    assert ((nees >= lo6) & (nees <= hi6)).float().mean() >= 0.75, nees
    assert ((nis >= lo3) & (nis <= hi3)).float().mean() >= 0.75, nis
    assert 5.6 < nees.mean() < 6.4 and 2.8 < nis.mean() < 3.2


def test_overconfident_filter_fails_nees():
    """The consistency check can fail: a filter that trusts measurements 10x too much is inconsistent."""
    n, steps = 100, 30
    gen = torch.Generator().manual_seed(1)
    ts, xs, zs = simulate(n, steps, gen)
    ekf = ShuttleEKF(n, EKFConfig(measurement_noise_std=4e-3, gate_probability=1.0), dtype=F64)
    for k in range(steps):
        ekf.step(ts[k], zs[k], torch.ones(n, dtype=torch.bool))
    e = ekf.x - xs[-1]
    nees = (e.unsqueeze(-2) @ torch.linalg.solve(ekf.P, e.unsqueeze(-1))).squeeze().mean()
    assert nees > chi2.ppf(0.975, 6 * n) / n


def test_converges_and_float32_batched_matches_float64():
    n, steps = 16, 60
    gen = torch.Generator().manual_seed(2)
    ts, xs, zs = simulate(n, steps, gen, dt_range=(1 / 60, 1 / 60), process_noise=False)
    e64, e32 = ShuttleEKF(n, dtype=F64), ShuttleEKF(n, dtype=torch.float32)
    err = []
    for k in range(steps):
        e64.step(ts[k], zs[k], True)
        e32.step(ts[k].float(), zs[k].float(), True)
        err.append((e64.position - xs[k][:, :3]).norm(dim=-1).mean())
    assert err[-1] < 0.02 < err[2]  # below the 4 cm single-measurement noise after one second
    assert (e64.velocity - xs[-1][:, 3:]).norm(dim=-1).mean() < 0.15
    assert torch.allclose(e32.x.double(), e64.x, atol=5e-3)


def test_single_instance_matches_batched_row():
    gen = torch.Generator().manual_seed(3)
    ts, xs, zs = simulate(4, 20, gen)
    batched, single = ShuttleEKF(4, dtype=F64), ShuttleEKF(1, dtype=F64)
    for k in range(20):
        det = torch.tensor([True, k % 3 != 0, True, False])
        batched.step(ts[k], zs[k], det)
        single.step(float(ts[k][1]), zs[k][1], bool(det[1]))  # unbatched inputs
    assert torch.allclose(batched.x[1], single.x[0]) and torch.allclose(batched.P[1], single.P[0])


def test_dropout_predicts_then_resets_after_threshold():
    gen = torch.Generator().manual_seed(4)
    ts, xs, zs = simulate(1, 40, gen, dt_range=(1 / 60, 1 / 60), process_noise=False)
    ekf = ShuttleEKF(1, dtype=F64)
    for k in range(20):
        ekf.step(ts[k], zs[k], True)
    p_sigma_before = ekf.P[0, 0, 0].sqrt()
    # 10 frames (0.167 s < 0.2 s) without detection: prediction only, covariance grows, still tracking.
    for k in range(20, 30):
        info = ekf.step(ts[k], zs[k], False)
        assert not info.reset.any()
    assert ekf.tracking.all() and ekf.P[0, 0, 0].sqrt() > p_sigma_before
    assert (ekf.position - xs[29][:, :3]).norm() < 0.1  # the drag model carries the estimate
    info = ekf.step(ts[29] + 0.05, zs[29], False)  # 0.217 s since the last detection
    assert info.reset.all() and not ekf.tracking.any()
    # A new detection starts a new track (two-point init).
    assert ekf.step(ts[33], zs[33], True).pending.all()
    assert ekf.step(ts[34], zs[34], True).started.all() and ekf.tracking.all()


def test_outlier_is_gated_and_leaves_the_state_unchanged():
    gen = torch.Generator().manual_seed(5)
    ts, xs, zs = simulate(2, 30, gen, dt_range=(1 / 60, 1 / 60), process_noise=False)
    ekf, ref = ShuttleEKF(2, dtype=F64), ShuttleEKF(2, dtype=F64)
    for k in range(30):
        z = zs[k].clone()
        det = torch.ones(2, dtype=torch.bool)
        if k == 20:
            z[0] += torch.tensor([0.5, -0.4, 0.3], dtype=F64)  # 0.7 m outlier in env 0
        info = ekf.step(ts[k], z, det)
        ref.step(ts[k], zs[k], torch.tensor([k != 20, True]))  # reference: env 0 simply misses that frame
        if k == 20:
            assert info.gated.tolist() == [True, False] and info.nis[0] > 100
    assert torch.allclose(ekf.x, ref.x) and torch.allclose(ekf.P, ref.P)


def test_invalid_measurements_are_masked_and_never_corrupt_the_state():
    gen = torch.Generator().manual_seed(6)
    ts, xs, zs = simulate(3, 12, gen, dt_range=(1 / 60, 1 / 60), process_noise=False)
    ekf = ShuttleEKF(3, dtype=F64)
    for k in range(10):
        ekf.step(ts[k], zs[k], True)
    x0, P0, t0 = ekf.x.clone(), ekf.P.clone(), ekf.t.clone()
    z = zs[10].clone()
    z[0, 1] = float("nan")
    z[1, 2] = float("inf")
    t = ts[10].clone()
    t[2] = ts[9][2]  # env 2: repeated timestamp
    info = ekf.step(t, z, True)
    assert info.invalid.tolist() == [True, True, True]
    assert not info.accepted.any()
    assert torch.isfinite(ekf.x).all() and torch.isfinite(ekf.P).all()
    # Envs 0 and 1 were only predicted; env 2 kept its state exactly.
    assert torch.equal(ekf.x[2], x0[2]) and torch.equal(ekf.P[2], P0[2]) and ekf.t[2] == t0[2]
    # A time before the state's time: nothing changes at all.
    x1, P1 = ekf.x.clone(), ekf.P.clone()
    info = ekf.step(ts[5], zs[11], True)
    assert info.bad_time.all() and torch.equal(ekf.x, x1) and torch.equal(ekf.P, P1)
    nan_t = torch.full((3,), float("nan"), dtype=F64)
    assert ekf.step(nan_t, zs[11], True).bad_time.all() and torch.equal(ekf.x, x1)


def test_strict_mode_raises_typed_errors_without_touching_state():
    ekf = ShuttleEKF(1, dtype=F64)
    ekf.step(0.0, torch.tensor([6.0, 0.0, 1.0], dtype=F64), True, strict=True)
    ekf.step(1 / 60, torch.tensor([5.75, 0.0, 1.2], dtype=F64), True, strict=True)
    x, P = ekf.x.clone(), ekf.P.clone()
    with pytest.raises(TimestampError):
        ekf.step(1 / 60, torch.tensor([5.5, 0.0, 1.4], dtype=F64), True, strict=True)
    with pytest.raises(TimestampError):
        ekf.step(0.0, torch.tensor([5.5, 0.0, 1.4], dtype=F64), True, strict=True)
    with pytest.raises(PerceptionInputError):
        ekf.step(2 / 60, torch.tensor([math.nan, 0.0, 1.4], dtype=F64), True, strict=True)
    with pytest.raises(PerceptionInputError):
        ekf.step(2 / 60, torch.zeros(2, 3, dtype=F64), True)  # wrong shape for N = 1
    assert torch.equal(ekf.x, x) and torch.equal(ekf.P, P)


def test_reset_by_env_ids_and_peek_does_not_mutate():
    gen = torch.Generator().manual_seed(7)
    ts, xs, zs = simulate(3, 8, gen)
    ekf = ShuttleEKF(3, dtype=F64)
    for k in range(8):
        ekf.step(ts[k], zs[k], True)
    x = ekf.x.clone()
    xp, Pp, ok = ekf.peek(ts[7] + 0.1)
    assert ok.all() and torch.equal(ekf.x, x) and (Pp[:, 0, 0] > ekf.P[:, 0, 0]).all()
    ekf.reset(torch.tensor([1]))
    assert ekf.tracking.tolist() == [True, False, True]
    # After an env reset its clock may restart: earlier times are accepted again for that env.
    assert ekf.step(torch.zeros(3, dtype=F64), zs[0], torch.tensor([False, True, False])).pending.tolist() == \
        [False, True, False]


def test_consecutive_gated_measurements_restart_the_track():
    gen = torch.Generator().manual_seed(8)
    ts, xs, zs = simulate(1, 30, gen, dt_range=(1 / 60, 1 / 60), process_noise=False)
    ekf = ShuttleEKF(1, dtype=F64)
    for k in range(15):
        ekf.step(ts[k], zs[k], True)
    jump = torch.tensor([0.0, 1.0, 0.0], dtype=F64)  # e.g. the first track locked onto a distractor 1 m off
    infos = [ekf.step(ts[k], zs[k] + jump, True) for k in range(15, 20)]
    assert [bool(i.gated[0]) for i in infos[:3]] == [True, True, True]
    assert bool(infos[2].reset[0] and infos[2].pending[0]) and bool(infos[3].started[0])
    assert (ekf.position[0] - (xs[19][0, :3] + jump)).norm() < 0.15  # now following the new, consistent track


def test_reset_env_accepts_a_restarted_clock():
    """The training env's clock restarts at every episode: after a reset, measurements at earlier times than the
    dropped track's start a new track (they are not 'before the state time')."""
    import torch

    from legged_badminton.perception import ShuttleEKF

    ekf = ShuttleEKF(2)
    p0, v0 = torch.tensor([5.0, 0.0, 2.0]), torch.tensor([-10.0, 0.0, 5.0])
    for k in range(1, 6):
        t = 10.0 + k / 60
        ekf.step(torch.full((2,), t), (p0 + v0 * t).expand(2, 3), torch.ones(2, dtype=torch.bool))
    assert bool(ekf.tracking.all())
    ekf.reset(torch.tensor([True, False]))
    info = None
    for k in range(1, 4):
        t = k / 60  # the new episode's clock
        info = ekf.step(torch.full((2,), t), (p0 + v0 * t).expand(2, 3), torch.ones(2, dtype=torch.bool))
    assert bool(ekf.tracking[0]) and not bool(info.bad_time[0])  # env 0 tracks again on its new clock
    assert bool(info.bad_time[1])  # env 1 was not reset: its old track rejects times before its state
