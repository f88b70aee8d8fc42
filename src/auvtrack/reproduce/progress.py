"""Progress lines on stderr while the reproduction runs (throttled, one line per update).

Not the campaign's bar (:mod:`auvtrack.campaign.progress`): the reproduction is a
sequence of parts whose run counts are often unknown in advance (bisections), reported
as log lines with the elapsed time, not as one bar with a total and an ETA.
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from typing import TextIO


@dataclass
class Progress:
    """``begin(part, total)``, ``tick()`` per run, ``end(summary)``; prints at most every
    ``interval_s`` seconds, prefixed with the elapsed time since the start."""

    stream: TextIO | None = None
    enabled: bool = True
    interval_s: float = 1.0
    _t0: float = field(default_factory=time.perf_counter)
    _part: str = ""
    _total: int = 0
    _done: int = 0
    _last: float = 0.0
    _part_t0: float = 0.0

    def _print(self, text: str) -> None:
        if self.enabled:
            out = self.stream or sys.stderr
            print(f"[{time.perf_counter() - self._t0:6.1f} s] {text}", file=out, flush=True)

    def begin(self, part: str, total: int = 0) -> None:
        self._part, self._total, self._done = part, total, 0
        self._part_t0 = self._last = time.perf_counter()
        self._print(f"{part}: started" + (f" ({total} runs)" if total else ""))

    def tick(self, n: int = 1) -> None:
        self._done += n
        now = time.perf_counter()
        if now - self._last >= self.interval_s:
            self._last = now
            of = f"/{self._total}" if self._total else ""
            self._print(f"{self._part}: {self._done}{of} runs")

    def note(self, text: str) -> None:
        self._print(text)

    def end(self, summary: str = "") -> None:
        took = time.perf_counter() - self._part_t0
        self._print(f"{self._part}: done in {took:.1f} s ({self._done} runs)"
                    + (f"; {summary}" if summary else ""))


QUIET = Progress(enabled=False)
