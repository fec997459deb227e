"""Task registry: ``register(name, env_class, env_cfg, train_cfg)``; configs are factories, so each make is fresh."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from legged_badminton.errors import RegistryError


@dataclass(frozen=True)
class TaskSpec:
    name: str
    env_class: type
    env_cfg: Callable  # () -> EnvCfg
    train_cfg: Callable  # () -> TrainCfg


_REGISTRY: dict[str, TaskSpec] = {}


def register(name: str, env_class: type, env_cfg: Callable, train_cfg: Callable) -> None:
    if name in _REGISTRY:
        raise RegistryError(f"task {name!r} is already registered")
    for what, f in (("env_cfg", env_cfg), ("train_cfg", train_cfg)):
        if not callable(f):
            raise RegistryError(f"task {name!r}: {what} must be a config factory (callable), got {f!r}")
    _REGISTRY[name] = TaskSpec(name, env_class, env_cfg, train_cfg)


def registered_tasks() -> list[str]:
    return sorted(_REGISTRY)


def get_task(name: str) -> TaskSpec:
    try:
        return _REGISTRY[name]
    except KeyError:
        raise RegistryError(f"unknown task {name!r}; registered tasks: {', '.join(registered_tasks())}") from None
