"""Run an exported policy outside the env, the way the robot's computer would:

    python examples/deploy_policy.py logs/anymal_badminton/<run>/exported/policy.onnx [--seconds 2.5]

Everything the policy needs is read from ``policy.onnx``'s metadata (legged_badminton.deploy): the observation terms
and their order, scales and clips, the joints in action order, the default pose and action scale, the control rate,
the camera and the perception settings. Each control step (100 Hz):

    robot state  the state estimate (here: the robot standing still at its court position; on the robot, the
                 estimator) -> the description's kinematics (MuJoCo) give the sweet spot and the camera pose
    perception   a synthetic stereo stream (perception/synthetic_stereo.py: a shuttle over a cluttered background,
                 60 fps, 100 ms from shutter to result) into the deployment pipeline (ShuttlePerceptionPipeline:
                 detection, EKF, interception), whose command and detection become the swing and shuttle commands
    policy       the env's own observation terms on that state -> onnxruntime -> joint position targets for the
                 joint PD drives (their gains are in the metadata)

The robot does not move here (no simulator): the example shows the interface and the perception path; watching the
policy act is play.py's job.
"""

from __future__ import annotations

import math
import sys
from collections import deque
from pathlib import Path

if __package__ in (None, ""):  # run as a script: make the repository importable without installation
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np
import torch

from legged_badminton.deploy import PolicyController
from legged_badminton.errors import LeggedBadmintonError
from legged_badminton.perception import (EKFConfig, PipelineConfig, ShuttleFlightModel, ShuttlePerceptionPipeline,
                                         StereoRig, predict_interception)
from legged_badminton.perception.camera import CameraModel
from legged_badminton.perception.synthetic_stereo import cluttered_background, render_stereo_pair
from legged_badminton.utils.cli import Parser, add_flag

LATENCY_S = 0.10  # shutter -> pipeline result (the paper's robot: 60-160 ms)
SHUTTLE_P0 = (6.5, 0.3, 1.0)  # launch on the opponent's side, court frame [m]
SHUTTLE_V0 = (-16.0, 0.5, 12.0)  # [m/s]


def stereo_rig(meta: dict) -> StereoRig:
    """A 640-pixel-wide rectified pair with the policy's camera FOV (square pixels)."""
    cam = meta["perception"]["camera"]
    f = 320.0 / math.tan(math.radians(cam["hfov_deg"]) / 2)
    height = 2 * int(round(f * math.tan(math.radians(cam["vfov_deg"]) / 2)))
    return StereoRig(width=640, height=height, fx=f, fy=f, cx=319.5, cy=(height - 1) / 2)


def standing_state(meta: dict) -> dict:
    """The robot standing still at the court origin, facing the net (stands in for the state estimator)."""
    a = meta["action"]
    return dict(base_pos=[0.0, 0.0, meta["robot"]["init_height"]], base_quat=[0.0, 0.0, 0.0, 1.0],
                base_lin_vel=[0.0, 0.0, 0.0], base_ang_vel=[0.0, 0.0, 0.0], joint_pos=a["offset"],
                joint_vel=[0.0] * len(a["joint_names"]))


def run(policy_path: str | Path, seconds: float = 2.5, seed: int = 0, verbose: bool = True) -> dict:
    ctrl = PolicyController(policy_path)
    meta = ctrl.meta
    if "perception" not in meta:
        raise LeggedBadmintonError(f"{policy_path}: the policy's task has no shuttle perception (anymal_badminton has)")
    per = meta["perception"]
    swing_height = float(np.mean(per["swing_height_range"]))
    rig = stereo_rig(meta)
    pipeline = ShuttlePerceptionPipeline(rig, ekf_config=EKFConfig(**per["ekf"]), config=PipelineConfig(
        swing_height=swing_height, min_updates=per["pipeline"]["min_updates"], hold_time=per["pipeline"]["hold_s"]))
    rng = np.random.default_rng(seed)
    background = cluttered_background(rig, rng)
    backgrounds = (background, np.roll(background, -6, axis=1))  # a far background: small disparity
    flight = ShuttleFlightModel()
    sub = 600  # the true flight at 600 Hz
    p_true, _ = flight.rollout(torch.tensor(SHUTTLE_P0, dtype=torch.float64)[None],
                               torch.tensor(SHUTTLE_V0, dtype=torch.float64)[None], 1 / sub, int(seconds * sub) + 1)
    truth = predict_interception(torch.tensor(SHUTTLE_P0, dtype=torch.float64),
                                 torch.tensor(SHUTTLE_V0, dtype=torch.float64), swing_height)

    dt, fps = ctrl.dt, per["camera"]["fps"]
    frames, next_shutter = deque(), 0.0
    log = {"steps": 0, "frames": 0, "detections": 0, "first_command_s": None, "commands": 0, "actions_finite": True,
           "obs_dim": ctrl.observation.dim, "num_actions": len(meta["action"]["joint_names"])}
    last_cmd, reason = None, "no frame yet"
    for k in range(int(round(seconds / dt))):
        t = (k + 1) * dt
        ctrl.set_robot_state(**standing_state(meta))
        cam_pos, cam_quat = ctrl.camera_pose()
        while next_shutter <= t:  # frames shuttered during this step, posed as the camera is now
            i = min(int(round(next_shutter * sub)), p_true.shape[1] - 1)
            p_cam = CameraModel.to_camera(p_true[0, i], torch.as_tensor(cam_pos), torch.as_tensor(cam_quat)).numpy()
            left, right = render_stereo_pair(rig, p_cam if p_true[0, i, 2] > 0 else None, *backgrounds, rng)
            frames.append((next_shutter, left, right, cam_pos, cam_quat))
            next_shutter += 1.0 / fps
        results = []
        while frames and frames[0][0] + LATENCY_S <= t + 1e-9:  # results available now, oldest first
            ts, left, right, cp, cq = frames.popleft()
            res = pipeline.process(left, right, ts, cp, cq, t)
            results.append((res, cp, cq))
            log["frames"] += 1
            log["detections"] += res.detection is not None
            reason = res.reason
            if res.command is not None:
                last_cmd = res.command
        ctrl.perceive(t, results)
        targets = ctrl.step()
        log["steps"] += 1
        log["actions_finite"] &= bool(np.isfinite(targets).all())
        if bool(ctrl.commands.swing.obs_valid[0]):
            log["commands"] += 1
            if log["first_command_s"] is None:
                log["first_command_s"] = t
        if verbose and (k % 25 == 0 or log["first_command_s"] == t):
            sw = ctrl.commands.swing
            told = (f"interception {np.round(sw.obs_pos[0].numpy(), 2)} in {float(sw.obs_time[0]):.2f} s"
                    if bool(sw.obs_valid[0]) else "no command")
            print(f"t={t:5.2f} s  perception: {reason:<42s} {told:<45s} |targets - default| max "
                  f"{np.abs(targets - np.asarray(meta['action']['offset'])).max():.3f} rad")
    if last_cmd is not None:
        log["interception_error_m"] = float(np.linalg.norm(last_cmd.point - truth.point.numpy()))
        log["swing_time_error_s"] = float(abs(last_cmd.swing_time - float(truth.time)))
    if verbose:
        print(", ".join(f"{k}: {round(v, 4) if isinstance(v, float) else v}" for k, v in log.items()))
    return log


def main(argv=None) -> dict:
    p = Parser(description=__doc__.split("\n\n")[0])
    p.add_argument("policy", help="policy.onnx exported by play.py (logs/<task>/<run>/exported/policy.onnx)")
    add_flag(p, "--seconds", type=float, default=2.5, help="length of the run [s]")
    add_flag(p, "--seed", type=int, default=0)
    args = p.parse_args(argv)
    return run(args.policy, args.seconds, args.seed)


if __name__ == "__main__":
    try:
        main()
    except LeggedBadmintonError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
