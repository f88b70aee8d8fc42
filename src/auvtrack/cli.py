"""``auvtrack`` command line: a thin layer over the Python API.

Subcommands register themselves in :data:`COMMANDS` (name → (add_arguments, run)). Bad
input is one line on stderr, exit status 2, and nothing written.
"""
from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

from .config import ConfigError

EXIT_USAGE = 2


class UsageError(Exception):
    """Bad command-line input (one line, exit status 2)."""


class Parser(argparse.ArgumentParser):
    def error(self, message):  # one line instead of usage + message
        raise UsageError(f"{self.prog}: {message}")


def _warning_line(message, category, filename, lineno, file=None, line=None):
    print(f"auvtrack: warning: {message}", file=sys.stderr)


# --- run / scenarios --------------------------------------------------------------

def add_run(p):
    p.add_argument("--scenario", required=True, help="built-in name or FILE.toml")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key, e.g. controller.lambda=4 (repeatable)")
    p.add_argument("--out", type=Path, help="write timeseries.csv, metrics.json, figure.png")
    p.add_argument("--json", action="store_true", help="print the metrics as JSON on stdout")


def cmd_run(args) -> int:
    from . import io
    from .plotting import run_figure
    from .scenarios import load_scenario
    from .simulate import simulate

    scenario = load_scenario(args.scenario, args.set)
    if args.out is not None and args.out.exists() and not args.out.is_dir():
        raise UsageError(f"--out {args.out}: exists and is not a directory")
    result = simulate(scenario)
    if args.out is not None:
        files = {
            "timeseries.csv": io.csv_text(result.table()).encode(),
            "metrics.json": io.to_json({"scenario": scenario.name, **result.metrics}).encode(),
            "figure.png": run_figure(result),
        }
        for name, data in files.items():
            io.atomic_write_bytes(args.out / name, data)
    if args.json:
        sys.stdout.write(io.to_json({"scenario": scenario.name, **result.metrics}))
    else:
        m = result.metrics
        print(f"{scenario.name}: {m['verdict']} ({m['reason']})")
        print(f"  RMS error y {m['rms_error_y_L']:.4g} L, psi {m['rms_error_psi_deg']:.4g} deg; "
              f"max |y~| {m['max_error_y_L']:.4g} L, |psi~| {m['max_error_psi_deg']:.4g} deg")
        print(f"  delta_s {m['delta_s_cmd_min_deg']:.4g} .. {m['delta_s_cmd_max_deg']:.4g} deg, "
              f"delta_b {m['delta_b_cmd_min_deg']:.4g} .. {m['delta_b_cmd_max_deg']:.4g} deg "
              f"(commanded); saturated {100 * m['saturated_fraction']:.3g} % of the time")
        if args.out is not None:
            print(f"  wrote {args.out}/timeseries.csv, metrics.json, figure.png")
    return 0


def add_scenarios(p):
    pass


def cmd_scenarios(args) -> int:
    from .scenarios import describe_builtins

    rows = describe_builtins()
    width = max(len(n) for n, _ in rows)
    for name, desc in rows:
        print(f"{name:<{width}}  {desc}")
    return 0


COMMANDS = {
    "run": (add_run, cmd_run, "simulate one scenario"),
    "scenarios": (add_scenarios, cmd_scenarios, "list the built-in scenarios"),
}


def register(name, add_arguments, run, help_text):
    COMMANDS[name] = (add_arguments, run, help_text)


def _load_extensions():
    """Subcommands living in their own modules (reproduction, campaigns)."""
    import importlib

    for mod in ("auvtrack.reproduce.cli", "auvtrack.campaign.cli"):
        try:
            importlib.import_module(mod)
        except ModuleNotFoundError as e:
            if e.name not in (mod, mod.rsplit(".", 1)[0]):
                raise


def make_parser() -> Parser:
    _load_extensions()
    parser = Parser(prog="auvtrack", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for name, (add_arguments, _, help_text) in COMMANDS.items():
        add_arguments(sub.add_parser(name, help=help_text, description=help_text))
    return parser


def main(argv=None) -> int:
    warnings.showwarning = _warning_line
    try:
        args = make_parser().parse_args(argv)
        return COMMANDS[args.command][1](args)
    except (UsageError, ConfigError) as e:
        print(f"auvtrack: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("auvtrack: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # run the registry's module, not this __main__ copy
    from auvtrack.cli import main as _main

    sys.exit(_main())
