"""The ten candidate missing effects: parameters, bounds, equation-error signature and simulator model.

Equation error (torque residual) on the measured trajectory: ``r = tau_drive_nominal - ID(q, qd, qdd)``
where ``tau_drive_nominal`` is the nominal drive torque computed from the measured state and commands
and ``ID`` the nominal inverse dynamics. If the true system has an extra torque ``e`` (ID = tau + e),
then ``r = -e``; each effect below says what ``r`` looks like as a function of its parameter.
The simulator model of each effect is the corresponding entry of ``sim.null_params`` (see ``to_sim``).

A new effect is one ``LIB`` entry: its parameters and search bounds, its screen signature (``Linear`` columns,
a ``Profile`` of one nonlinear parameter, or a ``RobotLinear`` regressor) with the seed it gives the
output-error fit, optional per-joint bounds from the screen, and its model in ``sim`` (``to_sim``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

EFFECTS = ("coulomb_friction", "viscous_damping", "armature", "actuation_delay", "backlash", "torque_limit",
           "belt_coupling", "payload_mass", "gain_mismatch", "encoder_offset")


# -- screen signatures ----------------------------------------------------------------------------
# Each signature is evaluated on an ``equation.EquationError`` ``ee`` (residual ``ee.r``, velocity ``ee.v``,
# acceleration ``ee.acc``, held commands ``ee.qc``/``ee.qc_prev``, drive ``ee.drive(**overrides)``, the data
# ``ee.data``); columns and predictions are unfiltered, the screen applies the low-pass to each.

@dataclass(frozen=True)
class Linear:
    """Per-joint least squares of the residual on ``columns(ee)`` (each (T, J)); ``seed(coef)`` maps the
    (J, n_columns) coefficients to the effect's parameters."""

    columns: Callable
    seed: Callable


@dataclass(frozen=True)
class Profile:
    """A 1-D parameter profiled on ``grid(ee)``: ``predict(ee, value)`` is the residual (T, J) the effect
    would leave at that value. Per joint, or one value for the robot (then ``joints(ee)`` lists the joints
    whose share counts). ``seed(ee, best)`` maps the best grid value(s) to parameters."""

    predict: Callable
    grid: Callable
    seed: Callable
    per_joint: bool = True
    joints: Callable | None = None


@dataclass(frozen=True)
class RobotLinear:
    """One coefficient for the whole robot along the regressor ``column(ee)`` (T, J); ``seed(a)``."""

    column: Callable
    seed: Callable


@dataclass(frozen=True)
class Effect:
    name: str
    params: tuple[str, ...]  # parameter names as reported (SI units, see docs/sysid.md)
    per_joint: bool  # one value per joint (else one value for the robot)
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    null: tuple[float, ...]  # value meaning "effect absent"
    signature: str  # what the detector looks for (goes into the report)
    screen: Linear | Profile | RobotLinear | None = None
    # per-joint search bounds from the screen's statistics: (screen, param, joint) -> (lower, upper) or None
    joint_bounds: Callable | None = None
    # effects that can fit the same data alike on a typical excitation (always fitted beside this one when it
    # is selected, and reported as a confound with the experiment that separates them if they tie)
    confusable: tuple[str, ...] = ()


def hold_delayed(t: np.ndarray, a: np.ndarray, delay: float) -> np.ndarray:
    """The held stream ``a`` (T, ...) as seen ``delay`` seconds late (latest sample at or before t - delay)."""
    dt = float(np.median(np.diff(t)))
    idx = np.clip(np.searchsorted(t, t - delay + 1e-9 * dt, side="right") - 1, 0, len(t) - 1)
    return a[idx]


def _tracking(ee):
    d = ee.data
    e = 0.5 * (ee.qc + ee.qc_prev) - d.q
    ed = 0.5 * (ee.qdc + ee.qdc_prev) - ee.v
    return [-d.kp * e, -d.kd * ed]


def _tau_max(ee) -> np.ndarray:
    return np.percentile(np.abs(ee.tau0), 99.5, axis=0)


def _limit_pred(ee, f):
    lim = ee.data.nominal.limit
    return ee.tau0 - ee.drive(limit=np.minimum(f * _tau_max(ee), np.where(np.isfinite(lim), lim, np.inf)))


def _delay_pred(ee, d):
    t = ee.data.rec.t
    return ee.tau0 - ee.drive(hold_delayed(t, ee.qc, d), hold_delayed(t, ee.qc_prev, d))


def _limit_bounds(scr, pname, j):
    # a limit is searched (log axis) between 0.5 % and 120 % of the largest drive torque the nominal PD would
    # apply along the measured trajectory (that torque is inflated where the real drive saturated)
    return (max(0.005 * scr.tau_max[j], 1e-3), 1.2 * scr.tau_max[j])


def _belt_joints(ee):
    d = ee.data
    return [d.sh, d.el] if d.sh >= 0 else []


LIB = {
    "coulomb_friction": Effect(
        "coulomb_friction", ("friction",), True, (0.0,), (10.0,), (0.0,),
        "torque residual steps with sign(qd) at velocity reversals",
        Linear(lambda ee: [np.tanh(ee.v / 0.02)], lambda c: {"friction": np.clip(c[:, 0], 0, None)})),
    "viscous_damping": Effect(
        "viscous_damping", ("damping",), True, (0.0,), (10.0,), (0.0,), "torque residual proportional to qd",
        Linear(lambda ee: [ee.v], lambda c: {"damping": np.clip(c[:, 0], 0, None)}),
        confusable=("gain_mismatch",)),
    "armature": Effect(
        "armature", ("armature",), True, (0.0,), (0.5,), (0.0,), "torque residual in phase with qdd",
        Linear(lambda ee: [ee.acc], lambda c: {"armature": np.clip(c[:, 0], 0, None)}),
        confusable=("payload_mass",)),
    "actuation_delay": Effect(
        "actuation_delay", ("delay",), True, (0.0,), (0.04,), (0.0,),
        "residual equals drive torque change over the delay (phase lag ~ f)",
        Profile(_delay_pred, lambda ee: np.arange(1, 17) * 0.0025, lambda ee, v: {"delay": v}),
        confusable=("backlash",)),
    "backlash": Effect(
        "backlash", ("width",), True, (0.0,), (0.1,), (0.0,),
        "missing torque kp*clip(e, ±width/2) at small tracking error / load reversals",
        Profile(lambda ee, w: ee.tau0 - ee.drive(half_width=w / 2),
                lambda ee: np.array([0.002, 0.005, 0.01, 0.015, 0.02, 0.03, 0.04, 0.06, 0.08]),
                lambda ee, v: {"width": v}),
        confusable=("actuation_delay",)),
    "torque_limit": Effect(
        "torque_limit", ("limit",), True, (1.0,), (100.0,), (np.inf,),
        "one-sided residual only where |tau_pd| exceeds a threshold",
        # log grid: where the real drive saturated, its tracking error (and so the nominal PD torque computed on
        # the measured trajectory) grew, so the limit can be a small fraction of the torques seen in the log
        Profile(_limit_pred, lambda ee: np.geomspace(0.005, 1.0, 36), lambda ee, v: {"limit": v * _tau_max(ee)}),
        joint_bounds=lambda scr, p, j: _limit_bounds(scr, p, j)),
    "belt_coupling": Effect(
        "belt_coupling", ("ratio",), False, (-2.0,), (2.0,), (0.0,),
        "elbow residual follows shoulder tracking error; reaction on the shoulder row",
        Profile(lambda ee, rr: ee.tau0 - ee.drive(ratio=rr),
                lambda ee: np.linspace(-1.5, 1.5, 31) + ee.data.nominal.ratio,
                lambda ee, v: {"ratio": float(v)}, per_joint=False, joints=_belt_joints)),
    "payload_mass": Effect(
        "payload_mass", ("mass",), False, (0.0,), (5.0,), (0.0,),
        "residual along the racket-mass regressor (gravity + inertia of the flange load)",
        RobotLinear(lambda ee: ee.inverse_dynamics(1.0) - ee.idyn, lambda a: {"mass": float(np.clip(a, 0, 5))}),
        confusable=("armature",)),
    "gain_mismatch": Effect(
        "gain_mismatch", ("kp_scale", "kd_scale"), True, (0.3, 0.3), (3.0, 3.0), (1.0, 1.0),
        "residual proportional to the PD tracking errors (q_cmd-q, qd_cmd-qd)",
        Linear(_tracking, lambda c: {"kp_scale": np.clip(1 + c[:, 0], 0.3, 3), "kd_scale": np.clip(1 + c[:, 1], 0.3, 3)}),
        confusable=("viscous_damping",)),
    "encoder_offset": Effect(
        "encoder_offset", ("offset",), True, (-0.2,), (0.2,), (0.0,), "constant residual -kp*offset, visible in static phases",
        Linear(lambda ee: [-ee.data.kp * np.ones_like(ee.data.q)], lambda c: {"offset": np.clip(c[:, 0], -0.2, 0.2)})),
}
assert tuple(LIB) == EFFECTS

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
