import math

import numpy as np
import pytest
import torch
from scipy.integrate import solve_ivp

from legged_badminton.perception import PerceptionConfigError, ShuttleFlightModel


def test_terminal_speed_is_sqrt_gL():
    f = ShuttleFlightModel(L=4.1)
    p = torch.zeros(2, 3, dtype=torch.float64)
    v = torch.tensor([[0.0, 0.0, 0.0], [20.0, -5.0, 30.0]], dtype=torch.float64)  # from rest and from fast
    for _ in range(1000):  # 10 s
        p, v = f.step(p, v, 0.01)
    expected = torch.tensor([0.0, 0.0, -math.sqrt(9.81 * 4.1)], dtype=torch.float64)
    assert torch.allclose(v, expected.expand_as(v), atol=1e-4)
    assert f.terminal_speed == pytest.approx(6.342, abs=1e-3)


@pytest.mark.parametrize("L", [3.7, 4.1, 4.5])
def test_rk4_matches_solve_ivp_within_1mm_over_2s(L):
    f = ShuttleFlightModel(L=L)
    p0, v0 = np.array([6.5, 0.3, 1.0]), np.array([-16.0, 1.0, 12.0])

    def rhs(_, s):
        v = s[3:]
        return np.concatenate([v, np.array([0, 0, -9.81]) - np.linalg.norm(v) * v / L])

    ref = solve_ivp(rhs, (0, 2.0), np.concatenate([p0, v0]), method="DOP853", rtol=1e-12, atol=1e-12,
                    t_eval=np.arange(201) * 0.01)
    pos, vel = f.rollout(torch.tensor(p0)[None], torch.tensor(v0)[None], 0.01, 200)
    err = np.abs(pos[0].numpy() - ref.y[:3].T).max()
    assert err < 1e-3
    assert np.abs(vel[0].numpy() - ref.y[3:].T).max() < 1e-2


def test_batched_L_and_dt_match_individual_runs():
    f = ShuttleFlightModel()
    p = torch.tensor([[6.0, 0.0, 1.0], [6.5, 1.0, 0.5]], dtype=torch.float64)
    v = torch.tensor([[-15.0, 0.0, 12.0], [-18.0, 2.0, 10.0]], dtype=torch.float64)
    L = torch.tensor([3.8, 4.4], dtype=torch.float64)
    dt = torch.tensor([0.01, 0.03], dtype=torch.float64)
    pb, vb = f.step(p, v, dt, L=L, substeps=3)
    for i in range(2):
        pi, vi = ShuttleFlightModel(L=float(L[i])).step(p[i], v[i], float(dt[i]), substeps=3)
        assert torch.allclose(pb[i], pi) and torch.allclose(vb[i], vi)


def test_state_transition_jacobian_matches_finite_differences():
    f = ShuttleFlightModel()
    x = torch.tensor([6.0, 0.5, 1.5, -14.0, 1.0, 9.0], dtype=torch.float64)
    dt = 1.0 / 60
    _, _, phi = f.step_with_jacobian(x[None, :3], x[None, 3:], dt, substeps=2)
    num = torch.zeros(6, 6, dtype=torch.float64)
    for j in range(6):
        d = torch.zeros(6, dtype=torch.float64)
        d[j] = 1e-6
        a = torch.cat(f.step((x + d)[:3], (x + d)[3:], dt, substeps=2))
        b = torch.cat(f.step((x - d)[:3], (x - d)[3:], dt, substeps=2))
        num[:, j] = (a - b) / 2e-6
    assert torch.allclose(phi[0], num, atol=2e-3)


def test_invalid_parameters_raise():
    with pytest.raises(PerceptionConfigError):
        ShuttleFlightModel(L=0.0)
