"""The leaderboard (``antiswing benchmark``): its cells, their pairing, the stated ranking
rule, the safety layers (guard counted, CBF labelled and filtering) and one-line refusals
that write nothing.  Very small N and horizons: seconds, not minutes."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from antiswing.benchmark import LEVELS, rank_key, run_benchmark
from antiswing.cli import main
from antiswing.controllers.cbf import CBFSafetyFilter
from antiswing.scenario import load_scenario
from antiswing.stats import wilson_interval

N, N_SLOW, T_FINAL = 4, 2, 3.0
CONTROLLERS = ("adaptive", "smc")


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench") / "lb"
    res = run_benchmark("exp1", out, n=N, n_slow=N_SLOW, levels="ideal,slow",
                        controllers=",".join(CONTROLLERS), seed=5, t_final=T_FINAL,
                        overrides={"friction.static": 0.5}, progress=False, timing=False)
    return out, res, pd.read_parquet(out / "results.parquet")


def test_cells_are_controllers_by_safety_layers_per_level(bench):
    out, res, table = bench
    expected = {f"{c}/{s}" for c in CONTROLLERS for s in ("none", "guard", "cbf")}
    for level in ("ideal", "slow"):
        cells = res["levels"][level]["cells"]
        assert set(cells) == expected
        for name, c in cells.items():
            # fast cells (compiled, no CBF) run N samples, CBF cells the first N_SLOW
            assert c["runs"] == (N_SLOW if name.endswith("/cbf") else N)
            rows = table[(table["level"] == level) & (table["cell"] == name)]
            assert sorted(rows["sample"]) == list(range(c["runs"]))
        # every level's scenario is its stated overrides (period, force limit)
        lev = table[table["level"] == level]
        assert set(lev["controller"][lev["safety"] == "cbf"]) == {f"{c}+cbf"
                                                                  for c in CONTROLLERS}
    assert (out / "leaderboard.md").is_file() and (out / "results.csv").is_file()
    assert (out / "figures" / "move_vs_swing.png").stat().st_size > 0
    assert (out / "figures" / "violations.png").stat().st_size > 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["levels"]["slow"]["overrides"]["simulation.control_period"] == 0.01
    assert summary["n"] == N and summary["n_slow"] == N_SLOW


def test_every_level_has_a_drive_force_limit():
    for _desc, over in LEVELS.values():
        assert over["drive.force_limit"] > 0


def test_sample_i_is_the_same_plant_and_seed_in_every_cell(bench):
    _out, _res, table = bench
    keys = ["plant.payload_mass", "plant.rope_length", "seed"]
    ref = table[(table["level"] == "ideal") & (table["cell"] == "adaptive/none")]
    ref = ref.set_index("sample")[keys]
    assert ref["seed"].nunique() == N  # distinct noise seeds per sample
    for (_level, _cell), rows in table.groupby(["level", "cell"]):
        got = rows.set_index("sample")[keys]
        pd.testing.assert_frame_equal(got, ref.loc[got.index], check_exact=True)


def test_ranking_follows_the_stated_rule(bench):
    out, res, _table = bench
    for level, lv in res["levels"].items():
        keys = [rank_key(lv["cells"][name]) for name in lv["ranking"]]
        assert keys == sorted(keys)
        # the key is (rate, median move time, upper Wilson bound, name), from the rows
        for c in lv["cells"].values():
            assert c["violation_rate"] == c["violations"] / c["runs"]
            assert c["violation_ci95"][1] == pytest.approx(
                wilson_interval(c["violations"], c["runs"])[1], abs=1e-15)
        # and leaderboard.md lists the level's table in that order
        md = (out / "leaderboard.md").read_text()
        block = md.split(f"## Level `{level}`")[1].split("## ")[0]
        listed = [line.split("|")[2].strip() for line in block.splitlines()
                  if line.startswith("| ") and line.split("|")[1].strip().isdigit()]
        assert listed == lv["ranking"]


def test_rank_key_orders_by_rate_then_move_time_then_evidence():
    def cell(name, k, n, move):
        return {"cell": name, "violations": k, "runs": n,
                "violation_ci95": list(wilson_interval(k, n)), "move_time_median": move}

    safe_slow = cell("a/guard", 0, 16, 5.0)
    safe_fast = cell("b/guard", 0, 16, 2.0)
    never = cell("c/none", 0, 16, None)  # never arrives: after every cell that does
    unsafe_fast = cell("d/none", 1, 16, 1.0)  # fastest, but it left the rail once
    few = cell("e/cbf", 0, 4, 1.0)
    tie = cell("f/cbf", 0, 32, 1.0)  # same rate and time as e/cbf, more samples: first
    order = sorted([unsafe_fast, never, few, safe_slow, safe_fast, tie], key=rank_key)
    assert [c["cell"] for c in order] == ["f/cbf", "e/cbf", "b/guard", "a/guard", "c/none",
                                          "d/none"]


def test_guarded_cells_count_their_violations_and_interventions(bench):
    _out, res, table = bench
    for level, lv in res["levels"].items():
        for name, c in lv["cells"].items():
            rows = table[(table["level"] == level) & (table["cell"] == name)]
            assert c["violations"] == int(rows["violated"].sum())
            assert c["violation_rate"] == c["violations"] / c["runs"]
        g = lv["cells"]["adaptive/guard"]
        # the guard acts on the adaptive law's overshoot (it intervenes in every run)
        assert g["guard_interventions"]["count"] == N
        assert g["guard_interventions"]["q25"] >= 1
        assert lv["cells"]["adaptive/none"]["guard_interventions"]["count"] == 0
        rows = table[(table["level"] == level) & (table["cell"] == "adaptive/guard")]
        assert g["guard_outside"] == sum(v is False for v in
                                         rows["guard_assumptions_ok"].tolist())
    # at 1 kHz ideal the guard's assumptions hold; on the slow loop (lag, delay, encoder,
    # filtered velocity) it flags the start 2 mm from -chi as not recoverable in every run
    assert res["levels"]["ideal"]["cells"]["adaptive/guard"]["guard_outside"] == 0
    assert res["levels"]["slow"]["cells"]["adaptive/guard"]["guard_outside"] == N
    # the unguarded adaptive law leaves the rail (friction 0.5 N) and the guard stops it
    # on the same plants: pooled rates per layer are these counts
    ideal = res["levels"]["ideal"]["cells"]
    assert ideal["adaptive/none"]["violations"] == N
    assert ideal["adaptive/guard"]["violations"] == 0
    rates = res["safety_rates"]["ideal"]
    assert rates["guard"]["violations"] == sum(ideal[f"{c}/guard"]["violations"]
                                               for c in CONTROLLERS)
    assert rates["none"]["runs"] == N * len(CONTROLLERS)


def test_paired_differences_against_the_reference(bench):
    _out, res, table = bench
    lv = res["levels"]["ideal"]
    assert lv["cells"]["adaptive/none"]["vs_reference"] is None  # the reference itself
    vs = lv["cells"]["adaptive/guard"]["vs_reference"]
    assert vs["pairs"] == N
    # guarded vs unguarded adaptive: the peak force differs on the same plants
    rows = table[table["level"] == "ideal"]
    a = rows[rows["cell"] == "adaptive/guard"].sort_values("sample")["max_abs_force"]
    b = rows[rows["cell"] == "adaptive/none"].sort_values("sample")["max_abs_force"]
    assert vs["max_abs_force"]["mean"] == pytest.approx(float(np.mean(a.values - b.values)),
                                                        rel=1e-12, abs=1e-12)
    # CBF cells pair on their N_SLOW samples only
    assert lv["cells"]["smc/cbf"]["vs_reference"]["pairs"] == N_SLOW


def test_cbf_reference_is_labelled_and_filters_near_the_rail():
    scen = load_scenario("exp1", {"friction.static": 0.0, "drive.force_limit": 50.0,
                                  "simulation.t_final": 4.0})
    ctrl = scen.make_controller("cbf:adaptive")
    assert isinstance(ctrl, CBFSafetyFilter) and ctrl.name == "adaptive+cbf"
    assert ctrl.gains.force_limit == 50.0  # the drive's limit is the filter's box
    bare = scen.simulate("adaptive")
    filt = scen.simulate(controller=ctrl)
    assert bare.metrics["violated"]  # frictionless: the adaptive law overshoots chi
    chi = scen.rail.limit
    # the filter changes the command where the trolley is near the rail, and only there
    dF = filt.telemetry["cbf_intervention"]
    near = np.abs(filt.state[:, 0]) > chi - 0.05
    assert np.max(np.abs(dF[near])) > 1.0  # [N]
    assert filt.metrics["max_x"] < bare.metrics["max_x"]
    from antiswing.campaign import build_spec

    spec = build_spec("exp1", n=2, controllers="adaptive,cbf:adaptive", t_final=0.5)
    assert spec.controllers == ("adaptive", "adaptive+cbf")
    assert spec.controller_refs == ("adaptive", "cbf:adaptive")


def test_compute_time_is_per_control_step():
    from antiswing.benchmark import compute_time

    base = load_scenario("exp1", {"friction.static": 0.0, "drive.force_limit": 50.0,
                                  "simulation.t_final": 3.0})
    c = compute_time(base, "adaptive", "cbf")
    assert c["steps"] == 3001  # one law call per control instant (1 kHz, both ends)
    assert 0 < c["median_us"] <= c["p99_us"]
    assert 0 < c["cbf_active_share"] < 1 and not c["compiled"]
    assert compute_time(base, "adaptive", "none")["compiled"]


def test_safety_layers_have_their_own_compute_time():
    """The guard's and the CBF filter's own cost per control step: positive and finite
    for their cells, None for the unguarded cells; the guard's replay recomputes the
    recorded guarded commands bit for bit (so the timed calls are the loop's work)."""
    from antiswing.benchmark import compute_time

    base = load_scenario("exp1", {"friction.static": 0.0, "drive.force_limit": 50.0,
                                  "simulation.t_final": 3.0})
    g = compute_time(base, "adaptive", "guard")
    sc = g["safety_compute"]
    assert sc["layer"] == "guard" and sc["steps"] == 3001 and sc["replay_exact"]
    assert math.isfinite(sc["p99_us"]) and 0 < sc["median_us"] <= sc["p99_us"]
    # the replay went through the guard's intervening branches, as the run did
    guarded = base.with_overrides({"guard.enabled": True}).simulate("adaptive", record=False)
    assert sc["interventions"] == guarded.metrics["guard_interventions"] > 0
    assert compute_time(base, "adaptive", "none")["safety_compute"] is None
    c = compute_time(base, "adaptive", "cbf")
    f = c["safety_compute"]
    assert f["layer"] == "cbf" and f["steps"] == c["steps"] == 3001
    # timed inside the same calls: the filter's part is at most the whole, step by step,
    # so its quantiles are too
    assert 0 < f["median_us"] <= c["median_us"] and f["p99_us"] <= c["p99_us"]


@pytest.mark.parametrize("argv,flag", [
    (["--levels", "ideal,fast"], "--levels"),
    (["--levels", ""], "--levels"),
    (["--safety", "none,shield"], "--safety"),
    (["--safety", "guard,guard"], "--safety"),
    (["--controllers", "adaptive,nosuch"], "nosuch"),
    (["--controllers", "cbf:adaptive"], "--controllers"),
    (["--n", "8", "--n-slow", "9"], "--n-slow"),
    (["--n", "1"], "--n"),
    (["--reference", "lqr/none"], "--reference"),
])
def test_bad_options_are_one_line_errors_and_write_nothing(tmp_path, capsys, argv, flag):
    out = tmp_path / "lb"
    code = main(["benchmark", "exp1", "--n", "2", "--t-final", "0.2", "--out", str(out),
                 *argv])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and flag in err
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_an_earlier_benchmark_is_refused_without_overwrite(bench, capsys):
    out, _res, _table = bench
    before = (out / "summary.json").read_bytes()
    code = main(["benchmark", "exp1", "--n", "2", "--t-final", "0.2", "--levels", "ideal",
                 "--controllers", "smc", "--safety", "none", "--out", str(out)])
    assert code == 2 and "--overwrite" in capsys.readouterr().err
    assert (out / "summary.json").read_bytes() == before
    assert math.isfinite(json.loads(before)["wall_s"])


def test_the_cached_plan_is_the_fresh_solve():
    """Scenario.make_controller("planner") solves once per process (campaign samples share
    the frozen nominal model); the cached plan is bit for bit a fresh IPOPT solve."""
    pytest.importorskip("casadi")
    from antiswing.planning import PlanBounds, plan_minimum_time

    scen = load_scenario("exp1")
    a, b = scen.make_controller("planner"), scen.make_controller("planner")
    assert a.plan is b.plan
    gains = scen.controller.planner.model_dump()
    gains.pop("k_p"), gains.pop("k_d")
    fresh = plan_minimum_time(scen.model_params, scen.rail, PlanBounds(**gains),
                              start=-0.3)
    np.testing.assert_array_equal(fresh.time, a.plan.time)
    np.testing.assert_array_equal(fresh.state, a.plan.state)


def test_leaderboard_on_the_hoisting_crane_varies_the_rope_travel(tmp_path):
    """The leaderboard of transport-lower: its design varies hoist.target_length over the
    hoist's range less 5 cm (stated in summary.json and leaderboard.md; plant.rope_length
    is l(0) there and may not differ from hoist.initial_length), the N samples have N
    distinct targets, and sample i has the same target, payload and seed in every cell."""
    out = tmp_path / "lb"
    res = run_benchmark("transport-lower", out, n=N, n_slow=N_SLOW, levels="ideal",
                        safety="none,guard", controllers="pd", reference="pd/none",
                        seed=3, t_final=8.0,
                        progress=False, timing=False)
    assert res["vary"] == ["plant.payload_mass=0.5:3", "hoist.target_length=0.35:1.15"]
    assert "hoist.target_length=0.35:1.15" in (out / "leaderboard.md").read_text()
    table = pd.read_parquet(out / "results.parquet")
    keys = ["plant.payload_mass", "hoist.target_length", "seed"]
    ref = table[table["cell"] == "pd/none"].set_index("sample")[keys]
    assert ref["hoist.target_length"].between(0.35, 1.15).all()
    assert ref["hoist.target_length"].nunique() == N
    for _cell, rows in table.groupby("cell"):
        pd.testing.assert_frame_equal(rows.set_index("sample")[keys], ref, check_exact=True)
