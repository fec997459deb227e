"""Small batched rigid-body helpers shared by the perception modules.

Quaternion convention: **xyzw** (scalar last), as in Warp/Newton. A pose ``(pos, quat)`` maps a point from the
child frame into the parent frame: ``p_parent = R(quat) @ p_child + pos``.
All functions broadcast over leading batch dimensions and keep the caller's device and dtype.
"""

from __future__ import annotations

import torch

from legged_badminton.utils.math import quat_mul  # noqa: F401  (one quaternion product for the package)

from legged_badminton.perception.errors import PoseError

# A quaternion whose norm is further than this from 1 is rejected rather than silently normalised: it usually means
# a wrong field order or a corrupted message, not rounding.
QUAT_NORM_TOL = 1e-2


def quat_valid(quat: torch.Tensor, tol: float = QUAT_NORM_TOL) -> torch.Tensor:
    """Per-row mask: the quaternion (..., 4) is finite and of unit norm within ``tol``."""
    finite = torch.isfinite(quat).all(dim=-1)
    norm = torch.linalg.vector_norm(torch.nan_to_num(quat), dim=-1)
    return finite & ((norm - 1.0).abs() <= tol)


def pose_valid(pos: torch.Tensor, quat: torch.Tensor, tol: float = QUAT_NORM_TOL) -> torch.Tensor:
    """Per-row mask: position finite and quaternion a rotation."""
    return torch.isfinite(pos).all(dim=-1) & quat_valid(quat, tol)


def check_pose(pos: torch.Tensor, quat: torch.Tensor, name: str = "pose") -> None:
    """Raise :class:`PoseError` unless every row of (pos, quat) is a valid pose."""
    if pos.shape[-1] != 3 or quat.shape[-1] != 4 or pos.shape[:-1] != quat.shape[:-1]:
        raise PoseError(f"{name}: expected position (...,3) and quaternion xyzw (...,4), got {tuple(pos.shape)} "
                        f"and {tuple(quat.shape)}")
    ok = pose_valid(pos, quat)
    if not bool(ok.all()):
        raise PoseError(f"{name}: {int((~ok).sum())} row(s) are not a rigid pose (non-finite or |q| not 1 within "
                        f"{QUAT_NORM_TOL}); quaternion convention is xyzw")


def quat_to_matrix(quat: torch.Tensor) -> torch.Tensor:
    """Rotation matrices (..., 3, 3) from xyzw quaternions (..., 4). The quaternion is normalised first."""
    q = quat / torch.linalg.vector_norm(quat, dim=-1, keepdim=True).clamp_min(1e-12)
    x, y, z, w = q.unbind(-1)
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    row0 = torch.stack([1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy)], dim=-1)
    row1 = torch.stack([2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx)], dim=-1)
    row2 = torch.stack([2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy)], dim=-1)
    return torch.stack([row0, row1, row2], dim=-2)


def matrix_to_quat(rot: torch.Tensor) -> torch.Tensor:
    """xyzw quaternions (..., 4) from rotation matrices (..., 3, 3) (Shepperd's method, branch-free via argmax)."""
    m = rot
    tr = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    # Four candidate (unnormalised) quaternions; pick the numerically best one per row.
    cands = torch.stack([
        torch.stack([m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1],
                     1 + tr], -1),
        torch.stack([1 + m[..., 0, 0] - m[..., 1, 1] - m[..., 2, 2], m[..., 0, 1] + m[..., 1, 0],
                     m[..., 0, 2] + m[..., 2, 0], m[..., 2, 1] - m[..., 1, 2]], -1),
        torch.stack([m[..., 0, 1] + m[..., 1, 0], 1 - m[..., 0, 0] + m[..., 1, 1] - m[..., 2, 2],
                     m[..., 1, 2] + m[..., 2, 1], m[..., 0, 2] - m[..., 2, 0]], -1),
        torch.stack([m[..., 0, 2] + m[..., 2, 0], m[..., 1, 2] + m[..., 2, 1],
                     1 - m[..., 0, 0] - m[..., 1, 1] + m[..., 2, 2], m[..., 1, 0] - m[..., 0, 1]], -1),
    ], dim=-2)
    diag = torch.stack([tr, m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]], dim=-1)
    best = diag.argmax(dim=-1)
    q = torch.gather(cands, -2, best[..., None, None].expand(*best.shape, 1, 4)).squeeze(-2)
    q = q / torch.linalg.vector_norm(q, dim=-1, keepdim=True)
    return torch.where(q[..., 3:4] < 0, -q, q)


def quat_from_axis_angle(axis: torch.Tensor, angle: torch.Tensor) -> torch.Tensor:
    """xyzw quaternion for a rotation of ``angle`` (rad) about ``axis`` (normalised here)."""
    axis = axis / torch.linalg.vector_norm(axis, dim=-1, keepdim=True).clamp_min(1e-12)
    half = 0.5 * angle
    return torch.cat([axis * torch.sin(half)[..., None], torch.cos(half)[..., None]], dim=-1)


def transform_points(pos: torch.Tensor, quat: torch.Tensor, pts: torch.Tensor) -> torch.Tensor:
    """Child-frame points (..., 3) into the parent frame of the pose (pos, quat)."""
    return (quat_to_matrix(quat) @ pts.unsqueeze(-1)).squeeze(-1) + pos


def inverse_transform_points(pos: torch.Tensor, quat: torch.Tensor, pts: torch.Tensor) -> torch.Tensor:
    """Parent-frame points (..., 3) into the child frame of the pose (pos, quat)."""
    rot_t = quat_to_matrix(quat).transpose(-1, -2)
    return (rot_t @ (pts - pos).unsqueeze(-1)).squeeze(-1)


def inv3x3(m: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Batched inverse and determinant of 3x3 matrices via the adjugate.

    Used instead of ``torch.linalg.inv`` because it never synchronises with the host (no error check), so it can be
    captured in a CUDA graph, and it is faster for tiny matrices.
    """
    a, b, c = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    d, e, f = m[..., 1, 0], m[..., 1, 1], m[..., 1, 2]
    g, h, i = m[..., 2, 0], m[..., 2, 1], m[..., 2, 2]
    co00, co01, co02 = e * i - f * h, f * g - d * i, d * h - e * g
    det = a * co00 + b * co01 + c * co02
    adj = torch.stack([
        torch.stack([co00, c * h - b * i, b * f - c * e], -1),
        torch.stack([co01, a * i - c * g, c * d - a * f], -1),
        torch.stack([co02, b * g - a * h, a * e - b * d], -1),
    ], dim=-2)
    safe = torch.where(det.abs() > 0, det, torch.ones_like(det))
    return adj / safe[..., None, None], det
