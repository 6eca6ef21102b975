"""The rail guard keeps |x| < chi in the digital loop, for any controller.

The stress design: randomised plants inside the guard's bounds, rail clearances
chi - x_f of 2-8 mm, control rates 100 Hz-1 kHz, force limits 21-60 N (the guard's
worst-case swing force with swing bounds of 25 deg and 90 deg/s is 16.2 N, so full braking
at 80 % of F_max can stop the trolley down to 20.3 N), encoder, a filtered-difference
velocity estimate with a stated error bound of 0.03 m/s, angle noise, jitter, drive delay
up to 3 ms, an initial swing, a swing kick, and deliberately aggressive gains for all
three laws.  Without the guard most of these runs leave the rail; with it none may, except
runs that the simulator flags as outside the guard's assumptions (a true swing or a
velocity error beyond its bound, or a start that is not recoverable under the bounds).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import antiswing as asw
from antiswing.engine import run_packed
from antiswing.guard import GP_A1, GP_A2, GP_CHI, GP_FB, GP_L, far_distance, pack_guard
from antiswing.metrics import summarize

N_RUNS = 1000
KINDS = ("adaptive", "active", "smc")


def stress_design(n: int, seed: int) -> list[dict]:
    """Scenario overrides of the stress design (one dict per run)."""
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(n):
        p_d = rng.uniform(0.3, 1.0)
        clearance = rng.uniform(2e-3, 8e-3)
        T = float(rng.choice([0.001, 0.002, 0.005, 0.01]))
        rows.append({
            "plant.trolley_mass": rng.uniform(5, 10),
            "plant.payload_mass": rng.uniform(0.5, 3),
            "plant.rope_length": rng.uniform(0.4, 1.5),
            "plant.pivot_damping": rng.uniform(0, 0.05),
            "friction.static": rng.uniform(0, 1.0),
            "friction.quadratic": rng.uniform(-1, 0),
            "rail.distance": p_d,
            "rail.limit": p_d / 2 + clearance,
            "rail.hard_stop": p_d / 2 + clearance + 0.5,
            "initial.swing_deg": rng.uniform(-5, 5),
            "simulation.control_period": T,
            "simulation.seed": int(rng.integers(2**62)),
            "drive.force_limit": rng.uniform(21, 60),
            "drive.delay": rng.uniform(0, 0.003),
            "guard.swing_bound_deg": 25.0,
            "guard.swing_rate_bound_deg_s": 90.0,
            "guard.velocity_error": 0.03,
            "sensors.encoder_resolution": rng.uniform(1e-6, 2e-5),
            "sensors.velocity_filter": rng.uniform(0.001, 0.01),
            "sensors.angle_noise_deg": rng.uniform(0, 0.05),
            "timing.jitter": rng.uniform(0, 0.2) * T,
            "disturbance": [{"time": float(rng.uniform(3, 8)),
                             "swing_deg": float(rng.choice([-1, 1]) * rng.uniform(2, 5))}],
            # a user's aggressive tuning of all three laws
            "controller.adaptive.k_p": 36.0 * rng.uniform(1, 3),
            "controller.smc.lambda_11": rng.uniform(0.9, 3.0),
            "controller.smc.k_s": rng.uniform(1.1, 3.0),
            "controller.active.k1": 8.1650 * rng.uniform(1, 5),
        })
    return rows


@pytest.fixture(scope="module")
def stress_results():
    base = asw.load_scenario("exp1")
    design = stress_design(N_RUNS, seed=20261213)
    out = {}
    for kind in KINDS:
        for guard in (False, True):
            runs = [base.with_overrides({**row, "guard.enabled": guard}).packed(kind)
                    for row in design]
            acc, status = run_packed(runs)
            out[kind, guard] = ([summarize(a) for a in acc], status)
    return out


@pytest.mark.parametrize("kind", KINDS)
def test_without_the_guard_most_stress_runs_leave_the_rail(stress_results, kind):
    metrics, status = stress_results[kind, False]
    violated = sum(m["violated"] for m in metrics)
    assert (status[:, 0] == 0).all()
    assert violated >= N_RUNS // 2, f"{kind}: only {violated} of {N_RUNS} violate"


@pytest.mark.parametrize("kind", KINDS)
def test_with_the_guard_no_run_inside_its_assumptions_leaves_the_rail(stress_results, kind):
    metrics, status = stress_results[kind, True]
    assert (status[:, 0] == 0).all()
    inside = [m for m in metrics if m["guard_assumptions_ok"]]
    outside = [m for m in metrics if not m["guard_assumptions_ok"]]
    # the zero-violation claim is made on at least 70 % of the runs (75-84 % measured) ...
    assert len(inside) >= 0.70 * N_RUNS
    assert sum(m["violated"] for m in inside) == 0
    assert all(m["max_abs_x"] < m["max_abs_x"] + m["upper_margin"] for m in inside)
    # ... and every other run is reported, with a reason, never silently counted as safe
    # (some of those do leave the rail: outside its assumptions the guard promises nothing)
    assert all(m["guard_violations"] for m in outside)


def test_plant_outside_the_guard_ranges_is_reported():
    s = asw.load_scenario("exp1", {"plant.payload_mass": 5.0, "guard.enabled": True,
                                   "drive.force_limit": 40.0})
    m = s.simulate("smc").metrics
    assert m["guard_assumptions_ok"] is False
    assert "plant outside the guard's parameter ranges" in m["guard_violations"]


def test_a_force_limit_that_cannot_stop_the_trolley_is_reported_and_fails_safe():
    # worst-case swing force with the default bounds is 8.8 N; 0.8 * 10 N < 8.8 N
    s = asw.load_scenario("exp1", {"guard.enabled": True, "drive.force_limit": 10.0,
                                   "friction.static": 0.0})
    m = s.simulate("adaptive").metrics
    assert m["guard_assumptions_ok"] is False
    assert "cannot stop" in m["guard_violations"]
    assert m["guard_failsafe_time"] == 0.0


def test_guard_is_free_far_from_the_rail():
    """A run that never comes near the rail is bit-identical with and without the guard."""
    over = {"rail.limit": 1.5, "rail.hard_stop": 2.0, "drive.force_limit": 40.0,
            "friction.static": 0.0, "sensors.encoder_resolution": 1e-5,
            "sensors.velocity_filter": 0.005}
    a = asw.load_scenario("exp1", over).simulate("adaptive")
    b = asw.load_scenario("exp1", {**over, "guard.enabled": True}).simulate("adaptive")
    assert b.metrics["guard_interventions"] == 0
    np.testing.assert_array_equal(a.state, b.state)
    np.testing.assert_array_equal(a.force, b.force)


def test_guard_never_changes_a_command_beyond_its_far_distance():
    """At every sample where the measured distance to each limit exceeds
    far_distance(measured speed), the guarded command equals the (clipped) command."""
    over = {"friction.static": 0.0, "drive.force_limit": 30.0, "guard.enabled": True,
            "sensors.encoder_resolution": 1e-5, "sensors.velocity_filter": 0.005,
            "simulation.control_period": 0.005}
    s = asw.load_scenario("exp1", over)
    r = s.simulate("adaptive")
    gp = s.packed_guard()
    tel = r.telemetry
    f_b = gp[GP_FB]
    clipped = np.clip(tel["command"], -f_b, f_b)
    changed = tel["guarded_command"] != clipped
    assert changed.any(), "the guard must act somewhere in this run (it overshoots unguarded)"
    chi = gp[GP_CHI]
    for k in np.flatnonzero(changed):
        x_m, v_m = tel["x_measured"][k], tel["xdot_measured"][k]
        far_up = chi - x_m > far_distance(gp, max(v_m, 0.0))
        far_down = chi + x_m > far_distance(gp, max(-v_m, 0.0))
        assert not (far_up and far_down), f"changed at sample {k} while far from both limits"


def test_far_distance_matches_the_braking_formula():
    """With no delays, exact velocities and no drive dynamics the window is one period:
    reach = v T + a1 T^2/2 + (v + a1 T)^2 / (2 a2) (+ encoder error)."""
    s = asw.load_scenario("exp1", {"guard.enabled": True, "drive.force_limit": 30.0})
    gp = pack_guard(s.guard, s.plant, s.drive, s.sensors, s.timing, s.rail,
                    s.simulation.control_period)
    T = s.simulation.control_period
    a1, a2 = gp[GP_A1], gp[GP_A2]
    assert gp[GP_L] == 0.0
    for v in (0.0, 0.05, 0.3):
        expected = v * T + 0.5 * a1 * T * T + (v + a1 * T) ** 2 / (2 * a2)
        assert math.isclose(far_distance(gp, v), expected, rel_tol=1e-12)


def test_guard_cli_flag_needs_a_force_limit(capsys):
    from antiswing.cli import main

    assert main(["simulate", "exp1", "--guard"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--guard-force-limit N [N]" in err[0]  # names the fix


# --- issue 11: the guard under attack -----------------------------------------------------

def _attack_run(scenario, mode, **cp_values):
    """A packed run of the adversarial law ``mode`` (antiswing.controllers.attack)."""
    import dataclasses

    from antiswing.controllers import attack
    from antiswing.controllers.base import BuiltinController

    cp = np.zeros(BuiltinController.N_CP)
    cp[attack.A_MODE] = mode
    for name, value in cp_values.items():
        cp[getattr(attack, "A_" + name.upper())] = value
    return dataclasses.replace(scenario.packed("pd"), law=attack.AttackLaw, cp=cp,
                               z0=np.zeros(2))


def _inside_bounds(m) -> bool:
    """No stated bound was left (the flags of bounds, not the guard's own failure flags)."""
    from antiswing.metrics import GUARD_FLAG_TEXT

    texts = {bit: text for bit, text in GUARD_FLAG_TEXT}
    found = m["guard_violations"] or ""
    return not any(texts[b] in found for b in (1, 2, 4, 8, 16, 32, 256) if b in texts)


def test_pipeline_starts_at_the_jittered_measurement_instant():
    """(1) A PD law pushing to a target just short of chi at 100 Hz, jitter up to 99 % of
    the period, measurement delay 0-2 periods, exact velocities: while every stated bound
    holds, no run leaves the rail and flag 64 ('no safe command after the start') is
    never raised.  The old reach started the pipeline at the nominal instant kT - n_s T
    and credited braking commands for time before the measurement: 64 was raised in most
    of these runs."""
    base = asw.load_scenario("exp1")
    rng = np.random.default_rng(11)
    runs = []
    for _ in range(60):
        runs.append(base.with_overrides({
            "guard.enabled": True, "drive.force_limit": float(rng.uniform(20, 40)),
            "friction.static": 0.0, "friction.quadratic": 0.0,
            "simulation.control_period": 0.01, "simulation.t_final": 3.0,
            "timing.jitter": 0.0099 * rng.uniform(0.5, 1),
            "sensors.delay": 0.01 * int(rng.integers(0, 3)),
            "rail.distance": 0.602, "rail.limit": 0.302,
            "controller.pd.k_p": float(rng.uniform(50, 2000)),
            "controller.pd.k_d": float(rng.uniform(0, 50)),
            "simulation.seed": int(rng.integers(2**40)),
            "guard.swing_bound_deg": 25.0, "guard.swing_rate_bound_deg_s": 120.0,
        }).packed("pd"))
    acc, status = run_packed(runs)
    metrics = [summarize(a) for a in acc]
    inside = [m for m in metrics if _inside_bounds(m)]
    assert len(inside) >= 30
    assert not any(m["violated"] for m in inside)
    assert not any("no safe command" in (m["guard_violations"] or "") for m in inside)


def test_pipeline_reach_matches_an_independent_integration():
    """(1) The reach credits each queued command only for the time it acts after the
    measurement instant: against a fine forward integration of the worst-case bound
    (largest acceleration for each command's force over its exact interval), the guard's
    reach agrees to the reference integration's O(dt) error."""
    from antiswing.guard import (
        GP_DMAX,
        GP_M_HI,
        GP_M_LO,
        GP_NS,
        GP_T,
        N_GUARD_WORK,
        _record,
        guard_margin,
    )

    s = asw.load_scenario("exp1", {"guard.enabled": True, "drive.force_limit": 30.0,
                                   "simulation.control_period": 0.01, "timing.jitter": 0.009,
                                   "sensors.delay": 0.01, "drive.delay": 0.004})
    gp = s.packed_guard()
    T = gp[GP_T]
    assert gp[GP_NS] == 1.0
    rng = np.random.default_rng(5)
    for _ in range(20):
        k = 6
        jit = rng.uniform(0, 0.009, k + 1)
        times = np.arange(k + 1) * T + jit
        forces = rng.choice([-30.0, 30.0, 5.0], k)
        gw = np.zeros(N_GUARD_WORK)
        for r in range(k):
            _record(gw, forces[r], times[r])
        t = times[k]
        cand = float(rng.choice([-30.0, 0.0, 12.0]))
        v0 = 0.05
        reach = gp[GP_CHI] - guard_margin(0.0, v0, cand, t, gp, gw, 1.0, 1.0)

        def acc_bound(f):
            num = f + gp[GP_DMAX]
            return num / gp[GP_M_LO] if num > 0 else num / gp[GP_M_HI]

        # independent: from the measurement instant (sample k - 1), each command from its
        # effect instant s_r + D_a, the candidate until the latest next effect, then a2
        d_a = 0.004
        effect = np.append(times + d_a, (k + 1) * T + 0.009 + d_a)
        fs = np.append(forces, cand)
        dt = 1e-6
        x, v, tau = 0.0, v0, times[k - 1]
        while tau < effect[-1]:
            i = np.searchsorted(effect, tau, side="right") - 1
            a = acc_bound(fs[i])
            v_new = max(v + a * dt, 0.0)
            x += 0.5 * (v + v_new) * dt
            v = v_new
            tau += dt
        ref = x + v * v / (2 * gp[GP_A2])
        # the reference misplaces each of ~8 switches by <= dt (1 us) at <= 2 m/s^2 of
        # difference in acceleration and <= 1 m/s: <= 8 * (1 m/s) * 1e-6 s * 0.1 s ~ 1e-6 m
        assert abs(reach - ref) < 2e-6


def test_guard_gravity_comes_from_its_range():
    """(2) The swing-force bound uses the top of guard.gravity, and a plant whose gravity
    lies outside that range is flagged like any other range."""
    from antiswing.guard import GP_DMAX

    over = {"guard.enabled": True, "drive.force_limit": 40.0, "plant.gravity": 10.5}
    m = asw.load_scenario("exp1", over).simulate("smc", record=False).metrics
    assert m["guard_assumptions_ok"] is False
    assert "plant outside the guard's parameter ranges" in m["guard_violations"]
    s = asw.load_scenario("exp1", {**over, "guard.gravity": [9.7, 10.5]})
    g = s.guard
    th_b, w_b = math.radians(g.swing_bound_deg), math.radians(g.swing_rate_bound_deg_s)
    d_max = (g.pivot_damping_max / g.rope_length[0] * w_b
             + g.payload_mass[1] * g.rope_length[1] * w_b ** 2 * math.sin(th_b)
             + g.payload_mass[1] * 10.5 * math.sin(th_b) * math.cos(th_b))
    assert math.isclose(s.packed_guard()[GP_DMAX], d_max, rel_tol=1e-12)
    assert s.simulate("smc", record=False).metrics["guard_assumptions_ok"] is True


def test_the_start_is_judged_by_the_guard():
    """(3) At 10 Hz with jitter up to 99 ms the first sample comes up to 99 ms after the
    start, with 0 N applied until then; a trolley 1 mm from -chi with a -14 deg swing
    (inside the 15 deg bound) is carried over -chi before it.  Every run that leaves the
    rail is flagged 'start not recoverable' (before, they were counted inside the
    guard's assumptions), and runs that do not are not flagged."""
    base = asw.load_scenario("exp1", {
        "guard.enabled": True, "drive.force_limit": 40.0, "friction.static": 0.0,
        "friction.quadratic": 0.0, "simulation.control_period": 0.1,
        "simulation.t_final": 1.0, "timing.jitter": 0.099, "initial.swing_deg": -14.0,
        "rail.distance": 0.6, "rail.limit": 0.301, "controller.pd.k_p": 1.0})
    runs = [base.with_overrides({"simulation.seed": seed}).packed("pd") for seed in range(40)]
    acc, _ = run_packed(runs)
    metrics = [summarize(a) for a in acc]
    violated = [m for m in metrics if m["violated"]]
    assert 5 <= len(violated) < len(metrics)
    for m in violated:
        assert m["guard_assumptions_ok"] is False
        assert "start not recoverable" in m["guard_violations"]


def test_swing_bounds_are_checked_at_every_integration_node():
    """(4) At 10 Hz with 20 substeps the swing peaks between samples; a bound between the
    largest sampled |theta| and the largest |theta| at the integration nodes (what the
    metrics see) must be flagged."""
    over = {"guard.enabled": True, "drive.force_limit": 40.0,
            "simulation.control_period": 0.1, "simulation.substeps": 20,
            "simulation.t_final": 4.0, "initial.swing_deg": 0.0,
            "guard.swing_rate_bound_deg_s": 500.0, "guard.swing_bound_deg": 30.0}
    r = asw.load_scenario("exp1", over).simulate("pd")
    sampled = float(np.max(np.abs(np.degrees(r.state[:, 2]))))
    nodes = r.metrics["max_abs_theta_deg"]
    assert nodes - sampled > 1e-3, (nodes, sampled)  # far above rounding (1e-12 deg)
    bound = 0.5 * (nodes + sampled)
    m = asw.load_scenario("exp1", {**over, "guard.swing_bound_deg": bound}).simulate(
        "pd", record=False).metrics
    assert "true swing exceeded swing_bound_deg" in m["guard_violations"]


def test_failsafe_never_pushes_towards_the_nearer_limit():
    """(5) The fail-safe command is <= 0 for x_m > 0 and >= 0 for x_m < 0 on a grid of
    measured states, and in a run whose fail-safe latches (measured swing beyond a
    3 deg bound) with a 20 ms measurement delay, every fail-safe output points inwards."""
    from antiswing.guard import failsafe_force

    s = asw.load_scenario("exp1", {"guard.enabled": True, "drive.force_limit": 30.0,
                                   "guard.swing_bound_deg": 3.0, "sensors.delay": 0.02,
                                   "friction.static": 0.0})
    gp = s.packed_guard()
    for x in np.linspace(-0.31, 0.31, 63):
        for v in np.linspace(-1, 1, 41):
            f = failsafe_force(x, v, gp)
            assert abs(f) <= gp[GP_FB]
            assert f * x <= 0.0
    r = s.simulate("adaptive")
    t_fs = r.metrics["guard_failsafe_time"]
    assert t_fs is not None
    tel = r.telemetry
    after = r.time >= t_fs
    assert after.sum() > 100
    assert np.all(tel["guarded_command"][after] * tel["x_measured"][after] <= 0.0)
    assert not r.metrics["violated"]


def test_rk4_substeps_follow_the_stability_bound():
    """(6) With stiff friction (f_r0 = 486 N, eps = 1.9 mm/s) at 100 Hz, one RK4 step is
    outside the stability region (T f_r0 / (eps M) = 366 > 2.785); the engine substeps
    to T * rate <= 2 on its own and agrees with a 4x finer integration; a plant that
    would need more than 1000 substeps is refused with one line; the paper's scenarios
    need none."""
    from antiswing.dynamics import stable_substeps, stiffest_rate
    from antiswing.errors import InputError

    over = {"friction.static": 486.0, "friction.smoothing": 0.0019,
            "simulation.control_period": 0.01, "simulation.t_final": 3.0}
    s = asw.load_scenario("exp1", over)
    pr = s.packed("smc")
    rate = stiffest_rate(pr.p)
    assert math.isclose(rate, 486.0 / (0.0019 * s.plant.trolley_mass), rel_tol=1e-12)
    assert pr.substeps == math.ceil(0.01 * rate / 2.0)
    a = s.simulate("smc", record=False).metrics
    b = s.with_overrides({"simulation.substeps": 4 * pr.substeps}).simulate(
        "smc", record=False).metrics
    assert abs(a["max_x"] - b["max_x"]) < 1e-6
    assert abs(a["final_error"] - b["final_error"]) < 1e-6
    with pytest.raises(InputError) as err:
        stable_substeps(pr.p, 1.0, 1)
    assert "\n" not in str(err.value) and "friction.static" in str(err.value)
    for name in ("exp1", "exp2-case1", "exp2-case2", "exp2-case3"):
        for kind in ("adaptive", "smc", "active"):
            sc = asw.load_scenario(name)
            assert sc.packed(kind).substeps == sc.simulation.substeps == 1


def test_guard_works_for_a_python_controller():
    """(7) A Python Controller subclass behind the guard, with jitter, drive delay,
    measurement delay, an encoder and a velocity filter: bit-identical to the same law
    compiled (the adversarial constant push of antiswing.controllers.attack), and it
    does not leave the rail."""
    from antiswing.controllers.attack import MODE_CONSTANT
    from antiswing.controllers.base import Controller
    from antiswing.metrics import N_METRICS, metrics_init
    from antiswing.params import P_l

    class Push(Controller):
        name = "push"

        def law(self, t, state, internal):
            return 30.0, np.zeros(0)

    over = {"guard.enabled": True, "drive.force_limit": 30.0, "friction.static": 0.0,
            "simulation.t_final": 3.0, "simulation.control_period": 0.005,
            "timing.jitter": 0.002, "drive.delay": 0.003, "sensors.delay": 0.005,
            "sensors.encoder_resolution": 1e-5, "sensors.velocity_filter": 0.005,
            "guard.velocity_error": 0.05}
    s = asw.load_scenario("exp1", over)
    r = s.simulate(controller=Push())
    assert r.metrics["guard_interventions"] > 0
    assert not r.metrics["violated"]
    pr = _attack_run(s, MODE_CONSTANT, bias=30.0)
    n = pr.n_periods + 1
    t_out, s_out, f_out = np.zeros(n), np.zeros((n, 4)), np.zeros(n)
    acc = np.zeros(N_METRICS)
    metrics_init(acc, pr.chi, pr.x_f, pr.p[P_l], pr.release, pr.quiet,
                     pr.sway_band)
    status = pr.law.loops().run_sampled(
        pr.p, pr.cp, pr.z0.copy(), pr.s0, pr.T, pr.substeps, pr.n_periods, pr.stop,
        pr.max_swing, pr.kick_period, pr.kick_rate, pr.dg, pr.rng.copy(), pr.gp, True, t_out,
        s_out, f_out, np.zeros((n, 9)), np.zeros((n, 6)), acc)
    assert status[0] == 0
    np.testing.assert_array_equal(r.time, t_out)
    np.testing.assert_array_equal(r.state, s_out)
    np.testing.assert_array_equal(r.force, f_out)
    np.testing.assert_array_equal(r.info["accumulator"], acc)


def test_adversarial_harness_small():
    """The small version of bench/bench_guard_attack.py: for every adversarial family,
    random attacks at the ends of the guard's ranges (plants, lowest force limits,
    10 Hz-1 kHz, jitter, delays, coarse encoders, kicks, starts near -chi and at the
    swing bound) and one round of local search around the smallest margins.  Inside the
    stated bounds no run leaves the rail, and neither flag 64 nor 128 is raised; without
    the guard, most constant pushes leave it (the attacks bite)."""
    import dataclasses

    from antiswing.controllers.attack import FAMILIES, N_GENES, pack_attack
    from antiswing.guard import guard_off
    from antiswing.metrics import M_CHI, M_G_FLAGS, M_MAX_ABS_X, M_VIOLATED

    bound_flags = 1 | 2 | 4 | 8 | 16 | 32 | 256 | 512
    base = asw.load_scenario("exp1")
    rng = np.random.default_rng(20261215)
    inside_total = 0
    for family in FAMILIES:
        genes = rng.random((24, N_GENES))
        for round_ in range(2):
            runs = [pack_attack(base, family, g) for g in genes]
            acc, status = run_packed(runs)
            flags = acc[:, M_G_FLAGS].astype(np.int64)
            inside = (flags & bound_flags) == 0
            inside_total += int(inside.sum())
            assert not (inside & (acc[:, M_VIOLATED] != 0)).any(), family
            assert not (inside & ((flags & (64 | 128)) != 0)).any(), family
            if round_ == 0 and inside.any():
                margin = np.where(inside, acc[:, M_CHI] - acc[:, M_MAX_ABS_X], np.inf)
                worst = genes[np.argsort(margin)[:4]]
                genes = np.clip(np.repeat(worst, 6, axis=0)
                                + 0.05 * rng.standard_normal((24, N_GENES)), 0, 1)
    # about 45 % of the attacks stay inside the stated bounds (the bench: 39-48 % per family)
    assert inside_total >= 150
    push = [pack_attack(base, "constant-push", g) for g in rng.random((40, N_GENES))]
    acc, _ = run_packed([dataclasses.replace(r, gp=guard_off()) for r in push])
    assert (acc[:, M_VIOLATED] != 0).sum() >= 30
