"""Plain-Python laws: sampled and held, the same loop as a compiled law's control period."""
import dataclasses
import math

import numpy as np
import pytest

from auvtrack.model.actuators import Rudders
from auvtrack.control.python_law import (DEFAULT_CONTROL_PERIOD, Actuators, LawError, Measurement,
                                         ReferenceView)
from auvtrack.engine.python_loop import simulate_python
from auvtrack.config.scenarios import load_scenario
from auvtrack.engine.simulate import Settings, simulate


class PythonComputedTorque:
    """Computed torque (seed §3.2, Eqs. 28-31) in plain Python, the design model read in reset."""

    def __init__(self, lam=(5.0, 5.0)):
        self.lam = lam
        self.calls = 0

    def reset(self, scenario):
        m = scenario.controller.design.model_matrices()
        self.a, self.b, self.u = m["a"], m["b"], scenario.controller.design.u
        self.calls = 0

    def __call__(self, t, meas, ref, act):
        self.calls += 1
        (l1, l2), u = self.lam, self.u
        psi, r = math.radians(meas.psi_deg), math.radians(meas.r_deg_per_T)
        v = meas.v_U
        mu = (ref.yddot_d_U_per_T - 2 * l1 * (meas.ydot_U - ref.ydot_d_U)
              - l1 * l1 * (meas.y_L - ref.y_d_L))
        nu = math.radians(ref.psiddot_d_deg_per_T2 - 2 * l2 * (meas.r_deg_per_T - ref.psidot_d_deg_per_T)
                          - l2 * l2 * (meas.psi_deg - ref.psi_d_deg))
        sway = (mu + v * r * math.sin(psi)) / math.cos(psi) - u * r - self.a[0] @ [u * v, u * r]
        yaw = nu - self.a[1] @ [u * v, u * r]
        return np.linalg.solve(self.b * u * u, [sway, yaw])


def _held(name="seed-ct", period=0.01, t_final=5.0, **rud):
    sc = load_scenario(name, [f"settings.t_final={t_final}"])
    sc = dataclasses.replace(sc, settings=dataclasses.replace(sc.settings, control_period=period))
    if rud:
        sc = dataclasses.replace(sc, rudders=Rudders(**rud))
    return sc


def test_python_law_equals_the_compiled_law_held_at_the_same_period():
    sc = _held()
    law = PythonComputedTorque()
    mine = simulate_python(sc, law)
    ref = simulate(sc)
    assert law.calls == 500  # t = 0, 0.01, ..., 4.99: one call per sample, state kept across
    # (the last sample, at t_final, records the held command: no interval follows it)
    for a, b in ((mine.states, ref.states), (mine.rudders[:-1], ref.rudders[:-1])):
        assert np.max(np.abs(a - b)) < 1e-10
    assert mine.metrics["rms_error_y_L"] == pytest.approx(ref.metrics["rms_error_y_L"], rel=1e-10)
    assert mine.scenario.controller.kind == "python"


def test_python_law_sees_rudder_positions_preview_and_time():
    seen = []

    def law(t, meas, ref, act):
        ahead = ref.at(t + np.array([0.0, 0.5]))
        seen.append((t, meas, ref, act, ahead))
        return (100.0, 100.0) if t < 0.2 else (0.0, 0.0)

    sc = _held("seed-ct", period=0.05, t_final=1.0, limit_deg=20.0, rate_limit_deg_per_T=60.0)
    res = simulate_python(sc, law)
    assert res.stable and len(seen) == 20 and seen[3][0] == pytest.approx(0.15)
    t, meas, ref, act, ahead = seen[3]
    assert isinstance(meas, Measurement) and isinstance(ref, ReferenceView)
    assert isinstance(act, Actuators) and act.limit_deg == 20.0
    want = sc.reference.evaluate([t, t + 0.5])
    np.testing.assert_allclose(ahead.y_d_L, want[:, 0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(ahead.psi_d_deg, np.degrees(want[:, 3]), rtol=0, atol=1e-13)
    assert ref.y_d_L == ahead.y_d_L[0] and ref.now.t_T == t
    # the servo slews at 60 °/T toward the saturated ±20°: at t = 0.15 it is at 9°
    assert act.delta_s_deg == pytest.approx(9.0, abs=1e-9)
    assert act.delta_b_deg == pytest.approx(9.0, abs=1e-9)
    k = int(np.argmin(np.abs(res.t - seen[-1][0])))  # the last call's sample, t = 0.95
    assert seen[-1][3].delta_s_deg == pytest.approx(res.column("delta_s_deg")[k], abs=1e-12)
    np.testing.assert_allclose(meas.y_L, np.interp(t, res.t, res.column("y_L")), atol=1e-6)


def test_python_law_bad_output_and_period():
    sc = _held(t_final=0.1)
    with pytest.raises(ValueError, match="must be finite"):
        simulate_python(sc, lambda t, m, r, a: (math.nan, 0.0))
    with pytest.raises(TypeError, match="must return"):
        simulate_python(sc, lambda t, m, r, a: None)
    with pytest.raises(LawError, match="must return"):
        simulate_python(sc, lambda t, m, r, a: (1.0, 2.0, 3.0))
    no_period = dataclasses.replace(sc, settings=Settings(dt=1e-3, t_final=0.1))
    with pytest.raises(ValueError, match="control period"):
        simulate_python(no_period, lambda t, m, r, a: (0.0, 0.0), control_period=-1.0)
    with pytest.raises(ValueError, match="whole number of steps"):
        simulate_python(no_period, lambda t, m, r, a: (0.0, 0.0), control_period=0.0015)
    calls = []
    res = simulate_python(no_period, lambda t, m, r, a: calls.append(t) or (0.0, 0.0))
    assert res.scenario.settings.control_period == DEFAULT_CONTROL_PERIOD == 0.05
    assert calls == pytest.approx([0.0, 0.05])  # sampled every 0.05 T by default


# --- auvtrack run --python-law ---------------------------------------------------------

LAW_FILE = """
import math
import numpy as np


class CT:
    \"\"\"Computed torque (seed §3.2) in plain Python; gains and design model read in reset.\"\"\"

    def reset(self, scenario):
        c = scenario.controller
        m = c.design.model_matrices()
        self.a, self.b, self.u, self.lam = m["a"], m["b"], c.design.u, c.lam

    def __call__(self, t, meas, ref, act):
        (l1, l2), u = self.lam, self.u
        psi, r, v = math.radians(meas.psi_deg), math.radians(meas.r_deg_per_T), meas.v_U
        mu = (ref.yddot_d_U_per_T - 2 * l1 * (meas.ydot_U - ref.ydot_d_U)
              - l1 * l1 * (meas.y_L - ref.y_d_L))
        nu = math.radians(ref.psiddot_d_deg_per_T2
                          - 2 * l2 * (meas.r_deg_per_T - ref.psidot_d_deg_per_T)
                          - l2 * l2 * (meas.psi_deg - ref.psi_d_deg))
        sway = (mu + v * r * math.sin(psi)) / math.cos(psi) - u * r - self.a[0] @ [u * v, u * r]
        yaw = nu - self.a[1] @ [u * v, u * r]
        return np.linalg.solve(self.b * u * u, [sway, yaw])


def make():
    return CT()


law = CT()


def three(t, m, r, a):
    return (1.0, 2.0, 3.0)


def late_nan(t, m, r, a):
    return (math.nan, 0.0) if t > 0.1 else (0.0, 0.0)


def boom(t, m, r, a):
    return 1 / 0


def two_args(t, m):
    return 0.0, 0.0


def slow(t, m, r, a):
    import pathlib, time
    pathlib.Path("started").touch()
    time.sleep(0.02)
    return 0.0, 0.0
"""


def _cli(tmp_path, *args, **popen):
    import os
    import subprocess
    import sys
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    cmd = [sys.executable, "-m", "auvtrack", "run", "--scenario", "seed-ct", *args]
    if popen:
        return subprocess.Popen(cmd, cwd=tmp_path, env=env, text=True, **popen)
    return subprocess.run(cmd, cwd=tmp_path, env=env, text=True, capture_output=True,
                          timeout=900)


ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


def test_cli_python_law_from_a_file_equals_the_compiled_law_held(tmp_path):
    """A plain-Python computed torque (a zero-argument factory in a file) run by ``auvtrack
    run --python-law`` gives the compiled law's run held at the default 0.05 T, to 1e-10;
    metrics.json and the figure say the scenario's controller was replaced."""
    import json
    (tmp_path / "my_py_law.py").write_text(LAW_FILE)
    done = _cli(tmp_path, "--set", "settings.t_final=3", "--python-law", "my_py_law.py:make",
                "--out", "out")
    assert done.returncode == 0, done.stderr
    assert "in place of the scenario's computed_torque law" in done.stdout
    rec = json.loads((tmp_path / "out" / "metrics.json").read_text())
    want = simulate(_held(period=0.05, t_final=3.0)).metrics
    assert rec["verdict"] == want["verdict"] == "stable"
    for name in ("rms_error_y_L", "rms_error_psi_deg", "max_abs_rudder_cmd_deg"):
        assert rec[name] == pytest.approx(want[name], rel=1e-10)
    c = rec["controller"]
    assert c["kind"] == "python" and c["source"] == "my_py_law.py:make"
    assert c["control_period_T"] == 0.05 and c["replaces_scenario_controller"] == "computed_torque"
    import hashlib
    assert c["source_sha256"] == hashlib.sha256((tmp_path / "my_py_law.py").read_bytes()).hexdigest()
    assert (tmp_path / "out" / "figure.png").stat().st_size > 10_000
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["figure.png", "metrics.json",
                                                                   "timeseries.csv"]


def test_cli_python_law_module_form_and_period(tmp_path, monkeypatch, capsys):
    """module:NAME (an object) on the import path; the scenario's settings.control_period."""
    import json
    from auvtrack.cli import main
    (tmp_path / "my_py_law_mod.py").write_text(LAW_FILE)
    monkeypatch.syspath_prepend(str(tmp_path))
    code = main(["run", "--scenario", "seed-ct", "--set", "settings.t_final=2", "--set",
                 "settings.control_period=0.01", "--python-law", "my_py_law_mod:law", "--json"])
    rec = json.loads(capsys.readouterr().out)
    assert code == 0 and rec["controller"]["control_period_T"] == 0.01
    want = simulate(_held(period=0.01, t_final=2.0)).metrics
    assert rec["rms_error_y_L"] == pytest.approx(want["rms_error_y_L"], rel=1e-10)


def test_cli_python_law_bad_input_is_one_line_exit_2_nothing_written(tmp_path, monkeypatch,
                                                                     capsys):
    from auvtrack.cli import main
    (tmp_path / "bad_law.py").write_text(LAW_FILE)
    (tmp_path / "broken.py").write_text("import math\nthis is not python\n")
    monkeypatch.chdir(tmp_path)
    cases = [("missing.py:law", "no such file missing.py"),
             ("bad_law.py:nothing", "bad_law.py has no 'nothing'"),
             ("bad_law.py", "give FILE.py:NAME or module:NAME"),
             ("broken.py:law", "cannot import"),
             ("no_such_module_q:law", "cannot import 'no_such_module_q'"),
             ("bad_law.py:math", "is a module, not a law (t_T, measurement, reference, actuators)"),
             ("bad_law.py:two_args", "cannot be; a factory takes no arguments"),
             ("bad_law.py:three", "must return (stern_deg, bow_deg), got (1.0, 2.0, 3.0) at t = 0 T"),
             ("bad_law.py:late_nan", "returned (nan, 0.0) at t = 0.15 T"),
             ("bad_law.py:boom", "raised ZeroDivisionError: division by zero at t = 0 T")]
    for target, words in cases:
        out = tmp_path / "out"
        code = main(["run", "--scenario", "seed-ct", "--set", "settings.t_final=0.5",
                     "--python-law", target, "--out", str(out)])
        err = capsys.readouterr().err.strip()
        assert code == 2, (target, err)
        assert words in err and err.count("\n") == 0 and err.startswith("auvtrack: error:"), err
        assert not out.exists(), target
    code = main(["run", "--scenario", "seed-ct", "--set", "settings.dt=0.003", "--set",
                 "settings.t_final=0.3", "--python-law", "bad_law.py:law", "--out", "out"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "whole number of steps dt = 0.003" in err and not (tmp_path / "out").exists()


def test_cli_python_law_ctrl_c_stops_at_once(tmp_path):
    import signal
    import time
    (tmp_path / "slow_law.py").write_text(LAW_FILE)
    proc = _cli(tmp_path, "--set", "settings.t_final=100", "--python-law", "slow_law.py:slow",
                "--out", "out", stderr=__import__("subprocess").PIPE)
    deadline = time.monotonic() + 600
    while not (tmp_path / "started").exists():
        assert proc.poll() is None and time.monotonic() < deadline, "the run never started"
        time.sleep(0.05)
    time.sleep(0.3)
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    rest = proc.stderr.read()
    proc.wait(timeout=30)
    assert proc.returncode == 130 and time.monotonic() - t0 < 2.0
    assert rest.strip().splitlines()[-1] == ("auvtrack: interrupted; no file was left "
                                             "half-written; run the same command again")
    assert "Traceback" not in rest
    assert not (tmp_path / "out").exists()
