"""Ocean current: constant or slowly varying (Gauss-Markov), and what the laws measure.

The plant is written in velocities relative to the water (Fossen 2021, ch. 10): the state v
of Eqs. (19)-(22) is the sway velocity through the water and u the speed through the water
(held, as in the seed); the kinematics (24)-(25) add the current, ẋ = u cos ψ - v sin ψ +
V_x, ẏ = u sin ψ + v cos ψ + V_y. This is exact for an irrotational current constant in
the earth frame, with the rigid-body terms written in relative velocity (then
M_RB ν̇ + C_RB(ν)ν = M_RB ν̇_r + C_RB(ν_r)ν_r). A slowly varying current is held constant
over each step, so dV_c/dt is neglected (it is zero within a step and the process is slow).

The laws are not told the current. They measure y, ψ and ẏ over ground always, and the
sway velocity either through the water (``velocity = "water"``, a DVL in water-track) or
over ground (``"ground"``, bottom-track: v + v_c, v_c = -V_x sin ψ + V_y cos ψ).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from auvtrack.schema import check
from auvtrack.core import currents as core


@dataclass(frozen=True)
class Current:
    """``speed_U`` toward ``direction_deg`` (earth frame, from x = north toward y = east),
    with optional Gauss-Markov variation of each (standard deviation of the stationary
    process and its correlation time, T); ``velocity``: the sway velocity the laws
    measure (through the ``water`` or over ``ground``)."""

    speed_U: float = 0.0
    direction_deg: float = 0.0
    speed_std_U: float = 0.0
    speed_time_constant_T: float = 20.0
    direction_std_deg: float = 0.0
    direction_time_constant_T: float = 20.0
    velocity: Literal["water", "ground"] = "water"

    def __post_init__(self):
        for name in ("speed_U", "direction_deg", "speed_std_U", "direction_std_deg"):
            check(math.isfinite(getattr(self, name)), f"{name} must be finite")
        check(abs(self.speed_U) <= 10.0, f"speed_U = {self.speed_U:g}: at most 10 (U)")
        check(self.speed_std_U >= 0 and self.direction_std_deg >= 0,
              "speed_std_U and direction_std_deg must be >= 0")
        for name in ("speed_time_constant_T", "direction_time_constant_T"):
            v = getattr(self, name)
            check(v > 0 and math.isfinite(v), f"{name} must be a positive number")
        if self.direction_std_deg > 0:
            check(self.speed_U != 0 or self.speed_std_U > 0,
                  "a varying direction needs a current (speed_U or speed_std_U)")

    @property
    def varying(self) -> bool:
        return self.speed_std_U > 0 or self.direction_std_deg > 0

    def velocity_U(self) -> tuple[float, float]:
        """The mean current's (V_x, V_y), U."""
        b = math.radians(self.direction_deg)
        return self.speed_U * math.cos(b), self.speed_U * math.sin(b)

    def pack(self) -> np.ndarray:
        """Kernel vector (``core.currents`` CUR_* layout)."""
        p = np.zeros(core.N_CURRENT)
        p[core.CUR_SPEED] = self.speed_U
        p[core.CUR_DIR] = math.radians(self.direction_deg)
        p[core.CUR_SPEED_STD] = self.speed_std_U
        p[core.CUR_SPEED_TAU] = self.speed_time_constant_T
        p[core.CUR_DIR_STD] = math.radians(self.direction_std_deg)
        p[core.CUR_DIR_TAU] = self.direction_time_constant_T
        p[core.CUR_GROUND_V] = 1.0 if self.velocity == "ground" else 0.0
        return p

    def path(self, n_steps: int, dt: float, seed: int = 0, run_id: int = 0) -> np.ndarray:
        """(n_steps + 1, 2): speed (U) and direction (deg) at each step, as run ``run_id``
        of noise seed ``seed`` draws them."""
        out = np.empty((n_steps + 1, 2))
        core.current_path(self.pack(), seed, run_id, dt, out)
        out[:, 1] = np.degrees(out[:, 1])
        return out
