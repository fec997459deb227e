"""The perception in the training loop (batched, any device, mask-based, compile-friendly).

What the robot would perceive of the true shuttle, with the deployment's own filter (paper, Fig. 6B)::

    camera frames at 60 fps (CameraStream: random phase, shutter -> measurement latency 60-160 ms)
      -> FOV and the regressed noise model (detection probability and position noise from the distance and the
         camera's angular speed, fig. 6C)
      -> the deployment EKF (ShuttleEKF, the same class and parameters), fed each measurement at its shutter time
      -> the supplement's linearised interception at the filter's time (eq. S-approx): the estimate's error at the
         shutter time propagated along the true trajectory to the swing time T, instead of a full rollout; the
         deployment pipeline rolls the filtered state forward from the same shutter time (latency compensation)
      -> the swing time where the estimated path crosses the swing height (first order: T_hat = T - dz / v_z), the
         command held for ``hold_s`` after the last used detection (paper: 2 s), trusted after ``min_updates``
         filter updates (the deployment pipeline's rule).

    perc = SimulatedPerception(num_envs, control_dt, device=device)
    perc.reset(mask, u2)                   # episode start (u2: (N, 2) U[0,1) for the frame phase and latency)
    out = perc.step(t_now, cam_pos, cam_quat, cam_ang_vel, shuttle_at, target_pos, target_vel, target_time, tag, u4)
    perc.new_target(mask)                  # the next shuttle: drop the track and the held estimate

``shuttle_at(t) -> (p, v, flying)`` gives the true shuttle at per-env times; frames recorded for an earlier target
(``tag`` differs) are dropped at delivery.
"""

from __future__ import annotations

import math
import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import torch

from legged_badminton.perception.camera import CameraConfig, CameraModel
from legged_badminton.perception.camera_stream import CameraStream, CameraStreamConfig
from legged_badminton.perception.ekf import EKFConfig, ShuttleEKF
from legged_badminton.perception.geometry import pose_valid
from legged_badminton.perception.noise_model import NoiseModelCoefficients, PerceptionNoiseModel
from legged_badminton.perception.pipeline import PipelineConfig


@dataclass
class PerceptionStep:
    detected: torch.Tensor  # (N,) a measurement of the shuttle was delivered this step (paper's D)
    p_cam_meas: torch.Tensor  # (N, 3) that measurement in the camera frame at its shutter (0 where none)
    in_fov: torch.Tensor  # (N,) the true shuttle was inside the FOV at the latest shutter
    delivered: torch.Tensor  # (N,) a frame of the current shuttle reached the filter this step
    delivered_in_fov: torch.Tensor  # (N,) ... and the shuttle was in the FOV at its shutter

    @classmethod
    def empty(cls, n: int, device) -> "PerceptionStep":
        """Nothing seen; each field its own buffer (a holder updates them in place: :meth:`copy_`)."""
        def flag():
            return torch.zeros(n, dtype=torch.bool, device=device)
        return cls(flag(), torch.zeros(n, 3, device=device), flag(), flag(), flag())

    def copy_(self, other: "PerceptionStep") -> None:
        """Take ``other``'s values into this step's tensors (in place: CUDA graphs keep addresses)."""
        for f in dataclasses.fields(self):
            getattr(self, f.name).copy_(getattr(other, f.name))

    def clear(self, mask: torch.Tensor) -> None:
        """Empty the rows of ``mask``, in place (envs that were just reset have seen nothing yet)."""
        for f in dataclasses.fields(self):
            t = getattr(self, f.name)
            keep = ~mask.view(-1, *([1] * (t.dim() - 1)))
            t.copy_(t & keep if t.dtype == torch.bool else t * keep)


@dataclass
class InterceptionEstimate:
    """The perceived interception (all on the caller's clock, world frame)."""

    point: torch.Tensor  # (N, 3) where the estimated path crosses the swing height
    point_at_T: torch.Tensor  # (N, 3) the estimated shuttle position at the true swing time (Level II's error)
    v_in: torch.Tensor  # (N, 3) estimated shuttle velocity at the crossing
    time: torch.Tensor  # (N,) estimated crossing time
    valid: torch.Tensor  # (N,) an estimate exists (fresh, or held)

    def clone(self) -> "InterceptionEstimate":
        """A copy (the perception updates its estimate in place: keep a step's with this)."""
        return InterceptionEstimate(**{f.name: getattr(self, f.name).clone() for f in dataclasses.fields(self)})


class SimulatedPerception:
    def __init__(self, num_envs: int, control_dt: float, device: str | torch.device = "cpu",
                 camera: CameraConfig | None = None, noise: NoiseModelCoefficients | None = None,
                 ekf: EKFConfig | None = None, stream: CameraStreamConfig | None = None,
                 min_updates: int = PipelineConfig.min_updates, hold_time: float = PipelineConfig.hold_time):
        self.num_envs, self.device, self.dt = num_envs, torch.device(device), control_dt
        self.camera = CameraModel(camera)
        self.noise = PerceptionNoiseModel(noise, self.camera)
        self.ekf = ShuttleEKF(num_envs, ekf, device=device)
        self.stream = CameraStream(num_envs, control_dt, stream, device)
        for name, shape, dtype in (("z", (3,), torch.float32), ("p_cam", (3,), torch.float32),
                                   ("detected", (), torch.bool), ("in_fov", (), torch.bool),
                                   ("p_true", (3,), torch.float32), ("v_true", (3,), torch.float32),
                                   ("tag", (), torch.long)):
            self.stream.add_field(name, shape, dtype)
        self.min_updates, self.hold_time = min_updates, hold_time
        n, dev = num_envs, self.device
        # the state below is updated in place (CUDA graphs keep addresses: envs/base/compile.py)
        self.estimate = InterceptionEstimate(*(torch.zeros(n, 3, device=dev) for _ in range(3)),
                                             torch.zeros(n, device=dev), torch.zeros(n, dtype=torch.bool, device=dev))
        self.t_fed = torch.zeros(n, device=dev)  # time of the last frame given to the filter
        self.last_seen = torch.full((n,), -math.inf, device=dev)  # shutter time of the last used detection
        self.in_fov = torch.zeros(n, dtype=torch.bool, device=dev)

    def reset(self, mask: torch.Tensor, u: torch.Tensor) -> None:
        """Episode start (clock at 0) where ``mask``; ``u`` (N, 2) U[0, 1) for the frame phase and the latency."""
        self.stream.reset(mask, u)
        self.t_fed.masked_fill_(mask, 0.0)
        self.in_fov.masked_fill_(mask, False)
        self.new_target(mask)

    def new_target(self, mask: torch.Tensor) -> None:
        self.ekf.reset(mask)
        self.last_seen.masked_fill_(mask, -math.inf)
        self.estimate.valid.masked_fill_(mask, False)

    def step(self, t_now: torch.Tensor, cam_pos: torch.Tensor, cam_quat: torch.Tensor, cam_ang_vel: torch.Tensor,
             shuttle_at: Callable, target_pos: torch.Tensor, target_vel: torch.Tensor, target_time: torch.Tensor,
             tag: torch.Tensor, u: torch.Tensor) -> PerceptionStep:
        """One control step ending at ``t_now`` (N,). Camera pose (optical frame, world) and its angular velocity
        at the end of the step (a frame's pose is taken as the step's: <= 10 ms apart); the true target (swing
        position, shuttle velocity there, time) of the current shuttle ``tag``; ``u`` (N, 4) U[0, 1) for the noise."""
        # 1. the frame shuttered during this step: true shuttle, FOV, detection and noisy measurement
        due, t_f = self.stream.shutter(t_now)
        p, v, flying = shuttle_at(t_f)
        p_cam = self.camera.to_camera(p, cam_pos, cam_quat)
        in_fov = self.camera.in_fov(p_cam) & flying & pose_valid(cam_pos, cam_quat)
        det, meas = self.noise.sample_from_uniforms(p_cam, cam_ang_vel, in_fov, u)
        meas = torch.nan_to_num(meas)
        z = self.camera.to_world(meas, cam_pos, cam_quat)
        self.stream.record(due, t_f, z=z, p_cam=meas, detected=det, in_fov=in_fov, p_true=p, v_true=v, tag=tag)
        self.in_fov.copy_(torch.where(due, in_fov, self.in_fov))
        # 2. the frame whose measurement is available now, to the filter at its shutter time
        arrived, t_s, fr = self.stream.deliver(t_now)
        arrived = arrived & (fr["tag"] == tag)
        detected = arrived & fr["detected"]
        self.t_fed.copy_(torch.where(arrived, t_s, self.t_fed))
        info = self.ekf.step(self.t_fed, fr["z"], detected)
        used = detected & (info.accepted | info.started | info.pending)
        self.last_seen.copy_(torch.where(used, self.t_fed, self.last_seen))
        # 3. the interception estimate at the filter's time, fresh where the filter moved and is trusted
        fresh = arrived & self.ekf.tracking & (self.ekf.num_updates >= self.min_updates)
        new = self._interception(fr["p_true"], fr["v_true"], target_pos, target_vel, target_time)
        held = self.estimate.valid & (t_now - self.last_seen <= self.hold_time)
        e = self.estimate
        f1 = fresh.unsqueeze(-1)
        e.point.copy_(torch.where(f1, new.point, e.point))
        e.point_at_T.copy_(torch.where(f1, new.point_at_T, e.point_at_T))
        e.v_in.copy_(torch.where(f1, new.v_in, e.v_in))
        e.time.copy_(torch.where(fresh, new.time, e.time))
        e.valid.copy_(fresh | held)
        meas_out = torch.where(detected.unsqueeze(-1), fr["p_cam"], torch.zeros_like(meas))
        return PerceptionStep(detected=detected, p_cam_meas=meas_out, in_fov=self.in_fov, delivered=arrived,
                              delivered_in_fov=arrived & fr["in_fov"])

    def _interception(self, p_t, v_t, p_T, v_T, T) -> InterceptionEstimate:
        """The supplement's linearisation at the filter's time t (the last fed shutter time)::

            p_hat_T = p_T + (p_hat_t - p_t) + (1 - 2 dt / L) (v_hat_t - v_t) (T - t)

        then, to first order, the estimated velocity at T (v_T + the velocity error), the time at which the
        estimated path crosses the swing height (T - dz / v_z), and the point there."""
        p_hat, v_hat = self.ekf.position, self.ekf.velocity
        ttg = (T - self.t_fed).clamp_min(0.0).unsqueeze(-1)
        dv = v_hat - v_t
        at_T = p_T + (p_hat - p_t) + (1.0 - 2.0 * self.dt / self.ekf.config.L) * dv * ttg
        v_in = v_T + dv
        vz = v_in[:, 2].clamp(max=-0.5)  # descending through the swing height (flatter: the shift is bounded)
        dt_cross = (-(at_T[:, 2] - p_T[:, 2]) / vz).clamp(-0.5, 0.5)
        point = at_T + v_in * dt_cross.unsqueeze(-1)
        return InterceptionEstimate(point, at_T, v_in, T + dt_cross, torch.ones_like(T, dtype=torch.bool))
