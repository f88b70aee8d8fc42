"""The search: an Optuna study (TPE, seeded) over the gains' box, each candidate flown on
the same drawn runs, the study journaled after every candidate so that a rerun with the
same arguments continues it and ends with the same study; then the verification of the
best and the untuned gains on fresh runs.

Resuming replays the journal through a new study with the same seeded sampler: each
journaled candidate is asked again (and must come out as journaled, else the folder is
refused) and told its journaled result instead of being flown again, so the sampler's
state, and every later candidate, is that of an uninterrupted study.
"""
from __future__ import annotations

import contextlib
import json
import math
import sys
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable


from auvtrack.campaign import aggregate as agg
from auvtrack.campaign import store
from auvtrack.campaign.chunks import code_fingerprint, law_fingerprint
from auvtrack.campaign.run import validate_draws
from auvtrack.config import files as io
from auvtrack.config.spec import MAX_SEED, CampaignSpec
from auvtrack.control.laws import SPRWarning
from auvtrack.engine import interrupt
from auvtrack.engine.progress import Progress
from auvtrack.schema import ConfigError
from auvtrack.tuning._evaluate import Evaluation, evaluate
from auvtrack.tuning._space import (Gain, Objective, candidate_spec, check_gains, parse_gain,
                                    parse_objective, value_of)

FORMAT = "auvtrack-tuning-1"
STATE_FILE = ".tuning-state.json"
STARTUP_TRIALS = 10  # random candidates before TPE models the study (Optuna's default)


def optuna_module():
    """Optuna, or one line saying how to install it."""
    try:
        import optuna
    except ImportError:
        raise ConfigError("auvtrack tune needs Optuna: pip install 'auvtrack[tune]' (or pip "
                          "install optuna)") from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


@dataclass(frozen=True)
class Candidate:
    """One evaluated candidate of the study, on the tuning runs."""

    number: int
    gains: dict[str, float]
    objective: float  # NaN: no run held
    failures: int
    runs: int

    @property
    def failure_rate(self) -> float:
        return self.failures / self.runs

    @property
    def failure_rate_ci95(self) -> tuple[float, float]:
        return agg.wilson(self.failures, self.runs)

    def record(self) -> dict:
        return {"number": self.number, "gains": dict(self.gains),
                "objective": None if math.isnan(self.objective) else self.objective,
                "failures": self.failures, "runs": self.runs}

    @classmethod
    def from_record(cls, r: dict) -> Candidate:
        objective = math.nan if r["objective"] is None else float(r["objective"])
        return cls(int(r["number"]), {k: float(v) for k, v in r["gains"].items()}, objective,
                   int(r["failures"]), int(r["runs"]))


def best_of(history, max_failure_rate: float) -> tuple[Candidate, bool]:
    """(best candidate, whether it meets the bound): the lowest objective among those whose
    failure rate is within the bound; if none is, the lowest failure rate (then the lowest
    objective). Ties go to the earlier candidate."""
    def objective(c):
        return c.objective if not math.isnan(c.objective) else math.inf

    feasible = [c for c in history if c.failure_rate <= max_failure_rate]
    if feasible:
        return min(feasible, key=lambda c: (objective(c), c.number)), True
    return min(history, key=lambda c: (c.failure_rate, objective(c), c.number)), False


@dataclass(frozen=True)
class TuningResult:
    """A finished study: its history, best candidate and verification."""

    spec: CampaignSpec            # as given (its runs: those of the tuned spec)
    gains: tuple[Gain, ...]
    objective: Objective
    max_failure_rate: float
    runs: int                     # tuning runs per candidate
    history: tuple[Candidate, ...]
    best: Candidate
    meets_bound: bool
    untuned: dict                 # the spec's own value of each gain key
    verification: dict | None     # {"runs", "seed", "tuned": summary, "untuned": summary}
    computed: int                 # candidates flown by this call (the others: journaled)
    out: Path | None = None
    record: dict = field(default_factory=dict)  # tuning.json

    @property
    def tuned_spec(self) -> CampaignSpec:
        """The spec with the best gains set (runnable by ``auvtrack montecarlo``)."""
        return candidate_spec(self.spec, self.best.gains)


def _identity(spec: CampaignSpec, gains, objective: Objective, bound: float, runs: int,
              sampler_seed: int) -> dict:
    """What decides the study: a journal of other arguments is refused, not mixed in."""
    import optuna

    return {"spec_sha256": spec.sha256, "gains": [g.text() for g in gains],
            "objective": objective.text(), "max_failure_rate": bound, "runs": runs,
            "sampler": "TPESampler", "sampler_seed": sampler_seed,
            "startup_candidates": STARTUP_TRIALS, "optuna": optuna.__version__,
            "code_fingerprint": code_fingerprint(), "law_fingerprint": law_fingerprint(spec)[0]}


def _read_state(out: Path | None, identity: dict) -> dict:
    state = {"format": FORMAT, "study": identity, "candidates": [], "verification": {}}
    path = None if out is None else Path(out) / STATE_FILE
    if path is None or not path.is_file():
        return state
    try:
        old = json.loads(path.read_text())
    except (OSError, ValueError):
        raise ConfigError(f"{path}: unreadable study journal; delete it to start the study "
                          "again") from None
    if not isinstance(old, dict) or old.get("format") != FORMAT:
        raise ConfigError(f"{path}: not an auvtrack study journal ({FORMAT})")
    for k, v in identity.items():
        if old.get("study", {}).get(k) != v:
            raise ConfigError(f"--out {out}: holds a study of other arguments ({k}: "
                              f"{old.get('study', {}).get(k)!r} there, {v!r} here); use "
                              "another --out or delete that folder")
    state["candidates"] = list(old.get("candidates", []))
    state["verification"] = dict(old.get("verification", {}))
    return state


def _write_state(out: Path | None, state: dict) -> None:
    if out is not None:
        with store.uninterrupted():
            io.atomic_write_text(Path(out) / STATE_FILE, io.to_json(state))


def _sampler(optuna, seed: int):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # multivariate TPE is "experimental"
        return optuna.samplers.TPESampler(seed=seed, n_startup_trials=STARTUP_TRIALS,
                                          multivariate=True)


def _same_gains(a: dict, b: dict) -> bool:
    return list(a) == list(b) and all(float(a[k]) == float(b[k]) for k in a)


def verify_seed_of(spec: CampaignSpec) -> int:
    """The default seed of the verification runs: the spec's seed + 1 (fresh draws: every
    input of run i depends on (seed, key, i))."""
    return (spec.seed + 1) % (MAX_SEED + 1)


def tune(spec: CampaignSpec, gains, objective="tail_rms_error_y_L:mean",
         max_failure_rate: float = 0.05, candidates: int = 40, runs: int = 200,
         sampler_seed: int = 0, verify_runs: int = 1000, verify_seed: int | None = None,
         out: Path | None = None, workers: int | None = None, progress: bool | None = None,
         stream=None, on_candidate: Callable[[Candidate], None] | None = None) -> TuningResult:
    """Tune ``gains`` (:class:`Gain` or ``"KEY=LOW:HIGH[:log]"`` texts) of ``spec`` to
    minimize ``objective`` (``"METRIC[:STAT]"`` over the runs that held) among the gains
    whose failure rate on the ``runs`` tuning runs (runs 0 .. runs-1 of the spec's seed, the
    same for every candidate) is at most ``max_failure_rate``; ``candidates`` evaluations
    by Optuna's TPE sampler seeded with ``sampler_seed``. Then the best and the untuned
    gains each fly ``verify_runs`` fresh runs (seed ``verify_seed``, default the spec's + 1;
    0: no verification).

    ``out``: a folder for the study journal and the results (:func:`write_results`); a
    rerun with the same arguments continues the journaled study (more ``candidates``
    extend it). ``on_candidate(candidate)`` is called after each candidate is journaled.
    Ctrl-C stops within about a second (KeyboardInterrupt), the journal intact.
    """
    optuna = optuna_module()
    gains = check_gains(spec, [parse_gain(g) if isinstance(g, str) else g for g in gains])
    objective = parse_objective(objective) if isinstance(objective, str) else objective
    if not 0.0 <= max_failure_rate <= 1.0:
        raise ConfigError(f"--max-failure-rate {max_failure_rate:g}: must be in 0 .. 1")
    for name, value, low in (("candidates", candidates, 1), ("runs", runs, 1),
                             ("verify-runs", verify_runs, 0), ("sampler-seed", sampler_seed, 0)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ConfigError(f"--{name} {value!r}: expected a whole number >= {low}")
    tuning = spec.with_options(runs=runs)
    verify_seed = verify_seed_of(spec) if verify_seed is None else verify_seed
    if verify_runs and verify_seed == spec.seed:
        raise ConfigError(f"--verify-seed {verify_seed}: is the seed of the tuning runs; the "
                          "verification needs fresh runs (another seed)")
    fresh = spec.with_options(runs=verify_runs, seed=verify_seed) if verify_runs else None
    untuned = {g.key: value_of(spec.base, g.key, f"--gain {g.text()}") for g in gains}
    identity = _identity(spec, gains, objective, float(max_failure_rate), runs, sampler_seed)
    stream = stream if stream is not None else sys.stderr
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SPRWarning)  # shown once, for the spec's base
        for s in (tuning, fresh):  # a draw the scenario rules reject: before any work
            if s is not None:
                validate_draws(s, stream=stream, progress=progress)
    if out is not None:
        out = Path(out)
        io.recover_result_set(out)  # what a kill during the last swap left: put right
        check_folder(out)
    lock = store.locked(out) if out is not None else contextlib.nullcontext()
    with lock:
        if out is not None:
            store.remove_partials(out)  # what a killed write left (never a whole file)
        state = _read_state(out, identity)
        history, computed = _search(optuna, tuning, gains, objective, max_failure_rate,
                                    candidates, sampler_seed, state, out, workers, progress,
                                    stream, on_candidate)
        best, meets = best_of(history, max_failure_rate)
        verification = _verify(fresh, best, objective, state, out, workers, progress,
                               stream) if fresh is not None else None
        result = TuningResult(spec, gains, objective, float(max_failure_rate), runs,
                              tuple(history), best, meets, untuned, verification, computed, out)
        from auvtrack.tuning._outputs import tuning_record, write_results

        result = _with_record(result, tuning_record(result, identity))
        if out is not None and not _unchanged(result):
            write_results(result)
    return result


def _unchanged(result: TuningResult) -> bool:
    """The folder already holds this very result set (a rerun of a finished study): it
    is left as it is."""
    from auvtrack.tuning._outputs import TUNING_FILES, history_columns

    out = Path(result.out)
    try:
        old = json.loads((out / "tuning.json").read_text())
        history = (out / "history.csv").read_text()
    except (OSError, ValueError):
        return False
    new = json.loads(io.to_json(result.record))
    old.pop("provenance", None)
    new.pop("provenance", None)
    return old == new and history == io.csv_text(history_columns(result)) and \
        all((out / n).is_file() for n in TUNING_FILES)


def _with_record(result: TuningResult, record: dict) -> TuningResult:
    import dataclasses

    return dataclasses.replace(result, record=record)


def owned(name: str) -> bool:
    """A file of a study's folder: its results, journal and lock, or the temporary of a
    write a kill cut short."""
    from auvtrack.tuning._outputs import FOLDER_FILES

    return name in FOLDER_FILES or (name.startswith(".") and name.endswith(".part"))


def check_folder(out: Path) -> None:
    """Refuse an ``out`` holding anything but a study's files (one line)."""
    io.check_output_dir(out)
    foreign = io.foreign_entries(out, owned)
    if foreign:
        raise ConfigError(f"--out {out}: not empty and holds {foreign[0]!r}, which is not a "
                          "file of a tuning study; give an empty or new folder (a study's own "
                          "folder is resumed)")


def _search(optuna, tuning: CampaignSpec, gains, objective: Objective, bound: float,
            candidates: int, sampler_seed: int, state: dict, out, workers, progress, stream,
            on_candidate):
    distributions = {g.key: optuna.distributions.FloatDistribution(g.low, g.high, log=g.log)
                     for g in gains}
    study = optuna.create_study(sampler=_sampler(optuna, sampler_seed), direction="minimize")
    journal = state["candidates"]
    history: list[Candidate] = []
    computed = 0
    done = min(len(journal), candidates)
    with Progress(candidates, f"{tuning.name}: tuning ({tuning.runs} runs each)",
                  unit="candidates", done=done, stream=stream, live=progress) as bar:
        for number in range(candidates):
            interrupt.check()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # Optuna's notes on experimental options
                trial = study.ask(distributions)
            params = {g.key: float(trial.params[g.key]) for g in gains}
            new = number >= len(journal)
            if not new:
                c = Candidate.from_record(journal[number])
                if not _same_gains(c.gains, params):
                    raise ConfigError(f"{out / STATE_FILE}: candidate {number} was "
                                      f"{c.gains}, the sampler now proposes {params} (another "
                                      "Optuna?); use another --out or delete that folder")
            else:
                e = evaluate(tuning, params, workers=workers)
                c = Candidate(number, params, e.objective(objective), e.failures, e.runs.size)
                journal.append(c.record())
                _write_state(out, state)
                computed += 1
                bar.advance(1)
            trial.set_constraint("failure_rate", c.failure_rate - bound)
            study.tell(trial, c.objective if not math.isnan(c.objective) else math.inf)
            history.append(c)
            if new and on_candidate is not None:
                on_candidate(c)
    return history, computed


def _verify(fresh: CampaignSpec, best: Candidate, objective: Objective, state: dict, out,
            workers, progress, stream) -> dict:
    """The best and the untuned gains on the fresh runs (journaled: a rerun reuses them)."""
    kept = state["verification"]
    summaries = {}
    todo = [("tuned", best.gains), ("untuned", {})]
    with Progress(fresh.runs * 2, f"{fresh.name}: verifying on fresh runs (seed "
                  f"{fresh.seed})", stream=stream, live=progress) as bar:
        for name, gains in todo:
            old = kept.get(name)
            if old is not None and _same_gains(old["gains"], gains) \
                    and old["runs"] == fresh.runs and old["seed"] == fresh.seed:
                summaries[name] = old
                bar.advance(fresh.runs)
                continue
            e: Evaluation = evaluate(fresh, gains, workers=workers)
            summaries[name] = e.summary(objective)
            kept[name] = summaries[name]
            _write_state(out, state)
            bar.advance(fresh.runs)
    return {"runs": fresh.runs, "seed": fresh.seed, **summaries}


__all__ = ["Candidate", "TuningResult", "best_of", "tune", "verify_seed_of"]
