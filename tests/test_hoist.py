"""The hoisting plant (antiswing.hoist): equations (H1)-(H10) checked against an independent
sympy derivation, by energy, by the power balance, by the reduction to the fixed-rope plant
and by symmetry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from antiswing import dynamics
from antiswing.errors import InputError
from antiswing.hoist import (
    H_LOCKED,
    H_MH,
    HoistParams,
    brake_force_c,
    hoist_accelerations_c,
    hoist_constants,
    hoist_energy,
    hoist_force_applied,
    hoist_power_balance,
    hoist_response_c,
    hoist_rk4_from_c,
    hoist_rk4_step_c,
    hoist_tension_c,
    hoist_tension_grad_c,
    pack_hoist,
)
from antiswing.params import FrictionParams, PlantParams, build, pack_plant

sympy = pytest.importorskip("sympy")

G = 9.8


def _plant(**kw):
    plant = {k: kw.pop(k) for k in list(kw) if k in PlantParams.model_fields}
    fr = {k: kw.pop(k) for k in list(kw) if k in ("static", "quadratic", "smoothing")}
    assert not kw
    return pack_plant(PlantParams(**plant), FrictionParams(**fr))


# ----------------------------------------------------------------- the sympy derivation

@pytest.fixture(scope="module")
def lagrange():
    """(H1)-(H3) and the tension derived here from the Lagrangian with sympy, independently
    of the package: ``accel(state, F, F_l, params) -> (xdd, thdd, ldd)``,
    ``tension(...)``, ``energy(...)`` and ``grad_energy(...)``."""
    t = sympy.symbols("t")
    M, m, m_h, g, d, f_r0, k_r, eps, f_h0, b_h, eps_h = sympy.symbols(
        "M m m_h g d f_r0 k_r eps f_h0 b_h eps_h", real=True)
    F, F_l = sympy.symbols("F F_l", real=True)
    x, l, th = (sympy.Function(n)(t) for n in ("x", "l", "theta"))
    q = [x, l, th]
    qd = [sympy.diff(v, t) for v in q]
    # the payload at (x + l sin th, -l cos th); the drum's equivalent mass moves with ldot
    px = x + l * sympy.sin(th)
    py = -l * sympy.cos(th)
    vx, vy = sympy.diff(px, t), sympy.diff(py, t)
    T = (sympy.Rational(1, 2) * M * qd[0] ** 2 + sympy.Rational(1, 2) * m * (vx ** 2 + vy ** 2)
         + sympy.Rational(1, 2) * m_h * qd[1] ** 2)
    V = m * g * py
    L = T - V
    f_r = f_r0 * sympy.tanh(qd[0] / eps) - k_r * sympy.Abs(qd[0]) * qd[0]
    f_h = f_h0 * sympy.tanh(qd[1] / eps_h) + b_h * qd[1]
    Q = [F - f_r, F_l - f_h, -d * qd[2]]
    eqs = [sympy.diff(sympy.diff(L, qd[i]), t) - sympy.diff(L, q[i]) - Q[i] for i in range(3)]
    # plain symbols for the states and accelerations
    X, Xd, Xdd, Ll, Ld, Ldd, Th, Thd, Thdd = sympy.symbols(
        "X Xd Xdd Ll Ld Ldd Th Thd Thdd", real=True)
    sub = {sympy.diff(x, t, 2): Xdd, sympy.diff(l, t, 2): Ldd, sympy.diff(th, t, 2): Thdd}
    sub1 = {qd[0]: Xd, qd[1]: Ld, qd[2]: Thd}
    sub0 = {x: X, l: Ll, th: Th}

    def plain(e):
        return e.subs(sub).subs(sub1).subs(sub0)

    eqs = [plain(e) for e in eqs]
    A, b = sympy.linear_eq_to_matrix(eqs, [Xdd, Ldd, Thdd])
    args = (X, Xd, Th, Thd, Ll, Ld, F, F_l, M, m, m_h, g, d, f_r0, k_r, eps, f_h0, b_h, eps_h)
    fA = sympy.lambdify(args, A.tolist(), "math")
    fb = sympy.lambdify(args, b.tolist(), "math")
    # payload acceleration (second derivative of its position) for the tension
    ax = plain(sympy.diff(px, t, 2))
    ay = plain(sympy.diff(py, t, 2))
    # m a = -T_r e - m g y_hat + (a force normal to the rope), e = (sin th, -cos th)
    tens = m * g * sympy.cos(Th) - m * (ax * sympy.sin(Th) - ay * sympy.cos(Th))
    f_tens = sympy.lambdify((*args, Xdd, Ldd, Thdd), tens, "math")
    E = plain(T + V)
    f_E = sympy.lambdify(args, E, "math")
    f_gE = sympy.lambdify(args, [sympy.diff(E, v) for v in (X, Xd, Th, Thd, Ll, Ld)], "math")

    def pars(p, ph):
        return (p[0], p[1], ph[H_MH], p[3], p[4], p[5], p[6], p[7], ph[3], ph[2], ph[4])

    def accel(s, F_, Fl_, p, ph):
        a = (*s, F_, Fl_, *pars(p, ph))
        sol = np.linalg.solve(np.array(fA(*a), dtype=float),
                              np.array(fb(*a), dtype=float).ravel())
        return sol[0], sol[2], sol[1]  # (xdd, thdd, ldd)

    def tension(s, F_, Fl_, p, ph):
        xdd, thdd, ldd = accel(s, F_, Fl_, p, ph)
        return f_tens(*s, F_, Fl_, *pars(p, ph), xdd, ldd, thdd)

    def energy(s, p, ph):
        return f_E(*s, 0.0, 0.0, *pars(p, ph))

    def grad_energy(s, p, ph):
        return np.array(f_gE(*s, 0.0, 0.0, *pars(p, ph)), dtype=float)

    return {"accel": accel, "tension": tension, "energy": energy, "grad_energy": grad_energy}


def _random_cases(rng, n):
    """n random (state, F, F_l, p, ph) over a wide range of parameters and states."""
    out = []
    for _ in range(n):
        p = _plant(trolley_mass=rng.uniform(0.5, 20), payload_mass=rng.uniform(0.1, 10),
                   gravity=rng.uniform(1, 20), pivot_damping=rng.uniform(0, 0.5),
                   static=rng.uniform(0, 10), quadratic=-rng.uniform(0, 2),
                   smoothing=rng.uniform(0.005, 0.5))
        ph = pack_hoist(HoistParams(equivalent_mass=rng.uniform(0, 10),
                                    viscous=rng.uniform(0, 5), static=rng.uniform(0, 3),
                                    smoothing=rng.uniform(0.005, 0.5)))
        s = (rng.uniform(-1, 1), rng.uniform(-2, 2), rng.uniform(-1.4, 1.4),
             rng.uniform(-3, 3), rng.uniform(0.1, 3), rng.uniform(-2, 2))
        out.append((s, rng.uniform(-50, 50), rng.uniform(-50, 50), p, ph))
    return out


def _close(a, b, scale):
    """|a - b| <= 1e-12 (|b| + scale): relative, with the absolute floor ``scale``."""
    return abs(a - b) <= 1e-12 * (abs(b) + scale)


def test_accelerations_match_sympy_lagrange(lagrange):
    """(H4)-(H6) equal the accelerations of the Lagrangian derived by sympy (solved by
    LU from its mass matrix) at 300 random states and parameter sets, to 1e-12 relative
    with a floor of 1e-12 * (g + |F|/M + |F_l|/m) (the accelerations' own scale: the
    two solutions round differently; their difference is a few ulp of that scale times the
    3x3 system's condition number)."""
    rng = np.random.default_rng(14)
    worst = 0.0
    for s, F, Fl, p, ph in _random_cases(rng, 300):
        ref = lagrange["accel"](s, F, Fl, p, ph)
        got = hoist_accelerations_c(*s, F, Fl, hoist_constants(p, ph))
        scale = p[3] + abs(F) / p[0] + abs(Fl) / p[1]
        for a, b in zip(got, ref, strict=True):
            worst = max(worst, abs(a - b) / (abs(b) + scale))
            assert _close(a, b, scale), (s, got, ref)
    print("worst relative difference to sympy:", worst)
    assert worst < 1e-12


def test_tension_matches_payload_balance(lagrange):
    """(H7) equals the tension from the payload's Newton balance along the rope, with the
    payload's acceleration differentiated by sympy (floor m g)."""
    rng = np.random.default_rng(7)
    for s, F, Fl, p, ph in _random_cases(rng, 200):
        ref = lagrange["tension"](s, F, Fl, p, ph)
        got = hoist_tension_c(*s, F, Fl, hoist_constants(p, ph))
        assert _close(got, ref, p[1] * p[3] + abs(F) + abs(Fl)), (s, got, ref)


def test_tension_is_affine_in_the_inputs_with_the_stated_slopes():
    """hoist_tension_grad_c's slopes: at 200 random states, T_r under other inputs
    (F', F_l') equals T_r + dT/dF (F' - F) + dT/dF_l (F_l' - F_l) (the sampled loop's
    re-check under a new period's inputs) to 1e-12 relative, floor m g + |F'| + |F_l'|
    (and (H7) itself is checked against sympy above)."""
    rng = np.random.default_rng(21)
    for s, F, Fl, p, ph in _random_cases(rng, 200):
        c = hoist_constants(p, ph)
        t0, g_f, g_l = hoist_tension_grad_c(*s, F, Fl, c)
        assert t0 == hoist_tension_c(*s, F, Fl, c)
        F2, Fl2 = rng.uniform(-50, 50), rng.uniform(-50, 50)
        direct = hoist_tension_c(*s, F2, Fl2, c)
        affine = t0 + g_f * (F2 - F) + g_l * (Fl2 - Fl)
        assert _close(affine, direct, p[1] * p[3] + abs(F2) + abs(Fl2)), (s, affine, direct)


def test_accelerations_are_affine_in_the_inputs_with_the_stated_slopes(lagrange):
    """hoist_response_c's slopes: at 200 random states, (H4)-(H6) under other inputs
    (F', F_l') equal the accelerations plus the slopes times the change (the loop's first
    RK4 stage after a taut-rope check, antiswing.hoist_loop.first_stage) to 1e-12
    relative, floor g + (|F'| + |F_l'|)/m; the slopes themselves equal sympy's
    derivatives of its own accelerations (an independent derivation); and with no change
    the first stage is the direct evaluation bit for bit, so an RK4 step from it is
    hoist_rk4_step_c's."""
    from antiswing.hoist_loop import first_stage

    rng = np.random.default_rng(33)
    for s, F, Fl, p, ph in _random_cases(rng, 200):
        c = hoist_constants(p, ph)
        r = hoist_response_c(*s, F, Fl, c)
        direct = hoist_accelerations_c(*s, F, Fl, c)
        assert r[:3] == direct and r[3:6] == hoist_tension_grad_c(*s, F, Fl, c)
        assert first_stage(r, 0.0, 0.0) == direct
        h = 1e-3
        assert hoist_rk4_from_c(*s, F, Fl, c, h, *first_stage(r, 0.0, 0.0)) == \
            hoist_rk4_step_c(*s, F, Fl, c, h)
        F2, Fl2 = rng.uniform(-50, 50), rng.uniform(-50, 50)
        moved = hoist_accelerations_c(*s, F2, Fl2, c)
        affine = first_stage(r, F2 - F, Fl2 - Fl)
        scale = p[3] + (abs(F2) + abs(Fl2)) / p[1]
        for a, b in zip(affine, moved, strict=True):
            assert _close(a, b, scale), (s, affine, moved)
        # against sympy: the slopes are d(accelerations)/d(inputs) of the Lagrangian's
        base = np.array(lagrange["accel"](s, F, Fl, p, ph))
        ref_f = np.array(lagrange["accel"](s, F + 1.0, Fl, p, ph)) - base
        ref_l = np.array(lagrange["accel"](s, F, Fl + 1.0, p, ph)) - base
        for got, want in zip((r[6], r[8], r[10], r[7], r[9], r[11]), (*ref_f, *ref_l),
                             strict=True):
            assert _close(got, want, 1.0 / p[1] + 1.0 / s[4]), (s, got, want)


def test_energy_and_power_identity_match_sympy(lagrange):
    """(H9) is sympy's T + V, and (H10) is grad(E) . f(state) with f the equations of
    motion: the power balance holds as an identity at 200 random states (floor: the
    size of the terms, |F xdot| + |F_l ldot| + the kinetic scale)."""
    rng = np.random.default_rng(9)
    for s, F, Fl, p, ph in _random_cases(rng, 200):
        e_ref = lagrange["energy"](s, p, ph)
        e = hoist_energy(*s, p, ph)
        assert _close(e, e_ref, p[1] * p[3] * s[4] + 1.0)
        xdd, thdd, ldd = hoist_accelerations_c(*s, F, Fl, hoist_constants(p, ph))
        f = np.array([s[1], xdd, s[3], thdd, s[5], ldd])
        ref = float(lagrange["grad_energy"](s, p, ph) @ f)
        got = hoist_power_balance(*s, F, Fl, p, ph)
        terms = np.abs(lagrange["grad_energy"](s, p, ph) * f).sum()
        assert abs(got - ref) <= 1e-12 * (terms + 1.0), (s, got, ref)


# ------------------------------------------------------------------ the integrator

def _run(s0, h, n, p, ph, forces=None):
    """n hoist RK4 steps from s0 (inputs (F, F_l) per step from ``forces(k)``)."""
    c = hoist_constants(p, ph)
    s = tuple(s0)
    out = [s]
    for k in range(n):
        F, Fl = forces(k) if forces is not None else (0.0, 0.0)
        s = hoist_rk4_step_c(*s, F, Fl, c, h)
        out.append(s)
    return np.array(out)


def test_energy_conserved_with_fourth_order_convergence():
    """No friction, no damping, no input: E_h of (H9) is conserved to RK4's accuracy, and
    its drift over 1 s falls as h^4 (measured order in [3.6, 4.4] over h = 0.02, 0.01,
    0.005 s).  The rope is paid out by the payload's weight (no hoist force), so l, theta
    and x all move."""
    p = _plant(pivot_damping=0.0, static=0.0, quadratic=0.0)
    ph = pack_hoist(HoistParams(viscous=0.0, static=0.0, equivalent_mass=2.0))
    s0 = (0.0, 0.2, 0.3, 0.5, 0.6, -1.0)
    e0 = hoist_energy(*s0, p, ph)
    drift = []
    for h in (0.02, 0.01, 0.005):
        traj = _run(s0, h, int(round(1.0 / h)), p, ph)
        e = np.array([hoist_energy(*row, p, ph) for row in traj])
        drift.append(np.max(np.abs(e - e0)))
    orders = np.log2(np.array(drift[:-1]) / np.array(drift[1:]))
    print("energy drift [J] at h = 0.02, 0.01, 0.005:", drift, "orders", orders)
    assert np.all((orders > 3.6) & (orders < 4.4)), (drift, orders)
    assert drift[-1] < 1e-7 * abs(e0) + 1e-9  # |E0| ~ 6 J


def _simpson(y, h):
    return h / 3.0 * (y[0] + y[-1] + 4.0 * y[1:-1:2].sum() + 2.0 * y[2:-1:2].sum())


def test_power_balance_integrated_with_inputs():
    """With both inputs (piecewise constant on a 0.02 s grid, as a digital loop holds
    them), rail and hoist friction and pivot damping: E_h(t) - E_h(0) equals the integral
    of (H10) (composite Simpson over the steps, inputs constant on each Simpson panel).
    Both the RK4 state and Simpson are 4th order, so the mismatch falls ~16x when h halves
    (asserted > 10x) and is < 1e-10 J at h = 1e-3 s (measured 6e-13) (the trolley force alone does > 1 J)."""
    p = _plant(pivot_damping=0.05, static=4.4, quadratic=-0.5, smoothing=0.2)
    ph = pack_hoist(HoistParams(viscous=2.0, static=0.5, smoothing=0.2, equivalent_mass=2.0))
    s0 = (0.0, 0.3, 0.1, 0.0, 0.6, 0.2)
    m = 1.0

    def inputs(t):
        k = math.floor(t / 0.02 + 1e-9)
        return 6.0 + 3.0 * math.sin(0.7 * k), -m * G + 2.0 * math.cos(1.3 * k)

    mismatch = []
    for h in (2e-3, 1e-3):
        n = int(round(2.0 / h))
        per = int(round(0.02 / h))
        traj = _run(s0, h, n, p, ph, forces=lambda k, h=h, per=per: inputs((k // per) * 0.02))
        e = np.array([hoist_energy(*row, p, ph) for row in traj])
        work = trolley_work = 0.0
        for j in range(0, n, per):  # one Simpson panel per hold interval
            F, Fl = inputs(j * h)
            seg = traj[j:j + per + 1]
            pw = np.array([hoist_power_balance(*row, F, Fl, p, ph) for row in seg])
            work += _simpson(pw, h)
            trolley_work += _simpson(F * seg[:, 1], h)
        assert trolley_work > 1.0  # the inputs do real work (F xdot alone: ~2.4 J)
        mismatch.append(abs((e[-1] - e[0]) - work))
    print("power balance mismatch [J] at h = 2e-3, 1e-3:", mismatch)
    assert mismatch[0] / mismatch[1] > 10.0, mismatch
    assert mismatch[1] < 1e-10, mismatch


# ------------------------------------------------------- reduction to the fixed rope

def _fixed_p(p, l):
    q = p.copy()
    q[dynamics.P_l] = l
    return q


def test_locked_equations_equal_fixed_plant_and_free_equations():
    """At random states with ldot = 0: the locked hoist (H8) gives the fixed plant's
    (27)-(28) (dynamics.accelerations) to 1e-12 relative (floor g), and the free hoist
    (H4)-(H6) driven by the brake's reaction force gives the same xddot, thetaddot and
    lddot = 0 to the same tolerance: the free equations reduce to the fixed rope."""
    rng = np.random.default_rng(3)
    for s, F, _, p, ph in _random_cases(rng, 200):
        x, xd, th, thd, l, _ = s
        ref = dynamics.accelerations(x, xd, th, thd, F, _fixed_p(p, l))
        ph_locked = ph.copy()
        ph_locked[H_LOCKED] = 1.0
        cl = hoist_constants(p, ph_locked)
        lock = hoist_accelerations_c(x, xd, th, thd, l, 0.0, F, 0.0, cl)
        fl = brake_force_c(x, xd, th, thd, l, F, hoist_constants(p, ph))
        free = hoist_accelerations_c(x, xd, th, thd, l, 0.0, F, fl, hoist_constants(p, ph))
        scale = p[3] + abs(F) / p[0]
        for got in (lock, free):
            assert _close(got[0], ref[0], scale) and _close(got[1], ref[1], scale)
        assert lock[2] == 0.0
        assert abs(free[2]) <= 1e-12 * scale


def test_locked_trajectory_equals_fixed_rk4():
    """10 s of the locked hoist (hoist_rk4_step_c) and of dynamics.rk4_step_c under the same
    force profile, friction on: l stays exactly l0 and ldot exactly 0, and x, theta agree
    to 1e-13 (m, rad; measured 9e-16).  Not bit for bit: (H8) orders the arithmetic
    differently from (28), so a step can differ by a few ulp (~1e-16); the swing is lightly
    damped and not chaotic, so such differences add up at most linearly, and the bound
    leaves room for ~1000 of them."""
    p = _plant()
    l0 = 0.8
    cl = hoist_constants(p, pack_hoist(HoistParams(), locked=True))
    pc = dynamics.plant_constants(_fixed_p(p, l0))
    h = 1e-3
    s = (-0.3, 0.0, 0.05, 0.0, l0, 0.0)
    f = (-0.3, 0.0, 0.05, 0.0)
    worst = 0.0
    for k in range(10_000):
        F = 8.0 * math.sin(0.9 * k * h) + 2.0
        s = hoist_rk4_step_c(*s, F, -9.8, cl, h)
        f = dynamics.rk4_step_c(*f, F, pc, h)
        worst = max(worst, abs(s[0] - f[0]), abs(s[2] - f[2]))
    assert s[4] == l0 and s[5] == 0.0
    assert worst < 1e-13, worst
    assert abs(f[0] + 0.3) > 0.1  # the trolley did move


def test_free_hoist_held_by_brake_reaction_follows_fixed_rope():
    """The free equations (H4)-(H6) integrated by RK4 with, at every stage, the hoist
    force the brake would apply (the free hoist held by a perfect position servo): 2 s
    of x, theta agree with dynamics.rk4_step_c to 1e-13 (measured 1e-16), and l moves
    < 1e-14 m (lddot is zero to rounding at every stage; the rounding bound as in the
    locked test)."""
    p = _plant()
    c = hoist_constants(p, pack_hoist(HoistParams()))
    l0 = 0.8
    pc = dynamics.plant_constants(_fixed_p(p, l0))
    h = 1e-3
    y = np.array([-0.3, 0.0, 0.05, 0.0, l0, 0.0])
    f = (-0.3, 0.0, 0.05, 0.0)

    def rhs(y, F):
        fl = brake_force_c(y[0], y[1], y[2], y[3], y[4], F, c)
        xdd, thdd, ldd = hoist_accelerations_c(*y, F, fl, c)
        return np.array([y[1], xdd, y[3], thdd, y[5], ldd])

    worst = 0.0
    for k in range(2000):
        F = 8.0 * math.sin(0.9 * k * h) + 2.0
        k1 = rhs(y, F)
        k2 = rhs(y + 0.5 * h * k1, F)
        k3 = rhs(y + 0.5 * h * k2, F)
        k4 = rhs(y + h * k3, F)
        y = y + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        f = dynamics.rk4_step_c(*f, F, pc, h)
        worst = max(worst, abs(y[0] - f[0]), abs(y[2] - f[2]))
    assert worst < 1e-13, worst
    assert abs(y[4] - l0) < 1e-14


# ------------------------------------------------------------------ other properties

def test_mirror_symmetry_is_exact():
    """x -> -x, theta -> -theta, F -> -F maps (H4)-(H6) and the RK4 step exactly (every
    term is odd or even in the mirrored variables, and sin, tanh are exactly odd), with l
    and F_l unchanged: bit for bit, over 2000 steps."""
    rng = np.random.default_rng(5)
    for s, F, Fl, p, ph in _random_cases(rng, 100):
        c = hoist_constants(p, ph)
        a = hoist_accelerations_c(*s, F, Fl, c)
        mir = (-s[0], -s[1], -s[2], -s[3], s[4], s[5])
        b = hoist_accelerations_c(*mir, -F, Fl, c)
        assert (b[0], b[1], b[2]) == (-a[0], -a[1], a[2])
    p = _plant()
    c = hoist_constants(p, pack_hoist(HoistParams()))
    s = (0.1, 0.2, 0.3, -0.1, 0.6, 0.1)
    m = (-0.1, -0.2, -0.3, 0.1, 0.6, 0.1)
    for k in range(2000):
        F = 5.0 * math.cos(0.01 * k)
        s = hoist_rk4_step_c(*s, F, -9.0, c, 1e-3)
        m = hoist_rk4_step_c(*m, -F, -9.0, c, 1e-3)
    assert m == (-s[0], -s[1], -s[2], -s[3], s[4], s[5])


def test_static_holding_and_slack_rope():
    """Hanging at rest with F_l = -m g: lddot = 0 exactly and the tension is m g (H7).
    Paying out with F_l - F_h > m_h g (a light drum pushed out harder than the payload can
    fall) gives a negative tension: by (H2)/(H7) T_r = m_h lddot - (F_l - F_h)."""
    p = _plant()
    ph = pack_hoist(HoistParams(equivalent_mass=0.5, static=0.0, viscous=0.0))
    c = hoist_constants(p, ph)
    s = (0.0, 0.0, 0.0, 0.0, 0.8, 0.0)
    assert hoist_accelerations_c(*s, 0.0, -G, c) == (0.0, 0.0, 0.0)
    assert hoist_tension_c(*s, 0.0, -G, c) == pytest.approx(G, rel=1e-15)
    # T_r = m_h lddot - F_l, lddot = (F_l + m g)/(m + m_h): T_r = (m_h m g - m F_l)/(m + m_h)
    for Fl in (2.0, 4.0, 10.0):
        t = hoist_tension_c(*s, 0.0, Fl, c)
        assert t == pytest.approx((0.5 * G - Fl) / 1.5, rel=1e-14)
    assert hoist_tension_c(*s, 0.0, 10.0, c) < 0.0 < hoist_tension_c(*s, 0.0, 4.0, c)
    assert brake_force_c(*s[:5], 0.0, c) == pytest.approx(-G, rel=1e-15)


def test_hoist_force_limit():
    ph = pack_hoist(HoistParams(force_limit=12.0))
    assert [hoist_force_applied(f, ph) for f in (-20.0, -12.0, 3.0, 12.0, 50.0)] == \
        [-12.0, -12.0, 3.0, 12.0, 12.0]
    assert math.isnan(hoist_force_applied(math.nan, ph))


@pytest.mark.parametrize("data, msg", [
    ({"equivalent_mas": 2.0}, "unknown key 'hoist.equivalent_mas'"),
    ({"min_length": 1.0, "max_length": 0.5}, "hoist.min_length = 1 must be < "),
    ({"initial_length": 5.0}, "hoist.initial_length = 5: must be within"),
    ({"force_limit": 0.0}, "hoist.force_limit = 0.0: must be greater than 0"),
    ({"present": 1}, "hoist.present = 1: must be true or false"),
])
def test_hoist_params_refuse_bad_input(data, msg):
    with pytest.raises(InputError) as exc:
        build(HoistParams, data, "hoist")
    assert str(exc.value).startswith(msg), str(exc.value)
