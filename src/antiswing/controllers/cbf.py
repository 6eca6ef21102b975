"""The textbook control-barrier-function (CBF) safety filter for the rail, in front of any
controller.  A baseline for the rail guard (issue 13, safety layer 4), not a replacement:
it has no sampling or delay argument.

Barriers ``h_+ = chi - x`` and ``h_- = chi + x``, one per rail end.  Each has relative
degree two in F (``hddot_+ = -xddot`` and ``xddot`` is affine in F by (28)), so the filter
uses the exponential CBF (Nguyen & Sreenath 2016; the high-order CBF of Xiao & Belta 2019
with linear class-K functions)::

    hddot + (a1 + a2) hdot + a1 a2 h >= 0                      (ECBF)

which makes ``h >= 0`` forward invariant in continuous time on the model, from any start
with ``h >= 0`` and ``hdot + a1 h >= 0``.  With ``xddot = c0 + c1 F`` (``c1 > 0``) the two
ECBFs are the interval ``xddot in [-a1 a2 (chi + x) - (a1 + a2) xdot,
a1 a2 (chi - x) - (a1 + a2) xdot]``, whose width ``2 a1 a2 chi`` is always positive, so the
single-input QP ``min (F - F_des)^2  s.t.  ECBF, |F| <= F_max`` has the closed form: clip
``F_des`` to the interval, then to the box.  ``c0`` and ``c1`` are read off the plant kernel
(:func:`antiswing.dynamics.accelerations`) at F = 0 and F = 1 on the nominal model
(friction-free: the textbook filter knows no friction); nothing writes (28) again.

Why not the single barrier ``chi^2 - x^2``: its ``hddot = -2 xdot^2 - 2 x xddot`` loses all
force authority at ``x = 0``, where the ECBF becomes ``2 xdot^2 <= a1 a2 chi^2``, infeasible
for ``|xdot| > chi sqrt(a1 a2 / 2)`` (0.43 m/s with a1 = a2 = 2 on the paper's rail); near
``x = 0`` its boundary force ``b / a`` is unbounded (tried: the ODE solver fails there).

What it does not promise: in the digital loop the force is held for a period and may be
delayed; the ECBF is checked only at the sampling instants, so the trolley can cross chi
between them.  ``docs/GUARD.md`` and the leaderboard measure that.
"""

from __future__ import annotations

import copy
import math

import numpy as np
from pydantic import Field

from ..dynamics import accelerations
from ..errors import InputError
from ..params import FrictionParams, Frozen, ModelParams, PlantParams, RailParams, build
from .base import Controller


class CBFGains(Frozen):
    """Parameters of :class:`CBFSafetyFilter`."""

    a1: float = Field(4.0, gt=0, description="first ECBF pole [1/s]")
    a2: float = Field(4.0, gt=0, description="second ECBF pole [1/s]")
    force_limit: float | None = Field(None, gt=0, description="|F| <= F_max [N]; None: none")


def pack_nominal(model: ModelParams) -> np.ndarray:
    """Packed nominal plant (no friction) for the kernel."""
    from ..params import pack_plant

    return pack_plant(PlantParams(trolley_mass=model.trolley_mass,
                                  payload_mass=model.payload_mass,
                                  rope_length=model.rope_length, gravity=model.gravity,
                                  pivot_damping=model.pivot_damping),
                      FrictionParams(static=0.0, quadratic=0.0, smoothing=model.smoothing))


def cbf_filter(F_des: float, x: float, xdot: float, theta: float, thetadot: float,
               chi: float, a1: float, a2: float, p_nominal: np.ndarray,
               force_limit: float = math.inf) -> tuple[float, float]:
    """The ECBF QP's closed-form solution: ``(F, h)`` with ``h = chi - |x|`` [m].

    Parameters
    ----------
    F_des : float
        The controller's force [N].
    x, xdot, theta, thetadot : float
        Measured state [m, m/s, rad, rad/s].
    chi : float
        Rail limit [m].
    a1, a2 : float
        ECBF poles [1/s].
    p_nominal : ndarray
        Packed nominal plant (:func:`pack_nominal`).
    force_limit : float
        |F| bound [N], applied last (the box may break the ECBF: then the rail wins
        nothing; the filter does not promise feasibility under a force limit).
    """
    c0, _ = accelerations(x, xdot, theta, thetadot, 0.0, p_nominal)
    c1 = accelerations(x, xdot, theta, thetadot, 1.0, p_nominal)[0] - c0  # 1/(M + m s^2)
    damp = (a1 + a2) * xdot
    acc_hi = a1 * a2 * (chi - x) - damp   # ECBF of h_+ = chi - x
    acc_lo = -a1 * a2 * (chi + x) - damp  # ECBF of h_- = chi + x
    F = min(max(F_des, (acc_lo - c0) / c1), (acc_hi - c0) / c1)
    F = min(max(F, -force_limit), force_limit)
    return F, chi - abs(x)


class CBFSafetyFilter(Controller):
    """An exponential-CBF rail filter in front of ``inner`` (any :class:`Controller`).

    Parameters
    ----------
    inner : Controller
        The controller whose force is filtered; its internal state is this filter's.
    model : ModelParams
        The nominal crane the barrier's ``xddot`` comes from (default: ``inner.model`` if it
        has one, else the paper's testbed).
    rail : RailParams
        ``chi`` (default: ``inner.rail`` if it has one).
    a1, a2 : float
        ECBF poles [1/s] (default 4, 4).
    force_limit : float or None
        Box on the filtered force [N].
    """

    telemetry_names = ("cbf_h", "cbf_intervention")
    telemetry_units = ("m", "N")

    def __init__(self, inner: Controller, model: ModelParams | None = None,
                 rail: RailParams | None = None, *, a1: float = 4.0, a2: float = 4.0,
                 force_limit: float | None = None) -> None:
        if not isinstance(inner, Controller):
            raise InputError(f"CBFSafetyFilter: inner must be a Controller, got "
                             f"{type(inner).__name__}")
        self.inner = inner
        self._model_given = model is not None
        self._rail_given = rail is not None
        self.model = model or getattr(inner, "model", None) or ModelParams()
        self.rail = rail or getattr(inner, "rail", None) or RailParams()
        self.gains = build(CBFGains, dict(a1=a1, a2=a2, force_limit=force_limit),
                           "safety.cbf")
        self._p = pack_nominal(self.model)
        self._fmax = math.inf if self.gains.force_limit is None else self.gains.force_limit
        self.name = f"{inner.name}+cbf"
        self.internal_names = inner.internal_names
        super().__init__()

    def initial_internal(self) -> np.ndarray:
        return self.inner.initial_internal()

    def bind(self, rail: RailParams, model: ModelParams) -> CBFSafetyFilter:
        """A copy for a run with ``rail`` and nominal ``model`` (the engine calls this).

        The inner controller gets them as it would without the filter: a built-in one
        built without its rail (model) takes the run's
        (:meth:`~antiswing.controllers.base.BuiltinController.with_context`), a Python one
        that defines ``bind`` is bound.  The filter's own rail and model are then the ones
        given to it, else the bound inner controller's, else the run's (the constructor's
        rule).  ``self`` is not modified.
        """
        from .base import BuiltinController

        inner = self.inner
        if isinstance(inner, BuiltinController):
            inner = inner.with_context(rail=None if inner.rail_given else rail,
                                       model=None if inner.model_given else model)
        else:
            inner_bind = getattr(inner, "bind", None)
            if callable(inner_bind):
                inner = inner_bind(rail=rail, model=model)
                if not isinstance(inner, Controller):
                    raise InputError(f"controller '{self.inner.name}' "
                                     f"({type(self.inner).__name__}).bind(rail, model) "
                                     f"returned {type(inner).__name__}: it must return a "
                                     "Controller")
        new = copy.copy(self)
        new.inner = inner
        if not self._rail_given:
            new.rail = getattr(inner, "rail", None) or rail
        if not self._model_given:
            new.model = getattr(inner, "model", None) or model
        new._p = pack_nominal(new.model)
        new.internal_names = inner.internal_names
        new.reset()
        return new

    @property
    def supports_continuous(self) -> bool:
        return self.inner.supports_continuous

    def filter(self, F_des: float, state) -> tuple[float, float]:
        """The filter alone: ``(F, h)`` for the inner controller's force ``F_des`` [N] at
        the measured ``state`` (:func:`cbf_filter` with this filter's chi, poles, nominal
        model and box)."""
        return cbf_filter(float(F_des), float(state[0]), float(state[1]), float(state[2]),
                          float(state[3]), self.rail.limit, self.gains.a1, self.gains.a2,
                          self._p, self._fmax)

    def set_rope_length(self, l: float) -> None:
        """The hoisting crane's measured rope length l [m] (its loop calls this before each
        call of :meth:`law`), handed on to the inner controller if it takes it
        (``set_rope_length``); the barrier's own nominal model keeps its rope."""
        hook = getattr(self.inner, "set_rope_length", None)
        if hook is not None:
            hook(l)

    def law(self, t, state, internal):
        F_des, rate = self.inner.law(t, state, internal)
        F, _ = self.filter(F_des, state)
        return F, rate

    def telemetry(self, t, state, internal, plant):
        F_des, _ = self.inner.law(t, state, internal)
        F, h = self.filter(F_des, state)
        return np.array([h, float(F_des) - F])
