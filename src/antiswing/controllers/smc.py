"""Sliding-mode comparator of the paper's reference [36], as printed in Section 4.

::

    r = xdot + lambda_11 e_x + alpha_21 thetadot + lambda_21 theta
    F = -G k_s sgn(r) - m sin(theta) (g cos(theta) + l thetadot^2)
        - G (lambda_11 xdot + lambda_21 thetadot - alpha_21 g/l sin(theta)),
    G = (M + m sin^2 theta) l / (l - alpha_21 cos theta)

It makes ``dr/dt = -k_s sgn(r)`` for the frictionless, undamped *model* (substitute (27)-(28)
into dr/dt), so it uses the ``[model]`` values, never the true plant, and it does not
compensate friction.  ``sgn`` is replaced by ``tanh(beta r)``, beta = 5, as in the paper's
experiment; ``switching = "sign"`` gives the true sign (sampled mode only).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field

from .._jit import kernel
from .._math import tanh
from ..errors import InputError
from ..params import Frozen, ModelParams, RailParams
from .base import BuiltinController

S_M = 0
S_m = 1
S_l = 2
S_g = 3
S_LAM11 = 4
S_LAM21 = 5
S_ALPHA21 = 6
S_KS = 7
S_BETA = 8
S_SIGN = 9  # 1.0: true sign; 0.0: tanh(beta r)
S_XF = 10


@kernel
def sliding_variable(x, xdot, theta, thetadot, cp):
    """r = xdot + lambda_11 e_x + alpha_21 thetadot + lambda_21 theta [m/s]."""
    return (xdot + cp[S_LAM11] * (x - cp[S_XF]) + cp[S_ALPHA21] * thetadot
            + cp[S_LAM21] * theta)


@kernel
def smc_law(t, x, xdot, theta, thetadot, cp, z, zdot):
    """Force of the SMC law of [36] [N] (model parameters in ``cp``)."""
    M = cp[S_M]
    m = cp[S_m]
    l = cp[S_l]
    g = cp[S_g]
    a21 = cp[S_ALPHA21]
    s = math.sin(theta)
    c = math.cos(theta)
    r = sliding_variable(x, xdot, theta, thetadot, cp)
    if cp[S_SIGN] != 0.0:
        sw = 1.0 if r > 0.0 else (-1.0 if r < 0.0 else 0.0)
    else:
        sw = tanh(cp[S_BETA] * r)
    G = (M + m * s * s) * l / (l - a21 * c)
    return (-G * cp[S_KS] * sw - m * s * (g * c + l * thetadot * thetadot)
            - G * (cp[S_LAM11] * xdot + cp[S_LAM21] * thetadot - a21 * g / l * s))


@kernel
def smc_telemetry(t, x, xdot, theta, thetadot, cp, z, p, out):
    """The sliding variable r."""
    out[0] = sliding_variable(x, xdot, theta, thetadot, cp)


class SMCGains(Frozen):
    """Gains of the SMC law; defaults are the paper's."""

    lambda_11: float = Field(0.9, description="lambda_11 [1/s]")
    lambda_21: float = Field(-2.0, description="lambda_21 [m/(s rad)]")
    alpha_21: float = Field(0.2, description="alpha_21 [m/rad]; must be < model rope length")
    k_s: float = Field(1.1, gt=0, description="switching gain k_s [m/s^2]")
    beta: float = Field(5.0, gt=0, description="tanh(beta r) smoothing [s/m]")
    switching: Literal["tanh", "sign"] = Field("tanh", description="tanh(beta r) or sgn(r)")


class SMCController(BuiltinController):
    """Sliding-mode controller of [36] (stateless; uses the nominal model).

    Parameters
    ----------
    lambda_11 : float
        lambda_11 [1/s]; default 0.9.
    lambda_21 : float
        lambda_21 [m/(s rad)]; default -2.0.
    alpha_21 : float
        alpha_21 [m/rad]; |alpha_21| < model rope length; default 0.2.
    k_s : float
        Switching gain [m/s^2], > 0; default 1.1.
    beta : float
        tanh(beta r) smoothing [s/m], > 0; default 5.0.
    switching : {"tanh", "sign"}
        tanh(beta r) (default) or the true sign (sampled mode only).
    model : ModelParams, optional
        Nominal M, m, l, g the law uses; default the simulation's (the true plant's values
        unless the simulation is given another nominal model).
    rail : RailParams, optional
        x_f; default the simulation's (a different explicit rail is an error).
    gains : SMCGains, optional
        All gains at once; a keyword gain given explicitly overrides its entry.
    """

    name = "smc"
    law_kernel = staticmethod(smc_law)
    telemetry_kernel = staticmethod(smc_telemetry)
    gains_model = SMCGains
    telemetry_names = ("sliding_variable",)
    telemetry_units = ("m/s",)
    #: On a hoisting crane the loop writes the measured rope length into the law's l
    #: every period (the law uses l; its gains are unchanged).
    measured_rope_slot = S_l

    def __init__(self, lambda_11: float = 0.9, lambda_21: float = -2.0,
                 alpha_21: float = 0.2, k_s: float = 1.1, beta: float = 5.0,
                 switching: Literal["tanh", "sign"] = "tanh", *,
                 model: ModelParams | None = None, rail: RailParams | None = None,
                 gains: SMCGains | None = None) -> None:
        given = {"lambda_11": lambda_11, "lambda_21": lambda_21, "alpha_21": alpha_21,
                 "k_s": k_s, "beta": beta, "switching": switching}
        super().__init__(model=model, rail=rail, gains=gains,
                         **self._gain_overrides(given, gains))

    def _validate(self) -> None:
        if not abs(self.gains.alpha_21) < self.model.rope_length:
            raise InputError(
                f"controller.smc.alpha_21 = {self.gains.alpha_21!r}: must satisfy "
                f"|alpha_21| < model.rope_length = {self.model.rope_length:g} "
                "(the law divides by l - alpha_21 cos(theta))")

    def validate_rope_range(self, min_length: float, max_length: float) -> None:
        """On a hoisting crane the law reads the measured l in ``[min_length, max_length]``
        [m]: ``|alpha_21| < min_length`` keeps ``l - alpha_21 cos(theta)`` away from zero."""
        if not abs(self.gains.alpha_21) < min_length:
            raise InputError(
                f"controller.smc.alpha_21 = {self.gains.alpha_21!r}: must satisfy "
                f"|alpha_21| < hoist.min_length = {min_length:g} on the hoisting crane (the "
                "law reads the measured rope and divides by l - alpha_21 cos(theta)); raise "
                "hoist.min_length or lower |alpha_21|")

    @property
    def supports_continuous(self) -> bool:
        return self.gains.switching == "tanh"

    def _pack(self) -> np.ndarray:
        g, mdl = self.gains, self.model
        cp = np.zeros(self.N_CP)
        cp[S_M], cp[S_m], cp[S_l], cp[S_g] = (mdl.trolley_mass, mdl.payload_mass,
                                              mdl.rope_length, mdl.gravity)
        cp[S_LAM11], cp[S_LAM21], cp[S_ALPHA21] = g.lambda_11, g.lambda_21, g.alpha_21
        cp[S_KS], cp[S_BETA] = g.k_s, g.beta
        cp[S_SIGN] = 1.0 if g.switching == "sign" else 0.0
        cp[S_XF] = self.rail.target
        return cp
