"""python-control bridges (issue 12, part 4): the linearisation against the hand-derived
linear model, and the nonlinear system against antiswing's own continuous simulation."""

from __future__ import annotations

import math

import numpy as np
import pytest

import antiswing as asw
from antiswing.controllers.active import linearized_model
from antiswing.errors import InputError

control = pytest.importorskip("control")


def test_linearize_matches_hand_derivation_frictionless():
    plant = asw.PlantParams(trolley_mass=7.0, payload_mass=1.3, rope_length=0.65)
    sys = asw.linearize(plant)
    A_ref, B_ref = linearized_model(asw.ModelParams(trolley_mass=7.0, payload_mass=1.3,
                                                    rope_length=0.65))
    # central differences: O(h^2 f''') + O(eps/h) with h = 1e-6 -> ~1e-10 relative
    scale = np.max(np.abs(A_ref))
    np.testing.assert_allclose(sys.A, A_ref, rtol=0, atol=1e-8 * scale)
    np.testing.assert_allclose(sys.B, B_ref, rtol=0, atol=1e-8 * np.max(np.abs(B_ref)))
    assert sys.state_labels == ["x", "xdot", "theta", "thetadot"]
    assert sys.input_labels == ["F"]
    assert sys.output_labels == ["x", "theta"]
    np.testing.assert_array_equal(sys.C, [[1, 0, 0, 0], [0, 0, 1, 0]])


def test_linearize_friction_and_damping_terms():
    """Independent derivation at rest: the tanh slope f_r0/eps acts as viscous damping
    c = f_r0/eps on the trolley, and the pivot damping d enters (28) as (d/l) thetadot and
    (27) as -d/(m l^2) - (d/l)/(M l)."""
    M, m, l, g, d = 7.0, 1.0, 0.8, 9.8, 0.05
    f_r0, eps = 4.4, 0.01
    sys = asw.linearize(asw.PlantParams(trolley_mass=M, payload_mass=m, rope_length=l,
                                        gravity=g, pivot_damping=d),
                        asw.FrictionParams(static=f_r0, quadratic=-0.5, smoothing=eps),
                        outputs=("x", "xdot", "theta", "thetadot"))
    c = f_r0 / eps
    A_ref = np.array([[0, 1, 0, 0],
                      [0, -c / M, m * g / M, d / (l * M)],
                      [0, 0, 0, 1],
                      [0, c / (M * l), -(M + m) * g / (M * l), -d / (M * l * l) - d / (m * l * l)]])
    np.testing.assert_allclose(sys.A, A_ref, rtol=0, atol=1e-6 * np.max(np.abs(A_ref)))


def test_linear_model_poles_are_the_pendulum():
    """Frictionless: two poles at 0 (trolley) and +-j sqrt((M+m) g/(M l))."""
    plant = asw.PlantParams()
    poles = np.sort_complex(control.poles(asw.linearize(plant)))
    w = math.sqrt((plant.trolley_mass + plant.payload_mass) * plant.gravity
                  / (plant.trolley_mass * plant.rope_length))
    np.testing.assert_allclose(np.sort(np.abs(poles.imag)), [0, 0, w, w], atol=1e-6 * w)
    np.testing.assert_allclose(poles.real, 0.0, atol=1e-6 * w)


_KNOTS = np.linspace(0.0, 3.0, 31)
_FORCES = 2.0 * np.sin(3.0 * _KNOTS)


class _PiecewiseLinear(asw.Controller):
    """Open-loop force, piecewise linear between knots [N]: python-control interpolates its
    input array linearly, so both sides then integrate exactly the same input."""

    name = "piecewise-linear"

    def law(self, t, state, z):
        return float(np.interp(t, _KNOTS, _FORCES)), np.zeros(0)


def test_nlsys_agrees_with_antiswing_continuous():
    plant = asw.PlantParams(payload_mass=1.5, pivot_damping=0.02)
    friction = asw.FrictionParams(static=1.0, quadratic=-0.5, smoothing=0.05)
    t_final = 3.0
    res = asw.simulate(_PiecewiseLinear(), plant=plant, friction=friction,
                       settings=asw.SimulationSettings(mode="continuous", t_final=t_final,
                                                       rtol=1e-11, atol=1e-13))
    sys = asw.as_nlsys(plant, friction)
    t, keep = np.unique(res.time, return_index=True)
    states = res.state[keep]
    x0 = states[0]
    resp = control.input_output_response(sys, t, np.interp(t, _KNOTS, _FORCES), x0,
                                         solve_ivp_method="DOP853",
                                         solve_ivp_kwargs={"rtol": 1e-11, "atol": 1e-13})
    # both solve the same ODE at rtol 1e-11; global error grows ~ t * rtol * |y|
    np.testing.assert_allclose(resp.states.T, states, rtol=0, atol=1e-7)
    assert np.max(np.abs(states[:, 0] - states[0, 0])) > 1e-2  # it really moved


def test_interop_bad_inputs():
    with pytest.raises(InputError, match="outputs"):
        asw.linearize(outputs=("y",))
    with pytest.raises(InputError, match="plant must be"):
        asw.linearize(plant=3.0)
    with pytest.raises(InputError, match="state must be 4 finite"):
        asw.linearize(state=(0, 0, float("nan"), 0))
    sys = asw.linearize({"payload_mass": 2.0})
    assert sys.nstates == 4
