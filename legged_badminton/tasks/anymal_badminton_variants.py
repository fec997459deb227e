"""The paper's baselines and ablations, each a small config over anymal_badminton (results in docs/results.md).

    anymal_badminton_fov_reward            "FOV Reward" (Fig. 4): an explicit keep-in-FOV reward replaces the
                                           perception-error reward, at the same scale
    anymal_badminton_gt_perception         "No Perception Behavior" (Fig. 4): the command is the true interception
                                           from the launch on, the actor observes the true shuttle, and no reward
                                           depends on what the camera sees: nothing to gain from perceiving
    anymal_badminton_ppo_penalty           "PPO + soft over-current penalty" (Fig. 7D): plain PPO, the 8 A fuse as
                                           a reward penalty instead of N-P3O's constraint
    anymal_badminton_critic_no_preemptive  Fig. 7A-B: the critic without the preemptive knowledge (t_hidden, the
                                           next command, targets remaining, T and T next)
    anymal_badminton_critic_no_enhanced    Fig. 7A-B: the critic without the enhanced sensor data; it reads the
                                           actor's noisy rows instead of their noiseless copies, and no sweet-spot
                                           state, racket facing or true command
    anymal_badminton_critic_symmetric      Fig. 7A-B: symmetric privileged training, actor and critic both read
                                           the critic's full (noiseless, privileged) group

Every variant trains and evaluates with the same code as the main task (``train.py --task <name>``,
``python -m legged_badminton.evaluation``); its runs go to ``logs/<name>/``.
"""

from __future__ import annotations

import dataclasses

from legged_badminton.envs.badminton import baseline_terms
from legged_badminton.envs.badminton.config import badminton_train_cfg
from legged_badminton.envs.base.config import ObsTermCfg, RewardTermCfg
from legged_badminton.envs.base.legged_env import LeggedEnv
from legged_badminton.envs.registry import register
from legged_badminton.errors import ConfigError
from legged_badminton.tasks import anymal_badminton as main_task

# the critic-only rows of table S2 that define the MDP but are unknown on hardware (the grey cells)
PREEMPTIVE_ROWS = ("hidden_times", "next_command", "target_flags")
# higher-quality versions of what the robot senses: noiseless copies of the shared rows + the sweet-spot state,
# the racket facing and the noiseless command
ENHANCED_ONLY_ROWS = ("ee_state_court", "racket_facing", "true_command")

# weight of the keep-in-FOV reward: the perception-error reward's (both are in [0, 1] per step over the same window)
FOV_REWARD_WEIGHT = 3.0
# soft over-current penalty [per A over the fuse, per second]: a 2 A excess for 50 ms costs 10, about a sixth of the
# largest swing-position reward (6400 x 0.01), enough to matter without swamping the task
OVER_CURRENT_PENALTY = -100.0


def _fov_reward_env_cfg():
    cfg = main_task.make_env_cfg()
    cfg.rewards["perception_error"] = dataclasses.replace(cfg.rewards["perception_error"], weight=0.0)
    cfg.rewards["shuttle_in_fov"] = RewardTermCfg(baseline_terms.shuttle_in_fov, weight=FOV_REWARD_WEIGHT)
    return cfg


def _gt_perception_env_cfg():
    cfg = main_task.make_env_cfg()
    cfg.commands["shuttle"] = dataclasses.replace(cfg.commands["shuttle"], perception="ground_truth")
    cfg.rewards["perception_error"] = dataclasses.replace(cfg.rewards["perception_error"], weight=0.0)
    cfg.observations["policy"].terms["shuttle_camera"] = ObsTermCfg(baseline_terms.true_shuttle_in_camera)
    return cfg


def _ppo_penalty_env_cfg():
    cfg = main_task.make_env_cfg()
    limit = cfg.constraints["arm_current"].limit
    cfg.constraints = {}
    cfg.rewards["arm_over_current"] = RewardTermCfg(baseline_terms.arm_over_current, weight=OVER_CURRENT_PENALTY,
                                                    params={"limit": limit})
    return cfg


def _drop_critic_rows(rows: tuple[str, ...]):
    def make():
        cfg = main_task.make_env_cfg()
        terms = cfg.observations["critic"].terms
        missing = [r for r in rows if r not in terms]
        if missing:
            raise ConfigError(f"observations.critic: rows {missing} to drop are not in the group {list(terms)}")
        for r in rows:
            del terms[r]
        return cfg

    return make


def _no_enhanced_env_cfg():
    cfg = main_task.make_env_cfg()
    shared = set(cfg.observations["policy"].terms)
    terms = cfg.observations["critic"].terms
    for r in [k for k in terms if k in shared or k in ENHANCED_ONLY_ROWS]:
        del terms[r]
    return cfg


def _train(name: str, constrained: bool = True, actor=None, critic=None):
    def make():
        cfg = badminton_train_cfg(name, constrained=constrained)
        if actor is not None:
            cfg.obs_groups["actor"] = list(actor)
        if critic is not None:
            cfg.obs_groups["critic"] = list(critic)
        return cfg

    return make


VARIANTS = {
    "anymal_badminton_fov_reward": (_fov_reward_env_cfg, _train("anymal_badminton_fov_reward")),
    "anymal_badminton_gt_perception": (_gt_perception_env_cfg, _train("anymal_badminton_gt_perception")),
    "anymal_badminton_ppo_penalty": (_ppo_penalty_env_cfg, _train("anymal_badminton_ppo_penalty", constrained=False)),
    "anymal_badminton_critic_no_preemptive": (_drop_critic_rows(PREEMPTIVE_ROWS),
                                              _train("anymal_badminton_critic_no_preemptive")),
    # the critic reads the actor's (noisy) rows and the remaining privileged ones
    "anymal_badminton_critic_no_enhanced": (_no_enhanced_env_cfg,
                                            _train("anymal_badminton_critic_no_enhanced", critic=("policy", "critic"))),
    "anymal_badminton_critic_symmetric": (main_task.make_env_cfg,
                                          _train("anymal_badminton_critic_symmetric", actor=("critic",),
                                                 critic=("critic",))),
}

for _name, (_env_cfg, _train_cfg) in VARIANTS.items():
    register(_name, LeggedEnv, _env_cfg, _train_cfg)
