"""The physical limit of the sampled loop, estimated, and how close the kernel is to it.

Three parts, all measured in one run of this script:

1. **Operation census.**  One whole ``exp1`` adaptive run is replayed through the *Python
   twins* (``py_func``) of the very kernels the compiled loop runs (no copy of any
   equation here): every module-level numba kernel of ``antiswing`` is swapped for its
   ``py_func`` and ``math`` / ``numpy`` for thin proxies, and the inputs are floats that
   count every operation done on them (add/sub, mul, div, abs/neg, compare, sin, cos,
   tanh, pow, ...), per kernel.  The replay must reproduce the compiled run's metric
   accumulator bit for bit, which checks that it executed the same arithmetic.  Each
   counted float also carries its *ready time* under a latency model (inputs ready at 0,
   result = latest input + latency of the op, the latency of sin/cos/tanh taken at the
   magnitude of the actual argument), so the replay also gives the critical path of the
   whole run: the time it would take on a machine with unlimited execution units whose
   every operation costs what it costs here.  Operations whose inputs do not depend on the
   run's state (``d/l``, ``kappa/(1+kappa)``, ...) are counted apart: a compiler may hoist
   them, and they are off the critical path anyway.

2. **Microbenchmarks** (numba, the same compiler the kernels use): latency of a dependent
   chain of each operation, throughput of independent ones, scalar (a subprocess with
   numba's loop vectoriser off) and SIMD (the vectoriser on; numpy's ufuncs; a vectorisable
   polynomial sin/cos as a stand-in for a SIMD math library, accuracy checked).

3. **Bounds.**  Scalar latency bound of one run (the critical path), scalar throughput
   bound, and, for a batch on all cores, the throughput bound with one sample per lane of a
   SIMD register; each compared with the measured kernel (single run: ``run_sampled``;
   batch: ``run_packed`` over ``--batch`` samples), as the fraction bound/measured.  What-if
   rows recompute the critical path with a cheaper tanh (``1 - 2/(exp(2u)+1)``, measured),
   with tanh free, with sin/cos free and with all transcendentals free.

Run: ``python bench/bench_limit.py [--batch 64] [--json out.json]`` (about 30 s).
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import os
import subprocess
import sys
import time
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
from numba import njit

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_single import direct_kernel_call, machine_info, stats  # noqa: E402

# ---------------------------------------------------------------------------------------
# 2. microbenchmarks
# ---------------------------------------------------------------------------------------
#: Representative magnitudes for the argument-dependent latency of the libm functions,
#: and the bins they stand for: (upper end of |argument| bin, magnitude measured).  The
#: bin edges are glibc's code-path switches (tanh: 1 and 22; sin/cos: 0.855 and 2.43).
BINS = {
    "tanh": ((0.1, 0.05), (1.0, 0.5), (22.0, 5.0), (math.inf, 30.0)),
    "sin": ((0.126, 0.05), (0.855, 0.5), (2.426, 1.5), (math.inf, 10.0)),
    "cos": ((0.126, 0.05), (0.855, 0.5), (2.426, 1.5), (math.inf, 10.0)),
    "exp": ((math.inf, 0.5),),
    "sqrt": ((math.inf, 0.5),),
    "pow": ((math.inf, 0.9),),  # (x/chi)^(2N+1) of the active law, x/chi ~ 0.9
}
CHAIN_N = 400_000


@njit(cache=False)
def _lat_base(n, b, c):
    x = b
    for _ in range(n):
        x = b + c * x
    return x


@njit(cache=False)
def _lat_sin(n, b, c):
    x = b
    for _ in range(n):
        x = b + c * math.sin(x)
    return x


@njit(cache=False)
def _lat_cos(n, b, c):
    x = b
    for _ in range(n):
        x = b + c * math.cos(x)
    return x


@njit(cache=False)
def _lat_tanh(n, b, c):
    x = b
    for _ in range(n):
        x = b + c * math.tanh(x)
    return x


@njit(cache=False)
def _lat_tanh_exp(n, b, c):
    # the cheaper tanh of the what-if: 1 - 2/(exp(2u)+1) (no cancellation guard)
    x = b
    for _ in range(n):
        x = b + c * (1.0 - 2.0 / (math.exp(2.0 * x) + 1.0))
    return x


@njit(cache=False)
def _lat_exp(n, b, c):
    x = b
    for _ in range(n):
        x = b + c * math.exp(x)
    return x


@njit(cache=False)
def _lat_sqrt(n, b, c):
    x = b
    for _ in range(n):
        x = b + c * math.sqrt(x)
    return x


@njit(cache=False)
def _lat_pow(n, b, c):
    x = b
    for _ in range(n):
        x = b + c * math.pow(x, 81.0)
    return x


@njit(cache=False)
def _lat_add(n, x):
    for _ in range(n):
        x = x + 1e-9
    return x


@njit(cache=False)
def _lat_mul(n, x):
    for _ in range(n):
        x = x * 1.0000000001
    return x


@njit(cache=False)
def _lat_div(n, x):
    for _ in range(n):
        x = 1.5 / x
    return x


@njit(cache=False)
def _lat_abs(n, x):
    for _ in range(n):
        x = 0.5 - abs(x)
    return x


@njit(cache=False, fastmath={"contract"})
def _lat_fma(n, x):
    for _ in range(n):
        x = x * 0.9999999 + 1e-9
    return x


def _best(fn, *args, reps=7):
    fn(10, *args)
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn(CHAIN_N, *args)
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)) / CHAIN_N * 1e9  # ns per iteration


def measure_latency() -> dict:
    """ns of one operation on the critical path (dependent chain), per op (and magnitude)."""
    lat = {}
    lat["add"] = _best(_lat_add, 1.0)
    lat["mul"] = _best(_lat_mul, 1.0)
    lat["div"] = _best(_lat_div, 1.2)
    lat["abs"] = max(_best(_lat_abs, 0.3) - lat["add"], 0.0)
    lat["fma"] = _best(_lat_fma, 1.0)
    funcs = {"sin": _lat_sin, "cos": _lat_cos, "tanh": _lat_tanh, "exp": _lat_exp,
             "sqrt": _lat_sqrt, "pow": _lat_pow, "tanh_exp": _lat_tanh_exp}
    for name, fn in funcs.items():
        bins = BINS["tanh" if name == "tanh_exp" else name]
        per = {}
        for _, mag in bins:
            c = 1e-3 * mag if name != "pow" else 1e-3
            base = _best(_lat_base, mag, c)
            per[mag] = max(_best(fn, mag, c) - base, 0.0)
        lat[name] = per
    return lat


REPS_THR = 200
N_THR = 1024


@njit(cache=False)
def _thr_add(a, o, reps):
    for _ in range(reps):
        for i in range(a.size):
            v = a[i]
            v = v + 1.1
            v = v + 1.2
            v = v + 1.3
            v = v + 1.4
            v = v + 1.5
            v = v + 1.6
            v = v + 1.7
            v = v + 1.8
            o[i] = v


@njit(cache=False)
def _thr_mul(a, o, reps):
    for _ in range(reps):
        for i in range(a.size):
            v = a[i]
            v = v * 1.1
            v = v * 0.9
            v = v * 1.2
            v = v * 0.8
            v = v * 1.3
            v = v * 0.7
            v = v * 1.4
            v = v * 0.6
            o[i] = v


@njit(cache=False)
def _thr_div(a, o, reps):
    for _ in range(reps):
        for i in range(a.size):
            v = a[i]
            v = 1.1 / v
            v = 1.2 / v
            v = 1.3 / v
            v = 1.4 / v
            v = 1.5 / v
            v = 1.6 / v
            v = 1.7 / v
            v = 1.8 / v
            o[i] = v


@njit(cache=False, fastmath={"contract"})
def _thr_fma(a, o, reps):
    for _ in range(reps):
        for i in range(a.size):
            v = a[i]
            v = v * 0.9 + 0.1
            v = v * 0.8 + 0.2
            v = v * 0.7 + 0.3
            v = v * 0.6 + 0.4
            v = v * 0.9 + 0.1
            v = v * 0.8 + 0.2
            v = v * 0.7 + 0.3
            v = v * 0.6 + 0.4
            o[i] = v


@njit(cache=False)
def _thr_sin(a, o, reps):
    for _ in range(reps):
        for i in range(a.size):
            o[i] = math.sin(a[i])


@njit(cache=False)
def _thr_cos(a, o, reps):
    for _ in range(reps):
        for i in range(a.size):
            o[i] = math.cos(a[i])


@njit(cache=False)
def _thr_tanh(a, o, reps):
    for _ in range(reps):
        for i in range(a.size):
            o[i] = math.tanh(a[i])


#: Taylor coefficients 1/n! for the vectorisable polynomial sin/cos on |x| <= pi/2
#: (truncation < 2e-18 there; |theta| >= max_swing_deg <= 90 deg stops a run anyway).
_S = tuple((-1) ** k / math.factorial(2 * k + 1) for k in range(11))
_C = tuple((-1) ** k / math.factorial(2 * k) for k in range(11))


@njit(cache=False)
def _poly_sincos(a, s_out, c_out, reps):
    s0, s1, s2, s3, s4, s5, s6, s7, s8, s9, s10 = _S
    c0, c1, c2, c3, c4, c5, c6, c7, c8, c9, c10 = _C
    for _ in range(reps):
        for i in range(a.size):
            x = a[i]
            x2 = x * x
            ps = s10
            ps = ps * x2 + s9
            ps = ps * x2 + s8
            ps = ps * x2 + s7
            ps = ps * x2 + s6
            ps = ps * x2 + s5
            ps = ps * x2 + s4
            ps = ps * x2 + s3
            ps = ps * x2 + s2
            ps = ps * x2 + s1
            ps = ps * x2 + s0
            pc = c10
            pc = pc * x2 + c9
            pc = pc * x2 + c8
            pc = pc * x2 + c7
            pc = pc * x2 + c6
            pc = pc * x2 + c5
            pc = pc * x2 + c4
            pc = pc * x2 + c3
            pc = pc * x2 + c2
            pc = pc * x2 + c1
            pc = pc * x2 + c0
            s_out[i] = x * ps
            c_out[i] = pc


def _time_loop(fn, *arrays, per_elem_ops=1):
    fn(*arrays, 1)
    ts = []
    for _ in range(7):
        t0 = time.perf_counter()
        fn(*arrays, REPS_THR)
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)) / (REPS_THR * arrays[0].size * per_elem_ops) * 1e9


def measure_throughput_numba() -> dict:
    """ns per independent operation (per lane when vectorised) from numba loops."""
    rng = np.random.default_rng(1)
    a = rng.uniform(0.5, 1.5, N_THR)
    o = np.empty_like(a)
    out = {"add": _time_loop(_thr_add, a, o, per_elem_ops=8),
           "mul": _time_loop(_thr_mul, a, o, per_elem_ops=8),
           "div": _time_loop(_thr_div, a, o, per_elem_ops=8),
           "fma": _time_loop(_thr_fma, a, o, per_elem_ops=8)}
    for name, fn in (("sin", _thr_sin), ("cos", _thr_cos), ("tanh", _thr_tanh)):
        per = {}
        for _, mag in BINS[name]:
            per[mag] = _time_loop(fn, rng.uniform(0.9 * mag, 1.1 * mag, N_THR), o)
        out[name] = per
    th = rng.uniform(-math.pi / 2, math.pi / 2, N_THR)
    s, c = np.empty_like(th), np.empty_like(th)
    out["poly_sincos"] = _time_loop(_poly_sincos, th, s, c)  # both, per element
    return out


def poly_sincos_error() -> float:
    th = np.random.default_rng(2).uniform(-math.pi / 2, math.pi / 2, 200_000)
    s, c = np.empty_like(th), np.empty_like(th)
    _poly_sincos(th, s, c, 1)
    return float(max(np.max(np.abs(s - np.sin(th))), np.max(np.abs(c - np.cos(th)))))


def measure_throughput_numpy() -> dict:
    """ns per element of numpy ufuncs on L2-resident arrays (numpy's own SIMD kernels)."""
    rng = np.random.default_rng(3)
    n = 16384
    out = {}

    def t(f, *args):
        o = np.empty(n)
        f(*args, out=o)
        ts = []
        for _ in range(31):
            t0 = time.perf_counter()
            f(*args, out=o)
            ts.append(time.perf_counter() - t0)
        return float(np.median(ts)) / n * 1e9

    a = rng.uniform(0.5, 1.5, n)
    b = rng.uniform(0.5, 1.5, n)
    out["add"] = t(np.add, a, b)
    out["mul"] = t(np.multiply, a, b)
    out["div"] = t(np.divide, a, b)
    for name, f in (("sin", np.sin), ("cos", np.cos), ("tanh", np.tanh)):
        out[name] = {mag: t(f, rng.uniform(0.9 * mag, 1.1 * mag, n)) for _, mag in BINS[name]}
    return out


def scalar_throughput_subprocess() -> dict | None:
    """The numba throughput loops again in a subprocess with the loop vectoriser off."""
    env = {**os.environ, "NUMBA_LOOP_VECTORIZE": "0", "NUMBA_SLP_VECTORIZE": "0"}
    proc = subprocess.run([sys.executable, __file__, "--_scalar-throughput"], env=env,
                          capture_output=True, text=True)
    if proc.returncode != 0:
        print(f"warning: scalar throughput subprocess failed: {proc.stderr[-300:]}",
              file=sys.stderr)
        return None
    return _floatkeys(json.loads(proc.stdout.strip().splitlines()[-1]))


def _floatkeys(d):
    """JSON turns the magnitude keys into strings; turn them back."""
    out = {}
    for k, v in d.items():
        out[k] = {float(m): x for m, x in v.items()} if isinstance(v, dict) else v
    return out


def bin_of(name, arg) -> float:
    """The magnitude measured for the bin that |arg| falls in (see BINS)."""
    a = abs(float(arg))
    bins = BINS["tanh" if name == "tanh_exp" else name]
    for upper, mag in bins:
        if a < upper:
            return mag
    return bins[-1][1]


def pick(table, name, arg):
    """Value of ``table[name]`` for an argument of magnitude |arg| (binned as in BINS)."""
    v = table[name]
    return v[bin_of(name, arg)] if isinstance(v, dict) else v


# ---------------------------------------------------------------------------------------
# 1. the operation census and the critical path, by replaying the kernels' Python twins
# ---------------------------------------------------------------------------------------
#: Latency models carried side by side: the measured one, then the what-ifs:
#: libm's tanh replaced by 1 - 2/(exp(2u)+1); any tanh free (libm's, or everything done
#: inside a kernel named ``tanh``); sin and cos free; every libm transcendental free.
MODELS = ("measured", "tanh_exp", "tanh_free", "sincos_free", "transc_free")
_TANH_FREE = MODELS.index("tanh_free")


class _Trace:
    """State of one replay: counts per (kernel, op, state-dependent) and latency tables."""

    def __init__(self, lat: dict):
        self.lat = lat
        self.counts: Counter = Counter()
        self.calls: Counter = Counter()
        self.stack = ["run_sampled"]
        self.bins: dict = defaultdict(Counter)  # transcendental calls by argument bin
        zero = (0.0,) * len(MODELS)
        self.zero = zero
        # fixed latencies per model for the arithmetic
        self.fixed = {op: (lat[op],) * len(MODELS) for op in ("add", "mul", "div", "abs")}
        self.fixed["cmp"] = zero  # a compare feeds a (predicted) branch, not the data path
        self.fixed["cls"] = zero

    def trans(self, name, arg):
        m = pick(self.lat, name, arg)
        if name == "tanh":
            return (m, pick(self.lat, "tanh_exp", arg), 0.0, m, 0.0)
        if name in ("sin", "cos"):
            return (m, m, m, 0.0, 0.0)
        return (m, m, m, m, 0.0)


_T: _Trace | None = None


class Tf(float):
    """A float that counts the operations done on it and knows when it would be ready."""

    __slots__ = ("r", "d")

    __hash__ = float.__hash__


def _mk(v, r, d):
    o = float.__new__(Tf, v)
    o.r = r
    o.d = d
    return o


def lift(v, dep=False):
    return _mk(float(v), _T.zero if _T else (0.0,) * len(MODELS), dep)


def _count(op, d):
    _T.counts[(_T.stack[-1], op, d)] += 1


def _combine(op, v, *xs, lat=None):
    rs = [x.r for x in xs if isinstance(x, Tf)]
    d = any(x.d for x in xs if isinstance(x, Tf))
    base = rs[0] if len(rs) == 1 else tuple(map(max, *rs)) if rs else _T.zero
    lat = lat if lat is not None else _T.fixed[op]
    if "tanh" in _T.stack:  # inside the package's own tanh kernel
        lat = tuple(0.0 if i == _TANH_FREE else x for i, x in enumerate(lat))
    _count(op, d)
    return _mk(v, tuple(a + b for a, b in zip(base, lat, strict=True)), d)


def _real(x):
    return isinstance(x, (float, int, np.floating, np.integer))


def _binop(op, f, reflected=False):
    def method(a, b):
        if not _real(b):
            return NotImplemented
        v = f(float(b), float(a)) if reflected else f(float(a), float(b))
        return _combine(op, v, a, b)
    return method


def _cmpop(f):
    def method(a, b):
        if not _real(b):
            return NotImplemented
        _count("cmp", a.d or (isinstance(b, Tf) and b.d))
        return f(float(a), float(b))
    return method


def _pow(a, b, reflected=False):
    if not _real(b):
        return NotImplemented
    base, ex = (b, a) if reflected else (a, b)
    v = float(base) ** float(ex)
    if float(ex) == 2.0:
        return _combine("mul", v, base, ex)
    return _combine("pow", v, base, ex, lat=_T.trans("pow", base))


Tf.__add__ = _binop("add", lambda a, b: a + b)
Tf.__radd__ = _binop("add", lambda a, b: a + b, True)
Tf.__sub__ = _binop("add", lambda a, b: a - b)
Tf.__rsub__ = _binop("add", lambda a, b: a - b, True)
Tf.__mul__ = _binop("mul", lambda a, b: a * b)
Tf.__rmul__ = _binop("mul", lambda a, b: a * b, True)
Tf.__truediv__ = _binop("div", lambda a, b: a / b)
Tf.__rtruediv__ = _binop("div", lambda a, b: a / b, True)
Tf.__mod__ = _binop("div", lambda a, b: a % b)
Tf.__floordiv__ = _binop("div", lambda a, b: a // b)
Tf.__pow__ = lambda a, b: _pow(a, b)
Tf.__rpow__ = lambda a, b: _pow(a, b, True)
Tf.__neg__ = lambda a: _combine("abs", -float(a), a)
Tf.__abs__ = lambda a: _combine("abs", abs(float(a)), a)
Tf.__pos__ = lambda a: a
Tf.__lt__ = _cmpop(lambda a, b: a < b)
Tf.__le__ = _cmpop(lambda a, b: a <= b)
Tf.__gt__ = _cmpop(lambda a, b: a > b)
Tf.__ge__ = _cmpop(lambda a, b: a >= b)
Tf.__eq__ = _cmpop(lambda a, b: a == b)
Tf.__ne__ = _cmpop(lambda a, b: a != b)


class _MathProxy:
    """``math`` with the transcendental functions counted and timed."""

    def __getattr__(self, name):
        return getattr(math, name)

    @staticmethod
    def _unary(name, x, f):
        v = f(float(x))
        if isinstance(x, Tf) and x.d:
            _T.bins[name][bin_of(name, x)] += 1
        return _combine(name, v, x, lat=_T.trans(name, x))

    def sin(self, x):
        return self._unary("sin", x, math.sin)

    def cos(self, x):
        return self._unary("cos", x, math.cos)

    def tanh(self, x):
        return self._unary("tanh", x, math.tanh)

    def exp(self, x):
        return self._unary("exp", x, math.exp)

    def sqrt(self, x):
        return self._unary("sqrt", x, math.sqrt)

    def pow(self, x, y):
        return _pow(x, y) if isinstance(x, Tf) else _pow(lift(x), y)

    def fabs(self, x):
        return abs(x) if isinstance(x, Tf) else math.fabs(x)

    def isfinite(self, x):
        if isinstance(x, Tf):
            _count("cls", x.d)
        return math.isfinite(x)

    def isnan(self, x):
        if isinstance(x, Tf):
            _count("cls", x.d)
        return math.isnan(x)

    def isinf(self, x):
        if isinstance(x, Tf):
            _count("cls", x.d)
        return math.isinf(x)


class _NumpyProxy:
    """``numpy`` whose float array constructors make object arrays of counted zeros."""

    def __getattr__(self, name):
        return getattr(np, name)

    @staticmethod
    def _arr(shape, dtype, fill):
        if dtype is not None and not np.issubdtype(np.dtype(dtype), np.floating):
            return np.full(shape, fill, dtype=dtype)
        a = np.empty(shape, dtype=object)
        for idx in np.ndindex(a.shape):
            a[idx] = lift(fill)
        return a

    def zeros(self, shape, dtype=None):
        return self._arr(shape, dtype, 0.0)

    def empty(self, shape, dtype=None):
        return self._arr(shape, dtype, 0.0)

    def ones(self, shape, dtype=None):
        return self._arr(shape, dtype, 1.0)


def _traced_array(a, dep=False):
    out = np.empty(a.shape, dtype=object)
    for idx in np.ndindex(a.shape):
        out[idx] = lift(a[idx], dep)
    return out


class _PyTwins:
    """Context: every numba kernel global of antiswing's modules -> a counting wrapper of
    its ``py_func``; ``math`` and ``numpy`` -> the proxies.  Restored on exit."""

    def __enter__(self):
        from numba.core.dispatcher import Dispatcher

        self.saved = []
        mproxy, nproxy = _MathProxy(), _NumpyProxy()
        mods = [m for n, m in list(sys.modules.items())
                if (n == "antiswing" or n.startswith("antiswing.")) and m is not None]
        for mod in mods:
            for name, val in list(vars(mod).items()):
                if isinstance(val, Dispatcher):
                    new = _wrap(val.py_func)
                elif val is math:
                    new = mproxy
                elif val is np:
                    new = nproxy
                else:
                    continue
                self.saved.append((mod, name, val))
                setattr(mod, name, new)
        return self

    def __exit__(self, *exc):
        for mod, name, val in reversed(self.saved):
            setattr(mod, name, val)


def _wrap(fn):
    name = fn.__name__

    def wrapper(*args):
        _T.calls[name] += 1
        _T.stack.append(name)
        try:
            return fn(*args)
        finally:
            _T.stack.pop()
    wrapper.py_func = fn
    return wrapper


def census(lat: dict, t_final: float | None = None) -> dict:
    """Replay one exp1 adaptive run through the Python twins; counts and critical path."""
    global _T
    import inspect

    import antiswing as asw
    from antiswing import engine
    from antiswing.metrics import N_METRICS, metrics_init
    from antiswing.params import P_l

    overrides = {"simulation.t_final": t_final} if t_final else None
    sc = asw.load_scenario("exp1", overrides)
    ctrl = sc.make_controller("adaptive")
    pr = engine.pack_run(ctrl, sc.plant, sc.friction, sc.rail, sc.initial, sc.simulation,
                         sc.disturbance)
    # the compiled run, for the bit-for-bit check
    acc_c = np.zeros(N_METRICS)
    direct_kernel_call(pr, False, acc_c)()
    # the replay
    _T = _Trace(lat)
    # the one loop's Python twin, with the fixed rope's Nones (as loop.run_sampled passes)
    run_crane = pr.law.loops().run_crane
    names = list(inspect.signature(run_crane.py_func).parameters)
    acc0 = np.zeros(N_METRICS)
    metrics_init(acc0, pr.chi, pr.x_f, pr.p[P_l], pr.release, pr.quiet,
                     pr.sway_band)
    floats = {"p", "cp", "dg", "gp"}
    args = []
    for n in names:
        if n == "z":
            args.append(_traced_array(pr.z0))
        elif n == "s0":
            args.append(_traced_array(pr.s0, dep=True))
        elif n == "acc":
            acc_t = _traced_array(acc0)
            args.append(acc_t)
        elif n in floats:
            args.append(_traced_array(getattr(pr, n)))
        elif n in ("T", "stop", "max_swing"):
            args.append(lift(getattr(pr, n)))
        elif n == "rng":
            args.append(pr.rng.copy())
        elif n == "record":
            args.append(False)
        elif n in ("ph", "hc", "hp", "dgh", "h_out", "ew"):
            args.append(None)  # no hoist, not the external mode
        elif n == "rope_slot":
            args.append(-1)
        elif n.endswith("_out"):
            args.append(np.zeros((1, 16)) if n != "t_out" and n != "f_out" else np.zeros(1))
        elif hasattr(pr, n):
            args.append(getattr(pr, n))
        else:
            raise LookupError(f"run_crane has a parameter this bench cannot fill: {n}")
    t0 = time.perf_counter()
    with _PyTwins():
        status = run_crane.py_func(*args)
    wall = time.perf_counter() - t0
    acc_r = np.array([float(v) for v in acc_t])
    identical = bool(np.array_equal(acc_r, acc_c, equal_nan=True))
    n = pr.n_periods
    crit = [0.0] * len(MODELS)
    # the run's last values: the accumulator holds the final state, z the final estimate
    for v in (*acc_t, *args[names.index("z")]):
        for i, r in enumerate(getattr(v, "r", ())):
            crit[i] = max(crit[i], r)
    per_kernel = defaultdict(Counter)
    totals = Counter()
    for (kern, op, d), c in _T.counts.items():
        key = op if d else f"{op} (invariant)"
        per_kernel[kern][key] += c / n
        totals[key] += c / n
    bins = {name: {mag: c / n for mag, c in sorted(cnt.items())} for name, cnt in _T.bins.items()}
    res = {"n_periods": n, "status": [int(s) for s in status], "replay_wall_s": wall,
           "bit_identical_to_compiled": identical,
           "ops_per_period": dict(sorted(totals.items())),
           "ops_per_period_by_kernel": {k: dict(sorted(v.items()))
                                        for k, v in sorted(per_kernel.items())},
           "calls_per_period": {k: c / n for k, c in sorted(_T.calls.items())},
           "transcendental_bins_per_period": bins,
           "critical_path_ns_per_period": {m: crit[i] / n for i, m in enumerate(MODELS)}}
    _T = None
    return res


# ---------------------------------------------------------------------------------------
# 3. the measured kernel, and the bounds
# ---------------------------------------------------------------------------------------
def measured_kernel(batch: int, repeats: int) -> dict:
    import numba

    import antiswing as asw
    from antiswing import engine
    from antiswing.metrics import N_METRICS

    sc = asw.load_scenario("exp1")
    ctrl = sc.make_controller("adaptive")
    pr = engine.pack_run(ctrl, sc.plant, sc.friction, sc.rail, sc.initial, sc.simulation,
                         sc.disturbance)
    single = direct_kernel_call(pr, False, np.zeros(N_METRICS))
    runs = [pr] * batch
    engine.run_packed(runs)
    for _ in range(3):
        single()
    gc.collect()  # the replay leaves millions of counted floats behind
    # singles first, on their own: right after a parallel region the OpenMP workers still
    # spin for a while and slow a single-thread kernel by a few per cent
    s_single = [single() for _ in range(repeats)]
    s_batch = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        engine.run_packed(runs)
        s_batch.append(time.perf_counter() - t0)
    one, many = stats(s_single), stats(s_batch)
    n = pr.n_periods
    return {"single": one, "batch": many, "batch_size": batch,
            "threads": numba.get_num_threads(), "n_periods": n,
            "single_ns_per_period": one["median_ms"] * 1e6 / n,
            "batch_ns_per_sample_period": many["median_ms"] * 1e6 / (n * batch)}


#: how each counted op is costed in a throughput bound (op -> microbenchmark entry)
THR_OF = {"add": "add", "mul": "mul", "div": "div", "abs": "add", "cmp": "add", "cls": "add",
          "sin": "sin", "cos": "cos", "tanh": "tanh", "pow": "pow", "exp": "exp",
          "sqrt": "div"}


def throughput_bound(ops: dict, table: dict, bins: dict, sincos: float | None = None) -> float:
    """ns per period if every state-dependent op ran at ``table``'s throughput.

    ``bins`` gives the transcendental calls per period by argument bin (their cost depends
    on it); ``sincos`` (ns for a sin+cos pair) replaces sin and cos when given."""
    total = 0.0
    for op, c in ops.items():
        if "(invariant)" in op:
            continue
        if sincos is not None and op in ("sin", "cos"):
            continue
        key = THR_OF[op]
        if key not in table:
            key = "div"  # unmeasured (pow, exp in SIMD): costed like a division, optimistic
        if isinstance(table[key], dict) and op in bins:
            total += sum(k * table[key][mag] for mag, k in bins[op].items())
        else:
            total += c * pick(table, key, 0.5)
    if sincos is not None:
        total += max(ops.get("sin", 0.0), ops.get("cos", 0.0)) * sincos
    return total


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=64, help="samples in the measured batch")
    ap.add_argument("--repeats", type=int, default=21)
    ap.add_argument("--t-final", type=float, default=None,
                    help="shorten the replayed run (default: the whole 15 s of exp1)")
    ap.add_argument("--json", metavar="PATH")
    ap.add_argument("--_scalar-throughput", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args._scalar_throughput:
        print(json.dumps(measure_throughput_numba()))
        return 0
    t_start = time.perf_counter()
    res = {"benchmark": "bench_limit", "machine": machine_info(),
           "loadavg_start": os.getloadavg()}
    lat = measure_latency()
    res["latency_ns"] = lat
    res["throughput_simd_numba_ns"] = measure_throughput_numba()
    res["throughput_numpy_ns"] = measure_throughput_numpy()
    res["throughput_scalar_ns"] = scalar_throughput_subprocess()
    res["poly_sincos_max_abs_error"] = poly_sincos_error()
    res["census"] = cen = census(lat, args.t_final)
    res["measured"] = meas = measured_kernel(args.batch, args.repeats)
    res["loadavg_end"] = os.getloadavg()

    ops = cen["ops_per_period"]
    trans = cen["transcendental_bins_per_period"]
    crit = cen["critical_path_ns_per_period"]
    ncores = os.cpu_count() or 1
    scal = res["throughput_scalar_ns"] or res["throughput_simd_numba_ns"]
    simd = dict(res["throughput_simd_numba_ns"])
    npy = res["throughput_numpy_ns"]
    simd["tanh"] = npy["tanh"]  # numpy's AVX-512 tanh (numba has no SIMD tanh without SVML)
    for op in ("add", "mul", "div"):  # numba does not vectorise the division; numpy does
        simd[op] = min(simd[op], npy[op])
    bounds = {
        "latency_one_run": crit["measured"],
        "scalar_throughput_one_core": throughput_bound(ops, scal, trans),
        "batch_latency_bound_per_core_layout": crit["measured"] / ncores,
        "batch_scalar_throughput_all_cores": throughput_bound(ops, scal, trans) / ncores,
        "batch_simd_libm_all_cores": throughput_bound(
            ops, {**simd, "sin": scal["sin"], "cos": scal["cos"], "tanh": scal["tanh"]},
            trans) / ncores,
        "batch_simd_all_cores": throughput_bound(
            ops, simd, trans, sincos=simd["poly_sincos"]) / ncores,
    }
    res["bounds_ns_per_period"] = bounds
    single = meas["single_ns_per_period"]
    batch = meas["batch_ns_per_sample_period"]
    res["fractions"] = {
        "single_vs_latency_bound": bounds["latency_one_run"] / single,
        "batch_vs_latency_layout": bounds["batch_latency_bound_per_core_layout"] / batch,
        "batch_vs_simd_bound": bounds["batch_simd_all_cores"] / batch,
    }
    res["wall_s"] = time.perf_counter() - t_start
    print(report(res))
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=2, default=float) + "\n")
    return 0


def _fmt_bins(v):
    if isinstance(v, dict):
        return "  ".join(f"|u|~{m:g}: {x:5.2f}" for m, x in v.items())
    return f"{v:5.2f}"


def report(res: dict) -> str:
    m = res["machine"]
    L = [f"machine: {m.get('Model name')}, {m.get('CPU(s)')} CPUs; numba {m['numba']}; "
         f"commit {m.get('commit')}{' (src modified)' if m.get('src_dirty') else ''}; "
         f"load avg {res['loadavg_start'][0]:.2f} -> {res['loadavg_end'][0]:.2f}"]
    L.append("")
    L.append("latency of one op in a dependent chain [ns] (transcendentals by |argument|):")
    for k, v in res["latency_ns"].items():
        L.append(f"  {k:<9} {_fmt_bins(v)}")
    L.append("throughput of independent ops [ns per op, per lane when SIMD]:")
    for label, key in (("scalar (numba, vectoriser off)", "throughput_scalar_ns"),
                       ("SIMD (numba, vectoriser on)", "throughput_simd_numba_ns"),
                       ("numpy ufuncs, 16384 elements", "throughput_numpy_ns")):
        t = res[key]
        if t is None:
            continue
        L.append(f"  {label}:")
        for k, v in t.items():
            L.append(f"    {k:<11} {_fmt_bins(v)}")
    L.append(f"  (poly_sincos = sin+cos pair by a vectorisable degree-21/20 polynomial, "
             f"max abs error {res['poly_sincos_max_abs_error']:.1e} on |x| <= pi/2)")
    c = res["census"]
    L.append("")
    L.append(f"operation census of one exp1 adaptive period (replay of {c['n_periods']} periods "
             f"in {c['replay_wall_s']:.0f} s; bit-identical to the compiled run: "
             f"{'yes' if c['bit_identical_to_compiled'] else 'NO'}):")
    L.append("  " + ", ".join(f"{k} {v:.1f}" for k, v in c["ops_per_period"].items()))
    L.append("  by kernel (state-dependent ops):")
    for kern, ops in c["ops_per_period_by_kernel"].items():
        dep = {k: v for k, v in ops.items() if "(invariant)" not in k}
        if dep:
            calls = c["calls_per_period"].get(kern, 1.0)
            L.append(f"    {kern:<22} x{calls:4.2f}/period: "
                     + ", ".join(f"{k} {v:.1f}" for k, v in dep.items()))
    for name, per in c["transcendental_bins_per_period"].items():
        edges = {mag: up for up, mag in BINS[name]}
        L.append(f"  {name} calls per period by |argument| bin: "
                 + ", ".join(f"<{edges[mag]:g}: {k:.2f}" for mag, k in per.items()))
    L.append("")
    meas = res["measured"]
    b = res["bounds_ns_per_period"]
    f = res["fractions"]
    crit = c["critical_path_ns_per_period"]
    L.append("bounds vs measured [ns per controller period]:")
    L.append(f"  single run, measured kernel (run_sampled, median of {meas['single']['n']}): "
             f"{meas['single_ns_per_period']:7.1f}")
    L.append(f"  single run, scalar latency bound (critical path):           "
             f"{b['latency_one_run']:7.1f}   -> kernel at {100 * f['single_vs_latency_bound']:.0f}% "
             "of it")
    L.append(f"  single run, scalar throughput bound (one core):              "
             f"{b['scalar_throughput_one_core']:7.1f}")
    L.append(f"  batch of {meas['batch_size']} on {meas['threads']} threads, measured "
             f"(run_packed):        {meas['batch_ns_per_sample_period']:7.1f} per sample-period")
    L.append(f"  batch, one sample per core (latency bound / cores):           "
             f"{b['batch_latency_bound_per_core_layout']:7.1f}   -> batch at "
             f"{100 * f['batch_vs_latency_layout']:.0f}%")
    L.append(f"  batch, samples interleaved, scalar throughput / cores:        "
             f"{b['batch_scalar_throughput_all_cores']:7.1f}")
    L.append(f"  batch, samples in SIMD lanes, scalar libm sin/cos/tanh:       "
             f"{b['batch_simd_libm_all_cores']:7.1f}")
    L.append(f"  batch, samples in SIMD lanes, SIMD sin/cos/tanh:              "
             f"{b['batch_simd_all_cores']:7.1f}   -> batch at {100 * f['batch_vs_simd_bound']:.1f}%")
    L.append("what-if critical paths [ns per period] (single run):")
    what = {"measured": "the latencies measured above",
            "tanh_exp": "libm tanh replaced by 1 - 2/(exp(2u)+1) (no effect without libm tanh)",
            "tanh_free": "every tanh free (libm's, or the package's own tanh kernel)",
            "sincos_free": "sin and cos free",
            "transc_free": "every libm transcendental call free"}
    for k in MODELS:
        L.append(f"  {k:<12} {crit[k]:7.1f}   {what[k]}")
    L.append(f"\n(bench wall time {res['wall_s']:.0f} s)")
    return "\n".join(L)


if __name__ == "__main__":
    sys.exit(main())
