"""Fig. 4 (learned active perception): perception error at T by court cell and region, and the mechanical power
per target distance, for our policy and the baselines, from the suite's trial runs.

Perception error: |EKF estimate of the shuttle at T - true interception| (the filter's, whatever the policy's
command is made of; see instrumented.py). A trial whose filter had no estimate at T has no error: it is counted in
``no_estimate_rate`` and left out of the means (an undefined error is not a large one).
"""

from __future__ import annotations

import numpy as np

from legged_badminton.evaluation import metrics, plots
from legged_badminton.evaluation.figures_swing import grid_of, per_cell
from legged_badminton.evaluation.protocol import GRID_OF
from legged_badminton.evaluation.regions import REGIONS

ZERO_DISTANCE = 0.05  # m: a target this close to the robot's start is "zero target distance" (the centre cell)


def _perception_summary(err: np.ndarray) -> dict:
    finite = np.isfinite(err)
    return {**metrics.mean_summary(err), "no_estimate_rate": float((~finite).mean()) if err.size else float("nan")}


def fig4ab(runs: dict, cells: np.ndarray, regions: np.ndarray):
    """``runs``: {label: RunData} (native perception of each policy); ``regions``: the cells' labels (those of the
    cells' interception points, suite._regions). Per cell: the landing location or the interception point
    (``meta["grid_of"]``)."""
    kind = grid_of(*runs.values())
    out, grids, region_rows = {}, {}, {}
    for label, run in runs.items():
        t = run.trials
        keep = ~t["fell"].astype(bool)
        err = np.where(keep, t["perception_error"], np.nan)
        err_alive = t["perception_error"][keep]
        pts = t["cell"]
        cell_rows = per_cell(pts, cells, err, lambda e: _perception_summary(e[~np.isnan(e)]))
        cell_region = {(round(float(c[0]), 6), round(float(c[1]), 6)): r for c, r in zip(cells, regions)}
        trial_region = np.array([cell_region.get((round(float(x), 6), round(float(y), 6)), "") for x, y in pts])
        by_region = {r: _perception_summary(t["perception_error"][keep & (trial_region == r)]) for r in REGIONS}
        out[label] = {"overall": _perception_summary(err_alive), "regions": by_region, "cells": cell_rows}
        grids[label] = cell_rows
        region_rows[label] = by_region
    vmax = max([r["mean"] for rows in grids.values() for r in rows if np.isfinite(r["mean"])] or [1.0])

    def plot(path):
        plots.court_heatmaps(path, grids, key="mean", vmin=0.0, vmax=vmax, cbar="perception error at T [m]",
                             fmt="{:.2f}", title=f"Fig. 4A: perception error at the desired contact time, by "
                             f"shuttle {GRID_OF[kind]}", regions=(cells, regions), region_plot=region_rows,
                             axis=GRID_OF[kind])

    return {"policies": out, "grid_of": kind}, plot


def fig4c(runs: dict):
    """phi = mean positive mechanical power over the approach (launch -> T) / d [W/m], per trial, for each policy
    ({label: RunData}), with two readings of the paper's d: the *target distance* (its equation: the horizontal
    distance from the robot's start to the target; targets at the start, d < ZERO_DISTANCE, are left out as the
    paper does) and the *end-effector travel distance* (its caption: the sweet spot's path length over the same
    window)."""
    out, samples = {}, {"target": {}, "travel": {}}
    for label, run in runs.items():
        t = run.trials
        keep = ~t["fell"].astype(bool)
        d = t["start_distance"]
        power = np.where(keep[:, None], run.series["power"], np.nan)
        window = np.isfinite(power)
        phi = metrics.normalized_power(np.nan_to_num(power), window, d, min_distance=ZERO_DISTANCE)
        phi_travel = metrics.normalized_power(np.nan_to_num(power), window, t["racket_travel"], min_distance=1e-3)
        out[label] = {"phi_per_target_distance_W_per_m": {**metrics.mean_summary(phi), **metrics.quantile_summary(phi)},
                      "phi_per_racket_travel_W_per_m": {**metrics.mean_summary(phi_travel),
                                                        **metrics.quantile_summary(phi_travel)},
                      "energy_per_target_distance_J_per_m": metrics.mean_summary(
                          np.where(keep, t["energy"], np.nan) / np.where(d >= ZERO_DISTANCE, d, np.nan)),
                      "mean_power_W": metrics.mean_summary(np.where(keep, t["power_mean"], np.nan)),
                      "racket_travel_m": metrics.mean_summary(np.where(keep, t["racket_travel"], np.nan)),
                      "excluded_zero_distance": int((d < ZERO_DISTANCE).sum())}
        samples["target"][label] = phi[np.isfinite(phi)]
        samples["travel"][label] = phi_travel[np.isfinite(phi_travel)]
    return {"policies": out, "zero_distance_m": ZERO_DISTANCE}, lambda path: plots.box_panels(
        path, {"phi = power / target distance [W/m] (the paper's equation)": samples["target"],
               "power / racket travel distance [W/m] (the paper's caption)": samples["travel"]},
        title="Fig. 4C: mechanical power over the approach (launch to T), normalized")
