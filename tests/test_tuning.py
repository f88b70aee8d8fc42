"""auvtrack tune: the optimizer finds an optimum known in closed form, common random numbers,
resume, the outputs, and bad input (one line, exit 2, nothing written)."""
import csv
import json
import math
import tomllib

import numpy as np
import pytest
from scipy import integrate, optimize

pytest.importorskip("optuna")

from auvtrack.cli import main  # noqa: E402
from auvtrack.config.spec import from_data, load_spec  # noqa: E402
from auvtrack.engine.simulate import simulate  # noqa: E402
from auvtrack.schema import ConfigError  # noqa: E402
from auvtrack.tuning import (STATE_FILE, Gain, Objective, best_of,  # noqa: E402
                             candidate_spec, evaluate, parse_gain, parse_objective, tune)
from auvtrack.tuning._study import Candidate  # noqa: E402

# A spec with one known optimum. Computed torque on the exact model (the design model is
# the truth, no rudder limit, no noise, no disturbance) makes the sway error obey
# ë + 2λė + λ²e = 0 (seed §3.2, Eqs. 4-6), so e(t) = (e0 + (ė0 + λ e0) t) e^(-λt). With
# ė0 = -a e0 the integral of e² over [0, ∞) is e0² (5λ² - 4aλ + a²) / (4λ³), least at
# λ = 0.6 a (its derivative vanishes at 0.6 a and at a; the second is a maximum).
E0, A, OMEGA, TF = 0.2, 2.0, 0.5, 12.0
EDOT0 = -A * E0
PSI0_DEG = math.degrees(math.asin(EDOT0 + OMEGA))  # ẏ(0) = sin ψ0 (v0 = 0, u = 1), ẏ_d(0) = ω


def closed_form_text(runs=1, uncertain=""):
    return f"""
name = "closed-form"
runs = {runs}
seed = 0
[scenario]
name = "closed-form"
[scenario.controller]
kind = "computed_torque"
lambda = [1.0, 3.0]
[scenario.reference]
kind = "sines"
y = [{{ amplitude = 1.0, omega = {OMEGA} }}]
psi = [{{ amplitude_rad = 0.0, omega = 0.5 }}]
[scenario.initial]
y = {E0}
psi_deg = {PSI0_DEG!r}
[scenario.rudders]
limit_deg = inf
[scenario.settings]
dt = 0.001
t_final = {TF}
{uncertain}
"""


def closed_form_spec(**kw):
    return from_data(tomllib.loads(closed_form_text(**kw)), "closed-form")


def closed_form_rms(lam: float, t_final: float = TF) -> float:
    """RMS sway error over [0, t_final] of e(t) = (e0 + (ė0 + λ e0) t) e^(-λt)."""
    def e2(t):
        return ((E0 + (EDOT0 + lam * E0) * t) * math.exp(-lam * t)) ** 2
    return math.sqrt(integrate.quad(e2, 0.0, t_final, limit=200)[0] / t_final)


# a cheap spec with uncertainty: the same law and start, a drawn plant and start
UNCERTAIN = """
[failure]
tail_max_error_y_L = 0.05
[uncertain]
coefficients.hydrodynamic = { dist = "normal", rel_std = 0.3 }
u = { dist = "uniform", low = 0.7, high = 1.3 }
initial.y = { dist = "normal", mean = 0.2, std = 0.3 }
"""


def uncertain_spec(runs=8, t_final=3.0):
    text = closed_form_text(runs=runs, uncertain=UNCERTAIN).replace(
        f"t_final = {TF}", f"t_final = {t_final}")
    return from_data(tomllib.loads(text), "uncertain")


def test_the_closed_form_holds_for_the_simulated_metric():
    """The minimum of the closed form is at 0.6 a (derived above), and the engine's RMS error
    is the closed form's at three gains: the spec has the optimum the next test looks for."""
    found = optimize.minimize_scalar(closed_form_rms, bounds=(0.4, 2.0), method="bounded",
                                     options={"xatol": 1e-9})
    assert found.x == pytest.approx(0.6 * A, abs=1e-6)
    spec = closed_form_spec()
    for lam in (0.5, 1.2, 1.9):
        e = evaluate(spec, {"controller.lambda.0": lam})
        assert e.verdicts.tolist() == ["stable"]
        assert e.metrics["rms_error_y_L"][0] == pytest.approx(closed_form_rms(lam), rel=2e-3)


def test_the_optimizer_finds_the_known_optimum():
    spec = closed_form_spec()
    r = tune(spec, ["controller.lambda.0=0.4:2.0"], "rms_error_y_L", max_failure_rate=0.0,
             candidates=30, runs=1, verify_runs=0, progress=False)
    lam = r.best.gains["controller.lambda.0"]
    assert r.meets_bound and r.best.failures == 0 and len(r.history) == 30
    assert lam == pytest.approx(0.6 * A, abs=0.1)  # interior optimum 1.2, box 0.4 .. 2
    minimum = closed_form_rms(0.6 * A)
    assert minimum <= r.best.objective <= minimum * 1.01
    # better than the box's ends, where a search that only hugs a bound would sit
    assert r.best.objective < min(closed_form_rms(0.4), closed_form_rms(2.0)) * 0.99
    # a study is reproducible: the same arguments, the same candidates
    again = tune(spec, ["controller.lambda.0=0.4:2.0"], "rms_error_y_L", max_failure_rate=0.0,
                 candidates=12, runs=1, verify_runs=0, progress=False)
    assert [c.gains for c in again.history] == [c.gains for c in r.history[:12]]


def test_common_random_numbers():
    """Every candidate flies the same drawn runs: one candidate twice gives identical
    metrics; two candidates share their inputs run by run, and each run is the one the
    spec's own scenario for that run (built and simulated alone) flies."""
    spec = uncertain_spec()
    a1 = evaluate(spec, {"controller.lambda.0": 1.0})
    a2 = evaluate(spec, {"controller.lambda.0": 1.0})
    b = evaluate(spec, {"controller.lambda.0": 3.0})
    for name, col in a1.metrics.items():
        assert np.array_equal(col, a2.metrics[name], equal_nan=True), name
    assert a1.verdicts.tolist() == a2.verdicts.tolist()
    for key in spec.input_names:
        assert np.array_equal(a1.inputs[key], b.inputs[key])
        assert np.ptp(a1.inputs[key]) > 0  # really drawn
    assert not np.array_equal(a1.metrics["rms_error_y_L"], b.metrics["rms_error_y_L"])
    tuned = candidate_spec(spec, {"controller.lambda.0": 3.0})
    for run in (0, 5):
        alone = simulate(tuned.scenarios(np.array([run]))[0], run_id=run)
        assert alone.metrics["rms_error_y_L"] == pytest.approx(
            b.metrics["rms_error_y_L"][run], rel=1e-12)
    # the comparison of the two is the same whenever it is made
    obj = parse_objective("rms_error_y_L:mean")
    diff = a1.objective(obj) - b.objective(obj)
    assert diff == evaluate(spec, {"controller.lambda.0": 1.0}).objective(obj) - \
        evaluate(spec, {"controller.lambda.0": 3.0}).objective(obj)
    # fresh seeds draw other runs
    fresh = evaluate(spec, {"controller.lambda.0": 1.0}, seed=spec.seed + 1)
    assert not np.array_equal(fresh.inputs["u"], a1.inputs["u"])


def test_statistics_and_best_choice():
    v = np.array([3.0, 1.0, np.nan, 7.0, 5.0, 2.0, 4.0, 6.0, 8.0, 9.0, 10.0, 0.5])
    finite = v[np.isfinite(v)]
    assert Objective("m", "mean").of(v) == pytest.approx(finite.sum() / finite.size)
    assert Objective("m", "median").of(v) == 5.0  # 11 values: the 6th
    assert Objective("m", "p90").of(v) == pytest.approx(np.percentile(finite, 90))
    assert Objective("m", "cvar80").of(v) == pytest.approx((10.0 + 9.0 + 8.0) / 3)  # ⌈2.2⌉
    assert math.isnan(Objective("m", "max").of(np.array([np.nan])))
    h = [Candidate(0, {"k": 1.0}, 0.5, 3, 10), Candidate(1, {"k": 2.0}, 0.9, 0, 10),
         Candidate(2, {"k": 3.0}, 0.7, 1, 10), Candidate(3, {"k": 4.0}, math.nan, 1, 10)]
    assert best_of(h, 0.1) == (h[2], True)   # the lowest objective within the bound
    assert best_of(h, 0.0) == (h[1], True)
    assert best_of(h[:1] + h[3:], 0.05) == (h[3], False)  # none within: fewest failures


def _history(folder):
    return (folder / "history.csv").read_text()


def test_resume_gives_the_same_study(tmp_path):
    """A study stopped after 4 candidates (as Ctrl-C or a kill would: the journal holds
    what finished) and rerun with the same arguments ends as the uninterrupted one."""
    spec = uncertain_spec(runs=6, t_final=2.0)
    args = dict(gains=["controller.lambda.0=0.3:4:log", "controller.lambda.1=1:5"],
                objective="rms_error_y_L:cvar90", max_failure_rate=0.5, candidates=13,
                runs=6, verify_runs=4, progress=False)
    whole = tune(spec, out=tmp_path / "whole", **args)
    seen = []

    def stop_after_four(c):
        seen.append(c.number)
        if len(seen) == 4:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        tune(spec, out=tmp_path / "cut", on_candidate=stop_after_four, **args)
    journal = json.loads((tmp_path / "cut" / STATE_FILE).read_text())
    assert len(journal["candidates"]) == 4 and not (tmp_path / "cut" / "tuning.json").exists()
    resumed = tune(spec, out=tmp_path / "cut", **args)
    assert resumed.computed == 9 and whole.computed == 13
    assert _history(tmp_path / "cut") == _history(tmp_path / "whole")
    a = json.loads((tmp_path / "cut" / "tuning.json").read_text())
    b = json.loads((tmp_path / "whole" / "tuning.json").read_text())
    for r in (a, b):
        del r["provenance"]
    assert a == b
    assert tune(spec, out=tmp_path / "cut", **args).computed == 0  # finished: nothing to fly
    with pytest.raises(ConfigError, match="other arguments"):
        tune(spec, out=tmp_path / "cut", **{**args, "runs": 5})


@pytest.mark.slow
def test_more_candidates_extend_a_finished_study(tmp_path):
    spec = uncertain_spec(runs=6, t_final=2.0)
    args = dict(gains=["controller.lambda.0=0.3:4:log", "controller.lambda.1=1:5"],
                objective="rms_error_y_L:cvar90", max_failure_rate=0.5, runs=6,
                verify_runs=0, progress=False)
    short = tune(spec, out=tmp_path / "t", candidates=12, **args)
    longer = tune(spec, out=tmp_path / "t", candidates=15, **args)
    whole = tune(spec, candidates=15, **args)
    assert longer.computed == 3 and [c.gains for c in longer.history[:12]] == \
        [c.gains for c in short.history]
    assert [c.record() for c in longer.history] == [c.record() for c in whole.history]


def test_outputs(tmp_path):
    spec = uncertain_spec(runs=6, t_final=2.0)
    r = tune(spec, ["controller.lambda.0=0.3:4:log"], "rms_error_y_L:p90",
             max_failure_rate=0.4, candidates=6, runs=6, verify_runs=10, verify_seed=7,
             out=tmp_path / "t", progress=False)
    out = tmp_path / "t"
    tuned = load_spec(str(out / "tuned-spec.toml"))
    assert tuned.hash == r.tuned_spec.hash
    assert tuned.base.controller.lam[0] == r.best.gains["controller.lambda.0"]
    rows = list(csv.DictReader((out / "history.csv").open()))
    assert len(rows) == 6 and "rms_error_y_L_p90" in rows[0]
    assert all(v not in ("nan", "inf", "-inf") for row in rows for v in row.values())
    record = json.loads((out / "tuning.json").read_text())
    best = record["best"]
    k, n = best["failures"], best["runs"]
    z = 1.959963984540054  # Wilson score interval, written out
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    assert best["failure_rate_ci95"] == pytest.approx([centre - half, centre + half])
    v = record["verification"]
    assert v["seed"] == 7 and v["runs"] == 10 and v["tuned"]["gains"] == best["gains"]
    assert v["untuned"]["gains"] == {}
    # the fast candidate (the base changed in place) is the spec the file rebuilds
    for a, b in zip(tuned.base.kernel_inputs(), r.tuned_spec.base.kernel_inputs()):
        assert np.array_equal(np.asarray(a), np.asarray(b))
    assert (out / "tuning.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    scenario = tomllib.loads((out / "tuned-scenario.toml").read_text())
    assert scenario["controller"]["lambda"][0] == best["gains"]["controller.lambda.0"]
    # killed between the two renames of a swap: the folder is put back at the next start
    history = (out / "history.csv").read_text()
    aside = tmp_path / ".t.k1ll3d.old"
    aside.mkdir()
    out.rename(aside / "t")
    again = tune(spec, ["controller.lambda.0=0.3:4:log"], "rms_error_y_L:p90",
                 max_failure_rate=0.4, candidates=6, runs=6, verify_runs=10, verify_seed=7,
                 out=out, progress=False)
    assert again.computed == 0 and (out / "history.csv").read_text() == history
    assert not aside.exists()


BAD = [
    (["--gain", "controller.lambda.0"], "expected KEY=LOW:HIGH"),
    (["--gain", "controller.lambda.0=1:x"], "two numbers"),
    (["--gain", "controller.nope=1:2"], "unknown key 'nope'"),
    (["--gain", "controller.lambda.0=3:2"], "LOW must be below HIGH"),
    (["--gain", "controller.lambda.0=0:2:log"], "a log scale needs LOW > 0"),
    (["--gain", "initial.y=0:1"], "also set by [uncertain] initial.y"),
    (["--gain", "controller.lambda.0=1:2", "--objective", "nope"], "unknown metric 'nope'"),
    (["--gain", "controller.lambda.0=1:2", "--objective", "rms_error_y_L:p100"],
     "unknown statistic 'p100'"),
    (["--gain", "controller.lambda.0=1:2", "--max-failure-rate", "1.5"], "0 .. 1"),
]


@pytest.mark.parametrize("argv,message", BAD)
def test_bad_input_is_one_line(tmp_path, capsys, argv, message):
    spec = tmp_path / "spec.toml"
    spec.write_text(closed_form_text(runs=4, uncertain=UNCERTAIN))
    out = tmp_path / "out"
    assert main(["tune", str(spec), *argv, "--out", str(out), "--progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("auvtrack: error: ") and message in err[0]
    assert not out.exists()


def test_parse_gain():
    assert parse_gain(" controller.k.0 = 0.01:1e1:log") == Gain("controller.k.0", 0.01, 10.0,
                                                                "log")
    assert parse_gain("u=-0.5:1.5:linear") == Gain("u", -0.5, 1.5, "linear")


def test_command(tmp_path, capsys):
    spec = tmp_path / "spec.toml"
    spec.write_text(closed_form_text(runs=4, uncertain=UNCERTAIN).replace(
        f"t_final = {TF}", "t_final = 2.0"))
    argv = ["tune", str(spec), "--gain", "controller.lambda.0=0.5:3", "--candidates", "3",
            "--runs", "4", "--verify-runs", "5", "--max-failure-rate", "1", "--out",
            str(tmp_path / "t"), "--no-progress"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "best of 3 candidates (3 flown now)" in text and "on 5 fresh runs (seed 1)" in text
    (tmp_path / "t" / ".history.csv.x1y2.part").write_text("cut short")  # a killed write
    assert main(argv) == 0
    assert "(0 flown now)" in capsys.readouterr().out
    assert not (tmp_path / "t" / ".history.csv.x1y2.part").exists()
    # a folder of something else is refused, nothing written in it
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    assert main([*argv[:-2], "--out", str(other)]) == 2
    assert sorted(p.name for p in other.iterdir()) == ["notes.txt"]


@pytest.mark.slow
def test_the_tuned_spec_flies_the_verification_as_a_campaign(tmp_path):
    """auvtrack montecarlo of tuned-spec.toml on the verification's seed and runs fails the
    runs the verification counted (untuned: the spec itself)."""
    from auvtrack.campaign.run import run_campaign

    spec = uncertain_spec(runs=6, t_final=2.0)
    r = tune(spec, ["controller.lambda.0=0.3:4:log"], "rms_error_y_L:p90",
             max_failure_rate=0.4, candidates=4, runs=6, verify_runs=40, verify_seed=7,
             out=tmp_path / "t", progress=False)
    tuned = load_spec(str(tmp_path / "t" / "tuned-spec.toml"))
    for name, s in (("tuned", tuned), ("untuned", spec)):
        campaign = run_campaign(s.with_options(runs=40, seed=7), tmp_path / name,
                                progress=False)
        assert campaign.aggregate["failures"] == r.verification[name]["failures"]


@pytest.mark.slow
def test_sigint_stops_a_study_and_the_rerun_ends_as_an_uninterrupted_one(tmp_path):
    """Ctrl-C in the middle of a candidate stops the command within about a second (exit
    130, the journal whole, no partial file, the lock released); the same command then ends
    with the study that was never interrupted."""
    import signal
    import subprocess
    import sys
    import time

    from filelock import FileLock

    spec_file = tmp_path / "spec.toml"
    spec_file.write_text(closed_form_text(runs=30, uncertain=UNCERTAIN).replace(
        f"t_final = {TF}", "t_final = 40.0"))
    out = tmp_path / "cut"
    argv = ["tune", str(spec_file), "--gain", "controller.lambda.0=0.3:4:log", "--candidates",
            "12", "--runs", "30", "--verify-runs", "0", "--max-failure-rate", "0.5"]
    proc = subprocess.Popen([sys.executable, "-c", "from auvtrack.__main__ import run; run()",
                             *argv, "--out", str(out), "--no-progress"], stderr=subprocess.PIPE)
    journal = out / STATE_FILE

    def candidates():
        try:
            return len(json.loads(journal.read_text())["candidates"])
        except (OSError, ValueError, KeyError):
            return 0

    deadline = time.monotonic() + 300
    while candidates() < 3:
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.monotonic() < deadline
        time.sleep(0.01)
    time.sleep(0.1)  # in the middle of the next candidate
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=60)
    took = time.monotonic() - t0
    err = proc.stderr.read().decode()
    assert proc.returncode == 130 and took < 5.0, (took, err)
    assert f"Resume with: auvtrack tune {spec_file}" in err
    assert 3 <= candidates() < 12 and not (out / "tuning.json").exists()
    assert not [p for p in out.iterdir() if p.name.endswith(".part")]
    with FileLock(out / ".lock", timeout=0):
        pass  # released
    assert main([*argv, "--out", str(out), "--no-progress"]) == 0
    assert main([*argv, "--out", str(tmp_path / "whole"), "--no-progress"]) == 0
    assert _history(out) == _history(tmp_path / "whole")


def test_without_optuna_it_is_one_line(tmp_path, capsys, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "optuna", None)  # import optuna raises ImportError
    out = tmp_path / "out"
    assert main(["tune", "montecarlo-physical-computed-torque", "--gain",
                 "controller.lambda.0=1:2", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [("auvtrack: error: auvtrack tune needs Optuna: pip install "
                    "'auvtrack[tune]' (or pip install optuna)")] and not out.exists()
