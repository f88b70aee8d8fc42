"""Options of the whole reproduction: one frozen dataclass per part, named like the part."""
from __future__ import annotations

from dataclasses import dataclass, field

from auvtrack.feasibility.study import BeyondOptions
from auvtrack.reproduce.comparison import ComparisonOptions
from auvtrack.reproduce.figures import FigureOptions
from auvtrack.reproduce.saturation import SaturationOptions
from auvtrack.reproduce.table1 import Table1Options
from auvtrack.reproduce.table2 import Table2Options


@dataclass(frozen=True)
class ReproduceOptions:
    table1: Table1Options = field(default_factory=Table1Options)
    table2: Table2Options = field(default_factory=Table2Options)
    saturation: SaturationOptions = field(default_factory=SaturationOptions)
    figures: FigureOptions = field(default_factory=FigureOptions)
    comparison: ComparisonOptions = field(default_factory=ComparisonOptions)
    baselines: ComparisonOptions = field(default_factory=ComparisonOptions)
    beyond: BeyondOptions = field(default_factory=BeyondOptions)
