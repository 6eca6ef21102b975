"""CBF rail filter (issue 13, safety layer 4): h = chi - |x| stays >= 0 in continuous time
on the nominal model in front of an attacking controller; it passes the command untouched
where the ECBF holds; it leaves the rail in a slow digital loop (no sampling argument)."""

from __future__ import annotations

import numpy as np
import pytest

import antiswing as asw
from antiswing.controllers.cbf import CBFSafetyFilter, cbf_filter, pack_nominal
from antiswing.errors import InputError

FRICTIONLESS = asw.FrictionParams(static=0.0, quadratic=0.0)


class Push(asw.Controller):
    """Constant force towards +x [N], with a sinusoid to pump the swing."""

    name = "push"

    def __init__(self, force=30.0, pump=10.0):
        self.force, self.pump = force, pump
        super().__init__()

    def law(self, t, state, z):
        return self.force + self.pump * np.sin(3.5 * t), np.zeros(0)


@pytest.mark.parametrize("a", [(2.0, 2.0), (4.0, 8.0)])
def test_cbf_keeps_h_nonnegative_in_continuous_time(a):
    rail = asw.RailParams()
    plant = asw.PlantParams()
    unf = asw.simulate(Push(), plant=plant, friction=FRICTIONLESS, rail=rail,
                       settings=asw.SimulationSettings(mode="continuous", t_final=4.0,
                                                       rtol=1e-9, atol=1e-11))
    assert unf.metrics["violated"]  # the attacker does leave the rail unfiltered
    ctrl = CBFSafetyFilter(Push(), model=asw.ModelParams(), rail=rail, a1=a[0], a2=a[1])
    res = asw.simulate(ctrl, plant=plant, friction=FRICTIONLESS, rail=rail,
                       settings=asw.SimulationSettings(mode="continuous", t_final=8.0,
                                                       rtol=1e-9, atol=1e-11))
    assert res.ok
    h = rail.limit - np.abs(res.state[:, 0])
    # forward invariance: h >= 0 up to the solver's tolerance on x (atol + rtol |x|)
    assert np.min(h) >= -(1e-11 + 1e-9 * rail.limit)
    assert res.metrics["max_x"] < rail.limit
    # and it really works for it: the filter brings the trolley close to chi
    assert res.metrics["max_x"] > rail.limit - 0.05


def test_cbf_passes_command_where_ecbf_holds():
    p = pack_nominal(asw.ModelParams())
    # at rest in the middle of the rail, a moderate push satisfies the ECBF: untouched
    F, h = cbf_filter(12.5, 0.0, 0.0, 0.0, 0.0, 0.302, 4.0, 4.0, p)
    assert F == 12.5 and h == 0.302
    # moving fast at the limit: a push outward is replaced by a braking force
    F, _ = cbf_filter(20.0, 0.29, 0.3, 0.0, 0.0, 0.302, 4.0, 4.0, p)
    assert F < 0.0
    # symmetric at the other end (the barrier covers both limits)
    F2, _ = cbf_filter(-20.0, -0.29, -0.3, 0.0, 0.0, 0.302, 4.0, 4.0, p)
    assert F2 == pytest.approx(-F, rel=1e-14)
    # the box is applied last
    F3, _ = cbf_filter(20.0, 0.29, 0.3, 0.0, 0.0, 0.302, 4.0, 4.0, p, force_limit=5.0)
    assert F3 == -5.0


@pytest.mark.parametrize("period", [0.001, 0.01])
def test_cbf_has_no_sampling_argument(period):
    """Sampled with zero-order hold (no delay), the textbook filter checks the ECBF only at
    the sampling instants and lets a 40 N push cross chi (1 kHz: ~10 um; 100 Hz: ~0.3 mm,
    growing with the period): the reason the guard exists.  A finding, pinned by sign and
    by being far above rounding."""
    ctrl = CBFSafetyFilter(Push(force=40.0, pump=0.0), a1=4.0, a2=4.0)
    res = asw.simulate(ctrl, friction=FRICTIONLESS,
                       settings=asw.SimulationSettings(t_final=4.0, control_period=period))
    assert res.ok
    assert res.metrics["violated"]
    assert res.metrics["upper_margin"] < -1e-6


def test_cbf_bad_inputs():
    with pytest.raises(InputError, match="inner must be a Controller"):
        CBFSafetyFilter(3.0)
    with pytest.raises(InputError, match="safety.cbf"):
        CBFSafetyFilter(Push(), a1=-1.0)


class ToTarget(asw.Controller):
    """PD to its rail's target; takes the run's rail and model by ``bind``."""

    name = "to-target"

    def __init__(self, rail=None, model=None):
        self.rail = rail or asw.RailParams()
        self.model = model
        super().__init__()

    def bind(self, rail, model):
        return ToTarget(rail, model)

    def law(self, t, state, z):
        return 40.0 * (self.rail.target - state[0]) - 30.0 * state[1], np.zeros(0)


def test_cbf_binds_its_inner_controller_to_the_run():
    """The engine binds the filter; the filter binds its inner controller (a Python one by
    its ``bind``, a built-in one built without a rail by ``with_context``), so both drive
    to the run's target, and the filter's barrier uses the run's chi."""
    rail = asw.RailParams(distance=0.2, limit=0.15)  # start -0.1, target +0.1
    model = asw.ModelParams(payload_mass=2.0)
    filt = CBFSafetyFilter(ToTarget())
    bound = filt.bind(rail=rail, model=model)
    assert bound.inner.rail == rail and bound.inner.model == model
    assert bound.rail == rail and bound.model == model
    np.testing.assert_array_equal(bound._p, pack_nominal(model))
    assert filt.inner.rail == asw.RailParams() and filt.rail == asw.RailParams()  # unchanged
    settings = asw.SimulationSettings(t_final=6.0)
    for inner in (ToTarget(), asw.ActiveController()):
        res = asw.simulate(CBFSafetyFilter(inner), friction=FRICTIONLESS, rail=rail,
                           settings=settings, record=False)
        # without the binding the inner law drives to the default target 0.3 m, beyond
        # this rail's chi = 0.15 m
        assert abs(res.metrics["final_error"]) < 2e-3, inner.name
        assert not res.metrics["violated"]
    # a rail given to the filter explicitly stays its own
    own = asw.RailParams(distance=0.2, limit=0.12)
    assert CBFSafetyFilter(ToTarget(), rail=own).bind(rail=rail, model=model).rail == own
