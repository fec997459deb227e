"""The paper suite's metric functions on hand-built data (no env): power, deflection, regions, value vs return,
intervals, training curves."""

import math

import numpy as np
import pytest
import torch

from legged_badminton.evaluation import metrics
from legged_badminton.evaluation.regions import court_regions, direction_of, grid_cells
from legged_badminton.perception.camera import CameraConfig, CameraModel, optical_mount_quat


def test_mechanical_power_sums_the_positive_joint_powers_numpy_and_torch():
    tau = np.array([[2.0, -3.0, 1.0], [0.0, 4.0, -1.0]])
    qd = np.array([[1.5, 2.0, -4.0], [9.0, 0.5, -2.0]])
    # row 0: 3, -6 -> 0, -4 -> 0 ; row 1: 0, 2, 2
    np.testing.assert_allclose(metrics.mechanical_power(tau, qd), [3.0, 4.0])
    torch.testing.assert_close(metrics.mechanical_power(torch.tensor(tau), torch.tensor(qd)),
                               torch.tensor([3.0, 4.0], dtype=torch.float64))


def test_normalized_power_is_the_window_mean_over_the_distance_and_drops_zero_distances():
    power = np.array([[10.0, 20.0, 30.0, 1000.0], [5.0, 5.0, 5.0, 5.0], [1.0, 1.0, 1.0, 1.0], [1.0, 2.0, 3.0, 4.0]])
    window = np.array([[1, 1, 1, 0], [1, 1, 1, 1], [1, 1, 1, 1], [0, 0, 0, 0]], dtype=bool)
    d = np.array([2.0, 0.5, 0.0, 1.0])
    phi = metrics.normalized_power(power, window, d, min_distance=0.05)
    assert phi[0] == pytest.approx(20.0 / 2.0)  # the step outside the window does not count
    assert phi[1] == pytest.approx(5.0 / 0.5)
    assert math.isnan(phi[2])  # zero target distance: left out (paper)
    assert math.isnan(phi[3])  # empty window


def _supplement_outgoing(v_in, v_racket, n):
    """The supplement's formulas written out step by step (independently of deflection.py)."""
    v_impact = v_in - v_racket
    v_racket_normal = np.dot(v_racket, n) * n
    v_shuttle_normal = np.dot(v_impact, n) * n
    return v_in - 2 * v_shuttle_normal + 2 * v_racket_normal


def test_deflection_error_matches_the_supplement_formula():
    v_in = np.array([-4.5, 0.0, -4.5])
    n_cmd = np.array([1.0, 0.0, 0.0])
    n_exec = np.array([math.cos(0.2), 0.0, math.sin(0.2)])
    v_cmd, v_exec = np.array([10.0, 0.0, 2.0]), np.array([8.0, 1.0, 1.0])
    want = np.linalg.norm(_supplement_outgoing(v_in, v_cmd, n_cmd) - _supplement_outgoing(v_in, v_exec, n_exec))
    got = metrics.deflection_errors(v_cmd[None], n_cmd[None], v_exec[None], n_exec[None])
    assert got.shape == (1,) and got[0] == pytest.approx(want)
    # a perfect swing has none, and the face's two sides are the same face
    assert metrics.deflection_errors(v_cmd[None], n_cmd[None], v_cmd[None], -n_cmd[None])[0] == pytest.approx(0.0)
    # hand-computed: same face, 2 m/s slower along the normal -> 4 x 2 = 8 m/s slower outgoing
    e = metrics.deflection_errors(np.array([[10.0, 0, 0]]), n_cmd[None], np.array([[8.0, 0, 0]]), n_cmd[None])
    assert e[0] == pytest.approx(8.0)


def test_discounted_return_from_the_end_restarts_at_episode_ends():
    r = np.array([[1.0, 1.0], [1.0, 1.0], [1.0, 1.0]])  # (steps, envs)
    d = np.array([[False, False], [False, True], [False, False]])
    g = metrics.discounted_return_from_end(r, d, gamma=0.5)
    np.testing.assert_allclose(g[:, 0], [1.75, 1.5, 1.0])  # no bootstrap after the last step
    np.testing.assert_allclose(g[:, 1], [1.5, 1.0, 1.0])  # the episode ends at step 1
    np.testing.assert_array_equal(metrics.first_episode_mask(d), [[True, True], [True, True], [True, False]])


def test_value_return_agreement():
    g = np.array([[1.0, 2.0], [3.0, 4.0]])
    perfect = metrics.value_return_agreement(g, g, np.ones_like(g, dtype=bool))
    assert perfect["mae"] == 0 and perfect["pearson_r"] == pytest.approx(1.0) and perfect["n"] == 4
    off = metrics.value_return_agreement(g + 1.0, g, np.array([[True, True], [True, False]]))
    assert off["n"] == 3 and off["mae"] == pytest.approx(1.0) and off["relative_mae"] == pytest.approx(1.0 / 2.0)


def test_wilson_interval_and_summaries():
    assert metrics.wilson_interval(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert metrics.wilson_interval(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert metrics.rate_summary(np.array([1, 1, 0, 1], dtype=bool))["rate"] == 0.75
    s = metrics.mean_summary(np.array([1.0, 3.0, np.nan, np.inf]))
    assert s["mean"] == 2.0 and s["n"] == 2 and s["n_missing"] == 2
    assert s["ci95"] == pytest.approx([2.0 - 1.959964 * math.sqrt(2) / math.sqrt(2), 2.0 + 1.959964])
    mean, std = metrics.column_mean_std(np.array([[1.0, np.nan], [3.0, np.nan]]))
    assert mean[0] == 2.0 and std[0] == pytest.approx(math.sqrt(2)) and np.isnan(mean[1])
    assert metrics.min_max(np.array([np.nan, 2.0, -1.0])) == {"min": -1.0, "max": 2.0}


def test_closest_approach():
    d = np.array([[0.5, 0.2, 0.3], [np.nan, 0.4, 0.1], [np.nan, np.nan, np.nan]])
    c = metrics.closest_approach(d, np.array([-0.01, 0.0, 0.01]))
    np.testing.assert_allclose(c["time"][:2], [0.0, 0.01])
    np.testing.assert_allclose(c["distance"][:2], [0.2, 0.1])
    assert np.isnan(c["time"][2])


def test_grid_cells_cover_the_robots_half_at_half_a_metre():
    cells = grid_cells((-3.0, 3.0), (-2.5, 2.5), 0.5)
    assert cells.shape == (13 * 11, 2)
    assert {tuple(c) for c in cells} >= {(0.0, 0.0), (-3.0, -2.5), (3.0, 2.5)}


def test_court_regions_from_the_camera_geometry():
    # a camera 0.7 m above the court centre looking along +x, pitched up 25 deg; FOV 80 x 52 deg: sees elevations
    # from -1 to +51 deg ahead
    cam = CameraModel(CameraConfig(hfov_deg=80.0, vfov_deg=52.0))
    quat = np.array(optical_mount_quat(25.0))
    pos = np.array([0.0, 0.0, 0.7])
    pts = np.array([[3.0, 0.0, 1.9],  # 22 deg up, straight ahead: in view
                    [0.5, 0.0, 1.9],  # 67 deg up: above the FOV, in front
                    [2.0, 2.5, 1.9],  # 51 deg to the side: beside the FOV
                    [-1.0, 0.0, 1.9],  # behind the camera
                    [0.0, 1.0, 1.9]])  # beside the camera, at its x: the shuttle passes over the robot
    assert court_regions(pts, pos, quat, cam).tolist() == ["a", "b", "b", "c", "c"]


def test_directions_of_fig3b():
    d = direction_of(np.array([[0.0, 0.0], [0.0, 1.5], [-1.0, 0.0], [1.0, -1.0], [1.0, 0.5]]))
    assert d == [("lateral", "longitudinal", "diagonal"), ("lateral",), ("longitudinal",), ("diagonal",), ()]


def test_training_curves_from_tensorboard_events(tmp_path):
    from torch.utils.tensorboard import SummaryWriter

    from legged_badminton.evaluation import training_curves

    for seed, scale in ((0, 1.0), (1, 3.0)):
        run = tmp_path / f"run{seed}"
        w = SummaryWriter(str(run))
        for it in range(300):
            w.add_scalar("Train/mean_reward", scale * min(it, 100), it)
            w.add_scalar("Swing/position_error", 0.5, it)
        w.close()
    out, series = training_curves.curves({"ours": [tmp_path / "run0", tmp_path / "run1"]})
    r = out["ours"]["reward"]
    assert r["seeds"] == 2 and r["iterations"] == 300
    assert r["final"] == pytest.approx(2.0 * 100)  # mean of the seeds, flat for the last 100 iterations
    # smoothed mean (window 50) first reaches 95 % of 200 once the raw ramp has been at 100 for a while
    assert 100 < r["iterations_to_95pct_final"] < 150
    assert out["ours"]["position_error"]["final"] == pytest.approx(0.5)
    its, mean, lo, hi = series["ours"]["reward"]
    assert (lo <= mean).all() and (mean <= hi).all() and len(its) == 300
    np.testing.assert_allclose(training_curves.smooth(np.array([1.0, 3.0, 5.0]), 2), [1.0, 2.0, 4.0])


def test_trial_windows_and_falls():
    """rollout._aggregate: the approach window runs from the launch to T, the swing window to the trial's end, and a
    fall takes the trial out from its step on (NaN series, failed at T if it falls before)."""
    from types import SimpleNamespace

    from legged_badminton.evaluation.rollout import _aggregate, _RoundBuffers

    env = SimpleNamespace(dt=0.1, env_origins=torch.zeros(2, 3), device="cpu")
    buf = _RoundBuffers(2, 6, 1, "cpu")  # 6 steps, T at step 4 (clock 0.4 s)
    buf.f["power"][:] = torch.arange(1.0, 7.0)  # step k records power k + 1
    buf.f["ee_step"][:] = 0.5
    buf.f["current"][:] = torch.tensor([1.0, 9.0, 2.0, 3.0, 4.0, 5.0])
    buf.alive[0] = True
    buf.alive[1] = torch.tensor([True, True, True, False, False, False])  # env 1 falls at step 4 (clock 0.4)
    start = {"t_launch": torch.tensor([0.2, 0.2]), "target": torch.tensor([[3.0, 4.0, 1.9], [0.0, 0.0, 1.9]]),
             "start_xy": torch.zeros(2, 2)}
    agg, series = _aggregate(env, buf, start, t_step=4)
    # env 0: launched from clock 0.2 (step index 1): approach = steps 1..3 (clock 0.2, 0.3, 0.4), powers 2, 3, 4
    assert agg["power_mean"][0].item() == pytest.approx(3.0) and agg["energy"][0].item() == pytest.approx(0.9)
    assert agg["racket_travel"][0].item() == pytest.approx(1.5)
    assert agg["arm_current_max"][0].item() == 9.0  # the swing window runs to the end of the trial
    assert not agg["fell"][0] and not agg["fell_in_trial"][0]
    # env 1 fell at T: the trial fails, its data stop at the fall
    assert bool(agg["fell"][1]) and agg["power_mean"][1].item() == pytest.approx(2.5)
    assert torch.isnan(series["dist"][1, 3:]).all() and not torch.isnan(series["dist"][1, :3]).any()
    assert torch.isnan(series["power"][0, 0]) and torch.isnan(series["power"][0, 4:]).all()  # outside the approach
    assert agg["start_distance"][0].item() == pytest.approx(5.0)
