"""The controller protocol, and the base of the built-in controllers.

A controller is a force law with (possibly empty) internal state ``z``::

    F = h(t, state, z)          dz/dt = f(t, state, z)

* ``law(t, state, z) -> (F, dz/dt)`` is pure: it reads ``z`` and returns the rate.
* ``step(t, state, dt) -> F`` is the sampled-mode call made once per control period: it
  computes F from the current ``internal`` and then advances ``internal`` by forward Euler
  over ``dt`` (the foundation's rule: F_k from z_k, then z_{k+1} = z_k + T dz/dt).
* in continuous mode ``z`` is part of the ODE state and ``law`` is called inside it.
* ``internal`` is public; ``reset()`` restores its initial value.

A compiled law (every built-in, and a user's :class:`~antiswing.CompiledController`) also
has kernels (``law_kernel``, ``telemetry_kernel``, ``certificate_kernel``) in the convention
of :mod:`antiswing.loop`; the engine runs it in a loop generated for it
(:func:`antiswing.laws.loops_for`).  A plain :class:`Controller` subclass implements ``law``
in Python (and optionally ``initial_internal``, ``telemetry``); the engine then drives it
from Python, slower than a compiled law but with the same semantics.
"""

from __future__ import annotations

import copy
import inspect
from functools import cache
from typing import ClassVar

import numpy as np

from .._jit import kernel
from ..errors import InputError
from ..params import ModelParams, RailParams, as_model, build


@kernel
def no_telemetry(t, x, xdot, theta, thetadot, cp, z, p, out):
    """Telemetry kernel of a law without telemetry."""


@kernel
def no_certificate(x, xdot, theta, thetadot, cp, p):
    """Certificate rate of a law without a stability certificate [W]: 0."""
    return 0.0


@kernel
def no_monitor(t, x, xdot, theta, thetadot, xm, xdm, thm, thdm, cp, acc):
    """Monitor kernel of a law without a monitor: leaves the accumulator's monitor slots
    (:func:`antiswing.metrics.monitor_update`) untouched, so their summaries are None."""


class LawModule:
    """What a compiled law provides to the generated loop (:mod:`antiswing.loop`).

    ``law_kernel`` is None for a law written in Python; otherwise the kernels are numba
    dispatchers in the loop's convention (held as ``staticmethod`` so that an instance
    does not bind them).
    """

    law_kernel: ClassVar = None
    telemetry_kernel: ClassVar = staticmethod(no_telemetry)
    certificate_kernel: ClassVar = staticmethod(no_certificate)
    monitor_kernel: ClassVar = staticmethod(no_monitor)

    @classmethod
    def is_compiled(cls) -> bool:
        """Whether the law runs in a generated compiled loop."""
        return cls.law_kernel is not None

    @classmethod
    def law_functions(cls) -> tuple:
        """The kernels a generated loop calls (their code is part of its cache key)."""
        return (cls.law_kernel, cls.telemetry_kernel, cls.certificate_kernel,
                cls.monitor_kernel)

    @classmethod
    def loop_binding(cls, key: str) -> str:
        """Source lines binding ``LAW``, ``LAW_TELEMETRY``, ``LAW_CERTIFICATE`` in the
        loop generated for this law (``key`` finds the class in the registry)."""
        return (f"from antiswing.laws import lookup as _lookup\n"
                f"_C = _lookup({key!r})\n"
                "LAW = _C.law_kernel\n"
                "LAW_TELEMETRY = _C.telemetry_kernel\n"
                "LAW_CERTIFICATE = _C.certificate_kernel\n"
                "LAW_MONITOR = _C.monitor_kernel\n")

    @classmethod
    def loops(cls):
        """The loop module generated for this law (compiled on first use, then cached)."""
        from ..laws import loops_for

        return loops_for(cls)


def _as_model(value, cls, name):
    """``value`` as a ``cls`` (None: the default; a dict: validated)."""
    return as_model(value, cls, name)


@cache
def _keywords(cls) -> tuple[str, ...] | None:
    """Keyword names of ``cls.__init__`` (None when it takes ``**kwargs``)."""
    params = inspect.signature(cls.__init__).parameters
    if any(p.kind is p.VAR_KEYWORD for p in params.values()):
        return None
    return tuple(n for n in params if n != "self")


@cache
def _signature_defaults(cls) -> dict:
    """Default objects of the keywords of ``cls.__init__``."""
    return {n: p.default for n, p in inspect.signature(cls.__init__).parameters.items()}


class Controller(LawModule):
    """Base of every controller (see the module docstring for the protocol)."""

    name: ClassVar[str] = "custom"
    internal_names: ClassVar[tuple[str, ...]] = ()
    telemetry_names: ClassVar[tuple[str, ...]] = ()
    telemetry_units: ClassVar[tuple[str, ...]] = ()

    def __init__(self) -> None:
        self.internal = np.array(self.initial_internal(), dtype=float)

    def initial_internal(self) -> np.ndarray:
        """Initial internal state z(0) (empty for a static law)."""
        return np.zeros(0)

    def reset(self) -> None:
        """Restore the internal state to its initial value."""
        self.internal = np.array(self.initial_internal(), dtype=float)

    @property
    def supports_continuous(self) -> bool:
        """Whether the law is smooth enough to sit inside an ODE solver."""
        return True

    def law(self, t: float, state: np.ndarray, internal: np.ndarray) -> tuple[float, np.ndarray]:
        """Force [N] and internal rate at time ``t`` [s] for ``state`` and ``internal``."""
        raise NotImplementedError

    def telemetry(self, t: float, state: np.ndarray, internal: np.ndarray,
                  plant: np.ndarray) -> np.ndarray:
        """Telemetry row (``telemetry_names``); ``plant`` is the packed true plant."""
        return np.zeros(len(self.telemetry_names))

    # A Python controller that needs the run's rail (its target x_f, limit chi) or nominal
    # model defines ``bind(self, rail, model) -> Controller`` (a configured copy): the
    # engine calls it before the run with the scenario's RailParams and ModelParams, the
    # same source of truth the compiled laws get.  (Not defined here: a controller without
    # it is run as it is.)

    def step(self, t: float, state, dt: float) -> float:
        """One sampled-mode call: F from the current internal state, then advance it."""
        force, rate = self.law(t, np.asarray(state, dtype=float), self.internal)
        if self.internal.size:
            self.internal = self.internal + dt * np.asarray(rate, dtype=float)
        return float(force)


class BuiltinController(Controller):
    """A built-in law: validated gains + nominal model + rail, packed for the kernels.

    One source of truth for the rail (its limit chi and target x_f) and the nominal model:
    a controller built without ``rail`` (``model``) takes the simulation's when it is
    simulated (:func:`antiswing.simulate` hands them over); one built with an explicit
    ``rail`` (``model``) that differs from the simulation's is refused
    (:class:`~antiswing.errors.InputError` naming both).

    Subclasses take their gains as keyword arguments (listed in their signature and
    docstring); ``gains`` is a complete gains model instead, and a keyword gain given
    explicitly overrides its entry of ``gains``.
    """

    gains_model: ClassVar[type] = None  # type: ignore[assignment]
    N_CP: ClassVar[int] = 24

    def __new__(cls, *args, **kwargs):
        # an unknown keyword is a bad gain name: one-line InputError naming it, as a
        # scenario's unknown key is (Python's own TypeError would be the only exception
        # of the package that is not an InputError)
        allowed = _keywords(cls)
        if allowed is not None:
            for key in kwargs:
                if key not in allowed:
                    raise InputError(f"unknown key 'controller.{cls.name}.{key}' "
                                     f"(allowed: {', '.join(allowed)})")
        return super().__new__(cls)

    def __init__(self, model: ModelParams | None = None, rail: RailParams | None = None,
                 gains=None, **overrides) -> None:
        self._model_given = model is not None
        self._rail_given = rail is not None
        self.model = _as_model(model, ModelParams, "model")
        self.rail = _as_model(rail, RailParams, "rail")
        if gains is None:
            gains = build(self.gains_model, overrides, f"controller.{self.name}")
        else:
            if isinstance(gains, dict):
                gains = build(self.gains_model, gains, f"controller.{self.name}")
            elif not isinstance(gains, self.gains_model):
                raise InputError(f"{type(self).__name__}(gains=...): must be a "
                                 f"{self.gains_model.__name__} or a dict, not "
                                 f"{type(gains).__name__}")
            if overrides:
                gains = build(self.gains_model, {**gains.model_dump(), **overrides},
                              f"controller.{self.name}")
        self.gains = gains
        self._validate()
        self.packed = self._pack()
        self.packed.flags.writeable = False
        super().__init__()

    @classmethod
    def _gain_overrides(cls, given: dict, gains) -> dict:
        """The keyword gains to apply: all of them without ``gains``; with ``gains``, those
        passed explicitly (a keyword still holding its signature default object was not
        passed)."""
        if gains is None:
            return given
        defaults = _signature_defaults(cls)
        return {k: v for k, v in given.items() if v is not defaults.get(k)}

    @property
    def rail_given(self) -> bool:
        """Whether the rail was given at construction (else the simulation's is used)."""
        return self._rail_given

    @property
    def model_given(self) -> bool:
        """Whether the nominal model was given at construction (else the simulation's)."""
        return self._model_given

    def with_context(self, rail: RailParams | None = None,
                     model: ModelParams | None = None) -> BuiltinController:
        """A copy with the same gains using ``rail`` and/or ``model`` (repacked, internal
        state reset); ``self`` is not modified."""
        new = copy.copy(self)
        if rail is not None:
            new.rail = rail
            new._rail_given = True
        if model is not None:
            new.model = model
            new._model_given = True
        new._validate()
        new.packed = new._pack()
        new.packed.flags.writeable = False
        new.reset()
        return new

    def _validate(self) -> None:
        """Checks that need the model or the rail as well as the gains."""

    def _pack(self) -> np.ndarray:
        raise NotImplementedError

    def law(self, t, state, internal):
        """The compiled law called from Python (the Controller protocol)."""
        rate = np.zeros(len(internal))
        z = np.asarray(internal, dtype=float)
        if z.size == 0:
            z = np.zeros(1)  # numba wants a typed array even when unused
            rate = np.zeros(1)
        force = self.law_kernel(float(t), float(state[0]), float(state[1]), float(state[2]),
                                float(state[3]), self.packed, z, rate)
        return float(force), rate[: len(internal)]

    def telemetry(self, t, state, internal, plant):
        """The compiled telemetry kernel called from Python."""
        out = np.zeros(max(1, len(self.telemetry_names)))
        z = np.asarray(internal, dtype=float) if len(internal) else np.zeros(1)
        self.telemetry_kernel(float(t), float(state[0]), float(state[1]), float(state[2]),
                              float(state[3]), self.packed,
                              z, np.asarray(plant, dtype=float), out)
        return out[: len(self.telemetry_names)]

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.gains!r})"
