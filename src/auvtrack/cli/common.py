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


def whole_number(low: int):
    """An argparse type: a whole number >= ``low``."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if v < low:
            raise argparse.ArgumentTypeError(f"expected a number >= {low}, got {text!r}")
        return v
    return parse


def one_line(text: str) -> str:
    """``text`` with every character that is not printable (a newline, a control character
    from a user's value, a line separator) written as its escape, so that it is one line."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(text))


def print_error(message) -> None:
    print(f"auvtrack: error: {one_line(message)}", file=sys.stderr, flush=True)


_STDOUT: list = [None]  # the real stdout while a --json command sends other prints to stderr


def stdout():
    """Where a command writes its own output: sys.stdout, or under ``--json`` the real
    stdout, kept for the JSON while the prints of user code (a law, its module) go to
    stderr."""
    return _STDOUT[0] or sys.stdout


@contextlib.contextmanager
def json_stdout(enabled: bool):
    """While a ``--json`` command runs: ``print`` goes to stderr, :func:`stdout` is the
    real stdout, which then holds the JSON alone."""
    if not enabled:
        yield
        return
    _STDOUT[0] = sys.stdout
    try:
        with contextlib.redirect_stdout(sys.stderr):
            yield
    finally:
        _STDOUT[0] = None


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


def on_interrupt(hint) -> None:
    """What ``auvtrack: interrupted; ...`` says if Ctrl-C stops the command from now on
    (what was kept and how to resume; a callable is asked then, so that it says what is
    there); said even when the worker has to be left behind."""
    _ON_INTERRUPT[0] = hint


def _interrupted() -> None:
    sys.stdout.flush()
    hint = _ON_INTERRUPT[0]
    print(f"auvtrack: interrupted; {one_line(hint() if callable(hint) else hint)}",
          file=sys.stderr, flush=True)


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
        _not_the_working_folder(path, option)
        try:
            io.recover_result_set(path)  # what a killed previous command left beside it
        except OSError as e:
            raise UsageError(f"{option} {path}: cannot tidy the previous results "
                             f"({e.strerror or e})") from None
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


def _not_the_working_folder(path: Path, option: str) -> None:
    """A result folder is replaced whole: it cannot be the current directory (``--out .``,
    or ``--out ""``, which the shell passes as the same) or hold it."""
    import os

    try:
        here, there = Path.cwd().resolve(), Path(os.path.abspath(path))
    except OSError:
        return
    if there == here or there in here.parents:
        raise UsageError(f"{option} {str(path) or chr(34) * 2}: is the current directory or "
                         "holds it; a result folder is replaced whole: give a folder name")


def outputs_apart(folder: Path | None, files: dict[str, Path | None],
                  folder_option: str = "--out") -> None:
    """One line unless the output ``folder`` (replaced whole) and the output ``files``
    (option: path) are apart: no file is the folder or inside it, none is an existing
    directory, no two files are the same, and the folder is not under a file."""
    import os

    def real(p):
        return Path(os.path.realpath(p))

    seen = {}
    for option, file in files.items():
        if file is None:
            continue
        if file.is_dir():
            raise UsageError(f"{option} {file}: is a directory; give a file name")
        f = real(file)
        if f in seen:
            raise UsageError(f"{option} {file}: is also {seen[f]}'s file")
        seen[f] = option
        if folder is not None:
            d = real(folder)
            if f == d or d in f.parents:
                raise UsageError(f"{option} {file}: is {folder_option} {folder} or inside it, "
                                 f"a folder replaced whole by the results; write it elsewhere")
            if f in d.parents:
                raise UsageError(f"{folder_option} {folder}: is inside {option} {file}, a file")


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
