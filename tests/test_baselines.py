"""The LQR and PID baselines against closed forms and python-control's design."""
import dataclasses
import math
import sys

import numpy as np
import pytest
import scipy.linalg

import twins
from auvtrack.model.actuators import Rudders
from auvtrack.control.baselines import LQR, PID, cruise_linearization
from auvtrack.control.contract import Measurement, ReferenceSample
from auvtrack.schema import ConfigError
from auvtrack.model.disturbances import StepDisturbance
from auvtrack.model.references import SumOfSines
from auvtrack.config.scenarios import load_scenario
from auvtrack.engine.simulate import Initial, Scenario, Settings, simulate
from auvtrack.model.vehicle import Coefficients

UNLIMITED = Rudders(limit_deg=math.inf)


def _closed_loop_rate(law, z):
    """[ẏ, ψ̇, v̇, ṙ] of the truth plant (the plain-Python twin) under the law's compiled
    command, zero reference, at z = [y, ψ, v, r] (x = 0: nothing depends on it)."""
    y, psi, v, r = z
    c = Coefficients()
    meas = Measurement(t_T=0.0, x_L=0.0, y_L=y, psi_rad=psi, v_U=v, r_rad_per_T=r,
                       ydot_U=c.u * math.sin(psi) + v * math.cos(psi),
                       cos_psi=math.cos(psi), sin_psi=math.sin(psi))
    zero_reference = ReferenceSample(*[0.0] * len(ReferenceSample._fields))
    stern, bow = law.kernels.command(meas, zero_reference, law.params(), np.zeros(0))
    values = {n: getattr(c, n) for n in c.__dataclass_fields__}
    ds, _ = twins.plant(values, 0.0, np.array([0.0, y, psi, v, r]), stern, bow)
    return ds[1:]


def test_lqr_closed_loop_has_the_designed_eigenvalues():
    """At straight-line cruise with zero reference the linearized closed loop (without the
    neutral x) has python-control's eigenvalues of A - BK, to 1e-9."""
    law = LQR()
    _, designed = law.design_gains()
    eps = 1e-5  # central differences; the loop is odd in its state, so the error is O(eps⁴)
    jac = np.column_stack([(_closed_loop_rate(law, eps * e) - _closed_loop_rate(law, -eps * e))
                           / (2 * eps) for e in np.eye(4)])
    got = np.sort_complex(np.linalg.eigvals(jac))
    want = np.sort_complex(designed)
    assert np.max(np.abs(got - want)) < 1e-9
    assert np.all(want.real < -3.0)  # a real design, not the trivial one


def test_lqr_small_offset_decays_as_the_linear_closed_loop():
    """From a 1e-3 offset the simulated errors follow exp((A - BK) t) e0; the loop's
    nonlinearity is odd, so the difference is of relative order |e0|² (RK4 adds ~1e-12)."""
    law = LQR()
    a, b = cruise_linearization(law.design)
    k, _ = law.design_gains()
    e0 = np.array([1e-3, math.radians(0.05), 0.0, 0.0])
    sc = Scenario(controller=law, reference=SumOfSines(), rudders=UNLIMITED,
                  initial=Initial(y=e0[0], psi_deg=0.05),
                  settings=Settings(dt=1e-3, t_final=3.0, save_every=50))
    res = simulate(sc)
    pred = np.array([scipy.linalg.expm((a - b @ k) * t) @ e0 for t in res.t])
    got = np.column_stack([res.column("y_L"), np.radians(res.column("psi_deg"))])
    assert np.max(np.abs(got - pred[:, :2])) < 1e-6 * np.max(np.abs(e0))
    assert np.max(np.abs(pred[:, 0])) > 5e-4  # the check sees the motion


def test_lqr_feedforward_tracks_the_seed_reference_exactly():
    """On the exact model the model-inversion feedforward makes zero error invariant:
    after the transient the §4.1 run's errors vanish to round-off."""
    res = simulate(load_scenario("baseline-lqr"))
    assert res.stable
    assert res.metrics["tail_max_error_y_L"] < 1e-9
    assert res.metrics["tail_max_error_psi_deg"] < 1e-7
    assert res.metrics["max_error_y_L"] > 0.1  # there was a transient from x0


def test_lqr_weights_come_from_the_scenario_and_control_is_needed(monkeypatch):
    sc = load_scenario("baseline-lqr", ["controller.q=[4.0, 2.0, 0.0, 0.0]", "controller.r=1e-3"])
    assert sc.controller.q == (4.0, 2.0, 0.0, 0.0) and sc.controller.r == (1e-3, 1e-3)
    a, b = cruise_linearization(Coefficients())
    k, _ = sc.controller.design_gains()
    # K = R⁻¹ Bᵀ S with S solving the continuous Riccati equation
    s = scipy.linalg.solve_continuous_are(a, b, np.diag([4.0, 2.0, 0.0, 0.0]), 1e-3 * np.eye(2))
    np.testing.assert_allclose(k, b.T @ s / 1e-3, rtol=1e-8)
    monkeypatch.setitem(sys.modules, "control", None)  # python-control not installed
    with pytest.raises(ConfigError) as e:
        load_scenario("baseline-lqr", ["controller.r=2e-3"])
    assert "needs python-control: pip install control" in str(e.value)
    assert "\n" not in str(e.value)


def _set_point(pid, t_final=20.0, fraction=0.05):
    """y_d = 1 L, ψ_d = 0 from the seed's x0, a constant bow-rudder disturbance all run."""
    return Scenario(controller=pid, reference=SumOfSines(y_offset=1.0), rudders=UNLIMITED,
                    disturbances=(StepDisturbance(channel="bow", fraction=fraction,
                                                  t_start=0.0, t_end=1e6),),
                    settings=Settings(dt=1e-3, t_final=t_final, save_every=100))


def test_pid_integral_removes_the_steady_error_of_a_constant_disturbance():
    pid = PID()
    slowest = min(-p.real.max() for p in pid.poles())
    assert slowest == pytest.approx(3.0, rel=1e-4)  # triple pole at -3
    res = simulate(_set_point(pid, t_final=20.0))
    # by t = 15 T the slowest mode has decayed by e^-45 t² ~ 1e-17
    tail = res.t >= 15.0
    assert np.max(np.abs(res.column("error_y_L")[tail])) < 1e-9
    assert np.max(np.abs(np.radians(res.column("error_psi_deg")[tail]))) < 1e-9
    # the integrators hold what the disturbance needs: δb = -d, δs = 0
    assert res.column("delta_b_deg")[-1] == pytest.approx(-1.5, abs=1e-8)
    assert abs(res.column("delta_s_deg")[-1]) < 1e-8


def test_pid_without_integral_keeps_the_closed_form_offset():
    """k_i = 0: at rest ÿ = μ + b12 u² d cos ψ and ψ̈ = ν + b22 u² d (Eqs. 28-29 with the
    disturbance d on the bow rudder), so ψ̃ = b22 u² d / k_p,2 and ỹ = b12 u² d cos ψ / k_p,1."""
    pid = PID(kp=(9.0, 9.0), ki=(0.0, 0.0), kd=(6.0, 6.0))  # double pole at -3
    res = simulate(_set_point(pid, t_final=20.0))
    b = Coefficients().model_matrices()["b"]
    d = 0.05 * 30.0
    psi = b[1, 1] * d / 9.0
    ey = b[0, 1] * d * math.cos(psi) / 9.0
    assert math.radians(res.column("error_psi_deg")[-1]) == pytest.approx(psi, abs=1e-9)
    assert res.column("error_y_L")[-1] == pytest.approx(ey, abs=1e-9)
    assert abs(ey) > 0.01 and abs(psi) > 0.1  # a real offset


def test_pid_anti_windup_holds_the_integrators_at_the_limit():
    """With the rudders at a 10° limit, a set-point step of 0.3 L winds the plain integrator
    up and overshoots; conditional integration winds up less and overshoots less."""
    limit, step = 10.0, 0.3
    runs = {}
    for aw in (True, False):
        pid = PID(windup_limit_deg=limit, anti_windup=aw)
        sc = Scenario(controller=pid, reference=SumOfSines(y_offset=step),
                      rudders=Rudders(limit_deg=limit), initial=Initial(psi_deg=0.0),
                      settings=Settings(dt=1e-3, t_final=30.0, save_every=10))
        runs[aw] = simulate(sc)
    assert all(r.stable and r.metrics["saturated_fraction"] > 0.005 for r in runs.values())
    over = {aw: float(np.max(r.column("y_L"))) - step for aw, r in runs.items()}
    wound = {aw: float(np.max(np.abs(r.column("integral_error_y_L_T")))) for aw, r in runs.items()}
    assert 0 < over[True] < 0.5 * over[False]
    assert wound[True] < wound[False]
    assert abs(runs[True].column("error_y_L")[-1]) < 1e-9


def test_pid_rejects_unstable_gains():
    with pytest.raises(ValueError, match="unstable"):
        PID(kp=(1.0, 1.0), ki=(10.0, 10.0), kd=(1.0, 1.0))
    with pytest.raises(ConfigError, match="controller.*unstable"):
        load_scenario("baseline-pid", ["controller.ki=1000"])


def test_baselines_track_the_seed_reference():
    for name in ("baseline-lqr", "baseline-pid"):
        res = simulate(load_scenario(name))
        assert res.stable and res.metrics["tail_max_error_y_L"] < 1e-7, name


def test_reproduction_section_compares_five_laws_on_the_common_scenarios():
    from auvtrack.reproduce.pipeline import reproduce

    files = reproduce(None, only=("baselines",))
    rows = files["baselines.csv"].decode().strip().splitlines()
    assert len(rows) == 1 + 3 * 5 * 7 * 2  # references × laws × conditions × rudder limits
    md = files["report.md"].decode()
    section = md.split("Baselines beside the seed's laws", 1)[1]
    assert "not in the seed" in section
    for label in ("LQR (baseline)", "PID (baseline)", "computed torque (seed)"):
        assert label in section
    import csv
    table = list(csv.DictReader(rows))
    nominal = [r for r in table if r["controller"] == "lqr" and r["condition"] == "nominal"
               and r["rudder_limit_deg"] == ""]  # ideal rudders: no limit (an empty cell)
    assert len(nominal) == 3 and all(float(r["tail_rms_error_y_L"]) < 1e-9 for r in nominal)
