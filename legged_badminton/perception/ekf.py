"""Batched extended Kalman filter for the shuttlecock (supplement "Perception Parameters").

State x = (position, velocity) in the map frame, process model = the drag flight model
(:class:`~legged_badminton.perception.flight.ShuttleFlightModel`), measurement = position.

One class serves training (N envs on the GPU, per-env detection masks, one call per control step) and
deployment (N = 1, unbatched inputs accepted, variable dt between camera frames). Every per-env decision is a
mask combined with ``torch.where``; there is no per-env Python loop and no host synchronisation in :meth:`step`
(unless ``strict=True``), so a training step can be captured in a CUDA graph. State tensors are updated in place
for the same reason.

Track life cycle per env: EMPTY --measurement--> PENDING --second measurement within reset_time--> TRACKING
(two-point initialisation: position = last measurement, velocity = finite difference corrected by half a step
of the model acceleration). A TRACKING or PENDING env with no accepted measurement for longer than
``reset_time`` falls back to EMPTY. Measurements whose squared Mahalanobis distance (NIS) exceeds the chi-square
gate are rejected and leave the state untouched; ``max_consecutive_gated`` rejections in a row mean the track
itself is wrong (e.g. a bad two-point start), and it restarts from the latest measurement. Invalid input
(non-finite measurement or time, a time before the state's time, or a measurement not later than the previous
one) is masked out and reported; it never changes the state.

Parameter interpretation (the paper lists values, not their units): process noise std 2e-3 is the std of white
noise added to every state component per nominal perception frame (1/60 s); its variance scales with dt, so
the filter is time-adaptive. Measurement noise 4e-2 is the per-axis position std in m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from scipy.stats import chi2

from legged_badminton.perception.errors import PerceptionConfigError, PerceptionInputError, TimestampError
from legged_badminton.perception.flight import DEFAULT_G, DEFAULT_L, ShuttleFlightModel
from legged_badminton.perception.geometry import inv3x3

EMPTY, PENDING, TRACKING = 0, 1, 2


@dataclass(frozen=True)
class EKFConfig:
    process_noise_std: float = 2e-3  # per state component per nominal_dt (paper table)
    measurement_noise_std: float = 4e-2  # m, per axis (paper table)
    reset_time: float = 0.2  # s without accepted measurement before the track is dropped (paper table)
    nominal_dt: float = 1.0 / 60.0  # s, the camera frame period the process noise refers to (60 fps)
    gate_probability: float = 0.999  # chi-square(3) quantile of the NIS gate; 1.0 disables gating
    init_velocity_std: float = 0.3  # m/s extra velocity std at two-point init (finite-difference model error)
    max_init_speed: float = 45.0  # m/s; a faster two-point velocity means one of the points is an outlier
    max_consecutive_gated: int = 3  # this many gated measurements in a row: the track is wrong, restart from them
    substeps: int = 2  # RK4 substeps per prediction
    L: float = DEFAULT_L
    g: float = DEFAULT_G

    def validate(self) -> None:
        for name in ("process_noise_std", "measurement_noise_std", "reset_time", "nominal_dt", "max_init_speed"):
            if not getattr(self, name) > 0:
                raise PerceptionConfigError(f"EKFConfig.{name}: expected > 0, got {getattr(self, name)}")
        if not 0 < self.gate_probability <= 1:
            raise PerceptionConfigError(f"EKFConfig.gate_probability: expected in (0, 1], got {self.gate_probability}")
        if self.substeps < 1 or self.init_velocity_std < 0 or self.max_consecutive_gated < 1:
            raise PerceptionConfigError("EKFConfig: substeps must be >= 1 and init_velocity_std >= 0")

    @property
    def gate_threshold(self) -> float:
        return math.inf if self.gate_probability >= 1 else float(chi2.ppf(self.gate_probability, 3))


@dataclass
class EKFStepInfo:
    """Per-env outcome masks of one :meth:`ShuttleEKF.step` (all (N,))."""

    accepted: torch.Tensor  # measurement fused into a TRACKING state
    gated: torch.Tensor  # measurement rejected by the Mahalanobis gate
    started: torch.Tensor  # track initialised (second point) this step
    pending: torch.Tensor  # measurement stored as first point of a new track
    reset: torch.Tensor  # track dropped (no accepted measurement for > reset_time, or max_consecutive_gated hit)
    invalid: torch.Tensor  # a detection was flagged but the measurement or its time was invalid
    bad_time: torch.Tensor  # the step's time was non-finite or before the state's time (nothing done)
    nis: torch.Tensor  # normalised innovation squared (NaN where no innovation was computed)


class ShuttleEKF:
    """Batched shuttle EKF. ``num_envs = 1`` and unbatched inputs give the single-instance deployment filter."""

    def __init__(self, num_envs: int = 1, config: EKFConfig | None = None, device: str | torch.device = "cpu",
                 dtype: torch.dtype = torch.float32, compile: bool = False):
        """``compile=True`` wraps the step in ``torch.compile`` (fuses the ~500 small kernels of a step into a few;
        use it on the GPU for training, together with CUDA-graph capture of the env step)."""
        self.config = config or EKFConfig()
        self.config.validate()
        if num_envs < 1:
            raise PerceptionConfigError(f"ShuttleEKF: num_envs must be >= 1, got {num_envs}")
        self.num_envs, self.device, self.dtype = num_envs, torch.device(device), dtype
        self.flight = ShuttleFlightModel(L=self.config.L, g=self.config.g)
        self._gate = self.config.gate_threshold
        n, kw = num_envs, dict(device=self.device, dtype=dtype)
        self.x = torch.zeros(n, 6, **kw)
        self.P = torch.eye(6, **kw).repeat(n, 1, 1)
        self.t = torch.zeros(n, **kw)  # time of the state estimate
        self.t_meas = torch.full((n,), -math.inf, **kw)  # time of the last used (accepted/gated/pending) measurement
        self.t_accept = torch.full((n,), -math.inf, **kw)  # time of the last accepted (or pending) measurement
        self.status = torch.zeros(n, dtype=torch.long, device=self.device)
        self.pending_z = torch.zeros(n, 3, **kw)
        self.num_updates = torch.zeros(n, dtype=torch.long, device=self.device)
        self.num_gated = torch.zeros(n, dtype=torch.long, device=self.device)  # consecutive gated measurements
        self._eye6 = torch.eye(6, **kw)
        self._r = torch.eye(3, **kw) * self.config.measurement_noise_std ** 2
        self._core_fn = torch.compile(self._core, dynamic=False) if compile else self._core

    # ------------------------------------------------------------------ accessors
    @property
    def position(self) -> torch.Tensor:
        return self.x[:, :3]

    @property
    def velocity(self) -> torch.Tensor:
        return self.x[:, 3:]

    @property
    def tracking(self) -> torch.Tensor:
        """(N,) mask of envs with an initialised state estimate."""
        return self.status == TRACKING

    def reset(self, env_mask: torch.Tensor | None = None) -> None:
        """Drop the track of the masked envs (all if None), e.g. when the training env resets them."""
        m = torch.ones(self.num_envs, dtype=torch.bool, device=self.device) if env_mask is None \
            else self._mask(env_mask)
        self.status.masked_fill_(m, EMPTY)
        self.num_updates.masked_fill_(m, 0)
        self.num_gated.masked_fill_(m, 0)
        self.t_meas.masked_fill_(m, -math.inf)
        self.t_accept.masked_fill_(m, -math.inf)

    # ------------------------------------------------------------------ input helpers
    def _mask(self, m) -> torch.Tensor:
        m = torch.as_tensor(m, device=self.device)
        if m.dtype != torch.bool:  # env ids -> mask
            ids = m.long().reshape(-1)
            m = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
            m[ids] = True
        return m.reshape(-1).expand(self.num_envs) if m.numel() == 1 else m

    def _vec(self, v, width: int | None, name: str) -> torch.Tensor:
        v = torch.as_tensor(v, device=self.device, dtype=self.dtype)
        shape = (self.num_envs,) if width is None else (self.num_envs, width)
        if v.dim() == (0 if width is None else 1) and (width is None or v.shape[0] == width):
            v = v.expand(shape)  # unbatched convenience (broadcast to all envs; N = 1 in deployment)
        if tuple(v.shape) != shape:
            raise PerceptionInputError(f"ShuttleEKF.{name}: expected shape {shape} (or unbatched), "
                                       f"got {tuple(v.shape)}")
        return v

    def _process_noise(self, dt: torch.Tensor) -> torch.Tensor:
        var = self.config.process_noise_std ** 2 * (dt.clamp_min(0) / self.config.nominal_dt)
        return var[:, None, None] * self._eye6

    # ------------------------------------------------------------------ prediction
    def _predict(self, x: torch.Tensor, P: torch.Tensor, dt: torch.Tensor):
        p, v, phi = self.flight.step_with_jacobian(x[:, :3], x[:, 3:], dt, substeps=self.config.substeps)
        P = phi @ P @ phi.transpose(-1, -2) + self._process_noise(dt)
        return torch.cat([p, v], -1), P

    def peek(self, t) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """State (N, 6), covariance (N, 6, 6) and validity mask predicted to time ``t`` without changing the filter
        (latency compensation in deployment: filter at the shutter time, act on the state at 'now')."""
        t = self._vec(t, None, "peek")
        dt = torch.where(self.tracking & torch.isfinite(t), t - self.t, torch.zeros_like(t))
        x, P = self._predict(self.x, self.P, dt)
        return x, P, self.tracking & torch.isfinite(t) & (t >= self.t)

    def predict_to(self, t) -> torch.Tensor:
        """Advance tracking envs to time ``t`` with no measurement; returns the (N,) mask of advanced envs."""
        info = self.step(t, torch.zeros(self.num_envs, 3, device=self.device, dtype=self.dtype),
                         torch.zeros(self.num_envs, dtype=torch.bool, device=self.device))
        return self.tracking & ~info.bad_time

    # ------------------------------------------------------------------ the step
    def step(self, t, z, detected=None, strict: bool = False) -> EKFStepInfo:
        """Advance every env to time ``t`` and fuse the measurement ``z`` where ``detected``.

        Args:
            t: (N,) or scalar time of the measurement (s, same clock for all calls; float64 recommended for
               wall-clock times).
            z: (N, 3) or (3,) measured shuttle position in the map frame (ignored where not detected).
            detected: (N,) bool mask or scalar; defaults to "finite z".
            strict: raise :class:`TimestampError` / :class:`PerceptionInputError` instead of masking invalid
               input (deployment; synchronises with the device). The state is not touched when it raises.
        """
        t = self._vec(t, None, "step(t)")
        z = self._vec(z, 3, "step(z)")
        finite_z = torch.isfinite(z).all(-1)
        detected = finite_z if detected is None else self._vec(detected, None, "step(detected)").bool()
        if strict:
            bad_time, meas, invalid = self._input_masks(t, finite_z, detected, self.status, self.t, self.t_meas)
            if bool(bad_time.any()):
                raise TimestampError(f"ShuttleEKF.step: time {t[bad_time][0].item()} is not finite or precedes the "
                                     f"filter time {self.t[bad_time][0].item()}")
            if bool((detected & ~finite_z).any()):
                raise PerceptionInputError("ShuttleEKF.step: measurement contains NaN or inf")
            if bool(invalid.any()):
                raise TimestampError(f"ShuttleEKF.step: measurement time {t[invalid][0].item()} does not increase "
                                     f"(last measurement at {self.t_meas[invalid][0].item()})")

        out = self._core_fn(t, z, detected, *self._state())
        for dst, src in zip(self._state(), out[:9]):  # commit in place (stable addresses for CUDA graphs)
            dst.copy_(src)
        return EKFStepInfo(*out[9:])

    def _state(self) -> tuple[torch.Tensor, ...]:
        return (self.x, self.P, self.t, self.t_meas, self.t_accept, self.status, self.pending_z, self.num_updates,
                self.num_gated)

    @staticmethod
    def _input_masks(t, finite_z, detected, status, t_state, t_meas):
        bad_time = ~torch.isfinite(t) | ((status == TRACKING) & (t < t_state))
        meas = detected & finite_z & ~bad_time & (t > t_meas)
        return bad_time, meas, detected & ~meas

    def _core(self, t, z, detected, x0, P0, t_state, t_meas, t_accept, status, pending_z, num_updates, num_gated):
        """The whole filter step as a pure tensor function (no host sync), so it can be compiled / graph-captured."""
        cfg = self.config
        finite_z = torch.isfinite(z).all(-1)
        bad_time, meas, invalid = self._input_masks(t, finite_z, detected, status, t_state, t_meas)
        active = status != EMPTY

        # 1. Drop stale tracks (no accepted measurement for longer than the reset threshold).
        reset = active & ~bad_time & (t - t_accept > cfg.reset_time)
        status = torch.where(reset, torch.full_like(status, EMPTY), status)
        tracking = status == TRACKING

        # 2. Predict tracking envs to t (dt = 0 elsewhere, which is the identity).
        dt = torch.where(tracking & ~bad_time, t - t_state, torch.zeros_like(t))
        x_pred, P_pred = self._predict(x0, P0, dt)

        # 3. Measurement update with Mahalanobis gating (Joseph form keeps P symmetric positive definite).
        z_safe = torch.where(meas[:, None], z, x_pred[:, :3])
        innov = z_safe - x_pred[:, :3]
        S = P_pred[:, :3, :3] + self._r
        S_inv, _ = inv3x3(S)
        nis = (innov.unsqueeze(-2) @ S_inv @ innov.unsqueeze(-1)).squeeze(-1).squeeze(-1)
        upd = tracking & meas
        accept = upd & (nis <= self._gate)
        gated = upd & ~accept
        K = P_pred[:, :, :3] @ S_inv  # (N, 6, 3)
        x_upd = x_pred + (K @ innov.unsqueeze(-1)).squeeze(-1)
        IKH = self._eye6.clone().expand_as(P_pred).clone()
        IKH[:, :, :3] -= K
        P_upd = IKH @ P_pred @ IKH.transpose(-1, -2) + K @ self._r @ K.transpose(-1, -2)

        # 4. Two-point initialisation for PENDING envs with a new measurement.
        pend = (status == PENDING) & meas
        dtp = torch.where(pend, t - t_meas, torch.ones_like(t)).clamp_min(1e-6)
        v_fd = (z_safe - pending_z) / dtp[:, None]
        v0 = v_fd + 0.5 * dtp[:, None] * self.flight.acceleration(v_fd)  # average -> end-of-interval velocity
        plausible = torch.linalg.vector_norm(v0, dim=-1) <= cfg.max_init_speed
        start = pend & plausible
        restart_pending = pend & ~plausible  # implausible pair: keep the newer point as the first of a new track
        r = cfg.measurement_noise_std ** 2
        pv = (r / dtp)[:, None, None] * torch.eye(3, device=self.device, dtype=self.dtype)
        vv = (2 * r / dtp ** 2 + cfg.init_velocity_std ** 2)[:, None, None] * torch.eye(3, device=self.device,
                                                                                          dtype=self.dtype)
        P_init = torch.cat([torch.cat([self._r.expand_as(pv), pv], -1), torch.cat([pv, vv], -1)], -2)
        x_init = torch.cat([z_safe, v0], -1)

        # 5. EMPTY envs with a measurement store it as the first point; so does a track whose gate rejected
        #    max_consecutive_gated measurements in a row (the track, not the measurements, is wrong).
        lockout = gated & (num_gated + 1 >= cfg.max_consecutive_gated)
        new_pending = ((status == EMPTY) & meas) | restart_pending | lockout
        reset = reset | lockout

        tracked = tracking & ~bad_time
        x_new = torch.where(accept[:, None], x_upd, torch.where(tracked[:, None], x_pred, x0))
        x_new = torch.where(start[:, None], x_init, x_new)
        P_new = torch.where(accept[:, None, None], P_upd, torch.where(tracked[:, None, None], P_pred, P0))
        P_new = torch.where(start[:, None, None], P_init, P_new)
        status = torch.where(start, torch.full_like(status, TRACKING), status)
        status = torch.where(new_pending, torch.full_like(status, PENDING), status)
        used = accept | gated | start | new_pending
        got = accept | start | new_pending
        new_state = (
            x_new,
            0.5 * (P_new + P_new.transpose(-1, -2)),
            torch.where(tracked | start | new_pending, t, t_state),
            torch.where(used, t, torch.where(reset, torch.full_like(t, -math.inf), t_meas)),
            torch.where(got, t, t_accept),
            status,
            torch.where(new_pending[:, None], z_safe, pending_z),
            torch.where(reset | new_pending, torch.zeros_like(num_updates), num_updates + (accept | start).long()),
            torch.where(gated & ~lockout, num_gated + 1, torch.zeros_like(num_gated)),
        )
        info = (accept, gated, start, new_pending, reset, invalid, bad_time,
                torch.where(upd, nis, torch.full_like(nis, float("nan"))))
        return new_state + info
