"""Campaign speed: the batch engine against the single-run kernel, and 10,000 runs.

Prints (as a Markdown table, for the performance page of the docs):

* the cost of one RK4 step, single run (``simulate``) and in a batch on one thread;
* the parallel efficiency of the batch on all cores (T_1 / (n · T_n));
* linearity of the cost in the number of runs and in the number of steps;
* 10,000 runs of the seed's adaptive scenario (20 T, dt = 1e-3) with ``simulate_batch``,
  and as a Monte Carlo campaign (``montecarlo-adaptive``, writing its results; the batch
  timed before and after it).

Usage: python bench/bench_campaign.py [--runs 10000] [--no-campaign | --campaign-only] [--quick]
(``--quick``: 1 T runs, batches of 10 and at most 40 runs: checks the script, measures nothing.)
The same figures, with the other ratios of the batch engine, in bench/bench_kernel.py.
The machine is assumed otherwise idle: the load average is printed beside the figures.
"""
from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
import warnings

import numba
import numpy as np

from auvtrack import load_spec, run_campaign, simulate_batch
from auvtrack.config.spec import from_data
from auvtrack.config.scenarios import load_scenario
from auvtrack.engine.simulate import simulate

T_FINAL = 20.0


def adaptive(t_final: float = T_FINAL):
    """The seed's adaptive scenario (§4.2) over ``t_final``, nothing saved."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_scenario("seed-adaptive", [f"settings.t_final={t_final}",
                                               "settings.save_every=0"])


def best_of(fn, repeats: int = 3) -> float:
    """Shortest wall time of ``repeats`` calls (s)."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def per_step_single(sc) -> float:
    return best_of(lambda: simulate(sc), 5) / sc.settings.n_steps


def per_step_batch(sc, n: int, workers: int) -> float:
    return best_of(lambda: simulate_batch([sc] * n, workers=workers)) / (n * sc.settings.n_steps)


def campaign_against_batch(runs: int, t_final: float | None = None) -> list[tuple[str, str]]:
    """The ``montecarlo-adaptive`` campaign (inputs drawn and checked, sensor noise, series
    saved, NetCDF and summaries written, figure) against ``simulate_batch`` of the very
    same runs (their scenarios built beforehand, outside the timing), in one run. The batch
    is timed before and after the campaign and the campaign compared with their mean: on a
    machine shared with other work the kernel's speed drifts, and the two timings bracket it."""
    ids = np.arange(runs)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the seed's adaptive gains warn about SPR
        spec = load_spec("montecarlo-adaptive", runs=runs)
        if t_final is not None:  # --quick: the spec's runs, shortened
            data = {**spec.data, "set": [*spec.data.get("set", []),
                                         f"settings.t_final={t_final}"]}
            spec = from_data(data, spec.label, runs)
        scenarios = spec.scenarios(ids)
    simulate_batch(scenarios[:4], save_every=spec.save_every, run_ids=ids[:4])  # compiled

    def batch() -> float:
        t0 = time.perf_counter()
        simulate_batch(scenarios, save_every=spec.save_every, run_ids=ids)
        return time.perf_counter() - t0

    before = os.getloadavg()[0]
    t_before = batch()
    out = tempfile.mkdtemp(prefix="bench-campaign-")
    try:
        t0 = time.perf_counter()
        r = run_campaign(spec, out, progress=False)
        t_campaign = time.perf_counter() - t0
    finally:
        shutil.rmtree(out, ignore_errors=True)
    t_after = batch()
    after = os.getloadavg()[0]
    t_batch = 0.5 * (t_before + t_after)
    return [(f"the same {runs:,} runs, `simulate_batch` (series saved every 0.5 T)",
             f"{t_batch:.1f} s (mean of {t_before:.1f} s before and {t_after:.1f} s after "
             "the campaign)"),
            (f"{runs:,}-run campaign `montecarlo-adaptive` (inputs drawn, noise, series "
             "saved, NetCDF written)", f"{t_campaign:.1f} s, {r.aggregate['failures']} "
             f"failures: **{t_campaign / t_batch:.2f}x** the batch (target 1.2x; load "
             f"average {before:.2f} before, {after:.2f} after)"),
            ("campaign time beyond the batch's, per run",
             f"{(t_campaign - t_batch) / runs * 1e6:.0f} µs")]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=10_000)
    p.add_argument("--no-campaign", action="store_true")
    p.add_argument("--campaign-only", action="store_true",
                   help="only the campaign against the batch of the same runs")
    p.add_argument("--quick", action="store_true", help="tiny sizes: checks the script runs")
    args = p.parse_args()
    if args.quick:
        args.runs = min(args.runs, 40)
    if args.campaign_only:
        rows = campaign_against_batch(args.runs, 1.0 if args.quick else None)
        print("| measure | value |\n| --- | --- |")
        for name, value in rows:
            print(f"| {name} | {value} |")
        return
    cores = numba.config.NUMBA_NUM_THREADS
    t_final, n = (1.0, 10) if args.quick else (T_FINAL, 100)
    sc = adaptive(t_final)
    t0 = time.perf_counter()
    simulate(sc)
    simulate_batch([sc] * 2)
    print(f"compilation (or cache load): {time.perf_counter() - t0:.1f} s; "
          f"load average {os.getloadavg()[0]:.2f}; {cores} cores")

    single = per_step_single(sc)
    one = per_step_batch(sc, n, 1)
    many = per_step_batch(sc, n, cores)
    efficiency = one / (cores * many)
    short = adaptive(t_final / 2)
    lin_n = best_of(lambda: simulate_batch([sc] * n, workers=1)) / \
        best_of(lambda: simulate_batch([sc] * (n // 2), workers=1))
    lin_t = best_of(lambda: simulate_batch([sc] * (n // 2), workers=1)) / \
        best_of(lambda: simulate_batch([short] * (n // 2), workers=1))

    scenarios = [sc] * args.runs
    t0 = time.perf_counter()
    batch = simulate_batch(scenarios)
    t_batch = time.perf_counter() - t0
    assert all(m["verdict"] == "stable" for m in batch.metrics)

    rows = [
        ("RK4 step, single run (`simulate`)", f"{single * 1e9:.0f} ns"),
        ("RK4 step in a batch, 1 thread", f"{one * 1e9:.0f} ns ({one / single:.2f}x single)"),
        (f"RK4 step in a batch, {cores} threads (wall / runs)", f"{many * 1e9:.0f} ns"),
        (f"parallel efficiency on {cores} cores", f"{100 * efficiency:.0f} %"),
        (f"cost of {n} runs / {n // 2} runs", f"{lin_n:.2f}"),
        (f"cost of {t_final:g} T / {t_final / 2:g} T", f"{lin_t:.2f}"),
        (f"{args.runs:,} adaptive runs ({t_final:g} T, dt = 1e-3), `simulate_batch`",
         f"{t_batch:.1f} s"),
    ]
    if not args.no_campaign:
        rows += campaign_against_batch(args.runs, 1.0 if args.quick else None)
    print(f"\nload average after: {os.getloadavg()[0]:.2f}\n")
    print("| measure | value |\n| --- | --- |")
    for name, value in rows:
        print(f"| {name} | {value} |")


if __name__ == "__main__":
    main()
