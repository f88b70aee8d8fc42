"""The stepping API: a run continued piece by piece is bit for bit the run done at once.

``Simulation`` / ``BatchSimulation`` carry the state in and out of the compiled loop;
``simulate`` and ``simulate_batch`` are loops of their pieces (Ctrl-C between pieces).
"""
import math
import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import auvtrack.engine.simulate as simulate_module
from auvtrack.model.actuators import Rudders
from auvtrack.engine.batch import BatchSimulation, simulate_batch
from auvtrack.control.laws import ComputedTorque
from auvtrack.core import sim as core
from auvtrack.core import rng
from auvtrack.model.disturbances import ParameterVariation, SensorNoise, StepDisturbance
from auvtrack.model.references import SumOfSines
from auvtrack.engine.simulate import Scenario, Settings, Simulation, simulate

ROOT = Path(__file__).resolve().parents[1]
WRONG = ComputedTorque(lam=(3.0, 4.0)).design.scaled({"Y_v": 1.3, "N_r": 0.7})
# Ctrl-C stops a command within about a second (a requirement, not a speed figure); the
# bound is a few seconds so that a loaded 2-core machine does not fail it.
STOP_DEADLINE_S = 5.0


def busy(t_final=3.0, **settings) -> Scenario:
    """Computed torque with everything switched on: noise, held control, rate limit,
    saturation, parameter variation and a disturbance."""
    return Scenario(controller=ComputedTorque(lam=(3.0, 4.0), design=WRONG),
                    reference=SumOfSines.seed(2.0, 1.0, 1.0, "cos"),
                    rudders=Rudders(limit_deg=20.0, rate_limit_deg_per_T=100.0),
                    noise=SensorNoise(y=0.01, psi_deg=0.3, ydot=0.01, seed=4),
                    variations=(ParameterVariation(relative_amplitude=0.2, omega=1.5),),
                    disturbances=(StepDisturbance("bow", 0.1, 0.5, 2.0),),
                    settings=Settings(t_final=t_final, save_every=7, control_period=0.005,
                                      **settings))


def assert_same(a, b):
    assert a.metrics == b.metrics
    for name in ("t", "plant_states", "states", "references", "rudders", "controller_states"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_pieces_are_bit_identical_to_one_piece():
    sc = busy()
    whole = Simulation(sc, run_id=3)
    assert whole.advance(10**9) == sc.settings.n_steps
    sim = Simulation(sc, run_id=3)
    sizes = iter([1, 0, 2, 5, 4, 333, 1, 17, 1000, 999] + [1234] * 10)
    while not sim.done:
        sim.advance(next(sizes))
    assert_same(sim.result(), whole.result())
    assert_same(simulate(sc, run_id=3), whole.result())
    assert sim.step == sc.settings.n_steps and sim.t_T == pytest.approx(3.0)
    assert sim.verdict == "stable" and sim.advance(10) == 0


def test_reference_saved_at_each_step_is_the_reference_at_that_time():
    """Stage 1 of step i takes the reference of the previous stage 4 only where t + dt of
    step i - 1 rounds to i·dt: the saved reference is the reference at i·dt, bit for bit,
    also at the steps where the two times differ."""
    sc = busy(t_final=1.0, dt=1e-3)
    sim = Simulation(sc, save_every=1)
    sim.advance(10**9)
    t = sim._out.t
    i = np.arange(t.size)
    assert np.array_equal(t, i * sc.settings.dt)
    assert np.count_nonzero(i[1:] * sc.settings.dt != t[:-1] + sc.settings.dt) > 10
    ref = np.empty(core.N_REF)
    k = sim._inputs
    for n in range(t.size):
        sc.reference.kernel(t[n], k.sines, k.offset, k.breaks, k.coefs, k.npieces,
                            ref)
        assert np.array_equal(sim._out.extra[n, :core.N_REF], ref), n


def test_partial_result_and_counters():
    sc = busy()
    sim = Simulation(sc)
    assert (sim.step, sim.t_T, sim.done, sim.verdict) == (0, 0.0, False, "running")
    assert sim.advance(700) == 700
    part = sim.result()
    assert part.verdict == "running" and part.metrics["samples"] == 700
    assert part.t[-1] == 693 * 1e-3 and len(part.t) == 100  # samples at steps 0, 7, ..., 693
    whole = simulate(sc)
    assert np.array_equal(part.plant_states, whole.plant_states[:100])
    with pytest.raises(ValueError, match="n_steps must be >= 0"):
        sim.advance(-1)


def test_failure_ends_the_run_and_is_kept():
    sc = Scenario(controller=ComputedTorque(), disturbances=(StepDisturbance("bow", 5.0, 0.5, 3.0),),
                  settings=Settings(t_final=20.0, max_error_y=1.0))
    sim = Simulation(sc)
    while sim.advance(1000):
        pass
    assert sim.done and sim.verdict == "diverged"
    assert sim.t_T == sim.result().metrics["t_end_T"] < 20.0
    assert_same(sim.result(), simulate(sc))


def test_measurement_is_what_the_law_sees():
    """No noise: the true state and ẏ = u sin ψ + v cos ψ (Eq. 24). With noise: the true
    state plus the counter-based draw of this step, held between control samples."""
    quiet = Scenario(settings=Settings(t_final=1.0))
    sim = Simulation(quiet)
    sim.advance(250)
    m, x = sim.measurement(), state_at(quiet, 0, 250)
    assert m["t_T"] == 0.25
    assert (m["x_L"], m["y_L"], m["v_U"]) == (x[0], x[1], x[3])
    assert m["psi_deg"] == pytest.approx(math.degrees(x[2]), rel=1e-15)
    assert m["ydot_U"] == pytest.approx(math.sin(x[2]) + x[3] * math.cos(x[2]), rel=1e-14)
    sc = busy()  # control period 5 steps: noise drawn at steps 250 and 255
    sim = Simulation(sc, run_id=5)
    for step in (250, 251, 254, 255):
        sim.advance(step - sim.step)
        sample = step - step % 5
        want = state_at(sc, 5, step)[2] + math.radians(0.3) * rng.gaussian(4, 5, sample, 2)
        assert math.radians(sim.measurement()["psi_deg"]) == pytest.approx(want, rel=1e-14)


def state_at(sc, run_id, step):
    """The plant state (equations' units) at ``step``, from a replay saving every step."""
    sim = Simulation(sc, run_id=run_id, save_every=1)
    sim.advance(step + 1)  # saves the sample of ``step``
    return sim.result().plant_states[step]


def test_held_command_replaces_the_law():
    sc = busy()
    sim = Simulation(sc)
    sim.advance(70)
    sim.advance(70, hold_command_deg=(5.0, -25.0))
    sim.advance(70)
    r = sim.result()
    held = r.rudders[10:20]  # samples at steps 70 .. 133
    assert np.all(held[:, 0] == 5.0) and np.all(held[:, 1] == -25.0)
    assert not np.all(r.rudders[20:, 0] == 5.0)
    assert r.metrics["delta_b_cmd_min_deg"] <= -25.0
    with pytest.raises(ValueError, match="two finite angles"):
        sim.advance(1, hold_command_deg=(1.0, math.nan))


def test_batch_pieces_equal_single_runs():
    scenarios = [busy(), busy(t_final=2.0), Scenario(settings=Settings(t_final=2.5)), busy()]
    ids = [3, 0, 1, 9]
    bs = BatchSimulation(scenarios, save_every=None, run_ids=ids)
    while not bs.done.all():
        bs.advance(613)
    res = bs.result()
    whole = simulate_batch(scenarios, save_every=None, run_ids=ids)
    for i, sc in enumerate(scenarios):
        single = simulate(sc, run_id=ids[i])
        assert_same(res.result(i), single)
        assert_same(whole.result(i), single)
    assert bs.verdict == ["stable"] * 4


def test_batch_held_commands_and_reset():
    sc = busy()
    other = Scenario(settings=Settings(t_final=1.0, save_every=7))
    bs = BatchSimulation([sc, sc, sc], save_every=None, run_ids=[0, 1, 2])
    one = Simulation(sc, run_id=1)
    hold = np.array([[math.nan, math.nan], [4.0, -2.0], [math.nan, math.nan]])
    bs.advance(100, hold_commands_deg=hold)
    one.advance(100, hold_command_deg=(4.0, -2.0))
    assert np.array_equal(bs.step, [100, 100, 100])
    bs.reset([2], [other], run_ids=[7])
    assert bs.step[2] == 0 and bs.step[0] == 100
    bs.advance(10**9)
    one.advance(10**9)
    r = bs.result()
    assert_same(r.result(0), simulate(sc, run_id=0))
    assert_same(r.result(1), one.result())
    assert_same(r.result(2), simulate(other, run_id=7))
    bs.reset([0])  # same inputs: back to t = 0 in place
    assert bs.step[0] == 0 and not bs.done[0] and bs.done[1]
    with pytest.raises(ValueError, match="shape"):
        bs.advance(1, hold_commands_deg=np.zeros((2, 2)))


def test_simulate_batch_is_exported_from_the_root_and_the_batch_engine_only():
    """``from auvtrack import simulate, simulate_batch`` are the entry points of
    ``auvtrack.engine.entry`` (which fly a scenario with an ``[estimator]`` on its estimate);
    the batch engine's own module is ``auvtrack.engine.batch``, and ``engine.simulate``
    (below it in the layers) holds no alias of it."""
    import auvtrack
    from auvtrack import simulate as root_simulate
    from auvtrack import simulate_batch as root_batch
    from auvtrack.engine import entry
    assert root_simulate is entry.simulate and root_batch is entry.simulate_batch
    assert simulate_batch.__module__ == "auvtrack.engine.batch"
    assert {"simulate", "simulate_batch"} <= set(auvtrack.__all__)
    assert not hasattr(simulate_module, "simulate_batch")


def _read_available(fd, timeout):
    ready, _, _ = select.select([fd], [], [], timeout)
    return os.read(fd, 65536).decode() if ready else ""


def test_ctrl_c_stops_a_long_run_within_a_second():
    """``auvtrack run`` on a run of minutes: progress on stderr, and SIGINT ends it quickly."""
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    proc = subprocess.Popen([sys.executable, "-m", "auvtrack", "run", "--scenario", "seed-ct",
                             "--set", "settings.t_final=200000", "--set", "settings.save_every=0"],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    err = ""
    try:
        deadline = time.monotonic() + 60
        while "simulating" not in err and time.monotonic() < deadline:
            err += _read_available(proc.stderr.fileno(), 0.5)
        assert "simulating" in err, err
        t0 = time.monotonic()
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=10)
        elapsed = time.monotonic() - t0
    finally:
        proc.kill()
        proc.wait()
    err += proc.stderr.read().decode()
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    # about a second on an idle machine; the bound leaves room for a loaded 2-core one
    assert elapsed < STOP_DEADLINE_S, elapsed
