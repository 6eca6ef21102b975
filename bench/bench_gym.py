"""Steps per second of the stepping API and the Gymnasium environments.

Measured side by side in one process, round-robin, median (p10-p90) over repeats after a
warm-up:

(a) ``Crane.step``: one sampling instant of the compiled loop's external mode;
(b) ``CraneEnv.step`` (``antiswing/Crane-v0``): (a) plus the reward, termination and info;
(c) ``gymnasium.vector.SyncVectorEnv`` over N scalar ``CraneEnv``;
(d) ``VectorCraneEnv(N)``: the N cranes in one compiled call (``run_sampled_steps``).

Steps/s counts crane steps (a vector step of N cranes is N steps).  Scenario exp1 with
sensor noise (so the sensor kernels run), random actions within the drive limit.

Usage: ``python bench/bench_gym.py [--repeats 5] [--sizes 16,64,256] [--steps 2000]``
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np


def _stats(xs):
    xs = np.sort(np.asarray(xs))
    return float(np.median(xs)), float(np.percentile(xs, 10)), float(np.percentile(xs, 90))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--sizes", default="16,64,256")
    ap.add_argument("--steps", type=int, default=2000, help="vector steps per repeat (d)")
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]

    import gymnasium

    import antiswing as asw
    import antiswing.gym as ag

    ov = {"sensors.angle_noise_deg": 0.05}
    rng = np.random.default_rng(0)

    crane = asw.Crane("exp1", overrides=ov)
    env = ag.CraneEnv(overrides=ov)
    syncs = {n: gymnasium.vector.SyncVectorEnv([lambda: ag.CraneEnv(overrides=ov)] * n)
             for n in sizes}
    vecs = {n: ag.VectorCraneEnv(n, overrides=ov) for n in sizes}

    def run_crane(steps):
        crane.reset()
        f = rng.uniform(-20, 20, steps)
        t0 = time.perf_counter()
        for i in range(steps):
            if crane.done:
                crane.reset()
            crane.step(f[i])
        return steps / (time.perf_counter() - t0)

    def run_env(steps):
        env.reset(seed=0)
        a = rng.uniform(-20, 20, (steps, 1))
        t0 = time.perf_counter()
        for i in range(steps):
            _, _, te, tr, _ = env.step(a[i])
            if te or tr:
                env.reset()
        return steps / (time.perf_counter() - t0)

    def run_vec(v, n, steps):
        v.reset(seed=0)
        a = rng.uniform(-20, 20, (steps, n, 1))
        t0 = time.perf_counter()
        for i in range(steps):
            v.step(a[i])
        return n * steps / (time.perf_counter() - t0)

    cases = {"(a) Crane.step": lambda: run_crane(20_000),
             "(b) CraneEnv.step": lambda: run_env(10_000)}
    for n in sizes:
        sync_steps = max(50, 20_000 // n)
        cases[f"(c) SyncVectorEnv x {n}"] = (lambda n=n, s=sync_steps: run_vec(syncs[n], n, s))
        cases[f"(d) VectorCraneEnv x {n}"] = (lambda n=n: run_vec(vecs[n], n, args.steps))
    for fn in cases.values():  # warm-up (compile, caches)
        fn()
    results = {k: [] for k in cases}
    for _ in range(args.repeats):
        for k, fn in cases.items():
            results[k].append(fn())
    load = os.getloadavg()[0]
    print(f"load average {load:.2f}; {os.cpu_count()} CPUs; medians of {args.repeats}")
    print(f"{'case':34s} {'steps/s':>12s} {'p10':>12s} {'p90':>12s}")
    for k, xs in results.items():
        med, p10, p90 = _stats(xs)
        print(f"{k:34s} {med:12,.0f} {p10:12,.0f} {p90:12,.0f}")
    for n in sizes:
        r = np.median(results[f"(d) VectorCraneEnv x {n}"]) / np.median(
            results[f"(c) SyncVectorEnv x {n}"])
        print(f"N = {n}: VectorCraneEnv / SyncVectorEnv = {r:.1f}x")


if __name__ == "__main__":
    main()
