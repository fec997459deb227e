"""anymal_badminton: the paper's task. ANYmal-D + DynaArm intercepts shuttles it perceives through its own camera;
the arm's current stays under its 8 A fuse by N-P3O; the arm dynamics are randomized around their configured values."""

from legged_badminton.algorithms.constraints import arm_current_constraint
from legged_badminton.envs.badminton.config import badminton_env_cfg, badminton_train_cfg
from legged_badminton.envs.base.config import ActuatorRandCfg
from legged_badminton.envs.base.legged_env import LeggedEnv
from legged_badminton.envs.registry import register
from legged_badminton.robots import anymal_d_dynaarm as robot


def make_env_cfg():
    cfg = badminton_env_cfg(robot.robot_cfg(), impact_bodies=robot.LEG_BODIES)
    cfg.constraints = {"arm_current": arm_current_constraint(max_current=8.0)}  # the fuse (paper)
    # the quantities the sysid tool identifies, around the configured (identified) values
    cfg.domain_rand.actuators = {robot.ARM_GROUP: ActuatorRandCfg(
        friction=(0.5, 1.5), joint_damping=(0.5, 1.5), armature=(0.8, 1.2), stiffness=(0.9, 1.1), damping=(0.9, 1.1))}
    return cfg


def make_train_cfg():
    return badminton_train_cfg("anymal_badminton", constrained=True)


register("anymal_badminton", LeggedEnv, make_env_cfg, make_train_cfg)
