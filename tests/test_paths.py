"""Path following: geometry against brute force, guidance against its own derivatives and
closed forms, closed loops against the error dynamics they are designed to have."""
import math
import re

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from auvtrack.model.actuators import Rudders
from auvtrack.control.laws import AdaptiveComputedTorque, ComputedTorque, SlidingMode
from auvtrack.core import guidance as kg
from auvtrack.model.currents import Current
from auvtrack.control.heading import HeadingComputedTorque
from auvtrack.control.guidance import Lawnmower, Path, min_turn_radius, steady_turn_rudders_deg
from auvtrack.engine.simulate import Initial, Scenario, Settings, simulate
from auvtrack.model.vehicle import Coefficients, load_vehicle

PHYSICAL = load_vehicle("seed-physical")  # the seed's vehicle, rudder derivatives per radian

LAWN = Path(pattern=Lawnmower(leg_length=30.0, spacing=6.0, legs=4), fillet_radius=3.0)
ZIGZAG = Path(waypoints=((0, 0), (10, 2), (14, 9), (25, 8), (20, 20)), fillet_radius=1.5)


# --- geometry ---------------------------------------------------------------------

def test_lawnmower_length_and_waypoints():
    """4 legs of 30 L, 6 L apart, R = 3: legs lose R per fillet, the 6 L links vanish into
    two quarter circles: 27 + 24 + 24 + 27 + 6 quarter circles of radius 3."""
    assert LAWN.points().tolist() == [[0, 0], [30, 0], [30, 6], [0, 6], [0, 12], [30, 12],
                                      [30, 18], [0, 18]]
    assert LAWN.length == pytest.approx(102.0 + 9.0 * math.pi, rel=1e-14)
    assert np.count_nonzero(LAWN.segments[:, kg.SKAPPA]) == 6
    s_wp = LAWN.waypoint_arclengths
    assert s_wp[0] == 0.0 and s_wp[-1] == pytest.approx(LAWN.length)
    assert s_wp[1] == pytest.approx(27.0 + 0.75 * math.pi)  # middle of the first fillet


@pytest.mark.parametrize("path", [LAWN, ZIGZAG], ids=["lawnmower", "zigzag"])
def test_path_is_continuous_in_position_and_tangent(path):
    """At every segment junction the two segments' ends agree (G1: position and heading)."""
    seg = path.segments
    for k in range(len(seg) - 1):
        s1 = seg[k + 1, kg.SS0]
        assert s1 == pytest.approx(seg[k, kg.SS0] + seg[k, kg.SLEN], abs=1e-12)
        x0, y0, chi0 = seg[k, kg.SX], seg[k, kg.SY], seg[k, kg.SCHI]
        kap, ell = seg[k, kg.SKAPPA], seg[k, kg.SLEN]
        if kap == 0:
            end = (x0 + ell * math.cos(chi0), y0 + ell * math.sin(chi0), chi0)
        else:
            chi = chi0 + kap * ell
            end = (x0 + (math.sin(chi) - math.sin(chi0)) / kap,
                   y0 - (math.cos(chi) - math.cos(chi0)) / kap, chi)
        nxt = seg[k + 1, [kg.SX, kg.SY, kg.SCHI]]
        assert np.allclose(end[:2], nxt[:2], atol=1e-12)
        assert abs(kg.wrap_angle(end[2] - nxt[2])) < 1e-12


@pytest.mark.parametrize("path", [LAWN, ZIGZAG], ids=["lawnmower", "zigzag"])
def test_projection_is_the_nearest_point(path):
    """For points near the path, the projection on the segment holding their arc length
    gives the distance to the nearest of 10⁵ points of the path (brute force), signed
    positive to the left of the tangent, and the arc length of that nearest point."""
    dense = path.polyline(step=path.length / 100_000)
    s_dense = np.linspace(0.0, path.length, len(dense))
    rng = np.random.default_rng(3)
    h0 = path.length / (len(dense) - 1)
    worst_e = worst_s = 0.0
    for s in rng.uniform(0.5, path.length - 0.5, 300):
        x, y, chi = path.point(s)
        off = rng.uniform(-1.0, 1.0)  # inside every fillet's radius (1.5 and 3)
        px, py = x - off * math.sin(chi), y + off * math.cos(chi)
        k = kg.active_segment(path.segments, len(path.segments), s)
        s_p, e, chi_p, _ = kg.project(path.segments, k, px, py)
        d = np.hypot(dense[:, 0] - px, dense[:, 1] - py)
        j = int(np.argmin(d))
        h = h0 * (1 + abs(e) / 1.5)  # sample spacing seen from an offset of a fillet (R >= 1.5)
        gap = d[j] - abs(e)  # sampled distance: at most √(e² + (h/2)²) - |e| above
        assert -1e-12 <= gap <= min(h / 2, h * h / (8 * abs(e))) + 1e-12
        worst_e = max(worst_e, abs(e - off))
        worst_s = max(worst_s, abs(s_p - s_dense[j]), abs(s_p - s))
        assert abs(kg.wrap_angle(chi_p - chi)) < 1e-9
    assert worst_e < 1e-9
    assert worst_s < 2e-3  # the brute force's spacing


def test_extensions_beyond_the_ends_are_straight():
    p = Path(waypoints=((0, 0), (10, 0), (10, 10)), fillet_radius=2.0)
    x, y, chi = p.point(-5.0)
    assert (x, y, chi) == pytest.approx((-5.0, 0.0, 0.0))
    x, y, chi = p.point(p.length + 3.0)
    assert (x, y, chi) == pytest.approx((10.0, 13.0, math.pi / 2))
    assert p.length == pytest.approx(8 + 8 + math.pi)


def test_initial_along_track_state_is_the_nearest_point():
    s0, yint = LAWN.initial_guidance_state(12.0, 16.5)  # beside the third long leg
    assert yint == 0.0
    x, y, _ = LAWN.point(s0)
    assert (x, y) == pytest.approx((12.0, 18.0))


@pytest.mark.parametrize("kwargs, message", [
    (dict(waypoints=((0, 0),)), "at least two waypoints"),
    (dict(waypoints=((0, 0), (0, 0), (1, 0))), "waypoints 0 and 1 coincide"),
    (dict(waypoints=((0, 0), (5, 0), (0, 0.01)), fillet_radius=1), "turns the path back"),
    (dict(waypoints=((0, 0), (5, 0), (5, 5))), "set fillet_radius > 0"),
    (dict(waypoints=((0, 0), (5, 0), (5, 5)), fillet_radius=6), "does not fit on the leg from "
     "waypoint 0 (0, 0) to 1 (5, 0)"),
    (dict(pattern=Lawnmower(spacing=4), fillet_radius=2.5), "at most fillet_radius = 2 L fits"),
    (dict(), "give waypoints or a pattern"),
    (dict(waypoints=((0, 0), (1, math.nan))), "finite"),
    (dict(waypoints=((0, 0), (1, 0)), lookahead=0), "lookahead"),
])
def test_bad_paths_are_refused_in_one_line(kwargs, message):
    with pytest.raises(ValueError, match=re.escape(message)) as err:
        Path(**kwargs)
    assert "\n" not in str(err.value)


def test_steady_turn_rudders_solve_eqs_21_22():
    """The steady-turn rudders and sideslip make v̇ = ṙ = 0 in Eqs. (21)-(22)."""
    c = Coefficients(Y_delta_s=0.01241 * math.pi / 180, Y_delta_b=0.01241 * math.pi / 180,
                     N_delta_s=-0.0047 * math.pi / 180, N_delta_b=0.0035 * math.pi / 180)
    m = c.model_matrices()
    a, b, u, r = m["a"], m["b"], c.u, 0.1
    both = steady_turn_rudders_deg(c) * r
    signs = np.sign(np.linalg.solve(b, -a[:, 1] * r / u))
    acc = u * a @ [0.0, r] + u * u * b @ (both * signs)
    assert np.max(np.abs(acc)) < 1e-15
    w = np.array([1.0, 0.0])
    lhs = np.column_stack([u * a[:, 0], u * u * b @ w])
    v, delta = np.linalg.solve(lhs, -u * a[:, 1] * r)
    assert steady_turn_rudders_deg(c, w)[0] * r == pytest.approx(abs(delta))
    assert np.max(np.abs(u * a @ [v, r] + u * u * b @ (w * delta))) < 1e-15
    # R_min: the steady turn r = u/R needs exactly 2/3 of the limit
    r_min = min_turn_radius(c, 30.0, w)
    assert steady_turn_rudders_deg(c, w)[0] * c.u / r_min == pytest.approx(20.0)


# --- guidance kernels ------------------------------------------------------------------

def frenet_rates(path, x, y, psi, u, v):
    meas = np.array([x, y, psi, v, 0.0, 0.0, math.cos(psi), math.sin(psi)])
    k = kg.active_segment(path.segments, len(path.segments), 0.0)
    s, *_ = kg.project(path.segments, k, x, y)
    return kg.path_frame(meas, path.guidance_params(u, 0), path.segments, s, 0.0, 0.0)


def test_serret_frenet_rates_match_finite_differences_on_an_arc():
    """ė = u sin ψ_r + v cos ψ_r and ṡ = (u cos ψ_r - v sin ψ_r)/(1 - κe), against central
    differences of the projection of a point moving at (u, v) in the body frame."""
    arc = Path(waypoints=((0, 0), (10, 0), (10, 10)), fillet_radius=4.0)
    x, y, psi, u, v = 8.5, 1.2, 0.6, 1.0, 0.15
    e, e_dot, psi_r, kap, s, s_dot, chi, along, _, _ = frenet_rates(arc, x, y, psi, u, v)
    assert kap == pytest.approx(0.25)
    h = 1e-6
    vx, vy = u * math.cos(psi) - v * math.sin(psi), u * math.sin(psi) + v * math.cos(psi)
    ahead = frenet_rates(arc, x + h * vx, y + h * vy, psi, u, v)
    back = frenet_rates(arc, x - h * vx, y - h * vy, psi, u, v)
    assert (ahead[0] - back[0]) / (2 * h) == pytest.approx(e_dot, rel=1e-7)
    assert (ahead[4] - back[4]) / (2 * h) == pytest.approx(s_dot, rel=1e-7)


@pytest.mark.parametrize("sigma", [0.0, 0.3])
def test_los_heading_derivatives_along_the_guided_motion(sigma):
    """Along the motion the guidance asks for (ė = u sin(ψ_d - χ_p), the ILOS integrator),
    the returned first and second derivatives of ψ_d - χ_p are those of the signal itself."""
    delta, u = 3.0, 1.0

    def rhs(t, z):
        e, yi = z
        rel, _, _, yint_dot = kg.los_heading(e, 0.0, yi, delta, sigma, u, 0.0)
        return [u * math.sin(rel), yint_dot]

    t = np.linspace(0.0, 6.0, 601)
    sol = solve_ivp(rhs, (0, 6), [2.0, 0.5], t_eval=t, rtol=1e-12, atol=1e-13, method="DOP853")
    rows = []
    for e, yi in sol.y.T:
        e_dot = rhs(0, (e, yi))[0]
        rows.append(kg.los_heading(e, e_dot, yi, delta, sigma, u, 0.0)[:3])
    rel, rel_dot, rel_ddot = np.array(rows).T
    dt = t[1] - t[0]
    fd1 = (rel[2:] - rel[:-2]) / (2 * dt)
    fd2 = (rel_dot[2:] - rel_dot[:-2]) / (2 * dt)
    assert np.max(np.abs(fd1 - rel_dot[1:-1])) < 1e-4 * np.max(np.abs(rel_dot))
    assert np.max(np.abs(fd2 - rel_ddot[1:-1])) < 1e-4 * np.max(np.abs(rel_ddot))


# --- figures and animation ----------------------------------------------------------

def short_seed_run(t_final=3.0):
    from auvtrack.config.scenarios import load_scenario
    from auvtrack.engine.simulate import simulate
    return simulate(load_scenario("seed-ct", [f"settings.t_final={t_final}"]))


@pytest.mark.parametrize("psi", [0.0, 0.7, -2.5])
def test_hull_outline_points_along_the_heading(psi):
    from auvtrack.plotting.run import HULL_BEAM, hull_outline
    pts = hull_outline(3.0, -1.0, psi, length=2.0) - [3.0, -1.0]
    along = pts @ [math.cos(psi), math.sin(psi)]
    side = pts @ [-math.sin(psi), math.cos(psi)]
    assert along.max() == pytest.approx(1.0) and along.min() == pytest.approx(-1.0)
    assert np.abs(side).max() == pytest.approx(HULL_BEAM)  # beam/2 of a 2 L hull
    assert side[np.argmax(along)] == pytest.approx(0.0, abs=1e-12)  # the nose is on the axis


def test_fin_trailing_edge_swings_to_minus_y_for_positive_rudder():
    """Lift towards +y (Y_δ > 0) needs the trailing edge turned to the -y side."""
    from auvtrack.plotting.run import FIN_CHORD, fin
    seg = fin(0.0, 0.0, 0.0, -0.5, 20.0)
    assert seg[0] == pytest.approx([-0.5, 0.0])
    tail = seg[1] - seg[0]
    assert tail == pytest.approx([-FIN_CHORD * math.cos(math.radians(20)),
                                  -FIN_CHORD * math.sin(math.radians(20))])


def test_top_down_panel_draws_track_and_path_with_equal_axes():
    import matplotlib.pyplot as plt
    from auvtrack.plotting.run import N_HULLS, draw_top_down
    r = short_seed_run()
    fig, ax = plt.subplots()
    draw_top_down(ax, r)
    lines = ax.get_lines()
    assert np.array_equal(lines[1].get_xdata(), r.column("x_L"))
    assert np.array_equal(lines[1].get_ydata(), r.column("y_L"))
    assert np.array_equal(lines[0].get_ydata(), r.column("y_d_L"))  # desired y_d under x(t)
    assert len(ax.patches) == N_HULLS
    assert ax.get_aspect() == 1.0
    plt.close(fig)


def test_animation_gif_frames_show_hull_and_rudders(tmp_path):
    from PIL import Image
    from auvtrack.plotting.run import animate
    r = short_seed_run()
    out = tmp_path / "run.gif"
    assert animate(r, out, n_frames=12) == 12
    im = Image.open(out)
    assert im.n_frames == 12 and im.size == (720, 648)
    im.seek(6)
    rgb = np.asarray(im.convert("RGB")).astype(int)
    red = np.all(np.abs(rgb - [214, 39, 40]) < 40, axis=-1)  # C3: the stern rudder
    assert red.sum() > 20
    assert not [p for p in tmp_path.iterdir() if p.name != "run.gif"]


def test_cli_animate(tmp_path, capsys, monkeypatch):
    from auvtrack.cli import main
    gif = tmp_path / "a.gif"
    base = ["run", "--scenario", "seed-ct", "--set", "settings.t_final=1"]
    assert main([*base, "--animate", str(gif)]) == 0
    assert gif.read_bytes()[:6] == b"GIF89a"
    assert f"wrote {gif}" in capsys.readouterr().out
    for name, message in (("a.avi", "give a .gif or .mp4"), ("b.mp4", "mp4 needs ffmpeg")):
        monkeypatch.setattr("auvtrack.plotting.run.ffmpeg_exe", lambda: None)
        assert main([*base, "--animate", str(tmp_path / name)]) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1
        assert not (tmp_path / name).exists()


def test_animation_mp4_decodes_to_the_frames_drawn(tmp_path):
    """--animate out.mp4 (system ffmpeg, or imageio-ffmpeg's): the file decodes (ffmpeg back
    to raw RGB) to as many frames as were drawn, of the GIF's size, each within a few grey
    levels of the same frame of the GIF (two encoders of one drawing)."""
    import subprocess
    from PIL import Image
    from auvtrack.plotting.run import animate, ffmpeg_exe
    exe = ffmpeg_exe()
    if exe is None:
        pytest.skip("no ffmpeg: neither on the PATH nor imageio-ffmpeg (the video extra)")
    r = short_seed_run()
    mp4, gif = tmp_path / "run.mp4", tmp_path / "run.gif"
    assert animate(r, mp4, n_frames=10) == 10 == animate(r, gif, n_frames=10)
    assert mp4.read_bytes()[4:8] == b"ftyp"
    raw = subprocess.run([exe, "-loglevel", "error", "-i", str(mp4), "-f", "rawvideo",
                          "-pix_fmt", "rgb24", "-"], capture_output=True, check=True).stdout
    w, h = Image.open(gif).size
    video = np.frombuffer(raw, np.uint8).reshape(-1, h, w, 3).astype(int)
    assert len(video) == 10
    im = Image.open(gif)
    for k in (0, 5, 9):
        im.seek(k)
        drawn = np.asarray(im.convert("RGB")).astype(int)
        assert np.mean(np.abs(video[k] - drawn)) < 4.0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.gif", "run.mp4"]


# --- closed loops ---------------------------------------------------------------------

def closed_form(e0, ed0, lam, t):
    """Solution of ë + 2λė + λ²e = 0 (seed Eq. 8 with zero right-hand side)."""
    return (e0 + (ed0 + lam * e0) * t) * np.exp(-lam * t)


def path_scenario(controller, path, initial, t_final, dt=0.01, **kw):
    return Scenario(vehicle=PHYSICAL, controller=controller, reference=path, initial=initial,
                    rudders=kw.pop("rudders", Rudders(limit_deg=math.inf)),
                    settings=Settings(dt=dt, t_final=t_final, save_every=kw.pop("save_every", 10)),
                    **kw)


def test_fully_actuated_computed_torque_follows_eq_8_in_the_path_frame():
    """Exact computed torque on a straight leg at 30°: the cross-track error e and the heading
    error ψ - χ_p follow the closed-form solution of Eq. (8) (K_p = λ², K_v = 2λ) to 1e-6."""
    lam = (1.0, 1.5)
    chi = math.radians(30.0)
    path = Path(waypoints=((0, 0), (80 * math.cos(chi), 80 * math.sin(chi))))
    sc = path_scenario(ComputedTorque(lam=lam, design=PHYSICAL.coefficients), path,
                       Initial(x=0.0, y=1.0, psi_deg=20.0), t_final=10.0)
    r = simulate(sc)
    assert r.stable
    psi_r0 = math.radians(20.0) - chi
    e = closed_form(math.cos(chi), math.sin(psi_r0), lam[0], r.t)  # ė(0) = u sin ψ_r(0)
    ep = closed_form(psi_r0, 0.0, lam[1], r.t)
    assert np.max(np.abs(r.column("cross_track_error_L") - e)) < 1e-6
    assert np.max(np.abs(np.radians(r.column("error_psi_deg")) - ep)) < 1e-6
    assert r.metrics["max_cross_track_error_L"] == pytest.approx(math.cos(chi), abs=1e-12)


def los_closed_loop_matrix(c, lam, delta):
    """Linearization of LOS + heading computed torque + free sway at e = ψ_r = v = r = 0:
    the matrix of d/dt [e, ψ_r, v, r] (Eqs. 21-25 with ψ_d - χ_p = -e/Δ)."""
    m = c.model_matrices()
    a, b, u = m["a"], m["b"], c.u
    e_dot = np.array([0.0, u, 1.0, 0.0])
    nu = (u * e_dot / delta ** 2 - 2 * lam * (np.array([0, 0, 0, 1.0]) + e_dot / delta)
          - lam ** 2 * np.array([1 / delta, 1.0, 0, 0]))
    rudder = (nu - np.array([0, 0, a[1, 0] * u, a[1, 1] * u])) / (b[1, 0] * u * u)
    return np.array([e_dot, [0, 0, 0, 1.0],
                     np.array([0, 0, a[0, 0] * u, a[0, 1] * u]) + b[0, 0] * u * u * rudder, nu])


def test_line_of_sight_cross_track_error_decays_at_u_over_lookahead():
    """Small errors, heading loop (λ = 3) much faster than u/Δ = 0.1: e decays as e^(-σt)
    with σ the slowest pole of the linearized closed loop (to 1e-4), within 3 % of u/Δ (the
    rest is the free sway's sideslip), and σ → u/Δ as the sway is made stiffer."""
    delta, lam = 10.0, 3.0
    path = Path(waypoints=((0, 0), (200, 0)), guidance="los", lookahead=delta)
    ctl = HeadingComputedTorque(lam=lam, design=PHYSICAL.coefficients)
    r = simulate(path_scenario(ctl, path, Initial(y=0.1, psi_deg=0.0), t_final=60.0,
                               rudders=Rudders(limit_deg=30)))
    e, t = r.column("cross_track_error_L"), r.t
    window = (t > 10) & (t < 50)
    rate = -np.polyfit(t[window], np.log(np.abs(e[window])), 1)[0]
    slowest = -max(np.linalg.eigvals(los_closed_loop_matrix(PHYSICAL.coefficients, lam, delta)).real)
    assert rate == pytest.approx(slowest, rel=1e-4)
    assert rate == pytest.approx(1 / delta, rel=0.03)
    stiff = PHYSICAL.coefficients.replace(Y_v=10 * PHYSICAL.coefficients.Y_v)
    stiff_rate = -max(np.linalg.eigvals(los_closed_loop_matrix(stiff, lam, delta)).real)
    assert abs(stiff_rate - 1 / delta) < 0.2 * abs(rate - 1 / delta)


def los_offset_in_a_cross_current(c, speed, lam, delta, velocity):
    """Steady cross-track error of proportional LOS + heading computed torque on a leg along
    x in a constant current of ``speed`` U toward +y, derived from the model.

    At rest in the path frame (v̇ = ṙ = 0, r = 0) Eqs. (21)-(22) give v_w = δ = 0 (sway
    through the water: the vehicle flies straight through the water, a uniform current
    needs no force). ė = u sin ψ + v_w cos ψ + V = 0 then gives the crab angle
    ψ = -β, β = asin(V/u). δ = 0 in Eq. (29) solved for δ needs ν = a21 u v_m: the law
    measures v_m = v_w = 0 through the water, or v_m = V cos β over ground, so it holds
    ψ̃ = -a21 u v_m/λ². With ψ_d = ψ - ψ̃ = -atan(e/Δ): e = Δ tan(β + ψ̃) (= Δ tan β for a
    water-track law)."""
    u = c.u
    beta = math.asin(speed / u)
    v_meas = 0.0 if velocity == "water" else speed * math.cos(beta)
    psi_err = -c.model_matrices()["a"][1, 0] * u * v_meas / lam ** 2
    return delta * math.tan(beta + psi_err)


@pytest.mark.parametrize("velocity", ["water", "ground"])
def test_proportional_los_keeps_an_offset_in_a_cross_current_and_ilos_removes_it(velocity):
    """A constant cross-current of 0.1 U: proportional LOS settles at the closed-form offset
    (Δ tan β through the water), integral LOS drives the tail's |e| below 1e-3 L and holds
    the crab angle -β in its integral."""
    lam, delta, speed = 2.0, 4.0, 0.1
    cur = Current(speed_U=speed, direction_deg=90.0, velocity=velocity)
    tails = {}
    for guidance in ("los", "ilos"):
        path = Path(waypoints=((0, 0), (400, 0)), guidance=guidance, lookahead=delta)
        sc = path_scenario(HeadingComputedTorque(lam=lam, design=PHYSICAL.coefficients), path,
                           Initial(psi_deg=0.0), t_final=200.0, rudders=Rudders(limit_deg=30),
                           current=cur)
        r = simulate(sc)
        assert r.stable
        tails[guidance] = r.metrics["tail_max_cross_track_error_L"]
        if guidance == "los":
            expected = los_offset_in_a_cross_current(PHYSICAL.coefficients, speed, lam, delta,
                                                     velocity)
            assert r.column("cross_track_error_L")[-1] == pytest.approx(expected, rel=1e-6)
        else:
            beta = math.asin(speed / PHYSICAL.coefficients.u)
            assert r.column("psi_deg")[-1] == pytest.approx(-math.degrees(beta), abs=0.05)
    assert tails["ilos"] <= 1e-3 < 0.3 < tails["los"]


def test_fully_actuated_computed_torque_meets_a_cross_current_by_sideslip():
    """Computed torque on a leg at 30° in a constant current (components V_t along, V_n
    across the path): ÿ of Eq. (28) is unchanged by a constant current, so e and ψ - χ_p
    still follow Eq. (8) in closed form, e from ė(0) = u sin ψ_r(0) + V_n over ground; at
    rest the sideslip through the water is v = -V_n. The along-track state keeps up with
    the projection when the current runs along the path."""
    lam = (1.0, 1.5)
    chi = math.radians(30.0)
    path = Path(waypoints=((0, 0), (120 * math.cos(chi), 120 * math.sin(chi))))
    cur = Current(speed_U=0.2, direction_deg=75.0)
    v_n = 0.2 * math.sin(math.radians(75.0) - chi)
    sc = path_scenario(ComputedTorque(lam=lam, design=PHYSICAL.coefficients), path,
                       Initial(x=0.0, y=1.0, psi_deg=20.0), t_final=20.0, current=cur)
    r = simulate(sc)
    assert r.stable
    psi_r0 = math.radians(20.0) - chi
    e = closed_form(math.cos(chi), math.sin(psi_r0) + v_n, lam[0], r.t)
    ep = closed_form(psi_r0, 0.0, lam[1], r.t)
    assert np.max(np.abs(r.column("cross_track_error_L") - e)) < 1e-6
    assert np.max(np.abs(np.radians(r.column("error_psi_deg")) - ep)) < 1e-6
    assert r.column("v_U")[-1] == pytest.approx(-v_n, abs=1e-4)
    assert np.max(np.abs(r.column("along_track_L") - r.controller_states[:, 0])) < 1e-6


def test_path_metrics_agree_with_the_saved_series():
    from auvtrack.config.scenarios import load_scenario
    r = simulate(load_scenario("path-straight-los", ["settings.save_every=1"]))
    m, tab = r.metrics, r.table()
    e, s = tab["cross_track_error_L"], tab["along_track_L"]
    assert m["max_cross_track_error_L"] == pytest.approx(np.abs(e).max(), rel=1e-12)
    assert m["rms_cross_track_error_L"] == pytest.approx(math.sqrt(np.mean(e * e)), rel=1e-12)
    assert m["max_cross_track_error_L"] == m["max_error_y_L"]  # the y errors are e on a path
    assert m["path_length_L"] == 80.0 and m["along_track_progress_L"] == 80.0
    assert m["time_to_finish_T"] == pytest.approx(r.t[np.argmax(s >= 80.0)], abs=1e-12)
    assert (m["waypoints_reached"], m["waypoints_total"]) == (2, 2)
    assert np.max(np.abs(tab["along_track_L"] - r.controller_states[:, 0])) < 1e-9  # s state
    cut = simulate(load_scenario("path-straight-los", ["settings.t_final=40"])).metrics
    assert cut["time_to_finish_T"] is None and cut["waypoints_reached"] == 1
    assert cut["path_completed_fraction"] == pytest.approx(cut["along_track_progress_L"] / 80)


@pytest.mark.parametrize("name", ["path-straight-los", "path-lawnmower-ilos",
                                  "path-straight-seed-ct"])
def test_builtin_path_scenarios(name):
    """Each finishes its path within the rudder limit, every waypoint passed, on track."""
    from auvtrack.config.scenarios import load_scenario
    sc = load_scenario(name)
    r = simulate(sc)
    m = r.metrics
    assert r.stable, m["reason"]
    assert m["waypoints_reached"] == m["waypoints_total"]
    assert m["time_to_finish_T"] is not None and m["time_to_finish_T"] < sc.settings.t_final
    assert m["saturated_fraction"] == 0.0
    bound = {"path-straight-los": 1e-6, "path-lawnmower-ilos": 0.1,
             "path-straight-seed-ct": 1e-6}[name]
    assert abs(r.column("cross_track_error_L")[-1]) < bound


def test_batch_runs_paths_as_single_runs_do():
    from auvtrack.config.scenarios import load_scenario
    from auvtrack.engine.batch import simulate_batch
    scs = [load_scenario("path-straight-los"),
           load_scenario("path-straight-los", ["initial.y=-1.5", "reference.guidance=ilos"]),
           load_scenario("path-lawnmower-ilos")]
    batch = simulate_batch(scs, save_every=0)
    for sc, m in zip(scs, batch.metrics):
        assert m == simulate(sc).metrics


@pytest.mark.parametrize("change, message", [
    (dict(reference=Path(waypoints=((0, 0), (20, 0), (20, 20)), fillet_radius=0.5,
                         guidance="los")),
     "fillet_radius = 0.5 L is tighter than this vehicle turns within 67% of its 30 deg rudder "
     "limit: use at least 1.14 L"),
    (dict(reference=Path(waypoints=((0, 0), (20, 0)), guidance="tangent")),
     "guidance = 'tangent' gives a heading law ('heading_computed_torque') no cross-track"),
    (dict(controller=ComputedTorque(), reference=Path(waypoints=((0, 0), (20, 0)),
                                                      guidance="ilos")),
     "guidance = 'ilos' with a law on both rudders"),
    (dict(controller=SlidingMode()), "it takes kind = 'computed_torque', not 'sliding'"),
    (dict(controller=AdaptiveComputedTorque(lam=(3.0, 3.0), phi=(1.0, 1.0)),
          reference=Path(waypoints=((0, 0), (20, 0)))), "does not take the adaptive law"),
])
def test_path_and_law_mismatches_are_refused_in_one_line(change, message):
    base = dict(vehicle=PHYSICAL, controller=HeadingComputedTorque(design=PHYSICAL.coefficients),
                reference=Path(waypoints=((0, 0), (20, 0)), guidance="los"),
                rudders=Rudders(limit_deg=30))
    with pytest.raises(ValueError, match=re.escape(message)) as err:
        Scenario(**{**base, **change}).kernel_inputs()
    assert "\n" not in str(err.value)


def test_path_scenario_file_errors_are_one_line(tmp_path, capsys):
    from auvtrack.cli import main
    f = tmp_path / "p.toml"
    f.write_text('vehicle = "seed-physical"\n[controller]\nkind = "heading_computed_torque"\n'
                 '[reference]\nkind = "path"\nwaypoints = [[0, 0], [10, 0], [10, 1]]\n'
                 'fillet_radius = 2\nguidance = "los"\n')
    assert main(["run", "--scenario", str(f), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "does not fit on the leg from waypoint 1 (10, 0) to 2 (10, 1)" in err
    assert err.count("\n") == 1 and not (tmp_path / "o").exists()
    f.write_text(f.read_text().replace("[[0, 0], [10, 0], [10, 1]]", "[[0, 0], [10]]"))
    assert main(["run", "--scenario", str(f)]) == 2
    assert "waypoint 1 must be [x, y]" in capsys.readouterr().err


def test_cli_run_of_a_path_writes_its_frame_columns(tmp_path, capsys):
    import csv
    from auvtrack.cli import main
    out = tmp_path / "o"
    assert main(["run", "--scenario", "path-straight-seed-ct", "--out", str(out),
                 "--set", "settings.t_final=20"]) == 0
    rows = list(csv.DictReader((out / "timeseries.csv").open()))
    for col in ("cross_track_error_L", "along_track_L", "path_heading_deg", "psi_d_deg"):
        assert col in rows[0]
    assert float(rows[0]["cross_track_error_L"]) == pytest.approx(0.5 * math.cos(math.pi / 6))
    assert float(rows[0]["path_heading_deg"]) == pytest.approx(30.0)


def test_monte_carlo_on_a_path_with_cross_track_failure_bounds(tmp_path):
    """Path metrics are campaign metrics: a run fails when its tail cross-track error passes
    the bound, and each run is its scenario simulated alone (initial state drawn per run)."""
    from auvtrack.campaign.run import replay, run_campaign
    from auvtrack.config.spec import METRIC_NAMES, load_spec
    assert {"tail_max_cross_track_error_L", "time_to_finish_T"} <= set(METRIC_NAMES)
    spec_file = tmp_path / "spec.toml"
    spec_file.write_text('''
name = "lawnmower-start"
scenario = "path-lawnmower-ilos"
set = ["settings.t_final=40"]
runs = 6
seed = 3
chunk_runs = 3
series_interval_T = 0

[failure]
tail_max_cross_track_error_L = 0.2

[uncertain]
initial.x = {dist = "uniform", low = -3.0, high = 3.0}
initial.y = {dist = "uniform", low = -2.0, high = 2.0}
''')
    spec = load_spec(str(spec_file))
    ds = run_campaign(spec, tmp_path / "mc", workers=1, progress=False).results
    tail = ds["tail_max_cross_track_error_L"].values
    assert np.array_equal(ds["failed"].values, tail > 0.2)
    for run in (0, 4):
        r = replay(spec, run)
        assert r.metrics["tail_max_cross_track_error_L"] == pytest.approx(tail[run], rel=1e-12)
        assert r.scenario.initial.x == pytest.approx(float(ds["input_initial.x"].sel(run=run)))
    for line, message in (("series_interval_T = 0", "series_interval_T = 10"),
                          ("initial.x =", "reference.lookahead =")):
        bad = tmp_path / "bad.toml"
        bad.write_text(spec_file.read_text().replace(line, message))
        with pytest.raises(ValueError, match="metrics only|path is fixed"):
            load_spec(str(bad))


def test_guidance_kernels_cite_what_they_implement():
    from auvtrack.core import heading as kh
    for f in (kg.project, kg.path_frame, kg.guide_none, kg.guide_path,
              kg.los_heading, kh.heading_ct_command):
        doc = f.py_func.__doc__ or ""
        assert re.search(r"Eqs?\. \(\d+|§\d|Serret-Frenet|Børhaug|arc|line", doc), f.__name__


def test_python_laws_refuse_paths():
    from auvtrack.engine.python_loop import simulate_python
    from auvtrack.config.scenarios import load_scenario
    with pytest.raises(ValueError, match="follow a path with a compiled law"):
        simulate_python(load_scenario("path-straight-los"), lambda *a: (0.0, 0.0), 0.1)


def test_a_path_in_si_units():
    """With units = "si" the waypoints, fillet radius, lookahead and the pattern's lengths are
    metres (L = 5.3 m for seed-physical) and the integral gain m/s (U = 1.5 m/s)."""
    from auvtrack.config.scenarios import from_mapping
    base = {"vehicle": "seed-physical", "settings": {"units": "si"},
            "controller": {"kind": "heading_computed_torque"}}
    sc = from_mapping({**base, "reference": {
        "kind": "path", "waypoints": [[0.0, 0.0], [530.0, 0.0], [530.0, 53.0]],
        "fillet_radius": 10.6, "lookahead": 21.2, "integral_gain": 0.375, "guidance": "ilos"}},
        "si.toml")
    p = sc.reference
    assert p.points().tolist() == [[0, 0], [100, 0], [100, 10]]
    assert (p.fillet_radius, p.lookahead, p.integral_gain) == pytest.approx((2.0, 4.0, 0.25))
    lawn = from_mapping({**base, "reference": {
        "kind": "path", "guidance": "los", "fillet_radius": 15.9,
        "pattern": {"start": [53.0, 0.0], "leg_length": 159.0, "spacing": 31.8, "legs": 2}}},
        "si.toml").reference
    assert lawn.points().tolist() == [[10, 0], [40, 0], [40, 6], [10, 6]]


def test_time_reference_shaping_is_refused_for_a_path(capsys):
    from auvtrack.cli import main
    assert main(["run", "--scenario", "path-straight-los", "--set",
                 "reference.shaping=time_scale"]) == 2
    err = capsys.readouterr().err
    assert "a path is shaped by its fillet_radius" in err and err.count("\n") == 1


# --- the LOS term on both rudders, heading PID and LQR, snapshots ---------------------

def test_fully_actuated_los_term_keeps_eq_8_for_e_and_the_new_heading_error():
    """guidance = "los" with computed torque: ψ_d = χ_p - atan(e/Δ). The sway channel is
    untouched, so e follows Eq. (8) with λ1 exactly as with the bare tangent; ψ̈_d uses the
    sway servo's ë = -2λ1 ė - λ1² e, exact on the model, so ψ̃ = ψ_r + atan(e/Δ) follows
    Eq. (8) with λ2 from ψ̃(0) = ψ_r(0) + atan(e0/Δ), dψ̃/dt(0) = -(d/dt rel)(0) =
    Δ ė0/(Δ² + e0²) (at rest, r0 = 0)."""
    lam, delta = (1.0, 1.5), 3.0
    chi = math.radians(30.0)
    path = Path(waypoints=((0, 0), (80 * math.cos(chi), 80 * math.sin(chi))), guidance="los",
                lookahead=delta)
    sc = path_scenario(ComputedTorque(lam=lam, design=PHYSICAL.coefficients), path,
                       Initial(x=0.0, y=1.0, psi_deg=20.0), t_final=10.0)
    r = simulate(sc)
    assert r.stable
    psi_r0 = math.radians(20.0) - chi
    e0, ed0 = math.cos(chi), math.sin(psi_r0)
    e = closed_form(e0, ed0, lam[0], r.t)
    ep = closed_form(psi_r0 + math.atan(e0 / delta), delta * ed0 / (delta ** 2 + e0 ** 2),
                     lam[1], r.t)
    assert np.max(np.abs(r.column("cross_track_error_L") - e)) < 1e-6
    assert np.max(np.abs(np.radians(r.column("error_psi_deg")) - ep)) < 1e-6
    psi_r = np.radians(r.column("psi_deg") - r.column("path_heading_deg"))
    assert np.max(np.abs(psi_r - (ep - np.arctan(e / delta)))) < 1e-6


def heading_loop_matrix(c, delta, rudder_row):
    """d/dt [e, ψ, v, r] of proportional LOS on a leg along x linearized at e = ψ = v = r = 0
    (Eqs. 21-25, ψ_d = -e/Δ, ψ̇_d = -ė/Δ, ψ̈_d = u ė/Δ² from the guided motion), the
    combined stern rudder δ = rudder_row(ψ_d, ψ̇_d, ψ̈_d) · [e, ψ, v, r]."""
    m = c.model_matrices()
    a, b, u = m["a"], m["b"], c.u
    e_dot = np.array([0.0, u, 1.0, 0.0])
    e_row = np.array([1.0, 0, 0, 0])
    rudder = rudder_row(-e_row / delta, -e_dot / delta, u * e_dot / delta ** 2)
    return np.array([e_dot, [0, 0, 0, 1.0],
                     u * np.array([0, 0, a[0, 0], a[0, 1]]) + u * u * b[0, 0] * rudder,
                     u * np.array([0, 0, a[1, 0], a[1, 1]]) + u * u * b[1, 0] * rudder])


def test_line_of_sight_drives_the_heading_lqr_at_its_linearized_rate():
    """LOS + heading LQR (K from python-control), small errors: e decays as e^(-σt) with σ
    the slowest pole of the linearized loop (independent: the matrix built from Eqs.
    21-25, the gains and the LOS angle), to 1e-3, near u/Δ."""
    from auvtrack.control.heading import HeadingLQR
    c, delta = PHYSICAL.coefficients, 10.0
    law = HeadingLQR(design=c)
    k = law.design_gains()[0].ravel()
    m, u = c.model_matrices(), c.u
    psi, v, r_ = (np.eye(4)[i] for i in (1, 2, 3))

    def rudder(psi_d, psi_d_dot, psi_d_ddot):
        ff = (psi_d_ddot - m["a"][1, 1] * u * psi_d_dot) / (m["b"][1, 0] * u * u)
        return ff - (k[0] * (psi - psi_d) + k[1] * v + k[2] * (r_ - psi_d_dot))

    path = Path(waypoints=((0, 0), (200, 0)), guidance="los", lookahead=delta)
    res = simulate(path_scenario(law, path, Initial(y=0.1, psi_deg=0.0), t_final=60.0,
                                 rudders=Rudders(limit_deg=30)))
    assert res.stable
    e, t = res.column("cross_track_error_L"), res.t
    window = (t > 15) & (t < 50)
    rate = -np.polyfit(t[window], np.log(np.abs(e[window])), 1)[0]
    poles = np.linalg.eigvals(heading_loop_matrix(c, delta, rudder))
    assert rate == pytest.approx(-max(poles.real), rel=1e-3)
    assert rate == pytest.approx(u / delta, rel=0.1)


@pytest.mark.parametrize("velocity", ["water", "ground"])
def test_heading_pid_under_los_and_ilos_in_a_cross_current(velocity):
    """Heading PID: its integral removes the steady heading error whatever sway it measures,
    so proportional LOS settles at e = Δ tan β (β = asin(V/u), the crab angle) in both
    measurement modes; ILOS drives the tail's |e| below 1e-3 L."""
    from auvtrack.control.heading import HeadingPID
    delta, speed = 4.0, 0.1
    cur = Current(speed_U=speed, direction_deg=90.0, velocity=velocity)
    law = HeadingPID(design=PHYSICAL.coefficients)
    tails = {}
    for guidance in ("los", "ilos"):
        path = Path(waypoints=((0, 0), (400, 0)), guidance=guidance, lookahead=delta)
        r = simulate(path_scenario(law, path, Initial(psi_deg=0.0), t_final=200.0,
                                   rudders=Rudders(limit_deg=30), current=cur))
        assert r.stable
        tails[guidance] = r.metrics["tail_max_cross_track_error_L"]
        if guidance == "los":
            expected = delta * math.tan(math.asin(speed / PHYSICAL.coefficients.u))
            assert r.column("cross_track_error_L")[-1] == pytest.approx(expected, rel=1e-6)
    assert tails["ilos"] <= 1e-3 < 0.3 < tails["los"]


def test_heading_pid_error_obeys_its_third_order_polynomial():
    """On the exact model the heading PID gives ψ̃''' + k_d ψ̃̈ + k_p ψ̃̇ + k_i ψ̃ = 0: with
    the path's tangent as reference (a leg, LOS far ahead: Δ huge) ψ̃ is the solution of that
    linear ODE from ψ̃(0), ψ̃'(0) = 0, ψ̃''(0) from the law at t = 0 (scipy DOP853)."""
    from auvtrack.control.heading import HeadingPID
    law = HeadingPID(kp=3.0, ki=1.0, kd=3.0, design=PHYSICAL.coefficients)
    path = Path(waypoints=((0, 0), (200, 0)), guidance="los", lookahead=1e9)
    r = simulate(path_scenario(law, path, Initial(psi_deg=10.0), t_final=10.0))
    ep0 = math.radians(10.0)
    sol = solve_ivp(lambda t, z: [z[1], z[2], -3.0 * z[2] - 3.0 * z[1] - 1.0 * z[0]],
                    (0, 10), [ep0, 0.0, -3.0 * ep0], t_eval=r.t, rtol=1e-12, atol=1e-14,
                    method="DOP853")
    assert np.max(np.abs(np.radians(r.column("error_psi_deg")) - sol.y[0])) < 1e-6


def test_snapshot_of_a_path_run_is_what_the_law_sees():
    """On a path, Simulation.snapshot gives the measurement in the path frame (e = y on a
    leg along x) and the guidance's reference: ψ_d - χ_p = -atan(e/Δ) (proportional LOS),
    ψ̇_d = -Δ ė/(Δ² + e²), the same reference the run saves at that step."""
    from auvtrack.core import controllers as kc
    from auvtrack.config.scenarios import load_scenario
    from auvtrack.engine.simulate import Simulation
    sc = load_scenario("path-straight-los", ["settings.save_every=1", "current.speed_U=0.1",
                                             "current.direction_deg=60"])
    saved = simulate(sc)
    sim = Simulation(sc)
    sim.advance(700)
    meas, ref, x = sim.snapshot()
    delta, (cx, cy) = sc.reference.lookahead, sc.current.velocity_U()
    e = x[1]
    e_dot = math.sin(x[2]) + x[3] * math.cos(x[2]) + cy  # u = 1 U, over ground
    assert (meas[kc.MY], meas[kc.MPSI], meas[kc.MYDOT]) == pytest.approx((e, x[2], e_dot),
                                                                         abs=1e-12)
    assert ref[3] == pytest.approx(-math.atan(e / delta), abs=1e-12)
    assert ref[4] == pytest.approx(-delta * e_dot / (delta ** 2 + e ** 2), abs=1e-12)
    assert abs(ref[3]) > 0.01
    assert np.allclose(np.radians(saved.references[700, 3:5]), ref[3:5], atol=1e-12)
