"""A plain PD baseline on the trolley position: ``F = -k_p e_x - k_d xdot``.

Not from the paper; it exercises the engine end to end and is a reference for how much
the swing and rail terms of the other laws buy.  It ignores the swing and the rail.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from .._jit import kernel
from ..params import Frozen, ModelParams, RailParams
from .base import BuiltinController

D_KP = 0
D_KD = 1
D_XF = 2


@kernel
def pd_law(t, x, xdot, theta, thetadot, cp, z, zdot):
    """Force [N] of the PD baseline (the loop convention of :mod:`antiswing.loop`)."""
    return -cp[D_KP] * (x - cp[D_XF]) - cp[D_KD] * xdot


class PDGains(Frozen):
    """Gains of the PD baseline."""

    k_p: float = Field(10.0, gt=0, description="position gain [N/m]")
    k_d: float = Field(20.0, ge=0, description="velocity gain [N s/m]")


class PDController(BuiltinController):
    """PD baseline (stateless): ``F = -k_p (x - x_f) - k_d xdot``.

    Parameters
    ----------
    k_p : float
        Position gain [N/m], > 0.
    k_d : float
        Velocity gain [N s/m], >= 0.
    model : ModelParams, optional
        Nominal model (unused by this law); default the simulation's.
    rail : RailParams, optional
        Rail whose target x_f the law drives to; default the simulation's (giving a
        different rail to the controller and to :func:`antiswing.simulate` is an error).
    gains : PDGains, optional
        All gains at once; a keyword gain given explicitly overrides its entry.
    """

    name = "pd"
    law_kernel = staticmethod(pd_law)
    gains_model = PDGains

    def __init__(self, k_p: float = 10.0, k_d: float = 20.0, *,
                 model: ModelParams | None = None, rail: RailParams | None = None,
                 gains: PDGains | None = None) -> None:
        super().__init__(model=model, rail=rail, gains=gains,
                         **self._gain_overrides({"k_p": k_p, "k_d": k_d}, gains))

    def _pack(self) -> np.ndarray:
        cp = np.zeros(self.N_CP)
        cp[D_KP] = self.gains.k_p
        cp[D_KD] = self.gains.k_d
        cp[D_XF] = self.rail.target
        return cp
