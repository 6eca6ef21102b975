"""The operator mode: a joystick's velocity demand, shaped, tracked, and slowed at the rail's
ends (issue 14, part 3, on the fixed-rope crane).

Most cranes are driven by an operator.  The stick gives a trolley velocity demand
``v_op(t)`` (``[[operator]]`` breakpoints ``time``, ``trolley_velocity``, linear in
between, held after the last one), and an anti-sway layer turns it into a drive command.
The layer here is the industrial one:

1. **Input shaping of the demand by the pendulum's frequency** (Singer & Seering's ZV or
   ZVD shaper).  With the nominal rope length l and ``omega = sqrt(g / l)`` (the swing
   frequency of a load under a trolley whose velocity is imposed, whatever the masses),
   the demand is convolved with impulses ``A_i`` at ``t_i``::

       ZV:  A = [1, K] / (1 + K),           t = [0, T_d / 2]
       ZVD: A = [1, 2K, K^2] / (1 + K)^2,   t = [0, T_d / 2, T_d]

   ``K = exp(-zeta pi / sqrt(1 - zeta^2))``, ``T_d = 2 pi / (omega sqrt(1 - zeta^2))``,
   zeta the nominal swing damping ratio ``d / (2 m l^2 omega)``.  A trolley that follows
   the shaped velocity exactly leaves the linearised pendulum at rest after every change
   of the demand (tested on the nominal model).  ZV is the fastest (delay T_d / 2, 0.9 s
   for l = 0.8 m); ZVD is robust to a rope-length error (zero slope of the residual
   vibration at the nominal frequency) at twice the delay.  The demand is a known function
   of time, so the shaped velocity and acceleration are evaluated exactly at each sample
   (no delay line, no internal state for the shaper).
2. **End-of-travel slow-down**, so that the rail's end is approached at a bounded
   deceleration instead of hit: towards the end at ``+-(chi - margin)`` the command is
   limited to ``sqrt(2 a_stop (chi - margin - |x|))``.  It acts after the shaper (it
   depends on the measured position), so a stop at the end of travel is not swing-free:
   its swing is of the order of ``a_stop / g`` [rad] (1.7 deg at 0.3 m/s^2).  The guard
   (``--guard``) stays the certified layer; this is the comfort layer in front of it.
3. **A velocity loop with integral action** (the integral absorbs the rail friction):
   ``F = m_t a_cmd + k_v (v_cmd - xdot) + z``, ``dz/dt = k_i (v_cmd - xdot)`` with
   ``|z| <= integral_limit`` (conditional integration as anti-windup); ``m_t = M + m``
   of the nominal model, ``a_cmd`` the shaped demand's acceleration (or ``-a_stop`` while
   the slow-down limits the command).

Metrics of this mode (in the one compiled accumulator, :mod:`antiswing.metrics`): the
release of the stick is the end of its last nonzero stretch (the demand back at zero);
``residual_sway_mm`` is the largest sway of the load ``|l sin theta|`` once the shaped
command has come to rest too (the release plus the shaper's length), and
``sway_settling_after_release`` the time from the release until the sway stays within a
band (``sway_band``, default 5 mm) to the end: the industrial acceptance figure.  The rail's target is where the stick
puts the trolley (the start plus the integral of the demand, clipped to the slow-down's
end points), so ``final_error``, ``payload_settling_time`` ... judge the load against the
operator's intent (a scenario whose ``rail.target`` differs is refused, naming the value).

On the hoisting crane (``[hoist]``) the shaper uses the measured rope length at every
sample (the hoisting loop writes it into the law's packed parameters,
``measured_rope_slot``), so its frequency follows l(t); the hoist follows its own position
loop, to ``hoist.target_length`` or, when the ``[[operator]]`` breakpoints carry
``hoist_velocity`` [m/s], along the integral of the stick's hoist demand
(:func:`antiswing.hoist_loop.operator_hoist_reference`).
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field

from .._jit import kernel
from ..errors import InputError
from ..metrics import M_MON, M_REF_X0, M_ROPE, monitor_update
from ..params import Frozen, ModelParams, P_l, RailParams
from .base import BuiltinController
from .open_loop import breakpoints
from .shaping import impulse_sequence

O_KV = 0
O_KI = 1
O_ZMAX = 2
O_MT = 3
O_ASTOP = 4
O_END = 5  # chi - margin [m]
O_SHAPER = 6  # 0 none, 1 ZV, 2 ZVD
O_ROPE = 7  # the rope length the shaper uses [m]: nominal, or measured on a hoisting crane
O_G = 8  # gravity [m/s^2]
O_DAMP = 9  # pivot damping over payload mass d / m [m^2/s]
O_NPTS = 10  # profile breakpoints n; then n times, n velocities
O_PROFILE = 11
N_FIXED = 11
SHAPER_CODES = {"none": 0, "zv": 1, "zvd": 2}



@kernel
def _demand(t, cp):
    """Operator demand (velocity [m/s], acceleration [m/s^2]) at ``t``: linear between
    breakpoints, 0 before the first, held after the last."""
    n = int(cp[O_NPTS])
    ts = O_PROFILE
    vs = O_PROFILE + n
    if n == 0 or t < cp[ts]:
        return 0.0, 0.0
    if t >= cp[ts + n - 1]:
        return cp[vs + n - 1], 0.0
    lo = 0
    hi = n - 1
    while lo < hi:  # the last i with t_i <= t
        mid = (lo + hi + 1) // 2
        if cp[ts + mid] <= t:
            lo = mid
        else:
            hi = mid - 1
    t0 = cp[ts + lo]
    t1 = cp[ts + lo + 1]
    v0 = cp[vs + lo]
    v1 = cp[vs + lo + 1]
    a = (v1 - v0) / (t1 - t0)
    return v0 + a * (t - t0), a


@kernel
def demand_travel(t, cp):
    """The integral of the operator's demand from 0 to ``t`` [m]: where the stick alone
    would have moved the trolley (exact for the piecewise linear profile of
    :func:`_demand`: trapezoids between breakpoints, the last velocity held)."""
    n = int(cp[O_NPTS])
    ts = O_PROFILE
    vs = O_PROFILE + n
    s = 0.0
    if n == 0 or t <= cp[ts]:
        return s
    for i in range(n - 1):
        t0 = cp[ts + i]
        t1 = cp[ts + i + 1]
        if t <= t0:
            break
        v0 = cp[vs + i]
        te = t1 if t > t1 else t
        ve = cp[vs + i + 1] if t > t1 else v0 + (cp[vs + i + 1] - v0) * (te - t0) / (t1 - t0)
        s += 0.5 * (v0 + ve) * (te - t0)
    last = cp[ts + n - 1]
    if t > last:
        s += cp[vs + n - 1] * (t - last)
    return s


@kernel
def impulses(cp):
    """The shaper's impulses for the rope length ``cp[O_ROPE]``: ``(n, A_0, A_1, A_2,
    t_0, t_1, t_2)`` (the ZV/ZVD formulas of
    :func:`antiswing.controllers.shaping.impulse_sequence`); a pendulum that would be
    overdamped at this length gets no shaping (n = 1)."""
    l = cp[O_ROPE]
    w = math.sqrt(cp[O_G] / l)
    zeta = cp[O_DAMP] / (2.0 * l * l * w)
    return impulse_sequence(int(cp[O_SHAPER]), w, zeta, 0.0)


@kernel
def shaped_demand(t, cp):
    """The shaped demand (velocity [m/s], acceleration [m/s^2]): sum_i A_i v_op(t - t_i),
    the impulses at the rope length of ``cp[O_ROPE]`` (on a hoisting crane the measured
    one: the shaper's frequency follows l(t))."""
    n, a0, a1, a2, t0, t1, t2 = impulses(cp)
    v, a = _demand(t - t0, cp)
    v *= a0
    a *= a0
    if n > 1:
        vi, ai = _demand(t - t1, cp)
        v += a1 * vi
        a += a1 * ai
    if n > 2:
        vi, ai = _demand(t - t2, cp)
        v += a2 * vi
        a += a2 * ai
    return v, a


@kernel
def operator_command(t, x, cp):
    """Velocity and acceleration commands after the end-of-travel slow-down, and how much
    the slow-down took off the velocity [m/s] (0 when it did not act)."""
    v, a = shaped_demand(t, cp)
    room = cp[O_END] - abs(x)
    vmax = math.sqrt(2.0 * cp[O_ASTOP] * room) if room > 0.0 else 0.0
    # only the direction towards the near end is limited: moving away is always allowed
    if x >= 0.0 and v > vmax:
        return vmax, -cp[O_ASTOP], v - vmax
    if x < 0.0 and v < -vmax:
        return -vmax, cp[O_ASTOP], -vmax - v
    return v, a, 0.0


@kernel
def operator_law(t, x, xdot, theta, thetadot, cp, z, zdot):
    """Drive force [N] of the operator mode (the loop convention of :mod:`antiswing.loop`)."""
    v, a, _ = operator_command(t, x, cp)
    e = v - xdot
    zi = z[0]
    # conditional integration: stop integrating outwards at the limit (anti-windup)
    if (zi >= cp[O_ZMAX] and e > 0.0) or (zi <= -cp[O_ZMAX] and e < 0.0):
        zdot[0] = 0.0
    else:
        zdot[0] = cp[O_KI] * e
    return cp[O_MT] * a + cp[O_KV] * e + zi


@kernel
def operator_monitor(t, x, xdot, theta, thetadot, xm, xdm, thm, thdm, cp, acc):
    """The operator mode's monitor (:func:`antiswing.metrics.monitor_update`): the load
    ``x + l sin(theta)`` (true state, the accumulator's current rope length) against the
    stick's reference, the start plus :func:`demand_travel` clipped to the slow-down's
    end points or the start (the rule of :meth:`OperatorController.travel`), and the cut of the
    end-of-travel slow-down at the measured position the law saw."""
    if acc[M_MON] == 0.0:
        acc[M_REF_X0] = x  # the reference starts where the trolley starts
    x0 = acc[M_REF_X0]
    hi = max(cp[O_END], x0)
    lo = min(-cp[O_END], x0)
    ref = x0 + demand_travel(t, cp)
    ref = hi if ref > hi else (lo if ref < lo else ref)
    load = x + acc[M_ROPE] * math.sin(theta)
    _, _, cut = operator_command(t, xm, cp)
    monitor_update(acc, t, load - ref, cut)


@kernel
def operator_telemetry(t, x, xdot, theta, thetadot, cp, z, p, out):
    """[v_demand, v_command, slow-down cut, load sway l sin(theta)] at the true state."""
    v_op, _ = _demand(t, cp)
    v, _, cut = operator_command(t, x, cp)
    out[0] = v_op
    out[1] = v
    out[2] = cut
    out[3] = p[P_l] * math.sin(theta)  # the true rope length


class OperatorGains(Frozen):
    """Gains of the operator mode (:class:`OperatorController`)."""

    shaper: str = Field("zv", pattern="^(zv|zvd|none)$",
                        description="input shaper of the demand: zv, zvd or none")
    velocity_gain: float = Field(200.0, gt=0, description="k_v [N s/m]")
    integral_gain: float = Field(4000.0, ge=0, description="k_i [N/m]")
    integral_limit: float = Field(20.0, ge=0, description="|z| <= z_max [N]")
    stop_deceleration: float = Field(0.3, gt=0, le=20,
                                     description="end-of-travel deceleration a_stop [m/s^2]")
    rail_margin: float = Field(0.01, ge=0, description="slow down towards chi - margin [m]")
    sway_band: float = Field(0.005, gt=0, description="band of the load's sway after the "
                             "release [m]")


def shaper_impulses(kind: str, model: ModelParams) -> tuple[np.ndarray, np.ndarray]:
    """Amplitudes and times [s] of the ``kind`` shaper for the nominal pendulum of
    ``model`` (``omega = sqrt(g / l)``, damping ratio ``d / (2 m l^2 omega)``), from the
    kernel :func:`impulses`."""
    w = math.sqrt(model.gravity / model.rope_length)
    zeta = model.pivot_damping / (2.0 * model.payload_mass * model.rope_length ** 2 * w)
    if kind != "none" and not zeta < 1.0:
        raise InputError(f"controller.operator.shaper = {kind!r}: the nominal swing is "
                         f"overdamped (damping ratio {zeta:.3g} >= 1); use shaper = 'none'")
    cp = np.zeros(N_FIXED)
    cp[O_SHAPER] = SHAPER_CODES[kind]
    cp[O_ROPE] = model.rope_length
    cp[O_G] = model.gravity
    cp[O_DAMP] = model.pivot_damping / model.payload_mass
    n, a0, a1, a2, t0, t1, t2 = impulses(cp)
    return np.array([a0, a1, a2][:n]), np.array([t0, t1, t2][:n])


class OperatorController(BuiltinController):
    """Operator mode: a joystick velocity demand, shaped, tracked, slowed at the rail ends.

    Parameters
    ----------
    time : sequence of float
        Breakpoints of the stick [s], strictly increasing, >= 0.
    trolley_velocity : sequence of float
        Trolley velocity demand [m/s] at each breakpoint (linear in between).
    shaper, velocity_gain, integral_gain, integral_limit, stop_deceleration, rail_margin,
    sway_band
        See :class:`OperatorGains`.
    model : ModelParams, optional
        Nominal model (rope length, damping and masses for the shaper and the
        feed-forward); default the simulation's.
    rail : RailParams, optional
        chi (the slow-down's end points); default the simulation's.
    """

    name = "operator"
    #: On a hoisting crane the loop writes the measured rope length into ``cp[O_ROPE]``
    #: every period (antiswing.hoist_loop), so the shaper's frequency follows l(t).
    measured_rope_slot = O_ROPE
    law_kernel = staticmethod(operator_law)
    telemetry_kernel = staticmethod(operator_telemetry)
    monitor_kernel = staticmethod(operator_monitor)
    gains_model = OperatorGains
    internal_names = ("integral_force",)
    telemetry_names = ("v_demand", "v_command", "slowdown_cut", "load_sway")
    telemetry_units = ("m/s", "m/s", "m/s", "m")

    def __init__(self, time=(0.0,), trolley_velocity=(0.0,), shaper: str = "zv",
                 velocity_gain: float = 200.0, integral_gain: float = 4000.0,
                 integral_limit: float = 20.0, stop_deceleration: float = 0.3,
                 rail_margin: float = 0.01, sway_band: float = 0.005, *,
                 model: ModelParams | None = None, rail: RailParams | None = None,
                 gains: OperatorGains | None = None) -> None:
        t, v = breakpoints("operator", time, trolley_velocity, "trolley_velocity")
        self.time = t
        self.trolley_velocity = v
        given = {"shaper": shaper, "velocity_gain": velocity_gain,
                 "integral_gain": integral_gain, "integral_limit": integral_limit,
                 "stop_deceleration": stop_deceleration, "rail_margin": rail_margin,
                 "sway_band": sway_band}
        super().__init__(model=model, rail=rail, gains=gains,
                         **self._gain_overrides(given, gains))

    def _validate(self) -> None:
        if not self.gains.rail_margin < self.rail.limit:
            raise InputError(f"controller.operator.rail_margin = {self.gains.rail_margin!r}: "
                             f"must be < rail.limit = {self.rail.limit:g} m")

    def _pack(self) -> np.ndarray:
        g, m = self.gains, self.model
        shaper_impulses(g.shaper, m)  # refuses an overdamped nominal swing
        n = self.time.size
        cp = np.zeros(N_FIXED + 2 * n)
        cp[O_KV] = g.velocity_gain
        cp[O_KI] = g.integral_gain
        cp[O_ZMAX] = g.integral_limit
        cp[O_MT] = m.trolley_mass + m.payload_mass
        cp[O_ASTOP] = g.stop_deceleration
        cp[O_END] = self.rail.limit - g.rail_margin
        cp[O_SHAPER] = SHAPER_CODES[g.shaper]
        cp[O_ROPE] = m.rope_length
        cp[O_G] = m.gravity
        cp[O_DAMP] = m.pivot_damping / m.payload_mass
        cp[O_NPTS] = n
        cp[O_PROFILE:O_PROFILE + n] = self.time
        cp[O_PROFILE + n:] = self.trolley_velocity
        return cp

    def initial_internal(self) -> np.ndarray:
        return np.zeros(1)

    @property
    def release_time(self) -> float:
        """When the stick is released [s]: the end of its last nonzero stretch (the last
        breakpoint from which the demand is 0 to the end); NaN if it never returns to 0."""
        v = self.trolley_velocity
        if v[-1] != 0.0:
            return math.nan
        nz = np.flatnonzero(v != 0.0)
        if nz.size == 0:
            return 0.0 if self.time[0] == 0.0 else float(self.time[0])
        return float(self.time[nz[-1] + 1])

    @property
    def quiet_time(self) -> float:
        """When the shaped command is at rest [s]: the release plus the shaper's length
        (its last impulse), from which the residual sway is measured."""
        _, tim = shaper_impulses(self.gains.shaper, self.model)
        return self.release_time + float(tim[-1])

    @property
    def sway_band(self) -> float:
        """Band of the load's sway after the release [m]."""
        return float(self.gains.sway_band)

    def travel(self, start: float) -> float:
        """Where the stick puts the trolley from ``start`` [m]: the start plus the integral
        of the demand (trapezoids: exact for a linear profile), clipped to the slow-down's
        end points ``+-(chi - margin)`` (or to the start, if it is beyond them: the
        slow-down stops travel towards an end, it does not pull a trolley in)."""
        t, v = self.time, self.trolley_velocity
        d = float(np.sum(0.5 * (v[1:] + v[:-1]) * np.diff(t))) if t.size > 1 else 0.0
        end = self.rail.limit - self.gains.rail_margin
        # a start beyond an end point is where the trolley stays if the stick leaves it
        return float(np.clip(start + d, min(-end, start), max(end, start)))

    def __repr__(self) -> str:
        return (f"OperatorController({self.time.size} breakpoints, |v| <= "
                f"{float(np.max(np.abs(self.trolley_velocity))):g} m/s, {self.gains!r})")
