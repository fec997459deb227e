import torch

from legged_badminton.perception import (ShuttleFlightModel, linearized_interception, predict_crossings,
                                         predict_interception)

F64 = torch.float64


def test_crossing_matches_a_fine_rollout_and_is_descending():
    f = ShuttleFlightModel()
    p = torch.tensor([[6.5, 0.0, 1.0], [6.0, 1.0, 0.0], [6.5, 0.0, 1.0]], dtype=F64)
    v = torch.tensor([[-16.0, 0.0, 12.0], [-14.0, 0.0, 9.0], [-16.0, 0.0, 12.0]], dtype=F64)
    res = predict_interception(p, v, torch.tensor([1.8, 1.2, 9.0], dtype=F64), f)
    assert res.found.tolist() == [True, True, False]  # 9 m is never reached
    P, V = f.rollout(p[:2], v[:2], 1e-4, 20000)
    for i in range(2):
        z = P[i, :, 2]
        h = [1.8, 1.2][i]
        k = int(((z[:-1] >= h) & (z[1:] < h) & (V[i, :-1, 2] < 0)).nonzero()[0])
        assert abs(res.time[i].item() - k * 1e-4) < 2e-4
        assert (res.point[i] - P[i, k]).norm() < 2e-3
        assert res.velocity[i, 2] < 0
    # The nominal flight (mean of the sampling distribution) crosses near (0, 0) at 1.8 m, as the supplement says.
    nominal = predict_interception(torch.tensor([6.5, 0.0, 1.0], dtype=F64), torch.tensor([-16.0, 0, 12], dtype=F64),
                                   1.8, f)
    assert nominal.point[:2].abs().max() < 0.1


def test_several_heights_in_one_rollout():
    f = ShuttleFlightModel()
    c = predict_crossings(torch.tensor([[6.5, 0.0, 1.0]], dtype=F64), torch.tensor([[-16.0, 0, 12]], dtype=F64),
                          torch.tensor([1.55, 0.0, 1.8], dtype=F64), f)
    assert c.found.all() and torch.allclose(c.point[0, :, 2], torch.tensor([1.55, 0.0, 1.8], dtype=F64), atol=1e-6)
    assert c.time[0, 2] < c.time[0, 0] < c.time[0, 1]


def test_linearized_interception_error_against_full_rollout():
    """Measures the training approximation against rolling out the perturbed state to the same swing time."""
    f = ShuttleFlightModel()
    gen = torch.Generator().manual_seed(0)
    n = 256
    p = torch.tensor([6.5, 0.0, 1.0], dtype=F64).expand(n, 3)
    v = torch.tensor([-16.0, 0.0, 12.0], dtype=F64).expand(n, 3)
    T = predict_interception(p[:1], v[:1], 1.8, f).time[0].item()
    errs = {}
    for t_k in (T - 0.2, T - 0.6):  # estimate taken 0.2 s / 0.6 s before the swing
        n_to_t = int(round(t_k / 0.001))
        pt, vt = f.rollout(p, v, 0.001, n_to_t)
        pt, vt = pt[:, -1], vt[:, -1]
        ttg = T - n_to_t * 0.001
        pT, _ = f.step(pt, vt, ttg, substeps=200)
        dp = 0.03 * torch.randn(n, 3, generator=gen, dtype=F64)
        dv = 0.3 * torch.randn(n, 3, generator=gen, dtype=F64)
        full, _ = f.step(pt + dp, vt + dv, ttg, substeps=200)
        approx = linearized_interception(pT, pt, vt, pt + dp, vt + dv, ttg, dt=0.01)
        errs[t_k] = (approx - full).norm(dim=-1).mean().item()
        offset = (full - pT).norm(dim=-1).mean().item()
        assert errs[t_k] < offset  # it captures most of the offset ...
    # ... but it ignores drag damping of the velocity error, so its error grows with the time to go.
    assert errs[T - 0.2] < 0.02 < errs[T - 0.6]
