"""Nonlinear MPC with a hard rail bound (issue 13, controller 3): its CasADi model is the
kernel's; the rail holds in the nominal loop where the same weights without the bound (or
the unconstrained LQR) leave it; the fallback holds the last feasible plan's next input
exactly and is flagged and counted; runs are deterministic; bad gains and a missing CasADi
are one-line errors."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

import antiswing as asw
from antiswing.cli import main
from antiswing.errors import InputError
from antiswing.scenario import load_scenario

pytest.importorskip("casadi")
from antiswing.controllers.cbf import pack_nominal  # noqa: E402
from antiswing.controllers.nmpc import (  # noqa: E402
    NonlinearMPCController,
    symbolic_accelerations,
)
from antiswing.dynamics import accelerations  # noqa: E402

FRICTIONLESS = {"friction.static": 0.0, "friction.quadratic": 0.0}
OVERSHOOT = (100.0, 20.0, 150.0, 0.0)  # 10x the paper's position weight (as test_mpc.py)


@pytest.mark.parametrize("seed", [0, 1])
def test_symbolic_model_is_the_kernel(seed):
    """The CasADi expression evaluates the kernel's arithmetic: at 500 random states and
    forces of a random nominal model it equals dynamics.accelerations to rounding
    (1e-12 relative, with an absolute floor of 1e-12 times the acceleration scale)."""
    rng = np.random.default_rng(seed)
    model = asw.ModelParams(trolley_mass=rng.uniform(1, 20), payload_mass=rng.uniform(0.1, 5),
                            rope_length=rng.uniform(0.2, 3), gravity=9.8,
                            pivot_damping=rng.uniform(0, 0.5))
    acc = symbolic_accelerations(model)
    p = pack_nominal(model)
    for _ in range(500):
        y = rng.uniform([-1, -3, -1.4, -5], [1, 3, 1.4, 5])
        F = rng.uniform(-100, 100)
        got = np.array(acc(y, F), dtype=float).ravel()
        want = np.array(accelerations(*y, F, p))
        scale = 1.0 + np.abs(want)
        assert np.all(np.abs(got - want) <= 1e-12 * scale), (y, F, got, want)


def _nominal(extra=None, t_final=6.0):
    return load_scenario("exp1", {**FRICTIONLESS, "simulation.t_final": t_final,
                                  **(extra or {})})


def test_rail_holds_in_the_nominal_exp1_loop_where_unconstrained_overshoots():
    wide = _nominal({"rail.limit": 10.0, "rail.hard_stop": 11.0,
                     "controller.nmpc.q": list(OVERSHOOT)})
    free = wide.simulate("nmpc", record=False)
    assert free.metrics["max_x"] > 0.302 + 5e-3  # these weights overshoot exp1's chi
    sc = _nominal({"controller.nmpc.q": list(OVERSHOOT)})
    ctrl = sc.make_controller("nmpc")
    assert ctrl.name == "nmpc@20Hz" and ctrl.rail == sc.rail
    res = sc.simulate(controller=ctrl)
    assert res.ok and ctrl.fallbacks == 0
    assert not res.metrics["violated"]
    # the bound is imposed at the shooting nodes (every 50 ms) on the RK4 model; between
    # them the trolley may pass chi - margin, never chi (margin 0.5 mm)
    assert res.metrics["max_x"] < sc.rail.limit
    assert abs(res.metrics["final_error"]) < 1e-3
    assert ctrl.solve_time_stats()["n"] == 121  # one solve per 50 ms over [0, 6 s]
    assert np.all(np.abs(res.force) <= 30.0)  # the force limit (held inputs)
    assert np.all(res.telemetry["mpc_fallback"] == 0.0)


def test_start_near_the_rail_moving_towards_it():
    """0.1 m at 0.8 m/s towards +chi = 0.302 m: the unconstrained LQR with the same
    weights (the active law (45) without its rail term) leaves the rail; the NMPC brakes
    within the force limit and stays inside."""
    sc = _nominal({"initial.position": 0.1, "initial.velocity": 0.8,
                   "controller.active.constraint": False}, t_final=4.0)
    lqr = sc.simulate("active", record=False)
    assert lqr.metrics["violated"] and lqr.metrics["max_x"] > sc.rail.limit + 0.02
    ctrl = sc.make_controller("nmpc")
    res = sc.simulate(controller=ctrl, record=False)
    assert res.ok and ctrl.fallbacks == 0
    assert not res.metrics["violated"] and res.metrics["max_x"] < sc.rail.limit
    assert res.metrics["max_abs_force"] <= 30.0
    # the rail is imposed at the nodes and the intervals' middles (25 ms apart): between
    # them x exceeds chi - margin by at most |xddot|max (25 ms)^2 / 8 = 0.36 mm at the
    # 4.6 m/s^2 that 30 N and a 10 deg swing give on this crane
    lim = sc.rail.limit - ctrl.gains.rail_margin
    assert res.metrics["max_x"] <= lim + 4.6 * 0.025 ** 2 / 8


def test_fallback_holds_the_previous_plans_next_input_exactly():
    ctrl = NonlinearMPCController()
    ctrl._solve(np.array([-0.3, 0.0, 0.0, 0.0]))
    assert not ctrl.fallback and ctrl.statuses[-1] == "Solve_Succeeded"
    plan = ctrl.plan.copy()
    assert ctrl.held == plan[0] and np.all(np.abs(plan) <= 30.0 + 1e-6)
    # 2 m/s 5 cm before chi: no force within 30 N stops the trolley inside the rail
    hopeless = np.array([0.25, 2.0, 0.0, 0.0])
    ctrl._solve(hopeless)
    assert ctrl.fallback and ctrl.fallbacks == 1 and ctrl.held == plan[1]
    assert ctrl.statuses[-1] not in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    ctrl._solve(hopeless)
    assert ctrl.held == plan[2] and ctrl.fallbacks == 2
    np.testing.assert_array_equal(ctrl.plan, plan)  # the plan is the last feasible one
    assert ctrl.telemetry(0.0, np.zeros(4), np.zeros(0), None)[0] == 1.0
    ctrl._solve(np.array([-0.2, 0.0, 0.0, 0.0]))
    assert not ctrl.fallback and ctrl.fallbacks == 2
    assert ctrl.telemetry(0.0, np.zeros(4), np.zeros(0), None)[0] == 0.0
    # a swing beyond the (soft) swing bound is no failure
    ctrl._solve(np.array([-0.2, 0.0, math.radians(20.0), 0.0]))
    assert not ctrl.fallback


def test_iteration_cap_falls_back_in_the_loop_and_is_counted():
    """max_iter = 1: IPOPT never converges, so every solve falls back; with no plan ever
    found the held input is 0 N, flagged at every sample and counted once per solve."""
    sc = _nominal({"controller.nmpc.max_iter": 1}, t_final=1.0)
    ctrl = sc.make_controller("nmpc")
    res = sc.simulate(controller=ctrl)
    n = ctrl.solve_time_stats()["n"]
    assert n == 21 and ctrl.fallbacks == n
    assert set(ctrl.statuses) == {"Maximum_Iterations_Exceeded"}
    assert res.metrics["max_abs_force"] == 0.0
    assert np.all(res.telemetry["mpc_fallback"] == 1.0)
    # the wall-time limit is a failure in the same way (1 ns: cut at the first check)
    timed = NonlinearMPCController(time_limit=1e-9)
    timed._solve(np.array([-0.3, 0.0, 0.0, 0.0]))
    assert timed.statuses == ["Maximum_WallTime_Exceeded"]
    assert timed.fallback and timed.fallbacks == 1 and timed.held == 0.0


def test_deterministic_and_reset_between_runs():
    sc = _nominal({"controller.nmpc.q": list(OVERSHOOT)}, t_final=2.0)
    ctrl = sc.make_controller("nmpc")
    a = sc.simulate(controller=ctrl)
    b = sc.simulate(controller=ctrl)  # the same controller again: restarted with the run
    c = sc.simulate("nmpc")  # a fresh one
    np.testing.assert_array_equal(a.state, b.state)
    np.testing.assert_array_equal(a.state, c.state)
    np.testing.assert_array_equal(a.force, c.force)
    assert ctrl.solve_time_stats()["n"] == 41


def test_bad_gain_is_a_one_line_input_error(capsys):
    with pytest.raises(InputError, match="controller.nmpc.horizon") as ei:
        NonlinearMPCController(horizon=1)
    assert "\n" not in str(ei.value)
    with pytest.raises(InputError, match="controller.nmpc.max_iter"):
        load_scenario("exp1", {"controller.nmpc.max_iter": 0})
    with pytest.raises(InputError, match="rail_margin"):
        NonlinearMPCController(rail_margin=0.01)  # the target 0.3 m is beyond chi - margin
    code = main(["simulate", "exp1", "--controller", "nmpc", "--set",
                 "controller.nmpc.horizon=1"])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "controller.nmpc.horizon" in err
    with pytest.raises(InputError) as ei:
        asw.simulate(NonlinearMPCController(),
                     settings=asw.SimulationSettings(mode="continuous"))
    assert "'nmpc@20Hz' is a sampled-only law" in str(ei.value)


def test_missing_casadi_names_the_extra(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "casadi", None)  # `import casadi` now fails
    with pytest.raises(InputError) as ei:
        NonlinearMPCController()
    msg = str(ei.value)
    assert "\n" not in msg and "antiswing[plan]" in msg and "CasADi" in msg
    code = main(["simulate", "exp1", "--controller", "nmpc", "--t-final", "0.1"])
    err = capsys.readouterr().err
    assert code == 2 and err.strip() == f"antiswing: error: {msg}"


def test_nmpc_in_the_leaderboard_is_a_slow_cell_with_its_rate(tmp_path):
    """`antiswing benchmark` scores the NMPC by default as a slow cell (the first n_slow
    samples), states its rate beside the table, and times its law and the guard."""
    from antiswing.benchmark import DEFAULT_CONTROLLERS, leaderboard_markdown, run_benchmark

    assert "nmpc" in DEFAULT_CONTROLLERS
    res = run_benchmark("exp1", tmp_path / "lb", n=3, n_slow=2, levels="ideal",
                        safety="none,guard", controllers="smc,nmpc", seed=3, t_final=1.0,
                        reference="smc/none",
                        progress=False)
    cells = res["levels"]["ideal"]["cells"]
    assert cells["nmpc/none"]["runs"] == cells["nmpc/guard"]["runs"] == 2
    assert cells["smc/none"]["runs"] == 3
    assert res["rates"] == {"nmpc": "nmpc@20Hz"}
    assert "nmpc = nmpc@20Hz" in leaderboard_markdown(res)
    comp = cells["nmpc/guard"]["compute"]
    assert comp["steps"] == 1001 and not comp["compiled"]
    sc = comp["safety_compute"]
    assert sc["replay_exact"] and math.isfinite(sc["p99_us"]) and sc["median_us"] > 0
    assert cells["nmpc/none"]["compute"]["safety_compute"] is None
