"""Simulation engine: the compiled sampled loop, the batch path, continuous mode, and the
one result type.

Sampled mode (the default) is a digital loop as a drive runs it: at t_k = k T the
controller is called once on the state, its force is held (ZOH) over the period while the
plant is integrated by ``substeps`` fixed RK4 steps, and an internal estimate advances by
forward Euler (F_k from z_k, then z_{k+1} = z_k + T dz/dt).  For built-in controllers the
whole loop, metric accumulation included, is one compiled function
(:func:`run_sampled`); :func:`run_sampled_batch` runs that same function over samples in
parallel.  A Python controller runs in that same loop, stopped at each sampling
instant for its law (the loop's external mode, :mod:`antiswing.stepping`).

Continuous mode puts the controller inside the ODE (internal state as ODE states) and
steps a scipy ``OdeSolver`` (DOP853 by default) one step at a time, so that every solver
step and every point of the output grid (spacing ``control_period``) is checked for
non-finite values and the stop limits and fed to the metric accumulator.  A disturbance
restarts the integrator at its time.

Runs go on past chi (leaving the rail is a result); they stop as ``diverged`` at
``|x| >= rail.hard_stop``, at a non-finite state or force, or at ``|theta| >=
max_swing_deg``; a solver that cannot continue gives ``solver_failed``.
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numba
import numpy as np

from ._jit import kernel
from .controllers.base import BuiltinController, Controller, no_certificate
from .digital import (
    DG_ON,
    DIGITAL_CHANNELS,
    N_DIGITAL_CHANNELS,
    DriveParams,
    SensorParams,
    TimingParams,
    pack_digital,
)
from .dynamics import (
    accelerations,
    stable_substeps,
)
from .errors import InputError, short_repr
from .guard import (
    GP_ON,
    guard_off,
)
from .metrics import M_T_PREV, N_METRICS, metrics_init, metrics_update, summarize
from .params import (
    Disturbance,
    FrictionParams,
    InitialParams,
    ModelParams,
    P_l,
    PlantParams,
    RailParams,
    SimulationSettings,
    as_model,
    initial_state,
    pack_plant,
)
from .rng import rng_state
from .state import N_STATES
from .status import (  # noqa: F401 - re-exported: the codes of a run
    REASON_HARD_STOP,
    REASON_NONE,
    REASON_NONFINITE_FORCE,
    REASON_NONFINITE_RATE,
    REASON_NONFINITE_RHS,
    REASON_NONFINITE_STATE,
    REASON_SWING_LIMIT,
    REASON_TEXT,
    STATUS_DIVERGED,
    STATUS_NAMES,
    STATUS_OK,
    STATUS_SOLVER_FAILED,
    stop_reason,
)

#: Continuous mode gives up (``solver_failed``) after this many solver steps, or 4 per
#: output-grid point if more: a normal run takes a few hundred (exp1: ~400 in 15 s, cap
#: 60,000); an explicit method on a stiff closed loop would otherwise creep on for hours
#: (a step costs ~0.3-1 ms of Python, so the cap is about a minute at most).
MIN_SOLVER_STEP_CAP = 50_000


def max_solver_steps(settings) -> int:
    """The step cap of a continuous run (see :data:`MIN_SOLVER_STEP_CAP`)."""
    return max(MIN_SOLVER_STEP_CAP, 4 * settings.n_periods)


@kernel
def feed_points(ts, Y, F, stop, max_swing, acc):
    """Feed continuous-mode points ``(ts[i], Y[i], F[i])`` to the accumulator, in order,
    until one ends the run.

    Returns ``(n, reason)``: the number of points that belong to the result (a point with a
    non-finite state or force does not; one at the hard stop or the swing limit does) and
    the stop reason (``REASON_NONE`` when all were fed).
    """
    for i in range(ts.shape[0]):
        y = Y[i]
        for j in range(y.shape[0]):
            if not math.isfinite(y[j]):
                return i, REASON_NONFINITE_STATE
        r = stop_reason(y[0], y[1], y[2], y[3], stop, max_swing)
        if not math.isfinite(F[i]):
            return i, REASON_NONFINITE_FORCE
        metrics_update(acc, ts[i], y[0], y[1], y[2], F[i])
        if r != REASON_NONE:
            return i + 1, r
    return ts.shape[0], REASON_NONE


@dataclass
class SimulationResult:
    """One run, in either mode.

    Attributes
    ----------
    time : ndarray, shape (n,)
        [s]. Sampled mode: the control instants. Continuous mode: the output grid merged
        with the solver's own steps, in time order.
    state : ndarray, shape (n, 4)
        ``[x, xdot, theta, thetadot]`` (see :mod:`antiswing.state`).
    force : ndarray, shape (n,)
        Applied force [N] (sampled mode: the force held from that instant on).
    telemetry : dict of str to ndarray (n,)
        Named controller channels (e.g. ``omega_hat_mg``, ``rail_term``, ``lyapunov``).
    metrics : dict
        The accumulator's summary (:data:`antiswing.metrics.METRIC_KEYS`).
    status : str
        ``ok``, ``diverged`` or ``solver_failed``; ``message`` says why.
    """

    time: np.ndarray
    state: np.ndarray
    force: np.ndarray
    telemetry: dict[str, np.ndarray]
    metrics: dict[str, Any]
    status: str
    message: str
    mode: str
    controller: str
    rail: RailParams
    scenario: Any = None
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def x(self) -> np.ndarray:
        return self.state[:, 0]

    @property
    def theta_deg(self) -> np.ndarray:
        return np.degrees(self.state[:, 2])

    def columns(self) -> dict[str, np.ndarray]:
        """All time-major channels by name (time, state, force, telemetry)."""
        from .state import STATE_NAMES

        cols = {"time": self.time}
        for i, n in enumerate(STATE_NAMES):
            cols[n] = self.state[:, i]
        cols["force"] = self.force
        cols.update(self.telemetry)
        return cols

    def to_csv(self, path) -> None:
        """Write every channel as CSV (atomically)."""
        from .io import atomic_write_text

        cols = self.columns()
        names = list(cols)
        data = np.column_stack([cols[n] for n in names])
        lines = [",".join(names)]
        lines += [",".join(repr(float(v)) for v in row) for row in data]
        atomic_write_text(path, "\n".join(lines) + "\n")

    def to_npz(self, path) -> None:
        """Write every channel, the metrics and the status as ``.npz`` (atomically)."""
        import io as _io
        import json

        from .io import atomic_write_bytes

        buf = _io.BytesIO()
        np.savez(buf, **self.columns(), metrics=json.dumps(self.metrics),
                 status=self.status, message=self.message)
        atomic_write_bytes(path, buf.getvalue())

    def summary(self) -> dict[str, Any]:
        """Metrics plus status, controller and mode: what ``--json`` prints."""
        return {**self.metrics, "status": self.status, "message": self.message,
                "controller": self.controller, "mode": self.mode}

    def units(self) -> dict[str, str]:
        """Unit of every channel of :meth:`columns` (``""`` where it has none)."""
        from .state import STATE_NAMES, STATE_UNITS

        units = {"time": "s", **dict(zip(STATE_NAMES, STATE_UNITS, strict=True)), "force": "N"}
        tel_units = self.info.get("telemetry_units", {})
        for name in self.telemetry:
            units[name] = tel_units.get(name, _EXTRA_UNITS.get(name, ""))
        return units

    def to_pandas(self):
        """The trajectories as a :class:`pandas.DataFrame`, one row per recorded instant.

        Column names carry their unit (``"time [s]"``, ``"x [m]"``, ``"theta [rad]"``,
        ``"force [N]"``, ``"omega_hat_mg [N]"``; a channel without a unit keeps its bare
        name).  ``df.attrs`` holds ``controller``, ``mode``, ``status``, ``message``,
        ``metrics`` (the summary dict), ``rail`` (its fields and the resolved ``target``)
        and ``units`` (bare channel name -> unit).

        Raises
        ------
        InputError
            Nothing was recorded (``record=False``).
        """
        import pandas as pd

        if not self.time.size:
            raise InputError("to_pandas(): this result has no recorded trajectory (run with "
                             "record=True); its metrics are in result.metrics")
        units = self.units()
        cols = self.columns()
        df = pd.DataFrame({(f"{n} [{units[n]}]" if units.get(n) else n): np.asarray(v)
                           for n, v in cols.items()})
        df.attrs.update({
            "controller": self.controller, "mode": self.mode, "status": self.status,
            "message": self.message, "metrics": dict(self.metrics),
            "rail": {**self.rail.model_dump(), "target": self.rail.target},
            "units": units,
        })
        return df

    def plot(self, path=None, **kwargs):
        """Figure of x (with the +-chi lines), theta and F; see :func:`antiswing.plotting.plot_result`."""
        from .plotting import plot_result

        return plot_result(self, path=path, **kwargs)


#: Units of the channels that are not the controller's own telemetry.
_EXTRA_UNITS = {"command": "N", "x_measured": "m", "xdot_measured": "m/s",
                "theta_measured": "rad", "thetadot_measured": "rad/s",
                "guarded_command": "N", "certificate_integral": "J"}


def _telemetry_units(controller) -> dict[str, str]:
    return dict(zip(controller.telemetry_names, controller.telemetry_units, strict=False))


def _kick_schedule(disturbances, plant: PlantParams, T: float):
    dist = sorted(disturbances, key=lambda d: d.time)
    periods = np.array([int(math.ceil(d.time / T - 1e-9)) for d in dist], dtype=np.int64)
    rates = np.array([d.rate_jump(plant) for d in dist], dtype=float)
    return dist, periods, rates


def _status_message(status: int, reason: int, t: float) -> str:
    if status == STATUS_OK:
        return ""
    return f"{STATUS_NAMES[status]} at t = {t:.6g} s: {REASON_TEXT[reason]}"


#: Most points a run may record (one per control period, plus the start) [-]: at ~170
#: bytes a point (state, force, telemetry, digital channels) about 0.8 GiB before the
#: copies a CSV or a plot makes.  Continuous mode also holds its output grid (8 bytes a
#: point) when it records nothing.
MAX_RECORD_POINTS = 5_000_000


def check_record_size(settings: SimulationSettings, record: bool,
                      n_telemetry: int = 9) -> None:
    """Refuse (one-line InputError) a run whose recording could not fit in memory.

    ``n_telemetry`` is the controller's telemetry channels, for the size quoted in the
    message (default: the widest built-in row, the adaptive law's 9 channels); the limit
    itself is in points (:data:`MAX_RECORD_POINTS`)."""
    points = int(settings.n_periods) + 1
    continuous = settings.mode == "continuous"
    if not (record or continuous):
        return
    limit = MAX_RECORD_POINTS * (1 if record else 20)  # the bare grid is 20x smaller
    if points <= limit:
        return
    from .errors import InputError

    if record:
        gib = points * 8 * (1 + N_STATES + 1 + n_telemetry + N_DIGITAL_CHANNELS) / 2**30
        raise InputError(
            f"simulation.t_final / simulation.control_period = {points - 1:,} periods: "
            f"recording {points:,} points needs {gib:.3g} GiB (limit {limit:,} points); "
            "shorten simulation.t_final, use a coarser simulation.control_period, or keep "
            "the metrics only (--json without --out; record=False)")
    raise InputError(
        f"simulation.t_final / simulation.control_period = {points - 1:,} output points in "
        f"continuous mode need {points * 8 / 2**30:.3g} GiB (limit {limit:,}); shorten "
        "simulation.t_final or use a coarser simulation.control_period")


def simulate(controller: Controller, plant: PlantParams | dict | None = None,
             friction: FrictionParams | dict | None = None,
             rail: RailParams | dict | None = None,
             initial: InitialParams | dict | None = None,
             settings: SimulationSettings | dict | None = None,
             disturbances=(), record: bool = True, scenario=None, drive=None, sensors=None,
             timing=None, guard=None, model: ModelParams | dict | None = None
             ) -> SimulationResult:
    """Simulate the crane under ``controller``.

    The run starts from the controller's initial internal state (as after ``reset()``);
    the controller object is not modified.

    Parameters
    ----------
    controller : Controller
        A built-in controller (compiled loop) or any :class:`Controller` subclass.
    plant, friction : PlantParams, FrictionParams or dict
        The true crane (defaults: the paper's testbed and the default friction).
    rail : RailParams or dict
        Limit chi, target x_f (default +p_d/2), default start -p_d/2, hard stop.  It is
        the one rail of the run: a built-in controller built without a rail is handed this
        one; one built with a different rail is refused (:class:`InputError`).  Without
        ``rail`` here, the controller's rail (or the default) is used by both.
    initial : InitialParams or dict
        Initial position, velocity and swing.
    settings : SimulationSettings or dict
        Mode, horizon, control period, integrator settings.
    disturbances : sequence of Disturbance or dict
        Swing kicks.
    record : bool
        Keep trajectories (otherwise only metrics).
    drive, sensors, timing : DriveParams, SensorParams, TimingParams or dict, optional
        Digital-loop realism (sampled mode only; ideal when omitted).
    guard : optional
        Packed rail guard (sampled mode only).
    model : ModelParams or dict, optional
        The nominal model a built-in controller knows, handed over like ``rail``; default
        the controller's own when it was built with one, else the true plant's values
        (with the friction's ``smoothing``), as a scenario's ``[model]`` defaults.

    Raises
    ------
    InputError
        A bad argument (named), a rail or model that contradicts the controller's, or a
        Python controller whose ``law`` returns something other than ``(force, rate)``.
    """
    plant = _arg(plant, PlantParams, "plant")
    friction = _arg(friction, FrictionParams, "friction")
    initial = _arg(initial, InitialParams, "initial")
    settings = _arg(settings, SimulationSettings, "settings")
    drive = None if drive is None else _arg(drive, DriveParams, "drive")
    sensors = None if sensors is None else _arg(sensors, SensorParams, "sensors")
    timing = None if timing is None else _arg(timing, TimingParams, "timing")
    disturbances = _disturbances(disturbances)
    controller, rail = bind_controller(controller, rail, model, plant, friction)
    check_record_size(settings, record, len(controller.telemetry_names))
    digital = pack_digital(drive or DriveParams(), sensors or SensorParams(),
                           timing or TimingParams(), settings.control_period)
    if settings.mode == "sampled":
        res = _simulate_sampled(controller, plant, friction, rail, initial, settings,
                                disturbances, record, drive, sensors, timing, guard)
    else:
        if digital[DG_ON] != 0.0 or guard is not None:
            raise InputError("simulation.mode = 'continuous': the drive, sensor, timing and "
                             "guard models exist only in sampled mode")
        res = _simulate_continuous(controller, pack_plant(plant, friction),
                                   initial_state(rail, initial), plant, rail, settings,
                                   disturbances, record)
    res.scenario = scenario
    return res


def _arg(value, cls, name: str):
    """An argument of :func:`simulate` as a ``cls`` (:func:`antiswing.params.as_model`)."""
    return as_model(value, cls, name, caller="simulate")


def _disturbances(items) -> tuple:
    if items is None:
        return ()
    if isinstance(items, (Disturbance, dict)):
        items = (items,)
    if not isinstance(items, (list, tuple)):
        raise InputError(f"simulate(disturbances=...): must be a list of Disturbance (or "
                         f"dicts), not {type(items).__name__} {short_repr(items)}")
    return tuple(_arg(d, Disturbance, f"disturbance[{i}]") for i, d in enumerate(items))


def bind_controller(controller, rail, model, plant: PlantParams, friction: FrictionParams):
    """The controller to run and the run's rail: one source of truth for both.

    A built-in controller built without a rail (nominal model) is handed the simulation's
    (a copy; ``controller`` is not modified).  One built with an explicit rail (model)
    that differs from an explicit ``rail`` (``model``) here is an :class:`InputError`
    naming both.  Without ``rail``, the controller's rail is the run's.
    """
    if isinstance(controller, type) and issubclass(controller, Controller):
        raise InputError(f"simulate(controller={controller.__name__}): pass an instance, "
                         f"e.g. {controller.__name__}()")
    if not isinstance(controller, Controller):
        raise InputError(f"simulate(controller=...): must be a Controller (a built-in one or "
                         f"a subclass of antiswing.Controller), not {type(controller).__name__}"
                         f" {short_repr(controller)}")
    rail = None if rail is None else _arg(rail, RailParams, "rail")
    model = None if model is None else _arg(model, ModelParams, "model")
    if not isinstance(controller, BuiltinController):
        rail = rail if rail is not None else RailParams()
        bind = getattr(controller, "bind", None)
        if bind is not None:  # a Python controller that takes the run's rail and model
            if model is None:
                model = ModelParams(**plant.model_dump(), smoothing=friction.smoothing)
            bound = bind(rail=rail, model=model)
            if not isinstance(bound, Controller):
                raise InputError(f"controller '{controller.name}' "
                                 f"({type(controller).__name__}).bind(rail, model) returned "
                                 f"{short_repr(bound)}: it must return a Controller")
            controller = bound
        return controller, rail
    new_rail = new_model = None
    if controller.rail_given:
        if rail is not None and rail != controller.rail:
            raise InputError(
                f"the {controller.name} controller was built with rail = "
                f"{_brief(controller.rail)} but the simulation has rail = {_brief(rail)}: "
                "give the rail once (to simulate, or to the controller)")
        rail = controller.rail
    else:
        rail = rail if rail is not None else RailParams()
        if rail != controller.rail:
            new_rail = rail
    if controller.model_given:
        if model is not None and model != controller.model:
            raise InputError(
                f"the {controller.name} controller was built with model = "
                f"{_brief(controller.model)} but the simulation has model = {_brief(model)}: "
                "give the nominal model once (to simulate, or to the controller)")
    else:
        if model is None:
            model = ModelParams(**plant.model_dump(), smoothing=friction.smoothing)
        if model != controller.model:
            new_model = model
    if new_rail is not None or new_model is not None:
        controller = controller.with_context(rail=new_rail, model=new_model)
    return controller, rail


def _brief(obj) -> str:
    """``RailParams(distance=0.4, limit=0.302)``: the fields that are set."""
    fields = ", ".join(f"{k}={v!r}" for k, v in obj.model_dump(exclude_none=True).items())
    return short_repr(f"{type(obj).__name__}({fields})", 160)[1:-1]


def _internal0(controller: Controller) -> np.ndarray:
    raw = controller.initial_internal()
    try:
        z = np.array(raw, dtype=float).reshape(-1) if raw is not None else np.zeros(0)
    except (TypeError, ValueError):
        z = None
    if z is None or (raw is not None and np.ndim(raw) > 1):
        raise InputError(f"controller '{controller.name}' ({type(controller).__name__})."
                         f"initial_internal() returned {short_repr(raw)}: it must be a 1-d "
                         "array of numbers (empty for a static law)")
    if not np.all(np.isfinite(z)):
        raise InputError(f"controller '{controller.name}' ({type(controller).__name__})."
                         f"initial_internal() = {short_repr(z)}: must be finite")
    return z


@dataclass(frozen=True)
class PackedRun:
    """Everything the compiled sampled loop needs for one run, as flat arrays.

    Built by :func:`pack_run`; used by the single run and, row by row, by
    :func:`run_packed` for batches, so both paths call the kernel with the same numbers.
    """

    p: np.ndarray
    #: The law module (a controller class, or e.g. the attack laws): its generated loop
    #: runs this run (``law.loops()``).
    law: type
    cp: np.ndarray
    z0: np.ndarray
    s0: np.ndarray
    T: float
    substeps: int
    n_periods: int
    stop: float
    max_swing: float
    kick_period: np.ndarray
    kick_rate: np.ndarray
    chi: float
    x_f: float
    dg: np.ndarray
    rng: np.ndarray
    gp: np.ndarray
    #: The operator's release time [s] (NaN: not an operator run) and sway band [m], for
    #: the accumulator's after-release metrics.
    release: float = math.nan
    quiet: float = math.nan
    sway_band: float = 5e-3

    @property
    def group_key(self) -> tuple:
        """Runs with the same key can share one batch call."""
        return (self.law, self.cp.shape[0], self.T, self.substeps, self.n_periods, self.max_swing,
                self.z0.shape[0])


def release_of(controller) -> dict:
    """The operator mode's release time [s], the time its command is at rest [s] and its
    sway band [m] for the accumulator (NaN and the default band for other controllers)."""
    return {"release": float(getattr(controller, "release_time", math.nan)),
            "quiet": float(getattr(controller, "quiet_time", math.nan)),
            "sway_band": float(getattr(controller, "sway_band", 5e-3))}


def pack_run(controller: Controller, plant: PlantParams, friction: FrictionParams,
             rail: RailParams, initial: InitialParams, settings: SimulationSettings,
             disturbances=(), drive=None, sensors=None, timing=None,
             guard=None) -> PackedRun:
    """Pack a sampled run of a compiled controller (built-in or a user's
    :class:`~antiswing.CompiledController`) for its generated loop.

    ``drive``, ``sensors``, ``timing`` (:mod:`antiswing.digital`) default to ideal; the
    PRNG state comes from ``settings.seed``; ``guard`` is a packed guard array or None.
    """
    if not controller.is_compiled():
        raise InputError(f"controller '{controller.name}' ({type(controller).__name__}) is a "
                         "Python controller: only compiled laws (the built-ins and "
                         "antiswing.CompiledController subclasses) run in the compiled batch "
                         "path")
    controller, rail = bind_controller(controller, rail, None, plant, friction)
    T = settings.control_period
    _, kick_period, kick_rate = _kick_schedule(disturbances, plant, T)
    z0 = _internal0(controller)
    p = pack_plant(plant, friction)
    return PackedRun(
        p=p, law=type(controller),
        cp=np.asarray(controller.packed, dtype=float), z0=z0 if z0.size else np.zeros(1),
        s0=initial_state(rail, initial), T=T, substeps=stable_substeps(p, T, settings.substeps),
        n_periods=settings.n_periods, stop=rail.stop,
        max_swing=math.radians(settings.max_swing_deg), kick_period=kick_period,
        kick_rate=kick_rate, chi=rail.limit, x_f=rail.target,
        dg=pack_digital(drive or DriveParams(), sensors or SensorParams(),
                        timing or TimingParams(), T),
        rng=rng_state(settings.seed), gp=guard_off() if guard is None else guard,
        **release_of(controller))


def stack_kicks(runs: list[PackedRun]) -> tuple[np.ndarray, np.ndarray]:
    """The runs' kick periods and rates as two rows-per-run arrays for a batch kernel,
    padded with a period after the last (never reached) and a zero rate."""
    n_k = max(r.kick_period.shape[0] for r in runs)
    KP = np.full((len(runs), n_k), runs[0].n_periods + 1, dtype=np.int64)
    KR = np.zeros((len(runs), n_k))
    for j, r in enumerate(runs):
        nk = r.kick_period.shape[0]
        KP[j, :nk] = r.kick_period
        KR[j, :nk] = r.kick_rate
    return KP, KR


def batch_groups(runs) -> tuple[np.ndarray, np.ndarray, list[list[int]]]:
    """Zeroed ``(ACC, STATUS)`` for ``runs`` and the indices of the runs that can share one
    batch call (the same ``group_key``), in order of first appearance."""
    ACC = np.zeros((len(runs), N_METRICS))
    STATUS = np.zeros((len(runs), 3), dtype=np.int64)
    groups: dict[tuple, list[int]] = {}
    for i, r in enumerate(runs):
        groups.setdefault(r.group_key, []).append(i)
    return ACC, STATUS, list(groups.values())


@contextmanager
def batch_threads(n: int):
    """Run a batch kernel of ``n`` samples on at most ``n`` threads: an idle OpenMP
    thread spinning against a busy core made a one-sample batch 10x slower than the bare
    kernel."""
    threads = numba.get_num_threads()
    numba.set_num_threads(max(1, min(threads, n)))
    try:
        yield
    finally:
        numba.set_num_threads(threads)


def run_packed(runs: list[PackedRun]) -> tuple[np.ndarray, np.ndarray]:
    """Run many packed runs (metrics only), in parallel over samples.

    Returns
    -------
    acc : ndarray, shape (n, N_METRICS)
        Accumulators, row i for ``runs[i]`` (bit-identical to a single run of it).
    status : ndarray of int64, shape (n, 3)
        ``(status, reason, rows)`` per run.
    """
    ACC, STATUS, groups = batch_groups(runs)
    for idx in groups:
        r0 = runs[idx[0]]
        P = np.stack([runs[i].p for i in idx])
        CP = np.stack([runs[i].cp for i in idx])
        Z = np.stack([runs[i].z0 for i in idx])
        S0 = np.stack([runs[i].s0 for i in idx])
        stop = np.array([runs[i].stop for i in idx])
        DG = np.stack([runs[i].dg for i in idx])
        RNG = np.stack([runs[i].rng for i in idx])  # copies: the kernel advances them
        GP = np.stack([runs[i].gp for i in idx])
        KP, KR = stack_kicks([runs[i] for i in idx])
        acc = np.zeros((len(idx), N_METRICS))
        for j, i in enumerate(idx):
            metrics_init(acc[j], runs[i].chi, runs[i].x_f, runs[i].p[P_l], runs[i].release,
                         runs[i].quiet, runs[i].sway_band)
        st = np.zeros((len(idx), 3), dtype=np.int64)
        with batch_threads(len(idx)):
            r0.law.loops().run_sampled_batch(P, CP, Z, S0, r0.T, r0.substeps, r0.n_periods, stop,
                              r0.max_swing, KP, KR, DG, RNG, GP, acc, st)
        ACC[idx] = acc
        STATUS[idx] = st
    return ACC, STATUS


def _simulate_sampled(controller, plant, friction, rail, initial, settings, disturbances,
                      record, drive=None, sensors=None, timing=None, guard=None):
    T = settings.control_period
    n = settings.n_periods
    acc = np.zeros(N_METRICS)
    # the kernel's own source run by Python: the same numbers (constants written into the
    # array), without loading one more compiled function at start-up
    metrics_init.py_func(acc, rail.limit, rail.target, plant.rope_length,
                         *release_of(controller).values())
    rows = n + 1 if record else 1
    names = controller.telemetry_names
    if controller.is_compiled():
        pr = pack_run(controller, plant, friction, rail, initial, settings, disturbances,
                      drive, sensors, timing, guard)
        z = pr.z0.copy()
        t_out = np.zeros(rows)
        s_out = np.zeros((rows, N_STATES))
        f_out = np.zeros(rows)
        tel = np.zeros((rows, max(1, len(names))))
        dig = np.zeros((rows, N_DIGITAL_CHANNELS))
        status, reason, done = pr.law.loops().run_sampled(
            pr.p, pr.cp, z, pr.s0, T, pr.substeps, n, pr.stop, pr.max_swing,
            pr.kick_period, pr.kick_rate, pr.dg,
            pr.rng.copy() if pr.dg[DG_ON] != 0.0 else None,  # None: ideal loop (see kernel)
            pr.gp if pr.gp[GP_ON] != 0.0 else None, record, t_out, s_out, f_out,
            tel if record else None, dig, acc)
        digital_on = pr.dg[DG_ON] != 0.0 or pr.gp[GP_ON] != 0.0
        z_final = z[: len(controller.initial_internal())]
    else:
        # a Python law: the same compiled loop in its external mode (antiswing.stepping),
        # the law called from Python at each sampling instant
        from .stepping import packed_external

        pr = packed_external(plant, friction, rail, initial, settings, disturbances, drive,
                             sensors, timing, guard)
        digital_on = pr.dg[DG_ON] != 0.0 or pr.gp[GP_ON] != 0.0
        status, reason, done, t_out, s_out, f_out, tel, dig, z_final = _python_stepped_loop(
            controller, pr, _internal0(controller), record, acc)
    if record:
        t_out, s_out, f_out = t_out[:done], s_out[:done], f_out[:done]
        telemetry = {nm: tel[:done, i].copy() for i, nm in enumerate(names)}
        if digital_on:
            for i, nm in enumerate(DIGITAL_CHANNELS):
                telemetry[nm] = dig[:done, i].copy()
    else:
        t_out, s_out, f_out, telemetry = np.zeros(0), np.zeros((0, 4)), np.zeros(0), {}
    if reason == REASON_NONFINITE_FORCE:
        t_stop = done * T  # the instant whose force was not finite (no row for it)
    else:
        t_stop = float(t_out[-1]) if record and done else max(done - 1, 0) * T
        if not record and reason in (REASON_HARD_STOP, REASON_SWING_LIMIT):
            # the stop instant is the last point fed to the metrics (the record's last row)
            t_stop = float(acc[M_T_PREV])
    return SimulationResult(
        time=t_out, state=s_out, force=f_out, telemetry=telemetry, metrics=summarize(acc),
        status=STATUS_NAMES[status], message=_status_message(status, reason, t_stop),
        mode="sampled", controller=controller.name, rail=rail,
        info={"internal_final": z_final, "accumulator": acc, "periods": int(n),
              "reason": int(reason), "instants": int(done),
              "telemetry_units": _telemetry_units(controller)})


class _LawDiverged(Exception):
    """The closed loop's derivative is not finite at the start of a segment."""

    def __init__(self, t: float, reason: int):
        super().__init__(t, reason)
        self.t = t
        self.reason = reason


def call_law(controller: Controller, t: float, state: np.ndarray, z: np.ndarray):
    """``controller.law(t, state, z)`` checked: returns ``(force, rate)`` as a float and a
    float array of ``z``'s length, or raises :class:`InputError` naming the controller and
    what it returned (a law returning None, a string, or a rate of the wrong length)."""
    out = controller.law(t, state, z)
    who = f"controller '{controller.name}' ({type(controller).__name__}).law"
    if not (isinstance(out, (tuple, list)) and len(out) == 2):
        raise InputError(f"{who} returned {short_repr(out)}: it must return (force [N], "
                         f"internal rate dz/dt with {z.size} entries)")
    F, rate = out
    if isinstance(F, (str, bytes, bool, np.bool_)) or np.ndim(F) != 0:
        raise InputError(f"{who} returned the force {short_repr(F)}: it must be a number [N]")
    try:
        F = float(F)
    except (TypeError, ValueError):
        raise InputError(f"{who} returned the force {short_repr(F)}: it must be a number "
                         "[N]") from None
    if z.size == 0 and (rate is None or np.size(rate) == 0):
        return F, _NO_RATE
    try:
        r = np.asarray(rate, dtype=float)
    except (TypeError, ValueError):
        r = None
    if r is None or r.size != z.size:
        raise InputError(f"{who} returned the internal rate {short_repr(rate)}: it must be "
                         f"{z.size} numbers, one per entry of initial_internal()")
    return F, r.reshape(z.shape)


_NO_RATE = np.zeros(0)


def _telemetry_row(controller, t, state, z, p) -> np.ndarray:
    """``controller.telemetry(...)`` checked against ``telemetry_names``."""
    raw = controller.telemetry(t, state, z, p)
    n = len(controller.telemetry_names)
    try:
        row = np.asarray(raw, dtype=float)
    except (TypeError, ValueError):
        row = None
    if row is None or row.shape != (n,):
        raise InputError(f"controller '{controller.name}' ({type(controller).__name__})."
                         f"telemetry returned {short_repr(raw)}: it must be {n} numbers, one "
                         f"per entry of telemetry_names")
    return row


def _python_stepped_loop(controller, pr: PackedRun, z0, record, acc):
    """The sampled loop for a Python controller: :func:`run_sampled` itself, in its
    external mode (:class:`antiswing.stepping.Crane`), stopping at each sampling instant
    for the law, which is called from Python on what the sensors gave.  So the timing,
    drive, sensors, guard, plant and metrics are those of a compiled law's run, bit for bit.

    The law's internal state advances by forward Euler after each call (not after the last
    one); a non-finite rate ends the run at that instant as ``diverged``
    (``REASON_NONFINITE_RATE``: the instant's row, whose force was finite, is kept, and
    ``internal_final`` is the last finite estimate).

    Returns ``(status, reason, rows, t, state, force, telemetry, digital, z_final)``.
    """
    from .stepping import Crane

    crane = Crane.from_packed(pr, record=record)
    names = controller.telemetry_names
    tel = np.zeros((pr.n_periods + 1 if record else 1, len(names)))
    z = z0.copy()
    T = pr.T
    n = pr.n_periods
    from .loop import EW_K, EW_PHASE, EW_S_K, EW_XM

    crane.reset()
    ew = crane._ew  # the loop's state (read in place: this loop is the hot path)
    rate_stop = False
    while ew[EW_PHASE] == 1.0:
        k = int(ew[EW_K])
        s_k = float(ew[EW_S_K])
        F, rate = call_law(controller, s_k, ew[EW_XM:EW_XM + 4].copy(), z)
        if record and names and math.isfinite(F):
            tel[k] = _telemetry_row(controller, s_k, crane.true_state, z, pr.p)
        if k < n and z.size and math.isfinite(F):
            with np.errstate(all="ignore"):
                z_next = z + T * rate
            if not np.all(np.isfinite(z_next)):
                # the estimate would leave the reals: the run ends here
                crane.finish(F)
                rate_stop = True
                break
            z = z_next
        crane.step(F)
    status, reason, rows = crane._result
    if rate_stop:
        status, reason = STATUS_DIVERGED, REASON_NONFINITE_RATE
    acc[:] = crane.accumulator
    if record:
        tr = crane.trajectory()
        if names and reason in (REASON_HARD_STOP, REASON_SWING_LIMIT) and rows >= 1:
            # the stop row: telemetry at the stop, with the estimate as it then was
            tel[rows - 1] = _telemetry_row(controller, float(tr["time"][-1]),
                                           tr["state"][-1], z, pr.p)
        dig = crane._dig_out
        return (status, reason, rows, tr["time"], tr["state"], tr["force"], tel, dig, z)
    return status, reason, rows, np.zeros(0), np.zeros((0, 4)), np.zeros(0), tel, None, z


#: Run builtin laws' DOP853 continuous runs through scipy's solver (the Python loop)
#: instead of the compiled one: for tests and benchmarks that compare the two.
_FORCE_SCIPY_CONTINUOUS = False


def _solver_class(method: str):
    from scipy.integrate import BDF, DOP853, LSODA, RK23, RK45, Radau

    return {"DOP853": DOP853, "RK45": RK45, "RK23": RK23, "Radau": Radau, "BDF": BDF,
            "LSODA": LSODA}[method]


def _simulate_continuous(controller, p, s0, plant, rail, settings, disturbances, record):
    if not controller.supports_continuous:
        if controller.name == "smc":
            why, fix = "is discontinuous (switching = 'sign')", " or switching = 'tanh'"
        else:  # e.g. the MPC, which holds its input between solves
            why, fix = "is a sampled-only law (not smooth enough for an ODE solver)", ""
        raise InputError(f"controller '{controller.name}' {why} and cannot run in continuous "
                         f"mode; use mode = 'sampled'{fix}")
    z0 = _internal0(controller)
    nz = z0.size
    builtin = controller.is_compiled()
    cp = controller.packed if builtin else None
    loops = controller.loops() if builtin else None

    bad_force = []  # times at which the law gave a non-finite force inside the solver
    bad_rate = []  # ... a non-finite internal rate (Python laws)

    def fun(t, y):
        out = np.empty_like(y)
        if builtin:
            F = loops.closed_loop_rhs(t, y, p, cp, nz, out)
            if not math.isfinite(F) and np.all(np.isfinite(y)):
                # the law's own failure (a NaN stage state makes any law's force NaN)
                bad_force.append(t)
        else:
            F, rate = call_law(controller, t, y[:4], y[4:4 + nz])
            state_ok = bool(np.all(np.isfinite(y)))
            if not math.isfinite(F) and state_ok:
                bad_force.append(t)
            if not np.all(np.isfinite(rate)) and state_ok:
                bad_rate.append(t)
            xdd, thdd = accelerations(y[0], y[1], y[2], y[3], F, p)
            out[0], out[1], out[2], out[3] = y[1], xdd, y[3], thdd
            out[4:4 + nz] = rate
            out[4 + nz] = 0.0
        return out

    def forces(ts, Y):
        F = np.empty(Y.shape[0])
        if builtin:
            loops.closed_loop_forces(np.asarray(ts, dtype=float), Y, p, cp, nz, F)
        else:
            for i, yy in enumerate(Y):
                with np.errstate(all="ignore"):
                    F[i] = call_law(controller, float(ts[i]), yy[:4], yy[4:4 + nz])[0]
        return F

    names = list(controller.telemetry_names)
    # a law with a stability certificate (the adaptive law's (17)) gets its integral
    has_cert = builtin and controller.certificate_kernel is not no_certificate
    if has_cert:
        names.append("certificate_integral")
    T_out = settings.control_period
    t_final = settings.n_periods * T_out
    grid = np.arange(settings.n_periods + 1) * T_out
    dist, _, rates = _kick_schedule(disturbances, plant, T_out)
    kick_times = [d.time for d in dist if d.time < t_final]
    max_swing = math.radians(settings.max_swing_deg)
    acc = np.zeros(N_METRICS)
    metrics_init(acc, rail.limit, rail.target, plant.rope_length,
                 *release_of(controller).values())
    t_l, y_l, f_l = [], [], []  # blocks of accepted points
    n_steps = 0
    status, reason, message = STATUS_OK, REASON_NONE, ""
    y = np.concatenate([s0, z0, [0.0]])
    t = 0.0
    bounds = [*kick_times, t_final]
    t_fail = [0.0]

    def emit(ts, Y):
        """Feed a block of points (grid points inside a step, then its end) in order."""
        nonlocal status, reason
        F = forces(ts, Y)
        n, r = feed_points(ts, Y, F, rail.stop, max_swing, acc)
        if builtin and n:
            loops.monitor_points(np.asarray(ts, dtype=float), Y, n, cp, acc)
        if record and n:
            t_l.append(ts[:n])
            y_l.append(Y[:n].copy())
            f_l.append(F[:n])
        if r == REASON_NONE:
            return True
        status, reason = STATUS_DIVERGED, r
        t_fail[0] = float(ts[n]) if r in (REASON_NONFINITE_STATE, REASON_NONFINITE_FORCE) \
            else float(ts[n - 1])
        return False

    max_steps = max_solver_steps(settings)
    compiled = builtin and settings.method == "DOP853" and not _FORCE_SCIPY_CONTINUOUS
    alive = not compiled and emit(np.zeros(1), y[None, :])
    if compiled:
        # the whole DOP853 stepping loop compiled with the law (antiswing.loop); the same
        # algorithm, points and stops as the Python loop below, which stays for Python
        # controllers and the other methods
        cap = len(grid) + max_steps + len(kick_times) + 1 if record else 1
        out_t, out_y, out_f = np.empty(cap), np.empty((cap, y.size)), np.empty(cap)
        status, reason, rows, n_steps, t_fail_c, fail_kind, t_solver = loops.run_continuous(
            p, cp, nz, y, grid, np.array(kick_times, dtype=float),
            np.array(rates[:len(kick_times)], dtype=float), settings.rtol, settings.atol,
            rail.stop, max_swing, max_steps, acc, record, out_t, out_y, out_f)
        t_fail[0] = t_fail_c
        if fail_kind == 1:
            message = (f"solver_failed at t = {t_solver:.6g} s: Required step size is less "
                       "than spacing between numbers.")
        elif fail_kind == 2:
            message = (f"solver_failed at t = {t_solver:.6g} s: {max_steps:,} solver "
                       "steps and not done (the closed loop is stiff at these values:"
                       " use method = 'Radau' or 'BDF', or sampled mode)")
        if record and rows:
            t_l.append(out_t[:rows])
            y_l.append(out_y[:rows])
            f_l.append(out_f[:rows])
    Solver = None if compiled else _solver_class(settings.method)
    gi = 1  # next grid index to emit
    seg = 0
    while alive and seg < len(bounds):
        t_end = bounds[seg]
        if t_end > t:
            try:
                n_bad = (len(bad_force), len(bad_rate))
                with np.errstate(all="ignore"):
                    f0 = fun(t, y)
                if not np.all(np.isfinite(f0)):
                    # a NaN derivative at the start of a segment makes the solver's first
                    # step size NaN, and its step loop never ends: stop here instead
                    raise _LawDiverged(t, REASON_NONFINITE_FORCE if len(bad_force) > n_bad[0]
                                       else REASON_NONFINITE_RATE if len(bad_rate) > n_bad[1]
                                       else REASON_NONFINITE_RHS)
                with np.errstate(all="ignore"):
                    solver = Solver(fun, t, y, t_end, rtol=settings.rtol, atol=settings.atol)
            except _LawDiverged as exc:
                status, reason = STATUS_DIVERGED, exc.reason
                t_fail[0] = exc.t
                break
            except InputError:
                raise
            except Exception as exc:  # noqa: BLE001 - the solver's own complaint is the message
                status, message = STATUS_SOLVER_FAILED, f"solver_failed at t = {t:.6g} s: {exc}"
                break
            while alive and solver.status == "running":
                with np.errstate(all="ignore"):
                    msg = solver.step()
                n_steps += 1
                if solver.status == "failed":
                    if bad_force or bad_rate:
                        # the solver failed because the law's force (rate) went non-finite
                        # inside its stages: that is a divergence of the closed loop
                        reason = REASON_NONFINITE_FORCE if bad_force else REASON_NONFINITE_RATE
                        status = STATUS_DIVERGED
                        message = _status_message(status, reason,
                                                  float(min(bad_force or bad_rate)))
                    else:
                        status = STATUS_SOLVER_FAILED
                        message = f"solver_failed at t = {solver.t:.6g} s: {msg}"
                    alive = False
                    break
                t_new = solver.t
                g_end = int(np.searchsorted(grid, t_new, side="left"))  # grid < t_new
                if g_end > gi:
                    ts = np.append(grid[gi:g_end], t_new)
                    Y = np.vstack([solver.dense_output()(grid[gi:g_end]).T, solver.y])
                else:
                    ts = np.array([t_new])
                    Y = solver.y[None, :]
                gi = g_end + 1 if (g_end < len(grid) and grid[g_end] == t_new) else g_end
                alive = emit(ts, Y)
                if alive and n_steps >= max_steps and solver.status == "running":
                    status = STATUS_SOLVER_FAILED
                    message = (f"solver_failed at t = {solver.t:.6g} s: {max_steps:,} solver "
                               "steps and not done (the closed loop is stiff at these values:"
                               " use method = 'Radau' or 'BDF', or sampled mode)")
                    alive = False
            t, y = solver.t, solver.y.copy()
        seg += 1
        if alive and seg < len(bounds) + 0 and seg - 1 < len(kick_times):
            # a kick at the end of this segment: the post-kick state is a new point at the
            # same time, from which the integrator restarts
            y[3] += rates[seg - 1]
            alive = emit(np.array([t]), y[None, :])
    if status != STATUS_OK and not message:
        message = _status_message(status, reason, t_fail[0])
    if record and t_l:
        Y = np.concatenate(y_l)
        time = np.concatenate(t_l)
        n_tel = len(controller.telemetry_names)
        if builtin:
            tel = np.zeros((len(time), max(1, n_tel)))
            loops.telemetry_rows(time, Y, cp, nz, p, tel)
            tel = tel[:, :n_tel]
        else:
            z_empty = np.zeros(0)
            tel = np.array([_telemetry_row(controller, tt, yy[:4], yy[4:4 + nz] if nz else
                                           z_empty, p) for tt, yy in zip(time, Y, strict=True)],
                           dtype=float).reshape(len(time), n_tel)
        if has_cert:
            tel = np.column_stack([tel, Y[:, 4 + nz]])
        telemetry = {nm: tel[:, i].copy() for i, nm in enumerate(names)}
        state, force = Y[:, :4].copy(), np.concatenate(f_l)
    else:
        time, state, force, telemetry = np.zeros(0), np.zeros((0, 4)), np.zeros(0), {}
    return SimulationResult(
        time=time, state=state, force=force, telemetry=telemetry, metrics=summarize(acc),
        status=STATUS_NAMES[status], message=message, mode="continuous",
        controller=controller.name, rail=rail,
        info={"solver_steps": n_steps, "accumulator": acc, "grid_spacing": T_out,
              "internal_final": y[4:4 + nz].copy(),
              "telemetry_units": _telemetry_units(controller)})
