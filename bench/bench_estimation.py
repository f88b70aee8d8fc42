"""Nanoseconds the navigation filter adds per integration step: physical-ct-ekf flown on
its estimate against the same scenario (same law, control period, current) flown on the
truth, measured in the same run; the load average is printed beside each figure.

    .venv/bin/python bench/bench_estimation.py [repeats]
"""
import dataclasses
import os
import sys

from auvtrack.config.scenarios import load_scenario
from bench_kernel import best_of  # bench/ is on the path of a script run from it
from auvtrack.engine.entry import simulate


def best(fn, repeats):
    fn()  # warm (compile or load from the disk cache)
    return best_of(fn, repeats)


def main(repeats=5):
    ekf = load_scenario("physical-ct-ekf")
    truth = dataclasses.replace(ekf, estimator=None, sensors=())
    steps = ekf.settings.n_steps
    t_truth = best(lambda: simulate(truth), repeats)
    load = os.getloadavg()[0]
    t_ekf = best(lambda: simulate(ekf), repeats)
    load2 = os.getloadavg()[0]
    print(f"physical-ct-ekf, {steps} steps, control period {ekf.settings.control_period} T, "
          f"best of {repeats}")
    print(f"  on the truth:    {t_truth / steps * 1e9:8.1f} ns/step   (load average {load:.2f})")
    print(f"  on the estimate: {t_ekf / steps * 1e9:8.1f} ns/step   (load average {load2:.2f})")
    print(f"  added by the filter: {(t_ekf - t_truth) / steps * 1e9:.1f} ns per integration step"
          f" (ratio {t_ekf / t_truth:.3f})")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 5)
