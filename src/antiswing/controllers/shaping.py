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

from ..errors import InputError
from ..params import Frozen, ModelParams, RailParams, build
from .base import Controller

SHAPERS = ("none", "zv", "zvd", "ei")


def pendulum_frequency(model: ModelParams) -> tuple[float, float]:
    """``(omega [rad/s], zeta)`` of the swing with the trolley motion imposed (see module)."""
    omega = math.sqrt(model.gravity / model.rope_length)
    zeta = model.pivot_damping / (2.0 * model.payload_mass * model.rope_length ** 2 * omega)
    return omega, zeta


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
    wd = omega * math.sqrt(1.0 - zeta * zeta)
    half = math.pi / wd  # half the damped period
    K = math.exp(-zeta * math.pi / math.sqrt(1.0 - zeta * zeta))
    if kind == "none":
        return np.array([1.0]), np.array([0.0])
    if kind == "zv":
        return np.array([1.0, K]) / (1.0 + K), np.array([0.0, half])
    if kind == "zvd":
        return (np.array([1.0, 2.0 * K, K * K]) / (1.0 + K) ** 2,
                np.array([0.0, half, 2.0 * half]))
    if kind == "ei":
        V = vibration_tolerance
        if not (0.0 < V < 1.0):
            raise InputError(f"shaper: vibration_tolerance = {V!r} must be in (0, 1)")
        return (np.array([(1.0 + V) / 4.0, (1.0 - V) / 2.0, (1.0 + V) / 4.0]),
                np.array([0.0, half, 2.0 * half]))
    raise InputError(f"shaper: kind = {kind!r} is not one of {', '.join(SHAPERS)}")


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

    def evaluate(self, t):
        """Position [m], velocity [m/s] and acceleration [m/s^2] at ``t`` [s] (scalar or
        array); before the move at rest at 0, after it at rest at ``distance``."""
        t = np.asarray(t, dtype=float)
        i = np.clip(np.searchsorted(self.starts, t, side="right") - 1, 0, len(self.starts) - 1)
        tau = np.clip(t - self.starts[i], 0.0, self.durations[i])
        p0, v0, a0 = self.knots[i, 0], self.knots[i, 1], self.knots[i, 2]
        jj = self.jerks[i]
        pos = p0 + v0 * tau + a0 * tau ** 2 / 2.0 + jj * tau ** 3 / 6.0
        vel = v0 + a0 * tau + jj * tau ** 2 / 2.0
        acc = a0 + jj * tau
        before = t <= 0.0
        after = t >= self.duration
        pos = np.where(before, 0.0, np.where(after, self.distance, pos))
        vel = np.where(before | after, 0.0, vel)
        acc = np.where(before | after, 0.0, acc)
        return pos, vel, acc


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


class ShapedReferenceController(Controller):
    """An input-shaped S-curve reference tracked by a PD loop with acceleration feedforward.

    Parameters
    ----------
    model : ModelParams
        Nominal crane: ``omega``, ``zeta`` of the shaper and the feedforward mass.
    rail : RailParams
        The move goes to ``rail.target``, starting at t = 0.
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

    Notes
    -----
    Stateless: the reference is a function of time, so the law is pure.  It runs in the
    Python loop of the engine (see the README on Python controllers).
    """

    name = "shaper"
    telemetry_names = ("reference", "reference_velocity")
    telemetry_units = ("m", "m/s")

    def __init__(self, model: ModelParams | None = None, rail: RailParams | None = None, *,
                 start: float | None = None, shaper: str = "zvd", vibration_tolerance: float = 0.05,
                 max_velocity: float = 0.3, max_acceleration: float = 0.5,
                 max_jerk: float = 5.0, k_p: float = 1800.0, k_d: float = 216.0,
                 feedforward: bool = True) -> None:
        self.model = model if model is not None else ModelParams()
        self.rail = rail if rail is not None else RailParams()
        self.gains = build(ShaperGains, dict(
            shaper=shaper, vibration_tolerance=vibration_tolerance, max_velocity=max_velocity,
            max_acceleration=max_acceleration, max_jerk=max_jerk, k_p=k_p, k_d=k_d,
            feedforward=feedforward), "controller.shaper")
        g = self.gains
        self.omega, self.zeta = pendulum_frequency(self.model)
        self.amplitudes, self.delays = shaper_impulses(g.shaper, self.omega, self.zeta,
                                                       g.vibration_tolerance)
        self.start = self.rail.start if start is None else float(start)
        self.profile = scurve(self.rail.target - self.start, g.max_velocity,
                              g.max_acceleration, g.max_jerk)
        self._mass = self.model.trolley_mass + self.model.payload_mass
        super().__init__()

    @property
    def move_time(self) -> float:
        """Duration of the shaped reference [s]: the S-curve plus the shaper's last delay."""
        return self.profile.duration + float(self.delays[-1])

    def reference(self, t):
        """Shaped reference position [m], velocity [m/s], acceleration [m/s^2] at ``t``."""
        t = np.asarray(t, dtype=float)
        pos = np.zeros_like(t)
        vel = np.zeros_like(t)
        acc = np.zeros_like(t)
        for A, d in zip(self.amplitudes, self.delays, strict=True):
            p, v, a = self.profile.evaluate(t - d)
            pos = pos + A * p
            vel = vel + A * v
            acc = acc + A * a
        # after the move exactly at the target (start + sum A_i D may differ by an ulp)
        done = t >= self.move_time
        return (np.where(done, self.rail.target, self.start + pos), np.where(done, 0.0, vel),
                np.where(done, 0.0, acc))

    def law(self, t, state, internal):
        r, rd, rdd = self.reference(t)
        g = self.gains
        force = g.k_p * (float(r) - state[0]) + g.k_d * (float(rd) - state[1])
        if g.feedforward:
            force += self._mass * float(rdd)
        return float(force), np.zeros(0)

    def telemetry(self, t, state, internal, plant):
        r, rd, _ = self.reference(t)
        return np.array([float(r), float(rd)])

    def __repr__(self) -> str:
        return f"ShapedReferenceController({self.gains!r})"
