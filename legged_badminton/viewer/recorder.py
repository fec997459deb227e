"""Playback recording: the robot and terrain through Newton's rerun viewer, the task through its command terms.

Per frame (one control step)::

    Newton's ViewerRerun.log_state(env.state_0)     the model's geometry (robot shapes, terrain), posed
    term.debug_vis(draw, env_ids)                    each command term draws itself (court, shuttle, targets, ...)
    series/reward/total, series/reward_terms/<term>  this step's reward (total, and per term from the episode sums)
    series/<constraint>                              each constrained quantity (e.g. the arm current) and its limit

The recorded envs are few (``env_ids``, env 0 by default). Every world of the model shares one coordinate system:
an env is drawn where it is, in its own court frame (its env origin), and the global terrain under all of them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr
import torch

from legged_badminton.errors import ConfigError
from legged_badminton.utils.cli import add_flag
from legged_badminton.viewer import palette
from legged_badminton.viewer.blueprint import playback_blueprint
from legged_badminton.viewer.draw import DebugDraw, as_numpy
from legged_badminton.viewer.newton_rerun import RerunSinkViewer

REWARD_TITLE = "reward per step (total)"
REWARD_TERMS_TITLE = "reward per step, by term"


class PlaybackRecorder:
    """Records ``env`` (a LeggedEnv) for ``env_ids`` to the rerun ``sinks``; records the current state as frame 0.

    Call :meth:`record` after every env step (``on_step`` fits ``evaluate_policy``) and :meth:`close` at the end.
    """

    def __init__(self, env, sinks: list, env_ids: list[int], app_id: str = "legged_badminton"):
        bad = [i for i in env_ids if not 0 <= i < env.num_envs]
        if bad or not env_ids:
            raise ConfigError(f"--record_envs: env ids {list(env_ids)} must be in [0, {env.num_envs}) and not empty")
        self.env_ids = list(env_ids)
        self.viewer = RerunSinkViewer(app_id, sinks)
        rr.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self.viewer.set_model(env.model)
        self.viewer.set_visible_worlds(self.env_ids)
        # the worlds already stand at their env origins in the model: Newton's display offsets would move the robots
        # off the (global) terrain and away from their courts
        self.viewer.set_world_offsets((0.0, 0.0, 0.0))
        # the robot's geometry is its collision shapes (the description has no separate visual meshes)
        self.viewer.show_collision = True
        self.draw = DebugDraw(self.env_ids)
        self._ids = torch.as_tensor(self.env_ids, device=env.device)
        self._prev_sums = {k: v[self._ids].clone() for k, v in env.episode_sums.items()}
        self._groups: dict[str, str] = {}
        self.frames = 0
        self.record(env, 0)

    def on_step(self, i: int, env) -> None:
        """``evaluate_policy``'s callback after step ``i`` (frame ``i + 1``; frame 0 is the initial state)."""
        self.record(env, i + 1)

    def record(self, env, step: int) -> None:
        self.viewer.begin_frame(step * env.dt)
        rr.set_time("step", sequence=step)
        self.viewer.log_state(env.state_0)
        for name, term in env.command_manager.terms.items():
            term.debug_vis(self.draw.scoped(name), self.env_ids)
        if step > 0:
            self._rewards(env)
        self._constraints(env)
        self.viewer.end_frame()
        self.frames += 1
        groups = self.draw.series_groups
        if groups != self._groups:  # the layout follows the series the terms declared (sent again if they grow)
            self._groups = groups
            rr.send_blueprint(playback_blueprint(groups, self._eye(env)))

    def _eye(self, env):
        """Behind and above the first recorded robot's court origin, looking toward the net."""
        o = as_numpy(env.env_origins[self.env_ids[0]])
        return o + np.array([-4.5, -3.0, 2.8]), o + np.array([1.5, 0.0, 1.0])

    def _rewards(self, env) -> None:
        """The step's reward: the env's total, and each term's share (the change of its episode sum; not drawn at an
        env's reset step, where the sum was cleared after the step's share was added)."""
        ids = self._ids
        fresh = env.episode_length_buf[ids] == 0
        self.draw.scalar("reward/total", env.rew_buf[ids], title=REWARD_TITLE)
        names = list(env.episode_sums)
        if names:
            now = torch.stack([env.episode_sums[k][ids] for k in names], dim=-1)
            prev = torch.stack([self._prev_sums[k] for k in names], dim=-1)
            self.draw.scalars("reward_terms", now - prev, names, mask=~fresh, title=REWARD_TERMS_TITLE)
            self._prev_sums = {k: now[:, j].clone() for j, k in enumerate(names)}

    def _constraints(self, env) -> None:
        """Each constrained quantity (e.g. the arm current [A]) against its limit; the arm current alone where the
        actuators model it and no constraint does."""
        cm = env.constraint_manager
        if cm is not None:
            for j, name in enumerate(cm.names):
                limit = cm.terms[name].limit
                self.draw.scalar(name, cm.values[self._ids, j], title=f"{name} (limit {limit:g})")
                self.draw.constant(name, "limit", limit, color=palette.LIMIT)
        elif getattr(env.actuator, "has_current_model", False):
            self.draw.scalar("arm_current", env.arm_current[self._ids], title="arm_current [A]")

    def close(self) -> None:
        self.viewer.close()


class NullRecorder:
    """``--viewer null``: nothing is recorded (evaluation and export only)."""

    frames = 0

    def on_step(self, i: int, env) -> None:
        pass

    def record(self, env, step: int) -> None:
        pass

    def close(self) -> None:
        pass


def open_recorder(env, viewer: str, rrd: Path | None, env_ids: list[int], live: bool = False,
                  app_id: str = "legged_badminton"):
    """``viewer``: "rerun" (a recording to ``rrd``, and to a spawned live viewer too if ``live``) or "null"."""
    if viewer == "null":
        if live:
            raise ConfigError("--live: needs --viewer rerun")
        return NullRecorder()
    if viewer != "rerun":
        raise ConfigError(f"--viewer: expected 'rerun' or 'null', got {viewer!r}")
    sinks = []
    if rrd is not None:
        Path(rrd).parent.mkdir(parents=True, exist_ok=True)
        sinks.append(rr.FileSink(str(rrd)))
    if live:
        rr.spawn(connect=False)  # a native viewer listening on rerun's default port
        sinks.append(rr.GrpcSink())
    if not sinks:
        raise ConfigError("--viewer rerun: nothing to record to (no .rrd path and no --live)")
    return PlaybackRecorder(env, sinks, env_ids, app_id=app_id)


def add_viewer_args(parser) -> None:
    """play.py's playback flags."""
    add_flag(parser, "--viewer", choices=("rerun", "null"), default="rerun",
                        help="rerun: write <run>/play.rrd (default); null: record nothing")
    add_flag(parser, "--live", action="store_true", help="also stream to a spawned rerun viewer")
    add_flag(parser, "--record_envs", type=int, default=1,
                        help="envs drawn (0..N-1; default 1: env 0 in its court)")
