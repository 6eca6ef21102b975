"""The baselines of docs/BASELINES.md as scenario kinds: `simulate --controller shaper|mpc|
planner` runs the same controller as the Python API, with the scenario's model, rail, start
and `[controller.<kind>]` gains; campaigns refuse them in one line."""

from __future__ import annotations

import json

import numpy as np
import pytest

import antiswing as asw
from antiswing.cli import main
from antiswing.controllers.shaping import ShapedReferenceController
from antiswing.scenario import load_scenario


def _cli_json(capsys, *argv):
    code = main(["simulate", *argv, "--json"])
    return code, json.loads(capsys.readouterr().out)


def test_cli_shaper_is_the_python_controller(capsys):
    code, summary = _cli_json(capsys, "exp1", "--controller", "shaper", "--t-final", "6",
                              "--set", "controller.shaper.shaper='zv'")
    assert code == 0 and summary["controller"] == "shaper"
    sc = load_scenario("exp1", {"simulation.t_final": 6.0})
    res = asw.simulate(ShapedReferenceController(sc.model_params, sc.rail, shaper="zv"),
                       plant=sc.plant, friction=sc.friction, rail=sc.rail, initial=sc.initial,
                       settings=sc.simulation, record=False)
    for key in ("max_x", "final_error", "settling_time", "max_abs_theta_deg"):
        assert summary[key] == res.metrics[key]


def test_shaper_starts_where_the_scenario_starts():
    sc = load_scenario("exp1", {"initial.position": -0.1})
    ctrl = sc.make_controller("shaper")
    r, rd, rdd = ctrl.reference(np.array([0.0, 100.0]))
    assert r[0] == -0.1 and rd[0] == 0.0 and rdd[0] == 0.0
    assert r[1] == sc.rail.target


def test_gains_sections_are_validated():
    with pytest.raises(asw.InputError, match="controller.mpc.horizon"):
        load_scenario("exp1", {"controller.mpc.horizon": 1})
    with pytest.raises(asw.InputError, match="controller.planner.max_swing_deg"):
        load_scenario("exp1", {"controller.planner.max_swing_deg": 0.0})


def test_a_baseline_runs_in_a_campaign_as_its_single_run(tmp_path):
    """The shaper is a compiled law: in a campaign it runs in the batch kernel (not the
    worker processes of Python controllers), and each row equals a single run of the same
    sample (same scenario, same seed) bit for bit."""
    from antiswing.campaign import _python_refs

    assert _python_refs(("shaper", "mpc")) == frozenset({"mpc"})
    camp = asw.run_campaign("exp1", n=2, out=tmp_path / "c", controllers="adaptive,shaper",
                            vary={"plant.payload_mass": (0.5, 3.0)}, t_final=1.0,
                            figures=False)
    df = camp.to_pandas()
    row = df[df.controller == "shaper"].iloc[1]
    single = load_scenario("exp1", {"simulation.t_final": 1.0,
                                    "plant.payload_mass": float(row["plant.payload_mass"]),
                                    "simulation.seed": int(row["seed"])}).simulate(
        "shaper", record=False)
    assert row["final_error"] == single.metrics["final_error"]
    assert row["max_abs_theta_deg"] == single.metrics["max_abs_theta_deg"]
