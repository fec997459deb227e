"""The swing command: where, when, how fast and with which face the racket must meet the shuttle.

Per episode an env gets ``targets_per_episode`` swing targets (paper: 6), the first ``first_swing_s`` after the reset
and the next ones ``swing_interval_s`` apart (paper: 2 s), or - for ``standing_ratio`` of the envs (paper: 10 %) -
none at all. After the last swing the robot stands. A target is

    position  p*  where the shuttle descends through the swing height (court frame; height above the nominal base)
    velocity  v*  the racket sweet spot's velocity at T: a speed toward a point of the opponent's court
    normal    n*  the racket-face normal that sends the shuttle that way (the supplement's deflection model)
    time      T   (control steps on the commands' clock)

and the *next* target is drawn one swing ahead, so that the critic can see it (cmd_next, T_next).

Where the positions come from is the ``source``: a command term that owns the shuttles (``ShuttleCommand``: the
pool's real crossings of the swing height, in the court frame) or, with ``source=None``, a box in front of the robot
(anymal_reach). What the *actor* is told (:attr:`observed`) is the perceived command when the source perceives
(EKF estimate: position, time, incoming velocity -> the same swing rules), else the ground truth once it is visible.

At the swing step (``steps == T``) the term records the racket's errors against the true target
(:attr:`swing_event` and the ``swing_*`` tensors: the single-step rewards and the evaluation read them), then
promotes the next target and draws a new next one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch

from legged_badminton.envs.badminton.court import court_origin
from legged_badminton.envs.badminton.deflection import NOMINAL_INCOMING, face_normal_for
from legged_badminton.envs.base.commands import CommandTerm, CommandTermCfg
from legged_badminton.envs.base.config import check_range
from legged_badminton.errors import ConfigError
from legged_badminton.utils.math import quat_from_yaw, quat_rotate, yaw_from_quat

Range = tuple[float, float]


@dataclass
class SwingRulesCfg:
    """The configurable rules behind a swing command (paper, Discussion: "a set of configurable rules determines the
    swing height, velocity, and orientation"). Ranges are uniform; see docs/anymal_badminton.md for the reasons."""

    height_above_base: Range = (0.9, 1.4)  # swing height above the nominal base height [m] (paper)
    speed: Range = (4.0, 19.0)  # commanded racket speed [m/s] (paper: commands up to 19 m/s)
    # the hit goes toward a point of the opponent's half (court frame; net at x = 3.35, back line at 10.05)
    aim_x: Range = (5.5, 9.5)
    aim_y: Range = (-2.0, 2.0)
    elevation_deg: Range = (10.0, 40.0)  # elevation of the outgoing direction above the horizontal

    def validate(self, where: str) -> None:
        check_range(f"{where}.height_above_base", self.height_above_base)
        check_range(f"{where}.speed", self.speed, 0.0)
        check_range(f"{where}.aim_x", self.aim_x)
        check_range(f"{where}.aim_y", self.aim_y)
        check_range(f"{where}.elevation_deg", self.elevation_deg, -89.0)
        if self.elevation_deg[1] > 89.0:
            raise ConfigError(f"{where}.elevation_deg: expected <= 89 deg, got {self.elevation_deg}")


@dataclass
class BoxTargetsCfg:
    """Targets without shuttles (``source=None``): a point in the robot's yaw frame at the time of the draw."""

    x: Range = (0.3, 1.0)  # ahead of the base [m]
    y: Range = (-0.6, 0.6)  # to the left [m]
    incoming_velocity: tuple[float, float, float] = NOMINAL_INCOMING  # the shuttle velocity the normal is made for

    def validate(self, where: str) -> None:
        check_range(f"{where}.x", self.x)
        check_range(f"{where}.y", self.y)


@dataclass
class SwingCommandCfg(CommandTermCfg):
    targets_per_episode: int = 6  # paper
    first_swing_s: Range = (2.0, 3.0)  # time of the first swing after a reset [s]
    swing_interval_s: Range = (2.0, 2.0)  # paper: swing targets 2 s apart
    standing_ratio: float = 0.1  # envs with no target (paper: 10 %)
    base_height: float | None = None  # nominal base height [m] the swing height is measured from; None: robot.init_height
    rules: SwingRulesCfg = field(default_factory=SwingRulesCfg)
    source: str | None = "shuttle"  # the command term that provides the interceptions; None: box targets
    box: BoxTargetsCfg = field(default_factory=BoxTargetsCfg)
    success_radius: float = 0.1  # m, sweet spot to target at T (paper: the racket's centre-to-edge distance)

    def term_class(self) -> type:
        return SwingCommand

    def __post_init__(self):
        where = "commands.swing"
        if not (isinstance(self.targets_per_episode, int) and self.targets_per_episode >= 1):
            raise ConfigError(f"{where}.targets_per_episode: expected an integer >= 1, got {self.targets_per_episode!r}")
        check_range(f"{where}.first_swing_s", self.first_swing_s, 0.0)
        check_range(f"{where}.swing_interval_s", self.swing_interval_s, 0.0)
        if not self.swing_interval_s[0] > 0:
            raise ConfigError(f"{where}.swing_interval_s: expected > 0 s, got {self.swing_interval_s}")
        if not 0.0 <= self.standing_ratio <= 1.0:
            raise ConfigError(f"{where}.standing_ratio: expected in [0, 1], got {self.standing_ratio}")
        if not self.success_radius > 0:
            raise ConfigError(f"{where}.success_radius: expected > 0 m, got {self.success_radius}")
        self.rules.validate(f"{where}.rules")
        self.box.validate(f"{where}.box")

    def last_swing_s(self) -> float:
        """Latest possible time of the last swing after a reset (sizes the episode)."""
        return self.first_swing_s[1] + (self.targets_per_episode - 1) * self.swing_interval_s[1]


class _Slot:
    """One target (current or next) per env: all (N, ...) tensors, updated in place under masks (the term's state
    keeps its tensors: CUDA graphs keep addresses, envs/base/compile.py)."""

    def __init__(self, n: int, device):
        f = dict(device=device)
        self.active = torch.zeros(n, dtype=torch.bool, **f)
        self.step = torch.zeros(n, dtype=torch.long, **f)
        self.pos = torch.zeros(n, 3, **f)  # world frame
        self.v_in = torch.zeros(n, 3, **f)  # shuttle velocity at the interception
        self.params = torch.zeros(n, 4, **f)  # speed, aim x, aim y (court frame), elevation [rad]
        self.vel = torch.zeros(n, 3, **f)  # commanded racket velocity
        self.normal = torch.zeros(n, 3, **f)  # commanded racket-face normal

    FIELDS = ("active", "step", "pos", "v_in", "params", "vel", "normal")

    def assign(self, mask: torch.Tensor, other: "_Slot | dict") -> None:
        get = other.get if isinstance(other, dict) else (lambda k: getattr(other, k))
        for k in self.FIELDS:
            new = get(k)
            if new is None:
                continue
            old = getattr(self, k)
            m = mask.view(-1, *([1] * (old.dim() - 1)))
            old.copy_(torch.where(m, new, old))


def swing_rule(point_w: torch.Tensor, v_in: torch.Tensor, params: torch.Tensor, court_origin: torch.Tensor):
    """Commanded racket velocity and face normal from the interception point, the incoming shuttle velocity and the
    drawn rule parameters (speed, aim x, aim y, elevation): the racket moves along the desired outgoing direction
    (horizontally toward the aim point, elevated), and the normal sends the shuttle that way."""
    speed, aim, elev = params[:, 0:1], params[:, 1:3], params[:, 3:4]
    d = aim - (point_w[:, :2] - court_origin[:, :2])
    d = d / torch.linalg.vector_norm(d, dim=-1, keepdim=True).clamp_min(1e-6)
    u = torch.cat([d * torch.cos(elev), torch.sin(elev)], dim=-1)
    vel = speed * u
    return vel, face_normal_for(v_in, vel, u)


class SwingCommand(CommandTerm):
    cfg: SwingCommandCfg

    def __init__(self, cfg: SwingCommandCfg, env, name: str):
        super().__init__(cfg, env, name)
        n, dev = self.num_envs, self.device
        self.base_height = env.cfg.robot.init_height if cfg.base_height is None else cfg.base_height
        self.source = None
        if cfg.source is not None:
            if cfg.source not in env.command_manager:
                raise ConfigError(f"commands.{name}.source: {cfg.source!r} is not a command term configured before "
                                  f"it; commands: {list(env.command_manager.terms)}")
            self.source = env.command_manager[cfg.source]
            h = cfg.rules.height_above_base
            self.source.prepare((self.base_height + h[0], self.base_height + h[1]))
        self.cur, self.nxt = _Slot(n, dev), _Slot(n, dev)
        self.standing = torch.zeros(n, dtype=torch.bool, device=dev)
        self.remaining = torch.zeros(n, device=dev)  # targets left in the episode, the current one included
        self.swing_count = torch.zeros(n, dtype=torch.long, device=dev)  # swings since the reset
        self._ranges = {k: torch.tensor(v, device=dev, dtype=torch.float32) for k, v in (
            ("height", cfg.rules.height_above_base), ("speed", cfg.rules.speed), ("aim_x", cfg.rules.aim_x),
            ("aim_y", cfg.rules.aim_y), ("elev", tuple(math.radians(e) for e in cfg.rules.elevation_deg)),
            ("first", cfg.first_swing_s), ("interval", cfg.swing_interval_s), ("box_x", cfg.box.x),
            ("box_y", cfg.box.y))}
        self._box_v_in = torch.tensor(cfg.box.incoming_velocity, device=dev).expand(n, 3)
        # this step's swing: event mask and the racket's state against the true target (rewards, evaluation); each
        # its own buffer, updated in place (copies of the targets and the racket at the step, not aliases)
        self.swing_event = torch.zeros(n, dtype=torch.bool, device=dev)
        self.swing_target_pos, self.swing_target_vel, self.swing_target_normal, self.swing_v_in = (
            torch.zeros(n, 3, device=dev) for _ in range(4))
        self.swing_ee_pos, self.swing_ee_vel, self.swing_ee_normal = (torch.zeros(n, 3, device=dev) for _ in range(3))
        self.swing_pos_error = torch.zeros(n, device=dev)
        self.swing_vel_error = torch.zeros(n, device=dev)
        self.swing_normal_cos = torch.zeros(n, device=dev)
        self.swing_perception_error = torch.zeros(n, device=dev)
        # what the actor is told (world frame; time until T [s]; valid)
        self.obs_pos, self.obs_vel, self.obs_normal = (torch.zeros(n, 3, device=dev) for _ in range(3))
        self.obs_time = torch.zeros(n, device=dev)
        self.obs_valid = torch.zeros(n, dtype=torch.bool, device=dev)

    # ---------------------------------------------------------------------------------------------- draws
    def _u(self, key: str, u: torch.Tensor) -> torch.Tensor:
        lo, hi = self._ranges[key]
        return lo + (hi - lo) * u

    def _steps(self, key: str, u: torch.Tensor) -> torch.Tensor:
        return torch.round(self._u(key, u) / self.env.dt).long().clamp(min=1)

    def _draw(self, slot: _Slot, which: str, mask: torch.Tensor, step: torch.Tensor, rng) -> None:
        """A new target for ``slot`` where ``mask``: swing at ``step`` (commands' clock), height, rule parameters,
        and its interception from the source (drawn for every env, selected by the mask)."""
        env = self.env
        u = rng.take(5)
        height = self.base_height + self._u("height", u[:, 0])
        params = torch.stack([self._u("speed", u[:, 1]), self._u("aim_x", u[:, 2]), self._u("aim_y", u[:, 3]),
                              self._u("elev", u[:, 4])], dim=-1)
        if self.source is not None:
            swing_time = step.float() * env.dt
            pos, v_in = self.source.sample(mask, which, height, swing_time, rng)
        else:
            pos, v_in = self._box_target(height, rng), self._box_v_in
        vel, normal = swing_rule(pos, v_in, params, env.env_origins)
        slot.assign(mask, {"step": step, "pos": pos, "v_in": v_in, "params": params, "vel": vel, "normal": normal})

    def _box_target(self, height: torch.Tensor, rng) -> torch.Tensor:
        env = self.env
        u = rng.take(2)
        local = torch.stack([self._u("box_x", u[:, 0]), self._u("box_y", u[:, 1]),
                             torch.zeros(self.num_envs, device=self.device)], dim=-1)
        p = env.base_pos + quat_rotate(quat_from_yaw(yaw_from_quat(env.base_quat)), local)
        return torch.cat([p[:, :2], height.unsqueeze(-1)], dim=-1)

    # ---------------------------------------------------------------------------------------------- life cycle
    def reset(self, mask: torch.Tensor, rng) -> None:
        cfg = self.cfg
        u = rng.take(3)
        standing = u[:, 0] < cfg.standing_ratio
        self.standing.copy_(torch.where(mask, standing, self.standing))
        self.remaining.copy_(torch.where(mask, torch.where(standing, 0.0, float(cfg.targets_per_episode)),
                                         self.remaining))
        self.swing_count.masked_fill_(mask, 0)
        self.swing_event.masked_fill_(mask, False)
        first = self._steps("first", u[:, 1])
        second = first + self._steps("interval", u[:, 2])
        self.cur.assign(mask, {"active": ~standing})
        self.nxt.assign(mask, {"active": ~standing & (cfg.targets_per_episode >= 2)})
        # standing envs get no shuttle at all (paper: "environments where no shuttlecock trajectories were assigned")
        self._draw(self.cur, "current", mask & ~standing, first, rng)
        self._draw(self.nxt, "next", mask & ~standing & (cfg.targets_per_episode >= 2), second, rng)
        self._refresh_observed()

    def update(self, rng) -> None:
        env = self.env
        self.swing_event.copy_(self.cur.active & (self.steps == self.cur.step))
        event = self.swing_event
        # the racket against the true target at T (before the next target is promoted)
        ee_normal = racket_normal(env)
        self.swing_target_pos.copy_(self.cur.pos)
        self.swing_target_vel.copy_(self.cur.vel)
        self.swing_target_normal.copy_(self.cur.normal)
        self.swing_v_in.copy_(self.cur.v_in)
        self.swing_ee_pos.copy_(env.ee_pos_w)
        self.swing_ee_vel.copy_(env.ee_vel_w)
        self.swing_ee_normal.copy_(ee_normal)
        self.swing_pos_error.copy_(torch.linalg.vector_norm(env.ee_pos_w - self.cur.pos, dim=-1))
        self.swing_vel_error.copy_(torch.linalg.vector_norm(env.ee_vel_w - self.cur.vel, dim=-1))
        self.swing_normal_cos.copy_((ee_normal * self.cur.normal).sum(-1))
        self.swing_perception_error.copy_(self._perception_error())
        # promote: the next target becomes the current one; a new next one is drawn while targets remain
        self.remaining.sub_(event.float())
        self.swing_count.add_(event.long())
        self.cur.assign(event, self.nxt)
        if self.source is not None:
            self.source.promote(event)
        more = event & (self.remaining >= 2)
        self.nxt.assign(event, {"active": more})
        self._draw(self.nxt, "next", more, self.cur.step + self._steps("interval", rng.take1()), rng)
        self._refresh_observed()

    def _perception_error(self) -> torch.Tensor:
        """|estimated - true interception| at the swing time (inf without an estimate; 0 for ground truth)."""
        est = self.source.estimate() if self.source is not None else None
        if est is None:
            return torch.zeros(self.num_envs, device=self.device)
        err = torch.linalg.vector_norm(est.point_at_T - self.cur.pos, dim=-1)
        return torch.where(est.valid, err, torch.full_like(err, math.inf))

    def _refresh_observed(self) -> None:
        """The command the actor sees: perceived (the source's estimate through the same rules) or the ground truth
        once visible; zero where there is none."""
        est = self.source.estimate() if self.source is not None else None
        t_true = (self.cur.step - self.steps).float() * self.env.dt
        if est is None:
            visible = self.cur.active & (self.source.visible() if self.source is not None else True)
            pos, vel, normal, t = self.cur.pos, self.cur.vel, self.cur.normal, t_true
        else:
            visible = self.cur.active & est.valid
            vel, normal = swing_rule(est.point, est.v_in, self.cur.params, self.env.env_origins)
            pos, t = est.point, est.time - self.time
        v1 = visible.unsqueeze(-1)
        self.obs_pos.copy_(torch.where(v1, pos, 0.0))
        self.obs_vel.copy_(torch.where(v1, vel, 0.0))
        self.obs_normal.copy_(torch.where(v1, normal, 0.0))
        self.obs_time.copy_(torch.where(visible, t.clamp_min(0.0), 0.0))
        self.obs_valid.copy_(visible)

    # ---------------------------------------------------------------------------------------------- reading
    @property
    def has_target(self) -> torch.Tensor:
        """(N,) the paper's T flag: the env is commanded to intercept (else: stand still)."""
        return self.cur.active

    def time_to_swing(self) -> torch.Tensor:
        """(N,) true time until the current swing [s], 0 without a target."""
        t = (self.cur.step - self.steps).float() * self.env.dt
        return torch.where(self.cur.active, t, 0.0)

    def swing_results(self) -> dict[str, torch.Tensor]:
        """The swings of this step, one row each (for evaluation; selecting them reads the device): errors against
        the true target, the target and the racket's state (court frame), and the env index."""
        e = self.swing_event
        origin = court_origin(self.env)
        rows = {
            "env": torch.arange(self.num_envs, device=self.device),
            "position_error": self.swing_pos_error,
            "velocity_error": self.swing_vel_error,
            "normal_angle": torch.acos(self.swing_normal_cos.clamp(-1.0, 1.0)),
            "perception_error": self.swing_perception_error,
            "target_pos": self.swing_target_pos - origin,
            "target_vel": self.swing_target_vel,
            "target_normal": self.swing_target_normal,
            "shuttle_vel": self.swing_v_in,
            "ee_pos": self.swing_ee_pos - origin,
            "ee_vel": self.swing_ee_vel,
            "ee_normal": self.swing_ee_normal,
            "swing_index": self.swing_count - 1,
        }
        return {k: v[e] for k, v in rows.items()}

    def log(self, stats) -> None:
        e = self.swing_event
        stats.add_mean("Swing/position_error", self.swing_pos_error, e)
        stats.add_mean("Swing/velocity_error", self.swing_vel_error, e)
        stats.add_mean("Swing/normal_angle_deg", torch.rad2deg(torch.acos(self.swing_normal_cos.clamp(-1, 1))), e)
        stats.add_mean("Swing/success_rate", self.swing_pos_error < self.cfg.success_radius, e)
        if self.source is not None:
            stats.add_mean("Swing/success_rate_perceived",
                           self.swing_pos_error + self.swing_perception_error < self.cfg.success_radius, e)
        stats.add_mean("Swing/racket_speed", torch.linalg.vector_norm(self.swing_ee_vel, dim=-1), e)

    def debug_vis(self, vis, env_ids: list[int]) -> None:
        """What the policy is told (the interception point, the racket velocity and face normal at T: perceived
        where the source perceives) against the true target, and the racket now. Velocities are drawn at 0.05 s per
        m/s (19 m/s: 0.95 m), normals 0.3 m long."""
        from legged_badminton.viewer import palette as c

        vel_s, normal_m = 0.05, 0.3  # arrow lengths: s of travel per m/s; m
        env, ids = self.env, torch.as_tensor(env_ids, device=self.device)
        told, active = self.obs_valid[ids], self.cur.active[ids]
        pos = self.obs_pos[ids]
        vis.points("told/interception", pos, radius=0.06, color=c.TOLD, mask=told)
        vis.arrows("told/racket_velocity", pos, self.obs_vel[ids] * vel_s, color=c.TOLD, mask=told)
        vis.arrows("told/face_normal", pos, self.obs_normal[ids] * normal_m, color=c.TOLD, radius=0.015,
                   mask=told)
        true = self.cur.pos[ids]
        vis.points("true/interception", true, radius=0.05, color=c.TRUE, mask=active)
        vis.arrows("true/racket_velocity", true, self.cur.vel[ids] * vel_s, color=c.TRUE_FAINT, mask=active)
        vis.arrows("true/face_normal", true, self.cur.normal[ids] * normal_m, color=c.TRUE_FAINT,
                   radius=0.015, mask=active)
        ee = env.ee_pos_w[ids]
        vis.points("racket/sweet_spot", ee, radius=0.035, color=c.RACKET)
        vis.arrows("racket/face_normal", ee, racket_normal(env)[ids] * normal_m, color=c.RACKET, radius=0.012)
        vis.arrows("racket/velocity", ee, env.ee_vel_w[ids] * vel_s, color=c.RACKET)
        vis.scalar("time_to_swing", self.obs_time[ids], mask=told, title="time to the swing the policy is told [s]")


    # ---------------------------------------------------------------------------------------------- evaluation API
    def set_scenario(self, mask: torch.Tensor, step: torch.Tensor, height: torch.Tensor, params: torch.Tensor,
                     trajectory: torch.Tensor, shift_xy: torch.Tensor) -> None:
        """Evaluation override (legged_badminton.evaluation; training never calls it): the *current* target of the
        envs in ``mask`` swings at ``step`` (N, long, commands' clock), ``height`` (N) above the nominal base height,
        with rule parameters ``params`` (N, 4: speed [m/s], aim x, aim y [court frame], elevation [rad]); its shuttle
        is the source's pool trajectory ``trajectory`` (N) shifted by ``shift_xy`` (N, 2) in the court frame
        (``ShuttleCommand.place_current``; a swing sooner than the flight time means a shuttle already in flight at
        the call). Call it right after a reset; the next target is left as drawn."""
        if self.source is None:
            raise ConfigError(f"commands.{self.name}.set_scenario: needs a shuttle source (it has box targets)")
        swing_time = step.float() * self.env.dt
        pos, v_in = self.source.place_current(mask, trajectory, self.base_height + height, swing_time, shift_xy)
        vel, normal = swing_rule(pos, v_in, params, self.env.env_origins)
        self.cur.assign(mask, {"active": torch.ones_like(mask), "step": step, "pos": pos, "v_in": v_in,
                               "params": params, "vel": vel, "normal": normal})
        self.standing.masked_fill_(mask, False)
        self.remaining.copy_(torch.where(mask, self.remaining.clamp_min(1.0), self.remaining))
        self._refresh_observed()


def racket_normal(env) -> torch.Tensor:
    """(N, 3) world-frame racket-face normal (the sweet-spot site's z axis: generate.py's racket frame)."""
    z = torch.zeros(env.num_envs, 3, device=env.device)
    z[:, 2] = 1.0
    return quat_rotate(env.ee_quat_w, z)
