"""The hoisting crane's pieces of the one sampled loop (:func:`antiswing.loop.run_crane`).

The loop itself is :mod:`antiswing.loop`'s, for both plants: this module holds what it
calls on the hoisting crane and nothing that depends on a control law, so it is an
ordinary compiled module (not a template).

- the hoist position loop: its packed slots ``HC_*``, the trapezoidal reference
  (:func:`hoist_reference`), the operator's hoist-velocity reference
  (:func:`operator_hoist_reference`) and the demand (:func:`hoist_demand`: PD with gravity
  and acceleration feed-forward, or an open-loop force profile);
- the rope's checks after every RK4 step (:func:`rope_checks`: non-finite, range, slack
  by (H7)) and the affine reuse of the last check's response (:func:`first_stage`,
  :func:`tension_now`);
- the hoist encoder (:func:`measure_rope`);
- the plant's part of the continuous right side (:func:`hoist_plant_rhs`) and the hoist
  channels of a recorded row (:func:`hoist_row_channels`, :func:`hoist_stop_row`).
"""

from __future__ import annotations

import math

import numpy as np

from antiswing._jit import kernel
from antiswing.controllers.open_loop import open_loop_law
from antiswing.digital import (
    DG_ENC,
    DG_VEL_TAU,
    N_DIGITAL_CHANNELS,
    filtered_difference,
    quantize,
)
from antiswing.hoist import (
    DGH_NOISE,
    H_LMAX,
    H_LMIN,
    H_LOCKED,
    brake_force_c,
    hoist_accelerations_c,
    hoist_force_applied,
    hoist_response_c,
    hoist_tension_c,
)
from antiswing.rng import normal
from antiswing.status import (
    REASON_NONE,
    REASON_NONFINITE_STATE,
    REASON_ROPE_RANGE,
    REASON_SLACK_ROPE,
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
#: Columns the digital loop adds after :data:`antiswing.digital.DIGITAL_CHANNELS`: the hoist
#: encoder's reading and the hoist command (before the hoist drive's delay, lag and limit;
#: NaN with the hoist locked: the brake holds the rope).
HOIST_DIGITAL_CHANNELS = ("rope_length_measured", "hoist_command")
HOIST_DIGITAL_UNITS = ("m", "N")
N_HOIST_DIGITAL = N_DIGITAL_CHANNELS + 2
#: Hoist encoder work array: [started, previous reading [m], velocity estimate [m/s], -].
N_ROPE_WORK = 4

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
    """Hoist force [N] the drive applies at ``t``: :func:`hoist_demand` clipped to the
    force limit (:func:`antiswing.hoist.hoist_force_applied`)."""
    return hoist_force_applied(hoist_demand(t, l, ldot, hc, hp, ph, scratch), ph)


@kernel
def hoist_demand(t, l, ldot, hc, hp, ph, scratch):
    """Hoist force [N] the hoist asks its drive for at ``t``, before the drive's limit: with
    ``hc[HC_OPEN]`` the open-loop profile ``hp`` (``[n, t_0..t_{n-1}, F_0..F_{n-1}]``, held
    from each breakpoint, 0 before the first:
    :func:`antiswing.controllers.open_loop.open_loop_law`), else the position loop
    ``F_l = -m_nom g + (m_nom + m_h) lddot_ref + k_pl (l_ref - l) + k_dl (ldot_ref - ldot)``
    (gravity and acceleration feed-forward, PD) at the rope ``l``, ``ldot`` it is given.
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
    return f


_NO_RESPONSE = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@kernel
def rope_checks(x, xd, th, thd, l, ld, F, f_l, c, lmin, lmax):
    """The free hoist's checks after an RK4 step (under the held inputs ``F``, ``f_l``):
    ``(reason, response)``: a non-finite l or ldot, the rope range, then the taut rope by
    (H7); ``response`` is :func:`antiswing.hoist.hoist_response_c` at the step's end (the
    accelerations, the tension and their slopes in the inputs; zeros when the tension was
    not reached)."""
    if not (math.isfinite(l) and math.isfinite(ld)):
        return REASON_NONFINITE_STATE, _NO_RESPONSE
    if l < lmin or l > lmax:
        return REASON_ROPE_RANGE, _NO_RESPONSE
    r = hoist_response_c(x, xd, th, thd, l, ld, F, f_l, c)
    if not r[3] > 0.0:
        return REASON_SLACK_ROPE, r
    return REASON_NONE, r


@kernel
def first_stage(r, dF, dFl):
    """The first RK4 stage ``(xdd, thdd, ldd)`` at the state where ``r``
    (:func:`antiswing.hoist.hoist_response_c`) was taken, under inputs changed by ``dF``,
    ``dFl`` [N] (affine: exact in real arithmetic; with no change, ``r``'s own values)."""
    return (r[0] + r[6] * dF + r[7] * dFl, r[1] + r[8] * dF + r[9] * dFl,
            r[2] + r[10] * dF + r[11] * dFl)


@kernel
def tension_now(have_grad, r, f_prev, fl_prev, x, xd, th, thd, l, ld, F, f_l, c):
    """The tension (H7) [N] at the current state under new inputs ``F``, ``f_l``: from the
    last check's response ``r`` (:func:`antiswing.hoist.hoist_response_c` at this state
    under ``f_prev``, ``fl_prev``: the tension ``r[3]`` and its slopes ``r[4]``, ``r[5]``)
    when ``have_grad`` (T_r is affine in the inputs at a given state: no second
    evaluation), else evaluated."""
    if have_grad:
        return r[3] + r[4] * (F - f_prev) + r[5] * (f_l - fl_prev)
    return hoist_tension_c(x, xd, th, thd, l, ld, F, f_l, c)


@kernel
def measure_rope(l, ldot, T, dg, dgh, rng, hw):
    """What the hoist encoder reports at a sampling instant: ``(l_m [m], ldot_m [m/s])``.

    ``l_m`` is l plus Gaussian noise of sigma ``dgh[DGH_NOISE]`` (from ``rng``, drawn only
    when it is > 0), rounded to the encoder's counts ``dgh[DG_ENC]``
    (:func:`antiswing.digital.quantize`).  ``ldot_m`` is the true ldot, or with the
    trolley's ``velocity_filter`` (``dg[DG_VEL_TAU] >= 0``) the same filtered backward
    difference of the readings (:func:`antiswing.digital.filtered_difference`; 0 at the
    first sample); ``hw`` (:data:`N_ROPE_WORK`) keeps it between samples.  The rope reading
    has no measurement delay (``[sensors] delay`` is the trolley's)."""
    lm = l
    if dgh[DGH_NOISE] > 0.0:
        lm += dgh[DGH_NOISE] * normal(rng)
    lm = quantize(lm, dgh[DG_ENC])
    ldm = ldot
    if dg[DG_VEL_TAU] >= 0.0:
        if hw[0] == 0.0:
            hw[0] = 1.0
            hw[2] = 0.0
        else:
            hw[2] = filtered_difference(hw[2], lm, hw[1], T / (dg[DG_VEL_TAU] + T), T)
        hw[1] = lm
        ldm = hw[2]
    return lm, ldm


@kernel
def hoist_plant_rhs(t, y, F, ph, hc, c, out):
    """The plant's part of the continuous right side: with the trolley force ``F`` [N]
    and the hoist's position loop inside the ODE, dy/dt of ``y[:6]`` into ``out[:6]``
    (the law's part, the internal rates, is the caller's: :func:`hoist_closed_loop_rhs`
    for a compiled law, :mod:`antiswing.hoist_run` for a Python one)."""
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


@kernel
def hoist_row_channels(t, y, F, ph, hc, c, h):
    """The hoist channels (:data:`HOIST_CHANNELS`: l, ldot, hoist force, tension) of a
    continuous row ``y`` with the trolley force ``F`` [N], into ``h``."""
    scratch = np.zeros(1)
    if ph[H_LOCKED] != 0.0:
        f_l = brake_force_c(y[0], y[1], y[2], y[3], y[4], F, c)
    else:
        f_l = hoist_command(t, y[4], y[5], hc, scratch, ph, scratch)
    h[0] = y[4]
    h[1] = y[5]
    h[2] = f_l
    h[3] = hoist_tension_c(y[0], y[1], y[2], y[3], y[4], y[5], F, f_l, c)


@kernel
def hoist_stop_row(r, x, xd, th, thd, l, ld, F, f_l, c, h_out):
    """The hoist channels of the row ``r`` of a run that stopped between two samples
    (:data:`HOIST_CHANNELS` at that state, under the inputs ``F``, ``f_l`` [N] of the
    step that ended there)."""
    h_out[r, 0] = l
    h_out[r, 1] = ld
    h_out[r, 2] = f_l
    h_out[r, 3] = hoist_tension_c(x, xd, th, thd, l, ld, F, f_l, c)
