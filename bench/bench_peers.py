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


def jax_loop(n_runs: int, n_steps: int, dt: float):
    """The closed loop in JAX: returns a jitted function of the initial headings."""
    try:
        import jax
    except ModuleNotFoundError:
        sys.exit("bench_peers needs jax: pip install 'auvtrack[bench]'")
    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    from auvtrack.model.vehicle import Coefficients

    c = Coefficients()
    mats = c.model_matrices()
    (a11, a12), (a21, a22) = mats["a"]
    (b11, b12), (b21, b22) = mats["b"]
    u, lam = c.u, 5.0
    det = (b11 * b22 - b21 * b12) * u * u

    def rhs(t, s):
        y, psi, v, r = s[1], s[2], s[3], s[4]
        yd, yd1, yd2 = 2 * jnp.sin(t), 2 * jnp.cos(t), -2 * jnp.sin(t)
        pd, pd1, pd2 = jnp.cos(2 * t), -2 * jnp.sin(2 * t), -4 * jnp.cos(2 * t)
        cp, sp = jnp.cos(psi), jnp.sin(psi)
        ydot = u * sp + v * cp
        ey, eyd, ep, epd = y - yd, ydot - yd1, psi - pd, r - pd1
        mu = yd2 - 2 * lam * eyd - lam * lam * ey
        nu = pd2 - 2 * lam * epd - lam * lam * ep
        a = (mu + v * r * sp) / cp - u * r - a11 * u * v - a12 * u * r
        b = nu - a21 * u * v - a22 * u * r
        ds, db = (b22 * a - b12 * b) / det, -(b21 * a - b11 * b) / det
        vdot = a11 * u * v + a12 * u * r + (b11 * ds + b12 * db) * u * u
        rdot = a21 * u * v + a22 * u * r + (b21 * ds + b22 * db) * u * u
        return jnp.stack([u * cp - v * sp, ydot, r, vdot, rdot])

    def run(psi0):
        s0 = jnp.stack([0.0, 0.0, psi0, 0.0, 0.0])

        def step(s, i):
            t = i * dt
            k1 = rhs(t, s)
            k2 = rhs(t + dt / 2, s + dt / 2 * k1)
            k3 = rhs(t + dt / 2, s + dt / 2 * k2)
            k4 = rhs(t + dt, s + dt * k3)
            return s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), None

        s, _ = jax.lax.scan(step, s0, jnp.arange(n_steps, dtype=jnp.float64))
        return s

    return jax.jit(jax.vmap(run))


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
