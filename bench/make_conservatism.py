"""The guard's conservatism near the rail: chi - max x and the final error for targets at
chi - 1, 5 and 20 mm (docs/GUARD.md, "Closer to the rail").

Experiment 1 (M 7 kg, m 1 kg, l 0.8 m, 1 kHz, 15 s) without friction (with the
4.4 N of Experiment 1 every law stalls 35-400 mm short within 15 s, far outside the
guard's reach: the table would show the friction, not the guard), with the target
x_f = 0.3 m and the rail limit chi = x_f + clearance, a drive limited to 30 N, the guard
on with its default ranges; for each controller (adaptive, active, smc, pd), with ideal
sensors and with an encoder of 1e-5 m and a 5 ms filtered-difference velocity estimate
(derived error bound), the PD with k_p = 50 N/m, k_d = 40 N s/m, the start at rest at
x = -0.28 m (at least 21 mm from -chi, so that every start is certified), without the
guard, with the guard's observer off (``guard.observer = false``, the guard before issue
11's last point) and on.  Deterministic: every run uses seed 0.

Usage::

    python bench/make_conservatism.py            # print the markdown table
    python bench/make_conservatism.py --json out.json
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor

KINDS = ("adaptive", "active", "smc", "pd")
CLEARANCES_MM = (1.0, 5.0, 20.0)
#: a PD that overshoots the target by 5-7 mm unguarded with a swing (13.9 deg) inside the
#: guard's 15 deg bound (a stiffer one swings beyond it and the guard fails safe)
PD_GAINS = {"controller.pd.k_p": 50.0, "controller.pd.k_d": 40.0}
SENSORS = {
    "ideal": {},
    "encoder 1e-5 m + 5 ms filter": {"sensors.encoder_resolution": 1e-5,
                                      "sensors.velocity_filter": 0.005},
}


def run(task):
    """One guarded run, metrics only: ``task = (kind, clearance_mm, sensors, observer)``."""
    from antiswing.scenario import load_scenario

    kind, clearance_mm, sensors, observer = task
    over = {"guard.enabled": observer is not None, "guard.observer": bool(observer),
            "drive.force_limit": 30.0,
            "friction.static": 0.0, "friction.quadratic": 0.0,
            "rail.limit": 0.3 + clearance_mm * 1e-3, "initial.position": -0.28,
            "rail.hard_stop": 0.8 + clearance_mm * 1e-3, "simulation.seed": 0,
            **PD_GAINS, **SENSORS[sensors]}
    m = load_scenario("exp1", over).simulate(kind, record=False).metrics
    return {"kind": kind, "clearance_mm": clearance_mm, "sensors": sensors,
            "observer": observer, "upper_margin": m["upper_margin"],
            "final_error": m["final_error"], "violated": m["violated"],
            "assumptions_ok": m["guard_assumptions_ok"],
            "violations": m["guard_violations"], "interventions": m["guard_interventions"]}


def tasks():
    return [(kind, c, s, obs) for s in SENSORS for kind in KINDS for c in CLEARANCES_MM
            for obs in (None, False, True)]


def table(rows) -> str:
    by = {(r["kind"], r["clearance_mm"], r["sensors"], r["observer"]): r for r in rows}
    head = ("| sensors | controller | "
            + " | ".join(f"target chi - {c:g} mm: unguarded; guard before -> after [mm]"
                         for c in CLEARANCES_MM) + " |")
    lines = ["Each cell: chi - max x / final error [mm]; negative chi - max x: the run left "
             "the rail.", "", head, "|---|---|" + "---|" * len(CLEARANCES_MM)]
    for s in SENSORS:
        for kind in KINDS:
            cells = []
            for c in CLEARANCES_MM:
                u = by[kind, c, s, None]
                b, a = by[kind, c, s, False], by[kind, c, s, True]

                def cell(r):
                    flag = "" if r["assumptions_ok"] in (True, None) else " (flagged)"
                    return (f"{r['upper_margin'] * 1e3:.3g} / {r['final_error'] * 1e3:+.3g}"
                            f"{flag}")
                cells.append(f"{cell(u)}; {cell(b)} -> **{cell(a)}**")
            lines.append(f"| {s} | {kind} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", default=None)
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args(argv)
    with ProcessPoolExecutor(max_workers=a.workers) as ex:
        rows = list(ex.map(run, tasks()))
    print(table(rows))
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
