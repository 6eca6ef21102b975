"""The rail guard on the hoisting crane: guarded against unguarded runs of the bundled
transport scenarios (docs/HOISTING.md, "The digital loop and the guard on the hoist").

Every run is a digital loop: 1 kHz, a 40 N trolley drive, a 10 um trolley encoder and a
0.1 mm hoist encoder, 0.2 ms jitter, seed 0, 15 s.  The laws: the adaptive law (the
scenario's gains) as bundled (f_r0 = 4.4 N: it stalls short of the target) and without
rail friction (where it overshoots past chi on the fixed rope), and two adversarial laws
(antiswing.controllers.attack): a constant 6 N push towards +chi and swing pumping
(4 N + 4 N sign(thetadot)).  The guard's stated bounds are its defaults except the rope's
(guard.rope_length = [0.38, 1.52] m, guard.hoist_acceleration = 4 m/s^2) and the swing's
(25 deg, 120 deg/s).

Run: ``python docs/make_hoist_guard.py`` (prints the Markdown table).
"""

from __future__ import annotations

import numpy as np

import antiswing as asw
from antiswing.controllers.attack import AttackController
from antiswing.controllers.base import BuiltinController

DIGITAL = {"drive.force_limit": 40.0, "sensors.encoder_resolution": 1e-5,
           "hoist.encoder_resolution": 1e-4, "timing.jitter": 2e-4, "simulation.seed": 0,
           "guard.rope_length": [0.38, 1.52], "guard.hoist_acceleration": 4.0,
           "guard.swing_bound_deg": 25.0, "guard.swing_rate_bound_deg_s": 120.0}


def _attack(mode, bias, amp=0.0):
    cp = np.zeros(BuiltinController.N_CP)
    cp[0], cp[1], cp[2] = mode, amp, bias  # A_MODE, A_AMP, A_BIAS
    return AttackController(cp)


LAWS = {
    "adaptive": ({}, None),
    "adaptive, f_r0 = 0": ({"friction.static": 0.0, "friction.quadratic": 0.0}, None),
    "attack: push 6 N": ({}, lambda: _attack(0, 6.0)),
    "attack: pump 4 + 4 sign(thetadot) N": ({}, lambda: _attack(3, 4.0, 4.0)),
}


def row(name, law, guard):
    over, make = LAWS[law]
    scn = asw.load_scenario(name, {**DIGITAL, **over, "guard.enabled": guard})
    r = scn.simulate(controller=make()) if make else scn.simulate("adaptive")
    m = r.metrics
    chi = scn.rail.limit
    margin = chi - max(m["max_x"], -m["min_x"])
    ok = "-" if not guard else ("yes" if m["guard_assumptions_ok"] else
                                f"no ({m['guard_violations']})")
    return (f"| {name} | {law} | {'on' if guard else 'off'} | {r.status} | "
            f"{margin * 1e3:.4f} | {m['time_outside']:.3f} | "
            f"{m.get('guard_interventions', '-') if guard else '-'} | {ok} | "
            f"{m['max_abs_theta_deg']:.2f} | {m['final_error'] * 1e3:.1f} |")


def main():
    print("| scenario | law | guard | status | chi - max abs x [mm] | time outside [s] | "
          "guard interventions | inside the guard's bounds | max abs theta [deg] | "
          "final error [mm] |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name in ("transport-lower", "transport-lift"):
        for law in LAWS:
            for guard in (False, True):
                print(row(name, law, guard), flush=True)


if __name__ == "__main__":
    main()
