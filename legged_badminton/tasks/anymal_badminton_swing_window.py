"""anymal_badminton_swing_window: the paper's task with a timing-tolerant EE position reward (ours, an experiment).

The single-step position reward scores the sweet spot at the one control step T, so a racket that passes the
target at speed a few milliseconds off T (the perceived time's error: 2-6 ms median at T - dt) misses by
speed x error and loses more position reward than the velocity reward pays; parking at the target is then the
optimum, and the policy parks (docs/swing_timing.md, measurements and "Options, ranked", option 1). Here the
position reward scores the distance from the target to the racket's straight path within +-SWING_WINDOW_S of T
(``rewards.path_distance``); everything else, the Level I/II criteria included (distance at T), is the main task's.
"""

import dataclasses

from legged_badminton.envs.badminton.config import badminton_train_cfg
from legged_badminton.envs.base.legged_env import LeggedEnv
from legged_badminton.envs.registry import register
from legged_badminton.errors import ConfigError
from legged_badminton.tasks import anymal_badminton as main_task

# +-2 control steps: on the measured perception errors nearly all of +-30 ms's gain, the smaller departure
# (docs/swing_timing.md, "At 7832, and option 1 on the landscape")
SWING_WINDOW_S = 0.02
# the miss along the path is forgiven within the window; only the miss across it counts
ALONG_WEIGHT = 0.0
NAME = "anymal_badminton_swing_window"


def with_swing_window(cfg, window_s: float = SWING_WINDOW_S, along_weight: float = ALONG_WEIGHT):
    """``cfg`` with its ``ee_pos_tracking`` reward scored over the racket's path within +-window_s of T."""
    if not window_s > 0.0:
        raise ConfigError(f"rewards.ee_pos_tracking.params.time_window_s: expected > 0 s, got {window_s}")
    if not 0.0 <= along_weight <= 1.0:
        raise ConfigError(f"rewards.ee_pos_tracking.params.along_weight: expected 0..1, got {along_weight}")
    term = cfg.rewards["ee_pos_tracking"]
    cfg.rewards["ee_pos_tracking"] = dataclasses.replace(
        term, params={**term.params, "time_window_s": window_s, "along_weight": along_weight})
    return cfg


def make_env_cfg():
    return with_swing_window(main_task.make_env_cfg())


def make_train_cfg():
    return badminton_train_cfg(NAME, constrained=True)


register(NAME, LeggedEnv, make_env_cfg, make_train_cfg)
