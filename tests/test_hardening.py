"""Hostile input to the surfaces added since the seed scenarios: vehicle files, maneuver
flags, plain-Python and compiled user code, long paths, output folders, the Gymnasium
environments. Each case is the command line as a user types it (``auvtrack.cli.main``
in-process, or the installed ``auvtrack`` where a real process matters) and fails on: a
traceback, an exit status other than 0 or 2, more than one line on stderr, ``--json``
output that is not JSON, inf or NaN in an output, or a half-written output folder."""
import json
import math
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from auvtrack.cli import main

AUVTRACK = Path(sys.executable).with_name("auvtrack")
# lines auvtrack prints on stderr while it works (not errors): compiling, progress
NOTICES = ("auvtrack: compiling", "auvtrack: simulating", "auvtrack: drawing")


def cli(capsys, *argv):
    """(exit status, stdout, stderr lines other than the working notices)."""
    code = main([str(a) for a in argv])
    cap = capsys.readouterr()
    lines = [ln for ln in cap.err.splitlines() if not ln.startswith(NOTICES)]
    return code, cap.out, lines


def one_line_error(code, lines, *words):
    assert code == 2, lines
    assert len(lines) == 1 and lines[0].startswith("auvtrack: error: "), lines
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


def finite_json(text: str):
    data = json.loads(text)  # json.loads takes NaN and Infinity: refuse them here
    json.loads(text, parse_constant=lambda c: pytest.fail(f"{c} in the JSON output"))
    return data


# --- 1. maneuver flags and vehicle numbers -------------------------------------------------

@pytest.mark.parametrize("rudder", ["5e-324", "1e-310", "1e-200"])
def test_maneuver_rudder_too_small_to_turn_is_one_line(capsys, tmp_path, rudder):
    """Formerly ZeroDivisionError, OverflowError, and a 200-digit step count."""
    code, out, err = cli(capsys, "maneuver", "turning-circle", f"--rudder-deg={rudder}",
                         "--out", tmp_path / "o")
    line = one_line_error(code, err, "at most 5000000", "a larger rudder angle")
    assert not re.search(r"\d{12}", line)  # a step count of a few digits, however large
    assert not (tmp_path / "o").exists()


def test_maneuver_zigzag_tiny_rudder(capsys):
    """A 1e-310 deg zigzag switches at 1e-310 deg: a run of finite numbers; switching at
    90 deg it would take 1e+300 steps: one line."""
    code, out, err = cli(capsys, "maneuver", "zigzag", "--rudder-deg=1e-310", "--json")
    assert code == 0 and not err
    assert finite_json(out)["maneuver"] == "zigzag"
    code, out, err = cli(capsys, "maneuver", "zigzag", "--rudder-deg=1e-300",
                         "--switch-deg=90")
    one_line_error(code, err, "steps")


def _vehicle(tmp_path, text: str, name: str = "mine") -> Path:
    f = tmp_path / f"{name}.toml"
    f.write_text(textwrap.dedent(text))
    return f


def test_vehicle_with_tiny_rudder_derivative(capsys, tmp_path):
    """Y_δs = 1e-306 (formerly an OverflowError in the step count): the stern rudder still
    turns the vehicle by N_δs, and the numbers are finite."""
    f = _vehicle(tmp_path, 'rudder_unit = "deg"\n[coefficients]\nY_delta_s = 1e-306\n')
    code, out, err = cli(capsys, "maneuver", "turning-circle", "--vehicle", f, "--json")
    assert code == 0 and not err
    m = finite_json(out)
    assert m["vehicle"] == "mine" and m["steady_diameter_L"] > 0


def test_vehicle_whose_rudders_barely_act_is_one_line(capsys, tmp_path):
    f = _vehicle(tmp_path, """\
        rudder_unit = "rad"
        [coefficients]
        Y_delta_s = 1e-160
        Y_delta_b = 1e-160
        N_delta_s = -1e-160
        N_delta_b = 1e-160
        """)
    code, out, err = cli(capsys, "maneuver", "turning-circle", "--vehicle", f, "--json")
    one_line_error(code, err)
    assert out == ""


# --- 8. impossible vehicles -----------------------------------------------------------------

def test_empty_vehicle_file_is_refused(capsys, tmp_path):
    """Formerly taken as the seed vehicle (per-degree rudders)."""
    f = _vehicle(tmp_path, "")
    code, out, err = cli(capsys, "maneuver", "turning-circle", "--vehicle", f)
    one_line_error(code, err, "rudder_unit is required")


def test_missing_rudder_unit_is_refused(capsys, tmp_path):
    f = _vehicle(tmp_path, 'name = "x"\n[coefficients]\nY_v = -0.2\n')
    code, out, err = cli(capsys, "maneuver", "turning-circle", "--vehicle", f)
    one_line_error(code, err, "rudder_unit is required", str(f))


def test_missing_name_is_the_file_stem(capsys, tmp_path):
    f = _vehicle(tmp_path, 'rudder_unit = "rad"\n', name="my-auv")
    code, out, err = cli(capsys, "maneuver", "turning-circle", "--vehicle", f, "--json")
    assert code == 0
    assert finite_json(out)["vehicle"] == "my-auv"


@pytest.mark.parametrize("key,value,words", [
    ("m", -0.01, "m = -0.01 must be > 0"), ("I_z", -0.0001, "I_z = -0.0001 must be > 0"),
    ("m", 0.0, "m = 0 must be > 0"), ("I_z", 0.0, "I_z = 0 must be > 0"),
    ("Y_vdot", 0.01, "Y_vdot = 0.01 must be <= 0"),
    ("N_rdot", 0.001, "N_rdot = 0.001 must be <= 0")])
def test_unphysical_mass_and_added_mass_are_refused(capsys, tmp_path, key, value, words):
    f = _vehicle(tmp_path, f'rudder_unit = "rad"\n[coefficients]\n{key} = {value}\n')
    code, out, err = cli(capsys, "maneuver", "turning-circle", "--vehicle", f)
    one_line_error(code, err, words)


def test_added_mass_cross_terms_may_have_either_sign(capsys, tmp_path):
    """Y_rdot and N_vdot are not sign-constrained (nps-auv-ii has Y_rdot > 0)."""
    code, out, err = cli(capsys, "maneuver", "turning-circle", "--vehicle", "nps-auv-ii",
                         "--json")
    assert code == 0 and finite_json(out)["vehicle"] == "nps-auv-ii"
    f = _vehicle(tmp_path, 'rudder_unit = "rad"\n[coefficients]\nY_rdot = 0.002\n'
                           'N_vdot = 0.002\n')
    code, out, err = cli(capsys, "maneuver", "turning-circle", "--vehicle", f, "--json")
    assert code == 0 and finite_json(out)["vehicle"] == "mine"


def test_scenario_on_an_impossible_vehicle_is_one_line(capsys, tmp_path):
    f = _vehicle(tmp_path, 'rudder_unit = "rad"\n[coefficients]\nm = -0.01\n')
    code, out, err = cli(capsys, "run", "--scenario", "seed-ct", "--set", f'vehicle="{f}"',
                         "--out", tmp_path / "o")
    one_line_error(code, err, "m = -0.01")
    assert not (tmp_path / "o").exists()


def test_shipped_vehicles_and_scenarios_still_load(capsys):
    from auvtrack.config.scenarios import describe_builtins, load_scenario
    from auvtrack.model.vehicle import library_names, load_vehicle

    assert set(library_names()) >= {"seed", "seed-physical", "nps-auv-ii"}
    for name in library_names():
        assert load_vehicle(name).name == name
    for name, _ in describe_builtins():
        load_scenario(name)
    assert main(["vehicles"]) == 0


# --- 2, 4, 5. user code -------------------------------------------------------------------

LAWS = '''\
import sys
class Custom(BaseException):
    pass
def huge(t, m, r, a): return (10**400, 0)
def generator_exit(t, m, r, a): raise GeneratorExit("closed")
def custom(t, m, r, a): raise Custom("boom")
def exit0(t, m, r, a): sys.exit(0)
def strings(t, m, r, a): return ("1", "2")
def bools(t, m, r, a): return (True, False)
def big(t, m, r, a): return (1e300, 0.0)
def printer(t, m, r, a):
    print("a print from the law")
    return (0.0, 0.0)
class ResetExits:
    def reset(self, scenario): sys.exit(3)
    def __call__(self, t, m, r, a): return (0.0, 0.0)
def factory_exits():
    sys.exit(4)
'''


@pytest.fixture
def laws(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "laws.py").write_text(LAWS)
    (tmp_path / "exits_at_import.py").write_text("import sys\nsys.exit(5)\n")
    (tmp_path / "prints_at_import.py").write_text(
        "print('imported')\ndef law(t, m, r, a): return (0.0, 0.0)\n")
    return tmp_path


RUN = ("run", "--scenario", "seed-ct", "--set", "settings.t_final=0.5")


@pytest.mark.parametrize("target,words", [
    ("laws.py:huge", "must be finite"),
    ("laws.py:generator_exit", "raised GeneratorExit: closed"),
    ("laws.py:custom", "raised Custom: boom"),
    ("laws.py:strings", "must return (stern_deg, bow_deg)"),
    ("laws.py:bools", "must return (stern_deg, bow_deg)"),
])
def test_law_returns_and_raises_are_one_line(capsys, laws, target, words):
    code, out, err = cli(capsys, *RUN, "--python-law", target, "--json", "--out", "o")
    one_line_error(code, err, words)
    assert out == "" and not (laws / "o").exists()


@pytest.mark.parametrize("target,words", [
    ("laws.py:exit0", "called sys.exit(0)"),
    ("sys:exit", "called sys.exit(None)"),
    ("builtins:quit", "called sys.exit(None)"),
    ("laws.py:factory_exits", "called sys.exit(4)"),
    ("laws.py:ResetExits", "reset called sys.exit(3)"),
    ("exits_at_import.py:law", "called sys.exit(5)"),
])
def test_sys_exit_in_a_law_is_an_error(capsys, laws, target, words):
    """Formerly the command ended silently with the law's status (0: like a success)."""
    code, out, err = cli(capsys, *RUN, "--python-law", target, "--json")
    one_line_error(code, err, words)
    assert out == ""


def test_sys_exit_in_a_law_is_exit_2_for_the_process(laws):
    p = subprocess.run([AUVTRACK, *RUN, "--python-law", "laws.py:exit0", "--json"],
                       capture_output=True, text=True, timeout=600)
    lines = [ln for ln in p.stderr.splitlines() if not ln.startswith(NOTICES)]
    assert p.returncode == 2 and p.stdout == ""
    assert len(lines) == 1 and "called sys.exit(0)" in lines[0]


@pytest.mark.parametrize("target", ["laws.py:printer", "prints_at_import.py:law"])
def test_json_stdout_is_json_alone_when_user_code_prints(capsys, laws, target):
    code = main([*RUN, "--python-law", target, "--json"])
    cap = capsys.readouterr()
    assert code == 0
    record = finite_json(cap.out)
    assert record["scenario"] == "seed-ct"
    assert "a print from the law" in cap.err or "imported" in cap.err


CONTROLLERS = '''\
import sys
from dataclasses import dataclass
from typing import ClassVar, NamedTuple
from auvtrack import Controller, Kernels, kernel

class Params(NamedTuple):
    gain: float

@kernel
def zero_command(m, r, p, s):
    return 0.0, 0.0

@kernel
def mistyped_command(m, r, p, s):
    return "x" + p.gain, 0.0

@dataclass(frozen=True)
class ParamsRaise(Controller):
    Params: ClassVar[type] = Params
    kernels: ClassVar[Kernels] = Kernels(zero_command)
    def params(self):
        raise RuntimeError("no parameters")

@dataclass(frozen=True)
class ParamsExit(Controller):
    Params: ClassVar[type] = Params
    kernels: ClassVar[Kernels] = Kernels(zero_command)
    def params(self):
        sys.exit(7)

@dataclass(frozen=True)
class Mistyped(Controller):
    Params: ClassVar[type] = Params
    kernels: ClassVar[Kernels] = Kernels(mistyped_command)
    def params(self):
        return Params(1.0)
'''
MISTYPED_LINE = CONTROLLERS.splitlines().index('    return "x" + p.gain, 0.0') + 1


@pytest.fixture
def controllers(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "user_controllers.py").write_text(CONTROLLERS)
    (tmp_path / "controller_exits.py").write_text("import sys\nsys.exit(6)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    yield tmp_path
    for name in ("user_controllers", "controller_exits"):
        sys.modules.pop(name, None)


@pytest.mark.parametrize("kind,words", [
    ("user_controllers:ParamsRaise", "ParamsRaise.params() raised RuntimeError: no parameters"),
    ("user_controllers:ParamsExit", "ParamsExit.params() called sys.exit(7)"),
    ("controller_exits:Law", "cannot import 'controller_exits' (it called sys.exit(6))"),
])
def test_controller_params_and_import_are_one_line(capsys, controllers, kind, words):
    code, out, err = cli(capsys, "run", "--scenario", "seed-ct", "--set",
                         f'controller={{kind = "{kind}"}}', "--set", "settings.t_final=0.5",
                         "--json", "--out", "o")
    one_line_error(code, err, words)
    assert out == "" and not (controllers / "o").exists()


def test_kernel_numba_cannot_type_is_one_line_naming_it(capsys, controllers):
    """Formerly 59+ lines of numba's TypingError; the detail is behind --debug."""
    argv = ["run", "--scenario", "seed-ct", "--set",
            'controller={kind = "user_controllers:Mistyped"}', "--set", "settings.t_final=0.5"]
    code, out, err = cli(capsys, *argv)
    line = one_line_error(code, err, "mistyped_command", f"user_controllers.py:{MISTYPED_LINE}",
                          "--debug")
    assert "add(" in line
    code = main(["--debug", *argv])
    full = capsys.readouterr().err
    assert code == 2 and "nopython" in full and full.count("auvtrack: error:") == 1


def test_importing_auvtrack_compiles_and_calls_nothing():
    """Every module imported, numba's entry points are still unscanned and no compiled
    function has a compiled signature (a default argument called a kernel formerly, so a
    package with broken entry-point metadata broke every command)."""
    script = textwrap.dedent("""\
        import importlib, pkgutil, sys
        import auvtrack
        for m in pkgutil.walk_packages(auvtrack.__path__, "auvtrack."):
            try:
                importlib.import_module(m.name)
            except ImportError:
                pass
        import numba.core.entrypoints as ep
        from numba.core.dispatcher import Dispatcher
        compiled = [f"{n}.{k}" for n, mod in list(sys.modules.items()) if n.startswith("auvtrack")
                    for k, v in vars(mod).items() if isinstance(v, Dispatcher) and v.signatures]
        print(ep._already_initialized, compiled)
        """)
    p = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                       timeout=600)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "False []"


# --- 3. long paths ------------------------------------------------------------------------

@pytest.mark.parametrize("far", ["1e12", "1e7"])
def test_very_long_path_is_drawn_bounded(capsys, tmp_path, far):
    """A 1e12 L leg formerly tried to allocate 146 TiB for its drawn polyline."""
    code, out, err = cli(capsys, "run", "--scenario", "path-straight-los", "--set",
                         f"reference.waypoints=[[0,0],[{far},0]]", "--set", "settings.t_final=5",
                         "--out", tmp_path / "o", "--animate", tmp_path / "a.gif", "--json")
    assert code == 0 and not err
    assert finite_json(out)["scenario"] == "path-straight-los"
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == [
        "figure.png", "metrics.json", "timeseries.csv"]
    assert (tmp_path / "a.gif").stat().st_size > 0


def test_polyline_size_is_bounded():
    from auvtrack.control.guidance import MAX_DRAWN_POINTS, Path as GuidedPath

    p = GuidedPath(waypoints=((0.0, 0.0), (1e12, 0.0)), guidance="los")
    line = p.polyline()
    assert len(line) == MAX_DRAWN_POINTS
    assert line[0] == pytest.approx([0.0, 0.0]) and line[-1] == pytest.approx([1e12, 0.0])


def test_lawnmower_with_very_long_legs_is_a_path(capsys, tmp_path):
    """leg_length = 1e12 was refused as 'waypoints coincide' (6 L apart at x = 1e12 L)."""
    code, out, err = cli(capsys, "run", "--scenario", "path-lawnmower-ilos", "--set",
                         "reference.pattern.leg_length=1e12", "--set", "settings.t_final=2",
                         "--json")
    assert code == 0 and not err
    finite_json(out)


def test_path_whose_length_overflows_is_one_line(capsys):
    code, out, err = cli(capsys, "run", "--scenario", "path-straight-los", "--set",
                         "reference.waypoints=[[-1.5e308,0],[1.5e308,0]]")
    one_line_error(code, err)


# --- 6. output paths checked against each other before work ----------------------------------

def test_run_that_cannot_be_animated_writes_nothing(capsys, laws):
    """A law commanding 1e300 deg ends the run at t = 0: formerly o/ was written, then the
    animation failed blaming save_every."""
    code, out, err = cli(capsys, *RUN, "--python-law", "laws.py:big", "--out", "o",
                         "--animate", "a.gif")
    line = one_line_error(code, err, "before its first saved sample", "nothing was written")
    assert "save_every" not in line
    assert not (laws / "o").exists() and not (laws / "a.gif").exists()
    assert not [p for p in laws.iterdir() if p.name.startswith(".")]


def test_out_and_animate_the_same_path(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = cli(capsys, *RUN, "--out", "o.gif", "--animate", "o.gif")
    one_line_error(code, err, "--animate o.gif")
    assert list(tmp_path.iterdir()) == []
    code, out, err = cli(capsys, *RUN, "--out", "o", "--animate", "o/a.gif")
    one_line_error(code, err, "inside it")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("out", ["", "."])
def test_out_current_directory_is_refused(capsys, tmp_path, monkeypatch, out):
    """--out "" was taken as the current directory, which was then swapped out."""
    here = tmp_path / "here"
    here.mkdir()
    monkeypatch.chdir(here)
    code, _, err = cli(capsys, *RUN, "--out", out)
    one_line_error(code, err, "current directory")
    assert here.is_dir() and list(here.iterdir()) == [] and Path.cwd() == here


# --- 7. output folders replaced whole ----------------------------------------------------------

def test_maneuver_out_refuses_a_folder_of_other_files(capsys, tmp_path):
    folder = tmp_path / "o"
    folder.mkdir()
    (folder / "notes.txt").write_text("mine")
    code, out, err = cli(capsys, "maneuver", "zigzag", "--out", folder)
    one_line_error(code, err, "notes.txt")
    assert [p.name for p in folder.iterdir()] == ["notes.txt"]


def test_maneuver_out_is_one_result_set(capsys, tmp_path):
    folder = tmp_path / "o"
    assert cli(capsys, "maneuver", "zigzag", "--out", folder)[0] == 0
    first = json.loads((folder / "maneuver.json").read_text())
    assert cli(capsys, "maneuver", "turning-circle", "--out", folder)[0] == 0
    second = finite_json((folder / "maneuver.json").read_text())
    assert first["maneuver"] == "zigzag" and second["maneuver"] == "turning-circle"
    assert sorted(p.name for p in folder.iterdir()) == ["figure.png", "maneuver.csv",
                                                        "maneuver.json"]
    assert [p.name for p in tmp_path.iterdir()] == ["o"]  # no staging folder left


def test_killed_swap_is_rolled_back_or_completed_at_the_next_start(capsys, tmp_path):
    """A SIGKILL between the two renames left out/ missing and the old set hidden in
    .out.*.old/: the next start puts it back (then replaces it whole) and cleans up."""
    old = tmp_path / ".o.abc123.old" / "o"
    old.mkdir(parents=True)
    (old / "metrics.json").write_text("{}")
    (tmp_path / ".o.def456.part").mkdir()  # a staging folder of the killed process
    code, out, err = cli(capsys, *RUN, "--out", tmp_path / "o")
    assert code == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]
    assert finite_json((tmp_path / "o" / "metrics.json").read_text())["scenario"] == "seed-ct"


def test_recover_result_set_rolls_back_without_a_new_set(tmp_path):
    from auvtrack.config.files import recover_result_set

    old = tmp_path / ".o.abc123.old" / "o"
    old.mkdir(parents=True)
    (old / "a.csv").write_text("x\n")
    recover_result_set(tmp_path / "o")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]
    assert (tmp_path / "o" / "a.csv").read_text() == "x\n"


def test_sweep_no_progress_is_silent_and_whole(capsys, tmp_path):
    code, out, err = cli(capsys, "sweep", "--scenario", "seed-ct", "--set",
                         "settings.t_final=1", "--x", "controller.lambda=2:6:3", "--out",
                         tmp_path / "s", "--no-progress")
    assert code == 0 and err == []
    assert sorted(p.name for p in (tmp_path / "s").iterdir()) == ["heatmap.png", "sweep.csv",
                                                                  "sweep.nc"]
    assert [p.name for p in tmp_path.iterdir()] == ["s"]


# --- 9. Gymnasium ----------------------------------------------------------------------------

gymnasium = pytest.importorskip("gymnasium")


@pytest.fixture(scope="module")
def envs():
    from auvtrack.envs import TrackingEnv, TrackingVectorEnv

    vec = TrackingVectorEnv(2, workers=1)
    sync = gymnasium.vector.SyncVectorEnv([lambda: TrackingEnv() for _ in range(2)])
    return vec, sync


@pytest.mark.parametrize("bad", [[np.nan, 0.0], [0.0, np.nan]])
def test_nan_action_is_refused_by_both_envs(envs, bad):
    """Formerly the vector env gave rudder 0 and the best possible reward, -0.0."""
    vec, sync = envs
    actions = np.array([[0.1, 0.0], bad])
    for env in (vec, sync):
        env.reset(seed=5)
        with pytest.raises(ValueError, match="NaN"):
            env.step(actions)


def test_infinite_action_is_a_full_rudder_in_both_envs(envs):
    vec, sync = envs
    actions = np.array([[np.inf, -np.inf], [0.3, -np.inf]])
    clipped = np.clip(actions, -1.0, 1.0)
    a, b, c = (env.reset(seed=9)[0] for env in (vec, sync, sync))
    got = vec.step(actions)
    want = sync.step(actions)
    sync.reset(seed=9)
    same = sync.step(clipped)
    for x, y, z in zip(got[:4], want[:4], same[:4]):
        np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(y, z)
    assert np.all(np.isfinite(got[1])) and np.all(got[1] < 0)


def test_seeds_refused_alike(envs):
    vec, sync = envs
    for seed in (-1, [-1, 0], [0, -1]):
        for env in (vec, sync):
            with pytest.raises(gymnasium.error.Error):
                env.reset(seed=seed)


def test_render_before_reset_and_workers():
    from auvtrack.envs import TrackingEnv, TrackingVectorEnv

    env = TrackingEnv(render_mode="rgb_array")
    with pytest.raises(gymnasium.error.ResetNeeded):
        env.render()
    for workers in (1.5, True, "2"):
        with pytest.raises(ValueError, match="workers"):
            TrackingVectorEnv(2, workers=workers)


@pytest.mark.parametrize("weight", [1e308, 1e300])
def test_reward_weights_that_overflow_are_refused(weight):
    from auvtrack.envs import TrackingEnv
    from auvtrack.schema import ConfigError

    with pytest.raises(ConfigError, match="reward weights are too large"):
        TrackingEnv(reward={"weight_y": weight})


def test_large_reward_weights_give_finite_rewards():
    """The largest weights accepted: every reward finite and negative, never -0.0."""
    from auvtrack.envs import TrackingEnv

    env = TrackingEnv(reward={"weight_y": 1e290, "weight_psi": 1e290})
    env.reset(seed=1)
    for _ in range(5):
        _, r, term, trunc, _ = env.step(np.array([1.0, -1.0]))
        assert math.isfinite(r) and r < 0


# --- lesser items ----------------------------------------------------------------------------

def test_feasibility_reports_the_window_it_used(capsys):
    """--window 1e308 is capped at t_final (30 T for seed-ct), and says so."""
    code, out, err = cli(capsys, "feasibility", "--scenario", "seed-ct", "--window", "1e308",
                         "--json")
    assert code == 0
    assert finite_json(out)["transient_window_T"] == 30.0


def test_entry_point_with_an_empty_value_is_named(capsys, tmp_path, monkeypatch):
    """An installed package registering ``blank =`` formerly gave "got 'blank'"."""
    info = tmp_path / "broken_laws-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: broken-laws\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[auvtrack.controllers]\nblank = \n")
    monkeypatch.syspath_prepend(str(tmp_path))
    code, out, err = cli(capsys, "run", "--scenario", "seed-ct", "--set",
                         'controller={kind = "blank"}')
    one_line_error(code, err, "entry point 'blank'", "package.module:Class")


def test_a_package_with_broken_entry_point_metadata_breaks_nothing(tmp_path):
    """A non-UTF-8 entry_points.txt of any installed package formerly broke every command
    (numba's entry-point scan at a compile during import): now one warning line."""
    info = tmp_path / "bad_pkg-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: bad-pkg\nVersion: 0.1\n")
    (info / "entry_points.txt").write_bytes(b"[numba_extensions]\ninit = caf\xe9:x\n")
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    p = subprocess.run([AUVTRACK, "maneuver", "zigzag", "--json"], capture_output=True,
                       text=True, timeout=600, env=env)
    lines = [ln for ln in p.stderr.splitlines() if not ln.startswith(NOTICES)]
    assert p.returncode == 0, p.stderr
    assert finite_json(p.stdout)["maneuver"] == "zigzag"
    assert len(lines) == 1 and lines[0].startswith("auvtrack: warning: numba could not read")


# --- the remaining items ------------------------------------------------------------------------

CAMPAIGN = """\
name = "grow"
scenario = "seed-ct"
set = ["settings.t_final=1"]
runs = 8
seed = 3
chunk_runs = 8
series_interval_T = 0.5

[uncertain]
u = {dist = "uniform", low = 0.8, high = 1.2}
initial.psi_deg = {dist = "normal", mean = 20.0, std = 5.0}
"""
FINAL = ("aggregate.json", "figure.png", "results.nc", "summary.csv",
         "summary.csv-metadata.json")
# a montecarlo killed (SIGKILL, no clean-up) while it writes its final files: at the write of
# results.nc of all the runs, or (where renameat2 cannot swap) between the two renames
KILLED_MONTECARLO = """\
import os, signal, sys
import xarray as xr
from auvtrack.cli import main
from auvtrack.config import files

def kill():
    os.kill(os.getpid(), signal.SIGKILL)

if sys.argv[1] == "results":
    to_netcdf = xr.Dataset.to_netcdf
    def killed_at_the_combined_results(self, *args, **kwargs):
        if self.sizes.get("run") == int(sys.argv[3]):
            kill()
        return to_netcdf(self, *args, **kwargs)
    xr.Dataset.to_netcdf = killed_at_the_combined_results
else:
    files.exchange = lambda a, b: False
    rename = os.rename
    def killed_between_the_renames(a, b):
        if str(b) == sys.argv[2]:
            kill()
        rename(a, b)
    os.rename = killed_between_the_renames
main(["montecarlo", "spec.toml", "--out", sys.argv[2], "--runs", sys.argv[3], "--no-progress"])
"""


def _final_set(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.name in FINAL}


def test_growing_a_campaign_swaps_its_final_set_in_at_once(capsys, tmp_path, monkeypatch):
    """--runs 8 then --runs 9 into the same folder formerly deleted the five final files
    and wrote them one by one. Now, at the one step that swaps them (RENAME_EXCHANGE), the
    folder still holds the whole old set and the staging folder the whole new one."""
    from auvtrack.config import files

    monkeypatch.chdir(tmp_path)
    (tmp_path / "spec.toml").write_text(CAMPAIGN)
    out = tmp_path / "d"
    assert cli(capsys, "montecarlo", "spec.toml", "--out", out, "--no-progress")[0] == 0
    old, seen, exchange = _final_set(out), [], files.exchange

    def watched(a, b):
        seen.append((_final_set(Path(b)), _final_set(Path(a)),
                     sorted(p.name for p in (Path(a) / "chunks").iterdir())))
        return exchange(a, b)

    monkeypatch.setattr(files, "exchange", watched)
    code, stdout, err = cli(capsys, "montecarlo", "spec.toml", "--out", out, "--runs", "9",
                            "--no-progress")
    assert code == 0 and "computed 1 chunks, reused 1" in stdout
    ((before, staged, chunks),) = seen
    assert before == old and sorted(staged) == sorted(FINAL) and staged == _final_set(out)
    assert staged["summary.csv"].decode().count("\n") == 1 + 9  # the header and 9 runs
    assert chunks == sorted(p.name for p in (out / "chunks").iterdir()) and len(chunks) == 4
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d", "spec.toml"]  # nothing left


@pytest.mark.slow  # a subprocess that imports and loads everything (10-15 s)
@pytest.mark.parametrize("point", ["results", "renames"])
def test_growing_a_campaign_killed_at_its_final_write_keeps_one_set(capsys, tmp_path,
                                                                    monkeypatch, point):
    """--runs 8 then --runs 9 into the same folder formerly deleted the five final files
    and wrote them one by one: a kill in between left a 9-run summary.csv beside no
    results.nc. Now the old set stays whole (or is put back at the next start)."""
    from auvtrack.campaign.chunks import code_fingerprint

    code_fingerprint.cache_clear()  # of the source as it is now, as the subprocess reads it
    monkeypatch.chdir(tmp_path)
    (tmp_path / "spec.toml").write_text(CAMPAIGN)
    out, grown = tmp_path / "d", tmp_path / "grown"
    assert cli(capsys, "montecarlo", "spec.toml", "--out", out, "--no-progress")[0] == 0
    old = _final_set(out)
    assert sorted(old) == sorted(FINAL)
    # the 9th run's chunk computed here (the same campaign): the killed process only writes
    assert cli(capsys, "montecarlo", "spec.toml", "--out", grown, "--runs", "9",
               "--no-progress")[0] == 0
    for chunk in (grown / "chunks").glob("runs-0000008-0000009.nc*"):
        (out / "chunks" / chunk.name).write_bytes(chunk.read_bytes())
    p = subprocess.run([sys.executable, "-c", KILLED_MONTECARLO, point, str(out), "9"],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == -9, p.stderr
    if point == "renames":  # out/ moved aside whole, the new set not yet in its place
        assert not out.exists()
        (aside,) = tmp_path.glob(".d.*.old/d")
        assert _final_set(aside) == old
    else:
        assert _final_set(out) == old
    code, stdout, err = cli(capsys, "montecarlo", "spec.toml", "--out", out, "--runs", "9",
                            "--no-progress")
    assert code == 0 and "computed 0 chunks, reused 2" in stdout
    assert _final_set(out) == _final_set(grown)  # the whole new set
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d", "grown", "spec.toml"]


def _finite_outputs(code, out, err, folder: Path | None):
    """Exit 0 with nothing on stderr and finite outputs, or one line and exit 2."""
    if code == 2:
        one_line_error(code, err)
        return
    assert code == 0 and err == [], err
    if folder is None:
        finite_json(out)
        return
    finite_json((folder / "metrics.json").read_text())
    cells = (folder / "timeseries.csv").read_text().lower().replace("\n", ",").split(",")
    assert not {"nan", "inf", "-inf"} & set(cells)


@pytest.mark.parametrize("scenario,assignment", [
    ("seed-ct", "controller.lambda=[5,1e308]"),
    ("seed-ct", "controller.lambda=[1e12,1e12]"),
    ("seed-ct", "coefficients.N_r=-1e12"),
    ("baseline-lqr", "controller.r=[1e-300,1e-300]"),
    ("physical-ct-current", "current.speed_U=1e12"),
])
def test_huge_and_tiny_numbers_are_one_line_or_finite(capsys, tmp_path, scenario, assignment):
    run = ("run", "--scenario", scenario, "--set", assignment, "--set", "settings.t_final=0.3")
    _finite_outputs(*cli(capsys, *run, "--json"), None)
    _finite_outputs(*cli(capsys, *run, "--out", tmp_path / "o"), tmp_path / "o")


def test_lqr_with_a_vanishing_weight_prints_no_numpy_warning(capsys):
    """q_y = 1e-300 made scipy's matrix balancing add "invalid value encountered in cast"
    on stderr. The y gain goes as √q_y (5e-14 at q_y = 1e-30, balanced without a warning):
    both runs are that of a vanishing y weight."""
    run = ("run", "--scenario", "baseline-lqr", "--set", "settings.t_final=0.3", "--json",
           "--set")
    code, out, err = cli(capsys, *run, "controller.q=[1e-300,1,0,0]")
    assert code == 0 and err == [], err
    tiny = finite_json(out)
    code, out, err = cli(capsys, *run, "controller.q=[1e-30,1,0,0]")
    assert code == 0 and err == [], err
    zero = finite_json(out)
    for name in ("rms_error_y_L", "rms_error_psi_deg", "max_abs_rudder_cmd_deg"):
        assert tiny[name] == pytest.approx(zero[name], rel=1e-9)


def _nmpc_file(tmp_path, period: str, t_final: str) -> Path:
    from auvtrack.config.scenarios import nmpc_builtin_path

    text = nmpc_builtin_path("baseline-nmpc").read_text()
    text = re.sub(r"(?m)^control_period = \S+", f"control_period = {period}", text)
    text = re.sub(r"(?m)^t_final = \S+", f"t_final = {t_final}", text)
    path = tmp_path / f"nmpc-{period}.toml"
    path.write_text(text)
    return path


NMPC_NOTICES = (*NOTICES, "auvtrack: building the NMPC solver")  # shown when it is slow


def test_nmpc_control_period_beyond_a_stable_rk4_step_is_one_line(capfd, tmp_path):
    """control_period = 1e12 T exited 0 after 49 CasADi warning lines (NaN predictions,
    printed by CasADi itself: capfd reads the process's stderr)."""
    code = main(["nmpc", "--scenario", str(_nmpc_file(tmp_path, "1e12", "2.4")), "--json"])
    cap = capfd.readouterr()
    lines = [ln for ln in cap.err.splitlines() if not ln.startswith(NMPC_NOTICES)]
    one_line_error(code, lines, "control_period / substeps = 5e+11 T", "RK4", "substeps")
    assert cap.out == ""
    # 2.4 T in 2 substeps: |λ| h = 2.14 /T x 1.2 T = 2.57, inside RK4's stability region
    code = main(["nmpc", "--scenario", str(_nmpc_file(tmp_path, "2.4", "2.4")), "--json"])
    cap = capfd.readouterr()
    lines = [ln for ln in cap.err.splitlines() if not ln.startswith(NMPC_NOTICES)]
    assert code == 0 and lines == [], lines
    record = finite_json(cap.out)
    assert record["solves"] == 1 and record["verdict"] == "stable"


def test_time_stretch_of_a_fast_reference_is_bounded_and_scale_invariant(capsys):
    """shaping = "both" on ω = 180 rad/T took 35 s to load, a feasibility call 111 s. A
    stretch s of ω over [0, t] is the stretch s/2 of ω/2 over [0, 2t] (the same content):
    the searched stretches agree to the bisection's tolerance."""
    def stretch(omega, t_final):
        code, out, err = cli(capsys, "feasibility", "--scenario", "seed-ct", "--set",
                             f"omega={omega}", "--set", f"settings.t_final={t_final}", "--json")
        assert code == 0 and err == [], err
        return finite_json(out)["time_scale"]

    fast = stretch(180, 1)
    assert fast > 100 and fast == pytest.approx(2 * stretch(90, 2), rel=1e-9)
    code, out, err = cli(capsys, "feasibility", "--scenario", "seed-ct", "--set",
                         'reference.shaping="both"', "--set", "omega=180", "--set",
                         "settings.t_final=1", "--json")
    assert code == 0 and err == [], err
    shaped = finite_json(out)
    assert shaped["trajectory_max_rudder_deg"] <= 30 * 0.9 * (1 + 1e-9)  # the 10 % margin
    assert shaped["trajectory_within_limit"]


def test_a_shaping_search_too_large_stops_with_one_line(capsys, monkeypatch):
    """The search draws at most SEARCH_SAMPLES samples of the demand (lowered here so that
    the test is quick): then one line says which search stopped, and why."""
    from auvtrack.model import shaping

    monkeypatch.setattr(shaping, "SEARCH_SAMPLES", 500_000)
    code, out, err = cli(capsys, "run", "--scenario", "seed-ct", "--set",
                         'reference.shaping="join"', "--set", "omega=180", "--json")
    one_line_error(code, err, 'reference.shaping = "join"', "searching a transition",
                   "stopped at 5e+05 samples", "180 rad/T", "settings.t_final")
    assert out == ""
