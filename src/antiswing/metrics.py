"""The one online metric accumulator, compiled, fed by every path.

The sampled loop feeds it at every integration node, the batch path runs that same loop,
and the continuous mode feeds it at every solver step and output-grid point, in time
order.  So a campaign row and a single run give bit-identical numbers.

The accumulator is a flat float64 array (slots ``M_*``); :func:`metrics_init` prepares it,
:func:`metrics_update` adds one point ``(t, x, xdot, theta, F)``, and :func:`summarize`
turns it into a dict (``None`` for a quantity that does not exist, never inf or NaN).

Definitions (chi the rail limit, x_f the target):

* ``violated``: some point had ``|x| >= chi``; ``first_crossing_time`` the first such t;
  ``time_outside`` the time spent there (left-rectangle rule over the fed points);
  ``worst_excursion`` ``max(|x|) - chi`` when violated; ``crossing_speed`` |xdot| at the
  first crossing.
* ``arrival_time``: first t with ``|x - x_f| <= 4 mm``; ``residual_swing_deg``: max |theta|
  from then on.
* ``settling_time``: the start of the final stretch during which ``|x - x_f| <= 4 mm``
  and ``|theta| <= 0.5 deg`` hold at every fed point; None if the run ends outside.
* ``payload_settling_time``: the start of the final stretch during which the payload's
  horizontal position ``x + l sin(theta)`` (l the true rope length) is within 5 mm of x_f
  and ``|theta| <= 0.5 deg`` at every fed point; None if the run ends outside.  The
  trolley can settle while the load still sways around it, and the load can pass over the
  target while the trolley is elsewhere: this is the time a crane operator sees.
* after a release time t_r (the operator mode: the stick back at zero; NaN otherwise,
  and then these are None): ``residual_sway_mm``, the largest sway of the load
  ``|l sin(theta)|`` [mm] once the command has come to rest (t >= t_q, the release plus
  the input shaper's length: before it the shaped stop is still under way);
  ``sway_settling_after_release``, the time from t_r to the start of the final stretch
  (t >= t_r) during which ``|l sin(theta)|`` <= the sway band (default 5 mm) at every fed
  point [s], None if the run ends outside.
* ``force_energy``: integral of F^2 dt (left rectangles; in sampled mode sum F_k^2 T).
* a law with a monitor (``LAW_MONITOR``: the operator mode; None for every other law),
  fed at the law's own instants (the sampling instants; the fed points in continuous
  mode): ``load_tracking_max_mm`` and ``load_tracking_rms_mm``, the largest and the RMS
  horizontal distance [mm] of the load ``x + l sin(theta)`` (true state, current rope
  length) from the law's reference (the operator mode: where the stick would have put it,
  the start plus the integral of the unshaped demand, clipped like the target);
  ``limit_cut_time`` [s], ``limit_cut_count`` and ``limit_cut_max`` (the command's unit,
  m/s for the operator mode): how long, how many times and how hard a limit of the law
  (the end-of-travel slow-down) cut its command.  Times by left rectangles.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import kernel

ARRIVAL_TOLERANCE = 4e-3  # [m]
SWING_TOLERANCE_DEG = 0.5  # [deg]
PAYLOAD_TOLERANCE = 5e-3  # [m], the payload's horizontal distance to the target

M_CHI = 0
M_XF = 1
M_COUNT = 2
M_T_PREV = 3
M_OUT_PREV = 4
M_F_PREV = 5
M_MAX_X = 6
M_MIN_X = 7
M_MAX_ABS_X = 8
M_VIOLATED = 9
M_TIME_OUTSIDE = 10
M_FIRST_CROSS = 11
M_CROSS_SPEED = 12
M_MAX_ABS_TH = 13
M_ARRIVAL = 14
M_RESIDUAL = 15
M_FINAL_X = 16
M_FINAL_T = 17
M_SETTLE = 18
M_MAX_ABS_F = 19
M_F2 = 20
M_POS_TOL = 21
M_TH_TOL = 22
# rail guard (antiswing.guard); untouched when the guard is off
M_G_ON = 23
M_G_INTERVENTIONS = 24
M_G_FIRST = 25
M_G_FAILSAFE = 26
M_G_FLAGS = 27
# the payload's settling (rope length of the true plant, start of the final stretch)
M_ROPE = 28
M_P_SETTLE = 29
# the operator mode: release time, sway band, largest sway once the command is at rest,
# start of the final stretch in the band (NaN release: not an operator run)
M_RELEASE = 30
M_BAND = 31
M_SWAY_MAX = 32
M_SWAY_SETTLE = 33
M_QUIET = 34
# a law's monitor (LAW_MONITOR of antiswing.loop; the operator mode's): how the load
# followed the law's reference and how long and how hard a limit of the law cut its
# command.  Untouched (M_MON = 0, summaries None) for a law without a monitor.
M_MON = 35  # 1 once the monitor has run
M_MON_T = 36  # the monitor's previous instant [s]
M_REF_X0 = 37  # where the reference starts [m] (the true x at the first instant)
M_TRACK_MAX = 38  # largest |load - reference| [m]
M_TRACK_E2 = 39  # integral of (load - reference)^2 dt [m^2 s] (left rectangles)
M_TRACK_PREV = 40  # (load - reference)^2 at the previous instant [m^2]
M_LIM_TIME = 41  # time during which the limit cut the command [s] (left rectangles)
M_LIM_COUNT = 42  # how many times the limit began to cut
M_LIM_MAX = 43  # the largest cut [the command's unit: m/s for the operator mode]
M_LIM_PREV = 44  # 1 if the limit cut at the previous instant
M_MON_T0 = 45  # the monitor's first instant [s]
N_METRICS = 46


@kernel
def metrics_init(acc, chi, x_f, rope_length, release_time, quiet_time, sway_band):
    """Reset ``acc`` for a run with rail limit ``chi`` [m], target ``x_f`` [m], the true
    plant's rope length [m] (for the payload's position), and the operator's release
    time [s] (NaN: none), the time its command is at rest [s] and its sway band [m]."""
    for i in range(acc.shape[0]):
        acc[i] = 0.0
    acc[M_CHI] = chi
    acc[M_XF] = x_f
    acc[M_MAX_X] = -np.inf
    acc[M_MIN_X] = np.inf
    acc[M_FIRST_CROSS] = np.nan
    acc[M_CROSS_SPEED] = np.nan
    acc[M_ARRIVAL] = np.nan
    acc[M_SETTLE] = np.nan
    acc[M_P_SETTLE] = np.nan
    acc[M_ROPE] = rope_length
    acc[M_RELEASE] = release_time
    acc[M_BAND] = sway_band
    acc[M_QUIET] = quiet_time
    acc[M_SWAY_SETTLE] = np.nan
    acc[M_G_FIRST] = np.nan
    acc[M_G_FAILSAFE] = np.nan
    acc[M_POS_TOL] = ARRIVAL_TOLERANCE
    acc[M_TH_TOL] = math.radians(SWING_TOLERANCE_DEG)
    acc[M_REF_X0] = np.nan


@kernel
def monitor_update(acc, t, load_error, cut):
    """Add one instant of a law's monitor (called by the law's ``LAW_MONITOR``, at the
    sampling instants of a sampled run, at the fed points of a continuous one).

    ``load_error`` [m] is the load's horizontal distance to the law's reference at ``t``
    [s]; ``cut`` >= 0 how much a limit of the law took off its command (0: it did not
    act).  Times are integrated by left rectangles: what held at the previous instant held
    until this one (the command of a sampling instant holds for the period).
    """
    started = acc[M_MON] != 0.0
    dt = t - acc[M_MON_T] if started else 0.0
    e2 = load_error * load_error
    acc[M_TRACK_E2] += acc[M_TRACK_PREV] * dt
    acc[M_TRACK_PREV] = e2
    ae = abs(load_error)
    if ae > acc[M_TRACK_MAX]:
        acc[M_TRACK_MAX] = ae
    was = acc[M_LIM_PREV] != 0.0
    acc[M_LIM_TIME] += dt if was else 0.0
    now = cut > 0.0
    if now and not was:
        acc[M_LIM_COUNT] += 1.0
    acc[M_LIM_PREV] = 1.0 if now else 0.0
    if cut > acc[M_LIM_MAX]:
        acc[M_LIM_MAX] = cut
    acc[M_MON_T] = t
    if not started:
        acc[M_MON_T0] = t
    acc[M_MON] = 1.0


@kernel
def metrics_update(acc, t, x, xdot, theta, force):
    """Add the point ``(t [s], x [m], xdot [m/s], theta [rad], F [N])``; t is non-decreasing.

    Written without branches: every slot is read first, the conditions combined with
    ``&`` (no short-circuit jumps) and every slot stored, its new value chosen by a
    conditional expression.  The same numbers as the plain ``if`` form; and the lane
    kernel (:mod:`antiswing.lanes`) runs this very source vectorised over lanes, which
    needs straight-line code.
    """
    chi = acc[M_CHI]
    x_f = acc[M_XF]
    count = acc[M_COUNT]
    t_prev = acc[M_T_PREV]
    out_prev = acc[M_OUT_PREV]
    f_prev = acc[M_F_PREV]
    max_x = acc[M_MAX_X]
    min_x = acc[M_MIN_X]
    max_ax = acc[M_MAX_ABS_X]
    violated = acc[M_VIOLATED]
    t_out = acc[M_TIME_OUTSIDE]
    first_cross = acc[M_FIRST_CROSS]
    cross_speed = acc[M_CROSS_SPEED]
    max_ath = acc[M_MAX_ABS_TH]
    arrival = acc[M_ARRIVAL]
    residual = acc[M_RESIDUAL]
    settle = acc[M_SETTLE]
    max_af = acc[M_MAX_ABS_F]
    f2 = acc[M_F2]
    pos_tol = acc[M_POS_TOL]
    th_tol = acc[M_TH_TOL]
    rope = acc[M_ROPE]
    p_settle = acc[M_P_SETTLE]
    release = acc[M_RELEASE]
    band = acc[M_BAND]
    sway_max = acc[M_SWAY_MAX]
    sway_settle = acc[M_SWAY_SETTLE]
    quiet = acc[M_QUIET]

    ax = abs(x)
    seen = count > 0.0
    dt = t - t_prev
    t_out_new = t_out + dt
    f2_new = f2 + f_prev * f_prev * dt
    acc[M_TIME_OUTSIDE] = t_out_new if (seen & (out_prev != 0.0)) else t_out
    acc[M_F2] = f2_new if seen else f2
    acc[M_COUNT] = count + 1.0
    acc[M_T_PREV] = t
    acc[M_F_PREV] = force
    acc[M_MAX_X] = x if x > max_x else max_x
    acc[M_MIN_X] = x if x < min_x else min_x
    acc[M_MAX_ABS_X] = ax if ax > max_ax else max_ax
    out_now = 1.0 if ax >= chi else 0.0
    acc[M_OUT_PREV] = out_now
    first = out_now > violated  # outside now, and not before (violated is 0 or 1)
    acc[M_VIOLATED] = 1.0 if first else violated
    acc[M_FIRST_CROSS] = t if first else first_cross
    axd = abs(xdot)
    acc[M_CROSS_SPEED] = axd if first else cross_speed
    ath = abs(theta)
    acc[M_MAX_ABS_TH] = ath if ath > max_ath else max_ath
    e = abs(x - x_f)
    near = e <= pos_tol
    arrival = t if (near & (arrival != arrival)) else arrival  # (x != x: x is NaN)
    acc[M_ARRIVAL] = arrival
    acc[M_RESIDUAL] = ath if ((arrival == arrival) & (ath > residual)) else residual
    still = ath <= th_tol
    settle = settle if settle == settle else t
    acc[M_SETTLE] = settle if (near & still) else np.nan
    s = math.sin(theta)
    e_load = abs(x + rope * s - x_f)
    p_settle = p_settle if p_settle == p_settle else t
    acc[M_P_SETTLE] = p_settle if ((e_load <= PAYLOAD_TOLERANCE) & still) else np.nan
    released = t >= release  # False for a NaN release: not an operator run
    sway = abs(rope * s)
    acc[M_SWAY_MAX] = (sway if (released & (t >= quiet) & (sway > sway_max))
                       else sway_max)
    s_settle = sway_settle if sway_settle == sway_settle else t
    s_settle = s_settle if sway <= band else np.nan
    acc[M_SWAY_SETTLE] = s_settle if released else sway_settle
    af = abs(force)
    acc[M_MAX_ABS_F] = af if af > max_af else max_af
    acc[M_FINAL_X] = x
    acc[M_FINAL_T] = t


#: Keys of :func:`summarize`, in order (the README documents them).
METRIC_KEYS = (
    "max_x", "min_x", "max_abs_x", "upper_margin", "lower_margin", "violated",
    "time_outside", "first_crossing_time", "worst_excursion", "crossing_speed",
    "max_abs_theta_deg", "arrival_time", "residual_swing_deg", "final_error",
    "settling_time", "payload_settling_time", "max_abs_force", "force_energy",
    "release_time", "residual_sway_mm", "sway_settling_after_release",
    "load_tracking_max_mm", "load_tracking_rms_mm", "limit_cut_time", "limit_cut_count",
    "limit_cut_max", "guard_interventions", "guard_first_intervention", "guard_failsafe_time",
    "guard_assumptions_ok", "guard_violations",
)

#: Bits of the guard's assumption flags and what they mean.
GUARD_FLAG_TEXT = (
    (1, "plant outside the guard's parameter ranges"),
    (2, "force limit cannot stop the trolley against the worst-case swing force"),
    (4, "true swing exceeded swing_bound_deg"),
    (8, "true swing rate exceeded swing_rate_bound_deg_s"),
    (16, "velocity estimate error exceeded its bound"),
    (32, "fail-safe: measured swing beyond its bound (or a force limit that cannot stop)"),
    (64, "no safe command existed after the start (a broken guarantee unless a bound "
         "was left)"),
    (128, "fail-safe: measured position at or beyond the rail (a broken guarantee)"),
    (256, "start not recoverable under the stated bounds (or outside the rail)"),
    (512, "limits conflict: each limit could be protected but no command protects both "
          "(the rail is too short for the stated bounds and force limit)"),
    (1024, "rope length left guard.rope_length (hoisting crane)"),
    (2048, "rope acceleration exceeded guard.hoist_acceleration (hoisting crane)"),
)
#: Flags that mean the run left the guard's assumptions.  64 and 128 are not among them:
#: they are the guard's own failures (its argument proves neither can happen while the
#: stated bounds hold), and a run with only those flags counts against the guard.  512 is
#: the two-sided hypothesis of the argument (one command safe for both limits exists at
#: every sample), checked at run time (docs/GUARD.md, "What it cannot promise").
GUARD_ASSUMPTION_FLAGS = 1 | 2 | 4 | 8 | 16 | 32 | 256 | 512 | 1024 | 2048


def _opt(v: float):
    v = float(v)
    return v if math.isfinite(v) else None


def summarize(acc: np.ndarray) -> dict:
    """Metrics dict from an accumulator; a quantity that does not exist is ``None``."""
    if acc[M_COUNT] == 0:
        out = {k: (False if k == "violated" else None) for k in METRIC_KEYS}
        out["release_time"] = _opt(acc[M_RELEASE])
        out.update(_monitor_summary(acc))
        out.update(_guard_summary(acc))
        return out
    chi = float(acc[M_CHI])
    violated = bool(acc[M_VIOLATED] != 0.0)
    arrived = not math.isnan(acc[M_ARRIVAL])
    return {
        "max_x": _opt(acc[M_MAX_X]),
        "min_x": _opt(acc[M_MIN_X]),
        "max_abs_x": _opt(acc[M_MAX_ABS_X]),
        "upper_margin": _opt(chi - acc[M_MAX_X]),
        "lower_margin": _opt(acc[M_MIN_X] + chi),
        "violated": violated,
        "time_outside": float(acc[M_TIME_OUTSIDE]),
        "first_crossing_time": _opt(acc[M_FIRST_CROSS]),
        "worst_excursion": _opt(acc[M_MAX_ABS_X] - chi) if violated else None,
        "crossing_speed": _opt(acc[M_CROSS_SPEED]),
        "max_abs_theta_deg": _opt(math.degrees(acc[M_MAX_ABS_TH])),
        "arrival_time": _opt(acc[M_ARRIVAL]),
        "residual_swing_deg": _opt(math.degrees(acc[M_RESIDUAL])) if arrived else None,
        "final_error": _opt(acc[M_FINAL_X] - acc[M_XF]),
        "settling_time": _opt(acc[M_SETTLE]),
        "payload_settling_time": _opt(acc[M_P_SETTLE]),
        "max_abs_force": _opt(acc[M_MAX_ABS_F]),
        "force_energy": _opt(acc[M_F2]),
        **_release_summary(acc),
        **_monitor_summary(acc),
        **_guard_summary(acc),
    }


def _monitor_summary(acc: np.ndarray) -> dict:
    if acc[M_MON] == 0.0:
        return {"load_tracking_max_mm": None, "load_tracking_rms_mm": None,
                "limit_cut_time": None, "limit_cut_count": None, "limit_cut_max": None}
    span = float(acc[M_MON_T] - acc[M_MON_T0])
    rms = math.sqrt(acc[M_TRACK_E2] / span) if span > 0.0 else math.sqrt(acc[M_TRACK_PREV])
    return {"load_tracking_max_mm": _opt(1e3 * acc[M_TRACK_MAX]),
            "load_tracking_rms_mm": _opt(1e3 * rms),
            "limit_cut_time": _opt(acc[M_LIM_TIME]),
            "limit_cut_count": int(acc[M_LIM_COUNT]),
            "limit_cut_max": _opt(acc[M_LIM_MAX])}


def _release_summary(acc: np.ndarray) -> dict:
    t_r = float(acc[M_RELEASE])
    if math.isnan(t_r) or acc[M_FINAL_T] < t_r:
        return {"release_time": _opt(t_r), "residual_sway_mm": None,
                "sway_settling_after_release": None}
    settle = float(acc[M_SWAY_SETTLE])
    quiet = acc[M_FINAL_T] >= acc[M_QUIET]
    return {"release_time": t_r,
            "residual_sway_mm": 1e3 * float(acc[M_SWAY_MAX]) if quiet else None,
            "sway_settling_after_release": _opt(settle - t_r)}


def _guard_summary(acc: np.ndarray) -> dict:
    if acc[M_G_ON] == 0.0:
        return {"guard_interventions": None, "guard_first_intervention": None,
                "guard_failsafe_time": None, "guard_assumptions_ok": None,
                "guard_violations": None}
    flags = int(acc[M_G_FLAGS])
    return {
        "guard_interventions": int(acc[M_G_INTERVENTIONS]),
        "guard_first_intervention": _opt(acc[M_G_FIRST]),
        "guard_failsafe_time": _opt(acc[M_G_FAILSAFE]),
        "guard_assumptions_ok": (flags & GUARD_ASSUMPTION_FLAGS) == 0,
        "guard_violations": "; ".join(text for bit, text in GUARD_FLAG_TEXT if flags & bit)
        or None,
    }
