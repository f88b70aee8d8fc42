"""Desired trajectories y_d(t) (in L) and ψ_d(t), with exact derivatives.

``SumOfSines`` covers the seed's three references ([2 sin t, cos 2t], [2 sin 0.3t, cos 0.2t],
[2 sin t, sin t]); ``Waypoints`` is a quintic spline through user points, with zero
first and second derivatives at both ends and held constant outside them (C² overall).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from .config import check
from .core import reference as core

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
    """Interface: ``kernel`` and ``pack()`` → (sines, offset, breaks, coefs, npieces)."""

    kernel = None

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

    kernel = staticmethod(core.sines_reference)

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

    kernel = staticmethod(core.spline_reference)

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
