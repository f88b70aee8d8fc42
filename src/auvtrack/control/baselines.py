"""Baseline laws to compare the seed's three against: LQR and a PID autopilot.

Both go through the public law interface of :mod:`auvtrack.control.laws` (``kind = "lqr"``,
``kind = "pid"`` in a scenario file); their kernels are in ``core.baselines``.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from auvtrack.schema import check, positive
from auvtrack.control.laws import (DESIGN_FIELDS, Controller, Kernels, design_params,
                                   params_type)
from auvtrack.core import baselines as core
from auvtrack.model.vehicle import Coefficients


def cruise_linearization(design: Coefficients) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of Eqs. (21)-(25) linearized at straight-line cruise ψ = v = r = 0, δ = 0, for
    the state [y (L), ψ (rad), v (U), r (rad/T)] and the rudders [δs, δb] (deg):
    ẏ = u ψ + v (Eq. 25), ψ̇ = r (Eq. 23), [v̇, ṙ] = u a [v, r] + u² b δ (Eqs. 21-22, drag
    neglected as in §3.1). x is left out: nothing depends on it (a neutral state)."""
    m = design.model_matrices()
    u = design.u
    a = np.zeros((4, 4))
    a[0, 1], a[0, 2], a[1, 3] = u, 1.0, 1.0
    a[2:, 2:] = u * m["a"]
    b = np.zeros((4, 2))
    b[2:, :] = u * u * m["b"]
    return a, b


def _control():
    try:
        import control
    except ImportError:
        raise ValueError("kind = 'lqr' needs python-control: pip install control") from None
    return control


@functools.lru_cache(maxsize=256)  # campaigns pack the same law thousands of times
def _lqr_gains(q, r, design):
    control = _control()
    a, b = cruise_linearization(design)
    try:  # scipy's matrix balancing casts unused NaN indices when a weight is tiny: no warning
        with np.errstate(invalid="ignore"):
            k, _, e = control.lqr(a, b, np.diag(q), np.diag(r))
    except Exception as exc:  # python-control's solver errors (not stabilizable, ...)
        raise ValueError(f"LQR design failed: {exc}") from None
    if not np.all(np.isfinite(k)):
        raise ValueError("LQR design failed: the gains are not finite (weights too far apart)")
    k.setflags(write=False)
    e.setflags(write=False)
    return np.asarray(k), np.asarray(e)


LQRParams = params_type("LQRParams", *DESIGN_FIELDS, "k_s_y", "k_s_psi", "k_s_v", "k_s_r",
                        "k_b_y", "k_b_psi", "k_b_v", "k_b_r")
PIDParams = params_type("PIDParams", *DESIGN_FIELDS, "kp_y", "kp_psi", "ki_y", "ki_psi", "kd_y",
                        "kd_psi", "windup_limit_deg", "anti_windup")


@dataclass(frozen=True)
class LQR(Controller):
    """LQR on the sway/yaw error dynamics with feedforward from model inversion.

    δ = δ_ff(t) - K [ỹ, ψ̃, v - v_d, r - r_d] (see ``core.baselines.lqr_command``): δ_ff
    are the rudders that keep the design model on the reference (Eqs. 28-29 solved with
    ÿ = ÿ_d, ψ̈ = ψ̈_d, evaluated at the reference's own ψ_d, v_d, r_d), K minimizes
    ∫ eᵀQe + δ̃ᵀRδ̃ dt for the design model linearized at straight-line cruise
    (:func:`cruise_linearization`), from python-control's ``lqr``. Not in the seed: a
    fixed-gain linear design, exact only near ψ = 0 (the seed's laws invert the model at
    the measured state). ``q``: weights on ỹ [1/L²], ψ̃ [1/rad²], ṽ [1/U²], r̃ [T²/rad²];
    ``r``: weights on δs, δb [1/deg²].
    """

    q: tuple[float, float, float, float] = (1.0, 1.0, 0.0, 0.0)
    r: tuple[float, float] = (1e-4, 1e-4)
    design: Coefficients = field(default_factory=Coefficients)

    kind: ClassVar[str] = "lqr"
    Params: ClassVar[type] = LQRParams
    kernels: ClassVar[Kernels] = Kernels(core.lqr_command)

    def __post_init__(self):
        for w in self.q:
            check(w >= 0 and math.isfinite(w), f"q weights must be >= 0, got {w!r}")
        check(self.q[0] > 0 and self.q[1] > 0, "q needs positive weights on y and psi "
              "(else the tracking errors are not penalized)")
        for w in self.r:
            positive("r", w)
        self.design_gains()  # python-control present, Riccati solvable

    def design_gains(self) -> tuple[np.ndarray, np.ndarray]:
        """(K (2×4), closed-loop eigenvalues of A - BK) as python-control's ``lqr`` gives them."""
        return _lqr_gains(self.q, self.r, self.design)

    def params(self):
        k, _ = self.design_gains()
        return self.Params(*design_params(self.design).values(), *map(float, k.ravel()))


@dataclass(frozen=True)
class PID(Controller):
    """Sway/heading PID autopilot, each channel decoupled through the design model.

    The servo laws of §3.2 with an integral term, μ = ÿ_d - k_d dỹ/dt - k_p ỹ - k_i ∫ỹ dt
    and ν likewise in ψ̃, turned into rudders by Eqs. (30)-(31) as computed torque does:
    on the exact model each channel is the double integrator ë = servo - (its feedforward)
    (Eqs. 28-29), so the error obeys e''' + k_d ë + k_p ė + k_i e = 0 and a constant
    disturbance leaves no steady error. With ``anti_windup`` a channel's integrator stops
    while it would push a commanded rudder further beyond ``windup_limit_deg`` (set it to
    the rudders' ``limit_deg``). Gains per channel (y, ψ): k_p [1/T²], k_i [1/T³],
    k_d [1/T]; the defaults are a triple pole at s = -3 (k_p = 3λ², k_i = λ³, k_d = 3λ).
    """

    kp: tuple[float, float] = (27.0, 27.0)
    ki: tuple[float, float] = (27.0, 27.0)
    kd: tuple[float, float] = (9.0, 9.0)
    windup_limit_deg: float = 30.0
    anti_windup: bool = True
    design: Coefficients = field(default_factory=Coefficients)

    kind: ClassVar[str] = "pid"
    Params: ClassVar[type] = PIDParams
    kernels: ClassVar[Kernels] = Kernels(core.pid_command, core.pid_state_rate)
    state_names: ClassVar[tuple[str, ...]] = ("integral_error_y_L_T", "integral_error_psi_rad_T")

    def __post_init__(self):
        for name in ("kp", "kd"):
            for v in getattr(self, name):
                positive(name, v)
        for v in self.ki:
            check(v >= 0 and math.isfinite(v), f"ki must be >= 0, got {v!r}")
        positive("windup_limit_deg", self.windup_limit_deg)
        for j, (kp, ki, kd) in enumerate(zip(self.kp, self.ki, self.kd), start=1):
            check(kd * kp > ki, f"channel {j}: s³ + kd s² + kp s + ki is unstable "
                  f"(needs kd·kp > ki, got {kd * kp:g} <= {ki:g})")

    @classmethod
    def from_poles(cls, lam: tuple[float, float], **kw) -> PID:
        """Gains placing each channel's poles at a triple -λ (k_p = 3λ², k_i = λ³, k_d = 3λ)."""
        return cls(kp=tuple(3 * x * x for x in lam), ki=tuple(x ** 3 for x in lam),
                   kd=tuple(3 * x for x in lam), **kw)

    def poles(self) -> tuple[np.ndarray, np.ndarray]:
        """Roots of each channel's error polynomial s³ + k_d s² + k_p s + k_i (exact model)."""
        return tuple(np.roots([1.0, kd, kp, ki]) if ki else np.roots([1.0, kd, kp])
                     for kp, ki, kd in zip(self.kp, self.ki, self.kd))

    def params(self):
        return self.Params(*design_params(self.design).values(), *self.kp, *self.ki, *self.kd,
                           self.windup_limit_deg, 1.0 if self.anti_windup else 0.0)

    def initial_state(self, y0, ydot0, psi0, r0) -> np.ndarray:
        return np.zeros(core.PID_NSTATE)
