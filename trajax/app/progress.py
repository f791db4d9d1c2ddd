"""The progress display of runs, on stderr: what a run is doing (``stage``) and the bars of long searches
(exhaustive search, exact optima, sweeps).

Stages (config, joint path, tables, compile, search, files): shown once the run has lasted
``TRAJAX_PROGRESS_AFTER_S`` seconds (default 2; 0 from the start; ``inf`` never), so that a quick run
prints nothing on stderr; from then on each stage as it begins, with the run's elapsed time, one plain line
each (``trajax [   3.1 s] compiling the GA search``): the run's own output on stdout may come between two
stages, and a log file reads the same.

Bars, on a terminal: redrawn in place, ``label [#####.....]  45% 12,345 traj/s, 3.1 s, ETA 4 s``.
Elsewhere: a few plain lines, one per quarter of the work, so logs neither run together nor flood.

The library never prints: it reports through optional callbacks (``on_progress``) that these objects are.
"""

from __future__ import annotations

import math
import os
import sys
import threading
import time

DEFAULT_AFTER_S = 2.0


def _after_s() -> float:
    text = os.environ.get("TRAJAX_PROGRESS_AFTER_S", "")
    try:
        value = float(text) if text else DEFAULT_AFTER_S
    except ValueError:
        value = DEFAULT_AFTER_S
    return value if value >= 0 and not math.isnan(value) else DEFAULT_AFTER_S


class Activity:
    """What the run is doing, on ``stream`` (stderr), once it has lasted ``after_s`` seconds.

    ``start()`` starts the clock (and a timer thread that shows the current stage when ``after_s`` has
    passed); ``stage(text)`` names what begins now; ``close()`` stops the timer. Before ``start()`` and
    after ``close()`` a stage is recorded but not shown."""

    def __init__(self, stream=None, after_s: float | None = None):
        self._stream = stream
        self.after_s = after_s
        self._lock = threading.Lock()
        self._timer: threading.Timer | None = None
        self._t0 = time.perf_counter()
        self._text: str | None = None
        self._live = False  # after_s has passed: every stage is shown as it begins
        self._running = False
        self.shown: list[str] = []  # the stages shown, in order

    @property
    def stream(self):
        return sys.stderr if self._stream is None else self._stream

    def start(self, started: float | None = None) -> None:
        """Start the clock at ``started`` (a ``time.perf_counter()``, default now)."""
        self.close()
        after = _after_s() if self.after_s is None else self.after_s
        with self._lock:
            self._t0 = time.perf_counter() if started is None else started
            self._text, self._live, self._running = None, False, True
            self.shown = []
        if math.isinf(after):
            return
        wait = after - (time.perf_counter() - self._t0)
        if wait <= 0:
            self._go_live()
        else:
            self._timer = threading.Timer(wait, self._go_live)
            self._timer.daemon = True
            self._timer.start()

    def _go_live(self) -> None:
        with self._lock:
            if not self._running:
                return
            self._live = True
            if self._text is not None:
                self._show(self._text)

    def stage(self, text: str) -> None:
        with self._lock:
            self._text = text
            if self._running and self._live:
                self._show(text)

    def _show(self, text: str) -> None:  # under the lock
        line = f"trajax [{time.perf_counter() - self._t0:6.1f} s] {text}"
        try:
            self.stream.write(line + "\n")
            self.stream.flush()
        except (OSError, ValueError):  # a closed stream: progress is not worth a failure
            return
        self.shown.append(text)

    def close(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
        with self._lock:
            self._running = False


ACTIVITY = Activity()  # the process's run (one at a time)


def stage(text: str) -> None:
    """``ACTIVITY.stage``: what the run does from now on."""
    ACTIVITY.stage(text)


class Progress:
    """``progress(done, total)`` as the library's ``on_progress`` callback; ``close()`` ends the line."""

    def __init__(self, label: str, total: int | None = None, stream=None, width: int = 30, every_s: float = 0.2,
                 enabled: bool = True):
        self.label = label
        self.total = total
        self.stream = sys.stderr if stream is None else stream
        self.width = width
        self.every_s = every_s
        self.enabled = enabled
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.perf_counter()
        self.last = -1e9
        self.next_quarter = 1
        self.drawn = False

    def start(self) -> None:
        """Restart the clock of the rate and the elapsed time: where the work itself starts (an exhaustive
        search's, once its program is compiled or loaded)."""
        self.t0 = time.perf_counter()

    def __call__(self, done: int, total: int | None = None, computed: int | None = None) -> None:
        """``done`` of ``total`` items; ``computed`` of them evaluated here (the rate's numerator; default done)."""
        if not self.enabled:
            return
        total = max(1, total if total is not None else (self.total or 1))
        self.total = total
        now = time.perf_counter()
        elapsed = now - self.t0
        rate = (done if computed is None else computed) / max(elapsed, 1e-9)
        frac = min(1.0, done / total)
        if self.tty:
            if now - self.last < self.every_s and done < total:
                return
            self.last = now
            fill = int(round(frac * self.width))
            eta = (total - done) / rate if rate > 0 else float("inf")
            self.stream.write(f"\r{self.label} [{'#' * fill}{'.' * (self.width - fill)}] {100 * frac:3.0f}% "
                              f"{rate:,.0f} traj/s, {elapsed:.1f} s, ETA {eta:.0f} s ")
            self.drawn = True
        else:
            if frac < self.next_quarter / 4 and done < total:
                return
            while self.next_quarter <= 4 and frac >= self.next_quarter / 4:
                self.next_quarter += 1
            self.stream.write(f"{self.label}: {done:,}/{total:,} ({100 * frac:.0f}%), {rate:,.0f} traj/s, "
                              f"{elapsed:.1f} s\n")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.tty and self.drawn:
            self.stream.write("\n")
            self.stream.flush()
