"""Small geometry builders for debug visuals (numpy, float64): subdivided segments to drape over a floor, a vertical
grid (a net), a floor rectangle."""

from __future__ import annotations

import numpy as np


def subdivide(segments, step: float) -> np.ndarray:
    """Segments (S, 2, D) cut into pieces no longer than ``step`` (so that they can follow an uneven floor)."""
    seg = np.asarray(segments, dtype=np.float64)
    out = []
    for a, b in seg:
        n = max(int(np.ceil(np.linalg.norm(b - a) / step)), 1)
        s = np.linspace(0.0, 1.0, n + 1)[:, None]
        pts = a + (b - a) * s
        out.append(np.stack([pts[:-1], pts[1:]], axis=1))
    return np.concatenate(out, axis=0)


def vertical_grid(p0, p1, z_low: float, z_high: float, spacing: float) -> np.ndarray:
    """Segments (S, 2, 3) of a vertical rectangle over the floor line p0 -> p1 (xy) from ``z_low`` to ``z_high``:
    its border, horizontal lines every ``spacing`` and vertical lines every ``spacing`` along the line."""
    p0, p1 = np.asarray(p0, dtype=np.float64), np.asarray(p1, dtype=np.float64)
    length = float(np.linalg.norm(p1 - p0))
    segs = []
    for z in np.linspace(z_low, z_high, max(int(round((z_high - z_low) / spacing)), 1) + 1):
        segs.append([[*p0, z], [*p1, z]])
    for s in np.linspace(0.0, 1.0, max(int(round(length / spacing)), 1) + 1):
        q = p0 + (p1 - p0) * s
        segs.append([[*q, z_low], [*q, z_high]])
    return np.asarray(segs)


def floor_rectangle(x0: float, x1: float, y0: float, y1: float, z: float) -> tuple[np.ndarray, np.ndarray]:
    """A horizontal rectangle at height ``z``: vertices (4, 3) and two triangles (2, 3), facing up."""
    v = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]])
    return v, np.array([[0, 1, 2], [0, 2, 3]])
