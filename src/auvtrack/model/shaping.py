"""Rudder demand of any reference by inverse dynamics, and feasible reference shaping.

Seed §4.4 derives, for one family of sines, the frequency above which staying on the
trajectory needs more than the 30° rudders. Here the same condition for any reference:
on the trajectory y = y_d, ψ = ψ_d, Eq. (23) gives r = ψ̇_d, ṙ = ψ̈_d, Eq. (25) the sway speed
v = (ẏ_d - u sin ψ_d)/cos ψ_d and its rate v̇ = (ÿ_d - u r cos ψ_d + v r sin ψ_d)/cos ψ_d, and
Eqs. (21)-(22) (drag neglected, §3.1) solved for the rudders give
    b u² [δs, δb]ᵀ = [v̇ - a11 u v - a12 u r,  ṙ - a21 u v - a22 u r]ᵀ.
The demand is a property of the trajectory and the vehicle alone. It is not monotone in the
speed of the reference: slow sines still need the rudders that hold the crab angle of a
large heading. Uniform slowing of the *vehicle* along the same path changes nothing: with
the path kept, ẏ, v, r scale with u and ÿ, v̇, ṙ with u², like the rudder force b u² δ.

Reference evaluation here is vectorised numpy on the packed arrays (no compiled kernel).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from auvtrack.schema import ConfigError
from auvtrack.model.references import Reference, ShapedReference, Shaping
from auvtrack.model.vehicle import Coefficients

SAMPLES_PER_PERIOD = 256   # of the fastest sine (and per spline piece: 64)
MIN_SAMPLES = 2000
MAX_SAMPLES = 400_000
MAX_TIME_SCALE = 1000.0    # the slowest stretch searched
TIME_SCALE_RATIO = 1.02    # grid of stretches s_k = 1.02^k before bisection
JOIN_T_RANGE = (0.2, 200.0)
JOIN_T_GRID = 80
BISECTION_RTOL = 1e-11
COS_MIN = 1e-3             # |cos ψ_d| below this: the demand is infinite (Eq. 25 singular)
# a search (the stretch or the transition) samples the demand at most this often in all
# (a few seconds); beyond, it stops with one line
SEARCH_SAMPLES = 20_000_000
PRESCREEN_STRIDE = 16      # a stretch search first reads every 16th sample of a demand


def evaluate_packed(packed, t) -> np.ndarray:
    """(6, n) [y, ẏ, ÿ, ψ, ψ̇, ψ̈] of a packed reference at times ``t`` (numpy)."""
    sines, offset, breaks, coefs, npieces = packed
    t = np.atleast_1d(np.asarray(t, dtype=float))
    out = np.zeros((6, t.size))
    order = coefs.shape[2]
    for ch in range(2):
        q, dq, ddq = out[3 * ch], out[3 * ch + 1], out[3 * ch + 2]
        q += offset[ch]
        for a, w, ph in sines[ch]:
            if a != 0.0:
                arg = w * t + ph
                s, c = np.sin(arg), np.cos(arg)
                q += a * s
                dq += a * w * c
                ddq -= a * w * w * s
        n = int(npieces[ch])
        if n:
            b = breaks[ch, :n + 1]
            i = np.clip(np.searchsorted(b, t, side="right") - 1, 0, n - 1)
            h = np.clip(t, b[0], b[n]) - b[i]
            val, d1, d2 = np.zeros_like(t), np.zeros_like(t), np.zeros_like(t)
            for j in range(order):
                d2 = d2 * h + 2.0 * d1
                d1 = d1 * h + val
                val = val * h + coefs[ch, i, j]
            outside = (t <= b[0]) | (t >= b[n])  # as the kernel: no slope at the ends
            q += val
            dq += np.where(outside, 0.0, d1)
            ddq += np.where(outside, 0.0, d2)
    return out


def inverse_rudders_deg(q: np.ndarray, c: Coefficients) -> tuple[np.ndarray, np.ndarray]:
    """(δs, δb) in deg that keep the vehicle on the trajectory ``q`` (rows as
    :func:`evaluate_packed`); ±inf where |cos ψ_d| < COS_MIN."""
    if c.single_rudder:
        raise ConfigError("the trajectory-only rudder demand solves Eqs. (21)-(22) for two "
                          "rudders; this vehicle has a single (stern) rudder, which cannot "
                          "hold sway and yaw on an arbitrary trajectory")
    _, yd, ydd, psi, r, rdot = q
    mats = c.model_matrices()
    a, b, u = mats["a"], mats["b"], c.u
    cp, sp = np.cos(psi), np.sin(psi)
    singular = np.abs(cp) < COS_MIN
    cp = np.where(singular, 1.0, cp)
    v = (yd - u * sp) / cp
    vdot = (ydd - u * r * cp + v * r * sp) / cp
    rhs = np.vstack([vdot - a[0, 0] * u * v - a[0, 1] * u * r,
                     rdot - a[1, 0] * u * v - a[1, 1] * u * r])
    delta = np.linalg.solve(b * u * u, rhs)
    delta[:, singular] = np.inf
    return delta[0], delta[1]


def sample_step(packed, t_end: float) -> float:
    """A sampling step resolving the fastest sine and the shortest spline piece."""
    sines, _, breaks, _, npieces = packed
    h = t_end / MIN_SAMPLES
    w = np.abs(sines[:, :, 1][sines[:, :, 0] != 0.0])
    if w.size and w.max() > 0:
        h = min(h, 2 * math.pi / (w.max() * SAMPLES_PER_PERIOD))
    for ch in range(2):
        n = int(npieces[ch])
        if n:
            h = min(h, float(np.diff(breaks[ch, :n + 1]).min()) / 64)
    return max(h, t_end / MAX_SAMPLES)


@dataclass(frozen=True)
class Demand:
    """Largest |δ| per rudder on the trajectory over [0, t_end] and when (deg, T)."""

    stern_max_deg: float
    stern_t_T: float
    bow_max_deg: float
    bow_t_T: float

    @property
    def max_deg(self) -> float:
        return max(self.stern_max_deg, self.bow_max_deg)


def _peak(packed, c, which: int, t: np.ndarray, mag: np.ndarray) -> tuple[float, float]:
    """Refine the sampled maximum of |δ| by a bounded scalar search around it."""
    from scipy.optimize import minimize_scalar

    k = int(np.argmax(mag))
    best = (float(mag[k]), float(t[k]))
    if not math.isfinite(best[0]) or t.size < 3:
        return best
    lo, hi = t[max(k - 1, 0)], t[min(k + 1, t.size - 1)]

    def neg(x):
        return -abs(inverse_rudders_deg(evaluate_packed(packed, x), c)[which][0])

    res = minimize_scalar(neg, bounds=(lo, hi), method="bounded",
                          options={"xatol": 1e-10 * max(1.0, hi)})
    if -res.fun > best[0]:
        best = (float(-res.fun), float(res.x))
    return best


def demand_packed(packed, c: Coefficients, t_end: float) -> Demand:
    h = sample_step(packed, t_end)
    t = np.linspace(0.0, t_end, int(math.ceil(t_end / h)) + 1)
    ds, db = inverse_rudders_deg(evaluate_packed(packed, t), c)
    (sm, st), (bm, bt) = (_peak(packed, c, i, t, np.abs(x)) for i, x in enumerate((ds, db)))
    return Demand(sm, st, bm, bt)


def demand(ref: Reference, c: Coefficients, t_end: float) -> Demand:
    """Trajectory-only rudder demand of ``ref`` over [0, t_end]."""
    return demand_packed(ref.pack(), c, t_end)


def demand_series(ref: Reference, c: Coefficients, t: np.ndarray):
    """(δs, δb) in deg along ``ref`` at times ``t``."""
    return inverse_rudders_deg(evaluate_packed(ref.pack(), t), c)


class _Search:
    """The samples of the rudder demand a search draws: past SEARCH_SAMPLES it stops with
    one line (``base``: the reference searched on, named in it)."""

    def __init__(self, what: str, base, t_end: float):
        self.what, self.base, self.t_end = what, base, t_end
        self.samples = self.evaluations = 0

    def _spend(self, n: int) -> None:
        if self.samples + n > SEARCH_SAMPLES:
            sines = self.base.pack()[0]
            w = np.abs(sines[:, :, 1][sines[:, :, 0] != 0.0])
            fast = (f"; its fastest sine ({w.max():.4g} rad/T) makes "
                    f"{w.max() * self.t_end / (2 * math.pi):.4g} periods over {self.t_end:.4g} T"
                    if w.size and w.max() > 0 else "")
            raise ConfigError(f"searching {self.what} stopped at {SEARCH_SAMPLES:.3g} samples "
                              f"of the rudder demand, after {self.evaluations} evaluations{fast}: "
                              "shorten settings.t_final or slow the reference")
        self.samples += n

    def demand(self, packed, c: Coefficients, t_end: float) -> float:
        """:func:`demand_packed`'s largest |δ|, counted."""
        self._spend(int(math.ceil(t_end / sample_step(packed, t_end))) + 1)
        self.evaluations += 1
        return demand_packed(packed, c, t_end).max_deg

    def within(self, packed, c: Coefficients, t_end: float, limit_deg: float) -> bool:
        """``self.demand(...) <= limit_deg``, settled at a fraction of the cost when every
        PRESCREEN_STRIDE-th of its samples already exceeds the limit somewhere (the demand
        is at least its largest sample)."""
        n = int(math.ceil(t_end / sample_step(packed, t_end)))
        coarse = np.linspace(0.0, t_end, n + 1)[::PRESCREEN_STRIDE]  # a subset of its samples
        self._spend(coarse.size)
        ds, db = inverse_rudders_deg(evaluate_packed(packed, coarse), c)
        if max(np.abs(ds).max(), np.abs(db).max()) > limit_deg:
            self.evaluations += 1
            return False
        return self.demand(packed, c, t_end) <= limit_deg


def _bisect(feasible, lo: float, hi: float) -> float:
    """Boundary between an infeasible ``lo`` and a feasible ``hi`` (returns a feasible x)."""
    while hi - lo > BISECTION_RTOL * hi:
        mid = 0.5 * (lo + hi)
        if feasible(mid):
            hi = mid
        else:
            lo = mid
    return hi


def scaled_demand(ref: Reference, c: Coefficients, t_end: float, s: float) -> float:
    """Demand of the reference played s times slower, over the same content (s · t_end)."""
    return demand(ShapedReference(base=ref, time_scale=s), c, s * t_end).max_deg


def time_scale(ref: Reference, c: Coefficients, limit_deg: float, t_end: float) -> float | None:
    """Smallest s ≥ 1 such that the reference stretched in time (t → t/s) needs at most
    ``limit_deg`` on both rudders over the same content; None if no s ≤ MAX_TIME_SCALE
    does (searched on a geometric grid of ratio TIME_SCALE_RATIO, then bisected)."""

    search = _Search(f"a time stretch (up to {MAX_TIME_SCALE:g}x)", ref, t_end)

    def ok(s):  # scaled_demand(ref, c, t_end, s) <= limit_deg, counted
        packed = ShapedReference(base=ref, time_scale=s).pack()
        return search.within(packed, c, s * t_end, limit_deg)

    if ok(1.0):
        return 1.0
    prev = 1.0
    n = int(math.ceil(math.log(MAX_TIME_SCALE) / math.log(TIME_SCALE_RATIO)))
    for s in np.geomspace(TIME_SCALE_RATIO, MAX_TIME_SCALE, n):
        if ok(s):
            return _bisect(ok, prev, float(s))
        prev = float(s)
    return None


def initial_rates(initial, c: Coefficients) -> tuple[float, float, float, float]:
    """(y, ẏ, ψ, ψ̇) of the vehicle's initial state (L, U, rad, rad/T), Eqs. (23), (25)."""
    x0 = initial.as_array()
    y, psi, v, r = x0[1], x0[2], x0[3], x0[4]
    return y, c.u * math.sin(psi) + v * math.cos(psi), psi, r


def joined(ref: Reference, initial, c: Coefficients, tau: float, **kw) -> ShapedReference:
    """``ref`` (possibly stretched by ``kw['time_scale']``) started at ``initial`` and
    blended into the desired reference over [0, tau]."""
    base = ShapedReference(base=ref, **kw)
    q0 = evaluate_packed(base.pack(), 0.0)[:, 0]
    y0, ydot0, psi0, r0 = initial_rates(initial, c)
    return dataclasses.replace(base, join_T=tau, join_y=(y0 - q0[0], ydot0 - q0[1]),
                               join_psi=(psi0 - q0[3], r0 - q0[4]))


@dataclass(frozen=True)
class JoinResult:
    tau_T: float
    max_deg: float
    feasible: bool


def join_length(ref: Reference, initial, c: Coefficients, limit_deg: float, t_end: float,
                time_scale: float = 1.0) -> JoinResult:
    """Shortest transition τ (T) whose joined reference needs at most ``limit_deg`` over
    [0, t_end]: a geometric grid over JOIN_T_RANGE, then bisection on the first feasible
    interval; if none is feasible, the τ of the least demand (``feasible`` False)."""

    search = _Search(f"a transition ({JOIN_T_RANGE[0]:g}-{JOIN_T_RANGE[1]:g} T)", ref, t_end)

    def need(tau):
        r = joined(ref, initial, c, tau, time_scale=time_scale)
        return search.demand(r.pack(), c, max(t_end, tau))

    grid = np.geomspace(*JOIN_T_RANGE, JOIN_T_GRID)
    best = (math.inf, grid[-1])
    prev = None
    for tau in grid:
        d = need(float(tau))
        if d <= limit_deg:
            tau = float(tau) if prev is None else _bisect(lambda x: need(x) <= limit_deg,
                                                          prev, float(tau))
            return JoinResult(tau, need(tau), True)
        best = min(best, (d, float(tau)))
        prev = float(tau)
    return JoinResult(best[1], best[0], False)


@dataclass(frozen=True)
class ShapingOutcome:
    """What shaping did to a scenario's reference (limits in deg, times in T)."""

    mode: str
    limit_deg: float
    target_deg: float
    time_scale: float | None       # None: no stretch reaches the target
    join_T: float | None
    join_max_deg: float | None
    feasible: bool
    reason: str


def shaping_limit_deg(scenario) -> float:
    """The rudder limit shaping works to: the scenario's, or §4.4's 30° if unlimited."""
    lim = scenario.rudders.limit_deg
    return lim if math.isfinite(lim) else 30.0


def shape(scenario, shaping: Shaping):
    """(scenario with its reference shaped, ShapingOutcome). The demand is that of the
    truth vehicle's nominal coefficients, over the run [0, t_final]."""
    base = scenario.reference.base if isinstance(scenario.reference, ShapedReference) \
        else scenario.reference
    try:
        ref, outcome = _shape(shaping, base, scenario.vehicle.coefficients,
                              shaping_limit_deg(scenario), scenario.settings.t_final,
                              scenario.initial)
    except ConfigError as e:  # a search too large to run: say where
        raise ConfigError(f"{scenario.name}: reference.shaping = \"{shaping.mode}\": {e}") \
            from None
    return dataclasses.replace(scenario, reference=ref), outcome


def _shape(shaping: Shaping, base, c: Coefficients, limit: float, t_end: float, initial):
    target = limit * (1.0 - shaping.margin)
    s, found, reasons, feasible = 1.0, 1.0, [], True
    if shaping.scales_time:
        found = time_scale(base, c, target, t_end)
        if found is None:
            feasible = False
            reasons.append(f"no stretch up to {MAX_TIME_SCALE:g}x brings the trajectory "
                           f"within {target:.4g} deg")
        s = found if found is not None else 1.0
    tau = jmax = None
    if shaping.joins:
        j = join_length(base, initial, c, target, t_end, s)
        tau, jmax = j.tau_T, j.max_deg
        if not j.feasible:
            feasible = False
            reasons.append(f"no transition of {JOIN_T_RANGE[0]:g}-{JOIN_T_RANGE[1]:g} T keeps "
                           f"the demand within {target:.4g} deg (least: {j.max_deg:.4g} deg "
                           f"at {j.tau_T:.4g} T)")
        ref = joined(base, initial, c, tau, time_scale=s, shaping=shaping)
    else:
        ref = ShapedReference(base=base, time_scale=s, shaping=shaping)
    if not shaping.scales_time and not shaping.joins:
        ref = base
    outcome = ShapingOutcome(shaping.mode, limit, target, found, tau, jmax, feasible,
                             "; ".join(reasons) or "within the limit")
    return ref, outcome
