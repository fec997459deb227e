"""anymal_locomotion: ANYmal-D + DynaArm tracks a base-velocity command on flat ground (legged_gym's task).

Not in the paper: it checks that the robot walks in this simulation (actuators, foot contacts, friction) before the
badminton task asks it to walk to a shuttle (docs/anymal_locomotion.md). The arm is rewarded for holding its
default pose."""

from legged_badminton.envs.badminton.config import regularization_rewards
from legged_badminton.envs.base import mdp
from legged_badminton.envs.base.config import EnvCfg, NoiseCfg, ObsGroupCfg, ObsTermCfg, RewardTermCfg
from legged_badminton.envs.base.legged_env import LeggedEnv
from legged_badminton.envs.locomotion import rewards as rew
from legged_badminton.envs.locomotion.velocity_command import VelocityCommandCfg, velocity_command
from legged_badminton.envs.registry import register
from legged_badminton.rl.config import AlgorithmCfg, TrainCfg
from legged_badminton.robots import anymal_d_dynaarm as robot


def make_env_cfg() -> EnvCfg:
    policy = ObsGroupCfg(terms={
        "base_lin_vel": ObsTermCfg(mdp.base_lin_vel, noise=NoiseCfg(0.1)),
        "base_ang_vel": ObsTermCfg(mdp.base_ang_vel, noise=NoiseCfg(0.2)),
        "projected_gravity": ObsTermCfg(mdp.projected_gravity, noise=NoiseCfg(0.05)),
        "velocity_command": ObsTermCfg(velocity_command),
        "joint_pos": ObsTermCfg(mdp.joint_pos_rel, noise=NoiseCfg(0.01)),
        "joint_vel": ObsTermCfg(mdp.joint_vel, noise=NoiseCfg(0.5)),
        "last_action": ObsTermCfg(mdp.last_action),
    })
    critic = ObsGroupCfg(enable_noise=False, terms={
        "base_height": ObsTermCfg(mdp.base_height),
        "domain_rand": ObsTermCfg(mdp.domain_rand_params),
    })
    rewards = {
        # legged_gym's tracking scales (1.0, 0.5) and base-motion penalties (-2.0, -0.05)
        "track_lin_vel_xy": RewardTermCfg(rew.track_lin_vel_xy_exp, weight=1.0, params={"sigma": 0.5}),
        "track_ang_vel_z": RewardTermCfg(rew.track_ang_vel_z_exp, weight=0.5, params={"sigma": 0.5}),
        "lin_vel_z": RewardTermCfg(rew.lin_vel_z_l2, weight=-2.0),
        "ang_vel_xy": RewardTermCfg(rew.ang_vel_xy_l2, weight=-0.05),
        "arm_default_pose": RewardTermCfg(rew.joint_deviation_l1, weight=-0.1, params={"joints": robot.ARM_JOINTS}),
        **regularization_rewards(),
        # legged_gym's scales, not the badminton task's (why: docs/anymal_locomotion.md)
        "joint_acc": RewardTermCfg(mdp.joint_acc_l2, weight=-2.5e-7),
        "action_rate": RewardTermCfg(mdp.action_rate_l2, weight=-0.01),
        "base_orientation": RewardTermCfg(mdp.base_orientation_l2, weight=-2.0),
        "termination": RewardTermCfg(mdp.termination, weight=-200.0),
    }
    return EnvCfg(num_envs=4096, episode_length_s=20.0, robot=robot.robot_cfg(),
                  commands={"velocity": VelocityCommandCfg()}, observations={"policy": policy, "critic": critic},
                  rewards=rewards)


def make_train_cfg() -> TrainCfg:
    # legged_gym's exploration (a state-independent std, entropy 0.01 without decay), from std 0.5 rather than 1.0:
    # with Kp 200 at 100 Hz, 0.5 rad of action noise saturates the torques (docs/anymal_locomotion.md)
    return TrainCfg(experiment_name="anymal_locomotion", max_iterations=1500, init_std=0.5, state_dependent_std=False,
                    entropy_coef_decay=1.0, algorithm=AlgorithmCfg(entropy_coef=0.01))


register("anymal_locomotion", LeggedEnv, make_env_cfg, make_train_cfg)
