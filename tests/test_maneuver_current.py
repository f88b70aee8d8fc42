"""A maneuver in a constant current: the motion through the water is still water's, the track
over ground drifts by V_c·t."""
import dataclasses
import json
import math

import numpy as np
import pytest

from auvtrack.cli import main
from auvtrack.model.currents import Current
from auvtrack.maneuvers import Maneuver, turning_circle, zigzag
from auvtrack.model.vehicle import load_vehicle

VEH = load_vehicle("seed-physical")
FLOW = Current(speed_U=0.1, direction_deg=60.0)


@pytest.mark.parametrize("run", [turning_circle, zigzag])
def test_maneuver_in_a_current_drifts_by_the_current(run):
    kind = "turning-circle" if run is turning_circle else "zigzag"
    still = run(VEH, Maneuver(kind=kind))
    moved = run(VEH, Maneuver(kind=kind, current=FLOW))
    np.testing.assert_array_equal(moved.states[:, 2:], still.states[:, 2:])
    vx, vy = FLOW.velocity_U()
    np.testing.assert_allclose(moved.states[:, 0] - still.states[:, 0], vx * still.t, atol=1e-9)
    np.testing.assert_allclose(moved.states[:, 1] - still.states[:, 1], vy * still.t, atol=1e-9)
    assert moved.metrics["current_speed_U"] == 0.1
    assert moved.metrics["current_direction_deg"] == 60.0
    if run is turning_circle:
        m = moved.metrics
        assert m["steady_diameter_L"] == still.metrics["steady_diameter_L"]
        assert m["advance_L"] != still.metrics["advance_L"]
        assert m["current_drift_per_turn_L"] == pytest.approx(
            0.1 * 2 * math.pi / abs(m["steady_yaw_rate_rad_per_T"]), rel=1e-12)
    else:
        assert moved.metrics["first_overshoot_deg"] == still.metrics["first_overshoot_deg"]


def test_maneuver_command_line_takes_a_constant_current(capsys):
    argv = ["maneuver", "turning-circle", "--vehicle", "seed-physical", "--json",
            "--set", "current.speed_U=0.1", "--set", "current.direction_deg=60"]
    assert main(argv) == 0
    m = json.loads(capsys.readouterr().out)
    want = turning_circle(VEH, Maneuver(current=FLOW)).metrics
    assert m["advance_L"] == pytest.approx(want["advance_L"], rel=1e-12)
    assert m["current_speed_m_per_s"] == pytest.approx(0.1 * VEH.speed_m_per_s)
    for bad, says in ((["--set", "controller.lambda=2"], "current.KEY=VALUE only"),
                      (["--set", "current.speed=0.1"], "unknown key 'speed'"),
                      (["--set", "current.speed_U=0.1", "--set", "current.speed_std_U=0.01"],
                       "constant current")):
        assert main(["maneuver", "zigzag", *bad]) == 2
        err = capsys.readouterr().err
        assert says in err and len(err.strip().splitlines()) == 1, err
