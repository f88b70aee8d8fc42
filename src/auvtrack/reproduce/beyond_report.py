"""Report section "Beyond §4.4": rudder-feasible tracking, which the seed does not report.

The feasibility map of sine references, the seed scenarios shaped to the 30° rudders, the
seed's "slow down" taken literally, and a constrained NMPC beside the seed's laws.
"""
from __future__ import annotations

import dataclasses
import math

from auvtrack.config import files as io
from auvtrack.feasibility import sine_map
from auvtrack.feasibility.study import (BeyondOptions, disturbance_deg, fractions, nmpc_comparison,
                                 quiet_load, run_mode, seed_scenarios, shaping_study,
                                 slow_down_rows, target_misses, target_set)
from auvtrack.model.references import SHAPING_MODES
from auvtrack.model.shaping import time_scale
from auvtrack.model.vehicle import Coefficients
from auvtrack.reproduce.inverse import SteadyState, table2_reference
from auvtrack.engine.progress import Parts
from auvtrack.reproduce.report import Assumption, Figure, Paragraph, Section, Table, fmt

MARGIN_SWEEP = (0.2, 0.3, 0.4, 0.5)
# a 5 m vehicle at 1.5 m/s: the time unit T = L/U in seconds
REAL_VEHICLE_T_S = 5.0 / 1.5


def cell(run) -> str:
    if run.verdict == "stable":
        return "ok" if run.within_limit else "stable, saturated"
    return run.verdict


def map_part(limit_deg: float):
    from auvtrack.plotting.feasibility import map_figure

    c = Coefficients()
    m = sine_map(c)
    w_sat = 2.0 / time_scale(table2_reference(2.0), c, limit_deg, 20.0)
    w_min, d_min = SteadyState(samples=2048).minimum(c, n=81)
    grid = [{"amplitude_L": float(a), "omega_rad_per_T": float(w),
             "trajectory_max_rudder_deg": float(m.max_rudder_deg[i, j])}
            for i, a in enumerate(m.amplitudes_L) for j, w in enumerate(m.omegas)]
    text = (f"For y_d = a sin ωt, ψ_d = cos ωt the rudders needed to stay on the trajectory "
            f"(inverse dynamics, no controller) depend on a and ω only. At a = 2 they reach "
            f"{limit_deg:g}° at ω = {w_sat:.6f} (auvtrack's time_scale search; §4.4's "
            f"trajectory-only ω_sat), fall to a minimum of {d_min:.3f}° at ω = {w_min:.4f} "
            f"and rise again to {SteadyState().max_rudder_deg(0.0, c):.2f}° as ω → 0, where "
            "the vehicle must crab at the 1-rad heading. The demand is not monotone in the "
            "speed of the reference: below the white contour the rudders suffice, and a "
            "stricter limit leaves only a band of ω.")
    fig = Figure("beyond_map.png", map_figure(m, limit_deg),
                 f"Trajectory-only max |δ| over amplitude × ω; white: the {limit_deg:g}° "
                 "contour (the §4.4 boundary generalised), red ring: §4.4's a = 2 point.",
                 "beyond_map.csv")
    return [Paragraph(text), fig], {"beyond_map.csv": io.csv_rows_text(grid).encode()}


def shaping_part(opts: BeyondOptions, progress: Parts):
    names = seed_scenarios()
    progress.begin("beyond: shaping the seed scenarios", total=len(names) * 5)
    rows = shaping_study(opts, names, progress)
    progress.end()
    by = {(r.scenario, r.mode): r for r in rows}
    table_rows = []
    for n in names:
        j, both, free = (by[(n, m)] for m in ("join", "both", "unlimited"))
        dist = disturbance_deg(quiet_load(n))
        table_rows.append((n, fmt(dist), cell(free), *(cell(by[(n, m)]) for m in SHAPING_MODES),
                           fmt(both.time_scale),
                           fmt(both.join_T, 3) + ("" if j.shaping_feasible else " †"),
                           fmt(free.rms_y_L, 3),
                           fmt(by[(n, "none")].rms_y_L, 3), fmt(both.rms_y_L, 3),
                           fmt(both.rms_psi_deg, 3)))
    table = Table(("scenario", "step disturbance [deg]", "unlimited rudders", "none",
                   "time_scale", "join", "both", "s (both)", "τ (both) [T]", "RMS ỹ unlimited [L]",
                   "RMS ỹ none [L]", "RMS ỹ both [L]", "RMS ψ̃ both [deg]"),
                  tuple(table_rows),
                  f"Seed scenarios with the rudders limited to {opts.limit_deg:g}° (margin "
                  f"{opts.margin:g}: shaped to {opts.limit_deg * (1 - opts.margin):g}°). ok = "
                  "stable and never commanded beyond the limit. RMS errors are against the "
                  "ORIGINAL reference, over the whole run; '-' where the run failed. †: `join` "
                  "alone finds no transition within the limit (the reference itself is too "
                  "fast).")
    fr = fractions(rows)
    frac = Table(("rudders / shaping", "stable", "stable and within the limit"),
                 tuple((m, f"{v['stable']}/{v['runs']}", f"{v['stable_within_limit']}/{v['runs']}")
                       for m, v in fr.items()),
                 "Fraction of the 15 seed scenarios (all three laws).")
    targets, misses = target_set(rows), target_misses(rows, opts.limit_deg)
    blocks = [Paragraph(
        "Shaping (`[reference] shaping`): `time_scale` plays the reference slower by the "
        "smallest s ≥ 1 whose inverse-dynamics demand is inside the limit; `join` starts the "
        "reference at the vehicle's initial state (y, ẏ, ψ, ψ̇) and blends it into the "
        "desired one with a quintic over the shortest τ whose demand is inside the limit; "
        "`both` does the first, then the second. Because the joined reference starts at the "
        "vehicle's state, every law's servo terms are zero at t = 0 and stay zero on the "
        "design model, so the commanded rudder is the shaped reference's inverse dynamics. "
        "The step disturbances are the scenario files' fixed angles (fraction × "
        "max_input_deg), so shaping does not change them."), table, frac,
        Paragraph(f"Target: every seed scenario that is stable with unlimited rudders and "
                  f"whose reference a time stretch makes feasible ({len(targets)} of "
                  f"{len(names)}) becomes stable within the limit with `both`: "
                  f"{len(targets) - len(misses)} of {len(targets)} do.")]
    sweep_rows = []
    for name, why in misses:
        sc = quiet_load(name)
        for margin in MARGIN_SWEEP:
            r = run_mode(sc, "both", dataclasses.replace(opts, margin=margin))
            sweep_rows.append((name, fmt(margin), cell(r), fmt(r.max_cmd_deg, 4),
                               fmt(r.time_scale), fmt(r.rms_y_L, 3)))
    if misses:
        blocks.append(Paragraph(
            "Not met: " + "; ".join(f"**{n}** ({w})" for n, w in misses) + ". The shaped "
            "reference itself is within the limit; the step disturbance on the bow rudder ("
            + ", ".join(f"{disturbance_deg(quiet_load(n)):.3g}°" for n, _ in misses)
            + f") is larger than the {opts.limit_deg * opts.margin:.3g}° kept in reserve, so "
            "the law's response to it saturates the rudders and the loop is lost. A larger "
            "margin trades tracking for headroom:"))
        blocks.append(Table(("scenario", "margin", "both", "max commanded [deg]", "s",
                             "RMS ỹ [L]"), tuple(sweep_rows),
                            "The missed scenarios with `both` at larger margins."))
    csv = [dataclasses.asdict(r) for r in rows]
    return blocks, {"beyond_shaping.csv": io.csv_rows_text(csv).encode()}


def slow_down_part():
    rows = slow_down_rows("seed-ct")
    helps = min(r["trajectory_max_rudder_deg"] for r in rows) < \
        rows[0]["trajectory_max_rudder_deg"] * (1 - 1e-6)
    table = Table(("forward speed [U]", "max |δs| [deg]", "max |δb| [deg]"),
                  tuple((fmt(r["forward_speed_U"]), fmt(r["trajectory_max_stern_deg"], 7),
                         fmt(r["trajectory_max_bow_deg"], 7)) for r in rows),
                  "The seed-ct path ([2 sin t, cos 2t] at u = 1) flown at lower forward speed.")
    verdict = "helps" if helps else "does not help"
    text = (f"The seed's driver slows the vehicle, not the clock. Flying the same spatial path "
            f"at speed k·u takes 1/k as long: ẏ, v and r scale with k, ÿ, v̇ and ṙ with k², and "
            f"so does the rudder force b u² δ of Eqs. (21)-(22). The rudder angle needed is "
            f"therefore the same at every speed: in this model slowing down **{verdict}** "
            "(what helps is a gentler path, i.e. the reference stretched at the same speed — "
            "`time_scale`).")
    return [Paragraph(text), table], {"beyond_slow_down.csv": io.csv_rows_text(rows).encode()}


def nmpc_part(opts: BeyondOptions, progress: Parts):
    try:
        import casadi  # noqa: F401
    except ImportError:
        return [Paragraph("NMPC comparison skipped: CasADi is not installed "
                          "(pip install 'auvtrack[nmpc]').")], {}
    progress.begin("beyond: NMPC beside the seed's laws", total=8)
    rows, info = nmpc_comparison(opts, progress)
    progress.end()
    period_s = info["control_period_T"] * REAL_VEHICLE_T_S
    nm = [r for r in rows if r.solves]
    table = Table(("law", "shaping", "verdict", "within limit", "RMS ỹ [L]", "RMS ψ̃ [deg]",
                   "tail RMS ỹ, tracked reference [L]", "max commanded [deg]",
                   "solve median [ms]",
                   "solve p99 [ms]"),
                  tuple((r.law, r.shaping, r.verdict, fmt(r.within_limit), fmt(r.rms_y_L, 3),
                         fmt(r.rms_psi_deg, 3), fmt(r.tail_rms_y_L, 3), fmt(r.max_cmd_deg, 4),
                         fmt(r.solve_time_median_ms, 3), fmt(r.solve_time_p99_ms, 3))
                        for r in rows),
                  f"The §4.1 reference [2 sin t, cos 2t] from [0, 30°], rudders limited to "
                  f"{opts.limit_deg:g}°, no disturbance; RMS against the original reference. "
                  f"NMPC: horizon {info['horizon_steps']} × {info['control_period_T']:g} T.")
    worst = max((r.solve_time_p99_ms for r in nm), default=math.nan)
    real = worst < period_s * 1e3
    text = (f"Solve time per control step against the control period: the period is "
            f"{info['control_period_T']:g} T; on a vehicle of 5 m at 1.5 m/s (T = L/U = "
            f"{REAL_VEHICLE_T_S:.2f} s) that is {period_s * 1e3:.0f} ms, and the 99th "
            f"percentile solve took {worst:.3g} ms on this shared 2-core machine: it "
            f"{'could' if real else 'could not'} run in real time there "
            f"({'with' if real else 'without'} a margin of {period_s * 1e3 / worst:.1f}×).")
    ok = sorted((r for r in rows if r.verdict == "stable" and r.within_limit and r.rms_y_L
                 is not None), key=lambda r: r.rms_y_L)
    if ok:
        best = ok[0]
        text += (f" Of the runs that stay stable within the limit, the lowest RMS error "
                 f"against the original reference is {best.law} with shaping "
                 f"`{best.shaping}` ({best.rms_y_L:.3g} L): the seed's laws need the "
                 "reference reshaped (and the time stretch moves it far from the original), "
                 "while the constrained NMPC plans around the limit on the original one.")
    csv = [dataclasses.asdict(r) for r in rows]
    return [table, Paragraph(text)], {"beyond_nmpc.csv": io.csv_rows_text(csv).encode()}


def run(opts: BeyondOptions, progress: Parts) -> Section:
    blocks = [Paragraph(
        "**Not in the seed.** This section goes beyond what the chapter reports: §4.4 gives "
        "the trajectory-only saturation condition for one family of sines; here it is "
        "computed for any reference (`auvtrack feasibility`), used to shape the seed's "
        "scenarios to the rudders, and compared with a constrained NMPC.")]
    files = {}
    for part in (lambda: map_part(opts.limit_deg), lambda: shaping_part(opts, progress),
                 slow_down_part, lambda: nmpc_part(opts, progress) if opts.nmpc else ([], {})):
        b, f = part()
        blocks += b
        files.update(f)
    assumptions = (
        Assumption("rudder limit for shaping", f"{opts.limit_deg:g}° with margin {opts.margin:g}",
                   "§4.4's conventional value; the margin keeps headroom for the feedback"),
        Assumption("demand model", "the truth vehicle's nominal coefficients, drag neglected",
                   "as Eqs. (21)-(22) in §3.1; parameter variation is not known to shaping"),
        Assumption("join transition", "quintic in each channel, C² into the reference",
                   "the laws need ÿ_d, ψ̈_d; matching y, ẏ, ψ, ψ̇ zeroes the servo terms"),
    )
    return Section("beyond", "Beyond §4.4: rudder-feasible tracking (auvtrack, not the seed)",
                   tuple(blocks), assumptions, files)
