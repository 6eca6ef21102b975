"""Units of the metrics, in one light module (no numpy or numba: the CLI's ``--help`` and
input errors import it)."""

#: Unit of every metric of :func:`antiswing.metrics.summarize` ("" for flags).
METRIC_UNITS = {
    "max_x": "m", "min_x": "m", "max_abs_x": "m", "upper_margin": "m", "lower_margin": "m",
    "violated": "", "time_outside": "s", "first_crossing_time": "s", "worst_excursion": "m",
    "crossing_speed": "m/s", "max_abs_theta_deg": "deg", "arrival_time": "s",
    "residual_swing_deg": "deg", "final_error": "m", "settling_time": "s",
    "payload_settling_time": "s", "max_abs_force": "N", "force_energy": "N^2 s",
    "release_time": "s", "residual_sway_mm": "mm", "sway_settling_after_release": "s",
    "load_tracking_max_mm": "mm", "load_tracking_rms_mm": "mm", "limit_cut_time": "s",
    "limit_cut_count": "", "limit_cut_max": "m/s", "guard_interventions": "",
    "guard_first_intervention": "s", "guard_failsafe_time": "s", "guard_assumptions_ok": "",
    "guard_violations": "",
}
