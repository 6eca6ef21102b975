"""Re-tune the paper's three laws for the exp1 crane on a typical drive (docs/TUNING.md).

Issue 16 asks whether the ranking of Table 1 survives fair tuning.  Each of adaptive,
active and smc is tuned by ``antiswing tune`` (CMA-ES, common random numbers) on the same
paired design: the exp1 crane with the paper's friction (f_r0 = 4.4 N, k_r = -0.5), payload
0.5-3 kg and rope 0.6-1.0 m, on a typical drive (50 N force limit, 10 ms first-order lag,
encoder 1e-5 m, velocity by a 5 ms filtered difference, 1 kHz), then validated on a fresh
design with fresh seeds.  Deterministic (seeds fixed); about 10-20 minutes on this machine.

Usage: ``python docs/make_tuning.py [--n 32] [--budget 40] [--validation-n 100]
[--max-swing-deg D] [--out results/tuning]``; writes docs/TUNING.md's tables to stdout and the tuning folders
into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

DRIVE = {"drive.force_limit": 50.0, "drive.lag": 0.01, "sensors.encoder_resolution": 1e-5,
         "sensors.velocity_filter": 0.005}
VARY = ["plant.payload_mass=0.5:3", "plant.rope_length=0.6:1.0"]
LAWS = ("adaptive", "active", "smc")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=32)
    ap.add_argument("--budget", type=int, default=40)
    ap.add_argument("--validation-n", type=int, default=100)
    ap.add_argument("--out", type=Path, default=Path("results/tuning"))
    ap.add_argument("--max-swing-deg", type=float, default=None)
    args = ap.parse_args()
    from antiswing.tune import run_tune

    rows = {}
    for law in LAWS:
        t0 = time.perf_counter()
        r = run_tune("exp1", law, args.out / law, vary=VARY, n=args.n, budget=args.budget,
                     validation_n=args.validation_n, seed=2026, overrides=DRIVE,
                     max_swing_deg=args.max_swing_deg,
                     overwrite=True, progress=False)
        rows[law] = r
        print(f"{law}: {time.perf_counter() - t0:.0f} s", flush=True)
    (args.out / "all.json").write_text(json.dumps(rows, indent=2, default=lambda o: None))

    def fmt(v):
        return "n/a" if v is None else f"{v:.2f}"

    print("\n| law | gains (default -> tuned) | p90 settling, validation: default -> "
          "tuned [s] | violations (validation): default -> tuned | unsettled: default -> "
          "tuned | peak swing [deg] | evaluations | wall [s] |")
    print("|---|---|---|---|---|---|---|---|")
    for law, r in rows.items():
        g = ", ".join(f"{x['name']} {x['default']:.4g} -> {r['best']['gains'][x['name']]:.4g}"
                      for x in r["gains"])
        vd, vt = r["validation"]["default"], r["validation"]["tuned"]
        print(f"| {law} | {g} | {fmt(vd['objective'])} -> {fmt(vt['objective'])} | "
              f"{vd['violations']}/{vd['n']} -> {vt['violations']}/{vt['n']} | "
              f"{vd['unsettled']} -> {vt['unsettled']} | {fmt(vd['max_swing_deg'])} -> "
              f"{fmt(vt['max_swing_deg'])} | {r['evaluations']} | {r['wall_s']:.0f} |")


if __name__ == "__main__":
    main()
