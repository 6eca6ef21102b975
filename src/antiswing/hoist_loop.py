"""The sampled loop of the hoisting crane, generic over one trolley control law.

Like :mod:`antiswing.loop`, this file is a template: :func:`antiswing.laws.loops_for` with
``source="hoist_loop.py"`` writes a copy of it whose ``LAW``/``LAW_TELEMETRY``/
``LAW_CERTIFICATE`` are one law's kernels (the same binding block and the same law
convention as :mod:`antiswing.loop`), and numba compiles and caches that copy.

What it runs (the first hoisting path; see ``docs`` of :mod:`antiswing.hoist_run`): an
ideal digital loop (no drive, sensor or timing effects, no guard), the law once per control
period at the true state with the force held (ZOH), a hoist position loop in the same
period (trapezoidal reference, PD with gravity and acceleration feed-forward,
:func:`hoist_command`), and the
plant of :mod:`antiswing.hoist` by ``substeps`` RK4 steps.  With ``ph[H_LOCKED]`` set the
rope is held by the brake and the plant steps are :func:`antiswing.dynamics.rk4_step_c`'s
at the locked length, in exactly the order of :func:`antiswing.loop.run_sampled`'s ideal
path, so such a run equals the fixed-rope run bit for bit.
"""

from __future__ import annotations

import math

import numpy as np

from antiswing._jit import kernel
from antiswing.controllers.open_loop import open_loop_law
from antiswing.dynamics import plant_constants, rk4_step_c
from antiswing.hoist import (
    H_LMAX,
    H_LMIN,
    H_LOCKED,
    brake_force_c,
    hoist_accelerations_c,
    hoist_constants,
    hoist_force_applied,
    hoist_rk4_step_c,
    hoist_tension_c,
    hoist_tension_grad_c,
)
from antiswing.metrics import M_ROPE, metrics_update
from antiswing.params import P_l
from antiswing.status import (
    REASON_NONE,
    REASON_NONFINITE_FORCE,
    REASON_NONFINITE_STATE,
    REASON_ROPE_RANGE,
    REASON_SLACK_ROPE,
    STATUS_DIVERGED,
    STATUS_OK,
    stop_reason,
)

# Slots of the hoist position loop's packed array ``hc``.
HC_L0 = 0  # reference start l(0) [m]
HC_LF = 1  # reference end (target_length) [m]
HC_SPEED = 2  # reference speed [m/s], > 0
HC_KP = 3  # position gain [N/m]
HC_KD = 4  # velocity gain [N s/m]
HC_WEIGHT = 5  # gravity feed-forward m_nom g [N]
HC_OPEN = 6  # 1.0: the hoist force is the open-loop profile ``hp`` instead of the loop;
# 2.0: the loop follows the operator's hoist velocity demand ``hp`` (``[n, t.., v..]``,
# linear between breakpoints) instead of the trapezoid
HC_ACCEL = 7  # reference acceleration [m/s^2], > 0
HC_INERTIA = 8  # acceleration feed-forward m_nom + m_h [kg]
N_HC = 9

#: Columns of the hoist record ``h_out``: l, ldot, applied hoist force, rope tension.
HOIST_CHANNELS = ("rope_length", "rope_rate", "hoist_force", "rope_tension")
HOIST_UNITS = ("m", "m/s", "N", "N")

# --- the law's kernels: this block is replaced in each generated copy ---
# LAW-BINDING-BEGIN
LAW = LAW_TELEMETRY = LAW_CERTIFICATE = None
# LAW-BINDING-END


@kernel
def hoist_reference(t, hc):
    """Reference ``(l_ref [m], ldot_ref [m/s], lddot_ref [m/s^2])`` at ``t`` [s]: from
    ``hc[HC_L0]`` to ``hc[HC_LF]`` by a trapezoidal speed profile (acceleration
    ``hc[HC_ACCEL]`` up to the speed ``hc[HC_SPEED]``, cruise, the same deceleration; a
    triangle when the distance is too short to reach the speed), then held."""
    l0 = hc[HC_L0]
    D = abs(hc[HC_LF] - l0)
    if D == 0.0:
        return l0, 0.0, 0.0
    sgn = 1.0 if hc[HC_LF] > l0 else -1.0
    v = hc[HC_SPEED]
    a = hc[HC_ACCEL]
    t_a = v / a
    if a * t_a * t_a >= D:  # a triangle: the speed is never reached
        t_a = math.sqrt(D / a)
        v = a * t_a
        t_c = 0.0
    else:
        t_c = (D - a * t_a * t_a) / v
    t_total = 2.0 * t_a + t_c
    if t <= 0.0:
        return l0, 0.0, sgn * a
    if t < t_a:
        return l0 + sgn * 0.5 * a * t * t, sgn * a * t, sgn * a
    if t < t_a + t_c:
        return l0 + sgn * (0.5 * a * t_a * t_a + v * (t - t_a)), sgn * v, 0.0
    if t < t_total:
        tau = t_total - t
        return l0 + sgn * (D - 0.5 * a * tau * tau), sgn * a * tau, -sgn * a
    return hc[HC_LF], 0.0, 0.0


@kernel
def operator_hoist_reference(t, hc, hp, ph):
    """Reference ``(l_ref, ldot_ref, lddot_ref)`` from the operator's hoist velocity demand
    ``hp = [n, t_0..t_{n-1}, v_0..v_{n-1}]`` (linear between breakpoints, 0 before the
    first, held after the last): ``l_ref = l(0) + int_0^t v``, exact for the linear
    pieces, kept within ``[hoist.min_length, hoist.max_length]`` (at a limit the demand
    stops there: the hoist's end-of-travel)."""
    n = int(hp[0])
    l_ref = hc[HC_L0]
    v = 0.0
    a = 0.0
    if n > 0 and t > hp[1]:
        for i in range(n):
            t0 = hp[1 + i]
            if t0 >= t:
                break
            v0 = hp[1 + n + i]
            if i + 1 < n:
                t1 = hp[2 + i]
                slope = (hp[2 + n + i] - v0) / (t1 - t0)
            else:
                t1 = math.inf
                slope = 0.0
            te = t if t < t1 else t1
            d = te - t0
            l_ref += v0 * d + 0.5 * slope * d * d
            if t < t1:
                v = v0 + slope * d
                a = slope
    if l_ref <= ph[H_LMIN] or l_ref >= ph[H_LMAX]:
        l_ref = min(max(l_ref, ph[H_LMIN]), ph[H_LMAX])
        v = 0.0
        a = 0.0
    return l_ref, v, a


@kernel
def hoist_command(t, l, ldot, hc, hp, ph, scratch):
    """Hoist force [N] the drive applies at ``t``: with ``hc[HC_OPEN]`` the open-loop
    profile ``hp`` (``[n, t_0..t_{n-1}, F_0..F_{n-1}]``, held from each breakpoint, 0
    before the first: :func:`antiswing.controllers.open_loop.open_loop_law`), else the
    position loop ``F_l = -m_nom g + (m_nom + m_h) lddot_ref + k_pl (l_ref - l)
    + k_dl (ldot_ref - ldot)`` (gravity and acceleration feed-forward, PD); then
    clipped to the force limit (:func:`antiswing.hoist.hoist_force_applied`).
    ``scratch`` is a length-1 work array (the profile kernel's unused internal state)."""
    if hc[HC_OPEN] == 1.0:
        f = open_loop_law(t, 0.0, 0.0, 0.0, 0.0, hp, scratch, scratch)
    else:
        if hc[HC_OPEN] == 2.0:
            l_ref, v_ref, a_ref = operator_hoist_reference(t, hc, hp, ph)
        else:
            l_ref, v_ref, a_ref = hoist_reference(t, hc)
        f = (-hc[HC_WEIGHT] + hc[HC_INERTIA] * a_ref + hc[HC_KP] * (l_ref - l)
             + hc[HC_KD] * (v_ref - ldot))
    return hoist_force_applied(f, ph)


@kernel
def run_hoist_sampled(p, ph, hc, hp, cp, z, s0, T, substeps, n_periods, stop, max_swing,
                      kick_period, kick_rate, record, t_out, s_out, f_out, h_out, tel_out,
                      acc, rope_slot):
    """The compiled sampled loop of the hoisting crane for one run of this module's law.

    Parameters
    ----------
    p : float64[8]
        Packed plant (:func:`antiswing.params.pack_plant`; ``p[P_l]`` is l(0)).
    ph : float64[N_HOIST]
        Packed hoist (:func:`antiswing.hoist.pack_hoist`); ``hc`` the position loop
        (slots ``HC_*``); ``hp`` the open-loop hoist force profile (used when
        ``hc[HC_OPEN]`` is set; see :func:`hoist_command`).
    cp, z : float64[:]
        The law's packed parameters and internal state (updated in place).
    s0 : float64[6]
        ``(x, xdot, theta, thetadot, l, ldot)`` at t = 0.
    T, substeps, n_periods, stop, max_swing, kick_period, kick_rate
        As in :func:`antiswing.loop.run_sampled`.
    record : bool
        Write one row per sampling instant: ``t_out``, ``s_out`` (x, xdot, theta,
        thetadot), ``f_out`` (trolley force), ``h_out`` (:data:`HOIST_CHANNELS`: the
        hoist force applied over the period, and the tension (H7) at the row's state under
        the period's inputs) and ``tel_out`` (the law's telemetry, at the packed ``p``).
    acc : float64[N_METRICS]
        Metric accumulator, fed at every integration node with the trolley force.
    rope_slot : int
        Where the law reads the measured rope length in ``cp`` (its
        ``measured_rope_slot``; -1: it does not): written before every call of the law, so
        ``cp`` must be the run's own copy.

    Returns
    -------
    status, reason, rows : int

    Notes
    -----
    After every RK4 step the run checks, in this order: the fixed plant's stop test
    (:func:`antiswing.status.stop_reason`), the rope length range and the taut rope
    (tension (H7) > 0 at the new state under the held inputs); the first that fails ends
    the run as ``diverged`` with its reason, and the state where it failed is the last row.
    The taut rope is checked again at each sampling instant under the new inputs (a new
    hoist force changes the tension at once); a slack rope there ends the run at that
    instant, whose row is the last.
    """
    x = s0[0]
    xd = s0[1]
    th = s0[2]
    thd = s0[3]
    l = s0[4]
    ld = s0[5]
    locked = ph[H_LOCKED] != 0.0
    if locked:
        ld = 0.0
    nz = z.shape[0]
    zdot = np.zeros(nz)
    h = T / substeps
    n_kicks = kick_period.shape[0]
    j_kick = 0
    status = STATUS_OK
    reason = REASON_NONE
    rows = 0
    c = hoist_constants(p, ph)
    pl = p.copy()
    pl[P_l] = l
    pc = plant_constants(pl)  # the locked rope's fixed plant
    lmin = ph[H_LMIN]
    lmax = ph[H_LMAX]
    slack = False
    scratch = np.zeros(1)
    # the tension (H7) at the current state under the inputs of the last step, and its
    # slopes in F and F_l (valid while have_grad)
    have_grad = False
    t_r = g_f = g_l = f_prev = fl_prev = 0.0
    for k in range(n_periods + 1):
        t0 = k * T
        last = k == n_periods
        t_end = (k + 1) * T
        while j_kick < n_kicks and kick_period[j_kick] <= k:
            thd += kick_rate[j_kick]
            j_kick += 1
            have_grad = False  # the state moved since the last tension check
        t = t0
        if rope_slot >= 0:
            cp[rope_slot] = l  # the hoist's measurement of the rope, for the law
        F = LAW(t, x, xd, th, thd, cp, z, zdot)
        if not math.isfinite(F):
            status = STATUS_DIVERGED
            reason = REASON_NONFINITE_FORCE
            break
        if locked:
            f_l = brake_force_c(x, xd, th, thd, l, F, c)
        else:
            f_l = hoist_command(t, l, ld, hc, hp, ph, scratch)
            # the new inputs change the tension at once: check it before integrating.  T_r
            # is affine in the inputs at this state, and the last step's check left its
            # value and slopes here (hoist_tension_grad_c): no second evaluation
            if have_grad:
                t_r = t_r + g_f * (F - f_prev) + g_l * (f_l - fl_prev)
            else:
                t_r = hoist_tension_c(x, xd, th, thd, l, ld, F, f_l, c)
            slack = not t_r > 0.0
        if record:
            t_out[k] = t
            s_out[k, 0] = x
            s_out[k, 1] = xd
            s_out[k, 2] = th
            s_out[k, 3] = thd
            f_out[k] = F
            h_out[k, 0] = l
            h_out[k, 1] = ld
            h_out[k, 2] = f_l
            h_out[k, 3] = hoist_tension_c(x, xd, th, thd, l, ld, F, f_l, c)
            if tel_out is not None:
                LAW_TELEMETRY(t, x, xd, th, thd, cp, z, p, tel_out[k])
        rows = k + 1
        if last or slack:
            acc[M_ROPE] = l  # the payload metrics use the rope's current length
            metrics_update(acc, t, x, xd, th, F)
            if slack:
                status = STATUS_DIVERGED
                reason = REASON_SLACK_ROPE
            break
        for i in range(nz):
            z[i] += T * zdot[i]
        done = False
        for j in range(substeps):
            t_next = t_end if j + 1 >= substeps else t0 + (j + 1) * h
            acc[M_ROPE] = l  # the payload metrics use the rope's current length
            metrics_update(acc, t, x, xd, th, F)
            if locked:
                x, xd, th, thd = rk4_step_c(x, xd, th, thd, F, pc, h)
            else:
                x, xd, th, thd, l, ld = hoist_rk4_step_c(x, xd, th, thd, l, ld, F, f_l, c, h)
            t = t_next
            reason = stop_reason(x, xd, th, thd, stop, max_swing)
            if reason == REASON_NONE and not locked:
                if not (math.isfinite(l) and math.isfinite(ld)):
                    reason = REASON_NONFINITE_STATE
                elif l < lmin or l > lmax:
                    reason = REASON_ROPE_RANGE
                else:
                    t_r, g_f, g_l = hoist_tension_grad_c(x, xd, th, thd, l, ld, F, f_l, c)
                    have_grad = True
                    f_prev = F
                    fl_prev = f_l
                    if not t_r > 0.0:
                        reason = REASON_SLACK_ROPE
            if reason != REASON_NONE:
                status = STATUS_DIVERGED
                done = True
                if reason != REASON_NONFINITE_STATE:
                    acc[M_ROPE] = l  # the payload metrics use the rope's current length
                    metrics_update(acc, t, x, xd, th, F)
                    if record and k + 1 <= n_periods:
                        t_out[k + 1] = t
                        s_out[k + 1, 0] = x
                        s_out[k + 1, 1] = xd
                        s_out[k + 1, 2] = th
                        s_out[k + 1, 3] = thd
                        f_out[k + 1] = F
                        h_out[k + 1, 0] = l
                        h_out[k + 1, 1] = ld
                        h_out[k + 1, 2] = f_l
                        h_out[k + 1, 3] = hoist_tension_c(x, xd, th, thd, l, ld, F, f_l, c)
                        if tel_out is not None:
                            LAW_TELEMETRY(t, x, xd, th, thd, cp, z, p, tel_out[k + 1])
                        rows = k + 2
                break
        if done:
            break
    return status, reason, rows


@kernel
def hoist_closed_loop_rhs(t, y, p, ph, hc, c, cp, nz, out, rope_slot):
    """Right side of the continuous closed loop of the hoisting crane,
    ``y = [x, xdot, theta, thetadot, l, ldot, z(nz)]``: the law and the hoist position
    loop inside the ODE (no hold).  Writes dy/dt into ``out`` and returns the force."""
    z = y[6:6 + nz]
    zdot = out[6:6 + nz]
    if rope_slot >= 0:
        cp[rope_slot] = y[4]  # the measured rope length, for a law that reads it
    F = LAW(t, y[0], y[1], y[2], y[3], cp, z, zdot)
    if ph[H_LOCKED] != 0.0:
        f_l = 0.0
    else:
        scratch = np.zeros(1)
        f_l = hoist_command(t, y[4], y[5], hc, scratch, ph, scratch)
    xdd, thdd, ldd = hoist_accelerations_c(y[0], y[1], y[2], y[3], y[4], y[5], F, f_l, c)
    out[0] = y[1]
    out[1] = xdd
    out[2] = y[3]
    out[3] = thdd
    out[4] = y[5]
    out[5] = ldd
    return F


@kernel
def hoist_closed_loop_rows(ts, Y, p, ph, hc, c, cp, nz, F, H, tel, rope_slot):
    """At each row of ``Y`` (the continuous state): the force into ``F``, the hoist
    channels (:data:`HOIST_CHANNELS` at the row's l, ldot, hoist force and tension) into
    ``H`` and the law's telemetry into ``tel`` (``tel.shape[1] == 0``: none)."""
    out = np.empty(Y.shape[1])
    scratch = np.zeros(1)
    for i in range(Y.shape[0]):
        y = Y[i]
        F[i] = hoist_closed_loop_rhs(ts[i], y, p, ph, hc, c, cp, nz, out, rope_slot)
        if ph[H_LOCKED] != 0.0:
            f_l = brake_force_c(y[0], y[1], y[2], y[3], y[4], F[i], c)
        else:
            f_l = hoist_command(ts[i], y[4], y[5], hc, scratch, ph, scratch)
        H[i, 0] = y[4]
        H[i, 1] = y[5]
        H[i, 2] = f_l
        H[i, 3] = hoist_tension_c(y[0], y[1], y[2], y[3], y[4], y[5], F[i], f_l, c)
        if tel.shape[1] > 0:
            z = y[6:6 + nz] if nz > 0 else scratch
            LAW_TELEMETRY(ts[i], y[0], y[1], y[2], y[3], cp, z, p, tel[i])
