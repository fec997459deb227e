"""The badminton task as configuration, for any robot: commands, observations (table S2), rewards (table S1 and
the supplement's formulas), episode and randomization. A robot's task file calls :func:`badminton_env_cfg` with its
robot constants and overrides what differs (e.g. the ANYmal's arm-current constraint).

Paper rows and the choices where it is silent are listed in docs/anymal_badminton.md.
"""

from __future__ import annotations

import dataclasses
import math

from legged_badminton.envs.badminton import observations as obs
from legged_badminton.envs.badminton import rewards as rew
from legged_badminton.envs.badminton.shuttle_command import ShuttleCommandCfg
from legged_badminton.envs.badminton.swing_command import SwingCommandCfg
from legged_badminton.envs.base import mdp
from legged_badminton.envs.base.config import (DomainRandCfg, EnvCfg, InitStateCfg, NoiseCfg, ObsGroupCfg,
                                               ObsTermCfg, RewardTermCfg, RobotCfg)
from legged_badminton.rl.config import AlgorithmCfg, TrainCfg

STANDING_AFTER_LAST_SWING_S = 2.0  # the episode ends this long after the latest possible last swing


def policy_group() -> ObsGroupCfg:
    """The actor's observations: the 'shared' rows of table S2, with sensor noise per term."""
    return ObsGroupCfg(terms={
        "base_lin_vel": ObsTermCfg(mdp.base_lin_vel, noise=NoiseCfg(0.1)),
        "base_ang_vel": ObsTermCfg(mdp.base_ang_vel, noise=NoiseCfg(0.2)),
        "projected_gravity": ObsTermCfg(mdp.projected_gravity, noise=NoiseCfg(0.05)),
        "heading": ObsTermCfg(mdp.heading, noise=NoiseCfg(0.02)),
        "swing_command": ObsTermCfg(obs.swing_command, params={"parts": ("pos", "vel", "normal")},
                                    noise=NoiseCfg(0.01)),
        "command_valid": ObsTermCfg(obs.swing_command, params={"parts": ("valid",)}),
        "time_to_interception": ObsTermCfg(obs.time_to_interception),
        "joint_pos": ObsTermCfg(mdp.joint_pos_rel, noise=NoiseCfg(0.01)),
        "joint_vel": ObsTermCfg(mdp.joint_vel, noise=NoiseCfg(0.5)),
        "last_action": ObsTermCfg(mdp.last_action),
        "base_pos_court": ObsTermCfg(mdp.base_pos_court, noise=NoiseCfg(0.02)),
        "shuttle_camera": ObsTermCfg(obs.shuttle_in_camera),  # already noisy: the perception noise model
    })


def critic_group() -> ObsGroupCfg:
    """The critic's observations: noiseless copies of the shared rows (enhanced sensor data) + the critic-only rows
    of table S2 (preemptive knowledge: t_hidden, t_hidden_next, cmd_next, targets remaining, T, T next) + the true
    command (the noiseless version of the actor's cmd and t)."""
    shared = {k: ObsTermCfg(t.func, scale=t.scale, params=dict(t.params)) for k, t in policy_group().terms.items()}
    return ObsGroupCfg(enable_noise=False, terms={
        **shared,
        "hidden_times": ObsTermCfg(obs.hidden_times),
        "ee_state_court": ObsTermCfg(obs.ee_state_court),
        "racket_facing": ObsTermCfg(obs.racket_facing),
        "next_command": ObsTermCfg(obs.next_command),
        "target_flags": ObsTermCfg(obs.target_flags),
        "true_command": ObsTermCfg(obs.true_command),
        "domain_rand": ObsTermCfg(mdp.domain_rand_params),
        "actuator_rand": ObsTermCfg(mdp.actuator_rand_params),
        "perception_error": ObsTermCfg(obs.perception_error),  # epsilon and "is in FOV"
    })


def regularization_rewards() -> dict[str, RewardTermCfg]:
    """The regularization rows of table S1 (L2 terms, the paper's scales), shared by the swing tasks."""
    return {
        "torques": RewardTermCfg(mdp.torques_l2, weight=-1e-5),
        "joint_acc": RewardTermCfg(mdp.joint_acc_l2, weight=-1e-6),
        "action_rate": RewardTermCfg(mdp.action_rate_l2, weight=-0.03),
        "collision": RewardTermCfg(mdp.collision, weight=-2.0),
        "joint_pos_limits": RewardTermCfg(mdp.joint_pos_limits, weight=-1.0),
        "joint_torque_limits": RewardTermCfg(mdp.joint_torque_limits, weight=-1e-3),
    }


def rewards(impact_bodies: list[str] | None) -> dict[str, RewardTermCfg]:
    """Table S1 with the paper's scales; impact, joint-velocity limit and termination are ours (see docs)."""
    return {
        "ee_pos_tracking": RewardTermCfg(rew.ee_pos_tracking, weight=6400.0, params={"sigma": 0.1}),
        "ee_orientation_tracking": RewardTermCfg(rew.ee_orientation_tracking, weight=1200.0, params={"sigma": 1.0}),
        # sigma_v (m/s)^2 is ours (the paper gives none): 100 pays half at a 10 m/s error, where 4 gave no gradient
        # toward a fast swing (docs/anymal_badminton.md, "What has not been learned")
        "ee_swing_velocity": RewardTermCfg(rew.ee_swing_velocity, weight=1200.0, params={"sigma": 100.0}),
        "perception_error": RewardTermCfg(rew.perception_error, weight=3.0),
        "face_the_net": RewardTermCfg(rew.face_the_net, weight=0.5),
        **regularization_rewards(),
        "stand_still": RewardTermCfg(rew.stand_still, weight=16.0, params={"sigma": 0.1}),
        "impact": RewardTermCfg(mdp.link_z_acc_l2, weight=-1e-5, params={"bodies": impact_bodies}),
        "joint_vel_limits": RewardTermCfg(mdp.joint_vel_limits, weight=-1.0),
        # not in the paper. Rewards are scaled by dt, so a fall costs weight / 100: priced like the one or two swings
        # (64 each at best) that a fall forfeits (docs/anymal_badminton.md, "Where we depart from the paper")
        "termination": RewardTermCfg(mdp.termination, weight=-10000.0),
        # not in the paper, and it would work against the pitching behind active perception: off
        "base_orientation": RewardTermCfg(mdp.base_orientation_l2, weight=0.0),
    }


def badminton_env_cfg(robot: RobotCfg, impact_bodies: list[str] | None = None) -> EnvCfg:
    swing = SwingCommandCfg()
    return EnvCfg(
        num_envs=4096,
        episode_length_s=math.ceil(swing.last_swing_s() + STANDING_AFTER_LAST_SWING_S),
        robot=robot,
        init_state=InitStateCfg(pos_xy=0.25, yaw=0.2),  # near the court centre, facing the net
        domain_rand=DomainRandCfg(),
        commands={"shuttle": ShuttleCommandCfg(), "swing": swing},  # the shuttle term is the swing's source
        observations={"policy": policy_group(), "critic": critic_group()},
        rewards=rewards(impact_bodies),
    )


def badminton_train_cfg(experiment_name: str, constrained: bool = True) -> TrainCfg:
    """The supplement's hyper-parameters (TrainCfg defaults); N-P3O with kappa growing from 0.1 to 1 (the reference
    schedule) when the task has constraints, else PPO. The critic reads its own (noiseless) group only."""
    if constrained:
        alg = AlgorithmCfg(class_name="legged_badminton.algorithms.n_p3o:NP3O",
                           extra={"kappa_schedule": "exponential", "kappa_growth": 1.0004, "cost_value_loss_coef": 1.0})
    else:
        alg = AlgorithmCfg()
    return TrainCfg(experiment_name=experiment_name, max_iterations=7500, algorithm=alg,
                    obs_groups={"actor": ["policy"], "critic": ["critic"]})


def with_trajectory_pool(cfg: EnvCfg, num_trajectories: int) -> EnvCfg:
    """``cfg`` with its shuttle command's trajectory pool resized (tests and CPU checks: the pool's simulation is
    most of a small env's build); returns ``cfg``."""
    sh = cfg.commands["shuttle"]
    pool = dataclasses.replace(sh.pool, num_trajectories=num_trajectories)
    cfg.commands["shuttle"] = dataclasses.replace(sh, pool=pool)
    return cfg
