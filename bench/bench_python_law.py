"""Cost of a plain-Python law (``auvtrack.control.python_law``) against the same law compiled.

The seed's §4.1 computed-torque run (λ = 5, [2 sin t, cos 2t], x0 = [0, 30°]), 10 T at
dt = 1e-3, the command sampled every ``control_period`` and held, no series saved:
1. compiled: ``simulate`` of the scenario with ``settings.control_period``;
2. plain Python: ``simulate_python`` with computed torque written in scalar Python (the
   same equations; both runs agree to 1e-10, which the script checks).
Each is timed warm (best of several repeats); the ratio and the cost per sample are printed.

Usage: python bench/bench_python_law.py [--quick]
"""
from __future__ import annotations

import argparse
import time

import numpy as np


class ScalarComputedTorque:
    """Eqs. (28)-(31) with the servo laws of §3.2 in plain Python (the design model in reset)."""

    def __init__(self, lam=5.0):
        self.lam = lam

    def reset(self, scenario):
        d = scenario.controller.design
        m = d.model_matrices()
        (self.a11, self.a12), (self.a21, self.a22) = m["a"]
        self.g = np.linalg.inv(m["b"]) / d.u ** 2
        self.u = d.u

    def __call__(self, t, meas, ref, act):
        lam, u = self.lam, self.u
        psi, r, v = meas.psi_rad, meas.r_rad_per_T, meas.v_U
        mu = (ref.yddot_d_U_per_T - 2 * lam * (meas.ydot_U - ref.ydot_d_U)
              - lam * lam * (meas.y_L - ref.y_d_L))
        nu = (ref.psiddot_d_rad_per_T2 - 2 * lam * (r - ref.psidot_d_rad_per_T)
              - lam * lam * (psi - ref.psi_d_rad))
        sway = ((mu + v * r * meas.sin_psi) / meas.cos_psi - u * r - self.a11 * u * v
                - self.a12 * u * r)
        yaw = nu - self.a21 * u * v - self.a22 * u * r
        g = self.g
        return g[0, 0] * sway + g[0, 1] * yaw, g[1, 0] * sway + g[1, 1] * yaw


def best_of(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    from auvtrack.engine.python_loop import simulate_python
    from auvtrack.config.scenarios import load_scenario
    from auvtrack.engine.simulate import simulate

    repeats = 2 if args.quick else 5
    print("seed §4.1 computed torque, 10 T, dt = 1e-3; warm, best of", repeats)
    print(f"{'control period [T]':>19} {'samples':>8} {'compiled [ms]':>14} "
          f"{'Python law [ms]':>16} {'ratio':>7} {'per sample [us]':>16} {'max |dy| [L]':>13}")
    for period in (0.001, 0.01, 0.05):
        sc = load_scenario("seed-ct", ["settings.t_final=10", "settings.save_every=10",
                                       f"settings.control_period={period}"])
        law = ScalarComputedTorque()
        simulate(sc), simulate_python(sc, law)  # compile / warm up
        tc, rc = best_of(lambda: simulate(sc), repeats)
        tp, rp = best_of(lambda: simulate_python(sc, law), repeats)
        dy = float(np.max(np.abs(rc.column("y_L") - rp.column("y_L"))))
        assert dy < 1e-10, dy
        samples = sc.settings.n_steps // sc.settings.hold_every
        print(f"{period:>19g} {samples:>8d} {1e3 * tc:>14.2f} {1e3 * tp:>16.1f} "
              f"{tp / tc:>7.1f} {1e6 * (tp - tc) / samples:>16.1f} {dy:>13.1e}")


if __name__ == "__main__":
    main()
