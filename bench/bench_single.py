"""Single-run timings: the paper's Experiment 1 (``exp1``: 15 s, T = 1 ms, RK4, 1 substep)
once per built-in controller.

(a)  the compiled kernel alone: the law's ``run_sampled`` with ``record=False`` (metrics
     accumulated, no trajectory), and the same run through ``engine.run_packed([pr])``
     (the batch entry point with one sample);
(a+) the kernel with ``record=True`` (trajectory + telemetry rows written), to split (b);
(b)  ``antiswing.simulate(...)`` with ``record=True``: what a Python user calls;
(c)  ``antiswing simulate exp1 --json`` as a subprocess: a first call on an empty numba
     cache (cold, compiles), then the median of the next calls (cache warm); plus the bare
     interpreter and ``import antiswing.cli`` as baselines.

Every in-process number is the median over ``--repeats`` calls after warm-up calls, and
all of them are taken in the same process, interleaved per controller, so that ratios
are side by side.  Targets (from the issues): (a) adaptive <= 3 ms, (b) <= 5 ms, (c) <= 3 s.

Run: ``python bench/bench_single.py [--repeats 25] [--cli-repeats 5] [--json out.json]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

CONTROLLERS = ("adaptive", "active", "smc", "pd")
TARGETS_MS = {"a": 3.0, "b": 5.0, "c": 3000.0}


# ---------------------------------------------------------------- harness (no project code)
def machine_info() -> dict:
    """CPU model, cores, versions and the commit measured."""
    info = {"python": platform.python_version(), "platform": platform.platform()}
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        for line in out.splitlines():
            key, _, val = line.partition(":")
            if key.strip() in ("Model name", "CPU(s)", "Thread(s) per core", "Core(s) per socket",
                               "Hypervisor vendor", "L2 cache", "L3 cache"):
                info[key.strip()] = val.strip()
    except (OSError, subprocess.CalledProcessError):
        info["Model name"] = platform.processor()
    import numba
    import scipy

    info.update(numpy=np.__version__, scipy=scipy.__version__, numba=numba.__version__)
    root = Path(__file__).resolve().parents[1]
    try:
        info["commit"] = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"],
                                        capture_output=True, text=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "src"],
                               capture_output=True, text=True).stdout.strip()
        info["src_dirty"] = bool(dirty)
    except OSError:
        pass
    return info


def stats(samples) -> dict:
    """Median, 10th and 90th percentile and count of a list of seconds, in ms."""
    a = np.asarray(samples) * 1e3
    return {"median_ms": float(np.median(a)), "p10_ms": float(np.percentile(a, 10)),
            "p90_ms": float(np.percentile(a, 90)), "n": int(a.size)}


# ---------------------------------------------------------------- the measurements
def direct_kernel_call(pr, record: bool, acc: np.ndarray):
    """A zero-argument callable running the law's generated ``run_sampled`` (the loop of
    ``pr.law.loops()``) on the packed run ``pr``.

    The arguments are matched to the kernel's parameters by name (PackedRun fields, the
    internal state and PRNG copies, the output buffers), so this follows the signature as
    the engine grows; an unknown parameter raises ``LookupError`` naming it.
    """
    import inspect

    from antiswing import engine

    rows = pr.n_periods + 1 if record else 1
    widths = {"t_out": None, "f_out": None, "s_out": 4}
    try:
        widths["tel_out"] = 9  # the widest built-in telemetry row (adaptive)
        from antiswing.digital import N_DIGITAL_CHANNELS
        widths["dig_out"] = N_DIGITAL_CHANNELS
    except ImportError:
        pass
    buffers = {k: np.zeros(rows if w is None else (rows, w)) for k, w in widths.items()}
    fields = set(pr.__dataclass_fields__)
    run_sampled = pr.law.loops().run_sampled
    names = list(inspect.signature(run_sampled).parameters)  # (a plain function)
    unknown = [n for n in names if n not in fields | set(buffers) | {"z", "rng", "record", "acc"}]
    if unknown:
        raise LookupError(f"run_sampled has parameters this bench cannot fill: {unknown}")
    fixed = {n: (buffers[n] if n in buffers else getattr(pr, n, None)) for n in names}
    fixed["record"] = record
    fixed["acc"] = acc

    def call():
        from antiswing.metrics import metrics_init
        from antiswing.params import P_l

        args = dict(fixed)
        args["z"] = pr.z0.copy()
        if "rng" in args:
            args["rng"] = pr.rng.copy()
        metrics_init(acc, pr.chi, pr.x_f, pr.p[P_l], pr.release, pr.quiet,
                     pr.sway_band)
        t0 = time.perf_counter()
        status = run_sampled(*[args[n] for n in names])
        dt = time.perf_counter() - t0
        assert status[0] == engine.STATUS_OK and status[2] == pr.n_periods + 1, status
        return dt
    return call


def kernel_callers(kind: str):
    """Zero-argument callables, each timing one exp1 run of ``kind`` [s]: the bare kernel
    without and with recording, ``run_packed([pr])`` and ``simulate`` (record=True)."""
    import antiswing as asw
    from antiswing import engine
    from antiswing.metrics import N_METRICS

    sc = asw.load_scenario("exp1")
    ctrl = sc.make_controller(kind)
    pr = engine.pack_run(ctrl, sc.plant, sc.friction, sc.rail, sc.initial, sc.simulation,
                         sc.disturbance)

    def timed(fn):
        def call():
            t0 = time.perf_counter()
            fn()
            return time.perf_counter() - t0
        return call

    def sim():
        return asw.simulate(ctrl, plant=sc.plant, friction=sc.friction, rail=sc.rail,
                            initial=sc.initial, settings=sc.simulation,
                            disturbances=sc.disturbance, record=True)

    callers = {"a_run_packed": timed(lambda: engine.run_packed([pr])), "b_simulate": timed(sim)}
    acc = np.zeros(N_METRICS)
    try:
        callers["a_kernel"] = direct_kernel_call(pr, False, acc)
        callers["a_kernel_record"] = direct_kernel_call(pr, True, np.zeros(N_METRICS))
    except LookupError as exc:  # the bench lags the engine: keep what still works
        print(f"warning: {exc}; (a) falls back to run_packed([pr])", file=sys.stderr)
        callers["a_kernel"] = callers["a_run_packed"]
    # the paths must agree: same accumulator, bit for bit
    callers["a_kernel"]()
    acc_packed, _ = engine.run_packed([pr])
    res = sim()
    assert np.array_equal(acc_packed[0], res.info["accumulator"], equal_nan=True), "run_packed != simulate"
    if callers["a_kernel"] is not callers["a_run_packed"]:
        assert np.array_equal(acc, acc_packed[0], equal_nan=True), "run_sampled != run_packed"
    return callers, pr.n_periods


def measure_inprocess(repeats: int, warmup: int) -> dict:
    callers = {}
    n_periods = {}
    for kind in CONTROLLERS:
        callers[kind], n_periods[kind] = kernel_callers(kind)
    for kind in CONTROLLERS:  # warm-up (compilation or cache load, caches, branch predictors)
        for call in callers[kind].values():
            for _ in range(warmup):
                call()
    samples = {k: {name: [] for name in callers[k]} for k in CONTROLLERS}
    # interleave: every repeat runs every (controller, path) once, so a noisy spell on the
    # shared machine hits all of them alike
    for _ in range(repeats):
        for kind in CONTROLLERS:
            for name, call in callers[kind].items():
                samples[kind][name].append(call())
    out = {}
    for kind in CONTROLLERS:
        row = {name: stats(s) for name, s in samples[kind].items()}
        n = n_periods[kind]
        row["n_periods"] = n
        row["ns_per_period_kernel"] = row["a_kernel"]["median_ms"] * 1e6 / n
        row["ns_per_period_simulate"] = row["b_simulate"]["median_ms"] * 1e6 / n
        out[kind] = row
    return out


def cli_command() -> list[str]:
    exe = Path(sys.executable).with_name("antiswing")
    if exe.exists():
        return [str(exe)]
    found = shutil.which("antiswing")
    return [found] if found else [sys.executable, "-m", "antiswing"]


def run_wall(cmd, env) -> tuple[float, str]:
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    dt = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} exited {proc.returncode}: {proc.stderr[-500:]}")
    return dt, proc.stdout


def measure_cli(repeats: int) -> dict:
    """Wall time of the CLI in a fresh numba cache: first call (cold), then ``repeats``."""
    cmd = cli_command() + ["simulate", "exp1", "--json"]
    with tempfile.TemporaryDirectory(prefix="antiswing-bench-numba-") as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache, "MPLBACKEND": "Agg"}
        cold, out = run_wall(cmd, env)
        summary = json.loads(out)
        warm = [run_wall(cmd, env)[0] for _ in range(repeats)]
        python = [run_wall([sys.executable, "-c", "pass"], env)[0] for _ in range(repeats)]
        imp = [run_wall([sys.executable, "-c", "import antiswing.cli"], env)[0]
               for _ in range(repeats)]
    return {"command": " ".join(cmd[-3:]), "cold_first_call_ms": cold * 1e3,
            "warm": stats(warm), "python_startup": stats(python),
            "import_antiswing_cli": stats(imp), "status": summary.get("status")}


# ---------------------------------------------------------------- report
def report(res: dict) -> str:
    lines = []
    m = res["machine"]
    lines.append(f"machine: {m.get('Model name')}, {m.get('CPU(s)')} CPUs; python {m['python']}, "
                 f"numba {m['numba']}, numpy {m['numpy']}; commit {m.get('commit')}"
                 f"{' (src modified)' if m.get('src_dirty') else ''}; load avg "
                 f"{res['loadavg_start'][0]:.2f} -> {res['loadavg_end'][0]:.2f}")
    lines.append(f"exp1: 15 s, T = 1 ms, RK4, 1 substep; medians of {res['repeats']} repeats "
                 "[ms] (p10-p90)")
    hdr = (f"{'controller':<10} {'(a) kernel':>18} {'ns/period':>9} {'run_packed([pr])':>18} "
           f"{'kernel+record':>18} {'(b) simulate':>18}")
    lines.append(hdr)
    lines.append("-" * len(hdr))

    def cell(s):
        return f"{s['median_ms']:6.2f} ({s['p10_ms']:.2f}-{s['p90_ms']:.2f})"

    for kind, row in res["inprocess"].items():
        rec = cell(row["a_kernel_record"]) if "a_kernel_record" in row else "n/a"
        lines.append(f"{kind:<10} {cell(row['a_kernel']):>18} {row['ns_per_period_kernel']:9.0f} "
                     f"{cell(row['a_run_packed']):>18} {rec:>18} {cell(row['b_simulate']):>18}")
    c = res["cli"]
    lines.append("")
    if c is None:
        lines.append("(c) skipped (--no-cli)")
    else:
        lines.append(f"(c) `antiswing {c['command']}` subprocess: cold (empty numba cache) "
                     f"{c['cold_first_call_ms'] / 1e3:.2f} s; warm median of {c['warm']['n']}: "
                     f"{c['warm']['median_ms'] / 1e3:.2f} s "
                     f"({c['warm']['p10_ms'] / 1e3:.2f}-{c['warm']['p90_ms'] / 1e3:.2f})")
        lines.append(f"    baselines: `python -c pass` {c['python_startup']['median_ms']:.0f} ms, "
                     f"`import antiswing.cli` {c['import_antiswing_cli']['median_ms']:.0f} ms")
    lines.append("")
    lines.append("targets (adaptive):")
    for key, label, val in (("a", "(a) kernel", res["inprocess"]["adaptive"]["a_kernel"]),
                            ("b", "(b) simulate", res["inprocess"]["adaptive"]["b_simulate"]),
                            ("c", "(c) CLI warm", c["warm"] if c else None)):
        if val is None:
            continue
        ok = val["median_ms"] <= TARGETS_MS[key]
        lines.append(f"  {label:<13} {val['median_ms']:8.2f} ms  target <= {TARGETS_MS[key]:g} ms"
                     f"  {'MET' if ok else 'NOT MET'}")
        res.setdefault("targets", {})[key] = {"measured_ms": val["median_ms"],
                                              "target_ms": TARGETS_MS[key], "met": ok}
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=25, help="timed repeats per path (>= 20)")
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--cli-repeats", type=int, default=5)
    ap.add_argument("--no-cli", action="store_true", help="skip (c)")
    ap.add_argument("--json", metavar="PATH", help="also write the numbers as JSON")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    res = {"benchmark": "bench_single", "machine": machine_info(), "repeats": args.repeats,
           "loadavg_start": os.getloadavg(),
           "inprocess": measure_inprocess(args.repeats, args.warmup)}
    res["cli"] = None if args.no_cli else measure_cli(args.cli_repeats)
    res["loadavg_end"] = os.getloadavg()
    text = report(res)
    res["wall_s"] = time.perf_counter() - t0
    print(text)
    print(f"\n(bench wall time {res['wall_s']:.0f} s)")
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
