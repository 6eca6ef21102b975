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


def overrides_from_args(args) -> dict:
    """Scenario overrides from ``--set``, ``--mode``, ``--t-final``, ``--seed``, ``--guard``."""
    from .scenario import parse_assignment

    out = {}
    for item in args.set or ():
        k, v = parse_assignment(item)
        out[k] = v
    if getattr(args, "mode", None):
        out["simulation.mode"] = args.mode
    if getattr(args, "t_final", None) is not None:
        out["simulation.t_final"] = args.t_final
    if getattr(args, "seed", None) is not None:
        out["simulation.seed"] = args.seed
    if getattr(args, "guard", False):
        out["guard.enabled"] = True
    return out


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


METRIC_UNITS = {
    "max_x": "m", "min_x": "m", "max_abs_x": "m", "upper_margin": "m", "lower_margin": "m",
    "violated": "", "time_outside": "s", "first_crossing_time": "s", "worst_excursion": "m",
    "crossing_speed": "m/s", "max_abs_theta_deg": "deg", "arrival_time": "s",
    "residual_swing_deg": "deg", "final_error": "m", "settling_time": "s",
    "max_abs_force": "N", "force_energy": "N^2 s",
}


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


def json_dumps(obj) -> str:
    """JSON with no NaN/Infinity (a missing quantity is null)."""
    return json.dumps(obj, allow_nan=False, indent=2)


def cmd_simulate(args) -> int:
    from .scenario import load_scenario

    scen = load_scenario(args.scenario, overrides_from_args(args))
    kind = args.controller or scen.controller.kind
    stage = None
    if args.out is not None:
        from .outdir import StagedDir, check_target

        stem = f"{scen.name}_{kind}_{scen.simulation.mode}"
        owned = {f"{stem}{s}": "file" for s in (".csv", ".png", ".json")}
        out = check_target(args.out, "--out", owned=owned, overwrite=args.overwrite)
        stage = StagedDir(out, "--out", owned=owned, overwrite=args.overwrite)
    with stage or _nothing():
        # trajectories are kept only when they are written (--json alone needs the metrics)
        result = scen.simulate(kind, record=stage is not None)
        summary = {"scenario": scen.name, **result.summary()}
        if stage is not None:
            from .io import atomic_write_text

            result.to_csv(stage.path / f"{stem}.csv")
            result.plot(stage.path / f"{stem}.png")
            atomic_write_text(stage.path / f"{stem}.json", json_dumps(summary) + "\n")
            stage.commit()
    if args.json:
        print(json_dumps(summary))
    else:
        print_metrics(summary, f"{scen.name} / {kind} / {result.mode}")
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
    from .scenario import bundled_scenarios

    for name, desc in bundled_scenarios().items():
        print(f"{name:12s} {desc}")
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
                         guard=args.guard, overwrite=args.overwrite)


def cmd_animate(args) -> int:
    from .animation import animate_cli

    return animate_cli(args)


def cmd_campaign(args) -> int:
    from .campaign import campaign_cli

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


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="antiswing", description="Anti-swing control of overhead cranes with a "
                "limited rail (Sun, Fang & Chen).")
    p.add_argument("--version", action="version", version=f"antiswing {__version__}")
    sub = p.add_subparsers(dest="command", parser_class=_Parser, metavar="COMMAND")
    sub.required = True

    def common(sp, seed=True):
        sp.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE",
                        help="override a scenario value (TOML syntax; repeatable)")
        sp.add_argument("--t-final", type=_positive_float("--t-final"), metavar="S")
        if seed:
            sp.add_argument("--seed", type=_seed, metavar="N")

    def overwrite(sp, what="the outputs of an earlier run in DIR"):
        sp.add_argument("--overwrite", action="store_true",
                        help=f"replace {what} (the files this command writes; other files "
                        "are never touched); without it such a target is refused")

    s = sub.add_parser("simulate", help="run one scenario and print its metrics")
    s.add_argument("scenario", help="bundled scenario name (see `antiswing scenarios`) or path")
    s.add_argument("--controller", choices=["adaptive", "active", "smc", "pd"])
    s.add_argument("--mode", choices=["sampled", "continuous"])
    common(s)
    s.add_argument("--guard", action="store_true",
                   help="enable the rail guard ([guard] in the scenario; sampled mode)")
    s.add_argument("--out", metavar="DIR", help="write a PNG, the CSV and a JSON summary "
                   "into DIR (created; default: write nothing)")
    overwrite(s, "earlier SCENARIO_CONTROLLER_MODE.{png,csv,json} files in DIR")
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.set_defaults(func=cmd_simulate)

    s = sub.add_parser("scenarios", help="list the bundled scenarios")
    s.set_defaults(func=cmd_scenarios)

    d = sub.add_parser("design", help="controller design tools")
    dsub = d.add_subparsers(dest="design", parser_class=_Parser, metavar="TOOL")
    dsub.required = True
    lq = dsub.add_parser("lqr", help="LQR gains for the active controller (45)")
    lq.add_argument("scenario")
    lq.add_argument("--q", default="10,20,150,0", help="diagonal of Q (4 weights)")
    lq.add_argument("--r", default="0.15", help="R")
    lq.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE")
    lq.add_argument("--json", action="store_true")
    lq.set_defaults(func=cmd_design_lqr)

    r = sub.add_parser("reproduce", help="reproduce Table 1 and Figs. 2-7 of the paper")
    r.add_argument("--out", default="results/reproduce", metavar="DIR",
                   help="output folder (default results/reproduce)")
    r.add_argument("--mode", choices=["continuous", "sampled", "both"], default="both")
    r.add_argument("--t-final", type=_positive_float("--t-final"), metavar="S")
    r.add_argument("--guard", action="store_true",
                   help="sampled runs with the rail guard (50 N drive limit where unset)")
    overwrite(r)
    r.set_defaults(func=cmd_reproduce)

    a = sub.add_parser("animate", help="animate trolley, rope and payload on the rail")
    a.add_argument("scenario")
    a.add_argument("--controllers", default="adaptive,active,smc")
    a.add_argument("--mode", choices=["sampled", "continuous"])
    common(a)
    a.add_argument("--fps", type=_positive_float("--fps"), default=25.0)
    a.add_argument("--out", required=True, metavar="FILE.gif|FILE.mp4")
    overwrite(a, "an existing FILE")
    a.set_defaults(func=cmd_animate)

    c = sub.add_parser("campaign", help="paired Monte-Carlo robustness campaign")
    c.add_argument("scenario", nargs="?", help="bundled scenario name or TOML path")
    c.add_argument("--n", type=int, required=True,
                   help="number of samples (samples x controllers at most 1,000,000)")
    c.add_argument("--controllers", default="adaptive,active,smc")
    c.add_argument("--vary", nargs="+", action="extend", default=[],
                   metavar="SECTION.KEY=LO:HI",
                   help="varied scenario keys and their ranges (several after one --vary, "
                   "or --vary repeated; the scenario may follow the last range)")
    c.add_argument("--sampler", choices=["lhs", "sobol"], default="lhs")
    c.add_argument("--mode", choices=["sampled"], default=None)
    common(c)
    c.add_argument("--out", default="results/campaign", metavar="DIR",
                   help="output folder (default results/campaign); the campaign runs in "
                   ".DIR.antiswing-partial beside it and is moved there when complete")
    c.add_argument("--resume", action="store_true", help="continue a killed campaign")
    overwrite(c, "an earlier campaign in DIR")
    c.add_argument("--dask", metavar="ADDRESS",
                   help="dask.distributed scheduler address, e.g. tcp://host:8786 (the "
                   "[campaign] extra; refused if it does not answer within 5 s)")
    c.add_argument("--keep-worst", type=int, default=0, metavar="K",
                   help="keep trajectories of the K runs with the worst rail margin")
    c.add_argument("--chunk", type=int, default=None, help="samples per checkpoint chunk")
    c.add_argument("--guard", action="store_true", help="run every sample with the rail guard")
    c.set_defaults(func=cmd_campaign)

    st = sub.add_parser("study", help="studies built on paired campaigns")
    stsub = st.add_subparsers(dest="study", parser_class=_Parser, metavar="STUDY")
    stsub.required = True
    dg = stsub.add_parser("digital", help="where the rail guarantee breaks in a digital loop")
    dg.add_argument("scenario")
    dg.add_argument("--out", default="results/study-digital", metavar="DIR",
                    help="output folder (default results/study-digital)")
    dg.add_argument("--n", type=int, default=200, help="samples per configuration")
    dg.add_argument("--factors", help="comma-separated subset of: rate, force_limit, encoder, "
                    "delay, jitter, friction")
    dg.add_argument("--guard", action="store_true", help="run every level with the rail guard")
    overwrite(dg, "an earlier study in DIR")
    common(dg)
    dg.set_defaults(func=cmd_study)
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
