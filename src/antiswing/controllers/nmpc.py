"""Nonlinear model predictive control with a hard rail bound, solved by IPOPT through CasADi
(issue 13, controller 3, the nonlinear variant; the linear one is :mod:`.mpc`).

Model: the nominal crane of eqs. (27)-(28), no friction (the model the linear MPC
linearises), built on CasADi symbols from the compiled kernel's own arithmetic
(:func:`antiswing.dynamics.equations_of_motion`'s ``py_func``, as the planner does): there
is no second copy of the physics.  ``tests/test_nmpc.py`` pins the symbolic model to
:func:`antiswing.dynamics.accelerations` at random states.  On the hoisting crane the rope
is a state of the prediction, moving at the encoder's rate (``rope_rate``; with l'' = 0
the rope adds ``-2 l' theta' / l`` to (27): :func:`symbolic_accelerations`).

Every ``Ts`` the controller solves, by direct multiple shooting (the input held on each of
the ``N`` shooting intervals of length ``Ts``, each integrated by ``rk4_steps`` RK4 steps)::

    min  sum_{k=1}^{N-1} e_k' Q e_k + e_N' P e_N + R sum_k u_k^2 + swing_penalty sum_k s_k
    s.t. y_{k+1} = RK4(y_k, u_k),  y_0 = measured,
         |x_k| <= chi - rail_margin (hard, k = 1..N, and at the middle of every
                 interval: x(t_k + Ts/2) by RK4 from y_k),  |u_k| <= F_max,
         |theta_k| <= theta_max + s_k, s_k >= 0

with ``e = [x - x_f, xdot, theta, thetadot]`` and the same weights, terminal ``P`` (discrete
Riccati equation of the linearised model), soft swing bound and margins as the linear MPC,
so the two differ only in the prediction model, the solver and the middle rail points.
Why the middle points: between two points ``dt`` apart the trolley can exceed both by
``|xddot|_max dt^2 / 8``, 1.4 mm over a 50 ms interval at exp1's 30 N (about
4.6 m/s^2 with the swing's pull), more than the 0.5 mm margin, and a counterexample search
found starts that came within 0.09 mm of chi with the nodes alone; with the middle points
the bound is 0.36 mm, inside the margin (on the nominal model, while the solves
succeed; ``bench/search_nmpc_rail.py`` found no counterexample in 80 starts).  IPOPT is
warm-started from the previous solution shifted by one interval (primal and multipliers),
and the input ``u_0`` is held until the next solve.

When IPOPT fails (infeasible, restoration failure, the iteration cap ``max_iter`` or the
wall-time limit ``time_limit``), the controller holds the last feasible plan's next input
(or 0 N before any plan, or once the plan is used up) and counts a fallback (telemetry
``mpc_fallback`` = 1 from then until the next successful solve): the linear MPC's rule.
The next solve after a failure is warm-started from that last feasible plan, shifted.
From a start that no force within ``force_limit`` can keep on the rail there is never a
plan, so the trolley coasts at 0 N into the hard stop: the MPC alone promises nothing
there (that is what a safety layer is for).

State: a stateful sampled controller (plan, held input, solve statistics are public and
restored by :meth:`initial_internal`, which the engine calls at the start of every run).
Not for continuous mode.  ``time_limit`` > 0 makes the result depend on the machine's load
(a solve cut short falls back); the default 0 leaves only the iteration cap, and a run is
then bit-for-bit repeatable.
"""

from __future__ import annotations

import math
import time as _time

import numpy as np
from pydantic import Field

from ..errors import InputError
from ..params import ModelParams, RailParams, build
from .base import Controller
from .mpc import MPCProblem, take_plan

#: IPOPT statuses after which the solution is a plan (CasADi's ``stats()['return_status']``).
SOLVED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


def _casadi():
    try:
        import casadi
    except ImportError:
        raise InputError("the nonlinear MPC (nmpc) needs CasADi: pip install "
                         "'antiswing[plan]'") from None
    return casadi


class NMPCGains(MPCProblem):
    """Parameters of :class:`NonlinearMPCController` (``[controller.nmpc]``); the shared
    ones are :class:`~.mpc.MPCProblem`'s (on the hoisting crane ``measured_rope`` sets the
    NLP's rope parameter)."""

    horizon: int = Field(30, ge=2, le=500, description="shooting intervals N")
    rk4_steps: int = Field(1, ge=1, le=20, description="RK4 steps per shooting interval")
    max_iter: int = Field(100, ge=1, le=10000, description="IPOPT iteration cap per solve")
    time_limit: float = Field(0.0, ge=0, description="IPOPT wall-time limit [s]; 0: none")
    rope_rate: bool = Field(True, description="on the hoisting crane, predict the rope as a "
                            "state moving at its measured rate (with measured_rope)")


def symbolic_accelerations(model: ModelParams, rope_symbol=None, rate_symbol=None):
    """CasADi function ``acc(y[4], F) -> [xddot, thetaddot]`` of the nominal crane (no
    friction), from the kernel's arithmetic (:func:`~antiswing.dynamics.equations_of_motion`
    ``.py_func`` and :func:`~antiswing.dynamics.plant_constants` on
    :func:`~antiswing.controllers.cbf.pack_nominal`).

    With ``rope_symbol`` (a CasADi SX scalar) the rope length is that symbol instead of
    the model's, and the function is ``acc(y[4], F, l)``: one NLP serves every rope length
    (the hoisting crane's measured one).

    With ``rate_symbol`` too, the rope is paid out at that rate v = l' [m/s] with l'' = 0
    (a rope moving at a constant speed), and the function is ``acc(y[4], F, l, v)``.
    Eliminating thetaddot from (H1) with (H3) (docs/HOISTING.md) at l'' = 0, the rope's
    rate terms cancel in xddot (``2 m l' c theta'`` enters (H1) and, through (H3)'s
    ``-2 m l l' theta'``, leaves it again), so xddot is the fixed plant's (28) at the
    current l, and thetaddot is (27) plus ``-2 l' theta' / l``.
    ``tests/test_hoist_python.py`` pins this to the hoisting plant's own kernel
    (:func:`antiswing.hoist.hoist_accelerations_c` under the hoist force that makes
    l'' = 0)."""
    ca = _casadi()
    from ..dynamics import equations_of_motion, plant_constants
    from ..params import P_l
    from .cbf import pack_nominal

    p = list(pack_nominal(model))
    if rope_symbol is not None:
        p[P_l] = rope_symbol
    c = plant_constants.py_func(p)
    y = ca.SX.sym("y", 4)
    F = ca.SX.sym("F")
    # f_r = 0: the nominal model has no friction (f_r0 = k_r = 0 make (3) vanish exactly)
    xdd, thdd = equations_of_motion.py_func(F, ca.sin(y[2]), ca.cos(y[2]), y[3], 0.0, c)
    if rope_symbol is None:
        return ca.Function("acc", [y, F], [ca.vertcat(xdd, thdd)])
    if rate_symbol is None:
        return ca.Function("acc", [y, F, rope_symbol], [ca.vertcat(xdd, thdd)])
    thdd = thdd - 2.0 * rate_symbol * y[3] * c[5]  # (H3)'s -2 m l l' theta' / (m l^2)
    return ca.Function("acc", [y, F, rope_symbol, rate_symbol], [ca.vertcat(xdd, thdd)])


class NonlinearMPCController(Controller):
    """Nonlinear MPC with hard rail and force bounds and a soft swing bound (see the module
    docstring).

    Parameters
    ----------
    model : ModelParams
        Nominal crane for the prediction model.
    rail : RailParams
        ``chi`` and the target.
    sample_period : float
        MPC period Ts [s]; the input is held between solves.
    horizon : int
        Shooting intervals N (the horizon is ``N Ts``).
    rk4_steps : int
        RK4 steps per shooting interval.  One step of 50 ms is enough: against 50 steps of
        1 ms it errs by at most 0.6 um in x per interval over |x| <= 0.3 m, |xdot| <= 1 m/s,
        |theta| <= 0.3 rad, |F| <= 30 N on exp1's crane and one with l = 0.4 m, m = 3 kg
        (2,000 random states each), far below the 0.5 mm rail margin over the 30
        intervals; two steps made IPOPT's Hessian evaluation 7x slower (1.5 against 0.2 ms
        per call, 4-5 calls per solve).
    q : 4 floats
        Diagonal of Q.
    r : float
        R [1/N^2].
    force_limit, rail_margin, max_swing_deg : float
        Bounds [N, m, deg]; the swing bound is soft (exact L1 penalty ``swing_penalty``).
    max_iter : int
        IPOPT iteration cap per solve (reaching it is a failure: fallback).
    time_limit : float
        IPOPT wall-time limit per solve [s] (0: none).
    measured_rope : bool
        On the hoisting crane, predict with the rope length the hoist measures
        (:meth:`set_rope_length`; the rope length is a parameter of the NLP, so nothing is
        rebuilt).  On the fixed rope nothing calls the hook: the model's rope.
    rope_rate : bool
        With ``measured_rope``: the rope is a state of the prediction, l(t_k + tau) =
        l_m + v tau with v the rate of the encoder's readings between the last two solves
        (l'' = 0 over the horizon; :func:`symbolic_accelerations` with the rate), instead
        of l held at l_m.  The first solve of a run, and every solve on the fixed rope,
        has v = 0.
    """

    name = "nmpc"
    telemetry_names = ("mpc_fallback",)
    telemetry_units = ("",)

    def __init__(self, model: ModelParams | None = None, rail: RailParams | None = None, *,
                 sample_period: float = 0.05, horizon: int = 30, rk4_steps: int = 1,
                 q=(10.0, 20.0, 150.0, 0.0), r: float = 0.15, force_limit: float = 30.0,
                 rail_margin: float = 0.0005, max_swing_deg: float = 10.0,
                 swing_penalty: float = 100.0, max_iter: int = 100,
                 time_limit: float = 0.0, measured_rope: bool = True,
                 rope_rate: bool = True) -> None:
        ca = _casadi()
        from scipy.linalg import solve_discrete_are

        from ..interop import jacobians
        from .cbf import pack_nominal
        from .mpc import discretize

        self.model = model if model is not None else ModelParams()
        self.rail = rail if rail is not None else RailParams()
        self.gains = g = build(NMPCGains, dict(
            sample_period=sample_period, horizon=horizon, rk4_steps=rk4_steps, q=tuple(q),
            r=r, force_limit=force_limit, rail_margin=rail_margin,
            max_swing_deg=max_swing_deg, swing_penalty=swing_penalty, max_iter=max_iter,
            time_limit=time_limit, measured_rope=measured_rope, rope_rate=rope_rate),
            "controller.nmpc")
        self.name = f"nmpc@{1.0 / g.sample_period:g}Hz"
        lim = self.rail.limit - g.rail_margin
        if not abs(self.rail.target) < lim:
            raise InputError(f"controller.nmpc.rail_margin = {g.rail_margin!r}: the target "
                             f"{self.rail.target!r} m must lie inside |x| < chi - margin = "
                             f"{lim!r} m")
        # terminal weight: the linear MPC's (Riccati of the linearised, ZOH-discretised model)
        Ac, Bc = jacobians(pack_nominal(self.model))
        A, B = discretize(Ac, Bc, g.sample_period)
        Q = np.diag(g.q)
        P = solve_discrete_are(A, B, Q, np.array([[g.r]]))
        N, S = g.horizon, g.rk4_steps
        self._N = N
        # the rope length and its rate are parameters of the NLP: the model's rope at rest,
        # or on the hoisting crane the measured ones (set_rope_length), with no rebuild
        rope, rate = ca.SX.sym("l"), ca.SX.sym("v")
        acc = symbolic_accelerations(self.model, rope, rate)

        # one shooting interval: S RK4 steps with the force held (the engine's integrator),
        # of the state [y, l] with l' = v (the rope a state of the prediction: l moves
        # with each stage's time, exactly as RK4 of the augmented system moves it)
        ys, us, ls = ca.SX.sym("y", 4), ca.SX.sym("u"), ca.SX.sym("l0")

        def rhs(y, length):
            a = acc(y, us, length, rate)
            return ca.vertcat(y[1], a[0], y[3], a[1])

        def rk4(y, duration, steps):
            h = duration / steps
            length = ls
            for _ in range(steps):
                k1 = rhs(y, length)
                k2 = rhs(y + 0.5 * h * k1, length + 0.5 * h * rate)
                k3 = rhs(y + 0.5 * h * k2, length + 0.5 * h * rate)
                k4 = rhs(y + h * k3, length + h * rate)
                y = y + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
                length = length + h * rate
            return y

        step = ca.Function("step", [ys, us, ls, rate], [rk4(ys, g.sample_period, S)])
        # x at the middle of the interval: with the rail bound there as well as at the
        # nodes, x between two of these points (h/2 apart) exceeds both by at most
        # |xddot|_max (Ts/2)^2 / 8 (0.36 mm at 4.6 m/s^2, 20 Hz): inside the margin
        mid = ca.Function("mid", [ys, us, ls, rate], [rk4(ys, 0.5 * g.sample_period,
                                                           max(1, (S + 1) // 2))[0]])

        # variables w = [y_0 .. y_N (4 each), u_0 .. u_{N-1}, s_1 .. s_N]
        Y = ca.SX.sym("Y", 4, N + 1)
        U = ca.SX.sym("U", N)
        Sl = ca.SX.sym("S", N)
        xf = self.rail.target
        Qd, Pd = ca.DM(Q), ca.DM(P)
        cost = g.r * ca.sumsqr(U) + g.swing_penalty * ca.sum1(Sl)
        gaps = []
        x_mid = []
        for k in range(N):
            l_k = rope + (k * g.sample_period) * rate  # the rope at the interval's start
            gaps.append(Y[:, k + 1] - step(Y[:, k], U[k], l_k, rate))
            x_mid.append(mid(Y[:, k], U[k], l_k, rate))
            e = Y[:, k + 1] - ca.DM([xf, 0.0, 0.0, 0.0])
            W = Pd if k == N - 1 else Qd
            cost = cost + ca.mtimes([e.T, W, e])
        th = math.radians(g.max_swing_deg)
        theta = Y[2, 1:].T
        # constraints: shooting gaps (= 0), theta - s <= th, theta + s >= -th, then the
        # rail at the intervals' middles (the nodes' rail bound is on the variables)
        gcon = ca.vertcat(*gaps, theta - Sl, theta + Sl, *x_mid)
        self._lbg = np.concatenate([np.zeros(4 * N), np.full(N, -np.inf), np.full(N, -th),
                                    np.full(N, -lim)])
        self._ubg = np.concatenate([np.zeros(4 * N), np.full(N, th), np.full(N, np.inf),
                                    np.full(N, lim)])
        w = ca.vertcat(ca.vec(Y), U, Sl)
        n_y = 4 * (N + 1)
        self._n_y, self._n_w = n_y, n_y + 2 * N
        lbx = np.full(self._n_w, -np.inf)
        ubx = np.full(self._n_w, np.inf)
        lbx[4:n_y:4], ubx[4:n_y:4] = -lim, lim  # the rail on x_1 .. x_N (hard)
        lbx[n_y:n_y + N], ubx[n_y:n_y + N] = -g.force_limit, g.force_limit
        lbx[n_y + N:] = 0.0
        self._lbx, self._ubx = lbx, ubx
        opts = {"print_level": 0, "sb": "yes", "max_iter": int(g.max_iter), "tol": 1e-8,
                "acceptable_tol": 1e-6, "acceptable_iter": 5,
                # warm start from the shifted previous solution, multipliers included
                "warm_start_init_point": "yes", "warm_start_bound_push": 1e-6,
                "warm_start_mult_bound_push": 1e-6, "mu_init": 1e-3}
        if g.time_limit > 0:
            opts["max_wall_time"] = float(g.time_limit)
        self.solver = ca.nlpsol("nmpc", "ipopt", {"x": w, "f": cost, "g": gcon,
                                                  "p": ca.vertcat(rope, rate)},
                                {"ipopt": opts, "print_time": False, "error_on_fail": False})
        self.A, self.B, self.P = A, B, P
        super().__init__()

    @property
    def supports_continuous(self) -> bool:
        return False

    def initial_internal(self) -> np.ndarray:
        """No ODE state; the engine calls this at the start of every run, so a run always
        starts with no plan, no held input and fresh statistics."""
        self._reset_plan()
        return np.zeros(0)

    def _reset_plan(self) -> None:
        self.plan = None  # the last feasible input sequence [N]
        self.plan_age = 0
        self.held = 0.0
        self.next_solve = -math.inf
        self.fallback = False
        self.solve_times: list[float] = []
        self.iterations: list[int] = []
        self.statuses: list[str] = []
        self.fallbacks = 0
        self.rope_length = self.model.rope_length  # the prediction's rope [m]
        self.rope_rate = 0.0  # and its rate [m/s] (rope_rate: from the encoder's readings)
        self._rope_at_solve = None  # (t [s], l [m]) at the last solve
        self._w = None  # the last feasible solution (primal, multipliers) it was found at
        self._lam_x = None
        self._lam_g = None

    def _guess(self, y0: np.ndarray):
        """Initial point: the last feasible solution shifted by ``plan_age + 1`` intervals
        (last interval repeated), or the measured state held with zero input."""
        N, n_y = self._N, self._n_y
        if self._w is None:
            w = np.zeros(self._n_w)
            w[:n_y] = np.tile(y0, N + 1)
            return w, np.zeros(self._n_w), np.zeros(self._lbg.size)
        k = min(self.plan_age + 1, N)
        idx = np.minimum(np.arange(N + 1) + k, N)
        Yp = self._w[:n_y].reshape(N + 1, 4)[idx]
        Yp[0] = y0
        Up = self._w[n_y:n_y + N][np.minimum(np.arange(N) + k, N - 1)]
        Sp = self._w[n_y + N:][np.minimum(np.arange(N) + k, N - 1)]
        w = np.concatenate([Yp.ravel(), Up, Sp])

        def shift(v, width, rows):
            return v.reshape(rows, width)[np.minimum(np.arange(rows) + k, rows - 1)].ravel()

        lx = self._lam_x
        lam_x = np.concatenate([shift(lx[:n_y], 4, N + 1), shift(lx[n_y:n_y + N], 1, N),
                                shift(lx[n_y + N:], 1, N)])
        lam_x[:4] = 0.0  # y_0 is fixed by the measurement: its multiplier is new
        lg = self._lam_g
        # multipliers of the gaps, the two swing rows and the middle rail rows, shifted
        lam_g = np.concatenate([shift(lg[:4 * N], 4, N)]
                               + [shift(lg[r * N:(r + 1) * N], 1, N) for r in (4, 5, 6)])
        return w, lam_x, lam_g

    def _solve(self, y0: np.ndarray) -> None:
        """One MPC solve from the measured state ``y0`` = [x, xdot, theta, thetadot]."""
        y0 = np.asarray(y0, dtype=float)
        w0, lam_x0, lam_g0 = self._guess(y0)
        lbx, ubx = self._lbx.copy(), self._ubx.copy()
        lbx[:4] = ubx[:4] = y0
        t0 = _time.perf_counter()
        sol = self.solver(x0=w0, lbx=lbx, ubx=ubx, lbg=self._lbg, ubg=self._ubg,
                          lam_x0=lam_x0, lam_g0=lam_g0,
                          p=[self.rope_length, self.rope_rate])
        self.solve_times.append(_time.perf_counter() - t0)
        st = self.solver.stats()
        status = str(st.get("return_status", "unknown"))
        self.statuses.append(status)
        self.iterations.append(int(st.get("iter_count", -1)))
        w = np.array(sol["x"], dtype=float).ravel()
        ok = status in SOLVED and bool(np.all(np.isfinite(w)))
        if ok:
            self._w = w
            self._lam_x = np.array(sol["lam_x"], dtype=float).ravel()
            self._lam_g = np.array(sol["lam_g"], dtype=float).ravel()
        take_plan(self, w[self._n_y:self._n_y + self._N].copy() if ok else None)

    def set_rope_length(self, l: float) -> None:
        """The hoist encoder's rope length [m] (the hoisting loop calls this before each
        call of :meth:`law`): the next solve predicts with it (``measured_rope``).  The
        terminal weight stays the nominal rope's Riccati solution: it only shapes the cost
        beyond the horizon, and the rail bound is on the predicted states."""
        if self.gains.measured_rope:
            self.rope_length = float(l)

    def law(self, t, state, internal):
        if t >= self.next_solve - 1e-9 * self.gains.sample_period:
            g = self.gains
            if g.measured_rope and g.rope_rate:
                # the rope's rate: the encoder's readings at this solve and the last one
                last = self._rope_at_solve
                if last is not None and t > last[0]:
                    self.rope_rate = (self.rope_length - last[1]) / (t - last[0])
                self._rope_at_solve = (float(t), self.rope_length)
            self._solve(np.array([state[0], state[1], state[2], state[3]], dtype=float))
            self.next_solve = (t if self.next_solve == -math.inf else self.next_solve) \
                + self.gains.sample_period
        return self.held, np.zeros(0)

    def telemetry(self, t, state, internal, plant):
        return np.array([1.0 if self.fallback else 0.0])

    def solve_time_stats(self) -> dict[str, float]:
        """Median, p99 and worst solve time [s] since the last reset, and the median
        IPOPT iteration count."""
        s = np.array(self.solve_times)
        if s.size == 0:
            return {"n": 0, "median": math.nan, "p99": math.nan, "max": math.nan,
                    "iterations_median": math.nan}
        return {"n": int(s.size), "median": float(np.median(s)),
                "p99": float(np.quantile(s, 0.99)), "max": float(s.max()),
                "iterations_median": float(np.median(self.iterations))}
