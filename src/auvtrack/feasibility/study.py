"""Beyond the seed's §4.4: shaping the seed scenarios to the 30° rudders, the literal
slow-down, and the NMPC baseline beside the seed's laws (numbers for the report)."""
from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass

import numpy as np

from auvtrack.model import shaping
from auvtrack.control.laws import SPRWarning
from auvtrack.model.references import SHAPING_MODES, Shaping
from auvtrack.config.scenarios import builtin_names, load_scenario
from auvtrack.engine.entry import simulate
from auvtrack.engine.simulate import Scenario
from auvtrack.feasibility.analysis import slow_down

LIMIT_DEG = 30.0


@dataclass(frozen=True)
class BeyondOptions:
    limit_deg: float = LIMIT_DEG
    margin: float = 0.1
    save_every: int = 10
    nmpc: bool = True            # run the NMPC comparison (needs the nmpc extra)
    nmpc_shaped: bool = True     # also the NMPC on the shaped reference


def quiet_load(name: str, overrides=()) -> Scenario:
    """A built-in scenario without the seed's known SPR warning (the report states it)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SPRWarning)
        return load_scenario(name, list(overrides))


def seed_scenarios() -> list[str]:
    return [n for n in builtin_names() if n.startswith("seed-")]


def with_limit(sc: Scenario, limit_deg: float, save_every: int) -> Scenario:
    return dataclasses.replace(
        sc, rudders=dataclasses.replace(sc.rudders, limit_deg=limit_deg),
        settings=dataclasses.replace(sc.settings, save_every=save_every))


def rms_against(result, reference) -> tuple[float | None, float | None]:
    """RMS of y - y_d (L) and ψ - ψ_d (deg) against ``reference`` over the saved samples
    (None unless the run completed)."""
    if not result.stable or result.t.size == 0:
        return None, None
    q = shaping.evaluate_packed(reference.pack(), result.t)
    ey = result.column("y_L") - q[0]
    ep = result.column("psi_deg") - np.degrees(q[3])
    return float(np.sqrt(np.mean(ey ** 2))), float(np.sqrt(np.mean(ep ** 2)))


def disturbance_deg(sc: Scenario) -> float | None:
    """The step disturbances' size in deg (fraction × the fixed max_input_deg of the file)."""
    mags = [d.fraction * d.max_input_deg for d in sc.disturbances
            if d.channel in ("stern", "bow", "both")]
    return mags[0] if mags else None


_SHAPED: dict = {}


def shaped(sc: Scenario, how: Shaping):
    """:func:`auvtrack.model.shaping.shape`, remembered for scenarios that share the reference,
    start, vehicle, horizon and limit (the seed's studies share three of them)."""
    key = (sc.reference, sc.initial, sc.vehicle.coefficients, sc.settings.t_final,
           sc.rudders.limit_deg, how)
    if key not in _SHAPED:
        _SHAPED[key] = shaping.shape(sc, how)
    ref_sc, out = _SHAPED[key]
    return dataclasses.replace(sc, reference=ref_sc.reference), out


@dataclass(frozen=True)
class ShapingRun:
    scenario: str
    law: str
    mode: str                     # "unlimited" or a shaping mode
    verdict: str
    within_limit: bool            # never commanded beyond the limit
    rms_y_L: float | None         # against the ORIGINAL reference
    rms_psi_deg: float | None
    max_cmd_deg: float | None
    time_scale: float | None
    join_T: float | None
    shaping_feasible: bool | None
    shaping_reason: str

    @property
    def ok(self) -> bool:
        return self.verdict == "stable" and self.within_limit


def run_mode(sc: Scenario, mode: str, opts: BeyondOptions) -> ShapingRun:
    original = sc.reference
    if mode == "unlimited":
        run_sc, out = with_limit(sc, math.inf, opts.save_every), None
    else:
        run_sc = with_limit(sc, opts.limit_deg, opts.save_every)
        out = None
        if mode != "none":
            run_sc, out = shaped(run_sc, Shaping(mode=mode, margin=opts.margin))
    res = simulate(run_sc)
    m = res.metrics
    sat = m["saturated_fraction"]
    rms_y, rms_p = rms_against(res, original)
    return ShapingRun(
        sc.name, sc.controller.kind, mode, m["verdict"],
        bool(sat == 0.0) if sat is not None else False, rms_y, rms_p,
        m["max_abs_rudder_cmd_deg"],
        out.time_scale if out else None, out.join_T if out else None,
        out.feasible if out else None, out.reason if out else "")


def shaping_study(opts: BeyondOptions, names=None, progress=None) -> list[ShapingRun]:
    rows = []
    for name in names or seed_scenarios():
        sc = quiet_load(name)
        for mode in ("unlimited", *SHAPING_MODES):
            rows.append(run_mode(sc, mode, opts))
            if progress is not None:
                progress.advance()
    return rows


def fractions(rows: list[ShapingRun]) -> dict[str, dict]:
    """Per mode: how many runs were stable, and stable within the limit."""
    out = {}
    for mode in ("unlimited", *SHAPING_MODES):
        sel = [r for r in rows if r.mode == mode]
        out[mode] = {"runs": len(sel), "stable": sum(r.verdict == "stable" for r in sel),
                     "stable_within_limit": sum(r.ok for r in sel)}
    return out


def target_misses(rows: list[ShapingRun], limit_deg: float) -> list[tuple[str, str]]:
    """Scenarios stable with unlimited rudders whose reference a time stretch makes
    feasible, but not stable within the limit with ``both``: (name, why)."""
    by = {(r.scenario, r.mode): r for r in rows}
    out = []
    for name in dict.fromkeys(r.scenario for r in rows):
        free, both = by[(name, "unlimited")], by[(name, "both")]
        ts = by[(name, "time_scale")]
        if free.verdict != "stable" or ts.time_scale is None:
            continue
        if not both.ok:
            why = (f"verdict {both.verdict}" + ("" if both.within_limit else
                   f", commanded up to {both.max_cmd_deg:.3g} deg against the {limit_deg:g} deg "
                   "limit") + (f"; shaping: {both.shaping_reason}" if both.shaping_feasible is
                               False else ""))
            out.append((name, why))
    return out


def target_set(rows: list[ShapingRun]) -> list[str]:
    by = {(r.scenario, r.mode): r for r in rows}
    return [n for n in dict.fromkeys(r.scenario for r in rows)
            if by[(n, "unlimited")].verdict == "stable" and by[(n, "time_scale")].time_scale
            is not None]


# --- NMPC beside the seed's laws on the §4.1 reference ----------------------------------

COMPARISON_LAWS = (("computed torque (§4.1 gains)", "seed-ct"),
                   ("adaptive (§4.2 gains)", "seed-adaptive"),
                   ("sliding (§4.3 gains)", "seed-sliding"))


@dataclass(frozen=True)
class LawRow:
    law: str
    shaping: str
    verdict: str
    within_limit: bool
    rms_y_L: float | None
    rms_psi_deg: float | None
    tail_rms_y_L: float | None
    max_cmd_deg: float | None
    solve_time_median_ms: float | None = None
    solve_time_p99_ms: float | None = None
    solves: int | None = None


def _law_row(label, mode, res, original, timing=None) -> LawRow:
    m = res.metrics
    rms_y, rms_p = rms_against(res, original)
    timing = timing or {}
    return LawRow(label, mode, m["verdict"], m["saturated_fraction"] == 0.0, rms_y, rms_p,
                  m["tail_rms_error_y_L"], m["max_abs_rudder_cmd_deg"],
                  timing.get("solve_time_median_ms"), timing.get("solve_time_p99_ms"),
                  timing.get("solves"))


def nmpc_comparison(opts: BeyondOptions, progress=None) -> tuple[list[LawRow], dict]:
    """The seed's three laws (their own gains) on the §4.1 reference of baseline-nmpc from
    x0 under the same rudder limit, with and without ``both`` shaping, and the NMPC."""
    from auvtrack.config.scenarios import load_nmpc_scenario
    from auvtrack.engine.nmpc_loop import run_nmpc

    base, config = load_nmpc_scenario("baseline-nmpc")
    base = with_limit(base, opts.limit_deg, opts.save_every)
    original = base.reference
    shaped_base, outcome = shaped(base, Shaping(mode="both", margin=opts.margin))
    rows = []
    for label, name in COMPARISON_LAWS:
        law = quiet_load(name).controller
        for mode, sc in (("none", base), ("both", shaped_base)):
            rows.append(_law_row(label, mode, simulate(dataclasses.replace(sc, controller=law)),
                                 original))
            if progress is not None:
                progress.advance()
    runs = [("none", base)] + ([("both", shaped_base)] if opts.nmpc_shaped else [])
    for mode, sc in runs:
        r = run_nmpc(sc, config)
        rows.append(_law_row("NMPC (CasADi + IPOPT)", mode, r.result, original, r.timing()))
        if progress is not None:
            progress.advance()
    info = {"control_period_T": config.control_period, "horizon_steps": config.horizon_steps,
            "time_scale": outcome.time_scale, "join_T": outcome.join_T}
    return rows, info


def slow_down_rows(name: str = "seed-ct") -> list[dict]:
    return slow_down(quiet_load(name))
