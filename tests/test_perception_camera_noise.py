import json
import math

import numpy as np
import pytest
import torch

from legged_badminton.perception import CameraConfig, CameraModel, NoiseModelCoefficients, PerceptionNoiseModel
from legged_badminton.perception.__main__ import main as cli
from legged_badminton.perception.geometry import quat_from_axis_angle
from legged_badminton.perception.noise_model import (DEFAULT_CALIBRATION_PATH, SYNTHETIC_TRUTH, fit_noise_model,
                                                     generate_synthetic_calibration, load_calibration_records)

F64 = torch.float64


def test_camera_pose_and_fov_follow_the_base():
    cam = CameraModel(CameraConfig(mount_pos=(0.3, 0.0, 0.1), hfov_deg=80, vfov_deg=52))
    # Base at (1, 2, 0.5), yawed 90 deg left: the camera looks along map +y and sits 0.3 m along +y.
    q = quat_from_axis_angle(torch.tensor([0.0, 0, 1], dtype=F64), torch.tensor(math.pi / 2, dtype=F64))
    cp, cq = cam.pose(torch.tensor([[1.0, 2.0, 0.5]], dtype=F64), q[None])
    assert torch.allclose(cp, torch.tensor([[1.0, 2.3, 0.6]], dtype=F64), atol=1e-12)
    pitch = math.radians(20)
    ahead = cp + torch.tensor([[0.0, 5 * math.cos(pitch), 5 * math.sin(pitch)]], dtype=F64)  # on the optical axis
    assert torch.allclose(cam.to_camera(ahead, cp, cq), torch.tensor([[0.0, 0.0, 5.0]], dtype=F64), atol=1e-9)
    pts = torch.tensor([[4.0 * math.tan(math.radians(39)), 0, 4], [4.0 * math.tan(math.radians(41)), 0, 4],
                        [0, 4.0 * math.tan(math.radians(25)), 4], [0, 4.0 * math.tan(math.radians(27)), 4],
                        [0, 0, -4], [0, 0, 0.1]], dtype=F64)
    assert cam.in_fov(pts).tolist() == [True, False, True, False, False, False]


def test_line_of_sight_rate():
    r = torch.tensor([[0.0, 0.0, 5.0]], dtype=F64)
    zero = torch.zeros(1, 3, dtype=F64)
    w = torch.tensor([[0.0, 1.5, 0.0]], dtype=F64)  # camera turning about an axis perpendicular to r
    assert CameraModel.line_of_sight_rate(r, zero, zero, zero, w).item() == pytest.approx(1.5)
    assert CameraModel.line_of_sight_rate(r, zero, zero, zero, torch.tensor([[0, 0, 2.0]], dtype=F64)).item() \
        == pytest.approx(0.0)  # rolling about the line of sight does not move the image of the shuttle
    v = torch.tensor([[2.5, 0, 0]], dtype=F64)  # shuttle crossing at 2.5 m/s, 5 m away
    assert CameraModel.line_of_sight_rate(r, v, zero, zero, zero).item() == pytest.approx(0.5)


def test_noise_model_statistics_and_fov():
    coeffs = NoiseModelCoefficients(0.9, -0.05, -0.1, 0.01, 0.004, 0.01)
    model = PerceptionNoiseModel(coeffs, CameraModel())
    n = 20000
    p = torch.tensor([[0.0, 0.0, 4.0]], dtype=F64).expand(n, 3)
    w = torch.full((n,), 0.5, dtype=F64)
    det, meas = model.sample(p, w, torch.Generator().manual_seed(0))
    assert det.double().mean().item() == pytest.approx(0.9 - 0.2 - 0.05, abs=0.01)
    err = (meas[det] - p[det])
    assert err.std(dim=0).tolist() == pytest.approx([0.01 + 0.016 + 0.005] * 3, rel=0.03)
    assert torch.isnan(meas[~det]).all()
    behind = torch.tensor([[0.0, 0.0, -4.0]], dtype=F64).expand(1000, 3)
    assert not model.sample(behind, w[:1000], torch.Generator().manual_seed(1))[0].any()
    # Same generator seed -> same draws (reproducible training).
    a = model.sample(p[:10], w[:10], torch.Generator().manual_seed(5))[1]
    b = model.sample(p[:10], w[:10], torch.Generator().manual_seed(5))[1]
    assert torch.equal(torch.nan_to_num(a), torch.nan_to_num(b))


def test_fit_recovers_generator_truth_and_shipped_defaults_match_shipped_set():
    rec = generate_synthetic_calibration(seed=3, duration=60.0)
    c = fit_noise_model(rec).coefficients
    t = SYNTHETIC_TRUTH
    assert c.det_const == pytest.approx(t.det_const, abs=0.05) and c.det_dist == pytest.approx(t.det_dist, abs=0.01)
    assert c.det_angvel == pytest.approx(t.det_angvel, abs=0.03)
    assert c.std_const == pytest.approx(t.std_const, abs=0.003) and c.std_dist == pytest.approx(t.std_dist, abs=8e-4)
    assert c.std_angvel == pytest.approx(t.std_angvel, abs=2e-3)
    shipped = fit_noise_model(load_calibration_records(DEFAULT_CALIBRATION_PATH)).coefficients
    default = NoiseModelCoefficients.default()
    for k, v in default.__dict__.items():
        assert getattr(shipped, k) == pytest.approx(v, rel=1e-9, abs=1e-12)


def test_cli_fit_and_errors(tmp_path, capsys):
    out = tmp_path / "c.json"
    assert cli(["make-calibration", "--out", str(tmp_path / "r.npz"), "--duration", "20", "--seed", "1"]) == 0
    assert cli(["fit-noise", "--records", str(tmp_path / "r.npz"), "--out", str(out)]) == 0
    assert "det_dist" in json.loads(out.read_text())["coefficients"]
    capsys.readouterr()
    assert cli(["fit-noise", "--records", str(tmp_path / "missing.npz"), "--out", str(out)]) == 2
    np.savez(tmp_path / "bad.npz", t=np.arange(5.0))
    assert cli(["fit-noise", "--records", str(tmp_path / "bad.npz"), "--out", str(tmp_path / "x.json")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 2 and "missing field(s)" in err and "Traceback" not in err
    assert not (tmp_path / "x.json").exists()  # nothing half-written
    assert cli(["make-calibration", "--out", str(tmp_path / "nodir" / "r.npz")]) == 2


def test_geometry_helpers():
    from legged_badminton.perception import PoseError
    from legged_badminton.perception.geometry import check_pose, inv3x3, matrix_to_quat, quat_to_matrix
    g = torch.Generator().manual_seed(0)
    q = torch.randn(64, 4, generator=g, dtype=F64)
    q = q / q.norm(dim=-1, keepdim=True)
    q2 = matrix_to_quat(quat_to_matrix(q))
    assert torch.minimum((q2 - q).abs().amax(-1), (q2 + q).abs().amax(-1)).max() < 1e-12  # q and -q: same rotation
    r = quat_to_matrix(q)
    assert torch.allclose(r @ r.transpose(-1, -2), torch.eye(3, dtype=F64).expand(64, 3, 3), atol=1e-12)
    m = torch.randn(64, 3, 3, generator=g, dtype=F64)
    inv, det = inv3x3(m)
    assert torch.allclose(inv, torch.linalg.inv(m), atol=1e-8) and torch.allclose(det, torch.linalg.det(m))
    check_pose(torch.zeros(3, dtype=F64), torch.tensor([0.0, 0, 0, 1], dtype=F64))
    for bad_q in ([0.0, 0, 0, 0.9], [float("nan"), 0, 0, 1]):
        with pytest.raises(PoseError):
            check_pose(torch.zeros(3, dtype=F64), torch.tensor(bad_q, dtype=F64))
    with pytest.raises(PoseError):
        check_pose(torch.zeros(3, dtype=F64), torch.tensor([0.0, 0, 1], dtype=F64))
