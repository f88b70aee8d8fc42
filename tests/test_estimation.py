"""Sensors, the navigation filter and laws flying on its estimate.

The filter's predict and update are checked against filterpy's ExtendedKalmanFilter on
the same model (written here from Eqs. 19-25 with numpy, its Jacobians by complex-step
differentiation); its consistency by NEES and NIS over Monte Carlo runs against
chi-square bounds (Bar-Shalom, Li & Kirubarajan, ch. 5).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.stats import chi2

from auvtrack.config.scenarios import load_scenario
from auvtrack.core import estimation as ce
from auvtrack.core.rng import gaussian_pair
from auvtrack.engine.estimated import make_filter, simulate_estimated
from auvtrack.engine.entry import simulate
from auvtrack.model import sensors as ms
from auvtrack.model.vehicle import COEFFICIENT_NAMES
from auvtrack.schema import ConfigError

filterpy = pytest.importorskip("filterpy.kalman")


@pytest.fixture(scope="module")
def base():
    return load_scenario("physical-ct-ekf")


def given_noise(sc):
    """The scenario's filter with given process-noise densities, no discretisation term."""
    return dataclasses.replace(sc, estimator=dataclasses.replace(
        sc.estimator, accel_noise_v=2e-5, accel_noise_r_deg=0.002, current_walk_U=1e-4,
        discretisation_noise=False))


def short(sc, t_final=10.0, **settings):
    return dataclasses.replace(sc, settings=dataclasses.replace(sc.settings, t_final=t_final,
                                                                **settings))


# --- an independent model: Eqs. (19)-(25) with numpy, complex-safe -------------------

def model(coeff, s, stern, bow, lay):
    """ẋ of the filter state s (complex-safe): Eqs. (19)-(20) solved with numpy, the
    kinematics (23)-(25) with the current from the state, zero rates for the rest."""
    k = dict(zip(COEFFICIENT_NAMES, coeff.as_array()))  # rudder derivatives per degree
    u = k["u"]
    x, y, psi, v, r = s[:5]
    cx = s[lay["current_x"]] if "current_x" in lay else 0.0
    cy = s[lay["current_y"]] if "current_y" in lay else 0.0
    m = np.array([[k["m"] - k["Y_vdot"], k["m"] * k["x_G"] - k["Y_rdot"]],
                  [k["m"] * k["x_G"] - k["N_vdot"], k["I_z"] - k["N_rdot"]]])
    rhs = np.array([k["Y_delta_s"] * stern * u * u + k["Y_delta_b"] * bow * u * u
                    + k["Y_v"] * u * v + (k["Y_r"] - k["m"]) * u * r,
                    k["N_delta_s"] * stern * u * u + k["N_delta_b"] * bow * u * u
                    + k["N_v"] * u * v + (k["N_r"] - k["m"] * k["x_G"]) * u * r])
    vdot, rdot = np.linalg.solve(m.astype(complex), rhs.astype(complex))
    out = np.zeros(len(s), dtype=complex)
    out[:5] = [u * np.cos(psi) - v * np.sin(psi) + cx, u * np.sin(psi) + v * np.cos(psi) + cy,
               r, vdot, rdot]
    return out


def rk4(coeff, s, stern, bow, h, lay):
    k1 = model(coeff, s, stern, bow, lay)
    k2 = model(coeff, s + h / 2 * k1, stern, bow, lay)
    k3 = model(coeff, s + h / 2 * k2, stern, bow, lay)
    k4 = model(coeff, s + h * k3, stern, bow, lay)
    return s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def complex_step(fn, x, eps=1e-30):
    """∂fn/∂x by complex-step differentiation (exact to rounding)."""
    cols = []
    for j in range(len(x)):
        d = np.array(x, dtype=complex)
        d[j] += 1j * eps
        cols.append(np.imag(np.atleast_1d(fn(d))) / eps)
    return np.array(cols).T


def spd(n, rng, scale=1e-3):
    a = rng.normal(size=(n, n)) * math.sqrt(scale)
    return a @ a.T + scale * np.eye(n)


def test_predict_matches_filterpy(base):
    """x ← RK4 of the model over h, P ← F P Fᵀ + Q, F = I + Ah + (Ah)²/2: the kernel and
    filterpy's ExtendedKalmanFilter (its predict_x replaced by the model) agree to 1e-9."""
    from filterpy.kalman import ExtendedKalmanFilter

    base = given_noise(base)
    f = make_filter(base)
    lay = ms.state_layout(base.estimator, base.sensors)
    n = lay["n"]
    rng = np.random.default_rng(3)
    x0 = np.array([1.0, 0.3, 0.4, 0.02, -0.05, 0.01, 0.05, 1e-3, 0.9, 0.25])[:n]
    P0 = spd(n, rng)
    f.x[:n], f.P[:n, :n] = x0, P0
    stern, bow = 3.0, -7.0
    ce.hold_command(f, stern, bow)
    h = base.settings.control_period
    ce.predict(f, h)

    design = base.controller.design
    A = complex_step(lambda s: model(design, s, stern, bow, lay), x0)
    Ah = A * h
    F = np.eye(n) + Ah + Ah @ Ah / 2
    est = base.estimator
    gyro = next(s for s in base.sensors if s.kind == "gyro")
    q = np.zeros(n)
    q[3], q[4] = est.accel_noise_v ** 2, math.radians(est.accel_noise_r_deg) ** 2
    q[lay["current_x"]] = q[lay["current_y"]] = est.current_walk_U ** 2
    q[lay["gyro_bias"]] = math.radians(gyro.bias_walk_deg_per_T_per_sqrt_T) ** 2

    class EKF(ExtendedKalmanFilter):
        def predict_x(self, u=0):
            self.x = np.real(rk4(design, self.x.ravel(), stern, bow, h, lay)).reshape(-1, 1)

    ekf = EKF(dim_x=n, dim_z=1)
    ekf.x, ekf.P, ekf.F, ekf.Q = x0.reshape(-1, 1).copy(), P0.copy(), F, np.diag(q) * h
    ekf.predict()
    np.testing.assert_allclose(f.x[:n], ekf.x.ravel(), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(f.P[:n, :n], ekf.P, rtol=1e-9, atol=1e-12)


def test_discretisation_noise_is_the_rk4_step_error(base):
    """The derived Q: 16/15 |RK4(h) - RK4(h/2)∘RK4(h/2)| of the test's own numpy model,
    squared, added to P's diagonal for x, y, ψ; for v, r times (1 + φ)/(1 - φ), φ = e^(λh),
    λ the slowest eigenvalue of the sway-yaw Jacobian (by complex step, drag off)."""
    f = make_filter(base)
    lay = ms.state_layout(base.estimator, base.sensors)
    n = lay["n"]
    x0 = np.array([1.0, 0.3, 0.4, 0.02, -0.05, 0.01, 0.05, 1e-3, 0.9, 0.25])[:n]
    f.x[:n], f.P[:n, :n] = x0, 0.0
    stern, bow = 12.0, -9.0
    ce.hold_command(f, stern, bow)
    h = base.settings.control_period
    ce.predict(f, h)
    design = base.controller.design
    full = np.real(rk4(design, x0, stern, bow, h, lay))
    half = np.real(rk4(design, rk4(design, x0, stern, bow, h / 2, lay), stern, bow, h / 2, lay))
    eps2 = (16 / 15 * (full[:5] - half[:5])) ** 2
    lam = np.linalg.eigvals(complex_step(lambda s: model(design, s, 0, 0, lay), x0)[3:5, 3:5])
    phi = math.exp(max(lam.real) * h)
    eps2[3:] *= (1 + phi) / (1 - phi)
    np.testing.assert_allclose(np.diag(f.P)[:5], eps2, rtol=1e-6)
    assert np.all(eps2 > 0)
    gyro = next(s for s in base.sensors if s.kind == "gyro")
    assert f.P[lay["current_x"], lay["current_x"]] == 0.0  # a constant current: no walk
    assert f.P[lay["gyro_bias"], lay["gyro_bias"]] == pytest.approx(
        math.radians(gyro.bias_walk_deg_per_T_per_sqrt_T) ** 2 * h, rel=1e-12)


def _hx(kind, s, lay, ground):
    """The measurement functions, written from the sensor definitions (model.sensors)."""
    if kind == "compass":
        return np.array([s[2]])
    if kind == "gyro":
        return np.array([s[4] + (s[lay["gyro_bias"]] if "gyro_bias" in lay else 0.0)])
    if kind == "dvl":
        c = s[lay["current_x"]], s[lay["current_y"]]
        return np.array([s[3] + (-c[0] * np.sin(s[2]) + c[1] * np.cos(s[2]) if ground else 0)])
    return np.array([s[0], s[1]])


@pytest.mark.parametrize("kind", ["compass", "gyro", "dvl", "position_fix"])
def test_update_matches_filterpy(base, kind):
    """One sensor's measurement at sample 0: the kernel's update (innovation, NIS, Joseph
    form) equals filterpy's ExtendedKalmanFilter.update with the Jacobian of h by complex
    step, to 1e-9. The measurement is the sensor model's: truth + std · the draw of its
    counter-based stream."""
    from filterpy.kalman import ExtendedKalmanFilter

    sensor = next(s for s in base.sensors if s.kind == kind)
    if kind == "position_fix":
        sensor = dataclasses.replace(sensor, latency_T=0.0, outlier_probability=0.0)
    keep = [s for s in base.sensors if s.kind == "gyro"] if kind == "gyro" else []
    sc = dataclasses.replace(base, sensors=tuple(keep) if keep else (sensor,))
    f = make_filter(sc)
    lay = ms.state_layout(sc.estimator, sc.sensors)
    n = lay["n"]
    rng = np.random.default_rng(7)
    x0 = np.array([1.0, 0.3, 0.4, 0.02, -0.05, 0.01, 0.05, 1e-3])[:n]
    P0 = spd(n, rng, 1e-4)
    f.x[:n], f.P[:n, :n] = x0, P0
    truth = np.array([1.05, 0.25, 0.41, 0.021, -0.049, 0.0, 0.05, f.truth[ce.T_BIAS]])
    f.truth[:] = truth
    seed, run = int(sc.noise.seed), 0
    ce.sense_and_update(f, 0, 0.0, sc.settings.control_period, seed, run)

    p = f.sens[0]
    g = gaussian_pair(seed, run, 0, int(p[ce.SP_PAIR]))
    ground = kind == "dvl" and sensor.reference == "ground"
    if kind == "compass":
        z = [(truth[2] + math.radians(sensor.std_deg) * g[0] + math.pi) % (2 * math.pi)
             - math.pi]
        R = math.radians(sensor.std_deg) ** 2
    elif kind == "gyro":
        z = [truth[4] + truth[7] + math.radians(sensor.std_deg_per_T) * g[0]]
        R = math.radians(sensor.std_deg_per_T) ** 2
    elif kind == "dvl":
        z = [truth[3] - truth[5] * math.sin(truth[2]) + truth[6] * math.cos(truth[2])
             + sensor.std_U * g[0]]
        R = sensor.std_U ** 2
    else:
        z = [truth[0] + sensor.std_L * g[0], truth[1] + sensor.std_L * g[1]]
        R = sensor.std_L ** 2
    m = len(z)
    ekf = ExtendedKalmanFilter(dim_x=n, dim_z=m)
    ekf.x, ekf.P = x0.reshape(-1, 1).copy(), P0.copy()
    ekf.R = np.eye(m) * R

    def residual(a, b):
        d = np.subtract(a, b)
        return (d + math.pi) % (2 * math.pi) - math.pi if kind == "compass" else d

    ekf.update(np.array(z).reshape(-1, 1),
               lambda s: complex_step(lambda q: _hx(kind, q, lay, ground), s.ravel()),
               lambda s: np.real(_hx(kind, s.ravel(), lay, ground)).reshape(-1, 1),
               residual=residual)
    y = np.asarray(ekf.y, dtype=float).reshape(-1)
    nis = float(y @ np.asarray(ekf.SI) @ y)
    np.testing.assert_allclose(f.x[:n], ekf.x.ravel(), rtol=1e-9, atol=1e-13)
    np.testing.assert_allclose(f.P[:n, :n], ekf.P, rtol=1e-9, atol=1e-13)
    assert f.counters[ce.K_LOG] == 1
    assert f.log[0, 2] == pytest.approx(nis, rel=1e-9)
    assert f.log[0, 3] == m and f.log[0, 4] == 1.0


def test_delayed_fix_by_cloning_matches_filterpy(base):
    """A fix valid at sample 0 that arrives at sample L updates the cloned position: the
    kernel equals filterpy with the clone as part of the state (x_c = x, y at sample 0,
    H selecting it), predicted L times with the same F, Q."""
    from filterpy.kalman import ExtendedKalmanFilter

    fix = next(s for s in base.sensors if s.kind == "position_fix")
    fix = dataclasses.replace(fix, outlier_probability=0.0)
    sc = dataclasses.replace(given_noise(base), sensors=(fix,))
    f = make_filter(sc)
    lay = ms.state_layout(sc.estimator, sc.sensors)
    n, c = lay["n"], lay["clone"]
    latency = int(f.sens[0, ce.SP_LATENCY])
    assert c >= 0 and latency == 7
    f.truth[:5] = [0.0, 0.1, 0.1, 0.0, 0.0]
    h = sc.settings.control_period
    x_before, P_before = f.x.copy(), f.P.copy()
    ce.sense_and_update(f, 0, 0.0, h, int(sc.noise.seed), 0)
    assert f.counters[ce.K_LOG] == 0  # not arrived
    ekf = ExtendedKalmanFilter(dim_x=n, dim_z=2)
    xe = x_before[:n].copy()
    Pe = P_before[:n, :n].copy()
    xe[c:c + 2] = xe[:2]
    Pe[c:c + 2, :] = Pe[:2, :]
    Pe[:, c:c + 2] = Pe[:, :2]
    ekf.x, ekf.P, ekf.R = xe.reshape(-1, 1), Pe, np.eye(2) * fix.std_L ** 2
    np.testing.assert_allclose(f.P[:n, :n], Pe, rtol=1e-12, atol=1e-15)
    design = sc.controller.design
    q = np.zeros(n)
    q[3], q[4] = sc.estimator.accel_noise_v ** 2, math.radians(sc.estimator.accel_noise_r_deg) ** 2
    q[lay["current_x"]] = q[lay["current_y"]] = sc.estimator.current_walk_U ** 2
    for k in range(1, latency + 1):
        A = complex_step(lambda s: model(design, s, 0.0, 0.0, lay), ekf.x.ravel())
        F = np.eye(n) + A * h + (A * h) @ (A * h) / 2
        ekf.F, ekf.Q = F, np.diag(q) * h
        ekf.x = np.real(rk4(design, ekf.x.ravel(), 0.0, 0.0, h, lay)).reshape(-1, 1)
        ekf.P = F @ ekf.P @ F.T + ekf.Q
        ce.predict(f, h)
        ce.sense_and_update(f, k, k * h, h, int(sc.noise.seed), 0)
    g = gaussian_pair(int(sc.noise.seed), 0, 0, int(f.sens[0, ce.SP_PAIR]))
    z = np.array([[0.0 + fix.std_L * g[0]], [0.1 + fix.std_L * g[1]]])
    H = np.zeros((2, n))
    H[0, c] = H[1, c + 1] = 1.0
    ekf.update(z, lambda s: H, lambda s: H @ s)
    assert f.counters[ce.K_LOG] == 1
    np.testing.assert_allclose(f.x[:n], ekf.x.ravel(), rtol=1e-9, atol=1e-13)
    np.testing.assert_allclose(f.P[:n, :n], ekf.P, rtol=1e-9, atol=1e-13)


# --- the closed loop on the estimate ----------------------------------------------------

def test_dropout_and_outliers_do_not_diverge(base):
    """A DVL blackout of 10 T and fixes with 30 % outliers of 20 m: every outlier is
    rejected by the NIS gate (NIS ~ (20 m / 1 m)² ≫ χ²₀.₉₉₉₉(2) = 18.4), the lost DVL
    samples are exactly those of the window, the estimate stays consistent and the run
    stable."""
    dvl = next(s for s in base.sensors if s.kind == "dvl")
    fix = next(s for s in base.sensors if s.kind == "position_fix")
    sensors = tuple(dataclasses.replace(dvl, dropout_windows=((5.0, 15.0),)) if s is dvl else
                    dataclasses.replace(fix, outlier_probability=0.3) if s is fix else s
                    for s in base.sensors)
    sc = short(dataclasses.replace(base, sensors=sensors), 30.0)
    r = simulate(sc)
    m = r.metrics
    every = int(round(dvl.period_T / sc.settings.control_period))
    h = sc.settings.control_period
    in_window = sum(1 for k in range(0, sc.settings.n_steps // sc.settings.hold_every + 1, every)
                    if 5.0 <= k * h < 15.0)
    assert m["dvl_dropouts"] == in_window
    assert m["fix_outliers"] > 20
    assert m["position_fix_rejected"] >= m["fix_outliers"]
    assert m["verdict"] == "stable"
    assert m["anees"] < 2.0  # bounded: a diverging filter's NEES grows without bound
    err = r.column("y_est_L") - r.column("y_L")
    assert np.all(np.abs(err) < 5 * r.column("y_est_std_L") + 1e-3)


def test_nees_and_nis_consistent_over_runs(base):
    """30 runs (outliers off): each sensor's NIS averaged over all its updates lies inside
    its two-sided 95 % chi-square interval [χ²₀.₀₂₅(k d), χ²₀.₉₇₅(k d)]/k (k updates of d
    dof); the run-averaged NEES at 20 evenly spaced times is below the upper bound
    χ²₀.₉₇₅(30 n)/30 at 19 or more of them (not overconfident; the filter grows
    conservative after a few T: its process noise
    exceeds the truth's, which has none: the lower bound is not asserted)."""
    fix = next(s for s in base.sensors if s.kind == "position_fix")
    sc = short(dataclasses.replace(base, sensors=tuple(
        dataclasses.replace(s, outlier_probability=0.0) if s is fix else s
        for s in base.sensors)), 8.0)
    runs = 30
    results = [simulate(sc, run_id=i) for i in range(runs)]
    assert all(r.verdict == "stable" for r in results)
    n = results[0].layout["n_est"]
    recs = np.array([r.estimates[:, ce.REC_NEES] for r in results])
    times = np.linspace(10, recs.shape[1] - 1, 20).astype(int)
    mean = recs[:, times].mean(axis=0)
    lo, hi = chi2.ppf(0.025, runs * n) / runs, chi2.ppf(0.975, runs * n) / runs
    assert int(np.sum(mean <= hi)) >= 19, (mean, hi)
    for j, name in enumerate(results[0].sensor_names):
        rows = np.concatenate([r.updates[r.updates[:, 1] == j] for r in results])
        dof = int(rows[0, 3])
        k = len(rows)
        lo, hi = chi2.ppf(0.025, k * dof) / k, chi2.ppf(0.975, k * dof) / k
        assert lo <= rows[:, 2].mean() <= hi, (name, rows[:, 2].mean(), lo, hi)


def test_python_law_on_the_estimate_equals_the_compiled_law(base):
    """Computed torque flown compiled, and the same compiled command called as a
    plain-Python law: the same estimate and truth, bit for bit (one filter kernel)."""
    from auvtrack.control.contract import compiled_law

    sc = short(base, 5.0)
    command = compiled_law(type(sc.controller)).command
    cp = sc.controller.packed_params()

    def law(t, m, r, act):
        return command(t, np.array(m[1:]), np.array(r.now[1:]), cp, np.zeros(0))

    a = simulate(sc)
    b = simulate_estimated(sc, law=law)
    assert np.array_equal(a.estimates, b.estimates)
    assert np.array_equal(a.states, b.states)
    assert np.array_equal(a.updates, b.updates)


@pytest.mark.filterwarnings("ignore::auvtrack.control.laws.SPRWarning")
@pytest.mark.parametrize("kind", ["lqr", "adaptive"])
def test_other_laws_fly_on_the_estimate(base, kind):
    """A baseline and a law with a state (its estimates integrated on the filter's
    estimate) are stable on the estimate, tracking within 0.2 L."""
    from auvtrack.control.laws import controller_class

    cls = controller_class(kind, "test")
    gains = {"lam": (1.0, 1.0)} if kind == "adaptive" else {}
    sc = dataclasses.replace(base, controller=cls(design=base.controller.design, **gains))
    r = simulate(short(sc, 10.0))
    assert r.verdict == "stable"
    assert r.metrics["rms_error_y_L"] < 0.2
    assert r.controller_states.shape[1] == len(sc.controller.state_names)


def test_dead_reckoning_drifts(base):
    """Dead reckoning (no fixes) on the same sensors: its position σ grows with time and
    its error exceeds the EKF's; no fix is fused."""
    from auvtrack.engine.estimated import dead_reckoning

    sc = short(base, 30.0)
    ekf, dr = simulate(sc), simulate(dead_reckoning(sc))
    assert dr.metrics["position_fix_updates"] == 0
    std = dr.column("x_est_std_L")
    assert std[-1] > 3 * std[0]
    assert dr.metrics["est_rms_error_x_L"] > ekf.metrics["est_rms_error_x_L"]


def test_same_run_same_numbers_other_run_other_noise(base):
    sc = short(base, 2.0)
    a, b, c = simulate(sc), simulate(sc), simulate(sc, run_id=1)
    assert np.array_equal(a.estimates, b.estimates)
    assert not np.array_equal(a.estimates, c.estimates)


# --- configuration ---------------------------------------------------------------------

@pytest.mark.parametrize("override, message", [
    ("noise.psi_deg=1.0", "the sensors carry their noise"),
    ("settings.control_period=0", "control_period > 0"),
    ('sensors.0.kind="lidar"', "must be one of compass, gyro, dvl, position_fix"),
    ('sensors.0.grade="ring_laser"', "is not a gyro grade"),
    ("sensors.3.latency_T=0.5", "latency_T"),
    ("sensors.2.dropout_probability=1.5", "dropout_probability must be in [0, 1]"),
])
def test_bad_input_is_one_line(override, message):
    with pytest.raises(ConfigError) as e:
        load_scenario("physical-ct-ekf", [override])
    assert message in str(e.value) and "\n" not in str(e.value)


def test_grades_and_si_units():
    """A grade's SI defaults in the vehicle's units (L = 5.3 m, U = 1.5 m/s, T = L/U), and a
    sensor given in SI in an SI scenario."""
    from auvtrack.model.vehicle import Vehicle

    v = Vehicle()
    T = v.length_m / v.speed_m_per_s
    fix = ms.sensor_from_mapping({"kind": "position_fix", "grade": "usbl"}, "s", v.length_m, T)
    assert fix.period_T == pytest.approx(1.0 / T)
    assert fix.std_L == pytest.approx(1.0 / v.length_m)
    assert fix.latency_T == pytest.approx(0.5 / T)
    gyro = ms.sensor_from_mapping({"kind": "gyro", "grade": "mems", "std_deg_per_s": 0.2},
                                  "s", v.length_m, T, si=True)
    assert gyro.std_deg_per_T == pytest.approx(0.2 * T)
    assert gyro.bias_walk_deg_per_T_per_sqrt_T == pytest.approx(1e-3 * T ** 1.5)
    with pytest.raises(ConfigError, match="std_deg_per_s"):
        ms.sensor_from_mapping({"kind": "gyro", "std_deg_per_T": 0.1}, "s", v.length_m, T,
                               si=True)


# --- consistency over the shipped Monte Carlo spec (slow) ------------------------------

def _inside(mean, lo, hi):
    return int(np.sum((mean >= lo) & (mean <= hi)))


@pytest.mark.slow
def test_consistency_over_the_shipped_spec():
    """montecarlo-physical-ct-ekf (100 runs, each sensor's noise drawn): the run-averaged
    NEES at 50 evenly spaced control samples against [χ²₀.₀₂₅(100 n), χ²₀.₉₇₅(100 n)]/100
    (Bar-Shalom, Li & Kirubarajan, ch. 5), and each sensor's run-averaged NIS at 50 of its
    update times (accepted updates) against its bounds: inside at 45 or more. The NEES is
    asserted never above the upper bound (never overconfident) only: v and r have no
    process noise in the truth, the filter's bound on their discretisation error is
    conservative (docs/how-to/estimation.md), and the averaged NEES (about 6.7 for 8
    states) lies below the lower bound at most times."""
    from auvtrack.config.spec import load_spec
    from auvtrack.engine.entry import simulate_batch

    spec = load_spec("montecarlo-physical-ct-ekf")
    runs = np.arange(spec.runs)
    b = simulate_batch(spec.scenarios(runs), save_every=None, run_ids=runs, workers=2)
    res = [b.result(i) for i in range(len(runs))]
    assert all(r.verdict == "stable" for r in res)
    n = res[0].layout["n_est"]
    m = len(res)
    recs = np.array([r.estimates[:, ce.REC_NEES] for r in res])
    times = np.linspace(10, recs.shape[1] - 1, 50).astype(int)
    nees = recs[:, times].mean(axis=0)
    lo, hi = chi2.ppf(0.025, m * n) / m, chi2.ppf(0.975, m * n) / m
    CONSISTENCY["nees_inside"] = _inside(nees, lo, hi)
    CONSISTENCY["nees_below"] = int(np.sum(nees < lo))
    CONSISTENCY["nees_mean"] = float(nees.mean())
    assert np.all(nees <= hi)  # never overconfident
    for j, name in enumerate(res[0].sensor_names):
        rows = [r.updates[(r.updates[:, 1] == j) & (r.updates[:, 4] == 1)] for r in res]
        dof = int(rows[0][0, 3])
        k = min(len(x) for x in rows)
        idx = np.linspace(0, k - 1, 50).astype(int)
        nis = np.array([x[idx, 2] for x in rows]).mean(axis=0)
        lo, hi = chi2.ppf(0.025, m * dof) / m, chi2.ppf(0.975, m * dof) / m
        CONSISTENCY[f"{name}_nis_inside"] = _inside(nis, lo, hi)
        assert CONSISTENCY[f"{name}_nis_inside"] >= 45, (name, nis, lo, hi)


CONSISTENCY: dict = {}


# --- every entry point: on the estimate, or refused in one line ------------------------

def _cli(capsys, *argv):
    from auvtrack.cli import main

    code = main([str(a) for a in argv])
    cap = capsys.readouterr()
    err = [ln for ln in cap.err.splitlines() if ln.startswith("auvtrack: error")]
    return code, cap.out, err


def test_python_law_cli_flies_on_the_estimate(capsys, tmp_path, monkeypatch):
    """`auvtrack run --python-law` on an estimator scenario: the filter's files and
    metrics (formerly it flew on the truth), the same numbers as the API."""
    import json

    from auvtrack.engine.entry import simulate_python

    monkeypatch.chdir(tmp_path)
    (tmp_path / "zero_law.py").write_text("def law(t, m, r, act):\n    return 1.0, -1.0\n")
    code, out, err = _cli(capsys, "run", "--scenario", "physical-ct-ekf", "--set",
                          "settings.t_final=2", "--python-law", "zero_law.py:law", "--out",
                          "o", "--json")
    assert code == 0, err
    rec = json.loads(out)
    assert rec["controller"]["kind"] == "python" and rec["estimator"] == "ekf"
    assert (tmp_path / "o" / "updates.csv").read_text().startswith("t_T,sensor,nis,dof,")
    sc = load_scenario("physical-ct-ekf", ["settings.t_final=2"])
    api = simulate_python(sc, lambda t, m, r, a: (1.0, -1.0))
    assert rec["est_rms_error_y_L"] == pytest.approx(api.metrics["est_rms_error_y_L"],
                                                     rel=1e-12)
    assert api.estimates is not None and len(api.updates) > 0


def test_batch_flies_each_run_on_the_estimate(base):
    """simulate_batch with estimator and truth scenarios mixed: every run's metrics equal
    simulate's (the estimate's included), on 2 threads."""
    from auvtrack.engine.entry import simulate_batch

    sc = short(base, 2.0)
    truth = dataclasses.replace(sc, estimator=None, sensors=(), name="truth")
    b = simulate_batch([sc, truth, sc], run_ids=[0, 0, 3], workers=2, save_every=None)
    for i, (s, run) in enumerate([(sc, 0), (truth, 0), (sc, 3)]):
        assert b.metrics[i] == simulate(s, run_id=run).metrics
    assert "anees" in b.metrics[2] and "anees" not in b.metrics[1]
    assert np.array_equal(b.result(2).estimates, simulate(sc, run_id=3).estimates)


@pytest.mark.parametrize("argv, words", [
    (("montecarlo", "montecarlo-physical-ct-ekf", "--runs", "2"),
     "a campaign (auvtrack montecarlo) flies the law on the true state"),
    (("ros2", "plant", "--scenario", "physical-ct-ekf"), "the ROS 2 node"),
])
def test_unsupported_entry_points_refuse_in_one_line(capsys, tmp_path, monkeypatch, argv,
                                                     words):
    monkeypatch.chdir(tmp_path)
    code, out, err = _cli(capsys, *argv, "--out", "o") if argv[0] == "montecarlo" else \
        _cli(capsys, *argv)
    assert code == 2 and len(err) == 1 and words in err[0], err
    assert not (tmp_path / "o").exists()  # nothing written


def test_nmpc_env_and_truth_loops_refuse(tmp_path):
    """The NMPC baseline, the Gymnasium environment, the stepped truth loops
    (Simulation, BatchSimulation) and campaigns (packing) refuse an [estimator]."""
    from auvtrack.config.scenarios import load_nmpc_scenario
    from auvtrack.engine.batch import BatchSimulation
    from auvtrack.engine.simulate import Simulation
    from auvtrack.envs.task import load_task

    sc = load_scenario("physical-ct-ekf")
    for make in (lambda: Simulation(sc), lambda: BatchSimulation([sc]),
                 lambda: load_task(scenario=sc)):
        with pytest.raises(ConfigError, match=r"\[estimator\]") as e:
            make()
        assert "\n" not in str(e.value)
    text = (ms.__file__.rsplit("/", 2)[0] + "/data/scenarios/physical-ct-ekf.toml")
    body = open(text).read().replace('kind = "computed_torque"\nlambda = [1.0, 1.0]',
                                     'kind = "nmpc"')
    (tmp_path / "n.toml").write_text(body)
    with pytest.raises(ConfigError, match="NMPC baseline flies on the true state"):
        load_nmpc_scenario(str(tmp_path / "n.toml"))
