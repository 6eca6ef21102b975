"""The guard's model-based velocity observer (docs/GUARD.md, "The observer").

The observer bounds the velocity at the measurement instant from the encoder positions
and the forces the guard applied (:func:`antiswing.guard._velocity_bound`).  Pinned here:

* soundness along simulated runs at the ends of the guard's plant ranges: at every sample
  the true velocity lies inside the observer's bounds, and those bounds lie within the
  a-priori error bound derived from the encoder, the ranges and the timing
  (:func:`antiswing.guard.observer_error_bound`);
* tightness: for a trajectory that meets the argument's bounds with equality (largest
  acceleration, the encoder error at its extremes) the upper bound equals the true
  velocity, so any smaller bound would be wrong;
* what it is for: with an encoder of 1e-5 m and a 5 ms velocity filter, a target 5 mm
  short of chi is reached within 2 mm (13 mm short without the observer).
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

import antiswing as asw
from antiswing.controllers import attack
from antiswing.controllers.attack import AttackLaw
from antiswing.controllers.base import BuiltinController
from antiswing.guard import (
    GP_A1,
    GP_EX,
    GP_NBACK,
    GP_NS,
    GP_OBS,
    GP_OBS_N,
    GP_T,
    GW_HIST_MAX,
    GW_Y0,
    N_GUARD_WORK,
    _acceleration_bound,
    _record,
    _velocity_bound,
    acceleration_width,
    guard_filter,
    observer_error_bound,
)
from antiswing.metrics import M_G_FLAGS, N_METRICS, metrics_init
from antiswing.params import P_l

#: flags under which the observer's assumptions (ranges, swing bounds) hold
OBS_FLAGS = 1 | 4 | 8


def _grid():
    """Deterministic design: every end of the guard's plant ranges (M, m, l, d, g) with
    and without friction, and four digital loops (jitter, measurement and drive delay)."""
    loops = [
        {},
        {"timing.jitter": 0.0009},
        {"sensors.delay": 0.002, "drive.delay": 0.0015},
        {"timing.jitter": 0.0005, "sensors.delay": 0.001, "drive.delay": 0.003},
    ]
    rows = []
    for n, (M, m, l_, d, g, fric) in enumerate(itertools.product(
            (4.0, 12.0), (0.5, 3.0), (0.4, 1.5), (0.0, 0.05), (9.8, 9.81), (0.0, 4.4))):
        rows.append({
            "plant.trolley_mass": M, "plant.payload_mass": m, "plant.rope_length": l_,
            "plant.pivot_damping": d, "plant.gravity": g,
            "friction.static": fric, "friction.quadratic": -0.5 if fric else 0.0,
            **loops[n % len(loops)], "simulation.seed": n,
            "family": ("random", "bang-bang", "pump-sine", "stiff-target")[(n // 4) % 4],
        })
    return rows


def _attack(base, row):
    """The packed run of ``row``: an adversarial law (large, fast-changing forces, swing
    pumping or a stiff push beyond the rail) behind the guard, 1 kHz, 1e-5 m encoder,
    5 ms velocity filter, 30 N."""
    family = row["family"]
    over = {k: v for k, v in row.items() if k != "family"}
    s = base.with_overrides({
        **over, "guard.enabled": True, "drive.force_limit": 30.0,
        "sensors.encoder_resolution": 1e-5, "sensors.velocity_filter": 0.005,
        "simulation.t_final": 3.0, "initial.position": -0.25,
        "guard.swing_bound_deg": 25.0, "guard.swing_rate_bound_deg_s": 120.0})
    cp = np.zeros(BuiltinController.N_CP)
    cp[attack.A_MODE] = attack.FAMILIES[family]
    cp[attack.A_AMP] = 30.0
    cp[attack.A_PER] = s.simulation.control_period
    if family == "bang-bang":
        cp[attack.A_PER] = 0.04
    elif family == "pump-sine":
        cp[attack.A_PER] = 2 * np.pi * np.sqrt(s.plant.rope_length / s.plant.gravity)
        cp[attack.A_BIAS] = 8.0
    elif family == "stiff-target":
        cp[attack.A_AMP] = 400.0
        cp[attack.A_KD] = 20.0
        cp[attack.A_LEVEL] = s.rail.limit + 0.1
    cp[attack.A_SEED] = row["simulation.seed"]
    pr = dataclasses.replace(s.packed("pd"), law=AttackLaw, cp=cp, z0=np.zeros(2))
    return s, pr


def _record_run(pr):
    n = pr.n_periods + 1
    t_out, s_out, f_out = np.zeros(n), np.zeros((n, 4)), np.zeros(n)
    dig = np.zeros((n, 6))
    acc = np.zeros(N_METRICS)
    metrics_init(acc, pr.chi, pr.x_f, pr.p[P_l], pr.release, pr.quiet,
                     pr.sway_band)
    status = pr.law.loops().run_sampled(
        pr.p, pr.cp, pr.z0.copy(), pr.s0, pr.T, pr.substeps, pr.n_periods, pr.stop,
        pr.max_swing, pr.kick_period, pr.kick_rate, pr.dg, pr.rng.copy(), pr.gp, True, t_out,
        s_out, f_out, np.zeros((n, 9)), dig, acc)
    rows = int(status[2])
    return t_out[:rows], s_out[:rows], dig[:rows], acc


def _replay(pr, t, dig):
    """Replay the guard on the recorded samples; returns its outputs and, per sample, the
    observer's (upper bound on v, upper bound on -v) at the measurement instant."""
    gp = pr.gp
    gw = np.zeros(N_GUARD_WORK)
    acc = np.zeros(N_METRICS)
    metrics_init(acc, pr.chi, pr.x_f, pr.p[P_l], pr.release, pr.quiet,
                     pr.sway_band)
    n_s = int(gp[GP_NS])
    out = np.empty(len(t))
    bounds = np.empty((len(t), 2))
    for k in range(len(t)):
        x_m = dig[k, 1]
        gw[GW_Y0 + max(k - n_s, 0) % GW_HIST_MAX] = x_m  # as guard_filter keeps it
        bounds[k] = (_velocity_bound(1.0, t[k], gw, gp), _velocity_bound(-1.0, t[k], gw, gp))
        out[k] = guard_filter(dig[k, 0], t[k], x_m, dig[k, 2], dig[k, 3], gp, gw, acc)
    return out, bounds


@pytest.fixture(scope="module")
def observed_runs():
    base = asw.load_scenario("exp1")
    runs = []
    for row in _grid():
        s, pr = _attack(base, row)
        t, state, dig, acc = _record_run(pr)
        out, bounds = _replay(pr, t, dig)
        runs.append({"row": row, "pr": pr, "t": t, "state": state, "dig": dig,
                     "flags": int(acc[M_G_FLAGS]), "out": out, "bounds": bounds})
    return runs


def test_replay_reproduces_the_guard(observed_runs):
    """The replay calls the same kernels in the same order: the guarded commands are
    bit-identical to the simulated run's (so the bounds below are the guard's own)."""
    for r in observed_runs:
        np.testing.assert_array_equal(r["out"], r["dig"][:, 5])


def test_observer_bounds_contain_the_true_velocity_at_every_sample(observed_runs):
    """(a) Soundness: at every sample of every run inside the ranges and swing bounds,
    -v_down <= v(t_m) <= v_up for the true velocity at the measurement instant, and the
    excess of each bound over the truth is within the a-priori bound
    observer_error_bound(friction, window) (friction f_r0 + |k_r| max v^2 of the run)."""
    checked = 0
    worst_ratio = 0.0
    for r in observed_runs:
        gp = r["pr"].gp
        assert gp[GP_OBS] == 1.0
        if r["flags"] & OBS_FLAGS:
            continue
        n_s = int(gp[GP_NS])
        v_true = r["state"][:, 1]
        f_r = r["row"]["friction.static"] + abs(r["row"]["friction.quadratic"]) * float(
            np.max(v_true ** 2))
        e_obs = observer_error_bound(gp, f_r, int(gp[GP_OBS_N]))
        full = int(gp[GP_OBS_N]) + int(gp[GP_NBACK]) + n_s + 1  # the whole window kept
        for k in range(len(r["bounds"])):
            v_up, v_down = r["bounds"][k]
            v = v_true[max(k - n_s, 0)]
            if not np.isfinite(v_up):
                assert k <= n_s  # no earlier measurement yet
                continue
            # rounding: positions ~0.3 m over windows of ~1e-3 s: 1e-16 * 0.3 / 1e-3
            tol = 1e-9
            assert v <= v_up + tol, (r["row"], k, v, v_up)
            assert -v <= v_down + tol, (r["row"], k, v, v_down)
            if k >= full:
                assert max(v_up, 0.0) - max(v, 0.0) <= e_obs + tol, (r["row"], k)
                assert max(v_down, 0.0) - max(-v, 0.0) <= e_obs + tol, (r["row"], k)
                worst_ratio = max(worst_ratio, (max(v_up, 0.0) - max(v, 0.0)) / e_obs)
            checked += 1
    assert checked > 100_000
    # the a-priori bound is a worst case; along these runs its largest share used is
    # well above zero (it is not vacuous) - the attained worst case is the next test
    assert worst_ratio > 0.2, worst_ratio


def test_observer_bound_is_attained():
    """(b) Tightness: on a trajectory that meets the argument's bounds with equality -
    the acceleration exactly at its upper bound A(F) under each applied force, the
    encoder error +e_x at the earlier samples and -e_x at the last - the observer's upper
    bound equals the true velocity (to rounding).  Any smaller bound (a smaller encoder
    term, a smaller acceleration bound, a shorter window credit) would then be below the
    true velocity of an admissible trajectory: this test fails for every such change."""
    s = asw.load_scenario("exp1", {"guard.enabled": True, "drive.force_limit": 30.0,
                                   "sensors.encoder_resolution": 1e-5,
                                   "sensors.velocity_filter": 0.005,
                                   "timing.jitter": 0.0004})
    gp = s.packed_guard()
    T, e_x = gp[GP_T], gp[GP_EX]
    rng = np.random.default_rng(3)
    n_win = int(gp[GP_OBS_N])
    assert n_win >= 2
    for trial in range(50):
        k = n_win + int(gp[GP_NBACK]) + 3
        times = np.arange(k + 1) * T + rng.uniform(0, 0.0004, k + 1)
        forces = rng.uniform(-30.0, 30.0, k)
        gw = np.zeros(N_GUARD_WORK)
        # true motion with a(t) = A(F(t)) exactly (the forces act from their sampling
        # instants: no drive delay), ending at v_end > 0 large enough to stay >= 0
        v_end = 0.5 + trial * 0.01

        # integrate backwards from t_m = times[k] exactly (piecewise constant a)
        x_true = np.zeros(k + 1)
        v_at = np.zeros(k + 1)
        x, v = 0.0, v_end
        x_true[k], v_at[k] = x, v
        for j in range(k - 1, -1, -1):
            a = _acceleration_bound(forces[j], gp)  # command j acts on [s_j, s_{j+1})
            dt = times[j + 1] - times[j]
            x, v = x - v * dt + 0.5 * a * dt * dt, v - a * dt
            x_true[j], v_at[j] = x, v
        assert v_at.min() > 0.0
        for j in range(k):
            _record(gw, forces[j], times[j])
            gw[GW_Y0 + j % GW_HIST_MAX] = x_true[j] + e_x  # read high by the full error
        gw[GW_Y0 + k % GW_HIST_MAX] = x_true[k] - e_x  # the last one low
        v_up = _velocity_bound(1.0, times[k], gw, gp)
        # rounding of the backward integration and of the bound over ~1e-2 s windows
        assert abs(v_up - v_end) < 1e-9, (trial, v_up, v_end)


def test_observer_error_bound_formula():
    """The a-priori bound follows its formula: W = max over F = +-F_b of A(F) + A(fr - F),
    and for one window of exactly T (no jitter) max(4 e_x / T + W T / 2, (W + a1) T)."""
    s = asw.load_scenario("exp1", {"guard.enabled": True, "drive.force_limit": 30.0,
                                   "sensors.encoder_resolution": 1e-5,
                                   "sensors.velocity_filter": 0.005})
    gp = s.packed_guard()
    T, e_x, a1 = gp[GP_T], gp[GP_EX], gp[GP_A1]
    for fr in (0.0, 4.4):
        w = max(_acceleration_bound(f, gp) + _acceleration_bound(fr - f, gp)
                for f in (-30.0, 30.0))
        assert acceleration_width(gp, fr) == w
        expected = max(4 * e_x / T + 0.5 * w * T, (w + a1) * T)
        assert observer_error_bound(gp, fr, 1) == pytest.approx(expected, rel=1e-12)
        # more windows can only help
        assert observer_error_bound(gp, fr, 5) <= expected


@pytest.mark.parametrize("kind", ["smc", "active"])
def test_observer_brings_a_target_near_the_rail_within_reach(kind):
    """With an encoder of 1e-5 m and a 5 ms velocity filter the guard without the
    observer holds the trolley ~17 mm from chi, so a target 5 mm short of it is missed by
    more than 10 mm; with the observer it is reached within 2 mm, still on the rail and
    inside every stated bound (bench/make_conservatism.py has the full table)."""
    over = {"guard.enabled": True, "drive.force_limit": 30.0, "friction.static": 0.0,
            "friction.quadratic": 0.0, "rail.limit": 0.305, "rail.hard_stop": 0.805,
            "initial.position": -0.28, "sensors.encoder_resolution": 1e-5,
            "sensors.velocity_filter": 0.005}
    before = asw.load_scenario("exp1", {**over, "guard.observer": False}).simulate(
        kind, record=False).metrics
    after = asw.load_scenario("exp1", over).simulate(kind, record=False).metrics
    assert abs(before["final_error"]) > 0.010
    assert abs(after["final_error"]) < 0.002
    for m in (before, after):
        assert not m["violated"] and m["guard_assumptions_ok"]
