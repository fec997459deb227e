"""Tracking rewards of the velocity command and the base-motion penalties that go with them (legged_gym's forms)."""

from __future__ import annotations

import re

import torch

from legged_badminton.errors import ConfigError


def track_lin_vel_xy_exp(env, sigma: float = 0.5, command: str = "velocity") -> torch.Tensor:
    """exp(-|v_xy - v*_xy|^2 / sigma^2), base frame."""
    err = torch.sum((env.base_lin_vel[:, :2] - env.command(command).command[:, :2]) ** 2, dim=1)
    return torch.exp(-err / sigma**2)


def track_ang_vel_z_exp(env, sigma: float = 0.5, command: str = "velocity") -> torch.Tensor:
    """exp(-(ω_z - ω*_z)^2 / sigma^2)."""
    err = (env.base_ang_vel[:, 2] - env.command(command).command[:, 2]) ** 2
    return torch.exp(-err / sigma**2)


def lin_vel_z_l2(env) -> torch.Tensor:
    return env.base_lin_vel[:, 2] ** 2


def ang_vel_xy_l2(env) -> torch.Tensor:
    return torch.sum(env.base_ang_vel[:, :2] ** 2, dim=1)


def _joint_mask(env, patterns: tuple[str, ...]) -> torch.Tensor:
    """(a,) 1.0 for the joints matching one of ``patterns`` (each must match one), cached on the env."""
    cache = env.__dict__.setdefault("_joint_mask_cache", {})
    if patterns not in cache:
        hit = [False] * len(env.joint_names)
        for p in patterns:
            matches = [i for i, j in enumerate(env.joint_names) if re.fullmatch(p, j)]
            if not matches:
                raise ConfigError(f"joint_deviation_l1: pattern {p!r} names no joint; joints: {env.joint_names}")
            for i in matches:
                hit[i] = True
        cache[patterns] = torch.tensor(hit, dtype=torch.float32, device=env.device)
    return cache[patterns]


def joint_deviation_l1(env, joints: tuple[str, ...]) -> torch.Tensor:
    """sum |q - q_default| over the joints matching ``joints`` (regexes): holds e.g. the arm still while walking."""
    return torch.sum(torch.abs(env.joint_pos - env.default_joint_pos) * _joint_mask(env, tuple(joints)), dim=1)
