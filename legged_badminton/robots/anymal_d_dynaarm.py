"""ANYmal-D + DynaArm + racket: the paper's robot (resources/robots/anymal_d_dynaarm, figures in
shared/reference/robot_figures.md)."""

from __future__ import annotations

from legged_badminton.actuators.config import anydrive_legs, dynaarm
from legged_badminton.envs.base.config import RobotCfg

ASSET = "anymal_d_dynaarm"
# actuated joints in the description's (and the action vector's) order
JOINT_NAMES = [
    "LF_HAA", "LF_HFE", "LF_KFE", "RF_HAA", "RF_HFE", "RF_KFE", "LH_HAA", "LH_HFE", "LH_KFE", "RH_HAA", "RH_HFE",
    "RH_KFE", "SH_ROT", "SH_FLE", "EL_FLE", "FA_ROT", "WRIST_1", "WRIST_2",
]
DEFAULT_JOINT_POS = {
    ".._HAA": 0.0, "(LF|RF)_HFE": 0.4, "(LH|RH)_HFE": -0.4, "(LF|RF)_KFE": -0.8, "(LH|RH)_KFE": 0.8,
    "SH_ROT": 0.0, "SH_FLE": -0.6, "EL_FLE": 2.0, "FA_ROT": 0.0, "WRIST_1": 0.0, "WRIST_2": 0.0,
}
LEG_BODIES = [".._HIP", ".._THIGH", ".._SHANK"]
ARM_JOINTS = ("SH_ROT", "SH_FLE", "EL_FLE", "FA_ROT", "WRIST_1", "WRIST_2")
ARM_GROUP = "arm"  # the actuator group whose current the 8 A fuse limits, and whose dynamics are randomized


def robot_cfg() -> RobotCfg:
    return RobotCfg(
        asset=ASSET,
        init_height=0.62,
        default_joint_pos=dict(DEFAULT_JOINT_POS),
        actuators={"legs": anydrive_legs(), ARM_GROUP: dynaarm()},
        termination_contact_bodies=["base"],
        # the legs above the feet and the arm make no heightfield contacts (below): their ground contacts are
        # penalized through the probes
        penalized_contact_bodies=[".._THIGH", ".._SHANK", "shoulder", "upperarm", "elbow", "forearm", "wrist_1", "wrist_2"],
        # only the feet touch the terrain in the physics: the heightfield narrowphase of the thigh boxes and shank
        # capsules took 43 % of the GPU physics time (benchmarks/bench_physics_options.py; 1.77x faster physics at
        # 4096 envs on an H100). Knee and thigh ground contacts are still seen (and penalized) by the probes.
        terrain_collision_shapes=[".._FOOT"],
        ee_site="sweet_spot",
        camera_site="camera",
    )
