"""The stepping API (antiswing.stepping.Crane) runs the one compiled sampled loop.

The decisive property: stepping the crane with the commands a controller issued in a
recorded run reproduces that run bit for bit (time, true state, applied force, every slot
of the metric accumulator), with every digital effect on and with all of them off.  The
loop's timing exists once (antiswing/loop.py), so anything else would be a bug in the
external mode's save/restore of the loop state.
"""

from __future__ import annotations

import numpy as np
import pytest

import antiswing as asw
from antiswing import loop
from antiswing.status import REASON_HARD_STOP, STATUS_DIVERGED

#: every digital effect at once: drive delay (whole periods and a fraction), lag, limit,
#: encoder, angle noise and quantisation, filtered velocities, sensor delay, jitter, guard
DIGITAL = {"drive.delay": 0.0025, "drive.lag": 0.004, "drive.force_limit": 40.0,
           "drive.slew_rate": 4000.0,
           "sensors.encoder_resolution": 1e-5, "sensors.angle_noise_deg": 0.05,
           "sensors.angle_resolution": 0.01, "sensors.velocity_filter": 0.005,
           "sensors.delay": 0.002, "timing.jitter": 0.0003, "guard.enabled": True,
           "simulation.seed": 7}
SHORT = {"simulation.t_final": 1.0, "disturbance": [{"time": 0.4, "swing_deg": 2.0}]}


def _replay(result, scenario):
    """Step a Crane of ``scenario`` with the commands of ``result``; returns the crane."""
    cmd = result.telemetry.get("command", result.force)  # what the law issued (pre-guard)
    crane = asw.Crane(scenario, record=True)
    crane.reset()
    i = 0
    while not crane.done:
        crane.step(cmd[i])
        i += 1
    return crane, i


def _assert_same_run(crane, result):
    tr = crane.trajectory()
    np.testing.assert_array_equal(tr["time"], result.time)
    np.testing.assert_array_equal(tr["state"], result.state)
    np.testing.assert_array_equal(tr["force"], result.force)
    np.testing.assert_array_equal(crane.accumulator, result.info["accumulator"])
    assert crane.metrics == result.metrics
    assert crane.status == result.status


@pytest.mark.parametrize("digital", [False, True], ids=["ideal", "every-digital-effect"])
def test_replaying_adaptive_commands_reproduces_the_run_bit_for_bit(digital):
    sc = asw.load_scenario("exp1", {**SHORT, **(DIGITAL if digital else {})})
    res = sc.simulate("adaptive")
    assert res.status == "ok"
    crane, n_commands = _replay(res, sc)
    assert n_commands == sc.simulation.n_periods + 1  # one command per sampling instant
    _assert_same_run(crane, res)
    if digital:
        # the effects really were on: jittered instants, a busy guard, noisy measurements
        off_grid = res.time[:-1] - np.arange(res.time.size - 1) * sc.simulation.control_period
        assert np.all((off_grid >= 0) & (off_grid < 3e-4)) and off_grid.max() > 1e-4
        assert res.metrics["guard_interventions"] > 0
        assert crane.guard_interventions == res.metrics["guard_interventions"]
        meas = crane.trajectory()["measured"]
        assert not np.array_equal(meas, res.state)
        np.testing.assert_array_equal(meas, np.column_stack(
            [res.telemetry[k] for k in ("x_measured", "xdot_measured", "theta_measured",
                                        "thetadot_measured")]))


class _Push(asw.Controller):
    """A Python law pushing at a constant force (towards the hard stop)."""

    name = "push"

    def law(self, t, state, z):
        return 40.0, np.zeros(0)


def test_replay_of_a_run_that_hits_the_hard_stop_stops_at_the_same_point():
    # with a drive limit the digital loop is on, which runs the Python law line by line
    # like run_sampled; the crane gets the same commands and must stop where it stopped
    sc = asw.load_scenario("exp1", {"simulation.t_final": 3.0, "drive.force_limit": 35.0,
                                    "drive.delay": 0.0015})
    res = sc.simulate(controller=_Push())
    assert res.status == "diverged" and "hard stop" in res.message
    crane, n_commands = _replay(res, sc)
    assert crane.done and crane.stop_reason == REASON_HARD_STOP
    assert n_commands == res.time.size - 1  # the stop row has no command of its own
    assert abs(crane.true_state[0]) >= sc.rail.stop
    _assert_same_run(crane, res)
    assert int(crane._ew[loop.EW_STATUS]) == STATUS_DIVERGED


def test_observation_is_what_the_sensors_give():
    res_m = 1e-3
    crane = asw.Crane("exp1", overrides={"simulation.t_final": 0.2,
                                         "sensors.encoder_resolution": res_m})
    obs = crane.reset()
    for _ in range(100):
        x_true = crane.true_state[0]
        counts = obs[0] / res_m
        assert abs(counts - round(counts)) < 1e-9  # a whole number of encoder counts
        assert abs(obs[0] - x_true) <= res_m / 2 + 1e-15
        assert obs[2] == crane.true_state[2]  # the angle sensor is ideal here
        obs = crane.step(5.0)
    ideal = asw.Crane("exp1", overrides={"simulation.t_final": 0.2})
    obs = ideal.reset()
    for _ in range(20):
        np.testing.assert_array_equal(obs, ideal.true_state)
        assert ideal.time == ideal.k * ideal.control_period
        obs = ideal.step(5.0)


def test_reset_restarts_the_same_run_and_a_seed_changes_only_the_noise():
    ov = {"simulation.t_final": 0.05, "sensors.angle_noise_deg": 0.1}
    crane = asw.Crane("exp1", overrides=ov)

    def episode(seed=None):
        obs = [crane.reset(seed=seed)]
        true = [crane.true_state]
        while not crane.done:
            obs.append(crane.step(3.0))
            true.append(crane.true_state)
        return np.array(obs), np.array(true), crane.accumulator

    a, b = episode(), episode()
    for u, v in zip(a, b, strict=True):
        np.testing.assert_array_equal(u, v)
    c = episode(seed=123)
    assert not np.array_equal(a[0][:, 2], c[0][:, 2])  # other noise on theta
    np.testing.assert_array_equal(a[1], c[1])  # open loop: the true motion does not see it
    d = episode(seed=123)
    np.testing.assert_array_equal(c[0], d[0])


def test_stepping_misuse_is_one_line_input_error():
    crane = asw.Crane("exp1", overrides={"simulation.t_final": 0.002})
    with pytest.raises(asw.InputError, match="reset"):
        crane.step(1.0)
    crane.reset()
    with pytest.raises(asw.InputError, match="force = 'a'"):
        crane.step("a")
    while not crane.done:
        crane.step(0.0)
    with pytest.raises(asw.InputError, match="has ended"):
        crane.step(0.0)
    with pytest.raises(asw.InputError, match="record=True"):
        crane.trajectory()
    with pytest.raises(asw.InputError, match="seed"):
        crane.reset(seed=-1)
    with pytest.raises(asw.InputError, match="continuous"):
        asw.Crane("exp1", overrides={"simulation.mode": "continuous"})


@pytest.mark.parametrize("kind", ["pd", "smc", "active"])
def test_replay_holds_for_other_laws_with_substeps_and_fractional_delays(kind):
    # substeps > 1 puts integration nodes between the instants; a drive delay of 1.7
    # periods and jitter put command changes between them too
    sc = asw.load_scenario("exp1", {
        "simulation.t_final": 0.5, "simulation.substeps": 3, "simulation.seed": 3,
        "drive.delay": 0.0017, "drive.lag": 0.002, "timing.jitter": 0.0004,
        "sensors.angle_noise_deg": 0.02, "sensors.velocity_filter": 0.003,
        "sensors.delay": 0.001, "disturbance": [{"time": 0.2, "swing_deg": -1.5}]})
    res = sc.simulate(kind)
    crane, _ = _replay(res, sc)
    _assert_same_run(crane, res)


def test_finish_ends_the_run_as_a_shorter_horizon_would():
    ov = {"drive.lag": 0.003, "sensors.angle_noise_deg": 0.05}
    crane = asw.Crane("exp1", overrides={**ov, "simulation.t_final": 1.0}, record=True)
    crane.reset()
    for _ in range(300):
        crane.step(7.0)
    assert crane.k == 300 and not crane.done
    crane.finish(7.0)
    assert crane.done and crane.status == "ok"
    short = asw.Crane("exp1", overrides={**ov, "simulation.t_final": 0.3}, record=True)
    short.reset()
    while not short.done:
        short.step(7.0)
    np.testing.assert_array_equal(crane.accumulator, short.accumulator)
    for key, value in short.trajectory().items():
        np.testing.assert_array_equal(crane.trajectory()[key], value)
    with pytest.raises(asw.InputError, match="not waiting"):
        crane.finish(0.0)


# --- the hoisting crane: the same loop (loop.run_crane) with the hoist ---------------------

#: the hoist's own digital effects on top of the trolley's
HOIST_DIGITAL = {**DIGITAL, "hoist.encoder_resolution": 1e-4, "hoist.encoder_noise": 5e-5,
                 "hoist.drive_lag": 0.005, "hoist.drive_delay": 0.002}


def _assert_same_hoisting_run(crane, result):
    _assert_same_run(crane, result)
    tr = crane.trajectory()
    for name in ("rope_length", "rope_rate", "hoist_force", "rope_tension"):
        np.testing.assert_array_equal(tr[name], result.telemetry[name], err_msg=name)
    for name in ("rope_length_measured", "hoist_command"):
        if name in result.telemetry:  # (the digital channels: recorded by a digital run)
            np.testing.assert_array_equal(tr[name], result.telemetry[name], err_msg=name)


@pytest.mark.parametrize("digital", [False, True], ids=["ideal", "every-digital-effect"])
def test_hoisting_crane_replay_reproduces_the_run_bit_for_bit(digital):
    """transport-lower (the rope 0.4 -> 0.9 m during the move) stepped with the commands
    the adaptive law issued: the same states, rope channels, accumulator and metrics as
    the run itself, ideal and with every trolley and hoist effect and the guard; and at
    each instant :attr:`Crane.rope_length` is the encoder's reading the run recorded."""
    sc = asw.load_scenario("transport-lower", {
        "simulation.t_final": 3.0, **(HOIST_DIGITAL if digital else {})})
    res = sc.simulate("adaptive")
    assert res.status == "ok"
    cmd = res.telemetry.get("command", res.force)
    crane = asw.Crane(sc, record=True)
    assert crane.hoisting
    crane.reset()
    seen = []
    while not crane.done:
        seen.append(crane.rope_length)
        crane.step(cmd[crane.k])
    _assert_same_hoisting_run(crane, res)
    if digital:
        np.testing.assert_array_equal(seen, res.telemetry["rope_length_measured"])
        assert res.metrics["guard_interventions"] == crane.guard_interventions
    else:
        np.testing.assert_array_equal(seen, res.telemetry["rope_length"])
    # the rope moved during the run: the 0.5 m lowering at 0.25 m/s is done by t = 3 s, the
    # hoist loop within 1 cm of its target
    assert abs(crane.true_rope[0] - 0.9) < 0.01


@pytest.mark.parametrize("name,overrides,t_stop", [
    ("transport-lift", {"hoist.acceleration": 12.0, "hoist.speed": 0.5}, 1.0),
    ("transport-lower", {"hoist.equivalent_mass": 0.1, "hoist.acceleration": 15.0}, 0.0),
], ids=["braking-a-lift", "first-instant"])
def test_hoisting_crane_replay_of_a_slack_rope_stops_where_the_run_does(name, overrides,
                                                                          t_stop):
    """The two slack-rope runs of tests/test_hoist_run.py (tension (H7) <= 0 while braking
    a lift at 12 m/s^2 > g; and at t = 0 lowering at 15 m/s^2): stepped, the crane stops
    at the same instant with the same rows; the stepped loop checks the tension at a
    segment start before it integrates (a step on a slack rope would leave the taut-rope
    model)."""
    sc = asw.load_scenario(name, overrides)
    res = sc.simulate()
    assert res.status == "diverged" and res.time[-1] == t_stop
    crane = asw.Crane(sc, record=True)
    crane.reset()
    while not crane.done:
        crane.step(res.force[crane.k])
    _assert_same_hoisting_run(crane, res)
    assert crane.trajectory()["rope_tension"][-1] <= 0.0
    assert "slack rope" in crane.message


def test_fixed_rope_crane_rope_is_the_plant_rope():
    crane = asw.Crane("exp1", overrides={"plant.rope_length": 0.75})
    assert not crane.hoisting
    crane.reset()
    assert crane.rope_length == 0.75
    np.testing.assert_array_equal(crane.true_rope, [0.75, 0.0])
    recorded = asw.Crane("exp1", record=True)
    recorded.reset()
    assert set(recorded.trajectory()) == {"time", "state", "force", "command", "measured",
                                          "guarded_command"}
