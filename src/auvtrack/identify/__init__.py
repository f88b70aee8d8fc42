"""Identification of a vehicle's derivatives from trial logs (``auvtrack identify``).

:func:`identify_vehicle` fits the free derivatives of a base vehicle file to CSV logs by
output-error least squares on the model's own plant (grey box), with standard errors, 95 %
intervals, correlations and a plain-words verdict; :mod:`auvtrack.identify.outputs` writes
the identified vehicle file, ``identification.json`` and a Monte Carlo spec;
:func:`auvtrack.identify.design.predict` gives the standard errors a trial would give.
"""
from auvtrack.identify.design import TrialPrediction, predict
from auvtrack.identify.fit import (ExperimentFit, IdentificationResult, default_free,
                                   identify_vehicle)
from auvtrack.identify.logs import Log, log_table, parse_log, read_log

__all__ = ["ExperimentFit", "IdentificationResult", "Log", "TrialPrediction", "default_free",
           "identify_vehicle", "log_table", "parse_log", "predict", "read_log"]
