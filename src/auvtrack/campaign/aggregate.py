"""Campaign statistics: failure rate with a Wilson interval, quantiles, CVaR, drivers.

* failure rate k/n with the Wilson score interval (95 %: z = 1.95996);
* quantiles (5, 50, 95 %, numpy's linear rule) and CVaR at 95 % (the mean of the worst
  ⌈0.05 n⌉ values) of the performance metrics, over the runs that did not fail
  (a failed run's metrics stop where it failed and are not comparable);
* failure drivers: for a numeric input, Cliff's δ = 2·AUC - 1 between failed and other
  runs (AUC: the Mann-Whitney probability that a failed run's value exceeds another
  run's), with the point-biserial correlation and both means; for a choice, Cramér's V
  of the value × outcome table and the failure rate per value. Ranked by |δ| or V
  (both in [0, 1], 0: no association);
* sensitivity: Spearman's ρ of each numeric input with each RMS error, over those runs.

The statistics are scipy.stats': ``binomtest(...).proportion_ci(method="wilson")``,
``mannwhitneyu`` (its U over n₁n₀ is the AUC), ``pointbiserialr``, ``spearmanr`` and
``contingency.association(method="cramer")``; an undefined one (a constant input, one
class only) is NaN here and null in the JSON.
"""
from __future__ import annotations

import math
import warnings

import numpy as np
from scipy import stats
from scipy.stats.contingency import association

QUANTILES = (0.05, 0.5, 0.95)
PERFORMANCE = ("rms_error_y_L", "rms_error_psi_deg", "tail_rms_error_y_L",
               "tail_rms_error_psi_deg", "max_error_y_L", "max_error_psi_deg",
               "max_abs_rudder_cmd_deg", "saturated_fraction")
SENSITIVITY = ("rms_error_y_L", "rms_error_psi_deg")
N_WORST = 5


def wilson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k/n (n = 0: nothing known, [0, 1])."""
    if n == 0:
        return (0.0, 1.0)
    ci = stats.binomtest(int(k), int(n)).proportion_ci(confidence_level=level, method="wilson")
    return (float(ci.low), float(ci.high))


def cvar(values: np.ndarray, level: float = 0.95) -> float:
    """Mean of the worst (largest) ⌈(1 - level)·n⌉ values."""
    v = np.sort(np.asarray(values, float))
    if v.size == 0:
        return math.nan
    k = max(1, math.ceil(round((1.0 - level) * v.size, 9)))
    return float(v[-k:].mean())


def auc(x: np.ndarray, positive: np.ndarray) -> float:
    """P(x of a positive > x of a negative) + ½ P(tie): the Mann-Whitney U of the positives
    over n₁n₀."""
    x, positive = np.asarray(x, float), np.asarray(positive, bool)
    n1, n0 = int(positive.sum()), int((~positive).sum())
    if n1 == 0 or n0 == 0:
        return math.nan
    u = stats.mannwhitneyu(x[positive], x[~positive], alternative="two-sided",
                           method="asymptotic").statistic  # U alone: no exact p-value
    return float(u / (n1 * n0))


def _defined(f, *columns, min_n: int = 2) -> float:
    """``f(*columns)``, NaN where it is undefined (a constant column, too few values)."""
    if len(columns[0]) < min_n or any(np.ptp(np.asarray(c, float)) == 0 for c in columns):
        return math.nan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", stats.ConstantInputWarning)
        return float(f(*columns).statistic)


def point_biserial(x: np.ndarray, positive: np.ndarray) -> float:
    return _defined(stats.pointbiserialr, np.asarray(positive, float), np.asarray(x, float))


def spearman(x: np.ndarray, y: np.ndarray) -> float:
    return _defined(stats.spearmanr, np.asarray(x, float), np.asarray(y, float), min_n=3)


def cramers_v(codes: np.ndarray, positive: np.ndarray, n_values: int) -> float:
    """Cramér's V of a (value × failed) contingency table (values never drawn left out)."""
    table = np.zeros((n_values, 2))
    np.add.at(table, (np.asarray(codes).astype(int), np.asarray(positive).astype(int)), 1.0)
    table = table[table.sum(axis=1) > 0]
    if table.shape[0] < 2 or np.any(table.sum(axis=0) == 0):
        return math.nan
    return float(association(table.astype(np.int64), method="cramer"))


def _numeric_driver(name: str, x: np.ndarray, failed: np.ndarray) -> dict:
    a = auc(x, failed)
    return {"input": name, "kind": "numeric", "strength": abs(2 * a - 1) if a == a else None,
            "cliffs_delta": 2 * a - 1 if a == a else None, "auc": a if a == a else None,
            "point_biserial_r": _none(point_biserial(x, failed)),
            "mean_failed": float(x[failed].mean()), "mean_other": float(x[~failed].mean())}


def _choice_driver(name: str, codes: np.ndarray, failed: np.ndarray, values: list) -> dict:
    rates = {}
    for i, v in enumerate(values):
        sel = codes == i
        rates[str(v)] = float(failed[sel].mean()) if sel.any() else None
    v = cramers_v(codes, failed, len(values))
    return {"input": name, "kind": "choice", "strength": _none(v), "cramers_v": _none(v),
            "failure_rate_by_value": rates}


def _none(x: float):
    return None if x is None or x != x else float(x)


def failure_drivers(inputs: np.ndarray, names, failed: np.ndarray, choices: dict) -> list[dict]:
    """Inputs ranked by their association with failure (needs failed and other runs)."""
    if failed.all() or not failed.any():
        return []
    out = []
    for j, name in enumerate(names):
        col = inputs[:, j]
        if name in choices:
            out.append(_choice_driver(name, col, failed, choices[name]))
        else:
            out.append(_numeric_driver(name, col, failed))
    return sorted(out, key=lambda d: -(d["strength"] or 0.0))


def sensitivity(inputs: np.ndarray, names, metrics: dict, ok: np.ndarray,
                choices: dict) -> dict:
    """Spearman ρ of each numeric input with each RMS error, over the runs that held."""
    out = {}
    for m in SENSITIVITY:
        y = np.asarray(metrics[m])[ok]
        out[m] = {name: _none(spearman(inputs[ok, j], y))
                  for j, name in enumerate(names) if name not in choices}
    return out


def summary_stats(values: np.ndarray) -> dict:
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"n": 0}
    qs = np.quantile(v, QUANTILES)
    return {"n": int(v.size), **{f"q{round(q * 100):02d}": float(x) for q, x in zip(QUANTILES, qs)},
            "mean": float(v.mean()), "max": float(v.max()), "cvar95": cvar(v)}


def aggregate(failed: np.ndarray, verdicts: np.ndarray, metrics: dict[str, np.ndarray],
              inputs: np.ndarray, names, choices: dict, runs: np.ndarray,
              worst_metric: str = "rms_error_y_L") -> dict:
    """The campaign's aggregate (JSON-ready)."""
    failed = np.asarray(failed, bool)
    n, k = failed.size, int(failed.sum())
    low, high = wilson(k, n)
    ok = ~failed
    verdict_counts = {str(v): int(c) for v, c in zip(*np.unique(verdicts, return_counts=True))}
    perf = {m: summary_stats(np.asarray(metrics[m])[ok]) for m in PERFORMANCE}
    return {
        "runs": n, "failures": k, "failure_rate": k / n if n else math.nan,
        "failure_rate_ci95": [low, high], "verdicts": verdict_counts,
        "performance_over_non_failed_runs": perf,
        "worst_runs": worst_runs(failed, metrics, inputs, names, choices, runs, worst_metric),
        "failure_drivers": failure_drivers(inputs, names, failed, choices),
        "sensitivity_spearman": sensitivity(inputs, names, metrics, ok, choices),
    }


def worst_runs(failed, metrics, inputs, names, choices, runs, metric: str) -> list[dict]:
    """The N_WORST worst runs: failures first (earliest failure first), then by ``metric``."""
    t_end = np.asarray(metrics["t_end_T"])
    score = np.where(failed, np.inf, np.nan_to_num(np.asarray(metrics[metric]), nan=np.inf))
    order = np.lexsort((np.where(failed, t_end, 0.0), -score))[:N_WORST]
    out = []
    for i in order:
        row = {"run": int(runs[i]), "failed": bool(failed[i]), "t_end_T": float(t_end[i]),
               metric: _none(float(metrics[metric][i]))}
        for j, name in enumerate(names):
            v = inputs[i, j]
            row[name] = choices[name][int(v)] if name in choices else float(v)
        out.append(row)
    return out
