"""anymal_reach: the swing without shuttles. The sweet spot goes to a point in front of the robot at a commanded
time (a ground-truth command from a box in the robot's yaw frame, visible from the draw); position reward only."""

from legged_badminton.envs.badminton import observations as obs
from legged_badminton.envs.badminton import rewards as rew
from legged_badminton.envs.badminton.config import regularization_rewards
from legged_badminton.envs.badminton.swing_command import BoxTargetsCfg, SwingCommandCfg, SwingRulesCfg
from legged_badminton.envs.base import mdp
from legged_badminton.envs.base.config import EnvCfg, NoiseCfg, ObsGroupCfg, ObsTermCfg, RewardTermCfg
from legged_badminton.envs.base.legged_env import LeggedEnv
from legged_badminton.envs.registry import register
from legged_badminton.rl.config import TrainCfg
from legged_badminton.robots import anymal_d_dynaarm as robot


def make_env_cfg() -> EnvCfg:
    swing = SwingCommandCfg(source=None, box=BoxTargetsCfg(x=(0.3, 1.0), y=(-0.6, 0.6)),
                            rules=SwingRulesCfg(height_above_base=(0.38, 1.08)),  # 1.0-1.7 m above the floor
                            first_swing_s=(1.0, 2.0), swing_interval_s=(1.0, 2.0))
    policy = ObsGroupCfg(terms={
        "base_lin_vel": ObsTermCfg(mdp.base_lin_vel, noise=NoiseCfg(0.1)),
        "base_ang_vel": ObsTermCfg(mdp.base_ang_vel, noise=NoiseCfg(0.2)),
        "projected_gravity": ObsTermCfg(mdp.projected_gravity, noise=NoiseCfg(0.05)),
        "target": ObsTermCfg(obs.swing_command, params={"parts": ("pos",)}, noise=NoiseCfg(0.01)),
        "time_to_swing": ObsTermCfg(obs.time_to_interception),
        "joint_pos": ObsTermCfg(mdp.joint_pos_rel, noise=NoiseCfg(0.01)),
        "joint_vel": ObsTermCfg(mdp.joint_vel, noise=NoiseCfg(0.5)),
        "last_action": ObsTermCfg(mdp.last_action),
    })
    critic = ObsGroupCfg(enable_noise=False, terms={
        "ee_pos": ObsTermCfg(mdp.ee_pos_base),
        "ee_vel": ObsTermCfg(mdp.ee_vel_base),
        "base_height": ObsTermCfg(mdp.base_height),
        "task_flags": ObsTermCfg(obs.target_flags),
        "domain_rand": ObsTermCfg(mdp.domain_rand_params),
        "arm_current": ObsTermCfg(mdp.arm_current, scale=0.1),
    })
    rewards = {
        "ee_pos_tracking": RewardTermCfg(rew.ee_pos_tracking, weight=6400.0, params={"sigma": 0.1}),
        "stand_still": RewardTermCfg(rew.stand_still, weight=16.0, params={"sigma": 0.1}),
        **regularization_rewards(),
        "base_orientation": RewardTermCfg(mdp.base_orientation_l2, weight=-2.0),
        "termination": RewardTermCfg(mdp.termination, weight=-200.0),
    }
    return EnvCfg(num_envs=4096, episode_length_s=swing.last_swing_s() + 1.0, robot=robot.robot_cfg(),
                  commands={"swing": swing}, observations={"policy": policy, "critic": critic}, rewards=rewards)


def make_train_cfg() -> TrainCfg:
    return TrainCfg(experiment_name="anymal_reach", max_iterations=1500)


register("anymal_reach", LeggedEnv, make_env_cfg, make_train_cfg)
