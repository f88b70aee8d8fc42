"""A progress bar with rate and ETA on stderr: redrawn in place on a terminal (at most
every ``interval_s``), a single final line otherwise (logs, CI).

Used as a context manager around the work::

    with Progress(total, "sweep") as bar:
        for piece in work:
            bar.advance(len(piece))

it ends with the final line, with "(interrupted)" on Ctrl-C, and without a line on an
error (whose message follows on its own line).
"""
from __future__ import annotations

import sys
import time


def clock(seconds: float) -> str:
    """H:MM:SS or M:SS."""
    if seconds != seconds or seconds == float("inf"):
        return "?"
    s = int(round(seconds))
    h, rem = divmod(s, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


class Progress:
    """``advance(n)`` after each piece of work; ``close()`` (or leaving the ``with``
    block) prints the final line.

    ``done`` counts work found already done (resumed): it fills the bar but is left out of
    the rate, so the ETA is that of the remaining work. ``timer``: seconds (monotonic).
    """

    WIDTH = 28

    def __init__(self, total: int, label: str, unit: str = "runs", done: int = 0,
                 stream=None, live: bool | None = None, interval_s: float = 0.25,
                 timer=time.perf_counter):
        self.total, self.label, self.unit = total, label, unit
        self.done = self.start_done = done
        self.stream = stream if stream is not None else sys.stderr
        self.live = self.stream.isatty() if live is None else live
        self.interval_s = interval_s
        self.timer = timer
        self.t0 = timer()
        self.last_draw = -1e9
        self.closed = False
        if self.live:
            self._draw()

    def elapsed(self) -> float:
        return self.timer() - self.t0

    def line(self) -> str:
        frac = self.done / self.total if self.total else 1.0
        fill = int(round(frac * self.WIDTH))
        bar = "#" * fill + "-" * (self.WIDTH - fill)
        el = self.elapsed()
        new = self.done - self.start_done
        rate = new / el if el > 0 else 0.0
        left = (self.total - self.done) / rate if rate > 0 else float("inf")
        eta = "done" if self.done >= self.total else f"ETA {clock(left)}"
        return (f"{self.label} [{bar}] {self.done:,}/{self.total:,} {self.unit} "
                f"{100 * frac:3.0f}%  {rate:,.0f} {self.unit}/s  {clock(el)} elapsed, {eta}")

    def _draw(self):
        self.stream.write("\r" + self.line() + "\033[K")
        self.stream.flush()
        self.last_draw = self.timer()

    def advance(self, n: int) -> None:
        self.done += n
        if self.live and (self.timer() - self.last_draw >= self.interval_s
                          or self.done >= self.total):
            self._draw()

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, kind, error, traceback) -> bool:
        if kind is None:
            self.close()
        elif issubclass(kind, KeyboardInterrupt):
            self.close("(interrupted)")
        else:
            self.abandon()
        return False

    def abandon(self) -> None:
        """Stop without a final line (an error follows); ends a live line."""
        if self.live and not self.closed:
            self.stream.write("\n")
            self.stream.flush()
        self.closed = True

    def close(self, note: str = "") -> None:
        """End the line (live) or print the one line (not live)."""
        if self.closed:
            return
        self.closed = True
        text = self.line() + (f" {note}" if note else "")
        if self.live:
            self.stream.write("\r" + text + "\033[K\n")
        else:
            self.stream.write(text + "\n")
        self.stream.flush()
