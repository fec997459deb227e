"""The suite's figures (matplotlib, Agg). Each function draws one PNG from already computed numbers; labels carry
"[UNTRAINED]" where a policy is not a trained one, and the figure says so in its title."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from legged_badminton.envs.badminton import court  # noqa: E402
from legged_badminton.evaluation.output import save_figure  # noqa: E402

UNTRAINED = "[UNTRAINED]"


def _subplots(*args, **kwargs):
    return plt.subplots(*args, layout="constrained", **kwargs)


def _title(fig, title: str, labels) -> None:
    if any(UNTRAINED in str(lb) for lb in [title, *labels]):
        title += "\nUNTRAINED policies: a smoke test of the suite, not a result"
    fig.suptitle(title, fontsize=10)


def _draw_court(ax) -> None:
    """The robot's half of the court (x from the back line to the net) in the court frame."""
    for (x0, y0), (x1, y1) in court.court_lines():
        if min(x0, x1) > court.NET_X:
            continue
        ax.plot([x0, min(x1, court.NET_X)], [y0, y1], color="0.3", lw=0.6)
    ax.plot([court.NET_X, court.NET_X], [-court.DOUBLES_HALF_WIDTH, court.DOUBLES_HALF_WIDTH], color="k", lw=1.5)
    ax.plot(0, 0, marker="^", color="k", ms=6)  # the robot's start, facing +x
    ax.set_xlim(court.BACK_X - 0.3, court.NET_X + 0.3)
    ax.set_ylim(-court.DOUBLES_HALF_WIDTH - 0.3, court.DOUBLES_HALF_WIDTH + 0.3)
    ax.set_aspect("equal")
    ax.set_xlabel("x toward the net [m]")
    ax.set_ylabel("y [m]")


def court_heatmaps(path, grids: dict, key: str, vmin: float, vmax: float, cbar: str, fmt: str, title: str,
                   regions=None, region_plot: dict | None = None, axis: str | None = None) -> None:
    """One court panel per entry of ``grids`` ({label: [{x, y, key...}]}); optionally the region labels of the
    cells and a panel of per-region means (``region_plot``: {label: {region: {mean, std}}}); ``axis`` names what
    the cells' x, y are (e.g. "landing location") on the axis labels."""
    n = len(grids) + (1 if region_plot else 0)
    fig, axes = _subplots(1, n, figsize=(5.0 * n, 4.6), squeeze=False)
    axes = axes[0]
    im = None
    for ax, (label, rows) in zip(axes, grids.items()):
        xs = np.array([r["x"] for r in rows])
        ys = np.array([r["y"] for r in rows])
        vals = np.array([np.nan if r.get(key) is None else r[key] for r in rows], dtype=float)
        ux, uy = np.unique(xs), np.unique(ys)
        cell = float(np.min(np.diff(ux))) if ux.size > 1 else (float(np.min(np.diff(uy))) if uy.size > 1 else 0.5)
        grid = np.full((uy.size, ux.size), np.nan)
        grid[np.searchsorted(uy, ys), np.searchsorted(ux, xs)] = vals
        edges = lambda u: np.append(u - cell / 2, u[-1] + cell / 2)  # noqa: E731
        im = ax.pcolormesh(edges(ux), edges(uy), np.ma.masked_invalid(grid), cmap="viridis", vmin=vmin, vmax=vmax)
        _draw_court(ax)
        if axis:
            ax.set_xlabel(f"{axis} x toward the net [m]")
            ax.set_ylabel(f"{axis} y [m]")
        if len(rows) <= 200:
            for x, y, v in zip(xs, ys, vals):
                if np.isfinite(v):
                    ax.text(x, y, fmt.format(v), ha="center", va="center", fontsize=5, color="w")
        if regions is not None:
            cells, labels = regions
            for (x, y), lab in zip(cells, labels):
                ax.text(x + cell * 0.32, y + cell * 0.32, lab, fontsize=4, color="r", ha="center", va="center")
        ax.set_title(label, fontsize=9)
    if im is not None:
        fig.colorbar(im, ax=list(axes[: len(grids)]), label=cbar, shrink=0.8)
    if region_plot:
        ax = axes[-1]
        names = ("a", "b", "c")
        for i, (label, reg) in enumerate(region_plot.items()):
            m = [reg[r]["mean"] for r in names]
            s = [reg[r]["std"] for r in names]
            ax.errorbar(np.arange(3) + 0.06 * i, m, yerr=s, marker="o", capsize=3, label=label)
        ax.set_xticks(range(3), [f"region {r}" for r in names])
        ax.set_ylabel("perception error at T [m] (mean, std)")
        ax.set_title("Fig. 4B: by court region", fontsize=9)
        ax.legend(fontsize=7)
    _title(fig, title, grids)
    save_figure(fig, path)


def velocity_error_by_distance(path, curves: dict,
                               xlabel: str = "target distance from the court centre [m]") -> None:
    fig, axes = _subplots(1, len(curves), figsize=(5.2 * len(curves), 3.8), squeeze=False)
    for ax, (label, dirs) in zip(axes[0], curves.items()):
        for d, rows in dirs.items():
            if rows:
                ax.errorbar([r["distance_m"] for r in rows], [r["mean"] for r in rows],
                            yerr=[r["std"] for r in rows], marker="o", capsize=3, label=d)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("racket velocity error at T [m/s] (mean, std)")
        ax.set_title(label, fontsize=9)
        ax.legend(fontsize=7)
    _title(fig, "Fig. 3B: velocity tracking error at interception", curves)
    save_figure(fig, path)


def speed_sweep(path, rows: list[dict], label: str) -> None:
    fig, (a1, a2) = _subplots(1, 2, figsize=(10, 3.8))
    cmd = np.array([r["commanded_mps"] for r in rows])

    def bars(ax, key):
        m = np.array([r[key]["mean"] for r in rows], dtype=float)
        lo = np.array([r[key].get("min", np.nan) for r in rows], dtype=float)
        hi = np.array([r[key].get("max", np.nan) for r in rows], dtype=float)
        ax.errorbar(cmd, m, yerr=[np.nan_to_num(m - lo), np.nan_to_num(hi - m)], marker="o", capsize=3)

    bars(a1, "executed_mps")
    a1.plot([0, cmd.max()], [0, cmd.max()], "k--", lw=0.8, label="executed = commanded")
    a1.set_xlabel("commanded racket speed [m/s]")
    a1.set_ylabel("executed speed at T [m/s] (mean, min-max)")
    a1.legend(fontsize=7)
    bars(a2, "max_base_ang_vel_radps")
    a2.set_xlabel("commanded racket speed [m/s]")
    a2.set_ylabel("max base angular velocity [rad/s]")
    _title(fig, f"Fig. 3C: executed against commanded swing velocity (simulation), {label}", [])
    save_figure(fig, path)


def distance_over_time(path, rel_t: np.ndarray, curves: dict, label: str) -> None:
    fig, ax = _subplots(figsize=(6.4, 3.8))
    cmap = plt.get_cmap("plasma")
    speeds = sorted(curves)
    for i, s in enumerate(speeds):
        mean, std = curves[s]
        c = cmap(i / max(len(speeds) - 1, 1))
        ax.plot(rel_t, mean, color=c, lw=2.0 if abs(s - 12.0) < 1e-6 else 0.8, label=f"{s:g} m/s")
        if abs(s - 12.0) < 1e-6:
            ax.fill_between(rel_t, mean - std, mean + std, color=c, alpha=0.2)
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set_xlabel("time relative to the commanded impact T [s]")
    ax.set_ylabel("sweet spot to target [m]")
    ax.legend(fontsize=6, ncol=3)
    _title(fig, f"Fig. 3D: distance to the target around T (12 m/s bold, +-std), {label}", [])
    save_figure(fig, path)


def distributions(path, samples: dict, xlabel: str, title: str, box: bool = False, limit: float | None = None):
    fig, ax = _subplots(figsize=(6.4, 0.9 + 0.7 * max(len(samples), 2)) if box else (6.4, 3.8))
    labels = list(samples)
    data = [np.asarray(samples[k]) for k in labels]
    if box:
        ax.boxplot([d if d.size else [np.nan] for d in data], vert=False, showfliers=False, whis=(0, 100))
        ax.set_yticks(range(1, len(labels) + 1), labels, fontsize=7)
        ax.set_xlabel(xlabel)
    else:
        for k, d in zip(labels, data):
            if d.size:
                ax.hist(d, bins=60, histtype="step", density=True, label=k)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("density")
        ax.legend(fontsize=7)
    if limit is not None:
        ax.axvline(limit, color="r", lw=1.2, ls="--", label=f"limit {limit:g}")
    _title(fig, title, labels)
    save_figure(fig, path)


def box_panels(path, panels: dict, title: str) -> None:
    """One horizontal box plot per panel ({xlabel: {label: samples}}), whiskers at min and max."""
    labels = list(next(iter(panels.values())))
    fig, axes = _subplots(1, len(panels), figsize=(6.0 * len(panels), 0.9 + 0.7 * max(len(labels), 2)),
                          squeeze=False)
    for ax, (xlabel, samples) in zip(axes[0], panels.items()):
        data = [np.asarray(samples[k]) for k in labels]
        ax.boxplot([d if d.size else [np.nan] for d in data], vert=False, showfliers=False, whis=(0, 100))
        ax.set_yticks(range(1, len(labels) + 1), labels, fontsize=7)
        ax.set_xlabel(xlabel, fontsize=8)
    _title(fig, title, labels)
    save_figure(fig, path)


def value_vs_return(path, curves: dict) -> None:
    fig, axes = _subplots(1, len(curves), figsize=(6.0 * len(curves), 3.8), squeeze=False)
    for ax, (label, trajs) in zip(axes[0], curves.items()):
        for i, (t, v, g) in enumerate(trajs):
            c = plt.get_cmap("tab10")(i % 10)
            ax.plot(t, g, color=c, lw=1.2)
            ax.plot(t, v, color=c, lw=0.8, ls="--")
        ax.plot([], [], "k-", label="return (summed from the end)")
        ax.plot([], [], "k--", label="critic value")
        ax.set_xlabel("time in the episode [s]")
        ax.set_ylabel("discounted return / value")
        ax.set_title(label, fontsize=9)
        ax.legend(fontsize=7)
    _title(fig, "Fig. 7C: value prediction against the computed return", curves)
    save_figure(fig, path)


def joint_limits(path, panels: dict) -> None:
    """Per policy two rows: arm joint speed / limit (7E), leg joint torque / limit (7F), in motor space (the arm's
    belt-driven elbow: its motor's speed); box plots of the trials' peaks and the mean over trials against time
    relative to T."""
    rows = len(panels) * 2
    fig, axes = _subplots(rows, 2, figsize=(12, 2.8 * rows), squeeze=False)
    for p, (label, pan) in enumerate(panels.items()):
        for r, (key, what) in enumerate((("arm", "|motor speed| / velocity limit"), ("legs", "|tau| / effort limit"))):
            names, peaks, per_step = pan[key]
            a_box, a_line = axes[2 * p + r]
            a_box.boxplot([peaks[np.isfinite(peaks[:, i]), i] if np.isfinite(peaks[:, i]).any() else [np.nan]
                           for i in range(len(names))], showfliers=False, whis=(0, 100))
            a_box.set_xticks(range(1, len(names) + 1), names, rotation=60, fontsize=6)
            a_box.axhline(1.0, color="r", ls="--", lw=1)
            a_box.set_ylabel(f"peak {what}", fontsize=7)
            a_box.set_title(f"{label}: {'Fig. 7E arm joint speeds' if key == 'arm' else 'Fig. 7F leg torques'}",
                            fontsize=8)
            for i, n in enumerate(names):
                a_line.plot(pan["rel_time"], per_step[:, i], lw=0.8, label=n)
            a_line.axhline(1.0, color="r", ls="--", lw=1)
            a_line.axvline(0.0, color="k", lw=0.6)
            a_line.set_xlabel("time relative to T [s]", fontsize=7)
            a_line.set_ylabel(f"mean {what}", fontsize=7)
            a_line.legend(fontsize=5, ncol=4)
    _title(fig, "Fig. 7E-F: joint speeds and torques against their limits", panels)
    save_figure(fig, path)


def training_curves(path, series: dict, ylabels: dict) -> None:
    fig, axes = _subplots(1, len(ylabels), figsize=(5.6 * len(ylabels), 3.8), squeeze=False)
    for ax, (key, ylabel) in zip(axes[0], ylabels.items()):
        for label, ser in series.items():
            if key in ser:
                its, mean, lo, hi = ser[key]
                (line,) = ax.plot(its, mean, lw=1.0, label=label)
                ax.fill_between(its, lo, hi, color=line.get_color(), alpha=0.2)
        ax.set_xlabel("iteration")
        ax.set_ylabel(ylabel)
        if series:
            ax.legend(fontsize=7)
    if not series:
        axes[0][0].text(0.5, 0.5, "no training logs (untrained policies or runs without events)",
                        ha="center", va="center", transform=axes[0][0].transAxes)
    _title(fig, "Fig. 7A-B: training curves (mean of seeds, band min-max)", series)
    save_figure(fig, path)
