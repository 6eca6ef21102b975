"""Digital-loop realism for sampled mode: the drive, the sensors and the timing.

Every effect is off by default and all of them run inside the compiled loop
(:func:`antiswing.engine.run_sampled`); random draws come from the run's seed.

Drive (``[drive]``), applied to the command after it leaves the controller:

* ``delay`` [s]: the command computed at a sampling instant s_k takes effect at
  ``s_k + delay`` (exact, whole periods and a fraction);
* ``lag`` [s]: first-order drive, ``tau dF/dt = u - F``; ``slew_rate`` [N/s]: |dF/dt| <= S;
  ``force_limit`` [N]: |F| <= F_max.  The drive is a digital inner loop updated at every
  integration node (every ``T/substeps`` and at every command change): over a segment of
  length dt it moves by the exact first-order step ``(u - F)(1 - exp(-dt/tau))``, then by
  at most ``S dt``, then saturates; the result is held over the segment.  Use substeps > 1
  to resolve a lag or slew faster than the control period.

Sensors (``[sensors]``), what the controller sees instead of the state:

* ``encoder_resolution`` [m/count]: x is rounded to the nearest count (|error| <= res/2);
* ``angle_noise_deg`` (Gaussian, sigma [deg]) is added to theta, then
  ``angle_resolution`` [deg/count] rounds it;
* ``velocity_filter`` [s]: xdot and thetadot are estimated by a first-order filtered
  backward difference of the (quantised, delayed) positions with this time constant,
  ``v_k = v_{k-1} + a ((y_k - y_{k-1})/T - v_{k-1})``, ``a = T/(tau + T)`` (0 = raw
  difference); unset = the controller gets the true velocities;
* ``delay`` [s]: the measurement the controller gets at sample k was taken ``delay``
  earlier, rounded to whole control periods.

Timing (``[timing]``): ``jitter`` [s]: the k-th sampling instant is ``kT + delta_k``,
delta_k uniform in [0, jitter), jitter < T; the controller still assumes the nominal T.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field

from ._jit import kernel
from .params import Frozen
from .rng import normal, uniform

DG_ON = 0
DG_FMAX = 1
DG_SLEW = 2
DG_LAG = 3
DG_DELAY = 4
DG_ENC = 5
DG_ANG_RES = 6
DG_ANG_NOISE = 7
DG_VEL_TAU = 8
DG_SENS_DELAY = 9
DG_JITTER = 10
DG_DELAY_PERIODS = 11  # whole control periods of the drive delay
DG_DELAY_FRAC = 12  # the rest of the drive delay [s], in [0, T)
N_DIGITAL = 16

# Slots of the sensor work array.
SW_XPREV = 0
SW_THPREV = 1
SW_V = 2
SW_W = 3
SW_INIT = 4
SW_HEAD = 5
SW_COUNT = 6
N_SENSOR_WORK = 8

#: Extra telemetry channels recorded when any digital effect is on.
DIGITAL_CHANNELS = ("command", "x_measured", "xdot_measured", "theta_measured",
                    "thetadot_measured", "guarded_command")
N_DIGITAL_CHANNELS = 6


class DriveParams(Frozen):
    """``[drive]``: the actuator between the controller and the trolley (all off by default)."""

    force_limit: float | None = Field(None, gt=0, description="F_max [N]")
    slew_rate: float | None = Field(None, gt=0, description="|dF/dt| limit [N/s]")
    lag: float = Field(0.0, ge=0, le=10, description="first-order time constant [s]")
    delay: float = Field(0.0, ge=0, le=1, description="command delay [s]")


class SensorParams(Frozen):
    """``[sensors]``: what the controller sees (ideal by default)."""

    encoder_resolution: float = Field(0.0, ge=0, le=0.1, description="x [m per count]")
    angle_resolution: float = Field(0.0, ge=0, le=10, description="theta [deg per count]")
    angle_noise_deg: float = Field(0.0, ge=0, le=10, description="Gaussian sigma [deg]")
    velocity_filter: float | None = Field(
        None, ge=0, le=10, description="filtered-difference time constant [s]; unset: true")
    delay: float = Field(0.0, ge=0, le=1, description="measurement delay [s], whole periods")


class TimingParams(Frozen):
    """``[timing]``: sampling-instant jitter (off by default)."""

    jitter: float = Field(0.0, ge=0, description="[s], < control_period")


def pack_digital(drive: DriveParams, sensors: SensorParams, timing: TimingParams,
                 control_period: float) -> np.ndarray:
    """Flat array (slots ``DG_*``) of the digital effects for the compiled loop."""
    from .errors import InputError

    if not timing.jitter < control_period:
        raise InputError(f"timing.jitter = {timing.jitter!r}: must be < the control period "
                         f"{control_period:g} s")
    dg = np.zeros(N_DIGITAL)
    dg[DG_FMAX] = np.inf if drive.force_limit is None else drive.force_limit
    dg[DG_SLEW] = np.inf if drive.slew_rate is None else drive.slew_rate
    dg[DG_LAG] = drive.lag
    dg[DG_DELAY] = drive.delay
    dg[DG_ENC] = sensors.encoder_resolution
    dg[DG_ANG_RES] = math.radians(sensors.angle_resolution)
    dg[DG_ANG_NOISE] = math.radians(sensors.angle_noise_deg)
    dg[DG_VEL_TAU] = -1.0 if sensors.velocity_filter is None else sensors.velocity_filter
    dg[DG_SENS_DELAY] = float(math.floor(sensors.delay / control_period + 0.5))
    dg[DG_JITTER] = timing.jitter
    dg[DG_DELAY_PERIODS], dg[DG_DELAY_FRAC] = split_delay(drive.delay, control_period)
    on = (drive.force_limit is not None or drive.slew_rate is not None or drive.lag > 0
          or drive.delay > 0 or sensors.encoder_resolution > 0 or sensors.angle_resolution > 0
          or sensors.angle_noise_deg > 0 or sensors.velocity_filter is not None
          or dg[DG_SENS_DELAY] > 0 or timing.jitter > 0)
    dg[DG_ON] = 1.0 if on else 0.0
    return dg


def split_delay(delay: float, control_period: float) -> tuple[float, float]:
    """``(whole periods, the rest [s] in [0, T))`` of a command delay [s].

    A whole-period delay then lands exactly on the period grid (k + n) T instead of
    k T + n T (which can differ in the last bit and miss the period start)."""
    n_d = math.floor(delay / control_period + 1e-9)
    frac = delay - n_d * control_period
    if abs(frac) <= 1e-9 * control_period:
        frac = 0.0
    return float(n_d), max(frac, 0.0)


def ideal_digital() -> np.ndarray:
    """The packed array with every effect off."""
    return pack_digital(DriveParams(), SensorParams(), TimingParams(), 1.0)


@kernel
def quantize(value, resolution):
    """Round to the nearest multiple of ``resolution`` (0: unchanged); |error| <= res/2."""
    if resolution > 0.0:
        return math.floor(value / resolution + 0.5) * resolution
    return value


@kernel
def drive_step(f_prev, command, dt, dg):
    """Drive output held over the next segment of length ``dt`` [s] (see module doc)."""
    f_max = dg[DG_FMAX]
    u = min(f_max, max(-f_max, command))
    f = u
    if dg[DG_LAG] > 0.0:
        f = f_prev - (u - f_prev) * math.expm1(-dt / dg[DG_LAG])
    slew = dg[DG_SLEW]
    if slew < np.inf:
        step = slew * dt
        f = min(f_prev + step, max(f_prev - step, f))
    return min(f_max, max(-f_max, f))


@kernel
def filtered_difference(v, y, y_prev, a, T):
    """One step of the velocity estimator: ``v + a ((y - y_prev)/T - v)`` (see module doc;
    ``a = T/(tau + T)``)."""
    return v + a * ((y - y_prev) / T - v)


# --- the digital loop's timing and command pipeline: the kernels the one sampled loop
# (antiswing.loop.run_crane) calls for the trolley's drive and, on the hoisting crane, the
# hoist's

@kernel
def sample_instant(t0, jitter, last, rng):
    """``(s_k, delta_k)``: the sampling instant of the period starting at ``t0`` [s] and its
    jitter, ``delta_k = jitter * U[0, 1)`` drawn from ``rng`` (no draw, and ``s_k = t0``,
    when ``jitter`` is 0 or at the last instant ``last``, which closes the horizon)."""
    if jitter > 0.0 and not last:
        jit = jitter * uniform(rng)
        return t0 + jit, jit
    return t0, 0.0


@kernel
def command_time(k, T, jit, dg):
    """The instant [s] the command of sample k (jitter ``jit``) takes effect after the drive
    delay of ``dg``: ``(k + n_d) T + frac + jit`` (:func:`split_delay`)."""
    return ((k + int(dg[DG_DELAY_PERIODS])) * T + dg[DG_DELAY_FRAC]) + jit


@kernel
def queue_push(q_t, q_f, head, length, t_eff, value):
    """Append the command ``value`` effective at ``t_eff`` to the FIFO ring ``q_t, q_f``;
    returns the new ``(head, length)`` (a full ring, impossible with jitter < T, drops its
    oldest entry)."""
    n_q = q_t.shape[0]
    if length == n_q:
        head = (head + 1) % n_q
        length -= 1
    q_t[(head + length) % n_q] = t_eff
    q_f[(head + length) % n_q] = value
    return head, length + 1


@kernel
def queue_release(q_t, q_f, head, length, t, u):
    """The command in effect at ``t`` [s] (``u`` until a queued one is due), and the ring's
    new ``(head, length)``: ``(u, head, length)``."""
    n_q = q_t.shape[0]
    while length > 0 and q_t[head] <= t:
        u = q_f[head]
        head = (head + 1) % n_q
        length -= 1
    return u, head, length


@kernel
def queue_next(q_t, head, length):
    """The instant [s] the next queued command takes effect (inf: none queued)."""
    if length > 0:
        return q_t[head]
    return np.inf


@kernel
def segment_end(t, t0, t_end, j, substeps, h, on_grid, s_pending, t_event):
    """End of the integration segment starting at ``t`` [s]: ``(t_next, on_grid_next, dt)``.

    The next point of the substep grid ``t0 + (j+1) h`` (the period's end ``t_end`` for the
    last), or an earlier pending sampling instant ``s_pending`` or command time ``t_event``
    (inf: none); ``dt`` is exactly ``h`` between two grid points (so an ideal loop takes
    ``substeps`` steps of ``h``), else ``t_next - t``."""
    t_next = t_end if j + 1 >= substeps else t0 + (j + 1) * h
    next_on_grid = True
    if s_pending < t_next:
        t_next = s_pending
        next_on_grid = False
    if t_event < t_next:
        t_next = t_event
        next_on_grid = False
    dt = h if (on_grid and next_on_grid) else t_next - t
    return t_next, next_on_grid, dt


@kernel
def measure(x, xdot, theta, thetadot, T, dg, rng, hist, sw):
    """What the controller sees at a sampling instant: ``(x, xdot, theta, thetadot)``,
    and, for the simulator's own checks, the true xdot at the instant the measurement was
    taken.

    ``hist`` (shape (n_delay + 1, 4)) and ``sw`` (slots ``SW_*``) carry the sensor
    history and the velocity estimator between calls; ``rng`` is the run's PRNG state.
    """
    th = theta
    if dg[DG_ANG_NOISE] > 0.0:
        th += dg[DG_ANG_NOISE] * normal(rng)
    xq = quantize(x, dg[DG_ENC])
    thq = quantize(th, dg[DG_ANG_RES])
    n_h = hist.shape[0]
    head = int(sw[SW_HEAD])
    hist[head, 0] = xq
    hist[head, 1] = xdot
    hist[head, 2] = thq
    hist[head, 3] = thetadot
    count = int(sw[SW_COUNT]) + 1
    if count > n_h:
        count = n_h
    sw[SW_COUNT] = count
    sw[SW_HEAD] = (head + 1) % n_h
    # the oldest entry inside the delay window (the first one while the window fills)
    lag = n_h - 1 if count == n_h else count - 1
    old = (head - lag) % n_h
    xm = hist[old, 0]
    xd_true = hist[old, 1]
    xdm = xd_true
    thm = hist[old, 2]
    thdm = hist[old, 3]
    if dg[DG_VEL_TAU] >= 0.0:
        if sw[SW_INIT] == 0.0:
            sw[SW_INIT] = 1.0
            sw[SW_V] = 0.0
            sw[SW_W] = 0.0
        else:
            a = T / (dg[DG_VEL_TAU] + T)
            sw[SW_V] = filtered_difference(sw[SW_V], xm, sw[SW_XPREV], a, T)
            sw[SW_W] = filtered_difference(sw[SW_W], thm, sw[SW_THPREV], a, T)
        sw[SW_XPREV] = xm
        sw[SW_THPREV] = thm
        xdm = sw[SW_V]
        thdm = sw[SW_W]
    return xm, xdm, thm, thdm, xd_true
