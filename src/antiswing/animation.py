"""``antiswing animate``: trolley, rope and payload moving on the rail, as GIF or MP4.

One row per controller (stacked rails, the same scenario and time base): on the left the
crane to scale -- the rail with its limits +-chi (red end stops), the target x_f, the
trolley, the rope and the payload -- with the swing angle, the position and the margin to
+chi written beside it; on the right x(t), theta(t) and the force F(t) drawn up to the
current time, theta and F on the same scale in every row, so that the controllers compare
at a glance.  A time stamp heads the frame.  A trolley at or beyond a limit turns red.

Frames are the state at ``t_j = j / fps`` (the last recorded state at or before t_j: in
sampled mode the control instants, in continuous mode the solver's output), so the
animation runs in real time.  The static parts are drawn once and each frame redraws only
what moves (blitting on matplotlib's Agg canvas, ~30 ms a frame for three rows, against
~110 ms for ``matplotlib.animation``'s writers, which redraw the whole figure).  GIF is
written by Pillow and works everywhere; every frame after the first stores only the pixels
that changed (the others are transparent over the previous frame), which makes the exp1
animation about 2 MB instead of 8; MP4 pipes the frames into ``ffmpeg``, which must
be on the PATH (otherwise a one-line :class:`InputError`, exit code 2).  The file is
written atomically.
"""

from __future__ import annotations

import math
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from .errors import InputError

#: Largest frame rate accepted [1/s] (GIF stores frame durations in 10 ms steps).
MAX_FPS = 100.0
#: Pixels per inch of the frames.
FRAME_DPI = 72
#: Points per trace line (the full trajectory is decimated to this for drawing).
TRACE_POINTS = 1500
#: Figure width, height per controller row and of the heading [in].
FIG_WIDTH = 10.4
ROW_HEIGHT = 2.9
HEAD_HEIGHT = 0.5
#: Font sizes [pt]: tick labels, axis labels, the numbers beside the crane, row titles.
FONT_TICK = 8.5
FONT_LABEL = 9.5
FONT_INFO = 10.0
FONT_TITLE = 12.0



#: What a user without ffmpeg is told to do.
FFMPEG_HINT = ("install the video extra (pip install 'antiswing[video]') or put ffmpeg on "
               "the PATH, or write a .gif")


def find_ffmpeg() -> str | None:
    """Path of an ffmpeg executable: the one on the PATH, else the binary shipped by the
    ``imageio-ffmpeg`` package (the ``video`` extra), else None.

    ``IMAGEIO_FFMPEG_EXE`` (imageio-ffmpeg's override) that names no executable file is
    bad input: a one-line :class:`InputError`, rather than a traceback when it is run.
    """
    import os

    path = shutil.which("ffmpeg")
    if path:
        return path
    env = os.environ.get("IMAGEIO_FFMPEG_EXE")
    if env:
        if not (os.path.isfile(env) and os.access(env, os.X_OK)):
            raise InputError(f"IMAGEIO_FFMPEG_EXE = {env[:80]!r}: not an executable file; "
                             "unset it or point it to an ffmpeg binary")
        return env
    try:
        import imageio_ffmpeg
    except ImportError:
        return None
    try:
        return imageio_ffmpeg.get_ffmpeg_exe()
    except RuntimeError:
        return None

def frame_times(t_end: float, fps: float) -> np.ndarray:
    """Frame instants [s].

    Parameters
    ----------
    t_end : float
        Last simulated time to show [s].
    fps : float
        Frames per second [1/s].

    Returns
    -------
    ndarray
        ``j / fps`` for ``j = 0 .. floor(t_end * fps)``.
    """
    n = int(math.floor(t_end * fps + 1e-9)) + 1
    return np.arange(n) / fps


def frame_indices(time: np.ndarray, t_frames: np.ndarray) -> np.ndarray:
    """Index into ``time`` [s] of the last recorded point at or before each of ``t_frames``
    [s] (after a kick, the post-kick point), clipped to the run."""
    idx = np.searchsorted(time, t_frames, side="right") - 1
    return np.clip(idx, 0, time.size - 1)


def _decimate(t: np.ndarray, y: np.ndarray, n: int = TRACE_POINTS):
    if t.size <= n:
        return t, y
    i = np.linspace(0, t.size - 1, n).round().astype(int)
    return t[i], y[i]


def _num(v: float, spec: str) -> str:
    """``v`` formatted with ``spec``, or in 3-digit scientific notation when huge."""
    return format(v, spec) if abs(v) < 1e5 else format(v, "+.2e")


class _Row:
    """The artists of one controller's row and how to move them to frame ``k``.

    Columns: the crane to scale (equal aspect; a dotted plumb line under the trolley shows
    the swing angle against the rope), a text column (swing angle, position, margin to
    +chi), and x(t) over theta(t) drawn up to the current time.
    """

    TROLLEY_W = 0.08  # [m]
    TROLLEY_H = 0.04  # [m]
    PAYLOAD_R = 0.03  # [m]

    def __init__(self, fig, gs_row, result, color, t_frames, x_lim, y_low, th_span, f_span,
                 *, label=None):
        from matplotlib.patches import Circle, Rectangle

        self.r = result
        self.color = color
        self.chi = chi = result.rail.limit
        self.l = result.scenario.plant.rope_length if result.scenario is not None else 0.8
        self.idx = frame_indices(result.time, t_frames)
        # the hoisting crane (antiswing.hoist_run) records l(t): the rope moves in the film
        rope = result.telemetry.get("rope_length")
        self.l_at = None if rope is None else np.asarray(rope)[self.idx]
        self.t_frames = t_frames
        self.t_end = float(result.time[-1])
        x_f = result.rail.target
        gs = gs_row.subgridspec(3, 3, width_ratios=[1.0, 0.62, 2.3], hspace=0.12,
                                wspace=0.1)
        ax = fig.add_subplot(gs[:, 0])
        ax.set_aspect("equal")
        ax.set_xlim(-x_lim, x_lim)
        ax.set_ylim(y_low, 0.12)
        ax.plot([-chi, chi], [0, 0], color="0.45", lw=3, solid_capstyle="butt", zorder=1)
        for s in (-1, 1):  # end stops just outside |x| < chi
            ax.add_patch(Rectangle((chi if s > 0 else -chi - 0.014, -0.04), 0.014, 0.08,
                                   color="crimson", zorder=2))
            ax.axvline(s * chi, color="crimson", lw=0.8, ls="--", alpha=0.5, zorder=0)
        ax.text(chi, 0.055, r"$+\chi$", color="crimson", ha="center", fontsize=FONT_LABEL)
        ax.text(-chi, 0.055, r"$-\chi$", color="crimson", ha="center", fontsize=FONT_LABEL)
        ax.plot([x_f], [-0.06], marker="^", color="green", ms=6, zorder=3)
        ax.text(x_f - 0.03, -0.07, r"$x_f$", color="green", ha="right", va="top",
                fontsize=FONT_LABEL)
        ax.set_xlabel("x [m]", fontsize=FONT_LABEL, labelpad=1)
        ax.tick_params(labelsize=FONT_TICK)
        ax.set_yticks([])
        ax.set_title((result.controller if label is None else label)
                     + ("" if result.status == "ok" else f" ({result.status})"),
                     fontsize=FONT_TITLE, color=color, loc="left", pad=2, fontweight="bold")
        self.trolley = Rectangle((0, 0), self.TROLLEY_W, self.TROLLEY_H, fc=color, ec="k",
                                 lw=1.0, zorder=4, animated=True)
        ax.add_patch(self.trolley)
        (self.rope,) = ax.plot([], [], color="0.15", lw=1.2, zorder=3, animated=True)
        # the plumb line under the trolley: theta is the angle between it and the rope
        (self.plumb,) = ax.plot([], [], color="0.55", lw=0.8, ls=":", zorder=2, animated=True)
        self.payload = Circle((0, -self.l), self.PAYLOAD_R, fc=color, ec="k", lw=1.0,
                              zorder=5, animated=True)
        ax.add_patch(self.payload)
        ax_txt = fig.add_subplot(gs[:, 1])
        ax_txt.axis("off")
        self.info = ax_txt.text(0.02, 0.5, "", transform=ax_txt.transAxes, fontsize=FONT_INFO,
                                family="monospace", va="center", animated=True)
        # traces: the whole run faint, the part up to now bold; theta and F on the scales
        # shared by every row (th_span [deg], f_span [N])
        ax_x = fig.add_subplot(gs[0, 2])
        ax_th = fig.add_subplot(gs[1, 2], sharex=ax_x)
        ax_f = fig.add_subplot(gs[2, 2], sharex=ax_x)
        t_full, x_full = _decimate(result.time, result.x)
        _, th_full = _decimate(result.time, result.theta_deg)
        _, f_full = _decimate(result.time, result.force)
        ax_x.plot(t_full, x_full, color=color, lw=0.8, alpha=0.25)
        ax_th.plot(t_full, th_full, color=color, lw=0.8, alpha=0.25)
        ax_f.plot(t_full, f_full, color=color, lw=0.8, alpha=0.25)
        for s in (-1, 1):
            ax_x.axhline(s * chi, color="crimson", ls="--", lw=0.8)
        ax_x.axhline(x_f, color="green", ls="-.", lw=0.8)
        ax_th.axhline(0, color="0.6", lw=0.6)
        ax_f.axhline(0, color="0.6", lw=0.6)
        self.x_at = result.x[self.idx]
        self.th_at = result.theta_deg[self.idx]
        self.f_at = result.force[self.idx]
        self.lines, self.dots = [], []
        for a in (ax_x, ax_th, ax_f):
            (line,) = a.plot([], [], color=color, lw=1.4, animated=True)
            (dot,) = a.plot([], [], "o", color=color, ms=3.5, animated=True)
            self.lines.append(line)
            self.dots.append(dot)
        # a diverged run's last point can be astronomically far: scale to the sane part
        x_ok = result.x[np.abs(result.x) <= result.rail.stop]
        x_top = float(np.max(x_ok)) if x_ok.size else chi
        ax_x.set_ylim(-chi - 0.05, max(chi, x_top) + 0.05)
        ax_th.set_ylim(-1.15 * th_span, 1.15 * th_span)
        ax_f.set_ylim(-1.15 * f_span, 1.15 * f_span)
        ax_x.set_xlim(0, 1.015 * t_frames[-1] if t_frames.size > 1 else 1.0)
        ax_x.set_ylabel("x [m]", fontsize=FONT_LABEL)
        ax_th.set_ylabel("θ [°]", fontsize=FONT_LABEL)
        ax_f.set_ylabel("F [N]", fontsize=FONT_LABEL)
        ax_f.set_xlabel("time t [s]", fontsize=FONT_LABEL, labelpad=1)
        for a in (ax_x, ax_th, ax_f):
            a.tick_params(labelsize=FONT_TICK)
            a.grid(True, alpha=0.3)
            a.yaxis.set_major_locator(_three_ticks())
        ax_x.tick_params(labelbottom=False)
        ax_th.tick_params(labelbottom=False)
        self.artists = [self.plumb, self.rope, self.trolley, self.payload, self.info,
                        *self.lines, *self.dots]

    def update(self, k: int) -> None:
        """Move every artist to frame ``k``."""
        i = self.idx[k]
        x, th = float(self.r.x[i]), float(self.r.state[i, 2])
        l = self.l if self.l_at is None else float(self.l_at[k])
        px, py = x + l * math.sin(th), -l * math.cos(th)
        self.trolley.set_xy((x - 0.5 * self.TROLLEY_W, -0.5 * self.TROLLEY_H))
        off = abs(x) >= self.chi
        self.trolley.set_facecolor("red" if off else self.color)
        self.rope.set_data([x, px], [0.0, py])
        self.plumb.set_data([x, x], [0.0, -l])
        self.payload.center = (px, py)
        stopped = self.t_frames[k] > self.t_end + 1e-9
        self.info.set_text(
            f"θ = {_num(math.degrees(th), '+6.2f')}°\nx = {_num(x, '+.4f')} m\n"
            f"χ − x =\n  {_num(1e3 * (self.chi - x), '+8.3f')} mm"
            + ("" if self.l_at is None else f"\nl = {_num(l, '.3f')} m")
            + ("\nOFF THE RAIL" if off else "")
            + (f"\nstopped:\n{self.r.status}" if stopped else ""))
        self.info.set_color("red" if off else "black")
        t = self.t_frames[: k + 1]
        for line, dot, ys in zip(self.lines, self.dots, (self.x_at, self.th_at, self.f_at),
                                 strict=True):
            line.set_data(t, ys[: k + 1])
            dot.set_data([t[-1]], [ys[k]])


def _three_ticks():
    from matplotlib.ticker import MaxNLocator

    return MaxNLocator(nbins=3, symmetric=False, prune=None)


def shared_spans(results) -> tuple[float, float]:
    """The theta [deg] and force [N] half-ranges every row is drawn with.

    The largest |theta| and |F| over all runs, from the sane part of each run: a diverged
    run's last points can be astronomically large, so |theta| > 180 deg is dropped, and
    max |F| is used unless it is over 20 times the 98th percentile (a barrier spike or a
    divergence), where the 99.5th percentile is used instead.  At least 1 deg and 1 N.
    """
    th, f = [1.0], [1.0]
    for r in results:
        a = np.abs(r.theta_deg[np.isfinite(r.theta_deg)])
        a = a[a <= 180.0]
        if a.size:
            th.append(float(a.max()))
        b = np.abs(r.force[np.isfinite(r.force)])
        if b.size:
            top = float(b.max())
            f.append(top if top <= 20.0 * float(np.percentile(b, 98))
                     else float(np.percentile(b, 99.5)))
    return max(th), max(f)


def _encode_gif(frames, path: Path, fps: float) -> None:
    """Write RGB frames (PIL images) as a looping GIF through Pillow.

    One palette for all frames (from the first and the last frame side by side, plus the
    colours the rows use), so a pixel that does not move keeps its colour: no flicker, and
    consecutive frames differ only where something moved.
    """
    from matplotlib.colors import to_rgb
    from PIL import Image

    w, h = frames[0].size
    n_colors = 128
    swatch = Image.new("RGB", (2 * w, h + 8), "white")
    swatch.paste(frames[0], (0, 0))
    swatch.paste(frames[-1], (w, 0))
    for j, c in enumerate(["red", "crimson", "green", "black", *(f"C{i}" for i in range(10))]):
        swatch.paste(tuple(round(255 * v) for v in to_rgb(c)), (8 * j, h, 8 * j + 8, h + 8))
    # n_colors - 1 colours; the last index is the "unchanged" (transparent) pixel
    palette = swatch.quantize(colors=n_colors - 1, method=Image.Quantize.MEDIANCUT,
                              dither=Image.Dither.NONE)
    clear = n_colors - 1
    rgb = palette.getpalette()[: 3 * clear]
    rgb += [255, 255, 255] * (clear - len(rgb) // 3) + [255, 0, 255]
    idx = [np.asarray(im.quantize(palette=palette, dither=Image.Dither.NONE))
           for im in frames]
    out = []
    for k, a in enumerate(idx):
        d = a.copy()
        if k:
            # a pixel that did not change shows the previous frame through (disposal 1):
            # a frame then costs only what moved, which LZW stores in a few kB
            d[a == idx[k - 1]] = clear
        im = Image.fromarray(d, "P")
        im.putpalette(rgb)
        out.append(im)
    out[0].save(path, save_all=True, append_images=out[1:], duration=round(1000.0 / fps),
                loop=0, optimize=False, transparency=clear, disposal=1)


def _encode_mp4(frames, path: Path, fps: float, size: tuple[int, int]) -> None:
    """Pipe RGB frames into ffmpeg (H.264 where available) to write an MP4."""
    import subprocess

    ffmpeg = find_ffmpeg()
    if ffmpeg is None:  # checked by check_output already; a race with an uninstall
        raise InputError(f"writing .mp4 needs ffmpeg: {FFMPEG_HINT}")
    w, h = size
    cmd = [ffmpeg, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24",
           "-s", f"{w}x{h}", "-r", f"{fps:g}", "-i", "-",
           "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-pix_fmt", "yuv420p", str(path)]
    try:
        proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
    except OSError as exc:  # not an executable ffmpeg after all (exec format, permission)
        raise InputError(f"ffmpeg = {ffmpeg[:80]!r} cannot be run ({exc.strerror or exc}); "
                         f"{FFMPEG_HINT}") from None
    try:
        for im in frames:
            proc.stdin.write(im.tobytes())
        proc.stdin.close()
        err = proc.stderr.read().decode(errors="replace")
        code = proc.wait()
    except BrokenPipeError:
        err = proc.stderr.read().decode(errors="replace")
        code = proc.wait()
    if code != 0:
        line = err.strip().splitlines()[-1] if err.strip() else f"exit code {code}"
        raise InputError(f"ffmpeg failed to write '{path.name}': {line}")


def _horizon(result) -> float:
    """The run's intended horizon [s] (a run that stopped early is held at its last state)."""
    sc = result.scenario
    if sc is not None:
        return sc.simulation.n_periods * sc.simulation.control_period
    return float(result.time[-1])


def render_animation(results, path, fps: float = 25.0, title: str | None = None,
                     overwrite: bool = False, labels=None) -> dict:
    """Render ``results`` (same scenario, one per controller) to a GIF or MP4 at ``path``.

    The static parts (rails, axes, the faint full trajectories) are drawn once; each frame
    restores them and draws only the moving artists (blitting), which is about ten times
    faster than matplotlib's writers, which redraw the whole figure per frame.

    Parameters
    ----------
    results : sequence of SimulationResult
        Recorded runs; one stacked row each.
    path : path-like
        ``.gif`` (Pillow) or ``.mp4`` (ffmpeg) output, written atomically.
    fps : float
        Frames per second [1/s]; frames are taken at ``j / fps`` of simulated time, up
        to the scenarios' horizon (a run that stopped early holds its last state).
    title : str, optional
        Heading beside the time stamp.
    overwrite : bool
        Replace an existing file at ``path`` (otherwise it is refused with an
        :class:`InputError` before anything is drawn).
    labels : sequence of str, optional
        One row title per result (default: each result's controller name), e.g. to tell
        apart two runs of one controller with different settings.

    Returns
    -------
    dict
        ``frames`` (count), ``width``, ``height`` [px], ``seconds`` (wall time to render).
    """
    from .engine import SimulationResult
    from .outdir import StagedFile, check_target

    results = list(results) if not isinstance(results, SimulationResult) else [results]
    if not results or not all(isinstance(r, SimulationResult) for r in results):
        raise InputError("results: give one or more recorded SimulationResult objects")
    if any(r.time.size < 2 for r in results):
        raise InputError("results: a run without a recording (record=False) cannot be "
                         "animated; simulate with record=True")
    if labels is not None:
        labels = [str(v) for v in labels]
        if len(labels) != len(results):
            raise InputError(f"labels: {len(labels)} labels for {len(results)} results; "
                             "give one per result")
    fps = float(fps)
    if not (math.isfinite(fps) and 0 < fps <= MAX_FPS):
        raise InputError(f"fps = {fps!r}: must be in (0, {MAX_FPS:g}]")
    path = check_target(path, "path", kind="file", overwrite=overwrite)
    check_output(path, "path")
    with StagedFile(path, "path", overwrite=overwrite) as staged:
        info = _render(results, staged.path, fps, title, labels)
        staged.commit()
    return info


def _render(results, path: Path, fps: float, title: str | None, labels=None) -> dict:
    """Draw and encode the frames into ``path`` (a fresh temporary file whose suffix,
    .gif or .mp4, picks the encoder)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from PIL import Image

    from .plotting import run_colors

    suffix = path.suffix.lower()
    t0 = time.perf_counter()
    t_frames = frame_times(max(_horizon(r) for r in results), fps)
    n = len(results)
    ropes = [float(np.max(r.telemetry["rope_length"])) if "rope_length" in r.telemetry
             else r.scenario.plant.rope_length if r.scenario is not None else 0.8
             for r in results]
    chi = max(r.rail.limit for r in results)
    height = ROW_HEIGHT * n + HEAD_HEIGHT
    fig = Figure(figsize=(FIG_WIDTH, height), dpi=FRAME_DPI)
    canvas = FigureCanvasAgg(fig)
    gs = fig.add_gridspec(n, 1, left=0.035, right=0.985, top=1 - HEAD_HEIGHT / height,
                          bottom=0.45 / height, hspace=0.38)
    colors = run_colors(results)
    th_span, f_span = shared_spans(results)
    rows = [_Row(fig, gs[i], r, colors[i], t_frames, chi + 0.09, -max(ropes) - 0.09,
                 th_span, f_span, label=None if labels is None else labels[i])
            for i, r in enumerate(results)]
    stamp = fig.text(0.5, 1 - 0.1 / height, "", ha="center", va="top", fontsize=13,
                     family="monospace", animated=True)
    head = title or ""
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    moving = [a for row in rows for a in row.artists] + [stamp]
    frames = []
    for k, t in enumerate(t_frames):
        for row in rows:
            row.update(k)
        stamp.set_text(f"{head}    t = {t:6.2f} s")
        canvas.restore_region(background)
        for a in moving:
            fig.draw_artist(a)
        rgba = np.asarray(canvas.buffer_rgba())
        frames.append(Image.fromarray(rgba[..., :3].copy(), "RGB"))
    size = frames[0].size
    if suffix == ".gif":
        _encode_gif(frames, path, fps)
    else:
        _encode_mp4(frames, path, fps, size)
    return {"frames": len(frames), "width": size[0], "height": size[1],
            "seconds": time.perf_counter() - t0}


#: The Python API's name: ``antiswing.animate(results, "film.gif", labels=...)``.
animate = render_animation


def parse_controllers(text: str) -> list[str]:
    """``"adaptive,active,smc"`` -> the list, checked against the built-in controllers and
    the baselines."""
    from .controllers import CONTROLLERS
    from .scenario import BASELINES

    known = (*CONTROLLERS, *BASELINES)
    kinds = [k.strip() for k in (text or "").split(",") if k.strip()]
    if not kinds:
        raise InputError("--controllers: give at least one of " + ", ".join(known))
    for k in kinds:
        if k not in known:
            from .laws import resolve_controller

            resolve_controller(k)  # a user's law (FILE.py:Class, module:Class) or one line
    if len(set(kinds)) != len(kinds):
        raise InputError(f"--controllers = {text!r}: a controller is listed twice")
    return kinds


def check_output(path: Path, flag: str = "--out") -> None:
    """One-line :class:`InputError` unless ``path`` is a .gif, or an .mp4 with ffmpeg."""
    suffix = path.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise InputError(f"{flag} = '{path}': must end in .gif or .mp4")
    if suffix == ".mp4" and find_ffmpeg() is None:
        raise InputError(f"{flag} = '{str(path)[:80]}': writing .mp4 needs ffmpeg: "
                         f"{FFMPEG_HINT}")


def animate_cli(args) -> int:
    """``antiswing animate``: simulate the controllers on one scenario and animate them.

    Parameters
    ----------
    args : argparse.Namespace
        ``scenario``, ``controllers`` (comma-separated), ``mode``, ``t_final``, ``seed``,
        ``set`` (overrides), ``guard`` and ``guard_force_limit`` [N] (the guard's rule:
        :func:`antiswing.guard.guard_overrides`), ``fps`` [1/s] and ``out`` (FILE.gif or
        FILE.mp4).

    Returns
    -------
    int
        0 when every run completed, 3 when one ended ``diverged`` or ``solver_failed``
        (the animation is written either way).  Bad input raises :class:`InputError`
        (exit code 2 from the CLI).
    """
    from .outdir import StagedFile, check_target
    from .scenario import load_scenario
    from .scenario_args import overrides_from_args

    overwrite = bool(getattr(args, "overwrite", False))
    out = check_target(args.out, "--out", kind="file", overwrite=overwrite)
    check_output(out)
    fps = float(args.fps)
    if not (math.isfinite(fps) and 0 < fps <= MAX_FPS):
        raise InputError(f"--fps = {args.fps!r}: must be in (0, {MAX_FPS:g}]")
    kinds = parse_controllers(args.controllers)
    scen = load_scenario(args.scenario, overrides_from_args(args))
    fr = scen.friction
    from .guard import guard_label

    guarded = guard_label(scen)  # a guarded run says so with its force bound
    # the temporary file beside --out is created before the runs: an unwritable place is
    # refused before anything is computed
    with StagedFile(out, "--out", overwrite=overwrite) as staged:
        results = [scen.simulate(k) for k in kinds]
        info = _render(results, staged.path, fps,
                       f"{scen.name}, {scen.simulation.mode} mode, "
                       f"f_r0 = {fr.static:g} N, k_r = {fr.quadratic:g} N s²/m²"
                       + (f", {guarded}" if guarded else ""))
        staged.commit()
    print(f"wrote {out} ({info['frames']} frames at {fps:g} fps, {info['width']}x"
          f"{info['height']} px, {info['seconds']:.1f} s)")
    bad = [f"{r.controller}: {r.message}" for r in results if r.status != "ok"]
    if bad:
        print("; ".join(bad), file=sys.stderr)
        return 3
    return 0
