"""Rudder demand by inverse dynamics and feasible reference shaping.

Checked against independent code: the reproduction's §4.4 bisection (its own sampling of
the Table 2 family), the compiled reference kernels, Eqs. (30)-(31) evaluated on the
trajectory, and closed-loop runs on the exact model.
"""
from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest

from auvtrack.model import shaping
from auvtrack.schema import ConfigError
from auvtrack.model.references import ShapedReference, Shaping, SumOfSines, Waypoints
from auvtrack.reproduce.inverse import SteadyState, table2_reference
from auvtrack.control.contract import Measurement
from auvtrack.control.laws import ComputedTorque
from auvtrack.core import controllers as kc
from auvtrack.config.scenarios import load_scenario
from auvtrack.engine.simulate import Initial, simulate
from auvtrack.model.vehicle import Coefficients

C = Coefficients()
WAYPOINTS = Waypoints(t=(0.0, 6.0, 12.0, 20.0), y=(0.0, 1.5, -1.0, 0.5),
                      psi_deg=(0.0, 25.0, -20.0, 10.0))


def builtin(name, **rudders):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc = load_scenario(name)
    return dataclasses.replace(sc, rudders=dataclasses.replace(sc.rudders, **rudders))


def rudders_from_law_deg(c, psi, v, r, mu, nu):
    """Eqs. (30)-(31): the compiled law's model inversion at (ψ, v, r) for ÿ = μ, ψ̈ = ν."""
    meas = Measurement(t_T=0.0, x_L=0.0, y_L=0.0, psi_rad=psi, v_U=v, r_rad_per_T=r,
                       ydot_U=0.0, cos_psi=math.cos(psi), sin_psi=math.sin(psi))
    return kc.invert_model(mu, nu, meas, ComputedTorque(design=c).params())


def independent_demand_deg(ref, c, t):
    """max(|δs|, |δb|) on a grid: compiled reference kernel + Eqs. (30)-(31) with μ = ÿ_d,
    ν = ψ̈_d at the on-trajectory state (v from Eq. 25)."""
    q = ref.evaluate(t)
    worst = 0.0
    for y, yd, ydd, psi, r, rdd in q:
        v = (yd - c.u * math.sin(psi)) / math.cos(psi)
        worst = max(worst, *map(abs, rudders_from_law_deg(c, psi, v, r, ydd, rdd)))
    return worst


@pytest.fixture(scope="module")
def omega_sat():
    """§4.4's trajectory-only ω_sat at 30° by the reproduction's own bisection."""
    return SteadyState(samples=65536).saturation(C, 30.0, tol=1e-11).estimate


@pytest.mark.parametrize("omega", [1.5, 2.0, 3.0])
def test_time_scale_of_sines_is_omega_over_omega_sat(omega, omega_sat):
    s = shaping.time_scale(table2_reference(omega), C, 30.0, 20.0)
    assert s == pytest.approx(omega / omega_sat, rel=1e-6)


def test_time_scale_is_one_below_omega_sat_and_none_below_the_minimum(omega_sat):
    assert shaping.time_scale(table2_reference(0.9 * omega_sat), C, 30.0, 20.0) == 1.0
    w_min, d_min = SteadyState().minimum(C)
    assert 0.4 < w_min < 0.5 and 0.8 < d_min < 1.0          # ~0.88° near ω = 0.45
    assert shaping.time_scale(table2_reference(2.0), C, 0.8 * d_min, 20.0) is None
    # at a 5° limit only a band of ω is feasible: the stretch lands inside it
    s = shaping.time_scale(table2_reference(2.0), C, 5.0, 20.0)
    assert s is not None and shaping.scaled_demand(table2_reference(2.0), C, 20.0, s) <= 5.0
    assert SteadyState().max_rudder_deg(0.05, C) > 5.0       # slow sines need ~9°: infeasible


def test_numpy_evaluation_is_the_reference_and_its_derivatives():
    """``evaluate_packed`` (numpy, what shaping, feasibility and the NMPC preview read)
    against mathematics: Table 2's sines in closed form, the waypoints passed through,
    and every first and second derivative the central difference of the row above it, on
    sines, waypoints and a joined, time-scaled reference (C² through its join). The
    compiled kernels the simulator flies give the same rows (one reference for all)."""
    t = np.linspace(-1.0, 25.0, 2601)
    joined = ShapedReference(base=WAYPOINTS, time_scale=1.7, join_T=3.0, join_y=(0.4, -0.2),
                             join_psi=(0.5, 0.1))
    w = 1.3
    q = shaping.evaluate_packed(table2_reference(w).pack(), t)
    closed = [2 * np.sin(w * t), 2 * w * np.cos(w * t), -2 * w * w * np.sin(w * t),
              np.cos(w * t), -w * np.sin(w * t), -w * w * np.cos(w * t)]
    np.testing.assert_allclose(q, closed, rtol=0, atol=1e-12)
    at_points = shaping.evaluate_packed(WAYPOINTS.pack(), np.array(WAYPOINTS.t))
    np.testing.assert_allclose(at_points[0], WAYPOINTS.y, atol=1e-12)
    np.testing.assert_allclose(np.degrees(at_points[3]), WAYPOINTS.psi_deg, atol=1e-10)
    h, run = 1e-5, t[t > 0.0]  # a run's times (before 0 a join is not defined)
    for ref in (table2_reference(w), WAYPOINTS, joined):
        f, fp, fm = (shaping.evaluate_packed(ref.pack(), run + d) for d in (0.0, h, -h))
        for ch in (0, 3):
            np.testing.assert_allclose(f[ch + 1], (fp[ch] - fm[ch]) / (2 * h), atol=1e-7)
            np.testing.assert_allclose(f[ch + 2], (fp[ch + 1] - fm[ch + 1]) / (2 * h), atol=1e-5)
        np.testing.assert_allclose(shaping.evaluate_packed(ref.pack(), t), ref.evaluate(t).T,
                                   rtol=0, atol=1e-12)
    assert np.ptp(shaping.evaluate_packed(joined.pack(), t)[2]) > 0.1  # a real curvature


@pytest.mark.parametrize("base", [SumOfSines.seed(2.0, 1.0, 2.0, "cos"), WAYPOINTS])
def test_unit_time_scale_without_join_is_the_original(base):
    t = np.linspace(0.0, 30.0, 3001)
    shaped = ShapedReference(base=base, time_scale=1.0)
    np.testing.assert_allclose(shaped.evaluate(t), base.evaluate(t), rtol=0, atol=1e-12)


@pytest.mark.parametrize("base", [SumOfSines.seed(2.0, 1.0, 2.0, "cos"), WAYPOINTS])
def test_time_scaled_reference_has_exact_chain_rule_derivatives(base):
    s, t = 2.5, np.linspace(0.0, 50.0, 2001)
    got = ShapedReference(base=base, time_scale=s).evaluate(t)
    want = base.evaluate(t / s) * np.array([1, 1 / s, 1 / s ** 2] * 2)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_join_starts_at_the_initial_state_and_is_the_desired_reference_after_tau():
    x0 = Initial(y=0.3, psi_deg=30.0, v=0.1, r_deg_per_T=5.0)
    base = SumOfSines.seed(2.0, 1.0, 2.0, "cos")
    ref = shaping.joined(base, x0, C, 2.0, time_scale=1.5)
    q0 = ref.evaluate(0.0)[0]
    psi0 = math.radians(30.0)
    np.testing.assert_allclose(q0[[0, 1, 3, 4]],
                               [0.3, math.sin(psi0) + 0.1 * math.cos(psi0), psi0,
                                math.radians(5.0)], atol=1e-12)
    t = np.linspace(2.0, 20.0, 500)
    np.testing.assert_allclose(ref.evaluate(t), ShapedReference(base=base, time_scale=1.5)
                               .evaluate(t), atol=1e-10)
    # C² through τ: values, slopes, accelerations meet from both sides
    a, b = ref.evaluate([2.0 - 1e-9, 2.0 + 1e-9])
    np.testing.assert_allclose(a, b, atol=1e-6)


@pytest.mark.parametrize("name,mode", [("seed-ct", "both"), ("seed-sliding", "join"),
                                       ("seed-adaptive-dist10", "both")])
def test_shaped_reference_demand_stays_inside_the_limit_on_a_dense_grid(name, mode):
    sc = builtin(name, limit_deg=30.0)
    shaped, outcome = shaping.shape(sc, Shaping(mode=mode, margin=0.1))
    assert outcome.feasible
    t = np.arange(0.0, sc.settings.t_final + 1e-9, 2e-3)
    assert independent_demand_deg(shaped.reference, C, t) <= 27.0 * (1 + 1e-7)
    if name == "seed-ct":  # its own reference needs more than the limit: shaping did work
        assert independent_demand_deg(sc.reference, C, t[:5000]) > 30.0


def test_waypoint_reference_joined_stays_inside_the_limit():
    sc = dataclasses.replace(builtin("seed-ct", limit_deg=20.0), reference=WAYPOINTS)
    shaped, outcome = shaping.shape(sc, Shaping(mode="both", margin=0.0))
    assert outcome.feasible and outcome.join_T > 0
    t = np.arange(0.0, 30.0, 2e-3)
    assert independent_demand_deg(shaped.reference, C, t) <= 20.0 * (1 + 1e-7)


def test_joined_closed_loop_tracks_exactly_and_commands_the_inverse_dynamics():
    """Starting on the shaped reference, the servo terms vanish: the computed-torque run on
    the exact model commands the inverse-dynamics rudders."""
    sc = builtin("seed-ct", limit_deg=30.0)
    sc = dataclasses.replace(sc, settings=dataclasses.replace(sc.settings, t_final=8.0,
                                                              save_every=10))
    shaped, _ = shaping.shape(sc, Shaping(mode="both"))
    res = simulate(shaped)
    assert res.stable and res.metrics["max_error_y_L"] < 1e-7
    ds, db = shaping.demand_series(shaped.reference, C, res.t)
    tab = res.table()
    # RK4 (dt = 1e-3) errors times the servo gains; the reference is C² only at τ
    assert np.abs(tab["delta_s_cmd_deg"] - ds).max() < 1e-4
    assert np.abs(tab["delta_b_cmd_deg"] - db).max() < 1e-4
    assert res.metrics["saturated_fraction"] == 0.0


def test_slowing_the_vehicle_along_the_same_path_leaves_the_demand_unchanged():
    """At forward speed k·u the same path is y_d(k t): ẏ, v, r scale with k, ÿ, v̇, ṙ with
    k², like the rudder force b u² δ — the demand is identical (this model, drag off)."""
    base = SumOfSines.seed(2.0, 1.0, 2.0, "cos")
    d1 = shaping.demand(base, C, 20.0)
    for k in (0.8, 0.5, 0.25):
        dk = shaping.demand(ShapedReference(base=base, time_scale=1 / k), C.replace(u=k),
                            20.0 / k)
        assert dk.stern_max_deg == pytest.approx(d1.stern_max_deg, rel=1e-9)
        assert dk.bow_max_deg == pytest.approx(d1.bow_max_deg, rel=1e-9)


def test_scenario_files_take_shaping_keys():
    sc = load_scenario("seed-ct", ["reference.shaping=both", "rudders.limit_deg=30",
                                   "reference.shaping_margin=0.2"])
    assert isinstance(sc.reference, ShapedReference) and sc.reference.time_scale > 1
    assert sc.reference.shaping == Shaping(mode="both", margin=0.2)
    with pytest.raises(ConfigError, match="reference.shaping"):
        load_scenario("seed-ct", ["reference.shaping=fast"])
    with pytest.raises(ConfigError, match="shaping_margin"):
        load_scenario("seed-ct", ["reference.shaping_margin=1.0"])
    plain = load_scenario("seed-ct", ["reference.shaping=none"])
    assert isinstance(plain.reference, SumOfSines)


def test_infeasible_join_warns_once_and_keeps_the_least_demand():
    with pytest.warns(UserWarning, match="cannot meet the rudder limit"):
        sc = load_scenario("seed-ct", ["reference.shaping=join", "rudders.limit_deg=30"])
    assert sc.reference.join_T > 0


def test_a_single_rudder_vehicle_is_refused_in_one_line():
    c = C.replace(Y_delta_b=0.0, N_delta_b=0.0)
    with pytest.raises(ConfigError, match="single"):
        shaping.demand(SumOfSines.seed(2.0, 1.0, 2.0, "cos"), c, 10.0)
