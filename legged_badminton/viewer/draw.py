"""The drawing primitives that command terms declare their debug visuals with.

A command term draws itself in ``debug_vis(vis, env_ids)`` (``envs/base/commands.py``) by calling the primitives of
the :class:`DebugDraw` it is given; it never touches rerun. Conventions, the same for every primitive:

* values are tensors (or arrays) with one row per recorded env: row ``k`` belongs to env ``env_ids[k]``;
* positions are in the world frame (an env's court frame is its env origin with the world's axes);
* ``mask`` (K,) bool hides rows (an entity hidden this frame is cleared, so nothing stale stays on screen);
* ``static=True`` draws the entity once (court lines, the net): later calls are free;
* each entity is ``env_<i>/<term>/<name>``; a time series is ``series/<group>/env_<i>`` (one plot per group).
"""

from __future__ import annotations

import math

import numpy as np
import rerun as rr
import torch

Color = tuple[int, ...]


def as_numpy(x) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        return x.detach().to("cpu", torch.float64 if x.is_floating_point() else x.dtype).numpy()
    return np.asarray(x)


class DebugDraw:
    """Primitives for the recorded envs ``env_ids``; :meth:`scoped` gives the view a term draws with."""

    def __init__(self, env_ids: list[int], prefix: str = "", _state: dict | None = None):
        self.env_ids = list(env_ids)
        self.prefix = prefix
        # shared by every scoped view: entities drawn statically, entities now visible, histories, series groups
        self._state = _state if _state is not None else {"static": set(), "shown": set(), "history": {},
                                                         "series": {}}

    def scoped(self, prefix: str) -> "DebugDraw":
        """The same recording, with entity names under ``prefix`` (a term's name)."""
        return DebugDraw(self.env_ids, f"{self.prefix}/{prefix}" if self.prefix else prefix, self._state)

    @property
    def series_groups(self) -> dict[str, str]:
        """Time-series plots declared so far (top-level group -> title), in first-declared order."""
        return dict(self._state["series"])

    # ---------------------------------------------------------------------------------------------- helpers
    def path(self, k: int, name: str) -> str:
        base = f"env_{self.env_ids[k]}"
        return f"{base}/{self.prefix}/{name}" if self.prefix else f"{base}/{name}"

    def _rows(self, mask) -> list[bool]:
        if mask is None:
            return [True] * len(self.env_ids)
        return [bool(m) for m in as_numpy(mask).reshape(-1)]

    def _skip_static(self, path: str, static: bool) -> bool:
        if not static:
            return False
        if path in self._state["static"]:
            return True
        self._state["static"].add(path)
        return False

    def _log(self, path: str, archetype, static: bool = False) -> None:
        rr.log(path, archetype, static=static)
        self._state["shown"].add(path)

    def _hide(self, path: str) -> None:
        if path in self._state["shown"]:
            rr.log(path, rr.Clear(recursive=False))
            self._state["shown"].discard(path)

    # ---------------------------------------------------------------------------------------------- 3-D
    def points(self, name: str, positions, *, radius: float = 0.03, color: Color = (255, 255, 255), mask=None,
               static: bool = False) -> None:
        """One point per env row: ``positions`` (K, 3); or a cloud per row: (K, M, 3)."""
        pos = as_numpy(positions)
        for k, show in enumerate(self._rows(mask)):
            p = self.path(k, name)
            if self._skip_static(p, static):
                continue
            if not show or not np.isfinite(pos[k]).all():
                self._hide(p)
                continue
            self._log(p, rr.Points3D(pos[k].reshape(-1, 3), radii=radius, colors=[color]), static)

    def arrows(self, name: str, origins, vectors, *, color: Color = (255, 255, 255), radius: float = 0.01,
               mask=None) -> None:
        """One arrow per env row from ``origins`` (K, 3) along ``vectors`` (K, 3) [m]."""
        o, v = as_numpy(origins), as_numpy(vectors)
        for k, show in enumerate(self._rows(mask)):
            p = self.path(k, name)
            if not show or not (np.isfinite(o[k]).all() and np.isfinite(v[k]).all()):
                self._hide(p)
                continue
            self._log(p, rr.Arrows3D(origins=o[k][None], vectors=v[k][None], radii=radius, colors=[color]))

    def polyline(self, name: str, points, *, valid=None, color: Color = (255, 255, 255), width: float = 0.01,
                 mask=None) -> None:
        """A path per env row: ``points`` (K, M, 3); ``valid`` (K, M) keeps the points drawn (at least two)."""
        pts = as_numpy(points)
        ok = np.ones(pts.shape[:2], dtype=bool) if valid is None else as_numpy(valid).astype(bool)
        ok &= np.isfinite(pts).all(-1)
        for k, show in enumerate(self._rows(mask)):
            p = self.path(k, name)
            if not show or ok[k].sum() < 2:
                self._hide(p)
                continue
            self._log(p, rr.LineStrips3D([pts[k][ok[k]]], radii=width, colors=[color]))

    def segments(self, name: str, segments, *, color: Color = (255, 255, 255), width: float = 0.01,
                 static: bool = False) -> None:
        """Line segments per env row: ``segments`` (K, S, 2, 3)."""
        seg = as_numpy(segments)
        for k in range(len(self.env_ids)):
            p = self.path(k, name)
            if self._skip_static(p, static):
                continue
            self._log(p, rr.LineStrips3D(list(seg[k]), radii=width, colors=[color]), static)

    def mesh(self, name: str, vertices, triangles, *, color: Color = (255, 255, 255, 255),
             static: bool = False) -> None:
        """A triangle mesh per env row: ``vertices`` (K, V, 3), ``triangles`` (T, 3) shared by the rows."""
        ver, tri = as_numpy(vertices).astype(np.float32), as_numpy(triangles).astype(np.uint32)
        for k in range(len(self.env_ids)):
            p = self.path(k, name)
            if self._skip_static(p, static):
                continue
            self._log(p, rr.Mesh3D(vertex_positions=ver[k], triangle_indices=tri, albedo_factor=color), static)

    def history(self, name: str, positions, *, add, key, radius: float = 0.02, color: Color = (255, 255, 255),
                max_points: int = 400) -> None:
        """Points that accumulate per env: ``positions`` (K, 3) join the history where ``add`` (K,); a row's history
        starts afresh when its ``key`` (K,) changes (e.g. the launch time of a new shuttle)."""
        pos, keys = as_numpy(positions), as_numpy(key).reshape(-1)
        for k, add_k in enumerate(self._rows(add)):
            p = self.path(k, name)
            last_key, hist = self._state["history"].get(p, (None, []))
            if last_key != keys[k]:
                hist = []
            if add_k and np.isfinite(pos[k]).all():
                hist = (hist + [pos[k].copy()])[-max_points:]
            self._state["history"][p] = (keys[k], hist)
            if hist:
                self._log(p, rr.Points3D(np.stack(hist), radii=radius, colors=[color]))
            else:
                self._hide(p)

    def camera(self, name: str, positions, quats, *, hfov_deg: float, vfov_deg: float, depth: float = 3.0,
               color: Color = (255, 255, 255), mask=None) -> None:
        """A camera frustum per env row: optical-frame pose ``positions`` (K, 3), ``quats`` (K, 4) xyzw (x right,
        y down, z forward) and the full field of view [deg]; drawn ``depth`` m deep."""
        pos, q = as_numpy(positions), as_numpy(quats)
        aspect = math.tan(math.radians(hfov_deg) / 2) / math.tan(math.radians(vfov_deg) / 2)  # square pixels
        for k, show in enumerate(self._rows(mask)):
            p = self.path(k, name)
            if not show:
                self._hide(p)
                continue
            self._log(p, rr.Transform3D(translation=pos[k], quaternion=rr.Quaternion(xyzw=q[k])))
            if not self._skip_static(p + "#pinhole", True):
                rr.log(p, rr.Pinhole(fov_y=math.radians(vfov_deg), aspect_ratio=aspect,
                                     camera_xyz=rr.ViewCoordinates.RDF, image_plane_distance=depth, color=color),
                       static=True)

    def frame(self, name: str, translations, *, static: bool = True) -> None:
        """A coordinate frame per env row (translation (K, 3), world axes); entities under it use its coordinates."""
        t = as_numpy(translations)
        for k in range(len(self.env_ids)):
            p = self.path(k, name)
            if self._skip_static(p, static):
                continue
            self._log(p, rr.Transform3D(translation=t[k]), static)

    # ---------------------------------------------------------------------------------------------- time series
    def scalar(self, group: str, values, *, mask=None, title: str | None = None) -> None:
        """One value per env row into the time series ``group`` (``series/<group>/env_<i>``). Series sharing the
        first component of their group share a plot (``reward_terms/torques`` is drawn in ``reward_terms``), whose
        title is the first one given."""
        v = as_numpy(values).reshape(-1)
        self._state["series"].setdefault(group.split("/")[0], title or group)
        leaf = group.rsplit("/", 1)[-1]
        for k, show in enumerate(self._rows(mask)):
            if not (show and np.isfinite(v[k])):
                continue
            path = f"series/{group}/env_{self.env_ids[k]}"
            if not self._skip_static(path, True):  # the legend names the series and the env
                rr.log(path, rr.SeriesLines(names=[f"{leaf} (env {self.env_ids[k]})"]), static=True)
            rr.log(path, rr.Scalars(float(v[k])))

    def scalars(self, group: str, values, names: list[str], *, mask=None, title: str | None = None) -> None:
        """Several series per env row in one plot: ``values`` (K, M), one series per name (one entity per env, so
        one log call per frame however many series)."""
        v = as_numpy(values).reshape(len(self.env_ids), -1)
        self._state["series"].setdefault(group.split("/")[0], title or group)
        for k, show in enumerate(self._rows(mask)):
            if not show:
                continue
            path = f"series/{group}/env_{self.env_ids[k]}"
            if not self._skip_static(path, True):
                rr.log(path, rr.SeriesLines(names=[f"{n} (env {self.env_ids[k]})" for n in names]), static=True)
            rr.log(path, rr.Scalars(v[k].astype(np.float64)))

    def constant(self, group: str, name: str, value: float, *, color: Color = (230, 40, 40)) -> None:
        """A reference line (e.g. a limit) in the time series ``group``."""
        path = f"series/{group}/{name}"
        if not self._skip_static(path, True):
            rr.log(path, rr.SeriesLines(colors=[color], names=[name], widths=2.0), static=True)
        rr.log(path, rr.Scalars(float(value)))
