"""Regenerate the tables of docs/BASELINES.md: the paper's three laws and PD beside the
constraint-handling baselines (input shaping, the minimum-time plan, linear and nonlinear
MPC, the CBF filter) on the exp1 crane, sampled at 1 kHz with ideal sensors and drive.

Usage::

    python docs/make_baselines.py            # rewrite the marked blocks in BASELINES.md
    python docs/make_baselines.py --print    # print them instead
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from make_sensitivity import replace_block  # noqa: E402

import antiswing as asw  # noqa: E402
from antiswing.controllers.cbf import CBFSafetyFilter  # noqa: E402
from antiswing.controllers.mpc import LinearMPCController  # noqa: E402
from antiswing.controllers.nmpc import NonlinearMPCController  # noqa: E402
from antiswing.controllers.shaping import ShapedReferenceController  # noqa: E402
from antiswing.planning import PlanBounds, PlannedTrajectoryController, plan_minimum_time  # noqa: E402
from antiswing.scenario import load_scenario  # noqa: E402

T_FINAL = 15.0


def _fmt(v, unit="", nd=3):
    if v is None:
        return "never"
    return f"{v:.{nd}f}{unit}"


def baseline_rows(friction_static: float) -> list[str]:
    sc = load_scenario("exp1", {"friction": {"static": friction_static},
                                "simulation": {"t_final": T_FINAL}})
    rows = []
    for kind in ("adaptive", "active", "smc", "pd"):
        rows.append((kind, sc.simulate(kind, record=True), None))
    model, rail = sc.model_params, sc.rail
    plan = plan_minimum_time(model, rail, PlanBounds())
    python_ctrls = [
        ("shaper ZVD", ShapedReferenceController(model, rail, shaper="zvd")),
        ("shaper ZV", ShapedReferenceController(model, rail, shaper="zv")),
        ("shaper EI (V = 5 %)", ShapedReferenceController(model, rail, shaper="ei")),
        (f"min-time plan ({plan.move_time:.3f} s) + PD", PlannedTrajectoryController(plan)),
        ("linear MPC @20 Hz", LinearMPCController(model, rail)),
        ("nonlinear MPC @20 Hz", NonlinearMPCController(model, rail)),
        ("active + CBF", CBFSafetyFilter(sc.make_controller("active"), model, rail)),
    ]
    for name, ctrl in python_ctrls:
        res = asw.simulate(ctrl, plant=sc.plant, friction=sc.friction, rail=rail,
                           initial=sc.initial, settings=sc.simulation)
        rows.append((name, res, ctrl))
    out = ["| controller | chi − max x | arrival | settling | x(T) − x_f | max \\|θ\\| | "
           "residual swing | max \\|F\\| |",
           "|---|---|---|---|---|---|---|---|"]
    for name, res, _ in rows:
        m = res.metrics
        out.append(f"| {name} | {m['upper_margin'] * 1e3:.3f} mm | {_fmt(m['arrival_time'], ' s', 2)}"
                   f" | {_fmt(m['settling_time'], ' s', 2)} | {m['final_error'] * 1e3:+.3f} mm"
                   f" | {m['max_abs_theta_deg']:.2f}° | {_fmt(m['residual_swing_deg'], '°', 3)}"
                   f" | {m['max_abs_force']:.1f} N |")
    return out


def blocks() -> dict[str, str]:
    return {"baselines_friction": "\n".join(baseline_rows(4.4)),
            "baselines_frictionless": "\n".join(baseline_rows(0.0)),
            "plan": plan_block()}


def plan_block() -> str:
    b = PlanBounds()
    plan = plan_minimum_time(bounds=b)
    loose = plan_minimum_time(bounds=b.model_copy(update={"max_swing_deg": 6.0}))
    from antiswing.controllers.shaping import scurve

    lower = scurve(0.6, b.max_velocity, b.max_acceleration, b.max_jerk).duration
    st = plan.state
    return "\n".join([
        "| bounds | move time |",
        "|---|---|",
        f"| \\|θ\\| ≤ {b.max_swing_deg:g}°, \\|ẋ\\| ≤ {b.max_velocity:g} m/s, \\|ẍ\\| ≤ "
        f"{b.max_acceleration:g} m/s², jerk ≤ {b.max_jerk:g} m/s³, \\|F\\| ≤ "
        f"{b.force_limit:g} N, \\|x\\| ≤ χ − {b.rail_margin * 1e3:g} mm | "
        f"**{plan.move_time:.3f} s** |",
        f"| the same with \\|θ\\| ≤ 6° | {loose.move_time:.3f} s |",
        f"| trolley alone (S-curve under the same v, a, jerk; a lower bound) | {lower:.3f} s |",
        "",
        f"Peak values of the {b.max_swing_deg:g}° plan: |ẋ| = {np.max(np.abs(st[:, 1])):.3f} m/s,"
        f" |θ| = {np.degrees(np.max(np.abs(st[:, 2]))):.4f}°, |F| = "
        f"{np.max(np.abs(st[:, 4])):.2f} N (the swing bound is the active one).",
    ])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--print", action="store_true")
    args = ap.parse_args()
    b = blocks()
    if args.print:
        for k, v in b.items():
            print(f"<!-- {k} -->\n{v}\n")
    else:
        from antiswing.io import atomic_write_text

        doc = Path(__file__).with_name("BASELINES.md")
        text = doc.read_text(encoding="utf-8")
        for name, body in b.items():
            text = replace_block(text, name, body)
        atomic_write_text(doc, text)


if __name__ == "__main__":
    main()
