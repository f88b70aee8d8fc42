"""Desired trajectories y_d(t), ψ_d(t) with exact first and second derivatives.

A channel (0: y in L, 1: ψ in rad) is  offset + Σ_k A_k sin(ω_k t + φ_k) + pp(t),
where pp is a piecewise polynomial (scipy PPoly layout, highest power first),
held constant outside its breakpoints (the spline builder makes that C²).
"""
import numpy as np
from auvtrack.core import jit

N_REF = 6  # y_d, ẏ_d, ÿ_d, ψ_d, ψ̇_d, ψ̈_d


@jit(inline="always")
def _ppoly_eval(t, breaks, coefs, ch, npieces):
    order = coefs.shape[2]
    if t <= breaks[ch, 0]:
        return coefs[ch, 0, order - 1], 0.0, 0.0
    if t >= breaks[ch, npieces]:
        i = npieces - 1
        h = breaks[ch, npieces] - breaks[ch, i]
        val = 0.0
        for j in range(order):
            val = val * h + coefs[ch, i, j]
        return val, 0.0, 0.0
    lo, hi = 0, npieces
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if breaks[ch, mid] <= t:
            lo = mid
        else:
            hi = mid
    h = t - breaks[ch, lo]
    val = 0.0
    d1 = 0.0
    d2 = 0.0
    for j in range(order):  # Horner for the value and two derivatives
        d2 = d2 * h + 2.0 * d1
        d1 = d1 * h + val
        val = val * h + coefs[ch, lo, j]
    return val, d1, d2


@jit(inline="always")
def _sines_eval(t, sines, ch, q, dq, ddq):
    for k in range(sines.shape[1]):
        a = sines[ch, k, 0]
        if a != 0.0:
            w = sines[ch, k, 1]
            arg = w * t + sines[ch, k, 2]
            sa, ca = np.sin(arg), np.cos(arg)
            q += a * sa
            dq += a * w * ca
            ddq -= a * w * w * sa
    return q, dq, ddq


@jit(inline="always")
def reference_at(t, sines, offset, breaks, coefs, npieces, out):
    """Fill ``out`` with [y_d, ẏ_d, ÿ_d, ψ_d, ψ̇_d, ψ̈_d]: offsets, piecewise polynomials
    (channels with ``npieces`` > 0) and sums of sines. The one kernel of every built-in
    reference, so that the RK4 loop compiles once whatever the reference (a sines-only
    twin cost a second ~18 s compile of the loop for 1-2 % of a run-step)."""
    for ch in range(2):
        q, dq, ddq = 0.0, 0.0, 0.0
        if npieces[ch] > 0:
            q, dq, ddq = _ppoly_eval(t, breaks, coefs, ch, npieces[ch])
        q, dq, ddq = _sines_eval(t, sines, ch, q + offset[ch], dq, ddq)
        out[3 * ch] = q
        out[3 * ch + 1] = dq
        out[3 * ch + 2] = ddq
