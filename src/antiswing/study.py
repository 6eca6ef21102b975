"""``antiswing study digital``: where the paper's rail guarantee breaks in a digital loop.

The study is a set of paired campaigns (:mod:`antiswing.campaign`; no second sweep
engine): one factor of the digital loop at a time is moved over its levels while the
others stay at a baseline, and every level runs the *same* design of plants (payload mass
and rope length drawn by a Latin hypercube from the same seed, the same per-sample seeds),
so the levels are paired with each other as well as the controllers within a level.

Factors (each level is a set of scenario overrides):

* ``rate``: control period 10 ms ... 0.1 ms (100 Hz ... 10 kHz);
* ``force_limit``: drive saturation F_max (none, 50 ... 12 N);
* ``encoder``: encoder resolution (none, 1 um ... 100 um per count);
* ``delay``: drive delay 0 ... 10 ms;
* ``jitter``: sampling jitter 0 ... 0.9 ms at 1 kHz;
* ``friction``: the static friction f_r0, 0 ... 4.4 N.

The baseline is the scenario with the rail friction f_r0 = ``baseline_friction`` (0.5 N
by default: light enough that the paper's adaptive law overshoots, heavy enough to be a
real rail) and every digital effect off, at the scenario's control period.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from .errors import InputError
from .io import atomic_write_text

CONTROLLERS = ("adaptive", "active", "smc")

#: factor -> (label, unit, [(level label, numeric value or None, overrides), ...])
FACTORS = {
    "rate": ("control rate", "Hz", [
        (f"{1 / T:g} Hz", 1 / T, {"simulation.control_period": T})
        for T in (0.01, 0.005, 0.002, 0.001, 0.0005, 0.0002, 0.0001)]),
    "force_limit": ("drive force limit F_max", "N", [
        ("none", None, {}), *[(f"{f:g} N", f, {"drive.force_limit": f})
                              for f in (50.0, 30.0, 20.0, 12.0)]]),
    "encoder": ("encoder resolution", "um/count", [
        ("ideal", 0.0, {}), *[(f"{r * 1e6:g} um", r * 1e6, {"sensors.encoder_resolution": r})
                              for r in (1e-6, 1e-5, 1e-4)]]),
    "delay": ("drive delay", "ms", [
        (f"{d * 1e3:g} ms", d * 1e3, {"drive.delay": d}) for d in (0.0, 0.001, 0.002, 0.005,
                                                                    0.01)]),
    "jitter": ("sampling jitter at 1 kHz", "ms", [
        (f"{j * 1e3:g} ms", j * 1e3, {"timing.jitter": j, "simulation.control_period": 1e-3})
        for j in (0.0, 0.0001, 0.0003, 0.0005, 0.0009)]),
    "friction": ("static friction f_r0", "N", [
        (f"{f:g} N", f, {"friction.static": f}) for f in (0.0, 0.5, 1.0, 2.0, 4.4)]),
}

REPORTED = ("settling_time", "max_abs_theta_deg", "final_error", "max_abs_force",
            "worst_excursion", "crossing_speed")
#: Metrics of the guard's price (paired differences guard - no guard).
PRICE = ("settling_time", "max_abs_theta_deg", "abs_final_error", "max_abs_force")


def mechanism_numbers(scenario) -> dict:
    """The numbers behind the failure mechanisms, for the scenario's rail and gains.

    * the rail term of (11) at distances delta inside chi, against one encoder count and
      a drive limit;
    * the force one sample at delta holds for a whole period, and the speed it gives;
    * the sign of the rail term beyond chi (it changes at x = chi^2 / x_f);
    * the rail term of (45) at +chi and -chi;
    * the trolley speed at which the barrier is met, and how far one period carries it.
    """
    from .controllers.active import active_constraint_term
    from .controllers.adaptive import rail_term

    chi = scenario.rail.limit
    x_f = scenario.rail.target
    g = scenario.controller.adaptive
    mass = scenario.plant.trolley_mass + scenario.plant.payload_mass
    T = scenario.simulation.control_period
    inside = []
    for delta in (1e-3, 1e-4, 1e-5, 1e-6, 1e-7):
        x = chi - delta
        f = float(rail_term(x, x - x_f, chi, g.k_e))
        inside.append({"delta_m": delta, "rail_term_N": f,
                       "held_one_period_dv_m_s": f * T / mass})
    beyond = []
    for delta in (1e-6, 1e-5, 1e-3, 0.5 * (chi * chi / x_f - chi), 2 * (chi * chi / x_f - chi),
                  1e-2):
        x = chi + delta
        beyond.append({"delta_m": delta, "rail_term_N": float(rail_term(x, x - x_f, chi, g.k_e))})
    n_exp = 2 * scenario.controller.active.N + 1
    frictionless = scenario.with_overrides({"friction.static": 0.0, "friction.quadratic": 0.0})
    run = frictionless.simulate("adaptive", record=False).metrics
    return {
        "chi_m": chi, "target_m": x_f, "k_e": g.k_e, "control_period_s": T,
        "rail_term_inside": inside,
        "rail_term_beyond": beyond,
        "outward_beyond_m": chi * chi / x_f,
        "active_rail_term_at_plus_chi_N": float(active_constraint_term(chi, chi - x_f, chi,
                                                                       n_exp)),
        "active_rail_term_at_minus_chi_N": float(active_constraint_term(-chi, -chi - x_f, chi,
                                                                        n_exp)),
        "frictionless_adaptive": {
            "crossing_speed_m_s": run["crossing_speed"],
            "distance_per_period_m": (run["crossing_speed"] or 0.0) * T,
            "max_x_m": run["max_x"], "violated": run["violated"],
        },
    }


def _level_summary(table, summary: dict) -> dict:
    """Per controller: violation rate (all runs) with its Wilson interval, status counts,
    and medians of the reported metrics over the runs that ended ``ok`` (a diverged run's
    last numbers describe a catapult, not a crane)."""
    ctrl = np.asarray(table.column("controller").to_pylist())
    status = np.asarray(table.column("status").to_pylist())
    out = {}
    for name, d in summary["controllers"].items():
        rows = ctrl == name
        ok = rows & (status == "ok")
        c = {"violation_rate": d["violation"]["rate"], "violation_ci95": d["violation"]["ci95"],
             "violations": d["violation"]["count"], "runs": d["runs"], "status": d["status"]}
        if "guard_assumptions_ok" in table.column_names:
            g = np.asarray(table.column("guard_assumptions_ok").to_pylist(), dtype=object)[rows]
            c["guard_outside"] = int(sum(1 for v in g if v is False))
        settle = table.column("settling_time").to_numpy(zero_copy_only=False)[ok]
        c["settled_fraction"] = float(np.isfinite(settle.astype(float)).sum()) / d["runs"]
        for k in REPORTED:
            v = table.column(k).to_numpy(zero_copy_only=False)[ok].astype(float)
            v = v[np.isfinite(v)]
            c[f"{k}_median"] = float(np.median(v)) if v.size else None
        out[name] = c
    return out


def _metric_by_sample(table, name: str, metric: str) -> np.ndarray:
    """``metric`` of controller ``name`` per sample (NaN where missing or not ``ok``)."""
    ctrl = np.asarray(table.column("controller").to_pylist())
    status = np.asarray(table.column("status").to_pylist())
    sample = table.column("sample").to_numpy()
    col = "final_error" if metric == "abs_final_error" else metric
    v = table.column(col).to_numpy(zero_copy_only=False).astype(float)
    if metric == "abs_final_error":
        v = np.abs(v)
    rows = ctrl == name
    out = np.full(int(sample.max()) + 1, np.nan)
    ok = rows & (status == "ok")
    out[sample[ok]] = v[ok]
    return out


def guard_price(unguarded, guarded, seed: int, controllers=CONTROLLERS) -> dict:
    """Paired differences (guarded - unguarded) of :data:`PRICE` per controller, with
    seeded bootstrap 95 % intervals, over the samples where both runs have the metric."""
    from .stats import paired_mean_difference

    out = {}
    for j, name in enumerate(controllers):
        out[name] = {}
        for i, metric in enumerate(PRICE):
            rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(7, j, i)))
            a = _metric_by_sample(guarded, name, metric)
            b = _metric_by_sample(unguarded, name, metric)
            out[name][metric] = paired_mean_difference(a, b, rng)
    return out


#: What a study writes in its folder (an earlier study there is refused without overwrite).
OWNED = {"study.json": "file", "study.md": "file", "figures": "dir", "campaigns": "dir"}


def parse_factors(text) -> list[str]:
    """``"rate,friction"`` -> the factor names (one-line errors for an empty, unknown or
    repeated name); None -> every factor."""
    if text is None:
        return list(FACTORS)
    items = [f.strip() for f in str(text).split(",")]
    if not any(items):
        raise InputError(f"--factors = {str(text)[:80]!r}: empty; give a comma-separated "
                         f"subset of {', '.join(FACTORS)}, or omit it for all of them")
    for f in items:
        if f not in FACTORS:
            raise InputError(f"--factors = {str(text)[:80]!r}: {f[:40]!r} is not a factor "
                             f"(one of {', '.join(FACTORS)})")
    if len(set(items)) != len(items):
        raise InputError(f"--factors = {str(text)[:80]!r}: a factor is listed twice")
    return items


def run_study(scenario: str, out, n: int = 200, seed: int = 0, t_final: float | None = None,
              guard: bool = False, baseline_friction: float = 0.5, factors=None,
              overrides: dict | None = None, progress: bool = True,
              overwrite: bool = False, guard_force_limit: float | None = None,
              controllers=CONTROLLERS) -> dict:
    """Run the digital study and write ``study.json``, ``study.md`` and the figures.

    Parameters
    ----------
    scenario : str
        Bundled scenario name or TOML path.
    out : path-like
        Output folder (each level's campaign goes to ``campaigns/<factor>/<level>``).
    n : int
        Samples per level.
    seed : int
        Campaign seed (the same for every level: the levels are paired).
    t_final : float, optional
        Horizon [s].
    guard : bool
        Run every level twice, without and with the rail guard, and report the guard's
        violations and its paired price.  The rule of every command
        (:func:`antiswing.guard.guard_overrides`): the guard needs a drive force limit,
        the scenario's ``[drive] force_limit`` or ``guard_force_limit``; without either
        the study is refused (nothing written).  Both arms run on the same drive: that
        limit wherever a level sets none (the ``force_limit`` levels set their own).
    guard_force_limit : float, optional
        ``--guard-force-limit`` [N]: the drive force limit of the study's base scenario
        (as ``drive.force_limit`` in ``overrides``); only with ``guard``.
    overwrite : bool
        Replace an earlier study in ``out`` (otherwise refused).
    controllers : str or sequence of str
        The controllers of every level's paired campaign (default the paper's three):
        built-in names or references to your own laws (``FILE.py:Class``, as
        ``campaign --controllers``).

    Every level's campaign (each of its samples) is validated before anything is
    written; the study is written into a temporary folder beside ``out`` and moved into
    place when it is complete (:mod:`antiswing.outdir`).
    """
    from .campaign import build_spec, make_design, paired_box, validate_samples
    from .guard import guard_info, guard_overrides
    from .outdir import StagedDir, check_target
    from .scenario import load_scenario

    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
        raise InputError(f"--n = {n!r}: the study needs at least 2 samples per level")
    factors = parse_factors(",".join(factors) if isinstance(factors, (list, tuple))
                            else factors)
    target = check_target(out, "--out", owned=OWNED, overwrite=overwrite)
    base_over = {"friction.static": baseline_friction, **(overrides or {})}
    # --guard [--guard-force-limit N]: the guard's one rule; the force limit goes into the
    # base, so both arms of every level run on the same drive (a fair pairing)
    guard_on = guard_overrides(guard, guard_force_limit, base_over)
    base_over.update({k: v for k, v in guard_on.items() if k != "guard.enabled"})
    base = load_scenario(scenario, base_over)
    guarded_base = None
    if guard:  # refused here, with the fix named, when the base has no force limit
        guarded_base = guard_info(load_scenario(scenario, {**base_over, **guard_on}))
    # every level's campaign, validated (each sample) before anything is written
    plans = {}
    for factor in factors:
        for lev_label, _value, over in FACTORS[factor][2]:
            level_over = {**base_over, **over}
            arms = [build_spec(scenario, n=n, controllers=controllers, vary=paired_box(base), seed=seed,
                               overrides=level_over, t_final=t_final)]
            if guard:
                arms.append(build_spec(scenario, n=n, controllers=controllers, vary=paired_box(base),
                                       seed=seed,
                                       # the level's own drive limit stays (in level_over)
                                       overrides={**level_over, "guard.enabled": True},
                                       t_final=t_final))
            for spec in arms:
                validate_samples(spec, make_design(spec))
            plans[factor, lev_label] = arms
    with StagedDir(target, "--out", owned=OWNED, overwrite=overwrite) as stage:
        results = _study_into(stage.path, base, base_over, plans, factors, n, seed, t_final,
                              guard, progress, guarded_base)
        stage.commit()
    return results


def _study_into(out: Path, base, base_over, plans, factors, n, seed, t_final, guard,
                progress, guarded_base=None) -> dict:
    """The body of :func:`run_study`: run the planned campaigns and write into ``out``."""
    from .campaign import paired_box, run_campaign
    from .guard import guard_info

    results: dict = {"scenario": base.name, "samples_per_level": n, "seed": seed,
                     "baseline": base_over, "guard": guard,
                     # the guard's bound where a level sets no force limit (None: no guard)
                     "guard_base": guarded_base, "vary": list(paired_box(base)),
                     "t_final": t_final or base.simulation.t_final,
                     "mechanisms": mechanism_numbers(base), "factors": {},
                     "controllers": list(next(iter(plans.values()))[0].controllers)}
    # one overall bar over every campaign of the study (factor, level, i/N), instead of
    # one unlabeled bar per campaign
    n_campaigns = sum(len(FACTORS[f][2]) for f in factors) * (2 if guard else 1)
    bar, tid = _study_progress(n_campaigns, progress)
    with bar:
        for factor in factors:
            label, unit, levels = FACTORS[factor]
            rows = []
            for lev_label, value, over in levels:
                bar.update(tid, description=f"{factor} = {lev_label}")
                folder = out / "campaigns" / factor / _slug(lev_label)
                spec = plans[factor, lev_label][0]
                res = run_campaign(spec, folder / "unguarded" if guard else folder,
                                   progress=False, figures=False, validate=False)
                bar.advance(tid)
                row = {"level": lev_label, "value": value, "overrides": over,
                       "factor": factor,
                       # the drive limit both arms ran with [N] (None: unlimited)
                       "drive_force_limit": spec.base.drive.force_limit,
                       "controllers": _level_summary(res.table, res.summary)}
                if guard:
                    gspec = plans[factor, lev_label][1]
                    gres = run_campaign(gspec, folder / "guarded", progress=False,
                                        figures=False, validate=False)
                    bar.advance(tid)
                    # the guarded arm's bound F_b, as every guarded output states it
                    row["guard"] = guard_info(gspec.base)
                    row["guarded"] = _level_summary(gres.table, gres.summary)
                    row["price"] = guard_price(res.table, gres.table, seed,
                                               results["controllers"])
                rows.append(row)
            results["factors"][factor] = {"label": label, "unit": unit, "levels": rows}
    atomic_write_text(out / "study.json", json.dumps(results, indent=2, allow_nan=False) + "\n")
    atomic_write_text(out / "study.md", study_markdown(results))
    plot_study(results, out / "figures")
    return results


def _study_progress(total: int, enabled: bool):
    """One rich progress bar on stderr over the study's ``total`` campaigns."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    bar = Progress(TextColumn("[bold]study digital"), BarColumn(bar_width=12),
                   MofNCompleteColumn(), TextColumn("campaigns  {task.description}"),
                   console=Console(stderr=True), disable=not enabled)
    return bar, bar.add_task("", total=total)


def _slug(text: str) -> str:
    return "".join(ch if ch.isalnum() or ch in ".-" else "_" for ch in text)


def _f(v, fmt=".3g"):
    if v is None:
        return "-"
    if isinstance(v, float) and not math.isfinite(v):
        return "-"
    return format(v, fmt)


def study_markdown(results: dict) -> str:
    """The study's tables (one per factor)."""
    lines = [f"# Digital study of `{results['scenario']}`", "",
             f"{results['samples_per_level']} paired samples per level (payload mass and rope "
             f"length by Latin hypercube, seed {results['seed']}), horizon "
             f"{results['t_final']:g} s, baseline {results['baseline']}"
             + _guard_sentence(results) + ".", "",
             "Violation: share of runs with |x| >= chi at some integration node, with the "
             "95 % Wilson interval. Settled: share of runs that settle (4 mm, 0.5 deg) "
             "before the horizon; medians over the runs that ended `ok` and where the metric "
             "exists; diverged: runs stopped at the hard stop or by a non-finite force.", ""]
    for d in results["factors"].values():
        lines += [f"## {d['label']} [{d['unit']}]", "",
                  "| level | controller | violated [95% CI] | diverged | settled | "
                  "median settling [s] | median max swing [deg] | median final error [m] | "
                  "median max abs F [N] | median crossing speed [m/s] |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for row in d["levels"]:
            for name, c in row["controllers"].items():
                lo, hi = c["violation_ci95"]
                div = c["status"].get("diverged", 0) + c["status"].get("solver_failed", 0)
                lines.append(
                    f"| {_level_text(row)} | {name} | {100 * c['violation_rate']:.1f} % "
                    f"[{100 * lo:.1f}, {100 * hi:.1f}] | {div} | "
                    f"{100 * c['settled_fraction']:.0f} % | {_f(c.get('settling_time_median'))}"
                    f" | {_f(c.get('max_abs_theta_deg_median'))} | "
                    f"{_f(c.get('final_error_median'))} | {_f(c.get('max_abs_force_median'))} |"
                    f" {_f(c.get('crossing_speed_median'))} |")
        lines.append("")
        if results["guard"]:
            lines += _guard_markdown(d)
    return "\n".join(lines)


def _level_text(row: dict) -> str:
    """A level's label; the force_limit sweep's "none" names the drive limit it ran with
    when the base has one (a guarded study: the guard's force limit)."""
    dfl = row.get("drive_force_limit")
    if row.get("factor") == "force_limit" and row["value"] is None and dfl is not None:
        return f"{row['level']} (base: {dfl:g} N)"
    return row["level"]


def _guard_sentence(results: dict) -> str:
    """How the study used the guard, with its force bound (empty without the guard)."""
    if not results["guard"]:
        return ""
    info = results.get("guard_base")
    bound = (f" ({info['label']} where a level sets no drive force limit, both arms on the "
             "same drive; a force_limit level's own F_max otherwise)") if info else ""
    return ", every level also run with the rail guard" + bound


def _guard_markdown(d: dict) -> list[str]:
    lines = ["With the rail guard (paired with the table above: same plants, same seeds, same "
             "drive): violations, and the price as mean paired differences guarded - "
             "unguarded with 95 % bootstrap intervals (over samples where both runs have the "
             "metric).", "",
             "| level | guard bound F_b [N] | controller | violated guarded [95% CI] | "
             "outside assumptions | settled guarded | d settling [s] | d max swing [deg] | "
             "d abs final error [mm] | d max abs F [N] |",
             "|---|---|---|---|---|---|---|---|---|---|"]

    def ci(p, scale=1.0):
        if p["mean"] is None:
            return "-"
        if p["ci"] is None:
            return f"{scale * p['mean']:+.3g}"
        return (f"{scale * p['mean']:+.3g} [{scale * p['ci'][0]:+.3g}, "
                f"{scale * p['ci'][1]:+.3g}]")

    for row in d["levels"]:
        info = row.get("guard")
        bound = f"≤ {info['force_limit']:g}" if info else "-"
        for name, c in row["guarded"].items():
            lo, hi = c["violation_ci95"]
            pr = row["price"][name]
            lines.append(
                f"| {_level_text(row)} | {bound} | {name} | {100 * c['violation_rate']:.1f} % "
                f"[{100 * lo:.1f}, {100 * hi:.1f}] | {c.get('guard_outside', 0)} | "
                f"{100 * c['settled_fraction']:.0f} % | {ci(pr['settling_time'])} | "
                f"{ci(pr['max_abs_theta_deg'])} | {ci(pr['abs_final_error'], 1e3)} | "
                f"{ci(pr['max_abs_force'])} |")
    lines.append("")
    return lines


def level_axis(levels: list[dict]) -> tuple[np.ndarray, str, float]:
    """Positions of the levels on a numeric axis, its scale, and the controllers' offset.

    Levels sit at their numeric ``value`` (a level without one, e.g. "none" for no force
    limit, one step beyond the largest, labelled as it is).  The axis is logarithmic when
    the values are positive and span 20x or more (the control rate), symmetric-log when
    they also include 0 (the encoder resolution), else linear.

    Returns
    -------
    xs : ndarray
        One position per level.
    scale : {"linear", "log", "symlog"}
    step : float
        The controllers' side-by-side offset: additive (linear) or a factor (log scales).
    """
    vals = [r["value"] for r in levels]
    known = np.array([v for v in vals if v is not None], dtype=float)
    if known.size == 0:
        return np.arange(len(levels), dtype=float), "linear", 0.08
    pos = known[known > 0]
    wide = pos.size >= 2 and pos.max() / pos.min() >= 20
    scale = "linear"
    if wide:
        scale = "log" if np.all(known > 0) else "symlog"
    if scale == "linear":
        span = float(known.max() - known.min()) or 1.0
        beyond = known.max() + 0.25 * span
        step = 0.012 * span
    else:
        beyond = known.max() * 3.0
        step = (pos.max() / pos.min()) ** 0.012
    xs = np.array([beyond if v is None else float(v) for v in vals])
    return xs, scale, step


def plot_study(results: dict, folder: Path) -> None:
    """One figure per factor (:func:`study_figure`), written as ``<factor>.png``."""
    import io

    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from .io import atomic_write_bytes

    folder = Path(folder)
    for factor in results["factors"]:
        fig = study_figure(results, factor)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=110)
        plt.close(fig)
        atomic_write_bytes(folder / f"{factor}.png", buf.getvalue())


def study_figure(results: dict, factor: str):
    """Violation rate with its CI, settled share and median max swing against the levels
    of ``factor``, on a numeric axis (:func:`level_axis`)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from .plotting import unit_text

    d = results["factors"][factor]
    levels = d["levels"]
    labels = [r["level"] for r in levels]
    xs, scale, step = level_axis(levels)
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for j, name in enumerate(results.get("controllers", CONTROLLERS)):
        rate = np.array([100 * r["controllers"][name]["violation_rate"] for r in levels])
        ci = np.array([[100 * v for v in r["controllers"][name]["violation_ci95"]]
                       for r in levels])
        # side by side (so that equal values stay visible), by a fixed share of the axis
        off = xs * (step ** (j - 1) - 1.0) if scale != "linear" else (j - 1) * step
        axes[0].errorbar(xs + off, rate, yerr=[rate - ci[:, 0], ci[:, 1] - rate],
                         marker="o", capsize=3, label=name, color=f"C{j}")
        if results["guard"]:
            grate = [100 * r["guarded"][name]["violation_rate"] for r in levels]
            axes[0].plot(xs + off, grate, ls="--", marker="x", color=f"C{j}",
                         label=f"{name} + guard")
            axes[1].plot(xs + off, [100 * r["guarded"][name]["settled_fraction"]
                                    for r in levels], ls="--", marker="x", color=f"C{j}")
        axes[1].plot(xs + off, [100 * r["controllers"][name]["settled_fraction"]
                                for r in levels], marker="s", color=f"C{j}", label=name)
        sw = [r["controllers"][name].get("max_abs_theta_deg_median") for r in levels]
        axes[2].plot(xs + off, [np.nan if v is None else v for v in sw], marker="^",
                     color=f"C{j}", label=name)
    axes[0].set_ylabel("runs that left the rail [%]")
    axes[0].set_ylim(-5, 105)
    axes[1].set_ylabel("runs settled within the horizon [%]")
    axes[1].set_ylim(-5, 105)
    axes[2].set_ylabel("median max |θ| [°]")
    for ax in axes:
        if scale == "symlog":
            pos = xs[xs > 0]
            ax.set_xscale("symlog", linthresh=float(pos.min()), linscale=0.5)
        elif scale == "log":
            ax.set_xscale("log")
        ax.set_xticks(xs, [unit_text(lab) for lab in labels], rotation=30, ha="right",
                      fontsize=8)
        ax.minorticks_off()
        ax.set_xlabel(f"{d['label']} [{unit_text(d['unit'])}]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"{results['scenario']}: {d['label']}"
                 + (" (dashed: with the rail guard"
                    + (f", {results['guard_base']['label']} where a level sets no limit"
                       if results.get("guard_base") else "") + ")"
                    if results["guard"] else "")
                 + f", {results['samples_per_level']} paired samples per level, 95 % "
                 "Wilson intervals", fontsize=10)
    fig.tight_layout()
    return fig


def study_cli(args) -> int:
    """``antiswing study digital SCENARIO [--out DIR] [--n N] [--seed S] [--t-final S]
    [--guard [--guard-force-limit N]] [--factors a,b] [--set k=v ...]``."""
    from .scenario import parse_assignment

    overrides = {}
    for item in args.set or ():
        k, v = parse_assignment(item)
        overrides[k] = v
    res = run_study(args.scenario, args.out, n=args.n, seed=args.seed or 0,
                    t_final=args.t_final, guard=args.guard,
                    guard_force_limit=getattr(args, "guard_force_limit", None),
                    factors=parse_factors(getattr(args, "factors", None)),
                    controllers=getattr(args, "controllers", None) or CONTROLLERS,
                    overrides=overrides, overwrite=getattr(args, "overwrite", False))
    print(study_markdown(res))
    print(f"wrote {args.out}/study.json, study.md, figures/ and campaigns/")
    return 0
