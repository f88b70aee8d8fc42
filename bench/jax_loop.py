"""The seed's computed-torque closed loop written in JAX (RK4, vmap over runs): the peer
that bench_kernel and bench_peers time auvtrack against."""
from __future__ import annotations

import sys


def jax_loop(n_runs: int, n_steps: int, dt: float):
    """The closed loop in JAX: returns a jitted function of the initial headings."""
    try:
        import jax
    except ModuleNotFoundError:
        sys.exit("bench_peers needs jax: pip install 'auvtrack[bench]'")
    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    from auvtrack.model.vehicle import Coefficients

    c = Coefficients()
    mats = c.model_matrices()
    (a11, a12), (a21, a22) = mats["a"]
    (b11, b12), (b21, b22) = mats["b"]
    u, lam = c.u, 5.0
    det = (b11 * b22 - b21 * b12) * u * u

    def rhs(t, s):
        y, psi, v, r = s[1], s[2], s[3], s[4]
        yd, yd1, yd2 = 2 * jnp.sin(t), 2 * jnp.cos(t), -2 * jnp.sin(t)
        pd, pd1, pd2 = jnp.cos(2 * t), -2 * jnp.sin(2 * t), -4 * jnp.cos(2 * t)
        cp, sp = jnp.cos(psi), jnp.sin(psi)
        ydot = u * sp + v * cp
        ey, eyd, ep, epd = y - yd, ydot - yd1, psi - pd, r - pd1
        mu = yd2 - 2 * lam * eyd - lam * lam * ey
        nu = pd2 - 2 * lam * epd - lam * lam * ep
        a = (mu + v * r * sp) / cp - u * r - a11 * u * v - a12 * u * r
        b = nu - a21 * u * v - a22 * u * r
        ds, db = (b22 * a - b12 * b) / det, -(b21 * a - b11 * b) / det
        vdot = a11 * u * v + a12 * u * r + (b11 * ds + b12 * db) * u * u
        rdot = a21 * u * v + a22 * u * r + (b21 * ds + b22 * db) * u * u
        return jnp.stack([u * cp - v * sp, ydot, r, vdot, rdot])

    def run(psi0):
        s0 = jnp.stack([0.0, 0.0, psi0, 0.0, 0.0])

        def step(s, i):
            t = i * dt
            k1 = rhs(t, s)
            k2 = rhs(t + dt / 2, s + dt / 2 * k1)
            k3 = rhs(t + dt / 2, s + dt / 2 * k2)
            k4 = rhs(t + dt, s + dt * k3)
            return s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), None

        s, _ = jax.lax.scan(step, s0, jnp.arange(n_steps, dtype=jnp.float64))
        return s

    return jax.jit(jax.vmap(run))
