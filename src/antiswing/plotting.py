"""Figures (matplotlib is imported only here, with the non-interactive Agg backend).

* :func:`plot_result`: x(t) with the +-chi lines and a zoom near +chi, theta(t), F(t) (the
  figures of the paper's Figs. 2-7), for one run or several overlaid;
* :func:`plot_estimates`: the adaptive law's omega_hat(t) against the true omega (the
  figure the paper left out, its footnote 5);
* :func:`plot_lyapunov`: V(t) of (16), with V(0) + the integral of the right side of (17)
  in continuous mode;
* :func:`force_axis_scale`: a symmetric-log force axis when |F| spans decades;
* :func:`save_figure`: PNG, written atomically.

Every function returns the figure and, given ``path``, writes it with :func:`save_figure`.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

#: Pixels per inch of every PNG written here.
DPI = 110

#: omega_hat channels of the adaptive law, with their symbols (the order of omega).
OMEGA_LABELS = {
    "omega_hat_mg": r"$\hat\omega_1 = \widehat{mg}$",
    "omega_hat_ml": r"$\hat\omega_2 = \widehat{ml}$",
    "omega_hat_m": r"$\hat\omega_3 = \hat m$",
    "omega_hat_d_over_l": r"$\hat\omega_4 = \widehat{d/l}$",
    "omega_hat_f_r0": r"$\hat\omega_5 = \hat f_{r0}$",
    "omega_hat_k_r": r"$\hat\omega_6 = \hat k_r$",
}


_SUPERSCRIPT = str.maketrans("0123456789-", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻")


def unit_text(unit: str) -> str:
    """A unit in the one style every figure uses: ``N s^2/m^2`` -> ``N s²/m²``,
    ``N^2 s`` -> ``N² s``, ``um`` -> ``µm``, ``deg`` -> ``°``."""
    out = re.sub(r"\^(-?\d+)", lambda m: m.group(1).translate(_SUPERSCRIPT), unit)
    out = re.sub(r"\bum\b", "µm", out)
    return re.sub(r"\bdeg\b", "°", out)


#: One colour per built-in method, the same in every figure and animation.
METHOD_COLORS = {"adaptive": "C0", "active": "C1", "smc": "C2", "pd": "C3"}


def run_colors(results) -> list[str]:
    """Colours for overlaid runs: the method's own colour when the methods differ,
    otherwise one colour per run (C0, C1, ...)."""
    names = [r.controller for r in results]
    if len(set(names)) == len(names):
        return [METHOD_COLORS.get(n, f"C{4 + i}") for i, n in enumerate(names)]
    return [f"C{i}" for i in range(len(results))]


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _nice_ceil(v: float) -> float:
    """Smallest of 1, 2, 5 x 10^k that is >= ``v`` (v > 0)."""
    k = math.floor(math.log10(v))
    for s in (1.0, 2.0, 5.0, 10.0):
        if s * 10.0 ** k >= v * (1 - 1e-12):
            return s * 10.0 ** k
    return 10.0 ** (k + 1)  # pragma: no cover - unreachable


def force_axis_scale(ax, force: np.ndarray) -> float | None:
    """Symmetric-log axis when max |F| is over 20 times its 98th percentile (a barrier spike).

    The axis is linear within ``+-linthresh`` (a 1-2-5 number above the 98th percentile
    of |F|, so the ordinary force stays readable) and logarithmic beyond, with ticks at
    0, +-linthresh and every other decade.

    Parameters
    ----------
    ax : matplotlib Axes
        The force axis.
    force : ndarray
        All forces drawn on it [N].

    Returns
    -------
    float or None
        The linear threshold [N], or None when the axis stays linear.
    """
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullLocator

    f = np.abs(force[np.isfinite(force)])
    if not f.size or f.max() <= 0:
        return None
    typical = float(np.percentile(f, 98))
    if typical <= 0 or f.max() / typical <= 20:
        return None
    lin = _nice_ceil(typical)
    ax.set_yscale("symlog", linthresh=lin, linscale=1.5)
    top = math.floor(math.log10(f.max()))
    low = math.ceil(math.log10(10.0 * lin))  # first decade a full decade above lin
    decades = [10.0 ** k for k in range(low, top + 1)]
    if len(decades) > 4:  # every other decade, counted down from the top
        decades = decades[::-1][::2][::-1]
    ticks = sorted({0.0, lin, -lin, *decades, *(-d for d in decades)})
    ax.yaxis.set_major_locator(FixedLocator(ticks))
    ax.yaxis.set_minor_locator(NullLocator())

    def fmt(v, _pos):
        if v == 0:
            return "0"
        if abs(v) < 1e3:
            return f"{v:g}"
        k = round(math.log10(abs(v)))
        return rf"${'-' if v < 0 else ''}10^{{{k}}}$"

    ax.yaxis.set_major_formatter(FuncFormatter(fmt))
    return lin


def format_length(v: float, mm_digits: int | None = None) -> str:
    """A signed length ``v`` [m] as text in mm, µm or nm, whichever reads best.

    Parameters
    ----------
    v : float
        Length [m].
    mm_digits : int, optional
        Fixed decimals when shown in mm (default: 3 significant digits).
    """
    a = abs(v)
    if a == 0.0:
        return "0 mm"
    if a < 1e-6:
        return f"{v * 1e9:.3g} nm"
    if a < 1e-3:
        return f"{v * 1e6:.3g} µm"
    return f"{v * 1e3:.{mm_digits}f} mm" if mm_digits is not None else f"{v * 1e3:.3g} mm"


def _label(r, with_metrics: bool = True) -> str:
    lab = r.controller
    if with_metrics and r.metrics.get("max_x") is not None:
        m = r.metrics
        lab += (f": max x = {m['max_x']:.4f} m (χ − max x = {format_length(m['upper_margin'])}), "
                f"max|θ| = {m['max_abs_theta_deg']:.2f}°, "
                f"final error = {format_length(m['final_error'])}")
    if r.status != "ok":
        lab += f" ({r.status})"
    return lab


def scenario_caption(r) -> str:
    """One line: scenario, mode, friction, pivot damping and (sampled) control period and
    guard (``guard on, |F| <= F_b N``)."""
    sc = r.scenario
    if sc is None:
        return f"{r.mode} mode"
    fr = sc.friction
    cap = (f"{sc.name}, {r.mode} mode; friction f_r0 = {fr.static:g} N, k_r = {fr.quadratic:g} "
           f"N s²/m², ε = {fr.smoothing:g} m/s, d = {sc.plant.pivot_damping:g} N m s")
    if r.mode == "sampled":
        cap += f"; T = {1e3 * sc.simulation.control_period:g} ms ZOH"
        from .guard import guard_label

        label = guard_label(sc)  # a guarded run says so with its force bound
        if label:
            cap += f"; {label}"
    return cap


def plot_result(result, path=None, title: str | None = None, fig=None, label=None,
                zoom: bool = True, labels=None):
    """x(t) with the +-chi lines (and a zoom near +chi), theta(t) [deg] and F(t) [N].

    The zoom is its own panel under x(t) (an inset would hide the curves of slow runs):
    it shows the band from a few millimetres below the target x_f to just above chi, the
    4 mm band around x_f of the paper's "errors < 4 mm", and names the runs that never
    come up into it.  The force axis turns symmetric-log when |F| spans decades
    (:func:`force_axis_scale`).

    Parameters
    ----------
    result : SimulationResult or sequence of them
        Several results are overlaid on the same axes (e.g. the three methods).
    path : path-like, optional
        Write a PNG there (atomically).
    title : str, optional
        Figure title (default: scenario, mode and friction).
    fig : matplotlib Figure, optional
        Draw into this figure's axes (3 axes, or 4 with ``zoom``) instead of a new one.
    label : str, optional
        Legend label of a single result (default: its controller and key metrics).
    zoom : bool
        Draw the zoom panel near +chi.
    labels : sequence of str, optional
        One legend label per result (default: controller and key metrics).

    Returns
    -------
    matplotlib Figure
    """
    from .metrics import ARRIVAL_TOLERANCE

    results = list(result) if isinstance(result, (list, tuple)) else [result]
    plt = _plt()
    n_ax = 4 if zoom else 3
    if fig is None:
        ratios = [2.2, 1.4, 1.6, 1.6] if zoom else [2.2, 1.6, 1.6]
        fig, axes = plt.subplots(n_ax, 1, figsize=(9, 2.45 * n_ax + 0.6), sharex=True,
                                 gridspec_kw={"height_ratios": ratios})
        axes = list(axes)
    else:
        axes = list(fig.axes)
    if zoom and len(axes) >= 4:
        ax_x, ax_z, ax_th, ax_f = axes[:4]
    else:
        ax_x, ax_th, ax_f = axes[:3]
        ax_z = None
    r0 = results[0]
    chi = r0.rail.limit
    x_f = r0.rail.target
    for i, (r, c) in enumerate(zip(results, run_colors(results), strict=True)):
        if labels is not None:
            lab = str(labels[i])
        else:
            lab = label if (label and len(results) == 1) else _label(r)
        ax_x.plot(r.time, r.x, lw=1.5, label=lab, color=c)
        ax_th.plot(r.time, r.theta_deg, lw=1.2, color=c)
        ax_f.plot(r.time, r.force, lw=1.0, color=c)
        if ax_z is not None:
            ax_z.plot(r.time, r.x, lw=1.3, color=c)
    for ax in (ax_x, ax_z):
        if ax is None:
            continue
        for s in (1, -1):
            ax.axhline(s * chi, color="crimson", ls="--", lw=1.1)
    # the target, in the main panel too: the zoom is empty when a run never arrives
    ax_x.axhline(x_f, color="forestgreen", ls="-.", lw=1.2)
    if ax_z is not None:
        ax_z.axhline(x_f, color="forestgreen", ls="-.", lw=1.0)
    ax_x.text(0.005, chi, rf"$+\chi$ = {chi:g} m", transform=ax_x.get_yaxis_transform(),
              ha="left", va="bottom", fontsize=8, color="crimson")
    ax_x.text(0.005, -chi, rf"$-\chi$ = {-chi:g} m", transform=ax_x.get_yaxis_transform(),
              ha="left", va="top", fontsize=8, color="crimson")
    ax_x.text(0.995, x_f, rf"target $x_f$ = {x_f:g} m", transform=ax_x.get_yaxis_transform(),
              ha="right", va="bottom", fontsize=8, color="forestgreen")
    ax_x.set_ylim(-chi - 0.06, chi + 0.1)
    ax_x.set_ylabel("trolley x [m]")
    # above the panel, so it never hides a curve
    ax_x.legend(loc="lower left", bbox_to_anchor=(0.0, 1.0), fontsize=7.5, frameon=False,
                borderaxespad=0.2)
    if ax_z is not None:
        tops = [float(np.nanmax(r.x)) for r in results if r.x.size]
        top = max([chi, *tops])
        lo = x_f - 3 * ARRIVAL_TOLERANCE
        hi = top + max(0.25 * (top - lo), 1e-3)
        ax_z.set_ylim(lo, hi)
        ax_z.axhspan(x_f - ARRIVAL_TOLERANCE, x_f + ARRIVAL_TOLERANCE, color="0.85",
                     alpha=0.6, lw=0, label="x_f ± 4 mm")
        ax_z.text(0.995, chi, r"$+\chi$", transform=ax_z.get_yaxis_transform(), ha="right",
                  va="bottom", fontsize=8, color="crimson")
        ax_z.text(0.995, x_f - ARRIVAL_TOLERANCE, r"$x_f \pm$ 4 mm",
                  transform=ax_z.get_yaxis_transform(), ha="right", va="bottom", fontsize=7,
                  color="0.3")
        below = [f"{r.controller} (max x = {t:.3f} m)" for r, t in
                 zip(results, tops, strict=False) if t < lo]
        if below:
            ax_z.text(0.01, 0.06, "below this window: " + ", ".join(below),
                      transform=ax_z.transAxes, fontsize=7.5, color="0.25",
                      bbox={"fc": "white", "ec": "0.7", "alpha": 0.9})
        ax_z.set_ylabel("zoom near $+\\chi$\nx [m]")
        ax_z.ticklabel_format(axis="y", useOffset=False)
    ax_th.axhline(0.0, color="0.6", lw=0.8)
    kicks = getattr(r0.scenario, "disturbance", ()) or ()
    for j, d in enumerate(kicks):
        ax_th.axvline(d.time, color="0.3", ls="-.", lw=0.9,
                      label="swing kick (disturbance)" if j == 0 else None)
    if kicks:
        ax_th.legend(loc="upper right", fontsize=7.5, framealpha=0.9)
    ax_th.set_ylabel(r"swing $\theta$ [°]")
    hoisted = [(r, c) for r, c in zip(results, run_colors(results), strict=True)
               if "rope_length" in r.telemetry]
    if hoisted:  # the hoisting crane (antiswing.hoist_run): the rope length, dashed
        ax_l = ax_th.twinx()
        for r, c in hoisted:
            ax_l.plot(r.time, r.telemetry["rope_length"], ls="--", lw=1.0, color=c)
        ax_l.set_ylabel("rope length l [m]\n(dashed)")
    ax_f.set_ylabel("force F [N]")
    ax_f.set_xlabel("time t [s]")
    forces = np.concatenate([r.force for r in results]) if results else np.zeros(0)
    lin = force_axis_scale(ax_f, forces)
    if lin is not None:
        fmax = np.abs(forces[np.isfinite(forces)]).max()
        ax_f.text(0.995, 0.97, f"symlog: linear within ±{lin:g} N; max |F| = {fmax:.3g} N",
                  transform=ax_f.transAxes, ha="right", va="top", fontsize=7.5,
                  bbox={"fc": "white", "ec": "0.7", "alpha": 0.9})
    for ax in axes[:n_ax]:
        ax.grid(True, alpha=0.3)
    if r0.time.size:
        ax_f.set_xlim(r0.time[0], max(float(r.time[-1]) for r in results if r.time.size))
    fig.suptitle(title or scenario_caption(r0), fontsize=10)
    fig.tight_layout()
    if path is not None:
        save_figure(fig, path)
    return fig


def _check_overlay(results, labels) -> None:
    from .engine import SimulationResult
    from .errors import InputError

    if not results:
        raise InputError("plot: no results to draw")
    for i, r in enumerate(results):
        if not isinstance(r, SimulationResult):
            raise InputError(f"plot: results[{i}] is a {type(r).__name__}, not a "
                             "SimulationResult")
        if not r.time.size:
            raise InputError(f"plot: results[{i}] has no recorded trajectory (run it with "
                             "record=True)")
    if labels is not None:
        if isinstance(labels, str) or len(labels) != len(results):
            raise InputError(f"plot: labels must be one string per result ({len(results)}), "
                             f"got {labels!r:.80}")
    r0 = results[0]
    for i, r in enumerate(results[1:], 1):
        if (r.rail.limit, r.rail.target) != (r0.rail.limit, r0.rail.target):
            raise InputError(
                f"plot: results[{i}] has rail limit {r.rail.limit:g} m and target "
                f"{r.rail.target:g} m, results[0] {r0.rail.limit:g} m and {r0.rail.target:g} m;"
                " the +-chi and x_f lines would be wrong for one of them: plot them apart")


def plot(results, labels=None, path=None, title: str | None = None, zoom: bool = True):
    """Overlay one or several runs: x(t) with the +-chi lines and the target x_f, a zoom
    near +chi, theta(t) [deg] and F(t) [N].

    Parameters
    ----------
    results : SimulationResult or sequence of SimulationResult
        Runs on the same rail (same chi and x_f), recorded (``record=True``).
    labels : sequence of str, optional
        One legend label per run (default: controller and key metrics).
    path : path-like, optional
        Write the figure there as PNG (atomically).
    title : str, optional
        Figure title (default: the first run's scenario, mode and friction).
    zoom : bool
        Draw the zoom panel near +chi.

    Returns
    -------
    matplotlib Figure

    Examples
    --------
    >>> import antiswing as asw
    >>> runs = [asw.simulate_scenario("exp1", k) for k in ("adaptive", "smc")]
    >>> fig = asw.plot(runs, labels=["adaptive (11)", "SMC [36]"], path="exp1.png")
    """
    runs = list(results) if isinstance(results, (list, tuple)) else [results]
    _check_overlay(runs, labels)
    return plot_result(runs, path=path, title=title, zoom=zoom, labels=labels)


def true_omega(result) -> np.ndarray | None:
    """The true omega = [m g, m l, m, d/l, f_r0, k_r] of the run's plant, or None.

    Taken from the plant of ``result.scenario`` through the adaptive law's own
    :func:`antiswing.controllers.adaptive.true_parameters`.
    """
    sc = getattr(result, "scenario", None)
    if sc is None:
        return None
    from .controllers.adaptive import true_parameters
    from .params import pack_plant

    return np.array(true_parameters(pack_plant(sc.plant, sc.friction)))


def plot_estimates(result, path=None, title: str | None = None):
    """omega_hat(t) of the adaptive law, one panel per entry, with the true value.

    Parameters
    ----------
    result : SimulationResult
        A run of the adaptive controller (telemetry ``omega_hat_*``).
    path : path-like, optional
        Write a PNG there (atomically).
    title : str, optional
        Figure title.

    Returns
    -------
    matplotlib Figure
    """
    from .controllers.adaptive import AdaptiveController

    plt = _plt()
    names = AdaptiveController.internal_names
    units = dict(zip(AdaptiveController.telemetry_names, AdaptiveController.telemetry_units,
                     strict=True))
    truth = true_omega(result)
    fig, axes = plt.subplots(3, 2, figsize=(10, 7.6), sharex=True)
    for i, (ax, name) in enumerate(zip(axes.ravel(), names, strict=True)):
        est = result.telemetry[name]
        final = f" (final {est[-1]:.4g})" if est.size else ""
        ax.plot(result.time, est, color="C0", lw=1.4, label=f"estimate{final}")
        vals = est
        if truth is not None:
            ax.axhline(truth[i], color="C3", ls="--", lw=1.2, label=f"true {truth[i]:.4g}")
            vals = np.concatenate([est, [truth[i]]])
        lo, hi = float(np.min(vals)), float(np.max(vals))
        pad = 0.15 * (hi - lo) if hi > lo else max(abs(hi), 1.0) * 0.1
        ax.set_ylim(lo - pad, hi + pad)
        ax.set_ylabel(f"{OMEGA_LABELS.get(name, name)} [{unit_text(units.get(name, ''))}]")
        ax.legend(loc="best", fontsize=7.5, framealpha=0.9)
        ax.grid(True, alpha=0.3)
        ax.axhline(0.0, color="0.6", lw=0.7)
    for ax in axes[-1]:
        ax.set_xlabel("time t [s]")
    fig.suptitle(title or ("adaptive estimates ω̂(t) of (12) against the true ω\n"
                           + scenario_caption(result)), fontsize=9.5)
    fig.tight_layout()
    if path is not None:
        save_figure(fig, path)
    return fig


def plot_lyapunov(result, path=None, title: str | None = None):
    """V(t) of (16) for an adaptive run, with its certificate (17).

    Top: V(t) [J]; in continuous mode also V(0) + the integral of the right side of (17)
    (telemetry ``certificate_integral``), which it must equal.  Middle: in continuous mode
    the residual V(t) - V(0) - integral (integration error only); in sampled mode the
    per-period change V_{k+1} - V_k, whose positive values are where the digital loop
    breaks the monotonicity that (17) gives the continuous law.  Bottom: x(t)
    with the rail limits, where the barrier of (16) lives (off-rail stretches shaded).

    Parameters
    ----------
    result : SimulationResult
        A run of the adaptive controller (telemetry ``lyapunov``).
    path : path-like, optional
        Write a PNG there (atomically).
    title : str, optional
        Figure title.

    Returns
    -------
    matplotlib Figure
    """
    plt = _plt()
    t = result.time
    V = result.telemetry["lyapunov"]
    kicks = [d.time for d in (getattr(result.scenario, "disturbance", ()) or ())]
    cert = result.telemetry.get("certificate_integral")
    chi = result.rail.limit
    fig, (ax_v, ax_r, ax_x) = plt.subplots(3, 1, figsize=(9, 8), sharex=True,
                                           gridspec_kw={"height_ratios": [2, 1.3, 1.3]})
    ax_v.plot(t, V, color="C0", lw=1.6, label="V(t) of (16)")
    if cert is not None:
        ax_v.plot(t, V[0] + cert, color="C1", lw=1.2, ls="--",
                  label=r"V(0) + $\int_0^t$ right side of (17) d$\tau$")
        res = V - V[0] - cert
        ax_r.plot(t, res, color="C2", lw=1.0)
        ax_r.set_ylabel("V − V(0) − ∫(17)\n[J]")
        note = f"max |residual| = {np.max(np.abs(res)):.2e} J"
        note += (" (steps at the kicks: the energy the disturbance injects)" if kicks
                 else " (integration error)")
        ax_r.text(0.01, 0.9, note, transform=ax_r.transAxes, fontsize=8, va="top",
                  bbox={"fc": "white", "ec": "0.8", "alpha": 0.9})
    else:
        dV = np.diff(V)
        ax_r.plot(t[1:], dV, color="C2", lw=0.9)
        ax_r.axhline(0.0, color="0.5", lw=0.8)
        up = dV > 0
        ax_r.plot(t[1:][up], dV[up], "o", color="C3", ms=2.5,
                  label="V increased (not allowed by (17))")
        ax_r.set_ylabel("$V_{k+1} - V_k$ [J]")
        top = float(dV.max()) if dV.size else 0.0
        note = (f"{int(up.sum())} of {dV.size} periods with ΔV > 0, largest {top:+.3g} J"
                if up.any() else f"V never rises (largest change {top:+.3g} J)")
        if kicks and up.any():
            note += "; at the kicks: the energy the disturbance injects"
        ax_r.text(0.01, 0.9, note, transform=ax_r.transAxes, fontsize=8, va="top",
                  bbox={"fc": "white", "ec": "0.8", "alpha": 0.9})
        if up.any():
            ax_r.legend(loc="lower right", fontsize=8)
        if dV.size and np.abs(dV).max() > 0:
            ax_r.set_yscale("symlog", linthresh=max(float(np.percentile(np.abs(dV), 90)),
                                                     1e-12))
    ax_v.text(0.99, 0.95, f"V(0) = {V[0]:.4g} J (mostly the parameter-error energy\n"
              "½(1+κ) ω̃ᵀΓ⁻¹ω̃ with ω̂(0) = 0)", transform=ax_v.transAxes, ha="right",
              va="top", fontsize=8, bbox={"fc": "white", "ec": "0.8", "alpha": 0.9})
    ax_v.set_ylabel("V [J]")
    ax_v.ticklabel_format(axis="y", useOffset=False)
    ax_v.legend(loc="center right", fontsize=8)
    ax_x.plot(t, result.x, color="C0", lw=1.3)
    for sgn in (1, -1):
        ax_x.axhline(sgn * chi, color="crimson", ls="--", lw=1.1,
                     label=rf"$\pm\chi$ = ±{chi:g} m" if sgn > 0 else None)
    ax_x.axhline(result.rail.target, color="0.4", ls=":", lw=1.0, label="target $x_f$")
    ax_x.set_ylim(-chi - 0.05, max(chi, float(np.max(result.x))) + 0.05)
    for j, tk in enumerate(kicks):
        for ax in (ax_v, ax_r, ax_x):
            ax.axvline(tk, color="0.3", ls="-.", lw=0.9,
                       label="swing kick" if (j == 0 and ax is ax_x) else None)
    outside = np.abs(result.x) >= chi
    if outside.any():
        for ax in (ax_v, ax_r, ax_x):
            ax.fill_between(t, 0, 1, where=outside, transform=ax.get_xaxis_transform(),
                            color="crimson", alpha=0.12, lw=0,
                            label="|x| ≥ χ (off the rail)" if ax is ax_x else None)
    ax_x.set_ylabel("trolley x [m]")
    ax_x.legend(loc="lower right", fontsize=8)
    ax_x.set_xlabel("time t [s]")
    for ax in (ax_v, ax_r, ax_x):
        ax.grid(True, alpha=0.3)
    fig.suptitle(title or ("Lyapunov function V(t) of (16) and its certificate (17)\n"
                           + scenario_caption(result)), fontsize=9.5)
    fig.tight_layout()
    if path is not None:
        save_figure(fig, path)
    return fig


def save_figure(fig, path, dpi: int = DPI, close: bool = True) -> None:
    """Save ``fig`` as PNG at ``path``, atomically (complete or absent, never partial).

    Parameters
    ----------
    fig : matplotlib Figure
    path : path-like
        Destination; parent folders are created.
    dpi : int
        Resolution [pixels per inch].
    close : bool
        Close the figure afterwards (frees its memory in long batch runs).
    """
    import io

    from .io import atomic_write_bytes

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    atomic_write_bytes(Path(path), buf.getvalue())
    if close:
        _plt().close(fig)
