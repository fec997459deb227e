"""anymal_reach: bring the racket's sweet spot to a target point at a commanded time, keeping balance.

The badminton skill without shuttle and perception. Each env gets a sequence of targets; a target is a point in
front of the robot and a swing time 1-2 s ahead. At the swing step (and only then) the tracking reward fires
(time-based single-step reward, as the paper's swing rewards). A fraction of envs (paper: 10 %) gets no target and
is rewarded for standing still in the default pose.
"""

from __future__ import annotations

import torch

from legged_badminton.envs.base.legged_env import LeggedEnv
from legged_badminton.utils.math import quat_from_yaw, quat_rotate, quat_rotate_inv, yaw_from_quat


class ReachEnv(LeggedEnv):
    def _build_buffers(self) -> None:
        super()._build_buffers()
        n, dev = self.num_envs, self.device
        t = self.cfg.task
        self.target_pos_w = torch.zeros(n, 3, device=dev)
        self.swing_step = torch.zeros(n, dtype=torch.long, device=dev)
        self.has_target = torch.zeros(n, dtype=torch.bool, device=dev)
        self.standing_env = torch.zeros(n, dtype=torch.bool, device=dev)
        self.targets_remaining = torch.zeros(n, device=dev)
        self.swing_event = torch.zeros(n, dtype=torch.bool, device=dev)
        self.swing_error = torch.zeros(n, device=dev)
        self._ranges = {k: torch.tensor(t[k], device=dev, dtype=torch.float32)
                        for k in ("target_x", "target_y", "target_z", "swing_time")}

    # ---------------------------------------------------------------------------------------------- commands
    def _sample_targets(self, mask: torch.Tensor, rng) -> None:
        """New target for the envs where ``mask`` is set: in the robot's yaw frame at its current position, swing
        time ahead of now (drawn for every env and selected by the mask: no host read)."""
        n, r = self.num_envs, self._ranges
        draw = rng.take(4)  # x, y, z, swing time

        def u(bounds, col):
            return bounds[0] + (bounds[1] - bounds[0]) * draw[:, col]

        local = torch.stack([u(r["target_x"], 0), u(r["target_y"], 1), torch.zeros(n, device=self.device)], -1)
        yaw_q = quat_from_yaw(yaw_from_quat(self.base_quat))
        p = self.base_pos + quat_rotate(yaw_q, local)
        p[:, 2] = self.terrain_height(p[:, :2]) + u(r["target_z"], 2)
        self.target_pos_w.copy_(torch.where(mask[:, None], p, self.target_pos_w))
        steps = torch.round(u(r["swing_time"], 3) / self.dt).long().clamp(min=1)
        self.swing_step.copy_(torch.where(mask, self.episode_length_buf + steps, self.swing_step))

    def _task_reset(self, mask: torch.Tensor, rng) -> None:
        standing = rng.take1() < self.cfg.task["standing_ratio"]
        self.standing_env.copy_(torch.where(mask, standing, self.standing_env))
        self.has_target.copy_(torch.where(mask, ~standing, self.has_target))
        self.targets_remaining.copy_(torch.where(
            mask, torch.where(standing, 0.0, float(self.cfg.task["targets_per_episode"])), self.targets_remaining))
        self.swing_event = self.swing_event & ~mask  # a new tensor: the step's swings stay readable (swing_results)
        self._sample_targets(mask, rng)

    def _task_post_physics(self, rng) -> None:
        # a swing time already in the past (the runner randomizes episode_length_buf at start): re-command
        self._sample_targets(self.has_target & (self.swing_step < self.episode_length_buf), rng)
        self.swing_event = self.has_target & (self.episode_length_buf == self.swing_step)
        self.swing_error = torch.norm(self.ee_pos_w - self.target_pos_w, dim=-1)
        self.targets_remaining -= self.swing_event.float()
        last = self.swing_event & (self.targets_remaining <= 0)
        self.has_target &= ~last
        self._sample_targets(self.swing_event & ~last, rng)

    def _task_log(self, stats) -> None:
        self._step_swings = (self.swing_error, self.swing_event)  # before this step's resets
        stats.add_mean("Task/reach_error", self.swing_error, self.swing_event)
        stats.add_mean("Task/success_rate", self.swing_error < self.cfg.task["success_radius"], self.swing_event)

    def swing_results(self) -> torch.Tensor:
        """Reach errors [m] of the swings of this step (the sweet spot's distance to the target at the commanded
        time), for evaluation; reading them synchronizes with the device."""
        err, event = getattr(self, "_step_swings", (self.swing_error, self.swing_event))
        return err[event]

    # ---------------------------------------------------------------------------------------------- terms
    def time_to_swing(self) -> torch.Tensor:
        t = (self.swing_step - self.episode_length_buf).float() * self.dt
        return torch.where(self.has_target, t, torch.zeros_like(t))


# observation terms
def target_rel_ee_base(env: ReachEnv) -> torch.Tensor:
    """Target minus sweet spot, in the base frame (paper's swing-target observation); zero without a target."""
    rel = quat_rotate_inv(env.base_quat, env.target_pos_w - env.ee_pos_w)
    return rel * env.has_target.unsqueeze(-1)


def time_to_swing(env: ReachEnv) -> torch.Tensor:
    return env.time_to_swing().unsqueeze(-1)


def task_flags(env: ReachEnv) -> torch.Tensor:
    """Critic-only MDP information: has a target, targets remaining, standing env."""
    return torch.stack([env.has_target.float(), env.targets_remaining, env.standing_env.float()], dim=-1)


# reward terms
def ee_pos_tracking(env: ReachEnv, sigma: float = 0.1) -> torch.Tensor:
    """delta(t - T) / (1 + ||p* - p|| / sigma): fires on the swing step only."""
    return env.swing_event.float() / (1.0 + env.swing_error / sigma)


def stand_still(env: ReachEnv, sigma: float = 0.1) -> torch.Tensor:
    """exp(-|q - q*|_1 / (sigma N)) when the env has no target."""
    dev = torch.sum(torch.abs(env.joint_pos - env.default_joint_pos), dim=1) / env.num_actions
    return (~env.has_target).float() * torch.exp(-dev / sigma)
