"""The entry points ``auvtrack.simulate``, ``simulate_batch`` and ``simulate_python``: a
scenario with an ``[estimator]`` flies its law on the navigation filter's estimate
(``engine.estimated``), any other on the true state (``engine.simulate``, ``engine.batch``,
``engine.python_loop``, which refuse an estimator)."""
from __future__ import annotations

import dataclasses
from typing import Callable, Sequence

from auvtrack.engine import batch, estimated, python_loop
from auvtrack.engine import simulate as truth
from auvtrack.engine.simulate import Result, Scenario


def simulate(scenario: Scenario, run_id: int = 0,
             progress: Callable[[int, int], None] | None = None) -> Result:
    """``engine.simulate.simulate``, or on the estimate with an ``[estimator]``."""
    if scenario.estimator is not None:
        return estimated.simulate_estimated(scenario, run_id, progress)
    return truth.simulate(scenario, run_id, progress)


def simulate_batch(scenarios: Sequence[Scenario], save_every: int | None = 0,
                   workers: int | None = None, run_ids: Sequence[int] | None = None,
                   progress=None, loop: str = "auto") -> batch.BatchResult:
    """``engine.batch.simulate_batch``; the runs with an ``[estimator]`` fly on their
    estimate, run by run on ``workers`` threads
    (``engine.estimated.simulate_batch_estimated``)."""
    if any(sc.estimator is not None for sc in scenarios):
        return estimated.simulate_batch_estimated(scenarios, save_every, workers, run_ids,
                                                  progress, loop)
    return batch.simulate_batch(scenarios, save_every, workers, run_ids, progress, loop)


def simulate_python(scenario: Scenario, law: Callable, control_period: float | None = None,
                    run_id: int = 0, progress: Callable[[int, int], None] | None = None,
                    source: str = "a Python callable", source_sha256: str = "") -> Result:
    """``engine.python_loop.simulate_python``, or on the estimate with an ``[estimator]``."""
    if scenario.estimator is None:
        return python_loop.simulate_python(scenario, law, control_period, run_id, progress,
                                           source, source_sha256)
    sc = python_loop.python_scenario(scenario, law, control_period, source, source_sha256)
    if hasattr(law, "reset"):
        law.reset(scenario)
    res = estimated.simulate_estimated(dataclasses.replace(scenario, settings=sc.settings),
                                       run_id, progress, law=law)
    return dataclasses.replace(res, scenario=sc)
