"""The shipped Monte Carlo specs on seed-physical fly a reference within the 30° limit and
are mostly stable; the campaign figure says the rudder limit and what was commanded."""
import dataclasses
import json

import pytest

from auvtrack import load_spec
from auvtrack.plotting.campaign import rudder_note
from auvtrack.cli import main
from auvtrack.engine.simulate import simulate

PHYSICAL = ["montecarlo-physical-computed-torque", "montecarlo-physical-adaptive",
            "montecarlo-physical-sliding"]


@pytest.mark.parametrize("name", PHYSICAL)
def test_physical_spec_reference_is_within_the_limit_and_mostly_stable(tmp_path, name):
    spec = load_spec(name)
    assert spec.base.rudders.limit_deg == 30.0 and spec.base.vehicle.name == "seed-physical"
    assert "auvtrack feasibility" in spec.description and "0.91 deg" in spec.description
    nominal = simulate(dataclasses.replace(spec.base, disturbances=())).metrics
    assert nominal["verdict"] == "stable" and nominal["max_abs_rudder_cmd_deg"] < 1.0
    assert nominal["saturated_fraction"] == 0.0
    assert main(["montecarlo", name, "--runs", "20", "--out", str(tmp_path / "o"),
                 "--no-progress"]) == 0
    a = json.loads((tmp_path / "o" / "aggregate.json").read_text())
    assert a["failures"] <= 8  # the first 20 runs of seed 1: mostly stable
    assert a["verdicts"]["stable"] >= 12


@pytest.mark.filterwarnings("ignore::auvtrack.control.laws.SPRWarning")
def test_campaign_figure_says_the_rudder_limit():
    perf = {"performance_over_non_failed_runs": {"max_abs_rudder_cmd_deg": {"n": 3,
                                                                            "max": 231.4}}}
    assert rudder_note(perf, float("inf")) == ("no rudder limit; up to 231 deg of rudder "
                                                "commanded by the runs that did not fail")
    assert rudder_note(perf, 30.0).startswith("rudder limit 30 deg; up to 231 deg")
    none = {"performance_over_non_failed_runs": {"max_abs_rudder_cmd_deg": {"n": 0}}}
    assert rudder_note(none, 30.0) == "rudder limit 30 deg; every run failed"
    for name in ("montecarlo-computed-torque", "montecarlo-adaptive", "montecarlo-sliding"):
        spec = load_spec(name)
        assert spec.base.rudders.limit_deg == float("inf")
        assert "without a rudder limit" in spec.description and "deg of rudder" in \
            spec.description
