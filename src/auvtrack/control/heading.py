"""Heading-only laws, for line-of-sight path following with the sway left free: the heading
channel of the seed's §3.2 law (``kind = "heading_computed_torque"``) and the heading forms
of the baselines (``"heading_pid"``, ``"heading_lqr"``).

Each steers one combined rudder δ, (δs, δb) = δ (w_s, w_b) by ``rudder``: ``stern``
(δs = δ, δb = 0), ``bow``, or ``opposed`` (δs = δ, δb = -δ: for the seed's vehicle a nearly
pure yaw moment).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import ClassVar, Literal

import numpy as np

from auvtrack.schema import check, positive
from auvtrack.control.laws import Controller, Kernels, params_type
from auvtrack.core import heading as core
from auvtrack.model.vehicle import Coefficients

# Rudder allocations (w_s, w_b) of the combined rudder δ.
ALLOCATIONS = {"stern": (1.0, 0.0), "bow": (0.0, 1.0), "opposed": (1.0, -1.0)}


HEAD_FIELDS = ("a21", "a22", "bw", "u_U")  # the design model's yaw row, bw = b21 w_s + b22 w_b
HeadingComputedTorqueParams = params_type("HeadingComputedTorqueParams", *HEAD_FIELDS,
                                          "lam_psi", "w_s", "w_b")
HeadingPIDParams = params_type("HeadingPIDParams", *HEAD_FIELDS, "kp", "ki", "kd", "w_s", "w_b",
                               "windup_limit_deg", "anti_windup")
HeadingLQRParams = params_type("HeadingLQRParams", *HEAD_FIELDS, "k_psi", "k_v", "k_r", "w_s",
                               "w_b")


@dataclass(frozen=True)
class _HeadingLaw(Controller):
    """What the heading laws share: the combined rudder and the design model."""

    heading_only: ClassVar[bool] = True  # the sway is left free (path following by LOS)
    needs_two_rudders: ClassVar[bool] = False

    def _check_rudder(self):
        check(abs(self.yaw_effectiveness()) > 1e-12,
              f"rudder = {self.rudder!r} makes no yaw moment on the design model")

    @property
    def allocation(self) -> tuple[float, float]:
        return ALLOCATIONS[self.rudder]

    def yaw_effectiveness(self) -> float:
        """b21 w_s + b22 w_b: ψ̈ per degree of the combined rudder per u²."""
        b = self.design.model_matrices()["b"]
        ws, wb = self.allocation
        return float(b[1, 0] * ws + b[1, 1] * wb)

    def _design_head(self) -> dict[str, float]:
        """a21, a22, bw = b21 w_s + b22 w_b, u of the design model, and the allocation."""
        a = self.design.model_matrices()["a"]
        ws, wb = self.allocation
        return dict(a21=float(a[1, 0]), a22=float(a[1, 1]), bw=self.yaw_effectiveness(),
                    u_U=float(self.design.u), w_s=float(ws), w_b=float(wb))


@dataclass(frozen=True)
class HeadingComputedTorque(_HeadingLaw):
    """Computed torque on the heading alone, seed Eq. (29) with the servo ν of §3.2:
    ψ̃ obeys ψ̃̈ + 2λψ̃̇ + λ²ψ̃ = 0 on the exact model while the sway is free."""

    lam: float = field(default=2.0, metadata={"key": "lambda"})
    rudder: Literal["stern", "bow", "opposed"] = "stern"
    design: Coefficients = field(default_factory=Coefficients)

    kind: ClassVar[str] = "heading_computed_torque"
    Params: ClassVar[type] = HeadingComputedTorqueParams
    kernels: ClassVar[Kernels] = Kernels(core.heading_ct_command)

    def __post_init__(self):
        positive("lambda", self.lam)
        self._check_rudder()

    def params(self):
        return self.Params(**self._design_head(), lam_psi=self.lam)


@dataclass(frozen=True)
class HeadingPID(_HeadingLaw):
    """The ψ channel of the PID baseline on the combined rudder: ν = ψ̈_d - k_d dψ̃/dt
    - k_p ψ̃ - k_i ∫ψ̃ dt turned into δ by Eq. (29), so that on the exact model
    ψ̃''' + k_d ψ̃̈ + k_p ψ̃̇ + k_i ψ̃ = 0 with the sway free, and a constant yaw disturbance
    (or a sway measured over ground in a current) leaves no steady heading error. Gains
    k_p [1/T²], k_i [1/T³], k_d [1/T]; the defaults are a triple pole at s = -1.5. With
    ``anti_windup`` the integrator stops while it would push δ further beyond
    ``windup_limit_deg``."""

    kp: float = 6.75
    ki: float = 3.375
    kd: float = 4.5
    windup_limit_deg: float = 30.0
    anti_windup: bool = True
    rudder: Literal["stern", "bow", "opposed"] = "stern"
    design: Coefficients = field(default_factory=Coefficients)

    kind: ClassVar[str] = "heading_pid"
    Params: ClassVar[type] = HeadingPIDParams
    kernels: ClassVar[Kernels] = Kernels(core.heading_pid_command, core.heading_pid_state_rate)
    state_names: ClassVar[tuple[str, ...]] = ("integral_error_psi_rad_T",)

    def __post_init__(self):
        positive("kp", self.kp)
        positive("kd", self.kd)
        check(self.ki >= 0 and math.isfinite(self.ki), f"ki must be >= 0, got {self.ki!r}")
        positive("windup_limit_deg", self.windup_limit_deg)
        check(self.kd * self.kp > self.ki, f"s³ + kd s² + kp s + ki is unstable (needs "
              f"kd·kp > ki, got {self.kd * self.kp:g} <= {self.ki:g})")
        self._check_rudder()

    def params(self):
        return self.Params(**self._design_head(), kp=self.kp, ki=self.ki, kd=self.kd,
                           windup_limit_deg=self.windup_limit_deg,
                           anti_windup=1.0 if self.anti_windup else 0.0)

    def initial_state(self, y0, ydot0, psi0, r0) -> np.ndarray:
        return np.zeros(core.HP_NSTATE)


def heading_linearization(design: Coefficients, allocation) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of Eqs. (21)-(23) linearized at straight-line cruise for the state
    [ψ (rad), v (U), r (rad/T)] and the combined rudder δ (deg): ψ̇ = r,
    [v̇, ṙ] = u a [v, r] + u² b w δ."""
    m = design.model_matrices()
    u = design.u
    a = np.zeros((3, 3))
    a[0, 2] = 1.0
    a[1:, 1:] = u * m["a"]
    b = np.zeros((3, 1))
    b[1:, 0] = u * u * m["b"] @ np.asarray(allocation, dtype=float)
    return a, b


@functools.lru_cache(maxsize=256)  # campaigns pack the same law thousands of times
def _heading_lqr_gains(q, r, design, allocation):
    from auvtrack.control.baselines import _control
    a, b = heading_linearization(design, allocation)
    try:
        k, _, e = _control().lqr(a, b, np.diag(q), np.array([[r]]))
    except Exception as exc:  # python-control's solver errors (not stabilizable, ...)
        raise ValueError(f"LQR design failed: {exc}") from None
    k, e = np.asarray(k), np.asarray(e)
    k.setflags(write=False)
    e.setflags(write=False)
    return k, e


@dataclass(frozen=True)
class HeadingLQR(_HeadingLaw):
    """LQR on the heading with the sway free, the heading form of the LQR baseline:
    δ = δ_ff - K [ψ̃, v, r - ψ̇_d] (``core.heading.heading_lqr_command``), K minimizing
    ∫ xᵀQx + R δ̃² dt for :func:`heading_linearization`, from python-control's ``lqr``.
    Not in the seed: a fixed-gain linear design, exact near cruise. ``q``: weights on
    ψ̃ [1/rad²], v [1/U²], r̃ [T²/rad²]; ``r``: on δ [1/deg²]."""

    q: tuple[float, float, float] = (1.0, 0.0, 0.0)
    r: float = 1e-4
    rudder: Literal["stern", "bow", "opposed"] = "stern"
    design: Coefficients = field(default_factory=Coefficients)

    kind: ClassVar[str] = "heading_lqr"
    Params: ClassVar[type] = HeadingLQRParams
    kernels: ClassVar[Kernels] = Kernels(core.heading_lqr_command)

    def __post_init__(self):
        check(len(self.q) == 3, f"q needs 3 weights (psi, v, r), got {len(self.q)}")
        for w in self.q:
            check(w >= 0 and math.isfinite(w), f"q weights must be >= 0, got {w!r}")
        positive("q[0] (the weight on psi)", self.q[0])
        positive("r", self.r)
        self._check_rudder()
        self.design_gains()

    def design_gains(self) -> tuple[np.ndarray, np.ndarray]:
        """(K (1×3), closed-loop eigenvalues of A - BK) as python-control's ``lqr`` gives them."""
        return _heading_lqr_gains(tuple(self.q), self.r, self.design, self.allocation)

    def params(self):
        k_psi, k_v, k_r = map(float, self.design_gains()[0].ravel())
        return self.Params(**self._design_head(), k_psi=k_psi, k_v=k_v, k_r=k_r)
