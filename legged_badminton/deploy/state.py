"""The robot as the env's observation terms see it, on the robot: a deployment-side state object.

The policy's observation is built by the very term functions it was trained with (``envs/base/mdp.py``,
``envs/badminton/observations.py``), called on this object instead of the env: it has the attributes they read
(batch of one, court frame = world frame, torch tensors), filled from the robot's state estimate, the description's
kinematics and the perception pipeline. A term that reads something not provided here fails naming it.
"""

from __future__ import annotations

import numpy as np
import torch

from legged_badminton.errors import InputError
from legged_badminton.utils.math import quat_rotate_inv


def _row(x, width: int, name: str) -> torch.Tensor:
    t = torch.as_tensor(np.asarray(x, dtype=np.float32)).reshape(1, -1)
    if t.shape[1] != width or not torch.isfinite(t).all():
        raise InputError(f"robot state: {name} must be {width} finite values, got {tuple(np.shape(x))} "
                         f"{'with non-finite values' if t.shape[1] == width else ''}".rstrip())
    return t


class DeploymentState:
    """What the observation terms read, for one robot. ``kinematics`` gives the site poses
    (:class:`~legged_badminton.deploy.kinematics.SiteKinematics`)."""

    num_envs = 1
    device = torch.device("cpu")

    def __init__(self, meta: dict, kinematics):
        act = meta["action"]
        self.meta, self.kinematics = meta, kinematics
        self.joint_names = list(act["joint_names"])
        self.num_actions = len(self.joint_names)
        self.default_joint_pos = torch.tensor([act["offset"]], dtype=torch.float32)
        self.action_scale = torch.tensor([act["scale"]], dtype=torch.float32)
        self.env_origins = torch.zeros(1, 3)  # on the robot the world is the court frame
        self.actions = torch.zeros(1, self.num_actions)  # the last action sent (the policy's last_action rows)
        self.gravity_w = torch.tensor([[0.0, 0.0, -1.0]])
        self._commands: dict = {}
        self._has_state = False

    # ---------------------------------------------------------------------------------------------- inputs
    def set_robot_state(self, base_pos, base_quat, base_lin_vel, base_ang_vel, joint_pos, joint_vel) -> None:
        """The state estimate: base position (court frame) and orientation (xyzw), base linear and angular velocity
        in the base frame, joint positions and velocities in action order."""
        a = self.num_actions
        rows = dict(base_pos=_row(base_pos, 3, "base_pos"), base_quat=_row(base_quat, 4, "base_quat"),
                    base_lin_vel=_row(base_lin_vel, 3, "base_lin_vel"),
                    base_ang_vel=_row(base_ang_vel, 3, "base_ang_vel"), joint_pos=_row(joint_pos, a, "joint_pos"),
                    joint_vel=_row(joint_vel, a, "joint_vel"))
        norm = float(rows["base_quat"].norm())
        if abs(norm - 1.0) > 1e-3:
            raise InputError(f"robot state: base_quat must be a unit quaternion (xyzw), |q| = {norm:.4f}")
        rows["base_quat"] = rows["base_quat"] / norm
        self.__dict__.update(rows)  # all or nothing: a bad value above leaves the previous state
        self.projected_gravity = quat_rotate_inv(self.base_quat, self.gravity_w)
        sites = self.kinematics.site_poses(self.base_pos[0].double().numpy(), self.base_quat[0].double().numpy(),
                                           self.joint_pos[0].double().numpy())
        robot = self.meta["robot"]
        for key, name in (("ee", robot.get("ee_site")), ("camera", robot.get("camera_site"))):
            if name in sites:
                pos, q = sites[name]
                setattr(self, f"{key}_pos_w", torch.tensor(pos[None], dtype=torch.float32))
                setattr(self, f"{key}_quat_w", torch.tensor(q[None], dtype=torch.float32))
        self._has_state = True

    def record_action(self, action) -> torch.Tensor:
        """The action sent this step (clipped as the env clips it): the next observation's ``last_action``."""
        clip = float(self.meta["action"]["clip"])
        self.actions = torch.clamp(_row(action, self.num_actions, "action"), -clip, clip)
        return self.actions

    def joint_targets(self) -> np.ndarray:
        """(A,) joint position targets of the last action: default pose + action scale x action [rad]."""
        return (self.default_joint_pos + self.action_scale * self.actions)[0].numpy()

    def set_command(self, name: str, view) -> None:
        self._commands[name] = view

    # ---------------------------------------------------------------------------------------------- read by terms
    def command(self, name: str):
        try:
            return self._commands[name]
        except KeyError:
            raise InputError(f"observation reads command {name!r}, which the deployment does not provide; "
                             f"provided: {list(self._commands)}") from None

    def __getattr__(self, name: str):  # only called for attributes that are not set
        if name.startswith("_") or name in ("kinematics", "meta"):
            raise AttributeError(name)
        if not self.__dict__.get("_has_state", False):
            raise InputError(f"robot state: {name} read before set_robot_state()")
        raise InputError(f"an observation term reads env.{name}, which the deployment state does not provide")
