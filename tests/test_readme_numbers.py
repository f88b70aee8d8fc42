"""The README's and the report's numbers on the rudder unit and on currents are computations:
each is recomputed here, and the current table is checked against a closed form."""
import importlib.util
import math
import re
import warnings
from pathlib import Path

import pytest

from auvtrack.control.laws import SPRWarning
from auvtrack.maneuvers import linear_turn, steady_state_linear
from auvtrack.reproduce import model_report
from auvtrack.reproduce.report import Paragraph
from auvtrack.model.vehicle import load_vehicle

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()


def flat(text: str) -> str:
    return re.sub(r"\s+", " ", text)


def turns():
    return {n: linear_turn(load_vehicle(n)) for n in ("seed", "seed-physical")}


def test_linear_turn_is_the_steady_state_of_eqs_21_22():
    """0 = a [v, r]ᵀ u + b [δs, 0]ᵀ u², solved by Cramer's rule; the radii from it."""
    for name, t in turns().items():
        m = load_vehicle(name).coefficients.model_matrices()
        a, b = m["a"], m["b"]
        f1, f2 = -b[0, 0] * 10.0, -b[1, 0] * 10.0
        det = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
        v, r = (f1 * a[1, 1] - a[0, 1] * f2) / det, (a[0, 0] * f2 - a[1, 0] * f1) / det
        assert (t["v_U"], t["r_rad_per_T"]) == pytest.approx((v, r), rel=1e-12)
        assert t["yaw_radius_L"] == pytest.approx(1 / abs(r), rel=1e-12)
        assert t["path_radius_L"] == pytest.approx(math.hypot(1, v) / abs(r), rel=1e-12)
        assert (v, r) == pytest.approx(steady_state_linear(load_vehicle(name), 10.0, 0.0))


def test_readme_says_the_computed_turns():
    deg, rad = turns()["seed"], turns()["seed-physical"]
    text = flat(README)
    said = (f"the seed's numbers are reproduced only when its rudder derivatives are read per "
            f"degree, and then a 10° stern rudder turns the vehicle on a radius of about "
            f"{deg['yaw_radius_L']:.2f} L (steady yaw rate r ≈ {abs(deg['r_rad_per_T']):.0f} "
            f"rad/T, sway {deg['v_U']:.1f} U)** — u/r = {deg['yaw_radius_L']:.3f} L")
    assert said in text
    assert (f"moves at √(u² + v²) = {math.hypot(1, deg['v_U']):.1f} U on a circle of "
            f"{deg['path_radius_L']:.2f} L, sliding sideways at a drift angle of "
            f"{deg['drift_deg']:.0f}°") in text
    assert (f"**Read per radian, the same vehicle turns on about {rad['yaw_radius_L']:.1f} L** "
            f"(r = {abs(rad['r_rad_per_T']):.3f} rad/T, sway {rad['v_U']:.3f} U)") in text
    for t in (deg, rad):  # the vehicle table's row
        assert (f"−{abs(t['r_rad_per_T']):.{2 if t is deg else 3}f} rad/T, "
                f"{t['v_U']:.{2 if t is deg else 3}f} U: u/r = **"
                f"{t['yaw_radius_L']:.{3 if t is deg else 2}f} L**") in text
        assert f"{t['path_radius_L']:.2f} L |" in text


def test_report_states_the_same_turns():
    section = model_report.section()
    paragraphs = [b.text for b in section.blocks if isinstance(b, Paragraph)]
    text = next(p for p in paragraphs if "per degree" in p)
    deg, rad = turns()["seed"], turns()["seed-physical"]
    assert f"radius of about {deg['yaw_radius_L']:.2f} L" in text
    assert f"r ≈ {abs(deg['r_rad_per_T']):.0f} rad/T, sway {deg['v_U']:.1f} U" in text
    assert f"turns on about {rad['yaw_radius_L']:.1f} L" in text
    assert "0.04 L" in text and "≈ 25 rad/T" in text and "6.8 U" in text and "2.3 L" in text


def _current_effects():
    spec = importlib.util.spec_from_file_location("current_effects",
                                                  ROOT / "examples" / "current_effects.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_readme_current_table_is_what_the_script_computes():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SPRWarning)
        table = _current_effects().table()
    assert table in README
    row = next(line for line in table.splitlines()
               if line.startswith("| computed torque, `seed-physical`"))
    ground = row.split("|")[4]
    e_y, e_psi = (float(x) for x in re.findall(r"([\d.]+) ?(?:L|°)", ground)[:2])
    # ground-track v is off by v_c = 0.02 U: offsets a11 u v_c/λ² and a21 u v_c/λ² (closed form)
    a = load_vehicle("seed-physical").coefficients.model_matrices()["a"]
    lam, v_c = 2.0, 0.02
    assert e_y == pytest.approx(abs(a[0, 0]) * v_c / lam ** 2, rel=0.02)
    assert e_psi == pytest.approx(math.degrees(abs(a[1, 0]) * v_c / lam ** 2), rel=0.02)
    water = row.split("|")[3]
    assert water.startswith(" < 1e-9 L, < 1e-9°")  # water-track v: cancelled
