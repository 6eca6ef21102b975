"""Validated, frozen parameter sets of the crane, its friction, its nominal model and its rail.

Every model here is immutable and validated at construction: masses, rope length,
gravity and friction smoothing are finite and strictly positive, damping is finite and
non-negative, and NaN or infinity is rejected everywhere (pydantic's ``allow_inf_nan=False``,
so a guard like ``if value <= 0`` that lets NaN through is never relied on).  Unknown keys
are errors.  Derived quantities (``start``, ``target``, ...) are properties, never fields.

The compiled kernels take flat ``float64`` arrays; :func:`pack_plant` builds the plant's
array and the ``P_*`` constants name its slots.
"""

from __future__ import annotations

import math
import numbers
import types
import typing
from functools import cache
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator
from pydantic_core import PydanticCustomError

from .errors import InputError, short_repr

# Slots of the packed plant array used by the kernels in dynamics.py.
P_M = 0  # trolley mass M [kg]
P_m = 1  # payload mass m [kg]
P_l = 2  # rope length l [m]
P_g = 3  # gravity g [m/s^2]
P_d = 4  # pivot damping d [N m s]
P_FR0 = 5  # static friction amplitude f_r0 [N]
P_KR = 6  # quadratic friction coefficient k_r [N s^2/m^2], <= 0 is drag
P_EPS = 7  # friction smoothing eps [m/s]
N_PLANT = 8

#: Gravity implied by the paper's numbers [m/s^2].
DEFAULT_GRAVITY = 9.8


#: Longest horizon t_final [s] (and latest disturbance time).
MAX_T_FINAL = 1e5
#: Most RK4 steps of one run, ``t_final / control_period * substeps``: 1e9 steps is about a
#: minute of compiled loop and already 1e9/substeps recorded rows; a longer run is refused
#: at construction (use a longer control_period, fewer substeps or a shorter t_final).
MAX_STEPS = 10**9


def _is_number(value) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


@cache
def _scalar_kind(cls, name: str) -> str | None:
    """``"number"``, ``"bool"``, ``"numbers"`` (a tuple of numbers) or None for field
    ``name`` of ``cls``: the types whose lax pydantic coercions are refused."""
    ann = cls.model_fields[name].annotation
    args = typing.get_args(ann) if isinstance(ann, types.UnionType) or \
        typing.get_origin(ann) is typing.Union else (ann,)
    args = tuple(a for a in args if a is not type(None))
    if len(args) != 1:
        return None
    a = args[0]
    if a is bool:
        return "bool"
    if a in (float, int):
        return "number"
    if typing.get_origin(a) is tuple and typing.get_args(a)[:1] in ((float,), (int,)):
        return "numbers"
    return None


class Frozen(BaseModel):
    """Base of every parameter model: frozen, no unknown keys, no NaN/inf.

    Types are strict where a lax coercion would hide a mistake: a number field refuses a
    boolean (``payload_mass = true`` is not 1 kg) and a string (``"2"``); a boolean field
    refuses anything but ``true``/``false`` (``enabled = "yes"``, ``1``).  Integers are
    accepted for float fields.
    """

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False,
                              validate_default=True)

    @model_validator(mode="before")
    @classmethod
    def _strict_scalars(cls, data):
        # one call per model, not per field: this runs for every table of every scenario a
        # campaign builds (a per-field validator more than doubled the validation time)
        if type(data) is not dict:
            return data
        kinds = _strict_kinds(cls)
        for key, value in data.items():
            kind = kinds.get(key)
            if kind is None:
                continue
            t = type(value)
            if kind == "number":
                if t is float or t is int or value is None or _is_number(value):
                    continue
                why = f"must be a number, not {t.__name__}"
            elif kind == "bool":
                if t is bool or t is np.bool_:
                    continue
                why = f"must be true or false, not {t.__name__}"
            else:  # a tuple of numbers
                if not (t is list or t is tuple):
                    continue
                bad = next((v for v in value if not (type(v) in (float, int)
                                                      or _is_number(v))), _NONE)
                if bad is _NONE:
                    continue
                why = f"must be a list of numbers; {short_repr(bad)} is a {type(bad).__name__}"
            raise PydanticCustomError(STRICT_TYPE, "{field} = {value}: {why}",
                                      {"field": key, "value": short_repr(value), "why": why})
        return data


_NONE = object()
#: pydantic error type of a refused lax coercion (a boolean for a number, ...).
STRICT_TYPE = "strict_type"


@cache
def _strict_kinds(cls) -> dict[str, str]:
    """Field name (and alias) -> kind, for the fields :meth:`Frozen._strict_scalars`
    checks."""
    out = {}
    for name, f in cls.model_fields.items():
        kind = _scalar_kind(cls, name)
        if kind is not None:
            out[name] = kind
            if f.alias:
                out[f.alias] = kind
    return out


class PlantParams(Frozen):
    """The true crane of eqs. (1)-(2) (SI units).

    Parameters
    ----------
    trolley_mass : float
        M [kg], > 0.
    payload_mass : float
        m [kg], > 0.
    rope_length : float
        l [m], > 0.
    gravity : float
        g [m/s^2], > 0; 9.8 as the paper's numbers imply.
    pivot_damping : float
        d [N m s], >= 0: the pivot friction torque is ``d * thetadot``.
    """

    trolley_mass: float = Field(7.0, gt=0, description="M [kg]")
    payload_mass: float = Field(1.0, gt=0, description="m [kg]")
    rope_length: float = Field(0.8, gt=0, description="l [m]")
    gravity: float = Field(DEFAULT_GRAVITY, gt=0, description="g [m/s^2]")
    pivot_damping: float = Field(0.0, ge=0, description="d [N m s]")

    @property
    def natural_frequency(self) -> float:
        """Small-swing pendulum frequency sqrt(g/l) [rad/s] (trolley held fixed)."""
        return math.sqrt(self.gravity / self.rope_length)


class FrictionParams(Frozen):
    """Rail/trolley friction of eq. (3): ``F_r = f_r0 tanh(xdot/eps) - k_r |xdot| xdot``.

    Parameters
    ----------
    static : float
        f_r0 [N], >= 0: amplitude of the smoothed Coulomb part.
    quadratic : float
        k_r [N s^2/m^2], <= 0.  With the sign of (3), ``-k_r |xdot| xdot`` opposes motion
        only for ``k_r <= 0``; a positive value would push the trolley along and is rejected.
    smoothing : float
        eps [m/s], > 0: velocity scale of the tanh.

    Notes
    -----
    The paper gives no friction values.  The defaults (4.4 N, -0.5 N s^2/m^2, 0.01 m/s) are
    those reported by the same group for its testbed in related papers (e.g. Sun & Fang's
    energy-coupling-output-feedback and trajectory-planning crane papers, the paper's refs.
    [17], [23]); eps = 0.01 is the one the paper itself states.
    """

    static: float = Field(4.4, ge=0, description="f_r0 [N]")
    quadratic: float = Field(-0.5, le=0, description="k_r [N s^2/m^2] (<= 0: drag)")
    smoothing: float = Field(0.01, gt=0, description="eps [m/s]")


class ModelParams(Frozen):
    """The nominal values a controller may know (the scenario's ``[model]``).

    Only model-based comparators (SMC, LQR design) use the masses and length; the adaptive
    controller uses only ``smoothing`` (eps, assumed calibrated, paper footnote 1).
    """

    trolley_mass: float = Field(7.0, gt=0)
    payload_mass: float = Field(1.0, gt=0)
    rope_length: float = Field(0.8, gt=0)
    gravity: float = Field(DEFAULT_GRAVITY, gt=0)
    pivot_damping: float = Field(0.0, ge=0)
    smoothing: float = Field(0.01, gt=0)


class RailParams(Frozen):
    """The rail of Section 2: the trolley goes from ``-p_d/2`` to ``+p_d/2`` and must keep
    ``|x| < chi``.

    Parameters
    ----------
    distance : float
        p_d [m], > 0: distance from the default start ``-p_d/2`` to the default target
        ``+p_d/2``.
    limit : float
        chi [m], > 0: the rail limit; feasibility (6) requires ``p_d < 2 chi``.
    hard_stop : float or None
        [m]: a run stops as ``diverged`` when ``|x| >= hard_stop``; default ``chi + 0.5``.
    target : float or None
        x_f [m] (key ``target``): where every controller drives the trolley and where the
        metrics measure the final error; ``|x_f| < chi``; default ``+p_d/2``.
    """

    model_config = ConfigDict(**Frozen.model_config, validate_by_name=True,
                              validate_by_alias=True, serialize_by_alias=True)

    distance: float = Field(0.6, gt=0, description="p_d [m]")
    limit: float = Field(0.302, gt=0, description="chi [m]")
    hard_stop: float | None = Field(None, gt=0, description="[m], default limit + 0.5")
    target_position: float | None = Field(None, alias="target",
                                          description="x_f [m], default +distance/2")

    @model_validator(mode="after")
    def _feasible(self) -> RailParams:
        if not self.distance < 2.0 * self.limit:
            raise ValueError(
                f"rail.distance = {self.distance:g} is infeasible: eq. (6) needs "
                f"distance < 2*limit = {2 * self.limit:g} (start and target inside |x| < chi)"
            )
        if self.hard_stop is not None and not self.hard_stop > self.limit:
            raise ValueError(
                f"rail.hard_stop = {self.hard_stop:g} must be > rail.limit = {self.limit:g}"
            )
        if self.target_position is not None and not abs(self.target_position) < self.limit:
            raise ValueError(
                f"rail.target = {self.target_position:g}: must satisfy |target| < rail.limit "
                f"= {self.limit:g}")
        return self

    @property
    def start(self) -> float:
        """Default start x_i = -p_d/2 [m] (``[initial] position`` overrides it)."""
        return -0.5 * self.distance

    @property
    def target(self) -> float:
        """x_f [m]: ``target`` when set, else +p_d/2."""
        return 0.5 * self.distance if self.target_position is None else self.target_position

    @property
    def stop(self) -> float:
        """The hard stop actually used [m]."""
        return self.limit + 0.5 if self.hard_stop is None else self.hard_stop

    @property
    def clearance(self) -> float:
        """chi - x_f [m]: how far the target is from the rail limit."""
        return self.limit - self.target


class InitialParams(Frozen):
    """The state at t = 0.

    Parameters
    ----------
    swing_deg : float
        theta(0) [deg], in (-90, 90).
    swing_rate_deg_s : float
        thetadot(0) [deg/s].
    position : float or None
        x(0) [m], ``|x(0)| < rail.limit``; default the rail's start ``-distance/2``.
    velocity : float or None
        xdot(0) [m/s]; default (None) at rest, 0.
    """

    swing_deg: float = Field(0.0, gt=-90, lt=90, description="theta(0) [deg]")
    swing_rate_deg_s: float = Field(0.0, description="thetadot(0) [deg/s]")
    position: float | None = Field(None, description="x(0) [m], default -rail.distance/2")
    # None, not 0.0, by default: a scenario that does not set it dumps exactly as before
    velocity: float | None = Field(None, description="xdot(0) [m/s], default 0")


def pack_plant(plant: PlantParams, friction: FrictionParams) -> np.ndarray:
    """Flat float64 array of the true plant for the kernels (slots ``P_*``)."""
    p = np.empty(N_PLANT)
    p[P_M] = plant.trolley_mass
    p[P_m] = plant.payload_mass
    p[P_l] = plant.rope_length
    p[P_g] = plant.gravity
    p[P_d] = plant.pivot_damping
    p[P_FR0] = friction.static
    p[P_KR] = friction.quadratic
    p[P_EPS] = friction.smoothing
    return p


def check_initial(rail: RailParams, initial: InitialParams) -> None:
    """Refuse an initial position outside the rail (:class:`InputError`)."""
    if initial.position is not None and not abs(initial.position) < rail.limit:
        raise InputError(f"initial.position = {initial.position:g}: must satisfy "
                         f"|position| < rail.limit = {rail.limit:g}")


def initial_state(rail: RailParams, initial: InitialParams) -> np.ndarray:
    """State at t = 0: at ``initial.position`` (default x_i = -p_d/2) with
    ``initial.velocity`` (default at rest) and the given swing."""
    check_initial(rail, initial)
    x0 = rail.start if initial.position is None else initial.position
    v0 = 0.0 if initial.velocity is None else float(initial.velocity)
    return np.array([x0, v0, math.radians(initial.swing_deg),
                     math.radians(initial.swing_rate_deg_s)])


def _allowed_keys(model, loc: tuple) -> list[str] | None:
    """Field names of the sub-model that ``loc`` (without its last element) points into."""
    cls = model
    for part in loc[:-1]:
        if isinstance(part, int):
            continue
        if not (isinstance(cls, type) and issubclass(cls, BaseModel)):
            return None
        f = cls.model_fields.get(part)
        if f is None:
            return None
        ann = f.annotation
        args = getattr(ann, "__args__", None)
        if args:  # tuple[Disturbance, ...], X | None and similar
            ann = next((a for a in args if isinstance(a, type) and issubclass(a, BaseModel)),
                       ann)
        cls = ann
    if isinstance(cls, type) and issubclass(cls, BaseModel):
        return [f.alias or n for n, f in cls.model_fields.items()]
    return None


def _dotted(loc) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part != "":
            out += ("." if out else "") + str(part)
    return out


def format_validation_error(exc, prefix: str = "", model=None) -> str:
    """One line naming the field, the value and what is allowed, from a pydantic error.

    ``prefix`` is the dotted path of the model inside a scenario (``"plant"``); ``model``
    the validated class, used to list the allowed keys when a key is unknown.
    """
    err = exc.errors()[0]
    inner = tuple(err.get("loc", ()))
    loc = (*prefix.split("."), *inner) if prefix else inner
    name = _dotted(loc)
    kind = err.get("type", "")
    if kind == STRICT_TYPE:
        ctx = err.get("ctx", {})
        return f"{_dotted((*loc, ctx['field']))} = {ctx['value']}: {ctx['why']}"
    if kind == "extra_forbidden":
        allowed = _allowed_keys(model, inner) if model is not None else None
        tail = f" (allowed: {', '.join(allowed)})" if allowed else ""
        return f"unknown key '{name}'{tail}"
    msg = err.get("msg", "invalid value").removeprefix("Value error, ")
    msg = msg.replace("Input should be", "must be")
    if kind == "finite_number":
        msg = "must be a finite number (NaN and inf are not allowed)"
    value = err.get("input")
    if not inner or (isinstance(value, dict) and kind == "value_error"):
        # a rule across keys of one table: its message names the keys itself
        return msg
    if isinstance(value, dict):
        return f"{name}: {msg}"
    if len(msg) > 300:  # a message can quote the input itself
        msg = msg[:300] + "..."
    return f"{name} = {short_repr(value)}: {msg}"


def build(model_cls, data: dict, prefix: str):
    """Construct ``model_cls(**data)``, turning a validation failure into :class:`InputError`."""
    from pydantic import ValidationError

    try:
        return model_cls(**data)
    except ValidationError as exc:
        raise InputError(format_validation_error(exc, prefix, model_cls)) from None


def as_model(value, cls, name: str, caller: str | None = None):
    """``value`` as a ``cls``: None is the default, a dict is validated (errors name
    ``name.key``), a ``cls`` passes, anything else is an :class:`InputError` naming ``name``
    (as ``caller(name=...)`` when ``caller`` is given)."""
    if value is None:
        return cls()
    if isinstance(value, cls):
        return value
    if isinstance(value, dict):
        return build(cls, value, name)
    if caller is None:
        raise InputError(f"{name} = {short_repr(value)}: must be a {cls.__name__} or a dict "
                         "of its fields")
    raise InputError(f"{caller}({name}=...): must be a {cls.__name__} or a dict of its "
                     f"fields, not {type(value).__name__} {short_repr(value)}")


class SimulationSettings(Frozen):
    """How a run is carried out (the scenario's ``[simulation]``).

    Parameters
    ----------
    mode : {"sampled", "continuous"}
        ``sampled`` (default): digital loop, controller once per ``control_period`` with
        zero-order hold, plant by fixed-step RK4 with ``substeps`` per period.
        ``continuous``: controller inside the ODE (the paper's analysis), ``method`` with
        ``rtol``/``atol``; the output grid has spacing ``control_period``.  It ends as
        ``solver_failed`` after max(50,000, 4 t_final/control_period) solver steps (a stiff
        closed loop under an explicit method).
    t_final : float
        Horizon [s], in (0, 1e5].
    control_period : float
        T [s], in (0, 1] and <= t_final.  ``t_final / control_period * substeps`` (the RK4
        steps of the run) must be <= ``MAX_STEPS`` = 1e9.
    substeps : int
        RK4 steps per control period, 1..1000.
    method : str
        scipy ``solve_ivp`` method for continuous mode.
    rtol, atol : float
        Tolerances for continuous mode.
    seed : int
        Seed of every random draw of the run (noise, jitter), >= 0.
    max_swing_deg : float
        A run stops as ``diverged`` when |theta| reaches this [deg], in (0, 180].
    """

    mode: Literal["sampled", "continuous"] = "sampled"
    t_final: float = Field(15.0, gt=0, le=MAX_T_FINAL)
    control_period: float = Field(1e-3, gt=0, le=1.0)
    substeps: int = Field(1, ge=1, le=1000)
    method: Literal["DOP853", "RK45", "RK23", "Radau", "BDF", "LSODA"] = "DOP853"
    rtol: float = Field(1e-10, gt=0, lt=1)
    atol: float = Field(1e-12, gt=0, lt=1)
    seed: int = Field(0, ge=0, lt=2**63)
    max_swing_deg: float = Field(90.0, gt=0, le=180)

    @model_validator(mode="after")
    def _bounded(self) -> SimulationSettings:
        if self.control_period > self.t_final:
            raise ValueError(f"simulation.control_period = {self.control_period:g} s: must be "
                             f"<= simulation.t_final = {self.t_final:g} s")
        steps = self.t_final / self.control_period * self.substeps
        if steps > MAX_STEPS:
            raise ValueError(
                f"simulation: t_final / control_period * substeps = {self.t_final:g} / "
                f"{self.control_period:g} * {self.substeps} = {steps:.3g} RK4 steps, more than "
                f"the limit of {MAX_STEPS:.0e}; use a shorter t_final, a longer "
                "control_period or fewer substeps")
        return self

    @property
    def n_periods(self) -> int:
        """Number of control periods in the horizon (``t_final / control_period``, rounded)."""
        return max(1, int(round(self.t_final / self.control_period)))


class Disturbance(Frozen):
    """A swing kick (Experiment 2, case 3): at ``time`` thetadot jumps by
    ``swing_deg * sqrt(g/l)`` (in rad/s), the swing amplitude it would give from rest.

    ``time`` is in (0, 1e5] s (the longest horizon); a kick after the run's t_final has no
    effect."""

    time: float = Field(gt=0, le=MAX_T_FINAL, description="[s]")
    swing_deg: float = Field(description="[deg], signed")

    def rate_jump(self, plant: PlantParams) -> float:
        """The jump of thetadot [rad/s] on ``plant``."""
        return math.radians(self.swing_deg) * plant.natural_frequency
