"""Forward kinematics of the robot description for deployment (MuJoCo, the same MJCF the policy was trained on).

The observation reads the racket's sweet spot and the perception reads the camera: on the robot both come from the
joint encoders and the base pose through the description's kinematics, computed here with MuJoCo's own
``mj_kinematics`` (the robot's computer needs no simulator). The description is checked against the sha256 the
policy was exported with.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import mujoco
import numpy as np

from legged_badminton.errors import InputError


class SiteKinematics:
    """World (court-frame) poses of named sites from the base pose and the joint positions (action order)."""

    def __init__(self, meta: dict, mjcf: str | Path | None = None):
        from legged_badminton.assets import robot_path

        robot = meta["robot"]
        path = Path(mjcf) if mjcf is not None else robot_path(robot["asset"])
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        if digest != robot["asset_sha256"]:
            raise InputError(f"kinematics: {path} is not the description the policy was exported with "
                             f"(sha256 {digest[:12]}..., policy {robot['asset_sha256'][:12]}...)")
        self.model = mujoco.MjModel.from_xml_path(str(path))
        self.data = mujoco.MjData(self.model)
        names = meta["action"]["joint_names"]
        try:
            self._qadr = np.array([self.model.jnt_qposadr[self.model.joint(n).id] for n in names])
        except KeyError as e:
            raise InputError(f"kinematics: joint {e} of the policy is not in {path.name}") from None
        free = [j for j in range(self.model.njnt) if self.model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
        self._free = int(self.model.jnt_qposadr[free[0]]) if free else None
        self._sites = {}
        for key in ("ee_site", "camera_site"):
            name = robot.get(key)
            if name is None:
                continue
            sid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, name)
            if sid < 0:
                raise InputError(f"kinematics: site {name!r} ({key}) is not in {path.name}")
            self._sites[name] = sid
        self._quat = np.zeros(4)

    def site_poses(self, base_pos, base_quat, joint_pos) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """{site name: (position (3,), quaternion xyzw (4,))} for base position (3,) and quaternion xyzw (4,) in the
        court frame and joint positions (A,) in action order [rad]."""
        q = self.data.qpos
        if self._free is not None:
            x, y, z, w = np.asarray(base_quat, dtype=np.float64)
            q[self._free:self._free + 3] = base_pos
            q[self._free + 3:self._free + 7] = (w, x, y, z)  # MuJoCo's quaternions are wxyz
        q[self._qadr] = joint_pos
        mujoco.mj_kinematics(self.model, self.data)
        out = {}
        for name, sid in self._sites.items():
            mujoco.mju_mat2Quat(self._quat, self.data.site_xmat[sid])
            w, x, y, z = self._quat
            out[name] = (self.data.site_xpos[sid].copy(), np.array([x, y, z, w]))
        return out
