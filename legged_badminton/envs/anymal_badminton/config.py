"""anymal_badminton: anymal_reach's swing mechanics + shuttle trajectories + simulated perception (paper setup)."""

from __future__ import annotations

from legged_badminton.envs.anymal_badminton import badminton_env as task
from legged_badminton.envs.anymal_reach import reach_env as reach
from legged_badminton.envs.anymal_reach.config import make_env_cfg as make_reach_env_cfg
from legged_badminton.algorithms.constraints import arm_current_constraint
from legged_badminton.envs.base.config import EnvCfg, NoiseCfg, ObsTermCfg, RewardTermCfg
from legged_badminton.rl.config import AlgorithmCfg, TrainCfg


def make_env_cfg() -> EnvCfg:
    cfg = make_reach_env_cfg()
    pol = cfg.observations["policy"].terms
    del pol["target"]  # the swing command comes from perception here, not from the ground truth
    pol["swing_command"] = ObsTermCfg(task.swing_command, noise=NoiseCfg(0.01))
    pol["command_valid"] = ObsTermCfg(task.command_valid)
    pol["heading"] = ObsTermCfg(task.heading, noise=NoiseCfg(0.02))
    pol["base_pos_court"] = ObsTermCfg(task.base_pos_court, noise=NoiseCfg(0.02))
    pol["shuttle_camera"] = ObsTermCfg(task.shuttle_in_camera)  # already noisy: the perception noise model
    crit = cfg.observations["critic"].terms
    crit["true_target"] = ObsTermCfg(reach.target_rel_ee_base)
    crit["perception_error"] = ObsTermCfg(task.perception_error_obs)
    cfg.rewards["perception_error"] = RewardTermCfg(task.perception_error, weight=3.0)
    cfg.rewards["face_the_net"] = RewardTermCfg(task.face_the_net, weight=0.5)
    # the arm's 8 A fuse as a hard constraint (N-P3O), from the actuator model's current every step
    cfg.constraints = {"arm_current": arm_current_constraint(max_current=8.0)}
    cfg.task.update({
        "target_z": (1.3, 1.9),  # swing height above the floor (paper: 0.9-1.4 m above the base)
        "swing_time": (1.5, 2.5),  # the shuttle must be seen in flight before the swing
        "pool_size": 4096,
        "hold_s": 2.0,  # keep the last prediction this long after the shuttle leaves the FOV (paper)
        "camera_hfov_deg": 80.0,
        "camera_vfov_deg": 52.0,
        # torch.compile the EKF step: "auto" = on CUDA (H200: 1.84 ms eager -> fused 56 kernels; 191 us when
        # graph-replayed, docs/performance.md), off on the CPU where compiling costs more than it saves
        "perception_compile": "auto",
    })
    return cfg


def make_train_cfg() -> TrainCfg:
    """N-P3O (paper): PPO hyper-parameters of the supplement + kappa growing from 0.1 to 1 (reference schedule)."""
    alg = AlgorithmCfg(class_name="legged_badminton.algorithms.n_p3o:NP3O",
                       extra={"kappa_schedule": "exponential", "kappa_growth": 1.0004, "cost_value_loss_coef": 1.0})
    return TrainCfg(experiment_name="anymal_badminton", max_iterations=7500, algorithm=alg)
