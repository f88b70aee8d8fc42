"""What a study writes in its folder: the tuned spec and scenario (TOML), the history (CSV
with its column sidecar), tuning.json and tuning.png."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from auvtrack.campaign import store
from auvtrack.config import files as io
from auvtrack.config.provenance import provenance

TUNING_FILES = ("tuned-spec.toml", "tuned-scenario.toml", "history.csv",
                "history.csv-metadata.json", "tuning.png", "tuning.json")  # tuning.json last
FOLDER_FILES = (*TUNING_FILES, ".tuning-state.json", ".lock")
# units of the seed laws' gains (normalized: T = L/U), by the last part of a key
_GAIN_UNITS = {"lambda": "1/T (a bandwidth: T = L/U, the time to travel one vehicle length "
                         "at the forward speed U)",
               "gamma": "the law's normalized adaptation-gain unit",
               "k": "the law's normalized switching-gain unit",
               "phi": "the law's normalized unit", "boundary_layer": "the law's normalized unit"}


def gain_column(key: str) -> str:
    """A gain's column in history.csv: its key, with its unit where the key does not say it
    (a bandwidth lambda is in 1/T: ``controller.lambda.0_per_T``)."""
    parts = key.split(".")
    if "lambda" in parts[1:2] and parts[0] == "controller":
        return f"{key}_per_T"
    return key


# --- TOML ------------------------------------------------------------------------------

def _is_table(v) -> bool:
    return isinstance(v, dict) and not ("dist" in v and not isinstance(v["dist"], dict))


def toml_document(data: dict, comment: str = "") -> str:
    """``data`` (nested tables) as a TOML document: values first, then one [table] per
    nested table; a distribution (a table with ``dist``) and arrays stay inline."""
    lines = [f"# {line}" for line in comment.splitlines()]

    def emit(table: dict, prefix: str) -> None:
        plain = {k: v for k, v in table.items() if not _is_table(v)}
        nested = {k: v for k, v in table.items() if _is_table(v)}
        if prefix and (plain or not nested):
            lines.extend(["", f"[{prefix}]"])
        lines.extend(f"{io.toml_key(k)} = {io.toml_value(v)}" for k, v in plain.items())
        for k, v in nested.items():
            emit(v, f"{prefix}.{io.toml_key(k)}" if prefix else io.toml_key(k))

    emit(data, "")
    return "\n".join(lines) + "\n"


def tuned_spec_toml(result) -> str:
    """The spec with the best gains set in its scenario: ``auvtrack montecarlo`` runs it."""
    spec = result.tuned_spec
    d = spec.data
    gains = ", ".join(f"{k} = {v:.6g}" for k, v in result.best.gains.items())
    data = {"name": f"{d['name']}-tuned",
            "description": f"{d['name']} with {gains} (auvtrack tune: {result.objective.text()}"
                           f" subject to a failure rate <= {result.max_failure_rate:g} on "
                           f"{result.runs} runs)" + (f"; {d['description']}"
                                                     if d["description"] else ""),
            "runs": spec.runs, "seed": d["seed"], "chunk_runs": spec.chunk_runs,
            "series_interval_T": d["series_interval_T"], "scenario": d["scenario"],
            "failure": d["failure"], "uncertain": d["uncertain"]}
    return toml_document(data, "written by auvtrack tune: run it with auvtrack montecarlo")


def tuned_scenario_toml(result) -> str:
    """The base scenario with the best gains: ``auvtrack run`` flies it."""
    return toml_document(result.tuned_spec.data["scenario"],
                         "written by auvtrack tune: the tuned spec's base scenario "
                         "(auvtrack run)")


# --- history and record ----------------------------------------------------------------

def history_columns(result) -> dict[str, np.ndarray]:
    h = result.history
    cols = {"candidate": np.array([c.number for c in h])}
    for g in result.gains:
        cols[gain_column(g.key)] = np.array([c.gains[g.key] for c in h])
    cols[result.objective.name] = np.array([c.objective for c in h])
    cols["failures"] = np.array([c.failures for c in h])
    cols["runs"] = np.array([c.runs for c in h])
    cols["failure_rate"] = np.array([c.failure_rate for c in h])
    cols["failure_rate_ci95_low"] = np.array([c.failure_rate_ci95[0] for c in h])
    cols["failure_rate_ci95_high"] = np.array([c.failure_rate_ci95[1] for c in h])
    cols["within_bound"] = np.array([c.failure_rate <= result.max_failure_rate for c in h])
    cols["best"] = np.array([c.number == result.best.number for c in h])
    return cols


def history_metadata(result, columns) -> dict:
    """Each column's units and meaning (W3C CSV on the Web metadata, as summary.csv's)."""
    from auvtrack.campaign.chunks import cf_attrs

    metric = cf_attrs(result.objective.metric)
    attrs = {"candidate": {"units": "1", "long_name": "candidate number, in the order the "
                           "sampler proposed them"},
             result.objective.name: {"units": metric["units"], "long_name":
                                     f"{result.objective.stat} over the runs that did not "
                                     f"fail of the {metric['long_name']}; empty: no run held"},
             "failures": {"units": "1", "long_name": "tuning runs that failed"},
             "runs": {"units": "1", "long_name": "tuning runs flown (the same for every "
                      "candidate)"},
             "failure_rate": {"units": "1", "long_name": "failures / runs (a fraction)"},
             "failure_rate_ci95_low": {"units": "1", "long_name": "Wilson 95 % interval of "
                                       "the failure rate, low end"},
             "failure_rate_ci95_high": {"units": "1", "long_name": "Wilson 95 % interval of "
                                        "the failure rate, high end"},
             "within_bound": {"long_name": f"failure rate <= {result.max_failure_rate:g}"},
             "best": {"long_name": "the candidate chosen"}}
    for g in result.gains:
        unit = _GAIN_UNITS.get(g.key.split(".")[1] if g.key.startswith("controller.")
                               and "." in g.key else "", "the quantity's normalized unit")
        attrs[gain_column(g.key)] = {"units": "1", "long_name": f"{g.key} ({g.scale} "
                                     f"scale, box {g.low:g} .. {g.high:g}), in {unit}"}
    return {"url": "history.csv", "spec": result.spec.name,
            "tableSchema": {"columns": [{"name": n, "titles": n, **attrs.get(n, {})}
                                        for n in columns]},
            "provenance": provenance(result.spec.sha256)}


def _candidate_json(c) -> dict:
    lo, hi = c.failure_rate_ci95
    return {"candidate": c.number, "gains": dict(c.gains), "objective": c.objective,
            "failures": c.failures, "runs": c.runs, "failure_rate": c.failure_rate,
            "failure_rate_ci95": [lo, hi]}


def tuning_record(result, identity: dict) -> dict:
    """tuning.json: the study, its best gains (failure rate with its Wilson 95 % interval
    on the tuning runs) and the verification on fresh runs."""
    import optuna

    best = {**_candidate_json(result.best), "within_bound": result.meets_bound}
    record = {
        "spec": result.spec.name, "spec_sha256": result.spec.sha256,
        "gains": [{"key": g.key, "low": g.low, "high": g.high, "scale": g.scale,
                   "untuned": result.untuned[g.key]} for g in result.gains],
        "objective": {"metric": result.objective.metric, "stat": result.objective.stat,
                      "over": "the runs that did not fail", "column": result.objective.name},
        "max_failure_rate": result.max_failure_rate,
        "failure_definition": {"verdict": "not stable", **dict(result.spec.failure)},
        "sampler": {"name": "optuna.samplers.TPESampler", "multivariate": True,
                    "seed": identity["sampler_seed"],
                    "startup_candidates": identity["startup_candidates"],
                    "optuna_version": optuna.__version__},
        "candidates": len(result.history),
        "tuning_runs": {"runs": result.runs, "seed": result.spec.seed,
                        "note": "every candidate flew the same drawn runs 0 .. runs-1 of the "
                                "spec's seed (common random numbers)"},
        "best": best,
        "verification": None if result.verification is None else {
            **result.verification,
            "note": "the best and the untuned gains, each on the same fresh runs (a seed "
                    "the search never saw); failure rates with Wilson 95 % intervals"},
        "provenance": provenance(result.spec.sha256),
    }
    if not result.meets_bound:
        record["best"]["note"] = (f"no candidate reached a failure rate <= "
                                  f"{result.max_failure_rate:g} on the tuning runs: the lowest "
                                  "failure rate found")
    return record


def write_results(result) -> None:
    """The result set in ``result.out``, swapped in at once with its journal and lock kept
    (``campaign.store.replace_final_files``): the folder holds the previous set or this
    one, never a mix, even if the process is killed."""
    from auvtrack.tuning._figure import tuning_figure

    out = Path(result.out)
    columns = history_columns(result)
    files = {"tuned-spec.toml": tuned_spec_toml(result).encode(),
             "tuned-scenario.toml": tuned_scenario_toml(result).encode(),
             "history.csv": io.csv_text(columns).encode(),
             "history.csv-metadata.json": io.to_json(history_metadata(result, columns)).encode(),
             "tuning.png": tuning_figure(result),
             "tuning.json": io.to_json(result.record).encode()}
    with store.uninterrupted():
        store.replace_final_files(out, files, final=TUNING_FILES)  # journal and lock kept
