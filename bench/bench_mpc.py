"""Solve time per control step of the two MPCs, side by side: the nonlinear MPC
(:mod:`antiswing.controllers.nmpc`, CasADi + IPOPT) and the linear MPC
(:mod:`antiswing.controllers.mpc`, OSQP), and the control rates at which each is real time
on this machine.

Every contestant runs the same closed loops (exp1 as the leaderboard has it, f_r0 = 0.5 N,
and exp1 without friction; 1 kHz plant loop, MPC at its own rate with the input held),
round-robin for ``--repeats`` rounds in one process, so a noisy spell of the shared machine
hits both.  Per MPC rate (``--rates``, the horizon fixed at N = 30 intervals) it pools every
solve of every round and reports the median, p99 and worst solve time (the solver call
only, :func:`time.perf_counter` around it, as ``solve_time_stats()``), the median IPOPT
iterations, the fallbacks, and whether the rate is real time: a solve must end within one
MPC period, so the rate is real time in the worst case when ``worst < Ts`` and in 99 % of
the steps when ``p99 < Ts``.  The largest such rates, ``1 / worst`` and ``1 / p99``, are
printed too.  Nothing is asserted; the load average at start and end is printed.

Usage::

    python bench/bench_mpc.py [--repeats 3] [--rates 10,20,50,100] [--json mpc.json]
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

CASES = {"exp1 (f_r0 = 0.5 N)": {"friction.static": 0.5},
         "exp1, no friction": {"friction.static": 0.0, "friction.quadratic": 0.0}}


def load() -> str:
    try:
        return "load average {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())
    except OSError:  # pragma: no cover
        return "load average n/a"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--rates", default="10,20,50,100", help="MPC rates [Hz]")
    ap.add_argument("--t-final", type=float, default=8.0)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    from antiswing.scenario import load_scenario

    rates = [float(r) for r in args.rates.split(",")]
    print(load())
    start_load = load()
    solves: dict = {}
    meta: dict = {}
    t0 = time.perf_counter()
    # warm-up: numba loads the stepping loop, CasADi and OSQP their libraries
    warm = load_scenario("exp1", {"simulation.t_final": 0.2})
    for kind in ("mpc", "nmpc"):
        warm.simulate(kind, record=False)
    for rnd in range(args.repeats):
        for rate in rates:
            for over in CASES.values():
                for kind in ("mpc", "nmpc"):
                    sc = load_scenario("exp1", {**over, "simulation.t_final": args.t_final,
                                                f"controller.{kind}.sample_period":
                                                1.0 / rate})
                    ctrl = sc.make_controller(kind)
                    res = sc.simulate(controller=ctrl, record=False)
                    key = (kind, rate)
                    solves.setdefault(key, []).extend(ctrl.solve_times)
                    m = meta.setdefault(key, {"fallbacks": 0, "iterations": [],
                                              "violated": 0, "runs": 0})
                    m["fallbacks"] += ctrl.fallbacks
                    m["iterations"] += list(getattr(ctrl, "iterations", []))
                    m["violated"] += int(bool(res.metrics["violated"]))
                    m["runs"] += 1
        print(f"round {rnd + 1}/{args.repeats} done ({time.perf_counter() - t0:.0f} s, "
              f"{load()})")
    rows = []
    for (kind, rate), s in solves.items():
        s = np.array(s)
        m = meta[kind, rate]
        Ts = 1.0 / rate
        row = {"controller": f"{kind}@{rate:g}Hz", "solves": int(s.size),
               "median_ms": 1e3 * float(np.median(s)), "p99_ms": 1e3 * float(np.quantile(s, 0.99)),
               "max_ms": 1e3 * float(s.max()), "period_ms": 1e3 * Ts,
               "iterations_median": (float(np.median(m["iterations"])) if m["iterations"]
                                     else None),
               "fallbacks": m["fallbacks"], "runs": m["runs"], "violated_runs": m["violated"],
               "real_time_worst": bool(s.max() < Ts), "real_time_p99":
               bool(np.quantile(s, 0.99) < Ts), "max_rate_worst_hz": float(1.0 / s.max()),
               "max_rate_p99_hz": float(1.0 / np.quantile(s, 0.99))}
        rows.append(row)
    print()
    print("| MPC | solves | median [ms] | p99 [ms] | worst [ms] | period [ms] | IPOPT iter. "
          "(median) | fallbacks | real time (worst / p99) | 1/worst, 1/p99 [Hz] |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        it = "-" if r["iterations_median"] is None else f"{r['iterations_median']:g}"
        print(f"| {r['controller']} | {r['solves']} | {r['median_ms']:.3g} | "
              f"{r['p99_ms']:.3g} | {r['max_ms']:.3g} | {r['period_ms']:.3g} | {it} | "
              f"{r['fallbacks']} | {'yes' if r['real_time_worst'] else 'no'} / "
              f"{'yes' if r['real_time_p99'] else 'no'} | {r['max_rate_worst_hz']:.0f}, "
              f"{r['max_rate_p99_hz']:.0f} |")
    end_load = load()
    print(f"\nstart: {start_load}; end: {end_load}; wall {time.perf_counter() - t0:.0f} s")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"rows": rows, "start_load": start_load, "end_load": end_load,
                       "repeats": args.repeats, "t_final": args.t_final,
                       "cases": CASES}, fh, indent=1)


if __name__ == "__main__":
    main()
