"""Equation error on the measured trajectory: r = tau_drive_nominal - ID(q, qd, qdd), and the held-out split
chosen from it.

Consistency: velocity and acceleration are central differences of the logged q (the second difference at
sample k is the triangle-weighted mean of q'' over [t_k-1, t_k+1]); the drive torque that matches it at a
zero-order-hold command step is the mean of the torques just before and after the step, so every drive term
is evaluated with the command of sample k-1 and of sample k and averaged. One zero-phase low-pass
(Butterworth, forward-backward) is then applied to the residual and to every regressor column alike."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.signal import butter, filtfilt

from legged_badminton.sysid import effects as fx
from legged_badminton.sysid.data import Data
from legged_badminton.sysid.sim import Nominal, RobotSpec

SCREEN_CUTOFF = 10.0  # [Hz] zero-phase low-pass of the equation-error screen


def inverse_dynamics(spec: RobotSpec, nominal: Nominal, q, qd, qdd, extra_mass: float = 0.0) -> np.ndarray:
    """Nominal rigid-body torques M qdd + C qd + g (+ nominal armature, damping, Coulomb friction)."""
    import mujoco

    m = mujoco.MjModel.from_xml_path(spec.mjcf)
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    m.dof_armature[:] = nominal.armature
    m.dof_damping[:] = 0.0  # nominal damping and friction are added below, explicitly
    bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, spec.payload_body)
    m.body_mass[bid] += extra_mass
    d = mujoco.MjData(m)
    out = np.empty_like(q)
    for k in range(len(q)):
        d.qpos[:] = q[k]
        d.qvel[:] = qd[k]
        d.qacc[:] = qdd[k]
        mujoco.mj_inverse(m, d)
        out[k] = d.qfrc_inverse
    return out + nominal.damping * qd + nominal.friction * np.tanh(qd / 0.01)


def nominal_drive(data: Data, q_cmd: np.ndarray | None = None, qd: np.ndarray | None = None,
                  qd_cmd: np.ndarray | None = None, **kw) -> np.ndarray:
    """Nominal drive torque from the measured state (keyword overrides: ratio, limit, half_width)."""
    nom = data.nominal
    args = dict(ratio=nom.ratio, limit=nom.limit if np.any(np.isfinite(nom.limit)) else None,
                sat=nom.sat, omega_lim=nom.omega_lim, half_width=data.half_width)
    args.update(kw)
    return fx.drive_torque(data.q, data.qd if qd is None else qd, data.rec.q_cmd if q_cmd is None else q_cmd,
                           data.qd_cmd if qd_cmd is None else qd_cmd, data.kp,
                           data.kd, sh=data.sh, el=data.el, **args)


def delayed(data: Data, a: np.ndarray, delay: float) -> np.ndarray:
    """The held stream ``a`` as seen ``delay`` seconds late (latest sample at or before t - delay)."""
    return fx.hold_delayed(data.rec.t, a, delay)


def central(q: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Central first and second differences of q (end samples copied from their neighbours)."""
    qd = np.empty_like(q)
    qdd = np.empty_like(q)
    qd[1:-1] = (q[2:] - q[:-2]) / (2 * dt)
    qdd[1:-1] = (q[2:] - 2 * q[1:-1] + q[:-2]) / dt**2
    qd[0], qd[-1], qdd[0], qdd[-1] = qd[1], qd[-2], qdd[1], qdd[-2]
    return qd, qdd


@dataclass
class EquationError:
    """The filtered torque residual and the pieces the effects' screen signatures are built from."""

    data: Data
    v: np.ndarray  # (T, J) central-difference velocity
    acc: np.ndarray  # (T, J) central second difference
    sm: Callable[[np.ndarray], np.ndarray]  # the one zero-phase low-pass applied to every column
    qc: np.ndarray  # held command (delayed by an accepted delay, if any)
    qc_prev: np.ndarray  # command of the previous sample
    qdc: np.ndarray
    qdc_prev: np.ndarray
    tau0: np.ndarray  # nominal drive torque (ZOH-consistent mean)
    idyn: np.ndarray  # nominal inverse dynamics on the measured trajectory
    r: np.ndarray  # filtered residual tau0 - idyn

    def drive(self, q_cmd=None, q_cmd_prev=None, **kw) -> np.ndarray:
        """The ZOH-consistent drive torque with overrides (``nominal_drive`` keywords)."""
        a = nominal_drive(self.data, q_cmd=self.qc if q_cmd is None else q_cmd, qd=self.v, **kw)
        b = nominal_drive(self.data, q_cmd=self.qc_prev if q_cmd_prev is None else q_cmd_prev, qd=self.v,
                          qd_cmd=self.qdc_prev, **kw)
        return 0.5 * (a + b)

    def inverse_dynamics(self, extra_mass: float = 0.0) -> np.ndarray:
        d = self.data
        return inverse_dynamics(d.spec, d.nominal, d.q, self.v, self.acc, extra_mass=d.extra_mass + extra_mass)


def equation_error(data: Data) -> EquationError:
    dt = data.dt
    v, acc = central(data.q, dt)
    # zero-phase 4th-order Butterworth low-pass (forward-backward): the second difference of q carries
    # blue encoder noise that a short smoother leaves in; the same filter goes on every column. Even (mirror)
    # padding: the default odd extension reflects about the first and last sample, so one noisy end sample of
    # q'' offsets the whole pad and leaves a transient of the size of the noise in the first and last
    # experiments (4.8 N·m RMS on the shoulder flexion of an 8 s null recording, 0.02 N·m without noise),
    # which swamped every signature on the heavy joints
    bb, aa = butter(2, min(SCREEN_CUTOFF * 2 * dt, 0.9))
    sm = lambda a: filtfilt(bb, aa, a, axis=0, padtype="even",  # noqa: E731
                            padlen=min(3 * max(len(aa), len(bb)) * 10, len(a) - 1))
    qc = data.rec.q_cmd
    if data.delay is not None and np.any(data.delay > 0):
        qc = np.stack([delayed(data, qc[:, j], data.delay[j]) for j in range(qc.shape[1])], axis=1)
    qdc = data.qd_cmd
    ee = EquationError(data, v, acc, sm, qc, np.concatenate([qc[:1], qc[:-1]]), qdc,
                       np.concatenate([qdc[:1], qdc[:-1]]), None, None, None)
    ee.tau0 = ee.drive()
    ee.idyn = ee.inverse_dynamics()
    ee.r = sm(ee.tau0 - ee.idyn)
    return ee


def given(data: Data, params: dict) -> Data:
    """The data as seen by a model that already contains the accepted effects ``params`` ({effect: {param:
    value}}): the equation error of this copy is the residual those effects leave, so a second effect is
    screened on what the first one does not explain (forward selection). Used for the screen only."""
    nom = data.nominal
    p = {k: np.asarray(v, float) for e in params.values() for k, v in e.items()}
    z = np.zeros(data.n_joints)
    nom2 = dataclasses.replace(
        nom, friction=nom.friction + p.get("friction", z), damping=nom.damping + p.get("damping", z),
        armature=nom.armature + p.get("armature", z), limit=np.minimum(nom.limit, p.get("limit", np.inf)),
        ratio=float(p["ratio"]) if "ratio" in p else nom.ratio)
    return dataclasses.replace(
        data, nominal=nom2, kp=data.kp * p.get("kp_scale", 1.0), kd=data.kd * p.get("kd_scale", 1.0),
        q=data.q - p.get("offset", z), extra_mass=data.extra_mass + float(p.get("mass", 0.0)),
        half_width=0.5 * p["width"] if "width" in p else data.half_width,
        delay=p["delay"] if "delay" in p else data.delay, replays={})


def balanced_split(data: Data, ee, share: float = 1.0 / 3.0, n_random: int = 20000) -> np.ndarray:
    """Held-out mask (T,) of whole segments, chosen so that train and held-out both contain the conditions
    where the mismatch acts.

    A missing effect often acts only in some experiments (a torque limit reached only in fast multisines,
    backlash only where the load reverses). A fixed "every third segment" rule can put all of them on one
    side: then the fit never sees the effect, or the held-out test never does. Here the held-out segments
    are chosen (exhaustively for <= 16 segments, else by random search) so that, per joint, about ``share``
    of the nominal equation-error residual power, and about ``share`` of the samples, are held out; joints
    are weighted by their residual power relative to their drive-torque power (where the mismatch is). The
    choice uses only the nominal's residual, never a hypothesis, and the held-out segments stay unseen by
    every fit. Without a clear residual (null data) it degrades to a sample-balanced split.

    ``ee``: an ``EquationError`` (or any object/mapping with ``r``, ``tau0`` and ``sm``)."""
    get = (lambda k: ee[k]) if isinstance(ee, dict) else (lambda k: getattr(ee, k))  # noqa: E731
    seg = data.seg
    ids, inv = np.unique(seg, return_inverse=True)
    G = len(ids)
    r, sm = get("r"), get("sm")
    P = np.zeros((G, r.shape[1]))
    np.add.at(P, inv, r**2)
    n = np.bincount(inv, minlength=G).astype(float)
    rel = np.sum(r**2, axis=0) / (np.sum(sm(get("tau0")) ** 2, axis=0) + 1e-12)
    w = rel / (np.sum(rel) + 1e-30)
    Pn = P / (P.sum(axis=0) + 1e-30)
    nn = n / n.sum()
    if G <= 16:
        masks = ((np.arange(1, 2**G - 1)[:, None] >> np.arange(G)[None, :]) & 1).astype(bool)
    else:
        rng = np.random.default_rng(0)
        masks = rng.uniform(size=(n_random, G)) < share
    default = np.zeros(G, bool)
    default[1::3] = True
    masks = np.concatenate([default[None], masks])
    hs = masks @ nn  # held-out sample share
    ok = (hs > 0.5 * share) & (hs < 1.5 * share) & (masks.sum(1) >= 1) & ((~masks).sum(1) >= 2)
    # a held-out part needs at least one evaluation window, the training part a few
    ok &= masks[:, ids != ids[0]].any(axis=1) | (G < 3)
    if not ok.any():
        return np.isin(seg, ids[default])
    hr = masks.astype(float) @ Pn  # (M, J) held-out share of each joint's residual power
    cost = np.sum(w[None] * (hr - share) ** 2, axis=1) + 0.5 * (hs - share) ** 2
    cost = np.where(ok, cost, np.inf)
    cost[0] -= 1e-12  # ties: the interleaved default
    best = masks[int(np.argmin(cost))]
    return np.isin(seg, ids[best])
