"""The Python entry point of campaigns: :func:`run_campaign` (``asw.run_campaign(...)``).

(It is not called ``asw.campaign``: that name is the module :mod:`antiswing.campaign`,
which Python binds on the package as soon as it is imported.)

A thin layer over :mod:`antiswing.campaign` (:func:`~antiswing.campaign.build_spec` and
:func:`~antiswing.campaign.run_campaign`, the functions ``antiswing campaign`` calls): the
same validation, the same files, the same numbers; the result is a :class:`Campaign`
whose table converts to pandas.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import InputError, short_repr


@dataclass
class Campaign:
    """A finished campaign (returned by :func:`run_campaign`).

    Attributes
    ----------
    out : Path
        The campaign folder (``results.parquet``, ``summary.json``, ``summary.md``,
        figures; see :mod:`antiswing.campaign`).
    table : pyarrow.Table
        One row per (sample, controller): sample, controller, seed, the varied values,
        status, every metric and ``rail_margin`` [m].  ``table.to_pandas()`` or
        :meth:`to_pandas` give a DataFrame.
    summary : dict
        The statistics of ``summary.json`` (violation rate with its Wilson interval per
        controller, quantiles, paired differences, ...).
    spec : CampaignSpec
        The validated design (base scenario, ranges, sampler, seed, n).
    run : dict
        Wall times and hosts (``run.json``; not reproducible).
    worst : list of dict
        The ``keep_worst`` re-runs.
    """

    out: Path
    table: Any
    summary: dict
    spec: Any
    run: dict
    worst: list

    def to_pandas(self):
        """The results table as a :class:`pandas.DataFrame` (``df.attrs["units"]`` maps
        every metric and varied key to its unit, ``df.attrs["summary"]`` is
        :attr:`summary`)."""
        from .campaign import _units

        df = self.table.to_pandas()
        metric_units = _units()  # the campaign's own table of units (summary.md uses it)
        units = {}
        for name in df.columns:
            u = _key_unit(name) if "." in name else metric_units.get(name, "")
            if u:
                units[name] = u
        df.attrs.update({"units": units, "summary": self.summary,
                         "controllers": list(self.spec.controllers), "n": self.spec.n,
                         "seed": self.spec.seed})
        return df

    def violation_rate(self, controller: str) -> float:
        """Fraction of runs of ``controller`` that left the rail (``|x| >= chi``)."""
        try:
            return float(self.summary["controllers"][controller]["violation"]["rate"])
        except KeyError:
            raise InputError(f"controller {controller!r} is not in this campaign (ran: "
                             f"{', '.join(self.spec.controllers)})") from None


def _key_unit(key: str) -> str:
    """Unit of a dotted scenario key, the TOML key of a field with an alias (``rail.target``)
    included."""
    from pydantic import BaseModel

    from .campaign import key_unit
    from .scenario import Scenario

    cls, parts = Scenario, []
    for part in key.split("."):
        if not (isinstance(cls, type) and issubclass(cls, BaseModel)):
            return key_unit(key)
        name = next((n for n, f in cls.model_fields.items() if part in (n, f.alias)), part)
        parts.append(name)
        f = cls.model_fields.get(name)
        cls = f.annotation if f is not None else None
    return key_unit(".".join(parts))


def _vary_items(vary) -> list[str]:
    """``{"plant.payload_mass": (0.5, 3)}`` or ``["plant.payload_mass=0.5:3"]`` -> the
    ``--vary`` strings."""
    if vary is None:
        return []
    if isinstance(vary, str):
        return [vary]
    if isinstance(vary, dict):
        items = []
        for key, rng in vary.items():
            if not (isinstance(rng, (list, tuple)) and len(rng) == 2):
                raise InputError(f"run_campaign(vary={{{key!r}: {short_repr(rng)}}}): each range "
                                 "must be a pair (low, high)")
            lo, hi = rng
            for v in (lo, hi):
                if isinstance(v, bool) or not isinstance(v, (int, float)) \
                        or not math.isfinite(v):
                    raise InputError(f"run_campaign(vary={{{key!r}: {short_repr(rng)}}}): low "
                                     "and high must be finite numbers")
            items.append(f"{key}={float(lo)!r}:{float(hi)!r}")
        return items
    if isinstance(vary, (list, tuple)):
        return list(vary)
    raise InputError(f"campaign(vary={short_repr(vary)}): a dict {{key: (low, high)}} or a "
                     "list of 'section.key=LO:HI'")


def run_campaign(scenario, n: int, out, *, controllers=None, vary=None,
             sampler: str = "lhs", seed: int | None = None, overrides=None,
             t_final: float | None = None, resume: bool = False, dask: str | None = None,
             keep_worst: int = 0, chunk: int | None = None, progress: bool = False,
             figures: bool = True) -> Campaign:
    """Run a paired Monte-Carlo campaign: ``antiswing campaign`` from Python.

    Every controller runs on every sample of one space-filling design of the varied keys
    (same true plant, same noise stream), in the compiled batch loop; the folder ``out``
    receives the same files as the command line writes.

    Parameters
    ----------
    scenario : str or path
        Bundled scenario name (``"exp1"``) or TOML file.
    n : int
        Number of samples, >= 1.
    out : path-like
        Output folder.
    controllers : str or sequence of str, optional
        Controller kinds, each run on every sample; default the paper's three laws
        (``adaptive,active,smc``), or the operator mode for an operator scenario.
    vary : dict or sequence of str, optional
        ``{"plant.payload_mass": (0.5, 3.0)}`` or ``["plant.payload_mass=0.5:3"]``: the
        varied scenario keys and their ranges (any numeric key, e.g.
        ``initial.position``, ``rail.target``).
    sampler : {"lhs", "sobol"}
        Latin hypercube or scrambled Sobol design.
    seed : int, optional
        Campaign seed (default: the scenario's ``simulation.seed``).
    overrides : dict, optional
        Fixed dotted-key overrides, as ``--set``.
    t_final : float, optional
        Horizon [s].
    resume, dask, keep_worst, chunk, progress, figures
        As :func:`antiswing.campaign.run_campaign` (``progress`` is off by default here).

    Returns
    -------
    Campaign
        ``.table`` (pyarrow), ``.to_pandas()``, ``.summary``, ``.out``.

    Raises
    ------
    InputError
        A bad argument, key or range (one line, before anything is run).

    Examples
    --------
    >>> import antiswing as asw
    >>> c = asw.run_campaign("exp1", n=50, out="camp", controllers="adaptive,smc",
    ...                  vary={"plant.payload_mass": (0.5, 3.0)})
    >>> df = c.to_pandas()
    >>> df.groupby("controller")["final_error"].describe()
    """
    from .campaign import build_spec
    from .campaign import run_campaign as run_spec

    if overrides is not None and not isinstance(overrides, dict):
        raise InputError(f"run_campaign(overrides={short_repr(overrides)}): a dict of dotted "
                         "keys")
    spec = build_spec(scenario, n=n, controllers=controllers, vary=_vary_items(vary),
                      sampler=sampler, seed=seed, overrides=overrides, t_final=t_final)
    res = run_spec(spec, out, resume=resume, dask=dask, keep_worst=keep_worst,
                       chunk=chunk, progress=progress, figures=figures)
    return Campaign(out=Path(res.out), table=res.table, summary=res.summary, spec=spec,
                    run=res.run, worst=list(res.worst))
