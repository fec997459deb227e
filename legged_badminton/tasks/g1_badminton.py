"""g1_badminton: the badminton task on a Unitree G1 (supplement, "Potential Extensions to Other Robots": 23 DoF,
current limit removed, motor model from unitree_rl_gym, all other settings unchanged). Trained with plain PPO: with
the current limit removed there is no constraint for N-P3O.

What differs from anymal_badminton besides the robot, and why (docs/g1_badminton.md): the swing heights are measured
from the G1's pelvis and scaled to what its right arm reaches (the sweet spot reaches 1.92 m above the floor, the
pelvis stands at 0.78 m), the added base mass is scaled to its 3.8 kg pelvis, and a fall ends the episode when the
pelvis drops below 0.4 m."""

import dataclasses

from legged_badminton.envs.badminton.config import badminton_env_cfg, badminton_train_cfg
from legged_badminton.envs.badminton.swing_command import SwingRulesCfg
from legged_badminton.envs.base.legged_env import LeggedEnv
from legged_badminton.envs.registry import register
from legged_badminton.robots import g1

LEG_LINKS = [".*_(hip_pitch|hip_roll|hip_yaw|knee|ankle_pitch|ankle_roll)_link"]


def make_env_cfg():
    cfg = badminton_env_cfg(g1.robot_cfg(), impact_bodies=LEG_LINKS)
    swing = cfg.commands["swing"]
    cfg.commands["swing"] = dataclasses.replace(swing, rules=dataclasses.replace(swing.rules, height_above_base=(0.25, 0.95)))
    cfg.domain_rand.added_base_mass_range = (-1.0, 2.0)
    cfg.min_base_height = 0.4
    return cfg


def make_train_cfg():
    return badminton_train_cfg("g1_badminton", constrained=False)


register("g1_badminton", LeggedEnv, make_env_cfg, make_train_cfg)
