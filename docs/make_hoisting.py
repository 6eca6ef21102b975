"""Regenerate the table and figures of docs/HOISTING.md: the paper's three laws and PD,
gains unchanged, on the hoisting crane of ``transport-lower`` and ``transport-lift`` over
hoist speeds (sampled at 1 kHz, ideal sensors and drive), each beside the same move with
the rope held at its start length (``hoist.locked = true``: the fixed-rope crane).

Usage::

    python docs/make_hoisting.py            # print the table, write the two figures
    python docs/make_hoisting.py --no-figures
    python docs/make_hoisting.py --shaper   # only the table of the shaper on the hoist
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


def shaper_table() -> None:
    """The input-shaped S-curve (docs/BASELINES.md) on the hoisting crane: its impulses
    tuned to the measured rope at every period against tuned to the nominal l(0) (the rope
    slot switched off), over shapers and hoist speeds; the load's residual sway is
    max |l sin theta| from 6 s to 12 s, after every move has ended."""
    from antiswing.controllers.shaping import H_ROPE, ShapedReferenceController

    print("| scenario | shaper | hoist speed [m/s] | residual sway [mm]: following / nominal "
          "| peak swing [deg]: following / nominal | final error [mm]: following |")
    print("|---|---|---|---|---|---|")
    for name in ("transport-lower", "transport-lift"):
        for shaper in ("zv", "zvd", "none"):
            for speed in SPEEDS:
                cells = []
                for slot in (H_ROPE, None):
                    ShapedReferenceController.measured_rope_slot = slot
                    r = load_scenario(name, {"hoist.speed": speed, "simulation.t_final": 12.0,
                                             "controller.shaper.shaper": shaper}
                                      ).simulate("shaper")
                    after = r.time >= 6.0
                    sway = np.abs(r.telemetry["rope_length"][after] * np.sin(r.state[after, 2]))
                    cells.append((1e3 * float(np.max(sway)), r.metrics["max_abs_theta_deg"],
                                  1e3 * r.metrics["final_error"]))
                ShapedReferenceController.measured_rope_slot = H_ROPE
                (fs, fp, fe), (ns, np_, _) = cells
                print(f"| {name} | {shaper} | {speed:g} | {fs:.1f} / {ns:.1f} | "
                      f"{fp:.2f} / {np_:.2f} | {fe:+.2f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-figures", action="store_true")
    ap.add_argument("--shaper", action="store_true", help="only the shaper's table")
    args = ap.parse_args()
    if args.shaper:
        shaper_table()
        return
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
