"""Reproduction of the seed's §4 (issue 3): Table 1, Table 2, §4.4, Figs. 2-4, comparison.

Numbers asserted here come from mathematics or independent methods: the seed's own
Table 2 (within 1 %), the inverse dynamics against the closed loop started on the
trajectory and against Eqs. (19)-(20) solved directly, bisection invariants, and the
verdicts of the seed's Table 1.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path
import math
import re
import warnings

import numpy as np
import pytest

from auvtrack import cli
from auvtrack.reproduce import comparison, table1_report, runs, table1, table2
from auvtrack.reproduce.bisection import bisect_level, dyadic_depth, halvings_for
from auvtrack.engine.progress import QUIET
from auvtrack.reproduce.inverse import (SteadyState, on_trajectory_initial, table2_reference,
                                        trajectory_motion, trajectory_rudders_deg)
from auvtrack.reproduce.report import (Figure, Paragraph, Section, Table, render_html,
                                       render_markdown)
from auvtrack.reproduce.saturation import initial_rudders_deg, on_trajectory_check
from auvtrack.reproduce.seed import SEED_TABLE2, table1_reference
from auvtrack.control.laws import SPRWarning
from auvtrack.config.scenarios import load_scenario
from auvtrack.engine.simulate import simulate
from auvtrack.model.vehicle import Coefficients

C = Coefficients()


# --- bisection --------------------------------------------------------------------------

def test_bisection_keeps_the_crossing_and_stops_at_tol():
    b = bisect_level(lambda w: w * w, 0.0, 2.0, 2.0, 1e-9)
    assert b.status == "ok" and b.width <= 1e-9
    assert b.lo * b.lo < 2.0 <= b.hi * b.hi
    assert b.lo <= math.sqrt(2) <= b.hi
    assert b.iterations == halvings_for(0.0, 2.0, 1e-9) == 31


def test_bisection_reports_when_nothing_is_bracketed():
    assert bisect_level(lambda w: 5.0 + w, 0.0, 2.0, 1.0, 1e-3).status == "above_at_lo"
    assert bisect_level(lambda w: w, 0.0, 2.0, 3.0, 1e-3).status == "below_at_hi"
    assert bisect_level(lambda w: 5.0, 0.0, 2.0, 1.0, 1e-3).estimate is None


def test_dyadic_depth_recovers_bisection_points():
    assert dyadic_depth("1.267578", 0.0, 2.0) == (10, 649)      # 649/512
    assert dyadic_depth("0.84472656", 0.0, 2.0) == (11, 865)    # 865/1024
    assert dyadic_depth("1.5", 1.0, 2.0) == (1, 1)
    n, _ = dyadic_depth("1.181562", 0.0, 2.0)
    assert n > 16  # no short bisection on [0, 2] prints this value


# --- inverse dynamics (§4.4) ----------------------------------------------------------------

def _plant_accelerations(c: Coefficients, v, r, stern, bow):
    """Eqs. (19)-(20) solved for v̇, ṙ with numpy (drag neglected), per sample."""
    m = np.array([[c.m - c.Y_vdot, c.m * c.x_G - c.Y_rdot],
                  [c.m * c.x_G - c.N_vdot, c.I_z - c.N_rdot]])
    u = c.u
    rhs = np.vstack([c.Y_delta_s * stern * u * u + c.Y_delta_b * bow * u * u + c.Y_v * u * v
                     + (c.Y_r - c.m) * u * r,
                     c.N_delta_s * stern * u * u + c.N_delta_b * bow * u * u + c.N_v * u * v
                     + (c.N_r - c.m * c.x_G) * u * r])
    return np.linalg.solve(m, rhs)


@pytest.mark.parametrize("ref", [table2_reference(1.2), table1_reference(),
                                 table2_reference(0.7, "sin")])
def test_inverse_rudders_drive_eqs_19_20_along_the_trajectory(ref):
    t = np.linspace(0.0, 12.0, 997)
    ds, db = trajectory_rudders_deg(ref, C, t)
    m = trajectory_motion(ref, C, t)
    vdot, rdot = _plant_accelerations(C, m.v, m.r, ds, db)
    np.testing.assert_allclose(vdot, m.vdot, atol=1e-9)
    np.testing.assert_allclose(rdot, m.rdot, atol=1e-9)
    # and the kinematics (25): y stays on y_d
    ydot = C.u * np.sin(m.psi) + m.v * np.cos(m.psi)
    dt = 1e-6  # central difference of y_d
    y_plus, y_minus = trajectory_motion(ref, C, t + dt).y, trajectory_motion(ref, C, t - dt).y
    np.testing.assert_allclose(ydot, (y_plus - y_minus) / (2 * dt), atol=1e-7)


@pytest.mark.parametrize("lam", [1.0, 3.0])
def test_closed_loop_on_the_trajectory_commands_the_inverse_rudders(lam):
    chk = on_trajectory_check(lam, 1.2, 8.0, 0.002)
    assert chk.max_abs_diff_deg < 1e-6
    assert chk.max_rudder_deg > 10.0  # a real signal, not zeros


def test_on_trajectory_initial_state_has_no_error():
    ref = table2_reference(1.1)
    x0 = on_trajectory_initial(ref, C)
    m = trajectory_motion(ref, C, 0.0)
    assert x0.y == pytest.approx(0.0) and math.radians(x0.psi_deg) == pytest.approx(1.0)
    assert C.u * math.sin(1.0) + x0.v * math.cos(1.0) == pytest.approx(2 * 1.1)
    assert x0.v == pytest.approx(m.v[0])


def test_initial_rudders_give_the_servo_accelerations_at_t0():
    """Computed torque on the exact model: the first command, put through Eqs. (19)-(20)
    (numpy, above), gives ÿ = μ(0) and ψ̈ = ν(0) of the closed-form servo laws."""
    psi0, u = math.radians(30.0), C.u
    for lam, w in ((1.0, 0.9), (3.0, 1.3)):
        ds, db = initial_rudders_deg(lam, w)
        vdot, rdot = _plant_accelerations(C, np.zeros(1), np.zeros(1), np.array([ds]),
                                          np.array([db]))
        mu0 = -2 * lam * (u * math.sin(psi0) - 2 * w)        # ÿ_d(0) = 0, ỹ(0) = 0
        nu0 = -w * w - lam * lam * (psi0 - 1.0)               # ψ_d(0) = 1, r(0) = ψ̇_d(0) = 0
        assert vdot[0] * math.cos(psi0) == pytest.approx(mu0, rel=1e-9)  # ÿ at rest
        assert rdot[0] == pytest.approx(nu0, rel=1e-9)


def test_trajectory_only_saturation_and_the_radian_reading():
    steady = SteadyState()
    b = steady.saturation(C, 30.0)
    assert b.status == "ok" and b.width <= 1e-9
    # a closed loop that starts on the trajectory has no transient: same crossing
    opts = table2.Table2Options(tol=1e-5)
    on_traj = table2.saturation_bracket(2.0, dataclasses.replace(table2.SEED_SETUP,
                                                                 start="trajectory"), opts)
    assert on_traj.estimate == pytest.approx(b.estimate, abs=1e-4)
    # the least rudder any ω needs exceeds 30° expressed in radians: nothing avoids it
    _, least = steady.minimum(C)
    assert least > math.radians(30.0)
    assert steady.saturation(C, math.radians(30.0)).status == "above_at_lo"


# --- Table 2 ---------------------------------------------------------------------------------

def test_table2_lands_within_one_percent_of_the_seed():
    opts = table2.Table2Options(tol=1e-6)
    rows = table2.run_table2(opts)
    for r in rows:
        assert r.bracket.status == "ok"
        assert r.bracket.width <= opts.tol
        assert r.bracket.f_lo < 30.0 <= r.bracket.f_hi
        assert abs(r.rel_diff) < 0.01, (r.lam, r.bracket.estimate, SEED_TABLE2[r.lam])
        assert r.long_horizon_same
    # for λ ≥ 2 the largest command is the one at t = 0
    assert [r.t_peak_T == 0.0 for r in rows] == [False, True, True]


def test_table2_user_lambdas_and_radian_reading():
    opts = table2.Table2Options(lambdas=(4.0,), tol=1e-3, short_horizons_T=())
    (row,) = table2.run_table2(opts)
    assert row.seed is None and row.rel_diff is None
    assert row.bracket.width <= 1e-3
    rad = dataclasses.replace(table2.SEED_SETUP, unit="rad")
    assert table2.saturation_bracket(1.0, rad, opts).status == "above_at_lo"


# --- Table 1 ---------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def basis():
    return table1.undisturbed_max_deg(table1.Table1Options())


def test_table1_primary_reading_matches_the_seed_but_one(basis):
    opts = table1.Table1Options()
    cells = table1.run_table(opts.reading, basis, opts, opts.dt_T)
    assert len(cells) == 12
    mismatched = [(c.lam, c.fraction) for c in cells if not c.matches_seed]
    assert mismatched == [(6.0, 0.2)]
    # λ = 5 at 10 %: the upper δb bound is the undisturbed one, close to the seed's 60°
    c5 = next(c for c in cells if c.lam == 5 and c.fraction == 0.1)
    assert c5.delta_b_deg[1] == pytest.approx(basis[5.0], rel=1e-9)


def test_table1_verdicts_do_not_depend_on_the_step(basis):
    opts = table1.Table1Options()
    for reading in (opts.reading, table1.LEGACY_READING):
        fine = table1.run_table(reading, basis, opts, opts.dt_T / 2)
        table = table1.run_table(reading, basis, opts, opts.dt_T)
        assert [c.stable for c in fine] == [c.stable for c in table]


def test_reading_builds_the_disturbance_and_the_builtins_follow_it():
    r = table1.PRIMARY_READING
    d = r.disturbance(0.2, 63.19)
    assert (d.channel, d.fraction, d.max_input_deg, d.t_start, d.t_end) == \
        ("bow", -0.2, 63.19, 10.0, 20.0)
    assert table1.LEGACY_READING.disturbance(0.1, 99.0).max_input_deg == 30.0
    assert len(table1.sensitivity_grid()) == 60
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SPRWarning)
        for kind in ("ct", "adaptive", "sliding"):
            undisturbed = simulate(load_scenario(f"seed-{kind}")).metrics["max_abs_rudder_cmd_deg"]
            for pct in (10, 20):
                (dist,) = load_scenario(f"seed-{kind}-dist{pct}").disturbances
                expect = r.disturbance(pct / 100, undisturbed)
                assert dist.max_input_deg == pytest.approx(undisturbed, abs=0.01)
                assert dataclasses.replace(dist, max_input_deg=undisturbed) == expect


def test_table1_section_counts_follow_the_options():
    """λ = 7 has no seed verdict and there is no grid: the texts say so, with real counts."""
    opts = table1.Table1Options(lambdas=(4.0, 5.0, 7.0), fractions=(0.1,), grid=False)
    sec = table1_report.run(opts, QUIET)
    text = " ".join(b.text for b in sec.blocks if isinstance(b, Paragraph))
    assert "Under it **2 of 2** verdicts match the seed" in text
    assert "(3) it matches 2/2 of the seed's verdicts (the sensitivity grid was not run)" in text
    assert "The primary reading reproduces the whole table (no sensitivity grid was run)." in text
    assert "/12" not in text and "No reading of the grid" not in text
    assert set(sec.files) == {"table1.csv"}


def test_grid_texts_count_the_cells_of_the_options():
    def cells(pattern):
        return tuple(table1.Cell(float(lam), 0.1, "stable" if ch == "S" else "singular", 30.0,
                                 (-1.0, 1.0), (-1.0, 1.0)) for lam, ch in zip((3, 4, 9), pattern))

    opts = table1.Table1Options(lambdas=(3.0, 4.0, 9.0), fractions=(0.1,))
    grid = (table1.GridRow(opts.reading, cells("USS")),
            table1.GridRow(table1.LEGACY_READING, cells("SSS")))
    assert [(g.matches, g.compared) for g in grid] == [(2, 2), (1, 2)]
    head, conclusions, table = table1_report.grid_blocks(cells("USS"), grid, opts)
    assert {r[1:] for r in conclusions.rows} == {("not checked", "not checked")}  # needs λ 1-6
    assert "Best match: bow -, t 10-20, basis run (2/2)" in head.text
    assert "2 readings (1 channels × 1 timings × 2 signs × 2 bases" in head.text
    assert table.header[1] == "10 %: λ = 3, 4, 9" and table.rows[1][1:] == ("SSS", "1/2")
    assert table.caption.endswith("the seed's Table 1 is US?")
    theory = table1_report.theory_paragraph(cells("USS"), grid).text
    assert theory.startswith("Some reading of the grid reproduces the whole table.")


def test_conclusion_counts_on_a_made_up_grid():
    def cells(pattern10, pattern20):
        out = []
        for f, pat in ((0.1, pattern10), (0.2, pattern20)):
            for lam, ch in zip(range(1, 7), pat):
                rng = (-10.0, 10.0 + lam) if lam != 5 else (-1.0, 1.0)
                out.append(table1.Cell(float(lam), f, "stable" if ch == "S" else "singular",
                                       30.0, rng, rng))
        return tuple(out)

    grid = (table1.GridRow(table1.DisturbanceReading(basis="limit"), cells("UUUSSS", "UUUUUU")),
            table1.GridRow(table1.DisturbanceReading(basis="run"), cells("SSSSSS", "SSSSSS")))
    assert grid[0].matches == 12 and grid[1].matches == 3
    counts = table1.conclusion_counts(grid)
    assert [(a, b) for _, a, _, b, _ in counts] == [(1, 0), (1, 1), (1, 0), (1, 1)]


# --- comparison logic ----------------------------------------------------------------------

def _row(ref, label, kind, verdict="stable", tail=1e-3, reading=""):
    cond = comparison.Condition(label, reading, fraction=0.2 if reading else 0.0,
                                variation=0.5 if label.startswith("var") else 0.0)
    return comparison.Row(ref, cond, kind, math.inf, verdict, 0.1, 1.0, tail, tail, 40.0, 0.0)


def test_conclusion_checks_on_made_up_rows():
    ct_ref = "[2 sin t, cos 2t]"
    rows = [_row(ct_ref, "var 50 %", "computed_torque", tail=1e-2),
            _row(ct_ref, "var 50 %", "adaptive", tail=1e-3),
            _row(ct_ref, "var 50 %", "sliding", tail=1e-4),
            _row(ct_ref, "dist 20 % (p)", "computed_torque", "singular", reading="p"),
            _row(ct_ref, "dist 20 % (p)", "adaptive", reading="p"),
            _row(ct_ref, "dist 20 % (p)", "sliding", tail=0.05, reading="p")]
    assert comparison.ct_sensitive_to_variation(rows, math.inf).holds
    assert comparison.ct_fails_at_20(rows, "p", math.inf).holds
    assert comparison.adaptive_survives_20(rows, "p", math.inf).holds
    assert not comparison.sliding_robust(rows, "p", math.inf, 0.02).holds  # 0.05 L > Φ/λ
    rows[2] = _row(ct_ref, "var 50 %", "sliding", "singular")
    assert not comparison.ct_sensitive_to_variation(rows, math.inf).holds


# --- report and command line ----------------------------------------------------------------

def test_html_is_self_contained_and_markdown_has_everything():
    png = b"\x89PNG\r\n\x1a\n" + b"0" * 20
    sec = Section("k", "A section", (Paragraph("x < y & **bold** `code`"),
                                     Table(("a", "b|c"), (("1", "2"),), "cap"),
                                     Figure("f.png", png, "a figure", "f.csv")))
    html = render_html("T", (), [sec])
    assert "data:image/png;base64," in html and 'src="f.png"' not in html
    assert not re.search(r"(src|href)=\"(https?:)?//", html)
    assert "x &lt; y &amp; <b>bold</b> <code>code</code>" in html
    md = render_markdown("T", (), [sec])
    assert "## A section" in md and "b\\|c" in md and "![a figure](f.png)" in md
    assert sec.all_files() == {"f.png": png}


def _main(argv, capsys):
    code = cli.main(argv)
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("args, message", [
    (["--only", "table3"], "unknown part 'table3'"),
    (["--only", ","], "unknown part"),
    (["--lambdas", "1,x"], "--lambdas: expected comma-separated numbers"),
    (["--lambdas", "1,-2"], "--lambdas: every value must be a positive number"),
    (["--tol", "0"], "--tol: must be a positive number"),
    (["--tol", "nan"], "--tol: must be a positive number"),
    (["--horizon", "0.0013"], "--horizon: must be a positive multiple"),
])
def test_bad_input_is_one_line_exit_2_and_nothing_written(tmp_path, capsys, args, message):
    out = tmp_path / "out"
    code, stdout, err = _main(["reproduce", "--out", str(out), *args], capsys)
    assert code == 2 and message in err
    assert len(err.strip().splitlines()) == 1 and not stdout
    assert not out.exists()


@pytest.mark.parametrize("sub", ["", "sub"])
def test_out_that_is_or_is_under_a_file_is_refused_before_computing(tmp_path, capsys, sub):
    f = tmp_path / "file"
    f.write_text("keep")
    out = f / sub if sub else f
    code, stdout, err = _main(["reproduce", "--out", str(out), "--only", "table2"], capsys)
    assert code == 2 and not stdout and len(err.strip().splitlines()) == 1
    assert err.startswith(f"auvtrack: error: --out {out}: ") and "not a directory" in err
    assert "table2: started" not in err  # refused before the first run
    assert f.read_text() == "keep" and [p.name for p in tmp_path.iterdir()] == ["file"]


def test_max_rudder_of_the_saved_series_is_the_metric():
    sc = runs.with_settings(load_scenario("seed-ct"), t_final=3.0, save_every=1)
    res = simulate(sc)
    a = runs.max_rudder_cmd_deg(res)
    tab = res.table()
    assert a.shape == res.t.shape
    assert a.max() == res.metrics["max_abs_rudder_cmd_deg"]  # every step saved: the metric
    assert np.all(a >= np.abs(tab["delta_b_cmd_deg"])) and np.all(a >= np.abs(tab["delta_s_cmd_deg"]))


def test_reproduce_tables_writes_report_csv_and_progress(tmp_path, capsys):
    out = tmp_path / "rep"
    code, stdout, err = _main(["reproduce", "--out", str(out), "--only", "table2,saturation",
                               "--lambdas", "1,2,3,4", "--tol", "1e-5"], capsys)
    assert code == 0 and stdout.strip().endswith("report.html")
    assert "table2: done" in err and "saturation: done" in err  # progress on stderr
    names = {p.name for p in out.iterdir()}
    assert {"report.html", "report.md", "table2.csv", "table2_setups.csv",
            "saturation_curve.csv", "saturation_curve.png"} <= names
    assert not [n for n in names if n.startswith(".")]  # no temporary files left
    lines = (out / "table2.csv").read_text().splitlines()
    head = lines[0].split(",")
    assert {"lambda", "omega_sat", "omega_sat_seed", "rel_diff"} <= set(head)
    rows = [dict(zip(head, ln.split(","))) for ln in lines[1:]]
    assert [float(r["lambda"]) for r in rows] == [1, 2, 3, 4]
    for r in rows[:3]:
        assert abs(float(r["rel_diff"])) < 0.01
        assert float(r["bracket_width"]) <= 1e-5
    html = (out / "report.html").read_text()
    assert "data:image/png;base64," in html and "Assumptions where the seed is silent" in html
    md = (out / "report.md").read_text()
    assert "Table 2: bisection" in md and "ψ_d = cos ωt" in md


@pytest.mark.slow
def test_full_reproduction_writes_everything(tmp_path, capsys):
    out = tmp_path / "all"
    code, _, err = _main(["reproduce", "--out", str(out)], capsys)
    assert code == 0
    names = {p.name for p in out.iterdir()}
    assert {"report.html", "report.md", "table1.csv", "table1_sensitivity.csv", "table2.csv",
            "saturation_curve.csv", "saturation_curve.png", "comparison.csv",
            *(f"fig{n}.{e}" for n in (2, 3, 4) for e in ("png", "csv"))} <= names
    for part in ("table1", "table2", "saturation", "figures", "comparison"):
        assert f"{part}: done" in err
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == 5  # Figs. 2-4, saturation curve, beyond map
    assert "http://" not in html and "https://" not in html
    # the summary: Table 1 (verdicts, three δb ranges), Table 2 (three λ), §4.4, Figs. 2-4,
    # the four conclusions
    assert html.count('<td class="mark ') == 15
    assert html.index("<h2>Summary</h2>") < html.index('<nav id="contents">')
    assert html.count("Table 2: ω_sat [1/T]") == 3


@pytest.mark.slow
def test_table2_does_not_depend_on_the_step():
    coarse = table2.run_table2(table2.Table2Options(short_horizons_T=()))
    fine = table2.run_table2(table2.Table2Options(dt_T=0.001, short_horizons_T=()))
    for a, b in zip(coarse, fine):
        assert a.bracket.estimate == pytest.approx(b.bracket.estimate, abs=2e-5)


def test_report_opens_with_the_summary_then_contents_and_ends_with_files(tmp_path, capsys):
    from auvtrack.reproduce.report import Finding
    sec = Section("k", "A section", (Paragraph("text"),),
                  findings=(Finding("Table 9: ω", "1.0", "1.004 (+0.4 %)", "match"),
                            Finding("Fig. 9", "stable", "singular", "differs")))
    html = render_html("T", (Paragraph("intro"),), [sec], (Paragraph("the files"),))
    order = [html.index(s) for s in ("<h2>Summary</h2>", "<h2>Contents</h2>", "intro",
                                     '<h2 id="k">', '<h2 id="files">', "the files")]
    assert order == sorted(order)
    assert '<td class="mark match">✓ match</td>' in html
    assert '<td class="mark differs">✗ differs</td>' in html and 'href="#k"' in html
    md = render_markdown("T", (), [sec], ())
    assert "| Table 9: ω | 1.0 | 1.004 (+0.4 %) | ✓ match |" in md
    assert md.index("## Summary") < md.index("## Contents") < md.index("## A section")


def test_reproduce_into_a_folder_of_other_files_is_refused_and_a_previous_one_replaced(
        tmp_path, capsys):
    out = tmp_path / "rep"
    out.mkdir()
    (out / "mine.csv").write_text("keep")
    args = ["reproduce", "--out", str(out), "--only", "table2", "--tol", "1e-3", "--no-progress"]
    code, stdout, err = _main(args, capsys)
    assert code == 2 and not stdout and "not empty and holds 'mine.csv'" in err
    (out / "mine.csv").unlink()
    assert _main(args, capsys)[0] == 0
    (out / "old.png").write_bytes(b"x")  # a file of a previous reproduction (report beside it)
    code, _, err = _main(args[:-1], capsys)
    assert code == 0 and f"replaced the previous reproduction in {out}" in err
    assert sorted(p.name for p in out.iterdir()) == ["report.html", "report.md", "table2.csv",
                                                    "table2_setups.csv"]  # old.png is gone
    html = (out / "report.html").read_text()
    assert "input_sha256" in html and "noise_stream_version" in html  # provenance at the end
    assert html.index('id="files"') > html.index('id="table2"')
    assert [p.name for p in tmp_path.iterdir()] == ["rep"]


def test_ctrl_c_stops_the_reproduction_at_once_and_leaves_nothing(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time
    out = tmp_path / "rep"
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1] / "src"))
    proc = subprocess.Popen([sys.executable, "-m", "auvtrack", "reproduce", "--out", str(out),
                             "--only", "table1"], stderr=subprocess.PIPE, text=True, env=env)
    line = ""
    while "runs" not in line or "started" in line:  # wait until runs are under way
        line = proc.stderr.readline()
        assert line, "the reproduction ended before it could be interrupted"
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    rest = proc.stderr.read()
    proc.wait(timeout=30)
    took = time.monotonic() - t0
    # about a second (a stop deadline, not a speed figure); the bound leaves room for a
    # loaded 2-core machine
    assert proc.returncode == 130 and took < 5.0, took
    assert rest.strip().splitlines()[-1] == ("auvtrack: interrupted; no file was left "
                                             "half-written; run the same command again")
    assert "Traceback" not in rest
    assert not out.exists() and list(tmp_path.iterdir()) == []
