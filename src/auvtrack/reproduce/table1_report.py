"""Report section for Table 1."""
from __future__ import annotations

from auvtrack.config import files as io
from auvtrack.engine.progress import Parts
from auvtrack.reproduce.report import Assumption, Finding, Paragraph, Section, Table, fmt
from auvtrack.reproduce.seed import SEED_FRACTIONS, seed_table1_row
from auvtrack.reproduce.table1 import (GridRow, Table1Options, compared, conclusion_counts, run_grid, run_table,
                     sensitivity_grid, undisturbed_max_deg, variants_agree)


def seed_pattern(fraction: float, lambdas) -> str:
    """The seed's verdicts at ``fraction`` for ``lambdas`` (S, U; ? where it has none)."""
    out = ""
    for lam in lambdas:
        row = seed_table1_row(lam)
        if row is None or round(fraction, 6) not in SEED_FRACTIONS:
            out += "?"
        else:
            out += "S" if row.stable(fraction) else "U"
    return out


def _lambdas_text(lambdas) -> str:
    return ", ".join(f"{lam:g}" for lam in lambdas)


def _seed_text(lam: float, fraction: float) -> str:
    row = seed_table1_row(lam)
    if row is None:
        return "-"
    if not row.stable(fraction):
        return "unstable"
    lo, hi = row.range_deg(fraction)
    return f"stable, {lo:.0f} < δb < {hi:.0f}"


def main_table(cells, opts: Table1Options) -> Table:
    rows = []
    for lam in opts.lambdas:
        by = {c.fraction: c for c in cells if c.lam == lam}
        row = [fmt(lam)]
        for f in opts.fractions:
            row += [by[f].text(), _seed_text(lam, f), fmt(by[f].matches_seed)]
        rows.append(tuple(row))
    head = ["λ1 = λ2"]
    for f in opts.fractions:
        p = f"{100 * f:.0f} %"
        head += [f"{p}: this run", f"{p}: seed", f"{p}: verdict matches"]
    return Table(tuple(head), tuple(rows), f"Table 1 under the primary reading "
                 f"({opts.reading.label}); δb range = commanded bow rudder over the whole "
                 "run [deg]")


def table1_csv(cells, basis: dict) -> str:
    rows = []
    for c in cells:
        seed = seed_table1_row(c.lam)
        rng = seed.range_deg(c.fraction) if seed else None
        rows.append({"lambda": c.lam, "disturbance_pct": 100 * c.fraction,
                     "disturbance_deg": c.fraction * basis[c.lam], "verdict": c.verdict,
                     "stable": c.stable, "t_end_T": c.t_end_T,
                     "delta_b_min_deg": c.delta_b_deg[0], "delta_b_max_deg": c.delta_b_deg[1],
                     "delta_s_min_deg": c.delta_s_deg[0], "delta_s_max_deg": c.delta_s_deg[1],
                     "seed_stable": c.seed_stable,
                     "seed_delta_b_min_deg": rng[0] if rng else "",
                     "seed_delta_b_max_deg": rng[1] if rng else "",
                     "verdict_matches_seed": c.matches_seed})
    return io.csv_rows_text(rows)


def grid_table(grid, opts: Table1Options) -> Table:
    rows = tuple((g.reading.label, *(g.pattern(f) for f in opts.fractions),
                  f"{g.matches}/{g.compared}") for g in grid)
    lams = _lambdas_text(opts.lambdas)
    return Table(("reading (channel, sign, timing, basis)",
                  *(f"{100 * f:.0f} %: λ = {lams}" for f in opts.fractions),
                  "verdicts matching the seed"), rows,
                 "Sensitivity grid (S stable, U unstable); the seed's Table 1 is "
                 + " / ".join(seed_pattern(f, opts.lambdas) for f in opts.fractions))


def grid_csv(grid) -> str:
    rows = []
    for g in grid:
        for c in g.cells:
            rows.append({"channel": g.reading.channel, "sign": g.reading.sign,
                         "t_start_T": g.reading.t_start_T, "t_end_T": g.reading.t_end_T,
                         "basis": g.reading.basis, "lambda": c.lam,
                         "disturbance_pct": 100 * c.fraction, "verdict": c.verdict,
                         "delta_b_min_deg": c.delta_b_deg[0], "delta_b_max_deg": c.delta_b_deg[1],
                         "verdict_matches_seed": c.matches_seed})
    return io.csv_rows_text(rows)


def conclusions_table(grid) -> Table:
    rows = tuple((text, f"{a}/{na}" if na else "not checked", f"{b}/{nb}" if nb else "not checked")
                 for text, a, na, b, nb in conclusion_counts(grid))
    return Table(("seed's conclusion from Table 1", "holds: basis 30° limit",
                  "holds: basis run max"),
                 rows, "How many readings of the grid keep each conclusion")


def range_comparison(cells, fraction: float = 0.1) -> str:
    """'this vs seed' for the stable cells at ``fraction`` that the seed gives a range for."""
    out = []
    for c in cells:
        seed = seed_table1_row(c.lam)
        rng = seed.range_deg(fraction) if seed else None
        if c.fraction == fraction and c.stable and rng:
            out.append(f"λ = {c.lam:g}: {c.delta_b_deg[0]:.0f}…{c.delta_b_deg[1]:.0f}° "
                       f"(seed {rng[0]:.0f}…{rng[1]:.0f}°)")
    return "; ".join(out) or "none"


def best_readings(grid) -> list[GridRow]:
    top = max(g.matches for g in grid)
    return [g for g in grid if g.matches == top]


def dt_check(primary_cells, grid, reading, opts: Table1Options) -> str:
    """Whether the grid's step gives the fine table's stable/unstable verdicts."""
    if opts.grid_dt_T == opts.dt_T:
        return f"The grid runs use the table's step, dt = {opts.dt_T:g} T."
    coarse = next((g for g in grid if g.reading == reading), None)
    if coarse is None:
        return "The primary reading is not in the grid."
    same = all(a.stable == b.stable for a, b in zip(primary_cells, coarse.cells))
    return (f"The grid runs use dt = {opts.grid_dt_T:g} T; for the primary reading their "
            f"verdicts {'agree' if same else 'do NOT agree'} with the table's (dt = "
            f"{opts.dt_T:g} T).")


def _agree_text(grid, reading, vary, what: str) -> str:
    agree = variants_agree(grid, reading, vary)
    return {True: f"{what} changes no verdict of this channel and basis in the grid",
            False: f"{what} changes some verdicts of this channel and basis (see the grid)",
            None: f"{what} not varied"}[agree]


def assumptions(opts: Table1Options, basis: dict, grid) -> tuple[Assumption, ...]:
    r = opts.reading
    return (
        Assumption("Table 1: disturbance channel", f"{r.channel} rudder input (added to δb "
                   "at the plant)", "Table 1 and Fig. 2(a) report δb only; this channel "
                   "reproduces most of the table (see the sensitivity grid)"),
        Assumption("Table 1: disturbance sign", ("negative (the law must add positive δb)"
                                                 if r.sign < 0 else "positive"),
                   "the seed's ranges reach further on the positive side; "
                   + _agree_text(grid, r, ("sign",), "the sign")),
        Assumption("Table 1: disturbance timing", f"step on over t = {r.t_start_T:g}-"
                   f"{r.t_end_T:g} T", "'actuated at some time t1 and ended at t2'; "
                   + _agree_text(grid, r, ("t_start_T", "t_end_T"), "the timing")),
        Assumption("Table 1: 'maximum input value'", "largest |δ| the same law commands in "
                   "the undisturbed run: "
                   + ", ".join(f"λ={lam:g}: {v:.1f}°" for lam, v in basis.items()),
                   "Table 1's runs are unsaturated (ranges up to 140°), so the 30° limit is "
                   "not their maximum input; the 30° basis is in the grid"),
        Assumption("Table 1: run length and step",
                   f"{opts.horizon_T:g} T, RK4 dt = {opts.dt_T:g} T "
                   f"(grid: {opts.grid_dt_T:g} T)", "the seed gives neither; the disturbance "
                   f"ends {opts.horizon_T - r.t_end_T:g} T before the end of the run"),
        Assumption("Table 1: 'unstable'", "run does not complete: heading at the cos ψ = 0 "
                   "singularity of Eqs. (30)-(31), rudder command > 10⁶°, or divergence",
                   "with the exact model and no saturation the error dynamics are linear "
                   "and stable until ψ nears ±90°"),
        Assumption("Table 1: rudders", "unsaturated; the range is the commanded δb over the "
                   "whole run (transient included)", "'the required range of rudder deflection'"),
        Assumption("Table 1: initial state", "[y0, ψ0] = [0, 30°], v = r = 0", "§4"),
    )


def _match_text(cells, grid, opts: Table1Options) -> str:
    """Point (3) of :func:`why_paragraph`: how the reading fares, against the grid if run."""
    if not grid:
        return (f"it matches {sum(1 for c in cells if c.matches_seed)}/{compared(cells)} "
                "of the seed's verdicts (the sensitivity grid was not run)")
    own = next((g for g in grid if g.reading == opts.reading), None)
    top = max(grid, key=lambda g: g.matches)
    mine = f"{own.matches}/{own.compared}" if own else "- (it is not in the grid)"
    return f"among the grid below it matches {mine} verdicts (best in the grid: " \
           f"{top.matches}/{top.compared})"


def why_paragraph(cells, grid, opts: Table1Options) -> Paragraph:
    sign = "negative" if opts.reading.sign < 0 else "positive"
    return Paragraph(
        "Why this reading: (1) the seed reports only δb, in Table 1 and in Fig. 2(a), so the "
        "disturbance most plausibly enters the bow rudder; (2) Table 1's runs are not saturated "
        "(its ranges reach 140°), so 'maximum input value' cannot be the 30° limit of §4.4, "
        "introduced later — the only maximum input those runs have is the largest rudder they "
        f"command; (3) {_match_text(cells, grid, opts)}, and its stable δb "
        f"ranges are {range_comparison(cells)}. The {sign} sign is chosen because the seed's "
        "ranges reach further on the positive side; "
        + _agree_text(grid, opts.reading, ("sign",), "the sign") + ".")


def grid_blocks(cells, grid, opts: Table1Options) -> list:
    best = best_readings(grid)
    n = {what: len({key(g.reading) for g in grid}) for what, key in (
        ("channels", lambda r: r.channel), ("timings", lambda r: (r.t_start_T, r.t_end_T)),
        ("signs", lambda r: r.sign), ("bases", lambda r: r.basis))}
    return [Paragraph(f"Sensitivity: {len(grid)} readings ({n['channels']} channels × "
                      f"{n['timings']} timings × {n['signs']} signs × {n['bases']} bases of "
                      "'maximum input value'). Best match: "
                      + "; ".join(f"{g.reading.label} ({g.matches}/{g.compared})" for g in best)
                      + ". " + dt_check(cells, grid, opts.reading, opts)),
            conclusions_table(grid), grid_table(grid, opts)]


def _reproduces(cells) -> bool:
    n = compared(cells)
    return n > 0 and sum(1 for c in cells if c.matches_seed) == n


def theory_paragraph(cells, grid) -> Paragraph:
    if grid:
        first = ("Some reading of the grid reproduces the whole table."
                 if any(_reproduces(g.cells) for g in grid)
                 else "No reading of the grid reproduces the whole table.")
    else:
        verb = "reproduces" if _reproduces(cells) else "does not reproduce"
        first = f"The primary reading {verb} the whole table (no sensitivity grid was run)."
    return Paragraph(
        f"{first} With the exact model the disturbance adds a bounded forcing to linear, "
        "stable error dynamics (Eq. 8), whose steady heading offset scales like d/λ²; "
        "instability only comes from ψ reaching ±90°. So a reading in which λ = 4 survives "
        "10 % but λ = 6 fails 20 % needs the disturbance to grow with λ, which the run basis "
        "provides (the undisturbed maximum grows with λ).")


RANGE_MATCH_DEG = 5.0  # a δb range matches the seed's when both ends are this close


def findings(cells, opts: Table1Options) -> tuple[Finding, ...]:
    """The verdicts (S/U per λ, each size), then each δb range the seed prints."""
    lams = _lambdas_text(opts.lambdas)
    ours = {f: "".join("S" if c.stable else "U" for c in cells if c.fraction == f)
            for f in opts.fractions}
    matches, n = sum(1 for c in cells if c.matches_seed), compared(cells)
    out = [Finding(f"Table 1: stable (S) / unstable (U), λ = {lams}",
                   "; ".join(f"{100 * f:.0f} %: {seed_pattern(f, opts.lambdas)}"
                             for f in opts.fractions),
                   "; ".join(f"{100 * f:.0f} %: {p}" for f, p in ours.items())
                   + f" ({matches} of {n} verdicts match)",
                   "match" if matches == n else "differs")]
    for c in cells:
        row = seed_table1_row(c.lam)
        rng = row.range_deg(c.fraction) if row and c.fraction in SEED_FRACTIONS else None
        if rng is None:
            continue
        lo, hi = c.delta_b_deg
        close = c.stable and abs(lo - rng[0]) <= RANGE_MATCH_DEG and abs(hi - rng[1]) <= RANGE_MATCH_DEG
        out.append(Finding(f"Table 1: δb range, λ = {c.lam:g}, {100 * c.fraction:.0f} %",
                           f"{rng[0]:.0f} … {rng[1]:.0f}°",
                           f"{lo:.0f} … {hi:.0f}°" if c.stable else c.text(),
                           "match" if close else "differs"))
    return tuple(out)


def run(opts: Table1Options, progress: Parts) -> Section:
    n_grid = len(sensitivity_grid()) * len(opts.lambdas) * len(opts.fractions) if opts.grid else 0
    progress.begin("table1", len(opts.lambdas) * (1 + len(opts.fractions)) + n_grid)
    basis = undisturbed_max_deg(opts, progress)
    cells = run_table(opts.reading, basis, opts, opts.dt_T, progress)
    grid = run_grid(basis, opts, progress) if opts.grid else ()
    matches, n = sum(1 for c in cells if c.matches_seed), compared(cells)
    progress.end(f"{matches}/{n} verdicts match the seed")
    blocks = [
        Paragraph(f"Computed torque (§3.2, exact model), [y_d, ψ_d] = [2 sin t, cos 2t], x0 = "
                  f"[0, 30°] at rest, unsaturated rudders. Primary reading of the disturbance: "
                  f"**{opts.reading.label}**. Under it **{matches} of {n}** verdicts "
                  "match the seed."),
        main_table(cells, opts), why_paragraph(cells, grid, opts),
        *(grid_blocks(cells, grid, opts) if grid else ()), theory_paragraph(cells, grid)]
    files = {"table1.csv": table1_csv(cells, basis).encode()}
    if grid:
        files["table1_sensitivity.csv"] = grid_csv(grid).encode()
    return Section("table1", "Table 1 — computed torque under disturbance",
                   tuple(blocks), assumptions(opts, basis, grid), files, findings(cells, opts))
