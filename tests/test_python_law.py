"""Plain-Python laws: sampled and held, checked against the sampled-data loop integrated
independently (scipy's DOP853 on the plain-Python plant of tests/twins.py)."""
import dataclasses
import math

import numpy as np
import pytest

from auvtrack.model.actuators import Rudders
from auvtrack.control.python_law import (DEFAULT_CONTROL_PERIOD, Actuators, LawError, Measurement,
                                         ReferenceView)
from auvtrack.engine.python_loop import simulate_python
from auvtrack.config.scenarios import load_scenario
from auvtrack.engine.simulate import Settings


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
        psi, r, v = meas.psi_rad, meas.r_rad_per_T, meas.v_U
        mu = (ref.yddot_d_U_per_T - 2 * l1 * (meas.ydot_U - ref.ydot_d_U)
              - l1 * l1 * (meas.y_L - ref.y_d_L))
        nu = (ref.psiddot_d_rad_per_T2 - 2 * l2 * (r - ref.psidot_d_rad_per_T)
              - l2 * l2 * (psi - ref.psi_d_rad))
        sway = (mu + v * r * math.sin(psi)) / math.cos(psi) - u * r - self.a[0] @ [u * v, u * r]
        yaw = nu - self.a[1] @ [u * v, u * r]
        return np.linalg.solve(self.b * u * u, [sway, yaw])


def _held(name="seed-ct", period=0.01, t_final=5.0, **rud):
    sc = load_scenario(name, [f"settings.t_final={t_final}"])
    sc = dataclasses.replace(sc, settings=dataclasses.replace(sc.settings, control_period=period))
    if rud:
        sc = dataclasses.replace(sc, rudders=Rudders(**rud))
    return sc


def held_loop_dop853(sc, period, times):
    """The seed's computed torque sampled every ``period`` and held, integrated
    independently: at each sample the servo laws of §3.2 (Eqs. 5-6) on the true state and
    the rudders of Eqs. (28)-(29) solved by numpy (tests/twins.py), held while scipy's
    DOP853 (rtol 1e-12) integrates the plain-Python plant of Eqs. (19)-(25) over the period.
    Returns the states [x, y, ψ, v, r] (rad) at ``times`` and each sample's command (deg)."""
    import twins
    from scipy.integrate import solve_ivp

    c, design, (l1, l2) = sc.vehicle.coefficients, sc.controller.design, sc.controller.lam
    values = {n: getattr(c, n) for n in c.__dataclass_fields__}
    lim = sc.rudders.limit_deg
    times = np.asarray(times, dtype=float)
    n = round(sc.settings.t_final / period)
    z = twins.initial_state(sc)[:5]
    states, commands = np.full((times.size, 5), np.nan), []
    for k in range(n):
        t0, t1 = k * period, (k + 1) * period
        yd, yd1, yd2, pd, pd1, pd2 = sc.reference.evaluate(t0)[0]
        _, y, psi, v, r = z
        ydot = c.u * math.sin(psi) + v * math.cos(psi)
        mu = yd2 - 2 * l1 * (ydot - yd1) - l1 * l1 * (y - yd)
        nu = pd2 - 2 * l2 * (r - pd1) - l2 * l2 * (psi - pd)
        delta = np.clip(twins._rudders_for(design, z, mu, nu), -lim, lim)
        commands.append(delta)
        sol = solve_ivp(lambda t, x, d=delta: twins.plant(values, 0.0, x, *d)[0], (t0, t1), z,
                        method="DOP853", rtol=1e-12, atol=1e-12, dense_output=True)
        inside = (times >= t0 - 1e-9) & (times < t1 - 1e-9)
        states[inside] = sol.sol(times[inside]).T
        z = sol.y[:, -1]
    states[np.abs(times - n * period) < 1e-9] = z
    return states, np.array(commands)


def test_python_law_flies_the_sampled_data_loop_dop853_integrates():
    """A plain-Python computed torque sampled every 0.01 T through ``simulate_python``
    (measurement, reference and units through the law's interface, its command held
    between samples) gives the sampled-data loop integrated by DOP853 from the seed's
    equations (``held_loop_dop853``), to RK4's error at dt = 1e-3."""
    sc = _held(t_final=2.0)
    law = PythonComputedTorque()
    mine = simulate_python(sc, law)
    assert law.calls == 200  # t = 0, 0.01, ..., 1.99: one call per sample, state kept across
    assert mine.stable and mine.scenario.controller.kind == "python"
    states, commands = held_loop_dop853(sc, 0.01, mine.t)
    got = np.column_stack([mine.column("x_L"), mine.column("y_L"),
                           np.radians(mine.column("psi_deg")), mine.column("v_U"),
                           np.radians(mine.column("r_deg_per_T"))])
    assert np.max(np.abs(got - states)) < 1e-9  # measured: 2e-12
    # samples every 10 steps = every control period: sample k holds command k (the last
    # sample, at t_final, records the held command: no interval follows it)
    cmd = np.column_stack([mine.column("delta_s_cmd_deg"), mine.column("delta_b_cmd_deg")])
    assert np.max(np.abs(cmd[:-1] - commands)) < 1e-9 * np.max(np.abs(commands))
    assert np.max(np.abs(commands)) > 10.0  # the start needs large rudders: a real check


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
    np.testing.assert_allclose(ahead.psi_d_rad, want[:, 3], rtol=0, atol=1e-15)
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
        psi, r, v = meas.psi_rad, meas.r_rad_per_T, meas.v_U
        mu = (ref.yddot_d_U_per_T - 2 * l1 * (meas.ydot_U - ref.ydot_d_U)
              - l1 * l1 * (meas.y_L - ref.y_d_L))
        nu = (ref.psiddot_d_rad_per_T2 - 2 * l2 * (r - ref.psidot_d_rad_per_T)
              - l2 * l2 * (psi - ref.psi_d_rad))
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


def test_cli_python_law_from_a_file_flies_the_sampled_data_loop(tmp_path):
    """A plain-Python computed torque (a zero-argument factory in a file) run by ``auvtrack
    run --python-law``: timeseries.csv holds the loop sampled at the default 0.05 T as
    DOP853 integrates it from the seed's equations; metrics.json and the figure say the
    scenario's controller was replaced."""
    import csv
    import json
    (tmp_path / "my_py_law.py").write_text(LAW_FILE)
    done = _cli(tmp_path, "--set", "settings.t_final=3", "--python-law", "my_py_law.py:make",
                "--out", "out")
    assert done.returncode == 0, done.stderr
    assert "in place of the scenario's computed_torque law" in done.stdout
    rec = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert rec["verdict"] == "stable"
    with open(tmp_path / "out" / "timeseries.csv") as f:
        rows = list(csv.DictReader(f))
    t = np.array([float(r["t_T"]) for r in rows])
    got = np.array([[float(r["y_L"]), math.radians(float(r["psi_deg"]))] for r in rows])
    states, _ = held_loop_dop853(_held(period=0.05, t_final=3.0), 0.05, t)
    assert t[-1] == pytest.approx(3.0) and len(t) == 301
    assert np.max(np.abs(got - states[:, 1:3])) < 1e-8  # the file's 12 digits, RK4's error
    c = rec["controller"]
    assert c["kind"] == "python" and c["source"] == "my_py_law.py:make"
    assert c["control_period_T"] == 0.05 and c["replaces_scenario_controller"] == "computed_torque"
    import hashlib
    assert c["source_sha256"] == hashlib.sha256((tmp_path / "my_py_law.py").read_bytes()).hexdigest()
    assert (tmp_path / "out" / "figure.png").stat().st_size > 10_000
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["figure.png", "metrics.json",
                                                                   "timeseries.csv"]


def test_cli_python_law_module_form_and_period(tmp_path, monkeypatch, capsys):
    """module:NAME (an object) on the import path; the scenario's settings.control_period
    (0.01 T, not the default 0.05 T): the command's metrics are those of ``simulate_python``
    with the same law and period (the API the sampled-data test above checks)."""
    import json
    from auvtrack.cli import main
    (tmp_path / "my_py_law_mod.py").write_text(LAW_FILE)
    monkeypatch.syspath_prepend(str(tmp_path))
    code = main(["run", "--scenario", "seed-ct", "--set", "settings.t_final=2", "--set",
                 "settings.control_period=0.01", "--python-law", "my_py_law_mod:law", "--json"])
    rec = json.loads(capsys.readouterr().out)
    assert code == 0 and rec["controller"]["control_period_T"] == 0.01
    import my_py_law_mod
    want, default = (simulate_python(_held(period=h, t_final=2.0), my_py_law_mod.CT()).metrics
                     for h in (0.01, 0.05))
    assert rec["rms_error_y_L"] == pytest.approx(want["rms_error_y_L"], rel=1e-12)
    assert rec["rms_error_y_L"] != pytest.approx(default["rms_error_y_L"], rel=1e-6)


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
    # about a second (a stop deadline, not a speed figure); the bound leaves room for a
    # loaded 2-core machine
    assert proc.returncode == 130 and time.monotonic() - t0 < 5.0
    assert rest.strip().splitlines()[-1] == ("auvtrack: interrupted; no file was left "
                                             "half-written; run the same command again")
    assert "Traceback" not in rest
    assert not (tmp_path / "out").exists()
