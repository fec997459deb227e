"""Batched extended Kalman filter for the shuttlecock (supplement "Perception Parameters").

State x = (position, velocity) in the map frame, process model = the drag flight model
(:class:`~legged_badminton.perception.flight.ShuttleFlightModel`), measurement = position.

One class serves training (N envs on the GPU, per-env detection masks, one call per control step) and
deployment (N = 1, unbatched inputs accepted, variable dt between camera frames). Every per-env decision is
data, not control flow (one lookup in a decision table, then ``torch.where``); there is no per-env Python loop
and no host synchronisation in :meth:`step` (unless ``strict=True``), so a training step can be captured in a
CUDA graph. State tensors are updated in place for the same reason. A step is a fixed sequence of 92 tensor
operators whatever N (``tests/test_perception_ekf_ops.py`` bounds it): a graph replay is launch-bound, so the
operator count is what sets its time (see docs/perception.md, Performance).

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


# ---------------------------------------------------------------------------------------------------------------
# Decision logic. Every discrete per-env decision of a step (reset, gate, two-point start, restart, lock-out, the
# bookkeeping of times and counters) is a function of ten bits and the track status. `decision_logic` states it
# once, as boolean algebra on tensors; the filter evaluates it for all 6144 input combinations at construction and
# applies it per step with one table lookup, instead of ~60 small mask kernels.
# ---------------------------------------------------------------------------------------------------------------

# Float features compared in one kernel: column j of cat(t - T, t, z, |v0|) times _FEATURE_SIGN[j] > threshold[j].
#   0: t < t_state (as -(t - t_state) > 0)     1: t > t_meas (t - t_meas > 0)    2: stale (t - t_accept > reset_time)
#   3: t finite (t * 0 > -1)                   4-6: z_i finite                   7: |v0| <= max_init_speed
_FEATURE_SIGN = (-1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0)
_NUM_FEATURES = len(_FEATURE_SIGN)
# code = status + 3 * (sum_j feature_j 2^j) + _W_DETECTED * detected + _W_LOCKOUT * (num_gated + 1 >= max)
#        + _W_GATE * (nis <= gate)
_W_DETECTED = 3 << _NUM_FEATURES
_W_LOCKOUT = 2 * _W_DETECTED
_W_GATE = 4 * _W_DETECTED
_NUM_CODES_BEFORE_GATE = _W_GATE  # codes known before the prediction (the gate needs the predicted state)
_NUM_CODES = 2 * _W_GATE

# Columns of the boolean outcome table.
(F_ACCEPT, F_GATED, F_START, F_NEW_PENDING, F_RESET, F_INVALID, F_BAD_TIME, F_UPDATE, F_TRACKED) = range(9)
F_SET_TIMES = slice(9, 12)  # (t_state, t_meas, t_accept) <- t
F_CLEAR_TIMES = slice(12, 15)  # (t_state, t_meas, t_accept) <- -inf (unless set)
_NUM_FLAGS = 15
# Integer update table: counters_new = add + counters * mul, counters = (status, num_updates, num_gated).
I_ADD, I_MUL = slice(0, 3), slice(3, 6)


def decision_logic(status, lt_state, gt_meas, stale, t_finite, z_finite, detected, plausible, lockout_count,
                   gate_ok):
    """The filter's discrete logic on (M,) tensors (``status`` long, the rest bool); returns (flags, counters).

    flags: (M, 15) bool with the F_* columns; counters: (M, 6) long, new (status, num_updates, num_gated) =
    ``add + old * mul``. Inputs: ``lt_state`` t < t_state, ``gt_meas`` t > t_meas, ``stale`` t - t_accept >
    reset_time, ``z_finite`` all of z finite, ``plausible`` |two-point velocity| <= max_init_speed,
    ``lockout_count`` num_gated + 1 >= max_consecutive_gated, ``gate_ok`` NIS <= gate threshold.
    """
    bad_time = ~t_finite | ((status == TRACKING) & lt_state)
    meas = detected & z_finite & ~bad_time & gt_meas
    invalid = detected & ~meas
    # 1. Drop stale tracks (no accepted measurement for longer than the reset threshold).
    reset = (status != EMPTY) & ~bad_time & stale
    status = torch.where(reset, EMPTY, status)
    tracking = status == TRACKING
    tracked = tracking & ~bad_time  # predicted to t
    # 3. Measurement update with Mahalanobis gating.
    upd = tracking & meas
    accept = upd & gate_ok
    gated = upd & ~accept
    # 4. Two-point initialisation for PENDING envs with a new measurement; an implausible pair keeps the newer
    #    point as the first of a new track.
    pend = (status == PENDING) & meas
    start = pend & plausible
    restart_pending = pend & ~plausible
    # 5. EMPTY envs with a measurement store it as the first point; so does a track whose gate rejected
    #    max_consecutive_gated measurements in a row (the track, not the measurements, is wrong).
    lockout = gated & lockout_count
    new_pending = ((status == EMPTY) & meas) | restart_pending | lockout
    reset = reset | lockout
    status = torch.where(start, TRACKING, status)
    status = torch.where(new_pending, PENDING, status)
    used = accept | gated | start | new_pending
    got = accept | start | new_pending
    set_times = torch.stack([tracked | start | new_pending, used, got], -1)
    clear_times = torch.stack([torch.zeros_like(reset), reset, torch.zeros_like(reset)], -1)
    flags = torch.cat([torch.stack([accept, gated, start, new_pending, reset, invalid, bad_time, upd, tracked], -1),
                       set_times, clear_times], -1)
    zero_updates = reset | new_pending
    keep_gated = gated & ~lockout
    add = torch.stack([status, ((accept | start) & ~zero_updates).long(), keep_gated.long()], -1)
    mul = torch.stack([torch.zeros_like(status), (~zero_updates).long(), keep_gated.long()], -1)
    return flags, torch.cat([add, mul], -1)


def _norm(v: torch.Tensor) -> torch.Tensor:
    return torch.linalg.vector_norm(v, dim=-1, keepdim=True)


def _addcmul(base, t1, t2, value: float, out: torch.Tensor | None = None) -> torch.Tensor:
    """base + value * t1 * t2 in one operator, written into ``out`` if given (e.g. the flight-model acceleration
    g - |v| v / L as _addcmul(g, |v|, v, -1 / L))."""
    if out is None:
        return torch.addcmul(base, t1, t2, value=value)
    return torch.addcmul(base, t1, t2, value=value, out=out)


def _code_bits(codes: torch.Tensor):
    """Decode table indices into the inputs of :func:`decision_logic`."""
    status, rest = codes % 3, codes // 3
    bit = [((rest >> j) & 1).bool() for j in range(_NUM_FEATURES + 3)]
    z_finite = bit[4] & bit[5] & bit[6]
    return dict(status=status, lt_state=bit[0], gt_meas=bit[1], stale=bit[2], t_finite=bit[3], z_finite=z_finite,
                plausible=bit[7], detected=bit[8], lockout_count=bit[9], gate_ok=bit[10])


def decision_tables() -> tuple[torch.Tensor, torch.Tensor]:
    """(flags (6144, 15) bool, counter updates (6144, 6) long) of :func:`decision_logic` for every code."""
    return decision_logic(**_code_bits(torch.arange(_NUM_CODES)))


class ShuttleEKF:
    """Batched shuttle EKF. ``num_envs = 1`` and unbatched inputs give the single-instance deployment filter.

    A step issues 92 tensor operators (about 100 kernels on the GPU) whatever the batch size: the RK4 prediction and
    its Jacobian are evaluated in stacked form (stage values written into one buffer, combined by one batched
    matrix product per substep; the per-substep Jacobian in closed form for all substeps at once), the covariance
    algebra is batched 6x6 / 6x3 products, and the discrete logic is one table lookup (see
    :func:`decision_logic`). The state is written in place by the last operator that computes it (``out=``).
    """

    def __init__(self, num_envs: int = 1, config: EKFConfig | None = None, device: str | torch.device = "cpu",
                 dtype: torch.dtype = torch.float32, compile: bool = False):
        """``compile=True`` wraps the step in ``torch.compile`` (one graph, no breaks; fuses the step's operators
        into a few kernels; an option on the GPU for training, together with CUDA-graph capture of the env step)."""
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
        # (t_state, t_meas, t_accept) per env: time of the state estimate, of the last used (accepted / gated /
        # pending) measurement and of the last accepted (or pending) measurement. Exposed as t, t_meas, t_accept.
        self._times = torch.tensor([0.0, -math.inf, -math.inf], **kw).repeat(n, 1)
        # (status, num_updates, num_gated) per env; num_gated counts consecutive gated measurements.
        self._counters = torch.zeros(n, 3, dtype=torch.long, device=self.device)
        self.pending_z = torch.zeros(n, 3, **kw)
        self._build_constants()
        self._core_fn = torch.compile(self._core, dynamic=False) if compile else self._core

    def _build_constants(self) -> None:
        cfg, kw = self.config, dict(device=self.device, dtype=self.dtype)
        m, L, r = cfg.substeps, cfg.L, cfg.measurement_noise_std ** 2
        self._eye3 = torch.eye(3, **kw)
        self._g3 = torch.tensor([0.0, 0.0, -cfg.g], **kw)
        # Per-step coefficients c = dt * (c1 + dt * c2) (one kernel pair for all of them), h = dt / substeps:
        #   [0] h, [1] h/2 (RK4 stages); [2:16] the (2, 7) RK4 combination weights (position row, velocity row)
        #   of the stage buffer (v2, v3, v4, a1, a2, a3, a4); [16:28] (3, 4) coefficients of the per-substep
        #   Jacobian polynomial in the midpoint speed s (see _predict); [28] process-noise variance.
        c1, c2 = torch.zeros(29, dtype=torch.float64), torch.zeros(29, dtype=torch.float64)
        c1[0], c1[1] = 1 / m, 0.5 / m
        # p' = p + h/2 v2 + h/3 v3 + h/6 v4 - h^2/12 a1;  v' = v + h/6 (a1 + 2 a2 + 2 a3 + a4)
        c1[2:5] = torch.tensor([1 / 2, 1 / 3, 1 / 6], dtype=torch.float64) / m
        c2[5] = -1 / 12 / m ** 2
        c1[12:16] = torch.tensor([1 / 6, 1 / 3, 1 / 3, 1 / 6], dtype=torch.float64) / m
        c1[16] = 1 / m  # alpha = h - (h^2 / 2L) s
        c2[20:22] = -1 / (2 * L) / m ** 2  # alpha, beta: -(h^2 / 2L) s
        c1[22:24] = -1 / L / m  # gamma, delta: -(h / L) s
        c2[26], c2[27] = 1 / (2 * L * L) / m ** 2, 3 / (2 * L * L) / m ** 2  # gamma: (h/L)^2 s^2 / 2, delta: 3/2
        c1[28] = cfg.process_noise_std ** 2 / cfg.nominal_dt
        self._c1, self._c2 = c1.to(**kw), c2.to(**kw)
        # Two-point initial covariance, halved (see _core): 0.5 [[r, r/dt], [r/dt, 2r/dt^2 + s_v^2]] (x) I3.
        self._pinit = 0.5 * torch.tensor([[[r, 0.0], [0.0, cfg.init_velocity_std ** 2]], [[0.0, r], [r, 0.0]],
                                          [[0.0, 0.0], [0.0, 2 * r]]], **kw)
        # Innovation covariance rows in the order of the cyclic cross products giving its cofactor rows.
        self._cof_rows = torch.tensor([1, 2, 0, 2, 0, 1], device=self.device)
        self._r6 = r * torch.eye(3, **kw)[self._cof_rows]
        # Feature comparison (see _FEATURE_SIGN); x <= M is -x > nextafter(-M, -inf) exactly in this dtype.
        thr = torch.tensor([0.0, 0.0, cfg.reset_time, -1.0, -1.0, -1.0, -1.0, -cfg.max_init_speed], **kw)
        thr[7] = torch.nextafter(thr[7], torch.tensor(-math.inf, **kw))
        self._feat_sign, self._feat_thr = torch.tensor(_FEATURE_SIGN, **kw), thr
        self._feat_weight = 3 * (2 ** torch.arange(_NUM_FEATURES, device=self.device))
        flags, counters = decision_tables()
        self._flag_table, self._counter_table = flags.to(self.device), counters.to(self.device)
        self._tracked_table = flags[:_NUM_CODES_BEFORE_GATE, F_TRACKED].contiguous().to(self.device)
        # 0-dim constants for torch.where (a Python scalar would be materialised on the device every call).
        self._zero, self._nan, self._neg_inf = (torch.tensor(v, **kw) for v in (0.0, math.nan, -math.inf))

    # ------------------------------------------------------------------ accessors
    @property
    def position(self) -> torch.Tensor:
        return self.x[:, :3]

    @property
    def velocity(self) -> torch.Tensor:
        return self.x[:, 3:]

    @property
    def t(self) -> torch.Tensor:
        """(N,) time of the state estimate (a view of the filter state)."""
        return self._times[:, 0]

    @property
    def t_meas(self) -> torch.Tensor:
        """(N,) time of the last used (accepted, gated or pending) measurement."""
        return self._times[:, 1]

    @property
    def t_accept(self) -> torch.Tensor:
        """(N,) time of the last accepted (or pending) measurement."""
        return self._times[:, 2]

    @property
    def status(self) -> torch.Tensor:
        """(N,) long: EMPTY, PENDING or TRACKING."""
        return self._counters[:, 0]

    @property
    def num_updates(self) -> torch.Tensor:
        """(N,) long: accepted measurements (including the two-point start) of the current track."""
        return self._counters[:, 1]

    @property
    def num_gated(self) -> torch.Tensor:
        """(N,) long: consecutive gated measurements."""
        return self._counters[:, 2]

    @property
    def tracking(self) -> torch.Tensor:
        """(N,) mask of envs with an initialised state estimate."""
        return self.status == TRACKING

    def reset(self, env_mask: torch.Tensor | None = None) -> None:
        """Drop the track of the masked envs (all if None), e.g. when the training env resets them. The state time
        is cleared too: a reset env may start a new clock (the training env's clock restarts at every episode)."""
        m = torch.ones(self.num_envs, dtype=torch.bool, device=self.device) if env_mask is None \
            else self._mask(env_mask)
        self._counters.masked_fill_(m[:, None], 0)  # status EMPTY, no updates, no gated measurements
        self._times.masked_fill_(m[:, None], -math.inf)

    # ------------------------------------------------------------------ input helpers
    def _mask(self, m) -> torch.Tensor:
        m = torch.as_tensor(m, device=self.device)
        if m.dtype != torch.bool:  # env ids -> mask
            ids = m.long().reshape(-1)
            m = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
            m[ids] = True
        return m.reshape(-1).expand(self.num_envs) if m.numel() == 1 else m

    def _vec(self, v, width: int | None, name: str, dtype: torch.dtype | None = None) -> torch.Tensor:
        v = torch.as_tensor(v, device=self.device, dtype=dtype or self.dtype)
        shape = (self.num_envs,) if width is None else (self.num_envs, width)
        if v.dim() == (0 if width is None else 1) and (width is None or v.shape[0] == width):
            v = v.expand(shape)  # unbatched convenience (broadcast to all envs; N = 1 in deployment)
        if tuple(v.shape) != shape:
            raise PerceptionInputError(f"ShuttleEKF.{name}: expected shape {shape} (or unbatched), "
                                       f"got {tuple(v.shape)}")
        return v

    # ------------------------------------------------------------------ prediction
    def _predict(self, x: torch.Tensor, P: torch.Tensor, dt: torch.Tensor, noise_dt: torch.Tensor | None = None):
        """State (N, 6) and covariance (N, 6, 6) advanced by ``dt`` (N,) with the flight model.

        The same RK4 substeps and the same Jacobian as :meth:`ShuttleFlightModel.step_with_jacobian`, evaluated
        with few operators: per substep the stages (v2, v3, v4, a1, a2, a3, a4) are written into one buffer B and
        (p', v') = (p, v) + W B is one batched product (p' = p + h/6 (v + 2 v2 + 2 v3 + v4) with v = v2 - h/2 a1).
        The substep Jacobian exp(A h) ~ I + A h + (A h)^2 / 2 with A = [[0, I], [0, J]], J = -(s I + s n n^T) / L at
        the midpoint velocity (speed s, direction n) is, in closed form, I + C R with R = [0, I] (velocity rows)
        and C = [[alpha I + beta n n^T], [gamma I + delta n n^T]] (6, 3), whose coefficients are polynomials in s
        ((J h)^2 = (s h / L)^2 (I + 3 n n^T)); all substeps' C are built at once, and P <- (I + C R) P (I + C R)^T
        is two batched products. ``noise_dt`` (default ``dt``) sets the process noise.
        """
        n, m = x.shape[0], self.config.substeps
        c = torch.addcmul(self._c1, dt[:, None], self._c2).mul_(dt[:, None])  # (N, 29), see _build_constants
        h, hh, w = c[:, 0:1], c[:, 1:2], c[:, 2:16].view(n, 2, 7)
        jac_poly = c[:, None, 16:28]  # (N, 1, 12): three (N, 1, 4) coefficient vectors
        y = x.reshape(n, 2, 3)  # (p, v)
        # Eager: stages are written straight into the buffer (out=). Dynamo cannot trace out= into a strided view,
        # so a compiled step stacks them instead (inductor fuses that away).
        compiling = torch.compiler.is_compiling()
        buf = None if compiling else torch.empty(n, m, 7, 3, device=x.device, dtype=x.dtype)
        ys = [y]
        for k in range(m):
            # Stage buffer rows: v2, v3, v4, a1, a2, a3, a4.
            row = (lambda j: None) if compiling else (lambda j, b=buf[:, k]: b[:, j])
            v = y[:, 1]
            a = _addcmul(self._g3, _norm(v), v, -1.0 / self.config.L, row(3))
            stages = {3: a}
            for j, step in enumerate((hh, hh, h)):  # v2 = v + h/2 a1, v3 = v + h/2 a2, v4 = v + h a3
                stages[j] = vj = _addcmul(v, step, a, 1.0, row(j))
                stages[4 + j] = a = _addcmul(self._g3, _norm(vj), vj, -1.0 / self.config.L, row(4 + j))
            y = torch.baddbmm(y, w, torch.stack([stages[j] for j in range(7)], 1) if compiling else buf[:, k])
            ys.append(y)
        # Substep Jacobians (all substeps at once) at the midpoint velocities.
        vel = torch.stack([yk[:, 1] for yk in ys], 1)  # (N, m + 1, 3)
        vm = torch.lerp(vel[:, :-1], vel[:, 1:], 0.5)
        s = torch.linalg.vector_norm(vm, dim=-1, keepdim=True)  # (N, m, 1)
        u = vm / s.clamp_min(1e-9)
        coef = torch.addcmul(jac_poly[..., 0:4], s, torch.addcmul(jac_poly[..., 4:8], s, jac_poly[..., 8:12]))
        coef = coef.view(n, m, 2, 2)  # [[alpha, beta], [gamma, delta]]
        cmat = torch.addcmul(coef[..., 0, None, None] * self._eye3, coef[..., 1, None, None] * u[:, :, None, :, None],
                             u[:, :, None, None, :]).view(n, m, 6, 3)
        for k in range(m):
            ck = cmat[:, k]
            P = torch.baddbmm(P, ck, P[:, 3:, :])
            P = torch.baddbmm(P, P[:, :, 3:], ck.mT)
        var = c[:, 28:29] if noise_dt is None else self._c1[28] * noise_dt[:, None]
        P.diagonal(0, -2, -1).add_(var)
        return y.reshape(n, 6), P

    def peek(self, t) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """State (N, 6), covariance (N, 6, 6) and validity mask predicted to time ``t`` without changing the filter
        (latency compensation in deployment: filter at the shutter time, act on the state at 'now')."""
        t = self._vec(t, None, "peek")
        dt = torch.where(self.tracking & torch.isfinite(t), t - self.t, torch.zeros_like(t))
        x, P = self._predict(self.x, self.P, dt, noise_dt=dt.clamp_min(0))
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
        if detected is None or strict:
            finite_z = torch.isfinite(z).all(-1)
        detected = finite_z if detected is None else self._vec(detected, None, "step(detected)", torch.bool)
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
        return EKFStepInfo(*self._core_fn(t, z, detected, self.x, self.P, self._times, self.pending_z,
                                          self._counters))

    @staticmethod
    def _input_masks(t, finite_z, detected, status, t_state, t_meas):
        bad_time = ~torch.isfinite(t) | ((status == TRACKING) & (t < t_state))
        meas = detected & finite_z & ~bad_time & (t > t_meas)
        return bad_time, meas, detected & ~meas

    def _core(self, t, z, detected, x, P, times, pending_z, counters):
        """The whole filter step on tensors (no host sync, static shapes), so it can be compiled / graph-captured.

        Writes the new state into ``x``, ``P``, ``times``, ``pending_z``, ``counters`` (in place, with the operator
        that computes it) and returns the EKFStepInfo fields.
        """
        n = x.shape[0]
        d = t[:, None] - times  # (N, 3): t - t_state, t - t_meas, t - t_accept

        # Two-point initialisation candidate (used where a PENDING env gets its second point).
        dtp = d[:, 1:2].clamp_min(1e-6)
        v_fd = (z - pending_z) / dtp
        acc = _addcmul(self._g3, _norm(v_fd), v_fd, -1.0 / self.config.L)
        v0 = torch.addcmul(v_fd, dtp, acc, value=0.5)  # average -> end-of-interval velocity
        speed = torch.linalg.vector_norm(v0, dim=-1, keepdim=True)

        # Discrete inputs -> table code (see decision_logic).
        feat = torch.cat([d, t[:, None], z, speed], -1) * self._feat_sign > self._feat_thr  # (N, 8)
        code = (feat * self._feat_weight).sum(-1) + counters[:, 0]
        code = torch.add(code, detected, alpha=_W_DETECTED)
        code = torch.add(code, counters[:, 2] >= self.config.max_consecutive_gated - 1, alpha=_W_LOCKOUT)
        tracked = self._tracked_table[code]

        # Predict tracked envs to t (dt = 0 elsewhere, which is exactly the identity).
        x_pred, P_pred = self._predict(x, P, torch.where(tracked, d[:, 0], self._zero))

        # Innovation, its covariance S = H P H^T + R through its cofactors (rows: cyclic cross products of rows),
        # K = P H^T S^-1 = P H^T cof^T / det, NIS = innov^T cof^T innov / det.
        innov = z - x_pred[:, :3]
        srows = P_pred[:, :, :3][:, self._cof_rows] + self._r6  # rows (1, 2, 0, 2, 0, 1) of S
        cof = torch.linalg.cross(srows[:, :3], srows[:, 3:], dim=-1)
        gain_num = torch.bmm(P_pred[:, :, :3], cof.mT)  # P H^T cof^T (N, 6, 3)
        det = torch.add(gain_num[:, 0, 0], cof[:, 0, 0], alpha=self.config.measurement_noise_std ** 2)
        nis = torch.bmm(torch.bmm(innov[:, None, :], cof), innov[:, :, None]).view(n) / det
        code = torch.add(code, nis <= self._gate, alpha=_W_GATE)
        flags, upd_counters = self._flag_table[code], self._counter_table[code]
        accept = flags[:, F_ACCEPT]

        # Joseph-form update where accepted; elsewhere the gain is 0, which leaves x_pred and P_pred exactly.
        gain = torch.where(accept[:, None, None], gain_num / det[:, None, None], self._zero)
        # (In-place products where the addend is not read again: an out-of-place baddbmm is a copy + a GEMM on CUDA.)
        x_upd = x_pred[:, :, None].baddbmm_(gain, torch.where(accept[:, None], innov, self._zero)[:, :, None])
        a = torch.baddbmm(P_pred, gain, P_pred[:, :3, :], alpha=-1)  # (I - K H) P
        a = torch.baddbmm(a, a[:, :, :3], gain.mT, alpha=-1)  # (I - K H) P (I - K H)^T
        p_half = a.baddbmm_(gain, gain.mT, beta=0.5, alpha=0.5 * self.config.measurement_noise_std ** 2)  # + K R K^T

        # Two-point start (halved covariance), then commit: P = P_half + P_half^T is exactly symmetric.
        pi = torch.addcdiv(self._pinit[0], torch.addcdiv(self._pinit[1], self._pinit[2], dtp[:, :, None]),
                           dtp[:, :, None])  # (N, 2, 2)
        p_init_half = (pi[:, :, None, :, None] * self._eye3[:, None, :]).reshape(n, 6, 6)
        start = flags[:, F_START, None]
        torch.where(start, torch.cat([z, v0], -1), x_upd.view(n, 6), out=x)
        p_new = torch.where(start[:, :, None], p_init_half, p_half)
        torch.add(p_new, p_new.mT, out=P)
        torch.where(flags[:, F_NEW_PENDING, None], z, pending_z, out=pending_z)
        torch.where(flags[:, F_SET_TIMES], t[:, None], torch.where(flags[:, F_CLEAR_TIMES], self._neg_inf, times),
                    out=times)
        torch.addcmul(upd_counters[:, I_ADD], counters, upd_counters[:, I_MUL], out=counters)
        return (accept, flags[:, F_GATED], flags[:, F_START], flags[:, F_NEW_PENDING], flags[:, F_RESET],
                flags[:, F_INVALID], flags[:, F_BAD_TIME], torch.where(flags[:, F_UPDATE], nis, self._nan))
