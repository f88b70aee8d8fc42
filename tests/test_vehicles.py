"""The vehicle library: files, rudder units, the single-rudder refusal."""
import dataclasses
import math

import numpy as np
import pytest

from auvtrack.cli import main
from auvtrack.schema import ConfigError
from auvtrack.control.laws import ComputedTorque
from auvtrack.config.scenarios import load_scenario
from auvtrack.engine.simulate import Scenario, simulate
from auvtrack.model.vehicle import (COEFFICIENT_NAMES, RUDDER_DERIVATIVES, Vehicle, library_names,
                              load_vehicle)


def test_library_holds_the_three_vehicles_with_sources():
    assert library_names() == ["nps-auv-ii", "nps-auv-ii-1994", "seed", "seed-physical"]
    for name in library_names():
        v = load_vehicle(name)
        assert v.name == name and len(v.source) > 80 and v.description
    assert load_vehicle("seed") == dataclasses.replace(Vehicle(), description=load_vehicle(
        "seed").description, source=load_vehicle("seed").source)


def test_seed_physical_is_the_seed_per_radian():
    seed, phys = load_vehicle("seed").coefficients, load_vehicle("seed-physical").coefficients
    assert (seed.rudder_unit, phys.rudder_unit) == ("deg", "rad")
    assert dataclasses.replace(phys, rudder_unit="deg") == seed
    k = [COEFFICIENT_NAMES.index(n) for n in RUDDER_DERIVATIVES]
    ratio = phys.as_array() / seed.as_array()
    np.testing.assert_allclose(ratio[k], math.pi / 180, rtol=1e-15)
    np.testing.assert_array_equal(np.delete(ratio, k), 1.0)


def test_nps_auv_ii_numbers_are_those_of_npsauv_m():
    v = load_vehicle("nps-auv-ii-1994")
    c = v.coefficients
    r3 = 0.5 * 1000 * 5.3 ** 3  # npsauv.m: rho = 1000, m = 5454.54 kg
    assert c.m == pytest.approx(5454.54 / r3, rel=1e-12)
    assert c.I_z == pytest.approx(13587 / (r3 * 5.3 ** 2), rel=1e-12)
    assert (c.Y_v, c.N_r, c.Y_delta_s, c.N_delta_s) == (-0.1, -0.016, 0.027, -0.013)
    assert c.single_rudder and v.rudders == "stern" and v.drag.enabled


def test_linear_turn_per_degree_and_per_radian():
    """Steady state of Eqs. (21)-(22) at 10 deg of stern rudder: 0 = a [v, r] u + b δ u²."""
    out = {}
    for name in ("seed", "seed-physical"):
        m = load_vehicle(name).coefficients.model_matrices()
        v, r = -np.linalg.solve(m["a"], m["b"][:, 0] * 10.0)
        out[name] = (v, r, math.hypot(1.0, v) / abs(r))
    v, r, radius = out["seed"]
    assert (round(v, 2), round(r, 2), round(radius, 4)) == (6.77, -25.07, 0.2728)
    assert 1 / abs(r) == pytest.approx(0.0399, abs=1e-4)  # radius of the yaw rate, u/|r|
    v, r, radius = out["seed-physical"]
    assert 1 / abs(r) == pytest.approx(2.285, abs=1e-3) and radius == pytest.approx(2.301, abs=1e-3)


def test_seed_physical_needs_the_seed_rudder_times_180_over_pi():
    """Computed torque on the exact model: same motion, rudder angles scaled by 180/π."""
    seed = load_scenario("seed-ct", ["settings.t_final=2"])
    phys = load_scenario("seed-ct", ["settings.t_final=2", 'vehicle="seed-physical"'])
    a, b = simulate(seed), simulate(phys)
    np.testing.assert_allclose(b.states[:, :5], a.states[:, :5], rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.rudders, a.rudders * 180 / math.pi, rtol=1e-9)


def test_two_rudder_laws_refuse_a_single_rudder_vehicle(capsys, tmp_path):
    with pytest.raises(ConfigError, match="needs two rudders"):
        Scenario(vehicle=load_vehicle("nps-auv-ii"), controller=ComputedTorque())
    for kind in ("seed-ct", "seed-adaptive", "seed-sliding"):
        code = main(["run", "--scenario", kind, "--set", 'vehicle="nps-auv-ii"'])
        err = capsys.readouterr().err
        assert code == 2 and len(err.strip().splitlines()) == 1
        assert "needs two rudders" in err and "nps-auv-ii" in err
    assert not list(tmp_path.iterdir())


def test_user_vehicle_files_are_validated(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text('name = "mine"\nrudder_unit = "rad"\nlength_m = 2.0\n[coefficients]\nY_v = -0.2\n')
    v = load_vehicle(str(f))
    assert v.length_m == 2.0 and v.coefficients.Y_v == -0.2 and v.rudder_unit == "rad"
    sc = load_scenario("seed-ct", [f'vehicle="{f}"', "settings.t_final=1"])
    assert sc.vehicle == v and sc.controller.design == v.coefficients
    bad = [('rudder_unit = "grad"\n', "rudder_unit"), ("colour = 1\n", "unknown vehicle key 'colour'"),
           ('[coefficients]\nrudder_unit = "rad"\n', "belongs at the top"),
           ("length_m = -1\n", "length_m must be a positive number"),
           ('rudders = "stern"\n', "exactly when Y_delta_b = N_delta_b = 0"),
           ("[coefficients]\nN_delta_b = -0.0047\n", "rudder matrix b is singular")]
    for text, message in bad:
        f.write_text(text)
        with pytest.raises(ConfigError, match=message):
            load_vehicle(str(f))
    with pytest.raises(ConfigError, match="unknown vehicle 'nope'"):
        load_scenario("seed-ct", ['vehicle="nope"'])


def test_scenario_vehicle_changes_the_truth_not_the_design():
    sc = load_scenario("seed-ct", ["vehicle.base=seed-physical", "vehicle.coefficients.Y_v=-0.2"])
    assert sc.vehicle.coefficients.Y_v == -0.2 and sc.vehicle.rudder_unit == "rad"
    assert sc.controller.design == load_vehicle("seed-physical").coefficients
    sc = load_scenario("seed-ct", ["vehicle=seed-physical", "controller.design.Y_v=-0.2"])
    assert sc.controller.design.Y_v == -0.2 and sc.controller.design.rudder_unit == "rad"


def test_vehicles_command_lists_the_library(capsys):
    assert main(["vehicles"]) == 0
    out = capsys.readouterr().out
    assert [line.split()[0] for line in out.splitlines()] == library_names()
    assert "rudders: stern;" in out and "per rad" in out and "per deg" in out
