"""Report section for the three-controller comparison."""
from __future__ import annotations

import math

from auvtrack.config import files as io
from auvtrack.reproduce.comparison import KIND_LABEL, ComparisonOptions, check_conclusions, conditions, run_comparison
from auvtrack.engine.progress import Parts
from auvtrack.reproduce.report import Assumption, Finding, Paragraph, Section, Table, fmt
from auvtrack.reproduce.seed import SEED_REFERENCES


def _limit(lim: float) -> str:
    return "ideal rudders" if math.isinf(lim) else f"{lim:g}° limit"


def rows_table(rows, limit: float) -> Table:
    body = tuple((r.reference, r.condition.label, KIND_LABEL[r.kind],
                  "yes" if r.stable else f"no ({r.verdict})", fmt(r.rms_y_L, 3),
                  fmt(r.rms_psi_deg, 3), fmt(r.tail_rms_y_L, 3),
                  fmt(r.max_rudder_deg, 4) if r.stable else "-", fmt(r.time_saturated_T, 3))
                 for r in rows if r.limit_deg == limit)
    sat = ("time with |δ| > 30° [T]" if math.isinf(limit) else "time saturated [T]")
    return Table(("reference", "condition", "controller", "stable", "RMS ỹ [L]", "RMS ψ̃ [deg]",
                  "tail RMS ỹ [L]", "max |δ| [deg]", sat), body,
                 f"Common scenarios, {_limit(limit)} (RMS over the run up to its end; tail = last "
                 "quarter)")


def conclusions_table(checks) -> Table:
    body = []
    for reading, limit, verdicts in checks:
        for v in verdicts:
            body.append((v.conclusion, f"{reading}, {_limit(limit)}",
                         "holds" if v.holds else "does not hold", v.evidence))
    return Table(("seed's conclusion", "reading, rudders", "result", "evidence"), tuple(body),
                 "The seed's conclusions, one by one")


def csv_rows(rows) -> list[dict]:
    return [{"reference": r.reference, "condition": r.condition.label, "controller": r.kind,
             "rudder_limit_deg": r.limit_deg, "verdict": r.verdict, "stable": r.stable,
             "rms_error_y_L": r.rms_y_L, "rms_error_psi_deg": r.rms_psi_deg,
             "tail_rms_error_y_L": r.tail_rms_y_L if r.tail_rms_y_L is not None else "",
             "tail_max_error_y_L": r.tail_max_y_L if r.tail_max_y_L is not None else "",
             "max_abs_rudder_deg": r.max_rudder_deg, "time_saturated_T": r.time_saturated_T}
            for r in rows]


def summary(checks) -> Paragraph:
    held = {}
    for reading, limit, verdicts in checks:
        for v in verdicts:
            held.setdefault(v.conclusion, []).append((reading, limit, v.holds))
    parts = []
    for text, cases in held.items():
        yes = [f"{r} / {_limit(l)}" for r, l, h in cases if h]
        parts.append(f"{text}: holds under {', '.join(yes) if yes else 'none of the readings'}")
    return Paragraph("Summary — " + "; ".join(parts) + ".")


def run(opts: ComparisonOptions, progress: Parts) -> Section:
    n = len(SEED_REFERENCES) * 3 * len(conditions(opts)) * len(opts.limits_deg)
    progress.begin("comparison", n)
    rows = run_comparison(opts, progress)
    checks = check_conclusions(rows, opts)
    progress.end()
    readings = "; ".join(f"{name} = {r.label}" for name, r in opts.readings)
    blocks = [
        Paragraph("Each controller with its seed gains (computed torque λ = 5; adaptive λ = "
                  "(10, 15), φ = 100, γ = 0.01; sliding λ = 5, Φ = 0.1, k = 10, or 12 under "
                  "parameter variation) on the same scenarios: the three seed references × "
                  f"nominal, 10 %/20 % disturbance under each reading ({readings}), 10 %/50 % "
                  f"parameter variation; {opts.horizon_T:g} T, dt = {opts.dt_T:g} T. 'Maximum "
                  "input value' for the primary reading is each controller's own undisturbed "
                  "maximum on that reference."),
        summary(checks), conclusions_table(checks),
        *(rows_table(rows, lim) for lim in opts.limits_deg),
    ]
    assumptions = (
        Assumption("Comparison: scenario set", "three seed references × nominal, two "
                   "disturbance readings at 10 %/20 %, 10 %/50 % variation; ideal rudders and "
                   "the 30° limit", "the seed compares controllers on different references; "
                   "a common set makes the comparison fair"),
        Assumption("Comparison: 'robust'", "stable in every scenario and tail max |ỹ| ≤ Φ/λ",
                   "the boundary-layer guarantee of §2.3 (Slotine & Li)"),
        Assumption("Comparison: 'sensitive to parameter variation'", "largest tail RMS ỹ of "
                   "the three under 50 % variation, on every reference", "§4.1 compares the "
                   "methods' responses to the same variation"),
    )
    files = {"comparison.csv": io.csv_rows_text(csv_rows(rows)).encode()}
    reading, limit, verdicts = checks[0]  # the primary reading with ideal rudders
    found = tuple(Finding(f"Conclusion: {v.conclusion}", "holds (§4.1-4.3, §5)",
                          f"{'holds' if v.holds else 'does not hold'} ({reading} reading, "
                          f"{_limit(limit)})", "match" if v.holds else "differs")
                  for v in verdicts)
    return Section("comparison", "Comparison of the three controllers",
                   tuple(blocks), assumptions, files, found)
