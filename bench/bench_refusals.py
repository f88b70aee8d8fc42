"""How fast the command line refuses what it cannot do, against the work it spares.

Each refusal is timed warm (kernels compiled, best of several repeats) beside a baseline
measured in the same run, and given as a ratio, with the load average beside each figure:

1. ``auvtrack run`` of the seed's §4.1 scenario over 200 T with an ``--out`` that cannot
   be created (/proc takes no new folder): refused before simulating; the baseline is the
   same command with an ``--out`` it can write (simulation, files and figure: what a
   refusal at the end would cost; target: ratio <= 0.1), and, beside it, ``simulate`` of
   those 200 T alone;
2. ``auvtrack montecarlo`` of 100,000,000,000 runs (more than 30 days even at 100 ns a
   step): refused before any input is drawn; the baseline is the smallest campaign of the
   same spec, one chunk of 8 runs (target: ratio <= 0.2).

The unit tests check only that nothing is simulated or drawn before these refusals
(tests/test_cli.py, tests/test_campaign.py); the speed is measured here.

Usage: python bench/bench_refusals.py [--quick] [--json FILE]
"""
from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import tempfile
from pathlib import Path

from bench_kernel import best_of  # bench/ is on the path of a script run from it

SPEC = """
name = "refusal"
scenario = "seed-ct-dist10"
set = ["settings.t_final=2"]
runs = 24
seed = 7
chunk_runs = 8
series_interval_T = 0.5

[failure]
tail_max_error_y_L = 0.05

[uncertain]
coefficients.Y_v = {dist = "normal", rel_std = 0.2}
u = {dist = "uniform", low = 0.8, high = 1.2}
disturbance.fraction = {dist = "uniform", low = 0.0, high = 0.6}
initial.psi_deg = {dist = "normal", mean = 30.0, std = 10.0}
"""


def load() -> str:
    return f"{os.getloadavg()[0]:.2f}"


def quiet_main(argv) -> int:
    """``auvtrack ARGV`` in this process, its output swallowed; the exit status."""
    from auvtrack.cli import main
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        return main([str(a) for a in argv])


def run_refusal(repeats: int) -> dict:
    from auvtrack.config.scenarios import load_scenario
    from auvtrack.engine.simulate import simulate

    sets = ["--set", "settings.t_final=200"]
    refused = ["run", "--scenario", "seed-ct", *sets, "--out", "/proc/auvtrack-out"]
    assert quiet_main(refused) == 2, "the run was not refused"
    sc = load_scenario("seed-ct", ["settings.t_final=200"])
    simulate(load_scenario("seed-ct", ["settings.t_final=0.01"]))  # compiled (or cached)
    with tempfile.TemporaryDirectory(prefix="auvtrack-bench-") as tmp:
        counter = iter(range(10**6))

        def whole_command():
            out = Path(tmp) / f"run{next(counter)}"
            assert quiet_main(["run", "--scenario", "seed-ct", *sets, "--out", out]) == 0

        whole_command()  # matplotlib imported
        row = {"load_before": load()}
        row["refusal_s"] = best_of(lambda: quiet_main(refused), repeats)
        row["load_refusal"] = load()
        row["baseline_s"] = best_of(whole_command, max(1, repeats // 3))
        row["load_baseline"] = load()
        row["simulate_s"] = best_of(lambda: simulate(sc), max(1, repeats // 3))
        row["load_simulate"] = load()
    row["ratio"] = row["refusal_s"] / row["baseline_s"]
    row["ratio_simulate"] = row["refusal_s"] / row["simulate_s"]
    return row


def campaign_refusal(repeats: int) -> dict:
    with tempfile.TemporaryDirectory(prefix="auvtrack-bench-") as tmp:
        spec = Path(tmp) / "spec.toml"
        spec.write_text(SPEC)
        refused = ["montecarlo", spec, "--runs", "100000000000", "--out", Path(tmp) / "never"]
        assert quiet_main(refused) == 2, "the campaign was not refused"
        counter = iter(range(10**6))

        def one_chunk():
            out = Path(tmp) / f"mc{next(counter)}"
            assert quiet_main(["montecarlo", spec, "--runs", "8", "--out", out,
                               "--no-progress", "--workers", "1"]) == 0

        one_chunk()  # compiled (or cached)
        row = {"load_before": load()}
        row["refusal_s"] = best_of(lambda: quiet_main(refused), repeats)
        row["load_refusal"] = load()
        row["baseline_s"] = best_of(one_chunk, max(1, repeats // 3))
        row["load_baseline"] = load()
    row["ratio"] = row["refusal_s"] / row["baseline_s"]
    return row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    ap.add_argument("--json", type=Path, help="also write the figures as JSON")
    args = ap.parse_args()
    repeats = 3 if args.quick else 9
    print(f"load average {load()}; {os.cpu_count()} cores", flush=True)
    rows = {"run_out_refused": run_refusal(repeats),
            "campaign_too_long_refused": campaign_refusal(repeats)}
    labels = {
        "run_out_refused": (("`run` of 200 T with an --out that cannot be created, refused / "
                             "the same command writing its files"), "<= 0.1"),
        "campaign_too_long_refused": (("`montecarlo` of 10^11 runs, refused / one chunk (8 "
                                       "runs of 2 T) of the same spec"), "<= 0.2"),
    }
    print("\n| measure | figure | target | load avg (before, refusal, baseline) |")
    print("| --- | --- | --- | --- |")
    for key, r in rows.items():
        name, target = labels[key]
        print(f"| {name} | {r['refusal_s'] * 1e3:.1f} ms / {r['baseline_s'] * 1e3:.0f} ms = "
              f"**{r['ratio']:.3f}** | {target} | {r['load_before']}, {r['load_refusal']}, "
              f"{r['load_baseline']} |")
    r = rows["run_out_refused"]
    print(f"\n(the refused `run` / `simulate` of its 200 T alone: {r['refusal_s'] * 1e3:.1f} ms / "
          f"{r['simulate_s'] * 1e3:.0f} ms = {r['ratio_simulate']:.3f}, load {r['load_simulate']})")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
