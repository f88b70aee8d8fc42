"""Campaign speed: the batch engine against the single-run kernel, and 10,000 runs.

Prints (as a Markdown table, for the README):

* the cost of one RK4 step, single run (``simulate``) and in a batch on one thread;
* the parallel efficiency of the batch on all cores (T_1 / (n · T_n));
* linearity of the cost in the number of runs and in the number of steps;
* 10,000 runs of the seed's adaptive scenario (20 T, dt = 1e-3) with ``simulate_batch``,
  and as a Monte Carlo campaign (``montecarlo-adaptive``, writing its results).

Usage: python bench/bench_campaign.py [--runs 10000] [--no-campaign]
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

from auvtrack.campaign import load_spec, run_campaign, simulate_batch
from auvtrack.scenarios import load_scenario
from auvtrack.simulate import simulate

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


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=10_000)
    p.add_argument("--no-campaign", action="store_true")
    args = p.parse_args()
    cores = numba.config.NUMBA_NUM_THREADS
    sc = adaptive()
    t0 = time.perf_counter()
    simulate(sc)
    simulate_batch([sc] * 2)
    print(f"compilation (or cache load): {time.perf_counter() - t0:.1f} s; "
          f"load average {os.getloadavg()[0]:.2f}; {cores} cores")

    single = per_step_single(sc)
    one = per_step_batch(sc, 100, 1)
    many = per_step_batch(sc, 100, cores)
    efficiency = one / (cores * many)
    short = adaptive(T_FINAL / 2)
    lin_n = best_of(lambda: simulate_batch([sc] * 100, workers=1)) / \
        best_of(lambda: simulate_batch([sc] * 50, workers=1))
    lin_t = best_of(lambda: simulate_batch([sc] * 50, workers=1)) / \
        best_of(lambda: simulate_batch([short] * 50, workers=1))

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
        ("cost of 100 runs / 50 runs", f"{lin_n:.2f}"),
        ("cost of 20 T / 10 T", f"{lin_t:.2f}"),
        (f"{args.runs:,} adaptive runs (20 T, dt = 1e-3), `simulate_batch`", f"{t_batch:.1f} s"),
    ]
    if not args.no_campaign:
        out = tempfile.mkdtemp(prefix="bench-campaign-")
        try:
            spec = load_spec("montecarlo-adaptive", runs=args.runs)
            t0 = time.perf_counter()
            r = run_campaign(spec, out, progress=None)
            t_campaign = time.perf_counter() - t0
        finally:
            shutil.rmtree(out, ignore_errors=True)
        rows.append((f"{args.runs:,}-run campaign `montecarlo-adaptive` (inputs drawn, "
                     "results written)", f"{t_campaign:.1f} s, "
                     f"{r.aggregate['failures']} failures"))
    print(f"\nload average after: {os.getloadavg()[0]:.2f}\n")
    print("| measure | value |\n| --- | --- |")
    for name, value in rows:
        print(f"| {name} | {value} |")


if __name__ == "__main__":
    main()
