"""`antiswing animate`: frame timing, the GIF it writes (frame count, size, what moves),
and one-line errors (exit code 2) for bad input and for MP4 without ffmpeg."""

from __future__ import annotations

import re
import shutil

import numpy as np
import pytest
from PIL import Image

from antiswing import animation
from antiswing.animation import FIG_WIDTH, FRAME_DPI, HEAD_HEIGHT, ROW_HEIGHT
from antiswing.cli import main


def expected_size(n_rows: int) -> tuple[int, int]:
    """Frame size [px] of an animation with ``n_rows`` controllers (Agg truncates)."""
    return int(FIG_WIDTH * FRAME_DPI), int((ROW_HEIGHT * n_rows + HEAD_HEIGHT) * FRAME_DPI)


def test_frame_times_and_indices():
    t = animation.frame_times(2.0, 10.0)
    assert t.size == 21 and t[0] == 0.0 and t[-1] == pytest.approx(2.0)
    assert animation.frame_times(15.0, 25.0).size == 376
    # the last recorded point at or before each frame time (ZOH semantics), clipped
    time_grid = np.array([0.0, 0.001, 0.002, 0.002, 0.003])  # a kick repeats a time
    idx = animation.frame_indices(time_grid, np.array([0.0, 0.0015, 0.002, 0.0031, 9.0]))
    assert idx.tolist() == [0, 1, 3, 4, 4]


def _frames(path):
    with Image.open(path) as im:
        out = []
        for k in range(im.n_frames):
            im.seek(k)
            out.append(np.asarray(im.convert("RGB"), dtype=np.int16))
        return out, im.info.get("duration")


def test_animate_gif_end_to_end(tmp_path, capsys):
    out = tmp_path / "crane.gif"
    rc = main(["animate", "exp1", "--controllers", "adaptive,smc", "--t-final", "2",
               "--fps", "10", "--out", str(out)])
    assert rc == 0
    assert "21 frames" in capsys.readouterr().out
    frames, duration = _frames(out)
    assert len(frames) == 21  # t = 0, 0.1, ..., 2.0 s
    assert duration == 100  # ms per frame at 10 fps
    assert frames[0].shape[:2][::-1] == expected_size(2)
    # something moves: the trolleys travel ~0.4 m in 2 s, so consecutive frames differ,
    # and far more between the first and the last frame
    diffs = [np.count_nonzero(np.any(a != b, axis=2)) for a, b in zip(frames, frames[1:],
                                                                       strict=False)]
    assert min(diffs) > 50


def test_payload_drawn_where_the_simulation_puts_it(tmp_path):
    """The crane is drawn to scale: the payload disc (controller colour C0) sits at
    x + l sin(theta) of the simulation, measured in metres against the drawn rail
    (grey, from -chi to +chi)."""
    from matplotlib.colors import to_rgb

    from antiswing.scenario import load_scenario

    overrides = {"friction.static": 0.0, "simulation.t_final": 2.0}
    out = tmp_path / "one.gif"
    rc = main(["animate", "exp1", "--controllers", "adaptive", "--set", "friction.static=0",
               "--t-final", "2", "--fps", "5", "--out", str(out)])
    assert rc == 0
    frames, _ = _frames(out)
    w, h = expected_size(1)
    crane = slice(0, int(0.3 * w))  # the crane panel is in the left ~quarter

    def columns_of(frame, color, rows=slice(None)):
        rgb = np.array([round(255 * v) for v in to_rgb(color)])
        _, xs = np.nonzero(np.all(np.abs(frame[rows, crane] - rgb) <= 10, axis=2))
        return xs

    def rail_columns(frame):  # the rail: the rows with the most grey-0.45 pixels
        rgb = np.array([round(255 * v) for v in to_rgb("0.45")])
        grey = np.all(np.abs(frame[:, crane] - rgb) <= 10, axis=2)
        r0 = int(np.argmax(grey.sum(axis=1)))
        return np.nonzero(grey[r0])[0]

    # the rail's ends: the trolley hides the left end at t = 0 and the right end at 2 s
    left = rail_columns(frames[-1]).min()
    right = rail_columns(frames[0]).max() + 1
    chi = 0.302
    scale = (right - left) / (2 * chi)  # [px/m]
    centre = 0.5 * (left + right)

    def payload_x(frame):  # the only C0 in the lower half of the crane panel
        xs = columns_of(frame, "C0", rows=slice(h // 2, None))
        assert xs.size > 10
        return (xs.mean() + 0.5 - centre) / scale

    res = load_scenario("exp1", overrides).simulate("adaptive")
    x_end, th_end = res.x[-1], res.state[-1, 2]
    assert payload_x(frames[0]) == pytest.approx(-0.3, abs=0.015)
    assert payload_x(frames[-1]) == pytest.approx(x_end + 0.8 * np.sin(th_end), abs=0.015)


def test_animate_errors_exit_2(tmp_path, capsys, monkeypatch):
    cases = [
        (["--out", str(tmp_path / "a.avi")], "must end in .gif or .mp4"),
        (["--controllers", "adaptive,nope", "--out", str(tmp_path / "a.gif")], "'nope'"),
        (["--controllers", "smc,smc", "--out", str(tmp_path / "a.gif")], "twice"),
        (["--fps", "1000", "--out", str(tmp_path / "a.gif")], "--fps"),
    ]
    for extra, msg in cases:
        rc = main(["animate", "exp1", *extra])
        err = capsys.readouterr().err
        assert rc == 2, extra
        assert msg in err and err.count("\n") == 1, err
    monkeypatch.setattr(animation, "find_ffmpeg", lambda: None)
    rc = main(["animate", "exp1", "--out", str(tmp_path / "a.mp4")])
    err = capsys.readouterr().err
    assert rc == 2 and "ffmpeg" in err and err.count("\n") == 1
    assert "antiswing[video]" in err  # names the extra that brings ffmpeg
    assert not list(tmp_path.iterdir())  # nothing written on bad input


@pytest.mark.parametrize("exe", ["missing", "not-executable"])
def test_broken_imageio_ffmpeg_exe_is_one_line(tmp_path, capsys, monkeypatch, exe):
    target = tmp_path / "ffmpeg-here"
    if exe == "not-executable":
        target.write_text("not a program")
    monkeypatch.setattr(animation.shutil, "which", lambda name: None)  # no ffmpeg on PATH
    monkeypatch.setenv("IMAGEIO_FFMPEG_EXE", str(target))
    out = tmp_path / "a.mp4"
    rc = main(["animate", "exp1", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1, err
    assert "IMAGEIO_FFMPEG_EXE" in err and "not an executable file" in err
    assert not out.exists()


def test_diverged_run_is_animated_and_exit_3(tmp_path, capsys):
    """The printed-sign active law diverges (f_r0 = 0) at ~8.8 s: the GIF is still
    written, the frames after the stop hold the last state, and the exit code is 3."""
    out = tmp_path / "div.gif"
    rc = main(["animate", "exp1", "--controllers", "active", "--set",
               "controller.active.form=printed", "--set", "friction.static=0",
               "--t-final", "10", "--fps", "2", "--out", str(out)])
    assert rc == 3
    assert "diverged" in capsys.readouterr().err
    frames, _ = _frames(out)
    assert len(frames) == 21


# no skip: the test extra installs imageio-ffmpeg, whose binary find_ffmpeg() falls back to
def test_animate_mp4(tmp_path):
    out = tmp_path / "crane.mp4"
    rc = main(["animate", "exp1", "--controllers", "smc", "--t-final", "1", "--fps", "10",
               "--out", str(out)])
    assert rc == 0 and out.stat().st_size > 1000
    if shutil.which("ffprobe"):
        import subprocess

        probe = subprocess.run(
            ["ffprobe", "-v", "error", "-count_frames", "-select_streams", "v:0",
             "-show_entries", "stream=nb_read_frames,width,height", "-of", "csv=p=0",
             str(out)], capture_output=True, text=True, check=True).stdout.strip()
        width, height, frames = (int(v) for v in probe.split(","))
        w, h = expected_size(1)
        assert frames == 11 and (width, height) == (w + w % 2, h + h % 2)


@pytest.mark.slow
def test_full_length_gif_has_every_frame(tmp_path):
    """A 15 s GIF of the three methods at 25 fps: 15 * 25 + 1 frames, three rails.
    (Its speed is a benchmark, not a test: bench/README.md.)"""
    out = tmp_path / "full.gif"
    rc = main(["animate", "exp1", "--out", str(out)])
    assert rc == 0
    with Image.open(out) as im:
        assert im.n_frames == 376 and im.size == expected_size(3)
    # only the pixels that move are stored per frame: about 2 MB, not 8 MB
    assert out.stat().st_size <= 2.5e6


def test_rows_share_the_theta_and_force_scales(tmp_path, monkeypatch):
    from antiswing.scenario import load_scenario

    spans = []

    class Row(animation._Row):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            spans.append(args[-2:])
            assert len(self.lines) == 3  # x, theta and the force F traces

    monkeypatch.setattr(animation, "_Row", Row)
    scen = load_scenario("exp1", {"simulation.t_final": 3.0})
    results = [scen.simulate(k) for k in ("adaptive", "active")]
    animation.render_animation(results, tmp_path / "two.gif", fps=2)
    th = max(float(np.max(np.abs(r.theta_deg))) for r in results)
    # no barrier spike here: the largest |F| of any row (the adaptive law's start)
    f = max(float(np.max(np.abs(r.force))) for r in results)
    # the adaptive law swings ~5 deg, the active law < 1 deg: one scale for both rows
    assert max(float(np.max(np.abs(results[1].theta_deg))), 1.0) < th
    assert spans == [(th, f), (th, f)]


def test_gif_frames_decode_to_what_was_drawn(tmp_path, monkeypatch):
    """The delta-encoded GIF (unchanged pixels transparent over the previous frame)
    decodes to exactly the frames drawn, after quantisation to its palette."""
    drawn = []
    encode = animation._encode_gif

    def keep(frames, path, fps):
        drawn.extend(frames)
        encode(frames, path, fps)

    monkeypatch.setattr(animation, "_encode_gif", keep)
    out = tmp_path / "d.gif"
    assert main(["animate", "exp1", "--controllers", "smc", "--t-final", "2", "--fps", "5",
                 "--out", str(out)]) == 0
    frames, _ = _frames(out)
    assert len(frames) == len(drawn) == 11
    with Image.open(out) as im:
        colours = im.getpalette()[: 3 * 127]  # the 127 drawing colours (128th: "unchanged")
    ref = Image.new("P", (1, 1))
    ref.putpalette(colours + colours[:3] * (256 - 127))
    for got, want in zip(frames, drawn, strict=True):
        want = want.quantize(palette=ref, dither=Image.Dither.NONE).convert("RGB")
        assert np.array_equal(got, np.asarray(want, dtype=np.int16))


def test_public_animate_labels_rows_and_refuses_bad_input(tmp_path, monkeypatch):
    """``antiswing.animate`` is the renderer: ``labels`` title the rows in order (two runs
    of one controller told apart); a wrong label count, an unrecorded result, a bad fps
    and an existing file are each one InputError naming the argument, with nothing
    written."""
    import antiswing as asw
    from antiswing.scenario import load_scenario

    titles = []

    class Row(animation._Row):
        def __init__(self, fig, *args, **kwargs):
            super().__init__(fig, *args, **kwargs)
            titles.append(fig.axes[-5].get_title(loc="left"))  # the crane's axes

    monkeypatch.setattr(animation, "_Row", Row)
    scen = load_scenario("exp1", {"simulation.t_final": 1.0})
    runs = [scen.simulate("pd"), scen.simulate("pd")]
    info = asw.animate(runs, tmp_path / "a.gif", fps=2, labels=["slow", "fast"])
    assert titles == ["slow", "fast"] and info["frames"] == 3
    before = (tmp_path / "a.gif").read_bytes()
    cases = [
        (dict(labels=["one"]), "labels: 1 labels for 2 results"),
        (dict(fps=0.0), "fps = 0.0: must be in (0,"),
        (dict(), "the file exists"),
    ]
    for kwargs, message in cases:
        with pytest.raises(asw.InputError, match=re.escape(message)):
            asw.animate(runs, tmp_path / "a.gif", **kwargs)
    with pytest.raises(asw.InputError, match="cannot be animated"):
        asw.animate([scen.simulate("pd", record=False)], tmp_path / "b.gif")
    assert (tmp_path / "a.gif").read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.gif"]
