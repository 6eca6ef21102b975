"""The lane-parallel batch kernel: many sampled runs side by side in SIMD lanes.

A template like :mod:`antiswing.loop`: for each control law :func:`antiswing.laws.loops_for`
(``source="lanes.py"``) writes a copy whose ``LAW`` is that law's kernel, and numba
compiles and caches the copy.  The copy's kernels run a block of ``nl`` samples in
structure-of-arrays form (row ``v`` of a ``(n_vars, nl)`` slab is variable ``v`` of every
lane): the time loop outside, and inside it loops over the lanes whose bodies are
straight-line code, which LLVM vectorises (4 doubles per ymm register on this machine;
``docs/PERFORMANCE.md`` shows what it emitted).  The lanes' count is a run-time argument, so
LLVM vectorises the loop instead of unrolling it.

What a lane runs is the scalar kernels' own source (one copy of each equation):
:func:`antiswing._vmath.relink` recompiles the law, :func:`antiswing.dynamics.rk4_step_c`,
:func:`antiswing.metrics.metrics_update` and :func:`antiswing.status.stop_reason` with
branch-free ``sin``, ``cos``, ``tanh`` (and integral ``pow``) in place of libm's, their
conditional expressions as selects and their array parameters as rows of the block,
inlined into the lane loop.  So the operations and their order are the scalar loop's;
the transcendental functions round differently (<= 2 ulp, :mod:`antiswing._vmath`) and
``a * b + c`` may be one fused multiply-add: that is the whole difference to the scalar
kernel (``tests/test_lanes.py`` bounds it; not bit-identical, so a campaign uses the
lanes only when asked, :data:`antiswing.campaign.LANE_KERNEL`).

A lane that stops (divergence, hard stop, swing limit, non-finite force) keeps computing
on its frozen state but its state, accumulator and status are no longer written (masked,
not branched): the other lanes of its block run on; a block ends when its last lane stops.

Scope: the ideal sampled loop (no drive, sensor or timing effects, no rail guard) of the
laws of :func:`lane_laws`, metrics only.  Everything else runs the scalar batch
(:func:`run_packed_lanes` routes it there).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from antiswing._jit import kernel, parallel_kernel
from antiswing._vmath import CONTRACT, relink, select
from antiswing.dynamics import plant_constants, rk4_step_c
from antiswing.metrics import N_METRICS, metrics_update
from antiswing.status import (
    REASON_NONE,
    REASON_NONFINITE_FORCE,
    REASON_NONFINITE_STATE,
    STATUS_DIVERGED,
    stop_reason,
)

# --- the law's kernels: this block is replaced in each generated copy ---
# LAW-BINDING-BEGIN
LAW = LAW_TELEMETRY = LAW_CERTIFICATE = LAW_MONITOR = None
# LAW-BINDING-END

def _vector_doubles() -> int:
    """float64 lanes per vector register that LLVM uses here: 4 with AVX2 (and with
    AVX-512, where LLVM prefers 256-bit vectors for the Skylake-AVX512 family), 2 with
    SSE2 only."""
    try:
        import llvmlite.binding as llb

        features = llb.get_host_cpu_features()
        if features.get("avx2", False) or features.get("avx512f", False):
            return 4
    except Exception:  # noqa: BLE001 - unknown host: the SSE2 baseline of x86-64
        pass
    return 2


#: float64 per vector register (chosen at import from the host CPU's features).
VECTOR_DOUBLES = _vector_doubles()
#: Lanes per block: a multiple of the vector width, so that the lane loop is whole vectors
#: and several independent vector chains hide the latency of one (bench/bench_lanes.py).
BLOCK = 4 * VECTOR_DOUBLES

# Rows of a block's flat work array (row r, lane i at [r * BLOCK + i]): one array with
# constant row offsets, so LLVM sees every access as base + constant + lane.
R_X, R_XD, R_TH, R_THD = 0, 1, 2, 3  # state
R_U = 4  # the force held over the period [N]
R_LIVE = 5  # 1.0 while the lane runs
R_STOP = 6  # hard stop [m]
R_ST, R_RS, R_ROWS = 7, 8, 9  # status, reason, rows (as float64: exact integers)
R_FEED = 10  # 1.0: the lane stopped in this step at a finite state, not yet fed
R_PC = 11  # plant_constants: 11 rows
N_PC = 11
R_ACC = R_PC + N_PC  # the metric accumulator: N_METRICS rows
R_Z = R_ACC + N_METRICS  # the law's internal state: NZ_MAX rows
NZ_MAX = 8
R_ZD = R_Z + NZ_MAX  # its rate
R_CP = R_ZD + NZ_MAX  # the law's packed parameters: CP_MAX rows
CP_MAX = 24
N_ROWS = R_CP + CP_MAX

#: The lane kernels' decorator: the project's (cached, numpy error model), plus fused
#: multiply-add (:data:`antiswing._vmath.CONTRACT`), which the scalar kernels never use.
lane_kernel = njit(cache=True, error_model="numpy", nogil=True, fastmath=CONTRACT)

_MEMO: dict = {}
#: The lane copies (branch-free transcendental functions, rows of the work array, inlined)
#: of the kernels a lane runs.
LANE_LAW = (relink(LAW, _MEMO, dict(zip(LAW.py_func.__code__.co_varnames[5:8],
                                        (R_CP, R_Z, R_ZD), strict=True)), BLOCK)
            if LAW is not None else None)
LANE_RK4 = relink(rk4_step_c, _MEMO)
LANE_METRICS = relink(metrics_update, _MEMO, {"acc": R_ACC}, BLOCK, masked=True)
LANE_STOP = relink(stop_reason, _MEMO)


#: Lane loops take lane i and lane i + nl/2 in one iteration: two independent dependency
#: chains side by side, since one lane's period is one long chain (four RK4 stages, each
#: behind a division) and LLVM does not interleave the vector loop by itself.
INTERLEAVE = 2
#: The second lane's offset: a constant, so LLVM knows the two lanes' rows never overlap
#: (an offset nl // 2 known only at run time needs more alias checks than it allows).
HALF = BLOCK // INTERLEAVE


@njit(inline="always", error_model="numpy", fastmath=CONTRACT)
def _law_lane(WK, i, t0, k):
    """The law at kT in lane i (the sampling instant of the scalar loop)."""
    B = BLOCK
    F = LANE_LAW(t0, WK[R_X * B + i], WK[R_XD * B + i], WK[R_TH * B + i], WK[R_THD * B + i],
                 WK, WK, WK, i)
    lv = WK[R_LIVE * B + i] != 0.0
    bad = lv & (not math.isfinite(F))  # never hold a NaN force: the lane stops here
    lv = lv & (not bad)
    WK[R_ST * B + i] = select(bad, float(STATUS_DIVERGED), WK[R_ST * B + i])
    WK[R_RS * B + i] = select(bad, float(REASON_NONFINITE_FORCE), WK[R_RS * B + i])
    WK[R_LIVE * B + i] = select(lv, 1.0, 0.0)
    WK[R_U * B + i] = select(lv, F, WK[R_U * B + i])
    WK[R_ROWS * B + i] = select(lv, float(k + 1), WK[R_ROWS * B + i])


@njit(inline="always", error_model="numpy", fastmath=CONTRACT)
def _step_lane(WK, i, t, t_next, h, max_swing):
    """Feed (t, state, F), one RK4 step, the stop test, in lane i; (1 if it runs on, 1 if
    it stopped at a finite state still to be fed)."""
    B = BLOCK
    lv = WK[R_LIVE * B + i] != 0.0
    x = WK[R_X * B + i]
    xd = WK[R_XD * B + i]
    th = WK[R_TH * B + i]
    thd = WK[R_THD * B + i]
    f = WK[R_U * B + i]
    LANE_METRICS(WK, t, x, xd, th, f, i, lv)
    c = (WK[R_PC * B + i], WK[(R_PC + 1) * B + i], WK[(R_PC + 2) * B + i],
         WK[(R_PC + 3) * B + i], WK[(R_PC + 4) * B + i], WK[(R_PC + 5) * B + i],
         WK[(R_PC + 6) * B + i], WK[(R_PC + 7) * B + i], WK[(R_PC + 8) * B + i],
         WK[(R_PC + 9) * B + i], WK[(R_PC + 10) * B + i])
    x, xd, th, thd = LANE_RK4(x, xd, th, thd, f, c, h)
    r = LANE_STOP(x, xd, th, thd, WK[R_STOP * B + i], max_swing)
    stopping = lv & (r != REASON_NONE)
    # a finite stopping state belongs to the metrics: fed after the step loop (rarely
    # needed, so not a second masked accumulator update in every step)
    feed = stopping & (r != REASON_NONFINITE_STATE)
    WK[R_FEED * B + i] = select(feed, 1.0, 0.0)
    WK[R_X * B + i] = select(lv, x, WK[R_X * B + i])
    WK[R_XD * B + i] = select(lv, xd, WK[R_XD * B + i])
    WK[R_TH * B + i] = select(lv, th, WK[R_TH * B + i])
    WK[R_THD * B + i] = select(lv, thd, WK[R_THD * B + i])
    WK[R_ST * B + i] = select(stopping, float(STATUS_DIVERGED), WK[R_ST * B + i])
    WK[R_RS * B + i] = select(stopping, float(r), WK[R_RS * B + i])
    alive = lv & (not stopping)
    WK[R_LIVE * B + i] = select(alive, 1.0, 0.0)
    return select(alive, 1, 0), select(feed, 1, 0)


@lane_kernel
def run_lane_block(WK, T, substeps, n_periods, max_swing, KP, KR, nl):
    """The ideal sampled loop of this module's law for the ``nl`` (= :data:`BLOCK`) lanes
    of one block.

    Parameters
    ----------
    WK : float64[N_ROWS * BLOCK]
        The block's work array (rows ``R_*``): state, plant constants, the law's
        parameters and internal state, accumulators (initialised by the caller), stop,
        ``R_LIVE`` (0.0: a padding lane, never written); on return the last state, the
        accumulators and (status, reason, rows) as :func:`antiswing.loop.run_sampled_batch`
        gives them.
    T, substeps, n_periods, max_swing
        As :func:`antiswing.loop.run_sampled` (``substeps`` RK4 steps of T/substeps).
    KP, KR : int64[nl, n_k], float64[nl, n_k]
        Kicks per lane (periods past the horizon pad a row).

    Notes
    -----
    The order of events is the scalar ideal loop's: at the start of period k the kicks,
    then the law at the state of kT (a non-finite force stops the lane before the state
    is fed), z += T dz/dt, then ``substeps`` times: feed (t, state, F) to the accumulator,
    one RK4 step, the stop test (a finite stopping state is fed too); at k = n_periods
    only the law and the final point.  A stopped lane computes on, unwritten (masked).
    """
    B = BLOCK
    if nl != BLOCK or WK.shape[0] != N_ROWS * BLOCK:
        raise ValueError("run_lane_block: nl must be BLOCK and WK of N_ROWS * BLOCK")
    n_k = KP.shape[1]
    h = T / substeps
    jk = np.zeros(nl, dtype=np.int64)
    q = nl // INTERLEAVE  # (= HALF; the trip count stays a run-time value, see above)
    for k in range(n_periods + 1):
        t0 = k * T
        last = k == n_periods
        t_end = (k + 1) * T
        if n_k > 0:  # kicks: a short scalar loop, once per period
            for i in range(nl):
                while jk[i] < n_k and KP[i, jk[i]] <= k:
                    WK[R_THD * B + i] += KR[i, jk[i]]
                    jk[i] += 1
        for i in range(q):  # the law at kT, in every lane
            _law_lane(WK, i, t0, k)
            _law_lane(WK, i + HALF, t0, k)
        if last:
            for i in range(nl):
                LANE_METRICS(WK, t0, WK[R_X * B + i], WK[R_XD * B + i], WK[R_TH * B + i],
                             WK[R_U * B + i], i, WK[R_LIVE * B + i] != 0.0)
            break
        for j in range(NZ_MAX):  # forward Euler on the law's state, live lanes only
            for i in range(nl):
                zn = WK[(R_Z + j) * B + i] + T * WK[(R_ZD + j) * B + i]
                WK[(R_Z + j) * B + i] = select(WK[R_LIVE * B + i] != 0.0, zn,
                                               WK[(R_Z + j) * B + i])
        n_live = 0
        for s in range(substeps):
            t = t0 if s == 0 else t0 + s * h
            t_next = t_end if s + 1 >= substeps else t0 + (s + 1) * h
            n_live = 0  # integer sums: a float sum would be an ordered reduction
            n_feed = 0
            for i in range(q):
                a0, f0 = _step_lane(WK, i, t, t_next, h, max_swing)
                a1, f1 = _step_lane(WK, i + HALF, t, t_next, h, max_swing)
                n_live += a0 + a1
                n_feed += f0 + f1
            if n_feed > 0:  # lanes stopped at a finite state: feed it (their last point)
                for i in range(nl):
                    LANE_METRICS(WK, t_next, WK[R_X * B + i], WK[R_XD * B + i],
                                 WK[R_TH * B + i], WK[R_U * B + i], i,
                                 WK[R_FEED * B + i] != 0.0)
                    WK[R_FEED * B + i] = 0.0
            if n_live == 0:
                break
        if n_live == 0:
            break


@parallel_kernel
def run_lanes_batch(WK, T, substeps, n_periods, max_swing, KP, KR):
    """:func:`run_lane_block` over blocks in parallel: ``WK[b]`` is block b's work array,
    ``KP[b]``, ``KR[b]`` its kicks."""
    for b in prange(WK.shape[0]):
        run_lane_block(WK[b], T, substeps, n_periods, max_swing, KP[b], KR[b], BLOCK)


@kernel
def plant_constants_rows(P, out):
    """:func:`antiswing.dynamics.plant_constants` of each row of ``P`` into ``out[:, i]``."""
    for i in range(P.shape[0]):
        c = plant_constants(P[i])
        for j in range(N_PC):
            out[j, i] = c[j]


# --------------------------------------------------------------------------------------
# The Python side: which runs go to the lanes, the structure-of-arrays packing, the call
# --------------------------------------------------------------------------------------

def lane_laws() -> tuple:
    """The controller classes whose law runs in lanes (their kernels are branch-free once
    relinked, and use only sin, cos, tanh and integral pow of libm)."""
    from antiswing.controllers.active import ActiveController
    from antiswing.controllers.adaptive import AdaptiveController
    from antiswing.controllers.pd import PDController
    from antiswing.controllers.smc import SMCController

    return (PDController, AdaptiveController, ActiveController, SMCController)


def lane_eligible(run) -> bool:
    """Whether a :class:`antiswing.engine.PackedRun` runs in lanes: a law of
    :func:`lane_laws`, the ideal loop (no drive, sensor or timing effect, no guard), and for
    the active law an integral exponent in [0, 1024) (what :func:`antiswing._vmath.ipow`
    computes)."""
    from antiswing.controllers.active import C_EXP, ActiveController
    from antiswing.digital import DG_DELAY, DG_JITTER, DG_ON
    from antiswing.guard import GP_ON

    if run.law not in lane_laws():
        return False
    if run.dg[DG_ON] != 0.0 or run.dg[DG_DELAY] != 0.0 or run.dg[DG_JITTER] != 0.0:
        return False
    if run.gp[GP_ON] != 0.0:
        return False
    if run.z0.shape[0] > NZ_MAX or run.cp.shape[0] > CP_MAX:
        return False
    if run.law is ActiveController:
        e = run.cp[C_EXP]
        if not (e == math.floor(e) and 0.0 <= e < 1024.0):
            return False
    return True


def lanes_module(law):
    """The lane module generated for ``law`` (compiled on first use, then cached)."""
    from antiswing.laws import loops_for

    return loops_for(law, source="lanes.py")


def _run_group(runs: list):
    """Run one group of lane-eligible runs (same law and loop shape) in blocks."""
    from antiswing.metrics import metrics_init
    from antiswing.params import P_l

    B = BLOCK
    n = len(runs)
    r0 = runs[0]
    nb = -(-n // B)
    npad = nb * B
    # padding lanes repeat run 0 (valid numbers), start dead and are never read back
    order = list(range(n)) + [0] * (npad - n)
    wk = np.zeros((N_ROWS, npad))
    S0 = np.stack([runs[i].s0 for i in order])
    wk[R_X:R_THD + 1] = S0.T
    wk[R_LIVE] = (np.arange(npad) < n).astype(float)
    wk[R_STOP] = [runs[i].stop for i in order]
    plant_constants_rows(np.stack([runs[i].p for i in order]), wk[R_PC:R_PC + N_PC])
    acc = np.zeros((N_METRICS, npad))
    one = np.zeros(N_METRICS)
    for j, i in enumerate(order):
        metrics_init(one, runs[i].chi, runs[i].x_f, runs[i].p[P_l], runs[i].release,
                     runs[i].quiet, runs[i].sway_band)
        acc[:, j] = one
    wk[R_ACC:R_ACC + N_METRICS] = acc
    nz = r0.z0.shape[0]
    wk[R_Z:R_Z + nz] = np.stack([runs[i].z0 for i in order]).T
    ncp = r0.cp.shape[0]
    wk[R_CP:R_CP + ncp] = np.stack([runs[i].cp for i in order]).T
    # (N_ROWS, npad) -> (nb, N_ROWS * B): each block's rows contiguous
    WK = np.ascontiguousarray(wk.reshape(N_ROWS, nb, B).transpose(1, 0, 2)).reshape(nb, -1)
    n_k = max(r.kick_period.shape[0] for r in runs)
    KP = np.full((npad, n_k), r0.n_periods + 1, dtype=np.int64)
    KR = np.zeros((npad, n_k))
    for j, i in enumerate(order):
        nk = runs[i].kick_period.shape[0]
        KP[j, :nk] = runs[i].kick_period
        KR[j, :nk] = runs[i].kick_rate
    mod = lanes_module(r0.law)
    import numba

    threads = numba.get_num_threads()
    numba.set_num_threads(max(1, min(threads, nb)))
    try:
        mod.run_lanes_batch(WK, r0.T, r0.substeps, r0.n_periods, r0.max_swing,
                            KP.reshape(nb, B, n_k), KR.reshape(nb, B, n_k))
    finally:
        numba.set_num_threads(threads)
    out = WK.reshape(nb, N_ROWS, B).transpose(1, 0, 2).reshape(N_ROWS, npad)[:, :n]
    acc_out = np.ascontiguousarray(out[R_ACC:R_ACC + N_METRICS].T)
    status = np.stack([out[R_ST], out[R_RS], out[R_ROWS]], axis=1).astype(np.int64)
    return acc_out, status


def run_packed_lanes(runs: list) -> tuple[np.ndarray, np.ndarray]:
    """:func:`antiswing.engine.run_packed` with the lane kernel where it applies.

    The runs :func:`lane_eligible` accepts run in lanes, :data:`BLOCK` at a time; the
    others run the scalar batch.  Returns ``(acc, status)``
    in the order of ``runs``, as :func:`~antiswing.engine.run_packed` does; the lane rows
    agree with the scalar ones to the bounds of ``tests/test_lanes.py``, not bit for bit.
    """
    from antiswing.engine import run_packed
    from antiswing.metrics import N_METRICS

    n = len(runs)
    ACC = np.zeros((n, N_METRICS))
    STATUS = np.zeros((n, 3), dtype=np.int64)
    groups: dict[tuple, list[int]] = {}
    scalar: list[int] = []
    for i, r in enumerate(runs):
        if lane_eligible(r):
            groups.setdefault(r.group_key, []).append(i)
        else:
            scalar.append(i)
    for idx in groups.values():
        acc, st = _run_group([runs[i] for i in idx])
        ACC[idx] = acc
        STATUS[idx] = st
    if scalar:
        acc, st = run_packed([runs[i] for i in scalar])
        ACC[scalar] = acc
        STATUS[scalar] = st
    return ACC, STATUS
