"""Fig. 3 (controlled racket swings) and the supplement's deflection error, from the suite's trial runs.

Each function takes :class:`~legged_badminton.evaluation.rollout.RunData` and returns the figure's metrics (a JSON
dict) and a plot callable ``plot(path)``.

The grid figures are by *cell* (``trials["cell"]``): the landing location of the shifted nominal flight as in the
paper, or the interception point (``meta["grid_of"]``; see protocol.py). Success is measured against the swing's
actual target, the interception point (``trials["point"]``); the service-area rate selects trials by cell.
"""

from __future__ import annotations

import numpy as np

from legged_badminton.envs.badminton import court
from legged_badminton.envs.badminton.deflection import NOMINAL_INCOMING
from legged_badminton.evaluation import metrics, plots
from legged_badminton.evaluation.protocol import GRID_OF
from legged_badminton.evaluation.regions import DIRECTIONS, direction_of


def success(run, level: str, radius: float) -> np.ndarray:
    """Per trial: Level I, the sweet spot within ``radius`` of the target at T; Level II, the sweet-spot error plus
    the perception error at T within ``radius`` (no estimate: failure). A fall at or before T fails both."""
    t = run.trials
    err = t["position_error"] if level == "I" else t["position_error"] + t["perception_error"]
    ok = np.isfinite(err) & (err < radius)
    return ok & ~t["fell"].astype(bool)


def per_cell(points: np.ndarray, cells: np.ndarray, values: np.ndarray, summarize) -> list[dict]:
    """``summarize(values of the cell's trials)`` per cell, with the cell's centre."""
    out = []
    for c in cells:
        sel = np.all(np.isclose(points, c[None, :], atol=1e-6), axis=1)
        out.append({"x": float(c[0]), "y": float(c[1]), **summarize(values[sel])})
    return out


def grid_of(*runs) -> str:
    """What the runs' grid cells are ("landing" or "interception"); runs of one figure must agree."""
    kinds = {r.meta["grid_of"] for r in runs if r is not None}
    if len(kinds) != 1:
        raise ValueError(f"grid runs of one figure disagree on what a cell is: {sorted(kinds)}")
    return kinds.pop()


# ------------------------------------------------------------------------------------------------ Fig. 3A
def fig3a(gt_run, ekf_run, cells: np.ndarray, radius: float, label: str):
    """Success rate per cell (the landing location, as the paper's figure, or the interception point) and over the
    cells above the robot's service area."""
    kind = grid_of(gt_run, ekf_run)
    out, grids = {"radius_m": radius, "grid_of": kind}, {}
    for level, run in (("I", gt_run), ("II", ekf_run)):
        ok = success(run, level, radius)
        pts = run.trials["cell"]
        cell_rows = per_cell(pts, cells, ok, metrics.rate_summary)
        err = run.trials["position_error"] + (run.trials["perception_error"] if level == "II" else 0.0)
        for row, c in zip(cell_rows, cells):
            sel = np.all(np.isclose(pts, c, atol=1e-6), axis=1)
            row["falls"] = int(run.trials["fell"][sel].sum())
            # the criterion's error itself (how far from success a cell is); None where no trial had an estimate
            e = err[sel][np.isfinite(err[sel])]
            row["error_mean_m"] = float(e.mean()) if e.size else None
        out[f"level_{level}"] = {
            "command": "ground truth" if level == "I" else "perceived (EKF)",
            "overall": metrics.rate_summary(ok),
            "service_area": metrics.rate_summary(ok[court.in_service_area(np.asarray(pts))]),
            "fall_rate": metrics.rate_summary(run.trials["fell"].astype(bool)),
            "cells": cell_rows,
        }
        grids[level] = cell_rows
    return out, lambda path: plots.court_heatmaps(
        path, {f"Level {k}: {'ground-truth command' if k == 'I' else '+ perception error'}": v
               for k, v in grids.items()},
        key="rate", vmin=0.0, vmax=1.0, cbar="success rate", fmt="{:.2f}", axis=GRID_OF[kind],
        title=f"Fig. 3A: success rate (sweet spot within {radius:.2f} m at T) by shuttle {GRID_OF[kind]}, {label}")


# ------------------------------------------------------------------------------------------------ Fig. 3B
def fig3b(runs: dict):
    """Velocity error at T against the distance from the court centre, per direction, for each run
    ({label: RunData}).

    Directions and distances are the *cell*'s (the grid's own axes: with a landing grid, the landing location's
    distance from the court centre, the paper's grid); each row also gives the mean distance of its interception
    points (``interception_distance_m``), which with a landing grid lie ~0.76 m further toward the net."""
    kind = grid_of(*runs.values())
    out, curves = {}, {}
    for label, run in runs.items():
        t = run.trials
        pts = t["cell"]
        keep = ~t["fell"].astype(bool)
        dirs = direction_of(pts)
        dist = np.linalg.norm(pts, axis=1)
        hit = np.linalg.norm(np.asarray(t["point"], dtype=np.float64), axis=1)
        res = {}
        for d in DIRECTIONS:
            on = np.array([d in x for x in dirs]) & keep
            rows = []
            for r in np.unique(np.round(dist[on], 6)):
                sel = on & np.isclose(dist, r, atol=1e-6)
                rows.append({"distance_m": float(r), "interception_distance_m": float(hit[sel].mean()),
                             **metrics.mean_summary(t["velocity_error"][sel])})
            res[d] = rows
        out[label] = res
        curves[label] = res
    return {"runs": out, "grid_of": kind, "distance_of": GRID_OF[kind]}, lambda path: \
        plots.velocity_error_by_distance(path, curves, f"{GRID_OF[kind]} distance from the court centre [m]")


# ------------------------------------------------------------------------------------------------ Fig. 3C / 3D
def _by_speed(run):
    speeds = run.trials["params"][:, 0]
    return speeds, np.unique(np.round(speeds, 6))


def fig3c(run, label: str):
    t = run.trials
    speeds, levels = _by_speed(run)
    keep = ~t["fell"].astype(bool)
    exec_speed = np.linalg.norm(t["ee_vel"], axis=1)
    cmd_dir = t["target_vel"] / np.maximum(np.linalg.norm(t["target_vel"], axis=1, keepdims=True), 1e-9)
    along = (t["ee_vel"] * cmd_dir).sum(1)
    rows = []
    for s in levels:
        sel = np.isclose(speeds, s) & keep
        rng = metrics.min_max
        rows.append({"commanded_mps": float(s), "n": int(sel.sum()),
                     "falls": int((np.isclose(speeds, s) & ~keep).sum()),
                     "executed_mps": {**metrics.mean_summary(exec_speed[sel]), **rng(exec_speed[sel])},
                     "executed_along_command_mps": metrics.mean_summary(along[sel]),
                     "max_base_ang_vel_radps": {**metrics.mean_summary(t["base_ang_vel_max"][sel]),
                                                **rng(t["base_ang_vel_max"][sel])},
                     "position_error_m": metrics.mean_summary(t["position_error"][sel])})
    finite = exec_speed[keep & np.isfinite(exec_speed)]
    out = {"per_speed": rows, "max_executed_mps": float(finite.max()) if finite.size else float("nan"),
           "height_above_base_m": float(t["height"][0]), "target": [float(v) for v in t["point"][0]]}
    return out, lambda path: plots.speed_sweep(path, rows, label)


def fig3d(run, pre: float, tail: float, label: str):
    t = run.trials
    speeds, levels = _by_speed(run)
    rel = run.meta["rel_time"]
    win = (rel >= -pre - 1e-9) & (rel <= tail + 1e-9)
    keep = ~t["fell"].astype(bool)
    dist = run.series["dist"][:, win]
    rel_w = rel[win]
    closest = metrics.closest_approach(dist, rel_w)
    rows, curves = [], {}
    for s in levels:
        sel = np.isclose(speeds, s) & keep
        mean, std = metrics.column_mean_std(dist[sel])
        rows.append({"commanded_mps": float(s), "n": int(sel.sum()),
                     "closest_time_rel_T_s": metrics.mean_summary(closest["time"][sel]),
                     "closest_distance_m": metrics.mean_summary(closest["distance"][sel]),
                     "distance_at_T_m": metrics.mean_summary(t["position_error"][sel])})
        curves[float(s)] = (mean, std)
    out = {"window_s": [-pre, tail], "per_speed": rows,
           "all_speeds": {"closest_time_rel_T_s": metrics.mean_summary(closest["time"][keep]),
                          "distance_at_T_m": metrics.mean_summary(t["position_error"][keep])}}
    return out, lambda path: plots.distance_over_time(path, rel_w, curves, label)


# ------------------------------------------------------------------------------------------------ deflection
def deflection(runs: dict):
    """The supplement's deflection error at T for each run ({label: RunData})."""
    out, samples = {}, {}
    for label, run in runs.items():
        t = run.trials
        keep = ~t["fell"].astype(bool) & np.isfinite(t["ee_vel"]).all(1)
        e = metrics.deflection_errors(t["target_vel"][keep], t["target_normal"][keep], t["ee_vel"][keep],
                                      t["ee_normal"][keep])
        out[label] = {**metrics.mean_summary(e), **metrics.quantile_summary(e)}
        samples[label] = e
    return {"runs": out, "incoming_mps": list(NOMINAL_INCOMING)}, lambda path: plots.distributions(
        path, samples, xlabel="deflection error [m/s]",
        title="Deflection error at T (nominal incoming (-4.5, 0, -4.5) m/s)")
