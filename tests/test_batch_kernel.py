"""The batch kernel: every run bit for bit equal to ``simulate``.

A run's arithmetic must not depend on its neighbours, its position in the batch or in a
thread's share, the thread count, or on runs that end early. Compared with ``==`` /
``np.array_equal``.
"""
import dataclasses
import os
import subprocess
import sys

import warnings

import numpy as np
import pytest

from auvtrack.model.actuators import Rudders
from auvtrack.engine.batch import simulate_batch
from auvtrack.control.laws import AdaptiveComputedTorque, ComputedTorque, SlidingMode
from auvtrack.core import JIT_OPTIONS
from auvtrack.model.currents import Current
from auvtrack.model.disturbances import ParameterVariation, SensorNoise, StepDisturbance
from auvtrack.model.references import SumOfSines
from auvtrack.config.scenarios import load_scenario
from auvtrack.engine.simulate import Scenario, Settings, simulate
from auvtrack.model.vehicle import Coefficients

WRONG = Coefficients().scaled({"Y_v": 1.3, "N_r": 0.7, "Y_delta_s": 1.2})
SHARE = 4
LAWS = {
    "computed_torque": ComputedTorque(lam=(3.0, 4.0), design=WRONG),
    "adaptive": AdaptiveComputedTorque(lam=(3.0, 3.0), phi=(2.0, 2.0), gamma=(5.0,), design=WRONG),
    "sliding": SlidingMode(k=(6.0, 6.0), boundary_layer=(0.3, 0.3), design=WRONG),
}


def variants(law):
    """Scenarios of one law: plain, noisy, held, saturated and rate-limited, varied,
    disturbed, and one that diverges early (it leaves its block mid-piece)."""
    base = Scenario(controller=law, reference=SumOfSines.seed(2.0, 1.0, 1.0, "cos"),
                    settings=Settings(t_final=1.5, save_every=5))
    s = base.settings
    return {
        "plain": base,
        "noise": dataclasses.replace(base, noise=SensorNoise(y=0.01, psi_deg=0.3, r_deg_per_T=0.5,
                                                             ydot=0.02, seed=2)),
        "hold": dataclasses.replace(base, settings=dataclasses.replace(s, control_period=0.01)),
        "hold_noise": dataclasses.replace(
            base, noise=SensorNoise(psi_deg=0.5, seed=2),
            settings=dataclasses.replace(s, control_period=0.01)),
        "saturated": dataclasses.replace(base, rudders=Rudders(limit_deg=12.0,
                                                               rate_limit_deg_per_T=80.0)),
        "varied": dataclasses.replace(base, variations=(ParameterVariation(relative_amplitude=0.3),),
                                      disturbances=(StepDisturbance("both", 0.1, 0.2, 1.0),)),
        "current": dataclasses.replace(
            base, current=Current(speed_U=0.1, direction_deg=40.0, speed_std_U=0.03,
                                  direction_std_deg=10.0, speed_time_constant_T=0.5)),
        "current_noise_held": dataclasses.replace(
            base, current=Current(speed_U=0.05, direction_deg=100.0, direction_std_deg=5.0),
            noise=SensorNoise(psi_deg=0.2, seed=5),
            settings=dataclasses.replace(s, control_period=0.02)),
        "fails_early": dataclasses.replace(
            base, disturbances=(StepDisturbance("bow", 8.0, 0.1, 3.0),),
            settings=dataclasses.replace(s, max_error_y=0.05)),
    }


def assert_same(got, want, what):
    assert got.metrics == want.metrics, what
    for name in ("t", "plant_states", "references", "rudders", "controller_states"):
        assert np.array_equal(getattr(got, name), getattr(want, name)), (what, name)


@pytest.mark.parametrize("law", sorted(LAWS))
def test_every_run_equals_simulate_wherever_it_sits(law):
    cases = variants(LAWS[law])
    singles = {name: simulate(sc, run_id=5) for name, sc in cases.items()}
    assert singles["fails_early"].verdict == "diverged"
    assert singles["saturated"].metrics["saturated_fraction"] > 0
    names = sorted(cases)
    # each case at several positions, beside every other case
    order = (names * 4)[:2 * SHARE + 3]
    order += names[::-1]
    for workers in (1, 2):
        batch = simulate_batch([cases[n] for n in order], save_every=None, workers=workers,
                               run_ids=[5] * len(order))
        for i, name in enumerate(order):
            assert_same(batch.result(i), singles[name], (law, workers, i, name))


def test_path_following_runs_equal_simulate_wherever_they_sit():
    """Guidance (line of sight, integral line of sight with a current, the seed's computed
    torque on the path) beside runs that end early."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cases = {}
        for name, t in (("path-straight-los", 3.0), ("path-lawnmower-ilos", 8.0),
                        ("path-straight-seed-ct", 3.0)):
            sets = [f"settings.t_final={t}", "settings.save_every=9"]
            cases[name] = load_scenario(name, sets)
            cases[name + " fails"] = load_scenario(name, [*sets, "settings.max_error_y=0.3"])
    singles = {name: simulate(sc, run_id=2) for name, sc in cases.items()}
    assert {s.verdict for s in singles.values()} == {"stable", "diverged"}
    order = [n for n in sorted(cases) for _ in range(3)]
    batch = simulate_batch([cases[n] for n in order], save_every=None, workers=1,
                           run_ids=[2] * len(order))
    for i, name in enumerate(order):
        assert_same(batch.result(i), singles[name], (i, name))


def test_runs_sharing_a_reference_table_equal_simulate():
    """Runs with the same reference at the same step read it from one table: runs of two
    references side by side, runs restarted part-way (at other steps than their
    neighbours), and one call longer than the table (``core.sim.TABLE_STEPS``)."""
    from auvtrack.engine.batch import BatchSimulation
    from auvtrack.core import sim
    law = LAWS["computed_torque"]
    settings = Settings(t_final=1.5 * sim.TABLE_STEPS * 1e-3, dt=1e-3, save_every=97)
    first = Scenario(controller=law, reference=SumOfSines.seed(2.0, 1.0, 1.0, "cos"),
                     settings=settings)
    second = dataclasses.replace(first, reference=SumOfSines.seed(1.0, 0.5, 1.3, "cos"))
    order = [first, second, first, first, second, first]
    batch = BatchSimulation(order, save_every=None, workers=2)
    batch.advance(2 * sim.TABLE_STEPS)  # longer than one table: pieces inside the call
    batch.reset([2, 5])
    batch.advance(5000)  # runs 2 and 5 alone, sharing a table
    batch.reset([3, 4])  # two references at step 0, far behind runs 2 and 5
    batch.advance(2 * sim.TABLE_STEPS)  # 2 and 5 end in the first piece, 3 and 4 need both
    assert batch.done.all()
    got = batch.result()
    want = {id(sc): simulate(sc) for sc in (first, second)}
    assert len({want[id(first)].metrics["rms_error_y_L"],
                want[id(second)].metrics["rms_error_y_L"]}) == 2
    for i, sc in enumerate(order):
        assert_same(got.result(i), want[id(sc)], i)


def test_no_fast_math_and_no_vector_math_library():
    """Bit-identity needs IEEE arithmetic and the scalar libm: no fastmath in the kernels'
    options, and Intel SVML off (numba turns it on when icc_rt is installed)."""
    assert "fastmath" not in JIT_OPTIONS
    code = ("import os, auvtrack.core, numba; "
            "print(os.environ.get('NUMBA_DISABLE_INTEL_SVML'), numba.config.USING_SVML)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env={k: v for k, v in os.environ.items()
                                          if k != "NUMBA_DISABLE_INTEL_SVML"}).stdout.split()
    assert out == ["1", "False"]


def test_thread_count_is_set_for_the_call_and_restored():
    import numba
    from auvtrack.engine.batch import numba_threads
    before = numba.get_num_threads()
    for workers in (1, before, None):
        with numba_threads(workers) as n:
            assert numba.get_num_threads() == n == (workers or numba.config.NUMBA_NUM_THREADS)
        assert numba.get_num_threads() == before
