"""Deployment object: stereo frames in, interception command (or the reason why not) out.

``ShuttlePerceptionPipeline.process(left, right, t_shutter, cam_pos, cam_quat, t_now)``:

1. check the inputs (timestamps finite and increasing, pose a rotation, images of the calibrated size); a bad
   frame is skipped with a reason and the filter state is left untouched;
2. HSV blob in both rectified images (searched first in windows around the tracked shuttle's predicted pixel
   position, then in the full frames) -> triangulated point in the left optical frame -> map frame with the
   camera pose *at the shutter time*;
3. the shared :class:`ShuttleEKF` (N = 1, float64) fuses it at the shutter time;
4. latency compensation: the filtered state at the shutter time is propagated forward by the flight model and the
   swing time is expressed on the common clock, so the command is valid at ``t_now`` (60-160 ms later on the
   paper's robot); ``time_to_go`` is counted from ``t_now``;
5. the predicted path must cross the service-area rectangle at net height (1.55 m) and at ground level (fig. S1);
   the swing time is the descending crossing of the configurable swing height;
6. if the shuttle is not currently giving a qualified prediction, the last command is held for up to 2 s after
   the last detection.

The same flight model, EKF and interception predictor are used by the training environment.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from legged_badminton.perception.detector import HSVThresholds, StereoRig, StereoShuttleDetector
from legged_badminton.perception.ekf import EKFConfig, ShuttleEKF
from legged_badminton.perception.errors import ImageError, PerceptionConfigError, PoseError
from legged_badminton.perception.geometry import check_pose, quat_to_matrix, transform_points
from legged_badminton.perception.interception import predict_crossings


@dataclass(frozen=True)
class PipelineConfig:
    """Map frame: origin at the centre of the robot's half court, x toward the net, z up (the pool's frame).

    ``service_area`` = (x_min, x_max, y_min, y_max): both singles service courts of the robot's half, i.e. from
    the back boundary (6.70 m from the net) to the short service line (1.98 m from the net), singles width 5.18 m,
    with the net at x = +3.35 m.
    """

    swing_height: float = 1.8  # map z of the swing (base height + 1.25 m in the paper's games)
    net_height: float = 1.55  # rectangle (i)
    ground_height: float = 0.0  # rectangle (ii)
    service_area: tuple[float, float, float, float] = (-3.35, 1.37, -2.59, 2.59)
    hold_time: float = 2.0  # s the last command is kept after the last detection
    min_updates: int = 3  # EKF updates before a prediction is trusted
    horizon: float = 3.0  # s of rollout for the crossings
    rollout_dt: float = 0.05  # s; RK4 grid of the crossing search (Newton-refined; < 1 mm even from launch speed)
    max_latency: float = 0.5  # s; an older frame is stale and skipped

    def validate(self) -> None:
        x0, x1, y0, y1 = self.service_area
        if not (x0 < x1 and y0 < y1):
            raise PerceptionConfigError(f"PipelineConfig.service_area: expected x_min < x_max, y_min < y_max, got "
                                        f"{self.service_area}")
        if self.hold_time < 0 or self.min_updates < 1 or self.horizon <= 0 or self.rollout_dt <= 0:
            raise PerceptionConfigError("PipelineConfig: need hold_time >= 0, min_updates >= 1, horizon > 0, "
                                        "rollout_dt > 0")


@dataclass
class InterceptionCommand:
    point: np.ndarray  # (3,) map frame, where the shuttle crosses the swing height
    shuttle_velocity: np.ndarray  # (3,) at the crossing
    swing_time: float  # absolute time (same clock as the timestamps) of the crossing
    time_to_go: float  # swing_time - t_now
    held: bool  # True if this is a held earlier prediction


@dataclass
class PipelineResult:
    command: InterceptionCommand | None
    reason: str  # "ok", "held", or why there is no command
    detection: np.ndarray | None = None  # map-frame measurement of this frame, if any
    measurement_used: bool = False


class ShuttlePerceptionPipeline:
    def __init__(self, rig: StereoRig | None = None, thresholds: HSVThresholds | None = None,
                 ekf_config: EKFConfig | None = None, config: PipelineConfig | None = None):
        self.config = config or PipelineConfig()
        self.config.validate()
        self.detector = StereoShuttleDetector(rig, thresholds)
        # float64 so absolute (wall-clock) timestamps keep sub-microsecond resolution; times are also made
        # relative to the first frame.
        self.ekf = ShuttleEKF(1, ekf_config, dtype=torch.float64)
        self._t0: float | None = None
        self._last_t: float = -np.inf
        self._last_cmd: InterceptionCommand | None = None
        self._last_seen: float = -np.inf

    def reset(self) -> None:
        self.ekf.reset()
        self._last_cmd, self._last_seen = None, -np.inf

    def _held(self, t_now: float, why: str) -> PipelineResult:
        c = self._last_cmd
        if c is not None and t_now - self._last_seen <= self.config.hold_time:
            held = InterceptionCommand(c.point, c.shuttle_velocity, c.swing_time, c.swing_time - t_now, True)
            return PipelineResult(held, "held")
        return PipelineResult(None, why)

    def _pixel_hint(self, t_rel: float, cam_pos: np.ndarray, cam_quat: torch.Tensor):
        """Predicted (u_left, v, u_right) of the tracked shuttle at this shutter time, or None."""
        if not bool(self.ekf.tracking[0]):
            return None
        x = self.ekf.x[0].numpy()
        dt = t_rel - float(self.ekf.t[0])
        if not 0 <= dt <= self.ekf.config.reset_time:
            return None
        p, _ = self.ekf.flight.step(x[:3], x[3:], dt)  # numpy path of the shared flight model
        rot = quat_to_matrix(cam_quat).numpy()
        p_cam = rot.T @ (p - cam_pos)
        if p_cam[2] < 0.3:
            return None
        uv_l, uv_r = self.detector.rig.project(p_cam)
        return float(uv_l[0]), float(uv_l[1]), float(uv_r[0])

    def process(self, left: np.ndarray, right: np.ndarray, t_shutter: float, cam_pos, cam_quat,
                t_now: float | None = None) -> PipelineResult:
        """One stereo frame. ``cam_pos`` (3,), ``cam_quat`` (4,) xyzw: left optical frame in the map frame at
        ``t_shutter``; ``t_now`` (>= t_shutter, default t_shutter) is when the result is used."""
        t_now = t_shutter if t_now is None else t_now
        try:
            t_shutter, t_now = float(t_shutter), float(t_now)
        except (TypeError, ValueError):
            return PipelineResult(None, "bad timestamp: not a number")
        if not (np.isfinite(t_shutter) and np.isfinite(t_now)):
            return PipelineResult(None, "bad timestamp: not finite")
        if t_shutter <= self._last_t:
            return PipelineResult(None, f"bad timestamp: {t_shutter} does not increase (last {self._last_t})")
        if not 0 <= t_now - t_shutter <= self.config.max_latency:
            return PipelineResult(None, f"bad timestamp: latency {t_now - t_shutter:.3f} s outside "
                                        f"[0, {self.config.max_latency}]")
        pos = torch.as_tensor(np.asarray(cam_pos, dtype=np.float64))
        quat = torch.as_tensor(np.asarray(cam_quat, dtype=np.float64))
        try:
            check_pose(pos, quat, "camera pose")
            t_rel = t_shutter - (self._t0 if self._t0 is not None else t_shutter)
            det = self.detector.detect(left, right, self._pixel_hint(t_rel, pos.numpy(), quat))
        except (PoseError, ImageError) as e:
            return PipelineResult(None, f"skipped: {e}")
        self._last_t = t_shutter
        if self._t0 is None:
            self._t0 = t_shutter

        z = None
        if det.p_cam is not None:
            z = transform_points(pos, quat, torch.as_tensor(det.p_cam)).numpy()
        z_t = torch.as_tensor(z if z is not None else np.full(3, np.nan))
        info = self.ekf.step(t_rel, z_t, z is not None)
        used = bool(info.accepted[0] or info.started[0] or info.pending[0])
        if used:
            self._last_seen = t_shutter
        if bool(info.gated[0]):
            res = self._held(t_now, "measurement rejected by the outlier gate")
            res.detection = z
            return res
        if z is None:
            res = self._held(t_now, det.reason)
            return res
        if not (bool(self.ekf.tracking[0]) and int(self.ekf.num_updates[0]) >= self.config.min_updates):
            return PipelineResult(None, "tracking not converged yet", z, used)

        # Latency compensation: the filtered state is at the shutter time; the crossings are found by propagating
        # it forward, and their absolute times are compared with 'now'. This equals predicting to t_now first and
        # rolling out from there (same flow of the same ODE), but also keeps crossings that happened during the
        # latency (needed for the net-height test) and saves one prediction.
        cfg = self.config
        heights = np.array([cfg.net_height, cfg.ground_height, cfg.swing_height])
        xs = self.ekf.x[0].numpy()  # single shuttle: numpy float64 through the same flight model (less overhead)
        c = predict_crossings(xs[:3], xs[3:], heights, self.ekf.flight, cfg.rollout_dt, cfg.horizon)
        x0, x1, y0, y1 = cfg.service_area
        inside = ((c.point[:, 0] >= x0) & (c.point[:, 0] <= x1) & (c.point[:, 1] >= y0) & (c.point[:, 1] <= y1))
        if not bool(c.found[2]):
            self._last_cmd = None
            return PipelineResult(None, "no crossing of the swing height within the horizon", z, used)
        if not (bool(c.found[0] & inside[0]) and bool(c.found[1] & inside[1])):
            self._last_cmd = None  # a better estimate says this shuttle is not ours: drop any held command
            return PipelineResult(None, "trajectory does not cross the service area at net and ground height",
                                  z, used)
        t_swing = t_shutter + float(c.time[2])
        if t_swing < t_now:
            return PipelineResult(None, "swing time already passed", z, used)
        cmd = InterceptionCommand(c.point[2].copy(), c.velocity[2].copy(), t_swing, t_swing - t_now, False)
        self._last_cmd = cmd
        return PipelineResult(cmd, "ok", z, used)
