"""Runs on the hoisting crane: a scenario with ``[hoist] present = true``.

:meth:`antiswing.scenario.Scenario.simulate` comes here when the scenario has a hoist.  The
run is the compiled loop of :mod:`antiswing.hoist_loop`, generated per trolley law exactly
as the fixed-rope loop is (:func:`antiswing.laws.loops_for` with
``source="hoist_loop.py"``), so every compiled law (the built-ins, open loop, a user's
:class:`~antiswing.CompiledController`) runs on it unchanged, at the measured trolley
state, with its gains and nominal model unchanged (a law that uses l uses the nominal
``model.rope_length``, not the moving rope).  The rope length is driven by a hoist position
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

Not (yet) on the hoisting crane, each refused with a one-line error naming it: the
continuous mode, the digital loop's drive, sensor and timing effects, the rail guard,
Python controllers (the baselines ``shaper``, ``mpc``, ``planner`` and ``cbf:``), and the
batch path (campaigns).
"""

from __future__ import annotations

import math

import numpy as np

from .errors import InputError
from .hoist import H_LMIN, HoistParams, pack_hoist
from .metrics import M_T_PREV, N_METRICS, metrics_init, summarize
from .params import P_M, P_g, P_m, pack_plant

#: The engine keeps h * rate <= this (as :data:`antiswing.dynamics.RK4_STABLE_RATE`).
_STABLE = 2.0


def check_hoist_scenario(scn) -> None:
    """Refuse (``ValueError``, one line: the scenario's validator reports it) what the
    hoisting crane does not run yet, and an l(0) outside the hoist's length range."""
    hoist: HoistParams = scn.hoist
    if scn.simulation.mode != "sampled":
        raise ValueError("hoist.present = true: simulation.mode must be 'sampled' (the "
                         "continuous mode has no hoisting plant yet)")
    if scn.digital_effects or scn.guard.enabled:
        raise ValueError("hoist.present = true: [drive], [sensors], [timing] and [guard] "
                         "are not available on the hoisting plant yet (remove them)")
    l0, _ = hoist.lengths(scn.plant.rope_length)
    if not hoist.min_length <= l0 <= hoist.max_length:
        raise ValueError(f"hoist.initial_length (default plant.rope_length) = {l0:g}: must "
                         f"be within [hoist.min_length, hoist.max_length] = "
                         f"[{hoist.min_length:g}, {hoist.max_length:g}]")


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


def simulate_hoist(scn, controller, record: bool = True):
    """Run the hoisting scenario ``scn`` with the compiled ``controller`` (the trolley law).

    Returns
    -------
    SimulationResult
        With the hoist channels in ``telemetry``; ``info["hoist"]`` holds the packed hoist
        and ``info["substeps"]`` the RK4 steps per period actually taken.

    Raises
    ------
    InputError
        A Python controller (one line naming it).
    """
    from .engine import (
        SimulationResult,
        _status_message,
        _telemetry_units,
        check_record_size,
        pack_run,
    )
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
        HOIST_CHANNELS,
        HOIST_UNITS,
        N_HC,
    )
    from .status import (
        REASON_HARD_STOP,
        REASON_NONFINITE_FORCE,
        REASON_ROPE_RANGE,
        REASON_SLACK_ROPE,
        REASON_SWING_LIMIT,
        STATUS_NAMES,
    )

    if not controller.is_compiled():
        raise InputError(f"controller '{controller.name}' ({type(controller).__name__}) is a "
                         "Python controller: the hoisting plant runs compiled laws only (the "
                         "built-ins, open-loop and antiswing.CompiledController subclasses)")
    hoist: HoistParams = scn.hoist
    settings = scn.simulation
    check_record_size(settings, record)
    l0, lf = hoist.lengths(scn.plant.rope_length)
    plant = scn.plant.model_copy(update={"rope_length": l0})
    pr = pack_run(controller, plant, scn.friction, scn.rail, scn.initial, settings,
                  scn.disturbance)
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
    else:
        hp = np.zeros(1)
    s0 = np.concatenate([pr.s0, [l0, 0.0]])
    T = pr.T
    n = pr.n_periods
    acc = np.zeros(N_METRICS)
    metrics_init.py_func(acc, scn.rail.limit, scn.rail.target)
    rows = n + 1 if record else 1
    names = controller.telemetry_names
    t_out = np.zeros(rows)
    s_out = np.zeros((rows, 4))
    f_out = np.zeros(rows)
    h_out = np.zeros((rows, len(HOIST_CHANNELS)))
    tel = np.zeros((rows, max(1, len(names))))
    z = pr.z0.copy()
    mod = _hoist_loops(pr.law)
    status, reason, done = mod.run_hoist_sampled(
        pr.p, ph, hc, hp, pr.cp, z, s0, T, substeps, n, pr.stop, pr.max_swing, pr.kick_period,
        pr.kick_rate, record, t_out, s_out, f_out, h_out, tel if record else None, acc)
    if record:
        t_out, s_out, f_out = t_out[:done], s_out[:done], f_out[:done]
        telemetry = {nm: tel[:done, i].copy() for i, nm in enumerate(names)}
        for i, nm in enumerate(HOIST_CHANNELS):
            telemetry[nm] = h_out[:done, i].copy()
    else:
        t_out, s_out, f_out, telemetry = np.zeros(0), np.zeros((0, 4)), np.zeros(0), {}
    if reason == REASON_NONFINITE_FORCE:
        t_stop = done * T
    else:
        t_stop = float(t_out[-1]) if record and done else max(done - 1, 0) * T
        if not record and reason in (REASON_HARD_STOP, REASON_SWING_LIMIT,
                                     REASON_SLACK_ROPE, REASON_ROPE_RANGE):
            t_stop = float(acc[M_T_PREV])
    units = _telemetry_units(controller)
    units.update(zip(HOIST_CHANNELS, HOIST_UNITS, strict=True))
    return SimulationResult(
        time=t_out, state=s_out, force=f_out, telemetry=telemetry, metrics=summarize(acc),
        status=STATUS_NAMES[status], message=_status_message(status, reason, t_stop),
        mode="sampled", controller=controller.name, rail=scn.rail, scenario=scn,
        info={"internal_final": z[: len(controller.initial_internal())], "accumulator": acc,
              "periods": int(n), "reason": int(reason), "instants": int(done),
              "telemetry_units": units, "hoist": ph, "substeps": int(substeps)})


def _hoist_loops(law: type):
    """The hoisting loop module generated for ``law``."""
    from .laws import loops_for

    return loops_for(law, source="hoist_loop.py")
