"""``auvtrack feasibility --scenario NAME|FILE [--json] [--out DIR]``."""
from __future__ import annotations

import math
from pathlib import Path

from auvtrack.cli.common import UsageError, output_dir, stdout


def add_arguments(p) -> None:
    p.add_argument("--scenario", required=True, help="built-in name or FILE.toml")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key (repeatable)")
    p.add_argument("--limit", type=float, metavar="DEG",
                   help="rudder limit in deg (default: the scenario's, or 30 if unlimited)")
    p.add_argument("--window", type=float, default=5.0, metavar="T",
                   help="transient window from the initial state, in T (default 5)")
    p.add_argument("--json", action="store_true", help="print the numbers as JSON on stdout")
    p.add_argument("--out", type=Path, metavar="DIR",
                   help="write feasibility.json, demand.csv, demand.png, map.csv, map.png")


def _fmt(x, spec=".4g"):
    return "none" if x is None else format(x, spec)


RESULT_FILES = ("feasibility.json", "demand.csv", "demand.png", "map.csv", "map.png")


def write_files(out: Path, f, summary: dict) -> None:
    """The result set, replacing a previous one whole (never mixed with other files)."""
    from auvtrack.config import files as io
    from auvtrack.plotting.feasibility import demand_figure, map_figure
    from auvtrack.feasibility.maps import sine_map

    m = sine_map(f.scenario.vehicle.coefficients)
    grid = [{"amplitude_L": float(a), "omega_rad_per_T": float(w),
             "trajectory_max_rudder_deg": float(m.max_rudder_deg[i, j])}
            for i, a in enumerate(m.amplitudes_L) for j, w in enumerate(m.omegas)]
    files = {
        "feasibility.json": io.to_json(summary).encode(),
        "demand.csv": io.csv_text({"t_T": f.t, "trajectory_delta_s_deg": f.stern_deg,
                                   "trajectory_delta_b_deg": f.bow_deg}).encode(),
        "demand.png": demand_figure(f),
        "map.csv": io.csv_rows_text(grid).encode(),
        "map.png": map_figure(m, f.limit_deg),
    }
    io.replace_result_set(out, files)


def run(args) -> int:
    from auvtrack.config import files as io
    from auvtrack.config.scenarios import load_scenario
    from auvtrack.feasibility.analysis import analyse

    if args.limit is not None and not (math.isfinite(args.limit) and args.limit > 0):
        raise UsageError(f"--limit: must be a positive number of degrees, got {args.limit!r}")
    if not (math.isfinite(args.window) and args.window > 0):
        raise UsageError(f"--window: must be a positive time in T, got {args.window!r}")
    scenario = load_scenario(args.scenario, args.set)
    out = output_dir(args.out, owned=RESULT_FILES.__contains__)
    f = analyse(scenario, args.limit, args.window)
    summary = f.summary()
    if out is not None:
        write_files(out, f, summary)
    if args.json:
        stdout().write(io.to_json(summary))
        return 0
    s = summary
    print(f"{scenario.name}: rudder limit {s['rudder_limit_deg']:g} deg "
          f"({s['rudder_limit_source']})")
    print(f"  trajectory only: stern {s['trajectory_max_stern_deg']:.4g} deg at t = "
          f"{s['trajectory_max_stern_t_T']:.4g} T, bow {s['trajectory_max_bow_deg']:.4g} deg at "
          f"t = {s['trajectory_max_bow_t_T']:.4g} T (over {s['window_T']:g} T)")
    print(f"  time_scale {_fmt(s['time_scale'])} (smallest stretch t -> t/s within the limit)")
    print(f"  transient from the initial state ({s['transient_window_T']:g} T, design model, "
          f"no disturbances): stern {s['transient_max_stern_deg']:.4g} deg at "
          f"{s['transient_max_stern_t_T']:.4g} T, bow {s['transient_max_bow_deg']:.4g} deg at "
          f"{s['transient_max_bow_t_T']:.4g} T ({s['transient_verdict']})")
    print(f"  {s['diagnosis']}")
    speeds = ", ".join(f"{r['forward_speed_U']:g} U: {r['trajectory_max_rudder_deg']:.4g} deg"
                       for r in s["slow_down"])
    print(f"  same path at lower forward speed: {speeds} "
          f"({'helps' if s['slow_down_helps'] else 'does not help'})")
    if out is not None:
        print(f"  wrote {out}/feasibility.json, demand.csv, demand.png, map.csv, map.png")
    return 0
