"""Scenario overrides from parsed command-line arguments: shared by the CLI and by the
commands' own modules (animation, ...), which must not import from :mod:`antiswing.cli`."""

from __future__ import annotations


def overrides_from_args(args) -> dict:
    """Scenario overrides from ``--set``, ``--mode``, ``--t-final``, ``--seed``, ``--guard``
    and ``--guard-force-limit``."""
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
    # --guard [--guard-force-limit N]: the guard's one rule (antiswing.guard)
    from .guard import guard_overrides

    out.update(guard_overrides(bool(getattr(args, "guard", False)),
                               getattr(args, "guard_force_limit", None), out))
    return out
