"""The perception in the training loop: 60 fps frames delivered after the latency, the noise model on the camera's
angular speed, the deployment EKF, the linearised interception estimate."""

import math

import pytest
import torch

from legged_badminton.perception import CameraConfig, TrajectoryPool, TrajectoryPoolConfig
from legged_badminton.perception.camera import optical_mount_quat
from legged_badminton.perception.camera_stream import CameraStream, CameraStreamConfig
from legged_badminton.perception.errors import PerceptionConfigError
from legged_badminton.perception.geometry import quat_mul, quat_from_axis_angle
from legged_badminton.perception.training import SimulatedPerception

DT = 0.01


def test_camera_stream_rate_latency_and_order():
    n = 4
    s = CameraStream(n, DT, CameraStreamConfig(fps=60.0, latency=(0.06, 0.16)))
    s.add_field("k", (), torch.long)
    s.reset(torch.ones(n, dtype=torch.bool), torch.tensor([[0.0, 0.0], [0.5, 1.0], [0.99, 0.5], [0.2, 0.3]]))
    shot, got = torch.zeros(n), []
    for step in range(1, 201):  # 2 s
        t = torch.full((n,), step * DT)
        due, ts = s.shutter(t)
        assert bool((ts[due] > t[due] - DT - 1e-6).all() and (ts[due] <= t[due]).all())  # within this step
        s.record(due, ts, k=s.next_frame.clone())
        shot += due.float()
        arrived, t_s, fr = s.deliver(t)
        for e in arrived.nonzero().flatten().tolist():
            got.append((e, int(fr["k"][e]), float(t_s[e]), step * DT))
    assert 119 <= shot.min() and shot.max() <= 121  # 60 fps over 2 s
    for e in range(n):
        mine = [g for g in got if g[0] == e]
        assert [g[1] for g in mine] == list(range(len(mine)))  # in order, none lost
        lat = float(s.latency[e])
        for _, _, t_s, t_arr in mine:  # delivered at the first control step at or after shutter + latency
            assert t_s + lat <= t_arr + 1e-6 < t_s + lat + DT + 1e-6
    assert 0.06 - 1e-6 <= float(s.latency.min()) and float(s.latency.max()) <= 0.16 + 1e-6
    with pytest.raises(PerceptionConfigError, match="fps"):
        CameraStream(1, DT, CameraStreamConfig(fps=150.0))


def _setup(n, ang_speed=0.0):
    g = torch.Generator().manual_seed(0)
    pool = TrajectoryPool.generate(TrajectoryPoolConfig(num_trajectories=128), g)
    h = torch.full((n,), 1.8)
    track = pool.align(pool.sample_for_height(h, g), h, torch.full((n,), 1.4))
    perc = SimulatedPerception(n, DT, camera=CameraConfig())
    # half the cameras face the incoming shuttle (yaw 0), half face away: the latter never see it
    yaw = torch.where(torch.arange(n) < n // 2, 0.0, math.pi)
    base_q = quat_from_axis_angle(torch.tensor([0.0, 0, 1]).expand(n, 3), yaw)
    cam_q = quat_mul(base_q, torch.tensor(optical_mount_quat(20.0)).expand(n, 4))
    cam_p = torch.tensor([0.3, 0.0, 0.7]).expand(n, 3)
    ang = torch.zeros(n, 3)
    ang[:, 0] = ang_speed
    return pool, track, perc, cam_p, cam_q, ang


def _run(n, steps, ang_speed=0.0, seed=0):
    pool, track, perc, cam_p, cam_q, ang = _setup(n, ang_speed)
    g = torch.Generator().manual_seed(seed)
    perc.reset(torch.ones(n, dtype=torch.bool), torch.rand(n, 2, generator=g))
    tag = torch.zeros(n, dtype=torch.long)
    log = []
    for k in range(1, steps + 1):
        t = torch.full((n,), k * DT)
        out = perc.step(t, cam_p, cam_q, ang, lambda tt: pool.lookup(track, tt), track.intercept, track.intercept_vel,
                        track.t_swing, tag, torch.rand(n, 4, generator=g))
        log.append((out, perc.estimate.clone()))  # the estimate is updated in place
    return track, perc, log


def test_perceived_interception_converges_and_only_where_seen():
    n = 32
    track, perc, log = _run(n, 135)  # until just before the swing at 1.4 s
    seen = torch.stack([o.detected for o, _ in log]).any(0)
    assert seen[: n // 2].float().mean() > 0.9 and not seen[n // 2:].any()
    est = log[-1][1]
    assert est.valid[: n // 2].float().mean() > 0.8 and not est.valid[n // 2:].any()
    ok = est.valid
    err = (est.point - track.intercept).norm(dim=-1)[ok]
    assert err.median() < 0.15
    # the estimated crossing is at the swing height (first order) and near the true time
    assert (est.point[ok, 2] - track.intercept[ok, 2]).abs().max() < 0.02
    assert (est.time[ok] - track.t_swing[ok]).abs().max() < 0.15
    for out, _ in log:  # no measurement rows where nothing was detected
        assert (out.p_cam_meas[~out.detected] == 0).all()


def test_no_estimate_before_the_latency_has_passed():
    n = 16
    track, perc, log = _run(n, 135)
    first_valid = [next((k for k, (_, e) in enumerate(log) if bool(e.valid[i])), None) for i in range(n // 2)]
    lat = perc.stream.latency
    launch = track.t_launch
    for i, k in enumerate(first_valid):
        if k is None:
            continue
        # three filter updates (min_updates) of 60 fps frames, each delivered >= latency after its shutter
        assert (k + 1) * DT >= float(launch[i]) + float(lat[i]) + 2 / 60 - 1e-6


def test_fast_camera_rotation_loses_the_detections():
    """The noise model's input is the camera's angular speed: spinning at 7 rad/s, P(detect) clips to 0."""
    n = 16
    _, _, slow = _run(n, 120)
    _, _, fast = _run(n, 120, ang_speed=7.0)
    det = lambda log: torch.stack([o.detected for o, _ in log]).float().sum()  # noqa: E731
    assert det(slow) > 100 and det(fast) == 0


def test_reproducible_and_invalid_pose_masked():
    n = 8
    a = _run(n, 80, seed=3)[2]
    b = _run(n, 80, seed=3)[2]
    assert all(torch.equal(x[0].detected, y[0].detected) for x, y in zip(a, b))
    pool, track, perc, cam_p, cam_q, ang = _setup(2)
    perc.reset(torch.ones(2, dtype=torch.bool), torch.zeros(2, 2))
    bad = cam_q.clone()
    bad[0] = torch.tensor([0.0, 0, 0, 0.5])  # not a rotation
    for k in range(1, 80):
        t = torch.full((2,), k * DT)
        out = perc.step(t, cam_p, bad, ang, lambda tt: pool.lookup(track, tt), track.intercept,
                        track.intercept_vel, track.t_swing, torch.zeros(2, dtype=torch.long), torch.zeros(2, 4))
        assert not out.in_fov[0] and not out.detected[0]
