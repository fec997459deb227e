"""Stopping a training run at an iteration boundary on SIGINT (Ctrl-C) or SIGTERM (preemption, kill, timeout).

The first signal only sets a flag: the iteration under way (rollout and update) finishes, the runner saves a
checkpoint of it beside the earlier ones and returns. A second signal raises KeyboardInterrupt at once: the
iteration is abandoned and nothing more is written; every checkpoint already on disk is complete (atomic saves).
"""

from __future__ import annotations

import os
import signal
import threading

SIGNAL_NAMES = {signal.SIGINT: "SIGINT", signal.SIGTERM: "SIGTERM"}


class GracefulStop:
    def __init__(self, what: str = "iteration"):
        self.what = what
        self.signum: int | None = None
        self._previous: dict[int, object] = {}

    @property
    def requested(self) -> bool:
        return self.signum is not None

    @property
    def name(self) -> str | None:
        return SIGNAL_NAMES.get(self.signum) if self.signum is not None else None

    def request(self, signum: int = signal.SIGTERM) -> None:
        """Ask for a stop as a signal would (tests, callers that stop a run programmatically)."""
        self.signum = signum

    def _handle(self, signum, frame) -> None:
        if self.signum is None:
            self.signum = signum
            # os.write, not print: a signal may land inside a print to the same stream (reentrant call error)
            os.write(2, (f"\n[train] {SIGNAL_NAMES[signum]}: stopping after this {self.what} and saving it; "
                         f"send it again to stop at once without saving\n").encode())
            return
        raise KeyboardInterrupt

    def __enter__(self) -> "GracefulStop":
        if threading.current_thread() is threading.main_thread():  # signal handlers can only be set from there
            for s in SIGNAL_NAMES:
                self._previous[s] = signal.signal(s, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        for s, handler in self._previous.items():
            signal.signal(s, handler)
        self._previous.clear()
