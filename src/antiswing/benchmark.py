"""``antiswing benchmark``: a leaderboard of controllers x safety layers on digital loops.

Every *cell* is one controller under one safety layer, at one digital-loop *level*:

* controllers: the built-in laws (adaptive, active, smc, pd; compiled), the baselines of
  docs/BASELINES.md (shaper, compiled; mpc, nmpc, planner, Python controllers) and any user law by
  reference (``FILE.py:Class``, ``package.module:Class``);
* safety layers: ``none``; ``guard`` (the rail guard of :mod:`antiswing.guard`, switched
  on by ``guard.enabled = true`` on the level's drive force limit, the one rule of
  :func:`antiswing.guard.guard_overrides`); ``cbf`` (the controller behind
  :class:`antiswing.controllers.cbf.CBFSafetyFilter`, the campaign reference ``cbf:X``
  labelled ``X+cbf``, resolved by :meth:`antiswing.scenario.Scenario.make_controller`);
* levels (:data:`LEVELS`): ``ideal``, ``drive`` and ``slow`` digital loops, each with a
  drive force limit (the guard and the CBF filter need one).

No second sweep engine: every (level, safety layer) is a paired campaign
(:mod:`antiswing.campaign`) of all its controllers, with the same seed and the same varied
box (payload mass and rope length), sampled by the scrambled Sobol design.  Sobol points
and the per-sample seeds (:func:`antiswing.campaign.sample_seeds`) do not depend on the
number of samples, so sample ``i`` is the same plant with the same noise seed in *every*
cell, and the slow (Python) controllers may run on the first ``n_slow`` samples only and
still pair with the first ``n_slow`` samples of every other cell.  Fast cells (a compiled
law without the CBF filter) run ``n`` samples; slow cells (the baselines, a Python user
law, every ``cbf`` cell) run ``n_slow``.

Ranking (:func:`rank_key`), per level: first the violation rate (share of runs that left
the rail), then the median move time over all runs (a run that never arrives within 4 mm,
or did not end ``ok``, counts as infinitely slow), then the upper end of the violation
rate's 95 % Wilson interval (the better-evidenced of two equal cells first), then the
cell's name.  Not the Wilson bound first: the slow cells run fewer samples, so ranking
by the bound would rank by sample count (0/8 has an upper bound of 32 %, 0/32 of 11 %).

Compute time per control step (:func:`compute_time`): one recorded run of the level's
base scenario (nominal plant) per cell, with the cell's safety layer.  A Python
controller's ``law`` is timed in that run, call by call, with :func:`time.perf_counter_ns`;
a compiled law's ``law`` (the kernel called from Python) is called again once per control
instant along the recorded trajectory, in order, and timed: an upper bound (not the
kernel in the generated loop).  Median and 99th percentile.  The safety layer's own cost
is a field of its own (``safety_compute``): the CBF filter's part of the filtered law's
calls, and the guard's kernel replayed along the recorded guarded run
(:func:`guard_compute_time`).
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from .errors import InputError, short_repr
from .io import atomic_write_bytes, atomic_write_text

SAFETY = ("none", "guard", "cbf")
DEFAULT_CONTROLLERS = ("adaptive", "active", "smc", "pd", "shaper", "mpc", "nmpc",
                       "planner")
DEFAULT_LEVELS = ("ideal", "drive", "slow")
FORCE_LIMIT = 50.0  # [N] drive saturation of every level (8 kg crane: 6 m/s^2)

_DRIVE = {"drive.force_limit": FORCE_LIMIT,
          "drive.lag": 0.005,                  # current loop + motor: 5 ms time constant
          "sensors.encoder_resolution": 1e-5,  # 10 um per count on the trolley
          "sensors.angle_resolution": 0.09,    # 4000 counts per turn on the rope angle
          "sensors.velocity_filter": 0.005}    # velocities by a 5 ms filtered difference
#: level -> (description, scenario overrides)
LEVELS = {
    "ideal": ("1 kHz, ideal sensors and drive, F_max = 50 N",
              {"simulation.control_period": 0.001, "drive.force_limit": FORCE_LIMIT}),
    "drive": ("1 kHz, typical drive: F_max = 50 N, 5 ms first-order lag, 10 um encoder, "
              "0.09 deg angle encoder, 5 ms filtered-difference velocities",
              {"simulation.control_period": 0.001, **_DRIVE}),
    "slow": ("100 Hz PLC loop on the typical drive: + 10 ms command delay (one period), "
             "1 ms sampling jitter",
             {**_DRIVE, "simulation.control_period": 0.01, "drive.delay": 0.01,
              "timing.jitter": 0.001}),
}
#: Metrics reported per cell (campaign columns; move time is ``arrival_time``).
METRICS = ("arrival_time", "settling_time", "payload_settling_time", "max_abs_theta_deg",
           "residual_swing_deg", "max_abs_force", "force_energy", "guard_interventions")
#: Metrics of the paired differences against the reference cell.
DIFF_METRICS = ("arrival_time", "settling_time", "payload_settling_time",
                "max_abs_theta_deg", "max_abs_force", "force_energy")
QUICK = {"n": 16, "n_slow": 4, "t_final": 8.0}

#: What a benchmark writes in its folder (an earlier one is refused without --overwrite).
OWNED = {"leaderboard.md": "file", "summary.json": "file", "results.parquet": "file",
         "results.csv": "file", "figures": "dir", "campaigns": "dir"}


def _items(text, flag: str, allowed=None) -> list[str]:
    """Comma-separated ``text`` (or a sequence) -> names; one-line errors for an empty,
    unknown or repeated name."""
    items = ([t.strip() for t in text.split(",")] if isinstance(text, str)
             else [str(t).strip() for t in text])
    shown = short_repr(text if isinstance(text, str) else ",".join(items))
    if not items or not all(items):
        raise InputError(f"{flag} = {shown}: empty entry; give a comma-separated list"
                         + (f" of {', '.join(allowed)}" if allowed else ""))
    if allowed is not None:
        for it in items:
            if it not in allowed:
                raise InputError(f"{flag} = {shown}: {it[:40]!r} is not one of "
                                 f"{', '.join(allowed)}")
    if len(set(items)) != len(items):
        raise InputError(f"{flag} = {shown}: an entry is listed twice")
    return items


def parse_levels(text) -> list[str]:
    return _items(text if text is not None else DEFAULT_LEVELS, "--levels", tuple(LEVELS))


def parse_safety(text) -> list[str]:
    return _items(text if text is not None else SAFETY, "--safety", SAFETY)


def parse_controllers(text) -> list[str]:
    """Controller references (checked by :func:`antiswing.campaign.build_spec`); ``cbf:X``
    is refused here (the CBF filter is the ``--safety cbf`` layer)."""
    items = _items(text if text is not None else DEFAULT_CONTROLLERS, "--controllers")
    for it in items:
        if it.startswith("cbf:"):
            raise InputError(f"--controllers = {short_repr(text)}: {it[:40]!r}: the CBF "
                             "filter is a safety layer (--safety cbf), not a controller")
    return items


def _is_fast(ref: str) -> bool:
    """A compiled law (runs in the batch kernel): the n-sample tier."""
    from .campaign import _python_refs

    return not _python_refs((ref,))


def cell_name(label: str, safety: str) -> str:
    """``adaptive/none``, ``adaptive/guard``, ``adaptive/cbf``."""
    return f"{label}/{safety}"


def rank_key(cell: dict) -> tuple:
    """The ranking rule: (violation rate, median move time over all runs with
    never-arrived as inf, upper 95 % Wilson bound of the violation rate, cell name);
    smaller first."""
    mt = cell["move_time_median"]
    return (cell["violations"] / cell["runs"], math.inf if mt is None else mt,
            cell["violation_ci95"][1], cell["cell"])


def plan(scenario: str, n: int, n_slow: int, levels, safety, controllers, seed: int,
         t_final, overrides) -> dict:
    """Validate every campaign of the benchmark: ``{(level, safety, tier): CampaignSpec}``
    (tier ``fast``/``slow``), every sample of each built once."""
    from .campaign import build_spec, make_design, paired_box, validate_samples
    from .guard import guard_overrides
    from .scenario import load_scenario

    vary = paired_box(load_scenario(scenario, overrides))
    specs = {}
    fast = [c for c in controllers if _is_fast(c)]
    slow = [c for c in controllers if not _is_fast(c)]
    for level in levels:
        lev_over = {**(overrides or {}), **LEVELS[level][1]}
        for layer in safety:
            over = dict(lev_over)
            refs = {"fast": list(fast), "slow": list(slow)}
            if layer == "guard":
                over.update(guard_overrides(True, None, over))
            if layer == "cbf":  # every CBF cell is a Python controller: the slow tier
                refs = {"fast": [], "slow": [f"cbf:{c}" for c in controllers]}
            for tier, names in refs.items():
                if not names:
                    continue
                spec = build_spec(scenario, n=n if tier == "fast" else n_slow,
                                  controllers=names, vary=vary, sampler="sobol", seed=seed,
                                  overrides=over, t_final=t_final)
                validate_samples(spec, make_design(spec))
                specs[level, layer, tier] = spec
    return specs


def run_benchmark(scenario: str, out, n: int | None = None, n_slow: int | None = None,
                  levels=None, safety=None, controllers=None, seed: int = 0,
                  t_final: float | None = None, quick: bool = False,
                  reference: str = "adaptive/none", overrides: dict | None = None,
                  overwrite: bool = False, progress: bool = True,
                  timing: bool = True) -> dict:
    """Run the leaderboard and write ``leaderboard.md``, ``summary.json``, the results
    table (Parquet and CSV), the figures and every cell's campaign folder.

    Parameters
    ----------
    scenario : str
        Bundled scenario name or TOML path.
    out : path-like
        Output folder (nothing is written on a refusal; ``overwrite`` to replace).
    n : int, optional
        Samples of the fast cells (compiled laws, no CBF), >= 2; default 64 (16 with
        ``quick``).
    n_slow : int, optional
        Samples of the slow cells (Python controllers, every CBF cell), 2 <= n_slow <= n;
        default ``min(n, 16)``.  They are the first n_slow samples of the same design.
    levels, safety, controllers : str or sequence, optional
        Subsets (default: all levels, all layers, :data:`DEFAULT_CONTROLLERS`).
    seed : int
        Campaign seed of every cell (the pairing).
    t_final : float, optional
        Horizon [s] (default: the scenario's).
    quick : bool
        :data:`QUICK` sizes (n, n_slow, t_final) unless given explicitly.
    reference : str
        The cell the paired differences are taken against (``controller/safety``).
    overrides : dict, optional
        ``--set`` overrides under every level.
    timing : bool
        Measure the compute time per control step (:func:`compute_time`).
    """
    from .outdir import StagedDir, check_target
    from .scenario import load_scenario

    if quick:
        n = QUICK["n"] if n is None else n
        n_slow = QUICK["n_slow"] if n_slow is None else n_slow
        t_final = QUICK["t_final"] if t_final is None else t_final
    n = 64 if n is None else n
    for flag, v in (("--n", n), ("--n-slow", n_slow)):
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, np.integer))
                              or v < 2):
            raise InputError(f"{flag} = {v!r}: must be an integer >= 2")
    n_slow = min(n, 16) if n_slow is None else n_slow
    if n_slow > n:
        raise InputError(f"--n-slow = {n_slow}: must be <= --n = {n} (the slow cells run "
                         "the first n-slow samples of the same design)")
    levels = parse_levels(levels)
    safety = parse_safety(safety)
    controllers = parse_controllers(controllers)
    if seed is None:
        seed = 0
    target = check_target(out, "--out", owned=OWNED, overwrite=overwrite)
    specs = plan(scenario, n, n_slow, levels, safety, controllers, seed, t_final, overrides)
    labels = {}
    for (_lev, layer, _tier), spec in specs.items():
        for label, ref in zip(spec.controllers, spec.controller_refs, strict=True):
            base_label = label[:-4] if layer == "cbf" else label
            labels[base_label] = ref[4:] if layer == "cbf" else ref
    cells = [cell_name(lab, s) for s in safety for lab in labels]
    if reference not in cells:
        raise InputError(f"--reference = {short_repr(reference)}: not a cell of this "
                         f"benchmark (controller/safety, e.g. {cells[0]})")
    base = load_scenario(scenario, overrides)
    with StagedDir(target, "--out", owned=OWNED, overwrite=overwrite) as stage:
        results = _benchmark_into(stage.path, base, specs, levels, safety, labels, n,
                                  n_slow, seed, t_final, reference, progress, timing)
        stage.commit()
    return results


def _benchmark_into(out: Path, base, specs, levels, safety, labels, n, n_slow, seed,
                    t_final, reference, progress, timing) -> dict:
    import pandas as pd

    from .campaign import paired_box, run_campaign
    from .guard import guard_info

    t0 = time.perf_counter()
    frames = []
    for i, ((level, layer, tier), spec) in enumerate(specs.items()):
        if progress:
            import sys
            print(f"benchmark: campaign {i + 1}/{len(specs)}: {level}/{layer} ({tier}: "
                  f"{spec.n} samples x {len(spec.controllers)} controllers)", file=sys.stderr)
        res = run_campaign(spec, out / "campaigns" / level / f"{layer}-{tier}",
                           progress=False, figures=False, validate=False)
        df = res.table.to_pandas()
        label = df["controller"].str.removesuffix("+cbf") if layer == "cbf" \
            else df["controller"]
        df.insert(0, "level", level)
        df.insert(1, "safety", layer)
        df.insert(2, "cell", label + "/" + layer)
        frames.append(df)
    table = pd.concat(frames, ignore_index=True)
    wall = time.perf_counter() - t0
    summary = {"scenario": base.name, "seed": seed, "n": n, "n_slow": n_slow,
               "t_final": t_final or base.simulation.t_final, "vary": list(paired_box(base)),
               "sampler": "sobol", "reference": reference,
               "controllers": labels, "safety": list(safety),
               "ranking": RANKING_RULE, "levels": {}, "wall_s": wall,
               "rates": sampled_rates(base, labels)}
    for level in levels:
        gspec = specs.get((level, "guard", "fast")) or specs.get((level, "guard", "slow"))
        lv = {"description": LEVELS[level][0], "overrides": LEVELS[level][1],
              "guard": guard_info(gspec.base) if gspec is not None else None,
              "cells": {}}
        rows = table[table["level"] == level]
        for name in dict.fromkeys(rows["cell"]):
            lv["cells"][name] = cell_summary(rows[rows["cell"] == name], name)
        if timing:
            tspec = next(s for (lv_, _l, _t), s in specs.items() if lv_ == level)
            for name, c in lv["cells"].items():
                label, layer = name.rsplit("/", 1)
                c["compute"] = compute_time(tspec.base, labels[label], layer)
        ref = rows[rows["cell"] == reference]
        for name, c in lv["cells"].items():
            c["vs_reference"] = paired_vs(rows[rows["cell"] == name], ref, seed) \
                if len(ref) and name != reference else None
        lv["ranking"] = [c["cell"] for c in sorted(lv["cells"].values(), key=rank_key)]
        summary["levels"][level] = lv
    summary["safety_rates"] = safety_rates(summary)
    summary["wall_s"] = time.perf_counter() - t0
    atomic_write_bytes(out / "results.parquet", _parquet(table))
    atomic_write_text(out / "results.csv", table.to_csv(index=False))
    atomic_write_text(out / "summary.json",
                      json.dumps(_clean(summary), indent=2, allow_nan=False) + "\n")
    atomic_write_text(out / "leaderboard.md", leaderboard_markdown(summary))
    plot_leaderboard(summary, out / "figures")
    return summary


RANKING_RULE = ("per level, by the violation rate (smaller first), then by the median move "
                "time over all runs (arrival within 4 mm of the target; a run that never "
                "arrives or did not end ok counts as infinite), then by the upper end of the "
                "violation rate's 95 % Wilson interval (more evidence first), then by name")


def _parquet(df) -> bytes:
    import io

    buf = io.BytesIO()
    df.to_parquet(buf, index=False)
    return buf.getvalue()


def _clean(obj):
    """JSON-safe: non-finite floats -> None, numpy scalars -> Python."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _col(rows, name) -> np.ndarray:
    return np.asarray(rows[name].to_numpy(dtype=float, na_value=np.nan), dtype=float)


def _q(v: np.ndarray) -> dict:
    v = v[np.isfinite(v)]
    if not v.size:
        return {"median": None, "q25": None, "q75": None, "count": 0}
    return {"median": float(np.median(v)), "q25": float(np.quantile(v, 0.25)),
            "q75": float(np.quantile(v, 0.75)), "count": int(v.size)}


def cell_summary(rows, name: str) -> dict:
    """One cell's numbers from its campaign rows (one row per sample)."""
    from .stats import wilson_interval

    runs = len(rows)
    violated = rows["violated"].to_numpy(dtype=bool)
    k = int(violated.sum())
    ok = (rows["status"] == "ok").to_numpy()
    chi_excess = -_col(rows, "rail_margin")  # max |x| - chi per run [m]
    worst = float(np.nanmax(np.maximum(chi_excess, 0.0))) if runs else None
    arrival = _col(rows, "arrival_time")
    move = np.where(ok & np.isfinite(arrival), arrival, np.inf)
    c = {"cell": name, "runs": runs, "violations": k, "violation_rate": k / runs,
         "violation_ci95": list(wilson_interval(k, runs)),
         "worst_excursion_m": worst,
         "min_rail_margin_m": float(np.nanmin(_col(rows, "rail_margin"))),
         "status": {str(s): int(v) for s, v in rows["status"].value_counts().items()},
         "arrived": int(np.isfinite(move).sum()),
         # runs the guard itself flags as outside its assumptions (its guarantee void)
         "guard_outside": sum(1 for v in rows["guard_assumptions_ok"].tolist()
                              if v is False),
         "move_time_median": (float(np.median(move)) if np.isfinite(np.median(move))
                              else None)}
    for m in METRICS:
        v = _col(rows, m)
        c[m] = _q(np.where(ok, v, np.nan))
    return c


def _by_sample(rows, metric: str) -> np.ndarray:
    sample = rows["sample"].to_numpy()
    v = _col(rows, metric)
    v = np.where((rows["status"] == "ok").to_numpy(), v, np.nan)
    out = np.full(int(sample.max()) + 1 if len(sample) else 0, np.nan)
    out[sample] = v
    return out


def paired_vs(rows, ref, seed: int) -> dict:
    """Paired differences cell - reference on the samples both ran (the first
    min(n_cell, n_ref) samples of the same design): violation table (McNemar) and the
    mean differences of :data:`DIFF_METRICS` with seeded bootstrap 95 % intervals."""
    from .stats import paired_mean_difference, violation_table

    m = min(len(rows), len(ref))
    va = np.zeros(m, bool)
    vb = np.zeros(m, bool)
    sa, sb = rows["sample"].to_numpy(), ref["sample"].to_numpy()
    va[sa[sa < m]] = rows["violated"].to_numpy(dtype=bool)[sa < m]
    vb[sb[sb < m]] = ref["violated"].to_numpy(dtype=bool)[sb < m]
    out = {"pairs": m, "violations": violation_table(va, vb)}
    for i, metric in enumerate(DIFF_METRICS):
        a = _by_sample(rows, metric)[:m]
        b = _by_sample(ref, metric)[:m]
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(13, i)))
        out[metric] = paired_mean_difference(a, b, rng)
    return out


def safety_rates(summary: dict) -> dict:
    """Per level and safety layer: violations / runs over all its cells, Wilson interval."""
    from .stats import wilson_interval

    out = {}
    for level, lv in summary["levels"].items():
        out[level] = {}
        for layer in summary["safety"]:
            cs = [c for c in lv["cells"].values() if c["cell"].endswith("/" + layer)]
            k = sum(c["violations"] for c in cs)
            r = sum(c["runs"] for c in cs)
            if r:
                out[level][layer] = {"violations": k, "runs": r, "rate": k / r,
                                     "ci95": list(wilson_interval(k, r))}
    return out


def sampled_rates(base, labels: dict) -> dict:
    """``{"mpc": "mpc@20Hz", "nmpc": "nmpc@20Hz"}``: the MPC cells' own rates (their
    ``sample_period`` in the scenario's ``[controller.mpc]`` / ``[controller.nmpc]``), the
    input held between solves; stated beside every table."""
    out = {}
    for label, ref in labels.items():
        if ref in ("mpc", "nmpc"):
            out[label] = f"{ref}@{1.0 / getattr(base.controller, ref).sample_period:g}Hz"
    return out


def _stats_us(ns: np.ndarray) -> dict:
    return {"median_us": float(np.median(ns)) / 1e3,
            "p99_us": float(np.quantile(ns, 0.99)) / 1e3, "steps": int(ns.size)}


class _Clock:
    """The timings of one run: ``law`` [ns] per call of the outer controller's law and
    ``inner`` [ns] per call of the inner law made from inside it (the CBF filter's
    telemetry calls its inner law as well; those calls are not counted)."""

    def __init__(self) -> None:
        self.law: list[int] = []
        self.inner: list[int] = []
        self.active = False


def _timed_class():
    from .controllers.base import Controller

    class TimedLaw(Controller):
        """``inner`` with each call of its ``law`` timed by :func:`time.perf_counter_ns`
        into ``clock`` (``outer``: the run's controller; else a CBF filter's inner law,
        timed only inside the filter's own law)."""

        def __init__(self, inner, clock: _Clock, outer: bool) -> None:
            self.inner, self.clock, self.outer = inner, clock, outer
            self.name = inner.name
            self.internal_names = inner.internal_names
            self.telemetry_names = inner.telemetry_names
            self.telemetry_units = inner.telemetry_units
            super().__init__()

        def initial_internal(self):
            return self.inner.initial_internal()

        @property
        def supports_continuous(self) -> bool:
            return self.inner.supports_continuous

        def bind(self, rail, model):
            b = getattr(self.inner, "bind", None)
            return self if not callable(b) else TimedLaw(b(rail=rail, model=model),
                                                         self.clock, self.outer)

        def law(self, t, state, internal):
            clock = self.clock
            if self.outer:
                clock.active = True
                a = time.perf_counter_ns()
                out = self.inner.law(t, state, internal)
                clock.law.append(time.perf_counter_ns() - a)
                clock.active = False
                return out
            if not clock.active:
                return self.inner.law(t, state, internal)
            a = time.perf_counter_ns()
            out = self.inner.law(t, state, internal)
            clock.inner.append(time.perf_counter_ns() - a)
            return out

        def telemetry(self, t, state, internal, plant):
            return self.inner.telemetry(t, state, internal, plant)

    return TimedLaw


def compute_time(base, ref: str, layer: str) -> dict:
    """Median and p99 time [us] of the controller's ``law`` per control step, and the
    safety layer's own cost per control step (``safety_compute``: None for ``none``), from
    one recorded run of ``base`` (the level's nominal scenario) with the cell's safety
    layer (the guard on for ``guard`` cells, off otherwise).

    * A Python controller (the baselines, a user's Python law, every ``cbf`` cell) is
      timed in that run: each call of its ``law`` by :func:`time.perf_counter_ns`; in a
      ``cbf`` cell the inner law's calls are timed too, and the filter's part of a step is
      the whole call minus the inner call.
    * A compiled law runs inside the compiled loop, so its ``law`` (the kernel called
      from Python) is called again once per control instant along the recorded
      trajectory, in order, and timed: an upper bound of its cost in the loop.
    * ``guard`` cells: :func:`guard_compute_time` on the same run.

    For ``cbf`` also the share of steps where the filter changed the force.
    """
    kind = f"cbf:{ref}" if layer == "cbf" else ref
    scen = base.with_overrides({"guard.enabled": layer == "guard"})
    compiled = _is_fast(ref) and layer != "cbf"
    ctrl = scen.make_controller(kind)
    if compiled:
        res = scen.simulate(controller=ctrl, record=True)
        ctrl = scen.make_controller(kind)  # fresh, for the replay
        z = np.asarray(ctrl.initial_internal(), dtype=float)
        ns = np.empty(len(res.time))
        for i, (t, x) in enumerate(zip(res.time, res.state, strict=True)):
            a = time.perf_counter_ns()
            ctrl.law(float(t), x, z)
            ns[i] = time.perf_counter_ns() - a
    else:
        TimedLaw = _timed_class()
        clock = _Clock()
        if layer == "cbf":
            ctrl.inner = TimedLaw(ctrl.inner, clock, outer=False)
        res = scen.simulate(controller=TimedLaw(ctrl, clock, outer=True), record=True)
        ns = np.array(clock.law, dtype=float)
    out = {**_stats_us(ns), "compiled": compiled}
    if layer == "cbf":
        inner = np.array(clock.inner, dtype=float)
        out["safety_compute"] = {**_stats_us(ns - inner), "layer": "cbf",
                                 "what": "CBFSafetyFilter: its law minus its inner law "
                                 "(Python)"}
    elif layer == "guard":
        out["safety_compute"] = guard_compute_time(scen, res)
    else:
        out["safety_compute"] = None
    tel = res.telemetry.get("cbf_intervention")
    if tel is not None:
        out["cbf_active_share"] = float(np.mean(np.abs(tel) > 1e-9))
    return out


def guard_compute_time(scen, res) -> dict:
    """The rail guard's own cost per control step [us], measured as the compiled laws'
    is: along ``res``, a recorded run of ``scen`` with the guard on, the guard's kernel
    (:func:`antiswing.guard.guard_filter`) is called from Python once per sampling
    instant, in order, on the recorded command and measurements with fresh work arrays,
    each call timed with :func:`time.perf_counter_ns`.  The
    replay recomputes the run's guarded commands (``replay_exact``: bit for bit), so the
    timed calls are the computation the loop did.  An upper bound of the guard's cost in
    the compiled loop (it adds the Python-to-numba call, about the cost of a compiled
    law's call)."""
    from .guard import N_GUARD_WORK, guard_filter
    from .metrics import M_G_FAILSAFE, M_G_FIRST, M_G_INTERVENTIONS, N_METRICS

    tel = res.telemetry
    gp = scen.packed_guard()
    gw = np.zeros(N_GUARD_WORK)
    acc = np.zeros(N_METRICS)
    # the guard reads only its own slots of the accumulator; these two start as NaN
    # (metrics_init's values: no intervention yet, no fail-safe yet)
    acc[M_G_FIRST] = np.nan
    acc[M_G_FAILSAFE] = np.nan
    cols = [np.asarray(tel[c], dtype=float) for c in
            ("command", "x_measured", "xdot_measured", "theta_measured")]
    n = len(res.time)
    ns = np.empty(n)
    out_f = np.empty(n)
    clock = time.perf_counter_ns
    times = np.asarray(res.time, dtype=float)
    for i in range(n):
        f, t, xm, xdm, thm = float(cols[0][i]), float(times[i]), float(cols[1][i]), \
            float(cols[2][i]), float(cols[3][i])
        a = clock()
        out_f[i] = guard_filter(f, t, xm, xdm, thm, gp, gw, acc)
        ns[i] = clock() - a
    exact = bool(np.array_equal(out_f, np.asarray(tel["guarded_command"], dtype=float),
                                equal_nan=True))
    return {**_stats_us(ns), "layer": "guard", "what": "guard_filter (numba, called "
            "from Python)", "replay_exact": exact,
            "interventions": int(acc[M_G_INTERVENTIONS])}


# ------------------------------------------------------------------------------- output

def _f(v, fmt=".3g", scale=1.0):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return format(scale * v, fmt)


def _med(c, m, fmt=".3g", scale=1.0):
    return _f(c[m]["median"], fmt, scale)


def _diff(p, scale=1.0):
    if p is None or p.get("mean") is None:
        return "-"
    if p.get("ci") is None:
        return f"{scale * p['mean']:+.3g}"
    return f"{scale * p['mean']:+.3g} [{scale * p['ci'][0]:+.3g}, {scale * p['ci'][1]:+.3g}]"


def _interventions(c: dict) -> str:
    """The safety layer's activity: guard interventions (median steps) or the CBF's share."""
    if c["cell"].endswith("/guard"):
        out = _med(c, "guard_interventions", ".0f")
        return out + (f"; {c['guard_outside']}/{c['runs']} outside" if c["guard_outside"]
                      else "")
    share = (c.get("compute") or {}).get("cbf_active_share")
    return "-" if share is None else f"{100 * share:.1f} %"


def leaderboard_markdown(summary: dict) -> str:
    """``leaderboard.md``: the setting, the ranking rule, one table per level."""
    lines = [f"# Leaderboard: `{summary['scenario']}`", "",
             f"Paired design: payload mass and rope length over {', '.join(summary['vary'])} by a "
             f"scrambled Sobol design, seed {summary['seed']}; sample i is the same plant "
             "and noise seed in every cell. Fast cells (compiled laws) run "
             f"{summary['n']} samples, slow cells (Python controllers: the baselines, "
             f"every `cbf` cell) the first {summary['n_slow']} (column n). Horizon "
             f"{summary['t_final']:g} s.", "",
             f"Ranking rule: {summary['ranking']}.", "",
             "Columns: violated = runs with |x| >= chi at some node, with the 95 % Wilson "
             "interval; worst exc. = max over runs of max(0, max|x| - chi); move = median "
             "arrival time (4 mm) over all runs (inf: half or more never arrive), arrived = "
             "runs that arrive; settle = median settling time (4 mm and 0.5 deg to the "
             "end) over the runs that settle; load settle = median payload settling time "
             "(the load x + l sin(theta) within 5 mm of x_f and |theta| <= 0.5 deg to the "
             "end) over the runs whose load settles; swing = median peak |theta|, resid. = "
             "median "
             "residual swing after arrival; F = median peak |F|; E = median int F^2 dt; "
             "safety int. = guard: median guard interventions per run (control steps it "
             "changed the command; 'k/n outside': runs the guard flags as outside its "
             "assumptions, where it promises nothing), cbf: share of control steps where the filter changed the "
             "force in one run of the level's nominal plant; "
             "compute = the controller's law per control step, median / p99 [us] (a "
             "Python call; compiled laws run faster in the loop); "
             "safety compute = the safety layer's own cost per control step, median / p99 "
             "[us] (guard: its kernel replayed from Python along a recorded guarded run "
             "of the nominal plant, an upper bound as for the compiled laws; cbf: the "
             "filter's part of the compute column); "
             f"d move vs ref = paired mean difference of the move time against "
             f"`{summary['reference']}` with a 95 % bootstrap interval.", ""]
    for level, lv in summary["levels"].items():
        lines += [f"## Level `{level}`: {lv['description']}", ""]
        if lv.get("guard"):
            lines += [f"Guard cells: {lv['guard']['label']}.", ""]
        if summary.get("rates"):
            lines += ["Controllers at their own rate, the input held between solves: "
                      + ", ".join(f"{k} = {v}" for k, v in summary["rates"].items())
                      + f" ({summary['n_slow']} samples, as every slow cell).", ""]
        lines += ["| rank | cell | n | violated [95% CI] | worst exc. [mm] | move [s] | "
                  "arrived | settle [s] | load settle [s] | swing [deg] | resid. [deg] | "
                  "F [N] | E [N^2 s] | safety int. | compute [us] | safety compute [us] | "
                  "d move vs ref [s] |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r, name in enumerate(lv["ranking"], 1):
            c = lv["cells"][name]
            lo, hi = c["violation_ci95"]
            comp = c.get("compute")
            ct = f"{comp['median_us']:.3g} / {comp['p99_us']:.3g}" if comp else "-"
            sc = (comp or {}).get("safety_compute")
            st = f"{sc['median_us']:.3g} / {sc['p99_us']:.3g}" if sc else "-"
            vs = c.get("vs_reference")
            lines.append(
                f"| {r} | {name} | {c['runs']} | {100 * c['violation_rate']:.0f} % "
                f"[{100 * lo:.0f}, {100 * hi:.0f}] | {_f(c['worst_excursion_m'], '.3g', 1e3)}"
                f" | {_f(c['move_time_median'])} | {c['arrived']}/{c['runs']} | "
                f"{_med(c, 'settling_time')} | {_med(c, 'payload_settling_time')} | "
                f"{_med(c, 'max_abs_theta_deg')} | "
                f"{_med(c, 'residual_swing_deg')} | {_med(c, 'max_abs_force')} | "
                f"{_med(c, 'force_energy')} | {_interventions(c)} | "
                f"{ct} | {st} | {_diff(vs['arrival_time']) if vs else '(ref)'} |")
        lines.append("")
    lines += ["## Violation rate of each safety layer (all its cells pooled)", "",
              "| level | " + " | ".join(summary["safety"]) + " |",
              "|---|" + "---|" * len(summary["safety"])]
    for level, d in summary["safety_rates"].items():
        lines.append(f"| {level} | " + " | ".join(
            f"{100 * d[s]['rate']:.0f} % [{100 * d[s]['ci95'][0]:.0f}, "
            f"{100 * d[s]['ci95'][1]:.0f}] ({d[s]['violations']}/{d[s]['runs']})"
            if s in d else "-" for s in summary["safety"]) + " |")
    lines += ["", "## Best three cells per level", ""]
    for level, lv in summary["levels"].items():
        lines.append(f"* `{level}`: " + ", ".join(
            f"{name} ({100 * lv['cells'][name]['violation_rate']:.0f} % violated, "
            + (f"move {_f(lv['cells'][name]['move_time_median'])} s)"
               if lv['cells'][name]['move_time_median'] is not None else "never arrives)")
            for name in lv["ranking"][:3]))
    lines.append("")
    return "\n".join(lines)


def plot_leaderboard(summary: dict, folder: Path) -> None:
    """``move_vs_swing.png`` and ``violations.png`` (one panel per level)."""
    import io

    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    levels = list(summary["levels"])
    marker = {"none": "o", "guard": "s", "cbf": "^"}
    fig, axes = plt.subplots(1, len(levels), figsize=(5 * len(levels), 4.2), squeeze=False)
    names = list(summary["controllers"])
    for ax, level in zip(axes[0], levels, strict=True):
        for c in summary["levels"][level]["cells"].values():
            label, layer = c["cell"].rsplit("/", 1)
            a, s = c["arrival_time"], c["max_abs_theta_deg"]
            if a["median"] is None or s["median"] is None:
                continue
            ax.errorbar(a["median"], s["median"],
                        xerr=[[a["median"] - a["q25"]], [a["q75"] - a["median"]]],
                        yerr=[[s["median"] - s["q25"]], [s["q75"] - s["median"]]],
                        marker=marker[layer], color=f"C{names.index(label) % 10}",
                        capsize=2, ls="none", label=c["cell"])
        ax.set_title(f"{level}", fontsize=10)
        ax.set_xlabel("move time (arrival within 4 mm) [s]")
        ax.set_ylabel("peak |θ| [°]")
        ax.grid(alpha=0.3)
    if axes[0][-1].get_legend_handles_labels()[0]:
        axes[0][-1].legend(fontsize=6, ncol=2)
    else:  # no cell of the last level arrived: say so instead of an empty legend
        axes[0][-1].text(0.5, 0.5, "no run arrived", ha="center", va="center",
                         transform=axes[0][-1].transAxes)
    fig.suptitle("median and interquartile range over the runs that arrive "
                 "(o none, □ guard, △ cbf)", fontsize=9)
    fig.tight_layout()
    _save(fig, folder / "move_vs_swing.png", plt, io)

    fig, axes = plt.subplots(1, len(levels), figsize=(5 * len(levels), 0.5 + 0.22 *
                                                      max(len(lv["cells"]) for lv in
                                                          summary["levels"].values())),
                             squeeze=False)
    for ax, level in zip(axes[0], levels, strict=True):
        lv = summary["levels"][level]
        order = lv["ranking"]
        rate = np.array([100 * lv["cells"][c]["violation_rate"] for c in order])
        ci = np.array([[100 * v for v in lv["cells"][c]["violation_ci95"]] for c in order])
        y = np.arange(len(order))[::-1]
        ax.errorbar(rate, y, xerr=[rate - ci[:, 0], ci[:, 1] - rate], ls="none", marker="o",
                    capsize=2)
        ax.set_yticks(y, order, fontsize=7)
        ax.set_xlim(-5, 105)
        ax.set_xlabel("runs that left the rail [%] (95 % Wilson)")
        ax.set_title(level, fontsize=10)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    _save(fig, folder / "violations.png", plt, io)


def _save(fig, path: Path, plt, io) -> None:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


def benchmark_cli(args) -> int:
    """``antiswing benchmark SCENARIO ...`` (the CLI's thin layer calls this)."""
    from .scenario import parse_assignment

    overrides = {}
    for item in args.set or ():
        k, v = parse_assignment(item)
        overrides[k] = v
    res = run_benchmark(args.scenario, args.out, n=args.n, n_slow=args.n_slow,
                        levels=args.levels, safety=args.safety,
                        controllers=args.controllers, seed=args.seed or 0,
                        t_final=args.t_final, quick=args.quick, reference=args.reference,
                        overrides=overrides or None, overwrite=args.overwrite)
    print(leaderboard_markdown(res))
    print(f"wrote {args.out}/leaderboard.md, summary.json, results.parquet, results.csv, "
          f"figures/ and campaigns/ ({res['wall_s']:.0f} s)")
    return 0
