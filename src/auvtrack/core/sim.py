"""Closed-loop right-hand side and fixed-step RK4 kernels (single run and batch).

The loop takes a law's three functions as arguments (:data:`LAW_TYPES`, first-class
function types: :data:`GENERIC_LOOP`, compiled once for every law) or is specialised on
them (:func:`inlined_loop`); the reference (``core.reference``) and the guidance
(``core.guidance``) are its own. A run is four bundles (named tuples of plain arrays and
numbers, so a call passes a handful of arguments):

- :class:`RunInputs`: what the run is (law parameters, coefficients, reference, ...);
- :class:`StepSettings`: how it is integrated (step, steps, hold, saving, noise seed);
- :class:`RunState`: where it is (plant and controller state, held command and noise, metric
  accumulator, step counter, status), owned by the caller and carried from call to call;
- :class:`Outputs`: the saved series.

:func:`_steps` continues a run by some steps, so a long run is a sequence of short calls
(interruptible, with progress between them) whose result is bit-identical to one call.
The state X = [x, y, ψ, v, r, δs_actuator, δb_actuator] and Z, the controller's state, are
integrated together. The loop, :func:`_steps`, is compiled without numba's reference
counting (NRT): it only borrows arrays its caller owns. With NRT every array variable of the
inlined helpers is increfed and decrefed, and where its last use is inside a branch
(parameter variation, rate limit, held command) the decref becomes an opaque call that
numba's refcount pruning cannot pair; those calls made the loop 4-5× slower.
Fourth order when the law is evaluated in every stage; with ``hold_every = h > 0`` the
rudder command is computed every h steps and held (digital control), while controller
states are still integrated with the plant.
"""
from types import FunctionType
from typing import NamedTuple

import numpy as np
import numba
from numba import types

from auvtrack.core import jit

from auvtrack.core.rng import draw_noise
from auvtrack.core.currents import (CS_STEP, CUR_GROUND_V, N_CURRENT_STATE, body_sway_of_current,
                       current_active, current_at)
from auvtrack.core.controllers import MCOS, MSIN, N_MEAS, N_SENSED
from auvtrack.core.guidance import GP_G0, guide_none, guide_path
from auvtrack.core.reference import N_REF, reference_at
from auvtrack.core.vehicle import (N_COEFF, N_PLANT, N_PM, PSI, U, V, plant_matrices, plant_rhs,
                      vary_coefficients)

# What the loop calls a law's three functions with (``auvtrack.control.contract`` compiles a
# law's for these): command(t, meas, ref, cp, cs) -> (stern_deg, bow_deg), state_rate(t,
# meas, ref, cp, cs, ydd, psidd, dcs), post_step(cp, cs); ``cs`` is the law's own state.
_F8, _A1 = types.float64, types.float64[::1]
COMMAND_SIGNATURE = types.UniTuple(_F8, 2)(_F8, _A1, _A1, _A1, _A1)
STATE_RATE_SIGNATURE = types.none(_F8, _A1, _A1, _A1, _A1, _F8, _F8, _A1)
POST_STEP_SIGNATURE = types.none(_A1, _A1)
LAW_TYPES = tuple(types.FunctionType(s) for s in (COMMAND_SIGNATURE, STATE_RATE_SIGNATURE,
                                                  POST_STEP_SIGNATURE))

N_ACT = 2
N_FIXED = N_PLANT + N_ACT  # plant + actuator states before the controller state
# Rows of the integrator's work arrays: state, stage input, the four RK4 slopes.
W_STATE, W_STAGE, W_K1, W_K2, W_K3, W_K4 = range(6)
N_WORK = 6

# Disturbance channels (column 0 of a disturbance row).
DIST_STERN, DIST_BOW, DIST_SWAY, DIST_YAW = 0.0, 1.0, 2.0, 3.0
# Actuator vector layout: limit (deg), rate limit (deg/T, 0 = none), servo time constant (T),
# then the ocean current's vector (core.currents CUR_* layout, from ACT_CURRENT on; it
# travels with the actuator vector, not as a field of its own, for the parallel batch kernel).
ACT_LIMIT, ACT_RATE, ACT_TAU, ACT_CURRENT = range(4)
# Divergence bounds: |ỹ| (L), |ψ̃| (rad), |rudder command| (deg).
LIM_EY, LIM_EPSI, LIM_CMD = range(3)

COS_PSI_MIN = 1e-3  # |cos ψ| below this is the laws' singularity (ψ within 0.057° of ±90°)

STATUS_OK, STATUS_DIVERGED, STATUS_SINGULAR, STATUS_NONFINITE, STATUS_RUDDER = range(5)
STATUS_NAMES = ("stable", "diverged", "singular", "non-finite", "rudder-runaway")

# Metric accumulator layout (samples at every step start and at the final time).
(M_SSE_Y, M_SSE_PSI, M_MAX_EY, M_MAX_EPSI, M_MIN_CS, M_MAX_CS, M_MIN_CB, M_MAX_CB,
 M_MIN_AS, M_MAX_AS, M_MIN_AB, M_MAX_AB, M_NSAT, M_N,
 M_TSSE_Y, M_TSSE_PSI, M_TMAX_EY, M_TMAX_EPSI, M_TN, M_MAX_PROGRESS, M_T_FINISH) = range(21)
N_METRICS = 21

# Saved signals besides the state: reference (6), commands (2), applied rudders (2).
N_SAVED_EXTRA = N_REF + 4


@jit(inline="always")
def measure(X, noise, u, cx, cy, ground_v, meas):
    """Fill ``meas`` (layout ``core.controllers.MX...``) from the true state ``X``, the sensor
    noise and the forward speed ``u``; returns cos ψ, sin ψ of the true heading. With a
    current (cx, cy) ẏ is over ground and v through the water, or over ground if
    ``ground_v`` (``auvtrack.model.currents``)."""
    for i in range(N_PLANT):
        meas[i] = X[i] + noise[i]
    psi = X[PSI]
    cos_t, sin_t = np.cos(psi), np.sin(psi)
    if noise[PSI] == 0.0:
        meas[MCOS], meas[MSIN] = cos_t, sin_t
    else:
        meas[MCOS], meas[MSIN] = np.cos(meas[PSI]), np.sin(meas[PSI])
    meas[N_PLANT] = u * sin_t + X[V] * cos_t + cy + noise[N_PLANT]
    if ground_v:
        meas[V] += body_sway_of_current(cx, cy, cos_t, sin_t)
    return cos_t, sin_t


# A path's guidance, compiled once and called (inlined in every RK4 stage of the loop, its
# tree of helpers multiplied numba's compile time several times over).
_guide_path = jit(getattr(guide_path, "py_func", guide_path))


@jit(inline="always")
def guide(X, meas, gp, path, Z, ref, dZ, cx, cy):
    """The guidance stage (``core.guidance``): a path's when there are guidance parameters."""
    if gp.shape[0] == 0:
        return guide_none(X, meas, gp, path, Z, ref, dZ, cx, cy)
    return _guide_path(X, meas, gp, path, Z, ref, dZ, cx, cy)


@jit(inline="always")
def law_size(inp, nz):
    """Entries of Z that are the law's (the guidance's follow them)."""
    return int(inp.gp[GP_G0]) if inp.gp.shape[0] > 0 else nz


@jit(inline="always")
def closed_loop_rhs(t, same_t, X, Z, n_law, held, hold_cmd, noise, command, state_rate, inp,
                    varied, cbuf, pm, ref, meas, dX, dZ, cx=0.0, cy=0.0, ground_v=False):
    """dX/dt, dZ/dt of the closed loop at (t, X, Z). Fills ``ref`` and ``meas``.

    ``same_t``: t is that of the previous call (RK4 stage 3; stage 1 where i·dt equals the
    previous stage 4's t + dt), whose reference is still in ``ref``, or the caller copied
    the reference at t there (the reference depends on t only, the laws only read it, a
    path's guidance rewrites all of it).
    The guidance (:func:`guide`) runs between the measurement and the law: for a path it
    rewrites ``meas`` and ``ref`` into the path frame and integrates its state (in Z, after
    the law's ``n_law`` entries; the law sees only its own, ``Z[:n_law]``).

    Returns (status, stern command, bow command, stern applied, bow applied, error y or
    cross-track (L), heading error (rad), path progress), rudders in deg.
    """
    cp, act, dist = inp.cp, inp.act, inp.dist
    du = 0.0
    u = inp.coeff[U]
    if varied:
        du = vary_coefficients(t, inp.coeff, inp.var, cbuf)
        plant_matrices(cbuf, pm)
        u = cbuf[U]
    if not same_t:
        reference_at(t, inp.sines, inp.offset, inp.breaks, inp.coefs, inp.npieces, ref)
    cos_t, sin_t = measure(X, noise, u, cx, cy, ground_v, meas)
    ey, ep, progress = guide(X, meas, inp.gp, inp.path, Z, ref, dZ, cx, cy)
    if abs(meas[MCOS]) < COS_PSI_MIN:
        return STATUS_SINGULAR, 0.0, 0.0, 0.0, 0.0, ey, ep, progress
    if held:
        cmd_s, cmd_b = hold_cmd[0], hold_cmd[1]
    else:
        cmd_s, cmd_b = command(t, meas, ref, cp, Z[:n_law])
    lim = act[ACT_LIMIT]
    sat_s = min(lim, max(-lim, cmd_s))
    sat_b = min(lim, max(-lim, cmd_b))
    rate = act[ACT_RATE]
    if rate > 0.0:
        app_s, app_b = X[N_PLANT], X[N_PLANT + 1]
        tau = act[ACT_TAU]
        dX[N_PLANT] = min(rate, max(-rate, (sat_s - app_s) / tau))
        dX[N_PLANT + 1] = min(rate, max(-rate, (sat_b - app_b) / tau))
    else:
        app_s, app_b = sat_s, sat_b
        dX[N_PLANT] = 0.0
        dX[N_PLANT + 1] = 0.0
    in_s, in_b, f_sway, f_yaw = app_s, app_b, 0.0, 0.0
    for k in range(dist.shape[0]):
        if dist[k, 2] <= t < dist[k, 3]:
            ch, mag = dist[k, 0], dist[k, 1]
            if ch == DIST_STERN:
                in_s += mag
            elif ch == DIST_BOW:
                in_b += mag
            elif ch == DIST_SWAY:
                f_sway += mag
            else:
                f_yaw += mag
    ydd, psidd = plant_rhs(pm, u, du, X, cos_t, sin_t, in_s, in_b, f_sway, f_yaw, inp.drag_xi,
                           inp.drag_w, cx, cy, dX)
    if n_law > 0:
        state_rate(t, meas, ref, cp, Z[:n_law], ydd, psidd, dZ[:n_law])
    return STATUS_OK, cmd_s, cmd_b, app_s, app_b, ey, ep, progress


@jit
def init_metrics(metrics):
    metrics[:] = 0.0
    for k in (M_MIN_CS, M_MIN_CB, M_MIN_AS, M_MIN_AB):
        metrics[k] = np.inf
    for k in (M_MAX_CS, M_MAX_CB, M_MAX_AS, M_MAX_AB, M_MAX_PROGRESS):
        metrics[k] = -np.inf
    metrics[M_T_FINISH] = -1.0


@jit(inline="always")
def _accumulate(metrics, ey, ep, cmd_s, cmd_b, app_s, app_b, lim, in_tail):
    metrics[M_SSE_Y] += ey * ey
    metrics[M_SSE_PSI] += ep * ep
    metrics[M_MAX_EY] = max(metrics[M_MAX_EY], abs(ey))
    metrics[M_MAX_EPSI] = max(metrics[M_MAX_EPSI], abs(ep))
    metrics[M_MIN_CS] = min(metrics[M_MIN_CS], cmd_s)
    metrics[M_MAX_CS] = max(metrics[M_MAX_CS], cmd_s)
    metrics[M_MIN_CB] = min(metrics[M_MIN_CB], cmd_b)
    metrics[M_MAX_CB] = max(metrics[M_MAX_CB], cmd_b)
    metrics[M_MIN_AS] = min(metrics[M_MIN_AS], app_s)
    metrics[M_MAX_AS] = max(metrics[M_MAX_AS], app_s)
    metrics[M_MIN_AB] = min(metrics[M_MIN_AB], app_b)
    metrics[M_MAX_AB] = max(metrics[M_MAX_AB], app_b)
    if abs(cmd_s) > lim or abs(cmd_b) > lim:
        metrics[M_NSAT] += 1.0
    metrics[M_N] += 1.0
    if in_tail:
        metrics[M_TSSE_Y] += ey * ey
        metrics[M_TSSE_PSI] += ep * ep
        metrics[M_TMAX_EY] = max(metrics[M_TMAX_EY], abs(ey))
        metrics[M_TMAX_EPSI] = max(metrics[M_TMAX_EPSI], abs(ep))
        metrics[M_TN] += 1.0




class RunInputs(NamedTuple):
    """What one run is: per-run arrays (a batch stacks each on a leading run axis)."""

    cp: np.ndarray         # the law's parameters
    cs0: np.ndarray        # its initial state
    coeff: np.ndarray      # truth coefficients (core.vehicle layout)
    var: np.ndarray        # (3, N_COEFF) variation amplitudes, frequencies, phases
    drag_xi: np.ndarray    # cross-flow drag quadrature nodes along the hull (L)
    drag_w: np.ndarray     # and weights
    dist: np.ndarray       # (k, 4) disturbance rows: channel, magnitude, t_start, t_end
    act: np.ndarray        # ACT_* actuator vector, then the ocean current (from ACT_CURRENT)
    sines: np.ndarray      # reference (core.reference layout)
    offset: np.ndarray
    breaks: np.ndarray
    coefs: np.ndarray
    npieces: np.ndarray
    x0: np.ndarray         # initial plant state
    noise_std: np.ndarray  # per sensed channel
    run_id: int            # sensor-noise stream
    limits: np.ndarray     # LIM_* divergence bounds
    gp: np.ndarray         # guidance parameters (core.guidance layout; empty: none)
    path: np.ndarray       # (k, N_SEG) path segments (core.guidance layout)


class StepSettings(NamedTuple):
    """How a run is integrated (shared by the runs of a batch)."""

    dt: float
    n_steps: int      # steps to the end of the run
    hold_every: int   # command held over this many steps (0: evaluated in every stage)
    save_every: int   # a sample saved every this many steps (0: none)
    seed: int         # sensor-noise seed
    t_tail: float     # start of the metrics' tail window


# Counters of a run state.
C_STEP, C_SAVED, C_STATUS, C_DONE = range(4)
N_COUNTERS = 4


class RunState(NamedTuple):
    """Where a run is; the kernels update it in place (a batch stacks it on a run axis)."""

    wx: np.ndarray       # (N_WORK, N_FIXED) plant + actuator state (row W_STATE) and work rows
    wz: np.ndarray       # (N_WORK, n_cs) controller state and work rows
    noise: np.ndarray    # (N_MEAS,) the noise of the last sample (held between samples)
    hold_cmd: np.ndarray  # (2,) the last command (held between samples), deg
    metrics: np.ndarray  # (N_METRICS,) accumulator
    counters: np.ndarray  # int64 (N_COUNTERS,): next step, samples saved, status, done
    t_end: np.ndarray    # (1,) time of the failure, or of the end of the run
    current: np.ndarray  # (N_CURRENT_STATE,) ocean current held over the step (core.currents)


class Outputs(NamedTuple):
    """Saved series of a run (a batch: leading run axis)."""

    t: np.ndarray      # (n_saved,)
    x: np.ndarray      # (n_saved, N_FIXED)
    extra: np.ndarray  # (n_saved, N_SAVED_EXTRA): reference, commands, applied rudders
    cs: np.ndarray     # (n_saved, n_cs)


@jit
def init_state(inp, st):
    """Put ``st`` at the start of the run ``inp``."""
    st.wx[:] = 0.0
    st.wx[W_STATE, :N_PLANT] = inp.x0
    st.wz[:] = 0.0
    st.wz[W_STATE] = inp.cs0
    st.noise[:] = 0.0
    st.hold_cmd[:] = 0.0
    init_metrics(st.metrics)
    st.counters[:] = 0
    st.t_end[0] = 0.0
    st.current[:] = 0.0
    st.current[CS_STEP] = -1.0


@jit(inline="always")
def _is_varied(var):
    for k in range(N_COEFF):
        if var[0, k] != 0.0:
            return True
    return False


# Scratch of a run's loop: coefficients (varied), plant matrices, reference, measurement.
N_SCRATCH = N_COEFF + N_PM + N_REF + N_MEAS


NO_TABLE = np.empty((0, 3, N_REF))  # table of a run that evaluates its reference itself


@jit(inline="always")
def _copy_reference(table, row, stage, ref):
    """ref = table[row, stage]; True (the reference is in ``ref``)."""
    for j in range(N_REF):
        ref[j] = table[row, stage, j]
    return True


def _steps(command, state_rate, post_step, inp, cfg, st, out, n, external, ext_cmd, scratch,
           table, table_i0):
    """Continue the run by up to ``n`` steps (fewer at its end or first failure): the RK4
    loop, for :data:`LOOP_OPTIONS` (it allocates nothing: ``scratch`` is N_SCRATCH floats
    of the caller's).

    ``command``, ``state_rate``, ``post_step`` are the law's (``auvtrack.control.laws``
    compiles them for :data:`COMMAND_SIGNATURE` etc.). ``external``: hold the command
    ``ext_cmd`` (stern, bow deg) in every stage instead of the law's. With rows in
    ``table`` (the run's reference at the three times of steps ``table_i0`` on), each
    stage copies its reference from there instead of evaluating it: the same numbers
    (:func:`reference_table` evaluates the run's reference at the same t)."""
    if st.counters[C_DONE]:
        return
    cbuf = scratch[:N_COEFF]
    pm = scratch[N_COEFF:N_COEFF + N_PM]
    ref = scratch[N_COEFF + N_PM:N_COEFF + N_PM + N_REF]
    meas = scratch[N_COEFF + N_PM + N_REF:]
    for j in range(N_COEFF):
        cbuf[j] = inp.coeff[j]
    plant_matrices(inp.coeff, pm)
    wx, wz = st.wx, st.wz
    X, Xs, kx1, kx2, kx3, kx4 = wx[W_STATE], wx[W_STAGE], wx[W_K1], wx[W_K2], wx[W_K3], wx[W_K4]
    Z, Zs, kz1, kz2, kz3, kz4 = wz[W_STATE], wz[W_STAGE], wz[W_K1], wz[W_K2], wz[W_K3], wz[W_K4]
    noise, hold_cmd, metrics, counters = st.noise, st.hold_cmd, st.metrics, st.counters
    dt, n_steps, hold_every, save_every = cfg.dt, cfg.n_steps, cfg.hold_every, cfg.save_every
    limits = inp.limits
    nz = Z.shape[0]
    n_law = law_size(inp, nz)
    use_noise = False
    for ch in range(N_SENSED):
        if inp.noise_std[ch] != 0.0:
            use_noise = True
    varied = _is_varied(inp.var)
    cur = inp.act[ACT_CURRENT:]
    has_current = cur.shape[0] > 0 and current_active(cur)
    ground_v = has_current and cur[CUR_GROUND_V] != 0.0
    cx = cy = 0.0
    lim = inp.act[ACT_LIMIT]
    if external:
        hold_cmd[0] = ext_cmd[0]
        hold_cmd[1] = ext_cmd[1]
    n_saved = counters[C_SAVED]
    i0 = counters[C_STEP]
    last = min(i0 + n, n_steps)
    hdt = 0.5 * dt
    status = STATUS_OK
    t_end = 0.0
    done = False
    ref_t = np.nan  # time of the reference in ``ref`` (none yet)
    tabled = table.shape[0] > 0
    for i in range(i0, last + 1):
        # At the end of a piece (i == last < n_steps) the step's first evaluation is a probe:
        # a failure it finds ends the run here, as one piece through this step would;
        # otherwise nothing is kept and the next piece evaluates this step again.
        probe = i == last and i < n_steps
        counters[C_STEP] = i
        t = i * dt
        sample = hold_every == 0 or i % hold_every == 0
        if use_noise and sample:
            draw_noise(inp.noise_std, cfg.seed, inp.run_id, i, noise)
        held = external or (hold_every > 0 and not sample)
        if has_current:  # exact Gauss-Markov update once per step, held over its stages
            cx, cy = current_at(cur, cfg.seed, inp.run_id, i, dt, st.current)
        same_t = t == ref_t
        if tabled:
            same_t = _copy_reference(table, i - table_i0, 0, ref)
        st_, cmd_s, cmd_b, app_s, app_b, ey, ep, progress = closed_loop_rhs(
            t, same_t, X, Z, n_law, held, hold_cmd, noise, command, state_rate, inp, varied,
            cbuf, pm, ref, meas, kx1, kz1, cx, cy, ground_v)
        if st_ != STATUS_OK:
            status, t_end, done = st_, t, True
            break
        if not (np.isfinite(ey) and np.isfinite(ep) and np.isfinite(cmd_s)
                and np.isfinite(cmd_b)):
            status, t_end, done = STATUS_NONFINITE, t, True
            break
        diverged = abs(ey) > limits[LIM_EY] or abs(ep) > limits[LIM_EPSI]
        runaway = abs(cmd_s) > limits[LIM_CMD] or abs(cmd_b) > limits[LIM_CMD]
        if probe and not (diverged or runaway):
            break
        hold_cmd[0] = cmd_s
        hold_cmd[1] = cmd_b
        _accumulate(metrics, ey, ep, cmd_s, cmd_b, app_s, app_b, lim, t >= cfg.t_tail)
        metrics[M_MAX_PROGRESS] = max(metrics[M_MAX_PROGRESS], progress)
        if progress >= 1.0 and metrics[M_T_FINISH] < 0.0:
            metrics[M_T_FINISH] = t
        if diverged:
            status, t_end, done = STATUS_DIVERGED, t, True
            break
        if runaway:
            status, t_end, done = STATUS_RUDDER, t, True
            break
        if save_every > 0 and i % save_every == 0:
            out.t[n_saved] = t
            for j in range(N_FIXED):
                out.x[n_saved, j] = X[j]
            for j in range(N_REF):
                out.extra[n_saved, j] = ref[j]
            out.extra[n_saved, N_REF] = cmd_s
            out.extra[n_saved, N_REF + 1] = cmd_b
            out.extra[n_saved, N_REF + 2] = app_s
            out.extra[n_saved, N_REF + 3] = app_b
            for j in range(nz):
                out.cs[n_saved, j] = Z[j]
            n_saved += 1
        if i == n_steps:
            t_end, done = t, True
            break
        held = external or hold_every > 0
        # RK4 stages 2-4: one call site (numba inlines each site's whole tree of helpers).
        failed = False
        for stage in range(1, 4):
            h = dt if stage == 3 else hdt
            k_prev_x, k_prev_z = wx[W_K1 + stage - 1], wz[W_K1 + stage - 1]
            for j in range(N_FIXED):
                Xs[j] = X[j] + h * k_prev_x[j]
            for j in range(nz):
                Zs[j] = Z[j] + h * k_prev_z[j]
            if stage == 2:  # t + dt/2 again: the reference is in ``ref``
                same_t = True
            else:
                same_t = tabled and _copy_reference(table, i - table_i0, 1 if stage == 1 else 2,
                                                    ref)
            t_stage = t + h
            st_ = closed_loop_rhs(t_stage, same_t, Xs, Zs, n_law, held, hold_cmd, noise,
                                  command, state_rate, inp, varied, cbuf, pm, ref, meas,
                                  wx[W_K1 + stage], wz[W_K1 + stage], cx, cy, ground_v)[0]
            if st_ != STATUS_OK:
                status, t_end, done, failed = st_, t_stage, True, True
                break
        if failed:
            break
        ref_t = t + dt
        for j in range(N_FIXED):
            X[j] += dt / 6.0 * (kx1[j] + 2.0 * kx2[j] + 2.0 * kx3[j] + kx4[j])
        for j in range(nz):
            Z[j] += dt / 6.0 * (kz1[j] + 2.0 * kz2[j] + 2.0 * kz3[j] + kz4[j])
        if n_law > 0:
            post_step(inp.cp, Z[:n_law])
    if not done and last > i0:
        counters[C_STEP] = last
    counters[C_SAVED] = n_saved
    if done:
        counters[C_STATUS] = status
        counters[C_DONE] = 1
        st.t_end[0] = t_end


N_SNAP_WORK = N_COEFF + N_MEAS + N_CURRENT_STATE  # scratch of a snapshot


@jit(inline="always")
def _measure_at_step(inp, cfg, st, meas, work):
    """:func:`measurement` with ``work`` (N_SNAP_WORK floats) as its scratch: the noise,
    the varied coefficients and the current's state are copied there, the run's own are
    left untouched."""
    i = st.counters[C_STEP]
    t = i * cfg.dt
    u = inp.coeff[U]
    if _is_varied(inp.var):
        cbuf = work[:N_COEFF]
        vary_coefficients(t, inp.coeff, inp.var, cbuf)
        u = cbuf[U]
    noise = work[N_COEFF:N_COEFF + N_MEAS]
    for j in range(N_MEAS):
        noise[j] = st.noise[j]
    if cfg.hold_every == 0 or i % cfg.hold_every == 0:
        draw_noise(inp.noise_std, cfg.seed, inp.run_id, i, noise)
    cx = cy = 0.0
    cur = inp.act[ACT_CURRENT:]
    ground_v = False
    if cur.shape[0] > 0 and current_active(cur):
        cur_state = work[N_COEFF + N_MEAS:]
        for j in range(N_CURRENT_STATE):
            cur_state[j] = st.current[j]
        cx, cy = current_at(cur, cfg.seed, inp.run_id, i, cfg.dt, cur_state)
        ground_v = cur[CUR_GROUND_V] != 0.0
    measure(st.wx[W_STATE], noise, u, cx, cy, ground_v, meas)


@jit
def measurement(inp, cfg, st, meas):
    """Fill ``meas`` with what a law evaluated at the run's next step would measure (noise
    drawn as :func:`_steps` draws it, or the held noise between samples)."""
    _measure_at_step(inp, cfg, st, meas, np.empty(N_SNAP_WORK))


@jit(inline="always")
def _snapshot_row(inp, cfg, st, meas, ref, x, work):
    _measure_at_step(inp, cfg, st, meas, work)
    reference_at(st.counters[C_STEP] * cfg.dt, inp.sines, inp.offset, inp.breaks, inp.coefs,
              inp.npieces, ref)
    for j in range(N_FIXED):
        x[j] = st.wx[W_STATE, j]


@jit
def snapshot(inp, cfg, st, meas, ref, x):
    """The run at its next step: ``meas`` as a law would measure it (:func:`measurement`),
    ``ref`` the reference there, ``x`` the true plant and actuator state."""
    _snapshot_row(inp, cfg, st, meas, ref, x, np.empty(N_SNAP_WORK))


@jit(inline="always")
def _run_row(inp, r):
    return RunInputs(inp.cp[r], inp.cs0[r], inp.coeff[r], inp.var[r], inp.drag_xi[r],
                     inp.drag_w[r], inp.dist[r], inp.act[r], inp.sines[r], inp.offset[r],
                     inp.breaks[r], inp.coefs[r], inp.npieces[r], inp.x0[r], inp.noise_std[r],
                     inp.run_id[r], inp.limits[r], inp.gp[r], inp.path[r])


@jit(inline="always")
def _state_row(st, r):
    return RunState(st.wx[r], st.wz[r], st.noise[r], st.hold_cmd[r], st.metrics[r],
                    st.counters[r], st.t_end[r], st.current[r])


@jit(inline="always")
def _out_row(out, r):
    return Outputs(out.t[r], out.x[r], out.extra[r], out.cs[r])


@jit
def init_batch(inp, st, rows):
    """:func:`init_state` for the runs ``rows`` of a stacked batch."""
    for r in rows:
        init_state(_run_row(inp, r), _state_row(st, r))


# Most steps a batch's shared reference table covers (3 · N_REF floats a step, 1.2 MB):
# a longer advance_batch call is made of pieces of this many steps.
TABLE_STEPS = 8192


def _run_rows(command, state_rate, post_step, inp, cfg, st, out, rows, n, external, ext_cmd,
              scratch, table, table_i0, shared):
    """:func:`_steps` of each run of ``rows`` of stacked inputs, states and outputs (leading
    run axis), one after the other, run ``rows[k]`` with the scratch ``scratch[k]``; the runs
    marked ``shared`` read their reference from ``table`` (:func:`advance_batch` spreads
    the rows over threads)."""
    no_table = table[:0]
    for k in range(rows.shape[0]):
        r = rows[k]
        _loop_steps(command, state_rate, post_step, _run_row(inp, r), cfg, _state_row(st, r),
                    _out_row(out, r), n, external[r], ext_cmd[r], scratch[k],
                    table if shared[k] else no_table, table_i0)


class Loop(NamedTuple):
    """The RK4 loop compiled one way: a run (``single``) and a block of runs (``rows``)."""

    single: object
    rows: object


# The loop allocates nothing and only borrows its caller's arrays: no reference counting.
LOOP_OPTIONS = dict(_nrt=False)

# The loop for every law (the law's functions are arguments of a first-class function
# type): compiled once, cached on disk. ``_run_rows`` calls the one compiled ``_steps``
# (inlining it there would copy its whole IR, a minute of numba's time); threads of
# :func:`advance_batch`, not a parallel loop, run blocks of rows at once (numba's parallel
# lowering of that loop took another 20 s to compile).
_loop_steps = jit(_steps, **LOOP_OPTIONS)
GENERIC_LOOP = Loop(_loop_steps, jit(_run_rows, **LOOP_OPTIONS))


def inlined_loop() -> Loop:
    """A loop to specialise on one law (its functions inlined): new dispatchers, not cached
    on disk (a law's identity is per process), ``rows`` calling this ``single``."""
    single = jit(_steps, cache=False, **LOOP_OPTIONS)
    scope = {**_run_rows.__globals__, "_loop_steps": single}
    rows = FunctionType(_run_rows.__code__, scope, _run_rows.__name__)
    return Loop(single, jit(rows, cache=False, **LOOP_OPTIONS))


_POOL = None


def _on_threads(run_rows, law, inp, cfg, st, out, rows, n, external, ext_cmd, scratch, table,
                i0, shared):
    """``run_rows`` on ``numba.get_num_threads()`` contiguous blocks of ``rows`` at once (it
    releases the GIL); each run's numbers are those of any other split."""
    global _POOL
    blocks = min(numba.get_num_threads(), rows.shape[0])
    if blocks <= 1:
        run_rows(*law, inp, cfg, st, out, rows, n, external, ext_cmd, scratch, table, i0, shared)
        return
    if _POOL is None:
        from concurrent.futures import ThreadPoolExecutor

        _POOL = ThreadPoolExecutor(numba.config.NUMBA_NUM_THREADS, "auvtrack-rows")
    edges = np.linspace(0, rows.shape[0], blocks + 1).astype(np.int64)
    futures = [_POOL.submit(run_rows, *law, inp, cfg, st, out, rows[a:b], n, external,
                            ext_cmd, scratch[a:b], table, i0, shared[a:b])
               for a, b in zip(edges[:-1], edges[1:])]
    for f in futures:
        f.result()


def advance_batch(run_rows, law, inp, cfg, st, out, rows, n, external, ext_cmd, scratch):
    """``run_rows`` (a compiled :func:`_run_rows`) for ``n`` steps of the runs ``rows``;
    ``external[r]``, ``ext_cmd[r]`` as :func:`_steps`'s, per run.

    Runs that share a reference (a campaign's usually do) and are at the same step read it
    from one table (:func:`reference_table`) made once for all of them, instead of each
    evaluating it at every stage (its sines were a fifth to a quarter of a run-step). Every
    run's result stays bit for bit a single run's."""
    src, i0, shared = shared_reference(inp, st, rows)
    if src < 0 or shared.sum() < 2:
        _on_threads(run_rows, law, inp, cfg, st, out, rows, n, external, ext_cmd, scratch,
                    NO_TABLE, int(i0), shared)
        return
    table = np.empty((min(n, TABLE_STEPS) + 1, 3, N_REF))
    done = 0
    while True:  # a long call as pieces: bit for bit one call
        m = min(n - done, TABLE_STEPS)
        i = int(i0) + done
        reference_table(inp, src, cfg, i, min(i + m, cfg.n_steps), table)
        _on_threads(run_rows, law, inp, cfg, st, out, rows, m, external, ext_cmd, scratch,
                    table, i, shared)
        done += m
        if done >= n or all_done(st, rows):
            break


@jit
def reference_table(inp, src, cfg, i0, last, table):
    """Run ``src``'s reference at the three times of each step i = i0 .. last into
    ``table[i - i0]``: t = i dt, t + dt/2, t + dt, computed as :func:`_steps` computes them."""
    row = _run_row(inp, src)
    dt = cfg.dt
    hdt = 0.5 * dt
    for i in range(i0, last + 1):
        t = i * dt
        for k, tk in enumerate((t, t + hdt, t + dt)):
            reference_at(tk, row.sines, row.offset, row.breaks, row.coefs, row.npieces,
                         table[i - i0, k])


@jit
def shared_reference(inp, st, rows):
    """(src, i0, shared): the first run of ``rows`` not done (-1: none), its step, and which
    runs are not done, at that step, with the same reference as src, bit for bit."""
    shared = np.zeros(rows.shape[0], np.bool_)
    src, i0 = -1, 0
    for k in range(rows.shape[0]):
        r = rows[k]
        if st.counters[r, C_DONE]:
            continue
        if src < 0:
            src, i0 = r, st.counters[r, C_STEP]
            shared[k] = True
        else:
            shared[k] = (st.counters[r, C_STEP] == i0
                         and inp.npieces[r, 0] == inp.npieces[src, 0]
                         and inp.npieces[r, 1] == inp.npieces[src, 1]
                         and _same_bits(inp.sines[r], inp.sines[src])
                         and _same_bits(inp.offset[r], inp.offset[src])
                         and _same_bits(inp.breaks[r], inp.breaks[src])
                         and _same_bits(inp.coefs[r], inp.coefs[src]))
    return src, i0, shared


@jit
def all_done(st, rows):
    for r in rows:
        if not st.counters[r, C_DONE]:
            return False
    return True


@jit(inline="always")
def _same_bits(a, b):
    a, b = a.ravel().view(np.int64), b.ravel().view(np.int64)
    for j in range(a.shape[0]):
        if a[j] != b[j]:
            return False
    return True


@jit(_nrt=False)  # borrows its caller's arrays: no reference counting of the shared rows
def _snapshot_rows(inp, cfg, st, dest, meas, ref, x, work):
    for r in range(dest.shape[0]):
        d = dest[r]
        _snapshot_row(_run_row(inp, r), cfg, _state_row(st, r), meas[d], ref[d],
                      x[d], work[r])


@jit
def snapshot_batch(inp, cfg, st, dest, meas, ref, x):
    """:func:`snapshot` of every run of a stacked batch, run r into row ``dest[r]`` of
    ``meas``, ``ref`` and ``x`` (a batch's groups write straight into batch order).

    One thread, ~0.15 µs a run: the rows' views are not reference counted and the scratch
    is one allocation (a call of :func:`snapshot` a row, counting and copying, took 5 µs a
    run). Starting and joining a parallel region costs more than that on a busy machine."""
    _snapshot_rows(inp, cfg, st, dest, meas, ref, x,
                   np.empty((dest.shape[0], N_SNAP_WORK)))
