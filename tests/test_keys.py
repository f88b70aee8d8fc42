"""One grammar for dotted keys: ``--set`` (raw tables) and sweeps/campaigns (frozen scenarios)
resolve every key alike and build equal scenarios."""
import pytest

from auvtrack.model import keys
from auvtrack.model import keys as paths
from auvtrack.schema import ConfigError
from auvtrack.config.scenarios import load_scenario

CASES = [
    ("seed-ct-dist10", "u", 1.1),
    ("seed-ct-dist10", "vehicle.coefficients.u", 0.9),
    ("seed-ct-dist10", "coefficients.Y_v", -0.12),
    ("seed-ct-dist10", "disturbance.fraction", -0.3),
    ("seed-ct-dist10", "disturbances.0.t_end", 15.0),
    ("seed-ct-dist10", "controller.lambda", 4.0),
    ("seed-ct-dist10", "controller.lambda.1", 3.0),
    ("seed-ct-dist10", "controller.design.u", 1.05),
    ("seed-ct-dist10", "omega", 0.5),
    ("seed-ct-dist10", "reference.y.0.omega", 0.7),
    ("seed-ct-dist10", "initial.psi_deg", 10.0),
    ("seed-ct-dist10", "settings.t_final", 4.0),
    ("seed-ct-dist10", "rudders.limit_deg", 25.0),
    ("seed-adaptive", "controller.gamma.0", 0.02),  # the file gives gamma = [0.01] for all 8
    ("seed-sliding", "controller.lambda.0", 3.0),
    ("seed-sliding-var10", "variations.0.relative_amplitude", 0.2),
    ("physical-ct-current", "coefficients.N_delta_b", -0.01),  # vehicle = "seed-physical"
    ("physical-ct-current", "u", 1.1),
]


@pytest.mark.filterwarnings("ignore::auvtrack.control.laws.SPRWarning")
@pytest.mark.parametrize("name,key,value", CASES, ids=[c[1] for c in CASES])
def test_set_and_sweep_keys_build_the_same_scenario(name, key, value):
    base = load_scenario(name)
    via_set = load_scenario(name, [f"{key}={value!r}"])
    via_sweep = paths.apply(base, {p: value for p in paths.targets(base, key, "--x")})
    assert via_set == via_sweep
    assert via_set != base  # the key really changed something
    for p in paths.targets(base, key, "--x"):
        got = paths.get_value(via_set, p)
        assert got == (value if not isinstance(got, tuple) else (value,) * len(got))


BAD = [
    ("settings.dtt", 1.0, "unknown key 'dtt'"),
    ("disturbances.3.fraction", 0.1, "has no entry '3' (it has 1)"),
    ("controller.lambda.0.x", 1.0, "is a value, not a table"),
]


@pytest.mark.parametrize("key,value,message", BAD, ids=[b[0] for b in BAD])
def test_set_and_sweep_refuse_the_same_keys(key, value, message):
    base = load_scenario("seed-ct-dist10")
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")):
        load_scenario("seed-ct-dist10", [f"{key}={value}"])
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")):
        paths.apply(base, {p: value for p in paths.targets(base, key, "--x")})


def test_a_missing_list_names_the_real_problem_in_both_forms():
    base = load_scenario("seed-ct")
    msg = "disturbances has no entry 0 (the scenario has no disturbances"
    with pytest.raises(ConfigError, match=msg.replace("(", r"\(")):
        load_scenario("seed-ct", ["disturbance.fraction=0.1"])
    with pytest.raises(ConfigError, match=msg.replace("(", r"\(")):
        paths.targets(base, "disturbance.fraction", "--x")


def test_omega_on_a_scenario_without_reference_table(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text("[settings]\nt_final = 1.0\n")
    base = load_scenario(str(f))
    via_set = load_scenario(str(f), ["omega=0.25"])
    assert via_set == paths.apply(base, {p: 0.25 for p in paths.targets(base, "omega", "x")})
    assert {s.omega for s in (*via_set.reference.y, *via_set.reference.psi)} == {0.25}


@pytest.mark.parametrize("text,message", [("a..b=1", "empty part"), ("=1", "empty key"),
                                          ("a b=1", "'a b' is not a key name"),
                                          ("nokey", "expected KEY=VALUE")])
def test_key_syntax(text, message):
    with pytest.raises(ConfigError, match=message):
        keys.parse_assignment(text)
    assert keys.parse_assignment("controller.lambda = [4, 5]") == ("controller.lambda", [4, 5])
    assert keys.parse_assignment("name=a=b") == ("name", "a=b")
