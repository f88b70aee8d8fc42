"""``auvtrack run``: simulate one scenario (its law, or a plain-Python law in its place)."""
from __future__ import annotations

import math
import os
from pathlib import Path

from auvtrack.cli.common import (UsageError, inputs_checked, notice_if_slow, output_dir,
                                 outputs_apart, run_progress, stdout)


def add_arguments(p):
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
    p.add_argument("--rosbag", type=Path, metavar="DIR",
                   help="also write the run as a rosbag2 (MCAP) in DIR: one message per saved "
                        "sample on the auvtrack topics (needs the ros extra)")


RUN_FILES = ("timeseries.csv", "metrics.json", "figure.png", "updates.csv")


def run_record(result, units: str = "normalized") -> dict:
    """What metrics.json (and ``run --json``) holds: the metrics (in ``units``), the verdict,
    and where they came from (versions, noise stream, hash of the scenario as run)."""
    from auvtrack.model import units as si
    from auvtrack.config.provenance import content_hash, provenance
    from auvtrack.config.scenarios import canonical_text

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
    from auvtrack.config import files as io
    from auvtrack.model import units as si
    from auvtrack.plotting.run import run_figure

    table = si.columns(result.table(), result.scenario.vehicle, units)
    files = {"timeseries.csv": io.csv_text(table).encode(),
             "metrics.json": io.to_json(run_record(result, units)).encode(),
             "figure.png": run_figure(result, _title(result))}
    if hasattr(result, "updates_table"):  # a law on the estimate: the filter's updates
        files["updates.csv"] = io.csv_text(si.columns(result.updates_table(),
                                                      result.scenario.vehicle, units)).encode()
    return io.replace_result_set(out_dir, files)


def _title(result) -> str | None:
    """The figure's title when it is not the default (a Python law in place of the
    scenario's controller says so)."""
    law = result.scenario.controller
    if law.kind != "python":
        return None
    return f"{result.scenario.name}: {result.metrics['verdict']}\n{law.describe()}"


def _fmt(value, spec=".4g") -> str:
    return "n/a" if value is None or not math.isfinite(value) else format(value, spec)


def run(args) -> int:
    from auvtrack.config import files as io
    from auvtrack.config.scenarios import load_scenario
    from auvtrack.engine.entry import simulate

    scenario = load_scenario(args.scenario, args.set)
    python_law = _python_law(args.python_law, scenario) if args.python_law else None
    outputs_apart(args.out, {"--animate": args.animate})  # before any folder is made
    out = output_dir(args.out, owned=RUN_FILES.__contains__)
    if args.animate is not None:
        from auvtrack.plotting.run import animation_format

        try:
            animation_format(args.animate)
        except ValueError as e:
            raise UsageError(str(e)) from None
        if scenario.settings.save_every == 0:
            raise UsageError("--animate needs saved samples (settings.save_every > 0)")
        output_dir(args.animate.parent, "--animate", files=(args.animate.name,))
    if args.rosbag is not None:
        _check_rosbag(args.rosbag, scenario)
    inputs_checked()
    with run_progress() as progress:
        if python_law is None:
            result = simulate(scenario, progress=progress)
        else:
            result = _run_python_law(scenario, python_law, progress)
    units = args.units or scenario.settings.units
    # the animation is drawn (into a staging file) before any result is written: a run that
    # cannot be animated writes nothing
    staged = _stage_animation(result, args.animate) if args.animate is not None else None
    try:
        replaced = write_run_files(out, result, units) if out is not None else False
        if staged is not None:
            frames, part = staged
            os.replace(part, args.animate)
            staged = None
    finally:
        if staged is not None:
            Path(staged[1]).unlink(missing_ok=True)
    if args.rosbag is not None:
        from auvtrack.config.rosbag import write_result_bag

        write_result_bag(result, args.rosbag)
    m = result.metrics
    sat = m["saturated_fraction"]
    if args.json:
        stdout().write(io.to_json(run_record(result, units)))
        return 0
    ey, eym, ly = "rms_error_y_L", "max_error_y_L", "L"
    if units == "si":
        from auvtrack.model import units as si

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
    if args.rosbag is not None:
        print(f"  wrote the rosbag2 {args.rosbag} ({len(result.t)} samples)")
    return 0


def _check_rosbag(path: Path, scenario) -> None:
    """--rosbag DIR before the run: rosbags importable, a new folder or an earlier bag,
    samples to write."""
    from auvtrack.config.rosbag import is_bag, require_rosbags

    require_rosbags()
    if path.exists() and not is_bag(path):
        raise UsageError(f"--rosbag {path}: exists and is not a rosbag2 folder (give a new "
                         "folder; an earlier bag is replaced whole)")
    if scenario.settings.save_every == 0:
        raise UsageError("--rosbag needs saved samples (settings.save_every > 0)")


def _stage_animation(result, path: Path) -> tuple[int, Path]:
    """(frames, staging file) of the run's animation, drawn beside ``path`` under a
    temporary name (renamed over ``path`` once the run's files are written)."""
    import tempfile

    from auvtrack.plotting.run import animate

    if len(result.t) == 0:
        m = result.metrics
        raise UsageError(f"--animate {path}: the run ended before its first saved sample "
                         f"({m['verdict']}: {m['reason']}); nothing to animate, nothing was "
                         "written")
    fd, part = tempfile.mkstemp(prefix=f".{path.name}.", suffix=f".part{path.suffix}",
                                dir=path.parent if str(path.parent) else ".")
    os.close(fd)
    try:
        with notice_if_slow(f"drawing the animation into {path}"):
            frames = animate(result, Path(part))
    except BaseException as e:
        Path(part).unlink(missing_ok=True)
        if isinstance(e, ValueError):
            raise UsageError(str(e)) from None
        raise
    return frames, Path(part)


def _python_law(target: str, scenario):
    """(law guarded to fail in one line, source, sha256) of ``--python-law``, checked with
    the scenario before anything is written."""
    from auvtrack.control.python_law import GuardedLaw, load_python_law
    from auvtrack.engine.python_loop import python_scenario

    law, source, digest = load_python_law(target)
    law = GuardedLaw(law, f"--python-law {source}")
    try:
        python_scenario(scenario, law)
    except ValueError as e:
        raise UsageError(f"--python-law {source}: {e}") from None
    return law, source, digest


def _run_python_law(scenario, python_law, progress):
    from auvtrack.control.python_law import LawError
    from auvtrack.engine.entry import simulate_python

    law, source, digest = python_law
    try:
        return simulate_python(scenario, law, progress=progress, source=source,
                               source_sha256=digest)
    except LawError as e:
        text = str(e)
        raise UsageError(text if text.startswith("--python-law") else
                         f"--python-law {source}: {text}") from None
