"""``auvtrack`` command line: a thin layer over the Python API.

Every command is one module of this package with ``add_arguments(parser)`` and
``run(args) -> exit status``, listed once in :data:`COMMANDS`. Bad input (a scenario, an
option, an output path) is one line on stderr, exit status 2, and nothing written; it is
checked before any simulation. Warnings are printed once each, when the inputs have been
checked (:func:`auvtrack.cli.common.inputs_checked`), and not at all when the command ends
in an error: then the error is the only line.
"""
from __future__ import annotations

import errno
import os
import re
import sys
import threading
import warnings

from auvtrack.cli import (campaign, common, feasibility, identify, library, maneuver, nmpc,
                          reproduce, ros2, run, tune)
from auvtrack.cli.common import (_CREATED, EXIT_DISK_FULL, EXIT_INTERRUPTED, EXIT_USAGE, Parser,
                                 UsageError, _interrupted, print_error)
from auvtrack.engine import interrupt
from auvtrack.schema import ConfigError

# name: (add_arguments, run, help), in the order of ``auvtrack --help``
COMMANDS = {
    "run": (run.add_arguments, run.run, "simulate one scenario"),
    "scenarios": (library.add_arguments, library.scenarios, "list the built-in scenarios"),
    "vehicles": (library.add_arguments, library.vehicles,
                 "list the vehicle library (vehicle = \"NAME\")"),
    "reproduce": (reproduce.add_arguments, reproduce.run,
                  "reproduce the seed chapter's §4 into a report"),
    "montecarlo": (campaign.add_montecarlo, campaign.montecarlo,
                   "Monte Carlo campaign: failure rate, quantiles, CVaR, failure drivers"),
    "sweep": (campaign.add_sweep, campaign.sweep,
              "stability and performance map over a grid of one or two quantities"),
    "maneuver": (maneuver.add_arguments, maneuver.run,
                 "open-loop turning circle or zigzag of a vehicle"),
    "feasibility": (feasibility.add_arguments, feasibility.run,
                    "rudder demand of a scenario's reference and start against the rudder limit"),
    "nmpc": (nmpc.add_arguments, nmpc.run,
             "run the constrained NMPC baseline (needs the nmpc extra)"),
    "identify": (identify.add_arguments, identify.run,
                 "identify a vehicle's derivatives from trial logs, with their uncertainty"),
    "ros2": (ros2.add_arguments, ros2.run,
             "the plant or the controller as a ROS 2 node (needs the ros extra)"),
    "tune": (tune.add_arguments, tune.run,
             "tune a law's gains against a spec's uncertainty, verified on fresh runs"),
}


def make_parser() -> Parser:
    parser = Parser(prog="auvtrack", description=__doc__.splitlines()[0].replace("``", ""))
    parser.add_argument("--debug", action="store_true",
                        help="on an error in a compiled law (numba's typing), print numba's "
                             "full message after the one line")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for name, (add_arguments, _, help_text) in COMMANDS.items():
        add_arguments(sub.add_parser(name, help=help_text, description=help_text))
    return parser


def main(argv=None) -> int:
    from auvtrack.config import files as io

    shown = common.reset()
    with warnings.catch_warnings():
        warnings.simplefilter("always")  # shown once each by _Warnings, not per location
        warnings.showwarning = shown.show
        try:
            args = make_parser().parse_args(argv)
            with common.json_stdout(getattr(args, "json", False)):
                code = _in_worker(COMMANDS[args.command][1], args)
            shown.flush()
            return code
        except _CompileError as e:
            io.remove_created(_CREATED)
            print_error(e)
            if e.detail:
                print(e.detail, file=sys.stderr, flush=True)
            return EXIT_USAGE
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


class _CompileError(Exception):
    """numba could not compile a law's kernel: one line, numba's message behind --debug."""

    def __init__(self, line: str, detail: str = ""):
        super().__init__(line)
        self.detail = detail


def _numba_failure(error: BaseException, debug: bool) -> _CompileError | None:
    """One line for numba's (many-line) error on a kernel it cannot compile: the user's
    function and line it points at and the first line saying why; None if not numba's."""
    numba_errors = sys.modules.get("numba.core.errors")
    if numba_errors is None:
        return None
    cause = getattr(error, "__cause__", None)
    if isinstance(cause, numba_errors.NumbaError) and not isinstance(
            error, numba_errors.NumbaError):  # a law's: already one line (control.contract)
        hint = "" if debug else " (auvtrack --debug shows numba's full message)"
        return _CompileError(f"{error}{hint}",
                             re.sub(r"\x1b\[[0-9;]*m", "", str(cause)) if debug else "")
    if not isinstance(error, numba_errors.NumbaError):
        return None
    text = re.sub(r"\x1b\[[0-9;]*m", "", str(error))
    package = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    where = next((f"{path}:{line}" for path, line in
                  re.findall(r"^During: .* at (.+?) \((\d+)\)$", text, re.M)
                  if not os.path.abspath(path).startswith(package + os.sep)), None)
    function = next((name for name in re.findall(r"<function (\w+) at 0x", text)
                     if name not in _ENGINE_FUNCTIONS), None)
    why = next((ln.strip() for ln in text.splitlines() if ln.strip() and not
                ln.startswith(("Failed in", "During:", "File "))), type(error).__name__)
    signature = re.search(r"^ *>>> (.+)$", text, re.M)
    if signature:
        why = f"{why.rstrip(':')}: {signature.group(1).strip()}"
    law = f"kernel {function}" if function else "a compiled kernel"
    at = f" at {where}" if where else ""
    hint = "" if debug else " (auvtrack --debug shows numba's full message)"
    return _CompileError(f"numba cannot compile the law's {law}{at}: {why}{hint}",
                         text if debug else "")


# the compiled loop's own functions, which numba's message names around the user's kernel
_ENGINE_FUNCTIONS = {"_steps", "_advance", "closed_loop_rhs", "_run", "_stage", "_loop"}


def _in_worker(command, args):
    """``command(args)`` in a worker thread, the main thread waiting so that Ctrl-C is
    received at once (see :mod:`auvtrack.engine.interrupt`). The wait is on an event, not on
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
        error = box["error"]
        if isinstance(error, SystemExit):  # user code (a law, its module) called sys.exit
            raise UsageError(f"user code (a law or its module) called sys.exit({error.code!r})"
                             " during the command; a law reports an error by raising one"
                             ) from None
        compile_error = _numba_failure(error, getattr(args, "debug", False))
        if compile_error is not None:
            raise compile_error from None
        raise error
    return box["code"]

