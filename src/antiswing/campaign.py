"""Paired Monte-Carlo robustness campaigns (``antiswing campaign``).

A campaign draws one space-filling design of the varied scenario keys (Latin hypercube or
scrambled Sobol, seeded), gives sample ``i`` the integer seed
``SeedSequence(seed).spawn(N)[i].generate_state(1, uint64)[0] >> 1`` as its
``simulation.seed``, and runs *every* controller on *every* sample: the same true plant,
the same noise stream.  Differences between controllers are therefore paired.

Only the metric accumulator of a run is kept (:func:`antiswing.engine.run_packed`), so
memory grows with the number of runs, not with runs times the horizon; trajectories are
re-run for the ``--keep-worst`` rows only.

Layout of the output folder ``DIR``::

    manifest.json            the design (scenario, ranges, sampler, seed, N, chunking)
    chunks/chunk-00007.parquet
                             results of samples [7C, 8C), written atomically as they finish
    results.parquet, results.csv
                             one row per (sample, controller): sample, controller, seed,
                             the varied values, status, reason, instants, every metric
                             and rail_margin = min(upper_margin, lower_margin) [m]
    summary.json, summary.md statistics (violation rate with Wilson CI, quantiles, paired
                             differences with bootstrap CIs, McNemar counts, Spearman rho)
    figures/ecdf.png, figures/violation_map.png
    worst/<controller>/rank01-sample000123.{npz,csv,png}, worst/index.json
    run.json                 wall times, host names, throughput (not reproducible)

Everything except ``run.json`` (and the PNG files) is a function of the arguments: the
same seed gives byte-identical results and summary, whatever the chunking, the executor
(local or dask) or an interruption and ``--resume`` in between.

The controllers see the scenario's ``[model]``, never the varied true plant (unless a
``model.*`` key is varied too): the bundled scenarios state ``[model]`` explicitly, and
for a scenario that leaves a ``[model]`` key to default to the plant's value, the campaign
freezes it to the base scenario's resolved value before varying the plant.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import io
import itertools
import json
import math
import os
import re
import shlex
import shutil
import socket
import sys
import time
import uuid
import warnings
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InputError
from .io import atomic_write_bytes, atomic_write_text

#: Version tag of the output folder layout (checked by ``--resume``).
FORMAT = "antiswing-campaign/1"
#: Metrics of the ECDF figure and of the paired differences.
MAIN_METRICS = ("max_abs_theta_deg", "upper_margin", "settling_time", "final_error",
                "max_abs_force")
#: Derived column: the worst rail margin min(upper_margin, lower_margin) [m].
MARGIN = "rail_margin"
#: Auto chunk size aims at this many controller periods per chunk (~3 s of kernel).
TARGET_CHUNK_PERIODS = 2.5e7
#: Largest auto chunk [samples]; the auto size also keeps at least ~8 chunks.
MAX_AUTO_CHUNK = 5000
#: Corners of the varied box validated before running (all of them up to this many keys).
MAX_CORNER_KEYS = 10
#: SeedSequence spawn keys of the design and bootstrap streams (sample i uses key (i,)).
DESIGN_STREAM = 2**32 - 1
BOOTSTRAP_STREAM = 2**32 - 2


# ----------------------------------------------------------------------------- spec

@dataclass(frozen=True)
class VarySpec:
    """One varied scenario key and its range.

    Attributes
    ----------
    key : str
        Dotted scenario key (``plant.payload_mass``).
    low, high : float
        The range, in the key's unit; floats are drawn in [low, high), integer keys
        (those whose base value is an integer, e.g. ``simulation.substeps``) uniformly
        among low..high inclusive.
    integer : bool
        Whether the key takes integer values.
    """

    key: str
    low: float
    high: float
    integer: bool = False

    def to_json(self) -> dict:
        lo, hi = (int(self.low), int(self.high)) if self.integer else (self.low, self.high)
        return {"key": self.key, "low": lo, "high": hi, "integer": self.integer}


@dataclass(frozen=True)
class CampaignSpec:
    """Everything that determines a campaign's results.

    Build it with :func:`build_spec` (which validates it).

    Attributes
    ----------
    source : str
        Bundled scenario name or TOML path, as given.
    base : Scenario
        The base scenario: the source with the fixed overrides applied and ``[model]``
        frozen (see the module docstring).
    fixed : tuple of (str, value)
        The fixed overrides in the order applied (``--set``, ``--t-final``, ``--mode``,
        the frozen ``model.*`` keys): with ``--seed`` and the varied values they re-create
        a row with ``antiswing simulate``.
    controllers : tuple of str
        Controller names (their labels in every table), in report order.
    vary : tuple of VarySpec
    sampler : {"lhs", "sobol"}
    seed : int
        Campaign seed (design and per-sample seeds).
    n : int
        Number of samples.
    """

    source: str
    base: Any
    fixed: tuple
    controllers: tuple
    vary: tuple
    sampler: str
    seed: int
    n: int
    #: What each controller was given as (``--controllers``): a built-in name, or a
    #: reference to a user's compiled law (``FILE.py:Class`` with an absolute path,
    #: ``package.module:Class``, an entry-point name); empty means ``controllers``.
    refs: tuple = ()

    @property
    def controller_refs(self) -> tuple:
        """The reference of each controller, in the order of ``controllers``."""
        return self.refs or self.controllers

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(v.key for v in self.vary)

    @property
    def periods_per_run(self) -> int:
        """Control periods of one run of the base scenario."""
        return int(self.base.simulation.n_periods)

    def design_doc(self) -> dict:
        """JSON-ready description of the design (what ``--resume`` compares)."""
        return _jsonable({
            "scenario": self.base.to_dict(),
            "fixed": [[k, v] for k, v in self.fixed],
            "controllers": list(self.controllers),
            **({"controller_refs": list(self.refs)} if self.refs != self.controllers
               and self.refs else {}),
            "vary": [v.to_json() for v in self.vary],
            "sampler": self.sampler,
            "seed": self.seed,
            "n": self.n,
        })


def _jsonable(obj):
    """Normalise tuples to lists (a JSON round trip), so that docs compare equal."""
    return json.loads(json.dumps(obj, allow_nan=False))


def toml_literal(value) -> str:
    """``value`` in TOML value syntax, as ``--set`` parses it back exactly (floats by their
    shortest round-trip repr)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_literal(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {toml_literal(v)}" for k, v in value.items()) + "}"
    raise InputError(f"cannot express {value!r} as a TOML value")


def parse_vary_item(text: str) -> tuple[str, float, float]:
    """``section.key=LO:HI`` -> (key, LO, HI), with one-line errors."""
    from .scenario import split_assignment

    key, rng = split_assignment(text, "--vary", "SECTION.KEY=LO:HI")
    if rng.count(":") != 1:
        raise InputError(f"--vary {text!r}: the range must be LO:HI")
    lo_s, hi_s = rng.split(":")
    try:
        lo, hi = float(lo_s), float(hi_s)
    except ValueError:
        raise InputError(f"--vary {text!r}: LO and HI must be numbers") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise InputError(f"--vary {text!r}: LO and HI must be finite")
    if not lo < hi:
        raise InputError(f"--vary {text!r}: LO must be < HI")
    return key, lo, hi


def _parse_vary(items, base) -> tuple[VarySpec, ...]:
    from .scenario import get_dotted

    data = base.to_dict()
    out: list[VarySpec] = []
    for item in items:
        if isinstance(item, VarySpec):
            key, lo, hi = item.key, float(item.low), float(item.high)
            text = f"{key}={lo!r}:{hi!r}"
        else:
            text = str(item)
            key, lo, hi = parse_vary_item(text)
        if key == "simulation.seed":
            raise InputError(f"--vary {text}: simulation.seed is set per sample from --seed "
                             "and cannot be varied")
        if any(v.key == key for v in out):
            raise InputError(f"--vary {text}: {key} is varied twice")
        try:
            current = get_dotted(data, key)
        except (KeyError, TypeError):
            current = None
        if isinstance(current, bool) or not (current is None
                                             or isinstance(current, (int, float))):
            raise InputError(f"--vary {text}: only numeric keys can be varied ({key} is "
                             f"{current!r})")
        integer = isinstance(current, int)
        if integer and not (lo.is_integer() and hi.is_integer()):
            raise InputError(f"--vary {text}: {key} is an integer; LO and HI must be "
                             "integers")
        for v in (lo, hi):
            try:
                base.with_overrides({key: int(v) if integer else v})
            except InputError as exc:
                raise InputError(f"--vary {text}: {exc}") from None
        out.append(VarySpec(key, lo, hi, integer))
    keys = [v.key for v in out]
    if len(out) >= 2:
        if len(out) <= MAX_CORNER_KEYS:
            corners = itertools.product(*[(v.low, v.high) for v in out])
        else:
            corners = [tuple(v.low for v in out), tuple(v.high for v in out)]
        for corner in corners:
            ov = {v.key: (int(c) if v.integer else c) for v, c in zip(out, corner, strict=True)}
            try:
                base.with_overrides(ov)
            except InputError as exc:
                where = ", ".join(f"{k}={c:g}" for k, c in zip(keys, corner, strict=True))
                raise InputError(f"--vary: the corner {where} of the ranges is not a valid "
                                 f"scenario: {exc}") from None
    return tuple(out)


#: The controllers of a campaign that names none: the paper's three laws.
PAPER_CONTROLLERS = "adaptive,active,smc"


def default_controllers(scenario, overrides=None) -> str:
    """The controllers a campaign runs when none are named: the paper's three laws, or,
    for a scenario whose ``controller.kind`` is ``operator`` (a stick to follow, which the
    paper's laws ignore), the operator mode."""
    from .scenario import load_scenario

    kind = load_scenario(scenario, dict(overrides or {})).controller.kind
    return "operator" if kind == "operator" else PAPER_CONTROLLERS


#: The paired design's box of the studies and the leaderboard: payload mass and rope length.
PAIRED_BOX = ("plant.payload_mass=0.5:3", "plant.rope_length=0.4:1.5")
#: On the hoisting crane the rope at t = 0 is ``hoist.initial_length``; the box varies where
#: the hoist takes the rope, ``hoist.target_length``, over the hoist's range less this
#: margin [m] at each end (the position loop's overshoot stays inside it).
HOIST_BOX_MARGIN = 0.05


def paired_box(base) -> tuple[str, ...]:
    """The varied box of a study or leaderboard on the scenario ``base``: :data:`PAIRED_BOX`
    on the fixed rope; on the hoisting crane the payload mass and ``hoist.target_length``
    over ``[min_length + margin, max_length - margin]`` (so the rope is lowered or lifted
    by a sample's amount during the move; ``plant.rope_length`` is not l(0) there)."""
    if not base.has_hoist:
        return PAIRED_BOX
    h = base.hoist
    lo, hi = h.min_length + HOIST_BOX_MARGIN, h.max_length - HOIST_BOX_MARGIN
    if not lo < hi:  # a hoist range narrower than the margins: the whole range
        lo, hi = h.min_length, h.max_length
    return (PAIRED_BOX[0], f"hoist.target_length={lo:g}:{hi:g}")


def build_spec(scenario, n: int, controllers=None, vary=(),
               sampler: str = "lhs", seed: int | None = None, overrides=None,
               t_final: float | None = None, mode: str | None = None) -> CampaignSpec:
    """Validate a campaign's arguments into a :class:`CampaignSpec`.

    Parameters
    ----------
    scenario : str or path
        Bundled scenario name or TOML file.
    n : int
        Number of samples, >= 1.
    controllers : str or sequence of str, optional
        Controller kinds (comma-separated or a sequence), each run on every sample;
        default :func:`default_controllers` (the paper's three laws, or the operator mode
        for an operator scenario).
    vary : sequence of str or VarySpec
        ``"section.key=LO:HI"`` items.
    sampler : {"lhs", "sobol"}
        Latin hypercube or scrambled Sobol design.
    seed : int, optional
        Campaign seed, 0 <= seed < 2**63; default the scenario's ``simulation.seed``.
    overrides : dict, optional
        Fixed dotted-key overrides (``--set``).
    t_final : float, optional
        Horizon [s] (``simulation.t_final``).
    mode : {"sampled"}, optional
        Campaigns run the compiled sampled loop; a continuous scenario needs
        ``mode="sampled"``.

    Raises
    ------
    InputError
        A bad key, value, range or argument (one line).
    """
    from .controllers import CONTROLLERS
    from .scenario import load_scenario

    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise InputError(f"--n = {n!r}: must be an integer >= 1")
    if controllers is None:
        controllers = default_controllers(scenario, overrides)
    names = [c.strip() for c in controllers.split(",")] if isinstance(controllers, str) \
        else [str(c).strip() for c in controllers]
    if not names or any(not c for c in names):
        raise InputError(f"--controllers = {controllers!r}: a comma-separated list of "
                         f"{', '.join(CONTROLLERS)}")
    labels, refs = [], []
    for c in names:
        label, ref = _campaign_controller(c)
        labels.append(label)
        refs.append(ref)
    if len(set(labels)) != len(labels):
        raise InputError(f"--controllers = {controllers!r}: a controller is listed twice")
    names = labels
    if n * len(names) > MAX_RUNS:
        raise InputError(f"--n = {n}: {n * len(names):,} runs ({n} samples x {len(names)} "
                         f"controllers) exceed the limit of {MAX_RUNS:,} runs per campaign "
                         "(its results table is assembled in memory); run several campaigns "
                         f"of at most {MAX_RUNS // len(names):,} samples with different "
                         "--seed, or fewer --controllers")
    if sampler not in ("lhs", "sobol"):
        raise InputError(f"--sampler = {sampler!r}: must be lhs or sobol")
    if seed is not None and not (isinstance(seed, (int, np.integer)) and 0 <= seed < 2**63):
        raise InputError(f"--seed = {seed!r}: must be an integer in [0, 2**63)")
    fixed = dict(overrides or {})
    if t_final is not None:
        fixed["simulation.t_final"] = float(t_final)
    if mode is not None:
        fixed["simulation.mode"] = mode
    # a guarded campaign that varies a force limit needs none of its own: every sample sets
    # it, and the base stands in with the range's low end (the guard's rule needs a bound)
    probe = dict(fixed)
    if fixed.get("guard.enabled") is True:
        for item in vary:
            key, lo = ((item.key, float(item.low)) if isinstance(item, VarySpec)
                       else parse_vary_item(str(item))[:2])
            if key in ("drive.force_limit", "guard.force_limit") and key not in fixed:
                probe[key] = lo
    base = load_scenario(scenario, probe)
    if base.simulation.mode != "sampled":
        raise InputError(f"scenario '{base.name}' has simulation.mode = "
                         f"'{base.simulation.mode}': campaigns run the compiled sampled loop "
                         "(pass --mode sampled)")
    vary_specs = _parse_vary(vary, base)
    varied = {v.key for v in vary_specs}
    for key in fixed:
        if key in varied:
            raise InputError(f"--vary {key}: the key is also fixed by --set/--t-final/--mode"
                             "/--guard-force-limit; drop one of them")
    # freeze the nominal model: a [model] key left to default would follow the varied plant
    model = base.model_params.model_dump()
    freeze = {f"model.{k}": v for k, v in model.items()
              if getattr(base.model, k, None) is None and f"model.{k}" not in varied}
    if freeze:
        base = base.with_overrides(freeze)
        fixed.update(freeze)
    if seed is None:
        seed = int(base.simulation.seed)
    return CampaignSpec(source=str(scenario), base=base, fixed=tuple(fixed.items()),
                        controllers=tuple(names), vary=vary_specs, sampler=sampler,
                        seed=int(seed), n=int(n),
                        refs=tuple(refs) if tuple(refs) != tuple(names) else ())


def _campaign_controller(ref: str) -> tuple[str, str]:
    """(label, reference) of one ``--controllers`` entry: a built-in is its own name; a
    user's law is labelled by its ``name`` and referenced so that a worker process (or
    ``--resume`` from another folder) finds it again (file paths made absolute)."""
    from pathlib import Path

    from .controllers import CONTROLLERS
    from .laws import resolve_controller

    if ref in CONTROLLERS or ref in ("open-loop", "operator", "shaper", "mpc", "nmpc",
                                     "planner"):
        return ref, ref
    if ref.startswith("cbf:"):  # X behind the CBF rail filter (Scenario.make_controller)
        label, inner = _campaign_controller(ref[4:])
        return f"{label}+cbf", f"cbf:{inner}"
    cls = resolve_controller(ref)
    target, sep, attr = ref.rpartition(":")
    if sep and target.endswith(".py"):
        ref = f"{Path(target).resolve()}:{attr}"
    return cls.name, ref


# ----------------------------------------------------------------------------- design

@dataclass(frozen=True)
class Design:
    """The samples of a campaign.

    Attributes
    ----------
    keys : tuple of str
        Varied keys (columns of ``values``).
    integer : tuple of bool
        Which keys take integer values.
    values : ndarray, shape (n, d)
        Varied values of each sample (float64; integral for integer keys).
    seeds : ndarray of int64, shape (n,)
        ``simulation.seed`` of each sample, in [0, 2**63).
    """

    keys: tuple
    integer: tuple
    values: np.ndarray
    seeds: np.ndarray

    @property
    def n(self) -> int:
        return int(self.seeds.shape[0])

    def overrides(self, i: int) -> dict:
        """Dotted-key overrides of sample ``i`` (varied values and ``simulation.seed``)."""
        return sample_overrides(self.keys, self.integer, self.values[i], self.seeds[i])

    @property
    def sha256(self) -> str:
        """Digest of the keys, values and seeds (tags every chunk of the campaign)."""
        h = hashlib.sha256()
        h.update(json.dumps([list(self.keys), list(self.integer)]).encode())
        h.update(np.ascontiguousarray(self.values, dtype="<f8").tobytes())
        h.update(np.ascontiguousarray(self.seeds, dtype="<i8").tobytes())
        return h.hexdigest()


def sample_overrides(keys, integer, values, seed) -> dict:
    """Overrides of one sample: ``{key: value, ..., "simulation.seed": seed}``."""
    ov = {k: (int(v) if ig else float(v)) for k, ig, v in zip(keys, integer, values,
                                                               strict=True)}
    ov["simulation.seed"] = int(seed)
    return ov


def sample_seeds(seed: int, n: int) -> np.ndarray:
    """Seeds of samples 0..n-1: ``SeedSequence(seed).spawn(n)[i]``'s first 64-bit word
    shifted right by one (so each is < 2**63), as int64.  Sample i's seed does not depend
    on n."""
    # SeedSequence(seed).spawn(n)[i] is SeedSequence(seed, spawn_key=(i,)): built one at a
    # time so that no list of n SeedSequence objects is held
    out = np.empty(n, dtype=np.int64)
    for i in range(n):
        word = np.random.SeedSequence(seed, spawn_key=(i,)).generate_state(1, np.uint64)[0]
        out[i] = int(word >> np.uint64(1))
    return out


def unit_design(d: int, n: int, sampler: str, seed: int) -> np.ndarray:
    """``n`` points of a ``d``-dimensional design in [0, 1)^d.

    ``lhs``: Latin hypercube, the points of :class:`scipy.stats.qmc.LatinHypercube`
    (each of the n strata of every coordinate holds exactly one point; written out in
    :func:`latin_hypercube`, so that a campaign does not import :mod:`scipy.stats`);
    ``sobol``: scrambled :class:`~scipy.stats.qmc.Sobol` (balanced when n is a power of 2;
    other n are allowed, the first n points of the sequence).  Seeded from ``seed`` by a
    stream independent of the per-sample seeds.
    """
    if d == 0:
        return np.zeros((n, 0))
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(DESIGN_STREAM,)))
    if sampler == "lhs":
        return latin_hypercube(d, n, rng)
    from scipy.stats import qmc

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*balance properties.*")
        return qmc.Sobol(d=d, scramble=True, rng=rng).random(n)


def latin_hypercube(d: int, n: int, rng: np.random.Generator) -> np.ndarray:
    """``scipy.stats.qmc.LatinHypercube(d=d, rng=rng).random(n)`` (scipy 1.17, strength 1,
    scrambled, no optimisation), bit for bit (pinned by ``tests/test_stats.py``): the
    engine draws from a child of ``rng``'s seed sequence, point i of coordinate j is
    ``(perm_j[i] - u_ij) / n`` with ``perm_j`` a shuffle of 1..n and ``u`` uniform."""
    bg = rng.bit_generator
    child = np.random.Generator(type(bg)(bg.seed_seq.spawn(1)[0]))
    u = child.uniform(size=(n, d))
    perms = np.tile(np.arange(1, n + 1), (d, 1))
    for i in range(d):
        child.shuffle(perms[i, :])
    return (perms.T - u) / n


def make_design(spec: CampaignSpec) -> Design:
    """The design of ``spec``: a function of its ranges, sampler, seed and n only."""
    u = unit_design(len(spec.vary), spec.n, spec.sampler, spec.seed)
    values = np.empty_like(u)
    for j, v in enumerate(spec.vary):
        if v.integer:
            width = v.high - v.low + 1.0
            values[:, j] = np.minimum(v.low + np.floor(u[:, j] * width), v.high)
        else:
            values[:, j] = v.low + u[:, j] * (v.high - v.low)
    return Design(keys=spec.keys, integer=tuple(v.integer for v in spec.vary),
                  values=values, seeds=sample_seeds(spec.seed, spec.n))


def sample_scenario(base, design: Design, i: int):
    """Validated scenario of sample ``i`` (``base.with_overrides`` of its overrides)."""
    return _Overrider(base)(i, design.overrides(i))


def auto_chunk(n: int, n_controllers: int, periods: int) -> int:
    """Default samples per chunk: ~:data:`TARGET_CHUNK_PERIODS` periods, at most
    :data:`MAX_AUTO_CHUNK` samples, at least 8 chunks when n allows."""
    c = math.ceil(TARGET_CHUNK_PERIODS / max(1, n_controllers * periods))
    return int(max(1, min(c, MAX_AUTO_CHUNK, math.ceil(n / 8))))


# ----------------------------------------------------------------------------- execution

@dataclass(frozen=True)
class ChunkTask:
    """One chunk: samples ``first .. first + len(seeds) - 1`` under every controller.

    Picklable (sent to dask workers as is); :func:`execute_chunk` runs it.
    """

    index: int
    first: int
    base: Any
    controllers: tuple
    keys: tuple
    integer: tuple
    values: np.ndarray
    seeds: np.ndarray

    @property
    def size(self) -> int:
        return int(self.seeds.shape[0])


class _Overrider:
    """``base.with_overrides(ov)`` for many ``ov``, with ``base.to_dict()`` computed once.

    ``Scenario.with_overrides`` is ``to_dict``, ``set_dotted`` and ``scenario_from_dict``;
    ``to_dict`` (a full model dump) is most of its cost and the same for every sample, so
    it is done once here and each sample copies only the tables along its dotted keys
    (the keys were checked against the base by :func:`build_spec`).  The validated result
    is the same scenario.
    """

    def __init__(self, base) -> None:
        self.data = base.to_dict()

    def __call__(self, i: int, ov: dict):
        from .scenario import scenario_from_dict

        data = dict(self.data)
        for key, value in ov.items():
            parts = key.split(".")
            node = data
            for part in parts[:-1]:
                child = node.get(part)
                node[part] = child = dict(child) if isinstance(child, dict) else {}
                node = child
            node[parts[-1]] = value
        try:
            return scenario_from_dict(data)
        except InputError as exc:
            where = ", ".join(f"{k}={v}" for k, v in ov.items() if k != "simulation.seed")
            raise InputError(f"sample {i} ({where}): {exc}") from None


def pack_chunk(task: ChunkTask) -> list:
    """PackedRuns of a chunk, sample-major and controller-minor.

    Each sample's scenario is validated once (the base with the sample's overrides, as
    ``Scenario.with_overrides`` gives it) and packed per controller by
    ``Scenario.packed``, the same packing ``antiswing simulate`` uses (plant, rail,
    disturbances, drive, sensors, timing, guard, seed), so a row re-runs alone bit for
    bit.
    """
    scenario_of = _Overrider(task.base)
    python = _python_refs(task.controllers)
    if not task.keys and not python and not task.base.has_hoist:
        # nothing varied: the samples differ only in simulation.seed, which enters a packed
        # run only as its PRNG state (engine.pack_run: rng_state(settings.seed)), so one
        # validated scenario and one packing per controller stand for every sample and
        # each sample gets its seed's state: the same PackedRuns as packing each sample
        # (pinned by tests/test_campaign.py) without ~1.5 ms of pydantic validation and
        # packing per sample on the hot path
        from .rng import rng_state

        scen = scenario_of(task.first, sample_overrides((), (), (), task.seeds[0]))
        templates = [scen.packed(kind) for kind in task.controllers]
        # the state is drawn once per sample; each run gets its own copy (a kernel may
        # advance a run's state in place)
        return [dataclasses.replace(t, rng=st.copy())
                for st in (rng_state(int(seed)) for seed in task.seeds) for t in templates]
    runs = []
    for j in range(task.size):
        ov = sample_overrides(task.keys, task.integer, task.values[j], task.seeds[j])
        scen = scenario_of(task.first + j, ov)
        for kind in task.controllers:
            if kind in python:
                runs.append(PythonRun(scen, kind))
            elif scen.has_hoist:  # the hoisting crane's batch path (antiswing.hoist_run)
                from .hoist_run import pack_hoist_sample

                runs.append(pack_hoist_sample(scen, scen.make_controller(kind)))
            else:
                runs.append(scen.packed(kind))
    return runs


@dataclass(frozen=True)
class PythonRun:
    """One run of a Python controller (no compiled law): the sample's scenario and the
    controller's reference; run by :func:`antiswing.engine.simulate`'s Python loop, in a
    worker process, with the same scenario (and seed) as the compiled runs beside it."""

    scenario: Any
    ref: str


def _python_refs(refs) -> frozenset:
    """The references among ``refs`` that name Python (not compiled) controllers."""
    from .controllers import CONTROLLERS
    from .laws import resolve_controller

    # the baselines of docs/BASELINES.md that are Python controllers the scenario builds
    # (the shaper is a compiled law: it runs in the batch kernel)
    return frozenset(r for r in refs if r in ("mpc", "nmpc", "planner")
                     or r.startswith("cbf:") or (  # the CBF filter is a Python controller
        r not in CONTROLLERS and r not in ("open-loop", "operator", "shaper")
        and not resolve_controller(r).is_compiled()))


def python_run(run: PythonRun):
    """(accumulator, (status, reason, instants)) of a :class:`PythonRun` (metrics only):
    the same accumulator and codes as a compiled run's row."""
    from .engine import STATUS_NAMES

    scen = run.scenario
    r = scen.simulate(controller=scen.make_controller(run.ref), record=False)
    return (r.info["accumulator"],
            (STATUS_NAMES.index(r.status), r.info["reason"], r.info["instants"]))


#: Run the ideal compiled runs of campaigns in the lane kernel (:func:`antiswing.lanes.
#: run_packed_lanes`): faster, and its rows agree with the scalar kernel's to the bound of
#: tests/test_lanes.py instead of bit for bit.  Off unless ``ANTISWING_LANES=1``.
LANE_KERNEL = os.environ.get("ANTISWING_LANES") == "1"


def run_mixed(runs: list, pool=None) -> tuple[np.ndarray, np.ndarray]:
    """:func:`antiswing.engine.run_packed` over the compiled runs of ``runs``,
    :func:`antiswing.hoist_run.run_hoist_packed` over its hoisting runs and
    :func:`python_run` over its :class:`PythonRun` (in ``pool``, an executor, when given),
    assembled in the order of ``runs``."""
    from .engine import run_packed
    from .hoist_run import HoistPacked, run_hoist_packed
    from .metrics import N_METRICS

    if LANE_KERNEL:
        from .lanes import run_packed_lanes as run_packed
    hoisting = [i for i, r in enumerate(runs) if isinstance(r, HoistPacked)]
    compiled = [i for i, r in enumerate(runs)
                if not isinstance(r, (PythonRun, HoistPacked))]
    python = [i for i, r in enumerate(runs) if isinstance(r, PythonRun)]
    if not python and not hoisting:
        return run_packed(runs)
    ACC = np.zeros((len(runs), N_METRICS))
    STATUS = np.zeros((len(runs), 3), dtype=np.int64)
    for idx, runner in ((compiled, run_packed), (hoisting, run_hoist_packed)):
        if idx:
            acc, st = runner([runs[i] for i in idx])
            ACC[idx] = acc
            STATUS[idx] = st
    items = [runs[i] for i in python]
    results = pool.map(python_run, items) if pool is not None else map(python_run, items)
    for i, (acc, st) in zip(python, results, strict=True):
        ACC[i] = acc
        STATUS[i] = st
    return ACC, STATUS


def _python_pool(refs):
    """Worker processes for the Python controllers of a campaign (None if it has none)."""
    if not _python_refs(refs):
        return None
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
    return ProcessPoolExecutor(max_workers=os.cpu_count() or 1,
                               mp_context=multiprocessing.get_context(method))


def execute_chunk(task: ChunkTask) -> dict:
    """Pack and run one chunk (metrics only); the function dask workers run.

    Returns
    -------
    dict
        ``index``; ``acc`` (rows, N_METRICS) accumulators and ``status`` (rows, 3) int64
        from :func:`antiswing.engine.run_packed`, rows sample-major; ``pack_s`` and
        ``run_s`` [s] wall times; ``host``.
    """
    t0 = time.perf_counter()
    runs = pack_chunk(task)
    t1 = time.perf_counter()
    acc, status = run_mixed(runs)  # Python controllers run inline on the worker
    t2 = time.perf_counter()
    return {"index": task.index, "acc": acc, "status": status, "pack_s": t1 - t0,
            "run_s": t2 - t1, "host": socket.gethostname()}


def _tasks(spec: CampaignSpec, design: Design, chunk: int, indices) -> list[ChunkTask]:
    out = []
    for c in indices:
        lo, hi = c * chunk, min((c + 1) * chunk, spec.n)
        out.append(ChunkTask(index=c, first=lo, base=spec.base,
                             controllers=spec.controller_refs, keys=design.keys,
                             integer=design.integer, values=design.values[lo:hi].copy(),
                             seeds=design.seeds[lo:hi].copy()))
    return out


def _run_local(tasks, on_result) -> None:
    """Run chunks in this process: the next chunk is packed in a thread while the compiled
    kernel (which releases the GIL and uses every core) runs the current one; the runs of
    Python controllers go to worker processes (one per core)."""

    def pack(task):
        t0 = time.perf_counter()
        runs = pack_chunk(task)
        return runs, time.perf_counter() - t0

    host = socket.gethostname()
    workers = _python_pool(tasks[0].controllers) if tasks else None
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="antiswing-pack") as pool, \
            (workers or contextlib.nullcontext()):
        pending = pool.submit(pack, tasks[0]) if tasks else None
        for j, task in enumerate(tasks):
            runs, pack_s = pending.result()
            pending = pool.submit(pack, tasks[j + 1]) if j + 1 < len(tasks) else None
            t0 = time.perf_counter()
            acc, status = run_mixed(runs, workers)
            run_s = time.perf_counter() - t0
            del runs
            on_result(task, {"index": task.index, "acc": acc, "status": status,
                             "pack_s": pack_s, "run_s": run_s, "host": host})


def _connect(address: str):
    """A dask.distributed client of the scheduler at ``address`` (InputError if none)."""
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - optional extra
        raise InputError(f"--dask = {address[:80]!r}: needs dask.distributed, which is not "
                         "installed (pip install 'antiswing[campaign]')") from None
    import asyncio

    from distributed.comm import connect

    # a bare handshake first: a Client that fails to connect blocks for twice its timeout
    # more when it is garbage-collected, and prints a traceback
    async def probe():
        comm = await connect(address, timeout=DASK_TIMEOUT)
        await comm.close()

    def fail(exc):
        msg = (str(exc).splitlines() or [type(exc).__name__])[0][:120]
        if isinstance(exc, (OSError, TimeoutError)):
            return InputError(f"--dask = {address[:80]!r}: cannot connect to a dask "
                              f"scheduler within {DASK_TIMEOUT:g} s ({msg})")
        return InputError(f"--dask = {address[:80]!r}: not a usable scheduler address ({msg})")

    try:
        asyncio.run(probe())
    except Exception as exc:  # noqa: BLE001 - a bad scheme, a refused or a silent address
        raise fail(exc) from None
    try:
        return Client(address, timeout=f"{DASK_TIMEOUT:g}s", set_as_default=False)
    except Exception as exc:  # noqa: BLE001 - something answered that is not a scheduler
        raise fail(exc) from None


def _run_dask(client, tasks, on_result) -> None:
    """Send chunks to the scheduler of ``client`` (closed at the end); results come back
    (small arrays) in completion order and are written here."""
    from distributed import as_completed

    by_index = {t.index: t for t in tasks}
    tag = uuid.uuid4().hex[:8]
    try:
        futures = [client.submit(execute_chunk, t, key=f"antiswing-chunk-{tag}-{t.index:05d}",
                                 pure=False) for t in tasks]
        for fut in as_completed(futures, loop=client.loop):
            res = fut.result()
            fut.release()
            on_result(by_index[res["index"]], res)
    finally:
        client.close()


# ----------------------------------------------------------------------------- tables

#: Arrow types of the metrics that are not floats (null when a run has no such quantity).
#: Any other metric is float64, unless its values are bool or str (then the type comes
#: from the values, see :func:`_unify`).
METRIC_TYPE_HINTS = {"violated": "bool", "guard_interventions": "int64",
                     "limit_cut_count": "int64", "guard_assumptions_ok": "bool",
                     "guard_violations": "string"}


def metric_keys() -> tuple[str, ...]:
    """The keys of :func:`antiswing.metrics.summarize`, in its order."""
    from .metrics import N_METRICS, summarize

    return tuple(summarize(np.zeros(N_METRICS)))


def _metric_array(name: str, values: list):
    """Arrow array of one metric column."""
    import pyarrow as pa

    hint = METRIC_TYPE_HINTS.get(name)
    if hint is not None:
        return _arrow_array(values, pa.type_for_alias(hint))
    kinds = {type(v) for v in values if v is not None}
    if kinds <= {float, int}:
        return _arrow_array(values, pa.float64())
    return pa.array(values)  # a metric this module does not know: typed by its values


def _unify(parts: list) -> list:
    """Give every chunk table the same schema: a column that is all null in some chunks
    and typed by its values in others (an unknown non-float metric) takes the type of
    the latter; chunks that still disagree get that column as strings."""
    import pyarrow as pa
    import pyarrow.compute as pc

    if all(p.schema == parts[0].schema for p in parts):
        return parts
    target = {}
    for name in parts[0].column_names:
        types = {p.schema.field(name).type for p in parts
                 if p.column(name).null_count < p.num_rows}
        target[name] = types.pop() if len(types) == 1 else (
            parts[0].schema.field(name).type if not types else pa.string())
    out = []
    for p in parts:
        cols = []
        for name in p.column_names:
            col, t = p.column(name), target[name]
            if col.type != t:
                col = pa.nulls(p.num_rows, t) if col.null_count == p.num_rows \
                    else pc.cast(col, t)
            cols.append(col)
        out.append(pa.Table.from_arrays(cols, names=p.column_names))
    return out


def chunk_table(spec: CampaignSpec, task: ChunkTask, acc: np.ndarray, status: np.ndarray):
    """Arrow table of one chunk from its accumulators and status rows.

    Columns: ``sample``, ``controller``, ``seed``, the varied keys, ``status``,
    ``reason``, ``instants``, every metric of :func:`antiswing.metrics.summarize` and
    ``rail_margin``.
    """
    import pyarrow as pa

    from .engine import STATUS_NAMES
    from .metrics import summarize

    nc = len(spec.controllers)
    rows = task.size * nc
    if acc.shape[0] != rows or status.shape[0] != rows:
        raise RuntimeError(f"chunk {task.index}: expected {rows} rows, got {acc.shape[0]}")
    cols: dict[str, Any] = {
        "sample": np.repeat(np.arange(task.first, task.first + task.size, dtype=np.int64), nc),
        "controller": list(spec.controllers) * task.size,
        "seed": np.repeat(task.seeds.astype(np.int64), nc),
    }
    for j, v in enumerate(spec.vary):
        col = np.repeat(task.values[:, j], nc)
        cols[v.key] = col.astype(np.int64) if v.integer else col
    cols["status"] = [STATUS_NAMES[int(s)] for s in status[:, 0]]
    cols["reason"] = status[:, 1].astype(np.int64)
    cols["instants"] = status[:, 2].astype(np.int64)
    metrics = [summarize(a) for a in acc]
    fixed = {"sample": pa.int64(), "controller": pa.string(), "seed": pa.int64(),
             **{v.key: pa.int64() if v.integer else pa.float64() for v in spec.vary},
             "status": pa.string(), "reason": pa.int64(), "instants": pa.int64()}
    arrays = {k: _arrow_array(cols[k], t) for k, t in fixed.items()}
    for k in metric_keys():
        arrays[k] = _metric_array(k, [m[k] for m in metrics])
    arrays[MARGIN] = _arrow_array([None if (m["upper_margin"] is None or m["lower_margin"] is None)
                               else min(m["upper_margin"], m["lower_margin"])
                               for m in metrics], pa.float64())
    return pa.Table.from_arrays(list(arrays.values()), names=list(arrays))


def _arrow_array(values, type_):
    """``pa.array(values, type=type_)``, built from numpy buffers where it can be.

    ``pa.array`` imports pandas (0.3-0.7 s) the first time it is called, whatever it is
    given, to ask whether the input is a pandas object; so the columns of a campaign's
    table (int64 and float64 numpy arrays, and lists of float, int, bool or str with
    None for a missing value) are assembled here as Arrow arrays over buffers of the
    same values and validity bits.  Anything else goes to ``pa.array``.
    """
    import pyarrow as pa

    n = len(values)
    if isinstance(values, np.ndarray):
        dtype = {pa.int64(): np.int64, pa.float64(): np.float64}.get(type_)
        if dtype is None or values.dtype != dtype or values.ndim != 1:
            return pa.array(values, type=type_)
        a = np.ascontiguousarray(values)  # NaN stays a value, as in pa.array
        return pa.Array.from_buffers(type_, n, [None, pa.py_buffer(a)], null_count=0)
    valid = np.fromiter((v is not None for v in values), dtype=bool, count=n)
    present = [v for v in values if v is not None]
    kinds = {type(v) for v in present}
    nulls = n - len(present)
    bits = None if nulls == 0 else pa.py_buffer(np.packbits(valid, bitorder="little"))
    if type_ == pa.float64() and kinds <= {float}:
        data = np.zeros(n)
        data[valid] = present
        return pa.Array.from_buffers(type_, n, [bits, pa.py_buffer(data)], null_count=nulls)
    if type_ == pa.int64() and kinds <= {int} and all(-2**63 <= v < 2**63 for v in present):
        data = np.zeros(n, dtype=np.int64)
        data[valid] = present
        return pa.Array.from_buffers(type_, n, [bits, pa.py_buffer(data)], null_count=nulls)
    if type_ == pa.bool_() and kinds <= {bool}:
        data = np.zeros(n, dtype=bool)
        data[valid] = present
        return pa.Array.from_buffers(type_, n, [bits, pa.py_buffer(
            np.packbits(data, bitorder="little"))], null_count=nulls)
    if type_ == pa.string() and kinds <= {str}:
        enc = [v.encode("utf-8") for v in present]
        lengths = np.zeros(n, dtype=np.int64)
        lengths[valid] = [len(b) for b in enc]
        offsets = np.concatenate(([0], np.cumsum(lengths)))
        if offsets[-1] < 2**31:
            return pa.Array.from_buffers(type_, n, [bits, pa.py_buffer(
                offsets.astype(np.int32)), pa.py_buffer(b"".join(enc))], null_count=nulls)
    return pa.array(values, type=type_)


def _parquet_bytes(table):
    """The table as Parquet (zstd), in an Arrow buffer (bytes-like, not copied)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    sink = pa.BufferOutputStream()
    pq.write_table(table, sink, compression="zstd", compression_level=3)
    return sink.getvalue()


def _csv_bytes(table):
    """The table as CSV (floats by their shortest round-trip repr, null empty), in an
    Arrow buffer (bytes-like, not copied)."""
    import pyarrow as pa
    import pyarrow.csv as pc

    sink = pa.BufferOutputStream()
    pc.write_csv(table, sink, pc.WriteOptions(quoting_style="needed"))
    return sink.getvalue()


def _chunk_path(out: Path, c: int) -> Path:
    return out / "chunks" / f"chunk-{c:05d}.parquet"


def _chunk_is_complete(path: Path, sha: str, c: int, rows: int) -> bool:
    """Whether ``path`` is chunk ``c`` of the design ``sha`` with ``rows`` rows."""
    import pyarrow.parquet as pq

    if not path.is_file():
        return False
    try:
        md = pq.read_metadata(path)
    except Exception:  # noqa: BLE001 - an unreadable chunk is simply recomputed
        return False
    kv = md.metadata or {}
    return (kv.get(b"antiswing.design") == sha.encode()
            and kv.get(b"antiswing.chunk") == str(c).encode() and md.num_rows == rows)


# ----------------------------------------------------------------------------- summary

def _units() -> dict[str, str]:
    from .units import METRIC_UNITS

    return {**METRIC_UNITS, MARGIN: "m"}


def key_unit(key: str) -> str:
    """Unit of a scenario key from its field description (``"m [kg]"`` -> ``kg``)."""
    from pydantic import BaseModel

    from .scenario import Scenario

    fallback = {"model": ("plant", "friction")}
    parts = key.split(".")
    cls: Any = Scenario
    info = None
    for part in parts:
        if not (isinstance(cls, type) and issubclass(cls, BaseModel)):
            return ""
        info = cls.model_fields.get(part)
        if info is None:
            return ""
        cls = info.annotation
    desc = (info.description or "") if info is not None else ""
    if not desc and parts[0] in fallback:
        for sec in fallback[parts[0]]:
            u = key_unit(".".join([sec, *parts[1:]]))
            if u:
                return u
    m = re.search(r"\[([^\]]+)\]", desc)
    return m.group(1) if m else ""


def _label(name: str, unit: str) -> str:
    from .plotting import unit_text

    return f"{name} [{unit_text(unit)}]" if unit else name


def column_numpy(table, name: str) -> np.ndarray:
    """Column ``name`` of a table as numpy, read off its Arrow buffers.

    float64 (NaN for null) and int64 (float64 with NaN when it has nulls) as
    ``to_numpy(zero_copy_only=False)`` gives them; bool with False for null; strings as
    an object array ('' for null).  pyarrow's own ``to_numpy`` (and its compute
    functions) import pandas on first use, 0.3-0.7 s; other types go to ``to_numpy``.
    """
    import pyarrow as pa

    if isinstance(table, dict):  # the figure columns sent to the figure process
        return table[name]
    col = table.column(name)
    if col.num_chunks != 1:
        return col.to_numpy(zero_copy_only=False)
    arr = col.chunk(0)
    n, off, t = len(arr), arr.offset, arr.type
    bufs = arr.buffers()

    def bits(buf):
        return np.unpackbits(np.frombuffer(buf, dtype=np.uint8),
                             bitorder="little")[off:off + n].astype(bool)

    valid = bits(bufs[0]) if arr.null_count else None
    if t == pa.float64() or t == pa.int64():
        vals = np.frombuffer(bufs[1], dtype=np.float64 if t == pa.float64() else np.int64,
                             count=off + n)[off:].copy()
        if valid is not None:
            vals = vals.astype(np.float64)
            vals[~valid] = np.nan
        return vals
    if t == pa.bool_():
        vals = bits(bufs[1])
        return vals if valid is None else vals & valid
    if t == pa.string():
        offsets = np.frombuffer(bufs[1], dtype=np.int32, count=off + n + 1)[off:]
        data = bytes(bufs[2]) if bufs[2] is not None else b""
        out = np.empty(n, dtype=object)
        out[:] = [data[offsets[i]:offsets[i + 1]].decode("utf-8") for i in range(n)]
        return out
    return col.to_numpy(zero_copy_only=False)


def _as_grid(table, name: str, n: int, nc: int) -> np.ndarray:
    """Column ``name`` as an (n samples, n controllers) float array (NaN for null)."""
    col = column_numpy(table, name)
    if col.dtype == object:
        col = np.array([np.nan if v is None else float(v) for v in col])
    return np.asarray(col, dtype=float).reshape(n, nc)


def repeats_note(spec: CampaignSpec) -> str | None:
    """One line when the samples are not different plants: nothing is varied.

    The only random draws of a run are the angle-sensor noise and the sampling jitter;
    without them and without ``--vary`` every sample is the same deterministic run, so
    the N rows per controller are repeats and the violation rate is 0 or 1 (its Wilson
    interval counts repeats, not independent plants).
    """
    if spec.vary:
        return None
    noisy = (spec.base.sensors.angle_noise_deg > 0) or (spec.base.timing.jitter > 0)
    if noisy:
        return (f"note: nothing is varied (no --vary): the {spec.n} samples are one plant "
                "that differs only in its random sensor noise and jitter draws")
    return (f"note: nothing is varied (no --vary) and the plant has no random draws: the "
            f"{spec.n} runs per controller are repeats of one deterministic run, and the "
            "Wilson interval counts repeats, not independent plants")


def campaign_guard(spec: CampaignSpec, design: Design) -> dict | None:
    """The rail guard of a campaign's runs, as every guarded output states it
    (:func:`antiswing.guard.guard_info`), or None when the guard is off.

    With a force limit varied (``--vary drive.force_limit=...``) each sample has its own
    bound: ``force_limit`` is then the smallest and ``force_limit_max`` the largest, and
    the label names the range.
    """
    from .guard import guard_info

    info = guard_info(spec.base)
    if info is None:
        return None
    varied = [k for k in ("drive.force_limit", "guard.force_limit") if k in design.keys]
    if not varied:
        return info

    def column(key, fixed):
        if key in design.keys:
            return design.values[:, design.keys.index(key)].astype(float)
        return np.full(design.n, np.nan if fixed is None else float(fixed))

    # F_b per sample: the smaller of the two limits that are set (antiswing.guard.force_bound)
    f_b = np.fmin(column("drive.force_limit", spec.base.drive.force_limit),
                  column("guard.force_limit", spec.base.guard.force_limit))
    lo, hi = float(f_b.min()), float(f_b.max())
    return {"enabled": True, "force_limit": lo, "force_limit_max": hi,
            "label": f"guard on, |F| <= F_b, F_b = {lo:g} ... {hi:g} N per sample "
                     f"({' and '.join(varied)} varied)"}


def summarize_campaign(spec: CampaignSpec, design: Design, table) -> dict:
    """Statistics of a finished campaign (the content of ``summary.json``).

    Per controller: status counts, the rail-violation rate with its Wilson 95 % interval,
    and count/mean/min/max/quantiles of every numeric metric (over the runs where it
    exists).  Per pair of controllers: the McNemar table of violations and, for each main
    metric and ``rail_margin``, the mean paired difference (A - B) with a seeded bootstrap
    95 % interval.  Sensitivity: Spearman's rho of each varied key against each
    controller's ``rail_margin``.
    """
    import pyarrow as pa

    from .stats import (
        paired_mean_difference,
        quantile_summary,
        spearman,
        violation_table,
        wilson_interval,
    )

    n, nc = spec.n, len(spec.controllers)
    units = _units()
    numeric = [k for k in (*metric_keys(), MARGIN)
               if pa.types.is_floating(table.schema.field(k).type)
               or pa.types.is_integer(table.schema.field(k).type)]
    violated = column_numpy(table, "violated").astype(bool).reshape(n, nc)
    status = column_numpy(table, "status")
    by_status = {s: (status == s).reshape(n, nc) for s in _status_names()}

    per: dict[str, Any] = {}
    for j, name in enumerate(spec.controllers):
        k = int(violated[:, j].sum())
        lo, hi = wilson_interval(k, n)
        counts = {s: int(hit[:, j].sum()) for s, hit in by_status.items()}
        per[name] = {"runs": n, "status": counts,
                     "violation": {"count": k, "rate": k / n, "ci95": [lo, hi],
                                   "method": "wilson"},
                     "metrics": {}}
    for m in numeric:  # one metric at a time: memory stays at one (n, nc) grid
        g = _as_grid(table, m, n, nc)
        for j, name in enumerate(spec.controllers):
            per[name]["metrics"][m] = {"unit": units.get(m, ""), **quantile_summary(g[:, j])}
    compared = [*MAIN_METRICS, MARGIN]
    grids = {m: _as_grid(table, m, n, nc) for m in compared}

    pairs = []
    for ia, ib in itertools.combinations(range(nc), 2):
        a, b = spec.controllers[ia], spec.controllers[ib]
        diffs = {}
        for im, m in enumerate(compared):
            rng = np.random.default_rng(np.random.SeedSequence(
                spec.seed, spawn_key=(BOOTSTRAP_STREAM, ia, ib, im)))
            diffs[m] = {"unit": units.get(m, ""),
                        **paired_mean_difference(grids[m][:, ia], grids[m][:, ib], rng)}
        pairs.append({"a": a, "b": b,
                      "violation": violation_table(violated[:, ia], violated[:, ib]),
                      "difference_a_minus_b": diffs})

    rho = {name: {key: spearman(design.values[:, d], grids[MARGIN][:, j])
                  for d, key in enumerate(design.keys)}
           for j, name in enumerate(spec.controllers)}
    return {
        "campaign": {
            "format": FORMAT,
            "scenario": spec.base.name,
            "source": spec.source,
            "samples": n,
            "controllers": list(spec.controllers),
            "sampler": spec.sampler,
            "seed": spec.seed,
            "vary": [{**v.to_json(), "unit": key_unit(v.key)} for v in spec.vary],
            "fixed": {k: v for k, v in spec.fixed},
            "t_final": spec.base.simulation.t_final,
            "control_period": spec.base.simulation.control_period,
            "periods_per_run": spec.periods_per_run,
            "design_sha256": design.sha256,
            "note": repeats_note(spec),
            "guard": campaign_guard(spec, design),
        },
        "controllers": per,
        "paired": pairs,
        "sensitivity": {"spearman_rho_vs_rail_margin": rho,
                        "map_axes": list(_map_axes(design.keys, rho))},
        "rerun": rerun_recipe(spec),
    }


def _status_names() -> tuple[str, ...]:
    from .engine import STATUS_NAMES

    return tuple(STATUS_NAMES)


def _map_axes(keys, rho) -> tuple[str, ...]:
    """The (up to) two varied keys with the largest mean |rho| over the controllers."""
    score = []
    for d, key in enumerate(keys):
        vals = [abs(r[key]) for r in rho.values() if r.get(key) is not None]
        score.append((-(sum(vals) / len(vals)) if vals else 0.0, d, key))
    return tuple(key for _, _, key in sorted(score)[:2])


def rerun_args(spec: CampaignSpec, controller: str, values: dict, seed: int) -> list[str]:
    """``antiswing simulate`` arguments that re-run one row exactly."""
    args = ["simulate", spec.source, "--controller", controller, "--seed", str(int(seed))]
    for k, v in spec.fixed:
        args += ["--set", f"{k}={toml_literal(v)}"]
    for k, v in values.items():
        args += ["--set", f"{k}={toml_literal(v)}"]
    return args


def rerun_recipe(spec: CampaignSpec) -> dict:
    """How to re-run a row alone (placeholders in braces, values as in the results)."""
    placeholders = {v.key: "{" + v.key + "}" for v in spec.vary}
    args = ["simulate", spec.source, "--controller", "{controller}", "--seed", "{seed}"]
    for k, v in spec.fixed:
        args += ["--set", f"{k}={toml_literal(v)}"]
    for k, p in placeholders.items():
        args += ["--set", f"{k}={p}"]
    return {"command": "antiswing " + " ".join(shlex.quote(a) if "{" not in a else a
                                             for a in args) + " --json",
            "note": "fill in controller, seed and the varied values of a row (results.csv "
                    "prints floats by their shortest round-trip repr); the metrics come "
                    "out bit-identical"}


def _pct(x: float) -> str:
    """A proportion as a percentage with 3 significant digits (0 stays 0%)."""
    return "0%" if x == 0 else f"{100 * x:.3g}%"


def _fmt(v, spec=".4g") -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return format(v, spec)
    return str(v)


def summary_markdown(summary: dict) -> str:
    """``summary.md``: the tables of ``summary.json`` for people."""
    c = summary["campaign"]
    lines = [f"# Campaign: {c['scenario']}", ""]
    vary = ", ".join(f"`{v['key']}` in [{v['low']}, {v['high']}]"
                     + (f" {v['unit']}" if v["unit"] else "") for v in c["vary"]) or "nothing"
    lines += [f"{c['samples']} samples ({c['sampler']}, seed {c['seed']}) x "
              f"{len(c['controllers'])} controllers, paired (same plant and seed per "
              f"sample); varied: {vary}; horizon {c['t_final']:g} s at T = "
              f"{c['control_period']:g} s.", ""]
    if c.get("note"):
        lines += [c["note"][0].upper() + c["note"][1:], ""]
    if c.get("guard"):
        lines += [f"Every run with the rail guard: {c['guard']['label']}.", ""]
    lines += ["## Rail violations (|x| >= chi at some point)", "",
              "| controller | violated | rate | 95% CI (Wilson) | ok | diverged | "
              "solver_failed |", "|---|---:|---:|---|---:|---:|---:|"]
    for name, d in summary["controllers"].items():
        v = d["violation"]
        s = d["status"]
        lines.append(f"| {name} | {v['count']}/{d['runs']} | {_pct(v['rate'])} | "
                     f"[{_pct(v['ci95'][0])}, {_pct(v['ci95'][1])}] | {s.get('ok', 0)} | "
                     f"{s.get('diverged', 0)} | {s.get('solver_failed', 0)} |")
    lines.append("")
    metrics = list(next(iter(summary["controllers"].values()))["metrics"])
    lines += ["## Quantiles", "",
              "Over the runs where the metric exists (`count`); e.g. a run that never "
              "settles has no settling_time.", ""]
    for m in metrics:
        unit = next(iter(summary["controllers"].values()))["metrics"][m]["unit"]
        lines += [f"### {_label(m, unit)}", "",
                  "| controller | count | mean | 5% | 25% | 50% | 75% | 95% |",
                  "|---|---:|---:|---:|---:|---:|---:|---:|"]
        for name, d in summary["controllers"].items():
            q = d["metrics"][m]
            lines.append(f"| {name} | {q['count']} | {_fmt(q['mean'])} | {_fmt(q['q05'])} | "
                         f"{_fmt(q['q25'])} | {_fmt(q['q50'])} | {_fmt(q['q75'])} | "
                         f"{_fmt(q['q95'])} |")
        lines.append("")
    if summary["paired"]:
        lines += ["## Paired comparisons", "",
                  "Violations on the same samples (McNemar: exact two-sided p on the "
                  "discordant pairs):", "",
                  "| A | B | both | only A | only B | neither | p |",
                  "|---|---|---:|---:|---:|---:|---:|"]
        for p in summary["paired"]:
            v = p["violation"]
            lines.append(f"| {p['a']} | {p['b']} | {v['both']} | {v['only_a']} | "
                         f"{v['only_b']} | {v['neither']} | {v['mcnemar_p']:.3g} |")
        lines += ["", "Mean paired difference A - B with a bootstrap 95% CI (seeded):", "",
                  "| metric | A | B | pairs | mean A - B | 95% CI | method |",
                  "|---|---|---|---:|---:|---|---|"]
        for m in next(iter(summary["paired"]))["difference_a_minus_b"]:
            for p in summary["paired"]:
                d = p["difference_a_minus_b"][m]
                ci = "-" if d["ci"] is None else f"[{_fmt(d['ci'][0])}, {_fmt(d['ci'][1])}]"
                lines.append(f"| {_label(m, d['unit'])} | {p['a']} | {p['b']} | {d['pairs']} | "
                             f"{_fmt(d['mean'])} | {ci} | {d['method']} |")
        lines.append("")
    rho = summary["sensitivity"]["spearman_rho_vs_rail_margin"]
    keys = [v["key"] for v in c["vary"]]
    if keys:
        lines += ["## Sensitivity of the worst rail margin", "",
                  "Spearman's rho between each varied key and rail_margin = "
                  "min(upper_margin, lower_margin):", "",
                  "| controller | " + " | ".join(f"`{k}`" for k in keys) + " |",
                  "|---|" + "---:|" * len(keys)]
        for name, r in rho.items():
            lines.append(f"| {name} | " + " | ".join(_fmt(r[k], ".3f") for k in keys) + " |")
        lines.append("")
    lines += ["## Figures", "", "![ECDFs](figures/ecdf.png)", ""]
    if keys:
        lines += ["![violations](figures/violation_map.png)", ""]
    lines += ["## Re-running a row", "", "```", summary["rerun"]["command"], "```", "",
              summary["rerun"]["note"] + ".", ""]
    return "\n".join(lines)


# ----------------------------------------------------------------------------- figures

def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> None:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    atomic_write_bytes(path, buf.getvalue())


def _robust_limits(values: np.ndarray):
    """Axis limits showing the 1-99 % range of ``values`` (padded by 15 %), and how many
    values lie beyond them, when a few outliers (diverged runs) would otherwise squash the
    axis; None when the full range is fine."""
    if values.size == 0:
        return None
    lo, hi = np.percentile(values, [1, 99])
    span = hi - lo
    if not (span > 0 and values.max() - values.min() > 3 * span):
        return None
    a, b = lo - 0.15 * span, hi + 0.15 * span
    return a, b, int(np.sum((values < a) | (values > b)))


def plot_ecdfs(spec: CampaignSpec, table, path: Path, guard: str | None = None) -> None:
    """ECDFs of the main metrics and of rail_margin, one curve per controller (``guard``:
    the guard's label for the title, :func:`campaign_guard`).

    A run where a metric does not exist (never settled, ...) counts in the denominator,
    so such a curve ends below 1; the legend gives that share.
    """
    plt = _plt()
    units = _units()
    n, nc = spec.n, len(spec.controllers)
    names = [*MAIN_METRICS, MARGIN]
    fig, axes = plt.subplots(2, 3, figsize=(14, 8))
    for ax, m in zip(axes.flat, names, strict=True):
        g = _as_grid(table, m, n, nc)
        if m in ("upper_margin", MARGIN, "final_error"):
            g = g * 1e3
            unit = "mm"
        else:
            unit = units.get(m, "")
        for j, name in enumerate(spec.controllers):
            v = np.sort(g[:, j][np.isfinite(g[:, j])])
            missing = n - v.size
            lab = name if missing == 0 else f"{name} ({missing / n:.0%} n/a)"
            if v.size:
                y = np.arange(1, v.size + 1) / n
                ax.step(np.r_[v[0], v], np.r_[0.0, y], where="post", lw=1.5, color=f"C{j}",
                        label=lab)
            else:
                ax.plot([], [], color=f"C{j}", label=lab)
        finite = g[np.isfinite(g)]
        note = ""
        if m == "max_abs_force" and finite.size and finite.min() > 0 \
                and finite.max() / finite.min() > 100:
            ax.set_xscale("log")  # barrier spikes: decades apart
        else:
            lim = _robust_limits(finite)
            if lim is not None:
                ax.set_xlim(lim[0], lim[1])
                note = f"  ({lim[2]} of {finite.size} runs beyond the axis)" if lim[2] else ""
        if m in ("upper_margin", MARGIN):
            ax.axvline(0.0, color="k", ls="--", lw=1.0, label="rail limit")
        ax.set_xlabel(_label(m, unit) + note)
        ax.set_ylabel("fraction of samples")
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
        # "best" scans every vertex: affordable up to a few thousand samples
        ax.legend(fontsize=8, loc="best" if n <= 5000 else "lower right")
    fig.suptitle(f"{spec.base.name}: {n} paired samples"
                 + (f", varied {', '.join(spec.keys)}" if spec.keys else "")
                 + (f"; {guard}" if guard else ""), fontsize=11)
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


def plot_violation_map(spec: CampaignSpec, design: Design, table, summary: dict,
                       path: Path) -> bool:
    """Scatter of violated vs not over the two varied keys most rank-correlated with
    rail_margin (one panel per controller); with one varied key, that key against
    rail_margin.  Returns False (no figure) when nothing is varied."""
    if not design.keys:
        return False
    plt = _plt()
    n, nc = spec.n, len(spec.controllers)
    axes_keys = summary["sensitivity"]["map_axes"]
    rho = summary["sensitivity"]["spearman_rho_vs_rail_margin"]
    violated = column_numpy(table, "violated").astype(bool).reshape(n, nc)
    margin = _as_grid(table, MARGIN, n, nc) * 1e3
    cols = {k: design.values[:, design.keys.index(k)] for k in axes_keys}
    fig, axes = plt.subplots(1, nc, figsize=(4.8 * nc, 4.6), sharex=True, sharey=True,
                             squeeze=False)
    kx = axes_keys[0]
    x = cols[kx]
    ky = axes_keys[1] if len(axes_keys) > 1 else None
    y = cols[ky] if ky else margin
    size = 10 if n <= 2000 else 3
    for j, name in enumerate(spec.controllers):
        ax = axes[0, j]
        yy = y if ky else y[:, j]
        v = violated[:, j]
        ax.scatter(x[~v], yy[~v], s=size, marker="o", color="C0", alpha=0.55, lw=0,
                   label="stayed inside |x| < chi")
        ax.scatter(x[v], yy[v], s=size * 2, marker="x", color="C3", alpha=0.8, lw=0.8,
                   label="violated |x| >= chi")
        r = rho[name]
        # one short line per key (the section prefix dropped), so that a title never runs
        # into its neighbour's or past the figure's edge
        rtext = "\n".join(f"Spearman ρ({k.split('.', 1)[-1]}) = {_fmt(r[k], '.2f')}"
                           if r[k] is not None else
                           f"Spearman ρ({k.split('.', 1)[-1]}) = n/a (constant margin)"
                           for k in axes_keys)
        ax.set_title(f"{name}: {int(v.sum())}/{n} violated\n{rtext}", fontsize=9)
        ax.set_xlabel(_label(kx, key_unit(kx)))
        if not ky:
            ax.axhline(0.0, color="k", ls="--", lw=1.0)
        ax.grid(alpha=0.3)
    if ky:
        axes[0, 0].set_ylabel(_label(ky, key_unit(ky)))
        what = "the two varied keys with the largest |Spearman rho| against the worst rail " \
            "margin"
    else:
        finite = margin[np.isfinite(margin)]
        lim = _robust_limits(finite)
        note = ""
        if lim is not None:
            axes[0, 0].set_ylim(lim[0], lim[1])
            note = f" ({lim[2]} runs beyond)" if lim[2] else ""
        axes[0, 0].set_ylabel("rail_margin = min(upper, lower) [mm]" + note)
        what = f"{kx} and the worst rail margin"
    axes[0, 0].legend(fontsize=8, loc="best" if n <= 5000 else "lower right", markerscale=2)
    guard = summary["campaign"].get("guard")
    fig.suptitle(f"{spec.base.name}: rail violations over {what}"
                 + (f"; {guard['label']}" if guard else ""), fontsize=10)
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)
    return True


# ----------------------------------------------------------------------------- driver

@dataclass
class CampaignResult:
    """A finished campaign.

    Attributes
    ----------
    out : Path
        Output folder.
    table : pyarrow.Table
        The results (one row per (sample, controller)).
    summary : dict
        The content of ``summary.json``.
    run : dict
        The content of ``run.json`` (timings, hosts).
    worst : list of dict
        The ``--keep-worst`` re-runs (``worst/index.json``).
    """

    out: Path
    table: Any
    summary: dict
    run: dict
    worst: list = field(default_factory=list)


#: Entries a campaign writes in its folder (name -> "file" | "dir"): an earlier campaign
#: holding any of them is refused without --overwrite or --resume.
OWNED = {"manifest.json": "file", "results.parquet": "file", "results.csv": "file",
         "summary.json": "file", "summary.md": "file", "run.json": "file", "chunks": "dir",
         "figures": "dir", "worst": "dir"}
#: Seconds a --dask connection attempt may take.
DASK_TIMEOUT = 5.0
#: Largest campaign [runs = samples x controllers]: the results table (~0.24 kB a run) and
#: its CSV (~0.25 kB a run) are assembled in memory at the end (~0.5 GB at the limit).
MAX_RUNS = 1_000_000


def partial_dir(out) -> Path:
    """Where an unfinished campaign into ``out`` keeps its manifest and chunks: a hidden
    folder beside ``out`` (``.NAME.antiswing-partial``), moved to ``out`` when the
    campaign completes; ``--resume`` continues from it after an interruption."""
    from .outdir import nearest_existing

    p = Path(os.path.abspath(out))
    return nearest_existing(p, "--out") / f".{p.name or 'out'}.antiswing-partial"


def validate_samples(spec: CampaignSpec, design: Design, record: bool = False) -> None:
    """Build every sample's scenario and controllers (and guard) as the run will, so that
    a bad sample -- anywhere in the varied box, not only at a corner -- is refused before
    anything is written.  With nothing varied the samples differ only by their seeds and
    sample 0 stands for all.  With ``record`` (``--keep-worst``), each sample's recording
    must fit too (:func:`antiswing.engine.check_record_size`)."""
    from .engine import check_record_size

    scenario_of = _Overrider(spec.base)
    for i in range(design.n if design.keys else min(design.n, 1)):
        ov = design.overrides(i)
        try:
            scen = scenario_of(i, ov)
            for kind in spec.controller_refs:
                scen.make_controller(kind)
            scen.packed_guard()
            if record:
                check_record_size(scen.simulation, True)
        except ValueError as exc:  # InputError, a failed design (LinAlgError), a bad value
            msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            if msg.startswith(f"sample {i} (") and "): " in msg:  # from _Overrider
                msg = msg.split("): ", 1)[1]
            # the varied values the message is about (else the first few), shortly
            keys = [k for k in design.keys if k in msg] or list(design.keys[:3])
            where = ", ".join(f"{k}={ov[k]:.6g}" for k in keys)
            if len(keys) < len(design.keys):
                where += ", ..."
            where = f" ({where})" if where else ""
            raise InputError(f"campaign sample {i} of {design.n}{where}: {msg}; nothing "
                             "was written") from None


def _check_manifest(out: Path, doc: dict, chunk: int | None) -> int:
    """Compare ``out/manifest.json`` with ``doc``; return the chunk size to use."""
    path = out / "manifest.json"
    try:
        old = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise InputError(f"--resume: cannot read {path} ({exc})") from None
    if old.get("format") != FORMAT:
        raise InputError(f"--resume: {path} is not a {FORMAT} manifest")
    prev = old.get("design", {})
    if prev != doc:
        differ = [k for k in doc if prev.get(k) != doc[k]]
        raise InputError(f"--resume: {out} holds a different campaign ({', '.join(differ)} "
                         "differ); run without --resume to start it over, or pick another "
                         "--out")
    if chunk is not None and chunk != old["chunk"]:
        raise InputError(f"--resume: --chunk {chunk} differs from the campaign's chunk "
                         f"size {old['chunk']}; omit --chunk")
    return int(old["chunk"])


def _progress(spec: CampaignSpec, enabled: bool):
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        ProgressColumn,
        TextColumn,
        TimeRemainingColumn,
    )
    from rich.text import Text

    nc = len(spec.controllers)
    periods = spec.periods_per_run * nc

    class RateColumn(ProgressColumn):
        """Runs per second and controller periods per second."""

        def render(self, task):
            speed = task.finished_speed or task.speed
            if not speed:
                return Text("-- runs/s", style="progress.data.speed")
            return Text(f"{speed * nc:,.0f} runs/s, {speed * periods / 1e6:.1f}M periods/s",
                        style="progress.data.speed")

    # fits 80 columns: campaign ━━━━ 75/200 samples 145 runs/s, 2.2M periods/s ETA 0:00:03
    return Progress(TextColumn("[bold]{task.description}"), BarColumn(bar_width=12),
                    MofNCompleteColumn(), TextColumn("samples"), RateColumn(),
                    TextColumn("ETA"), TimeRemainingColumn(),
                    console=Console(stderr=True), disable=not enabled)


def run_campaign(spec: CampaignSpec, out, resume: bool = False, dask: str | None = None,
                 keep_worst: int = 0, chunk: int | None = None, progress: bool = True,
                 figures: bool = True, overwrite: bool = False,
                 validate: bool = True) -> CampaignResult:
    """Run (or continue) a campaign and write its folder (see the module docstring).

    Parameters
    ----------
    spec : CampaignSpec
        From :func:`build_spec`.
    out : path-like
        Output folder.  The campaign runs in a hidden folder beside it
        (:func:`partial_dir`) and is moved to ``out`` when it completes; files in ``out``
        that a campaign does not write are never touched.  An ``out`` that holds an
        earlier campaign is refused (:class:`InputError`) unless ``overwrite`` or
        ``resume``.
    resume : bool
        Continue the campaign of ``out`` (an interrupted one beside it, or a finished one
        in it): completed chunks are kept, the rest is run.  A different design is
        refused (:class:`InputError`); with nothing to resume the campaign starts from
        scratch.
    dask : str, optional
        Address of a dask.distributed scheduler; chunks run on its workers.
    keep_worst : int
        Re-run the ``keep_worst`` rows of each controller with the smallest rail_margin
        with trajectories and save them (npz, CSV, PNG).
    chunk : int, optional
        Samples per checkpoint chunk (default :func:`auto_chunk`).
    progress : bool
        Show a progress bar on stderr.
    figures : bool
        Draw the ECDF and violation-map figures.
    overwrite : bool
        Replace an earlier campaign in ``out`` (and an interrupted one beside it).
    validate : bool
        Check every sample's scenario before anything is written
        (:func:`validate_samples`); a caller that did so already may skip it.

    Everything is validated (arguments, every sample, the dask connection) before the
    first file is written.
    """
    from .outdir import StagedDir, check_target

    if keep_worst is None:
        keep_worst = 0
    if keep_worst < 0:
        raise InputError(f"--keep-worst = {keep_worst}: must be >= 0")
    if chunk is not None and chunk < 1:
        raise InputError(f"--chunk = {chunk}: must be >= 1")
    if dask is not None and not str(dask).strip():
        raise InputError("--dask = '': must be a scheduler address such as "
                         "tcp://host:8786 (or omit --dask to run here)")
    started = time.time()
    t_start = time.perf_counter()
    target = check_target(out, "--out", owned=OWNED, overwrite=overwrite or resume)
    design = make_design(spec)
    if validate:
        validate_samples(spec, design, record=keep_worst > 0)
    sha = design.sha256
    doc = spec.design_doc()
    nc = len(spec.controllers)
    partial = partial_dir(target)
    # where the campaign runs: an interrupted one beside the target (resume), a finished
    # one in the target (resume, in place), or a fresh hidden folder beside it
    work = None
    resumed_from = False
    if resume:
        for where in (partial, target):
            if (where / "manifest.json").is_file():
                chunk_size = _check_manifest(where, doc, chunk)
                work, resumed_from = where, True
                break
    if work is None:
        check_target(target, "--out", owned=OWNED, overwrite=overwrite)
        if partial.exists() and not overwrite:
            raise InputError(f"--out = '{out}': an interrupted campaign is in '{partial}'; "
                             "continue it with --resume, or pass --overwrite to start over")
        if resume:
            print(f"antiswing: note: {out} holds no campaign to resume; starting it",
                  file=sys.stderr)
        chunk_size = chunk or auto_chunk(spec.n, nc, spec.periods_per_run)
    n_chunks = math.ceil(spec.n / chunk_size)

    def rows_of(c):
        return (min((c + 1) * chunk_size, spec.n) - c * chunk_size) * nc

    done = [c for c in range(n_chunks)
            if resumed_from and _chunk_is_complete(_chunk_path(work, c), sha, c, rows_of(c))]
    todo = [c for c in range(n_chunks) if c not in set(done)]
    tasks = _tasks(spec, design, chunk_size, todo)
    client = _connect(dask) if dask and tasks else None  # before anything is written
    stage = None
    try:
        if work is None:
            if partial.exists():  # --overwrite: a stale interrupted campaign
                shutil.rmtree(partial)
            stage = StagedDir(target, "--out", owned=OWNED, overwrite=overwrite,
                              name=partial.name)
            work = stage.path
            atomic_write_text(work / "manifest.json", json.dumps(
                {"format": FORMAT, "design": doc, "design_sha256": sha, "chunk": chunk_size,
                 "chunks": n_chunks}, indent=2, allow_nan=False) + "\n")
        (work / "chunks").mkdir(parents=True, exist_ok=True)
        for p in (work / "chunks").glob(".chunk-*.tmp"):  # left by a killed writer
            p.unlink()
        res = _execute(spec, design, work, tasks, done, n_chunks, chunk_size, client, dask,
                       keep_worst, progress, figures, started, t_start)
    except BaseException:
        if client is not None:
            client.close()
        # a fresh campaign that finished no chunk leaves nothing behind; finished chunks
        # stay beside the target for --resume
        if stage is not None and not any((work / "chunks").glob("chunk-*.parquet")):
            stage.discard()
        raise
    if work != target:
        # the partial folder becomes the target (an earlier campaign there is replaced:
        # allowed by --overwrite, or by --resume of a campaign started with it)
        StagedDir.adopt(work, target, "--out", owned=OWNED).commit()
        res.out = target
    return res


def _execute(spec, design, out, tasks, done, n_chunks, chunk_size, client, dask, keep_worst,
             progress, figures, started, t_start) -> CampaignResult:
    """Run the chunks of ``tasks`` and assemble the campaign's files in ``out``.

    With ``figures`` and a local run, the figures are drawn by a child process forked
    here (:class:`_FigureProcess`): it imports matplotlib while this process loads the
    kernels and runs them, and draws while this one writes the results.
    """
    painter = _FigureProcess.start(spec, design, out) if figures and client is None \
        else None
    try:
        return _execute_in(spec, design, out, tasks, done, n_chunks, chunk_size, client,
                           dask, keep_worst, progress, figures, started, t_start, painter)
    finally:
        if painter is not None:
            painter.close()


#: The table columns the figures read.
FIGURE_COLUMNS = (*MAIN_METRICS, MARGIN, "violated")


def draw_figures(spec: CampaignSpec, design: Design, table, summary: dict, out: Path,
                 guard: str | None) -> None:
    """``figures/ecdf.png`` and (when something is varied) ``figures/violation_map.png``
    (``table``: the results, or a dict of its :data:`FIGURE_COLUMNS` as numpy)."""
    plot_ecdfs(spec, table, out / "figures" / "ecdf.png", guard=guard)
    plot_violation_map(spec, design, table, summary, out / "figures" / "violation_map.png")


def _figure_worker(conn, spec, design, out) -> None:
    """The figure process: import matplotlib, then draw the one job it is sent."""
    import signal
    import traceback

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    try:
        _plt()
        failed = None
    except BaseException:  # noqa: BLE001 - reported with the job
        failed = traceback.format_exc()
    try:
        job = conn.recv()
    except (EOFError, OSError):  # the parent is gone
        return
    if job is None:
        return
    if failed is not None:
        conn.send(("error", failed))
        return
    try:
        cols, summary, guard = job
        draw_figures(spec, design, cols, summary, out, guard)
        conn.send(("ok", None))
    except BaseException:  # noqa: BLE001 - reported to the parent, which raises it
        conn.send(("error", traceback.format_exc()))


class _FigureProcess:
    """A forked child that draws a campaign's figures (see :func:`_execute`).

    Forked before any kernel runs, it holds the campaign's spec and design (no pickling);
    it is sent the figure columns as numpy arrays (pyarrow is not used in the child) and
    the summary.  Where ``fork`` is not available the figures are drawn in-process.
    """

    def __init__(self, proc, conn) -> None:
        self.proc, self.conn, self.done = proc, conn, False

    @classmethod
    def start(cls, spec, design, out):
        import multiprocessing

        if "fork" not in multiprocessing.get_all_start_methods():
            return None
        ctx = multiprocessing.get_context("fork")
        parent, child = ctx.Pipe()
        proc = ctx.Process(target=_figure_worker, args=(child, spec, design, Path(out)),
                           name="antiswing-figures", daemon=True)
        proc.start()
        child.close()
        return cls(proc, parent)

    def submit(self, table, summary: dict, guard: str | None) -> None:
        cols = {name: column_numpy(table, name) for name in FIGURE_COLUMNS}
        self.conn.send((cols, summary, guard))

    def wait(self) -> None:
        try:
            kind, info = self.conn.recv()
        except EOFError:
            self.proc.join(5)
            raise RuntimeError("the campaign's figure process ended without drawing the "
                               f"figures (exit code {self.proc.exitcode})") from None
        self.done = True
        self.proc.join()
        if kind != "ok":
            raise RuntimeError(f"drawing the campaign's figures failed:\n{info}")

    def close(self) -> None:
        if not self.done:
            try:
                self.conn.send(None)
            except OSError:
                pass
            self.proc.join(5)
            if self.proc.is_alive():
                self.proc.terminate()
                self.proc.join()
        self.conn.close()


def _execute_in(spec, design, out, tasks, done, n_chunks, chunk_size, client, dask,
                keep_worst, progress, figures, started, t_start, painter) -> CampaignResult:
    import pyarrow as pa
    import pyarrow.parquet as pq

    sha = design.sha256
    nc = len(spec.controllers)

    def rows_of(c):
        return (min((c + 1) * chunk_size, spec.n) - c * chunk_size) * nc

    timing = {"pack_s": 0.0, "run_s": 0.0, "write_s": 0.0, "periods": 0}
    hosts: dict[str, int] = {}
    bar = _progress(spec, progress)

    with bar:
        python = sorted(label for label, ref in zip(spec.controllers, spec.controller_refs,
                                                    strict=True)
                        if ref in _python_refs(spec.controller_refs))
        # a Python controller is ~25x slower per run than a compiled law: say so
        label = "campaign" + (f" ({', '.join(python)}: Python, slower)" if python else "")
        tid = bar.add_task(label, total=spec.n,
                           completed=sum(rows_of(c) for c in done) // nc)

        def on_result(task: ChunkTask, res: dict) -> None:
            t0 = time.perf_counter()
            table = chunk_table(spec, task, res["acc"], res["status"])
            table = table.replace_schema_metadata({"antiswing.design": sha,
                                                   "antiswing.chunk": str(task.index)})
            atomic_write_bytes(_chunk_path(out, task.index), _parquet_bytes(table))
            timing["pack_s"] += res["pack_s"]
            timing["run_s"] += res["run_s"]
            timing["write_s"] += time.perf_counter() - t0
            timing["periods"] += int(np.maximum(res["status"][:, 2] - 1, 0).sum())
            hosts[res["host"]] = hosts.get(res["host"], 0) + 1
            bar.advance(tid, task.size)

        t_exec = time.perf_counter()
        if tasks:
            if client is not None:
                _run_dask(client, tasks, on_result)
            else:
                _run_local(tasks, on_result)
        exec_s = time.perf_counter() - t_exec

    # assemble from the chunk files (the same bytes whether or not the run was resumed)
    t_fin = time.perf_counter()
    # ParquetFile.read, not pq.read_table: the latter goes through pyarrow.dataset, whose
    # import pulls in pandas (0.4-0.7 s); the table read is the same
    parts = _unify([pq.ParquetFile(_chunk_path(out, c)).read().replace_schema_metadata(None)
                    for c in range(n_chunks)])
    table = pa.concat_tables(parts).combine_chunks()  # one layout, whatever the chunking
    del parts
    pool = pa.default_memory_pool()
    pool.release_unused()
    expect = np.repeat(np.arange(spec.n, dtype=np.int64), nc)
    if not np.array_equal(column_numpy(table, "sample"), expect):
        raise RuntimeError("campaign chunks do not add up to the design (a chunk is missing "
                           "or duplicated)")
    guard = campaign_guard(spec, design)
    table = table.replace_schema_metadata({"antiswing.format": FORMAT,
                                           "antiswing.design": sha,
                                           "antiswing.guard": guard["label"] if guard
                                           else "off"})
    summary = summarize_campaign(spec, design, table)
    t_fig = time.perf_counter()
    guard_label = guard["label"] if guard else None
    if painter is not None:  # the child draws while the results are written here
        painter.submit(table, summary, guard_label)
    atomic_write_bytes(out / "results.parquet", _parquet_bytes(table))
    atomic_write_bytes(out / "results.csv", _csv_bytes(table.replace_schema_metadata(None)))
    pool.release_unused()
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=2, allow_nan=False)
                      + "\n")
    atomic_write_text(out / "summary.md", summary_markdown(summary))
    if figures:
        if painter is not None:
            painter.wait()
        else:
            draw_figures(spec, design, table, summary, out, guard_label)
    fig_s = time.perf_counter() - t_fig
    worst = keep_worst_runs(spec, design, table, out, keep_worst) if keep_worst else []
    finalize_s = time.perf_counter() - t_fin

    import resource

    computed_runs = sum(t.size for t in tasks) * nc
    periods = computed_runs * spec.periods_per_run  # nominal: runs x t_final / T
    run = {
        "started_unix": started,
        "wall_s": time.perf_counter() - t_start,
        "execute_s": exec_s,
        "finalize_s": finalize_s,
        "figures_s": fig_s,
        "worker_pack_s": timing["pack_s"],
        "worker_run_packed_s": timing["run_s"],
        "write_chunks_s": timing["write_s"],
        "executor": f"dask {dask}" if dask else "local",
        "client_host": socket.gethostname(),
        "chunk_hosts": hosts,
        "chunk_size": chunk_size,
        "chunks": {"total": n_chunks, "resumed": len(done), "computed": len(tasks)},
        "runs_computed": computed_runs,
        "periods_nominal": periods,
        "periods_simulated": timing["periods"],
        "periods_per_s_execute": periods / exec_s if exec_s > 0 else None,
        "periods_per_s_run_packed": periods / timing["run_s"] if timing["run_s"] > 0
        else None,
        "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "versions": _versions(),
    }
    atomic_write_text(out / "run.json", json.dumps(run, indent=2) + "\n")
    return CampaignResult(out=out, table=table, summary=summary, run=run, worst=worst)


def _versions() -> dict:
    import numba
    import pyarrow
    import scipy

    from . import __version__

    return {"antiswing": __version__, "python": sys.version.split()[0],
            "numpy": np.__version__, "numba": numba.__version__, "scipy": scipy.__version__,
            "pyarrow": pyarrow.__version__}


def keep_worst_runs(spec: CampaignSpec, design: Design, table, out: Path, k: int) -> list:
    """Re-run the ``k`` rows of each controller with the smallest rail_margin (a run with
    no margin at all counts as worst; ties by sample index) with trajectories, and save
    ``worst/<controller>/rankNN-sampleNNNNNN.{npz,csv,png}`` and ``worst/index.json``.

    Each entry of the index records whether the re-run's metrics equal the row's bit for
    bit (they must: the same kernel runs the same numbers).
    """
    n, nc = spec.n, len(spec.controllers)
    margin = _as_grid(table, MARGIN, n, nc)
    keys = metric_keys()
    index = []
    for j, name in enumerate(spec.controllers):
        m = np.where(np.isfinite(margin[:, j]), margin[:, j], -np.inf)
        order = np.lexsort((np.arange(n), m))[:k]
        for rank, i in enumerate(order, start=1):
            i = int(i)
            scen = sample_scenario(spec.base, design, i)
            res = scen.simulate(name, record=True)
            row = table.slice(i * nc + j, 1).to_pylist()[0]
            same = all(row[key] == res.metrics[key] for key in keys)
            stem = out / "worst" / name / f"rank{rank:02d}-sample{i:06d}"
            res.to_npz(stem.with_suffix(".npz"))
            res.to_csv(stem.with_suffix(".csv"))
            res.plot(stem.with_suffix(".png"),
                     title=f"{spec.base.name} / {name}: sample {i} (rank {rank}, "
                           f"rail_margin {_fmt(row[MARGIN] * 1e3 if row[MARGIN] is not None else None)} mm)")
            values = {key: row[key] for key in design.keys}
            index.append({"controller": name, "rank": rank, "sample": i,
                          "seed": int(design.seeds[i]), "values": values,
                          MARGIN: row[MARGIN], "status": res.status,
                          "files": [str(stem.with_suffix(s).relative_to(out))
                                    for s in (".npz", ".csv", ".png")],
                          "command": "antiswing " + shlex.join(
                              rerun_args(spec, name, values, design.seeds[i])),
                          "rerun_matches_row": bool(same)})
            if not same:
                print(f"antiswing: warning: the re-run of sample {i} / {name} does not "
                      "reproduce its campaign row", file=sys.stderr)
    atomic_write_text(out / "worst" / "index.json", json.dumps(index, indent=2) + "\n")
    return index


# ----------------------------------------------------------------------------- CLI

def campaign_cli(args) -> int:
    """``antiswing campaign``: see :func:`run_campaign`; exit 0 when it completes (runs
    that left the rail or diverged are results), 2 on bad input."""
    from .scenario import parse_assignment

    overrides = {}
    for item in args.set or ():
        k, v = parse_assignment(item)
        overrides[k] = v
    # --guard [--guard-force-limit N]: the guard's one rule, as in every command
    from .guard import guard_overrides

    overrides.update(guard_overrides(bool(getattr(args, "guard", False)),
                                     getattr(args, "guard_force_limit", None), overrides))
    spec = build_spec(args.scenario, n=args.n, controllers=args.controllers,
                      vary=args.vary or (), sampler=args.sampler, seed=args.seed,
                      overrides=overrides, t_final=args.t_final,
                      mode=getattr(args, "mode", None))
    try:
        res = run_campaign(spec, args.out, resume=args.resume, dask=args.dask,
                           keep_worst=args.keep_worst or 0, chunk=args.chunk,
                           progress=True, overwrite=getattr(args, "overwrite", False))
    except KeyboardInterrupt:
        partial = partial_dir(args.out)
        where = partial if (partial / "manifest.json").is_file() else Path(args.out)
        if (where / "chunks").is_dir() and any((where / "chunks").glob("chunk-*.parquet")):
            print(f"antiswing: interrupted; the finished chunks are in {where}/chunks; "
                  "continue with the same command and --resume", file=sys.stderr)
        else:
            print("antiswing: interrupted before a chunk finished; nothing was written",
                  file=sys.stderr)
        return 130
    s = res.summary
    if s["campaign"].get("note"):
        print(f"antiswing: {s['campaign']['note']}")
    print(f"{spec.n} samples x {len(spec.controllers)} controllers "
          f"({res.run['wall_s']:.1f} s, {res.run['chunks']['resumed']} chunks resumed)"
          + (f", {s['campaign']['guard']['label']}" if s["campaign"].get("guard") else ""))
    for name, d in s["controllers"].items():
        v = d["violation"]
        print(f"  {name:10s} left the rail in {v['count']:6d}/{d['runs']} runs: "
              f"{_pct(v['rate'])} [{_pct(v['ci95'][0])}, {_pct(v['ci95'][1])}] (95% Wilson)")
    print(f"wrote {res.out}/results.parquet, results.csv, summary.md, summary.json, "
          "figures/, run.json" + (", worst/" if res.worst else ""))
    return 0
