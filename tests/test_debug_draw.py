"""The debug-draw primitives and the viewer's sinks, read back from the written .rrd (no env needed)."""

import numpy as np
import rerun as rr
import torch

from legged_badminton.viewer.draw import DebugDraw
from legged_badminton.viewer.newton_rerun import RerunSinkViewer
from rrd_reading import Recording


def _record(tmp_path, frames, names=("a.rrd",)):
    paths = [tmp_path / n for n in names]
    viewer = RerunSinkViewer("test", [rr.FileSink(str(p)) for p in paths])
    draw = DebugDraw([0, 2]).scoped("term")
    for i, frame in enumerate(frames):
        viewer.begin_frame(0.01 * i)
        frame(draw, i)
    viewer.close()
    return [Recording(p) for p in paths]


def test_primitives_are_per_env_masked_static_once_and_cleared(tmp_path):
    def frame(draw, i):
        draw.points("dot", torch.tensor([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]), mask=torch.tensor([True, i < 2]))
        draw.segments("lines", np.zeros((2, 3, 2, 3)), static=True)
        draw.arrows("arrow", torch.zeros(2, 3), torch.ones(2, 3), mask=[True, False])
        draw.history("hist", torch.full((2, 3), float(i)), add=[True, True], key=[0, i // 2])
        draw.scalar("err", torch.tensor([0.1 * i, float("nan")]), title="error")
        draw.scalars("terms", torch.tensor([[1.0, 2.0], [3.0, 4.0]]), ["x", "y"])
        draw.camera("cam", torch.zeros(2, 3), torch.tensor([[0.0, 0.0, 0.0, 1.0]] * 2), hfov_deg=80, vfov_deg=52)
        draw.constant("err", "limit", 0.5)

    (rec,) = _record(tmp_path, [frame] * 4)
    assert {"/env_0/term/dot", "/env_2/term/dot", "/env_0/term/lines", "/env_2/term/lines"} <= rec.entities
    # env 2's point: shown twice, then cleared once (not every frame)
    assert rec.temporal_rows["/env_2/term/dot"] == 3 and rec.has("/env_2/term/dot", "Clear")
    assert rec.temporal_rows["/env_0/term/dot"] == 4
    assert "/env_0/term/lines" in rec.static and "/env_0/term/lines" not in rec.temporal_rows  # drawn once
    assert "/env_2/term/arrow" not in rec.entities  # never shown, so never cleared either
    # a history grows while its key stays (env 0) and restarts when it changes (env 2: key 0, 0, 1, 1)
    assert [len(v) for v in rec.values("/env_0/term/hist", "Points3D:positions")] == [1, 2, 3, 4]
    assert [len(v) for v in rec.values("/env_2/term/hist", "Points3D:positions")] == [1, 2, 1, 2]
    # time series: one entity per env, NaN rows skipped, a multi-series entity, the reference line
    assert rec.temporal_rows["/series/err/env_0"] == 4 and "/series/err/env_2" not in rec.temporal_rows
    assert rec.values("/series/terms/env_2", "Scalars:scalars")[0] == [3.0, 4.0]
    assert rec.values("/series/err/limit", "Scalars:scalars")[0] == [0.5]
    # the frustum: a posed Pinhole with the FOV asked for
    (k,) = rec.values("/env_0/term/cam", "Pinhole:image_from_camera")[0]  # a row: one instance, column-major
    ((w, h),) = rec.values("/env_0/term/cam", "Pinhole:resolution")[0]
    fx, fy = k[0], k[4]
    assert np.isclose(np.degrees(2 * np.arctan(w / 2 / fx)), 80, atol=0.01)
    assert np.isclose(np.degrees(2 * np.arctan(h / 2 / fy)), 52, atol=0.01)
    assert rec.has("/env_0/term/cam", "Transform3D")


def test_both_sinks_receive_the_whole_recording(tmp_path):
    """A file and a second sink at once (rr.set_sinks; --live adds a viewer as the second one)."""

    def frame(draw, i):
        draw.points("dot", torch.zeros(2, 3))

    a, b = _record(tmp_path, [frame] * 3, names=("a.rrd", "b.rrd"))
    assert a.temporal_rows == b.temporal_rows and a.temporal_rows["/env_0/term/dot"] == 3
