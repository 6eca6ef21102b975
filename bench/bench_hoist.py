"""The hoisting crane's sampled loop against the fixed rope's, per controller period.

One run of ``transport-lower`` (the hoisting loop of antiswing.hoist_loop, free hoist with
its position loop; and with ``hoist.locked = true``) against the same scenario without its
``[hoist]`` table (the fixed-rope loop of antiswing.loop), each through
``Scenario.simulate(record=False)`` so both include the same Python packing; round-robin,
median over repeats after warm-up, ns per controller period, and the ratios.  The issue's
goal: the hoisting plant at no less than half the fixed-rope throughput.

    python bench/bench_hoist.py [--repeats 21] [--json hoist.json]
    python bench/bench_hoist.py --batch [--samples 256] [--repeats 7]

``--batch`` measures the campaign path instead: ``--samples`` packed runs of
``transport-lower`` (payload 0.5-3 kg) through the hoisting batch kernel
(``hoist_run.run_hoist_packed``, prange over samples) against the same samples without the
``[hoist]`` table through the fixed rope's (``engine.run_packed``), round-robin: controller
periods per second of each and their ratio (the issue's goal: >= 0.5).
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from antiswing.scenario import load_scenario, scenario_from_dict


def _fixed(scn):
    data = scn.to_dict()
    del data["hoist"]
    return scenario_from_dict(data)


def batch(args) -> dict:
    """Periods per second of the two batch paths, round-robin (see the module)."""
    from antiswing.engine import run_packed
    from antiswing.hoist_run import pack_hoist_sample, run_hoist_packed

    masses = np.linspace(0.5, 3.0, args.samples)
    out = {"samples": args.samples, "laws": {}}
    print(f"{'law':10s} {'fixed Mper/s':>13s} {'hoist Mper/s':>13s} {'hoist/fixed':>12s} "
          f"{'p10-p90 ratio':>16s}")
    for kind in ("adaptive", "pd", "smc", "active"):
        scens = [load_scenario("transport-lower", {"plant.payload_mass": float(m)})
                 for m in masses]
        hoist_runs = [pack_hoist_sample(s, s.make_controller(kind)) for s in scens]
        fixed_runs = [_fixed(s).packed(kind) for s in scens]
        periods = len(scens) * scens[0].simulation.n_periods
        run_hoist_packed(hoist_runs[:2])  # warm-up: compile or load the cache
        run_packed(fixed_runs[:2])
        t = {"fixed": [], "hoist": []}
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            run_packed(fixed_runs)
            t["fixed"].append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            run_hoist_packed(hoist_runs)
            t["hoist"].append(time.perf_counter() - t0)
        ratio = np.array(t["fixed"]) / np.array(t["hoist"])  # hoist throughput / fixed
        rate = {k: periods / float(np.median(v)) / 1e6 for k, v in t.items()}
        out["laws"][kind] = {"mperiods_per_s": rate,
                             "hoist_over_fixed_throughput": float(np.median(ratio)),
                             "p10_p90": [float(np.percentile(ratio, q)) for q in (10, 90)]}
        print(f"{kind:10s} {rate['fixed']:13.2f} {rate['hoist']:13.2f} "
              f"{np.median(ratio):12.2f} {np.percentile(ratio, 10):8.2f}-"
              f"{np.percentile(ratio, 90):.2f}")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=21)
    ap.add_argument("--json", default=None)
    ap.add_argument("--batch", action="store_true", help="the campaign's batch paths")
    ap.add_argument("--samples", type=int, default=256)
    args = ap.parse_args()
    if args.batch:
        load0 = os.getloadavg()
        print(f"load average at start: {load0[0]:.2f}")
        out = {"load_start": load0, **batch(args), "load_end": os.getloadavg()}
        print(f"load average at end: {out['load_end'][0]:.2f}")
        if args.json:
            with open(args.json, "w") as fh:
                json.dump(out, fh, indent=1)
        return
    load0 = os.getloadavg()
    out = {"load_start": load0, "laws": {}}
    print(f"load average at start: {load0[0]:.2f}")
    print(f"{'law':10s} {'fixed ns/T':>11s} {'hoist ns/T':>11s} {'locked ns/T':>12s} "
          f"{'hoist/fixed':>12s} {'locked/fixed':>13s} {'cpu hoist/fixed':>16s}")
    for kind in ("adaptive", "pd", "smc", "active"):
        hoist = load_scenario("transport-lower")
        contestants = {"fixed": _fixed(hoist), "hoist": hoist,
                       "locked": load_scenario("transport-lower", {"hoist.locked": True})}
        n = hoist.simulation.n_periods
        ctrl = {k: s.make_controller(kind) for k, s in contestants.items()}
        times = {k: [] for k in contestants}
        cpu = {k: [] for k in contestants}  # process CPU time: less hit by other processes
        for k, s in contestants.items():  # warm-up: compile or load the cache
            s.simulate(record=False, controller=ctrl[k])
        for _ in range(args.repeats):
            for k, s in contestants.items():
                t0, c0 = time.perf_counter(), time.process_time()
                s.simulate(record=False, controller=ctrl[k])
                times[k].append(time.perf_counter() - t0)
                cpu[k].append(time.process_time() - c0)
        med = {k: float(np.median(v)) / n * 1e9 for k, v in times.items()}
        med_cpu = {k: float(np.median(v)) / n * 1e9 for k, v in cpu.items()}
        out["laws"][kind] = {"ns_per_period": med,
                             "p10_p90": {k: [float(np.percentile(v, q)) / n * 1e9
                                             for q in (10, 90)] for k, v in times.items()},
                             "cpu_ns_per_period": med_cpu,
                             "cpu_hoist_over_fixed": med_cpu["hoist"] / med_cpu["fixed"],
                             "hoist_over_fixed": med["hoist"] / med["fixed"],
                             "locked_over_fixed": med["locked"] / med["fixed"]}
        print(f"{kind:10s} {med['fixed']:11.1f} {med['hoist']:11.1f} {med['locked']:12.1f} "
              f"{med['hoist'] / med['fixed']:12.2f} {med['locked'] / med['fixed']:13.2f} "
              f"{med_cpu['hoist'] / med_cpu['fixed']:16.2f}")
    out["load_end"] = os.getloadavg()
    print(f"load average at end: {out['load_end'][0]:.2f}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1)


if __name__ == "__main__":
    main()
