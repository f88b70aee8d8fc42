"""Experiment design: the standard errors a trial would give, before it is run.

For a candidate trial (its rudders and sample times, simulated on the base vehicle) and the
sensors' noise σ, the output-error fit of :mod:`auvtrack.identify.fit` would have the
covariance (JᵀWJ)⁻¹ at the truth, J the Jacobian of the logged outputs in the free
derivatives and the trial's initial states, W = diag(1/σ²) (the Cramér-Rao bound, reached
by the fit when the noise is small). The initial states are marginalized (Schur
complement) as the fit estimates them; trials flown together add their informations. A
derivative in a direction the trial does not see, or with a standard error above
:data:`~auvtrack.identify.fit.MAX_RELATIVE_SE` of its size, is predicted unidentifiable and
held at the base value, as the fit would, and the others' errors computed without it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from auvtrack.schema import ConfigError
from auvtrack.identify.fit import (MAX_RELATIVE_SE, NULL_RATIO, _Problem, marginal_jacobian,
                                   parse_free)
from auvtrack.identify.logs import OUTPUTS, UNIT_NAMES, Log, factor
from auvtrack.model.vehicle import Vehicle

# Typical trial sensors when none are stated: compass, gyro, DVL and acoustic positioning.
DEFAULT_NOISE = {"psi_deg": 0.2, "r_deg_per_s": 0.05, "v_m_per_s": 0.01, "x_m": 0.5,
                 "y_m": 0.5}


@dataclass
class TrialPrediction:
    """What a trial (or several flown together) would give: standard errors in the vehicle
    file's units (None: not identifiable), relative to the base values, and why not."""

    name: str
    free: tuple[str, ...]
    standard_errors: dict[str, float | None]
    relative_standard_errors: dict[str, float | None]
    identifiable: dict[str, bool]
    reasons: dict[str, str]
    information: np.ndarray  # Fisher information of the free derivatives over their scale
    samples: int
    duration_s: float
    details: dict

    @property
    def worst(self) -> tuple[str | None, float | None]:
        """The identifiable derivative with the largest relative standard error."""
        rel = {n: r for n, r in self.relative_standard_errors.items() if r is not None}
        if not rel:
            return None, None
        n = max(rel, key=rel.get)
        return n, rel[n]

    @property
    def rank_key(self) -> tuple:
        """More identified derivatives first, then the smaller worst relative error."""
        n_ok = sum(self.identifiable.values())
        return (-n_ok, self.worst[1] if self.worst[1] is not None else math.inf)

    def record(self) -> dict:
        worst, rel = self.worst
        return {"trial": self.name, **self.details, "duration_s": self.duration_s,
                "samples": self.samples, "standard_errors": self.standard_errors,
                "relative_standard_errors": self.relative_standard_errors,
                "identifiable": self.identifiable, "not_identifiable_because": self.reasons,
                "worst": worst, "worst_relative_standard_error": rel}


def trial_log(name: str, t_T, states, rudders_deg, vehicle: Vehicle, channels,
              interval_s: float = 0.1) -> Log:
    """A noise-free log of a simulated trial: sampled every ``interval_s`` and at each
    rudder step (so that each sample's rudders are held until the next), with the outputs
    ``channels`` (quantities of :data:`OUTPUTS`)."""
    t_T, states, rudders_deg = (np.asarray(a, float) for a in (t_T, states, rudders_deg))
    T = vehicle.time_unit_s
    dt = float(t_T[1] - t_T[0])
    step = max(1, round(interval_s / T / dt))
    steps = np.flatnonzero(np.any(np.diff(rudders_deg, axis=0) != 0, axis=1)) + 1
    k = np.union1d(np.arange(0, t_T.size, step), steps)
    si = {"x": "x_m", "y": "y_m", "psi": "psi_deg", "v": "v_m_per_s", "r": "r_deg_per_s"}
    outputs, columns, scale = {}, {}, {}
    for q in OUTPUTS:
        if q in channels:
            outputs[q] = states[k, OUTPUTS.index(q)]
            columns[q] = si[q]
            scale[q] = 1.0 / factor(si[q], vehicle.length_m, T)
    return Log(name=name, sha256="", t_T=t_T[k], outputs=outputs,
               stern_deg=rudders_deg[k, 0], bow_deg=rudders_deg[k, 1], columns=columns,
               scale=scale, time_column="t_s")


def channels_of(noise: dict[str, float]) -> tuple[str, ...]:
    """The outputs the stated noise names (the sensors a trial logs)."""
    return tuple(q for q in OUTPUTS if any(UNIT_NAMES[n][0] == q for n in noise))


def information(base: Vehicle, free, logs: list[Log], noise: dict[str, float],
                initial_states=None) -> np.ndarray:
    """Σ over the logs of JcᵀJc: the Fisher information of the free derivatives (each over
    its scale, as the fit's), the initial states marginalized, at the base values."""
    L, T = base.length_m, base.time_unit_s
    sigma_q = {UNIT_NAMES[n][0]: s * factor(n, L, T) for n, s in noise.items()}
    total = np.zeros((len(free), len(free)))
    for i, log in enumerate(logs):
        missing = [q for q in log.channels if q not in sigma_q]
        if missing:
            raise ConfigError(f"{log.name}: no sensor noise stated for its "
                              f"{log.columns[missing[0]]} column (--noise "
                              f"{log.columns[missing[0]]}=STD)")
        problem = _Problem(base, free, [log], [{q: sigma_q[q] for q in log.channels}])
        if initial_states is not None:
            problem.x0_guess[0] = np.asarray(initial_states[i], float)
        z = problem.p0({n: getattr(base.coefficients, n) for n in free}) / problem.scale
        Jc = marginal_jacobian(problem, problem.jacobian(z))
        total += Jc.T @ Jc
    return total


def prediction(base: Vehicle, free, info: np.ndarray, name: str, logs: list[Log],
               details: dict | None = None) -> TrialPrediction:
    """Standard errors from the information ``info`` (scaled as :func:`information`'s), the
    unidentifiable derivatives held at the base values as the fit holds them."""
    free = tuple(free)
    values = np.array([getattr(base.coefficients, n) for n in free])
    floor = 1e-3 * max(np.max(np.abs(values)), 1e-12) if len(values) else 1.0
    scale = np.maximum(np.abs(values), floor)  # the fit's coef_scale
    active = list(range(len(free)))
    reasons: dict[str, str] = {}
    se = np.full(len(free), np.nan)
    while active:
        sub = info[np.ix_(active, active)]
        w, V = np.linalg.eigh(0.5 * (sub + sub.T))
        S = np.sqrt(np.clip(w, 0.0, None))  # singular values of the marginal Jacobian
        good = S > NULL_RATIO * max(S.max(), 1e-300)
        inv = np.zeros_like(S)
        inv[good] = 1.0 / w[good]
        cov = (V * inv) @ V.T
        s = np.sqrt(np.clip(np.diag(cov), 0.0, None)) * scale[active]
        blind = np.zeros(len(active), bool)
        for k in np.flatnonzero(~good):
            blind |= np.abs(V[:, k]) > 0.05
        loose = s > MAX_RELATIVE_SE * np.abs(values[active])
        drop = blind | loose
        for j, a in enumerate(active):
            if drop[j]:
                reasons[free[a]] = (_blind_reason(free[a], logs) if blind[j] else
                                    f"its standard error would be {100 * s[j] / abs(values[a]):.3g} "
                                    f"% of its value")
        if not drop.any():
            se[active] = s
            break
        active = [a for j, a in enumerate(active) if not drop[j]]
    std = {n: (None if math.isnan(se[k]) else float(se[k])) for k, n in enumerate(free)}
    rel = {n: (None if std[n] is None else std[n] / abs(values[k])) for k, n in enumerate(free)}
    samples = sum(lg.samples for lg in logs)
    duration = sum(lg.duration_T for lg in logs) * base.time_unit_s
    return TrialPrediction(name=name, free=free, standard_errors=std,
                           relative_standard_errors=rel,
                           identifiable={n: std[n] is not None for n in free}, reasons=reasons,
                           information=info, samples=samples, duration_s=float(duration),
                           details=dict(details or {}))


def _blind_reason(name: str, logs: list[Log]) -> str:
    if name.endswith("delta_b") and not any(np.any(lg.bow_deg != 0) for lg in logs):
        return "the trial does not move the bow rudder"
    if name.endswith("delta_s") and not any(np.any(lg.stern_deg != 0) for lg in logs):
        return "the trial does not move the stern rudder"
    return "the trial sees it only in a combination with other derivatives"


def predict(logs, vehicle, free=None, noise=None, initial_states=None,
            name: str = "together") -> TrialPrediction:
    """The standard errors the fit of ``free`` to these (noise-free, simulated) ``logs``
    together would give with sensor noise ``noise`` ({column: σ in its unit}, one for every
    logged output; default :data:`DEFAULT_NOISE`)."""
    from auvtrack.model.vehicle import load_vehicle

    base = vehicle if isinstance(vehicle, Vehicle) else load_vehicle(vehicle)
    free = parse_free(free, base)
    noise = dict(DEFAULT_NOISE if noise is None else noise)
    logs = [logs] if isinstance(logs, Log) else list(logs)
    info = information(base, free, logs, noise, initial_states)
    return prediction(base, free, info, name, logs)


def rank(base: Vehicle, free, trials: list[tuple[str, Log, dict, np.ndarray]],
         noise: dict[str, float]):
    """(each trial's prediction, best first; the prediction of all of them together).
    ``trials``: (name, noise-free log, details for the record, initial state)."""
    free = tuple(free)
    out, total = [], np.zeros((len(free), len(free)))
    for name, log, details, x0 in trials:
        info = information(base, free, [log], noise, [x0])
        total += info
        out.append(prediction(base, free, info, name, [log], details))
    out.sort(key=lambda p: p.rank_key)
    together = prediction(base, free, total, "all candidates together",
                          [t[1] for t in trials], {"trials": len(trials)})
    return out, together
