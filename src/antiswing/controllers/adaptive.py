"""The proposed adaptive energy-shaping controller, eqs. (9)-(17) of the paper.

Control law (11)::

    F = -k_p/(1+kappa) e_x - 2 k_e [(chi^2 - x^2) + x e_x] / (chi^2 - x^2)^2 e_x
        - k_d (1 + k_theta sin^2 theta) xdot - phi^T omega_hat

with the regressor phi of eq. (10) and the update law (12), ``d(omega_hat)/dt = Gamma phi
xdot``.  The PDF extraction of the paper lost the time derivative in (12) (it reads
``omega_hat = Gamma phi xdot``) and mangled (14) into ``omega_tilde_dot = -omega_tilde_dot``;
what the proof uses, and what is implemented, is ``d(omega_tilde)/dt = -d(omega_hat)/dt``
(omega is constant).

omega = [m g, m l, m, d/l, f_r0, k_r] are the six unknown parameters; the controller never
reads the true plant.  Only eps (``model.smoothing``), the rail and the gains are known.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field, field_validator

from .._jit import kernel
from .._math import tanh
from ..params import P_FR0, P_KR, P_M, Frozen, ModelParams, P_d, P_g, P_l, P_m, RailParams
from .base import BuiltinController

# Slots of the packed parameter array.
A_KP = 0
A_KD = 1
A_KTH = 2
A_KAPPA = 3
A_KE = 4
A_GAMMA = 5  # 5..10: gamma_1..gamma_6
A_EPS = 11
A_CHI = 12
A_XF = 13
A_INV_GAMMA = 14  # 14..19: 1/gamma_i, for V (16) in the telemetry of every recorded row

OMEGA_NAMES = ("mg", "ml", "m", "d_over_l", "f_r0", "k_r")


@kernel
def adaptive_regressor(xdot, theta, thetadot, kappa, eps):
    """Regressor phi of eq. (10) (six entries, the first four scaled by kappa/(1+kappa))."""
    s = math.sin(theta)
    c = math.cos(theta)
    r = kappa / (1.0 + kappa)
    return (r * s * c, r * s * thetadot * thetadot, r * xdot * thetadot * s * c,
            r * c * thetadot, -tanh(xdot / eps), abs(xdot) * xdot)


@kernel
def rail_term(x, e_x, chi, k_e):
    """Second term of (11) as it enters F [N]: ``-2 k_e [(chi^2-x^2) + x e_x] e_x / (chi^2-x^2)^2``.

    It is the gradient of the barrier ``k_e (1+kappa) e_x^2/(chi^2-x^2)`` of (16) divided
    by (1+kappa); it is singular at |x| = chi and vanishes at the target.
    """
    w = chi * chi - x * x
    return -2.0 * k_e * (w + x * e_x) * e_x / (w * w)


@kernel
def adaptive_law(t, x, xdot, theta, thetadot, cp, omega_hat, omega_hat_rate):
    """Force of (11) [N]; writes d(omega_hat)/dt of (12) into ``omega_hat_rate``."""
    kp = cp[A_KP]
    kappa = cp[A_KAPPA]
    e_x = x - cp[A_XF]
    s = math.sin(theta)
    ph = adaptive_regressor(xdot, theta, thetadot, kappa, cp[A_EPS])
    dot = 0.0
    for i in range(6):
        dot += ph[i] * omega_hat[i]
        omega_hat_rate[i] = cp[A_GAMMA + i] * ph[i] * xdot
    return (-kp / (1.0 + kappa) * e_x + rail_term(x, e_x, cp[A_CHI], cp[A_KE])
            - cp[A_KD] * (1.0 + cp[A_KTH] * s * s) * xdot - dot)


@kernel
def true_parameters(p):
    """omega = [m g, m l, m, d/l, f_r0, k_r] of the true plant (for V only)."""
    m = p[P_m]
    l = p[P_l]
    return (m * p[P_g], m * l, m, p[P_d] / l, p[P_FR0], p[P_KR])


@kernel
def shaped_energy(x, xdot, theta, thetadot, cp, p):
    """E_s of eq. (9) [J] with the true plant's M, m, l, g."""
    M = p[P_M]
    m = p[P_m]
    l = p[P_l]
    s = math.sin(theta)
    c = math.cos(theta)
    e_x = x - cp[A_XF]
    return (0.5 * (M + m) * xdot * xdot + m * p[P_g] * l * (1.0 - c)
            + m * l * xdot * thetadot * c + 0.5 * m * l * l * thetadot * thetadot
            + 0.5 * cp[A_KAPPA] * (M + m * s * s) * xdot * xdot
            + 0.5 * cp[A_KP] * e_x * e_x)


@kernel
def _lyapunov_rest(x, cp, omega_hat, p):
    """The terms of (16) beyond E_s: the barrier and the parameter-error energy."""
    kappa = cp[A_KAPPA]
    chi = cp[A_CHI]
    e_x = x - cp[A_XF]
    w = true_parameters(p)
    err = 0.0
    for i in range(6):
        dw = w[i] - omega_hat[i]
        err += dw * dw * cp[A_INV_GAMMA + i]
    return cp[A_KE] * (1.0 + kappa) * e_x * e_x / (chi * chi - x * x) + 0.5 * (1.0 + kappa) * err


@kernel
def lyapunov(x, xdot, theta, thetadot, cp, omega_hat, p):
    """V of eq. (16) [J]: E_s + barrier + parameter-error energy, with the true omega."""
    return shaped_energy(x, xdot, theta, thetadot, cp, p) + _lyapunov_rest(x, cp, omega_hat, p)


@kernel
def lyapunov_rate(x, xdot, theta, thetadot, cp, p):
    """Right side of (17) [W]: ``-k_d (1 + k_theta sin^2) (1+kappa) xdot^2 - d thetadot^2``."""
    s = math.sin(theta)
    return (-cp[A_KD] * (1.0 + cp[A_KTH] * s * s) * (1.0 + cp[A_KAPPA]) * xdot * xdot
            - p[P_d] * thetadot * thetadot)


@kernel
def adaptive_telemetry(t, x, xdot, theta, thetadot, cp, omega_hat, p, out):
    """omega_hat (6), the rail term of (11), E_s (9) and V (16)."""
    for i in range(6):
        out[i] = omega_hat[i]
    out[6] = rail_term(x, x - cp[A_XF], cp[A_CHI], cp[A_KE])
    es = shaped_energy(x, xdot, theta, thetadot, cp, p)
    out[7] = es
    out[8] = es + _lyapunov_rest(x, cp, omega_hat, p)  # (16), E_s computed once




class AdaptiveGains(Frozen):
    """Gains of (11)-(12); defaults are the paper's Experiment 1 values."""

    k_p: float = Field(36.0, gt=0, description="position gain k_p [N/m]")
    k_d: float = Field(14.0, gt=0, description="damping gain k_d [N s/m]")
    k_theta: float = Field(11.0, ge=0, description="swing-dependent damping k_theta [-]")
    kappa: float = Field(1.0, gt=0, description="kinetic-energy shaping kappa [-]")
    k_e: float = Field(5e-5, ge=0, description="rail barrier gain k_e [N m]; 0 removes it")
    gamma: tuple[float, ...] = Field(
        (0.5, 0.5, 0.5, 0.5, 0.2, 0.2), description="update gains gamma_1..gamma_6 (> 0)")
    omega_hat0: tuple[float, ...] = Field(
        (0.0,) * 6, description="initial estimate omega_hat(0) = [mg, ml, m, d/l, f_r0, k_r]")

    @field_validator("gamma", "omega_hat0")
    @classmethod
    def _six(cls, v, info):
        if len(v) != 6:
            raise ValueError(f"must have exactly 6 entries, got {len(v)}")
        if info.field_name == "gamma":
            for i, g in enumerate(v):
                if not (math.isfinite(g) and g > 0):
                    raise ValueError(f"gamma_{i + 1} = {g!r} must be finite and > 0")
        return v


class AdaptiveController(BuiltinController):
    """Adaptive anti-swing controller with rail constraint, eqs. (11)-(12).

    Internal state: ``estimate`` = omega_hat [mg, ml, m, d/l, f_r0, k_r].  Nothing implies
    that it converges to the true values: (12) only guarantees boundedness (eq. 22).
    Defaults are the paper's Experiment 1 gains.

    Parameters
    ----------
    k_p : float
        Position gain k_p [N/m], > 0; default 36.
    k_d : float
        Damping gain k_d [N s/m], > 0; default 14.
    k_theta : float
        Swing-dependent damping k_theta [-], >= 0; default 11.
    kappa : float
        Kinetic-energy shaping kappa [-], > 0; default 1.
    k_e : float
        Rail barrier gain k_e [N m], >= 0 (0 removes the rail term); default 5e-5.
    gamma : tuple of 6 float
        Update gains gamma_1..gamma_6 of (12), each > 0; default (0.5, 0.5, 0.5, 0.5,
        0.2, 0.2).
    omega_hat0 : tuple of 6 float
        Initial estimate omega_hat(0) = [mg, ml, m, d/l, f_r0, k_r]; default zeros.
    model : ModelParams, optional
        Nominal model (only ``smoothing``, eps, is used); default the simulation's.
    rail : RailParams, optional
        chi and x_f; default the simulation's (a different explicit rail is an error).
    gains : AdaptiveGains, optional
        All gains at once; a keyword gain given explicitly overrides its entry.
    """

    def __init__(self, k_p: float = 36.0, k_d: float = 14.0, k_theta: float = 11.0,
                 kappa: float = 1.0, k_e: float = 5e-5,
                 gamma: tuple[float, ...] = (0.5, 0.5, 0.5, 0.5, 0.2, 0.2),
                 omega_hat0: tuple[float, ...] = (0.0,) * 6, *,
                 model: ModelParams | None = None, rail: RailParams | None = None,
                 gains: AdaptiveGains | None = None) -> None:
        given = {"k_p": k_p, "k_d": k_d, "k_theta": k_theta, "kappa": kappa, "k_e": k_e,
                 "gamma": gamma, "omega_hat0": omega_hat0}
        super().__init__(model=model, rail=rail, gains=gains,
                         **self._gain_overrides(given, gains))

    name = "adaptive"
    law_kernel = staticmethod(adaptive_law)
    telemetry_kernel = staticmethod(adaptive_telemetry)
    certificate_kernel = staticmethod(lyapunov_rate)
    gains_model = AdaptiveGains
    internal_names = tuple(f"omega_hat_{n}" for n in OMEGA_NAMES)
    telemetry_names = internal_names + ("rail_term", "shaped_energy", "lyapunov")
    telemetry_units = ("N", "kg m", "kg", "N s", "N", "N s^2/m^2", "N", "J", "J")

    def _pack(self) -> np.ndarray:
        g = self.gains
        cp = np.zeros(self.N_CP)
        cp[A_KP] = g.k_p
        cp[A_KD] = g.k_d
        cp[A_KTH] = g.k_theta
        cp[A_KAPPA] = g.kappa
        cp[A_KE] = g.k_e
        cp[A_GAMMA:A_GAMMA + 6] = g.gamma
        cp[A_INV_GAMMA:A_INV_GAMMA + 6] = 1.0 / np.asarray(g.gamma, dtype=float)
        cp[A_EPS] = self.model.smoothing
        cp[A_CHI] = self.rail.limit
        cp[A_XF] = self.rail.target
        return cp

    def initial_internal(self) -> np.ndarray:
        return np.array(self.gains.omega_hat0, dtype=float)

    @property
    def estimate(self) -> np.ndarray:
        """omega_hat, the current estimate (a view of ``internal``)."""
        return self.internal
