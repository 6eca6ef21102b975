"""LQR-based "active control" comparator with a rail term, eq. (45), and its LQR design.

Printed in the paper::

    F = -k1 e_x - k2 xdot + k3 theta + k4 thetadot - phi(x) e_x,   phi(x) = (x/chi)^(2N+1)

with k1 = 8.1650, k2 = 16.2601, k3 = -19.8502, k4 = -4.2079, "solved by LQR" with
Q = diag(10, 20, 150, 0), R = 0.15.  Two findings (docs/REPRODUCTION.md, tests pin them):

* The LQR gain of the linearised (1)-(2) is K = [k1, k2, k3, k4] *for the law u = -K X*,
  i.e. ``F = -k1 e_x - k2 xdot - k3 theta - k4 thetadot``.  The printed ``+k3 theta +
  k4 thetadot`` flips the swing feedback and gives an unstable closed loop (a complex pair
  with positive real part), so ``form = "lqr"`` (the LQR law) is the default and
  ``form = "printed"`` keeps the printed signs for study.
* The published numbers are reproduced to 4 decimals by M = 5 kg (m = 1 kg, l = 0.8 m,
  g = 9.8), not by the stated testbed M = 7 kg.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field

from .._jit import kernel
from ..params import Frozen, ModelParams, RailParams
from .base import BuiltinController

C_K1 = 0
C_K2 = 1
C_K3 = 2
C_K4 = 3
C_EXP = 4  # 2N + 1
C_CHI = 5
C_XF = 6
C_SWING_SIGN = 7  # -1: LQR law u = -K X; +1: the signs as printed in (45)
C_CONSTRAINT = 8  # 1.0 with the term -phi(x) e_x, 0.0 without

PUBLISHED_GAINS = (8.1650, 16.2601, -19.8502, -4.2079)


@kernel
def active_constraint_term(x, e_x, chi, exponent):
    """Rail term of (45) as it enters F [N]: ``-(x/chi)^(2N+1) e_x``."""
    return -math.pow(x / chi, exponent) * e_x


@kernel
def active_law(t, x, xdot, theta, thetadot, cp, z, zdot):
    """Force of (45) [N]."""
    e_x = x - cp[C_XF]
    F = (-cp[C_K1] * e_x - cp[C_K2] * xdot
         + cp[C_SWING_SIGN] * (cp[C_K3] * theta + cp[C_K4] * thetadot))
    if cp[C_CONSTRAINT] != 0.0:
        F += active_constraint_term(x, e_x, cp[C_CHI], cp[C_EXP])
    return F


@kernel
def active_telemetry(t, x, xdot, theta, thetadot, cp, z, p, out):
    """The rail term of (45) on its own."""
    out[0] = active_constraint_term(x, x - cp[C_XF], cp[C_CHI], cp[C_EXP])


class ActiveGains(Frozen):
    """Gains of (45); defaults are the published ones."""

    k1: float = Field(PUBLISHED_GAINS[0], description="e_x gain [N/m]")
    k2: float = Field(PUBLISHED_GAINS[1], description="xdot gain [N s/m]")
    k3: float = Field(PUBLISHED_GAINS[2], description="theta gain [N/rad]")
    k4: float = Field(PUBLISHED_GAINS[3], description="thetadot gain [N s/rad]")
    N: int = Field(40, ge=0, le=500, description="exponent: phi(x) = (x/chi)^(2N+1)")
    form: Literal["lqr", "printed"] = Field(
        "lqr", description="'lqr': F = -K X (stable); 'printed': the signs of (45) as printed")
    constraint: bool = Field(True, description="include the rail term -phi(x) e_x")


class ActiveController(BuiltinController):
    """LQR "active control" of eq. (45) (stateless).

    ``F = -k1 e_x - k2 xdot - k3 theta - k4 thetadot - (x/chi)^(2N+1) e_x`` with
    ``e_x = x - x_f`` (``form = "lqr"``; see the module docstring for ``"printed"``).

    Parameters
    ----------
    k1 : float
        e_x gain [N/m]; default the published 8.1650.
    k2 : float
        xdot gain [N s/m]; default 16.2601.
    k3 : float
        theta gain [N/rad]; default -19.8502.
    k4 : float
        thetadot gain [N s/rad]; default -4.2079.
    N : int
        Exponent of the rail term, phi(x) = (x/chi)^(2N+1), 0..500; default 40.
    form : {"lqr", "printed"}
        ``"lqr"``: F = -K X (stable, default); ``"printed"``: the signs of (45) as printed.
    constraint : bool
        Include the rail term -phi(x) e_x (default True).
    model : ModelParams, optional
        Nominal model; default the simulation's.
    rail : RailParams, optional
        chi and x_f; default the simulation's (a different explicit rail is an error).
    gains : ActiveGains, optional
        All gains at once; a keyword gain given explicitly overrides its entry.
    """

    name = "active"
    law_kernel = staticmethod(active_law)
    telemetry_kernel = staticmethod(active_telemetry)
    gains_model = ActiveGains
    telemetry_names = ("constraint_term",)
    telemetry_units = ("N",)

    def __init__(self, k1: float = PUBLISHED_GAINS[0], k2: float = PUBLISHED_GAINS[1],
                 k3: float = PUBLISHED_GAINS[2], k4: float = PUBLISHED_GAINS[3],
                 N: int = 40, form: Literal["lqr", "printed"] = "lqr",
                 constraint: bool = True, *, model: ModelParams | None = None,
                 rail: RailParams | None = None, gains: ActiveGains | None = None) -> None:
        given = {"k1": k1, "k2": k2, "k3": k3, "k4": k4, "N": N, "form": form,
                 "constraint": constraint}
        super().__init__(model=model, rail=rail, gains=gains,
                         **self._gain_overrides(given, gains))

    def _pack(self) -> np.ndarray:
        g = self.gains
        cp = np.zeros(self.N_CP)
        cp[C_K1], cp[C_K2], cp[C_K3], cp[C_K4] = g.k1, g.k2, g.k3, g.k4
        cp[C_EXP] = 2 * g.N + 1
        cp[C_CHI] = self.rail.limit
        cp[C_XF] = self.rail.target
        cp[C_SWING_SIGN] = -1.0 if g.form == "lqr" else 1.0
        cp[C_CONSTRAINT] = 1.0 if g.constraint else 0.0
        return cp


def linearized_model(model: ModelParams) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of (1)-(2) linearised about the hanging equilibrium, friction and d dropped.

    State ``X = [e_x, xdot, theta, thetadot]``, input F.  From (1)-(2) with sin(theta) ~
    theta, cos(theta) ~ 1 and quadratic terms dropped: ``xddot = (F + m g theta)/M`` and
    ``thetaddot = -(F + (M + m) g theta)/(M l)``.
    """
    M, m, l, g = model.trolley_mass, model.payload_mass, model.rope_length, model.gravity
    A = np.array([[0.0, 1.0, 0.0, 0.0],
                  [0.0, 0.0, m * g / M, 0.0],
                  [0.0, 0.0, 0.0, 1.0],
                  [0.0, 0.0, -(M + m) * g / (M * l), 0.0]])
    B = np.array([[0.0], [1.0 / M], [0.0], [-1.0 / (M * l)]])
    return A, B


def lqr_gains(model: ModelParams, Q, R) -> tuple[np.ndarray, np.ndarray]:
    """LQR gain K (u = -K X) and closed-loop eigenvalues for the linearised frictionless model.

    Parameters
    ----------
    model : ModelParams
        Nominal crane (M, m, l, g are used).
    Q : array_like
        State weight, (4,) diagonal or (4, 4), for ``X = [e_x, xdot, theta, thetadot]``.
    R : float
        Input weight.

    Returns
    -------
    K : ndarray, shape (4,)
        ``[k1, k2, k3, k4]`` in the convention of (45)'s gain values (``F = -K X``).
    eigenvalues : ndarray, shape (4,)
        Eigenvalues of ``A - B K``.
    """
    from scipy.linalg import solve_continuous_are

    from ..errors import InputError

    Q = np.asarray(Q, dtype=float)
    if Q.ndim == 1:
        Q = np.diag(Q)
    if Q.shape != (4, 4) or not np.all(np.isfinite(Q)):
        raise InputError(f"lqr Q must be 4 finite weights or a 4x4 matrix, got shape {Q.shape}")
    if np.any(np.linalg.eigvalsh(0.5 * (Q + Q.T)) < -1e-12):
        raise InputError("lqr Q must be positive semi-definite")
    R = float(R)
    if not (math.isfinite(R) and R > 0):
        raise InputError(f"lqr R = {R!r}: must be finite and > 0")
    A, B = linearized_model(model)
    P = solve_continuous_are(A, B, Q, np.array([[R]]))
    K = (B.T @ P).ravel() / R
    return K, np.linalg.eigvals(A - B @ K[None, :])


def closed_loop_eigenvalues(model: ModelParams, gains: ActiveGains) -> np.ndarray:
    """Eigenvalues of the linearised (45) without its rail term, in the chosen ``form``."""
    A, B = linearized_model(model)
    sign = -1.0 if gains.form == "lqr" else 1.0
    # F = -k1 e_x - k2 xdot + sign (k3 theta + k4 thetadot) = -K_eff X
    K_eff = np.array([gains.k1, gains.k2, -sign * gains.k3, -sign * gains.k4])
    return np.linalg.eigvals(A - B @ K_eff[None, :])
