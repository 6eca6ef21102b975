"""Linear MPC with a hard rail bound (issue 13, controller 3): the rail holds in the
nominal loop where the same weights without the bound overshoot; the fallback holds the
last feasible plan's next inputs and is flagged; runs are deterministic."""

from __future__ import annotations

import math

import numpy as np
import pytest

import antiswing as asw
from antiswing.errors import InputError

pytest.importorskip("osqp")
from antiswing.controllers.mpc import LinearMPCController, discretize  # noqa: E402

FRICTIONLESS = asw.FrictionParams(static=0.0, quadratic=0.0)
OVERSHOOT = dict(q=(100.0, 20.0, 150.0, 0.0))  # 10x the paper's position weight


def test_discretize_matches_exact_zoh():
    """Double integrator: the exact ZOH is [[1, T], [0, 1]], [T^2/2, T]."""
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    Ad, Bd = discretize(A, B, 0.1)
    np.testing.assert_allclose(Ad, [[1, 0.1], [0, 1]], atol=1e-15)
    np.testing.assert_allclose(Bd, [[0.005], [0.1]], atol=1e-15)


def test_rail_holds_where_unconstrained_overshoots():
    settings = asw.SimulationSettings(t_final=6.0)
    wide = asw.RailParams(distance=0.6, limit=10.0)
    free = asw.simulate(LinearMPCController(rail=wide, **OVERSHOOT), friction=FRICTIONLESS,
                        rail=wide, settings=settings)
    assert free.metrics["max_x"] > 0.302 + 5e-3  # these weights overshoot the paper's chi
    ctrl = LinearMPCController(**OVERSHOOT)
    res = asw.simulate(ctrl, friction=FRICTIONLESS, settings=settings)
    assert res.ok and ctrl.fallbacks == 0
    assert not res.metrics["violated"]
    # the bound is predicted at the MPC samples on the linear model; between samples and
    # through the nonlinearity the trolley may pass chi - margin, never chi (margin 0.5 mm)
    assert res.metrics["max_x"] < 0.302
    assert abs(res.metrics["final_error"]) < 1e-3
    assert ctrl.solve_time_stats()["n"] == 121  # one solve per 50 ms over [0, 6 s]


def test_fallback_holds_the_last_plan_and_is_flagged():
    ctrl = LinearMPCController()
    ctrl._solve(np.array([-0.6, 0.0, 0.0, 0.0]))
    plan = ctrl.plan.copy()
    assert not ctrl.fallback and ctrl.held == plan[0]
    # moving at 2 m/s 5 cm before chi: no force within 30 N stops it inside the rail
    swung = np.array([0.25 - 0.3, 2.0, 0.0, 0.0])
    ctrl._solve(swung)
    assert ctrl.fallback and ctrl.fallbacks == 1 and ctrl.held == plan[1]
    ctrl._solve(swung)
    assert ctrl.held == plan[2] and ctrl.fallbacks == 2
    assert ctrl.telemetry(0.0, np.zeros(4), np.zeros(0), None)[0] == 1.0
    ctrl._solve(np.array([-0.5, 0.0, 0.0, 0.0]))
    assert not ctrl.fallback and ctrl.fallbacks == 2
    assert ctrl.telemetry(0.0, np.zeros(4), np.zeros(0), None)[0] == 0.0
    # a swing beyond the (soft) swing bound is no failure: the QP stays feasible
    ctrl._solve(np.array([-0.5, 0.0, math.radians(20.0), 0.0]))
    assert not ctrl.fallback


def test_time_limit_falls_back_to_zero_without_a_plan():
    ctrl = LinearMPCController(time_limit=1e-9)
    res = asw.simulate(ctrl, friction=FRICTIONLESS, settings=asw.SimulationSettings(t_final=1.0))
    assert ctrl.fallbacks == ctrl.solve_time_stats()["n"]
    assert res.metrics["max_abs_force"] == 0.0


def test_deterministic_and_reset_between_runs():
    ctrl = LinearMPCController(**OVERSHOOT)
    a = asw.simulate(ctrl, friction=FRICTIONLESS, settings=asw.SimulationSettings(t_final=2.0))
    b = asw.simulate(ctrl, friction=FRICTIONLESS, settings=asw.SimulationSettings(t_final=2.0))
    np.testing.assert_array_equal(a.state, b.state)
    assert ctrl.solve_time_stats()["n"] == 41  # statistics restarted with the run


def test_mpc_bad_inputs():
    with pytest.raises(InputError, match="controller.mpc"):
        LinearMPCController(horizon=1)
    with pytest.raises(InputError, match="controller.mpc"):
        LinearMPCController(q=(1.0, 2.0))
    with pytest.raises(InputError) as ei:
        asw.simulate(LinearMPCController(), settings=asw.SimulationSettings(mode="continuous"))
    assert str(ei.value) == ("controller 'mpc@20Hz' is a sampled-only law (not smooth enough "
                             "for an ODE solver) and cannot run in continuous mode; use mode "
                             "= 'sampled'")
