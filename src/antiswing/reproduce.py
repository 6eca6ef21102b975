"""``antiswing reproduce``: Section 4 of the paper, run in this model, beside the paper.

Runs Experiment 1 (the proposed adaptive law (11)-(12), the active control (45) and the
SMC of [36] on the bundled scenario ``exp1``) and Experiment 2 cases 1-3 (the adaptive law
with the same gains on ``exp2-case1``, ``exp2-case2``, ``exp2-case3``), in sampled and/or
continuous mode, and writes into one folder:

* ``table1.csv``, ``table1.md``: the paper's Table 1 indices (max x [m], max |theta|
  [deg]) beside ours, with the rail margins, violation, time outside, settling time, final
  error, residual swing and max |F| of every run;
* ``<run>.png``: x(t) with the +-chi lines and a zoom near +chi, theta(t), F(t) -- one
  figure per experiment and case (the paper's Figs. 2-7) and ``exp1_overlay_<mode>.png``
  with the three methods of Experiment 1 on the same axes;
* ``<run>_omega_hat.png`` and ``<run>_lyapunov.png`` for every adaptive run: the estimates
  omega_hat(t) against the true values and V(t) of (16) (with V(0) + the integral of (17)
  in continuous mode) -- the figures the paper left out;
* ``trajectories/<run>.npz``: every channel of every run (time, state, force, telemetry;
  :meth:`antiswing.engine.SimulationResult.to_npz`), the data behind the figures;
* ``index.md``: which file is which figure of the paper (Figs. 2-7), and what the others
  are;
* ``summary.json``: every number of the tables (``null`` for a quantity that does not
  exist; never NaN or Infinity), the settings, the list of files and the same index.

Besides the scenarios as bundled (the default friction f_r0 = 4.4 N, k_r = -0.5 N s^2/m^2),
Experiment 1 is also run with f_r0 = 0 (variant ``fr0-0``): the paper gives no friction
values, and the outcome hinges on them (docs/REPRODUCTION.md).  No parameter is tuned to
match the paper.

Every file is written atomically (:mod:`antiswing.io`, :func:`antiswing.plotting.save_figure`).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .plotting import format_length

#: Table 1 of the paper (hardware experiments): max x(t) [m] and max |theta(t)| [deg].
PAPER_TABLE1: dict[str, dict[str, float]] = {
    "adaptive": {"max_x": 0.298, "max_abs_theta_deg": 2.4},
    "smc": {"max_x": 0.302, "max_abs_theta_deg": 3.1},
    "active": {"max_x": 0.296, "max_abs_theta_deg": 2.9},
}

#: What the table is, and why its numbers are not the paper's (printed under the title).
TABLE_TITLE = "Table 1 of the paper (hardware) beside this model (simulation)"
TABLE_REASON = ("Not a reproduction of the paper's numbers: the paper measured its testbed; "
                "these are simulations of its model (1)-(3) with friction it does not give "
                "(f_r0, k_r from refs. [17], [23]), under which the runs arrive late or not at "
                "all (see x(T) - x_f).  Why they differ: docs/REPRODUCTION.md.")

#: Which figure of the paper each run's x/theta/F figure corresponds to.
PAPER_FIGURES = {("exp1", "adaptive"): "Fig. 2", ("exp1", "smc"): "Fig. 3",
                 ("exp1", "active"): "Fig. 4", ("exp2-case1", "adaptive"): "Fig. 5",
                 ("exp2-case2", "adaptive"): "Fig. 6", ("exp2-case3", "adaptive"): "Fig. 7"}

#: How the paper names each method.
METHOD_NAMES = {
    "adaptive": "proposed (11)-(12)",
    "smc": "SMC [36]",
    "active": "active control (45)",
}

#: Experiment 1: three methods on one scenario; Experiment 2: the adaptive law per case.
EXPERIMENT_1 = ("exp1", ("adaptive", "active", "smc"))
EXPERIMENT_2 = (("exp2-case1", "Case 1: m = 2 kg, l = 0.7 m (model 1 kg, 0.8 m)"),
                ("exp2-case2", "Case 2: initial swing 3.4 deg"),
                ("exp2-case3", "Case 3: swing kicks of 2.5 deg at 5 s and 8.5 s"))

#: Scenario overrides of each variant.  ``default``: the bundled scenarios as they are.
VARIANTS: dict[str, dict[str, Any]] = {
    "default": {},
    "fr0-0": {"friction.static": 0.0},
}
VARIANT_NOTES = {
    "default": "bundled scenarios: f_r0 = 4.4 N, k_r = -0.5 N s²/m², ε = 0.01 m/s, d = 0",
    "fr0-0": "f_r0 = 0 (no Coulomb friction; k_r = -0.5 N s²/m² kept)",
}

MODES = ("sampled", "continuous")


@dataclass(frozen=True)
class Case:
    """One run of the reproduction.

    Attributes
    ----------
    scenario : str
        Bundled scenario name.
    controller : str
        ``adaptive``, ``active`` or ``smc``.
    mode : str
        ``sampled`` or ``continuous``.
    variant : str
        Key of :data:`VARIANTS`.
    """

    scenario: str
    controller: str
    mode: str
    variant: str = "default"

    @property
    def experiment(self) -> str:
        """``"1"`` or ``"2"``."""
        return "1" if self.scenario == EXPERIMENT_1[0] else "2"

    @property
    def stem(self) -> str:
        """File stem, e.g. ``exp1_adaptive_sampled`` or ``exp1-fr0-0_smc_continuous``."""
        scen = self.scenario if self.variant == "default" else f"{self.scenario}-{self.variant}"
        return f"{scen}_{self.controller}_{self.mode}"

    def overrides(self, t_final: float | None = None) -> dict[str, Any]:
        """Scenario overrides of this run (variant, mode, optional horizon)."""
        out = {**VARIANTS[self.variant], "simulation.mode": self.mode}
        if t_final is not None:
            out["simulation.t_final"] = float(t_final)
        return out


def reproduction_cases(modes=MODES) -> list[Case]:
    """Every run of the reproduction, in the order they are run and tabulated."""
    cases = []
    for mode in modes:
        for variant in VARIANTS:
            cases += [Case(EXPERIMENT_1[0], k, mode, variant) for k in EXPERIMENT_1[1]]
        cases += [Case(name, "adaptive", mode) for name, _ in EXPERIMENT_2]
    return cases


def case_scenario(case: Case, t_final: float | None = None, guard: bool = False,
                  guard_force_limit: float | None = None):
    """The validated scenario of one :class:`Case`.

    With ``guard``, a sampled run gets the rail guard under the rule of every command
    (:func:`antiswing.guard.guard_overrides`): it needs a drive force limit, and the
    paper's scenarios have none, so ``guard_force_limit`` [N] must give one (else
    :class:`InputError`, one line naming the fix).  Continuous mode has no digital loop to
    guard: its runs stay unguarded."""
    from .guard import guard_overrides
    from .scenario import load_scenario

    over = case.overrides(t_final)
    if guard and case.mode == "sampled":
        over.update(guard_overrides(True, guard_force_limit, over))
    return load_scenario(case.scenario, over)


def run_case(case: Case, t_final: float | None = None, guard: bool = False,
             guard_force_limit: float | None = None):
    """Simulate one :class:`Case` (trajectories recorded) and return its SimulationResult
    (the guard as in :func:`case_scenario`)."""
    return case_scenario(case, t_final, guard, guard_force_limit).simulate(case.controller)


# ---------------------------------------------------------------- tables

#: Columns of table1.csv: (key, CSV header with unit).
CSV_COLUMNS = (
    ("experiment", "experiment"), ("scenario", "scenario"), ("variant", "variant"),
    ("friction_static", "f_r0_N"), ("method", "method"), ("mode", "mode"),
    ("paper_max_x", "paper_max_x_m"), ("max_x", "max_x_m"),
    ("paper_max_abs_theta_deg", "paper_max_abs_theta_deg"),
    ("max_abs_theta_deg", "max_abs_theta_deg"),
    ("upper_margin", "upper_margin_m"), ("lower_margin", "lower_margin_m"),
    ("violated", "violated"), ("time_outside", "time_outside_s"),
    ("settling_time", "settling_time_s"), ("arrival_time", "arrival_time_s"),
    ("final_error", "final_error_m"), ("residual_swing_deg", "residual_swing_deg"),
    ("max_abs_force", "max_abs_force_N"), ("status", "status"),
    ("guard_force_limit", "guard_force_limit_N"),  # empty: the run had no guard
)


def table_row(case: Case, result) -> dict[str, Any]:
    """One row of Table 1 (SI units; ``None`` where a quantity does not exist)."""
    from .guard import guard_info

    m = result.metrics
    paper = PAPER_TABLE1.get(case.controller) if case.experiment == "1" else None
    sc = result.scenario
    row = {
        "experiment": case.experiment, "scenario": case.scenario, "variant": case.variant,
        "friction_static": sc.friction.static if sc is not None else None,
        "method": case.controller, "mode": case.mode,
        "paper_max_x": paper["max_x"] if paper else None,
        "paper_max_abs_theta_deg": paper["max_abs_theta_deg"] if paper else None,
        "status": result.status,
        "guard_force_limit": None,
    }
    info = guard_info(sc) if sc is not None else None
    if info is not None:  # the guard's force bound F_b [N] of a guarded run
        row["guard_force_limit"] = info["force_limit"]
    for key in ("max_x", "max_abs_theta_deg", "upper_margin", "lower_margin", "violated",
                "time_outside", "settling_time", "arrival_time", "final_error",
                "residual_swing_deg", "max_abs_force"):
        row[key] = m[key]
    return row


def _csv_cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ""
    return str(v)


def table_csv(rows: list[dict[str, Any]]) -> str:
    """table1.csv: one header line (units in the names), then one line per run."""
    lines = [",".join(h for _, h in CSV_COLUMNS)]
    lines += [",".join(_csv_cell(r[k]) for k, _ in CSV_COLUMNS) for r in rows]
    return "\n".join(lines) + "\n"


def _f(v, spec: str, scale: float = 1.0) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "**yes**" if v else "no"
    return format(v * scale, spec)


def _length(v) -> str:
    """A length [m] in mm, or in µm/nm when it is tiny (``—`` for None)."""
    return "—" if v is None else format_length(v, mm_digits=2)


MD_HEADER = ("| method | mode | max x [m] paper | max x [m] ours | max θ [°] paper "
             "| max θ [°] ours | upper margin χ − max x | lower margin min x + χ | violated "
             "| time outside [s] | settling [s] | final error x(T) − x_f | residual swing [°] "
             "| max \\|F\\| [N] |")
MD_RULE = "|" + "---|" * 14


def markdown_rows(rows: list[dict[str, Any]], label=None) -> list[str]:
    """Markdown table lines (header included) for ``rows``.

    ``label(row) -> str`` names the first column (default: the paper's method name).
    """
    label = label or (lambda r: METHOD_NAMES.get(r["method"], r["method"]))
    out = [MD_HEADER, MD_RULE]
    for r in rows:
        status = "" if r["status"] == "ok" else f" ({r['status']})"
        mode = r["mode"]
        if r.get("guard_force_limit") is not None:
            mode += f", guard ≤ {r['guard_force_limit']:g} N"
        out.append(
            f"| {label(r)}{status} | {mode} | {_f(r['paper_max_x'], '.3f')} "
            f"| {_f(r['max_x'], '.4f')} | {_f(r['paper_max_abs_theta_deg'], '.1f')} "
            f"| {_f(r['max_abs_theta_deg'], '.2f')} | {_length(r['upper_margin'])} "
            f"| {_length(r['lower_margin'])} | {_f(r['violated'], '')} "
            f"| {_f(r['time_outside'], '.3f')} | {_f(r['settling_time'], '.2f')} "
            f"| {_length(r['final_error'])} | {_f(r['residual_swing_deg'], '.2f')} "
            f"| {_f(r['max_abs_force'], '.4g')} |")
    return out


def guard_sentence(guard: str | None) -> str | None:
    """The note under the title of a guarded reproduction (None without the guard)."""
    if not guard:
        return None
    return (f"Sampled runs with the rail guard: {guard} (`--guard --guard-force-limit N`; "
            "the paper's runs had none); continuous runs without it (no digital loop to "
            "guard).")


def table_markdown(rows: list[dict[str, Any]], t_final: float | None = None,
                   guard: str | None = None) -> str:
    """table1.md: Experiment 1 beside the paper's Table 1, then Experiment 2, per variant
    (``guard``: the guarded runs' label, stated under the title)."""
    horizon = f"{t_final:g} s" if t_final is not None else "15 s (the scenarios' horizon)"
    note = guard_sentence(guard)
    lines = [
        f"# {TABLE_TITLE}" + (f" (sampled runs: {guard})" if guard else ""),
        "",
        TABLE_REASON,
        "",
        *([note, ""] if note else []),
        "Paper: Sun, Fang & Chen, Table 1 (hardware experiments on the testbed).  Ours: "
        f"this model, horizon {horizon}.  Metrics as in README (`--json` keys): margins "
        "negative when the trolley left the rail; settling = start of the final stretch "
        "with |x − x_f| ≤ 4 mm and |θ| ≤ 0.5°; final error = x(T) − x_f; residual swing = "
        "max |θ| after first arrival within 4 mm; — = never happened.",
        "",
    ]
    for variant in VARIANTS:
        e1 = [r for r in rows if r["experiment"] == "1" and r["variant"] == variant]
        if e1:
            lines += [f"## Experiment 1 — {VARIANT_NOTES[variant]}", ""]
            lines += markdown_rows(e1)
            lines.append("")
    e2 = [r for r in rows if r["experiment"] == "2"]
    if e2:
        names = dict(EXPERIMENT_2)
        lines += ["## Experiment 2 — adaptive law, same gains; "
                  f"{VARIANT_NOTES['default']} (the paper gives no numbers)", ""]
        lines += markdown_rows(e2, label=lambda r: names.get(r["scenario"], r["scenario"]))
        lines.append("")
    return "\n".join(lines)


# ---------------------------------------------------------------- summary.json

def json_safe(obj):
    """``obj`` with every non-finite float replaced by None and numpy scalars made plain."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    return obj


def adaptive_diagnostics(result) -> dict[str, Any]:
    """Final estimate, true omega and V(t) facts of an adaptive run (for summary.json).

    Returns
    -------
    dict
        ``omega_hat_final`` and ``omega_true`` by name; ``V0``, ``V_final`` [J];
        ``V_max_increase`` [J] (largest rise of V between consecutive points: 0 or below
        for the continuous law, up to integration error); in continuous mode
        ``certificate_max_residual`` [J] = max |V(t) - V(0) - integral of (17)|.
    """
    from .controllers.adaptive import OMEGA_NAMES
    from .plotting import true_omega

    tel = result.telemetry
    truth = true_omega(result)
    V = tel["lyapunov"]
    out: dict[str, Any] = {
        "omega_hat_final": {n: float(tel[f"omega_hat_{n}"][-1]) for n in OMEGA_NAMES},
        "omega_true": ({n: float(v) for n, v in zip(OMEGA_NAMES, truth, strict=True)}
                       if truth is not None else None),
        "V0": float(V[0]), "V_final": float(V[-1]),
        "V_max_increase": float(np.max(np.diff(V))) if V.size > 1 else 0.0,
    }
    if "certificate_integral" in tel:
        out["certificate_max_residual"] = float(
            np.max(np.abs(V - V[0] - tel["certificate_integral"])))
    return out


# ---------------------------------------------------------------- figures

def _figures(case: Case, result, out: Path) -> list[str]:
    """Per-run figures (x/theta/F; for the adaptive law also omega_hat and V)."""
    from .plotting import plot_estimates, plot_lyapunov, plot_result, scenario_caption

    names = dict(EXPERIMENT_2)
    what = (f"Experiment 1, {METHOD_NAMES[case.controller]}" if case.experiment == "1"
            else f"Experiment 2, {names[case.scenario]}")
    if case.variant != "default":
        what += f" [{VARIANT_NOTES[case.variant]}]"
    files = [f"{case.stem}.png"]
    plot_result(result, out / files[0], title=f"{what}\n{scenario_caption(result)}")
    if case.controller == "adaptive":
        files += [f"{case.stem}_omega_hat.png", f"{case.stem}_lyapunov.png"]
        plot_estimates(result, out / files[1])
        plot_lyapunov(result, out / files[2])
    return files


def _overlay(results: list, variant: str, mode: str, out: Path) -> str:
    from .plotting import plot_result, scenario_caption

    scen = EXPERIMENT_1[0] if variant == "default" else f"{EXPERIMENT_1[0]}-{variant}"
    name = f"{scen}_overlay_{mode}.png"
    title = (f"Experiment 1: the three methods ({VARIANT_NOTES[variant]})\n"
             + scenario_caption(results[0]))
    plot_result(results, out / name, title=title)
    return name


# ---------------------------------------------------------------- index of the outputs

def output_index(cases: list[Case], figures: dict[Case, list[str]],
                 overlays: list[str], guard: str | None = None) -> list[dict[str, Any]]:
    """One entry per output file: ``{"file", "what", "paper"}`` (the paper's figure or
    table it corresponds to, or None for what the paper does not show); ``guard``: the
    label of the guarded (sampled) runs, named in their entries."""
    names = dict(EXPERIMENT_2)
    out = [{"file": "table1.md", "what": f"{TABLE_TITLE}, and Experiment 2"
            + (f" (sampled runs: {guard})" if guard else ""), "paper": "Table 1"},
           {"file": "table1.csv", "what": "the same table as CSV (units in the header)",
            "paper": "Table 1"}]
    for case in cases:
        what = (f"Experiment 1, {METHOD_NAMES[case.controller]}" if case.experiment == "1"
                else f"Experiment 2, {names[case.scenario]}")
        what += f", {case.mode} mode"
        if guard and case.mode == "sampled":
            what += f", {guard}"
        if case.variant != "default":
            what += f" [{VARIANT_NOTES[case.variant]}]"
        fig = PAPER_FIGURES.get((case.scenario, case.controller))
        files = figures[case]
        out.append({"file": files[0], "what": f"x(t), theta(t), F(t): {what}",
                    "paper": fig + (" (our model, a variant the paper does not show)"
                                    if case.variant != "default" else "")})
        for f in files[1:]:
            kind = ("omega_hat(t) against the true omega" if f.endswith("_omega_hat.png")
                    else "V(t) of (16)")
            out.append({"file": f, "what": f"{kind}: {what}",
                        "paper": None if f.endswith("_lyapunov.png") else
                        "left out of Figs. 5-7 (footnote 5)"})
        out.append({"file": f"trajectories/{case.stem}.npz",
                    "what": f"every channel of the run (time, state, force, telemetry): {what}",
                    "paper": f"data of {fig}"})
    for name in overlays:
        guarded = f" ({guard})" if guard and name.endswith("_sampled.png") else ""
        out.append({"file": name, "what": "Experiment 1, the three methods on the same axes"
                    + guarded, "paper": "Figs. 2-4 overlaid"})
    out.append({"file": "summary.json", "what": "every number, the settings and this index",
                "paper": None})
    out.append({"file": "index.md", "what": "this index", "paper": None})
    return out


def index_markdown(index: list[dict[str, Any]], guard: str | None = None) -> str:
    """index.md: the output files, what each is and the paper's figure it corresponds to
    (``guard``: the guarded runs' label, stated under the title)."""
    note = guard_sentence(guard)
    lines = ["# Outputs of `antiswing reproduce`", "", *([note, ""] if note else []),
             "| file | what | in the paper |", "|---|---|---|"]
    for e in index:
        what = e["what"].replace("|", "\\|")  # "|F|" inside a table cell
        lines.append(f"| `{e['file']}` | {what} | {e['paper'] or '—'} |")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------- the command

def _run_label(r: dict[str, Any]) -> str:
    scen = r["scenario"].replace("exp2-", "")
    if r["variant"] != "default":
        scen += f" [{r['variant']}]"
    return f"{scen} {r['method']}"


def terminal_tables(rows: list[dict[str, Any]], guard: str | None = None) -> list:
    """rich Tables for the terminal, one per mode (paper → ours where the paper has a value;
    ``guard``: the guarded sampled runs' label, in the sampled table's title)."""
    from rich import box
    from rich.markup import escape
    from rich.table import Table

    tables = []
    for mode in MODES:
        sel = [r for r in rows if r["mode"] == mode]
        if not sel:
            continue
        guarded = f", {guard}" if guard and mode == "sampled" else ""
        t = Table(title=f"{TABLE_TITLE}, {mode} mode{guarded} (paper → ours)\n"
                  f"[dim]{escape(TABLE_REASON)}[/]", box=box.SIMPLE_HEAD,
                  padding=(0, 1), title_justify="left")
        for col in ("run", "max x [m]", "max|θ| [°]", "χ − max x", "off rail", "settled [s]",
                    "x(T) − x_f", "max|F| [N]"):
            t.add_column(escape(col), justify="left" if col == "run" else "right",
                         no_wrap=True)
        for r in sel:
            px = f"{r['paper_max_x']:.3f} → " if r["paper_max_x"] is not None else ""
            pt = (f"{r['paper_max_abs_theta_deg']:.1f} → "
                  if r["paper_max_abs_theta_deg"] is not None else "")
            status = "" if r["status"] == "ok" else f" [red]{r['status']}[/]"
            t.add_row(escape(_run_label(r)) + status, px + _f(r["max_x"], ".4f"),
                      pt + _f(r["max_abs_theta_deg"], ".2f"), _length(r["upper_margin"]),
                      "[bold red]yes[/]" if r["violated"] else "no",
                      _f(r["settling_time"], ".2f"), _length(r["final_error"]),
                      _f(r["max_abs_force"], ".3g"))
        tables.append(t)
    return tables


def output_names(modes) -> dict[str, str]:
    """Every file ``run_reproduce`` writes for ``modes`` (name -> "file")."""
    names = ["table1.csv", "table1.md", "summary.json"]
    for case in reproduction_cases(modes):
        names.append(f"{case.stem}.png")
        if case.controller == "adaptive":
            names += [f"{case.stem}_omega_hat.png", f"{case.stem}_lyapunov.png"]
    for m in modes:
        for variant in VARIANTS:
            scen = EXPERIMENT_1[0] if variant == "default" else f"{EXPERIMENT_1[0]}-{variant}"
            names.append(f"{scen}_overlay_{m}.png")
    return dict.fromkeys(names, "file")


def run_reproduce(out, mode: str = "both", t_final: float | None = None,
                  guard: bool = False, overwrite: bool = False,
                  guard_force_limit: float | None = None) -> int:
    """Run the reproduction and write every file into ``out``.

    Parameters
    ----------
    out : path-like
        Output folder (created).
    mode : {"both", "sampled", "continuous"}
        Simulation mode(s).
    t_final : float, optional
        Horizon [s] of every run (default: the scenarios' 15 s).
    guard : bool
        Run the sampled cases with the rail guard, under the rule of every command
        (:func:`antiswing.guard.guard_overrides`): it needs a drive force limit, which the
        paper's scenarios do not set, so ``guard_force_limit`` must give one (else
        refused, nothing written).  Continuous mode has no digital loop to guard
        (``mode="continuous"`` with ``guard`` is refused).
    guard_force_limit : float, optional
        ``--guard-force-limit`` [N]: the drive force limit of the guarded runs.
    overwrite : bool
        Replace the files of an earlier reproduction in ``out`` (otherwise such a folder
        is refused before anything runs; other files in it are never touched).  The
        files are written into a temporary folder beside ``out`` and moved into place at
        the end (:mod:`antiswing.outdir`).

    Returns
    -------
    int
        Exit code: 0 when every run completed (leaving the rail is a result, not a
        failure), 3 when some run ended ``diverged`` or ``solver_failed``.
    """
    from rich.console import Console

    from .errors import InputError

    if mode not in ("both", *MODES):
        raise InputError(f"--mode = {mode!r}: must be one of both, sampled, continuous")
    if t_final is not None and not (math.isfinite(t_final) and t_final > 0):
        raise InputError(f"--t-final = {t_final!r}: must be finite and > 0")
    from .guard import guard_label, guard_overrides, missing_bound_message
    from .outdir import StagedDir, check_target

    guard_overrides(guard, guard_force_limit)  # --guard-force-limit: a force, with --guard
    if guard and mode == "continuous":
        raise InputError("--guard: reproduce --mode continuous has no sampled run to guard "
                         "(the guard exists only in the digital loop); use --mode sampled "
                         "or both")
    modes = MODES if mode == "both" else (mode,)
    owned = output_names(modes)
    target = check_target(out, "--out", owned=owned, overwrite=overwrite)
    from .engine import check_record_size

    labels = []
    for case in reproduction_cases(modes):  # every run valid and fits, before any runs
        try:
            scen = case_scenario(case, t_final, guard, guard_force_limit)
        except InputError as exc:  # the guard's refusal, without --set (reproduce has none)
            if str(exc) == missing_bound_message(case.scenario):
                raise InputError(missing_bound_message(case.scenario, has_set=False)) from None
            raise
        check_record_size(scen.simulation, True)
        label = guard_label(scen)
        if label and label not in labels:
            labels.append(label)
    # what every guarded output says (the sampled runs' bound)
    guard_note = "; ".join(labels) or None
    with StagedDir(target, "--out", owned=owned, overwrite=overwrite) as stage:
        code = _reproduce_into(stage.path, modes, t_final, guard, guard_force_limit,
                               guard_note)
        stage.commit()
    Console().print(f"wrote {len(owned)} files to {target}")
    return code


def _guard_settings(rows, guard_note) -> dict | None:
    """summary.json's ``settings.guard``: which runs were guarded and the bound F_b [N]
    (smallest and largest over the guarded runs), or None without the guard."""
    bounds = [r["guard_force_limit"] for r in rows if r["guard_force_limit"] is not None]
    if not bounds:
        return None
    return {"enabled": True, "modes": ["sampled"], "force_limit": min(bounds),
            "force_limit_max": max(bounds), "label": guard_note}


def _reproduce_into(out: Path, modes, t_final, guard, guard_force_limit=None,
                    guard_note=None) -> int:
    """The body of :func:`run_reproduce`: run every case and write into ``out``."""
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        SpinnerColumn,
        TextColumn,
        TimeElapsedColumn,
    )

    from .io import atomic_write_text

    cases = reproduction_cases(modes)
    n_overlays = len(modes) * len(VARIANTS)
    results: dict[Case, Any] = {}
    files: list[str] = []
    figures: dict[Case, list[str]] = {}
    overlays: list[str] = []
    runs: list[dict[str, Any]] = []
    err = Console(stderr=True)
    with Progress(SpinnerColumn(), TextColumn("{task.description}"), BarColumn(),
                  MofNCompleteColumn(), TimeElapsedColumn(), console=err,
                  transient=False) as progress:
        task = progress.add_task("reproduce", total=len(cases) + n_overlays)
        for case in cases:
            progress.update(task, description=f"{case.stem:38s}")
            res = run_case(case, t_final, guard, guard_force_limit)
            results[case] = res
            figs = _figures(case, res, out)
            res.to_npz(out / "trajectories" / f"{case.stem}.npz")
            figures[case] = figs
            files += [*figs, f"trajectories/{case.stem}.npz"]
            entry = {
                "key": case.stem, "experiment": case.experiment, "scenario": case.scenario,
                "variant": case.variant, "method": case.controller, "mode": case.mode,
                "status": res.status, "message": res.message,
                "friction": res.scenario.friction.model_dump(),
                "paper": PAPER_TABLE1.get(case.controller) if case.experiment == "1" else None,
                "metrics": res.metrics, "figures": figs,
            }
            if case.controller == "adaptive":
                entry["adaptive"] = adaptive_diagnostics(res)
            if res.mode == "continuous":
                entry["solver_steps"] = res.info.get("solver_steps")
            runs.append(entry)
            progress.advance(task)
        for m in modes:
            for variant in VARIANTS:
                progress.update(task, description=f"overlay {variant} {m}")
                group = [results[c] for c in cases
                         if c.mode == m and c.variant == variant and c.experiment == "1"]
                overlays.append(_overlay(group, variant, m, out))
                files.append(overlays[-1])
                progress.advance(task)
    rows = [table_row(c, results[c]) for c in cases]
    atomic_write_text(out / "table1.csv", table_csv(rows))
    atomic_write_text(out / "table1.md", table_markdown(rows, t_final, guard_note))
    index = output_index(cases, figures, overlays, guard_note)
    atomic_write_text(out / "index.md", index_markdown(index, guard_note))
    files = ["table1.csv", "table1.md", *files, "index.md", "summary.json"]
    summary = {
        "paper": {"table1": PAPER_TABLE1, "methods": METHOD_NAMES,
                  "source": "Sun, Fang & Chen, Table 1 (hardware experiments)"},
        "settings": {"modes": list(modes), "t_final": t_final,
                     "guard": _guard_settings(rows, guard_note),
                     "variants": {k: {"overrides": v, "note": VARIANT_NOTES[k]}
                                  for k, v in VARIANTS.items()}},
        "table1": rows,
        "runs": runs,
        "files": files,
        "index": index,
    }
    atomic_write_text(out / "summary.json",
                      json.dumps(json_safe(summary), allow_nan=False, indent=2) + "\n")
    console = Console()
    if not console.is_terminal:  # piped or captured: room for the whole table
        console = Console(width=120)
    for table in terminal_tables(rows, guard_note):
        console.print(table)
    failed = [r["key"] for r in runs if r["status"] != "ok"]
    if failed:
        err.print(f"[red]runs that did not complete: {', '.join(failed)}[/]")
        return 3
    return 0
