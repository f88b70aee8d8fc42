"""Ocean currents: the relative-velocity plant, the Gauss-Markov process, the navigation
option, and currents in campaigns."""
import dataclasses
import math

import numpy as np
import pytest
from scipy import stats

from auvtrack.control.laws import ComputedTorque
from auvtrack.schema import ConfigError
from auvtrack.core import currents as kc
from auvtrack.core import vehicle as kv
from auvtrack.model.currents import Current
from auvtrack.model.references import SumOfSines
from auvtrack.config.scenarios import load_scenario
from auvtrack.engine.batch import simulate_batch
from auvtrack.engine.simulate import Initial, Scenario, Settings, Simulation, simulate
from auvtrack.model.actuators import Rudders
from auvtrack.model.vehicle import load_vehicle

PHYS = load_vehicle("seed-physical")
FLOW = Current(speed_U=0.3, direction_deg=120.0)


def held_run(current, t_final=5.0):
    sc = Scenario(vehicle=PHYS, controller=ComputedTorque(design=PHYS.coefficients),
                  initial=Initial(psi_deg=0.0), rudders=Rudders(limit_deg=math.inf),
                  current=current,
                  settings=Settings(t_final=t_final, save_every=1, max_error_y=1e6,
                                    max_error_psi_deg=1e6))
    sim = Simulation(sc)
    sim.advance(sim.n_steps, hold_command_deg=(2.0, -2.0))
    return sim.result()


def test_constant_current_moves_the_water_not_the_motion_through_it():
    """Fixed rudders: ψ, v (through the water), r are those of still water, bit for bit, and
    the ground track is the still-water track shifted by V_c t."""
    still, flow = held_run(Current()), held_run(FLOW)
    assert still.verdict == flow.verdict == "stable"
    np.testing.assert_array_equal(flow.states[:, 2:5], still.states[:, 2:5])
    vx, vy = FLOW.velocity_U()
    np.testing.assert_allclose(flow.states[:, 0] - still.states[:, 0], vx * flow.t, rtol=0, atol=1e-9)
    np.testing.assert_allclose(flow.states[:, 1] - still.states[:, 1], vy * flow.t, rtol=0, atol=1e-9)
    assert abs(still.states[-1, 4]) > 0.01  # the vehicle is turning


def test_open_loop_kernel_takes_the_same_current():
    c, (xi, w) = PHYS.coefficients.as_array(), PHYS.drag.quadrature()
    n, dt = 4000, 1e-3
    runs = []
    for cur in ((0.0, 0.0), FLOW.velocity_U()):
        X, sign = np.empty((n + 1, 5)), np.empty(n + 1)
        kv.open_loop(c, xi, w, np.array(cur), np.zeros(5), dt, n, 10.0, 0.0, 0.0, 1.0, X, sign,
                     np.zeros(kv.MAX_SWITCHES))
        runs.append(X)
    t = np.arange(n + 1) * dt
    np.testing.assert_array_equal(runs[1][:, 2:], runs[0][:, 2:])
    np.testing.assert_allclose(runs[1][:, 0] - runs[0][:, 0], FLOW.velocity_U()[0] * t, atol=1e-9)


def test_gauss_markov_statistics_match_the_parameters():
    """Stationary OU: mean μ, variance σ² (χ² test and KS test on samples 5τ apart, fixed
    seed), correlation time from the lag-one autocorrelation e^{-dt/τ}."""
    cur = Current(speed_U=0.3, speed_std_U=0.05, speed_time_constant_T=2.0, direction_deg=45.0,
                  direction_std_deg=10.0, direction_time_constant_T=5.0)
    dt, n = 0.01, 400_000
    path = cur.path(n, dt, seed=7, run_id=3)
    for col, mean, std, tau in ((0, 0.3, 0.05, 2.0), (1, 45.0, 10.0, 5.0)):
        x = path[:, col]
        se = std * math.sqrt(2 * tau / (n * dt))  # standard error of the mean of an OU path
        assert abs(x.mean() - mean) < 4 * se
        thin = x[:: int(round(5 * tau / dt))]
        chi2 = (thin.size - 1) * thin.var(ddof=1) / std ** 2
        p_var = stats.chi2.cdf(chi2, thin.size - 1)
        assert 0.001 < p_var < 0.999
        assert stats.kstest(thin, "norm", args=(mean, std)).pvalue > 0.001
        d = x - mean
        a = np.dot(d[:-1], d[1:]) / np.dot(d[:-1], d[:-1])
        assert -dt / math.log(a) == pytest.approx(tau, rel=0.1)
    again = cur.path(1000, dt, seed=7, run_id=3)
    np.testing.assert_array_equal(again, path[:1001])  # the same draws wherever it runs
    other = cur.path(1000, dt, seed=7, run_id=4)
    assert not np.array_equal(other, again)


def test_varying_current_is_the_same_in_a_batch_as_alone():
    cur = Current(speed_U=0.2, speed_std_U=0.05, speed_time_constant_T=1.0,
                  direction_deg=90.0, direction_std_deg=20.0, direction_time_constant_T=2.0)
    base = load_scenario("seed-ct", ['vehicle="seed-physical"', "settings.t_final=3",
                                     "reference.y.0.omega=0.2", "reference.psi.0.omega=0.2",
                                     "reference.psi.0.amplitude_rad=0.4",
                                     "controller.lambda=1", "initial.psi_deg=22.918311805232928"])
    scenarios = [dataclasses.replace(base, current=dataclasses.replace(cur, speed_U=s))
                 for s in (0.1, 0.2, 0.3)]
    batch = simulate_batch(scenarios, save_every=None, workers=2, run_ids=[5, 6, 7])
    for i, (sc, r) in enumerate(zip(scenarios, (5, 6, 7))):
        np.testing.assert_array_equal(batch.result(i).states, simulate(sc, run_id=r).states)
    assert not np.array_equal(batch.result(0).states, simulate(scenarios[0], run_id=6).states)


def _ct_scenario(velocity, lam=2.0):
    ref = SumOfSines.seed(2.0, 0.2, 0.2, "cos")
    return Scenario(vehicle=PHYS, controller=ComputedTorque(lam=(lam, lam), design=PHYS.coefficients),
                    reference=dataclasses.replace(ref), initial=Initial(psi_deg=10.0),
                    rudders=Rudders(limit_deg=math.inf),
                    current=dataclasses.replace(FLOW, velocity=velocity),
                    settings=Settings(t_final=10.0, save_every=1))


def test_computed_torque_with_water_velocity_cancels_a_constant_current():
    """Water-relative v and the exact model: ë + 2λė + λ²e = 0 on the ground track, so the
    error is the closed form from its initial values (ẏ over ground includes V_y)."""
    lam = 2.0
    sc = _ct_scenario("water", lam)
    r = simulate(sc)
    t = r.t
    ref0 = sc.reference
    e0 = 0.0 - r.column("y_d_L")[0]
    ydot0 = math.sin(math.radians(10.0)) + FLOW.velocity_U()[1]
    ed0 = ydot0 - r.column("ydot_d_U")[0]
    expected = (e0 + (ed0 + lam * e0) * t) * np.exp(-lam * t)
    np.testing.assert_allclose(r.column("error_y_L"), expected, atol=1e-6)
    ground = simulate(_ct_scenario("ground", lam))
    offset = np.abs(ground.column("error_y_L") - expected)
    assert offset[t > 5].max() > 1e-3 and ref0 is sc.reference


def test_current_in_scenario_files_and_campaign_keys(tmp_path):
    sc = load_scenario("seed-ct", ["current.speed_U=0.2", "current.direction_deg=90"])
    assert sc.current == Current(speed_U=0.2, direction_deg=90.0)
    for bad, msg in (("current.speed_std_U=-1", "must be >= 0"),
                     ('current.velocity="dvl"', "velocity"),
                     ("current.speed_time_constant_T=0", "positive"),
                     ("current.gust=1", "unknown key 'gust'")):
        with pytest.raises(ConfigError, match=msg):
            load_scenario("seed-ct", [bad])
    from auvtrack.model import keys as paths
    moved = paths.apply(sc, {"current.speed_U": 0.3, "current.direction_deg": 45.0})
    assert moved.current.velocity_U() == pytest.approx((0.3 / math.sqrt(2), 0.3 / math.sqrt(2)))
    assert kc.N_CURRENT == moved.current.pack().size
