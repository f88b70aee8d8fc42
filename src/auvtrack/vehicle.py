"""The vehicle: hydrodynamic coefficients of seed §4 and the optional cross-flow drag.

Units (seed §4, normalized): lengths in vehicle lengths L, speeds in U, time in T = L/U.
Rudder angles enter the equations in degrees (README "Units" gives the evidence).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from .config import check, positive
from .core import vehicle as core

COEFFICIENT_NAMES = core.COEFF_NAMES
MAX_SPEED = 1e3  # normalized forward speed; far beyond any physical vehicle, keeps u² finite


@dataclass(frozen=True)
class Coefficients:
    """Normalized coefficients of Eqs. (19)-(20); defaults are the seed's §4 values.

    §4 prints Y_v, Y_r, N_v, N_r twice: the dots of the added-mass derivatives were lost.
    Matching the NPS AUV II data (Healey & Lienard 1993) the first of each pair is the
    added mass: Y_v̇ = -0.03430, Y_ṙ = -0.00178, N_v̇ = -0.00178, N_ṙ = -0.00047.
    """

    m: float = 0.0358
    I_z: float = 0.0022
    x_G: float = 0.0014
    Y_vdot: float = -0.03430
    Y_rdot: float = -0.00178
    N_vdot: float = -0.00178
    N_rdot: float = -0.00047
    Y_v: float = -0.10700
    Y_r: float = 0.01187
    N_v: float = -0.00769
    N_r: float = -0.00390
    Y_delta_s: float = 0.01241
    Y_delta_b: float = 0.01241
    N_delta_s: float = -0.0047
    N_delta_b: float = 0.0035
    u: float = 1.0

    def __post_init__(self):
        for name in COEFFICIENT_NAMES:
            check(math.isfinite(getattr(self, name)), f"{name} must be finite")
        positive("u", self.u)
        check(self.u <= MAX_SPEED, f"u = {self.u:g} exceeds {MAX_SPEED:g} (normalized: 1 is the "
              "design speed)")
        m11, m12, m21, m22 = core.mass_matrix(self.as_array())
        check(m11 > 0 and m11 * m22 - m12 * m21 > 0,
              "the mass matrix of Eqs. (19)-(20) must be positive definite")
        a = self.model_matrices()
        check(abs(np.linalg.det(a["b"])) > 1e-12, "the rudder matrix b is singular")

    def as_array(self) -> np.ndarray:
        return np.array([getattr(self, n) for n in COEFFICIENT_NAMES], dtype=float)

    def replace(self, **changes) -> Coefficients:
        return dataclasses.replace(self, **changes)

    def scaled(self, factors: dict[str, float]) -> Coefficients:
        """Coefficients with each named one multiplied by its factor."""
        return self.replace(**{k: getattr(self, k) * f for k, f in factors.items()})

    def model_matrices(self) -> dict[str, np.ndarray]:
        """a (2×2) and b (2×2, per degree of rudder) of Eqs. (21)-(22)."""
        a11, a12, a21, a22, b11, b12, b21, b22 = core.model_matrices(self.as_array())
        return {"a": np.array([[a11, a12], [a21, a22]]), "b": np.array([[b11, b12], [b21, b22]])}


@dataclass(frozen=True)
class CrossflowDrag:
    """Cross-flow drag d1, d2 of Eqs. (19)-(20), neglected by the seed (§3.1).

    d1 = ∫ C_Dy h(ξ) (v+ξr)|v+ξr| dξ over ξ ∈ [xi_tail, xi_nose] (normalized: ρ/2 is absorbed
    by the (ρ/2)L²U² force scale), h the hull height profile in L: an ellipse of maximum
    height ``max_height``, or the piecewise-linear ``profile_height`` at ``profile_xi``.
    Gauss-Legendre quadrature with ``nodes`` points.
    """

    enabled: bool = False
    drag_coefficient: float = 0.6
    max_height: float = 0.05
    xi_tail: float = -0.5
    xi_nose: float = 0.5
    nodes: int = 24
    profile_xi: tuple[float, ...] = ()
    profile_height: tuple[float, ...] = ()

    def __post_init__(self):
        positive("drag_coefficient", self.drag_coefficient)
        positive("max_height", self.max_height)
        check(self.xi_tail < self.xi_nose, "xi_tail must be below xi_nose")
        check(2 <= self.nodes <= 200, "nodes must be between 2 and 200")
        check(len(self.profile_xi) == len(self.profile_height),
              "profile_xi and profile_height need the same length")
        if self.profile_xi:
            check(len(self.profile_xi) >= 2 and bool(np.all(np.diff(self.profile_xi) > 0)),
                  "profile_xi must hold at least two increasing stations")
            check(min(self.profile_height) >= 0, "profile_height must be non-negative")

    def height(self, xi: np.ndarray) -> np.ndarray:
        if self.profile_xi:
            return np.interp(xi, self.profile_xi, self.profile_height, left=0.0, right=0.0)
        x = (2 * xi - self.xi_tail - self.xi_nose) / (self.xi_nose - self.xi_tail)
        return self.max_height * np.sqrt(np.clip(1.0 - x * x, 0.0, None))

    def quadrature(self) -> tuple[np.ndarray, np.ndarray]:
        """(ξ_q, C_Dy h(ξ_q) w_q); empty when disabled."""
        if not self.enabled:
            return np.zeros(0), np.zeros(0)
        x, w = np.polynomial.legendre.leggauss(self.nodes)
        half = 0.5 * (self.xi_nose - self.xi_tail)
        xi = self.xi_tail + half * (x + 1.0)
        return xi, self.drag_coefficient * self.height(xi) * w * half


@dataclass(frozen=True)
class Vehicle:
    """The truth plant: coefficients plus the cross-flow drag option."""

    coefficients: Coefficients = field(default_factory=Coefficients)
    drag: CrossflowDrag = field(default_factory=CrossflowDrag)
