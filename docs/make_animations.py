"""The animations of docs/HOISTING.md and docs/OPERATOR.md.

- ``docs/figures/transport-lower.gif``: the bundled ``transport-lower`` (move 0.6 m while
  the hoist lowers the load from 0.4 m to 0.9 m) under the paper's adaptive law and PD,
  each reading the measured rope length; the rope's length is in the text column.
- ``docs/figures/operator-stop.gif``: the bundled ``operator-stop`` (full stick, then
  release) with the stick's demand passed straight through (``shaper = "none"``) and
  through the ZVD shaper at the nominal pendulum frequency.

Deterministic (ideal loop, no random draws); about a minute on this machine.  Existing
files are replaced (this script owns them).

Usage: ``python docs/make_animations.py``
"""

from __future__ import annotations

from pathlib import Path

import antiswing as asw

FIGURES = Path(__file__).resolve().parent / "figures"
FPS = 12.0  # [1/s]: enough for a 0.56 Hz swing, and a GIF of a few hundred kB


def main() -> None:
    FIGURES.mkdir(exist_ok=True)
    runs = [asw.simulate_scenario("transport-lower", overrides={"controller.kind": kind,
                                                                "simulation.t_final": 10.0})
            for kind in ("adaptive", "pd")]
    info = asw.animate(runs, FIGURES / "transport-lower.gif", fps=FPS, overwrite=True,
                       title="transport-lower: 0.6 m while lowering 0.4 -> 0.9 m",
                       labels=["adaptive (11)-(12), measured l", "pd, measured l"])
    print("transport-lower.gif", info)
    runs = [asw.simulate_scenario("operator-stop",
                                  overrides={"controller.operator.shaper": shaper})
            for shaper in ("none", "zvd")]
    info = asw.animate(runs, FIGURES / "operator-stop.gif", fps=FPS, overwrite=True,
                       title="operator-stop: full stick, release at 1.6 s",
                       labels=["operator, stick passed through (no shaper)",
                               "operator, ZVD-shaped stick"])
    print("operator-stop.gif", info)


if __name__ == "__main__":
    main()
