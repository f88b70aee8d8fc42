"""``auvtrack ros2 plant|controller --scenario S``: the scenario's vehicle or its law as a
ROS 2 node (needs the ros extra: pip install 'auvtrack[ros]')."""
from __future__ import annotations

import math
from pathlib import Path

from auvtrack.cli.common import UsageError, inputs_checked, on_interrupt, output_dir


def add_arguments(p) -> None:
    p.add_argument("role", choices=ROLES, help="plant: the truth vehicle (odometry out, "
                   "rudders in); controller: the scenario's law (odometry in, rudders out)")
    p.add_argument("--scenario", required=True, help="built-in name or FILE.toml")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key (repeatable), e.g. "
                        "settings.control_period=0.01")
    p.add_argument("--real-time", action="store_true",
                   help="run on the wall clock (default: lockstep on simulated time, /clock)")
    p.add_argument("--real-time-factor", type=float, default=None, metavar="F",
                   help="plant, with --real-time: F times faster than real time (default 1)")
    p.add_argument("--rosbag", type=Path, metavar="DIR",
                   help="plant: record the run as a rosbag2 (MCAP) in the new folder DIR")
    p.add_argument("--out", type=Path, metavar="DIR",
                   help="plant: write timeseries.csv, metrics.json, figure.png at the end")
    p.add_argument("--python-law", metavar="FILE.py:NAME|module:NAME",
                   help="controller: a plain-Python law in place of the scenario's controller")
    p.add_argument("--odometry-timeout-s", type=float, default=None, metavar="S",
                   help="controller: odometry silent this long (wall s) holds the rudders at "
                        "zero (default 1)")
    p.add_argument("--keep-running", action="store_true",
                   help="controller: keep running when the plant node says it is done")


ROLES = ("plant", "controller")
ONLY = {"plant": ("real_time_factor", "rosbag", "out"),
        "controller": ("python_law", "odometry_timeout_s", "keep_running")}


def _check_role(args) -> None:
    for role, names in ONLY.items():
        if role == args.role:
            continue
        for name in names:
            if getattr(args, name) not in (None, False):
                flag = "--" + name.replace("_", "-")
                raise UsageError(f"{flag} is an option of auvtrack ros2 {role}, not of "
                                 f"{args.role}")


def _scenario(args):
    """(scenario, NMPC config or None), with a control period."""
    from auvtrack.config.scenarios import load_nmpc_scenario, load_scenario
    from auvtrack.schema import ConfigError

    config = None
    try:
        scenario = load_scenario(args.scenario, args.set)
    except ConfigError as first:
        try:
            scenario, config = load_nmpc_scenario(args.scenario)
        except ConfigError:
            raise first from None
        if args.set:
            raise UsageError("--set is not available with an NMPC scenario") from None
        import dataclasses

        scenario = dataclasses.replace(scenario, settings=dataclasses.replace(
            scenario.settings, control_period=config.control_period))
    if scenario.estimator is not None:
        raise UsageError(f"--scenario {args.scenario}: [estimator]: the ROS 2 node publishes "
                         "and flies on the true state, not the filter's estimate (not "
                         "supported); remove [estimator] and [[sensors]]")
    if scenario.settings.control_period <= 0:
        raise UsageError(f"--scenario {args.scenario}: a ROS 2 node samples the law every "
                         "control period: set one, e.g. --set settings.control_period=0.01")
    return scenario, config


def _ros():
    import warnings

    try:
        with warnings.catch_warnings():  # the message packages' own imports
            warnings.simplefilter("ignore", DeprecationWarning)
            import auvtrack.ros2 as ros
            import rosbags.rosbag2  # noqa: F401
            import rosbags.typesys  # noqa: F401
    except ImportError as e:
        raise UsageError(str(e)) from None
    return ros


def run(args) -> int:
    _check_role(args)
    ros = _ros()
    scenario, config = _scenario(args)
    if args.role == "plant":
        return _plant(ros, scenario, args)
    return _controller(ros, scenario, config, args)


def _plant(ros, scenario, args) -> int:
    from auvtrack.cli.run import RUN_FILES, write_run_files

    f = 1.0 if args.real_time_factor is None else args.real_time_factor
    if not (f > 0 and math.isfinite(f)):
        raise UsageError(f"--real-time-factor {f:g}: must be a positive number")
    if args.rosbag is not None and args.rosbag.exists():
        raise UsageError(f"--rosbag {args.rosbag}: exists; give a new folder")
    out = output_dir(args.out, owned=RUN_FILES.__contains__)
    if args.rosbag is not None:
        on_interrupt(f"the plant node stopped; the rosbag2 {args.rosbag} holds the run so far, "
                     "closed whole" + (f" ({args.out} was not written)" if out else ""))
    else:
        on_interrupt("the plant node stopped" + (f"; {args.out} was not written" if out else ""))
    inputs_checked()
    print(f"{scenario.name}: plant node, {'real time' if args.real_time else 'lockstep'}; "
          "waiting for the controller", flush=True)
    node = ros.run_plant(scenario, lockstep=not args.real_time, real_time_factor=f,
                         bag_dir=args.rosbag)
    result = node.result()
    m = result.metrics
    print(f"{scenario.name}: {m['verdict']} ({m['reason']})")
    print(f"  {node.periods} control periods; {node.late} commands late (the held one "
          f"applied), {node.refused_commands} refused")
    if out is not None:
        write_run_files(out, result, scenario.settings.units)
        print(f"  wrote {out}: {', '.join(RUN_FILES)}")
    if args.rosbag is not None:
        print(f"  wrote the rosbag2 {args.rosbag}")
    return 0


def _controller(ros, scenario, config, args) -> int:
    from auvtrack.engine import stepping

    timeout = 1.0 if args.odometry_timeout_s is None else args.odometry_timeout_s
    if not (timeout > 0 and math.isfinite(timeout)):
        raise UsageError(f"--odometry-timeout-s {timeout:g}: must be a positive number")
    law = None
    if config is not None:
        law = stepping.NMPCCommand(scenario, config)
    elif args.python_law:
        from auvtrack.cli.run import _python_law

        law = stepping.PythonCommand(scenario, _python_law(args.python_law, scenario)[0])
    on_interrupt("the controller node stopped")
    inputs_checked()
    what = scenario.controller.kind if law is None else type(law).__name__
    print(f"{scenario.name}: controller node ({what}), "
          f"{'real time' if args.real_time else 'lockstep'}", flush=True)
    node = ros.run_controller(scenario, law, lockstep=not args.real_time,
                              odometry_timeout_s=timeout,
                              exit_with_plant=not args.keep_running)
    print(f"{scenario.name}: controller stopped after {node.samples} samples")
    return 0
