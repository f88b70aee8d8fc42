"""The public control-law interface: a user's law works everywhere a built-in works.

The user's law is ``examples/my_law.py`` (computed torque written from the seed's equations
through the public interface only), the same code as the README's "Your own controller".
"""
import csv
import dataclasses
import json
import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from auvtrack.engine.batch import simulate_batch
from auvtrack.cli import main
from auvtrack.schema import ConfigError
from auvtrack.control.laws import (BUILTIN, MEASUREMENT, REFERENCE, Controller, Kernels,
                                  controller_class, kernel)
from auvtrack.core import controllers as kc
from auvtrack.core import reference as kr
from auvtrack.config.scenarios import load_scenario
from auvtrack.engine.simulate import Settings, simulate

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
KIND = "my_law:MyComputedTorque"
USER_TOML = f"""
name = "my-ct"
description = "a user's computed torque on the seed's §4.1 run"

[controller]
kind = "{KIND}"
lam = [5.0, 5.0]

[reference]
kind = "sines"
y = [{{ amplitude = 2.0, omega = 1.0 }}]
psi = [{{ amplitude_rad = 1.0, omega = 2.0, phase_deg = 90.0 }}]

[rudders]
limit_deg = inf

[settings]
dt = 0.001
t_final = 30
"""


@pytest.fixture
def user_module(monkeypatch):
    monkeypatch.syspath_prepend(str(EXAMPLES))
    import my_law
    return my_law


def _write(tmp_path, text, name="my.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _agree(a, b, tol=1e-12):
    """Largest difference of every saved series (user units) below ``tol``."""
    for x, y in ((a.states, b.states), (a.rudders, b.rudders), (a.references, b.references)):
        assert x.shape == y.shape
        assert np.max(np.abs(x - y)) < tol
    assert a.verdict == b.verdict == "stable"


def test_layouts_match_the_kernels():
    assert MEASUREMENT.index("cos_psi") == kc.MCOS and MEASUREMENT.index("ydot_U") == kc.MYDOT
    assert len(MEASUREMENT) == kc.N_MEAS and len(REFERENCE) == kr.N_REF


def test_readme_example_is_the_tested_module():
    """The README's "Your own controller" code is examples/my_law.py, verbatim."""
    readme = (ROOT / "README.md").read_text()
    section = readme.split("## Your own controller", 1)[1]
    block = re.search(r"```python\n# examples/my_law.py\n(.*?)```", section, re.S).group(1)
    assert block == (EXAMPLES / "my_law.py").read_text()
    toml = re.search(r"```toml\n# my-ct.toml\n(.*?)```", section, re.S).group(1)
    assert toml.strip() == USER_TOML.strip()


def test_user_law_reproduces_builtin_computed_torque(tmp_path, user_module):
    builtin = simulate(load_scenario("seed-ct"))
    mine = load_scenario(str(_write(tmp_path, USER_TOML)))
    assert type(mine.controller) is user_module.MyComputedTorque
    assert mine.controller.kind == KIND
    _agree(simulate(mine), builtin)


def test_entry_point_names_a_law(tmp_path, monkeypatch, user_module):
    dist = tmp_path / "site" / "my_laws-1.0.dist-info"
    dist.mkdir(parents=True)
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: my-laws\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text(f"[auvtrack.control.laws]\nmy-ct = {KIND}\n")
    monkeypatch.syspath_prepend(str(tmp_path / "site"))
    assert controller_class("my-ct") is user_module.MyComputedTorque
    sc = load_scenario(str(_write(tmp_path, USER_TOML.replace(KIND, "my-ct"))))
    _agree(simulate(sc), simulate(load_scenario("seed-ct")))


def test_batch_and_sample_and_hold_agree_with_builtin(user_module):
    """simulate_batch and control_period (held command) give the built-in's numbers."""
    base = load_scenario("seed-ct", ["settings.t_final=5"])
    held = dataclasses.replace(base, settings=Settings(dt=1e-3, t_final=5, control_period=0.05))
    scenarios = [base, held, dataclasses.replace(base, controller=user_module.MyComputedTorque()),
                 dataclasses.replace(held, controller=user_module.MyComputedTorque())]
    batch = simulate_batch(scenarios, save_every=None)
    for mine, ref in ((2, 0), (3, 1)):
        _agree(batch.result(mine), batch.result(ref))
        for name in ("rms_error_y_L", "tail_rms_error_psi_deg", "max_abs_rudder_cmd_deg"):
            assert batch.metrics[mine][name] == pytest.approx(batch.metrics[ref][name],
                                                              rel=1e-11)
    # holding changes the run (it is a different loop), and by the order of the hold
    d = np.max(np.abs(batch.result(1).states[:, 1] - batch.result(0).states[:, 1]))
    assert 1e-4 < d < 0.1


def test_cli_run_montecarlo_and_sweep_with_a_user_law(tmp_path, capsys, user_module):
    scen = _write(tmp_path, USER_TOML)
    code = main(["run", "--scenario", str(scen), "--set", "settings.t_final=3",
                 "--out", str(tmp_path / "run")])
    assert code == 0
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    ref = simulate(load_scenario("seed-ct", ["settings.t_final=3"])).metrics
    assert metrics["rms_error_y_L"] == pytest.approx(ref["rms_error_y_L"], rel=1e-11)

    spec = """
name = "mine"
scenario = "{scenario}"
set = ["settings.t_final=2", "settings.save_every=100"]
runs = 6
seed = 3
chunk_runs = 3
series_interval_T = 0.5
[failure]
tail_max_error_y_L = 0.5
[uncertain]
coefficients.Y_v = {{dist = "normal", rel_std = 0.2}}
initial.y = {{dist = "normal", mean = 0.0, std = 0.2}}
"""
    builtin_scen = _write(tmp_path, (ROOT / "src/auvtrack/data/scenarios/seed-ct.toml").read_text(),
                          "ct.toml")
    rows = {}
    for label, path in (("mine", scen), ("builtin", builtin_scen)):
        spec_file = _write(tmp_path, spec.format(scenario=path.as_posix()), f"{label}.spec.toml")
        assert main(["montecarlo", str(spec_file), "--out", str(tmp_path / f"mc-{label}"),
                     "--no-progress"]) == 0
        with open(tmp_path / f"mc-{label}" / "summary.csv") as f:
            rows[label] = list(csv.DictReader(f))
    assert len(rows["mine"]) == 6
    for a, b in zip(rows["mine"], rows["builtin"]):
        assert float(a["rms_error_y_L"]) == pytest.approx(float(b["rms_error_y_L"]), rel=1e-10)

    for label, path, key in (("mine", scen, "controller.lam"),
                             ("builtin", builtin_scen, "controller.lambda")):
        assert main(["sweep", "--scenario", str(path), "--set", "settings.t_final=2",
                     "--x", f"{key}=3,5", "--out", str(tmp_path / f"sw-{label}"),
                     "--no-progress"]) == 0
        with open(tmp_path / f"sw-{label}" / "sweep.csv") as f:
            rows[label] = [float(r["tail_rms_error_y_L"]) for r in csv.DictReader(f)]
    assert len(rows["mine"]) == 2 and rows["mine"][0] > rows["mine"][1]
    np.testing.assert_allclose(rows["mine"], rows["builtin"], rtol=1e-10)
    capsys.readouterr()


@kernel
def _zero_command(t, meas, ref, cp, cs):
    return 0.0, 0.0


@dataclasses.dataclass(frozen=True)
class _BadState(Controller):
    kernels = Kernels(_zero_command)
    state_names = ("a",)

    def params(self):
        return np.zeros(1)

    def initial_state(self, y0, ydot0, psi0, r0):
        return np.zeros(2)


class _NotDataclass(Controller):
    kernels = Kernels(_zero_command)


@dataclasses.dataclass(frozen=True)
class _NotCompiled(Controller):
    kernels = Kernels(lambda t, meas, ref, cp, cs: (0.0, 0.0))


def test_kind_errors_are_one_line(tmp_path, monkeypatch):
    (tmp_path / "broken_law.py").write_text("raise RuntimeError('boom\\nsecond line')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    here = __name__
    cases = [(3, "must be one of computed_torque"), ([], "got []"), ("nope", "must be one of computed_torque"),
             ("no_such_module_xyz:Law", "cannot import 'no_such_module_xyz'"),
             ("broken_law:Law", "RuntimeError: boom"),
             ("math:nothing", "has no 'nothing'"), ("math:pi", "not a subclass"),
             ("a:", "not of the form"),
             (f"{here}:_NotDataclass", "frozen dataclass"),
             (f"{here}:_NotCompiled", "kernels.command must be a compiled function")]
    for kind, words in cases:
        with pytest.raises(ConfigError) as e:
            controller_class(kind, "f.toml: controller.kind")
        msg = str(e.value)
        assert words in msg and "\n" not in msg and msg.startswith("f.toml: controller.kind")
    for kind in BUILTIN:
        assert controller_class(kind).kind == kind
    with pytest.raises(ValueError, match="initial_state has 2 entries but state_names names 1"):
        _BadState().initial_state(0.0, 0.0, 0.0, 0.0)


def test_cli_unknown_kind_exits_2(tmp_path, capsys):
    scen = _write(tmp_path, USER_TOML.replace(KIND, "not_a_module_q:Law"))
    assert main(["run", "--scenario", str(scen), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "cannot import 'not_a_module_q'" in err
    assert not (tmp_path / "o").exists()


def test_readme_montecarlo_spec_runs_the_users_law(tmp_path, capsys, user_module):
    """The README's campaign spec of the user's law, with 6 of its 1,000 runs: every run
    equals the same campaign flown by the built-in computed torque (an independent law)."""
    section = (ROOT / "README.md").read_text().split("## Your own controller", 1)[1]
    spec = re.search(r"```toml\n# my-ct-montecarlo.toml\n(.*?)```", section, re.S).group(1)
    assert "runs = 1000" in spec and 'scenario = "my-ct.toml"' in spec
    command = re.search(r"^.*auvtrack montecarlo my-ct-montecarlo.toml --runs 1000.*$", section,
                        re.M)
    assert command, "the README shows no 1,000-run command"
    builtin = USER_TOML.replace(f'kind = "{KIND}"\nlam', 'kind = "computed_torque"\nlambda')
    assert builtin != USER_TOML
    rows = {}
    for label, scenario in (("mine", USER_TOML), ("builtin", builtin)):
        folder = tmp_path / label
        folder.mkdir()
        _write(folder, scenario, "my-ct.toml")
        spec_file = _write(folder, spec, "my-ct-montecarlo.toml")
        assert main(["montecarlo", str(spec_file), "--runs", "6", "--chunk-runs", "3",
                     "--out", str(folder / "mc"), "--no-progress"]) == 0
        with open(folder / "mc" / "summary.csv") as f:
            rows[label] = list(csv.DictReader(f))
    assert len(rows["mine"]) == len(rows["builtin"]) == 6
    for a, b in zip(rows["mine"], rows["builtin"]):
        assert a["verdict"] == b["verdict"] and a["failed"] == b["failed"]
        assert a["u"] == b["u"] and a["coefficients.N_v"] == b["coefficients.N_v"]
        for name in ("rms_error_y_L", "tail_max_error_psi_deg", "max_abs_rudder_cmd_deg"):
            assert float(a[name]) == pytest.approx(float(b[name]), rel=1e-10)
    capsys.readouterr()
