"""The operator mode (issue 14, part 3, fixed rope): a joystick demand, shaped, tracked,
slowed at the rail's ends; its metrics in the one compiled accumulator."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import antiswing as asw
from antiswing.controllers.operator import (
    OperatorController,
    operator_command,
    shaped_demand,
    shaper_impulses,
)
from antiswing.engine import run_packed
from antiswing.errors import InputError
from antiswing.metrics import N_METRICS, metrics_init, metrics_update, summarize

G = 9.8
L = 0.8
STICK = ([0.0, 0.3, 1.6, 1.8], [0.0, 0.3, 0.3, 0.0])  # operator-stop's profile


def _ctrl(shaper="zv", damping=0.0, rope=L, profile=STICK, **gains):
    model = asw.ModelParams(trolley_mass=7.0, payload_mass=1.0, rope_length=rope, gravity=G,
                            pivot_damping=damping)
    return OperatorController(*profile, shaper=shaper, model=model,
                              rail=asw.RailParams(distance=0.6, limit=0.302), **gains)


def _residual_amplitude(ctrl, rope=L, damping=0.0, payload=1.0):
    """Swing amplitude [rad] left on the linearised pendulum (the trolley's acceleration
    imposed: theta'' = -(g/l) theta - (c/(m l^2)) theta' - a(t)/l) once the shaped command
    is at rest, integrated by scipy, independently of the crane's kernels."""
    cp = ctrl.packed
    t_end = ctrl.quiet_time

    def rhs(t, y):
        _, a = shaped_demand(t, cp)
        return [y[1], -(G / rope) * y[0] - damping / (payload * rope * rope) * y[1] - a / rope]

    # breakpoints of the piecewise-constant acceleration: integrate piece by piece
    knots = sorted({0.0, t_end, *(float(t + s) for t in ctrl.time
                                  for s in shaper_impulses(ctrl.gains.shaper, ctrl.model)[1]
                                  if t + s < t_end)})
    y = np.zeros(2)
    for a, b in zip(knots, knots[1:], strict=False):
        y = solve_ivp(rhs, (a, b), y, method="DOP853", rtol=1e-12, atol=1e-14).y[:, -1]
    w = math.sqrt(G / rope)
    return math.hypot(y[0], y[1] / w)


def test_zv_and_zvd_leave_the_linear_pendulum_at_rest():
    """A trolley that follows the shaped velocity exactly leaves the linearised pendulum
    at rest (to the integrator's accuracy, ~1e-10 rad); the raw demand leaves a swing of
    the order of a/g (a = 1.5 m/s^2 at the release: ~0.05 rad)."""
    raw = _residual_amplitude(_ctrl("none"))
    assert raw > 0.02
    for kind in ("zv", "zvd"):
        assert _residual_amplitude(_ctrl(kind)) < 1e-9, kind


def test_the_damped_shaper_cancels_a_damped_pendulum():
    """With pivot damping the shaper's K and T_d are those of the damped pendulum: the
    residual is zero on it (and the undamped shaper would leave one)."""
    c = 0.5  # [N m s]: damping ratio c / (2 m l^2 w) = 0.089
    shaped = _residual_amplitude(_ctrl("zv", damping=c), damping=c)
    undamped_shaper = _residual_amplitude(_ctrl("zv", damping=0.0), damping=c)
    assert shaped < 1e-9
    assert undamped_shaper > 1e3 * shaped + 1e-6


def test_zvd_is_more_robust_than_zv_to_a_rope_length_error():
    """ZVD's residual has zero slope at the nominal frequency: with the true rope 15 %
    longer or shorter than the shaper's, it leaves less swing than ZV."""
    for true_rope in (0.85 * L, 1.15 * L):
        zv = _residual_amplitude(_ctrl("zv"), rope=true_rope)
        zvd = _residual_amplitude(_ctrl("zvd"), rope=true_rope)
        assert zvd < 0.5 * zv, (true_rope, zv, zvd)


def test_impulses_sum_to_one_and_match_the_pendulum():
    model = asw.ModelParams(rope_length=L, gravity=G)
    Td = 2 * math.pi / math.sqrt(G / L)
    for kind, n, span in (("zv", 2, Td / 2), ("zvd", 3, Td), ("none", 1, 0.0)):
        amp, tim = shaper_impulses(kind, model)
        assert amp.size == n and math.isclose(amp.sum(), 1.0, rel_tol=1e-15)
        assert tim[-1] == pytest.approx(span, rel=1e-15, abs=1e-15)


def test_the_slow_down_limits_the_command_towards_the_end_only():
    """Near +(chi - margin) the command is sqrt(2 a_stop room); moving away is free."""
    c = _ctrl("none", profile=([0.0, 10.0], [0.5, 0.5]), stop_deceleration=0.3,
              rail_margin=0.01)
    end = 0.302 - 0.01
    for x in (0.0, 0.2, 0.28, end - 1e-6, end, end + 0.005):
        v, a, cut = operator_command(5.0, x, c.packed)
        vmax = math.sqrt(2 * 0.3 * max(0.0, end - x))
        assert v == pytest.approx(min(0.5, vmax), rel=1e-15, abs=1e-15)
        assert cut == pytest.approx(0.5 - v, rel=1e-15, abs=1e-15)
        assert a == (-0.3 if vmax < 0.5 else 0.0)
    back = _ctrl("none", profile=([0.0, 10.0], [-0.5, -0.5]))
    assert operator_command(5.0, end, back.packed) == (-0.5, 0.0, 0.0)


def _feed(points, release, quiet, band=5e-3, rope=0.5):
    acc = np.zeros(N_METRICS)
    metrics_init(acc, 1.0, 0.0, rope, release, quiet, band)
    for t, th in points:
        metrics_update(acc, t, 0.0, 0.0, th, 0.0)
    return summarize(acc)


def test_after_release_metrics_on_a_known_sequence():
    """rope 0.5 m: sway = 0.5 sin(theta).  Release at t = 1, command at rest from 2: the
    residual is the largest sway from t = 2 on, the settling the start of the final stretch
    within 5 mm, counted from the release."""
    s = [(0.0, 0.2), (1.0, 0.1), (1.5, 0.05), (2.0, 0.02), (2.5, 0.012), (3.0, 0.009),
         (3.5, -0.011), (4.0, 0.004), (4.5, -0.002)]
    m = _feed(s, release=1.0, quiet=2.0)
    assert m["release_time"] == 1.0
    assert m["residual_sway_mm"] == pytest.approx(1e3 * 0.5 * math.sin(0.02), rel=1e-14)
    # 0.5 sin(0.011) = 5.5 mm > 5 mm at t = 3.5; from 4.0 on within: settles 3.0 s after
    assert m["sway_settling_after_release"] == 3.0
    # never back in the band: None; a run that ends before the command rests: None
    assert _feed(s[:-2], 1.0, 2.0)["sway_settling_after_release"] is None
    assert _feed(s[:3], 1.0, 2.0)["residual_sway_mm"] is None
    # not an operator run (NaN release): every after-release metric None
    m = _feed(s, math.nan, math.nan)
    assert m["release_time"] is None and m["residual_sway_mm"] is None
    assert m["sway_settling_after_release"] is None


def test_release_time_is_the_demand_back_at_zero():
    assert _ctrl().release_time == 1.8
    assert math.isnan(_ctrl(profile=([0.0, 1.0], [0.0, 0.3])).release_time)
    assert _ctrl(profile=([0.0, 1.0, 2.0, 3.0], [0.2, 0.0, 0.0, 0.0])).release_time == 1.0
    assert _ctrl().quiet_time == pytest.approx(1.8 + math.pi / math.sqrt(G / L), rel=1e-15)


def test_operator_stop_meets_the_acceptance_test_and_the_shaper_is_why():
    """operator-stop (exp1 crane with the paper's friction): with ZV the load's sway is
    within the 5 mm band within 1 s of the release and stays there, the residual sway is
    below 5 % of the unshaped stop's, the trolley arrives where the stick put it, and the
    rail is never left."""
    shaped = asw.simulate_scenario("operator-stop")
    raw = asw.simulate_scenario("operator-stop", overrides={"controller.operator.shaper": "none"})
    m, r = shaped.metrics, raw.metrics
    assert shaped.status == "ok" and not m["violated"]
    assert m["sway_settling_after_release"] is not None and m["sway_settling_after_release"] < 1.0
    assert m["residual_sway_mm"] < 5.0
    assert m["residual_sway_mm"] < 0.05 * r["residual_sway_mm"]
    assert abs(m["final_error"]) < 1e-3
    # the telemetry's load sway is the accumulator's quantity at the recorded instants
    tq = shaped.scenario.make_controller().quiet_time
    after = shaped.time >= tq
    assert 1e3 * np.max(np.abs(shaped.telemetry["load_sway"][after])) <= \
        m["residual_sway_mm"] * (1 + 1e-12)


def test_driving_into_the_end_slows_down_without_leaving_the_rail():
    """Full stick towards the rail's end for longer than the rail: the slow-down brings
    the trolley to rest short of chi at the stated deceleration, with no violation."""
    prof = {"operator": [{"time": 0.0, "trolley_velocity": 0.0},
                         {"time": 0.3, "trolley_velocity": 0.3},
                         {"time": 4.0, "trolley_velocity": 0.3},
                         {"time": 4.2, "trolley_velocity": 0.0}]}
    import tomllib
    from importlib import resources

    from antiswing.scenario import scenario_from_dict

    data = tomllib.loads((resources.files("antiswing.scenarios") / "operator-stop.toml")
                         .read_text(encoding="utf-8"))
    data["rail"]["target"] = 0.292  # the slow-down's end point chi - margin
    scen = scenario_from_dict({**data, **prof})
    res = scen.simulate()
    m = res.metrics
    assert not m["violated"] and res.status == "ok"
    assert m["max_x"] < 0.302
    # the command never exceeds the slow-down's limit at the measured position
    x, v = res.state[:, 0], res.telemetry["v_command"]
    vmax = np.sqrt(2 * 0.3 * np.maximum(0.0, 0.292 - x))
    assert np.all(v <= vmax + 1e-12)
    assert np.max(res.telemetry["slowdown_cut"]) > 0.1  # it did act


def _batch_equals_singles(scen, masses=(0.5, 1.0, 2.5)):
    """The batch path's accumulators against the single runs' (bit for bit), for the
    payloads ``masses``; returns the single runs."""
    runs, singles = [], []
    for m in masses:
        s = scen.with_overrides({"plant.payload_mass": m})
        runs.append(s.packed("operator"))
        singles.append(s.simulate(record=False))
    acc, status = run_packed(runs)
    for i, single in enumerate(singles):
        np.testing.assert_array_equal(acc[i], single.info["accumulator"])
        assert status[i, 0] == 0
    return singles


def test_the_batch_path_gives_the_single_runs_accumulator():
    scen = asw.load_scenario("operator-stop", {"simulation.t_final": 4.0})
    for single in _batch_equals_singles(scen):
        assert single.metrics["release_time"] == 1.8


@pytest.mark.parametrize("override, message", [
    ({"rail.target": 0.3}, "rail.target = 0.3: the [[operator]] profile puts the trolley at "
                           "x = 0.165 m"),
    ({"controller.operator.shaper": "zvdd"}, "controller.operator.shaper"),
    ({"controller.operator.rail_margin": 0.5}, "controller.operator.rail_margin = 0.5: must "
                                               "be < rail.limit = 0.302 m"),
    ({"controller.operator.stop_deceleration": 0.0}, "controller.operator.stop_deceleration"),
])
def test_bad_operator_scenarios_are_refused(override, message):
    with pytest.raises(InputError) as exc:
        asw.load_scenario("operator-stop", override)
    assert message in str(exc.value)


def test_operator_kind_needs_a_profile():
    with pytest.raises(InputError, match=r"controller.kind = 'operator' needs \[\[operator\]\]"):
        asw.load_scenario("exp1", {"controller.kind": "operator"})
    with pytest.raises(InputError, match="must be 1-d and of the same length"):
        OperatorController([0.0, 1.0], [0.0])
    with pytest.raises(InputError, match="strictly increasing"):
        OperatorController([0.0, 0.0], [0.0, 1.0])


@pytest.mark.parametrize("target", [0.5, 1.1])  # lift 0.8 -> 0.5 m, lower 0.8 -> 1.1 m
def test_on_a_hoisting_crane_the_shaper_follows_the_measured_rope(target, monkeypatch):
    """operator-stop with the hoist moving the load during the transfer: the ZVD shaper at
    the measured l(t) settles the load's sway into the 5 mm band within 2.5 s of the
    release; the same shaper at the nominal 0.8 m (the slot switched off) needs over 5 s."""
    over = {"hoist.present": True, "hoist.target_length": target,
            "controller.operator.shaper": "zvd", "simulation.t_final": 12.0}
    follow = asw.simulate_scenario("operator-stop", overrides=over)
    monkeypatch.setattr(OperatorController, "measured_rope_slot", None)
    nominal = asw.simulate_scenario("operator-stop", overrides=over)
    assert follow.status == nominal.status == "ok"
    rope = follow.telemetry["rope_length"]
    assert abs(rope[-1] - target) < 1e-3  # the rope really moved
    tf = follow.metrics["sway_settling_after_release"]
    tn = nominal.metrics["sway_settling_after_release"]
    assert tf is not None and tf < 2.5
    assert tn is None or tn > 5.0


def _operator_hoist_data(hoist_velocities, **hoist):
    import tomllib
    from importlib import resources

    data = tomllib.loads((resources.files("antiswing.scenarios") / "operator-stop.toml")
                         .read_text(encoding="utf-8"))
    for q, hv in zip(data["operator"], hoist_velocities, strict=True):
        if hv is not None:
            q["hoist_velocity"] = hv
    data["hoist"] = {"present": True, **hoist}
    data["simulation"]["t_final"] = 12.0
    return data


def test_operator_hoist_reference_is_the_integral_of_the_demand():
    """l_ref = l(0) + int v: exact (trapezoids) for the linear pieces; held after the last
    breakpoint; clipped at the hoist's length range."""
    from antiswing.hoist import H_LMAX, H_LMIN, N_HOIST
    from antiswing.hoist_loop import HC_L0, N_HC, operator_hoist_reference

    t = np.array([0.0, 0.5, 2.0, 2.4])
    v = np.array([0.0, -0.2, -0.2, 0.0])
    hp = np.concatenate([[4.0], t, v])
    hc = np.zeros(N_HC)
    hc[HC_L0] = 0.8
    ph = np.zeros(N_HOIST)
    ph[H_LMIN], ph[H_LMAX] = 0.2, 2.0
    for tq in (0.25, 1.0, 2.2, 3.0, 10.0):
        ts = np.append(t[t < tq], tq)
        vs = np.interp(ts, t, v)
        expected = 0.8 + float(np.sum(0.5 * (vs[1:] + vs[:-1]) * np.diff(ts)))
        l_ref, v_ref, _ = operator_hoist_reference(tq, hc, hp, ph)
        assert l_ref == pytest.approx(expected, rel=1e-14, abs=1e-15), tq
        assert v_ref == pytest.approx(float(np.interp(tq, t, v)), rel=1e-14, abs=1e-15)
    ph[H_LMIN] = 0.6  # the demand would take it to 0.45 m: held at the range's end
    assert operator_hoist_reference(10.0, hc, hp, ph) == (0.6, 0.0, 0.0)


def test_the_stick_drives_the_hoist_and_the_shaper_follows(monkeypatch):
    """[[operator]] hoist_velocity lifts the load 0.39 m while the trolley moves: the rope
    ends where the stick put it (the integral of its demand), and the shaper at the
    measured rope leaves less than half the residual sway of the same shaper at the
    nominal 0.8 m (shortening the rope pumps the swing, so neither cancels it)."""
    from antiswing.scenario import scenario_from_dict

    # breakpoints 0, 0.3, 1.6, 1.8 s: -0.25 m/s from 0.3 to 1.6 s, ramps at both ends
    data = _operator_hoist_data([0.0, -0.25, -0.25, 0.0])
    res = scenario_from_dict(data).simulate()
    d = 0.5 * 0.3 * 0.25 + 1.3 * 0.25 + 0.5 * 0.2 * 0.25  # the integral of the demand
    rope = res.telemetry["rope_length"]
    assert res.status == "ok"
    assert rope[-1] == pytest.approx(0.8 - d, abs=1e-3)
    monkeypatch.setattr(OperatorController, "measured_rope_slot", None)
    nominal = scenario_from_dict(data).simulate()
    assert res.metrics["residual_sway_mm"] < 0.5 * nominal.metrics["residual_sway_mm"]


@pytest.mark.parametrize("velocities, hoist, message", [
    ([0.0, -0.25, None, 0.0], {}, "operator.hoist_velocity: give it on every"),
])
def test_bad_operator_hoist_demand_is_refused(velocities, hoist, message):
    from antiswing.scenario import scenario_from_dict

    with pytest.raises(InputError, match=message):
        scenario_from_dict(_operator_hoist_data(velocities, **hoist))


def test_operator_hoist_demand_needs_a_hoist():
    from antiswing.scenario import scenario_from_dict

    data = _operator_hoist_data([0.0, -0.25, -0.25, 0.0])
    del data["hoist"]
    with pytest.raises(InputError, match="operator.hoist_velocity needs the hoisting crane"):
        scenario_from_dict(data)


# --------------------------------------------------------------------------- the monitor:
# the load against the stick's reference, and the end-of-travel slow-down's cuts


def test_demand_travel_is_the_integral_of_the_demand():
    """demand_travel against scipy's quadrature of the same velocity (to quad's 1e-12),
    before the first breakpoint, inside, on breakpoints and after the last (held)."""
    from scipy.integrate import quad

    from antiswing.controllers.operator import _demand, demand_travel

    c = _ctrl("none", profile=([0.5, 1.0, 2.5, 3.0, 4.0], [0.1, 0.3, 0.3, -0.2, 0.05]))
    cp = c.packed
    knots = [0.5, 1.0, 2.5, 3.0, 4.0]
    for t in (0.0, 0.4, 0.5, 0.75, 1.0, 2.0, 2.5, 2.9, 3.0, 3.7, 4.0, 6.0):
        pts = [k for k in knots if k < t]
        exact = quad(lambda s: _demand(s, cp)[0], 0.0, t, points=pts or None,
                     epsabs=1e-13, epsrel=1e-13, limit=200)[0] if t > 0 else 0.0
        assert demand_travel(t, cp) == pytest.approx(exact, rel=1e-11, abs=1e-13), t
    # up to the last breakpoint, OperatorController.travel's (from -0.3 m: unclipped);
    # then the last velocity, held
    assert demand_travel(4.0, cp) == pytest.approx(c.travel(-0.3) + 0.3, rel=1e-14)
    assert demand_travel(10.0, cp) == pytest.approx(0.5 + 0.05 * 6.0, rel=1e-14)


def test_monitor_update_on_a_known_sequence():
    """Left rectangles: what held at an instant holds until the next one."""
    from antiswing.metrics import monitor_update

    acc = np.zeros(N_METRICS)
    metrics_init(acc, 1.0, 0.0, 0.5, math.nan, math.nan, 5e-3)
    seq = [(0.0, 0.010, 0.0), (1.0, -0.030, 0.2), (1.5, 0.020, 0.5), (2.0, 0.0, 0.0),
           (3.0, 0.004, 0.1), (3.5, 0.0, 0.0)]
    for t, e, cut in seq:
        monitor_update(acc, t, e, cut)
    m = summarize(acc)
    assert m["load_tracking_max_mm"] == pytest.approx(30.0, rel=1e-14)
    e2 = 0.010 ** 2 * 1.0 + 0.030 ** 2 * 0.5 + 0.020 ** 2 * 0.5 + 0.0 + 0.004 ** 2 * 0.5
    assert m["load_tracking_rms_mm"] == pytest.approx(1e3 * math.sqrt(e2 / 3.5), rel=1e-14)
    assert m["limit_cut_time"] == pytest.approx(0.5 + 0.5 + 0.5, rel=1e-15)
    assert m["limit_cut_count"] == 2 and m["limit_cut_max"] == 0.5
    # without a monitor (every law but the operator's), the five are None
    empty = np.zeros(N_METRICS)
    metrics_init(empty, 1.0, 0.0, 0.5, math.nan, math.nan, 5e-3)
    metrics_update(empty, 0.0, 0.0, 0.0, 0.0, 0.0)
    for k in ("load_tracking_max_mm", "load_tracking_rms_mm", "limit_cut_time",
              "limit_cut_count", "limit_cut_max"):
        assert summarize(empty)[k] is None, k


def _into_the_end(**over):
    import tomllib
    from importlib import resources

    from antiswing.scenario import scenario_from_dict

    data = tomllib.loads((resources.files("antiswing.scenarios") / "operator-stop.toml")
                         .read_text(encoding="utf-8"))
    data["rail"]["target"] = 0.292  # the slow-down's end point chi - margin
    data["operator"] = [{"time": 0.0, "trolley_velocity": 0.0},
                        {"time": 0.3, "trolley_velocity": 0.3},
                        {"time": 4.0, "trolley_velocity": 0.3},
                        {"time": 4.2, "trolley_velocity": 0.0}]
    scen = scenario_from_dict(data)
    return scen.with_overrides(over) if over else scen


def _reference(res, cp):
    """The stick's reference at the recorded instants, from the recorded start, by the
    trapezoids of OperatorController.travel (numpy, not the kernel), clipped."""
    ctrl = res.scenario.make_controller()
    t = res.time
    tk, vk = ctrl.time, ctrl.trolley_velocity
    ref = np.empty_like(t)
    for i, tq in enumerate(t):
        ts = np.append(tk[tk < tq], tq)
        vs = np.interp(ts, tk, vk)
        ref[i] = float(np.sum(0.5 * (vs[1:] + vs[:-1]) * np.diff(ts))) if ts.size > 1 else 0.0
    end, x0 = 0.302 - ctrl.gains.rail_margin, res.state[0, 0]
    return np.clip(x0 + ref, min(-end, x0), max(end, x0))


def test_the_monitor_is_what_the_record_shows():
    """Sampled, ideal: the slow-down's time, count and largest cut, and the load's largest
    and RMS distance to the stick's reference, recomputed from the recorded rows (the
    telemetry's cut at the true state, which the ideal law saw): equal to rounding."""
    res = _into_the_end().simulate()
    m = res.metrics
    T = res.scenario.simulation.control_period
    cut = res.telemetry["slowdown_cut"]
    on = cut > 0.0
    assert m["limit_cut_count"] == int(on[0]) + int(np.sum(on[1:] & ~on[:-1]))
    assert m["limit_cut_count"] >= 1
    assert m["limit_cut_time"] == pytest.approx(T * np.sum(on[:-1]), rel=1e-12)
    assert m["limit_cut_max"] == pytest.approx(np.max(cut), rel=1e-15)
    # the slow-down acts from where sqrt(2 a (end - x)) < 0.3 m/s, ~0.15 m before the end,
    # until the trolley rests at the end: more than a second of the 4 s stick
    assert 1.0 < m["limit_cut_time"] < 4.0
    load = res.state[:, 0] + 0.8 * np.sin(res.state[:, 2])
    e = load - _reference(res, None)
    assert m["load_tracking_max_mm"] == pytest.approx(1e3 * np.max(np.abs(e)), rel=1e-12)
    rms = math.sqrt(float(np.sum(e[:-1] ** 2)) * T / (res.time[-1] - res.time[0]))
    assert m["load_tracking_rms_mm"] == pytest.approx(1e3 * rms, rel=1e-10)


def test_the_monitor_without_a_stick_and_in_other_laws():
    """A stick at zero and a load at rest: the load is on its reference (0 mm) and nothing
    cuts; with an initial swing theta0 the first instant alone is l sin(theta0) away.
    Every other law reports None."""
    still = _into_the_end(**{"operator": [{"time": 0.0, "trolley_velocity": 0.0}],
                             "rail.target": -0.3}).simulate(record=False).metrics
    assert still["load_tracking_max_mm"] == 0.0 and still["limit_cut_count"] == 0
    assert still["limit_cut_time"] == 0.0 and still["limit_cut_max"] == 0.0
    th0 = math.radians(3.0)
    swing = _into_the_end(**{"operator": [{"time": 0.0, "trolley_velocity": 0.0}],
                             "rail.target": -0.3, "initial.swing_deg": 3.0})
    assert swing.simulate(record=False).metrics["load_tracking_max_mm"] >= \
        1e3 * 0.8 * math.sin(th0) * (1 - 1e-12)
    pd = asw.simulate_scenario("exp1", "pd", record=False).metrics
    assert pd["load_tracking_max_mm"] is None and pd["limit_cut_count"] is None


def test_the_monitor_agrees_across_modes_and_paths():
    """Continuous mode (the compiled DOP853; the law continuous, the monitor at the fed
    points) against the sampled loop at 1 ms: the cut time within a few periods and the
    largest distance within 2 mm (the sampled hold is O(T)).  The batch path's
    accumulators equal the single runs' bit for bit, the monitor's slots included."""
    scen = _into_the_end(**{"simulation.control_period": 0.001})
    s = scen.simulate(record=False).metrics
    c = scen.with_overrides({"simulation.mode": "continuous"}).simulate(record=False).metrics
    assert c["limit_cut_count"] >= 1
    assert abs(c["limit_cut_time"] - s["limit_cut_time"]) < 0.02
    assert abs(c["load_tracking_max_mm"] - s["load_tracking_max_mm"]) < 2.0
    assert c["limit_cut_max"] == pytest.approx(s["limit_cut_max"], abs=0.01)
    for single in _batch_equals_singles(_into_the_end()):
        assert single.metrics["limit_cut_count"] >= 1


def test_the_monitor_on_a_hoisting_crane_uses_the_rope_now():
    """operator-stop lowering the load 0.8 -> 1.1 m: the monitor's load is x + l(t) sin
    theta with the rope of that instant (recomputed from the record)."""
    res = asw.simulate_scenario("operator-stop", overrides={
        "hoist.present": True, "hoist.target_length": 1.1, "simulation.t_final": 8.0})
    assert res.status == "ok"
    rope = res.telemetry["rope_length"]
    assert rope[-1] > 1.09
    load = res.state[:, 0] + rope * np.sin(res.state[:, 2])
    e = load - _reference(res, None)
    assert res.metrics["load_tracking_max_mm"] == pytest.approx(1e3 * np.max(np.abs(e)),
                                                                rel=1e-12)


@pytest.mark.parametrize("shaper", ["zv", "zvd"])
def test_the_load_lags_the_stick_by_the_shapers_mean_delay(shaper):
    """A known answer: at a steady stick speed v the shaped command runs sum_i A_i t_i
    (the shaper's mean delay) behind the raw demand, and a shaped cruise leaves the load
    without sway, so the load's largest distance to the stick's reference is v sum A_i t_i
    (frictionless crane, the velocity loop tracking).  Within 1 %: the loop's own lag and
    the pendulum's nonlinearity (ZV's peak swing is larger) are the rest."""
    import tomllib
    from importlib import resources

    from antiswing.scenario import scenario_from_dict

    v = 0.1
    d = tomllib.loads((resources.files("antiswing.scenarios") / "operator-stop.toml")
                      .read_text(encoding="utf-8"))
    d["operator"] = [{"time": 0.0, "trolley_velocity": 0.0},
                     {"time": 0.3, "trolley_velocity": v},
                     {"time": 5.0, "trolley_velocity": v},
                     {"time": 5.2, "trolley_velocity": 0.0}]
    d["friction"] = {"static": 0.0, "quadratic": 0.0}
    d["controller"]["operator"]["shaper"] = shaper
    d["rail"]["target"] = -0.3 + v * (0.15 + 4.7 + 0.1)
    d["simulation"]["t_final"] = 10.0
    scen = scenario_from_dict(d)
    amp, tim = shaper_impulses(shaper, scen.make_controller().model)
    m = scen.simulate(record=False).metrics
    assert m["load_tracking_max_mm"] == pytest.approx(1e3 * v * float(np.dot(amp, tim)),
                                                      rel=0.01)
    assert m["limit_cut_count"] == 0 and m["limit_cut_time"] == 0.0


def test_a_campaign_of_an_operator_scenario_runs_the_operator_by_default(tmp_path):
    """Without --controllers a campaign runs the paper's three laws, except on a scenario
    whose controller is the operator (a stick those laws ignore): the operator mode, whose
    rows carry the monitor's columns (the same numbers as the single run)."""
    import pyarrow.parquet as pq

    from antiswing.campaign import build_spec

    assert build_spec("exp1", n=2).controllers == ("adaptive", "active", "smc")
    assert build_spec("operator-stop", n=2).controllers == ("operator",)
    assert build_spec("operator-stop", n=2, controllers="smc").controllers == ("smc",)
    camp = asw.run_campaign("operator-stop", n=2, out=tmp_path / "c",
                            vary={"plant.rope_length": (0.7, 0.9)})
    table = pq.read_table(tmp_path / "c" / "results.parquet").to_pylist()
    assert [r["controller"] for r in table] == ["operator", "operator"]
    assert camp is not None
    for r in table:
        single = asw.simulate_scenario("operator-stop", record=False, overrides={
            "plant.rope_length": r["plant.rope_length"],
            "model.rope_length": 0.8}).metrics  # a campaign freezes the nominal model
        for k in ("load_tracking_max_mm", "load_tracking_rms_mm", "limit_cut_count",
                  "limit_cut_time", "limit_cut_max"):
            assert r[k] == single[k], k
