"""Bridges to python-control: the crane as a ``StateSpace`` and as a ``NonlinearIOSystem``.

Both are built from the plant kernel of :mod:`antiswing.dynamics` (eqs. (1)-(3)); nothing
here writes the equations again.  The linearisation is a central finite difference of
:func:`antiswing.dynamics.derivative`, so it includes whatever the kernel includes
(friction, pivot damping) at the chosen operating point.

python-control is an optional dependency (``pip install antiswing[compare]``); the functions
raise a one-line :class:`~antiswing.errors.InputError` naming the extra when it is missing.
"""

from __future__ import annotations

import numpy as np

from .dynamics import derivative
from .errors import InputError
from .params import FrictionParams, PlantParams, pack_plant
from .state import STATE_NAMES


def _control():
    try:
        import control
    except ModuleNotFoundError:
        raise InputError("python-control is not installed: pip install 'antiswing[compare]'"
                         ) from None
    return control


def _plant_arrays(plant, friction) -> np.ndarray:
    """Packed plant from models, dicts, or a scenario (whose true plant is used)."""
    if hasattr(plant, "plant") and hasattr(plant, "friction"):  # a Scenario
        if friction is not None:
            raise InputError("linearize: give a scenario or a plant with its friction, not both")
        return pack_plant(plant.plant, plant.friction)
    if plant is None:
        plant = PlantParams()
    elif isinstance(plant, dict):
        plant = PlantParams.model_validate(plant)
    elif not isinstance(plant, PlantParams):
        raise InputError(f"linearize: plant must be PlantParams, a dict or a Scenario, "
                         f"got {type(plant).__name__}")
    if friction is None:
        friction = FrictionParams(static=0.0, quadratic=0.0)
    elif isinstance(friction, dict):
        friction = FrictionParams.model_validate(friction)
    elif not isinstance(friction, FrictionParams):
        raise InputError(f"linearize: friction must be FrictionParams or a dict, "
                         f"got {type(friction).__name__}")
    return pack_plant(plant, friction)


def jacobians(p: np.ndarray, state=(0.0, 0.0, 0.0, 0.0), force: float = 0.0,
              rel_step: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) = (d f/d state, d f/d F) of the plant ``f = derivative(state, F, p)``.

    Central differences with step ``h_i = rel_step * (1 + |v_i|)``: truncation error
    ``O(h^2)`` times the third derivative, round-off ``O(eps_mach / h)``; about 1e-10
    relative for the crane's smooth right-hand side.

    Parameters
    ----------
    p : ndarray
        Packed plant (:func:`antiswing.params.pack_plant`).
    state : array_like, shape (4,)
        Operating point ``[x, xdot, theta, thetadot]`` [m, m/s, rad, rad/s].
    force : float
        Operating force [N].
    rel_step : float
        Relative finite-difference step.
    """
    s0 = np.asarray(state, dtype=float)
    if s0.shape != (4,) or not np.all(np.isfinite(s0)):
        raise InputError(f"linearize: state must be 4 finite numbers, got {s0!r}"[:120])
    if not np.isfinite(force):
        raise InputError(f"linearize: force = {force!r} must be finite")
    A = np.empty((4, 4))
    for i in range(4):
        h = rel_step * (1.0 + abs(s0[i]))
        up, dn = s0.copy(), s0.copy()
        up[i] += h
        dn[i] -= h
        A[:, i] = (derivative(up, force, p) - derivative(dn, force, p)) / (2.0 * h)
    h = rel_step * (1.0 + abs(force))
    B = ((derivative(s0, force + h, p) - derivative(s0, force - h, p)) / (2.0 * h))[:, None]
    return A, B


def linearize(plant=None, friction=None, *, state=(0.0, 0.0, 0.0, 0.0), force: float = 0.0,
              outputs=("x", "theta"), name: str = "crane"):
    """The crane linearised about an operating point, as a ``control.StateSpace``.

    Parameters
    ----------
    plant : PlantParams, dict, Scenario or None
        The crane (a scenario's true plant and friction when a Scenario is given); default
        the paper's testbed.
    friction : FrictionParams, dict or None
        Rail friction of eq. (3); default none.  Note that the smoothed Coulomb term has
        slope ``f_r0/eps`` at ``xdot = 0``, so with friction the linear model is the
        small-velocity one (``|xdot| << eps``): a large viscous damping.
    state, force : operating point ([m, m/s, rad, rad/s], [N]); default the hanging rest.
    outputs : sequence of str
        Measured channels, among ``x, xdot, theta, thetadot``.
    name : str
        System name.

    Returns
    -------
    control.StateSpace
        States ``x, xdot, theta, thetadot``, input ``F``, the named outputs.
    """
    control = _control()
    p = _plant_arrays(plant, friction)
    A, B = jacobians(p, state, force)
    outputs = tuple(outputs)
    bad = [o for o in outputs if o not in STATE_NAMES]
    if bad or not outputs:
        raise InputError(f"linearize: outputs {list(outputs)!r} must be among "
                         f"{list(STATE_NAMES)}")
    C = np.zeros((len(outputs), 4))
    for r, o in enumerate(outputs):
        C[r, STATE_NAMES.index(o)] = 1.0
    return control.ss(A, B, C, np.zeros((len(outputs), 1)), states=list(STATE_NAMES),
                      inputs=["F"], outputs=list(outputs), name=name)


def as_nlsys(plant=None, friction=None, *, outputs=STATE_NAMES, name: str = "crane"):
    """The nonlinear crane of eqs. (1)-(3) as a ``control.NonlinearIOSystem``.

    The update function calls the plant kernel, so simulating it with
    ``control.input_output_response`` solves the same ODE as antiswing's continuous mode.

    Parameters
    ----------
    plant, friction : as in :func:`linearize`.
    outputs : sequence of str
        Output channels (states), default all four.
    name : str
        System name.
    """
    control = _control()
    p = _plant_arrays(plant, friction)
    outputs = tuple(outputs)
    bad = [o for o in outputs if o not in STATE_NAMES]
    if bad or not outputs:
        raise InputError(f"as_nlsys: outputs {list(outputs)!r} must be among "
                         f"{list(STATE_NAMES)}")
    idx = [STATE_NAMES.index(o) for o in outputs]

    def updfcn(t, x, u, params):
        return derivative(x, float(np.asarray(u).ravel()[0]), p)

    def outfcn(t, x, u, params):
        return np.asarray(x)[idx]

    return control.nlsys(updfcn, outfcn, states=list(STATE_NAMES), inputs=["F"],
                         outputs=list(outputs), name=name)
