"""The seed chapter's published numbers (Tables 1 and 2) and its §4 setups."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from auvtrack.model.disturbances import StepDisturbance
from auvtrack.model.references import SumOfSines

RUDDER_LIMIT_DEG = 30.0  # §4.4: "a conventional value for the saturation of rudders"


@dataclass(frozen=True)
class SeedTable1Row:
    """One row of the seed's Table 1: verdict and δb range (deg) at 10 % and 20 %."""

    lam: float
    stable_10: bool
    range_10_deg: tuple[float, float] | None
    stable_20: bool
    range_20_deg: tuple[float, float] | None = None

    def stable(self, fraction: float) -> bool:
        return self.stable_10 if round(fraction, 6) == 0.1 else self.stable_20

    def range_deg(self, fraction: float) -> tuple[float, float] | None:
        return self.range_10_deg if round(fraction, 6) == 0.1 else self.range_20_deg


SEED_FRACTIONS = (0.1, 0.2)  # Table 1's disturbance sizes

# Table 1 (§4.1); its first two rows are printed without λ: they are λ = 1, 2.
SEED_TABLE1 = (
    SeedTable1Row(1, False, None, False),
    SeedTable1Row(2, False, None, False),
    SeedTable1Row(3, False, None, False),
    SeedTable1Row(4, True, (-60.0, 140.0), False),
    SeedTable1Row(5, True, (-50.0, 60.0), False),
    SeedTable1Row(6, True, (-60.0, 80.0), False),
)

# Table 2 (§4.4), as printed (the digits matter for the bracket inference).
SEED_TABLE2_TEXT = {1.0: "1.267578", 2.0: "1.181562", 3.0: "0.84472656"}
SEED_TABLE2 = {lam: float(text) for lam, text in SEED_TABLE2_TEXT.items()}


def seed_table1_row(lam: float) -> SeedTable1Row | None:
    return next((r for r in SEED_TABLE1 if r.lam == lam), None)


def table1_reference() -> SumOfSines:
    """§4.1: [y_d, ψ_d] = [2 sin t, cos 2t] (ψ_d in rad)."""
    return SumOfSines.seed(2.0, 1.0, 2.0, "cos")


# The three seed references of §4.1-4.3, by the controller that used them.
SEED_REFERENCES = {
    "computed_torque": ("[2 sin t, cos 2t]", (2.0, 1.0, 2.0, "cos")),
    "adaptive": ("[2 sin 0.3t, cos 0.2t]", (2.0, 0.3, 0.2, "cos")),
    "sliding": ("[2 sin t, sin t]", (2.0, 1.0, 1.0, "sin")),
}


def seed_reference(kind: str) -> SumOfSines:
    return SumOfSines.seed(*SEED_REFERENCES[kind][1])


# --- the disturbance of Table 1, which the seed leaves open -------------------------------

Basis = Literal["limit", "run"]


@dataclass(frozen=True)
class DisturbanceReading:
    """Channel, sign, timing [t_start, t_end) (T) and basis of "maximum input value":
    ``limit`` = the 30° rudder limit of §4.4; ``run`` = the largest |δ| the same
    controller commands in the undisturbed run (Table 1's runs are unsaturated)."""

    channel: Literal["stern", "bow", "both", "sway", "yaw"] = "bow"
    sign: int = -1
    t_start_T: float = 10.0
    t_end_T: float = 20.0
    basis: Basis = "run"

    @property
    def label(self) -> str:
        s = "+" if self.sign > 0 else "-"
        return (f"{self.channel} {s}, t {self.t_start_T:g}-{self.t_end_T:g}, "
                f"basis {self.basis}")

    def disturbance(self, fraction: float, undisturbed_max_deg: float) -> StepDisturbance:
        base = RUDDER_LIMIT_DEG if self.basis == "limit" else undisturbed_max_deg
        return StepDisturbance(channel=self.channel, fraction=self.sign * fraction,
                               t_start=self.t_start_T, t_end=self.t_end_T, max_input_deg=base)


PRIMARY_READING = DisturbanceReading()
LEGACY_READING = DisturbanceReading(sign=+1, basis="limit")  # the built-ins' former default
