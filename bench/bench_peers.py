"""auvtrack's batch engine against the peers a performance-minded user would pick for many
runs of one ODE: JAX (``vmap`` over a ``lax.scan`` RK4, float64, jit-compiled by XLA) and
C with the runs side by side (bench/closed_loop_batch.c, gcc -O3, one core).

The same loop everywhere: the seed's §4.1 computed torque (λ = 5, y_d = 2 sin t,
ψ_d = cos 2t), runs differing in their initial heading (30° + 0.01° i), dt = 1e-3, 10 T.
auvtrack and JAX run on all cores; results are checked against each other (final y, ψ).

Usage: python bench/bench_peers.py [--runs 2000] [--steps 10000]   (needs the `bench` extra)
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from bench_kernel import best_of, c_side_by_side, scenario, spread  # noqa: E402
from jax_loop import jax_loop  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=2000)
    p.add_argument("--steps", type=int, default=10_000)
    args = p.parse_args()
    import numba
    from auvtrack.engine.batch import simulate_batch

    load0 = os.getloadavg()[0]
    dt, n, steps = 1e-3, args.runs, args.steps
    scs = spread(scenario("seed-ct", steps * dt), n)
    simulate_batch(scs[:2], save_every=steps)
    t_ours = best_of(lambda: simulate_batch(scs, save_every=steps))
    cpu_ours = best_of(lambda: simulate_batch(scs, save_every=steps), clock=time.process_time)
    ours = simulate_batch(scs, save_every=steps)
    f = jax_loop(n, steps, dt)
    psi0 = np.radians(30.0 + 0.01 * np.arange(n))
    final = np.asarray(f(psi0).block_until_ready())  # compile
    t_jax = best_of(lambda: f(psi0).block_until_ready())
    cpu_jax = best_of(lambda: f(psi0).block_until_ready(), clock=time.process_time)
    ours_final = np.array([ours.result(i).plant_states[-1, :5] for i in (0, n - 1)])
    err = np.max(np.abs(final[[0, n - 1]] - ours_final))
    assert err < 1e-9, f"JAX and auvtrack disagree by {err:.2e}"
    c_ns = c_side_by_side(64, steps)
    per = lambda s: s / (n * steps) * 1e9  # noqa: E731
    cores = numba.config.NUMBA_NUM_THREADS
    print(f"\nload average before {load0:.2f}, after {os.getloadavg()[0]:.2f}; {cores} cores; "
          f"{n} runs x {steps} steps; final states agree to {err:.1e}\n")
    print("| ns per run-step | wall | CPU (all threads) |\n| --- | --- | --- |")
    print(f"| auvtrack `simulate_batch`, {cores} threads | {per(t_ours):.1f} | {per(cpu_ours):.1f} |")
    print(f"| JAX `vmap` over `lax.scan` RK4 (float64, XLA CPU), all cores | {per(t_jax):.1f} | "
          f"{per(cpu_jax):.1f} |")
    print(f"| JAX / auvtrack | **{t_jax / t_ours:.1f}x** | **{cpu_jax / cpu_ours:.1f}x** |")
    print(f"| C, runs side by side, 1 core (CPU time; /{cores} cores ideal "
          f"{c_ns * 1e9 / cores:.1f}) | | {c_ns * 1e9:.1f} |")


if __name__ == "__main__":
    main()
