"""A small constrained benchmark task: a 2-D point mass chasing targets under a speed limit.

Vectorized in torch (all envs in one tensor op per step), implements rsl-rl's ``VecEnv`` contract, runs on CPU
or CUDA. It mirrors the structure of the robot problem: a tracking reward that is earned faster by moving faster,
and a per-step state constraint (``|v| <= speed_limit``, standing in for ``|I_total| <= 8 A``) evaluated through
a ``ConstraintManager`` and reported in ``extras["costs"]``.

Dynamics: double integrator, ``v += a_max * clip(action, -1, 1) * dt``, ``p += v * dt`` (semi-implicit Euler).
A new target is drawn in a disc every ``target_period`` steps; episodes end by time-out only.
Reward per step: ``exp(-|p - target| / reward_length)`` minus ``soft_penalty_weight * sum(costs)`` (0 by default;
the "PPO + soft penalty" baseline sets it).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from tensordict import TensorDict
from rsl_rl.env import VecEnv

from legged_badminton.algorithms.constraints import ConstraintManager, ConstraintTermCfg
from legged_badminton.errors import ConfigError


def point_mass_speed(env: "PointMassSpeedEnv") -> torch.Tensor:
    """Constraint term: speed |v| [m/s] of the point mass, (num_envs,)."""
    return torch.linalg.vector_norm(env.vel, dim=-1)


def default_constraints() -> dict[str, ConstraintTermCfg]:
    return {"speed": ConstraintTermCfg(func=point_mass_speed, limit=1.0, kappa_init=1.0, kappa_max=1.0)}


@dataclass
class PointMassSpeedCfg:
    num_envs: int = 512
    dt: float = 0.05
    max_episode_length: int = 240
    target_period: int = 80
    """Steps between target changes (3 targets per episode by default)."""
    target_radius: float = 1.5
    accel_max: float = 4.0
    reward_length: float = 0.4
    soft_penalty_weight: float = 0.0
    constraints: dict[str, ConstraintTermCfg] = field(default_factory=default_constraints)

    def validate(self) -> None:
        for name in ("dt", "target_radius", "accel_max", "reward_length"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not value > 0:
                raise ConfigError(f"PointMassSpeedCfg.{name}: expected a positive number, got {value!r}")
        for name in ("num_envs", "max_episode_length", "target_period"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
                raise ConfigError(f"PointMassSpeedCfg.{name}: expected a positive int, got {value!r}")
        if not isinstance(self.soft_penalty_weight, (int, float)) or self.soft_penalty_weight < 0:
            raise ConfigError(
                f"PointMassSpeedCfg.soft_penalty_weight: expected a number >= 0, got {self.soft_penalty_weight!r}"
            )


class PointMassSpeedEnv(VecEnv):
    """Point mass target tracking with a speed constraint; observation groups ``policy`` (also used by critics)."""

    def __init__(self, cfg: PointMassSpeedCfg | None = None, device: str = "cpu", seed: int = 0) -> None:
        self.cfg = cfg if cfg is not None else PointMassSpeedCfg()
        self.cfg.validate()
        self.device = torch.device(device)
        self.num_envs = self.cfg.num_envs
        self.num_actions = 2
        self.max_episode_length = self.cfg.max_episode_length
        self.generator = torch.Generator(device=self.device).manual_seed(seed)
        self.constraint_manager = ConstraintManager(self.cfg.constraints, self.num_envs, self.device)

        n = self.num_envs
        self.pos = torch.zeros(n, 2, device=self.device)
        self.vel = torch.zeros(n, 2, device=self.device)
        self.target = torch.zeros(n, 2, device=self.device)
        self.episode_length_buf = torch.zeros(n, dtype=torch.long, device=self.device)
        # Bookkeeping of the task reward (without soft penalty) and costs for the benchmark curves.
        self._ep_return = torch.zeros(n, device=self.device)
        self._ep_cost = torch.zeros(n, self.constraint_manager.num_constraints, device=self.device)
        self._reset_stats()
        self._reset_envs(torch.ones(n, dtype=torch.bool, device=self.device))

    # -- helpers ---------------------------------------------------------------------------------------------------
    def _uniform_disc(self, count: int, radius: float) -> torch.Tensor:
        r = radius * torch.sqrt(torch.rand(count, generator=self.generator, device=self.device))
        phi = 2 * torch.pi * torch.rand(count, generator=self.generator, device=self.device)
        return torch.stack((r * torch.cos(phi), r * torch.sin(phi)), dim=-1)

    def _reset_envs(self, mask: torch.Tensor) -> None:
        # Masked writes instead of index lists: no host sync, same code path for any number of resets.
        m = mask.unsqueeze(-1)
        n = self.num_envs
        self.pos = torch.where(m, self._uniform_disc(n, self.cfg.target_radius), self.pos)
        self.vel = torch.where(m, torch.zeros_like(self.vel), self.vel)
        self.target = torch.where(m, self._uniform_disc(n, self.cfg.target_radius), self.target)
        self.episode_length_buf = torch.where(mask, torch.zeros_like(self.episode_length_buf), self.episode_length_buf)

    def _reset_stats(self) -> None:
        k = self.constraint_manager.num_constraints
        self.stat_steps = 0
        self.stat_violations = torch.zeros(k, device=self.device)
        self.stat_cost = torch.zeros(k, device=self.device)
        self.stat_done_return = torch.zeros((), device=self.device)
        self.stat_done_cost = torch.zeros(k, device=self.device)
        self.stat_done_count = torch.zeros((), device=self.device)

    def pop_stats(self) -> dict[str, float | list[float]]:
        """Statistics since the last call: per-step violation rate and cost, mean finished-episode return and cost."""
        steps = max(self.stat_steps, 1)
        count = self.stat_done_count.clamp_min(1.0)
        out = {
            "violation_rate": (self.stat_violations / steps).cpu().tolist(),
            "mean_cost": (self.stat_cost / steps).cpu().tolist(),
            "episodes": int(self.stat_done_count.item()),
            "episode_return": float((self.stat_done_return / count).item()),
            "episode_cost": (self.stat_done_cost / count).cpu().tolist(),
        }
        self._reset_stats()
        return out

    # -- VecEnv ----------------------------------------------------------------------------------------------------
    def get_observations(self) -> TensorDict:
        rel = self.target - self.pos
        phase = (self.episode_length_buf % self.cfg.target_period).float().unsqueeze(-1) / self.cfg.target_period
        policy = torch.cat((rel, self.vel, self.pos / self.cfg.target_radius, phase), dim=-1)
        return TensorDict({"policy": policy}, batch_size=[self.num_envs], device=self.device)

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        accel = self.cfg.accel_max * actions.to(self.device).clamp(-1.0, 1.0)
        self.vel = self.vel + accel * self.cfg.dt
        self.pos = self.pos + self.vel * self.cfg.dt
        self.episode_length_buf += 1

        dist = torch.linalg.vector_norm(self.target - self.pos, dim=-1)
        task_reward = torch.exp(-dist / self.cfg.reward_length)
        costs = self.constraint_manager.compute(self).clone()
        reward = task_reward - self.cfg.soft_penalty_weight * costs.sum(-1)

        # Bookkeeping (before resets so the last step of an episode counts).
        self._ep_return += task_reward
        self._ep_cost += costs
        self.stat_steps += self.num_envs
        self.stat_violations += (costs > 0).float().sum(0)
        self.stat_cost += costs.sum(0)

        time_outs = self.episode_length_buf >= self.max_episode_length
        done_f = time_outs.float()
        self.stat_done_return += (self._ep_return * done_f).sum()
        self.stat_done_cost += (self._ep_cost * done_f.unsqueeze(-1)).sum(0)
        self.stat_done_count += done_f.sum()
        self._ep_return *= 1.0 - done_f
        self._ep_cost *= 1.0 - done_f.unsqueeze(-1)

        # New target every target_period steps within an episode; full reset at time-out.
        new_target = (self.episode_length_buf % self.cfg.target_period == 0).unsqueeze(-1)
        self.target = torch.where(new_target, self._uniform_disc(self.num_envs, self.cfg.target_radius), self.target)
        self._reset_envs(time_outs)

        extras = {
            "time_outs": time_outs,
            "costs": costs,
            "log": self.constraint_manager.log_dict(),
        }
        return self.get_observations(), reward, time_outs, extras
