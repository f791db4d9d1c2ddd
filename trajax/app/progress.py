"""The one progress display of long runs (exhaustive search, exact optima, sweeps), on stderr.

On a terminal: a bar redrawn in place, ``label [#####.....]  45% 12,345 traj/s, 3.1 s, ETA 4 s``.
Elsewhere (a log file, CI): a few plain lines, one per quarter of the work, so logs neither run together nor
flood.
"""

from __future__ import annotations

import sys
import time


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
