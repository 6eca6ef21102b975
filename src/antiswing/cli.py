"""Command-line interface: a thin layer over the library.

Exit codes: 0 a run that completed (even if it left the rail); 2 bad input (one line
on stderr naming the problem, no traceback); 3 a run that ended ``diverged`` or
``solver_failed``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from . import __version__
from .errors import InputError
from .scenario_args import overrides_from_args  # noqa: F401  (re-exported)
from .units import METRIC_UNITS

EXIT_OK = 0
EXIT_INPUT = 2
EXIT_FAILED = 3


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error and exit code 2 (no usage dump)."""

    def error(self, message: str):  # noqa: D401 - argparse API
        raise InputError(f"{self.prog}: {message}")


def _positive_float(name):
    def conv(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} = {text!r}: must be a number") from None
        if not (math.isfinite(v) and v > 0):
            raise argparse.ArgumentTypeError(f"{name} = {text!r}: must be finite and > 0")
        return v
    return conv


def _seed(text):
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seed = {text!r}: must be an integer >= 0") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"--seed = {text!r}: must be an integer >= 0")
    return v



def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)




def print_metrics(summary: dict, title: str) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=title)
    table.add_column("metric")
    table.add_column("value", justify="right")
    table.add_column("unit")
    for k, v in summary.items():
        if k in ("message",):
            continue
        table.add_row(k, _fmt(v), METRIC_UNITS.get(k, ""))
    console = Console()
    console.print(table)
    if summary.get("message"):
        console.print(summary["message"])


def arrival_line(metrics: dict, x_start: float, x_f: float) -> str:
    """One line on whether the run arrived at the target x_f [m] and where it ended.

    Arrival is ``|x - x_f| <= 4 mm`` (``metrics.ARRIVAL_TOLERANCE``); "short of" and "past"
    are relative to the direction of travel from ``x_start``.
    """
    err = metrics.get("final_error")
    arrival = metrics.get("arrival_time")
    if err is None:
        return "did not arrive: the run ended before its final state was recorded"
    direction = 1.0 if x_f >= x_start else -1.0
    mm = abs(err) * 1e3
    where = ("short of" if err * direction < 0 else "past") + f" x_f = {x_f:g} m"
    if arrival is None:
        return f"did not arrive: ends {mm:.0f} mm {where} (arrival: within 4 mm of x_f)"
    if abs(err) > 4e-3:
        return (f"arrived at t = {arrival:.3g} s but did not stay: ends {mm:.0f} mm "
                f"{where}")
    settled = metrics.get("settling_time")
    tail = f", settled at t = {settled:.3g} s" if settled is not None else ""
    return f"arrived at x_f = {x_f:g} m at t = {arrival:.3g} s{tail}; ends {mm:.1f} mm {where}"


def json_dumps(obj) -> str:
    """JSON with no NaN/Infinity (a missing quantity is null)."""
    return json.dumps(obj, allow_nan=False, indent=2)


SAFETY_LAYERS = ("none", "guard", "cbf")


def apply_safety(args, refs: list[str] | None = None) -> list[str] | None:
    """``--safety none|guard|cbf``: ``guard`` is ``--guard``; ``cbf`` puts each controller
    reference behind the CBF rail filter (``cbf:X``, docs/BASELINES.md).  Returns the
    references to run (``refs`` unchanged unless ``cbf``)."""
    safety = getattr(args, "safety", None) or "none"
    if safety == "guard":
        args.guard = True
    elif safety == "cbf":
        if getattr(args, "guard", False):
            raise InputError("--safety cbf with --guard: choose one safety layer (the CBF "
                             "filter or the rail guard)")
        refs = [r if r.startswith("cbf:") else f"cbf:{r}" for r in refs or ()]
    return refs


def cmd_simulate(args) -> int:
    from .guard import guard_info, guard_label
    from .scenario import load_scenario

    if args.safety == "cbf":
        ref = apply_safety(args, [args.controller or ""])[0]
    else:
        apply_safety(args)
        ref = args.controller
    scen = load_scenario(args.scenario, overrides_from_args(args))
    if ref == "cbf:":  # no --controller: the scenario's own kind behind the filter
        ref = f"cbf:{scen.controller.kind}"
    controller = scen.make_controller(ref)  # a bad reference: one line, exit 2
    kind = controller.name
    stage = None
    if args.out is not None:
        from .outdir import StagedDir, check_target

        stem = f"{scen.name}_{kind}_{scen.simulation.mode}"
        owned = {f"{stem}{s}": "file" for s in (".csv", ".png", ".json")}
        out = check_target(args.out, "--out", owned=owned, overwrite=args.overwrite)
        stage = StagedDir(out, "--out", owned=owned, overwrite=args.overwrite)
    with stage or _nothing():
        # trajectories are kept only when they are written (--json alone needs the metrics)
        result = scen.simulate(record=stage is not None, controller=controller)
        # a guarded run says so with its force bound (antiswing.guard.guard_info)
        summary = {"scenario": scen.name, **result.summary(), "guard": guard_info(scen)}
        if stage is not None:
            from .io import atomic_write_text

            result.to_csv(stage.path / f"{stem}.csv")
            result.plot(stage.path / f"{stem}.png")
            atomic_write_text(stage.path / f"{stem}.json", json_dumps(summary) + "\n")
            stage.commit()
    if args.json:
        print(json_dumps(summary))
    else:
        label = guard_label(scen)
        print_metrics({k: v for k, v in summary.items() if k != "guard"},
                      f"{scen.name} / {kind} / {result.mode}" + (f"\n{label}" if label else ""))
        from .params import initial_state

        x_start = float(initial_state(scen.rail, scen.initial)[0])
        print(arrival_line(result.metrics, x_start, result.rail.target)
              + (f"; {label}" if label else ""))
        if stage is not None:
            print(f"wrote {Path(args.out) / stem}.png, .csv and .json")
    return EXIT_OK if result.status == "ok" else EXIT_FAILED


class _nothing:
    """A context manager that does nothing (``contextlib.nullcontext`` without the import)."""

    def __enter__(self):
        return None

    def __exit__(self, *exc):
        return False


def cmd_scenarios(args) -> int:
    if getattr(args, "scenarios_command", None) == "show":
        from importlib import resources

        folder = resources.files("antiswing.scenarios")
        names = sorted(e.name[:-5] for e in folder.iterdir() if e.name.endswith(".toml"))
        if args.name not in names:
            raise InputError(f"scenarios show: NAME = {args.name[:80]!r}: not a bundled "
                             f"scenario (bundled: {', '.join(names)})")
        sys.stdout.write((folder / f"{args.name}.toml").read_text(encoding="utf-8"))
        return EXIT_OK
    from .scenario import bundled_scenarios

    found = bundled_scenarios()
    width = max([12, *map(len, found)])  # names longer than 12 (transport-lower) still align
    for name, desc in found.items():
        print(f"{name:{width}s} {desc}")
    return EXIT_OK


def _weights(text: str, n: int | None, name: str):
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise InputError(f"{name} = {text!r}: must be comma-separated numbers") from None
    if n is not None and len(vals) != n:
        raise InputError(f"{name} = {text!r}: must have {n} entries, got {len(vals)}")
    if not all(math.isfinite(v) for v in vals):
        raise InputError(f"{name} = {text!r}: must be finite")
    return vals


def cmd_design_lqr(args) -> int:
    import numpy as np

    from .controllers.active import lqr_gains
    from .scenario import load_scenario

    scen = load_scenario(args.scenario, overrides_from_args(args))
    q = _weights(args.q, 4, "--q")
    r = _weights(args.r, 1, "--r")[0]
    model = scen.model_params
    K, eig = lqr_gains(model, q, r)
    out = {
        "gains": {"k1": float(K[0]), "k2": float(K[1]), "k3": float(K[2]), "k4": float(K[3])},
        "law": "F = -k1 e_x - k2 xdot - k3 theta - k4 thetadot  (u = -K X)",
        "eigenvalues": [{"re": float(e.real), "im": float(e.imag)} for e in eig],
        "Q": q, "R": r,
        "model": model.model_dump(),
    }
    if args.json:
        print(json_dumps(out))
        return EXIT_OK
    print(f"LQR on the linearised frictionless model of '{scen.name}' "
          f"(M={model.trolley_mass:g} kg, m={model.payload_mass:g} kg, "
          f"l={model.rope_length:g} m, g={model.gravity:g} m/s^2)")
    print(f"Q = diag({', '.join(f'{v:g}' for v in q)}), R = {r:g}")
    print("gains (F = -K X):  " + "  ".join(f"k{i + 1} = {K[i]:.4f}" for i in range(4)))
    print("closed-loop eigenvalues: " + ", ".join(
        f"{e.real:.4f}{e.imag:+.4f}j" for e in np.sort_complex(eig)))
    return EXIT_OK


def cmd_reproduce(args) -> int:
    from .reproduce import run_reproduce

    return run_reproduce(out=args.out, mode=args.mode, t_final=args.t_final,
                         guard=args.guard, guard_force_limit=args.guard_force_limit,
                         overwrite=args.overwrite)


def cmd_animate(args) -> int:
    from .animation import animate_cli

    if args.safety == "cbf":
        args.controllers = ",".join(apply_safety(args, _refs(args.controllers,
                                                             "adaptive,active,smc")))
    else:
        apply_safety(args)
    return animate_cli(args)


def _refs(text, default: str) -> list[str]:
    return [r.strip() for r in (text or default).split(",") if r.strip()]


def cmd_campaign(args) -> int:
    from .campaign import campaign_cli

    if args.safety == "cbf":
        args.controllers = ",".join(apply_safety(args, _refs(args.controllers,
                                                             "adaptive,active,smc")))
    else:
        apply_safety(args)
    if args.scenario is None:
        # `--vary a=1:2 exp1`: --vary takes one or more values and swallowed the scenario;
        # a value without '=' cannot be a range, so it is the scenario
        if args.vary and "=" not in args.vary[-1]:
            args.scenario = args.vary.pop()
        else:
            raise InputError("antiswing campaign: the following arguments are required: "
                             "scenario (give it before --vary, or after the last range)")
    return campaign_cli(args)


def cmd_study(args) -> int:
    from .study import study_cli

    return study_cli(args)


def cmd_tune(args) -> int:
    from .tune import tune_cli

    return tune_cli(args)


def cmd_benchmark(args) -> int:
    from .benchmark import benchmark_cli

    return benchmark_cli(args)


def cmd_identify(args) -> int:
    from .identify import run

    ident = run(args.log, args.scenario, args.out, overwrite=args.overwrite,
                level=args.level, force_log=args.force_log)
    if args.json:
        print(json_dumps(ident.to_json()))
        return EXIT_OK
    print(ident.summary_text())
    print(f"wrote {Path(args.out) / 'identified.toml'}, identify.json and residuals.png")
    return EXIT_OK


def _level(text):
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--level = {text!r}: must be a number in (0, 1)"
                                         ) from None
    if not 0.0 < v < 1.0:
        raise argparse.ArgumentTypeError(f"--level = {text!r}: must be in (0, 1)")
    return v


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="antiswing", description="Anti-swing control of overhead cranes with a "
                "limited rail (Sun, Fang & Chen).")
    p.add_argument("--version", action="version", version=f"antiswing {__version__}")
    sub = p.add_subparsers(dest="command", parser_class=_Parser, metavar="COMMAND")
    sub.required = True

    def common(sp, seed=True, seed_help="seed of the run's random draws (sensor noise, "
               "jitter), integer >= 0; default: the scenario's simulation.seed"):
        sp.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE",
                        help="override a scenario value, in the key's unit (TOML syntax, "
                        "e.g. plant.payload_mass=2.0 [kg]; repeatable); default: none")
        sp.add_argument("--t-final", type=_positive_float("--t-final"), metavar="S",
                        help="simulated horizon [s]; default: the scenario's "
                        "simulation.t_final (15 s in exp1)")
        if seed:
            sp.add_argument("--seed", type=_seed, metavar="N", help=seed_help)

    def safety(sp, what="the controller"):
        sp.add_argument("--safety", choices=SAFETY_LAYERS, default=None,
                        help=f"safety layer in front of {what}: none, guard (the rail guard, "
                        "as --guard) or cbf (the textbook CBF rail filter, as "
                        "--controller cbf:NAME; docs/BASELINES.md); default: none")

    def guard(sp, what="the run", guard_help=None, limit_default=None):
        # the same two options, with the same rule (antiswing.guard), in every command
        sp.add_argument("--guard", action="store_true",
                        help=guard_help or f"run {what} with the rail guard (sampled mode; "
                        "docs/GUARD.md); it needs a drive force limit: the scenario's "
                        "[drive] force_limit or --guard-force-limit, else refused; "
                        "default: off")
        sp.add_argument("--guard-force-limit", type=_positive_float("--guard-force-limit"),
                        metavar="N", help="drive force limit of the guarded run [N] (the "
                        "scenario's drive.force_limit, as --set drive.force_limit=N would set "
                        "it; only with --guard); default: "
                        + (limit_default or "the scenario's [drive] force_limit (none in the "
                           "bundled scenarios)"))

    def overwrite(sp, what="the outputs of an earlier run in DIR"):
        sp.add_argument("--overwrite", action="store_true",
                        help=f"replace {what} (the files this command writes; other files "
                        "are never touched); default: off, and such a target is refused")

    s = sub.add_parser("simulate", help="run one scenario and print its metrics")
    s.add_argument("scenario", help="bundled scenario name (see `antiswing scenarios`) or path "
                   "to a TOML file")
    s.add_argument("--controller", metavar="NAME|FILE.py:Class|module:Class",
                   help="control law: adaptive (11)-(12), active (45), smc [36], pd, a "
                   "baseline of docs/BASELINES.md (shaper: ZVD input shaping, mpc: linear "
                   "MPC with a hard rail bound, nmpc: nonlinear MPC (IPOPT), planner: tracked "
                   "minimum-time plan; the last three need the [plan] extra), an installed "
                   "controller's name, or your own "
                   "(FILE.py:Class or package.module:Class: an antiswing.CompiledController "
                   "or Controller subclass; its gains by --set controller.<name>.<gain>=V); "
                   "default: the scenario's controller.kind (adaptive in exp1)")
    s.add_argument("--mode", choices=["sampled", "continuous"],
                   help="sampled: digital loop, force held over each control period; "
                   "continuous: controller inside the ODE; default: the scenario's "
                   "simulation.mode (sampled)")
    common(s)
    guard(s)
    safety(s)
    s.add_argument("--out", metavar="DIR", help="also write a PNG, the CSV and a JSON "
                   "summary into DIR (created); default: write nothing")
    overwrite(s, "earlier SCENARIO_CONTROLLER_MODE.{png,csv,json} files in DIR")
    s.add_argument("--json", action="store_true", help="print one JSON object instead of "
                   "the table; default: the table")
    s.set_defaults(func=cmd_simulate)

    s = sub.add_parser("scenarios", help="list the bundled scenarios, or print one as TOML")
    ssub = s.add_subparsers(dest="scenarios_command", parser_class=_Parser, metavar="ACTION")
    ssub.add_parser("list", help="list the bundled scenarios (the default action)")
    sh = ssub.add_parser("show", help="print a bundled scenario's TOML (copy and edit it, then "
                         "pass the file's path as SCENARIO)")
    sh.add_argument("name", metavar="NAME", help="bundled scenario name (see `antiswing "
                    "scenarios`)")
    s.set_defaults(func=cmd_scenarios)

    d = sub.add_parser("design", help="controller design tools")
    dsub = d.add_subparsers(dest="design", parser_class=_Parser, metavar="TOOL")
    dsub.required = True
    lq = dsub.add_parser("lqr", help="LQR gains for the active controller (45)")
    lq.add_argument("scenario", help="bundled scenario name or path; its [model] is "
                    "linearised")
    lq.add_argument("--q", default="10,20,150,0", metavar="Q1,Q2,Q3,Q4",
                    help="diagonal of Q: weights of e_x, xdot, theta, thetadot in the cost "
                    "int(X'QX + R F^2) dt, SI units (N^2/m^2, N^2 s^2/m^2, N^2/rad^2, "
                    "N^2 s^2/rad^2 when R is 1); default: %(default)s (the paper's gains)")
    lq.add_argument("--r", default="0.15", metavar="R",
                    help="weight R of F^2 in the same cost (relative to Q); default: "
                    "%(default)s")
    lq.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE",
                    help="override a scenario value (TOML syntax; repeatable); default: none")
    lq.add_argument("--json", action="store_true", help="print one JSON object; default: "
                    "text")
    lq.set_defaults(func=cmd_design_lqr)

    r = sub.add_parser("reproduce", help="reproduce Table 1 and Figs. 2-7 of the paper")
    r.add_argument("--out", default="results/reproduce", metavar="DIR",
                   help="output folder (table, figures, index, trajectories); default: "
                   "%(default)s")
    r.add_argument("--mode", choices=["continuous", "sampled", "both"], default="both",
                   help="simulation mode of the runs; default: %(default)s")
    r.add_argument("--t-final", type=_positive_float("--t-final"), metavar="S",
                   help="simulated horizon [s]; default: each scenario's (15 s)")
    guard(r, guard_help="run the sampled runs with the rail guard (continuous mode has no "
          "digital loop to guard; docs/GUARD.md); it needs --guard-force-limit, since the "
          "paper's scenarios set no drive force limit, else refused; default: off",
          limit_default="none (the paper's scenarios have no drive force limit)")
    overwrite(r)
    r.set_defaults(func=cmd_reproduce)

    a = sub.add_parser("animate", help="animate trolley, rope and payload on the rail")
    a.add_argument("scenario", help="bundled scenario name or path to a TOML file")
    a.add_argument("--controllers", default="adaptive,active,smc", metavar="LIST",
                   help="comma-separated controllers, one crane each (adaptive, active, smc, "
                   "pd, a baseline, or your own FILE.py:Class / module:Class); default: "
                   "%(default)s")
    a.add_argument("--mode", choices=["sampled", "continuous"],
                   help="simulation mode; default: the scenario's simulation.mode")
    common(a)
    a.add_argument("--fps", type=_positive_float("--fps"), default=25.0, metavar="FPS",
                   help="frames per second of the animation [1/s] (simulated time runs in "
                   "real time); default: %(default)g")
    guard(a, "every controller")
    safety(a, "every controller")
    a.add_argument("--out", required=True, metavar="FILE.gif|FILE.mp4",
                   help="animation file (.mp4 needs ffmpeg: the [video] extra); required")
    overwrite(a, "an existing FILE")
    a.set_defaults(func=cmd_animate)

    c = sub.add_parser("campaign", help="paired Monte-Carlo robustness campaign")
    c.add_argument("scenario", nargs="?", help="bundled scenario name or path to a TOML file")
    c.add_argument("--n", type=int, required=True, metavar="N",
                   help="number of samples (plants), each run under every controller "
                   "(samples x controllers at most 1,000,000); required")
    c.add_argument("--controllers", default=None, metavar="LIST",
                   help="comma-separated controllers (adaptive, active, smc, pd, "
                   "lqr_scheduled, shaper, operator, mpc, nmpc, planner, cbf:X, or your own "
                   "law FILE.py:Class / module:Class / an installed name); default: "
                   "adaptive,active,smc (operator for a scenario whose controller.kind is "
                   "operator)")
    c.add_argument("--vary", nargs="+", action="extend", default=[],
                   metavar="SECTION.KEY=LO:HI",
                   help="varied scenario keys and their ranges, in the key's unit (e.g. "
                   "plant.payload_mass=0.5:3 [kg]; several after one --vary, or --vary "
                   "repeated; the scenario may follow the last range); default: none "
                   "(every sample the same plant)")
    c.add_argument("--sampler", choices=["lhs", "sobol"], default="lhs",
                   help="design of the samples in the --vary box: Latin hypercube or "
                   "scrambled Sobol; default: %(default)s")
    c.add_argument("--mode", choices=["sampled"], default=None,
                   help="simulation mode (only sampled runs in the batch kernel); default: "
                   "sampled")
    common(c, seed_help="campaign seed (the design and every sample's seed derive from it), "
           "integer >= 0; default: the scenario's simulation.seed")
    c.add_argument("--out", default="results/campaign", metavar="DIR",
                   help="output folder; the campaign runs in .DIR.antiswing-partial beside "
                   "it and is moved there when complete; default: %(default)s")
    c.add_argument("--resume", action="store_true", help="continue a killed campaign in "
                   "--out; default: off")
    overwrite(c, "an earlier campaign in DIR")
    c.add_argument("--dask", metavar="ADDRESS",
                   help="dask.distributed scheduler address, e.g. tcp://host:8786 (the "
                   "[campaign] extra; refused if it does not answer within 5 s); default: "
                   "run in this process")
    c.add_argument("--keep-worst", type=int, default=0, metavar="K",
                   help="keep trajectories of the K runs with the worst rail margin; "
                   "default: %(default)s")
    c.add_argument("--chunk", type=int, default=None, metavar="SAMPLES",
                   help="samples per checkpoint chunk; default: automatic (about 2.5e7 "
                   "controller periods per chunk, at most 5000 samples)")
    guard(c, "every sample")
    safety(c, "every controller")
    c.set_defaults(func=cmd_campaign)

    idn = sub.add_parser("identify", help="fit the crane's parameters to a logged move "
                         "(docs/IDENTIFY.md)")
    idn.add_argument("log", metavar="LOG.csv", help="the log: time [s], force or command "
                     "[N], x or x_measured [m], optionally theta or theta_measured [rad] "
                     "(a `simulate --out` CSV is accepted as it is)")
    idn.add_argument("--scenario", default="exp1", metavar="BASE", help="base scenario: the "
                     "initial guesses, g and eps (fixed), and the rest of identified.toml; "
                     "default: %(default)s")
    idn.add_argument("--out", required=True, metavar="DIR", help="folder for "
                     "identified.toml, identify.json and residuals.png (required)")
    idn.add_argument("--level", type=_level, default=0.95, help="confidence level of the "
                     "intervals, in (0, 1); default: %(default)s")
    idn.add_argument("--force-log", choices=("applied", "sampled"), default="applied",
                     help="with both command and force columns: the force is the one "
                     "applied over the interval after each row (applied, as simulate "
                     "writes it) or measured at each row's instant (sampled, a drive's "
                     "sensor: shows a delay's fraction of a row); default: %(default)s")
    idn.add_argument("--json", action="store_true", help="print identify.json instead of "
                     "the table; default: off")
    overwrite(idn, "an earlier identify output in DIR")
    idn.set_defaults(func=cmd_identify)

    st = sub.add_parser("study", help="studies built on paired campaigns")
    stsub = st.add_subparsers(dest="study", parser_class=_Parser, metavar="STUDY")
    stsub.required = True
    dg = stsub.add_parser("digital", help="where the rail guarantee breaks in a digital loop")
    dg.add_argument("scenario", help="bundled scenario name or path to a TOML file")
    dg.add_argument("--out", default="results/study-digital", metavar="DIR",
                    help="output folder; default: %(default)s")
    dg.add_argument("--n", type=int, default=200, metavar="N",
                    help="samples per configuration (level); default: %(default)s")
    dg.add_argument("--factors", metavar="LIST",
                    help="comma-separated subset of: rate, force_limit, encoder, delay, "
                    "jitter, friction; default: all of them")
    dg.add_argument("--controllers", default="adaptive,active,smc", metavar="LIST",
                    help="comma-separated controllers of every level's paired campaign "
                    "(built-in names or your own FILE.py:Class / module:Class); default: "
                    "%(default)s")
    guard(dg, guard_help="also run every level with the rail guard, both arms on the same "
          "drive; it needs a drive force limit: the scenario's [drive] force_limit or "
          "--guard-force-limit (used where a level sets none), else refused; default: off")
    common(dg, seed_help="campaign seed, the same for every level (paired levels), "
           "integer >= 0; default: 0")
    overwrite(dg, "an earlier study in DIR")
    dg.set_defaults(func=cmd_study)

    tu = sub.add_parser("tune", help="robust tuning of a controller's gains over a paired "
                        "campaign (CMA-ES; needs the [tune] extra)")
    tu.add_argument("scenario", help="bundled scenario name or path to a TOML file")
    tu.add_argument("--controller", required=True, metavar="NAME|FILE.py:Class",
                    help="the controller to tune (required): a built-in (adaptive, active, "
                    "smc, pd), a baseline, or your own (FILE.py:Class, package.module:Class)")
    tu.add_argument("--vary", nargs="+", action="extend", default=[],
                    metavar="SECTION.KEY=LO:HI",
                    help="ranges of the plants the gains must hold for (e.g. "
                    "plant.payload_mass=0.5:3 [kg]); default: none (one plant, noise seeds)")
    tu.add_argument("--n", type=int, default=64, metavar="N",
                    help="samples of the tuning design (common random numbers: every "
                    "candidate runs on the same plants and seeds); default: %(default)s")
    tu.add_argument("--budget", type=int, default=60, metavar="EVALS",
                    help="candidate evaluations (campaigns of N runs); default: %(default)s")
    tu.add_argument("--gains", metavar="LIST",
                    help="comma-separated gains to tune; default: every float gain with a "
                    "nonzero default")
    tu.add_argument("--max-swing-deg", type=_positive_float("--max-swing-deg"), metavar="DEG",
                    help="constraint on the campaign's peak swing [deg]; default: none")
    tu.add_argument("--max-force", type=_positive_float("--max-force"), metavar="N",
                    help="constraint on the campaign's peak applied force [N]; default: none "
                    "(the drive's own limit still applies)")
    tu.add_argument("--max-violation-rate", type=_positive_float("--max-violation-rate"),
                    metavar="P",
                    help="allow rail violations at a rate P in (0, 1), shown by the Wilson "
                    "95 %% upper bound over the tuning campaign (needs --n and --validation-n "
                    ">= 3.84 (1 - P) / P); default: no violation at all")
    tu.add_argument("--validation-n", type=int, default=200, metavar="N",
                    help="samples of the held-out validation campaign (fresh design and "
                    "seeds); default: %(default)s")
    tu.add_argument("--range", type=_positive_float("--range"), default=10.0, metavar="F",
                    help="search each gain within [g0/F, g0*F] (and its own bounds), F > 1; "
                    "default: %(default)g")
    tu.add_argument("--out", default="results/tune", metavar="DIR",
                    help="output folder; default: %(default)s")
    common(tu, seed_help="seed of the tuning design and of CMA-ES (validation: seed + 1), "
           "integer >= 0; default: 0")
    guard(tu, "every campaign")
    overwrite(tu, "an earlier tuning in DIR")
    tu.set_defaults(func=cmd_tune)

    b = sub.add_parser("benchmark", help="leaderboard: controllers x safety layers on "
                       "digital-loop levels (paired campaigns)")
    b.add_argument("scenario", help="bundled scenario name or path to a TOML file")
    b.add_argument("--n", type=int, default=None, metavar="N",
                   help="samples of the fast cells (compiled laws); default: 64 (16 with "
                   "--quick)")
    b.add_argument("--n-slow", type=int, default=None, metavar="N",
                   help="samples of the slow cells (Python controllers: mpc, "
                   "nmpc, planner, every cbf cell), the first of the same design; default: "
                   "min(N, 16) (4 with --quick)")
    b.add_argument("--levels", default=None, metavar="LIST",
                   help="comma-separated digital-loop levels: ideal, drive, slow "
                   "(docs/LEADERBOARD.md); default: all")
    b.add_argument("--controllers", default=None, metavar="LIST",
                   help="comma-separated controllers (built-ins, baselines, FILE.py:Class "
                   "/ module:Class); default: adaptive,active,smc,pd,shaper,mpc,nmpc,planner")
    b.add_argument("--safety", default=None, metavar="LIST",
                   help="comma-separated safety layers: none, guard, cbf; default: all")
    b.add_argument("--reference", default="adaptive/none", metavar="CONTROLLER/SAFETY",
                   help="cell of the paired differences; default: %(default)s")
    b.add_argument("--quick", action="store_true", help="small run: N 16, n-slow 4, "
                   "8 s horizon (unless given); default: off")
    common(b, seed_help="campaign seed of every cell (the pairing), integer >= 0; "
           "default: 0")
    b.add_argument("--out", default="results/benchmark", metavar="DIR",
                   help="output folder; default: %(default)s")
    overwrite(b, "an earlier benchmark in DIR")
    b.set_defaults(func=cmd_benchmark)
    return p


def _on_sigterm(signum, frame):
    # unwinds like Ctrl-C: the temporary output folders and files are removed on the way
    raise SystemExit(128 + signum)


def main(argv=None) -> int:
    import signal
    import threading

    parser = build_parser()
    previous = None
    if threading.current_thread() is threading.main_thread() \
            and signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        args = parser.parse_args(argv)
        return args.func(args)
    except InputError as exc:
        msg = str(exc).splitlines()[0] if str(exc) else "bad input"
        print(f"antiswing: error: {msg}" if not msg.startswith("antiswing") else
              f"{msg}", file=sys.stderr)
        return EXIT_INPUT
    except BrokenPipeError:
        return EXIT_OK
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
