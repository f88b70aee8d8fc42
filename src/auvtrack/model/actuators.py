"""Rudders: saturation (seed §4.4, 30° by default) and an optional rate limit."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from auvtrack.schema import check


@dataclass(frozen=True)
class Rudders:
    """Both rudders saturate at ±limit_deg (``inf``: no limit, as in Table 1's "required
    range"). With a rate limit, each rudder is a servo δ̇ = clip((sat(δ_cmd) - δ)/τ, ±rate)."""

    limit_deg: float = field(default=30.0, metadata={"inf": True})
    rate_limit_deg_per_T: float = 0.0
    servo_time_constant: float = 0.05

    def __post_init__(self):
        check(self.limit_deg > 0, "limit_deg must be positive (inf for none)")
        check(self.rate_limit_deg_per_T >= 0 and math.isfinite(self.rate_limit_deg_per_T),
              "rate_limit_deg_per_T must be a non-negative number (0 for none)")
        check(self.servo_time_constant > 0, "servo_time_constant must be positive")

    def pack(self) -> np.ndarray:
        return np.array([self.limit_deg, self.rate_limit_deg_per_T, self.servo_time_constant])
