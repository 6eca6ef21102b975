"""Robust tuning of any controller's gains over a paired campaign (``antiswing tune``).

The question an engineer commissioning a crane asks: which gains keep the trolley on the
rail for every plant in the ranges (payloads, ropes, friction) and settle fastest, on *my*
drive?  This module answers it with the campaign engine:

* **one design, common random numbers**: a fixed space-filling sample of plants and noise
  seeds (:func:`antiswing.campaign.make_design`) is drawn once; every candidate gain
  vector runs on exactly those samples, so two candidates differ by their gains only;
* **objective** (default): the 90th percentile over the samples of the settling time
  (the start of the final stretch within 4 mm of x_f; a run that never settles counts as
  the horizon t_final times ``1 + |x(T) - x_f| / p_d``: censored, with a slope
  that leads the search towards settling, and counted in the report);
* **constraints**: no rail violation in the campaign (default), or a stated violation
  bound P (``max_violation_rate``): the Wilson 95 % upper bound of the campaign's
  violation rate must be <= P, so the bound is *shown* by the samples, not only met by
  their count (with 0 violations in n runs the upper bound is about 3.84 / (n + 3.84),
  so P needs n >= 3.84 (1 - P) / P samples: 380 for 1 %, refused up front with fewer);
  and optionally peak-swing and peak-force bounds;
  a candidate that breaks them is penalised by ``t_final x 10 x (violating fraction +
  relative swing and force excess)`` above any feasible one, and a candidate the gains model refuses
  (outside a gain's bounds, or a combination the controller refuses) by ``20 t_final``;
* **optimiser**: CMA-ES from the maintained ``cma`` package (no optimiser of our own), in
  log coordinates around the scenario's gains (``g = g0 exp(u)``, ``|u| <= ln 10`` by
  default, so a gain keeps its sign and is searched over two decades), with its normal
  draws taken from a ``numpy.random.Generator`` seeded by ``--seed``;
* **held-out validation**: the default and the tuned gains on a fresh campaign (new design,
  new seeds) at the end; the report gives both, with Wilson intervals of the violation
  rate;
* **sensitivity**: the objective with each tuned gain alone moved by -20 % and +20 % on the
  tuning design.

Only float gains with a nonzero default are tuned by default (integers, tuples, switches
and zero defaults are left as they are); ``gains=`` chooses a subset.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InputError, short_repr

#: What ``antiswing tune`` writes in its folder.
OWNED = {"tuned.toml": "file", "tune.json": "file", "tune.md": "file",
         "convergence.png": "file"}
#: Default search half-width in log coordinates: a factor of 10 each way.
DEFAULT_RANGE = 10.0


@dataclass(frozen=True)
class Gain:
    """A tunable gain: its name, its default (the search's centre), and its bounds."""

    name: str
    default: float
    lower: float | None
    upper: float | None


def tunable_gains(gains_model, names=None) -> list[Gain]:
    """The gains of ``gains_model`` that can be tuned (floats with a nonzero finite
    default), or the subset ``names`` (each must be such a gain: one-line error)."""
    out = {}
    for name, field in gains_model.model_fields.items():
        if field.annotation is not float:
            continue
        default = field.default
        if not (isinstance(default, float) and math.isfinite(default) and default != 0.0):
            continue
        lo = hi = None
        for m in field.metadata:
            for attr in ("gt", "ge"):
                if getattr(m, attr, None) is not None:
                    lo = float(getattr(m, attr))
            for attr in ("lt", "le"):
                if getattr(m, attr, None) is not None:
                    hi = float(getattr(m, attr))
        out[name] = Gain(name, float(default), lo, hi)
    if names is None:
        if not out:
            raise InputError(f"{gains_model.__name__}: no gain can be tuned (floats with a "
                             "nonzero default)")
        return list(out.values())
    chosen = []
    for n in names:
        if n not in out:
            raise InputError(f"--gains: {short_repr(n)} is not a tunable gain of "
                             f"{gains_model.__name__} (tunable: {', '.join(out) or 'none'})")
        chosen.append(out[n])
    if len(set(names)) != len(names):
        raise InputError(f"--gains = {short_repr(','.join(names))}: a gain is listed twice")
    return chosen


@dataclass
class Evaluation:
    """One candidate on the tuning design."""

    gains: dict
    objective: float
    penalised: float
    violations: int
    unsettled: int
    n: int
    max_swing_deg: float
    max_force: float
    valid: bool
    note: str = ""

    @property
    def violation_upper(self) -> float:
        """Wilson 95 % upper bound of the violation rate on this evaluation's samples."""
        from .stats import wilson_interval

        return wilson_interval(self.violations, self.n)[1] if self.n else math.nan


class CampaignObjective:
    """Evaluate gain vectors of one controller on one fixed design (common random numbers).

    Parameters
    ----------
    base : Scenario
        The scenario (its digital loop, guard and ranges), with the nominal model frozen
        as campaigns do.
    controller : str
        The controller's reference (a built-in name, a baseline, ``FILE.py:Class``...).
    spec, design
        The campaign spec (one controller) and its design.
    max_swing_deg : float, optional
        Peak-swing bound of the constraint [deg].
    quantile : float
        Quantile of the settling time that is minimised (0.9).
    max_force : float, optional
        Peak-force bound of the constraint [N].
    max_violation_rate : float, optional
        Violation bound P: feasible when the Wilson 95 % upper bound of the violation rate
        is <= P; None (default): no violation at all.
    """

    def __init__(self, base, controller: str, label: str, spec, design,
                 max_swing_deg: float | None = None, quantile: float = 0.9,
                 max_force: float | None = None,
                 max_violation_rate: float | None = None) -> None:
        self.base = base
        self.controller = controller
        self.label = label
        self.spec = spec
        self.design = design
        self.max_swing_deg = max_swing_deg
        self.max_force = max_force
        self.max_violation_rate = max_violation_rate
        self.quantile = quantile
        self.t_final = float(base.simulation.t_final)
        self.distance = float(base.rail.distance)
        self.periods = 0  # controller periods run, after the first call
        self.run_s = 0.0  # their kernel time [s]
        self.calls = 0

    def __call__(self, gains: dict) -> Evaluation:
        import dataclasses

        from .campaign import _tasks, pack_chunk, run_mixed
        from .metrics import summarize

        over = {f"controller.{self.label}.{k}": float(v) for k, v in gains.items()}
        try:
            base = self.base.with_overrides(over)
            spec = dataclasses.replace(self.spec, base=base)
            task = _tasks(spec, self.design, self.design.n, [0])[0]
            runs = pack_chunk(task)
        except (InputError, ValueError) as exc:
            note = str(exc).splitlines()[0][:160] if str(exc) else type(exc).__name__
            return Evaluation(dict(gains), math.inf, 20.0 * self.t_final, 0, 0,
                              self.design.n, math.nan, math.nan, False, note)
        t0 = time.perf_counter()
        acc, status = run_mixed(runs)
        dt = time.perf_counter() - t0
        if self.calls:  # the first call compiles (or loads) the law's batch loop
            self.run_s += dt
            self.periods += int(np.maximum(status[:, 2] - 1, 0).sum())
        self.calls += 1
        ms = [summarize(a) for a in acc]
        # a run that never settles counts as the horizon, plus a slope in its final error
        # (|e| / p_d) so that the optimiser is led towards settling when no candidate
        # settles yet (a flat objective would give CMA-ES nothing to follow)
        settle = np.array([m["settling_time"] if m["settling_time"] is not None
                           else self.t_final * (1.0 + abs(m["final_error"] or 0.0)
                                                / self.distance)
                           for m in ms])
        unsettled = int(sum(m["settling_time"] is None for m in ms))
        # a run that left the rail or diverged (which may also have left it) counts once
        violations = int(sum(bool(m["violated"]) or int(st[0]) != 0
                             for m, st in zip(ms, status, strict=True)))
        swing = max((m["max_abs_theta_deg"] or 0.0) for m in ms)
        force = max((m["max_abs_force"] or 0.0) for m in ms)
        obj = float(np.quantile(settle, self.quantile))
        if self.max_violation_rate is None:
            excess = violations / len(ms)
        else:
            from .stats import wilson_interval

            upper = wilson_interval(violations, len(ms))[1]
            p = self.max_violation_rate
            excess = (upper - p) / p if upper > p else 0.0
        if self.max_swing_deg is not None and swing > self.max_swing_deg:
            excess += (swing - self.max_swing_deg) / self.max_swing_deg
        if self.max_force is not None and force > self.max_force:
            excess += (force - self.max_force) / self.max_force
        penalised = obj + (10.0 * self.t_final * (1.0 + excess) if excess > 0 else 0.0)
        return Evaluation(dict(gains), obj, penalised, violations, unsettled, len(ms), swing,
                          force, True)


def _spec_for(scenario, controller, n, vary, seed, overrides, t_final):
    from .campaign import build_spec, make_design

    spec = build_spec(scenario, n=n, controllers=controller, vary=vary, seed=seed,
                      overrides=overrides, t_final=t_final)
    return spec, make_design(spec)


def run_tune(scenario, controller: str, out, *, vary=(), n: int = 64, budget: int = 60,
             gains=None, max_swing_deg: float | None = None, max_force: float | None = None,
             max_violation_rate: float | None = None, validation_n: int = 200,
             seed: int = 0, overrides: dict | None = None, t_final: float | None = None,
             range_factor: float = DEFAULT_RANGE, overwrite: bool = False,
             progress: bool = True) -> dict:
    """Tune ``controller``'s gains on ``scenario`` and write the report into ``out``.

    Parameters
    ----------
    scenario : str or path
        Bundled scenario or TOML file (its digital loop and guard are used as they are).
    controller : str
        Built-in name, baseline, ``FILE.py:Class`` / ``package.module:Class``.
    out : path-like
        Output folder: ``tuned.toml``, ``tune.json``, ``tune.md``, ``convergence.png``.
    vary : sequence of str
        ``section.key=LO:HI`` ranges of the tuning (and validation) campaigns.
    n : int
        Samples of the tuning design (every candidate runs on all of them).
    budget : int
        Candidate evaluations (CMA-ES function evaluations), >= 4.
    gains : sequence of str, optional
        The gains to tune (default: every float gain with a nonzero default).
    max_swing_deg : float, optional
        Constraint on the campaign's peak swing [deg].
    max_force : float, optional
        Constraint on the campaign's peak applied force [N] (below the drive's limit: a
        bound on what the tuned law asks of the drive).
    max_violation_rate : float, optional
        Violation bound P in (0, 1): the Wilson 95 % upper bound of the violation rate on
        the tuning design must be <= P (and the report says whether the validation
        campaign shows it too).  Default: no violation at all.  ``n`` and
        ``validation_n`` must be large enough for 0 violations to show P.
    validation_n : int
        Samples of the held-out validation campaign (fresh design and seeds).
    seed : int
        Seed of the tuning design and of CMA-ES's draws; validation uses ``seed + 1``.
    range_factor : float
        Search each gain within [g0 / f, g0 f] (f > 1; default 10), also clipped to the
        gain's own bounds.

    Returns
    -------
    dict
        The report (also ``tune.json``).
    """
    try:
        import cma
    except ImportError:
        raise InputError("antiswing tune needs the cma package (CMA-ES): pip install "
                         "'antiswing[tune]'") from None

    from .outdir import StagedDir, check_target

    for name, value, lo in (("--n", n, 2), ("--budget", budget, 4),
                            ("--validation-n", validation_n, 2)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lo:
            raise InputError(f"{name} = {value!r}: must be an integer >= {lo}")
    if not (isinstance(range_factor, (int, float)) and math.isfinite(range_factor)
            and range_factor > 1.0):
        raise InputError(f"--range = {range_factor!r}: must be a number > 1")
    if max_swing_deg is not None and not (math.isfinite(max_swing_deg) and max_swing_deg > 0):
        raise InputError(f"--max-swing-deg = {max_swing_deg!r}: must be finite and > 0")
    if max_force is not None and not (math.isfinite(max_force) and max_force > 0):
        raise InputError(f"--max-force = {max_force!r}: must be finite and > 0")
    if max_violation_rate is not None:
        P = max_violation_rate
        if isinstance(P, bool) or not isinstance(P, (int, float)) or not (
                math.isfinite(P) and 0.0 < P < 1.0):
            raise InputError(f"--max-violation-rate = {short_repr(P)}: must be a number in "
                             "(0, 1) (a rate, e.g. 0.01 for 1 %)")
        need = min_samples_for_rate(P)
        for name, value in (("--n", n), ("--validation-n", validation_n)):
            if value < need:
                from .stats import wilson_interval

                up = wilson_interval(0, value)[1]
                raise InputError(
                    f"--max-violation-rate = {P:g}: {name} = {value} samples cannot show it "
                    f"(0 violations in {value} runs has a Wilson 95 % upper bound of "
                    f"{100 * up:.2f} %); use {name} >= {need}")
    target = check_target(out, "--out", owned=OWNED, overwrite=overwrite)
    spec, design = _spec_for(scenario, controller, n, list(vary), seed, overrides, t_final)
    label = spec.controllers[0]
    ref = spec.controller_refs[0]
    base = spec.base
    ctrl0 = base.make_controller(ref)
    gains_model = getattr(ctrl0, "gains_model", None) or getattr(type(ctrl0), "gains_model",
                                                                 None)
    if gains_model is None:
        raise InputError(f"--controller {short_repr(controller)}: has no gains model to tune "
                         "(a Python controller without declared gains)")
    chosen = tunable_gains(gains_model, list(gains) if gains else None)
    g0 = {g.name: float(getattr(ctrl0.gains, g.name)) for g in chosen}
    v_spec, v_design = _spec_for(scenario, controller, validation_n, list(vary), seed + 1,
                                 overrides, t_final)
    from .campaign import validate_samples

    validate_samples(spec, design)
    validate_samples(v_spec, v_design)

    objective = CampaignObjective(base, ref, label, spec, design, max_swing_deg,
                                  max_force=max_force, max_violation_rate=max_violation_rate)
    half = math.log(range_factor)
    lo_u, hi_u = [], []
    for g in chosen:
        a, b = -half, half
        c = g0[g.name]
        # clip the search box to the gain's own bounds (g = c exp(u), sign of c kept)
        for bound, is_lower in ((g.lower, True), (g.upper, False)):
            if bound is None or bound == 0.0 or (bound > 0) != (c > 0):
                continue  # never reached by c exp(u): 0, or the other sign
            u = math.log(bound / c)
            if (c > 0) == is_lower:
                a = max(a, u)
            else:
                b = min(b, u)
        lo_u.append(a)
        hi_u.append(b)

    def gains_of(u) -> dict:
        return {g.name: g0[g.name] * math.exp(float(x)) for g, x in zip(chosen, u,
                                                                            strict=True)}

    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(0x7A11,)))
    opts = {"bounds": [lo_u, hi_u], "maxfevals": int(budget), "verbose": -9,
            "randn": lambda *shape: rng.standard_normal(shape), "seed": 1,
            "CMA_stds": [max(1e-3, (b - a) / 4) for a, b in zip(lo_u, hi_u, strict=True)],
            # the budget decides when to stop, not a flat stretch of the objective
            "tolfun": 0.0, "tolfunhist": 0.0, "tolflatfitness": 10 ** 6, "tolx": 1e-8,
            "popsize": max(4, min(8, int(budget) // 4))}
    t_start = time.perf_counter()
    start = objective(g0)
    history = [start]
    x0 = np.clip(np.zeros(len(chosen)), lo_u, hi_u)
    # cma seeds numpy's legacy global generator from its "seed" option (its normal draws
    # come from our Generator through "randn"): the caller's global state is restored
    global_state = np.random.get_state()  # noqa: NPY002 - restoring what cma changes
    try:
        es = cma.CMAEvolutionStrategy(x0, 0.5, opts) if len(chosen) > 1 else None
        history = _search(es, objective, gains_of, lo_u, hi_u, budget, history, progress)
    finally:
        np.random.set_state(global_state)  # noqa: NPY002
    best = min(history, key=lambda e: e.penalised)
    tune_s = time.perf_counter() - t_start

    # sensitivity: each gain alone at -20 % / +20 % of its tuned value, on the same design
    sens = {}
    for g in chosen:
        row = {}
        for f in (0.8, 1.2):
            ev = objective({**best.gains, g.name: best.gains[g.name] * f})
            row[f"{f:.1f}"] = {"objective": _finite(ev.objective), "violations": ev.violations,
                               "valid": ev.valid,
                               # within every constraint (violations, the swing bound)
                               "feasible": ev.valid and ev.penalised == ev.objective}
        sens[g.name] = row
    # held-out validation on a fresh design and fresh seeds
    v_obj = CampaignObjective(v_spec.base, ref, label, v_spec, v_design, max_swing_deg,
                              max_force=max_force, max_violation_rate=max_violation_rate)
    v_default = v_obj(g0)
    v_tuned = v_obj(best.gains)

    report = _report(scenario, label, ref, chosen, g0, start, best, history, sens,
                     v_default, v_tuned, n, validation_n, budget, seed, vary, max_swing_deg,
                     objective, tune_s, base, max_force, max_violation_rate)
    tuned = base.with_overrides({f"controller.{label}.{k}": v for k, v in best.gains.items()})
    if ref == label and isinstance(ref, str):
        tuned = tuned.with_overrides({"controller.kind": ref})
    with StagedDir(target, "--out", owned=OWNED, overwrite=overwrite) as stage:
        from .io import atomic_write_text

        header = (f"tuned by antiswing tune: {label} on {base.name}, {n} samples, "
                  f"{len(history)} evaluations, seed {seed}\n"
                  f"objective p90 settling time: {_fmt(start.objective)} -> "
                  f"{_fmt(best.objective)} s (tuning design); validation "
                  f"{_fmt(v_default.objective)} -> {_fmt(v_tuned.objective)} s")
        atomic_write_text(stage.path / "tuned.toml", tuned.to_toml(header))
        atomic_write_text(stage.path / "tune.json",
                          json.dumps(report, indent=2, allow_nan=False, default=_nan) + "\n")
        atomic_write_text(stage.path / "tune.md", tune_markdown(report))
        _plot(report, stage.path / "convergence.png")
        stage.commit()
    return report


def _search(es, objective, gains_of, lo_u, hi_u, budget, history, progress):
    """Run the optimiser until ``budget`` evaluations; returns the history."""
    bar = _progress(progress, budget)
    with bar:
        tid = bar.add_task("tune", total=budget)
        bar.advance(tid)
        if es is None:  # one gain: a bounded scalar search (CMA-ES needs >= 2 dimensions)
            from scipy.optimize import minimize_scalar

            def f1(u):
                ev = objective(gains_of([u]))
                history.append(ev)
                bar.advance(tid)
                return ev.penalised

            minimize_scalar(f1, bounds=(lo_u[0], hi_u[0]), method="bounded",
                            options={"maxiter": int(budget) - 1, "xatol": 1e-3})
        else:
            while len(history) < budget and not es.stop():
                us = es.ask()
                evs = []
                for u in us:
                    if len(history) >= budget:
                        break
                    evs.append(objective(gains_of(u)))
                    history.append(evs[-1])
                    bar.advance(tid)
                if len(evs) < len(us):
                    break
                es.tell(us, [e.penalised for e in evs])
    return history


def _nan(obj):
    return None


def _finite(v):
    """``v`` as a float, or None when it is not finite (JSON has no inf)."""
    return float(v) if isinstance(v, (int, float)) and math.isfinite(v) else None


def _fmt(v) -> str:
    return "n/a" if v is None or not math.isfinite(v) else f"{v:.3f}"


def _ev_json(ev: Evaluation) -> dict[str, Any]:
    fin = _finite
    return {"gains": ev.gains, "objective": fin(ev.objective), "penalised": fin(ev.penalised),
            "violations": ev.violations, "unsettled": ev.unsettled, "n": ev.n,
            "max_swing_deg": fin(ev.max_swing_deg), "max_force": fin(ev.max_force),
            "valid": ev.valid, "note": ev.note}


def _report(scenario, label, ref, chosen, g0, start, best, history, sens, v_default,
            v_tuned, n, validation_n, budget, seed, vary, max_swing_deg, objective, tune_s,
            base, max_force=None, max_violation_rate=None) -> dict:
    from .stats import wilson_interval

    def val(ev):
        d = _ev_json(ev)
        d["violation_ci95"] = list(wilson_interval(ev.violations, ev.n))
        d["violation_bound_shown"] = (ev.violations == 0 if max_violation_rate is None
                                      else d["violation_ci95"][1] <= max_violation_rate)
        return d

    return {
        "scenario": str(scenario), "controller": label, "reference": ref,
        "objective": "p90 of the settling time [s] (an unsettled run counts as t_final "
                     "(1 + |final error| / p_d))",
        "constraints": {"rail_violations": 0 if max_violation_rate is None else None,
                        "max_violation_rate": max_violation_rate,
                        "max_swing_deg": max_swing_deg, "max_force": max_force},
        "t_final": float(base.simulation.t_final), "samples": n, "budget": budget,
        "evaluations": len(history), "seed": seed, "vary": list(vary),
        "gains": [{"name": g.name, "default": g0[g.name], "lower": g.lower,
                   "upper": g.upper} for g in chosen],
        "start": _ev_json(start), "best": _ev_json(best),
        "history": [_ev_json(e) for e in history],
        "sensitivity": sens,
        "validation": {"samples": validation_n, "seed": seed + 1,
                       "default": val(v_default), "tuned": val(v_tuned)},
        "wall_s": tune_s, "periods": objective.periods,
        "periods_per_s": objective.periods / objective.run_s if objective.run_s else None,
    }


def tune_markdown(r: dict) -> str:
    """The report of a tuning run as Markdown."""
    b, s = r["best"], r["start"]
    v = r["validation"]
    lines = [f"# Tuning {r['controller']} on {r['scenario']}", "",
             f"Objective: {r['objective']}; constraint: "
             + ("no rail violation" if not r["constraints"].get("max_violation_rate") else
                "violation rate <= {:g} % (its Wilson 95 % upper bound)".format(
                    100 * r["constraints"]["max_violation_rate"]))
             + (f", peak swing <= {r['constraints']['max_swing_deg']:g} deg"
                if r["constraints"]["max_swing_deg"] else "")
             + (f", peak force <= {r['constraints']['max_force']:g} N"
                if r["constraints"].get("max_force") else "")
             + f". {r['samples']} samples (common random numbers), {r['evaluations']} "
               f"evaluations (CMA-ES), seed {r['seed']}; {r['wall_s']:.1f} s, "
               f"{(r['periods_per_s'] or 0) / 1e6:.1f} M controller periods/s in the "
               "campaign kernel (after the first evaluation, which compiles).", "",
             "| gain | default | tuned |", "|---|---|---|"]
    for g in r["gains"]:
        lines.append(f"| {g['name']} | {g['default']:.6g} | {b['gains'][g['name']]:.6g} |")
    lines += ["", "| | p90 settling [s] | violations | unsettled | peak swing [deg] | "
              "peak force [N] |", "|---|---|---|---|---|---|"]
    for name, e in (("default, tuning design", s), ("tuned, tuning design", b),
                    ("default, validation", v["default"]), ("tuned, validation", v["tuned"])):
        ci = e.get("violation_ci95")
        viol = f"{e['violations']}/{e['n']}" + (f" [{100 * ci[0]:.1f}, {100 * ci[1]:.1f}] %"
                                                 if ci else "")
        lines.append(f"| {name} | {_fmt(e['objective'])} | {viol} | {e['unsettled']} | "
                     f"{_fmt(e['max_swing_deg'])} | {_fmt(e['max_force'])} |")
    shown = v["tuned"].get("violation_bound_shown")
    if shown is not None:
        lines += ["", "Rail constraint on the held-out validation campaign (tuned gains): "
                  + ("shown" if shown else "**not shown**")
                  + (" (no violation)" if not r["constraints"].get("max_violation_rate")
                     else " (Wilson 95 % upper bound of the violation rate <= the bound)")
                  + "."]
    lines += ["", "Sensitivity (tuning design, one gain at a time):", "",
              "| gain | -20 % | +20 % |", "|---|---|---|"]
    for name, row in r["sensitivity"].items():
        cells = [(f"{_fmt(c['objective'])} s" if c["valid"] else "refused by the gains model")
                 + (f" ({c['violations']} viol.)" if c["violations"] else "")
                 + (" (infeasible)" if c["valid"] and not c["feasible"]
                    and not c["violations"] else "")
                 for c in row.values()]
        lines.append(f"| {name} | {cells[0]} | {cells[1]} |")
    return "\n".join(lines) + "\n"


def min_samples_for_rate(rate: float) -> int:
    """Fewest samples n for which 0 violations in n runs shows a violation rate <= ``rate``:
    the Wilson 95 % upper bound of 0/n, ``z^2 / (n + z^2)``, is <= rate."""
    from .stats import wilson_interval

    z2 = 1.959963984540054 ** 2
    n = max(1, math.ceil(z2 * (1.0 - rate) / rate))
    while wilson_interval(0, n)[1] > rate:  # rounding at the boundary
        n += 1
    while n > 1 and wilson_interval(0, n - 1)[1] <= rate:
        n -= 1
    return n


def _progress(enabled: bool, total: int):
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    return Progress(TextColumn("[bold]tune"), BarColumn(bar_width=12), MofNCompleteColumn(),
                    TextColumn("evaluations"), console=Console(stderr=True),
                    disable=not enabled)


def _plot(report: dict, path: Path) -> None:
    import io

    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from .io import atomic_write_bytes

    pen = [h["penalised"] if h["penalised"] is not None else math.nan
           for h in report["history"]]
    best = np.fmin.accumulate(np.array(pen, dtype=float))
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    ax.plot(np.arange(1, len(pen) + 1), pen, ".", color="0.6", label="candidate")
    ax.plot(np.arange(1, len(pen) + 1), best, "-", color="C0", label="best so far")
    ax.set_xlabel("evaluation")
    ax.set_ylabel("penalised p90 settling time [s]")
    ax.set_yscale("log")
    ax.set_title(f"tuning {report['controller']} on {report['scenario']}")
    ax.legend()
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


def tune_cli(args) -> int:
    """``antiswing tune SCENARIO --controller NAME ...``."""
    from .scenario_args import overrides_from_args

    overrides = overrides_from_args(args)
    # the seed is the tuning's own (design and CMA-ES); the horizon goes to the campaigns
    overrides.pop("simulation.seed", None)
    overrides.pop("simulation.t_final", None)
    report = run_tune(args.scenario, args.controller, args.out, vary=args.vary or (),
                      n=args.n, budget=args.budget,
                      gains=[g.strip() for g in args.gains.split(",")] if args.gains
                      else None,
                      max_swing_deg=args.max_swing_deg, max_force=args.max_force,
                      max_violation_rate=args.max_violation_rate,
                      validation_n=args.validation_n,
                      seed=args.seed or 0, overrides=overrides,
                      t_final=args.t_final, range_factor=args.range,
                      overwrite=args.overwrite)
    print(tune_markdown(report))
    print(f"wrote {args.out}/tuned.toml, tune.json, tune.md, convergence.png")
    return 0
