"""Unitree G1, 23 DoF, racket in the right hand (resources/robots/g1, figures in resources/robots/g1/FIGURES.md).

The paper's humanoid variant (supplement, "Potential Extensions to Other Robots"): 23 DoF, no arm-current limit,
"motor model from unitree_rl_gym" = a joint PD whose torque is clipped to the joint's torque limit, nothing else (no
torque-speed law, no current model, no belt). A task needs only :func:`robot_cfg`.

Joint order (the description's, the action vector's and the vendor's actuator order 0-22):

    0-5    left_hip_pitch, left_hip_roll, left_hip_yaw, left_knee, left_ankle_pitch, left_ankle_roll
    6-11   right_ (same)
    12     waist_yaw
    13-17  left_shoulder_pitch, left_shoulder_roll, left_shoulder_yaw, left_elbow, left_wrist_roll
    18-22  right_ (same)

(each name with the suffix ``_joint``).
"""

from __future__ import annotations

import math

from legged_badminton.actuators.config import ActuatorGroupCfg
from legged_badminton.envs.base.config import RobotCfg
from legged_badminton.errors import ConfigError

ASSET = "g1"
BASE_BODY = "pelvis"
_LEG = ["hip_pitch", "hip_roll", "hip_yaw", "knee", "ankle_pitch", "ankle_roll"]
_ARM = ["shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow", "wrist_roll"]
JOINT_NAMES = (
    [f"left_{j}_joint" for j in _LEG] + [f"right_{j}_joint" for j in _LEG] + ["waist_yaw_joint"]
    + [f"left_{j}_joint" for j in _ARM] + [f"right_{j}_joint" for j in _ARM]
)

# Standing pose holding the racket. Legs: pelvis 0.78 m above the soles, upright, with the whole-body COM 2 cm in front
# of the ankle-pitch axes (1.5 cm behind the centre of the sole contacts): the ankles carry almost no static torque,
# so the stance starts at (nearly) its PD equilibrium. unitree_rl_gym's pose (hip -0.1, knee 0.3, ankle -0.2) puts the
# COM 4.5 cm in front of the ankles; each 40 N m/rad ankle would then deflect ~0.2 rad before balancing it.
# Arms: left arm relaxed at the side (mjlab's G1 home pose); right arm holds the racket forward, sweet spot 0.64 m in
# front of the pelvis and 1.03 m above the floor, racket shaft ~28 deg above horizontal (FIGURES.md, "derived").
DEFAULT_JOINT_POS = {
    ".*_hip_pitch_joint": -0.19, ".*_knee_joint": 0.39, ".*_ankle_pitch_joint": -0.20,
    "left_shoulder_pitch_joint": 0.2, "left_shoulder_roll_joint": 0.2, "left_elbow_joint": 1.28,
    "right_shoulder_pitch_joint": 0.0, "right_shoulder_roll_joint": -0.3, "right_elbow_joint": 0.3,
}
# pelvis origin above the floor at reset: 0.780 m standing height (soles on the floor) + 5 mm so that no sole starts
# inside the floor
INIT_HEIGHT = 0.785

# Figures (FIGURES.md table 1): torque limits [N m], joint speed limits [rad/s], reflected rotor inertia [kg m^2].
_GROUPS = {  # name: (joint pattern, effort, speed, armature)
    "hip_pitch": (".*_hip_pitch_joint", 88.0, 32.0, 0.010178),
    "hip_roll": (".*_hip_roll_joint", 139.0, 20.0, 0.025102),
    "hip_yaw": (".*_hip_yaw_joint", 88.0, 32.0, 0.010178),
    "knee": (".*_knee_joint", 139.0, 20.0, 0.025102),
    "ankle_pitch": (".*_ankle_pitch_joint", 50.0, 37.0, 0.007219),
    "ankle_roll": (".*_ankle_roll_joint", 50.0, 37.0, 0.007219),
    "waist_yaw": ("waist_yaw_joint", 88.0, 32.0, 0.010178),
    "shoulder_pitch": (".*_shoulder_pitch_joint", 25.0, 37.0, 0.003610),
    "shoulder_roll": (".*_shoulder_roll_joint", 25.0, 37.0, 0.003610),
    "shoulder_yaw": (".*_shoulder_yaw_joint", 25.0, 37.0, 0.003610),
    "elbow": (".*_elbow_joint", 25.0, 37.0, 0.003610),
    "wrist_roll": (".*_wrist_roll_joint", 25.0, 37.0, 0.003610),
}
# joint speed limits of the figures, per joint pattern: not part of the motor model (see _group), for a task's
# joint-velocity penalty or soft limit
VELOCITY_LIMITS = {pat: vel for pat, _, vel, _ in _GROUPS.values()}
LEG_GROUPS = ["hip_pitch", "hip_roll", "hip_yaw", "knee", "ankle_pitch", "ankle_roll"]
ARM_GROUPS = ["shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow", "wrist_roll"]

# (Kp [N m/rad], Kd [N m s/rad]) per group.
# unitree_rl_gym: legs from legged_gym/envs/g1/g1_config.py (hip 100/2, knee 150/4, ankle 40/2); waist and arms, which
# that 12-DoF config does not drive, from its real-robot deploy config (waist 300/3, shoulder pitch/roll 100/2, shoulder
# yaw and elbow 50/2, wrist 20/1).
UNITREE_RL_GYM_GAINS = {
    "hip_pitch": (100.0, 2.0), "hip_roll": (100.0, 2.0), "hip_yaw": (100.0, 2.0), "knee": (150.0, 4.0),
    "ankle_pitch": (40.0, 2.0), "ankle_roll": (40.0, 2.0), "waist_yaw": (300.0, 3.0),
    "shoulder_pitch": (100.0, 2.0), "shoulder_roll": (100.0, 2.0), "shoulder_yaw": (50.0, 2.0), "elbow": (50.0, 2.0),
    "wrist_roll": (20.0, 1.0),
}
# The default: the same PD, tuned so that the robot stands under PD alone and the explicit PD is stable at the env's
# 5 ms physics step (docs/g1_badminton.md, "Actuators"):
# - sagittal legs stiffer. Standing still on PD alone the robot is an inverted pendulum held by joint springs in series;
#   it stays up only while sum_j M_j g H_j / K_j < 1 (M_j: mass above joint j, H_j: height of its COM above j, K_j:
#   both legs' stiffness). With unitree_rl_gym's gains the ankles alone give 32.2 kg * 9.81 * 0.64 m / (2 * 40) = 2.5:
#   it falls within ~1 s. Hip pitch 200/4, knee 300/6, ankle pitch 200/2 give ~0.8; it stands (tilt < 1 deg).
#   Hip roll/yaw and ankle roll keep unitree_rl_gym's values (the lateral stance of two legs is stiff enough).
# - arm damping lower. The PD runs explicitly each physics step, which is stable only while dt * eig(M^-1 Kd) < 2.
#   The arms are light: the left shoulder yaw with the forearm along the upper arm moves 4.6e-3 kg m^2 (armature
#   included), and unitree_rl_gym's arm Kd 2 reaches dt * eig = 2.5 over random poses at dt = 5 ms (a period-2
#   oscillation that grows into the torque limit: seen standing, left shoulder yaw at 13 rad/s). Arm Kd 1 and wrist
#   0.5 give <= 1.4 (the largest is then the ankle roll's, unchanged); tests/test_g1_model.py checks both.
STANDING_GAINS = dict(UNITREE_RL_GYM_GAINS) | {
    "hip_pitch": (200.0, 4.0), "knee": (300.0, 6.0), "ankle_pitch": (200.0, 2.0),
    "shoulder_pitch": (100.0, 1.0), "shoulder_roll": (100.0, 1.0), "shoulder_yaw": (50.0, 1.0), "elbow": (50.0, 1.0),
    "wrist_roll": (20.0, 0.5),
}
GAINS = {"standing": STANDING_GAINS, "unitree_rl_gym": UNITREE_RL_GYM_GAINS}

# Ground contacts: termination when the pelvis or the torso (with the head) touches the ground; penalized: thighs,
# shins (knees), upper arms, forearms and hands. Only the sole spheres touch the terrain in the physics.
TERMINATION_BODIES = ["pelvis", "torso_link"]
PENALIZED_BODIES = [".*_hip_roll_link", ".*_hip_yaw_link", ".*_knee_link", ".*_shoulder_yaw_link", ".*_elbow_link",
                    ".*_wrist_roll_rubber_hand"]
FOOT_SHAPES = [".*_foot_(heel|toe)_(in|out)"]
EE_SITE = "sweet_spot"
CAMERA_SITE = "camera"  # on torso_link (turns with the waist yaw), not on the base body


def _group(name: str, kp: float, kd: float) -> ActuatorGroupCfg:
    """unitree_rl_gym's motor model: tau = clip(Kp (q* - q) - Kd qd, -effort, effort). The DC-motor law of
    ActuatorGroupCfg becomes a plain clip with an infinite saturation torque and speed (tau_sat * (1 - w / inf) = inf,
    clipped to the effort limit); armature from the figures (reflected rotor inertia)."""
    pattern, effort, _, armature = _GROUPS[name]
    return ActuatorGroupCfg(joint_names=[pattern], stiffness=kp, damping=kd, effort_limit=effort,
                            saturation_effort=math.inf, velocity_limit=math.inf, armature=armature)


def actuators(gains: str = "standing") -> dict[str, ActuatorGroupCfg]:
    """One actuator group per joint kind (names as in ``_GROUPS``), with the named gain set."""
    if gains not in GAINS:
        raise ConfigError(f"g1 gains: expected one of {sorted(GAINS)}, got {gains!r}")
    return {name: _group(name, *GAINS[gains][name]) for name in _GROUPS}


def robot_cfg(gains: str = "standing") -> RobotCfg:
    """A fresh RobotCfg of the G1 with the racket. ``gains``: "standing" (default, stands under PD alone and is stable
    at a 5 ms physics step) or "unitree_rl_gym" (the published numbers; needs a policy to stand, and a physics step of
    2.5 ms or less for its arm damping)."""
    return RobotCfg(
        asset=ASSET,
        base_body=BASE_BODY,
        init_height=INIT_HEIGHT,
        default_joint_pos=dict(DEFAULT_JOINT_POS),
        actuators=actuators(gains),
        action_scale=0.25,  # unitree_rl_gym
        termination_contact_bodies=list(TERMINATION_BODIES),
        penalized_contact_bodies=list(PENALIZED_BODIES),
        terrain_collision_shapes=list(FOOT_SHAPES),
        ee_site=EE_SITE,
        camera_site=CAMERA_SITE,
        soft_joint_pos_limit=0.9,  # unitree_rl_gym
    )
