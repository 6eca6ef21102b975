"""Attack the rail guard: adversarial laws against the guard's own worst cases, with search.

For every family of :data:`antiswing.controllers.attack.FAMILIES` (constant push towards
the rail, bang-bang, swing pumping at the pendulum frequency by a sine and by feedback,
relay with hysteresis, random, brake-brake-push, NaN/inf commands, a stiff PD to a target
beyond the rail) it runs

1. ``--n0`` random attacks: genes uniform in [0, 1]^N_GENES, each decoding to a guarded
   run (:func:`antiswing.controllers.attack.attack_overrides`: plants at the ends of the
   guard's ranges, force limits from 1.02x the lowest the guard accepts, 10 Hz-1 kHz,
   jitter to 99 % of the period, drive and measurement delays, coarse encoders, kicks,
   starts at rest 0.5-50 mm from -chi, starts with the swing at its bound);
2. ``--rounds`` rounds of local search: the ``--keep`` attacks with the smallest margin
   ``chi - max |x|`` among the runs inside the guard's stated bounds are perturbed
   (Gaussian, sigma halved each round from 0.15) into ``--children`` new attacks each.

Every run goes through :func:`antiswing.engine.run_packed` (the compiled sampled loop with
the guard, 2 s horizon by default).  Per family it reports: runs, runs inside the stated
bounds (no flag of a left bound: 1, 2, 4, 8, 16, 32, 256, nor the run-time check 512 of
the two-sided hypothesis), the worst margin inside, runs inside that left the rail (must
be 0), runs inside with flag 64 or 128 (must be 0), the runs flagged 512 and how many of
them left the rail, and runs ended by a non-finite command.

Run: ``nohup python bench/bench_guard_attack.py --json attack.json > attack.log &``
(about 200,000 runs with the defaults; ~15-30 min on 2 shared cores).

``--hoist``: the same families on the hoisting crane (bundled ``transport-lower``, the
digital loop of :func:`antiswing.loop.run_crane`, one run at a time): each
attack has ``N_HOIST_GENES`` more genes for a hoist move
(:func:`antiswing.controllers.attack.hoist_attack_overrides`: lowering from the short end
or lifting from the long end of the rope's travel, top speeds 0.1-1 m/s, accelerations
0.5-1.8 m/s^2, timed anywhere in the run), and the moving rope's flags (1024: the rope
left ``guard.rope_length``, 2048: its acceleration left ``guard.hoist_acceleration``)
count as left bounds.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time

import numpy as np

import antiswing as asw
from antiswing.controllers.attack import (
    FAMILIES,
    N_GENES,
    N_HOIST_GENES,
    pack_attack,
    run_hoist_attack,
)
from antiswing.engine import run_packed
from antiswing.metrics import M_CHI, M_G_FLAGS, M_MAX_ABS_X, M_VIOLATED
from antiswing.status import STATUS_NAMES

#: flags of a left bound (and the two-sided hypothesis, 512; the moving rope's 1024 and
#: 2048 on the hoisting crane); 64 and 128 are failures
BOUND_FLAGS = 1 | 2 | 4 | 8 | 16 | 32 | 256 | 512 | 1024 | 2048


def evaluate_hoist(base, family, genes, t_final):
    """The hoisting crane's attacks ``genes`` (rows of N_GENES + N_HOIST_GENES), one run at
    a time; the same per-run arrays as :func:`evaluate`."""
    out = {"margin": [], "flags": [], "violated": [], "status": [], "reason": []}
    for g in genes:
        r = run_hoist_attack(base, family, g[:N_GENES], g[N_GENES:], t_final)
        acc = r.info["accumulator"]
        out["margin"].append(acc[M_CHI] - acc[M_MAX_ABS_X])
        out["flags"].append(int(acc[M_G_FLAGS]))
        out["violated"].append(acc[M_VIOLATED] != 0.0)
        out["status"].append(STATUS_NAMES.index(r.status))
        out["reason"].append(r.info["reason"])
    return {k: np.array(v) for k, v in out.items()}


def evaluate(base, family, genes, t_final, chunk=4000):
    """Run the attacks ``genes`` (rows); returns a dict of per-run arrays."""
    if base.has_hoist:
        return evaluate_hoist(base, family, genes, t_final)
    out = {"margin": [], "flags": [], "violated": [], "status": [], "reason": []}
    for i in range(0, len(genes), chunk):
        runs = [pack_attack(base, family, g, t_final) for g in genes[i:i + chunk]]
        acc, status = run_packed(runs)
        out["margin"].append(acc[:, M_CHI] - acc[:, M_MAX_ABS_X])
        out["flags"].append(acc[:, M_G_FLAGS].astype(np.int64))
        out["violated"].append(acc[:, M_VIOLATED] != 0.0)
        out["status"].append(status[:, 0])
        out["reason"].append(status[:, 1])
    return {k: np.concatenate(v) for k, v in out.items()}


def summarize_family(res):
    inside = (res["flags"] & BOUND_FLAGS) == 0
    margin_in = res["margin"][inside]
    return {
        "runs": int(len(res["margin"])),
        "inside": int(inside.sum()),
        "worst_margin_inside_m": float(margin_in.min()) if margin_in.size else None,
        "violations_inside": int((res["violated"] & inside).sum()),
        "flag64_inside": int((((res["flags"] & 64) != 0) & inside).sum()),
        "flag128_inside": int((((res["flags"] & 128) != 0) & inside).sum()),
        "conflict512": int(((res["flags"] & 512) != 0).sum()),
        "conflict512_left_rail": int((((res["flags"] & 512) != 0) & res["violated"]).sum()),
        "start_flag256": int(((res["flags"] & 256) != 0).sum()),
        "rope_flag1024": int(((res["flags"] & 1024) != 0).sum()),
        "rope_flag2048": int(((res["flags"] & 2048) != 0).sum()),
        "violations_all": int(res["violated"].sum()),
        "nonfinite_command_stops": int((res["reason"] == 4).sum()),
    }


def attack_family(base, family, rng, n0, rounds, keep, children, t_final, log):
    genes = rng.random((n0, N_GENES + (N_HOIST_GENES if base.has_hoist else 0)))
    res = evaluate(base, family, genes, t_final)
    all_genes, all_res = [genes], [res]
    sigma = 0.15
    for rnd in range(rounds):
        G = np.concatenate(all_genes)
        R = {k: np.concatenate([r[k] for r in all_res]) for k in all_res[0]}
        inside = (R["flags"] & BOUND_FLAGS) == 0
        idx = np.flatnonzero(inside)
        if idx.size == 0:
            break
        worst = idx[np.argsort(R["margin"][idx])[:keep]]
        parents = G[worst]
        kids = np.repeat(parents, children, axis=0)
        kids = np.clip(kids + sigma * rng.standard_normal(kids.shape), 0.0, 1.0)
        res = evaluate(base, family, kids, t_final)
        all_genes.append(kids)
        all_res.append(res)
        log(f"  {family} round {rnd + 1}: sigma {sigma:.3g}, worst inside margin so far "
            f"{float(R['margin'][worst[0]]) * 1e3:.4g} mm")
        sigma *= 0.5
    R = {k: np.concatenate([r[k] for r in all_res]) for k in all_res[0]}
    G = np.concatenate(all_genes)
    s = summarize_family(R)
    inside = (R["flags"] & BOUND_FLAGS) == 0
    if inside.any():
        i = np.flatnonzero(inside)[np.argmin(R["margin"][inside])]
        s["worst_genes"] = [float(v) for v in G[i]]
    bad = np.flatnonzero(inside & (R["violated"] | ((R["flags"] & (64 | 128)) != 0)))
    s["counterexamples"] = [[float(v) for v in G[i]] for i in bad[:20]]
    return s


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n0", type=int, default=12000, help="random attacks per family")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--keep", type=int, default=40, help="worst attacks refined per round")
    ap.add_argument("--children", type=int, default=50)
    ap.add_argument("--t-final", type=float, default=2.0)
    ap.add_argument("--seed", type=int, default=20261215)
    ap.add_argument("--families", default=",".join(FAMILIES))
    ap.add_argument("--json", default=None)
    ap.add_argument("--hoist", action="store_true",
                    help="attack the hoisting crane (transport-lower) instead")
    a = ap.parse_args(argv)
    rng = np.random.default_rng(a.seed)
    base = asw.load_scenario("transport-lower" if a.hoist else "exp1")
    t0 = time.time()

    def log(msg):
        print(f"[{time.time() - t0:7.1f} s] {msg}", flush=True)

    out = {}
    for fam in a.families.split(","):
        out[fam] = attack_family(base, fam, rng, a.n0, a.rounds, a.keep, a.children,
                                 a.t_final, log)
        log(f"{fam}: {json.dumps({k: v for k, v in out[fam].items() if 'genes' not in k and k != 'counterexamples'})}")
    total = sum(v["runs"] for v in out.values())
    print()
    print("| family | runs | inside the stated bounds | worst margin inside [mm] | left the "
          "rail inside | flag 64 inside | flag 128 inside | limit conflict (512): runs / left "
          "the rail | start flagged (256) | rope flagged (1024 / 2048) | stopped on a "
          "non-finite command |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for fam, s in out.items():
        wm = s["worst_margin_inside_m"]
        print(f"| {fam} | {s['runs']} | {s['inside']} | "
              f"{'-' if wm is None else f'{wm * 1e3:.4g}'} | {s['violations_inside']} | "
              f"{s['flag64_inside']} | {s['flag128_inside']} | {s['conflict512']} / "
              f"{s['conflict512_left_rail']} | "
              f"{s['start_flag256']} | {s['rope_flag1024']} / {s['rope_flag2048']} | "
              f"{s['nonfinite_command_stops']} |")
    print(f"\ntotal runs: {total}, wall {time.time() - t0:.0f} s")
    if a.json:
        try:
            commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True,
                                    text=True, check=False).stdout.strip()
        except OSError:
            commit = ""
        meta = {"args": vars(a), "total_runs": total, "wall_s": time.time() - t0,
                "machine": platform.platform(), "python": sys.version.split()[0],
                "commit": commit, "loadavg": os.getloadavg()}
        with open(a.json + ".tmp", "w") as fh:
            json.dump({"meta": meta, "families": out}, fh, indent=1)
        os.replace(a.json + ".tmp", a.json)


if __name__ == "__main__":
    main()
