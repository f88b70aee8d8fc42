"""The registry of control laws and the seed's three laws.

A law is written through the contract of :mod:`auvtrack.control.contract` (its numbered
template); the built-in laws here and in ``baselines`` and ``heading`` are written exactly
so. A law is named in a scenario file by ``[controller] kind``: a built-in name
(:data:`BUILTIN`), a name registered by an installed package in the ``auvtrack.controllers``
entry-point group (``name = "package.module:Class"``), or ``"package.module:Class"`` itself.
Its other keys are the dataclass's fields, checked like every other table.
"""
from __future__ import annotations

import importlib
import importlib.metadata
import itertools
import sys
import warnings
from dataclasses import dataclass, field
from collections.abc import Mapping
from typing import ClassVar, Literal, NamedTuple

import numpy as np

from auvtrack.schema import ConfigError, check, positive
from auvtrack.core import controllers as core
from auvtrack.control.contract import (Controller, Kernels, Measurement,  # noqa: F401
                                       ReferenceSample, check_class, check_law, kernel)
from auvtrack.model.vehicle import COEFFICIENT_NAMES, Coefficients

ENTRY_POINT_GROUP = "auvtrack.controllers"
BUILTIN = {"computed_torque": "auvtrack.control.laws:ComputedTorque",
           "adaptive": "auvtrack.control.laws:AdaptiveComputedTorque",
           "sliding": "auvtrack.control.laws:SlidingMode",
           "lqr": "auvtrack.control.baselines:LQR",
           "pid": "auvtrack.control.baselines:PID",
           "heading_computed_torque": "auvtrack.control.heading:HeadingComputedTorque",
           "heading_pid": "auvtrack.control.heading:HeadingPID",
           "heading_lqr": "auvtrack.control.heading:HeadingLQR"}


class SPRWarning(UserWarning):
    """The adaptive gains violate the strictly-positive-real condition of §2.2."""


# The design model's numbers in the parameters of the laws that invert it (``invert_model``):
# a11..a22 of Eqs. (21)-(22), g = b⁻¹/u², the forward speed (U).
DESIGN_FIELDS = ("a11", "a12", "a21", "a22", "g11", "g12", "g21", "g22", "u_U")


def params_type(name: str, *fields: str) -> type:
    """A law's ``Params``: a NamedTuple of the float fields ``fields``, of the caller's
    module (where it is found again, e.g. by pickle)."""
    params = NamedTuple(name, [(f, float) for f in fields])
    params.__module__ = sys._getframe(1).f_globals["__name__"]
    return params


def design_params(design: Coefficients) -> dict[str, float]:
    """The :data:`DESIGN_FIELDS` of a design model, by name."""
    return dict(zip(DESIGN_FIELDS, _cached(_design_model, design)))


# A law's design model is the same for every run of a campaign: its numbers are computed
# once per distinct coefficient set (bit for bit: -0.0 is not 0.0 here), not once per run.
DESIGN_CACHE = 256
_DESIGN: dict = {}


def _cached(compute, design: Coefficients) -> tuple[float, ...]:
    key = (compute, type(design), design.rudder_unit,
           np.array([getattr(design, n) for n in COEFFICIENT_NAMES], dtype=float).tobytes())
    out = _DESIGN.get(key)
    if out is None:
        if len(_DESIGN) >= DESIGN_CACHE:
            _DESIGN.clear()
        out = _DESIGN[key] = compute(design)
    return out


def _design_model(d: Coefficients) -> tuple[float, ...]:
    mats = d.model_matrices()
    g = np.linalg.inv(mats["b"]) / d.u ** 2
    return (*mats["a"].ravel(), *g.ravel(), d.u)


def _parameters(d: Coefficients) -> tuple[float, ...]:
    m = d.model_matrices()
    return tuple(core.parameter_functions(*m["a"].ravel(), *m["b"].ravel(), d.u))


# --- the registry ---------------------------------------------------------------------

def registered() -> dict[str, str]:
    """Names of the ``auvtrack.controllers`` entry points of installed packages → targets."""
    try:
        eps = importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)
    except Exception:  # a broken distribution's metadata must not break scenario loading
        return {}
    return {ep.name: ep.value for ep in eps}


def _import_target(target: str, where: str):
    module_name, _, attr = target.partition(":")
    if not module_name or not attr:
        raise ConfigError(f"{where}: {target!r} is not of the form 'package.module:Class'")
    try:
        module = importlib.import_module(module_name)
    except KeyboardInterrupt:
        raise
    except BaseException as e:  # the user's module failing to import (or calling sys.exit
        # there) is a configuration error
        what = (f"it called sys.exit({e.code!r})" if isinstance(e, SystemExit) else
                f"{type(e).__name__}: {str(e).splitlines()[0] if str(e).strip() else ''}")
        raise ConfigError(f"{where}: cannot import {module_name!r} ({what})") from None
    obj = module
    for part in attr.split("."):
        obj = getattr(obj, part, None)
        if obj is None:
            raise ConfigError(f"{where}: module {module_name!r} has no {attr!r}")
    return obj


def controller_class(kind, where: str = "controller.kind") -> type[Controller]:
    """The law class a scenario's ``[controller] kind`` names: a built-in, an entry point of
    the ``auvtrack.controllers`` group, or ``'package.module:Class'``. ConfigError (one
    line) for a non-string, unknown or unimportable kind."""
    target = None
    if isinstance(kind, str):
        entry = registered().get(kind) if kind not in BUILTIN else None
        if entry is not None and ":" not in entry.strip(" :"):
            raise ConfigError(f"{where} = {kind!r}: the installed entry point {kind!r} (group "
                              f"{ENTRY_POINT_GROUP}) names {entry!r}, not 'package.module:Class'"
                              " (a broken package's metadata)")
        target = BUILTIN.get(kind) or entry or (kind if ":" in kind else None)
    if target is None:
        names = [*BUILTIN, *registered()]
        raise ConfigError(f"{where} must be one of {', '.join(names)} or "
                          f"'package.module:Class', got {kind!r}")
    return check_class(_import_target(target, f"{where} = {kind!r}"), f"{where} = {kind!r}")


class _Builtins(Mapping):
    """Built-in name → law class, each resolved through :func:`controller_class` on use."""

    def __getitem__(self, kind):
        if kind not in BUILTIN:
            raise KeyError(kind)
        return controller_class(kind)

    def __iter__(self):
        return iter(BUILTIN)

    def __len__(self):
        return len(BUILTIN)


CONTROLLERS = _Builtins()


def _check_gains(name, pair):
    for v in pair:
        positive(name, v)


ComputedTorqueParams = params_type("ComputedTorqueParams", *DESIGN_FIELDS, "lam_y", "lam_psi")
SlidingModeParams = params_type("SlidingModeParams", *DESIGN_FIELDS, "lam_y", "lam_psi", "k_y",
                                "k_psi", "phi_y", "phi_psi", "sign_switching")
AdaptiveParams = params_type(
    "AdaptiveParams", "lam_y", "lam_psi", "phi_y", "phi_psi",
    *(f"gamma_{i}" for i in range(1, 9)), *(f"lo_{i}" for i in range(1, 9)),
    *(f"hi_{i}" for i in range(1, 9)), "acceleration", "filter_bandwidth", "filter_damping",
    "law")


@dataclass(frozen=True)
class ComputedTorque(Controller):
    """Computed torque, seed §3.2, Eqs. (30)-(31), K_p = λ², K_v = 2λ (Eqs. 5-6)."""

    lam: tuple[float, float] = field(default=(5.0, 5.0), metadata={"key": "lambda"})
    design: Coefficients = field(default_factory=Coefficients)

    kind: ClassVar[str] = "computed_torque"
    Params: ClassVar[type] = ComputedTorqueParams
    kernels: ClassVar[Kernels] = Kernels(core.ct_command)

    def __post_init__(self):
        _check_gains("lambda", self.lam)

    def params(self):
        return self.Params(**design_params(self.design), lam_y=self.lam[0], lam_psi=self.lam[1])


@dataclass(frozen=True)
class SlidingMode(Controller):
    """Sliding ("suction") control, seed §2.3 and §3.4, with boundary layer Φ."""

    lam: tuple[float, float] = field(default=(5.0, 5.0), metadata={"key": "lambda"})
    k: tuple[float, float] = (10.0, 10.0)
    boundary_layer: tuple[float, float] = (0.1, 0.1)
    switching: Literal["sat", "sgn"] = "sat"
    design: Coefficients = field(default_factory=Coefficients)

    kind: ClassVar[str] = "sliding"
    Params: ClassVar[type] = SlidingModeParams
    kernels: ClassVar[Kernels] = Kernels(core.sm_command)

    def __post_init__(self):
        _check_gains("lambda", self.lam)
        _check_gains("k", self.k)
        _check_gains("boundary_layer", self.boundary_layer)

    def params(self):
        return self.Params(**design_params(self.design), lam_y=self.lam[0],
                           lam_psi=self.lam[1], k_y=self.k[0], k_psi=self.k[1],
                           phi_y=self.boundary_layer[0], phi_psi=self.boundary_layer[1],
                           sign_switching=1.0 if self.switching == "sgn" else 0.0)

    def reaching_time_bound(self, s0: tuple[float, float]) -> tuple[float, float]:
        """Time for |s_i| to fall from |s_i(0)| to Φ_i when ṡ_i = -k_i sgn s_i (exact model)."""
        return tuple(max(0.0, (abs(s) - phi) / k)
                     for s, phi, k in zip(s0, self.boundary_layer, self.k))


def parameter_functions(design: Coefficients) -> np.ndarray:
    """p1..p8 of §3.3 for a model (p7 with the seed's typo corrected, see the kernel)."""
    return np.array(_cached(_parameters, design))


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
    Params: ClassVar[type] = AdaptiveParams
    kernels: ClassVar[Kernels] = Kernels(core.ad_command, core.ad_state_rate, core.ad_post_step)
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

    def params(self):
        lo, hi = self.estimate_box()
        acc = core.ACC_FILTERED if self.acceleration == "filtered" else core.ACC_IDEAL
        law = core.LAW_SEED if self.law == "seed" else core.LAW_LYAPUNOV
        return self.Params(*self.lam, *self.phi, *map(float, self.gamma), *map(float, lo),
                           *map(float, hi), acc, self.filter_bandwidth, self.filter_damping,
                           law)

    def initial_state(self, y0: float, ydot0: float, psi0: float, r0: float) -> np.ndarray:
        """p̂(0), and the acceleration filters in the steady state of a signal moving at
        constant rate (lag 2ζ/ω_f), so that their first acceleration estimate is zero."""
        lag = 2.0 * self.filter_damping / self.filter_bandwidth
        return np.concatenate([self.initial_estimates(),
                               [y0 - lag * ydot0, ydot0, psi0 - lag * r0, r0]])

    def initial_states(self, y0, ydot0, psi0, r0) -> np.ndarray:
        """:meth:`initial_state` of n runs at once: the estimates computed once."""
        if type(self).initial_state is not AdaptiveComputedTorque.initial_state:
            return super().initial_states(y0, ydot0, psi0, r0)  # a subclass's own
        y0, ydot0, psi0, r0 = (np.asarray(v, dtype=float) for v in (y0, ydot0, psi0, r0))
        lag = 2.0 * self.filter_damping / self.filter_bandwidth
        out = np.empty((y0.size, len(self.state_names)))
        out[:, :8] = self.initial_estimates()
        out[:, 8], out[:, 9] = y0 - lag * ydot0, ydot0
        out[:, 10], out[:, 11] = psi0 - lag * r0, r0
        check(bool(np.all(np.isfinite(out))),
              f"{type(self).__name__}.initial_state holds a non-finite value")
        return out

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
