"""Branch-free sin, cos, tanh and integer power for the lane kernel (:mod:`antiswing.lanes`).

libm's ``sin``/``cos``/``exp``/``pow`` are opaque calls that LLVM cannot vectorise (numba
here has no SVML), so a loop over SIMD lanes that calls them runs one lane at a time.  These
are the Cephes algorithms written without data-dependent branches (every path computed,
the result selected), from arithmetic LLVM vectorises:

* ``sin``, ``cos``: quadrant ``n = round(x 2/pi)``, Cody-Waite reduction
  ``r = ((x - n P1) - n P2) - n P3`` with Cephes' three-part pi/2 (``n P1`` is exact for
  ``|n| < 2^26``), then Cephes' minimax polynomials on ``|r| <= pi/4`` and the quadrant's
  sign and swap.  Accuracy (``tests/test_lanes.py`` measures it against numpy on dense
  grids up to ``|x| = 2^20``): <= 2 ulp (:data:`SIN_COS_ULP`) of the result, plus the
  reduction's absolute error ``|x| 2^-99``, which only matters next to a zero
  (``sin(pi)`` = 1.2e-16 comes out 7 ulp off, 1.7e-31 absolute).  ``|x| >= 2^52`` or
  non-finite ``x`` give NaN (libm: NaN only for non-finite ``x``).  The crane's angles
  stay below a few radians: a run stops at ``max_swing_deg``.
* ``tanh``: the Cephes ``tanh`` of :mod:`antiswing._math` (the same rational function
  for ``|x| < 0.625``, bit for bit), and ``1 - 2/(e^{2|x|} + 1)`` above with an ``exp``
  of the argument clamped to 44 (beyond it both give exactly 1.0; Cephes' reduction, a
  degree-13 Taylor polynomial instead of its Pade form, so no division): <= 2 ulp.
  NaN propagates, ``tanh(+-inf) = +-1``.
* ``ipow(a, e)``: ``a**e`` by binary powering for integral ``0 <= e < 1024`` (the active
  law's exponent 2N+1, N <= 500): relative error <= ``e`` half-ulps (each squaring doubles
  the error already there), and the caller must ensure ``e`` is integral in range (the
  lane path checks before it runs).

These kernels themselves are compiled with IEEE semantics; their lane copies
(:func:`relink`) allow one thing more, ``contract`` (fused multiply-add), and
``tests/test_lanes.py`` measures both against numpy.
"""

from __future__ import annotations

import math
import types

from llvmlite import ir
from numba import types as nbtypes
from numba.extending import intrinsic

from . import _math
from ._jit import kernel

# Cephes sin.c: pi/4 in three parts (each exact in fewer bits), doubled to pi/2
_P1 = 2.0 * 7.85398125648498535156e-1
_P2 = 2.0 * 3.77489470793079817668e-8
_P3 = 2.0 * 2.69515142907905952645e-15
_TWO_OVER_PI = 0.63661977236758134308
_S0 = 1.58962301576546568060e-10
_S1 = -2.50507477628578072866e-8
_S2 = 2.75573136213857245213e-6
_S3 = -1.98412698295895385996e-4
_S4 = 8.33333333332211858878e-3
_S5 = -1.66666666666666307295e-1
_C0 = -1.13585365213876817300e-11
_C1 = 2.08757008419747316778e-9
_C2 = -2.75573141792967388112e-7
_C3 = 2.48015872888517045348e-5
_C4 = -1.38888888888730564116e-3
_C5 = 4.16666666666665929218e-2
_REDUCE_MAX = 4503599627370496.0  # 2^52: beyond, x has no fractional bits to reduce

# Cephes exp.c
_LOG2E = 1.4426950408889634073599
_EC1 = 6.93145751953125e-1
_EC2 = 1.42860682030941723212e-6
# 1/k! for the Taylor polynomial of exp
_T3, _T4, _T5, _T6, _T7, _T8, _T9, _T10, _T11, _T12, _T13 = (
    1.0 / math.factorial(k) for k in range(3, 14))
_TANH_EXP_MAX = 44.0  # 1 - 2/(e^44 + 1) == 1.0 exactly, as for every larger argument


@intrinsic
def _bits_to_f64(typingctx, bits):
    """The float64 whose IEEE bits are the int64 ``bits`` (a vectorisable bit cast)."""
    sig = nbtypes.float64(nbtypes.int64)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())

    return sig, codegen


@intrinsic
def _f64_to_bits(typingctx, x):
    """The IEEE bits of the float64 ``x`` as an int64 (a vectorisable bit cast)."""
    sig = nbtypes.int64(nbtypes.float64)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))

    return sig, codegen


@intrinsic
def select(typingctx, cond, a, b):
    """``a if cond else b`` as one LLVM ``select`` (both evaluated; no branch for the
    optimiser to thread, so a loop over lanes stays straight-line and vectorises)."""
    ty = a if a == b else typingctx.unify_types(a, b)
    if ty is None or not isinstance(ty, (nbtypes.Number, nbtypes.Boolean)):
        return None
    sig = ty(cond, a, b)

    def codegen(context, builder, signature, args):
        c, x, y = args
        c = context.cast(builder, c, signature.args[0], nbtypes.boolean)
        x = context.cast(builder, x, signature.args[1], signature.return_type)
        y = context.cast(builder, y, signature.args[2], signature.return_type)
        return builder.select(c, x, y)

    return sig, codegen


_MAGIC = 4503599627370496.0  # 2^52: n + 2^52 holds the integer n in its low mantissa bits
_MAGIC_BITS = 0x4330000000000000


@kernel
def _reduce(x):
    """(r, q): ``x = q pi/2 + r``, ``|r| <= pi/4`` (about), ``q`` in {0, 1, 2, 3}."""
    n = math.floor(x * _TWO_OVER_PI + 0.5)
    r = ((x - n * _P1) - n * _P2) - n * _P3
    q = n - 4.0 * math.floor(n * 0.25)
    return r, q


@kernel
def _sin_poly(r, rr):
    return r + r * rr * (((((_S0 * rr + _S1) * rr + _S2) * rr + _S3) * rr + _S4) * rr + _S5)


@kernel
def _cos_poly(rr):
    return 1.0 - 0.5 * rr + rr * rr * (((((_C0 * rr + _C1) * rr + _C2) * rr + _C3) * rr
                                        + _C4) * rr + _C5)


@kernel
def sin(x):
    """sin(x), branch-free (module docstring: accuracy and range)."""
    xr = select(abs(x) < _REDUCE_MAX, x, math.nan)
    r, q = _reduce(xr)
    rr = r * r
    s = _sin_poly(r, rr)
    c = _cos_poly(rr)
    v = select((q == 1.0) | (q == 3.0), c, s)
    return select(q >= 2.0, -v, v)


@kernel
def cos(x):
    """cos(x), branch-free (module docstring: accuracy and range)."""
    xr = select(abs(x) < _REDUCE_MAX, x, math.nan)
    r, q = _reduce(xr)
    rr = r * r
    s = _sin_poly(r, rr)
    c = _cos_poly(rr)
    v = select((q == 1.0) | (q == 3.0), s, c)
    return select((q == 1.0) | (q == 2.0), -v, v)


@kernel
def _exp_pos(a):
    """e^a for ``1 <= a <= 44`` or NaN, branch-free and without a division: Cephes'
    reduction ``a = n ln2 + r`` (``|r| <= ln2/2``) and the Taylor polynomial of e^r to
    degree 13 (truncation < 4e-18 relative, far below the rounding of its evaluation)."""
    n = math.floor(a * _LOG2E + 0.5)
    r = (a - n * _EC1) - n * _EC2
    e = 1.0 + r * (1.0 + r * (0.5 + r * (_T3 + r * (_T4 + r * (_T5 + r * (_T6 + r * (
        _T7 + r * (_T8 + r * (_T9 + r * (_T10 + r * (_T11 + r * (_T12 + r * _T13))))))))))))
    # 2^n from its exponent bits (n + 1023 read off the mantissa of n + 1023 + 2^52, no
    # float-to-int conversion); a NaN n gives some scale, and e is NaN anyway
    biased = _f64_to_bits(n + (1023.0 + _MAGIC)) - _MAGIC_BITS
    return e * _bits_to_f64(biased << 52)


@kernel
def tanh(x):
    """tanh(x), branch-free: the Cephes algorithm of :func:`antiswing._math.tanh`
    (``x + x s P(s)/Q(s)`` below 0.625, ``1 - 2/(e^{2|x|} + 1)`` above), its two
    divisions as one: the branch's numerator and denominator are chosen first (the
    divider is the lane kernel's scarcest unit)."""
    z = abs(x)
    s = x * x
    p = (_math._P0 * s + _math._P1) * s + _math._P2
    q = ((s + _math._Q0) * s + _math._Q1) * s + _math._Q2
    a = 2.0 * z
    a = select(a > _TANH_EXP_MAX, _TANH_EXP_MAX, a)
    a = select(a < 1.0, 1.0, a)  # the small branch is taken there; keeps exp in range
    small = z < 0.625
    d = select(small, p, 2.0) / select(small, q, _exp_pos(a) + 1.0)
    big = 1.0 - d
    big = select(x >= 0.0, big, -big)
    return select(small, x + x * s * d, big)


@kernel
def ipow(a, e):
    """a**e for integral ``0 <= e < 1024`` (binary powering, branch-free)."""
    r = 1.0
    b = a
    m = e
    for _ in range(10):
        h = math.floor(m * 0.5)
        r = select(m - 2.0 * h != 0.0, r * b, r)
        b = b * b
        m = h
    return r


#: The one relaxation of IEEE order the lane copies allow: a * b + c may be one fused
#: multiply-add (half the instructions of the polynomials and of RK4's combinations, each
#: fused operation rounding once instead of twice).  Nothing is reassociated.
CONTRACT = {"contract"}

#: Bound on the error of :func:`sin` and :func:`cos` [ulp of the result] on
#: ``|x| <= 2^20``, plus ``|x| 2^-99`` absolute (measured max 2.0 away from the zeros;
#: tests/test_lanes.py re-measures it against numpy and fails above this bound).
SIN_COS_ULP = 2.0
#: The same for :func:`tanh` on every float64.
TANH_ULP = 2.0


def namespace() -> types.ModuleType:
    """A stand-in for the ``math`` module in the lane copies of the kernels: ``sin``,
    ``cos``, ``tanh`` and ``pow`` (integral exponents only) are the branch-free ones here,
    everything else is ``math``'s own."""
    ns = types.ModuleType("antiswing._vmath.math")
    for name in dir(math):
        if not name.startswith("_"):
            setattr(ns, name, getattr(math, name))
    ns.sin = sin
    ns.cos = cos
    ns.tanh = tanh
    ns.pow = ipow
    return ns


def relink(func, memo: dict | None = None, arrays: dict | None = None, block: int = 0,
           masked: bool = False):
    """A lane copy of the kernel ``func``: the same source, compiled again with
    :func:`namespace` as ``math`` and :func:`tanh` for :mod:`antiswing._math`'s, inlined
    into its caller (``inline="always"``), and the same done to every kernel it calls.

    ``arrays`` maps parameters that are 1-D arrays in ``func`` (a law's ``cp``, ``z``,
    ``zdot``, the accumulator ``acc``) to a row offset: in the copy each is the block's
    flat work array (rows of ``block`` lanes), and ``a[j]`` reads
    ``a[(j + offset) * block + lane]``, ``lane`` a last, extra parameter.  Constant row
    offsets and a constant row length let LLVM prove that different rows never overlap,
    so it vectorises the lane loop without run-time alias checks (a column view
    ``a[:, lane]`` per lane would also be a reference-counted object, a call LLVM cannot
    vectorise).  Kernels called with such an array get the same treatment.  Any other use
    of such an array raises ``ValueError``, so a copy never silently means something else.

    The copies are not cached themselves: the generated lane kernel that calls them is
    (numba compiles them into it).
    """
    from numba import njit
    from numba.core.registry import CPUDispatcher

    if memo is None:
        memo = {}
    arrays = dict(arrays or {})
    if not isinstance(func, CPUDispatcher):
        return func
    key = (id(func), tuple(sorted(arrays.items())), block, masked)
    if key in memo:
        return memo[key]
    if "__ns__" not in memo:
        # the stand-in for math, its functions themselves inlined copies (so that they
        # are part of the caller's numba IR, never an opaque call when LLVM vectorises)
        ns = memo["__ns__"] = namespace()
        for nm in ("sin", "cos", "tanh", "pow"):
            setattr(ns, nm, relink(getattr(ns, nm), memo))
    ns = memo["__ns__"]
    if func is _math.tanh and not arrays:
        return ns.tanh
    py = func.py_func
    g = dict(py.__globals__)
    for name in py.__code__.co_names:
        v = py.__globals__.get(name)
        if v is math:
            g[name] = ns
        elif isinstance(v, CPUDispatcher):
            g[name] = relink(v, memo)
    tree = _lane_ast(py, arrays, block, g, memo, masked)
    code = compile(tree, f"<lane copy of {py.__module__}.{py.__qualname__}>", "exec")
    exec(code, g)  # noqa: S102 - our own kernels' source, transformed
    new = njit(error_model="numpy", nogil=True, inline="always", fastmath=CONTRACT)(
        g[py.__name__])
    memo[key] = new
    return new


_LANE = "lane__"
_MASK = "mask__"
_BLOCK = "block__"
_SELECT = "select__"


def _lane_ast(py, arrays: dict, block: int, g: dict, memo: dict, masked: bool = False):
    """The AST of ``py`` with the ``arrays`` parameters read as rows of a flat block."""
    import ast
    import copy
    import inspect
    import textwrap

    from numba.core.registry import CPUDispatcher

    tree = ast.parse(textwrap.dedent(inspect.getsource(py)))
    fdef = tree.body[0]
    if not isinstance(fdef, ast.FunctionDef):
        raise ValueError(f"{py.__qualname__}: not a plain function")
    fdef.decorator_list = []
    g[_SELECT] = select

    class Sel(ast.NodeTransformer):
        """``a if c else b`` -> ``select(c, a, b)``: the kernels' conditional expressions
        are pure (no calls with effects, no exceptions under numba's numpy error model),
        so evaluating both arms is the same value."""

        def visit_IfExp(self, node):
            self.generic_visit(node)
            return ast.Call(func=ast.Name(id=_SELECT, ctx=ast.Load()),
                            args=[node.test, node.body, node.orelse], keywords=[])

    tree = Sel().visit(tree)
    fdef = tree.body[0]
    if not arrays:
        ast.fix_missing_locations(tree)
        return tree
    params = [a.arg for a in fdef.args.args]
    for a in arrays:
        if a not in params:
            raise ValueError(f"{py.__qualname__}: no parameter {a!r}")
    if block < 1:
        raise ValueError("block must be >= 1")
    fdef.args.args.append(ast.arg(arg=_LANE))
    if masked:
        fdef.args.args.append(ast.arg(arg=_MASK))
    g[_BLOCK] = block
    offs = {}
    for a, off in arrays.items():
        offs[a] = f"off_{a}__"
        g[offs[a]] = int(off)
    ok: set[int] = set()
    counter = [0]

    def name(n):
        return ast.Name(id=n, ctx=ast.Load())

    class T(ast.NodeTransformer):
        def visit_Subscript(self, node):
            self.generic_visit(node)
            if isinstance(node.value, ast.Name) and node.value.id in arrays:
                idx = node.slice
                if isinstance(idx, (ast.Slice, ast.Tuple)):
                    raise ValueError(f"{py.__qualname__}: {node.value.id}[...] must be one "
                                     "scalar index in a lane copy")
                row = ast.BinOp(left=idx, op=ast.Add(), right=name(offs[node.value.id]))
                flat = ast.BinOp(left=ast.BinOp(left=row, op=ast.Mult(), right=name(_BLOCK)),
                                 op=ast.Add(), right=name(_LANE))
                node.slice = flat
                ok.add(id(node.value))
            return node

        def visit_Call(self, node):
            pos = [i for i, a in enumerate(node.args)
                   if isinstance(a, ast.Name) and a.id in arrays]
            if not pos:
                self.generic_visit(node)
                return node
            if node.keywords or not isinstance(node.func, ast.Name):
                raise ValueError(f"{py.__qualname__}: an array passed to a call other than "
                                 "a kernel's with positional arguments")
            callee = py.__globals__.get(node.func.id)
            if not isinstance(callee, CPUDispatcher):
                raise ValueError(f"{py.__qualname__}: array passed to {node.func.id}")
            code = callee.py_func.__code__
            cparams = code.co_varnames[:code.co_argcount]
            sub = relink(callee, memo, {cparams[i]: arrays[node.args[i].id] for i in pos},
                         block, masked)
            counter[0] += 1
            alias = f"lane_callee_{counter[0]}__"
            g[alias] = sub
            node.func = name(alias)
            for i, a in enumerate(node.args):
                if i in pos:
                    ok.add(id(a))
                else:
                    node.args[i] = self.visit(a)
            node.args.append(name(_LANE))
            if masked:
                node.args.append(name(_MASK))
            return node

        def visit_AugAssign(self, node):
            if (masked and isinstance(node.target, ast.Subscript)
                    and isinstance(node.target.value, ast.Name)
                    and node.target.value.id in arrays):
                raise ValueError(f"{py.__qualname__}: augmented store into "
                                 f"{node.target.value.id} in a masked lane copy")
            self.generic_visit(node)
            return node

        def visit_Assign(self, node):
            tgt = node.targets[0]
            if not (masked and len(node.targets) == 1 and isinstance(tgt, ast.Subscript)
                    and isinstance(tgt.value, ast.Name) and tgt.value.id in arrays):
                self.generic_visit(node)
                return node
            old = copy.deepcopy(tgt)
            old.ctx = ast.Load()
            node.value = ast.Call(func=name(_SELECT), args=[name(_MASK), node.value, old],
                                  keywords=[])
            self.generic_visit(node)
            return node

    class Bare(ast.NodeVisitor):
        def visit_Name(self, node):
            if node.id in arrays and id(node) not in ok:
                raise ValueError(f"{py.__qualname__}: {node.id!r} used other than as "
                                 f"{node.id}[index] in a lane copy")

    fdef.body = [T().visit(st) for st in fdef.body]
    for st in fdef.body:
        Bare().visit(st)
    ast.fix_missing_locations(tree)
    return tree
