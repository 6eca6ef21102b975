"""The lane kernel against the scalar batch kernel on the campaign's main design.

Design: exp1, ``--n`` samples (default 2,000) x adaptive, active, smc x 15 s at 1 kHz
(90 M controller periods), varied payload mass, rope length and static friction, metrics
only: the packed runs of ``antiswing campaign exp1 --n 2000 --controllers
adaptive,active,smc --t-final 15``.

Per repeat, in alternating order (round-robin, so that both see the same machine), it
times :func:`antiswing.engine.run_packed` (the scalar kernel, ``run_sampled_batch``,
prange over samples) and :func:`antiswing.lanes.run_packed_lanes` (blocks of lanes,
prange over blocks) on the same runs, wall and CPU time; then prints medians with p10-p90,
controller periods per second, the median of the per-repeat ratios, the load average
before and after, and how far the lane rows are from the scalar ones.

Targets (issue 15): >= 30 M periods/s on 2 cores, >= 3x the scalar kernel in the same run.
Nothing is asserted (benchmarks are not tests).

Usage::

    python bench/bench_lanes.py [--n 2000] [--repeats 3] [--json lanes.json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

VARY = ["plant.payload_mass=0.5:3", "plant.rope_length=0.4:1.5", "friction.static=0:5"]
CONTROLLERS = "adaptive,active,smc"
TARGET_PERIODS_PER_S = 30e6
TARGET_RATIO = 3.0


def load() -> tuple[float, float, float]:
    try:
        return os.getloadavg()
    except OSError:  # pragma: no cover
        return (float("nan"),) * 3


def cpu_s() -> float:
    import resource

    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def pct(v, q):
    import numpy as np

    return float(np.percentile(v, q))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=2000, help="samples (default 2000)")
    ap.add_argument("--t-final", type=float, default=15.0, help="horizon [s] (default 15)")
    ap.add_argument("--repeats", type=int, default=3, help="round-robin repeats (default 3)")
    ap.add_argument("--json", type=Path, help="write the numbers here")
    args = ap.parse_args(argv)
    for flag, value, ok, allowed in (("--n", args.n, args.n >= 1, ">= 1"),
                                     ("--repeats", args.repeats, args.repeats >= 1, ">= 1"),
                                     ("--t-final", args.t_final, args.t_final > 0, "> 0")):
        if not ok:
            print(f"bench_lanes: {flag} = {value!r}: must be {allowed}", file=sys.stderr)
            return 2

    import numba
    import numpy as np

    from antiswing import lanes
    from antiswing.campaign import _tasks, build_spec, make_design, pack_chunk
    from antiswing.engine import run_packed
    from antiswing.metrics import N_METRICS

    spec = build_spec("exp1", n=args.n, controllers=CONTROLLERS, vary=VARY,
                      t_final=args.t_final, seed=1)
    design = make_design(spec)
    warm = pack_chunk(_tasks(spec, design, 2, [0])[0])
    t0 = time.perf_counter()
    run_packed(warm)
    lanes.run_packed_lanes(warm)
    warm_s = time.perf_counter() - t0  # cache load (or compile, on a cold cache)
    runs = pack_chunk(_tasks(spec, design, args.n, [0])[0])
    periods = sum(r.n_periods for r in runs)
    eligible = sum(lanes.lane_eligible(r) for r in runs)
    load0 = load()
    res = {"scalar": {"wall": [], "cpu": []}, "lanes": {"wall": [], "cpu": []}}
    out = {}
    for rep in range(args.repeats):
        order = ("scalar", "lanes") if rep % 2 == 0 else ("lanes", "scalar")
        for name in order:
            fn = run_packed if name == "scalar" else lanes.run_packed_lanes
            c0, w0 = cpu_s(), time.perf_counter()
            out[name] = fn(runs)
            res[name]["wall"].append(time.perf_counter() - w0)
            res[name]["cpu"].append(cpu_s() - c0)
    load1 = load()
    ratios = [s / q for s, q in zip(res["scalar"]["wall"], res["lanes"]["wall"], strict=True)]
    (a_s, st_s), (a_l, st_l) = out["scalar"], out["lanes"]
    with np.errstate(invalid="ignore", divide="ignore"):
        d = np.abs(a_s - a_l)
        rel = np.where(d == 0, 0.0, d / np.maximum(np.abs(a_s), 1e-300))
    both_nan = np.isnan(a_s) & np.isnan(a_l)
    rel[both_nan] = 0.0
    worst_rel = np.nanmax(rel, axis=1)
    report = {
        "machine": {"cpus": os.cpu_count(), "threads": numba.get_num_threads(),
                    "vector_doubles": lanes.VECTOR_DOUBLES, "block": lanes.BLOCK},
        "design": {"n": args.n, "controllers": CONTROLLERS, "t_final": args.t_final,
                   "runs": len(runs), "periods": periods, "lane_eligible": eligible,
                   "n_metrics": N_METRICS},
        "warm_s": warm_s, "load_before": load0, "load_after": load1, "repeats": args.repeats,
        "ratio_median": float(np.median(ratios)), "ratios": ratios,
        "status_equal": bool(np.array_equal(st_s, st_l)),
        "rows_bit_identical": int(np.sum(np.all((a_s == a_l) | both_nan, axis=1))),
        "rows_rel_le_1e9": int(np.sum(worst_rel <= 1e-9)),
        "rows_rel_gt_1e3": int(np.sum(worst_rel > 1e-3)),
    }
    for name in ("scalar", "lanes"):
        w = res[name]["wall"]
        report[name] = {"wall_median_s": float(np.median(w)), "wall_p10_s": pct(w, 10),
                        "wall_p90_s": pct(w, 90), "cpu_median_s": float(np.median(res[name]["cpu"])),
                        "periods_per_s": periods / float(np.median(w)), "walls": w}
    print(f"lanes vs scalar batch: exp1, {args.n} x {CONTROLLERS} x {args.t_final:g} s "
          f"({len(runs)} runs, {periods / 1e6:.1f} M periods, {eligible} in lanes); "
          f"{numba.get_num_threads()} threads, vector {lanes.VECTOR_DOUBLES} doubles, "
          f"block {lanes.BLOCK}")
    print(f"load average before {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}, after "
          f"{load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}; warm-up (cache load) {warm_s:.2f} s")
    print(f"{'kernel':10s} {'median [s]':>11s} {'p10-p90 [s]':>16s} {'CPU [s]':>8s} "
          f"{'M periods/s':>12s}")
    for name in ("scalar", "lanes"):
        r = report[name]
        print(f"{name:10s} {r['wall_median_s']:11.3f} {r['wall_p10_s']:7.3f}-"
              f"{r['wall_p90_s']:<8.3f} {r['cpu_median_s']:8.2f} "
              f"{r['periods_per_s'] / 1e6:12.2f}")
    print(f"ratio scalar/lanes (median of per-repeat ratios): {report['ratio_median']:.2f} "
          f"(target >= {TARGET_RATIO:g}); lanes {report['lanes']['periods_per_s'] / 1e6:.1f} "
          f"M periods/s (target >= {TARGET_PERIODS_PER_S / 1e6:g})")
    print(f"rows: status equal {report['status_equal']}; bit-identical "
          f"{report['rows_bit_identical']}/{len(runs)}; every accumulator slot within rel "
          f"1e-9 {report['rows_rel_le_1e9']}/{len(runs)}; some slot off by > 1e-3 "
          f"{report['rows_rel_gt_1e3']}")
    if args.json:
        args.json.write_text(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
