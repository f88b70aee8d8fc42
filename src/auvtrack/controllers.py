"""The three tracking controllers of the seed, as frozen configurations over the kernels.

Each controller packs its parameters for the compiled law (``core.controllers``), gives
its initial state, and names the three kernels the simulator is specialised on. Each is
designed on a model (``design``) that may differ from the truth plant.
"""
from __future__ import annotations

import itertools
import warnings
from dataclasses import dataclass, field
from typing import ClassVar, Literal

import numpy as np

from .config import check, positive
from .core import controllers as core
from .vehicle import Coefficients


class SPRWarning(UserWarning):
    """The adaptive gains violate the strictly-positive-real condition of §2.2."""


def _design_pack(design: Coefficients) -> list[float]:
    """[a11, a12, a21, a22, G11, G12, G21, G22, u] with G = b⁻¹/u² (see ``invert_model``)."""
    mats = design.model_matrices()
    g = np.linalg.inv(mats["b"]) / design.u ** 2
    return [*mats["a"].ravel(), *g.ravel(), design.u]


class Controller:
    """Interface: ``kernels`` (command, state_rate, post_step), ``params()``, ``initial_state()``."""

    kind: ClassVar[str]
    kernels: ClassVar[tuple]
    state_names: ClassVar[tuple[str, ...]] = ()

    def params(self) -> np.ndarray:
        raise NotImplementedError

    def initial_state(self, y0: float, ydot0: float, psi0: float, r0: float) -> np.ndarray:
        """Controller state at t = 0 given the first measurement (L, U, rad, rad/T)."""
        return np.zeros(0)


def _check_gains(name, pair):
    for v in pair:
        positive(name, v)


@dataclass(frozen=True)
class ComputedTorque(Controller):
    """Computed torque, seed §3.2, Eqs. (30)-(31), K_p = λ², K_v = 2λ (Eqs. 5-6)."""

    lam: tuple[float, float] = field(default=(5.0, 5.0), metadata={"key": "lambda"})
    design: Coefficients = field(default_factory=Coefficients)

    kind: ClassVar[str] = "computed_torque"
    kernels: ClassVar[tuple] = (core.ct_command, core.no_state_rate, core.no_post_step)

    def __post_init__(self):
        _check_gains("lambda", self.lam)

    def params(self) -> np.ndarray:
        return np.array(_design_pack(self.design) + list(self.lam))


@dataclass(frozen=True)
class SlidingMode(Controller):
    """Sliding ("suction") control, seed §2.3 and §3.4, with boundary layer Φ."""

    lam: tuple[float, float] = field(default=(5.0, 5.0), metadata={"key": "lambda"})
    k: tuple[float, float] = (10.0, 10.0)
    boundary_layer: tuple[float, float] = (0.1, 0.1)
    switching: Literal["sat", "sgn"] = "sat"
    design: Coefficients = field(default_factory=Coefficients)

    kind: ClassVar[str] = "sliding"
    kernels: ClassVar[tuple] = (core.sm_command, core.no_state_rate, core.no_post_step)

    def __post_init__(self):
        _check_gains("lambda", self.lam)
        _check_gains("k", self.k)
        _check_gains("boundary_layer", self.boundary_layer)

    def params(self) -> np.ndarray:
        return np.array(_design_pack(self.design) + list(self.lam) + list(self.k)
                        + list(self.boundary_layer) + [1.0 if self.switching == "sgn" else 0.0])

    def reaching_time_bound(self, s0: tuple[float, float]) -> tuple[float, float]:
        """Time for |s_i| to fall from |s_i(0)| to Φ_i when ṡ_i = -k_i sgn s_i (exact model)."""
        return tuple(max(0.0, (abs(s) - phi) / k)
                     for s, phi, k in zip(s0, self.boundary_layer, self.k))


def parameter_functions(design: Coefficients) -> np.ndarray:
    """p1..p8 of §3.3 for a model (p7 with the seed's typo corrected, see the kernel)."""
    m = design.model_matrices()
    return np.asarray(core.parameter_functions(*m["a"].ravel(), *m["b"].ravel(), design.u))


@dataclass(frozen=True)
class AdaptiveComputedTorque(Controller):
    """Adaptive computed torque, seed §2.2 and §3.3: Eqs. (34)-(35) with adaptation law (10).

    ``design`` gives the initial estimates p̂(0) = p(design) · ``initial_scale``; the estimates
    are kept in the box p(design)·[1 - bound, 1 + bound] (sign preserved), which is
    checked to keep Ĥ = [[p̂1, -p̂4], [-p̂5, p̂8]] invertible (Craig 1988).
    ``law = "lyapunov"`` is the adaptation law rederived with the cos ψ factor of Eq. (37);
    ``"seed"`` is Eq. (10) as printed. ``acceleration`` chooses ÿ, ψ̈ for W: from the plant
    (ideal measurement) or from a second-order filter on the measured y, ψ.
    """

    lam: tuple[float, float] = field(default=(10.0, 15.0), metadata={"key": "lambda"})
    phi: tuple[float, float] = (100.0, 100.0)
    gamma: tuple[float, ...] = (0.01,) * 8
    design: Coefficients = field(default_factory=Coefficients)
    initial_scale: tuple[float, ...] = (1.0,) * 8
    bound: float = 0.9
    law: Literal["lyapunov", "seed"] = "lyapunov"
    acceleration: Literal["ideal", "filtered"] = "ideal"
    filter_bandwidth: float = 50.0
    filter_damping: float = 0.7071067811865476

    kind: ClassVar[str] = "adaptive"
    kernels: ClassVar[tuple] = (core.ad_command, core.ad_state_rate, core.ad_post_step)
    state_names: ClassVar[tuple[str, ...]] = tuple(f"p_hat_{i}" for i in range(1, 9)) + (
        "filter_y", "filter_ydot", "filter_psi", "filter_psidot")

    def __post_init__(self):
        _check_gains("lambda", self.lam)
        _check_gains("phi", self.phi)
        if len(self.gamma) == 1:
            object.__setattr__(self, "gamma", self.gamma * 8)
        if len(self.initial_scale) == 1:
            object.__setattr__(self, "initial_scale", self.initial_scale * 8)
        check(len(self.gamma) == 8, "gamma needs 1 or 8 values")
        check(len(self.initial_scale) == 8, "initial_scale needs 1 or 8 values")
        _check_gains("gamma", self.gamma)
        check(0.0 < self.bound < 1.0, "bound must be in (0, 1)")
        positive("filter_bandwidth", self.filter_bandwidth)
        positive("filter_damping", self.filter_damping)
        lo, hi = self.estimate_box()
        p0 = self.initial_estimates()
        check(bool(np.all((lo <= p0) & (p0 <= hi))),
              "initial_scale puts an initial estimate outside the box set by bound")
        check(self.min_det_hhat() > 0.0,
              f"bound = {self.bound} lets Ĥ become singular (det Ĥ changes sign in the box); "
              "choose a smaller bound")
        for warning in self.spr_violations():
            warnings.warn(warning, SPRWarning, stacklevel=3)

    def nominal_p(self) -> np.ndarray:
        return parameter_functions(self.design)

    def initial_estimates(self) -> np.ndarray:
        return self.nominal_p() * np.array(self.initial_scale)

    def estimate_box(self) -> tuple[np.ndarray, np.ndarray]:
        p = self.nominal_p()
        a, b = p * (1 - self.bound), p * (1 + self.bound)
        return np.minimum(a, b), np.maximum(a, b)

    def min_det_hhat(self) -> float:
        """min over the box of det Ĥ = p̂1 p̂8 - p̂4 p̂5, signed so that the nominal is positive
        (bilinear in the estimates, so the extremes are at the box's corners)."""
        lo, hi = self.estimate_box()
        p = self.nominal_p()
        sign = np.sign(p[0] * p[7] - p[3] * p[4])
        corners = itertools.product(*[(lo[i], hi[i]) for i in (0, 3, 4, 7)])
        return min(sign * (p1 * p8 - p4 * p5) for p1, p4, p5, p8 in corners)

    def spr_margins(self) -> tuple[float, float]:
        """K_v,j - φ_j: (s + φ)/(s² + K_v s + K_p) is SPR iff 0 < φ < K_v (K_p > 0).

        Re h(jω) · ((K_p - ω²)² + (K_v ω)²) = φ K_p + (K_v - φ) ω², positive for all ω, with
        ω² Re h → K_v - φ > 0 as ω → ∞ (relative degree one), iff φ < K_v = 2λ.
        """
        return tuple(2.0 * lam - phi for lam, phi in zip(self.lam, self.phi))

    def spr_violations(self) -> list[str]:
        out = []
        for j, (lam, phi, margin) in enumerate(zip(self.lam, self.phi, self.spr_margins()),
                                               start=1):
            if not margin > 0.0:
                out.append(f"adaptive gains violate the SPR condition of §2.2 in channel {j}: "
                           f"phi_{j} = {phi:g} must be below K_v = 2*lambda_{j} = {2 * lam:g}; "
                           "the Lyapunov proof of Eq. (10) does not apply")
        return out

    def params(self) -> np.ndarray:
        lo, hi = self.estimate_box()
        acc = core.ACC_FILTERED if self.acceleration == "filtered" else core.ACC_IDEAL
        law = core.LAW_SEED if self.law == "seed" else core.LAW_LYAPUNOV
        out = np.concatenate([list(self.lam), list(self.phi), list(self.gamma), lo, hi,
                              [acc, self.filter_bandwidth, self.filter_damping, law]])
        assert out.size == core.AD_NPARAM
        return out

    def initial_state(self, y0: float, ydot0: float, psi0: float, r0: float) -> np.ndarray:
        """p̂(0), and the acceleration filters in the steady state of a signal moving at
        constant rate (lag 2ζ/ω_f), so that their first acceleration estimate is zero."""
        lag = 2.0 * self.filter_damping / self.filter_bandwidth
        return np.concatenate([self.initial_estimates(),
                               [y0 - lag * ydot0, ydot0, psi0 - lag * r0, r0]])

    def lyapunov(self, error_y, error_ydot, error_psi, error_psidot, p_hat,
                 p_true) -> np.ndarray:
        """V of Eq. (12): Xᵀ ℙ X + P̃ᵀ Γ⁻¹ P̃ with ℙ from the KYP lemma, per channel
        ℙ_j = [[φ K_v + K_p, φ], [φ, 1]] (then ℙB = Cᵀ and Aᵀℙ + ℙA = -diag(2φK_p, 2(K_v-φ)))."""
        v = np.zeros(np.shape(error_y))
        for e, ed, lam, phi in ((error_y, error_ydot, self.lam[0], self.phi[0]),
                                (error_psi, error_psidot, self.lam[1], self.phi[1])):
            kv, kp = 2 * lam, lam * lam
            v = v + (phi * kv + kp) * e * e + 2 * phi * e * ed + ed * ed
        p_err = np.asarray(p_true) - np.asarray(p_hat)
        return v + np.sum(p_err * p_err / np.array(self.gamma), axis=-1)


CONTROLLERS: dict[str, type[Controller]] = {
    c.kind: c for c in (ComputedTorque, AdaptiveComputedTorque, SlidingMode)}

