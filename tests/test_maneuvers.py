"""Maneuvers: the linear steady turn in closed form, the track's geometry, NPS AUV II against
a transcription of MSS npsauv.m, and the command line."""
import dataclasses
import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from auvtrack.cli import main
from auvtrack.maneuvers import Maneuver, rudder_command, steady_state_linear, turning_circle, zigzag
from auvtrack.model.vehicle import load_vehicle


def linear(name):
    v = load_vehicle(name)
    return dataclasses.replace(v, drag=dataclasses.replace(v.drag, enabled=False))


@pytest.mark.parametrize("rudders", ["stern", "bow", "both"])
def test_steady_turn_of_the_linear_model_is_the_steady_state_of_eqs_21_22(rudders):
    """0 = a [v, r] u + b δ u², solved by hand for the 2×2 system (Cramer's rule)."""
    veh = linear("seed-physical")
    res = turning_circle(veh, Maneuver(rudder_deg=10.0, rudders=rudders))
    m = veh.coefficients.model_matrices()
    a, b = m["a"], m["b"]
    ds, db = res.command_deg
    f1, f2 = -(b[0, 0] * ds + b[0, 1] * db), -(b[1, 0] * ds + b[1, 1] * db)  # u = 1
    det = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
    v_ss, r_ss = (f1 * a[1, 1] - a[0, 1] * f2) / det, (a[0, 0] * f2 - a[1, 0] * f1) / det
    assert res.metrics["steady_yaw_rate_rad_per_T"] == pytest.approx(r_ss, rel=1e-9)
    assert res.metrics["steady_sway_velocity_U"] == pytest.approx(v_ss, rel=1e-9)
    assert res.metrics["steady_yaw_rate_deg_per_T"] == pytest.approx(math.degrees(r_ss), rel=1e-9)
    if rudders == "both":  # yaw moments add: the bow rudder has the opposite sign on this vehicle
        assert res.command_deg == (10.0, -10.0)


def test_seed_per_degree_and_per_radian_turns():
    seed = turning_circle(linear("seed")).metrics
    phys = turning_circle(linear("seed-physical")).metrics
    assert seed["steady_yaw_rate_rad_per_T"] == pytest.approx(-25.0725, abs=1e-4)
    assert seed["steady_sway_velocity_U"] == pytest.approx(6.7671, abs=1e-4)
    assert 1 / abs(phys["steady_yaw_rate_rad_per_T"]) == pytest.approx(2.2852, abs=1e-4)


def test_turning_circle_track_is_the_circle_of_the_steady_turn():
    """After the transient the centre of gravity runs on a circle of diameter 2 √(u²+v²)/|r|;
    advance, transfer and tactical diameter are read off the track at 90° and 180°."""
    res = turning_circle(linear("seed-physical"))
    m, X, t = res.metrics, res.states, res.t
    last = t >= t[-1] - 2 * math.pi / abs(m["steady_yaw_rate_rad_per_T"])
    width = X[last, 1].max() - X[last, 1].min()
    height = X[last, 0].max() - X[last, 0].min()
    assert width == pytest.approx(m["steady_diameter_L"], rel=1e-5)
    assert height == pytest.approx(m["steady_diameter_L"], rel=1e-5)
    h = res.heading_change_deg
    i = np.searchsorted(t, m["time_to_90_deg_T"])
    assert h[i - 1] < 90 <= h[i]
    assert m["advance_L"] == pytest.approx(abs(X[i, 0]), abs=2e-3)
    assert m["transfer_L"] == pytest.approx(abs(X[i, 1]), abs=2e-3)
    assert m["tactical_diameter_L"] > m["transfer_L"] > 0
    assert m["steady_diameter_m"] == pytest.approx(m["steady_diameter_L"] * 5.3)


def test_zigzag_reverses_at_the_switch_heading_and_starts_as_the_turning_circle():
    veh = linear("seed-physical")
    z = zigzag(veh, Maneuver(kind="zigzag", rudder_deg=20.0))
    c = turning_circle(veh, Maneuver(rudder_deg=20.0, dt=z.metrics["dt_T"], t_final=z.t[-1]))
    sw = z.switch_t
    assert len(sw) >= 3 and z.metrics["name"] == "20/20"
    before = z.t < sw[0]
    np.testing.assert_array_equal(z.states[before], c.states[:before.sum()])
    h, r = z.heading_change_deg, np.degrees(np.abs(z.states[:, 4]))
    for k, s in enumerate(sw):
        i = int(round(s / z.metrics["dt_T"]))
        assert abs(abs(h[i]) - 20.0) <= r[i] * z.metrics["dt_T"] + 1e-9
        assert z.sign[i] == (-1.0 if k % 2 == 0 else 1.0)
    m = z.metrics
    assert m["first_overshoot_deg"] == pytest.approx(h[(z.t >= sw[0]) & (z.t <= sw[1])].max() - 20)
    assert 0 < m["first_overshoot_deg"] < m["second_overshoot_deg"] < 20
    assert m["period_T"] == pytest.approx(sw[2] - sw[0])


# --- NPS AUV II against MSS npsauv.m -------------------------------------------------

def npsauv_horizontal(stations):
    """Sway/yaw of MSS npsauv.m (w = p = q = 0, surge held at u), dimensional, written from
    that file: M ν̇ = τ with M = MRB + MA, the hydrodynamic terms, the rudder, and the
    strip-theory cross-flow drag over ``stations`` (MSS: xL = -L/2 : L/10 : L/2)."""
    L, rho, mass, Iz = 5.3, 1000.0, 5454.54, 13587.0
    r2, r3, r4, r5 = (0.5 * rho * L ** k for k in (2, 3, 4, 5))
    Yvdot, Yrdot, Yv, Yr, Ydr = -5.5e-2, 1.2e-3, -1.0e-1, 3.0e-2, 2.7e-2
    Nvdot, Nrdot, Nv, Nr, Ndr = 1.2e-3, -3.4e-3, -7.4e-3, -1.6e-2, -1.3e-2
    M = np.array([[mass - r3 * Yvdot, -r4 * Yrdot], [-r4 * Nvdot, Iz - r5 * Nrdot]])
    xs, dx = stations

    def rhs(t, s, u, delta):
        v, r = s[3], s[4]
        w = v + xs * r
        cy, cn = np.sum(dx * 0.5 * 0.6 * w * np.abs(w)), np.sum(dx * 0.5 * 0.6 * w * np.abs(w) * xs)
        Y = r2 * Yv * u * v + r3 * Yr * u * r - mass * u * r + r2 * Ydr * u * u * delta - rho / 2 * cy
        N = r3 * Nv * u * v + r4 * Nr * u * r + r3 * Ndr * u * u * delta - rho / 2 * cn
        vdot, rdot = np.linalg.solve(M, [Y, N])
        psi = s[2]
        return [u * math.cos(psi) - v * math.sin(psi), u * math.sin(psi) + v * math.cos(psi), r,
                vdot, rdot]

    return rhs


def mss_steady_turn(stations, u=1.5, delta_deg=10.0):
    sol = solve_ivp(npsauv_horizontal(stations), (0, 300), np.zeros(5),
                    args=(u, math.radians(delta_deg)), method="DOP853", rtol=1e-11, atol=1e-12)
    return sol.y[3, -1], sol.y[4, -1]  # v [m/s], r [rad/s]


def test_nps_auv_ii_steady_turn_matches_npsauv_m():
    """With the drag integral over the hull (a fine trapezoid), the transcription of MSS
    npsauv.m and auvtrack's nps-auv-ii agree; MSS's own 11-station sum (1.1 L of hull
    strips, dx = L/10) adds drag and turns the vehicle more slowly, by 2.5 %."""
    L, U = 5.3, 1.5
    T = L / U
    m = turning_circle(load_vehicle("nps-auv-ii-1994")).metrics
    fine = np.linspace(-L / 2, L / 2, 20001)
    w = np.full(fine.size, fine[1] - fine[0])
    w[[0, -1]] /= 2
    v, r = mss_steady_turn((fine, w))
    assert m["steady_yaw_rate_rad_per_T"] == pytest.approx(r * T, rel=2e-5)
    assert m["steady_sway_velocity_U"] == pytest.approx(v / U, rel=2e-5)
    v_mss, r_mss = mss_steady_turn((np.linspace(-L / 2, L / 2, 11), np.full(11, L / 10)))
    assert r_mss * T / m["steady_yaw_rate_rad_per_T"] == pytest.approx(0.975, abs=0.002)


def test_maneuver_command_line(tmp_path, capsys):
    out = tmp_path / "o"
    code = main(["maneuver", "turning-circle", "--vehicle", "seed-physical", "--rudders", "both",
                 "--rudder-deg", "15", "--json", "--out", str(out)])
    m = json.loads(capsys.readouterr().out)
    assert code == 0 and (m["stern_rudder_deg"], m["bow_rudder_deg"]) == (15.0, -15.0)
    assert m["rudders"] == "both" and m["rudder_unit"] == "rad" and m["steady_yaw_rate_deg_per_T"] < 0
    assert (out / "figure.png").read_bytes()[:4] == b"\x89PNG"
    assert json.loads((out / "maneuver.json").read_text()) == m
    for argv, message in ((["zigzag", "--vehicle", "nps-auv-ii", "--rudders", "bow"], "single stern rudder"),
                          (["zigzag", "--rudder-deg", "0"], "rudder_deg must be in (0, 90]"),
                          (["turning-circle", "--switch-deg", "5"], "--switch-deg is for the zigzag"),
                          (["zigzag", "--vehicle", "nope"], "unknown vehicle 'nope'")):
        code = main(["maneuver", *argv, "--out", str(tmp_path / "bad")])
        err = capsys.readouterr().err
        assert code == 2 and message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "bad").exists()
