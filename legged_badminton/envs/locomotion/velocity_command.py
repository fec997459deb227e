"""The base-velocity command: a planar velocity and a yaw rate in the base's yaw frame, redrawn at random intervals.

Velocities are uniform in their ranges; ``standing_ratio`` of the draws are zero (the robot must also learn to
stand). Every draw takes the same columns of the env's random block whatever the mask, so the stage traces.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from legged_badminton.envs.base.commands import CommandTerm, CommandTermCfg
from legged_badminton.envs.base.config import check_range
from legged_badminton.errors import ConfigError

Range = tuple[float, float]


@dataclass
class VelocityCommandCfg(CommandTermCfg):
    lin_vel_x: Range = (-1.0, 1.0)  # m/s, forward in the yaw frame
    lin_vel_y: Range = (-1.0, 1.0)  # m/s, left
    ang_vel_z: Range = (-1.0, 1.0)  # rad/s
    resample_s: Range = (4.0, 6.0)  # time between draws [s]
    standing_ratio: float = 0.1  # draws that are zero
    small_speed: float = 0.1  # m/s: planar commands slower than this are zeroed (legged_gym's 0.2 m/s rule, halved)

    def term_class(self) -> type:
        return VelocityCommand

    def __post_init__(self):
        where = "commands.velocity"
        check_range(f"{where}.lin_vel_x", self.lin_vel_x)
        check_range(f"{where}.lin_vel_y", self.lin_vel_y)
        check_range(f"{where}.ang_vel_z", self.ang_vel_z)
        check_range(f"{where}.resample_s", self.resample_s, 0.0)
        if not self.resample_s[0] > 0:
            raise ConfigError(f"{where}.resample_s: expected > 0 s, got {self.resample_s}")
        if not 0.0 <= self.standing_ratio <= 1.0:
            raise ConfigError(f"{where}.standing_ratio: expected in [0, 1], got {self.standing_ratio}")
        if not self.small_speed >= 0:
            raise ConfigError(f"{where}.small_speed: expected >= 0 m/s, got {self.small_speed}")


class VelocityCommand(CommandTerm):
    """``command`` (N, 3): commanded (v_x, v_y, ω_z); ``next_step`` (N,) the step of the next draw."""

    def __init__(self, cfg: VelocityCommandCfg, env, name: str):
        super().__init__(cfg, env, name)
        self.command = torch.zeros(self.num_envs, 3, device=self.device)
        self.next_step = torch.zeros(self.num_envs, dtype=torch.long, device=self.device)

    def _draw(self, mask: torch.Tensor, rng) -> None:
        cfg = self.cfg
        u = rng.take(5)
        lo = torch.tensor([cfg.lin_vel_x[0], cfg.lin_vel_y[0], cfg.ang_vel_z[0]], device=self.device)
        hi = torch.tensor([cfg.lin_vel_x[1], cfg.lin_vel_y[1], cfg.ang_vel_z[1]], device=self.device)
        cmd = lo + (hi - lo) * u[:, :3]
        slow = torch.linalg.vector_norm(cmd[:, :2], dim=-1) < cfg.small_speed
        cmd[:, :2] = cmd[:, :2] * (~slow).unsqueeze(-1)
        cmd = cmd * (u[:, 3] >= cfg.standing_ratio).unsqueeze(-1)
        interval = cfg.resample_s[0] + (cfg.resample_s[1] - cfg.resample_s[0]) * u[:, 4]
        steps = torch.round(interval / self.env.dt).long().clamp(min=1)
        # in place: CUDA graphs keep addresses (envs/base/compile.py)
        self.command.copy_(torch.where(mask.unsqueeze(-1), cmd, self.command))
        self.next_step.copy_(torch.where(mask, self.steps + steps, self.next_step))

    def reset(self, mask: torch.Tensor, rng) -> None:
        self._draw(mask, rng)

    def update(self, rng) -> None:
        self._draw(self.steps >= self.next_step, rng)

    def errors(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(N,) planar speed error [m/s] and yaw-rate error [rad/s], base frame."""
        env = self.env
        lin = torch.linalg.vector_norm(env.base_lin_vel[:, :2] - self.command[:, :2], dim=-1)
        return lin, torch.abs(env.base_ang_vel[:, 2] - self.command[:, 2])

    def log(self, stats) -> None:
        lin, ang = self.errors()
        moving = torch.linalg.vector_norm(self.command[:, :2], dim=-1) > 0
        stats.add_mean("Velocity/lin_vel_error", lin)
        stats.add_mean("Velocity/ang_vel_error", ang)
        stats.add_mean("Velocity/commanded_speed", torch.linalg.vector_norm(self.command[:, :2], dim=-1), moving)
        stats.add_mean("Velocity/base_speed", torch.linalg.vector_norm(self.env.base_lin_vel[:, :2], dim=-1), moving)


def velocity_command(env, command: str = "velocity") -> torch.Tensor:
    """Observation: the commanded (v_x, v_y, ω_z)."""
    return env.command(command).command
