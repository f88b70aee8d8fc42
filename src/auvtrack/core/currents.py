"""Ocean current in the horizontal plane: constant, or first-order Gauss-Markov speed and
direction, on plain floats and arrays.

The current is the water's velocity over ground in the earth frame, V_c (cos β, sin β)
(x north, y east; β the direction the water flows toward), in units of U. Speed and
direction are each a stationary Ornstein-Uhlenbeck (first-order Gauss-Markov) process
dX = -(X - μ)/τ dt + σ √(2/τ) dW, updated exactly once per step,

    X_{k+1} = μ + (X_k - μ) e^{-dt/τ} + σ √(1 - e^{-2 dt/τ}) ξ_{k+1},

and held over the step's RK4 stages (never white noise inside RK4). X_0 is drawn from the
stationary law N(μ, σ²). ξ_k is the counter-based draw of ``core.rng`` at (seed, run,
k, channel), so the same run gets the same current on any worker. The speed is the signed
magnitude: a sample below zero flows toward β + 180°.
"""
import numpy as np

from auvtrack.core import jit
from auvtrack.core.rng import gaussian

# Parameter vector layout.
CUR_SPEED, CUR_DIR, CUR_SPEED_STD, CUR_SPEED_TAU, CUR_DIR_STD, CUR_DIR_TAU, CUR_GROUND_V = range(7)
N_CURRENT = 7
# State layout: speed (U), direction (rad), the step the state belongs to (-1: not drawn yet).
CS_SPEED, CS_DIR, CS_STEP = range(3)
N_CURRENT_STATE = 3
CH_SPEED, CH_DIR = 64, 65  # draw channels, apart from the sensor-noise channels


@jit(inline="always")
def ou_step(x, mean, std, tau, dt, xi):
    """Exact transition of the stationary OU process over dt."""
    a = np.exp(-dt / tau)
    return mean + (x - mean) * a + std * np.sqrt(1.0 - a * a) * xi


@jit(inline="always")
def current_active(cur):
    return cur[CUR_SPEED] != 0.0 or cur[CUR_SPEED_STD] != 0.0


@jit(inline="always")
def current_at(cur, seed, run, step, dt, state):
    """The current (Vx, Vy) over step ``step`` (earth frame, U), advancing ``state`` to it.

    Idempotent: asking again for the same step returns the same value, so a step evaluated
    twice (the end of a piece) draws nothing twice.
    """
    if state[CS_STEP] < 0.0:
        state[CS_SPEED] = cur[CUR_SPEED]
        state[CS_DIR] = cur[CUR_DIR]
        if cur[CUR_SPEED_STD] > 0.0:
            state[CS_SPEED] += cur[CUR_SPEED_STD] * gaussian(seed, run, 0, CH_SPEED)
        if cur[CUR_DIR_STD] > 0.0:
            state[CS_DIR] += cur[CUR_DIR_STD] * gaussian(seed, run, 0, CH_DIR)
        state[CS_STEP] = 0.0
    while state[CS_STEP] < step:
        k = int(state[CS_STEP]) + 1
        if cur[CUR_SPEED_STD] > 0.0:
            state[CS_SPEED] = ou_step(state[CS_SPEED], cur[CUR_SPEED], cur[CUR_SPEED_STD],
                                      cur[CUR_SPEED_TAU], dt, gaussian(seed, run, k, CH_SPEED))
        if cur[CUR_DIR_STD] > 0.0:
            state[CS_DIR] = ou_step(state[CS_DIR], cur[CUR_DIR], cur[CUR_DIR_STD],
                                    cur[CUR_DIR_TAU], dt, gaussian(seed, run, k, CH_DIR))
        state[CS_STEP] = float(k)
    return state[CS_SPEED] * np.cos(state[CS_DIR]), state[CS_SPEED] * np.sin(state[CS_DIR])


@jit
def current_path(cur, seed, run, dt, out):
    """Speed and direction at steps 0 … n-1 into ``out`` (n, 2), as a run draws them."""
    state = np.full(N_CURRENT_STATE, -1.0)
    for i in range(out.shape[0]):
        current_at(cur, seed, run, i, dt, state)
        out[i, 0] = state[CS_SPEED]
        out[i, 1] = state[CS_DIR]


@jit(inline="always")
def body_sway_of_current(cx, cy, cos_psi, sin_psi):
    """The current's component along the body's sway axis: v_c = -Vx sin ψ + Vy cos ψ."""
    return -cx * sin_psi + cy * cos_psi
