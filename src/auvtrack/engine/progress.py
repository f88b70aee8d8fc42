"""Progress of long work, the one mechanism of every command.

One job with a total (campaigns, sweeps) on stderr: a tqdm bar redrawn in place on a
terminal; otherwise (logs, CI) a line in tqdm's format every :data:`LOG_INTERVAL_S` of long
work and a final line. Used as a context manager around the work::

    with Progress(total, "sweep") as bar:
        for piece in work:
            bar.advance(len(piece))

it ends with the final line, with "(interrupted)" on Ctrl-C, and without a line on an
error (whose message follows on its own line). Work found already done (a resumed
campaign) is tqdm's ``initial``: it fills the bar but is left out of the rate, so the
estimate is that of the remaining work.

Work in named parts whose run counts are often unknown in advance (the reproduction's
tables and bisections) is :class:`Parts`: the same progress, reported as log records
(``[elapsed s] part: ...``, logger ``auvtrack``) so that a library caller configures
logging as it likes and the command line shows them on stderr (:func:`stderr_handler`).
"""
from __future__ import annotations

import logging
import sys
import time
from dataclasses import dataclass, field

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


LOG = logging.getLogger("auvtrack")


class _Elapsed(logging.Formatter):
    def __init__(self):
        super().__init__()
        self.t0 = time.perf_counter()

    def format(self, record):
        return f"[{time.perf_counter() - self.t0:6.1f} s] {record.getMessage()}"


def stderr_handler(stream) -> logging.Handler:
    """A handler writing ``[elapsed s] message`` lines to ``stream``."""
    handler = logging.StreamHandler(stream)
    handler.setFormatter(_Elapsed())
    return handler


@dataclass
class Parts:
    """``begin(part, total)``, ``advance(n)`` per run, ``end(summary)``; at most one record
    every ``interval_s`` seconds (level INFO on :data:`LOG`); ``enabled=False`` says
    nothing (:data:`QUIET`)."""

    enabled: bool = True
    interval_s: float = 1.0
    _part: str = ""
    _total: int = 0
    _done: int = 0
    _last: float = 0.0
    _part_t0: float = field(default_factory=time.perf_counter)

    def note(self, text: str) -> None:
        if self.enabled:
            LOG.info(text)

    def begin(self, part: str, total: int = 0) -> None:
        self._part, self._total, self._done = part, total, 0
        self._part_t0 = self._last = time.perf_counter()
        self.note(f"{part}: started" + (f" ({total} runs)" if total else ""))

    def advance(self, n: int = 1) -> None:
        self._done += n
        now = time.perf_counter()
        if now - self._last >= self.interval_s:
            self._last = now
            of = f"/{self._total}" if self._total else ""
            self.note(f"{self._part}: {self._done}{of} runs")

    def end(self, summary: str = "") -> None:
        took = time.perf_counter() - self._part_t0
        self.note(f"{self._part}: done in {took:.1f} s ({self._done} runs)"
                  + (f"; {summary}" if summary else ""))


QUIET = Parts(enabled=False)

