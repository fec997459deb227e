import numpy as np
import pytest
import torch

from legged_badminton.perception import (CameraModel, ImageError, ShuttleFlightModel, ShuttlePerceptionPipeline,
                                         StereoRig, StereoShuttleDetector, predict_interception)
from legged_badminton.perception.synthetic_stereo import cluttered_background, render_stereo_pair

F64 = torch.float64


def _scene(seed):
    rig, rng = StereoRig(), np.random.default_rng(seed)
    cam = CameraModel()
    cp, cq = cam.pose(torch.tensor([0.0, 0.0, 0.55], dtype=F64), torch.tensor([0.0, 0, 0, 1], dtype=F64))
    bl = cluttered_background(rig, rng)
    br = np.roll(bl, -6, axis=1)  # far background: small disparity
    return rig, rng, cam, cp, cq, bl, br


def run_flight(p0, v0, seed=0, frames=70, miss_rate=0.1):
    rig, rng, cam, cp, cq, bl, br = _scene(seed)
    f = ShuttleFlightModel()
    P, _ = f.rollout(torch.tensor(p0, dtype=F64)[None], torch.tensor(v0, dtype=F64)[None], 1 / 600, 10 * frames)
    pipe = ShuttlePerceptionPipeline(rig)
    out = []
    for k in range(frames):
        pc = cam.to_camera(P[0, 10 * k], cp, cq).numpy()
        left, right = render_stereo_pair(rig, None if rng.random() < miss_rate else pc, bl, br, rng)
        t = 100.0 + k / 60
        out.append(pipe.process(left, right, t, cp.numpy(), cq.numpy(), t + rng.uniform(0.06, 0.16)))
    return out, pipe


def test_detector_finds_the_shuttle_over_clutter():
    rig, rng, *_, bl, br = _scene(1)
    det = StereoShuttleDetector(rig)
    for p in ([0.3, -0.5, 4.0], [-1.0, 0.2, 7.0], [0.5, 0.3, 2.0]):
        left, right = render_stereo_pair(rig, np.array(p), bl, br, rng)
        r = det.detect(left, right)
        assert r.reason == "ok"
        assert np.linalg.norm(r.p_cam - p) < 0.03 * p[2]
        # A window search around a (slightly wrong) predicted pixel gives the same answer; a wrong hint falls back.
        uv_l, uv_r = rig.project(np.array(p))
        near = det.detect(left, right, hint=(uv_l[0] + 6, uv_l[1] - 5, uv_r[0] + 6))
        far = det.detect(left, right, hint=(uv_l[0] + 200, uv_l[1], uv_r[0] + 200))
        assert np.allclose(near.p_cam, r.p_cam) and np.allclose(far.p_cam, r.p_cam)
    left, right = render_stereo_pair(rig, None, bl, br, rng)
    assert det.detect(left, right).p_cam is None  # distractors (orange hue 14, dark red) are not detected


def test_pipeline_interception_error_is_bounded():
    p0, v0 = [6.5, 0.3, 1.0], [-16.0, 0.5, 12.0]
    truth = predict_interception(torch.tensor(p0, dtype=F64), torch.tensor(v0, dtype=F64), 1.8)
    results, _ = run_flight(p0, v0)
    cmds = [(k, r.command) for k, r in enumerate(results) if r.command is not None]
    assert cmds and any(r.reason == "held" for r in results)
    k_first, first = cmds[0]
    assert k_first <= 10  # a command within ~0.17 s of first sight
    final = cmds[-1][1]
    err = np.linalg.norm(final.point - truth.point.numpy())
    t_err = abs(final.swing_time - 100.0 - truth.time.item())
    print(f"pipeline interception error: {err:.3f} m, swing-time error {t_err * 1e3:.1f} ms")
    assert err < 0.15 and t_err < 0.03
    # The held command is the last live one, counting down to the swing.
    held = [r.command for r in results if r.reason == "held"]
    assert held[-1].held and np.allclose(held[-1].point, final.point)


def test_trajectory_outside_the_service_area_is_not_qualified():
    # Short shuttle: lands inside the service area but crosses net height in front of the short service line.
    results, _ = run_flight([6.5, 0.0, 1.0], [-10.0, 0.0, 8.0], frames=30, miss_rate=0.0)
    assert all(r.command is None for r in results)
    assert any("service area" in r.reason for r in results)


def test_bad_frames_are_skipped_with_a_reason_and_do_not_touch_the_filter():
    rig, rng, cam, cp, cq, bl, br = _scene(2)
    pipe = ShuttlePerceptionPipeline(rig)
    left, right = render_stereo_pair(rig, np.array([0.2, -0.3, 5.0]), bl, br, rng)
    assert pipe.process(left, right, 1.0, cp.numpy(), cq.numpy()).measurement_used
    x, P, t_meas = pipe.ekf.x.clone(), pipe.ekf.P.clone(), pipe.ekf.t_meas.clone()
    bad = [
        (left, right, 1.0, cp.numpy(), cq.numpy(), "bad timestamp"),  # repeated
        (left, right, 0.5, cp.numpy(), cq.numpy(), "bad timestamp"),  # going back
        (left, right, float("nan"), cp.numpy(), cq.numpy(), "bad timestamp"),
        (left, right, 1.1, cp.numpy(), np.array([0.0, 0.0, 0.5, 0.5]), "camera pose"),  # |q| = 0.71
        (left, right, 1.1, np.array([np.nan, 0, 0]), cq.numpy(), "camera pose"),
        (np.zeros((0, 0, 3), np.uint8), right, 1.1, cp.numpy(), cq.numpy(), "left image"),
        (left, right[:100], 1.1, cp.numpy(), cq.numpy(), "right image"),
        (left.astype(np.float32), right, 1.1, cp.numpy(), cq.numpy(), "dtype"),
        (None, right, 1.1, cp.numpy(), cq.numpy(), "numpy array"),
    ]
    for l_img, r_img, t, pos, quat, why in bad:
        res = pipe.process(l_img, r_img, t, pos, quat)
        assert res.command is None and why in res.reason, res.reason
    assert pipe.process(left, right, 1.2, cp.numpy(), cq.numpy(), t_now=1.0).reason.startswith("bad timestamp")
    assert torch.equal(pipe.ekf.x, x) and torch.equal(pipe.ekf.P, P) and torch.equal(pipe.ekf.t_meas, t_meas)
    # The detector raises the typed error directly when used on its own.
    with pytest.raises(ImageError):
        StereoShuttleDetector(rig).detect(left[:, :, 0], right)
