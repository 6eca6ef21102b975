"""Minimum-time point-to-point trajectory of the crane under state and input constraints,
and the controller that tracks it (issue 13, controller 2).

After Zhang, Fang & Sun, "Minimum-time trajectory planning for underactuated overhead crane
systems with state and control constraints", IEEE Trans. Ind. Electron. 61(12):6915, 2014:
swing, trolley velocity, acceleration and jerk bounds, plus (here) the rail and the force
limit, solved as an optimal control problem with free final time.  It is the performance
limit the feedback laws are measured against.

Formulation (direct multiple shooting, CasADi + IPOPT):

* states ``[x, xdot, theta, thetadot, F]`` [m, m/s, rad, rad/s, N]; the control is the force
  rate ``Fdot`` [N/s], constant on each of ``n_intervals`` intervals of length ``t_f / N``;
  each interval is integrated by ``rk4_steps`` RK4 steps;
* dynamics: eqs. (27)-(28) of the *nominal* model (no friction), built from the same source
  as the compiled kernel (:func:`antiswing.dynamics.equations_of_motion`'s ``py_func`` on
  CasADi symbols): there is no second copy of the physics;
* constraints at every node: ``|x| <= chi - rail_margin``, ``|xdot| <= v_max``,
  ``|xddot| <= a_max``, ``|xddot'| <= j_max`` (the jerk, by automatic differentiation of
  (28) along the flow), ``|theta| <= theta_max``, ``|F| <= F_max``; rest to rest at both
  ends (F = 0 there);
* objective: ``t_f``, plus ``1e-8 * mean(Fdot^2) * t_f`` so that IPOPT meets a unique,
  smooth optimum (the minimum time changes by far less than the solver tolerance).

Between the nodes the bounds hold only approximately; ``tests/test_planning.py`` resimulates
the plan with an independent integrator and bounds the excess.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydantic import Field

from .controllers.base import Controller
from .dynamics import equations_of_motion, plant_constants
from .errors import InputError
from .params import Frozen, ModelParams, RailParams, build


def _casadi():
    try:
        import casadi
    except ModuleNotFoundError:
        raise InputError("the trajectory planner needs CasADi: pip install 'antiswing[plan]'"
                         ) from None
    return casadi


class PlanBounds(Frozen):
    """Bounds of the minimum-time problem (all > 0)."""

    max_velocity: float = Field(0.4, gt=0, description="|xdot| [m/s]")
    max_acceleration: float = Field(0.6, gt=0, description="|xddot| [m/s^2]")
    max_jerk: float = Field(6.0, gt=0, description="|xddot'| [m/s^3]")
    max_swing_deg: float = Field(2.0, gt=0, lt=90, description="|theta| [deg]")
    force_limit: float = Field(30.0, gt=0, description="|F| [N]")
    rail_margin: float = Field(0.001, ge=0, description="|x| <= chi - margin [m]")


@dataclass(frozen=True)
class Plan:
    """A solved minimum-time plan.

    Attributes
    ----------
    time : ndarray (N+1,)
        Node times [s]; ``time[-1]`` is the minimum move time.
    state : ndarray (N+1, 5)
        ``[x, xdot, theta, thetadot, F]`` at the nodes.
    force_rate : ndarray (N,)
        ``Fdot`` on each interval [N/s] (F is piecewise linear in time).
    bounds : PlanBounds
    status : str
        IPOPT's return status.
    """

    time: np.ndarray
    state: np.ndarray
    force_rate: np.ndarray
    bounds: PlanBounds
    status: str
    rk4_steps: int

    @property
    def move_time(self) -> float:
        return float(self.time[-1])

    def force(self, t):
        """Planned force [N] at ``t`` (piecewise linear; 0 outside the move)."""
        return np.interp(t, self.time, self.state[:, 4], left=0.0, right=0.0)

    def reference(self, t):
        """Planned ``(x, xdot)`` at ``t`` (interpolated between nodes; held at the ends)."""
        return (np.interp(t, self.time, self.state[:, 0]),
                np.interp(t, self.time, self.state[:, 1], left=0.0, right=0.0))


def symbolic_rhs(model: ModelParams):
    """CasADi function ``f(y[5], Fdot) -> ydot`` of the nominal crane with its force as a
    state, and ``acc(y) -> xddot``: from the kernel's own arithmetic."""
    ca = _casadi()
    from .params import FrictionParams, PlantParams, pack_plant

    c = plant_constants.py_func(pack_plant(
        PlantParams(trolley_mass=model.trolley_mass, payload_mass=model.payload_mass,
                    rope_length=model.rope_length, gravity=model.gravity,
                    pivot_damping=model.pivot_damping),
        FrictionParams(static=0.0, quadratic=0.0, smoothing=model.smoothing)))
    y = ca.SX.sym("y", 5)
    u = ca.SX.sym("Fdot")
    xdd, thdd = equations_of_motion.py_func(y[4], ca.sin(y[2]), ca.cos(y[2]), y[3], 0.0, c)
    ydot = ca.vertcat(y[1], xdd, y[3], thdd, u)
    jerk = ca.jtimes(xdd, y, ydot)  # d xddot / dt along the flow
    return (ca.Function("f", [y, u], [ydot]), ca.Function("acc", [y], [xdd]),
            ca.Function("jerk", [y, u], [jerk]))


def plan_minimum_time(model: ModelParams | None = None, rail: RailParams | None = None,
                      bounds: PlanBounds | dict | None = None, *, n_intervals: int = 80,
                      rk4_steps: int = 4, start: float | None = None,
                      target: float | None = None, max_iter: int = 3000) -> Plan:
    """Solve the minimum-time move from ``start`` to ``target`` (default the rail's).

    Parameters
    ----------
    model : ModelParams
        Nominal crane.
    rail : RailParams
        ``chi`` and the default start and target.
    bounds : PlanBounds or dict
        The constraints.
    n_intervals : int
        Shooting intervals N (10..1000).
    rk4_steps : int
        RK4 steps per interval (1..50).
    max_iter : int
        IPOPT iteration cap.

    Raises
    ------
    InputError
        Bad arguments, or IPOPT found no feasible plan (the message says its status).
    """
    ca = _casadi()
    model = model or ModelParams()
    rail = rail or RailParams()
    if bounds is None:
        bounds = PlanBounds()
    elif isinstance(bounds, dict):
        bounds = build(PlanBounds, bounds, "plan")
    if not (10 <= int(n_intervals) <= 1000):
        raise InputError(f"plan: n_intervals = {n_intervals!r} must be in 10..1000")
    if not (1 <= int(rk4_steps) <= 50):
        raise InputError(f"plan: rk4_steps = {rk4_steps!r} must be in 1..50")
    x0 = rail.start if start is None else float(start)
    xf = rail.target if target is None else float(target)
    lim = rail.limit - bounds.rail_margin
    for nm, v in (("start", x0), ("target", xf)):
        if not abs(v) <= lim:
            raise InputError(f"plan: {nm} = {v!r} is outside |x| <= chi - rail_margin = {lim}")
    N, S = int(n_intervals), int(rk4_steps)
    f, acc, jerk = symbolic_rhs(model)
    th_max = math.radians(bounds.max_swing_deg)

    # one shooting interval as a CasADi function of (y_k, Fdot_k, t_f): a compact graph
    ys, us, ts = ca.SX.sym("y", 5), ca.SX.sym("u"), ca.SX.sym("tf")
    h = ts / N / S
    y = ys
    for _ in range(S):  # RK4 with Fdot held on the interval
        k1 = f(y, us)
        k2 = f(y + 0.5 * h * k1, us)
        k3 = f(y + 0.5 * h * k2, us)
        k4 = f(y + h * k3, us)
        y = y + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    step = ca.Function("step", [ys, us, ts], [y]).map(N)
    acc_all = acc.map(N + 1)
    jerk_all = jerk.map(N)

    opti = ca.Opti()
    Y = opti.variable(5, N + 1)
    U = opti.variable(1, N)
    tf = opti.variable()
    opti.subject_to(Y[:, 1:] == step(Y[:, :N], U, ca.repmat(tf, 1, N)))
    opti.subject_to(Y[:, 0] == ca.DM([x0, 0.0, 0.0, 0.0, 0.0]))
    opti.subject_to(Y[:, N] == ca.DM([xf, 0.0, 0.0, 0.0, 0.0]))
    opti.subject_to(opti.bounded(-lim, Y[0, :], lim))
    opti.subject_to(opti.bounded(-bounds.max_velocity, Y[1, :], bounds.max_velocity))
    opti.subject_to(opti.bounded(-th_max, Y[2, :], th_max))
    opti.subject_to(opti.bounded(-bounds.force_limit, Y[4, :], bounds.force_limit))
    opti.subject_to(opti.bounded(-bounds.max_acceleration, acc_all(Y),
                                 bounds.max_acceleration))
    # the jerk jumps at the nodes with Fdot: bound it at both ends of every interval
    opti.subject_to(opti.bounded(-bounds.max_jerk, jerk_all(Y[:, :N], U), bounds.max_jerk))
    opti.subject_to(opti.bounded(-bounds.max_jerk, jerk_all(Y[:, 1:], U), bounds.max_jerk))
    opti.subject_to(opti.bounded(0.05, tf, 600.0))
    opti.minimize(tf + 1e-8 * ca.sumsqr(U) / N * tf)
    # initial guess: a constant-velocity move at half the velocity bound
    dist = abs(xf - x0)
    t_guess = max(dist / (0.5 * bounds.max_velocity), 0.5)
    opti.set_initial(tf, t_guess)
    s = np.linspace(0.0, 1.0, N + 1)
    opti.set_initial(Y[0, :], x0 + (xf - x0) * (3 * s ** 2 - 2 * s ** 3))
    opti.solver("ipopt", {"print_time": False},
                {"print_level": 0, "max_iter": int(max_iter), "tol": 1e-10,
                 "acceptable_tol": 1e-8, "sb": "yes"})
    try:
        sol = opti.solve()
        status = sol.stats()["return_status"]
    except RuntimeError:
        status = opti.stats().get("return_status", "failed")
        raise InputError(f"plan: no feasible minimum-time plan (IPOPT: {status}); loosen "
                         f"the bounds or raise n_intervals") from None
    T = float(sol.value(tf))
    return Plan(time=np.linspace(0.0, T, N + 1), state=np.array(sol.value(Y)).T,
                force_rate=np.atleast_1d(np.array(sol.value(U), dtype=float)).ravel(),
                bounds=bounds, status=str(status), rk4_steps=S)


class TrackerGains(Frozen):
    """Gains of :class:`PlannedTrajectoryController`."""

    k_p: float = Field(1800.0, gt=0, description="position gain [N/m]")
    k_d: float = Field(216.0, ge=0, description="velocity gain [N s/m]")


class PlannedTrajectoryController(Controller):
    """Tracks a :class:`Plan`: ``F = F_plan(t) + k_p (x_plan - x) + k_d (xdot_plan - xdot)``.

    Parameters
    ----------
    plan : Plan
        From :func:`plan_minimum_time`.
    k_p, k_d : float
        Tracking gains [N/m, N s/m].
    """

    name = "planner"
    telemetry_names = ("reference", "planned_force")
    telemetry_units = ("m", "N")

    def __init__(self, plan: Plan, *, k_p: float = 1800.0, k_d: float = 216.0) -> None:
        if not isinstance(plan, Plan):
            raise InputError(f"planner: plan must be a Plan, got {type(plan).__name__}")
        self.plan = plan
        self.gains = build(TrackerGains, dict(k_p=k_p, k_d=k_d), "controller.planner")
        super().__init__()

    def law(self, t, state, internal):
        r, rd = self.plan.reference(t)
        F = (float(self.plan.force(t)) + self.gains.k_p * (float(r) - state[0])
             + self.gains.k_d * (float(rd) - state[1]))
        return F, np.zeros(0)

    def telemetry(self, t, state, internal, plant):
        return np.array([float(self.plan.reference(t)[0]), float(self.plan.force(t))])
