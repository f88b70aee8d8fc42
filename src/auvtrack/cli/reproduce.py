"""``auvtrack reproduce --out DIR [--only PARTS]``: the seed's §4, written as a report."""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

from auvtrack.cli.common import UsageError, inputs_checked, output_dir
from auvtrack.reproduce.pipeline import PARTS, owned_by_a_reproduction

PART_NAMES = tuple(PARTS)


def add_arguments(p) -> None:
    p.add_argument("--out", type=Path, required=True, metavar="DIR",
                   help="directory for report.html, report.md, CSV and PNG files")
    p.add_argument("--only", metavar="PARTS",
                   help=f"comma-separated subset of: {','.join(PART_NAMES)} (default: all)")
    p.add_argument("--lambdas", metavar="L1,L2,...",
                   help="λ1 = λ2 values for Table 2 and the saturation curve (default 1,2,3)")
    p.add_argument("--tol", type=float, metavar="TOL",
                   help="Table 2 bisection tolerance: final bracket width (default 1e-6)")
    p.add_argument("--horizon", type=float, metavar="T",
                   help="Table 2 run length in T = L/U (default 10)")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True,
                   help="progress lines on stderr (default: on)")
    p.add_argument("--quiet", dest="progress", action="store_false",
                   help="the same as --no-progress")


def parse_only(text: str | None) -> tuple[str, ...] | None:
    if text is None:
        return None
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    bad = [n for n in names if n not in PART_NAMES]
    if bad or not names:
        raise UsageError(f"--only: unknown part {bad[0] if bad else text!r} "
                         f"(choose from {', '.join(PART_NAMES)})")
    return names


def parse_lambdas(text: str | None) -> tuple[float, ...] | None:
    if text is None:
        return None
    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise UsageError(f"--lambdas: expected comma-separated numbers, got {text!r}") from None
    if not values or not all(math.isfinite(v) and v > 0 for v in values):
        raise UsageError(f"--lambdas: every value must be a positive number, got {text!r}")
    return values


def table2_changes(args, base) -> dict:
    changes = {}
    if args.tol is not None:
        if not (math.isfinite(args.tol) and 0 < args.tol < base.omega_hi - base.omega_lo):
            raise UsageError(f"--tol: must be a positive number below the bracket width "
                             f"{base.omega_hi - base.omega_lo:g}, got {args.tol!r}")
        changes["tol"] = args.tol
    if args.horizon is not None:
        steps = args.horizon / base.dt_T if math.isfinite(args.horizon) else math.nan
        if not (args.horizon > 0 and abs(steps - round(steps)) < 1e-9 and steps >= 1):
            raise UsageError(f"--horizon: must be a positive multiple of dt = {base.dt_T:g} T, "
                             f"got {args.horizon!r}")
        changes["horizon_T"] = args.horizon
    return changes


def build_options(args):
    from auvtrack.reproduce.options import ReproduceOptions

    opts = ReproduceOptions()
    t2 = table2_changes(args, opts.table2)
    lambdas = parse_lambdas(args.lambdas)
    if lambdas:
        t2["lambdas"] = lambdas
        curve = dataclasses.replace(opts.saturation.curve, lambdas=lambdas)
        sat = dataclasses.replace(opts.saturation, curve=curve)
        opts = dataclasses.replace(opts, saturation=sat)
    return dataclasses.replace(opts, table2=dataclasses.replace(opts.table2, **t2))


def run(args) -> int:
    import logging

    from auvtrack.reproduce.pipeline import reproduce
    from auvtrack.engine.progress import LOG, Parts, stderr_handler

    only = parse_only(args.only)
    options = build_options(args)
    replaced = args.out.is_dir() and any(args.out.iterdir())
    output_dir(args.out, owned=owned_by_a_reproduction(args.out))  # before any computing
    inputs_checked()
    handler = stderr_handler(sys.stderr)
    LOG.addHandler(handler)
    LOG.setLevel(logging.INFO)
    LOG.propagate = False
    try:
        progress = Parts(enabled=args.progress)
        files = reproduce(args.out, only, options, progress)
        progress.note(f"{'replaced the previous reproduction in' if replaced else 'wrote'} "
                      f"{args.out}: {len(files)} files")
    finally:
        LOG.removeHandler(handler)
    print(args.out / "report.html")
    return 0
