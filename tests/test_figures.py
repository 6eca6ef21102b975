"""Figures as a reader sees them: the target in the main position panel, one unit style."""

from __future__ import annotations

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

from antiswing.plotting import plot_result, scenario_caption, unit_text  # noqa: E402
from antiswing.scenario import load_scenario  # noqa: E402


def test_target_is_drawn_in_the_main_position_panel():
    import matplotlib.pyplot as plt

    res = load_scenario("exp1", {"simulation.t_final": 2.0}).simulate("adaptive")
    assert res.metrics["arrival_time"] is None  # the zoom panel would show no arrival
    fig = plot_result(res)
    ax_x = fig.axes[0]
    flat = [ln for ln in ax_x.get_lines()
            if np.allclose(ln.get_ydata(), res.rail.target) and len(set(ln.get_ydata())) == 1]
    assert flat, "no horizontal line at x_f in the main panel"
    # named on the panel itself, beside the line (the legend lists the runs only)
    assert any("target $x_f$ = 0.3 m" in t.get_text() for t in ax_x.texts)
    plt.close(fig)


@pytest.mark.parametrize("raw,shown", [("N s^2/m^2", "N s²/m²"), ("N^2 s", "N² s"),
                                       ("m/s^2", "m/s²"), ("um/count", "µm/count"),
                                       ("deg", "°"), ("N^-1", "N⁻¹"), ("m", "m"),
                                       ("1/s", "1/s")])
def test_one_unit_style(raw, shown):
    assert unit_text(raw) == shown


def test_caption_uses_the_same_unit_style():
    res = load_scenario("exp1", {"simulation.t_final": 0.1}).simulate("pd")
    cap = scenario_caption(res)
    assert "N s²/m²" in cap and "^" not in cap


def test_estimate_and_swing_axes_use_the_unit_style():
    import matplotlib.pyplot as plt

    from antiswing.plotting import plot_estimates

    res = load_scenario("exp1", {"simulation.t_final": 0.5}).simulate("adaptive")
    fig = plot_estimates(res)
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert any(lab.endswith("[N s²/m²]") for lab in labels), labels  # k_r
    assert not any("^" in lab.split("[")[-1] for lab in labels), labels
    plt.close(fig)
    fig = plot_result(res)
    assert fig.axes[2].get_ylabel().endswith("[°]")
    plt.close(fig)
