"""What the scripts print while they work: timed stages (env build, graph capture, compile warm-up), tqdm bars for
fixed-length loops, and Warp's log level (its per-module load lines only with ``--verbose``).

Everything here writes to stderr, so that a command's stdout stays its result (``evaluate`` prints JSON there).
"""

from __future__ import annotations

import contextlib
import sys
import threading
import time
from collections.abc import Iterator


def configure_warp_output(verbose: bool) -> None:
    """Warp logs one line per kernel module it loads (over 100 before the first training step); keep warnings."""
    import warp as wp

    wp.config.log_level = wp.LOG_INFO if verbose else wp.LOG_WARNING


def note(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


class Stage:
    """``with Stage("building env"):`` prints ``building env ...`` and, at the end, ``building env: 12.3 s``.

    On a terminal the elapsed time ticks on the line meanwhile (a daemon thread redraws it once a second), so a
    multi-minute cold kernel compile is visibly alive. ``elapsed`` holds the duration afterwards.
    """

    def __init__(self, label: str, enabled: bool = True, stream=None):
        self.label = label
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self.elapsed = 0.0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())

    def _tick(self, start: float) -> None:
        while not self._stop.wait(1.0):
            self.stream.write(f"\r{self.label} ... {time.perf_counter() - start:.0f} s")
            self.stream.flush()

    def __enter__(self) -> "Stage":
        self._start = time.perf_counter()
        if self.enabled:
            self.stream.write(f"{self.label} ..." + ("" if self._tty else "\n"))
            self.stream.flush()
            if self._tty:
                self._thread = threading.Thread(target=self._tick, args=(self._start,), daemon=True)
                self._thread.start()
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.elapsed = time.perf_counter() - self._start
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        if self.enabled:
            status = "failed after" if exc_type is not None else "done in"
            self.stream.write(("\r" if self._tty else "") + f"{self.label}: {status} {self.elapsed:.1f} s\n")
            self.stream.flush()


@contextlib.contextmanager
def step_bar(total: int, desc: str, enabled: bool = True) -> Iterator:
    """A tqdm bar on stderr for a loop of ``total`` steps; yields its ``update``-able object (a no-op if disabled).

    Off a terminal (logs, CI) the bar redraws at most every 10 s instead of continuously.
    """
    from tqdm import tqdm

    tty = sys.stderr.isatty()
    bar = tqdm(total=total, desc=desc, unit="step", file=sys.stderr, disable=not enabled, dynamic_ncols=tty,
               mininterval=0.5 if tty else 10.0, leave=True)
    try:
        yield bar
    finally:
        bar.close()
