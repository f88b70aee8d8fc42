"""Table 2: the saturation frequency ω at the 30° rudder limit, by bisection (seed §4.4).

Setup read from the chapter (see :data:`SEED_SETUP`): computed torque (§4.4 follows the
§4.1 study, Table 2's λ1 = λ2 column is Table 1's), exact model, y_d = 2 sin ωt and
ψ_d = cos ωt ("the value of ω has been assumed to be the same for both y_d and ψ_d",
§4.1's cos form), the §4 initial state [y0, ψ0] = [0, 30°] at rest, no disturbance, the
law unsaturated, and ω_sat the ω at which max over the run of max(|δs|, |δb|) — Eqs.
(30)-(31) in the equations' own unit — reaches 30.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from auvtrack.schema import check, positive
from auvtrack.model.vehicle import Coefficients
from auvtrack.reproduce import runs
from auvtrack.reproduce.bisection import Bracket, bisect_level, dyadic_depth, halvings_for
from auvtrack.reproduce.inverse import on_trajectory_initial, table2_reference
from auvtrack.engine.progress import QUIET, Parts
from auvtrack.reproduce.seed import RUDDER_LIMIT_DEG, SEED_TABLE2, SEED_TABLE2_TEXT


@dataclass(frozen=True)
class Table2Setup:
    """One reading of the seed's Table 2 runs (the default is the one the seed used)."""

    label: str = "seed setup"
    psi: Literal["cos", "sin"] = "cos"
    psi_ratio: float = 1.0              # ω of ψ_d over ω of y_d
    start: Literal["rest", "trajectory"] = "rest"
    rudders: Literal["both", "bow"] = "both"
    unit: Literal["deg", "rad"] = "deg"  # unit of δ in Eqs. (21)-(22), (30)-(31)

    def reference(self, omega: float):
        return table2_reference(omega, self.psi, self.psi_ratio)

    def level(self, limit_deg: float) -> float:
        """The limit in the equations' unit: 30, or 0.5236 if δ were in radians."""
        return limit_deg if self.unit == "deg" else math.radians(limit_deg)

    def measure(self, metrics: dict) -> float:
        """max |δ| of the rudders that count (inf when the run failed)."""
        if metrics["verdict"] != "stable":
            return math.inf
        if self.rudders == "bow":
            return max(abs(metrics["delta_b_cmd_min_deg"]), abs(metrics["delta_b_cmd_max_deg"]))
        return metrics["max_abs_rudder_cmd_deg"]


SETUP_DESCRIPTION = (
    "computed torque with the exact model; y_d = 2 sin ωt and ψ_d = cos ωt (one ω for both, "
    "Table 2's note; the cos form of §4.1); x0 = [0, 30°] at rest (§4); no disturbance; the "
    "law unsaturated; ω_sat is the ω at which the largest |δs| or |δb| commanded by Eqs. "
    "(30)-(31) over the run, in the equations' own unit (deg), reaches 30.")
SEED_SETUP = Table2Setup()
ALTERNATIVE_SETUPS = (
    Table2Setup("psi_d = sin wt", psi="sin"),
    Table2Setup("psi_d = cos 2wt (Table 1's 2:1)", psi_ratio=2.0),
    Table2Setup("bow rudder only", rudders="bow"),
    Table2Setup("start on the trajectory", start="trajectory"),
    Table2Setup("delta in radians (limit 0.5236)", unit="rad"),
)


@dataclass(frozen=True)
class Table2Options:
    lambdas: tuple[float, ...] = (1.0, 2.0, 3.0)
    omega_lo: float = 0.0
    omega_hi: float = 2.0
    tol: float = 1e-6
    horizon_T: float = 10.0
    dt_T: float = 0.004
    limit_deg: float = RUDDER_LIMIT_DEG
    short_horizons_T: tuple[float, ...] = (1.0, 2.0, 4.0)
    long_horizon_T: float = 40.0
    alternatives: bool = True
    alternative_tol: float = 1e-4
    alternative_dt_T: float = 0.005

    def __post_init__(self):
        check(len(self.lambdas) > 0, "need at least one lambda")
        for lam in self.lambdas:
            positive("lambda", lam)
        check(0.0 <= self.omega_lo < self.omega_hi, "need 0 <= omega_lo < omega_hi")
        positive("tol", self.tol)
        positive("horizon_T", self.horizon_T)


def run_scenario(lam: float, omega: float, setup: Table2Setup, horizon_T: float, dt_T: float,
                 save_every: int = 0):
    ref = setup.reference(omega)
    initial = on_trajectory_initial(ref, Coefficients()) if setup.start == "trajectory" else None
    return runs.scenario(runs.computed_torque(lam), ref, horizon_T, dt_T,
                         save_every=save_every, initial=initial, name=f"table2-lambda{lam:g}")


def max_rudder(lam: float, omega: float, setup: Table2Setup, horizon_T: float, dt_T: float,
               progress: Parts = QUIET) -> float:
    """max over the run of the rudders' |δ| (equations' unit); inf if the run failed."""
    return setup.measure(runs.run(run_scenario(lam, omega, setup, horizon_T, dt_T),
                                  progress).metrics)


def saturation_bracket(lam: float, setup: Table2Setup, opts: Table2Options, *,
                       horizon_T: float | None = None, tol: float | None = None,
                       dt_T: float | None = None, progress: Parts = QUIET) -> Bracket:
    h, d = horizon_T or opts.horizon_T, dt_T or opts.dt_T
    return bisect_level(lambda w: max_rudder(lam, w, setup, h, d, progress), opts.omega_lo,
                        opts.omega_hi, setup.level(opts.limit_deg), tol or opts.tol)


@dataclass(frozen=True)
class Table2Row:
    lam: float
    bracket: Bracket
    seed: float | None
    t_peak_T: float | None = None
    long_horizon_same: bool | None = None
    short: dict = field(default_factory=dict)  # horizon T -> Bracket

    @property
    def rel_diff(self) -> float | None:
        w = self.bracket.estimate
        return None if (w is None or self.seed is None) else (w - self.seed) / self.seed


def peak_time(lam: float, omega: float, opts: Table2Options, progress: Parts) -> float:
    """When the largest rudder command of the run at ω occurs (T)."""
    res = runs.run(run_scenario(lam, omega, SEED_SETUP, opts.horizon_T, opts.dt_T,
                                save_every=1), progress)
    return float(res.t[int(np.argmax(runs.max_rudder_cmd_deg(res)))])


def long_horizon_keeps_bracket(lam: float, b: Bracket, opts: Table2Options,
                               progress: Parts) -> bool:
    """Whether the final bracket still brackets the crossing over ``long_horizon_T``."""
    level = SEED_SETUP.level(opts.limit_deg)
    f = [max_rudder(lam, w, SEED_SETUP, opts.long_horizon_T, opts.dt_T, progress)
         for w in (b.lo, b.hi)]
    return f[0] < level <= f[1]


def table2_row(lam: float, opts: Table2Options, progress: Parts) -> Table2Row:
    b = saturation_bracket(lam, SEED_SETUP, opts, progress=progress)
    row = Table2Row(lam, b, SEED_TABLE2.get(lam))
    if b.status != "ok":
        return row
    short = {h: saturation_bracket(lam, SEED_SETUP, opts, horizon_T=h, progress=progress)
             for h in opts.short_horizons_T if h < opts.horizon_T}
    return replace(row, t_peak_T=peak_time(lam, b.hi, opts, progress), short=short,
                   long_horizon_same=long_horizon_keeps_bracket(lam, b, opts, progress))


def run_table2(opts: Table2Options, progress: Parts = QUIET) -> tuple[Table2Row, ...]:
    return tuple(table2_row(lam, opts, progress) for lam in opts.lambdas)


@dataclass(frozen=True)
class AlternativeRow:
    setup: Table2Setup
    brackets: dict  # λ -> Bracket

    def rel_diffs(self) -> dict:
        return {lam: (b.estimate - SEED_TABLE2[lam]) / SEED_TABLE2[lam]
                if b.estimate is not None and lam in SEED_TABLE2 else None
                for lam, b in self.brackets.items()}


def run_alternatives(opts: Table2Options, progress: Parts = QUIET) -> tuple:
    """Each alternative reading of the setup, bisected on the seed's λ (coarser tol/dt)."""
    out = []
    for setup in ALTERNATIVE_SETUPS:
        brackets = {lam: saturation_bracket(lam, setup, opts, tol=opts.alternative_tol,
                                            dt_T=opts.alternative_dt_T, progress=progress)
                    for lam in SEED_TABLE2}
        out.append(AlternativeRow(setup, brackets))
    return tuple(out)


def bracket_inference(lo: float = 0.0, hi: float = 2.0) -> dict:
    """λ -> (n, k): the seed value as lo + (hi - lo) k/2ⁿ with the fewest halvings n."""
    return {lam: dyadic_depth(text, lo, hi) for lam, text in SEED_TABLE2_TEXT.items()}


def seed_style_brackets(opts: Table2Options, progress: Parts = QUIET) -> dict:
    """λ -> final bracket of a bisection on [0, 2] stopped at width <= 1e-3 (11 halvings):
    the bracket and stopping rule the printed digits point to (see :func:`bracket_inference`)."""
    o = replace(opts, omega_lo=0.0, omega_hi=2.0)
    return {lam: saturation_bracket(lam, SEED_SETUP, o, tol=1e-3, progress=progress)
            for lam in SEED_TABLE2}


def expected_halvings(opts: Table2Options) -> int:
    return halvings_for(opts.omega_lo, opts.omega_hi, opts.tol)
