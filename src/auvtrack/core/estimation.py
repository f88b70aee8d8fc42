"""Navigation filter kernels: sensors sampled at the control instants and an extended
Kalman filter on [x, y, ψ, v, r] (+ current c_x, c_y, + gyro bias, + a cloned position).

Process model: the design vehicle, Eqs. (21)-(25) (``core.vehicle.plant_rhs``), with the
held rudder command; the current and the gyro bias are random walks, a cloned position
is constant. Over a control period h the mean is one classical RK4 step of the model and
the covariance P ← F P Fᵀ + Q with F = I + A h + (A h)²/2 (A = ∂f/∂x at the prior mean)
and Q = diag(q²) h (white accelerations on v̇, ṙ; random walks) plus, by default, the
step's own discretisation error (:func:`predict`). Updates are sequential
(one sensor at a time, in the order of the scenario's sensors), in Joseph form
P ← (I - KH) P (I - KH)ᵀ + K R Kᵀ, each gated by its normalized innovation squared
NIS = νᵀ S⁻¹ ν (rejected above the sensor's chi-square bound). A fix with latency
(``SP_LATENCY`` control periods) is fused by state augmentation ("stochastic cloning"):
at its time of validity the position (x, y) is copied into the clone states with its
covariance, and when the fix arrives it updates the clone, which carries its correlation
with the current state (exact for the linearized filter; no re-propagation).

Random draws: ``core.rng``, keyed by (seed, run, control sample k, pair): each sensor j
owns the pairs SENSOR_PAIR0 + PAIRS_PER_SENSOR·j + (0: noise, 1: uniforms for dropouts
and outliers, 2: gyro bias), the initial estimate's error the pairs from INIT_PAIR0 at k = 0.
"""
import numpy as np
from typing import NamedTuple

from auvtrack.core import jit
from auvtrack.core.currents import CS_DIR, CS_SPEED, N_CURRENT_STATE, current_active, current_at
from auvtrack.core.reference import reference_at
from auvtrack.core.rng import _unit_pair, gaussian_pair
from auvtrack.core.vehicle import (N_PM, PM_A11, PM_A12, PM_A21, PM_A22, PM_MI11, PM_MI12,
                                   PM_MI21, PM_MI22, PSI, R, V, plant_rhs)

# Sensor kinds and the sensor parameter row (SP_*).
S_COMPASS, S_GYRO, S_DVL, S_FIX = range(4)
(SP_KIND, SP_EVERY, SP_PAIR, SP_GATE, SP_STD, SP_BIAS, SP_BIAS_STD, SP_WALK, SP_R, SP_GROUND,
 SP_DROP_P, SP_LATENCY, SP_OUT_P, SP_OUT_SIZE, SP_IGNORED) = range(15)
N_SP = 15
INIT_PAIR0 = 36          # pairs 36-39: the initial estimate's error (8 states)
SENSOR_PAIR0 = 40        # sensor j: pairs 40 + 3j, 41 + 3j, 42 + 3j
PAIRS_PER_SENSOR = 3

# Sensor run state (SS_*): the gyro's true bias, a fix waiting for its arrival.
SS_BIAS, SS_PEND_X, SS_PEND_Y, SS_PEND_K = range(4)
N_SS = 4

# Filter layout (int array, L_*): state size, estimated states, first current state, bias,
# first clone state (-1: absent).
L_N, L_NEST, L_CUR, L_BIAS, L_CLONE = range(5)
N_LAY = 5
N_MAX = 10

# Filter parameters (FP_*): the design plant matrices, its speed, process noise densities,
# the rudder limit, whether the law measures v over ground.
FP_U = N_PM
FP_QV, FP_QR, FP_QC, FP_QB, FP_LIMIT, FP_GROUND_LAW, FP_DISC = range(N_PM + 1, N_PM + 8)
N_FP = N_PM + 8

# Truth / estimate vector of the records: x, y, ψ, v, r, c_x, c_y, gyro bias.
N_TRUTH = 8
T_CX, T_CY, T_BIAS = 5, 6, 7
# A record row per control sample: t, estimate (8), std (8), truth (8), NEES.
REC_T, REC_EST, REC_STD, REC_TRUE, REC_NEES = 0, 1, 9, 17, 25
N_REC = 26
# An update log row: t, sensor, NIS, dof, accepted.
N_LOG = 5
# Counters: log rows, records, DVL dropouts, fix outliers drawn, rejected updates.
K_LOG, K_REC, K_DROP, K_OUTLIER, K_REJECT = range(5)
N_K = 5


class Filter(NamedTuple):
    """A run's navigation filter and sensors: configuration, state, records."""

    x: np.ndarray          # (N_MAX,) estimate
    P: np.ndarray          # (N_MAX, N_MAX) covariance
    lay: np.ndarray        # int64 (N_LAY,) layout
    fp: np.ndarray         # (N_FP,) process model
    drag_xi: np.ndarray    # design cross-flow drag quadrature
    drag_w: np.ndarray
    sens: np.ndarray       # (n_sensors, N_SP)
    windows: np.ndarray    # (k, 3) dropout windows: sensor row, t_start, t_end (T)
    sst: np.ndarray        # (n_sensors, N_SS) sensor run state
    cmd: np.ndarray        # (2,) the held command (deg), the model's input
    rec: np.ndarray        # (n_samples, N_REC)
    log: np.ndarray        # (capacity, N_LOG)
    counters: np.ndarray   # int64 (N_K,)
    wk: np.ndarray         # (4, N_MAX, N_MAX) work matrices
    wv: np.ndarray         # (8, N_MAX) work vectors
    truth: np.ndarray      # (N_TRUTH,) truth at the sample
    law_z: np.ndarray      # the flown law's state
    law_dz: np.ndarray
    law_rec: np.ndarray    # (n_samples, n_z) its state at each sample
    meas: np.ndarray       # (8,) the measurement the law sees (core.controllers layout)
    ref: np.ndarray        # (6,) the reference at the sample


@jit(inline="always")
def wrap(a):
    """a in [-π, π)."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi


@jit(inline="always")
def model_rhs(f, s, stern, bow, ds):
    """The filter's process model at state ``s``: Eqs. (21)-(25) of the design vehicle
    (current from the state when estimated), zero rates for the other states; (ÿ, ψ̈)."""
    n = f.lay[L_N]
    ic = f.lay[L_CUR]
    cx = s[ic] if ic >= 0 else 0.0
    cy = s[ic + 1] if ic >= 0 else 0.0
    for j in range(5, n):
        ds[j] = 0.0
    return plant_rhs(f.fp[:N_PM], f.fp[FP_U], 0.0, s, np.cos(s[PSI]), np.sin(s[PSI]), stern,
                     bow, 0.0, 0.0, f.drag_xi, f.drag_w, cx, cy, ds)


@jit(inline="always")
def model_jacobian(f, s, A):
    """A = ∂f/∂x of :func:`model_rhs` at ``s`` (n × n, zeros elsewhere); the cross-flow
    drag's d(w|w|)/dw = 2|w|."""
    n = f.lay[L_N]
    for i in range(n):
        for j in range(n):
            A[i, j] = 0.0
    pm = f.fp
    u = f.fp[FP_U]
    c, sn = np.cos(s[PSI]), np.sin(s[PSI])
    v, r = s[V], s[R]
    A[0, 2] = -u * sn - v * c
    A[0, 3] = -sn
    A[1, 2] = u * c - v * sn
    A[1, 3] = c
    A[2, 4] = 1.0
    d1v = d1r = d2v = d2r = 0.0
    for q in range(f.drag_xi.shape[0]):
        xq = f.drag_xi[q]
        g = 2.0 * f.drag_w[q] * abs(v + xq * r)
        d1v += g
        d1r += g * xq
        d2v += g * xq
        d2r += g * xq * xq
    A[3, 3] = pm[PM_A11] * u - (pm[PM_MI11] * d1v + pm[PM_MI12] * d2v)
    A[3, 4] = pm[PM_A12] * u - (pm[PM_MI11] * d1r + pm[PM_MI12] * d2r)
    A[4, 3] = pm[PM_A21] * u - (pm[PM_MI21] * d1v + pm[PM_MI22] * d2v)
    A[4, 4] = pm[PM_A22] * u - (pm[PM_MI21] * d1r + pm[PM_MI22] * d2r)
    ic = f.lay[L_CUR]
    if ic >= 0:
        A[0, ic] = 1.0
        A[1, ic + 1] = 1.0


@jit(inline="always")
def _matmul(a, b, out, n):
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for k in range(n):
                acc += a[i, k] * b[k, j]
            out[i, j] = acc


@jit  # not inlined: predict calls it three times, one copy compiles
def _rk4(f, x, h, out):
    """``out`` ← one classical RK4 step of the model over ``h`` from ``x`` (``out`` may be
    ``x``) with the held command; work vectors 0-4."""
    n = f.lay[L_N]
    stern, bow = f.cmd[0], f.cmd[1]
    k1, k2, k3, k4, xs = f.wv[0], f.wv[1], f.wv[2], f.wv[3], f.wv[4]
    model_rhs(f, x, stern, bow, k1)
    for j in range(n):
        xs[j] = x[j] + 0.5 * h * k1[j]
    model_rhs(f, xs, stern, bow, k2)
    for j in range(n):
        xs[j] = x[j] + 0.5 * h * k2[j]
    model_rhs(f, xs, stern, bow, k3)
    for j in range(n):
        xs[j] = x[j] + h * k3[j]
    model_rhs(f, xs, stern, bow, k4)
    for j in range(n):
        out[j] = x[j] + h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])


@jit
def predict(f, h):
    """Propagate the estimate over ``h`` (T) with the held command ``f.cmd``: RK4 for the
    mean, P ← F P Fᵀ + Q (module docstring). With ``FP_DISC`` the local error of that RK4
    step, by step doubling (Richardson: ε = 16/15 |x_h - x_h/2,h/2|, each of x, y, ψ, v,
    r), enters Q as the variance ε² of that step: the truth is integrated with steps dt ≪ h,
    so what the model's one step misses is its discretisation error. The error is
    systematic (of one sign step after step), so on the damped states v, r, whose errors
    it accumulates over their memory, its variance is scaled by ``FP_DISC`` =
    (1 + φ)/(1 - φ), φ = e^(λh), λ the slowest eigenvalue of the sway-yaw dynamics: the
    steady variance of a constant error, a bound (conservative) for a varying one."""
    n = f.lay[L_N]
    x, P, wk, wv = f.x, f.P, f.wk, f.wv
    A, F, T = wk[0], wk[1], wk[2]
    model_jacobian(f, x, A)  # at the prior mean
    disc = f.fp[FP_DISC] != 0.0
    if disc:  # two half steps from the prior mean (work vector 6: free in a predict)
        half = wv[6]
        _rk4(f, x, 0.5 * h, half)
        _rk4(f, half, 0.5 * h, half)
    _rk4(f, x, h, x)
    for i in range(n):  # A ← A h
        for j in range(n):
            A[i, j] *= h
    _matmul(A, A, T, n)
    for i in range(n):
        for j in range(n):
            F[i, j] = A[i, j] + 0.5 * T[i, j] + (1.0 if i == j else 0.0)
    _matmul(F, P, T, n)
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for k in range(n):
                acc += T[i, k] * F[j, k]
            P[i, j] = acc
    P[V, V] += f.fp[FP_QV] ** 2 * h
    P[R, R] += f.fp[FP_QR] ** 2 * h
    ic, ib = f.lay[L_CUR], f.lay[L_BIAS]
    if ic >= 0:
        P[ic, ic] += f.fp[FP_QC] ** 2 * h
        P[ic + 1, ic + 1] += f.fp[FP_QC] ** 2 * h
    if ib >= 0:
        P[ib, ib] += f.fp[FP_QB] ** 2 * h
    if disc:
        half = wv[6]
        for j in range(5):
            eps = 16.0 / 15.0 * (x[j] - half[j])
            P[j, j] += eps * eps * (f.fp[FP_DISC] if j >= V else 1.0)


ROWS = np.arange(3)  # update's row counts and flags read from arrays, not literals:
ANGLE = np.array([False, True])  # one compile of update for every call site


@jit
def update(f, m, z, hx, H, Rm, gate, angle):
    """One measurement of ``m`` (1 or 2) rows: innovation ν = z - h(x) (wrapped to [-π, π)
    if ``angle``), S = H P Hᵀ + R, NIS = νᵀ S⁻¹ ν; applied (Joseph form) if NIS <= gate.
    ``H`` is (m, N_MAX), ``Rm`` (m, m). Returns (NIS, accepted)."""
    n = f.lay[L_N]
    x, P = f.x, f.P
    PHT = f.wk[3]  # columns 0..m-1
    for i in range(n):
        for a in range(m):
            acc = 0.0
            for k in range(n):
                acc += P[i, k] * H[a, k]
            PHT[i, a] = acc
    s00 = Rm[0, 0]
    for k in range(n):
        s00 += H[0, k] * PHT[k, 0]
    nu0 = z[0] - hx[0]
    if angle:
        nu0 = wrap(nu0)
    if m == 1:
        i00, i01, i10, i11, nu1 = 1.0 / s00, 0.0, 0.0, 0.0, 0.0
        nis = nu0 * nu0 * i00
    else:
        s01, s10, s11 = Rm[0, 1], Rm[1, 0], Rm[1, 1]
        for k in range(n):
            s01 += H[0, k] * PHT[k, 1]
            s10 += H[1, k] * PHT[k, 0]
            s11 += H[1, k] * PHT[k, 1]
        det = s00 * s11 - s01 * s10
        i00, i01, i10, i11 = s11 / det, -s01 / det, -s10 / det, s00 / det
        nu1 = z[1] - hx[1]
        nis = nu0 * (i00 * nu0 + i01 * nu1) + nu1 * (i10 * nu0 + i11 * nu1)
    if not (nis <= gate):
        return nis, False
    K = f.wv[5:7]  # K[a, i] = gain of row a for state i
    for i in range(n):
        if m == 1:
            K[0, i] = PHT[i, 0] * i00
        else:
            K[0, i] = PHT[i, 0] * i00 + PHT[i, 1] * i10
            K[1, i] = PHT[i, 0] * i01 + PHT[i, 1] * i11
    for i in range(n):
        x[i] += K[0, i] * nu0 + (K[1, i] * nu1 if m == 2 else 0.0)
    IKH, T = f.wk[0], f.wk[1]
    for i in range(n):
        for j in range(n):
            acc = 1.0 if i == j else 0.0
            for a in range(m):
                acc -= K[a, i] * H[a, j]
            IKH[i, j] = acc
    _matmul(IKH, P, T, n)
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for k in range(n):
                acc += T[i, k] * IKH[j, k]
            for a in range(m):
                for b in range(m):
                    acc += K[a, i] * Rm[a, b] * K[b, j]
            P[i, j] = acc
    return nis, True


@jit(inline="always")
def _log(f, t, j, nis, dof, accepted):
    k = f.counters[K_LOG]
    if k < f.log.shape[0]:
        f.log[k, 0] = t
        f.log[k, 1] = j
        f.log[k, 2] = nis
        f.log[k, 3] = dof
        f.log[k, 4] = 1.0 if accepted else 0.0
        f.counters[K_LOG] = k + 1
    if not accepted:
        f.counters[K_REJECT] += 1


@jit(inline="always")
def _in_window(f, j, t):
    for k in range(f.windows.shape[0]):
        if f.windows[k, 0] == j and f.windows[k, 1] <= t < f.windows[k, 2]:
            return True
    return False


@jit
def sense_and_update(f, k, t, h, seed, run):
    """The sensors due at control sample ``k`` (time ``t``) measure ``f.truth`` and update
    the filter (after its prediction to t); the gyro's true bias walks first."""
    n = f.lay[L_N]
    ib, ic, icl = f.lay[L_BIAS], f.lay[L_CUR], f.lay[L_CLONE]
    x, truth = f.x, f.truth
    H = f.wk[2][:2]
    Rm = f.wk[2][2:4, :2]
    z = f.wv[7][:2]
    hx = f.wv[7][2:4]
    for j in range(f.sens.shape[0]):
        p = f.sens[j]
        kind = int(p[SP_KIND])
        pair = int(p[SP_PAIR])
        every = int(p[SP_EVERY])
        if kind == S_GYRO:
            if k > 0 and p[SP_WALK] > 0.0:
                f.sst[j, SS_BIAS] += p[SP_WALK] * np.sqrt(h) * gaussian_pair(seed, run, k,
                                                                              pair + 2)[0]
            truth[T_BIAS] = f.sst[j, SS_BIAS]
        if kind == S_FIX and p[SP_LATENCY] > 0.0 and p[SP_IGNORED] == 0.0:
            if f.sst[j, SS_PEND_K] == k:  # the delayed fix arrives: update the clone
                for a in range(2):
                    for i in range(n):
                        H[a, i] = 0.0
                    H[a, icl + a] = 1.0
                    z[a] = f.sst[j, SS_PEND_X + a]
                    hx[a] = x[icl + a]
                Rm[0, 0], Rm[0, 1], Rm[1, 0], Rm[1, 1] = p[SP_R], 0.0, 0.0, p[SP_R]
                nis, ok = update(f, ROWS[2], z, hx, H, Rm, p[SP_GATE], ANGLE[0])
                _log(f, t, j, nis, 2.0, ok)
                f.sst[j, SS_PEND_K] = -1.0
        if k % every != 0:
            continue
        g0, g1 = gaussian_pair(seed, run, k, pair)
        for i in range(n):
            H[0, i] = 0.0
            H[1, i] = 0.0
        if kind == S_COMPASS:
            z[0] = wrap(truth[PSI] + p[SP_BIAS] + p[SP_STD] * g0)
            hx[0] = x[PSI]
            H[0, PSI] = 1.0
            Rm[0, 0] = p[SP_R]
            nis, ok = update(f, ROWS[1], z, hx, H, Rm, p[SP_GATE], ANGLE[1])
            _log(f, t, j, nis, 1.0, ok)
        elif kind == S_GYRO:
            z[0] = truth[R] + truth[T_BIAS] + p[SP_STD] * g0
            hx[0] = x[R] + (x[ib] if ib >= 0 else 0.0)
            H[0, R] = 1.0
            if ib >= 0:
                H[0, ib] = 1.0
            Rm[0, 0] = p[SP_R]
            nis, ok = update(f, ROWS[1], z, hx, H, Rm, p[SP_GATE], ANGLE[0])
            _log(f, t, j, nis, 1.0, ok)
        elif kind == S_DVL:
            u1, _ = _unit_pair(seed, run, k, pair + 1)
            if u1 <= p[SP_DROP_P] or _in_window(f, j, t):
                f.counters[K_DROP] += 1
                continue
            z[0] = truth[V] + p[SP_STD] * g0
            hx[0] = x[V]
            H[0, V] = 1.0
            if p[SP_GROUND] != 0.0:
                c, s = np.cos(truth[PSI]), np.sin(truth[PSI])
                z[0] += -truth[T_CX] * s + truth[T_CY] * c
                if ic >= 0:
                    ce, se = np.cos(x[PSI]), np.sin(x[PSI])
                    hx[0] += -x[ic] * se + x[ic + 1] * ce
                    H[0, PSI] = -x[ic] * ce - x[ic + 1] * se
                    H[0, ic] = -se
                    H[0, ic + 1] = ce
            Rm[0, 0] = p[SP_R]
            nis, ok = update(f, ROWS[1], z, hx, H, Rm, p[SP_GATE], ANGLE[0])
            _log(f, t, j, nis, 1.0, ok)
        else:  # a position fix
            if p[SP_IGNORED] != 0.0:  # dead reckoning
                continue
            zx = truth[0] + p[SP_STD] * g0
            zy = truth[1] + p[SP_STD] * g1
            u1, u2 = _unit_pair(seed, run, k, pair + 1)
            if p[SP_OUT_P] > 0.0 and u1 <= p[SP_OUT_P]:
                zx += p[SP_OUT_SIZE] * np.cos(2.0 * np.pi * u2)
                zy += p[SP_OUT_SIZE] * np.sin(2.0 * np.pi * u2)
                f.counters[K_OUTLIER] += 1
            if p[SP_LATENCY] > 0.0:  # valid now, arrives later: clone the position
                for i in range(n):
                    f.P[icl, i] = f.P[0, i]
                    f.P[icl + 1, i] = f.P[1, i]
                for i in range(n):
                    f.P[i, icl] = f.P[i, 0]
                    f.P[i, icl + 1] = f.P[i, 1]
                f.P[icl, icl], f.P[icl, icl + 1] = f.P[0, 0], f.P[0, 1]
                f.P[icl + 1, icl], f.P[icl + 1, icl + 1] = f.P[1, 0], f.P[1, 1]
                x[icl], x[icl + 1] = x[0], x[1]
                f.sst[j, SS_PEND_X], f.sst[j, SS_PEND_Y] = zx, zy
                f.sst[j, SS_PEND_K] = k + p[SP_LATENCY]
                continue
            z[0], z[1] = zx, zy
            hx[0], hx[1] = x[0], x[1]
            H[0, 0] = 1.0
            H[1, 1] = 1.0
            Rm[0, 0], Rm[0, 1], Rm[1, 0], Rm[1, 1] = p[SP_R], 0.0, 0.0, p[SP_R]
            nis, ok = update(f, ROWS[2], z, hx, H, Rm, p[SP_GATE], ANGLE[0])
            _log(f, t, j, nis, 2.0, ok)


@jit(inline="always")
def nees(f):
    """εᵀ P⁻¹ ε over the estimated states (clone left out), ε = estimate - truth (the
    heading difference wrapped); Cholesky in the work matrices."""
    m = f.lay[L_NEST]
    L = f.wk[0]
    e = f.wv[6]
    for i in range(m):
        e[i] = f.x[i] - _truth_of(f, i)
    e[PSI] = wrap(e[PSI])
    for i in range(m):
        for j in range(i + 1):
            acc = f.P[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            if i == j:
                L[i, i] = np.sqrt(max(acc, 1e-300))
            else:
                L[i, j] = acc / L[j, j]
    out = 0.0
    for i in range(m):  # solve L w = e
        acc = e[i]
        for k in range(i):
            acc -= L[i, k] * e[k]
        e[i] = acc / L[i, i]
        out += e[i] * e[i]
    return out


@jit(inline="always")
def _truth_of(f, i):
    """Truth of filter state ``i``."""
    if i < 5:
        return f.truth[i]
    if i == f.lay[L_BIAS]:
        return f.truth[T_BIAS]
    return f.truth[T_CX] if i == f.lay[L_CUR] else f.truth[T_CY]


@jit
def record(f, k, t):
    """Row ``k`` of ``f.rec``: t, the estimate and its standard deviations (records layout,
    zeros for absent states), the truth, NEES."""
    if k >= f.rec.shape[0]:
        return
    row = f.rec[k]
    row[:] = 0.0
    row[REC_T] = t
    ic, ib = f.lay[L_CUR], f.lay[L_BIAS]
    for i in range(5):
        row[REC_EST + i] = f.x[i]
        row[REC_STD + i] = np.sqrt(max(f.P[i, i], 0.0))
    if ic >= 0:
        for a in range(2):
            row[REC_EST + T_CX + a] = f.x[ic + a]
            row[REC_STD + T_CX + a] = np.sqrt(max(f.P[ic + a, ic + a], 0.0))
    if ib >= 0:
        row[REC_EST + T_BIAS] = f.x[ib]
        row[REC_STD + T_BIAS] = np.sqrt(max(f.P[ib, ib], 0.0))
    for i in range(N_TRUTH):
        row[REC_TRUE + i] = f.truth[i]
    row[REC_NEES] = nees(f)
    f.counters[K_REC] = k + 1


@jit(inline="always")
def truth_from(inp_act, x_plant, cur_state, seed, run, step, dt, truth, work):
    """``truth`` (x, y, ψ, v, r, c_x, c_y) of the plant state and its current at ``step``
    (``work``: a copy of the current's state, the run's own left untouched)."""
    for i in range(5):
        truth[i] = x_plant[i]
    truth[T_CX] = 0.0
    truth[T_CY] = 0.0
    if inp_act.shape[0] > 0 and current_active(inp_act):
        for j in range(N_CURRENT_STATE):
            work[j] = cur_state[j]
        truth[T_CX], truth[T_CY] = current_at(inp_act, seed, run, step, dt, work)


@jit(inline="always")
def measurement_of_estimate(f, t, meas):
    """What a law sees (``core.controllers`` layout): the estimate, ẏ over ground from it
    (the estimated current included), v over ground when the law measures it so."""
    x = f.x
    ic = f.lay[L_CUR]
    cx = x[ic] if ic >= 0 else 0.0
    cy = x[ic + 1] if ic >= 0 else 0.0
    c, s = np.cos(x[PSI]), np.sin(x[PSI])
    for i in range(5):
        meas[i] = x[i]
    meas[6], meas[7] = c, s
    meas[5] = f.fp[FP_U] * s + x[V] * c + cy
    if f.fp[FP_GROUND_LAW] != 0.0:
        meas[V] += -cx * s + cy * c


@jit
def estimator_sample(f, k, t, h, act, x_plant, cur_state, seed, run, step, dt):
    """Control sample ``k`` at ``t``: the truth read from the plant, the filter predicted
    from the previous sample (k > 0) with the held command, the sensors due measure and
    update it, the row recorded, and ``f.meas`` set to what the law sees."""
    truth_from(act, x_plant, cur_state, seed, run, step, dt, f.truth, f.wv[7])
    if k > 0:
        predict(f, h)
    sense_and_update(f, k, t, h, seed, run)
    record(f, k, t)
    measurement_of_estimate(f, t, f.meas)


@jit
def hold_command(f, stern, bow):
    """The command the model integrates until the next sample: saturated at the limit."""
    lim = f.fp[FP_LIMIT]
    f.cmd[0] = min(lim, max(-lim, stern))
    f.cmd[1] = min(lim, max(-lim, bow))


@jit
def law_state_step(f, k, t, h, cp, stern, bow, state_rate, post_step):
    """The flown law's state over the control period on the estimate: forward Euler with
    the model's (ÿ, ψ̈) at the estimate and the held command, then ``post_step``."""
    nz = f.law_z.shape[0]
    if k < f.law_rec.shape[0]:
        for j in range(nz):
            f.law_rec[k, j] = f.law_z[j]
    if nz == 0:
        return
    ds = f.wv[4]
    ydd, psidd = model_rhs(f, f.x, f.cmd[0], f.cmd[1], ds)
    state_rate(t, f.meas, f.ref, cp, f.law_z, ydd, psidd, f.law_dz)
    for j in range(nz):
        f.law_z[j] += h * f.law_dz[j]
    post_step(cp, f.law_z)


# the plant loop's ``external`` and ``table_i0`` read from arrays: as literals they would
# type a second copy of the whole loop instead of the one compiled for every run
EXTERNAL = np.array([True])
EXTERNAL_I0 = np.zeros(1, np.int64)


def run_estimated(command, state_rate, post_step, p_command, p_state_rate, p_post_step,
                  inp, cfg, st, out, scratch, f, cp, k0, n_samples, hold, ext_cmd, no_table):
    """Control samples k0 .. k0 + n_samples - 1 of a run on the estimate, all compiled:
    at each, :func:`estimator_sample`, the law's command on ``f.meas`` (``command``,
    ``state_rate``, ``post_step``: the flown law's, ``cp`` its parameters), its state
    stepped (:func:`law_state_step`), then the plant loop (``core.sim``'s, with the
    placeholder law ``p_*`` whose command is never used) ``hold`` steps with the command
    held. Returns the next sample."""
    h = hold * cfg.dt
    k = k0
    for k in range(k0, k0 + n_samples):
        if st.counters[3]:  # C_DONE
            return k
        step = st.counters[0]  # C_STEP
        t = step * cfg.dt
        estimator_sample(f, k, t, h, inp.act[3:], st.wx[0, :5], st.current, cfg.seed,
                         inp.run_id, step, cfg.dt)
        reference_at(t, inp.sines, inp.offset, inp.breaks, inp.coefs, inp.npieces, f.ref)
        stern, bow = command(t, f.meas, f.ref, cp, f.law_z)
        hold_command(f, stern, bow)
        law_state_step(f, k, t, h, cp, stern, bow, state_rate, post_step)
        ext_cmd[0] = stern
        ext_cmd[1] = bow
        _plant_steps(p_command, p_state_rate, p_post_step, inp, cfg, st, out, hold,
                     EXTERNAL[0], ext_cmd, scratch, no_table, EXTERNAL_I0[0])
    return k0 + n_samples


def _bind_plant_loop():
    from auvtrack.core.sim import _loop_steps

    return _loop_steps


_plant_steps = _bind_plant_loop()
RUN_ESTIMATED = jit(run_estimated)
