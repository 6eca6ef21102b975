"""Regenerate the coverage table of docs/IDENTIFY.md.

Usage::

    nice -n 10 python docs/make_identify.py [--runs N] [--cache DIR]   # rewrite the block
    nice -n 10 python docs/make_identify.py --print ...                # print it instead

A campaign of synthetic logs with known truth: for run ``i`` of condition ``c`` a crane
is drawn by its own seeded numpy Generator (``[SEED, c, i]``) from the ranges in
:data:`RANGES`, a 4 s move at 500 Hz (PD law, initial swing drawn in [-5, 5] deg) is
simulated by antiswing's digital loop with the sensors of the condition (encoder
quantisation, Gaussian angle noise, angle counts; noise seed ``1000 + 10000 c + i``), and
``antiswing.identify.identify`` fits the measured channels (``x_measured``,
``theta_measured``) with exp1 as the base scenario.

Every interval method is evaluated on the same fits (the fit is the expensive part; an
interval method only needs the Jacobian and residuals at the optimum, which
``Identification.internals`` keeps): the library's two (``quantised``, the default, and
``gauss-newton``) through the library's own code, and, for the record of what was
tried, a Newey-West (Bartlett) sandwich with two bandwidth rules and a moving-block
bootstrap of the residuals (linearised).  The table gives, per parameter, the fraction of
runs whose 95 % interval contains the truth, with the Wilson 95 % interval of that
fraction, and the median relative half-width of the interval.  The block is written
between ``<!-- BEGIN coverage -->`` / ``<!-- END coverage -->``.

``--cache DIR`` keeps each run's record (``.npz``) there and reuses it, so that the
campaign can be stopped and resumed, or extended (a run's seeds do not depend on N);
delete the folder after changing ``identify``.
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from pathlib import Path

import numpy as np

DOC = Path(__file__).with_name("IDENTIFY.md")
SEED = 20261215
#: parameter -> (scenario key, low, high) of the drawn truths
RANGES = {
    "rope_length": ("plant.rope_length", 0.5, 1.2),
    "payload_mass": ("plant.payload_mass", 0.5, 2.0),
    "trolley_mass": ("plant.trolley_mass", 5.0, 9.0),
    "friction_static": ("friction.static", 1.0, 4.0),
    "friction_quadratic": ("friction.quadratic", -1.5, -0.2),
    "pivot_damping": ("plant.pivot_damping", 0.01, 0.1),
}
#: name -> sensor settings
CONDITIONS = {
    "encoder 10 um, angle noise 0.05 deg": {"sensors.encoder_resolution": 1e-5,
                                            "sensors.angle_noise_deg": 0.05},
    "encoder 0.1 mm, angle noise 0.2 deg, angle counts 0.05 deg": {
        "sensors.encoder_resolution": 1e-4, "sensors.angle_noise_deg": 0.2,
        "sensors.angle_resolution": 0.05},
}
#: runs per condition (``--runs``)
RUNS = 120
LEVEL = 0.95


def one_run(ci: int, i: int, sensors: dict):
    """Run ``i`` of condition ``ci``: its own generator (``[SEED, ci, i]``) draws the truth
    and the initial swing, its own noise seed the sensors; returns the record
    :func:`intervals` reads (the truth, the estimate and the fit at the optimum)."""
    import antiswing as asw
    from antiswing import identify as idf

    rng = np.random.default_rng([SEED, ci, i])
    truth = {k: float(rng.uniform(lo, hi)) for k, (_, lo, hi) in RANGES.items()}
    ov = {RANGES[k][0]: v for k, v in truth.items()}
    ov.update({"simulation.t_final": 4.0, "simulation.control_period": 0.002,
               "controller.kind": "pd", "initial.swing_deg": float(rng.uniform(-5, 5)),
               "simulation.seed": 1000 + 10_000 * ci + i, **sensors})
    cols = asw.load_scenario("exp1", ov).simulate().columns()
    log = idf.Log(time=cols["time"], force=cols["force"], x=cols["x_measured"],
                  theta=cols["theta_measured"])
    base = asw.load_scenario("exp1", {"simulation.control_period": 0.002})
    res = idf.identify(log, base, level=LEVEL)
    k = len(RANGES)
    it = res.internals
    return {"truth": np.array([truth[n] for n in RANGES]), "estimate": res.estimate[:k],
            "estimate_all": res.estimate, "jac": it["jac"], "residuals": it["residuals"],
            "scale": it["scale"], "blocks": np.array(it["blocks"]), "dof": it["dof"],
            "lower": res.lower[:k], "upper": res.upper[:k], "weights": it["weights"],
            "fitted": it["fitted"], "x_log": log.x, "theta_log": log.theta,
            "starts": it["starts"], "lag1": np.array(it["lag1"]), "cost1": np.array(it["cost1"])}


def record(ci: int, i: int, sensors: dict, cache: Path | None):
    """:func:`one_run`, through the cache folder if one is given (a record there is the
    same run: same seeds, same code; delete the folder after changing identify)."""
    if cache is None:
        return one_run(ci, i, sensors)
    f = cache / f"c{ci}_r{i:04d}.npz"
    if f.exists():
        with np.load(f) as z:
            return {k: z[k] for k in z.files}
    rec = one_run(ci, i, sensors)
    tmp = f.with_suffix(".tmp.npz")
    np.savez(tmp, **rec)
    tmp.replace(f)
    return rec


def _gn(rec):
    """``s^2 (J^T J)^-1``: white errors (the library's ``gauss-newton``)."""
    J, r = rec["jac"], rec["residuals"]
    return float(r @ r) / float(rec["dof"]) * np.linalg.inv(J.T @ J)


def _quantised(rec):
    """The library's default (:func:`antiswing.identify.quantised_covariance`)."""
    from antiswing.identify import quantised_covariance

    blocks = [tuple(int(v) for v in b) for b in rec["blocks"]]
    chans = [(rec["x_log"], rec["fitted"][:, 0]), (rec["theta_log"], rec["fitted"][:, 1])]
    J = rec["jac"]
    return quantised_covariance(J, rec["residuals"], rec["weights"], blocks, chans,
                                np.linalg.inv(J.T @ J))[0]


def _bartlett(rec, bandwidth):
    """Newey-West sandwich: Bartlett weights over the scores ``J_t r_t``, lags within
    each channel, ``bandwidth(r, n)`` lags per channel."""
    J, r = rec["jac"], rec["residuals"]
    g = J * r[:, None]
    meat = np.zeros((J.shape[1],) * 2)
    for a, b in rec["blocks"]:
        gb = g[a:b]
        L = bandwidth(r[a:b], b - a)
        S = gb.T @ gb
        for lag in range(1, L + 1):
            G = gb[lag:].T @ gb[:-lag]
            S += (1.0 - lag / (L + 1.0)) * (G + G.T)
        meat += S
    B = np.linalg.inv(J.T @ J)
    return B @ meat @ B * (r.size / float(rec["dof"]))


def _nw_rule(r, n):
    return max(1, int(4.0 * (n / 100.0) ** (2.0 / 9.0)))


def _iat_rule(r, n):
    """The earlier attempt's: twice the integrated autocorrelation time of the residuals
    (Geyer's initial positive sequence), at least the Newey-West rule, at most n/4."""
    c = r - r.mean()
    var = float(c @ c) / n
    if var <= 0.0:
        return _nw_rule(r, n)
    f = np.fft.rfft(c, 2 * n)
    acf = np.fft.irfft(f * np.conj(f))[: n // 4 + 1] / (n * var)
    stop = np.flatnonzero(acf[1:] <= 0.0)
    tau = 1.0 + 2.0 * float(np.sum(acf[1: 1 + (stop[0] if stop.size else acf.size - 1)]))
    return int(min(max(_nw_rule(r, n), np.ceil(2.0 * tau)), n // 4))


def _block_bootstrap(rec, length=50, draws=200):
    """Moving-block bootstrap of the residuals (blocks of ``length`` rows within each
    channel, centred), linearised: ``delta* = (J^T J)^-1 J^T r*``; seeded."""
    J, r = rec["jac"], rec["residuals"]
    rng = np.random.default_rng([SEED, 7])
    P = np.linalg.solve(J.T @ J, J.T)
    D = np.empty((draws, J.shape[1]))
    for i in range(draws):
        rs = np.empty_like(r)
        for a, b in rec["blocks"]:
            n = b - a
            starts = rng.integers(a, b - length + 1, -(-n // length))
            idx = (starts[:, None] + np.arange(length)).ravel()[:n]
            rs[a:b] = r[idx] - r[a:b].mean()
        D[i] = P @ rs
    return np.cov(D.T)


#: interval methods compared: name -> covariance (scaled coordinates) of a record
METHODS = {
    "gauss-newton (white errors; before)": _gn,
    "quantised (library default; after)": _quantised,
    "Newey-West, bandwidth 4 (n/100)^(2/9)": lambda rec: _bartlett(rec, _nw_rule),
    "Newey-West, bandwidth 2 x IAT (earlier attempt)": lambda rec: _bartlett(rec, _iat_rule),
    "moving-block bootstrap, 50 rows, 200 draws": _block_bootstrap,
}


def evaluate(recs):
    """Per method: hits and relative half-widths per parameter (arrays over runs)."""
    from scipy.stats import norm

    z = float(norm.ppf(0.5 + LEVEL / 2.0))
    k = len(RANGES)
    out = {}
    for name, cov_of in METHODS.items():
        hits = np.zeros((len(recs), k), dtype=bool)
        width = np.zeros((len(recs), k))
        for i, rec in enumerate(recs):
            se = np.sqrt(np.diag(cov_of(rec)))[:k] * rec["scale"][:k]
            err = np.abs(rec["estimate"] - rec["truth"])
            hits[i] = err <= z * se
            width[i] = z * se / np.abs(rec["truth"])
        out[name] = (hits, width)
    return out


def table(runs: int = RUNS, cache: Path | None = None) -> str:
    from antiswing.stats import wilson_interval

    lines = []
    t0 = time.perf_counter()
    total = 0
    summary = []
    before, after = list(METHODS)[:2]
    for ci, (name, sensors) in enumerate(CONDITIONS.items()):
        recs = []
        for i in range(runs):
            recs.append(record(ci, i, sensors, cache))
            print(f"{name}: {i + 1}/{runs}", file=sys.stderr, flush=True)
        total += runs
        ev = evaluate(recs)
        restarted = sum(int(r.get("starts", 1)) > 1 for r in recs)
        lines += [f"**{name}** ({runs} logs, nominal level {LEVEL:.0%}; {restarted} "
                  "fit(s) restarted from other starting points)", "",
                  "| parameter | coverage before | Wilson 95 % | coverage after | "
                  "Wilson 95 % | median rel. half-width before | after |",
                  "|---|---|---|---|---|---|---|"]
        hb, wb = ev[before]
        ha, wa = ev[after]
        for j, k in enumerate(RANGES):
            cells = []
            for h in (hb, ha):
                c = int(h[:, j].sum())
                lo, hi = wilson_interval(c, runs)
                cells += [f"{c}/{runs} = {c / runs:.2f}", f"[{lo:.2f}, {hi:.2f}]"]
            lines.append(f"| {k} | " + " | ".join(cells) + f" | {np.median(wb[:, j]):.2g} "
                         f"| {np.median(wa[:, j]):.2g} |")
        lines.append("")
        for m, (h, w) in ev.items():
            cov = h.mean(axis=0)
            wil = [wilson_interval(int(c), runs) for c in h.sum(axis=0)]
            below = sum(hi < LEVEL for _, hi in wil)
            ratio = np.median(w / wb, axis=0)
            summary.append(f"| {name} | {m} | {cov.min():.2f}-{cov.max():.2f} | {below} | "
                           f"{ratio.min():.2f}-{ratio.max():.2f} |")
    lines += ["All methods on the same fits (coverage over the six parameters; a parameter "
              f"counts as *below* when the Wilson interval's top is under {LEVEL:.2f}; "
              "the width ratio is the median over runs of the half-width over "
              "Gauss-Newton's, per parameter):", "",
              "| sensors | interval method | coverage (6 parameters) | below nominal | "
              "half-width / Gauss-Newton |", "|---|---|---|---|---|", *summary, ""]
    wall = time.perf_counter() - t0
    lines.append(f"{total} logs, seed {SEED}; this table: {wall:.0f} s wall"
                 + (" (fits read from the cache)" if cache is not None else "") + ".")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--print", action="store_true", help="print the block, do not write")
    ap.add_argument("--runs", type=int, default=RUNS, help="logs per condition; default "
                    "%(default)s")
    ap.add_argument("--cache", type=Path, default=None, help="folder for the runs' records "
                    "(reused when present)")
    args = ap.parse_args(argv)
    if args.cache is not None:
        args.cache.mkdir(parents=True, exist_ok=True)
    block = table(args.runs, args.cache)
    if args.print:
        print(block)
        return 0
    text = DOC.read_text()
    new, n = re.subn(r"(<!-- BEGIN coverage -->\n).*?(<!-- END coverage -->)",
                     lambda m: m.group(1) + block + "\n" + m.group(2), text, flags=re.S)
    if n != 1:
        print("docs/IDENTIFY.md has no coverage markers", file=sys.stderr)
        return 1
    DOC.write_text(new)
    return 0


if __name__ == "__main__":
    sys.exit(main())
