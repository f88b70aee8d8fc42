"""SI units at the edges: an SI scenario is the normalized one, its outputs scaled."""
import json
import math

import numpy as np
import pytest

from auvtrack.model import units
from auvtrack.cli import main
from auvtrack.schema import ConfigError
from auvtrack.config.scenarios import load_scenario
from auvtrack.engine.simulate import simulate
from auvtrack.model.vehicle import load_vehicle

V = load_vehicle("seed-physical")
L, U = V.length_m, V.speed_m_per_s
T = L / U

NORMALIZED = """
name = "n"
vehicle = "seed-physical"
[controller]
kind = "computed_torque"
lambda = 1.0
[reference]
kind = "sines"
y = [{ amplitude = 2.0, omega = 0.2 }]
psi = [{ amplitude_rad = 0.4, omega = 0.2, phase_deg = 90.0 }]
[initial]
y = 0.1
v = 0.02
psi_deg = 18.0
r_deg_per_T = 1.0
[rudders]
limit_deg = 30.0
rate_limit_deg_per_T = 60.0
servo_time_constant = 0.05
[[disturbances]]
channel = "bow"
fraction = 0.05
t_start = 2.0
t_end = 6.0
[settings]
dt = 0.001
t_final = 8.0
"""


def si_text():
    return f"""
name = "n"
vehicle = "seed-physical"
[controller]
kind = "computed_torque"
lambda = 1.0
[reference]
kind = "sines"
y = [{{ amplitude = {2.0 * L!r}, omega = {0.2 / T!r} }}]
psi = [{{ amplitude_rad = 0.4, omega = {0.2 / T!r}, phase_deg = 90.0 }}]
[initial]
y = {0.1 * L!r}
v = {0.02 * U!r}
psi_deg = 18.0
r_deg_per_s = {1.0 / T!r}
[rudders]
limit_deg = 30.0
rate_limit_deg_per_s = {60.0 / T!r}
servo_time_constant = {0.05 * T!r}
[[disturbances]]
channel = "bow"
fraction = 0.05
t_start = {2.0 * T!r}
t_end = {6.0 * T!r}
[settings]
units = "si"
dt = {0.001 * T!r}
t_final = {8.0 * T!r}
"""


def test_si_names_and_factors():
    assert units.si_name("t_T", L, T) == ("t_s", T)
    assert units.si_name("y_d_L", L, T) == ("y_d_m", L)
    assert units.si_name("v_U", L, T) == ("v_m_per_s", pytest.approx(U))
    assert units.si_name("yddot_d_U_per_T", L, T) == ("yddot_d_m_per_s2", pytest.approx(U / T))
    assert units.si_name("psiddot_d_deg_per_T2", L, T) == ("psiddot_d_deg_per_s2", T ** -2)
    assert units.si_name("r_deg_per_T", L, T) == ("r_deg_per_s", 1 / T)
    assert units.si_name("delta_b_deg", L, T) == ("delta_b_deg", 1.0)


def test_si_run_equals_the_normalized_run_scaled(tmp_path):
    a, b = tmp_path / "n.toml", tmp_path / "s.toml"
    a.write_text(NORMALIZED)
    b.write_text(si_text())
    sn, ss = load_scenario(str(a)), load_scenario(str(b))
    assert ss.settings.units == "si" and ss.settings.n_steps == sn.settings.n_steps == 8000
    rn, rs = simulate(sn), simulate(ss)
    norm = units.columns(rn.table(), V)
    si = units.columns(rs.table(), V)
    assert set(si) == set(norm) and "t_s" in si and "yddot_d_m_per_s2" in si
    for name in si:
        scale = np.max(np.abs(norm[name])) or 1.0
        np.testing.assert_allclose(si[name], norm[name], rtol=1e-12, atol=1e-12 * scale,
                                   err_msg=name)
    np.testing.assert_allclose(si["y_m"], rn.column("y_L") * L, rtol=1e-12, atol=1e-12 * L)
    np.testing.assert_allclose(si["t_s"], rn.t * T, rtol=1e-12)
    mn, ms = units.metrics(rn.metrics, V), units.metrics(rs.metrics, V)
    assert ms["rms_error_y_m"] == pytest.approx(rn.metrics["rms_error_y_L"] * L, rel=1e-12)
    assert ms["t_end_s"] == pytest.approx(8.0 * T, rel=1e-12) and mn.keys() == ms.keys()


def test_si_scenario_refuses_normalized_keys(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(si_text().replace("r_deg_per_s", "r_deg_per_T"))
    with pytest.raises(ConfigError, match="r_deg_per_T is in normalized units; with units = "
                                          "\"si\" give r_deg_per_s"):
        load_scenario(str(f))
    with pytest.raises(ConfigError, match="units"):
        load_scenario(str(f), ['settings.units="metric"'])


def test_cli_units_si(tmp_path, capsys):
    f = tmp_path / "n.toml"
    f.write_text(NORMALIZED)
    code = main(["run", "--scenario", str(f), "--units", "si", "--json", "--out", str(tmp_path / "o")])
    m = json.loads(capsys.readouterr().out)
    assert code == 0 and m["units"] == "si" and "rms_error_y_m" in m and "rms_error_y_L" not in m
    header = (tmp_path / "o" / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert header[:6] == ["t_s", "x_m", "y_m", "psi_deg", "v_m_per_s", "r_deg_per_s"]
    code = main(["run", "--scenario", str(f)])
    assert code == 0 and " L, psi" in capsys.readouterr().out
    assert math.isclose(T, 5.3 / 1.5)
