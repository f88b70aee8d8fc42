"""Progress of campaigns and sweeps on stderr: a tqdm bar redrawn in place on a terminal;
otherwise (logs, CI) a line in tqdm's format every :data:`LOG_INTERVAL_S` of long work and
a final line.

Used as a context manager around the work::

    with Progress(total, "sweep") as bar:
        for piece in work:
            bar.advance(len(piece))

it ends with the final line, with "(interrupted)" on Ctrl-C, and without a line on an
error (whose message follows on its own line). Work found already done (a resumed
campaign) is tqdm's ``initial``: it fills the bar but is left out of the rate, so the
estimate is that of the remaining work.
"""
from __future__ import annotations

import sys
import time

LOG_INTERVAL_S = 30.0  # off a terminal: a progress line at most this often


class Progress:
    """``advance(n)`` after each piece of work; ``close()`` (or leaving the ``with``
    block) ends the bar. ``timer``: seconds (monotonic), for the final line."""

    def __init__(self, total: int, label: str, unit: str = "runs", done: int = 0,
                 stream=None, live: bool | None = None, interval_s: float = 0.25,
                 timer=time.perf_counter):
        self.total, self.label, self.unit = total, label, unit
        self.done = self.start_done = done
        self.stream = stream if stream is not None else sys.stderr
        self.live = self.stream.isatty() if live is None else live
        self.timer = timer
        self.t0 = self.logged = timer()
        self.closed = False
        self.bar = None
        if self.live:
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=done, desc=label, unit=unit, file=self.stream,
                            mininterval=interval_s, dynamic_ncols=True, leave=True)

    def elapsed(self) -> float:
        return self.timer() - self.t0

    def line(self, note: str = "") -> str:
        """The final line: tqdm's meter, the resumed work out of the rate."""
        from tqdm import tqdm

        text = tqdm.format_meter(self.done, self.total, self.elapsed(), prefix=self.label,
                                 unit=self.unit, initial=self.start_done)
        return f"{text} {note}" if note else text

    def advance(self, n: int) -> None:
        self.done += n
        if self.bar is not None:
            self.bar.update(n)
        elif self.done < self.total and self.timer() - self.logged >= LOG_INTERVAL_S:
            self.logged = self.timer()
            self.stream.write(self.line() + "\n")
            self.stream.flush()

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
        if self.bar is not None and not self.closed:
            self.bar.leave = False
            self.bar.close()
        self.closed = True

    def close(self, note: str = "") -> None:
        """End the bar (live: tqdm's last redraw, and ``note``) or print the one line."""
        if self.closed:
            return
        self.closed = True
        if self.bar is not None:
            if note:
                self.bar.set_postfix_str(note, refresh=False)
            self.bar.close()
        else:
            self.stream.write(self.line(note) + "\n")
            self.stream.flush()
