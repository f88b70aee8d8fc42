"""Property-based fuzz (hypothesis) of the surfaces of tests/test_hardening.py: vehicle
files, maneuver flags, path tables, what a plain-Python law returns or raises, and the
Gymnasium environments' actions. Every case gives exit status 0 with finite JSON on stdout,
or exit status 2 with one line on stderr; the vector environment does what gymnasium's
SyncVectorEnv over single environments does (the same ValueError, or the same numbers).

The default profile is short (a few examples per surface, under 30 s once compiled).
``AUVTRACK_FUZZ=long pytest -m slow tests/test_hardening_fuzz.py`` runs the long profile:
``AUVTRACK_FUZZ_EXAMPLES`` mutations per surface (default 2,000: 10,000 in all); with
``AUVTRACK_FUZZ_LOG=FILE`` every failing case is also appended to FILE as one JSON line.
"""
from __future__ import annotations

import json
import math
import os
import sys
import types

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings, strategies as st

from auvtrack.cli import main

LONG = os.environ.get("AUVTRACK_FUZZ") == "long"
EXAMPLES = int(os.environ.get("AUVTRACK_FUZZ_EXAMPLES", "2000")) if LONG else 12
PROFILE = settings(max_examples=EXAMPLES, deadline=None, derandomize=not LONG,
                   suppress_health_check=list(HealthCheck), database=None)
NOTICES = ("auvtrack: compiling", "auvtrack: simulating", "auvtrack: drawing")
LOG = os.environ.get("AUVTRACK_FUZZ_LOG")

pytestmark = [pytest.mark.slow] if LONG else []


def _failed(case, why: str):
    if LOG:
        with open(LOG, "a") as f:
            f.write(json.dumps({"case": repr(case)[:500], "why": why[:500]}) + "\n")
    pytest.fail(f"{why}: {case!r}"[:2000])


def check_cli(capsys, argv, case=None):
    """Run ``auvtrack ARGV --json``; fail on a traceback, a status other than 0 or 2, more
    than one line on stderr, stdout that is not JSON or holds inf/NaN."""
    case = case if case is not None else argv
    try:
        code = main([str(a) for a in argv] + ["--json"])
    except BaseException as e:  # noqa: BLE001 - any escape is a failing case
        capsys.readouterr()
        _failed(case, f"traceback: {type(e).__name__}: {e}")
    cap = capsys.readouterr()
    lines = [ln for ln in cap.err.splitlines() if not ln.startswith(NOTICES)]
    event(f"exit {code}")
    if code not in (0, 2):
        _failed(case, f"exit status {code}: {lines[:3]}")
    if len(lines) > 1:
        _failed(case, f"{len(lines)} lines on stderr: {lines[:3]}")
    if code == 2:
        if not (lines and lines[0].startswith("auvtrack: error: ")) or cap.out:
            _failed(case, f"exit 2 without one error line: {lines} {cap.out[:100]!r}")
        return None
    try:
        return json.loads(cap.out, parse_constant=lambda c: (_ for _ in ()).throw(
            ValueError(c)))
    except ValueError as e:
        _failed(case, f"--json output is not finite JSON ({e}): {cap.out[:200]!r}")


# --- strategies ---------------------------------------------------------------------------

EXTREME = [0.0, -0.0, 5e-324, -5e-324, 1e-310, 1e-200, 1e-12, 1e12, -1e12, 1e300, -1e300,
           1e308, -1e308, math.inf, -math.inf, math.nan]
numbers = st.one_of(st.sampled_from(EXTREME), st.floats(allow_nan=True, allow_infinity=True),
                    st.floats(-1.0, 1.0), st.integers(-10**20, 10**20))


def _toml(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if v != v else "inf" if v == math.inf else "-inf" if v == -math.inf \
            else repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    raise TypeError(v)


SEED_COEFFICIENTS = dict(m=0.0358, I_z=0.0022, x_G=0.0014, Y_vdot=-0.0343, Y_rdot=-0.00178,
                         N_vdot=-0.00178, N_rdot=-0.00047, Y_v=-0.107, Y_r=0.01187,
                         N_v=-0.00769, N_r=-0.0039, Y_delta_s=0.01241, Y_delta_b=0.01241,
                         N_delta_s=-0.0047, N_delta_b=0.0035, u=1.0)


@st.composite
def vehicle_files(draw):
    coefficients = dict(SEED_COEFFICIENTS)
    for name in draw(st.lists(st.sampled_from(sorted(coefficients)), max_size=4, unique=True)):
        coefficients[name] = draw(st.one_of(numbers, st.just(coefficients[name] * -1),
                                            st.text(max_size=3), st.booleans()))
    for name in draw(st.lists(st.sampled_from(sorted(coefficients)), max_size=2, unique=True)):
        del coefficients[name]
    top = {}
    if draw(st.booleans()):
        top["name"] = draw(st.sampled_from(["fuzz", "", "a b", "ünï"]))
    unit = draw(st.sampled_from(["deg", "rad", None, "grad"]))
    if unit is not None:
        top["rudder_unit"] = unit
    if draw(st.booleans()):
        top["rudders"] = draw(st.sampled_from(["stern", "stern and bow", "bow"]))
    if draw(st.booleans()):
        top["length_m"] = draw(numbers)
    text = "".join(f"{k} = {_toml(v)}\n" for k, v in top.items())
    if draw(st.integers(0, 5)):  # mostly a [coefficients] table
        text += "[coefficients]\n" + "".join(f"{k} = {_toml(v)}\n"
                                             for k, v in coefficients.items())
    return text


@pytest.fixture
def folder(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


@PROFILE
@given(text=vehicle_files(), kind=st.sampled_from(["turning-circle", "zigzag"]))
def test_fuzz_vehicle_files(capsys, folder, text, kind):
    f = folder / "fuzz-vehicle.toml"
    f.write_text(text)
    check_cli(capsys, ["maneuver", kind, "--vehicle", f], case=text)


@PROFILE
@given(kind=st.sampled_from(["turning-circle", "zigzag"]),
       rudder=st.one_of(numbers, st.floats(-90, 90)),
       switch=st.one_of(st.none(), st.none(), st.floats(0, 180), numbers),
       rudders=st.sampled_from(["stern", "bow", "both"]),
       drag=st.sampled_from(["vehicle", "on", "off"]),
       vehicle=st.sampled_from(["seed", "seed-physical", "nps-auv-ii"]),
       current=st.one_of(st.none(), st.none(), st.floats(-1, 1), numbers))
def test_fuzz_maneuver_flags(capsys, kind, rudder, switch, rudders, drag, vehicle, current):
    argv = ["maneuver", kind, f"--rudder-deg={rudder!r}", "--rudders", rudders, "--drag", drag,
            "--vehicle", vehicle]
    if switch is not None:
        argv.append(f"--switch-deg={switch!r}")
    if current is not None:
        argv += ["--set", f"current.speed_U={_toml(current)}"]
    check_cli(capsys, argv)


@PROFILE
@given(points=st.lists(st.lists(st.one_of(st.floats(-100, 100), st.floats(-100, 100), numbers),
                               min_size=2, max_size=2), min_size=1, max_size=5),
       lookahead=st.one_of(st.none(), st.none(), numbers),
       fillet=st.one_of(st.none(), st.none(), st.floats(0, 5), numbers),
       guidance=st.sampled_from(["los", "ilos", "tangent"]),
       leg=st.one_of(st.none(), st.none(), st.none(), numbers))
def test_fuzz_path_tables(capsys, points, lookahead, fillet, guidance, leg):
    if leg is not None:
        argv = ["run", "--scenario", "path-lawnmower-ilos", "--set",
                f"reference.pattern.leg_length={_toml(leg)}"]
    else:
        argv = ["run", "--scenario", "path-straight-los", "--set",
                f"reference.waypoints={_toml(points)}", "--set",
                f"reference.guidance={guidance}"]
    argv += ["--set", "settings.t_final=1"]
    if lookahead is not None:
        argv += ["--set", f"reference.lookahead={_toml(lookahead)}"]
    if fillet is not None:
        argv += ["--set", f"reference.fillet_radius={_toml(fillet)}"]
    check_cli(capsys, argv)


class Custom(BaseException):
    pass


RAISES = [ValueError("bad"), RuntimeError(""), ZeroDivisionError(), GeneratorExit("x"),
          Custom("boom"), SystemExit(0), SystemExit(3), SystemExit("text"), SystemExit(None),
          StopIteration(), RecursionError(), MemoryError(), OverflowError()]
returns = st.one_of(
    st.tuples(numbers, numbers), st.lists(numbers, max_size=4),
    st.tuples(st.sampled_from(["1", "x", b"2", None, True, False, 10**400, -10**400, 1j,
                               [1.0], ()]), numbers),
    st.builds(lambda a, b: np.array([a, b]), numbers, numbers),
    st.sampled_from([None, 1.0, "1,2", {"a": 1}, np.zeros((2, 1)), np.array(["1", "2"]),
                     np.array([True, False]), (np.float32(1), np.int64(2)),
                     (np.array(1.0), np.array(2.0)), range(2)]))


@PROFILE
@given(value=returns, raises=st.one_of(st.none(), st.sampled_from(RAISES)),
       at_call=st.integers(0, 3), where=st.sampled_from(["call", "reset", "factory"]))
def test_fuzz_python_law_returns_and_raises(capsys, value, raises, at_call, where):
    calls = [0]

    def law(t, m, r, a):
        calls[0] += 1
        if raises is not None and where == "call" and calls[0] > at_call:
            raise raises
        return value if calls[0] > at_call else (0.0, 0.0)

    class WithReset:
        def reset(self, scenario):
            if raises is not None:
                raise raises

        def __call__(self, t, m, r, a):
            return law(t, m, r, a)

    def factory():
        if raises is not None:
            raise raises
        return law

    module = types.ModuleType("auvtrack_fuzz_law")
    module.law = {"call": law, "reset": WithReset(), "factory": factory}[where]
    sys.modules[module.__name__] = module
    try:
        check_cli(capsys, ["run", "--scenario", "seed-ct", "--set", "settings.t_final=0.3",
                           "--python-law", f"{module.__name__}:law"],
                  case=(value, raises, at_call, where))
    finally:
        sys.modules.pop(module.__name__, None)


@pytest.fixture(scope="module")
def env_pair():
    gymnasium = pytest.importorskip("gymnasium")
    from auvtrack.envs import TrackingEnv, TrackingVectorEnv

    return (TrackingVectorEnv(2, workers=1),
            gymnasium.vector.SyncVectorEnv([lambda: TrackingEnv() for _ in range(2)]))


@PROFILE
@given(actions=st.lists(st.lists(st.lists(numbers, min_size=2, max_size=2), min_size=2,
                                 max_size=2), min_size=1, max_size=4),
       seed=st.integers(0, 2**31))
def test_fuzz_env_actions(env_pair, actions, seed):
    """Both environments refuse NaN alike and agree bit for bit on everything else; every
    reward is finite."""
    vec, sync = env_pair
    vec.reset(seed=seed)
    sync.reset(seed=seed)
    for a in actions:
        a = np.array(a, dtype=float)
        try:
            got = vec.step(a)
        except ValueError as e:
            got = f"refused ({'NaN' in str(e)})"
        try:
            want = sync.step(a)
        except ValueError:
            want = f"refused ({bool(np.isnan(a).any())})"
        if isinstance(got, str) or isinstance(want, str):
            if got != want:
                _failed(a.tolist(), f"vector {str(got)[:80]} vs sync {str(want)[:80]}")
            vec.reset(seed=seed)
            sync.reset(seed=seed)
            continue
        for x, y in zip(got[:4], want[:4]):
            if not np.array_equal(x, y):
                _failed(a.tolist(), "the vector env differs from SyncVectorEnv")
        if not np.all(np.isfinite(got[1])):
            _failed(a.tolist(), f"non-finite reward {got[1]}")
        if np.any(got[2] | got[3]):
            vec.reset(seed=seed)
            sync.reset(seed=seed)
