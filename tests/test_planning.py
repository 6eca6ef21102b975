"""Minimum-time planner (issue 13, controller 2): every bound holds at the nodes to IPOPT's
bound relaxation, and between them when resimulated by an independent integrator; the move
time is bounded below by the trolley-only S-curve and falls as the swing bound is relaxed;
the tracked plan arrives on time in the closed loop."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import antiswing as asw
from antiswing.controllers.shaping import scurve
from antiswing.dynamics import accelerations, derivative
from antiswing.errors import InputError
from antiswing.params import FrictionParams, PlantParams, pack_plant

pytest.importorskip("casadi")
from antiswing.planning import (  # noqa: E402
    PlanBounds,
    PlannedTrajectoryController,
    plan_minimum_time,
)

BOUNDS = PlanBounds()
NOMINAL = pack_plant(PlantParams(), FrictionParams(static=0.0, quadratic=0.0))


@pytest.fixture(scope="module")
def plan():
    return plan_minimum_time(bounds=BOUNDS)


def _relaxed(bound):
    # IPOPT relaxes every bound by bound_relax_factor = 1e-8 (relative, at least 1e-8)
    return bound * (1 + 2e-8) + 2e-8


def test_bounds_at_nodes(plan):
    b = plan.bounds
    st = plan.state
    assert plan.status == "Solve_Succeeded"
    assert np.max(np.abs(st[:, 0])) <= _relaxed(0.302 - b.rail_margin)
    assert np.max(np.abs(st[:, 1])) <= _relaxed(b.max_velocity)
    assert np.max(np.abs(st[:, 2])) <= _relaxed(math.radians(b.max_swing_deg))
    assert np.max(np.abs(st[:, 4])) <= _relaxed(b.force_limit)
    acc = np.array([accelerations(*row[:4], row[4], NOMINAL)[0] for row in st])
    assert np.max(np.abs(acc)) <= _relaxed(b.max_acceleration)
    np.testing.assert_allclose(st[0], [-0.3, 0, 0, 0, 0], atol=1e-9)
    np.testing.assert_allclose(st[-1], [0.3, 0, 0, 0, 0], atol=1e-9)
    # the swing bound is active: the plan is limited by it, as the paper's planner is
    assert np.max(np.abs(st[:, 2])) >= math.radians(b.max_swing_deg) * (1 - 1e-6)


def test_resimulated_between_nodes(plan):
    """Integrate the planned force (piecewise linear) with DOP853 on the kernel: the nodes
    agree to the shooting RK4's error and the bounds hold between nodes within the
    interpolation excess of a smooth curve over one node spacing dt: |y''| dt^2 / 8."""
    T = plan.move_time
    dt = T / (len(plan.time) - 1)
    sol = solve_ivp(lambda t, y: derivative(y, float(plan.force(t)), NOMINAL), (0.0, T),
                    [-0.3, 0.0, 0.0, 0.0], method="DOP853", rtol=1e-12, atol=1e-13,
                    dense_output=True, max_step=dt / 4)
    assert sol.success
    # RK4 with h = dt/4 on a 3.5 rad/s pendulum: local (w h)^5/120, global < 1e-7
    np.testing.assert_allclose(sol.sol(plan.time).T, plan.state[:, :4], atol=1e-7)
    tt = np.linspace(0.0, T, 20001)
    y = sol.sol(tt)
    w2 = 9.8 / 0.8 * 8.0 / 7.0  # swing frequency^2 of the crane, bounds |theta''|/|theta|
    th_max = math.radians(plan.bounds.max_swing_deg)
    assert np.max(np.abs(y[2])) <= th_max * (1 + w2 * dt * dt / 8) + 1e-7
    assert np.max(np.abs(y[1])) <= plan.bounds.max_velocity + plan.bounds.max_jerk * dt * dt / 8
    assert np.max(np.abs(y[0])) <= 0.302 - plan.bounds.rail_margin + 1e-7


def test_move_time_bounds_and_monotonicity(plan):
    b = plan.bounds
    lower = scurve(0.6, b.max_velocity, b.max_acceleration, b.max_jerk).duration
    assert plan.move_time >= lower
    loose = plan_minimum_time(bounds=b.model_copy(update={"max_swing_deg": 6.0}))
    assert lower <= loose.move_time < plan.move_time


def test_tracking_the_plan_in_the_closed_loop(plan):
    res = asw.simulate(PlannedTrajectoryController(plan),
                       friction=asw.FrictionParams(static=0.0, quadratic=0.0),
                       settings=asw.SimulationSettings(t_final=6.0))
    assert res.ok
    assert not res.metrics["violated"]
    # arrival within 4 mm before the plan ends (the tracker lags by a few ms at most)
    assert res.metrics["arrival_time"] <= plan.move_time + 0.1
    assert res.metrics["max_abs_theta_deg"] <= plan.bounds.max_swing_deg + 0.1
    after = res.time >= plan.move_time
    # the plan ends at rest; what swing is left comes from 1 kHz ZOH tracking (~mdeg)
    assert np.degrees(np.max(np.abs(res.state[after, 2]))) <= 0.01
    assert res.metrics["settling_time"] <= plan.move_time


def test_planner_bad_inputs():
    with pytest.raises(InputError, match="plan.max_velocity"):
        plan_minimum_time(bounds={"max_velocity": -1.0})
    with pytest.raises(InputError, match="target"):
        plan_minimum_time(target=0.3015)
    with pytest.raises(InputError, match="n_intervals"):
        plan_minimum_time(n_intervals=5)
    with pytest.raises(InputError, match="no feasible minimum-time plan"):
        plan_minimum_time(max_iter=2)


def test_symbolic_model_is_the_kernel():
    """The CasADi crane is built from the kernel's own arithmetic: equal to rounding."""
    from antiswing.planning import symbolic_rhs

    f, acc, _ = symbolic_rhs(asw.ModelParams(pivot_damping=0.03))
    p = pack_plant(PlantParams(pivot_damping=0.03), FrictionParams(static=0.0, quadratic=0.0))
    rng = np.random.default_rng(7)
    for _ in range(50):
        y = rng.uniform([-0.3, -1, -1.2, -3, -40], [0.3, 1, 1.2, 3, 40])
        ref = derivative(y[:4], y[4], p)
        got = np.array(f(y, 0.0)).ravel()[:4]
        # a few roundings of O(1) terms: 1e-14 relative with an absolute floor of 1e-14
        np.testing.assert_allclose(got, ref, rtol=1e-14, atol=1e-14)
