"""``auvtrack montecarlo`` and ``auvtrack sweep``."""
from __future__ import annotations

import argparse
import shlex
from pathlib import Path

from auvtrack.cli import common as cli
from auvtrack.cli.run import RUN_FILES, write_run_files
from auvtrack.config import files as io
from auvtrack.schema import ConfigError

EXIT_DISK_FULL = cli.EXIT_DISK_FULL


_count, _seed = cli.whole_number(1), cli.whole_number(0)


def add_montecarlo(p):
    p.add_argument("spec", help="campaign spec (TOML), or a shipped spec's name")
    p.add_argument("--runs", type=_count, help="number of runs (default: the spec's)")
    p.add_argument("--seed", type=_seed, help="seed (default: the spec's)")
    p.add_argument("--workers", type=_count,
                   help="threads here (default: all cores); with --scheduler local, processes")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run the chunks on a Dask cluster (tcp://HOST:PORT), or 'local' for a "
                        "LocalCluster on this machine")
    p.add_argument("--task-threads", type=_count, default=1,
                   help="threads per Dask task (default 1)")
    p.add_argument("--chunk-runs", type=_count, help="runs per results chunk")
    p.add_argument("--out", type=Path, help="results directory (default: NAME-results)")
    p.add_argument("--replay", type=_seed, metavar="RUN",
                   help="simulate run RUN again with its time series, into OUT/replay-RUN")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="force the progress bar on or off (default: on a terminal)")
    _add_units(p)


def _add_units(p):
    p.add_argument("--units", choices=("normalized", "si"), default=None,
                   help="units of the output files (default: the scenario's settings.units); "
                        "si: s, m, m/s, deg/s with the unit in each name")


def _resume_hint(args, out: Path) -> str:
    parts = ["auvtrack", "montecarlo", args.spec, "--out", str(out)]
    for flag in ("runs", "seed", "chunk_runs", "units"):
        if getattr(args, flag) is not None:
            parts += [f"--{flag.replace('_', '-')}", str(getattr(args, flag))]
    return " ".join(shlex.quote(p) for p in parts)


def _print_aggregate(a: dict, out: Path, result) -> None:
    lo, hi = a["failure_rate_ci95"]
    print(f"{a['campaign']}: {a['runs']} runs, {a['failures']} failed: failure rate "
          f"{100 * a['failure_rate']:.3g} % (95 % CI {100 * lo:.3g} .. {100 * hi:.3g} %)")
    perf = a["performance_over_non_failed_runs"]
    y = "rms_error_y_m" if a.get("units") == "si" else "rms_error_y_L"
    for name in (y, "rms_error_psi_deg", "max_abs_rudder_cmd_deg"):
        q = perf[name]
        if q["n"]:
            print(f"  {name}: median {q['q50']:.4g}, 5-95 % {q['q05']:.4g} .. {q['q95']:.4g}, "
                  f"CVaR95 {q['cvar95']:.4g}")
    for d in a["failure_drivers"][:3]:
        print(f"  failure driver {d['input']}: strength {d['strength']:.3g}" if d["strength"]
              is not None else f"  failure driver {d['input']}: undetermined")
    print(f"  computed {result.computed_chunks} chunks, reused {result.reused_chunks}; "
          f"wrote {out}/results.nc, summary.csv, aggregate.json, figure.png")


def montecarlo(args) -> int:
    from auvtrack.campaign.run import replay, run_campaign
    from auvtrack.config.spec import load_spec

    spec = load_spec(args.spec, runs=args.runs, seed=args.seed, chunk_runs=args.chunk_runs)
    if args.replay is None:  # a replay is one run, flown on the estimate
        from auvtrack.engine.simulate import refuse_estimator

        refuse_estimator(spec.base, "a campaign (auvtrack montecarlo)")
    out = args.out or Path(f"{spec.name}-results")
    cli._not_the_working_folder(out, "--out")  # the final files are swapped in with OUT
    try:  # before output_dir makes OUT: final files a killed run left half swapped
        io.recover_result_set(out)
    except OSError as e:
        raise cli.UsageError(f"--out {out}: cannot tidy the previous results "
                             f"({e.strerror or e})") from None
    out = cli.output_dir(out)
    if args.replay is not None:
        folder = cli.output_dir(out / f"replay-{args.replay}", owned=RUN_FILES.__contains__)
        result = replay(spec, args.replay)  # its scenario is named "NAME run RUN"
        write_run_files(folder, result, args.units or spec.base.settings.units)
        print(f"{spec.name} run {args.replay}: {result.verdict} ({result.metrics['reason']}); "
              f"wrote {folder}/timeseries.csv, metrics.json, figure.png")
        return 0
    from auvtrack.campaign.store import DiskFull

    def kept() -> str:
        if any((out / "chunks").glob("runs-*.nc")):
            return (f"finished chunks are kept in {out}/chunks. "
                    f"Resume with: {_resume_hint(args, out)}")
        return "no chunk had finished; nothing was kept (run the same command to start again)"

    cli.on_interrupt(kept)
    try:
        result = run_campaign(spec, out, workers=args.workers, scheduler=args.scheduler,
                              task_threads=args.task_threads, progress=args.progress,
                              units=args.units)
    except DiskFull as e:
        cli.print_error(f"{e}: {_resume_hint(args, out)}")
        return EXIT_DISK_FULL
    except ValueError as e:
        if isinstance(e, ConfigError):
            raise
        raise cli.UsageError(str(e)) from None
    _print_aggregate(result.aggregate, out, result)
    return 0


def add_sweep(p):
    p.add_argument("--scenario", required=True, help="built-in name or FILE.toml")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key (repeatable)")
    p.add_argument("--x", required=True, metavar="KEY=START:STOP:N",
                   help="first axis, e.g. controller.lambda=1:10:19 (or KEY=V1,V2,...)")
    p.add_argument("--y", metavar="KEY=START:STOP:N", help="second axis (optional)")
    p.add_argument("--metric", default="tail_rms_error_y_L",
                   help="metric of the heatmap (default tail_rms_error_y_L; in SI also by "
                        "its SI name, tail_rms_error_y_m)")
    p.add_argument("--workers", type=_count, help="threads (default: all cores)")
    p.add_argument("--out", type=Path, help="directory (default: sweep-SCENARIO)")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="force the progress bar on or off (default: on a terminal)")
    _add_units(p)


SWEEP_FILES = ("sweep.nc", "sweep.csv", "heatmap.png")


def sweep(args) -> int:
    from auvtrack.config.scenarios import load_scenario
    from auvtrack.campaign import si
    from auvtrack.plotting.campaign import sweep_figure
    from auvtrack.config.spec import METRIC_NAMES
    from auvtrack.campaign.store import DiskFull, disk_full_is_one_line, uninterrupted
    from auvtrack.campaign.sweep import netcdf_bytes
    from auvtrack.campaign.sweep import parse_axis, sweep, sweep_columns

    base = load_scenario(args.scenario, args.set)
    units = args.units or base.settings.units
    named = {si.metric_name(m, base.vehicle, "si"): m for m in METRIC_NAMES}
    metric = named.get(args.metric, args.metric)
    if metric not in METRIC_NAMES:
        raise cli.UsageError(f"--metric {args.metric}: unknown "
                             f"(allowed: {', '.join(METRIC_NAMES)})")
    axes = [parse_axis(args.x, base, "--x")]
    if args.y:
        axes.append(parse_axis(args.y, base, "--y"))
    out = cli.output_dir(args.out or Path(f"sweep-{base.name}"),
                         owned=SWEEP_FILES.__contains__)
    cli.on_interrupt("the sweep wrote nothing (a sweep is run again whole)")
    try:
        ds = sweep(base, axes, workers=args.workers, progress=args.progress)
    except ValueError as e:
        if isinstance(e, ConfigError):
            raise
        raise cli.UsageError(str(e)) from None
    metric = si.metric_name(metric, base.vehicle, units)
    if units == "si":
        ds = si.sweep(ds, axes, base)
    ds.attrs.update(heatmap_metric=metric, units=units)
    title = f"{base.name}: {metric} (grey, x: not stable)"
    try:
        with disk_full_is_one_line(out), uninterrupted():
            files = {"sweep.nc": netcdf_bytes(ds),
                     "sweep.csv": io.csv_text(sweep_columns(ds)).encode(),
                     "heatmap.png": sweep_figure(ds, metric, title)}
            io.replace_result_set(out, files)  # the three swapped in at once
    except DiskFull:
        io.remove_created(cli._CREATED)
        cli.print_error(f"the disk is full at {out}: the sweep's files were not all written "
                        "(none is partial); free some space and run it again")
        return EXIT_DISK_FULL
    stable = ds["stable"].values
    print(f"{base.name}: {int(stable.sum())} of {stable.size} grid points stable; "
          f"wrote {out}/{', '.join(SWEEP_FILES)}")
    return 0
