"""The price table of docs/GUARD.md ("The price, measured") from a guarded digital study.

Make the study first (about 37,200 runs of 15 s)::

    antiswing study digital exp1 --n 200 --guard --out results/study-guard
    python bench/make_price_table.py results/study-guard/study.json

It prints the totals over every level (guarded runs, how many left the rail with and
without the guard, how many were outside the guard's assumptions) and, for the levels
the document shows, the table: violations without -> with the guard, runs outside the
guard's assumptions, and the paired differences guarded - unguarded (mean with the
study's 95 % bootstrap interval) of the settling time, the largest swing, the absolute
final error and the largest force.
"""

from __future__ import annotations

import argparse
import json

#: (factor, level) rows shown in docs/GUARD.md
ROWS = (("rate", "100 Hz"), ("rate", "1000 Hz"), ("rate", "10000 Hz"),
        ("force_limit", "12 N"), ("encoder", "10 um"), ("delay", "10 ms"),
        ("jitter", "0.9 ms"), ("friction", "0 N"), ("friction", "1 N"))


def _ci(p, scale=1.0):
    if p["mean"] is None:
        return "-"
    if p["ci"] is None:
        return f"{scale * p['mean']:+.3g}"
    return f"{scale * p['mean']:+.3g} [{scale * p['ci'][0]:+.3g}, {scale * p['ci'][1]:+.3g}]"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("study_json")
    ap.add_argument("--all", action="store_true", help="every level, not only ROWS")
    a = ap.parse_args(argv)
    with open(a.study_json) as fh:
        d = json.load(fh)
    runs = left_g = left_u = outside = 0
    for f in d["factors"].values():
        for lv in f["levels"]:
            for name, g in lv["guarded"].items():
                u = lv["controllers"][name]
                runs += g["runs"]
                left_g += g["violations"]
                left_u += u["violations"]
                outside += g.get("guard_outside", 0)
    print(f"guarded runs: {runs}; left the rail with the guard: {left_g} (without: "
          f"{left_u}); outside the guard's assumptions: {outside}")
    print()
    print("| level | controller | violated without -> with guard | outside assumptions | "
          "d settling [s] | d max swing [deg] | d abs final error [mm] | d max abs F [N] |")
    print("|---|---|---|---|---|---|---|---|")
    for key, f in d["factors"].items():
        for lv in f["levels"]:
            if not a.all and (key, lv["level"]) not in ROWS:
                continue
            for name, g in lv["guarded"].items():
                u = lv["controllers"][name]
                pr = lv["price"][name]
                print(f"| {f['label']}: {lv['level']} | {name} | "
                      f"{100 * u['violation_rate']:.1f} % -> {100 * g['violation_rate']:.1f} % "
                      f"| {g.get('guard_outside', 0)} | {_ci(pr['settling_time'])} | "
                      f"{_ci(pr['max_abs_theta_deg'])} | {_ci(pr['abs_final_error'], 1e3)} | "
                      f"{_ci(pr['max_abs_force'])} |")


if __name__ == "__main__":
    main()
