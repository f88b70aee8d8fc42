"""Table 1: computed torque under a step disturbance, λ1 = λ2 = 1…6, 10 % and 20 % (§4.1).

The seed leaves the disturbance open: which input it enters, its sign, when it acts, and
what "maximum input value" is. A :class:`DisturbanceReading` fixes these; the table is
computed under :data:`PRIMARY_READING` and, coarser, under every reading of
:func:`sensitivity_grid`, so that one sees which of the seed's conclusions survive.
"Unstable" is any run that does not complete: the heading reaching the laws' cos ψ = 0
singularity (Eqs. 30-31 divide by cos ψ), a runaway rudder command, or divergence.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass

from auvtrack.reproduce import runs
from auvtrack.engine.progress import QUIET, Parts
from auvtrack.reproduce.seed import (LEGACY_READING, PRIMARY_READING, SEED_FRACTIONS, DisturbanceReading,  # noqa: F401
                   seed_table1_row, table1_reference)


GRID_CHANNELS = ("stern", "bow", "both", "sway", "yaw")
GRID_TIMINGS_T = ((10.0, 20.0), (0.0, 30.0), (5.0, 10.0))


def sensitivity_grid(channels=GRID_CHANNELS, timings=GRID_TIMINGS_T) -> tuple:
    return tuple(DisturbanceReading(ch, sg, t0, t1, basis)
                 for basis, ch, (t0, t1), sg in itertools.product(
                     ("limit", "run"), channels, timings, (+1, -1)))


@dataclass(frozen=True)
class Table1Options:
    lambdas: tuple[float, ...] = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)
    fractions: tuple[float, ...] = (0.1, 0.2)
    horizon_T: float = 30.0
    dt_T: float = 1e-3
    grid_dt_T: float = 1e-3
    reading: DisturbanceReading = PRIMARY_READING
    grid: bool = True


@dataclass(frozen=True)
class Cell:
    """One run of the table: verdict and the commanded rudder ranges (deg)."""

    lam: float
    fraction: float
    verdict: str
    t_end_T: float
    delta_b_deg: tuple[float, float]
    delta_s_deg: tuple[float, float]

    @property
    def stable(self) -> bool:
        return self.verdict == "stable"

    @property
    def seed_stable(self) -> bool | None:
        """The seed's verdict (None: the seed has no such λ or disturbance size)."""
        row = seed_table1_row(self.lam)
        if row is None or round(self.fraction, 6) not in SEED_FRACTIONS:
            return None
        return row.stable(self.fraction)

    @property
    def matches_seed(self) -> bool | None:
        s = self.seed_stable
        return None if s is None else s == self.stable

    def text(self) -> str:
        if self.stable:
            lo, hi = self.delta_b_deg
            return f"stable, {lo:.0f} < δb < {hi:.0f}"
        return f"unstable ({self.verdict} at t = {self.t_end_T:.1f})"


def compared(cells) -> int:
    """How many cells the seed gives a verdict for (the denominator of the matches)."""
    return sum(1 for c in cells if c.seed_stable is not None)


def undisturbed_max_deg(opts: Table1Options, progress: Parts = QUIET) -> dict:
    """λ -> max |δ| (both rudders) of the undisturbed run: the ``run`` basis."""
    out = {}
    for lam in opts.lambdas:
        sc = runs.scenario(runs.computed_torque(lam), table1_reference(), opts.horizon_T,
                           opts.dt_T)
        out[lam] = runs.run(sc, progress).metrics["max_abs_rudder_cmd_deg"]
    return out


def run_cell(lam: float, fraction: float, reading: DisturbanceReading, basis_deg: float,
             horizon_T: float, dt_T: float, progress: Parts = QUIET) -> Cell:
    sc = runs.scenario(runs.computed_torque(lam), table1_reference(), horizon_T, dt_T,
                       disturbances=(reading.disturbance(fraction, basis_deg),),
                       name=f"table1-lambda{lam:g}-{fraction:g}")
    m = runs.run(sc, progress).metrics
    return Cell(lam, fraction, m["verdict"], m["t_end_T"],
                (m["delta_b_cmd_min_deg"], m["delta_b_cmd_max_deg"]),
                (m["delta_s_cmd_min_deg"], m["delta_s_cmd_max_deg"]))


def run_table(reading: DisturbanceReading, basis: dict, opts: Table1Options, dt_T: float,
              progress: Parts = QUIET) -> tuple[Cell, ...]:
    return tuple(run_cell(lam, f, reading, basis[lam], opts.horizon_T, dt_T, progress)
                 for f in opts.fractions for lam in opts.lambdas)


@dataclass(frozen=True)
class GridRow:
    reading: DisturbanceReading
    cells: tuple[Cell, ...]

    @property
    def matches(self) -> int:
        return sum(1 for c in self.cells if c.matches_seed)

    @property
    def compared(self) -> int:
        return compared(self.cells)

    def pattern(self, fraction: float) -> str:
        return "".join("S" if c.stable else "U" for c in self.cells if c.fraction == fraction)


def run_grid(basis: dict, opts: Table1Options, progress: Parts = QUIET) -> tuple:
    return tuple(GridRow(r, run_table(r, basis, opts, opts.grid_dt_T, progress))
                 for r in sensitivity_grid())


def variants_agree(grid, reading: DisturbanceReading, vary: tuple[str, ...]) -> bool | None:
    """Whether the readings that differ from ``reading`` only in the fields ``vary`` all
    give its verdicts (None if the grid has no such reading)."""
    keep = [f for f in ("channel", "sign", "t_start_T", "t_end_T", "basis") if f not in vary]
    same = [g for g in grid if all(getattr(g.reading, f) == getattr(reading, f) for f in keep)]
    if not same:
        return None
    return len({tuple(c.stable for c in g.cells) for g in same}) == 1


# --- the seed's Table 1 conclusions, checked on a set of cells -----------------------

def _all_stable(cells, lams, fraction: float, want: bool) -> bool | None:
    """Whether every λ of ``lams`` has verdict ``want`` at ``fraction`` (None: some of these
    cells were not run, so the conclusion cannot be checked)."""
    by = {(c.lam, c.fraction): c.stable for c in cells}
    keys = [(float(lam), fraction) for lam in lams]
    if not all(k in by for k in keys):
        return None
    return all(by[k] == want for k in keys)


def least_range_lambda(cells, fraction: float = 0.1) -> float | None:
    """The stable λ with the narrowest δb range (§4.1 chose λ = 5 for this)."""
    stable = [c for c in cells if c.fraction == fraction and c.stable]
    if not stable:
        return None
    return min(stable, key=lambda c: c.delta_b_deg[1] - c.delta_b_deg[0]).lam


def _least_range_is_5(cells) -> bool | None:
    if _all_stable(cells, range(1, 7), 0.1, True) is None:  # needs the seed's six λ
        return None
    return least_range_lambda(cells) == 5


CONCLUSIONS = (
    ("λ = 1-3 unstable at 10 %", lambda cs: _all_stable(cs, (1, 2, 3), 0.1, False)),
    ("λ = 4-6 stable at 10 %", lambda cs: _all_stable(cs, (4, 5, 6), 0.1, True)),
    ("20 % destabilizes every λ (§4.1: 'always leads to instability')",
     lambda cs: _all_stable(cs, range(1, 7), 0.2, False)),
    ("λ = 5 needs the least δb range (§4.1's choice)", _least_range_is_5),
)


def conclusion_counts(grid) -> list[tuple[str, int, int, int, int]]:
    """(conclusion, holds in limit-basis readings, of, holds in run-basis readings, of);
    "of" counts the readings whose cells can check the conclusion."""
    out = []
    for text, holds in CONCLUSIONS:
        by = {b: [h for h in (holds(g.cells) for g in grid if g.reading.basis == b)
                  if h is not None] for b in ("limit", "run")}
        out.append((text, sum(by["limit"]), len(by["limit"]), sum(by["run"]), len(by["run"])))
    return out
