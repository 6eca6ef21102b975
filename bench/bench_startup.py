"""Start-up cost of the command line: ``antiswing simulate exp1 --json`` as a whole process.

(cold)   a first call on an empty numba cache (``NUMBA_CACHE_DIR`` a fresh empty folder):
         every kernel the run needs is compiled and written to the cache;
(warm)   the next calls with that cache: imports plus loading the compiled run;
(import) ``python -c "import antiswing.cli"``; (python) the bare interpreter;
(numba floor) a process that imports numba and loads one trivial ``cache=True`` kernel
         from a warm cache: what any warm call that runs a numba kernel pays at least
         (numba's import, and its target context, whose registries import scipy.linalg
         to probe for BLAS), whatever the package does.

With ``--baseline SRC`` (a second source tree, e.g. a checkout of main before a change:
``--baseline /work/main/src``) both trees are measured round-robin (every repeat runs each
contestant once, in alternating order), so a noisy spell on this shared machine hits both
and the ratios stay side by side.  Wall time and CPU time (user + sys of the child, from
``getrusage``) are both reported: on a loaded machine CPU time is the steadier of the two.

The cold run also lists what it compiled: one numba index file (``*.nbi``) per compiled
function, named after the module and the function.  ``--phases`` adds the split of one
warm call's CPU time (numpy, numba, pydantic, the package's modules, numba's target
context, the cache load and run), measured inside a fresh process.

Campaigns (issue 15, "campaign overhead"), on a warm cache of each tree:

(campaign 2)    ``antiswing campaign exp1 --n 2`` (3 controllers, 15 s): its wall time is
                the fixed part of a campaign call (the kernel runs 6 x 15 s of plant,
                ~20 ms); ``--campaign-repeats`` of them per tree (default 5);
(campaign 2000) ``antiswing campaign exp1 --n 2000 --controllers adaptive,active,smc
                --t-final 15`` end to end, with the split its ``run.json`` records (the
                kernel's wall time ``worker_run_packed_s``, the figures', the rest);
                ``--big N`` of them per tree (default 0: skipped; each takes 10-60 s).
Both trees must write the same ``results.csv`` and ``summary.json`` (checked by digest).

CPU times include the children a run waits for (the figure process of a campaign).
Give the baseline as a copy of the older tree (``git archive <commit> src | tar -x -C
DIR``), not a live checkout: every tree given is byte-compiled first (``compileall``),
so that neither pays for compiling its sources (this machine sets
``PYTHONDONTWRITEBYTECODE``).

Run from the repository root: ``python bench/bench_startup.py [--repeats 5]
[--baseline /path/to/other/src] [--big 3] [--json startup.json]``.  Targets (issue 10):
cold <= 4 s, warm <= 0.7 s on this machine; (issue 15) the fixed part of a campaign call
< 1 s, the 2,000-sample campaign <= 5 s end to end.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]
CMD = [sys.executable, "-m", "antiswing", "simulate", "exp1", "--json"]


def timed(cmd, env) -> tuple[float, float, str]:
    """(wall [s], child CPU user+sys [s], stdout) of one subprocess."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode not in (0, 3):
        raise SystemExit(f"{' '.join(cmd)} failed ({p.returncode}): {p.stderr[-2000:]}")
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    return wall, cpu, p.stdout


def env_for(src: Path, cache: Path | None) -> dict:
    env = dict(os.environ, PYTHONPATH=str(src), MPLBACKEND="Agg")
    if cache is not None:
        env["NUMBA_CACHE_DIR"] = str(cache)
    return env


FLOOR = """from numba import njit


@njit(cache=True)
def f(x):
    return x + 1.0


f(1.0)
"""


def numba_floor(record: dict) -> None:
    with tempfile.TemporaryDirectory(prefix="bench-floor-") as tmp:
        script = Path(tmp) / "floor.py"
        script.write_text(FLOOR)
        env = dict(os.environ, NUMBA_CACHE_DIR=str(Path(tmp) / "cache"))
        timed([sys.executable, str(script)], env)  # compiles and writes the cache
        w, c, _ = timed([sys.executable, str(script)], env)
        record["floor_wall"].append(w)
        record["floor_cpu"].append(c)


PHASES = """import json, resource, sys
def cpu():
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime
marks = [("start", cpu())]
import numpy
marks.append(("import numpy", cpu()))
import numba
marks.append(("import numba", cpu()))
import pydantic
marks.append(("import pydantic", cpu()))
import antiswing.cli
marks.append(("import antiswing.cli", cpu()))
from antiswing.scenario import load_scenario
marks.append(("the package's modules (pydantic models, numba dispatchers)", cpu()))
sc = load_scenario("exp1")
marks.append(("load and validate exp1", cpu()))
from numba.core.registry import cpu_target
cpu_target.target_context.refresh()
marks.append(("numba target context (its registries)", cpu()))
r = sc.simulate("adaptive", record=False)
marks.append(("cache load of run_sampled + the run", cpu()))
sc.simulate("adaptive", record=False)
marks.append(("a second run (the run alone)", cpu()))
json.dump([[b, t1 - t0] for (a, t0), (b, t1) in zip(marks, marks[1:])], sys.stdout)
"""


def phases(src: Path, repeats: int) -> list[tuple[str, float]]:
    """Median CPU time [s] per phase of a warm call, over ``repeats`` fresh processes."""
    with tempfile.TemporaryDirectory(prefix="bench-phases-") as tmp:
        env = env_for(src, Path(tmp) / "cache")
        timed(CMD, env)  # fill the cache
        runs = [json.loads(timed([sys.executable, "-c", PHASES], env)[2])
                for _ in range(repeats)]
    return [(runs[0][i][0], med([r[i][1] for r in runs])) for i in range(len(runs[0]))]


def one_round(src: Path, warm_calls: int, record: dict) -> None:
    with tempfile.TemporaryDirectory(prefix="bench-startup-") as tmp:
        cache = Path(tmp) / "numba-cache"
        env = env_for(src, cache)
        w, c, out = timed(CMD, env)
        record["cold_wall"].append(w)
        record["cold_cpu"].append(c)
        record["compiled"] = sorted(p.name.split("-")[0] for p in cache.rglob("*.nbi"))
        record.setdefault("summary", json.loads(out))
        for _ in range(warm_calls):
            w, c, _ = timed(CMD, env)
            record["warm_wall"].append(w)
            record["warm_cpu"].append(c)
        w, c, _ = timed([sys.executable, "-c", "import antiswing.cli"], env)
        record["import_wall"].append(w)
        record["import_cpu"].append(c)
        w, c, _ = timed([sys.executable, "-c", "pass"], env)
        record["python_wall"].append(w)
        record["python_cpu"].append(c)


SMALL = ["campaign", "exp1", "--n", "2"]
BIG = ["campaign", "exp1", "--n", "2000", "--controllers", "adaptive,active,smc",
       "--t-final", "15"]


def campaign_run(src: Path, cache: Path, args: list, record: dict, key: str) -> None:
    """One campaign as a subprocess on a warm cache: wall, CPU, its run.json split and a
    digest of its results and summary."""
    with tempfile.TemporaryDirectory(prefix="bench-campaign-") as tmp:
        out = Path(tmp) / "c"
        w, c, _ = timed([sys.executable, "-m", "antiswing", *args, "--out", str(out)],
                        env_for(src, cache))
        run = json.loads((out / "run.json").read_text())
        h = hashlib.sha256()
        for name in ("results.csv", "summary.json"):
            h.update((out / name).read_bytes())
    record.setdefault(key, {"wall": [], "cpu": [], "kernel": [], "figures": [],
                            "in_process": [], "digest": set()})
    r = record[key]
    r["wall"].append(w)
    r["cpu"].append(c)
    r["kernel"].append(run["worker_run_packed_s"])
    r["figures"].append(run["figures_s"])
    r["in_process"].append(run["wall_s"])
    r["digest"].add(h.hexdigest())


def med(xs):
    return statistics.median(xs) if xs else float("nan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5, help="cold runs per tree (default 5)")
    ap.add_argument("--warm", type=int, default=3,
                    help="warm calls after each cold run (default 3)")
    ap.add_argument("--baseline", type=Path, default=None,
                    help="a second source tree (its src/ folder) measured side by side")
    ap.add_argument("--json", type=Path, default=None, help="write every number here")
    ap.add_argument("--campaign-repeats", type=int, default=5,
                    help="2-sample campaigns per tree (default 5; 0 skips them)")
    ap.add_argument("--big", type=int, default=0,
                    help="2000 x 3 x 15 s campaigns per tree (default 0: skipped)")
    ap.add_argument("--phases", action="store_true",
                    help="also split a warm call's CPU time by phase (this tree only)")
    args = ap.parse_args(argv)

    trees = {"this": HERE / "src"}
    if args.baseline is not None:
        trees = {"baseline": args.baseline.resolve(), **trees}
    for src in trees.values():  # neither tree pays for compiling its sources
        subprocess.run([sys.executable, "-m", "compileall", "-q", str(src)], check=True)
    keys = ("cold_wall", "cold_cpu", "warm_wall", "warm_cpu", "import_wall", "import_cpu",
            "python_wall", "python_cpu")
    rec = {name: {k: [] for k in keys} for name in trees}
    floor = {"floor_wall": [], "floor_cpu": []}
    load0 = os.getloadavg()
    for i in range(args.repeats):
        order = list(trees) if i % 2 == 0 else list(reversed(trees))
        for name in order:
            one_round(trees[name], args.warm, rec[name])
        numba_floor(floor)
        print(f"round {i + 1}/{args.repeats} done, load {os.getloadavg()[0]:.2f}",
              file=sys.stderr)
    load1 = os.getloadavg()

    print(f"antiswing simulate exp1 --json; medians of {args.repeats} cold and "
          f"{args.repeats * args.warm} warm calls; load average {load0[0]:.2f} -> "
          f"{load1[0]:.2f}")
    print(f"{'tree':10s} {'':6s} {'cold':>8s} {'warm':>8s} {'import cli':>11s} "
          f"{'python':>8s}   [s]")
    for name in trees:
        r = rec[name]
        for kind in ("wall", "cpu"):
            print(f"{name:10s} {kind:6s} {med(r['cold_' + kind]):8.2f} "
                  f"{med(r['warm_' + kind]):8.2f} {med(r['import_' + kind]):11.2f} "
                  f"{med(r['python_' + kind]):8.2f}")
    print(f"{'numba floor':17s} {'':8s} {med(floor['floor_wall']):8.2f} (wall), "
          f"{med(floor['floor_cpu']):.2f} (cpu)")
    if args.baseline is not None:
        b, t = rec["baseline"], rec["this"]
        for kind in ("wall", "cpu"):
            print(f"ratio this/baseline ({kind}): cold "
                  f"{med(t['cold_' + kind]) / med(b['cold_' + kind]):.2f}, warm "
                  f"{med(t['warm_' + kind]) / med(b['warm_' + kind]):.2f}, import "
                  f"{med(t['import_' + kind]) / med(b['import_' + kind]):.2f}")
        same = b.get("summary") == t.get("summary")
        print(f"same JSON summary from both trees: {same}")
    for name in trees:
        print(f"{name}: the cold run compiled {len(rec[name]['compiled'])} functions: "
              + ", ".join(rec[name]["compiled"]))
    split = None
    if args.phases:
        split = phases(trees["this"], max(3, args.repeats))
        print("warm call of this tree, CPU time by phase (medians):")
        for name, t in split:
            print(f"  {t:7.3f} s  {name}")
    camp: dict = {name: {} for name in trees}
    if args.campaign_repeats or args.big:
        with tempfile.TemporaryDirectory(prefix="bench-campaign-cache-") as tmp:
            caches = {name: Path(tmp) / name for name in trees}
            for name in trees:  # compile the batch kernels once per tree
                campaign_run(trees[name], caches[name], SMALL, {}, "warm-up")
            jobs = [("campaign 2", SMALL)] * args.campaign_repeats + \
                [("campaign 2000", BIG)] * args.big
            for i, (key, cmd) in enumerate(jobs):
                order = list(trees) if i % 2 == 0 else list(reversed(trees))
                for name in order:
                    campaign_run(trees[name], caches[name], cmd, camp[name], key)
                print(f"{key} {i + 1}/{len(jobs)} done, load {os.getloadavg()[0]:.2f}",
                      file=sys.stderr)
        print(f"campaigns on a warm cache, medians; load average now "
              f"{os.getloadavg()[0]:.2f}")
        print(f"{'tree':10s} {'campaign':14s} {'wall':>7s} {'cpu':>7s} {'kernel':>7s} "
              f"{'figures':>8s} {'rest':>7s}   [s] (kernel, figures: wall, from run.json; "
              "rest = wall - kernel)")
        for key in ("campaign 2", "campaign 2000"):
            for name in trees:
                r = camp[name].get(key)
                if not r:
                    continue
                rest = med([w - k for w, k in zip(r["wall"], r["kernel"], strict=True)])
                print(f"{name:10s} {key:14s} {med(r['wall']):7.2f} {med(r['cpu']):7.2f} "
                      f"{med(r['kernel']):7.2f} {med(r['figures']):8.2f} {rest:7.2f}")
            if args.baseline is not None and camp["this"].get(key):
                b, t = camp["baseline"][key], camp["this"][key]
                print(f"  {key}: ratio this/baseline wall "
                      f"{med(t['wall']) / med(b['wall']):.2f}, cpu "
                      f"{med(t['cpu']) / med(b['cpu']):.2f}; same results.csv and "
                      f"summary.json from both trees and every repeat: "
                      f"{len(b['digest'] | t['digest']) == 1}")
        for name in trees:
            for r in camp[name].values():
                r["digest"] = sorted(r["digest"])
    if args.json:
        out = {"phases": split, "campaigns": camp,"load_start": load0, "load_end": load1, "repeats": args.repeats,
               "warm": args.warm, "trees": {n: str(p) for n, p in trees.items()},
               "results": rec, "numba_floor": floor}
        args.json.write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
