"""Diagnosis pipeline: screen (equation error) -> confirm (output-error CMA-ES fits) -> decide -> report data.

1. Prepare: measured q, qd (logged or Savitzky-Golay), qdd; segments (logged experiments or 3 s blocks),
   every third segment held out.
2. Screen: the torque residual r = tau_drive_nominal - ID(q, qd, qdd) on the measured trajectory; each
   effect's signature is fitted on training segments (linear least squares, or a 1-D profile for nonlinear
   parameters) and scored by the share of held-out residual it explains, per joint.
3. Confirm: the top screened effects are fitted by output error with CMA-ES over multiple-shooting windows
   re-initialised from measured states (all hypotheses × population × windows as parallel worlds); the
   held-out output error decides. A second effect is added only if it improves the held-out error again.
4. Nothing is selected when no hypothesis improves the held-out output error beyond the acceptance margin.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.signal import savgol_filter

from legged_badminton.errors import InputError
from legged_badminton.sysid import effects as fx
from legged_badminton.sysid.fit import Hypothesis, fit_lockstep
from legged_badminton.sysid.recording import Recording
from legged_badminton.sysid.sim import BatchedReplay, Nominal, RobotSpec, null_params, with_gains

ACCEPT = 0.3  # held-out output-error score an effect must reach (1 - geo-mean of RMSE² ratios)
SCREEN_MIN = 0.03  # held-out share of torque residual an effect must explain to be tried
JOINT_MIN = 0.05  # per-joint share for the joint to be part of a hypothesis
FIT_WINDOW = 0.5  # [s] multiple-shooting window for fitting
EVAL_WINDOW = 1.0  # [s] window for held-out RMSE
MAX_FIT_WINDOWS = 8
TOP_K = 3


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

    @property
    def dt(self):
        return self.rec.dt

    def replay(self, n_worlds: int) -> BatchedReplay:
        # models are cached per size; building one costs seconds on CPU
        if n_worlds not in self.replays:
            spec = with_gains(self.spec, self.kp, self.kd)
            self.replays[n_worlds] = BatchedReplay(spec, self.nominal, n_worlds, self.dt)
        return self.replays[n_worlds]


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


def nominal_drive(data: Data, q_cmd: np.ndarray | None = None, **kw) -> np.ndarray:
    """Nominal drive torque from the measured state (keyword overrides: ratio, limit, half_width)."""
    nom = data.nominal
    args = dict(ratio=nom.ratio, limit=nom.limit if np.all(np.isfinite(nom.limit)) else None,
                sat=nom.sat, omega_lim=nom.omega_lim)
    args.update(kw)
    return fx.drive_torque(data.q, data.qd, data.rec.q_cmd if q_cmd is None else q_cmd, data.qd_cmd, data.kp,
                           data.kd, sh=data.sh, el=data.el, **args)


def _delayed(data: Data, a: np.ndarray, delay: float) -> np.ndarray:
    t = data.rec.t
    idx = np.clip(np.searchsorted(t, t - delay + 1e-9 * data.dt, side="right") - 1, 0, len(t) - 1)
    return a[idx]


def screen(data: Data) -> dict:
    """Per effect and joint: held-out share of the torque residual its signature explains, and the
    training-segment parameter estimate (seed for the output-error fit)."""
    spec, nom = data.spec, data.nominal
    J = len(spec.joint_names)
    tau0 = nominal_drive(data)
    win = int(max(7, round(0.03 / data.dt)) // 2 * 2 + 1)
    # the Savitzky-Golay smoother that produced qdd is applied to every torque column as well, so drive
    # torque and inverse dynamics see the same (zero-phase) filtering
    sm = lambda a: savgol_filter(a, win, 3, axis=0)  # noqa: E731
    q_s, qd_s = sm(data.q), sm(data.qd)
    idyn = inverse_dynamics(spec, nom, q_s, qd_s, data.qdd)
    r = sm(tau0) - idyn
    tr, ho = ~data.heldout, data.heldout
    sse0_tr = np.sum(r[tr] ** 2, axis=0) + 1e-12
    sse0_ho = np.sum(r[ho] ** 2, axis=0) + 1e-12
    out: dict[str, dict] = {}

    def linear(cols: list[np.ndarray]):
        """Per-joint least squares of r_j on the given columns (each (T, J)); returns share, coef."""
        share, coef = np.zeros(J), np.zeros((J, len(cols)))
        for j in range(J):
            X = np.stack([c[:, j] for c in cols], axis=1)
            c, *_ = np.linalg.lstsq(X[tr], r[tr, j], rcond=None)
            coef[j] = c
            share[j] = 1 - np.sum((r[ho, j] - X[ho] @ c) ** 2) / sse0_ho[j]
        return share, coef

    def profile(pred_fn, grid, per_joint=True):
        """Grid search of a nonlinear parameter: predicted residual pred_fn(value) (T, J)."""
        preds = [sm(pred_fn(v)) for v in grid]
        if per_joint:
            sse = np.array([np.sum((r[tr] - p[tr]) ** 2, axis=0) for p in preds])  # (G, J)
            best = np.argmin(sse, axis=0)
            share = np.array([1 - np.sum((r[ho, j] - preds[best[j]][ho, j]) ** 2) / sse0_ho[j] for j in range(J)])
            return share, np.asarray(grid)[best]
        sse = np.array([np.sum(np.sum((r[tr] - p[tr]) ** 2, axis=0) / sse0_tr) for p in preds])
        b = int(np.argmin(sse))
        share = 1 - np.sum((r[ho] - preds[b][ho]) ** 2, axis=0) / sse0_ho
        return share, grid[b]

    s, c = linear([sm(np.tanh(data.qd / 0.02))])
    out["coulomb_friction"] = {"share": s, "seed": {"friction": np.clip(c[:, 0], 0, None)}}
    s, c = linear([qd_s])
    out["viscous_damping"] = {"share": s, "seed": {"damping": np.clip(c[:, 0], 0, None)}}
    s, c = linear([sm(data.qdd)])
    out["armature"] = {"share": s, "seed": {"armature": np.clip(c[:, 0], 0, None)}}
    e = data.rec.q_cmd - data.q
    ed = data.qd_cmd - data.qd
    s, c = linear([sm(-data.kp * e), sm(-data.kd * ed)])
    out["gain_mismatch"] = {"share": s, "seed": {"kp_scale": np.clip(1 + c[:, 0], 0.3, 3), "kd_scale": np.clip(1 + c[:, 1], 0.3, 3)}}
    s, c = linear([-data.kp * np.ones_like(e)])
    out["encoder_offset"] = {"share": s, "seed": {"offset": np.clip(c[:, 0], -0.2, 0.2)}}
    dgrid = np.arange(1, 17) * 0.0025
    s, v = profile(lambda d: tau0 - nominal_drive(data, q_cmd=_delayed(data, data.rec.q_cmd, d)), dgrid)
    out["actuation_delay"] = {"share": s, "seed": {"delay": v}}
    wgrid = np.array([0.002, 0.005, 0.01, 0.015, 0.02, 0.03, 0.04, 0.06, 0.08])
    s, v = profile(lambda w: tau0 - nominal_drive(data, half_width=w / 2), wgrid)
    out["backlash"] = {"share": s, "seed": {"width": v}}
    tmax = np.percentile(np.abs(tau0), 99.5, axis=0)
    fr = np.linspace(0.3, 1.0, 15)
    s, v = profile(lambda f: tau0 - nominal_drive(data, limit=np.minimum(f * tmax, np.where(
        np.isfinite(nom.limit), nom.limit, np.inf))), fr)
    out["torque_limit"] = {"share": s, "seed": {"limit": v * tmax}}
    if data.sh >= 0:
        rgrid = np.linspace(-1.5, 1.5, 31) + nom.ratio
        s, v = profile(lambda rr: tau0 - nominal_drive(data, ratio=rr), rgrid, per_joint=False)
        mask = np.zeros(J, bool)
        mask[[data.sh, data.el]] = True
        out["belt_coupling"] = {"share": np.where(mask, s, 0.0), "seed": {"ratio": float(v)}}
    colm = inverse_dynamics(spec, nom, q_s, qd_s, data.qdd, extra_mass=1.0) - idyn
    a = np.sum(np.sum(colm[tr] * r[tr], axis=0) / sse0_tr) / max(np.sum(np.sum(colm[tr] ** 2, axis=0) / sse0_tr), 1e-12)
    share = 1 - np.sum((r[ho] - a * colm[ho]) ** 2, axis=0) / sse0_ho
    out["payload_mass"] = {"share": share, "seed": {"mass": float(np.clip(a, 0, 5))}}
    for name, o in out.items():
        o["score"] = float(np.sum(np.clip(o["share"], 0, None)))
        o["joints"] = [int(j) for j in np.flatnonzero(o["share"] > JOINT_MIN)]
        if not fx.LIB[name].per_joint:
            o["joints"] = []
    return {"effects": out, "residual": r, "tau_pd": tau0}


# -- output error --------------------------------------------------------------------------------

def windows(data: Data, length: float, heldout: bool) -> np.ndarray:
    """Start samples of non-overlapping windows inside single segments of the chosen split."""
    n = int(round(length / data.dt))
    starts = []
    seg, T = data.seg, len(data.seg)
    bounds = np.flatnonzero(np.diff(seg) != 0) + 1
    edges = np.concatenate([[0], bounds, [T]])
    for a, b in zip(edges[:-1], edges[1:]):
        if bool(data.heldout[a]) != heldout:
            continue
        k = a
        while k + n + 1 <= b:
            starts.append(k)
            k += n
    return np.array(starts, dtype=int)


def replay_windows(data: Data, params_list: list[dict], starts: np.ndarray, n: int) -> np.ndarray:
    """Replay windows for every parameter set: (P, W, n, J) measured-frame positions."""
    P, W = len(params_list), len(starts)
    rep = data.replay(P * W)
    J = len(data.spec.joint_names)
    base = null_params(P * W, J)
    for i, p in enumerate(params_list):
        for w in range(W):
            fx.to_sim(p, base, i * W + w)
    rep.set_params(base, data.kp, data.kd)
    k0 = np.tile(starts, P)
    q0, qd0 = data.q[k0], data.qd[k0]
    res = rep.run(data.rec.t, data.rec.q_cmd, data.qd_cmd, k0, n, q0, qd0)
    return res.q.reshape(P, W, n, J)


def window_errors(data: Data, sim_q: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Squared error per (P, W, J), averaged over the window samples."""
    n = sim_q.shape[2]
    idx = starts[:, None] + 1 + np.arange(n)[None, :]
    real = data.q[idx]  # (W, n, J)
    return np.mean((sim_q - real[None]) ** 2, axis=2)


def oe_score(err_h: np.ndarray, err_0: np.ndarray) -> float:
    """1 - geometric mean over joints of the MSE ratio (hypothesis / reference)."""
    ratio = (np.mean(err_h, axis=0) + 1e-14) / (np.mean(err_0, axis=0) + 1e-14)
    return float(1 - np.exp(np.mean(np.log(ratio))))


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


def diagnose(rec: Recording, spec: RobotSpec, nominal: Nominal, generations: int = 10, log=print) -> Diagnosis:
    data = prepare(rec, spec, nominal)
    J = len(spec.joint_names)
    log("screening (equation error)")
    scr = screen(data)
    present = set(nominal.present)
    ranked = sorted((n for n in fx.EFFECTS), key=lambda n: -scr["effects"][n]["score"])
    cands = [n for n in ranked if scr["effects"][n]["score"] > SCREEN_MIN
             and (fx.LIB[n].per_joint is False or scr["effects"][n]["joints"])][:TOP_K]
    n_fit = int(round(FIT_WINDOW / data.dt))
    n_ev = int(round(EVAL_WINDOW / data.dt))
    fit_starts = windows(data, FIT_WINDOW, heldout=False)
    if len(fit_starts) == 0:
        raise InputError("recording: no training window of 0.5 s inside one segment; segments too short")
    if len(fit_starts) > MAX_FIT_WINDOWS:
        fit_starts = fit_starts[np.linspace(0, len(fit_starts) - 1, MAX_FIT_WINDOWS).round().astype(int)]
    ev = {"train": windows(data, EVAL_WINDOW, False), "heldout": windows(data, EVAL_WINDOW, True)}
    for k in ev:
        if len(ev[k]) == 0:
            ev[k] = windows(data, FIT_WINDOW, k == "heldout")
    n_ev = n_ev if len(windows(data, EVAL_WINDOW, True)) and len(windows(data, EVAL_WINDOW, False)) else n_fit
    log(f"nominal replay: {len(ev['train'])} train / {len(ev['heldout'])} held-out windows")
    fit_err0 = window_errors(data, replay_windows(data, [{}], fit_starts, n_fit), fit_starts)[0]
    norm = np.mean(fit_err0, axis=0) + 1e-12  # per-joint normaliser of the fit cost

    def hyp(effs: list[str], seed_from: dict | None = None) -> Hypothesis:
        h = Hypothesis({e: (scr["effects"][e]["joints"] if fx.LIB[e].per_joint else []) for e in effs}, J)
        for e in effs:
            h.seed[e] = dict(scr["effects"][e]["seed"])
        if seed_from:
            h.seed.update(seed_from)
        return h

    def cost_fn(hyps):
        def f(batch):
            err = window_errors(data, replay_windows(data, [p for _, p in batch], fit_starts, n_fit), fit_starts)
            return np.mean(np.mean(err, axis=1) / norm, axis=1)
        return f

    def evaluate(param_sets: list[dict]) -> dict:
        out = {}
        for split, st in ev.items():
            out[split] = window_errors(data, replay_windows(data, param_sets, st, n_ev), st)
        return out

    fits: dict[str, dict] = {}
    singles = [hyp([c]) for c in cands if c not in present or True]
    if singles:
        log(f"fitting {[h.label() for h in singles]} by CMA-ES")
        res = fit_lockstep(singles, cost_fn(singles), generations=generations, popsize=8)
        for h, r in zip(singles, res):
            fits[h.label()] = {"hyp": h, **r}
    labels = list(fits)
    evals = evaluate([{}] + [fits[k]["params"] for k in labels])
    base_err = {s: evals[s][0] for s in evals}
    for i, k in enumerate(labels):
        fits[k]["err"] = {s: evals[s][i + 1] for s in evals}
        fits[k]["score"] = oe_score(fits[k]["err"]["heldout"], base_err["heldout"])
    order = sorted(labels, key=lambda k: -fits[k]["score"])
    selected_label = None
    if order and fits[order[0]]["score"] > ACCEPT:
        selected_label = order[0]
        rest = [k for k in order[1:] if fits[k]["score"] > ACCEPT / 2]
        if rest:
            pairs = [hyp([selected_label] + [k], seed_from={selected_label: fits[selected_label]["params"][selected_label]})
                     for k in rest[:2]]
            log(f"fitting pairs {[h.label() for h in pairs]}")
            res = fit_lockstep(pairs, cost_fn(pairs), generations=generations, popsize=8)
            pe = evaluate([r["params"] for r in res])
            for i, (h, r) in enumerate(zip(pairs, res)):
                err = {s: pe[s][i] for s in pe}
                sc = oe_score(err["heldout"], base_err["heldout"])
                gain = oe_score(err["heldout"], fits[selected_label]["err"]["heldout"])
                fits[h.label()] = {"hyp": h, **r, "err": err, "score": sc, "gain_over_single": gain}
            best_pair = max((h.label() for h in pairs), key=lambda k: fits[k]["score"])
            if fits[best_pair]["gain_over_single"] > ACCEPT:
                selected_label = best_pair
    # hypotheses: every effect, ranked by held-out output-error score where fitted, else screening
    hyps_out = []
    for n in fx.EFFECTS:
        e = scr["effects"][n]
        joints = [spec.joint_names[j] for j in e["joints"]] if fx.LIB[n].per_joint else _robot_joints(spec, n)
        item = {"effect": n, "joints": joints, "score": round(fits[n]["score"], 4) if n in fits else None,
                "screen_score": round(e["score"], 4), "in_nominal": n in present}
        hyps_out.append(item)
    hyps_out.sort(key=lambda h: (-(h["score"] if h["score"] is not None else -1.0), -h["screen_score"]))
    selected = []
    final_params: dict = {}
    if selected_label:
        f = fits[selected_label]
        final_params = f["params"]
        for eff, joints in f["hyp"].effects.items():
            jn = [spec.joint_names[j] for j in joints] if fx.LIB[eff].per_joint else _robot_joints(spec, eff)
            params = {}
            for p, v in f["params"][eff].items():
                std = f["std"][eff][p]
                if fx.LIB[eff].per_joint:
                    params[p] = {spec.joint_names[j]: {"value": float(v[j]), "std": float(std[j])} for j in joints}
                else:
                    params[p] = {"value": float(v), "std": float(std)}
            selected.append({"effect": eff, "joints": jn, "params": params})
    # confounds: rival single hypotheses that explain the held-out data about equally well
    confounds = []
    strong = [k for k in labels if fits[k]["score"] > ACCEPT]
    for i, a in enumerate(strong):
        for b in strong[i + 1:]:
            if abs(fits[a]["score"] - fits[b]["score"]) < 0.25 * max(fits[a]["score"], fits[b]["score"]):
                confounds.append({"effects": [a, b], "scores": [round(fits[a]["score"], 4), round(fits[b]["score"], 4)],
                                  "advice": _advice(a, b)})
    fitted_err = fits[selected_label]["err"] if selected_label else base_err
    rmse = {}
    for which, errs in (("nominal", base_err), ("fitted", fitted_err)):
        rmse[which] = {}
        for s in ("train", "heldout"):
            per = np.sqrt(np.mean(errs[s], axis=0))
            rmse[which][s] = {**{spec.joint_names[j]: float(per[j]) for j in range(J)},
                              "overall": float(np.sqrt(np.mean(errs[s])))}
    # traces for plots: held-out windows, real / nominal / fitted
    st = ev["heldout"]
    qs = replay_windows(data, [{}, final_params], st, n_ev)
    traces = {"starts": st, "n": n_ev, "nominal": qs[0], "fitted": qs[1]}
    split = {"heldout_segments": [int(s) for s in np.unique(data.seg[data.heldout])],
             "eval_window": n_ev * data.dt, "heldout_starts": st.tolist(), "train_starts": ev["train"].tolist()}
    return Diagnosis(scr, hyps_out, selected, rmse, confounds, split, fits, data, traces)


def _robot_joints(spec: RobotSpec, eff: str) -> list[str]:
    if eff == "belt_coupling" and spec.belt_pair:
        return list(spec.belt_pair)
    return list(spec.joint_names)


def _advice(a: str, b: str) -> str:
    pair = {a, b}
    if pair == {"viscous_damping", "gain_mismatch"}:
        return "sweep with a velocity feed-forward (qd_cmd != 0) to separate kd error from viscous damping"
    if "actuation_delay" in pair:
        return "add higher-frequency sweeps: delay lags phase ∝ f at constant magnitude"
    if "encoder_offset" in pair or "payload_mass" in pair:
        return "add static holds at several configurations: offset is constant, payload load follows gravity"
    return "add experiments that excite one of the two effects alone (e.g. slow sweeps vs. fast swings)"
