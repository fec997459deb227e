"""Command terms: what the robot is told to do (a swing target, a shuttle to intercept), as small stateful terms.

A command term owns its targets and their life cycle, selected by mask over all envs (mjlab / Isaac Lab style)::

    reset(mask, rng)   new episode for the envs where ``mask`` is set
    update(rng)        once per control step, after the physics (resample when a target's time is up)
    log(stats)         this step's statistics (``StatBatch.add_mean(key, values, mask)``)
    debug_vis(...)     what playback draws for it (see legged_badminton.viewer)

Random numbers come from ``rng.take(k)`` (the env's seeded block, utils/random.py), never from a private generator,
and nothing reads the host, so the env's compiled stages trace through the terms. A term's state tensors are updated
in place (``x.copy_(torch.where(mask, new, x))``, never ``self.x = ...``): under CUDA graphs a rebound tensor would
live in the graph's output memory (envs/base/compile.py). Observation and reward functions read a term through the
env: ``env.command("swing")``.

The manager also keeps the commands' clock (``steps`` since each env's last reset, advanced before the terms update;
``time`` = steps x control dt): schedules are on this clock rather than on ``episode_length_buf``, which rsl-rl
randomizes at the start of training. Events compare integer steps, never float times.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from legged_badminton.errors import ConfigError


@dataclass
class CommandTermCfg:
    """Base of a command term's config. Subclasses name the term class that implements them (``term_class``)."""

    def term_class(self) -> type:
        raise NotImplementedError(f"{type(self).__name__} names no command term class")


class CommandTerm:
    """Base class. Subclasses implement ``reset``/``update`` (and optionally ``log``, ``debug_vis``)."""

    def __init__(self, cfg: CommandTermCfg, env, name: str):
        self.cfg, self.env, self.name = cfg, env, name
        self.num_envs, self.device = env.num_envs, env.device

    @property
    def time(self) -> torch.Tensor:
        """(N,) the commands' clock [s] (see module docstring)."""
        return self.env.command_manager.time

    @property
    def steps(self) -> torch.Tensor:
        """(N,) long: control steps since the env's last reset."""
        return self.env.command_manager.steps

    def reset(self, mask: torch.Tensor, rng) -> None:
        raise NotImplementedError

    def update(self, rng) -> None:
        raise NotImplementedError

    def log(self, stats) -> None:
        pass

    def debug_vis(self, vis, env_ids: list[int]) -> None:
        """Draw this command for the given envs with ``vis`` (a legged_badminton.viewer logger); none by default."""


class CommandManager:
    """The env's command terms, built, reset, updated and logged in the config's order (a term may read terms
    before it in that order)."""

    def __init__(self, cfgs: dict[str, CommandTermCfg], env):
        self.env = env
        env.command_manager = self  # terms built below look up the terms built before them
        self.steps = torch.zeros(env.num_envs, dtype=torch.long, device=env.device)
        self.terms: dict[str, CommandTerm] = {}
        for name, cfg in cfgs.items():
            if not isinstance(cfg, CommandTermCfg):
                raise ConfigError(f"env.commands.{name}: expected a CommandTermCfg, got {type(cfg).__name__}")
            self.terms[name] = cfg.term_class()(cfg, env, name)

    @property
    def time(self) -> torch.Tensor:
        return self.steps.float() * self.env.dt

    def __getitem__(self, name: str) -> CommandTerm:
        try:
            return self.terms[name]
        except KeyError:
            raise ConfigError(f"command {name!r} is not configured; commands: {list(self.terms)}") from None

    def __contains__(self, name: str) -> bool:
        return name in self.terms

    def reset(self, mask: torch.Tensor, rng) -> None:
        self.steps.masked_fill_(mask, 0)  # in place, as all the terms' state: CUDA graphs keep addresses
        for term in self.terms.values():
            term.reset(mask, rng)

    def update(self, rng) -> None:
        self.steps.add_(1)
        for term in self.terms.values():
            term.update(rng)

    def log(self, stats) -> None:
        for term in self.terms.values():
            term.log(stats)
