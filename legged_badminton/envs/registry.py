"""Task registry: ``register(name, env_class, env_cfg, train_cfg)``; configs are factories, so each make is fresh.

Tasks register themselves: every module of ``legged_badminton.tasks`` is imported on the first lookup, and so are
the ``legged_badminton.tasks`` entry points of installed packages (a task of another package needs no edit here).
"""

from __future__ import annotations

import importlib
import pkgutil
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
_discovered = False


def register(name: str, env_class: type, env_cfg: Callable, train_cfg: Callable) -> None:
    if name in _REGISTRY:
        raise RegistryError(f"task {name!r} is already registered")
    for what, f in (("env_cfg", env_cfg), ("train_cfg", train_cfg)):
        if not callable(f):
            raise RegistryError(f"task {name!r}: {what} must be a config factory (callable), got {f!r}")
    _REGISTRY[name] = TaskSpec(name, env_class, env_cfg, train_cfg)


def _discover() -> None:
    global _discovered
    if _discovered:
        return
    _discovered = True
    import legged_badminton.tasks as tasks

    for mod in pkgutil.iter_modules(tasks.__path__):
        importlib.import_module(f"{tasks.__name__}.{mod.name}")
    from importlib.metadata import entry_points

    for ep in entry_points(group="legged_badminton.tasks"):
        ep.load()


def registered_tasks() -> list[str]:
    _discover()
    return sorted(_REGISTRY)


def get_task(name: str) -> TaskSpec:
    _discover()
    try:
        return _REGISTRY[name]
    except KeyError:
        raise RegistryError(f"unknown task {name!r}; registered tasks: {', '.join(registered_tasks())}") from None
