"""Step the crane yourself: the compiled sampled loop, one sampling instant at a time.

:class:`Crane` runs exactly the loop every simulation runs (:func:`antiswing.loop.run_crane`,
with its sensors, drive delay, lag, slew and limit, jitter, sensor delay, disturbances,
rail guard and metric accumulator; on a hoisting scenario with the hoist, its encoder and
drive, the rope moving under the hoist's own loop) in its *external mode*: the loop stops at every sampling
instant right after the sensors have been read, hands back what they measured, and resumes
from exactly that point with the force command you give.  There is no second copy of the
loop's timing: a normal run and a stepped one are the same compiled code, so stepping the
crane with the commands a built-in controller issued reproduces that run bit for bit
(``tests/test_stepping.py``).

How the command reaches the loop: the law in external mode is :class:`ExternalLaw`, a law
module (like the built-in laws) whose kernel returns ``cp[0]``; :meth:`Crane.step` writes
the command there before it resumes the loop.  So the loop needs no flag for it, only the
work array that holds its state between calls (``ew``), and a normal run, which passes no
work array, compiles none of this.

Example
-------
>>> import antiswing as asw
>>> crane = asw.Crane("exp1")
>>> obs = crane.reset()                      # measured (x, xdot, theta, thetadot) at t = 0
>>> while not crane.done:
...     obs = crane.step(-20.0 * (obs[0] - crane.target) - 30.0 * obs[1])
>>> crane.metrics["final_error"]
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ._jit import kernel
from .controllers.base import LawModule
from .errors import InputError, short_repr
from .loop import (
    EW_K,
    EW_LM,
    EW_PHASE,
    EW_REASON,
    EW_ROWS,
    EW_S_K,
    EW_STATUS,
    EW_T,
    EW_X,
    EW_XM,
    external_work_size,
)
from .metrics import M_G_INTERVENTIONS, M_VIOLATED, N_METRICS, metrics_init, summarize
from .params import P_l
from .rng import rng_state
from .status import REASON_TEXT, STATUS_NAMES

#: Phases of the loop's work array (``antiswing.loop.EW_PHASE``).
PHASE_START, PHASE_WAITING, PHASE_FINISHED = 0, 1, 2


@kernel
def external_command(t, x, xdot, theta, thetadot, cp, z, zdot):
    """The external-mode law: the command [N] the caller wrote into ``cp[0]``."""
    return cp[0]


class ExternalLaw(LawModule):
    """Law module of the external mode: the force is whatever the caller put in ``cp[0]``.

    Compiled into its own copy of :mod:`antiswing.loop` like any law
    (:func:`antiswing.laws.loops_for`), so the stepping API and a normal run share the
    loop's code.
    """

    name = "external"
    law_kernel = staticmethod(external_command)


def _as_scenario(scenario, overrides):
    from .scenario import Scenario, load_scenario

    if isinstance(scenario, Scenario):
        return scenario.with_overrides(overrides) if overrides else scenario
    if isinstance(scenario, str) or hasattr(scenario, "__fspath__"):
        return load_scenario(scenario, overrides)
    raise InputError(f"Crane(scenario=...): must be a Scenario, a bundled scenario name or a "
                     f"TOML path, not {type(scenario).__name__} {short_repr(scenario)}")


def _check_seed(seed, who: str):
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not (
            0 <= int(seed) < 2**63):
        raise InputError(f"{who}: seed = {short_repr(seed)}: must be an integer in [0, 2**63)")
    return int(seed)


def packed_external(plant, friction, rail, initial, settings, disturbances=(), drive=None,
                    sensors=None, timing=None, guard=None):
    """A :class:`antiswing.engine.PackedRun` for the external mode: the packing of a
    normal run (plant, rail, start, disturbances, digital effects, guard, seed; one source,
    :func:`antiswing.engine.pack_run`) with :class:`ExternalLaw` as the law."""
    from .controllers import PDController
    from .engine import pack_run

    # the PD only stands in for "a compiled law" while packing; its gains are not used
    pr = pack_run(PDController(), plant, friction, rail, initial, settings, disturbances,
                  drive, sensors, timing, guard)
    return replace(pr, law=ExternalLaw, cp=np.zeros(1), z0=np.zeros(1))


def packed_external_hoist(scenario):
    """The hoisting crane's packing for the external mode
    (:class:`antiswing.hoist_run.HoistPacked`): a Python controller's hoisting run, the
    same loop (``run_crane``) in its external mode, the hoist following its own loop."""
    from .controllers import PDController
    from .hoist_run import pack_hoist_sample

    # the PD only stands in for "a compiled law" while packing (as in packed_external)
    return pack_hoist_sample(scenario, PDController(), external=True)


class Crane:
    """A crane you step yourself: reset, then one force command per sampling instant.

    Parameters
    ----------
    scenario : Scenario, str or path
        The scenario (sampled mode); its controller section is not used.  With
        ``[hoist] present = true`` the crane hoists: you command the trolley, the hoist
        follows its position loop (or the operator's stick, or an open-loop hoist force),
        and :attr:`rope_length` is the hoist encoder's reading.  A bundled name
        (``"exp1"``) or a TOML path is loaded with ``overrides`` (dotted keys, as
        ``--set``).
    seed : int, optional
        Seed of the run's random draws (sensor noise, jitter); default the scenario's
        ``simulation.seed`` (so a stepped run and ``simulate`` of the same scenario draw
        the same noise).
    record : bool
        Keep one row per sampling instant (:meth:`trajectory`).
    overrides : dict, optional
        Dotted scenario keys to values, applied before validation.

    Notes
    -----
    The clock: :meth:`reset` runs the loop to the first sampling instant s_0 and returns
    the measurement taken there; :meth:`step` applies a command at the current instant
    s_k (through the guard when ``[guard] enabled``, then the drive: its delay, lag, slew
    and limit) and runs to the next instant s_{k+1} = (k+1) T + jitter, returning its
    measurement.  The run has ``n_periods + 1`` instants (k = 0 .. n_periods, the last at
    t_final); after the command at the last one, or when the run stops (hard stop, swing
    limit, a non-finite state or command), :attr:`done` is true and the metrics are those
    :func:`antiswing.simulate` gives for the same commands.
    """

    def __init__(self, scenario="exp1", seed: int | None = None, record: bool = False,
                 overrides: dict | None = None) -> None:
        sc = _as_scenario(scenario, overrides)
        if sc.simulation.mode != "sampled":
            raise InputError("simulation.mode = 'continuous': the crane can be stepped only in "
                             "sampled mode (the loop's sampling instants are the steps)")
        self.scenario = sc
        self._seed = _check_seed(seed, "Crane")
        if sc.has_hoist:
            hk = packed_external_hoist(sc)
            self._setup(hk.pr, record, hk)
        else:
            self._setup(packed_external(sc.plant, sc.friction, sc.rail, sc.initial,
                                        sc.simulation, sc.disturbance, sc.drive, sc.sensors,
                                        sc.timing, sc.packed_guard()), record)

    @classmethod
    def from_packed(cls, pr, record: bool = False) -> Crane:
        """A crane of a packed run (:func:`packed_external`), without a scenario; its
        random draws come from ``pr.rng``."""
        self = cls.__new__(cls)
        self.scenario = None
        self._seed = None
        self._setup(pr, record)
        return self

    def _setup(self, pr, record: bool, hoist=None) -> None:
        from .digital import N_DIGITAL_CHANNELS
        from .hoist_loop import N_HOIST_DIGITAL

        self.record = bool(record)
        self._packed = pr
        self._hoist = hoist  # the packed hoisting run (HoistPacked), or None: fixed rope
        loops = ExternalLaw.loops()
        self._run = loops.run_sampled if hoist is None else loops.run_crane
        self._ew = np.zeros(external_work_size(pr.T, pr.dg,
                                               None if hoist is None else hoist.dgh))
        self._acc = np.zeros(N_METRICS)
        rows = pr.n_periods + 1 if self.record else 1
        self._t_out = np.zeros(rows)
        self._s_out = np.zeros((rows, 4))
        self._f_out = np.zeros(rows)
        self._h_out = np.zeros((rows, 4))
        self._dig_out = np.zeros((rows, N_DIGITAL_CHANNELS if hoist is None
                                  else N_HOIST_DIGITAL))
        self._rng = pr.rng.copy()
        self._z = np.zeros(1)
        self._cp = np.zeros(1)
        self._result = (0, 0, 0)
        self._started = False
        self._args = ()

    # -- the scenario's numbers -------------------------------------------------------------
    @property
    def control_period(self) -> float:
        """T [s]: the nominal time between sampling instants."""
        return self._packed.T

    @property
    def n_periods(self) -> int:
        """Number of control periods; the run has ``n_periods + 1`` sampling instants."""
        return self._packed.n_periods

    @property
    def limit(self) -> float:
        """chi [m]: the rail limit on |x|."""
        return self._packed.chi

    @property
    def hard_stop(self) -> float:
        """[m]: |x| at which the run stops (diverged)."""
        return self._packed.stop

    @property
    def target(self) -> float:
        """x_f [m]: the rail's target."""
        return self._packed.x_f

    @property
    def force_limit(self) -> float | None:
        """F_max [N] of the drive (``[drive] force_limit``, else the guard's), or None."""
        sc = self.scenario
        if sc is None:
            return None
        if sc.drive.force_limit is not None:
            return float(sc.drive.force_limit)
        if sc.guard.force_limit is not None:
            return float(sc.guard.force_limit)
        return None

    # -- running ----------------------------------------------------------------------------
    def _bind(self) -> None:
        pr = self._packed
        hk = self._hoist
        # the loop's arguments, built once per run: a step only rewrites cp[0] in place
        if hk is None:
            self._args = (pr.p, self._cp, self._z, pr.s0, pr.T, pr.substeps, pr.n_periods,
                          pr.stop, pr.max_swing, pr.kick_period, pr.kick_rate, pr.dg,
                          self._rng, pr.gp, self.record, self._t_out, self._s_out,
                          self._f_out, None, self._dig_out, self._acc, self._ew)
            self._i_periods = 6
        else:
            self._args = (pr.p, hk.ph, hk.hc, hk.hp, self._cp, self._z, hk.s0, pr.T,
                          hk.substeps, pr.n_periods, pr.stop, pr.max_swing, pr.kick_period,
                          pr.kick_rate, pr.dg, hk.dgh, self._rng, hk.gp, self.record,
                          self._t_out, self._s_out, self._f_out, self._h_out, None,
                          self._dig_out, self._acc, -1, self._ew)
            self._i_periods = 9

    def _call(self, n_periods: int | None = None) -> None:
        args = self._args
        if n_periods is not None:
            i = self._i_periods
            args = args[:i] + (n_periods,) + args[i + 1:]
        self._result = self._run(*args)

    def reset(self, seed: int | None = None) -> np.ndarray:
        """Start the run again (from the scenario's initial state) and return the
        measurement at the first sampling instant.

        ``seed`` (optional) replaces the seed of the run's random draws from now on.
        """
        seed = _check_seed(seed, "Crane.reset")
        if seed is not None:
            self._seed = seed
        pr = self._packed
        self._rng = (rng_state(self._seed) if self._seed is not None else pr.rng).copy()
        self._ew[:] = 0.0
        self._z[:] = 0.0
        self._cp[0] = 0.0
        metrics_init(self._acc, pr.chi, pr.x_f, pr.p[P_l], pr.release, pr.quiet,
                     pr.sway_band)
        self._started = True
        self._bind()
        self._call()
        return self.observation

    def step(self, force: float) -> np.ndarray:
        """Apply ``force`` [N] as the command at the current sampling instant and run to
        the next one; returns its measurement (after the run has ended: the last one).

        Raises
        ------
        InputError
            ``force`` is not a number, the crane was not reset, or the run has ended.
        """
        if self._ew[EW_PHASE] != PHASE_WAITING:
            if not self._started:
                raise InputError("Crane.step: call reset() first")
            raise InputError(f"Crane.step: the run has ended ({self.status}"
                             f"{': ' + self.message if self.message else ''}); call reset()")
        try:
            self._cp[0] = force
        except (TypeError, ValueError):
            raise InputError(f"Crane.step: force = {short_repr(force)}: must be a number "
                             "[N]") from None
        self._result = self._run(*self._args)
        return self._ew[EW_XM:EW_XM + 4].copy()

    def finish(self, force: float) -> None:
        """Apply ``force`` [N] as the last command: the run ends at the current instant
        (as a run whose t_final were this instant ends: the command's row is kept and the
        metrics take the instant in), and :attr:`done` becomes true."""
        if not self._started or self.done:
            raise InputError("Crane.finish: the run is not waiting for a command")
        self._cp[0] = float(force)
        self._call(n_periods=self.k)

    # -- what the run is at -----------------------------------------------------------------
    @property
    def done(self) -> bool:
        """Whether the run has ended (past its last instant, or stopped)."""
        return self._ew[EW_PHASE] == PHASE_FINISHED

    @property
    def k(self) -> int:
        """Index of the current sampling instant."""
        return int(self._ew[EW_K])

    @property
    def time(self) -> float:
        """[s]: the current sampling instant s_k (once done: where the run ended)."""
        return float(self._ew[EW_T if self.done else EW_S_K])

    @property
    def observation(self) -> np.ndarray:
        """What the sensors gave at the current instant: (x [m], xdot [m/s], theta [rad],
        thetadot [rad/s]) as measured (the true state with every sensor effect off)."""
        i = EW_XM
        return self._ew[i:i + 4].copy()

    @property
    def true_state(self) -> np.ndarray:
        """The true (x, xdot, theta, thetadot) at the current instant (once done: at the
        end of the run)."""
        i = EW_X
        return self._ew[i:i + 4].copy()

    @property
    def hoisting(self) -> bool:
        """Whether this is the hoisting crane (``[hoist] present = true``): the rope moves
        under its own position loop (or the operator's stick, or an open-loop hoist
        force) while you command the trolley."""
        return self._hoist is not None

    @property
    def rope_length(self) -> float:
        """[m]: the rope length the controller knows at the current instant: on the
        hoisting crane the hoist encoder's reading l_m (its noise and counts; the reading
        a law with ``set_rope_length`` gets), on the fixed rope the plant's rope."""
        if self._hoist is None:
            return float(self._packed.p[P_l])
        return float(self._ew[EW_LM])

    @property
    def true_rope(self) -> np.ndarray:
        """The true (l [m], ldot [m/s]) at the current instant (once done: at the end of
        the run); on the fixed rope (l, 0)."""
        i = EW_X + 4
        if self._hoist is None:
            return np.array([float(self._packed.p[P_l]), 0.0])
        return self._ew[i:i + 2].copy()

    @property
    def status(self) -> str:
        """``ok`` or ``diverged`` (the run stopped)."""
        return STATUS_NAMES[int(self._ew[EW_STATUS])]

    @property
    def stop_reason(self) -> int:
        """Stop reason code (:mod:`antiswing.status`; 0 while the run goes on)."""
        return int(self._ew[EW_REASON])

    @property
    def message(self) -> str:
        """Why the run stopped ("" while it has not)."""
        r = self.stop_reason
        return REASON_TEXT[r] if r else ""

    @property
    def accumulator(self) -> np.ndarray:
        """A copy of the compiled metric accumulator (slots ``antiswing.metrics.M_*``)."""
        return self._acc.copy()

    @property
    def metrics(self) -> dict:
        """The run's metrics so far (:func:`antiswing.metrics.summarize`, as in
        ``SimulationResult.metrics``)."""
        return summarize(self._acc)

    @property
    def violated(self) -> bool:
        """Whether |x| has reached the rail limit chi at some integration node so far (the
        metric ``violated``)."""
        return self._acc[M_VIOLATED] != 0.0

    @property
    def guard_interventions(self) -> int:
        """How many commands the rail guard has changed so far (0 without the guard)."""
        v = self._acc[M_G_INTERVENTIONS]
        return int(v) if math.isfinite(v) else 0

    def trajectory(self) -> dict:
        """The rows recorded so far (``record=True``): ``time`` [s], ``state`` (true),
        ``force`` [N] applied, ``command`` [N] given, ``measured`` (what the sensors gave),
        ``guarded_command`` [N]; on the hoisting crane also the hoist channels
        (:data:`antiswing.hoist_loop.HOIST_CHANNELS`: ``rope_length`` [m], ``rope_rate``
        [m/s], ``hoist_force`` [N], ``rope_tension`` [N]) and ``rope_length_measured`` [m],
        ``hoist_command`` [N], as ``simulate`` records them."""
        if not self.record:
            raise InputError("Crane.trajectory: build the crane with record=True")
        n = int(self._ew[EW_ROWS])
        out = {"time": self._t_out[:n].copy(), "state": self._s_out[:n].copy(),
               "force": self._f_out[:n].copy(), "command": self._dig_out[:n, 0].copy(),
               "measured": self._dig_out[:n, 1:5].copy(),
               "guarded_command": self._dig_out[:n, 5].copy()}
        if self._hoist is not None:
            from .digital import N_DIGITAL_CHANNELS
            from .hoist_loop import HOIST_CHANNELS, HOIST_DIGITAL_CHANNELS

            for i, name in enumerate(HOIST_CHANNELS):
                out[name] = self._h_out[:n, i].copy()
            for i, name in enumerate(HOIST_DIGITAL_CHANNELS):
                out[name] = self._dig_out[:n, N_DIGITAL_CHANNELS + i].copy()
        return out
