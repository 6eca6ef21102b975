"""Continuous mode, compiled (issue 15): DOP853 stepped inside the law's generated loop.

The compiled loop is scipy's DOP853 algorithm (coefficients, error norm, step control,
initial step, dense output) with the sums taken in index order, so it must agree with the
scipy path (the same law through ``scipy.integrate.DOP853``) to rounding at every output
point, take the same steps, and be exactly as accurate against a tight reference.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import antiswing as asw
from antiswing import engine


def _both(name, overrides, monkeypatch):
    scen = asw.load_scenario(name, {"simulation.mode": "continuous", **overrides})
    a = scen.simulate()
    monkeypatch.setattr(engine, "_FORCE_SCIPY_CONTINUOUS", True)
    b = scen.simulate()
    monkeypatch.setattr(engine, "_FORCE_SCIPY_CONTINUOUS", False)
    return scen, a, b


def _on_grid(res, scen):
    T = scen.simulation.control_period
    grid = np.arange(scen.simulation.n_periods + 1) * T
    keep = np.isin(res.time, grid)
    return res.time[keep], res.state[keep], res.force[keep]


def test_the_coefficients_are_scipys_bit_for_bit():
    from scipy.integrate._ivp import dop853_coefficients as ref

    from antiswing import _dop853 as ours

    for name in ("A", "B", "C", "D", "E3", "E5"):
        np.testing.assert_array_equal(getattr(ours, name), getattr(ref, name))
    assert (ours.N_STAGES, ours.N_STAGES_EXTENDED, ours.INTERPOLATOR_POWER) == (
        ref.N_STAGES, ref.N_STAGES_EXTENDED, ref.INTERPOLATOR_POWER)


CASES = [
    ("exp1", {}),  # the adaptive law, with its certificate integral as an ODE state
    ("exp1", {"controller.kind": "active"}),
    ("exp1", {"controller.kind": "smc"}),  # switching = tanh: smooth
    ("exp1", {"controller.kind": "pd", "friction.static": 0.0}),
    ("exp2-case3", {}),  # swing kicks: segments restarted after each kick
]


@pytest.mark.parametrize("name, overrides", CASES)
def test_compiled_dop853_agrees_with_scipys_to_rounding(name, overrides, monkeypatch):
    """Same steps, same output grid, states equal to far below the tolerance asked for.

    Both take the same sequence of step sizes up to rounding, so their difference is
    accumulated rounding: bounded here by 1e-9 (10 rtol at these O(1) states), three
    orders below the 1e-10-relative local error each step is allowed.
    """
    scen, a, b = _both(name, overrides, monkeypatch)
    assert a.status == b.status == "ok"
    assert a.info["solver_steps"] == b.info["solver_steps"]
    assert a.time.size == b.time.size
    ta, ya, fa = _on_grid(a, scen)
    tb, yb, fb = _on_grid(b, scen)
    np.testing.assert_array_equal(ta, tb)
    np.testing.assert_allclose(ya, yb, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fa, fb, rtol=0, atol=1e-7)  # forces up to ~50 N
    for k, v in a.metrics.items():
        w = b.metrics[k]
        if isinstance(v, float) and isinstance(w, float):
            assert v == pytest.approx(w, rel=1e-7, abs=1e-9), k
        else:
            assert v == w, k
    np.testing.assert_allclose(a.info["internal_final"], b.info["internal_final"],
                               rtol=1e-7, atol=1e-12)
    for k in a.telemetry:
        ea, eb = a.telemetry[k][np.isin(a.time, ta)], b.telemetry[k][np.isin(b.time, tb)]
        scale = max(1.0, float(np.max(np.abs(eb))))
        np.testing.assert_allclose(ea, eb, rtol=0, atol=1e-8 * scale, err_msg=k)


def test_compiled_dop853_is_as_accurate_as_scipys(monkeypatch):
    """Against a run at rtol 1e-13 (a reference ~1000x tighter), the compiled and the
    scipy path have the same error to within 1 %: the same algorithm, not a cheaper one."""
    scen, a, b = _both("exp1", {}, monkeypatch)
    ref = asw.load_scenario("exp1", {"simulation.mode": "continuous",
                                     "simulation.rtol": 1e-13, "simulation.atol": 1e-15})
    monkeypatch.setattr(engine, "_FORCE_SCIPY_CONTINUOUS", True)
    c = ref.simulate()
    _, ya, _ = _on_grid(a, scen)
    _, yb, _ = _on_grid(b, scen)
    _, yc, _ = _on_grid(c, ref)
    ea = np.max(np.abs(ya - yc), axis=0)
    eb = np.max(np.abs(yb - yc), axis=0)
    assert np.all(ea > 0)  # the reference is really tighter: the comparison is not vacuous
    np.testing.assert_allclose(ea, eb, rtol=0.01)
    assert np.max(ea) < 1e-6


class _NaNLaw(asw.CompiledController):
    """PD that returns NaN from t = 0.5 s on (a compiled law, so the compiled loop)."""

    name = "nan-at-half"
    gains = {"k_p": 10.0, "k_d": 20.0}

    @staticmethod
    def kernel(t, x, xdot, theta, thetadot, gains, ctx, z, zdot):
        if t >= 0.5:
            return math.nan
        return -gains[0] * (x - ctx[asw.CTX_TARGET]) - gains[1] * xdot


class _Push(asw.CompiledController):
    name = "push-1e4"
    gains = {"force": 1e4}

    @staticmethod
    def kernel(t, x, xdot, theta, thetadot, gains, ctx, z, zdot):
        return gains[0]


def test_a_nan_force_ends_the_compiled_run_as_diverged_at_its_time():
    res = asw.simulate(_NaNLaw(), settings={"mode": "continuous", "t_final": 2.0})
    assert res.status == "diverged"
    assert res.message.startswith("diverged at t = 0.5 s: non-finite")
    assert res.time[-1] < 0.5 < res.time[-1] + 0.01
    assert np.all(np.isfinite(res.state)) and np.all(np.isfinite(res.force))


def test_the_hard_stop_ends_the_compiled_run_at_the_stopping_point():
    rail = asw.RailParams()
    res = asw.simulate(_Push(), rail=rail, settings={"mode": "continuous", "t_final": 2.0})
    assert res.status == "diverged" and "hard stop" in res.message
    assert abs(res.state[-1, 0]) >= rail.stop
    assert np.all(np.abs(res.state[:-1, 0]) < rail.stop)


def test_recording_does_not_change_the_compiled_runs_metrics():
    scen = asw.load_scenario("exp1", {"simulation.mode": "continuous"})
    a, b = scen.simulate(record=True), scen.simulate(record=False)
    np.testing.assert_array_equal(a.info["accumulator"], b.info["accumulator"])
    assert a.info["solver_steps"] == b.info["solver_steps"]
