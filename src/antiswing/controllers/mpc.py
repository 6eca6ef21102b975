"""Linear model predictive control with a hard rail bound, solved as a QP by OSQP (issue 13,
controller 3, the fast variant).

Model: the crane linearised about the hanging rest by differentiating the plant kernel
(:func:`antiswing.interop.jacobians`, nominal model, no friction), discretised exactly for a
zero-order hold of the MPC period ``Ts`` (matrix exponential).  Every ``Ts`` the controller
solves, for the error ``e = [x - x_f, xdot, theta, thetadot]``::

    min  sum_k e_k' Q e_k + R u_k^2 + e_N' P e_N      (P from the discrete Riccati equation)
    s.t. e_{k+1} = A e_k + B u_k,  e_0 = measured,
         |x_k| <= chi - rail_margin (hard),  |u_k| <= F_max,
         |theta_k| <= theta_max + s_k, s_k >= 0, with + swing_penalty * sum s_k in the cost

(condensed to the N inputs, warm-started; only the linear term and the bounds change
with ``e_0``) and holds
``u_0`` until the next solve.  The default weights are the paper's LQR weights of (45)
(Q = diag(10, 20, 150, 0), R = 0.15), so the MPC is the LQR law of the comparator with the
rail as a hard constraint instead of the term ``-phi(x) e_x``.

When OSQP fails (infeasible, iteration or time limit ``time_limit``), the controller holds
the last feasible plan's next input (or 0 N before any plan) and counts a fallback
(telemetry ``mpc_fallback`` = 1 from then until the next successful solve).

On the hoisting crane (:func:`antiswing.hoist_run.simulate_hoist`) the loop hands the
controller the hoist encoder's reading before each call (:meth:`set_rope_length`); at a
solve where it differs from the rope length the prediction model was built at by more than
``rope_tolerance``, the model is re-linearised at the measured length (the same
:func:`antiswing.interop.jacobians`, discretisation, Riccati terminal weight and condensing
as at construction) and OSQP is set up again, warm-started from the last solution.  With
``measured_rope = false``, or on the fixed rope (where nothing calls the hook), the
prediction model stays the nominal one.

State: this is a stateful sampled controller (the plan, the held input and the solve
statistics are public attributes, restored by :meth:`reset`); the engine calls ``law`` once
per control period in time order, which is all it needs.  Not for continuous mode.
"""

from __future__ import annotations

import math
import time as _time

import numpy as np
from pydantic import Field

from ..errors import InputError
from ..params import Frozen, ModelParams, RailParams, build
from .base import Controller


class MPCProblem(Frozen):
    """What both MPCs share (:class:`MPCGains`, :class:`~.nmpc.NMPCGains`): the period,
    the weights of the same cost, the bounds and the soft swing bound's penalty, so the
    two differ only in their prediction models and solvers."""

    sample_period: float = Field(0.05, gt=0, le=1, description="MPC period Ts [s]")
    q: tuple[float, float, float, float] = Field(
        (10.0, 20.0, 150.0, 0.0), description="diagonal of Q for [e_x, xdot, theta, thetadot]")
    r: float = Field(0.15, gt=0, description="R [1/N^2]")
    force_limit: float = Field(30.0, gt=0, description="|u| <= F_max [N]")
    rail_margin: float = Field(0.0005, ge=0, description="|x| <= chi - margin [m]")
    max_swing_deg: float = Field(10.0, gt=0, lt=90, description="soft |theta| bound [deg]")
    swing_penalty: float = Field(100.0, gt=0, description="L1 weight of the swing slack [1/rad]")
    measured_rope: bool = Field(True, description="on the hoisting crane, predict with the "
                                "measured rope length (else the nominal model's)")


class MPCGains(MPCProblem):
    """Parameters of :class:`LinearMPCController`."""

    horizon: int = Field(30, ge=2, le=2000, description="prediction steps N")
    time_limit: float = Field(0.0, ge=0, description="OSQP time limit [s]; 0: none")
    rope_tolerance: float = Field(0.002, ge=0, le=1, description="rebuild the prediction "
                                  "model when the measured rope differs from the one it was "
                                  "built at by more than this [m]")


def take_plan(ctrl, plan) -> None:
    """Both MPCs' rule after a solve: a plan (the ``N`` inputs of a successful solve) is
    taken and its first input held; ``None`` (a failed or cut-short solve) is a fallback:
    the last feasible plan's next input is held (0 N before any plan, or once it is used
    up), and the fallback is flagged and counted.  ``ctrl`` holds ``plan``, ``plan_age``,
    ``held``, ``fallback``, ``fallbacks`` and the horizon ``_N``."""
    if plan is not None:
        ctrl.plan = plan
        ctrl.plan_age = 0
        ctrl.held = float(plan[0])
        ctrl.fallback = False
        return
    ctrl.fallbacks += 1
    ctrl.fallback = True
    ctrl.plan_age += 1
    if ctrl.plan is not None and ctrl.plan_age < ctrl._N:
        ctrl.held = float(ctrl.plan[ctrl.plan_age])
    else:
        ctrl.held = 0.0


def discretize(A: np.ndarray, B: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation: ``expm([[A, B], [0, 0]] Ts)``."""
    from scipy.linalg import expm

    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    E = expm(M * Ts)
    return E[:n, :n], E[:n, n:]


class LinearMPCController(Controller):
    """Linear MPC with hard rail, swing and force bounds (see the module docstring).

    Parameters
    ----------
    model : ModelParams
        Nominal crane for the prediction model.
    rail : RailParams
        ``chi`` and the target.
    sample_period : float
        MPC period Ts [s]; the input is held between solves.
    horizon : int
        Prediction steps N.
    q : 4 floats
        Diagonal of Q.
    r : float
        R.
    force_limit, rail_margin, max_swing_deg : float
        Bounds [N, m, deg]; the swing bound is soft (exact L1 penalty ``swing_penalty``).
    time_limit : float
        OSQP time limit per solve [s] (0: none).
    measured_rope : bool
        Use the rope length the hoist measures (:meth:`set_rope_length`) for the prediction.
    rope_tolerance : float
        Rebuild the prediction model when the measured rope moved more than this [m].
    """

    name = "mpc"
    telemetry_names = ("mpc_fallback",)
    telemetry_units = ("",)

    def __init__(self, model: ModelParams | None = None, rail: RailParams | None = None, *,
                 sample_period: float = 0.05, horizon: int = 30,
                 q=(10.0, 20.0, 150.0, 0.0), r: float = 0.15, force_limit: float = 30.0,
                 rail_margin: float = 0.0005, max_swing_deg: float = 10.0,
                 swing_penalty: float = 100.0, time_limit: float = 0.0,
                 measured_rope: bool = True, rope_tolerance: float = 0.002) -> None:
        try:
            import osqp
        except ModuleNotFoundError:
            raise InputError("the MPC needs OSQP: pip install 'antiswing[plan]'") from None

        self.model = model if model is not None else ModelParams()
        self.rail = rail if rail is not None else RailParams()
        self.gains = g = build(MPCGains, dict(
            sample_period=sample_period, horizon=horizon, q=tuple(q), r=r,
            force_limit=force_limit, rail_margin=rail_margin, max_swing_deg=max_swing_deg,
            swing_penalty=swing_penalty, time_limit=time_limit, measured_rope=measured_rope,
            rope_tolerance=rope_tolerance), "controller.mpc")
        self.name = f"mpc@{1.0 / g.sample_period:g}Hz"
        self._osqp = osqp
        self._build(self.model)
        # a fixed adaptive-rho interval: OSQP's default interval depends on the measured
        # setup time, which would make the result depend on the machine's load
        self._settings = dict(verbose=False, eps_abs=1e-6, eps_rel=1e-6, max_iter=20000,
                              polishing=False, warm_starting=True, adaptive_rho_interval=25)
        if g.time_limit > 0:
            self._settings["time_limit"] = g.time_limit
        super().__init__()

    def _build(self, model: ModelParams) -> None:
        """The condensed QP's matrices for the prediction model linearised on ``model``
        (its rope length ``model.rope_length`` is the one the model is built at)."""
        import scipy.sparse as sp
        from scipy.linalg import solve_discrete_are

        from ..interop import jacobians
        from .cbf import pack_nominal

        g = self.gains
        self._l_built = float(model.rope_length)
        Ac, Bc = jacobians(pack_nominal(model))
        A, B = discretize(Ac, Bc, g.sample_period)
        Q = np.diag(g.q)
        R = np.array([[g.r]])
        P = solve_discrete_are(A, B, Q, R)
        N = g.horizon
        self._N = N
        # condensed form: e = Phi e_0 + Gamma u over the horizon (4N rows), so the QP has
        # only the N inputs as variables (OSQP needs ~50 iterations here, against ~900 for
        # the sparse form with the states as variables; both tried)
        Phi = np.zeros((4 * N, 4))
        Gam = np.zeros((4 * N, N))
        Ak = np.eye(4)
        powers = []
        for k in range(N):
            powers.append(Ak)  # A^k
            Ak = A @ Ak
            Phi[4 * k:4 * k + 4] = Ak  # A^(k+1)
        AkB = [(Ak_ @ B)[:, 0] for Ak_ in powers]  # A^i B, each product once
        for k in range(N):
            for j in range(k + 1):
                Gam[4 * k:4 * k + 4, j] = AkB[k - j]
        Qb = np.kron(np.eye(N), Q)
        Qb[-4:, -4:] = P
        H = Gam.T @ Qb @ Gam + g.r * np.eye(N)
        H = 0.5 * (H + H.T)
        self._F = Phi.T @ Qb @ Gam  # q = F' e_0
        Sx = np.zeros((N, 4 * N))  # picks x of every predicted state
        St = np.zeros((N, 4 * N))  # and theta
        for k in range(N):
            Sx[k, 4 * k] = 1.0
            St[k, 4 * k + 2] = 1.0
        # variables [u (N), s (N)]: s >= 0 softens the swing bound (exact L1 penalty), so a
        # swing beyond it (a kick, or braking hard) never makes the QP infeasible; the rail
        # stays hard
        self._SPhi = np.vstack([Sx @ Phi, St @ Phi, St @ Phi])
        lim = self.rail.limit - g.rail_margin
        xf = self.rail.target
        th = math.radians(g.max_swing_deg)
        inf = np.inf
        self._lo = np.concatenate([np.full(N, -lim - xf), np.full(N, -inf), np.full(N, -th),
                                   np.full(N, -g.force_limit), np.zeros(N)])
        self._hi = np.concatenate([np.full(N, lim - xf), np.full(N, th), np.full(N, inf),
                                   np.full(N, g.force_limit), np.full(N, inf)])
        I, Z = np.eye(N), np.zeros((N, N))
        self._Acon = sp.csc_matrix(np.block([[Sx @ Gam, Z], [St @ Gam, -I], [St @ Gam, I],
                                             [I, Z], [Z, I]]))
        self._P = sp.csc_matrix(np.triu(np.block([[H, Z], [Z, 1e-6 * I]])))
        self._q_slack = np.full(N, g.swing_penalty)
        self._n_var = 2 * N
        self.A, self.B = A, B

    def set_rope_length(self, l: float) -> None:
        """The hoist's measured rope length l [m] (the hoisting crane's loop calls this
        before each call of :meth:`law`); used at the next solve when ``measured_rope``."""
        self.rope_measured = float(l)

    @property
    def supports_continuous(self) -> bool:
        return False

    def initial_internal(self) -> np.ndarray:
        """No ODE state; the engine calls this at the start of every run, so a run always
        starts with no plan, no held input and fresh statistics (as after :meth:`reset`)."""
        self._reset_plan()
        return np.zeros(0)

    def _reset_plan(self) -> None:
        if self._l_built != self.model.rope_length:
            self._build(self.model)  # the last run rebuilt it at a measured rope
        self.solver = self._osqp.OSQP()
        self.solver.setup(P=self._P, q=np.zeros(self._n_var), A=self._Acon, l=self._lo.copy(),
                          u=self._hi.copy(), **self._settings)
        self.rope_measured = None  # the hoist's last reading [m] (None: no hoist)
        self.rebuilds = 0  # prediction models rebuilt at a measured rope this run
        self._last_x = None
        self.plan = None  # the last feasible input sequence [N]
        self.plan_age = 0
        self.held = 0.0
        self.next_solve = -math.inf
        self.fallback = False
        self.solve_times: list[float] = []
        self.fallbacks = 0

    def _follow_rope(self) -> None:
        """Rebuild the prediction model (and set OSQP up again, warm-started from the last
        solution) when the measured rope moved more than ``rope_tolerance``."""
        l = self.rope_measured
        if (l is None or not self.gains.measured_rope
                or abs(l - self._l_built) <= self.gains.rope_tolerance):
            return
        self._build(self.model.model_copy(update={"rope_length": l}))
        self.solver = self._osqp.OSQP()
        self.solver.setup(P=self._P, q=np.zeros(self._n_var), A=self._Acon, l=self._lo.copy(),
                          u=self._hi.copy(), **self._settings)
        if self._last_x is not None:
            self.solver.warm_start(x=self._last_x)
        self.rebuilds += 1

    def _solve(self, e0: np.ndarray) -> None:
        t_build = _time.perf_counter()
        self._follow_rope()
        t_build = _time.perf_counter() - t_build
        off = np.concatenate([self._SPhi @ e0, np.zeros(2 * self._N)])
        self.solver.update(q=np.concatenate([self._F.T @ e0, self._q_slack]),
                           l=self._lo - off, u=self._hi - off)
        t0 = _time.perf_counter()
        res = self.solver.solve(raise_error=False)
        # the solve time includes a rebuild of the prediction model at this solve
        self.solve_times.append(_time.perf_counter() - t0 + t_build)
        ok = res.info.status in ("solved", "solved inaccurate") and res.x is not None \
            and np.all(np.isfinite(res.x))
        if ok and self.rope_measured is not None:
            self._last_x = np.array(res.x)
        take_plan(self, np.array(res.x[:self._N]) if ok else None)

    def law(self, t, state, internal):
        if t >= self.next_solve - 1e-9 * self.gains.sample_period:
            e0 = np.array([state[0] - self.rail.target, state[1], state[2], state[3]])
            self._solve(e0)
            self.next_solve = (t if self.next_solve == -math.inf else self.next_solve) \
                + self.gains.sample_period
        return self.held, np.zeros(0)

    def telemetry(self, t, state, internal, plant):
        return np.array([1.0 if self.fallback else 0.0])

    def solve_time_stats(self) -> dict[str, float]:
        """Median, p99 and worst solve time [s] since the last reset."""
        s = np.array(self.solve_times)
        if s.size == 0:
            return {"n": 0, "median": math.nan, "p99": math.nan, "max": math.nan}
        return {"n": int(s.size), "median": float(np.median(s)),
                "p99": float(np.quantile(s, 0.99)), "max": float(s.max())}
