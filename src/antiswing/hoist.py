r"""The planar crane with a hoist: trolley position x, rope length l, swing theta.

The fixed-rope crane of :mod:`antiswing.dynamics` (paper eqs. (1)-(3)) with the rope length
as a third generalized coordinate, driven by a hoist.  This module is the only place the
hoisting physics lives; the fixed-rope plant stays exactly as it is (a scenario without a
``[hoist]`` table, or with ``present = false``, never reaches this module).

Model
-----
Coordinates ``q = (x, l, theta)``; the payload (a point mass m) hangs at
``(x + l sin theta, -l cos theta)`` (y up), theta > 0 towards +x as in
:mod:`antiswing.state`.  The hoist drum's rotational inertia, reflected to the rope, is an
equivalent mass ``m_h`` moving with ``ldot``; the rope is massless, inextensible and taut.

Inputs:

* ``F`` [N]: the trolley drive force, along +x (as in the fixed plant);
* ``F_l`` [N]: the hoist force, the generalized force on ``l``: **positive pays rope out
  (lengthens), negative hauls in (lifts)**.  Holding the payload still, hanging, needs
  ``F_l = -m g`` (the drive carries the weight).  The drive saturates at
  ``|F_l| <= F_lmax`` (:func:`hoist_force_applied`).

Lagrangian ``L = T - V`` with

.. math::

    T &= \tfrac12 (M + m)\dot x^2 + \tfrac12 (m + m_h)\dot l^2 + \tfrac12 m l^2\dot\theta^2
         + m \dot x \dot l \sin\theta + m \dot x l \dot\theta \cos\theta, \\
    V &= -m g l \cos\theta .

Generalized non-conservative forces: ``F - F_r`` on x (rail friction (3),
``F_r = f_r0 tanh(xdot/eps) - k_r |xdot| xdot``), ``F_l - F_h`` on l (hoist friction
``F_h = f_h0 tanh(ldot/eps_h) + b_h ldot``: smoothed Coulomb plus viscous, opposing
``ldot`` for ``f_h0, b_h >= 0``) and ``-d thetadot`` on theta (pivot damping).  Lagrange's
equations give (s = sin theta, c = cos theta)::

    (H1)  (M + m) xddot + m s lddot + m l c thetaddot
              = F - F_r - 2 m c ldot thetadot + m l s thetadot^2
    (H2)  m s xddot + (m + m_h) lddot
              = F_l - F_h + m l thetadot^2 + m g c
    (H3)  m l c xddot + m l^2 thetaddot
              = -d thetadot - 2 m l ldot thetadot - m g l s

With ``ldot = lddot = 0``, (H1) and (H3) are the paper's (1) and (2).  Eliminating lddot
with (H2) and thetaddot with (H3) (``mu = m m_h / (m + m_h)``; r1, r2, r3 the right sides)::

    (H4)  xddot = (r1 - m s r2 / (m + m_h) - c r3 / l) / (M + mu s^2)
    (H5)  lddot = (r2 - m s xddot) / (m + m_h)
    (H6)  thetaddot = (r3 - m l c xddot) / (m l^2)

The denominator ``M + mu s^2 >= M > 0``: the system is never singular.  For ``m_h -> inf``
(a hoist that cannot move) mu -> m and (H4) is the paper's (28).

Rope tension (the payload's balance along the rope, from the pivot to the payload)::

    (H7)  T_r = m (g c + l thetadot^2 - s xddot - lddot)   [N]

and, by (H2), ``T_r = m_h lddot - (F_l - F_h)``: the drum is accelerated by the tension
and the hoist force.  **The taut-rope check:** the model holds while ``T_r > 0``; a run
checks (H7) at every integration node (after every RK4 step, at the held inputs) and ends
as ``diverged`` with the reason ``slack rope`` (:data:`REASON_SLACK_ROPE`) at the first
node where ``T_r <= 0``.  A rope goes slack when the hoist pays out faster than the
payload can follow (by (H2) and (H7), ``m_h lddot = T_r + F_l - F_h``: a light drum pushed
out with ``F_l - F_h`` above ``m_h`` times the payload's own downward acceleration), or when
the trolley throws the payload upwards.  Hauling in only raises the tension.  The rope
length must also stay in ``[min_length, max_length]`` (reason :data:`REASON_ROPE_RANGE`).

Locked hoist (the brake on): ``ldot = lddot = 0`` and the hoist force is the brake's
reaction ``F_l = -T_r + F_h(0)`` (from (H2) with ``lddot = 0``; F_h(0) = 0); x and theta
then follow (H1), (H3) with ``ldot = lddot = 0``::

    (H8)  xddot = (r1 - c r3 / l) / (M + m s^2),   thetaddot by (H6)

which is the paper's (27)-(28) written from (H1), (H3): the tests compare it with
:func:`antiswing.dynamics.rk4_step_c` (agreement to rounding, not bit for bit: the
arithmetic is ordered differently).

Energy (with ``V`` as above: zero potential at the pivot's height)::

    (H9)  E_h = T - m g l c ;  with ldot = 0:  E_h = E(8) - m g l
    (H10) dE_h/dt = (F - F_r) xdot + (F_l - F_h) ldot - d thetadot^2

State layout of the kernels: ``(x, xdot, theta, thetadot, l, ldot)``: the first four are
the fixed plant's (:mod:`antiswing.state`), so recordings extend by two columns.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field, model_validator

from ._jit import kernel
from ._math import tanh
from .dynamics import friction_force_c
from .params import P_EPS, P_FR0, P_KR, P_M, Frozen, P_d, P_g, P_m

# Slots of the packed hoist array ``ph`` (with the fixed plant's ``p``: masses, gravity,
# pivot damping and rail friction come from there; ``p[P_l]`` is not used by this module).
H_MH = 0  # hoist equivalent mass m_h [kg], >= 0
H_FMAX = 1  # hoist force limit F_lmax [N], > 0
H_BH = 2  # hoist viscous friction b_h [N s/m], >= 0
H_FH0 = 3  # hoist Coulomb friction amplitude f_h0 [N], >= 0
H_EPSH = 4  # hoist friction smoothing eps_h [m/s], > 0
H_LMIN = 5  # shortest rope allowed [m]
H_LMAX = 6  # longest rope allowed [m]
H_LOCKED = 7  # 1.0: the brake holds the rope (eq. H8); 0.0: the hoist is free (H4)-(H6)
N_HOIST = 8

class HoistParams(Frozen):
    """``[hoist]``: the hoist drive and the rope length (SI units).

    A scenario without this table has today's fixed rope; ``present = false`` is the same.

    Parameters
    ----------
    present : bool
        Whether the crane has a hoist (default false: the fixed rope of the paper).
    initial_length : float or None
        l(0) [m], > 0, within [min_length, max_length]; default ``plant.rope_length``.
    target_length : float or None
        The rope length the hoist position loop drives to [m]; default ``initial_length``.
    equivalent_mass : float
        m_h [kg], >= 0: the drum's (and motor's) inertia reflected to the rope,
        ``J / r^2``.
    force_limit : float
        F_lmax [N], > 0: the drive's force limit, ``|F_l| <= F_lmax``.
    viscous : float
        b_h [N s/m], >= 0.
    static : float
        f_h0 [N], >= 0: amplitude of the smoothed Coulomb friction of the hoist.
    smoothing : float
        eps_h [m/s], > 0: velocity scale of its tanh.
    min_length, max_length : float
        [m]: a run ends as ``diverged`` when l leaves [min_length, max_length].
    locked : bool
        The brake holds the rope at ``initial_length`` for the whole run (default false):
        the run is then the fixed-rope plant's, bit for bit, with the brake's reaction and
        the rope tension recorded.
    speed, acceleration : float
        [m/s] and [m/s^2], > 0: the hoist position loop's reference moves from
        ``initial_length`` to ``target_length`` from t = 0 by a trapezoidal speed profile
        with this top speed and this acceleration (and deceleration).
    position_gain, velocity_gain : float
        k_pl [N/m] > 0 and k_dl [N s/m] >= 0 of the hoist position loop
        ``F_l = -m_nom g + (m_nom + m_h) lddot_ref + k_pl (l_ref - l)
        + k_dl (ldot_ref - ldot)`` (m_nom the ``[model]`` payload mass), then clipped to
        ``|F_l| <= force_limit``.
    encoder_resolution : float
        [m per count], 0-0.1 (default 0: exact): the hoist encoder.  The rope length the
        hoist loop and a law that reads the rope (``measured_rope_slot``) get is rounded to
        the nearest count (|error| <= resolution/2), after ``encoder_noise``.
    encoder_noise : float
        [m], 0-0.1: Gaussian sigma added to the rope length reading (the run's seed).
    drive_lag, drive_slew_rate, drive_delay : float
        The hoist drive's dynamics, as ``[drive]``'s for the trolley and by the same
        kernels (:func:`antiswing.digital.drive_step`): first-order lag [s] (0-10),
        |dF_l/dt| limit [N/s] (> 0; unset: none), command delay [s] (0-1).  The drive
        saturates at ``force_limit`` in every case.

    Any of the last five switches the hoisting crane's digital loop on
    (:func:`antiswing.loop.run_crane` with its effects' kernels), as do ``[drive]``, ``[sensors]``,
    ``[timing]`` and ``[guard]``.  With ``[sensors] velocity_filter`` set, the hoist loop's
    ldot is the same filtered backward difference of the rope reading (else the true ldot).

    Notes
    -----
    The defaults are a laboratory hoist of the paper's testbed size (M = 7 kg, m = 1 kg),
    not measured values: a drum of 2 kg equivalent mass, a 30 N drive (three times the
    payload's weight), 2 N s/m viscous and 0.5 N Coulomb friction.  The position loop's
    defaults (400 N/m, 80 N s/m) put the rope axis (mass m + m_h = 3 kg) at 11.5 rad/s with
    damping ratio 1.15; the reference's 1 m/s^2 stays well below g, so lowering never asks
    the payload to fall faster than it can (a rope that would be paid out faster goes
    slack: see the module's taut-rope check).
    """

    present: bool = False
    initial_length: float | None = Field(None, gt=0, description="l(0) [m]")
    target_length: float | None = Field(None, gt=0, description="[m]")
    equivalent_mass: float = Field(2.0, ge=0, description="m_h [kg]")
    force_limit: float = Field(30.0, gt=0, description="F_lmax [N]")
    viscous: float = Field(2.0, ge=0, description="b_h [N s/m]")
    static: float = Field(0.5, ge=0, description="f_h0 [N]")
    smoothing: float = Field(0.01, gt=0, description="eps_h [m/s]")
    min_length: float = Field(0.1, gt=0, description="[m]")
    max_length: float = Field(3.0, gt=0, description="[m]")
    locked: bool = False
    speed: float = Field(0.25, gt=0, description="[m/s]")
    acceleration: float = Field(1.0, gt=0, description="[m/s^2]")
    position_gain: float = Field(400.0, gt=0, description="k_pl [N/m]")
    velocity_gain: float = Field(80.0, ge=0, description="k_dl [N s/m]")
    encoder_resolution: float = Field(0.0, ge=0, le=0.1, description="l [m per count]")
    encoder_noise: float = Field(0.0, ge=0, le=0.1, description="Gaussian sigma [m]")
    drive_lag: float = Field(0.0, ge=0, le=10, description="first-order time constant [s]")
    drive_slew_rate: float | None = Field(None, gt=0, description="|dF_l/dt| limit [N/s]")
    drive_delay: float = Field(0.0, ge=0, le=1, description="command delay [s]")

    @model_validator(mode="after")
    def _lengths(self) -> HoistParams:
        if not self.min_length < self.max_length:
            raise ValueError(f"hoist.min_length = {self.min_length:g} must be < "
                             f"hoist.max_length = {self.max_length:g}")
        for name in ("initial_length", "target_length"):
            v = getattr(self, name)
            if v is not None and not self.min_length <= v <= self.max_length:
                raise ValueError(f"hoist.{name} = {v:g}: must be within [hoist.min_length, "
                                 f"hoist.max_length] = [{self.min_length:g}, "
                                 f"{self.max_length:g}]")
        return self

    @property
    def digital(self) -> bool:
        """Whether the hoist encoder or the hoist drive has an effect on."""
        return (self.encoder_resolution > 0 or self.encoder_noise > 0 or self.drive_lag > 0
                or self.drive_slew_rate is not None or self.drive_delay > 0)

    def lengths(self, rope_length: float) -> tuple[float, float]:
        """``(l(0), target)`` [m] with the defaults filled in from ``plant.rope_length``."""
        l0 = rope_length if self.initial_length is None else self.initial_length
        lf = l0 if self.target_length is None else self.target_length
        return float(l0), float(lf)


#: The rope encoder's noise sigma [m] in the hoist's digital array (:func:`pack_hoist_digital`).
DGH_NOISE = 13


def pack_hoist_digital(hoist: HoistParams, control_period: float) -> np.ndarray:
    """The hoist drive and the rope encoder as a digital array of
    :func:`antiswing.digital.pack_digital`'s layout, so that the same kernels run them:
    ``DG_FMAX`` the hoist force limit, ``DG_SLEW``, ``DG_LAG``, ``DG_DELAY*`` the hoist
    drive's, ``DG_ENC`` the rope encoder's resolution [m/count], and slot
    :data:`DGH_NOISE` its noise sigma [m]."""
    from .digital import DriveParams, SensorParams, TimingParams, pack_digital

    dgh = pack_digital(
        DriveParams(force_limit=hoist.force_limit, slew_rate=hoist.drive_slew_rate,
                    lag=hoist.drive_lag, delay=hoist.drive_delay),
        SensorParams(encoder_resolution=hoist.encoder_resolution), TimingParams(),
        control_period)
    dgh[DGH_NOISE] = hoist.encoder_noise
    return dgh


def pack_hoist(hoist: HoistParams, locked: bool = False) -> np.ndarray:
    """Flat float64 array of the hoist for the kernels (slots ``H_*``)."""
    ph = np.empty(N_HOIST)
    ph[H_MH] = hoist.equivalent_mass
    ph[H_FMAX] = hoist.force_limit
    ph[H_BH] = hoist.viscous
    ph[H_FH0] = hoist.static
    ph[H_EPSH] = hoist.smoothing
    ph[H_LMIN] = hoist.min_length
    ph[H_LMAX] = hoist.max_length
    ph[H_LOCKED] = 1.0 if locked else 0.0
    return ph


# ----------------------------------------------------------------------------- kernels

@kernel
def hoist_constants(p, ph):
    """Per-run constants of (H1)-(H8) from the packed plant ``p`` and hoist ``ph``:
    ``(M, m, m_h, g, d, f_r0, k_r, 1/eps, f_h0, b_h, 1/eps_h, mu, 1/(m + m_h), locked,
    1/m)`` with ``mu = m m_h / (m + m_h)``."""
    m = p[P_m]
    m_h = ph[H_MH]
    return (p[P_M], m, m_h, p[P_g], p[P_d], p[P_FR0], p[P_KR], 1.0 / p[P_EPS], ph[H_FH0],
            ph[H_BH], 1.0 / ph[H_EPSH], m * m_h / (m + m_h), 1.0 / (m + m_h), ph[H_LOCKED],
            1.0 / m)


@kernel
def hoist_friction_c(ldot, f_h0, b_h, inv_eps_h):
    """Hoist friction F_h = f_h0 tanh(ldot/eps_h) + b_h ldot [N] (opposes ldot)."""
    return f_h0 * tanh(ldot * inv_eps_h) + b_h * ldot


@kernel
def hoist_force_applied(f_l, ph):
    """The hoist force the drive delivers for the command ``f_l`` [N]: clipped to
    ``|F_l| <= F_lmax`` (a NaN command stays NaN so the caller can stop the run)."""
    lim = ph[H_FMAX]
    if f_l > lim:
        return lim
    if f_l < -lim:
        return -lim
    return f_l


@kernel
def _right_sides(xdot, theta, thetadot, l, ldot, force, f_l, c):
    """``(s, cos, r1, r2, r3)`` of (H1)-(H3)."""
    M, m, m_h, g, d, f_r0, k_r, inv_eps, f_h0, b_h, inv_eps_h, mu, inv_mmh, locked, inv_m = c
    s = math.sin(theta)
    co = math.cos(theta)
    f_r = friction_force_c(xdot, f_r0, k_r, inv_eps)  # (3)
    f_h = hoist_friction_c(ldot, f_h0, b_h, inv_eps_h)
    mthd = m * thetadot
    r1 = force - f_r - 2.0 * co * ldot * mthd + l * s * mthd * thetadot
    r2 = f_l - f_h + l * mthd * thetadot + m * g * co
    r3 = -d * thetadot - 2.0 * l * ldot * mthd - m * g * l * s
    return s, co, r1, r2, r3


@kernel
def hoist_accelerations_c(x, xdot, theta, thetadot, l, ldot, force, f_l, c):
    """``(xddot, thetaddot, lddot)`` [m/s^2, rad/s^2, m/s^2] of the hoisting crane.

    Free hoist (``c`` not locked): (H4)-(H6) under the trolley force ``force`` and the
    applied hoist force ``f_l`` [N].  Locked: (H8) with ``ldot`` taken as 0 and
    ``lddot = 0``; ``f_l`` is then ignored (the brake's reaction is
    :func:`hoist_tension_c`'s negative).  ``x`` does not enter (the rail is flat).
    """
    M, m, m_h, g, d, f_r0, k_r, inv_eps, f_h0, b_h, inv_eps_h, mu, inv_mmh, locked, inv_m = c
    inv_l = 1.0 / l  # one division for both uses of 1/l (the stage's critical path)
    if locked != 0.0:
        s, co, r1, r2, r3 = _right_sides(xdot, theta, thetadot, l, 0.0, force, 0.0, c)
        xdd = (r1 - co * r3 * inv_l) / (M + m * s * s)  # (H8)
        thdd = (r3 * inv_m - l * co * xdd) * inv_l * inv_l  # (H6)
        return xdd, thdd, 0.0
    s, co, r1, r2, r3 = _right_sides(xdot, theta, thetadot, l, ldot, force, f_l, c)
    xdd = (r1 - m * s * r2 * inv_mmh - co * r3 * inv_l) / (M + mu * s * s)  # (H4)
    ldd = (r2 - m * s * xdd) * inv_mmh  # (H5)
    thdd = (r3 * inv_m - l * co * xdd) * inv_l * inv_l  # (H6)
    return xdd, thdd, ldd


@kernel
def hoist_tension_c(x, xdot, theta, thetadot, l, ldot, force, f_l, c):
    """Rope tension T_r of (H7) [N] at this state and these inputs (> 0: taut)."""
    xdd, thdd, ldd = hoist_accelerations_c(x, xdot, theta, thetadot, l, ldot, force, f_l, c)
    m = c[1]
    g = c[3]
    return m * (g * math.cos(theta) + l * thetadot * thetadot - math.sin(theta) * xdd - ldd)


@kernel
def hoist_response_c(x, xdot, theta, thetadot, l, ldot, force, f_l, c):
    """(H4)-(H7) at this state and these inputs, with their slopes in the inputs.

    At a given state the accelerations (H4)-(H6), and so the tension (H7), are affine in
    the trolley force F and the hoist force F_l (the friction forces depend on the
    velocities only).  With ``D = M + mu s^2``, ``k = m s / (m + m_h)``::

        dxdd/dF = 1 / D                 dxdd/dF_l = -k / D
        dthdd/dF = -cos / (l D)         dthdd/dF_l = k cos / (l D)
        dldd/dF = -k / D                dldd/dF_l = (1 + m s k / D) / (m + m_h)
        dT_r/dF = -mu s / D             dT_r/dF_l = mu s k / D - m / (m + m_h)

    Returns ``(xdd, thdd, ldd, T_r, dT_r/dF, dT_r/dF_l, dxdd/dF, dxdd/dF_l, dthdd/dF,
    dthdd/dF_l, dldd/dF, dldd/dF_l)``.  The sampled loop uses them after its taut-rope
    check at a step's end: the next step's first RK4 stage, under that segment's inputs,
    is the check's accelerations plus the slopes times the change of the inputs (exact
    in real arithmetic: one evaluation of (H4)-(H6) per step fewer), and the taut rope is
    re-checked under new inputs the same way."""
    xdd, thdd, ldd = hoist_accelerations_c(x, xdot, theta, thetadot, l, ldot, force, f_l, c)
    M = c[0]
    m = c[1]
    mu = c[11]
    inv_mmh = c[12]
    s = math.sin(theta)
    co = math.cos(theta)
    T = m * (c[3] * co + l * thetadot * thetadot - s * xdd - ldd)  # (H7)
    D = M + mu * s * s
    k = m * s * inv_mmh
    inv_d = 1.0 / D
    c_ld = co / (l * D)
    return (xdd, thdd, ldd, T, -mu * s / D, mu * s * k / D - m * inv_mmh,
            inv_d, -k * inv_d, -c_ld, k * c_ld, -k * inv_d, (1.0 + m * s * k * inv_d) * inv_mmh)


@kernel
def hoist_tension_grad_c(x, xdot, theta, thetadot, l, ldot, force, f_l, c):
    """``(T_r, dT_r/dF, dT_r/dF_l)`` of (H7) for the free hoist [N, 1, 1]: the tension part
    of :func:`hoist_response_c` (the sampled loop re-checks the taut rope under a new
    period's inputs with these slopes, without evaluating (H4)-(H7) again)."""
    r = hoist_response_c(x, xdot, theta, thetadot, l, ldot, force, f_l, c)
    return r[3], r[4], r[5]


@kernel
def brake_force_c(x, xdot, theta, thetadot, l, force, c):
    """The hoist force [N] that holds the rope still (lddot = 0 with ldot = 0): the
    locked hoist's reaction, ``-T_r`` by (H2) and (H7) (F_h(0) = 0).  ``c`` may be free
    or locked: the brake's reaction is computed from (H8) either way."""
    cl = (c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8], c[9], c[10], c[11], c[12],
          1.0, c[14])
    return -hoist_tension_c(x, xdot, theta, thetadot, l, 0.0, force, 0.0, cl)


@kernel
def hoist_rk4_step_c(x, xdot, theta, thetadot, l, ldot, force, f_l, c, h):
    """One classical RK4 step of length ``h`` [s] of the hoisting crane, both inputs held
    (ZOH); returns the new ``(x, xdot, theta, thetadot, l, ldot)``.  ``f_l`` is the applied
    hoist force (:func:`hoist_force_applied`); locked, ``ldot`` stays 0 and ``l`` fixed."""
    a1, b1, e1 = hoist_accelerations_c(x, xdot, theta, thetadot, l, ldot, force, f_l, c)
    return hoist_rk4_from_c(x, xdot, theta, thetadot, l, ldot, force, f_l, c, h, a1, b1, e1)


@kernel
def hoist_rk4_from_c(x, xdot, theta, thetadot, l, ldot, force, f_l, c, h, a1, b1, e1):
    """:func:`hoist_rk4_step_c` given its first stage, the accelerations ``(a1, b1, e1)``
    at the step's start under its inputs (the loop has them from the previous step's
    taut-rope check: :func:`hoist_response_c`)."""
    hh = 0.5 * h
    x2 = x + hh * xdot
    v2 = xdot + hh * a1
    q2 = theta + hh * thetadot
    w2 = thetadot + hh * b1
    l2 = l + hh * ldot
    u2 = ldot + hh * e1
    a2, b2, e2 = hoist_accelerations_c(x2, v2, q2, w2, l2, u2, force, f_l, c)
    x3 = x + hh * v2
    v3 = xdot + hh * a2
    q3 = theta + hh * w2
    w3 = thetadot + hh * b2
    l3 = l + hh * u2
    u3 = ldot + hh * e2
    a3, b3, e3 = hoist_accelerations_c(x3, v3, q3, w3, l3, u3, force, f_l, c)
    x4 = x + h * v3
    v4 = xdot + h * a3
    q4 = theta + h * w3
    w4 = thetadot + h * b3
    l4 = l + h * u3
    u4 = ldot + h * e3
    a4, b4, e4 = hoist_accelerations_c(x4, v4, q4, w4, l4, u4, force, f_l, c)
    h6 = h / 6.0
    return (x + h6 * (xdot + 2.0 * v2 + 2.0 * v3 + v4),
            xdot + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4),
            theta + h6 * (thetadot + 2.0 * w2 + 2.0 * w3 + w4),
            thetadot + h6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4),
            l + h6 * (ldot + 2.0 * u2 + 2.0 * u3 + u4),
            ldot + h6 * (e1 + 2.0 * e2 + 2.0 * e3 + e4))


@kernel
def hoist_energy(x, xdot, theta, thetadot, l, ldot, p, ph):
    """Energy E_h of (H9) [J]: kinetic energy (with the drum's) minus ``m g l cos theta``."""
    M = p[P_M]
    m = p[P_m]
    m_h = ph[H_MH]
    s = math.sin(theta)
    co = math.cos(theta)
    return (0.5 * (M + m) * xdot * xdot + 0.5 * (m + m_h) * ldot * ldot
            + 0.5 * m * l * l * thetadot * thetadot + m * xdot * ldot * s
            + m * xdot * l * thetadot * co - m * p[P_g] * l * co)


@kernel
def hoist_power_balance(x, xdot, theta, thetadot, l, ldot, force, f_l, p, ph):
    """dE_h/dt of (H10) [W]: ``(F - F_r) xdot + (F_l - F_h) ldot - d thetadot^2``."""
    f_r = friction_force_c(xdot, p[P_FR0], p[P_KR], 1.0 / p[P_EPS])
    f_h = hoist_friction_c(ldot, ph[H_FH0], ph[H_BH], 1.0 / ph[H_EPSH])
    return (force - f_r) * xdot + (f_l - f_h) * ldot - p[P_d] * thetadot * thetadot


def hoist_derivative(state, force, f_l, p, ph) -> np.ndarray:
    """Time derivative of ``state = (x, xdot, theta, thetadot, l, ldot)`` (shape ``(6,)``)
    under the trolley force and the applied hoist force [N]: for Python callers and tests."""
    x, xd, th, thd, l, ld = (float(v) for v in state)
    c = hoist_constants(p, ph)
    xdd, thdd, ldd = hoist_accelerations_c(x, xd, th, thd, l, ld, float(force), float(f_l), c)
    return np.array([xd, xdd, thd, thdd, ld, ldd])
