"""A gain-scheduled LQR on the rope length (issue 14, part 2): the rope-length-aware
version of the active control (45).

The LQR gain of the linearised crane depends on the rope length l (the pendulum's
frequency and coupling, :func:`antiswing.controllers.active.linearized_model`).  This law
designs ``K(l)`` by LQR (the same Q, R as (45): Q = diag(10, 20, 150, 0), R = 0.15) on a
grid of rope lengths over ``[rope_min, rope_max]`` and interpolates it linearly at the rope
length it is given::

    F = -K(l) [x - x_f, xdot, theta, thetadot] - (x/chi)^(2N+1) (x - x_f)

On the fixed-rope crane ``l`` is the nominal model's (so the law is the LQR law of (45)
designed for the model, to the interpolation error: exact at the grid points).  On the
hoisting crane the loop writes the measured rope length into the law's packed parameters
every sample (``measured_rope_slot``, :mod:`antiswing.hoist_loop`), so the gain follows
l(t); a length outside the grid uses the nearest end's gain.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field, model_validator

from .._jit import kernel
from ..errors import InputError
from ..params import Frozen, ModelParams, RailParams
from .active import active_constraint_term, lqr_gains
from .base import BuiltinController

S_CHI = 0
S_XF = 1
S_EXP = 2  # 2N + 1
S_CONSTRAINT = 3
S_ROPE = 4  # the rope length the gain is read at [m]: nominal, or measured (hoisting)
S_NGRID = 5
S_LMIN = 6
S_LMAX = 7
S_K = 8  # n_grid rows of 4 gains


@kernel
def scheduled_gain(cp, l, i):
    """Gain ``K_i(l)`` (i = 0..3), linear between the grid's rope lengths, held beyond."""
    n = int(cp[S_NGRID])
    lo = cp[S_LMIN]
    hi = cp[S_LMAX]
    if l <= lo:
        return cp[S_K + i]
    if l >= hi:
        return cp[S_K + 4 * (n - 1) + i]
    u = (l - lo) / (hi - lo) * (n - 1)
    j = int(u)
    if j >= n - 1:
        j = n - 2
    f = u - j
    return (1.0 - f) * cp[S_K + 4 * j + i] + f * cp[S_K + 4 * (j + 1) + i]


@kernel
def scheduled_law(t, x, xdot, theta, thetadot, cp, z, zdot):
    """Force [N] of the gain-scheduled LQR (the loop convention of :mod:`antiswing.loop`)."""
    l = cp[S_ROPE]
    e_x = x - cp[S_XF]
    F = -(scheduled_gain(cp, l, 0) * e_x + scheduled_gain(cp, l, 1) * xdot
          + scheduled_gain(cp, l, 2) * theta + scheduled_gain(cp, l, 3) * thetadot)
    if cp[S_CONSTRAINT] != 0.0:
        F += active_constraint_term(x, e_x, cp[S_CHI], cp[S_EXP])
    return F


@kernel
def scheduled_telemetry(t, x, xdot, theta, thetadot, cp, z, p, out):
    """[the rope length the gain was read at, k1(l), k3(l)]."""
    l = cp[S_ROPE]
    out[0] = l
    out[1] = scheduled_gain(cp, l, 0)
    out[2] = scheduled_gain(cp, l, 2)


class ScheduledLQRGains(Frozen):
    """Design of :class:`ScheduledLQRController` (``[controller.lqr_scheduled]``)."""

    q: tuple[float, float, float, float] = Field(
        (10.0, 20.0, 150.0, 0.0), description="diagonal of Q for [e_x, xdot, theta, "
        "thetadot] (the paper's (45))")
    r: float = Field(0.15, gt=0, description="R [1/N^2]")
    rope_min: float = Field(0.2, gt=0, description="shortest rope of the schedule [m]")
    rope_max: float = Field(2.0, gt=0, description="longest rope of the schedule [m]")
    grid: int = Field(33, ge=2, le=1000, description="rope lengths the gain is designed at")
    N: int = Field(40, ge=0, le=500, description="exponent of the rail term (45)")
    constraint: bool = Field(True, description="include the rail term of (45)")

    @model_validator(mode="after")
    def _range(self) -> ScheduledLQRGains:
        if not self.rope_min < self.rope_max:
            raise ValueError(f"rope_min = {self.rope_min!r} must be < rope_max = "
                             f"{self.rope_max!r}")
        return self


class ScheduledLQRController(BuiltinController):
    """Gain-scheduled LQR on the rope length (stateless; see the module docstring).

    Parameters
    ----------
    q, r, rope_min, rope_max, grid, N, constraint
        See :class:`ScheduledLQRGains`.
    model : ModelParams, optional
        Nominal model (M, m, g for the design; l where no rope length is measured).
    rail : RailParams, optional
        chi and x_f; default the simulation's.
    """

    name = "lqr_scheduled"
    law_kernel = staticmethod(scheduled_law)
    telemetry_kernel = staticmethod(scheduled_telemetry)
    gains_model = ScheduledLQRGains
    telemetry_names = ("scheduled_rope", "k1", "k3")
    telemetry_units = ("m", "N/m", "N/rad")
    #: On a hoisting crane the loop writes the measured rope length here every period.
    measured_rope_slot = S_ROPE

    def __init__(self, q: tuple[float, float, float, float] = (10.0, 20.0, 150.0, 0.0),
                 r: float = 0.15, rope_min: float = 0.2, rope_max: float = 2.0,
                 grid: int = 33, N: int = 40, constraint: bool = True, *,
                 model: ModelParams | None = None, rail: RailParams | None = None,
                 gains: ScheduledLQRGains | None = None) -> None:
        given = {"q": q, "r": r, "rope_min": rope_min, "rope_max": rope_max, "grid": grid,
                 "N": N, "constraint": constraint}
        super().__init__(model=model, rail=rail, gains=gains,
                         **self._gain_overrides(given, gains))

    def ropes(self) -> np.ndarray:
        """The rope lengths of the schedule [m]."""
        g = self.gains
        return np.linspace(g.rope_min, g.rope_max, g.grid)

    def schedule(self) -> np.ndarray:
        """The designed gains, one row ``[k1, k2, k3, k4]`` per rope length of
        :meth:`ropes` (``F = -K X``)."""
        g = self.gains
        rows = []
        for l in self.ropes():
            K, eig = lqr_gains(self.model.model_copy(update={"rope_length": float(l)}),
                               g.q, g.r)
            if not np.all(np.real(eig) < 0):
                raise InputError(f"controller.lqr_scheduled: the LQR design at l = {l:g} m "
                                 "is not stabilising (check q and r)")
            rows.append(K)
        return np.array(rows)

    def _pack(self) -> np.ndarray:
        g = self.gains
        K = self.schedule()
        cp = np.zeros(S_K + 4 * g.grid)
        cp[S_CHI] = self.rail.limit
        cp[S_XF] = self.rail.target
        cp[S_EXP] = 2 * g.N + 1
        cp[S_CONSTRAINT] = 1.0 if g.constraint else 0.0
        cp[S_ROPE] = self.model.rope_length
        cp[S_NGRID] = g.grid
        cp[S_LMIN] = g.rope_min
        cp[S_LMAX] = g.rope_max
        cp[S_K:] = K.ravel()
        return cp
