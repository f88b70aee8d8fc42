"""Report section for Table 2."""
from __future__ import annotations

import math

from auvtrack.config import files as io
from auvtrack.engine.progress import Parts
from auvtrack.reproduce.report import Assumption, Finding, Paragraph, Section, Table, fmt
from auvtrack.reproduce.seed import SEED_TABLE2, SEED_TABLE2_TEXT
from auvtrack.reproduce.table2 import (SETUP_DESCRIPTION, Table2Options, bracket_inference, expected_halvings,
                     run_alternatives, run_table2, seed_style_brackets)


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:+.3f} %"


def main_rows(rows) -> list[dict]:
    out = []
    for r in rows:
        b = r.bracket
        out.append({"lambda": r.lam, "omega_sat": b.estimate if b.estimate is not None else "",
                    "omega_sat_seed": r.seed if r.seed is not None else "",
                    "rel_diff": r.rel_diff if r.rel_diff is not None else "",
                    "omega_lo": b.lo, "omega_hi": b.hi, "bracket_width": b.width,
                    "max_rudder_lo_deg": b.f_lo, "max_rudder_hi_deg": b.f_hi,
                    "iterations": b.iterations, "status": b.status,
                    "t_peak_T": r.t_peak_T if r.t_peak_T is not None else ""})
    return out


def main_table(rows, opts: Table2Options) -> Table:
    body = []
    for r in rows:
        b = r.bracket
        body.append((fmt(r.lam), fmt(b.estimate, 8), f"[{b.lo:.8f}, {b.hi:.8f}]", fmt(b.width, 3),
                     str(b.iterations), SEED_TABLE2_TEXT.get(r.lam, "-"), _pct(r.rel_diff),
                     fmt(r.rel_diff is not None and abs(r.rel_diff) < 0.01) if r.seed else "-",
                     fmt(r.t_peak_T)))
    return Table(("λ1 = λ2", "ω_sat [1/T]", "final bracket", "width", "halvings", "seed",
                  "rel. diff", "within 1 %", "t of max |δ| [T]"), tuple(body),
                 f"Table 2: bisection on [{opts.omega_lo:g}, {opts.omega_hi:g}] to width ≤ "
                 f"{opts.tol:g}, limit {opts.limit_deg:g}° on max(|δs|, |δb|)")


def peak_text(rows) -> str:
    return ", ".join(f"t = {r.t_peak_T:g} T for λ = {r.lam:g}" for r in rows
                     if r.t_peak_T is not None) or "-"


def horizon_table(rows, opts: Table2Options) -> Table:
    hs = sorted({h for r in rows for h in r.short})
    body = []
    for r in rows:
        cells = [fmt(r.short[h].estimate, 7) if h in r.short else "-" for h in hs]
        long = {True: "same bracket", False: "bracket changes", None: "-"}[r.long_horizon_same]
        body.append((fmt(r.lam), *cells, fmt(r.bracket.estimate, 7), long))
    head = ("λ", *(f"horizon {h:g} T" for h in hs), f"horizon {opts.horizon_T:g} T (table)",
            f"horizon {opts.long_horizon_T:g} T")
    return Table(head, tuple(body), f"ω_sat against the run length (same bracket and tolerance; "
                 f"for {opts.long_horizon_T:g} T the final bracket is re-checked)")


def alternatives_table(alts) -> Table:
    body = []
    for a in alts:
        cells = []
        for lam, b in a.brackets.items():
            rd = a.rel_diffs()[lam]
            cells.append(f"{b.estimate:.5f} ({_pct(rd)})" if b.estimate is not None
                         else f"none ({b.status}: max|δ| = {b.f_lo:.3g} at ω = {b.lo:g})")
        body.append((a.setup.label, *cells))
    return Table(("setup", *(f"λ = {lam:g}" for lam in SEED_TABLE2)), tuple(body),
                 "Other readings of the Table 2 setup (ω_sat and difference from the seed)")


def _dyadic_text(inf: dict) -> str:
    return "; ".join(f"λ = {lam:g}: n = {nk[0]}" + (f" (k = {nk[1]})" if nk[0] <= 16 else "")
                     if nk else f"λ = {lam:g}: none up to n = 24" for lam, nk in inf.items())


def _offset_text(seed_style: dict) -> str:
    out = []
    for lam, b in seed_style.items():
        steps = (SEED_TABLE2[lam] - b.lo) / b.width
        out.append(f"λ = {lam:g}: [{b.lo:.8f}, {b.hi:.8f}], seed − lower end = "
                   f"{steps:+.2f} bracket widths")
    return "; ".join(out)


def inference_paragraph(seed_style: dict) -> Paragraph:
    inf2, inf1 = bracket_inference(0.0, 2.0), bracket_inference(0.0, 1.0)
    halvings = {b.iterations for b in seed_style.values()}
    return Paragraph(
        "Bracket inference. Writing each printed value as lo + (hi − lo)·k/2ⁿ with the "
        f"fewest halvings n: on [0, 2] {_dyadic_text(inf2)}; on [0, 1] {_dyadic_text(inf1)}. "
        "A value that needs n ≤ 11 on [0, 2] is an endpoint of a bisection stopped at width "
        "2⁻¹⁰ ≈ 0.98·10⁻³ (tolerance 10⁻³); one that needs n ≈ 20 is not the output of a short "
        "bisection on a simple bracket (a misprint is likely). Our own bisection on [0, 2] "
        f"with tolerance 10⁻³ ({', '.join(map(str, sorted(halvings)))} halvings) ends in "
        + _offset_text(seed_style) + ".")


def _within_1pct(rel: dict) -> bool:
    return all(r is not None and abs(r) < 0.01 for r in rel.values())


def alternatives_paragraph(rows, alts) -> Paragraph:
    """Which readings of the setup land within 1 % of the seed for every λ."""
    main_ok = _within_1pct({r.lam: r.rel_diff for r in rows if r.lam in SEED_TABLE2})
    ok = [a.setup.label for a in alts if _within_1pct(a.rel_diffs())]
    off = [a.setup.label for a in alts if not _within_1pct(a.rel_diffs())]
    return Paragraph(
        f"How we know the setup: the seed setup is {'within' if main_ok else 'NOT within'} 1 % "
        "for every λ. Of the alternatives, within 1 % for every λ: "
        f"{', '.join(ok) or 'none'}; off by more: {', '.join(off) or 'none'}. ('bow rudder "
        "only' counts |δb| alone, so it cannot separate the two criteria when δb is the larger "
        "rudder; 'none' means the limit is exceeded at every ω of the bracket.)")


def assumptions(opts: Table2Options) -> tuple[Assumption, ...]:
    return (
        Assumption("Table 2: controller and trajectory", "computed torque, exact model, "
                   "y_d = 2 sin ωt, ψ_d = cos ωt (1 rad), λ1 = λ2", "§4.4 follows §4.1's study and "
                   "says ω is the same for y_d and ψ_d; the alternatives table shows which "
                   "readings land within 1 %"),
        Assumption("Table 2: initial state", "[y0, ψ0] = [0, 30°] at rest", "§4: 'in all "
                   "simulations'"),
        Assumption("Table 2: saturation criterion", f"max over the run of max(|δs|, |δb|) "
                   f"commanded by Eqs. (30)-(31), unsaturated law, reaching {opts.limit_deg:g} "
                   "in the equations' unit (deg)", "§4.4's 30° limit; radians would leave no ω"),
        Assumption("Table 2: run length and step", f"{opts.horizon_T:g} T, RK4 dt = "
                   f"{opts.dt_T:g} T", "longer than the transient peak; the horizon table "
                   "shows how ω_sat depends on it"),
        Assumption("Table 2: bisection", f"bracket [{opts.omega_lo:g}, {opts.omega_hi:g}], "
                   f"stop at width ≤ {opts.tol:g}, ω_sat = midpoint", "the seed gives neither; "
                   "its digits point to [0, 2] with tolerance 10⁻³"),
    )


def findings(rows) -> tuple[Finding, ...]:
    out = []
    for r in rows:
        est = r.bracket.estimate
        ours = "none (the limit is not crossed in the bracket)" if est is None else f"{est:.6f}"
        if r.seed is None:
            out.append(Finding(f"Table 2: ω_sat, λ = {r.lam:g}", "-", ours, "no seed value"))
            continue
        ok = r.rel_diff is not None and abs(r.rel_diff) < 0.01
        out.append(Finding(f"Table 2: ω_sat [1/T], λ = {r.lam:g}", SEED_TABLE2_TEXT[r.lam],
                           ours + (f" ({_pct(r.rel_diff)})" if r.rel_diff is not None else ""),
                           "match" if ok else "differs"))
    return tuple(out)


def run(opts: Table2Options, progress: Parts) -> Section:
    progress.begin("table2")
    rows = run_table2(opts, progress)
    seed_style = seed_style_brackets(opts, progress)
    alts = run_alternatives(opts, progress) if opts.alternatives else ()
    worst = max((abs(r.rel_diff) for r in rows if r.rel_diff is not None), default=math.nan)
    progress.end(f"largest difference from the seed {100 * worst:.3f} %")
    blocks = [
        Paragraph(f"Setup read from the chapter: {SETUP_DESCRIPTION}"),
        main_table(rows, opts),
        Paragraph(f"Largest difference from the seed: {100 * worst:.3f} %. Bisection needs "
                  f"{expected_halvings(opts)} halvings for this tolerance. At the crossing the "
                  "run's largest rudder comes at " + peak_text(rows) + " (t = 0: the initial "
                  "heading error times λ², see the saturation section)."),
        horizon_table(rows, opts),
        inference_paragraph(seed_style),
    ]
    if alts:
        blocks += [alternatives_table(alts), alternatives_paragraph(rows, alts)]
    files = {"table2.csv": io.csv_rows_text(main_rows(rows)).encode()}
    if alts:
        files["table2_setups.csv"] = io.csv_rows_text([
            {"setup": a.setup.label, "lambda": lam, "status": b.status,
             "omega_sat": b.estimate if b.estimate is not None else "",
             "rel_diff": a.rel_diffs()[lam] if a.rel_diffs()[lam] is not None else "",
             "omega_lo": b.lo, "omega_hi": b.hi, "max_rudder_lo": b.f_lo}
            for a in alts for lam, b in a.brackets.items()]).encode()
    return Section("table2", "Table 2 — saturation frequency", tuple(blocks),
                   assumptions(opts), files, findings(rows))
