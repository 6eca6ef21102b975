"""Control laws against the paper (Sun, Fang & Chen), each checked against an independent
implementation written here from the paper's text, never against numbers the library printed.

Covered: the LQR design behind the gains of (45) and the sign of the printed law, the rail
term phi(x) e_x of (45), the adaptive law (11)-(12), the SMC law of [36], gain validation,
and the sampled-mode calling convention (Python loop vs compiled loop).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import solve_continuous_are

import antiswing
from antiswing import (
    ActiveController,
    AdaptiveController,
    Controller,
    FrictionParams,
    InputError,
    ModelParams,
    PDController,
    PlantParams,
    RailParams,
    SimulationSettings,
    SMCController,
    closed_loop_eigenvalues,
    lqr_gains,
    simulate,
)
from antiswing.controllers import ActiveGains, AdaptiveGains
from antiswing.controllers.active import active_constraint_term
from antiswing.controllers.adaptive import rail_term
from antiswing.dynamics import derivative
from antiswing.params import pack_plant

PUBLISHED = np.array([8.1650, 16.2601, -19.8502, -4.2079])  # k1..k4 printed under (45)
Q_PAPER = np.diag([10.0, 20.0, 150.0, 0.0])
R_PAPER = 0.15
NO_FRICTION = FrictionParams(static=0.0, quadratic=0.0)


# --------------------------------------------------------------------------------------
# independent reference implementations (from the paper's text only)
# --------------------------------------------------------------------------------------

def my_linearisation(M, m, l, g):
    """(A, B) of (1)-(2) about the hanging rest state, friction and d dropped.

    (1)-(2) linearised: [[M+m, m l], [m l, m l^2]] [xdd, thdd] = [F, -m g l theta].
    Solved here with the mass matrix, not with the library's closed form.
    """
    mass = np.array([[M + m, m * l], [m * l, m * l * l]])
    stiff = np.array([[0.0, 0.0], [0.0, -m * g * l]])  # generalized forces per [x, theta]
    acc_q = np.linalg.solve(mass, stiff)  # d(acc)/d[x, theta]
    acc_f = np.linalg.solve(mass, np.array([1.0, 0.0]))  # d(acc)/dF
    A = np.zeros((4, 4))
    A[0, 1] = 1.0
    A[2, 3] = 1.0
    A[1, 0], A[1, 2] = acc_q[0]
    A[3, 0], A[3, 2] = acc_q[1]
    B = np.array([[0.0], [acc_f[0]], [0.0], [acc_f[1]]])
    return A, B


def my_lqr(M, m=1.0, l=0.8, g=9.8):
    A, B = my_linearisation(M, m, l, g)
    P = solve_continuous_are(A, B, Q_PAPER, np.array([[R_PAPER]]))
    K = (B.T @ P).ravel() / R_PAPER
    return K, A, B, P


def my_regressor(xd, th, thd, kappa, eps):
    """phi of eq. (10)."""
    s, c = math.sin(th), math.cos(th)
    r = kappa / (1.0 + kappa)
    return np.array([r * s * c, r * s * thd ** 2, r * xd * thd * s * c, r * c * thd,
                     -math.tanh(xd / eps), abs(xd) * xd])


def my_adaptive_terms(state, omega_hat, gains: AdaptiveGains, chi, x_f, eps):
    """The four terms of (11), separately (their absolute sum is the rounding scale)."""
    x, xd, th, thd = state
    e = x - x_f
    w = chi ** 2 - x ** 2
    phi = my_regressor(xd, th, thd, gains.kappa, eps)
    return np.array([
        -gains.k_p / (1.0 + gains.kappa) * e,
        -2.0 * gains.k_e * (w + x * e) / w ** 2 * e,
        -gains.k_d * (1.0 + gains.k_theta * math.sin(th) ** 2) * xd,
        -float(phi @ np.asarray(omega_hat)),
    ]), np.asarray(gains.gamma) * phi * xd


def my_smc(state, model: ModelParams, lam11, lam21, a21, k_s, x_f, switch):
    """The SMC law of [36] exactly as printed in Section 4; returns (F, r, |terms|)."""
    x, xd, th, thd = state
    M, m, l, g = model.trolley_mass, model.payload_mass, model.rope_length, model.gravity
    s, c = math.sin(th), math.cos(th)
    r = xd + lam11 * (x - x_f) + a21 * thd + lam21 * th
    G = (M + m * s * s) * l / (l - a21 * c)
    terms = np.array([-G * k_s * switch(r), -m * s * (g * c + l * thd ** 2),
                      -G * (lam11 * xd + lam21 * thd - a21 * g / l * s)])
    return float(terms.sum()), r, float(np.abs(terms).sum())


# --------------------------------------------------------------------------------------
# LQR design of (45)
# --------------------------------------------------------------------------------------

def test_linearisation_matches_library_form():
    # The library writes A, B in closed form; the mass-matrix solve here must agree to
    # rounding (entries are O(10), so 1e-12 absolute is a few ulps times the entries).
    from antiswing.controllers.active import linearized_model

    for M, m, l in [(7.0, 1.0, 0.8), (5.0, 1.0, 0.8), (11.0, 2.5, 1.3)]:
        A_ref, B_ref = my_linearisation(M, m, l, 9.8)
        A, B = linearized_model(ModelParams(trolley_mass=M, payload_mass=m, rope_length=l))
        np.testing.assert_allclose(A, A_ref, rtol=0, atol=1e-12)
        np.testing.assert_allclose(B, B_ref, rtol=0, atol=1e-12)


def test_published_lqr_gains_are_those_of_M_5():
    model5 = ModelParams(trolley_mass=5, payload_mass=1, rope_length=0.8, gravity=9.8)
    K, eig = lqr_gains(model5, [10, 20, 150, 0], 0.15)
    # "to 4 decimals": rounding to 4 decimals gives exactly the printed numbers
    np.testing.assert_array_equal(np.round(K, 4), PUBLISHED)
    # and my own Riccati solution gives the same gain (CARE solved to ~1e-12 relative)
    K_mine, A, B, _ = my_lqr(5.0)
    np.testing.assert_allclose(K, K_mine, rtol=1e-9)
    np.testing.assert_allclose(np.sort_complex(eig),
                               np.sort_complex(np.linalg.eigvals(A - B @ K_mine[None, :])),
                               rtol=1e-9)
    assert np.all(eig.real < 0)


def test_stated_testbed_M_7_does_not_reproduce_the_published_gains():
    model7 = ModelParams()  # M = 7 kg, m = 1 kg, l = 0.8 m, g = 9.8: Section 4's testbed
    K7, _ = lqr_gains(model7, [10, 20, 150, 0], 0.15)
    K7_mine, A, B, P = my_lqr(7.0)
    # my Riccati solution really solves the ARE (residual relative to |Q| ~ 1e-12)
    res = A.T @ P + P @ A - P @ B @ B.T @ P / R_PAPER + Q_PAPER
    assert np.max(np.abs(res)) < 1e-9 * np.max(np.abs(Q_PAPER))
    np.testing.assert_allclose(K7, K7_mine, rtol=1e-9)
    # k1 = sqrt(q11/R) for any M: the (1,1) entry of the ARE, with A's first column zero,
    # reads q11 = (PB)_1^2 / R.  So k1 matches the paper for M = 7 too ...
    assert K7_mine[0] == pytest.approx(math.sqrt(10 / 0.15), rel=1e-10)
    assert round(K7_mine[0], 4) == PUBLISHED[0]
    # ... but k2, k3, k4 of M = 7 are off by far more than the 4th decimal (> 0.5 each)
    assert np.all(np.abs(K7_mine[1:] - PUBLISHED[1:]) > 0.5)
    assert not np.array_equal(np.round(K7, 4), PUBLISHED)


# --------------------------------------------------------------------------------------
# sign of (45): printed vs LQR
# --------------------------------------------------------------------------------------

@pytest.mark.parametrize("M", [5.0, 7.0])
def test_printed_form_of_45_is_unstable_lqr_form_is_stable(M):
    model = ModelParams(trolley_mass=M)
    A, B = my_linearisation(M, 1.0, 0.8, 9.8)
    # printed: F = -k1 e - k2 xd + k3 th + k4 thd = -[k1, k2, -k3, -k4] X
    K_printed = PUBLISHED * np.array([1, 1, -1, -1])
    eig_printed_mine = np.linalg.eigvals(A - B @ K_printed[None, :])
    eig_lqr_mine = np.linalg.eigvals(A - B @ PUBLISHED[None, :])
    eig_printed = closed_loop_eigenvalues(model, ActiveGains(form="printed"))
    eig_lqr = closed_loop_eigenvalues(model, ActiveGains())
    np.testing.assert_allclose(np.sort_complex(eig_printed), np.sort_complex(eig_printed_mine),
                               rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(np.sort_complex(eig_lqr), np.sort_complex(eig_lqr_mine),
                               rtol=1e-10, atol=1e-12)
    assert eig_printed_mine.real.max() > 0.1  # a clear unstable (complex) pair
    assert np.any((eig_printed_mine.real > 0) & (np.abs(eig_printed_mine.imag) > 0))
    assert eig_lqr_mine.real.max() < -0.1


def test_printed_form_diverges_in_simulation_lqr_form_converges_at_predicted_rate():
    s = SimulationSettings(t_final=40.0, control_period=1e-3)
    printed = simulate(ActiveController(form="printed"), friction=NO_FRICTION, settings=s)
    # the unstable pair grows the swing until the run is stopped
    assert printed.status == "diverged"
    t, th = printed.time, np.abs(printed.state[:, 2])
    early = th[t < 3.0].max()
    later = th[(t >= 3.0) & (t < t[-1] - 0.5)].max()
    assert later > 2.0 * early

    lqr = simulate(ActiveController(), friction=NO_FRICTION, settings=s)
    assert lqr.status == "ok"
    # Decay rate of the tail = slowest eigenvalue of the linearised closed loop on the
    # M = 7 plant.  Near x_f the rail term adds the stiffness phi(x_f) = (x_f/chi)^81
    # to k1 (d/dx[-phi(x) e_x] at e_x = 0 is -phi(x_f)).
    A, B = my_linearisation(7.0, 1.0, 0.8, 9.8)
    K_eff = PUBLISHED.copy()
    K_eff[0] += (0.3 / 0.302) ** 81
    sigma = -np.linalg.eigvals(A - B @ K_eff[None, :]).real.max()
    t = lqr.time
    w1 = np.abs(lqr.state[(t >= 15) & (t < 25), 3]).max()
    w2 = np.abs(lqr.state[(t >= 25) & (t < 35), 3]).max()
    measured = math.log(w1 / w2) / 10.0
    # windows' maxima of a decaying oscillation: ratio = exp(sigma * 10) up to the faster
    # mode's residue (exp(-0.2 * 15) ~ 5 %) and the 1 ms ZOH (O(T |lambda|) ~ 0.4 %)
    assert measured == pytest.approx(sigma, rel=0.05)
    assert abs(lqr.state[-1, 0] - 0.3) < 1e-7 and abs(lqr.state[-1, 2]) < 1e-7


# --------------------------------------------------------------------------------------
# the rail term of (45): -phi(x) e_x,  phi = (x/chi)^(2N+1)
# --------------------------------------------------------------------------------------

def test_active_constraint_term_sign_and_magnitude_at_the_rail_ends():
    chi, x_f, N = 0.302, 0.3, 40
    expo = 2 * N + 1
    ctl = ActiveController()  # default rail: p_d = 0.6, chi = 0.302
    p = pack_plant(PlantParams(), FrictionParams())

    def term(x):
        return active_constraint_term(x, x - x_f, chi, float(expo))

    def telem(x):
        return ctl.telemetry(0.0, np.array([x, 0.0, 0.0, 0.0]), np.zeros(0), p)[0]

    for delta in (1e-3, 1e-4, 0.0):
        # near +chi (x > x_f, moving outward = +x): the term is negative = restoring
        assert term(chi - delta) < 0
        assert telem(chi - delta) == term(chi - delta)
        # near -chi: phi < 0 and e_x < 0 give a negative term, pushing towards -chi
        assert term(-chi + delta) < 0
        assert telem(-chi + delta) == term(-chi + delta)
    # |x| = chi: phi = +-1, so the term is just -+e_x: 2 mm * 1 N/m at +chi ...
    assert term(chi) == pytest.approx(-(chi - x_f), rel=1e-14)
    assert abs(term(chi)) == pytest.approx(0.002, rel=1e-10)
    # ... 1/k1 of the linear position term there (the "constraint" is a 1 N/m spring)
    assert abs(term(chi)) / (PUBLISHED[0] * (chi - x_f)) == pytest.approx(1 / PUBLISHED[0])
    # ... and -0.602 N at -chi, directed outward
    assert term(-chi) == pytest.approx(-(chi + x_f), rel=1e-14)


@settings(max_examples=300, deadline=None)
@given(u=st.floats(-1.0, 1.0))
def test_active_constraint_term_only_restoring_on_the_right(u):
    chi, x_f = 0.302, 0.3
    x = u * chi
    t = active_constraint_term(x, x - x_f, chi, 81.0)
    ref = -((x / chi) ** 81) * (x - x_f)
    assert t == pytest.approx(ref, rel=1e-12, abs=1e-300)
    # sign: >= 0 only on (0, x_f]; elsewhere it pushes towards -x, which is restoring
    # only for x > x_f
    if x > x_f or x < 0:
        assert t <= 0


def test_active_force_at_start_includes_the_anti_restoring_rail_term():
    # at rest at x_i = -0.3 with theta = 0: F = -k1 e_x - phi(x_i) e_x, phi(x_i) < 0
    s = SimulationSettings(t_final=0.01, control_period=1e-3)
    r = simulate(ActiveController(), settings=s)
    e0 = -0.6
    expected = -PUBLISHED[0] * e0 - ((-0.3 / 0.302) ** 81) * e0
    assert r.force[0] == pytest.approx(expected, rel=1e-13)
    assert r.telemetry["constraint_term"][0] == pytest.approx(-((-0.3 / 0.302) ** 81) * e0,
                                                               rel=1e-13)
    assert r.telemetry["constraint_term"][0] < 0


# --------------------------------------------------------------------------------------
# adaptive law (11)-(12)
# --------------------------------------------------------------------------------------

def _random_case(rng):
    gains = AdaptiveGains(k_p=rng.uniform(1, 100), k_d=rng.uniform(1, 50),
                          k_theta=rng.uniform(0, 20), kappa=rng.uniform(0.1, 5),
                          k_e=rng.uniform(0, 1e-2),
                          gamma=tuple(rng.uniform(0.05, 2, 6)),
                          omega_hat0=tuple(rng.normal(0, 3, 6)))
    p_d = rng.uniform(0.2, 1.0)
    chi = p_d / 2 + rng.uniform(1e-3, 0.2)
    eps = rng.uniform(0.005, 0.05)
    rail = RailParams(distance=p_d, limit=chi)
    ctl = AdaptiveController(model=ModelParams(smoothing=eps), rail=rail, gains=gains)
    # |x| <= 0.999 chi keeps chi^2 - x^2 >= 2e-3 chi^2, so its cancellation error stays
    # below ~1e-13 relative and the 1e-12 comparison measures the law, not the rounding
    state = np.array([rng.uniform(-0.999, 0.999) * chi, rng.uniform(-1.5, 1.5),
                      rng.uniform(-math.pi / 2, math.pi / 2), rng.uniform(-4, 4)])
    omega_hat = rng.normal(0, 3, 6)
    return ctl, gains, rail, eps, state, omega_hat


def test_adaptive_law_matches_independent_implementation():
    rng = np.random.default_rng(11)
    for _ in range(400):
        ctl, gains, rail, eps, state, omega_hat = _random_case(rng)
        F, rate = ctl.law(0.0, state, omega_hat)
        terms, rate_ref = my_adaptive_terms(state, omega_hat, gains, rail.limit, rail.target,
                                            eps)
        # relative to the sum of |terms| (the scale at which rounding happens)
        assert abs(F - terms.sum()) <= 1e-12 * np.abs(terms).sum() + 1e-300
        # eq. (12): d(omega_hat)/dt = Gamma phi xdot, entry by entry
        np.testing.assert_allclose(rate, rate_ref, rtol=1e-12, atol=1e-300)
        # the law reads omega_hat from its argument, not from the controller's state
        assert np.array_equal(ctl.internal, np.asarray(gains.omega_hat0))


def test_adaptive_telemetry_rail_term_and_lyapunov_follow_the_paper():
    rng = np.random.default_rng(5)
    plant = PlantParams(trolley_mass=6.3, payload_mass=1.7, rope_length=1.1,
                        pivot_damping=0.02)
    fric = FrictionParams(static=3.0, quadratic=-0.4)
    p = pack_plant(plant, fric)
    for _ in range(100):
        ctl, gains, rail, eps, state, omega_hat = _random_case(rng)
        tel = dict(zip(ctl.telemetry_names, ctl.telemetry(0.0, state, omega_hat, p),
                       strict=True))
        x, xd, th, thd = state
        chi, e = rail.limit, x - rail.target
        w = chi ** 2 - x ** 2
        assert tel["rail_term"] == pytest.approx(-2 * gains.k_e * (w + x * e) * e / w ** 2,
                                                 rel=1e-12, abs=1e-300)
        M, m, l, g = 6.3, 1.7, 1.1, 9.8
        E_s = (0.5 * (M + m) * xd ** 2 + m * g * l * (1 - math.cos(th))
               + m * l * xd * thd * math.cos(th) + 0.5 * m * l * l * thd ** 2
               + 0.5 * gains.kappa * (M + m * math.sin(th) ** 2) * xd ** 2
               + 0.5 * gains.k_p * e ** 2)
        omega = np.array([m * g, m * l, m, 0.02 / l, 3.0, -0.4])
        err = omega - omega_hat
        V = (E_s + gains.k_e * (1 + gains.kappa) * e ** 2 / w
             + 0.5 * (1 + gains.kappa) * np.sum(err ** 2 / np.asarray(gains.gamma)))
        assert tel["shaped_energy"] == pytest.approx(E_s, rel=1e-12, abs=1e-300)
        assert tel["lyapunov"] == pytest.approx(V, rel=1e-12, abs=1e-300)
        np.testing.assert_array_equal([tel[f"omega_hat_{n}"] for n in
                                       ("mg", "ml", "m", "d_over_l", "f_r0", "k_r")],
                                      omega_hat)


@settings(max_examples=300, deadline=None)
@given(u=st.floats(-0.999999, 0.999999), p_d=st.floats(0.2, 1.0), clear=st.floats(1e-3, 0.2))
def test_adaptive_rail_term_always_points_to_the_target(u, p_d, clear):
    # chi^2 - x x_f > 0 on |x| < chi, so the term is -c e_x with c > 0
    chi = p_d / 2 + clear
    x = u * chi
    e = x - p_d / 2
    t = rail_term(x, e, chi, 5e-5)
    assert t * e <= 0


def test_adaptive_rail_term_restoring_and_singular_at_the_rail_ends():
    ctl = AdaptiveController()  # chi = 0.302, x_f = 0.3, k_e = 5e-5
    z = np.zeros(6)
    chi = 0.302
    k_e, x_f = 5e-5, 0.3
    for delta in (1e-3, 1e-4, 1e-5, 1e-6, 1e-7):
        up = ctl.telemetry(0, np.array([chi - delta, 0, 0, 0]), z, pack_plant(
            PlantParams(), FrictionParams()))[6]
        dn = rail_term(-chi + delta, -chi + delta - x_f, chi, k_e)
        assert up < 0 < dn  # pushes inward at both ends
        # singular like 1/delta^2: with chi^2 - x^2 ~ 2 chi delta and e_x -> +-(chi -+ x_f),
        # the term -> -+k_e (chi -+ x_f)^2 / (2 chi delta^2); relative corrections are
        # O(delta/(chi - x_f)) = O(delta / 2 mm), so <= 2e-3 for delta <= 1e-6
        if delta <= 1e-6:
            assert up == pytest.approx(-k_e * (chi - x_f) ** 2 / (2 * chi * delta ** 2),
                                       rel=2e-3)
            assert dn == pytest.approx(k_e * (chi + x_f) ** 2 / (2 * chi * delta ** 2),
                                       rel=2e-3)
        # the whole law, even with the trolley racing outward at 1 m/s, pushes inward
        # once the barrier dominates (delta <= 1e-5: |rail term| > 40 N > other terms)
        if delta <= 1e-5:
            assert ctl.law(0, np.array([chi - delta, 1.0, 0.0, 0.0]), z)[0] < 0
            assert ctl.law(0, np.array([-chi + delta, -1.0, 0.0, 0.0]), z)[0] > 0
    # at |x| = chi the law divides by zero: the force is not finite
    for x in (chi, -chi):
        F, _ = ctl.law(0, np.array([x, 0.0, 0.0, 0.0]), z)
        assert not math.isfinite(F)
        assert F == (-math.inf if x > 0 else math.inf)


def test_adaptive_reset_and_step_semantics():
    w0 = (1.0, -0.5, 0.25, 0.1, 2.0, -0.3)
    ctl = AdaptiveController(omega_hat0=w0)
    np.testing.assert_array_equal(ctl.internal, w0)
    np.testing.assert_array_equal(ctl.estimate, w0)
    rng = np.random.default_rng(3)
    dt = 2.5e-3
    z = np.array(w0)
    for k in range(5):
        state = np.array([rng.uniform(-0.25, 0.25), rng.uniform(-0.5, 0.5),
                          rng.uniform(-0.2, 0.2), rng.uniform(-1, 1)])
        F_ref, rate = ctl.law(k * dt, state, z)
        F = ctl.step(k * dt, state, dt)
        # F from the current estimate, then forward Euler on it
        assert F == F_ref
        z = z + dt * rate
        np.testing.assert_array_equal(ctl.internal, z)
    assert not np.array_equal(ctl.internal, w0)
    ctl.reset()
    np.testing.assert_array_equal(ctl.internal, w0)


def test_simulate_does_not_touch_the_controller_state():
    ctl = AdaptiveController()
    ctl.step(0.0, [-0.3, 0.1, 0.0, 0.0], 1e-3)
    before = ctl.internal.copy()
    r = simulate(ctl, settings=SimulationSettings(t_final=0.2))
    np.testing.assert_array_equal(ctl.internal, before)
    # and it starts from omega_hat(0) = 0, not from the stepped estimate
    assert r.telemetry["omega_hat_f_r0"][0] == 0.0


# --------------------------------------------------------------------------------------
# SMC of [36]
# --------------------------------------------------------------------------------------

def test_smc_matches_the_printed_law():
    rng = np.random.default_rng(21)
    model = ModelParams(trolley_mass=6.1, payload_mass=1.4, rope_length=0.9, gravity=9.81)
    rail = RailParams(distance=0.8, limit=0.45)
    lam11, lam21, a21, k_s, beta = 1.3, -1.7, 0.35, 0.8, 7.0
    for switching in ("tanh", "sign"):
        ctl = SMCController(model=model, rail=rail, lambda_11=lam11, lambda_21=lam21,
                            alpha_21=a21, k_s=k_s, beta=beta, switching=switching)
        sw = (lambda r: math.tanh(beta * r)) if switching == "tanh" else np.sign
        for _ in range(300):
            state = np.array([rng.uniform(-0.45, 0.45), rng.uniform(-1, 1),
                              rng.uniform(-1.2, 1.2), rng.uniform(-3, 3)])
            F_ref, r_ref, scale = my_smc(state, model, lam11, lam21, a21, k_s, 0.4, sw)
            F, rate = ctl.law(0.0, state, np.zeros(0))
            assert rate.size == 0
            assert abs(F - F_ref) <= 1e-12 * scale + 1e-300
            r_lib = ctl.telemetry(0.0, state, np.zeros(0), np.zeros(8))[0]
            assert r_lib == pytest.approx(r_ref, rel=1e-12, abs=1e-15)


def test_smc_enforces_the_sliding_dynamics_on_its_model():
    # substituting (27)-(28) of the frictionless undamped model into dr/dt gives
    # dr/dt = -k_s sgn(r): check it with the library's dynamics at random states
    rng = np.random.default_rng(4)
    model = ModelParams()
    p = pack_plant(PlantParams(), NO_FRICTION)  # the plant = the model
    ctl = SMCController()
    g = ctl.gains
    for _ in range(200):
        s = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-1, 1), rng.uniform(-1, 1),
                      rng.uniform(-3, 3)])
        F, _ = ctl.law(0.0, s, np.zeros(0))
        xd, xdd, thd, thdd = derivative(s, F, p)
        rdot = xdd + g.lambda_11 * xd + g.alpha_21 * thdd + g.lambda_21 * thd
        r = s[1] + g.lambda_11 * (s[0] - 0.3) + g.alpha_21 * s[3] + g.lambda_21 * s[2]
        assert rdot == pytest.approx(-g.k_s * math.tanh(g.beta * r), abs=1e-12 * (
            1 + abs(F) / model.trolley_mass))


def test_smc_continuous_tanh_follows_the_analytic_sliding_solution():
    # dr/dt = -k_s tanh(beta r)  =>  sinh(beta r(t)) = sinh(beta r0) exp(-beta k_s t)
    s = SimulationSettings(mode="continuous", t_final=3.0, control_period=0.01)
    r = simulate(SMCController(), friction=NO_FRICTION, settings=s)
    assert r.status == "ok"
    beta, k_s = 5.0, 1.1
    r0 = 0.9 * -0.6
    expected = np.arcsinh(np.sinh(beta * r0) * np.exp(-beta * k_s * r.time)) / beta
    # rtol = 1e-10 on states of size <= 1 over a few hundred steps: 1e-7 is generous
    np.testing.assert_allclose(r.telemetry["sliding_variable"], expected, rtol=0, atol=1e-7)


def test_smc_sign_switching_sampled_ok_continuous_rejected():
    T = 1e-3
    s = SimulationSettings(t_final=3.0, control_period=T)
    ctl = SMCController(switching="sign")
    res = simulate(ctl, friction=NO_FRICTION, settings=s)
    assert res.status == "ok"
    # every held force is the printed law with the true sign at the sampled state
    for k in range(0, len(res.time), 97):
        F_ref, _, scale = my_smc(res.state[k], ModelParams(), 0.9, -2.0, 0.2, 1.1, 0.3, np.sign)
        assert abs(res.force[k] - F_ref) <= 1e-12 * scale + 1e-300
    # plant = model: r rises at exactly k_s from r0 = lambda_11 e_x(0) until it hits 0 ...
    rr = res.telemetry["sliding_variable"]
    k_hit = int(np.argmax(rr >= 0))
    assert abs(res.time[k_hit] - 0.54 / 1.1) <= T
    # ... then chatters in the discrete sliding band |r| <= k_s T (+ O(T^2) within a period)
    assert np.abs(rr[k_hit:]).max() <= 1.05 * 1.1 * T

    with pytest.raises(InputError, match=r"switching = 'sign'"):
        simulate(ctl, settings=SimulationSettings(mode="continuous", t_final=1.0))


@pytest.mark.parametrize("alpha", [0.8, 0.95, 3.0])
def test_smc_alpha_21_at_or_beyond_rope_length_rejected(alpha):
    with pytest.raises(InputError) as exc:
        SMCController(alpha_21=alpha)  # model rope length 0.8
    msg = str(exc.value)
    assert "controller.smc.alpha_21" in msg and "\n" not in msg
    with pytest.raises(InputError, match=r"controller\.smc\.alpha_21"):
        SMCController(model=ModelParams(rope_length=0.15))  # default alpha_21 = 0.2
    SMCController(alpha_21=0.79)  # just below: accepted


# --------------------------------------------------------------------------------------
# gain validation
# --------------------------------------------------------------------------------------

@pytest.mark.parametrize(("cls", "kw", "key"), [
    (AdaptiveController, {"k_p": -1.0}, "controller.adaptive.k_p"),
    (AdaptiveController, {"k_d": math.nan}, "controller.adaptive.k_d"),
    (AdaptiveController, {"kappa": math.inf}, "controller.adaptive.kappa"),
    (AdaptiveController, {"k_e": -1e-5}, "controller.adaptive.k_e"),
    (AdaptiveController, {"gamma": (0.5, 0.5, 0.5)}, "controller.adaptive.gamma"),
    (AdaptiveController, {"gamma": (0.5,) * 5 + (-0.2,)}, "controller.adaptive.gamma"),
    (AdaptiveController, {"gamma": (0.5,) * 5 + (math.nan,)}, "controller.adaptive.gamma"),
    (AdaptiveController, {"omega_hat0": (0.0,) * 7}, "controller.adaptive.omega_hat0"),
    (AdaptiveController, {"foo": 1.0}, "controller.adaptive.foo"),
    (ActiveController, {"N": -1}, "controller.active.N"),
    (ActiveController, {"k2": math.nan}, "controller.active.k2"),
    (ActiveController, {"form": "paper"}, "controller.active.form"),
    (ActiveController, {"gain": 1.0}, "controller.active.gain"),
    (SMCController, {"k_s": -1.1}, "controller.smc.k_s"),
    (SMCController, {"beta": math.nan}, "controller.smc.beta"),
    (SMCController, {"switching": "sgn"}, "controller.smc.switching"),
    (PDController, {"k_p": 0.0}, "controller.pd.k_p"),
    (PDController, {"kd": 1.0}, "controller.pd.kd"),
])
def test_bad_gains_raise_one_line_input_error_naming_the_key(cls, kw, key):
    with pytest.raises(InputError) as exc:
        cls(**kw)
    msg = str(exc.value)
    assert key in msg
    assert "\n" not in msg
    if "foo" in kw or "gain" in kw or "kd" in kw:
        assert msg.startswith(f"unknown key '{key}'")


def test_overrides_on_a_gains_object_are_validated_too():
    with pytest.raises(InputError, match=r"^controller\.adaptive\.k_p = -3"):
        AdaptiveController(gains=AdaptiveGains(), k_p=-3.0)


# --------------------------------------------------------------------------------------
# sampled mode: one call per period, Python loop == compiled loop
# --------------------------------------------------------------------------------------

class CountingPD(Controller):
    """A Python PD law that records every call."""

    name = "counting"

    def __init__(self):
        super().__init__()
        self.calls = []

    def law(self, t, state, internal):
        self.calls.append(t)
        return -10.0 * (state[0] - 0.3) - 20.0 * state[1], np.zeros(0)


@pytest.mark.parametrize(("t_final", "T", "substeps"), [(0.05, 0.01, 1), (0.3, 0.003, 4),
                                                        (1.0, 1e-3, 2)])
def test_python_controller_called_once_per_period(t_final, T, substeps):
    ctl = CountingPD()
    s = SimulationSettings(t_final=t_final, control_period=T, substeps=substeps)
    r = simulate(ctl, settings=s)
    n = s.n_periods
    assert n == round(t_final / T)
    assert len(ctl.calls) == n + 1
    np.testing.assert_allclose(ctl.calls, np.arange(n + 1) * T, rtol=0, atol=1e-12 * T)
    np.testing.assert_allclose(r.time, np.arange(n + 1) * T, rtol=0, atol=1e-12 * T)
    # ZOH: the held force is the law at the sampled state
    np.testing.assert_allclose(r.force, -10 * (r.state[:, 0] - 0.3) - 20 * r.state[:, 1],
                               rtol=1e-14, atol=1e-14)


class WrappedAdaptive(Controller):
    """A Python controller delegating to the built-in adaptive law (a Python law: no compiled kernel)."""

    name = "wrapped"

    def __init__(self):
        self.inner = AdaptiveController()
        super().__init__()

    def initial_internal(self):
        return self.inner.initial_internal()

    def law(self, t, state, internal):
        return self.inner.law(t, state, internal)


def test_python_loop_equals_compiled_loop():
    s = SimulationSettings(t_final=3.0, control_period=1e-3, substeps=2)
    plant = PlantParams(payload_mass=1.6, rope_length=0.9, pivot_damping=0.01)
    fric = FrictionParams(static=2.0)
    dist = [antiswing.Disturbance(time=1.5, swing_deg=2.0)]
    py = simulate(WrappedAdaptive(), plant=plant, friction=fric, settings=s, disturbances=dist)
    jit = simulate(AdaptiveController(), plant=plant, friction=fric, settings=s,
                   disturbances=dist)
    assert py.status == jit.status == "ok"
    np.testing.assert_array_equal(py.time, jit.time)
    # same kernels, same IEEE order: ~1e-12 covers any difference in the Euler update
    np.testing.assert_allclose(py.state, jit.state, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(py.force, jit.force, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(py.info["internal_final"], jit.info["internal_final"],
                               rtol=1e-12, atol=1e-15)
    for key in ("max_x", "max_abs_theta_deg", "max_abs_force", "force_energy"):
        assert py.metrics[key] == pytest.approx(jit.metrics[key], rel=1e-12)
