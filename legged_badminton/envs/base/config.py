"""Configuration dataclasses of the legged environment and its training.

Conventions
- A task is one small file that builds a fresh config (``make_env_cfg()``); nothing here is a mutable class-level
  global, so two envs never share config state.
- Observation and reward terms are data: ``(func, scale/weight, params, noise)``. Observation groups are named
  ``policy`` and ``critic``; the critic sees ``policy`` + ``critic`` (critic-only terms live only in ``critic``), and
  noise is declared per term, never by index.
- ``__post_init__`` only validates; it never changes a value. CLI overrides are applied after construction
  (``legged_badminton.utils.cli``) and re-validated by :meth:`EnvCfg.validate`.
- Reward weights are multiplied by the control dt (legged_gym convention), so they read per second.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from legged_badminton.actuators.config import ActuatorGroupCfg, anydrive_legs, dynaarm
from legged_badminton.errors import ConfigError


@dataclass
class NoiseCfg:
    """Additive uniform noise U(-scale, scale) on an observation term (policy group only)."""

    scale: float = 0.0

    def __post_init__(self):
        if self.scale < 0:
            raise ConfigError(f"noise.scale: expected >= 0, got {self.scale}")


@dataclass
class ObsTermCfg:
    func: Callable | None = None
    scale: float = 1.0
    params: dict[str, Any] = field(default_factory=dict)
    noise: NoiseCfg | None = None
    clip: float | None = None


@dataclass
class ObsGroupCfg:
    terms: dict[str, ObsTermCfg] = field(default_factory=dict)
    enable_noise: bool = True


@dataclass
class RewardTermCfg:
    func: Callable | None = None
    weight: float = 0.0
    params: dict[str, Any] = field(default_factory=dict)


@dataclass
class SimCfg:
    dt: float = 0.005  # physics step [s]
    decimation: int = 2  # physics steps per control step; control dt = dt * decimation (paper: 0.01 s)
    # capture the physics substeps in a graph: "cuda" (on CUDA devices), "always" (Warp also captures on the CPU;
    # used by the tests to check graph replay against eager stepping), "never"
    graph_capture: str = "cuda"
    solver: str = "newton"
    iterations: int = 10
    ls_iterations: int = 10
    njmax: int = 160  # constraint rows per world (120 overflowed on the GPU with 4096+ worlds: rows were dropped)
    nconmax: int = 48  # contacts per world
    integrator: str = "implicitfast"
    cone: str = "pyramidal"
    tolerance: float | None = None  # solver early-termination tolerance; None: MuJoCo's default (1e-8)

    @property
    def control_dt(self) -> float:
        return self.dt * self.decimation


@dataclass
class TerrainCfg:
    """Flat terrain with small unevenness: a heightfield of smooth random bumps (paper: 0.06 m max difference)."""

    max_height_diff: float = 0.06
    size: float | None = None  # square side [m], centred at the origin; None: just large enough for the env grid
    resolution: float = 0.1  # grid spacing [m]
    bump_wavelength: float = 0.6  # smoothing length of the bumps [m]
    friction: float = 1.0
    env_spacing: float = 2.0  # worlds never interact; the spacing only spreads the robots over different bumps
    seed: int = 0


@dataclass
class RobotCfg:
    asset: str = "anymal_d_dynaarm"
    base_body: str = "base"
    init_height: float = 0.62
    default_joint_pos: dict[str, float] = field(default_factory=dict)  # {pattern: rad}; unmatched joints: 0
    actuators: dict[str, ActuatorGroupCfg] = field(default_factory=dict)
    action_scale: float | dict[str, float] = 0.5
    # reset: default pose + U(-r, r) per joint (rad)
    reset_joint_pos_noise: float | dict[str, float] = 0.1
    # bodies whose contact with the ground ends the episode / is penalized (name patterns)
    termination_contact_bodies: list[str] = field(default_factory=lambda: ["base"])
    penalized_contact_bodies: list[str] = field(default_factory=list)
    # bodies whose collision shapes touch the terrain in the physics (name patterns); None: every collision shape.
    # Contacts of the other bodies are still seen by the probes above (termination, penalties), but MuJoCo does not
    # generate heightfield contacts for them: a trunk box on a 0.1 m heightfield makes dozens, which overflow the
    # per-world contact and constraint buffers and destabilize the solver.
    terrain_collision_bodies: list[str] | None = None
    # the same by collision-shape name (patterns), e.g. only the foot spheres; shapes named here or on a body named
    # above touch the terrain
    terrain_collision_shapes: list[str] | None = None
    ee_site: str = "sweet_spot"
    camera_site: str = "camera"
    soft_joint_pos_limit: float = 0.95


@dataclass
class DomainRandCfg:
    friction_range: tuple[float, float] | None = (0.5, 1.25)
    added_base_mass_range: tuple[float, float] | None = (-2.0, 5.0)
    push_interval_s: float | None = 8.0
    max_push_vel_xy: float = 0.5


@dataclass
class EnvCfg:
    num_envs: int = 4096
    seed: int = 1
    episode_length_s: float = 12.0
    sim: SimCfg = field(default_factory=SimCfg)
    terrain: TerrainCfg = field(default_factory=TerrainCfg)
    robot: RobotCfg = field(default_factory=RobotCfg)
    domain_rand: DomainRandCfg = field(default_factory=DomainRandCfg)
    observations: dict[str, ObsGroupCfg] = field(default_factory=dict)
    rewards: dict[str, RewardTermCfg] = field(default_factory=dict)
    constraints: dict[str, Any] = field(default_factory=dict)  # name -> ConstraintTermCfg (N-P3O)
    min_base_height: float = 0.25  # below this (above terrain) the episode terminates
    # a world whose state is non-finite or faster than this [rad/s joint, m/s base] has diverged: it terminates, its
    # rewards are dropped (they would be astronomically large and wreck the critic) and its solver buffers are cleared
    divergence_joint_vel: float = 100.0
    divergence_base_vel: float = 20.0
    task: dict[str, Any] = field(default_factory=dict)  # task-specific settings (command ranges, ...)
    # logging statistics (episode sums, task events) accumulate on the device and are emitted as
    # ``extras["episode"]`` every this many steps (one host read each time instead of one per step). Keep it a divisor
    # of the train config's num_steps_per_env (24), so that every iteration logs one whole window.
    log_interval: int = 24
    # torch.compile the env's torch stages (fused kernels instead of ~1000 small launches per step): "auto" (on
    # CUDA, for envs whose code allows it), "always" (also on the CPU; the tests check it against eager), "never"
    torch_compile: str = "auto"

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Field-level checks; raises ConfigError naming the field. Joint-name checks happen when the robot loads."""
        if not (isinstance(self.num_envs, int) and self.num_envs >= 1):
            raise ConfigError(f"env.num_envs: expected an integer >= 1, got {self.num_envs!r}")
        if self.sim.graph_capture not in ("cuda", "always", "never"):
            raise ConfigError(f"env.sim.graph_capture: expected 'cuda', 'always' or 'never', got {self.sim.graph_capture!r}")
        if not self.sim.dt > 0:
            raise ConfigError(f"env.sim.dt: expected > 0 s, got {self.sim.dt}")
        if not (isinstance(self.sim.decimation, int) and self.sim.decimation >= 1):
            raise ConfigError(f"env.sim.decimation: expected an integer >= 1, got {self.sim.decimation!r}")
        if not self.episode_length_s > self.sim.control_dt:
            raise ConfigError(f"env.episode_length_s: expected > control dt {self.sim.control_dt}, got {self.episode_length_s}")
        if self.torch_compile not in ("auto", "always", "never"):
            raise ConfigError(f"env.torch_compile: expected 'auto', 'always' or 'never', got {self.torch_compile!r}")
        if not (isinstance(self.log_interval, int) and self.log_interval >= 1):
            raise ConfigError(f"env.log_interval: expected an integer >= 1 (steps), got {self.log_interval!r}")
        if not (self.divergence_joint_vel > 0 and self.divergence_base_vel > 0):
            raise ConfigError(f"env.divergence_joint_vel / divergence_base_vel: expected > 0, got "
                              f"{self.divergence_joint_vel} / {self.divergence_base_vel}")
        if self.terrain.max_height_diff < 0:
            raise ConfigError(f"env.terrain.max_height_diff: expected >= 0 m, got {self.terrain.max_height_diff}")
        for gname, group in self.observations.items():
            if gname not in ("policy", "critic"):
                raise ConfigError(f"env.observations: group {gname!r} is not one of ['policy', 'critic']")
            for tname, term in group.terms.items():
                if not callable(term.func):
                    raise ConfigError(f"env.observations.{gname}.{tname}.func: expected a function, got {term.func!r}")
        if "policy" not in self.observations:
            raise ConfigError("env.observations: a 'policy' group is required")
        for tname, term in self.rewards.items():
            if not callable(term.func):
                raise ConfigError(f"env.rewards.{tname}.func: expected a function, got {term.func!r}")
            if not math.isfinite(term.weight):
                raise ConfigError(f"env.rewards.{tname}.weight: expected a finite number, got {term.weight}")
        for cname, term in self.constraints.items():
            f = getattr(term, "func", None)
            if not (callable(f) or isinstance(f, str)):
                raise ConfigError(f"env.constraints.{cname}.func: expected a function or 'module:function', got {f!r}")


def anymal_dynaarm_robot() -> RobotCfg:
    """ANYmal-D + DynaArm + racket: the paper's robot."""
    return RobotCfg(
        asset="anymal_d_dynaarm",
        init_height=0.62,
        default_joint_pos={
            ".._HAA": 0.0, "(LF|RF)_HFE": 0.4, "(LH|RH)_HFE": -0.4, "(LF|RF)_KFE": -0.8, "(LH|RH)_KFE": 0.8,
            "SH_ROT": 0.0, "SH_FLE": -0.6, "EL_FLE": 2.0, "FA_ROT": 0.0, "WRIST_1": 0.0, "WRIST_2": 0.0,
        },
        actuators={"legs": anydrive_legs(), "arm": dynaarm()},
        termination_contact_bodies=["base"],
        # the legs above the feet and the arm make no heightfield contacts (below): their ground contacts are
        # penalized through the probes
        penalized_contact_bodies=[".._THIGH", ".._SHANK", "shoulder", "upperarm", "elbow", "forearm", "wrist_1", "wrist_2"],
        # only the feet touch the terrain in the physics: the heightfield narrowphase of the thigh boxes and shank
        # capsules took 43 % of the GPU physics time (benchmarks/bench_physics_options.py; 1.77x faster physics at
        # 4096 envs on an H100). Knee and thigh ground contacts are still seen (and penalized) by the probes.
        terrain_collision_shapes=[".._FOOT"],
    )
