"""Diagnosis pipeline: prepare -> screen (equation error) -> fit (output-error CMA-ES + Levenberg-Marquardt)
-> evidence (held-out, against the numerical floor) -> select -> the ``Diagnosis`` the report is written from.

1. Prepare (``data``, ``equation``): measured q (logged qd for initial states); segments (logged experiments
   or 3 s blocks). The held-out segments (about a third) are chosen so that training and held-out data both
   contain the conditions where the nominal's equation-error residual concentrates (``balanced_split``).
2. Screen (``screen``): each effect's signature (its ``effects.LIB`` entry) fitted on training segments,
   scored by the held-out residual power it explains relative to the joint's drive torque.
3. Fit (``confirm``): the top screened effects fitted by output error over multiple-shooting windows
   re-initialised from measured states (all hypotheses x population x windows as parallel worlds).
4. Evidence (``evidence``): the nominal's numerical floor f (its own time-step error, Richardson estimate)
   bounds what a spurious term could absorb: e_hyp >= e_base - f in every window, so over any set of windows
   the pooled ratio sum(e_base + f) / sum(e_hyp + f) <= 2. An effect passes when that log-ratio, over the
   held-out (window, joint) elements where its replay differs from the base's and with any one unit left out,
   exceeds log 2, and the overall held-out RMSE improves. A single that changes fewer than two held-out
   windows gets leave-one-experiment-out evidence from segment cross-validation (``Fitter.segment_cv``).
5. Select (``select``): the best passing single (parsimony among rivals shown equivalent), then a second
   effect screened on the residual the first leaves, tested against the nominal, the single fits and the
   pair without either effect. Otherwise: "no significant missing effect"."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from legged_badminton.sysid import effects as fx
from legged_badminton.sysid.confirm import FitRecord, Fitter, Windows, make_windows
from legged_badminton.sysid.data import (Data, covering_windows, fit_windows, prepare, replay_windows,  # noqa: F401
                                         window_errors, windows)
from legged_badminton.sysid.equation import balanced_split, equation_error, given  # noqa: F401
from legged_badminton.sysid.evidence import evidence  # noqa: F401
from legged_badminton.sysid.recording import Recording
from legged_badminton.sysid.screen import POOL, Screen, screen
from legged_badminton.sysid.select import (confounds, contribution_order, fit_pairs, fit_partners,  # noqa: F401
                                           plan_pairs, prefer_rival, select_pair, select_single)
from legged_badminton.sysid.sim import Nominal, RobotSpec
from legged_badminton.sysid.evidence import left_over
from legged_badminton.sysid.verdict import WITHIN, Verdict, decide, resting_on_one_unit

TOP_K = 3
CV_BELOW_EXPERIMENTS = 3  # singles informative in fewer held-out experiments also get segment cross-validation
SCREEN_MODE = "cv"  # "cv": cross-validated output-error visibility; "split": the former torque-share screen


@dataclass
class Diagnosis:
    screen: Screen
    hypotheses: list
    selected: list
    rmse: dict
    confounds: list
    split: dict
    fits: dict[str, FitRecord]
    data: Data
    traces: dict
    floor: dict = field(default_factory=dict)
    retuned: list = field(default_factory=list)
    signatures: dict = field(default_factory=dict)
    verdict: Verdict | None = None


def diagnose(rec: Recording, spec: RobotSpec, nominal: Nominal, generations: int = 8, popsize: int = 8,
             polish_iters: int = 2, top_k: int = TOP_K, log=print, screen_mode: str = SCREEN_MODE) -> Diagnosis:
    data = prepare(rec, spec, nominal)
    ee = equation_error(data)
    data.heldout = balanced_split(data, ee)
    win = make_windows(data, ee.r, log)
    log(f"screening (equation error, {'cross-validated over the recording' if screen_mode == 'cv' else 'split'})")
    scr = screen(data, ee, floor=win.floor_joint if screen_mode == "cv" else None)
    log("screen: " + ", ".join(f"{n} {scr.effects[n].score:.3g}" for n in sorted(
        fx.EFFECTS, key=lambda n: -scr.effects[n].score)[:5]))
    fitter = Fitter(data, scr, win, ee, generations, popsize, polish_iters)
    fits: dict[str, FitRecord] = {}
    pool = scr.candidates(POOL if scr.cv else top_k)
    if scr.cv:
        pool = fitter.rank_seeds(pool, log=log)
    singles = [fitter.hypothesis([c]) for c in pool[:top_k]]
    if singles:
        log(f"fitting {[h.label() for h in singles]} by CMA-ES ({generations} generations x {popsize})")
        for r in fitter.fit(singles):
            fits[r.label] = r
    labels = list(fits)
    fitter.score([fits[k] for k in labels])
    for k in labels:
        e = fits[k].evidence
        log(f"  {k}: held-out RMSE {e.rmse_base:.2e} -> {e.rmse_hyp:.2e}, "
            f"log-ratio LCB {e.log_ratio_lcb:.2f} vs log 2: {'pass' if e.passed else 'fail'}")
    # segment cross-validation for singles the held-out split can hardly test: fewer than three held-out
    # experiments where the fit predicts anything different from the nominal (a torque limit reached only in
    # training experiments, or in one held-out experiment and barely in another). With two, leaving one out
    # leaves the verdict to the weaker one alone; the training experiments add folds that can decide.
    thin = [k for k in labels if fitter.heldout_experiments(fits[k]) < CV_BELOW_EXPERIMENTS]
    if thin:
        for k, ev_cv in fitter.segment_cv(fits, thin).items():
            fits[k].evidence = ev_cv
            log(f"  {k} (segment cross-validation, held-out experiments {ev_cv.cv_segments}): "
                f"{ev_cv.windows} informative units, pooled log-ratio {ev_cv.log_ratio:.2f}, "
                f"LCB {ev_cv.log_ratio_lcb:.2f} vs log 2: {'pass' if ev_cv.passed else 'fail'}")
    selected_label = select_single(fits, labels, win.floor_w, log)
    ref = selected_label
    plan = plan_pairs(fitter, fits, labels, ref, log)
    if plan is not None:
        late, pair_labels = fit_pairs(fitter, fits, plan, ref, log)
        chosen = select_pair(fits, pair_labels, late, selected_label, win.floor_w, log)
        if chosen in late:
            ref = chosen
        selected_label = chosen
    partners = fit_partners(fitter, fits, selected_label, log)
    chosen = prefer_rival(fits, selected_label, partners, win.floor_w, log)
    if chosen != selected_label:
        selected_label = ref = chosen
    q_train = _refine(fitter, fits, selected_label, log)
    return _result(data, scr, win, fitter, fits, labels + partners, selected_label, ref, q_train)


def _refine(fitter: Fitter, fits: dict[str, FitRecord], label: str | None, log=print):
    """The selected fit's training replay; if it leaves more than the verdict's margin over the floor, a
    Levenberg-Marquardt refinement that adds the training windows it misses most (kept when the held-out
    error falls). Returns the final fit's training replay (None: the nominal's)."""
    if not label:
        return None
    win, f = fitter.win, fits[label]
    tr = fitter.evaluate([f.params], ("train",))
    left = max(left_over(f.err_heldout, win.floor_w), left_over(tr["train"][0], win.floor_train))
    if left <= WITHIN:
        return tr["q_train"][0]
    new = fitter.refine(f, tr["q_train"][0])
    if new.err_heldout.mean() < f.err_heldout.mean():
        log(f"refined {label} on the training windows it missed most: held-out RMSE "
            f"{np.sqrt(f.err_heldout.mean()):.2e} -> {np.sqrt(new.err_heldout.mean()):.2e}")
        fits[label] = new
        return fitter.evaluate([new.params], ("train",))["q_train"][0]
    return tr["q_train"][0]


def _result(data: Data, scr: Screen, win: Windows, fitter: Fitter, fits: dict[str, FitRecord], labels: list,
            selected_label: str | None, ref: str | None, q_train: np.ndarray | None) -> Diagnosis:
    spec = data.spec
    selected, retuned = _selected_items(data, fits, selected_label, ref)
    conf = confounds(fits, labels, selected_label, spec.joint_names, win.floor_w)
    # training-split errors of the final model (the nominal's come with the windows)
    if selected_label:
        q_tr = q_train
        tr_err = window_errors(data, q_tr[None], win.eval_starts["train"])[0]
    else:
        tr_err, q_tr = win.base_err["train"], win.q_nominal_train
    base_err = win.base_err
    fitted_err = {"heldout": fits[selected_label].err_heldout if selected_label else win.base_err["heldout"],
                  "train": tr_err}
    rmse = {which: {s_: _rmse(errs[s_], spec.joint_names) for s_ in ("train", "heldout")}
            for which, errs in (("nominal", base_err), ("fitted", fitted_err))}
    # traces for plots: held-out windows, real / nominal / fitted
    st, n_ev = win.eval_starts["heldout"], win.n_ev
    qf = fits[selected_label].q_heldout if selected_label else win.q_nominal
    traces = {"starts": st, "n": n_ev, "nominal": win.q_nominal, "fitted": qf}
    signatures = _signatures(data, st, n_ev, win.q_nominal, qf, win.floor_w)
    split = {"heldout_segments": [int(x) for x in np.unique(data.seg[data.heldout])],
             "eval_window": n_ev * data.dt, "heldout_starts": st.tolist(),
             "train_starts": win.eval_starts["train"].tolist(), "fit_starts": win.fit_starts.tolist()}
    floor_out = {"rmse": float(np.sqrt(win.floor)),
                 "per_joint": {n: float(np.sqrt(np.mean(win.floor_w[:, j]))) for j, n in enumerate(spec.joint_names)},
                 "method": "2·(q_h − q_h/2): Richardson estimate of the nominal replay's first-order time-step error"}
    names = [s_["effect"] for s_ in selected] + [f"{s_['effect']} (re-tuned)" for s_ in retuned]
    verdict = decide(data, names, rmse, {"nominal": base_err, "fitted": fitted_err},
                     {"heldout": win.floor_w, "train": win.floor_train},
                     {"heldout": (st, n_ev, qf), "train": (win.eval_starts["train"], n_ev, q_tr)},
                     resting_on_one_unit(fits, selected_label))
    return Diagnosis(scr, _hypotheses(data, scr, fits), selected, rmse, conf, split, fits, data, traces, floor_out,
                     retuned, signatures, verdict)


def _rmse(err: np.ndarray, names) -> dict:
    per = np.sqrt(np.mean(err, axis=0))
    return {**{n: float(per[j]) for j, n in enumerate(names)}, "overall": float(np.sqrt(np.mean(err)))}


def _hypotheses(data: Data, scr: Screen, fits: dict[str, FitRecord]) -> list[dict]:
    """Every effect, ranked by held-out evidence where fitted, else by the screen."""
    spec, present = data.spec, set(data.nominal.present)
    out = []
    for n in fx.EFFECTS:
        e = scr.effects[n]
        joints = [spec.joint_names[j] for j in e.joints] if fx.LIB[n].per_joint else _robot_joints(spec, n)
        f = fits.get(n)
        out.append({"effect": n, "joints": joints, "in_nominal": n in present, "screen_score": round(e.score, 5),
                    "score": round(f.score, 4) if f else None,
                    "evidence": {k: (round(v, 9) if isinstance(v, float) else v)
                                 for k, v in f.evidence.to_dict().items()} if f else None})
    out.sort(key=lambda h: (-(h["evidence"]["gain"] if h["evidence"] else -np.inf), -h["screen_score"]))
    return out


def _selected_items(data: Data, fits: dict[str, FitRecord], selected_label: str | None, ref: str | None):
    """The selected fit's effects as report items: missing ones, and those the nominal already has (re-tuned)."""
    spec, present = data.spec, set(data.nominal.present)
    selected, retuned = [], []
    if not selected_label:
        return selected, retuned
    f = fits[selected_label]
    for eff in contribution_order(f):
        joints = f.hyp.effects[eff]
        jn = [spec.joint_names[j] for j in joints] if fx.LIB[eff].per_joint else _robot_joints(spec, eff)
        params = {}
        for p, v in f.params[eff].items():
            std = f.std[eff][p]
            if fx.LIB[eff].per_joint:
                params[p] = {spec.joint_names[j]: {"value": float(v[j]), "std": float(std[j])} for j in joints}
            else:
                params[p] = {"value": float(v), "std": float(std)}
        # evidence: a single's own test; for the second of a pair (or both, when no single passed alone) the
        # pair's test against the single fits
        single_ok = eff == ref and fits[eff].evidence.passed
        ev = fits[eff].evidence if single_ok else (f.evidence_over_single or f.evidence)
        item = {"effect": eff, "joints": jn, "params": params, "evidence": ev.to_dict()}
        # an effect the nominal already has is not missing: its parameter was off (reported separately)
        (retuned if eff in present else selected).append(item)
    return selected, retuned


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


def _robot_joints(spec: RobotSpec, eff: str) -> list[str]:
    if eff == "belt_coupling" and spec.belt_pair:
        return list(spec.belt_pair)
    return list(spec.joint_names)
