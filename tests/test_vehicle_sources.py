"""The library vehicle nps-auv-ii against its source, MSS npsauv.m (CRAFT/AUV/models/npsauv.m,
Fossen 2024-06-03, revised 2025-06-05), reduced independently here: the sway/yaw equations of
that file written out dimensionally (SI) and integrated with scipy's DOP853."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from auvtrack.cli import main
from auvtrack.maneuvers import Maneuver, turning_circle, zigzag
from auvtrack.model.actuators import Rudders
from auvtrack.model.vehicle import load_vehicle

# npsauv.m: L, g, W, rho, Iz, Cdy, Hx and the sway/yaw derivatives (x_G = 0)
L, G, W, RHO, IZ = 5.3, 9.81, 53400.0, 1025.0, 13587.0
MASS = W / G
CDY, HX = 0.5, 0.53
YVDOT, YRDOT, YV, YR, YDR = -5.5e-2, 1.2e-3, -1.0e-1, 3.0e-2, 2.7e-2
NVDOT, NRDOT, NV, NR, NDR = 1.2e-3, -3.4e-3, -7.4e-3, -1.6e-2, -1.3e-2
U = 1.5  # m/s, the vehicle file's cruise speed
T = L / U  # s
R2, R3, R4, R5 = (0.5 * RHO * L ** k for k in (2, 3, 4, 5))
STATIONS = -L / 2 + np.arange(11) * L / 10  # for xL = -L/2:dxL:L/2, dxL = L/10
MSS_M = np.array([[MASS - R3 * YVDOT, -R4 * YRDOT],  # MRB + MA, sway/yaw block
                  [-R4 * NVDOT, IZ - R5 * NRDOT]])
TOL = dict(method="DOP853", rtol=1e-11, atol=1e-12)


def mss_rhs(t, s, delta_rad):
    """[x, y, psi, v, r]' of npsauv.m with w = p = q = 0 and the surge held at U: Y_h, N_h,
    tau2 = r2 Ydr u^2 delta_r, tau6 = r3 Ndr u^2 delta_r and the strip-sum cross-flow drag."""
    v, r = s[3], s[4]
    w = v + STATIONS * r
    strip = (L / 10) * CDY * HX * w ** 2 * w / (np.abs(w) + 1e-6)  # drag_term (v+xL r)/Ucf
    Y = (R2 * YV * U * v + R3 * YR * U * r - MASS * U * r + R2 * YDR * U ** 2 * delta_rad
         - RHO / 2 * strip.sum())
    N = (R3 * NV * U * v + R4 * NR * U * r + R3 * NDR * U ** 2 * delta_rad
         - RHO / 2 * (strip * STATIONS).sum())
    vdot, rdot = np.linalg.solve(MSS_M, [Y, N])
    psi = s[2]
    return [U * math.cos(psi) - v * math.sin(psi), U * math.sin(psi) + v * math.cos(psi), r,
            vdot, rdot]


def mss_steady_yaw_rate(rudder_deg):
    """r (rad/s) after 1500 s with the rudder held (hundreds of the slowest time constants)."""
    sol = solve_ivp(mss_rhs, (0.0, 1500.0), np.zeros(5), args=(math.radians(rudder_deg),), **TOL)
    return sol.y[4, -1]


def mss_zigzag_overshoots(rudder_deg):
    """First and second overshoot (deg) of the rudder_deg/rudder_deg zigzag: the rudder is
    reversed at the exact instants (events) the heading change reaches ±rudder_deg."""
    sense = math.copysign(1.0, mss_steady_yaw_rate(rudder_deg))
    switch = math.radians(rudder_deg)
    state, t0, sign, overshoots = np.zeros(5), 0.0, 1.0, []
    for leg in range(3):
        def reached(t, s, delta_rad, sign=sign):
            return sense * s[2] - sign * switch
        reached.terminal = True
        sol = solve_ivp(mss_rhs, (t0, t0 + 1000.0), state, args=(sign * math.radians(rudder_deg),),
                        events=reached, dense_output=True, **TOL)
        assert sol.status == 1  # the switch was reached
        if leg:
            heading = -sign * sense * sol.sol(np.linspace(sol.t[0], sol.t[-1], 100001))[2]
            overshoots.append(math.degrees(heading.max()) - rudder_deg)
        state, t0, sign = sol.y[:, -1], sol.t[-1], -sign
    return overshoots


@pytest.fixture(scope="module")
def nps():
    return load_vehicle("nps-auv-ii")


def test_the_file_holds_the_numbers_of_npsauv_m(nps):
    c, d = nps.coefficients, nps.drag
    assert (nps.length_m, nps.speed_m_per_s, nps.rudder_unit, nps.rudders) == (L, U, "rad", "stern")
    assert c.m == pytest.approx(MASS / R3, rel=1e-12)
    assert c.I_z == pytest.approx(IZ / R5, rel=1e-12)
    assert (c.x_G, c.Y_vdot, c.Y_rdot, c.N_vdot, c.N_rdot) == (0.0, YVDOT, YRDOT, NVDOT, NRDOT)
    assert (c.Y_v, c.Y_r, c.N_v, c.N_r, c.Y_delta_s, c.N_delta_s) == (YV, YR, NV, NR, YDR, NDR)
    # the strip sum: (rho/2) sum dxL Cdy Hx w|w| over (rho/2) L^2 U^2 -> sum (dxL/L) Cdy (Hx/L)
    xi, weight = d.quadrature()
    np.testing.assert_allclose(xi, STATIONS / L, atol=1e-15)
    np.testing.assert_allclose(weight, np.full(11, 0.1 * CDY * HX / L), rtol=1e-14)
    assert (nps.actuators.limit_deg, nps.actuators.servo_time_constant_s) == (20.0, 0.1)


def test_actuator_defaults_normalize_the_servo(nps):
    r = nps.default_rudders()
    tau = 0.1 / T  # 0.1 s in T = L/U
    assert r.limit_deg == 20.0 and r.servo_time_constant == pytest.approx(tau, rel=1e-14)
    # no rate limit in npsauv.m: the limit is the fastest a first-order servo moves inside ±20°
    assert r.rate_limit_deg_per_T == pytest.approx(40.0 / tau, rel=1e-14)
    seed = load_vehicle("seed").default_rudders()
    assert (seed.limit_deg, seed.rate_limit_deg_per_T) == (30.0, 0.0)


@pytest.mark.parametrize("rudder_deg", [10.0, 20.0])
def test_turning_circle_yaw_rate_is_that_of_npsauv_m(nps, rudder_deg):
    got = turning_circle(nps, Maneuver(rudder_deg=rudder_deg)).metrics["steady_yaw_rate_rad_per_T"]
    ref = mss_steady_yaw_rate(rudder_deg) * T
    assert got == pytest.approx(ref, rel=5e-3)  # the target
    assert got == pytest.approx(ref, rel=1e-5)  # a fixed point: no step error


@pytest.mark.parametrize("rudder_deg", [10.0, 20.0])
def test_zigzag_overshoots_are_those_of_npsauv_m(nps, rudder_deg):
    ref = mss_zigzag_overshoots(rudder_deg)
    m = zigzag(nps, Maneuver(kind="zigzag", rudder_deg=rudder_deg)).metrics
    assert m["first_overshoot_deg"] == pytest.approx(ref[0], rel=5e-3)
    assert m["second_overshoot_deg"] == pytest.approx(ref[1], rel=5e-3)
    # what is left is the reversal at the first step past the switch heading: it shrinks
    # with the step
    fine = zigzag(nps, Maneuver(kind="zigzag", rudder_deg=rudder_deg, dt=1e-4)).metrics
    assert fine["first_overshoot_deg"] == pytest.approx(ref[0], rel=5e-4)
    assert fine["second_overshoot_deg"] == pytest.approx(ref[1], rel=5e-4)


def test_the_1994_numbers_are_kept():
    old = load_vehicle("nps-auv-ii-1994")
    assert old.coefficients.m == pytest.approx(5454.54 / (0.5 * 1000 * L ** 3), rel=1e-12)
    assert old.drag.rule == "gauss-legendre" and old.drag.profile_height == (0.6 / L, 0.6 / L)


@pytest.mark.parametrize("table, words", [
    ("[actuators]\nlimit_deg = 0.0", "actuators: limit_deg must be positive"),
    ("[actuators]\nservo_time_constant_s = -0.1", "servo_time_constant_s must be >= 0"),
    ("[actuators]\nlimit_deg = inf\nservo_time_constant_s = 0.1", "needs a finite limit_deg"),
    ("[actuators]\nrate = 3.0", "unknown key 'rate'"),
    ("[drag]\nenabled = true\nrule = \"simpson\"", "'simpson' is not allowed"),
])
def test_bad_actuator_and_drag_values_are_one_line(tmp_path, capsys, table, words):
    path = tmp_path / "bad.toml"
    path.write_text('name = "bad"\nrudder_unit = "rad"\n' + table + "\n")
    code = main(["maneuver", "turning-circle", "--vehicle", str(path), "--out",
                 str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and words in err, err
    assert not (tmp_path / "out").exists()


def test_a_scenario_without_rudders_flies_the_vehicles_actuators(tmp_path):
    from auvtrack import load_scenario

    nps = load_scenario(_scenario_file(tmp_path, "nps-auv-ii")).rudders
    assert nps == load_vehicle("nps-auv-ii").default_rudders()
    assert nps.limit_deg == 20.0 and nps.rate_limit_deg_per_T > 0
    own = load_scenario(_scenario_file(tmp_path, "nps-auv-ii", "[rudders]\nlimit_deg = 25.0"))
    assert (own.rudders.limit_deg, own.rudders.rate_limit_deg_per_T) == (25.0, 0.0)
    seed = load_scenario(_scenario_file(tmp_path, "seed")).rudders
    assert seed == Rudders()  # no [actuators]: the default rudders, as before


def _scenario_file(tmp_path, vehicle: str, tables: str = "") -> str:
    path = tmp_path / "s.toml"
    path.write_text(f'name = "s"\nvehicle = "{vehicle}"\n[controller]\nkind = "heading_pid"\n'
                    f"{tables}\n")
    return str(path)
