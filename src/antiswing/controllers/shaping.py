"""Input shaping: ZV, ZVD and EI shapers on a jerk-limited point-to-point reference, tracked
by a trolley position loop.  The industrial default for moving a crane without swing.

Not from the paper; a baseline for the leaderboard (issue 13).  The pieces are pure
functions (usable on their own) and one controller class:

* :func:`scurve` - the rest-to-rest 7-segment reference with velocity, acceleration and jerk
  limits (piecewise-cubic position, evaluated exactly);
* :func:`shaper_impulses` - the impulse sequence of a ZV, ZVD or EI shaper (Singer &
  Seering 1990; Singhose, Seering & Singer 1994) for the pendulum frequency and damping;
* :func:`residual_vibration` - the classic vibration function ``V(omega, zeta)``: the
  residual amplitude of the shaped move relative to the unshaped one;
* :class:`ShapedReferenceController` - the shaped reference ``r_s(t) = sum_i A_i r(t - t_i)``
  tracked by ``F = k_p (r_s - x) + k_d (rdot_s - xdot) + (M + m) rddot_s``.

Frequency and damping come from the nominal model: with the trolley motion imposed, (27)
linearised is ``l thetaddot + (d/(m l)) thetadot + g theta = -xddot``, so
``omega = sqrt(g/l)`` [rad/s] and ``zeta = d / (2 m l^2 omega)``.  The trolley loop must be
much faster than ``omega`` for the payload to see the shaped acceleration; the default gains
put its bandwidth at 15 rad/s for the nominal 8 kg (about 4x the 3.5 rad/s pendulum).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from pydantic import Field

from .._jit import kernel
from ..errors import InputError
from ..params import Frozen, ModelParams, RailParams
from .base import BuiltinController

SHAPERS = ("none", "zv", "zvd", "ei")


def pendulum_frequency(model: ModelParams) -> tuple[float, float]:
    """``(omega [rad/s], zeta)`` of the swing with the trolley motion imposed (see module)."""
    omega = math.sqrt(model.gravity / model.rope_length)
    zeta = model.pivot_damping / (2.0 * model.payload_mass * model.rope_length ** 2 * omega)
    return omega, zeta


SHAPER_CODES = {"none": 0, "zv": 1, "zvd": 2, "ei": 3}


@kernel
def impulse_sequence(kind, omega, zeta, V):
    """The one source of the ZV, ZVD and EI formulas: ``(n, A_0, A_1, A_2, t_0, t_1,
    t_2)`` for ``kind`` 0 (none), 1 (ZV), 2 (ZVD), 3 (EI, tolerance ``V``) at the
    undamped frequency ``omega`` [rad/s] and damping ratio ``zeta``; amplitudes sum to 1
    (to rounding), times [s].  A pendulum that is not underdamped (``zeta >= 1``) gets no
    shaping (n = 1): there is no oscillation to cancel.  Used by :func:`shaper_impulses`,
    the shaped-reference law and the operator mode (:mod:`antiswing.controllers.operator`).
    """
    if kind == 0 or not zeta < 1.0:
        return 1, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0
    root = math.sqrt(1.0 - zeta * zeta)
    K = math.exp(-zeta * math.pi / root)
    Td = 2.0 * math.pi / (omega * root)  # the damped period
    if kind == 1:
        return 2, 1.0 / (1.0 + K), K / (1.0 + K), 0.0, 0.0, 0.5 * Td, 0.0
    if kind == 2:
        q = 1.0 / ((1.0 + K) * (1.0 + K))
        return 3, q, 2.0 * K * q, K * K * q, 0.0, 0.5 * Td, Td
    # EI (undamped Singhose et al., with the damped half period)
    return 3, (1.0 + V) / 4.0, (1.0 - V) / 2.0, (1.0 + V) / 4.0, 0.0, 0.5 * Td, Td


def shaper_impulses(kind: str, omega: float, zeta: float = 0.0,
                    vibration_tolerance: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Amplitudes and times [s] of a shaper's impulses (amplitudes sum to 1).

    Parameters
    ----------
    kind : {"none", "zv", "zvd", "ei"}
        ZV: zero vibration at the design frequency; ZVD: zero vibration and zero derivative
        (robust to frequency error); EI: extra-insensitive, residual ``vibration_tolerance``
        at the design frequency and zero at two frequencies either side (the undamped EI of
        Singhose et al. with the damped half period; exact for ``zeta = 0``).
    omega : float
        Undamped natural frequency [rad/s], > 0.
    zeta : float
        Damping ratio, in [0, 1).
    vibration_tolerance : float
        EI's V, in (0, 1).
    """
    if not (math.isfinite(omega) and omega > 0):
        raise InputError(f"shaper: omega = {omega!r} must be finite and > 0")
    if not (0.0 <= zeta < 1.0):
        raise InputError(f"shaper: zeta = {zeta!r} must be in [0, 1)")
    if kind not in SHAPER_CODES:
        raise InputError(f"shaper: kind = {kind!r} is not one of {', '.join(SHAPERS)}")
    V = vibration_tolerance
    if kind == "ei" and not (0.0 < V < 1.0):
        raise InputError(f"shaper: vibration_tolerance = {V!r} must be in (0, 1)")
    n, *rest = impulse_sequence(SHAPER_CODES[kind], float(omega), float(zeta), float(V))
    return np.array(rest[:n]), np.array(rest[3:3 + n])


def residual_vibration(amplitudes, times, omega: float, zeta: float = 0.0) -> float:
    """Residual vibration of a shaped move relative to the unshaped move, for a plant of
    frequency ``omega`` [rad/s] and damping ``zeta`` (the shaper's vibration function).

    ``V = exp(-zeta omega t_n) |sum_i A_i exp(zeta omega t_i) exp(j omega_d t_i)|``.
    """
    A = np.asarray(amplitudes, dtype=float)
    t = np.asarray(times, dtype=float)
    wd = omega * math.sqrt(1.0 - zeta * zeta)
    s = np.sum(A * np.exp(zeta * omega * t) * np.exp(1j * wd * t))
    return float(math.exp(-zeta * omega * t[-1]) * abs(s))


@dataclass(frozen=True)
class SCurve:
    """A rest-to-rest jerk-limited move of ``distance`` [m]: 7 segments of constant jerk.

    ``durations`` [s] and ``jerks`` [m/s^3] of the segments; ``knots`` the (position,
    velocity, acceleration) at each segment start.  Evaluate with :meth:`evaluate`.
    """

    distance: float
    durations: np.ndarray
    jerks: np.ndarray
    starts: np.ndarray
    knots: np.ndarray

    @property
    def duration(self) -> float:
        """Total move time [s]."""
        return float(self.starts[-1] + self.durations[-1])

    def packed(self) -> np.ndarray:
        """The profile as the law's kernels read it: ``[distance, duration]`` and one row
        ``[start, duration, jerk, p, v, a]`` per segment (:data:`N_SCURVE` numbers)."""
        seg = np.column_stack([self.starts, self.durations, self.jerks, self.knots])
        return np.concatenate([[self.distance, self.duration], seg.ravel()])

    def evaluate(self, t):
        """Position [m], velocity [m/s] and acceleration [m/s^2] at ``t`` [s] (scalar or
        array); before the move at rest at 0, after it at rest at ``distance``.  The
        law's own kernel (:func:`scurve_at`), so what the law tracks is what this gives."""
        t = np.asarray(t, dtype=float)
        out = np.empty((3, t.size))
        _scurve_many(t.ravel(), self.packed(), out)
        return tuple(out[k].reshape(t.shape) if t.ndim else out[k, 0] for k in range(3))


#: Length of :meth:`SCurve.packed`: distance, duration, 7 segments of 6.
N_SCURVE = 2 + 7 * 6


@kernel
def scurve_at(t, sc, o):
    """The S-curve packed at ``sc[o:o + N_SCURVE]`` (:meth:`SCurve.packed`) at ``t`` [s]:
    ``(position [m], velocity [m/s], acceleration [m/s^2])``, exact (piecewise cubic)."""
    if t <= 0.0:
        return 0.0, 0.0, 0.0
    if t >= sc[o + 1]:
        return sc[o], 0.0, 0.0
    i = 0
    for k in range(1, 7):  # the last segment starting at or before t
        if sc[o + 2 + 6 * k] <= t:
            i = k
    b = o + 2 + 6 * i
    tau = t - sc[b]
    tau = min(max(tau, 0.0), sc[b + 1])
    jj = sc[b + 2]
    p0 = sc[b + 3]
    v0 = sc[b + 4]
    a0 = sc[b + 5]
    pos = p0 + v0 * tau + a0 * (tau * tau) / 2.0 + jj * (tau * tau * tau) / 6.0
    vel = v0 + a0 * tau + jj * (tau * tau) / 2.0
    acc = a0 + jj * tau
    return pos, vel, acc


@kernel
def _scurve_many(ts, sc, out):
    for k in range(ts.size):
        out[0, k], out[1, k], out[2, k] = scurve_at(ts[k], sc, 0)


def _accel_phase(v: float, a: float, j: float) -> tuple[float, float]:
    """(jerk time, acceleration-phase time) to go from rest to ``v`` under limits a, j."""
    if v * j >= a * a:  # the acceleration limit is reached
        tj = a / j
        return tj, tj + v / a
    tj = math.sqrt(v / j)
    return tj, 2.0 * tj


def scurve(distance: float, max_velocity: float, max_acceleration: float,
           max_jerk: float) -> SCurve:
    """The time-optimal symmetric rest-to-rest profile under velocity, acceleration and jerk
    limits (each > 0) [m, m/s, m/s^2, m/s^3].

    Each acceleration phase covers ``v_peak * T_a / 2``, so the move is
    ``v_peak * T_a + v_peak * T_v``; when ``distance`` is too short to cruise, the peak
    velocity solving ``v_peak T_a(v_peak) = |distance|`` (monotone) is found by bisection to
    rounding.
    """
    for name, val in (("max_velocity", max_velocity), ("max_acceleration", max_acceleration),
                      ("max_jerk", max_jerk)):
        if not (math.isfinite(val) and val > 0):
            raise InputError(f"scurve: {name} = {val!r} must be finite and > 0")
    if not math.isfinite(distance):
        raise InputError(f"scurve: distance = {distance!r} must be finite")
    D = abs(distance)
    sign = 1.0 if distance >= 0 else -1.0
    a, j = max_acceleration, max_jerk
    v = max_velocity
    tj, ta = _accel_phase(v, a, j)
    tv = D / v - ta if D > 0 else 0.0
    if tv < 0.0:
        lo, hi = 0.0, v
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if mid * _accel_phase(mid, a, j)[1] < D:
                lo = mid
            else:
                hi = mid
            if hi - lo <= 4e-16 * hi:
                break
        v = 0.5 * (lo + hi)
        tj, ta = _accel_phase(v, a, j)
        tv = 0.0
    if D == 0.0:
        tj = ta = tv = 0.0
    tc = max(ta - 2.0 * tj, 0.0)  # constant-acceleration time
    durations = np.array([tj, tc, tj, tv, tj, tc, tj])
    jerks = sign * j * np.array([1.0, 0.0, -1.0, 0.0, -1.0, 0.0, 1.0])
    starts = np.concatenate([[0.0], np.cumsum(durations)[:-1]])
    knots = np.zeros((7, 3))
    p = vel = acc = 0.0
    for i in range(7):
        knots[i] = (p, vel, acc)
        d, jj = durations[i], jerks[i]
        p, vel, acc = (p + vel * d + acc * d * d / 2.0 + jj * d ** 3 / 6.0,
                       vel + acc * d + jj * d * d / 2.0, acc + jj * d)
    return SCurve(distance=float(distance), durations=durations, jerks=jerks, starts=starts,
                  knots=knots)


class ShaperGains(Frozen):
    """Gains of :class:`ShapedReferenceController`."""

    shaper: Literal["none", "zv", "zvd", "ei"] = Field(
        "zvd", description="impulse sequence: none (plain S-curve), zv, zvd or ei")
    vibration_tolerance: float = Field(0.05, gt=0, lt=1, description="EI's V (fraction)")
    max_velocity: float = Field(0.3, gt=0, description="S-curve velocity limit [m/s]")
    max_acceleration: float = Field(0.5, gt=0, description="acceleration limit [m/s^2]")
    max_jerk: float = Field(5.0, gt=0, description="jerk limit [m/s^3]")
    k_p: float = Field(1800.0, gt=0, description="tracking position gain [N/m]")
    k_d: float = Field(216.0, ge=0, description="tracking velocity gain [N s/m]")
    feedforward: bool = Field(True, description="add (M + m) rddot_s from the nominal model")


# Slots of the shaped-reference law's packed parameters.
H_KP = 0  # k_p [N/m]
H_KD = 1  # k_d [N s/m]
H_MASS = 2  # feedforward mass M + m [kg] (0: no feedforward)
H_START = 3  # where the move starts [m]
H_TARGET = 4  # x_f [m]
H_KIND = 5  # SHAPER_CODES
H_V = 6  # EI's tolerance
H_ROPE = 7  # the rope length the shaper is tuned to [m]: nominal, or measured (hoisting)
H_G = 8  # gravity [m/s^2]
H_DAMP = 9  # pivot damping over payload mass d / m [m^2/s]
H_CURVE = 10  # the unshaped S-curve, N_SCURVE numbers (SCurve.packed)
N_SHAPER_CP = H_CURVE + N_SCURVE


@kernel
def shaped_reference(t, cp):
    """The shaped reference ``(r_s [m], rdot_s [m/s], rddot_s [m/s^2])`` at ``t`` [s]:
    ``start + sum_i A_i r(t - t_i)`` with the impulses of the shaper tuned to the rope
    length ``cp[H_ROPE]`` (``omega = sqrt(g/l)``, ``zeta = d / (2 m l^2 omega)``); from the
    end of the shaped move on, exactly at the target (``start + sum A_i D`` may miss it by
    an ulp).  On a hoisting crane the loop writes the measured l into ``cp[H_ROPE]`` every
    period, so the impulses' spacing follows l(t); the sum then uses the current spacing
    (the velocity and acceleration are those of the frozen-spacing sum: the term of
    ``dt_i/dt`` is left out, as an industrial shaper with a length-scheduled delay does).
    """
    l = cp[H_ROPE]
    omega = math.sqrt(cp[H_G] / l)
    zeta = cp[H_DAMP] / (2.0 * l * l * omega)
    n, a0, a1, a2, t0, t1, t2 = impulse_sequence(int(cp[H_KIND]), omega, zeta, cp[H_V])
    last = t2 if n > 2 else t1 if n > 1 else t0
    if t >= cp[H_CURVE + 1] + last:
        return cp[H_TARGET], 0.0, 0.0
    p, v, a = scurve_at(t - t0, cp, H_CURVE)
    pos = a0 * p
    vel = a0 * v
    acc = a0 * a
    if n > 1:
        p, v, a = scurve_at(t - t1, cp, H_CURVE)
        pos += a1 * p
        vel += a1 * v
        acc += a1 * a
    if n > 2:
        p, v, a = scurve_at(t - t2, cp, H_CURVE)
        pos += a2 * p
        vel += a2 * v
        acc += a2 * a
    return cp[H_START] + pos, vel, acc


@kernel
def shaper_law(t, x, xdot, theta, thetadot, cp, z, zdot):
    """``F = k_p (r_s - x) + k_d (rdot_s - xdot) + (M + m) rddot_s`` [N] (the loop
    convention of :mod:`antiswing.loop`)."""
    r, rd, rdd = shaped_reference(t, cp)
    return cp[H_KP] * (r - x) + cp[H_KD] * (rd - xdot) + cp[H_MASS] * rdd


@kernel
def shaper_telemetry(t, x, xdot, theta, thetadot, cp, z, p, out):
    """[reference r_s, its velocity, the rope length the shaper is tuned to]."""
    r, rd, _ = shaped_reference(t, cp)
    out[0] = r
    out[1] = rd
    out[2] = cp[H_ROPE]


@kernel
def _references(ts, cp, out):
    for k in range(ts.size):
        out[0, k], out[1, k], out[2, k] = shaped_reference(ts[k], cp)


class ShapedReferenceController(BuiltinController):
    """An input-shaped S-curve reference tracked by a PD loop with acceleration feedforward.

    A compiled law (:func:`shaper_law`): it runs in every path of the engine (the digital
    loop, the guard, batch campaigns, the hoisting crane).

    Parameters
    ----------
    model : ModelParams, optional
        Nominal crane: ``omega``, ``zeta`` of the shaper and the feedforward mass; default
        the simulation's.
    rail : RailParams, optional
        The move goes to ``rail.target``, starting at t = 0; default the simulation's.
    start : float or None
        Where the move starts [m]; default ``rail.start`` (the engine's default start).
    shaper : {"none", "zv", "zvd", "ei"}
        Impulse sequence (default ``zvd``).
    vibration_tolerance : float
        EI's V (default 0.05).
    max_velocity, max_acceleration, max_jerk : float
        Limits of the unshaped S-curve [m/s, m/s^2, m/s^3]; shaping keeps them (a convex
        combination of shifted copies).
    k_p, k_d : float
        Tracking gains [N/m, N s/m].
    feedforward : bool
        Add ``(M + m) rddot_s``.
    gains : ShaperGains, optional
        All gains at once; a keyword gain given explicitly overrides its entry.

    Notes
    -----
    Stateless: the reference is a function of time, so the law is pure.  On a hoisting
    crane (``measured_rope_slot``) the shaper is tuned to the measured rope length at
    every period: its frequency follows l(t) (:func:`shaped_reference`).
    """

    name = "shaper"
    law_kernel = staticmethod(shaper_law)
    telemetry_kernel = staticmethod(shaper_telemetry)
    gains_model = ShaperGains
    telemetry_names = ("reference", "reference_velocity", "shaper_rope")
    telemetry_units = ("m", "m/s", "m")
    #: On a hoisting crane the loop writes the measured rope length here every period.
    measured_rope_slot = H_ROPE

    def __init__(self, model: ModelParams | None = None, rail: RailParams | None = None, *,
                 start: float | None = None, shaper: str = "zvd", vibration_tolerance: float = 0.05,
                 max_velocity: float = 0.3, max_acceleration: float = 0.5,
                 max_jerk: float = 5.0, k_p: float = 1800.0, k_d: float = 216.0,
                 feedforward: bool = True, gains: ShaperGains | None = None) -> None:
        if start is not None and not (isinstance(start, (int, float))
                                      and not isinstance(start, bool)
                                      and math.isfinite(start)):
            raise InputError(f"controller.shaper: start = {str(start)[:80]!r} must be a "
                             "finite number [m]")
        self._start = None if start is None else float(start)
        given = dict(shaper=shaper, vibration_tolerance=vibration_tolerance,
                     max_velocity=max_velocity, max_acceleration=max_acceleration,
                     max_jerk=max_jerk, k_p=k_p, k_d=k_d, feedforward=feedforward)
        super().__init__(model=model, rail=rail, gains=gains,
                         **self._gain_overrides(given, gains))

    @property
    def start(self) -> float:
        """Where the move starts [m]: the given ``start``, else ``rail.start``."""
        return self.rail.start if self._start is None else self._start

    @property
    def omega(self) -> float:
        """Design frequency [rad/s] of the nominal pendulum (:func:`pendulum_frequency`)."""
        return pendulum_frequency(self.model)[0]

    @property
    def zeta(self) -> float:
        """Design damping ratio of the nominal pendulum."""
        return pendulum_frequency(self.model)[1]

    @property
    def amplitudes(self) -> np.ndarray:
        """The shaper's impulse amplitudes at the nominal rope."""
        return self._impulses()[0]

    @property
    def delays(self) -> np.ndarray:
        """The shaper's impulse times [s] at the nominal rope."""
        return self._impulses()[1]

    @property
    def profile(self) -> SCurve:
        """The unshaped S-curve from :attr:`start` to ``rail.target``."""
        g = self.gains
        return scurve(self.rail.target - self.start, g.max_velocity, g.max_acceleration,
                      g.max_jerk)

    def _impulses(self) -> tuple[np.ndarray, np.ndarray]:
        g = self.gains
        return shaper_impulses(g.shaper, self.omega, self.zeta, g.vibration_tolerance)

    def _validate(self) -> None:
        self._impulses()  # refuses a nominal swing that is not underdamped

    @property
    def move_time(self) -> float:
        """Duration of the shaped reference [s]: the S-curve plus the shaper's last delay
        (at the nominal rope)."""
        return self.profile.duration + float(self.delays[-1])

    def reference(self, t):
        """Shaped reference position [m], velocity [m/s], acceleration [m/s^2] at ``t``
        (scalar or array; the law's own kernel, at the nominal rope)."""
        t = np.asarray(t, dtype=float)
        out = np.empty((3, t.size))
        _references(t.ravel(), self.packed, out)
        return tuple(out[k].reshape(t.shape) if t.ndim else out[k, 0] for k in range(3))

    def _pack(self) -> np.ndarray:
        g = self.gains
        m = self.model
        cp = np.zeros(N_SHAPER_CP)
        cp[H_KP] = g.k_p
        cp[H_KD] = g.k_d
        cp[H_MASS] = m.trolley_mass + m.payload_mass if g.feedforward else 0.0
        cp[H_START] = self.start
        cp[H_TARGET] = self.rail.target
        cp[H_KIND] = SHAPER_CODES[g.shaper]
        cp[H_V] = g.vibration_tolerance
        cp[H_ROPE] = m.rope_length
        cp[H_G] = m.gravity
        cp[H_DAMP] = m.pivot_damping / m.payload_mass
        cp[H_CURVE:] = self.profile.packed()
        return cp
