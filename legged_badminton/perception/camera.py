"""Camera pose, field of view and line-of-sight geometry.

Frames:
  * map/world: z up (same frame as the flight model).
  * base: the robot base (x forward, y left, z up), pose given as position (N, 3) + quaternion xyzw (N, 4).
  * camera: the *optical* frame of the (left, rectified) camera, OpenCV convention: x right, y down, z forward
    along the optical axis. Stereo triangulation (``detector.py``) produces points in this frame too.

The camera is rigidly mounted: ``T_map_cam = T_map_base * T_base_cam``. The default mount is our assumption (the
paper gives none): 0.35 m ahead of and 0.10 m above the base origin, looking forward and pitched up by 20 deg.
The default FOV (80 deg x 52 deg) is the ZED X with its narrow (4 mm) lens; the paper says a narrower FOV was chosen.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from legged_badminton.perception.errors import PerceptionConfigError
from legged_badminton.perception.geometry import (inverse_transform_points, matrix_to_quat, quat_mul,
                                                  quat_to_matrix, transform_points)


def optical_mount_quat(pitch_up_deg: float = 20.0, yaw_deg: float = 0.0) -> tuple[float, float, float, float]:
    """xyzw rotation base <- camera-optical for a camera looking along base +x, pitched up/yawed left (degrees)."""
    # Columns of R_base_opt are the optical axes expressed in the base frame (before pitch/yaw):
    # optical x (right) = -y_base, optical y (down) = -z_base, optical z (forward) = +x_base.
    r_opt = torch.tensor([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]], dtype=torch.float64)
    p, y = math.radians(pitch_up_deg), math.radians(yaw_deg)
    # Pitch up = negative rotation about base y (z forward-up); yaw left = positive rotation about base z.
    r_pitch = torch.tensor([[math.cos(p), 0, -math.sin(p)], [0, 1, 0], [math.sin(p), 0, math.cos(p)]],
                           dtype=torch.float64)
    r_yaw = torch.tensor([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]],
                         dtype=torch.float64)
    q = matrix_to_quat(r_yaw @ r_pitch @ r_opt)
    return tuple(float(c) for c in q)


@dataclass(frozen=True)
class CameraConfig:
    """Camera mount (camera-optical frame in the base frame) and rectangular FOV (full angles, degrees)."""

    mount_pos: tuple[float, float, float] = (0.35, 0.0, 0.10)
    mount_quat: tuple[float, float, float, float] = optical_mount_quat(20.0)
    hfov_deg: float = 80.0
    vfov_deg: float = 52.0
    min_range: float = 0.3  # m; closer than this the stereo pair cannot match the shuttle
    max_range: float = 15.0  # m

    def validate(self) -> None:
        if not (0 < self.hfov_deg < 180 and 0 < self.vfov_deg < 180):
            raise PerceptionConfigError(f"CameraConfig: FOV angles must be in (0, 180) deg, got "
                                        f"{self.hfov_deg}, {self.vfov_deg}")
        if not 0 <= self.min_range < self.max_range:
            raise PerceptionConfigError(f"CameraConfig: need 0 <= min_range < max_range, got {self.min_range}, "
                                        f"{self.max_range}")
        n = math.sqrt(sum(c * c for c in self.mount_quat))
        if abs(n - 1) > 1e-3:
            raise PerceptionConfigError(f"CameraConfig.mount_quat: expected a unit xyzw quaternion, |q| = {n:.4f}")


class CameraModel:
    """Batched camera geometry. All methods take (N, ...) tensors (or unbatched (3,)/(4,)) on any device."""

    def __init__(self, config: CameraConfig | None = None):
        self.config = config or CameraConfig()
        self.config.validate()
        self._tan_h = math.tan(math.radians(self.config.hfov_deg) / 2)
        self._tan_v = math.tan(math.radians(self.config.vfov_deg) / 2)

    def _mount(self, like: torch.Tensor):
        pos = torch.tensor(self.config.mount_pos, device=like.device, dtype=like.dtype)
        quat = torch.tensor(self.config.mount_quat, device=like.device, dtype=like.dtype)
        return pos, quat

    def pose(self, base_pos: torch.Tensor, base_quat: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Camera-optical pose in the map frame from the base pose (xyzw)."""
        m_pos, m_quat = self._mount(base_pos)
        cam_pos = transform_points(base_pos, base_quat, m_pos.expand_as(base_pos))
        cam_quat = quat_mul(base_quat, m_quat.expand_as(base_quat))
        return cam_pos, cam_quat

    @staticmethod
    def to_camera(p_world: torch.Tensor, cam_pos: torch.Tensor, cam_quat: torch.Tensor) -> torch.Tensor:
        """Map-frame points (N, 3) into the camera-optical frame."""
        return inverse_transform_points(cam_pos, cam_quat, p_world)

    @staticmethod
    def to_world(p_cam: torch.Tensor, cam_pos: torch.Tensor, cam_quat: torch.Tensor) -> torch.Tensor:
        """Camera-optical points (N, 3) into the map frame."""
        return transform_points(cam_pos, cam_quat, p_cam)

    def in_fov(self, p_cam: torch.Tensor) -> torch.Tensor:
        """(N,) mask: the point is in front of the camera, within range, and inside the rectangular FOV."""
        x, y, z = p_cam.unbind(-1)
        dist = torch.linalg.vector_norm(p_cam, dim=-1)
        return ((z > 0) & (x.abs() <= self._tan_h * z) & (y.abs() <= self._tan_v * z)
                & (dist >= self.config.min_range) & (dist <= self.config.max_range))

    @staticmethod
    def line_of_sight_rate(p_world: torch.Tensor, v_world: torch.Tensor, cam_pos: torch.Tensor,
                           cam_lin_vel: torch.Tensor, cam_ang_vel: torch.Tensor) -> torch.Tensor:
        """(N,) angular speed (rad/s) of the shuttle's line of sight as seen in the (rotating) camera frame.

        This is the quantity that blurs the image: with r = p - c, the apparent relative velocity in the camera
        frame is u = v - v_c - w x r (all in the map frame), and the bearing rate is |r x u| / |r|^2.
        For a static shuttle and a camera only rotating, it is the camera angular speed perpendicular to r.
        """
        r = p_world - cam_pos
        u = v_world - cam_lin_vel - torch.linalg.cross(cam_ang_vel, r)
        r2 = (r * r).sum(-1).clamp_min(1e-9)
        return torch.linalg.vector_norm(torch.linalg.cross(r, u), dim=-1) / r2

    @staticmethod
    def angular_velocity_in_camera(base_quat: torch.Tensor, base_ang_vel_world: torch.Tensor,
                                   cam_quat: torch.Tensor) -> torch.Tensor:
        """Rigid mount: the camera spins with the base; express the map-frame angular velocity in the camera frame."""
        del base_quat  # same rotation rate; kept in the signature to make the rigid-mount assumption explicit
        return (quat_to_matrix(cam_quat).transpose(-1, -2) @ base_ang_vel_world.unsqueeze(-1)).squeeze(-1)
