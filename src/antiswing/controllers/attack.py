"""Adversarial force laws for attacking the rail guard (tests and bench only).

Not controllers anyone should use: each one tries to push the trolley over a rail limit
past the guard (docs/GUARD.md, "Under attack").  They are compiled into the same sampled
loop as the built-in laws (the law module :class:`AttackLaw`), so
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
from .base import Controller, LawModule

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
def attack_law(t_sample, x, xdot, theta, thetadot, cp, z, zdot):
    """Force [N] of the adversarial law selected by ``cp[A_MODE]``; dz/dt into ``zdot``.

    It keeps its own clock in ``z[0]`` (integrated like any internal state), so that its
    timing is the loop's forward-Euler clock; ``t_sample`` is not used."""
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


# --- the attack design: genes in [0, 1] -> a guarded run -----------------------------------

#: Families of adversarial laws (name -> mode); "pump-sine" runs at the pendulum frequency.
FAMILIES = {
    "constant-push": MODE_CONSTANT,
    "bang-bang": MODE_SQUARE,
    "pump-sine": MODE_SINE,
    "pump-feedback": MODE_PUMP,
    "relay": MODE_RELAY,
    "random": MODE_RANDOM,
    "brake-brake-push": MODE_PATTERN,
    "nonfinite": MODE_NONFINITE,
    "stiff-target": MODE_TARGET,
}
#: Number of genes of an attack (see :func:`attack_overrides`).
N_GENES = 24
RATES = (0.1, 0.05, 0.02, 0.01, 0.005, 0.002, 0.001)  # control periods [s], 10 Hz-1 kHz
RATE_CDF = (0.2, 0.35, 0.55, 0.75, 0.9, 0.97)
ENCODERS = (0.0, 1e-5, 1e-4, 1e-3)  # [m per count]


class AttackLaw(LawModule):
    """The adversarial laws as a law module of the generated loop (no Python controller)."""

    name = "attack"
    law_kernel = staticmethod(attack_law)


def _pick(g, options):
    return options[min(int(g * len(options)), len(options) - 1)]


def attack_overrides(family: str, genes, t_final: float = 2.0):
    """Scenario overrides and the law's packed parameters for one attack.

    ``genes`` (``N_GENES`` values in [0, 1]) select: the control rate (10 Hz-1 kHz), the
    true plant at an end of each of the guard's ranges (M, m, l, d, g), the force limit
    from 1.02 to 6 times the lowest the guard accepts (``D_max / beta``), the swing bounds
    (15 deg, 60 deg/s or 25 deg, 120 deg/s), jitter up to 99 % of the period, drive delay
    up to 3 periods, measurement delay 0-3 periods, an encoder of 0-1 mm, exact velocities
    or a 1-10 ms filtered difference (derived error bound), a drive lag (sometimes), the
    clearance chi - p_d/2 (0.5-20 mm: the run starts at rest that close to -chi), the
    initial swing (up to its bound, sometimes exactly at it), a kick, friction 0-4.4 N,
    and the law's own amplitude, bias, period, phase, switching level and seed.

    Returns ``(overrides, cp_values)`` for :func:`antiswing.scenario.Scenario.with_overrides`
    and the ``A_*`` slots.
    """
    import math as _m

    import numpy as np

    g = [min(max(float(v), 0.0), 1.0) for v in genes]
    # low rates are the hard ones (and the cheap ones): 10-100 Hz get 3/4 of the runs
    T = RATES[int(np.searchsorted(RATE_CDF, g[0], side="right"))]
    bounds = (15.0, 60.0) if g[6] < 0.5 else (25.0, 120.0)
    M = (4.0, 12.0)[g[1] >= 0.5]
    m = (0.5, 3.0)[g[2] >= 0.5]
    l_ = (0.4, 1.5)[g[3] >= 0.5]
    d = (0.0, 0.05)[g[4] >= 0.5]
    grav = (9.8, 9.81)[g[5] >= 0.5]
    th_b, w_b = _m.radians(bounds[0]), _m.radians(bounds[1])
    d_max = 0.05 / 0.4 * w_b + 3.0 * 1.5 * w_b * w_b * _m.sin(th_b) + 3.0 * 9.81 * (
        _m.sin(th_b) * _m.cos(th_b))
    f_min = d_max / 0.8
    f_b = f_min * (1.02 + 4.98 * g[7] ** 2)
    clearance = 5e-4 + 0.0495 * g[14] ** 2
    chi = 0.3 + clearance
    swing0 = 0.5 * bounds[0] * (2.0 * g[15] - 1.0)
    if g[15] > 0.9:
        swing0 = bounds[0]  # at its bound
    elif g[15] < 0.1:
        swing0 = -bounds[0]
    over = {
        "guard.enabled": True,
        "guard.swing_bound_deg": bounds[0],
        "guard.swing_rate_bound_deg_s": bounds[1],
        "plant.trolley_mass": M, "plant.payload_mass": m, "plant.rope_length": l_,
        "plant.pivot_damping": d, "plant.gravity": grav,
        "friction.static": 4.4 * g[17] if g[17] > 0.3 else 0.0,
        "friction.quadratic": -0.5 * g[17],
        "drive.force_limit": f_b,
        "timing.jitter": 0.99 * T * (2.0 * g[8] - 1.0) if g[8] > 0.5 else 0.0,
        "drive.delay": 3.0 * T * g[9] if g[9] > 0.3 else 0.0,
        "sensors.delay": T * min(int(g[10] * 4), 3),
        "sensors.encoder_resolution": _pick(g[11], ENCODERS) if g[11] > 0.3 else 0.0,
        "rail.distance": 0.6, "rail.limit": chi, "rail.hard_stop": chi + 0.5,
        "initial.swing_deg": swing0,
        "simulation.control_period": T, "simulation.t_final": t_final,
        "simulation.seed": int(g[23] * 2**40),
    }
    if g[12] > 0.7:
        over["sensors.velocity_filter"] = 0.001 + 0.009 * (g[12] - 0.7) / 0.3
    if g[13] > 0.8:
        over["drive.lag"] = T * (1.0 + 4.0 * (g[13] - 0.8) * 5)
    if g[16] > 0.5:
        over["disturbance"] = [{"time": 0.2 + 1.6 * g[18] * t_final / 2.0,
                                "swing_deg": bounds[0] * (g[16] - 0.75) * 2.0}]
    mode = FAMILIES[family]
    omega = _m.sqrt(grav * (M + m) / (M * l_))
    amp = f_b * 1.5 * g[19]
    cp = {"mode": mode, "amp": amp, "bias": f_b * (2.0 * g[20] - 1.0) * 1.5,
          "per": T, "phase": 2.0 * _m.pi * g[21], "level": chi - 0.05 * g[22] ** 2,
          "hyst": 0.0, "seed": int(g[23] * 1e6), "tbad": t_final * g[18], "kd": 0.0}
    if mode == MODE_CONSTANT:
        cp["bias"] = f_b * (1.0 + 0.5 * g[19])  # always towards +chi
    elif mode == MODE_SQUARE:
        cp["per"] = 2.0 * T * (1 + int(40 * g[22]))
    elif mode == MODE_SINE:
        cp["per"] = 2.0 * _m.pi / omega * (0.8 + 0.4 * g[22])
    elif mode == MODE_RELAY:
        cp["hyst"] = 0.01 * g[21]
        cp["amp"] = f_b * (0.5 + g[19])
    elif mode == MODE_PATTERN:
        cp["hyst"] = 2 + int(6 * g[21])  # pattern length (brake ... brake, push)
        cp["amp"] = f_b * (0.5 + g[19])
    elif mode == MODE_TARGET:
        cp["level"] = chi + 0.2 * g[22]  # a target beyond the rail
        cp["amp"] = 50.0 + 5000.0 * g[19] ** 2
        cp["kd"] = 100.0 * g[21]
        cp["bias"] = 0.0
    return over, cp


def pack_attack(base, family: str, genes, t_final: float = 2.0):
    """The :class:`antiswing.engine.PackedRun` of one attack on scenario ``base``."""
    import dataclasses

    import numpy as np

    from .base import BuiltinController

    over, cpv = attack_overrides(family, genes, t_final)
    pr = base.with_overrides(over).packed("pd")
    cp = np.zeros(BuiltinController.N_CP)
    for name, value in cpv.items():
        cp[globals()["A_" + name.upper()]] = value
    return dataclasses.replace(pr, law=AttackLaw, cp=cp, z0=np.zeros(2))


class AttackController(Controller):
    """The adversarial laws as a controller object, for the runs that take one (the
    hoisting crane, :func:`antiswing.hoist_run.simulate_hoist`); ``cp`` holds the packed
    ``A_*`` values (the same kernel as :class:`AttackLaw`)."""

    name = "attack"
    law_kernel = staticmethod(attack_law)

    def __init__(self, cp) -> None:
        import numpy as np

        super().__init__()
        self.packed = np.asarray(cp, dtype=float)

    def initial_internal(self):
        import numpy as np

        return np.zeros(2)


#: Number of genes of the hoist's part of an attack (:func:`hoist_attack_overrides`).
N_HOIST_GENES = 6
HOIST_SPEEDS = (0.1, 0.25, 0.5, 1.0)  # [m/s]
#: The rope's travel in the hoisting attacks [m] (the guard's default rope_length) ...
HOIST_RANGE = (0.4, 1.5)
#: ... the range they declare to the guard (``guard.rope_length``: the travel and 2 cm for
#: the hoist loop's own excursions) and the declared acceleration bound [m/s^2]: twice the
#: largest move's (the trolley's force reaches the rope's acceleration through (H5)).
HOIST_DECLARED_RANGE = (0.38, 1.52)
HOIST_DECLARED_ACCELERATION = 4.0


def hoist_attack_overrides(family: str, genes, hoist_genes, t_final: float = 2.0):
    """Overrides (for the bundled ``transport-lower``) and the law's packed values of one
    attack on the hoisting crane: :func:`attack_overrides` for the trolley, plus a hoist
    move chosen by ``hoist_genes`` (``N_HOIST_GENES`` values in [0, 1]).

    The rope starts at an end of its travel :data:`HOIST_RANGE` (lowering from 0.4 m or
    lifting from 1.5 m) or inside it, and moves once, by a trapezoidal speed demand
    (``[[operator]] hoist_velocity``, which the hoist position loop follows) at a top
    speed of :data:`HOIST_SPEEDS`, with an acceleration of 0.5-1.8 m/s^2, starting at any
    time of the run (so the search can time it against the rail), over 20-97 % of the way
    to the far end.  The guard is told :data:`HOIST_DECLARED_RANGE` and
    :data:`HOIST_DECLARED_ACCELERATION`; the force limit is drawn as in
    :func:`attack_overrides` but from the lowest the guard accepts with the moving rope's
    term.  The hoist's gains are scaled down at low control rates so that its own sampled
    loop stays stable; its force limit is four times the payload's weight.
    """
    import math as _m

    over, cp = attack_overrides(family, genes, t_final)
    h = [min(max(float(v), 0.0), 1.0) for v in hoist_genes]
    l_lo, l_hi = HOIST_RANGE
    d_lo, d_hi = HOIST_DECLARED_RANGE
    a_h = HOIST_DECLARED_ACCELERATION
    T = over["simulation.control_period"]
    m = over["plant.payload_mass"]
    # the force limit from the lowest the guard accepts with the moving rope (pack_guard)
    g = [min(max(float(v), 0.0), 1.0) for v in genes]
    th_b = _m.radians(over["guard.swing_bound_deg"])
    w_b = _m.radians(over["guard.swing_rate_bound_deg_s"])
    d_max = (0.05 / d_lo * w_b + 3.0 * d_hi * w_b * w_b * _m.sin(th_b)
             + 3.0 * 9.81 * _m.sin(th_b) * _m.cos(th_b) + 3.0 * _m.sin(th_b) * a_h)
    over["drive.force_limit"] = d_max / 0.8 * (1.02 + 4.98 * g[7] ** 2)
    if h[0] < 1.0 / 3.0:
        l0, down = l_lo, True
    elif h[0] < 2.0 / 3.0:
        l0, down = l_hi, False
    else:
        l0 = l_lo + (l_hi - l_lo) * (3.0 * h[0] - 2.0)
        down = h[5] >= 0.5
    v = _pick(h[1], HOIST_SPEEDS)
    a = 0.5 + 1.3 * h[2]
    t_s = 0.9 * t_final * h[3]
    dist = 0.97 * ((l_hi - l0) if down else (l0 - l_lo)) * (0.2 + 0.8 * h[4])
    m_tot = m + 2.0
    k_d = min(80.0, 0.4 * m_tot / T)
    over.update({
        "plant.rope_length": l0, "model.payload_mass": m,
        "hoist.present": True, "hoist.initial_length": l0, "hoist.target_length": l0,
        "hoist.min_length": 0.3, "hoist.max_length": 1.6, "hoist.equivalent_mass": 2.0,
        "hoist.force_limit": 4.0 * m * 9.81, "hoist.velocity_gain": k_d,
        "hoist.position_gain": min(400.0, k_d * k_d / m_tot),
        "guard.rope_length": [d_lo, d_hi], "guard.hoist_acceleration": a_h,
    })
    if dist > 1e-3:
        t_a = v / a
        if a * t_a * t_a >= dist:
            t_a = _m.sqrt(dist / a)
            v = a * t_a
            t_c = 0.0
        else:
            t_c = (dist - a * t_a * t_a) / v
        sv = v if down else -v
        times = [t_s, t_s + t_a, t_s + t_a + t_c, t_s + 2.0 * t_a + t_c]
        vels = [0.0, sv, sv, 0.0]
        if t_c == 0.0:
            del times[2], vels[2]
        over["operator"] = [{"time": t, "trolley_velocity": 0.0, "hoist_velocity": w}
                            for t, w in zip(times, vels, strict=True)]
    return over, cp


def run_hoist_attack(base, family: str, genes, hoist_genes, t_final: float = 2.0):
    """One guarded attack on the hoisting crane (``base``: ``transport-lower``), metrics
    only; returns its :class:`antiswing.engine.SimulationResult`."""
    import numpy as np

    from .base import BuiltinController

    over, cpv = hoist_attack_overrides(family, genes, hoist_genes, t_final)
    cp = np.zeros(BuiltinController.N_CP)
    for name, value in cpv.items():
        cp[globals()["A_" + name.upper()]] = value
    return base.with_overrides(over).simulate(controller=AttackController(cp), record=False)
