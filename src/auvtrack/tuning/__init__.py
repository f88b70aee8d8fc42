"""Robust tuning: a law's gains chosen against what is not known about the vehicle (a
campaign spec's uncertainty), then verified on runs the search has not seen.

::

    from auvtrack.config.spec import load_spec
    from auvtrack.tuning import tune

    spec = load_spec("montecarlo-physical-computed-torque")
    result = tune(spec, ["controller.lambda.0=0.3:5:log", "controller.lambda.1=0.3:5:log"],
                  objective="tail_rms_error_y_L:cvar95", max_failure_rate=0.02,
                  candidates=40, runs=200, out="ct-tuning")
    result.best.gains, result.verification["tuned"]["failure_rate_ci95"]

* :func:`tune`: an Optuna study (TPE sampler, seeded: the same arguments give the same
  study) over a box of gains (:class:`Gain`, ``KEY=LOW:HIGH[:log]`` with any ``--set``
  key), each candidate flown on the same drawn runs (common random numbers) on the batch
  engine; the objective (:class:`Objective`, ``METRIC[:STAT]``) over the runs that held,
  subject to a failure-rate bound (the spec's ``[failure]`` test). Resumable: the study is
  journaled in its folder after every candidate. The best and the untuned gains then fly
  a fresh campaign each.
* :func:`evaluate`: one candidate on a spec's runs (an :class:`Evaluation`: verdicts,
  metrics, failures, per run).
"""
from auvtrack.tuning._evaluate import Evaluation, evaluate
from auvtrack.tuning._outputs import FOLDER_FILES, TUNING_FILES
from auvtrack.tuning._space import (Gain, Objective, candidate_spec, parse_gain, parse_objective,
                                    with_overrides)
from auvtrack.tuning._study import (STATE_FILE, Candidate, TuningResult, best_of, tune,
                                    verify_seed_of)

__all__ = ["Candidate", "Evaluation", "FOLDER_FILES", "Gain", "Objective", "STATE_FILE",
           "TUNING_FILES", "TuningResult", "best_of", "candidate_spec", "evaluate",
           "parse_gain", "parse_objective", "tune", "verify_seed_of", "with_overrides"]
