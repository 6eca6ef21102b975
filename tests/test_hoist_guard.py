"""The rail guard on the hoisting crane (docs/GUARD.md, "A moving rope").

The argument: with the rope moving, the trolley obeys the fixed-rope equation (28) with l
varying and one more term, ``(M + m s^2) xddot = F - F_r + D(l) - m s lddot`` (the
Coriolis terms of (H1) and (H3) cancel); so the guard holds with the rope within
``guard.rope_length`` and ``|lddot| <= guard.hoist_acceleration``, the swing force bound
grown by ``m_hi sin(theta_b) a_h``.  Tests: that identity on the plant's own equations,
the packed bound, the locked hoist equal to the fixed rope bit for bit with the guard, an
attacking law that never crosses chi over a grid of hoist moves at the edges (and crosses
without the guard), and the run-time checks that flag a rope outside its declared range
or acceleration."""

from __future__ import annotations

import math

import numpy as np
import pytest

from antiswing.controllers.attack import AttackController
from antiswing.controllers.base import BuiltinController
from antiswing.dynamics import friction_force_c
from antiswing.guard import (
    DEFAULT_HOIST_ACCELERATION,
    GP_AH,
    GP_DMAX,
    GP_HOIST,
    GP_L_HI,
    GP_L_LO,
    pack_guard,
)
from antiswing.hoist import hoist_accelerations_c, hoist_constants, pack_hoist
from antiswing.params import P_EPS, P_FR0, P_KR, P_M, P_d, P_g, P_m, pack_plant
from antiswing.scenario import load_scenario, scenario_from_dict

CHI = 0.302  # transport-lower's rail limit [m]


def _without_hoist(scn):
    data = scn.to_dict()
    del data["hoist"]
    return scenario_from_dict(data)


def _push(force):
    """The adversarial constant push towards +chi (antiswing.controllers.attack)."""
    cp = np.zeros(BuiltinController.N_CP)
    cp[2] = force  # A_BIAS of MODE_CONSTANT (mode 0)
    return AttackController(cp)


def test_trolley_equation_with_a_moving_rope_is_the_fixed_one_plus_m_s_lddot():
    """At random states (any ldot) and inputs, the plant's (H4)-(H6) satisfy
    ``(M + m s^2) xddot = F - F_r + (d/l) c thetadot + m l s thetadot^2 + m g s c
    - m s lddot`` to rounding (1e-11 of the largest term): ldot enters only through
    lddot, which is the argument's one new term."""
    scn = load_scenario("transport-lower", {"plant.pivot_damping": 0.03})
    p = pack_plant(scn.plant, scn.friction)
    c = hoist_constants(p, pack_hoist(scn.hoist))
    M, m, g, d = p[P_M], p[P_m], p[P_g], p[P_d]
    rng = np.random.default_rng(4)
    for _ in range(500):
        x, xd, th, thd = rng.uniform(-0.3, 0.3), rng.uniform(-1, 1), rng.uniform(-0.5, 0.5), \
            rng.uniform(-2, 2)
        l, ld = rng.uniform(0.2, 1.5), rng.uniform(-1.5, 1.5)
        F, F_l = rng.uniform(-50, 50), rng.uniform(-30, 30)
        xdd, thdd, ldd = hoist_accelerations_c(x, xd, th, thd, l, ld, F, F_l, c)
        s, co = math.sin(th), math.cos(th)
        f_r = friction_force_c(xd, p[P_FR0], p[P_KR], 1.0 / p[P_EPS])
        terms = (F, f_r, d / l * co * thd, m * l * s * thd ** 2, m * g * s * co, m * s * ldd)
        rhs = F - f_r + terms[2] + terms[3] + terms[4] - terms[5]
        lhs = (M + m * s * s) * xdd
        assert abs(lhs - rhs) <= 1e-11 * max(abs(v) for v in terms) + 1e-12


@pytest.mark.parametrize("a_h", [None, 3.5])
def test_packed_guard_adds_the_moving_ropes_term(a_h):
    """On the hoisting crane the swing force bound is the fixed rope's plus exactly
    ``m_hi sin(theta_b) a_h`` (a_h = guard.hoist_acceleration, default 2 m/s^2), and
    the rope's range and bound are packed for the run-time checks; a locked hoist (its
    rope cannot accelerate) packs the fixed rope's numbers."""
    over = {"guard.enabled": True, "drive.force_limit": 40.0}
    if a_h is not None:
        over["guard.hoist_acceleration"] = a_h
    scn = load_scenario("transport-lower", over)
    args = (scn.guard, scn.plant, scn.drive, scn.sensors, scn.timing, scn.rail, 1e-3)
    fixed = pack_guard(*args)
    moving = pack_guard(*args, hoist=scn.hoist)
    locked = pack_guard(*args, hoist=scn.hoist.model_copy(update={"locked": True}))
    a = DEFAULT_HOIST_ACCELERATION if a_h is None else a_h
    m_hi = scn.guard.payload_mass[1]
    extra = m_hi * math.sin(math.radians(scn.guard.swing_bound_deg)) * a
    assert moving[GP_DMAX] - fixed[GP_DMAX] == pytest.approx(extra, rel=1e-12)
    assert moving[GP_HOIST] == 1.0 and moving[GP_AH] == a
    assert (moving[GP_L_LO], moving[GP_L_HI]) == scn.guard.rope_length
    assert locked[GP_DMAX] == fixed[GP_DMAX] and locked[GP_AH] == 0.0
    assert fixed[GP_HOIST] == 0.0


def test_locked_hoist_guarded_digital_run_equals_the_fixed_rope_bit_for_bit():
    """Guard, encoder, jitter, drive delay and lag: the locked hoisting run is the fixed
    rope's, guard decisions and metrics included; the constant push makes the guard act."""
    over = {"guard.enabled": True, "drive.force_limit": 30.0, "drive.delay": 0.002,
            "drive.lag": 0.003, "sensors.encoder_resolution": 1e-5, "timing.jitter": 3e-4,
            "simulation.seed": 5, "simulation.t_final": 3.0, "hoist.locked": True}
    scn = load_scenario("transport-lower", over)
    a = scn.simulate(controller=_push(8.0))
    b = _without_hoist(scn).simulate(controller=_push(8.0))
    assert np.array_equal(a.time, b.time) and np.array_equal(a.state, b.state)
    assert np.array_equal(a.force, b.force) and a.metrics == b.metrics
    for name, col in b.telemetry.items():
        assert np.array_equal(a.telemetry[name], col, equal_nan=True), name
    assert a.metrics["guard_interventions"] > 100


def _move(l0, l1, speed, accel, t_start):
    """``[[operator]]`` hoist speed demand: one trapezoidal move from l0 to l1 starting at
    t_start [s] (the hoist position loop follows it)."""
    dist = abs(l1 - l0)
    t_a = speed / accel
    if accel * t_a * t_a >= dist:
        t_a = math.sqrt(dist / accel)
        speed = accel * t_a
        t_c = 0.0
    else:
        t_c = (dist - accel * t_a * t_a) / speed
    v = speed if l1 > l0 else -speed
    times = [t_start, t_start + t_a, t_start + t_a + t_c, t_start + 2 * t_a + t_c]
    vels = [0.0, v, v, 0.0]
    if t_c == 0.0:
        del times[2], vels[2]
    return [{"time": t, "trolley_velocity": 0.0, "hoist_velocity": w}
            for t, w in zip(times, vels, strict=True)]


#: Hoist moves at the edges: lowering from the short end to the long end and lifting back,
#: slow and at 1 m/s with 1.8 m/s^2, from the start or timed to the trolley's arrival at
#: the rail (the 6 N push brings the trolley within 5 cm of chi at 2.3 s, where the guard
#: first acts: the move's acceleration phase then overlaps the guard's braking).
GRID = [(l0, l1, v, a, ts) for l0, l1 in ((0.4, 1.5), (1.5, 0.4))
        for v, a in ((0.25, 1.0), (1.0, 1.8)) for ts in (0.0, 2.1)]


@pytest.mark.parametrize("l0, l1, speed, accel, t_start", GRID)
def test_attacking_law_never_crosses_chi_with_the_guard(l0, l1, speed, accel, t_start):
    """A constant 6 N push towards +chi on transport-lower (1 kHz, encoder 10 um, jitter,
    a 40 N drive) while the rope moves over its whole range: with the guard, every stated
    bound holds (the rope within [0.38, 1.52] m, |lddot| <= 4 m/s^2, the swing within 25
    deg and 120 deg/s) and the trolley never reaches chi (chi - max|x| > 0, the guard
    acting); without it, the same push leaves the rail.  (A 10 N push while lifting swings
    the payload beyond 25 deg: such runs are flagged, not counted.)"""
    over = {"drive.force_limit": 40.0, "sensors.encoder_resolution": 1e-5,
            "timing.jitter": 2e-4, "simulation.t_final": 8.0,
            "plant.rope_length": l0, "hoist.initial_length": l0, "hoist.target_length": l0,
            "hoist.min_length": 0.3, "hoist.max_length": 1.6,
            "operator": _move(l0, l1, speed, accel, t_start),
            "guard.rope_length": [0.38, 1.52], "guard.hoist_acceleration": 4.0,
            "guard.swing_bound_deg": 25.0, "guard.swing_rate_bound_deg_s": 120.0}
    guarded = load_scenario("transport-lower", {**over, "guard.enabled": True}).simulate(
        controller=_push(6.0), record=True)
    m = guarded.metrics
    assert m["guard_assumptions_ok"], m["guard_violations"]
    assert guarded.status == "ok"
    assert CHI - max(m["max_x"], -m["min_x"]) > 0.0
    assert m["guard_interventions"] > 0
    assert abs(guarded.telemetry["rope_length"][-1] - l1) < 0.02  # the rope did move
    free = load_scenario("transport-lower", over).simulate(controller=_push(6.0),
                                                           record=False)
    assert free.metrics["max_x"] > CHI


def test_rope_outside_its_declared_range_is_flagged():
    """transport-lower lowers to 0.9 m: declared [0.4, 0.8] the run is flagged (1024,
    outside the assumptions); declared [0.35, 1.0] it is not."""
    base = {"guard.enabled": True, "drive.force_limit": 40.0, "simulation.t_final": 4.0}
    bad = load_scenario("transport-lower", {**base, "guard.rope_length": [0.35, 0.8]}
                        ).simulate(record=False).metrics
    ok = load_scenario("transport-lower", {**base, "guard.rope_length": [0.35, 1.0]}
                       ).simulate(record=False).metrics
    assert not bad["guard_assumptions_ok"]
    assert "rope length left guard.rope_length" in bad["guard_violations"]
    assert ok["guard_assumptions_ok"] and not ok["guard_violations"]


def test_rope_acceleration_above_its_bound_is_flagged():
    """The hoist reference accelerates at 1 m/s^2: a declared bound of 0.5 m/s^2 is
    flagged (2048), the default 2 m/s^2 is not."""
    base = {"guard.enabled": True, "drive.force_limit": 40.0, "simulation.t_final": 4.0}
    bad = load_scenario("transport-lower", {**base, "guard.hoist_acceleration": 0.5}
                        ).simulate(record=False).metrics
    ok = load_scenario("transport-lower", base).simulate(record=False).metrics
    assert "rope acceleration exceeded guard.hoist_acceleration" in bad["guard_violations"]
    assert not bad["guard_assumptions_ok"]
    assert ok["guard_assumptions_ok"]


def test_bad_hoist_acceleration_bound_is_one_line():
    from antiswing.errors import InputError

    with pytest.raises(InputError) as exc:
        load_scenario("transport-lower", {"guard.hoist_acceleration": -1.0})
    msg = str(exc.value)
    assert "guard.hoist_acceleration = -1.0: must be greater than or equal to 0" in msg
    assert "\n" not in msg


def test_guard_holds_with_the_hoists_own_digital_effects():
    """The argument reads nothing of the hoist drive or encoder (they act on the trolley
    only through the rope's acceleration, which is checked): a 20 ms hoist lag, a 5 ms
    hoist delay and a 0.1 mm hoist encoder (noise 0.05 mm) during a fast lowering timed
    to the trolley's arrival leave the guard's bounds and chi intact."""
    l0, l1 = 0.4, 1.5
    over = {"drive.force_limit": 40.0, "sensors.encoder_resolution": 1e-5,
            "timing.jitter": 2e-4, "simulation.t_final": 6.0, "simulation.seed": 9,
            "plant.rope_length": l0, "hoist.initial_length": l0, "hoist.target_length": l0,
            "hoist.min_length": 0.3, "hoist.max_length": 1.6, "hoist.drive_lag": 0.02,
            "hoist.drive_delay": 0.005, "hoist.encoder_resolution": 1e-4,
            "hoist.encoder_noise": 5e-5, "operator": _move(l0, l1, 1.0, 1.8, 2.1),
            "guard.rope_length": [0.38, 1.52], "guard.hoist_acceleration": 4.0,
            "guard.swing_bound_deg": 25.0, "guard.swing_rate_bound_deg_s": 120.0,
            "guard.enabled": True}
    r = load_scenario("transport-lower", over).simulate(controller=_push(6.0))
    m = r.metrics
    assert m["guard_assumptions_ok"], m["guard_violations"]
    assert CHI - max(m["max_x"], -m["min_x"]) > 0.0 and m["guard_interventions"] > 0
    assert abs(r.telemetry["rope_length"][-1] - l1) < 0.02
    err = np.abs(r.telemetry["rope_length_measured"] - r.telemetry["rope_length"])
    assert np.max(err) > 5e-5  # the encoder's noise and counts acted
