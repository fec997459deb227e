"""The kernel-lean ShuttleEKF step: same filter as a plain per-component implementation, bounded operator count,
no host synchronisation, torch.compile on the CPU matching eager."""

import math

import pytest
import torch

from legged_badminton.perception import EKFConfig, ShuttleEKF
from legged_badminton.perception.ekf import EMPTY, PENDING, TRACKING, decision_logic, decision_tables
from legged_badminton.perception.geometry import inv3x3
from legged_badminton.perception.opcount import count_ops
from test_perception_ekf import simulate

F64 = torch.float64

# Bound on the eager operators (~GPU kernels) of one step with the default 2 RK4 substeps. The step issues 92:
# features + two-point velocity + table code 18, dt 1, prediction 41 (per-step coefficients 2, RK4 2 x 12,
# closed-form Jacobians of both substeps 10, covariance propagation + process noise 5), innovation / cofactor gain /
# NIS / gate / table lookups 13, Joseph update 7, two-point covariance 3, in-place commit + NIS output 9 (see
# docs/perception.md). The per-component implementation it replaced issued 381. The bound leaves room for a few
# operators, not for a return to per-component algebra (that costs tens).
MAX_OPS_PER_STEP = 100


def _input_masks(t, finite_z, detected, status, t_state, t_meas):
    bad_time = ~torch.isfinite(t) | ((status == TRACKING) & (t < t_state))
    meas = detected & finite_z & ~bad_time & (t > t_meas)
    return bad_time, meas, detected & ~meas


def _reference_predict(self, x, P, dt):
    p, v, phi = self.flight.step_with_jacobian(x[:, :3], x[:, 3:], dt, substeps=self.config.substeps)
    var = self.config.process_noise_std ** 2 * (dt.clamp_min(0) / self.config.nominal_dt)
    P = phi @ P @ phi.transpose(-1, -2) + var[:, None, None] * torch.eye(6, dtype=P.dtype)
    return torch.cat([p, v], -1), P


class ReferenceEKF:
    """The straightforward implementation (per-component masks, ShuttleFlightModel.step_with_jacobian, explicit
    3x3 inverse) that ShuttleEKF was derived from; kept here as the specification of the filter."""

    def __init__(self, n, config, dtype):
        self.config, self.device, self.dtype = config, torch.device("cpu"), dtype
        ref = ShuttleEKF(n, config, dtype=dtype)
        self.flight, self._gate = ref.flight, config.gate_threshold
        self._eye6 = torch.eye(6, dtype=dtype)
        self._r = torch.eye(3, dtype=dtype) * config.measurement_noise_std ** 2
        self.state = [ref.x.clone(), ref.P.clone(), ref.t.clone(), ref.t_meas.clone(), ref.t_accept.clone(),
                      ref.status.clone(), ref.pending_z.clone(), ref.num_updates.clone(), ref.num_gated.clone()]

    def step(self, t, z, detected):
        out = self._core(t, z, detected, *self.state)
        self.state = list(out[:9])
        return out[9:]

    def reset(self, ids):
        m = torch.zeros(self.state[0].shape[0], dtype=torch.bool)
        m[ids] = True
        # a reset also clears the state time (a reset env may restart its clock)
        for i, v in ((5, EMPTY), (7, 0), (8, 0), (2, -math.inf), (3, -math.inf), (4, -math.inf)):
            self.state[i] = self.state[i].masked_fill(m, v)

    def _core(self, t, z, detected, x0, P0, t_state, t_meas, t_accept, status, pending_z, num_updates, num_gated):
        """The whole filter step as a pure tensor function (no host sync), so it can be compiled / graph-captured."""
        cfg = self.config
        finite_z = torch.isfinite(z).all(-1)
        bad_time, meas, invalid = _input_masks(t, finite_z, detected, status, t_state, t_meas)
        active = status != EMPTY

        # 1. Drop stale tracks (no accepted measurement for longer than the reset threshold).
        reset = active & ~bad_time & (t - t_accept > cfg.reset_time)
        status = torch.where(reset, torch.full_like(status, EMPTY), status)
        tracking = status == TRACKING

        # 2. Predict tracking envs to t (dt = 0 elsewhere, which is the identity).
        dt = torch.where(tracking & ~bad_time, t - t_state, torch.zeros_like(t))
        x_pred, P_pred = _reference_predict(self, x0, P0, dt)

        # 3. Measurement update with Mahalanobis gating (Joseph form keeps P symmetric positive definite).
        z_safe = torch.where(meas[:, None], z, x_pred[:, :3])
        innov = z_safe - x_pred[:, :3]
        S = P_pred[:, :3, :3] + self._r
        S_inv, _ = inv3x3(S)
        nis = (innov.unsqueeze(-2) @ S_inv @ innov.unsqueeze(-1)).squeeze(-1).squeeze(-1)
        upd = tracking & meas
        accept = upd & (nis <= self._gate)
        gated = upd & ~accept
        K = P_pred[:, :, :3] @ S_inv  # (N, 6, 3)
        x_upd = x_pred + (K @ innov.unsqueeze(-1)).squeeze(-1)
        IKH = self._eye6.clone().expand_as(P_pred).clone()
        IKH[:, :, :3] -= K
        P_upd = IKH @ P_pred @ IKH.transpose(-1, -2) + K @ self._r @ K.transpose(-1, -2)

        # 4. Two-point initialisation for PENDING envs with a new measurement.
        pend = (status == PENDING) & meas
        dtp = torch.where(pend, t - t_meas, torch.ones_like(t)).clamp_min(1e-6)
        v_fd = (z_safe - pending_z) / dtp[:, None]
        v0 = v_fd + 0.5 * dtp[:, None] * self.flight.acceleration(v_fd)  # average -> end-of-interval velocity
        plausible = torch.linalg.vector_norm(v0, dim=-1) <= cfg.max_init_speed
        start = pend & plausible
        restart_pending = pend & ~plausible  # implausible pair: keep the newer point as the first of a new track
        r = cfg.measurement_noise_std ** 2
        pv = (r / dtp)[:, None, None] * torch.eye(3, device=self.device, dtype=self.dtype)
        vv = (2 * r / dtp ** 2 + cfg.init_velocity_std ** 2)[:, None, None] * torch.eye(3, device=self.device,
                                                                                          dtype=self.dtype)
        P_init = torch.cat([torch.cat([self._r.expand_as(pv), pv], -1), torch.cat([pv, vv], -1)], -2)
        x_init = torch.cat([z_safe, v0], -1)

        # 5. EMPTY envs with a measurement store it as the first point; so does a track whose gate rejected
        #    max_consecutive_gated measurements in a row (the track, not the measurements, is wrong).
        lockout = gated & (num_gated + 1 >= cfg.max_consecutive_gated)
        new_pending = ((status == EMPTY) & meas) | restart_pending | lockout
        reset = reset | lockout

        tracked = tracking & ~bad_time
        x_new = torch.where(accept[:, None], x_upd, torch.where(tracked[:, None], x_pred, x0))
        x_new = torch.where(start[:, None], x_init, x_new)
        P_new = torch.where(accept[:, None, None], P_upd, torch.where(tracked[:, None, None], P_pred, P0))
        P_new = torch.where(start[:, None, None], P_init, P_new)
        status = torch.where(start, torch.full_like(status, TRACKING), status)
        status = torch.where(new_pending, torch.full_like(status, PENDING), status)
        used = accept | gated | start | new_pending
        got = accept | start | new_pending
        new_state = (
            x_new,
            0.5 * (P_new + P_new.transpose(-1, -2)),
            torch.where(tracked | start | new_pending, t, t_state),
            torch.where(used, t, torch.where(reset, torch.full_like(t, -math.inf), t_meas)),
            torch.where(got, t, t_accept),
            status,
            torch.where(new_pending[:, None], z_safe, pending_z),
            torch.where(reset | new_pending, torch.zeros_like(num_updates), num_updates + (accept | start).long()),
            torch.where(gated & ~lockout, num_gated + 1, torch.zeros_like(num_gated)),
        )
        info = (accept, gated, start, new_pending, reset, invalid, bad_time,
                torch.where(upd, nis, torch.full_like(nis, float("nan"))))
        return new_state + info


def _hard_inputs(n, steps, seed, cfg, dtype):
    """Simulated flights plus misses, outliers, NaN/inf measurements, repeated / backward / NaN times, gaps."""
    gen = torch.Generator().manual_seed(seed)
    ts, _, zs = simulate(n, steps, gen, cfg)
    for k in range(steps):
        t, z = ts[k].clone(), zs[k].clone()
        det = torch.rand(n, generator=gen) < 0.8
        u = torch.rand(n, generator=gen)
        out = u < 0.05
        z[out] += 2 * torch.randn(int(out.sum()), 3, generator=gen, dtype=F64)
        z[(u > 0.05) & (u < 0.07), 1] = math.nan
        z[(u > 0.07) & (u < 0.08), 2] = math.inf
        if k > 0:
            rep = (u > 0.08) & (u < 0.10)
            t[rep] = ts[k - 1][rep]
            t[(u > 0.10) & (u < 0.11)] -= 0.5
        t[(u > 0.11) & (u < 0.115)] = math.nan
        if k % 17 == 5:
            t[(u > 0.2) & (u < 0.3)] += 0.3  # longer than reset_time without a measurement
        ids = torch.nonzero(u > 0.97).flatten() if k % 13 == 7 else None
        yield t.to(dtype), z.to(dtype), det, ids


@pytest.mark.parametrize("cfg", [EKFConfig(), EKFConfig(substeps=3, gate_probability=1.0, max_consecutive_gated=1)])
def test_matches_the_reference_filter(cfg):
    n, steps = 200, 100
    ekf, ref = ShuttleEKF(n, cfg, dtype=F64), ReferenceEKF(n, cfg, F64)
    outcomes = torch.zeros(7)
    for t, z, det, ids in _hard_inputs(n, steps, 0, cfg, F64):
        if ids is not None:
            ekf.reset(ids)
            ref.reset(ids)
        info, ref_info = ekf.step(t, z, det), ref.step(t, z, det)
        for k, name in enumerate(("accepted", "gated", "started", "pending", "reset", "invalid", "bad_time")):
            assert torch.equal(getattr(info, name), ref_info[k]), name
            outcomes[k] += ref_info[k].sum()
        assert torch.allclose(info.nis, ref_info[7], rtol=1e-9, atol=1e-9, equal_nan=True)
        x, P, t_state, t_meas, t_accept, status, pz, nu, ng = ref.state
        assert torch.allclose(ekf.x, x, rtol=1e-10, atol=1e-10) and torch.allclose(ekf.P, P, rtol=1e-10, atol=1e-12)
        assert torch.equal(ekf.P, ekf.P.mT)  # exactly symmetric
        for a, b in ((ekf.t, t_state), (ekf.t_meas, t_meas), (ekf.t_accept, t_accept), (ekf.status, status),
                     (ekf.pending_z, pz), (ekf.num_updates, nu), (ekf.num_gated, ng)):
            assert torch.equal(a, b)
    # Every outcome occurred (gating only where the gate is on).
    assert (outcomes[[0, 2, 3, 4, 5, 6]] > 0).all() and bool(outcomes[1] > 0) == (cfg.gate_probability < 1), outcomes


def test_float32_matches_the_reference_filter():
    n, steps, cfg = 200, 60, EKFConfig()
    ekf, ref = ShuttleEKF(n, cfg), ReferenceEKF(n, cfg, torch.float32)
    for t, z, det, ids in _hard_inputs(n, steps, 1, cfg, torch.float32):
        info, ref_info = ekf.step(t, z, det), ref.step(t, z, det)
        assert torch.equal(info.accepted, ref_info[0]) and torch.equal(info.started, ref_info[2])
    assert torch.allclose(ekf.x, ref.state[0], atol=1e-4) and torch.equal(ekf.status, ref.state[5])


@pytest.mark.parametrize("substeps", [1, 2, 3])
def test_prediction_matches_the_flight_model_jacobian(substeps):
    gen = torch.Generator().manual_seed(2)
    n = 500
    ekf = ShuttleEKF(n, EKFConfig(substeps=substeps), dtype=F64)
    x = torch.randn(n, 6, generator=gen, dtype=F64) * torch.tensor([3, 3, 1, 15, 5, 10], dtype=F64)
    x[0, 3:] = 0  # at rest: the Jacobian's direction is undefined, its drag part vanishes
    a = torch.randn(n, 6, 6, generator=gen, dtype=F64)
    P = a @ a.mT * 0.01 + 1e-3 * torch.eye(6, dtype=F64)
    dt = 0.05 * torch.rand(n, generator=gen, dtype=F64)
    dt[1] = 0
    x_new, P_new = ekf._predict(x, P, dt)
    x_ref, P_ref = _reference_predict(ekf, x, P, dt)
    assert torch.allclose(x_new, x_ref, rtol=1e-12, atol=1e-12) and torch.allclose(P_new, P_ref, rtol=1e-11,
                                                                                    atol=1e-13)
    assert torch.equal(x_new[1], x[1]) and torch.equal(P_new[1], P[1])  # dt = 0 is exactly the identity


def test_operator_count_is_bounded_and_independent_of_the_batch():
    counts = {}
    for n in (1, 4096):
        ekf = ShuttleEKF(n)
        t = torch.zeros(n)
        z = torch.tensor([5.0, 0.0, 1.5]).repeat(n, 1)
        det = torch.arange(n) % 10 < 7
        for k in range(4):  # tracks exist afterwards
            ekf.step(t + k / 60, z - 0.2 * k, det)
        c = count_ops(lambda: ekf.step(t + 4 / 60, z - 0.8, det))
        assert "_local_scalar_dense" not in c.by_op and "nonzero" not in c.by_op  # no host synchronisation
        counts[n] = c.compute
    assert counts[1] == counts[4096] <= MAX_OPS_PER_STEP, counts


def test_decision_table_covers_the_reachable_states():
    flags, counters = decision_tables()
    assert flags.shape == (6144, 15) and counters.shape == (6144, 6)
    new_status = counters[:, 0] + counters[:, 3] * torch.arange(6144) % 3
    assert set(new_status.unique().tolist()) <= {EMPTY, PENDING, TRACKING}
    # Spot check against the logic itself: a TRACKING env with a good, gated-in measurement is accepted.
    one = torch.ones(1, dtype=torch.bool)
    f, c = decision_logic(torch.tensor([TRACKING]), ~one, one, ~one, one, one, one, one, ~one, one)
    assert f[0, 0] and not f[0, 1] and c[0, 1] == 1 and c[0, 4] == 1


def test_compiled_step_matches_eager():
    n, steps = 8, 12
    gen = torch.Generator().manual_seed(3)
    ts, _, zs = simulate(n, steps, gen)
    eager, compiled = ShuttleEKF(n), ShuttleEKF(n, compile=True)
    for k in range(steps):
        det = torch.rand(n, generator=gen) < 0.8
        a = eager.step(ts[k].float(), zs[k].float(), det)
        b = compiled.step(ts[k].float(), zs[k].float(), det)
        assert torch.equal(a.accepted, b.accepted) and torch.equal(a.started, b.started)
    assert torch.allclose(eager.x, compiled.x, atol=1e-5) and torch.allclose(eager.P, compiled.P, atol=1e-6)
    assert torch.equal(eager._counters, compiled._counters) and torch.equal(eager._times, compiled._times)
