"""The python-control bridge: the plant's linearization is Eqs. (21)-(22), and python-control
integrating the closed loop gives what the compiled simulator gives."""
import dataclasses

import control
import numpy as np
import pytest

from auvtrack.control.baselines import LQR
from auvtrack.model.disturbances import StepDisturbance
from auvtrack.interop import closed_loop_system, plant_system
from auvtrack.model.references import SumOfSines
from auvtrack.config.scenarios import load_scenario
from auvtrack.engine.simulate import Scenario, simulate
from auvtrack.model.vehicle import Coefficients


def test_plant_linearization_is_eqs_21_22():
    c = Coefficients()
    m = c.model_matrices()
    sys = plant_system(c)
    assert sys.state_labels == ["x_L", "y_L", "psi_rad", "v_U", "r_rad_per_T"]
    assert sys.input_labels == ["delta_s_deg", "delta_b_deg"]
    lin = sys.linearize(np.zeros(5), np.zeros(2))
    a, b = np.asarray(lin.A), np.asarray(lin.B)
    np.testing.assert_allclose(a[3:, 3:], c.u * m["a"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(b[3:, :], c.u ** 2 * m["b"], rtol=0, atol=1e-12)
    # kinematics (23), (25): ẏ = u ψ + v, ψ̇ = r; no rudder enters them
    want = np.zeros((2, 5))
    want[0, 2], want[0, 3], want[1, 4] = c.u, 1.0, 1.0
    np.testing.assert_allclose(a[1:3], want, rtol=0, atol=1e-12)
    assert np.all(b[:3] == 0) and np.all(a[3:, :3] == 0)
    # ẋ = u cos ψ - v sin ψ is flat at ψ = 0 (forward differences leave -u eps/2 = -5e-7)
    np.testing.assert_allclose(a[0], [0, 0, 0, 0, 0], atol=1e-6)


def test_plant_at_a_different_speed_scales_as_u_and_u_squared():
    c = Coefficients(u=1.5)
    lin = plant_system(c).linearize(np.zeros(5), np.zeros(2))
    m = c.model_matrices()
    np.testing.assert_allclose(np.asarray(lin.A)[3:, 3:], 1.5 * m["a"], atol=1e-12)
    np.testing.assert_allclose(np.asarray(lin.B)[3:], 2.25 * m["b"], atol=1e-12)


def test_plant_in_a_constant_current_drifts_with_it_at_rest():
    """Rudders at zero from rest: v and r stay zero (no load acts), and the vehicle moves at
    (u + cx, cy) over ground, the closed form of Eqs. (23)-(25) with the current added."""
    from auvtrack.model.currents import Current
    cur = Current(speed_U=0.2, direction_deg=45.0)
    cx, cy = cur.velocity_U()
    t = np.linspace(0.0, 10.0, 101)
    out = control.input_output_response(
        plant_system(current=cur), t, 0, X0=np.zeros(5), solve_ivp_method="DOP853",
        solve_ivp_kwargs={"rtol": 1e-12, "atol": 1e-12})
    x = np.asarray(out.states)
    np.testing.assert_allclose(x[0], (Coefficients().u + cx) * t, rtol=0, atol=1e-10)
    np.testing.assert_allclose(x[1], cy * t, rtol=0, atol=1e-10)
    assert np.all(x[2:] == 0.0)
    assert cx == pytest.approx(0.2 * np.cos(np.pi / 4)) and cy == pytest.approx(cx)


def test_plant_refuses_a_random_current():
    from auvtrack.model.currents import Current
    with pytest.raises(ValueError, match="plant_system: a Gauss-Markov current"):
        plant_system(current=Current(speed_U=0.2, speed_std_U=0.05))


def _against_simulate(sc, tol=1e-6):
    res = simulate(sc)
    sys = closed_loop_system(sc)
    out = control.input_output_response(
        sys, res.t, 0, X0=sys.initial_state, solve_ivp_method="DOP853",
        solve_ivp_kwargs={"rtol": 1e-11, "atol": 1e-12})
    y = np.asarray(out.outputs)
    assert np.max(np.abs(y[1] - res.column("y_L"))) < tol
    assert np.max(np.abs(y[2] - np.radians(res.column("psi_deg")))) < tol
    assert np.max(np.abs(y[3] - res.column("v_U"))) < tol
    return sys, out, res


def test_closed_loop_of_seed_ct_agrees_with_simulate_over_10_T():
    sys, out, res = _against_simulate(load_scenario("seed-ct", ["settings.t_final=10",
                                                                "settings.save_every=20"]))
    assert sys.noutputs == 7 and sys.nstates == 5
    y = np.asarray(out.outputs)
    rudder_scale = np.max(np.abs(res.column("delta_b_deg")))
    assert np.max(np.abs(y[6] - res.column("delta_b_deg"))) < 1e-6 * rudder_scale


def test_closed_loop_with_state_disturbance_and_servo_agrees_with_simulate():
    """The PID's integrators, a constant bow-rudder disturbance and the rudder servo, as
    python-control integrates them. (A smooth loop: where the right-hand side jumps — a
    disturbance switching on mid-run, anti-windup switching — fixed-step RK4 is first order
    and the two differ by O(dt), ~1e-5 here.)"""
    sc = load_scenario("baseline-pid", ["settings.t_final=10", "settings.save_every=20",
                                        "controller.anti_windup=false",
                                        "rudders.rate_limit_deg_per_T=100000",
                                        "rudders.servo_time_constant=0.02"])
    sc = dataclasses.replace(sc, disturbances=(StepDisturbance("bow", 0.2, 0.0, 60.0),))
    sys, out, res = _against_simulate(sc, tol=1e-8)
    assert sys.nstates == 5 + 2 + 2 and sys.state_labels[5] == "delta_s_servo_deg"
    integral = np.asarray(out.states)[7]
    np.testing.assert_allclose(integral, res.column("integral_error_y_L_T"), rtol=0, atol=1e-8)
    assert np.ptp(integral) > 1e-3  # the integrator moved
    servo = np.asarray(out.states)[6]
    np.testing.assert_allclose(servo, res.column("delta_b_servo_deg"), rtol=0, atol=1e-6)


def test_lqr_closed_loop_linearization_through_the_bridge():
    """python-control's linearize of the LQR loop at straight-line cruise, x dropped, has
    the eigenvalues python-control's lqr designed."""
    law = LQR()
    sys = closed_loop_system(Scenario(controller=law, reference=SumOfSines()))
    lin = sys.linearize(np.zeros(5), np.zeros(2))
    eig = np.sort_complex(np.linalg.eigvals(np.asarray(lin.A)[1:, 1:]))
    np.testing.assert_allclose(eig, np.sort_complex(law.design_gains()[1]), rtol=0, atol=1e-9)


def test_closed_loop_refuses_what_has_no_continuous_model():
    with pytest.raises(ValueError, match="sensor noise"):
        closed_loop_system(load_scenario("seed-ct", ["noise.y=0.01"]))
    with pytest.raises(ValueError, match="control_period"):
        closed_loop_system(load_scenario("seed-ct", ["settings.control_period=0.01"]))


@pytest.mark.parametrize("velocity", ["water", "ground"])
def test_closed_loop_with_a_constant_current_agrees_with_simulate(velocity):
    """A constant current 0.2 U toward 45°: python-control integrating the bridged loop
    gives the compiled run (x over ground too) within 1e-6 over 10 T, with the law measuring
    the sway velocity through the water or over ground."""
    sc = load_scenario("seed-ct", ["settings.t_final=10", "settings.save_every=20",
                                   "current.speed_U=0.2", "current.direction_deg=45",
                                   f"current.velocity={velocity}"])
    sys, out, res = _against_simulate(sc)
    y = np.asarray(out.outputs)
    assert np.max(np.abs(y[0] - res.column("x_L"))) < 1e-6
    still = simulate(load_scenario("seed-ct", ["settings.t_final=10", "settings.save_every=20"]))
    drift = 0.2 * np.cos(np.radians(45)) * 10  # V_x t at t = 10 T, L
    assert np.max(np.abs(res.column("x_L") - still.column("x_L"))) > 0.5 * drift


def test_closed_loop_refuses_a_gauss_markov_current():
    with pytest.raises(ValueError, match="Gauss-Markov current"):
        closed_loop_system(load_scenario("seed-ct", ["current.speed_U=0.2",
                                                     "current.speed_std_U=0.05"]))
