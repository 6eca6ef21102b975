"""``--guard`` is one rule in every command (antiswing.guard.guard_overrides).

The guard needs a drive force limit: the scenario's ``[drive] force_limit``, or
``--guard-force-limit N`` (exactly ``--set drive.force_limit=N``); without one every command
refuses (tests/test_bad_inputs_cli.py holds those refusals).  Every output of a guarded run
states its bound.  The bound here, 12.5 N, is below the 18.3 N the adaptive law asks for in
exp1's first second, so the bound is also seen to hold, not only printed.

Horizons are 0.2-0.6 s and campaigns 2-3 samples, so the file stays fast.
"""

from __future__ import annotations

import csv
import json
import math

import pytest

from antiswing.cli import main
from antiswing.errors import InputError
from antiswing.guard import (
    GuardParams,
    force_bound,
    guard_info,
    guard_overrides,
    missing_bound_message,
    pack_guard,
)

F = 12.5
LABEL = "guard on, |F| <= 12.5 N"


def run(argv, capsys):
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


# ------------------------------------------------------------------ the rule itself

def test_guard_overrides_is_the_rule():
    assert guard_overrides(False) == {}
    assert guard_overrides(True) == {"guard.enabled": True}
    assert guard_overrides(True, 50) == {"guard.enabled": True, "drive.force_limit": 50.0}
    # the same limit given twice is no conflict
    assert guard_overrides(True, 30.0, {"drive.force_limit": 30.0})["drive.force_limit"] == 30.0
    with pytest.raises(InputError, match=r"^--guard-force-limit 50: only with --guard"):
        guard_overrides(False, 50)
    with pytest.raises(InputError, match="two drive force limits"):
        guard_overrides(True, 50, {"drive.force_limit": 30.0})
    for bad in (0, -1.0, math.nan, math.inf, True, "50"):
        with pytest.raises(InputError, match=r"^--guard-force-limit = .*: must be a finite "
                                             r"force > 0 \[N\]"):
            guard_overrides(True, bad)


def test_force_bound_is_the_smaller_limit_and_the_packed_guard_uses_it():
    from antiswing.digital import DriveParams
    from antiswing.guard import GP_FB
    from antiswing.scenario import load_scenario

    cases = [((None, 50.0), 50.0), ((30.0, 50.0), 30.0), ((80.0, 50.0), 50.0),
             ((30.0, None), 30.0), ((None, None), None)]
    for (g, d), expected in cases:
        guard, drive = GuardParams(enabled=True, force_limit=g), DriveParams(force_limit=d)
        assert force_bound(guard, drive) == expected
        if expected is None:
            continue
        s = load_scenario("exp1", {"guard.enabled": True, "guard.force_limit": g,
                                   "drive.force_limit": d} if g is not None else
                          {"guard.enabled": True, "drive.force_limit": d})
        gp = pack_guard(s.guard, s.plant, s.drive, s.sensors, s.timing, s.rail,
                        s.simulation.control_period)
        assert gp[GP_FB] == expected
        assert guard_info(s) == {"enabled": True, "force_limit": expected,
                                 "label": f"guard on, |F| <= {expected:g} N"}


def test_the_library_refuses_a_guard_without_a_limit_with_the_same_line():
    from antiswing.digital import DriveParams, SensorParams, TimingParams
    from antiswing.params import PlantParams, RailParams
    from antiswing.scenario import load_scenario

    with pytest.raises(InputError) as exc:
        load_scenario("exp1", {"guard.enabled": True})
    assert str(exc.value) == missing_bound_message("exp1")
    with pytest.raises(InputError) as exc:
        pack_guard(GuardParams(enabled=True), PlantParams(), DriveParams(), SensorParams(),
                   TimingParams(), RailParams(), 1e-3)
    assert str(exc.value) == missing_bound_message()
    assert guard_info(load_scenario("exp1")) is None


# ------------------------------------------------------------------ simulate

def test_simulate_states_the_bound_and_keeps_it(capsys, tmp_path):
    code, out, _ = run(["simulate", "exp1", "--t-final", "0.6", "--guard",
                        "--guard-force-limit", str(F), "--json"], capsys)
    assert code == 0
    data = json.loads(out)
    assert data["guard"] == {"enabled": True, "force_limit": F, "label": LABEL}
    # the adaptive law asks for 18.3 N here: the guarded drive holds it at 12.5 N
    assert data["max_abs_force"] == F
    code, out, _ = run(["simulate", "exp1", "--t-final", "0.6", "--guard",
                        "--guard-force-limit", str(F), "--out", str(tmp_path)], capsys)
    assert code == 0
    lines = out.strip().splitlines()
    assert any(ln.strip() == LABEL for ln in lines)  # under the table's title
    assert lines[-2].endswith(f"; {LABEL}")  # the summary line
    saved = json.loads((tmp_path / "exp1_adaptive_sampled.json").read_text())
    assert saved["guard"]["force_limit"] == F
    code, out, _ = run(["simulate", "exp1", "--t-final", "0.2", "--json"], capsys)
    assert json.loads(out)["guard"] is None and "guard on" not in out


def test_simulate_guard_force_limit_is_set_drive_force_limit_bit_for_bit(capsys):
    runs = []
    for extra in (["--guard-force-limit", str(F)], ["--set", f"drive.force_limit={F}"]):
        code, out, _ = run(["simulate", "exp1", "--t-final", "0.6", "--controller", "smc",
                            "--guard", *extra, "--json"], capsys)
        assert code == 0
        runs.append(json.loads(out))
    assert runs[0] == runs[1]
    assert runs[0]["guard_interventions"] is not None


# ------------------------------------------------------------------ campaign

def _campaign(tmp_path, name, extra, capsys):
    out = tmp_path / name
    code, printed, _ = run(["campaign", "exp1", "--n", "3", "--t-final", "0.3",
                            "--controllers", "adaptive,smc", "--vary",
                            "plant.payload_mass=0.5:3", "--guard", *extra, "--out", str(out)],
                           capsys)
    assert code == 0
    return out, printed


def test_campaign_states_the_bound_everywhere_and_matches_set(tmp_path, capsys):
    import pyarrow.parquet as pq

    a, printed = _campaign(tmp_path, "a", ["--guard-force-limit", str(F)], capsys)
    b, _ = _campaign(tmp_path, "b", ["--set", f"drive.force_limit={F}"], capsys)
    summary = json.loads((a / "summary.json").read_text())
    assert summary["campaign"]["guard"] == {"enabled": True, "force_limit": F, "label": LABEL}
    assert f"Every run with the rail guard: {LABEL}." in (a / "summary.md").read_text()
    assert LABEL in printed.splitlines()[0]
    table = pq.read_table(a / "results.parquet")
    assert table.schema.metadata[b"antiswing.guard"] == LABEL.encode()
    assert max(table.column("max_abs_force").to_pylist()) == F
    # the same campaign through --set: the same rows, bit for bit
    assert (a / "results.csv").read_bytes() == (b / "results.csv").read_bytes()
    # a row re-runs with simulate from the recipe's --set keys (the guard's included)
    assert "--set guard.enabled=true --set drive.force_limit=12.5" in summary["rerun"]["command"]


def test_campaign_varying_the_force_limit_states_the_range(tmp_path, capsys):
    out = tmp_path / "v"
    code, _, _ = run(["campaign", "exp1", "--n", "3", "--t-final", "0.2", "--controllers",
                      "smc", "--guard", "--vary", "drive.force_limit=10:20", "--out", str(out)],
                     capsys)
    assert code == 0
    g = json.loads((out / "summary.json").read_text())["campaign"]["guard"]
    with open(out / "results.csv", newline="") as fh:
        limits = [float(r["drive.force_limit"]) for r in csv.DictReader(fh)]
    assert g["force_limit"] == min(limits) and g["force_limit_max"] == max(limits)
    assert 10 <= g["force_limit"] < g["force_limit_max"] < 20
    assert g["label"] == (f"guard on, |F| <= F_b, F_b = {min(limits):g} ... {max(limits):g} N "
                          "per sample (drive.force_limit varied)")


# ------------------------------------------------------------------ study

def test_study_states_the_bound_and_keeps_each_levels_own_limit(tmp_path, capsys):
    out = tmp_path / "s"
    code, printed, _ = run(["study", "digital", "exp1", "--n", "2", "--t-final", "0.3",
                            "--factors", "force_limit", "--guard", "--guard-force-limit",
                            str(F), "--out", str(out)], capsys)
    assert code == 0
    res = json.loads((out / "study.json").read_text())
    assert res["guard_base"] == {"enabled": True, "force_limit": F, "label": LABEL}
    assert res["baseline"]["drive.force_limit"] == F
    levels = {r["level"]: r for r in res["factors"]["force_limit"]["levels"]}
    # where a level sets no limit, both arms run on the guard's; a level's own stays
    assert levels["none"]["guard"]["force_limit"] == F
    assert levels["none"]["drive_force_limit"] == F
    for lev, f in (("50 N", 50.0), ("30 N", 30.0), ("20 N", 20.0), ("12 N", 12.0)):
        assert levels[lev]["guard"]["force_limit"] == f
        assert levels[lev]["drive_force_limit"] == f
    md = (out / "study.md").read_text()
    assert printed.startswith(md[:200])
    assert f"every level also run with the rail guard ({LABEL} where a level sets no drive " \
           "force limit" in md
    assert "| none (base: 12.5 N) | ≤ 12.5 | adaptive |" in md
    assert "| 30 N | ≤ 30 | adaptive |" in md


def test_study_api_refuses_a_guard_without_a_limit(tmp_path):
    from antiswing.study import run_study

    with pytest.raises(InputError) as exc:
        run_study("exp1", tmp_path / "s", n=2, t_final=0.1, guard=True, factors=["friction"])
    assert str(exc.value) == missing_bound_message("exp1")
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------ reproduce

def test_reproduce_guard_force_limit_is_the_drive_limit_bit_for_bit():
    from antiswing.reproduce import Case, case_scenario, run_case
    from antiswing.scenario import load_scenario

    case = Case("exp1", "adaptive", "sampled")
    guarded = run_case(case, 0.5, guard=True, guard_force_limit=F)
    by_set = load_scenario("exp1", {**case.overrides(0.5), "drive.force_limit": F,
                                    "guard.enabled": True}).simulate("adaptive")
    assert guarded.metrics == by_set.metrics
    assert guarded.metrics["max_abs_force"] == F
    # continuous runs have no digital loop: they stay unguarded
    assert guard_info(case_scenario(Case("exp1", "adaptive", "continuous"), 0.5, True, F)) \
        is None


def test_reproduce_states_the_bound_in_table_index_and_summary(tmp_path, capsys, monkeypatch):
    from antiswing import reproduce

    # the figures' captions are test_figure_caption_states_the_bound's; drawing the 20
    # PNGs here would only cost time, so the figure functions name their files undrawn
    def figures(case, result, out):
        extra = ["_omega_hat", "_lyapunov"] if case.controller == "adaptive" else []
        return [f"{case.stem}{e}.png" for e in ["", *extra]]

    monkeypatch.setattr(reproduce, "_figures", figures)
    monkeypatch.setattr(reproduce, "_overlay", lambda results, variant, mode, out:
                        f"exp1{'' if variant == 'default' else '-' + variant}_overlay_{mode}.png")
    out = tmp_path / "rep"
    code, printed, _ = run(["reproduce", "--out", str(out), "--mode", "sampled", "--t-final",
                            "0.2", "--guard", "--guard-force-limit", str(F)], capsys)
    assert code == 0
    assert f"sampled mode, {LABEL} (paper → ours)" in printed
    md = (out / "table1.md").read_text()
    assert md.splitlines()[0].endswith(f"(sampled runs: {LABEL})")
    assert f"Sampled runs with the rail guard: {LABEL}" in md
    assert "| sampled, guard ≤ 12.5 N |" in md
    index = (out / "index.md").read_text()
    assert f"Sampled runs with the rail guard: {LABEL}" in index
    assert "sampled mode, guard on, \\|F\\| <= 12.5 N" in index  # escaped inside the table
    summary = json.loads((out / "summary.json").read_text())
    assert summary["settings"]["guard"] == {"enabled": True, "modes": ["sampled"],
                                            "force_limit": F, "force_limit_max": F,
                                            "label": LABEL}
    with open(out / "table1.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert {r["guard_force_limit_N"] for r in rows} == {"12.5"}
    assert max(float(r["max_abs_force_N"]) for r in rows) == F
    assert all(LABEL in e["what"] for e in summary["index"]
               if e["file"].endswith(("_sampled.png", ".npz")))


# ------------------------------------------------------------------ animate

def test_animate_caption_states_the_bound(tmp_path, capsys, monkeypatch):
    from antiswing import animation

    titles = []
    real = animation._render

    def spy(results, path, fps, title):
        titles.append(title)
        assert all(r.scenario.drive.force_limit == F for r in results)
        return real(results, path, fps, title)

    monkeypatch.setattr(animation, "_render", spy)
    code, _, _ = run(["animate", "exp1", "--controllers", "smc", "--t-final", "0.2", "--fps",
                      "5", "--guard", "--guard-force-limit", str(F), "--out",
                      str(tmp_path / "a.gif")], capsys)
    assert code == 0
    assert titles and titles[0].endswith(f", {LABEL}")
    assert (tmp_path / "a.gif").stat().st_size > 0


def test_figure_caption_states_the_bound():
    from antiswing.plotting import scenario_caption
    from antiswing.scenario import load_scenario

    r = load_scenario("exp1", {"simulation.t_final": 0.05, "guard.enabled": True,
                               "drive.force_limit": F}).simulate("smc")
    assert scenario_caption(r).endswith(f"; {LABEL}")
    r0 = load_scenario("exp1", {"simulation.t_final": 0.05}).simulate("smc")
    assert "guard" not in scenario_caption(r0)
