"""What the controller does not know: step disturbances, parameter variation, sensor noise.

Seed §4: a step wave from t1 to t2 of 10 % or 20 % "of maximum input value", and slow
parameter variation p(t) = p (1 + a sin ωt) in the plant only.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from auvtrack.schema import check
from auvtrack.core import sim as core
from auvtrack.core.vehicle import COEFF_NAMES, N_COEFF
from auvtrack.model.vehicle import Coefficients

HYDRODYNAMIC = tuple(n for n in COEFF_NAMES if n[0] in "YN")  # the uncertain derivatives


@dataclass(frozen=True)
class StepDisturbance:
    """A load switched on over [t_start, t_end), its size a fraction of the maximum input.

    The maximum input value is ``max_input_deg`` (the 30° rudder limit of §4.4, kept even
    when a run does not saturate the rudders). channel: ``stern``/``bow``/``both`` add
    fraction·max_input_deg to the rudder angle at the plant input; ``sway`` adds
    fraction·max_input_deg·(|Y_δs| + |Y_δb|)u², ``yaw`` fraction·max_input_deg·(|N_δs| + |N_δb|)u²:
    the largest sway force and yaw moment the two rudders can make. A negative fraction
    pushes the other way.
    """

    channel: Literal["stern", "bow", "both", "sway", "yaw"] = "bow"
    fraction: float = 0.1
    t_start: float = 10.0
    t_end: float = 20.0
    max_input_deg: float = 30.0

    def __post_init__(self):
        check(math.isfinite(self.fraction), "fraction must be finite")
        check(0.0 <= self.t_start < self.t_end, "need 0 <= t_start < t_end")
        check(self.max_input_deg > 0 and math.isfinite(self.max_input_deg),
              "max_input_deg must be a positive number")

    def rows(self, c: Coefficients) -> list[list[float]]:
        """Kernel rows [channel, magnitude (equation units), t_start, t_end]."""
        mag = self.fraction * self.max_input_deg
        u2 = c.u ** 2
        per_deg = dict(zip(COEFF_NAMES, c.as_array()))  # rudder derivatives per degree
        by_channel = {
            "stern": [(core.DIST_STERN, mag)],
            "bow": [(core.DIST_BOW, mag)],
            "both": [(core.DIST_STERN, mag), (core.DIST_BOW, mag)],
            "sway": [(core.DIST_SWAY, mag * (abs(per_deg["Y_delta_s"])
                                             + abs(per_deg["Y_delta_b"])) * u2)],
            "yaw": [(core.DIST_YAW, mag * (abs(per_deg["N_delta_s"])
                                           + abs(per_deg["N_delta_b"])) * u2)],
        }
        return [[ch, m, self.t_start, self.t_end] for ch, m in by_channel[self.channel]]


@dataclass(frozen=True)
class ParameterVariation:
    """p(t) = p (1 + relative_amplitude · sin(omega t + phase)) in the truth plant.

    ``parameter``: a coefficient name, ``hydrodynamic`` (every Y_*, N_* derivative) or
    ``all`` (every coefficient, u included).
    """

    parameter: str = "hydrodynamic"
    relative_amplitude: float = 0.1
    omega: float = 0.5
    phase_deg: float = 0.0

    def __post_init__(self):
        allowed = (*COEFF_NAMES, "hydrodynamic", "all")
        check(self.parameter in allowed,
              f"unknown parameter {self.parameter!r} (allowed: {', '.join(allowed)})")
        check(abs(self.relative_amplitude) < 1.0, "relative_amplitude must be below 1 in size")
        check(math.isfinite(self.omega), "omega must be finite")

    def names(self) -> tuple[str, ...]:
        return {"hydrodynamic": HYDRODYNAMIC, "all": COEFF_NAMES}.get(
            self.parameter, (self.parameter,))


def variation_table(variations) -> np.ndarray:
    """Kernel array (3, 16): relative amplitude, ω, phase for each coefficient."""
    var = np.zeros((3, N_COEFF))
    for v in variations:
        for name in v.names():
            k = COEFF_NAMES.index(name)
            check(var[0, k] == 0.0, f"parameter {name} is varied twice")
            var[:, k] = (v.relative_amplitude, v.omega, math.radians(v.phase_deg))
    return var


@dataclass(frozen=True)
class SensorNoise:
    """White measurement noise (standard deviations), drawn anew each step or control
    sample from a counter-based generator: the same seed gives the same noise anywhere."""

    x: float = 0.0
    y: float = 0.0
    psi_deg: float = 0.0
    v: float = 0.0
    r_deg_per_T: float = 0.0
    ydot: float = 0.0
    seed: int = 0

    def __post_init__(self):
        for name in ("x", "y", "psi_deg", "v", "r_deg_per_T", "ydot"):
            check(getattr(self, name) >= 0.0, f"noise {name} must be non-negative")
        check(self.seed >= 0, "seed must be non-negative")

    def std(self) -> np.ndarray:
        """Per channel of the measurement [x, y, ψ, v, r, ẏ], internal units."""
        return np.array([self.x, self.y, math.radians(self.psi_deg), self.v,
                         math.radians(self.r_deg_per_T), self.ydot])
