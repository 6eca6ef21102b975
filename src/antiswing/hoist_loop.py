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

With any drive, sensor or timing effect (of the trolley, ``[drive]``/``[sensors]``/
``[timing]``, or of the hoist, its encoder and drive keys) or the rail guard, the run is
:func:`run_hoist_digital`: the fixed-rope digital loop of
:func:`antiswing.loop.run_sampled` (the same kernels of :mod:`antiswing.digital` for the
sampling instants, the command queue, the drive and the sensors, and of
:mod:`antiswing.guard`), with the hoist's encoder (:func:`measure_rope`) and drive (the
same :func:`antiswing.digital.drive_step` on the hoist's digital array,
:func:`antiswing.hoist.pack_hoist_digital`) beside them.  Locked, it equals the fixed-rope
digital run bit for bit; with every effect neutral, the ideal hoisting run.
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from antiswing._jit import kernel, parallel_kernel
from antiswing.controllers.open_loop import open_loop_law
from antiswing.digital import (
    DG_DELAY,
    DG_ENC,
    DG_JITTER,
    DG_ON,
    DG_SENS_DELAY,
    DG_VEL_TAU,
    N_DIGITAL,
    N_DIGITAL_CHANNELS,
    N_SENSOR_WORK,
    command_time,
    drive_step,
    filtered_difference,
    measure,
    quantize,
    queue_next,
    queue_push,
    queue_release,
    sample_instant,
    segment_end,
)
from antiswing.dynamics import plant_constants, rk4_step_c
from antiswing.guard import (
    GP_ON,
    N_GUARD_WORK,
    guard_check_rope,
    guard_check_start,
    guard_check_swing,
    guard_check_truth,
    guard_filter,
)
from antiswing.hoist import (
    DGH_NOISE,
    H_LMAX,
    H_LMIN,
    H_LOCKED,
    brake_force_c,
    hoist_accelerations_c,
    hoist_constants,
    hoist_force_applied,
    hoist_response_c,
    hoist_rk4_from_c,
    hoist_rk4_step_c,
    hoist_tension_c,
)
from antiswing.metrics import M_ROPE, metrics_update
from antiswing.params import P_l
from antiswing.rng import normal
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
#: Columns the digital loop adds after :data:`antiswing.digital.DIGITAL_CHANNELS`: the hoist
#: encoder's reading and the hoist command (before the hoist drive's delay, lag and limit;
#: NaN with the hoist locked: the brake holds the rope).
HOIST_DIGITAL_CHANNELS = ("rope_length_measured", "hoist_command")
HOIST_DIGITAL_UNITS = ("m", "N")
N_HOIST_DIGITAL = N_DIGITAL_CHANNELS + 2
#: Hoist encoder work array: [started, previous reading [m], velocity estimate [m/s], -].
N_ROPE_WORK = 4

# --- the external mode's work array of run_hoist_digital (as antiswing.loop's EW_*) ---
HEW_PHASE = 0  # 0: not started; 1: waiting at a sampling instant; 2: finished
HEW_K = 1  # sampling index k of the instant waited at
HEW_T = 2  # integration time t [s] (the end time once finished)
HEW_J = 3  # substep-grid index j
HEW_ON_GRID = 4
HEW_S_K = 5  # the sampling instant s_k [s]
HEW_JIT = 6  # its jitter [s]
HEW_X = 7  # true state (x, xdot, theta, thetadot, l, ldot): 7..12
HEW_U = 13  # trolley command in effect [N]
HEW_F_DRIVE = 14  # trolley drive output [N]
HEW_U_L = 15  # hoist command in effect [N]
HEW_FL_DRIVE = 16  # hoist drive output [N]
HEW_FL_CMD = 17  # last hoist command [N] (NaN locked)
HEW_J_KICK = 18  # next disturbance
HEW_Q_HEAD = 19  # the trolley's command queue
HEW_Q_LEN = 20
HEW_QH_HEAD = 21  # the hoist's command queue
HEW_QH_LEN = 22
HEW_XM = 23  # the measurement (x, xdot, theta, thetadot): 23..26
HEW_XD_SEEN = 27  # true xdot when it was taken (the guard's check)
HEW_LM = 28  # the hoist encoder's reading l_m [m]
HEW_LDM = 29  # and its rate [m/s]
HEW_ROWS = 30
HEW_STATUS = 31
HEW_REASON = 32
HEW_HAVE_GRAD = 33  # the last tension check: have_grad, T_r, dT_r/dF, dT_r/dF_l, F, F_l
HEW_T_R = 34
HEW_G_F = 35
HEW_G_L = 36
HEW_F_PREV = 37
HEW_FL_PREV = 38
HEW_RESP = 39  # that check's response (hoist_response_c, 12 values): 39..50
N_HEW = 51  # then the arrays: q_t, q_f (n_q each), qh_t, qh_f (n_qh each), hist
# (4 n_h), the sensor, guard and rope work arrays


def hoist_external_work_size(T, dg, dgh):
    """Length of :func:`run_hoist_digital`'s external-mode work array for control period
    ``T``, the trolley's ``dg`` and the hoist's ``dgh``."""
    n_q = int(dg[DG_DELAY] / T) + 3
    n_qh = int(dgh[DG_DELAY] / T) + 3
    n_h = int(dg[DG_SENS_DELAY]) + 1
    return N_HEW + 2 * n_q + 2 * n_qh + 4 * n_h + N_SENSOR_WORK + N_GUARD_WORK + N_ROPE_WORK

# --- the law's kernels: this block is replaced in each generated copy ---
# LAW-BINDING-BEGIN
LAW = LAW_TELEMETRY = LAW_CERTIFICATE = LAW_MONITOR = None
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
def tension_now(have_grad, t_r, g_f, g_l, f_prev, fl_prev, x, xd, th, thd, l, ld, F, f_l, c):
    """The tension (H7) [N] at the current state under new inputs ``F``, ``f_l``: from the
    last check's value and slopes when ``have_grad`` (T_r is affine in the inputs at a given
    state: no second evaluation), else evaluated."""
    if have_grad:
        return t_r + g_f * (F - f_prev) + g_l * (f_l - fl_prev)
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
def run_hoist_digital(p, ph, hc, hp, cp, z, s0, T, substeps, n_periods, stop, max_swing,
                      kick_period, kick_rate, dg, dgh, rng, gp, record, t_out, s_out, f_out,
                      h_out, tel_out, dig_out, acc, rope_slot, ew=None):
    """The digital loop of the hoisting crane for one run of this module's law.

    The loop of :func:`antiswing.loop.run_sampled` (its ``ew=None`` path) with the
    hoisting plant: the same kernels, in the same order, for the sampling instants and
    their jitter (:func:`antiswing.digital.sample_instant`), the sensors
    (:func:`antiswing.digital.measure`), the guard, the command queue with its delay
    (:func:`~antiswing.digital.command_time`, ``queue_*``), the integration segments
    (:func:`~antiswing.digital.segment_end`) and the drive
    (:func:`~antiswing.digital.drive_step`, at every integration node).  Beside them, at
    each sampling instant: the hoist encoder (:func:`measure_rope`; its reading is what a
    law with a ``rope_slot`` reads and what the hoist position loop uses) and the hoist
    command (:func:`hoist_command` at the reading), queued with the hoist drive's delay
    and passed at every node through the hoist drive (``drive_step`` on ``dgh``: its lag,
    slew rate and force limit).  Until its first command takes effect the hoist drive
    holds the nominal load (``-m_nom g``, within its limit).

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
    dg : float64[N_DIGITAL]
        The trolley's drive, sensors and timing (:func:`antiswing.digital.pack_digital`).
    dgh : float64[N_DIGITAL]
        The hoist drive and encoder (:func:`antiswing.hoist.pack_hoist_digital`).
    rng : uint64[4] or None
        The run's PRNG state (advanced in place).  ``None`` declares the ideal loop (every
        effect off, ``dg[DG_ON] == 0``, no delays): numba prunes every ``rng is not None``
        branch at compile time, so the sensors, the encoder, both drives' dynamics and the
        jitter are neither compiled nor run, and the hoist drive applies its command
        within its force limit (:func:`antiswing.hoist.hoist_force_applied`).  This is
        the one sampled loop of the hoisting crane: ideal runs take it too, as the fixed
        rope's ideal runs take :func:`antiswing.loop.run_sampled`.
    gp : float64[N_GUARD] or None
        The rail guard (None: none; numba prunes its branches at compile time).
    record : bool
        Write one row per sampling instant: ``t_out``, ``s_out`` (x, xdot, theta,
        thetadot), ``f_out`` (the trolley force the drive applies over the instant's first
        segment), ``h_out`` (:data:`HOIST_CHANNELS`: l, ldot, the hoist force applied over
        that segment, and the tension (H7) at the row's state under those inputs),
        ``tel_out`` (the law's telemetry, at the packed ``p``; None: none) and ``dig_out``.
    dig_out : float64[rows, N_HOIST_DIGITAL]
        :data:`antiswing.digital.DIGITAL_CHANNELS` then :data:`HOIST_DIGITAL_CHANNELS`.
    acc : float64[N_METRICS]
        Metric accumulator, fed at every integration node with the trolley force.
    rope_slot : int
        Where the law reads the measured rope length in ``cp`` (its
        ``measured_rope_slot``; -1: it does not): written before every call of the law, so
        ``cp`` must be the run's own copy.
    ew : float64[hoist_external_work_size(T, dg, dgh)], optional
        The external mode (a Python controller, :func:`antiswing.hoist_run.simulate_hoist`),
        as :func:`antiswing.loop.run_sampled`'s: at each sampling instant, right after the
        trolley's sensors and the hoist encoder have been read, the loop saves its whole
        state in ``ew`` (slots ``HEW_*``, then its queues and work arrays) and returns;
        ``ew[HEW_XM:HEW_XM + 4]`` is the measurement and ``ew[HEW_LM]`` the encoder's
        reading.  The next call resumes from exactly there, with this module's law (the
        external law returns ``cp[0]``, the command the caller wrote) as the instant's
        command.  ``ew`` starts zeroed (``HEW_PHASE`` 0); ``HEW_PHASE`` is 1 at each stop
        and 2 once the run has ended.  ``ew=None`` (the default) is the normal run: numba
        prunes every ``ew is not None`` branch at compile time.

    Returns
    -------
    status, reason, rows : int

    Notes
    -----
    After every RK4 step the run checks, in this order: the fixed plant's stop test
    (:func:`antiswing.status.stop_reason`), the rope length range and the taut rope
    (tension (H7) > 0 at the new state under the held inputs): :func:`rope_checks`; the
    first that fails ends the run as ``diverged`` with its reason, and the state where it
    failed is the last row.  The taut rope is
    checked again at every segment start whose inputs differ from the last step's
    (:func:`tension_now`): a slack rope there ends the run at that instant (its row is
    the last).  Locked, the plant steps are the fixed plant's at the locked length and
    nothing of the hoist acts on the trolley: the run equals
    :func:`antiswing.loop.run_sampled`'s bit for bit.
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
    digital = dg[DG_ON] != 0.0
    jitter = dg[DG_JITTER]
    immediate = dg[DG_DELAY] == 0.0 and jitter == 0.0
    immediate_h = dgh[DG_DELAY] == 0.0 and jitter == 0.0
    n_q = int(dg[DG_DELAY] / T) + 3
    n_qh = int(dgh[DG_DELAY] / T) + 3
    n_h = int(dg[DG_SENS_DELAY]) + 1
    if ew is not None:  # external mode: the loop's arrays live in ew between calls
        o = N_HEW
        q_t = ew[o:o + n_q]
        q_f = ew[o + n_q:o + 2 * n_q]
        o += 2 * n_q
        qh_t = ew[o:o + n_qh]
        qh_f = ew[o + n_qh:o + 2 * n_qh]
        o += 2 * n_qh
        hist = ew[o:o + 4 * n_h].reshape((n_h, 4))
        o += 4 * n_h
        sw = ew[o:o + N_SENSOR_WORK]
        o += N_SENSOR_WORK
        gw = ew[o:o + N_GUARD_WORK]
        o += N_GUARD_WORK
        hw = ew[o:o + N_ROPE_WORK]
    else:
        q_t = np.empty(n_q)
        q_f = np.empty(n_q)
        qh_t = np.empty(n_qh)
        qh_f = np.empty(n_qh)
        hist = np.zeros((n_h, 4))
        sw = np.zeros(N_SENSOR_WORK)
        gw = np.zeros(N_GUARD_WORK)
        hw = np.zeros(N_ROPE_WORK)
    scratch = np.zeros(1)
    q_head = 0
    q_len = 0
    qh_head = 0
    qh_len = 0
    u = 0.0  # trolley command in effect (nothing issued yet: zero)
    f_drive = 0.0  # trolley drive output
    u_l = hoist_force_applied(-hc[HC_WEIGHT], ph)  # hoist command in effect: holding
    fl_drive = u_l  # hoist drive output
    fl_cmd = np.nan if locked else u_l  # (the brake holds a locked rope: no command)
    f_app = 0.0
    fl_app = u_l
    have_grad = False
    t_r = g_f = g_l = f_prev = fl_prev = 0.0
    resp = _NO_RESPONSE  # the last taut-rope check's accelerations and slopes
    done = False
    t = 0.0
    # external mode, resuming at a sampling instant: the stored state (these stay at
    # their defaults, and `resume` False, in a normal run)
    k0 = 0
    resume = False
    r_s_k = r_jit = r_t = 0.0
    r_j = 0
    r_on_grid = True
    r_xm = r_xdm = r_thm = r_thdm = r_xd_seen = r_lm = r_ldm = 0.0
    if ew is not None:
        if ew[HEW_PHASE] == 2.0:  # finished: nothing left to run
            return int(ew[HEW_STATUS]), int(ew[HEW_REASON]), int(ew[HEW_ROWS])
        if ew[HEW_PHASE] == 1.0:
            resume = True
            k0 = int(ew[HEW_K])
            r_t = ew[HEW_T]
            r_j = int(ew[HEW_J])
            r_on_grid = ew[HEW_ON_GRID] != 0.0
            r_s_k = ew[HEW_S_K]
            r_jit = ew[HEW_JIT]
            x = ew[HEW_X]
            xd = ew[HEW_X + 1]
            th = ew[HEW_X + 2]
            thd = ew[HEW_X + 3]
            l = ew[HEW_X + 4]
            ld = ew[HEW_X + 5]
            u = ew[HEW_U]
            f_drive = ew[HEW_F_DRIVE]
            u_l = ew[HEW_U_L]
            fl_drive = ew[HEW_FL_DRIVE]
            fl_cmd = ew[HEW_FL_CMD]
            j_kick = int(ew[HEW_J_KICK])
            q_head = int(ew[HEW_Q_HEAD])
            q_len = int(ew[HEW_Q_LEN])
            qh_head = int(ew[HEW_QH_HEAD])
            qh_len = int(ew[HEW_QH_LEN])
            r_xm = ew[HEW_XM]
            r_xdm = ew[HEW_XM + 1]
            r_thm = ew[HEW_XM + 2]
            r_thdm = ew[HEW_XM + 3]
            r_xd_seen = ew[HEW_XD_SEEN]
            r_lm = ew[HEW_LM]
            r_ldm = ew[HEW_LDM]
            rows = int(ew[HEW_ROWS])
            have_grad = ew[HEW_HAVE_GRAD] != 0.0
            t_r = ew[HEW_T_R]
            g_f = ew[HEW_G_F]
            g_l = ew[HEW_G_L]
            f_prev = ew[HEW_F_PREV]
            fl_prev = ew[HEW_FL_PREV]
            o = HEW_RESP
            resp = (ew[o], ew[o + 1], ew[o + 2], ew[o + 3], ew[o + 4], ew[o + 5], ew[o + 6],
                    ew[o + 7], ew[o + 8], ew[o + 9], ew[o + 10], ew[o + 11])
    if gp is not None:
        if gp[GP_ON] != 0.0 and not resume:
            guard_check_start(x, gp, acc)
            guard_check_swing(th, thd, gp, acc)
    for k in range(k0, n_periods + 1):
        t0 = k * T
        last = k == n_periods
        t_end = (k + 1) * T
        if resume:  # this period's start (kicks, jitter draw) happened before the stop
            s_k = r_s_k
            jit = r_jit
            t = r_t
            j = r_j
            on_grid = r_on_grid
        else:
            while j_kick < n_kicks and kick_period[j_kick] <= k:
                thd += kick_rate[j_kick]
                j_kick += 1
                have_grad = False  # the state moved since the last tension check
            s_k = t0
            jit = 0.0
            if rng is not None:  # (compile-time branch: see the docstring)
                s_k, jit = sample_instant(t0, jitter, last, rng)
            t = t0
            j = 0
            on_grid = True
        sampled = False
        row_pending = False
        while True:
            if not sampled and s_k <= t:
                if resume:
                    xm, xdm, thm, thdm, xd_seen = r_xm, r_xdm, r_thm, r_thdm, r_xd_seen
                    lm, ldm = r_lm, r_ldm
                    resume = False
                else:
                    xm, xdm, thm, thdm, xd_seen = x, xd, th, thd, xd
                    lm, ldm = l, ld
                    if rng is not None:
                        if digital:
                            xm, xdm, thm, thdm, xd_seen = measure(x, xd, th, thd, T, dg,
                                                                  rng, hist, sw)
                        lm, ldm = measure_rope(l, ld, T, dg, dgh, rng, hw)
                    if ew is not None:  # external mode: stop here for the command
                        ew[HEW_PHASE] = 1.0
                        ew[HEW_K] = k
                        ew[HEW_T] = t
                        ew[HEW_J] = j
                        ew[HEW_ON_GRID] = 1.0 if on_grid else 0.0
                        ew[HEW_S_K] = s_k
                        ew[HEW_JIT] = jit
                        ew[HEW_X] = x
                        ew[HEW_X + 1] = xd
                        ew[HEW_X + 2] = th
                        ew[HEW_X + 3] = thd
                        ew[HEW_X + 4] = l
                        ew[HEW_X + 5] = ld
                        ew[HEW_U] = u
                        ew[HEW_F_DRIVE] = f_drive
                        ew[HEW_U_L] = u_l
                        ew[HEW_FL_DRIVE] = fl_drive
                        ew[HEW_FL_CMD] = fl_cmd
                        ew[HEW_J_KICK] = j_kick
                        ew[HEW_Q_HEAD] = q_head
                        ew[HEW_Q_LEN] = q_len
                        ew[HEW_QH_HEAD] = qh_head
                        ew[HEW_QH_LEN] = qh_len
                        ew[HEW_XM] = xm
                        ew[HEW_XM + 1] = xdm
                        ew[HEW_XM + 2] = thm
                        ew[HEW_XM + 3] = thdm
                        ew[HEW_XD_SEEN] = xd_seen
                        ew[HEW_LM] = lm
                        ew[HEW_LDM] = ldm
                        ew[HEW_ROWS] = rows
                        ew[HEW_STATUS] = status
                        ew[HEW_REASON] = reason
                        ew[HEW_HAVE_GRAD] = 1.0 if have_grad else 0.0
                        ew[HEW_T_R] = t_r
                        ew[HEW_G_F] = g_f
                        ew[HEW_G_L] = g_l
                        ew[HEW_F_PREV] = f_prev
                        ew[HEW_FL_PREV] = fl_prev
                        for i in range(12):
                            ew[HEW_RESP + i] = resp[i]
                        return status, reason, rows
                if rope_slot >= 0:
                    cp[rope_slot] = lm  # the hoist encoder's reading, for the law
                F_cmd = LAW(s_k, xm, xdm, thm, thdm, cp, z, zdot)
                if not math.isfinite(F_cmd):
                    status = STATUS_DIVERGED
                    reason = REASON_NONFINITE_FORCE
                    done = True
                    break
                acc[M_ROPE] = l  # the monitor's load uses the rope's current length
                LAW_MONITOR(s_k, x, xd, th, thd, xm, xdm, thm, thdm, cp, acc)
                F_ctrl = F_cmd
                if gp is not None:
                    if gp[GP_ON] != 0.0:
                        guard_check_truth(x, xd, th, thd, xd_seen, xdm, gp, acc)
                        F_cmd = guard_filter(F_cmd, s_k, xm, xdm, thm, gp, gw, acc)
                if immediate:
                    u = F_cmd
                else:
                    q_head, q_len = queue_push(q_t, q_f, q_head, q_len,
                                               command_time(k, T, jit, dg), F_cmd)
                if not locked:
                    # the demand; the hoist drive (drive_step on dgh) limits it
                    fl_cmd = hoist_demand(s_k, lm, ldm, hc, hp, ph, scratch)
                    if immediate_h:
                        u_l = fl_cmd
                    else:
                        qh_head, qh_len = queue_push(qh_t, qh_f, qh_head, qh_len,
                                                     command_time(k, T, jit, dgh), fl_cmd)
                if record:
                    t_out[k] = s_k
                    s_out[k, 0] = x
                    s_out[k, 1] = xd
                    s_out[k, 2] = th
                    s_out[k, 3] = thd
                    h_out[k, 0] = l
                    h_out[k, 1] = ld
                    if tel_out is not None:
                        LAW_TELEMETRY(s_k, x, xd, th, thd, cp, z, p, tel_out[k])
                    dig_out[k, 0] = F_ctrl
                    dig_out[k, 1] = xm
                    dig_out[k, 2] = xdm
                    dig_out[k, 3] = thm
                    dig_out[k, 4] = thdm
                    dig_out[k, 5] = F_cmd
                    dig_out[k, N_DIGITAL_CHANNELS] = lm
                    dig_out[k, N_DIGITAL_CHANNELS + 1] = fl_cmd
                    row_pending = True
                rows = k + 1
                if not last:
                    for i in range(nz):
                        z[i] += T * zdot[i]
                sampled = True
            u, q_head, q_len = queue_release(q_t, q_f, q_head, q_len, t, u)
            u_l, qh_head, qh_len = queue_release(qh_t, qh_f, qh_head, qh_len, t, u_l)
            dt = 0.0
            t_next = t
            next_on_grid = True
            if not last:
                if t >= t_end:
                    break
                # the end of this segment: next grid point, or an earlier event of either
                # drive's queue
                t_next, next_on_grid, dt = segment_end(
                    t, t0, t_end, j, substeps, h, on_grid, np.inf if sampled else s_k,
                    min(queue_next(q_t, q_head, q_len), queue_next(qh_t, qh_head, qh_len)))
            f_app = u
            if rng is not None:
                if digital:
                    f_app = drive_step(f_drive, u, dt, dg)
            slack = False
            if locked:
                fl_app = brake_force_c(x, xd, th, thd, l, f_app, c)
            elif rng is not None:
                fl_app = drive_step(fl_drive, u_l, dt, dgh)
            else:  # the ideal hoist drive: the command within the force limit
                fl_app = hoist_force_applied(u_l, ph)
                if not have_grad or f_app != f_prev or fl_app != fl_prev:
                    # new inputs change the tension at once: check it before integrating
                    slack = not tension_now(have_grad, t_r, g_f, g_l, f_prev, fl_prev, x, xd,
                                            th, thd, l, ld, f_app, fl_app, c) > 0.0
                    if gp is not None:
                        if gp[GP_ON] != 0.0:  # the rope's acceleration under them
                            guard_check_rope(l, hoist_accelerations_c(
                                x, xd, th, thd, l, ld, f_app, fl_app, c)[2], gp, acc)
            acc[M_ROPE] = l  # the payload metrics use the rope's current length
            metrics_update(acc, t, x, xd, th, f_app)
            if row_pending:
                f_out[k] = f_app
                h_out[k, 2] = fl_app
                h_out[k, 3] = hoist_tension_c(x, xd, th, thd, l, ld, f_app, fl_app, c)
            elif slack and record and k + 1 <= n_periods:
                # a slack rope between two samples: the instant where it failed is the last row
                _hoist_stop_row(k + 1, t, x, xd, th, thd, l, ld, f_app, fl_app, c, cp, z, p,
                                t_out, s_out, f_out, h_out, tel_out, dig_out)
                rows = k + 2
            if slack:
                status = STATUS_DIVERGED
                reason = REASON_SLACK_ROPE
                done = True
                break
            if last:
                break
            row_pending = False
            if not locked:
                fl_drive = fl_app
            f_drive = f_app
            if locked:
                x, xd, th, thd = rk4_step_c(x, xd, th, thd, f_app, pc, dt)
            elif have_grad:
                # the first stage from the last taut-rope check at this very state: its
                # accelerations, moved by the slopes to this segment's inputs (affine)
                a1, b1, e1 = first_stage(resp, f_app - f_prev, fl_app - fl_prev)
                x, xd, th, thd, l, ld = hoist_rk4_from_c(x, xd, th, thd, l, ld, f_app, fl_app,
                                                          c, dt, a1, b1, e1)
            else:
                x, xd, th, thd, l, ld = hoist_rk4_step_c(x, xd, th, thd, l, ld, f_app, fl_app,
                                                          c, dt)
            if gp is not None:
                if gp[GP_ON] != 0.0:
                    guard_check_swing(th, thd, gp, acc)
                    if not locked:
                        guard_check_rope(l, hoist_accelerations_c(
                            x, xd, th, thd, l, ld, f_app, fl_app, c)[2], gp, acc)
            t = t_next
            if next_on_grid:
                j += 1
            on_grid = next_on_grid
            reason = stop_reason(x, xd, th, thd, stop, max_swing)
            if reason == REASON_NONE and not locked:
                # (when a check fails the run ends here: the slopes are not used again)
                reason, resp = rope_checks(x, xd, th, thd, l, ld, f_app, fl_app, c, lmin,
                                           lmax)
                t_r = resp[3]
                g_f = resp[4]
                g_l = resp[5]
                have_grad = True
                f_prev = f_app
                fl_prev = fl_app
            if reason != REASON_NONE:
                status = STATUS_DIVERGED
                done = True
                if reason != REASON_NONFINITE_STATE:
                    # the last state is finite: it belongs to the record and the metrics
                    acc[M_ROPE] = l
                    metrics_update(acc, t, x, xd, th, f_app)
                    if record and k + 1 <= n_periods:
                        _hoist_stop_row(k + 1, t, x, xd, th, thd, l, ld, f_app, fl_app, c, cp,
                                        z, p, t_out, s_out, f_out, h_out, tel_out, dig_out)
                        rows = k + 2
                break
        if done or last:
            break
    if ew is not None:
        ew[HEW_PHASE] = 2.0
        ew[HEW_T] = t
        ew[HEW_X] = x
        ew[HEW_X + 1] = xd
        ew[HEW_X + 2] = th
        ew[HEW_X + 3] = thd
        ew[HEW_X + 4] = l
        ew[HEW_X + 5] = ld
        ew[HEW_ROWS] = rows
        ew[HEW_STATUS] = status
        ew[HEW_REASON] = reason
    return status, reason, rows


@kernel
def _hoist_stop_row(r, t, x, xd, th, thd, l, ld, F, f_l, c, cp, z, p, t_out, s_out, f_out,
                    h_out, tel_out, dig_out):
    """Write the row ``r`` of a run that stopped at ``t`` between two samples (the digital
    channels NaN: nothing was sampled there)."""
    t_out[r] = t
    s_out[r, 0] = x
    s_out[r, 1] = xd
    s_out[r, 2] = th
    s_out[r, 3] = thd
    f_out[r] = F
    h_out[r, 0] = l
    h_out[r, 1] = ld
    h_out[r, 2] = f_l
    h_out[r, 3] = hoist_tension_c(x, xd, th, thd, l, ld, F, f_l, c)
    if tel_out is not None:
        LAW_TELEMETRY(t, x, xd, th, thd, cp, z, p, tel_out[r])
    for i in range(dig_out.shape[1]):
        dig_out[r, i] = np.nan


@parallel_kernel
def run_hoist_batch(P, PH, HC, HP, CP, Z, S0, T, SUBSTEPS, n_periods, stop, max_swing,
                    KICK_PERIOD, KICK_RATE, ACC, rope_slot, STATUS):
    """Many ideal runs of the hoisting crane (metrics only), in parallel over samples.

    Row i of every array is run i, exactly the arguments :func:`run_hoist_digital` takes
    for a single ideal run (``rng=None``, ``gp=None``); ``SUBSTEPS[i]`` its RK4 steps per
    period (raised per plant to resolve the hoist's stiffest rate).  Each run is the
    single-run kernel, so a row equals that run alone bit for bit.  ``CP`` and ``Z`` rows
    are each run's own copies (a law's rope slot is written into them).  ``STATUS[i]`` =
    (status, reason, rows).  The digital runs have their own batch kernel
    (:func:`run_hoist_batch_digital`): an ideal campaign compiles none of the effects'
    kernels.
    """
    n = P.shape[0]
    dummy_t = np.zeros(1)
    dummy_s = np.zeros((1, 4))
    dummy_h = np.zeros((1, 4))
    dummy_d = np.zeros((1, N_HOIST_DIGITAL))
    neutral = np.zeros(N_DIGITAL)  # no effect, no delay (the ideal loop reads no more)
    for i in prange(n):
        st, rs, rows = run_hoist_digital(
            P[i], PH[i], HC[i], HP[i], CP[i], Z[i], S0[i], T, SUBSTEPS[i], n_periods,
            stop[i], max_swing, KICK_PERIOD[i], KICK_RATE[i], neutral, neutral, None, None,
            False, dummy_t, dummy_s, dummy_t, dummy_h, None, dummy_d, ACC[i], rope_slot)
        STATUS[i, 0] = st
        STATUS[i, 1] = rs
        STATUS[i, 2] = rows


@parallel_kernel
def run_hoist_batch_digital(P, PH, HC, HP, CP, Z, S0, T, SUBSTEPS, n_periods, stop,
                            max_swing, KICK_PERIOD, KICK_RATE, DG, DGH, RNG, GP, ACC,
                            rope_slot, STATUS):
    """Many runs of the hoisting crane's digital loop (:func:`run_hoist_digital`), as
    :func:`run_hoist_batch`; ``GP`` the rows of the packed rail guard, or None (no guard:
    numba compiles the guarded and the unguarded batch separately, each when first
    used)."""
    n = P.shape[0]
    dummy_t = np.zeros(1)
    dummy_s = np.zeros((1, 4))
    dummy_h = np.zeros((1, 4))
    dummy_d = np.zeros((1, N_HOIST_DIGITAL))
    for i in prange(n):
        if GP is not None:
            st, rs, rows = run_hoist_digital(
                P[i], PH[i], HC[i], HP[i], CP[i], Z[i], S0[i], T, SUBSTEPS[i], n_periods,
                stop[i], max_swing, KICK_PERIOD[i], KICK_RATE[i], DG[i], DGH[i], RNG[i],
                GP[i], False, dummy_t, dummy_s, dummy_t, dummy_h, None, dummy_d, ACC[i],
                rope_slot)
        else:
            st, rs, rows = run_hoist_digital(
                P[i], PH[i], HC[i], HP[i], CP[i], Z[i], S0[i], T, SUBSTEPS[i], n_periods,
                stop[i], max_swing, KICK_PERIOD[i], KICK_RATE[i], DG[i], DGH[i], RNG[i], None,
                False, dummy_t, dummy_s, dummy_t, dummy_h, None, dummy_d, ACC[i], rope_slot)
        STATUS[i, 0] = st
        STATUS[i, 1] = rs
        STATUS[i, 2] = rows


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
    hoist_plant_rhs(t, y, F, ph, hc, c, out)
    return F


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
def hoist_closed_loop_rows(ts, Y, p, ph, hc, c, cp, nz, F, H, tel, rope_slot):
    """At each row of ``Y`` (the continuous state): the force into ``F``, the hoist
    channels (:data:`HOIST_CHANNELS` at the row's l, ldot, hoist force and tension) into
    ``H`` and the law's telemetry into ``tel`` (``tel.shape[1] == 0``: none)."""
    out = np.empty(Y.shape[1])
    scratch = np.zeros(1)
    for i in range(Y.shape[0]):
        y = Y[i]
        F[i] = hoist_closed_loop_rhs(ts[i], y, p, ph, hc, c, cp, nz, out, rope_slot)
        hoist_row_channels(ts[i], y, F[i], ph, hc, c, H[i])
        if tel.shape[1] > 0:
            z = y[6:6 + nz] if nz > 0 else scratch
            LAW_TELEMETRY(ts[i], y[0], y[1], y[2], y[3], cp, z, p, tel[i])
