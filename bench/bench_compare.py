"""antiswing against the tools a user would otherwise reach for, side by side, at matched
accuracy, on the paper's Experiment 1 closed loop (``exp1``, adaptive controller (11)-(12),
15 s), with the friction of exp1 (f_r0 = 4.4 N) and without it (f_r0 = 0).

What "matched accuracy" means here
----------------------------------
The sampled (digital, ZOH) loop and the continuous closed loop are *different systems*: a
1 kHz zero-order hold moves the trajectory by far more than 1e-6.  So there are two
comparisons, each against the reference of its own system:

**A. The continuous closed loop** (the paper's analysis; 10 states: x, xdot, theta,
thetadot and omega_hat).  Reference: scipy ``solve_ivp`` DOP853, rtol 1e-12, atol 1e-14,
with antiswing's compiled right-hand side, sampled on the 1 ms output grid.  Error of a
contestant: the largest absolute deviation of any of the four plant states [SI units] at
any of the 15001 grid points.  Every contestant is run at the loosest setting whose
error is at most ``--target`` (default 1e-6):

* DOP853 contestants at the loosest rtol (decades and half-decades, atol = rtol/100) that
  reaches the target, found with the compiled right-hand side, then checked on each:
  (1) antiswing continuous mode (``antiswing.simulate``, ``SimulationSettings(mode=
  'continuous')``, record=True: trajectory + telemetry + metrics; 11 states, the 11th the
  Lyapunov certificate integral, so its own rtol search); (2) scipy ``solve_ivp`` with a
  pure-Python right-hand side written from the paper (math module, eqs. 3, 27-28, 10-12),
  ``t_eval`` = the grid; (3) python-control ``nlsys`` + ``input_output_response`` with
  ``solve_ivp_method='DOP853'``, the same Python right-hand side; (4) scipy ``solve_ivp``
  with antiswing's compiled right-hand side (separates the cost of the right-hand side
  from that of the driver).
* (5) a compiled fixed-step RK4 of the continuous closed loop: a numba loop *here* that
  calls antiswing's compiled ``closed_loop_rhs`` (the adaptive law's loop) at every stage (the controller
  inside every stage, i.e. the continuous system; 4th order), at the largest step
  T_out/k reaching the target.
* (6) antiswing's sampled loop with control period h and 1 substep, as an emulation of
  (5): it holds the force over h (ZOH) and advances omega_hat by forward Euler, so it
  converges to the continuous loop only at first order in h; its error is measured at
  h = 1e-3, 1e-4, 1e-5 and the h that reaches the target is extrapolated (first order,
  checked on the three points) and timed, metrics only (a trajectory of 10^7 rows would
  not fit in memory).

**B. The sampled system** (what antiswing simulates by default: controller once per 1 ms,
ZOH, forward Euler for omega_hat, plant by RK4 with 1 substep).  Reference: the same
system with 64 RK4 substeps.  Every contestant implements exactly this system (so their
errors are the same RK4 discretisation error, far below 1e-6): (1) antiswing
(``simulate``, record=True); (2) a pure-Python loop written from the paper (RK4 by hand);
(3) antiswing with the law as a user ``Controller`` subclass in Python (the README says
"about 100x slower"); (4) python-control: a discrete-time ``nlsys`` (dt = T) whose
update is one period, ``input_output_response`` over the grid.

Wall times are medians over ``--repeats`` round-robin repeats after a warm-up call, all
contestants of a case interleaved (ratios side by side on a noisy machine).

Run: ``python bench/bench_compare.py [--target 1e-6] [--repeats 5] [--json out.json]``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
from numba import njit
from scipy.integrate import solve_ivp

import antiswing as asw
from antiswing import engine
from antiswing.params import pack_plant

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_single import machine_info, stats  # noqa: E402

T_OUT = 1e-3  # exp1's control period, also the output grid of every contestant
ATOL_RATIO = 1e-2
RK4_MAX_K = 256
RTOLS = (1e-5, 3e-6, 1e-6, 3e-7, 1e-7, 3e-8, 1e-8, 3e-9, 1e-9, 3e-10, 1e-10, 3e-11, 1e-11)


def load(f_r0: float):
    return asw.load_scenario("exp1", {"friction.static": f_r0})


# ---------------------------------------------------------------------------------------
# What a user would write: the model and the law in plain Python, from the paper.
# (Deliberately NOT antiswing's code: it is a contestant, and an independent check.)
# ---------------------------------------------------------------------------------------
class PaperModel:
    """Eqs. (3), (27)-(28) of the crane and (10)-(12) of the adaptive law, in Python."""

    def __init__(self, sc):
        pl, fr, rail, gains = sc.plant, sc.friction, sc.rail, sc.controller.adaptive
        self.M, self.m, self.l = pl.trolley_mass, pl.payload_mass, pl.rope_length
        self.g, self.d = pl.gravity, pl.pivot_damping
        self.fr0, self.kr, self.eps = fr.static, fr.quadratic, fr.smoothing
        self.eps_hat = sc.model_params.smoothing
        self.kp, self.kd, self.kth = gains.k_p, gains.k_d, gains.k_theta
        self.kappa, self.ke, self.gamma = gains.kappa, gains.k_e, gains.gamma
        self.chi, self.xf = rail.limit, rail.target
        self.y0 = [rail.start, 0.0, 0.0, 0.0, *gains.omega_hat0]

    def accel(self, xd, th, thd, F):
        M, m, l, g, d = self.M, self.m, self.l, self.g, self.d
        s, c = math.sin(th), math.cos(th)
        fr = self.fr0 * math.tanh(xd / self.eps) - self.kr * abs(xd) * xd  # (3)
        xdd = (F - fr + d / l * c * thd + m * l * thd * thd * s + m * g * s * c) / (M + m * s * s)
        thdd = -(c * xdd + g * s) / l - d * thd / (m * l * l)  # (27)
        return xdd, thdd

    def law(self, x, xd, th, thd, w):
        s, c = math.sin(th), math.cos(th)
        r = self.kappa / (1.0 + self.kappa)
        phi = (r * s * c, r * s * thd * thd, r * xd * thd * s * c, r * c * thd,
               -math.tanh(xd / self.eps_hat), abs(xd) * xd)  # (10)
        ex = x - self.xf
        wc = self.chi * self.chi - x * x
        F = (-self.kp / (1.0 + self.kappa) * ex - 2.0 * self.ke * (wc + x * ex) * ex / (wc * wc)
             - self.kd * (1.0 + self.kth * s * s) * xd
             - sum(p * wi for p, wi in zip(phi, w, strict=True)))  # (11)
        wdot = [gi * p * xd for gi, p in zip(self.gamma, phi, strict=True)]  # (12)
        return F, wdot

    def rhs(self, t, y):
        F, wdot = self.law(y[0], y[1], y[2], y[3], y[4:10])
        xdd, thdd = self.accel(y[1], y[2], y[3], F)
        return [y[1], xdd, y[3], thdd, *wdot]

    def period(self, y, T):
        """One sampled period: F from the state, omega_hat by Euler, RK4 with F held."""
        x, xd, th, thd = y[0], y[1], y[2], y[3]
        w = y[4:10]
        F, wdot = self.law(x, xd, th, thd, w)
        a1, b1 = self.accel(xd, th, thd, F)
        h2 = 0.5 * T
        a2, b2 = self.accel(xd + h2 * a1, th + h2 * thd, thd + h2 * b1, F)
        a3, b3 = self.accel(xd + h2 * a2, th + h2 * (thd + h2 * b1), thd + h2 * b2, F)
        a4, b4 = self.accel(xd + T * a3, th + T * (thd + h2 * b2), thd + T * b3, F)
        v2, v3, v4 = xd + h2 * a1, xd + h2 * a2, xd + T * a3
        w2, w3, w4 = thd + h2 * b1, thd + h2 * b2, thd + T * b3
        h6 = T / 6.0
        return [x + h6 * (xd + 2 * v2 + 2 * v3 + v4), xd + h6 * (a1 + 2 * a2 + 2 * a3 + a4),
                th + h6 * (thd + 2 * w2 + 2 * w3 + w4), thd + h6 * (b1 + 2 * b2 + 2 * b3 + b4),
                *(wi + T * wd for wi, wd in zip(w, wdot, strict=True))]


# ---------------------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------------------
def grid(sc) -> np.ndarray:
    return np.arange(sc.simulation.n_periods + 1) * T_OUT


def max_err(states: np.ndarray, ref: np.ndarray) -> float:
    """Largest |deviation| of x, xdot, theta, thetadot over the grid ((n, 4) arrays)."""
    if states.shape != ref.shape or not np.all(np.isfinite(states)):
        return math.inf
    return float(np.max(np.abs(states - ref)))


def compiled_rhs(sc, n_states: int):
    """antiswing's compiled closed-loop right-hand side, with (11) or without (10) the
    certificate state."""
    p = pack_plant(sc.plant, sc.friction)
    ctrl = sc.make_controller("adaptive")
    cp = ctrl.packed
    rhs = ctrl.loops().closed_loop_rhs  # the adaptive law's generated loop module
    nz = len(ctrl.initial_internal())
    y0 = np.concatenate([engine.initial_state(sc.rail, sc.initial), ctrl.initial_internal(),
                         [0.0]])
    if n_states == 11:
        def fun(t, y):
            out = np.empty(11)
            rhs(t, y, p, cp, nz, out)
            return out
        return fun, y0
    buf = np.zeros(11)

    def fun10(t, y):
        buf[:10] = y
        out = np.empty(11)
        rhs(t, buf, p, cp, nz, out)
        return out[:10]
    return fun10, y0[:10]


def solve(fun, y0, sc, rtol, atol):
    g = grid(sc)
    sol = solve_ivp(fun, (0.0, g[-1]), y0, method="DOP853", rtol=rtol, atol=atol, t_eval=g)
    if not sol.success:
        raise RuntimeError(sol.message)
    return sol.y[:4].T, sol


def reference(sc) -> tuple[np.ndarray, float]:
    """The continuous reference and its own error (against rtol 1e-13, atol 1e-15)."""
    fun, y0 = compiled_rhs(sc, 11)
    ref, _ = solve(fun, y0, sc, 1e-12, 1e-14)
    finer, _ = solve(fun, y0, sc, 1e-13, 1e-15)
    return ref, max_err(ref, finer)


def rtol_for(fun, y0, sc, ref, target) -> tuple[float, float]:
    """Loosest rtol of RTOLS (atol = rtol/100) whose DOP853 error is <= target."""
    e = math.inf
    for rtol in RTOLS:
        try:
            st, _ = solve(fun, y0, sc, rtol, rtol * ATOL_RATIO)
        except RuntimeError:  # too loose to get past the barrier: try tighter
            continue
        e = max_err(st, ref)
        if e <= target:
            return rtol, e
    return RTOLS[-1], e


def on_grid(res, g) -> np.ndarray:
    """The rows of a continuous-mode result at the output grid (it also has solver steps)."""
    idx = np.searchsorted(res.time, g - 1e-12)
    idx = np.minimum(idx, len(res.time) - 1)
    if not np.allclose(res.time[idx], g, rtol=0, atol=1e-9):
        raise RuntimeError("continuous-mode output misses grid points")
    return res.state[idx]


@njit(cache=False)
def _rk4_closed_loop(rhs, y0, p, cp, nz, h, n_steps, every, out):
    """Classical RK4 of the continuous closed loop, antiswing's compiled RHS at each stage."""
    n = y0.shape[0]
    y = y0.copy()
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    tmp = np.empty(n)
    for i in range(n_steps + 1):
        if i % every == 0:
            r = i // every
            for j in range(4):
                out[r, j] = y[j]
        if i == n_steps:
            break
        t = i * h
        rhs(t, y, p, cp, nz, k1)
        for j in range(n):
            tmp[j] = y[j] + 0.5 * h * k1[j]
        rhs(t + 0.5 * h, tmp, p, cp, nz, k2)
        for j in range(n):
            tmp[j] = y[j] + 0.5 * h * k2[j]
        rhs(t + 0.5 * h, tmp, p, cp, nz, k3)
        for j in range(n):
            tmp[j] = y[j] + h * k3[j]
        rhs(t + h, tmp, p, cp, nz, k4)
        for j in range(n):
            y[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])


def rk4_runner(sc, k: int):
    """A callable running the compiled RK4 with step T_OUT/k; returns the grid states."""
    p = pack_plant(sc.plant, sc.friction)
    ctrl = sc.make_controller("adaptive")
    y0 = np.concatenate([engine.initial_state(sc.rail, sc.initial), ctrl.initial_internal(),
                         [0.0]])
    n_grid = sc.simulation.n_periods
    out = np.empty((n_grid + 1, 4))

    def run():
        _rk4_closed_loop(ctrl.loops().closed_loop_rhs, y0, p, ctrl.packed, 6, T_OUT / k,
                         n_grid * k, k, out)
        return out
    return run


def zoh_run(sc, h: float, record: bool):
    sc2 = sc.with_overrides({"simulation.control_period": h, "simulation.substeps": 1})
    return sc2.simulate("adaptive", record=record)


# ---------------------------------------------------------------------------------------
# A. the continuous closed loop
# ---------------------------------------------------------------------------------------
def continuous_case(sc, target: float, repeats: int, zoh: bool) -> dict:
    g = grid(sc)
    model = PaperModel(sc)
    ref, ref_err = reference(sc)
    # matched accuracy cannot be finer than the reference's own uncertainty
    target = max(target, 10.0 * ref_err)
    f10, y10 = compiled_rhs(sc, 10)
    f11, y11 = compiled_rhs(sc, 11)
    rtol10, _ = rtol_for(f10, y10, sc, ref, target)
    rtol11, _ = rtol_for(f11, y11, sc, ref, target)
    import control

    def antiswing_cont():
        sc2 = sc.with_overrides({"simulation.mode": "continuous", "simulation.rtol": rtol11,
                                 "simulation.atol": rtol11 * ATOL_RATIO})
        t0 = time.perf_counter()
        res = sc2.simulate("adaptive", record=True)
        return time.perf_counter() - t0, on_grid(res, g), res.info["solver_steps"]

    def antiswing_cont_norecord():
        sc2 = sc.with_overrides({"simulation.mode": "continuous", "simulation.rtol": rtol11,
                                 "simulation.atol": rtol11 * ATOL_RATIO})
        t0 = time.perf_counter()
        res = sc2.simulate("adaptive", record=False)
        return time.perf_counter() - t0, None, res.info["solver_steps"]

    def scipy_python():
        t0 = time.perf_counter()
        st, sol = solve(model.rhs, model.y0, sc, rtol10, rtol10 * ATOL_RATIO)
        return time.perf_counter() - t0, st, sol.nfev

    def scipy_compiled():
        t0 = time.perf_counter()
        st, sol = solve(f10, y10, sc, rtol10, rtol10 * ATOL_RATIO)
        return time.perf_counter() - t0, st, sol.nfev

    def python_control():
        t0 = time.perf_counter()
        plant = control.nlsys(lambda t, x, u, params: model.rhs(t, x),
                              lambda t, x, u, params: x[:4], states=10, inputs=0, outputs=4,
                              name="crane_adaptive")
        resp = control.input_output_response(
            plant, g, initial_state=model.y0, solve_ivp_method="DOP853",
            solve_ivp_kwargs={"rtol": rtol10, "atol": rtol10 * ATOL_RATIO})
        return time.perf_counter() - t0, np.asarray(resp.outputs).T, None

    # (5) compiled RK4: the largest step T_OUT/k reaching the target (k <= RK4_MAX_K)
    k = 1
    while True:
        run = rk4_runner(sc, k)
        rk4_err = max_err(run(), ref)
        if rk4_err <= target or k >= RK4_MAX_K:
            break
        k *= 2
    rk4_k, rk4_run = k, run

    def rk4_compiled():
        t0 = time.perf_counter()
        st = rk4_run()
        return time.perf_counter() - t0, st.copy(), rk4_k * sc.simulation.n_periods * 4

    contestants = {
        "antiswing continuous (simulate, record=True)": antiswing_cont,
        "antiswing continuous (record=False)": antiswing_cont_norecord,
        "scipy solve_ivp + pure-Python RHS": scipy_python,
        "python-control nlsys + input_output_response": python_control,
        "scipy solve_ivp + antiswing compiled RHS": scipy_compiled,
    }
    rk4_name = f"compiled RK4 of the closed loop, h = T/{rk4_k}"
    if rk4_err <= target:
        contestants[rk4_name] = rk4_compiled
    rows = run_round_robin(contestants, repeats, ref)
    if rk4_err > target:  # not reached: say so, timed once at the finest step tried
        rows[rk4_name + " (target NOT reached)"] = {
            "max_err": rk4_err, "work": rk4_k * sc.simulation.n_periods * 4,
            "wall": stats([rk4_compiled()[0]])}
    rows["antiswing continuous (simulate, record=True)"]["rtol"] = rtol11
    rows["antiswing continuous (record=False)"]["rtol"] = rtol11
    for name in ("scipy solve_ivp + pure-Python RHS", "python-control nlsys + input_output_response",
                 "scipy solve_ivp + antiswing compiled RHS"):
        rows[name]["rtol"] = rtol10
    out = {"reference_self_error": ref_err, "target": target,
           "rtol_10_states": rtol10, "rtol_11_states": rtol11,
           "rk4_substeps_per_ms": rk4_k, "rows": rows}
    if zoh:
        out["zoh"] = zoh_study(sc, ref, target)
    return out


def zoh_study(sc, ref, target) -> dict:
    """Error of the sampled loop with period h against the continuous reference."""
    pts = []
    for h in (1e-3, 1e-4, 1e-5):
        res = zoh_run(sc, h, record=True)
        stride = int(round(T_OUT / h))
        e = max_err(res.state[::stride], ref) if res.status == "ok" else math.inf
        pts.append((h, e, res.status))
        del res
    ok = [(h, e) for h, e, _ in pts if math.isfinite(e)]
    out = {"points": [{"h": h, "max_err": e, "status": st} for h, e, st in pts]}
    if len(ok) < 2:
        out["fitted_order"] = None
        return out
    hs, es = np.array([p[0] for p in ok]), np.array([p[1] for p in ok])
    order = float(np.polyfit(np.log(hs), np.log(es), 1)[0])
    c1 = es[-1] / hs[-1]  # e ~ c1 h at the finest point
    h_needed = target / c1
    # round down to T_OUT / 10^j * {1, 2, 5}: a step that divides the grid
    k = math.ceil(T_OUT / h_needed)
    h_run = T_OUT / k
    est_periods = round(15.0 / h_run)
    out.update(fitted_order=order, h_needed_extrapolated=h_needed, h_timed=h_run,
               periods=est_periods)
    if est_periods <= 4e7:
        ts = []
        for _ in range(3):
            t0 = time.perf_counter()
            res = zoh_run(sc, h_run, record=False)
            ts.append(time.perf_counter() - t0)
        out["wall"] = stats(ts)
        out["status"] = res.status
        out["max_err_extrapolated"] = c1 * h_run
    return out


# ---------------------------------------------------------------------------------------
# B. the sampled system
# ---------------------------------------------------------------------------------------
class UserAdaptive(asw.Controller):
    """The adaptive law as a user would plug it into antiswing: Python ``law``."""

    name = "user-adaptive"
    internal_names = tuple(f"w{i}" for i in range(6))

    def __init__(self, model: PaperModel):
        self.model = model
        super().__init__()

    def initial_internal(self):
        return np.array(self.model.y0[4:10], dtype=float)

    def law(self, t, state, z):
        F, wdot = self.model.law(float(state[0]), float(state[1]), float(state[2]),
                                 float(state[3]), z)
        return F, np.array(wdot)


def sampled_case(sc, repeats: int) -> dict:
    import control

    n = sc.simulation.n_periods
    T = sc.simulation.control_period
    g = grid(sc)
    model = PaperModel(sc)
    ref = sc.with_overrides({"simulation.substeps": 64}).simulate("adaptive").state
    ref2 = sc.with_overrides({"simulation.substeps": 128}).simulate("adaptive").state

    def antiswing_sampled():
        t0 = time.perf_counter()
        res = sc.simulate("adaptive", record=True)
        return time.perf_counter() - t0, res.state, None

    def python_loop():
        t0 = time.perf_counter()
        y = list(model.y0)
        rows = [y[:4]]
        for _ in range(n):
            y = model.period(y, T)
            rows.append(y[:4])
        return time.perf_counter() - t0, np.array(rows), None

    def user_controller():
        t0 = time.perf_counter()
        res = asw.simulate(UserAdaptive(model), plant=sc.plant, friction=sc.friction,
                           rail=sc.rail, initial=sc.initial, settings=sc.simulation)
        return time.perf_counter() - t0, res.state, None

    def python_control_dt():
        t0 = time.perf_counter()
        plant = control.nlsys(lambda t, x, u, params: model.period(x, T),
                              lambda t, x, u, params: x[:4], states=10, inputs=0, outputs=4,
                              dt=T, name="crane_adaptive_sampled")
        resp = control.input_output_response(plant, g, initial_state=model.y0)
        return time.perf_counter() - t0, np.asarray(resp.outputs).T, None

    contestants = {"antiswing sampled (simulate, record=True)": antiswing_sampled,
                   "pure-Python loop (RK4 by hand)": python_loop,
                   "antiswing + Python Controller subclass": user_controller,
                   "python-control discrete nlsys (dt = T)": python_control_dt}
    rows = run_round_robin(contestants, repeats, ref,
                           agree_with="antiswing sampled (simulate, record=True)")
    return {"reference": "same system, 64 RK4 substeps", "reference_self_error": max_err(ref, ref2),
            "rows": rows}


# ---------------------------------------------------------------------------------------
def run_round_robin(contestants: dict, repeats: int, ref, agree_with: str | None = None) -> dict:
    rows = {}
    states = {}
    for name, fn in contestants.items():  # warm-up and accuracy
        _, st, work = fn()
        states[name] = st
        rows[name] = {"max_err": max_err(st, ref) if st is not None else None,
                      "work": work, "_t": []}
    if agree_with is not None:  # same algorithm: how far from antiswing's own numbers
        for name, st in states.items():
            rows[name]["vs_antiswing"] = max_err(st, states[agree_with])
    for _ in range(repeats):
        for name, fn in contestants.items():
            rows[name]["_t"].append(fn()[0])
    for row in rows.values():
        row["wall"] = stats(row.pop("_t"))
    return rows


def table(title: str, rows: dict, base: str) -> list[str]:
    b = rows[base]["wall"]["median_ms"]
    agree = any("vs_antiswing" in r for r in rows.values())
    L = [title, f"  {'contestant':<50} {'rtol':>7} {'max err':>9} "
                + (f"{'vs antisw.':>10} " if agree else f"{'steps/nfev':>10} ")
                + f"{'wall [ms]':>10} {'p10-p90':>17} {'x antiswing':>11}"]
    for name, r in rows.items():
        w = r["wall"]
        rt = f"{r['rtol']:.0e}" if "rtol" in r else "-"
        err = f"{r['max_err']:.1e}" if r["max_err"] is not None else "(=above)"
        if agree:
            extra = f"{r['vs_antiswing']:10.1e}"
        else:
            extra = f"{r['work']:>10}" if r.get("work") is not None else f"{'-':>10}"
        L.append(f"  {name:<50} {rt:>7} {err:>9} {extra} {w['median_ms']:10.1f} "
                 f"{w['p10_ms']:8.1f}-{w['p90_ms']:<8.1f} {w['median_ms'] / b:11.2f}")
    return L


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--target", type=float, default=1e-6, help="max state error [SI]")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--no-zoh", action="store_true", help="skip the ZOH-emulation study")
    ap.add_argument("--json", metavar="PATH")
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    res = {"benchmark": "bench_compare", "machine": machine_info(), "target": args.target,
           "repeats": args.repeats, "loadavg_start": os.getloadavg(), "cases": {}}
    import control

    res["machine"]["control"] = control.__version__
    L = []
    for f_r0 in (4.4, 0.0):
        sc = load(f_r0)
        case = {"continuous": continuous_case(sc, args.target, args.repeats, not args.no_zoh),
                "sampled": sampled_case(sc, args.repeats)}
        res["cases"][f"f_r0={f_r0:g}"] = case
        c = case["continuous"]
        L.append(f"=== exp1, adaptive, f_r0 = {f_r0:g} N ===")
        L += table(f"A. continuous closed loop, target max state error {c['target']:.2g} "
                   f"(reference self-error {c['reference_self_error']:.1e})",
                   c["rows"], "antiswing continuous (simulate, record=True)")
        if "zoh" in c:
            z = c["zoh"]
            pts = ", ".join(f"h={p['h']:g}: {p['max_err']:.2e}" for p in z["points"])
            order = f"{z['fitted_order']:.2f}" if z["fitted_order"] is not None else "n/a"
            L.append(f"  sampled loop with period h as continuous emulation (ZOH + Euler): {pts}; "
                     f"order {order}")
            if z["fitted_order"] is None or z["fitted_order"] < 0.5:
                L.append("    -> does not converge to the continuous loop: the sampled trolley "
                         "steps over the barrier (see README); no h reaches the target")
            elif "wall" in z:
                L.append(f"    -> h = {z['h_timed']:.3g} s ({z['periods']} periods) for "
                         f"{args.target:g}: {z['wall']['median_ms']:.0f} ms (metrics only, "
                         f"error extrapolated {z['max_err_extrapolated']:.1e})")
        s = case["sampled"]
        L += table(f"B. sampled system (T = 1 ms, ZOH), reference {s['reference']} "
                   f"(self-error {s['reference_self_error']:.1e})",
                   s["rows"], "antiswing sampled (simulate, record=True)")
        L.append("")
    res["loadavg_end"] = os.getloadavg()
    res["wall_s"] = time.perf_counter() - t_start
    m = res["machine"]
    print(f"machine: {m.get('Model name')}, {m.get('CPU(s)')} CPUs; scipy {m['scipy']}, "
          f"numba {m['numba']}, control {m['control']}; commit {m.get('commit')}"
          f"{' (src modified)' if m.get('src_dirty') else ''}; load avg "
          f"{res['loadavg_start'][0]:.2f} -> {res['loadavg_end'][0]:.2f}")
    print(f"medians of {args.repeats} round-robin repeats\n")
    print("\n".join(L))
    print(f"(bench wall time {res['wall_s']:.0f} s)")
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=2, default=float) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
