"""Regenerate the tables of docs/LEADERBOARD.md: ``antiswing benchmark exp1`` (rail
friction f_r0 = 0.5 N, as the digital study's baseline) at every level, every safety
layer and the eight default controllers (benchmark.DEFAULT_CONTROLLERS, the nonlinear
MPC included), with fixed seeds.

Usage::

    nice -n 10 python docs/make_leaderboard.py          # rewrite the marked blocks
    python docs/make_leaderboard.py --n 8 --n-slow 2    # smaller (the doc states N)

The benchmark's own folder (campaigns, results.parquet, summary.json, figures) goes to
``results/leaderboard-doc`` (replaced); the two figures are copied to ``docs/figures``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from make_sensitivity import replace_block  # noqa: E402

from antiswing.benchmark import leaderboard_markdown, run_benchmark  # noqa: E402

SEED = 20260613
OVERRIDES = {"friction.static": 0.5}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=32)
    ap.add_argument("--n-slow", type=int, default=8)
    ap.add_argument("--t-final", type=float, default=10.0)
    ap.add_argument("--out", default="results/leaderboard-doc")
    ap.add_argument("--from-summary", action="store_true",
                    help="rewrite the doc from OUT/summary.json (no new run)")
    args = ap.parse_args()
    if args.from_summary:
        res = json.loads((Path(args.out) / "summary.json").read_text())
        args.n, args.n_slow, args.t_final = res["n"], res["n_slow"], res["t_final"]
    else:
        res = run_benchmark("exp1", args.out, n=args.n, n_slow=args.n_slow, seed=SEED,
                            t_final=args.t_final, overrides=OVERRIDES, overwrite=True)
    from antiswing.io import atomic_write_text

    here = Path(__file__).parent
    (here / "figures").mkdir(exist_ok=True)
    for name in ("move_vs_swing.png", "violations.png"):
        shutil.copyfile(Path(args.out) / "figures" / name, here / "figures" /
                        f"leaderboard_{name}")
    md = leaderboard_markdown(res).split("\n", 2)[2]  # without its title line
    setting = (f"`antiswing benchmark exp1 --n {args.n} --n-slow {args.n_slow} --t-final "
               f"{args.t_final:g} --seed {SEED} --set friction.static=0.5` "
               f"({res['wall_s'] / 60:.1f} min wall time under `nice -n 10` on the shared "
               "2-core machine)")
    doc = here / "LEADERBOARD.md"
    text = doc.read_text(encoding="utf-8")
    text = replace_block(text, "leaderboard_setting", setting)
    text = replace_block(text, "leaderboard_tables", md)
    atomic_write_text(doc, text)
    print(json.dumps(res["safety_rates"], indent=1))


if __name__ == "__main__":
    main()
