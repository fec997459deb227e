"""play.py on anymal_badminton: the .rrd, read back with rerun's own reader, shows the robot's geometry and the
terrain (Newton's viewer), the court and net, the shuttle and its trail, the detections, the EKF state and its
predicted path, the told and the true interception with the racket velocity and face normal, the camera frustum with
the task's FOV, and the time series (rewards, arm current against its 8 A limit, perception error)."""

import math

import pytest
import torch

from play_envs import badminton_play_env, runner_for
from rrd_reading import Recording

# seed 46: the first shuttle of env 0 is launched 0.67 s after the reset (swing at 2.15 s); it is detected from frame
# 82 on, filtered from 83 and commanded from 87 (the default seed's shuttle flies from 1.5 s on: ~300 frames)
SEED, STEPS = 46, 110


@pytest.fixture(scope="module")
def played(tmp_path_factory):
    """play.py with a standing policy (an untrained actor whose output layer is zero: actions 0)."""
    from legged_badminton.play import main as play_main

    logs = tmp_path_factory.mktemp("logs")
    runner = runner_for(badminton_play_env())
    last = [m for m in runner.alg.actor.mlp.modules() if isinstance(m, torch.nn.Linear)][-1]
    torch.nn.init.zeros_(last.weight)
    torch.nn.init.zeros_(last.bias)
    run = logs / "anymal_badminton" / "standing"
    run.mkdir(parents=True)
    runner.save(str(run / "model_0.pt"))
    out = play_main(["--task", "anymal_badminton", "--device", "cpu", "--num_envs", "1", "--steps", str(STEPS), "--seed", str(SEED),
                     "--logs_root", str(logs), "--load_run", run.name])
    return out, Recording(out["rrd"])


def test_robot_geometry_and_terrain_come_from_the_model(played):
    _, rec = played
    shapes = [e for e in rec.entities if e.startswith("/model/shapes/")]
    assert len(shapes) >= 10, shapes  # the robot's shape batches (boxes, capsules, cylinders, spheres) and terrain
    for e in shapes:
        assert rec.has(e, "Mesh3D") and rec.has(e, "InstancePoses3D")
        assert rec.temporal_rows[e] >= STEPS  # posed every frame
    assert any(e.startswith("/geometry/heightfield") for e in rec.entities)  # the terrain's mesh


def test_court_shuttle_perception_and_targets_are_drawn(played):
    _, rec = played
    e = "/env_0/shuttle"
    for static in ("court", "court/lines", "court/net", "court/floor"):
        assert f"{e}/{static}" in rec.static, static
    for path, archetype in ((f"{e}/shuttle", "Points3D"), (f"{e}/shuttle_trail", "LineStrips3D"),
                            (f"{e}/detections", "Points3D"), (f"{e}/ekf/state", "Points3D"),
                            (f"{e}/ekf/predicted_path", "LineStrips3D"),
                            ("/env_0/swing/told/interception", "Points3D"),
                            ("/env_0/swing/told/racket_velocity", "Arrows3D"),
                            ("/env_0/swing/told/face_normal", "Arrows3D"),
                            ("/env_0/swing/true/interception", "Points3D"),
                            ("/env_0/swing/racket/sweet_spot", "Points3D")):
        assert rec.has(path, archetype) and rec.temporal_rows[path] > 0, path
    # the camera frustum: posed every frame, with the task's field of view
    from legged_badminton.envs import get_task

    cfg = get_task("anymal_badminton").env_cfg().commands["shuttle"]
    assert rec.temporal_rows[f"{e}/camera"] >= STEPS
    (k,) = rec.values(f"{e}/camera", "Pinhole:image_from_camera")[0]
    ((w, h),) = rec.values(f"{e}/camera", "Pinhole:resolution")[0]
    assert math.isclose(math.degrees(2 * math.atan(w / 2 / k[0])), cfg.camera_hfov_deg, abs_tol=0.01)
    assert math.isclose(math.degrees(2 * math.atan(h / 2 / k[4])), cfg.camera_vfov_deg, abs_tol=0.01)


def test_time_series_and_layout(played):
    _, rec = played
    for series in ("/series/reward/total/env_0", "/series/reward_terms/env_0", "/series/arm_current/env_0",
                   "/series/arm_current/limit", "/series/perception_error/env_0"):
        assert rec.temporal_rows[series] > 0, series
    assert {v[0] for v in rec.values("/series/arm_current/limit", "Scalars:scalars")} == {8.0}
    assert len(rec.values("/series/reward_terms/env_0", "Scalars:scalars")[0]) == len(
        get_reward_terms())  # one series per reward term
    assert rec.blueprints  # the 3-D view beside the time-series plots


def get_reward_terms():
    from legged_badminton.envs import get_task

    return [k for k, t in get_task("anymal_badminton").env_cfg().rewards.items() if t.weight != 0]


def test_null_viewer_records_nothing(tmp_path):
    from legged_badminton.errors import ConfigError
    from legged_badminton.viewer import NullRecorder, open_recorder

    env = badminton_play_env()
    assert isinstance(open_recorder(env, "null", tmp_path / "x.rrd", [0]), NullRecorder)
    assert not (tmp_path / "x.rrd").exists()
    with pytest.raises(ConfigError, match="record_envs"):
        open_recorder(env, "rerun", tmp_path / "x.rrd", [3])
