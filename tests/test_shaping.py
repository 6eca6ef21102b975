"""Input shaping baseline (issue 13, controller 1): the S-curve meets its limits and ends
exactly at the target; ZV/ZVD leave zero residual vibration on the nominal linear pendulum
(to rounding, by an exact piecewise integration); EI leaves exactly its tolerance at the
design frequency; in the closed loop, shaping removes most of the residual swing."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

import antiswing as asw
from antiswing.controllers.shaping import (
    ShapedReferenceController,
    pendulum_frequency,
    residual_vibration,
    scurve,
    shaper_impulses,
)
from antiswing.errors import InputError


@pytest.mark.parametrize("D,v,a,j", [(0.6, 0.3, 0.5, 5.0),    # cruises, a reached
                                     (0.6, 0.3, 2.0, 1.0),    # a not reached
                                     (0.02, 0.3, 0.5, 5.0),   # too short to cruise
                                     (-0.45, 0.2, 0.4, 0.9)])
def test_scurve_limits_and_end(D, v, a, j):
    prof = scurve(D, v, a, j)
    t = np.linspace(-0.1, prof.duration + 0.1, 20001)
    p, vel, acc = prof.evaluate(t)
    rounding = 1e-12
    assert np.max(np.abs(vel)) <= v * (1 + rounding)
    assert np.max(np.abs(acc)) <= a * (1 + rounding)
    assert np.max(np.abs(prof.jerks)) <= j
    pe, ve, ae = prof.evaluate(prof.duration)
    assert abs(pe - D) <= 1e-12 * max(abs(D), 1.0)
    # the profile is continuous in p, v and a at the segment ends (no jumps)
    assert np.max(np.abs(np.diff(p))) <= v * (t[1] - t[0]) * (1 + 1e-9)
    # the knots integrate to the end state: final velocity and acceleration zero
    last = prof.knots[-1]
    d = prof.durations[-1]
    assert abs(last[1] + last[2] * d + prof.jerks[-1] * d * d / 2) <= 1e-12 * v
    assert abs(last[2] + prof.jerks[-1] * d) <= 1e-12 * a


def test_scurve_time_optimal_cruise_formula():
    # with a and v reached: T = D/v + v/a + a/j (the standard 7-segment result)
    D, v, a, j = 0.6, 0.3, 0.5, 5.0
    assert scurve(D, v, a, j).duration == pytest.approx(D / v + v / a + a / j, rel=1e-14)


def _pendulum_residual(amplitudes, delays, omega, zeta, l, prof):
    """Exact response of l th'' + 2 zeta omega l th' + g th = -a_s(t): a_s is piecewise
    linear, so the augmented state [th, th', a_s, jerk] is integrated segment by segment
    with the matrix exponential (exact to rounding).  Returns the residual amplitude."""
    # breakpoints of the shaped acceleration
    bps = sorted({float(d + s) for d in delays for s in
                  np.concatenate([prof.starts, [prof.duration]])})
    t_end = bps[-1]
    y = np.zeros(2)
    for t0, t1 in zip(bps[:-1], bps[1:], strict=True):
        if t1 - t0 <= 0:
            continue
        tm = 0.5 * (t0 + t1)
        # shaped acceleration and its (constant) slope on this segment
        a0 = sum(A * float(prof.evaluate(t0 - d)[2]) for A, d in zip(amplitudes, delays,
                                                                      strict=True))
        jj = 0.0
        for A, d in zip(amplitudes, delays, strict=True):
            tau = tm - d
            if 0.0 <= tau < prof.duration:
                i = np.searchsorted(prof.starts, tau, side="right") - 1
                jj += A * prof.jerks[i]
        Aug = np.array([[0, 1, 0, 0],
                        [-omega ** 2, -2 * zeta * omega, -1 / l, 0],
                        [0, 0, 0, 1],
                        [0, 0, 0, 0]], dtype=float)
        z = expm(Aug * (t1 - t0)) @ np.array([y[0], y[1], a0, jj])
        y = z[:2]
    wd = omega * math.sqrt(1 - zeta ** 2)
    return math.hypot(y[0], (y[1] + zeta * omega * y[0]) / wd), t_end


@pytest.mark.parametrize("zeta", [0.0, 0.03])
@pytest.mark.parametrize("kind", ["zv", "zvd"])
def test_zero_residual_vibration_on_linear_model(kind, zeta):
    l, g = 0.8, 9.8
    omega = math.sqrt(g / l)
    prof = scurve(0.6, 0.3, 0.5, 5.0)
    A, d = shaper_impulses(kind, omega, zeta)
    assert A.sum() == pytest.approx(1.0, abs=1e-15)
    shaped, _ = _pendulum_residual(A, d, omega, zeta, l, prof)
    plain, _ = _pendulum_residual(np.array([1.0]), np.array([0.0]), omega, zeta, l, prof)
    assert plain > 1e-3  # the plain S-curve does leave a swing (~0.2 deg here)
    # rounding: a few hundred expm products of O(1) matrices -> ~1e-13 of the unshaped swing
    assert shaped <= 1e-11 * plain
    assert residual_vibration(A, d, omega, zeta) <= 1e-15


def test_ei_tolerance_and_robustness():
    omega = 3.5
    V = 0.05
    A, d = shaper_impulses("ei", omega, 0.0, V)
    assert residual_vibration(A, d, omega) == pytest.approx(V, rel=1e-12)
    # EI is flatter than ZVD over +-20 % frequency error, ZVD flatter than ZV
    Az, dz = shaper_impulses("zv", omega)
    Ad, dd = shaper_impulses("zvd", omega)
    w = omega * np.linspace(0.8, 1.2, 81)
    worst = [max(residual_vibration(a_, d_, wi) for wi in w) for a_, d_ in
             ((Az, dz), (Ad, dd), (A, d))]
    assert worst[0] > worst[1] > worst[2]
    assert worst[2] <= 0.15


def test_pendulum_frequency_from_model():
    m = asw.ModelParams(rope_length=0.5, payload_mass=2.0, pivot_damping=0.1)
    w, z = pendulum_frequency(m)
    assert w == pytest.approx(math.sqrt(9.8 / 0.5), rel=1e-15)
    assert z == pytest.approx(0.1 / (2 * 2.0 * 0.25 * w), rel=1e-15)


def test_closed_loop_shaping_reduces_residual_swing():
    """exp1 crane without friction, sampled 1 kHz: the trolley loop tracks the reference and
    the ZVD move leaves far less swing than the same S-curve unshaped."""
    friction = asw.FrictionParams(static=0.0, quadratic=0.0)
    settings = asw.SimulationSettings(t_final=8.0)
    out = {}
    for kind in ("none", "zvd"):
        ctrl = ShapedReferenceController(shaper=kind)
        res = asw.simulate(ctrl, friction=friction, settings=settings)
        assert res.ok
        after = res.time >= ctrl.move_time + 0.2
        out[kind] = np.max(np.abs(res.state[after, 2]))
        assert abs(res.metrics["final_error"]) < 1e-3
        assert res.metrics["upper_margin"] > 0
    assert out["zvd"] <= 0.1 * out["none"]


def test_shaper_bad_inputs():
    with pytest.raises(InputError, match="controller.shaper"):
        ShapedReferenceController(shaper="zzz")
    with pytest.raises(InputError, match="max_jerk"):
        ShapedReferenceController(max_jerk=-1.0)
    with pytest.raises(InputError, match="omega"):
        shaper_impulses("zv", float("nan"))
    with pytest.raises(InputError, match="zeta"):
        shaper_impulses("zv", 3.0, 1.0)


def test_shaped_reference_derivatives_are_consistent():
    """The law's kernel gives r_s, rdot_s and rddot_s of one piecewise-cubic sum: central
    differences of r_s (h = 1e-6 s) match rdot_s, and of rdot_s match rddot_s, to the
    O(h^2 j) truncation plus rounding (1e-7); the move ends exactly at the target."""
    ctrl = ShapedReferenceController(model=asw.ModelParams(), rail=asw.RailParams(),
                                     shaper="zvd")
    h = 1e-6
    t = np.linspace(0.01, ctrl.move_time - 0.01, 2001)
    r, rd, rdd = ctrl.reference(t)
    rp, rdp, _ = ctrl.reference(t + h)
    rm, rdm, _ = ctrl.reference(t - h)
    assert np.max(np.abs((rp - rm) / (2 * h) - rd)) < 1e-7
    assert np.max(np.abs((rdp - rdm) / (2 * h) - rdd)) < 1e-4  # jerk jumps at the knots
    r_end, rd_end, rdd_end = ctrl.reference(ctrl.move_time)
    assert (r_end, rd_end, rdd_end) == (ctrl.rail.target, 0.0, 0.0)
    assert float(ctrl.reference(0.0)[0]) == ctrl.start


@pytest.mark.parametrize("scenario, speed", [("transport-lower", 0.1), ("transport-lift", 0.25)])
def test_shaper_follows_the_measured_rope_on_the_hoist(monkeypatch, scenario, speed):
    """On the hoisting crane the shaper is tuned to the measured rope at every period
    (telemetry ``shaper_rope`` equals ``rope_length`` at every row); with the rope slot
    switched off it stays at the nominal l(0).  Following the rope leaves less residual
    sway of the load after the move (max |l sin theta| from 6 s to 12 s): at least half
    (measured 3.3 vs 26.5 mm lowering at 0.1 m/s, 1.1 vs 29.3 mm lifting at 0.25 m/s, ZV)."""
    over = {"hoist.speed": speed, "controller.shaper.shaper": "zv",
            "simulation.t_final": 12.0}
    follow = asw.simulate_scenario(scenario, "shaper", overrides=over)
    monkeypatch.setattr(ShapedReferenceController, "measured_rope_slot", None)
    nominal = asw.simulate_scenario(scenario, "shaper", overrides=over)
    assert follow.status == nominal.status == "ok"
    rope = follow.telemetry["rope_length"]
    assert np.array_equal(follow.telemetry["shaper_rope"], rope)
    l0 = float(rope[0])
    assert np.all(nominal.telemetry["shaper_rope"] == l0)
    assert abs(float(rope[-1]) - l0) > 0.4  # the rope did move (0.4 <-> 0.9 m)

    def residual(r):
        after = r.time >= 6.0
        l = r.telemetry["rope_length"][after]
        return float(np.max(np.abs(l * np.sin(r.state[after, 2]))))

    assert residual(follow) <= 0.5 * residual(nominal)
    assert abs(follow.metrics["final_error"]) < 1e-3
