"""Terms of the paper's baselines only (tasks/anymal_badminton_variants.py); the main task uses none of them.

* :func:`shuttle_in_fov` - the "FOV Reward" baseline's explicit reward for keeping the shuttle in the camera's FOV
  (instead of the perception-error reward).
* :func:`arm_over_current` - the soft over-current penalty of the "PPO" baseline (instead of N-P3O's constraint).
* :func:`true_shuttle_in_camera` - what the "No Perception Behavior" baseline observes instead of the camera's
  measurement: the ground-truth shuttle in the camera frame.
"""

from __future__ import annotations

import torch


def shuttle_in_fov(env, command: str = "swing", shuttle: str = "shuttle") -> torch.Tensor:
    """1 while the env has a target and its flying shuttle was inside the camera's FOV at the latest shutter.

    Bounded in [0, 1] per step and dense over the same window as the perception-error reward 1 / (1 + error) (from the
    shuttle's appearance until the swing), so the same weight gives it the same scale (the paper tuned the FOV reward
    "to a scale similar to" the perception reward)."""
    s = env.command(shuttle)
    return (s.last.in_fov & env.command(command).has_target).float()


def arm_over_current(env, limit: float = 8.0) -> torch.Tensor:
    """relu(|I_total| - limit) [A]: how far the arm's current is over the fuse (a penalty with a negative weight)."""
    return (env.arm_current.abs() - limit).clamp_min(0.0)


def true_shuttle_in_camera(env, command: str = "shuttle") -> torch.Tensor:
    """The true shuttle position in the camera's optical frame, whether in the FOV or not, and a "flying" flag: the
    same 4 rows as ``observations.shuttle_in_camera`` (measurement, detected), noiseless and always available."""
    s = env.command(command)
    p, _, flying = s.pool.lookup(s.cur, s.time)
    cam_pos, cam_quat, _ = s.camera_pose()
    p_cam = s.perception.camera.to_camera(p, cam_pos, cam_quat)
    f1 = flying.unsqueeze(-1)
    return torch.cat([torch.where(f1, p_cam, 0.0), f1.float()], dim=-1)
