"""Diagnosis pipeline: screen (equation error) -> confirm (output-error CMA-ES + Levenberg-Marquardt fits)
-> decide (held-out evidence against the numerical floor) -> report data.

1. Prepare: measured q (logged qd for initial states); segments (logged experiments or 3 s blocks).
   The held-out segments (about a third) are chosen so that training and held-out data both contain the
   conditions where the nominal's equation-error residual concentrates (``balanced_split``).
2. Screen: the torque residual r = tau_drive_nominal - ID(q, qd, qdd) on the measured trajectory, with qd,
   qdd central differences of q, ZOH-consistent drive torques and one zero-phase low-pass on the residual
   and on every regressor; each effect's signature is fitted on training segments (least squares or a 1-D
   profile) and scored by the held-out residual power it explains relative to the joint's drive torque.
3. Confirm: the top screened effects are fitted by output error (CMA-ES, then Levenberg-Marquardt, which
   also gives a cluster-robust covariance) over multiple-shooting windows re-initialised from measured
   states (all hypotheses × population × windows as parallel worlds).
4. Decide: the nominal's numerical floor f (its own time-step error, Richardson estimate) bounds what a
   spurious term could absorb: e_hyp >= e_base - f in every window, so over any set of windows the pooled
   ratio sum(e_base + f) / sum(e_hyp + f) <= 2. An effect is selected when that log-ratio, over the held-out
   windows where its replay differs from the base's and with any one of them left out, exceeds log 2, and
   the overall held-out RMSE improves. The test pools the (window, joint) elements where the replay changes.
   A single that changes fewer than two held-out windows gets leave-one-experiment-out evidence from
   segment cross-validation over the training experiments where it acts (``segment_cv``). A second effect
   is screened on the residual the first leaves and must pass the same test against the nominal, the single
   fits and the pair without either effect. Otherwise: "no significant missing effect"."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from scipy.signal import butter, filtfilt, savgol_filter
from scipy.stats import t as student_t

from legged_badminton.errors import InputError
from legged_badminton.sysid import effects as fx
from legged_badminton.sysid.fit import Hypothesis, fit_lockstep, polish
from legged_badminton.sysid.recording import Recording
from legged_badminton.sysid.sim import BatchedReplay, Nominal, RobotSpec, choose_substeps, null_params, with_gains

SCREEN_MIN = 1e-3  # explained torque power (relative to the drive torque) an effect needs to be tried
JOINT_MIN = 0.05  # per-joint share for the joint to be part of a hypothesis
JOINT_POWER = 1e-3  # ... and explained power relative to the drive torque power (effect torque >~3 % of it)
FIT_WINDOW = 0.5  # [s] multiple-shooting window for fitting
EVAL_WINDOW = 1.0  # [s] window for held-out RMSE
MAX_FIT_WINDOWS = 8
CV_FOLDS = 4  # at most this many training experiments are held out in turn by ``segment_cv``
TOP_K = 3
SCREEN_CUTOFF = 10.0  # [Hz] zero-phase low-pass of the equation-error screen


@dataclass
class Data:
    rec: Recording
    spec: RobotSpec
    nominal: Nominal
    kp: np.ndarray
    kd: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    qd_cmd: np.ndarray
    seg: np.ndarray
    heldout: np.ndarray  # (T,) bool
    sh: int
    el: int
    replays: dict = field(default_factory=dict)
    # effects already accepted, for the equation error of a second-effect screen (see ``given``)
    extra_mass: float = 0.0
    half_width: np.ndarray | None = None
    delay: np.ndarray | None = None

    @property
    def dt(self):
        return self.rec.dt

    def replay(self, n_worlds: int, substep_factor: int = 1) -> BatchedReplay:
        # models are cached per size; building one costs seconds on CPU
        key = (n_worlds, substep_factor)
        if key not in self.replays:
            spec = with_gains(self.spec, self.kp, self.kd)
            sub = choose_substeps(spec, self.dt) * substep_factor
            self.replays[key] = BatchedReplay(spec, self.nominal, n_worlds, self.dt, substeps=sub)
        return self.replays[key]


def prepare(rec: Recording, spec: RobotSpec, nominal: Nominal) -> Data:
    T = len(rec.t)
    dt = rec.dt
    win = int(max(7, round(0.03 / dt)) // 2 * 2 + 1)  # ~30 ms smoothing, odd length
    qd = rec.qd if rec.qd is not None else savgol_filter(rec.q, win, 3, deriv=1, delta=dt, axis=0)
    qdd = savgol_filter(rec.q, win, 3, deriv=2, delta=dt, axis=0)
    if rec.segment is not None and len(np.unique(rec.segment)) >= 3:
        seg = rec.segment
    else:
        seg = (np.floor((rec.t - rec.t[0]) / 3.0)).astype(int)
        if len(np.unique(seg)) < 3:
            seg = (np.arange(T) * 3 // T).astype(int)
    ids = np.unique(seg)
    held_ids = ids[1::3]
    heldout = np.isin(seg, held_ids)
    kp = rec.kp if rec.kp is not None else spec.kp
    kd = rec.kd if rec.kd is not None else spec.kd
    names = spec.joint_names
    sh, el = (names.index(spec.belt_pair[0]), names.index(spec.belt_pair[1])) if spec.belt_pair else (-1, -1)
    return Data(rec, spec, nominal, np.asarray(kp, float), np.asarray(kd, float), rec.q, qd, qdd,
                rec.qd_cmd if rec.qd_cmd is not None else np.zeros_like(rec.q), seg, heldout, sh, el)


# -- equation error ----------------------------------------------------------------------------------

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


def _delayed(data: Data, a: np.ndarray, delay: float) -> np.ndarray:
    t = data.rec.t
    idx = np.clip(np.searchsorted(t, t - delay + 1e-9 * data.dt, side="right") - 1, 0, len(t) - 1)
    return a[idx]


def _central(q: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Central first and second differences of q (end samples copied from their neighbours)."""
    qd = np.empty_like(q)
    qdd = np.empty_like(q)
    qd[1:-1] = (q[2:] - q[:-2]) / (2 * dt)
    qdd[1:-1] = (q[2:] - 2 * q[1:-1] + q[:-2]) / dt**2
    qd[0], qd[-1], qdd[0], qdd[-1] = qd[1], qd[-2], qdd[1], qdd[-2]
    return qd, qdd


def equation_error(data: Data) -> dict:
    """The filtered torque residual r = tau_drive_nominal - ID(q, qd, qdd) on the measured trajectory and the
    pieces the signatures reuse (see ``screen``)."""
    spec, nom = data.spec, data.nominal
    dt = data.dt
    v, acc = _central(data.q, dt)
    # zero-phase 4th-order Butterworth low-pass (forward-backward): the second difference of q carries
    # blue encoder noise that a short smoother leaves in; the same filter goes on every column
    bb, aa = butter(2, min(SCREEN_CUTOFF * 2 * dt, 0.9))
    sm = lambda a: filtfilt(bb, aa, a, axis=0, padlen=min(3 * max(len(aa), len(bb)) * 10, len(a) - 1))  # noqa: E731
    qc = data.rec.q_cmd
    if data.delay is not None and np.any(data.delay > 0):
        qc = np.stack([_delayed(data, qc[:, j], data.delay[j]) for j in range(qc.shape[1])], axis=1)
    qc_prev = np.concatenate([qc[:1], qc[:-1]])
    qdc = data.qd_cmd
    qdc_prev = np.concatenate([qdc[:1], qdc[:-1]])

    def drive(q_cmd=None, q_cmd_prev=None, **kw):
        a = nominal_drive(data, q_cmd=qc if q_cmd is None else q_cmd, qd=v, **kw)
        b = nominal_drive(data, q_cmd=qc_prev if q_cmd_prev is None else q_cmd_prev, qd=v, qd_cmd=qdc_prev, **kw)
        return 0.5 * (a + b)

    tau0 = drive()
    idyn = inverse_dynamics(spec, nom, data.q, v, acc, extra_mass=data.extra_mass)
    r = sm(tau0 - idyn)
    return {"v": v, "acc": acc, "sm": sm, "qc": qc, "qc_prev": qc_prev, "qdc": qdc, "qdc_prev": qdc_prev,
            "drive": drive, "tau0": tau0, "idyn": idyn, "r": r}


def given(data: Data, params: dict) -> Data:
    """The data as seen by a model that already contains the accepted effects ``params`` ({effect: {param:
    value}}): the equation error of this copy is the residual those effects leave, so a second effect is
    screened on what the first one does not explain (forward selection). Used for the screen only."""
    nom = data.nominal
    p = {k: np.asarray(v, float) for e in params.values() for k, v in e.items()}
    J = len(data.spec.joint_names)
    z = np.zeros(J)
    nom2 = dataclasses.replace(
        nom, friction=nom.friction + p.get("friction", z), damping=nom.damping + p.get("damping", z),
        armature=nom.armature + p.get("armature", z), limit=np.minimum(nom.limit, p.get("limit", np.inf)),
        ratio=float(p["ratio"]) if "ratio" in p else nom.ratio)
    return dataclasses.replace(
        data, nominal=nom2, kp=data.kp * p.get("kp_scale", 1.0), kd=data.kd * p.get("kd_scale", 1.0),
        q=data.q - p.get("offset", z), extra_mass=data.extra_mass + float(p.get("mass", 0.0)),
        half_width=0.5 * p["width"] if "width" in p else data.half_width,
        delay=p["delay"] if "delay" in p else data.delay, replays={})


def balanced_split(data: Data, ee: dict, share: float = 1.0 / 3.0, n_random: int = 20000) -> np.ndarray:
    """Held-out mask (T,) of whole segments, chosen so that train and held-out both contain the conditions
    where the mismatch acts.

    A missing effect often acts only in some experiments (a torque limit reached only in fast multisines,
    backlash only where the load reverses). A fixed "every third segment" rule can put all of them on one
    side: then the fit never sees the effect, or the held-out test never does. Here the held-out segments
    are chosen (exhaustively for <= 16 segments, else by random search) so that, per joint, about ``share``
    of the nominal equation-error residual power, and about ``share`` of the samples, are held out; joints
    are weighted by their residual power relative to their drive-torque power (where the mismatch is). The
    choice uses only the nominal's residual, never a hypothesis, and the held-out segments stay unseen by
    every fit. Without a clear residual (null data) it degrades to a sample-balanced split."""
    seg = data.seg
    ids, inv = np.unique(seg, return_inverse=True)
    G = len(ids)
    r, sm = ee["r"], ee["sm"]
    P = np.zeros((G, r.shape[1]))
    np.add.at(P, inv, r**2)
    n = np.bincount(inv, minlength=G).astype(float)
    rel = np.sum(r**2, axis=0) / (np.sum(sm(ee["tau0"]) ** 2, axis=0) + 1e-12)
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


def screen(data: Data, ee: dict | None = None) -> dict:
    """Per effect and joint: held-out share of the torque residual its signature explains, and the
    training-segment parameter estimate (seed for the output-error fit).

    Consistency of the equation error: velocity and acceleration are central differences of the logged
    q (the second difference at sample k is the triangle-weighted mean of q'' over [t_k-1, t_k+1]); the
    drive torque that matches it at a zero-order-hold command step is the mean of the torques just before
    and after the step, so every drive term is evaluated with the command of sample k-1 and of sample k and
    averaged. Then one zero-phase low-pass (Butterworth, forward-backward) is applied to the residual and to every
    regressor column alike (no column is filtered twice, none differently)."""
    spec, nom = data.spec, data.nominal
    J = len(spec.joint_names)
    ee = equation_error(data) if ee is None else ee
    v, acc, sm, r, tau0, idyn, drive = (ee[k] for k in ("v", "acc", "sm", "r", "tau0", "idyn", "drive"))
    qc, qc_prev, qdc, qdc_prev = ee["qc"], ee["qc_prev"], ee["qdc"], ee["qdc_prev"]
    tr, ho = ~data.heldout, data.heldout
    sse0_tr = np.sum(r[tr] ** 2, axis=0) + 1e-12
    sse0_ho = np.sum(r[ho] ** 2, axis=0) + 1e-12
    out: dict[str, dict] = {}

    def linear(cols: list[np.ndarray]):
        """Per-joint least squares of r_j on the given columns (each (T, J), smoothed here)."""
        cols = [sm(c) for c in cols]
        share, coef = np.zeros(J), np.zeros((J, len(cols)))
        for j in range(J):
            X = np.stack([c[:, j] for c in cols], axis=1)
            c, *_ = np.linalg.lstsq(X[tr], r[tr, j], rcond=None)
            coef[j] = c
            share[j] = 1 - np.sum((r[ho, j] - X[ho] @ c) ** 2) / sse0_ho[j]
        return share, coef

    def profile(pred_fn, grid, per_joint=True):
        """Grid search of a nonlinear parameter: predicted residual pred_fn(value) (T, J)."""
        preds = [sm(pred_fn(v_)) for v_ in grid]
        if per_joint:
            sse = np.array([np.sum((r[tr] - p[tr]) ** 2, axis=0) for p in preds])  # (G, J)
            best = np.argmin(sse, axis=0)
            share = np.array([1 - np.sum((r[ho, j] - preds[best[j]][ho, j]) ** 2) / sse0_ho[j] for j in range(J)])
            return share, np.asarray(grid)[best]
        sse = np.array([np.sum(np.sum((r[tr] - p[tr]) ** 2, axis=0) / sse0_tr) for p in preds])
        b = int(np.argmin(sse))
        share = 1 - np.sum((r[ho] - preds[b][ho]) ** 2, axis=0) / sse0_ho
        return share, grid[b]

    s, c = linear([np.tanh(v / 0.02)])
    out["coulomb_friction"] = {"share": s, "seed": {"friction": np.clip(c[:, 0], 0, None)}}
    s, c = linear([v])
    out["viscous_damping"] = {"share": s, "seed": {"damping": np.clip(c[:, 0], 0, None)}}
    s, c = linear([acc])
    out["armature"] = {"share": s, "seed": {"armature": np.clip(c[:, 0], 0, None)}}
    e = 0.5 * (qc + qc_prev) - data.q
    ed = 0.5 * (qdc + qdc_prev) - v
    s, c = linear([-data.kp * e, -data.kd * ed])
    out["gain_mismatch"] = {"share": s, "seed": {"kp_scale": np.clip(1 + c[:, 0], 0.3, 3), "kd_scale": np.clip(1 + c[:, 1], 0.3, 3)}}
    s, c = linear([-data.kp * np.ones_like(e)])
    out["encoder_offset"] = {"share": s, "seed": {"offset": np.clip(c[:, 0], -0.2, 0.2)}}
    dgrid = np.arange(1, 17) * 0.0025
    s, val = profile(lambda d: tau0 - drive(_delayed(data, qc, d), _delayed(data, qc_prev, d)), dgrid)
    out["actuation_delay"] = {"share": s, "seed": {"delay": val}}
    wgrid = np.array([0.002, 0.005, 0.01, 0.015, 0.02, 0.03, 0.04, 0.06, 0.08])
    s, val = profile(lambda w: tau0 - drive(half_width=w / 2), wgrid)
    out["backlash"] = {"share": s, "seed": {"width": val}}
    tmax = np.percentile(np.abs(tau0), 99.5, axis=0)
    # log grid: where the real drive saturated, its tracking error (and so the nominal PD torque computed on the
    # measured trajectory) grew, so the limit can be a small fraction of the torques seen in the log
    fr = np.geomspace(0.005, 1.0, 36)
    s, val = profile(lambda f: tau0 - drive(limit=np.minimum(f * tmax, np.where(
        np.isfinite(nom.limit), nom.limit, np.inf))), fr)
    out["torque_limit"] = {"share": s, "seed": {"limit": val * tmax}}
    if data.sh >= 0:
        rgrid = np.linspace(-1.5, 1.5, 31) + nom.ratio
        s, val = profile(lambda rr: tau0 - drive(ratio=rr), rgrid, per_joint=False)
        mask = np.zeros(J, bool)
        mask[[data.sh, data.el]] = True
        out["belt_coupling"] = {"share": np.where(mask, s, 0.0), "seed": {"ratio": float(val)}}
    colm = sm(inverse_dynamics(spec, nom, data.q, v, acc, extra_mass=data.extra_mass + 1.0) - idyn)
    a = np.sum(np.sum(colm[tr] * r[tr], axis=0) / sse0_tr) / max(np.sum(np.sum(colm[tr] ** 2, axis=0) / sse0_tr), 1e-12)
    share = 1 - np.sum((r[ho] - a * colm[ho]) ** 2, axis=0) / sse0_ho
    out["payload_mass"] = {"share": share, "seed": {"mass": float(np.clip(a, 0, 5))}}
    # scale-aware score: held-out residual power explained, relative to the drive torque's power on that
    # joint (a share of a residual that is itself tiny next to the torque the joint carries says little)
    rel = sse0_ho / (np.sum(sm(tau0)[ho] ** 2, axis=0) + 1e-12)
    for name, o in out.items():
        o["explained"] = np.clip(o["share"], 0, None) * rel
        o["score"] = float(np.sum(o["explained"]))
        o["joints"] = [int(j) for j in np.flatnonzero((o["share"] > JOINT_MIN) & (o["explained"] > JOINT_POWER))]
        if not fx.LIB[name].per_joint:
            o["joints"] = []
    return {"effects": out, "residual": r, "tau_pd": tau0, "rel_power": rel, "tau_max": np.max(np.abs(tau0), axis=0)}


# -- output error --------------------------------------------------------------------------------

def windows(data: Data, length: float, heldout: bool) -> np.ndarray:
    """Start samples of non-overlapping windows inside contiguous runs of the chosen split.

    Consecutive segments of the same split are joined (a window may span their boundary) unless the logged
    position jumps there (separately recorded experiments glued together): a step larger than 10x the 99.9th
    percentile of per-sample steps breaks the run."""
    n = int(round(length / data.dt))
    starts = []
    T = len(data.seg)
    step = np.max(np.abs(np.diff(data.q, axis=0)), axis=1)
    jump = step > 10 * np.percentile(step, 99.9) + 1e-12
    brk = (np.diff(data.heldout.astype(int)) != 0) | ((np.diff(data.seg) != 0) & jump)
    bounds = np.flatnonzero(brk) + 1
    edges = np.concatenate([[0], bounds, [T]])
    for a, b in zip(edges[:-1], edges[1:]):
        if bool(data.heldout[a]) != heldout:
            continue
        k = a
        while k + n + 1 <= b:
            starts.append(k)
            k += n
    return np.array(starts, dtype=int)


def fit_windows(data: Data, residual: np.ndarray) -> np.ndarray:
    """Start samples of the (at most MAX_FIT_WINDOWS) 0.5 s fitting windows in the training split.

    Half where the nominal replay misses the measurement most (a missing effect that acts only in some
    conditions, e.g. a torque limit in fast swings, shows there), half spread evenly over the training data
    (so a fit may not buy those at the expense of ordinary motion). Informative = large output error of the
    nominal, or large equation-error residual (local in time: it shows where an effect acts even when the
    free-run error of that window stays small)."""
    n_fit = int(round(FIT_WINDOW / data.dt))
    fit_starts = windows(data, FIT_WINDOW, heldout=False)
    if len(fit_starts) <= MAX_FIT_WINDOWS:
        return fit_starts
    e_all = window_errors(data, replay_windows(data, [{}], fit_starts, n_fit), fit_starts)[0]
    r_all = np.stack([np.mean(residual[k:k + n_fit] ** 2, axis=0) for k in fit_starts])
    score = np.maximum(np.max(e_all / (np.mean(e_all, axis=0) + 1e-18), axis=1),
                       np.max(r_all / (np.mean(r_all, axis=0) + 1e-18), axis=1))
    top = list(np.argsort(score)[::-1][:MAX_FIT_WINDOWS // 2])
    rest = [i for i in range(len(fit_starts)) if i not in top]
    even = [rest[i] for i in np.linspace(0, len(rest) - 1, MAX_FIT_WINDOWS - len(top)).round().astype(int)]
    return fit_starts[np.sort(np.array(top + even, dtype=int))]


def covering_windows(mask: np.ndarray, n: int) -> np.ndarray:
    """Start samples of n-sample windows that cover every contiguous run of ``mask`` (T,): tiled from the
    run's start, plus one window ending at the run's end when a tail is left (it overlaps the previous
    one). Used for the held-out experiment of a cross-validation fold, scored as one unit."""
    starts: list[int] = []
    T = len(mask)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    for a, b in zip(edges[0::2], edges[1::2]):
        last = min(b, T) - 1 - n  # a window's samples are k0+1 .. k0+n, inside [a, b)
        if last < a:
            continue
        run = list(range(a, last + 1, n))
        if run[-1] < last:
            run.append(last)
        starts += run
    return np.array(starts, dtype=int)


def _bucket(n: int) -> int:
    """World counts are rounded up (padding worlds replay the nominal) so few model sizes get built."""
    if n <= 64:
        return 1 << max(int(np.ceil(np.log2(max(n, 1)))), 3)
    return int(np.ceil(n / 64) * 64)


def replay_windows(data: Data, params_list: list[dict], starts: np.ndarray, n: int,
                   substep_factor: int = 1) -> np.ndarray:
    """Replay windows for every parameter set: (P, W, n, J) measured-frame positions."""
    P, W = len(params_list), len(starts)
    J = len(data.spec.joint_names)
    return np.stack(replay_sets(data, [(p, starts) for p in params_list], n, substep_factor)).reshape(P, W, n, J)


def replay_sets(data: Data, items: list[tuple[dict, np.ndarray]], n: int, substep_factor: int = 1) -> list[np.ndarray]:
    """One batched replay of several (parameter set, window starts) pairs, each with its own windows (the
    folds of ``segment_cv``): a list of (W_i, n, J) measured-frame positions."""
    sizes = [len(st) for _, st in items]
    tot = int(sum(sizes))
    N = _bucket(tot)
    rep = data.replay(N, substep_factor)
    J = len(data.spec.joint_names)
    base = null_params(N, J)
    k = 0
    for p, st in items:
        for _ in range(len(st)):
            fx.to_sim(p, base, k)
            k += 1
    rep.set_params(base, data.kp, data.kd)
    k0 = np.concatenate([np.asarray(st, int) for _, st in items] + [np.full(N - tot, items[0][1][0], int)])
    q0, qd0 = data.q[k0], data.qd[k0]
    q = rep.run(data.rec.t, data.rec.q_cmd, data.qd_cmd, k0, n, q0, qd0).q
    return np.split(q[:tot], np.cumsum(sizes)[:-1])


def window_errors(data: Data, sim_q: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Squared error per (P, W, J), averaged over the window samples."""
    n = sim_q.shape[2]
    idx = starts[:, None] + 1 + np.arange(n)[None, :]
    real = data.q[idx]  # (W, n, J)
    return np.mean((sim_q - real[None]) ** 2, axis=2)


LOG2 = float(np.log(2.0))


def evidence(err_base: np.ndarray, err_hyp: np.ndarray, floor_w: np.ndarray, q_base: np.ndarray | None = None,
             q_hyp: np.ndarray | None = None, diff: np.ndarray | None = None,
             units: np.ndarray | None = None) -> dict:
    """Held-out evidence that a hypothesis improves on a base model beyond what numerics could explain.

    err_* (W, J): per held-out window and joint mean squared output error; floor_w (W, J): the base model's
    numerical floor (squared time-step error) per window and joint. A term that is not physically present
    can at best absorb the numerical error of each window and joint, e_h >= e_b - f, so for *any* set of
    (window, joint) elements the pooled ratio sum(e_b + f) / sum(e_h + f) <= 2. The statistic is that pooled
    log-ratio over the *informative* elements: the held-out windows and joints where the hypothesis
    predicts something different from the base (mean squared difference of the two replays above that
    element's floor; chosen from the two predictions alone, never from the measurement: an effect that acts
    only in some conditions, e.g. a torque limit in fast moves of one joint, says nothing about the windows
    where it is inactive nor about the joints it does not move, and they would only dilute the ratio). Its
    lower bound is the smallest pooled log-ratio with any one informative window left out (the improvement
    may not rest on one window). Accepted when that bound exceeds log 2, the pooled gain exceeds the pooled
    floor and the overall held-out RMSE improves. Without the replays (q_*) or their mean squared
    difference (``diff``, (W, J)), every element counts.

    ``units`` (W,) groups windows into the units that are left out one at a time (default: every window is
    its own unit). Segment cross-validation (``segment_cv``) pools several folds: the windows of one
    held-out experiment come from one fold's fit and leave together."""
    W = len(err_base)
    f = floor_w.mean(axis=1)
    if q_base is not None and q_hyp is not None:
        diff = np.mean((q_hyp - q_base) ** 2, axis=1)
    inf_ = diff > floor_w if diff is not None else np.ones(err_base.shape, bool)  # (W, J)
    units = np.arange(W) if units is None else np.asarray(units)
    num = np.sum(np.where(inf_, err_base + floor_w, 0.0), axis=1)  # (W,) sums over informative joints
    den = np.sum(np.where(inf_, err_hyp + floor_w, 0.0), axis=1)
    # per unit sums; a unit is informative when any of its elements is
    uid, uinv = np.unique(units[inf_.any(axis=1)], return_inverse=True)
    n = len(uid)
    keep = inf_.any(axis=1)
    num, den = num[keep], den[keep]
    num_u, den_u = np.bincount(uinv, num, n), np.bincount(uinv, den, n)
    pooled = float(np.log((num.sum() + 1e-30) / (den.sum() + 1e-30))) if n else 0.0
    if n >= 2:
        loo = np.log((num.sum() - num_u + 1e-30) / (den.sum() - den_u + 1e-30))
        lcb = float(loo.min())
    else:
        lcb = -np.inf
    eb, eh = err_base.mean(axis=1), err_hyp.mean(axis=1)
    base_mse = float(eb.mean())
    gain = float((eb - eh).mean())
    return {"gain": gain, "floor": float(f.mean()), "log_ratio": pooled, "log_ratio_lcb": lcb,
            "threshold": LOG2, "windows": n, "windows_total": len(eb), "share": gain / base_mse if base_mse > 0 else 0.0,
            "rmse_base": float(np.sqrt(base_mse)), "rmse_hyp": float(np.sqrt(eh.mean())),
            "passed": bool(lcb > LOG2 and gain > f.mean() and eh.mean() < eb.mean())}


def _indistinguishable(fits: dict, a: str, b: str, floor_w: np.ndarray) -> tuple[bool, float]:
    """Paired two-sided t test (95 %) of the floor-regularised log MSE of two hypotheses over held-out windows."""
    f = floor_w.mean(axis=1)
    d = np.log((fits[a]["err"]["heldout"].mean(axis=1) + f) / (fits[b]["err"]["heldout"].mean(axis=1) + f))
    n = len(d)
    if n < 2:
        return True, 0.0
    tstat = float(d.mean() / (d.std(ddof=1) / np.sqrt(n) + 1e-30))
    return abs(tstat) < float(student_t.ppf(0.975, n - 1)), tstat


def oe_score(err_h: np.ndarray, err_0: np.ndarray) -> float:
    """Share of the pooled held-out MSE removed: 1 - MSE_hyp / MSE_base (all joints, all windows)."""
    return float(1 - (np.mean(err_h) + 1e-14) / (np.mean(err_0) + 1e-14))


@dataclass
class Diagnosis:
    screen: dict
    hypotheses: list
    selected: list
    rmse: dict
    confounds: list
    split: dict
    fits: dict
    data: Data
    traces: dict
    floor: dict = field(default_factory=dict)
    retuned: list = field(default_factory=list)
    signatures: dict = field(default_factory=dict)


def diagnose(rec: Recording, spec: RobotSpec, nominal: Nominal, generations: int = 8, popsize: int = 8,
             polish_iters: int = 2, top_k: int = TOP_K, log=print) -> Diagnosis:
    data = prepare(rec, spec, nominal)
    J = len(spec.joint_names)
    log("screening (equation error)")
    ee = equation_error(data)
    data.heldout = balanced_split(data, ee)
    scr = screen(data, ee)
    present = set(nominal.present)
    ranked = sorted((n for n in fx.EFFECTS), key=lambda n: -scr["effects"][n]["score"])
    cands = [n for n in ranked if scr["effects"][n]["score"] > SCREEN_MIN
             and (fx.LIB[n].per_joint is False or scr["effects"][n]["joints"])][:top_k]
    n_fit = int(round(FIT_WINDOW / data.dt))
    fit_starts = fit_windows(data, scr["residual"])
    if len(fit_starts) == 0:
        raise InputError("recording: no training window of 0.5 s inside one segment; segments too short")
    ev_len = EVAL_WINDOW if len(windows(data, EVAL_WINDOW, True)) >= 4 and len(windows(data, EVAL_WINDOW, False)) else FIT_WINDOW
    ev = {"train": windows(data, ev_len, False), "heldout": windows(data, ev_len, True)}
    if len(ev["heldout"]) == 0 or len(ev["train"]) == 0:
        raise InputError("recording: no held-out window of 0.5 s inside one segment; need >= 3 segments of >= 0.5 s")
    n_ev = int(round(ev_len / data.dt))
    log(f"nominal replay: {len(ev['train'])} train / {len(ev['heldout'])} held-out windows of {ev_len:g} s")
    fit_err0 = window_errors(data, replay_windows(data, [{}], fit_starts, n_fit), fit_starts)[0]
    norm = np.mean(fit_err0, axis=0) + 1e-12  # per-joint normaliser of the fit cost
    idx_fit = fit_starts[:, None] + 1 + np.arange(n_fit)[None, :]
    real_fit = data.q[idx_fit]  # (W, n, J)

    def hyp(effs: list[str], seed_from: dict | None = None, screens: dict | None = None) -> Hypothesis:
        sc = {e: (screens or {}).get(e, scr)["effects"][e] for e in effs}  # which screen proposed the effect
        h = Hypothesis({e: (sc[e]["joints"] if fx.LIB[e].per_joint else []) for e in effs}, J)
        for e in effs:
            h.seed[e] = dict(sc[e]["seed"])
        if "torque_limit" in effs:
            # a limit is searched (log axis) between 0.5 % and 120 % of the largest drive torque the nominal PD
            # would apply along the measured trajectory (that torque is inflated where the real drive saturated)
            for j in h.effects["torque_limit"]:
                h.joint_bounds[("torque_limit", "limit", j)] = (max(0.005 * scr["tau_max"][j], 1e-3),
                                                                1.2 * scr["tau_max"][j])
        if seed_from:
            h.seed.update(seed_from)
        return h

    def cost_fn(batch):
        err = window_errors(data, replay_windows(data, [p for _, p in batch], fit_starts, n_fit), fit_starts)
        return np.mean(np.mean(err, axis=1) / norm, axis=1)

    def resid_fn(batch):
        q = replay_windows(data, [p for _, p in batch], fit_starts, n_fit)  # (B, W, n, J)
        r = (q - real_fit[None]) / np.sqrt(norm)
        return r.reshape(len(batch), len(fit_starts), -1)

    def evaluate(param_sets: list[dict], splits=("heldout",)) -> dict:
        """Window errors per split; the held-out trajectories are kept for the plots."""
        out = {}
        for split in splits:
            q = replay_windows(data, param_sets, ev[split], n_ev)
            out[split] = window_errors(data, q, ev[split])
            if split == "heldout":
                out["q_heldout"] = q
        return out

    def fit(hyps: list[Hypothesis]) -> list[dict]:
        res = fit_lockstep(hyps, lambda b: cost_fn(b), generations=generations, popsize=popsize)
        if polish_iters > 0:
            polish(hyps, res, resid_fn, iters=polish_iters)
        return res

    # numerical floor: the nominal's own time-discretisation error on the held-out windows. The replay
    # integrator is first order, so err(h) ~ 2 (q_h - q_h/2) (Richardson); a spurious extra term can at most
    # absorb this much of the error.
    st = ev["heldout"]
    q_h = replay_windows(data, [{}], st, n_ev)[0]
    q_h2 = replay_windows(data, [{}], st, n_ev, substep_factor=2)[0]
    floor_w = np.mean((2 * (q_h - q_h2)) ** 2, axis=1)  # (W, J)
    floor = float(np.mean(floor_w))
    log(f"numerical floor of the nominal replay: RMSE {np.sqrt(floor):.2e} rad")

    def segment_cv(thin: list[str]) -> dict:
        """Leave-one-experiment-out evidence for the singles ``thin`` (see ``evidence``, ``units``).

        Candidate experiments are the training segments, each scored on windows covering it. Those held out
        in turn (at most CV_FOLDS, most affected first) are the ones where the single's fit on the whole
        training split changes the replay by more than the nominal's numerical floor: elsewhere a fold could
        only give uninformative windows. That choice uses the two predictions alone, never the measurement.
        Fold f is fitted on the training split without experiment s_f (seed: the screen on that data; same
        effect and joints; half the CMA-ES generations, the same LM polish; all folds of all singles in
        lock-step) and scored on s_f. The split's held-out segments stay out of every fold. Units: each
        held-out window of the split, and each fold's experiment."""
        tr_segs = [int(x) for x in np.unique(data.seg[~data.heldout])]
        cover = {sg: covering_windows(data.seg == sg, n_fit) for sg in tr_segs}
        cover = {sg: c for sg, c in cover.items() if len(c)}
        if not cover:
            return {}
        allst = np.concatenate(list(cover.values()))
        owner = np.concatenate([np.full(len(c), sg) for sg, c in cover.items()])
        q_all = replay_windows(data, [{}] + [fits[k]["params"] for k in thin], allst, n_fit)
        q_all2 = replay_windows(data, [{}], allst, n_fit, substep_factor=2)[0]
        fl_all = np.mean((2 * (q_all[0] - q_all2)) ** 2, axis=1)  # (W, J)
        real_all = data.q[allst[:, None] + 1 + np.arange(n_fit)[None, :]]
        eb_all = np.mean((q_all[0] - real_all) ** 2, axis=1)
        folds = []  # (label, segment)
        for i, k in enumerate(thin):
            d_all = np.sum(np.mean((q_all[1 + i] - q_all[0]) ** 2, axis=1), axis=1)
            act = {sg: float(d_all[owner == sg].sum() / (fl_all[owner == sg].sum() + 1e-30)) for sg in cover}
            folds += [(k, sg) for sg in sorted(act, key=lambda x: -act[x]) if act[sg] > 1.0][:CV_FOLDS]
        fst = {}
        for sg in dict.fromkeys(sg for _, sg in folds):
            d_s = dataclasses.replace(data, heldout=data.heldout | (data.seg == sg))
            fst[sg] = (fit_windows(d_s, scr["residual"]), screen(d_s, ee))
        folds = [(k, sg) for k, sg in folds if len(fst[sg][0])]
        if not folds:
            return {}
        hyps_cv = []
        for k, sg in folds:
            h0 = fits[k]["hyp"]
            h = Hypothesis(dict(h0.effects), J, joint_bounds=dict(h0.joint_bounds))
            h.seed = {e: dict(fst[sg][1]["effects"][e]["seed"]) for e in h0.effects}
            hyps_cv.append(h)
        starts = [fst[sg][0] for _, sg in folds]
        real = [data.q[st_[:, None] + 1 + np.arange(n_fit)[None, :]] for st_ in starts]
        q0 = replay_sets(data, [({}, st_) for st_ in starts], n_fit)
        norms = [np.mean(np.mean((q - r) ** 2, axis=1), axis=0) + 1e-12 for q, r in zip(q0, real)]
        W = max(len(st_) for st_ in starts)

        def cv_resid(batch):
            qs = replay_sets(data, [(p, starts[i]) for i, p in batch], n_fit)
            out = np.zeros((len(batch), W, n_fit * J))
            for b, ((i, _), q) in enumerate(zip(batch, qs)):
                out[b, :len(starts[i])] = ((q - real[i]) / np.sqrt(norms[i])).reshape(len(starts[i]), -1)
            return out

        def cv_cost(batch):
            qs = replay_sets(data, [(p, starts[i]) for i, p in batch], n_fit)
            return np.array([np.mean(np.mean((q - real[i]) ** 2, axis=1) / norms[i]) for (i, _), q in zip(batch, qs)])

        res = fit_lockstep(hyps_cv, cv_cost, generations=max(generations // 2, 2), popsize=popsize)
        if polish_iters > 0:
            polish(hyps_cv, res, cv_resid, iters=polish_iters)
        qe = replay_sets(data, [(r["params"], cover[sg]) for r, (_, sg) in zip(res, folds)], n_fit)
        out = {}
        for i, k in enumerate(thin):
            eb, eh, fl = [base_err["heldout"]], [fits[k]["err"]["heldout"]], [floor_w]
            df, un = [np.mean((fits[k]["q_heldout"] - q_h) ** 2, axis=1)], [np.arange(len(floor_w))]
            segs = []
            for f, (kk, sg) in enumerate(folds):
                if kk != k:
                    continue
                m = owner == sg
                eb.append(eb_all[m])
                eh.append(np.mean((qe[f] - real_all[m]) ** 2, axis=1))
                fl.append(fl_all[m])
                df.append(np.mean((qe[f] - q_all[0][m]) ** 2, axis=1))
                un.append(np.full(int(m.sum()), len(floor_w) + f))
                segs.append(int(sg))
            if not segs:
                continue
            e = evidence(np.concatenate(eb), np.concatenate(eh), np.concatenate(fl), diff=np.concatenate(df),
                         units=np.concatenate(un))
            out[k] = {**e, "cv_segments": segs, "split_evidence": fits[k]["evidence"]}
        return out

    fits: dict[str, dict] = {}
    singles = [hyp([c]) for c in cands]
    if singles:
        log(f"fitting {[h.label() for h in singles]} by CMA-ES ({generations} generations x {popsize})")
        for h, r in zip(singles, fit(singles)):
            fits[h.label()] = {"hyp": h, **r}
    labels = list(fits)
    base_err = {"heldout": window_errors(data, q_h[None], st)[0]}
    evals = evaluate([fits[k]["params"] for k in labels]) if labels else {}
    for i, k in enumerate(labels):
        fits[k]["err"] = {"heldout": evals["heldout"][i]}
        fits[k]["q_heldout"] = evals["q_heldout"][i]
        fits[k]["score"] = oe_score(fits[k]["err"]["heldout"], base_err["heldout"])
        fits[k]["evidence"] = evidence(base_err["heldout"], fits[k]["err"]["heldout"], floor_w, q_h, fits[k]["q_heldout"])
        log(f"  {k}: held-out RMSE {fits[k]['evidence']['rmse_base']:.2e} -> {fits[k]['evidence']['rmse_hyp']:.2e}, "
            f"log-ratio LCB {fits[k]['evidence']['log_ratio_lcb']:.2f} vs log 2: "
            f"{'pass' if fits[k]['evidence']['passed'] else 'fail'}")
    # segment cross-validation for singles the held-out split cannot test: fewer than two held-out windows
    # where the fit predicts anything different from the nominal (a torque limit reached only in training
    # experiments). Each training experiment where the fit acts is held out in turn and the effect re-fitted
    # on the other training experiments; the folds' held-out evidence is pooled with the split's
    thin = [k for k in labels if fits[k]["evidence"]["windows"] < 2]
    if thin:
        for k, ev_cv in segment_cv(thin).items():
            fits[k]["evidence"] = ev_cv
            log(f"  {k} (segment cross-validation, held-out experiments {ev_cv['cv_segments']}): "
                f"{ev_cv['windows']} informative units, pooled log-ratio {ev_cv['log_ratio']:.2f}, "
                f"LCB {ev_cv['log_ratio_lcb']:.2f} vs log 2: {'pass' if ev_cv['passed'] else 'fail'}")
    order = sorted(labels, key=lambda k: -fits[k]["evidence"]["gain"])
    passed = [k for k in order if fits[k]["evidence"]["passed"]]
    selected_label = passed[0] if passed else None
    if selected_label:
        # parsimony: a rival that the held-out data cannot tell apart from the best one and that needs fewer
        # parameters is preferred (e.g. viscous damping vs a kd scale with kp at 1, when qd_cmd = 0)
        n_par = lambda k: len(fits[k]["hyp"].coords())  # noqa: E731
        ties = [k for k in passed[1:] if n_par(k) < n_par(selected_label)
                and _indistinguishable(fits, k, selected_label, floor_w)[0]]
        if ties:
            log(f"  {ties[0]} is indistinguishable from {selected_label} on held-out data with fewer parameters")
            selected_label = min(ties, key=lambda k: (n_par(k), -fits[k]["evidence"]["gain"]))
    # second effect (forward selection with backward check): a pair is fitted when the best single leaves
    # held-out error clearly above the numerical floor (pooled MSE > 2 floors with any one window left out), or,
    # when no single passes, when the nominal's error is clearly above it (two effects that each explain part of the
    # error can each fail alone). A pair is selected only if it passes the held-out test against the nominal,
    # against each of its own single fits (both effects are needed) and against the selected single.
    def left_over(err):
        """Pooled held-out MSE over the pooled floor, with any one window left out (the smallest)."""
        e, f = err.mean(axis=1), floor_w.mean(axis=1)
        if len(e) < 2:
            return 0.0
        return float(np.min((e.sum() - e) / (f.sum() - f + 1e-30)))

    ref = selected_label
    left = left_over(fits[ref]["err"]["heldout"] if ref else base_err["heldout"])
    useful = [k for k in order if fits[k]["evidence"]["gain"] > 0]
    combos, screens = [], {}
    if left <= 2.0 or not useful:
        # what is left is within twice the numerical error (a complete model leaves about 1x)
        log(f"{ref or 'nominal'} leaves held-out MSE {left:.2f}x the floor (leave-one-out min): no pair fit")
    else:
        # anchor: the selected single, else the single with the largest held-out gain. The second effect is
        # screened again on the equation error the anchor leaves (forward selection), and the fitted
        # runners-up are kept (two effects that each explain part of the error can lose, one by one, to a
        # flexible single that mimics both)
        anchor = ref or useful[0]
        scr2 = screen(given(data, fits[anchor]["params"]))
        second = [n for n in sorted(fx.EFFECTS, key=lambda n: -scr2["effects"][n]["score"])
                  if n != anchor and scr2["effects"][n]["score"] > SCREEN_MIN
                  and (fx.LIB[n].per_joint is False or scr2["effects"][n]["joints"])][:2]
        log(f"screen of what {anchor} leaves: {[(n, round(scr2['effects'][n]['score'], 4)) for n in second]}")
        # an effect the second screen proposes takes its joints and seed from that screen (the residual the
        # anchor leaves), not from its single fit, which had to mimic the anchor's effect as well
        screens = {n: scr2 for n in second}
        rest = [k for k in useful if k != anchor][:2]
        combos = [(anchor, k) for k in dict.fromkeys(second + rest)]
        if len(rest) == 2:
            combos.append(tuple(rest))
        combos = combos[:3]
    if combos:
        pairs = [hyp(list(c), seed_from={e: fits[e]["params"][e] for e in c if e in fits
                                         and (e == c[0] or e not in screens)}, screens=screens if c[0] == anchor else {})
                 for c in combos]
        # an effect of a pair that was never fitted alone (the screen did not rank it in the top k) is fitted
        # alone in the same lock-step stage: a pair must beat each of its effects' single fits, and a single
        # that was never tried cannot be ruled out (60 s timing case: Coulomb friction, screened 4th, entered
        # only as the second effect of a viscous-damping pair)
        extra = [e for e in dict.fromkeys(e for c in combos for e in c) if e not in fits]
        extra_h = [hyp([e]) if (not fx.LIB[e].per_joint or scr["effects"][e]["joints"]) else hyp([e], screens=screens)
                   for e in extra]
        log(f"fitting pairs {[h.label() for h in pairs]}" + (f" and singles {extra}" if extra else ""))
        res = fit(pairs + extra_h)
        res, res_x = res[:len(pairs)], res[len(pairs):]
        if extra:
            ex = evaluate([r["params"] for r in res_x])
            for i, (e, h, r) in enumerate(zip(extra, extra_h, res_x)):
                fits[e] = {"hyp": h, **r, "err": {"heldout": ex["heldout"][i]}, "q_heldout": ex["q_heldout"][i],
                           "score": oe_score(ex["heldout"][i], base_err["heldout"]),
                           "evidence": evidence(base_err["heldout"], ex["heldout"][i], floor_w, q_h, ex["q_heldout"][i])}
                log(f"  {e}: held-out RMSE {fits[e]['evidence']['rmse_base']:.2e} -> {fits[e]['evidence']['rmse_hyp']:.2e}, "
                    f"log-ratio LCB {fits[e]['evidence']['log_ratio_lcb']:.2f} vs log 2: "
                    f"{'pass' if fits[e]['evidence']['passed'] else 'fail'}")
        # backward check: each pair also without one of its effects, the other kept at the pair's values (a pair
        # must not pass only because its re-fit improved the first effect's parameters)
        reduced = [{e: v for e, v in r["params"].items() if e != drop} for r in res for drop in r["params"]]
        pe = evaluate([r["params"] for r in res] + reduced)
        nr = len(res)
        for i, (h, r) in enumerate(zip(pairs, res)):
            err = {"heldout": pe["heldout"][i]}
            r["q_heldout"] = pe["q_heldout"][i]
            rivals = [k for k in dict.fromkeys([*combos[i], *([ref] if ref else [])]) if k in fits]
            over = {k: evidence(fits[k]["err"]["heldout"], err["heldout"], floor_w, fits[k]["q_heldout"],
                                r["q_heldout"]) for k in rivals}
            for m, drop in enumerate(r["params"]):
                kk = nr + 2 * i + m
                over[f"pair without {drop}"] = evidence(pe["heldout"][kk], err["heldout"], floor_w,
                                                        pe["q_heldout"][kk], r["q_heldout"])
            ev_base = evidence(base_err["heldout"], err["heldout"], floor_w, q_h, r["q_heldout"])
            worst = min(over, key=lambda k: over[k]["log_ratio_lcb"])
            fits[h.label()] = {"hyp": h, **r, "err": err, "score": oe_score(err["heldout"], base_err["heldout"]),
                               "evidence": ev_base, "evidence_over_single": over[worst], "over": over,
                               "pair_passed": ev_base["passed"] and all(o["passed"] for o in over.values())}
            log(f"  {h.label()}: over nominal LCB {ev_base['log_ratio_lcb']:.2f}, over "
                + ", ".join(f"{k} {o['log_ratio_lcb']:.2f}" for k, o in over.items())
                + f" vs log 2: {'pass' if fits[h.label()]['pair_passed'] else 'fail'}")
        ok = sorted((h.label() for h in pairs if fits[h.label()]["pair_passed"]), key=lambda k: -fits[k]["evidence"]["gain"])
        if ok:
            best = ok[0]
            n_par = lambda k: len(fits[k]["hyp"].coords())  # noqa: E731
            ties = [k for k in ok[1:] if n_par(k) < n_par(best) and _indistinguishable(fits, k, best, floor_w)[0]]
            selected_label = min(ties, key=lambda k: (n_par(k), -fits[k]["evidence"]["gain"])) if ties else best
        else:
            # no pair passes: a single fitted only now may still beat the selected one
            late = sorted((e for e in extra if fits[e]["evidence"]["passed"]), key=lambda k: -fits[k]["evidence"]["gain"])
            if late and (selected_label is None or fits[late[0]]["evidence"]["gain"] > fits[selected_label]["evidence"]["gain"]):
                log(f"  {late[0]} (fitted alone with the pairs) passes with a larger held-out gain than {selected_label}")
                selected_label = ref = late[0]
    # hypotheses: every effect, ranked by held-out evidence where fitted, else by the screen
    hyps_out = []
    for n in fx.EFFECTS:
        e = scr["effects"][n]
        joints = [spec.joint_names[j] for j in e["joints"]] if fx.LIB[n].per_joint else _robot_joints(spec, n)
        f = fits.get(n)
        item = {"effect": n, "joints": joints, "in_nominal": n in present, "screen_score": round(e["score"], 5),
                "score": round(f["score"], 4) if f else None,
                "evidence": {k: (round(v, 9) if isinstance(v, float) else v) for k, v in f["evidence"].items()} if f else None}
        hyps_out.append(item)
    hyps_out.sort(key=lambda h: (-(h["evidence"]["gain"] if h["evidence"] else -np.inf), -h["screen_score"]))
    selected, retuned = [], []
    final_params: dict = {}
    if selected_label:
        f = fits[selected_label]
        final_params = f["params"]
        for eff in contribution_order(f):
            joints = f["hyp"].effects[eff]
            jn = [spec.joint_names[j] for j in joints] if fx.LIB[eff].per_joint else _robot_joints(spec, eff)
            params = {}
            for p, v in f["params"][eff].items():
                std = f["std"][eff][p]
                if fx.LIB[eff].per_joint:
                    params[p] = {spec.joint_names[j]: {"value": float(v[j]), "std": float(std[j])} for j in joints}
                else:
                    params[p] = {"value": float(v), "std": float(std)}
            # evidence: a single's own test; for the second of a pair (or both, when no single passed alone)
            # the pair's test against the single fits
            single_ok = eff == ref and fits[eff]["evidence"]["passed"]
            item = {"effect": eff, "joints": jn, "params": params,
                    "evidence": fits[eff]["evidence"] if single_ok else f.get("evidence_over_single", f["evidence"])}
            # an effect the nominal already has is not missing: its parameter was off (reported separately)
            (retuned if eff in present else selected).append(item)
    confounds = _confounds(fits, labels, selected_label, spec, floor_w)
    # training-split RMSE only for the nominal and the final model (one batched replay)
    tr_err = evaluate([{}, final_params], ("train",))["train"]
    base_err["train"] = tr_err[0]
    fitted_err = {"heldout": fits[selected_label]["err"]["heldout"] if selected_label else base_err["heldout"],
                  "train": tr_err[1]}
    rmse = {}
    for which, errs in (("nominal", base_err), ("fitted", fitted_err)):
        rmse[which] = {}
        for s_ in ("train", "heldout"):
            per = np.sqrt(np.mean(errs[s_], axis=0))
            rmse[which][s_] = {**{spec.joint_names[j]: float(per[j]) for j in range(J)},
                               "overall": float(np.sqrt(np.mean(errs[s_])))}
    # traces for plots: held-out windows, real / nominal / fitted
    qf = fits[selected_label]["q_heldout"] if selected_label else q_h
    traces = {"starts": st, "n": n_ev, "nominal": q_h, "fitted": qf}
    signatures = _signatures(data, st, n_ev, q_h, qf, floor_w)
    split = {"heldout_segments": [int(x) for x in np.unique(data.seg[data.heldout])],
             "eval_window": n_ev * data.dt, "heldout_starts": st.tolist(), "train_starts": ev["train"].tolist(),
             "fit_starts": fit_starts.tolist()}
    floor_out = {"rmse": float(np.sqrt(floor)), "per_joint": {spec.joint_names[j]: float(np.sqrt(np.mean(floor_w[:, j])))
                                                              for j in range(J)},
                 "method": "2·(q_h − q_h/2): Richardson estimate of the nominal replay's first-order time-step error"}
    return Diagnosis(scr, hyps_out, selected, rmse, confounds, split, fits, data, traces, floor_out, retuned, signatures)


def contribution_order(f: dict) -> list[str]:
    """The effects of a selected fit in reporting order. A pair is listed by each effect's held-out
    contribution: the held-out MSE gain of the pair over the pair without that effect (the other kept at
    the pair's values), largest first, not by which effect anchored the search (an effect that takes part
    of another's error can pass alone first: viscous damping for a Coulomb friction the screen ranked 4th)."""
    effs = list(f["hyp"].effects)
    over = f.get("over", {})
    if all(f"pair without {e}" in over for e in effs):
        effs.sort(key=lambda e: -over[f"pair without {e}"]["gain"])
    return effs


def _signatures(data: Data, st: np.ndarray, n: int, q_nom: np.ndarray, q_fit: np.ndarray, floor_w: np.ndarray) -> dict:
    """Does the mismatch's signature disappear after the fit? Per joint, on the held-out windows: the output
    error's RMSE relative to the numerical floor, and its correlation with the nominal's error (what is left of
    the original error pattern), before and after."""
    idx = st[:, None] + 1 + np.arange(n)[None, :]
    real = data.q[idx]
    e0, e1 = q_nom - real, q_fit - real
    out = {}
    for j, name in enumerate(data.spec.joint_names):
        fl = float(np.sqrt(np.mean(floor_w[:, j]))) + 1e-12
        a, b = e0[..., j].reshape(-1), e1[..., j].reshape(-1)
        proj = float(np.dot(a, b) / (np.dot(a, a) + 1e-30))  # share of the nominal error pattern left
        out[name] = {"nominal_over_floor": float(np.sqrt(np.mean(a**2)) / fl),
                     "fitted_over_floor": float(np.sqrt(np.mean(b**2)) / fl),
                     "pattern_left": proj}
    return out


def _confounds(fits: dict, labels: list, selected_label: str | None, spec: RobotSpec, floor_w: np.ndarray) -> list:
    """Confounded pairs: (a) rival single hypotheses whose held-out errors are not significantly different
    (paired t of the floor-regularised log MSE over held-out windows) while both pass; (b) inside the selected fit,
    parameters whose estimates are strongly correlated (|ρ| > 0.9 in the sandwich covariance)."""
    out = []
    good = [k for k in labels if fits[k]["evidence"]["passed"]]
    top = selected_label.split("+")[0] if selected_label else None
    for i, a in enumerate(good):
        for b in good[i + 1:]:
            if top not in (a, b):
                continue  # only rivals of the selected effect matter
            same, tstat = _indistinguishable(fits, a, b, floor_w)
            if same:
                out.append({"effects": [a, b], "kind": "held-out evidence indistinguishable",
                            "scores": [round(fits[a]["score"], 4), round(fits[b]["score"], 4)],
                            "t": round(tstat, 3), "advice": _advice(a, b)})
    if selected_label and "corr" in fits[selected_label]:
        f = fits[selected_label]
        c, co = f["corr"], f["coords"]
        for i in range(len(co)):
            for j in range(i + 1, len(co)):
                if abs(c[i, j]) > 0.9:
                    na = f"{co[i][0]}.{co[i][1]}" + (f"[{spec.joint_names[co[i][2]]}]" if co[i][2] is not None else "")
                    nb = f"{co[j][0]}.{co[j][1]}" + (f"[{spec.joint_names[co[j][2]]}]" if co[j][2] is not None else "")
                    out.append({"effects": [co[i][0], co[j][0]], "kind": "parameter correlation",
                                "params": [na, nb], "corr": round(float(c[i, j]), 3),
                                "advice": _advice(co[i][0], co[j][0])})
    return out


def _robot_joints(spec: RobotSpec, eff: str) -> list[str]:
    if eff == "belt_coupling" and spec.belt_pair:
        return list(spec.belt_pair)
    return list(spec.joint_names)


def _advice(a: str, b: str) -> str:
    pair = {a, b}
    if a == b == "gain_mismatch":
        return "kp and kd scales trade off on this excitation: add slow holds/ramps (kp only) and fast sweeps (kd)"
    if a == b:
        return "parameters of one effect trade off on this excitation: excite the joints separately"
    if pair == {"viscous_damping", "gain_mismatch"}:
        return "sweep with a velocity feed-forward (qd_cmd != 0) to separate kd error from viscous damping"
    if "actuation_delay" in pair:
        return "add higher-frequency sweeps: delay lags phase ∝ f at constant magnitude"
    if "encoder_offset" in pair or "payload_mass" in pair:
        return "add static holds at several configurations: offset is constant, payload load follows gravity"
    return "add experiments that excite one of the two effects alone (e.g. slow sweeps vs. fast swings)"
