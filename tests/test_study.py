"""Pins of the digital study's findings (docs/DIGITAL.md), so the documented claims stay
true, and the study command end to end."""

from __future__ import annotations

import json
import math

import pytest

import antiswing as asw
from antiswing.controllers.adaptive import rail_term
from antiswing.study import mechanism_numbers

CHI, XF, KE = 0.302, 0.3, 5e-5
FRICTIONLESS = {"friction.static": 0.0}


def barrier(x):
    """The rail term of (11), written out: -2 k_e (chi^2 - x x_f)(x - x_f)/(chi^2 - x^2)^2."""
    return -2 * KE * (CHI**2 - x * XF) * (x - XF) / (CHI**2 - x**2) ** 2


@pytest.mark.parametrize("delta,lo,hi", [(1e-3, 2e-4, 3e-4), (1e-4, 0.03, 0.036),
                                         (1e-5, 3.2, 3.4), (1e-6, 320, 340)])
def test_the_barrier_is_negligible_until_micrometres_from_chi(delta, lo, hi):
    x = CHI - delta
    f = rail_term(x, x - XF, CHI, KE)
    assert math.isclose(f, barrier(x), rel_tol=1e-12)
    assert lo < -f < hi  # restoring, and of this size [N]


def test_beyond_chi_the_barrier_pushes_back_then_outwards():
    turn = CHI**2 / XF  # chi^2 - x x_f changes sign here (2.01 mm beyond chi)
    for x in (CHI + 1e-6, CHI + 1e-3, 0.5 * (CHI + turn)):
        assert rail_term(x, x - XF, CHI, KE) < 0  # towards the rail interior
    for x in (turn + 1e-4, CHI + 0.01, CHI + 0.1):
        assert rail_term(x, x - XF, CHI, KE) > 0  # outwards: away from the rail
    # on the -chi side it is restoring on both sides of the limit
    for x in (-CHI + 1e-4, -CHI - 1e-4, -CHI - 0.1):
        assert rail_term(x, x - XF, CHI, KE) > 0


@pytest.mark.parametrize("period", [0.01, 0.001, 0.0001])
def test_frictionless_adaptive_law_leaves_the_rail_at_every_rate(period):
    s = asw.load_scenario("exp1", {**FRICTIONLESS, "simulation.control_period": period})
    m = s.simulate("adaptive", record=False).metrics
    assert m["violated"]
    # it overshoots as if the barrier were absent: ~3.7 cm past chi, met at ~0.15 m/s
    assert m["max_x"] > 0.33
    assert 0.1 < m["crossing_speed"] < 0.2


def test_continuous_mode_keeps_the_barrier_at_the_price_of_a_force_spike():
    s = asw.load_scenario("exp1", {**FRICTIONLESS, "simulation.mode": "continuous"})
    m = s.simulate("adaptive", record=False).metrics
    assert not m["violated"]
    assert CHI - m["max_x"] < 1e-6  # it gets within a micrometre of chi ...
    assert m["max_abs_force"] > 1e6  # ... stopped by a force of over a meganewton


def test_without_the_barrier_the_overshoot_is_the_same():
    """k_e = 0 overshoots to the same place: in the digital loop the barrier does nothing."""
    with_b = asw.load_scenario("exp1", FRICTIONLESS).simulate("adaptive", record=False)
    without = asw.load_scenario("exp1", {**FRICTIONLESS, "controller.adaptive.k_e": 0.0}
                                ).simulate("adaptive", record=False)
    assert abs(with_b.metrics["max_x"] - without.metrics["max_x"]) < 1e-3


def test_an_encoder_count_on_chi_makes_the_law_non_finite():
    # 0.302 m is exactly 3020 counts of 0.1 mm: a reading of x = chi divides by zero in (11)
    s = asw.load_scenario("exp1", {**FRICTIONLESS, "sensors.encoder_resolution": 1e-4})
    r = s.simulate("adaptive", record=False)
    assert r.status == "diverged" and "non-finite control force" in r.message


def test_a_saturated_drive_clips_the_barrier_and_still_leaves_the_rail():
    s = asw.load_scenario("exp1", {**FRICTIONLESS, "drive.force_limit": 20.0})
    m = s.simulate("adaptive", record=False).metrics
    assert m["max_abs_force"] <= 20.0
    assert m["violated"]


def test_friction_prevents_the_overshoot_but_stalls_the_trolley():
    m = asw.load_scenario("exp1", {"friction.static": 1.0}).simulate("adaptive").metrics
    assert not m["violated"]
    assert m["settling_time"] is None and abs(m["final_error"]) > 1e-3


def test_mechanism_numbers_are_consistent():
    s = asw.load_scenario("exp1", FRICTIONLESS)
    mech = mechanism_numbers(s)
    assert math.isclose(mech["outward_beyond_m"], CHI**2 / XF)
    ten_um = next(r for r in mech["rail_term_inside"] if r["delta_m"] == 1e-5)
    assert math.isclose(ten_um["rail_term_N"], barrier(CHI - 1e-5), rel_tol=1e-12)
    # the rail term of (45) is 2 mN at +chi and pushes outwards at -chi
    assert math.isclose(mech["active_rail_term_at_plus_chi_N"], -(CHI - XF), rel_tol=1e-12)
    assert mech["active_rail_term_at_minus_chi_N"] < 0
    # one period at the crossing speed carries the trolley far past the barrier's reach
    assert mech["frictionless_adaptive"]["distance_per_period_m"] > 1e-4


def test_study_command_end_to_end(tmp_path, capsys):
    from antiswing.cli import main

    code = main(["study", "digital", "exp1", "--n", "3", "--t-final", "1", "--factors",
                 "rate,friction", "--out", str(tmp_path)])
    assert code == 0
    # one overall bar over the 7 + 5 campaigns, not one unlabeled bar per campaign
    err = capsys.readouterr().err
    assert err.count("study digital") == 1 and "12/12" in err, err
    assert "samples" not in err, err
    data = json.loads((tmp_path / "study.json").read_text())
    assert set(data["factors"]) == {"rate", "friction"}
    assert len(data["factors"]["rate"]["levels"]) == 7
    lev = data["factors"]["friction"]["levels"][0]["controllers"]["smc"]
    assert lev["runs"] == 3 and 0.0 <= lev["violation_rate"] <= 1.0
    assert (tmp_path / "figures" / "rate.png").read_bytes()[:4] == b"\x89PNG"
    assert "## control rate" in (tmp_path / "study.md").read_text()
    assert main(["study", "digital", "exp1", "--n", "3", "--factors", "nope",
                 "--out", str(tmp_path)]) == 2


def test_study_with_the_guard_pairs_both_arms(tmp_path):
    from antiswing.study import run_study

    res = run_study("exp1", tmp_path, n=2, t_final=1.0, guard=True, factors=["friction"],
                    progress=False, guard_force_limit=50.0)
    level = res["factors"]["friction"]["levels"][0]
    assert set(level["guarded"]) == {"adaptive", "active", "smc"}
    price = level["price"]["smc"]["max_abs_theta_deg"]
    assert price["pairs"] == 2 and price["mean"] is not None
    # both arms ran on the same drive: the guarded arm has a force limit, so does the other
    assert level["overrides"] == {"friction.static": 0.0}
    assert level["drive_force_limit"] == 50.0 and level["guard"]["force_limit"] == 50.0
    unguarded = json.loads((tmp_path / "campaigns" / "friction" / "0_N" / "unguarded"
                            / "summary.json").read_text())
    assert unguarded["campaign"]["fixed"]["drive.force_limit"] == 50.0
    assert unguarded["campaign"]["guard"] is None
    assert (tmp_path / "campaigns" / "friction" / "0_N" / "guarded" / "summary.json").exists()


def test_campaign_guard_flag_reaches_every_row(tmp_path, capsys):
    import pyarrow.parquet as pq

    from antiswing.cli import main

    code = main(["campaign", "exp1", "--n", "3", "--t-final", "0.5", "--controllers", "smc",
                 "--vary", "plant.payload_mass=0.5:3", "--guard", "--set",
                 "drive.force_limit=30", "--out", str(tmp_path)])
    assert code == 0
    table = pq.read_table(tmp_path / "results.parquet")
    assert table.column("guard_assumptions_ok").to_pylist() == [True, True, True]


def _fake_results(levels_of):
    """A study result with made-up numbers per level: only the figure reads it."""
    from antiswing.study import CONTROLLERS, FACTORS

    ctl = {"violation_rate": 0.1, "violation_ci95": [0.05, 0.2], "settled_fraction": 0.5,
           "max_abs_theta_deg_median": 3.0}
    factors = {f: {"label": FACTORS[f][0], "unit": FACTORS[f][1],
                   "levels": [{"level": lab, "value": v,
                               "controllers": {c: dict(ctl) for c in CONTROLLERS}}
                              for lab, v, _ in FACTORS[f][2]]} for f in levels_of}
    return {"scenario": "exp1", "guard": False, "samples_per_level": 2, "factors": factors}


def test_study_levels_sit_on_a_numeric_axis():
    import matplotlib.pyplot as plt

    from antiswing.study import FACTORS, level_axis, study_figure

    res = _fake_results(["rate", "force_limit", "encoder", "delay"])
    scales = {"rate": "log", "force_limit": "linear", "encoder": "symlog", "delay": "linear"}
    for factor, scale in scales.items():
        fig = study_figure(res, factor)
        values = [v for _, v, _ in FACTORS[factor][2]]
        xs, sc, _ = level_axis(res["factors"][factor]["levels"])
        assert sc == scale
        for ax in fig.axes:
            assert ax.get_xscale() == scale
            ticks = ax.get_xticks()
            # every numeric level at its own value, in order; "none" beyond the largest
            for x, v in zip(ticks, values, strict=True):
                if v is not None:
                    assert x == pytest.approx(v, rel=1e-12, abs=1e-300)
                else:
                    assert x > max(u for u in values if u is not None)
            labels = [t.get_text() for t in ax.get_xticklabels()]
            assert labels == [lab.replace("um", "µm") for lab, _, _ in FACTORS[factor][2]]
        plt.close(fig)
    # the positions are the rates themselves [Hz], not their indices 0..6
    xs, _, _ = level_axis(res["factors"]["rate"]["levels"])
    assert xs.tolist() == [v for _, v, _ in FACTORS["rate"][2]]
