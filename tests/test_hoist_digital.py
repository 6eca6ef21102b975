"""The digital loop on the hoisting crane (antiswing.loop.run_crane, with effects): the
fixed-rope loop's drive, sensor and timing kernels with the hoist encoder and the hoist
drive beside them.

The strongest pin that the one loop is one loop for both plants: with the hoist locked and every
trolley effect on, a hoisting run equals the fixed-rope digital run bit for bit; with every
effect neutral, the digital hoisting loop equals the ideal hoisting loop bit for bit."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from antiswing.errors import InputError
from antiswing.scenario import load_scenario, scenario_from_dict

#: Every trolley effect at once (drive lag, slew, limit and delay; encoder, angle noise and
#: quantisation, velocity filter, measurement delay; jitter), with a seed.
ALL_EFFECTS = {
    "drive.force_limit": 40.0, "drive.lag": 0.004, "drive.slew_rate": 3000.0,
    "drive.delay": 0.0025, "sensors.encoder_resolution": 1e-5, "sensors.angle_noise_deg": 0.05,
    "sensors.angle_resolution": 0.01, "sensors.velocity_filter": 0.005,
    "sensors.delay": 0.002, "timing.jitter": 0.0004, "simulation.seed": 3,
}


def _without_hoist(scn):
    data = scn.to_dict()
    del data["hoist"]
    return scenario_from_dict(data)


@pytest.mark.parametrize("kind", ["adaptive", "pd"])
def test_locked_hoist_with_digital_effects_equals_the_fixed_rope_digital_run(kind):
    """Locked hoist + every digital effect: trajectory, applied force, metrics and every
    telemetry channel of the fixed-rope run (the digital channels included) are equal bit
    for bit; the hoist channels show the brake holding the rope."""
    scn = load_scenario("transport-lower", {**ALL_EFFECTS, "simulation.t_final": 4.0,
                                            "hoist.locked": True})
    a, b = scn.simulate(kind), _without_hoist(scn).simulate(kind)
    assert a.status == b.status == "ok"
    assert np.array_equal(a.time, b.time)  # the jittered sampling instants
    assert np.array_equal(a.state, b.state) and np.array_equal(a.force, b.force)
    assert a.metrics == b.metrics
    assert "x_measured" in b.telemetry
    for name, col in b.telemetry.items():
        assert np.array_equal(a.telemetry[name], col, equal_nan=True), name
    assert np.all(a.telemetry["rope_length"] == 0.4)
    assert np.all(a.telemetry["rope_length_measured"] == 0.4)
    assert np.all(np.isnan(a.telemetry["hoist_command"]))  # the brake, not the drive
    # the drive's lag moved the applied force away from the command: the effects acted
    assert np.max(np.abs(a.force - a.telemetry["guarded_command"])) > 1.0


def test_locked_hoist_digital_stop_row_equals_the_fixed_rope():
    """A digital run pushed into the hard stop (drive delay and substeps: events between
    grid points): the stop row and the metrics are the fixed-rope run's."""
    over = {"controller.kind": "open-loop", "open_loop": [{"time": 0.0, "force": 40.0}],
            "drive.delay": 0.0015, "drive.lag": 0.01, "simulation.substeps": 3,
            "simulation.t_final": 3.0, "hoist.present": True, "hoist.locked": True}
    scn = load_scenario("exp1", over)
    a, b = scn.simulate(), _without_hoist(scn).simulate()
    assert a.status == b.status == "diverged" and a.message == b.message
    assert "hard stop" in a.message
    assert np.array_equal(a.time, b.time) and np.array_equal(a.state, b.state)
    assert np.array_equal(a.force, b.force) and a.metrics == b.metrics
    assert np.isnan(a.telemetry["command"][-1]) and np.isnan(b.telemetry["command"][-1])


def test_neutral_digital_loop_equals_the_ideal_hoisting_loop():
    """The free hoist (transport-lower, rope moving 0.4 -> 0.9 m): a digital loop whose
    only effect cannot act (a 1e9 N trolley limit) gives the ideal hoisting loop's run bit
    for bit (trajectory, rope, hoist force, tension, metrics)."""
    base = {"simulation.t_final": 4.0}
    ideal = load_scenario("transport-lower", base).simulate()
    neutral = load_scenario("transport-lower", {**base, "drive.force_limit": 1e9}).simulate()
    assert ideal.status == neutral.status == "ok"
    assert np.array_equal(ideal.state, neutral.state)
    assert np.array_equal(ideal.force, neutral.force) and ideal.metrics == neutral.metrics
    for name, col in ideal.telemetry.items():
        assert np.array_equal(neutral.telemetry[name], col), name
    assert ideal.telemetry["rope_length"][-1] > 0.85  # the rope did move


def test_quantised_hoist_encoder_moves_the_laws_rope_by_at_most_half_a_count():
    """The gain-scheduled LQR reads the rope through ``measured_rope_slot``: with a 1 mm
    hoist encoder the l it used (its telemetry ``scheduled_rope``) is the encoder's reading,
    a whole number of counts, within half a count of the true rope at every sample; the
    bound is attained (the error reaches 0.45 count), so the quantisation acted."""
    res = 1e-3
    r = load_scenario("transport-lower", {"simulation.t_final": 4.0,
                                          "hoist.encoder_resolution": res}).simulate(
        "lqr_scheduled")
    assert r.status == "ok"
    used = r.telemetry["scheduled_rope"]
    assert np.array_equal(used, r.telemetry["rope_length_measured"])
    counts = used / res
    assert np.max(np.abs(counts - np.round(counts))) < 1e-9
    err = np.abs(used - r.telemetry["rope_length"])
    assert np.max(err) <= 0.5 * res * (1 + 1e-12) + 1e-15
    assert np.max(err) > 0.45 * res
    assert r.telemetry["rope_length"][-1] > 0.85


def test_hoist_encoder_noise_and_seed_determinism():
    """Encoder noise (sigma 0.5 mm) with jitter: the same seed gives the same run bit for
    bit, another seed another run; the reading's error has the stated sigma (within 15 %
    over ~4000 samples, with the quantisation off)."""
    over = {"simulation.t_final": 4.0, "hoist.encoder_noise": 5e-4, "timing.jitter": 2e-4,
            "simulation.seed": 11}
    a = load_scenario("transport-lower", over).simulate("lqr_scheduled")
    b = load_scenario("transport-lower", over).simulate("lqr_scheduled")
    c = load_scenario("transport-lower", {**over, "simulation.seed": 12}).simulate(
        "lqr_scheduled")
    assert np.array_equal(a.state, b.state) and np.array_equal(a.time, b.time)
    assert a.metrics == b.metrics
    for name, col in a.telemetry.items():
        assert np.array_equal(b.telemetry[name], col), name
    assert not np.array_equal(a.state, c.state)
    e = a.telemetry["rope_length_measured"] - a.telemetry["rope_length"]
    assert np.std(e) == pytest.approx(5e-4, rel=0.15)


def test_hoist_force_limit_holds_at_every_recorded_step():
    """A 14 N hoist drive with a lag, lifting 0.9 -> 0.4 m fast: the command exceeds the
    limit (the loop asks for more) but the applied hoist force stays within it at every
    recorded step, and it is at the limit for a while (the limit acted)."""
    lim = 14.0
    r = load_scenario("transport-lift", {"simulation.t_final": 4.0, "hoist.force_limit": lim,
                                         "hoist.drive_lag": 0.005, "hoist.speed": 0.6,
                                         "hoist.acceleration": 3.0}).simulate("pd")
    assert r.status == "ok", r.message
    applied = r.telemetry["hoist_force"]
    assert np.max(np.abs(applied)) <= lim
    assert np.max(np.abs(r.telemetry["hoist_command"])) > lim + 1.0
    assert np.sum(np.abs(applied) > lim - 1e-9) >= 10


def test_hoist_drive_delay_applies_the_command_whole_periods_later():
    """A 3 ms hoist drive delay at 1 kHz, no lag: the hoist force applied at sample k is
    the command of sample k - 3, clipped to the limit (exactly); before the first command
    arrives the drive holds the nominal load, -m g."""
    r = load_scenario("transport-lower", {"simulation.t_final": 2.0,
                                          "hoist.drive_delay": 0.003}).simulate("pd")
    assert r.status == "ok"
    applied, cmd = r.telemetry["hoist_force"], r.telemetry["hoist_command"]
    lim = 30.0
    assert np.array_equal(applied[3:], np.clip(cmd[:-3], -lim, lim))
    assert np.all(applied[:3] == -9.8)
    assert not np.array_equal(applied[3:], np.clip(cmd[3:], -lim, lim))


def test_hoist_drive_lag_is_the_exact_first_order_step():
    """A 20 ms hoist lag, substeps = 1 (one segment per period): the applied hoist force
    follows ``F_k = F_{k-1} - (u_k - F_{k-1}) expm1(-T/tau)`` with ``u_k`` the clipped
    command of sample k (to rounding: 1e-12 of the 30 N limit); the last instant closes
    the horizon with no time left (dt = 0: the force is the previous one, as the
    fixed-rope loop records it)."""
    T, tau = 1e-3, 0.02
    r = load_scenario("transport-lower", {"simulation.t_final": 2.0,
                                          "hoist.drive_lag": tau}).simulate("pd")
    assert r.status == "ok"
    f, u = r.telemetry["hoist_force"], np.clip(r.telemetry["hoist_command"], -30, 30)
    pred = f[:-2] - (u[1:-1] - f[:-2]) * math.expm1(-T / tau)
    assert np.max(np.abs(f[1:-1] - pred)) < 30 * 1e-12
    assert f[-1] == f[-2]
    assert np.max(np.abs(f - u)) > 1.0  # the lag held the force back


@pytest.mark.parametrize("overrides, msg", [
    ({"hoist.encoder_resolution": 0.5}, "hoist.encoder_resolution = 0.5: must be less than "
                                        "or equal to 0.1"),
    ({"hoist.encoder_noise": -1e-3}, "hoist.encoder_noise = -0.001: must be greater than or "
                                     "equal to 0"),
    ({"hoist.drive_lag": 11.0}, "hoist.drive_lag = 11.0: must be less than or equal to 10"),
    ({"hoist.drive_delay": 2.0}, "hoist.drive_delay = 2.0: must be less than or equal to 1"),
    ({"hoist.drive_slew_rate": 0.0}, "hoist.drive_slew_rate = 0.0: must be greater than 0"),
    ({"hoist.drive_foo": 1.0}, "unknown key 'hoist.drive_foo'"),
    ({"simulation.mode": "continuous", "hoist.drive_lag": 0.01},
     "the hoist encoder and drive keys (hoist.encoder_*, hoist.drive_*) exist only in "
     "sampled mode"),
])
def test_bad_hoist_digital_keys_are_one_line_input_errors(overrides, msg):
    with pytest.raises(InputError) as exc:
        load_scenario("transport-lower", overrides)
    assert msg in str(exc.value) and "\n" not in str(exc.value), str(exc.value)


def test_bad_hoist_digital_key_on_the_cli_exits_2_with_one_line(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "antiswing", "simulate", "transport-lower",
                           "--set", "hoist.encoder_resolution=0.5"], capture_output=True,
                          text=True, cwd=tmp_path, timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "hoist.encoder_resolution = 0.5" in lines[0]
    assert "0.1" in lines[0] and "Traceback" not in proc.stderr
    assert list(tmp_path.iterdir()) == []
