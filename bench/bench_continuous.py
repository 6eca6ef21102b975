"""Continuous mode: the compiled DOP853 loop against scipy's solve_ivp with antiswing's own
compiled right-hand side, at the same tolerance, with the same accuracy (issue 15).

Contestants, on exp1 (adaptive law, the paper's friction, 15 s, output grid 1 ms, each
recording its trajectory), at exp1's own tolerance (rtol 1e-10) and at rtol 1e-7 (atol =
rtol / 100; about the 1e-6 accuracy of docs/PERFORMANCE.md section 2):

1. ``compiled``: ``Scenario.simulate()`` in continuous mode (the compiled DOP853 loop,
   metrics, recording, telemetry: the whole product call);
2. ``scipy-path``: the same call through scipy's DOP853 stepped from Python (the previous
   implementation, kept for Python laws; ``engine._FORCE_SCIPY_CONTINUOUS``);
3. ``solve_ivp``: a plain ``scipy.integrate.solve_ivp(method="DOP853", t_eval=grid)``
   with the law's compiled ``closed_loop_rhs`` (no metrics, no telemetry): what a user of
   the kernel alone would write.

Round-robin over repeats (each repeat runs all three, the order rotated), medians and the
spread; the accuracy of each against a run at rtol 1e-13 is printed beside it.

Usage::

    python bench/bench_continuous.py [--repeats 15] [--json results-continuous.json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--rtol", type=float, nargs="+", default=[1e-10, 1e-7],
                    help="tolerances to compare at (atol = rtol / 100)")
    args = ap.parse_args(argv)
    results = {}
    for rtol in args.rtol:
        results[f"{rtol:g}"] = run_at(rtol, args.repeats)
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))
    return 0


def run_at(rtol: float, repeats: int) -> dict:

    import numpy as np
    from scipy.integrate import solve_ivp

    import antiswing as asw
    from antiswing import engine

    scen = asw.load_scenario("exp1", {"simulation.mode": "continuous",
                                      "simulation.rtol": rtol, "simulation.atol": rtol / 100})
    ctrl = scen.make_controller()
    loops = ctrl.loops()
    from antiswing.params import initial_state, pack_plant

    p = pack_plant(scen.plant, scen.friction)
    cp = np.asarray(ctrl.packed, dtype=float)
    nz = len(ctrl.initial_internal())
    y0 = np.concatenate([initial_state(scen.rail, scen.initial), ctrl.initial_internal(),
                         [0.0]])
    grid = np.arange(scen.simulation.n_periods + 1) * scen.simulation.control_period
    rtol, atol = scen.simulation.rtol, scen.simulation.atol

    def fun(t, y):
        out = np.empty_like(y)
        loops.closed_loop_rhs(t, y, p, cp, nz, out)
        return out

    def compiled():
        return scen.simulate()

    def scipy_path():
        engine._FORCE_SCIPY_CONTINUOUS = True
        try:
            return scen.simulate()
        finally:
            engine._FORCE_SCIPY_CONTINUOUS = False

    def plain():
        return solve_ivp(fun, (0.0, grid[-1]), y0, method="DOP853", t_eval=grid,
                         rtol=rtol, atol=atol)

    contestants = {"compiled": compiled, "scipy-path": scipy_path, "solve_ivp": plain}
    for f in contestants.values():  # compile / load everything first
        f()
    ref = asw.load_scenario("exp1", {"simulation.mode": "continuous",
                                     "simulation.rtol": 1e-13, "simulation.atol": 1e-15})
    engine._FORCE_SCIPY_CONTINUOUS = True
    r = ref.simulate()
    engine._FORCE_SCIPY_CONTINUOUS = False
    ref_y = r.state[np.isin(r.time, grid)]

    def error(out) -> float:
        if hasattr(out, "state"):
            y = out.state[np.isin(out.time, grid)]
        else:
            y = out.y[:4].T
        return float(np.max(np.abs(y - ref_y)))

    errors = {k: error(f()) for k, f in contestants.items()}
    times = {k: [] for k in contestants}
    names = list(contestants)
    for i in range(repeats):
        order = names[i % 3:] + names[:i % 3]
        for k in order:
            t0 = time.perf_counter()
            contestants[k]()
            times[k].append(time.perf_counter() - t0)
    load = os.getloadavg()[0]
    med = {k: statistics.median(v) for k, v in times.items()}
    print(f"exp1 continuous, 15 s, grid 1 ms, rtol {rtol:g}; {repeats} repeats, load "
          f"{load:.1f}")
    for k in names:
        v = sorted(times[k])
        print(f"  {k:11s} median {1e3 * med[k]:8.2f} ms  [{1e3 * v[0]:.2f}, "
              f"{1e3 * v[-1]:.2f}]  max |error| vs rtol 1e-13: {errors[k]:.3g}")
    print(f"  compiled / solve_ivp = {med['compiled'] / med['solve_ivp']:.3f}; "
          f"compiled / scipy-path = {med['compiled'] / med['scipy-path']:.3f}")
    return {"load": load, "median_s": med, "times_s": times, "max_error": errors,
            "ratio_compiled_solve_ivp": med["compiled"] / med["solve_ivp"]}


if __name__ == "__main__":
    raise SystemExit(main())
