"""Speed of the compiled closed loop, measured against baselines in the same run.

The seed's §4.1 closed loop (computed torque, λ = 5, [y_d, ψ_d] = [2 sin t, cos 2t],
x0 = [0, 30°], 10 time units):
1. auvtrack vs python-control's ``input_output_response`` at matched accuracy: both within
   1e-6 of a DOP853 reference (rtol 1e-12), each with the coarsest setting that gets there;
2. auvtrack vs the same loop in C (bench/closed_loop.c, gcc -O3), per RK4 step, one core;
3. first-run compile time (fresh cache), cache-load time and warm per-run time.

Usage: python bench/bench_core.py [--quick]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

HERE = Path(__file__).resolve().parent
T_FINAL = 10.0
TOL = 1e-6


def scenario(dt):
    from auvtrack.config.scenarios import load_scenario
    return load_scenario("seed-ct", [f"settings.dt={dt}", f"settings.t_final={T_FINAL}",
                                     "settings.save_every=0"])


def final_state_auvtrack(sc):
    """Final state of the run, and a call that reruns its compiled loop (no packing)."""
    from auvtrack.engine.simulate import Simulation
    sim = Simulation(sc, save_every=sc.settings.n_steps)

    def rerun():
        sim.reset()
        sim.advance(sc.settings.n_steps)

    rerun()
    return sim.result().plant_states[-1, :5].copy(), rerun


def python_loop():
    """The closed loop as a python-control user writes it: scalar math, model solved once."""
    from auvtrack.model.vehicle import Coefficients
    c = Coefficients()
    m = c.model_matrices()
    (a11, a12), (a21, a22) = m["a"]
    g = np.linalg.inv(m["b"])
    lam = 5.0

    def f(t, s):
        _, y, psi, v, r = s
        cp, sp = math.cos(psi), math.sin(psi)
        yd, yd1, yd2 = 2 * math.sin(t), 2 * math.cos(t), -2 * math.sin(t)
        pd, pd1, pd2 = math.cos(2 * t), -2 * math.sin(2 * t), -4 * math.cos(2 * t)
        ey, eyd, ep, epd = y - yd, sp + v * cp - yd1, psi - pd, r - pd1
        mu = yd2 - 2 * lam * eyd - lam * lam * ey
        nu = pd2 - 2 * lam * epd - lam * lam * ep
        A = (mu + v * r * sp) / cp - r - a11 * v - a12 * r
        B = nu - a21 * v - a22 * r
        ds_, db = g[0, 0] * A + g[0, 1] * B, g[1, 0] * A + g[1, 1] * B
        vdot = a11 * v + a12 * r + m["b"][0, 0] * ds_ + m["b"][0, 1] * db
        rdot = a21 * v + a22 * r + m["b"][1, 0] * ds_ + m["b"][1, 1] * db
        return [cp - v * sp, sp + v * cp, r, vdot, rdot]
    return f


def best_time(fn, repeats):
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def bench_python_control(x0, ref, repeats):
    import control
    f = python_loop()
    sys_ = control.nlsys(lambda t, x, u, params: f(t, x), None, states=5, inputs=0, outputs=5)
    for rtol in (1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11):
        kw = dict(solve_ivp_method="RK45", solve_ivp_kwargs=dict(rtol=rtol, atol=rtol * 1e-2))

        def run():
            return control.input_output_response(sys_, [0.0, T_FINAL], 0, x0, **kw)
        err = np.max(np.abs(run().states[:, -1] - ref))
        if err <= TOL:
            return {"rtol": rtol, "error": err, "seconds": best_time(run, repeats)}
    raise RuntimeError("python-control never reached the accuracy target")


def bench_c(dt, n, ours, repeats):
    exe = Path(tempfile.mkdtemp()) / "closed_loop"
    subprocess.run(["gcc", "-O3", "-o", str(exe), str(HERE / "closed_loop.c"), "-lm"], check=True)
    reps = max(1, int(2e6 // n))
    best, y = math.inf, None
    for _ in range(repeats):
        out = subprocess.run([str(exe), repr(dt), str(n), str(reps)], capture_output=True,
                             text=True, check=True).stdout.split()
        y, psi, ns = float(out[0]), float(out[1]), float(out[2])
        best = min(best, ns)
    assert abs(y - ours[1]) < 1e-9 and abs(psi - ours[2]) < 1e-9, "C and auvtrack disagree"
    return best


def compile_times():
    """Seconds for the first simulate() in a fresh process: with an empty cache, then again."""
    code = ("import time; t=time.perf_counter(); from auvtrack.config.scenarios import load_scenario;"
            "from auvtrack.engine.simulate import simulate; simulate(load_scenario('seed-ct',"
            "['settings.t_final=0.01'])); print(time.perf_counter()-t)")
    cache = tempfile.mkdtemp(prefix="auvtrack-numba-cache-")
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    try:
        return [float(subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                                     text=True, check=True).stdout) for _ in range(2)]
    finally:
        shutil.rmtree(cache, ignore_errors=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    ap.add_argument("--json", type=Path, help="also write the figures as JSON")
    args = ap.parse_args()
    repeats = 3 if args.quick else 7

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    import twins  # the tests' plain-Python oracle
    sc0 = scenario(1e-3)
    x0 = sc0.kernel_inputs().x0
    ref = solve_ivp(twins.closed_loop(sc0), (0, T_FINAL), x0, method="DOP853", rtol=1e-12,
                    atol=1e-12).y[:, -1]
    final_state_auvtrack(sc0)  # compile (or load from the cache)
    for dt in (0.02, 0.01, 0.005, 0.0025, 0.002, 0.001):
        ours, kargs = final_state_auvtrack(scenario(dt))
        err = float(np.max(np.abs(ours - ref)))
        if err <= TOL:
            break
    n = int(round(T_FINAL / dt))
    t_ours = best_time(kargs, repeats * 3)
    pc = bench_python_control(x0, ref, repeats)
    # Per-step comparison with C at the seed's dt = 1e-3.
    ours_c, kargs_c = final_state_auvtrack(scenario(1e-3))
    t_step = best_time(kargs_c, repeats * 3) / 10000
    c_ns = bench_c(1e-3, 10000, ours_c, repeats)
    first, second = compile_times()
    warm = best_time(lambda: __import__("auvtrack.engine.simulate").simulate.simulate(sc0), repeats)
    fig = {
        "matched_accuracy": {"auvtrack_dt": dt, "auvtrack_error": err,
                             "auvtrack_seconds": t_ours, "python_control": pc,
                             "speedup_vs_python_control": pc["seconds"] / t_ours},
        "per_rk4_step_ns": {"auvtrack": t_step * 1e9, "c_O3": c_ns,
                            "ratio_auvtrack_over_c": t_step * 1e9 / c_ns},
        "compile": {"first_run_fresh_cache_s": first, "first_run_warm_cache_s": second,
                    "warm_simulate_10T_dt1e-3_s": warm},
    }
    print(f"DOP853 reference (rtol 1e-12); accuracy target {TOL:g} on the final state")
    print(f"auvtrack RK4 dt={dt:g}: error {err:.2e}, {t_ours * 1e3:.3f} ms per run ({n} steps)")
    print(f"python-control RK45 rtol={pc['rtol']:g}: error {pc['error']:.2e}, "
          f"{pc['seconds'] * 1e3:.1f} ms per run")
    print(f"  speed-up vs python-control: {fig['matched_accuracy']['speedup_vs_python_control']:.0f}x")
    print(f"per RK4 step at dt=1e-3: auvtrack {t_step * 1e9:.0f} ns, C -O3 {c_ns:.0f} ns, "
          f"ratio {fig['per_rk4_step_ns']['ratio_auvtrack_over_c']:.2f}")
    print(f"first run, fresh compile cache: {first:.1f} s; next process (cache load): {second:.1f} s")
    print(f"warm simulate(), 10 T at dt=1e-3 with saving: {warm * 1e3:.1f} ms")
    if args.json:
        args.json.write_text(json.dumps(fig, indent=2))


if __name__ == "__main__":
    main()
