"""The three controllers on one common set of scenarios, and the seed's conclusions
checked one by one (seed §4.1-4.3 and §5).

Common set: the three seed references × {nominal, 10 % and 20 % disturbance under each
disturbance reading, 10 % and 50 % parameter variation}, each controller with its seed
gains, once with ideal rudders (the seed's setting) and once with the 30° limit active.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from auvtrack.model.actuators import Rudders
from auvtrack.model.disturbances import ParameterVariation
from auvtrack.reproduce import runs
from auvtrack.engine.progress import QUIET, Parts
from auvtrack.reproduce.seed import (LEGACY_READING, PRIMARY_READING, RUDDER_LIMIT_DEG, SEED_REFERENCES,
                   DisturbanceReading, seed_reference)

KINDS = ("computed_torque", "adaptive", "sliding")
KIND_LABEL = {"computed_torque": "computed torque", "adaptive": "adaptive CT",
              "sliding": "sliding"}


@dataclass(frozen=True)
class ComparisonOptions:
    horizon_T: float = 40.0
    dt_T: float = 0.002
    save_every: int = 5
    readings: tuple[tuple[str, DisturbanceReading], ...] = (
        ("primary", PRIMARY_READING), ("legacy", LEGACY_READING))
    fractions: tuple[float, ...] = (0.1, 0.2)
    variations: tuple[float, ...] = (0.1, 0.5)
    limits_deg: tuple[float, ...] = (math.inf, RUDDER_LIMIT_DEG)

    def __post_init__(self):
        if self.limits_deg[0] != math.inf:  # the first pass gives the "run" basis
            raise ValueError("limits_deg must start with inf (ideal rudders)")


@dataclass(frozen=True)
class Condition:
    """What the plant does that the controller does not know."""

    label: str
    reading: str = ""            # reading name for disturbances ("" otherwise)
    fraction: float = 0.0
    variation: float = 0.0

    @property
    def family(self) -> str:
        return "nominal" if not (self.fraction or self.variation) else (
            "disturbance" if self.fraction else "variation")


def conditions(opts: ComparisonOptions) -> tuple[Condition, ...]:
    out = [Condition("nominal")]
    for name, _ in opts.readings:
        out += [Condition(f"dist {100 * f:.0f} % ({name})", name, fraction=f)
                for f in opts.fractions]
    out += [Condition(f"var {100 * a:.0f} %", variation=a) for a in opts.variations]
    return tuple(out)


@dataclass(frozen=True)
class Row:
    reference: str
    condition: Condition
    kind: str
    limit_deg: float
    verdict: str
    rms_y_L: float
    rms_psi_deg: float
    tail_rms_y_L: float | None
    tail_max_y_L: float | None
    max_rudder_deg: float
    time_saturated_T: float

    @property
    def stable(self) -> bool:
        return self.verdict == "stable"


def time_over_limit_T(res, limit_deg: float) -> float:
    """Time the commanded rudders spend beyond the limit (from the saved series)."""
    if res.t.size < 2:
        return 0.0
    over = runs.max_rudder_cmd_deg(res) > limit_deg
    return float(np.count_nonzero(over[:-1]) * (res.t[1] - res.t[0]))


def build(kind: str, ref_kind: str, cond: Condition, limit_deg: float, basis_deg: float,
          opts: ComparisonOptions):
    controller = runs.seed_controller(kind, for_variation=cond.family == "variation")
    readings = dict(opts.readings)
    dist = (readings[cond.reading].disturbance(cond.fraction, basis_deg),) if cond.fraction else ()
    var = (ParameterVariation("hydrodynamic", cond.variation, 0.5),) if cond.variation else ()
    return runs.scenario(controller, seed_reference(ref_kind), opts.horizon_T, opts.dt_T,
                         save_every=opts.save_every, rudders=Rudders(limit_deg=limit_deg),
                         disturbances=dist, variations=var,
                         name=f"compare-{kind}-{ref_kind}")


def to_row(ref_kind, cond, kind, limit_deg, res) -> Row:
    m = res.metrics
    sat = (m["saturated_fraction"] * m["t_end_T"] if math.isfinite(limit_deg)
           else time_over_limit_T(res, RUDDER_LIMIT_DEG))
    return Row(SEED_REFERENCES[ref_kind][0], cond, kind, limit_deg, m["verdict"],
               m["rms_error_y_L"], m["rms_error_psi_deg"], m["tail_rms_error_y_L"],
               m["tail_max_error_y_L"], m["max_abs_rudder_cmd_deg"], sat)


def run_comparison(opts: ComparisonOptions, progress: Parts = QUIET) -> tuple[Row, ...]:
    rows = []
    for ref_kind in SEED_REFERENCES:
        for kind in KINDS:
            basis = None
            for limit in opts.limits_deg:
                for cond in conditions(opts):
                    res = runs.run(build(kind, ref_kind, cond, limit, basis or 0.0, opts),
                                   progress)
                    if basis is None:  # the first run is nominal with ideal rudders
                        basis = res.metrics["max_abs_rudder_cmd_deg"]
                    rows.append(to_row(ref_kind, cond, kind, limit, res))
    return tuple(rows)


# --- the seed's conclusions -------------------------------------------------------------

@dataclass(frozen=True)
class Verdict:
    conclusion: str
    holds: bool
    evidence: str


def _select(rows, reference=None, kind=None, limit=None, label=None):
    return [r for r in rows if (reference is None or r.reference == reference)
            and (kind is None or r.kind == kind) and (limit is None or r.limit_deg == limit)
            and (label is None or r.condition.label == label)]


def ct_sensitive_to_variation(rows, limit) -> Verdict:
    """Under 50 % variation CT's tail RMS ỹ is the largest of the three on every reference."""
    ev, ok = [], True
    for ref in dict.fromkeys(r.reference for r in rows):
        sel = {r.kind: r for r in _select(rows, reference=ref, limit=limit,
                                                         label="var 50 %")}
        vals = {k: (r.tail_rms_y_L if r.stable else math.inf) for k, r in sel.items()}
        others = [v for k, v in vals.items() if k != "computed_torque"]
        ok &= vals["computed_torque"] > max(others)  # all unstable: not shown either way
        ev.append(f"{ref}: " + ", ".join(
            f"{KIND_LABEL[k]} {v:.3g}" if math.isfinite(v) else f"{KIND_LABEL[k]} unstable"
            for k, v in vals.items()))
    return Verdict("computed torque is the most sensitive to parameter variation "
                   "(largest tail RMS ỹ [L] under 50 %)", ok, "; ".join(ev))


def _stable_everywhere(rows, kind, labels, limit) -> tuple[bool, list[str]]:
    sel = [r for r in rows if r.kind == kind and r.limit_deg == limit
           and r.condition.label in labels]
    bad = [f"{r.reference} {r.condition.label}: {r.verdict}" for r in sel if not r.stable]
    return not bad and bool(sel), bad


def ct_fails_at_20(rows, reading, limit) -> Verdict:
    label = f"dist 20 % ({reading})"
    sel = _select(rows, kind="computed_torque", limit=limit, label=label)
    own = [r for r in sel if r.reference == SEED_REFERENCES["computed_torque"][0]]
    ok = bool(own) and not own[0].stable
    return Verdict("computed torque cannot stabilize the 20 % disturbance (its §4.1 reference)",
                   ok, "; ".join(f"{r.reference}: {r.verdict}" for r in sel))


def adaptive_survives_20(rows, reading, limit) -> Verdict:
    ok, bad = _stable_everywhere(rows, "adaptive", {f"dist 20 % ({reading})"}, limit)
    return Verdict("the adaptive law survives the 20 % disturbance (every reference)", ok,
                   "; ".join(bad) if bad else "stable on all three references")


def sliding_robust(rows, reading, limit, bound_L: float) -> Verdict:
    """Stable in every scenario and the tail error within the boundary layer's Φ/λ."""
    labels = {r.condition.label for r in rows if r.condition.reading in ("", reading)}
    ok, bad = _stable_everywhere(rows, "sliding", labels, limit)
    sel = [r for r in rows if r.kind == "sliding" and r.limit_deg == limit and r.stable
           and r.condition.label in labels]
    worst = max((r.tail_max_y_L for r in sel), default=math.nan)
    ok = ok and worst <= bound_L
    ev = "; ".join(bad) if bad else f"stable everywhere; worst tail max |ỹ| = {worst:.3g} L"
    return Verdict(f"sliding control is robust (stable everywhere, tail |ỹ| ≤ Φ/λ = "
                   f"{bound_L:g} L)", ok, ev)


def check_conclusions(rows, opts: ComparisonOptions) -> list[tuple[str, float, list[Verdict]]]:
    """For each (reading, rudder limit): the seed's conclusions with holds/evidence."""
    sm = runs.seed_controller("sliding")
    bound = sm.boundary_layer[0] / sm.lam[0]
    out = []
    for name, _ in opts.readings:
        for limit in opts.limits_deg:
            out.append((name, limit, [ct_sensitive_to_variation(rows, limit),
                                      ct_fails_at_20(rows, name, limit),
                                      adaptive_survives_20(rows, name, limit),
                                      sliding_robust(rows, name, limit, bound)]))
    return out
