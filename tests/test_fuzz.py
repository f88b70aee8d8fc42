"""Property-based tests (hypothesis) of the command line on any input.

Random mutations of the shipped scenario files and campaign specs, and random ``--set``
values, give either one clean error line with exit status 2 and nothing written, or a run
whose outputs hold only finite numbers (or an explicit null beside the verdict); warnings
are printed once each, and never beside an error. The default profile is short (runs of
at most 0.5 T); ``pytest -m slow tests/test_fuzz.py`` runs the long profile, of
``AUVTRACK_FUZZ_EXAMPLES`` examples per test (default 10,000; a tenth of that for campaign
specs, which run a campaign each), so the three tests draw about 21,000 mutations by default.
"""
from __future__ import annotations

import contextlib
import copy
import io
import json
import math
import os
import tempfile
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from auvtrack.cli import main
from auvtrack.config.scenarios import builtin_dir, builtin_names

SHORT = dict(deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
FAST = settings(max_examples=30, **SHORT)
LONG_EXAMPLES = int(os.environ.get("AUVTRACK_FUZZ_EXAMPLES", "10000"))
LONG = settings(max_examples=LONG_EXAMPLES, **SHORT)
SPECS = sorted((Path(builtin_dir()).parent / "specs").glob("*.toml"))
MAX_STEPS = 5000  # longer runs are validated, not simulated (the default run stays short)


# --- a TOML writer for any mapping (inline tables throughout) ------------------------------

def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if v != v else ("inf" if v == math.inf else "-inf" if v == -math.inf
                                     else repr(v))
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def to_toml(data: dict) -> str:
    return "".join(f"{json.dumps(k)} = {_toml_value(v)}\n" for k, v in data.items())


# --- strategies ---------------------------------------------------------------------------

HUGE = [1e308, -1e308, 1e300, 1e13, 1e12, -1e12, 1e-308, 5e-324, 0.0, -0.0, 1e9, 90.0,
        2**63, 2**64, -2**70, 10**30]
values = st.one_of(
    st.sampled_from(HUGE),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-2**70, max_value=2**70),
    st.text(max_size=6), st.booleans(),
    st.lists(st.floats(-1e3, 1e3), max_size=3),
    st.dictionaries(st.text(max_size=3), st.integers(-5, 5), max_size=2),
    st.sampled_from([[], {}, [{}], "computed_torque", "sliding", "adaptive", "sines",
                     "waypoints", "bow", "inf"]),
)


def leaves(node, prefix=()):
    """Every path into a nested mapping/list (containers too)."""
    out = [prefix] if prefix else []
    items = node.items() if isinstance(node, dict) else enumerate(node) \
        if isinstance(node, list) else ()
    for k, v in items:
        out += leaves(v, (*prefix, k))
    return out


def _parent(data, path):
    node = data
    for k in path[:-1]:
        node = node[k]
    return node


@st.composite
def mutated(draw, base: dict):
    """``base`` with one to three random edits: a value replaced, a key removed or added."""
    data = json.loads(json.dumps(base))  # a deep copy (TOML values are JSON values, but inf)
    for _ in range(draw(st.integers(1, 3))):
        paths = leaves(data)
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = _parent(data, path)
        action = draw(st.sampled_from(["set", "set", "set", "delete", "add"]))
        if action == "set":  # a copy: sampled lists and tables are shared between examples
            parent[path[-1]] = copy.deepcopy(draw(values))
        elif action == "delete":
            del parent[path[-1]]
        elif isinstance(parent, dict):
            parent[draw(st.sampled_from(["kind", "dist", "extra", "dt", "0", "lambda"]))] = \
                copy.deepcopy(draw(values))
    return data


def _load_toml(path) -> dict:
    # inf is no JSON value: the copy in ``mutated`` keeps it as a float through json's "Infinity"
    return tomllib.loads(Path(path).read_text())


def _short(data: dict) -> dict:
    """The scenario with a short run, unless the mutation itself set the settings."""
    data = json.loads(json.dumps(data))
    settings_ = data.setdefault("settings", {})
    if isinstance(settings_, dict):
        settings_.setdefault("dt", 0.01)
        settings_["t_final"] = 0.5
        settings_["dt"] = 0.01
        settings_.pop("save_every", None)
    return data


SCENARIOS = {n: _short(_load_toml(Path(builtin_dir()) / f"{n}.toml")) for n in builtin_names()}


# --- the property -------------------------------------------------------------------------

def cli(argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


def strict_json(text: str):
    def refuse(name):
        raise AssertionError(f"non-finite {name} in JSON output")
    return json.loads(text, parse_constant=refuse)


def finite_numbers(value) -> bool:
    if isinstance(value, dict):
        return all(finite_numbers(v) for v in value.values())
    if isinstance(value, list):
        return all(finite_numbers(v) for v in value)
    return not isinstance(value, float) or math.isfinite(value)


def assert_clean(code: int, out: str, err: str, folder: Path | None = None) -> None:
    lines = err.splitlines()
    assert "Traceback" not in err
    if code == 2:
        assert len(lines) == 1 and lines[0].startswith("auvtrack: error: "), err
        assert not out
        if folder is not None:
            assert not folder.exists(), "an error left output behind"
        return
    assert code == 0, (code, err)
    warnings_ = [ln for ln in lines if ln.startswith("auvtrack: warning: ")]
    assert len(warnings_) == len(set(warnings_)), "a warning was printed twice"
    assert not [ln for ln in lines if ln.startswith("auvtrack: error")]


def too_long(path: Path, extra=()) -> bool:
    """Whether a valid scenario would run longer than the fuzz allows (then only its
    validation is checked)."""
    from auvtrack.schema import ConfigError
    from auvtrack.config.scenarios import load_scenario
    try:
        with contextlib.redirect_stderr(io.StringIO()):
            import warnings
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                sc = load_scenario(str(path), list(extra))
    except ConfigError:
        return False
    return sc.settings.n_steps > MAX_STEPS


def check_run(text: str, extra=()) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "s.toml"
        f.write_text(text, encoding="utf-8", errors="surrogatepass")
        if too_long(f, extra):
            return  # valid, and checked so; too long to simulate here
        code, out, err = cli(["run", "--scenario", str(f), *extra, "--json"])
        assert_clean(code, out, err)
        if code == 0:
            assert finite_numbers(strict_json(out))


@pytest.mark.parametrize("profile", [pytest.param(FAST, id="short"),
                                     pytest.param(LONG, id="long", marks=pytest.mark.slow)])
def test_mutated_scenario_files(profile):
    @profile
    @given(st.data())
    def prop(data):
        name = data.draw(st.sampled_from(sorted(SCENARIOS)))
        check_run(to_toml(data.draw(mutated(SCENARIOS[name]))))
    prop()


KEYS = ["settings.t_final", "settings.dt", "settings.save_every", "settings.control_period",
        "initial.y", "initial.psi_deg", "initial.v", "controller.kind", "controller.lambda",
        "controller.lambda.0", "reference.kind", "reference.y.0.omega", "omega", "u",
        "coefficients.Y_v", "disturbances.0.fraction", "disturbance.t_end", "rudders.limit_deg",
        "noise.y", "noise.seed", "variations.0.relative_amplitude", "vehicle", "name", "x..y",
        "controller.design.u", "settings.max_rudder_deg"]
TEXTS = st.one_of(
    st.sampled_from(["1e308", "-1e308", "1e300", "1e-308", "inf", "nan", "-inf",
                     "100000000000000000000", "[]", "{a=1}", "[1, 2, 3]", '"x"', "true", "",
                     "90", "0", "-1", "1e12", "sliding", "waypoints"]),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-2**70, 2**70).map(str), st.text(max_size=6))


@pytest.mark.parametrize("profile", [pytest.param(FAST, id="short"),
                                     pytest.param(LONG, id="long", marks=pytest.mark.slow)])
def test_random_set_values(profile):
    @profile
    @given(st.sampled_from(sorted(SCENARIOS)), st.lists(st.tuples(st.sampled_from(KEYS), TEXTS),
                                                        min_size=1, max_size=2))
    def prop(name, sets):
        extra = [a for k, v in sets for a in ("--set", f"{k}={v}")]
        check_run(to_toml(SCENARIOS[name]), extra)
    prop()


def _spec(path: Path) -> dict:
    data = _load_toml(path)
    data["runs"], data["chunk_runs"] = 3, 3
    data["set"] = ["settings.t_final=0.5", "settings.dt=0.01"]
    data["series_interval_T"] = 0.1
    return data


SPEC_DATA = {p.stem: _spec(p) for p in SPECS}


@pytest.mark.parametrize("profile", [
    pytest.param(settings(max_examples=6, **SHORT), id="short"),
    pytest.param(settings(max_examples=max(1, LONG_EXAMPLES // 10), **SHORT), id="long",
                 marks=pytest.mark.slow)])
def test_mutated_campaign_specs(profile):
    @profile
    @given(st.data())
    def prop(data):
        name = data.draw(st.sampled_from(sorted(SPEC_DATA)))
        spec = data.draw(mutated(SPEC_DATA[name]))
        for key in ("runs", "chunk_runs"):  # how much work is not what is fuzzed here
            if isinstance(spec.get(key), int) and not isinstance(spec[key], bool):
                spec[key] = max(-3, min(spec[key], 3))
        with tempfile.TemporaryDirectory() as tmp:
            f, out = Path(tmp) / "spec.toml", Path(tmp) / "mc"
            f.write_text(to_toml(spec), encoding="utf-8", errors="surrogatepass")
            code, stdout, err = cli(["montecarlo", str(f), "--out", str(out), "--no-progress",
                                     "--workers", "1"])
            assert_clean(code, stdout, err, out)
            if code == 0:
                assert finite_numbers(strict_json((out / "aggregate.json").read_text()))
                for row in (out / "summary.csv").read_text().splitlines()[1:]:
                    for cell in row.split(","):
                        assert cell.lower() not in ("inf", "-inf", "nan"), row
    prop()
