"""The sampled loop and the continuous right-hand side, generic over one control law.

This file is the one source of the loops.  It is not run as it stands: for each control law
:mod:`antiswing.laws` writes a copy of it (into the numba cache folder) whose
``LAW``/``LAW_TELEMETRY``/``LAW_CERTIFICATE`` are that law's kernels, and imports the
copy.  Numba then compiles (and caches on disk, keyed on the copy's file) a loop
specialised to the law: the law is a direct call the compiler can inline, exactly as if it
had been written into the loop, and no central table lists the laws.  The built-in laws and
a user's :class:`antiswing.CompiledController` reach the loop in the same way.

The law convention (every kernel of a law module):

``LAW(t, x, xdot, theta, thetadot, cp, z, zdot) -> F``
    Force [N] at the measured state and the sampling instant ``t`` [s]; ``cp`` the law's
    packed parameters; writes dz/dt into ``zdot`` (``z`` has length >= 1 even when the law
    has no internal state).
``LAW_TELEMETRY(t, x, xdot, theta, thetadot, cp, z, p, out)``
    Telemetry row at the true state (``p`` the packed true plant).
``LAW_CERTIFICATE(x, xdot, theta, thetadot, cp, p) -> float``
    The rate its stability certificate must follow [W] (the right side of (17) for the
    adaptive law; 0 for laws without one).
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from antiswing._jit import kernel, parallel_kernel
from antiswing.digital import (
    DG_DELAY,
    DG_DELAY_FRAC,
    DG_DELAY_PERIODS,
    DG_JITTER,
    DG_ON,
    DG_SENS_DELAY,
    N_DIGITAL_CHANNELS,
    N_SENSOR_WORK,
    drive_step,
    measure,
)
from antiswing.dynamics import accelerations, plant_constants, rk4_step_c
from antiswing.guard import (
    GP_ON,
    N_GUARD_WORK,
    guard_check_start,
    guard_check_swing,
    guard_check_truth,
    guard_filter,
)
from antiswing.metrics import metrics_update
from antiswing.rng import uniform
from antiswing.status import (
    REASON_NONE,
    REASON_NONFINITE_FORCE,
    REASON_NONFINITE_STATE,
    STATUS_DIVERGED,
    STATUS_OK,
    stop_reason,
)

# --- the external mode's work array (see run_sampled and antiswing.stepping) ---
EW_PHASE = 0  # 0: not started; 1: waiting at a sampling instant; 2: finished
EW_K = 1  # sampling index k of the instant waited at
EW_T = 2  # integration time t [s] (the end time once finished)
EW_J = 3  # substep-grid index j
EW_ON_GRID = 4
EW_S_K = 5  # the sampling instant s_k [s]
EW_JIT = 6  # its jitter [s]
EW_X = 7  # true state (x, xdot, theta, thetadot): 7..10
EW_U = 11  # command in effect [N]
EW_F_DRIVE = 12  # drive output [N]
EW_J_KICK = 13  # next disturbance
EW_Q_HEAD = 14  # command queue
EW_Q_LEN = 15
EW_XM = 16  # the measurement (x, xdot, theta, thetadot): 16..19
EW_XD_SEEN = 20  # true xdot when it was taken (the guard's check)
EW_ROWS = 21
EW_STATUS = 22
EW_REASON = 23
N_EW = 24  # then the arrays: q_t, q_f (n_q each), hist (4 (n_h)), sw, gw


def external_work_size(T, dg):
    """Length of the external mode's work array for control period ``T`` and ``dg``."""
    n_q = int(dg[DG_DELAY] / T) + 3
    n_h = int(dg[DG_SENS_DELAY]) + 1
    return N_EW + 2 * n_q + 4 * n_h + N_SENSOR_WORK + N_GUARD_WORK


# --- the law's kernels: this block is replaced in each generated copy ---
# LAW-BINDING-BEGIN
LAW = LAW_TELEMETRY = LAW_CERTIFICATE = None
# LAW-BINDING-END


@kernel
def run_sampled(p, cp, z, s0, T, substeps, n_periods, stop, max_swing,
                kick_period, kick_rate, dg, rng, gp, record, t_out, s_out, f_out, tel_out,
                dig_out, acc, ew=None):
    """The compiled sampled loop for one run of this module's law.

    Parameters
    ----------
    p : float64[8]
        Packed true plant.
    cp : float64[:]
        The law's packed parameters; ``z`` its internal state (updated in place; length
        >= 1 even when the law has none).
    s0 : float64[4]
        Initial state.
    T : float
        Control period [s]; ``substeps`` RK4 steps of ``T/substeps`` per period.
    n_periods : int
        Number of periods; the run covers [0, n_periods T].
    stop, max_swing : float
        Hard stop on |x| [m] and swing limit on |theta| [rad].
    kick_period, kick_rate : int64[k], float64[k]
        Disturbances: at the start of period ``kick_period[j]`` thetadot += ``kick_rate[j]``.
    dg : float64[N_DIGITAL]
        Drive, sensor and timing effects (:mod:`antiswing.digital`); ``rng`` uint64[4] the
        run's PRNG state (advanced in place); ``gp`` the rail guard's parameters.
        ``rng=None`` declares an ideal loop (``dg[DG_ON] == 0``) and ``gp=None`` a loop
        without the guard: numba prunes the branches on ``is not None`` at compile time,
        so a plain run neither compiles nor loads the sensor, drive, jitter and guard
        kernels (most of a first run's compile time).  The numbers are the same as with
        the arrays, whose flags would switch those branches off at run time.
        ``tel_out=None`` (allowed with ``record=False``) likewise leaves the telemetry
        kernels out: a run that keeps only its metrics compiles and loads no telemetry.
    record : bool
        Write one row per sampling instant into ``t_out``, ``s_out`` (true state),
        ``f_out`` (applied force), ``tel_out`` (telemetry at the true state) and
        ``dig_out`` (command and what the controller saw).
    acc : float64[N_METRICS]
        Metric accumulator, initialised by the caller, fed at every integration node with
        the applied force.
    ew : float64[external_work_size(T, dg)], optional
        External mode (the stepping API, :mod:`antiswing.stepping`): the loop stops at
        every sampling instant right after the sensors have been read, stores its whole
        state in ``ew`` (slots ``EW_*``, then the command queue, the sensor history and
        the sensor and guard work arrays) and returns; ``ew[EW_XM:EW_XM + 4]`` is the
        measurement.  The next call (same arguments) resumes at exactly that point and
        calls the law, which in this mode is the external-command law returning ``cp[0]``:
        the caller writes the command there.  Then guard, drive queue and integration go
        on as in a normal run up to the next sampling instant.  ``ew`` starts zeroed
        (``EW_PHASE`` 0: start the run); ``EW_PHASE`` becomes 1 at each stop and 2 when the
        run has ended.  ``ew=None`` (the default) is the normal run: numba prunes every
        ``ew is not None`` branch at compile time, so it compiles none of this.

    Returns
    -------
    status, reason, rows : int
        Status code, stop reason and number of rows written (or samples taken).

    Notes
    -----
    Each period [kT, (k+1)T) is integrated by RK4 over segments that end at the substep
    grid, at the sampling instant s_k = kT + jitter_k and at the instants when a delayed
    command takes effect; with every effect off, that is exactly ``substeps`` RK4 steps of
    length T/substeps with the force F_k held, F_k computed from the state at kT.
    """
    x = s0[0]
    xd = s0[1]
    th = s0[2]
    thd = s0[3]
    nz = z.shape[0]
    zdot = np.zeros(nz)
    h = T / substeps
    n_kicks = kick_period.shape[0]
    j_kick = 0
    status = STATUS_OK
    reason = REASON_NONE
    rows = 0
    pc = plant_constants(p)
    digital = dg[DG_ON] != 0.0
    jitter = dg[DG_JITTER]
    delay = dg[DG_DELAY]
    delay_periods = int(dg[DG_DELAY_PERIODS])
    delay_frac = dg[DG_DELAY_FRAC]
    immediate = delay == 0.0 and jitter == 0.0
    # queue of issued commands waiting for their effective time (FIFO: times increase
    # because jitter < T)
    n_q = int(delay / T) + 3
    n_h = int(dg[DG_SENS_DELAY]) + 1
    if ew is not None:  # external mode: the loop's arrays live in ew between calls
        o = N_EW
        q_t = ew[o:o + n_q]
        q_f = ew[o + n_q:o + 2 * n_q]
        o += 2 * n_q
        hist = ew[o:o + 4 * n_h].reshape((n_h, 4))
        o += 4 * n_h
        sw = ew[o:o + N_SENSOR_WORK]
        gw = ew[o + N_SENSOR_WORK:o + N_SENSOR_WORK + N_GUARD_WORK]
    else:
        q_t = np.empty(n_q)
        q_f = np.empty(n_q)
        hist = np.zeros((n_h, 4))
        sw = np.zeros(N_SENSOR_WORK)
        gw = np.zeros(N_GUARD_WORK)
    q_head = 0
    q_len = 0
    u = 0.0  # command in effect (nothing issued yet: zero)
    f_drive = 0.0  # drive output
    done = False
    # external mode, resuming at a sampling instant: the stored state (these stay at
    # their defaults, and `resume` False, in a normal run)
    k0 = 0
    resume = False
    r_s_k = r_jit = r_t = 0.0
    r_j = 0
    r_on_grid = True
    r_xm = r_xdm = r_thm = r_thdm = r_xd_seen = 0.0
    if ew is not None:
        if ew[EW_PHASE] == 2.0:  # finished: nothing left to run
            return int(ew[EW_STATUS]), int(ew[EW_REASON]), int(ew[EW_ROWS])
        if ew[EW_PHASE] == 1.0:
            resume = True
            k0 = int(ew[EW_K])
            r_t = ew[EW_T]
            r_j = int(ew[EW_J])
            r_on_grid = ew[EW_ON_GRID] != 0.0
            r_s_k = ew[EW_S_K]
            r_jit = ew[EW_JIT]
            x = ew[EW_X]
            xd = ew[EW_X + 1]
            th = ew[EW_X + 2]
            thd = ew[EW_X + 3]
            u = ew[EW_U]
            f_drive = ew[EW_F_DRIVE]
            j_kick = int(ew[EW_J_KICK])
            q_head = int(ew[EW_Q_HEAD])
            q_len = int(ew[EW_Q_LEN])
            r_xm = ew[EW_XM]
            r_xdm = ew[EW_XM + 1]
            r_thm = ew[EW_XM + 2]
            r_thdm = ew[EW_XM + 3]
            r_xd_seen = ew[EW_XD_SEEN]
            rows = int(ew[EW_ROWS])
    # gp is None for a run without the guard: numba prunes every `gp is not None` branch
    # at compile time (so the guard kernels are neither compiled nor loaded)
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
            s_k = t0
            jit = 0.0
            if rng is not None:  # (compile-time branch: see the docstring)
                if jitter > 0.0 and not last:
                    jit = jitter * uniform(rng)
                    s_k = t0 + jit
            t = t0
            j = 0  # index of the substep-grid point at or before t
            on_grid = True
        sampled = False
        row_pending = False
        while True:
            if not sampled and s_k <= t:
                if resume:
                    xm, xdm, thm, thdm, xd_seen = r_xm, r_xdm, r_thm, r_thdm, r_xd_seen
                    resume = False
                else:
                    xm, xdm, thm, thdm, xd_seen = x, xd, th, thd, xd
                    if rng is not None:
                        if digital:
                            xm, xdm, thm, thdm, xd_seen = measure(x, xd, th, thd, T, dg,
                                                                  rng, hist, sw)
                    if ew is not None:  # external mode: stop here for the command
                        ew[EW_PHASE] = 1.0
                        ew[EW_K] = k
                        ew[EW_T] = t
                        ew[EW_J] = j
                        ew[EW_ON_GRID] = 1.0 if on_grid else 0.0
                        ew[EW_S_K] = s_k
                        ew[EW_JIT] = jit
                        ew[EW_X] = x
                        ew[EW_X + 1] = xd
                        ew[EW_X + 2] = th
                        ew[EW_X + 3] = thd
                        ew[EW_U] = u
                        ew[EW_F_DRIVE] = f_drive
                        ew[EW_J_KICK] = j_kick
                        ew[EW_Q_HEAD] = q_head
                        ew[EW_Q_LEN] = q_len
                        ew[EW_XM] = xm
                        ew[EW_XM + 1] = xdm
                        ew[EW_XM + 2] = thm
                        ew[EW_XM + 3] = thdm
                        ew[EW_XD_SEEN] = xd_seen
                        ew[EW_ROWS] = rows
                        ew[EW_STATUS] = status
                        ew[EW_REASON] = reason
                        return status, reason, rows
                F_cmd = LAW(s_k, xm, xdm, thm, thdm, cp, z, zdot)
                if not math.isfinite(F_cmd):
                    # never clip a NaN into a full-scale force: the run ends here
                    status = STATUS_DIVERGED
                    reason = REASON_NONFINITE_FORCE
                    done = True
                    break
                F_ctrl = F_cmd
                if gp is not None:
                    if gp[GP_ON] != 0.0:
                        guard_check_truth(x, xd, th, thd, xd_seen, xdm, gp, acc)
                        F_cmd = guard_filter(F_cmd, s_k, xm, xdm, thm, gp, gw, acc)
                if immediate:
                    # no delay, no jitter: the command acts now (the common case skips the
                    # queue, which would otherwise sit on the loop's critical path)
                    u = F_cmd
                else:
                    if q_len == n_q:  # cannot happen with jitter < T; keep the newest
                        q_head = (q_head + 1) % n_q
                        q_len -= 1
                    q_t[(q_head + q_len) % n_q] = ((k + delay_periods) * T + delay_frac) + jit
                    q_f[(q_head + q_len) % n_q] = F_cmd
                    q_len += 1
                if record:
                    t_out[k] = s_k
                    s_out[k, 0] = x
                    s_out[k, 1] = xd
                    s_out[k, 2] = th
                    s_out[k, 3] = thd
                    if tel_out is not None:
                        LAW_TELEMETRY(s_k, x, xd, th, thd, cp, z, p, tel_out[k])
                    dig_out[k, 0] = F_ctrl
                    dig_out[k, 1] = xm
                    dig_out[k, 2] = xdm
                    dig_out[k, 3] = thm
                    dig_out[k, 4] = thdm
                    dig_out[k, 5] = F_cmd
                    row_pending = True
                rows = k + 1
                if not last:
                    for i in range(nz):
                        z[i] += T * zdot[i]
                sampled = True
            while q_len > 0 and q_t[q_head] <= t:
                u = q_f[q_head]
                q_head = (q_head + 1) % n_q
                q_len -= 1
            if last:
                f_app = u
                if rng is not None:
                    if digital:
                        f_app = drive_step(f_drive, u, 0.0, dg)
                metrics_update(acc, t, x, xd, th, f_app)
                if row_pending:
                    f_out[k] = f_app
                break
            if t >= t_end:
                break
            # the end of this segment: next grid point, or an earlier event
            t_next = t_end if j + 1 >= substeps else t0 + (j + 1) * h
            next_on_grid = True
            if not sampled and s_k < t_next:
                t_next = s_k
                next_on_grid = False
            if q_len > 0 and q_t[q_head] < t_next:
                t_next = q_t[q_head]
                next_on_grid = False
            dt = h if (on_grid and next_on_grid) else t_next - t
            f_app = u
            if rng is not None:
                if digital:
                    f_app = drive_step(f_drive, u, dt, dg)
            f_drive = f_app
            metrics_update(acc, t, x, xd, th, f_app)
            if row_pending:
                f_out[k] = f_app
                row_pending = False
            x, xd, th, thd = rk4_step_c(x, xd, th, thd, f_app, pc, dt)
            if gp is not None:
                if gp[GP_ON] != 0.0:
                    guard_check_swing(th, thd, gp, acc)
            t = t_next
            if next_on_grid:
                j += 1
            on_grid = next_on_grid
            reason = stop_reason(x, xd, th, thd, stop, max_swing)
            if reason != REASON_NONE:
                status = STATUS_DIVERGED
                done = True
                if reason != REASON_NONFINITE_STATE:
                    # the last state is finite: it belongs to the record and the metrics
                    metrics_update(acc, t, x, xd, th, f_app)
                    if record and k + 1 <= n_periods:
                        t_out[k + 1] = t
                        s_out[k + 1, 0] = x
                        s_out[k + 1, 1] = xd
                        s_out[k + 1, 2] = th
                        s_out[k + 1, 3] = thd
                        f_out[k + 1] = f_app
                        if tel_out is not None:
                            LAW_TELEMETRY(t, x, xd, th, thd, cp, z, p, tel_out[k + 1])
                        for c in range(N_DIGITAL_CHANNELS):
                            dig_out[k + 1, c] = np.nan
                        rows = k + 2
                break
        if done or last:
            break
    if ew is not None:
        ew[EW_PHASE] = 2.0
        ew[EW_T] = t
        ew[EW_X] = x
        ew[EW_X + 1] = xd
        ew[EW_X + 2] = th
        ew[EW_X + 3] = thd
        ew[EW_ROWS] = rows
        ew[EW_STATUS] = status
        ew[EW_REASON] = reason
    return status, reason, rows


@parallel_kernel
def run_sampled_batch(P, CP, Z, S0, T, substeps, n_periods, stop, max_swing,
                      KICK_PERIOD, KICK_RATE, DG, RNG, GP, ACC, STATUS):
    """:func:`run_sampled` for many samples in parallel (no trajectories, metrics only).

    Row i of ``P``, ``CP``, ``Z``, ``S0``, ``KICK_*``, ``DG``, ``RNG``, ``GP``, ``ACC`` is
    sample i (kick rows are padded with periods past the horizon); ``STATUS[i] = (status,
    reason, rows)``.  Each sample runs exactly the single-run kernel, so its metrics are
    bit-identical to a single run's.
    """
    n = P.shape[0]
    dummy_t = np.zeros(1)
    dummy_s = np.zeros((1, 4))
    dummy_dig = np.zeros((1, N_DIGITAL_CHANNELS))
    for i in prange(n):
        st, rs, rows = run_sampled(P[i], CP[i], Z[i], S0[i], T, substeps, n_periods,
                                   stop[i], max_swing, KICK_PERIOD[i], KICK_RATE[i], DG[i],
                                   RNG[i],
                                   GP[i], False, dummy_t, dummy_s, dummy_t, None,
                                   dummy_dig, ACC[i])
        STATUS[i, 0] = st
        STATUS[i, 1] = rs
        STATUS[i, 2] = rows


@parallel_kernel
def run_sampled_steps(P, CP, Z, S0, T, substeps, n_periods, stop, max_swing, KICK_PERIOD,
                      KICK_RATE, DG, RNG, GP, ACC, EW, ACTIVE, STATUS):
    """One external-mode call of :func:`run_sampled` for each crane i with ``ACTIVE[i]``,
    in parallel (the vectorised environment, :mod:`antiswing.gym`).

    Row i of the arrays is crane i, as in :func:`run_sampled_batch`; ``EW[i]`` its work
    array (a zeroed one starts the run and stops at its first sampling instant, one
    waiting at an instant resumes with the command ``CP[i, 0]``).  Each crane runs exactly
    the single-run kernel.
    """
    n = P.shape[0]
    dummy_t = np.zeros(1)
    dummy_s = np.zeros((1, 4))
    dummy_dig = np.zeros((1, N_DIGITAL_CHANNELS))
    for i in prange(n):
        if ACTIVE[i]:
            st, rs, rows = run_sampled(P[i], CP[i], Z[i], S0[i], T, substeps, n_periods,
                                       stop[i], max_swing, KICK_PERIOD[i], KICK_RATE[i],
                                       DG[i], RNG[i], GP[i], False, dummy_t, dummy_s,
                                       dummy_t, None, dummy_dig, ACC[i], EW[i])
            STATUS[i, 0] = st
            STATUS[i, 1] = rs
            STATUS[i, 2] = rows


@kernel
def closed_loop_rhs(t, y, p, cp, nz, out):
    """Right side of the continuous closed loop, ``y = [state(4), z(nz), q]``.

    Writes dy/dt into ``out`` and returns the force.  ``q`` integrates the law's
    certificate rate (the right side of (17) for the adaptive law), so that V(t) - V(0)
    can be compared with it.
    """
    x = y[0]
    xd = y[1]
    th = y[2]
    thd = y[3]
    z = y[4:4 + nz]
    zdot = out[4:4 + nz]
    F = LAW(t, x, xd, th, thd, cp, z, zdot)
    xdd, thdd = accelerations(x, xd, th, thd, F, p)
    out[0] = xd
    out[1] = xdd
    out[2] = thd
    out[3] = thdd
    out[4 + nz] = LAW_CERTIFICATE(x, xd, th, thd, cp, p)
    return F


@kernel
def closed_loop_forces(ts, Y, p, cp, nz, F):
    """The law's force at each row of ``Y`` (rows of the continuous state) into ``F``."""
    scratch = np.empty(Y.shape[1])
    for i in range(Y.shape[0]):
        F[i] = closed_loop_rhs(ts[i], Y[i], p, cp, nz, scratch)


@kernel
def telemetry_rows(ts, Y, cp, nz, p, out):
    """Telemetry of this module's law at each row of ``Y`` (continuous state) into ``out``."""
    z_empty = np.zeros(1)
    for i in range(Y.shape[0]):
        y = Y[i]
        z = y[4:4 + nz] if nz > 0 else z_empty
        LAW_TELEMETRY(ts[i], y[0], y[1], y[2], y[3], cp, z, p, out[i])
