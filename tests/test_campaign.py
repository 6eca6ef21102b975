"""Paired campaigns: design, pairing, statistics, exact re-runs, resume after a kill,
dask, byte-identical outputs and one-line input errors.

Horizons are short (1-10 s) and N small so that the whole file runs in well under 90 s.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from antiswing.campaign import (
    FORMAT,
    MAIN_METRICS,
    MARGIN,
    build_spec,
    make_design,
    partial_dir,
    repeats_note,
    rerun_args,
    run_campaign,
    sample_scenario,
    sample_seeds,
)
from antiswing.cli import main
from antiswing.metrics import METRIC_KEYS
from antiswing.stats import paired_mean_difference, violation_table, wilson_interval

VARY = ["plant.payload_mass=0.5:3", "plant.rope_length=0.4:1.5", "friction.static=0:5"]
CONTROLLERS = ("adaptive", "active", "smc")
N = 12
SEED = 3


def _spec(**kw):
    args = {"n": N, "vary": VARY, "t_final": 1.0, "seed": SEED}
    args.update(kw)
    return build_spec("exp1", **args)


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    """One campaign of 12 samples x 3 controllers, 1 s horizon, chunks of 5 samples."""
    out = tmp_path_factory.mktemp("campaign")
    res = run_campaign(_spec(), out, chunk=5, keep_worst=1, progress=False)
    return res


def _bytes(out: Path, name: str) -> bytes:
    return (out / name).read_bytes()


# ----------------------------------------------------------------------------- design

def test_design_reproducible_and_space_filling():
    spec = _spec(n=50)
    d1, d2 = make_design(spec), make_design(spec)
    assert np.array_equal(d1.values, d2.values) and np.array_equal(d1.seeds, d2.seeds)
    assert d1.sha256 == d2.sha256
    other = make_design(_spec(n=50, seed=SEED + 1))
    assert not np.any(other.values == d1.values)
    assert not np.any(np.isin(other.seeds, d1.seeds))
    # the documented seed rule, each seed < 2**63, and sample i's seed independent of N
    ss = np.random.SeedSequence(SEED).spawn(50)
    for i in (0, 17, 49):
        assert d1.seeds[i] == int(ss[i].generate_state(1, np.uint64)[0] >> 1)
    assert np.all(d1.seeds >= 0) and d1.seeds.dtype == np.int64
    assert np.array_equal(sample_seeds(SEED, 20), d1.seeds[:20])
    # Latin hypercube: every one of the N strata of every key holds exactly one sample
    for j, v in enumerate(spec.vary):
        u = (d1.values[:, j] - v.low) / (v.high - v.low)
        assert np.array_equal(np.sort(np.floor(u * 50).astype(int)), np.arange(50))
    sob = make_design(_spec(n=64, sampler="sobol"))
    assert np.array_equal(sob.values, make_design(_spec(n=64, sampler="sobol")).values)
    for j, v in enumerate(spec.vary):
        assert v.low <= sob.values[:, j].min() and sob.values[:, j].max() < v.high
    # an integer key takes every integer of its range
    ispec = build_spec("exp1", n=30, vary=["simulation.substeps=1:3"], seed=1)
    assert ispec.vary[0].integer
    assert set(make_design(ispec).values[:, 0]) == {1.0, 2.0, 3.0}


def test_wilson_interval_by_hand():
    z = 1.959963984540054
    # 3 of 20: p = 0.15, z^2 = 3.841459; center (0.15 + 0.096036) / 1.192073 = 0.206394,
    # half-width 1.959964 * sqrt(0.006375 + 0.002401) / 1.192073 = 0.154025
    lo, hi = wilson_interval(3, 20)
    assert lo == pytest.approx(0.0523687, abs=1e-6)
    assert hi == pytest.approx(0.3604189, abs=1e-6)
    # 0 of 10: [0, z^2 / (n + z^2)]; 10 of 10 mirrors it
    assert wilson_interval(0, 10) == (0.0, pytest.approx(z * z / (10 + z * z), abs=1e-12))
    lo, hi = wilson_interval(10, 10)
    assert lo == pytest.approx(10 / (10 + z * z), abs=1e-12) and hi == 1.0


# ----------------------------------------------------------------------------- results

def test_rows_are_paired(campaign):
    t = campaign.table.to_pydict()
    assert len(t["sample"]) == N * len(CONTROLLERS)
    assert t["sample"] == [i for i in range(N) for _ in CONTROLLERS]
    assert t["controller"] == list(CONTROLLERS) * N
    design = make_design(_spec())
    keys = [v.split("=")[0] for v in VARY]
    for i in range(N):
        rows = range(i * 3, i * 3 + 3)
        for k in ("seed", *keys):
            assert len({t[k][r] for r in rows}) == 1, (i, k)
        assert t["seed"][i * 3] == design.seeds[i]
        assert [t[k][i * 3] for k in keys] == list(design.values[i])
    assert set(METRIC_KEYS) | {MARGIN, "status", "reason", "instants"} <= set(t)
    csv_head = (campaign.out / "results.csv").read_text().splitlines()[0]
    assert csv_head.replace('"', "").split(",") == campaign.table.column_names


def test_summary_numbers(campaign):
    s = json.loads((campaign.out / "summary.json").read_text())
    assert s["campaign"]["format"] == FORMAT and s["campaign"]["samples"] == N
    t = campaign.table.to_pydict()
    viol = np.array(t["violated"]).reshape(N, 3)
    theta = np.array(t["max_abs_theta_deg"], dtype=float).reshape(N, 3)
    for j, name in enumerate(CONTROLLERS):
        d = s["controllers"][name]
        k = int(viol[:, j].sum())
        assert d["violation"]["count"] == k and d["violation"]["rate"] == k / N
        assert d["violation"]["ci95"] == list(wilson_interval(k, N))
        q = d["metrics"]["max_abs_theta_deg"]
        assert q["q05"] == np.quantile(theta[:, j], 0.05)
        assert q["q50"] == np.median(theta[:, j]) and q["unit"] == "deg"
    pairs = {(p["a"], p["b"]): p for p in s["paired"]}
    assert set(pairs) == {("adaptive", "active"), ("adaptive", "smc"), ("active", "smc")}
    p = pairs[("adaptive", "smc")]
    v = p["violation"]
    assert v["both"] + v["only_a"] + v["only_b"] + v["neither"] == N
    assert v["only_a"] == int(np.sum(viol[:, 0] & ~viol[:, 2]))
    dth = p["difference_a_minus_b"]["max_abs_theta_deg"]
    assert dth["pairs"] == N
    assert dth["mean"] == pytest.approx(np.mean(theta[:, 0] - theta[:, 2]), rel=1e-12)
    assert dth["ci"][0] <= dth["mean"] <= dth["ci"][1]
    assert set(p["difference_a_minus_b"]) == {*MAIN_METRICS, MARGIN}
    for name in ("ecdf.png", "violation_map.png"):
        data = (campaign.out / "figures" / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
    assert (campaign.out / "summary.md").read_text().startswith("# Campaign: exp1")


def test_stats_helpers():
    rng = np.random.default_rng(0)
    a = rng.normal(1.0, 1.0, 200)
    b = a - 0.5 + rng.normal(0.0, 0.1, 200)
    r1 = paired_mean_difference(a, b, np.random.default_rng(1))
    r2 = paired_mean_difference(a, b, np.random.default_rng(1))
    assert r1 == r2 and r1["pairs"] == 200 and r1["method"] == "BCa"
    assert r1["ci"][0] < 0.5 < r1["ci"][1] and r1["ci"][1] - r1["ci"][0] < 0.05
    a[3] = np.nan  # pairs where either side is missing are left out
    assert paired_mean_difference(a, b, np.random.default_rng(1))["pairs"] == 199
    va = np.array([1, 1, 0, 0, 1], bool)
    vb = np.array([1, 0, 1, 0, 0], bool)
    t = violation_table(va, vb)
    assert (t["both"], t["only_a"], t["only_b"], t["neither"]) == (1, 2, 1, 1)
    assert t["mcnemar_p"] == 1.0  # 2 vs 1 discordant: exact binomial p = 1


def test_rows_rerun_alone_bit_identical(campaign, capsys):
    spec = _spec()
    design = make_design(spec)
    t = campaign.table.to_pylist()
    for r in np.random.default_rng(11).choice(len(t), size=4, replace=False):
        row = t[int(r)]
        values = {k: row[k] for k in design.keys}
        args = rerun_args(spec, row["controller"], values, row["seed"])
        rc = main([*args, "--json"])
        out = json.loads(capsys.readouterr().out)
        assert rc in (0, 3) and out["status"] == row["status"]
        for k in METRIC_KEYS:
            assert out[k] == row[k], (int(r), k, out[k], row[k])
    # the kept worst runs were re-run with trajectories and match their rows too
    index = json.loads((campaign.out / "worst" / "index.json").read_text())
    assert len(index) == 3 and all(e["rerun_matches_row"] for e in index)
    for e in index:
        assert all((campaign.out / f).stat().st_size > 0 for f in e["files"])


def test_noisy_rows_rerun_alone_bit_identical(tmp_path, capsys):
    """With sensor noise and timing jitter the seed decides the draws: a row still
    re-runs exactly, and each sample's controllers share that seed."""
    spec = build_spec("exp1", n=4, vary=["plant.payload_mass=0.5:3",
                                         "sensors.angle_noise_deg=0.05:0.5"],
                      t_final=0.5, seed=21, overrides={"timing.jitter": 2e-4})
    res = run_campaign(spec, tmp_path / "noisy", progress=False, figures=False)
    rows = res.table.to_pylist()
    for r in (1, 5, 9):
        row = rows[r]
        values = {k: row[k] for k in spec.keys}
        assert main([*rerun_args(spec, row["controller"], values, row["seed"]),
                     "--json"]) in (0, 3)
        out = json.loads(capsys.readouterr().out)
        assert all(out[k] == row[k] for k in METRIC_KEYS), r
    # another seed, same plant values: the noise differs, so the metrics do
    row = rows[1]
    values = {k: row[k] for k in spec.keys}
    main([*rerun_args(spec, row["controller"], values, row["seed"] + 1), "--json"])
    assert json.loads(capsys.readouterr().out)["max_abs_theta_deg"] != row["max_abs_theta_deg"]


def test_unify_types_a_column_by_its_values():
    import pyarrow as pa

    from antiswing.campaign import _unify

    a = pa.table({"m": pa.array([None, None], pa.float64()), "x": [1.0, 2.0]})
    b = pa.table({"m": pa.array(["late", None]), "x": [3.0, 4.0]})
    ua, ub = _unify([a, b])
    assert ua.schema == ub.schema and ua.schema.field("m").type == pa.string()
    assert ua.column("m").null_count == 2 and ub.column("m").to_pylist() == ["late", None]


def test_frozen_model_for_a_scenario_without_model(tmp_path, capsys):
    toml = tmp_path / "mine.toml"
    toml.write_text('name = "mine"\n[plant]\npayload_mass = 1.0\n[simulation]\nt_final = 1.0\n')
    spec = build_spec(str(toml), n=3, controllers="smc", vary=["plant.payload_mass=2:3"],
                      seed=5)
    fixed = dict(spec.fixed)
    assert fixed["model.payload_mass"] == 1.0 and fixed["model.rope_length"] == 0.8
    design = make_design(spec)
    scen = sample_scenario(spec.base, design, 0)
    assert scen.plant.payload_mass == design.values[0, 0] >= 2.0
    assert scen.model_params.payload_mass == 1.0  # the controller never sees the plant
    res = run_campaign(spec, tmp_path / "out", progress=False, figures=False)
    row = res.table.to_pylist()[1]
    rc = main([*rerun_args(spec, "smc", {"plant.payload_mass": row["plant.payload_mass"]},
                           row["seed"]), "--json"])
    out = json.loads(capsys.readouterr().out)
    assert rc in (0, 3) and all(out[k] == row[k] for k in METRIC_KEYS)
    # varying model.* as well: that key follows the design, the others stay frozen
    spec2 = build_spec(str(toml), n=3, controllers="smc",
                       vary=["plant.payload_mass=2:3", "model.payload_mass=2:3"], seed=5)
    assert "model.payload_mass" not in dict(spec2.fixed)
    s2 = sample_scenario(spec2.base, make_design(spec2), 1)
    assert s2.model_params.payload_mass == make_design(spec2).values[1, 1]


# ----------------------------------------------------------------------------- reproducibility

def test_same_seed_gives_byte_identical_files(campaign, tmp_path):
    again = run_campaign(_spec(), tmp_path / "again", chunk=N, progress=False,
                         figures=False)
    for name in ("results.parquet", "results.csv", "summary.json", "summary.md"):
        assert _bytes(again.out, name) == _bytes(campaign.out, name), name
    other = run_campaign(_spec(seed=SEED + 1), tmp_path / "other", progress=False,
                         figures=False)
    assert _bytes(other.out, "results.csv") != _bytes(campaign.out, "results.csv")
    assert _bytes(other.out, "summary.json") != _bytes(campaign.out, "summary.json")


def test_dask_cluster_gives_the_local_results(campaign, tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        res = run_campaign(_spec(), tmp_path / "dask", chunk=3, progress=False,
                           figures=False, dask=cluster.scheduler_address)
    assert res.run["executor"].startswith("dask") and res.run["chunks"]["computed"] == 4
    for name in ("results.parquet", "results.csv", "summary.json"):
        assert _bytes(res.out, name) == _bytes(campaign.out, name), name


def test_resume_after_sigkill(tmp_path):
    n, chunk = 60, 2
    args = ["campaign", "exp1", "--n", str(n), "--t-final", "6", "--seed", "9",
            "--vary", *VARY, "--chunk", str(chunk)]
    killed = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "antiswing", *args, "--out", str(killed)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env=dict(os.environ))
    # an unfinished campaign lives beside --out and is moved there when it completes
    chunks = partial_dir(killed) / "chunks"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if chunks.is_dir() and any(p.suffix == ".parquet" for p in chunks.iterdir()):
            break
        time.sleep(0.001)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL, "the campaign ended before it was killed"
    n_chunks = math.ceil(n / chunk)
    have = len(list(chunks.glob("chunk-*.parquet")))
    assert 1 <= have < n_chunks and not killed.exists()

    assert main([*args, "--out", str(killed), "--resume"]) == 0
    ref = tmp_path / "ref"
    assert main([*args, "--out", str(ref)]) == 0
    run = json.loads((killed / "run.json").read_text())
    assert run["chunks"]["resumed"] >= have and run["chunks"]["total"] == n_chunks
    assert run["chunks"]["resumed"] + run["chunks"]["computed"] == n_chunks
    assert not partial_dir(killed).exists()
    samples = pq.read_table(killed / "results.parquet").column("sample").to_numpy()
    assert np.array_equal(samples, np.repeat(np.arange(n), 3))  # none lost, none twice
    for name in ("results.parquet", "results.csv", "summary.json"):
        assert _bytes(killed, name) == _bytes(ref, name), name


def test_resume_refuses_a_different_design(campaign, capsys):
    out = str(campaign.out)
    before = _bytes(campaign.out, "manifest.json")
    base = ["campaign", "exp1", "--t-final", "1", "--seed", str(SEED), "--vary", *VARY,
            "--out", out, "--resume"]
    assert main([*base, "--n", str(N + 1)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "different campaign" in err and "n" in err
    assert main([*base[:3], "2", *base[4:], "--n", str(N)]) == 2  # another horizon
    assert "scenario" in capsys.readouterr().err
    assert main([*base, "--n", str(N), "--chunk", "4"]) == 2
    assert "--chunk" in capsys.readouterr().err
    assert _bytes(campaign.out, "manifest.json") == before


# ----------------------------------------------------------------------------- input errors

@pytest.mark.parametrize("vary, needle", [
    (["plant.nosuch=0:1"], "unknown key 'plant.nosuch'"),
    (["plant.payload_mass=3:1"], "LO must be < HI"),
    (["plant.payload_mass=0:1"], "plant.payload_mass = 0"),
    (["friction.quadratic=-1:1"], "friction.quadratic = 1"),
    (["plant.payload_mass=a:b"], "must be numbers"),
    (["plant.payload_mass"], "SECTION.KEY=LO:HI"),
    (["simulation.seed=0:5"], "cannot be varied"),
    (["simulation.mode=0:1"], "only numeric keys"),
    (["simulation.substeps=1:2.5"], "must be integers"),
    (["rail.hard_stop=0.35:0.9", "rail.limit=0.31:0.5"], "corner"),
])
def test_bad_vary_is_one_line_exit_2(tmp_path, capsys, vary, needle):
    out = tmp_path / "never"
    rc = main(["campaign", "exp1", "--n", "4", "--t-final", "0.1", "--vary", *vary,
               "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and err.startswith("antiswing: error: ") and needle in err
    assert not out.exists()


def test_bad_arguments_exit_2(tmp_path, capsys):
    base = ["campaign", "exp1", "--t-final", "0.1", "--out", str(tmp_path / "x")]
    for extra, needle in ((["--n", "0"], "--n"), (["--n", "2", "--controllers", "lqr"],
                                                  "'lqr'"),
                          (["--n", "2", "--keep-worst", "-1"], "--keep-worst")):
        assert main([*base, *extra]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and needle in err


def test_a_campaign_with_nothing_varied_says_its_runs_are_repeats(tmp_path):
    spec = build_spec("exp1", n=3, controllers="pd", t_final=0.5)
    note = repeats_note(spec)
    assert note is not None and "3 runs per controller are repeats" in note
    res = run_campaign(spec, tmp_path / "c", progress=False, figures=False)
    # the claim behind the note: every sample is the same run, bit for bit
    for col in ("max_abs_x", "final_error", "force_energy"):
        values = res.table.column(col).to_pylist()
        assert len(values) == 3 and len(set(values)) == 1, (col, values)
    assert json.loads((tmp_path / "c" / "summary.json").read_text())["campaign"]["note"] == note
    assert "Note: nothing is varied" in (tmp_path / "c" / "summary.md").read_text()
    # varied plants, or random draws, are not repeats
    assert repeats_note(build_spec("exp1", n=3, vary=["plant.payload_mass=0.5:3"])) is None
    noisy = build_spec("exp1", n=3, overrides={"sensors.angle_noise_deg": 0.1})
    assert "random sensor noise" in repeats_note(noisy)


def test_violation_map_titles_neither_overlap_nor_leave_the_figure(tmp_path, monkeypatch):
    import antiswing.campaign as campaign

    saved = {}

    def keep(fig, path):
        fig.canvas.draw()
        saved[Path(path).name] = [ax.title.get_window_extent() for ax in fig.axes
                                  if ax.get_title()], fig.bbox

    spec = build_spec("exp1", n=6, vary=["sensors.encoder_resolution=0:1e-4",
                                         "plant.payload_mass=0.5:3"], t_final=0.5)
    res = run_campaign(spec, tmp_path / "c", progress=False, figures=False)
    # the campaign draws its figures in a child process: draw this one here, from the
    # same table and summary, to look at it
    monkeypatch.setattr(campaign, "_save", keep)
    campaign.plot_violation_map(spec, make_design(spec), res.table, res.summary,
                                tmp_path / "violation_map.png")
    boxes, fig_box = saved["violation_map.png"]
    assert len(boxes) == 3  # one panel per controller
    for b in boxes:
        assert fig_box.x0 <= b.x0 and b.x1 <= fig_box.x1 and b.y1 <= fig_box.y1, (b, fig_box)
    for a, b in zip(boxes, boxes[1:], strict=False):
        assert a.x1 < b.x0, (a, b)  # left to right, with a gap


def test_seed_only_samples_pack_as_each_sample_alone():
    """With nothing varied, pack_chunk packs one scenario per controller and swaps in each
    sample's PRNG state: every field of every run equals the packing of that sample's own
    validated scenario (sensor noise and jitter on, so the seeds matter)."""
    import dataclasses

    from antiswing.campaign import _tasks, pack_chunk

    spec = build_spec("exp1", n=5, vary=(), t_final=0.5, seed=SEED,
                      overrides={"sensors.angle_noise_deg": 0.1, "timing.jitter": 1e-4})
    design = make_design(spec)
    task = _tasks(spec, design, 5, [0])[0]
    runs = pack_chunk(task)
    assert len(runs) == 5 * len(CONTROLLERS)
    for i in range(5):
        scen = sample_scenario(spec.base, design, i)
        for j, kind in enumerate(spec.controller_refs):
            want, got = scen.packed(kind), runs[i * len(CONTROLLERS) + j]
            for f in dataclasses.fields(want):
                a, b = getattr(want, f.name), getattr(got, f.name)
                assert (np.array_equal(a, b) and a.dtype == b.dtype
                        if isinstance(a, np.ndarray) else a == b or (a != a and b != b)), f.name
    # distinct seeds, distinct states; no state array shared between runs
    assert len({r.rng.tobytes() for r in runs[::len(CONTROLLERS)]}) == 5
    assert len({id(r.rng) for r in runs}) == len(runs)


def test_arrow_columns_without_pyarrow_conversions_equal_pyarrows():
    """campaign._arrow_array and column_numpy (Arrow arrays built from numpy buffers and
    read back from them, so that pyarrow does not import pandas) give what pa.array and
    to_numpy give: equal arrays, with nulls, with slices (offsets), for every type a
    results table holds."""
    import pyarrow as pa

    from antiswing.campaign import _arrow_array, column_numpy

    cases = [
        (np.array([3, -1, 2**62], dtype=np.int64), pa.int64()),
        (np.array([0.5, np.nan, -0.0, np.inf]), pa.float64()),
        ([0.25, None, -0.0, float("nan")], pa.float64()),
        ([None, None], pa.float64()),
        ([7, None, -(2**63)], pa.int64()),
        ([True, None, False, True, True, False, True, False, True], pa.bool_()),
        ([False] * 3, pa.bool_()),
        (["ok", None, "", "diverged", "ünï"], pa.string()),
    ]
    for values, t in cases:
        ours, ref = _arrow_array(values, t), pa.array(values, type=t)
        # repr tells NaN, -0.0 and None apart (Arrow's equals has NaN != NaN)
        assert ours.type == ref.type and ours.null_count == ref.null_count, (values, t)
        assert [repr(v) for v in ours.to_pylist()] == [repr(v) for v in ref.to_pylist()]
        table = pa.Table.from_arrays([ref], names=["c"])
        for tab in (table, table.slice(1)):
            got = column_numpy(tab, "c")
            want = tab.column("c").to_numpy(zero_copy_only=False)
            if t == pa.bool_():
                want = want.astype(bool)  # None -> False, as the campaign reads it
            elif t == pa.string():
                want = np.array(["" if v is None else v for v in want], dtype=object)
            assert got.dtype == want.dtype and got.shape == want.shape, (values, t)
            assert np.array_equal(got, want, equal_nan=got.dtype.kind == "f"), (values, t)


def test_figures_from_the_figure_process_are_the_in_process_figures(tmp_path, monkeypatch):
    """The forked figure process draws byte-identical PNGs to drawing them here from the
    finished table (what a platform without fork, or a dask run, does); a failure in the
    child is an error of the campaign, not a missing file."""
    import antiswing.campaign as campaign

    spec = build_spec("exp1", n=4, vary=["plant.payload_mass=0.5:3"], t_final=0.5)
    res = run_campaign(spec, tmp_path / "c", progress=False)
    here = tmp_path / "here"
    campaign.draw_figures(spec, make_design(spec), res.table, res.summary, here,
                          res.summary["campaign"]["guard"])
    for name in ("ecdf.png", "violation_map.png"):
        assert (tmp_path / "c" / "figures" / name).read_bytes() == \
            (here / "figures" / name).read_bytes(), name

    def broken(*args, **kwargs):
        raise ValueError("no figure today")

    monkeypatch.setattr(campaign, "plot_ecdfs", broken)  # inherited by the forked child
    with pytest.raises(RuntimeError, match="no figure today"):
        run_campaign(spec, tmp_path / "d", progress=False)
