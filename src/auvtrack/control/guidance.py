"""Paths over the sea floor and the guidance that follows them: ``[reference] kind = "path"``.

A :class:`Path` is x-y waypoints (in L) joined by straight legs, each corner rounded by a
circular-arc fillet of radius ``fillet_radius`` (or a :class:`Lawnmower` survey pattern
that makes the waypoints). ``guidance`` says how a law follows it (``core.guidance``):

- a law on both rudders (the seed's computed torque and sliding control, the two-rudder
  LQR and PID), fully actuated: the sway output is the cross-track error e (reference 0),
  the heading output the path's tangent (``"tangent"``), or with ``"los"`` the tangent
  plus the line-of-sight angle below (computed torque only). The adaptive law is refused.
- a heading law (``heading_computed_torque``, ``heading_pid``, ``heading_lqr``; one rudder
  or two used as one, the sway left free), ``"los"`` / ``"ilos"``: the desired heading is
  the line-of-sight heading χ_p - atan((e + σ y_int)/Δ), proportional (σ = 0) or integral
  (σ = ``integral_gain``), with lookahead Δ = ``lookahead``.

The time-domain reference of the other kinds is zero here: the guidance stage replaces it.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import ClassVar, Literal

import numpy as np

from auvtrack.schema import check, positive
from auvtrack.control.laws import AdaptiveComputedTorque, ComputedTorque
from auvtrack.core import guidance as core
from auvtrack.model.references import Reference, _empty_spline

MAX_WAYPOINTS = 10_000
MAX_DRAWN_POINTS = 200_000  # points of a path's drawn polyline, however long the path
TURN_RUDDER_FRACTION = 2.0 / 3.0  # a fillet's steady turn may use this share of the rudder limit
ANGLE_TOL = 1e-9  # rad: corners flatter than this are no corners
REVERSAL_TOL_DEG = 1.0  # a corner within this of 180° cannot be filleted


def _xy(p) -> str:
    return f"({p[0]:g}, {p[1]:g})"


@dataclass(frozen=True)
class Lawnmower:
    """A lawnmower survey: ``legs`` parallel legs of ``leg_length`` L, ``spacing`` L apart,
    the first from ``start`` at ``heading_deg``, each next one to the ``turn`` side."""

    start: tuple[float, float] = (0.0, 0.0)
    heading_deg: float = 0.0
    leg_length: float = 30.0
    spacing: float = 6.0
    legs: int = 4
    turn: Literal["left", "right"] = "left"

    def __post_init__(self):
        positive("leg_length", self.leg_length)
        positive("spacing", self.spacing)
        check(1 <= self.legs <= MAX_WAYPOINTS // 2, f"legs must be 1 to {MAX_WAYPOINTS // 2}")
        check(all(math.isfinite(c) for c in (*self.start, self.heading_deg)),
              "start and heading_deg must be finite")

    def waypoints(self) -> tuple[tuple[float, float], ...]:
        h = math.radians(self.heading_deg)
        along = np.array([math.cos(h), math.sin(h)])
        side = np.array([-along[1], along[0]]) * (1.0 if self.turn == "left" else -1.0)
        p = np.array(self.start, dtype=float)
        out = [p]
        for leg in range(self.legs):
            p = p + (along if leg % 2 == 0 else -along) * self.leg_length
            out.append(p)
            if leg < self.legs - 1:
                p = p + side * self.spacing
                out.append(p)
        return tuple((float(a), float(b)) for a, b in out)


def build_segments(points: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Segments (rows of ``core.guidance``) of legs joined by fillets of ``radius``, and the
    arc length of each waypoint (an interior one: the middle of its fillet)."""
    n = len(points)
    legs = np.diff(points, axis=0)
    length = np.hypot(legs[:, 0], legs[:, 1])
    chi = np.arctan2(legs[:, 1], legs[:, 0])
    turn = np.zeros(n)  # signed turning angle at each waypoint (0 at the ends)
    for i in range(1, n - 1):
        turn[i] = (chi[i] - chi[i - 1] + math.pi) % (2 * math.pi) - math.pi
        if abs(turn[i]) < ANGLE_TOL:
            turn[i] = 0.0
        check(abs(turn[i]) < math.pi - math.radians(REVERSAL_TOL_DEG),
              f"waypoint {i} {_xy(points[i])} turns the path back on itself "
              f"({math.degrees(abs(turn[i])):.1f} deg); add a waypoint to one side")
        check(turn[i] == 0.0 or radius > 0,
              f"waypoint {i} {_xy(points[i])} is a corner of {math.degrees(abs(turn[i])):.1f} deg: "
              "set fillet_radius > 0 (no vehicle turns on the spot)")
    tangent = radius * np.tan(np.abs(turn) / 2)
    for j in range(n - 1):
        need = tangent[j] + tangent[j + 1]
        if need > length[j] * (1 + 1e-9):
            t = np.tan(abs(turn[j]) / 2) + np.tan(abs(turn[j + 1]) / 2)
            raise ValueError(
                f"fillet_radius = {radius:g} L does not fit on the leg from waypoint {j} "
                f"{_xy(points[j])} to {j + 1} {_xy(points[j + 1])}: its fillets need {need:.4g} L "
                f"of a {length[j]:.4g} L leg (at most fillet_radius = {length[j] / t:.4g} L fits)")
    rows, s, wp_s = [], 0.0, [0.0]
    for j in range(n - 1):
        d = legs[j] / length[j]
        start = points[j] + tangent[j] * d
        ell = max(0.0, length[j] - tangent[j] - tangent[j + 1])
        if ell > 1e-12 or j in (0, n - 2):  # first and last legs are kept: the extensions
            rows.append([start[0], start[1], chi[j], 0.0, ell, s])
            s += ell
        if j + 1 < n - 1:
            if turn[j + 1] == 0.0:
                wp_s.append(s)
                continue
            arc = radius * abs(turn[j + 1])
            a0 = points[j + 1] - tangent[j + 1] * d
            rows.append([a0[0], a0[1], chi[j], math.copysign(1.0 / radius, turn[j + 1]), arc, s])
            wp_s.append(s + arc / 2)
            s += arc
    wp_s.append(s)
    return np.array(rows, dtype=float), np.array(wp_s)


def steady_turn_rudders_deg(coefficients, allocation=None) -> np.ndarray:
    """Rudders (deg) per unit turn rate r (rad/T) of a steady turn (v̇ = ṙ = 0 in
    Eqs. 21-22): fully actuated (``allocation`` None: both rudders, no sideslip, v = 0, the
    state the laws hold on a fillet), or one combined rudder δ (δs, δb) = δ·allocation with
    the sideslip free."""
    m = coefficients.model_matrices()
    a, b, u = m["a"], m["b"], coefficients.u
    if allocation is None:
        return np.abs(np.linalg.solve(u * u * b, -u * a[:, 1]))
    w = np.asarray(allocation, dtype=float)
    lhs = np.column_stack([u * a[:, 0], u * u * b @ w])
    v, delta = np.linalg.solve(lhs, -u * a[:, 1])
    return np.abs(delta * w)


def min_turn_radius(coefficients, limit_deg: float, allocation=None) -> float:
    """Smallest fillet radius (L) whose steady turn at the forward speed u keeps every
    rudder within TURN_RUDDER_FRACTION of ``limit_deg`` (the rest is left for correcting
    errors): r = u/R, so R ≥ u · max|δ/r| / (fraction · limit)."""
    if math.isinf(limit_deg):
        return 0.0
    per_rate = float(np.max(steady_turn_rudders_deg(coefficients, allocation)))
    return coefficients.u * per_rate / (TURN_RUDDER_FRACTION * limit_deg)


@dataclass(frozen=True)
class Path(Reference):
    """x-y path (L) with its guidance; see the module docstring.

    ``waypoints``: [[x, y], ...] (at least two distinct, consecutive ones different), or
    ``pattern`` (a lawnmower), not both. ``fillet_radius`` (L) rounds every corner;
    ``lookahead`` Δ (L) and ``integral_gain`` σ (U: e_i = e + σ y_int, the integral y_int in T;
    critically damped near σ = u/4) shape line-of-sight guidance.
    """

    is_path: ClassVar[bool] = True

    waypoints: tuple[tuple[float, ...], ...] = ()
    pattern: Lawnmower | None = None
    fillet_radius: float = 0.0
    guidance: Literal["tangent", "los", "ilos"] = "tangent"
    lookahead: float = 4.0
    integral_gain: float = 0.25

    def __post_init__(self):
        check(bool(self.waypoints) != (self.pattern is not None),
              "give waypoints or a pattern (exactly one)")
        for i, p in enumerate(self.waypoints):
            check(len(p) == 2, f"waypoint {i} must be [x, y] (L), got {list(p)}")
        pts = self.points()
        check(len(pts) <= MAX_WAYPOINTS, f"at most {MAX_WAYPOINTS} waypoints")
        check(bool(np.all(np.isfinite(pts))), "waypoints must be finite numbers")
        check(len(pts) >= 2, "a path needs at least two waypoints")
        for i in range(len(pts) - 1):
            # apart by more than a few rounding units of the coordinates (and 1e-9 L): a
            # 6 L step at x = 1e12 L is a step
            tol = max(1e-9, 64.0 * float(np.spacing(np.abs(pts[i:i + 2]).max())))
            check(np.hypot(*(pts[i + 1] - pts[i])) > tol,
                  f"waypoints {i} and {i + 1} coincide at {_xy(pts[i])}")
        check(self.fillet_radius >= 0 and math.isfinite(self.fillet_radius),
              "fillet_radius must be a non-negative number (L)")
        positive("lookahead", self.lookahead)
        check(self.integral_gain >= 0 and math.isfinite(self.integral_gain),
              "integral_gain must be a non-negative number")
        self.segments  # fillets fit
        check(math.isfinite(self.length), "the path is too long: its length overflows")

    def points(self) -> np.ndarray:
        pts = self.pattern.waypoints() if self.pattern is not None else self.waypoints
        return np.array(pts, dtype=float).reshape(-1, 2)

    @functools.cached_property
    def _built(self):
        return build_segments(self.points(), self.fillet_radius)

    @property
    def segments(self) -> np.ndarray:
        return self._built[0]

    @property
    def waypoint_arclengths(self) -> np.ndarray:
        """Arc length (L) at which each waypoint is passed (a filleted one: mid-fillet)."""
        return self._built[1]

    @property
    def length(self) -> float:
        """Arc length (L) from the first waypoint to the last."""
        return float(self._built[1][-1])

    def pack(self):
        return (np.zeros((2, 1, 3)), np.zeros(2), *_empty_spline())

    # --- guidance stage ------------------------------------------------------------
    guidance_kernel = staticmethod(core.guide_path)

    def guidance_params(self, u: float, g0: int, sway_pole: float = 0.0,
                        ground_v: bool = False) -> np.ndarray:
        """``core.guidance`` parameters for forward speed u (U), guidance state at Z[g0:],
        the sway law's pole λ_e (0: sway free, heading only) and whether the law measures
        the sway over ground."""
        sigma = self.integral_gain if self.guidance == "ilos" else 0.0
        out = np.zeros(core.N_GP)
        out[[core.GP_NSEG, core.GP_LOOKAHEAD, core.GP_SIGMA, core.GP_U, core.GP_G0,
             core.GP_LENGTH, core.GP_GROUND_V, core.GP_SWAY_POLE, core.GP_LOS]] = (
            len(self.segments), self.lookahead, sigma, u, g0, self.length, float(ground_v),
            sway_pole, float(self.guidance != "tangent"))
        return out

    def guidance_inputs(self, scenario, n_cs: int):
        """(guidance parameters, segments, initial guidance state) of ``scenario``, whose law
        state has ``n_cs`` entries; checks that its law and rudders can follow the path.

        A heading law (``heading_only``) steers by the LOS/ILOS heading with the sway free.
        A law on both rudders holds e at 0 by the sway and the heading at the tangent; with
        ``guidance = "los"`` the LOS angle is added to the tangent, which only computed
        torque takes (its ψ̈_d uses computed torque's sway servo for ë). The adaptive law is
        refused: its regressor W needs the accelerations in the path frame.
        """
        ctl = scenario.controller
        heading_law = bool(getattr(ctl, "heading_only", False))
        sway_pole = 0.0
        if heading_law:
            check(self.guidance != "tangent", f"guidance = 'tangent' gives a heading law "
                  f"({ctl.kind!r}) no cross-track correction (the sway is free): use "
                  "guidance = 'los' or 'ilos'")
        else:
            check(not isinstance(ctl, AdaptiveComputedTorque),
                  "path following does not take the adaptive law: its regressor W needs the "
                  "accelerations in the path frame")
            check(self.guidance != "ilos", "guidance = 'ilos' with a law on both rudders: "
                  "the sway law already holds the cross-track error at 0; use 'tangent' or "
                  "'los' (or a heading law)")
            if self.guidance == "los":
                check(isinstance(ctl, ComputedTorque), "guidance = 'los' on both rudders adds "
                      "the LOS angle to the tangent with computed torque's sway servo: it "
                      f"takes kind = 'computed_torque', not {ctl.kind!r} (or use 'tangent')")
                sway_pole = float(ctl.lam[0])
        c = scenario.vehicle.coefficients
        self.check_turns(c, scenario.rudders.limit_deg,
                         getattr(ctl, "allocation", None) if heading_law else None)
        x0 = scenario.initial.as_array()
        gp = self.guidance_params(c.u, n_cs, sway_pole,
                                  scenario.current.velocity == "ground")
        return gp, self.segments, self.initial_guidance_state(x0[0], x0[1])

    def result_columns(self, result, cols: dict) -> dict:
        """Path-frame columns of a run: cross-track error, along-track position, the path's
        heading and the desired heading (absolute), ψ - ψ_d; the y and ψ errors become them."""
        n_law = len(result.scenario.controller.state_names)
        s_state = result.controller_states[:, n_law + core.G_S]
        x, y = result.plant_states[:, 0], result.plant_states[:, 1]
        rows = [core.project(self.segments, core.active_segment(self.segments, len(self.segments),
                                                                 si), xi, yi)
                for si, xi, yi in zip(s_state, x, y)]
        s, e, chi = (np.array([r[k] for r in rows]) for k in range(3))
        chi_deg = np.degrees(np.unwrap(chi)) if len(chi) else chi
        psi_d = chi_deg + cols["psi_d_deg"]  # the saved reference is relative to the path
        err = (cols["psi_deg"] - psi_d + 180.0) % 360.0 - 180.0
        out = {"cross_track_error_L": e, "along_track_L": s, "path_heading_deg": chi_deg,
               "psi_d_deg": psi_d, "error_psi_deg": err, "error_y_L": e}
        if self.guidance == "ilos":
            out["ilos_integral_T"] = result.controller_states[:, n_law + core.G_YINT]
        return out

    def initial_guidance_state(self, x: float, y: float) -> np.ndarray:
        """[s, y_int] at t = 0: s of the nearest point of the path (over every segment)."""
        best = None
        for k in range(len(self.segments)):
            s, e, _, _ = core.project(self.segments, k, x, y)
            lo = self.segments[k, core.SS0]
            hi = lo + self.segments[k, core.SLEN]
            if k == 0:
                lo = -math.inf
            if k == len(self.segments) - 1:
                hi = math.inf
            if lo - 1e-12 <= s <= hi + 1e-12 and (best is None or abs(e) < best[0]):
                best = (abs(e), s)
        if best is None:  # beside a corner's outside, between two projections: nearest end
            ends = [self.segments[k, core.SS0] for k in range(len(self.segments))]
            dist = [np.hypot(*(self.point(s)[:2] - np.array([x, y]))) for s in ends]
            best = (None, ends[int(np.argmin(dist))])
        return np.array([best[1], 0.0])

    def point(self, s) -> np.ndarray:
        """(x, y, χ_p) of the path at arc length s (L, L, rad)."""
        return np.array(core.path_point(self.segments, len(self.segments), float(s)))

    def polyline(self, step: float = 0.05) -> np.ndarray:
        """(n, 2) points along the path from the first waypoint to the last, ``step`` L apart
        at most (for drawing), evenly spaced in arc length; at most :data:`MAX_DRAWN_POINTS`
        of them (a longer path: wider apart), bounded before anything is allocated."""
        n = max(2, min(MAX_DRAWN_POINTS, int(math.ceil(min(self.length / step, 1e18))) + 1))
        return np.array([self.point(s)[:2] for s in np.linspace(0.0, self.length, n)])

    def check_turns(self, coefficients, limit_deg: float, allocation=None) -> None:
        """Every fillet's steady turn fits within the rudder limit (one line otherwise)."""
        if self.fillet_radius == 0.0 or not np.any(self.segments[:, core.SKAPPA]):
            return
        r_min = min_turn_radius(coefficients, limit_deg, allocation)
        check(self.fillet_radius >= r_min,
              f"fillet_radius = {self.fillet_radius:g} L is tighter than this vehicle turns "
              f"within {TURN_RUDDER_FRACTION:.0%} of its {limit_deg:g} deg rudder limit: "
              f"use at least {r_min:.3g} L")
