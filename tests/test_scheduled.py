"""The gain-scheduled LQR on the rope length (issue 14, part 2)."""

from __future__ import annotations

import numpy as np
import pytest

import antiswing as asw
from antiswing.controllers.active import linearized_model, lqr_gains
from antiswing.controllers.scheduled import S_ROPE, ScheduledLQRController, scheduled_gain
from antiswing.errors import InputError

MODEL = asw.ModelParams(trolley_mass=7.0, payload_mass=1.0, rope_length=0.8, gravity=9.8)


def test_the_schedule_is_the_lqr_design_at_every_grid_rope():
    c = ScheduledLQRController(model=MODEL, rail=asw.RailParams())
    K = c.schedule()
    for l, row in zip(c.ropes(), K, strict=True):
        ref, _ = lqr_gains(MODEL.model_copy(update={"rope_length": float(l)}),
                           (10.0, 20.0, 150.0, 0.0), 0.15)
        np.testing.assert_array_equal(row, ref)  # the same function, the same numbers
        got = [scheduled_gain(c.packed, float(l), i) for i in range(4)]
        np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)


def test_the_interpolated_gain_stabilises_the_linear_crane_over_its_range():
    """Between grid points the gain is interpolated, not designed: the linearised closed
    loop A(l) - B(l) K(l) is still stable at 200 rope lengths across the range, and beyond
    its ends (the end gains held) down to 0.15 m and up to 2.5 m."""
    c = ScheduledLQRController(model=MODEL, rail=asw.RailParams())
    rng = np.random.default_rng(7)
    for l in np.concatenate([rng.uniform(0.2, 2.0, 200), [0.15, 2.5]]):
        K = np.array([scheduled_gain(c.packed, float(l), i) for i in range(4)])
        A, B = linearized_model(MODEL.model_copy(update={"rope_length": float(l)}))
        assert np.max(np.linalg.eigvals(A - B @ K[None, :]).real) < 0, l


def test_on_the_fixed_rope_it_is_the_lqr_law_of_its_model():
    """With the nominal rope on a grid point (0.4, 0.8, 1.2 m) the scheduled law is the
    LQR law F = -K X of active control (45) designed for the model, rail term included:
    the same run to rounding (the sums are grouped differently)."""
    scen = asw.load_scenario("exp1", {"controller.lqr_scheduled.rope_min": 0.4,
                                      "controller.lqr_scheduled.rope_max": 1.2,
                                      "controller.lqr_scheduled.grid": 3,
                                      "simulation.t_final": 5.0})
    K, _ = lqr_gains(scen.model_params, (10.0, 20.0, 150.0, 0.0), 0.15)
    a = scen.simulate("lqr_scheduled")
    lqr = asw.ActiveController(k1=K[0], k2=K[1], k3=K[2], k4=K[3], form="lqr")
    b = scen.simulate(controller=lqr)
    np.testing.assert_allclose(a.state, b.state, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.force, b.force, rtol=0, atol=1e-7)


def test_on_the_hoisting_crane_the_gain_follows_the_measured_rope():
    r = asw.simulate_scenario("transport-lower", kind="lqr_scheduled")
    assert r.status == "ok"
    np.testing.assert_array_equal(r.telemetry["scheduled_rope"], r.telemetry["rope_length"])
    assert r.telemetry["scheduled_rope"][-1] - r.telemetry["scheduled_rope"][0] > 0.4
    c = ScheduledLQRController(model=MODEL, rail=asw.RailParams())
    # its k1 at the end is the schedule's at the final rope, not at the nominal 0.8 m
    assert r.telemetry["k1"][-1] == pytest.approx(
        scheduled_gain(c.packed, float(r.telemetry["rope_length"][-1]), 0), rel=1e-12)
    assert S_ROPE == ScheduledLQRController.measured_rope_slot


@pytest.mark.parametrize("over, message", [
    ({"controller.lqr_scheduled.rope_min": 1.5, "controller.lqr_scheduled.rope_max": 1.0},
     "rope_min = 1.5 must be < rope_max = 1.0"),
    ({"controller.lqr_scheduled.grid": 1}, "controller.lqr_scheduled.grid"),
])
def test_bad_schedules_are_refused(over, message):
    with pytest.raises(InputError, match=message):
        asw.load_scenario("exp1", {**over, "controller.kind": "lqr_scheduled"}).make_controller()
