"""Open loop: a given force profile, held piecewise constant, as a compiled law.

``[[open_loop]]`` tables in a scenario (``time = 0.0, force = 12.0`` ...), or
:class:`OpenLoopController` from Python with arrays, give the breakpoints: the force is
``force[i]`` from ``time[i]`` until the next breakpoint, and 0 before the first one.  It
runs in the generated loop like any law (so the digital loop's drive, delay, jitter and the
guard all apply to it, and campaigns batch it); in sampled mode the profile is read at each
sampling instant (with jitter: at the jittered instant) and held over the period, as a
drive receiving a command stream would.  It is not smooth, so it has no continuous mode.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import kernel
from ..errors import InputError, short_repr
from ..params import ModelParams, RailParams, as_model
from .base import Controller

#: Longest profile [breakpoints]: the packed array travels with every run of a batch.
MAX_BREAKPOINTS = 100_000


@kernel
def open_loop_law(t, x, xdot, theta, thetadot, cp, z, zdot):
    """Force [N] of the profile at time ``t`` [s]: ``cp = [n, t_0..t_{n-1}, F_0..F_{n-1}]``
    with increasing ``t_i``; 0 before ``t_0`` (binary search: O(log n) per sample)."""
    n = int(cp[0])
    if n == 0 or t < cp[1]:
        return 0.0
    lo = 0
    hi = n - 1
    while lo < hi:  # the last i with t_i <= t
        mid = (lo + hi + 1) // 2
        if cp[1 + mid] <= t:
            lo = mid
        else:
            hi = mid - 1
    return cp[1 + n + lo]


def breakpoints(section: str, time, values, name: str) -> tuple[np.ndarray, np.ndarray]:
    """A profile's breakpoints, validated: ``time`` [s] and ``values`` 1-d, of one length
    in [1, MAX_BREAKPOINTS], finite, times >= 0 and strictly increasing; one-line
    :class:`InputError` naming ``section`` and ``name`` otherwise."""
    t = np.asarray(time, dtype=float).reshape(-1) if np.ndim(time) <= 1 else None
    v = np.asarray(values, dtype=float).reshape(-1) if np.ndim(values) <= 1 else None
    if t is None or v is None or t.size != v.size or t.size == 0:
        raise InputError(f"{section}: time ({short_repr(time)}) and {name} "
                         f"({short_repr(values)}) must be 1-d and of the same length >= 1")
    if t.size > MAX_BREAKPOINTS:
        raise InputError(f"{section}: {t.size:,} breakpoints (limit {MAX_BREAKPOINTS:,})")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
        raise InputError(f"{section}: every time and {name} must be finite")
    if t[0] < 0 or np.any(np.diff(t) <= 0):
        raise InputError(f"{section}.time = {short_repr(t.tolist())}: must be >= 0 and "
                         "strictly increasing")
    return t, v


class OpenLoopController(Controller):
    """A piecewise-constant force profile (kind ``open-loop``).

    Parameters
    ----------
    time : sequence of float
        Breakpoints [s], strictly increasing, >= 0.
    force : sequence of float
        Force [N] from each breakpoint to the next (the last one holds to the end).
    """

    name = "open-loop"
    law_kernel = staticmethod(open_loop_law)

    def __init__(self, time, force, *, model: ModelParams | None = None,
                 rail: RailParams | None = None) -> None:
        t, f = breakpoints("open_loop", time, force, "force")
        self.time = t
        self.force = f
        self.model = as_model(model, ModelParams, "model")
        self.rail = as_model(rail, RailParams, "rail")
        self.packed = np.concatenate([[float(t.size)], t, f])
        self.packed.flags.writeable = False
        super().__init__()

    @property
    def supports_continuous(self) -> bool:
        return False  # a step profile is not smooth enough for an ODE solver

    def law(self, t, state, internal):
        """The profile's force at ``t`` (the Controller protocol)."""
        return float(open_loop_law(float(t), 0.0, 0.0, 0.0, 0.0, self.packed, np.zeros(1),
                                   np.zeros(1))), np.zeros(0)

    def __repr__(self) -> str:
        return f"OpenLoopController({self.time.size} breakpoints, |F| <= " \
               f"{float(np.max(np.abs(self.force))) if self.force.size else math.nan:g} N)"
