"""Identification from trial logs (``auvtrack identify``), checked against logs simulated by
an independent model: the plain-Python plant of tests/twins.py (Eqs. 19-25 solved with
numpy.linalg.solve) integrated by scipy's DOP853, the rudders held between samples."""
from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from auvtrack.config.files import csv_text
from auvtrack.identify import identify_vehicle, log_table, read_log
from auvtrack.identify.replay import replay
from auvtrack.model.vehicle import COEFFICIENT_NAMES, load_vehicle
from twins import plant

BASE = load_vehicle("seed-physical")
T_S = BASE.time_unit_s
EIGHT = ("Y_v", "Y_r", "N_v", "N_r", "Y_delta_s", "Y_delta_b", "N_delta_s", "N_delta_b")
MOVES = {"Y_v": 1.15, "Y_r": 0.85, "N_v": 1.2, "N_r": 0.9, "Y_delta_s": 1.1,
         "Y_delta_b": 0.9, "N_delta_s": 0.85, "N_delta_b": 1.18}  # up to 20 %
TRUTH = dataclasses.replace(BASE, coefficients=BASE.coefficients.scaled(MOVES))
NOISE_SI = {"psi_deg": 0.1, "r_deg_per_s": 0.02, "v_m_per_s": 0.005, "x_m": 0.2, "y_m": 0.2}


def _values(vehicle):
    return dict(zip(COEFFICIENT_NAMES, vehicle.coefficients.as_array()))  # per degree


def block_drag(drag, v, r):
    """d1, d2 of Eqs. (19)-(20) for a hull of constant height h over [ξ_t, ξ_n], exactly:
    ∫ C h ξ^k w|w| dξ (w = v + ξr) as polynomials on the pieces where w keeps its sign."""
    (xa, xb), (ha, hb) = drag.profile_xi, drag.profile_height
    assert ha == hb and (xa, xb) == (drag.xi_tail, drag.xi_nose)
    cuts = [xa, xb]
    if r != 0.0 and xa < -v / r < xb:
        cuts = [xa, -v / r, xb]

    def square(a, b, k):  # ∫_a^b ξ^k (v + ξr)² dξ
        p = [v * v, 2 * v * r, r * r]
        return sum(c * (b ** (k + 1 + j) - a ** (k + 1 + j)) / (k + 1 + j) for j, c in enumerate(p))

    out = []
    for k in (0, 1):
        total = 0.0
        for a, b in zip(cuts, cuts[1:]):
            total += math.copysign(1.0, v + 0.5 * (a + b) * r) * square(a, b, k)
        out.append(drag.drag_coefficient * ha * total)
    return out[0], out[1]


def rhs(vehicle, values, state, stern, bow):
    """twins.plant (Eqs. 19-25 solved by numpy) with the cross-flow drag added through M⁻¹."""
    ds = plant(values, 0.0, state, stern, bow)[0]
    if vehicle.drag.enabled:
        k = values
        m = np.array([[k["m"] - k["Y_vdot"], k["m"] * k["x_G"] - k["Y_rdot"]],
                      [k["m"] * k["x_G"] - k["N_vdot"], k["I_z"] - k["N_rdot"]]])
        d1, d2 = block_drag(vehicle.drag, state[3], state[4])
        ds[3:] -= np.linalg.solve(m, [d1, d2])
    return ds


def dop853_interval(vehicle, values, x, span, stern, bow):
    sol = solve_ivp(lambda t, s: rhs(vehicle, values, s, stern, bow), (0.0, span), x,
                    method="DOP853", rtol=1e-11, atol=1e-13)
    return sol.y[:, -1]


def dop853_held(vehicle, t_T, stern, bow, x0=None):
    """States at the samples with the rudders held over [t_i, t_i+1)."""
    values = _values(vehicle)
    X = np.empty((t_T.size, 5))
    X[0] = np.zeros(5) if x0 is None else x0
    for i in range(t_T.size - 1):
        X[i + 1] = dop853_interval(vehicle, values, X[i], t_T[i + 1] - t_T[i], stern[i], bow[i])
    return X


def dop853_zigzag(vehicle, t_T, rudder_deg, switch_deg, stern=True):
    """A zigzag flown at the sample rate: the rudder reversed at the first sample where the
    heading change reaches ±switch (in the sense the rudder turns the vehicle)."""
    values = _values(vehicle)
    X = np.zeros((t_T.size, 5))
    m = vehicle.coefficients.model_matrices()  # steady r = -u (a⁻¹ b δ)[1]: the turn's sense
    sense = -math.copysign(1.0, np.linalg.solve(m["a"], m["b"])[1, 0 if stern else 1])
    sign, cmd = 1.0, np.empty(t_T.size)
    for i in range(t_T.size):
        h = sense * math.degrees(X[i, 2])  # heading change in the sense the rudder turns
        if (sign > 0 and h >= switch_deg) or (sign < 0 and h <= -switch_deg):
            sign = -sign
        cmd[i] = sign * rudder_deg
        if i + 1 < t_T.size:
            s, b = (cmd[i], 0.0) if stern else (0.0, cmd[i])
            X[i + 1] = dop853_interval(vehicle, values, X[i], t_T[i + 1] - t_T[i], s, b)
    zero = np.zeros(t_T.size)
    return X, (cmd, zero) if stern else (zero, cmd)


def prbs(t_s, amplitude_deg, hold_s, seed):
    """A pseudo-random binary sequence: ±amplitude, switched at random multiples of hold_s."""
    rng = np.random.default_rng(seed)
    n = int(math.ceil(t_s[-1] / hold_s)) + 1
    levels = amplitude_deg * np.where(rng.random(n) < 0.5, -1.0, 1.0)
    return levels[(t_s // hold_s).astype(int)]


def noisy(X, rng, scale=1.0):
    """Sensor noise of NOISE_SI (times ``scale``) on the normalized states."""
    L, U = BASE.length_m, BASE.speed_m_per_s
    sd = np.array([NOISE_SI["x_m"] / L, NOISE_SI["y_m"] / L, math.radians(NOISE_SI["psi_deg"]),
                   NOISE_SI["v_m_per_s"] / U, math.radians(NOISE_SI["r_deg_per_s"]) * T_S])
    return X + rng.normal(0.0, 1.0, X.shape) * sd * scale


def write_log(path, t_T, X, stern, bow, units="si", wrap=True):
    table = log_table(t_T, X, stern, bow, BASE, units)
    if wrap:
        table["psi_deg"] = (table["psi_deg"] + 180.0) % 360.0 - 180.0
    path.write_text(csv_text(table))
    return path


# --- the plant the fit replays ----------------------------------------------------------

def test_replay_follows_the_dop853_model_on_uneven_samples():
    rng = np.random.default_rng(3)
    t = np.cumsum(np.r_[0.0, rng.uniform(0.005, 0.08, 300)])  # uneven steps, T
    stern, bow = prbs(t, 12.0, 0.7, 1), prbs(t, 8.0, 1.1, 2)
    x0 = np.array([0.1, -0.2, 0.3, 0.01, -0.02])
    nps = load_vehicle("nps-auv-ii-1994")  # its drag integrated over the hull: block_drag
    nps_nodrag = dataclasses.replace(nps, drag=dataclasses.replace(nps.drag, enabled=False))
    # drag off: RK4 at 0.01 T against DOP853; drag on: also the 24-node quadrature of the
    # drag (its kink at w = 0) against the closed form
    for vehicle, tol in ((TRUTH, 1e-8), (nps_nodrag, 1e-8), (nps, 1e-4)):
        b = bow if vehicle.rudders == "stern and bow" else np.zeros_like(bow)
        ref = dop853_held(vehicle, t, stern, b, x0)
        got = replay(vehicle.coefficients.as_array(), *vehicle.drag.quadrature(), x0, t,
                     stern, b, 0.01)[0]
        assert np.max(np.abs(got - ref)) < tol * max(1.0, np.max(np.abs(ref))), vehicle.name
        if vehicle is nps:  # the drag matters: without it the track is far off
            assert np.max(np.abs(dop853_held(nps_nodrag, t, stern, b, x0) - ref)) > 1e-2


# --- the acceptance case: eight derivatives from three 60 s logs --------------------------

@pytest.fixture(scope="module")
def three_logs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("logs")
    rng = np.random.default_rng(2024)
    t_s = np.arange(0.0, 60.0 + 1e-9, 0.1)
    t = t_s / T_S
    X1, (s1, b1) = dop853_zigzag(TRUTH, t, 20.0, 20.0, stern=True)
    X2, (s2, b2) = dop853_zigzag(TRUTH, t, 20.0, 20.0, stern=False)
    s3, b3 = prbs(t_s, 15.0, 3.0, 7), prbs(t_s, 15.0, 4.0, 8)
    X3 = dop853_held(TRUTH, t, s3, b3)
    return [write_log(folder / "zigzag-stern.csv", t, noisy(X1, rng), s1, b1),
            write_log(folder / "zigzag-bow.csv", t, noisy(X2, rng), s2, b2),
            write_log(folder / "prbs.csv", t, noisy(X3, rng), s3, b3)]


@pytest.fixture(scope="module")
def eight(three_logs):
    return identify_vehicle(three_logs, "seed-physical", free=EIGHT, noise=NOISE_SI)


def test_eight_derivatives_within_5_percent_and_inside_their_intervals(eight):
    for n in EIGHT:
        truth = getattr(TRUTH.coefficients, n)
        assert eight.identifiable[n], (n, eight.verdict)
        assert abs(eight.estimates[n] - truth) < 0.05 * abs(truth), (n, eight.estimates[n], truth)
        lo, hi = eight.ci95[n]
        assert lo <= truth <= hi, (n, lo, truth, hi)


# --- coverage of the 95 % intervals ---------------------------------------------------------

DRAWS = 200
BAND = (0.905, 0.985)  # the 99 % binomial band of 200 draws at p = 0.95


def _coverage(truth, free, logs_of, draws=DRAWS):
    """Share of noise draws whose 95 % interval holds the truth, per free derivative."""
    from auvtrack.identify.logs import parse_log

    hits = dict.fromkeys(free, 0)
    for d in range(draws):
        rng = np.random.default_rng(10_000 + d)
        logs = [parse_log(csv_text(log_table(t, noisy(X, rng), s, b, BASE, "si")), BASE,
                          f"log{k}.csv") for k, (t, X, s, b) in enumerate(logs_of)]
        res = identify_vehicle(logs, BASE, free=free, noise=NOISE_SI)
        for n in free:
            lo, hi = res.ci95[n]
            hits[n] += lo <= getattr(truth.coefficients, n) <= hi
    return {n: h / draws for n, h in hits.items()}


def test_95_percent_intervals_cover_the_truth_on_short_logs():
    """Two yaw derivatives from one 12 s PRBS log (heading and yaw rate): 200 draws."""
    free = ("N_r", "N_delta_s")
    truth = dataclasses.replace(BASE, coefficients=BASE.coefficients.scaled(
        {"N_r": 0.85, "N_delta_s": 1.15}))
    t_s = np.arange(0.0, 12.0 + 1e-9, 0.1)
    t = t_s / T_S
    s, b = prbs(t_s, 10.0, 1.5, 3), np.zeros(t.size)
    X = dop853_held(truth, t, s, b)  # every output logged
    coverage = _coverage(truth, free, [(t, X, s, b)])
    print("coverage", coverage)
    for n, c in coverage.items():
        assert BAND[0] <= c <= BAND[1], (n, c)


@pytest.mark.slow
def test_95_percent_intervals_cover_the_truth_for_eight_derivatives():
    """The eight derivatives from a 20 s PRBS of both rudders and a 20 s stern zigzag."""
    t_s = np.arange(0.0, 20.0 + 1e-9, 0.1)
    t = t_s / T_S
    s3, b3 = prbs(t_s, 15.0, 2.0, 7), prbs(t_s, 15.0, 2.5, 8)
    X3 = dop853_held(TRUTH, t, s3, b3)
    X1, (s1, b1) = dop853_zigzag(TRUTH, t, 20.0, 20.0, stern=True)
    coverage = _coverage(TRUTH, EIGHT, [(t, X3, s3, b3), (t, X1, s1, b1)])
    print("coverage", coverage)
    for n, c in coverage.items():
        assert BAND[0] <= c <= BAND[1], (n, c)


# --- what the logs cannot identify --------------------------------------------------------

@pytest.fixture(scope="module")
def stern_zigzag():
    t = np.arange(0.0, 60.0 + 1e-9, 0.1) / T_S
    X, (s, b) = dop853_zigzag(TRUTH, t, 20.0, 20.0, stern=True)
    return t, noisy(X, np.random.default_rng(5)), s, b


def test_a_rudder_that_never_moves_is_reported_not_identified(stern_zigzag, tmp_path):
    log = write_log(tmp_path / "zigzag.csv", *stern_zigzag)
    res = identify_vehicle([log], "seed-physical", free=EIGHT, noise=NOISE_SI)
    for n in ("Y_delta_b", "N_delta_b"):
        assert not res.identifiable[n]
        assert res.standard_errors[n] is None and res.ci95[n] is None
        assert res.estimates[n] == getattr(BASE.coefficients, n)  # the base value, not a guess
        assert "bow rudder" in res.reasons[n]
    assert "do not identify Y_delta_b, N_delta_b" in res.verdict
    for n in EIGHT[:5] + ("N_delta_s",):  # the stern derivatives: identified, and right
        truth = getattr(TRUTH.coefficients, n)
        assert res.identifiable[n]
        assert abs(res.estimates[n] - truth) < 4 * res.standard_errors[n], n


def test_a_heading_only_log_never_gives_a_confident_wrong_number(stern_zigzag, tmp_path):
    """Heading alone (a second-order response: four numbers) cannot give six derivatives:
    what is not determined is said so, and nothing reported identified is far from the
    truth."""
    t, X, s, b = stern_zigzag
    table = log_table(t, X, s, b, BASE, "si", channels=("psi",))
    (tmp_path / "heading.csv").write_text(csv_text(table))
    six = ("Y_v", "Y_r", "N_v", "N_r", "Y_delta_s", "N_delta_s")
    res = identify_vehicle([tmp_path / "heading.csv"], "seed-physical", free=six,
                           noise={"psi_deg": NOISE_SI["psi_deg"]})
    assert not all(res.identifiable.values())
    for n in six:
        if res.identifiable[n]:
            assert abs(res.estimates[n] - getattr(TRUTH.coefficients, n)) \
                < 4 * res.standard_errors[n], n
        else:
            assert res.standard_errors[n] is None
    assert "cannot be told apart" in res.verdict
    assert "sway velocity" in res.verdict  # the hint: log v or x, y


# --- the command: outputs and bad logs ------------------------------------------------------

def test_the_command_writes_a_vehicle_a_record_a_spec_and_a_figure(three_logs, tmp_path,
                                                                   capsys):
    from auvtrack.cli import main
    from auvtrack.config.spec import load_spec

    out = tmp_path / "out"
    noise = ",".join(f"{k}={v}" for k, v in NOISE_SI.items())
    assert main(["identify", *map(str, three_logs), "--vehicle", "seed-physical",
                 "--free", ",".join(EIGHT), "--noise", noise, "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "Y_v" in text and "condition number" in text
    vehicle = load_vehicle(str(out / "vehicle.toml"))
    record = json.loads((out / "identification.json").read_text())
    assert "NaN" not in (out / "identification.json").read_text()
    for n in EIGHT:
        assert getattr(vehicle.coefficients, n) == pytest.approx(record["estimates"][n], rel=1e-12)
        lo, hi = record["ci95"][n]
        assert lo < record["estimates"][n] < hi
        assert hi - lo == pytest.approx(2 * 1.959963984540054 * record["standard_errors"][n])
    for n in COEFFICIENT_NAMES:  # the fixed numbers are the base vehicle's
        if n not in EIGHT:
            assert getattr(vehicle.coefficients, n) == getattr(BASE.coefficients, n)
    assert (vehicle.drag, vehicle.actuators) == (BASE.drag, BASE.actuators)
    C = np.array(record["correlation"]["matrix"])
    assert record["correlation"]["names"] == list(EIGHT)
    assert np.allclose(np.diag(C), 1.0) and np.allclose(C, C.T)
    assert np.all(np.linalg.eigvalsh(C) > 0)
    assert record["condition_number"] > 1
    assert set(record["residual_rms"]) == {p.name for p in three_logs}
    # residual RMS close to the stated noise: the model explains the logs
    for log, rms in record["residual_rms"].items():
        for col, value in rms.items():
            assert 0.85 < value / NOISE_SI[col] < 1.15, (log, col, value)
    assert len(record["logs"]) == 3 and all(len(e["sha256"]) == 64 for e in record["logs"])
    spec = load_spec(str(out / "montecarlo-identified.toml"))
    assert set(spec.input_names) == {f"coefficients.{n}" for n in EIGHT}
    # drawn together: a multivariate normal of the estimates and their covariance
    cov = np.array(record["covariance"]["matrix"])
    assert record["covariance"]["names"] == list(EIGHT)
    for u in spec.uncertain:
        n = u.key.split(".")[1]
        joint, i = u.dist.joint, u.dist.index
        assert joint.keys[i] == u.key and joint.mean[i] == record["estimates"][n]
        assert u.dist.std == pytest.approx(record["standard_errors"][n], rel=1e-12)
        j = EIGHT.index(n)
        scale = np.sqrt(cov[j, j] * np.diag(cov))
        assert np.all(np.abs(np.array(joint.cov)[i] - cov[j]) <= 1e-12 * scale)
    draws = spec.draw(np.arange(4000))
    sample = np.corrcoef([draws[f"coefficients.{n}"] for n in EIGHT])
    # sample correlations within 4.5 of their standard error (1 - ρ²)/√n of the fit's
    assert np.all(np.abs(sample - C) <= 4.5 * (1 - C ** 2) / math.sqrt(4000) + 1e-12)
    assert spec.base.vehicle.coefficients.Y_v == vehicle.coefficients.Y_v
    assert spec.base.controller.design.Y_v == vehicle.coefficients.Y_v  # designed on it
    assert (out / "figure.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    toml_text = (out / "vehicle.toml").read_text()
    assert "[identified_from]" in toml_text and three_logs[0].name in toml_text


def test_normalized_logs_and_renamed_columns_read_as_si(stern_zigzag, tmp_path):
    """The same experiment as an SI log, a normalized one (auvtrack run's units) and one
    with other column names (--columns) is the same log."""
    t, X, s, b = stern_zigzag
    si_log = read_log(write_log(tmp_path / "si.csv", t, X, s, b, "si"), BASE)
    norm = read_log(write_log(tmp_path / "norm.csv", t, X, s, b, "normalized"), BASE)
    table = log_table(t, X, s, b, BASE, "si")
    renamed = {"time": table["t_s"], "hdg": table["psi_deg"], "rate": table["r_deg_per_s"],
               "rudder": table["delta_s_deg"]}
    (tmp_path / "renamed.csv").write_text(csv_text(renamed))
    other = read_log(tmp_path / "renamed.csv", BASE, {"t_s": "time", "psi_deg": "hdg",
                                                      "r_deg_per_s": "rate",
                                                      "delta_s_deg": "rudder"})
    assert np.allclose(si_log.t_T, t) and np.allclose(norm.t_T, t)
    for q in si_log.channels:
        assert np.allclose(si_log.outputs[q], X[:, ("x", "y", "psi", "v", "r").index(q)],
                           rtol=1e-9, atol=1e-9)
        assert np.allclose(norm.outputs[q], si_log.outputs[q], rtol=1e-9, atol=1e-9)
    assert other.channels == ("psi", "r")
    assert np.allclose(other.outputs["psi"], si_log.outputs["psi"])  # unwrapped again
    assert np.allclose(other.outputs["r"], si_log.outputs["r"])


GOOD = "t_s,psi_deg,r_deg_per_s,delta_s_deg\n0,0,0,10\n0.1,0.1,0.9,10\n0.2,0.3,1.7,10\n0.3,0.5,2.0,10\n"


@pytest.mark.parametrize("text, words", [
    ("psi_deg,delta_s_deg\n0,10\n1,10\n2,10\n", "no time column"),
    ("t_s,v_m_per_s,delta_s_deg\n0,0,10\n0.1,0,10\n0.2,0,10\n", "heading"),
    ("t_s,psi_deg\n0,0\n0.1,0\n0.2,0\n", "no stern rudder column"),
    ("t_s,psi_deg,delta_s_deg\n0,0,10\n0.2,0,10\n0.1,0,10\n", "line 4: time t_s = 0.1 does not increase"),
    ("t_s,psi_deg,delta_s_deg\n0,0,10\n0.1,nan,10\n0.2,0,10\n", "line 3"),
    ("t_s,psi_deg,delta_s_deg\n0,0,10\n0.1,,10\n0.2,0,10\n", "is empty"),
    ("t_s,psi_deg,delta_s_deg\n0,0,0.17\n0.1,0,0.17\n0.2,0,-0.17\n", "look like radians"),
    ("t_s,psi_deg,delta_s_deg\n0,0,10\n", "a log needs at least 3"),
    ("", "empty log"),
])
def test_a_bad_log_is_one_line_and_exit_2(tmp_path, capsys, text, words):
    from auvtrack.cli import main

    (tmp_path / "bad.csv").write_text(text)
    (tmp_path / "good.csv").write_text(GOOD)
    out = tmp_path / "out"
    code = main(["identify", str(tmp_path / "good.csv"), str(tmp_path / "bad.csv"),
                 "--free", "N_r", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("auvtrack: error: ") and words in err, err
    assert "bad.csv" in err
    assert not out.exists()


@pytest.mark.parametrize("args, words", [
    (["--free", "Y_q"], "--free Y_q"),
    (["--free", "Y_delta_b"], "single stern rudder"),
    (["--noise", "psi_deg=-1"], "> 0"),
    (["--noise", "v_m_per_s=0.1"], "no log has the v output"),
    (["--columns", "hdg=psi_deg"], "unknown name 'hdg'"),
])
def test_bad_options_are_one_line_and_exit_2(tmp_path, capsys, args, words):
    from auvtrack.cli import main

    (tmp_path / "good.csv").write_text(GOOD)
    vehicle = "nps-auv-ii" if "Y_delta_b" in args else "seed-physical"
    code = main(["identify", str(tmp_path / "good.csv"), "--vehicle", vehicle, *args])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and words in err, err


# --- the trials that make logs: auvtrack maneuver prbs, --log ---------------------------------

def test_prbs_maneuver_follows_the_dop853_model():
    from auvtrack.maneuvers import Maneuver, prbs as prbs_maneuver

    res = prbs_maneuver(BASE, Maneuver(kind="prbs", rudders="both", rudder_deg=12.0,
                                       hold=0.8, t_final=8.0, seed=4))
    rudders = res.applied_rudders_deg()
    assert set(np.unique(np.abs(rudders))) == {12.0}
    steps = np.flatnonzero(np.any(np.diff(rudders, axis=0) != 0, axis=1)) + 1
    assert np.allclose(np.remainder(res.t[steps] / 0.8 + 1e-9, 1.0), 0.0, atol=1e-6)
    assert res.metrics["holds"] == 10 and res.t[-1] == pytest.approx(8.0)
    k = np.arange(0, res.t.size, 200)  # DOP853 between every 200th step, rudders held
    k = np.union1d(k, steps)
    ref = dop853_held(BASE, res.t[k], rudders[k, 0], rudders[k, 1])
    assert np.max(np.abs(res.states[k] - ref)) < 1e-8 * max(1.0, np.max(np.abs(ref)))


def test_a_maneuver_log_round_trips_and_identifies_its_vehicle(tmp_path, capsys):
    """``auvtrack maneuver --log`` writes the run as an SI log; without noise the
    identification returns the vehicle that flew it, with noise the residuals are the noise."""
    from auvtrack.cli import main

    noiseless = tmp_path / "prbs.csv"
    assert main(["maneuver", "prbs", "--vehicle", "seed-physical", "--rudders", "both",
                 "--duration-s", "40", "--hold-s", "3", "--log", str(noiseless),
                 "--seed", "9"]) == 0
    log = read_log(noiseless, BASE)
    assert log.channels == ("x", "y", "psi", "v", "r")
    res = identify_vehicle([log], BASE, free=EIGHT)
    for n in EIGHT:
        assert res.estimates[n] == pytest.approx(getattr(BASE.coefficients, n), rel=1e-5), n
    noisy_log = tmp_path / "prbs-noisy.csv"
    assert main(["maneuver", "prbs", "--vehicle", "seed-physical", "--rudders", "both",
                 "--duration-s", "40", "--hold-s", "3", "--log", str(noisy_log),
                 "--noise", "psi_deg=0.3,r_deg_per_s=0.05", "--seed", "9"]) == 0
    a, b = read_log(noiseless, BASE), read_log(noisy_log, BASE)
    scatter = np.degrees(b.outputs["psi"] - a.outputs["psi"])
    assert 0.27 < np.std(scatter) < 0.33 and abs(np.mean(scatter)) < 0.05
    assert np.array_equal(a.outputs["v"], b.outputs["v"])  # no noise stated on v
    capsys.readouterr()
    assert main(["maneuver", "zigzag", "--noise", "psi_deg=0.1"]) == 2
    assert "--noise is for --log" in capsys.readouterr().err


# --- experiment design: the standard errors a trial would give -------------------------------

def test_predicted_standard_errors_are_the_spread_of_the_estimates():
    """A 12 s stern PRBS logging heading, yaw rate and sway: the fit's estimates over 200
    noise draws scatter as the design predicts. (M - 1) s²/σ² is χ²(M - 1) for normal
    estimates: inside its 0.05 %-99.95 % quantiles; the mean within 4 σ/√M of the truth."""
    from scipy import stats

    from auvtrack.identify.design import predict
    from auvtrack.identify.logs import parse_log

    free = ("Y_v", "N_r", "N_delta_s")
    noise = {k: NOISE_SI[k] for k in ("psi_deg", "r_deg_per_s", "v_m_per_s")}
    t_s = np.arange(0.0, 12.0 + 1e-9, 0.1)
    t = t_s / T_S
    s, b = prbs(t_s, 10.0, 1.5, 3), np.zeros(t.size)
    X = dop853_held(BASE, t, s, b)
    channels = ("psi", "v", "r")

    def log_of(states, k):
        return parse_log(csv_text(log_table(t, states, s, b, BASE, "si", channels=channels)),
                         BASE, f"prbs{k}.csv")

    predicted = predict([log_of(X, 0)], BASE, free=free, noise=noise,
                        initial_states=[np.zeros(5)])
    assert all(predicted.identifiable.values())
    draws = 200
    estimates = {n: [] for n in free}
    for d in range(draws):
        rng = np.random.default_rng(50_000 + d)
        res = identify_vehicle([log_of(noisy(X, rng), d)], BASE, free=free, noise=noise)
        for n in free:
            estimates[n].append(res.estimates[n])
    lo, hi = stats.chi2.ppf([0.0005, 0.9995], draws - 1)
    for n in free:
        e = np.array(estimates[n])
        sigma = predicted.standard_errors[n]
        ratio = (draws - 1) * e.var(ddof=1) / sigma ** 2
        print(n, "empirical/predicted s.e.", e.std(ddof=1) / sigma)
        assert lo < ratio < hi, (n, e.std(ddof=1), sigma)
        assert abs(e.mean() - getattr(BASE.coefficients, n)) < 4 * sigma / math.sqrt(draws), n


def test_design_ranks_trials_and_a_stern_only_trial_cannot_give_the_bow_derivatives(capsys,
                                                                                 tmp_path):
    from auvtrack.cli import main

    args = ["identify", "--design", "prbs", "zigzag", "--vehicle", "seed-physical",
            "--free", ",".join(EIGHT), "--duration-s", "20", "40", "--json"]
    assert main(args + ["--noise", "psi_deg=0.2,r_deg_per_s=0.05,v_m_per_s=0.01"]) == 0
    record = json.loads(capsys.readouterr().out)
    ranking = record["ranking"]
    assert len(ranking) == 2 * 3 * 2  # two maneuvers, three rudder sets, two durations
    assert record["logged"] == ["psi_deg", "v_m_per_s", "r_deg_per_s"]
    for p in ranking:
        if p["rudders"] == "stern":
            for n in ("Y_delta_b", "N_delta_b"):
                assert p["identifiable"][n] is False and p["standard_errors"][n] is None
                assert "bow rudder" in p["not_identifiable_because"][n]
            assert p["identifiable"]["Y_delta_s"] and p["identifiable"]["N_delta_s"]
    best = ranking[0]
    assert best["trial"] == "prbs both 40 s" and best["duration_s"] >= 40
    assert all(best["identifiable"].values())
    keys = [(-sum(p["identifiable"].values()), p["worst_relative_standard_error"] or math.inf)
            for p in ranking]
    assert keys == sorted(keys)
    # the same trial twice as long: more information, smaller errors
    by_name = {p["trial"]: p for p in ranking}
    long, short = by_name["prbs stern 40 s"], by_name["prbs stern 20 s"]
    assert long["identifiable"] == short["identifiable"]
    for n in EIGHT:
        if long["identifiable"][n]:
            assert long["standard_errors"][n] < short["standard_errors"][n], n
    # the bound is linear in the noise: every sensor twice as noisy, every error twice
    assert main(args + ["--noise", "psi_deg=0.4,r_deg_per_s=0.1,v_m_per_s=0.02"]) == 0
    doubled = {p["trial"]: p for p in json.loads(capsys.readouterr().out)["ranking"]}
    same = [name for name, p in by_name.items()
            if doubled[name]["identifiable"] == p["identifiable"]]  # none dropped as loose
    assert len(same) >= 6 and "prbs both 40 s" in same
    for name in same:
        for n, se in by_name[name]["standard_errors"].items():
            if se is not None:
                assert doubled[name]["standard_errors"][n] == pytest.approx(2 * se, rel=1e-9)
    # the table, and the record written with --out
    assert main(args[:-1] + ["--duration-s", "20", "--out", str(tmp_path / "d")]) == 0
    text = capsys.readouterr().out
    assert "prbs stern 20 s" in text and "all candidates together" in text
    written = json.loads((tmp_path / "d" / "design.json").read_text())
    assert len(written["ranking"]) == 6  # default sensors: all five outputs
    assert all(p["trial"].endswith(" 20 s") for p in written["ranking"])
    assert written["logged"] == ["x_m", "y_m", "psi_deg", "v_m_per_s", "r_deg_per_s"]


@pytest.mark.parametrize("args, words", [
    (["x.csv", "--design", "prbs"], "not both"),
    ([], "give LOG files"),
    (["x.csv", "--duration-s", "10"], "--duration-s is for --design"),
    (["--design", "prbs", "--duration-s", "-5"], "--duration-s -5"),
    (["--design", "prbs", "--noise", "v_m_per_s=0.01"], "heading"),
    (["--design", "spiral"], "invalid choice"),
])
def test_bad_design_options_are_one_line_and_exit_2(tmp_path, capsys, args, words):
    from auvtrack.cli import main

    (tmp_path / "x.csv").write_text(GOOD)
    args = [str(tmp_path / a) if a.endswith(".csv") else a for a in args]
    try:
        code = main(["identify", *args])
    except SystemExit as e:  # argparse's own refusals
        code = e.code
    err = capsys.readouterr().err
    assert code == 2 and words in err and err.strip().count("\n") == 0, err


def test_a_runs_timeseries_is_a_log_of_the_vehicle_that_flew_it(tmp_path, capsys):
    """``auvtrack run`` with a held command (settings.control_period) writes a log: its
    normalized timeseries.csv identifies the (moved) vehicle of the run, starting from
    seed-physical."""
    from auvtrack.cli import main as cli

    moved = {"N_r": 1.15, "N_delta_s": 0.9}
    text = (ROOT_VEHICLES / "seed-physical.toml").read_text()
    for name, factor in moved.items():
        text = _scaled(text, name, factor)
    (tmp_path / "moved.toml").write_text(text)
    run = ["run", "--scenario", "seed-ct", "--set", f'vehicle="{tmp_path / "moved.toml"}"',
           "--set", "settings.control_period=0.05", "--set", "settings.t_final=40",
           "--set", "rudders.limit_deg=20", "--set", "controller.lambda=1",
           "--out", str(tmp_path / "run")]
    assert cli(run) == 0
    capsys.readouterr()
    res = identify_vehicle([tmp_path / "run" / "timeseries.csv"], BASE, free=list(moved))
    for name, factor in moved.items():
        assert res.estimates[name] == pytest.approx(factor * getattr(BASE.coefficients, name),
                                                    rel=1e-6)


ROOT_VEHICLES = Path(__file__).resolve().parents[1] / "src" / "auvtrack" / "data" / "vehicles"


def _scaled(text: str, name: str, factor: float) -> str:
    import re

    line = re.search(rf"^{name} = (\S+)", text, re.M)
    return text.replace(line.group(0), f"{name} = {float(line.group(1)) * factor!r}", 1)
