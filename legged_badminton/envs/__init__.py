"""Environments and the task registry. Importing this package registers the built-in tasks."""

from legged_badminton.envs.anymal_badminton.badminton_env import BadmintonEnv
from legged_badminton.envs.anymal_badminton.config import make_env_cfg as _badminton_env_cfg
from legged_badminton.envs.anymal_badminton.config import make_train_cfg as _badminton_train_cfg
from legged_badminton.envs.anymal_reach.config import make_env_cfg as _reach_env_cfg
from legged_badminton.envs.anymal_reach.config import make_train_cfg as _reach_train_cfg
from legged_badminton.envs.anymal_reach.reach_env import ReachEnv
from legged_badminton.envs.base.legged_env import LeggedEnv
from legged_badminton.envs.registry import get_task, register, registered_tasks

register("anymal_reach", ReachEnv, _reach_env_cfg, _reach_train_cfg)
register("anymal_badminton", BadmintonEnv, _badminton_env_cfg, _badminton_train_cfg)

__all__ = ["BadmintonEnv", "LeggedEnv", "ReachEnv", "get_task", "register", "registered_tasks"]
