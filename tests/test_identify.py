"""antiswing identify: recovery of a known crane from synthetic logs, and bad logs."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import antiswing as asw
from antiswing import identify as idf
from antiswing.cli import main

#: The crane the logs come from (every parameter differs from exp1, the base).
TRUTH = {"rope_length": 0.65, "payload_mass": 1.4, "trolley_mass": 6.0,
         "friction_static": 3.0, "friction_quadratic": -1.0, "pivot_damping": 0.05}
KEYS = {k: s for k, s, _, _ in idf.PARAMETERS}
#: A short move: 3 s at 500 Hz (1,501 rows), PD law, 3 deg initial swing.
MOVE = {"simulation.t_final": 3.0, "simulation.control_period": 0.002,
        "controller.kind": "pd", "initial.swing_deg": 3.0}
NOISE = {"sensors.encoder_resolution": 1e-5, "sensors.angle_noise_deg": 0.05}


def truth_scenario(extra=None):
    ov = {KEYS[k]: v for k, v in TRUTH.items()}
    ov.update(MOVE)
    ov.update(extra or {})
    return asw.load_scenario("exp1", ov)


def base():
    return asw.load_scenario("exp1", {"simulation.control_period": 0.002})


def log_of(columns, measured=False, command=False):
    xs = "x_measured" if measured else "x"
    ths = "theta_measured" if measured else "theta"
    return idf.Log(time=columns["time"], force=columns["force"], x=columns[xs],
                   theta=columns[ths], command=columns["command"] if command else None)


@pytest.fixture(scope="module")
def noiseless():
    cols = truth_scenario().simulate().columns()
    return idf.identify(log_of(cols), base())


def test_noiseless_log_recovers_truth(noiseless):
    for k, v in TRUTH.items():
        est = noiseless.value(k)
        lo, hi = noiseless.interval(k)
        # the fit runs the same kernel on the same grid: round-off is all that is left
        assert abs(est - v) <= 1e-6 * abs(v), (k, est, v)
        # inside the interval up to that round-off (the interval itself is round-off wide)
        assert lo - 1e-9 * abs(v) <= v <= hi + 1e-9 * abs(v), (k, lo, v, hi)
        assert noiseless.identified[noiseless.names.index(k)]
    assert noiseless.residual_rms["x"] < 1e-12
    assert noiseless.residual_rms["theta"] < 1e-12


def test_swing_frequency_guess_is_near_the_pendulum(noiseless):
    # the guess lies between g/omega^2 of the trolley-free and the trolley-held pendulum
    l0 = noiseless.initial_guess["rope_length"]
    assert noiseless.initial_guess["rope_length_from"].startswith("swing frequency")
    M, m = TRUTH["trolley_mass"], TRUTH["payload_mass"]
    assert TRUTH["rope_length"] * M / (M + m) * 0.9 <= l0 <= TRUTH["rope_length"] * 1.1


@pytest.mark.parametrize("seed", [1, 2])
def test_noisy_quantised_log_truth_inside_intervals(seed):
    cols = truth_scenario({**NOISE, "simulation.seed": seed}).simulate().columns()
    res = idf.identify(log_of(cols, measured=True), base())
    for k, v in TRUTH.items():
        lo, hi = res.interval(k)
        assert lo <= v <= hi, (k, lo, v, hi)
        assert res.identified[res.names.index(k)], k
    # the channel weights are the noise levels: the angle noise is 0.05 deg (white), the
    # encoder's error uniform in +-res/2 (RMS res/sqrt(12))
    assert res.noise_sigma["theta"] == pytest.approx(math.radians(0.05), rel=0.1)
    assert res.noise_sigma["x"] == pytest.approx(1e-5 / math.sqrt(12), rel=0.2)


def scipy_log(rng, t_final=3.0, T=0.002):
    """A log of the truth crane under a piecewise-constant force, written by scipy's
    DOP853 (rtol 1e-12) over dynamics.accelerations: no RK4, no antiswing loop."""
    from scipy.integrate import solve_ivp

    from antiswing.dynamics import accelerations
    from antiswing.params import pack_plant

    scen = truth_scenario()
    p = pack_plant(scen.plant, scen.friction)
    t = np.arange(int(round(t_final / T)) + 1) * T
    # a rich open-loop profile: steps that start, push, reverse and brake the trolley
    levels = np.array([8.0, 5.0, -2.0, -7.0, 3.0, 0.0])
    F = levels[np.minimum((t / (t_final / levels.size)).astype(int), levels.size - 1)]
    y = np.array([-0.3, 0.0, math.radians(3.0), 0.0])
    out = [y.copy()]
    for i in range(t.size - 1):
        def rhs(_, s, f=F[i]):
            a, b = accelerations(s[0], s[1], s[2], s[3], f, p)
            return [s[1], a, s[3], b]
        sol = solve_ivp(rhs, (t[i], t[i + 1]), y, method="DOP853", rtol=1e-12, atol=1e-14)
        y = sol.y[:, -1]
        out.append(y.copy())
    Y = np.array(out)
    return t, F, Y


@pytest.fixture(scope="module")
def scipy_logged():
    return scipy_log(np.random.default_rng(0))


def test_log_from_another_integrator_noiseless(scipy_logged):
    t, F, Y = scipy_logged
    res = idf.identify(idf.Log(time=t, force=F, x=Y[:, 0], theta=Y[:, 2]), base())
    for k, v in TRUTH.items():
        # RK4 at 2 ms against DOP853 at 1e-12: the discretisation error is ~1e-9 of the
        # signals, so the estimates agree to better than 1e-5 relative
        assert res.value(k) == pytest.approx(v, rel=1e-5, abs=1e-7), k


def test_log_from_another_integrator_with_noise_inside_intervals(scipy_logged):
    t, F, Y = scipy_logged
    rng = np.random.default_rng(7)
    x = np.round((Y[:, 0] + 0.0) / 1e-5) * 1e-5
    th = Y[:, 2] + rng.normal(0.0, math.radians(0.05), t.size)
    res = idf.identify(idf.Log(time=t, force=F, x=x, theta=th), base())
    for k, v in TRUTH.items():
        lo, hi = res.interval(k)
        assert lo <= v <= hi, (k, lo, v, hi)


def test_drive_delay_and_lag_recovered():
    cols = truth_scenario({"drive.lag": 0.02, "drive.delay": 0.004}).simulate().columns()
    d = idf.fit_drive(log_of(cols, command=True))
    assert d["delay"] == pytest.approx(0.004, abs=1e-12)
    assert d["lag"] == pytest.approx(0.02, rel=1e-5)
    lo, hi = d["lag_interval"]
    assert lo <= 0.02 <= hi
    # with the applied force as the input the plant is still identified exactly
    res = idf.identify(log_of(cols, command=True), base())
    assert res.drive["delay_rows"] == 2
    for k, v in TRUTH.items():
        assert abs(res.value(k) - v) <= 1e-6 * abs(v), k


def test_without_theta_only_x_is_fitted_and_still_identifies():
    # hanging at rest at the start (the assumption a log without theta makes): the swing
    # still acts on the trolley through m g theta, so x alone pins every parameter
    cols = truth_scenario({**NOISE, "initial.swing_deg": 0.0}).simulate().columns()
    log = idf.Log(time=cols["time"], force=cols["force"], x=cols["x_measured"], theta=None)
    res = idf.identify(log, base())
    assert "theta0" not in res.names and "theta" not in res.residual_rms
    assert res.fitted["fixed"]["theta0"] == 0.0
    for k, v in TRUTH.items():
        lo, hi = res.interval(k)
        assert lo <= v <= hi, (k, lo, v, hi)


# --- the command ---------------------------------------------------------------------

def write_sim_log(tmp_path, extra=None):
    """The CSV `antiswing simulate --out` writes, as it is."""
    scen = truth_scenario({**NOISE, **(extra or {})})
    res = scen.simulate()
    path = tmp_path / "log.csv"
    res.to_csv(path)
    return path


def test_cli_accepts_a_simulate_csv_and_writes_a_loadable_scenario(tmp_path, capsys):
    log = write_sim_log(tmp_path)
    out = tmp_path / "id"
    assert main(["identify", str(log), "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(idf.OUTPUTS)
    data = json.loads((out / "identify.json").read_text())
    assert data["sources"] == {"force": "force", "x": "x_measured", "theta": "theta_measured"}
    scen = asw.load_scenario(out / "identified.toml")
    for k, skey in KEYS.items():
        sec, key = skey.split(".")
        est = data["parameters"][k]["estimate"]
        assert getattr(getattr(scen, sec), key) == pytest.approx(est, rel=1e-15), k
        lo, hi = data["parameters"][k]["interval"]
        assert lo <= TRUTH[k] <= hi, k
    assert scen.model.rope_length == pytest.approx(data["parameters"]["rope_length"]
                                                   ["estimate"], rel=1e-15)
    # the guard's plant ranges are the intervals
    for k in ("trolley_mass", "payload_mass", "rope_length"):
        assert getattr(scen.guard, k) == tuple(data["parameters"][k]["interval"]), k
    assert scen.guard.pivot_damping_max == data["parameters"]["pivot_damping"]["interval"][1]
    text = (out / "identified.toml").read_text()
    lo, hi = data["parameters"]["rope_length"]["interval"]
    assert f"--vary plant.rope_length={lo:.6g}:{hi:.6g}" in text
    # a second run is refused (nothing replaced), --overwrite replaces
    before = (out / "identify.json").read_bytes()
    assert main(["identify", str(log), "--out", str(out)]) == 2
    assert "holds the results of an earlier run" in capsys.readouterr().err
    assert (out / "identify.json").read_bytes() == before
    assert main(["identify", str(log), "--out", str(out), "--overwrite", "--json"]) == 0


def _csv(path, header, rows):
    path.write_text(",".join(header) + "\n"
                    + "\n".join(",".join(str(v) for v in r) for r in rows) + "\n")
    return path


def _good_rows(n=200):
    t = np.arange(n) * 0.01
    return [(ti, 5.0, 0.01 * ti * ti, 0.01 * math.sin(3 * ti)) for ti in t]


@pytest.mark.parametrize("make, expect", [
    (lambda p: p / "nope.csv", "no such file"),
    (lambda p: _csv(p / "a.csv", ["time", "force", "theta"], _good_rows()),
     "missing column(s) x or x_measured [m]"),
    (lambda p: _csv(p / "b.csv", ["time", "x"], _good_rows()),
     "missing column(s) force or command [N]"),
    (lambda p: _csv(p / "c.csv", ["time", "force", "x", "theta"],
                    [r if i != 100 else (0.5, *r[1:]) for i, r in enumerate(_good_rows())]),
     "time is not strictly increasing at data row 101"),
    (lambda p: _csv(p / "d.csv", ["time", "force", "x", "theta"],
                    [r if i != 7 else (r[0], r[1], "nan", r[3])
                     for i, r in enumerate(_good_rows())]),
     "line 9, column x = 'nan': must be finite"),
    (lambda p: _csv(p / "e.csv", ["time", "force", "x", "theta"], _good_rows(20)),
     "20 data rows; at least 50 are needed"),
    (lambda p: _csv(p / "f.csv", ["time", "force", "x", "theta"],
                    [(r[0], r[1], 0.0, 0.0) for r in _good_rows()]),
     "the log shows no motion"),
    (lambda p: _csv(p / "g.csv", ["time", "force", "x", "theta"],
                    [(r[0], 0.0, r[2], r[3]) for r in _good_rows()]),
     "the force is zero throughout"),
    (lambda p: _csv(p / "h.csv", ["time [ms]", "force", "x", "theta"], _good_rows()),
     "unit 'ms' is not accepted; time must be in [s]"),
])
def test_bad_logs_one_line_exit_2_nothing_written(tmp_path, capsys, make, expect):
    log = make(tmp_path)
    out = tmp_path / "out"
    assert main(["identify", str(log), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert expect in err, err
    assert err.count("\n") == 1
    assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if "antiswing-tmp" in p.name]
