"""A corpus of bad command lines, for every subcommand: each is one line on stderr naming
the flag and the value, exit code 2, no traceback, and no file created or changed.

And the promise behind it: an earlier result in ``--out`` survives every refused run byte
for byte, a refused or interrupted run leaves no file (nor temporary folder) behind, and
files a command does not write are never touched, even with ``--overwrite``.

Most cases call :func:`antiswing.cli.main` in-process (fast); a few end-to-end cases run
the console entry point in a subprocess.  Horizons are 0.1-0.2 s and campaigns a few
samples, so that a case that were *not* refused would still end quickly.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from antiswing.cli import main
from antiswing.errors import InputError

VARY = "plant.payload_mass=0.5:3"


def snapshot(root: Path) -> dict:
    """Every entry under ``root`` (hidden ones too): folders by name, files by digest,
    symbolic links by where they point."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for d in dirnames:
            out[os.path.relpath(os.path.join(dirpath, d), root)] = "dir"
        for f in filenames:
            p = os.path.join(dirpath, f)
            if os.path.islink(p):
                out[os.path.relpath(p, root)] = "link -> " + os.readlink(p)
                continue
            with open(p, "rb") as fh:
                out[os.path.relpath(p, root)] = hashlib.sha256(fh.read()).hexdigest()
    return out


def run(argv, capsys):
    try:
        code = main(argv)
    except SystemExit as exc:  # --help/--version only; a refusal must return 2
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def assert_refused(code, out, err, needles):
    assert code == 2, (code, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err and out == ""
    assert len(lines[0]) < 600, lines[0]
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])


@pytest.fixture
def ws(tmp_path, monkeypatch):
    """A working directory with a file, a folder, a figure-named folder and earlier
    results of simulate, reproduce, animate and study (fake contents: only their names
    matter to the refusal)."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("not a folder\n")
    (tmp_path / "adir").mkdir()
    fig = tmp_path / "figdir" / "exp1_adaptive_sampled.png"
    fig.mkdir(parents=True)
    sim = tmp_path / "prior-sim"
    sim.mkdir()
    (sim / "exp1_adaptive_sampled.json").write_text('{"earlier": true}\n')
    rep = tmp_path / "prior-rep"
    rep.mkdir()
    (rep / "table1.csv").write_text("earlier\n")
    (tmp_path / "earlier.gif").write_bytes(b"GIF89a earlier")
    (tmp_path / "dangling").symlink_to(tmp_path / "no-such-target")
    study = tmp_path / "prior-study"
    study.mkdir()
    (study / "study.json").write_text("{}\n")
    return tmp_path


T = ["--t-final", "0.1"]
#: Every command that has --guard, with --guard as the third-to-last argument (before
#: --out DIR): the bundled scenarios have no drive force limit.
GUARDED = [
    ["simulate", "exp1", *T, "--guard", "--out", "new"],
    ["animate", "exp1", *T, "--guard", "--out", "a.gif"],
    ["campaign", "exp1", "--n", "2", *T, "--guard", "--out", "c"],
    ["study", "digital", "exp1", "--n", "2", *T, "--factors", "friction", "--guard",
     "--out", "s"],
    ["reproduce", "--mode", "sampled", *T, "--guard", "--out", "r"],
]
PROC = "/proc/antiswing-no-such-dir/out"  # under a filesystem where nothing can be created

CORPUS = [
    # simulate
    (["simulate", "exp1", *T, "--out", "afile"], ["--out", "'afile'", "is a file"]),
    (["simulate", "exp1", *T, "--out", "afile/sub"], ["--out", "'afile/sub'", "'afile' is a file"]),
    (["simulate", "exp1", *T, "--out", PROC], ["--out", PROC, "cannot write"]),
    (["simulate", "exp1", *T, "--out", ""], ["--out", "''", "empty"]),
    (["simulate", "exp1", *T, "--out", "dangling"], ["--out", "'dangling'", "broken"]),
    (["simulate", "exp1", *T, "--out", "/proc"], ["--out", "'/proc'", "cannot write in it"]),
    (["campaign", "exp1", "--n", "2", *T, "--out", "/proc"], ["--out", "'/proc'",
                                                            "cannot write in it"]),
    (["reproduce", "--mode", "sampled", *T, "--out", "/proc"], ["--out", "cannot write"]),
    (["study", "digital", "exp1", "--n", "2", *T, "--factors", "friction", "--out", "/proc"],
     ["--out", "cannot write"]),
    (["campaign", "exp1", "--n", "2", *T, "--out", "dangling"], ["--out", "broken"]),
    (["animate", "exp1", *T, "--out", "dangling"], ["--out", "broken"]),
    (["simulate", "exp1", *T, "--out", "figdir"], ["--out", "exp1_adaptive_sampled.png",
                                                   "in the way"]),
    (["simulate", "exp1", *T, "--out", "prior-sim"], ["--out", "prior-sim", "earlier run",
                                                      "--overwrite"]),
    (["simulate", "exp1", "--t-final", "1e5", "--out", "new"],
     ["simulation.t_final", "100,000,000", "GiB", "5,000,000", "--json"]),
    (["simulate", "exp1", "--t-final", "1e5", "--set", "simulation.control_period=1e-9",
      "--out", "new"], ["simulation", "1e+14", "limit of 1e+09"]),
    (["simulate", "exp1", "--overwrite=yes"], ["--overwrite"]),
    # scenarios
    (["scenarios", "--out", "x"], ["invalid choice: 'x'", "'list', 'show'"]),
    (["scenarios", "extra"], ["invalid choice: 'extra'", "'list', 'show'"]),
    # design lqr
    (["design", "lqr", "exp1", "--q", "1,2,x,4"], ["--q", "1,2,x,4"]),
    (["design", "lqr", "exp1", "--out", "x"], ["unrecognized arguments: --out x"]),
    (["design", "lqr", "no-such-scenario"], ["no-such-scenario"]),
    # reproduce
    (["reproduce", *T, "--mode", "sampled", "--out", "afile"], ["--out", "'afile'", "is a file"]),
    (["reproduce", *T, "--mode", "sampled", "--out", "afile/r"], ["--out", "'afile' is a file"]),
    (["reproduce", *T, "--mode", "sampled", "--out", PROC], ["--out", PROC, "cannot write"]),
    (["reproduce", *T, "--mode", "sampled", "--out", ""], ["--out", "''", "empty"]),
    (["reproduce", *T, "--mode", "sampled", "--out", "prior-rep"], ["--out", "prior-rep",
                                                                    "table1.csv", "--overwrite"]),
    (["reproduce", "--mode", "sampled", "--t-final", "1e5", "--out", "new"],
     ["simulation.t_final", "GiB"]),
    (["reproduce", "--mode", "digital"], ["--mode", "'digital'"]),
    # animate
    (["animate", "exp1", *T, "--out", "adir"], ["--out", "'adir'", "is a folder"]),
    (["animate", "exp1", *T, "--out", "afile/a.gif"], ["--out", "'afile' is a file"]),
    (["animate", "exp1", *T, "--out", PROC + ".gif"], ["--out", PROC, "cannot write"]),
    (["animate", "exp1", *T, "--out", ""], ["--out", "''", "empty"]),
    (["animate", "exp1", *T, "--out", "earlier.gif"], ["--out", "earlier.gif", "exists",
                                                       "--overwrite"]),
    (["animate", "exp1", *T, "--out", "a.avi"], ["--out", "a.avi", ".gif or .mp4"]),
    (["animate", "exp1", *T, "--fps", "0", "--out", "a.gif"], ["--fps", "'0'"]),
    (["animate", "exp1", "--t-final", "1e5", "--out", "a.gif"], ["simulation.t_final", "GiB"]),
    # campaign
    (["campaign", "exp1", "--n", "2", *T, "--out", "afile"], ["--out", "'afile'", "is a file"]),
    (["campaign", "exp1", "--n", "2", *T, "--out", "afile/c"], ["--out", "'afile' is a file"]),
    (["campaign", "exp1", "--n", "2", *T, "--out", PROC], ["--out", PROC, "cannot write"]),
    (["campaign", "exp1", "--n", "2", *T, "--out", ""], ["--out", "''", "empty"]),
    (["campaign", "exp1", "--n", "1000000000", "--out", "c"],
     ["--n", "1000000000", "1,000,000 runs", "333,333"]),
    (["campaign", "exp1", "--n", "0", "--out", "c"], ["--n", "0"]),
    (["campaign", "exp1", "--n", "2", "--t-final", "1e5", "--keep-worst", "1", "--out", "c"],
     ["campaign sample 0 of 2: simulation.t_final", "GiB"]),
    (["campaign", "exp1", "--n", "2", *T, "--chunk", "0", "--out", "c"], ["--chunk", "0"]),
    (["campaign", "exp1", "--n", "2", *T, "--dask", "foo://x", "--out", "c"],
     ["--dask", "'foo://x'", "unknown address scheme"]),
    (["campaign", "exp1", "--n", "2", *T, "--dask", "", "--out", "c"], ["--dask", "''"]),
    (["campaign", "--n", "2", "--vary", VARY, "plant.rope_length=0.5:1", "--out", "c"],
     ["required: scenario"]),
    (["campaign", "exp1", "--n", "2", *T, "--vary", "plant.payload_mass=3:1", "--out", "c"],
     ["--vary", "plant.payload_mass=3:1", "LO must be < HI"]),
    # study
    (["study", "digital", "exp1", "--n", "2", *T, "--factors", "", "--out", "s"],
     ["--factors", "''", "empty"]),
    (["study", "digital", "exp1", "--n", "2", *T, "--factors", ",", "--out", "s"],
     ["--factors", "','"]),
    (["study", "digital", "exp1", "--n", "2", *T, "--factors", "rate,nope", "--out", "s"],
     ["--factors", "'nope'"]),
    (["study", "digital", "exp1", "--n", "2", *T, "--factors", "rate,rate", "--out", "s"],
     ["--factors", "twice"]),
    (["study", "digital", "exp1", "--n", "2", *T, "--factors", "friction", "--out", "afile"],
     ["--out", "'afile'", "is a file"]),
    (["study", "digital", "exp1", "--n", "2", *T, "--factors", "friction", "--out", PROC],
     ["--out", PROC, "cannot write"]),
    (["study", "digital", "exp1", "--n", "2", *T, "--factors", "friction", "--out", ""],
     ["--out", "''", "empty"]),
    (["study", "digital", "exp1", "--n", "2", *T, "--factors", "friction", "--out",
      "prior-study"], ["--out", "prior-study", "study.json", "--overwrite"]),
    (["study", "digital", "exp1", "--n", "1", "--out", "s"], ["--n", "1"]),
    # --guard: one rule in every command (antiswing.guard): a force limit or a refusal
    *[(argv, ["--guard", "scenario 'exp1' has none", "--guard-force-limit N [N]",
              "--set drive.force_limit=50" if argv[0] != "reproduce" else
              "the paper's scenarios set none"]) for argv in GUARDED],
    *[([*argv, "--guard-force-limit", "50"],
       ["--guard-force-limit 50: only with --guard", "--set drive.force_limit=50"])
      for argv in (a[:-3] + a[-2:] for a in GUARDED)],
    *[([*argv, "--guard-force-limit", bad], ["--guard-force-limit", f"'{bad}'", "> 0"])
      for argv in GUARDED for bad in ("0", "nan")],
    (["simulate", "exp1", *T, "--guard", "--guard-force-limit", "50", "--set",
      "drive.force_limit=30", "--out", "new"],
     ["--guard-force-limit 50", "drive.force_limit=30", "two drive force limits"]),
    (["campaign", "exp1", "--n", "2", *T, "--guard", "--guard-force-limit", "50", "--vary",
      "drive.force_limit=20:60", "--out", "c"], ["--vary drive.force_limit",
                                                 "--guard-force-limit"]),
    (["reproduce", "--mode", "continuous", *T, "--guard", "--guard-force-limit", "50",
      "--out", "r"], ["--guard", "--mode continuous", "no sampled run to guard"]),
]


@pytest.mark.parametrize("argv, needles", CORPUS,
                         ids=[" ".join(a)[:70] for a, _ in CORPUS])
def test_bad_input_is_one_line_exit_2_and_writes_nothing(ws, capsys, argv, needles):
    before = snapshot(ws)
    code, out, err = run(argv, capsys)
    assert_refused(code, out, err, needles)
    assert snapshot(ws) == before
    assert not Path(PROC).parent.exists()
    assert not [n for n in os.listdir("/") if "antiswing" in n]  # nothing beside /proc


def test_every_writing_command_documents_overwrite(capsys):
    for cmd in (["simulate"], ["reproduce"], ["animate"], ["campaign"], ["study", "digital"]):
        code, out, _ = run([*cmd, "--help"], capsys)
        assert code == 0 and "--overwrite" in out, cmd


# ----------------------------------------------------------------------------- campaigns

def _campaign(out, *extra, n="3"):
    return ["campaign", "exp1", "--n", n, "--t-final", "0.2", "--seed", "4",
            "--controllers", "smc,pd", "--vary", VARY, "--out", str(out), *extra]


#: 11 varied keys: beyond MAX_CORNER_KEYS only the all-low and all-high corners are
#: checked by build_spec, and both satisfy jitter < control_period; inside the box
#: some samples do not.
INTERIOR = ["timing.jitter=0:0.0009", "simulation.control_period=0.0005:0.001",
            "plant.payload_mass=0.9:1.1", "plant.rope_length=0.7:0.9",
            "plant.trolley_mass=6.5:7.5", "friction.static=4:5", "initial.swing_deg=0:1",
            "initial.swing_rate_deg_s=0:1", "sensors.angle_noise_deg=0:0.01",
            "drive.lag=0:0.001", "plant.pivot_damping=0:0.01"]


def test_interior_of_the_box_is_checked_sample_by_sample():
    from antiswing.campaign import build_spec, make_design, validate_samples

    spec = build_spec("exp1", n=16, controllers="smc", vary=INTERIOR, seed=4, t_final=0.2)
    design = make_design(spec)
    j, t = design.keys.index("timing.jitter"), design.keys.index("simulation.control_period")
    bad = np.flatnonzero(design.values[:, j] >= design.values[:, t])
    assert bad.size >= 1  # the precondition: the box has bad interior samples
    with pytest.raises(InputError) as exc:
        validate_samples(spec, design)
    msg = str(exc.value)
    assert f"sample {bad[0]} " in msg and "timing.jitter" in msg and "\n" not in msg


def test_an_earlier_campaign_survives_every_refused_run(tmp_path, capsys):
    prior = tmp_path / "prior"
    assert main(_campaign(prior)) == 0
    (prior / "notes.txt").write_text("mine\n")  # a file the campaign did not write
    capsys.readouterr()
    before = snapshot(tmp_path)
    refused = [
        (_campaign(prior), ["--out", "earlier run", "--overwrite"]),
        (_campaign(prior, "--overwrite", "--dask", "tcp://127.0.0.1:9"),
         ["--dask", "'tcp://127.0.0.1:9'", "cannot connect"]),
        (_campaign(prior, "--overwrite", "--dask", "foo://x"), ["--dask", "'foo://x'"]),
        (["campaign", "exp1", "--n", "16", "--t-final", "0.2", "--seed", "4", "--controllers",
          "smc", "--vary", *INTERIOR, "--out", str(prior), "--overwrite"],
         ["campaign sample", "timing.jitter"]),
        (_campaign(prior, "--overwrite", "--set", "controller.smc.alpha_21=0.9"),
         ["controller.smc.alpha_21 = 0.9"]),
        (_campaign(prior, "--overwrite", "--keep-worst", "-1"), ["--keep-worst"]),
        (_campaign(prior, "--overwrite", n="1000000000"), ["--n", "1000000000"]),
        (_campaign(prior, "--overwrite", "--bogus"), ["--bogus"]),
        (_campaign(prior, "--resume", n="4"), ["--resume", "different campaign", "n"]),
    ]
    for argv, needles in refused:
        code, out, err = run(argv, capsys)
        assert_refused(code, out, err, needles)
        assert snapshot(tmp_path) == before, argv
    # --overwrite replaces the campaign's own files, never notes.txt
    old_csv = (prior / "results.csv").read_bytes()
    assert main(_campaign(prior, "--overwrite", n="4")) == 0
    assert (prior / "notes.txt").read_text() == "mine\n"
    rows = (prior / "results.csv").read_text().splitlines()
    assert len(rows) == 1 + 4 * 2 and (prior / "results.csv").read_bytes() != old_csv
    assert json.loads((prior / "manifest.json").read_text())["design"]["n"] == 4
    assert sorted(p.name for p in tmp_path.iterdir()) == ["prior"]  # no temporary left


def test_vary_before_the_scenario_is_accepted(tmp_path, capsys):
    out = tmp_path / "c"
    code = main(["campaign", "--n", "2", "--t-final", "0.1", "--controllers", "pd",
                 "--out", str(out), "--vary", VARY, "exp1"])
    assert code == 0
    import pyarrow.parquet as pq

    m = pq.read_table(out / "results.parquet").column("plant.payload_mass").to_numpy()
    assert m.shape == (2,) and np.all((0.5 <= m) & (m < 3.0))
    # --vary repeated adds keys (it used to keep only the last one)
    from antiswing.cli import build_parser

    args = build_parser().parse_args(["campaign", "exp1", "--n", "2", "--vary", VARY,
                                      "--vary", "plant.rope_length=0.5:1"])
    assert args.vary == [VARY, "plant.rope_length=0.5:1"]


def test_campaign_into_the_current_folder_keeps_its_files(tmp_path, monkeypatch, capsys):
    """`--out .`: the campaign's files are added beside the user's, none of which change
    (the old `--out ''` overwrote files in the current folder)."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "summary.txt").write_text("mine\n")
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "x.csv").write_text("1,2\n")
    before = snapshot(tmp_path)
    assert main(["campaign", "exp1", "--n", "2", "--t-final", "0.1", "--controllers", "pd",
                 "--out", "."]) == 0
    after = snapshot(tmp_path)
    assert {k: v for k, v in after.items() if k in before} == before
    assert {"results.csv", "manifest.json", "summary.json"} <= set(after)
    assert not any("antiswing" in k for k in after)  # no temporary left
    assert not any("antiswing" in p.name for p in tmp_path.parent.iterdir())


def test_interrupted_campaign_before_any_chunk_leaves_nothing(tmp_path, capsys, monkeypatch):
    import antiswing.campaign as camp

    def boom(tasks, on_result):
        raise KeyboardInterrupt

    monkeypatch.setattr(camp, "_run_local", boom)
    code = main(_campaign(tmp_path / "c"))
    assert code == 130
    assert "nothing was written" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------------------- other commands

def test_simulate_out_never_touches_other_files(tmp_path, capsys):
    out = tmp_path / "res"
    out.mkdir()
    (out / "mine.txt").write_text("mine\n")
    argv = ["simulate", "exp1", "--t-final", "0.2", "--controller", "pd", "--out", str(out)]
    assert main(argv) == 0
    names = {"exp1_pd_sampled.png", "exp1_pd_sampled.csv", "exp1_pd_sampled.json",
             "mine.txt"}
    assert {p.name for p in out.iterdir()} == names
    capsys.readouterr()
    before = snapshot(tmp_path)
    code, o, err = run(argv, capsys)  # a second run: refused, nothing changed
    assert_refused(code, o, err, ["--out", "exp1_pd_sampled", "--overwrite"])
    assert snapshot(tmp_path) == before
    assert main([*argv, "--overwrite", "--set", "friction.static=0"]) == 0
    assert {p.name for p in out.iterdir()} == names and (out / "mine.txt").read_text() == "mine\n"
    assert json.loads((out / "exp1_pd_sampled.json").read_text())["status"] == "ok"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]


def test_simulate_interrupted_or_failing_leaves_nothing(tmp_path, monkeypatch, capsys):
    from antiswing.scenario import Scenario

    def boom(self, *a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(Scenario, "simulate", boom)
    with pytest.raises(KeyboardInterrupt):
        main(["simulate", "exp1", "--out", str(tmp_path / "new" / "deeper")])
    assert list(tmp_path.iterdir()) == []


def test_animate_refused_file_is_unchanged_and_overwrite_replaces_it(tmp_path, capsys):
    gif = tmp_path / "a.gif"
    gif.write_bytes(b"earlier")
    argv = ["animate", "exp1", "--controllers", "pd", "--t-final", "0.2", "--fps", "5",
            "--out", str(gif)]
    code, out, err = run(argv, capsys)
    assert_refused(code, out, err, ["--out", "exists"])
    assert gif.read_bytes() == b"earlier"
    assert main([*argv, "--overwrite"]) == 0
    assert gif.read_bytes()[:6] == b"GIF89a"
    assert [p.name for p in tmp_path.iterdir()] == ["a.gif"]


def test_record_limit_in_the_library():
    import antiswing as asw
    from antiswing.engine import MAX_RECORD_POINTS

    scen = asw.load_scenario("exp1", {"simulation.t_final": 1e5})
    # pd has no telemetry: time, 4 states, force and 6 digital channels, 12 x 8 bytes a
    # point; the adaptive law's 9 channels make it 21 x 8 bytes
    with pytest.raises(InputError, match=r"100,000,001 points needs 8\.94 GiB"):
        scen.simulate("pd")
    with pytest.raises(InputError, match=r"100,000,001 points needs 15\.6 GiB"):
        scen.simulate("adaptive")
    # exactly at the limit is allowed (checked without running: the grid is the limit)
    from antiswing.engine import check_record_size

    ok = asw.load_scenario("exp1", {"simulation.t_final": (MAX_RECORD_POINTS - 1) * 1e-3})
    check_record_size(ok.simulation, True)
    with pytest.raises(InputError):
        check_record_size(ok.with_overrides({"simulation.t_final": MAX_RECORD_POINTS * 1e-3})
                          .simulation, True)
    check_record_size(scen.simulation, False)  # metrics only: nothing recorded


# ----------------------------------------------------------------------------- end to end

def _cli(*args, cwd):
    env = dict(os.environ)
    return subprocess.run([sys.executable, "-m", "antiswing", *args], capture_output=True,
                          text=True, cwd=cwd, env=env, timeout=300, check=False)


@pytest.mark.parametrize("address", ["tcp://127.0.0.1:9", "foo://x"])
def test_bad_dask_address_end_to_end(tmp_path, address):
    """In a fresh process: one line, exit 2, and no 'Exception ignored' traceback at exit
    (a failed distributed.Client used to print one while it was garbage-collected)."""
    proc = _cli(*_campaign(tmp_path / "c", "--dask", address), cwd=tmp_path)
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert "Traceback" not in proc.stderr and address in proc.stderr
    assert list(tmp_path.iterdir()) == []


def test_empty_out_end_to_end(tmp_path):
    (tmp_path / "keep.txt").write_text("keep\n")
    before = snapshot(tmp_path)
    for cmd in (["campaign", "exp1", "--n", "2", "--t-final", "0.1"],
                ["simulate", "exp1", "--t-final", "0.1"]):
        proc = _cli(*cmd, "--out", "", cwd=tmp_path)
        assert proc.returncode == 2 and "--out = ''" in proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr
    assert snapshot(tmp_path) == before


def test_dask_not_installed_names_the_extra(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # `import distributed` fails
    code, out, err = run(_campaign(tmp_path / "c", "--dask", "tcp://127.0.0.1:8786"), capsys)
    assert_refused(code, out, err, ["--dask", "antiswing[campaign]"])
    assert list(tmp_path.iterdir()) == []


def test_pyarrow_is_a_base_dependency():
    import tomllib

    meta = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())
    base = [d.split(">")[0].split("=")[0].strip() for d in meta["project"]["dependencies"]]
    assert "pyarrow" in base
    assert all("pyarrow" not in d for d in meta["project"]["optional-dependencies"]["campaign"])


def test_sigterm_mid_run_leaves_nothing(tmp_path):
    """A terminated run unwinds like Ctrl-C: its temporary folder beside --out goes."""
    import signal
    import time

    proc = subprocess.Popen([sys.executable, "-m", "antiswing", "simulate", "exp1",
                             "--t-final", "600", "--out", str(tmp_path / "res")],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None \
            and not any(tmp_path.iterdir()):
        time.sleep(0.005)
    assert proc.poll() is None, "the run ended before it could be terminated"
    assert [p.name.startswith(".res.antiswing-tmp-") for p in tmp_path.iterdir()] == [True]
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert list(tmp_path.iterdir()) == []
