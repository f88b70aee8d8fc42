"""``auvtrack maneuver turning-circle|zigzag``: the standard open-loop maneuvers."""
from __future__ import annotations

import sys
from pathlib import Path

from auvtrack.cli.common import UsageError, output_dir


def add_arguments(p):
    p.add_argument("kind", choices=("turning-circle", "zigzag"))
    p.add_argument("--vehicle", default="seed-physical",
                   help="library name (auvtrack vehicles) or FILE.toml (default seed-physical)")
    p.add_argument("--rudder-deg", type=float, default=None,
                   help="rudder angle, deg (default 10; zigzag 10/10)")
    p.add_argument("--switch-deg", type=float, default=None,
                   help="zigzag: heading change at which the rudder is reversed (default: "
                        "the rudder angle)")
    p.add_argument("--rudders", choices=("stern", "bow", "both"), default="stern")
    p.add_argument("--drag", choices=("vehicle", "on", "off"), default="vehicle",
                   help="cross-flow drag: as the vehicle file says (default), or on/off")
    p.add_argument("--set", action="append", default=[], metavar="current.KEY=VALUE",
                   help="a constant current, as in a scenario: current.speed_U, "
                        "current.direction_deg (repeatable)")
    p.add_argument("--json", action="store_true", help="print the numbers as JSON")
    p.add_argument("--out", type=Path, help="write maneuver.json, maneuver.csv, figure.png")


def current_of(settings: list[str]):
    """The constant current of ``--set current.KEY=VALUE`` options (one line if bad)."""
    from auvtrack.schema import build
    from auvtrack.model.currents import Current
    from auvtrack.model.keys import parse_value

    table = {}
    for text in settings:
        key, sep, value = text.partition("=")
        key = key.strip()
        if not sep or not key.startswith("current.") or key.count(".") != 1:
            raise UsageError(f"--set {text}: a maneuver takes current.KEY=VALUE only "
                             "(current.speed_U, current.direction_deg)")
        table[key.split(".", 1)[1]] = parse_value(value.strip())
    return build(Current, table, "--set current")


def run(args) -> int:
    import dataclasses

    from auvtrack.config import files as io
    from auvtrack.schema import ConfigError
    from auvtrack.model.vehicle import load_vehicle
    from auvtrack.plotting.maneuvers import turning_circle_figure, zigzag_figure
    from auvtrack.maneuvers.trials import Maneuver, turning_circle, zigzag

    current = current_of(args.set)
    out = output_dir(args.out)
    vehicle = load_vehicle(args.vehicle)
    if args.drag != "vehicle":
        vehicle = dataclasses.replace(vehicle, drag=dataclasses.replace(
            vehicle.drag, enabled=args.drag == "on"))
    try:
        man = Maneuver(kind=args.kind, rudder_deg=10.0 if args.rudder_deg is None else
                       args.rudder_deg, rudders=args.rudders, switch_deg=args.switch_deg,
                       current=current)
    except ValueError as e:
        raise UsageError(f"maneuver: {e}") from None
    if args.switch_deg is not None and args.kind != "zigzag":
        raise UsageError("maneuver: --switch-deg is for the zigzag")
    try:
        res = (turning_circle if args.kind == "turning-circle" else zigzag)(vehicle, man)
    except ConfigError:
        raise
    except ValueError as e:
        raise UsageError(f"maneuver: {e}") from None
    m = res.metrics
    if out is not None:
        import numpy as np

        k = slice(None, None, max(1, len(res.t) // 20000))
        cols = {"t_T": res.t[k], "x_L": res.states[k, 0], "y_L": res.states[k, 1],
                "psi_deg": np.degrees(res.states[k, 2]), "v_U": res.states[k, 3],
                "r_deg_per_T": np.degrees(res.states[k, 4]),
                "delta_s_deg": res.sign[k] * m["stern_rudder_deg"],
                "delta_b_deg": res.sign[k] * m["bow_rudder_deg"]}
        fig = turning_circle_figure(res) if args.kind == "turning-circle" else zigzag_figure(res)
        for name, data in (("maneuver.json", io.to_json(m).encode()),
                           ("maneuver.csv", io.csv_text(cols).encode()), ("figure.png", fig)):
            io.atomic_write_bytes(out / name, data)
    if args.json:
        sys.stdout.write(io.to_json(m))
        return 0
    print(f"{args.kind}: {vehicle.name}, stern {m['stern_rudder_deg']:g} deg, bow "
          f"{m['bow_rudder_deg']:g} deg ({m['turn_direction']})")

    def f(v, spec=".4g"):
        return "n/a" if v is None else format(v, spec)

    if args.kind == "turning-circle":
        print(f"  steady yaw rate {f(m['steady_yaw_rate_deg_per_T'])} deg/T "
              f"({f(m['steady_yaw_rate_deg_per_s'])} deg/s), sway {f(m['steady_sway_velocity_U'])} U, "
              f"drift {f(m['steady_drift_angle_deg'])} deg")
        print(f"  advance {f(m['advance_L'])} L, transfer {f(m['transfer_L'])} L, tactical "
              f"diameter {f(m['tactical_diameter_L'])} L, steady diameter "
              f"{f(m['steady_diameter_L'])} L ({f(m['steady_diameter_m'])} m)")
    else:
        print(f"  {m['name']}: first overshoot {f(m['first_overshoot_deg'])} deg, second "
              f"{f(m['second_overshoot_deg'])} deg, period {f(m['period_T'])} T "
              f"({f(m['period_s'])} s)")
    if out is not None:
        print(f"  wrote {out}/maneuver.json, maneuver.csv, figure.png")
    return 0
