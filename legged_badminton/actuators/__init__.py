"""Actuator models (legs: ANYdrive PD + DC-motor law; arm: DynaArm QDD PD with belt transmission and current)."""

from legged_badminton.actuators.config import (
    ActuatorGroupCfg,
    BeltTransmissionCfg,
    CurrentModelCfg,
    anydrive_legs,
    dynaarm,
)
from legged_badminton.actuators.model import ActuatorModel, ResolvedActuators, resolve_actuators

__all__ = [
    "ActuatorGroupCfg",
    "ActuatorModel",
    "BeltTransmissionCfg",
    "CurrentModelCfg",
    "ResolvedActuators",
    "anydrive_legs",
    "dynaarm",
    "resolve_actuators",
]
