"""``antiswing tune`` (issue 16, part 2): robust tuning over a paired campaign.

Small designs and short horizons: the tests check the mechanics (common random numbers,
the objective as the campaign computes it, determinism, the written scenario, one-line
errors), not the quality of an optimum.
"""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

import antiswing as asw
from antiswing.cli import main
from antiswing.controllers.adaptive import AdaptiveGains
from antiswing.controllers.pd import PDGains
from antiswing.controllers.smc import SMCGains
from antiswing.errors import InputError
from antiswing.tune import run_tune, tunable_gains

pytest.importorskip("cma")

SMALL = dict(n=4, budget=6, validation_n=4, t_final=3.0, vary=["plant.payload_mass=0.5:3"],
             overrides={"friction.static": 0.0})


def test_tunable_gains_are_the_float_gains_with_their_bounds():
    assert [(g.name, g.default, g.lower) for g in tunable_gains(PDGains)] == [
        ("k_p", 10.0, 0.0), ("k_d", 20.0, 0.0)]
    # gamma and omega_hat0 are tuples, not searched by default
    assert [g.name for g in tunable_gains(AdaptiveGains)] == ["k_p", "k_d", "k_theta", "kappa",
                                                              "k_e"]
    # switching is a choice, not a number
    assert [g.name for g in tunable_gains(SMCGains)] == ["lambda_11", "lambda_21", "alpha_21",
                                                         "k_s", "beta"]
    with pytest.raises(InputError, match=r"--gains: 'k_x' is not a tunable gain of PDGains "
                                         r"\(tunable: k_p, k_d\)"):
        tunable_gains(PDGains, ["k_x"])


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    out = tmp_path_factory.mktemp("tune") / "t"
    report = run_tune("exp1", "pd", out, seed=3, progress=False, **SMALL)
    return out, report


def test_the_best_is_the_best_evaluated_and_never_worse_than_the_start(tuned):
    _, r = tuned
    pen = [h["penalised"] for h in r["history"]]
    assert len(pen) == r["evaluations"] <= 6
    assert r["best"]["penalised"] == min(pen)
    assert r["best"]["penalised"] <= r["start"]["penalised"]
    assert r["start"]["gains"] == {"k_p": 10.0, "k_d": 20.0}


def test_the_objective_is_the_campaigns_p90_settling_time(tuned, tmp_path):
    """Independent check: the validation numbers of the report equal the p90 of an
    ordinary campaign (same design: n, seed + 1, vary) of the tuned gains."""
    _, r = tuned
    over = {**SMALL["overrides"], **{f"controller.pd.{k}": v
                                     for k, v in r["best"]["gains"].items()}}
    camp = asw.run_campaign("exp1", n=4, out=tmp_path / "v", controllers="pd",
                            vary={"plant.payload_mass": (0.5, 3.0)}, seed=4, overrides=over,
                            t_final=3.0, figures=False)
    df = camp.to_pandas()
    settle = np.where(df["settling_time"].isna(),
                      3.0 * (1.0 + df["final_error"].abs() / 0.6), df["settling_time"])
    assert r["validation"]["tuned"]["objective"] == pytest.approx(np.quantile(settle, 0.9),
                                                                  rel=1e-12)
    assert r["validation"]["tuned"]["violations"] == int(df["violated"].sum())


def test_same_seed_same_tuning(tuned, tmp_path):
    """Deterministic from --seed, and the caller's global numpy state is left alone (cma
    seeds the legacy global generator; its normal draws come from a seeded Generator)."""
    _, r = tuned
    legacy = np.random.RandomState(0).get_state()  # a state to compare against
    np.random.set_state(legacy)  # noqa: NPY002
    again = run_tune("exp1", "pd", tmp_path / "again", seed=3, progress=False, **SMALL)
    after = np.random.get_state()  # noqa: NPY002
    assert after[0] == legacy[0] and np.array_equal(after[1], legacy[1]) \
        and after[2:] == legacy[2:]
    assert [h["gains"] for h in again["history"]] == [h["gains"] for h in r["history"]]
    assert again["best"] == r["best"]


def test_tuned_toml_holds_the_tuned_gains(tuned):
    out, r = tuned
    scen = asw.load_scenario(out / "tuned.toml")
    assert scen.controller.kind == "pd"
    for k, v in r["best"]["gains"].items():
        assert getattr(scen.controller.pd, k) == v
    doc = json.loads((out / "tune.json").read_text())
    assert doc["best"]["gains"] == r["best"]["gains"]
    assert (out / "convergence.png").stat().st_size > 1000


def test_a_user_law_is_tuned_like_a_builtin(tmp_path):
    """The compiled copy of pd tunes along the same path: the same candidates and the same
    objective values (its runs are the built-in's bit for bit)."""
    from pathlib import Path

    ex = Path(__file__).resolve().parents[1] / "examples" / "compiled_pd.py"
    a = run_tune("exp1", "pd", tmp_path / "a", seed=5, progress=False, **SMALL)
    b = run_tune("exp1", f"{ex}:MyPD", tmp_path / "b", seed=5, progress=False, **SMALL)
    assert [h["penalised"] for h in a["history"]] == [h["penalised"] for h in b["history"]]


@pytest.mark.parametrize("args, message", [
    (["--gains", "k_x"], "--gains: 'k_x' is not a tunable gain of PDGains"),
    (["--budget", "2"], "--budget = 2: must be an integer >= 4"),
    (["--range", "1"], "--range = 1.0: must be a number > 1"),
    (["--vary", "plant.payload_mass=3:0.5"], "--vary"),
])
def test_bad_tune_input_is_one_line_exit_2(tmp_path, capsys, args, message):
    code = main(["tune", "exp1", "--controller", "pd", "--n", "2", "--out",
                 str(tmp_path / "t"), *args])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "Traceback" not in err
    assert message in err
    assert os.listdir(tmp_path) == []


def test_a_candidate_the_gains_model_refuses_is_penalised_not_run():
    """alpha_21 must be below the model's rope length (0.8 m): a candidate beyond it is
    refused by the SMC's validation and scores 20 t_final, above any runnable one."""
    from antiswing.campaign import build_spec, make_design
    from antiswing.tune import CampaignObjective

    spec = build_spec("exp1", n=2, controllers="smc", t_final=1.0)
    obj = CampaignObjective(spec.base, "smc", "smc", spec, make_design(spec))
    bad = obj({"alpha_21": 0.9})
    assert not bad.valid and bad.penalised == 20.0 * 1.0 and "alpha_21" in bad.note
    good = obj({"alpha_21": 0.2})
    assert good.valid and good.penalised < bad.penalised


def test_a_force_bound_penalises_a_candidate_that_asks_more():
    """--max-force: the same candidate scores its objective under a bound it keeps, and a
    penalty above every feasible score under one it breaks (peak force 6 N: the pd's
    k_p 10 N/m times the initial 0.6 m error)."""
    from antiswing.campaign import build_spec, make_design
    from antiswing.tune import CampaignObjective

    spec = build_spec("exp1", n=2, controllers="pd", t_final=1.0)
    design = make_design(spec)
    loose = CampaignObjective(spec.base, "pd", "pd", spec, design, max_force=10.0)({})
    tight = CampaignObjective(spec.base, "pd", "pd", spec, design, max_force=3.0)({})
    assert loose.max_force == pytest.approx(6.0, rel=1e-12)
    assert loose.penalised == loose.objective
    assert tight.penalised == pytest.approx(tight.objective + 10.0 * (1.0 + 1.0), rel=1e-12)


def test_min_samples_for_rate_is_the_wilson_boundary():
    """0 violations in n runs shows a rate P when the Wilson 95 % upper bound
    z^2 / (n + z^2) <= P: n is the first such, n - 1 is not."""
    from antiswing.stats import wilson_interval
    from antiswing.tune import min_samples_for_rate

    for rate, expected in ((0.5, 4), (0.1, 35), (0.05, 73), (0.01, 381)):
        n = min_samples_for_rate(rate)
        assert n == expected  # ceil(3.8415 (1 - P) / P)
        assert wilson_interval(0, n)[1] <= rate < wilson_interval(0, n - 1)[1]


def test_a_violation_bound_is_judged_by_its_wilson_upper_bound():
    """With k of n runs off the rail (0 < k < n), a bound P above the Wilson upper bound of
    k/n is met (no penalty), one below it is penalised by its relative excess, and the
    default (no violation at all) by the violating fraction."""
    from antiswing.campaign import build_spec, make_design
    from antiswing.stats import wilson_interval
    from antiswing.tune import CampaignObjective

    spec = build_spec("exp1", n=8, controllers="pd", t_final=3.0,
                      vary=["plant.payload_mass=0.5:3"], overrides={"friction.static": 0.0})
    design = make_design(spec)
    gains = {"k_p": 10.0, "k_d": 12.5}  # on the edge: the heavy payloads overshoot the rail
    zero = CampaignObjective(spec.base, "pd", "pd", spec, design)(gains)
    k, n = zero.violations, zero.n
    assert 0 < k < n, "the case needs some but not all runs off the rail"
    upper = wilson_interval(k, n)[1]
    assert zero.violation_upper == upper
    assert zero.penalised == pytest.approx(zero.objective + 30.0 * (1.0 + k / n), rel=1e-12)
    above = CampaignObjective(spec.base, "pd", "pd", spec, design,
                              max_violation_rate=min(0.99, upper + 0.01))(gains)
    assert above.penalised == above.objective == zero.objective
    p = upper - 0.05
    below = CampaignObjective(spec.base, "pd", "pd", spec, design,
                              max_violation_rate=p)(gains)
    assert below.penalised == pytest.approx(
        below.objective + 30.0 * (1.0 + (upper - p) / p), rel=1e-12)


def test_a_run_that_diverges_off_the_rail_counts_once():
    """A violation count never exceeds the number of runs (a run that leaves the rail and
    then diverges is one violating run)."""
    from antiswing.campaign import build_spec, make_design
    from antiswing.tune import CampaignObjective

    spec = build_spec("exp1", n=8, controllers="pd", t_final=3.0,
                      vary=["plant.payload_mass=0.5:3"], overrides={"friction.static": 0.0})
    ev = CampaignObjective(spec.base, "pd", "pd", spec, make_design(spec))(
        {"k_p": 1000.0, "k_d": 2.0})
    assert ev.violations == ev.n == 8


@pytest.mark.parametrize("args, message", [
    (["--max-violation-rate", "0.01", "--n", "64"],
     "--max-violation-rate = 0.01: --n = 64 samples cannot show it (0 violations in 64 runs "
     "has a Wilson 95 % upper bound of 5.66 %); use --n >= 381"),
    (["--max-violation-rate", "0.1", "--n", "40", "--validation-n", "20"],
     "--max-violation-rate = 0.1: --validation-n = 20 samples cannot show it"),
    (["--max-violation-rate", "1.5"],
     "--max-violation-rate = 1.5: must be a number in (0, 1)"),
    (["--max-violation-rate", "0"], "--max-violation-rate = '0': must be finite and > 0"),
])
def test_bad_violation_bound_is_one_line_exit_2(tmp_path, capsys, args, message):
    code = main(["tune", "exp1", "--controller", "pd", "--out", str(tmp_path / "t"), *args])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "Traceback" not in err
    assert message in err
    assert os.listdir(tmp_path) == []


def test_a_tuning_under_a_violation_bound_reports_it(tmp_path):
    """The report states the bound, and whether the validation campaign shows it."""
    from antiswing.stats import wilson_interval

    r = run_tune("exp1", "pd", tmp_path / "v", seed=3, progress=False,
                 max_violation_rate=0.5, **SMALL)
    assert r["constraints"]["max_violation_rate"] == 0.5
    assert r["constraints"]["rail_violations"] is None
    for e in (r["validation"]["default"], r["validation"]["tuned"]):
        up = wilson_interval(e["violations"], e["n"])[1]
        assert e["violation_bound_shown"] == (up <= 0.5)
    md = (tmp_path / "v" / "tune.md").read_text()
    assert "violation rate <= 50 % (its Wilson 95 % upper bound)" in md
