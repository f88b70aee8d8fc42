"""Bisection for the frequency at which a rising quantity reaches a level (seed §4.4).

The seed found Table 2 "utilizing the method known as Bisection method"; here the
bracket, the tolerance and the final bracket are explicit, and :func:`dyadic_depth`
infers from the printed digits which bracket and how many halvings the seed used.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Literal

from auvtrack.schema import check

Status = Literal["ok", "above_at_lo", "below_at_hi"]


@dataclass(frozen=True)
class Bracket:
    """Final bracket [lo, hi] with f(lo) < level <= f(hi); ``status`` says when no
    crossing was bracketed ("above_at_lo": f(lo) >= level already; "below_at_hi")."""

    lo: float
    hi: float
    f_lo: float
    f_hi: float
    iterations: int
    status: Status = "ok"
    history: tuple[tuple[float, float], ...] = field(default=(), repr=False)

    @property
    def width(self) -> float:
        return self.hi - self.lo

    @property
    def estimate(self) -> float | None:
        """Midpoint of the final bracket (None when nothing was bracketed)."""
        return 0.5 * (self.lo + self.hi) if self.status == "ok" else None


def bisect_level(f: Callable[[float], float], lo: float, hi: float, level: float,
                 tol: float, max_iter: int = 200) -> Bracket:
    """Halve [lo, hi] until hi - lo <= tol, keeping f(lo) < level <= f(hi)."""
    check(tol > 0 and math.isfinite(tol), "tol must be a positive number")
    check(lo < hi, "need lo < hi")
    f_lo, f_hi = f(lo), f(hi)
    history = [(lo, f_lo), (hi, f_hi)]
    if f_lo >= level:
        return Bracket(lo, hi, f_lo, f_hi, 0, "above_at_lo", tuple(history))
    if f_hi < level:
        return Bracket(lo, hi, f_lo, f_hi, 0, "below_at_hi", tuple(history))
    n = 0
    while hi - lo > tol and n < max_iter:
        mid = 0.5 * (lo + hi)
        f_mid = f(mid)
        history.append((mid, f_mid))
        if f_mid >= level:
            hi, f_hi = mid, f_mid
        else:
            lo, f_lo = mid, f_mid
        n += 1
    return Bracket(lo, hi, f_lo, f_hi, n, "ok", tuple(history))


def halvings_for(lo: float, hi: float, tol: float) -> int:
    """Number of halvings bisection needs to bring hi - lo down to tol."""
    return max(0, math.ceil(math.log2((hi - lo) / tol) - 1e-12))


def dyadic_depth(printed: str, lo: float, hi: float, max_n: int = 24) -> tuple[int, int] | None:
    """Smallest n with printed ≈ lo + (hi - lo) k / 2ⁿ to the printed digits, as (n, k).

    A bisection point after n halvings of [lo, hi] has this form; a value that needs a
    large n (or none) was not produced by a short bisection on that bracket.
    """
    x = float(printed)
    digits = len(printed.split(".")[1]) if "." in printed else 0
    half_ulp = 0.5 * 10.0 ** (-digits)
    for n in range(max_n + 1):
        k = round((x - lo) / (hi - lo) * 2 ** n)
        if abs(lo + (hi - lo) * k / 2 ** n - x) <= half_ulp * (1 + 1e-9):
            return n, k
    return None
