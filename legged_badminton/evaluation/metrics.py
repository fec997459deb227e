"""The suite's metric functions on plain arrays (numpy; no env): each is small, pure and value-tested.

Conventions: a trial is one swing; arrays are (trials, ...) or (trials, steps); NaN marks "no data" (a fallen robot,
a step outside the window) and is skipped by the summaries, never silently counted as zero.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from legged_badminton.envs.badminton import deflection

Z95 = 1.959964  # two-sided 95 % normal quantile


# ------------------------------------------------------------------------------------------------ summaries
def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial rate (sensible at rates near 0 or 1 and for small n)."""
    if n <= 0:
        return float("nan"), float("nan")
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def rate_summary(success: np.ndarray) -> dict:
    """Rate of a boolean array with its Wilson 95 % interval."""
    s = np.asarray(success, dtype=bool).reshape(-1)
    n, k = int(s.size), int(s.sum())
    lo, hi = wilson_interval(k, n)
    return {"rate": k / n if n else float("nan"), "n": n, "ci95": [lo, hi]}


def mean_summary(x: np.ndarray) -> dict:
    """Mean, standard deviation, count and the 95 % interval of the mean (normal approximation) of the finite
    entries; ``n_missing`` counts the others."""
    a = np.asarray(x, dtype=np.float64).reshape(-1)
    ok = np.isfinite(a)
    v = a[ok]
    n = int(v.size)
    if n == 0:
        return {"mean": float("nan"), "std": float("nan"), "n": 0, "n_missing": int(a.size), "ci95": [float("nan")] * 2}
    mean, std = float(v.mean()), float(v.std(ddof=1)) if n > 1 else 0.0
    half = Z95 * std / math.sqrt(n)
    return {"mean": mean, "std": std, "n": n, "n_missing": int(a.size - n), "ci95": [mean - half, mean + half]}


def quantile_summary(x: np.ndarray, qs=(0.0, 0.25, 0.5, 0.75, 0.95, 1.0)) -> dict:
    """Quantiles of the finite entries (the box plots' numbers)."""
    a = np.asarray(x, dtype=np.float64).reshape(-1)
    a = a[np.isfinite(a)]
    if a.size == 0:
        return {f"q{int(q * 100)}": float("nan") for q in qs} | {"n": 0}
    return {f"q{int(q * 100)}": float(np.quantile(a, q)) for q in qs} | {"n": int(a.size)}


def min_max(x: np.ndarray) -> dict:
    """Smallest and largest finite entry (empty dict without any): Fig. 3C's error bars."""
    a = np.asarray(x, dtype=np.float64)
    a = a[np.isfinite(a)]
    return {"min": float(a.min()), "max": float(a.max())} if a.size else {}


def column_mean_std(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and standard deviation of each column over its finite entries (NaN for a column without any)."""
    a = np.asarray(x, dtype=np.float64)
    ok = np.isfinite(a)
    n = ok.sum(0)
    s = np.where(ok, a, 0.0).sum(0)
    mean = np.where(n > 0, s / np.maximum(n, 1), np.nan)
    var = np.where(ok, (a - mean) ** 2, 0.0).sum(0) / np.maximum(n - 1, 1)
    return mean, np.where(n > 0, np.sqrt(var), np.nan)


# ------------------------------------------------------------------------------------------------ power
def mechanical_power(tau, qdot):
    """sum over joints (last axis) of [tau * qdot]+ [W]: the positive mechanical power the drives deliver
    (numpy arrays or torch tensors: the rollout evaluates it on the device)."""
    return (tau * qdot).clip(min=0.0).sum(-1)


def normalized_power(power: np.ndarray, window: np.ndarray, distance: np.ndarray, min_distance: float = 1e-6):
    """The paper's phi = sum[tau qdot]+ / d per trial: the mean positive power over each trial's ``window``
    (trials, steps) bool, divided by its target distance ``distance`` (trials,) [W/m]. Trials with d below
    ``min_distance`` (the target at the robot's start) or an empty window are NaN (the paper leaves them out)."""
    p = np.asarray(power, dtype=np.float64)
    w = np.asarray(window, dtype=bool)
    count = w.sum(-1)
    mean = np.where(count > 0, np.where(w, p, 0.0).sum(-1) / np.maximum(count, 1), np.nan)
    d = np.asarray(distance, dtype=np.float64)
    return np.where(d >= min_distance, mean / np.maximum(d, min_distance), np.nan)


# ------------------------------------------------------------------------------------------------ deflection
def deflection_errors(v_cmd: np.ndarray, n_cmd: np.ndarray, v_exec: np.ndarray, n_exec: np.ndarray,
                      v_in=deflection.NOMINAL_INCOMING) -> np.ndarray:
    """(trials,) |v_out(commanded swing) - v_out(executed swing)| [m/s] for the supplement's fixed nominal incoming
    shuttle velocity (the deflection model of envs/badminton/deflection.py)."""
    t = [torch.as_tensor(np.asarray(a, dtype=np.float64)) for a in (v_cmd, n_cmd, v_exec, n_exec)]
    vin = torch.as_tensor(np.asarray(v_in, dtype=np.float64)).expand_as(t[0])
    return deflection.deflection_error(vin, *t).numpy()


# ------------------------------------------------------------------------------------------------ value vs return
def discounted_return_from_end(rewards: np.ndarray, dones: np.ndarray, gamma: float) -> np.ndarray:
    """G_t = r_t + gamma (1 - done_t) G_{t+1}, summed backward from the end of a finite rollout (G = 0 after its last
    step: no bootstrap). ``rewards``, ``dones``: (steps, envs); done_t ends the episode at step t."""
    r = np.asarray(rewards, dtype=np.float64)
    d = np.asarray(dones, dtype=bool)
    g = np.zeros_like(r)
    acc = np.zeros(r.shape[1:])
    for t in range(r.shape[0] - 1, -1, -1):
        acc = r[t] + gamma * np.where(d[t], 0.0, acc)
        g[t] = acc
    return g


def first_episode_mask(dones: np.ndarray) -> np.ndarray:
    """(steps, envs) bool: the steps of each env's first episode (up to and including its first done)."""
    d = np.asarray(dones, dtype=bool)
    ended_before = np.cumsum(d, axis=0) - d > 0
    return ~ended_before


def value_return_agreement(values: np.ndarray, returns: np.ndarray, mask: np.ndarray) -> dict:
    """How well the critic predicts the return where ``mask``: mean absolute and RMS error, the mean absolute error
    relative to the mean |return|, and the Pearson correlation."""
    v = np.asarray(values, dtype=np.float64)[mask]
    g = np.asarray(returns, dtype=np.float64)[mask]
    if v.size < 2:
        return {"n": int(v.size), "mae": float("nan"), "rmse": float("nan"), "relative_mae": float("nan"),
                "pearson_r": float("nan"), "mean_return": float("nan")}
    err = v - g
    scale = float(np.abs(g).mean())
    r = float(np.corrcoef(v, g)[0, 1]) if v.std() > 0 and g.std() > 0 else float("nan")
    return {"n": int(v.size), "mae": float(np.abs(err).mean()), "rmse": float(np.sqrt((err**2).mean())),
            "relative_mae": float(np.abs(err).mean() / scale) if scale > 0 else float("nan"), "pearson_r": r,
            "mean_return": float(g.mean()), "mean_value": float(v.mean())}


# ------------------------------------------------------------------------------------------------ time series
def closest_approach(distance: np.ndarray, rel_time: np.ndarray) -> dict:
    """Per trial, the time (relative to T) and the value of the smallest sweet-spot-to-target distance over the
    window (rows of ``distance`` (trials, steps) with NaN outside it)."""
    d = np.asarray(distance, dtype=np.float64)
    ok = np.isfinite(d).any(-1)
    filled = np.where(np.isfinite(d), d, np.inf)
    k = np.argmin(filled, axis=-1)
    t = np.where(ok, np.asarray(rel_time)[k], np.nan)
    m = np.where(ok, filled[np.arange(d.shape[0]), k], np.nan)
    return {"time": t, "distance": m}
