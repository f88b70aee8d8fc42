"""``auvtrack identify LOG [LOG ...]``: a vehicle's derivatives from trial logs (grey-box
output error), with standard errors, 95 % intervals, correlations and a verdict.
``auvtrack identify --design MANEUVER ...``: the candidate trials ranked by the standard
errors they would give (the Fisher information at the base vehicle), before going to sea."""
from __future__ import annotations

from pathlib import Path

from auvtrack.cli.common import UsageError, inputs_checked, output_dir, stdout

DESIGN_MANEUVERS = ("turning-circle", "zigzag", "prbs")
DEFAULT_DURATIONS_S = (30.0, 60.0, 120.0)
DESIGN_FILES = ("design.json",)


def add_arguments(p):
    p.add_argument("logs", nargs="*", type=Path, metavar="LOG",
                   help="CSV logs with unit-carrying column names (t_s, psi_deg, r_deg_per_s, "
                        "v_m_per_s, x_m, y_m, delta_s_deg, delta_b_deg; or the normalized "
                        "names of auvtrack run's timeseries.csv), fitted together")
    p.add_argument("--design", nargs="+", default=None, metavar="MANEUVER",
                   choices=DESIGN_MANEUVERS,
                   help="instead of fitting logs: rank candidate trials (turning-circle, "
                        "zigzag, prbs; each with every rudder set the vehicle has, at each "
                        "--duration-s) by the standard errors they would give (Fisher "
                        "information at the base vehicle, with the sensors of --noise)")
    p.add_argument("--duration-s", nargs="+", type=float, default=None, metavar="S",
                   help="--design: trial lengths in s (default 30 60 120)")
    p.add_argument("--rudder-deg", type=float, default=10.0,
                   help="--design: rudder angle of the trials, deg (default 10; zigzag "
                        "10/10, prbs ±10)")
    p.add_argument("--seed", type=int, default=1, help="--design: the PRBS sequence (default 1)")
    p.add_argument("--log-interval-s", type=float, default=0.1,
                   help="--design: sample interval of the trials' logs in s (default 0.1)")
    p.add_argument("--vehicle", default="seed-physical",
                   help="base vehicle: library name (auvtrack vehicles) or FILE.toml; its "
                        "other numbers stay fixed (default seed-physical)")
    p.add_argument("--free", default=None, metavar="NAMES",
                   help="derivatives to identify, comma-separated, in the vehicle file's names "
                        "(default: Y_v,Y_r,N_v,N_r and the rudder derivatives the vehicle has)")
    p.add_argument("--noise", action="append", default=[], metavar="COLUMN=STD",
                   help="stated sensor noise std of a log column in its unit, e.g. "
                        "psi_deg=0.2,r_deg_per_s=0.05 (repeatable; the others are estimated "
                        "from the residuals). --design: the sensors the trials log and their "
                        "noise (default psi_deg=0.2,r_deg_per_s=0.05,v_m_per_s=0.01,x_m=0.5,"
                        "y_m=0.5)")
    p.add_argument("--columns", action="append", default=[], metavar="NAME=COLUMN",
                   help="read the quantity NAME (e.g. psi_deg) from a column of another name "
                        "(repeatable)")
    p.add_argument("--out", type=Path, default=None,
                   help="write vehicle.toml, identification.json, montecarlo-identified.toml "
                        "and figure.png into this folder (--design: design.json)")
    p.add_argument("--json", action="store_true", help="print identification.json's content")


def run(args) -> int:
    if args.design is not None:
        if args.logs:
            raise UsageError("identify: give LOG files to fit, or --design to rank trials, "
                             "not both")
        return run_design(args)
    if not args.logs:
        raise UsageError("identify: give LOG files to fit (or --design MANEUVER ... to rank "
                         "candidate trials)")
    design_only = [o for o, v in (("--duration-s", args.duration_s is not None),) if v]
    if design_only:
        raise UsageError(f"identify: {design_only[0]} is for --design")
    from auvtrack.config import files as io
    from auvtrack.identify.fit import identify_vehicle, parse_free, parse_noise
    from auvtrack.identify.logs import parse_columns, read_log
    from auvtrack.identify.outputs import (RESULT_FILES, identification_json, montecarlo_toml,
                                           vehicle_toml)
    from auvtrack.model.vehicle import load_vehicle

    base = load_vehicle(args.vehicle)
    free = parse_free(args.free, base)
    noise = parse_noise(args.noise)
    columns = parse_columns(args.columns)
    logs = [read_log(path, base, columns) for path in args.logs]
    out = output_dir(args.out, owned=RESULT_FILES.__contains__)
    inputs_checked()
    result = identify_vehicle(logs, base, free=free, noise=noise)
    if out is not None:
        from auvtrack.plotting.identify import identification_figure

        files = {"vehicle.toml": vehicle_toml(result, args.vehicle).encode(),
                 "identification.json": identification_json(result).encode(),
                 "montecarlo-identified.toml": montecarlo_toml(result, args.vehicle).encode(),
                 "figure.png": identification_figure(result)}
        io.replace_result_set(out, files)
    if args.json:
        stdout().write(identification_json(result))
        return 0
    print(f"identify: {base.name}, {len(logs)} log(s), {sum(lg.samples for lg in logs)} samples")
    for n in result.free:
        est, se = result.estimates[n], result.standard_errors[n]
        if se is None:
            print(f"  {n:>10} = {est:.6g}  not identified ({result.reasons.get(n, '')}); "
                  f"{base.name}'s value kept")
        else:
            lo, hi = result.ci95[n]
            print(f"  {n:>10} = {est:.6g} ± {se:.2g} (95 %: {lo:.6g} to {hi:.6g}; "
                  f"{base.name}: {getattr(base.coefficients, n):.6g})")
    if result.condition_number is not None:
        print(f"  condition number {result.condition_number:.3g}")
    print(f"  {result.verdict}")
    if out is not None:
        print(f"  wrote {out}/" + ", ".join(RESULT_FILES))
    return 0


def candidate_trials(vehicle, kinds, durations_s, rudder_deg: float, seed: int,
                     channels, interval_s: float):
    """(name, noise-free log, details, initial state) of every candidate: each maneuver with
    each rudder set the vehicle has, at each duration, simulated on ``vehicle``."""
    from auvtrack.identify.design import trial_log
    from auvtrack.maneuvers.trials import Maneuver, prbs, turning_circle, zigzag

    sets = ("stern", "bow", "both") if vehicle.rudders == "stern and bow" else ("stern",)
    run = {"turning-circle": turning_circle, "zigzag": zigzag, "prbs": prbs}
    T = vehicle.time_unit_s
    out = []
    for kind in dict.fromkeys(kinds):
        for rudders in sets:
            for d in durations_s:
                try:
                    man = Maneuver(kind=kind, rudder_deg=rudder_deg, rudders=rudders,
                                   t_final=d / T, seed=seed)
                    res = run[kind](vehicle, man)
                except ValueError as e:
                    raise UsageError(f"identify --design {kind}: {e}") from None
                name = f"{kind} {rudders} {d:g} s"
                log = trial_log(name, res.t, res.states, res.applied_rudders_deg(), vehicle,
                                channels, interval_s)
                details = {"maneuver": kind, "rudders": rudders, "rudder_deg": rudder_deg}
                if kind == "prbs":
                    details.update(hold_s=float(res.metrics["hold_s"]), seed=seed)
                out.append((name, log, details, res.states[0]))
    return out


def run_design(args) -> int:
    import math

    from auvtrack.config import files as io
    from auvtrack.identify.design import DEFAULT_NOISE, channels_of, rank
    from auvtrack.identify.fit import parse_free, parse_noise
    from auvtrack.model.vehicle import load_vehicle

    if args.columns:
        raise UsageError("identify: --columns is for LOG files, not --design")
    durations = DEFAULT_DURATIONS_S if args.duration_s is None else tuple(args.duration_s)
    for d in durations:
        if not (math.isfinite(d) and d > 0):
            raise UsageError(f"identify --duration-s {d:g}: must be a finite number of "
                             "seconds > 0")
    if not (math.isfinite(args.log_interval_s) and args.log_interval_s > 0):
        raise UsageError("identify --log-interval-s: must be a finite number > 0")
    base = load_vehicle(args.vehicle)
    free = parse_free(args.free, base)
    noise = parse_noise(args.noise) or dict(DEFAULT_NOISE)
    channels = channels_of(noise)
    if not any(q in channels for q in ("psi", "r")):
        raise UsageError("identify --design: --noise must name the heading (psi_deg) or the "
                         "yaw rate (r_deg_per_s) among the logged sensors")
    out = output_dir(args.out, owned=DESIGN_FILES.__contains__)
    inputs_checked()
    trials = candidate_trials(base, args.design, durations, args.rudder_deg, args.seed,
                              channels, args.log_interval_s)
    ranked, together = rank(base, free, trials, noise)
    record = {"vehicle": base.name, "free": list(free),
              "units": (f"standard errors in the vehicle file's normalized units, rudder "
                        f"derivatives per {base.rudder_unit}; relative: over the base value"),
              "method": ("Cramér-Rao bound of the output-error fit: (J^T W J)^-1 at the base "
                         "vehicle, W = diag(1/sigma^2), the trials' initial states "
                         "marginalized"),
              "noise_std": noise, "logged": [trials[0][1].columns[q] for q in channels]
              if trials else [],
              "ranking": [p.record() for p in ranked], "together": together.record()}
    text = io.to_json(record)
    if out is not None:
        io.replace_result_set(out, {"design.json": text.encode()})
    if args.json:
        stdout().write(text)
        return 0
    print(f"identify --design: {base.name}, free {', '.join(free)}; sensors "
          + ", ".join(f"{k}={v:g}" for k, v in noise.items()))
    width = max(len(p.name) for p in ranked + [together])
    head = f"  {'rank':>4}  {'trial':<{width}}  {'identified':>10}  {'worst':>10}  " \
           + "  ".join(f"{n:>10}" for n in free)
    print(head)
    print("  " + " " * (4 + 2 + width + 2 + 10 + 2 + 10 + 2)
          + "  ".join(f"{'rel. s.e.':>10}" for _ in free))

    def row(label, p):
        rel = p.worst[1]
        cells = ["—".rjust(10) if p.relative_standard_errors[n] is None
                 else f"{100 * p.relative_standard_errors[n]:9.3g}%" for n in free]
        w = "—".rjust(10) if rel is None else f"{100 * rel:9.3g}%"
        ok = f"{sum(p.identifiable.values())}/{len(free)}"
        print(f"  {label:>4}  {p.name:<{width}}  {ok:>10}  {w}  " + "  ".join(cells))

    for i, p in enumerate(ranked, 1):
        row(str(i), p)
    row("", together)
    print("  —: not identifiable from that trial (held at the base value); relative standard "
          "errors at the base vehicle's values")
    if out is not None:
        print(f"  wrote {out}/design.json")
    return 0
