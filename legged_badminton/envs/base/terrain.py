"""The uneven floor: a square heightfield of smooth random bumps, shared by every world, and its height lookup."""

from __future__ import annotations

import numpy as np
import torch


def make_terrain_heights(cfg, size: float, rng: np.random.Generator) -> np.ndarray:
    """Smooth random bumps with exactly ``max_height_diff`` between the lowest and the highest point."""
    n = int(round(size / cfg.resolution)) + 1
    h = rng.standard_normal((n, n))
    # separable Gaussian blur (wavelength in grid cells) gives bumps a foot can step on, not single-cell spikes
    sigma = max(cfg.bump_wavelength / cfg.resolution / 2.0, 0.5)
    k = np.arange(-int(3 * sigma), int(3 * sigma) + 1)
    ker = np.exp(-0.5 * (k / sigma) ** 2)
    ker /= ker.sum()
    h = np.apply_along_axis(lambda r: np.convolve(r, ker, mode="same"), 0, h)
    h = np.apply_along_axis(lambda r: np.convolve(r, ker, mode="same"), 1, h)
    span = h.max() - h.min()
    h = (h - h.min()) / span * cfg.max_height_diff if span > 0 and cfg.max_height_diff > 0 else np.zeros_like(h)
    return h.astype(np.float32)


def bilinear_height(heights: torch.Tensor, half_size: float, resolution: float, xy: torch.Tensor) -> torch.Tensor:
    """Bilinear height of the (n, n) grid ``heights`` centred on the origin at world (x, y) (rows along y, columns
    along x, as MuJoCo's hfield); points outside take the edge's height."""
    n = heights.shape[0]
    # nan_to_num: a diverged world's NaN position must not become an out-of-range index
    u = torch.nan_to_num((xy[..., 0] + half_size) / resolution).clamp(0, n - 1.001)
    v = torch.nan_to_num((xy[..., 1] + half_size) / resolution).clamp(0, n - 1.001)
    c0, r0 = u.floor().long(), v.floor().long()
    fu, fv = u - c0, v - r0
    h00, h01 = heights[r0, c0], heights[r0, c0 + 1]
    h10, h11 = heights[r0 + 1, c0], heights[r0 + 1, c0 + 1]
    return (h00 * (1 - fu) + h01 * fu) * (1 - fv) + (h10 * (1 - fu) + h11 * fu) * fv
