"""Stepping API for environments: a failure found at the end of a piece, snapshots, in-place resets."""
import dataclasses

import numpy as np

from auvtrack.engine.batch import BatchSimulation
from auvtrack.core import sim as ks
from auvtrack.config.scenarios import load_scenario
from auvtrack.engine.simulate import Initial, Settings, Simulation, simulate


def _diverging():
    """seed-ct with a bound on |ỹ| that its transient crosses (max |ỹ| is 0.11 L at 0.2 T)."""
    return dataclasses.replace(load_scenario("seed-ct"),
                               settings=Settings(t_final=4.0, max_error_y=0.05))


def test_failure_at_a_piece_end_is_reported_when_advance_returns():
    sc = _diverging()
    whole = simulate(sc)
    assert whole.verdict == "diverged"
    k = round(whole.metrics["t_end_T"] / sc.settings.dt)
    assert 0 < k < sc.settings.n_steps
    sim = Simulation(sc)
    sim.advance(k - 1)
    assert not sim.done
    sim.advance(1)  # ends at the failing step: the probe finds it now, not a piece later
    assert sim.done and sim.verdict == "diverged" and sim.t_T == whole.metrics["t_end_T"]
    assert sim.status == ks.STATUS_DIVERGED
    piecewise = sim.result()
    assert piecewise.metrics == whole.metrics
    assert np.array_equal(piecewise.states, whole.states)


def test_pieces_ending_anywhere_give_the_one_piece_result():
    sc = dataclasses.replace(load_scenario("seed-adaptive-dist10"),
                             settings=Settings(t_final=2.0, control_period=0.01))
    whole = simulate(sc)
    sim = Simulation(sc)
    for n in (1, 7, 0, 10, 333, 9, 1000000):
        sim.advance(n)
    assert sim.result().metrics == whole.metrics
    assert np.array_equal(sim.result().states, whole.states)


def test_snapshot_is_measurement_reference_and_state():
    sc = dataclasses.replace(load_scenario("seed-ct"), settings=Settings(t_final=1.0))
    sim = Simulation(sc)
    sim.advance(123)
    meas, ref, x = sim.snapshot()
    named = sim.measurement()
    assert meas[1] == named["y_L"] and meas[3] == named["v_U"]
    assert np.allclose(ref, sc.reference.evaluate(np.array([sim.t_T]))[0], rtol=0, atol=1e-14)
    assert np.cos(meas[2]) == meas[6] and x[2] == meas[2]  # no noise: measured = true
    batch = BatchSimulation([sc, dataclasses.replace(sc, initial=Initial(y=0.5))])
    batch.advance(123)
    bm, br, bx = batch.snapshot()
    assert np.array_equal(bm[0], meas) and np.array_equal(br[0], ref)
    assert np.array_equal(bx[0], x) and bx[1, 1] != x[1]
    assert np.array_equal(batch.status, [ks.STATUS_OK, ks.STATUS_OK])


def test_reset_in_place_equals_a_fresh_run():
    base = dataclasses.replace(load_scenario("seed-sliding-dist10"),
                               settings=Settings(t_final=1.5))
    other = dataclasses.replace(base, initial=Initial(y=-0.2, psi_deg=10.0))
    batch = BatchSimulation([base, base, base], save_every=0, run_ids=[0, 1, 2])
    batch.advance(400)
    groups = list(batch._groups)
    batch.reset([1], [other], run_ids=[7])
    assert batch._groups == groups  # same kernels and shapes: written in place
    assert batch.step[1] == 0 and batch.step[0] == 400
    res = batch.run()
    assert res.metrics[1] == simulate(other, run_id=7).metrics
    assert res.metrics[0] == simulate(base, run_id=0).metrics


def test_batch_snapshot_and_packed_reset_equal_single_runs():
    """Noise, a Gauss-Markov current measured over ground and varied coefficients: the
    batch snapshot (one scratch for all runs) is each run's own snapshot, and leaves the
    runs as they were; a reset on packed inputs (a larger disturbance table: regrouped)
    equals one on the scenario."""
    from auvtrack.engine.batch import stack_inputs

    sc = load_scenario("seed-ct-var10", [
        "noise.y=0.01", "noise.psi_deg=0.3", "settings.control_period=0.01",
        "settings.t_final=1", "current.speed_U=0.2", "current.speed_std_U=0.05",
        "current.direction_deg=60", 'current.velocity="ground"'])
    other = load_scenario("seed-ct-dist20", ["settings.t_final=1", "noise.y=0.02"])
    batch = BatchSimulation([sc, sc, sc], run_ids=[3, 4, 5])
    singles = [Simulation(sc, run_id=r) for r in (3, 4, 5)]
    for n in (0, 37, 5):  # 37 + 5: between two control samples (held noise)
        batch.advance(n)
        for s in singles:
            s.advance(n)
        got = batch.snapshot()
        for k, s in enumerate(singles):
            for a, b in zip(got, s.snapshot()):
                assert np.array_equal(a[k], b)
        assert all(np.array_equal(a, b) for a, b in zip(got, batch.snapshot()))
    batch.reset([1], [other], inputs=stack_inputs([other.kernel_inputs(9)]))
    assert batch.run_ids[1] == 9
    res = batch.run()
    assert res.metrics[1] == simulate(other, run_id=9).metrics
    assert res.metrics[0] == simulate(sc, run_id=3).metrics
