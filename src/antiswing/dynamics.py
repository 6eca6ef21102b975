"""Equations of motion of the 2-D overhead crane: the only place the physics lives.

Paper: Sun, Fang & Chen, *Adaptive antiswing control for cranes in the presence of rail
length constraints and uncertainties*, eqs. (1)-(3), (8), (27)-(28).

All functions are numba kernels over scalars and the packed plant array ``p`` (slots
``P_*`` of :mod:`antiswing.params`).  They are callable from plain Python as they are (numba
compiles them on first use) and are called, unchanged, by the compiled sampled loop, the
batch path and the ``solve_ivp`` right-hand side.  ``kernel.py_func`` gives the interpreted
twin of any of them.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import kernel
from ._math import tanh
from .params import N_PLANT, P_EPS, P_FR0, P_KR, P_M, P_d, P_g, P_l, P_m  # noqa: F401


@kernel
def friction_force_c(xdot, f_r0, k_r, inv_eps):
    """Eq. (3) with ``1/eps`` given: the one implementation of the friction law."""
    return f_r0 * tanh(xdot * inv_eps) - k_r * abs(xdot) * xdot


@kernel
def friction_force(xdot, f_r0, k_r, eps):
    """Rail friction F_r of eq. (3) [N].

    ``F_r = f_r0 tanh(xdot/eps) - k_r |xdot| xdot``; with ``f_r0 >= 0`` and ``k_r <= 0`` it
    has the sign of ``xdot`` and enters (1) as ``F - F_r``, i.e. it opposes the motion.
    """
    return friction_force_c(xdot, f_r0, k_r, 1.0 / eps)


@kernel
def plant_constants(p):
    """Per-run constants of the equations of motion, from the packed plant ``p``.

    Computed once per run so the hot loop multiplies instead of dividing:
    ``(M, m, m l, m g, d/l, 1/l, g/l, d/(m l^2), f_r0, k_r, 1/eps)``.
    """
    M = p[P_M]
    m = p[P_m]
    l = p[P_l]
    g = p[P_g]
    d = p[P_d]
    return (M, m, m * l, m * g, d / l, 1.0 / l, g / l, d / (m * l * l), p[P_FR0], p[P_KR],
            1.0 / p[P_EPS])


@kernel
def equations_of_motion(force, s, cth, thetadot, f_r, c):
    """Eqs. (28) then (27) given ``sin(theta)``, ``cos(theta)`` and the friction ``f_r``:
    ``(xddot, thetaddot)``.

    Arithmetic only, so the same source also builds the symbolic crane (CasADi, in
    :mod:`antiswing.planning`) from its ``py_func``; ``c`` is :func:`plant_constants`.
    """
    M, m, ml, mg, d_l, inv_l, g_l, d_ml2, f_r0, k_r, inv_eps = c
    # (28): the pivot torque d*thetadot reaches the trolley through the rope as (d/l) cos.
    xdd = (force - f_r + d_l * cth * thetadot + ml * thetadot * thetadot * s
           + mg * s * cth) / (M + m * s * s)
    # (27)
    thdd = -cth * xdd * inv_l - g_l * s - d_ml2 * thetadot
    return xdd, thdd


@kernel
def accelerations_c(x, xdot, theta, thetadot, force, c):
    """:func:`accelerations` with the constants of :func:`plant_constants` (the one
    implementation of eqs. (27)-(28))."""
    f_r = friction_force_c(xdot, c[8], c[9], c[10])  # (3)
    return equations_of_motion(force, math.sin(theta), math.cos(theta), thetadot, f_r, c)


@kernel
def accelerations(x, xdot, theta, thetadot, force, p):
    """Trolley and swing accelerations (xddot [m/s^2], thetaddot [rad/s^2]).

    Closed form of the mass-matrix system (1)-(2): eq. (28) for xddot, then eq. (27)
    for thetaddot.  ``x`` does not enter (the rail is flat); it is taken so every caller
    passes the whole state.
    """
    return accelerations_c(x, xdot, theta, thetadot, force, plant_constants(p))


@kernel
def rk4_step_c(x, xdot, theta, thetadot, force, c, h):
    """:func:`rk4_step` with precomputed plant constants ``c``."""
    a1, b1 = accelerations_c(x, xdot, theta, thetadot, force, c)
    hh = 0.5 * h
    x2 = x + hh * xdot
    v2 = xdot + hh * a1
    q2 = theta + hh * thetadot
    w2 = thetadot + hh * b1
    a2, b2 = accelerations_c(x2, v2, q2, w2, force, c)
    x3 = x + hh * v2
    v3 = xdot + hh * a2
    q3 = theta + hh * w2
    w3 = thetadot + hh * b2
    a3, b3 = accelerations_c(x3, v3, q3, w3, force, c)
    x4 = x + h * v3
    v4 = xdot + h * a3
    q4 = theta + h * w3
    w4 = thetadot + h * b3
    a4, b4 = accelerations_c(x4, v4, q4, w4, force, c)
    h6 = h / 6.0
    return (x + h6 * (xdot + 2.0 * v2 + 2.0 * v3 + v4),
            xdot + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4),
            theta + h6 * (thetadot + 2.0 * w2 + 2.0 * w3 + w4),
            thetadot + h6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4))


@kernel
def rk4_step(x, xdot, theta, thetadot, force, p, h):
    """One classical RK4 step of length ``h`` [s] with the force held constant (ZOH).

    Returns the new ``(x, xdot, theta, thetadot)``.  Scalars, not arrays, so the hot loop
    allocates nothing.
    """
    return rk4_step_c(x, xdot, theta, thetadot, force, plant_constants(p), h)


@kernel
def energy(x, xdot, theta, thetadot, p):
    """Crane energy E of eq. (8) [J] (zero hanging at rest, positive elsewhere)."""
    M = p[P_M]
    m = p[P_m]
    l = p[P_l]
    return (0.5 * (M + m) * xdot * xdot + m * l * xdot * thetadot * math.cos(theta)
            + 0.5 * m * l * l * thetadot * thetadot + m * p[P_g] * l * (1.0 - math.cos(theta)))


@kernel
def power_balance(x, xdot, theta, thetadot, force, p):
    """dE/dt = (F - F_r) xdot - d thetadot^2 [W]: the passivity identity behind (10)."""
    f_r = friction_force(xdot, p[P_FR0], p[P_KR], p[P_EPS])
    return (force - f_r) * xdot - p[P_d] * thetadot * thetadot


def derivative(state, force, p) -> np.ndarray:
    """Time derivative of ``state`` (shape ``(4,)``) under ``force`` [N]: convenience for
    Python callers and tests; it calls :func:`accelerations`."""
    x, xd, th, thd = (float(v) for v in state)
    xdd, thdd = accelerations(x, xd, th, thd, float(force), p)
    return np.array([xd, xdd, thd, thdd])


#: RK4's stability interval on the negative real axis is h |lambda| <= 2.785 and on the
#: imaginary axis h |omega| <= 2 sqrt(2) = 2.83; the engine keeps h * rate <= this.
RK4_STABLE_RATE = 2.0
#: Largest number of RK4 steps per control period the engine takes on its own.
MAX_AUTO_SUBSTEPS = 1000


def stiffest_rate(p) -> float:
    """Largest rate [1/s] of the linearised plant that fixed-step RK4 must resolve.

    * the friction slope: d F_r / d xdot = f_r0 / eps at xdot = 0 (the tanh of (3) is
      steepest there) over the smallest effective mass M (the M + m sin^2 theta of (28)
      is never below M): ``lambda_f = f_r0 / (eps M)``, a real eigenvalue;
    * the swing: the linearised coupled pendulum of (27)-(28) oscillates at
      ``omega = sqrt(g (M + m) / (M l))``, an imaginary pair;
    * the pivot damping: ``d (M + m) / (M m l^2)``, real.

    The quadratic friction term adds ``2 |k_r| |xdot| / M``, negligible at the speeds of a
    crane (0.14 1/s at 1 m/s with the defaults) and not included.
    """
    M, m, l, g, d = p[P_M], p[P_m], p[P_l], p[P_g], p[P_d]
    lam_f = p[P_FR0] / (p[P_EPS] * M)
    omega = math.sqrt(g * (M + m) / (M * l))
    lam_d = d * (M + m) / (M * m * l * l)
    return max(lam_f, omega, lam_d)


def stable_substeps(p, T: float, substeps: int) -> int:
    """RK4 steps per control period ``T`` [s]: ``substeps``, or more when a step of
    ``T / substeps`` would leave RK4's stability region for the plant ``p`` (the engine
    never integrates outside it).  Raises InputError (one line) when more than
    :data:`MAX_AUTO_SUBSTEPS` would be needed."""
    rate = stiffest_rate(p)
    need = max(1, math.ceil(T * rate / RK4_STABLE_RATE - 1e-12))
    if need > MAX_AUTO_SUBSTEPS:
        from .errors import InputError

        raise InputError(
            f"friction.static / friction.smoothing = {p[P_FR0]:.4g} N / {p[P_EPS]:.4g} m/s "
            f"(stiffest plant rate {rate:.4g} 1/s): RK4 needs {need} substeps per "
            f"control_period {T:g} s to stay stable, allowed <= {MAX_AUTO_SUBSTEPS}; use a "
            "shorter control_period or a larger smoothing")
    return max(substeps, need)
