"""The core: each law and the integrator checked against mathematics or an independent method."""
import dataclasses
import math
import warnings

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import twins
from auvtrack.model.actuators import Rudders
from auvtrack.control.contract import Measurement
from auvtrack.control.laws import (AdaptiveComputedTorque, ComputedTorque, SlidingMode,
                                  SPRWarning, parameter_functions)
from auvtrack.core import controllers as kc
from auvtrack.core import rng
from auvtrack.core import sim as ks
from auvtrack.model.disturbances import ParameterVariation, StepDisturbance
from auvtrack.model.references import Sine, SumOfSines, Waypoints
from auvtrack.engine.simulate import Initial, Scenario, Settings, simulate
from auvtrack.model.vehicle import Coefficients, CrossflowDrag, Vehicle

UNLIMITED = Rudders(limit_deg=math.inf)
SEED_REF = SumOfSines.seed(2.0, 1.0, 2.0, "cos")  # §4.1: [2 sin t, cos 2t]
SLOW_REF = SumOfSines.seed(2.0, 0.3, 0.2, "cos")  # §4.2
# A design model that is wrong by 20-40 % in four derivatives (the truth is the default).
WRONG = Coefficients().scaled({"Y_v": 1.3, "N_r": 0.7, "Y_delta_s": 1.2, "N_delta_b": 0.8})


def scenario(controller, reference=SEED_REF, t_final=10.0, dt=1e-3, save_every=1, **kw):
    return Scenario(controller=controller, reference=reference, rudders=kw.pop("rudders", UNLIMITED),
                    settings=Settings(dt=dt, t_final=t_final, save_every=save_every,
                                      **kw.pop("settings", {})), **kw)


def closed_form(e0, ed0, lam, t):
    """Solution of ë + 2λė + λ²e = 0."""
    return (e0 + (ed0 + lam * e0) * t) * np.exp(-lam * t)


# --- model ----------------------------------------------------------------------

def test_model_matrices_solve_eqs_19_20():
    """a, b satisfy M [a | b] = [[Y_v, Y_r - m, Y_δs, Y_δb], [N_v, N_r - m x_G, N_δs, N_δb]]."""
    c = Coefficients()
    mats = c.model_matrices()
    m = np.array([[c.m - c.Y_vdot, c.m * c.x_G - c.Y_rdot], [c.m * c.x_G - c.N_vdot, c.I_z - c.N_rdot]])
    rhs = np.array([[c.Y_v, c.Y_r - c.m, c.Y_delta_s, c.Y_delta_b],
                    [c.N_v, c.N_r - c.m * c.x_G, c.N_delta_s, c.N_delta_b]])
    np.testing.assert_allclose(m @ np.hstack([mats["a"], mats["b"]]), rhs, rtol=1e-13, atol=1e-16)


def test_crossflow_drag_quadrature_of_the_ellipse():
    """For r = 0, d1 = C_D v|v| ∫h = C_D v|v| π h_max/4 and d2 = 0 by symmetry."""
    drag = CrossflowDrag(enabled=True, drag_coefficient=0.6, max_height=0.05, nodes=64)
    xi, w = drag.quadrature()
    from auvtrack.core.vehicle import crossflow_drag
    d1, d2 = crossflow_drag(0.2, 0.0, xi, w)
    assert d1 == pytest.approx(0.6 * 0.04 * math.pi * 0.05 / 4, rel=2e-4)
    assert abs(d2) < 1e-15
    d1, d2 = crossflow_drag(-0.2, 0.0, xi, w)
    assert d1 < 0  # opposes the motion
    box = CrossflowDrag(enabled=True, profile_xi=(-0.5, 0.5), profile_height=(0.04, 0.04), nodes=64)
    d1, d2 = crossflow_drag(0.0, 0.3, *box.quadrature())  # ∫ξ|ξ| = 0, ∫ξ²|ξ| = 1/32
    assert abs(d1) < 1e-15
    assert d2 == pytest.approx(0.6 * 0.04 * 0.09 / 32, rel=1e-6)  # |ξ|³ kinks at 0: GL converges as n⁻⁴


def test_drag_plant_slows_a_free_turn():
    """The truth plant with cross-flow drag turns more slowly under the same fixed rudder."""
    fixed = SlidingMode()  # any law: its rudders are pinned by a 1e-9° limit
    rates = []
    for enabled in (False, True):
        sc = scenario(fixed, SumOfSines(), t_final=1.0, save_every=100, initial=Initial(psi_deg=0.0),
                      rudders=Rudders(limit_deg=1e-9),
                      disturbances=(StepDisturbance(channel="bow", fraction=0.1, t_start=0.0, t_end=31.0),),
                      vehicle=Vehicle(drag=CrossflowDrag(enabled=enabled)))
        rates.append(simulate(sc).column("r_deg_per_T")[-1])
    assert abs(rates[1]) < abs(rates[0])


# --- computed torque --------------------------------------------------------------

@pytest.mark.parametrize("lam", [(5.0, 5.0), (3.0, 6.0)])
def test_computed_torque_follows_closed_form_error(lam):
    """Exact model, no disturbance: ỹ, ψ̃ solve ë + 2λė + λ²e = 0 (seed Eq. 8 with zero RHS)."""
    r = simulate(scenario(ComputedTorque(lam=lam)))
    t = r.t
    psi0 = math.radians(30)
    ey = closed_form(0.0, math.sin(psi0) - 2.0, lam[0], t)   # ẏ(0) = u sin ψ0, ẏ_d(0) = 2
    ep = closed_form(psi0 - 1.0, 0.0, lam[1], t)            # ψ_d(0) = cos 0 = 1 rad
    assert np.max(np.abs(r.column("error_y_L") - ey)) < 1e-6
    assert np.max(np.abs(np.radians(r.column("error_psi_deg")) - ep)) < 1e-6


def test_parameterized_law_equals_eqs_30_31():
    """Eqs. (32)-(35) with the true p_i (p7 corrected) give the rudders of Eqs. (30)-(31);
    the p7 printed in the seed (b21 a21) does not."""
    rng = np.random.default_rng(1)
    design = Coefficients()
    ct = ComputedTorque(design=design)
    cp = ct.params()
    p = parameter_functions(design)
    m = design.model_matrices()
    (a11, a12), (a21, a22) = m["a"]
    (b11, b12), (b21, b22) = m["b"]
    d = (b11 * b22 - b21 * b12) * design.u ** 2
    p7_printed = (b21 * a21 - b11 * a22 + b21) * design.u / d
    worst = 0.0
    for _ in range(200):
        psi, v, r, mu, nu = rng.uniform(-1.2, 1.2), *rng.normal(0, 0.5, 2), *rng.normal(0, 3, 2)
        meas = Measurement(t_T=0.0, x_L=0.0, y_L=0.0, psi_rad=psi, v_U=v, r_rad_per_T=r,
                           ydot_U=0.0, cos_psi=math.cos(psi), sin_psi=math.sin(psi))
        direct = np.array(kc.invert_model(mu, nu, meas, cp))
        param = np.array(kc.parameterized_law(p, mu, nu, math.cos(psi), math.sin(psi), v, r))
        worst = max(worst, np.max(np.abs(direct - param)) / (1 + np.max(np.abs(direct))))
    assert worst < 1e-12
    assert abs(p7_printed - p[6]) > 1e-3 * abs(p[6])


# --- integrator ---------------------------------------------------------------------

def final_state(sc):
    """State (internal units) and controller state at t_final."""
    sc = dataclasses.replace(sc, settings=dataclasses.replace(sc.settings,
                                                              save_every=sc.settings.n_steps))
    r = simulate(sc)
    assert r.stable
    return r.equation_states[-1]


def test_rk4_is_fourth_order():
    """Final-state errors against DOP853 (rtol 1e-13) shrink 2⁴-fold per step halving."""
    sc = scenario(ComputedTorque(design=WRONG), t_final=4.0,
                  variations=(ParameterVariation(relative_amplitude=0.3),))
    exact = solve_ivp(twins.closed_loop(sc), (0, 4.0), twins.initial_state(sc), method="DOP853",
                      rtol=1e-13, atol=1e-14).y[:, -1]
    errs = [np.max(np.abs(final_state(dataclasses.replace(sc, settings=Settings(dt=dt, t_final=4.0)))
                          - exact)) for dt in (0.02, 0.01, 0.005)]
    orders = [math.log2(a / b) for a, b in zip(errs, errs[1:])]
    assert all(3.8 < q < 4.2 for q in orders), orders


# (controller, reference, dt): sat(s/Φ) has a kink at |s| = Φ, where RK4 is locally only
# second order, so the sliding case takes a smaller step.
CASES = {
    "computed_torque": lambda: (ComputedTorque(design=WRONG), SEED_REF, 1e-3),
    "sliding_sat": lambda: (SlidingMode(k=(10.0, 10.0), boundary_layer=(0.5, 0.5), design=WRONG),
                            SumOfSines.seed(2, 1, 1, "sin"), 2.5e-4),
    "adaptive": lambda: (AdaptiveComputedTorque(lam=(3.0, 3.0), phi=(2.0, 2.0), gamma=(0.05,),
                                                design=WRONG), SLOW_REF, 1e-3),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_kernel_agrees_with_independent_twin_under_dop853(case):
    """The compiled closed loop (RK4) against the plain-Python twin integrated by scipy's
    DOP853 at rtol 1e-12: states agree to 1e-7, with 10 % parameter variation."""
    ctl, ref, dt = CASES[case]()
    sc = scenario(ctl, ref, t_final=5.0, dt=dt, save_every=int(round(0.5 / dt)),
                  variations=(ParameterVariation(relative_amplitude=0.1),))
    r = simulate(sc)
    sol = solve_ivp(twins.closed_loop(sc), (0, 5.0), twins.initial_state(sc), method="DOP853",
                    rtol=1e-12, atol=1e-13, t_eval=r.t, max_step=0.05)
    assert sol.success
    err = np.max(np.abs(r.equation_states - sol.y.T))
    assert err < 1e-7, err


# --- adaptive control -----------------------------------------------------------------

def adaptive_case(t_final=60.0):
    ctl = AdaptiveComputedTorque(lam=(3.0, 3.0), phi=(1.0, 1.0), gamma=(50.0,), design=WRONG)
    return ctl, scenario(ctl, SLOW_REF, t_final=t_final, dt=2e-3, save_every=5)


def lyapunov_series(ctl, r):
    tab = r.table()
    p_true = parameter_functions(Coefficients())
    psi = np.radians(tab["psi_deg"])
    ydot = np.sin(psi) + tab["v_U"] * np.cos(psi)
    return ctl.lyapunov(tab["error_y_L"], ydot - tab["ydot_d_U"], np.radians(tab["error_psi_deg"]),
                        np.radians(tab["r_deg_per_T"] - tab["psidot_d_deg_per_T"]),
                        r.controller_states[:, :8], p_true)


def test_adaptive_lyapunov_function_never_increases_and_error_vanishes():
    """Constant unknown parameters, SPR gains: V of Eq. (12) is non-increasing (to the RK4
    truncation level) and the tracking error goes to zero."""
    ctl, sc = adaptive_case()
    assert not ctl.spr_violations()
    r = simulate(sc)
    assert r.stable
    v = lyapunov_series(ctl, r)
    assert np.max(np.diff(v)) <= 1e-9 * v[0]
    assert v[-1] < 0.02 * v[0]
    err = np.abs(r.column("error_y_L"))
    assert err[-100:].max() < 0.02 * err.max()
    assert r.metrics["tail_rms_error_psi_deg"] < 0.05 * r.metrics["max_error_psi_deg"]


def test_spr_check_matches_frequency_response():
    """The package's SPR verdict agrees with the frequency response: Re h(jω) > 0 on a grid
    of ω, and ω² Re h(jω) staying positive as ω → ∞, for h = (s+φ)/(s²+2λs+λ²)."""
    w = np.logspace(-3, 5, 40000)
    s = 1j * w
    for lam, phi in [(10, 100), (15, 100), (3, 2), (3, 5.9), (3, 6.1), (1, 0.5), (2, 4.0)]:
        re = np.real((s + phi) / (s * s + 2 * lam * s + lam * lam))
        spr = bool(np.all(re > 0) and re[-1] * w[-1] ** 2 > 1e-3)  # and ω² Re h ↛ 0 as ω → ∞
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SPRWarning)
            ctl = AdaptiveComputedTorque(lam=(lam, 1.0), phi=(phi, 0.5))
        assert (not ctl.spr_violations()) == spr, (lam, phi)


def test_seed_gains_warn_about_spr():
    with pytest.warns(SPRWarning, match="channel 1: phi_1 = 100 must be below K_v = 2\\*lambda_1 = 20"):
        AdaptiveComputedTorque(lam=(10.0, 15.0), phi=(100.0, 100.0))


def test_estimate_box_keeps_hhat_invertible():
    """For the seed's vehicle p4 p5 < 0, so det Ĥ = p1 p8 - p4 p5 > 0 in any sign-keeping box;
    with both rudders yawing the same way (N_δs > 0) a wide box would let det Ĥ reach 0."""
    ctl = AdaptiveComputedTorque(lam=(3, 3), phi=(1, 1), bound=0.99)
    assert ctl.min_det_hhat() > 0
    same_way = Coefficients(N_delta_s=0.0047)
    assert AdaptiveComputedTorque(lam=(3, 3), phi=(1, 1), bound=0.1, design=same_way).min_det_hhat() > 0
    with pytest.raises(ValueError, match="singular"):
        AdaptiveComputedTorque(lam=(3, 3), phi=(1, 1), bound=0.9, design=same_way)


# --- sliding control --------------------------------------------------------------------

@pytest.mark.parametrize("k", [2.0, 6.0])
def test_sliding_surfaces_reach_the_boundary_layer_in_time(k):
    """Exact model: ṡ = -k sgn s outside the layer, so |s_i| reaches Φ_i by (|s_i(0)| - Φ_i)/k_i."""
    ctl = SlidingMode(lam=(5.0, 5.0), k=(k, k), boundary_layer=(0.1, 0.1))
    r = simulate(scenario(ctl, SumOfSines.seed(2, 1, 1, "sin"), t_final=3.0))
    tab = r.table()
    psi = np.radians(tab["psi_deg"])
    s1 = (np.sin(psi) + tab["v_U"] * np.cos(psi) - tab["ydot_d_U"]) + 5.0 * tab["error_y_L"]
    s2 = np.radians(tab["r_deg_per_T"] - tab["psidot_d_deg_per_T"]) + 5.0 * np.radians(tab["error_psi_deg"])
    bounds = ctl.reaching_time_bound((s1[0], s2[0]))
    for s, bound in zip((s1, s2), bounds):
        inside = np.nonzero(np.abs(s) <= 0.1 + 1e-12)[0]
        t_reach = r.t[inside[0]]
        assert t_reach <= bound + 2e-3
        assert t_reach >= bound - 2e-3  # equality: ṡ = -k exactly on the exact model
        assert np.all(np.abs(s[inside[0]:]) <= 0.1 + 1e-9)  # and it stays inside


# --- references, disturbances, verdicts ------------------------------------------------

def test_references_have_exact_derivatives():
    ref = SumOfSines(y=(Sine(amplitude=2, omega=0.3), Sine(amplitude=0.5, omega=1.7, phase_deg=40)),
                     psi=(Sine(amplitude_deg=20, omega=0.9),), y_offset=1.0)
    wp = Waypoints(t=(0, 4, 9, 15), y=(0, 2, -1, 0.5), psi_deg=(0, 30, -20, 10))
    t = np.linspace(-1, 16, 341)
    h = 1e-5
    for r in (ref, wp):
        f, fp, fm = r.evaluate(t), r.evaluate(t + h), r.evaluate(t - h)
        for ch in (0, 3):
            np.testing.assert_allclose(f[:, ch + 1], (fp[:, ch] - fm[:, ch]) / (2 * h), atol=1e-7)
            np.testing.assert_allclose(f[:, ch + 2], (fp[:, ch + 1] - fm[:, ch + 1]) / (2 * h), atol=1e-5)
    pts = wp.evaluate(np.array(wp.t))
    np.testing.assert_allclose(pts[:, 0], wp.y, atol=1e-12)
    np.testing.assert_allclose(np.degrees(pts[:, 3]), wp.psi_deg, atol=1e-10)
    ends = wp.evaluate(np.array([-1.0, 0.0, 15.0, 16.0]))
    np.testing.assert_allclose(ends[:, [1, 2, 4, 5]], 0.0, atol=1e-9)  # C² join to the holds


def test_step_disturbance_sizes():
    c = Coefficients()
    (row,) = StepDisturbance(channel="bow", fraction=0.1).rows(c)
    assert row == [ks.DIST_BOW, pytest.approx(3.0), 10.0, 20.0]
    (row,) = StepDisturbance(channel="sway", fraction=0.2).rows(c)
    assert row[1] == pytest.approx(0.2 * 30 * (0.01241 + 0.01241))
    assert len(StepDisturbance(channel="both").rows(c)) == 2


def test_bow_disturbance_gives_the_predicted_steady_errors():
    """Exact computed torque, tracking y_d = ψ_d = 0 from rest, a bow-rudder step d: the law
    does not see d, so ψ̃'' + 2λψ̃' + λ²ψ̃ = b22 d u² and ỹ'' + … = b12 d u² cos ψ exactly,
    giving ψ̃ → b22 d/λ² and ỹ → b12 d cos(ψ̃)/λ²."""
    lam, d = 5.0, 3.0
    sc = scenario(ComputedTorque(lam=(lam, lam)), SumOfSines(), t_final=16.0,
                  initial=Initial(psi_deg=0.0),
                  disturbances=(StepDisturbance(fraction=0.1, t_start=1.0, t_end=19.0),))
    r = simulate(sc)
    b = Coefficients().model_matrices()["b"]
    ep = np.radians(r.column("error_psi_deg")[-1])
    assert ep == pytest.approx(b[1, 1] * d / lam ** 2, rel=1e-9)
    assert r.column("error_y_L")[-1] == pytest.approx(b[0, 1] * d * math.cos(ep) / lam ** 2, rel=1e-9)


def test_singularity_is_a_verdict_without_nan():
    ref = SumOfSines(y=(), psi=(Sine(amplitude_deg=120.0, omega=0.5),))
    r = simulate(scenario(ComputedTorque(), ref, t_final=20.0, save_every=10,
                          settings={"max_rudder_deg": 1e300}))
    assert r.verdict == "singular"
    assert "cos(psi) = 0" in r.metrics["reason"]
    assert 0 < r.metrics["t_end_T"] < 20.0
    assert np.all(np.isfinite(r.states)) and np.all(np.isfinite(r.rudders))
    assert r.t[-1] <= r.metrics["t_end_T"]


def test_saturation_clips_and_counts():
    r = simulate(scenario(ComputedTorque(), rudders=Rudders(limit_deg=30.0), save_every=1))
    assert r.metrics["delta_b_max_deg"] <= 30.0 and r.metrics["delta_b_min_deg"] >= -30.0
    cmd = np.abs(r.rudders[:, :2]).max(axis=1)
    assert r.metrics["saturated_fraction"] == pytest.approx(np.mean(cmd > 30.0), abs=1e-12)


def test_rate_limited_servo_never_exceeds_its_rate():
    sc = scenario(ComputedTorque(), rudders=Rudders(limit_deg=30.0, rate_limit_deg_per_T=40.0))
    r = simulate(sc)
    servo = r.column("delta_b_servo_deg")
    assert np.max(np.abs(np.diff(servo))) / 1e-3 <= 40.0 * (1 + 1e-9)


def test_held_control_converges_to_continuous_at_first_order():
    """Digital control held over the period h differs from continuous control by O(h)."""
    ref_run = final_state(scenario(ComputedTorque(design=WRONG), t_final=3.0, save_every=0))
    errs = []
    for period in (0.02, 0.01):
        sc = scenario(ComputedTorque(design=WRONG), t_final=3.0, save_every=0,
                      settings={"control_period": period})
        errs.append(np.max(np.abs(final_state(sc) - ref_run)))
    assert 1.7 < errs[0] / errs[1] < 2.3


def test_noise_is_gaussian_and_independent():
    """Kolmogorov-Smirnov against N(0, 1) for each output of the Box-Muller pair, χ²(2) for
    z0² + z1² and uniformity of the angle (the pair's joint law), and no correlation between
    the pair's outputs, successive samples, channels of different pairs, neighbouring runs
    and seeds (|r| < 4/√n, ~4 standard errors). Fixed counters: the p-values are fixed numbers."""
    from scipy import stats
    n = 20000
    pairs = np.array([rng.gaussian_pair(7, 3, i, 1) for i in range(n)])
    z0, z1 = pairs[:, 0], pairs[:, 1]
    for z in (z0, z1):
        assert stats.kstest(z, "norm").pvalue > 1e-3
    assert stats.kstest(z0 ** 2 + z1 ** 2, stats.chi2(2).cdf).pvalue > 1e-3
    assert stats.kstest((np.arctan2(z1, z0) + np.pi) / (2 * np.pi), "uniform").pvalue > 1e-3
    other_pair = np.array([rng.gaussian(7, 3, i, 4) for i in range(n)])
    next_run = np.array([rng.gaussian(7, 4, i, 2) for i in range(n)])
    next_seed = np.array([rng.gaussian(8, 3, i, 2) for i in range(n)])
    for a, b in ((z0, z1), (z0[:-1], z0[1:]), (z1[:-1], z1[1:]), (z0, other_pair),
                 (z0, next_run), (z0, next_seed)):
        assert abs(np.corrcoef(a, b)[0, 1]) < 4 / math.sqrt(a.size)
    assert abs(stats.spearmanr(z0 ** 2, z1 ** 2).statistic) < 4 / math.sqrt(n)
    assert rng.gaussian(7, 3, 11, 2) == rng.gaussian_pair(7, 3, 11, 1)[0]
    assert rng.gaussian(7, 3, 11, 3) == rng.gaussian_pair(7, 3, 11, 1)[1]
    assert rng.gaussian(7, 3, 11, 2) == rng.gaussian(7, 3, 11, 2) != rng.gaussian(8, 3, 11, 2)


def test_quiet_channels_do_not_change_the_others_draws():
    std = np.array([0.0, 0.5, 0.0, 0.0, 2.0, 0.0])
    out = np.full(6, 9.0)
    rng.draw_noise(std, 1, 2, 3, out)
    assert out[0] == out[2] == out[3] == out[5] == 9.0  # quiet: untouched
    assert out[1] == 0.5 * rng.gaussian(1, 2, 3, 1) and out[4] == 2.0 * rng.gaussian(1, 2, 3, 4)


# Published outputs of splitmix64 (Vigna's reference splitmix64.c: state += golden, then
# the finalizer): the first five from state 0, the first three from state 1234567
# (6457827717110365317, ... as Java's SplittableRandom gives them).
SPLITMIX64 = {0: (0xE220A8397B1DCDAF, 0x6E789E6AA1B965F4, 0x06C45D188009454F,
                  0xF88BB8A8724C81EC, 0x1B39896A51A8749B),
              1234567: (0x599ED017FB08FC85, 0x2C73F08458540FA5, 0x883EBCE5A3F27C77)}


def test_one_mixer_for_noise_and_campaign_inputs_is_splitmix64():
    """The noise's mixer in numpy and compiled, and the campaign inputs' mixer, on the Weyl
    sequence seed + k·golden give splitmix64's published outputs."""
    from auvtrack.model import distributions
    for seed, outputs in SPLITMIX64.items():
        k = np.arange(1, len(outputs) + 1, dtype=np.uint64)
        with np.errstate(over="ignore"):
            states = np.uint64(seed) + k * rng.GOLDEN
            want = np.array(outputs, dtype=np.uint64)
            assert np.array_equal(rng.mix64(states), want)
            assert np.array_equal(distributions._mix(states), want)
        assert [int(rng._mix64(z)) for z in states] == list(outputs)  # compiled
    assert rng.GOLDEN == np.uint64(0x9E3779B97F4A7C15)
    assert rng.mix64(np.uint64(0)) == 0  # the finalizer fixes 0


def test_filtered_accelerations_converge_to_ideal_measurement():
    """The adaptive law fed by the state-variable filter approaches the ideal-acceleration run
    as the filter bandwidth grows (the filter lag is ~2ζ/ω_f)."""
    base = AdaptiveComputedTorque(lam=(3.0, 3.0), phi=(1.0, 1.0), gamma=(50.0,), design=WRONG)
    ideal = simulate(scenario(base, SLOW_REF, t_final=20.0, save_every=100)).controller_states[:, :8]
    gaps = []
    for wf in (50.0, 200.0, 800.0):
        ctl = dataclasses.replace(base, acceleration="filtered", filter_bandwidth=wf)
        est = simulate(scenario(ctl, SLOW_REF, t_final=20.0, save_every=100)).controller_states[:, :8]
        gaps.append(np.max(np.abs(est - ideal) / np.abs(ideal[0])))
    assert gaps[2] < 0.1 and gaps[2] < gaps[1] / 2 < gaps[0] / 4


def test_sensor_noise_is_seeded():
    from auvtrack.model.disturbances import SensorNoise
    noise = SensorNoise(psi_deg=0.5, y=0.01, seed=3)
    a, b, c = (simulate(scenario(ComputedTorque(), noise=n, t_final=2.0))
               for n in (noise, noise, dataclasses.replace(noise, seed=4)))
    assert np.array_equal(a.states, b.states)
    assert np.max(np.abs(a.states - c.states)) > 1e-3


def test_projection_keeps_estimates_in_their_box():
    """A narrow box (±5 %) around a 20-40 %-wrong design: the estimates press against it
    and never leave it (the projection of ``ad_state_rate`` and the clamp of ``ad_post_step``)."""
    ctl = AdaptiveComputedTorque(lam=(3.0, 3.0), phi=(1.0, 1.0), gamma=(50.0,), design=WRONG,
                                 bound=0.05)
    est = simulate(scenario(ctl, SLOW_REF, t_final=20.0, save_every=10)).controller_states[:, :8]
    lo, hi = ctl.estimate_box()
    assert np.all(est >= lo) and np.all(est <= hi)
    at_bound = np.isclose(est, lo, rtol=1e-12, atol=0) | np.isclose(est, hi, rtol=1e-12, atol=0)
    assert at_bound.mean() > 0.1
