"""Runs on the hoisting crane: a scenario with ``[hoist] present = true``.

:meth:`antiswing.scenario.Scenario.simulate` comes here when the scenario has a hoist.  The
run is the one compiled sampled loop of both plants, :func:`antiswing.loop.run_crane` with
the packed hoist (generated per trolley law by :func:`antiswing.laws.loops_for`, the same
module the fixed rope runs), so every compiled law (the built-ins, open loop, a user's
:class:`~antiswing.CompiledController`) runs on it unchanged, at the measured trolley
state, with its gains and nominal model unchanged.  A law that uses l and declares a
``measured_rope_slot`` (smc, lqr_scheduled, shaper, operator) reads the measured rope
length there every period; the others (adaptive, active, pd) do not use l at run time.  The rope length is driven by a hoist position
loop (:func:`antiswing.hoist_loop.hoist_command`) from ``initial_length`` to
``target_length`` (trapezoidal speed profile: ``acceleration``, ``speed``), or, when the ``[[open_loop]]`` breakpoints carry a
``hoist_force`` (all of them), by that profile open loop (held from each breakpoint, 0
before the first, clipped to the force limit); the trolley then follows the
``controller.kind`` as always (``open-loop``: the breakpoints' ``force``).

The result is the package's :class:`~antiswing.engine.SimulationResult`: ``state`` is the
fixed plant's four columns, and the hoist adds the channels ``rope_length`` [m],
``rope_rate`` [m/s], ``hoist_force`` [N] and ``rope_tension`` [N] to ``telemetry`` (so
``to_csv``, ``to_pandas`` and ``to_npz`` carry them).  The metrics are the fixed plant's,
on the trolley and the swing angle.

``simulation.mode = "continuous"`` puts the law and the hoist position loop inside the ODE
(:func:`_continuous`; its stop tests and rows are on the output grid only).  Campaigns run
hoisting samples through :func:`run_hoist_packed` (prange over the single-run kernels).

With ``[drive]``, ``[sensors]``, ``[timing]`` or the hoist's encoder and drive keys
(``hoist.encoder_resolution``, ``encoder_noise``, ``drive_lag``, ``drive_slew_rate``,
``drive_delay``) the run is the digital loop :func:`antiswing.loop.run_crane`:
the fixed-rope loop's kernels for the trolley's effects, the hoist encoder's reading for
the hoist loop and a law that reads the rope, the hoist command through the same drive
kernel (its delay, lag, slew rate and ``force_limit``).  The digital channels
(:data:`antiswing.digital.DIGITAL_CHANNELS`, ``rope_length_measured``, ``hoist_command``)
are added to ``telemetry``.

The rail guard (``[guard]``) runs in the digital loop as on the fixed rope, its argument
extended to the moving rope (docs/GUARD.md, "A moving rope": the rope within
``guard.rope_length``, its acceleration within ``guard.hoist_acceleration``, both checked
at every integration node, flags 1024 and 2048).

A Python controller (the baselines ``mpc``, ``nmpc``, ``planner``, ``cbf:X``, a user's
:class:`~antiswing.Controller`) runs in the digital loop's external mode
(:func:`_python_hoist_loop`), the law called from Python at each sampling instant on the
measured trolley state; one that wants the measured rope length defines
``set_rope_length(l)``, called with the encoder's reading before each call of ``law``
(the linear MPC does: :class:`antiswing.controllers.mpc.MPCController`).

In continuous mode a Python controller's law is called from Python inside the ODE (after
the rope-length hook, with the solver's l), the plant's part of the right side the
compiled loop's own kernel (:func:`antiswing.hoist_loop.hoist_plant_rhs`).

Not (yet) on the hoisting crane, each refused with a one-line error naming it: Python
controllers in the batch path (a campaign runs them one run at a time through
:func:`simulate_hoist`), ``Scenario.packed`` (the fixed rope's packing: the gym/stepping
API), and an open-loop hoist force in continuous mode.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import InputError
from .hoist import H_LMIN, H_LOCKED, HoistParams, pack_hoist
from .metrics import M_ROPE, M_T_PREV, N_METRICS, metrics_init, summarize
from .params import P_M, P_g, P_m, pack_plant

#: The engine keeps h * rate <= this (as :data:`antiswing.dynamics.RK4_STABLE_RATE`).
_STABLE = 2.0


def check_hoist_scenario(scn) -> None:
    """Refuse (``ValueError``, one line: the scenario's validator reports it) what the
    hoisting crane does not run yet, and an l(0) outside the hoist's length range."""
    hoist: HoistParams = scn.hoist
    if scn.simulation.mode == "continuous" and any(q.hoist_force is not None
                                                   for q in scn.open_loop):
        raise ValueError("open_loop.hoist_force is a step profile, not smooth enough for "
                         "an ODE solver: use simulation.mode = 'sampled'")
    if scn.simulation.mode == "continuous" and hoist.digital:
        raise ValueError("simulation.mode = 'continuous': the hoist encoder and drive keys "
                         "(hoist.encoder_*, hoist.drive_*) exist only in sampled mode")
    l0, _ = hoist.lengths(scn.plant.rope_length)
    if not hoist.min_length <= l0 <= hoist.max_length:
        raise ValueError(f"hoist.initial_length (default plant.rope_length) = {l0:g}: must "
                         f"be within [hoist.min_length, hoist.max_length] = "
                         f"[{hoist.min_length:g}, {hoist.max_length:g}]")
    if hoist.initial_length is not None and scn.plant.rope_length != hoist.initial_length:
        # two values of l(0): running either would silently ignore the other
        raise ValueError(f"plant.rope_length = {scn.plant.rope_length:g} and "
                         f"hoist.initial_length = {hoist.initial_length:g} differ: on the "
                         "hoisting crane both are the rope at t = 0; set them equal (or give "
                         "only plant.rope_length)")


def hoist_stiffest_rate(p, ph, position_gain: float, velocity_gain: float) -> float:
    """Largest rate [1/s] of the hoisting crane (with its position loop) RK4 must resolve.

    The rope axis' smallest effective mass is ``m_h + m M / (M + m)`` (the payload's share
    when the rope is horizontal and the trolley recoils); over it: the hoist friction's
    slope ``f_h0/eps_h + b_h`` and the loop's ``k_dl`` (real rates), and ``sqrt(k_pl/m)``
    (an imaginary pair); and the swing at the shortest rope, ``sqrt(g (M + m)/(M l_min))``.
    """
    from .hoist import H_BH, H_EPSH, H_FH0, H_MH

    M, m, g = p[P_M], p[P_m], p[P_g]
    m_eff = ph[H_MH] + m * M / (M + m)
    lam = (ph[H_FH0] / ph[H_EPSH] + ph[H_BH] + velocity_gain) / m_eff
    omega = math.sqrt(position_gain / m_eff)
    swing = math.sqrt(g * (M + m) / (M * ph[H_LMIN]))
    return max(lam, omega, swing)


@dataclass(frozen=True)
class HoistPacked:
    """Everything the compiled hoisting loop needs for one run, as flat arrays: what
    :func:`simulate_hoist` passes to :func:`antiswing.loop.run_crane` (ideal
    or digital), and what a campaign stacks, row by row, for
    :func:`run_hoist_packed` (so both paths call the kernel with the same numbers)."""

    pr: Any  # the trolley's PackedRun (plant at l(0), law, rail, drive, sensors, timing)
    ph: np.ndarray  # packed hoist (pack_hoist)
    hc: np.ndarray  # the hoist position loop (HC_* slots)
    hp: np.ndarray  # open-loop hoist force / stick profile ([n, t.., v..]) or [0]
    s0: np.ndarray  # [x, xdot, theta, thetadot, l, ldot] at t = 0
    substeps: int  # RK4 steps per period (raised to resolve the hoist's stiffest rate)
    digital: bool  # the digital loop (drive, sensors, timing, hoist encoder/drive)
    dgh: np.ndarray  # packed hoist encoder and drive (pack_hoist_digital), or [0]
    gp: np.ndarray | None  # packed rail guard (moving rope), None when it is off
    slot: int  # the law's measured_rope_slot, or -1
    acc0: np.ndarray  # the accumulator as metrics_init leaves it

    @property
    def group_key(self) -> tuple:
        """Runs with the same key can share one batch call."""
        pr = self.pr
        return ("hoist", pr.law, self.digital, self.gp is not None, pr.cp.shape[0],
                pr.z0.shape[0], self.hp.shape[0], pr.T, pr.n_periods, pr.max_swing, self.slot)


def pack_hoist_sample(scn, controller, external: bool = False) -> HoistPacked:
    """Pack one run of the hoisting scenario ``scn`` with the compiled ``controller``.

    With ``external`` the ``controller`` is a Python controller and the packing is that of
    :func:`antiswing.loop.run_crane`'s external mode (:func:`_python_hoist_loop`): the law is
    :class:`antiswing.stepping.ExternalLaw`, and the hoist's digital array is packed even
    when every effect is neutral (a Python controller always runs in the digital loop,
    which then equals the ideal loop bit for bit).  Such a packing is for
    :func:`simulate_hoist` only, not for the batch path."""
    from .engine import pack_run, release_of
    from .hoist import pack_hoist_digital
    from .hoist_loop import (
        HC_ACCEL,
        HC_INERTIA,
        HC_KD,
        HC_KP,
        HC_L0,
        HC_LF,
        HC_OPEN,
        HC_SPEED,
        HC_WEIGHT,
        N_HC,
    )

    if not controller.is_compiled() and not external:
        raise InputError(f"controller '{controller.name}' ({type(controller).__name__}) is a "
                         "Python controller: the hoisting crane's batch path runs compiled "
                         "laws only (simulate runs a Python controller, one run at a time)")
    hoist: HoistParams = scn.hoist
    settings = scn.simulation
    l0, lf = hoist.lengths(scn.plant.rope_length)
    plant = scn.plant.model_copy(update={"rope_length": l0})
    digital = scn.digital_effects or hoist.digital or scn.guard.enabled
    if external:
        from .stepping import packed_external

        pr = packed_external(plant, scn.friction, scn.rail, scn.initial, settings,
                             scn.disturbance, scn.drive, scn.sensors, scn.timing)
    else:
        pr = pack_run(controller, plant, scn.friction, scn.rail, scn.initial, settings,
                      scn.disturbance, scn.drive, scn.sensors, scn.timing)
    p = pack_plant(plant, scn.friction)
    ph = pack_hoist(hoist, locked=hoist.locked)
    substeps = pr.substeps
    if not hoist.locked:
        rate = hoist_stiffest_rate(p, ph, hoist.position_gain, hoist.velocity_gain)
        substeps = max(substeps, math.ceil(pr.T * rate / _STABLE - 1e-12))
    model = scn.model_params
    hc = np.zeros(N_HC)
    hc[HC_L0] = l0
    hc[HC_LF] = lf
    hc[HC_SPEED] = hoist.speed
    hc[HC_KP] = hoist.position_gain
    hc[HC_KD] = hoist.velocity_gain
    hc[HC_WEIGHT] = model.payload_mass * model.gravity
    hc[HC_ACCEL] = hoist.acceleration
    hc[HC_INERTIA] = model.payload_mass + hoist.equivalent_mass
    points = [q for q in scn.open_loop if q.hoist_force is not None]
    if points:  # [[open_loop]] hoist_force = ...: the hoist is driven open loop
        hc[HC_OPEN] = 1.0
        hp = np.array([float(len(points)), *(q.time for q in points),
                       *(q.hoist_force for q in points)])
    elif scn.operator and scn.operator[0].hoist_velocity is not None:
        # [[operator]] hoist_velocity = ...: the hoist loop follows the stick's demand
        hc[HC_OPEN] = 2.0
        hp = np.array([float(len(scn.operator)), *(q.time for q in scn.operator),
                       *(q.hoist_velocity for q in scn.operator)])
    else:
        hp = np.zeros(1)
    s0 = np.concatenate([pr.s0, [l0, 0.0]])
    acc = np.zeros(N_METRICS)
    metrics_init.py_func(acc, scn.rail.limit, scn.rail.target, l0,
                         *release_of(controller).values())
    return HoistPacked(pr=pr, ph=ph, hc=hc, hp=hp, s0=s0, substeps=int(substeps),
                       digital=bool(digital),
                       dgh=(pack_hoist_digital(hoist, pr.T) if digital or external
                            else np.zeros(1)),
                       gp=_hoist_guard(scn, plant) if digital else None,
                       slot=-1 if external else _rope_slot(controller, hoist), acc0=acc)


def simulate_hoist(scn, controller, record: bool = True):
    """Run the hoisting scenario ``scn`` with the compiled ``controller`` (the trolley law).

    Returns
    -------
    SimulationResult
        With the hoist channels in ``telemetry``; ``info["hoist"]`` holds the packed hoist
        and ``info["substeps"]`` the RK4 steps per period actually taken.

    Notes
    -----
    A Python controller (:class:`~antiswing.Controller` with ``law`` in Python: the
    baselines ``mpc``, ``nmpc``, ``planner``, ``cbf:X``, a user's) runs in
    :func:`antiswing.loop.run_crane`'s external mode
    (:func:`_python_hoist_loop`), with the law called from Python at each sampling
    instant on the measured trolley state, exactly as on the fixed rope
    (:func:`antiswing.engine.simulate`).  The rope-length hook: if the controller has a
    method ``set_rope_length(l)``, it is called with the hoist encoder's reading l [m]
    (the telemetry's ``rope_length_measured``) right before each call of ``law``; with the
    hoist locked it is never called (the crane is then the fixed-rope one, and the run
    equals the fixed-rope run).

    Raises
    ------
    InputError
        A Python controller in continuous mode, or a bad return of its ``law`` (one line
        naming it).
    """
    from .engine import (
        SimulationResult,
        _status_message,
        _telemetry_units,
        check_record_size,
    )
    from .hoist_loop import HOIST_CHANNELS, HOIST_UNITS
    from .status import (
        REASON_HARD_STOP,
        REASON_NONFINITE_FORCE,
        REASON_ROPE_RANGE,
        REASON_SLACK_ROPE,
        REASON_SWING_LIMIT,
        STATUS_NAMES,
    )

    settings = scn.simulation
    check_record_size(settings, record)
    python = not controller.is_compiled()
    if python:
        # a Python controller that takes the run's rail and nominal model gets them (a
        # bound copy), as on the fixed rope
        from .engine import bind_controller

        l0, _ = scn.hoist.lengths(scn.plant.rope_length)
        controller, _ = bind_controller(
            controller, scn.rail, scn.model_params,
            scn.plant.model_copy(update={"rope_length": l0}), scn.friction)
    hk = pack_hoist_sample(scn, controller, external=python)
    pr, ph, hc, hp, s0, acc = hk.pr, hk.ph, hk.hc, hk.hp, hk.s0, hk.acc0.copy()
    digital, substeps = hk.digital, hk.substeps
    T = pr.T
    n = pr.n_periods
    units = _telemetry_units(controller)
    units.update(zip(HOIST_CHANNELS, HOIST_UNITS, strict=True))
    if settings.mode == "continuous":
        return _continuous(scn, controller, pr, ph, hc, s0, acc, units, record)
    rows = n + 1 if record else 1
    names = controller.telemetry_names
    t_out = np.zeros(rows)
    s_out = np.zeros((rows, 4))
    f_out = np.zeros(rows)
    h_out = np.zeros((rows, len(HOIST_CHANNELS)))
    tel = np.zeros((rows, max(1, len(names))))
    z = pr.z0.copy()
    mod = _hoist_loops(pr.law)
    # a law that reads the measured rope length gets it in its own copy of cp
    slot = hk.slot
    if python:
        from .digital import DIGITAL_CHANNELS
        from .engine import _EXTRA_UNITS, _internal0
        from .hoist_loop import HOIST_DIGITAL_CHANNELS, HOIST_DIGITAL_UNITS

        status, reason, done, z, tel, dig = _python_hoist_loop(
            controller, hk, _internal0(controller), record, acc, t_out, s_out, f_out, h_out,
            tel)
        channels = ()
        if digital:
            channels = (*DIGITAL_CHANNELS, *HOIST_DIGITAL_CHANNELS)
            units.update({nm: _EXTRA_UNITS[nm] for nm in DIGITAL_CHANNELS})
            units.update(zip(HOIST_DIGITAL_CHANNELS, HOIST_DIGITAL_UNITS, strict=True))
    elif digital:
        # the digital loop: the fixed-rope loop's drive, sensor, timing (and guard) kernels
        # with the hoist encoder and the hoist drive beside them
        from .digital import DIGITAL_CHANNELS
        from .engine import _EXTRA_UNITS
        from .hoist_loop import HOIST_DIGITAL_CHANNELS, HOIST_DIGITAL_UNITS, N_HOIST_DIGITAL

        dig = np.zeros((rows, N_HOIST_DIGITAL))
        status, reason, done = mod.run_crane(
            pr.p, ph, hc, hp, pr.cp.copy(), z, s0, T, substeps, n, pr.stop, pr.max_swing,
            pr.kick_period, pr.kick_rate, pr.dg, hk.dgh, pr.rng.copy(), hk.gp, record,
            t_out, s_out, f_out, h_out, tel if record else None, dig, acc, slot)
        channels = (*DIGITAL_CHANNELS, *HOIST_DIGITAL_CHANNELS)
        units.update({nm: _EXTRA_UNITS[nm] for nm in DIGITAL_CHANNELS})
        units.update(zip(HOIST_DIGITAL_CHANNELS, HOIST_DIGITAL_UNITS, strict=True))
    else:
        # the same loop, ideal: rng=None and gp=None make numba prune every effect
        from .digital import N_DIGITAL
        from .hoist_loop import N_HOIST_DIGITAL

        dig = np.zeros((rows, N_HOIST_DIGITAL))  # (filled, not shown: no effect acted)
        neutral = np.zeros(N_DIGITAL)  # no effect, no delay (as the ideal batch passes)
        status, reason, done = mod.run_crane(
            pr.p, ph, hc, hp, pr.cp.copy(), z, s0, T, substeps, n, pr.stop, pr.max_swing,
            pr.kick_period, pr.kick_rate, neutral, neutral, None, None, record, t_out, s_out,
            f_out, h_out, tel if record else None, dig, acc, slot)
        channels = ()
    if record:
        t_out, s_out, f_out = t_out[:done], s_out[:done], f_out[:done]
        telemetry = {nm: tel[:done, i].copy() for i, nm in enumerate(names)}
        for i, nm in enumerate(HOIST_CHANNELS):
            telemetry[nm] = h_out[:done, i].copy()
        for i, nm in enumerate(channels):
            telemetry[nm] = dig[:done, i].copy()
    else:
        t_out, s_out, f_out, telemetry = np.zeros(0), np.zeros((0, 4)), np.zeros(0), {}
    if reason == REASON_NONFINITE_FORCE:
        t_stop = done * T
    else:
        t_stop = float(t_out[-1]) if record and done else max(done - 1, 0) * T
        if not record and reason in (REASON_HARD_STOP, REASON_SWING_LIMIT,
                                     REASON_SLACK_ROPE, REASON_ROPE_RANGE):
            t_stop = float(acc[M_T_PREV])
    return SimulationResult(
        time=t_out, state=s_out, force=f_out, telemetry=telemetry, metrics=summarize(acc),
        status=STATUS_NAMES[status], message=_status_message(status, reason, t_stop),
        mode="sampled", controller=controller.name, rail=scn.rail, scenario=scn,
        info={"internal_final": z if python else z[: len(controller.initial_internal())],
              "accumulator": acc,
              "periods": int(n), "reason": int(reason), "instants": int(done),
              "telemetry_units": units, "hoist": ph, "substeps": int(substeps)})


def _python_hoist_loop(controller, hk: HoistPacked, z0, record, acc, t_out, s_out, f_out,
                       h_out, tel):
    """The hoisting crane's loop for a Python controller:
    :func:`antiswing.loop.run_crane` itself, in its external mode, stopping
    at each sampling instant for the law, called from Python on what the sensors gave (as
    :func:`antiswing.engine._python_stepped_loop` drives the fixed-rope loop: the same
    :func:`antiswing.engine.call_law` checks, forward Euler on the internal state after
    each call but the last, a non-finite rate ending the run at that instant as
    ``diverged``).  Before each call, ``controller.set_rope_length(l_m)`` if it has one
    (l_m the hoist encoder's reading [m]; not with the hoist locked).

    Fills the record arrays in place; returns
    ``(status, reason, rows, z_final, telemetry, digital record)``.
    """
    from .engine import _telemetry_row, call_law
    from .hoist_loop import N_HOIST_DIGITAL
    from .loop import EW_K, EW_LM, EW_PHASE, EW_S_K, EW_X, EW_XM, external_work_size
    from .status import (
        REASON_HARD_STOP,
        REASON_NONFINITE_RATE,
        REASON_ROPE_RANGE,
        REASON_SLACK_ROPE,
        REASON_SWING_LIMIT,
        STATUS_DIVERGED,
    )

    pr = hk.pr
    T, n = pr.T, pr.n_periods
    run = _hoist_loops(pr.law).run_crane
    names = controller.telemetry_names
    dig = np.zeros((t_out.shape[0], N_HOIST_DIGITAL))
    ew = np.zeros(external_work_size(T, pr.dg, hk.dgh))
    cp = np.zeros(1)  # the external law's command slot
    args = [pr.p, hk.ph, hk.hc, hk.hp, cp, np.zeros(1), hk.s0, T, hk.substeps, n, pr.stop,
            pr.max_swing, pr.kick_period, pr.kick_rate, pr.dg, hk.dgh, pr.rng.copy(), hk.gp,
            record, t_out, s_out, f_out, h_out, None, dig, acc, -1, ew]
    hook = None if hk.ph[H_LOCKED] != 0.0 else getattr(controller, "set_rope_length", None)
    z = z0.copy()
    result = run(*args)
    rate_stop = False
    while ew[EW_PHASE] == 1.0:
        k = int(ew[EW_K])
        s_k = float(ew[EW_S_K])
        if hook is not None:
            hook(float(ew[EW_LM]))
        F, rate = call_law(controller, s_k, ew[EW_XM:EW_XM + 4].copy(), z)
        if record and names and math.isfinite(F):
            tel[k] = _telemetry_row(controller, s_k, ew[EW_X:EW_X + 4].copy(), z, pr.p)
        cp[0] = F
        if k < n and z.size and math.isfinite(F):
            with np.errstate(all="ignore"):
                z_next = z + T * rate
            if not np.all(np.isfinite(z_next)):
                # the estimate would leave the reals: the run ends at this instant (as a
                # run whose last instant it were)
                args[9] = k
                result = run(*args)
                rate_stop = True
                break
            z = z_next
        result = run(*args)
    status, reason, rows = result
    if rate_stop:
        status, reason = STATUS_DIVERGED, REASON_NONFINITE_RATE
    if (record and names and rows >= 1 and np.isnan(dig[rows - 1, 0])
            and reason in (REASON_HARD_STOP, REASON_SWING_LIMIT, REASON_SLACK_ROPE,
                           REASON_ROPE_RANGE)):
        # a stop row between two samples: telemetry there, with the estimate as it then was
        tel[rows - 1] = _telemetry_row(controller, float(t_out[rows - 1]), s_out[rows - 1],
                                       z, pr.p)
    return status, reason, rows, z, tel, dig


def run_hoist_packed(runs: list[HoistPacked]) -> tuple[np.ndarray, np.ndarray]:
    """Run many packed hoisting runs (metrics only), in parallel over samples: the
    hoisting crane's batch path (:func:`antiswing.loop.run_hoist_batch` and
    ``run_hoist_batch_digital``, prange over the single-run kernels), as
    :func:`antiswing.engine.run_packed` is the fixed rope's,
    and returning the same ``(acc, status)`` arrays, row i for ``runs[i]`` (bit-identical
    to a single run of it).
    """
    from .engine import batch_groups, batch_threads, stack_kicks

    ACC, STATUS, groups = batch_groups(runs)
    for idx in groups:
        r0 = runs[idx[0]].pr
        rs = [runs[i] for i in idx]
        prs = [r.pr for r in rs]
        KP, KR = stack_kicks(prs)
        acc = np.stack([r.acc0 for r in rs])
        st = np.zeros((len(idx), 3), dtype=np.int64)
        mod = _hoist_loops(r0.law)
        common = (np.stack([q.p for q in prs]), np.stack([r.ph for r in rs]),
                  np.stack([r.hc for r in rs]), np.stack([r.hp for r in rs]),
                  np.stack([q.cp for q in prs]), np.stack([q.z0 for q in prs]),
                  np.stack([r.s0 for r in rs]), r0.T,
                  np.array([r.substeps for r in rs], dtype=np.int64), r0.n_periods,
                  np.array([q.stop for q in prs]), r0.max_swing, KP, KR)
        with batch_threads(len(idx)):
            if rs[0].digital:
                gp = None if rs[0].gp is None else np.stack([r.gp for r in rs])
                mod.run_hoist_batch_digital(
                    *common, np.stack([q.dg for q in prs]), np.stack([r.dgh for r in rs]),
                    np.stack([q.rng for q in prs]), gp, acc, rs[0].slot, st)
            else:
                mod.run_hoist_batch(*common, acc, rs[0].slot, st)
        ACC[idx] = acc
        STATUS[idx] = st
    return ACC, STATUS


def _hoist_guard(scn, plant):
    """The packed rail guard of the hoisting crane (None when it is off): the moving rope
    within ``guard.rope_length`` and ``guard.hoist_acceleration``
    (:func:`antiswing.guard.pack_guard` with the hoist; ``plant`` has l(0))."""
    from .guard import pack_guard

    return pack_guard(scn.guard, plant, scn.drive, scn.sensors, scn.timing, scn.rail,
                      scn.simulation.control_period, hoist=scn.hoist)


def _hoist_loops(law: type):
    """The loop module generated for ``law`` (the one loop of both plants,
    :func:`antiswing.loop.run_crane`)."""
    from .laws import loops_for

    return loops_for(law)


def _continuous(scn, controller, pr, ph, hc, s0, acc, units, record):
    """The continuous mode of the hoisting crane: the law and the hoist position loop
    inside the ODE (:func:`antiswing.loop.hoist_closed_loop_rhs`), integrated by
    ``simulation.method`` with ``rtol``/``atol``; kicks split the integration.

    Unlike the fixed-rope continuous mode, the result (and the metrics, and every stop
    test: the hard stop, the swing limit, the rope range and the taut rope) is taken on the
    output grid of spacing ``control_period`` only, not at the solver's own steps; the
    rows stop at the first grid point that fails a test (that row is the last).  The
    solver gives up (``solver_failed``) after max(50,000, 4 t_final/control_period)
    steps, as the fixed-rope continuous mode does."""
    from .engine import SimulationResult, _solver_class, _status_message, max_solver_steps
    from .hoist import H_LMAX, H_LMIN, hoist_constants
    from .hoist_loop import HOIST_CHANNELS
    from .metrics import metrics_update
    from .status import (
        REASON_NONE,
        REASON_NONFINITE_FORCE,
        REASON_NONFINITE_RATE,
        REASON_NONFINITE_STATE,
        REASON_ROPE_RANGE,
        REASON_SLACK_ROPE,
        STATUS_DIVERGED,
        STATUS_NAMES,
        STATUS_OK,
        STATUS_SOLVER_FAILED,
        stop_reason,
    )

    if not controller.supports_continuous:
        raise InputError(f"controller '{controller.name}' is not smooth enough for an ODE "
                         "solver and cannot run in continuous mode; use mode = 'sampled'")
    from .engine import _telemetry_row, call_law

    settings = scn.simulation
    python = not controller.is_compiled()
    mod = _hoist_loops(pr.law)
    p, cp = pr.p, pr.cp.copy()  # the law's own copy: a measured rope length goes in it
    slot = _rope_slot(controller, scn.hoist)
    c = hoist_constants(p, ph)
    z0 = np.asarray(controller.initial_internal(), dtype=float).ravel()
    nz = z0.size
    T = pr.T
    grid = np.arange(pr.n_periods + 1) * T
    t_final = grid[-1]
    kicks = [(int(k) * T, float(r)) for k, r in zip(pr.kick_period, pr.kick_rate,
                                                    strict=True) if 0 < int(k) * T < t_final]
    y = np.concatenate([s0, z0 if python else pr.z0[:nz]])
    if ph[H_LOCKED] != 0.0:
        y[5] = 0.0
    # a Python law: called from Python inside the ODE (the engine's checks), after the
    # rope-length hook (not with the hoist locked: the fixed-rope crane); the plant's part
    # of the right side is the compiled loop's own kernel
    hook = (getattr(controller, "set_rope_length", None)
            if python and ph[H_LOCKED] == 0.0 else None)

    def py_law(t, yy):
        if hook is not None:
            hook(float(yy[4]))
        return call_law(controller, float(t), yy[:4].copy(), yy[6:6 + nz].copy())

    bad_force, bad_rate = [], []  # when the law went non-finite at a finite state

    def fun(t, yy):
        out = np.empty_like(yy)
        if python:
            with np.errstate(all="ignore"):
                F, rate = py_law(t, yy)
                mod.hoist_plant_rhs(t, yy, F, ph, hc, c, out)
            out[6:6 + nz] = rate
            if not np.all(np.isfinite(rate)) and np.all(np.isfinite(yy)):
                bad_rate.append(float(t))
        else:
            F = mod.hoist_closed_loop_rhs(t, yy, p, ph, hc, c, cp, nz, out, slot)
        if not math.isfinite(F) and np.all(np.isfinite(yy)):
            bad_force.append(float(t))
        return out

    def rows_at(ts, Y, tel):
        """Force, hoist channels and (``tel`` with columns) telemetry at the rows ``Y``."""
        F = np.empty(len(ts))
        H = np.empty((len(ts), len(HOIST_CHANNELS)))
        if not python:
            mod.hoist_closed_loop_rows(ts, Y, p, ph, hc, c, cp, nz, F, H, tel, slot)
            return F, H
        for i in range(len(ts)):
            with np.errstate(all="ignore"):
                F[i] = py_law(ts[i], Y[i])[0]
            mod.hoist_row_channels(float(ts[i]), Y[i], F[i], ph, hc, c, H[i])
            if tel.shape[1] > 0 and math.isfinite(F[i]):
                tel[i] = _telemetry_row(controller, float(ts[i]), Y[i, :4].copy(),
                                        Y[i, 6:6 + nz].copy(), p)
        return F, H

    names = controller.telemetry_names
    rows_t, rows_y = [], []
    status, reason, message = STATUS_OK, REASON_NONE, ""
    t_stop = 0.0

    def check(ts, Y):
        """Feed grid rows in order; False at the first that fails a stop test."""
        nonlocal status, reason, t_stop
        F, H = rows_at(ts, Y, np.zeros((len(ts), 0)))
        for i in range(len(ts)):
            yy = Y[i]
            if not np.all(np.isfinite(yy)):
                r = REASON_NONFINITE_STATE
            elif not np.isfinite(F[i]):
                r = REASON_NONFINITE_FORCE
            else:
                r = stop_reason(yy[0], yy[1], yy[2], yy[3], pr.stop, pr.max_swing)
                if r == REASON_NONE and ph[H_LOCKED] == 0.0:
                    if yy[4] < ph[H_LMIN] or yy[4] > ph[H_LMAX]:
                        r = REASON_ROPE_RANGE
                    elif not H[i, 3] > 0.0:
                        r = REASON_SLACK_ROPE
            # a row with a finite state and force belongs to the result (and the metrics)
            if r not in (REASON_NONFINITE_STATE, REASON_NONFINITE_FORCE):
                acc[M_ROPE] = yy[4]  # the payload metrics use the rope's current length
                metrics_update(acc, ts[i], yy[0], yy[1], yy[2], F[i])
                if slot >= 0:
                    cp[slot] = yy[4]  # the rope the law measured at this row
                mod.LAW_MONITOR(float(ts[i]), *yy[:4], *yy[:4], cp, acc)
                rows_t.append(ts[i])
                rows_y.append(yy.copy())
            if r != REASON_NONE:
                status, reason, t_stop = STATUS_DIVERGED, r, float(ts[i])
                return False
        return True

    alive = check(grid[:1], y[None, :])
    gi = 1
    Solver = _solver_class(settings.method)
    max_steps = max_solver_steps(settings)
    n_steps = 0
    t = 0.0
    bounds = [*(k for k, _ in kicks), t_final]
    for seg, t_end in enumerate(bounds):
        if not alive:
            break
        if t_end > t:
            with np.errstate(all="ignore"):
                solver = Solver(fun, t, y, t_end, rtol=settings.rtol, atol=settings.atol)
            while alive and solver.status == "running":
                with np.errstate(all="ignore"):
                    msg = solver.step()
                n_steps += 1
                if solver.status == "failed" and (bad_force or bad_rate):
                    # the law's force (rate) went non-finite inside the solver's stages:
                    # a divergence of the closed loop (the fixed-rope continuous rule)
                    status = STATUS_DIVERGED
                    reason = REASON_NONFINITE_FORCE if bad_force else REASON_NONFINITE_RATE
                    t_stop = float(min(bad_force or bad_rate))
                    alive = False
                    break
                if solver.status == "failed" or n_steps >= max_steps:
                    status = STATUS_SOLVER_FAILED
                    message = (f"solver_failed at t = {solver.t:.6g} s: "
                               f"{msg or f'{max_steps:,} solver steps and not done'}")
                    alive = False
                    break
                g_end = int(np.searchsorted(grid, solver.t, side="right"))
                if g_end > gi:
                    ts = grid[gi:g_end]
                    Y = solver.dense_output()(ts).T
                    Y[ts == solver.t] = solver.y  # a grid point the step ended on
                    gi = g_end
                    alive = check(ts, np.ascontiguousarray(Y))
            t, y = solver.t, solver.y.copy()
        if seg < len(kicks):
            y[3] += kicks[seg][1]
    if status != STATUS_OK and not message:
        message = _status_message(status, reason, t_stop)
    if record and rows_t:
        time = np.array(rows_t)
        Y = np.array(rows_y)
        tel = np.zeros((len(time), len(names)))
        F, H = rows_at(time, Y, tel)
        telemetry = {nm: tel[:, i].copy() for i, nm in enumerate(names)}
        for i, nm in enumerate(HOIST_CHANNELS):
            telemetry[nm] = H[:, i].copy()
        state = Y[:, :4].copy()
    else:
        time, state, F, telemetry = np.zeros(0), np.zeros((0, 4)), np.zeros(0), {}
    return SimulationResult(
        time=time, state=state, force=F, telemetry=telemetry, metrics=summarize(acc),
        status=STATUS_NAMES[status], message=message, mode="continuous",
        controller=controller.name, rail=scn.rail, scenario=scn,
        info={"solver_steps": n_steps, "accumulator": acc, "grid_spacing": T,
              "internal_final": y[6:6 + nz].copy(), "reason": int(reason),
              "instants": len(rows_t), "telemetry_units": units, "hoist": ph})


def _rope_slot(controller, hoist: HoistParams) -> int:
    """Where ``controller``'s law reads the measured rope length in its packed parameters
    (its ``measured_rope_slot``), or -1: the law uses its nominal model's.

    A locked hoist is the fixed-rope crane (the brake holds the rope; nothing measures a
    moving length), so there the law keeps its nominal model's l and the run equals the
    fixed-rope run bit for bit (``tests/test_hoist_run.py``).  A law that reads l may
    check the hoist's length range (``validate_rope_range(min_length, max_length)``,
    e.g. the SMC law divides by ``l - alpha_21 cos(theta)``)."""
    slot = getattr(controller, "measured_rope_slot", None)
    if slot is None or hoist.locked:
        return -1
    check = getattr(controller, "validate_rope_range", None)
    if check is not None:
        check(hoist.min_length, hoist.max_length)
    return int(slot)
