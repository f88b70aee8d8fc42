"""The constrained NMPC baseline: constraints on every planned input, solver status,
failed solves as verdicts, and its prediction model against the compiled plant."""
from __future__ import annotations

import dataclasses
import sys

import numpy as np
import pytest

pytest.importorskip("casadi")

from auvtrack.model.actuators import Rudders  # noqa: E402
from auvtrack.schema import ConfigError  # noqa: E402
from auvtrack.config.scenarios import load_nmpc_scenario  # noqa: E402
from auvtrack.control.nmpc import NMPC, SOLVED, NMPCController  # noqa: E402
from auvtrack.engine.nmpc_loop import run_nmpc  # noqa: E402

TOL = 1e-6


def short(t_final=0.5, **rudders):
    sc, cfg = load_nmpc_scenario("baseline-nmpc")
    sc = dataclasses.replace(sc, settings=dataclasses.replace(sc.settings, t_final=t_final))
    if rudders:
        sc = dataclasses.replace(sc, rudders=Rudders(**rudders))
    return sc, cfg


@pytest.mark.parametrize("rudders", [dict(limit_deg=30.0),
                                     dict(limit_deg=20.0, rate_limit_deg_per_T=60.0)])
def test_every_planned_input_satisfies_the_constraints(rudders):
    sc, cfg = short(**rudders)
    run = run_nmpc(sc, cfg, keep_plans=True)
    lim, rate = rudders["limit_deg"], rudders.get("rate_limit_deg_per_T", 0.0)
    assert len(run.plans) == 5 and all(p.success for p in run.plans)
    prev = np.zeros(2)
    active = False
    for p in run.plans:
        u = p.inputs_deg
        assert np.abs(u).max() <= lim + TOL
        active |= np.abs(u).max() > lim - 1e-3  # a constraint binds (the start needs > 30°)
        if rate:
            steps = np.abs(np.diff(np.vstack([prev, u]), axis=0)).max()
            assert steps <= rate * cfg.control_period + TOL
            active |= steps > rate * cfg.control_period - 1e-3
        prev = u[0]
    assert active


def test_solver_status_is_recorded_for_every_solve():
    sc, cfg = short(0.3)
    run = run_nmpc(sc, cfg)
    assert len(run.statuses) == 3 and set(run.statuses) <= set(SOLVED)
    t = run.timing()
    assert t["solves"] == 3 and 0 < t["solve_time_median_ms"] <= t["solve_time_p99_ms"]


def test_a_failed_solve_is_a_verdict_not_a_silent_hold():
    sc, cfg = short(1.0)
    run = run_nmpc(sc, dataclasses.replace(cfg, max_iter=1))
    m = run.result.metrics
    assert m["verdict"] == "solver-failed" and "Maximum_Iterations_Exceeded" in m["reason"]
    assert len(run.statuses) == 1 and m["t_end_T"] == 0.0  # stopped at the failed solve


def test_prediction_model_matches_the_compiled_plant():
    """One interval planned by CasADi's RK4 of Eqs. (21)-(25) against the compiled plant
    run with the same held command (no disturbance, exact model)."""
    from auvtrack.engine.simulate import Simulation

    sc, cfg = short(0.1)
    cfg = dataclasses.replace(cfg, substeps=20)
    ctrl = NMPCController(cfg, 30.0)
    x0 = np.array([0.0, np.radians(30.0), 0.0, 0.0])
    plan = ctrl.solve(0.0, x0, np.zeros(cfg.horizon_steps + 1),
                      np.zeros(cfg.horizon_steps + 1))
    sim = Simulation(sc)
    sim.advance(100, hold_command_deg=plan.inputs_deg[0])
    m = sim.measurement()
    got = [m["y_L"], np.radians(m["psi_deg"]), m["v_U"], np.radians(m["r_deg_per_T"])]
    np.testing.assert_allclose(plan.states[1], got, atol=1e-8)


def test_configuration_errors_are_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[controller]\nkind = "nmpc"\nhorizon = 5\n')
    with pytest.raises(ConfigError, match="unknown key 'horizon'"):
        load_nmpc_scenario(str(bad))
    bad.write_text('[controller]\nkind = "sliding"\n')
    with pytest.raises(ConfigError, match='kind must be "nmpc"'):
        load_nmpc_scenario(str(bad))
    with pytest.raises(ValueError, match="horizon_steps"):
        NMPC(horizon_steps=0)


def test_missing_casadi_is_one_line(monkeypatch):
    monkeypatch.setitem(sys.modules, "casadi", None)
    with pytest.raises(ConfigError, match=r"pip install 'auvtrack\[nmpc\]'"):
        NMPCController(NMPC(), 30.0)


@pytest.mark.slow
def test_baseline_nmpc_tracks_the_seed_reference_within_the_limit():
    sc, cfg = load_nmpc_scenario("baseline-nmpc")
    run = run_nmpc(sc, cfg)
    m = run.result.metrics
    assert m["verdict"] == "stable" and m["max_abs_rudder_cmd_deg"] <= 30.0 + TOL
    assert m["tail_rms_error_y_L"] < 0.05


def test_ctrl_c_during_a_solve_is_an_interrupt_not_a_failed_solve():
    import os
    import signal

    from auvtrack.control.nmpc import deferred_interrupt

    before = signal.getsignal(signal.SIGINT)
    with deferred_interrupt() as pending:
        os.kill(os.getpid(), signal.SIGINT)   # what CasADi would turn into a failed solve
        assert pending()
    assert signal.getsignal(signal.SIGINT) is before


def test_cli_runs_an_nmpc_scenario_file(tmp_path, capsys):
    import json

    from auvtrack import cli
    from auvtrack.config.scenarios import nmpc_builtin_path

    text = nmpc_builtin_path("baseline-nmpc").read_text().replace("t_final = 30", "t_final = 0.3")
    f = tmp_path / "short.toml"
    f.write_text(text)
    out = tmp_path / "out"
    assert cli.main(["nmpc", "--scenario", str(f), "--json", "--out", str(out)]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["controller"]["kind"] == "nmpc" and rec["solves"] == 3
    assert rec["solver_statuses"] == {"Solve_Succeeded": 3} and rec["verdict"] == "stable"
    assert sorted(p.name for p in out.iterdir()) == ["figure.png", "metrics.json",
                                                     "timeseries.csv"]
    assert cli.main(["nmpc", "--scenario", str(tmp_path / "none.toml")]) == 2


def test_nmpc_law_through_the_plain_python_path_gives_the_same_run():
    """``simulate_python`` with :class:`NMPCLaw` (preview from the reference view, previous
    input from the rudder positions) against ``run_nmpc``'s own loop: the same commands."""
    from auvtrack.control.nmpc import NMPCLaw, NMPCSolveFailed
    from auvtrack.engine.python_loop import simulate_python

    sc, cfg = short(0.5)
    law = NMPCLaw(cfg)
    res = simulate_python(sc, law, control_period=cfg.control_period)
    ref = run_nmpc(sc, cfg).result
    for col in ("delta_s_cmd_deg", "delta_b_cmd_deg", "y_L", "psi_deg"):
        np.testing.assert_allclose(res.column(col), ref.column(col), rtol=0, atol=1e-6)
    assert len(law.plans) == 5 and all(p.success for p in law.plans)
    with pytest.raises(NMPCSolveFailed, match="Maximum_Iterations_Exceeded"):
        simulate_python(sc, NMPCLaw(dataclasses.replace(cfg, max_iter=1)),
                        control_period=cfg.control_period)
