"""A constrained nonlinear MPC baseline (CasADi + IPOPT): what a user would otherwise reach
for when the seed's laws saturate the rudders.

At every control instant t_k the controller solves, by multiple shooting over N intervals
of the control period h (RK4 with ``substeps`` steps per interval on the design model,
Eqs. 21-25, drag neglected as in §3.1),

    min  Σ_{j=1..N} w_y (y_j - y_d(t_k + jh))² + w_ψ (ψ_j - ψ_d(t_k + jh))²
         + Σ_{j=0..N-1} w_δ |δ_j / δ_max|² + w_Δ |(δ_j - δ_{j-1}) / δ_max|²
         (the last interval's tracking terms times ``terminal_weight``)
    s.t. |δ_j| ≤ δ_max,  |δ_j - δ_{j-1}| ≤ rate · h (when the rudders are rate limited),
         δ_{-1} the command applied last,

and applies δ_0 over [t_k, t_k + h). The previous solution, shifted by one interval, is
the next initial guess (primal and dual warm start). A solve that IPOPT does not report as
solved ends the run with verdict ``solver-failed``: the command is never silently held.

Needs the ``nmpc`` extra (``pip install 'auvtrack[nmpc]'``).
"""
from __future__ import annotations

import contextlib
import math
import signal
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from auvtrack.schema import ConfigError, check, positive
from auvtrack.model.vehicle import Coefficients

SOLVED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
NO_LIMIT_SCALE_DEG = 30.0  # rudder normalisation when the rudders are unlimited
# |λ| h of an RK4 step at most this: the left half-disc of that radius lies inside RK4's
# stability region (its boundary comes nearest the origin at 2.61), so the prediction of
# every damped mode decays as the model's does instead of growing to inf and NaN
RK4_STABLE_RADIUS = 2.6


def _casadi():
    try:
        import casadi
    except ImportError:
        raise ConfigError("the NMPC baseline needs CasADi: pip install 'auvtrack[nmpc]'") \
            from None
    return casadi


@dataclass(frozen=True)
class NMPC:
    """NMPC configuration (``[controller] kind = "nmpc"`` in a scenario file): horizon in
    control intervals, the control period (T), the weights of the cost above (y in L, ψ in
    rad, rudders relative to the limit) and IPOPT's iteration cap and tolerance."""

    horizon_steps: int = 20
    control_period: float = 0.1
    weight_y: float = 100.0
    weight_psi: float = 10.0
    weight_rudder: float = 0.01
    weight_rate: float = 0.1
    terminal_weight: float = 10.0
    substeps: int = 2
    max_iter: int = 200
    tol: float = 1e-8
    design: Coefficients = field(default_factory=Coefficients)

    def __post_init__(self):
        check(1 <= self.horizon_steps <= 500, "horizon_steps must be between 1 and 500")
        positive("control_period", self.control_period)
        for name in ("weight_y", "weight_psi", "weight_rudder", "weight_rate",
                     "terminal_weight"):
            check(getattr(self, name) >= 0 and math.isfinite(getattr(self, name)),
                  f"{name} must be a non-negative number")
        check(1 <= self.substeps <= 50, "substeps must be between 1 and 50")
        check(1 <= self.max_iter <= 10000, "max_iter must be between 1 and 10000")
        positive("tol", self.tol)
        self._check_prediction_step()

    def _check_prediction_step(self) -> None:
        """The RK4 step of the prediction resolves the design model's fastest sway/yaw mode
        (eigenvalues of u a, Eqs. 21-22): a longer one predicts states that grow to inf."""
        step = self.control_period / self.substeps
        rate = float(np.max(np.abs(np.linalg.eigvals(
            self.design.u * np.asarray(self.design.model_matrices()["a"])))))
        longest = RK4_STABLE_RADIUS / rate if rate > 0 else math.inf
        check(step <= longest, f"control_period / substeps = {step:.4g} T is too long an RK4 "
              f"step for the prediction: the design model's fastest mode ({rate:.3g} /T) "
              f"allows at most {longest:.3g} T; use a shorter control_period or more "
              "substeps (at most 50)")


@dataclass(frozen=True)
class Plan:
    """One solve: planned rudders (N, 2) in deg, predicted states (N+1, 4) [y L, ψ rad,
    v U, r rad/T], IPOPT's status, iterations and wall time (s)."""

    t_T: float
    inputs_deg: np.ndarray
    states: np.ndarray
    status: str
    success: bool
    iterations: int
    solve_time_s: float


class NMPCController:
    """The standalone controller: ``reset()``, then ``solve(t, state, reference_preview)``
    once per control instant. ``limit_deg`` may be inf; ``rate_limit_deg_per_T`` 0 = none."""

    def __init__(self, config: NMPC, limit_deg: float, rate_limit_deg_per_T: float = 0.0):
        ca = _casadi()
        self.config = config
        self.limit_deg = float(limit_deg)
        self.rate_limit = float(rate_limit_deg_per_T)
        n, h = config.horizon_steps, config.control_period
        scale = self.limit_deg if math.isfinite(self.limit_deg) else NO_LIMIT_SCALE_DEG
        mats = config.design.model_matrices()
        (a11, a12), (a21, a22) = mats["a"]
        (b11, b12), (b21, b22) = mats["b"]
        u = config.design.u

        def f(x, d):  # Eqs. (21)-(23), (25); x = [y, ψ, v, r]
            y, psi, v, r = x[0], x[1], x[2], x[3]
            return ca.vertcat(u * ca.sin(psi) + v * ca.cos(psi), r,
                              a11 * u * v + a12 * u * r + (b11 * d[0] + b12 * d[1]) * u * u,
                              a21 * u * v + a22 * u * r + (b21 * d[0] + b22 * d[1]) * u * u)

        xs, ds = ca.SX.sym("x", 4), ca.SX.sym("d", 2)
        step, xk = h / config.substeps, xs
        for _ in range(config.substeps):
            k1 = f(xk, ds)
            k2 = f(xk + step / 2 * k1, ds)
            k3 = f(xk + step / 2 * k2, ds)
            k4 = f(xk + step * k3, ds)
            xk = xk + step / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        F = ca.Function("F", [xs, ds], [xk])

        X, U = ca.SX.sym("X", 4, n + 1), ca.SX.sym("U", 2, n)
        x0, yref, pref, uprev = (ca.SX.sym("x0", 4), ca.SX.sym("yref", n + 1),
                                 ca.SX.sym("pref", n + 1), ca.SX.sym("uprev", 2))
        cost, g = 0, [X[:, 0] - x0]
        prev = uprev
        for j in range(n):
            g.append(X[:, j + 1] - F(X[:, j], U[:, j]))
            w = config.terminal_weight if j == n - 1 else 1.0
            cost += w * (config.weight_y * (X[0, j + 1] - yref[j + 1]) ** 2
                         + config.weight_psi * (X[1, j + 1] - pref[j + 1]) ** 2)
            cost += config.weight_rudder * ca.sumsqr(U[:, j] / scale)
            cost += config.weight_rate * ca.sumsqr((U[:, j] - prev) / scale)
            if self.rate_limit > 0:
                g.append(U[:, j] - prev)
            prev = U[:, j]
        n_dyn = 4 * (n + 1)
        n_rate = 2 * n if self.rate_limit > 0 else 0
        self._n, self._nx = n, 4 * (n + 1)
        w_all = ca.vertcat(ca.vec(X), ca.vec(U))
        nlp = {"x": w_all, "f": cost, "g": ca.vertcat(*g),
               "p": ca.vertcat(x0, yref, pref, uprev)}
        opts = {"print_time": False, "show_eval_warnings": False,  # a NaN is a failed solve
                "ipopt.print_level": 0, "ipopt.sb": "yes",
                "ipopt.max_iter": config.max_iter, "ipopt.tol": config.tol,
                "ipopt.constr_viol_tol": 1e-9, "ipopt.bound_relax_factor": 0.0,
                "ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-3}
        self._solver = ca.nlpsol("nmpc", "ipopt", nlp, opts)
        big = 1e20
        lim = self.limit_deg if math.isfinite(self.limit_deg) else big
        self._lbx = np.concatenate([np.full(self._nx, -big), np.full(2 * n, -lim)])
        self._ubx = np.concatenate([np.full(self._nx, big), np.full(2 * n, lim)])
        r = self.rate_limit * h
        self._lbg = np.concatenate([np.zeros(n_dyn), np.full(n_rate, -r)])
        self._ubg = np.concatenate([np.zeros(n_dyn), np.full(n_rate, r)])
        self._ng = n_dyn + n_rate
        self.reset()

    def reset(self) -> None:
        """Forget the warm start and the last applied command (a new run)."""
        self._guess = None
        self._lam_x = self._lam_g = None
        self.last_command_deg = np.zeros(2)

    def _initial_guess(self, x0: np.ndarray) -> np.ndarray:
        n = self._n
        if self._guess is None:
            return np.concatenate([np.tile(x0, n + 1), np.zeros(2 * n)])
        X = self._guess[:self._nx].reshape(n + 1, 4)
        U = self._guess[self._nx:].reshape(n, 2)
        X = np.vstack([x0, X[2:], X[-1:]])
        U = np.vstack([U[1:], U[-1:]])
        return np.concatenate([X.ravel(), U.ravel()])

    def solve(self, t_T: float, state: np.ndarray, y_ref: np.ndarray,
              psi_ref: np.ndarray) -> Plan:
        """Solve at time t for the measured ``state`` [y L, ψ rad, v U, r rad/T] and the
        reference preview at t + j h, j = 0..N (L, rad); on success the first planned
        input becomes ``last_command_deg``."""
        state = np.asarray(state, dtype=float)
        p = np.concatenate([state, y_ref, psi_ref, self.last_command_deg])
        args = dict(x0=self._initial_guess(state), p=p, lbx=self._lbx, ubx=self._ubx,
                    lbg=self._lbg, ubg=self._ubg)
        if self._lam_x is not None:
            args.update(lam_x0=self._lam_x, lam_g0=self._lam_g)
        t0 = time.perf_counter()
        sol = self._solver(**args)
        elapsed = time.perf_counter() - t0
        stats = self._solver.stats()
        status = str(stats.get("return_status", "unknown"))
        w = np.asarray(sol["x"]).ravel()
        inputs = w[self._nx:].reshape(self._n, 2)
        success = status in SOLVED and bool(np.all(np.isfinite(w)))
        if success:
            self._guess = w
            self._lam_x = np.asarray(sol["lam_x"]).ravel()
            self._lam_g = np.asarray(sol["lam_g"]).ravel()
            self.last_command_deg = inputs[0].copy()
        return Plan(float(t_T), inputs, w[:self._nx].reshape(self._n + 1, 4), status, success,
                    int(stats.get("iter_count", -1)), elapsed)


# --- closed loop -----------------------------------------------------------------------

class NMPCSolveFailed(RuntimeError):
    """A solve IPOPT did not report as solved (raised by :class:`NMPCLaw`)."""

    def __init__(self, plan: Plan):
        self.plan = plan
        super().__init__(f"IPOPT returned {plan.status} at t = {plan.t_T:.4g} T after "
                         f"{plan.iterations} iterations")


class NMPCLaw:
    """The NMPC as a plain-Python law for :func:`auvtrack.engine.python_loop.simulate_python`
    (``reset(scenario)``, then ``law(t, measurement, reference, actuators)``): the reference
    preview comes from ``reference.at``, the previous input of the rate constraint is the
    rudders' position. A failed solve raises :class:`NMPCSolveFailed` (never a held
    command); :func:`auvtrack.engine.nmpc_loop.run_nmpc` turns it into the verdict ``solver-failed``."""

    def __init__(self, config: NMPC):
        self.config = config
        self.controller = None
        self.plans: list[Plan] = []

    def reset(self, scenario) -> None:
        r = scenario.rudders
        self.controller = NMPCController(self.config, r.limit_deg, r.rate_limit_deg_per_T)
        self.plans = []

    def __call__(self, t_T, measurement, reference, actuators):
        c = self.config
        x = np.array([measurement.y_L, measurement.psi_rad, measurement.v_U,
                      measurement.r_rad_per_T])
        ahead = reference.at(t_T + c.control_period * np.arange(c.horizon_steps + 1))
        self.controller.last_command_deg = np.array([actuators.delta_s_deg,
                                                     actuators.delta_b_deg])
        with deferred_interrupt() as interrupted:
            plan = self.controller.solve(t_T, x, np.asarray(ahead.y_d_L),
                                         np.asarray(ahead.psi_d_rad))
        if interrupted():
            raise KeyboardInterrupt
        self.plans.append(plan)
        if not plan.success:
            raise NMPCSolveFailed(plan)
        return tuple(plan.inputs_deg[0])


@contextlib.contextmanager
def deferred_interrupt():
    """Ctrl-C during a solve is raised as KeyboardInterrupt after it, not turned by CasADi
    into a failed solve (IPOPT would report NonIpopt_Exception_Thrown). ``pending()``
    tells whether one arrived; the caller raises."""
    hit = []
    if threading.current_thread() is not threading.main_thread():
        yield lambda: False
        return
    old = signal.signal(signal.SIGINT, lambda *_: hit.append(True))
    try:
        yield lambda: bool(hit)
    finally:
        signal.signal(signal.SIGINT, old)


def preview(packed, t_T: float, n: int, h: float) -> tuple[np.ndarray, np.ndarray]:
    from auvtrack.model.shaping import evaluate_packed

    q = evaluate_packed(packed, t_T + h * np.arange(n + 1))
    return q[0], q[3]
