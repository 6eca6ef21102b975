"""Your own control law, compiled into the same loop as the built-in ones.

A user writes a law as plain numba-compilable Python::

    import antiswing as asw

    class MyPD(asw.CompiledController):
        name = "my-pd"
        gains = {"k_p": 10.0, "k_d": 20.0}       # names and defaults, in this order

        @staticmethod
        def kernel(t, x, xdot, theta, thetadot, gains, ctx, z, zdot):
            return -gains[0] * (x - ctx[asw.CTX_TARGET]) - gains[1] * xdot

``kernel`` returns the force [N] at the measured state (``t`` [s] the sampling instant in
sampled mode, the solver's time in continuous mode).  ``gains`` holds the gains in the
order of the ``gains`` dict; ``ctx`` the context the scenario hands every controller (the
rail's target and limit, the nominal model): index it with the ``CTX_*`` constants.  A law
with internal state declares ``states = {"name": initial value, ...}``, reads ``z`` and
writes dz/dt into ``zdot``; the loop integrates it by forward Euler once per control period
in sampled mode and as ODE states in continuous mode, exactly as for the built-in adaptive
law.  Telemetry: ``telemetry_names = (...)`` and a second static function
``telemetry_values(t, x, xdot, theta, thetadot, gains, ctx, z, out)`` writing ``out[i]``.

The class is a controller like the built-ins: ``MyPD(k_p=12)`` validates its gains (a gain
can be given with bounds: ``gains = {"k_p": asw.gain(10.0, gt=0, unit="N/m")}``), it takes
the simulation's rail and nominal model, and it runs in ``simulate``, campaigns (the
compiled batch path), the digital loop and the guard.  :mod:`antiswing.laws` generates and
caches a loop for it (the law is inlined as if it were written into the loop).
"""

from __future__ import annotations

import inspect
import keyword
import math
from typing import ClassVar

import numpy as np
from pydantic import Field, create_model
from pydantic.fields import FieldInfo

from ..errors import InputError, short_repr
from ..params import Frozen, ModelParams, RailParams
from .base import BuiltinController

#: Slots of the context array ``ctx`` every compiled user law receives.
CTX_TARGET = 0  #: x_f, the rail's target [m]
CTX_LIMIT = 1  #: chi, the rail limit on |x| [m]
CTX_DISTANCE = 2  #: p_d, the nominal transport distance [m]
CTX_TROLLEY_MASS = 3  #: M of the nominal model [kg]
CTX_PAYLOAD_MASS = 4  #: m of the nominal model [kg]
CTX_ROPE_LENGTH = 5  #: l of the nominal model [m]
CTX_GRAVITY = 6  #: g of the nominal model [m/s^2]
CTX_PIVOT_DAMPING = 7  #: d of the nominal model [N m s]
CTX_SMOOTHING = 8  #: eps of the nominal friction model [m/s]
N_CTX = 9
CTX_NAMES = ("target", "limit", "distance", "trolley_mass", "payload_mass", "rope_length",
             "gravity", "pivot_damping", "smoothing")

_KERNEL_ARGS = ("t", "x", "xdot", "theta", "thetadot", "gains", "ctx", "z", "zdot")
_TELEMETRY_ARGS = ("t", "x", "xdot", "theta", "thetadot", "gains", "ctx", "z", "out")
_RESERVED = ("pd", "adaptive", "active", "smc", "shaper", "mpc", "nmpc", "planner", "attack",
             "custom", "compiled")


def gain(default: float, *, gt=None, ge=None, lt=None, le=None, unit: str = "",
         description: str = "") -> FieldInfo:
    """A gain declaration with bounds, for a :class:`CompiledController`'s ``gains``.

    ``gains = {"k_p": gain(10.0, gt=0, unit="N/m")}``: ``MyPD(k_p=-1)`` and
    ``--set controller.my-pd.k_p=-1`` are then refused with one line naming the bound.
    """
    text = description + (f" [{unit}]" if unit else "")
    return Field(float(default), gt=gt, ge=ge, lt=lt, le=le, description=text.strip())


def _compile(func, what: str):
    # Not cached on disk by itself: numba's cache of a function is keyed on its file, and
    # the same file imported under two module names (``--controller FILE.py:Class`` and a
    # plain import) would load a cache entry that refers to the other name.  The loop
    # generated for the law is cached (its copy of the law is compiled into it), so only a
    # call of the kernel from Python compiles it, in a fraction of a second.
    from numba import njit

    try:
        return njit(error_model="numpy", nogil=True)(func)
    except Exception as exc:  # noqa: BLE001 - the user's function: one line
        raise InputError(f"{what}: cannot be compiled: {type(exc).__name__}: "
                         f"{short_repr(str(exc))}") from None


def _check_args(func, expected: tuple[str, ...], what: str) -> None:
    try:
        params = list(inspect.signature(func).parameters.values())
    except (TypeError, ValueError):
        raise InputError(f"{what}: must be a plain function") from None
    if len(params) != len(expected) or any(
            p.kind not in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD) for p in params):
        raise InputError(f"{what}: must take {len(expected)} positional arguments "
                         f"({', '.join(expected)}), not ({', '.join(p.name for p in params)})")


class CompiledController(BuiltinController):
    """Base of a user's compiled control law (see the module docstring).

    Class attributes to set
    -----------------------
    name : str
        The controller's name in results, campaign rows and ``[controller.<name>]``
        (letters, digits, ``-`` and ``_``).
    gains : dict
        Gain names to defaults (numbers, or :func:`gain` with bounds), in the order the
        kernel reads them.
    kernel : staticmethod
        ``kernel(t, x, xdot, theta, thetadot, gains, ctx, z, zdot) -> F`` [N].
    states : dict, optional
        Internal state names to initial values (default none).
    telemetry_names, telemetry_units : tuple of str, optional
        With ``telemetry_values(t, x, xdot, theta, thetadot, gains, ctx, z, out)``.
    continuous : bool
        Whether the law is smooth enough for continuous mode (default True).
    """

    name: ClassVar[str] = "compiled"
    gains: ClassVar[dict] = {}
    states: ClassVar[dict] = {}
    continuous: ClassVar[bool] = True
    gain_names: ClassVar[tuple[str, ...]] = ()
    _user_kernel: ClassVar = None
    _user_telemetry: ClassVar = None

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if "kernel" not in cls.__dict__:
            return  # an intermediate base without a law of its own
        who = f"{cls.__qualname__}"
        name = cls.__dict__.get("name")
        if not (isinstance(name, str) and name and len(name) <= 64
                and all(ch.isalnum() or ch in "-_" for ch in name)):
            raise InputError(f"{who}.name = {short_repr(name)}: must be a name of letters, "
                             "digits, '-' and '_' (it keys [controller.<name>] sections)")
        if name in _RESERVED:
            raise InputError(f"{who}.name = {name!r}: taken by a built-in controller "
                             f"({', '.join(_RESERVED)})")
        gains = cls.__dict__.get("gains", {})
        if not isinstance(gains, dict):
            raise InputError(f"{who}.gains: must be a dict of gain names to defaults, not "
                             f"{short_repr(gains)}")
        fields = {}
        for key, value in gains.items():
            if not (isinstance(key, str) and key.isidentifier() and not keyword.iskeyword(key)):
                raise InputError(f"{who}.gains: {short_repr(key)} is not a valid gain name")
            if isinstance(value, FieldInfo):
                fields[key] = (float, value)
            elif isinstance(value, (int, float)) and not isinstance(value, bool) \
                    and math.isfinite(value):
                fields[key] = (float, Field(float(value)))
            else:
                raise InputError(f"{who}.gains[{key!r}] = {short_repr(value)}: must be a "
                                 "finite number or antiswing.gain(...)")
        cls.gains_model = create_model(f"{cls.__name__}Gains", __base__=Frozen, **fields)
        cls.gains_model.__doc__ = f"Gains of the compiled controller '{name}'."
        cls.gain_names = tuple(gains)
        states = cls.__dict__.get("states", getattr(cls, "states", {}))
        if not isinstance(states, dict) or not all(
                isinstance(k, str) and isinstance(v, (int, float)) and not isinstance(v, bool)
                and math.isfinite(v) for k, v in states.items()):
            raise InputError(f"{who}.states = {short_repr(states)}: must be a dict of state "
                             "names to finite initial values")
        cls.internal_names = tuple(states)
        tel = cls.__dict__.get("telemetry_values")
        names = tuple(getattr(cls, "telemetry_names", ()))
        if names and tel is None:
            raise InputError(f"{who}: telemetry_names is set but telemetry_values is missing")
        if tel is not None and not names:
            raise InputError(f"{who}: telemetry_values needs telemetry_names")
        cls.telemetry_units = tuple(cls.__dict__.get("telemetry_units", ("",) * len(names)))
        if len(cls.telemetry_units) != len(names):
            raise InputError(f"{who}.telemetry_units: {len(cls.telemetry_units)} units for "
                             f"{len(names)} telemetry_names")
        func = inspect.getattr_static(cls, "kernel")
        func = func.__func__ if isinstance(func, staticmethod) else func
        _check_args(func, _KERNEL_ARGS, f"{who}.kernel")
        cls._user_kernel = staticmethod(_compile(func, f"{who}.kernel"))
        cls.law_kernel = cls._user_kernel
        if tel is not None:
            tfunc = tel.__func__ if isinstance(tel, staticmethod) else tel
            _check_args(tfunc, _TELEMETRY_ARGS, f"{who}.telemetry_values")
            cls._user_telemetry = staticmethod(_compile(tfunc, f"{who}.telemetry_values"))
        else:
            cls._user_telemetry = None
        cls._checked = False

    def __init__(self, *, model: ModelParams | None = None, rail: RailParams | None = None,
                 gains=None, **gain_values) -> None:
        if type(self)._user_kernel is None:
            raise InputError(f"{type(self).__name__}: a CompiledController needs a static "
                             "kernel(t, x, xdot, theta, thetadot, gains, ctx, z, zdot)")
        type(self).check_compiles()
        super().__init__(model=model, rail=rail, gains=gains, **gain_values)

    # -- the loop's convention ------------------------------------------------------------
    @classmethod
    def law_functions(cls) -> tuple:
        return tuple(f for f in (cls._user_kernel, cls._user_telemetry) if f is not None)

    @classmethod
    def loop_binding(cls, key: str) -> str:
        lines = [
            "from antiswing._jit import kernel as _kernel",
            "from antiswing.controllers.base import no_certificate as LAW_CERTIFICATE",
            "from antiswing.controllers.base import no_monitor as LAW_MONITOR",
            "from antiswing.laws import lookup as _lookup",
            f"_C = _lookup({key!r})",
            "_USER_LAW = _C._user_kernel",
            f"_NG = {len(cls.gain_names)}",
            "",
            "",
            "@_kernel",
            "def LAW(t, x, xdot, theta, thetadot, cp, z, zdot):",
            "    return _USER_LAW(t, x, xdot, theta, thetadot, cp[:_NG], cp[_NG:], z, zdot)",
            "",
            "",
        ]
        if cls._user_telemetry is not None:
            lines += [
                "_USER_TELEMETRY = _C._user_telemetry",
                "",
                "",
                "@_kernel",
                "def LAW_TELEMETRY(t, x, xdot, theta, thetadot, cp, z, p, out):",
                "    _USER_TELEMETRY(t, x, xdot, theta, thetadot, cp[:_NG], cp[_NG:], z, out)",
            ]
        else:
            lines.append("from antiswing.controllers.base import no_telemetry as LAW_TELEMETRY")
        return "\n".join(lines) + "\n"

    @classmethod
    def check_compiles(cls) -> None:
        """Compile the kernel (and the telemetry) once for the loop's argument types, so
        that a law that does not compile is one line before anything runs or is written."""
        if cls.__dict__.get("_checked") or cls._user_kernel is None:
            return
        who = f"controller '{cls.name}' ({cls.__qualname__}.kernel)"
        nz = max(1, len(cls.internal_names))
        gains = np.array([float(cls.gains_model.model_fields[n].default)
                          for n in cls.gain_names] or [0.0])[:len(cls.gain_names)]
        ctx = np.ones(N_CTX)
        try:
            F = cls._user_kernel(0.0, 0.0, 0.0, 0.0, 0.0, gains, ctx, np.zeros(nz),
                                 np.zeros(nz))
        except Exception as exc:  # noqa: BLE001 - numba's typing errors are long
            first = str(exc).strip().splitlines()
            raise InputError(f"{who} does not compile: {type(exc).__name__}: "
                             f"{short_repr(first[0] if first else '', 160)}") from None
        if not isinstance(F, (float, int)) or isinstance(F, bool):
            raise InputError(f"{who} returns {short_repr(F)}: it must return the force [N] "
                             "as a float")
        if cls._user_telemetry is not None:
            out = np.zeros(len(cls.telemetry_names))
            try:
                cls._user_telemetry(0.0, 0.0, 0.0, 0.0, 0.0, gains, ctx, np.zeros(nz), out)
            except Exception as exc:  # noqa: BLE001
                first = str(exc).strip().splitlines()
                raise InputError(f"controller '{cls.name}' ({cls.__qualname__}"
                                 f".telemetry_values) does not compile: "
                                 f"{short_repr(first[0] if first else '', 160)}") from None
        cls._checked = True

    # -- the controller -------------------------------------------------------------------
    @property
    def supports_continuous(self) -> bool:
        return bool(type(self).continuous)

    def initial_internal(self) -> np.ndarray:
        return np.array([float(v) for v in type(self).states.values()], dtype=float)

    def context(self) -> np.ndarray:
        """The ``ctx`` array this controller's kernel receives (``CTX_*`` slots)."""
        m, r = self.model, self.rail
        ctx = np.zeros(N_CTX)
        ctx[CTX_TARGET] = r.target
        ctx[CTX_LIMIT] = r.limit
        ctx[CTX_DISTANCE] = r.distance
        ctx[CTX_TROLLEY_MASS] = m.trolley_mass
        ctx[CTX_PAYLOAD_MASS] = m.payload_mass
        ctx[CTX_ROPE_LENGTH] = m.rope_length
        ctx[CTX_GRAVITY] = m.gravity
        ctx[CTX_PIVOT_DAMPING] = m.pivot_damping
        ctx[CTX_SMOOTHING] = m.smoothing
        return ctx

    def _pack(self) -> np.ndarray:
        g = np.array([getattr(self.gains, n) for n in self.gain_names], dtype=float)
        return np.concatenate([g, self.context()])

    def law(self, t, state, internal):
        """The compiled kernel called from Python (the Controller protocol)."""
        ng = len(self.gain_names)
        z = np.asarray(internal, dtype=float)
        rate = np.zeros(max(1, z.size))
        if z.size == 0:
            z = np.zeros(1)
        force = self._user_kernel(float(t), float(state[0]), float(state[1]),
                                  float(state[2]), float(state[3]), self.packed[:ng],
                                  self.packed[ng:], z, rate)
        return float(force), rate[: len(internal)]

    def telemetry(self, t, state, internal, plant):
        out = np.zeros(len(self.telemetry_names))
        if self._user_telemetry is not None:
            ng = len(self.gain_names)
            z = np.asarray(internal, dtype=float) if len(internal) else np.zeros(1)
            self._user_telemetry(float(t), float(state[0]), float(state[1]), float(state[2]),
                                 float(state[3]), self.packed[:ng], self.packed[ng:], z, out)
        return out

    def __repr__(self) -> str:
        vals = ", ".join(f"{n}={getattr(self.gains, n)!r}" for n in self.gain_names)
        return f"{type(self).__name__}({vals})"
