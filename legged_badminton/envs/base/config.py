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

import inspect
import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from legged_badminton.actuators.config import ActuatorGroupCfg
from legged_badminton.errors import ConfigError


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _check_number(where: str, x) -> None:
    if not (_is_number(x) and math.isfinite(x)):
        raise ConfigError(f"{where}: expected a finite number, got {x!r}")


def check_range(where: str, r, lo: float = -math.inf) -> None:
    ok = isinstance(r, (tuple, list)) and len(r) == 2 and all(_is_number(v) and math.isfinite(v) for v in r)
    if not (ok and lo <= r[0] <= r[1]):
        raise ConfigError(f"{where}: expected (low, high) with {lo} <= low <= high, got {r!r}")


def _check_regex(where: str, pattern) -> None:
    try:
        re.compile(pattern)
    except (re.error, TypeError) as e:
        raise ConfigError(f"{where}: {pattern!r} is not a valid regular expression ({e})") from None


def _check_params(where: str, func, params: dict) -> None:
    """A term's params must be keyword arguments of its function (a typo fails here, naming the term, not at the
    first step)."""
    try:
        sig = inspect.signature(func)
    except (TypeError, ValueError):
        return
    if any(p.kind == p.VAR_KEYWORD for p in sig.parameters.values()):
        return
    names = [n for n in sig.parameters][1:]  # the first argument is the env
    bad = [k for k in params if k not in names]
    if bad:
        raise ConfigError(f"{where}.params: {bad} not accepted by {getattr(func, '__name__', func)}(env, "
                          f"{', '.join(names)})")



# Inductor modes of the env's compiled stages (EnvCfg.torch_compile_mode; "reduce-overhead": CUDA graphs; "auto":
# reduce-overhead where it applies, on CUDA with the inductor backend, else default)
TORCH_COMPILE_MODES = ("auto", "default", "reduce-overhead")


def resolve_compile_mode(mode: str, device, backend: str) -> str:
    """The Inductor mode the env's stages compile with: "auto" becomes "reduce-overhead" (CUDA graphs) on CUDA with
    the inductor backend (measured faster and matched against eager stepping: docs/performance.md), else "default"."""
    if mode != "auto":
        return mode
    import torch  # config stays importable without torch's start-up cost until an env is built

    return "reduce-overhead" if torch.device(device).type == "cuda" and backend == "inductor" else "default"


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
    camera_site: str | None = "camera"
    soft_joint_pos_limit: float = 0.95
    # JSON of identified actuator parameters (``sysid diagnose --export-config``) applied over ``actuators``
    actuator_override: str | None = None

    def validate(self, where: str = "env.robot") -> None:
        for name in ("termination_contact_bodies", "penalized_contact_bodies", "terrain_collision_bodies",
                     "terrain_collision_shapes"):
            for pat in getattr(self, name) or []:
                _check_regex(f"{where}.{name}", pat)
        if not 0 < self.soft_joint_pos_limit <= 1:
            raise ConfigError(f"{where}.soft_joint_pos_limit: expected in (0, 1], got {self.soft_joint_pos_limit}")
        if not math.isfinite(self.init_height):
            raise ConfigError(f"{where}.init_height: expected a finite number, got {self.init_height}")


@dataclass
class InitStateCfg:
    """Where a reset puts the base: at the env origin (the court frame's origin) plus uniform offsets."""

    pos_xy: float = 0.0  # U(-r, r) on x and y [m]
    yaw: float = 0.0  # U(-r, r) [rad] (0: facing +x, the net)

    def validate(self, where: str = "env.init_state") -> None:
        if not (self.pos_xy >= 0 and self.yaw >= 0):
            raise ConfigError(f"{where}: pos_xy and yaw are half-ranges, expected >= 0, got {self.pos_xy}, {self.yaw}")


@dataclass
class ActuatorRandCfg:
    """Per-world scales of an actuator group's dynamics, drawn once per world, uniform per joint (None: not
    randomized). The quantities the system-identification tool fits (friction, damping, armature) and the drive gains."""

    friction: tuple[float, float] | None = None
    joint_damping: tuple[float, float] | None = None
    armature: tuple[float, float] | None = None
    stiffness: tuple[float, float] | None = None  # kp
    damping: tuple[float, float] | None = None  # kd

    QUANTITIES = ("friction", "joint_damping", "armature", "stiffness", "damping")

    def validate(self, where: str) -> None:
        for q in self.QUANTITIES:
            r = getattr(self, q)
            if r is not None:
                check_range(f"{where}.{q}", r, lo=0.0)


@dataclass
class DomainRandCfg:
    friction_range: tuple[float, float] | None = (0.5, 1.25)
    added_base_mass_range: tuple[float, float] | None = (-2.0, 5.0)
    push_interval_s: float | None = 8.0
    max_push_vel_xy: float = 0.5
    # actuator group name -> scales of its dynamics (e.g. {"arm": ActuatorRandCfg(friction=(0.5, 1.5), ...)})
    actuators: dict[str, ActuatorRandCfg] = field(default_factory=dict)

    def validate(self, where: str = "env.domain_rand") -> None:
        if self.friction_range is not None:
            check_range(f"{where}.friction_range", self.friction_range, lo=0.0)
        if self.added_base_mass_range is not None:
            check_range(f"{where}.added_base_mass_range", self.added_base_mass_range)
        if self.push_interval_s is not None and not self.push_interval_s > 0:
            raise ConfigError(f"{where}.push_interval_s: expected > 0 s or None, got {self.push_interval_s}")
        if not self.max_push_vel_xy >= 0:
            raise ConfigError(f"{where}.max_push_vel_xy: expected >= 0 m/s, got {self.max_push_vel_xy}")
        for g, r in self.actuators.items():
            if not isinstance(r, ActuatorRandCfg):
                raise ConfigError(f"{where}.actuators.{g}: expected an ActuatorRandCfg, got {type(r).__name__}")
            r.validate(f"{where}.actuators.{g}")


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
    init_state: InitStateCfg = field(default_factory=InitStateCfg)
    # command terms by name (legged_badminton.envs.base.commands), built and updated in this order
    commands: dict[str, Any] = field(default_factory=dict)
    # logging statistics (episode sums, task events) accumulate on the device and are emitted as
    # ``extras["episode"]`` every this many steps (one host read each time instead of one per step). Keep it a divisor
    # of the train config's num_steps_per_env (24), so that every iteration logs one whole window.
    log_interval: int = 24
    # torch.compile the env's torch stages (fused kernels instead of ~1000 small launches per step): "auto" (on
    # CUDA, for envs whose code allows it), "always" (also on the CPU; the tests check it against eager), "never"
    torch_compile: str = "auto"
    # torch.compile backend of those stages; the CPU tests trace with "aot_eager" (Dynamo + AOTAutograd, no code
    # generation: the same graph capture in seconds instead of minutes of Inductor compilation)
    torch_compile_backend: str = "inductor"
    # Inductor's mode for those stages: "default" (fused kernels, each launched by the host), "reduce-overhead"
    # (the same kernels replayed as CUDA graphs, on CUDA only; envs/base/compile.py says why) or "auto"
    # (reduce-overhead on CUDA with the inductor backend, default otherwise)
    torch_compile_mode: str = "auto"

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
        if self.torch_compile_mode not in TORCH_COMPILE_MODES:
            raise ConfigError(f"env.torch_compile_mode: expected {' or '.join(map(repr, TORCH_COMPILE_MODES))}, got "
                              f"{self.torch_compile_mode!r}")
        if self.torch_compile_mode == "reduce-overhead" and self.torch_compile_backend != "inductor":
            raise ConfigError(f"env.torch_compile_mode: {self.torch_compile_mode!r} needs torch_compile_backend "
                              f"'inductor', got {self.torch_compile_backend!r}")
        if not (isinstance(self.log_interval, int) and self.log_interval >= 1):
            raise ConfigError(f"env.log_interval: expected an integer >= 1 (steps), got {self.log_interval!r}")
        if not (self.divergence_joint_vel > 0 and self.divergence_base_vel > 0):
            raise ConfigError(f"env.divergence_joint_vel / divergence_base_vel: expected > 0, got "
                              f"{self.divergence_joint_vel} / {self.divergence_base_vel}")
        t = self.terrain
        if t.max_height_diff < 0:
            raise ConfigError(f"env.terrain.max_height_diff: expected >= 0 m, got {t.max_height_diff}")
        if not (t.resolution > 0 and t.bump_wavelength > 0 and t.env_spacing > 0):
            raise ConfigError(f"env.terrain.resolution / bump_wavelength / env_spacing: expected > 0 m, got "
                              f"{t.resolution} / {t.bump_wavelength} / {t.env_spacing}")
        self.robot.validate()
        self.init_state.validate()
        self.domain_rand.validate()
        for gname, group in self.observations.items():
            if gname not in ("policy", "critic"):
                raise ConfigError(f"env.observations: group {gname!r} is not one of ['policy', 'critic']")
            for tname, term in group.terms.items():
                where = f"env.observations.{gname}.{tname}"
                if not callable(term.func):
                    raise ConfigError(f"{where}.func: expected a function, got {term.func!r}")
                _check_number(f"{where}.scale", term.scale)
                _check_params(where, term.func, term.params)
                if term.noise is not None and not isinstance(term.noise, NoiseCfg):
                    raise ConfigError(f"{where}.noise: expected a NoiseCfg or None, got {term.noise!r}")
                if term.clip is not None and not (_is_number(term.clip) and term.clip > 0):
                    raise ConfigError(f"{where}.clip: expected a number > 0 or None, got {term.clip!r}")
        if "policy" not in self.observations:
            raise ConfigError("env.observations: a 'policy' group is required")
        for tname, term in self.rewards.items():
            where = f"env.rewards.{tname}"
            if not callable(term.func):
                raise ConfigError(f"{where}.func: expected a function, got {term.func!r}")
            _check_number(f"{where}.weight", term.weight)
            _check_params(where, term.func, term.params)
        for cname, term in self.commands.items():
            from legged_badminton.envs.base.commands import CommandTermCfg

            if not isinstance(term, CommandTermCfg):
                raise ConfigError(f"env.commands.{cname}: expected a CommandTermCfg, got {type(term).__name__}")
        for cname, term in self.constraints.items():
            f = getattr(term, "func", None)
            if not (callable(f) or isinstance(f, str)):
                raise ConfigError(f"env.constraints.{cname}.func: expected a function or 'module:function', got {f!r}")
