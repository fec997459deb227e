"""Shuttlecock detection in a rectified stereo pair: HSV colour filter, blob centroid, triangulation.

HSV thresholds follow the paper's table in OpenCV convention (H in [0, 180), S and V in [0, 255]):
hue < 5 or hue > 176, saturation > 60, value > 160. Images are BGR uint8 (OpenCV's default).

Triangulation returns the point in the left camera's optical frame (x right, y down, z forward), the camera frame
of :mod:`legged_badminton.perception.camera`.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from legged_badminton.perception.errors import ImageError, PerceptionConfigError


@dataclass(frozen=True)
class HSVThresholds:
    hue_below: int = 5  # accept H < hue_below ...
    hue_above: int = 176  # ... or H > hue_above
    sat_above: int = 60
    val_above: int = 160
    min_area: int = 3  # px; smaller blobs are noise
    max_area: int = 20000  # px; larger blobs are not a shuttle at > min_range
    max_candidates: int = 3  # largest blobs per image considered for stereo matching


@dataclass(frozen=True)
class StereoRig:
    """Rectified stereo intrinsics (pixels) and baseline (m). Defaults: 640x360, 80 deg horizontal FOV, ZED X
    baseline 0.12 m."""

    width: int = 640
    height: int = 360
    fx: float = 381.4
    fy: float = 381.4
    cx: float = 319.5
    cy: float = 179.5
    baseline: float = 0.12
    epipolar_tol: float = 3.0  # px; rectified rows must agree within this

    def validate(self) -> None:
        if not (self.width > 0 and self.height > 0 and self.fx > 0 and self.fy > 0 and self.baseline > 0):
            raise PerceptionConfigError(f"StereoRig: width, height, fx, fy, baseline must be > 0, got {self}")

    def project(self, p_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (..., 2) of camera-frame points in the left and right images."""
        p = np.asarray(p_cam, dtype=float)
        z = p[..., 2]
        u_l = self.fx * p[..., 0] / z + self.cx
        v = self.fy * p[..., 1] / z + self.cy
        u_r = self.fx * (p[..., 0] - self.baseline) / z + self.cx
        return np.stack([u_l, v], -1), np.stack([u_r, v], -1)

    def triangulate(self, uv_left: np.ndarray, uv_right: np.ndarray) -> np.ndarray | None:
        """Camera-frame point from matched pixel centroids, or None if the disparity is not positive."""
        disparity = float(uv_left[0] - uv_right[0])
        if disparity <= 1e-3:
            return None
        z = self.fx * self.baseline / disparity
        v = 0.5 * (uv_left[1] + uv_right[1])
        return np.array([(uv_left[0] - self.cx) * z / self.fx, (v - self.cy) * z / self.fy, z])


def check_image(img, name: str, shape: tuple[int, int] | None = None) -> None:
    """Raise :class:`ImageError` unless ``img`` is a non-empty HxWx3 uint8 array (of ``shape`` = (H, W) if given)."""
    if not isinstance(img, np.ndarray):
        raise ImageError(f"{name}: expected a numpy array (BGR uint8, HxWx3), got {type(img).__name__}")
    if img.size == 0 or img.ndim != 3 or img.shape[2] != 3:
        raise ImageError(f"{name}: expected shape (H, W, 3), got {img.shape}")
    if img.dtype != np.uint8:
        raise ImageError(f"{name}: expected dtype uint8, got {img.dtype}")
    if shape is not None and img.shape[:2] != tuple(shape):
        raise ImageError(f"{name}: expected {shape[0]}x{shape[1]} (calibrated size), got {img.shape[0]}x{img.shape[1]}")


class HSVShuttleDetector:
    """Colour blob detector for one image."""

    def __init__(self, thresholds: HSVThresholds | None = None):
        t = self.thresholds = thresholds or HSVThresholds()
        # Two inRange bands realise the hue wrap-around (H < 5 or H > 176); bounds are inclusive in OpenCV.
        self._lo1 = np.array([0, t.sat_above + 1, t.val_above + 1], np.uint8)
        self._hi1 = np.array([t.hue_below - 1, 255, 255], np.uint8)
        self._lo2 = np.array([t.hue_above + 1, t.sat_above + 1, t.val_above + 1], np.uint8)
        self._hi2 = np.array([179, 255, 255], np.uint8)

    def mask(self, bgr: np.ndarray) -> np.ndarray:
        hsv = cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV)
        return cv2.bitwise_or(cv2.inRange(hsv, self._lo1, self._hi1), cv2.inRange(hsv, self._lo2, self._hi2))

    def blobs(self, bgr: np.ndarray) -> np.ndarray:
        """Candidate blobs (K, 3) = (u, v, area), largest first, at most ``max_candidates``.

        Blobs are the external contours of the HSV mask (about 5x faster than connected-component labelling of
        the full frame on one core); a blob's area is its mask pixel count inside its bounding box. The centroid is
        refined to sub-pixel accuracy with a "redness" weight (R - max(G, B)) over the box grown by 2 px, so
        partially covered edge pixels (below the HSV thresholds) count by coverage: at 6 m the stereo disparity is
        only ~7 px at 640 px width, so a tenth of a pixel matters.
        """
        th = self.thresholds
        mask = self.mask(bgr)
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        # Single-pixel specks (one contour point) are the bulk of the contours on a noisy cluttered frame; dropping
        # them by length is much cheaper than measuring each (they are below min_area anyway unless min_area <= 1).
        if th.min_area > 1:
            contours = [c for c in contours if len(c) > 1]
        if not contours:
            return np.zeros((0, 3))
        rects = np.array([cv2.boundingRect(c) for c in contours]).reshape(-1, 4)
        order = np.argsort(-(rects[:, 2] * rects[:, 3]))[: 2 * th.max_candidates]
        h, w = bgr.shape[:2]
        out = []
        for i in order:  # a handful of candidates, each on a tiny ROI
            x, y, bw, bh = rects[i]
            area = cv2.countNonZero(mask[y:y + bh, x:x + bw])
            if not th.min_area <= area <= th.max_area:
                continue
            x0, y0, x1, y1 = max(x - 2, 0), max(y - 2, 0), min(x + bw + 2, w), min(y + bh + 2, h)
            roi = bgr[y0:y1, x0:x1].astype(np.int16)
            wt = np.clip(roi[..., 2] - np.maximum(roi[..., 0], roi[..., 1]) - 30, 0, None).astype(np.float64)
            s = wt.sum()
            if s <= 0:
                continue
            out.append(((wt.sum(0) * np.arange(x0, x1)).sum() / s, (wt.sum(1) * np.arange(y0, y1)).sum() / s, area))
        if not out:
            return np.zeros((0, 3))
        out = np.array(out)
        return out[np.argsort(-out[:, 2])][: th.max_candidates]


@dataclass
class StereoDetection:
    p_cam: np.ndarray | None  # (3,) in the left optical frame, None if not found
    uv_left: np.ndarray | None
    uv_right: np.ndarray | None
    reason: str  # "ok", "no blob in left/right image", "no stereo match"


class StereoShuttleDetector:
    """HSV blobs in both rectified images, epipolar + size matched, triangulated."""

    def __init__(self, rig: StereoRig | None = None, thresholds: HSVThresholds | None = None):
        self.rig = rig or StereoRig()
        self.rig.validate()
        self.detector = HSVShuttleDetector(thresholds)

    def detect(self, left: np.ndarray, right: np.ndarray, hint: tuple[float, float, float] | None = None,
               roi_half: int = 48) -> StereoDetection:
        """Detect and triangulate the shuttle.

        ``hint`` = predicted (u_left, v, u_right) pixel position (e.g. from the tracking filter): the search runs
        first in (2 roi_half)^2 windows around it (a fraction of the full-frame cost) and falls back to the full
        frames if that finds no complete, matched blob.
        """
        shape = (self.rig.height, self.rig.width)
        check_image(left, "left image", shape)
        check_image(right, "right image", shape)
        if hint is not None and all(np.isfinite(hint)):
            res = self._detect_windows(left, right, hint, roi_half)
            if res is not None:
                return res
        return self._match(self.detector.blobs(left), self.detector.blobs(right))

    def _window(self, img: np.ndarray, u: float, v: float, half: int):
        h, w = img.shape[:2]
        x0, y0 = int(max(0, min(w, u - half))), int(max(0, min(h, v - half)))
        x1, y1 = int(max(0, min(w, u + half))), int(max(0, min(h, v + half)))
        if x1 - x0 < 4 or y1 - y0 < 4:
            return None
        return img[y0:y1, x0:x1], x0, y0

    def _detect_windows(self, left, right, hint, half) -> StereoDetection | None:
        wl, wr = self._window(left, hint[0], hint[1], half), self._window(right, hint[2], hint[1], half)
        if wl is None or wr is None:
            return None
        found = []
        for (img, x0, y0) in (wl, wr):
            b = self.detector.blobs(np.ascontiguousarray(img))
            # A blob near the window border may be cut: let the full-frame search handle it.
            if len(b) == 0 or np.any((b[:1, 0] < 3) | (b[:1, 1] < 3) | (b[:1, 0] > img.shape[1] - 4)
                                     | (b[:1, 1] > img.shape[0] - 4)):
                return None
            b = b.copy()
            b[:, 0] += x0
            b[:, 1] += y0
            found.append(b)
        res = self._match(found[0], found[1])
        return res if res.p_cam is not None else None

    def _match(self, bl: np.ndarray, br: np.ndarray) -> StereoDetection:
        if len(bl) == 0 or len(br) == 0:
            side = "left" if len(bl) == 0 else "right"
            return StereoDetection(None, None, None, f"no blob in {side} image")
        # Pair cost: row mismatch (must be within the epipolar tolerance), positive disparity, similar area.
        dv = np.abs(bl[:, None, 1] - br[None, :, 1])
        disp = bl[:, None, 0] - br[None, :, 0]
        ratio = np.abs(np.log(bl[:, None, 2] / br[None, :, 2]))
        ok = (dv <= self.rig.epipolar_tol) & (disp > 0)
        if not ok.any():
            return StereoDetection(None, None, None, "no stereo match")
        cost = np.where(ok, dv + 2.0 * ratio, np.inf)
        i, j = np.unravel_index(np.argmin(cost), cost.shape)
        p = self.rig.triangulate(bl[i, :2], br[j, :2])
        if p is None:
            return StereoDetection(None, None, None, "no stereo match")
        return StereoDetection(p, bl[i, :2], br[j, :2], "ok")
