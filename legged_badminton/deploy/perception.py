"""The deployment perception pipeline's output as the commands the policy's observation reads.

``ShuttlePerceptionPipeline`` (``perception/pipeline.py``) is the single implementation of perception on the
robot: stereo frames in, an interception command (point, shuttle velocity, swing time) out. This module only turns
its results into what the training env's swing and shuttle command terms expose to the observation terms:

* swing: ``obs_pos, obs_vel, obs_normal, obs_time, obs_valid`` - the interception point, and the racket velocity and
  face normal at it from the same swing rule the env uses (``swing_rule``, with the shot the game chooses);
* shuttle: ``last.p_cam_meas, last.detected`` - the measurement delivered this control step, in the camera's
  optical frame at its shutter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import torch

from legged_badminton.errors import InputError
from legged_badminton.perception.geometry import inverse_transform_points


@dataclass(frozen=True)
class Shot:
    """Where the hit should go (the swing rule's parameters; the training draws them from the task's ranges)."""

    speed: float  # commanded racket speed [m/s]
    aim_x: float  # aim point on the opponent's half, court frame [m]
    aim_y: float
    elevation_deg: float  # of the outgoing direction above the horizontal

    @classmethod
    def middle(cls, meta: dict, swing: str = "swing") -> "Shot":
        """The middle of the ranges the policy was trained on."""
        rules = meta["command_settings"][swing]["rules"]
        mid = {k: 0.5 * (rules[k][0] + rules[k][1]) for k in ("speed", "aim_x", "aim_y", "elevation_deg")}
        return cls(**mid)

    def params(self) -> torch.Tensor:
        return torch.tensor([[self.speed, self.aim_x, self.aim_y, math.radians(self.elevation_deg)]])


class PerceivedCommands:
    """Swing and shuttle command views on a :class:`~legged_badminton.deploy.state.DeploymentState`, fed with the
    pipeline's results. ``hold_s``: a command is dropped when no frame result came for this long (camera silent)."""

    def __init__(self, state, hold_s: float, swing: str = "swing", shuttle: str = "shuttle"):
        self.hold_s = hold_s
        z = torch.zeros(1, 3)
        self.swing = SimpleNamespace(obs_pos=z, obs_vel=z, obs_normal=z, obs_time=torch.zeros(1),
                                     obs_valid=torch.zeros(1, dtype=torch.bool))
        self.shuttle = SimpleNamespace(last=SimpleNamespace(p_cam_meas=z, detected=torch.zeros(1, dtype=torch.bool)))
        state.set_command(swing, self.swing)
        state.set_command(shuttle, self.shuttle)
        self._command, self._last_result_t = None, -math.inf

    def update(self, t_now: float, shot: Shot, results=()) -> None:
        """One control step ending at ``t_now``: ``results`` are this step's ``(PipelineResult, cam_pos, cam_quat)``
        (the camera's optical-frame pose at each frame's shutter, as given to ``process``), oldest first."""
        detection = None
        for res, cam_pos, cam_quat in results:
            self._command, self._last_result_t = res.command, t_now
            if res.detection is not None:
                detection = (res.detection, cam_pos, cam_quat)
        if t_now - self._last_result_t > self.hold_s:
            self._command = None
        if detection is not None:
            z, cam_pos, cam_quat = (torch.as_tensor(np.asarray(x, dtype=np.float64)) for x in detection)
            p_cam = inverse_transform_points(cam_pos, cam_quat, z).float()[None]
            self.shuttle.last = SimpleNamespace(p_cam_meas=p_cam, detected=torch.ones(1, dtype=torch.bool))
        else:
            self.shuttle.last = SimpleNamespace(p_cam_meas=torch.zeros(1, 3), detected=torch.zeros(1, dtype=torch.bool))
        self.set_interception(self._command, t_now, shot)

    def set_interception(self, command, t_now: float, shot: Shot) -> None:
        """The swing command from an interception (``point`` (3,) court frame, ``shuttle_velocity`` (3,),
        ``swing_time`` on the same clock as ``t_now``), or no command (None)."""
        from legged_badminton.envs.badminton.swing_command import swing_rule

        if command is None:
            z = torch.zeros(1, 3)
            self.swing.obs_pos, self.swing.obs_vel, self.swing.obs_normal = z, z, z
            self.swing.obs_time = torch.zeros(1)
            self.swing.obs_valid = torch.zeros(1, dtype=torch.bool)
            return
        point = torch.as_tensor(np.asarray(command.point, dtype=np.float32)).reshape(1, 3)
        v_in = torch.as_tensor(np.asarray(command.shuttle_velocity, dtype=np.float32)).reshape(1, 3)
        if not (torch.isfinite(point).all() and torch.isfinite(v_in).all()):
            raise InputError("perception: the interception command is not finite")
        vel, normal = swing_rule(point, v_in, shot.params(), torch.zeros(1, 3))
        self.swing.obs_pos, self.swing.obs_vel, self.swing.obs_normal = point, vel, normal
        self.swing.obs_time = torch.tensor([max(float(command.swing_time) - t_now, 0.0)])
        self.swing.obs_valid = torch.ones(1, dtype=torch.bool)
