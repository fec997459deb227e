"""One-call-per-control-step perception for the training env (batched, any device).

Bundles camera geometry, the noise model and the EKF exactly as deployment uses them (same flight model, same
EKF class and parameters), plus the paper's linearised interception estimate::

    perc = SimulatedPerception(num_envs, device=device)
    out = perc.step(t_env, p_true, v_true, flying, base_pos, base_quat, base_lin_vel, base_ang_vel, generator)
    # out.detected, out.in_fov, out.p_cam_meas (0 where not detected), out.ekf_pos, out.ekf_vel, out.info
    p_hat_T = perc.estimated_interception(track.intercept, p_true, v_true, track.t_swing - t_env)
    perc.reset(env_ids)

All pose inputs: position (N, 3), quaternion xyzw (N, 4), velocities in the map frame. Rows with an invalid
base pose (non-finite, non-unit quaternion) get no detection that step (masked, never fed to the EKF).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from legged_badminton.perception.camera import CameraConfig, CameraModel
from legged_badminton.perception.ekf import EKFConfig, EKFStepInfo, ShuttleEKF
from legged_badminton.perception.geometry import pose_valid
from legged_badminton.perception.interception import linearized_interception
from legged_badminton.perception.noise_model import NoiseModelCoefficients, PerceptionNoiseModel


@dataclass
class PerceptionStep:
    detected: torch.Tensor  # (N,) shuttle detected this step
    in_fov: torch.Tensor  # (N,) true shuttle inside the camera FOV
    p_cam_true: torch.Tensor  # (N, 3) true shuttle position in the camera frame
    p_cam_meas: torch.Tensor  # (N, 3) noisy measurement in the camera frame, 0 where not detected
    ekf_pos: torch.Tensor  # (N, 3) EKF estimate (map frame), valid where ekf_tracking
    ekf_vel: torch.Tensor  # (N, 3)
    ekf_tracking: torch.Tensor  # (N,)
    info: EKFStepInfo


class SimulatedPerception:
    def __init__(self, num_envs: int, device: str | torch.device = "cpu", dtype: torch.dtype = torch.float32,
                 camera: CameraConfig | None = None, noise: NoiseModelCoefficients | None = None,
                 ekf: EKFConfig | None = None, compile: bool = False):
        self.camera = CameraModel(camera)
        self.noise = PerceptionNoiseModel(noise, self.camera)
        self.ekf = ShuttleEKF(num_envs, ekf, device=device, dtype=dtype, compile=compile)

    def reset(self, env_mask_or_ids=None) -> None:
        self.ekf.reset(env_mask_or_ids)

    def step(self, t, p_true, v_true, flying, base_pos, base_quat, base_lin_vel, base_ang_vel,
             generator: torch.Generator | None = None) -> PerceptionStep:
        cam_pos, cam_quat = self.camera.pose(base_pos, base_quat)
        # Camera linear velocity of a rigid mount: v_base + w x (R_base r_mount).
        cam_lin_vel = base_lin_vel + torch.linalg.cross(base_ang_vel, cam_pos - base_pos)
        p_cam = self.camera.to_camera(p_true, cam_pos, cam_quat)
        in_fov = self.camera.in_fov(p_cam) & flying & pose_valid(base_pos, base_quat)
        rate = self.camera.line_of_sight_rate(p_true, v_true, cam_pos, cam_lin_vel, base_ang_vel)
        detected, meas_cam = self.noise.sample(p_cam, rate, generator, in_fov=in_fov)
        z = self.camera.to_world(torch.nan_to_num(meas_cam), cam_pos, cam_quat)
        info = self.ekf.step(t, z, detected)
        meas_out = torch.where(detected[:, None], meas_cam, torch.zeros_like(meas_cam))
        return PerceptionStep(detected, in_fov, p_cam, meas_out, self.ekf.position.clone(),
                              self.ekf.velocity.clone(), self.ekf.tracking.clone(), info)

    def estimated_interception(self, p_T, p_t, v_t, time_to_go, dt: float = 0.01) -> torch.Tensor:
        """The paper's linearised interception from the EKF estimate (envs not tracking: the last estimate is
        stale; callers typically hold the previous value there)."""
        return linearized_interception(p_T, p_t, v_t, self.ekf.position, self.ekf.velocity, time_to_go, dt,
                                       self.ekf.config.L)
