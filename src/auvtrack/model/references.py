"""Desired trajectories y_d(t) (in L) and ψ_d(t), with exact derivatives.

``SumOfSines`` covers the seed's three references ([2 sin t, cos 2t], [2 sin 0.3t, cos 0.2t],
[2 sin t, sin t]); ``Waypoints`` is a quintic spline through user points, with zero
first and second derivatives at both ends and held constant outside them (C² overall).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import ClassVar, Literal

import numpy as np

from auvtrack.schema import check
from auvtrack.core import reference as core

MAX_SINES = 8


@dataclass(frozen=True)
class Sine:
    """amplitude · sin(omega t + phase): amplitude in L for y; for ψ give ``amplitude_deg``
    or ``amplitude_rad`` (exactly one); omega in rad/T; phase in degrees."""

    amplitude: float | None = None
    amplitude_deg: float | None = None
    amplitude_rad: float | None = None
    omega: float = 1.0
    phase_deg: float = 0.0

    def __post_init__(self):
        given = [a for a in (self.amplitude, self.amplitude_deg, self.amplitude_rad)
                 if a is not None]
        check(len(given) == 1, "give exactly one of amplitude, amplitude_deg, amplitude_rad")
        check(math.isfinite(self.omega), "omega must be finite")

    def value(self, heading: bool) -> float:
        """Amplitude in the channel's internal unit (L for y, rad for ψ)."""
        if heading:
            check(self.amplitude is None, "a heading sine needs amplitude_deg or amplitude_rad")
            return self.amplitude_rad if self.amplitude_rad is not None \
                else math.radians(self.amplitude_deg)
        check(self.amplitude is not None, "a sway sine needs amplitude (in L)")
        return self.amplitude


class Reference:
    """Interface: ``kernel`` and ``pack()`` → (sines, offset, breaks, coefs, npieces).
    Every built-in reference packs into the one kernel ``core.reference.reference_at``."""

    kernel = staticmethod(core.reference_at)
    is_path: ClassVar[bool] = False  # an x-y path that guidance follows (control.guidance.Path)

    def pack(self):
        raise NotImplementedError

    @functools.cached_property
    def _packed(self):  # frozen: packed once for repeated evaluation (the twins call it often)
        return self.pack()

    def evaluate(self, t) -> np.ndarray:
        """[y_d, ẏ_d, ÿ_d, ψ_d, ψ̇_d, ψ̈_d] (L, U, U/T, rad, rad/T, rad/T²) at times ``t``."""
        packed = self._packed
        t = np.atleast_1d(np.asarray(t, dtype=float))
        out = np.empty((t.size, core.N_REF))
        for i, ti in enumerate(t):
            self.kernel(ti, *packed, out[i])
        return out


def _empty_spline():
    return np.zeros((2, 2)), np.zeros((2, 1, 6)), np.zeros(2, dtype=np.int64)


@dataclass(frozen=True)
class SumOfSines(Reference):
    y: tuple[Sine, ...] = ()
    psi: tuple[Sine, ...] = ()
    y_offset: float = 0.0
    psi_offset_deg: float = 0.0

    def __post_init__(self):
        check(len(self.y) <= MAX_SINES and len(self.psi) <= MAX_SINES,
              f"at most {MAX_SINES} sines per channel")
        for s in self.y:
            s.value(False)
        for s in self.psi:
            s.value(True)

    @classmethod
    def seed(cls, y_amp: float, y_omega: float, psi_omega: float, psi_kind: str) -> SumOfSines:
        """y_d = y_amp sin(y_omega t), ψ_d = sin or cos (psi_omega t) rad (the seed's forms)."""
        phase = {"sin": 0.0, "cos": 90.0}[psi_kind]
        return cls(y=(Sine(amplitude=y_amp, omega=y_omega),),
                   psi=(Sine(amplitude_rad=1.0, omega=psi_omega, phase_deg=phase),))

    def pack(self):
        k = max(1, len(self.y), len(self.psi))
        sines = np.zeros((2, k, 3))
        for ch, (terms, heading) in enumerate(((self.y, False), (self.psi, True))):
            for i, s in enumerate(terms):
                sines[ch, i] = (s.value(heading), s.omega, math.radians(s.phase_deg))
        offset = np.array([self.y_offset, math.radians(self.psi_offset_deg)])
        return (sines, offset, *_empty_spline())


@dataclass(frozen=True)
class Waypoints(Reference):
    """Quintic spline through (t, y, ψ) points; times in T, y in L, ψ in degrees."""

    t: tuple[float, ...] = (0.0, 10.0)
    y: tuple[float, ...] = (0.0, 0.0)
    psi_deg: tuple[float, ...] = (0.0, 0.0)

    def __post_init__(self):
        n = len(self.t)
        check(n >= 2, "waypoints need at least two times")
        check(len(self.y) == n and len(self.psi_deg) == n,
              "waypoints need as many y and psi_deg values as times")
        check(bool(np.all(np.diff(self.t) > 0)), "waypoint times must increase")

    def pack(self):
        from scipy.interpolate import PPoly, make_interp_spline

        t = np.asarray(self.t, dtype=float)
        bc = ([(1, 0.0), (2, 0.0)], [(1, 0.0), (2, 0.0)])
        channels = (np.asarray(self.y, float), np.radians(np.asarray(self.psi_deg, float)))
        polys = []
        for values in channels:
            if t.size < 3:  # too few points for a quintic: a smooth step of order 5
                mid = np.array([t[0], 0.5 * (t[0] + t[1]), t[1]])
                values = np.array([values[0], 0.5 * (values[0] + values[1]), values[1]])
                spl = make_interp_spline(mid, values, k=5, bc_type=bc)
            else:
                spl = make_interp_spline(t, values, k=5, bc_type=bc)
            polys.append(PPoly.from_spline(spl))
        npieces = np.array([p.x.size - 1 for p in polys], dtype=np.int64)
        m = int(npieces.max())
        breaks = np.zeros((2, m + 1))
        coefs = np.zeros((2, m, 6))
        for ch, p in enumerate(polys):
            breaks[ch, :p.x.size] = p.x
            coefs[ch, :p.x.size - 1, 6 - p.c.shape[0]:] = p.c.T
        sines = np.zeros((2, 1, 3))
        return sines, np.zeros(2), breaks, coefs, npieces


# --- feasible reference shaping (beyond seed §4.4) -------------------------------------

SHAPING_MODES = ("none", "time_scale", "join", "both")


@dataclass(frozen=True)
class Shaping:
    """What to do to a reference the rudders cannot fly (``[reference] shaping``).

    ``time_scale`` plays the reference slower, t → t/s, with the smallest s ≥ 1 whose
    inverse-dynamics rudder demand is within the limit; ``join`` starts the reference at
    the vehicle's initial state and blends it into the desired one over the shortest
    transition whose demand stays within the limit; ``both`` does the first, then the
    second. ``margin`` is the fraction of the rudder limit kept in reserve (0.1: shape to
    90 % of it). Resolved against a scenario by :func:`auvtrack.model.shaping.shape`.
    """

    mode: Literal["none", "time_scale", "join", "both"] = field(
        default="none", metadata={"key": "shaping"})
    margin: float = field(default=0.1, metadata={"key": "shaping_margin"})

    def __post_init__(self):
        check(self.mode in SHAPING_MODES, f"shaping must be one of {', '.join(SHAPING_MODES)}")
        check(0.0 <= self.margin < 1.0, "shaping_margin must be in [0, 1)")

    @property
    def scales_time(self) -> bool:
        return self.mode in ("time_scale", "both")

    @property
    def joins(self) -> bool:
        return self.mode in ("join", "both")


def join_polynomial(e0: float, e1: float, tau: float) -> np.ndarray:
    """Coefficients (highest power first, in t) of the quintic c(t) on [0, τ] with
    c(0) = e0, ċ(0) = e1, c̈(0) = 0 and c, ċ, c̈ = 0 at τ (C² into the desired reference).

    c = e0 H0(t/τ) + e1 τ H1(t/τ), H0 = 1 - 10h³ + 15h⁴ - 6h⁵, H1 = h - 6h³ + 8h⁴ - 3h⁵.
    """
    h_powers = e0 * np.array([1, 0, 0, -10, 15, -6.0]) + e1 * tau * np.array([0, 1, 0, -6, 8, -3.0])
    return (h_powers / tau ** np.arange(6))[::-1]


def _time_scaled(packed, s: float):
    """The packed reference q(t/s): sine frequencies / s, spline times · s, the spline
    coefficient of (t - t_i)^k divided by s^k (exact derivatives of the stretched curve)."""
    sines, offset, breaks, coefs, npieces = (np.array(a, copy=True) for a in packed)
    sines[:, :, 1] /= s
    breaks *= s
    order = coefs.shape[2]
    coefs /= float(s) ** np.arange(order - 1, -1, -1)
    return sines, offset, breaks, coefs, npieces


def _piece_at(breaks, coefs, n, a, extend=False):
    """The polynomial (highest power first) of a packed channel around t = a, re-expanded
    in powers of (t - a); held constant outside [breaks[0], breaks[n]] like the kernel
    (``extend``: the first piece continued before breaks[0])."""
    order = coefs.shape[1]
    if n == 0:
        return np.zeros(order)
    if a < breaks[0] and not extend:
        out = np.zeros(order)
        out[-1] = coefs[0, -1]
        return out
    if a >= breaks[n]:
        out = np.zeros(order)
        out[-1] = np.polyval(coefs[n - 1], breaks[n] - breaks[n - 1])
        return out
    i = min(max(int(np.searchsorted(breaks[:n + 1], a, side="right")) - 1, 0), n - 1)
    p = np.poly1d(coefs[i])
    d = a - breaks[i]  # Taylor shift: the coefficient of (t - a)^k is p⁽ᵏ⁾(d) / k!
    taylor = [p.deriv(k)(d) / math.factorial(k) if k else p(d) for k in range(order)]
    return np.array(taylor[::-1], dtype=float)


def _add_pieces(breaks, coefs, n, extra_breaks, extra_coefs):
    """Sum of a packed channel (``n`` pieces) and another piecewise polynomial."""
    m = extra_breaks.size - 1
    grid = np.unique(np.concatenate([breaks[:n + 1] if n else [], extra_breaks]))
    order = coefs.shape[1]
    out = np.zeros((grid.size - 1, order))
    for j, a in enumerate(grid[:-1]):
        out[j] = _piece_at(breaks, coefs, n, a) + _piece_at(extra_breaks, extra_coefs, m, a)
    return grid, out


@dataclass(frozen=True)
class ShapedReference(Reference):
    """A reference played ``time_scale`` times slower and, if ``join_T`` > 0, offset by the
    join polynomials (:func:`join_polynomial`) of y (L, U) and ψ (rad, rad/T) over
    [0, join_T]: still offset + sines + piecewise polynomial, so every derivative is exact."""

    base: Reference = field(default_factory=lambda: SumOfSines.seed(2.0, 1.0, 2.0, "cos"))
    time_scale: float = 1.0
    join_T: float = 0.0
    join_y: tuple[float, float] = (0.0, 0.0)
    join_psi: tuple[float, float] = (0.0, 0.0)
    shaping: Shaping = field(default_factory=Shaping)

    def __post_init__(self):
        check(self.time_scale >= 1.0 and math.isfinite(self.time_scale),
              "time_scale must be a finite number >= 1")
        check(self.join_T >= 0.0 and math.isfinite(self.join_T), "join_T must be >= 0")

    def pack(self):
        packed = self.base.pack()
        if self.time_scale != 1.0:
            packed = _time_scaled(packed, self.time_scale)
        if self.join_T == 0.0:
            return packed
        sines, offset, breaks, coefs, npieces = packed
        channels = []
        for ch, (e0, e1) in enumerate((self.join_y, self.join_psi)):
            # One piece from t = -1 (the kernel gives no derivative at a first break, and
            # the laws need ẏ_d, ψ̇_d at t = 0): the quintic re-expanded about -1.
            extra = np.zeros((1, coefs.shape[2]))
            extra[0, -6:] = join_polynomial(e0, e1, self.join_T)
            extra = _piece_at(np.array([0.0, self.join_T]), extra, 1, -1.0, extend=True)
            channels.append(_add_pieces(breaks[ch], coefs[ch], int(npieces[ch]),
                                        np.array([-1.0, self.join_T]), extra[None, :]))
        m = max(g.size - 1 for g, _ in channels)
        new_breaks = np.zeros((2, m + 1))
        new_coefs = np.zeros((2, m, coefs.shape[2]))
        for ch, (g, c) in enumerate(channels):
            new_breaks[ch, :g.size] = g
            new_coefs[ch, :c.shape[0]] = c
        return sines, offset, new_breaks, new_coefs, np.array([g.size - 1 for g, _ in channels],
                                                            dtype=np.int64)
