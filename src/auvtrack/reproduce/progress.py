"""Progress of the reproduction as log records (logger ``auvtrack.reproduce``), throttled.

Not the campaign's bar (:mod:`auvtrack.engine.progress`): the reproduction is a
sequence of parts whose run counts are often unknown in advance (bisections), reported
as log lines with the elapsed time, not as one bar with a total and an ETA. The command
line shows them on stderr (:func:`stderr_handler`); a library caller configures logging
as it likes (by default nothing is shown below warnings).
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

LOG = logging.getLogger("auvtrack.reproduce")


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
class Progress:
    """``begin(part, total)``, ``tick()`` per run, ``end(summary)``; logs at most every
    ``interval_s`` seconds (level INFO on :data:`LOG`)."""

    enabled: bool = True
    interval_s: float = 1.0
    _part: str = ""
    _total: int = 0
    _done: int = 0
    _last: float = 0.0
    _part_t0: float = field(default_factory=time.perf_counter)

    def _log(self, text: str) -> None:
        if self.enabled:
            LOG.info(text)

    def begin(self, part: str, total: int = 0) -> None:
        self._part, self._total, self._done = part, total, 0
        self._part_t0 = self._last = time.perf_counter()
        self._log(f"{part}: started" + (f" ({total} runs)" if total else ""))

    def tick(self, n: int = 1) -> None:
        self._done += n
        now = time.perf_counter()
        if now - self._last >= self.interval_s:
            self._last = now
            of = f"/{self._total}" if self._total else ""
            self._log(f"{self._part}: {self._done}{of} runs")

    def note(self, text: str) -> None:
        self._log(text)

    def end(self, summary: str = "") -> None:
        took = time.perf_counter() - self._part_t0
        self._log(f"{self._part}: done in {took:.1f} s ({self._done} runs)"
                  + (f"; {summary}" if summary else ""))


QUIET = Progress(enabled=False)
