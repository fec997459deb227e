"""Reward terms of the badminton task (supplement "Training Rewards"). ``func(env, **params) -> (N,)``; the env
multiplies each by its weight and the control dt.

The three swing rewards are single-step: they fire at ``t_k = T`` only (``swing_event``) and score the racket's
state recorded by the swing command at that step against the *true* target. The regularization terms of the table
that are generic live in ``envs/base/mdp.py``.
"""

from __future__ import annotations

import torch

from legged_badminton.utils.math import yaw_from_quat


def ee_pos_tracking(env, sigma: float = 0.1, command: str = "swing", time_window_s: float = 0.0,
                    along_weight: float = 0.0) -> torch.Tensor:
    """delta(t - T) / (1 + d / sigma_p). The paper's d is ||p*_EE - p_EE|| at T (``time_window_s`` 0, the default).

    ``time_window_s`` > 0 (ours, off by default: docs/swing_timing.md, option 1) scores the racket's *path* instead:
    d is the distance from the target to the sweet spot's straight path p + v tau, |tau| <= time_window_s, through
    its position and velocity at T (:func:`path_distance`). A parked racket scores as in the paper; a fast one is not
    punished for passing the target a few milliseconds off T, the perceived time's error, which otherwise makes
    parking the optimum. ``along_weight`` keeps part of the miss along the path (1: about the paper's d)."""
    c = env.command(command)
    if time_window_s > 0.0:
        d = path_distance(c.swing_target_pos, c.swing_ee_pos, c.swing_ee_vel, time_window_s, along_weight)
    else:
        d = c.swing_pos_error
    return c.swing_event.float() / (1.0 + d / sigma)


def path_distance(target: torch.Tensor, pos: torch.Tensor, vel: torch.Tensor, window_s: float,
                  along_weight: float = 0.0) -> torch.Tensor:
    """sqrt(perp^2 + (along_weight * along)^2) for the closest point p + v tau* of the path p + v tau,
    |tau| <= window_s, to ``target``: perp its distance to the target, along = |v| |tau*| how far along the path it
    lies from p. (..., 3) inputs that broadcast. With along_weight 1 and tau* inside the window it is ||target - p||,
    by Pythagoras."""
    speed2 = (vel * vel).sum(-1)
    tau = (((target - pos) * vel).sum(-1) / speed2.clamp_min(1e-12)).clamp(-window_s, window_s)
    perp = torch.linalg.vector_norm(target - (pos + vel * tau[..., None]), dim=-1)
    along = torch.sqrt(speed2) * tau.abs()
    return torch.sqrt(perp * perp + (along_weight * along) ** 2)


def ee_orientation_tracking(env, sigma: float = 1.0, command: str = "swing") -> torch.Tensor:
    """delta(t - T) / (1 + S_C(n*, n)^2 / sigma), S_C the cosine distance 1 - cos between the commanded and the
    executed racket-face normal (the supplement's formula has no sigma: sigma = 1)."""
    c = env.command(command)
    dist = 1.0 - c.swing_normal_cos
    return c.swing_event.float() / (1.0 + dist * dist / sigma)


def ee_swing_velocity(env, sigma: float = 100.0, command: str = "swing") -> torch.Tensor:
    """delta(t - T) / (1 + ||v*_EE - v_EE||^2 / sigma_v) [sigma_v in (m/s)^2]."""
    c = env.command(command)
    return c.swing_event.float() / (1.0 + c.swing_vel_error * c.swing_vel_error / sigma)


def perception_error(env, command: str = "swing", shuttle: str = "shuttle") -> torch.Tensor:
    """1 / (1 + ||p_i - p*_i||): the interception estimated from the EKF state against the true one, every step a
    shuttle is to be intercepted and an estimate exists (dense; no estimate earns nothing)."""
    c, s = env.command(command), env.command(shuttle)
    est = s.perception.estimate
    err = torch.linalg.vector_norm(est.point - c.cur.pos, dim=-1)
    return (est.valid & c.cur.active).float() / (1.0 + err)


def face_the_net(env) -> torch.Tensor:
    """cos(yaw): 1 facing the net (+x of the court)."""
    return torch.cos(yaw_from_quat(env.base_quat))


def stand_still(env, sigma: float = 0.1, command: str = "swing") -> torch.Tensor:
    """exp(-|q - q*|_1 / (sigma N_joints)) while the env has no target (standing envs, and after the last swing)."""
    dev = torch.sum(torch.abs(env.joint_pos - env.default_joint_pos), dim=1) / env.num_actions
    return (~env.command(command).has_target).float() * torch.exp(-dev / sigma)
