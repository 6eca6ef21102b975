"""The lane kernel (antiswing.lanes) pinned to the scalar kernel, and its functions
(antiswing._vmath) pinned to numpy/libm.

Where the bound on lane vs scalar comes from: a lane runs the scalar kernels' own source
(law, RK4, accumulator, stop test) in the same order; sin, cos and tanh (and the active
law's integral pow) are the branch-free ones, <= 2 ulp from libm's (measured below, also
for the lane copies with fused multiply-add; ipow <= e half-ulps), and a fused a * b + c
rounds once where the scalar rounds twice (<= 1/2 ulp of the product's term).  So every
RK4 stage differs by a few ulp of its terms, and
two trajectories of a contracting closed loop that differ by c eps per step stay within
N c eps of each other: N = 15,000 periods x 4 stages, c ~ 10 ulp, eps = 2.2e-16 gives
~1.3e-10 relative.  The tests allow RTOL = 1e-9 (8x that) plus an absolute floor, on the
states and every continuous metric of the accumulator.  The time metrics (arrival,
settling, first crossing, counts) are sampling instants: equal unless the trajectory
grazes a threshold within that bound, which these designs do not.  A run that touches the
rail barrier of (11) (the adaptive law with almost no static friction) is ill-conditioned:
1-ulp changes grow to per-cent (docs/PERFORMANCE.md, "Lanes"); those designs are not used
here, the bound does not hold for them, and the documentation says so.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numba
import numpy as np
import pytest

from antiswing import _math, _vmath, lanes
from antiswing.campaign import _tasks, build_spec, make_design, pack_chunk
from antiswing.engine import run_packed
from antiswing.metrics import (
    M_ARRIVAL,
    M_COUNT,
    M_FINAL_T,
    M_FIRST_CROSS,
    M_P_SETTLE,
    M_SETTLE,
    M_SWAY_SETTLE,
    M_T_PREV,
    M_VIOLATED,
    N_METRICS,
)
from antiswing.status import (
    REASON_HARD_STOP,
    REASON_NONFINITE_FORCE,
    REASON_NONFINITE_STATE,
    REASON_SWING_LIMIT,
)

RTOL = 1e-9
ATOL = 1e-12
#: slots holding sampling instants or counts: equal, not close
EXACT_SLOTS = (M_COUNT, M_T_PREV, M_FINAL_T, M_ARRIVAL, M_SETTLE, M_P_SETTLE,
               M_FIRST_CROSS, M_SWAY_SETTLE, M_VIOLATED)
VARY = ["plant.payload_mass=0.5:3", "plant.rope_length=0.4:1.5", "friction.static=2:5"]
VARY_KEYS = tuple(v.split("=")[0] for v in VARY)


@numba.njit
def _apply(f, xs, out):
    for i in range(xs.shape[0]):
        out[i] = f(xs[i])


def _ulps(a, ref):
    return np.abs(a - ref) / np.spacing(np.maximum(np.abs(ref), np.finfo(float).tiny))


def _vals(f, xs):
    out = np.empty_like(xs)
    _apply(f, xs, out)
    return out


# ----------------------------------------------------------------- the functions

def test_sin_cos_within_stated_ulp_of_numpy_on_dense_grids():
    # the ranges that occur (angles of a few rad, RK4 stage angles) and far beyond them
    xs = np.concatenate([np.linspace(-10.0, 10.0, 1_000_001),
                         np.linspace(-2.0 ** 20, 2.0 ** 20, 2_000_001),
                         np.logspace(-300, 0.5, 20_000), -np.logspace(-300, 0.5, 20_000),
                         [0.0, math.pi / 4, math.pi / 2, math.pi, 1e-8]])
    memo: dict = {}
    fused = _vmath.relink(_vmath.sin, memo), _vmath.relink(_vmath.cos, memo)
    for f, ref in ((_vmath.sin, np.sin), (_vmath.cos, np.cos), (fused[0], np.sin),
                   (fused[1], np.cos)):
        got, want = _vals(f, xs), ref(xs)
        err = np.abs(got - want)
        # relative: <= SIN_COS_ULP ulp; near a zero (sin(pi) = 1.2e-16) the reduction's
        # absolute error |x| 2^-99 (pi/2 in three parts, ~100 bits) is what is left
        bound = _vmath.SIN_COS_ULP * np.spacing(np.abs(want)) + np.abs(xs) * 2.0 ** -99
        assert (err <= bound).all(), (f, xs[np.argmax(err - bound)])
        far = np.abs(want) > 1e-6  # away from the zeros: the ulp bound alone
        assert _ulps(got[far], want[far]).max() <= _vmath.SIN_COS_ULP


def test_tanh_within_stated_ulp_and_equal_to_the_scalar_cephes_below_0625():
    xs = np.concatenate([np.linspace(-25, 25, 1_000_001), np.logspace(-300, 1.4, 5_000),
                         -np.logspace(-300, 1.4, 5_000),
                         [0.625, np.nextafter(0.625, 0), 19.06, 22.0, 400.0, 1e308]])
    v = _vals(_vmath.tanh, xs)
    assert _ulps(v, np.tanh(xs)).max() <= _vmath.TANH_ULP
    fused = _vals(_vmath.relink(_vmath.tanh, {}), xs)  # the lane copy (fused multiply-add)
    assert _ulps(fused, np.tanh(xs)).max() <= _vmath.TANH_ULP
    small = np.abs(xs) < 0.625
    scalar = np.array([_math.tanh(x) for x in xs[small][::50]])
    assert np.array_equal(v[small][::50], scalar)  # the same rational function, bit for bit
    # beyond 22 both are exactly +-1 (the exp argument clamp changes nothing)
    big = np.abs(xs) >= 22.0
    assert np.array_equal(v[big], np.sign(xs[big]))


def test_special_values():
    nan, inf = float("nan"), float("inf")
    assert _vmath.tanh(inf) == 1.0 and _vmath.tanh(-inf) == -1.0
    assert math.isnan(_vmath.tanh(nan))
    for f in (_vmath.sin, _vmath.cos):
        assert math.isnan(f(nan)) and math.isnan(f(inf)) and math.isnan(f(-inf))
        assert math.isnan(f(2.0 ** 53))  # documented: beyond the reduction's range
    assert _vmath.sin(0.0) == 0.0 and _vmath.cos(0.0) == 1.0


def test_ipow_error_grows_at_most_like_the_exponent():
    rng = np.random.default_rng(5)
    bases = np.concatenate([rng.uniform(-1.3, 1.3, 300), [0.0, 1.0, -1.0, 0.5]])
    for e in [0.0, 1.0, 2.0, 3.0, 81.0, 201.0, 1001.0]:
        for a in bases:
            got = _vmath.ipow(a, e)
            ref = math.pow(a, e)
            if ref == 0.0 or not math.isfinite(ref):
                assert got == ref
                continue
            # e multiplications/squarings, each <= 1/2 ulp, the error doubling per squaring:
            # <= (e + 1) half-ulps, and libm's pow itself <= 1 ulp
            bound = (e + 3.0) * 2.0 ** -53 * abs(ref) + 1e-300
            assert abs(got - ref) <= bound, (a, e, got, ref)


def test_lane_copy_refuses_an_array_used_other_than_by_index():
    from antiswing._jit import kernel

    @kernel
    def uses_len(t, x, xdot, theta, thetadot, cp, z, zdot):
        return float(len(cp))

    @kernel
    def uses_shape(t, x, xdot, theta, thetadot, cp, z, zdot):
        return float(cp.shape[0])

    rows = {"cp": 0, "z": 1, "zdot": 2}
    with pytest.raises(ValueError, match="uses_len: array passed to len"):
        _vmath.relink(uses_len, {}, rows, 16)
    with pytest.raises(ValueError, match="uses_shape: 'cp' used other than as cp\\[index\\]"):
        _vmath.relink(uses_shape, {}, rows, 16)


# ----------------------------------------------------------------- lanes vs scalar

def _runs(controllers: str, n: int, t_final: float, vary=VARY, seed=7):
    spec = build_spec("exp1", n=n, controllers=controllers, vary=vary, t_final=t_final,
                      seed=seed)
    return pack_chunk(_tasks(spec, make_design(spec), n, [0])[0])


def _assert_close(acc_s, acc_l, st_s, st_l):
    assert np.array_equal(st_s, st_l)
    assert acc_s.shape == acc_l.shape == (st_s.shape[0], N_METRICS)
    for j in range(N_METRICS):
        a, b = acc_s[:, j], acc_l[:, j]
        if j in EXACT_SLOTS:
            assert np.array_equal(a, b, equal_nan=True), j
        else:
            fin = np.isfinite(a)
            assert np.array_equal(fin, np.isfinite(b)), j
            assert np.array_equal(a[~fin], b[~fin], equal_nan=True), j  # the same inf/NaN
            scale = max(1.0, np.abs(a[fin]).max(initial=0.0))
            np.testing.assert_allclose(b[fin], a[fin], rtol=RTOL, atol=ATOL * scale,
                                       err_msg=f"slot {j}")


@pytest.mark.parametrize("law", ["pd", "adaptive", "active", "smc"])
def test_every_law_in_lanes_matches_the_scalar_kernel(law):
    runs = _runs(law, 37, 15.0)  # 37: not a multiple of the block (3 blocks, 11 padding)
    assert all(lanes.lane_eligible(r) for r in runs)
    acc_s, st_s = run_packed(runs)
    acc_l, st_l = lanes.run_packed_lanes(runs)
    _assert_close(acc_s, acc_l, st_s, st_l)
    assert (st_s[:, 2] == runs[0].n_periods + 1).all()  # these run to the end


def test_early_stops_masked_in_one_block_with_runs_that_go_on():
    base = _runs("pd,adaptive", 11, 6.0)
    runs = []
    for i, r in enumerate(base):
        kind = i % 5
        if kind == 1:  # the hard stop, reached while the trolley travels to x_f
            r = replace(r, stop=0.1)
        elif kind == 2:  # a kick too large: the swing limit
            r = replace(r, kick_period=np.array([700], dtype=np.int64),
                        kick_rate=np.array([40.0]))
        elif kind == 3:  # a non-finite gain: the force at the first instant
            cp = r.cp.copy()
            cp[0] = np.nan
            r = replace(r, cp=cp)
        elif kind == 4 and i % 2 == 0:  # PD (even rows): a state that overflows
            s0 = r.s0.copy()
            s0[1] = 1e300
            r = replace(r, s0=s0)
        runs.append(r)
    acc_s, st_s = run_packed(runs)
    acc_l, st_l = lanes.run_packed_lanes(runs)
    reasons = set(st_s[:, 1].tolist())
    assert {REASON_HARD_STOP, REASON_SWING_LIMIT, REASON_NONFINITE_FORCE,
            REASON_NONFINITE_STATE} <= reasons
    assert (st_s[:, 2] == runs[0].n_periods + 1).any()  # and some run to the end
    _assert_close(acc_s, acc_l, st_s, st_l)


def test_ineligible_runs_go_to_the_scalar_batch_bit_for_bit():
    from antiswing.digital import DG_ON

    runs = _runs("pd", 5, 1.0)
    dg = runs[2].dg.copy()
    dg[DG_ON] = 1.0  # a digital loop (all effects zero): not a lane run
    dig = runs[2] = replace(runs[2], dg=dg)
    assert not lanes.lane_eligible(dig)
    acc_s, st_s = run_packed(runs)
    acc_l, st_l = lanes.run_packed_lanes(runs)
    assert np.array_equal(acc_s[2], acc_l[2], equal_nan=True)
    _assert_close(acc_s, acc_l, st_s, st_l)


def test_campaign_rows_through_lanes_match_the_scalar_rows(tmp_path, monkeypatch):
    import antiswing.campaign as campaign

    spec = build_spec("exp1", n=21, controllers="adaptive,active,smc", vary=VARY,
                      t_final=4.0, seed=11)
    monkeypatch.setattr(campaign, "LANE_KERNEL", False)
    ref = campaign.run_campaign(spec, tmp_path / "scalar", progress=False, figures=False)
    monkeypatch.setattr(campaign, "LANE_KERNEL", True)
    got = campaign.run_campaign(spec, tmp_path / "lanes", progress=False, figures=False)
    a, b = ref.table.to_pydict(), got.table.to_pydict()
    assert a.keys() == b.keys() and len(a["controller"]) == 63
    for key, col in a.items():
        other = b[key]
        if key.endswith("_time") or key in ("sample", "controller", "seed", "status",
                                            "reason", "instants", "violated", *VARY_KEYS):
            assert col == other, key  # labels, codes and sampling instants: equal
            continue
        for u, v in zip(col, other, strict=True):
            if isinstance(u, float) and isinstance(v, float) and math.isfinite(u):
                assert abs(u - v) <= RTOL * abs(u) + 1e-9 * max(1.0, abs(u)), (key, u, v)
            else:
                assert u == v or (u != u and v != v), (key, u, v)
