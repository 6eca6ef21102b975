"""The sampled loop and the continuous right-hand sides, generic over one control law and
over the plant.

This file is the one source of the loops.  One sampled loop, :func:`run_crane`, runs both
cranes: the paper's fixed rope (``ph=None``; :func:`run_sampled` is that call) and the
hoisting crane (``ph`` the packed hoist, the plant and kernels of :mod:`antiswing.hoist`
and :mod:`antiswing.hoist_loop`), the plant chosen at compile time (numba prunes the
branches on ``ph is not None``).  It is not run as it stands: for each control law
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

from antiswing._dop853 import E3 as DOP_E3
from antiswing._dop853 import E5 as DOP_E5
from antiswing._dop853 import INTERPOLATOR_POWER as DOP_POWER
from antiswing._dop853 import N_STAGES as DOP_N_STAGES
from antiswing._dop853 import N_STAGES_EXTENDED as DOP_N_EXT
from antiswing._dop853 import A as DOP_A
from antiswing._dop853 import B as DOP_B
from antiswing._dop853 import C as DOP_C
from antiswing._dop853 import D as DOP_D
from antiswing._jit import kernel, parallel_kernel
from antiswing.digital import (
    DG_DELAY,
    DG_JITTER,
    DG_ON,
    DG_SENS_DELAY,
    N_DIGITAL,
    N_DIGITAL_CHANNELS,
    N_SENSOR_WORK,
    command_time,
    drive_step,
    measure,
    queue_next,
    queue_push,
    queue_release,
    sample_instant,
    segment_end,
)
from antiswing.dynamics import accelerations, plant_constants, rk4_step_c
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
    H_LMAX,
    H_LMIN,
    H_LOCKED,
    brake_force_c,
    hoist_accelerations_c,
    hoist_constants,
    hoist_force_applied,
    hoist_rk4_from_c,
    hoist_rk4_step_c,
    hoist_tension_c,
)
from antiswing.hoist_loop import (
    _NO_RESPONSE,
    HC_WEIGHT,
    N_HOIST_DIGITAL,
    N_ROPE_WORK,
    first_stage,
    hoist_demand,
    hoist_plant_rhs,
    hoist_row_channels,
    hoist_stop_row,
    measure_rope,
    rope_checks,
    tension_now,
)
from antiswing.metrics import M_ROPE, metrics_update
from antiswing.params import P_l
from antiswing.status import (
    REASON_NONE,
    REASON_NONFINITE_FORCE,
    REASON_NONFINITE_RHS,
    REASON_NONFINITE_STATE,
    REASON_SLACK_ROPE,
    STATUS_DIVERGED,
    STATUS_OK,
    STATUS_SOLVER_FAILED,
    stop_reason,
)

# --- the external mode's work array (see run_crane and antiswing.stepping) ---
# One layout for both plants: the fixed rope leaves the hoist's slots at their defaults
# (l = p[P_l], ldot = 0, no hoist command) and has no hoist queue and no encoder work.
EW_PHASE = 0  # 0: not started; 1: waiting at a sampling instant; 2: finished
EW_K = 1  # sampling index k of the instant waited at
EW_T = 2  # integration time t [s] (the end time once finished)
EW_J = 3  # substep-grid index j
EW_ON_GRID = 4
EW_S_K = 5  # the sampling instant s_k [s]
EW_JIT = 6  # its jitter [s]
EW_X = 7  # true state (x, xdot, theta, thetadot, l, ldot): 7..12
EW_U = 13  # trolley command in effect [N]
EW_F_DRIVE = 14  # trolley drive output [N]
EW_U_L = 15  # hoist command in effect [N]
EW_FL_DRIVE = 16  # hoist drive output [N]
EW_FL_CMD = 17  # last hoist command [N] (NaN locked or fixed)
EW_J_KICK = 18  # next disturbance
EW_Q_HEAD = 19  # the trolley's command queue
EW_Q_LEN = 20
EW_QH_HEAD = 21  # the hoist's command queue
EW_QH_LEN = 22
EW_XM = 23  # the measurement (x, xdot, theta, thetadot): 23..26
EW_XD_SEEN = 27  # true xdot when it was taken (the guard's check)
EW_LM = 28  # the hoist encoder's reading l_m [m]
EW_LDM = 29  # and its rate [m/s]
EW_ROWS = 30
EW_STATUS = 31
EW_REASON = 32
EW_HAVE_GRAD = 33  # the last taut-rope check: have_grad, then the inputs it was taken at
EW_F_PREV = 34
EW_FL_PREV = 35
EW_RESP = 36  # that check's response (hoist_response_c, 12 values): 36..47
N_EW = 48  # then the arrays: q_t, q_f (n_q each), hist (4 n_h), sw, gw; the hoist's
#            qh_t, qh_f (n_qh each) and hw (N_ROPE_WORK)


def external_work_size(T, dg, dgh=None):
    """Length of the external mode's work array (:func:`run_crane`'s ``ew``) for control
    period ``T``, the trolley's ``dg`` and, on the hoisting crane, the hoist's ``dgh``
    (None: the fixed rope)."""
    n_q = int(dg[DG_DELAY] / T) + 3
    n_h = int(dg[DG_SENS_DELAY]) + 1
    size = N_EW + 2 * n_q + 4 * n_h + N_SENSOR_WORK + N_GUARD_WORK
    if dgh is not None:
        size += 2 * (int(dgh[DG_DELAY] / T) + 3) + N_ROPE_WORK
    return size


# --- the law's kernels: this block is replaced in each generated copy ---
# LAW-BINDING-BEGIN
LAW = LAW_TELEMETRY = LAW_CERTIFICATE = LAW_MONITOR = None
# LAW-BINDING-END


def run_sampled(p, cp, z, s0, T, substeps, n_periods, stop, max_swing,
                kick_period, kick_rate, dg, rng, gp, record, t_out, s_out, f_out, tel_out,
                dig_out, acc, ew=None):
    """The fixed-rope crane's sampled run: :func:`run_crane` with no hoist.

    ``ph``, ``hc``, ``hp``, ``dgh`` and ``h_out`` are None, so numba compiles none of the
    hoist (every ``ph is not None`` branch is pruned at compile time) and the loop is the
    plant of :mod:`antiswing.dynamics` alone.  Arguments as :func:`run_crane`'s;
    ``s0`` is ``(x, xdot, theta, thetadot)``, ``dig_out`` has
    :data:`antiswing.digital.N_DIGITAL_CHANNELS` columns.

    A plain Python function (a compiled wrapper would be one more function to compile and
    cache on a first run); compiled callers (the batches) call :func:`run_crane` with
    the same Nones.
    """
    if ew is None:  # (omitted, as the batches omit it: one compiled specialisation)
        return run_crane(p, None, None, None, cp, z, s0, T, substeps, n_periods, stop,
                         max_swing, kick_period, kick_rate, dg, None, rng, gp, record, t_out,
                         s_out, f_out, None, tel_out, dig_out, acc, -1)
    return run_crane(p, None, None, None, cp, z, s0, T, substeps, n_periods, stop,
                     max_swing, kick_period, kick_rate, dg, None, rng, gp, record, t_out,
                     s_out, f_out, None, tel_out, dig_out, acc, -1, ew)


@kernel
def run_crane(p, ph, hc, hp, cp, z, s0, T, substeps, n_periods, stop, max_swing,
              kick_period, kick_rate, dg, dgh, rng, gp, record, t_out, s_out, f_out, h_out,
              tel_out, dig_out, acc, rope_slot, ew=None):
    """The compiled sampled loop, for one run of this module's law on either plant.

    One loop for both cranes: the fixed rope (``ph`` None, the paper's plant,
    :func:`antiswing.dynamics.rk4_step_c`) and the hoisting crane (``ph`` the packed hoist,
    the plant of :mod:`antiswing.hoist`).  The plant is chosen at compile time: numba
    prunes every ``ph is not None`` branch when ``ph`` is None, so the fixed rope's loop
    compiles and runs nothing of the hoist (its speed and numbers are those of a loop
    written for it alone).  With the hoist locked (``ph[H_LOCKED]``) the plant steps are
    the fixed plant's at the locked length, in the same order, and nothing of the hoist
    acts on the trolley: the run equals the fixed rope's bit for bit.

    Parameters
    ----------
    p : float64[8]
        Packed plant (:func:`antiswing.params.pack_plant`; on the hoisting crane
        ``p[P_l]`` is the nominal rope, l(0) is ``s0[4]``).
    ph : float64[N_HOIST] or None
        Packed hoist (:func:`antiswing.hoist.pack_hoist`), or None: the fixed rope.
    hc, hp : float64[:] or None
        The hoist position loop (slots ``HC_*`` of :mod:`antiswing.hoist_loop`) and the
        open-loop or operator hoist profile (:func:`antiswing.hoist_loop.hoist_demand`);
        None with ``ph``.
    cp : float64[:]
        The law's packed parameters; ``z`` its internal state (updated in place; length
        >= 1 even when the law has none).
    s0 : float64[4] or float64[6]
        Initial state ``(x, xdot, theta, thetadot)``, and ``(l, ldot)`` on the hoist.
    T : float
        Control period [s]; ``substeps`` RK4 steps of ``T/substeps`` per period.
    n_periods : int
        Number of periods; the run covers [0, n_periods T].
    stop, max_swing : float
        Hard stop on |x| [m] and swing limit on |theta| [rad].
    kick_period, kick_rate : int64[k], float64[k]
        Disturbances: at the start of period ``kick_period[j]`` thetadot += ``kick_rate[j]``.
    dg : float64[N_DIGITAL]
        The trolley's drive, sensor and timing effects (:mod:`antiswing.digital`).
    dgh : float64[N_DIGITAL] or None
        The hoist drive and encoder (:func:`antiswing.hoist.pack_hoist_digital`); None
        with ``ph``.
    rng : uint64[4] or None
        The run's PRNG state (advanced in place).  ``rng=None`` declares an ideal loop
        (``dg[DG_ON] == 0``, no delays): numba prunes the branches on ``is not None`` at
        compile time, so a plain run neither compiles nor loads the sensor, drive, jitter
        and encoder kernels (most of a first run's compile time), and an ideal hoist drive
        applies its command within its force limit
        (:func:`antiswing.hoist.hoist_force_applied`).  The numbers are the same as with
        the arrays, whose flags would switch those effects off at run time.
    gp : float64[N_GUARD] or None
        The rail guard (None: none; numba prunes its branches at compile time).
    record : bool
        Write one row per sampling instant into ``t_out``, ``s_out`` (true x, xdot, theta,
        thetadot), ``f_out`` (the trolley force the drive applies over the instant's first
        segment), ``h_out`` (the hoist: :data:`antiswing.hoist_loop.HOIST_CHANNELS`, l,
        ldot, the hoist force over that segment and the tension (H7) at the row's state
        under those inputs; None with ``ph``), ``tel_out`` (the law's telemetry at the
        true state, at the packed ``p``) and ``dig_out`` (the command and what the
        controller saw: :data:`antiswing.digital.DIGITAL_CHANNELS`, then on the hoist
        :data:`antiswing.hoist_loop.HOIST_DIGITAL_CHANNELS`).  ``tel_out=None``
        (allowed with ``record=False``) leaves the telemetry kernels out.
    acc : float64[N_METRICS]
        Metric accumulator, initialised by the caller, fed at every integration node with
        the trolley force (on the hoist, with the rope's current length).
    rope_slot : int
        Where the law reads the measured rope length in ``cp`` (its
        ``measured_rope_slot``; -1: it does not): written before every call of the law on
        the hoist, so ``cp`` must be the run's own copy.
    ew : float64[external_work_size(T, dg, dgh)], optional
        External mode (the stepping API, :mod:`antiswing.stepping`, and a Python
        controller, :func:`antiswing.engine.run_python` and
        :func:`antiswing.hoist_run.simulate_hoist`): the loop stops at every sampling
        instant right after the sensors (and the hoist encoder) have been read, stores
        its whole state in ``ew`` (slots ``EW_*``, then the command queues, the sensor
        history and the work arrays) and returns; ``ew[EW_XM:EW_XM + 4]`` is the
        measurement and ``ew[EW_LM]`` the encoder's reading.  The next call (same
        arguments) resumes at exactly that point and calls the law, which in this mode is
        the external-command law returning ``cp[0]``: the caller writes the command
        there.  Then guard, drive queues and integration go on as in a normal run up to
        the next sampling instant.  ``ew`` starts zeroed (``EW_PHASE`` 0: start the run);
        ``EW_PHASE`` becomes 1 at each stop and 2 when the run has ended.  ``ew=None``
        (the default) is the normal run: numba prunes every ``ew is not None`` branch at
        compile time, so it compiles none of this.

    Returns
    -------
    status, reason, rows : int
        Status code, stop reason and number of rows written (or samples taken).

    Notes
    -----
    Each period [kT, (k+1)T) is integrated by RK4 over segments that end at the substep
    grid, at the sampling instant s_k = kT + jitter_k and at the instants when a delayed
    command (of either drive) takes effect; with every effect off, that is exactly
    ``substeps`` RK4 steps of length T/substeps with the force F_k held, F_k computed from
    the state at kT.

    After every RK4 step the run checks the fixed plant's stop test
    (:func:`antiswing.status.stop_reason`), then on the free hoist the rope length range
    and the taut rope (tension (H7) > 0 at the new state under the held inputs:
    :func:`antiswing.hoist_loop.rope_checks`); the first that fails ends the run as
    ``diverged`` with its reason, and the state where it failed is the last row.  The
    taut rope is checked again at every segment start whose inputs (the two drives'
    outputs, held over the segment) differ from the last step's
    (:func:`antiswing.hoist_loop.tension_now`): a slack rope there ends the run at that
    instant, before a step is integrated on it (its row is the last).  The ideal and the
    digital loop do both checks alike, so a digital loop with every effect neutral ends a
    slack run where the ideal loop does.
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
    digital = dg[DG_ON] != 0.0
    jitter = dg[DG_JITTER]
    immediate = dg[DG_DELAY] == 0.0 and jitter == 0.0
    # queue of issued commands waiting for their effective time (FIFO: times increase
    # because jitter < T)
    n_q = int(dg[DG_DELAY] / T) + 3
    n_h = int(dg[DG_SENS_DELAY]) + 1
    # the hoist's state and inputs; on the fixed rope they keep these values (l is the
    # plant's rope, nothing is commanded) and only the external mode's slots see them
    l = p[P_l]
    ld = 0.0
    locked = True
    u_l = 0.0  # hoist command in effect
    fl_drive = 0.0  # hoist drive output
    fl_cmd = np.nan  # last hoist command (none: a fixed or a locked rope)
    fl_app = 0.0
    qh_head = 0
    qh_len = 0
    lm = ldm = 0.0
    have_grad = False  # the last taut-rope check: its inputs and response
    f_prev = fl_prev = 0.0
    resp = _NO_RESPONSE
    if ph is not None:
        l = s0[4]
        ld = s0[5]
        locked = ph[H_LOCKED] != 0.0
        if locked:
            ld = 0.0
        c = hoist_constants(p, ph)
        pl = p.copy()
        pl[P_l] = l
        pc = plant_constants(pl)  # the locked rope's fixed plant
        lmin = ph[H_LMIN]
        lmax = ph[H_LMAX]
        immediate_h = dgh[DG_DELAY] == 0.0 and jitter == 0.0
        n_qh = int(dgh[DG_DELAY] / T) + 3
        scratch = np.zeros(1)
        u_l = hoist_force_applied(-hc[HC_WEIGHT], ph)  # the hoist holds the load
        fl_drive = u_l
        if not locked:
            fl_cmd = u_l  # (the brake holds a locked rope: no command)
        fl_app = u_l
    else:
        pc = plant_constants(p)
    if ew is not None:  # external mode: the loop's arrays live in ew between calls
        o = N_EW
        q_t = ew[o:o + n_q]
        q_f = ew[o + n_q:o + 2 * n_q]
        o += 2 * n_q
        hist = ew[o:o + 4 * n_h].reshape((n_h, 4))
        o += 4 * n_h
        sw = ew[o:o + N_SENSOR_WORK]
        o += N_SENSOR_WORK
        gw = ew[o:o + N_GUARD_WORK]
        o += N_GUARD_WORK
        if ph is not None:
            qh_t = ew[o:o + n_qh]
            qh_f = ew[o + n_qh:o + 2 * n_qh]
            o += 2 * n_qh
            hw = ew[o:o + N_ROPE_WORK]
    else:
        q_t = np.empty(n_q)
        q_f = np.empty(n_q)
        hist = np.zeros((n_h, 4))
        sw = np.zeros(N_SENSOR_WORK)
        gw = np.zeros(N_GUARD_WORK)
        if ph is not None:
            qh_t = np.empty(n_qh)
            qh_f = np.empty(n_qh)
            hw = np.zeros(N_ROPE_WORK)
    q_head = 0
    q_len = 0
    u = 0.0  # trolley command in effect (nothing issued yet: zero)
    f_drive = 0.0  # trolley drive output
    f_app = 0.0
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
            l = ew[EW_X + 4]
            ld = ew[EW_X + 5]
            u = ew[EW_U]
            f_drive = ew[EW_F_DRIVE]
            u_l = ew[EW_U_L]
            fl_drive = ew[EW_FL_DRIVE]
            fl_cmd = ew[EW_FL_CMD]
            j_kick = int(ew[EW_J_KICK])
            q_head = int(ew[EW_Q_HEAD])
            q_len = int(ew[EW_Q_LEN])
            qh_head = int(ew[EW_QH_HEAD])
            qh_len = int(ew[EW_QH_LEN])
            r_xm = ew[EW_XM]
            r_xdm = ew[EW_XM + 1]
            r_thm = ew[EW_XM + 2]
            r_thdm = ew[EW_XM + 3]
            r_xd_seen = ew[EW_XD_SEEN]
            r_lm = ew[EW_LM]
            r_ldm = ew[EW_LDM]
            rows = int(ew[EW_ROWS])
            have_grad = ew[EW_HAVE_GRAD] != 0.0
            f_prev = ew[EW_F_PREV]
            fl_prev = ew[EW_FL_PREV]
            o = EW_RESP
            resp = (ew[o], ew[o + 1], ew[o + 2], ew[o + 3], ew[o + 4], ew[o + 5], ew[o + 6],
                    ew[o + 7], ew[o + 8], ew[o + 9], ew[o + 10], ew[o + 11])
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
                have_grad = False  # the state moved since the last tension check
            s_k = t0
            jit = 0.0
            if rng is not None:  # (compile-time branch: see the docstring)
                s_k, jit = sample_instant(t0, jitter, last, rng)
            t = t0
            j = 0  # index of the substep-grid point at or before t
            on_grid = True
        sampled = False
        row_pending = False
        stop_row = False
        while True:
            if not sampled and s_k <= t:
                if resume:
                    xm, xdm, thm, thdm, xd_seen = r_xm, r_xdm, r_thm, r_thdm, r_xd_seen
                    lm, ldm = r_lm, r_ldm
                    resume = False
                else:
                    xm, xdm, thm, thdm, xd_seen = x, xd, th, thd, xd
                    if ph is not None:
                        lm, ldm = l, ld
                    if rng is not None:
                        if digital:
                            xm, xdm, thm, thdm, xd_seen = measure(x, xd, th, thd, T, dg,
                                                                  rng, hist, sw)
                        if ph is not None:
                            lm, ldm = measure_rope(l, ld, T, dg, dgh, rng, hw)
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
                        ew[EW_X + 4] = l
                        ew[EW_X + 5] = ld
                        ew[EW_U] = u
                        ew[EW_F_DRIVE] = f_drive
                        ew[EW_U_L] = u_l
                        ew[EW_FL_DRIVE] = fl_drive
                        ew[EW_FL_CMD] = fl_cmd
                        ew[EW_J_KICK] = j_kick
                        ew[EW_Q_HEAD] = q_head
                        ew[EW_Q_LEN] = q_len
                        ew[EW_QH_HEAD] = qh_head
                        ew[EW_QH_LEN] = qh_len
                        ew[EW_XM] = xm
                        ew[EW_XM + 1] = xdm
                        ew[EW_XM + 2] = thm
                        ew[EW_XM + 3] = thdm
                        ew[EW_XD_SEEN] = xd_seen
                        ew[EW_LM] = lm
                        ew[EW_LDM] = ldm
                        ew[EW_ROWS] = rows
                        ew[EW_STATUS] = status
                        ew[EW_REASON] = reason
                        ew[EW_HAVE_GRAD] = 1.0 if have_grad else 0.0
                        ew[EW_F_PREV] = f_prev
                        ew[EW_FL_PREV] = fl_prev
                        for i in range(12):
                            ew[EW_RESP + i] = resp[i]
                        return status, reason, rows
                if ph is not None:
                    if rope_slot >= 0:
                        cp[rope_slot] = lm  # the hoist encoder's reading, for the law
                F_cmd = LAW(s_k, xm, xdm, thm, thdm, cp, z, zdot)
                if not math.isfinite(F_cmd):
                    # never clip a NaN into a full-scale force: the run ends here
                    status = STATUS_DIVERGED
                    reason = REASON_NONFINITE_FORCE
                    done = True
                    break
                if ph is not None:
                    acc[M_ROPE] = l  # the monitor's load uses the rope's current length
                LAW_MONITOR(s_k, x, xd, th, thd, xm, xdm, thm, thdm, cp, acc)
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
                    q_head, q_len = queue_push(q_t, q_f, q_head, q_len,
                                               command_time(k, T, jit, dg), F_cmd)
                if ph is not None:
                    if not locked:
                        # the demand; the hoist drive (drive_step on dgh) limits it
                        fl_cmd = hoist_demand(s_k, lm, ldm, hc, hp, ph, scratch)
                        if immediate_h:
                            u_l = fl_cmd
                        else:
                            qh_head, qh_len = queue_push(qh_t, qh_f, qh_head, qh_len,
                                                         command_time(k, T, jit, dgh),
                                                         fl_cmd)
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
                    if ph is not None:
                        h_out[k, 0] = l
                        h_out[k, 1] = ld
                        dig_out[k, N_DIGITAL_CHANNELS] = lm
                        dig_out[k, N_DIGITAL_CHANNELS + 1] = fl_cmd
                    row_pending = True
                rows = k + 1
                if not last:
                    for i in range(nz):
                        z[i] += T * zdot[i]
                sampled = True
            u, q_head, q_len = queue_release(q_t, q_f, q_head, q_len, t, u)
            if ph is not None:
                u_l, qh_head, qh_len = queue_release(qh_t, qh_f, qh_head, qh_len, t, u_l)
            dt = 0.0
            t_next = t
            next_on_grid = True
            if not last:
                if t >= t_end:
                    break
                # the end of this segment: next grid point, or an earlier event of a
                # drive's queue
                t_q = queue_next(q_t, q_head, q_len)
                if ph is not None:
                    t_q = min(t_q, queue_next(qh_t, qh_head, qh_len))
                t_next, next_on_grid, dt = segment_end(
                    t, t0, t_end, j, substeps, h, on_grid, np.inf if sampled else s_k, t_q)
            f_app = u
            if rng is not None:
                if digital:
                    f_app = drive_step(f_drive, u, dt, dg)
            slack = False
            if ph is not None:
                if locked:
                    fl_app = brake_force_c(x, xd, th, thd, l, f_app, c)
                else:
                    if rng is not None:
                        fl_app = drive_step(fl_drive, u_l, dt, dgh)
                    else:  # the ideal hoist drive: the command within the force limit
                        fl_app = hoist_force_applied(u_l, ph)
                    if not have_grad or f_app != f_prev or fl_app != fl_prev:
                        # new inputs (both drives hold theirs over the segment) change the
                        # tension at once: check it before integrating
                        slack = not tension_now(have_grad, resp, f_prev, fl_prev, x, xd,
                                                th, thd, l, ld, f_app, fl_app, c) > 0.0
                        if gp is not None:
                            if gp[GP_ON] != 0.0:  # the rope's acceleration under them
                                guard_check_rope(l, hoist_accelerations_c(
                                    x, xd, th, thd, l, ld, f_app, fl_app, c)[2], gp, acc)
                acc[M_ROPE] = l  # the payload metrics use the rope's current length
            metrics_update(acc, t, x, xd, th, f_app)
            if row_pending:
                f_out[k] = f_app
                if ph is not None:
                    h_out[k, 2] = fl_app
                    h_out[k, 3] = hoist_tension_c(x, xd, th, thd, l, ld, f_app, fl_app, c)
            elif slack and record and k + 1 <= n_periods:
                stop_row = True  # a slack rope between two samples
            if slack:
                status = STATUS_DIVERGED
                reason = REASON_SLACK_ROPE
                done = True
                break
            if last:
                break
            row_pending = False
            f_drive = f_app
            if ph is None:
                x, xd, th, thd = rk4_step_c(x, xd, th, thd, f_app, pc, dt)
            else:
                if not locked:
                    fl_drive = fl_app
                if locked:
                    x, xd, th, thd = rk4_step_c(x, xd, th, thd, f_app, pc, dt)
                elif have_grad:
                    # the first stage from the last taut-rope check at this very state:
                    # its accelerations, moved by the slopes to this segment's inputs
                    # (affine)
                    a1, b1, e1 = first_stage(resp, f_app - f_prev, fl_app - fl_prev)
                    x, xd, th, thd, l, ld = hoist_rk4_from_c(x, xd, th, thd, l, ld, f_app,
                                                              fl_app, c, dt, a1, b1, e1)
                else:
                    x, xd, th, thd, l, ld = hoist_rk4_step_c(x, xd, th, thd, l, ld, f_app,
                                                              fl_app, c, dt)
            if gp is not None:
                if gp[GP_ON] != 0.0:
                    guard_check_swing(th, thd, gp, acc)
                    if ph is not None:
                        if not locked:
                            guard_check_rope(l, hoist_accelerations_c(
                                x, xd, th, thd, l, ld, f_app, fl_app, c)[2], gp, acc)
            t = t_next
            if next_on_grid:
                j += 1
            on_grid = next_on_grid
            reason = stop_reason(x, xd, th, thd, stop, max_swing)
            if ph is not None:
                if reason == REASON_NONE and not locked:
                    # (when a check fails the run ends here: the response is not used
                    # again)
                    reason, resp = rope_checks(x, xd, th, thd, l, ld, f_app, fl_app, c,
                                               lmin, lmax)
                    have_grad = True
                    f_prev = f_app
                    fl_prev = fl_app
            if reason != REASON_NONE:
                status = STATUS_DIVERGED
                done = True
                if reason != REASON_NONFINITE_STATE:
                    # the last state is finite: it belongs to the record and the metrics
                    if ph is not None:
                        acc[M_ROPE] = l
                    metrics_update(acc, t, x, xd, th, f_app)
                    if record and k + 1 <= n_periods:
                        stop_row = True
                break
        if stop_row:
            # the run stopped between two samples, at t: the state where it failed is the
            # last row (the digital channels NaN: nothing was sampled there)
            r = k + 1
            t_out[r] = t
            s_out[r, 0] = x
            s_out[r, 1] = xd
            s_out[r, 2] = th
            s_out[r, 3] = thd
            f_out[r] = f_app
            if tel_out is not None:
                LAW_TELEMETRY(t, x, xd, th, thd, cp, z, p, tel_out[r])
            for i in range(dig_out.shape[1]):
                dig_out[r, i] = np.nan
            if ph is not None:
                hoist_stop_row(r, x, xd, th, thd, l, ld, f_app, fl_app, c, h_out)
            rows = k + 2
        if done or last:
            break
    if ew is not None:
        ew[EW_PHASE] = 2.0
        ew[EW_T] = t
        ew[EW_X] = x
        ew[EW_X + 1] = xd
        ew[EW_X + 2] = th
        ew[EW_X + 3] = thd
        ew[EW_X + 4] = l
        ew[EW_X + 5] = ld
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
        st, rs, rows = run_crane(P[i], None, None, None, CP[i], Z[i], S0[i], T, substeps,
                                 n_periods, stop[i], max_swing, KICK_PERIOD[i],
                                 KICK_RATE[i], DG[i], None, RNG[i], GP[i], False, dummy_t,
                                 dummy_s, dummy_t, None, None, dummy_dig, ACC[i], -1)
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
            st, rs, rows = run_crane(P[i], None, None, None, CP[i], Z[i], S0[i], T,
                                     substeps, n_periods, stop[i], max_swing,
                                     KICK_PERIOD[i], KICK_RATE[i], DG[i], None, RNG[i],
                                     GP[i], False, dummy_t, dummy_s, dummy_t, None, None,
                                     dummy_dig, ACC[i], -1, EW[i])
            STATUS[i, 0] = st
            STATUS[i, 1] = rs
            STATUS[i, 2] = rows


@parallel_kernel
def run_crane_steps(P, PH, HC, HP, CP, Z, S0, T, SUBSTEPS, n_periods, stop, max_swing,
                    KICK_PERIOD, KICK_RATE, DG, DGH, RNG, GP, ACC, EW, ACTIVE, STATUS):
    """:func:`run_sampled_steps` on the hoisting crane: one external-mode call of
    :func:`run_crane` for each crane i with ``ACTIVE[i]``, in parallel (the vectorised
    environment on a hoisting scenario).  Row i of every array is crane i's arguments
    (``SUBSTEPS[i]`` its RK4 steps per period, ``GP[i]`` its packed guard, off by its
    flag); each crane runs exactly the single-run kernel."""
    n = P.shape[0]
    dummy_t, dummy_s, dummy_h, dummy_d = _hoist_dummies()
    for i in prange(n):
        if ACTIVE[i]:
            st, rs, rows = run_crane(
                P[i], PH[i], HC[i], HP[i], CP[i], Z[i], S0[i], T, SUBSTEPS[i], n_periods,
                stop[i], max_swing, KICK_PERIOD[i], KICK_RATE[i], DG[i], DGH[i], RNG[i],
                GP[i], False, dummy_t, dummy_s, dummy_t, dummy_h, None, dummy_d, ACC[i], -1,
                EW[i])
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


# --------------------------------------------------------------------------------------
# The hoisting crane: its batch paths and its continuous closed loop
# --------------------------------------------------------------------------------------

@kernel
def _hoist_dummies():
    """The record arrays a hoisting batch passes with ``record=False`` (never written)."""
    return np.zeros(1), np.zeros((1, 4)), np.zeros((1, 4)), np.zeros((1, N_HOIST_DIGITAL))


@parallel_kernel
def run_hoist_batch(P, PH, HC, HP, CP, Z, S0, T, SUBSTEPS, n_periods, stop, max_swing,
                    KICK_PERIOD, KICK_RATE, ACC, rope_slot, STATUS):
    """Many ideal runs of the hoisting crane (metrics only), in parallel over samples.

    Row i of every array is run i, exactly the arguments :func:`run_crane` takes
    for a single ideal run (``rng=None``, ``gp=None``); ``SUBSTEPS[i]`` its RK4 steps per
    period (raised per plant to resolve the hoist's stiffest rate).  Each run is the
    single-run kernel, so a row equals that run alone bit for bit.  ``CP`` and ``Z`` rows
    are each run's own copies (a law's rope slot is written into them).  ``STATUS[i]`` =
    (status, reason, rows).  The digital runs have their own batch kernel
    (:func:`run_hoist_batch_digital`): an ideal campaign compiles none of the effects'
    kernels.
    """
    n = P.shape[0]
    dummy_t, dummy_s, dummy_h, dummy_d = _hoist_dummies()
    neutral = np.zeros(N_DIGITAL)  # no effect, no delay (the ideal loop reads no more)
    for i in prange(n):
        st, rs, rows = run_crane(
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
    """Many runs of the hoisting crane's digital loop (:func:`run_crane`), as
    :func:`run_hoist_batch`; ``GP`` the rows of the packed rail guard, or None (no guard:
    numba compiles the guarded and the unguarded batch separately, each when first
    used)."""
    n = P.shape[0]
    dummy_t, dummy_s, dummy_h, dummy_d = _hoist_dummies()
    for i in prange(n):
        if GP is not None:
            st, rs, rows = run_crane(
                P[i], PH[i], HC[i], HP[i], CP[i], Z[i], S0[i], T, SUBSTEPS[i], n_periods,
                stop[i], max_swing, KICK_PERIOD[i], KICK_RATE[i], DG[i], DGH[i], RNG[i],
                GP[i], False, dummy_t, dummy_s, dummy_t, dummy_h, None, dummy_d, ACC[i],
                rope_slot)
        else:
            st, rs, rows = run_crane(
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


# --------------------------------------------------------------------------------------
# Continuous mode, compiled: DOP853 with scipy's step-size control and dense output
# --------------------------------------------------------------------------------------
# The same algorithm as scipy.integrate.DOP853 (Hairer's DOP853 coefficients, scipy's error
# norm, safety factor, step bounds, initial step and dense output), stepped inside one
# compiled loop instead of one Python call per step, and feeding the metric accumulator as
# the Python path does (output-grid points inside a step by dense output, then the step's
# end; kicks end a segment and the integrator restarts after them).  Sums are taken in
# index order, where numpy's dot may block them: the two paths agree to rounding, not to
# the bit (tests/test_continuous_compiled.py bounds the difference).

CF_NONE = 0
CF_TOO_SMALL_STEP = 1
CF_MAX_STEPS = 2
_DOP_SAFETY = 0.9
_DOP_MIN_FACTOR = 0.2
_DOP_MAX_FACTOR = 10.0
_DOP_ERROR_EXPONENT = -1.0 / 8.0  # -1 / (error estimator order 7 + 1)


@kernel
def _rms_scaled(v, scale):
    s = 0.0
    for j in range(v.shape[0]):
        q = v[j] / scale[j]
        s += q * q
    return math.sqrt(s / v.shape[0])


@kernel
def _rhs_flagged(t, y, p, cp, nz, out, flags):
    """closed_loop_rhs, noting a non-finite force at a finite state (flags[0] = 1,
    flags[1] = the earliest such t): the law's own failure, not a NaN stage state's."""
    F = closed_loop_rhs(t, y, p, cp, nz, out)
    if not math.isfinite(F):
        for j in range(y.shape[0]):
            if not math.isfinite(y[j]):
                return F
        if flags[0] == 0.0 or t < flags[1]:
            flags[0] = 1.0
            flags[1] = t
    return F


@kernel
def monitor_points(ts, Y, n, cp, acc):
    """Feed the first ``n`` points ``(ts[i], Y[i])`` of a continuous run to the law's
    monitor (the Python continuous path's points, after the metrics took them)."""
    for i in range(n):
        y = Y[i]
        LAW_MONITOR(ts[i], y[0], y[1], y[2], y[3], y[0], y[1], y[2], y[3], cp, acc)


@kernel
def _feed_point(t, y, F, stop, max_swing, acc, record, n, out_t, out_y, out_f, cp):
    """Feed one point (the rules of engine.feed_points) to the accumulator and the law's
    monitor (which sees the true state: no sensors in continuous mode); returns
    (kept, reason)."""
    for j in range(y.shape[0]):
        if not math.isfinite(y[j]):
            return False, REASON_NONFINITE_STATE
    r = stop_reason(y[0], y[1], y[2], y[3], stop, max_swing)
    if not math.isfinite(F):
        return False, REASON_NONFINITE_FORCE
    metrics_update(acc, t, y[0], y[1], y[2], F)
    LAW_MONITOR(t, y[0], y[1], y[2], y[3], y[0], y[1], y[2], y[3], cp, acc)
    if record:
        out_t[n] = t
        out_y[n, :] = y
        out_f[n] = F
    return True, r


@kernel
def run_continuous(p, cp, nz, y0, grid, kick_t, kick_rate, rtol, atol, stop, max_swing,
                   max_steps, acc, record, out_t, out_y, out_f):
    """One continuous-mode run of this module's law (see the section comment).

    ``grid`` is the output grid (its last point the horizon); ``kick_t``/``kick_rate`` the
    kicks before the horizon (thetadot += rate at that time); ``out_*`` receive the
    recorded points when ``record`` (capacity ``len(grid) + max_steps + len(kick_t) + 1``).
    ``y0`` is advanced in place: on return it holds the solver's last state (as
    ``solver.y`` of the Python path: a step's end even when a point inside it stopped the
    run).

    Returns ``(status, reason, rows, steps, t_fail, fail_kind, t_solver)``: the stop's
    status and reason codes, the points recorded (or fed), the accepted solver steps, the
    time of a divergence, the solver failure (``CF_*``) and the solver's time then.
    """
    ny = y0.shape[0]
    n_grid = grid.shape[0]
    t_final = grid[n_grid - 1]
    K = np.zeros((DOP_N_EXT, ny))
    y = y0
    y_new = np.empty(ny)
    y_old = np.empty(ny)
    f = np.empty(ny)
    ytmp = np.empty(ny)
    scale = np.empty(ny)
    err5 = np.empty(ny)
    err3 = np.empty(ny)
    Fd = np.zeros((DOP_POWER, ny))
    yd = np.empty(ny)
    scratch = np.empty(ny)
    flags = np.zeros(2)
    n = 0
    steps = 0
    t = 0.0
    # the start point
    F0 = _rhs_flagged(t, y, p, cp, nz, scratch, flags)
    kept, r = _feed_point(t, y, F0, stop, max_swing, acc, record, n, out_t, out_y, out_f, cp)
    if kept:
        n += 1
    if not kept or r != REASON_NONE:
        return STATUS_DIVERGED, r, n, steps, t, CF_NONE, t
    gi = 1
    n_seg = kick_t.shape[0] + 1
    for seg in range(n_seg):
        t_end = kick_t[seg] if seg < kick_t.shape[0] else t_final
        if t_end > t:
            # the derivative at the segment's start: a NaN would make the first step NaN
            flags[0] = 0.0
            F_start = _rhs_flagged(t, y, p, cp, nz, f, flags)
            finite = True
            for j in range(ny):
                if not math.isfinite(f[j]):
                    finite = False
            if not finite:
                if not math.isfinite(F_start):
                    return STATUS_DIVERGED, REASON_NONFINITE_FORCE, n, steps, t, CF_NONE, t
                return STATUS_DIVERGED, REASON_NONFINITE_RHS, n, steps, t, CF_NONE, t
            # scipy's select_initial_step (order 7)
            interval = t_end - t
            for j in range(ny):
                scale[j] = atol + abs(y[j]) * rtol
            d0 = _rms_scaled(y, scale)
            d1 = _rms_scaled(f, scale)
            h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
            h0 = min(h0, interval)
            for j in range(ny):
                ytmp[j] = y[j] + h0 * f[j]
            _rhs_flagged(t + h0, ytmp, p, cp, nz, scratch, flags)
            for j in range(ny):
                err5[j] = scratch[j] - f[j]
            d2 = _rms_scaled(err5, scale) / h0
            if d1 <= 1e-15 and d2 <= 1e-15:
                h1 = max(1e-6, h0 * 1e-3)
            else:
                h1 = (0.01 / max(d1, d2)) ** (1.0 / 8.0)
            h_abs = min(100.0 * h0, h1, interval)
            running = True
            while running:
                # scipy's RungeKutta._step_impl
                min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
                if h_abs < min_step:
                    h_abs = min_step
                accepted = False
                rejected = False
                F_new = 0.0
                t_new = t
                h = 0.0
                while not accepted:
                    if h_abs < min_step:
                        if flags[0] != 0.0:
                            return (STATUS_DIVERGED, REASON_NONFINITE_FORCE, n, steps,
                                    flags[1], CF_NONE, t)
                        return STATUS_SOLVER_FAILED, REASON_NONE, n, steps, t, \
                            CF_TOO_SMALL_STEP, t
                    t_new = t + h_abs
                    if t_new - t_end > 0.0:
                        t_new = t_end
                    h = t_new - t
                    h_abs = abs(h)
                    # rk_step: stages 1..11, then y_new and f_new (stage 12)
                    for j in range(ny):
                        K[0, j] = f[j]
                    for s in range(1, DOP_N_STAGES):
                        for j in range(ny):
                            acc_s = 0.0
                            for q in range(s):
                                acc_s += K[q, j] * DOP_A[s, q]
                            ytmp[j] = y[j] + acc_s * h
                        _rhs_flagged(t + DOP_C[s] * h, ytmp, p, cp, nz, scratch, flags)
                        for j in range(ny):
                            K[s, j] = scratch[j]
                    for j in range(ny):
                        acc_s = 0.0
                        for q in range(DOP_N_STAGES):
                            acc_s += K[q, j] * DOP_B[q]
                        y_new[j] = y[j] + h * acc_s
                    F_new = _rhs_flagged(t + h, y_new, p, cp, nz, scratch, flags)
                    for j in range(ny):
                        K[DOP_N_STAGES, j] = scratch[j]
                    # the error norm of DOP853 (scipy's _estimate_error_norm)
                    for j in range(ny):
                        scale[j] = atol + max(abs(y[j]), abs(y_new[j])) * rtol
                        e5 = 0.0
                        e3 = 0.0
                        for q in range(DOP_N_STAGES + 1):
                            e5 += K[q, j] * DOP_E5[q]
                            e3 += K[q, j] * DOP_E3[q]
                        err5[j] = e5 / scale[j]
                        err3[j] = e3 / scale[j]
                    n5 = 0.0
                    n3 = 0.0
                    for j in range(ny):
                        n5 += err5[j] * err5[j]
                        n3 += err3[j] * err3[j]
                    if n5 == 0.0 and n3 == 0.0:
                        err = 0.0
                    else:
                        err = abs(h) * n5 / math.sqrt((n5 + 0.01 * n3) * ny)
                    if err < 1.0:
                        if err == 0.0:
                            factor = _DOP_MAX_FACTOR
                        else:
                            factor = min(_DOP_MAX_FACTOR,
                                         _DOP_SAFETY * err ** _DOP_ERROR_EXPONENT)
                        if rejected:
                            factor = min(1.0, factor)
                        h_abs *= factor
                        accepted = True
                    else:
                        g = _DOP_SAFETY * err ** _DOP_ERROR_EXPONENT
                        # Python's max(0.2, nan) is 0.2: a NaN error shrinks the step
                        h_abs *= g if g > _DOP_MIN_FACTOR else _DOP_MIN_FACTOR
                        rejected = True
                steps += 1
                for j in range(ny):
                    y_old[j] = y[j]
                t_old = t
                # output-grid points strictly inside (t_old, t_new), by dense output
                g_end = gi
                while g_end < n_grid and grid[g_end] < t_new:
                    g_end += 1
                if g_end > gi:
                    for s in range(DOP_N_STAGES + 1, DOP_N_EXT):
                        for j in range(ny):
                            acc_s = 0.0
                            for q in range(s):
                                acc_s += K[q, j] * DOP_A[s, q]
                            ytmp[j] = y_old[j] + acc_s * h
                        _rhs_flagged(t_old + DOP_C[s] * h, ytmp, p, cp, nz, scratch, flags)
                        for j in range(ny):
                            K[s, j] = scratch[j]
                    for j in range(ny):
                        dy = y_new[j] - y_old[j]
                        Fd[0, j] = dy
                        Fd[1, j] = h * K[0, j] - dy
                        Fd[2, j] = 2.0 * dy - h * (K[DOP_N_STAGES, j] + K[0, j])
                        for i in range(DOP_POWER - 3):
                            acc_s = 0.0
                            for q in range(DOP_N_EXT):
                                acc_s += DOP_D[i, q] * K[q, j]
                            Fd[3 + i, j] = h * acc_s
                    for g in range(gi, g_end):
                        xg = (grid[g] - t_old) / h
                        for j in range(ny):
                            v = 0.0
                            for i in range(DOP_POWER):
                                v += Fd[DOP_POWER - 1 - i, j]
                                if i % 2 == 0:
                                    v *= xg
                                else:
                                    v *= 1.0 - xg
                            yd[j] = v + y_old[j]
                        Fg = _rhs_flagged(grid[g], yd, p, cp, nz, scratch, flags)
                        kept, r = _feed_point(grid[g], yd, Fg, stop, max_swing, acc, record,
                                              n, out_t, out_y, out_f, cp)
                        if kept:
                            n += 1
                        if not kept or r != REASON_NONE:
                            y[:] = y_new
                            return STATUS_DIVERGED, r, n, steps, grid[g], CF_NONE, t_new
                kept, r = _feed_point(t_new, y_new, F_new, stop, max_swing, acc, record, n,
                                      out_t, out_y, out_f, cp)
                if kept:
                    n += 1
                if not kept or r != REASON_NONE:
                    y[:] = y_new
                    return STATUS_DIVERGED, r, n, steps, t_new, CF_NONE, t_new
                gi = g_end + 1 if (g_end < n_grid and grid[g_end] == t_new) else g_end
                t = t_new
                for j in range(ny):
                    y[j] = y_new[j]
                    f[j] = K[DOP_N_STAGES, j]
                if t_new == t_end:
                    running = False
                elif steps >= max_steps:
                    return STATUS_SOLVER_FAILED, REASON_NONE, n, steps, t, CF_MAX_STEPS, t
        if seg < kick_t.shape[0]:
            # a kick at the end of this segment: the post-kick state is a new point
            y[3] += kick_rate[seg]
            Fk = _rhs_flagged(t, y, p, cp, nz, scratch, flags)
            kept, r = _feed_point(t, y, Fk, stop, max_swing, acc, record, n, out_t, out_y,
                                  out_f, cp)
            if kept:
                n += 1
            if not kept or r != REASON_NONE:
                return STATUS_DIVERGED, r, n, steps, t, CF_NONE, t
    return STATUS_OK, REASON_NONE, n, steps, t, CF_NONE, t
