"""Tuning speed: a study of 50 candidates x 200 runs of 20 T against the same work as one
plain campaign.

* the study: ``tune`` of ``montecarlo-physical-computed-torque`` (``settings.t_final=20``)
  over controller.lambda.0 and controller.lambda.1, 50 candidates of 200 runs each (10,000
  runs of 20,000 RK4 steps), no verification, nothing written;
* the baseline, measured in the same run: 10,000 runs of the same spec as one campaign
  (``run_campaign`` on all cores, series off as in the study, writing its results).

Prints each wall time with the load average beside it, the ratio study / campaign and the
study's time against the 2 minutes of the goal (2 cores). The machine is assumed otherwise
idle: with other work on it both figures grow, the ratio much less.

Usage: python bench/bench_tune.py [--candidates 50] [--runs 200] [--quick]
(``--quick``: 6 candidates of 20 runs of 2 T: checks the script, measures nothing.)
"""
from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
import warnings

from auvtrack import load_spec, run_campaign
from auvtrack.tuning import evaluate, tune, with_overrides

SPEC = "montecarlo-physical-computed-torque"
GAINS = ["controller.lambda.0=0.3:8:log", "controller.lambda.1=0.3:8:log"]
GOAL_S = 120.0


def load() -> str:
    return "load average " + ", ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--candidates", type=int, default=50)
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--t-final", type=float, default=20.0)
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    if a.quick:
        a.candidates, a.runs, a.t_final = 6, 20, 2.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec = with_overrides(load_spec(SPEC), [f"settings.t_final={a.t_final:g}"])
        evaluate(spec, {}, runs=4)  # the kernels loaded (compiled once per machine) first
    total = a.candidates * a.runs
    print(f"{SPEC}, {a.t_final:g} T (dt = {spec.base.settings.dt:g}), {os.cpu_count()} cores")
    print(f"start: {load()}")
    t0 = time.perf_counter()
    study = tune(spec, GAINS, "tail_rms_error_y_L:cvar95", max_failure_rate=0.05,
                 candidates=a.candidates, runs=a.runs, verify_runs=0, progress=False)
    t_study = time.perf_counter() - t0
    print(f"study: {a.candidates} candidates x {a.runs} runs = {total:,} runs in "
          f"{t_study:.1f} s ({1e3 * t_study / a.candidates:.0f} ms a candidate); {load()}")
    b = study.best
    print(f"  best {', '.join(f'{k} = {v:.3g}' for k, v in b.gains.items())}: "
          f"{b.failures}/{b.runs} failed")
    folder = tempfile.mkdtemp(prefix="bench-tune-")
    try:
        campaign = spec.with_options(runs=total)
        data = dict(campaign.data, series_interval_T=0.0)
        from auvtrack.config.spec import from_data

        campaign = from_data(data, campaign.label, total, campaign.chunk_runs)
        t0 = time.perf_counter()
        run_campaign(campaign, os.path.join(folder, "c"), progress=False)
        t_campaign = time.perf_counter() - t0
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    print(f"baseline: one campaign of the same {total:,} runs in {t_campaign:.1f} s; {load()}")
    print(f"ratio study / campaign: {t_study / t_campaign:.2f}")
    print(f"study against the goal of {GOAL_S:.0f} s: {t_study:.1f} s "
          f"({'within' if t_study <= GOAL_S else 'over'} it)")


if __name__ == "__main__":
    main()
