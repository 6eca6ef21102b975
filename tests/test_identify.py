"""antiswing identify: recovery of a known crane from synthetic logs, and bad logs."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import antiswing as asw
from antiswing import identify as idf
from antiswing.cli import main
from antiswing.errors import InputError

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
    return [(ti, 5.0 * math.cos(2 * ti), 0.01 * ti * ti, 0.01 * math.sin(3 * ti)) for ti in t]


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
     "LOG: force is zero throughout: with no input"),
    (lambda p: _csv(p / "g2.csv", ["time", "force", "x", "theta"],
                    [(r[0], 5.0, r[2], r[3]) for r in _good_rows()]),
     "LOG: force is constant (5 N) throughout: one force level cannot tell the masses"),
    (lambda p: _csv(p / "g3.csv", ["time", "force", "x", "theta"],
                    [(r[0], r[1], 0.25, r[3]) for r in _good_rows()]),
     "LOG: x is constant (0.25 m) while theta moves: the trolley does not move"),
    (lambda p: _csv(p / "g4.csv", ["time", "force", "x_measured", "theta_measured"],
                    [(r[0], r[1], r[2], 0.0) for r in _good_rows()]),
     "LOG: theta_measured is constant (0 rad) while x_measured moves"),
    (lambda p: _csv(p / "g5.csv", ["time", "command", "x"],
                    [(r[0], 0.0, r[2]) for r in _good_rows()]),
     "LOG: command is zero throughout"),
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


# --- intervals: the quantisation-aware covariance -------------------------------------

def test_grid_step_finds_the_count_and_refuses_unquantised_signals():
    rng = np.random.default_rng(3)
    y = np.cumsum(rng.normal(0.0, 3e-4, 500))
    q = 1e-4
    assert idf.grid_step(np.floor(y / q + 0.5) * q) == pytest.approx(q, rel=1e-9)
    assert idf.grid_step(y) == 0.0  # continuous values: no grid
    assert idf.grid_step(np.zeros(10)) == 0.0


@pytest.mark.parametrize("dither", [0.0, 0.3, 0.5])
def test_quantised_covariance_matches_the_rounding_errors_it_models(dither):
    # a signal that moves (a ramp and a swing) and then stands still for a third of the
    # log, rounded to a count q after Gaussian noise (dither, in counts); the covariance
    # of the linearised estimate delta = B J^T W e over many random grid offsets (and
    # noise draws) is what quantised_covariance must predict; Gauss-Newton's s^2 B counts
    # the still third as independent rows
    rng = np.random.default_rng(11)
    n, q = 600, 1e-3
    t = np.linspace(0.0, 3.0, n)
    y = np.where(t < 2.0, 0.02 * t + 0.004 * np.sin(7.0 * t), 0.04 + 0.004 * np.sin(14.0))
    J = np.column_stack([np.ones(n), t, np.sin(3.0 * t), np.minimum(t, 2.0)])
    w = 1.0 / q  # the channel's weight (1 / noise level), as in identify
    Jw = J * w
    B = np.linalg.inv(Jw.T @ Jw)
    sig = dither * q
    draws = 4000
    D = np.empty((draws, J.shape[1]))
    for i in range(draws):
        u = rng.uniform(0.0, q)
        v = y + u + sig * rng.normal(size=n)
        e = np.floor(v / q + 0.5) * q - (y + u)
        D[i] = B @ (Jw.T @ (w * e))
    emp = np.cov(D.T)
    # residuals with the channel's variance q^2/12 + sig^2 per degree of freedom
    s2 = q * q / 12.0 + sig * sig
    r = rng.normal(size=n)
    r *= math.sqrt(s2 * (n - J.shape[1]) / float(r @ r)) * w
    logged = np.floor((y + 0.3 * q) / q + 0.5) * q
    cov, info = idf.quantised_covariance(Jw, r, [w], [(0, n)], [(logged, y)], B)
    assert info[0]["count"] == pytest.approx(q, rel=1e-9)
    assert info[0]["white_sigma"] == pytest.approx(sig, abs=1e-6 * q)
    # the standard errors to the Monte Carlo's precision (4000 draws: ~1.1 % on a
    # standard error; the series' tail, < 1 % of the variance, is counted as white)
    assert np.sqrt(np.diag(cov)) == pytest.approx(np.sqrt(np.diag(emp)), rel=0.05)
    gn = np.sqrt(np.diag(s2 * w * w * B))
    if dither == 0.0:
        # the still third reads one count: its errors are one error, and the constant
        # and the still-level columns are far less certain than white errors say
        assert np.sqrt(emp[0, 0]) > 2.0 * gn[0]
    elif dither == 0.5:
        # noise of half a count whitens the rounding (exp(-4 pi^2 0.25) = 5e-5)
        assert np.sqrt(np.diag(cov)) == pytest.approx(gn, rel=0.02)


def test_intervals_method_choice_and_refusal(noiseless):
    assert noiseless.interval_method == "quantised"
    with pytest.raises(InputError, match="intervals = 'wald': must be one of"):
        idf.identify(noiseless.log, base(), intervals="wald")


# --- the drive: a delay that is not whole log rows ------------------------------------

def sampled_drive_log(D, tau, h=0.002, n=600, noise=0.0, seed=0):
    """Command and force of a first-order drive (tau dF/dt = u(t - D) - F) with the force
    sampled at each row's instant, written by scipy's DOP853 segment by segment (between
    the delayed command's changes), not by antiswing's drive_step."""
    from scipy.integrate import solve_ivp

    t = np.arange(n) * h
    u = 5.0 * np.sin(2 * math.pi * 0.7 * t) + 3.0 * np.sign(np.sin(2 * math.pi * 1.9 * t + 0.3))
    # the command of row i acts from t_i + D; before the first one, 0
    change = t + D
    F = np.empty(n)
    y, now = 0.0, 0.0
    for i in range(n):
        stops = [c for c in change if now < c < t[i]] + [t[i]]
        for stop in stops:
            j = int(np.searchsorted(change, now, side="right")) - 1
            v = u[j] if j >= 0 else 0.0
            if stop > now:
                sol = solve_ivp(lambda _, x, v=v: [(v - x[0]) / tau], (now, stop), [y],
                                method="DOP853", rtol=1e-12, atol=1e-14)
                y, now = float(sol.y[0, -1]), stop
        F[i] = y
    rng = np.random.default_rng(seed)
    return idf.Log(time=t, force=F + noise * rng.normal(size=n), x=np.zeros(n), theta=None,
                   command=u)


def test_fractional_delay_from_a_sampled_force_log():
    h = 0.002
    # noiseless: the delay of 2.5 log intervals and the lag, to the integrator's accuracy
    d = idf.fit_drive(sampled_drive_log(2.5 * h, 0.02), force_log="sampled")
    assert d["delay"] == pytest.approx(2.5 * h, rel=1e-8)
    assert d["delay_rows"] == pytest.approx(2.5, rel=1e-8)
    assert d["lag"] == pytest.approx(0.02, rel=1e-8)
    # with force noise (0.01 N): inside the intervals, which resolve a fraction of a row
    d = idf.fit_drive(sampled_drive_log(2.5 * h, 0.02, noise=0.01, seed=4),
                      force_log="sampled")
    lo, hi = d["delay_interval"]
    assert lo <= 2.5 * h <= hi and lo <= d["delay"] <= hi
    assert hi - lo < 0.2 * h
    lo, hi = d["lag_interval"]
    assert lo <= 0.02 <= hi
    # a whole-row delay still comes out whole (exactly, noiseless)
    d = idf.fit_drive(sampled_drive_log(2 * h, 0.02), force_log="sampled")
    assert d["delay"] == pytest.approx(2 * h, rel=1e-12)


def test_fractional_delay_in_an_applied_force_log_is_known_to_its_row():
    # simulate's force column is the force applied right after each instant: a delay of
    # 2.5 periods gives the sequence of 3 whole periods (the fraction cannot be seen),
    # and the interval says so: it spans (2, 3] periods
    T = 0.002
    cols = truth_scenario({"drive.lag": 0.02, "drive.delay": 2.5 * T}).simulate().columns()
    d = idf.fit_drive(log_of(cols, command=True))
    lo, hi = d["delay_interval"]
    assert d["delay"] == pytest.approx(3 * T, abs=1e-12)
    assert lo <= 2.5 * T <= hi
    assert lo == pytest.approx(2 * T, abs=1e-6 * T) and hi == pytest.approx(3 * T, abs=1e-12)
    assert d["lag"] == pytest.approx(0.02, rel=1e-9)
    with pytest.raises(InputError, match="force_log = 'measured': must be one of"):
        idf.fit_drive(log_of(cols, command=True), force_log="measured")


@pytest.mark.slow
def test_a_fit_stuck_in_a_local_minimum_is_restarted_and_covers_the_truth():
    # run 20 of the fine-sensor coverage campaign (docs/make_identify.py draws it from
    # the generator [20261215, 0, 20]): from the first start the fit stops at l = 0.23 m,
    # M = 2.2 kg (truth 0.75 m, 8.9 kg) with residuals of 17 mm (the counts are 10 um)
    ranges = [(0.5, 1.2), (0.5, 2.0), (5.0, 9.0), (1.0, 4.0), (-1.5, -0.2), (0.01, 0.1)]
    rng = np.random.default_rng([20261215, 0, 20])
    truth = dict(zip(TRUTH, (float(rng.uniform(lo, hi)) for lo, hi in ranges), strict=True))
    ov = {KEYS[k]: v for k, v in truth.items()}
    ov.update({"simulation.t_final": 4.0, "simulation.control_period": 0.002,
               "controller.kind": "pd", "initial.swing_deg": float(rng.uniform(-5, 5)),
               "simulation.seed": 1020, **NOISE})
    cols = asw.load_scenario("exp1", ov).simulate().columns()
    res = idf.identify(log_of(cols, measured=True), base())
    lag1 = res.internals["lag1"]
    assert lag1[0] > idf.RESTART_LAG1  # the first start's residuals are far from white
    assert res.internals["starts"] >= 2 and abs(lag1[-1]) < 0.1
    for k, v in truth.items():
        lo, hi = res.interval(k)
        assert lo <= v <= hi, (k, lo, v, hi)
    assert res.residual_rms["x"] < 1e-5  # the counts' level (10 um / sqrt(12) = 2.9 um)


def test_cli_force_log_flag(tmp_path, capsys):
    log = write_sim_log(tmp_path, {"drive.lag": 0.02, "drive.delay": 0.005})
    out = tmp_path / "bad"
    assert main(["identify", str(log), "--out", str(out), "--force-log", "measured"]) == 2
    err = capsys.readouterr().err
    assert "--force-log" in err and "'measured'" in err and err.count("\n") == 1
    assert not out.exists()
    out = tmp_path / "id"
    assert main(["identify", str(log), "--out", str(out), "--force-log", "applied"]) == 0
    data = json.loads((out / "identify.json").read_text())
    drive = data["drive"]
    # one start sufficed (white residuals from the first)
    assert data["fit_starts"]["starts"] == 1
    assert abs(data["fit_starts"]["pass1_lag1"][0]) < idf.RESTART_LAG1
    # simulate's CSV is an applied-force log: a delay of 2.5 periods is known to its row
    assert drive["force_log"] == "applied"
    lo, hi = drive["delay_interval"]
    assert lo <= 0.005 <= hi and hi - lo == pytest.approx(0.002, rel=1e-6)
