"""The explicit actuator model: joint torques from PD targets, computed every physics substep in one Warp kernel.

Why explicit (not MuJoCo position actuators): the torques must be known for limits, the arm current constraint,
rewards and logging, and the DynaArm belt couples two joints, which a SISO position actuator cannot express. Newton's
own joint fields carry what they can express (armature, Coulomb friction, viscous damping -> MuJoCo's implicit
``armature``/``frictionloss``/``damping``), see :meth:`ActuatorModel.write_joint_properties`. Newton's
``newton.actuators`` (DrivePD + ClampingDCMotor) is SISO and has no transmission, hence this kernel.

Everything stays on the device; the kernel launch is CUDA-graph capturable (no host sync, no allocation).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import torch
import warp as wp

from legged_badminton.actuators.config import ActuatorGroupCfg
from legged_badminton.errors import ConfigError
from legged_badminton.utils.joints import resolve_joint_values


@wp.func
def dc_motor_clip(tau: float, omega: float, tau_sat: float, tau_lim: float, omega_lim: float):
    """DC-motor torque-speed law: the torque range shrinks with speed in the driving direction (shared with sysid)."""
    hi = wp.clamp(tau_sat * (1.0 - omega / omega_lim), 0.0, tau_lim)
    lo = wp.clamp(tau_sat * (-1.0 - omega / omega_lim), -tau_lim, 0.0)
    return wp.clamp(tau, lo, hi)


@wp.func
def motor_torque(err: float, err_vel: float, vel: float, drv_err: float, drv_err_vel: float, drv_vel: float,
                 ratio: float, half_width: float, kp: float, kd: float, tau_sat: float, tau_lim: float,
                 omega_lim: float):
    """One motor's torque and speed from its joint's position error, velocity error and speed (shared with sysid).

    Belt: a driven joint's motor sits on q_driven + ratio * q_driver, so the driver joint's errors and speed add
    with ``ratio`` (ratio 0 and zero driver terms: a direct drive). ``half_width`` > 0 is a dead zone of the
    motor's position error (play in the transmission; 0: none). Then PD and the DC-motor torque-speed clip."""
    e = err + ratio * drv_err
    ed = err_vel + ratio * drv_err_vel
    om = vel + ratio * drv_vel
    if half_width > 0.0:
        if e > half_width:
            e = e - half_width
        elif e < -half_width:
            e = e + half_width
        else:
            e = 0.0
    tau = kp * e + kd * ed
    return dc_motor_clip(tau, om, tau_sat, tau_lim, omega_lim), om


@wp.kernel
def actuator_kernel(
    joint_q: wp.array[float],
    joint_qd: wp.array[float],
    target: wp.array2d[float],
    q_index: wp.array[int],
    qd_index: wp.array[int],
    coords_per_world: int,
    dofs_per_world: int,
    kp: wp.array2d[float],
    kd: wp.array2d[float],
    tau_sat: wp.array[float],
    tau_lim: wp.array[float],
    omega_lim: wp.array[float],
    belt_driver: wp.array[int],
    belt_ratio: wp.array[float],
    inv_km: wp.array[float],
    current_mask: wp.array[float],
    inv_voltage: float,
    current_weight: float,
    reset_current: int,
    # outputs
    joint_f: wp.array[float],
    tau_motor: wp.array2d[float],
    omega_motor: wp.array2d[float],
    tau_joint: wp.array2d[float],
    current: wp.array[float],
):
    w = wp.tid()
    q0 = w * coords_per_world
    d0 = w * dofs_per_world
    n = q_index.shape[0]
    # pass 1: motor-space errors, PD, DC-motor clip; the serial joint torque starts as the own motor torque
    for a in range(n):
        err = target[w, a] - joint_q[q0 + q_index[a]]
        vel = joint_qd[d0 + qd_index[a]]
        s = belt_driver[a]
        r = float(0.0)
        drv_err = float(0.0)
        drv_vel = float(0.0)
        if s >= 0:
            # belt-driven joint: the motor sits on q_driven + r * q_driver
            r = belt_ratio[a]
            drv_err = target[w, s] - joint_q[q0 + q_index[s]]
            drv_vel = joint_qd[d0 + qd_index[s]]
        # no velocity target: the velocity error is -vel
        tau, om = motor_torque(err, 0.0 - vel, vel, drv_err, 0.0 - drv_vel, drv_vel, r, 0.0, kp[w, a], kd[w, a],
                               tau_sat[a], tau_lim[a], omega_lim[a])
        tau_motor[w, a] = tau
        omega_motor[w, a] = om
        tau_joint[w, a] = tau
    # pass 2: the belt motor's torque reacts on the driver joint (serial-equivalent torque)
    for a in range(n):
        s = belt_driver[a]
        if s >= 0:
            tau_joint[w, s] = tau_joint[w, s] + belt_ratio[a] * tau_motor[w, a]
    i_total = float(0.0)
    for a in range(n):
        joint_f[d0 + qd_index[a]] = tau_joint[w, a]
        if current_mask[a] > 0.0:
            t = tau_motor[w, a] * inv_km[a]
            i_total += (t * t + tau_motor[w, a] * omega_motor[w, a]) * inv_voltage
    if reset_current != 0:
        current[w] = current_weight * i_total
    else:
        current[w] = current[w] + current_weight * i_total


@dataclass
class ResolvedActuators:
    """Per-actuated-joint parameter vectors (robot's actuated-joint order)."""

    joint_names: list[str]
    kp: np.ndarray
    kd: np.ndarray
    tau_sat: np.ndarray
    tau_lim: np.ndarray
    omega_lim: np.ndarray
    armature: np.ndarray
    friction: np.ndarray
    joint_damping: np.ndarray
    belt_driver: np.ndarray
    belt_ratio: np.ndarray
    inv_km: np.ndarray
    current_mask: np.ndarray
    voltage: float


def resolve_actuators(groups: Mapping[str, ActuatorGroupCfg], joint_names: Sequence[str]) -> ResolvedActuators:
    """Map actuator groups onto joints; every joint must be covered by exactly one group."""
    import re

    n = len(joint_names)
    owner: list[str | None] = [None] * n
    vec = {k: np.zeros(n) for k in ("kp", "kd", "tau_sat", "tau_lim", "omega_lim", "armature", "friction",
                                    "joint_damping", "inv_km", "current_mask")}
    belt_driver = -np.ones(n, dtype=np.int32)
    belt_ratio = np.zeros(n)
    voltage = None
    for gname, g in groups.items():
        idx = []
        for pat in g.joint_names:
            hits = [i for i, j in enumerate(joint_names) if re.fullmatch(pat, j)]
            if not hits:
                raise ConfigError(f"actuators.{gname}.joint_names: pattern {pat!r} names no joint; joints are {list(joint_names)}")
            idx += hits
        idx = sorted(set(idx))
        for i in idx:
            if owner[i] is not None:
                raise ConfigError(f"actuators.{gname}: joint {joint_names[i]!r} is already driven by group {owner[i]!r}")
            owner[i] = gname
        names = [joint_names[i] for i in idx]
        fields = {"kp": g.stiffness, "kd": g.damping, "tau_sat": g.saturation_effort, "tau_lim": g.effort_limit,
                  "omega_lim": g.velocity_limit, "armature": g.armature, "friction": g.friction,
                  "joint_damping": g.joint_damping}
        cfg_name = {"kp": "stiffness", "kd": "damping", "tau_sat": "saturation_effort", "tau_lim": "effort_limit",
                    "omega_lim": "velocity_limit"}
        for key, val in fields.items():
            vals = resolve_joint_values(val, names, f"actuators.{gname}.{cfg_name.get(key, key)}")
            vec[key][idx] = vals
        if g.current is not None:
            km = np.array(resolve_joint_values(g.current.motor_constant, names, f"actuators.{gname}.current.motor_constant"))
            if np.any(km <= 0):
                raise ConfigError(f"actuators.{gname}.current.motor_constant: expected > 0, got {km.tolist()}")
            vec["inv_km"][idx] = 1.0 / km
            vec["current_mask"][idx] = 1.0
            if voltage is not None and voltage != g.current.voltage:
                raise ConfigError(f"actuators.{gname}.current.voltage: all groups must share one bus voltage")
            voltage = g.current.voltage
        if g.belt is not None:
            for role, jn in (("driver", g.belt.driver), ("driven", g.belt.driven)):
                if jn not in names:
                    raise ConfigError(f"actuators.{gname}.belt.{role}: joint {jn!r} is not in this group ({names})")
            belt_driver[joint_names.index(g.belt.driven)] = joint_names.index(g.belt.driver)
            belt_ratio[joint_names.index(g.belt.driven)] = g.belt.ratio
    missing = [joint_names[i] for i in range(n) if owner[i] is None]
    if missing:
        raise ConfigError(f"actuators: joints {missing} are driven by no actuator group")
    for key in ("kp", "kd", "armature", "friction", "joint_damping"):
        if np.any(vec[key] < 0):
            raise ConfigError(f"actuators: {key} must be >= 0, got {vec[key].tolist()}")
    for key in ("tau_lim", "tau_sat", "omega_lim"):
        if np.any(vec[key] <= 0):
            raise ConfigError(f"actuators: {key} must be > 0, got {vec[key].tolist()}")
    return ResolvedActuators(joint_names=list(joint_names), belt_driver=belt_driver, belt_ratio=belt_ratio,
                             voltage=voltage or 1.0, **vec)


class ActuatorModel:
    """Batched actuator state and kernel launch for ``num_worlds`` identical robots.

    ``target`` (torch, num_worlds x A) is written by the env (in place) before each control step; the outputs
    ``tau_motor``, ``omega_motor``, ``tau_joint`` (num_worlds x A) and ``current`` (num_worlds,) are torch tensors that
    alias the Warp arrays the kernel writes (zero copy). ``current`` is the mean over the substeps of a control step.

    Motor space vs joint space: ``effort_limit`` / ``velocity_limit`` bound each *motor* (the kernel clips
    ``tau_motor`` with ``omega_motor``). With a belt the two spaces differ (the driver joint carries its own motor
    torque plus ratio x the belt motor's; the belt motor turns at qd_driven + ratio x qd_driver), so limits are
    compared with ``tau_motor`` and :meth:`motor_velocity`, not with ``tau_joint`` / joint speeds. Direct drives
    (no belt): motor space equals joint space, bit for bit.
    """

    def __init__(self, resolved: ResolvedActuators, q_index: Sequence[int], qd_index: Sequence[int],
                 coords_per_world: int, dofs_per_world: int, num_worlds: int, device: str):
        self.cfg = resolved
        self.num_worlds = num_worlds
        self.num_actuators = len(resolved.joint_names)
        self.device = device
        self.coords_per_world = coords_per_world
        self.dofs_per_world = dofs_per_world
        tdev = torch.device(device)
        f32 = dict(dtype=torch.float32, device=tdev)

        def wpa(x, dtype=wp.float32):
            return wp.array(np.asarray(x), dtype=dtype, device=device)

        self._q_index = wpa(q_index, wp.int32)
        self._qd_index = wpa(qd_index, wp.int32)
        self.qd_index = np.asarray(qd_index)
        r = resolved
        # gains per world (domain randomization scales them per world: set_world_scales)
        self._kp, self._kd = wpa(np.tile(r.kp, (num_worlds, 1))), wpa(np.tile(r.kd, (num_worlds, 1)))
        self._tau_sat, self._tau_lim, self._omega_lim = wpa(r.tau_sat), wpa(r.tau_lim), wpa(r.omega_lim)
        self._belt_driver, self._belt_ratio = wpa(r.belt_driver, wp.int32), wpa(r.belt_ratio)
        self._inv_km, self._current_mask = wpa(r.inv_km), wpa(r.current_mask)
        self.has_current_model = bool(r.current_mask.any())
        shape = (num_worlds, self.num_actuators)
        self.target = torch.zeros(shape, **f32)
        self.tau_motor = torch.zeros(shape, **f32)
        self.omega_motor = torch.zeros(shape, **f32)
        self.tau_joint = torch.zeros(shape, **f32)
        self.current = torch.zeros(num_worlds, **f32)
        self._w = {k: wp.from_torch(getattr(self, k)) for k in ("target", "tau_motor", "omega_motor", "tau_joint", "current")}
        self.effort_limit = torch.as_tensor(r.tau_lim, **f32)  # motor space (see the class docstring)
        self.velocity_limit = torch.as_tensor(r.omega_lim, **f32)  # motor space
        # the belt map on the torch side, dense (a mask and a matrix, no index lists: compile-safe, no host reads):
        # belt_coupling[a, s] = ratio where joint a is belt-driven by driver joint s, else 0
        coupling = np.zeros((self.num_actuators, self.num_actuators))
        driven = np.flatnonzero(r.belt_driver >= 0)
        coupling[driven, r.belt_driver[driven]] = r.belt_ratio[driven]
        self.belt_coupling = torch.as_tensor(coupling, **f32)
        self.belt_driven = torch.as_tensor(r.belt_driver >= 0, dtype=torch.bool, device=tdev)

    def motor_velocity(self, joint_vel: torch.Tensor) -> torch.Tensor:
        """Motor-space speeds (..., A) of joint speeds ``joint_vel`` (..., A), actuator order: a belt motor turns at
        qd_driven + ratio * qd_driver (the kernel's ``om``), a direct drive at its joint's speed (returned bit for
        bit, whatever the other joints hold). Unlike ``omega_motor`` (the speed at the last substep's start, what
        the kernel clipped with) this maps the given state, e.g. the env's ``joint_vel`` after the step."""
        coupled = joint_vel + (joint_vel.unsqueeze(-2) * self.belt_coupling).sum(-1)
        return torch.where(self.belt_driven, coupled, joint_vel)

    def write_joint_properties(self, model, scales: Mapping[str, np.ndarray] | None = None) -> None:
        """Armature, Coulomb friction and viscous damping into the Newton model's joint fields (all worlds), each
        optionally scaled per world and joint (``scales[name]``: (num_worlds, A), names ``armature``, ``friction``,
        ``joint_damping``). Call before the solver is built (or notify the solver)."""
        scales = scales or {}
        for key, name in (("armature", "joint_armature"), ("friction", "joint_friction"),
                          ("joint_damping", "joint_damping")):
            arr = getattr(model, name)
            if arr is None:
                continue
            host = arr.numpy().reshape(self.num_worlds, self.dofs_per_world)
            host[:, self.qd_index] = getattr(self.cfg, key)[None, :] * scales.get(key, 1.0)
            arr.assign(host.reshape(-1).astype(np.float32))

    def set_gain_scales(self, kp_scale: np.ndarray, kd_scale: np.ndarray) -> None:
        """Per-world, per-joint scales (num_worlds, A) of the PD gains (domain randomization)."""
        self._kp.assign((self.cfg.kp[None, :] * kp_scale).astype(np.float32))
        self._kd.assign((self.cfg.kd[None, :] * kd_scale).astype(np.float32))

    def compute(self, state, control, substep: int, num_substeps: int) -> None:
        """Torques for one physics substep into ``control.joint_f``; accumulates the mean current."""
        wp.launch(
            actuator_kernel,
            dim=self.num_worlds,
            inputs=[state.joint_q, state.joint_qd, self._w["target"], self._q_index, self._qd_index,
                    self.coords_per_world, self.dofs_per_world, self._kp, self._kd, self._tau_sat, self._tau_lim,
                    self._omega_lim, self._belt_driver, self._belt_ratio, self._inv_km, self._current_mask,
                    1.0 / self.cfg.voltage, 1.0 / num_substeps, 1 if substep == 0 else 0],
            outputs=[control.joint_f, self._w["tau_motor"], self._w["omega_motor"], self._w["tau_joint"],
                     self._w["current"]],
            device=self.device,
        )
