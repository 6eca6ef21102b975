"""Adversarial force laws for attacking the rail guard (tests and bench only).

Not controllers anyone should use: each one tries to push the trolley over a rail limit
past the guard (docs/GUARD.md, "Under attack").  They are compiled into the same sampled
loop as the built-in laws (kind :data:`antiswing.controllers.dispatch.KIND_ATTACK`), so
hundreds of thousands of attacks run through exactly the code a guarded run uses.  The
law's clock is its internal state ``z[0]`` (dz0/dt = 1, advanced by the loop like any
internal state, so ``z[0] = k T`` at sample k); ``z[1]`` holds a relay's state.

Packed parameters (``cp``): ``A_MODE`` selects the family, ``A_AMP`` [N] the amplitude,
``A_BIAS`` [N] an offset, ``A_PER`` [s] a period (or the control period), ``A_PHASE``
[rad], ``A_LEVEL`` [m] a switching position, ``A_HYST`` [m] a hysteresis (or a pattern
length), ``A_SEED`` a seed, ``A_TBAD`` [s] when a non-finite command is issued.
"""

from __future__ import annotations

import math

from .._jit import kernel

A_MODE = 0
A_AMP = 1
A_BIAS = 2
A_PER = 3
A_PHASE = 4
A_LEVEL = 5
A_HYST = 6
A_SEED = 7
A_TBAD = 8
A_KD = 9

MODE_CONSTANT = 0  # F = bias
MODE_SQUARE = 1  # bang-bang: bias + amp * sign(sin(2 pi t / per + phase))
MODE_SINE = 2  # bias + amp * sin(2 pi t / per + phase) (swing pumping when per = 2 pi/w)
MODE_PUMP = 3  # bias + amp * sign(thetadot) (swing pumping by feedback)
MODE_RELAY = 4  # relay with hysteresis around level: +amp below, -amp above
MODE_RANDOM = 5  # bias + amp * uniform(-1, 1), a fresh draw each sample
MODE_PATTERN = 6  # brake-brake-push: -amp for hyst-1 samples of per, then +amp
MODE_NONFINITE = 7  # bias until t_bad, then NaN (amp > 0) or +inf (amp <= 0)
MODE_TARGET = 8  # stiff PD to level (beyond the rail): amp (level - x) - kd xdot + bias
N_MODES = 9


@kernel
def _hash01(n, seed):
    """Deterministic value in [0, 1) from a sample index and a seed (a float hash: the
    attack needs variety, not statistical quality)."""
    v = math.sin(n * 12.9898 + seed * 78.233) * 43758.5453
    return v - math.floor(v)


@kernel
def attack_law(x, xdot, theta, thetadot, cp, z, zdot):
    """Force [N] of the adversarial law selected by ``cp[A_MODE]``; dz/dt into ``zdot``."""
    t = z[0]
    zdot[0] = 1.0
    if z.shape[0] > 1:
        zdot[1] = 0.0
    mode = int(cp[A_MODE])
    amp = cp[A_AMP]
    bias = cp[A_BIAS]
    if mode == MODE_SQUARE:
        return bias + (amp if math.sin(2.0 * math.pi * t / cp[A_PER] + cp[A_PHASE]) >= 0.0
                       else -amp)
    if mode == MODE_SINE:
        return bias + amp * math.sin(2.0 * math.pi * t / cp[A_PER] + cp[A_PHASE])
    if mode == MODE_PUMP:
        return bias + (amp if thetadot >= 0.0 else -amp)
    if mode == MODE_RELAY:
        s = z[1] if z[1] != 0.0 else 1.0
        if x > cp[A_LEVEL] + cp[A_HYST]:
            s = -1.0
        elif x < cp[A_LEVEL] - cp[A_HYST]:
            s = 1.0
        zdot[1] = (s - z[1]) / cp[A_PER]  # the loop adds T zdot: z[1] becomes s
        return amp * s
    if mode == MODE_RANDOM:
        n = int(math.floor(t / cp[A_PER] + 0.5))
        return bias + amp * (2.0 * _hash01(n, int(cp[A_SEED])) - 1.0)
    if mode == MODE_PATTERN:
        n = int(math.floor(t / cp[A_PER] + 0.5))
        length = max(int(cp[A_HYST]), 1)
        return amp if n % length == length - 1 else -amp
    if mode == MODE_NONFINITE:
        if t >= cp[A_TBAD]:
            return math.nan if amp > 0.0 else math.inf
        return bias
    if mode == MODE_TARGET:
        return amp * (cp[A_LEVEL] - x) - cp[A_KD] * xdot + bias
    return bias
