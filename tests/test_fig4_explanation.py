"""The numbers of docs/explanation/fig4-disturbance.md, recomputed without auvtrack's kernel.

The page's table is printed by auvtrack (the docs' test runs that block and checks its output);
here each of its numbers is derived again from the seed's equations:

* the rudder matrix b = M⁻¹ [[Y_δs, Y_δb], [N_δs, N_δb]] and M⁻¹ from the vehicle files'
  raw coefficients (Eqs. 19-20), the steps of each reading and their w = (Δ1/cos ψ, Δ2);
* the largest rudder of the undisturbed run, the law's command at t = 0 solved from
  Eqs. (28)-(29) by hand;
* each run's verdict and failure time from scipy's DOP853 on the closed loop's error
  dynamics (exact model: ṡ_i = −k_i sat(s_i/Φ_i) + Δ_i), and for the shipped reading on the
  plain-Python plant of ``tests/twins.py`` as well, which checks that reduction.
"""
from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

ROOT = Path(__file__).resolve().parents[1]
PAGE = (ROOT / "docs" / "explanation" / "fig4-disturbance.md").read_text(encoding="utf-8")
VEHICLES = ROOT / "src" / "auvtrack" / "data" / "vehicles"
LAM, K, PHI = 5.0, 10.0, 0.1          # seed §4.3 under disturbance
PSI0 = math.radians(30.0)             # seed §4: [y0, ψ0] = [0, 30°]
T_ON, T_OFF, T_FINAL = 10.0, 20.0, 30.0
COS_MIN = 1e-3                        # the laws' cos ψ = 0 singularity, as auvtrack detects it


class Vehicle:
    """Eqs. (19)-(22) from a vehicle file's raw numbers, rudders per degree."""

    def __init__(self, name: str):
        data = tomllib.loads((VEHICLES / f"{name}.toml").read_text(encoding="utf-8"))
        k = self.k = data["coefficients"]
        per_deg = 1.0 if data["rudder_unit"] == "deg" else math.pi / 180.0
        self.mass = np.array([[k["m"] - k["Y_vdot"], k["m"] * k["x_G"] - k["Y_rdot"]],
                              [k["m"] * k["x_G"] - k["N_vdot"], k["I_z"] - k["N_rdot"]]])
        self.rudder = per_deg * np.array([[k["Y_delta_s"], k["Y_delta_b"]],
                                          [k["N_delta_s"], k["N_delta_b"]]])
        self.u = k["u"]
        self.b = np.linalg.solve(self.mass, self.rudder) * self.u ** 2  # (v̇, ṙ) per degree

    def command_at_start(self) -> np.ndarray:
        """(δs, δb) of the sliding law at t = 0: y = 0, ψ = 30°, v = r = 0 on [2 sin t, sin t]
        (y_d = 0, ẏ_d = 2, ψ_d = 0, ψ̇_d = 1, second derivatives 0); with v = r = 0 Eqs.
        (28)-(29) read [b11 cos ψ, b12 cos ψ; b21, b22] δ = [μ, ν]."""
        eyd, ey = self.u * math.sin(PSI0) - 2.0, 0.0
        epd, ep = -1.0, PSI0
        mu = -LAM * eyd - K * max(-1.0, min(1.0, (eyd + LAM * ey) / PHI))
        nu = -LAM * epd - K * max(-1.0, min(1.0, (epd + LAM * ep) / PHI))
        lhs = self.b * np.array([[math.cos(PSI0)], [1.0]])
        return np.linalg.solve(lhs, [mu, nu])

    def steps(self, channel: str, basis: str, fraction: float = -0.2):
        """[(kind, index, size)] of a reading: kind "rudder" (deg) or "load" (normalized)."""
        start = np.abs(self.command_at_start())
        largest = {"stern": start[0], "bow": start[1]}
        if basis == "own":
            return [("rudder", 0, fraction * largest["stern"]),
                    ("rudder", 1, fraction * largest["bow"])]
        size = fraction * (max(largest.values()) if basis == "run" else 30.0)
        rudders = {"stern": [0], "bow": [1], "both": [0, 1]}
        if channel in rudders:
            return [("rudder", i, size) for i in rudders[channel]]
        row = {"sway": 0, "yaw": 1}[channel]  # the largest load the two rudders make
        return [("load", row, size * self.u ** 2 * np.abs(self.rudder[row]).sum())]

    def w(self, steps) -> np.ndarray:
        """(Δ1/cos ψ, Δ2) of the steps."""
        out = np.zeros(2)
        for kind, i, size in steps:
            out += size * (self.b[:, i] if kind == "rudder"
                           else np.linalg.solve(self.mass, np.eye(2)[i]))
        return out


def error_dynamics(w, k2: float = K, rtol: float = 1e-9):
    """DOP853 on ỹ, dỹ/dt, ψ̃, dψ̃/dt from t = 10 (on the trajectory) under a step w over
    [10, 20): ("stable", state at 20) or ("fails", t of |cos ψ| = 10⁻³). A run that reaches
    t = 20 is stable: without the step (18) holds with η = k, and s returns to the layer."""
    def f(t, z, on):
        ey, eyd, ep, epd = z
        sat1 = max(-1.0, min(1.0, (eyd + LAM * ey) / PHI))
        sat2 = max(-1.0, min(1.0, (epd + LAM * ep) / PHI))
        psi = math.sin(t) + ep
        return [eyd, -LAM * eyd - K * sat1 + on * w[0] * math.cos(psi),
                epd, -LAM * epd - k2 * sat2 + on * w[1]]

    def singular(t, z, on):
        return math.cos(math.sin(t) + z[2]) - COS_MIN  # ψ starts within ±57°: cos ψ > 0
    singular.terminal, singular.direction = True, -1
    sol = solve_ivp(f, (T_ON, T_OFF), np.zeros(4), method="DOP853", rtol=rtol,
                    atol=rtol * 1e-2, events=singular, args=(1.0,))
    if sol.status == 1:
        return "fails", float(sol.t_events[0][0])
    return "stable", sol.y[:, -1]


# --- the page's table --------------------------------------------------------------------

ROW = re.compile(r"^(?P<label>\S.*?)\s{2,}(?P<steps>-?[\d.]+(?:, -?[\d.]+)?)\s+(?P<w1>-?[\d.]+)"
                 r"\s+(?P<w2>-?[\d.]+)\s+(?P<cond>holds|fails)\s+(?P<run>stable|[\w-]+ at "
                 r"[\d.]+ T)\s+(?P<t1>\d+)/12$", re.M)
READINGS = {  # the page's labels -> (vehicle, channel, basis)
    "bow, run's largest (shipped)": ("seed", "bow", "run"),
    "stern, run's largest": ("seed", "stern", "run"),
    "both, run's largest": ("seed", "both", "run"),
    "each rudder, its own largest": ("seed", "each", "own"),
    "sway force, run's largest": ("seed", "sway", "run"),
    "yaw moment, run's largest": ("seed", "yaw", "run"),
    "bow, 30° limit": ("seed", "bow", "limit"),
    "stern, 30° limit": ("seed", "stern", "limit"),
    "both, 30° limit": ("seed", "both", "limit"),
    "sway force, 30° limit": ("seed", "sway", "limit"),
    "yaw moment, 30° limit": ("seed", "yaw", "limit"),
    "per radian: bow, run's largest": ("seed-physical", "bow", "run"),
    "per radian: bow, 30° limit": ("seed-physical", "bow", "limit"),
    "per radian: stern, 30° limit": ("seed-physical", "stern", "limit"),
}


@pytest.fixture(scope="module")
def table():
    rows = {m["label"]: m for m in ROW.finditer(PAGE)}
    assert set(rows) == set(READINGS), "the page's table has other rows than this test"
    return rows


@pytest.fixture(scope="module")
def vehicles():
    return {name: Vehicle(name) for name in ("seed", "seed-physical")}


def test_the_steps_and_their_mismatch_are_the_closed_form(table, vehicles):
    for label, (vehicle, channel, basis) in READINGS.items():
        row, v = table[label], vehicles[vehicle]
        steps = v.steps(channel, basis)
        shown = [float(x) for x in row["steps"].split(", ")]
        assert shown == pytest.approx([s for _, _, s in steps], rel=1e-3), label
        w = v.w(steps)
        assert (float(row["w1"]), float(row["w2"])) == pytest.approx(tuple(w), abs=0.0051), label
        assert row["cond"] == ("holds" if np.abs(w).max() < K else "fails"), label
        assert abs(w[0]) < K, label  # "|w1| stays below k1 = 10 in all of them"


def test_each_verdict_and_failure_time_from_the_error_dynamics(table, vehicles):
    """Both signs of every step; the failure time within 0.02 T of |cos ψ| = 10⁻³ (a
    runaway rudder command, |δ| > 10⁶ deg as cos ψ → 0, may stop auvtrack's run first)."""
    for label, (vehicle, channel, basis) in READINGS.items():
        row, v = table[label], vehicles[vehicle]
        w = v.w(v.steps(channel, basis))
        verdict, at = error_dynamics(w, rtol=1e-7)
        assert error_dynamics(-w, rtol=1e-6)[0] == verdict, f"{label}: the other sign differs"
        if verdict == "stable":
            assert row["run"] == "stable", label
        else:
            t_page = float(re.search(r"at ([\d.]+) T", row["run"])[1])
            assert at - 0.02 <= t_page <= at + 0.006, (label, t_page, at)
        assert (verdict == "stable") == (row["cond"] == "holds"), label


def test_the_shipped_reading_on_the_plain_plant():
    """Eqs. (19)-(25) and the law through ``tests/twins.py`` (numpy solves, no kernel),
    started on the trajectory at t = 10: the heading reaches cos ψ = 10⁻³ when the error
    dynamics say, and when the page says."""
    import twins
    from auvtrack.engine.simulate import Scenario
    from auvtrack.control.laws import SlidingMode
    from auvtrack.model.references import SumOfSines
    from auvtrack.model.vehicle import COEFFICIENT_NAMES, load_vehicle

    seed = Vehicle("seed")
    vehicle = load_vehicle("seed")
    law = SlidingMode(lam=(LAM, LAM), k=(K, K), boundary_layer=(PHI, PHI))
    sc = Scenario(vehicle=vehicle, controller=law, reference=SumOfSines.seed(2.0, 1.0, 1.0, "sin"))
    values = dict(zip(COEFFICIENT_NAMES, vehicle.coefficients.as_array()))
    d_b = seed.steps("bow", "run")[0][2]

    def f(t, z):
        yd, yd1, yd2, pd, pd1, pd2 = sc.reference.evaluate(t)[0]
        ydot = seed.u * math.sin(z[2]) + z[3] * math.cos(z[2])
        ey, eyd, ep, epd = z[1] - yd, ydot - yd1, z[2] - pd, z[4] - pd1
        mu = yd2 - LAM * eyd - K * max(-1.0, min(1.0, (eyd + LAM * ey) / PHI))
        nu = pd2 - LAM * epd - K * max(-1.0, min(1.0, (epd + LAM * ep) / PHI))
        stern, bow = twins._rudders_for(law.design, z, mu, nu)
        return twins.plant(values, 0.0, z, stern, bow + (d_b if t < T_OFF else 0.0))[0]

    def singular(t, z):
        return math.cos(z[2]) - COS_MIN
    singular.terminal, singular.direction = True, -1
    yd, yd1, _, pd, pd1, _ = sc.reference.evaluate(T_ON)[0]
    v0 = (yd1 - seed.u * math.sin(pd)) / math.cos(pd)  # ẏ = u sin ψ + v cos ψ on the path
    sol = solve_ivp(f, (T_ON, T_FINAL), [0.0, yd, pd, v0, pd1], method="DOP853", rtol=1e-8,
                    atol=1e-10, events=singular)
    assert sol.status == 1
    t_plant = float(sol.t_events[0][0])
    assert t_plant == pytest.approx(error_dynamics(seed.w(seed.steps("bow", "run")))[1], abs=1e-4)
    assert f"singular at {t_plant:.2f} T" in PAGE
    assert f"at\nt = {t_plant:.2f} T, {t_plant - T_ON:.2f} T into the step" in PAGE
    assert f"singularity {t_plant - T_ON:.2f} T after the disturbance sets in" in text()


# --- the numbers in the text -------------------------------------------------------------

def text(page: str = PAGE) -> str:
    return re.sub(r"\s+", " ", page)


def test_the_shipped_reading_in_numbers():
    seed = Vehicle("seed")
    stern0, bow0 = seed.command_at_start()
    assert bow0 > stern0 > 0
    largest, b21, b22 = bow0, seed.b[1, 0], seed.b[1, 1]
    w2 = seed.w(seed.steps("bow", "run"))[1]
    page = text()
    assert f"largest |δ| {largest:.2f} deg; u² b22 = {b22:.4f} rad/T² per deg" in page
    assert f"|d_b| < {K / b22:.2f} deg, {100 * K / b22 / largest:.2f} %" in page
    assert f"the bow command at t = 0, {largest:.2f}°" in page
    assert f"d_b = −{0.2 * largest:.2f}° and Δ2 = −{abs(w2):.2f} rad/T² against k2 = 10" in page
    assert f"fails by {abs(w2) - K:.2f}, s2 falls at {abs(w2) - K:.2f} per T" in page
    assert f"|d_b| < {K / b22:.2f}°, {100 * K / b22 / largest:.2f} % of {largest:.2f}°" in page
    assert f"k2 > {abs(w2):.2f}" in page and f"needs k2 > {abs(w2):.2f}" in page
    assert f"u² b21 = −{abs(b21):.2f} against u² b22 = +{b22:.2f} rad/T²" in page
    assert f"the stern's bound is {K / abs(b21):.2f}°" in page
    assert f"(6°, under the {K / b22:.2f}° bound)" in page
    # k2 = 17 covers the 20 % step; the error dynamics agree with the run
    assert "k=(10.0, 17.0)" in page and error_dynamics([0.0, w2], k2=17.0)[0] == "stable"
    # per radian on the 30° limit: 57.3 times weaker
    rad = Vehicle("seed-physical")
    assert seed.b / rad.b == pytest.approx(np.full((2, 2), 180 / math.pi))
    worst = max(abs(rad.w(rad.steps(ch, "limit"))[1]) for ch in ("bow", "stern"))
    assert f"|Δ2| ≤ {worst:.2f}" in page


def test_the_survived_step_and_the_ten_percent_offset():
    seed = Vehicle("seed")
    m = re.search(r"survived up to (\d+\.\d+) % of it", PAGE)
    assert m and f"survived up to {m[1]} %" in text()
    limit = float(m[1]) / 100
    for scale, want in ((0.998, "stable"), (1.002, "fails")):  # the page's 2 decimals
        w = seed.w(seed.steps("bow", "run", -limit * scale))
        assert error_dynamics(w)[0] == want, (scale, want)
    w2 = seed.w(seed.steps("bow", "run", -0.1))[1]
    offset = math.degrees(PHI * w2 / (LAM * K))
    verdict, at_off = error_dynamics([seed.w(seed.steps("bow", "run", -0.1))[0], w2])
    assert verdict == "stable" and math.degrees(at_off[2]) == pytest.approx(offset, abs=5e-4)
    assert f"10 %: Δ2 = {w2:.2f} rad/T²; ψ̃ before t = 20: {offset:.3f} deg, " \
           f"Φ Δ2/(λ k) = {offset:.3f} deg" in PAGE
    assert f"gives Δ2 = −{abs(w2):.2f}: the condition holds with η2 = {K - abs(w2):.2f}" in text()
    assert f"Φ Δ2/(λ k) = −{abs(offset):.3f}° while" in text()


def test_the_conclusions_follow_the_table(table):
    """The prose's Table 1 counts and lists of readings are the table's."""
    holding = {label for label, row in table.items() if row["cond"] == "holds"}
    best = max(int(table[label]["t1"]) for label in holding)
    assert f"they give at most {best} of its 12 verdicts" in text()
    assert {int(table[label]["t1"]) for label in READINGS
            if READINGS[label][1:] in (("bow", "run"), ("stern", "run"))} == {11}
    assert all(table[label]["cond"] == "fails" for label in READINGS
               if READINGS[label][1:] in (("bow", "run"), ("stern", "run")))
    assert max(int(row["t1"]) for row in table.values()) == 11
    kept = {READINGS[label][1:] for label in holding}
    assert kept == {("both", "run"), ("both", "limit"), ("each", "own"), ("sway", "run"),
                    ("sway", "limit"), ("bow", "limit"), ("stern", "limit")}
    assert {READINGS[label] for label in holding if READINGS[label][0] == "seed"} == {
        ("seed", "both", "run"), ("seed", "both", "limit"), ("seed", "each", "own"),
        ("seed", "sway", "run"), ("seed", "sway", "limit"), ("seed", "bow", "limit")}
