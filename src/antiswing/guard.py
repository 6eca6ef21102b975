"""A rail guard: a constraint-preserving filter between any controller and the drive.

The paper's guarantee |x| < chi holds for the continuous-time law (11) with unlimited
force and perfect measurements; a sampled, saturated, quantised, delayed loop can step
over the barrier (docs/DIGITAL.md).  The guard restores the guarantee there, for any
controller, using only bounded information (docs/GUARD.md gives the argument):

* the encoder reading (error <= resolution/2) and the velocity estimate with a stated
  error bound ``e_v`` (derived from the filter, the encoder and the acceleration bound
  when not given);
* its own velocity bound (the observer, :func:`_velocity_bound`): from the encoder
  readings of its past samples and the forces it applied, through the model's
  acceleration bounds; valid without a friction bound, much tighter than ``e_v`` near the
  rail, and used wherever it is smaller;
* the braking force F_b (the drive's ``force_limit``, or the guard's own), the control
  period T, the jitter bound J, the actuation delay D_a, the measurement delay D_s and the
  drive's lag and slew rate;
* ranges for what is unknown: trolley and payload mass, rope length, pivot damping, and a
  bound on the swing angle and rate.  Friction is not needed: with f_r0 >= 0 and
  k_r <= 0 it always opposes the motion, so assuming none is the worst case.

At every sample it computes, for each end of the rail, the worst-case position the
trolley can reach (the *reach*): from the measurement's error bounds at the instant the
measurement was taken (jitter included: the guard records its own sampling instants),
through every command still in the pipeline over exactly the time it acts after that
instant, the candidate until the next decision can take effect, then full braking (at
least beta F_b).  A command passes (clipped to +-F_b) when the reach from the bounds
inflated three times is short of the limit at both ends; otherwise the guard outputs the
closest force that passes, or, when none does, continues braking.  The plan of the last
accepted command covers that braking (recursive feasibility, per limit), so |x| < chi
holds at every instant, not only at the samples, as long as the assumptions hold; the
start (0 N until the first command) is judged at the first sample.

Assumption checks: the simulator flags a run whose true plant, swing or velocity-estimate
error left the stated bounds (it is reported, never counted as safe).  At run time the
guard itself falls back to a latched fail-safe stop (a braking velocity loop with a
position term, never towards the nearer limit) when the measured swing or position leaves
what its assumptions allow.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field, model_validator

from ._jit import kernel
from .metrics import M_G_FAILSAFE, M_G_FIRST, M_G_FLAGS, M_G_INTERVENTIONS, M_G_ON
from .params import Frozen

GP_ON = 0
GP_FB = 1  # braking force F_b [N]
GP_CHI = 2  # rail limit [m]
GP_EX = 3  # position error bound [m]
GP_EV = 4  # velocity error bound, absolute part [m/s]
GP_JREL = 5  # relative velocity error from jitter [-]
GP_L = 6  # latency window of the history-free bound (far_distance) [s]
GP_A1 = 7  # worst-case acceleration towards the limit [m/s^2]
GP_A2 = 8  # guaranteed braking deceleration [m/s^2] (<= 0: cannot stop)
GP_TH_B = 9  # swing bound [rad]
GP_W_B = 10  # swing-rate bound [rad/s]
GP_TH_ALLOW = 11  # allowance on the measured swing (noise and quantisation) [rad]
GP_MARGIN = 12  # extra margin [m]
GP_FLAGS0 = 13  # assumption flags known before the run (plant ranges, cannot stop)
GP_FAILSAFE_GAIN = 14  # velocity gain of the fail-safe stop [N s/m]
GP_T = 15  # control period [s]
GP_M_LO = 16  # smallest effective mass [kg]
GP_M_HI = 17  # largest effective mass [kg]
GP_DMAX = 18  # worst-case swing force on the trolley [N]
GP_DRIVE_DYN = 19  # 1.0: the drive has lag or slew (the candidate's force is not known)
GP_HIST = 20  # past samples the exact pipeline needs (-1: more than kept, history-free)
GP_NS = 21  # measurement delay [whole periods]
GP_DA = 22  # drive delay [s]
GP_J = 23  # jitter bound [s]
GP_LDRIVE = 24  # drive transition time from +F_b to -beta F_b [s]
GP_NBACK = 25  # commands before the measurement that can still act after it [periods]
GP_BETA = 26  # braking fraction beta credited under lag/slew [-]
GP_FAILSAFE_KX = 27  # position gain of the fail-safe (towards the middle) [N/m]
GP_OBS = 28  # 1.0: use the model-based velocity bound (_velocity_bound) [-]
GP_OBS_N = 29  # longest observer window [samples]
GP_HOIST = 30  # 1.0: the hoisting crane (the rope's checks of guard_check_rope are on)
GP_AH = 31  # bound on the rope's acceleration |lddot| [m/s^2] (hoisting crane)
GP_L_LO = 32  # the rope's range [m] (guard.rope_length; hoisting crane)
GP_L_HI = 33
N_GUARD = 36
#: Bisection steps for the closest safe force (F_b 2^-26: micro-newtons).
BISECTIONS = 26
#: Scale of the measurement-error bounds when a command is accepted (see guard_margin).
ACCEPT = 3.0
#: Guard work array: [outputs kept, head, samples so far, outputs..., their instants...].
GW_COUNT = 0
GW_HEAD = 1
GW_K = 2
GW_STRONG = 3  # 1.0: the +chi plan of the last accepted command is being continued
GW_STRONG_DOWN = 4  # the same for -chi
GW_C_T = 5  # the last accepted certificate: its measurement instant [s],
GW_C_K = 6  # its sample index,
GW_C_XU = 7  # and its (inflated, mirrored) start bounds towards +chi [m, m/s]
GW_C_VU = 8
GW_C_XD = 9  # and towards -chi
GW_C_VD = 10
GW_HIST_MAX = 64
GW_F0 = 11
GW_T0 = GW_F0 + GW_HIST_MAX
GW_Y0 = GW_T0 + GW_HIST_MAX  # encoder positions, by the index of the sample they were taken at
N_GUARD_WORK = GW_Y0 + GW_HIST_MAX
#: Samples since the last certificate after which its plan is re-based (kept within history).
REBASE_AFTER = 32
#: Longest observer window [samples].
OBS_MAX = 40
#: Flag bits raised by the guard and the simulator's checks (antiswing.metrics has the text).
FLAG_START = 256
FLAG_CONFLICT = 512
FLAG_ROPE_RANGE = 1024  # the moving rope left guard.rope_length
FLAG_ROPE_ACCEL = 2048  # |lddot| exceeded guard.hoist_acceleration
#: The rope's acceleration bound [m/s^2] on the hoisting crane when
#: ``guard.hoist_acceleration`` is not given: twice the default hoist reference's.
DEFAULT_HOIST_ACCELERATION = 2.0


class GuardParams(Frozen):
    """``[guard]``: the rail guard and the bounds it may assume.

    Ranges are ``[low, high]``.  Defaults cover the robustness ranges used in the tests
    (M 4-12 kg, m 0.5-3 kg, l 0.4-1.5 m, d <= 0.05 N m s).
    """

    enabled: bool = False
    force_limit: float | None = Field(
        None, gt=0, description="braking force F_b [N]; default: the drive's force_limit")
    trolley_mass: tuple[float, float] = (4.0, 12.0)
    payload_mass: tuple[float, float] = (0.5, 3.0)
    rope_length: tuple[float, float] = (0.4, 1.5)
    gravity: tuple[float, float] = Field(
        (9.8, 9.81), description="range of g [m/s^2] (the swing force uses its top)")
    pivot_damping_max: float = Field(0.05, ge=0)
    swing_bound_deg: float = Field(15.0, gt=0, le=80)
    swing_rate_bound_deg_s: float = Field(60.0, gt=0)
    velocity_error: float | None = Field(
        None, ge=0, description="bound on |xdot estimate - xdot| [m/s]; default derived")
    noise_sigmas: float = Field(4.0, gt=0, description="Gaussian noise bound, in sigmas")
    braking_fraction: float = Field(0.8, gt=0, lt=1, description="beta of the lag bound")
    margin: float = Field(0.0, ge=0, description="extra distance kept from chi [m]")
    observer: bool = Field(
        True, description="bound the velocity from the encoder positions and the forces "
        "the guard applied (a model-based observer, docs/GUARD.md); false: only e_v")
    hoist_acceleration: float | None = Field(
        None, ge=0, le=100, description="bound on the rope's acceleration |lddot| [m/s^2] "
        "on the hoisting crane (docs/GUARD.md, 'A moving rope'); unset: 2 m/s^2")

    @model_validator(mode="after")
    def _ranges(self) -> GuardParams:
        for name in ("trolley_mass", "payload_mass", "rope_length", "gravity"):
            lo, hi = getattr(self, name)
            if not (0 < lo <= hi and math.isfinite(hi)):
                raise ValueError(f"guard.{name} = [{lo!r}, {hi!r}]: must be 0 < low <= high")
        return self


# ---------------------------------------------------------------- switching the guard on
#
# The one rule of every command (simulate, animate, campaign, study, reproduce) and of
# the Python API: the guard needs a force limit, and there is no hidden default.
#
# * ``--guard`` switches it on (``guard.enabled = true``).
# * Its braking force F_b is the drive's ``force_limit`` (or ``guard.force_limit`` when
#   the drive is unlimited; the smaller when both are set): :func:`force_bound`.
# * ``--guard-force-limit N`` [N] sets the drive's force limit of the guarded run, exactly
#   as ``--set drive.force_limit=N`` (bit-identical runs); it needs ``--guard``.
# * A guarded scenario without either limit is refused with one line that names the fix
#   (:func:`missing_bound_message`), before anything runs or is written.
# * Every output of a guarded run says so with its bound: :func:`guard_label`.

#: The option that gives the guard its force limit, the same in every command.
FORCE_LIMIT_OPTION = "--guard-force-limit"


def force_bound(guard: GuardParams, drive) -> float | None:
    """The guard's braking force F_b [N], or None when it has none (it cannot run).

    F_b is ``drive.force_limit``; ``guard.force_limit`` when the drive is unlimited (the
    guard then clips every command to +-F_b); the smaller of the two when both are set.
    """
    limits = [f for f in (guard.force_limit, drive.force_limit) if f is not None]
    return min(limits) if limits else None


def missing_bound_message(name: str | None = None, has_set: bool = True) -> str:
    """The one line that refuses a guarded scenario without a force limit (names the fix;
    ``has_set``: the command also has ``--set``, which ``reproduce`` has not)."""
    what = f"scenario '{name}'" if name else "the scenario"
    other = ("--set drive.force_limit=50; in a TOML file [drive] force_limit = 50" if has_set
             else "the paper's scenarios set none")
    return (f"--guard (guard.enabled): the rail guard needs a drive force limit and {what} "
            f"has none; give one with {FORCE_LIMIT_OPTION} N [N], e.g. {FORCE_LIMIT_OPTION} "
            f"50 ({other})")


def guard_overrides(guard: bool, force_limit: float | None = None,
                    overrides: dict | None = None) -> dict:
    """The scenario overrides that ``--guard [--guard-force-limit N]`` stand for.

    Every command turns its guard options into scenario overrides here (and nowhere
    else), so the rule is the same everywhere (see the comment above).

    Parameters
    ----------
    guard : bool
        ``--guard``: switch the rail guard on.
    force_limit : float, optional
        ``--guard-force-limit`` [N]: the drive's force limit of the guarded run (the same
        as the override ``drive.force_limit``); only with ``guard``.  Default: the
        scenario's own ``[drive] force_limit`` (a scenario without one is refused when it
        is loaded: :func:`missing_bound_message`).
    overrides : dict, optional
        The command's other overrides (``--set``): a different ``drive.force_limit``
        there is a conflict.

    Returns
    -------
    dict
        ``{}`` without the guard; else ``guard.enabled`` and, with ``force_limit``,
        ``drive.force_limit``.

    Raises
    ------
    InputError
        A force limit that is not a finite number > 0, one without ``guard``, or one
        that contradicts ``--set drive.force_limit``.
    """
    from .errors import InputError, short_repr

    if force_limit is not None:
        ok = (not isinstance(force_limit, bool)
              and isinstance(force_limit, (int, float, np.integer, np.floating))
              and math.isfinite(force_limit) and force_limit > 0)
        if not ok:
            raise InputError(f"{FORCE_LIMIT_OPTION} = {short_repr(force_limit)}: must be a "
                             "finite force > 0 [N]")
        if not guard:
            raise InputError(f"{FORCE_LIMIT_OPTION} {float(force_limit):g}: only with --guard "
                             "(it is the guarded run's drive force limit; without the guard "
                             f"use --set drive.force_limit={float(force_limit):g})")
    if not guard:
        return {}
    out: dict = {"guard.enabled": True}
    if force_limit is not None:
        f = float(force_limit)
        given = (overrides or {}).get("drive.force_limit")
        if given is not None and given != f:
            raise InputError(f"{FORCE_LIMIT_OPTION} {f:g} and --set drive.force_limit="
                             f"{short_repr(given)}: two drive force limits; give one of them")
        out["drive.force_limit"] = f
    return out


def guard_info(scenario) -> dict | None:
    """What an output records about the guard of ``scenario``: ``{"enabled": True,
    "force_limit": F_b [N], "label": "guard on, |F| <= F_b N"}``, or None when it is off."""
    if not scenario.guard.enabled:
        return None
    f_b = force_bound(scenario.guard, scenario.drive)
    return {"enabled": True, "force_limit": f_b, "label": bound_label(f_b)}


def bound_label(f_b: float) -> str:
    """``"guard on, |F| <= 50 N"``: the words every guarded output uses."""
    return f"guard on, |F| <= {f_b:g} N"


def guard_label(scenario) -> str | None:
    """:func:`bound_label` of a guarded ``scenario``, None when its guard is off."""
    info = guard_info(scenario)
    return None if info is None else info["label"]


def pack_guard(guard: GuardParams, plant, drive, sensors, timing, rail,
               control_period: float, hoist=None) -> np.ndarray | None:
    """Packed guard parameters for the compiled loop, or None when the guard is off.

    ``plant`` is the true plant: it is only used to flag, before the run, whether it
    lies inside the guard's ranges (the guard itself never sees it).  ``hoist`` (a
    :class:`antiswing.hoist.HoistParams` with ``present``) is the hoisting crane: the
    rope then moves within ``guard.rope_length`` with ``|lddot| <= a_h``
    (``guard.hoist_acceleration``; 0 for a locked hoist, whose rope cannot accelerate),
    the swing force bound gains ``m_hi sin(theta_b) a_h`` (docs/GUARD.md, "A moving
    rope") and the loop checks the rope (:func:`guard_check_rope`).  Without it the
    numbers are exactly the fixed rope's.
    """
    from .errors import InputError

    if not guard.enabled:
        return None
    f_b = force_bound(guard, drive)
    if f_b is None:
        raise InputError(missing_bound_message())
    T = control_period
    th_b = math.radians(guard.swing_bound_deg)
    w_b = math.radians(guard.swing_rate_bound_deg_s)
    M_lo, M_hi = guard.trolley_mass
    m_lo, m_hi = guard.payload_mass
    l_lo, l_hi = guard.rope_length
    g_lo, g_hi = guard.gravity
    sc = 0.5 if th_b >= math.pi / 4 else math.sin(th_b) * math.cos(th_b)
    # worst-case force the swing exerts on the trolley, from (28)
    d_max = (guard.pivot_damping_max / l_lo * w_b + m_hi * l_hi * w_b * w_b * math.sin(th_b)
             + m_hi * g_hi * sc)
    a_h = 0.0
    hoisting = hoist is not None and hoist.present
    if hoisting and not hoist.locked:
        # a moving rope: (M + m s^2) xddot = F - F_r + D - m s lddot (docs/GUARD.md, "A
        # moving rope"; the Coriolis terms of (H1) and (H3) cancel), |m s lddot| <= this
        a_h = (DEFAULT_HOIST_ACCELERATION if guard.hoist_acceleration is None
               else guard.hoist_acceleration)
        d_max += m_hi * math.sin(th_b) * a_h
    a1 = (f_b + d_max) / M_lo
    beta = guard.braking_fraction
    a2 = (beta * f_b - d_max) / (M_hi + m_hi * math.sin(th_b) ** 2)
    # time for the drive to swing from +F_b to (at least) -beta F_b
    l_drive = 0.0
    if drive.slew_rate is not None:
        l_drive += 2.0 * f_b / drive.slew_rate
    if drive.lag > 0:
        l_drive += drive.lag * math.log(2.0 / (1.0 - beta))
    n_sens = math.floor(sensors.delay / T + 0.5)  # as the engine rounds it
    # the window before the candidate command acts: measurement delay, jitter, drive
    # delay and the drive's transition; the candidate then acts for one period T
    latency = n_sens * T + timing.jitter + drive.delay + l_drive
    e_x = 0.5 * sensors.encoder_resolution
    if guard.velocity_error is not None:
        e_v = guard.velocity_error
    elif sensors.velocity_filter is None:
        e_v = 0.0
    else:
        # filtered backward difference: lag under bounded acceleration plus the encoder's
        # contribution to one raw difference (docs/GUARD.md)
        e_v = a1 * (sensors.velocity_filter + T) + 2.0 * e_x / T
    # jitter corrupts only a difference-based estimate (it assumes the nominal period)
    j_rel = (timing.jitter / (T - timing.jitter)
             if timing.jitter > 0 and sensors.velocity_filter is not None else 0.0)
    flags = 0
    if not (M_lo <= plant.trolley_mass <= M_hi and m_lo <= plant.payload_mass <= m_hi
            and l_lo <= plant.rope_length <= l_hi and g_lo <= plant.gravity <= g_hi
            and plant.pivot_damping <= guard.pivot_damping_max):
        flags |= 1
    if a2 <= 0:
        flags |= 2
    gp = np.zeros(N_GUARD)
    gp[GP_ON] = 1.0
    gp[GP_FB] = f_b
    gp[GP_CHI] = rail.limit
    gp[GP_EX] = e_x
    gp[GP_EV] = e_v
    gp[GP_JREL] = j_rel
    gp[GP_L] = latency
    gp[GP_A1] = a1
    gp[GP_A2] = a2
    gp[GP_TH_B] = th_b
    gp[GP_W_B] = w_b
    gp[GP_TH_ALLOW] = (guard.noise_sigmas * math.radians(sensors.angle_noise_deg)
                       + 0.5 * math.radians(sensors.angle_resolution))
    gp[GP_MARGIN] = guard.margin
    gp[GP_FLAGS0] = flags
    gp[GP_FAILSAFE_GAIN] = f_b / 0.05  # full force at 5 cm/s
    # towards the middle at (at most) x / (2 s): overdamped for any mass below
    # K_v^2 / (4 K_x) = 2 K_v s^2 (600 kg at F_b = 15 N)
    gp[GP_FAILSAFE_KX] = 0.5 * gp[GP_FAILSAFE_GAIN]
    gp[GP_T] = T
    gp[GP_M_LO] = M_lo
    gp[GP_M_HI] = M_hi + m_hi * math.sin(th_b) ** 2
    gp[GP_DMAX] = d_max
    gp[GP_DRIVE_DYN] = 1.0 if l_drive > 0 else 0.0
    gp[GP_LDRIVE] = l_drive
    gp[GP_BETA] = beta
    # commands issued before the measurement that can still act after it: the one in
    # effect at the measurement instant was issued at most (D_a + L_drive + J) earlier
    n_back = math.ceil((drive.delay + l_drive) / T) + 2
    gp[GP_NBACK] = float(n_back)
    gp[GP_HIST] = float(n_sens + n_back) if n_sens + n_back <= GW_HIST_MAX else -1.0
    gp[GP_NS] = float(n_sens)
    gp[GP_DA] = drive.delay
    gp[GP_J] = timing.jitter
    # the observer needs the applied force: exact without drive lag or slew, and the
    # commands of its window in the kept history
    gp[GP_OBS] = 1.0 if (guard.observer and l_drive == 0.0 and gp[GP_HIST] >= 0.0) else 0.0
    gp[GP_OBS_N] = float(observer_window(gp))
    if hoisting:
        gp[GP_HOIST] = 1.0
        gp[GP_AH] = a_h
        gp[GP_L_LO] = l_lo
        gp[GP_L_HI] = l_hi
    return gp


def acceleration_width(gp: np.ndarray, friction: float) -> float:
    """Largest width [m/s^2] of the interval the guard's model gives for the trolley's
    acceleration under a known applied force |F| <= F_b, with |friction| <= ``friction``
    [N]: ``max_F A(F) + A(friction - F)`` with A the acceleration bound of
    :func:`_acceleration_bound` (convex in F, so the largest is at F = +-F_b)."""
    f_b = gp[GP_FB]
    return max(_acceleration_bound(f, gp) + _acceleration_bound(friction - f, gp)
               for f in (-f_b, f_b))


def observer_window(gp: np.ndarray) -> int:
    """Longest window [samples] the observer tries: three times the window ``h*`` that
    minimises its error bound ``4 e_x / h + W h / 2`` (W: :func:`acceleration_width`
    without friction), at least 2 and at most :data:`OBS_MAX`."""
    w = acceleration_width(gp, 0.0)
    h_star = math.sqrt(8.0 * gp[GP_EX] / w) if w > 0 else 0.0
    return int(min(OBS_MAX, max(2, math.ceil(3.0 * h_star / gp[GP_T]))))


def observer_error_bound(gp: np.ndarray, friction: float, samples: int) -> float:
    """A-priori bound [m/s] on how far the observer's upper bound on the velocity
    (:func:`_velocity_bound`) can lie above the true velocity, with |friction| <=
    ``friction`` [N] and ``samples`` >= 1 earlier measurements in its window, spaced by
    at least T - J (docs/GUARD.md, "The observer"): for each window length h,
    ``max(4 e_x / h + W h / 2, (W + a1) h)``; the smallest over the window lengths.
    (The same holds for the lower bound, mirrored.)"""
    w = acceleration_width(gp, friction)
    a1 = gp[GP_A1]
    h_min = gp[GP_T] - gp[GP_J]
    best = np.inf
    for n in range(1, samples + 1):
        lo_h = n * h_min
        hi_h = n * gp[GP_T] + gp[GP_J]
        # the bound of a window of n samples for its worst length in [lo_h, hi_h]: both
        # terms are convex in h, so the largest is at an end
        worst = max(max(4.0 * gp[GP_EX] / h + 0.5 * w * h, (w + a1) * h)
                    for h in (lo_h, hi_h))
        best = min(best, worst)
    return float(best)


@kernel
def _push(x, v, a, dt):
    """Advance the forward-motion bound (x, v >= 0) by ``dt`` under acceleration ``a``;
    a deceleration stops it at v = 0 (friction can stop a motion but never reverse it)."""
    if dt <= 0.0:
        return x, v
    if a >= 0.0 or v + a * dt >= 0.0:
        return x + v * dt + 0.5 * a * dt * dt, max(v + a * dt, 0.0)
    return x + v * v / (-2.0 * a), 0.0


@kernel
def worst_reach(x0, v0, latency, a_pre, T, a_c, a2):
    """Largest position reachable [m] from position <= x0 and velocity <= v0.

    Pushed with at most ``a_pre`` during ``latency`` (commands already issued, the drive's
    transition), then with at most ``a_c`` (the candidate's worst case) for ``T``, then
    braked with ``a2`` (> 0) until it stops.  Only forward motion counts: friction can
    stop a backward motion but never reverse it, so the velocity bound is clipped at zero.
    """
    x, v = _push(x0, max(v0, 0.0), a_pre, latency)
    x, v = _push(x, v, a_c, T)
    return x + v * v / (2.0 * a2)


@kernel
def _acceleration_bound(force, gp):
    """Largest acceleration [m/s^2] towards +x under an applied force <= ``force``."""
    num = force + gp[GP_DMAX]
    return num / gp[GP_M_LO] if num > 0.0 else num / gp[GP_M_HI]


@kernel
def _is_braking(f, gp):
    """Whether the (mirrored) force ``f`` is full braking -F_b (as the guard outputs it)."""
    return f <= -gp[GP_FB] * (1.0 - 1e-12)


@kernel
def _hist(gw, age):
    """The guard's output and its sampling instant ``age`` samples ago (1 = the last)."""
    i = (int(gw[GW_HEAD]) - age) % GW_HIST_MAX
    return gw[GW_F0 + i], gw[GW_T0 + i]


@kernel
def _segment(x, v, t_a, t_b, f, brake_from, gp):
    """Advance the bound over [t_a, t_b) while the (mirrored) command ``f`` is in effect.

    Without drive dynamics the applied force is ``f`` itself.  With lag or slew it is only
    known to be <= F_b, except after ``brake_from`` (the start of a run of full-braking
    commands plus the drive's transition time), from when it is <= -beta F_b.
    """
    if t_b <= t_a:
        return x, v
    if gp[GP_DRIVE_DYN] == 0.0:
        return _push(x, v, _acceleration_bound(f, gp), t_b - t_a)
    a_brake = _acceleration_bound(-gp[GP_BETA] * gp[GP_FB], gp)
    if brake_from >= t_b:
        return _push(x, v, gp[GP_A1], t_b - t_a)
    if brake_from <= t_a:
        return _push(x, v, a_brake, t_b - t_a)
    x, v = _push(x, v, gp[GP_A1], brake_from - t_a)
    return _push(x, v, a_brake, t_b - brake_from)


@kernel
def _reach(x_m, v_m, force, t, sign, gw, gp, inflate, x_cap=np.inf, v_cap=np.inf):
    """Worst-case reach [m] towards ``sign`` (+1: +chi, -1: -chi, in mirrored coordinates
    ``x_m``, ``v_m``, ``force`` already multiplied by ``sign``) when ``force`` is commanded
    at the sampling instant ``t``.

    The bound starts at the instant the measurement was taken (the sampling instant of
    sample ``k - n_s``, which the guard recorded: jitter included), and integrates every
    command in the pipeline over exactly the interval it acts after that instant (command
    r from ``s_r + D_a`` to ``s_{r+1} + D_a``; zero force before the first one), then the
    candidate from ``t + D_a`` to the latest instant the next command can take effect,
    ``(k+1) T + J + D_a``, then full braking until the velocity bound is zero.  When the
    needed history is longer than the guard keeps, every force in the window is bounded by
    F_b instead (from the earliest possible measurement instant).

    ``x_cap``, ``v_cap``: other upper bounds on the state at the measurement instant (the
    continued plan of the last accepted command, :func:`_plan_state`); the smaller bound
    is used.
    """
    e_v = gp[GP_EV] + gp[GP_JREL] * (abs(v_m) + gp[GP_EV])
    x = min(x_m + inflate * gp[GP_EX], x_cap)
    v = max(min(v_m + inflate * e_v, v_cap), 0.0)
    T = gp[GP_T]
    d_a = gp[GP_DA]
    l_d = gp[GP_LDRIVE]
    k = int(gw[GW_K])
    n_s = int(gp[GP_NS])
    m = max(k - n_s, 0)  # the sample whose measurement this is
    t_start = t + d_a  # the candidate takes effect
    t_next = (k + 1) * T + gp[GP_J] + d_a  # latest effect of the next decision
    dyn = gp[GP_DRIVE_DYN] != 0.0
    run_start = np.inf  # effect instant of the current run of full-braking commands
    if gp[GP_HIST] < 0.0:
        # history-free: from the earliest instant the measurement can have been taken
        x, v = _push(x, v, gp[GP_A1], t_start - m * T)
        if dyn:
            x, v = _push(x, v, gp[GP_A1], t_next - t_start + l_d)
        else:
            x, v = _push(x, v, _acceleration_bound(force, gp), t_next - t_start)
        return x + v * v / (2.0 * gp[GP_A2])
    t_m = t if m == k else _hist(gw, k - m)[1]
    lo = max(m - int(gp[GP_NBACK]), 0)
    if lo == 0:
        # nothing was commanded before the first sample: the drive applies 0 N until the
        # first command takes effect
        s_0 = t if k == 0 else _hist(gw, k)[1]
        x, v = _segment(x, v, t_m, s_0 + d_a, 0.0, np.inf, gp)
    for r in range(lo, k):
        f_r, s_r = _hist(gw, k - r)
        f_r *= sign
        s_n = t if r == k - 1 else _hist(gw, k - r - 1)[1]
        if _is_braking(f_r, gp):
            if run_start == np.inf:
                run_start = s_r + d_a
        else:
            run_start = np.inf
        x, v = _segment(x, v, max(t_m, s_r + d_a), s_n + d_a, f_r, run_start + l_d, gp)
    if not dyn:
        x, v = _push(x, v, _acceleration_bound(force, gp), t_next - t_start)
    elif _is_braking(force, gp):
        if run_start == np.inf:
            run_start = t_start
        x, v = _push(x, v, gp[GP_A1], run_start + l_d - max(t_m, t_start))
    else:
        x, v = _push(x, v, gp[GP_A1], t_next - t_start + l_d)
    return x + v * v / (2.0 * gp[GP_A2])


@kernel
def guard_margin(x_m, v_m, force, t, gp, gw, inflate=1.0, sign=1.0, x_cap=np.inf,
                 v_cap=np.inf):
    """Distance [m] left between the worst-case reach and the limit towards ``sign`` (+1:
    +chi; -1: -chi, with ``x_m``, ``v_m``, ``force`` given in mirrored coordinates, i.e.
    multiplied by -1) when ``force`` is commanded at the sampling instant ``t`` (negative:
    unsafe).

    ``inflate`` scales the measurement-error bounds.  A command is *accepted* only with
    ``inflate = 3``: the next sample's plain bounds (``x_m' + e_x``, ``v_m' + e_v``) can
    exceed the true state by one error and the true state can exceed this sample's
    measurement by another, so a command certified from ``x_m + 3 e_x``, ``v_m + 3 e_v``
    leaves full braking certifiable at the next sample.
    """
    return gp[GP_CHI] - gp[GP_MARGIN] - _reach(x_m, v_m, force, t, sign, gw, gp, inflate,
                                                x_cap, v_cap)


def far_distance(gp: np.ndarray, speed: float) -> float:
    """Distance from the rail limit [m] beyond which the guard passes every command
    untouched, for a measured speed ``speed`` [m/s] towards that limit: the worst-case
    reach with the largest force in the pipeline and commanded, from the bounds inflated
    as for acceptance."""
    e_v = gp[GP_EV] + gp[GP_JREL] * (abs(speed) + gp[GP_EV])
    return worst_reach(ACCEPT * gp[GP_EX], abs(speed) + ACCEPT * e_v, gp[GP_L], gp[GP_A1],
                       gp[GP_T], gp[GP_A1], gp[GP_A2]) + gp[GP_MARGIN]


@kernel
def _largest_safe(x_m, v_m, f_lo, f_hi, t, sign, gp, gw, v_cap=np.inf):
    """Largest force in [f_lo, f_hi] whose margin towards ``sign`` is positive (mirrored
    coordinates), or NaN when even f_lo is not; the margin decreases with the force, so
    bisection finds it.  ``v_cap``: the observer's velocity bound."""
    if guard_margin(x_m, v_m, f_lo, t, gp, gw, ACCEPT, sign, np.inf, v_cap) <= 0.0:
        return np.nan
    if guard_margin(x_m, v_m, f_hi, t, gp, gw, ACCEPT, sign, np.inf, v_cap) > 0.0:
        return f_hi
    for _ in range(BISECTIONS):
        mid = 0.5 * (f_lo + f_hi)
        if guard_margin(x_m, v_m, mid, t, gp, gw, ACCEPT, sign, np.inf, v_cap) > 0.0:
            f_lo = mid
        else:
            f_hi = mid
    return f_lo


@kernel
def _margins(x_m, v_m, force, t, gp, gw, inflate, cap):
    """(+chi margin, -chi margin) [m] for ``force`` commanded now; ``cap`` = (x, v
    towards +chi, x, v towards -chi) are other upper bounds at the measurement instant."""
    return (guard_margin(x_m, v_m, force, t, gp, gw, inflate, 1.0, cap[0], cap[1]),
            guard_margin(-x_m, -v_m, -force, t, gp, gw, inflate, -1.0, cap[2], cap[3]))


@kernel
def _max_min(x_m, v_m, t, gp, gw, cap):
    """The force in [-F_b, F_b] that maximises the smaller of the two margins (the +chi
    margin decreases with F, the -chi margin increases: bisection on their difference)."""
    f_b = gp[GP_FB]
    lo = -f_b
    hi = f_b
    up, down = _margins(x_m, v_m, lo, t, gp, gw, 1.0, cap)
    if up <= down:
        return lo
    up, down = _margins(x_m, v_m, hi, t, gp, gw, 1.0, cap)
    if up >= down:
        return hi
    for _ in range(BISECTIONS):
        mid = 0.5 * (lo + hi)
        up, down = _margins(x_m, v_m, mid, t, gp, gw, 1.0, cap)
        if up > down:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@kernel
def _plan_state(x, v, sign, t_to, gw, gp):
    """Advance the start bounds (x, v) of the last accepted certificate (towards ``sign``,
    mirrored) from its measurement instant to ``t_to`` through the commands recorded since
    (the same integration as :func:`_reach`): an upper bound on the true state at
    ``t_to`` while that certificate's assumptions hold.  (inf, inf) when the history no
    longer reaches back to it."""
    k = int(gw[GW_K])
    n_s = int(gp[GP_NS])
    k_c = int(gw[GW_C_K])
    lo = max(max(k_c - n_s, 0) - int(gp[GP_NBACK]), 0)
    if gp[GP_HIST] < 0.0 or k - lo > min(int(gw[GW_COUNT]), GW_HIST_MAX) or k == 0:
        return np.inf, np.inf
    d_a = gp[GP_DA]
    l_d = gp[GP_LDRIVE]
    t_from = gw[GW_C_T]
    v = max(v, 0.0)
    if lo == 0:
        s_0 = _hist(gw, k)[1]
        x, v = _segment(x, v, t_from, min(s_0 + d_a, t_to), 0.0, np.inf, gp)
    run_start = np.inf
    for r in range(lo, k):
        f_r, s_r = _hist(gw, k - r)
        f_r *= sign
        if _is_braking(f_r, gp):
            if run_start == np.inf:
                run_start = s_r + d_a
        else:
            run_start = np.inf
        if r == k - 1:
            break  # the last command acts from s_{k-1} + D_a, after t_to's commands below
        s_n = _hist(gw, k - r - 1)[1]
        x, v = _segment(x, v, max(t_from, s_r + d_a), min(s_n + d_a, t_to), f_r,
                        run_start + l_d, gp)
    f_r, s_r = _hist(gw, 1)
    x, v = _segment(x, v, max(t_from, s_r + d_a), t_to, sign * f_r, run_start + l_d, gp)
    return x, v


@kernel
def _velocity_bound(sign, t, gw, gp):
    """Upper bound [m/s] on ``sign`` times the true velocity at the instant the current
    measurement was taken, from the encoder positions and the forces the guard applied
    (the model-based observer, docs/GUARD.md "The observer"); inf when it has no window.

    For an earlier measurement ``y_i`` (instant ``t_i``, ``h = t_m - t_i``) and ``A(r)``
    the acceleration bound under the force in effect at ``r`` (:func:`_acceleration_bound`,
    friction-free, mirrored), two bounds hold:

    * ``U_i = (y_m - y_i + 2 e_x + int_{t_i}^{t_m} (r - t_i) A(r) dr) / h``, if the
      velocity was >= 0 over [t_i, t_m] (friction then opposes: the true acceleration is
      at most ``A``; integrate twice);
    * ``B_i = max_{s in [t_i, t_m]} int_s^{t_m} A(r) dr`` (>= 0), if it was not: after the
      last instant s* at which it was < 0 it is >= 0, so it is 0 at s* and grows by at
      most ``int_{s*}^{t_m} A``.

    So ``v(t_m) <= max(U_i, B_i)`` for every i, and the bound is the smallest of these
    over the window.  Friction needs no bound (it is validated to oppose the motion).
    Only without drive lag or slew (the applied force is then exactly the recorded
    output) and while the window's commands are kept.
    """
    if gp[GP_OBS] == 0.0:
        return np.inf
    k = int(gw[GW_K])
    m = k - int(gp[GP_NS])
    if m < 1:
        return np.inf
    count = int(gw[GW_COUNT])
    # the earliest measurement whose window's commands are all kept (every command since
    # the start while fewer than GW_HIST_MAX were issued)
    i_lo = max(m - int(gp[GP_OBS_N]), 0)
    if count < k:
        i_lo = max(i_lo, k - count + int(gp[GP_NBACK]))
    if i_lo > m - 1:
        return np.inf
    t_m = t if m == k else gw[GW_T0 + m % GW_HIST_MAX]
    y_m = sign * gw[GW_Y0 + m % GW_HIST_MAX]
    two_ex = 2.0 * gp[GP_EX]
    d_a = gp[GP_DA]
    best = np.inf
    i0 = 0.0  # int_b^{t_m} A
    j1 = 0.0  # int_b^{t_m} (r - t_m) A dr
    b_max = 0.0  # max of int_s^{t_m} A over s in [b, t_m]
    b = t_m  # the walk goes backwards in time from t_m; b is where it stands
    i = m - 1
    r = k - 1  # the command whose interval is examined
    while i >= i_lo:
        if r >= 0:
            if r < k - count:
                break  # (not kept: cannot happen with i_lo above)
            a_start = gw[GW_T0 + r % GW_HIST_MAX] + d_a
            f = sign * gw[GW_F0 + r % GW_HIST_MAX]
        else:
            a_start = -np.inf  # nothing commanded before the first command: 0 N
            f = 0.0
        if a_start >= b:
            r -= 1
            continue
        acc = _acceleration_bound(f, gp)
        while i >= i_lo:
            t_i = gw[GW_T0 + i % GW_HIST_MAX]
            if t_i < a_start:
                break
            i0_i = i0 + acc * (b - t_i)
            j1_i = j1 + 0.5 * acc * ((b - t_m) ** 2 - (t_i - t_m) ** 2)
            h = t_m - t_i
            if h > 0.0:
                u = (y_m - sign * gw[GW_Y0 + i % GW_HIST_MAX] + two_ex + j1_i + h * i0_i) / h
                best = min(best, max(u, max(b_max, i0_i)))
            i -= 1
        if r < 0:
            break
        i0 += acc * (b - a_start)
        j1 += 0.5 * acc * ((b - t_m) ** 2 - (a_start - t_m) ** 2)
        b_max = max(b_max, i0)
        b = a_start
        r -= 1
    return best


@kernel
def _rebase(xu, vu, xd, vd, t_m, gw, gp):
    """Move the start of the continued certificate to the current measurement instant
    ``t_m`` (its plan advanced there: ``xu, vu, xd, vd`` from :func:`_plan_state`) once it
    is :data:`REBASE_AFTER` samples old, so that the plan stays within the kept history
    however long the braking lasts.  Without drive dynamics the advanced plan is the same
    integration split in two (exact); with them it is at least as large (a run of braking
    commands is then only credited from the new start), so it remains an upper bound."""
    k = int(gw[GW_K])
    # the plan needs the commands from max(k_c - n_s, 0) - n_back on: re-base before
    # they drop out of the GW_HIST_MAX kept (every sample when the pipeline is long)
    if k - int(gw[GW_C_K]) < min(REBASE_AFTER, GW_HIST_MAX - int(gp[GP_HIST]) - 2):
        return
    if not (math.isfinite(xu) or math.isfinite(xd)):
        return
    gw[GW_C_T] = t_m
    gw[GW_C_K] = float(k)
    gw[GW_C_XU] = xu
    gw[GW_C_VU] = vu
    gw[GW_C_XD] = xd
    gw[GW_C_VD] = vd


@kernel
def _record(gw, force, t):
    """Keep ``force`` (the guard's output at the sampling instant ``t``) in the history."""
    head = int(gw[GW_HEAD])
    gw[GW_F0 + head] = force
    gw[GW_T0 + head] = t
    gw[GW_HEAD] = (head + 1) % GW_HIST_MAX
    gw[GW_COUNT] = min(gw[GW_COUNT] + 1.0, float(GW_HIST_MAX))
    gw[GW_K] += 1.0
    return force


@kernel
def _measurement_instant(t, gw, gp):
    """The instant [s] the measurement of the current sample (at ``t``) was taken."""
    k = int(gw[GW_K])
    m = max(k - int(gp[GP_NS]), 0)
    if m == k:
        return t
    if k - m > int(gw[GW_COUNT]):
        return m * gp[GP_T]  # earliest possible (only in the history-free case)
    return _hist(gw, k - m)[1]


@kernel
def _certify(x_m, xdot_m, t, gp, gw, v_up=np.inf, v_down=np.inf):
    """Keep the start bounds of the certificate of a command accepted now (both limits,
    mirrored, inflated as for acceptance, or the observer's bounds ``v_up``, ``v_down``
    where smaller) and mark both plans as continued."""
    e_v = gp[GP_EV] + gp[GP_JREL] * (abs(xdot_m) + gp[GP_EV])
    gw[GW_C_T] = _measurement_instant(t, gw, gp)
    gw[GW_C_K] = gw[GW_K]
    gw[GW_C_XU] = x_m + ACCEPT * gp[GP_EX]
    gw[GW_C_VU] = max(min(xdot_m + ACCEPT * e_v, v_up), 0.0)
    gw[GW_C_XD] = -x_m + ACCEPT * gp[GP_EX]
    gw[GW_C_VD] = max(min(-xdot_m + ACCEPT * e_v, v_down), 0.0)
    gw[GW_STRONG] = 1.0
    gw[GW_STRONG_DOWN] = 1.0


@kernel
def failsafe_force(x_m, xdot_m, gp):
    """The fail-safe command [N]: a velocity loop with a position term towards the middle
    of the rail, clipped to +-F_b, and never towards the nearer limit (for ``x_m > 0`` it
    is <= 0, for ``x_m < 0`` >= 0), so a swing force or a delayed velocity cannot make the
    fail-safe itself push the trolley outwards."""
    f_b = gp[GP_FB]
    f = min(f_b, max(-f_b, -gp[GP_FAILSAFE_GAIN] * xdot_m - gp[GP_FAILSAFE_KX] * x_m))
    if x_m > 0.0:
        return min(f, 0.0)
    if x_m < 0.0:
        return max(f, 0.0)
    return f


@kernel
def _start_peak_ok(x_m, t, gp):
    """Whether the trolley cannot have reached either limit before the first sample.

    Until the first command the drive applies 0 N.  The largest position over [0, t] is
    the start (inside the rail: checked by the simulator) or an interior peak where the
    velocity is zero; from that peak to the measurement at ``t`` the trolley can only
    retreat with at most D_max / M_lo (friction opposes the retreat), so the peak is at
    most ``x_m + e_x + D_max t^2 / (2 M_lo)``.
    """
    back = 0.5 * gp[GP_DMAX] / gp[GP_M_LO] * t * t + gp[GP_EX]
    lim = gp[GP_CHI] - gp[GP_MARGIN]
    return x_m + back < lim and -x_m + back < lim


@kernel
def guard_filter(command, t, x_m, xdot_m, theta_m, gp, gw, acc):
    """The guard's output force [N] for the controller's ``command`` at the sampling
    instant ``t``.

    Passes ``command`` (clipped to +-F_b) when both ends of the rail stay reachable-safe;
    otherwise returns the force closest to it that keeps both safe.  When no force does,
    it returns the force that maximises the smaller margin; at the first sample that means
    the start is not recoverable under the stated bounds (flag 256), later it means the
    argument failed under the stated bounds or a bound was left (flag 64).  A non-finite
    command is treated as full braking away from the nearer limit would be: it never
    passes.  ``gw`` keeps the guard's own recent outputs and their instants (the commands
    still in the pipeline); the guard slots of ``acc`` record what it did.
    """
    f_b = gp[GP_FB]
    acc[M_G_ON] = 1.0
    # keep the encoder position by the index of the sample it was taken at (the observer)
    gw[GW_Y0 + max(int(gw[GW_K]) - int(gp[GP_NS]), 0) % GW_HIST_MAX] = x_m
    first = gw[GW_K] == 0.0
    if first and not _start_peak_ok(x_m, t, gp):
        acc[M_G_FLAGS] = float(int(acc[M_G_FLAGS]) | FLAG_START)
    if not math.isnan(acc[M_G_FAILSAFE]):
        return _record(gw, failsafe_force(x_m, xdot_m, gp), t)
    swing_out = abs(theta_m) > gp[GP_TH_B] + gp[GP_TH_ALLOW]
    if gp[GP_A2] <= 0.0 or swing_out or abs(x_m) >= gp[GP_CHI] + gp[GP_EX]:
        acc[M_G_FAILSAFE] = t
        flag = 32 if (swing_out or gp[GP_A2] <= 0.0) else 128
        acc[M_G_FLAGS] = float(int(acc[M_G_FLAGS]) | flag)
        return _record(gw, failsafe_force(x_m, xdot_m, gp), t)
    f = min(f_b, max(-f_b, command))
    # the observer's upper bounds on the velocity towards +chi and towards -chi at the
    # measurement instant (inf without a window): valid upper bounds on the true state,
    # used beside xdot_m + e_v wherever they are smaller
    v_up = _velocity_bound(1.0, t, gw, gp)
    v_down = _velocity_bound(-1.0, t, gw, gp)
    obs_cap = (np.inf, v_up, np.inf, v_down)
    up, down = _margins(x_m, xdot_m, f, t, gp, gw, ACCEPT, obs_cap)
    if up > 0.0 and down > 0.0:
        _certify(x_m, xdot_m, t, gp, gw, v_up, v_down)
        return _record(gw, f, t)
    out = np.nan
    if up <= 0.0:
        # +chi side wants less
        cand = _largest_safe(x_m, xdot_m, -f_b, f, t, 1.0, gp, gw, v_up)
        if not math.isnan(cand) and guard_margin(-x_m, -xdot_m, -cand, t, gp, gw, ACCEPT,
                                                 -1.0, np.inf, v_down) > 0.0:
            out = cand
    else:
        # -chi wants more
        cand = -_largest_safe(-x_m, -xdot_m, -f_b, -f, t, -1.0, gp, gw, v_down)
        if not math.isnan(cand) and guard_margin(x_m, xdot_m, cand, t, gp, gw, ACCEPT,
                                                 1.0, np.inf, v_up) > 0.0:
            out = cand
    if not math.isnan(out):
        _certify(x_m, xdot_m, t, gp, gw, v_up, v_down)
    else:
        # no command passes the inflated check: continue the last plan (braking).  The
        # plan of the last accepted command is itself an upper bound on the state now
        # (while it is continued); the smaller of it and the plain bounds is used
        t_m = _measurement_instant(t, gw, gp)
        xu, vu = np.inf, np.inf
        xd, vd = np.inf, np.inf
        if gw[GW_STRONG] != 0.0:
            xu, vu = _plan_state(gw[GW_C_XU], gw[GW_C_VU], 1.0, t_m, gw, gp)
        if gw[GW_STRONG_DOWN] != 0.0:
            xd, vd = _plan_state(gw[GW_C_XD], gw[GW_C_VD], -1.0, t_m, gw, gp)
        _rebase(xu, vu, xd, vd, t_m, gw, gp)
        cap = (xu, min(vu, v_up), xd, min(vd, v_down))
        out = _max_min(x_m, xdot_m, t, gp, gw, cap)
        up, down = _margins(x_m, xdot_m, out, t, gp, gw, 1.0, cap)
        if min(up, down) <= 0.0:
            # the +chi plan of the last accepted command is full braking -F_b from the
            # next sample on, and it covers that braking from the plain bounds of every
            # later sample while it is continued (the same for -chi and +F_b): failing
            # that breaks the argument (flag 64).  When each limit can still be protected
            # but not both at once, the limits conflict (flag 512: a limitation, below)
            up_b = guard_margin(x_m, xdot_m, -f_b, t, gp, gw, 1.0, 1.0, xu, vu)
            down_b = guard_margin(-x_m, -xdot_m, -f_b, t, gp, gw, 1.0, -1.0, xd, vd)
            if (gw[GW_STRONG] != 0.0 and up_b <= 0.0) or (gw[GW_STRONG_DOWN] != 0.0
                                                          and down_b <= 0.0):
                acc[M_G_FLAGS] = float(int(acc[M_G_FLAGS]) | 64)
            elif first:
                # no certificate at all: the start is not recoverable under the bounds
                acc[M_G_FLAGS] = float(int(acc[M_G_FLAGS]) | FLAG_START)
            elif up_b > 0.0 and down_b > 0.0:
                acc[M_G_FLAGS] = float(int(acc[M_G_FLAGS]) | FLAG_CONFLICT)
        # a plan stays continued only while its braking force is the output
        if out != -f_b:
            gw[GW_STRONG] = 0.0
        if out != f_b:
            gw[GW_STRONG_DOWN] = 0.0
        # (a start certified only by the plain bounds is safe while braking continues;
        # the plain check may then fail later by measurement error alone: not a flag)
    acc[M_G_INTERVENTIONS] += 1.0
    if math.isnan(acc[M_G_FIRST]):
        acc[M_G_FIRST] = t
    return _record(gw, out, t)


@kernel
def guard_check_truth(x, xdot, theta, thetadot, xdot_true_measured, xdot_m, gp, acc):
    """Simulator-side check, at a sampling instant, that the run stays inside the guard's
    assumptions (the guard never sees these true values)."""
    flags = int(acc[M_G_FLAGS]) | int(gp[GP_FLAGS0])
    e_v = gp[GP_EV] + gp[GP_JREL] * (abs(xdot_m) + gp[GP_EV])
    if abs(xdot_m - xdot_true_measured) > e_v * (1.0 + 1e-9) + 1e-12:
        flags |= 16
    acc[M_G_FLAGS] = float(flags)
    guard_check_swing(theta, thetadot, gp, acc)


@kernel
def guard_check_swing(theta, thetadot, gp, acc):
    """Simulator-side check of the swing bounds, at every integration node (a swing can
    exceed its bound between two samples)."""
    if abs(theta) > gp[GP_TH_B] or abs(thetadot) > gp[GP_W_B]:
        flags = int(acc[M_G_FLAGS])
        if abs(theta) > gp[GP_TH_B]:
            flags |= 4
        if abs(thetadot) > gp[GP_W_B]:
            flags |= 8
        acc[M_G_FLAGS] = float(flags)


@kernel
def guard_check_rope(l, lddot, gp, acc):
    """Simulator-side check of the moving rope (hoisting crane), at every integration
    node: the rope length within ``guard.rope_length`` (flag 1024) and its acceleration
    within ``guard.hoist_acceleration`` (flag 2048; a relative 1e-9 and 1e-12 m/s^2 of
    rounding allowed), the bounds the guard's argument assumes for it."""
    flags = int(acc[M_G_FLAGS])
    if l < gp[GP_L_LO] or l > gp[GP_L_HI]:
        flags |= FLAG_ROPE_RANGE
    if abs(lddot) > gp[GP_AH] * (1.0 + 1e-9) + 1e-12:
        flags |= FLAG_ROPE_ACCEL
    acc[M_G_FLAGS] = float(flags)


@kernel
def guard_check_start(x, gp, acc):
    """Simulator-side check that the run starts inside the rail (the guard's argument
    covers the time before its first command from the first measurement on, and assumes
    the start itself is inside)."""
    if abs(x) >= gp[GP_CHI]:
        acc[M_G_FLAGS] = float(int(acc[M_G_FLAGS]) | FLAG_START)


def guard_off() -> np.ndarray:
    """The packed array of a disabled guard."""
    return np.zeros(N_GUARD)
