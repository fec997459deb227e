"""Actuator models as configuration.

A robot's actuators are a dict of named groups; each group covers the joints its ``joint_names`` patterns match and
gives per-joint values as scalars or ``{pattern: value}`` dicts (regular expressions, full match).

Figures (shared/reference/robot_figures.md): ANYdrive DC-motor law tau_sat 120 N m, tau_lim 80 N m, omega_lim
7.5 rad/s (Isaac Lab's ANYdrive-3 figures); DynaArm 40 N m peak torque, 17 rad/s (2024 ETH description). Values
marked UNVERIFIED in the figures (arm motor constant, arm friction/damping/armature, leg armature) are defaults for the
system-identification tool to fit, and say so here.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from legged_badminton.errors import ConfigError

Values = float | dict[str, float]


@dataclass
class BeltTransmissionCfg:
    """A joint driven through a belt by a motor on the coordinate ``q_driven + ratio * q_driver``.

    DynaArm (paper supplement "Belt Transmission Modeling"): the elbow motor sits at the shoulder, so the elbow motor
    error is elbow joint error + ratio * shoulder joint error, and the elbow motor torque also acts on the shoulder
    (ratio * tau). The paper's ratio is 1:1.
    """

    driver: str = "SH_FLE"
    driven: str = "EL_FLE"
    ratio: float = 1.0


@dataclass
class CurrentModelCfg:
    """Battery-side current I = sum (tau_i / K_m)^2 / V + sum tau_i * omega_i / V (paper, "Sim-to-real practicalities").

    tau_i, omega_i are motor torque and motor velocity (actuator space, so the belt motor uses q_EL + q_SH).
    ``motor_constant`` K_m [N m / sqrt(W)] is UNVERIFIED (not published); 48 V is the DynaArm bus voltage.
    """

    motor_constant: Values = 3.0
    voltage: float = 48.0

    def __post_init__(self):
        if not self.voltage > 0:
            raise ConfigError(f"current.voltage: expected > 0 V, got {self.voltage}")


@dataclass
class ActuatorGroupCfg:
    """Joint-space PD drive with a DC-motor torque-speed law, computed explicitly every physics substep.

    tau = kp (q* - q) + kd (0 - qd)  (desired velocity is zero, as in the paper), then clipped to
    [max(tau_sat (-1 - w/w_lim), -tau_lim), min(tau_sat (1 - w/w_lim), tau_lim)] (each bound also clipped at 0).
    ``armature``, ``friction`` (Coulomb, N m) and ``damping`` (viscous, N m s/rad) are written into Newton's joint
    fields (the solver integrates them implicitly), not added to the explicit torque.
    """

    joint_names: list[str] = field(default_factory=lambda: [".*"])
    stiffness: Values = 80.0
    damping: Values = 2.0
    effort_limit: Values = 80.0
    saturation_effort: Values = 120.0
    velocity_limit: Values = 7.5
    armature: Values = 0.0
    friction: Values = 0.0
    joint_damping: Values = 0.0
    belt: BeltTransmissionCfg | None = None
    current: CurrentModelCfg | None = None  # groups with a current model contribute to the robot's arm current

    def __post_init__(self):
        if not self.joint_names:
            raise ConfigError("actuators.joint_names: expected at least one joint pattern, got []")


def anydrive_legs() -> ActuatorGroupCfg:
    """ANYmal-D legs: ANYdrive as PD + DC-motor law. Kp 200 / Kd 5 keep the 62 kg robot (with arm) within ~0.1 rad
    of its default pose when standing (Kp 80, legged_gym's ANYmal-C value, sags by 0.4 rad at the knees). Armature 0.06 kg m^2 is an assumption (ANYdrive rotor data is
    unpublished); the paper used an actuator network for the legs, which is not public."""
    return ActuatorGroupCfg(
        joint_names=[".._HAA", ".._HFE", ".._KFE"],
        stiffness=200.0,
        damping=5.0,
        effort_limit=80.0,
        saturation_effort=120.0,
        velocity_limit=7.5,
        armature=0.06,
    )


def dynaarm() -> ActuatorGroupCfg:
    """DynaArm QDD drives with the belt-driven elbow and the current model. Gains after the hiveboard sim gains
    (3rd-party), friction/damping/armature are nominal starting points for CMA-ES identification (UNVERIFIED)."""
    return ActuatorGroupCfg(
        joint_names=["SH_ROT", "SH_FLE", "EL_FLE", "FA_ROT", "WRIST_1", "WRIST_2"],
        stiffness={"SH_.*": 200.0, "EL_FLE": 200.0, "FA_ROT": 40.0, "WRIST_1": 40.0, "WRIST_2": 20.0},
        damping={"SH_.*": 20.0, "EL_FLE": 20.0, "FA_ROT": 1.5, "WRIST_1": 1.5, "WRIST_2": 0.9},
        effort_limit=40.0,
        saturation_effort=80.0,
        velocity_limit=17.0,
        armature=0.01,
        friction=0.3,
        joint_damping=0.3,
        belt=BeltTransmissionCfg(),
        current=CurrentModelCfg(),
    )
