"""Synthetic rectified stereo frames for testing and benchmarking the deployment pipeline.

An orange shuttle (sphere-like disc, BGR close to (20, 30, 250), inside the paper's HSV band) is drawn at the
projection of a known camera-frame position over a cluttered background of random shapes in colours outside the
band, including near-miss distractors (orange of hue ~15, dark red with V < 160). Per-frame Gaussian pixel noise
is added. Nothing here is used in training.
"""

from __future__ import annotations

import cv2
import numpy as np

from legged_badminton.perception.detector import StereoRig

SHUTTLE_BGR = (20, 30, 250)
SHUTTLE_RADIUS = 0.033  # m, about the skirt radius of a feather shuttle


def cluttered_background(rig: StereoRig, rng: np.random.Generator, n_shapes: int = 60) -> np.ndarray:
    img = np.full((rig.height, rig.width, 3), 90, np.uint8)
    img[:] = rng.integers(60, 140, size=3, dtype=np.uint8)
    for _ in range(n_shapes):
        kind = rng.integers(3)
        # Colours: random but rejected if they fall into the shuttle's HSV band; plus explicit distractors.
        colour = tuple(int(c) for c in rng.integers(0, 256, 3))
        if rng.random() < 0.15:
            colour = (30, 140, 250)  # orange, hue ~14 (outside the band)
        elif rng.random() < 0.15:
            colour = (10, 10, 140)  # dark red, V = 140 (outside the band)
        hsv = cv2.cvtColor(np.uint8([[colour]]), cv2.COLOR_BGR2HSV)[0, 0]
        if (hsv[0] < 5 or hsv[0] > 176) and hsv[1] > 60 and hsv[2] > 160:
            colour = (colour[1], colour[2], colour[0])  # rotate channels: moves the hue out of the red band
        c = (int(rng.integers(rig.width)), int(rng.integers(rig.height)))
        if kind == 0:
            cv2.circle(img, c, int(rng.integers(5, 40)), colour, -1)
        elif kind == 1:
            c2 = (c[0] + int(rng.integers(-80, 80)), c[1] + int(rng.integers(-60, 60)))
            cv2.rectangle(img, c, c2, colour, -1)
        else:
            c2 = (int(rng.integers(rig.width)), int(rng.integers(rig.height)))
            cv2.line(img, c, c2, colour, int(rng.integers(1, 6)))
    return img


def render_stereo_pair(rig: StereoRig, p_cam: np.ndarray | None, background_left: np.ndarray,
                       background_right: np.ndarray, rng: np.random.Generator,
                       pixel_noise_std: float = 4.0) -> tuple[np.ndarray, np.ndarray]:
    """Left/right BGR frames with the shuttle at camera-frame ``p_cam`` (None or behind the camera: not drawn)."""
    out = []
    uv = rig.project(p_cam) if p_cam is not None and p_cam[2] > 0.1 else None
    for side, bg in enumerate((background_left, background_right)):
        img = bg.copy()
        if uv is not None:
            u, v = uv[side]
            r = max(1.5, rig.fx * SHUTTLE_RADIUS / p_cam[2])
            # Sub-pixel drawing (shift=4 bits) so the centroid moves continuously with the true projection.
            cv2.circle(img, (int(round(u * 16)), int(round(v * 16))), int(round(r * 16)), SHUTTLE_BGR, -1,
                       lineType=cv2.LINE_AA, shift=4)
        noise = rng.standard_normal(img.shape, dtype=np.float32) * np.float32(pixel_noise_std)
        out.append(np.clip(img.astype(np.float32) + noise, 0, 255).astype(np.uint8))
    return out[0], out[1]
