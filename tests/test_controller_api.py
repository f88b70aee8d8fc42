"""The public control-law interface: a user's law works everywhere a built-in works.

The user's law is ``examples/my_law.py`` (computed torque written from the seed's equations
through the public interface only), the same code as the docs' tutorial "Your own law".
It is checked against the closed-form error of Eq. (8) and, held, against the sampled-data
loop DOP853 integrates; every other path (entry point, batch, CLI, campaigns, sweeps) must
give what ``simulate`` gives for the same law.
"""
import csv
import dataclasses
import json
import math
import re
import sys
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest

from auvtrack.engine.batch import simulate_batch
from auvtrack.cli import main
from auvtrack.schema import ConfigError
from auvtrack import Measurement, ReferenceSample
from auvtrack.control.laws import BUILTIN, Controller, Kernels, controller_class, kernel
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
    """Largest difference of every saved series (user units) at most ``tol`` (0: equal)."""
    for x, y in ((a.states, b.states), (a.rudders, b.rudders), (a.references, b.references)):
        assert x.shape == y.shape
        assert np.max(np.abs(x - y)) <= tol
    assert a.verdict == b.verdict == "stable"


def test_the_named_fields_match_the_loops_arrays():
    """A law's Measurement and ReferenceSample name the loop's arrays after t_T, in order."""
    m, r = Measurement._fields, ReferenceSample._fields
    assert m[0] == r[0] == "t_T"
    assert m.index("cos_psi") - 1 == kc.MCOS and m.index("ydot_U") - 1 == kc.MYDOT
    assert len(m) - 1 == kc.N_MEAS and len(r) - 1 == kr.N_REF


def test_readme_example_is_the_tested_module():
    """The docs' "Your own law" code is examples/my_law.py, verbatim."""
    section = (ROOT / "docs" / "tutorials" / "own-law.md").read_text()
    block = re.search(r"```python\n# examples/my_law.py\n(.*?)```", section, re.S).group(1)
    assert block == (EXAMPLES / "my_law.py").read_text()
    toml = re.search(r"```toml\n# my-ct.toml\n(.*?)```", section, re.S).group(1)
    assert toml.strip() == USER_TOML.strip()


def closed_form(e0, ed0, lam, t):
    """Solution of ë + 2λė + λ²e = 0 (seed Eq. 8 with zero right-hand side)."""
    return (e0 + (ed0 + lam * e0) * t) * np.exp(-lam * t)


def test_user_law_tracks_as_the_closed_form_of_eq_8(tmp_path, user_module):
    """The user's computed torque on the exact model (the seed's §4.1 run, 30 T): ỹ and ψ̃
    solve ë + 2λė + λ²e = 0 from ẏ(0) - ẏ_d(0) = sin 30° - 2 and ψ(0) - ψ_d(0) = 30° - 1 rad."""
    mine = load_scenario(str(_write(tmp_path, USER_TOML)))
    assert type(mine.controller) is user_module.MyComputedTorque
    assert mine.controller.kind == KIND
    r = simulate(mine)
    assert r.verdict == "stable"
    psi0 = math.radians(30.0)
    ey = closed_form(0.0, math.sin(psi0) - 2.0, 5.0, r.t)
    ep = closed_form(psi0 - 1.0, 0.0, 5.0, r.t)
    assert np.max(np.abs(r.column("error_y_L") - ey)) < 1e-6
    assert np.max(np.abs(np.radians(r.column("error_psi_deg")) - ep)) < 1e-6


def test_entry_point_names_a_law(tmp_path, monkeypatch, user_module):
    dist = tmp_path / "site" / "my_laws-1.0.dist-info"
    dist.mkdir(parents=True)
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: my-laws\nVersion: 1.0\n")
    # the group the README and docs name (public: users' packages register under it)
    (dist / "entry_points.txt").write_text(f"[auvtrack.controllers]\nmy-ct = {KIND}\n")
    monkeypatch.syspath_prepend(str(tmp_path / "site"))
    assert controller_class("my-ct") is user_module.MyComputedTorque
    sc = load_scenario(str(_write(tmp_path, USER_TOML.replace(KIND, "my-ct"))))
    assert type(sc.controller) is user_module.MyComputedTorque
    by_module = load_scenario(str(_write(tmp_path, USER_TOML, "by-module.toml")))
    _agree(simulate(sc), simulate(by_module), tol=0.0)  # the same law, whatever it is called


def test_batch_and_sample_and_hold_with_a_user_law(user_module):
    """simulate_batch gives the user's law's single runs bit for bit, continuous and held
    (control_period); the held run is the sampled-data loop DOP853 integrates from the
    seed's equations (test_python_law.held_loop_dop853), to RK4's error."""
    from test_python_law import held_loop_dop853

    law = user_module.MyComputedTorque()
    base = dataclasses.replace(load_scenario("seed-ct", ["settings.t_final=5"]), controller=law)
    held = dataclasses.replace(base, settings=Settings(dt=1e-3, t_final=5, control_period=0.05))
    batch = simulate_batch([base, held], save_every=None)
    for i, sc in enumerate((base, held)):
        single = simulate(sc)
        _agree(batch.result(i), single, tol=0.0)
        assert batch.metrics[i] == single.metrics
    r = batch.result(1)
    states, _ = held_loop_dop853(held, 0.05, r.t)
    assert np.max(np.abs(r.column("y_L") - states[:, 1])) < 1e-9
    assert np.max(np.abs(np.radians(r.column("psi_deg")) - states[:, 2])) < 1e-9
    # holding changes the run (it is a different loop), and by the order of the hold
    d = np.max(np.abs(batch.result(1).states[:, 1] - batch.result(0).states[:, 1]))
    assert 1e-4 < d < 0.1


def test_cli_run_montecarlo_and_sweep_with_a_user_law(tmp_path, capsys, user_module):
    """The commands fly the user's law as the API does: ``run`` gives ``simulate`` of its
    scenario file, each Monte Carlo run is that run replayed alone, each sweep cell is the
    scenario with that gain simulated alone (the law itself: the closed-form test above)."""
    from auvtrack.campaign.run import replay
    from auvtrack.config.spec import load_spec

    scen = _write(tmp_path, USER_TOML)
    code = main(["run", "--scenario", str(scen), "--set", "settings.t_final=3",
                 "--out", str(tmp_path / "run")])
    assert code == 0
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    ref = simulate(load_scenario(str(scen), ["settings.t_final=3"])).metrics
    assert metrics["rms_error_y_L"] == pytest.approx(ref["rms_error_y_L"], rel=1e-12)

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
    spec_file = _write(tmp_path, spec.format(scenario=scen.as_posix()), "mine.spec.toml")
    assert main(["montecarlo", str(spec_file), "--out", str(tmp_path / "mc"),
                 "--no-progress"]) == 0
    with open(tmp_path / "mc" / "summary.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 6
    loaded = load_spec(str(spec_file))
    for i, row in enumerate(rows):
        alone = replay(loaded, i)
        assert type(alone.scenario.controller) is user_module.MyComputedTorque
        assert float(row["rms_error_y_L"]) == pytest.approx(alone.metrics["rms_error_y_L"],
                                                            rel=1e-9)  # 10 digits in the CSV
    assert len({row["rms_error_y_L"] for row in rows}) == 6  # the draws changed the runs

    assert main(["sweep", "--scenario", str(scen), "--set", "settings.t_final=2",
                 "--x", "controller.lam=3,5", "--out", str(tmp_path / "sw"),
                 "--no-progress"]) == 0
    with open(tmp_path / "sw" / "sweep.csv") as f:
        swept = [float(r["tail_rms_error_y_L"]) for r in csv.DictReader(f)]
    alone = [simulate(load_scenario(str(scen), ["settings.t_final=2", f"controller.lam={lam}"]))
             .metrics["tail_rms_error_y_L"] for lam in (3, 5)]
    assert len(swept) == 2 and swept[0] > swept[1]
    np.testing.assert_allclose(swept, alone, rtol=1e-10)
    capsys.readouterr()


@kernel
def _zero_command(m, r, p, s):
    return 0.0, 0.0


class _NoParams(NamedTuple):
    pass


@dataclasses.dataclass(frozen=True)
class _BadState(Controller):
    Params = _NoParams
    kernels = Kernels(_zero_command, _zero_command)
    state_names = ("a",)

    def params(self):
        return _NoParams()

    def initial_state(self, y0, ydot0, psi0, r0):
        return np.zeros(2)


class _NotDataclass(Controller):
    Params = _NoParams
    kernels = Kernels(_zero_command)


@dataclasses.dataclass(frozen=True)
class _NotCompiled(Controller):
    Params = _NoParams
    kernels = Kernels(lambda m, r, p, s: (0.0, 0.0))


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
    """The docs' campaign spec of the user's law, with 6 of its 1,000 runs: every run
    is that run of the user's law replayed alone (the law itself: the closed-form test)."""
    section = (ROOT / "docs" / "tutorials" / "monte-carlo.md").read_text()
    spec = re.search(r"```toml\n# my-ct-montecarlo.toml\n(.*?)```", section, re.S).group(1)
    assert "runs = 1000" in spec and 'scenario = "my-ct.toml"' in spec
    command = re.search(r"^.*auvtrack montecarlo my-ct-montecarlo.toml --runs 1000.*$", section,
                        re.M)
    assert command, "the Monte Carlo tutorial shows no 1,000-run command"
    from auvtrack.campaign.run import replay
    from auvtrack.config.spec import load_spec

    _write(tmp_path, USER_TOML, "my-ct.toml")
    spec_file = _write(tmp_path, spec, "my-ct-montecarlo.toml")
    assert main(["montecarlo", str(spec_file), "--runs", "6", "--chunk-runs", "3",
                 "--out", str(tmp_path / "mc"), "--no-progress"]) == 0
    with open(tmp_path / "mc" / "summary.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 6
    loaded = load_spec(str(spec_file), runs=6)
    for i, row in enumerate(rows):
        alone = replay(loaded, i)
        assert type(alone.scenario.controller) is user_module.MyComputedTorque
        assert row["verdict"] == alone.verdict
        assert float(row["u"]) == pytest.approx(alone.scenario.vehicle.coefficients.u, rel=1e-9)
        for name in ("rms_error_y_L", "tail_max_error_psi_deg", "max_abs_rudder_cmd_deg"):
            assert float(row[name]) == pytest.approx(alone.metrics[name], rel=1e-9), name
    assert len({row["u"] for row in rows}) == 6  # the draws changed the runs
    capsys.readouterr()
