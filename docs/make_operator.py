"""Tables of the operator mode (docs/OPERATOR.md).

``operator-stop`` (the exp1 crane with the paper's friction, full stick 0.3 m/s, then
release) under each shaper, on an ideal and on a typical drive, with the true rope
shorter or longer than the shaper's nominal 0.8 m, and a payload campaign; then a stick
held towards the rail's end (the slow-down, with and without the guard).  Deterministic;
about a minute on this machine.

Usage: ``python docs/make_operator.py`` (Markdown tables to stdout).
"""

from __future__ import annotations

import tomllib
from importlib import resources

import antiswing as asw
from antiswing.scenario import scenario_from_dict

DRIVE = {"drive.force_limit": 50.0, "drive.lag": 0.01, "sensors.encoder_resolution": 1e-5,
         "sensors.velocity_filter": 0.005}


def _f(v, fmt=".3g"):
    return "never" if v is None else format(v, fmt)


def shaper_table() -> list[str]:
    lines = ["| shaper | drive | true rope [m] | residual sway [mm] | sway in 5 mm band after "
             "release [s] | peak swing [deg] | final error [mm] | load behind the stick, "
             "max / RMS [mm] |", "|---|---|---|---|---|---|---|---|"]
    for shaper in ("none", "zv", "zvd"):
        for drive_name, drive in (("ideal", {}), ("typical", DRIVE)):
            for rope in (0.68, 0.8, 0.92):
                r = asw.simulate_scenario("operator-stop", overrides={
                    "controller.operator.shaper": shaper, "plant.rope_length": rope,
                    "model.rope_length": 0.8, **drive}, record=False)
                m = r.metrics
                lines.append(f"| {shaper} | {drive_name} | {rope:g} | "
                             f"{_f(m['residual_sway_mm'])} | "
                             f"{_f(m['sway_settling_after_release'])} | "
                             f"{m['max_abs_theta_deg']:.2f} | {1e3 * m['final_error']:.2f} | "
                             f"{m['load_tracking_max_mm']:.0f} / "
                             f"{m['load_tracking_rms_mm']:.0f} |")
    return lines


def payload_table() -> list[str]:
    lines = ["| payload [kg] | shaper | residual sway [mm] | sway in band after release [s] "
             "| peak force [N] |", "|---|---|---|---|---|"]
    for m_kg in (0.5, 1.0, 3.0, 6.0):
        for shaper in ("zv", "zvd"):
            r = asw.simulate_scenario("operator-stop", overrides={
                "controller.operator.shaper": shaper, "plant.payload_mass": m_kg,
                "model.payload_mass": 1.0, **DRIVE}, record=False)
            m = r.metrics
            lines.append(f"| {m_kg:g} | {shaper} | {_f(m['residual_sway_mm'])} | "
                         f"{_f(m['sway_settling_after_release'])} | {m['max_abs_force']:.1f} |")
    return lines


def end_of_travel_table() -> list[str]:
    data = tomllib.loads((resources.files("antiswing.scenarios") / "operator-stop.toml")
                         .read_text(encoding="utf-8"))
    data["operator"] = [{"time": 0.0, "trolley_velocity": 0.0},
                        {"time": 0.3, "trolley_velocity": 0.3},
                        {"time": 4.0, "trolley_velocity": 0.3},
                        {"time": 4.2, "trolley_velocity": 0.0}]
    lines = ["| a_stop [m/s^2] | guard | max x [mm] (chi = 302) | peak swing [deg] | "
             "residual sway [mm] | violated | guard interventions | slow-down: cuts, "
             "time [s], largest cut [m/s] |",
             "|---|---|---|---|---|---|---|---|"]
    for a_stop in (0.1, 0.3, 1.0):
        for guard in (False, True):
            d = {**data, "rail": {**data["rail"], "target": 0.292},
                 "controller": {**data["controller"],
                                "operator": {**data["controller"]["operator"],
                                             "stop_deceleration": a_stop}},
                 "drive": {"force_limit": 50.0, "lag": 0.01},
                 "sensors": {"encoder_resolution": 1e-5, "velocity_filter": 0.005}}
            if guard:
                d["guard"] = {"enabled": True}
            r = scenario_from_dict(d).simulate(record=False)
            m = r.metrics
            gi = m["guard_interventions"]
            lines.append(f"| {a_stop:g} | {'on' if guard else 'off'} | "
                         f"{1e3 * m['max_x']:.1f} | {m['max_abs_theta_deg']:.2f} | "
                         f"{_f(m['residual_sway_mm'])} | {m['violated']} | "
                         f"{'-' if gi is None else gi} | {m['limit_cut_count']}, "
                         f"{m['limit_cut_time']:.2f}, {m['limit_cut_max']:.3f} |")
    return lines


def main() -> None:
    for title, rows in (("shapers", shaper_table()), ("payloads (typical drive)",
                                                      payload_table()),
                        ("end of travel (typical drive)", end_of_travel_table())):
        print(f"<!-- {title} -->")
        print("\n".join(rows))
        print()


if __name__ == "__main__":
    main()
