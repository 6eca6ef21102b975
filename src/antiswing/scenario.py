"""Scenarios: TOML files validated into one frozen model, and the bundled ones of Section 4.

A scenario has these tables (SI units; every key optional, defaults in brackets are the
paper's Experiment 1)::

    name = "exp1"                 description = "..."
    [plant]       trolley_mass, payload_mass, rope_length, gravity, pivot_damping
    [friction]    static (f_r0), quadratic (k_r <= 0), smoothing (eps)
    [model]       nominal values the controllers may know: the [plant] keys plus
                  smoothing; each defaults to the plant's (friction's) value
    [rail]        distance (p_d), limit (chi), hard_stop, target (x_f, default +p_d/2)
    [initial]     swing_deg, swing_rate_deg_s, position (x(0), default -p_d/2),
                  velocity (xdot(0), default 0)
    [controller]  kind, and one subtable of gains per kind: [controller.pd],
                  [controller.adaptive], [controller.active], [controller.smc]
    [simulation]  mode, t_final, control_period, substeps, method, rtol, atol, seed,
                  max_swing_deg
    [[disturbance]] time, swing_deg
    [hoist]       present, initial_length, target_length, equivalent_mass, force_limit,
                  viscous, static, smoothing, min_length, max_length, locked, speed,
                  acceleration,
                  position_gain, velocity_gain, encoder_resolution, encoder_noise,
                  drive_lag, drive_slew_rate, drive_delay (antiswing.hoist; absent: the
                  fixed rope)

An unknown key names itself; a bad value names the field, the value and the allowed
range (:class:`antiswing.errors.InputError`, one line).
"""

from __future__ import annotations

import difflib
import functools
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from .controllers import CONTROLLERS
from .controllers.active import ActiveGains
from .controllers.adaptive import AdaptiveGains
from .controllers.mpc import MPCGains
from .controllers.nmpc import NMPCGains
from .controllers.operator import OperatorGains
from .controllers.pd import PDGains
from .controllers.scheduled import ScheduledLQRGains
from .controllers.shaping import ShaperGains
from .controllers.smc import SMCGains
from .digital import DriveParams, SensorParams, TimingParams
from .errors import InputError, short_repr
from .guard import GuardParams, force_bound, missing_bound_message
from .hoist import HoistParams
from .params import (
    Disturbance,
    FrictionParams,
    Frozen,
    InitialParams,
    ModelParams,
    PlantParams,
    RailParams,
    SimulationSettings,
    build,
    check_initial,
    format_validation_error,
)
from .planning import PlanBounds


class ModelSection(Frozen):
    """``[model]``: nominal values; a missing key takes the true plant's value."""

    trolley_mass: float | None = Field(None, gt=0)
    payload_mass: float | None = Field(None, gt=0)
    rope_length: float | None = Field(None, gt=0)
    gravity: float | None = Field(None, gt=0)
    pivot_damping: float | None = Field(None, ge=0)
    smoothing: float | None = Field(None, gt=0)

    def resolve(self, plant: PlantParams, friction: FrictionParams) -> ModelParams:
        """The nominal model with every default filled in from the plant."""
        vals = plant.model_dump()
        vals["smoothing"] = friction.smoothing
        vals.update({k: v for k, v in self.model_dump().items() if v is not None})
        return ModelParams(**vals)


class PlannerSection(PlanBounds):
    """``[controller.planner]``: the bounds of the minimum-time plan
    (:class:`antiswing.planning.PlanBounds`) and the gains of its tracking loop."""

    k_p: float = Field(1800.0, gt=0, description="tracking position gain [N/m]")
    k_d: float = Field(216.0, ge=0, description="tracking velocity gain [N s/m]")


#: Controllers of docs/BASELINES.md, built from the scenario's model, rail and start.  The
#: shaper is a compiled law (every path, the batch kernel and the hoisting crane); mpc,
#: nmpc and planner are Python controllers (campaigns through worker processes, slower).
BASELINES = ("shaper", "mpc", "nmpc", "planner")
#: How far [m] a scenario's rail.target may be from where the operator's profile puts the
#: trolley (below the 4 mm arrival band; TOML decimals of a computed end point fit).
OPERATOR_TARGET_TOLERANCE = 5e-4
#: ``cbf:X`` names controller X behind the CBF rail filter (labelled ``X+cbf``).
CBF_PREFIX = "cbf:"


@functools.lru_cache(maxsize=16)
def _cached_plan(solve, model, rail, bounds, start):
    """The minimum-time plan of (model, rail, bounds, start), solved once per process: a
    campaign's samples share the frozen nominal model, and IPOPT is deterministic, so the
    cached plan is the one a fresh solve gives (the tracker only reads it)."""
    return solve(model, rail, bounds, start=start)


def _toml_key(key: str) -> str:
    """A TOML key: bare when it can be (``my-pd`` is a bare key), quoted otherwise."""
    import json

    return key if key and all(ch.isalnum() or ch in "-_" for ch in key) else json.dumps(key)


def _is_name(text: str) -> bool:
    """A controller name: letters, digits, '-' and '_' (it keys [controller.<name>])."""
    return bool(text) and len(text) <= 64 and all(ch.isalnum() or ch in "-_" for ch in text)


class ControllerSection(Frozen):
    """``[controller]``: the default kind and the gains of every kind.

    ``kind`` is a built-in name, a baseline, a controller registered by an installed
    package (entry-point group ``antiswing.controllers``), ``package.module:Class`` or
    ``FILE.py:Class`` (a relative path is taken from the scenario file's folder).  The
    gains of your own controller named ``my-pd`` go in ``[controller.my-pd]`` and are
    validated by its gains model when it runs; a section whose name is close to a built-in
    one (``[controller.adaptve]``) is refused as a likely typo.
    """

    model_config = ConfigDict(frozen=True, extra="allow", allow_inf_nan=False,
                              validate_default=True)

    kind: str = "adaptive"
    pd: PDGains = PDGains()
    adaptive: AdaptiveGains = AdaptiveGains()
    active: ActiveGains = ActiveGains()
    smc: SMCGains = SMCGains()
    lqr_scheduled: ScheduledLQRGains = ScheduledLQRGains()
    shaper: ShaperGains = ShaperGains()
    mpc: MPCGains = MPCGains()
    nmpc: NMPCGains = NMPCGains()
    planner: PlannerSection = PlannerSection()
    operator: OperatorGains = OperatorGains()

    @model_validator(mode="after")
    def _user_sections(self) -> ControllerSection:
        kind = self.kind
        builtin = (*type(self).model_fields.keys() - {"kind"},)
        if not (kind in builtin or ":" in kind or _is_name(kind)):
            raise ValueError(f"controller.kind = {short_repr(kind)}: must be one of "
                             f"{', '.join(sorted(builtin))}, the name of an installed "
                             "controller, package.module:Class or FILE.py:Class")
        for name, value in (self.model_extra or {}).items():
            close = difflib.get_close_matches(name, builtin, n=1, cutoff=0.75)
            if close or not _is_name(name):
                hint = f" (did you mean '{close[0]}'?)" if close else ""
                raise ValueError(f"unknown key 'controller.{name}'{hint}: the sections are "
                                 f"{', '.join(sorted(builtin))}, or [controller.<name>] for "
                                 "your own controller of that name")
            if not isinstance(value, dict):
                raise ValueError(f"controller.{name} = {short_repr(value)}: must be a table "
                                 f"of the gains of controller '{name}'")
        return self

    def gains_of(self, name: str) -> dict:
        """The raw ``[controller.<name>]`` table of a user controller (empty if absent)."""
        return dict((self.model_extra or {}).get(name, {}))


class OpenLoopPoint(Frozen):
    """One ``[[open_loop]]`` breakpoint: the force from ``time`` to the next breakpoint;
    ``hoist_force`` [N] (optional, on every breakpoint or none; needs ``[hoist]``) drives
    the hoist open loop instead of its position loop (:mod:`antiswing.hoist_run`)."""

    time: float = Field(ge=0, description="[s]")
    force: float = Field(description="[N]")
    hoist_force: float | None = Field(None, description="[N], positive pays rope out")


class OperatorPoint(Frozen):
    """One ``[[operator]]`` breakpoint of the joystick: the trolley velocity demand at
    ``time`` (linear to the next breakpoint, held after the last)."""

    time: float = Field(ge=0, description="[s]")
    trolley_velocity: float = Field(description="[m/s]")
    hoist_velocity: float | None = Field(
        None, description="[m/s], positive lowers the load (pays rope out); needs [hoist]")


class Scenario(Frozen):
    """A complete, validated simulation scenario."""

    name: str = "custom"
    description: str = ""
    plant: PlantParams = PlantParams()
    friction: FrictionParams = FrictionParams()
    model: ModelSection = ModelSection()
    rail: RailParams = RailParams()
    initial: InitialParams = InitialParams()
    controller: ControllerSection = ControllerSection()
    simulation: SimulationSettings = SimulationSettings()
    disturbance: tuple[Disturbance, ...] = ()
    drive: DriveParams = DriveParams()
    sensors: SensorParams = SensorParams()
    timing: TimingParams = TimingParams()
    guard: GuardParams = GuardParams()
    open_loop: tuple[OpenLoopPoint, ...] = ()
    operator: tuple[OperatorPoint, ...] = ()
    # None (absent), not HoistParams(): a scenario without [hoist] dumps exactly as before
    hoist: HoistParams | None = None

    @model_validator(mode="after")
    def _consistent(self) -> Scenario:
        check_initial(self.rail, self.initial)
        if self.has_hoist:
            from .hoist_run import check_hoist_scenario

            check_hoist_scenario(self)
        times = [p.time for p in self.open_loop]
        if any(b <= a for a, b in zip(times, times[1:], strict=False)):
            raise ValueError(f"open_loop.time = {short_repr(times)}: the breakpoints must be "
                             "strictly increasing")
        with_hoist_force = sum(p.hoist_force is not None for p in self.open_loop)
        if with_hoist_force and not self.has_hoist:
            raise ValueError("open_loop.hoist_force needs a crane with a hoist ([hoist] "
                             "present = true)")
        if with_hoist_force not in (0, len(self.open_loop)):
            raise ValueError(f"open_loop.hoist_force: given on {with_hoist_force} of "
                             f"{len(self.open_loop)} breakpoints; give it on every breakpoint "
                             "or on none")
        if self.controller.kind == "open-loop" and not self.open_loop:
            raise ValueError("controller.kind = 'open-loop' needs [[open_loop]] breakpoints "
                             "(time = ..., force = ...)")
        self._check_operator()
        T = self.simulation.control_period
        if not self.timing.jitter < T:
            raise ValueError(f"timing.jitter = {self.timing.jitter!r}: must be < "
                             f"simulation.control_period = {T:g}")
        if self.simulation.mode == "continuous" and (self.digital_effects
                                                     or self.guard.enabled):
            raise ValueError("simulation.mode = 'continuous': [drive], [sensors], [timing] and "
                             "[guard] exist only in sampled mode")
        if self.guard.enabled and force_bound(self.guard, self.drive) is None:
            raise ValueError(missing_bound_message(self.name))  # the guard's one rule
        return self

    def _check_operator(self) -> None:
        times = [p.time for p in self.operator]
        if any(b <= a for a, b in zip(times, times[1:], strict=False)):
            raise ValueError(f"operator.time = {short_repr(times)}: the breakpoints must be "
                             "strictly increasing")
        hv = [p.hoist_velocity is not None for p in self.operator]
        if any(hv) and not all(hv):
            raise ValueError("operator.hoist_velocity: give it on every [[operator]] "
                             "breakpoint or on none")
        if any(hv) and not self.has_hoist:
            raise ValueError("operator.hoist_velocity needs the hoisting crane: a [hoist] "
                             "section with present = true")
        if any(hv) and any(q.hoist_force is not None for q in self.open_loop):
            raise ValueError("operator.hoist_velocity and open_loop.hoist_force both drive "
                             "the hoist: give one")
        if self.controller.kind != "operator":
            return
        if not self.operator:
            raise ValueError("controller.kind = 'operator' needs [[operator]] breakpoints "
                             "(time = ..., trolley_velocity = ...)")
        # the load is judged against where the stick puts the trolley: one source of truth
        ctrl = self.make_controller("operator")
        start = self.rail.start if self.initial.position is None else self.initial.position
        end = ctrl.travel(start)
        if abs(self.rail.target - end) > OPERATOR_TARGET_TOLERANCE:
            raise ValueError(
                f"rail.target = {self.rail.target:g}: the [[operator]] profile puts the "
                f"trolley at x = {end:.6g} m (the start {start:g} m plus the integral of the "
                "demand, within the slow-down's end points); set rail.target = "
                f"{end:.6g} (the metrics judge the load against the operator's intent)")

    @property
    def has_hoist(self) -> bool:
        """Whether the crane has a hoist (``[hoist] present = true``)."""
        return self.hoist is not None and self.hoist.present

    @property
    def digital_effects(self) -> bool:
        """Whether any drive, sensor or timing effect is on."""
        from .digital import DG_ON, pack_digital

        return bool(pack_digital(self.drive, self.sensors, self.timing,
                                 self.simulation.control_period)[DG_ON])

    @property
    def model_params(self) -> ModelParams:
        """The nominal model the controllers see."""
        return self.model.resolve(self.plant, self.friction)

    def make_controller(self, kind=None):
        """The controller ``kind`` (default ``controller.kind``) with this scenario's
        gains, nominal model and rail.

        ``kind`` is a built-in or baseline name, an installed controller's name,
        ``package.module:Class``, ``FILE.py:Class`` or a controller class
        (:func:`antiswing.laws.resolve_controller`).  A compiled controller takes its gains
        from ``[controller.<its name>]``; a Python :class:`~antiswing.Controller` subclass
        is called with that table as keyword arguments.
        """
        kind = kind or self.controller.kind
        if isinstance(kind, str) and kind.startswith(CBF_PREFIX):
            # "cbf:X": the textbook CBF rail filter (docs/BASELINES.md) in front of X, with
            # this scenario's nominal model, rail and drive force limit as its box
            from .controllers.cbf import CBFSafetyFilter

            return CBFSafetyFilter(self.make_controller(kind[len(CBF_PREFIX):]),
                                   model=self.model_params, rail=self.rail,
                                   force_limit=self.drive.force_limit)
        if isinstance(kind, str) and kind == "open-loop":
            from .controllers.open_loop import OpenLoopController

            if not self.open_loop:
                raise InputError("controller 'open-loop': the scenario has no [[open_loop]] "
                                 "breakpoints (time = ..., force = ...)")
            return OpenLoopController([p.time for p in self.open_loop],
                                      [p.force for p in self.open_loop],
                                      model=self.model_params, rail=self.rail)
        if isinstance(kind, str) and kind == "operator":
            from .controllers.operator import OperatorController

            if not self.operator:
                raise InputError("controller 'operator': the scenario has no [[operator]] "
                                 "breakpoints (time = ..., trolley_velocity = ...)")
            return OperatorController([p.time for p in self.operator],
                                      [p.trolley_velocity for p in self.operator],
                                      model=self.model_params, rail=self.rail,
                                      gains=self.controller.operator)
        if isinstance(kind, str) and kind in BASELINES:
            return self._baseline(kind)
        if isinstance(kind, str) and kind in CONTROLLERS:
            return CONTROLLERS[kind](model=self.model_params, rail=self.rail,
                                     gains=getattr(self.controller, kind))
        from .controllers.base import BuiltinController
        from .laws import resolve_controller

        cls = resolve_controller(kind)
        table = self.controller.gains_of(cls.name)
        if issubclass(cls, BuiltinController):
            return cls(model=self.model_params, rail=self.rail,
                       gains=build(cls.gains_model, table, f"controller.{cls.name}"))
        try:
            return cls(**table)
        except InputError:
            raise
        except Exception as exc:  # noqa: BLE001 - the user's constructor: one line
            raise InputError(f"controller '{cls.name}' ({cls.__qualname__}): cannot be built "
                             f"from [controller.{cls.name}] = {short_repr(table)}: "
                             f"{type(exc).__name__}: {short_repr(str(exc))}") from None

    def _baseline(self, kind: str):
        """A baseline of docs/BASELINES.md with this scenario's model, rail and start."""
        from .params import initial_state

        start = float(initial_state(self.rail, self.initial)[0])
        gains = getattr(self.controller, kind).model_dump()
        if kind == "shaper":
            from .controllers.shaping import ShapedReferenceController

            return ShapedReferenceController(self.model_params, self.rail, start=start, **gains)
        if kind == "mpc":
            from .controllers.mpc import LinearMPCController

            return LinearMPCController(self.model_params, self.rail, **gains)
        if kind == "nmpc":
            from .controllers.nmpc import NonlinearMPCController

            return NonlinearMPCController(self.model_params, self.rail, **gains)
        from .planning import PlanBounds, PlannedTrajectoryController, plan_minimum_time

        k_p, k_d = gains.pop("k_p"), gains.pop("k_d")
        plan = _cached_plan(plan_minimum_time, self.model_params, self.rail,
                            PlanBounds(**gains), start)
        return PlannedTrajectoryController(plan, k_p=k_p, k_d=k_d)

    def simulate(self, kind: str | None = None, record: bool = True, controller=None):
        """Run this scenario (with ``controller`` or the built-in ``kind``)."""
        from .engine import simulate

        ctrl = controller if controller is not None else self.make_controller(kind)
        if self.has_hoist:
            from .hoist_run import simulate_hoist

            return simulate_hoist(self, ctrl, record=record)
        digital = {}
        if self.digital_effects:
            digital = {"drive": self.drive, "sensors": self.sensors, "timing": self.timing}
        if self.guard.enabled:
            digital["guard"] = self.packed_guard()
        return simulate(ctrl, plant=self.plant, friction=self.friction, rail=self.rail,
                        initial=self.initial, settings=self.simulation,
                        disturbances=self.disturbance, record=record, scenario=self,
                        model=self.model_params, **digital)

    def packed(self, kind: str | None = None):
        """This scenario as a :class:`antiswing.engine.PackedRun` for the batch path
        (sampled mode, every digital effect included)."""
        from .engine import pack_run

        if self.has_hoist:
            raise InputError(f"scenario '{self.name}': [hoist] present = true runs in "
                             "simulate, animate and campaign; the packed batch kernel (the "
                             "stepping API, the gym, the leaderboard) has no hoisting plant "
                             "yet")
        return pack_run(self.make_controller(kind), self.plant, self.friction, self.rail,
                        self.initial, self.simulation, self.disturbance, self.drive,
                        self.sensors, self.timing, self.packed_guard())

    def packed_guard(self):
        """The packed rail guard (None when ``guard.enabled`` is false)."""
        from .guard import pack_guard

        return pack_guard(self.guard, self.plant, self.drive, self.sensors, self.timing,
                          self.rail, self.simulation.control_period)

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict (TOML/JSON friendly; ``None`` values dropped)."""
        return _drop_none(self.model_dump(mode="json"))

    def to_toml(self, header: str = "") -> str:
        """This scenario as a TOML file that :func:`load_scenario` reads back to an equal
        scenario (floats by their shortest round-trip repr); ``header`` becomes comment
        lines at the top."""
        from .campaign import toml_literal

        data = self.to_dict()
        lines = [f"# {ln}" if ln else "#" for ln in header.splitlines()]
        top = {k: v for k, v in data.items() if not isinstance(v, (dict, list))}
        lines += [f"{k} = {toml_literal(v)}" for k, v in top.items()]

        def table(prefix: str, node: dict) -> None:
            scalars = {k: v for k, v in node.items() if not isinstance(v, dict)}
            if scalars:
                lines.extend(["", f"[{prefix}]"])
                lines.extend(f"{k} = {toml_literal(v)}" for k, v in scalars.items())
            for k, v in node.items():
                if isinstance(v, dict):
                    table(f"{prefix}.{_toml_key(k)}", v)

        for key, value in data.items():
            if isinstance(value, dict):
                table(_toml_key(key), value)
            elif isinstance(value, list) and value and isinstance(value[0], dict):
                for item in value:
                    lines.extend(["", f"[[{key}]]"])
                    lines.extend(f"{k} = {toml_literal(v)}" for k, v in item.items())
        return "\n".join(lines) + "\n"

    def with_overrides(self, overrides: dict[str, Any]) -> Scenario:
        """A copy with dotted-key overrides applied, validated like a file."""
        data = self.to_dict()
        for key, value in _check_overrides(overrides).items():
            set_dotted(data, key, value)
        return scenario_from_dict(data)


def _drop_none(obj):
    if isinstance(obj, dict):
        return {k: _drop_none(v) for k, v in obj.items() if v is not None}
    if isinstance(obj, list):
        return [_drop_none(v) for v in obj]
    return obj


def describe_error(exc: ValidationError, model: type[BaseModel] | None = None) -> str:
    """One line naming the field, the value and what is allowed."""
    return format_validation_error(exc, "", model or Scenario)


def scenario_from_dict(data: dict[str, Any]) -> Scenario:
    """Validate a nested dict into a :class:`Scenario` (errors as :class:`InputError`)."""
    if not isinstance(data, dict):
        raise InputError("a scenario must be a table of sections")
    try:
        return Scenario(**data)
    except ValidationError as exc:
        raise InputError(describe_error(exc)) from None
    except InputError:
        raise
    except (TypeError, ValueError) as exc:
        raise InputError(str(exc).splitlines()[0]) from None


def bundled_scenarios() -> dict[str, str]:
    """Bundled scenario names and their one-line descriptions."""
    out = {}
    for entry in sorted(resources.files("antiswing.scenarios").iterdir(), key=lambda p: p.name):
        if entry.name.endswith(".toml"):
            data = tomllib.loads(entry.read_text(encoding="utf-8"))
            out[entry.name[:-5]] = data.get("description", "")
    return out


def _read_toml(text: str, source: str) -> dict[str, Any]:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{source}: malformed TOML: {exc}") from None
    except ValueError as exc:  # an integer over Python's 4300-digit conversion limit
        raise InputError(f"{source}: {_too_long(exc)}") from None


def _too_long(exc: ValueError) -> str:
    text = str(exc)
    if "digits" in text:
        return "a number has too many digits to be read (at most 4300)"
    return f"unreadable value ({text.split(';')[0]})"


def load_scenario(name_or_path: str | Path, overrides: dict[str, Any] | None = None) -> Scenario:
    """Load a bundled scenario by name (``exp1``, ...) or a TOML file by path.

    ``overrides`` maps dotted keys (``"plant.payload_mass"``) to values and is validated
    with the file.
    """
    name = str(name_or_path)
    bundled = resources.files("antiswing.scenarios") / f"{name}.toml"
    path = Path(name)
    if bundled.is_file() and not path.is_file():
        data = _read_toml(bundled.read_text(encoding="utf-8"), f"scenario '{name}'")
        data.setdefault("name", name)
    elif path.is_file():
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise InputError(f"scenario file '{path}': cannot be read ({exc})") from None
        data = _read_toml(text, f"scenario file '{path}'")
        data.setdefault("name", path.stem)
        _anchor_file_reference(data, path.resolve().parent)
    else:
        names = ", ".join(bundled_scenarios())
        raise InputError(f"scenario '{name}' is neither a bundled scenario ({names}) nor an "
                         "existing file")
    for key, value in _check_overrides(overrides).items():
        set_dotted(data, key, value)
    return scenario_from_dict(data)


def _anchor_file_reference(data: dict[str, Any], folder: Path) -> None:
    """A relative ``controller.kind = "laws.py:MyPD"`` is taken from the scenario file's
    folder (made absolute here, before validation)."""
    section = data.get("controller")
    kind = section.get("kind") if isinstance(section, dict) else None
    if isinstance(kind, str) and ":" in kind:
        target, _, attr = kind.rpartition(":")
        if target.endswith(".py") and not Path(target).is_absolute():
            section["kind"] = f"{folder / target}:{attr}"


def _check_overrides(overrides) -> dict[str, Any]:
    if overrides is None:
        return {}
    if not isinstance(overrides, dict):
        raise InputError(f"overrides = {short_repr(overrides)}: must be a dict of dotted keys "
                         "to values ({'plant.payload_mass': 2.0})")
    for key in overrides:
        if not (isinstance(key, str) and key and all(key.split("."))):
            raise InputError(f"overrides key {short_repr(key)}: must be a dotted key like "
                             "'plant.payload_mass'")
    return overrides


def parse_value(text: str) -> Any:
    """A ``--set`` value in TOML value syntax (``40``, ``[0.5, 0.5]``, ``"sign"``, ``true``);
    a bare word that is not TOML is taken as a string (``controller.kind=smc``).

    Refused: a value over several lines (it could smuggle in more keys) and a table
    (``{a = 1}``): ``--set`` sets one key to one value."""
    if any(ch in text for ch in "\n\r\x0b\x0c\x85\u2028\u2029"):
        raise InputError(f"--set value {short_repr(text)}: must be on one line")
    try:
        value = tomllib.loads(f"v = {text}")["v"]
    except ValueError as exc:
        if not isinstance(exc, tomllib.TOMLDecodeError):
            raise InputError(f"--set value {short_repr(text)}: {_too_long(exc)}") from None
        if text and all(ch.isalnum() or ch in "_-." for ch in text) and not _is_number(text):
            return text
        raise InputError(f"--set value {short_repr(text)} is not a TOML value (strings need "
                         "quotes unless they are a single word; lists look like [1, 2])") from None
    if isinstance(value, dict):
        raise InputError(f"--set value {short_repr(text)}: a table is not a value; set each "
                         "key on its own (--set section.key=value)")
    return value


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def split_assignment(text: str, flag: str = "--set",
                     form: str = "section.key=value") -> tuple[str, str]:
    """``section.key=<rest>`` -> (``"section.key"``, ``"<rest>"``), with one-line errors
    naming ``flag``."""
    if "=" not in text:
        raise InputError(f"{flag} {short_repr(text)}: expected {form}")
    key, _, rest = text.partition("=")
    key = key.strip()
    if not key or any(not part for part in key.split(".")):
        raise InputError(f"{flag} {short_repr(text)}: the key must look like section.key")
    return key, rest.strip()


def parse_assignment(text: str) -> tuple[str, Any]:
    """``section.key=value`` -> (``"section.key"``, value)."""
    key, value = split_assignment(text)
    return key, parse_value(value)


def set_dotted(data: dict[str, Any], key: str, value: Any) -> None:
    """Set ``data[a][b][c] = value`` for ``key = "a.b.c"`` (creating tables)."""
    parts = key.split(".")
    node = data
    for i, part in enumerate(parts[:-1]):
        nxt = node.get(part)
        if nxt is None:
            nxt = node[part] = {}
        if not isinstance(nxt, dict):
            raise InputError(f"--set {key}: '{'.'.join(parts[: i + 1])}' is a value, not a "
                             "table")
        node = nxt
    node[parts[-1]] = value


def get_dotted(data: dict[str, Any], key: str) -> Any:
    """Value at a dotted key of a nested dict (KeyError if absent)."""
    node: Any = data
    for part in key.split("."):
        node = node[part]
    return node


def simulate_scenario(name_or_path, kind: str | None = None, overrides=None, record=True,
                      controller=None):
    """Load a scenario, apply overrides, run it: ``antiswing simulate`` from Python.

    Parameters
    ----------
    name_or_path : str or path
        A bundled scenario (``"exp1"``, ``"exp2-case1"`` ... see
        :func:`bundled_scenarios`) or a TOML file.
    kind : {"adaptive", "active", "smc", "pd"}, optional
        The built-in controller, with the scenario's gains (default: its
        ``controller.kind``).
    overrides : dict, optional
        Dotted scenario keys to values, applied to the file's content *before* validation,
        exactly as ``--set KEY=VALUE`` on the command line: ``{"plant.payload_mass": 2.0,
        "simulation.t_final": 20, "controller.adaptive.k_p": 40, "initial.position": -0.1,
        "rail.target": 0.25}``.  Values are TOML values (numbers, strings, booleans, lists);
        an unknown key or a bad value is an :class:`InputError` naming it.
    record : bool
        Keep the trajectories (False: metrics only, faster).
    controller : Controller, optional
        Run this controller instead of a built-in ``kind``; it gets the scenario's rail and
        nominal model (one built with a different rail is refused).

    Returns
    -------
    SimulationResult
        ``.metrics``, ``.status``, ``.to_pandas()``, ``.plot()``; ``.scenario`` is the
        validated :class:`Scenario`.

    Examples
    --------
    >>> import antiswing as asw
    >>> r = asw.simulate_scenario("exp1", "smc", overrides={"plant.payload_mass": 2.0})
    >>> r.metrics["final_error"]
    """
    return load_scenario(name_or_path, overrides).simulate(kind, record=record,
                                                           controller=controller)


