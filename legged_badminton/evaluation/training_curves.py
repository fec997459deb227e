"""Fig. 7A-B: training curves of our policy and the critic ablations, from the runs' TensorBoard events.

The paper averages 3 seeds over 4096 environments and smooths Fig. 7A with a convolution window of 50; here each
policy may name several runs (``name=R1+R2+R3``): the curve is their mean, the band their min-max, on the common
iterations. Reported per policy: the final value (mean of the last 100 iterations of the smoothed mean) and the
first iteration at which the smoothed mean reward reaches 95 % of its own final value (convergence).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from legged_badminton.evaluation import plots

TAGS = {"reward": "Train/mean_reward", "position_error": "Swing/position_error"}
SMOOTH = 50  # paper


def read_scalars(run_dir: Path, tags) -> dict[str, dict[int, float]]:
    """{tag: {iteration: value}} from every events file of a run directory (later files win)."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    out: dict[str, dict[int, float]] = {t: {} for t in tags}
    for ev in sorted(Path(run_dir).glob("events.out.tfevents.*")):
        acc = EventAccumulator(str(ev), size_guidance={"scalars": 0})
        acc.Reload()
        have = set(acc.Tags()["scalars"])
        for t in tags:
            if t in have:
                out[t].update({e.step: e.value for e in acc.Scalars(t)})
    return out


def smooth(x: np.ndarray, window: int = SMOOTH) -> np.ndarray:
    """Moving average over ``window`` samples (shorter at the start), as the paper's convolution filter."""
    x = np.asarray(x, dtype=np.float64)
    if x.size == 0:
        return x
    c = np.cumsum(np.insert(x, 0, 0.0))
    k = np.minimum(np.arange(1, x.size + 1), window)
    return (c[np.arange(1, x.size + 1)] - c[np.arange(1, x.size + 1) - k]) / k


def curves(policies: dict[str, list[Path]]) -> tuple[dict, dict]:
    """({label: metrics}, {label: {key: (iterations, mean, lo, hi)}}) for the policies with training logs."""
    out, series = {}, {}
    for label, runs in policies.items():
        data = [read_scalars(r, TAGS.values()) for r in runs]
        res, ser = {"runs": [str(r) for r in runs]}, {}
        for key, tag in TAGS.items():
            per_run = [d[tag] for d in data if d[tag]]
            if not per_run:
                res[key] = None
                continue
            its = sorted(set.intersection(*(set(p) for p in per_run)))
            if not its:
                res[key] = None
                continue
            vals = np.array([[p[i] for i in its] for p in per_run])
            sm = np.array([smooth(v) for v in vals])
            mean = sm.mean(0)
            final = float(mean[-100:].mean())
            entry = {"seeds": len(per_run), "iterations": int(its[-1]) + 1, "final": final}
            if key == "reward":
                reach = np.nonzero(mean >= 0.95 * final)[0] if final > 0 else np.array([])
                entry["iterations_to_95pct_final"] = int(its[reach[0]]) if reach.size else None
            res[key] = entry
            ser[key] = (np.array(its), mean, sm.min(0), sm.max(0))
        out[label] = res
        if ser:
            series[label] = ser
    return out, series


def fig7ab(policies: dict[str, list[Path]]):
    out, series = curves(policies)
    return ({"available": bool(series), "policies": out},
            lambda path: plots.training_curves(path, series, {"reward": "mean episode reward (smoothed)",
                                                              "position_error": "sweet-spot error at T [m]"}))
