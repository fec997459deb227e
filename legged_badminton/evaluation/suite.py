"""The paper suite: which rollouts each figure needs, running them (one env per policy and perception mode, the
fewest builds), and turning them into the metrics JSON and the PNGs.

Rollouts (``RunKey``): ``grid`` (one swing per trial on every cell of the court grid; a cell is the shifted nominal
flight's landing location, as in the paper, or its interception point: ``SuiteProtocol.grid_of``), ``sweep`` (the
commanded-speed sweep at the court centre), ``value`` (the task's own episodes, critic value and rewards).
``perception``: ``native`` (the policy's own task: EKF command, or ground truth for the gt_perception baseline) or
``ground_truth`` (Level I of our policy).
"""

from __future__ import annotations

import gc
import math
import time
from dataclasses import asdict, dataclass

import numpy as np
import torch

from legged_badminton.envs import get_task
from legged_badminton.evaluation import figures_perception as fp
from legged_badminton.evaluation import figures_swing as fs
from legged_badminton.evaluation import figures_training as ft
from legged_badminton.evaluation import training_curves
from legged_badminton.evaluation.output import jsonable, write_json
from legged_badminton.evaluation.policies import PolicySpec, load_policy
from legged_badminton.envs.badminton import court
from legged_badminton.evaluation.protocol import (GRID_OF, SuiteProtocol, check_badminton, interception_xy,
                                                  nominal_flight_pool, nominal_launch, nominal_swing_params,
                                                  trial_env_cfg, value_env_cfg)
from legged_badminton.evaluation.regions import court_regions
from legged_badminton.evaluation.rollout import TrialSet, add_nominal_trajectory, run_trials, run_value

FIGURES = ("fig3a", "fig3b", "fig3c", "fig3d", "fig4ab", "fig4c", "fig7ab", "fig7c", "fig7d", "fig7ef", "deflection")
CRITIC_POLICIES = ("main", "critic_no_preemptive", "critic_no_enhanced", "critic_symmetric")


@dataclass(frozen=True)
class RunKey:
    policy: str
    kind: str  # "grid", "sweep", "value"
    perception: str = "native"  # "native" or "ground_truth"

    @property
    def env_key(self) -> tuple[str, str, str]:
        """Rollouts that share an env: grid and sweep trials of one policy and perception mode."""
        return (self.policy, "value" if self.kind == "value" else "trial", self.perception)

    @property
    def label(self) -> str:
        return f"{self.policy}/{self.kind}/{self.perception}"


def needed_runs(figures, policies: list[str]) -> list[RunKey]:
    """The rollouts of the selected figures, for the policies at hand (a figure's missing baselines are skipped)."""
    have = set(policies)
    need: dict[str, list[RunKey]] = {
        "fig3a": [RunKey("main", "grid", "ground_truth"), RunKey("main", "grid")],
        "fig3b": [RunKey("main", "grid", "ground_truth"), RunKey("main", "grid")],
        "fig3c": [RunKey("main", "sweep", "ground_truth")],
        "fig3d": [RunKey("main", "sweep", "ground_truth")],
        "fig4ab": [RunKey(p, "grid") for p in ("main", "fov_reward", "gt_perception")],
        "fig4c": [RunKey(p, "grid") for p in ("main", "fov_reward", "gt_perception")],
        "fig7c": [RunKey(p, "value") for p in CRITIC_POLICIES],
        "fig7d": [RunKey(p, "grid") for p in ("main", "ppo_penalty")],
        "fig7ef": [RunKey(p, "grid") for p in ("main", "ppo_penalty")],
        "deflection": [RunKey("main", "grid", "ground_truth"), RunKey("main", "grid")],
        "fig7ab": [],
    }
    out: list[RunKey] = []
    for f in figures:
        for k in need[f]:
            if k.policy in have and k not in out:
                out.append(k)
    return out


# ------------------------------------------------------------------------------------------------ trials
def grid_trials(protocol: SuiteProtocol, params: list[float]) -> TrialSet:
    """Every cell ``trials_per_cell`` times at least, rounds filled: floor(rounds x num_envs / cells) per cell.

    The trials' points are the cells, of the protocol's ``grid_of``: with "landing" (the paper) the rollout
    intercepts each ``landing_offset_xy`` (about +0.76 m in x) ahead of its cell. Every cell is kept, also those
    whose interception point lies beyond the net (the cells at x > NET_X - offset: the robot cannot reach past its
    own half and these count as misses) or beyond the side lines: one horizontal shift of a flight that crosses
    both heights (checked before any env is built) cannot break a trial, so no cell is ever skipped."""
    cells = protocol.cells()
    rounds = math.ceil(len(cells) * protocol.trials_per_cell / protocol.num_envs)
    per_cell = rounds * protocol.num_envs // len(cells)
    point = np.repeat(cells, per_cell, axis=0)
    return TrialSet(point=point, height=np.full(len(point), protocol.swing_height),
                    params=np.tile(np.asarray(params, dtype=np.float64), (len(point), 1)), grid_of=protocol.grid_of)


def sweep_trials(protocol: SuiteProtocol, params: list[float]) -> TrialSet:
    """The commanded speeds at the court centre, ``sweep_trials`` each (default: one round shared)."""
    speeds = np.asarray(protocol.speeds, dtype=np.float64)
    per = protocol.sweep_trials or max(1, protocol.num_envs // len(speeds))
    s = np.repeat(speeds, per)
    p = np.tile(np.asarray(params, dtype=np.float64), (len(s), 1))
    p[:, 0] = s
    return TrialSet(point=np.zeros((len(s), 2)), height=np.full(len(s), protocol.sweep_height), params=p)


class Plan:
    """The rollouts, their trial sets and their step counts (for the progress bar and the time estimate)."""

    def __init__(self, specs: dict[str, PolicySpec], figures, protocol: SuiteProtocol):
        self.specs, self.figures, self.protocol = specs, list(figures), protocol
        self.main_cfg = get_task(specs["main"].task).env_cfg()
        check_badminton(self.main_cfg, specs["main"].task)
        self.runs = needed_runs(self.figures, list(specs))
        self.dt = self.main_cfg.sim.control_dt
        self.params = nominal_swing_params(self.main_cfg.commands["swing"].rules)
        self.grid = grid_trials(protocol, self.params)
        self.sweep = sweep_trials(protocol, self.params)
        _, self.trial_steps = protocol.trial_steps(self.dt)

    def grid_interceptions(self) -> np.ndarray:
        """(cells, 2) interception point of each grid cell on the CPU copy of the main task's nominal flight (the
        rollouts compute them again on each env's own copy: the same flight)."""
        cfg, cells = self.main_cfg, self.protocol.cells()
        sw = cfg.commands["swing"]
        base_h = cfg.robot.init_height if sw.base_height is None else sw.base_height
        c = torch.as_tensor(cells, dtype=torch.float32)
        h = torch.full((len(cells),), base_h + self.protocol.swing_height)
        return interception_xy(nominal_flight_pool(cfg), 0, c, h, self.protocol.grid_of).double().numpy()

    def grid_record(self) -> dict:
        """What the JSON says about the grid: what a cell is, the interception offset, the cells intercepted beyond
        the net or the singles side lines (kept: misses where the robot cannot reach), and the skipped ones (none)."""
        cells = self.protocol.cells()
        pts = self.grid_interceptions()
        off = (pts - cells).mean(0) if len(cells) else np.zeros(2)
        return {"grid_of": self.protocol.grid_of, "cell_is": GRID_OF[self.protocol.grid_of],
                "interception_minus_cell_xy_m": [float(v) for v in off],
                "cells_intercepted_beyond_net": int((pts[:, 0] > court.NET_X).sum()),
                "cells_intercepted_outside_singles": int((np.abs(pts[:, 1]) > court.SINGLES_HALF_WIDTH).sum()),
                "cells_skipped": 0}

    def value_steps(self, policy: str) -> int:
        cfg = get_task(self.specs[policy].task).env_cfg()
        return self.protocol.value_steps or int(math.ceil(cfg.episode_length_s / cfg.sim.control_dt))

    def calls(self, key: RunKey) -> int:
        """env.step calls of a rollout."""
        if key.kind == "value":
            return self.value_steps(key.policy)
        trials = self.grid if key.kind == "grid" else self.sweep
        return math.ceil(len(trials) / self.protocol.num_envs) * self.trial_steps

    def env_steps(self, key: RunKey) -> int:
        n = self.protocol.value_envs if key.kind == "value" else self.protocol.num_envs
        return self.calls(key) * n

    def summary(self) -> dict:
        return {k.label: {"env_step_calls": self.calls(k), "env_steps": self.env_steps(k)} for k in self.runs}


# ------------------------------------------------------------------------------------------------ running
def execute(plan: Plan, device: str, progress=None) -> tuple[dict, dict]:
    """Run every rollout of the plan; returns ({RunKey: RunData or value dict}, {RunKey: gamma})."""
    groups: dict[tuple, list[RunKey]] = {}
    for k in plan.runs:
        groups.setdefault(k.env_key, []).append(k)
    data, gammas, builds = {}, {}, {}
    for (policy, kind, perception), keys in groups.items():
        spec = plan.specs[policy]
        task = get_task(spec.task)
        base = task.env_cfg()
        check_badminton(base, spec.task)
        t0 = time.time()
        if kind == "value":
            cfg = value_env_cfg(base, plan.protocol)
        else:
            cfg = trial_env_cfg(base, plan.protocol, None if perception == "native" else perception)
        env = task.env_class(cfg, device=device, headless=True)
        actor, critic, gamma = load_policy(spec, env, device, plan.protocol.seed)
        builds["/".join((policy, kind, perception))] = time.time() - t0
        nominal = add_nominal_trajectory(env) if kind == "trial" else None
        for k in keys:
            if progress is not None:
                progress.set_description(k.label)
            if k.kind == "value":
                data[k] = run_value(env, actor, critic, plan.value_steps(policy), progress)
            else:
                trials = plan.grid if k.kind == "grid" else plan.sweep
                data[k] = run_trials(env, actor, trials, plan.protocol, nominal, progress)
            gammas[k] = gamma
        del env, actor, critic
        gc.collect()
        if torch.cuda.is_available():
            torch.cuda.empty_cache()
    return data, {"gamma": gammas, "build_s": builds}


# ------------------------------------------------------------------------------------------------ figures
def _regions(plan: Plan, run) -> tuple[np.ndarray, dict]:
    """The court regions of the grid's cells, seen from the camera at the trial start (mean pose): the region of a
    cell is that of its *interception point* (whether the camera sees the shuttle there), labelled by the cell."""
    from legged_badminton.perception.camera import CameraConfig, CameraModel

    cfg = plan.main_cfg
    sh, sw = cfg.commands["shuttle"], cfg.commands["swing"]
    base_h = cfg.robot.init_height if sw.base_height is None else sw.base_height
    cells = plan.protocol.cells()
    xy = _cell_interceptions(run, cells)
    pts = np.concatenate([xy, np.full((len(cells), 1), base_h + plan.protocol.swing_height)], axis=1)
    cam = run.meta["camera_start"]
    model = CameraModel(CameraConfig(hfov_deg=sh.camera_hfov_deg, vfov_deg=sh.camera_vfov_deg))
    labels = court_regions(pts, np.array(cam["pos"]), np.array(cam["quat"]), model)
    return labels, {"camera_start_court_frame": cam, "interception_height_m": base_h + plan.protocol.swing_height,
                    "grid_of": run.meta["grid_of"], "labelled_by": "the interception point of each cell",
                    "cells": {lab: int((labels == lab).sum()) for lab in ("a", "b", "c")}}


def _cell_interceptions(run, cells: np.ndarray) -> np.ndarray:
    """(cells, 2) the interception point the run placed on each cell (its first trial's)."""
    out = np.array(cells, dtype=np.float64)
    cell, point = run.trials["cell"], run.trials["point"]
    for i, c in enumerate(cells):
        sel = np.flatnonzero(np.all(np.isclose(cell, c[None, :], atol=1e-6), axis=1))
        if sel.size:
            out[i] = point[sel[0]]
    return out


def figures(plan: Plan, data: dict, extra: dict, out_dir) -> dict:
    """Metrics of every selected figure (their PNGs written to ``out_dir``)."""
    specs, p = plan.specs, plan.protocol
    cfg = plan.main_cfg
    radius = cfg.commands["swing"].success_radius
    limit = cfg.constraints["arm_current"].limit if "arm_current" in cfg.constraints else 8.0
    cells = p.cells()
    lab = lambda name: specs[name].label  # noqa: E731

    def grid(policy, perception="native"):
        return data.get(RunKey(policy, "grid", perception))

    results = {}
    region_labels, region_info = None, None
    if grid("main") is not None:
        region_labels, region_info = _regions(plan, grid("main"))
    for f in plan.figures:
        if f == "fig3a":
            m, plot = fs.fig3a(grid("main", "ground_truth"), grid("main"), cells, radius, lab("main"))
        elif f in ("fig3b", "deflection"):
            runs = {f"{lab('main')}: {'ground-truth command' if perc == 'ground_truth' else 'perceived command'}":
                    grid("main", perc) for perc in ("ground_truth", "native")}
            m, plot = (fs.fig3b if f == "fig3b" else fs.deflection)(runs)
        elif f == "fig3c":
            m, plot = fs.fig3c(data[RunKey("main", "sweep", "ground_truth")], lab("main"))
        elif f == "fig3d":
            m, plot = fs.fig3d(data[RunKey("main", "sweep", "ground_truth")], p.pre, p.tail, lab("main"))
        elif f in ("fig4ab", "fig4c"):
            runs = {lab(n): grid(n) for n in ("main", "fov_reward", "gt_perception") if n in specs}
            if f == "fig4ab":
                m, plot = fp.fig4ab(runs, cells, region_labels)
                m["regions"] = region_info
            else:
                m, plot = fp.fig4c(runs)
        elif f == "fig7c":
            keys = [RunKey(n, "value") for n in CRITIC_POLICIES if n in specs]
            m, plot = ft.fig7c({lab(k.policy): data[k] for k in keys},
                               {lab(k.policy): extra["gamma"][k] for k in keys}, p.value_samples)
        elif f in ("fig7d", "fig7ef"):
            runs = {lab(n): grid(n) for n in ("main", "ppo_penalty") if n in specs}
            m, plot = ft.fig7d(runs, limit) if f == "fig7d" else ft.fig7ef(runs)
        elif f == "fig7ab":
            m, plot = training_curves.fig7ab({lab(n): s.runs for n, s in specs.items() if s.runs})
        else:  # pragma: no cover - FIGURES and this dispatch are kept in sync by the CLI test
            raise KeyError(f)
        png = f"{f}.png"
        plot(out_dir / png)
        results[f] = {**m, "png": png}
    return results


def run_suite(plan: Plan, device: str, out_dir, argv=None, progress=True) -> dict:
    """Everything: rollouts, figures, ``paper_suite.json``. Returns the JSON's content (plain types)."""
    from tqdm import tqdm

    start = time.time()
    total = sum(plan.calls(k) for k in plan.runs)
    bar = tqdm(total=total, unit="step", mininterval=5.0, disable=not progress, desc="paper suite")
    try:
        data, extra = execute(plan, device, bar)
    finally:
        bar.close()
    rollout_s = time.time() - start
    figs = figures(plan, data, extra, out_dir)
    result = {
        "suite": "paper",
        "command": argv,
        "created": time.strftime("%Y-%m-%d %H:%M:%S"),
        "device": torch.cuda.get_device_name(torch.device(device)) if device.startswith("cuda") else "cpu",
        "git_commit": _git_commit(),
        "untrained": [n for n, s in plan.specs.items() if s.untrained],
        "policies": {n: {"task": s.task, "label": s.label, "checkpoint": s.checkpoint, "runs": s.runs,
                         "untrained": s.untrained} for n, s in plan.specs.items()},
        "protocol": {**asdict(plan.protocol),
                     "cells": len(plan.protocol.cells()),
                     "grid": plan.grid_record(),
                     "grid_trials_per_cell": len(plan.grid) // len(plan.protocol.cells()),
                     "sweep_trials_per_speed": len(plan.sweep) // len(plan.protocol.speeds),
                     "nominal_launch": nominal_launch(plan.main_cfg.commands["shuttle"].pool),
                     "nominal_swing": {"speed_mps": plan.params[0], "aim_xy": plan.params[1:3],
                                       "elevation_deg": math.degrees(plan.params[3])},
                     "swing_step": plan.protocol.trial_steps(plan.dt)[0], "steps_per_trial": plan.trial_steps,
                     "control_dt": plan.dt},
        "runs": {k.label: {**{m: v for m, v in (d["meta"] if isinstance(d, dict) else d.meta).items()
                              if m in ("env_steps", "env_step_calls", "rounds", "wall_s", "num_envs", "grid_of",
                                       "offsets")},
                           **({"trials": len(d)} if not isinstance(d, dict) else {})} for k, d in data.items()},
        "env_build_s": extra["build_s"],
        "totals": {"env_steps": sum(plan.env_steps(k) for k in plan.runs),
                   "env_step_calls": total, "rollout_and_build_s": rollout_s, "wall_s": time.time() - start},
        "figures": figs,
    }
    result = jsonable(result)
    write_json(out_dir / "paper_suite.json", result)
    return result


def _git_commit() -> str | None:
    import subprocess
    from pathlib import Path

    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent, capture_output=True,
                              text=True, timeout=10).stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None
