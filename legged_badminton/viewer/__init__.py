"""Playback: Newton's rerun viewer for the model's geometry, and the task's debug visuals declared by its command
terms through :class:`DebugDraw` (docs/playback.md).

    recorder = open_recorder(env, "rerun", run_dir / "play.rrd", env_ids=[0])
    evaluate_policy(env, policy, steps, on_step=recorder.on_step)
    recorder.close()
"""

from legged_badminton.viewer.draw import DebugDraw
from legged_badminton.viewer.recorder import NullRecorder, PlaybackRecorder, add_viewer_args, open_recorder

__all__ = ["DebugDraw", "NullRecorder", "PlaybackRecorder", "add_viewer_args", "open_recorder"]
