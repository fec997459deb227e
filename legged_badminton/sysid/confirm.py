"""Stage 2, fit: hypotheses fitted by output error (CMA-ES, then Levenberg-Marquardt, which also gives a
cluster-robust covariance) over multiple-shooting windows re-initialised from measured states, all hypotheses
x population x windows as parallel worlds of one batched replay; their held-out errors; and segment
cross-validation for singles the held-out split cannot test."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from legged_badminton.sysid import effects as fx
from legged_badminton.sysid.data import (EVAL_WINDOW, FIT_WINDOW, Data, covering_windows, fit_windows, measured,
                                         replay_sets, replay_windows, window_errors, windows)
from legged_badminton.sysid.errors import RecordingError
from legged_badminton.sysid.evidence import Evidence, evidence, informative, oe_score
from legged_badminton.sysid.fit import Hypothesis, fit_lockstep, polish
from legged_badminton.sysid.screen import Screen, screen

CV_FOLDS = 4  # at most this many training experiments are held out in turn by ``segment_cv``


@dataclass
class FitRecord:
    """One fitted hypothesis: parameters, uncertainty and its held-out errors and evidence."""

    hyp: Hypothesis
    params: dict
    std: dict
    cost: float
    x: np.ndarray
    corr: np.ndarray | None = None
    coords: list | None = None
    err_heldout: np.ndarray | None = None  # (W, J) held-out window errors
    q_heldout: np.ndarray | None = None  # (W, n, J) held-out replay
    score: float = 0.0  # share of the held-out MSE removed
    evidence: Evidence | None = None  # against the nominal (or segment cross-validation)
    over: dict = field(default_factory=dict)  # pairs: evidence over each rival and reduced pair
    evidence_over_single: Evidence | None = None  # pairs: the weakest of ``over``
    pair_passed: bool = False
    replaces: tuple | None = None  # (effect, partner): the selected hypothesis with effect replaced by partner

    @property
    def label(self) -> str:
        return self.hyp.label()


def heldout_segments(data: Data, win: "Windows") -> np.ndarray:
    """(W,) the experiment each held-out window lies in (its samples are k0+1 .. k0+n)."""
    return data.seg[np.asarray(win.eval_starts["heldout"]) + 1]


@dataclass
class Windows:
    """Fitting and evaluation windows, the nominal's held-out replay, errors and numerical floor."""

    fit_starts: np.ndarray
    n_fit: int
    eval_starts: dict  # split -> window starts
    n_ev: int
    q_nominal: np.ndarray  # (W, n_ev, J) nominal held-out replay
    floor_w: np.ndarray  # (W, J) numerical floor per held-out window and joint
    base_err: dict  # split -> (W, J) nominal window errors
    norm: np.ndarray  # (J,) per-joint normaliser of the fit cost (``cost_norm``)
    floor_train: np.ndarray | None = None  # (W_train, J) the floor on the training evaluation windows
    q_nominal_train: np.ndarray | None = None

    @property
    def floor(self) -> float:
        return float(np.mean(self.floor_w))

    @property
    def floor_joint(self) -> np.ndarray:
        """(J,) mean floor per joint over the held-out and training evaluation windows [rad^2]."""
        return np.mean(np.concatenate([self.floor_w, self.floor_train]), axis=0)


def make_windows(data: Data, residual: np.ndarray, log=print) -> Windows:
    """Choose the windows (``residual``: the equation error, where fitting windows concentrate) and replay
    the nominal on them (errors, floor)."""
    n_fit = int(round(FIT_WINDOW / data.dt))
    fit_starts = fit_windows(data, residual)
    if len(fit_starts) == 0:
        raise RecordingError("recording: no training window of 0.5 s inside one segment; segments too short")
    ev_len = EVAL_WINDOW if len(windows(data, EVAL_WINDOW, True)) >= 4 and len(windows(data, EVAL_WINDOW, False)) \
        else FIT_WINDOW
    ev = {"train": windows(data, ev_len, False), "heldout": windows(data, ev_len, True)}
    if len(ev["heldout"]) == 0 or len(ev["train"]) == 0:
        raise RecordingError("recording: no held-out window of 0.5 s inside one segment; need >= 3 segments of >= 0.5 s")
    n_ev = int(round(ev_len / data.dt))
    log(f"nominal replay: {len(ev['train'])} train / {len(ev['heldout'])} held-out windows of {ev_len:g} s")
    fit_err0 = window_errors(data, replay_windows(data, [{}], fit_starts, n_fit), fit_starts)[0]
    # numerical floor: the nominal's own time-discretisation error. The replay integrator is first order, so
    # err(h) ~ 2 (q_h - q_h/2) (Richardson); a spurious extra term can at most absorb this much of the error.
    # numerical floor on the held-out and the training evaluation windows (one batched replay per substep
    # count); it varies 100-fold between windows (holds vs. fast swings), so each window gets its own
    st, st_tr = ev["heldout"], ev["train"]
    nh = len(st)
    both = np.concatenate([st, st_tr])
    q1 = replay_windows(data, [{}], both, n_ev)[0]
    q2 = replay_windows(data, [{}], both, n_ev, substep_factor=2)[0]
    fl = np.mean((2 * (q1 - q2)) ** 2, axis=1)  # (W, J)
    q_h, q_tr, floor_w, floor_tr = q1[:nh], q1[nh:], fl[:nh], fl[nh:]
    log(f"numerical floor of the nominal replay: RMSE {np.sqrt(np.mean(floor_w)):.2e} rad")
    norm = cost_norm(np.mean(fit_err0, axis=0), np.mean(fl, axis=0))
    base_err = {"heldout": window_errors(data, q_h[None], st)[0], "train": window_errors(data, q_tr[None], st_tr)[0]}
    return Windows(fit_starts, n_fit, ev, n_ev, q_h, floor_w, base_err, norm, floor_tr, q_tr)


def cost_norm(nominal_err: np.ndarray, floor: np.ndarray) -> np.ndarray:
    """(J,) per-joint normaliser of the fitting cost: each joint's error in units of its numerical floor (what
    the replay can resolve there), scaled so that the nominal costs 1. Normalising by the nominal's own error
    on each joint instead made a joint that the nominal already tracks at the floor weigh as much as one it
    misses 1000-fold: a friction + damping fit then traded 48x the floor on the shoulder for a 10 % gain on a
    wrist, and preferred that to the true parameters (1x the floor everywhere)."""
    f = np.maximum(floor, 1e-3 * np.mean(floor)) + 1e-30
    return f * np.mean(nominal_err / f) + 1e-30


class Fitter:
    """Fits hypotheses on the training windows and scores them on the held-out ones."""

    def __init__(self, data: Data, scr: Screen, win: Windows, ee, generations: int, popsize: int,
                 polish_iters: int):
        self.data, self.scr, self.win, self.ee = data, scr, win, ee
        self.generations, self.popsize, self.polish_iters = generations, popsize, polish_iters
        self.real_fit = measured(data, win.fit_starts, win.n_fit)

    def hypothesis(self, effs: list[str], seed_from: dict | None = None, screens: dict | None = None) -> Hypothesis:
        """A hypothesis over ``effs`` with joints and seeds from the screen that proposed each effect."""
        sc = {e: (screens or {}).get(e, self.scr).effects[e] for e in effs}
        h = Hypothesis({e: (sc[e].joints if fx.LIB[e].per_joint else []) for e in effs}, self.data.n_joints)
        for e in effs:
            h.seed[e] = dict(sc[e].seed)
            jb = fx.LIB[e].joint_bounds
            if jb is not None:
                for pname in fx.LIB[e].params:
                    for j in h.effects[e]:
                        h.joint_bounds[(e, pname, j)] = jb(self.scr, pname, j)
        if seed_from:
            h.seed.update(seed_from)
        return h

    def _cost(self, batch):
        w = self.win
        err = window_errors(self.data, replay_windows(self.data, [p for _, p in batch], w.fit_starts, w.n_fit),
                            w.fit_starts)
        return np.mean(np.mean(err, axis=1) / w.norm, axis=1)

    def cost(self, param_sets: list[dict]) -> np.ndarray:
        """The fitting cost (normalised output error on the fitting windows) of each parameter set."""
        return self._cost(list(enumerate(param_sets)))

    def _resid(self, batch):
        w = self.win
        q = replay_windows(self.data, [p for _, p in batch], w.fit_starts, w.n_fit)  # (B, W, n, J)
        r = (q - self.real_fit[None]) / np.sqrt(w.norm)
        return r.reshape(len(batch), len(w.fit_starts), -1)

    def fit(self, hyps: list[Hypothesis], sigma0: float = 0.15) -> list[FitRecord]:
        res = fit_lockstep(hyps, self._cost, generations=self.generations, popsize=self.popsize, sigma0=sigma0)
        if self.polish_iters > 0:
            polish(hyps, res, self._resid, iters=self.polish_iters)
        return [FitRecord(hyp=h, **r) for h, r in zip(hyps, res)]

    def rank_seeds(self, names: list[str], base: dict | None = None, screens: dict | None = None,
                   log=print) -> list[str]:
        """``names`` with the effects whose screen seed, added to ``base`` (fitted effects kept), lowers the
        output error on the fitting windows (one batched replay) first, by that gain: the equation error
        proposes, the replay checks where the seed points. A seed that raises the error says little about its
        effect (the fit starts at the nominal; a seed can be too large or spread over coupled joints, as an
        encoder offset through the belt is), so those keep the screen's order, after the helpful ones."""
        if len(names) <= 1:
            return list(names)
        hyps = [self.hypothesis([n], screens=screens) for n in names]
        sets = [{**(base or {}), **h.decode(h.encode(h.seed))} for h in hyps] + [dict(base or {})]
        cost = self.cost(sets)
        gain = cost[-1] - cost[:-1]
        log("seed check (output-error gain on the fitting windows): "
            + ", ".join(f"{n} {g:.3g}" for n, g in zip(names, gain)))
        helps = sorted((i for i in range(len(names)) if gain[i] > 0), key=lambda i: (-gain[i], i))
        return [names[i] for i in helps] + [n for i, n in enumerate(names) if gain[i] <= 0]

    def evaluate(self, param_sets: list[dict], splits=("heldout",)) -> dict:
        """Window errors per split and the trajectories (``q_<split>``)."""
        out = {}
        for split in splits:
            st = self.win.eval_starts[split]
            q = replay_windows(self.data, param_sets, st, self.win.n_ev)
            out[split] = window_errors(self.data, q, st)
            out[f"q_{split}"] = q
        return out

    def score(self, recs: list[FitRecord]) -> None:
        """Held-out errors and evidence against the nominal, in one batched replay."""
        if not recs:
            return
        w = self.win
        ev = self.evaluate([r.params for r in recs])
        for i, r in enumerate(recs):
            r.err_heldout, r.q_heldout = ev["heldout"][i], ev["q_heldout"][i]
            r.score = oe_score(r.err_heldout, w.base_err["heldout"])
            r.evidence = evidence(w.base_err["heldout"], r.err_heldout, w.floor_w, w.q_nominal, r.q_heldout)

    def refine(self, rec: FitRecord, q_train: np.ndarray, iters: int = 3, extra: int = 4) -> FitRecord:
        """Levenberg-Marquardt from the fit's optimum on its fitting windows plus the ``extra`` half-second
        training windows where it still misses most (error over floor, from its training replay ``q_train``):
        a fit whose error is left where the residual points is moved there. Returns a new record (scored)."""
        w, data = self.win, self.data
        st, n = w.eval_starts["train"], w.n_ev
        half = n // 2
        real = measured(data, st, n)
        starts, ratio = [], []
        for i, k0 in enumerate(st):
            for h0 in (0, half):
                e = np.mean((q_train[i, h0:h0 + half] - real[i, h0:h0 + half]) ** 2, axis=0)
                ratio.append(float(np.max(e / (w.floor_train[i] + w.floor_joint + 1e-30))))
                starts.append(int(k0 + h0))
        n_fit = w.n_fit
        # a fitting window is n_fit samples from its start: the second half of the last evaluation window
        # can start too close to the recording's end for one
        fits_in = [i for i in np.argsort(ratio)[::-1] if starts[i] + n_fit < len(data.q)]
        worst = [starts[i] for i in fits_in[:extra]]
        fit_st = np.array(sorted(set(w.fit_starts.tolist()) | set(worst)), dtype=int)
        real_fit = measured(data, fit_st, n_fit)

        def resid(batch):
            q = replay_windows(data, [p for _, p in batch], fit_st, n_fit)
            return ((q - real_fit[None]) / np.sqrt(w.norm)).reshape(len(batch), len(fit_st), -1)

        res = [{"x": np.asarray(rec.x, float).copy(), "params": rec.params, "cost": rec.cost}]
        polish([rec.hyp], res, resid, iters=iters)
        new = dataclasses.replace(rec, params=res[0]["params"], x=res[0]["x"], cost=res[0]["cost"],
                                  std=res[0]["std"], corr=res[0]["corr"], coords=res[0]["coords"])
        self.score([new])
        return new

    def heldout_experiments(self, rec: FitRecord) -> int:
        """How many experiments (segments) the held-out windows where ``rec`` predicts something different
        from the nominal (any joint's mean squared difference above that window's floor, as in ``evidence``)
        come from. Windows of one experiment share its conditions, so leaving out one window at a time is not
        a test that the improvement holds beyond that experiment."""
        w = self.win
        diff = np.mean((rec.q_heldout - w.q_nominal) ** 2, axis=1)
        return len(np.unique(heldout_segments(self.data, w)[informative(diff, w.floor_w).any(axis=1)]))

    # -- segment cross-validation ----------------------------------------------------------------------
    def segment_cv(self, fits: dict[str, FitRecord], thin: list[str]) -> dict[str, Evidence]:
        """Leave-one-experiment-out evidence for the singles ``thin`` (see ``evidence``, ``units``).

        Candidate experiments are the training segments, each scored on windows covering it. Those held out
        in turn (at most CV_FOLDS, most affected first) are the ones where the single's fit on the whole
        training split changes the replay by more than the nominal's numerical floor: elsewhere a fold could
        only give uninformative windows. That choice uses the two predictions alone, never the measurement.
        Fold f is fitted on the training split without experiment s_f (seed: the screen on that data; same
        effect and joints; half the CMA-ES generations, the same LM polish; all folds of all singles in
        lock-step) and scored on s_f. The split's held-out segments stay out of every fold. Units: each
        held-out window of the split, and each fold's experiment."""
        data, w, n_fit = self.data, self.win, self.win.n_fit
        tr_segs = [int(x) for x in np.unique(data.seg[~data.heldout])]
        cover = {sg: covering_windows(data.seg == sg, n_fit) for sg in tr_segs}
        cover = {sg: c for sg, c in cover.items() if len(c)}
        if not cover:
            return {}
        allst = np.concatenate(list(cover.values()))
        owner = np.concatenate([np.full(len(c), sg) for sg, c in cover.items()])
        q_all = replay_windows(data, [{}] + [fits[k].params for k in thin], allst, n_fit)
        q_all2 = replay_windows(data, [{}], allst, n_fit, substep_factor=2)[0]
        fl_all = np.mean((2 * (q_all[0] - q_all2)) ** 2, axis=1)  # (W, J)
        real_all = measured(data, allst, n_fit)
        eb_all = np.mean((q_all[0] - real_all) ** 2, axis=1)
        folds = []  # (label, segment)
        for i, k in enumerate(thin):
            d_all = np.sum(np.mean((q_all[1 + i] - q_all[0]) ** 2, axis=1), axis=1)
            act = {sg: float(d_all[owner == sg].sum() / (fl_all[owner == sg].sum() + 1e-30)) for sg in cover}
            folds += [(k, sg) for sg in sorted(act, key=lambda x: -act[x]) if act[sg] > 1.0][:CV_FOLDS]
        fst = {}
        for sg in dict.fromkeys(sg for _, sg in folds):
            d_s = dataclasses.replace(data, heldout=data.heldout | (data.seg == sg))
            fst[sg] = (fit_windows(d_s, self.scr.residual), screen(d_s, self.ee))
        folds = [(k, sg) for k, sg in folds if len(fst[sg][0])]
        if not folds:
            return {}
        res = self._fit_folds(fits, folds, fst)
        qe = replay_sets(data, [(r["params"], cover[sg]) for r, (_, sg) in zip(res, folds)], n_fit)
        out = {}
        # the split's held-out windows leave by experiment, as the folds' do (unit ids past the folds')
        un_h = len(w.floor_w) + len(folds) + np.unique(heldout_segments(data, w), return_inverse=True)[1]
        for k in thin:
            eb, eh, fl = [w.base_err["heldout"]], [fits[k].err_heldout], [w.floor_w]
            df, un = [np.mean((fits[k].q_heldout - w.q_nominal) ** 2, axis=1)], [un_h]
            segs = []
            for f, (kk, sg) in enumerate(folds):
                if kk != k:
                    continue
                m = owner == sg
                eb.append(eb_all[m])
                eh.append(np.mean((qe[f] - real_all[m]) ** 2, axis=1))
                fl.append(fl_all[m])
                df.append(np.mean((qe[f] - q_all[0][m]) ** 2, axis=1))
                un.append(np.full(int(m.sum()), len(w.floor_w) + f))
                segs.append(int(sg))
            if not segs:
                continue
            e = evidence(np.concatenate(eb), np.concatenate(eh), np.concatenate(fl), diff=np.concatenate(df),
                         units=np.concatenate(un))
            e.cv_segments, e.split_evidence = segs, fits[k].evidence
            out[k] = e
        return out

    def _fit_folds(self, fits, folds, fst) -> list[dict]:
        """All folds' fits in lock-step (half the CMA-ES generations, the same LM polish)."""
        data, n_fit = self.data, self.win.n_fit
        hyps_cv = []
        for k, sg in folds:
            h0 = fits[k].hyp
            h = Hypothesis(dict(h0.effects), data.n_joints, joint_bounds=dict(h0.joint_bounds))
            h.seed = {e: dict(fst[sg][1].effects[e].seed) for e in h0.effects}
            hyps_cv.append(h)
        starts = [fst[sg][0] for _, sg in folds]
        real = [measured(data, st_, n_fit) for st_ in starts]
        q0 = replay_sets(data, [({}, st_) for st_ in starts], n_fit)
        norms = [cost_norm(np.mean(np.mean((q - r) ** 2, axis=1), axis=0), self.win.floor_joint)
                 for q, r in zip(q0, real)]
        W = max(len(st_) for st_ in starts)
        J = data.n_joints

        def cv_resid(batch):
            qs = replay_sets(data, [(p, starts[i]) for i, p in batch], n_fit)
            out = np.zeros((len(batch), W, n_fit * J))
            for b, ((i, _), q) in enumerate(zip(batch, qs)):
                out[b, :len(starts[i])] = ((q - real[i]) / np.sqrt(norms[i])).reshape(len(starts[i]), -1)
            return out

        def cv_cost(batch):
            qs = replay_sets(data, [(p, starts[i]) for i, p in batch], n_fit)
            return np.array([np.mean(np.mean((q - real[i]) ** 2, axis=1) / norms[i]) for (i, _), q in zip(batch, qs)])

        res = fit_lockstep(hyps_cv, cv_cost, generations=max(self.generations // 2, 2), popsize=self.popsize)
        if self.polish_iters > 0:
            polish(hyps_cv, res, cv_resid, iters=self.polish_iters)
        return res
