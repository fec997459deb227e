"""The recording's layout: the 3-D scene beside one time-series plot per series group."""

from __future__ import annotations

import numpy as np
import rerun.blueprint as rrb

from legged_badminton.viewer.newton_rerun import TIMELINE


def playback_blueprint(series: dict[str, str], eye: tuple[np.ndarray, np.ndarray] | None = None) -> rrb.Blueprint:
    """``series``: group -> plot title (entities ``series/<group>/...``); ``eye``: (camera position, look-at) of the
    3-D view, or None for rerun's default."""
    eye_controls = None
    if eye is not None:
        eye_controls = rrb.EyeControls3D(position=[float(x) for x in eye[0]], look_target=[float(x) for x in eye[1]],
                                         eye_up=[0.0, 0.0, 1.0])
    scene = rrb.Spatial3DView(origin="/", contents=["+ /**", "- /series/**"], name="scene",
                              eye_controls=eye_controls)
    plots = [rrb.TimeSeriesView(origin=f"/series/{group}", name=title) for group, title in series.items()]
    layout = rrb.Horizontal(scene, rrb.Vertical(*plots), column_shares=[3, 2]) if plots else scene
    return rrb.Blueprint(layout, rrb.TimePanel(timeline=TIMELINE), collapse_panels=False)
