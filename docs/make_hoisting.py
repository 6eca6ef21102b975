"""Regenerate the table and figures of docs/HOISTING.md: the paper's three laws and PD,
gains unchanged, on the hoisting crane of ``transport-lower`` and ``transport-lift`` over
hoist speeds (sampled at 1 kHz, ideal sensors and drive), each beside the same move with
the rope held at its start length (``hoist.locked = true``: the fixed-rope crane).

Usage::

    python docs/make_hoisting.py            # print the table, write the two figures
    python docs/make_hoisting.py --no-figures
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from antiswing.plotting import plot_result
from antiswing.scenario import load_scenario

LAWS = ("adaptive", "active", "smc", "pd")
SPEEDS = (0.1, 0.25, 0.5)
FIG = Path(__file__).parent / "figures"


def _row(name: str, kind: str, speed: float | None) -> str:
    over = {"hoist.locked": True} if speed is None else {"hoist.speed": speed}
    r = load_scenario(name, over).simulate(kind)
    tel = r.telemetry
    m = r.metrics
    late = r.time >= r.time[-1] - 5.0
    resid = float(np.max(np.abs(r.theta_deg[late])))
    lab = "locked" if speed is None else f"{speed:g}"
    return (f"| {name} | {kind} | {lab} | {r.status} | {m['max_abs_x']:.4f} | "
            f"{'yes' if m['violated'] else 'no'} | {m['max_abs_theta_deg']:.2f} | {resid:.3f} | "
            f"{1e3 * m['final_error']:+.1f} | {tel['rope_length'][-1]:.4f} | "
            f"{np.min(tel['rope_tension']):.2f} | {np.max(np.abs(tel['hoist_force'])):.1f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-figures", action="store_true")
    args = ap.parse_args()
    print("| scenario | law | hoist speed [m/s] | status | max abs x [m] | violated | "
          "max abs theta [deg] | max abs theta, last 5 s [deg] | final error [mm] | "
          "l at 15 s [m] | min tension [N] | max abs F_l [N] |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name in ("transport-lower", "transport-lift"):
        for kind in LAWS:
            for speed in (None, *SPEEDS):
                print(_row(name, kind, speed))
    if not args.no_figures:
        for name in ("transport-lower", "transport-lift"):
            runs = [load_scenario(name).simulate(k) for k in LAWS]
            plot_result(runs, path=FIG / f"hoist_{name}.png",
                        title=f"{name}: the paper's laws and PD, gains unchanged, hoist "
                              "speed 0.25 m/s")
            print(f"wrote {FIG / f'hoist_{name}.png'}")


if __name__ == "__main__":
    main()
