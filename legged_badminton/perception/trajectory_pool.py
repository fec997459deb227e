"""Pre-sampled shuttle trajectories for training (supplement "Shuttle Trajectory Sampling").

Frame: the map/world frame of the robot's half court: origin at the centre of the robot's half, x toward the net
and the opponent, z up. Initial states follow the supplement's distribution (launch near the opponent's court
centre, flying toward -x). Each trajectory is integrated at the control rate until it falls below ``z_end``.

Training use::

    pool = TrajectoryPool.generate(TrajectoryPoolConfig(), generator=g, device="cuda")
    idx = pool.sample_for_height(swing_height, generator=g)    # which trajectory per env (apex above the height)
    track = pool.align(idx, swing_height, swing_time, xy_offset) # pad + translate so it crosses the height at T
    p, v, flying = pool.lookup(track, t_env)                   # shuttle state at env time t_env (N,)
    P, V, F = pool.lookup_sequence(track, t0, n_steps)         # the padded tensor at the control rate

``align`` pads in time (before launch the shuttle waits at its launch point, ``flying`` is False) and translates
in time and horizontally, so that the shuttle descends through ``swing_height`` exactly at ``swing_time``.
Between stored samples the state is interpolated with cubic Hermite splines on (p, v), which is exact to
O(dt^4) and keeps the lookup free of integration.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

from legged_badminton.perception.errors import PerceptionConfigError, PerceptionInputError
from legged_badminton.perception.flight import DEFAULT_G, ShuttleFlightModel


@dataclass(frozen=True)
class TrajectoryPoolConfig:
    """Sampling ranges (SI units, uniform distributions) and storage settings.

    The initial-state ranges are the supplement's. ``L_range`` (randomised aerodynamic length) is not given in the
    paper; +-10 % around the measured 4.1 m is our choice.
    """

    num_trajectories: int = 4096
    p0_x: tuple[float, float] = (6.0, 7.0)
    p0_y: tuple[float, float] = (-2.0, 2.0)
    p0_z: tuple[float, float] = (-0.5, 2.5)
    v0_x: tuple[float, float] = (-19.0, -13.0)
    v0_y: tuple[float, float] = (-3.0, 3.0)
    v0_z: tuple[float, float] = (9.0, 15.0)
    L_range: tuple[float, float] = (3.7, 4.5)
    g: float = DEFAULT_G
    dt: float = 0.01  # control rate of the training env (100 Hz)
    substeps: int = 4  # RK4 substeps per stored sample (keeps the stored samples at ~1e-7 m accuracy)
    max_duration: float = 4.0  # s; trajectories are cut here or when they fall below z_end
    z_end: float = -0.5  # m; stop below the ground so crossings of z = 0 are always stored

    def validate(self) -> None:
        for name in ("p0_x", "p0_y", "p0_z", "v0_x", "v0_y", "v0_z", "L_range"):
            lo, hi = getattr(self, name)
            if not lo <= hi:
                raise PerceptionConfigError(f"TrajectoryPoolConfig.{name}: expected low <= high, got ({lo}, {hi})")
        if self.L_range[0] <= 0:
            raise PerceptionConfigError(f"TrajectoryPoolConfig.L_range: expected > 0, got {self.L_range}")
        if self.num_trajectories < 1 or self.dt <= 0 or self.substeps < 1 or self.max_duration <= self.dt:
            raise PerceptionConfigError(
                "TrajectoryPoolConfig: expected num_trajectories >= 1, dt > 0, substeps >= 1, max_duration > dt; got "
                f"{self.num_trajectories}, {self.dt}, {self.substeps}, {self.max_duration}")


@dataclass
class ShuttleTrack:
    """An aligned trajectory per env: pool index, launch time in env time, and horizontal offset."""

    idx: torch.Tensor  # (N,) long
    t_launch: torch.Tensor  # (N,) env time at which the shuttle is launched
    offset: torch.Tensor  # (N, 3) translation added to the stored positions (z component is 0)
    t_swing: torch.Tensor  # (N,) env time of the descending crossing of the swing height
    intercept: torch.Tensor  # (N, 3) shuttle position at t_swing (the interception target)
    intercept_vel: torch.Tensor  # (N, 3) shuttle velocity at t_swing

    def clone(self) -> "ShuttleTrack":
        """A copy (the shuttle command updates its tracks in place: keep one across steps with this)."""
        return ShuttleTrack(**{k: v.clone() for k, v in vars(self).items()})


@dataclass
class TrajectoryPool:
    """Stored trajectories: positions/velocities (M, T, 3) at ``dt``, valid length per trajectory, parameters."""

    pos: torch.Tensor
    vel: torch.Tensor
    length: torch.Tensor  # (M,) number of valid samples (the rest repeats the last sample)
    L: torch.Tensor  # (M,)
    dt: float
    g: float = DEFAULT_G
    config: TrajectoryPoolConfig = field(default_factory=TrajectoryPoolConfig)

    # ------------------------------------------------------------------ generation
    @classmethod
    def generate(cls, config: TrajectoryPoolConfig | None = None, generator: torch.Generator | None = None,
                 device: str | torch.device = "cpu", dtype: torch.dtype = torch.float32) -> "TrajectoryPool":
        """Sample ``config.num_trajectories`` initial states and aerodynamic lengths, and integrate them.

        Sampling happens on the generator's device (CPU by default) in float64 so the pool is identical for a given
        seed whatever the target device; the result is moved to ``device``/``dtype``.
        """
        cfg = config or TrajectoryPoolConfig()
        cfg.validate()
        gen_device = generator.device if generator is not None else torch.device("cpu")
        m = cfg.num_trajectories

        def u(lo_hi):
            lo, hi = lo_hi
            return lo + (hi - lo) * torch.rand(m, generator=generator, device=gen_device, dtype=torch.float64)

        p0 = torch.stack([u(cfg.p0_x), u(cfg.p0_y), u(cfg.p0_z)], dim=-1)
        v0 = torch.stack([u(cfg.v0_x), u(cfg.v0_y), u(cfg.v0_z)], dim=-1)
        L = u(cfg.L_range)
        flight = ShuttleFlightModel(L=float(L.mean()), g=cfg.g)
        n_steps = int(round(cfg.max_duration / cfg.dt))
        pos, vel = flight.rollout(p0, v0, cfg.dt, n_steps, L=L, substeps=cfg.substeps)
        below = pos[..., 2] < cfg.z_end
        # Valid length: up to and including the first sample below z_end (so the crossing of z_end is bracketed).
        first_below = torch.where(below.any(dim=1), below.float().argmax(dim=1), torch.full_like(L, n_steps).long())
        length = first_below + 1
        t_idx = torch.arange(n_steps + 1, device=gen_device)
        last = (length - 1)[:, None, None].expand(m, 1, 3)
        pad = t_idx[None, :, None] >= length[:, None, None]
        pos = torch.where(pad, torch.gather(pos, 1, last), pos)
        vel = torch.where(pad, torch.zeros_like(vel), vel)  # at rest once it has landed
        to = dict(device=device, dtype=dtype)
        return cls(pos=pos.to(**to), vel=vel.to(**to), length=length.to(device), L=L.to(**to), dt=cfg.dt, g=cfg.g,
                   config=cfg)

    def __len__(self) -> int:
        return self.pos.shape[0]

    @property
    def device(self) -> torch.device:
        return self.pos.device

    @property
    def durations(self) -> torch.Tensor:
        """(M,) stored flight duration of each trajectory in s."""
        return (self.length - 1).to(self.pos.dtype) * self.dt

    # ------------------------------------------------------------------ sampling and alignment
    def sample(self, n: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """(n,) uniform random trajectory indices on the pool's device (generator must live there too)."""
        return torch.randint(len(self), (n,), generator=generator, device=self.device)

    @property
    def apex(self) -> torch.Tensor:
        """(M,) maximum height of each stored trajectory."""
        return self.pos[..., 2].max(dim=1).values

    def sample_for_height(self, height: torch.Tensor, generator: torch.Generator | None = None,
                          margin: float = 0.05) -> torch.Tensor:
        """(N,) indices drawn uniformly among the trajectories whose apex exceeds ``height + margin`` (per env).

        With strong drag, low, flat launches peak at only ~1 m, so not every trajectory reaches every swing height.
        Vectorised: the pool is sorted by apex once and each env draws from the qualifying tail. Raises
        :class:`PerceptionInputError` if no trajectory reaches a requested height.
        """
        if not hasattr(self, "_apex_order"):
            apex_sorted, self._apex_order = torch.sort(self.apex)
            self._apex_sorted = apex_sorted.contiguous()
        h = torch.as_tensor(height, device=self.device, dtype=self.pos.dtype).reshape(-1) + margin
        count = len(self) - torch.searchsorted(self._apex_sorted, h, right=True)
        if bool((count == 0).any()):
            raise PerceptionInputError(f"TrajectoryPool.sample_for_height: no stored trajectory peaks above "
                                       f"{float(h.max()):.2f} m (highest apex {float(self._apex_sorted[-1]):.2f} m)")
        r = torch.rand(h.shape, generator=generator, device=self.device, dtype=torch.float64)
        pick = len(self) - count + (r * count).long().clamp_max(count - 1)
        return self._apex_order[pick]

    def crossing_time(self, idx: torch.Tensor, height: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Time after launch at which trajectory ``idx`` first descends through ``height`` (N,), and a valid mask.

        The bracketing sample pair is found on the stored grid; the time inside it is refined with two Newton steps
        on the Hermite interpolant.
        """
        z = self.pos[idx, :, 2]  # (N, T)
        vz = self.vel[idx, :, 2]
        h = height.to(z.dtype).unsqueeze(-1)
        t_count = z.shape[1]
        k = torch.arange(t_count - 1, device=z.device)
        valid_pair = k[None, :] < (self.length[idx] - 1)[:, None]
        desc = (z[:, :-1] >= h) & (z[:, 1:] < h) & valid_pair
        found = desc.any(dim=1)
        k0 = desc.float().argmax(dim=1)
        z0 = z.gather(1, k0[:, None]).squeeze(1)
        z1 = z.gather(1, (k0 + 1)[:, None]).squeeze(1)
        s = ((z0 - height) / (z0 - z1).clamp_min(1e-12)).clamp(0, 1)
        for _ in range(2):  # Newton on the cubic Hermite z(s)
            p, v = self._hermite(idx, k0, s)
            dz = p[:, 2] - height
            s = (s - dz / (v[:, 2] * self.dt).clamp_max(-1e-9)).clamp(0, 1)
        t = (k0.to(z.dtype) + s) * self.dt
        return t, found

    def crossing_table(self, heights: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(M, H) time after launch at which every stored trajectory first descends through each of ``heights``
        (H,), and a found mask: :meth:`crossing_time` for the whole pool and a grid of heights at once."""
        z = self.pos[..., 2]  # (M, T)
        h = heights.to(z.dtype).view(1, 1, -1)
        valid = (torch.arange(z.shape[1] - 1, device=z.device)[None, :] < (self.length - 1)[:, None])[..., None]
        desc = (z[:, :-1, None] >= h) & (z[:, 1:, None] < h) & valid  # (M, T-1, H)
        found = desc.any(dim=1)
        k0 = desc.float().argmax(dim=1)  # (M, H)
        m, n_h = k0.shape
        idx = torch.arange(m, device=z.device)[:, None].expand(m, n_h).reshape(-1)
        k0f, hf = k0.reshape(-1), heights.to(z.dtype).repeat(m)
        z0, z1 = z[idx, k0f], z[idx, (k0f + 1).clamp(max=z.shape[1] - 1)]
        s = ((z0 - hf) / (z0 - z1).clamp_min(1e-12)).clamp(0, 1)
        for _ in range(2):  # Newton on the cubic Hermite z(s), as crossing_time
            p, v = self._hermite(idx, k0f, s)
            s = (s - (p[:, 2] - hf) / (v[:, 2] * self.dt).clamp_max(-1e-9)).clamp(0, 1)
        return ((k0f.to(z.dtype) + s) * self.dt).view(m, n_h), found

    def align(self, idx: torch.Tensor, swing_height: torch.Tensor, swing_time: torch.Tensor,
              xy_offset: torch.Tensor | None = None) -> ShuttleTrack:
        """Pad and translate trajectories so they descend through ``swing_height`` (N,) at env time ``swing_time``.

        ``xy_offset`` (N, 2) or (N, 3) (z ignored) shifts the trajectory horizontally, e.g. to an env origin.
        Raises :class:`PerceptionInputError` if a trajectory never reaches the requested height (too high).
        """
        idx = idx.to(self.device).long()
        swing_height = torch.as_tensor(swing_height, device=self.device, dtype=self.pos.dtype).expand(idx.shape)
        swing_time = torch.as_tensor(swing_time, device=self.device, dtype=self.pos.dtype).expand(idx.shape)
        t_cross, found = self.crossing_time(idx, swing_height)
        if not bool(found.all()):
            bad = int((~found).sum())
            raise PerceptionInputError(
                f"TrajectoryPool.align: {bad} trajectory(ies) never descend through the requested swing height "
                f"(max requested {float(swing_height.max()):.2f} m); lower the height or resample")
        offset = torch.zeros(idx.shape[0], 3, device=self.device, dtype=self.pos.dtype)
        if xy_offset is not None:
            offset[:, :2] = xy_offset.to(offset)[:, :2]
        t_launch = swing_time - t_cross
        track = ShuttleTrack(idx=idx, t_launch=t_launch, offset=offset, t_swing=swing_time,
                             intercept=torch.empty_like(offset), intercept_vel=torch.empty_like(offset))
        p, v, _ = self.lookup(track, swing_time)
        track.intercept, track.intercept_vel = p, v
        return track

    # ------------------------------------------------------------------ lookup
    def _hermite(self, idx: torch.Tensor, k0: torch.Tensor, s: torch.Tensor):
        """Cubic Hermite interpolation between samples k0 and k0+1 at fraction s, for position and velocity."""
        last = self.pos.shape[1] - 1
        k1 = (k0 + 1).clamp_max(last)
        p0, p1 = self.pos[idx, k0], self.pos[idx, k1]
        v0, v1 = self.vel[idx, k0], self.vel[idx, k1]
        dt = self.dt
        s = s.unsqueeze(-1)
        s2, s3 = s * s, s * s * s
        h00, h10, h01, h11 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2
        p = h00 * p0 + h10 * dt * v0 + h01 * p1 + h11 * dt * v1
        dh00, dh10, dh01, dh11 = 6 * s2 - 6 * s, 3 * s2 - 4 * s + 1, -6 * s2 + 6 * s, 3 * s2 - 2 * s
        v = (dh00 * p0 + dh01 * p1) / dt + dh10 * v0 + dh11 * v1
        return p, v

    def lookup(self, track: ShuttleTrack, t_env: torch.Tensor):
        """Shuttle position/velocity (N, 3) at env time ``t_env`` (N,) and a mask ``flying`` (launched, not landed).

        Before launch the shuttle is held at its launch position with zero velocity; after the stored end it stays
        at the last stored sample (below ground) with zero velocity.
        """
        t_env = torch.as_tensor(t_env, device=self.device, dtype=self.pos.dtype).expand(track.idx.shape)
        tau = t_env - track.t_launch
        kf = tau / self.dt
        n_valid = (self.length[track.idx] - 1).to(kf.dtype)
        kf_c = torch.minimum(kf.clamp_min(0), n_valid)
        k0 = kf_c.floor().long().clamp_max(self.pos.shape[1] - 2)
        s = kf_c - k0.to(kf_c.dtype)
        p, v = self._hermite(track.idx, k0, s)
        flying = (kf >= 0) & (kf < n_valid)
        v = torch.where(flying.unsqueeze(-1), v, torch.zeros_like(v))
        return p + track.offset, v, flying

    def lookup_sequence(self, track: ShuttleTrack, t0: torch.Tensor | float, n_steps: int):
        """The padded, translated trajectory at the control rate: (N, n_steps, 3) positions and velocities, and
        the (N, n_steps) ``flying`` mask, for env times ``t0 + k * dt``."""
        n = track.idx.shape[0]
        t0 = torch.as_tensor(t0, device=self.device, dtype=self.pos.dtype).expand(n)
        ks = torch.arange(n_steps, device=self.device, dtype=self.pos.dtype)
        t = (t0[:, None] + ks[None, :] * self.dt).reshape(-1)
        rep = ShuttleTrack(idx=track.idx.repeat_interleave(n_steps), t_launch=track.t_launch.repeat_interleave(n_steps),
                           offset=track.offset.repeat_interleave(n_steps, dim=0), t_swing=track.t_swing,
                           intercept=track.intercept, intercept_vel=track.intercept_vel)
        p, v, f = self.lookup(rep, t)
        return p.view(n, n_steps, 3), v.view(n, n_steps, 3), f.view(n, n_steps)
