"""Where on the court a target lies: the grid of Fig. 3A, the court regions a/b/c of Fig. 4B, the directions of
Fig. 3B.

Regions (the paper names a, b, c without defining them; it says c is "where the shuttlecock was more likely to exit
the robot's FOV", and that the hard targets are those "directly behind" or "overhead"). Ours, from the camera model
the simulation uses and the robot's starting pose (court centre, facing the net):

    a  the interception point is inside the camera's FOV from the starting pose: a robot that only turns its racket
       sees the shuttle until the swing
    b  in front of the camera but outside its FOV (above or beside it): seen until the swing only if the robot
       pitches, turns or steps back
    c  behind the camera (court x at or behind the camera's): the shuttle passes over the robot, which has to pitch
       straight up to keep it in view
"""

from __future__ import annotations

import numpy as np
import torch

from legged_badminton.errors import ConfigError
from legged_badminton.perception.camera import CameraModel

REGIONS = ("a", "b", "c")
DIRECTIONS = ("lateral", "longitudinal", "diagonal")


def grid_cells(x_range: tuple[float, float], y_range: tuple[float, float], cell: float) -> np.ndarray:
    """(M, 2) centres of a ``cell``-spaced grid covering [x0, x1] x [y0, y1] (both ends included), row-major in y."""
    if not cell > 0:
        raise ConfigError(f"--cell: expected > 0 m, got {cell}")
    axes = []
    for name, (lo, hi) in (("grid_x", x_range), ("grid_y", y_range)):
        if not lo <= hi:
            raise ConfigError(f"--{name}: expected low <= high, got {lo}:{hi}")
        n = int(np.floor((hi - lo) / cell + 1e-6)) + 1
        axes.append(lo + cell * np.arange(n))
    xx, yy = np.meshgrid(axes[0], axes[1], indexing="xy")
    return np.stack([xx.reshape(-1), yy.reshape(-1)], axis=-1)


def court_regions(points: np.ndarray, cam_pos: np.ndarray, cam_quat: np.ndarray, camera: CameraModel) -> np.ndarray:
    """(M,) region labels 'a'/'b'/'c' of interception points (M, 3) (court frame) seen from a camera at ``cam_pos``
    (3,) with optical-frame orientation ``cam_quat`` (4,, xyzw) in the court frame (see the module docstring)."""
    p = torch.as_tensor(np.asarray(points, dtype=np.float64))
    pos = torch.as_tensor(np.asarray(cam_pos, dtype=np.float64)).expand_as(p)
    quat = torch.as_tensor(np.asarray(cam_quat, dtype=np.float64)).expand(p.shape[0], 4)
    visible = camera.in_fov(camera.to_camera(p, pos, quat)).numpy()
    behind = np.asarray(points)[:, 0] <= float(np.asarray(cam_pos)[0])
    return np.where(visible, "a", np.where(behind, "c", "b"))


def direction_of(cells: np.ndarray, tol: float = 1e-6) -> list[tuple[str, ...]]:
    """Per cell, the Fig. 3B directions it lies on from the court centre: lateral (x = 0), longitudinal (y = 0),
    diagonal (|x| = |y|); the centre lies on all three, other cells on none."""
    out = []
    for x, y in np.asarray(cells):
        d = []
        if abs(x) <= tol:
            d.append("lateral")
        if abs(y) <= tol:
            d.append("longitudinal")
        if abs(abs(x) - abs(y)) <= tol:
            d.append("diagonal")
        out.append(tuple(d))
    return out
