"""``auvtrack maneuver turning-circle|zigzag|prbs``: the standard open-loop maneuvers and a
pseudo-random rudder sequence, optionally written as a trial log with sensor noise (the
format ``auvtrack identify`` reads)."""
from __future__ import annotations

from pathlib import Path

from auvtrack.cli.common import UsageError, output_dir, stdout


MANEUVER_FILES = ("maneuver.json", "maneuver.csv", "figure.png")


def add_arguments(p):
    p.add_argument("kind", choices=("turning-circle", "zigzag", "prbs"))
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
    p.add_argument("--hold-s", type=float, default=None,
                   help="prbs: seconds between the draws of each rudder's sign (default: the "
                        "linear model's slowest time constant)")
    p.add_argument("--duration-s", type=float, default=None,
                   help="length of the maneuver in s (default: long enough for its numbers; "
                        "prbs: 40 holds)")
    p.add_argument("--seed", type=int, default=1,
                   help="prbs: the rudder sequence; --log: the sensor noise (default 1)")
    p.add_argument("--log", type=Path, default=None, metavar="FILE.csv",
                   help="write the run as a trial log in SI units (t_s, x_m, y_m, psi_deg, "
                        "v_m_per_s, r_deg_per_s, delta_s_deg, delta_b_deg)")
    p.add_argument("--noise", action="append", default=[], metavar="COLUMN=STD",
                   help="--log: Gaussian sensor noise std of a column in its unit, e.g. "
                        "psi_deg=0.2,r_deg_per_s=0.05 (repeatable; default none)")
    p.add_argument("--log-interval-s", type=float, default=0.1,
                   help="--log: sample interval in s (default 0.1)")


def write_log(path: Path, res, noise: dict[str, float], interval_s: float, seed: int) -> int:
    """The maneuver sampled every ``interval_s``, and at each rudder step (so that the
    rudder of each sample is the one applied until the next, exactly), with Gaussian noise
    on the outputs, as an SI log; returns the samples written."""
    import numpy as np

    from auvtrack.config import files as io
    from auvtrack.identify.logs import UNIT_NAMES, factor, log_table

    vehicle = res.vehicle
    T = vehicle.time_unit_s
    step = max(1, int(round(interval_s / T / (res.t[1] - res.t[0]))))
    rudders = res.applied_rudders_deg()
    steps = np.flatnonzero(np.any(np.diff(rudders, axis=0) != 0, axis=1)) + 1
    k = np.union1d(np.arange(0, res.t.size, step), steps)
    states = res.states[k].copy()
    rng = np.random.default_rng(seed)
    index = {"x": 0, "y": 1, "psi": 2, "v": 3, "r": 4}
    for name, std in noise.items():
        q = UNIT_NAMES[name][0]
        states[:, index[q]] += rng.normal(0.0, std * factor(name, vehicle.length_m, T),
                                          states.shape[0])
    rudders = rudders[k]
    table = log_table(res.t[k], states, rudders[:, 0], rudders[:, 1], vehicle, "si")
    io.atomic_write_text(path, io.csv_text(table))
    return states.shape[0]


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
    from auvtrack.maneuvers.trials import Maneuver, prbs, turning_circle, zigzag

    current = current_of(args.set)
    noise = _noise_of(args)
    out = output_dir(args.out, owned=MANEUVER_FILES.__contains__)
    vehicle = load_vehicle(args.vehicle)
    if args.log is not None:
        output_dir(args.log.parent, "--log", files=(args.log.name,))
    if args.drag != "vehicle":
        vehicle = dataclasses.replace(vehicle, drag=dataclasses.replace(
            vehicle.drag, enabled=args.drag == "on"))
    try:
        man = Maneuver(kind=args.kind, rudder_deg=10.0 if args.rudder_deg is None else
                       args.rudder_deg, rudders=args.rudders, switch_deg=args.switch_deg,
                       current=current, seed=args.seed,
                       hold=None if args.hold_s is None else args.hold_s / vehicle.time_unit_s,
                       t_final=None if args.duration_s is None
                       else args.duration_s / vehicle.time_unit_s)
    except ValueError as e:
        raise UsageError(f"maneuver: {e}") from None
    if args.switch_deg is not None and args.kind != "zigzag":
        raise UsageError("maneuver: --switch-deg is for the zigzag")
    if args.hold_s is not None and args.kind != "prbs":
        raise UsageError("maneuver: --hold-s is for the prbs")
    try:
        res = {"turning-circle": turning_circle, "zigzag": zigzag, "prbs": prbs}[args.kind](
            vehicle, man)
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
                "delta_s_deg": res.applied_rudders_deg()[k, 0],
                "delta_b_deg": res.applied_rudders_deg()[k, 1]}
        files = {"maneuver.json": io.to_json(m).encode(),  # one set, whole
                 "maneuver.csv": io.csv_text(cols).encode()}
        if args.kind != "prbs":
            files["figure.png"] = (turning_circle_figure(res) if args.kind == "turning-circle"
                                   else zigzag_figure(res))
        io.replace_result_set(out, files)
    logged = write_log(args.log, res, noise, args.log_interval_s, args.seed) \
        if args.log is not None else 0
    if args.json:
        stdout().write(io.to_json(m))
        return 0
    print(f"{args.kind}: {vehicle.name}, stern {m['stern_rudder_deg']:g} deg, bow "
          f"{m['bow_rudder_deg']:g} deg" + (f" ({m['turn_direction']})" if "turn_direction"
                                            in m else ""))

    def f(v, spec=".4g"):
        return "n/a" if v is None else format(v, spec)

    if args.kind == "turning-circle":
        print(f"  steady yaw rate {f(m['steady_yaw_rate_deg_per_T'])} deg/T "
              f"({f(m['steady_yaw_rate_deg_per_s'])} deg/s), sway {f(m['steady_sway_velocity_U'])} U, "
              f"drift {f(m['steady_drift_angle_deg'])} deg")
        print(f"  advance {f(m['advance_L'])} L, transfer {f(m['transfer_L'])} L, tactical "
              f"diameter {f(m['tactical_diameter_L'])} L, steady diameter "
              f"{f(m['steady_diameter_L'])} L ({f(m['steady_diameter_m'])} m)")
    elif args.kind == "prbs":
        print(f"  {m['holds']} holds of {f(m['hold_s'])} s ({f(m['t_end_s'])} s): "
              f"{m['stern_switches']} stern and {m['bow_switches']} bow reversals, heading "
              f"change up to {f(m['max_heading_change_deg'])} deg")
    else:
        print(f"  {m['name']}: first overshoot {f(m['first_overshoot_deg'])} deg, second "
              f"{f(m['second_overshoot_deg'])} deg, period {f(m['period_T'])} T "
              f"({f(m['period_s'])} s)")
    if out is not None:
        print(f"  wrote {out}/maneuver.json, maneuver.csv"
              + (", figure.png" if args.kind != "prbs" else ""))
    if args.log is not None:
        print(f"  wrote the log {args.log} ({logged} samples)")
    return 0


def _noise_of(args) -> dict[str, float]:
    """``--noise`` (one line if bad), and its checks against ``--log``."""
    import math

    from auvtrack.identify.fit import parse_noise

    noise = parse_noise(args.noise)
    if noise and args.log is None:
        raise UsageError("maneuver: --noise is for --log")
    if not (math.isfinite(args.log_interval_s) and args.log_interval_s > 0):
        raise UsageError("maneuver: --log-interval-s must be a finite number > 0")
    return noise
