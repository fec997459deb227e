"""Newton's rerun viewer (``newton.viewer.ViewerRerun``) writing to the sinks the caller chooses.

``ViewerRerun`` draws the model's own geometry (every shape of the visible worlds and the global terrain, instanced
and posed per frame by ``log_state``), but its constructor always opens an output of its own: it serves a web viewer
or spawns a native one, and the ``connect``/``serve`` it calls after ``rr.save`` replaces the file sink, so a
recording and a live viewer cannot both be had from it. This subclass keeps every drawing method of Newton's viewer
and only replaces the constructor: the recording goes to exactly the sinks given (a ``.rrd`` file, a live viewer, or
both at once through ``rr.set_sinks``).

Two more differences, both for playback: the history of every frame is kept (``keep_historical_data``: the timeline
can be scrubbed), and the frame time is a duration on the ``sim_time`` timeline (Newton logs a wall-clock timestamp).
"""

from __future__ import annotations

import inspect
from datetime import timedelta

import rerun as rr
from newton.viewer import ViewerRerun

# the base of ViewerRerun (its constructor is the one we run instead of ViewerRerun's)
_VIEWER_BASE = ViewerRerun.__mro__[1]
TIMELINE = "sim_time"


class RerunSinkViewer(ViewerRerun):
    """ViewerRerun whose recording goes to ``sinks`` (rerun ``LogSinkLike`` objects, e.g. ``rr.FileSink(path)``,
    ``rr.GrpcSink()``); ``blueprint`` is the recording's default layout."""

    def __init__(self, app_id: str, sinks: list, blueprint=None):
        self._rerun_initialized = False  # read by clear_model() while the base constructor runs
        _VIEWER_BASE.__init__(self)
        # the attributes ViewerRerun's methods read (its constructor, which also opens a viewer, is not run)
        self.app_id, self.rec_id = app_id, None
        self._running, self._viewer_process = True, None
        self.keep_historical_data = True  # every frame stays in the recording (scrubbable timeline)
        self.keep_scalar_history = True
        self._meshes, self._instances, self._scalars = {}, {}, {}
        self._grpc_server_uri = None
        self.is_jupyter_notebook = False
        try:
            self._mesh3d_params = set(inspect.signature(rr.Mesh3D).parameters)
        except (TypeError, ValueError):
            self._mesh3d_params = set()
        self._blueprint = blueprint
        # larger chunks than rerun's default 200 ms batches: a playback frame takes ~0.1 s on a CPU and each tiny
        # chunk carries its own schema (the recording is 4x smaller; a live viewer lags by up to a second)
        batcher = rr.ChunkBatcherConfig(flush_tick=timedelta(seconds=1.0))
        self._recording = rr.RecordingStream(app_id, make_default=True, batcher_config=batcher)
        rr.set_sinks(*sinks, default_blueprint=blueprint)
        rr.set_time(TIMELINE, duration=0.0)
        self._rerun_initialized = True

    def _get_blueprint(self):
        return self._blueprint

    # Newton marks every shape batch's colours as changed on every frame (it repacks them on the device rather than
    # compare), and ViewerRerun then logs each batch's whole mesh again. The model's colours do not change during
    # playback: synced with the first frame only, so the recording holds each mesh once, not once per frame.
    def _sync_shape_colors_from_model(self):
        if self.model_changed:
            super()._sync_shape_colors_from_model()

    def _sync_shape_opacities_from_model(self):
        if self.model_changed:
            super()._sync_shape_opacities_from_model()

    def begin_frame(self, time: float) -> None:
        self.time = time
        rr.set_time(TIMELINE, duration=float(time))

    def close(self) -> None:
        """Flush every sink (the file is complete when this returns) and disconnect."""
        self._recording.flush()
        super().close()
