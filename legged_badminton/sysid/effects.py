"""The ten candidate missing effects: parameters, bounds, equation-error signature and simulator model.

Equation error (torque residual) on the measured trajectory: ``r = tau_drive_nominal - ID(q, qd, qdd)``
where ``tau_drive_nominal`` is the nominal drive torque computed from the measured state and commands
and ``ID`` the nominal inverse dynamics. If the true system has an extra torque ``e`` (ID = tau + e),
then ``r = -e``; each effect below says what ``r`` looks like as a function of its parameter.
The simulator model of each effect is the corresponding entry of ``sim.null_params`` (see ``to_sim``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

EFFECTS = ("coulomb_friction", "viscous_damping", "armature", "actuation_delay", "backlash", "torque_limit",
           "belt_coupling", "payload_mass", "gain_mismatch", "encoder_offset")


@dataclass(frozen=True)
class Effect:
    name: str
    params: tuple[str, ...]  # parameter names as reported (SI units, see docs/sysid.md)
    per_joint: bool  # one value per joint (else one value for the robot)
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    null: tuple[float, ...]  # value meaning "effect absent"
    signature: str  # what the detector looks for (goes into the report)


LIB = {
    "coulomb_friction": Effect("coulomb_friction", ("friction",), True, (0.0,), (10.0,), (0.0,),
                               "torque residual steps with sign(qd) at velocity reversals"),
    "viscous_damping": Effect("viscous_damping", ("damping",), True, (0.0,), (10.0,), (0.0,),
                              "torque residual proportional to qd"),
    "armature": Effect("armature", ("armature",), True, (0.0,), (0.5,), (0.0,),
                       "torque residual in phase with qdd"),
    "actuation_delay": Effect("actuation_delay", ("delay",), True, (0.0,), (0.04,), (0.0,),
                              "residual equals drive torque change over the delay (phase lag ~ f)"),
    "backlash": Effect("backlash", ("width",), True, (0.0,), (0.1,), (0.0,),
                       "missing torque kp*clip(e, ±width/2) at small tracking error / load reversals"),
    "torque_limit": Effect("torque_limit", ("limit",), True, (1.0,), (100.0,), (np.inf,),
                           "one-sided residual only where |tau_pd| exceeds a threshold"),
    "belt_coupling": Effect("belt_coupling", ("ratio",), False, (-2.0,), (2.0,), (0.0,),
                            "elbow residual follows shoulder tracking error; reaction on the shoulder row"),
    "payload_mass": Effect("payload_mass", ("mass",), False, (0.0,), (5.0,), (0.0,),
                           "residual along the racket-mass regressor (gravity + inertia of the flange load)"),
    "gain_mismatch": Effect("gain_mismatch", ("kp_scale", "kd_scale"), True, (0.3, 0.3), (3.0, 3.0), (1.0, 1.0),
                            "residual proportional to the PD tracking errors (q_cmd-q, qd_cmd-qd)"),
    "encoder_offset": Effect("encoder_offset", ("offset",), True, (-0.2,), (0.2,), (0.0,),
                             "constant residual -kp*offset, visible in static phases"),
}

SIM_KEY = {"friction": "friction", "damping": "damping", "armature": "armature", "delay": "delay",
           "width": "width", "limit": "limit", "ratio": "ratio", "mass": "mass", "kp_scale": "kp_scale",
           "kd_scale": "kd_scale", "offset": "offset"}


def to_sim(selected: dict[str, dict[str, np.ndarray]], base: dict[str, np.ndarray], world: int) -> None:
    """Write effect parameters ``{effect: {param: value(s)}}`` into world ``world`` of sim params ``base``.

    Per-joint values are (J,) arrays (the null value on joints the effect does not touch)."""
    for eff, params in selected.items():
        if eff not in LIB:
            raise KeyError(eff)
        for pname, val in params.items():
            key = SIM_KEY[pname]
            base[key][world] = val


# -- equation-error signatures -------------------------------------------------------------------

def deadzone(e: np.ndarray, half: np.ndarray | float) -> np.ndarray:
    return np.sign(e) * np.maximum(np.abs(e) - half, 0.0)


def drive_torque(q, qd, q_cmd, qd_cmd, kp, kd, ratio, sh, el, limit=None, half_width=None,
                 sat=None, omega_lim=None):
    """Serial joint torques of the drives for arrays (..., J): the numpy twin of ``sim._drive_torque``
    (used on measured data; the replay uses the Warp kernel)."""
    e = q_cmd - q
    ed = qd_cmd - qd
    om = qd.copy()
    if sh >= 0:
        e = e.copy()
        ed = ed.copy()
        e[..., el] += ratio * e[..., sh]
        ed[..., el] += ratio * ed[..., sh]
        om[..., el] += ratio * qd[..., sh]
    if half_width is not None:
        e = deadzone(e, half_width)
    tau = kp * e + kd * ed
    lim = np.inf if limit is None else limit
    if sat is not None:
        hi = np.minimum(np.maximum(sat * (1 - om / omega_lim), 0.0), lim)
        lo = np.maximum(np.minimum(sat * (-1 - om / omega_lim), 0.0), -lim)
    else:
        hi, lo = lim, -lim
    tau = np.clip(tau, lo, hi)
    if sh >= 0:
        tau = tau.copy()
        tau[..., sh] += ratio * tau[..., el]
    return tau
