"""Compiled dispatch over the built-in control laws.

Every built-in controller has the same shape: a force ``F = h(state, z)`` and an internal
rate ``dz/dt = f(state, z)`` (only the adaptive law has internal state, omega_hat).  The
sampled loop, the batch path and the continuous right-hand side all call
:func:`control_law`; there is no other copy of any law.
"""

from __future__ import annotations

from .._jit import kernel
from .active import active_law, active_telemetry
from .adaptive import adaptive_law, adaptive_telemetry, lyapunov_rate
from .attack import attack_law
from .base import BuiltinController
from .pd import pd_law
from .smc import smc_law, smc_telemetry

KIND_PD = 0
KIND_ADAPTIVE = 1
KIND_ACTIVE = 2
KIND_SMC = 3
#: Adversarial laws for attacking the rail guard (tests and bench; no Python class).
KIND_ATTACK = 4

#: Length of every packed controller-parameter array (defined on the base class).
N_CP = BuiltinController.N_CP
#: Largest internal state of a built-in law (omega_hat).
N_INTERNAL_MAX = 6
#: Largest telemetry row of a built-in law.
N_TELEMETRY_MAX = 9


@kernel
def control_law(kind, x, xdot, theta, thetadot, cp, z, zdot):
    """Force [N] of built-in law ``kind`` at the (measured) state; writes dz/dt to ``zdot``."""
    if kind == KIND_ADAPTIVE:
        return adaptive_law(x, xdot, theta, thetadot, cp, z, zdot)
    elif kind == KIND_ACTIVE:
        return active_law(x, xdot, theta, thetadot, cp)
    elif kind == KIND_SMC:
        return smc_law(x, xdot, theta, thetadot, cp)
    elif kind == KIND_ATTACK:
        return attack_law(x, xdot, theta, thetadot, cp, z, zdot)
    return pd_law(x, xdot, theta, thetadot, cp)


@kernel
def control_telemetry(kind, x, xdot, theta, thetadot, cp, z, p, out):
    """Telemetry row of law ``kind`` (channel names on the Python class)."""
    if kind == KIND_ADAPTIVE:
        adaptive_telemetry(x, xdot, theta, thetadot, cp, z, p, out)
    elif kind == KIND_ACTIVE:
        active_telemetry(x, xdot, theta, thetadot, cp, out)
    elif kind == KIND_SMC:
        smc_telemetry(x, xdot, theta, thetadot, cp, out)


@kernel
def certificate_rate(kind, x, xdot, theta, thetadot, cp, p):
    """Rate that the law's stability certificate must follow [W].

    For the adaptive law, the right side of (17), so that V(t) - V(0) can be checked
    against its integral; 0 for the others (they carry no certificate).
    """
    if kind == KIND_ADAPTIVE:
        return lyapunov_rate(x, xdot, theta, thetadot, cp, p)
    return 0.0
