"""Physics verification of the crane model (eqs. 1-3, 8, 27-28), the RK4 integrator, the
metric accumulator and the engine's run status.

Every reference value here is derived independently of the code under test: from the
paper's equations written out again in this file, from a high-accuracy scipy solution, or
by hand for the metric sequences.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

import antiswing
from antiswing import dynamics as dy
from antiswing import engine
from antiswing.controllers import AdaptiveController, PDController
from antiswing.digital import ideal_digital
from antiswing.guard import guard_off
from antiswing.metrics import METRIC_KEYS, N_METRICS, metrics_init, metrics_update, summarize
from antiswing.params import (
    Disturbance,
    FrictionParams,
    InitialParams,
    ModelParams,
    PlantParams,
    RailParams,
    SimulationSettings,
    initial_state,
    pack_plant,
)
from antiswing.rng import rng_state

# No deadline: the first example of a session may include numba's compile/cache load.
# Only the keys set here override the active profile (tests/conftest.py): the CI
# profile's derandomize/database settings still apply.
HYP = settings(max_examples=300, deadline=None,
               suppress_health_check=[HealthCheck.too_slow])

# Absolute floor of every relative tolerance below.  Inputs may be subnormal (hypothesis
# draws theta = 2.2e-313): then the error scale itself is subnormal, ``1e-12 * scale``
# underflows to a few 1e-324 or to zero, and single roundings in the subnormal range
# (absolute size ~5e-324 each, amplified by the O(1..1e4) coefficients of (27)-(28)) no
# longer fit under it.  1e-300 is ~1e20 such roundings and ~1e-290 of any physical
# acceleration, so it hides no real error.
TINY = 1e-300

# the case a fresh clone failed on: a subnormal theta makes every term of the error scale
# subnormal, and only the absolute floor keeps the comparison meaningful
# (these values differ from the mass-matrix solve by a subnormal ulp, 1e-323, while
# 1e-12 times the scale underflows to zero)
SUBNORMAL_CASE = dict(pl={"M": 32.02960352241199, "m": 5.4322449395892125,
                          "l": 0.300770267287354, "g": 1.3140250750420528, "d": 0.0,
                          "f_r0": 0.0, "k_r": 0.0, "eps": 0.01},
                      s=(0.0, 0.0, 8.1345696896e-313, 0.0), F=0.0)


def frictionless(d: float = 0.0, **plant) -> np.ndarray:
    """Packed plant with no rail friction (f_r0 = k_r = 0) and pivot damping ``d``."""
    return pack_plant(PlantParams(pivot_damping=d, **plant),
                      FrictionParams(static=0.0, quadratic=0.0, smoothing=0.01))


def rhs(p, force=0.0):
    """Plain solve_ivp right-hand side calling the plant kernel."""
    def f(t, y):
        xdd, thdd = dy.accelerations(y[0], y[1], y[2], y[3], force, p)
        return [y[1], xdd, y[3], thdd]
    return f


def reference(p, y0, t_final, force=0.0, rtol=1e-13, atol=1e-14):
    """DOP853 at tight tolerances: the 'exact' solution for the integrator checks."""
    sol = solve_ivp(rhs(p, force), (0.0, t_final), y0, method="DOP853", rtol=rtol, atol=atol)
    assert sol.success
    return sol.y[:, -1]


# --------------------------------------------------------------------------------------
# Independent model, written from the paper
# --------------------------------------------------------------------------------------

def friction_ref(v, f_r0, k_r, eps):
    """Eq. (3)."""
    return f_r0 * math.tanh(v / eps) - k_r * abs(v) * v


def energy_ref(xd, th, thd, M, m, l, g):
    """Eq. (8)."""
    return (0.5 * (M + m) * xd ** 2 + m * l * xd * thd * math.cos(th)
            + 0.5 * m * l ** 2 * thd ** 2 + m * g * l * (1.0 - math.cos(th)))


def energy_grad_ref(xd, th, thd, M, m, l, g):
    """Analytic partial derivatives of (8) w.r.t. (x, xdot, theta, thetadot)."""
    s, c = math.sin(th), math.cos(th)
    return (0.0,
            (M + m) * xd + m * l * thd * c,
            -m * l * xd * thd * s + m * g * l * s,
            m * l * xd * c + m * l ** 2 * thd)


def mass_matrix_solve(xd, th, thd, F, M, m, l, g, d, f_r0, k_r, eps):
    """Accelerations from a direct numpy solve of eqs. (1)-(2) as a 2x2 linear system."""
    s, c = math.sin(th), math.cos(th)
    A = np.array([[M + m, m * l * c],
                  [m * l * c, m * l ** 2]])
    b = np.array([F - friction_ref(xd, f_r0, k_r, eps) + m * l * thd ** 2 * s,
                  -m * g * l * s - d * thd])
    return np.linalg.solve(A, b)


def acceleration_scales(xd, th, thd, F, M, m, l, g, d, f_r0, k_r):
    """Sizes of the terms that are summed to form xddot (28) and thetaddot (27).

    Round-off in a sum is bounded by a few eps times the sum of |terms|, so these, not
    the (possibly cancelled) results, set the absolute error scale of the accelerations.
    """
    s, c = math.sin(th), math.cos(th)
    fr_abs = f_r0 + abs(k_r) * xd * xd
    sx = (abs(F) + fr_abs + abs(d / l * c * thd) + m * l * thd * thd * abs(s)
          + m * g * abs(s * c)) / (M + m * s * s)
    sth = (abs(c) * sx + g * abs(s)) / l + d * abs(thd) / (m * l * l)
    return sx, sth


# Plant parameters inside the validated ranges (positive masses/length/gravity, d >= 0,
# f_r0 >= 0, k_r <= 0, eps > 0), spanning a laboratory rig to a heavy payload.
plants = st.fixed_dictionaries({
    "M": st.floats(0.5, 50.0), "m": st.floats(0.05, 20.0), "l": st.floats(0.1, 5.0),
    "g": st.floats(1.0, 20.0), "d": st.floats(0.0, 2.0), "f_r0": st.floats(0.0, 20.0),
    "k_r": st.floats(-5.0, 0.0), "eps": st.floats(1e-3, 0.1),
})
states = st.tuples(st.floats(-1.0, 1.0), st.floats(-2.0, 2.0), st.floats(-1.5, 1.5),
                   st.floats(-4.0, 4.0))
forces = st.floats(-100.0, 100.0)


def packed(pl) -> np.ndarray:
    return pack_plant(
        PlantParams(trolley_mass=pl["M"], payload_mass=pl["m"], rope_length=pl["l"],
                    gravity=pl["g"], pivot_damping=pl["d"]),
        FrictionParams(static=pl["f_r0"], quadratic=pl["k_r"], smoothing=pl["eps"]))


# --------------------------------------------------------------------------------------
# 1. Energy conservation of the free, lossless crane
# --------------------------------------------------------------------------------------

def test_energy_conserved_without_force_friction_or_damping():
    p = frictionless(d=0.0)
    y0 = [0.1, 0.5, math.radians(20.0), 0.3]
    sol = solve_ivp(rhs(p), (0.0, 20.0), y0, method="DOP853", rtol=1e-12, atol=1e-12,
                    dense_output=True)
    assert sol.success
    t = np.linspace(0.0, 20.0, 2001)
    Y = sol.sol(t)
    E = np.array([dy.energy(*Y[:, i], p) for i in range(t.size)])
    E0 = dy.energy(*y0, p)
    assert E0 > 0.1  # the initial condition really carries energy
    # With F = F_r = d = 0, (8) is a first integral of (1)-(2).  DOP853 at rtol=1e-12
    # makes per-step errors ~1e-12 relative; over ~400 steps the drift stays ~1e-11, so
    # 1e-9 is a safe bound, while a wrong sign or coefficient in (27)/(28) or in (8)
    # breaks conservation at the 1e-2 level.
    assert np.max(np.abs(E - E0)) / E0 < 1e-9
    # the run really swings and travels (not a trivial trajectory)
    assert np.ptp(Y[2]) > math.radians(30.0)
    assert np.ptp(Y[0]) > 1.0


def test_energy_matches_eq8_and_is_zero_hanging_at_rest():
    p = pack_plant(PlantParams(trolley_mass=3.0, payload_mass=2.0, rope_length=1.5,
                               gravity=9.81), FrictionParams())
    # hanging at rest: exactly zero (every term of (8) vanishes)
    assert dy.energy(0.7, 0.0, 0.0, 0.0, p) == 0.0
    for xd, th, thd in [(0.5, 0.3, -1.0), (-1.2, -1.0, 2.0), (0.0, 2.5, 0.0)]:
        ref = energy_ref(xd, th, thd, 3.0, 2.0, 1.5, 9.81)
        # same formula, different association: a few ulp of the largest term
        assert dy.energy(0.0, xd, th, thd, p) == pytest.approx(ref, rel=1e-14, abs=1e-14)
        assert dy.energy(0.0, xd, th, thd, p) > 0.0  # positive definite on (-pi, pi)


# --------------------------------------------------------------------------------------
# 2. Order of the RK4 step
# --------------------------------------------------------------------------------------

def test_rk4_observed_order_is_four():
    # a little pivot damping keeps the check general; everything here is smooth
    p = frictionless(d=0.05)
    y0 = (0.0, 0.5, math.radians(20.0), 0.0)
    t_final = 2.0
    ref = reference(p, y0, t_final)
    errors = []
    for h in (8e-3, 4e-3, 2e-3):
        n = round(t_final / h)
        s = y0
        for _ in range(n):
            s = dy.rk4_step(*s, 0.0, p, h)
        errors.append(np.linalg.norm(np.asarray(s) - ref))
    # the smallest RK4 error (~1e-10) must stay far above the reference's (~1e-13)
    assert errors[-1] > 100 * 1e-13 * np.linalg.norm(ref)
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    # global error C h^4 + O(h^5): at h omega < 0.03 the next term shifts the ratio by
    # well under 0.3 in log2
    assert np.all((orders > 3.7) & (orders < 4.3)), orders


def test_rk4_single_step_local_error_is_fifth_order():
    # one step from a state with force, friction away from xdot = 0 (smooth there)
    p = pack_plant(PlantParams(pivot_damping=0.1), FrictionParams())
    y0 = (0.0, 0.4, 0.3, -0.5)
    errs = []
    for h in (4e-2, 2e-2, 1e-2):
        ref = reference(p, y0, h, force=3.0)
        errs.append(np.linalg.norm(np.asarray(dy.rk4_step(*y0, 3.0, p, h)) - ref))
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    # local error of a 4th-order method is C h^5; h <= 0.04 is in the asymptotic range
    assert np.all((orders > 4.6) & (orders < 5.4)), orders


# --------------------------------------------------------------------------------------
# 3. Power balance dE/dt = (F - F_r) xdot - d thetadot^2
# --------------------------------------------------------------------------------------

@HYP
@example(**SUBNORMAL_CASE)
@given(pl=plants, s=states, F=forces)
def test_power_balance_pointwise(pl, s, F):
    p = packed(pl)
    x, xd, th, thd = s
    M, m, l, g, d = pl["M"], pl["m"], pl["l"], pl["g"], pl["d"]
    xdd, thdd = dy.accelerations(x, xd, th, thd, F, p)
    grad = energy_grad_ref(xd, th, thd, M, m, l, g)
    terms = (grad[0] * xd, grad[1] * xdd, grad[2] * thd, grad[3] * thdd)
    dEdt = sum(terms)
    fr = friction_ref(xd, pl["f_r0"], pl["k_r"], pl["eps"])
    formula = (F - fr) * xd - d * thd * thd
    # Error scale: the accelerations carry ~10 eps times their term sizes (sx, sth), the
    # chain-rule products and the formula a few eps times their own |terms|.  1e-11 of
    # that scale is ~50x the worst accumulation of ~20 roundings.
    sx, sth = acceleration_scales(xd, th, thd, F, M, m, l, g, d, pl["f_r0"], pl["k_r"])
    scale = (abs(grad[1]) * sx + abs(grad[2] * thd) + abs(grad[3]) * sth
             + abs(F * xd) + abs(fr * xd) + d * thd * thd)
    assert abs(dEdt - formula) <= 1e-11 * scale + TINY
    pb = dy.power_balance(x, xd, th, thd, F, p)
    assert abs(pb - formula) <= 1e-13 * scale + TINY  # same three-term formula: a few ulp
    assert abs(pb - dEdt) <= 1e-11 * scale + TINY


@HYP
@given(plants, states)
def test_energy_gradient_matches_central_differences(pl, s):
    # guards the hand-written gradient used above against the code's E (and vice versa)
    p = packed(pl)
    M, m, l, g = pl["M"], pl["m"], pl["l"], pl["g"]
    grad = energy_grad_ref(s[1], s[2], s[3], M, m, l, g)
    E_scale = ((M + m) * s[1] ** 2 + m * l * abs(s[1] * s[3]) + m * l * l * s[3] ** 2
               + 2.0 * m * g * l)
    for i in range(4):
        h = 1e-5
        sp, sm = list(s), list(s)
        sp[i] += h
        sm[i] -= h
        fd = (dy.energy(*sp, p) - dy.energy(*sm, p)) / (2 * h)
        # central difference: truncation ~ h^2 |E'''| <~ 1e-10 E_scale, round-off
        # ~ eps E_scale / h ~ 2e-11 E_scale
        assert abs(fd - grad[i]) <= 1e-8 * E_scale + TINY  # E_scale >= 2 m g l > 0


# --------------------------------------------------------------------------------------
# 4. Closed form (27)-(28) against the mass-matrix system (1)-(2)
# --------------------------------------------------------------------------------------

@HYP
@example(**SUBNORMAL_CASE)
@given(pl=plants, s=states, F=forces)
def test_closed_form_matches_mass_matrix_solve(pl, s, F):
    p = packed(pl)
    x, xd, th, thd = s
    args = (pl["M"], pl["m"], pl["l"], pl["g"], pl["d"], pl["f_r0"], pl["k_r"])
    xdd, thdd = dy.accelerations(x, xd, th, thd, F, p)
    ref = mass_matrix_solve(xd, th, thd, F, *args, pl["eps"])
    sx, sth = acceleration_scales(xd, th, thd, F, *args)
    # Relative 1e-12 of the natural size of each acceleration (its summed terms): both
    # computations are backward stable and the l-scaled system has condition number
    # <~ 4 (M+m)/M <~ 200 here, so the difference is <~ 1e-13 of that size.
    assert abs(xdd - ref[0]) <= 1e-12 * sx + TINY
    assert abs(thdd - ref[1]) <= 1e-12 * sth + TINY


# --------------------------------------------------------------------------------------
# 5. Symmetry, equilibrium, friction
# --------------------------------------------------------------------------------------

@HYP
@given(plants, states, forces)
def test_vector_field_is_odd(pl, s, F):
    # (1)-(3) are invariant under (x, theta, F) -> -(x, theta, F).  IEEE rounding is
    # sign-symmetric and sin, tanh, |.|*v are odd, cos even, so the result must be
    # exactly the negation, bit for bit.
    p = packed(pl)
    a = dy.accelerations(*s, F, p)
    b = dy.accelerations(*(-v for v in s), -F, p)
    assert b[0] == -a[0] and b[1] == -a[1]
    r = dy.rk4_step(*s, F, p, 1e-3)
    q = dy.rk4_step(*(-v for v in s), -F, p, 1e-3)
    assert all(qi == -ri for qi, ri in zip(q, r, strict=True))


@HYP
@given(plants, st.floats(-1.0, 1.0))
def test_hanging_at_rest_is_an_equilibrium(pl, x):
    # every term of (27)-(28) is a multiple of sin(0), thetadot, F or F_r(0) = 0
    p = packed(pl)
    xdd, thdd = dy.accelerations(x, 0.0, 0.0, 0.0, 0.0, p)
    assert xdd == 0.0 and thdd == 0.0
    assert dy.rk4_step(x, 0.0, 0.0, 0.0, 0.0, p, 1e-2) == (x, 0.0, 0.0, 0.0)


@HYP
@given(st.floats(-5.0, 5.0), st.floats(0.0, 20.0), st.floats(-5.0, 0.0),
       st.floats(1e-3, 0.1))
def test_friction_opposes_motion_and_is_odd(v, f_r0, k_r, eps):
    fr = dy.friction_force(v, f_r0, k_r, eps)
    assert fr * v >= 0.0
    assert dy.friction_force(-v, f_r0, k_r, eps) == -fr  # odd, exactly (IEEE symmetric)
    assert fr == pytest.approx(friction_ref(v, f_r0, k_r, eps), rel=1e-14, abs=1e-300)


def test_friction_enters_as_F_minus_Fr():
    # theta = thetadot = 0: (28) reduces to xddot = (F - F_r)/M, (27) to -xddot/l
    pl = PlantParams(trolley_mass=4.0, payload_mass=1.0, rope_length=0.5)
    fr = FrictionParams(static=2.0, quadratic=-1.0, smoothing=0.01)
    p = pack_plant(pl, fr)
    v = 0.3
    expected_fr = 2.0 * math.tanh(30.0) + 1.0 * 0.09
    xdd, thdd = dy.accelerations(0.0, v, 0.0, 0.0, 1.0, p)
    assert xdd == pytest.approx((1.0 - expected_fr) / 4.0, rel=1e-14)
    assert thdd == pytest.approx(-xdd / 0.5, rel=1e-14)
    # friction alone decelerates a moving trolley
    assert dy.accelerations(0.0, v, 0.0, 0.0, 0.0, p)[0] < 0.0


def test_linearisation_about_rest_gives_the_coupled_pendulum_frequency():
    # Linearising (1)-(2) (F = F_r = d = 0) about rest: xddot = (m g / M) theta,
    # thetaddot = -g (M+m)/(M l) theta.  Central differences: error ~ h^2 ~ 1e-12.
    M, m, l, g = 7.0, 1.0, 0.8, 9.8
    p = frictionless(trolley_mass=M, payload_mass=m, rope_length=l, gravity=g)
    h = 1e-6
    ap = dy.accelerations(0.0, 0.0, h, 0.0, 0.0, p)
    am = dy.accelerations(0.0, 0.0, -h, 0.0, 0.0, p)
    assert (ap[0] - am[0]) / (2 * h) == pytest.approx(m * g / M, rel=1e-8)
    assert (ap[1] - am[1]) / (2 * h) == pytest.approx(-g * (M + m) / (M * l), rel=1e-8)


def test_derivative_helper_is_the_state_derivative():
    p = pack_plant(PlantParams(pivot_damping=0.2), FrictionParams())
    s = np.array([0.1, -0.3, 0.2, 0.7])
    xdd, thdd = dy.accelerations(*s, 2.5, p)
    np.testing.assert_array_equal(dy.derivative(s, 2.5, p), [s[1], xdd, s[3], thdd])


# --------------------------------------------------------------------------------------
# 6. Engine consistency
# --------------------------------------------------------------------------------------

ENGINE_PLANTS = [
    (PlantParams(), FrictionParams()),
    (PlantParams(trolley_mass=5.0, payload_mass=2.0, rope_length=0.8, pivot_damping=0.05),
     FrictionParams(static=2.0, quadratic=-1.0, smoothing=0.02)),
    (PlantParams(trolley_mass=9.0, payload_mass=0.5, rope_length=0.8, pivot_damping=0.01),
     FrictionParams(static=6.0, quadratic=0.0, smoothing=0.01)),
]


@pytest.mark.parametrize("kick", [False, True])
def test_single_run_and_batch_give_bit_identical_accumulators(kick):
    rail = RailParams()
    initial = InitialParams(swing_deg=3.0, swing_rate_deg_s=-5.0)
    cfg = SimulationSettings(t_final=3.0, control_period=2e-3, substeps=3)
    # an explicit nominal model: the batch below packs one controller for every plant (a
    # controller without one would take each simulated plant's eps)
    ctrl = AdaptiveController(rail=rail, model=ModelParams())
    # a kick is applied with one rate for the whole batch, so all plants share l
    dist = [Disturbance(time=1.1, swing_deg=2.0)] if kick else []
    singles = [antiswing.simulate(ctrl, plant, fr, rail, initial, cfg, disturbances=dist,
                                  record=False) for plant, fr in ENGINE_PLANTS]
    n = len(ENGINE_PLANTS)
    P = np.stack([pack_plant(plant, fr) for plant, fr in ENGINE_PLANTS])
    CP = np.stack([ctrl.packed] * n)
    Z = np.stack([np.array(ctrl.initial_internal(), dtype=float)] * n)
    S0 = np.stack([initial_state(rail, initial)] * n)
    stop = np.full(n, rail.stop)
    _, kick_period, kick_rate = engine._kick_schedule(dist, ENGINE_PLANTS[0][0],
                                                      cfg.control_period)
    ACC = np.zeros((n, N_METRICS))
    for i in range(n):
        metrics_init(ACC[i], rail.limit, rail.target, ENGINE_PLANTS[0][0].rope_length,
                     math.nan, math.nan, 5e-3)
    STATUS = np.zeros((n, 3), dtype=np.int64)
    ideal = ideal_digital()
    ctrl.loops().run_sampled_batch(P, CP, Z, S0, cfg.control_period, cfg.substeps,
                                   cfg.n_periods, stop, math.radians(cfg.max_swing_deg),
                                   np.stack([kick_period] * n), np.stack([kick_rate] * n),
                                   np.stack([ideal] * n),
                                   np.stack([rng_state(cfg.seed)] * n),
                                   np.stack([guard_off()] * n), ACC, STATUS)
    for i, res in enumerate(singles):
        assert res.status == "ok"
        assert STATUS[i, 0] == engine.STATUS_OK
        assert STATUS[i, 2] == cfg.n_periods + 1
        # bit-identical (NaN slots, e.g. 'no crossing', compare equal as NaN)
        assert np.array_equal(res.info["accumulator"], ACC[i], equal_nan=True)
        np.testing.assert_array_equal(res.info["internal_final"], Z[i])
    # the three plants really differ (the comparison is not vacuous)
    assert len({tuple(np.nan_to_num(r.info["accumulator"])) for r in singles}) == n


def test_recording_does_not_change_the_metrics():
    ctrl = AdaptiveController()
    cfg = SimulationSettings(t_final=2.0, substeps=2)
    a = antiswing.simulate(ctrl, settings=cfg, record=True)
    b = antiswing.simulate(ctrl, settings=cfg, record=False)
    assert np.array_equal(a.info["accumulator"], b.info["accumulator"], equal_nan=True)


class _Wrapped(antiswing.Controller):
    """A Python controller delegating to a built-in one: runs the Python sampled loop."""

    name = "wrapped"

    def __init__(self, inner):
        self.inner = inner
        super().__init__()

    def initial_internal(self):
        return self.inner.initial_internal()

    def law(self, t, state, internal):
        return self.inner.law(t, state, internal)


@pytest.mark.parametrize("mode,inner", [("sampled", AdaptiveController),
                                        ("continuous", PDController)])
def test_python_loop_matches_compiled_loop(mode, inner, monkeypatch):
    # The Python-controller paths must have exactly the semantics of the built-in ones:
    # same force, same Euler update of the internal state, same RK4 nodes fed to the
    # metrics.  (In continuous mode the built-in adaptive RHS also integrates its
    # certificate as an extra ODE state, which changes the solver's step sizes; the PD
    # law's certificate rate is 0, so there the two ODEs are the same bit for bit.)  In
    # continuous mode a built-in law runs the compiled DOP853 loop, which agrees with
    # scipy's to rounding only (tests/test_continuous_compiled.py): the bit-for-bit
    # comparison is with the built-in law through scipy's solver, the Python law's path.
    from antiswing import engine

    monkeypatch.setattr(engine, "_FORCE_SCIPY_CONTINUOUS", True)
    inner = inner()
    cfg = SimulationSettings(mode=mode, t_final=1.5, control_period=2e-3, substeps=2)
    dist = [Disturbance(time=0.7, swing_deg=1.0)]
    a = antiswing.simulate(inner, settings=cfg, disturbances=dist)
    b = antiswing.simulate(_Wrapped(inner), settings=cfg, disturbances=dist)
    assert a.status == b.status == "ok"
    assert a.time.size > cfg.n_periods
    np.testing.assert_array_equal(a.time, b.time)
    np.testing.assert_array_equal(a.state, b.state)
    np.testing.assert_array_equal(a.force, b.force)
    np.testing.assert_array_equal(a.info["internal_final"], b.info["internal_final"])
    assert np.array_equal(a.info["accumulator"], b.info["accumulator"], equal_nan=True)


class _ConstantForce(antiswing.Controller):
    name = "constant"

    def __init__(self, force):
        self.force = force
        super().__init__()

    def law(self, t, state, internal):
        return self.force, np.zeros(0)


def test_substeps_with_zoh_equal_finer_period_for_constant_force():
    # With a constant force, T = 2h with 2 substeps performs exactly the RK4 steps of
    # T = h with 1 substep (h = 2h/2 exactly), so the states at common instants agree
    # bit for bit.
    ctrl = _ConstantForce(2.0)
    fine = antiswing.simulate(ctrl, settings=SimulationSettings(
        t_final=1.0, control_period=1e-3, substeps=1))
    coarse = antiswing.simulate(ctrl, settings=SimulationSettings(
        t_final=1.0, control_period=2e-3, substeps=2))
    assert fine.ok and coarse.ok
    np.testing.assert_array_equal(fine.state[::2], coarse.state)
    # and against the DOP853 reference: RK4 global error at h = 1 ms is ~1e-11
    p = pack_plant(PlantParams(), FrictionParams())
    ref = reference(p, initial_state(RailParams(), InitialParams()), 1.0, force=2.0,
                    rtol=1e-12, atol=1e-13)
    # friction's tanh(xdot/0.01) is stiff for |xdot| < 0.05 (curvature 1/eps^2), which
    # lowers RK4's accuracy near the start from rest; 1e-7 m still resolves any
    # ZOH/indexing error (a one-step time shift is ~xdot * 1 ms ~ 1e-4 m)
    np.testing.assert_allclose(coarse.state[-1], ref, rtol=0, atol=1e-7)


def test_sampled_force_energy_is_sum_of_F_squared_T():
    ctrl = PDController()
    cfg = SimulationSettings(t_final=2.0, control_period=1e-3, substeps=4)
    res = antiswing.simulate(ctrl, settings=cfg)
    F = res.force
    expected = float(np.sum(F[:-1] ** 2) * cfg.control_period)
    # the accumulator adds F_k^2 h four times per period: ~8000 additions, so relative
    # round-off is bounded by ~1e4 eps ~ 2e-12
    assert res.metrics["force_energy"] == pytest.approx(expected, rel=1e-11)
    assert res.metrics["max_abs_force"] == pytest.approx(np.max(np.abs(F)), rel=0, abs=0)


# --------------------------------------------------------------------------------------
# 7. Metric accumulator on hand-made sequences
# --------------------------------------------------------------------------------------

CHI = 0.5
XF = 0.25
DEG = math.pi / 180.0


ROPE = 0.75  # binary-exact


def feed(points, chi=CHI, x_f=XF, rope=ROPE, release=math.nan, quiet=math.nan, band=5e-3):
    acc = np.zeros(N_METRICS)
    metrics_init(acc, chi, x_f, rope, release, quiet, band)
    for t, x, xd, th, F in points:
        metrics_update(acc, t, x, xd, th, F)
    return summarize(acc)


def assert_finite_or_none(metrics):
    assert set(metrics) == set(METRIC_KEYS)
    for k, v in metrics.items():
        if k == "violated":
            assert isinstance(v, bool)
        else:
            assert v is None or (isinstance(v, float) and math.isfinite(v)), (k, v)


def test_time_outside_first_crossing_and_excursion():
    dt = 0.25  # exact in binary: the time sums below are exact
    k_out = 4
    xs = [0.0, 0.2, 0.4] + [0.5, 0.6, 0.55, 0.5] + [0.45, 0.3, 0.2]
    xds = [0.0, 0.1, 0.2, 0.7, 0.3, -0.1, -0.2, -0.3, -0.2, -0.1]
    pts = [(i * dt, x, xd, 0.0, 0.0) for i, (x, xd) in enumerate(zip(xs, xds, strict=True))]
    m = feed(pts)
    assert m["violated"] is True
    # |x| >= chi at exactly k_out samples (x = chi counts as outside); left rectangles:
    # each outside sample owns the interval after it
    assert m["time_outside"] == k_out * dt
    assert m["first_crossing_time"] == 3 * dt
    assert m["crossing_speed"] == 0.7
    assert m["worst_excursion"] == pytest.approx(0.6 - CHI, abs=1e-15)
    assert m["max_x"] == 0.6 and m["min_x"] == 0.0 and m["max_abs_x"] == 0.6
    assert m["upper_margin"] == pytest.approx(CHI - 0.6, abs=1e-15)
    assert m["lower_margin"] == pytest.approx(CHI, abs=1e-15)
    assert m["final_error"] == pytest.approx(0.2 - XF, abs=1e-15)
    assert_finite_or_none(m)


def test_negative_side_crossing_and_still_outside_at_the_end():
    dt = 0.5
    xs = [0.0, -0.3, -0.5, -0.7]
    pts = [(i * dt, x, -1.0, 0.0, 0.0) for i, x in enumerate(xs)]
    m = feed(pts)
    assert m["violated"] is True
    assert m["first_crossing_time"] == 2 * dt
    assert m["crossing_speed"] == 1.0
    # the last point is outside but owns no interval (the run ends there)
    assert m["time_outside"] == 1 * dt
    assert m["worst_excursion"] == pytest.approx(0.2, abs=1e-15)
    assert m["lower_margin"] == pytest.approx(-0.2, abs=1e-15)


def test_no_violation_gives_none_not_inf_or_nan():
    pts = [(0.1 * i, 0.01 * i, 0.1, 0.0, 1.0) for i in range(5)]
    m = feed(pts)
    assert m["violated"] is False
    assert m["time_outside"] == 0.0
    for k in ("first_crossing_time", "worst_excursion", "crossing_speed",
              "arrival_time", "residual_swing_deg", "settling_time"):
        assert m[k] is None, k
    assert_finite_or_none(m)


def test_empty_accumulator_summarizes_to_none():
    acc = np.zeros(N_METRICS)
    metrics_init(acc, CHI, XF, ROPE, math.nan, math.nan, 5e-3)
    m = summarize(acc)
    assert m["violated"] is False
    assert all(v is None for k, v in m.items() if k != "violated")


def test_arrival_residual_swing_and_settling():
    dt = 0.5
    tol_in = 0.0039  # |x - x_f| < 4 mm
    tol_out = 0.0041  # > 4 mm
    # (x - x_f, theta [deg])
    seq = [
        (-0.2, 10.0),       # 0: far away, big swing (before arrival: not residual)
        (-tol_out, 0.1),    # 1: just outside the position band
        (tol_in, 2.0),      # 2: arrival; swing too large to settle
        (-tol_in, 0.4),     # 3: in the band -> settling candidate 1.5
        (tol_out, 0.3),     # 4: leaves the band -> candidate cleared
        (0.001, 0.45),      # 5: re-enters
        (-0.002, -0.49),    # 6: stays
        (0.0, 0.2),         # 7: stays to the end -> settling = 2.5
    ]
    pts = [(i * dt, XF + e, 0.0, th * DEG, 0.0) for i, (e, th) in enumerate(seq)]
    m = feed(pts)
    assert m["arrival_time"] == 2 * dt
    # max |theta| from the arrival point on, in degrees (radians round trip: ~1 ulp)
    assert m["residual_swing_deg"] == pytest.approx(2.0, rel=1e-14)
    assert m["max_abs_theta_deg"] == pytest.approx(10.0, rel=1e-14)
    assert m["settling_time"] == 5 * dt
    assert_finite_or_none(m)


def test_settling_requires_the_swing_band_too_and_none_if_it_ends_outside():
    dt = 0.5
    seq = [(0.0, 0.1), (0.0, 0.2), (0.0, 0.6)]  # in the position band, swing leaves at end
    pts = [(i * dt, XF + e, 0.0, th * DEG, 0.0) for i, (e, th) in enumerate(seq)]
    m = feed(pts)
    assert m["arrival_time"] == 0.0
    assert m["settling_time"] is None
    assert m["residual_swing_deg"] == pytest.approx(0.6, rel=1e-14)
    seq2 = [(0.0, 0.6), (0.0, 0.49), (0.01, 0.0)]  # ends outside the position band
    m2 = feed([(i * dt, XF + e, 0.0, th * DEG, 0.0) for i, (e, th) in enumerate(seq2)])
    assert m2["settling_time"] is None
    assert m2["arrival_time"] == 0.0


def test_payload_settling_uses_the_loads_position_not_the_trolleys():
    """The load at x + l sin(theta) must be within 5 mm of x_f (and |theta| <= 0.5 deg)
    to the end.  With theta = 0.4 deg the load sits l sin(theta) = 5.24 mm beside the
    trolley: a trolley on the target does not settle the load, and a trolley 5 mm short
    with the load swung over the target does."""
    dt = 0.5
    th = 0.4 * DEG
    off = ROPE * math.sin(th)  # 5.236 mm
    assert 5e-3 < off < 5.5e-3
    # trolley exactly on target, load 5.24 mm beyond it: trolley settled, load not
    m = feed([(i * dt, XF, 0.0, th, 0.0) for i in range(4)])
    assert m["settling_time"] == 0.0
    assert m["payload_settling_time"] is None
    # trolley 0.5 mm beyond the 4 mm band short of the target, load swung to within 0.3 mm
    x = XF - off + 3e-4
    m = feed([(i * dt, x, 0.0, th, 0.0) for i in range(4)])
    assert m["settling_time"] is None
    assert m["payload_settling_time"] == 0.0
    # the final stretch: leaving the band clears the candidate, re-entering restarts it
    seq = [(XF, 0.0), (XF + 0.0051, 0.0), (XF + 0.0049, 0.0), (XF, 0.2 * DEG),
           (XF, 0.6 * DEG), (XF, 0.0), (XF - 0.001, 0.0)]
    m = feed([(i * dt, x, 0.0, t, 0.0) for i, (x, t) in enumerate(seq)])
    assert m["payload_settling_time"] == 5 * dt
    # the same band with l -> 0 is the trolley's own 5 mm band
    m = feed([(i * dt, x, 0.0, t, 0.0) for i, (x, t) in enumerate(seq)], rope=0.0)
    assert m["payload_settling_time"] == 5 * dt


def test_payload_settles_after_the_trolley_in_a_closed_loop_run():
    """On exp1 without friction PD settles the load within the horizon, and the compiled
    accumulator's payload settling time equals the one recomputed from the recording."""
    import antiswing as asw

    r = asw.simulate_scenario("exp1", kind="pd", overrides={"simulation.t_final": 20.0, "friction.static": 0.0,
                                                           "friction.quadratic": 0.0})
    rope = r.scenario.plant.rope_length
    tp = r.metrics["payload_settling_time"]
    assert tp is not None
    # the load at the end is over the target to far better than 5 mm
    x, th = r.state[-1, 0], r.state[-1, 2]
    assert abs(x + rope * math.sin(th) - r.rail.target) < 5e-3
    # recomputed from the recording (an independent path over the same points)
    load = r.state[:, 0] + rope * np.sin(r.state[:, 2])
    inside = (np.abs(load - r.rail.target) <= 5e-3) & (np.abs(r.state[:, 2]) <= 0.5 * DEG)
    last_out = np.flatnonzero(~inside)[-1]
    assert tp == pytest.approx(r.time[last_out + 1], abs=1e-12)


def test_force_energy_and_max_force_left_rectangles():
    # non-uniform (binary-exact) steps: sum F_k^2 (t_{k+1} - t_k), the last F owns nothing
    ts = [0.0, 0.5, 0.75, 1.75, 2.0]
    Fs = [1.0, -2.0, 3.0, 0.5, 100.0]
    m = feed([(t, 0.0, 0.0, 0.0, F) for t, F in zip(ts, Fs, strict=True)])
    expected = 1.0 * 0.5 + 4.0 * 0.25 + 9.0 * 1.0 + 0.25 * 0.25
    assert m["force_energy"] == expected  # all terms and partial sums exact in binary
    assert m["max_abs_force"] == 100.0


# --------------------------------------------------------------------------------------
# 8. Run status on divergence
# --------------------------------------------------------------------------------------

class _NaNAfter(antiswing.Controller):
    """Returns 1 N until t_nan, NaN from then on."""

    name = "nan_after"

    def __init__(self, t_nan):
        self.t_nan = t_nan
        super().__init__()

    def law(self, t, state, internal):
        return (float("nan") if t >= self.t_nan else 1.0), np.zeros(0)


MODES = ["sampled", "continuous"]


@pytest.mark.parametrize("mode", MODES)
def test_nan_force_at_start_is_diverged_non_finite(mode):
    res = antiswing.simulate(_NaNAfter(0.0), settings=SimulationSettings(mode=mode,
                                                                         t_final=1.0))
    assert res.status == "diverged"
    assert "non-finite" in res.message
    assert not res.ok
    assert_finite_or_none(res.metrics)
    assert np.all(np.isfinite(res.state)) and np.all(np.isfinite(res.force))


@pytest.mark.parametrize("mode", MODES)
def test_nan_force_mid_run_is_diverged_non_finite(mode):
    # The controller returns NaN from t = 0.5 s on.  The engine documents that a
    # non-finite force ends the run as 'diverged' (not 'solver_failed').
    res = antiswing.simulate(_NaNAfter(0.5), settings=SimulationSettings(mode=mode,
                                                                         t_final=2.0))
    assert res.status == "diverged", res.message
    assert "non-finite" in res.message
    assert_finite_or_none(res.metrics)
    assert np.all(np.isfinite(res.state)) and np.all(np.isfinite(res.force))
    assert res.time[-1] < 0.5  # nothing after the NaN is recorded
    assert res.time[-1] > 0.45  # ... but everything before it is


@pytest.mark.parametrize("mode", MODES)
def test_nan_force_message_reports_when_the_force_went_nan(mode):
    # The force is finite at every instant t < 0.5 s and NaN at t = 0.5 s (a control
    # instant in sampled mode, an output-grid point in continuous mode), so the message
    # must say 't = 0.5 s', not the time of the last good sample.
    res = antiswing.simulate(_NaNAfter(0.5), settings=SimulationSettings(mode=mode,
                                                                         t_final=2.0))
    assert "t = 0.5 s" in res.message, res.message


@pytest.mark.parametrize("mode", MODES)
def test_huge_force_hits_the_hard_stop(mode):
    rail = RailParams()
    res = antiswing.simulate(_ConstantForce(1e4), rail=rail,
                             settings=SimulationSettings(mode=mode, t_final=2.0))
    assert res.status == "diverged"
    assert "hard stop" in res.message
    # the last recorded state is the one that reached the stop, and it is finite
    assert abs(res.state[-1, 0]) >= rail.stop
    assert np.all(np.abs(res.state[:-1, 0]) < rail.stop)
    assert np.all(np.isfinite(res.state))
    assert_finite_or_none(res.metrics)
    m = res.metrics
    assert m["violated"] is True
    assert m["worst_excursion"] == pytest.approx(abs(res.state[-1, 0]) - rail.limit,
                                                 rel=1e-12)
    # from rest at -0.3 m under ~1e4/8 m/s^2 the stop at 0.802 m is reached in
    # sqrt(2 * 1.1 / 1250) ~ 0.042 s (the swing modifies this by tens of percent)
    assert 0.02 < res.time[-1] < 0.08
    assert m["first_crossing_time"] < res.time[-1]


@pytest.mark.parametrize("mode", MODES)
def test_swing_limit_stops_the_run(mode):
    res = antiswing.simulate(
        _ConstantForce(30.0), initial=InitialParams(swing_deg=1.0),
        settings=SimulationSettings(mode=mode, t_final=3.0, max_swing_deg=5.0))
    assert res.status == "diverged"
    assert "max_swing_deg" in res.message
    assert abs(res.state[-1, 2]) >= math.radians(5.0)
    assert np.all(np.abs(res.state[:-1, 2]) < math.radians(5.0))
    assert_finite_or_none(res.metrics)
