"""The suite's protocol: counts, timing, the nominal shuttle flight and swing, and the scenario env configs.

The paper's protocol (Results; supplement "Shuttle Trajectory Sampling"; "Statistical analysis"):

* the robot starts at the court centre facing the net, with perturbed initial joint configurations (the env's reset
  noise), no pushes, no observation noise (the camera keeps its perception noise model);
* every trial is one swing: the *nominal* shuttle flight - the mean of the launch distribution - shifted
  horizontally (its initial position only, "the same initial velocity") and in time so that it descends through
  the swing height at T; the grid figures (Fig. 3A/B, 4A-C, 7D-F, deflection) place it by its *landing location*,
  as the paper does ("the initial positions were shifted such that the landing locations were distributed as in
  the figure"): a grid cell is where the shifted flight would reach the floor, and the trial's interception point
  is the cell plus the nominal flight's horizontal offset between its swing-height crossing and its landing
  (:func:`landing_offset_xy`; ``grid_of="interception"`` puts the crossing on the cell instead, the suite's earlier
  reading);
* the racket command follows the task's rules with their nominal (mean) parameters: speed, aim point, elevation;
* per-trial data at 100 Hz from the reset to ``tail`` after T.

Decisions where the paper is silent are fields here with their reasons, and listed in docs/results.md.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
import torch

from legged_badminton.envs.badminton.config import with_trajectory_pool
from legged_badminton.envs.base.config import EnvCfg, InitStateCfg
from legged_badminton.errors import ConfigError
from legged_badminton.evaluation.regions import grid_cells
from legged_badminton.perception import TrajectoryPool
from legged_badminton.perception.trajectory_pool import ShuttleTrack

# what a grid cell is: where the nominal flight, shifted, lands (the paper) or descends through the swing height
GRID_OF = {"landing": "landing location", "interception": "interception point"}


def _speeds() -> tuple[float, ...]:
    return tuple(float(s) for s in range(2, 20))  # 2 ... 19 m/s: the paper's commands go up to 19 m/s


@dataclass
class SuiteProtocol:
    num_envs: int = 4096  # parallel trials per round (the paper trains and evaluates with 4096 envs)
    seed: int = 1
    # Fig. 3A/B, 4, 7D-F, deflection: the grid over the robot's half (court frame, m) and what its cells are:
    # "landing" (the paper: the shifted nominal flight lands on the cell; it is intercepted landing_offset_xy ahead
    # of it, toward the net) or "interception" (the flight descends through the swing height above the cell)
    grid_of: str = "landing"
    trials_per_cell: int = 100  # at least; paper: 1650 (58 rounds of 4096 per policy and perception mode)
    cell: float = 0.5  # paper
    grid_x: tuple[float, float] = (-3.0, 3.0)  # back line at -3.35, net at +3.35
    grid_y: tuple[float, float] = (-2.5, 2.5)  # singles side lines at +-2.59
    swing_height: float = 1.25  # above the nominal base height (paper: the deployment's interception height)
    # Fig. 3C/D: targets at the court centre 1.3 m above the starting base height, commanded speeds up to 19 m/s
    sweep_height: float = 1.3
    speeds: tuple[float, ...] = field(default_factory=_speeds)
    sweep_trials: int | None = None  # per speed; None: one round of num_envs trials shared among the speeds
    # timing of a trial on the commands' clock
    swing_time: float = 2.0  # T after the reset [s]: the earliest first swing of training (first_swing_s 2-3 s)
    tail: float = 0.25  # recorded after T [s] (follow-through, Fig. 3D)
    pre: float = 0.5  # Fig. 3D's window starts this long before T [s]
    # Fig. 7C: value against the return on the task's own episodes
    value_envs: int = 512
    value_steps: int | None = None  # None: one whole episode of the task
    value_samples: int = 6  # trajectories drawn in the figure
    # env build
    torch_compile: str = "never"  # eager: no compile per env build (the suite builds several envs)
    pool_trajectories: int | None = None  # size of the env's own trajectory pool (None: the task's); tests shrink it

    def validate(self) -> None:
        checks = [
            ("num_envs", isinstance(self.num_envs, int) and self.num_envs >= 1, "an integer >= 1"),
            ("grid_of", self.grid_of in GRID_OF, " or ".join(repr(k) for k in GRID_OF)),
            ("trials_per_cell", isinstance(self.trials_per_cell, int) and self.trials_per_cell >= 1, "an integer >= 1"),
            ("swing_time", self.swing_time > 0, "> 0 s"),
            ("tail", self.tail >= 0, ">= 0 s"),
            ("pre", 0 < self.pre <= self.swing_time, f"in (0, swing_time={self.swing_time}] s"),
            ("swing_height", self.swing_height > 0, "> 0 m"),
            ("sweep_height", self.sweep_height > 0, "> 0 m"),
            ("speeds", len(self.speeds) >= 1 and all(s > 0 for s in self.speeds), "a list of speeds > 0 m/s"),
            ("sweep_trials", self.sweep_trials is None or self.sweep_trials >= 1, "an integer >= 1"),
            ("value_envs", isinstance(self.value_envs, int) and self.value_envs >= 1, "an integer >= 1"),
            ("value_steps", self.value_steps is None or self.value_steps >= 2, "an integer >= 2"),
            ("value_samples", self.value_samples >= 1, "an integer >= 1"),
            ("torch_compile", self.torch_compile in ("never", "auto"), "'never' or 'auto'"),
            ("pool_trajectories", self.pool_trajectories is None or self.pool_trajectories >= 1, "an integer >= 1"),
        ]
        for name, ok, what in checks:
            if not ok:
                raise ConfigError(f"--{name}: expected {what}, got {getattr(self, name)!r}")
        self.cells()  # validates the grid

    def cells(self) -> np.ndarray:
        return grid_cells(self.grid_x, self.grid_y, self.cell)

    def trial_steps(self, dt: float) -> tuple[int, int]:
        """(swing step T, steps per trial) on the commands' clock."""
        t_step = int(round(self.swing_time / dt))
        return t_step, t_step + int(round(self.tail / dt))


# ------------------------------------------------------------------------------------------------ nominal flight
def nominal_launch(pool_cfg) -> dict:
    """The mean of the trajectory pool's launch distribution (the paper's nominal flight): position, velocity, L."""
    mid = {k: sum(getattr(pool_cfg, k)) / 2 for k in ("p0_x", "p0_y", "p0_z", "v0_x", "v0_y", "v0_z", "L_range")}
    return {"p0": [mid["p0_x"], mid["p0_y"], mid["p0_z"]], "v0": [mid["v0_x"], mid["v0_y"], mid["v0_z"]],
            "L": mid["L_range"]}


def nominal_pool_cfg(pool_cfg):
    """A one-trajectory pool config of the nominal flight, with the env pool's dt and duration (so that the env can
    append it to its own pool)."""
    nom = nominal_launch(pool_cfg)
    (px, py, pz), (vx, vy, vz) = nom["p0"], nom["v0"]
    return dataclasses.replace(pool_cfg, num_trajectories=1, p0_x=(px, px), p0_y=(py, py), p0_z=(pz, pz),
                               v0_x=(vx, vx), v0_y=(vy, vy), v0_z=(vz, vz), L_range=(nom["L"], nom["L"]))


def nominal_flight_pool(cfg: EnvCfg) -> TrajectoryPool:
    """The nominal flight of a task as a one-trajectory pool on the CPU at the control rate (before any env)."""
    pool_cfg = nominal_pool_cfg(cfg.commands["shuttle"].pool)
    return TrajectoryPool.generate(dataclasses.replace(pool_cfg, dt=cfg.sim.control_dt))


def flight_crossing_xy(pool: TrajectoryPool, idx: int, height_abs: torch.Tensor) -> torch.Tensor:
    """(K, 2) court-frame point where the (unshifted) pool trajectory ``idx`` first descends through each absolute
    height (K,) (0: the floor, where it lands). ConfigError where it never does within its stored samples."""
    height_abs = torch.as_tensor(height_abs, dtype=pool.pos.dtype, device=pool.device).reshape(-1)
    k = torch.full(height_abs.shape, idx, dtype=torch.long, device=pool.device)
    t, found = pool.crossing_time(k, height_abs)
    if not bool(found.all()):
        h = float(height_abs[~found].max())
        if h <= 0.0:
            last = pool.pos[idx, int(pool.length[idx]) - 1]
            raise ConfigError(f"--grid_of: 'landing' needs the nominal flight's landing point, but its stored samples "
                              f"end at t = {float(pool.durations[idx]):.2f} s, z = {float(last[2]):.2f} m, before "
                              f"it reaches the floor (z = 0): lengthen the trajectory pool's max_duration or use "
                              f"--grid_of interception")
        raise ConfigError(f"the nominal flight never descends through {h:.2f} m")
    z = torch.zeros(k.shape[0], 3, device=pool.device, dtype=pool.pos.dtype)
    track = ShuttleTrack(idx=k, t_launch=torch.zeros_like(t), offset=z, t_swing=t, intercept=z, intercept_vel=z)
    return pool.lookup(track, t)[0][:, :2]


def landing_offset_xy(pool: TrajectoryPool, idx: int, height_abs: torch.Tensor) -> torch.Tensor:
    """(K, 2) horizontal offset of pool trajectory ``idx`` from where it lands (z = 0) to where it descends through
    each absolute height (K,): crossing xy - landing xy. A flight shifted horizontally so that it lands on a cell is
    intercepted at the cell plus this offset. The nominal flight (launched toward -x from the opponent's side)
    still moves toward the robot's back line as it descends, so the offset points toward the net: about +0.76 m in
    x, 0 in y, at the default 1.25 m above the 0.62 m base (a crossing at 1.87 m)."""
    height_abs = torch.as_tensor(height_abs, dtype=pool.pos.dtype, device=pool.device).reshape(-1)
    landing = flight_crossing_xy(pool, idx, torch.zeros(1, dtype=pool.pos.dtype, device=pool.device))
    return flight_crossing_xy(pool, idx, height_abs) - landing


def interception_xy(pool: TrajectoryPool, idx: int, cell: torch.Tensor, height_abs: torch.Tensor,
                    grid_of: str) -> torch.Tensor:
    """(K, 2) interception points of trials on grid cells ``cell`` (K, 2) at absolute swing heights (K,): the cell
    itself (``grid_of="interception"``) or the cell plus :func:`landing_offset_xy` (``"landing"``)."""
    if grid_of not in GRID_OF:
        raise ConfigError(f"--grid_of: expected {' or '.join(repr(k) for k in GRID_OF)}, got {grid_of!r}")
    if grid_of == "interception":
        return cell
    return cell + landing_offset_xy(pool, idx, height_abs).to(cell.dtype)


def nominal_swing_params(rules) -> list[float]:
    """Rule parameters of the nominal swing: the mean of the task's ranges (speed, aim x, aim y, elevation [rad])."""
    mid = [sum(r) / 2 for r in (rules.speed, rules.aim_x, rules.aim_y, rules.elevation_deg)]
    return [mid[0], mid[1], mid[2], math.radians(mid[3])]


# ------------------------------------------------------------------------------------------------ env configs
def check_badminton(cfg: EnvCfg, task: str) -> None:
    if "shuttle" not in cfg.commands or "swing" not in cfg.commands or cfg.commands["swing"].source != "shuttle":
        raise ConfigError(f"--task: the paper suite needs a badminton task (a 'swing' command fed by a 'shuttle' "
                          f"command); {task!r} has commands {list(cfg.commands)}")


def _common(cfg: EnvCfg, protocol: SuiteProtocol, num_envs: int, observation_noise: bool = False) -> EnvCfg:
    cfg.num_envs = num_envs
    cfg.seed = protocol.seed
    cfg.domain_rand.push_interval_s = None
    if not observation_noise:
        for group in cfg.observations.values():
            group.enable_noise = False
    cfg.torch_compile = protocol.torch_compile
    if protocol.pool_trajectories is not None:
        with_trajectory_pool(cfg, protocol.pool_trajectories)
    return cfg


def trial_env_cfg(cfg: EnvCfg, protocol: SuiteProtocol, perception: str | None = None) -> EnvCfg:
    """The task's env config for one-swing trials: one target per episode at T, no standing envs, the robot at the
    court centre facing the net, the episode longer than a trial (the suite resets every round itself), the filter's
    perception error recorded also under a ground-truth command. ``perception``: override the shuttle term's
    ("ekf" / "ground_truth"); None keeps the task's."""
    from legged_badminton.evaluation.instrumented import FilterErrorSwingCommandCfg

    cfg = _common(cfg, protocol, protocol.num_envs)
    if perception is not None:
        cfg.commands["shuttle"] = dataclasses.replace(cfg.commands["shuttle"], perception=perception)
    sw = cfg.commands["swing"]
    fields = {f.name: getattr(sw, f.name) for f in dataclasses.fields(sw)}
    fields.update(targets_per_episode=1, standing_ratio=0.0, first_swing_s=(protocol.swing_time, protocol.swing_time))
    cfg.commands["swing"] = FilterErrorSwingCommandCfg(**fields)
    cfg.init_state = InitStateCfg(pos_xy=0.0, yaw=0.0)
    cfg.episode_length_s = protocol.swing_time + protocol.tail + 1.0
    cfg.validate()
    return cfg


def value_env_cfg(cfg: EnvCfg, protocol: SuiteProtocol) -> EnvCfg:
    """The task's own episodes (targets, standing envs, start poses, observation noise as in training; pushes off,
    their random impulses only blur the returns): the value function is judged on the distribution it was trained
    on (a critic that reads the actor's noisy rows, critic_no_enhanced, sees them noisy)."""
    cfg = _common(cfg, protocol, protocol.value_envs, observation_noise=True)
    cfg.validate()
    return cfg
