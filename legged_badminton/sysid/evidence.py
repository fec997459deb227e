"""Stage 3, evidence: does a hypothesis improve on a base model, on held-out data, beyond what the replay's
own numerical error could explain?"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.stats import t as student_t

LOG2 = float(np.log(2.0))


@dataclass
class Evidence:
    gain: float  # pooled held-out MSE gain (base - hypothesis)
    floor: float  # pooled numerical floor
    log_ratio: float  # pooled log R over the informative elements
    log_ratio_lcb: float  # the smallest pooled log R with any one informative unit left out
    threshold: float
    windows: int  # informative units
    windows_total: int
    share: float  # gain / base MSE
    rmse_base: float
    rmse_hyp: float
    passed: bool
    cv_segments: list | None = None  # segment cross-validation: the held-out training experiments
    split_evidence: "Evidence | None" = None  # ... and the split's own evidence

    def to_dict(self) -> dict:
        d = {k: v for k, v in asdict(self).items() if k not in ("cv_segments", "split_evidence")}
        if self.cv_segments is not None:
            d["cv_segments"] = list(self.cv_segments)
            d["split_evidence"] = self.split_evidence.to_dict()
        return d


def informative(diff: np.ndarray, floor_w: np.ndarray) -> np.ndarray:
    """(W, J) elements where two replays differ (mean squared difference ``diff``) by more than the floor."""
    return diff > floor_w


def evidence(err_base: np.ndarray, err_hyp: np.ndarray, floor_w: np.ndarray, q_base: np.ndarray | None = None,
             q_hyp: np.ndarray | None = None, diff: np.ndarray | None = None,
             units: np.ndarray | None = None) -> Evidence:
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
    its own unit). Segment cross-validation pools several folds: the windows of one held-out experiment come
    from one fold's fit and leave together."""
    W = len(err_base)
    f = floor_w.mean(axis=1)
    if q_base is not None and q_hyp is not None:
        diff = np.mean((q_hyp - q_base) ** 2, axis=1)
    inf_ = informative(diff, floor_w) if diff is not None else np.ones(err_base.shape, bool)  # (W, J)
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
    return Evidence(gain=gain, floor=float(f.mean()), log_ratio=pooled, log_ratio_lcb=lcb, threshold=LOG2,
                    windows=n, windows_total=len(eb), share=gain / base_mse if base_mse > 0 else 0.0,
                    rmse_base=float(np.sqrt(base_mse)), rmse_hyp=float(np.sqrt(eh.mean())),
                    passed=bool(lcb > LOG2 and gain > f.mean() and eh.mean() < eb.mean()))


def _log_mse_ratios(err_a: np.ndarray, err_b: np.ndarray, floor_w: np.ndarray) -> np.ndarray:
    """(W,) per held-out window: log of a's over b's mean squared error, each plus the window's floor."""
    f = floor_w.mean(axis=1)
    return np.log((err_a.mean(axis=1) + f) / (err_b.mean(axis=1) + f))


def indistinguishable(err_a: np.ndarray, err_b: np.ndarray, floor_w: np.ndarray) -> tuple[bool, float]:
    """Paired two-sided t test (95 %) of the floor-regularised log MSE of two hypotheses over held-out windows."""
    d = _log_mse_ratios(err_a, err_b, floor_w)
    n = len(d)
    if n < 2:
        return True, 0.0
    tstat = float(d.mean() / (d.std(ddof=1) / np.sqrt(n) + 1e-30))
    return abs(tstat) < float(student_t.ppf(0.975, n - 1)), tstat


def equivalent(err_simple: np.ndarray, err_best: np.ndarray, floor_w: np.ndarray,
               margin: float = LOG2) -> tuple[bool, float]:
    """Is the simpler hypothesis shown to fit the held-out windows about as well as the best one? One-sided
    95 % upper bound of the mean floor-regularised log MSE ratio (simple over best) below ``margin`` (a factor
    2, the pass threshold). Parsimony needs this, not a failed difference test: with few, uneven windows a
    t test cannot tell a 5x worse fit from the best one. Returns the verdict and the upper bound."""
    d = _log_mse_ratios(err_simple, err_best, floor_w)
    n = len(d)
    if n < 2:
        return False, float("inf")
    ucb = float(d.mean() + student_t.ppf(0.95, n - 1) * d.std(ddof=1) / np.sqrt(n))
    return ucb < margin, ucb


def oe_score(err_h: np.ndarray, err_0: np.ndarray) -> float:
    """Share of the pooled held-out MSE removed: 1 - MSE_hyp / MSE_base (all joints, all windows)."""
    return float(1 - (np.mean(err_h) + 1e-14) / (np.mean(err_0) + 1e-14))


def left_over(err: np.ndarray, floor_w: np.ndarray) -> float:
    """Pooled held-out MSE over the pooled floor, with any one window left out (the smallest); with a single
    window, that window's ratio (leaving it out would leave nothing, and no error is not a clean fit)."""
    e, f = err.mean(axis=1), floor_w.mean(axis=1)
    if len(e) < 2:
        return float(e.sum() / (f.sum() + 1e-30))
    return float(np.min((e.sum() - e) / (f.sum() - f + 1e-30)))
