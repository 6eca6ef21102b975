"""Regenerate the coverage table of docs/IDENTIFY.md.

Usage::

    nice -n 10 python docs/make_identify.py            # rewrite the marked block
    nice -n 10 python docs/make_identify.py --print    # print it instead

A campaign of synthetic logs with known truth: for each run a crane is drawn (seeded
numpy Generator, fixed seed) from the ranges in :data:`RANGES`, a 4 s move at 500 Hz
(PD law, initial swing drawn in [-5, 5] deg) is simulated by antiswing's digital loop
with the sensors of the condition (encoder quantisation, Gaussian angle noise, own noise
seed per run), and ``antiswing.identify.identify`` fits the measured channels
(``x_measured``, ``theta_measured``) with exp1 as the base scenario.  The table gives,
per parameter, the fraction of runs whose 95 % interval contains the truth, with the
Wilson 95 % interval of that fraction, and the median relative half-width of the
interval.  The block is written between ``<!-- BEGIN coverage -->`` / ``<!-- END
coverage -->``.
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from pathlib import Path

import numpy as np

DOC = Path(__file__).with_name("IDENTIFY.md")
SEED = 20261215
#: parameter -> (scenario key, low, high) of the drawn truths
RANGES = {
    "rope_length": ("plant.rope_length", 0.5, 1.2),
    "payload_mass": ("plant.payload_mass", 0.5, 2.0),
    "trolley_mass": ("plant.trolley_mass", 5.0, 9.0),
    "friction_static": ("friction.static", 1.0, 4.0),
    "friction_quadratic": ("friction.quadratic", -1.5, -0.2),
    "pivot_damping": ("plant.pivot_damping", 0.01, 0.1),
}
#: name -> (runs, sensor settings)
CONDITIONS = {
    "encoder 10 um, angle noise 0.05 deg": (50, {"sensors.encoder_resolution": 1e-5,
                                                  "sensors.angle_noise_deg": 0.05}),
    "encoder 0.1 mm, angle noise 0.2 deg, angle counts 0.05 deg": (
        30, {"sensors.encoder_resolution": 1e-4, "sensors.angle_noise_deg": 0.2,
             "sensors.angle_resolution": 0.05}),
}
LEVEL = 0.95


def one_run(ci: int, i: int, sensors: dict):
    """Run ``i`` of condition ``ci``: its own generator (``[SEED, ci, i]``) draws the truth
    and the initial swing, its own noise seed the sensors; returns the record
    :func:`intervals` reads (the truth, the estimate and the fit at the optimum)."""
    import antiswing as asw
    from antiswing import identify as idf

    rng = np.random.default_rng([SEED, ci, i])
    truth = {k: float(rng.uniform(lo, hi)) for k, (_, lo, hi) in RANGES.items()}
    ov = {RANGES[k][0]: v for k, v in truth.items()}
    ov.update({"simulation.t_final": 4.0, "simulation.control_period": 0.002,
               "controller.kind": "pd", "initial.swing_deg": float(rng.uniform(-5, 5)),
               "simulation.seed": 1000 + 10_000 * ci + i, **sensors})
    cols = asw.load_scenario("exp1", ov).simulate().columns()
    log = idf.Log(time=cols["time"], force=cols["force"], x=cols["x_measured"],
                  theta=cols["theta_measured"])
    base = asw.load_scenario("exp1", {"simulation.control_period": 0.002})
    res = idf.identify(log, base, level=LEVEL)
    k = len(RANGES)
    it = res.internals
    return {"truth": np.array([truth[n] for n in RANGES]), "estimate": res.estimate[:k],
            "estimate_all": res.estimate, "jac": it["jac"], "residuals": it["residuals"],
            "scale": it["scale"], "blocks": np.array(it["blocks"]), "dof": it["dof"],
            "lower": res.lower[:k], "upper": res.upper[:k], "weights": it["weights"],
            "fitted": it["fitted"], "x_log": log.x, "theta_log": log.theta,
            "starts": it["starts"], "lag1": np.array(it["lag1"]), "loglik": np.array(it["loglik"])}


def record(ci: int, i: int, sensors: dict, cache: Path | None):
    """:func:`one_run`, through the cache folder if one is given (a record there is the
    same run: same seeds, same code; delete the folder after changing identify)."""
    if cache is None:
        return one_run(ci, i, sensors)
    f = cache / f"c{ci}_r{i:04d}.npz"
    if f.exists():
        with np.load(f) as z:
            return {k: z[k] for k in z.files}
    rec = one_run(ci, i, sensors)
    tmp = f.with_suffix(".tmp.npz")
    np.savez(tmp, **rec)
    tmp.replace(f)
    return rec


def table() -> str:
    from antiswing.stats import wilson_interval

    rng = np.random.default_rng(SEED)
    lines = []
    t0 = time.perf_counter()
    total = 0
    for name, (n, sensors) in CONDITIONS.items():
        hits = {k: 0 for k in RANGES}
        widths = {k: [] for k in RANGES}
        for i in range(n):
            inside, width = one_run(rng, sensors, noise_seed=1000 + total + i)
            for k in RANGES:
                hits[k] += inside[k]
                widths[k].append(width[k])
            print(f"{name}: {i + 1}/{n}", file=sys.stderr, flush=True)
        total += n
        lines += [f"**{name}** ({n} logs, nominal level {LEVEL:.0%})", "",
                  "| parameter | coverage | Wilson 95 % | median relative half-width |",
                  "|---|---|---|---|"]
        for k in RANGES:
            lo, hi = wilson_interval(hits[k], n)
            lines.append(f"| {k} | {hits[k]}/{n} = {hits[k] / n:.2f} | [{lo:.2f}, {hi:.2f}] "
                         f"| {np.median(widths[k]):.2g} |")
        lines.append("")
    wall = time.perf_counter() - t0
    lines.append(f"{total} fits in {wall:.0f} s wall ({wall / total:.1f} s per log, one "
                 f"process, seed {SEED}).")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--print", action="store_true", help="print the block, do not write")
    args = ap.parse_args(argv)
    block = table()
    if args.print:
        print(block)
        return 0
    text = DOC.read_text()
    new, n = re.subn(r"(<!-- BEGIN coverage -->\n).*?(<!-- END coverage -->)",
                     lambda m: m.group(1) + block + "\n" + m.group(2), text, flags=re.S)
    if n != 1:
        print("docs/IDENTIFY.md has no coverage markers", file=sys.stderr)
        return 1
    DOC.write_text(new)
    return 0


if __name__ == "__main__":
    sys.exit(main())
