"""``auvtrack tune``: a law's gains tuned against a campaign spec's uncertainty, then
verified on fresh runs."""
from __future__ import annotations

import argparse
import shlex
from pathlib import Path

from auvtrack.cli import common as cli


def _fraction(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number in 0 .. 1, got {text!r}") from None
    if not 0.0 <= v <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a number in 0 .. 1, got {text!r}")
    return v


def add_arguments(p):
    p.add_argument("spec", help="campaign spec (TOML), or a shipped spec's name")
    p.add_argument("--gain", action="append", default=[], metavar="KEY=LOW:HIGH[:log]",
                   required=True,
                   help="a quantity to tune and its box (repeatable), any --set key, e.g. "
                        "controller.lambda.0=0.3:5:log (log: searched on a log scale)")
    p.add_argument("--objective", default="tail_rms_error_y_L:mean", metavar="METRIC[:STAT]",
                   help="minimized over the runs that did not fail: a metric of a campaign "
                        "and mean, median, max, pNN or cvarNN (default "
                        "tail_rms_error_y_L:mean)")
    p.add_argument("--max-failure-rate", type=_fraction, default=0.05, metavar="P",
                   help="the failure rate a candidate may have on the tuning runs (default "
                        "0.05; failure as the spec's [failure] defines it)")
    p.add_argument("--candidates", type=cli.whole_number(1), default=40, metavar="N",
                   help="gains evaluated (default 40); more extend a finished study")
    p.add_argument("--runs", type=cli.whole_number(1), default=200, metavar="M",
                   help="tuning runs per candidate: runs 0 .. M-1 of the spec's seed, the same "
                        "for every candidate (default 200)")
    p.add_argument("--seed", type=cli.whole_number(0), help="the spec's seed for the tuning runs "
                                                  "(default: the spec's)")
    p.add_argument("--sampler-seed", type=cli.whole_number(0), default=0,
                   help="seed of the optimizer (Optuna's TPE sampler; default 0)")
    p.add_argument("--verify-runs", type=cli.whole_number(0), default=1000, metavar="N",
                   help="fresh runs flown by the best and by the untuned gains (default 1000; "
                        "0: no verification)")
    p.add_argument("--verify-seed", type=cli.whole_number(0),
                   help="seed of the fresh runs (default: the tuning seed + 1)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a key of the spec's base scenario (repeatable), e.g. "
                        "settings.t_final=20; the tuned spec keeps it")
    p.add_argument("--workers", type=cli.whole_number(1), help="threads (default: all cores)")
    p.add_argument("--out", type=Path, help="results directory (default: NAME-tuning); a "
                                            "study's own folder is resumed")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="force the progress bar on or off (default: on a terminal)")


def _resume_hint(args, out: Path) -> str:
    parts = ["auvtrack", "tune", args.spec]
    for g in args.gain:
        parts += ["--gain", g]
    for s in args.set:
        parts += ["--set", s]
    parts += ["--objective", args.objective]
    for flag in ("max_failure_rate", "candidates", "runs", "seed", "sampler_seed",
                 "verify_runs", "verify_seed"):
        if getattr(args, flag) is not None:
            parts += [f"--{flag.replace('_', '-')}", str(getattr(args, flag))]
    parts += ["--out", str(out)]
    return " ".join(shlex.quote(p) for p in parts)


def _percent(low_high) -> str:
    return f"{100 * low_high[0]:.3g} .. {100 * low_high[1]:.3g} %"


def run(args) -> int:
    from auvtrack.config.spec import load_spec
    from auvtrack.tuning import STATE_FILE, parse_gain, parse_objective, tune
    from auvtrack.tuning import with_overrides
    from auvtrack.tuning._study import check_folder, optuna_module, owned

    optuna_module()  # one line if it is missing, before anything else
    gains = [parse_gain(g) for g in args.gain]
    objective = parse_objective(args.objective)
    spec = with_overrides(load_spec(args.spec, seed=args.seed), args.set)
    from auvtrack.tuning._space import check_gains

    check_gains(spec, gains)
    out = args.out or Path(f"{spec.name}-tuning")
    if out.is_dir():
        check_folder(out)
    out = cli.output_dir(out, owned=owned)
    cli.inputs_checked()

    def kept() -> str:
        if (out / STATE_FILE).is_file():
            return (f"the study's candidates so far are kept in {out}/{STATE_FILE}. Resume "
                    f"with: {_resume_hint(args, out)}")
        return "no candidate had finished; nothing was kept (run the same command to start)"

    cli.on_interrupt(kept)
    try:
        r = tune(spec, gains, objective, max_failure_rate=args.max_failure_rate,
                 candidates=args.candidates, runs=args.runs, sampler_seed=args.sampler_seed,
                 verify_runs=args.verify_runs, verify_seed=args.verify_seed, out=out,
                 workers=args.workers, progress=args.progress)
    except ValueError as e:
        from auvtrack.schema import ConfigError

        if isinstance(e, ConfigError):
            raise
        raise cli.UsageError(str(e)) from None
    b = r.best
    gains_text = ", ".join(f"{k} = {v:.4g}" for k, v in b.gains.items())
    untuned = ", ".join(f"{k} = {v}" for k, v in r.untuned.items())
    bound = "" if r.meets_bound else f" (none of the candidates reached <= " \
        f"{100 * r.max_failure_rate:g} %: the lowest failure rate found)"
    print(f"{spec.name}: best of {len(r.history)} candidates ({r.computed} flown now): "
          f"{gains_text}{bound}")
    print(f"  on the {r.runs} tuning runs: {objective.name} {b.objective:.4g}, failure rate "
          f"{100 * b.failure_rate:.3g} % (95 % CI {_percent(b.failure_rate_ci95)})")
    v = r.verification
    if v is not None:
        for name, label in (("tuned", "tuned"), ("untuned", f"untuned ({untuned})")):
            s = v[name]
            obj = "" if s["objective"] is None or s["objective"] != s["objective"] else \
                f", {objective.name} {s['objective']:.4g}"
            print(f"  {label} on {v['runs']} fresh runs (seed {v['seed']}): {s['failures']} "
                  f"failed, failure rate {100 * s['failure_rate']:.3g} % (95 % CI "
                  f"{_percent(s['failure_rate_ci95'])}){obj}")
    print(f"  wrote {out}/tuned-spec.toml, tuned-scenario.toml, history.csv, tuning.json, "
          "tuning.png")
    return 0
