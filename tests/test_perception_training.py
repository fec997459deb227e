import math

import torch

from legged_badminton.perception import TrajectoryPool, TrajectoryPoolConfig
from legged_badminton.perception.geometry import quat_from_axis_angle
from legged_badminton.perception.training import SimulatedPerception

F64 = torch.float64


def test_simulated_perception_tracks_pool_shuttles_in_a_batched_env_loop():
    n, dt = 64, 0.01
    g = torch.Generator().manual_seed(0)
    pool = TrajectoryPool.generate(TrajectoryPoolConfig(num_trajectories=128), g, dtype=F64)
    h = torch.full((n,), 1.8, dtype=F64)
    track = pool.align(pool.sample_for_height(h, g), h, torch.full((n,), 1.3, dtype=F64))
    perc = SimulatedPerception(n, dtype=F64)
    base_pos = torch.tensor([0.0, 0.0, 0.55], dtype=F64).expand(n, 3)
    # Half the robots face the shuttle (yaw 0), half face away (yaw 180 deg): the latter never see it.
    yaw = torch.where(torch.arange(n) < n // 2, 0.0, math.pi).to(F64)
    base_quat = quat_from_axis_angle(torch.tensor([0.0, 0, 1], dtype=F64).expand(n, 3), yaw)
    zero = torch.zeros(n, 3, dtype=F64)
    seen = torch.zeros(n, dtype=torch.bool)
    errs = []
    for k in range(110):
        t = torch.full((n,), k * dt, dtype=F64)
        p, v, flying = pool.lookup(track, t)
        out = perc.step(t, p, v, flying, base_pos, base_quat, zero, zero, g)
        seen |= out.detected
        assert not out.detected[n // 2:].any()
        assert (out.p_cam_meas[~out.detected] == 0).all()
        if k == 60:
            errs = (out.ekf_pos - p).norm(dim=-1)[out.ekf_tracking]
    assert seen[: n // 2].float().mean() > 0.9
    assert errs.numel() > n // 4 and errs.median() < 0.05
    p_hat = perc.estimated_interception(track.intercept, p, v, track.t_swing - 109 * dt)
    assert p_hat.shape == (n, 3)
    # Same seed, same detections: reproducible.
    perc2 = SimulatedPerception(n, dtype=F64)
    g1, g2 = torch.Generator().manual_seed(5), torch.Generator().manual_seed(5)
    t = torch.full((n,), 0.5, dtype=F64)
    p, v, flying = pool.lookup(track, t)
    a = perc.step(t + 1.0, p, v, flying, base_pos, base_quat, zero, zero, g1)
    b = perc2.step(t, p, v, flying, base_pos, base_quat, zero, zero, g2)
    assert torch.equal(a.detected, b.detected)
    # An invalid base pose masks the detection for that env only.
    bad_quat = base_quat.clone()
    bad_quat[0] = torch.tensor([0.0, 0, 0, 0.5], dtype=F64)
    c = perc2.step(t + 0.01, p, v, flying, base_pos, bad_quat, zero, zero, torch.Generator().manual_seed(1))
    assert not c.detected[0] and not c.in_fov[0]
