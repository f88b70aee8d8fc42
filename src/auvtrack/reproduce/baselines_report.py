"""Report section: the LQR and PID baselines beside the seed's three laws (not in the seed).

The same common scenario set as the comparison section (``comparison.conditions``: the
three seed references × nominal, 10 %/20 % disturbance under each reading, 10 %/50 %
parameter variation; ideal rudders and the 30° limit), run for all five laws.
"""
from __future__ import annotations

import dataclasses
import math
import statistics

from auvtrack.config import files as io
from auvtrack.reproduce.comparison import KINDS, ComparisonOptions, Condition, build, conditions, to_row
from auvtrack.reproduce.comparison_report import csv_rows
from auvtrack.engine.progress import Parts
from auvtrack.reproduce.report import Paragraph, Section, Table, fmt
from auvtrack.reproduce.seed import SEED_REFERENCES
from auvtrack.reproduce import runs

BASELINES = {"lqr": "baseline-lqr", "pid": "baseline-pid"}
LABEL = {"computed_torque": "computed torque (seed)", "adaptive": "adaptive CT (seed)",
         "sliding": "sliding (seed)", "lqr": "LQR (baseline)", "pid": "PID (baseline)"}


def controller_for(kind: str, cond: Condition):
    if kind in BASELINES:
        return runs.builtin(BASELINES[kind]).controller
    return runs.seed_controller(kind, for_variation=cond.family == "variation")


def run_rows(opts: ComparisonOptions, progress: Parts) -> list:
    rows = []
    for ref_kind in SEED_REFERENCES:
        for kind in (*KINDS, *BASELINES):
            basis = None
            for limit in opts.limits_deg:
                for cond in conditions(opts):
                    sc = build("computed_torque", ref_kind, cond, limit, basis or 0.0, opts)
                    sc = dataclasses.replace(sc, controller=controller_for(kind, cond),
                                             name=f"baselines-{kind}-{ref_kind}")
                    res = runs.run(sc, progress)
                    if basis is None:  # nominal, ideal rudders: the law's own maximum input
                        basis = res.metrics["max_abs_rudder_cmd_deg"]
                    rows.append(to_row(ref_kind, cond, kind, limit, res))
    return rows


def _limit(lim: float) -> str:
    return "ideal rudders" if math.isinf(lim) else f"{lim:g}° limit"


def summary_table(rows, opts: ComparisonOptions) -> Table:
    body = []
    for kind in (*KINDS, *BASELINES):
        for limit in opts.limits_deg:
            sel = [r for r in rows if r.kind == kind and r.limit_deg == limit]
            ok = [r for r in sel if r.stable]
            tails = [r.tail_rms_y_L for r in ok if r.tail_rms_y_L is not None]
            body.append((LABEL[kind], _limit(limit), f"{len(ok)} of {len(sel)}",
                         fmt(statistics.median(r.rms_y_L for r in ok), 3) if ok else "-",
                         fmt(max(tails), 3) if tails else "-",
                         fmt(statistics.median(r.max_rudder_deg for r in ok), 3) if ok else "-"))
    return Table(("controller", "rudders", "stable runs", "median RMS ỹ [L]",
                  "worst tail RMS ỹ [L]", "median max |δ| [deg]"), tuple(body),
                 "Five laws on the common scenarios (stable runs only in the error columns)")


def baseline_table(rows, limit: float) -> Table:
    body = tuple((r.reference, r.condition.label, LABEL[r.kind],
                  "yes" if r.stable else f"no ({r.verdict})", fmt(r.rms_y_L, 3),
                  fmt(r.rms_psi_deg, 3), fmt(r.tail_rms_y_L, 3),
                  fmt(r.max_rudder_deg, 4) if r.stable else "-")
                 for r in rows if r.kind in BASELINES and r.limit_deg == limit)
    return Table(("reference", "condition", "controller", "stable", "RMS ỹ [L]",
                  "RMS ψ̃ [deg]", "tail RMS ỹ [L]", "max |δ| [deg]"), body,
                 f"The baselines on the common scenarios, {_limit(limit)}")


def run(opts: ComparisonOptions, progress: Parts) -> Section:
    n = len(SEED_REFERENCES) * (len(KINDS) + len(BASELINES)) * len(conditions(opts)) * len(
        opts.limits_deg)
    progress.begin("baselines", n)
    rows = run_rows(opts, progress)
    progress.end()
    lqr = runs.builtin("baseline-lqr").controller
    pid = runs.builtin("baseline-pid").controller
    blocks = (
        Paragraph("Not in the seed: two standard laws a user would compare the seed's against, "
                  "on the comparison section's scenarios (same references, disturbances under "
                  "both readings — the primary reading's 'maximum input value' being each "
                  "law's own undisturbed maximum — parameter variation, ideal rudders and the "
                  f"30° limit; {opts.horizon_T:g} T, dt = {opts.dt_T:g} T). LQR: gains from "
                  f"python-control's lqr on the model linearized at straight-line cruise, "
                  f"q = {list(lqr.q)}, r = {list(lqr.r)}, with feedforward from model "
                  "inversion along the reference. PID: the servo laws of §3.2 with an "
                  f"integral term, k_p = {list(pid.kp)}, k_i = {list(pid.ki)}, k_d = "
                  f"{list(pid.kd)} (a triple pole at -3), decoupled through the model as "
                  "computed torque is, anti-windup at 30°. The seed's three are rerun here "
                  "with their seed gains so that the five rows compare like for like."),
        summary_table(rows, opts),
        *(baseline_table(rows, lim) for lim in opts.limits_deg),
    )
    files = {"baselines.csv": io.csv_rows_text(csv_rows(rows)).encode()}
    return Section("baselines", "Baselines beside the seed's laws (LQR and PID; not in the seed)",
                   blocks, (), files)
