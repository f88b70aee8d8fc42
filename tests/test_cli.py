"""Command line: results written whole, bad input rejected with one line and exit status 2."""
import json

import pytest

from auvtrack.cli import main

GOOD = """
name = "t"
[controller]
kind = "computed_torque"
lambda = 4
[settings]
t_final = 2.0
"""


def run(argv, capsys):
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_run_writes_csv_json_png(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text(GOOD)
    code, out, _ = run(["run", "--scenario", str(f), "--out", str(tmp_path / "o"), "--json"], capsys)
    assert code == 0
    metrics = json.loads(out)
    assert metrics["verdict"] == "stable" and metrics["t_end_T"] == 2.0
    header = (tmp_path / "o" / "timeseries.csv").read_text().splitlines()[0].split(",")
    for col in ("t_T", "x_L", "y_L", "psi_deg", "v_U", "r_deg_per_T", "y_d_L", "psi_d_deg",
                "delta_s_deg", "delta_b_deg", "delta_s_cmd_deg", "delta_b_cmd_deg"):
        assert col in header
    rows = (tmp_path / "o" / "timeseries.csv").read_text().splitlines()
    assert len(rows) == 1 + 2000 // 10 + 1
    assert (tmp_path / "o" / "figure.png").read_bytes()[:4] == b"\x89PNG"
    assert json.loads((tmp_path / "o" / "metrics.json").read_text())["verdict"] == "stable"
    assert not [p for p in (tmp_path / "o").iterdir() if p.name.startswith(".")]


def test_scenarios_lists_the_seed_studies(capsys):
    code, out, _ = run(["scenarios"], capsys)
    assert code == 0
    names = [line.split()[0] for line in out.splitlines()]
    for n in ("seed-ct", "seed-ct-dist10", "seed-adaptive-dist20", "seed-sliding-var50"):
        assert n in names


def test_builtin_scenarios_all_load():
    from auvtrack.config.scenarios import builtin_names, load_scenario
    names = builtin_names()
    assert sum(n.startswith("seed-") for n in names) == 15
    assert {"baseline-lqr", "baseline-pid", "path-straight-los", "path-lawnmower-ilos",
            "path-straight-seed-ct"} <= set(names)
    for n in builtin_names():
        assert load_scenario(n).name == n


BAD = [
    ("unknown key", GOOD + "lamda = 3\n", [], "unknown key 'lamda'"),
    ("unknown table key", GOOD.replace("lambda = 4", "lamda = 4"), [], "controller: unknown key 'lamda'"),
    ("wrong type", GOOD.replace("lambda = 4", 'lambda = "big"'), [], "controller.lambda[0]: expected a number"),
    ("negative step", GOOD + "dt = -0.1\n", [], "settings: dt must be a positive number"),
    ("not whole steps", GOOD.replace("t_final = 2.0", "t_final = 2.0005"), [], "not a whole number of steps"),
    ("bad kind", GOOD.replace("computed_torque", "no_such_law"), [], "controller.kind must be one of"),
    ("bad toml", GOOD + "[[[", [], "invalid TOML"),
    ("singular heading", GOOD + "[initial]\npsi_deg = 90\n", [], "cos(psi) = 0 singularity"),
    ("bad literal", GOOD + "[[disturbances]]\nchannel = 'port'\n", [], "'port' is not allowed"),
    ("bad set", GOOD, ["--set", "controller"], "expected KEY=VALUE"),
    ("set unknown", GOOD, ["--set", "settings.dtt=1"], "settings: unknown key 'dtt'"),
    ("negative gain", GOOD, ["--set", "controller.lambda=-1"], "lambda must be a positive number"),
    ("unknown parameter", GOOD + "[[variations]]\nparameter = 'Y_x'\n", [], "unknown parameter 'Y_x'"),
    ("set into a value", GOOD, ["--set", "controller.lambda.0.x=1"], "is a value, not a table"),
    ("infinite", GOOD, ["--set", "initial.y=inf"], "expected a finite number, got inf"),
    ("nan", GOOD, ["--set", "settings.dt=nan"], "expected a finite number"),
    ("too many steps", GOOD, ["--set", "settings.t_final=1e9"], "at most 1e+10"),
    ("too many samples", GOOD, ["--set", "settings.t_final=1e6", "--set", "settings.save_every=1"],
     "raise save_every"),
    # huge but finite numbers never reach an integer conversion
    ("huge t_final", GOOD, ["--set", "settings.t_final=1e308"], "t_final: 1e+308 is out of range"),
    ("huge t_final in a file", GOOD.replace("2.0", "1e308"), [], "t_final: 1e+308 is out of range"),
    ("huge save_every", GOOD, ["--set", "settings.save_every=100000000000000000000"],
     "save_every: 100000000000000000000 is out of range"),
    ("tiny dt", GOOD.replace("t_final = 2.0", "t_final = 1000.0\ndt = 1e-308"), [],
     "t_final/dt = inf steps; at most 1e+10"),
    ("huge heading", GOOD, ["--set", "initial.psi_deg=1e300"], "psi_deg: 1e+300 is out of range"),
    ("huge y", GOOD, ["--set", "initial.y=1e308"], "initial.y: 1e+308 is out of range"),
    # a kind that is no string
    ("list kind", GOOD, ["--set", "controller.kind=[]"], "controller.kind must be one of"),
    ("table kind", GOOD, ["--set", "reference.kind={a=1}"], "reference.kind must be one of"),
    ("table kind in a file", GOOD.replace('"computed_torque"', "{a = 1}"), [],
     "controller.kind must be one of"),
    ("no disturbance to set", GOOD, ["--set", "disturbances.0.fraction=0.1"],
     "disturbances has no entry 0 (the scenario has no disturbances; add a [[disturbances]]"),
    ("bad key name", GOOD, ["--set", "settings.t final=1"], "'t final' is not a key name"),
    # a value or key holding a line break or a control character (which str.splitlines
    # also breaks at) is shown escaped: the error stays one line
    ("newline in a value", GOOD, ["--set", "controller.kind=a\nb"], "got 'a\\nb'"),
    ("record separator", GOOD, ["--set", "variations.0.omega=\x1e"], "omega=\\x1e: variations"),
    ("line separator in a key", GOOD, ["--set", "settings.a\u2028b=1"], "a\\u2028b"),
]


@pytest.mark.parametrize("label,text,extra,message", BAD, ids=[b[0] for b in BAD])
def test_bad_input_one_line_exit_2_nothing_written(tmp_path, capsys, label, text, extra, message):
    f = tmp_path / "s.toml"
    f.write_text(text)
    out_dir = tmp_path / "o"
    code, out, err = run(["run", "--scenario", str(f), "--out", str(out_dir), *extra], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("auvtrack: error: ")
    assert message in lines[0]
    assert not out_dir.exists()


def test_bad_files_and_output_paths(tmp_path, capsys):
    f = tmp_path / "latin1.toml"
    f.write_bytes("name = 'caf\xe9'\n".encode("latin-1"))
    code, _, err = run(["run", "--scenario", str(f)], capsys)
    assert code == 2 and "not UTF-8" in err and len(err.strip().splitlines()) == 1
    plain = tmp_path / "plain"
    plain.write_text("x")
    code, _, err = run(["run", "--scenario", "seed-ct", "--out", str(plain / "o")], capsys)
    assert code == 2 and f"{plain} is not a directory" in err
    code, _, err = run(["run", "--scenario", "seed-ct", "--out", str(plain)], capsys)
    assert code == 2 and "exists and is not a directory" in err


def test_run_failing_at_the_first_step_reports_its_sample(capsys):
    code, out, _ = run(["run", "--scenario", "seed-ct", "--set", "settings.max_rudder_deg=1",
                        "--json"], capsys)
    m = json.loads(out)
    assert code == 0 and m["verdict"] == "rudder-runaway" and m["t_end_T"] == 0.0
    assert m["samples"] == 1 and m["max_abs_rudder_cmd_deg"] > 1.0
    assert m["tail_rms_error_y_L"] is None  # no sample in the tail window


def test_unknown_scenario_and_missing_file(tmp_path, capsys):
    code, _, err = run(["run", "--scenario", "seed-nope"], capsys)
    assert code == 2 and "unknown scenario 'seed-nope'" in err
    code, _, err = run(["run", "--scenario", str(tmp_path / "none.toml")], capsys)
    assert code == 2 and "no such scenario file" in err
    (tmp_path / "d.toml").mkdir()
    for d in (tmp_path, tmp_path / "d.toml"):
        code, _, err = run(["run", "--scenario", str(d)], capsys)
        assert code == 2 and err == f"auvtrack: error: {d}: is a directory, not a scenario file\n"


def test_out_that_cannot_be_created_is_refused_before_the_run(tmp_path, capsys, monkeypatch):
    """/proc passes every permission check as root but takes no new folder. The 200 T run
    is not simulated first (how long the refusal takes: bench/bench_refusals.py)."""
    from auvtrack.engine import simulate as engine_simulate
    simulated = []

    def no_simulation(*args, **kwargs):
        simulated.append(args)
        raise RuntimeError("simulated before the refusal")

    monkeypatch.setattr(engine_simulate, "simulate", no_simulation)
    code, out, err = run(["run", "--scenario", "seed-ct", "--set", "settings.t_final=200",
                          "--out", "/proc/auvtrack-out"], capsys)
    assert simulated == []
    assert code == 2 and not out
    assert err.startswith("auvtrack: error: --out /proc/auvtrack-out: cannot write there")
    assert len(err.splitlines()) == 1
    monkeypatch.undo()
    # a folder that the probe created is removed again when the command then fails
    code, _, err = run(["montecarlo", str(tmp_path / "none.toml"), "--out", str(tmp_path / "m")],
                       capsys)
    assert code == 2 and not (tmp_path / "m").exists()


LONG_NAME = "n" * 300  # beyond any file system's 255 bytes
STAGED_NAME = "s" * 248  # fits, but not with the ".NAME.XXXXXXXX.part" it is written under


@pytest.mark.parametrize("argv", [
    ["run", "--scenario", "seed-ct", "--out", "{tmp}/" + LONG_NAME],
    ["run", "--scenario", "seed-ct", "--out", "{tmp}/" + STAGED_NAME],
    ["run", "--scenario", "seed-ct", "--animate", "{tmp}/a/" + STAGED_NAME + ".gif"],
    ["run", "--scenario", "{tmp}/" + LONG_NAME + ".toml"],
    ["run", "--scenario", "seed-ct", "--set", "vehicle={tmp}/" + LONG_NAME + ".toml"],
    ["montecarlo", "{tmp}/" + LONG_NAME + ".toml"],
    ["montecarlo", "montecarlo-computed-torque", "--runs", "2", "--out", "{tmp}/" + LONG_NAME],
    ["sweep", "--scenario", "seed-ct", "--x", "controller.lambda=1:2:2",
     "--out", "{tmp}/x/" + LONG_NAME],
    ["reproduce", "--only", "table1", "--out", "{tmp}/" + LONG_NAME],
], ids=["run-out", "run-out-staged", "animate", "scenario", "vehicle", "spec",
        "montecarlo-out", "sweep-out", "reproduce-out"])
def test_a_path_the_file_system_refuses_is_one_line_before_any_work(tmp_path, capsys, argv):
    """A name too long for the file system, for an input or an output, or too long only
    with the temporary name results are written under: one line naming the path, exit 2,
    before the run, and no folder left behind."""
    code, out, err = run([a.replace("{tmp}", str(tmp_path)) for a in argv], capsys)
    assert (code, out) == (2, "")
    assert len(err.splitlines()) == 1 and err.startswith("auvtrack: error: ")
    assert err.rstrip().endswith("File name too long")
    assert list(tmp_path.iterdir()) == []


def _files(folder):
    return {p.name: p.read_bytes() for p in folder.iterdir()}


def test_out_with_other_files_is_refused_and_previous_results_replaced_whole(tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    code, _, err = run(["run", "--scenario", "seed-ct", "--set", "settings.t_final=1",
                        "--out", str(out)], capsys)
    assert code == 2 and "not empty and holds 'notes.txt'" in err
    assert _files(out) == {"notes.txt": b"mine"}
    (out / "notes.txt").unlink()
    code, stdout, _ = run(["run", "--scenario", "seed-ct", "--set", "settings.t_final=1",
                           "--out", str(out)], capsys)
    assert code == 0 and f"wrote {out}: timeseries.csv, metrics.json, figure.png" in stdout
    first = _files(out)
    (out / "figure.png").unlink()  # a previous, incomplete set: still replaced whole
    code, stdout, _ = run(["run", "--scenario", "seed-ct", "--set", "settings.t_final=2",
                           "--out", str(out)], capsys)
    assert code == 0 and f"replaced the previous results in {out}" in stdout
    second = _files(out)
    assert set(second) == set(first) and second["timeseries.csv"] != first["timeseries.csv"]
    assert json.loads(second["metrics.json"])["t_end_T"] == 2.0
    assert [p.name for p in tmp_path.iterdir()] == ["o"]  # no staging folder left


def _strict_json(text):
    def refuse(name):
        raise AssertionError(f"non-finite {name} in JSON")
    return json.loads(text, parse_constant=refuse)


def test_a_diverging_run_writes_finite_numbers_or_null(tmp_path, capsys):
    out = tmp_path / "o"
    code, stdout, _ = run(["run", "--scenario", "seed-sliding-dist20", "--set", "initial.y=1e11",
                           "--out", str(out), "--json"], capsys)
    assert code == 0
    for m in (_strict_json(stdout), _strict_json((out / "metrics.json").read_text())):
        assert m["verdict"] == "diverged" and m["t_end_T"] == 0.0
        assert m["rms_error_y_L"] == pytest.approx(1e11) and m["tail_rms_error_y_L"] is None
    import math
    rows = (out / "timeseries.csv").read_text().splitlines()
    for row in rows[1:]:
        assert all(c == "" or math.isfinite(float(c)) for c in row.split(","))
    from auvtrack.config import files as io
    assert io.to_json({"a": float("inf"), "b": [float("nan")]}) == '{\n  "a": null,\n  "b": [\n    null\n  ]\n}\n'
    assert io.csv_text({"t": [0.0, 1.0, 2.0], "x": [1.0, float("inf"), float("nan")]}) == \
        "t,x\n0,1\n1,\n2,\n"


def test_each_warning_once_and_only_the_error_line_on_an_error(tmp_path, capsys):
    code, _, err = run(["run", "--scenario", "seed-adaptive", "--set", "settings.t_final=0.2",
                        "--json"], capsys)
    lines = err.splitlines()
    warn = [ln for ln in lines if ln.startswith("auvtrack: warning: ")]
    assert code == 0 and len(warn) == 2 and len(set(warn)) == 2  # one per channel, once each
    assert "channel 1" in warn[0] and "channel 2" in warn[1]
    plain = tmp_path / "plain"
    plain.write_text("x")
    code, _, err = run(["run", "--scenario", "seed-adaptive", "--out", str(plain)], capsys)
    assert code == 2 and err.splitlines() == [f"auvtrack: error: --out {plain}: exists and is "
                                              "not a directory"]
    spec = tmp_path / "s.toml"
    spec.write_text('scenario = "seed-adaptive-dist20"\nruns = 2\n[failure]\nnope = 1\n')
    code, _, err = run(["montecarlo", str(spec), "--out", str(tmp_path / "m")], capsys)
    assert code == 2 and len(err.splitlines()) == 1 and "unknown metric 'nope'" in err


def test_metrics_json_records_provenance(tmp_path, capsys):
    from auvtrack import __version__
    from auvtrack.config.provenance import content_hash
    from auvtrack.config.scenarios import canonical_text, load_scenario
    records = []
    for lam in (4, 5):
        code, out, _ = run(["run", "--scenario", "seed-ct", "--set", "settings.t_final=0.5",
                            "--set", f"controller.lambda={lam}", "--json"], capsys)
        records.append(json.loads(out)["provenance"])
    p = records[0]
    assert p["auvtrack_version"] == __version__ and p["noise_stream_version"] >= 1
    sc = load_scenario("seed-ct", ["settings.t_final=0.5", "controller.lambda=4"])
    assert p["input_sha256"] == content_hash(canonical_text(sc))
    assert records[1]["input_sha256"] != p["input_sha256"]
    # the same scenario written another way has the same hash
    sc2 = load_scenario("seed-ct", ["settings.t_final=0.5", "controller.lambda=[4, 4.0]"])
    assert content_hash(canonical_text(sc2)) == p["input_sha256"]


def test_sweep_axis_with_huge_values_is_one_line(tmp_path, capsys):
    code, _, err = run(["sweep", "--scenario", "seed-ct", "--x", "settings.t_final=1:1e308:2",
                        "--out", str(tmp_path / "s")], capsys)
    assert code == 2 and len(err.splitlines()) == 1 and "out of range" in err
    assert not (tmp_path / "s").exists()


def test_set_overrides_apply(capsys):
    code, out, _ = run(["run", "--scenario", "seed-ct", "--set", "settings.t_final=1",
                        "--set", "rudders.limit_deg=40", "--json"], capsys)
    assert code == 0
    m = json.loads(out)
    assert m["verdict"] == "stable" and m["samples"] == 1001
    assert m["delta_b_max_deg"] == 40.0 and m["delta_b_cmd_max_deg"] > 40.0
    assert m["saturated_fraction"] > 0
    assert m["saturated_fraction"] > 0


@pytest.mark.parametrize("table", ["{ dist = [], low = 0.8, high = 1.2 }", "{ dist = {a = 1} }"])
def test_a_distribution_kind_that_is_no_string_is_one_line(tmp_path, capsys, table):
    spec = tmp_path / "s.toml"
    spec.write_text(f'scenario = "seed-ct-dist10"\nruns = 2\n[uncertain]\nu = {table}\n')
    code, _, err = run(["montecarlo", str(spec), "--out", str(tmp_path / "m")], capsys)
    assert code == 2 and len(err.splitlines()) == 1 and "dist must be one of" in err
    assert not (tmp_path / "m").exists()


def test_run_progress_off_a_terminal_is_a_line_per_interval(monkeypatch, capsys):
    from auvtrack.cli import common as cli
    from auvtrack.engine.progress import LOG_INTERVAL_S
    clock = [0.0]
    monkeypatch.setattr(cli.time, "monotonic", lambda: clock[0])
    with cli.run_progress(after_s=3.0) as progress:
        for step in range(0, 101):  # one piece a second for 100 s
            progress(step, 100)
            clock[0] += 1.0
    lines = capsys.readouterr().err.splitlines()
    assert "\r" not in "".join(lines)
    assert lines == [f"auvtrack: simulating, {p} % of the steps"
                     for p in range(3, 101, int(LOG_INTERVAL_S))]
