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
    from auvtrack.scenarios import builtin_names, load_scenario
    assert len(builtin_names()) == 15
    for n in builtin_names():
        assert load_scenario(n).name == n


BAD = [
    ("unknown key", GOOD + "lamda = 3\n", [], "unknown key 'lamda'"),
    ("unknown table key", GOOD.replace("lambda = 4", "lamda = 4"), [], "controller: unknown key 'lamda'"),
    ("wrong type", GOOD.replace("lambda = 4", 'lambda = "big"'), [], "controller.lambda[0]: expected a number"),
    ("negative step", GOOD + "dt = -0.1\n", [], "settings: dt must be a positive number"),
    ("not whole steps", GOOD.replace("t_final = 2.0", "t_final = 2.0005"), [], "not a whole number of steps"),
    ("bad kind", GOOD.replace("computed_torque", "pid"), [], "controller.kind must be one of"),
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


def test_set_overrides_apply(capsys):
    code, out, _ = run(["run", "--scenario", "seed-ct", "--set", "settings.t_final=1",
                        "--set", "rudders.limit_deg=40", "--json"], capsys)
    assert code == 0
    m = json.loads(out)
    assert m["verdict"] == "stable" and m["samples"] == 1001
    assert m["delta_b_max_deg"] == 40.0 and m["delta_b_cmd_max_deg"] > 40.0
    assert m["saturated_fraction"] > 0
    assert m["saturated_fraction"] > 0
