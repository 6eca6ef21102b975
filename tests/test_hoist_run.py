"""Runs on the hoisting crane (antiswing.hoist_run, antiswing.hoist_loop): the [hoist]
section, the bundled transport scenarios, the locked hoist equal to the fixed rope bit for
bit, the taut-rope and rope-range stops, and what is refused."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from antiswing.errors import InputError
from antiswing.scenario import load_scenario, scenario_from_dict
from antiswing.status import REASON_ROPE_RANGE, REASON_SLACK_ROPE, REASON_TEXT


def _without_hoist(scn):
    data = scn.to_dict()
    del data["hoist"]
    return scenario_from_dict(data)


def test_absent_hoist_is_the_fixed_rope():
    """A scenario without [hoist] has ``hoist = None`` and dumps without it (so every
    existing scenario file, digest and dump is unchanged); ``present = false`` runs the
    fixed-rope path: the same numbers bit for bit."""
    exp1 = load_scenario("exp1", {"simulation.t_final": 2.0})
    assert exp1.hoist is None and not exp1.has_hoist
    assert "hoist" not in exp1.to_dict() and "[hoist]" not in exp1.to_toml()
    off = load_scenario("exp1", {"simulation.t_final": 2.0, "hoist.present": False,
                                 "hoist.target_length": 1.0})
    a, b = exp1.simulate(), off.simulate()
    assert np.array_equal(a.state, b.state) and np.array_equal(a.force, b.force)
    assert a.metrics == b.metrics
    assert "rope_length" not in b.telemetry


@pytest.mark.parametrize("kind", ["adaptive", "pd"])
def test_locked_hoist_run_equals_fixed_rope_bit_for_bit(kind):
    """``hoist.locked = true``: the generated hoisting loop steps the fixed plant at the
    locked length in the fixed loop's order, so the trajectory, force, metrics and
    telemetry equal the fixed-rope run's exactly; the recorded tension is the brake's
    reaction (hanging at rest at t = 0: m g), and l never moves."""
    scn = load_scenario("transport-lower", {"simulation.t_final": 3.0, "hoist.locked": True})
    fixed = _without_hoist(scn)
    a = scn.simulate(kind)
    b = fixed.simulate(kind)
    assert np.array_equal(a.time, b.time)
    assert np.array_equal(a.state, b.state) and np.array_equal(a.force, b.force)
    assert a.metrics == b.metrics
    for name, col in b.telemetry.items():
        assert np.array_equal(a.telemetry[name], col), name
    assert np.all(a.telemetry["rope_length"] == 0.4) and np.all(a.telemetry["rope_rate"] == 0)
    assert a.telemetry["rope_tension"][0] == pytest.approx(9.8, rel=1e-14)
    assert np.all(a.telemetry["hoist_force"] == -a.telemetry["rope_tension"])


@pytest.mark.parametrize("base, overrides, kind", [
    ("exp2-case3", {}, "adaptive"),  # swing kicks at 5 s and 8.5 s
    ("exp1", {"controller.kind": "open-loop",  # pushed into the hard stop: the stop row
              "open_loop": [{"time": 0.0, "force": 40.0}]}, None),
    ("exp2-case1", {"simulation.substeps": 3}, "smc"),  # several RK4 steps per period
])
def test_locked_hoist_equals_fixed_rope_on_kicks_stops_and_substeps(base, overrides, kind):
    """The bit-for-bit claim of the locked hoist, attacked where the loops differ most:
    disturbance kicks, a run that ends at the hard stop (its stop row and metrics), and
    substeps > 1."""
    over = {**overrides, "simulation.t_final": 10.0, "hoist.present": True,
            "hoist.locked": True}
    scn = load_scenario(base, over)
    fixed = _without_hoist(scn)
    a, b = scn.simulate(kind), fixed.simulate(kind)
    assert a.status == b.status and a.message == b.message
    assert np.array_equal(a.time, b.time) and np.array_equal(a.state, b.state)
    assert np.array_equal(a.force, b.force) and a.metrics == b.metrics
    if base == "exp1":
        assert a.status == "diverged" and "hard stop" in a.message


@pytest.mark.parametrize("name, l0, lf", [("transport-lower", 0.4, 0.9),
                                          ("transport-lift", 0.9, 0.4)])
def test_transport_scenarios_move_the_rope(name, l0, lf):
    """The bundled transport scenarios: the trolley goes from -0.3 m within the rail, the
    rope goes from l0 to lf (within 0.1 mm at 15 s: the smoothed Coulomb friction of the
    hoist vanishes at rest and the feed-forward is the true weight, so the loop has no
    steady-state error), at no more than 10 % above the reference speed of 0.25 m/s, and
    the rope stays taut (tension > 2 N, about a third of the weight, throughout)."""
    r = load_scenario(name).simulate()
    assert r.status == "ok"
    tel = r.telemetry
    assert tel["rope_length"][0] == l0
    assert abs(tel["rope_length"][-1] - lf) < 1e-4
    assert np.max(np.abs(tel["rope_rate"])) < 1.1 * 0.25
    assert np.min(tel["rope_tension"]) > 2.0
    assert not r.metrics["violated"] and r.state[0, 0] == -0.3
    # the drive's limit holds on every row
    assert np.max(np.abs(tel["hoist_force"])) <= 30.0


def test_slack_rope_ends_the_run():
    """Lifting at 0.5 m/s and then braking the rise at 12 m/s^2 (> g): a rising payload
    cannot be decelerated faster than g by a rope (it would fly on), and with theta ~ 0 the
    tension (H7) is m (g - lddot).  The reference starts braking at t = t_a + t_c = 1.0 s
    (t_a = 0.5/12 s of acceleration, 0.958 s of cruise), so the rope is taut before (the
    lift's own acceleration raises the tension) and goes slack within the next 50 ms; the
    run ends there as diverged with the slack-rope reason, the last row is the slack
    state."""
    scn = load_scenario("transport-lift", {"hoist.acceleration": 12.0, "hoist.speed": 0.5})
    r = scn.simulate()
    assert r.status == "diverged"
    assert r.info["reason"] == REASON_SLACK_ROPE
    assert r.message.endswith(REASON_TEXT[REASON_SLACK_ROPE])
    assert "slack rope" in r.message
    tension = r.telemetry["rope_tension"]
    assert tension[-1] <= 0.0 and np.all(tension[:-1] > 0.0)
    assert 1.0 <= r.time[-1] < 1.05, r.time[-1]
    assert np.max(tension) > 9.8  # lifting (accelerating upwards) pulled harder than m g


def test_slack_rope_at_the_first_instant():
    """Lowering from rest with a reference acceleration of 15 m/s^2 (> g) on a 0.1 kg drum:
    the first command is F_l = -m g + (m + m_h) 15 = 6.7 N (l_ref = l, ldot_ref = 0 at t = 0)
    and at rest (H7) gives T_r = (m_h m g - m F_l) / (m + m_h) < 0: the run ends at t = 0
    with one row."""
    scn = load_scenario("transport-lower", {"hoist.equivalent_mass": 0.1,
                                            "hoist.acceleration": 15.0})
    r = scn.simulate()
    assert r.info["reason"] == REASON_SLACK_ROPE and r.time.tolist() == [0.0]
    f_l = -9.8 + 1.1 * 15.0
    assert r.telemetry["hoist_force"][0] == pytest.approx(f_l, rel=1e-14)
    assert r.telemetry["rope_tension"][0] == pytest.approx((0.1 * 9.8 - f_l) / 1.1,
                                                           rel=1e-12)


def test_rope_leaving_its_range_ends_the_run():
    """A hoist loop whose weight feed-forward is far too small (the model says 0.1 kg) and
    with hardly any stiffness lets the payload pay the rope out: the run ends as diverged
    with the rope-range reason when l passes max_length, and l at the last row is just past
    it (less than one step's travel)."""
    scn = load_scenario("transport-lower", {"model.payload_mass": 0.1,
                                            "hoist.target_length": 0.4,
                                            "hoist.position_gain": 1.0,
                                            "hoist.velocity_gain": 0.0,
                                            "hoist.max_length": 0.5})
    r = scn.simulate("pd")
    assert r.status == "diverged" and r.info["reason"] == REASON_ROPE_RANGE
    l_col = r.telemetry["rope_length"]
    assert l_col[-1] > 0.5 >= l_col[-2]
    assert l_col[-1] - 0.5 < abs(r.telemetry["rope_rate"][-1]) * 1e-3 + 1e-12


def test_hoist_refusals_are_one_line():
    """What the hoisting crane does not run yet is refused with one line naming it."""
    cases = [
        ({"hoist.initial_length": 0.1}, "hoist.initial_length = 0.1: must be within"),
        ({"hoist.foo": 1}, "unknown key 'hoist.foo'"),
    ]
    for overrides, msg in cases:
        with pytest.raises(InputError) as exc:
            load_scenario("transport-lower", overrides)
        assert msg in str(exc.value) and "\n" not in str(exc.value), str(exc.value)
    # plant.rope_length is l(0) when initial_length is absent, and must fit the range
    with pytest.raises(InputError, match=r"hoist.initial_length \(default plant.rope_length\)"):
        load_scenario("exp1", {"hoist.present": True, "hoist.max_length": 0.5})
    # a sampled-only Python controller (the MPC holds its input between solves) is refused
    # in continuous mode, as on the fixed rope (a smooth one runs: test_hoist_python.py)
    scn = load_scenario("transport-lower", {"simulation.mode": "continuous"})
    with pytest.raises(InputError) as exc:
        scn.simulate("mpc")
    assert str(exc.value) == ("controller 'mpc@20Hz' is not smooth enough for an ODE solver "
                              "and cannot run in continuous mode; use mode = 'sampled'")
    scn = load_scenario("transport-lower")
    with pytest.raises(InputError, match="packed batch kernel"):
        scn.packed()


def test_mirror_run():
    """The mirrored transport (start +0.3, target -0.3) gives the mirrored trajectory
    exactly (x -> -x, theta -> -theta, F -> -F, the rope unchanged) for a law that is odd
    in the error (PD)."""
    base = {"simulation.t_final": 4.0}
    a = load_scenario("transport-lower", base).simulate("pd")
    b = load_scenario("transport-lower", {**base, "initial.position": 0.3,
                                          "rail.target": -0.3}).simulate("pd")
    assert np.array_equal(a.state * [-1, -1, -1, -1], b.state)
    assert np.array_equal(-a.force, b.force)
    assert np.array_equal(a.telemetry["rope_length"], b.telemetry["rope_length"])
    assert math.isclose(a.telemetry["rope_length"][-1], 0.9, abs_tol=1e-3)


def test_open_loop_hoist_force_has_the_known_answer():
    """``[[open_loop]] hoist_force``: hanging at rest, no trolley force and a frictionless
    hoist hauling in with F_l = -m g - 2 N: theta and x stay 0 exactly (every term of
    (H4), (H6) carries sin theta, xdot or thetadot) and by (H5) lddot = -2 N / (m + m_h)
    = -2/3 m/s^2, so l(t) = l0 - t^2/3, which RK4 integrates exactly (a quadratic): to
    1e-12 m at every sample of 0.6 s (l: 0.4 -> 0.28 m); the tension is m_h lddot - F_l = 11.8 - 4/3 N."""
    scn = load_scenario("transport-lower", {
        "controller.kind": "open-loop", "simulation.t_final": 0.6, "hoist.viscous": 0.0,
        "hoist.static": 0.0, "hoist.min_length": 0.2,
        "open_loop": [{"time": 0.0, "force": 0.0, "hoist_force": -9.8 - 2.0}]})
    r = scn.simulate()
    assert r.status == "ok"
    assert np.all(r.state == 0.0 * r.state + [-0.3, 0.0, 0.0, 0.0])
    t = r.time
    assert np.max(np.abs(r.telemetry["rope_length"] - (0.4 - t ** 2 / 3.0))) < 1e-12
    assert np.max(np.abs(r.telemetry["rope_rate"] + 2.0 * t / 3.0)) < 1e-12
    assert np.allclose(r.telemetry["rope_tension"], 11.8 - 4.0 / 3.0, rtol=1e-13)
    assert np.all(r.telemetry["hoist_force"] == -11.8)


def test_open_loop_hoist_force_needs_a_hoist_and_every_breakpoint():
    with pytest.raises(InputError, match="open_loop.hoist_force needs a crane with a hoist"):
        load_scenario("exp1", {"open_loop": [{"time": 0.0, "force": 1.0,
                                              "hoist_force": -9.8}]})
    with pytest.raises(InputError, match="given on 1 of 2 breakpoints"):
        load_scenario("transport-lower", {"open_loop": [
            {"time": 0.0, "force": 1.0, "hoist_force": -9.8}, {"time": 1.0, "force": 0.0}]})


def test_figure_shows_the_rope_length():
    """The result figure of a hoisting run carries the rope length on a twin axis of the
    swing panel (its line is the recorded l); a fixed-rope figure has no such axis."""
    import matplotlib

    matplotlib.use("Agg")
    r = load_scenario("transport-lower", {"simulation.t_final": 3.0}).simulate("pd")
    fig = r.plot()
    twins = [ax for ax in fig.axes if ax.get_ylabel().startswith("rope length")]
    assert len(twins) == 1
    line = twins[0].get_lines()[0]
    assert np.array_equal(line.get_ydata(), r.telemetry["rope_length"])
    fixed = load_scenario("exp1", {"simulation.t_final": 1.0}).simulate("pd").plot()
    assert not [ax for ax in fixed.axes if ax.get_ylabel().startswith("rope length")]


@pytest.mark.parametrize("l0, lf, v, a", [(0.4, 0.9, 0.25, 1.0), (0.9, 0.4, 0.25, 1.0),
                                          (0.4, 0.45, 0.5, 1.0), (0.5, 0.5, 0.3, 2.0)])
def test_hoist_reference_is_a_consistent_trapezoid(l0, lf, v, a):
    """The position loop's reference: starts at l0 at rest, ends at lf at rest, |ldot_ref|
    <= speed and |lddot_ref| <= acceleration, and its columns are consistent (l_ref is the
    integral of ldot_ref, ldot_ref that of lddot_ref: trapezoid rule on a 0.1 ms grid, to
    its error at the jumps of lddot_ref, at most a dt/2 each, four of them).  (0.4 -> 0.45 at 0.5 m/s, 1 m/s^2 never reaches the
    speed: a triangle with peak sqrt(a D) = 0.224 m/s.)"""
    from antiswing.hoist_loop import (
        HC_ACCEL,
        HC_L0,
        HC_LF,
        HC_SPEED,
        N_HC,
        hoist_reference,
    )

    hc = np.zeros(N_HC)
    hc[HC_L0], hc[HC_LF], hc[HC_SPEED], hc[HC_ACCEL] = l0, lf, v, a
    dt = 1e-4
    t = np.arange(0.0, 3.0, dt)
    ref = np.array([hoist_reference(tt, hc) for tt in t])
    assert ref[0, 0] == l0 and ref[0, 1] == 0.0
    assert ref[-1, 0] == lf and ref[-1, 1] == 0.0 and ref[-1, 2] == 0.0
    assert np.max(np.abs(ref[:, 1])) <= v + 1e-15
    assert np.max(np.abs(ref[:, 2])) <= a
    l_int = l0 + np.concatenate([[0.0], np.cumsum(0.5 * dt * (ref[1:, 1] + ref[:-1, 1]))])
    v_int = np.concatenate([[0.0], np.cumsum(0.5 * dt * (ref[1:, 2] + ref[:-1, 2]))])
    assert np.max(np.abs(l_int - ref[:, 0])) < 1e-7
    assert np.max(np.abs(v_int - ref[:, 1])) < 4 * a * dt
    if (lf, v) == (0.45, 0.5):
        assert np.max(np.abs(ref[:, 1])) == pytest.approx(math.sqrt(a * 0.05), rel=1e-3)


def test_hoisting_campaign_rows_rerun_alone_bit_identical(tmp_path, capsys):
    """``antiswing campaign transport-lower --vary hoist.target_length=...``: the hoisting
    runs go one by one (no batch kernel yet), and each row equals its re-run alone
    (``antiswing simulate ... --json``) in every metric, bit for bit."""
    from antiswing.campaign import build_spec, rerun_args, run_campaign
    from antiswing.cli import main
    from antiswing.metrics import METRIC_KEYS

    spec = build_spec("transport-lower", n=3, vary=["hoist.target_length=0.5:1.1"],
                      t_final=2.0, seed=5, controllers=("smc", "pd"))
    res = run_campaign(spec, tmp_path / "hoist", progress=False, figures=False)
    rows = res.table.to_pylist()
    assert len(rows) == 6
    lengths = {row["hoist.target_length"] for row in rows}
    assert len(lengths) == 3 and all(0.5 <= v <= 1.1 for v in lengths)
    for row in rows[:3]:
        values = {k: row[k] for k in spec.keys}
        assert main([*rerun_args(spec, row["controller"], values, row["seed"]),
                     "--json"]) in (0, 3)
        out = json.loads(capsys.readouterr().out)
        assert out["status"] == row["status"]
        assert all(out[k] == row[k] for k in METRIC_KEYS), row


def test_animation_moves_the_rope(tmp_path):
    """The animation of a hoisting run draws the payload at the recorded rope length of
    each frame (and says l in the text); the film is written."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    from antiswing.animation import _Row, frame_times, render_animation

    r = load_scenario("transport-lower", {"simulation.t_final": 3.0}).simulate("pd")
    t_frames = frame_times(3.0, 5.0)
    fig = Figure()
    row = _Row(fig, fig.add_gridspec(1, 1)[0], r, "C0", t_frames, 0.4, -1.0, 5.0, 20.0)
    for k in (0, len(t_frames) // 2, len(t_frames) - 1):
        row.update(k)
        i = row.idx[k]
        x, th, l = r.x[i], r.state[i, 2], r.telemetry["rope_length"][i]
        assert row.payload.center == pytest.approx((x + l * math.sin(th), -l * math.cos(th)),
                                                   abs=1e-15)
        assert f"l = {l:.3f} m" in row.info.get_text()
    assert r.telemetry["rope_length"][row.idx[-1]] > 0.85  # it did lower (0.4 -> 0.9 m)
    info = render_animation([r], tmp_path / "hoist.gif", fps=5.0)
    assert info["frames"] == len(t_frames) and (tmp_path / "hoist.gif").stat().st_size > 0


@pytest.mark.parametrize("kind", ["pd", "adaptive"])
def test_sampled_converges_to_continuous_at_first_order(kind):
    """The sampled loop holds the law's force and the hoist force over each period (ZOH);
    the continuous mode puts both inside the ODE.  So the sampled trajectory converges to
    the continuous one as O(T): over 3 s of transport-lower, max |x_s - x_c|,
    |theta_s - theta_c| and |l_s - l_c| on a 2 ms grid halve when T halves (ratio in
    [1.8, 2.2]; measured 2.00), and are small (< 1e-3 at T = 1 ms)."""
    base = {"simulation.t_final": 3.0}
    c = load_scenario("transport-lower", {**base, "simulation.mode": "continuous"}).simulate(kind)
    assert c.status == "ok" and c.mode == "continuous"
    errs = []
    for T in (2e-3, 1e-3, 5e-4):
        s = load_scenario("transport-lower", {**base, "simulation.control_period": T}
                          ).simulate(kind)
        step = int(round(2e-3 / T))
        e = [np.max(np.abs(s.state[::step, 0] - c.state[::2, 0])),
             np.max(np.abs(s.state[::step, 2] - c.state[::2, 2])),
             np.max(np.abs(s.telemetry["rope_length"][::step]
                           - c.telemetry["rope_length"][::2]))]
        errs.append(e)
    errs = np.array(errs)
    ratios = errs[:-1] / errs[1:]
    assert np.all((ratios > 1.8) & (ratios < 2.2)), ratios
    assert np.all(errs[1] < 1e-3), errs


@pytest.mark.parametrize("kind", ["pd", "smc"])
def test_continuous_locked_hoist_matches_fixed_rope_continuous(kind):
    """Continuous mode, hoist locked: (H8) inside solve_ivp against the fixed plant's
    continuous mode; both at rtol 1e-10, atol 1e-12 with their own step sequences, so
    they agree to the solver's accuracy, not bit for bit: 1e-8 on the states over 5 s
    (measured 2e-10), the rope fixed."""
    scn = load_scenario("transport-lower", {"simulation.mode": "continuous",
                                            "simulation.t_final": 5.0, "hoist.locked": True})
    a, b = scn.simulate(kind), _without_hoist(scn).simulate(kind)
    idx = np.searchsorted(b.time, a.time)  # b adds the solver's own steps to the grid
    assert np.array_equal(b.time[idx], a.time)
    assert np.max(np.abs(a.state - b.state[idx])) < 1e-8
    assert np.all(a.telemetry["rope_length"] == 0.4)
    assert abs(a.metrics["final_error"] - b.metrics["final_error"]) < 1e-8


def test_continuous_slack_rope_and_refusals():
    """The slack rope of test_slack_rope_ends_the_run in continuous mode: the reference
    starts braking the rise at exactly t = 1.0 s and the tension jumps below 0 there (the
    acceleration feed-forward is a step), so the run ends at the grid point t = 1.0 s.
    An open-loop hoist force (a step profile) is refused in continuous mode."""
    r = load_scenario("transport-lift", {"simulation.mode": "continuous",
                                         "hoist.acceleration": 12.0, "hoist.speed": 0.5}
                      ).simulate()
    assert r.info["reason"] == REASON_SLACK_ROPE and r.time[-1] == pytest.approx(1.0)
    assert r.telemetry["rope_tension"][-1] <= 0.0 < r.telemetry["rope_tension"][-2]
    with pytest.raises(InputError, match="not smooth enough for an ODE solver"):
        load_scenario("transport-lower", {
            "simulation.mode": "continuous",
            "open_loop": [{"time": 0.0, "force": 0.0, "hoist_force": -9.8}]})


def test_payload_settling_uses_the_moving_rope():
    """On a hoisting run the payload metrics take the rope's current length: the compiled
    accumulator's payload settling time equals the one recomputed from the recording with
    l(t) (x + l(t) sin theta within 5 mm of x_f and |theta| <= 0.5 deg to the end)."""
    import antiswing as asw

    r = asw.simulate_scenario("transport-lower", kind="pd", overrides={
        "simulation.t_final": 25.0, "friction.static": 0.0, "friction.quadratic": 0.0})
    tp = r.metrics["payload_settling_time"]
    assert r.status == "ok" and tp is not None
    rope = r.telemetry["rope_length"]
    assert rope[-1] - rope[0] > 0.4  # the rope really moved (0.4 -> 0.9 m)
    load = r.state[:, 0] + rope * np.sin(r.state[:, 2])
    inside = (np.abs(load - r.rail.target) <= 5e-3) & (np.abs(r.state[:, 2])
                                                          <= np.radians(0.5))
    last_out = np.flatnonzero(~inside)[-1]
    assert tp == pytest.approx(r.time[last_out + 1], abs=1e-12)


def test_two_values_of_the_initial_rope_are_refused():
    """plant.rope_length and hoist.initial_length are both l(0) on the hoisting crane: a
    scenario (or an override, a campaign's --vary) that gives them different values is
    refused in one line naming both (it used to run at hoist.initial_length, ignoring
    the other silently); equal values, or plant.rope_length alone, run."""
    with pytest.raises(InputError) as exc:
        load_scenario("transport-lower", {"plant.rope_length": 1.0})
    assert str(exc.value) == (
        "plant.rope_length = 1 and hoist.initial_length = 0.4 differ: on the hoisting crane "
        "both are the rope at t = 0; set them equal (or give only plant.rope_length)")
    ok = load_scenario("transport-lower", {"plant.rope_length": 0.6,
                                           "hoist.initial_length": 0.6})
    assert ok.hoist.lengths(ok.plant.rope_length) == (0.6, 0.9)
    alone = load_scenario("exp1", {"hoist.present": True, "plant.rope_length": 0.7})
    assert alone.hoist.lengths(alone.plant.rope_length) == (0.7, 0.7)


def test_the_paired_box_on_the_hoisting_crane_varies_the_rope_travel():
    """Studies and the leaderboard vary payload and rope length; on the hoisting crane the
    rope's varied length is where the hoist takes it (hoist.target_length, over the
    hoist's range less 5 cm at each end), since plant.rope_length is l(0) there."""
    from antiswing.campaign import PAIRED_BOX, paired_box

    assert paired_box(load_scenario("exp1")) == PAIRED_BOX
    assert paired_box(load_scenario("transport-lower")) == (
        "plant.payload_mass=0.5:3", "hoist.target_length=0.35:1.15")
    narrow = load_scenario("transport-lower", {"hoist.min_length": 0.35,
                                               "hoist.max_length": 0.42,
                                               "hoist.target_length": 0.4})
    assert paired_box(narrow)[1] == "hoist.target_length=0.35:0.42"
