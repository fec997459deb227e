"""Small anymal_badminton envs in the play config for the playback, export and deployment tests (built once per test
session: an env build takes 15-60 s on the CPU)."""

from __future__ import annotations

import dataclasses
import functools

import torch

from legged_badminton.envs import get_task
from legged_badminton.envs.badminton.config import with_trajectory_pool
from legged_badminton.envs.play_config import play_env_cfg


def small_play_cfg(n: int = 1, **swing):
    cfg = get_task("anymal_badminton").env_cfg()
    cfg.num_envs = n
    with_trajectory_pool(cfg, 256)
    cfg.commands["swing"] = dataclasses.replace(cfg.commands["swing"], **swing)
    return play_env_cfg(cfg)


@functools.cache
def badminton_play_env():
    """One world, always a target, the first swing 1.5 s after the reset (the shuttle flies from ~0.3 s on)."""
    return get_task("anymal_badminton").env_class(small_play_cfg(1, standing_ratio=0.0, first_swing_s=(1.5, 1.5)),
                                                  device="cpu")


def runner_for(env, seed: int = 0):
    """An untrained rsl-rl runner of the task's train config on ``env`` (random weights, seeded)."""
    from rsl_rl.runners import OnPolicyRunner

    torch.manual_seed(seed)
    return OnPolicyRunner(env, get_task("anymal_badminton").train_cfg().to_rsl_rl(), None, device="cpu")
