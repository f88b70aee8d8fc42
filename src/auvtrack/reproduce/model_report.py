"""The model and laws every part shares, and the open points of §3-4 they settle."""
from __future__ import annotations

from auvtrack.model.vehicle import COEFFICIENT_NAMES, Coefficients
from auvtrack.reproduce import runs
from auvtrack.reproduce.report import Assumption, Paragraph, Section, Table, fmt


def coefficient_table() -> Table:
    c = Coefficients()
    return Table(("coefficient", "value"), tuple((n, fmt(getattr(c, n), 6))
                                                 for n in COEFFICIENT_NAMES),
                 "Normalized coefficients of §4 as used (truth plant and design model)")


def assumptions() -> tuple[Assumption, ...]:
    ad, c = runs.seed_controller("adaptive"), Coefficients()
    added = ", ".join(f"{n} = {getattr(c, n):g}" for n in ("Y_vdot", "Y_rdot", "N_vdot", "N_rdot"))
    return (
        Assumption("§4 coefficients printed twice (Y_v, Y_r, N_v, N_r)", "first of each pair is "
                   f"the added-mass derivative: {added}", "the dots were lost in print: Eqs. "
                   "(19)-(20) need these four added-mass terms, and in each pair the first value "
                   "is the smaller in magnitude, as each added-mass derivative is beside its "
                   "damping derivative in the NPS AUV II data. The seed takes its "
                   "values from Haghi et al. (2007); they are not the NPS AUV II values of "
                   "Healey & Lienard (1993) (MSS npsauv.m: Y_v̇ = −0.055, Y_v = −0.10, "
                   "N_r = −0.016)"),
        Assumption("forward speed u and drag", "u = 1 (normalized), cross-flow drag d1, d2 "
                   "neglected", "§3.1: 'during regular cruising … can be neglected'"),
        Assumption("unit of δ in Eqs. (21)-(22)", "degrees", "Table 2 lands within 1 % only so; "
                   "in radians no trajectory avoids saturation (Table 2 and §4.4 sections)"),
        Assumption("computed torque servo (Eq. 4, printed without dots)", "μ = ÿ_d − 2λ dỹ/dt − "
                   "λ² ỹ, ν likewise (Eqs. 5-6)", "§3.2's own μ, ν"),
        Assumption("adaptive law", f"law = {ad.law!r}, accelerations = {ad.acceleration!r}, "
                   f"estimates kept within ±{100 * ad.bound:g} % of the design values; p7 with "
                   "b21 a12", "Eq. (10) with the cos ψ factor of Eq. (37); the printed p7 has a "
                   "typo. The seed's φ = 100 > 2λ violates the SPR condition of §2.2"),
        Assumption("sliding law", "U = B⁻¹(N̈_r − AX − K sat(S/Φ)) with N̈_r = N̈_d − λ dÑ/dt",
                   "§3.4 as printed lost the tildes; the A matrix's a12/a21 typo corrected"),
        Assumption("parameter variation", "hydrodynamic derivatives only, the design model "
                   "keeps the constant values", "§4: 'the control law is not aware of the "
                   "parameter changes'"),
    )


def rudder_unit_text(stern_deg: float = 10.0) -> str:
    """What reading the rudder derivatives per degree means for the vehicle, with the
    linear model's steady turns computed for both readings."""
    from auvtrack.maneuvers import linear_turn
    from auvtrack.model.vehicle import load_vehicle

    deg, rad = (linear_turn(load_vehicle(n), stern_deg) for n in ("seed", "seed-physical"))
    return (f"Said plainly: the seed's numbers are reproduced only when its rudder "
            f"derivatives are read per degree, and then a {stern_deg:g}° stern rudder turns "
            f"the vehicle on a radius of about {deg['yaw_radius_L']:.2f} L (u/r; steady yaw "
            f"rate r ≈ {abs(deg['r_rad_per_T']):.0f} rad/T, sway {deg['v_U']:.1f} U: the "
            f"centre of gravity slides on a circle of {deg['path_radius_L']:.2f} L at a drift "
            f"angle of {deg['drift_deg']:.0f}°). No real vehicle does that. Read per radian "
            f"(the vehicle seed-physical), the same vehicle turns on about "
            f"{rad['yaw_radius_L']:.1f} L (r = {abs(rad['r_rad_per_T']):.3f} rad/T, sway "
            f"{rad['v_U']:.3f} U), as real AUVs do. The reproduction uses the per-degree "
            "reading, which the seed's tables need (linear model of Eqs. 21-22 at rest, "
            "auvtrack.maneuvers.linear_turn).")


def section() -> Section:
    return Section("model", "Model and laws shared by all parts", (
        Paragraph("The truth plant is Eqs. (19)-(25) with the coefficients below; every "
                  "controller is designed on the same coefficients (exact model), and only "
                  "the parameter-variation runs make the plant differ from it."),
        Paragraph(rudder_unit_text()),
        coefficient_table()), assumptions())
