"""``auvtrack feasibility``: trajectory demand, time_scale, transient, map, CLI.

Numbers come from independent code: the reproduction's §4.4 bisection and its closed
form of the computed-torque command at t = 0, and the compiled closed loop.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from auvtrack import cli
from auvtrack.feasibility import analyse, sine_map, slow_down, transient_demand
from auvtrack.reproduce.inverse import SteadyState
from auvtrack.reproduce.saturation import initial_rudders_deg
from auvtrack.config.scenarios import load_scenario
from auvtrack.model.vehicle import Coefficients

C = Coefficients()
TABLE2 = ["reference.y=[{amplitude = 2.0, omega = OMEGA}]",
          "reference.psi=[{amplitude_rad = 1.0, omega = OMEGA, phase_deg = 90.0}]"]


def table2_scenario(omega, *extra):
    return load_scenario("seed-ct", [s.replace("OMEGA", repr(omega)) for s in TABLE2]
                         + list(extra))


@pytest.fixture(scope="module")
def omega_sat():
    return SteadyState(samples=65536).saturation(C, 30.0, tol=1e-11).estimate


def test_time_scale_of_a_sine_scenario_is_omega_over_omega_sat(omega_sat):
    f = analyse(table2_scenario(2.2))
    s = f.summary()
    assert s["rudder_limit_deg"] == 30.0 and not s["trajectory_within_limit"]
    assert s["time_scale"] == pytest.approx(2.2 / omega_sat, rel=1e-6)
    assert "reference is the problem" in s["diagnosis"]


def test_trajectory_maximum_matches_the_reproduction_and_lies_on_the_samples():
    f = analyse(table2_scenario(1.0, "settings.t_final=20"))
    want = SteadyState(samples=65536).max_rudder_deg(1.0, C)
    assert f.trajectory.max_deg == pytest.approx(want, rel=1e-7)
    k = int(np.argmax(np.abs(f.bow_deg)))
    assert abs(f.trajectory.bow_t_T - f.t[k]) < 2 * (f.t[1] - f.t[0])


def test_transient_at_t0_is_the_closed_form_computed_torque_command():
    sc = table2_scenario(1.0)
    tr = transient_demand(sc, 5.0)
    ds0, db0 = initial_rudders_deg(5.0, 1.0)
    tab = tr.result.table()
    assert tab["delta_s_cmd_deg"][0] == pytest.approx(ds0, rel=1e-9)
    assert tab["delta_b_cmd_deg"][0] == pytest.approx(db0, rel=1e-9)
    assert tr.max_deg >= max(abs(ds0), abs(db0)) and tr.result.t[-1] == pytest.approx(5.0)


def test_transient_ignores_disturbances_and_uses_the_design_model():
    sc = load_scenario("seed-ct-dist20")
    a, b = transient_demand(sc, 12.0), transient_demand(load_scenario("seed-ct"), 12.0)
    assert a.max_deg == b.max_deg  # the step at t = 10-20 T is not applied


def test_start_problem_is_told_apart_from_reference_problem():
    with pytest.warns(UserWarning):
        s = analyse(load_scenario("seed-adaptive")).summary()
    assert s["trajectory_within_limit"] and not s["transient_within_limit"]
    assert "start is the problem" in s["diagnosis"] and s["time_scale"] == 1.0


def test_slowing_down_the_vehicle_does_not_change_the_demand():
    rows = slow_down(load_scenario("seed-ct"))
    assert [r["forward_speed_U"] for r in rows] == [1.0, 0.75, 0.5, 0.25]
    for r in rows[1:]:
        assert r["trajectory_max_rudder_deg"] == pytest.approx(
            rows[0]["trajectory_max_rudder_deg"], rel=1e-9)


def test_sine_map_boundary_at_a2_is_omega_sat_and_the_valley_is_feasible_at_1deg(omega_sat):
    m = sine_map(C)
    (w,) = m.boundary(2.0, 30.0)
    assert w == pytest.approx(omega_sat, rel=2e-3)
    row = m.max_rudder_deg[int(np.argmin(np.abs(m.amplitudes_L - 2.0)))]
    assert 0.85 < row.min() < 0.95 and 0.4 < m.omegas[int(np.argmin(row))] < 0.5
    assert 8.0 < row[0] < 10.0  # ω → 0: the crab at the 1-rad heading


def test_cli_json_and_files(tmp_path, capsys):
    out = tmp_path / "f"
    assert cli.main(["feasibility", "--scenario", "seed-ct", "--json", "--out", str(out)]) == 0
    s = json.loads(capsys.readouterr().out)
    for key in ("trajectory_max_rudder_deg", "time_scale", "transient_max_rudder_deg",
                "trajectory_max_bow_t_T", "rudder_limit_deg", "slow_down_helps"):
        assert key in s
    assert s["slow_down_helps"] is False
    assert sorted(p.name for p in out.iterdir()) == ["demand.csv", "demand.png",
                                                     "feasibility.json", "map.csv", "map.png"]
    assert json.loads((out / "feasibility.json").read_text()) == s
    assert (out / "map.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("argv,msg", [
    (["--limit", "-3"], "--limit"), (["--limit", "nan"], "--limit"),
    (["--window", "0"], "--window"), (["--set", "reference.shaping=x"], "shaping")])
def test_cli_bad_input_is_one_line_and_writes_nothing(tmp_path, capsys, argv, msg):
    out = tmp_path / "f"
    rc = cli.main(["feasibility", "--scenario", "seed-ct", "--out", str(out), *argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and msg in err[0] and not out.exists()


def test_cli_out_replaces_its_own_results_and_refuses_a_folder_of_other_files(tmp_path, capsys):
    out = tmp_path / "f"
    assert cli.main(["feasibility", "--scenario", "seed-ct", "--out", str(out)]) == 0
    assert cli.main(["feasibility", "--scenario", "seed-ct", "--limit", "20", "--json",
                     "--out", str(out)]) == 0  # its own previous results: replaced whole
    assert json.loads((out / "feasibility.json").read_text())["rudder_limit_deg"] == 20
    (out / "notes.txt").write_text("mine")
    capsys.readouterr()
    rc = cli.main(["feasibility", "--scenario", "seed-ct", "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "notes.txt" in err[0]
    assert json.loads((out / "feasibility.json").read_text())["rudder_limit_deg"] == 20
    assert (out / "notes.txt").read_text() == "mine"


def test_shaped_scenario_is_feasible_in_the_cli_numbers():
    s = analyse(load_scenario("seed-ct", ["reference.shaping=both", "rudders.limit_deg=30"]))
    assert s.summary()["trajectory_within_limit"] and s.summary()["transient_within_limit"]
    assert math.isclose(s.summary()["time_scale"], 1.0)


# --- the "Beyond §4.4" study ------------------------------------------------------------

def test_study_rms_against_the_original_matches_the_run_metrics_when_unshaped():
    from auvtrack.feasibility.study import BeyondOptions, quiet_load, run_mode
    from auvtrack.engine.simulate import simulate

    sc = quiet_load("seed-sliding")
    row = run_mode(sc, "unlimited", BeyondOptions(save_every=1))
    res = simulate(sc)
    assert row.verdict == "stable" and row.within_limit
    # saved samples (every step) against the kernel's accumulator over the same steps
    assert row.rms_y_L == pytest.approx(res.metrics["rms_error_y_L"], rel=1e-3)


def test_study_shaping_with_both_makes_the_seed_ct_run_stable_within_30deg():
    from auvtrack.feasibility.study import BeyondOptions, quiet_load, run_mode

    sc = quiet_load("seed-ct")
    opts = BeyondOptions()
    none, both = run_mode(sc, "none", opts), run_mode(sc, "both", opts)
    assert not none.ok and both.ok and both.max_cmd_deg <= 27.0 + 1e-6
    assert both.time_scale > 1 and both.join_T > 0 and both.shaping_feasible


def test_study_fractions_and_target_misses_count_what_they_say():
    from auvtrack.feasibility.study import ShapingRun, fractions, target_misses, target_set

    def r(name, mode, verdict, within=True, s=1.0):
        return ShapingRun(name, "x", mode, verdict, within, None, None, 40.0, s, None, True, "")

    rows = [r("a", "unlimited", "stable"), r("a", "none", "singular", False),
            r("a", "time_scale", "stable"), r("a", "join", "stable"), r("a", "both", "stable"),
            r("b", "unlimited", "stable"), r("b", "none", "stable", False),
            r("b", "time_scale", "stable", False), r("b", "join", "stable", False),
            r("b", "both", "diverged", False),
            r("c", "unlimited", "stable"), r("c", "none", "stable"),
            r("c", "time_scale", "stable", s=None), r("c", "join", "stable"),
            r("c", "both", "singular")]
    f = fractions(rows)
    assert f["none"] == {"runs": 3, "stable": 2, "stable_within_limit": 1}
    assert f["both"]["stable_within_limit"] == 1
    assert target_set(rows) == ["a", "b"]            # c: no stretch is feasible
    (miss,) = target_misses(rows, 30.0)
    assert miss[0] == "b" and "diverged" in miss[1] and "40 deg" in miss[1]


@pytest.mark.slow
def test_beyond_report_section_renders_with_its_files():
    from auvtrack.feasibility.study import BeyondOptions
    from auvtrack.reproduce import beyond_report
    from auvtrack.engine.progress import QUIET

    sec = beyond_report.run(BeyondOptions(nmpc_shaped=False), QUIET)
    files = sec.all_files()
    for name in ("beyond_map.png", "beyond_map.csv", "beyond_shaping.csv",
                 "beyond_slow_down.csv", "beyond_nmpc.csv"):
        assert name in files
    assert "not the seed" in sec.title
