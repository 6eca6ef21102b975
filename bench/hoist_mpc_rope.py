"""The linear MPC on the hoisting crane with the measured rope length against the nominal
rope (docs/HOISTING.md, "The linear MPC and the rope length").

For transport-lower and transport-lift at the hoist speed ``--speed`` (default 0.25 m/s),
with the default weights and with stiffer position weights (``q = [1000, 50, 150, 0]``,
which bring the trolley in): peak swing, residual swing (max |theta| over the last 3 s),
final error, model rebuilds and the median / p99 / max MPC solve time (a rebuild is
included in its solve's time), with ``controller.mpc.measured_rope`` on and off.  Solve
times are wall-clock and machine-dependent; the other columns are deterministic.

    python bench/hoist_mpc_rope.py [--speed 0.25] [--t-final 15] [--kind mpc|nmpc]

``--kind nmpc``: the nonlinear MPC, whose rope length is a parameter of its NLP (nothing
is rebuilt; the "rebuilds" column is then "-"), in three variants: the rope a state of
the prediction moving at the encoder's rate ("measured + rate", the default
``rope_rate = true``), the measured rope held over the horizon ("measured, held":
``rope_rate = false``) and the nominal rope.
"""

from __future__ import annotations

import argparse

import numpy as np

from antiswing.scenario import load_scenario

WEIGHTS = {"default": None, "stiff": [1000.0, 50.0, 150.0, 0.0]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speed", type=float, default=0.25)
    ap.add_argument("--t-final", type=float, default=15.0)
    ap.add_argument("--kind", choices=("mpc", "nmpc"), default="mpc")
    args = ap.parse_args()
    kind = args.kind
    weights = WEIGHTS
    print("| scenario | weights | rope in the MPC | status | peak swing [deg] | residual "
          "swing [deg] | final error [mm] | rebuilds | solve median / p99 / max [ms] |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name in ("transport-lower", "transport-lift"):
        for wname, q in weights.items():
            variants = [(True, None), (False, None)] if kind == "mpc" else \
                [(True, True), (True, False), (False, False)]
            for measured, rate in variants:
                over = {"hoist.speed": args.speed, "simulation.t_final": args.t_final,
                        f"controller.{kind}.measured_rope": measured}
                if rate is not None:
                    over[f"controller.{kind}.rope_rate"] = rate
                if q is not None:
                    over[f"controller.{kind}.q"] = q
                scn = load_scenario(name, over)
                ctrl = scn.make_controller(kind)
                r = scn.simulate(controller=ctrl)
                m = r.metrics  # (the MPC has no bind: ctrl is the run's own instance)
                st = ctrl.solve_time_stats()
                tail = r.time >= r.time[-1] - 3.0
                res = np.degrees(np.max(np.abs(r.state[tail, 2])))
                l0 = scn.hoist.initial_length
                label = ("measured" + {None: "", True: " + rate", False: ", held"}[rate]
                         if measured else f"nominal ({l0:g} m)")
                print(f"| {name} | {wname} | {label}"
                      f" | {r.status} | {m['max_abs_theta_deg']:.3f} | {res:.4f} "
                      f"| {1e3 * m['final_error']:.1f} | {getattr(ctrl, 'rebuilds', '-')} "
                      f"| {st['median'] * 1e3:.2f} / {st['p99'] * 1e3:.2f} / "
                      f"{st['max'] * 1e3:.2f} |", flush=True)


if __name__ == "__main__":
    main()
