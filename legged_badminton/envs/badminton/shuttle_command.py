"""The shuttle command: the shuttlecocks of the episode and what the robot perceives of them.

It owns the pre-sampled trajectory pool (supplement "Shuttle Trajectory Sampling": launch near the opponent's court
centre, in the court frame) and the perception in the loop (``legged_badminton.perception.SimulatedPerception``: the
camera at 60 fps with latency, the regressed noise model, the deployment EKF, the linearised interception).

For the swing command it is the *source* of the interceptions: for a swing at time T and height h it picks a
trajectory and places it in the env's court frame without moving it: the interception point is where that
trajectory really descends through h (court-scale targets, beside and behind the robot), and the launch happens
at T minus the trajectory's time to reach it (t_hidden, critic only). It holds the current and the next shuttle;
at a swing the next one becomes current and the filter starts a new track.

``perception="ground_truth"`` gives the swing command the true interception from the launch on (the paper's
"No Perception Behavior" baseline and Level I's ground-truth command); the camera still runs (its observation rows
stay), only the command ignores it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch

from legged_badminton.envs.base.commands import CommandTerm, CommandTermCfg
from legged_badminton.errors import ConfigError
from legged_badminton.perception import (CameraConfig, EKFConfig, NoiseModelCoefficients, SimulatedPerception,
                                         TrajectoryPool, TrajectoryPoolConfig)
from legged_badminton.perception.camera_stream import CameraStreamConfig
from legged_badminton.perception.geometry import matrix_to_quat
from legged_badminton.perception.training import PerceptionStep
from legged_badminton.perception.trajectory_pool import ShuttleTrack
from legged_badminton.utils.math import quat_mul

# optical frame (x right, y down, z forward) in the robot's camera-site frame (x forward, y left, z up)
_SITE_TO_OPTICAL = torch.tensor([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
_TRACK_FIELDS = ("idx", "t_launch", "offset", "t_swing", "intercept", "intercept_vel")


@dataclass
class ShuttleCommandCfg(CommandTermCfg):
    pool: TrajectoryPoolConfig = field(default_factory=lambda: TrajectoryPoolConfig(num_trajectories=4096))
    pool_seed: int = 0  # the pool is data (like the terrain): fixed by its own seed
    perception: str = "ekf"  # "ekf": the command is what the filter estimates; "ground_truth": the true one
    camera_hfov_deg: float = 80.0  # ZED X with the narrow lens (the paper chose a narrower FOV)
    camera_vfov_deg: float = 52.0
    stream: CameraStreamConfig = field(default_factory=CameraStreamConfig)
    ekf: EKFConfig = field(default_factory=EKFConfig)
    noise_model: str | None = None  # JSON of noise-model coefficients (perception fit-noise); None: shipped default
    min_updates: int = 3  # filter updates before the estimate is trusted (deployment pipeline)
    hold_s: float = 2.0  # the last estimate is kept this long after the last detection (paper)
    apex_margin: float = 0.05  # m: trajectories must rise this far above the highest swing height

    def term_class(self) -> type:
        return ShuttleCommand

    def __post_init__(self):
        if self.perception not in ("ekf", "ground_truth"):
            raise ConfigError(f"commands.shuttle.perception: expected 'ekf' or 'ground_truth', got {self.perception!r}")
        if not (0 < self.camera_hfov_deg < 180 and 0 < self.camera_vfov_deg < 180):
            raise ConfigError(f"commands.shuttle.camera_hfov_deg/camera_vfov_deg: expected in (0, 180), got "
                              f"{self.camera_hfov_deg}, {self.camera_vfov_deg}")
        if not (isinstance(self.min_updates, int) and self.min_updates >= 1):
            raise ConfigError(f"commands.shuttle.min_updates: expected an integer >= 1, got {self.min_updates!r}")
        if not self.hold_s >= 0:
            raise ConfigError(f"commands.shuttle.hold_s: expected >= 0 s, got {self.hold_s}")


class ShuttleCommand(CommandTerm):
    cfg: ShuttleCommandCfg

    def __init__(self, cfg: ShuttleCommandCfg, env, name: str):
        super().__init__(cfg, env, name)
        n, dev = self.num_envs, self.device
        pool_cfg = TrajectoryPoolConfig(**{**cfg.pool.__dict__, "dt": env.dt})
        gen = torch.Generator()
        gen.manual_seed(cfg.pool_seed)
        self.pool = TrajectoryPool.generate(pool_cfg, gen, device=dev)
        if "camera" not in env.site_names:
            raise ConfigError("robot.camera_site: the shuttle command needs a camera site on the robot")
        _, tf = env.site_frame("camera")
        self._optical_in_site = matrix_to_quat(_SITE_TO_OPTICAL).to(dev)
        self._cam_offset = tf[:3]
        noise = NoiseModelCoefficients.from_json(cfg.noise_model) if cfg.noise_model else None
        cam = CameraConfig(hfov_deg=cfg.camera_hfov_deg, vfov_deg=cfg.camera_vfov_deg)
        self.perception = SimulatedPerception(n, env.dt, device=dev, camera=cam, noise=noise, ekf=cfg.ekf,
                                              stream=cfg.stream, min_updates=cfg.min_updates, hold_time=cfg.hold_s)
        self.tag = torch.zeros(n, dtype=torch.long, device=dev)  # shuttles since the reset (frames carry it)
        self.cur, self.nxt = self._empty_track(), self._empty_track()
        self._grid = None  # the crossing-time table (prepare)
        self.last = PerceptionStep.empty(n, dev)  # this step's perception (observations, logging)
        self.shuttle_pos = torch.zeros(n, 3, device=dev)  # the current shuttle now (for logging and playback)

    def _empty_track(self) -> ShuttleTrack:
        n, dev = self.num_envs, self.device
        return ShuttleTrack(idx=torch.zeros(n, dtype=torch.long, device=dev), t_launch=torch.full((n,), 1e6, device=dev),
                            offset=torch.zeros(n, 3, device=dev), t_swing=torch.full((n,), 1e6, device=dev),
                            intercept=torch.zeros(n, 3, device=dev), intercept_vel=torch.zeros(n, 3, device=dev))

    # ---------------------------------------------------------------------------------------------- the source API
    def prepare(self, height_range: tuple[float, float]) -> None:
        """Called by the swing command with its swing-height range: tabulate every trajectory's descending crossing
        time on a 2 cm grid of the range (linearly interpolated). A swing at height h draws among the trajectories
        whose apex is ``apex_margin`` above h (the pool sorted by apex once; no host read per draw)."""
        lo, hi = height_range
        if float(self.pool.apex.max()) < hi + self.cfg.apex_margin:
            raise ConfigError(f"commands.shuttle.pool: no trajectory rises {self.cfg.apex_margin} m above the highest "
                              f"swing height {hi:.2f} m (highest apex {float(self.pool.apex.max()):.2f} m)")
        grid = torch.linspace(lo, hi, max(int(math.ceil((hi - lo) / 0.02)) + 1, 2), device=self.device)
        self._cross_t = self.pool.crossing_table(grid)[0]  # (M, H); entries above a trajectory's apex are never read
        self._grid = (lo, (hi - lo) / (len(grid) - 1), len(grid))
        self._apex_sorted, self._apex_order = torch.sort(self.pool.apex)  # the training draws' pool, fixed here

    def _crossing(self, idx: torch.Tensor, height: torch.Tensor) -> torch.Tensor:
        lo, step, count = self._grid
        f = ((height - lo) / step).clamp(0, count - 1 - 1e-4) if step > 0 else torch.zeros_like(height)
        i0 = f.floor().long()
        w = f - i0.float()
        i1 = (i0 + 1).clamp(max=count - 1)
        t = self._cross_t
        return t[idx, i0] * (1 - w) + t[idx, i1] * w

    def sample(self, mask: torch.Tensor, which: str, height: torch.Tensor, swing_time: torch.Tensor, rng):
        """A shuttle for the ``which`` slot ("current"/"next") where ``mask``: descending through ``height`` at
        ``swing_time`` in the env's court frame. Returns the interception point and the shuttle velocity there."""
        tr = self.draw(height, swing_time, rng)
        self._select(mask, tr, self.cur if which == "current" else self.nxt)
        return tr.intercept, tr.intercept_vel

    def draw(self, height: torch.Tensor, swing_time: torch.Tensor, rng) -> ShuttleTrack:
        """A new track per row (any batch of ``num_envs`` rows against ``env.env_origins``), stored nowhere: a pool
        trajectory that descends through ``height`` at ``swing_time`` in the row's court frame."""
        env = self.env
        m = self._apex_sorted.shape[0]  # the training trajectories (evaluation may append others: add_trajectories)
        count = m - torch.searchsorted(self._apex_sorted, height + self.cfg.apex_margin, right=True)
        pick = m - count + (rng.take1() * count).long().clamp(max=count - 1)
        idx = self._apex_order[pick]
        t_launch = swing_time - self._crossing(idx, height)
        offset = torch.cat([env.env_origins[:, :2], torch.zeros(self.num_envs, 1, device=self.device)], dim=-1)
        tr = ShuttleTrack(idx=idx, t_launch=t_launch, offset=offset, t_swing=swing_time,
                          intercept=offset, intercept_vel=offset)
        p, v, _ = self.pool.lookup(tr, swing_time)
        tr.intercept, tr.intercept_vel = p, v
        return tr

    @staticmethod
    def _select(mask: torch.Tensor, new: ShuttleTrack, dst: ShuttleTrack) -> None:
        """``dst`` takes ``new`` where ``mask``, in place (the term's state keeps its tensors: CUDA graphs keep
        addresses, envs/base/compile.py)."""
        for f in _TRACK_FIELDS:
            a, b = getattr(new, f), getattr(dst, f)
            b.copy_(torch.where(mask.view(-1, *([1] * (a.dim() - 1))), a, b))

    def promote(self, mask: torch.Tensor) -> None:
        """The next shuttle becomes the current one; the next slot is parked until the swing command draws again."""
        self._select(mask, self.nxt, self.cur)
        self._select(mask, self._empty_track(), self.nxt)
        self.tag.add_(mask.long())
        self.perception.new_target(mask)

    def estimate(self):
        """The perceived interception, or None when the command is the ground truth."""
        return None if self.cfg.perception == "ground_truth" else self.perception.estimate

    def visible(self) -> torch.Tensor:
        """(N,) the current shuttle has been launched (when a ground-truth command becomes known)."""
        return self.time >= self.cur.t_launch

    def hidden_times(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(N,) time until the current and the next shuttle are launched (0 once launched): critic only."""
        t = self.time
        return (self.cur.t_launch - t).clamp_min(0.0), (self.nxt.t_launch - t).clamp_min(0.0)

    # ---------------------------------------------------------------------------------------------- life cycle
    def reset(self, mask: torch.Tensor, rng) -> None:
        if self._grid is None:
            raise ConfigError(f"commands.{self.name}: no swing command uses it as its source (it has no heights)")
        self.tag.masked_fill_(mask, 0)
        self.perception.reset(mask, rng.take(2))
        # park both slots until the swing command draws (a standing env keeps them: never launched)
        far = self._empty_track()
        self._select(mask, far, self.cur)
        self._select(mask, far, self.nxt)
        self.last.clear(mask)

    def update(self, rng) -> None:
        cam_pos, cam_quat, cam_ang_vel = self.camera_pose()
        cur = self.cur

        def shuttle_at(t):
            return self.pool.lookup(cur, t)

        self.last.copy_(self.perception.step(self.time, cam_pos, cam_quat, cam_ang_vel, shuttle_at, cur.intercept,
                                             cur.intercept_vel, cur.t_swing, self.tag, rng.take(4)))
        self.shuttle_pos.copy_(self.pool.lookup(cur, self.time)[0])

    def camera_pose(self):
        """Optical-frame pose of the camera site (world) and its angular velocity (that of its body)."""
        env = self.env
        pos, quat, _ = env.site_state("camera")
        quat = quat_mul(quat, self._optical_in_site.expand_as(quat))
        return pos, quat, env.site_body_ang_vel("camera")

    def log(self, stats) -> None:
        est = self.perception.estimate
        stats.add_mean("Perception/detection_rate_in_fov", self.last.detected, self.last.delivered_in_fov)
        stats.add_mean("Perception/in_fov", self.last.in_fov, self.time >= self.cur.t_launch)
        err = torch.linalg.vector_norm(est.point - self.cur.intercept, dim=-1)
        stats.add_mean("Perception/interception_error", err, est.valid)
        stats.add_mean("Perception/estimate_valid", est.valid, self.time >= self.cur.t_launch)

    # ---------------------------------------------------------------------------------------------- playback
    def delivered_detection(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(N,) mask and (N, 3) world position of the detection of the current shuttle that the camera stream
        delivered to the filter during the last control step (the frame's shutter-time measurement), read back from
        the stream's ring buffer. (The frame's world position: ``last`` holds it in the camera frame.)"""
        s = self.perception.stream
        rows = torch.arange(self.num_envs, device=self.device)
        slot = (s.next_delivery - 1) % s.depth
        arrival = s.t_shutter[rows, slot] + s.latency
        before = (self.steps - 1).float() * self.env.dt  # the previous step's clock, computed as the clock is
        fresh = (s.next_delivery > 0) & (arrival > before) & (arrival <= self.time)
        hit = fresh & s.fields["detected"][rows, slot] & (s.fields["tag"][rows, slot] == self.tag)
        return hit, s.fields["z"][rows, slot]

    def debug_vis(self, vis, env_ids: list[int]) -> None:
        """The court and net (each env's court frame), the true shuttle and its trail, the detections delivered to
        the filter, the EKF state and the path it predicts, the camera frustum, and the perception error series."""
        from legged_badminton.viewer import palette

        ids = torch.as_tensor(env_ids, device=self.device)
        self._vis_court(vis, ids, palette)
        self._vis_shuttle(vis, ids, palette)
        self._vis_perception(vis, ids, palette)

    def _vis_court(self, vis, ids: torch.Tensor, c) -> None:
        """Court lines draped 1 cm over the terrain, the net (BWF heights), the court's floor: static, court frame."""
        import numpy as np

        from legged_badminton.envs.badminton import court
        from legged_badminton.viewer import shapes

        env, k = self.env, len(ids)
        origin = env.env_origins[ids] * torch.tensor([1.0, 1.0, 0.0], device=self.device)  # court frame: world z
        vis.frame("court", origin)
        xy = torch.as_tensor(shapes.subdivide(court.court_lines(), 0.25), dtype=torch.float32, device=self.device)
        z = env.terrain_height(xy[None] + origin[:, None, None, :2]) + 0.01
        vis.segments("court/lines", torch.cat([xy.expand(k, *xy.shape), z.unsqueeze(-1)], dim=-1),
                     color=c.COURT_LINES, width=0.02, static=True)
        half = court.DOUBLES_HALF_WIDTH
        net = shapes.vertical_grid((court.NET_X, -half), (court.NET_X, half), court.NET_HEIGHT - 0.76,
                                   court.NET_HEIGHT, 0.1)
        posts = [[[court.NET_X, y, 0.0], [court.NET_X, y, court.NET_HEIGHT]] for y in (-half, half)]
        vis.segments("court/net", np.concatenate([net, posts])[None].repeat(k, axis=0), color=c.NET, width=0.008,
                     static=True)
        floor, tri = shapes.floor_rectangle(court.BACK_X - 1.0, court.OPPONENT_BACK_X + 1.0, -half - 1.0, half + 1.0,
                                            -0.002)
        vis.mesh("court/floor", floor[None].repeat(k, axis=0), tri, color=c.COURT_FLOOR, static=True)

    def _vis_shuttle(self, vis, ids: torch.Tensor, c) -> None:
        """The true shuttle while it flies and its last 1.5 s (the pool's own samples); the detections delivered to
        the filter (a new shuttle, i.e. a new launch time, starts a new set)."""
        track = ShuttleTrack(**{f: getattr(self.cur, f)[ids] for f in _TRACK_FIELDS})
        now = self.time[ids]
        p, _, flying = self.pool.lookup(track, now)
        vis.points("shuttle", p, radius=0.04, color=c.TRUE, mask=flying)
        trail_s = 1.5
        n = int(round(trail_s / self.pool.dt)) + 1
        t0 = torch.maximum(now - trail_s, track.t_launch)
        trail, _, trail_flying = self.pool.lookup_sequence(track, t0, n)
        t_k = t0[:, None] + torch.arange(n, device=self.device) * self.pool.dt
        vis.polyline("shuttle_trail", trail, valid=trail_flying & (t_k <= now[:, None] + 1e-6), color=c.TRUE,
                     width=0.01, mask=now >= track.t_launch)
        hit, point = self.delivered_detection()
        vis.history("detections", point[ids], add=hit[ids], key=track.t_launch, radius=0.025, color=c.DETECTION)

    def _vis_perception(self, vis, ids: torch.Tensor, c) -> None:
        """The EKF state and its path (rolled forward by the filter's own flight model, 2 s or to the floor), the
        camera frustum (the optical frame at the camera site, the task's FOV) and the perception error."""
        import numpy as np

        ekf = self.perception.ekf
        tracking = ekf.tracking[ids]
        vis.points("ekf/state", ekf.position[ids], radius=0.045, color=c.ESTIMATE, mask=tracking)
        path = np.zeros((len(ids), 2, 3))
        if bool(tracking.any()):
            p, v = ekf.position[ids].double().cpu().numpy(), ekf.velocity[ids].double().cpu().numpy()
            path = [p]
            for _ in range(50):  # 2 s at 0.04 s, RK4 on numpy: 50 small steps rather than 50 x 30 torch launches
                p, v = ekf.flight.step(p, v, 0.04)
                path.append(p)
            path = np.stack(path, axis=1)
        vis.polyline("ekf/predicted_path", path, valid=path[..., 2] >= 0.0, color=c.ESTIMATE, width=0.008,
                     mask=tracking)

        cam_pos, cam_quat, _ = self.camera_pose()
        vis.camera("camera", cam_pos[ids], cam_quat[ids], hfov_deg=self.cfg.camera_hfov_deg,
                   vfov_deg=self.cfg.camera_vfov_deg, depth=4.0, color=c.CAMERA)

        est = self.perception.estimate
        err = torch.linalg.vector_norm(est.point - self.cur.intercept, dim=-1)
        vis.scalar("perception_error", err[ids], mask=est.valid[ids],
                   title="perception error: |estimated - true interception| [m]")

    # ---------------------------------------------------------------------------------------------- evaluation API
    # Fixed scenarios for legged_badminton.evaluation (the paper's protocol: one nominal flight, shifted over the
    # court). Training never calls these; they overwrite the current shuttle after the term's own draw.
    def add_trajectories(self, pool: TrajectoryPool) -> torch.Tensor:
        """Append the trajectories of ``pool`` (generated with this pool's dt and duration) and return their pool
        indices. The training draws keep using the original trajectories (those tabulated by ``prepare``). The pool
        grows (new tensors): call it right after the env is built, before its first step (the stages are compiled
        and, under CUDA graphs, their static tensors marked, at the first steps)."""
        mine = self.pool
        if pool.pos.shape[1:] != mine.pos.shape[1:] or pool.dt != mine.dt:
            raise ConfigError(f"commands.{self.name}.add_trajectories: expected trajectories of {mine.pos.shape[1]} "
                              f"samples at dt {mine.dt}, got {pool.pos.shape[1]} at dt {pool.dt}")
        from dataclasses import replace

        first = len(mine)
        self.pool = replace(mine, **{k: torch.cat([getattr(mine, k), getattr(pool, k).to(getattr(mine, k))])
                                     for k in ("pos", "vel", "length", "L")})
        return torch.arange(first, first + len(pool), device=self.device)

    def place_current(self, mask: torch.Tensor, idx: torch.Tensor, height: torch.Tensor, swing_time: torch.Tensor,
                      shift_xy: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The current shuttle of the envs in ``mask`` becomes pool trajectory ``idx`` (N,), moved horizontally by
        ``shift_xy`` (N, 2) in the env's court frame and in time so that it descends through ``height`` (N, absolute)
        at ``swing_time`` (N, commands' clock). Returns the interception point (world) and the shuttle velocity there.
        Reads the host once (a height the trajectory never descends through is an error)."""
        t_cross, found = self.pool.crossing_time(idx, height)
        if not bool((found | ~mask).all()):
            raise ConfigError(f"commands.{self.name}.place_current: trajectory never descends through the requested "
                              f"height (up to {float(height[mask].max()):.2f} m)")
        offset = torch.cat([self.env.env_origins[:, :2] + shift_xy, torch.zeros_like(height).unsqueeze(-1)], dim=-1)
        track = ShuttleTrack(idx=idx, t_launch=swing_time - t_cross, offset=offset, t_swing=swing_time,
                             intercept=offset, intercept_vel=offset)
        p, v, _ = self.pool.lookup(track, swing_time)
        track.intercept, track.intercept_vel = p, v
        self._select(mask, track, self.cur)
        return p, v
