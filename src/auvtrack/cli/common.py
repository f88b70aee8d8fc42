"""What every ``auvtrack`` command shares: one-line errors (exit status 2), warnings held
back until the inputs are checked, output folders made and probed before any work, and the
line said when Ctrl-C stops a command."""
from __future__ import annotations

import argparse
import contextlib
import sys
import threading
import time
from pathlib import Path

EXIT_USAGE = 2
EXIT_DISK_FULL = 1
EXIT_INTERRUPTED = 130


class UsageError(Exception):
    """Bad command-line input (one line, exit status 2)."""


class Parser(argparse.ArgumentParser):
    def error(self, message):  # one line instead of usage + message
        raise UsageError(message if self.prog == "auvtrack" else f"{self.prog}: {message}")


def one_line(text: str) -> str:
    """``text`` with every character that is not printable (a newline, a control character
    from a user's value, a line separator) written as its escape, so that it is one line."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(text))


def print_error(message) -> None:
    print(f"auvtrack: error: {one_line(message)}", file=sys.stderr, flush=True)


class _Warnings:
    """``warnings.showwarning`` while a command runs: each distinct message once, held
    back until the inputs are known good."""

    def __init__(self):
        self.seen: set[str] = set()
        self.pending: list[str] = []
        self.immediate = False

    def show(self, message, category, filename, lineno, file=None, line=None):
        text = str(message)
        if text in self.seen:
            return
        self.seen.add(text)
        self.pending.append(text)
        if self.immediate:
            self.flush()

    def flush(self):
        for text in self.pending:
            print(f"auvtrack: warning: {one_line(text)}", file=sys.stderr, flush=True)
        self.pending.clear()
        self.immediate = True


_WARNINGS = _Warnings()
_CREATED: list = []  # folders output_dir() created, removed again if the command fails


_RERUN = "no file was left half-written; run the same command again"
_ON_INTERRUPT = [_RERUN]  # what the interrupted line says about resuming


def on_interrupt(hint: str) -> None:
    """What ``auvtrack: interrupted; ...`` says if Ctrl-C stops the command from now on
    (what was kept and how to resume); said even when the worker has to be left behind."""
    _ON_INTERRUPT[0] = hint


def _interrupted() -> None:
    sys.stdout.flush()
    print(f"auvtrack: interrupted; {one_line(_ON_INTERRUPT[0])}", file=sys.stderr, flush=True)


def reset() -> _Warnings:
    """A fresh state for one command (the warnings it will show, no folders created)."""
    global _WARNINGS
    _WARNINGS = _Warnings()
    _CREATED.clear()
    on_interrupt(_RERUN)
    return _WARNINGS


def inputs_checked() -> None:
    """Called by a command once its inputs and output folder are known good: the warnings
    held back so far are printed, later ones as they come."""
    _WARNINGS.flush()


def output_dir(path: Path | None, option: str = "--out", owned=None,
               files=()) -> Path | None:
    """``path`` made a directory before any work, with probe files written and removed
    (one-line error otherwise; ``files``: names to be written there). With ``owned``
    (name -> bool: a file of this command's result set), a folder holding anything else is
    refused, so that a result set is only ever replaced whole and never mixed into
    unrelated files."""
    from auvtrack.config import files as io

    if path is None:
        return None
    try:
        io.check_output_dir(path, option)
    except ValueError as e:
        raise UsageError(str(e)) from None
    if owned is not None:
        foreign = io.foreign_entries(path, owned)
        if foreign:
            raise UsageError(f"{option} {path}: not empty and holds {foreign[0]!r}, which is "
                             "not a result of this command; give an empty or new folder "
                             "(a folder of previous results is replaced whole)")
    try:
        _CREATED.extend(io.make_output_dir(path, option, files))
    except ValueError as e:
        raise UsageError(str(e)) from None
    return path


@contextlib.contextmanager
def notice_if_slow(message: str, after_s: float = 2.0):
    """Print ``message`` on stderr if the block is still running after ``after_s`` seconds."""
    timer = threading.Timer(after_s, lambda: print(f"auvtrack: {message}", file=sys.stderr,
                                                   flush=True))
    timer.daemon = True
    timer.start()
    try:
        yield timer
    finally:
        timer.cancel()


@contextlib.contextmanager
def run_progress(after_s: float = 3.0):
    """A progress callback ``(step, n_steps)`` for ``simulate``: shows the progress of a run
    still going after ``after_s`` on stderr (that the kernels compile is said by
    ``auvtrack.core``, in every command)."""
    from auvtrack.engine.progress import LOG_INTERVAL_S
    live = sys.stderr.isatty()  # redrawn in place; off a terminal a line per interval
    t0, shown = time.monotonic(), []

    def progress(step: int, n_steps: int) -> None:
        now = time.monotonic()
        if now - t0 < after_s or not live and shown and now - shown[-1] < LOG_INTERVAL_S:
            return
        text = f"auvtrack: simulating, {100 * step / n_steps:.0f} % of the steps"
        print(f"\r{text}" if live else text, end="" if live else "\n", file=sys.stderr,
              flush=True)
        shown.append(now)

    try:
        yield progress
    finally:
        if shown and live:
            print(file=sys.stderr)
