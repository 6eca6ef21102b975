"""Counterexample search for the MPCs' rail claim: in the nominal loop (exp1 without
friction, plant = model, 1 kHz), a run whose solves all succeed never comes closer to chi
than ``rail_margin - |xddot|max (Ts/2)^2 / 8`` (the NMPC bounds x at the nodes and at the
middles of its intervals; 0.5 mm - 0.36 mm at the defaults).

Two random designs of starts (seeded numpy Generators), each run by the controller
``--controller`` (nmpc or mpc) for ``--t-final`` seconds:

* ``wide``: x0 in [-0.2, 0.28] m, xdot0 in [0, 1] m/s towards +chi, theta0 in +-10 deg,
  thetadot0 in +-20 deg/s;
* ``edge``: x0 in [0.1, 0.29] m and xdot0 = (0.5..0.95) sqrt(2 a room) with a = 3.7 m/s^2,
  i.e. near the edge of what 30 N can stop (on 8 kg: 3.75 m/s^2).

Prints every run that fell back or came within 0.3 mm of chi, the closest approach over
the runs without a fallback, and for the runs with fallbacks whether the start could be
braked at all (braking distance ``xdot0^2 / (2 * 3.75 m/s^2)`` against the room to
``chi - margin``).  Nothing is asserted.

Usage::

    python bench/search_nmpc_rail.py [--controller nmpc] [--n 40] [--seed 1]
"""

from __future__ import annotations

import argparse

import numpy as np

A_BRAKE = 30.0 / 8.0  # [m/s^2] the force limit over M + m


def starts(design: str, rng: np.random.Generator, n: int):
    for _ in range(n):
        if design == "wide":
            x0, v0 = rng.uniform(-0.2, 0.28), rng.uniform(0.0, 1.0)
        else:
            x0 = rng.uniform(0.1, 0.29)
            v0 = np.sqrt(2 * 3.7 * (0.3015 - x0)) * rng.uniform(0.5, 0.95)
        yield x0, v0, rng.uniform(-10, 10), rng.uniform(-20, 20)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--controller", default="nmpc", choices=("nmpc", "mpc"))
    ap.add_argument("--n", type=int, default=40, help="starts per design")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--t-final", type=float, default=2.0)
    args = ap.parse_args()
    from antiswing.scenario import load_scenario

    closest = np.inf
    counts = {"runs": 0, "fallback_runs": 0, "violated": 0, "violated_without_fallback": 0}
    for d, design in enumerate(("wide", "edge")):
        rng = np.random.default_rng(np.random.SeedSequence(args.seed, spawn_key=(d,)))
        for x0, v0, th, w in starts(design, rng, args.n):
            sc = load_scenario("exp1", {
                "friction.static": 0.0, "friction.quadratic": 0.0,
                "simulation.t_final": args.t_final, "initial.position": float(x0),
                "initial.velocity": float(v0), "initial.swing_deg": float(th),
                "initial.swing_rate_deg_s": float(w)})
            ctrl = sc.make_controller(args.controller)
            res = sc.simulate(controller=ctrl, record=False)
            gap = sc.rail.limit - res.metrics["max_x"]  # [m] > 0: inside
            counts["runs"] += 1
            counts["violated"] += int(bool(res.metrics["violated"]))
            if ctrl.fallbacks:
                counts["fallback_runs"] += 1
            else:
                closest = min(closest, gap)
                counts["violated_without_fallback"] += int(bool(res.metrics["violated"]))
            if ctrl.fallbacks or gap < 3e-4:
                room = sc.rail.limit - ctrl.gains.rail_margin - x0
                brake = v0 * v0 / (2 * A_BRAKE)
                print(f"{design}: x0={x0:.3f} m xdot0={v0:.3f} m/s theta0={th:.1f} deg "
                      f"thetadot0={w:.1f} deg/s: chi - max x = {gap * 1e3:.3f} mm, "
                      f"fallbacks {ctrl.fallbacks}/{len(ctrl.solve_times)} solves, "
                      f"braking distance {brake * 1e3:.1f} mm vs room {room * 1e3:.1f} mm",
                      flush=True)
    print(f"{args.controller}: {counts}; closest approach to chi without a fallback: "
          f"{closest * 1e3:.3f} mm")


if __name__ == "__main__":
    main()
