"""``auvtrack nmpc --scenario baseline-nmpc|FILE [--json] [--out DIR]``: one NMPC run."""
from __future__ import annotations

from pathlib import Path

from auvtrack.cli.common import notice_if_slow, output_dir, stdout

RESULT_FILES = ("timeseries.csv", "metrics.json", "figure.png")


def add_arguments(p) -> None:
    p.add_argument("--scenario", default="baseline-nmpc",
                   help="an NMPC scenario: built-in name (default baseline-nmpc) or FILE.toml "
                        "with [controller] kind = \"nmpc\"")
    p.add_argument("--out", type=Path, metavar="DIR",
                   help="write timeseries.csv, metrics.json, figure.png")
    p.add_argument("--json", action="store_true", help="print the metrics as JSON on stdout")


def record(scenario, config, result) -> dict:
    from dataclasses import asdict

    return {"scenario": scenario.name, "controller": {"kind": "nmpc", **asdict(config)},
            **result.metrics}


def run(args) -> int:
    from auvtrack.config import files as io
    from auvtrack.config.scenarios import load_nmpc_scenario
    from auvtrack.engine.nmpc_loop import run_nmpc
    from auvtrack.plotting.run import run_figure

    scenario, config = load_nmpc_scenario(args.scenario)
    out = output_dir(args.out, owned=lambda name: name in RESULT_FILES)
    with notice_if_slow("building the NMPC solver and compiling the plant kernel"):
        result = run_nmpc(scenario, config).result
    rec = record(scenario, config, result)
    if out is not None:
        io.replace_result_set(out, {
            "timeseries.csv": io.csv_text(result.table()).encode(),
            "metrics.json": io.to_json(rec).encode(),
            "figure.png": run_figure(result, title=f"{scenario.name} (NMPC): {result.verdict}")})
    if args.json:
        stdout().write(io.to_json(rec))
        return 0
    m = rec
    print(f"{scenario.name}: {m['verdict']} ({m['reason']})")
    if m["rms_error_y_L"] is not None:
        print(f"  RMS error y {m['rms_error_y_L']:.4g} L, psi {m['rms_error_psi_deg']:.4g} deg; "
              f"largest rudder command {m['max_abs_rudder_cmd_deg']:.4g} deg")
    if m["solves"]:
        print(f"  {m['solves']} solves: median {m['solve_time_median_ms']:.3g} ms, 99th "
              f"percentile {m['solve_time_p99_ms']:.3g} ms, against a control period of "
              f"{m['control_period_T']:g} T; IPOPT status {m['solver_statuses']}")
    if out is not None:
        print(f"  wrote {out}/timeseries.csv, metrics.json, figure.png")
    return 0
