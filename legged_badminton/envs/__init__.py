"""Environments and the task registry (tasks live in ``legged_badminton.tasks`` and register themselves)."""

from legged_badminton.envs.base.legged_env import LeggedEnv
from legged_badminton.envs.registry import get_task, register, registered_tasks

__all__ = ["LeggedEnv", "get_task", "register", "registered_tasks"]
