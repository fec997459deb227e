"""The config a trained policy is watched and evaluated with (legged_gym's play): the training randomization off.

    env_cfg = play_env_cfg(spec.env_cfg())                 # noise, domain randomization and pushes off
    env_cfg = play_env_cfg(spec.env_cfg(), noise=True)     # ... but the policy's sensor noise on

What is turned off is what training adds on top of the task: the actor's observation noise (per term), the domain
randomization drawn per world (robot friction, added base mass, actuator dynamics and gains) and the pushes. The task
itself is unchanged, and so is its perception: the simulated camera with its noise model, latency and EKF is the
robot's sensor, not training noise (watching it fail is the point of a playback). The observation layout is unchanged
too (the actuator scales are pinned to 1, not removed), so every checkpoint of the task loads.
"""

from __future__ import annotations

import copy

from legged_badminton.envs.base.config import ActuatorRandCfg, EnvCfg
from legged_badminton.utils.cli import add_flag


def play_env_cfg(cfg: EnvCfg, *, noise: bool = False, domain_rand: bool = False, pushes: bool = False) -> EnvCfg:
    """A copy of ``cfg`` with observation noise (unless ``noise``), domain randomization (unless ``domain_rand``) and
    pushes (unless ``pushes``) off."""
    cfg = copy.deepcopy(cfg)
    if not noise:
        for group in cfg.observations.values():
            group.enable_noise = False
    dr = cfg.domain_rand
    if not domain_rand:
        dr.friction_range = None  # the terrain's configured friction, the robot's own
        dr.added_base_mass_range = None
        # the configured (identified) actuator dynamics: each randomized quantity drawn from (1, 1)
        dr.actuators = {group: ActuatorRandCfg(**{q: (1.0, 1.0) for q in ActuatorRandCfg.QUANTITIES
                                                  if getattr(r, q) is not None})
                        for group, r in dr.actuators.items()}
    if not pushes:
        dr.push_interval_s = None
    cfg.validate()
    return cfg


def add_play_cfg_args(parser) -> None:
    """The flags that turn the training randomization back on (play.py, evaluation)."""
    add_flag(parser, "--noise", action="store_true", help="keep the policy's observation noise (default: off)")
    add_flag(parser, "--domain_rand", action="store_true",
                        help="keep the domain randomization: friction, base mass, actuator dynamics (default: off)")
    add_flag(parser, "--pushes", action="store_true", help="keep the random pushes (default: off)")


def play_env_cfg_from_args(cfg: EnvCfg, args) -> EnvCfg:
    return play_env_cfg(cfg, noise=args.noise, domain_rand=args.domain_rand, pushes=args.pushes)
