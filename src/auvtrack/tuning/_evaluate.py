"""One candidate's gains flown on a campaign's runs, in this process on the batch engine.

Every run's inputs and sensor noise are functions of (spec seed, run index) alone
(:meth:`~auvtrack.config.spec.CampaignSpec.draw`), so every candidate flies the very same
drawn runs (common random numbers): two candidates' difference is that of their gains,
not of their samples. The runs are simulated as one stacked batch, as a campaign's chunk
is (:func:`~auvtrack.campaign.chunks.compute_chunk`): the same numbers, run by run.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from auvtrack.campaign import aggregate as agg
from auvtrack.campaign.chunks import run_stacked
from auvtrack.config.spec import METRIC_NAMES, CampaignSpec
from auvtrack.control.laws import SPRWarning
from auvtrack.core import sim as core
from auvtrack.engine import packing
from auvtrack.tuning._space import Objective, candidate_spec


@dataclass(frozen=True)
class Evaluation:
    """A candidate flown on runs 0 .. n-1 of a spec (its seed): per-run outcomes."""

    gains: dict[str, float]
    seed: int
    runs: np.ndarray                 # run indices
    inputs: dict[str, np.ndarray]    # drawn values by uncertain key (a choice: its index)
    verdicts: np.ndarray             # str per run
    metrics: dict[str, np.ndarray]   # every metric of METRIC_NAMES per run (NaN: none)
    failed: np.ndarray               # bool per run: the spec's failure test

    @property
    def failures(self) -> int:
        return int(self.failed.sum())

    @property
    def failure_rate(self) -> float:
        return self.failures / self.failed.size

    @property
    def failure_rate_ci95(self) -> tuple[float, float]:
        """Wilson score interval of the failure rate (95 %)."""
        return agg.wilson(self.failures, self.failed.size)

    def objective(self, objective: Objective) -> float:
        """The objective's statistic over the runs that did not fail (NaN if none held)."""
        return objective.of(self.metrics[objective.metric][~self.failed])

    def summary(self, objective: Objective) -> dict:
        """JSON-ready: runs, failures, failure rate with its interval, the objective and the
        verdict counts."""
        verdicts = {str(v): int(c) for v, c in zip(*np.unique(self.verdicts,
                                                             return_counts=True))}
        return {"gains": dict(self.gains), "seed": self.seed, "runs": int(self.failed.size),
                "failures": self.failures, "failure_rate": self.failure_rate,
                "failure_rate_ci95": list(self.failure_rate_ci95),
                "objective": self.objective(objective), "verdicts": verdicts}


def evaluate(spec: CampaignSpec, gains: dict[str, float], runs: int | None = None,
             seed: int | None = None, workers: int | None = None) -> Evaluation:
    """Fly runs 0 .. ``runs``-1 of ``spec`` (seed ``seed``, default the spec's) with the
    gain keys set to their values (``{}``: the spec as it is). ``workers``: threads (None:
    all cores). Ctrl-C stops it within about a second (KeyboardInterrupt)."""
    if runs is not None or seed is not None:
        spec = spec.with_options(runs=runs, seed=seed)
    candidate = candidate_spec(spec, gains) if gains else spec
    index = np.arange(candidate.runs, dtype=np.int64)
    inputs = candidate.draw(index)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SPRWarning)
        packing.validate(candidate, index, inputs)
        k, _ = packing.stacked_inputs(candidate, index, inputs)
    outcome = run_stacked(candidate.base, k, 0, workers)
    matrix = outcome.metrics()
    metrics = {name: matrix[:, j] for j, name in enumerate(METRIC_NAMES)}
    verdicts = np.array(core.STATUS_NAMES, dtype=str)[outcome.status]
    return Evaluation({k: float(v) for k, v in gains.items()}, candidate.seed, index, inputs,
                      verdicts, metrics, candidate.is_failure(verdicts, metrics))
