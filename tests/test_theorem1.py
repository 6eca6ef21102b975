"""Theorem 1 of Sun, Fang & Chen checked numerically, continuous mode (the paper's analysis).

Setting: the adaptive law (11)-(12) with the paper's gains (the defaults), the rail
``RailParams(distance=p_d, limit=chi)``, friction smoothing of the plant = that of the model
(eps is assumed known, footnote 1), ``solve_ivp``-style DOP853 with rtol = 1e-10,
atol = 1e-12; the result holds every solver step plus the output grid.

What is checked for every run (``check_theorem``):

* V of (16) recomputed here from the recorded state and omega_hat with the true parameters
  equals the telemetry ``lyapunov`` (rounding level);
* V is non-increasing (eq. 18), and V(t) - V(0) equals the integral of the right side of
  (17) carried by the engine (``certificate_integral``);
* |x| < chi at every recorded point, ``metrics['violated']`` is False (eq. 19);
* omega_hat_5 (f_r0) never increases and omega_hat_6 (k_r) never decreases: by (12),
  d/dt omega_hat_5 = -gamma_5 tanh(xdot/eps) xdot <= 0 and
  d/dt omega_hat_6 = gamma_6 |xdot| xdot^2 >= 0.  (So the friction "estimate" always
  moves towards *more* damping, never towards f_r0 > 0: the adaptive law does not learn
  the friction, it over-damps.)

Tolerances.  Each accepted step keeps the local error of every state below about
``atol + rtol |y|``.  V is, to leading order, a quadratic form in the states, so a relative
state error rtol gives a relative V error of about 2 rtol; we allow ``TOL_LOCAL = 10 rtol
max|V|`` between consecutive recorded points (a factor 5 for the dense output between steps
and the non-quadratic barrier / trig terms).  Over N steps uncorrelated local errors add up
like sqrt(N): ``V - V(0) - certificate`` must stay within ``10 rtol max|V| sqrt(N)``.
(Measured over the 200 random plants: V never increased between recorded points at all,
and the certificate mismatch stays below 0.002 rtol max|V| sqrt(N); a wrong factor in (16)
or (17) would show up at the 0.1-1 J level, far above these tolerances.)

Convergence (eq. 15).  Frictionless plants converge exponentially, at the slowest rate of
the closed loop linearised about the equilibrium with omega_hat frozen (measured within 5 %;
slowest plant seen: 0.066 1/s), so the state is within 1e-3 of the target after 90 s.

With the smoothed Coulomb friction ``f_r0 tanh(xdot/eps)``, eps = 0.01 m/s, convergence is
extremely slow: near rest the friction is a viscous term of f_r0/eps = 440
N s/m, and the estimate omega_hat_5 < 0 adds to it, against a spring of only
k_p/(1+kappa) = 18 N/m.  The trolley first slides into the "friction band"
|e_x| ~ (f_r0 - omega_hat_5)/K and then creeps with time constant
``tau_x = (k_d + (f_r0 - omega_hat_5)/eps) / (k_p/(1+kappa) + 2 k_e/(chi^2 - x_f^2))``
(~25.6 s for Experiment 1), while the swing, with d = 0, is damped only through that
nearly locked trolley: ``tau_theta = 2 c l/(m g)`` (amplitude; ~76 s for Experiment 1).
Experiment 1 with the default friction therefore reaches |e_x| <= 4 mm only after ~100 s
(the paper reports < 6 s on the testbed), and |e_x(15 s)| = 0.118 m.  Those rates are
asserted against the simulation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from antiswing import (
    AdaptiveController,
    Disturbance,
    FrictionParams,
    InitialParams,
    ModelParams,
    PlantParams,
    RailParams,
    SimulationSettings,
    simulate,
)
from antiswing.controllers import AdaptiveGains

RTOL = 1e-10
ATOL = 1e-12
GAINS = AdaptiveGains()  # the paper's Experiment 1 gains
OMEGA_HAT = ("mg", "ml", "m", "d_over_l", "f_r0", "k_r")
EPS = 0.01  # friction smoothing of plant and model


@dataclass
class Case:
    name: str
    plant: PlantParams
    friction: FrictionParams
    rail: RailParams
    initial: InitialParams = InitialParams()

    def __str__(self) -> str:
        p, f, r = self.plant, self.friction, self.rail
        return (f"{self.name}: M={p.trolley_mass:.3f} m={p.payload_mass:.3f} "
                f"l={p.rope_length:.3f} d={p.pivot_damping:.4f} f_r0={f.static:.3f} "
                f"k_r={f.quadratic:.3f} p_d={r.distance:.4f} chi={r.limit:.5f} "
                f"theta0={self.initial.swing_deg}")


EXP_RAIL = RailParams(distance=0.6, limit=0.302)
EXP1 = Case("exp1", PlantParams(), FrictionParams(), EXP_RAIL)
EXP2_1 = Case("exp2-case1", PlantParams(payload_mass=2.0, rope_length=0.7), FrictionParams(),
              EXP_RAIL)
EXP2_2 = Case("exp2-case2", PlantParams(), FrictionParams(), EXP_RAIL,
              InitialParams(swing_deg=3.4))
EXPERIMENTS = [EXP1, EXP2_1, EXP2_2]


def frictionless(case: Case) -> Case:
    return Case(case.name + "-frictionless", case.plant,
                FrictionParams(static=0.0, quadratic=case.friction.quadratic, smoothing=EPS),
                case.rail, case.initial)


def random_cases(seed: int, n: int, with_friction: bool = True) -> list[Case]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        m = rng.uniform(0.5, 3.0)
        l = rng.uniform(0.4, 1.5)
        M = rng.uniform(4.0, 12.0)
        f_r0 = rng.uniform(0.0, 5.0)
        k_r = rng.uniform(-1.0, 0.0)
        d = rng.uniform(0.0, 0.05)
        p_d = rng.uniform(0.2, 1.0)
        clearance = rng.uniform(1e-3, 0.2)  # chi - p_d/2
        out.append(Case(
            f"seed{seed}-{i}",
            PlantParams(trolley_mass=M, payload_mass=m, rope_length=l, pivot_damping=d),
            FrictionParams(static=f_r0 if with_friction else 0.0, quadratic=k_r,
                           smoothing=EPS),
            RailParams(distance=p_d, limit=p_d / 2 + clearance)))
    return out


def run(case: Case, t_final: float, grid: float, disturbances=()):
    ctl = AdaptiveController(model=ModelParams(smoothing=case.friction.smoothing),
                             rail=case.rail)
    s = SimulationSettings(mode="continuous", rtol=RTOL, atol=ATOL, t_final=t_final,
                           control_period=grid)
    return simulate(ctl, plant=case.plant, friction=case.friction, rail=case.rail,
                    initial=case.initial, settings=s, disturbances=disturbances)


def my_lyapunov(res, case: Case):
    """V of eq. (16) from the recorded states and omega_hat, true parameters; and the
    absolute sum of its terms (the scale of its rounding error)."""
    x, xd, th, thd = res.state.T
    p, f = case.plant, case.friction
    M, m, l, g, d = (p.trolley_mass, p.payload_mass, p.rope_length, p.gravity,
                     p.pivot_damping)
    k = GAINS.kappa
    chi, e = case.rail.limit, x - case.rail.target
    s, c = np.sin(th), np.cos(th)
    omega = np.array([m * g, m * l, m, d / l, f.static, f.quadratic])
    w_hat = np.column_stack([res.telemetry[f"omega_hat_{n}"] for n in OMEGA_HAT])
    terms = [0.5 * (M + m) * xd ** 2, m * g * l * (1 - c), m * l * xd * thd * c,
             0.5 * m * l * l * thd ** 2, 0.5 * k * (M + m * s * s) * xd ** 2,
             0.5 * GAINS.k_p * e ** 2,
             GAINS.k_e * (1 + k) * e ** 2 / (chi ** 2 - x ** 2),
             0.5 * (1 + k) * np.sum((omega - w_hat) ** 2 / np.asarray(GAINS.gamma), axis=1)]
    return sum(terms), sum(np.abs(t) for t in terms)


def my_dissipation_rate(res, case: Case):
    """-(right side of (17)) >= 0 [W] from the recorded states."""
    _, xd, th, thd = res.state.T
    return (GAINS.k_d * (1 + GAINS.k_theta * np.sin(th) ** 2) * (1 + GAINS.kappa) * xd ** 2
            + case.plant.pivot_damping * thd ** 2)


def kick_indices(res):
    """Indices i with time[i] == time[i+1]: the pre-kick point i, the post-kick point i+1."""
    return np.flatnonzero(np.diff(res.time) == 0.0)


def check_theorem(res, case: Case, expected_kicks: int = 0):
    """The finite-time claims of Theorem 1 on one run; returns a dict of measured margins."""
    where = str(case)
    assert res.status == "ok", f"{where}: {res.message}"
    t = res.time
    n_steps = res.info["solver_steps"]
    # the record holds every solver step and every grid point, in time order
    assert len(t) >= n_steps + 1, where
    assert np.all(np.diff(t) >= 0), where
    grid = np.arange(round(t[-1] / res.info["grid_spacing"]) + 1) * res.info["grid_spacing"]
    assert np.all(np.isin(grid, t)), where

    V = res.telemetry["lyapunov"]
    q = res.telemetry["certificate_integral"]
    V_mine, scale = my_lyapunov(res, case)
    # the library's V is (16): same formula, so agreement to rounding of its terms
    assert np.all(np.abs(V - V_mine) <= 1e-12 * scale + 1e-300), where

    kicks = kick_indices(res)
    assert len(kicks) == expected_kicks, where
    jumps = np.zeros_like(V)
    for i in kicks:
        jumps[i + 1:] += V[i + 1] - V[i]
        assert q[i + 1] == q[i], where  # the certificate integral does not jump

    V_max = float(np.max(np.abs(V)))
    tol_local = 10 * RTOL * V_max
    tol_global = tol_local * math.sqrt(n_steps)
    dV = np.diff(V)
    smooth = np.ones(len(dV), dtype=bool)
    smooth[kicks] = False
    # (18): non-increasing (between kicks)
    assert np.max(dV[smooth]) <= tol_local, (where, np.max(dV[smooth]), tol_local)
    # (17) integrated: V(t) - V(0) = integral of the right side of (17) (+ the kicks)
    mismatch = np.max(np.abs(V - V[0] - q - jumps))
    assert mismatch <= tol_global, (where, mismatch, tol_global)
    # ... and the integral itself is non-increasing
    assert np.max(np.diff(q)) <= tol_local, where

    # (19): the trolley never reaches the rail limit
    chi = case.rail.limit
    x = res.state[:, 0]
    assert np.all(np.abs(x) < chi), (where, np.max(np.abs(x)) - chi)
    assert res.metrics["violated"] is False, where
    assert res.metrics["upper_margin"] > 0 and res.metrics["lower_margin"] > 0, where

    # (12): the two friction estimates are monotone (up to the integration error)
    w5 = res.telemetry["omega_hat_f_r0"]
    w6 = res.telemetry["omega_hat_k_r"]
    assert np.all(np.diff(w5) <= 10 * (ATOL + RTOL * np.abs(w5[1:]))), where
    assert np.all(np.diff(w6) >= -10 * (ATOL + RTOL * np.abs(w6[1:]))), where
    return {"dV_max": float(np.max(dV[smooth])) / (RTOL * V_max),
            "mismatch": mismatch / (RTOL * V_max * math.sqrt(n_steps)),
            "upper_margin": res.metrics["upper_margin"]}


def max_abs_error(res, case: Case, t0: float, t1: float) -> np.ndarray:
    sel = (res.time >= t0) & (res.time <= t1)
    e = res.state[sel].copy()
    e[:, 0] -= case.rail.target
    return np.max(np.abs(e), axis=0)


# --------------------------------------------------------------------------------------
# the paper's experiments
# --------------------------------------------------------------------------------------

@pytest.mark.parametrize("case", EXPERIMENTS, ids=lambda c: c.name)
def test_experiments_lyapunov_and_rail(case):
    res = run(case, t_final=15.0, grid=0.01)
    check_theorem(res, case)
    # V strictly decreases overall: the trolley moved, and (25) bounds the drop from below
    V = res.telemetry["lyapunov"]
    assert V[-1] < V[0]


@pytest.mark.parametrize("case", [EXP1, frictionless(EXP1)], ids=lambda c: c.name)
def test_certificate_integral_against_independent_quadrature(case):
    # the engine integrates the right side of (17) as an ODE state; here the same rate is
    # recomputed from the recorded states and integrated by the trapezoid rule on the
    # 1 ms grid merged with the solver steps.  With h <= 1 ms and integrand time scales
    # >= 0.1 s the trapezoid error is < (h/0.1 s)^2 / 12 ~ 1e-5 relative; 1e-3 is safe.
    res = run(case, t_final=15.0, grid=1e-3)
    check_theorem(res, case)
    rate = my_dissipation_rate(res, case)
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1])
                                                * np.diff(res.time))])
    q = res.telemetry["certificate_integral"]
    drop = -q[-1]
    assert drop > 0
    assert np.max(np.abs(q + integral)) <= 1e-3 * drop
    # (25): k_d (1+kappa) int xdot^2 <= V(0) - V(t)
    V = res.telemetry["lyapunov"]
    xd = res.state[:, 1]
    lower = GAINS.k_d * (1 + GAINS.kappa) * np.sum(0.5 * (xd[1:] ** 2 + xd[:-1] ** 2)
                                                   * np.diff(res.time))
    assert lower <= (V[0] - V[-1]) * (1 + 1e-3)


@pytest.mark.parametrize("case", [frictionless(c) for c in EXPERIMENTS], ids=lambda c: c.name)
def test_experiments_converge_without_friction(case):
    # frictionless (quadratic drag k_r = -0.5 kept): within 100 s the state is within
    # 1e-4 (m, m/s, rad, rad/s) of the target (measured: ~1e-8 by 100 s; the slowest
    # random plant below is ~1e-5)
    res = run(case, t_final=100.0, grid=0.5)
    check_theorem(res, case)
    check_exponential_convergence(res, case)
    err_end = max_abs_error(res, case, 90.0, 100.0)
    assert np.all(err_end < 1e-4), err_end
    assert res.metrics["settling_time"] is not None
    assert res.metrics["settling_time"] < 30.0


def creep_predictions(res, case: Case, t0: float, t1: float):
    """Quasi-static creep model of the friction phase (module docstring)."""
    sel = (res.time >= t0) & (res.time <= t1)
    w5 = float(np.mean(res.telemetry["omega_hat_f_r0"][sel]))
    c = GAINS.k_d + (case.friction.static - w5) / case.friction.smoothing
    chi, x_f = case.rail.limit, case.rail.target
    K = GAINS.k_p / (1 + GAINS.kappa) + 2 * GAINS.k_e / (chi ** 2 - x_f ** 2)
    m, l, g = case.plant.payload_mass, case.plant.rope_length, case.plant.gravity
    tau_x = c / K
    # swing energy lost through the trolley at speed m g theta / c, plus the pivot:
    # d(amplitude^2)/dt = -(m g / (c l) + d/(m l^2)) amplitude^2
    lam_E = m * g / (c * l) + case.plant.pivot_damping / (m * l * l)
    return tau_x, 2.0 / lam_E, c, K


@pytest.mark.parametrize("case", EXPERIMENTS, ids=lambda c: c.name)
def test_experiments_with_friction_creep_at_the_predicted_rates(case):
    res = run(case, t_final=300.0, grid=0.1)
    check_theorem(res, case)
    t = res.time
    x, xd, th, thd = res.state.T
    e = x - case.rail.target
    m, l, g = case.plant.payload_mass, case.plant.rope_length, case.plant.gravity
    t0, t1 = 40.0, 120.0
    tau_x, tau_th, c, K = creep_predictions(res, case, t0, t1)
    sel = (t >= t0) & (t <= t1)
    # the trolley creeps from below and never overshoots in this window
    assert np.all(e[sel] < 0)
    tau_x_meas = -1.0 / np.polyfit(t[sel], np.log(-e[sel]), 1)[0]
    # pendulum amplitude from its energy with the trolley (nearly) at rest
    amp = np.sqrt(2 * (0.5 * m * l * l * thd ** 2 + m * g * l * (1 - np.cos(th))) / (m * g * l))
    tau_th_meas = -1.0 / np.polyfit(t[sel], np.log(amp[sel]), 1)[0]
    # the quasi-static model neglects the trolley's inertia (M / c ~ 0.015 s vs 25 s) and
    # tanh curvature (|xdot|/eps < 0.05): 3 % covers that and the swing ripple on e_x
    assert tau_x_meas == pytest.approx(tau_x, rel=0.03)
    assert tau_th_meas == pytest.approx(tau_th, rel=0.03)
    # arrival (|e_x| <= 4 mm) when the creep from t0 gets there
    i0 = int(np.searchsorted(t, t0))
    predicted_arrival = t[i0] + tau_x * math.log(abs(e[i0]) / 4e-3)
    assert res.metrics["arrival_time"] == pytest.approx(predicted_arrival, rel=0.02)
    # so the paper's "within 6 s" is far from what this friction model gives:
    assert res.metrics["arrival_time"] > 60.0
    # eventually everything converges (eq. 15), slowly: by 300 s the swing is inside
    # 0.5 deg and |e_x| inside 4 mm, and the errors keep shrinking
    assert res.metrics["settling_time"] is not None
    late, later = max_abs_error(res, case, 150, 200), max_abs_error(res, case, 250, 300)
    assert np.all(later < late)


# --------------------------------------------------------------------------------------
# Experiment 2, case 3: swing kicks
# --------------------------------------------------------------------------------------

def test_exp2_case3_kicks_add_exactly_their_energy():
    case = Case("exp2-case3", PlantParams(), FrictionParams(), EXP_RAIL)
    kicks = [Disturbance(time=5.0, swing_deg=2.5), Disturbance(time=8.5, swing_deg=2.5)]
    res = run(case, t_final=15.0, grid=0.01, disturbances=kicks)
    check_theorem(res, case, expected_kicks=2)
    V = res.telemetry["lyapunov"]
    idx = kick_indices(res)
    np.testing.assert_array_equal(res.time[idx], [5.0, 8.5])
    m, l, g = 1.0, 0.8, 9.8
    delta = math.radians(2.5) * math.sqrt(g / l)
    for i in idx:
        before, after = res.state[i], res.state[i + 1]
        # the kick changes thetadot only, by swing_deg * sqrt(g/l)
        np.testing.assert_array_equal(after[:3], before[:3])
        assert after[3] - before[3] == pytest.approx(delta, rel=1e-14)
        np.testing.assert_array_equal(
            [res.telemetry[f"omega_hat_{n}"][i + 1] for n in OMEGA_HAT],
            [res.telemetry[f"omega_hat_{n}"][i] for n in OMEGA_HAT])
        # (16) at fixed x, xdot, theta, omega_hat: only m l xdot thetadot cos(theta) and
        # m l^2 thetadot^2 / 2 of E_s change
        _, xd, th, thd = before
        expected = m * l * xd * math.cos(th) * delta + m * l * l * (thd * delta + 0.5 * delta ** 2)
        # V ~ 300 J is rounded to ~1e-13 J; the difference of two V's to a few 1e-13
        assert V[i + 1] - V[i] == pytest.approx(expected, rel=0, abs=1e-12 * abs(V[i]) + 1e-300)
        assert V[i + 1] > V[i]  # here both kicks add energy


# --------------------------------------------------------------------------------------
# random plants
# --------------------------------------------------------------------------------------

RANDOM_SEEDS = [101, 202, 303, 404]  # 4 batches x 50 = 200 plants


@pytest.mark.parametrize("seed", RANDOM_SEEDS)
def test_random_plants_lyapunov_rail_and_friction_band(seed):
    # 15 s horizon, 50 ms output grid (every solver step is recorded and checked anyway)
    worst = {"dV_max": -np.inf, "mismatch": 0.0, "band_ratio": 0.0}
    for case in random_cases(seed, 50):
        res = run(case, t_final=15.0, grid=0.05)
        m = check_theorem(res, case)
        worst["dV_max"] = max(worst["dV_max"], m["dV_max"])
        worst["mismatch"] = max(worst["mismatch"], m["mismatch"])
        # Friction band: once the transient is over, the spring K e_x can be balanced by
        # the (smoothed) Coulomb friction, the estimate's extra damping force |omega_hat_5|
        # and the payload's pull m g sin(theta), so |e_x| has entered
        #   |e_x| <= (f_r0 - omega_hat_5 + m g max|sin theta|) / K
        # and the trolley only creeps from there (no convergence within 15 s).
        # (Measured over these 200 plants: at most about half of that bound.)
        t = res.time
        tail = t >= t[-1] - 5.0
        chi, x_f = case.rail.limit, case.rail.target
        K = GAINS.k_p / (1 + GAINS.kappa) + 2 * GAINS.k_e / (chi ** 2 - x_f ** 2)
        pull = (case.plant.payload_mass * case.plant.gravity
                * np.max(np.abs(np.sin(res.state[tail, 2]))))
        band = (case.friction.static - res.telemetry["omega_hat_f_r0"][-1] + pull) / K
        ratio = abs(res.state[-1, 0] - x_f) / band
        assert ratio <= 1.0, (str(case), ratio)
        worst["band_ratio"] = max(worst["band_ratio"], ratio)
    # the tolerances are generous against what the integrator actually delivers
    assert worst["dV_max"] < 1.0 and worst["mismatch"] < 1.0, worst


def linear_decay_rate(case: Case, w_hat) -> float:
    """-max Re(eig) of the closed loop (1)-(2) + (11) linearised about the equilibrium.

    Near rest d(omega_hat)/dt = Gamma phi xdot is second order in the state, so omega_hat
    is frozen at its limit and (11) is linear: F = -K e_x - (k_d + (f_r0 - w5)/eps) xdot
    - r w1 theta - r w4 thetadot, r = kappa/(1+kappa), K = k_p/(1+kappa) + 2 k_e /
    (chi^2 - x_f^2) (the barrier's stiffness at x_f); the f_r0/eps term is the plant's
    friction linearised.  Plant: M xdd = F + m g theta + (d/l) thetadot (eq. 28) and
    l thdd = -xdd - g theta - d thetadot/(m l) (eq. 27).
    """
    M, m, l, g, d = (case.plant.trolley_mass, case.plant.payload_mass, case.plant.rope_length,
                     case.plant.gravity, case.plant.pivot_damping)
    r = GAINS.kappa / (1 + GAINS.kappa)
    chi, x_f = case.rail.limit, case.rail.target
    K = GAINS.k_p / (1 + GAINS.kappa) + 2 * GAINS.k_e / (chi ** 2 - x_f ** 2)
    c = GAINS.k_d + (case.friction.static - w_hat[4]) / case.friction.smoothing
    F_row = np.array([-K, -c, -r * w_hat[0], -r * w_hat[3]])
    xdd = (F_row + np.array([0.0, 0.0, m * g, d / l])) / M
    thdd = -(xdd + np.array([0.0, 0.0, g, d / (m * l)])) / l
    A = np.array([[0.0, 1.0, 0.0, 0.0], xdd, [0.0, 0.0, 0.0, 1.0], thdd])
    return float(-np.max(np.linalg.eigvals(A).real))


def check_exponential_convergence(res, case: Case):
    """Eq. (15) for a frictionless plant: the linearisation about the equilibrium is
    Hurwitz, and the error decays at its slowest rate sigma until the solver's noise floor.

    Measured rate: log of the ratio of max ||X|| over [60, 70] s and [90, 100] s, over 30 s
    (X = [e_x, xdot, theta, thetadot]).  Faster modes have died out by 60 s; 10 % covers
    their residue and the slow drift of omega_hat (measured: within 5 % on 80 plants).
    Below 1e-8 the error is at the noise floor set by atol = 1e-12 and is not a rate.
    """
    w_hat = [res.telemetry[f"omega_hat_{n}"][-1] for n in OMEGA_HAT]
    sigma = linear_decay_rate(case, w_hat)
    assert sigma > 0, (str(case), sigma)
    t = res.time
    err = res.state.copy()
    err[:, 0] -= case.rail.target
    norm = np.linalg.norm(err, axis=1)
    a = norm[(t >= 60) & (t <= 70)].max()
    b = norm[(t >= 90) & (t <= 100)].max()
    if b > 1e-8:
        measured = math.log(a / b) / 30.0
        assert measured == pytest.approx(sigma, rel=0.10), (str(case), measured, sigma)
    # and in absolute terms: within 1e-3 (SI units) of the equilibrium after 90 s
    # (slowest plant seen: sigma = 0.066 1/s, ||X|| = 5e-4 at 100 s)
    assert b < 1e-3, (str(case), b)
    return sigma


@pytest.mark.parametrize("seed", [505, 606, 707, 808])
def test_random_frictionless_plants_converge(seed):
    # f_r0 = 0 (the quadratic drag and the pivot damping stay random): x -> p_d/2 and
    # theta, xdot, thetadot -> 0 exponentially, at the rate of the linearisation.
    for case in random_cases(seed, 20, with_friction=False):
        res = run(case, t_final=100.0, grid=0.5)
        check_theorem(res, case)
        check_exponential_convergence(res, case)
