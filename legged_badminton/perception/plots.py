"""Figures for docs/perception.md (``python -m legged_badminton.perception plots --out-dir docs``).

* perception_trajectory_durations.png: launch-to-interception durations of the pre-sampled pool (supplement figure).
* perception_linearization.png: error of the linearised training interception against the full rollout.
* perception_pipeline_error.png: deployment pipeline on synthetic stereo frames: interception error over time.
The noise-model fit figure is written by ``fit-noise --plot``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from legged_badminton.perception.camera import CameraModel
from legged_badminton.perception.detector import StereoRig
from legged_badminton.perception.flight import ShuttleFlightModel
from legged_badminton.perception.interception import linearized_interception, predict_interception
from legged_badminton.perception.pipeline import ShuttlePerceptionPipeline
from legged_badminton.perception.synthetic_stereo import cluttered_background, render_stereo_pair
from legged_badminton.perception.trajectory_pool import TrajectoryPool, TrajectoryPoolConfig

F64 = torch.float64


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def plot_durations(path: Path, seed: int = 0) -> dict:
    plt = _plt()
    pool = TrajectoryPool.generate(TrajectoryPoolConfig(num_trajectories=4096), torch.Generator().manual_seed(seed),
                                   dtype=F64)
    stats = {}
    fig, ax = plt.subplots(figsize=(6.5, 4))
    for h in (1.5, 1.8, 2.0):
        t, found = pool.crossing_time(torch.arange(len(pool)), torch.full((len(pool),), h, dtype=F64))
        d = t[found].numpy()
        stats[h] = (float(d.mean()), float(d.min()), float(d.max()), float(found.double().mean()))
        ax.hist(d, bins=40, alpha=0.5, label=f"interception at {h} m ({100 * stats[h][3]:.0f} % reach it)")
    ax.set_xlabel("time from launch to interception [s]")
    ax.set_ylabel("trajectories")
    ax.set_title("Pre-sampled shuttle trajectories (4096, L ~ U(3.7, 4.5) m)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return stats


def linearization_errors(ttgs, dp_std=0.03, dv_std=0.3, n=512, seed=0):
    """Mean error of the linearised interception vs. rolling out the perturbed state, for each time-to-go."""
    f = ShuttleFlightModel()
    gen = torch.Generator().manual_seed(seed)
    p = torch.tensor([6.5, 0.0, 1.0], dtype=F64).expand(n, 3)
    v = torch.tensor([-16.0, 0.0, 12.0], dtype=F64).expand(n, 3)
    T = float(predict_interception(p[:1], v[:1], 1.8, f).time[0])
    lin, off, lin_dv = [], [], []
    for ttg in ttgs:
        pt, vt = f.step(p, v, T - ttg, substeps=400)
        pT, _ = f.step(pt, vt, ttg, substeps=200)
        dp = dp_std * torch.randn(n, 3, generator=gen, dtype=F64)
        dv = dv_std * torch.randn(n, 3, generator=gen, dtype=F64)
        full, _ = f.step(pt + dp, vt + dv, ttg, substeps=200)
        approx = linearized_interception(pT, pt, vt, pt + dp, vt + dv, ttg, dt=0.01)
        lin.append(float((approx - full).norm(dim=-1).mean()))
        off.append(float((full - pT).norm(dim=-1).mean()))
        # velocity error alone (dp = 0), to separate the two terms
        full_v, _ = f.step(pt, vt + dv, ttg, substeps=200)
        approx_v = linearized_interception(pT, pt, vt, pt, vt + dv, ttg, dt=0.01)
        lin_dv.append(float((approx_v - full_v).norm(dim=-1).mean() / max((full_v - pT).norm(dim=-1).mean(), 1e-12)))
    return T, np.array(lin), np.array(off), np.array(lin_dv)


def plot_linearization(path: Path) -> dict:
    plt = _plt()
    ttgs = np.linspace(0.02, 1.0, 25)
    T, lin, off, rel_v = linearization_errors(ttgs)
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    ax[0].plot(ttgs, off, label="true offset |p_T(estimate) - p_T| (full rollout)")
    ax[0].plot(ttgs, lin, label="error of the linearised formula")
    ax[0].set_xlabel("time to interception T - t [s]")
    ax[0].set_ylabel("mean [m]")
    ax[0].set_title("estimation error: 3 cm position, 0.3 m/s velocity (per axis)")
    ax[0].legend(fontsize=8)
    ax[1].plot(ttgs, 100 * rel_v)
    ax[1].set_xlabel("time to interception T - t [s]")
    ax[1].set_ylabel("relative error of the velocity term [%]")
    ax[1].set_title("velocity-error term: formula vs. rollout")
    fig.suptitle(f"Linearised interception (nominal flight, T = {T:.2f} s after launch)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return {"ttg": ttgs, "lin": lin, "off": off, "rel_v": rel_v}


def pipeline_errors(n_flights: int = 8, seed: int = 0):
    """Run the deployment pipeline on synthetic stereo flights; error of each command vs the true interception."""
    rig, rng = StereoRig(), np.random.default_rng(seed)
    cam = CameraModel()
    cp, cq = cam.pose(torch.tensor([0.0, 0.0, 0.55], dtype=F64), torch.tensor([0.0, 0, 0, 1], dtype=F64))
    f = ShuttleFlightModel()
    gen = torch.Generator().manual_seed(seed)
    pool_cfg = TrajectoryPoolConfig()
    runs = []
    while len(runs) < n_flights:
        u = torch.rand(6, generator=gen, dtype=F64)
        rngs = [pool_cfg.p0_x, pool_cfg.p0_y, pool_cfg.p0_z, pool_cfg.v0_x, pool_cfg.v0_y, pool_cfg.v0_z]
        x0 = torch.tensor([lo + (hi - lo) * float(ui) for (lo, hi), ui in zip(rngs, u)], dtype=F64)
        truth = predict_interception(x0[:3], x0[3:], 1.8, f)
        if not bool(truth.found):
            continue
        bl = cluttered_background(rig, rng)
        br = np.roll(bl, -6, axis=1)
        P, _ = f.rollout(x0[None, :3], x0[None, 3:], 1 / 600, 10 * 80)
        pipe = ShuttlePerceptionPipeline(rig)
        rec = []
        for k in range(80):
            pc = cam.to_camera(P[0, 10 * k], cp, cq).numpy()
            left, right = render_stereo_pair(rig, None if rng.random() < 0.1 else pc, bl, br, rng)
            t = k / 60
            res = pipe.process(left, right, t, cp.numpy(), cq.numpy(), t + rng.uniform(0.06, 0.16))
            if res.command is not None:
                rec.append((t, float(np.linalg.norm(res.command.point - truth.point.numpy())),
                            abs(res.command.swing_time - float(truth.time)), res.command.held))
        runs.append((x0.numpy(), float(truth.time), rec))
    return runs


def plot_pipeline(path: Path) -> list:
    plt = _plt()
    runs = pipeline_errors()
    fig, ax = plt.subplots(figsize=(7, 4))
    finals = []
    for x0, T, rec in runs:
        if not rec:
            finals.append(np.nan)
            continue
        r = np.array(rec)
        live = r[:, 3] == 0
        ax.plot(r[live, 0], r[live, 1], ".-", ms=3)
        finals.append(r[-1, 1])
    ax.set_yscale("log")
    ax.set_xlabel("shutter time since launch [s] (live commands; held commands keep the last value)")
    ax.set_ylabel("interception point error [m]")
    ax.set_title(f"Pipeline, synthetic stereo: {len(runs)} flights, 10 % misses, 60-160 ms latency", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return finals


def make_all(out_dir: Path) -> None:
    out_dir = Path(out_dir)
    s = plot_durations(out_dir / "perception_trajectory_durations.png")
    for h, (m, lo, hi, frac) in s.items():
        print(f"duration to {h} m: mean {m:.3f} s, range {lo:.3f}-{hi:.3f} s, {100 * frac:.1f} % of trajectories")
    lin = plot_linearization(out_dir / "perception_linearization.png")
    for i in (0, 4, 9, 14, 19, 24):
        print(f"linearised interception, T-t = {lin['ttg'][i]:.2f} s: offset {lin['off'][i]:.3f} m, formula error "
              f"{lin['lin'][i]:.3f} m, velocity-term relative error {100 * lin['rel_v'][i]:.0f} %")
    finals = plot_pipeline(out_dir / "perception_pipeline_error.png")
    print("pipeline final interception errors [m]: " + ", ".join(f"{e:.3f}" for e in finals))
