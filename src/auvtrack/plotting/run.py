"""Figures of a run (matplotlib, Agg backend): the seed's Figs. 2-4 layout of errors and
rudders, a top-down x-y panel of the vehicle's track against the desired path, and a
top-down animation (GIF with Pillow, mp4 with ffmpeg: the system's, or the static binary of
the ``video`` extra, imageio-ffmpeg)."""
from __future__ import annotations

import io
import math
import shutil
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from auvtrack.engine.simulate import Result  # noqa: E402

HULL_BEAM = 0.13      # hull outline: beam per length (an AUV of L/D ≈ 7.5)
FIN_CHORD = 0.2       # rudder fins drawn with this chord (L)
FIN_SCALE = 1.0       # drawn fin angle per rudder angle
N_HULLS = 14          # hull outlines along a track in the run figure
ANIMATION_FRAMES = 160
ANIMATION_FPS = 16
ANIMATION_FORMATS = (".gif", ".mp4")
HULL_VIEW_FRACTION = 1 / 25  # hulls are drawn at least this share of the view's size
TRACK_COLOR, PATH_COLOR = "C0", "0.45"


def png_bytes(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def plot_signal(ax, result: Result, column: str, label: str | None = None, **kw):
    ax.plot(result.t, result.column(column), label=label, **kw)


# --- top-down view -----------------------------------------------------------------

def hull_outline(x: float, y: float, psi_rad: float, length: float = 1.0) -> np.ndarray:
    """(n, 2) closed outline of a torpedo hull of ``length`` L centred at (x, y), heading ψ:
    an ogive nose, a parallel middle body and a tapered tail."""
    xi = np.linspace(-0.5, 0.5, 41)
    half = 0.5 * HULL_BEAM * np.where(
        xi > 0.25, np.sqrt(np.clip(1 - ((xi - 0.25) / 0.25) ** 2, 0, 1)),
        np.where(xi < -0.25, 1 - 0.8 * (np.clip(-0.25 - xi, 0, None) / 0.25) ** 1.5, 1.0))
    body = np.concatenate([np.column_stack([xi, half]), np.column_stack([xi[::-1], -half[::-1]])])
    c, s = math.cos(psi_rad), math.sin(psi_rad)
    pts = body * length
    return np.column_stack([x + c * pts[:, 0] - s * pts[:, 1], y + s * pts[:, 0] + c * pts[:, 1]])


def fin(x: float, y: float, psi_rad: float, station: float, delta_deg: float) -> np.ndarray:
    """(2, 2) segment of a rudder hinged at ``station`` (L from the centre along the hull),
    trailing aft and turned by δ: a positive δ swings the trailing edge to the hull's -y side,
    so that its lift is towards +y (Y_δ > 0)."""
    hx, hy = x + station * math.cos(psi_rad), y + station * math.sin(psi_rad)
    a = psi_rad + math.pi + math.radians(FIN_SCALE * float(np.clip(delta_deg, -90, 90)))
    return np.array([[hx, hy], [hx + FIN_CHORD * math.cos(a), hy + FIN_CHORD * math.sin(a)]])


def desired_track(result: Result) -> tuple[np.ndarray, str]:
    """(n, 2) desired x-y track and its label: the path, or for a y_d(t) reference the
    curve (x(t), y_d(t)) under the vehicle's own x."""
    ref = result.scenario.reference
    if ref.is_path:
        return ref.polyline(), "path"
    return np.column_stack([result.column("x_L"), result.column("y_d_L")]), "y_d(t) at the vehicle's x"


def hull_scale(*coords) -> float:
    """Drawing scale of the 1 L hull: 1, or larger in a view so wide that it would vanish."""
    span = max((np.ptp(c) for c in coords if len(c)), default=0.0)
    return max(1.0, HULL_VIEW_FRACTION * span)


def draw_top_down(ax, result: Result, n_hulls: int = N_HULLS) -> float:
    """Track (solid) against the desired path (dashed), hull outlines at equal time
    intervals, equal axes. Returns the hulls' drawing scale (see :func:`hull_scale`)."""
    x, y = result.column("x_L"), result.column("y_L")
    psi = np.radians(result.column("psi_deg"))
    want, label = desired_track(result)
    ax.plot(want[:, 0], want[:, 1], "--", color=PATH_COLOR, lw=1.2, label=f"desired ({label})")
    ax.plot(x, y, color=TRACK_COLOR, lw=1.3, label="vehicle")
    scale = hull_scale(x, y, want[:, 0], want[:, 1])
    if len(x):
        for i in np.unique(np.linspace(0, len(x) - 1, n_hulls).round().astype(int)):
            hull = hull_outline(x[i], y[i], psi[i], scale)
            ax.fill(hull[:, 0], hull[:, 1], facecolor="none", edgecolor="k", lw=0.8)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [L]")
    ax.set_ylabel("y [L] (starboard down)")
    ax.invert_yaxis()  # seen from above: +y is to starboard of +x, ψ > 0 turns clockwise
    ax.grid(alpha=0.3)
    return scale


def _error_panels(result: Result):
    if "cross_track_error_L" in result.table():
        return [("error_psi_deg", "(a) heading error psi - psi_d [deg]"),
                ("cross_track_error_L", "(b) cross-track error e [L]")]
    return [("error_psi_deg", "(a) heading error psi~ [deg]"),
            ("error_y_L", "(b) sway error y~ [L]")]


def run_figure(result: Result, title: str | None = None) -> bytes:
    """(a) ψ̃, (b) ỹ (or the cross-track error), (c) δs, (d) δb (command dashed, applied
    solid), (e) the top-down track."""
    estimated = "y_est_L" in result._columns  # a law on a navigation filter's estimate
    fig = plt.figure(figsize=(10, 14 if estimated else 10.5))
    grid = fig.add_gridspec(4 if estimated else 3, 2,
                            height_ratios=(1, 1, 1.5, 1) if estimated else (1, 1, 1.5))
    axes = [fig.add_subplot(grid[i // 2, i % 2]) for i in range(4)]
    for ax in axes[1:]:
        ax.sharex(axes[0])
    panels = _error_panels(result) + [("delta_s", "(c) stern rudder delta_s [deg]"),
                                      ("delta_b", "(d) bow rudder delta_b [deg]")]
    for ax, (col, label) in zip(axes, panels):
        if col.startswith("delta"):
            plot_signal(ax, result, f"{col}_cmd_deg", "command", ls="--", lw=1)
            plot_signal(ax, result, f"{col}_deg", "applied", lw=1.2)
            ax.legend(loc="best", fontsize=8)
        else:
            plot_signal(ax, result, col, lw=1.2)
        ax.set_title(label, fontsize=10)
        ax.grid(alpha=0.3)
    for ax in axes[2:]:
        ax.set_xlabel("t [T = L/U]")
    top = fig.add_subplot(grid[2, :])
    scale = draw_top_down(top, result)
    drawn = f" (drawn {scale:.2g}x the hull's length)" if scale > 1 else ""
    top.set_title(f"(e) top-down track, hull outlines at equal time intervals{drawn}",
                  fontsize=10)
    top.legend(loc="best", fontsize=8)
    if estimated:
        _estimate_panels(fig, grid, result, axes[0])
    fig.suptitle(title or f"{result.scenario.name}: {result.metrics['verdict']}", fontsize=11)
    fig.tight_layout()
    return png_bytes(fig)


def _estimate_panels(fig, grid, result, share) -> None:
    """(f) y, (g) ψ: the filter's estimate minus the truth, with its ±2σ band (a
    consistent filter keeps the error inside about 95 % of the time)."""
    t = result.t
    for i, (stem, unit, label) in enumerate((("y", "L", "(f) y estimate - truth [L]"),
                                             ("psi", "deg", "(g) psi estimate - truth [deg]"))):
        ax = fig.add_subplot(grid[3, i], sharex=share)
        err = result.column(f"{stem}_est_{unit}") - result.column(f"{stem}_{unit}")
        if stem == "psi":
            err = (err + 180.0) % 360.0 - 180.0
        band = 2.0 * result.column(f"{stem}_est_std_{unit}")
        ax.fill_between(t, -band, band, color="tab:blue", alpha=0.2, lw=0, label="±2σ")
        ax.plot(t, err, lw=0.8, color="tab:red", label="estimate - truth")
        ax.set_title(label, fontsize=10)
        ax.set_xlabel("t [T = L/U]")
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)


# --- animation ----------------------------------------------------------------------

def ffmpeg_exe() -> str | None:
    """The ffmpeg to encode mp4 with: the one on the PATH, else imageio-ffmpeg's static
    binary (``pip install 'auvtrack[video]'``), else None."""
    exe = shutil.which("ffmpeg")
    if exe is not None:
        return exe
    try:
        import imageio_ffmpeg
        return imageio_ffmpeg.get_ffmpeg_exe()
    except Exception:  # not installed, or no binary for this platform
        return None


def animation_format(path: Path) -> str:
    """The writer for ``path`` (by suffix), or ValueError (one line) if it cannot be made."""
    suffix = Path(path).suffix.lower()
    if suffix not in ANIMATION_FORMATS:
        raise ValueError(f"--animate {path}: give a .gif or .mp4 file name")
    if suffix == ".mp4" and ffmpeg_exe() is None:
        raise ValueError(f"--animate {path}: mp4 needs ffmpeg on the PATH or "
                         "pip install 'auvtrack[video]' (or write a .gif)")
    if suffix == ".gif":
        try:
            import PIL  # noqa: F401
        except ImportError:
            raise ValueError(f"--animate {path}: GIF needs Pillow: pip install pillow") from None
    return suffix[1:]


def animation_frames(result: Result, n_frames: int = ANIMATION_FRAMES) -> np.ndarray:
    """Indices of the saved samples shown, evenly spaced in time."""
    n = len(result.t)
    return np.unique(np.linspace(0, n - 1, min(n, n_frames)).round().astype(int))


def animate(result: Result, path: Path, n_frames: int = ANIMATION_FRAMES,
            fps: int = ANIMATION_FPS) -> int:
    """Write a top-down animation of the run to ``path`` (.gif or .mp4), atomically: the
    hull with its stern and bow rudders turned by their applied angles, the track so far,
    and the rudder angles against time. Returns the number of frames.

    The still parts are rendered once; each frame redraws only the moving artists on a
    copy of that background (matplotlib's blitting), then Pillow or ffmpeg encodes."""
    from auvtrack.config import files as aio

    fmt = animation_format(path)
    frames = animation_frames(result, n_frames)
    if len(frames) == 0:
        raise ValueError("the run saved no samples to animate (settings.save_every = 0)")
    x, y = result.column("x_L"), result.column("y_L")
    psi = np.radians(result.column("psi_deg"))
    ds, db = result.column("delta_s_deg"), result.column("delta_b_deg")
    t = result.t
    fig = plt.figure(figsize=(8, 7.2), dpi=90)
    grid = fig.add_gridspec(2, 1, height_ratios=(3, 1))
    ax = fig.add_subplot(grid[0])
    want, label = desired_track(result)
    ax.plot(want[:, 0], want[:, 1], "--", color=PATH_COLOR, lw=1.2, label=f"desired ({label})")
    allx = np.concatenate([x, want[:, 0]])
    ally = np.concatenate([y, want[:, 1]])
    pad = 1.0
    ax.set_xlim(allx.min() - pad, allx.max() + pad)
    ax.set_ylim(ally.min() - pad, ally.max() + pad)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x [L]")
    ax.set_ylabel("y [L] (starboard down)")
    ax.invert_yaxis()  # seen from above: +y is to starboard of +x, ψ > 0 turns clockwise
    ax.grid(alpha=0.3)
    moving = dict(animated=True)
    track, = ax.plot([], [], color=TRACK_COLOR, lw=1.3, label="vehicle", **moving)
    hull = ax.fill([0], [0], facecolor="0.85", edgecolor="k", lw=1.0, **moving)[0]
    stern_fin, = ax.plot([], [], color="C3", lw=2.5, solid_capstyle="round",
                         label="stern rudder", **moving)
    bow_fin, = ax.plot([], [], color="C2", lw=2.5, solid_capstyle="round", label="bow rudder",
                       **moving)
    text = ax.text(0.01, 0.99, "", transform=ax.transAxes, va="top", fontsize=9,
                   family="monospace", bbox=dict(facecolor="white", alpha=0.8, lw=0), **moving)
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title(f"{result.scenario.name}: top-down view", fontsize=10)
    rax = fig.add_subplot(grid[1])
    rax.plot(t, ds, color="C3", lw=1, label="delta_s")
    rax.plot(t, db, color="C2", lw=1, label="delta_b")
    cursor = rax.axvline(t[0], color="k", lw=0.8, **moving)
    rax.set_xlabel("t [T = L/U]")
    rax.set_ylabel("applied rudder [deg]")
    rax.legend(loc="upper right", fontsize=8)
    rax.grid(alpha=0.3)
    fig.tight_layout()
    canvas = fig.canvas
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    scale = hull_scale(allx, ally)
    images = []
    for i in frames:
        hull.set_xy(hull_outline(x[i], y[i], psi[i], scale))
        stern_fin.set_data(*_scaled_fin(x[i], y[i], psi[i], -0.5 * scale, ds[i], scale).T)
        bow_fin.set_data(*_scaled_fin(x[i], y[i], psi[i], 0.3 * scale, db[i], scale).T)
        track.set_data(x[:i + 1], y[:i + 1])
        cursor.set_xdata([t[i], t[i]])
        text.set_text(f"t = {t[i]:7.2f} T\ndelta_s = {ds[i]:+7.2f} deg\n"
                      f"delta_b = {db[i]:+7.2f} deg")
        canvas.restore_region(background)
        for artist in (track, hull, stern_fin, bow_fin, text):
            ax.draw_artist(artist)
        rax.draw_artist(cursor)
        images.append(np.asarray(canvas.buffer_rgba())[..., :3].copy())
    plt.close(fig)
    data = _encode_gif(images, fps) if fmt == "gif" else _encode_mp4(images, fps)
    aio.atomic_write_bytes(Path(path), data)
    return len(frames)


def _encode_gif(images, fps: int) -> bytes:
    from PIL import Image

    # one palette for every frame, from the last (it holds the whole track)
    palette = Image.fromarray(images[-1]).quantize(colors=96, method=Image.Quantize.MEDIANCUT)
    frames = [Image.fromarray(im).quantize(palette=palette, dither=Image.Dither.NONE)
              for im in images]
    buf = io.BytesIO()
    frames[0].save(buf, format="GIF", save_all=True, append_images=frames[1:],
               duration=int(round(1000 / fps)), loop=0)
    return buf.getvalue()


def _encode_mp4(images, fps: int) -> bytes:
    import subprocess

    h, w, _ = images[0].shape
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "animation.mp4"
        cmd = [ffmpeg_exe(), "-loglevel", "error", "-y", "-f", "rawvideo", "-pix_fmt", "rgb24",
               "-s", f"{w}x{h}", "-r", str(fps), "-i", "-", "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2",
               "-pix_fmt", "yuv420p", "-vcodec", "libx264", str(out)]
        proc = subprocess.run(cmd, input=b"".join(im.tobytes() for im in images),
                              capture_output=True)
        if proc.returncode != 0:
            raise ValueError(f"ffmpeg failed: {proc.stderr.decode(errors='replace').strip()[:200]}")
        return out.read_bytes()


def _scaled_fin(x, y, psi, station, delta_deg, scale):
    seg = fin(x, y, psi, station, delta_deg)
    return seg[0] + (seg - seg[0]) * scale
