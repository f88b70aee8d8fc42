"""``auvtrack`` command line: a thin layer over the Python API.

Subcommands register themselves in :data:`COMMANDS` (name → (add_arguments, run, help)).
Bad input (a scenario, an option, an output path) is one line on stderr, exit status 2,
and nothing written; it is checked before any simulation. Warnings are printed once each,
when the inputs have been checked (:func:`inputs_checked`), and not at all when the
command ends in an error: then the error is the only line.
"""
from __future__ import annotations

import argparse
import contextlib
import errno
import math
import os
import sys
import threading
import time
import warnings
from pathlib import Path

from . import interrupt
from .config import ConfigError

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


def inputs_checked() -> None:
    """Called by a command once its inputs and output folder are known good: the warnings
    held back so far are printed, later ones as they come."""
    _WARNINGS.flush()


# --- run / scenarios --------------------------------------------------------------

def add_run(p):
    p.add_argument("--scenario", required=True, help="built-in name or FILE.toml")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key, e.g. controller.lambda=4 (repeatable)")
    p.add_argument("--out", type=Path, help="write timeseries.csv, metrics.json, figure.png")
    p.add_argument("--json", action="store_true", help="print the metrics as JSON on stdout")
    p.add_argument("--animate", type=Path, metavar="FILE",
                   help="write a top-down animation of the run (.gif; .mp4 needs ffmpeg)")
    p.add_argument("--units", choices=("normalized", "si"), default=None,
                   help="units of the outputs (default: the scenario's settings.units)")
    p.add_argument("--python-law", metavar="FILE.py:NAME|module:NAME",
                   help="fly a plain-Python law in place of the scenario's controller: NAME is "
                        "a law (t_T, measurement, reference, actuators) -> (stern_deg, "
                        "bow_deg) or a zero-argument factory of one, sampled every "
                        "settings.control_period (default 0.05 T)")


RUN_FILES = ("timeseries.csv", "metrics.json", "figure.png")


def run_record(result, units: str = "normalized") -> dict:
    """What metrics.json (and ``run --json``) holds: the metrics (in ``units``), the verdict,
    and where they came from (versions, noise stream, hash of the scenario as run)."""
    from . import units as si
    from .provenance import content_hash, provenance
    from .scenarios import canonical_text

    law = result.scenario.controller
    extra = {"controller": {"kind": law.kind, "source": law.source,
                            "source_sha256": law.source_sha256,
                            "replaces_scenario_controller": law.replaces,
                            "control_period_T": law.control_period_T,
                            "note": law.describe()}} if law.kind == "python" else {}
    return {"scenario": result.scenario.name, "units": units, **extra,
            **si.metrics(result.metrics, result.scenario.vehicle, units),
            "provenance": provenance(content_hash(canonical_text(result.scenario)))}


def write_run_files(out_dir: Path, result, units: str = "normalized") -> bool:
    """timeseries.csv, metrics.json and figure.png of one run, as one result set: the
    folder holds the whole new set or, if interrupted, the whole old one. Returns whether
    a previous set was replaced. ``units``: of the CSV columns and the metrics."""
    from . import io
    from . import units as si
    from .plotting import run_figure

    table = si.columns(result.table(), result.scenario.vehicle, units)
    files = {"timeseries.csv": io.csv_text(table).encode(),
             "metrics.json": io.to_json(run_record(result, units)).encode(),
             "figure.png": run_figure(result, _title(result))}
    return io.replace_result_set(out_dir, files)


def _title(result) -> str | None:
    """The figure's title when it is not the default (a Python law in place of the
    scenario's controller says so)."""
    law = result.scenario.controller
    if law.kind != "python":
        return None
    return f"{result.scenario.name}: {result.metrics['verdict']}\n{law.describe()}"


def output_dir(path: Path | None, option: str = "--out", owned=None,
               files=()) -> Path | None:
    """``path`` made a directory before any work, with probe files written and removed
    (one-line error otherwise; ``files``: names to be written there). With ``owned``
    (name -> bool: a file of this command's result set), a folder holding anything else is
    refused, so that a result set is only ever replaced whole and never mixed into
    unrelated files."""
    from . import io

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
    from .campaign.progress import LOG_INTERVAL_S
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


def _fmt(value, spec=".4g") -> str:
    return "n/a" if value is None or not math.isfinite(value) else format(value, spec)


def cmd_run(args) -> int:
    from . import io
    from .scenarios import load_scenario
    from .simulate import simulate

    scenario = load_scenario(args.scenario, args.set)
    python_law = _python_law(args.python_law, scenario) if args.python_law else None
    out = output_dir(args.out, owned=RUN_FILES.__contains__)
    if args.animate is not None:
        from .plotting import animation_format

        try:
            animation_format(args.animate)
        except ValueError as e:
            raise UsageError(str(e)) from None
        if scenario.settings.save_every == 0:
            raise UsageError("--animate needs saved samples (settings.save_every > 0)")
        output_dir(args.animate.parent, "--animate", files=(args.animate.name,))
    inputs_checked()
    with run_progress() as progress:
        if python_law is None:
            result = simulate(scenario, progress=progress)
        else:
            result = _run_python_law(scenario, python_law, progress)
    units = args.units or scenario.settings.units
    replaced = write_run_files(out, result, units) if out is not None else False
    if args.animate is not None:
        from .plotting import animate

        try:
            with notice_if_slow(f"drawing the animation into {args.animate}"):
                frames = animate(result, args.animate)
        except ValueError as e:
            raise UsageError(str(e)) from None
    m = result.metrics
    sat = m["saturated_fraction"]
    if args.json:
        sys.stdout.write(io.to_json(run_record(result, units)))
        return 0
    ey, eym, ly = "rms_error_y_L", "max_error_y_L", "L"
    if units == "si":
        from . import units as si

        m = si.metrics(m, scenario.vehicle)
        ey, eym, ly = "rms_error_y_m", "max_error_y_m", "m"
    print(f"{scenario.name}: {m['verdict']} ({m['reason']})")
    if python_law is not None:
        print(f"  controller: {result.scenario.controller.describe()}")
    print(f"  RMS error y {_fmt(m[ey])} {ly}, psi {_fmt(m['rms_error_psi_deg'])} deg; "
          f"max |y~| {_fmt(m[eym])} {ly}, |psi~| {_fmt(m['max_error_psi_deg'])} deg")
    print(f"  delta_s {_fmt(m['delta_s_cmd_min_deg'])} .. {_fmt(m['delta_s_cmd_max_deg'])} deg, "
          f"delta_b {_fmt(m['delta_b_cmd_min_deg'])} .. {_fmt(m['delta_b_cmd_max_deg'])} deg "
          f"(commanded); saturated {_fmt(None if sat is None else 100 * sat, '.3g')} % of the time")
    if out is not None:
        print(f"  {'replaced the previous results in' if replaced else 'wrote'} "
              f"{out}: {', '.join(RUN_FILES)}")
    if args.animate is not None:
        print(f"  wrote {args.animate} ({frames} frames)")
    return 0


def _python_law(target: str, scenario):
    """(law guarded to fail in one line, source, sha256) of ``--python-law``, checked with
    the scenario before anything is written."""
    from .python_law import GuardedLaw, load_python_law, python_scenario

    law, source, digest = load_python_law(target)
    law = GuardedLaw(law, f"--python-law {source}")
    try:
        python_scenario(scenario, law)
    except ValueError as e:
        raise UsageError(f"--python-law {source}: {e}") from None
    return law, source, digest


def _run_python_law(scenario, python_law, progress):
    from .python_law import LawError, simulate_python

    law, source, digest = python_law
    try:
        return simulate_python(scenario, law, progress=progress, source=source,
                               source_sha256=digest)
    except LawError as e:
        text = str(e)
        raise UsageError(text if text.startswith("--python-law") else
                         f"--python-law {source}: {text}") from None


def add_scenarios(p):
    pass


def _print_rows(rows) -> int:
    width = max(len(n) for n, _ in rows)
    for name, desc in rows:
        print(f"{name:<{width}}  {desc}")
    return 0


def cmd_scenarios(args) -> int:
    from .scenarios import describe_builtins

    return _print_rows(describe_builtins())


def cmd_vehicles(args) -> int:
    from .vehicle import describe_library

    return _print_rows(describe_library())


COMMANDS = {
    "run": (add_run, cmd_run, "simulate one scenario"),
    "scenarios": (add_scenarios, cmd_scenarios, "list the built-in scenarios"),
    "vehicles": (add_scenarios, cmd_vehicles, "list the vehicle library (vehicle = \"NAME\")"),
}


def register(name, add_arguments, run, help_text):
    COMMANDS[name] = (add_arguments, run, help_text)


def _load_extensions():
    """Subcommands living in their own modules (reproduction, campaigns)."""
    import importlib

    for mod in ("auvtrack.reproduce.cli", "auvtrack.campaign.cli", "auvtrack.maneuvers.cli",
                "auvtrack.feasibility.cli", "auvtrack.nmpc_cli"):
        try:
            importlib.import_module(mod)
        except ModuleNotFoundError as e:
            if e.name not in (mod, mod.rsplit(".", 1)[0]):
                raise


def make_parser() -> Parser:
    _load_extensions()
    parser = Parser(prog="auvtrack", description=__doc__.splitlines()[0].replace("``", ""))
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for name, (add_arguments, _, help_text) in COMMANDS.items():
        add_arguments(sub.add_parser(name, help=help_text, description=help_text))
    return parser


def main(argv=None) -> int:
    global _WARNINGS
    from . import io

    _WARNINGS = _Warnings()
    _CREATED.clear()
    on_interrupt(_RERUN)
    with warnings.catch_warnings():
        warnings.simplefilter("always")  # shown once each by _Warnings, not per location
        warnings.showwarning = _WARNINGS.show
        try:
            args = make_parser().parse_args(argv)
            code = _in_worker(COMMANDS[args.command][1], args)
            _WARNINGS.flush()
            return code
        except (UsageError, ConfigError) as e:
            io.remove_created(_CREATED)
            print_error(e)
            return EXIT_USAGE
        except KeyboardInterrupt:
            io.remove_created(_CREATED)
            _interrupted()
            return EXIT_INTERRUPTED
        except OSError as e:  # a path the checks could not foresee (a name too long, ...)
            io.remove_created(_CREATED)
            if e.errno in (errno.ENOSPC, errno.EDQUOT):
                print_error(f"the disk is full at {e.filename or 'the output'}: no file was "
                            "left half-written (previous results are kept whole); free some "
                            "space and run the same command again")
                return EXIT_DISK_FULL
            print_error(f"{e.filename}: {e.strerror}" if e.filename else e)
            return EXIT_USAGE
        except _Abandoned:  # the worker did not stop in time: leave without it
            io.remove_created(_CREATED)
            _interrupted()
            os._exit(EXIT_INTERRUPTED)


# After Ctrl-C the worker gets this long (s) to stop at its next piece of work and clean up
# (campaigns remove partial chunks and say how to resume); then the process leaves without
# it (results are only ever written whole, so nothing is left half-written).
INTERRUPT_GRACE_S = 0.7


class _Abandoned(Exception):
    pass


def _in_worker(command, args):
    """``command(args)`` in a worker thread, the main thread waiting so that Ctrl-C is
    received at once (see :mod:`auvtrack.interrupt`). The wait is on an event, not on
    ``Thread.join``, which a KeyboardInterrupt can leave reporting a live thread as ended."""
    box, finished = {}, threading.Event()

    def work():
        try:
            box["code"] = command(args)
        except BaseException as e:  # handed to the main thread
            box["error"] = e
        finally:
            finished.set()

    interrupt.clear()
    threading.Thread(target=work, name="auvtrack-command", daemon=True).start()
    try:
        while not finished.wait(0.05):
            pass
    except KeyboardInterrupt:
        interrupt.request()
        if not finished.wait(INTERRUPT_GRACE_S):
            raise _Abandoned from None
    finally:
        interrupt.clear()
    if "error" in box:
        raise box["error"]
    return box["code"]


if __name__ == "__main__":  # run the registry's module, not this __main__ copy
    from auvtrack.cli import main as _main

    sys.exit(_main())
