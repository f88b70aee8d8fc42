"""Report section for §4.4's trajectory-only saturation condition."""
from __future__ import annotations

import math
import numpy as np

from auvtrack.config import files as io
from auvtrack.model.vehicle import Coefficients
from auvtrack.reproduce.inverse import SteadyState
from auvtrack.engine.progress import Parts
from auvtrack.reproduce.report import Assumption, Figure, Finding, Paragraph, Section, Table, fmt
from auvtrack.reproduce.saturation import (CurveOptions, SaturationOptions, initial_rudders_deg,
                         on_trajectory_check, run_curve)


def crossing(omegas, values, level: float) -> float | None:
    """First ω where the sampled curve reaches ``level`` (linear interpolation)."""
    for i in range(1, len(values)):
        if values[i - 1] < level <= values[i]:
            w0, w1, v0, v1 = omegas[i - 1], omegas[i], values[i - 1], values[i]
            return w0 + (level - v0) * (w1 - w0) / (v1 - v0) if math.isfinite(v1) else w1
    return None


def curve_columns(points, lambdas) -> dict:
    cols = {"omega": np.array([p.omega for p in points]),
            "steady_state_max_deg": np.array([p.steady_max_deg for p in points])}
    for lam in lambdas:
        cols[f"closed_loop_max_deg_lambda{lam:g}"] = np.array(
            [p.closed_loop_max_deg[lam] for p in points])
        cols[f"closed_loop_last_period_max_deg_lambda{lam:g}"] = np.array(
            [p.late_max_deg[lam] for p in points])
        cols[f"t_of_max_T_lambda{lam:g}"] = np.array([p.peak_time_T[lam] for p in points])
    cols["steady_state_last_period_max_deg"] = np.array([p.steady_late_max_deg for p in points])
    return cols


def plot_curve(cols: dict, lambdas, limit_deg: float, w_traj: float) -> bytes:
    from auvtrack.plotting.run import plt, png_bytes  # matplotlib only when a figure is drawn

    fig, ax = plt.subplots(figsize=(8, 5))
    ax.plot(cols["omega"], cols["steady_state_max_deg"], "k-", lw=2,
            label="on the trajectory (inverse dynamics, steady state)")
    for lam in lambdas:
        ax.plot(cols["omega"], cols[f"closed_loop_max_deg_lambda{lam:g}"], "o-", ms=3, lw=1,
                label=f"closed loop from x0, λ = {lam:g}")
    ax.axhline(limit_deg, color="r", ls="--", lw=1, label=f"{limit_deg:g}° limit")
    ax.axvline(w_traj, color="k", ls=":", lw=1)
    ax.set_ylim(0, 3 * limit_deg)
    ax.set_xlabel("ω [1/T]  (y_d = 2 sin ωt, ψ_d = cos ωt)")
    ax.set_ylabel("max |δ| over the run [deg]")
    ax.set_title("Rudder needed against trajectory frequency (§4.4)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return png_bytes(fig)


def gap_table(cols, lambdas, limit_deg, w_traj) -> Table:
    rows = []
    for lam in lambdas:
        cl = cols[f"closed_loop_max_deg_lambda{lam:g}"]
        w = crossing(cols["omega"], cl, limit_deg)
        d0 = max(abs(x) for x in initial_rudders_deg(lam, w)) if w else None
        i = int(np.argmin(np.abs(cols["omega"] - (w or 0))))
        rows.append((fmt(lam), fmt(w, 5), fmt(w_traj, 7), fmt(cols[f"t_of_max_T_lambda{lam:g}"][i]),
                     fmt(d0, 4)))
    return Table(("λ", "closed loop crosses 30° at ω ≈ (sweep)", "trajectory only",
                  "t of max |δ| near the crossing [T]",
                  "|δ(0)| from Eqs. (30)-(31) at that ω [deg]"),
                 tuple(rows), "The gap between closed loop and trajectory")


def peak_at_start(cols, co: CurveOptions) -> list[float]:
    """λ whose closed-loop maximum near the 30° crossing occurs at t = 0."""
    out = []
    for lam in co.lambdas:
        w = crossing(cols["omega"], cols[f"closed_loop_max_deg_lambda{lam:g}"], co.limit_deg)
        if w is not None:
            i = int(np.argmin(np.abs(cols["omega"] - w)))
            if cols[f"t_of_max_T_lambda{lam:g}"][i] == 0.0:
                out.append(lam)
    return out


def late_agreement(cols, lambdas) -> float:
    steady = cols["steady_state_last_period_max_deg"]
    return float(max(np.max(np.abs(cols[f"closed_loop_last_period_max_deg_lambda{lam:g}"] - steady))
                     for lam in lambdas))


def run(opts: SaturationOptions, progress: Parts) -> Section:
    c, co = Coefficients(), opts.curve
    progress.begin("saturation", len(co.omegas) * len(co.lambdas) + len(co.lambdas))
    steady = SteadyState()
    traj = steady.saturation(c, co.limit_deg)
    w_min, d_min = steady.minimum(c)
    rad = steady.saturation(c, math.radians(co.limit_deg))
    checks = [on_trajectory_check(lam, opts.check_omega, opts.check_horizon_T, opts.check_dt_T,
                                  progress) for lam in co.lambdas]
    points = run_curve(co, progress)
    cols = curve_columns(points, co.lambdas)
    progress.end(f"trajectory-only ω_sat = {traj.estimate:.6f}")
    png = plot_curve(cols, co.lambdas, co.limit_deg, traj.estimate)
    blocks = (
        Paragraph("On the trajectory the rudders follow from inverse dynamics alone: "
                  "ψ = ψ_d, r = ψ̇_d, v = (ẏ_d − u sin ψ_d)/cos ψ_d from Eq. (25), v̇ by "
                  "differentiating it, then Eqs. (21)-(22) solved for δs, δb. The largest of "
                  "|δs|, |δb| over one period depends on the trajectory (and the vehicle) only."),
        Paragraph(f"**Trajectory-only saturation frequency: ω = {traj.estimate:.7f}** (bracket "
                  f"[{traj.lo:.9f}, {traj.hi:.9f}]) for y_d = 2 sin ωt, ψ_d = cos ωt at "
                  f"{co.limit_deg:g}°. The least rudder any ω of the family needs is "
                  f"{d_min:.4f} (at ω = {w_min:.4f}); if δ were in radians the limit would be "
                  f"{math.radians(co.limit_deg):.4f}, below that minimum, so under the radian "
                  f"reading every trajectory of the family saturates "
                  f"(bisection status: {rad.status})."),
        Figure("saturation_curve.png", png, "max |δ| against ω: on the trajectory and in "
               "closed loop from x0 at each λ (dotted: trajectory-only ω_sat)",
               "saturation_curve.csv"),
        gap_table(cols, co.lambdas, co.limit_deg, traj.estimate),
        Paragraph(
            "The gap is the transient from x0. The closed loop starts 30° − 57.3° = −27.3° off "
            "in heading and with ẏ(0) = u sin 30° ≠ ẏ_d(0) = 2ω, so Eqs. (30)-(31) add the "
            "servo terms μ(0) = −2λ(u sin ψ0 − 2ω) and ν(0) = −ω² − λ²(ψ0 − ψ_d(0)) to what the "
            "trajectory needs. The heading term grows like λ², so a larger λ saturates at a "
            "lower ω; near the crossing the run's largest rudder is the one at t = 0 for λ = "
            + (", ".join(f"{lam:g}" for lam in peak_at_start(cols, co)) or "none")
            + " (there the last column equals the closed-loop maximum), later in the transient "
            "otherwise. Once the errors have decayed the closed loop needs exactly what the "
            f"trajectory needs: over each run's last period the two maxima differ by at most "
            f"{late_agreement(cols, co.lambdas):.2g}°. Started exactly on the trajectory, the "
            f"closed loop (ω = {opts.check_omega:g}, {opts.check_horizon_T:g} T) commands the "
            "inverse-dynamics rudders to within "
            + ", ".join(f"{k.max_abs_diff_deg:.1g}° (λ = {k.lam:g})" for k in checks) + "."),
    )
    assumptions = (
        Assumption("§4.4 trajectory-only condition", "max over one period of max(|δs|, |δb|) "
                   "from inverse dynamics, same family as Table 2", "'derived from the desired "
                   "trajectory'; no simulation needed"),
        Assumption("Saturation curve: closed-loop runs", f"from x0 = [0, 30°] at rest, "
                   f"{co.transient_T:g} T plus one period, dt = {co.dt_T:g} T",
                   "long enough to contain the transient and a full steady period"),
    )
    files = {"saturation_curve.csv": io.csv_text(cols).encode()}
    found = (Finding("§4.4: a condition on the desired trajectory under which the rudders "
                     f"stay within {co.limit_deg:g}°", "stated, no number given",
                     f"y_d = 2 sin ωt, ψ_d = cos ωt: ω < {traj.estimate:.4f} on the trajectory; "
                     "closed loops from x0 saturate earlier (the transient)", "no seed value"),)
    return Section("saturation", "§4.4 — saturation derived from the trajectory",
                   blocks, assumptions, files, found)
