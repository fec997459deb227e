"""The swing command as the suite measures it: the perception error at T is always the filter's.

Under a ground-truth command (Level I, the "No Perception Behavior" baseline) the task's swing command records a
perception error of 0, because nothing perceived enters the command. Fig. 4 compares exactly that baseline's
*filter* error with the others', so the suite's envs record |EKF estimate at T - true interception| for every policy
(inf without an estimate), whatever the command is made of. With the EKF command it is the task's own value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from legged_badminton.envs.badminton.swing_command import SwingCommand, SwingCommandCfg


@dataclass
class FilterErrorSwingCommandCfg(SwingCommandCfg):
    def term_class(self) -> type:
        return FilterErrorSwingCommand


class FilterErrorSwingCommand(SwingCommand):
    def _perception_error(self) -> torch.Tensor:
        est = self.source.perception.estimate
        err = torch.linalg.vector_norm(est.point_at_T - self.cur.pos, dim=-1)
        return torch.where(est.valid, err, torch.full_like(err, math.inf))
