"""Stopping a training run at an iteration boundary on SIGINT (Ctrl-C) or SIGTERM (preemption, kill, timeout), or
when a wall-clock budget runs out.

The first signal only sets a flag: the iteration under way (rollout and update) finishes, the runner saves a
checkpoint of it beside the earlier ones and returns. A second signal raises KeyboardInterrupt at once: the
iteration is abandoned and nothing more is written; every checkpoint already on disk is complete (atomic saves).
A budget (``budget_s``) sets the same flag from a timer, with no signal: a run in a time-limited job saves its last
iteration even where the job's signal does not reach the process's handler.
"""

from __future__ import annotations

import os
import signal
import threading

SIGNAL_NAMES = {signal.SIGINT: "SIGINT", signal.SIGTERM: "SIGTERM"}
BUDGET = "max_wall_s"  # the stop's name when the wall-clock budget ran out


class GracefulStop:
    def __init__(self, what: str = "iteration", budget_s: float | None = None):
        self.what = what
        self.budget_s = budget_s
        self.reason: str | None = None  # "SIGINT", "SIGTERM" or BUDGET once a stop is requested
        self._previous: dict[int, object] = {}
        self._timer: threading.Timer | None = None

    @property
    def requested(self) -> bool:
        return self.reason is not None

    @property
    def name(self) -> str | None:
        return self.reason

    def request(self, signum: int = signal.SIGTERM) -> None:
        """Ask for a stop as a signal would (tests, callers that stop a run programmatically)."""
        self.reason = SIGNAL_NAMES[signum]

    def _handle(self, signum, frame) -> None:
        if self.reason is None:
            self.reason = SIGNAL_NAMES[signum]
            # os.write, not print: a signal may land inside a print to the same stream (reentrant call error)
            os.write(2, (f"\n[train] {self.reason}: stopping after this {self.what} and saving it; "
                         f"send it again to stop at once without saving\n").encode())
            return
        raise KeyboardInterrupt

    def _expire(self) -> None:
        if self.reason is None:
            self.reason = BUDGET
            # budget_s is what was left when the context opened, not the flag's value: say neither
            os.write(2, f"\n[train] {BUDGET} reached: stopping after this {self.what} and saving it\n".encode())

    def __enter__(self) -> "GracefulStop":
        if threading.current_thread() is threading.main_thread():  # signal handlers can only be set from there
            for s in SIGNAL_NAMES:
                self._previous[s] = signal.signal(s, self._handle)
        if self.budget_s is not None and self.budget_s <= 0:  # spent before the first iteration: run one, save it
            self._expire()
        elif self.budget_s is not None:
            self._timer = threading.Timer(self.budget_s, self._expire)
            self._timer.daemon = True
            self._timer.start()
        return self

    def __exit__(self, *exc) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
        for s, handler in self._previous.items():
            signal.signal(s, handler)
        self._previous.clear()
