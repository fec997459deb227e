"""anymal_reach configuration: ANYmal-D + DynaArm, racket sweet spot to a point at a commanded time."""

from __future__ import annotations

from legged_badminton.envs.anymal_reach import reach_env as task
from legged_badminton.envs.base import mdp
from legged_badminton.envs.base.config import (
    EnvCfg,
    NoiseCfg,
    ObsGroupCfg,
    ObsTermCfg,
    RewardTermCfg,
    anymal_dynaarm_robot,
)
from legged_badminton.rl.config import AlgorithmCfg, TrainCfg


def make_env_cfg() -> EnvCfg:
    policy = ObsGroupCfg(terms={
        "base_lin_vel": ObsTermCfg(mdp.base_lin_vel, noise=NoiseCfg(0.1)),
        "base_ang_vel": ObsTermCfg(mdp.base_ang_vel, noise=NoiseCfg(0.2)),
        "projected_gravity": ObsTermCfg(mdp.projected_gravity, noise=NoiseCfg(0.05)),
        "target": ObsTermCfg(task.target_rel_ee_base, noise=NoiseCfg(0.01)),
        "time_to_swing": ObsTermCfg(task.time_to_swing),
        "joint_pos": ObsTermCfg(mdp.joint_pos_rel, noise=NoiseCfg(0.01)),
        "joint_vel": ObsTermCfg(mdp.joint_vel, noise=NoiseCfg(0.5)),
        "last_action": ObsTermCfg(mdp.last_action),
    })
    critic = ObsGroupCfg(enable_noise=False, terms={
        # enhanced sensor data (noiseless) and preemptive MDP knowledge, critic only
        "ee_pos": ObsTermCfg(mdp.ee_pos_base),
        "ee_vel": ObsTermCfg(mdp.ee_vel_base),
        "base_height": ObsTermCfg(mdp.base_height),
        "task_flags": ObsTermCfg(task.task_flags),
        "domain_rand": ObsTermCfg(mdp.domain_rand_params),
        "arm_current": ObsTermCfg(mdp.arm_current, scale=0.1),
    })
    rewards = {
        "ee_pos_tracking": RewardTermCfg(task.ee_pos_tracking, weight=6400.0, params={"sigma": 0.1}),
        "stand_still": RewardTermCfg(task.stand_still, weight=16.0, params={"sigma": 0.1}),
        "torques": RewardTermCfg(mdp.torques_l2, weight=-1e-5),
        "joint_acc": RewardTermCfg(mdp.joint_acc_l2, weight=-1e-6),
        "action_rate": RewardTermCfg(mdp.action_rate_l2, weight=-0.03),
        "collision": RewardTermCfg(mdp.collision, weight=-2.0),
        "joint_pos_limits": RewardTermCfg(mdp.joint_pos_limits, weight=-1.0),
        "joint_torque_limits": RewardTermCfg(mdp.joint_torque_limits, weight=-1e-3),
        "base_orientation": RewardTermCfg(mdp.base_orientation_l2, weight=-2.0),
        "termination": RewardTermCfg(mdp.termination, weight=-200.0),
    }
    return EnvCfg(
        num_envs=4096,
        episode_length_s=10.0,
        robot=anymal_dynaarm_robot(),
        observations={"policy": policy, "critic": critic},
        rewards=rewards,
        task={
            "target_x": (0.3, 1.0),  # in the robot's yaw frame from the base [m]
            "target_y": (-0.6, 0.6),
            "target_z": (1.0, 1.7),  # above the floor [m]
            "swing_time": (1.0, 2.0),  # commanded time ahead of the previous swing [s]
            "targets_per_episode": 6,
            "standing_ratio": 0.1,
            "success_radius": 0.1,
        },
    )


def make_train_cfg() -> TrainCfg:
    return TrainCfg(experiment_name="anymal_reach", max_iterations=1500, algorithm=AlgorithmCfg())
