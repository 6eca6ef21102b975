"""A user's compiled law against the built-in one it copies: speed and bit-identity.

Issue 12's target: a user law equal to the built-in PD (``examples/compiled_pd.py:MyPD``,
the same law and default gains) runs a 2,000-sample campaign within 1.3x of the built-in
PD's time, and gives bit-identical metrics.

Measured, round-robin (each repeat runs both contestants, in alternating order, so a
noisy spell on this shared machine hits both and the ratio stays side by side):

1. ``run_packed`` alone on the campaign's packed runs (the compiled batch kernel, all
   cores): 2,000 samples of exp1 (15 s at 1 kHz, 30 M controller periods) per law.
2. ``asw.run_campaign`` in-process, figures off (design, packing, kernel, checkpoints,
   results and statistics): the whole campaign call.

Both laws' loops are compiled and loaded (a warm-up run) before timing.  The metrics of
every sample are compared bit for bit (accumulators of [1], the result tables of [2]).

Usage::

    python bench/bench_user_law.py [--repeats 5] [--n 2000] [--json user_law.json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
VARY = {"plant.payload_mass": (0.5, 3.0), "plant.rope_length": (0.4, 1.5),
        "friction.static": (0.0, 5.0)}
USER = f"{ROOT / 'examples' / 'compiled_pd.py'}:MyPD"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)

    import antiswing as asw
    from antiswing.campaign import _tasks as tasks_of
    from antiswing.campaign import build_spec, make_design, pack_chunk
    from antiswing.engine import run_packed

    print(f"load average {os.getloadavg()[0]:.2f}; {os.cpu_count()} cores; n = {args.n}")
    runs = {}
    for label, ref in (("pd", "pd"), ("my-pd", USER)):
        spec = build_spec("exp1", n=args.n, controllers=ref,
                          vary=[f"{k}={lo}:{hi}" for k, (lo, hi) in VARY.items()], seed=1)
        design = make_design(spec)
        tasks = tasks_of(spec, design, args.n, [0])
        runs[label] = pack_chunk(tasks[0])
        run_packed(runs[label][:4])  # compile or load the law's batch loop
    periods = sum(r.n_periods for r in runs["pd"])

    kernel = {"pd": [], "my-pd": []}
    whole = {"pd": [], "my-pd": []}
    acc_same = table_same = True
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(args.repeats):
            order = ("pd", "my-pd") if rep % 2 == 0 else ("my-pd", "pd")
            accs = {}
            for label in order:
                t0 = time.perf_counter()
                accs[label], _ = run_packed(runs[label])
                kernel[label].append(time.perf_counter() - t0)
            acc_same &= accs["pd"].tobytes() == accs["my-pd"].tobytes()  # bits, NaN slots too
            tables = {}
            for label in order:
                ref = "pd" if label == "pd" else USER
                t0 = time.perf_counter()
                camp = asw.run_campaign("exp1", n=args.n, out=Path(tmp) / f"{label}-{rep}",
                                        controllers=ref, vary=VARY, seed=1, figures=False)
                whole[label].append(time.perf_counter() - t0)
                tables[label] = camp.to_pandas().drop(columns=["controller"])
            table_same &= bool(tables["pd"].equals(tables["my-pd"]))
            print(f"repeat {rep + 1}/{args.repeats}: kernel pd {kernel['pd'][-1]:.2f} s, "
                  f"my-pd {kernel['my-pd'][-1]:.2f} s; campaign pd {whole['pd'][-1]:.2f} s, "
                  f"my-pd {whole['my-pd'][-1]:.2f} s", flush=True)

    def med(v):
        return statistics.median(v)

    out = {
        "n": args.n, "periods_per_law": periods, "repeats": args.repeats,
        "kernel_s": {k: med(v) for k, v in kernel.items()},
        "campaign_s": {k: med(v) for k, v in whole.items()},
        "kernel_ratio": med([b / a for a, b in zip(kernel["pd"], kernel["my-pd"],
                                                   strict=True)]),
        "campaign_ratio": med([b / a for a, b in zip(whole["pd"], whole["my-pd"],
                                                     strict=True)]),
        "bit_identical_accumulators": acc_same, "bit_identical_tables": table_same,
        "load_after": os.getloadavg()[0],
    }
    print(f"\n{args.n} samples, {periods / 1e6:.0f} M periods per law; medians of "
          f"{args.repeats} (ratio = median of per-repeat my-pd / pd)")
    print(f"  run_packed      pd {out['kernel_s']['pd']:.2f} s   my-pd "
          f"{out['kernel_s']['my-pd']:.2f} s   ratio {out['kernel_ratio']:.3f}")
    print(f"  run_campaign    pd {out['campaign_s']['pd']:.2f} s   my-pd "
          f"{out['campaign_s']['my-pd']:.2f} s   ratio {out['campaign_ratio']:.3f}  "
          f"(target <= 1.3)")
    print(f"  bit-identical: accumulators {acc_same}, result tables {table_same}")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n")
    return 0 if (acc_same and table_same) else 1


if __name__ == "__main__":
    sys.exit(main())
