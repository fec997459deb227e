"""The deployable artefact: one self-contained ONNX file with its metadata (and TorchScript), run outside the env by
onnxruntime from a robot state and the deployment perception pipeline, with the env's observations and actions."""

import json
import math
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import onnx
import pytest
import torch

from legged_badminton.deploy import PolicyController, export_policy, read_onnx_metadata, read_torchscript_metadata
from legged_badminton.deploy.perception import Shot
from legged_badminton.errors import InputError
from play_envs import badminton_play_env, runner_for

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    env = badminton_play_env()
    runner = runner_for(env, seed=3)
    out = tmp_path_factory.mktemp("exported")
    return env, runner, export_policy(runner, env, out, task="anymal_badminton", checkpoint="model_0.pt")


def test_onnx_is_one_file_with_the_metadata_a_deployment_needs(exported):
    env, _, ex = exported
    assert sorted(p.name for p in ex.onnx.parent.iterdir()) == ["policy.json", "policy.onnx", "policy.pt"]
    model = onnx.load(str(ex.onnx), load_external_data=False)
    assert model.graph.initializer and all(not t.external_data for t in model.graph.initializer)
    meta = read_onnx_metadata(ex.onnx)
    assert meta == json.loads(ex.metadata.read_text()) == read_torchscript_metadata(ex.torchscript)
    # observation: the policy group's terms in order, widths adding up to the graph's input
    terms = meta["observation"]["terms"]
    assert [t["name"] for t in terms] == list(env.cfg.observations["policy"].terms)
    assert terms[0]["slice"][0] == 0 and all(a["slice"][1] == b["slice"][0] for a, b in zip(terms, terms[1:]))
    assert terms[-1]["slice"][1] == meta["observation"]["dim"] == env.get_observations()["policy"].shape[1]
    assert meta["io"]["input"]["shape"] == [1, meta["observation"]["dim"]]
    by_name = {t["name"]: t for t in terms}
    assert by_name["joint_vel"]["training_noise"] == 0.5 and by_name["swing_command"]["func"].endswith(":swing_command")
    # action, control, drive
    act = meta["action"]
    assert act["joint_names"] == env.joint_names and len(act["scale"]) == len(act["offset"]) == env.num_actions
    assert np.allclose(act["offset"], env.default_joint_pos_np) and np.allclose(act["scale"], env.action_scale_np)
    assert meta["control"] == {"dt": env.dt, "decimation": env.cfg.sim.decimation, "physics_dt": env.cfg.sim.dt}
    assert np.allclose(meta["pd"]["stiffness"], env.actuators_resolved.kp)
    assert np.allclose(meta["pd"]["damping"], env.actuators_resolved.kd)
    # perception interface: the camera and its optical frame, the pipeline rules, the swing heights trained on
    per = meta["perception"]
    assert per["camera"]["hfov_deg"] == 80.0 and per["camera"]["fps"] == 60.0
    assert per["pipeline"] == {"min_updates": 3, "hold_s": 2.0}
    lo, hi = per["swing_height_range"]
    assert math.isclose(lo, 0.62 + 0.9, abs_tol=1e-6) and math.isclose(hi, 0.62 + 1.4, abs_tol=1e-6)
    assert meta["provenance"]["task"] == "anymal_badminton" and meta["provenance"]["git"]["commit"]


def test_torchscript_and_onnx_compute_the_same_actions(exported):
    import onnxruntime as ort

    _, _, ex = exported
    obs = torch.randn(1, read_onnx_metadata(ex.onnx)["observation"]["dim"])
    jit = torch.jit.load(str(ex.torchscript))
    onnx_out = ort.InferenceSession(str(ex.onnx)).run(None, {"obs": obs.numpy()})[0]
    assert np.allclose(jit(obs).detach().numpy(), onnx_out, atol=1e-5)


def _copy_env_state(ctrl, env, shot_params):
    """The deployment state of env 0 (court frame): its state estimate, last action and perception."""
    o = env.env_origins[0]
    ctrl.set_robot_state(env.base_pos[0] - o, env.base_quat[0], env.base_lin_vel[0], env.base_ang_vel[0],
                         env.joint_pos[0], env.joint_vel[0])
    ctrl.state.actions = env.actions[:1].clone()
    shuttle = env.command("shuttle")
    est = shuttle.perception.estimate
    t_now = float(env.command("swing").time[0])
    cmd = None
    if bool(est.valid[0]) and bool(env.command("swing").cur.active[0]):
        cmd = SimpleNamespace(point=(est.point[0] - o).numpy(), shuttle_velocity=est.v_in[0].numpy(),
                              swing_time=float(est.time[0]))
    shot = Shot(float(shot_params[0]), float(shot_params[1]), float(shot_params[2]), math.degrees(shot_params[3]))
    ctrl.commands.set_interception(cmd, t_now, shot)
    last = shuttle.last
    if last is not None:  # the measurement the env delivered this step (camera frame at its shutter)
        ctrl.commands.shuttle.last = SimpleNamespace(p_cam_meas=last.p_cam_meas[:1], detected=last.detected[:1])
    return cmd is not None


def test_deployed_observations_and_actions_match_the_env(exported):
    """Roll the env with the trained graph; at several steps give the deployment side the same state (robot state,
    last action, the perceived interception) and compare what it builds and does with what the env observed and
    the policy did."""
    env, runner, ex = exported
    ctrl = PolicyController(ex.onnx)
    policy = runner.get_inference_policy("cpu")
    swing = env.command("swing")
    compared, with_command = 0, 0
    env.reset_idx(torch.tensor([0]))
    env._compute_observations()
    with torch.inference_mode():
        for step in range(150):
            obs = env.get_observations()
            if step % 15 == 0 or (bool(swing.obs_valid[0]) and with_command < 3):
                with_command += _copy_env_state(ctrl, env, swing.cur.params[0])
                mine = ctrl.observation.terms_of(ctrl.state)
                theirs = obs["policy"][0]
                for t in ctrl.meta["observation"]["terms"]:
                    a, b = t["slice"]
                    assert torch.allclose(mine[t["name"]][0], theirs[a:b], atol=2e-4), (step, t["name"])
                action = ctrl.policy(ctrl.observation(ctrl.state))
                assert np.allclose(action, policy(obs)[:1].numpy(), atol=1e-4), step
                compared += 1
            env.step(policy(obs))
    assert compared >= 10 and with_command >= 3, (compared, with_command)


def test_example_runs_the_policy_on_the_perception_pipeline(exported):
    """examples/deploy_policy.py: onnxruntime, the standing robot's kinematics, synthetic stereo frames through
    ShuttlePerceptionPipeline; the command appears and is the shuttle's true interception."""
    sys.path.insert(0, str(REPO / "examples"))
    try:
        import deploy_policy
    finally:
        sys.path.remove(str(REPO / "examples"))
    _, _, ex = exported
    log = deploy_policy.run(ex.onnx, seconds=0.8, verbose=False)
    assert log["steps"] == 80 and log["actions_finite"] and log["obs_dim"] == 82
    assert log["detections"] >= 10 and log["commands"] > 0 and log["first_command_s"] < 0.4
    assert log["interception_error_m"] < 0.15 and log["swing_time_error_s"] < 0.05


def test_bad_inputs_fail_with_one_line_typed_errors(exported, tmp_path):
    _, runner, ex = exported
    ctrl = PolicyController(ex.onnx)
    with pytest.raises(InputError, match="joint_pos must be 18 finite values"):
        ctrl.set_robot_state([0, 0, 0.6], [0, 0, 0, 1], [0] * 3, [0] * 3, [0.0] * 5, [0.0] * 18)
    with pytest.raises(InputError, match="unit quaternion"):
        ctrl.set_robot_state([0, 0, 0.6], [0, 0, 0, 2], [0] * 3, [0] * 3, [0.0] * 18, [0.0] * 18)
    with pytest.raises(InputError, match="before set_robot_state"):
        ctrl.step()
    with pytest.raises(InputError, match="expected 82 observation values"):
        ctrl.policy(np.zeros((1, 10), np.float32))
    runner.export_policy_to_onnx(str(tmp_path), "plain.onnx")  # rsl-rl's own export: no metadata
    with pytest.raises(InputError, match="no 'legged_badminton' metadata"):
        read_onnx_metadata(tmp_path / "plain.onnx")
    other = tmp_path / "robot.xml"
    other.write_text("<mujoco/>")
    with pytest.raises(InputError, match="not the description the policy was exported with"):
        PolicyController(ex.onnx, mjcf=other)
