"""Grey-box identification of a vehicle's derivatives from trial logs (output error).

The model is the base vehicle's Eqs. (19)-(25) with the named derivatives free and every
other number fixed (mass, inertia and added mass usually come from geometry). Each log's
rudders are replayed through the plant (:mod:`auvtrack.identify.replay`) from an initial
state that is estimated with the derivatives (x0, y0, ψ0, v0, r0 of each log, as far as they
reach a logged output), and ``scipy.optimize.least_squares`` minimizes the weighted output
errors Σ ((y_meas - y_sim)/σ)² over all logs together.

* Start: an equation-error regression, Eqs. (19)-(20) written linear in the derivatives,
  with v̇, ṙ from smoothed logs (sway from x, y when v is not logged).
* Weights: the stated sensor noise σ of a column, or σ estimated from that column's
  residuals (the fit is repeated with the new weights until they settle).
* Uncertainty: covariance s² (JᵀJ)⁻¹ at the estimate (J the weighted Jacobian, s² the
  residual variance per degree of freedom), the initial states marginalized; 95 % intervals
  ±1.96 standard errors; correlations; the condition number of the Fisher information with
  each derivative scaled by its size.
* A derivative the logs do not determine (its relative standard error above
  :data:`MAX_RELATIVE_SE`, or in a direction the logs do not see at all) is reported as not
  identifiable and held at the base value, and the others are fitted again: such a number is
  never given as an estimate.
"""
from __future__ import annotations

import dataclasses
import datetime
import math
from dataclasses import dataclass, field

import numpy as np

from auvtrack.schema import ConfigError
from auvtrack.identify.logs import OUTPUTS, UNIT_NAMES, Log, factor
from auvtrack.identify.replay import replay
from auvtrack.model.vehicle import COEFFICIENT_NAMES, RUDDER_DERIVATIVES, Coefficients, Vehicle

DAMPING = ("Y_v", "Y_r", "N_v", "N_r")
FREEABLE = tuple(n for n in COEFFICIENT_NAMES if n[0] in "YN")
MAX_DT = 0.01            # T: largest RK4 step between two samples
MAX_RELATIVE_SE = 0.25   # a standard error above this share of the value: not identifiable
NULL_RATIO = 1e-7        # singular value / largest of the scaled Jacobian: a blind direction
CORRELATED = 0.95        # |correlation| above which two derivatives are hard to tell apart
Z95 = 1.959963984540054
FD_STEP = 1e-6           # forward-difference step in scaled parameters
NOISE_ROUNDS = 4
# Scale of each initial state in the fit (x, y [L], ψ [rad], v [U], r [rad/T]).
_STATE_SCALE = np.array([1e-2, 1e-2, 1e-3, 1e-3, 1e-3])


def default_free(vehicle: Vehicle) -> tuple[str, ...]:
    """The damping and rudder derivatives the vehicle has (the bow ones only with a bow
    rudder)."""
    rudder = ("Y_delta_s", "N_delta_s") if vehicle.rudders == "stern" else RUDDER_DERIVATIVES
    return DAMPING + tuple(n for n in RUDDER_DERIVATIVES if n in rudder)


def parse_free(text, vehicle: Vehicle) -> tuple[str, ...]:
    """``"Y_v,N_r"`` (or a list) → names, checked; None → :func:`default_free`."""
    if text is None:
        return default_free(vehicle)
    names = [n.strip() for n in (text.split(",") if isinstance(text, str) else text)
             if n.strip()]
    if not names:
        raise ConfigError("--free: no derivative named")
    for n in names:
        if n not in FREEABLE:
            raise ConfigError(f"--free {n}: not a derivative of the vehicle file (free any of "
                              f"{', '.join(FREEABLE)})")
        if vehicle.rudders == "stern" and n in ("Y_delta_b", "N_delta_b"):
            raise ConfigError(f"--free {n}: vehicle {vehicle.name!r} has a single stern rudder")
    if len(set(names)) != len(names):
        raise ConfigError("--free: a derivative is named twice")
    return tuple(names)


def parse_noise(text) -> dict[str, float]:
    """``"psi_deg=0.2,r_deg_per_s=0.05"`` (or a list of such) → {column name: σ}."""
    out = {}
    items = [text] if isinstance(text, str) else list(text or ())
    for item in items:
        for part in item.split(","):
            if not part.strip():
                continue
            name, sep, value = part.partition("=")
            name = name.strip()
            if not sep or name not in UNIT_NAMES or UNIT_NAMES[name][0] not in OUTPUTS:
                raise ConfigError(f"--noise {part.strip()}: expected NAME=STD with NAME an "
                                  "output column (psi_deg, r_deg_per_s, v_m_per_s, x_m, ...)")
            try:
                std = float(value)
            except ValueError:
                raise ConfigError(f"--noise {part.strip()}: {value.strip()!r} is not a "
                                  "number") from None
            if not (std > 0 and math.isfinite(std)):
                raise ConfigError(f"--noise {part.strip()}: the standard deviation must be a "
                                  "finite number > 0")
            out[name] = std
    return out


@dataclass
class ExperimentFit:
    """One log at the estimate: measured and simulated outputs (the log's units), the
    estimated initial state (normalized: x, y [L], ψ [rad], v [U], r [rad/T]), the noise σ
    used per column (the log's units) and whether it was stated or estimated."""

    log: Log
    t_T: np.ndarray
    measured: dict[str, np.ndarray]
    simulated: dict[str, np.ndarray]
    initial_state: np.ndarray
    noise: dict[str, float]
    noise_source: dict[str, str]

    @property
    def residual_rms(self) -> dict[str, float]:
        return {self.log.columns[q]: float(np.sqrt(np.mean((self.measured[q]
                                                           - self.simulated[q]) ** 2)))
                for q in self.measured}


@dataclass
class IdentificationResult:
    """What :func:`identify_vehicle` found. Coefficient values are in the vehicle file's
    units (normalized; rudder derivatives per the file's ``rudder_unit``). A derivative that
    the logs do not identify keeps the base value and has no standard error (None)."""

    vehicle: Vehicle                 # the base vehicle with the estimates
    base: Vehicle
    free: tuple[str, ...]
    estimates: dict[str, float]
    standard_errors: dict[str, float | None]
    ci95: dict[str, list[float] | None]
    correlation_names: tuple[str, ...]
    correlation: np.ndarray
    covariance: np.ndarray           # of correlation_names, file units
    condition_number: float | None
    identifiable: dict[str, bool]
    reasons: dict[str, str]          # why a derivative is not identifiable
    verdict: str
    experiments: list[ExperimentFit]
    start: dict[str, float]          # the equation-error start
    cost: float
    iterations: int
    degrees_of_freedom: int
    date: str = field(default_factory=lambda: datetime.datetime.now(
        datetime.timezone.utc).replace(microsecond=0).isoformat())

    @property
    def identified(self) -> tuple[str, ...]:
        return tuple(n for n in self.free if self.identifiable[n])

    def record(self) -> dict:
        """identification.json's content (units in the names; null: not determined)."""
        from auvtrack.config.provenance import provenance

        return {
            "vehicle": self.vehicle.name, "base_vehicle": self.base.name,
            "units": (f"coefficients in the vehicle file's normalized units, rudder "
                      f"derivatives per {self.base.rudder_unit}"),
            "method": METHOD, "free": list(self.free),
            "estimates": self.estimates, "standard_errors": self.standard_errors,
            "relative_standard_errors": {
                n: (None if self.standard_errors[n] is None
                    else self.standard_errors[n] / max(abs(self.estimates[n]), 1e-300))
                for n in self.free},
            "ci95": self.ci95,
            "correlation": {"names": list(self.correlation_names),
                            "matrix": self.correlation.tolist()},
            "covariance": {"names": list(self.correlation_names),
                           "matrix": self.covariance.tolist()},
            "condition_number": self.condition_number,
            "identifiable": self.identifiable,
            "not_identifiable_because": self.reasons,
            "verdict": self.verdict,
            "equation_error_start": self.start,
            "residual_rms": {e.log.name: e.residual_rms for e in self.experiments},
            "noise_std": {e.log.name: {e.log.columns[q]: {"std": e.noise[q],
                                                          "source": e.noise_source[q]}
                                       for q in e.measured} for e in self.experiments},
            "initial_states": {e.log.name: dict(zip(
                ("x_L", "y_L", "psi_deg", "v_U", "r_deg_per_T"),
                (float(e.initial_state[0]), float(e.initial_state[1]),
                 math.degrees(e.initial_state[2]), float(e.initial_state[3]),
                 math.degrees(e.initial_state[4])))) for e in self.experiments},
            "logs": [{"file": e.log.name, "sha256": e.log.sha256, "samples": e.log.samples,
                      "duration_T": e.log.duration_T,
                      "columns": [e.log.columns[q] for q in e.log.channels]}
                     for e in self.experiments],
            "cost": self.cost, "iterations": self.iterations,
            "degrees_of_freedom": self.degrees_of_freedom, "date": self.date,
            "provenance": provenance(),
        }


METHOD = ("grey-box output error: scipy.optimize.least_squares on the base vehicle's "
          "Eqs. (19)-(25) with the logged rudders replayed (RK4), started from an "
          "equation-error regression; covariance s^2 (J^T J)^-1 at the estimate")


# --- the model as a function of the free parameters ---------------------------------------

class _Problem:
    """The stacked parameter vector p = [free derivatives (file units), the initial states
    each log estimates] and its scaled form z = p / scale; residuals and Jacobian."""

    def __init__(self, base: Vehicle, free, logs: list[Log], noise: list[dict]):
        self.base, self.free, self.logs = base, tuple(free), logs
        self.coeff0 = base.coefficients.as_array()
        self.index = [COEFFICIENT_NAMES.index(n) for n in self.free]
        per_deg = math.pi / 180.0 if base.rudder_unit == "rad" else 1.0
        self.to_kernel = np.array([per_deg if n in RUDDER_DERIVATIVES else 1.0
                                   for n in self.free])
        self.xi, self.w = base.drag.quadrature()
        values = np.array([getattr(base.coefficients, n) for n in self.free])
        floor = 1e-3 * max(np.max(np.abs(values)), 1e-12) if len(values) else 1.0
        self.coef_scale = np.maximum(np.abs(values), floor)
        self.states, self.x0_guess, self.slots = [], [], []
        offset = len(self.free)
        for log in logs:
            est = [k for k, q in enumerate(OUTPUTS) if _reaches(q, log.channels)]
            self.states.append(est)
            self.x0_guess.append(initial_guess(log))
            self.slots.append(list(range(offset, offset + len(est))))
            offset += len(est)
        self.n = offset
        self.scale = np.concatenate([self.coef_scale] + [_STATE_SCALE[s] for s in self.states])
        self.sigma = noise  # per log: {quantity: σ (normalized)}

    def p0(self, coefficients: dict[str, float]) -> np.ndarray:
        return np.concatenate([[coefficients[n] for n in self.free]]
                              + [g[s] for g, s in zip(self.x0_guess, self.states)])

    def kernel_coefficients(self, P: np.ndarray) -> np.ndarray:
        """(k, N_COEFF) kernel vectors of the rows of P (k, n)."""
        c = np.tile(self.coeff0, (P.shape[0], 1))
        c[:, self.index] = P[:, :len(self.free)] * self.to_kernel
        return c

    def initial(self, P: np.ndarray, i: int) -> np.ndarray:
        x0 = np.tile(self.x0_guess[i], (P.shape[0], 1))
        x0[:, self.states[i]] = P[:, self.slots[i]]
        return x0

    def simulate(self, P: np.ndarray, i: int) -> np.ndarray:
        log = self.logs[i]
        with np.errstate(all="ignore"):
            return replay(self.kernel_coefficients(P), self.xi, self.w, self.initial(P, i),
                          log.t_T, log.stern_deg, log.bow_deg, MAX_DT)

    def weighted(self, sim: np.ndarray, i: int) -> np.ndarray:
        """(k, n_samples · n_channels) weighted residuals of runs ``sim`` (k, n, 5) of log i."""
        log = self.logs[i]
        parts = [(log.outputs[q][None, :] - sim[:, :, OUTPUTS.index(q)]) / self.sigma[i][q]
                 for q in log.channels]
        r = np.concatenate(parts, axis=1)
        return np.where(np.isfinite(r), r, 1e6)

    def residuals(self, z: np.ndarray) -> np.ndarray:
        P = (z * self.scale)[None, :]
        return np.concatenate([self.weighted(self.simulate(P, i), i)[0]
                               for i in range(len(self.logs))])

    def jacobian(self, z: np.ndarray) -> np.ndarray:
        """d residuals / dz by forward differences; each log's runs (the point and its
        neighbours in the derivatives and in its own initial states) in one compiled call."""
        blocks = []
        for i in range(len(self.logs)):
            cols = list(range(len(self.free))) + self.slots[i]
            Z = np.tile(z, (len(cols) + 1, 1))
            Z[np.arange(1, len(cols) + 1), cols] += FD_STEP
            r = self.weighted(self.simulate(Z * self.scale, i), i)
            J = np.zeros((r.shape[1], self.n))
            J[:, cols] = ((r[1:] - r[0]) / FD_STEP).T
            blocks.append(J)
        return np.vstack(blocks)


def _reaches(q: str, channels) -> bool:
    """Whether the initial value of state q reaches a logged output (x0, y0 reach only
    themselves; ψ0 reaches ψ, x, y; v0 and r0 reach everything but nothing without them)."""
    if q in ("x", "y"):
        return q in channels
    if q == "psi":
        return any(c in channels for c in ("psi", "x", "y"))
    return True


def _smooth(t: np.ndarray, y: np.ndarray, window_T: float, deriv: int = 0) -> np.ndarray:
    """Savitzky-Golay smoothing (or derivative) of y(t), on a uniform grid and back."""
    dt = float(np.median(np.diff(t)))
    grid = np.arange(t[0], t[-1] + 0.5 * dt, dt)
    yg = np.interp(grid, t, y)
    n = int(round(window_T / dt)) | 1
    n = max(5, min(n, (grid.size - 1) | 1 if grid.size % 2 == 0 else grid.size))
    if n > grid.size:
        n = grid.size if grid.size % 2 else grid.size - 1
    if n < 5:  # too few samples for a filter: plain differences
        out = yg if deriv == 0 else np.gradient(yg, dt) if deriv == 1 else \
            np.gradient(np.gradient(yg, dt), dt)
    else:
        out = _savgol(yg, n, 3, deriv, dt)
    return np.interp(t, grid, out)


def _savgol(y: np.ndarray, n: int, order: int, deriv: int, dt: float) -> np.ndarray:
    """Local cubic least squares over n (odd) samples: the value or derivative at each
    sample (the ends from the first and last windows' polynomials)."""
    half = n // 2
    s = np.arange(-half, half + 1, dtype=float)
    V = np.vander(s, order + 1, increasing=True)  # columns 1, s, s², s³
    fit = np.linalg.pinv(V)                        # rows: polynomial coefficients
    if y.size < n:
        raise ValueError("window longer than the signal")
    windows = np.lib.stride_tricks.sliding_window_view(y, n)  # (m, n)
    coef = windows @ fit.T                                     # (m, order + 1)

    def value(c, at):
        powers = np.arange(order + 1)
        if deriv:
            k = powers[deriv:]
            fac = np.array([math.factorial(p) / math.factorial(p - deriv) for p in k])
            return (c[..., deriv:] * fac * np.power.outer(at, k - deriv)).sum(-1) / dt ** deriv
        return (c * np.power.outer(at, powers)).sum(-1)

    out = np.empty_like(y)
    out[half:y.size - half] = value(coef, np.zeros(coef.shape[0]))
    out[:half] = value(coef[0], s[:half])
    out[y.size - half:] = value(coef[-1], s[half + 1:])
    return out


def initial_guess(log: Log) -> np.ndarray:
    """x0, y0, ψ0, v0, r0 from the log's first samples (smoothed), 0 where not logged."""
    x0 = np.zeros(5)
    t = log.t_T
    w = min(0.5, 0.2 * (t[-1] - t[0]))
    for k, q in enumerate(OUTPUTS):
        if q in log.outputs:
            x0[k] = _smooth(t, log.outputs[q], w)[0] if t.size >= 5 else log.outputs[q][0]
    if "r" not in log.outputs and "psi" in log.outputs and t.size >= 5:
        x0[4] = _smooth(t, log.outputs["psi"], w, 1)[0]
    return x0


def noise_guess(t: np.ndarray, y: np.ndarray) -> float:
    """σ of white noise on a smooth signal, from second differences (Var Δ² = 6 σ²)."""
    d2 = np.diff(y, 2)
    s = float(np.sqrt(np.mean(d2 ** 2) / 6.0)) if d2.size else 0.0
    return max(s, 1e-9 * (float(np.ptp(y)) + 1e-9))


# --- the equation-error start -------------------------------------------------------------

def equation_error(base: Vehicle, free, logs: list[Log]) -> dict[str, float]:
    """Derivatives from Eqs. (19)-(20) written linear in them:
    m v̇ + m x_G ṙ + m u r + d1 = Y_v̇ v̇ + Y_ṙ ṙ + Y_v u v + Y_r u r + Y_δs u² δs + Y_δb u² δb,
    m x_G v̇ + I_z ṙ + m x_G u r + d2 = the same with the N derivatives, with v, r, v̇, ṙ from
    the smoothed logs. Least squares for the change from the base values (a direction the
    logs do not excite keeps the base value); the base values for a log with no sway (v or
    x, y) nor yaw rate (r or ψ)."""
    c = base.coefficients
    values = {n: getattr(c, n) for n in COEFFICIENT_NAMES}
    start = {n: values[n] for n in free}
    per = math.pi / 180.0 if c.rudder_unit == "rad" else 1.0
    u = c.u
    xi, w = base.drag.quadrature()
    rows = {"Y": ([], []), "N": ([], [])}
    for log in logs:
        t = log.t_T
        if t.size < 7:
            continue
        win = min(0.4, 0.25 * (t[-1] - t[0]))
        if "r" in log.outputs:
            r = _smooth(t, log.outputs["r"], win)
            rd = _smooth(t, log.outputs["r"], win, 1)
        elif "psi" in log.outputs:
            r = _smooth(t, log.outputs["psi"], win, 1)
            rd = _smooth(t, log.outputs["psi"], win, 2)
        else:
            continue
        if "v" in log.outputs:
            v = _smooth(t, log.outputs["v"], win)
            vd = _smooth(t, log.outputs["v"], win, 1)
        elif "x" in log.outputs and "y" in log.outputs:
            psi = (_smooth(t, log.outputs["psi"], win) if "psi" in log.outputs
                   else np.cumsum(np.r_[0, np.diff(t)] * r))
            xd = _smooth(t, log.outputs["x"], win, 1)
            yd = _smooth(t, log.outputs["y"], win, 1)
            v = -xd * np.sin(psi) + yd * np.cos(psi)  # Eqs. (24)-(25) solved for v
            vd = np.gradient(v, t)
        else:
            continue
        d1, d2 = np.zeros_like(v), np.zeros_like(v)
        for q in range(xi.size):
            f = w[q] * (v + xi[q] * r) * np.abs(v + xi[q] * r)
            d1 += f
            d2 += f * xi[q]
        regressors = {"vdot": vd, "rdot": rd, "v": u * v, "r": u * r,
                      "delta_s": u * u * log.stern_deg * per, "delta_b": u * u * log.bow_deg * per}
        lhs = {"Y": values["m"] * vd + values["m"] * values["x_G"] * rd + values["m"] * u * r + d1,
               "N": values["m"] * values["x_G"] * vd + values["I_z"] * rd
               + values["m"] * values["x_G"] * u * r + d2}
        # drop the samples next to a rudder step (the smoothed derivatives are wrong there)
        step = np.abs(np.diff(log.stern_deg)) + np.abs(np.diff(log.bow_deg)) > 0
        keep = np.ones(t.size, bool)
        for i in np.flatnonzero(step):
            keep[np.abs(t - t[i + 1]) < win] = False
        for eq in ("Y", "N"):
            names = [f"{eq}_{k}" for k in regressors]
            terms = list(regressors.values())
            y = lhs[eq] - sum(values[nm] * g for nm, g in zip(names, terms))
            rows[eq][0].append(np.column_stack(terms)[keep])
            rows[eq][1].append(y[keep])
    for eq in ("Y", "N"):
        if not rows[eq][0]:
            continue
        A, y = np.vstack(rows[eq][0]), np.concatenate(rows[eq][1])
        all_names = [f"{eq}_{k}" for k in ("vdot", "rdot", "v", "r", "delta_s", "delta_b")]
        cols = [k for k, nm in enumerate(all_names) if nm in free]
        if not cols or not y.size:
            continue
        A = A[:, cols]
        norms = np.linalg.norm(A, axis=0)
        ok = norms > 1e-9 * max(norms.max(), 1e-300)
        if not ok.any():
            continue
        delta = np.linalg.lstsq(A[:, ok] / norms[ok], y, rcond=1e-8)[0] / norms[ok]
        for k, d in zip(np.array(cols)[ok], delta):
            start[all_names[k]] = values[all_names[k]] + float(d)
    return start


def _valid(base: Vehicle, values: dict[str, float]) -> bool:
    try:
        Coefficients(**{**dataclasses.asdict(base.coefficients), **values})
    except ValueError:
        return False
    return all(math.isfinite(v) for v in values.values())


# --- the fit ------------------------------------------------------------------------------

def _noise_tables(logs: list[Log], stated: dict[str, float], base: Vehicle):
    """Per log {quantity: σ normalized}, {quantity: "stated" | "estimated"}; a stated σ in
    any unit of the quantity applies to that quantity in every log."""
    L, T = base.length_m, base.time_unit_s
    by_quantity = {UNIT_NAMES[n][0]: s * factor(n, L, T) for n, s in stated.items()}
    unused = [n for n in stated if not any(UNIT_NAMES[n][0] in lg.outputs for lg in logs)]
    if unused:
        raise ConfigError(f"--noise {unused[0]}: no log has the "
                          f"{UNIT_NAMES[unused[0]][0]} output")
    sigma, source = [], []
    for log in logs:
        sigma.append({q: by_quantity.get(q, noise_guess(log.t_T, log.outputs[q]))
                      for q in log.channels})
        source.append({q: "stated" if q in by_quantity else "estimated" for q in log.channels})
    return sigma, source


def _solve(problem: _Problem, z0: np.ndarray, max_nfev: int):
    from scipy.optimize import least_squares

    return least_squares(problem.residuals, z0, jac=problem.jacobian, method="trf",
                         x_scale=1.0, ftol=1e-12, xtol=1e-12, gtol=1e-12, max_nfev=max_nfev)


def _fit(base, free, logs, sigma, source, start, max_nfev):
    """Output-error fit with the noise re-estimated from the residuals (the columns not
    stated) until the weights settle; returns (problem, solution, z)."""
    problem = _Problem(base, free, logs, sigma)
    z = problem.p0(start) / problem.scale
    sol = None
    for _ in range(NOISE_ROUNDS):
        sol = _solve(problem, z, max_nfev)
        z = sol.x
        changed = False
        P = (z * problem.scale)[None, :]
        for i, log in enumerate(logs):
            sim = problem.simulate(P, i)[0]
            for q in log.channels:
                if source[i][q] != "estimated":
                    continue
                rms = float(np.sqrt(np.mean((log.outputs[q] - sim[:, OUTPUTS.index(q)]) ** 2)))
                rms = max(rms, 1e-9 * (float(np.ptp(log.outputs[q])) + 1e-9))
                if abs(rms / sigma[i][q] - 1.0) > 0.02:
                    changed = True
                sigma[i][q] = rms
        if not changed:
            break
    return problem, sol, z


def _uncertainty(problem: _Problem, z: np.ndarray, J: np.ndarray, res: np.ndarray):
    """(covariance of the free derivatives in file units, s², dof, singular values of the
    relative Fisher information's square root, right singular vectors), the logs' initial
    states marginalized."""
    N, P = J.shape
    dof = max(N - P, 1)
    s2 = float(res @ res) / dof
    cov, S, Vt, good = information_covariance(problem, J)
    return cov * s2, s2, dof, S, Vt, good


def marginal_jacobian(problem: _Problem, J: np.ndarray) -> np.ndarray:
    """The weighted Jacobian's derivative columns with the initial states' directions
    projected out: (Jcᵀ Jc) is the Fisher information of the derivatives (scaled by
    coef_scale) with the initial states marginalized (their Schur complement)."""
    k = len(problem.free)
    Jc, Js = J[:, :k], J[:, k:]
    if Js.shape[1]:
        Q, _ = np.linalg.qr(Js)
        Jc = Jc - Q @ (Q.T @ Jc)
    return Jc


def information_covariance(problem: _Problem, J: np.ndarray):
    """(covariance of the free derivatives in file units for unit weighted noise, singular
    values of the marginal Jacobian, its right singular vectors, which are not blind): the
    pseudo-inverse of the Fisher information JᵀJ, the blind directions left out."""
    Jc = marginal_jacobian(problem, J)
    # z of a derivative is its value over coef_scale: Jc is already relative
    U, S, Vt = np.linalg.svd(Jc, full_matrices=False)
    good = S > NULL_RATIO * (S.max() if S.size else 0.0)
    inv = np.zeros_like(S)
    inv[good] = 1.0 / S[good] ** 2
    cov_z = (Vt.T * inv) @ Vt
    return cov_z * np.outer(problem.coef_scale, problem.coef_scale), S, Vt, good


def identify_vehicle(logs, vehicle="seed-physical", free=None, noise=None, columns=None,
                     max_nfev: int = 200) -> IdentificationResult:
    """Identify the ``free`` derivatives of ``vehicle`` (a library name, a file, or a
    :class:`Vehicle`) from ``logs`` (paths or :class:`Log` objects), all fitted together.

    ``free``: names (or "Y_v,N_r"), default :func:`default_free`; ``noise``: stated sensor
    noise {column name: σ in its unit} (e.g. {"psi_deg": 0.2}), the rest estimated from the
    residuals; ``columns``: {recognized name: the logs' column}. Raises ConfigError (one
    line) on bad input."""
    from auvtrack.identify.logs import read_log
    from auvtrack.model.vehicle import load_vehicle

    base = vehicle if isinstance(vehicle, Vehicle) else load_vehicle(vehicle)
    free = parse_free(free, base)
    stated = noise if isinstance(noise, dict) else parse_noise(noise)
    if isinstance(logs, (str, Log)) or hasattr(logs, "__fspath__"):
        logs = [logs]
    logs = [lg if isinstance(lg, Log) else read_log(lg, base, columns) for lg in logs]
    if not logs:
        raise ConfigError("no log given")
    names = [lg.name for lg in logs]
    for i, n in enumerate(names):  # residuals and initial states are keyed by the log's name
        if names.count(n) > 1:
            logs[i] = dataclasses.replace(logs[i], name=f"{n}#{names[:i + 1].count(n)}")
    sigma, source = _noise_tables(logs, stated, base)
    n_data = sum(lg.samples * len(lg.channels) for lg in logs)
    n_par = len(free) + sum(sum(_reaches(q, lg.channels) for q in OUTPUTS) for lg in logs)
    if n_data <= n_par:
        raise ConfigError(f"the logs hold {n_data} measured values for {n_par} unknowns "
                          "(derivatives and initial states): longer logs are needed")
    base_values = {n: getattr(base.coefficients, n) for n in free}
    start = equation_error(base, free, logs)
    if not _valid(base, start):
        start = dict(base_values)
    # start from whichever of the regression and the base values fits the logs better
    probe = _Problem(base, free, logs, sigma)
    costs = []
    for cand in (start, base_values):
        r = probe.residuals(probe.p0(cand) / probe.scale)
        costs.append(float(r @ r))
    first = start if costs[0] <= costs[1] else base_values

    active = list(free)
    reasons: dict[str, str] = {}
    held = {}
    for _ in range(len(free) + 1):
        current = {n: first[n] for n in active}
        problem, sol, z = _fit(base, active, logs, [dict(s) for s in sigma], source, current,
                               max_nfev)
        J = problem.jacobian(z)
        res = problem.residuals(z)
        cov, s2, dof, S, Vt, good = _uncertainty(problem, z, J, res)
        values = z[:len(active)] * problem.coef_scale
        se = np.sqrt(np.clip(np.diag(cov), 0, None))
        blind = np.zeros(len(active), bool)
        for k in np.flatnonzero(~good):
            blind |= np.abs(Vt[k]) > 0.05
        magnitude = np.maximum(np.abs(values), np.abs([base_values[n] for n in active]))
        loose = se > MAX_RELATIVE_SE * magnitude
        drop = blind | loose
        if not drop.any() or drop.all():
            break
        for k in np.flatnonzero(drop):
            reasons[active[k]] = _reason(active, k, blind[k], se[k] / magnitude[k], Vt, good,
                                         logs, J, problem)
        held.update({active[k]: base_values[active[k]] for k in np.flatnonzero(drop)})
        active = [n for k, n in enumerate(active) if not drop[k]]
        first = {**first, **{n: float(v) for n, v in zip(problem.free, values)}}
    if drop.all():  # nothing these logs can identify
        for k in np.flatnonzero(drop):
            reasons[active[k]] = _reason(active, k, blind[k], se[k] / magnitude[k], Vt, good,
                                         logs, J, problem)
        held.update({n: base_values[n] for n in active})
        active_ok = []
    else:
        active_ok = list(active)

    estimates = {n: float(held.get(n, 0.0)) for n in free}
    std = {n: None for n in free}
    ci = {n: None for n in free}
    ident = {n: n in active_ok for n in free}
    idx = {n: k for k, n in enumerate(problem.free)}
    for n in active_ok:
        k = idx[n]
        estimates[n] = float(values[k])
        std[n] = float(se[k])
        ci[n] = [float(values[k] - Z95 * se[k]), float(values[k] + Z95 * se[k])]
    names_ok = tuple(active_ok)
    sub = [idx[n] for n in names_ok]
    cov_ok = cov[np.ix_(sub, sub)] if sub else np.zeros((0, 0))
    d = np.sqrt(np.diag(cov_ok)) if sub else np.zeros(0)
    corr = cov_ok / np.outer(d, d) if sub else np.zeros((0, 0))
    cond = None
    if sub:
        Sg = S[good]
        cond = float((Sg.max() / Sg.min()) ** 2) if Sg.size else None
    identified = base.coefficients.replace(**estimates)
    ident_vehicle = dataclasses.replace(base, coefficients=identified,
                                        name=f"{base.name}-identified")
    experiments = []
    P = (z * problem.scale)[None, :]
    for i, log in enumerate(logs):
        sim = problem.simulate(P, i)[0]
        fitted_sigma = problem.sigma[i]
        experiments.append(ExperimentFit(
            log=log, t_T=log.t_T,
            measured={q: log.outputs[q] * log.scale[q] for q in log.channels},
            simulated={q: sim[:, OUTPUTS.index(q)] * log.scale[q] for q in log.channels},
            initial_state=problem.initial(P, i)[0],
            noise={q: float(fitted_sigma[q] * log.scale[q]) for q in log.channels},
            noise_source=dict(source[i])))
    result = IdentificationResult(
        vehicle=ident_vehicle, base=base, free=free, estimates=estimates, standard_errors=std,
        ci95=ci, correlation_names=names_ok, correlation=corr, covariance=cov_ok,
        condition_number=cond, identifiable=ident, reasons=reasons, verdict="",
        experiments=experiments, start={n: float(start[n]) for n in free},
        cost=float(0.5 * res @ res), iterations=int(sol.nfev), degrees_of_freedom=int(dof))
    result.verdict = verdict(result, logs)
    return result


def _reason(names, k, blind, rel, Vt, good, logs, J, problem) -> str:
    n = names[k]
    if n.endswith("delta_b") and not any(np.any(lg.bow_deg != 0) for lg in logs):
        return "no log moves the bow rudder"
    if n.endswith("delta_s") and not any(np.any(lg.stern_deg != 0) for lg in logs):
        return "no log moves the stern rudder"
    if blind:
        partners = set()
        for j in np.flatnonzero(~good):
            partners |= {names[i] for i in np.flatnonzero(np.abs(Vt[j]) > 0.05) if i != k}
        if partners:
            return ("these logs see it only in a combination with " + ", ".join(sorted(partners))
                    + " (they cannot be told apart)")
        return "it does not change any logged output"
    return f"its standard error is {100 * rel:.3g} % of its value"


def verdict(result: IdentificationResult, logs: list[Log]) -> str:
    """Plain words: what the logs identify, what they cannot tell apart, which trial would."""
    parts = []
    ok = result.identified
    if ok:
        worst = max(ok, key=lambda n: result.standard_errors[n] / abs(result.estimates[n]))
        rel = result.standard_errors[worst] / abs(result.estimates[worst])
        parts.append(f"These logs identify {', '.join(ok)} (standard errors up to "
                     f"{100 * rel:.2g} % of the values, {worst}).")
    bad = [n for n in result.free if not result.identifiable[n]]
    if bad:
        groups: dict[str, list[str]] = {}
        for n in bad:
            why = result.reasons.get(n, "too uncertain")
            if why.startswith("these logs see it only"):
                why = "these logs see them only in combinations: they cannot be told apart"
            groups.setdefault(why, []).append(n)
        parts.append("They do not identify " + "; ".join(
            f"{', '.join(names)} ({why})" for why, names in groups.items())
            + f": held at {result.base.name}'s values.")
    names, C = result.correlation_names, result.correlation
    pairs = [(abs(C[i, j]), names[i], names[j]) for i in range(len(names))
             for j in range(i + 1, len(names)) if abs(C[i, j]) > CORRELATED]
    if pairs:
        parts.append("Hard to tell apart: " + ", ".join(
            f"{a} and {b} (correlation {c:.3f})" for c, a, b in sorted(pairs, reverse=True))
            + ".")
    hints = []
    if any(n.endswith("delta_b") for n in bad):
        hints.append("a zigzag or a PRBS with the bow rudder (auvtrack maneuver zigzag "
                     "--rudders bow)")
    if any(n.endswith("delta_s") for n in bad) and not any(np.any(lg.stern_deg != 0)
                                                           for lg in logs):
        hints.append("a trial moving the stern rudder")
    sway_logged = any("v" in lg.outputs or ("x" in lg.outputs and "y" in lg.outputs)
                      for lg in logs)
    if any(n.startswith("Y_") for n in bad) and not sway_logged:
        hints.append("logging the sway velocity v (or the position x, y), which the sway "
                     "derivatives act on")
    if pairs or (bad and not hints):
        hints.append("a PRBS or zigzag with each rudder in turn (rudder reversals separate the "
                     "damping from the rudder derivatives; auvtrack maneuver prbs)")
    if hints:
        parts.append(("To identify them: " if bad else "To separate them: ")
                     + "; ".join(hints) + ".")
    if not bad and not pairs:
        parts.append("No free derivative is confounded with another.")
    return " ".join(parts)
