"""Statistics of paired campaigns: proportions, quantiles, paired differences, rank
correlation.

Every function takes plain numpy arrays and returns plain Python numbers (``None`` for a
quantity that does not exist, never NaN), so its output goes straight into JSON.

* :func:`wilson_interval`: the Wilson score interval of a binomial proportion.
* :func:`quantile_summary`: count, mean and the 5/25/50/75/95 % quantiles of the finite
  values.
* :func:`paired_mean_difference`: mean of ``a - b`` over the pairs where both exist, with a
  bootstrap confidence interval (:func:`bootstrap_mean_ci`, seeded).
* :func:`violation_table`: the 2x2 table of paired binary outcomes (both, only A, only B,
  neither) and McNemar's exact test on the discordant pairs (:func:`binom_two_sided_p`).
* :func:`spearman`: Spearman's rank correlation over the finite pairs.

None of them imports :mod:`scipy.stats`: its import costs 0.8 s of CPU on a quiet machine
(2.4 s under load), more than a whole small campaign, because it builds the docstrings
of every distribution.  The few pieces used here are written out from scipy 1.17's own
code (same operations in the same order, so the same bits: ``tests/test_stats.py`` pins
each against :mod:`scipy.stats`), with the special functions taken from
:mod:`scipy.special` (0.06 s once numba has loaded :mod:`scipy.linalg`).
"""

from __future__ import annotations

import math
import warnings

import numpy as np

#: Quantile levels reported for every numeric metric.
QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)

#: Above this many pairs the bootstrap uses the percentile method instead of BCa: BCa's
#: jackknife costs O(n^2), and for such n the two intervals of a mean agree closely.
BCA_MAX_PAIRS = 5000


def _num(v) -> float | None:
    """A finite float, or None."""
    v = float(v)
    return v if math.isfinite(v) else None


def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion ``k / n``.

    Parameters
    ----------
    k : int
        Number of successes (e.g. runs that left the rail), ``0 <= k <= n``.
    n : int
        Number of trials, ``n >= 1``.
    confidence : float
        Two-sided confidence level, in (0, 1).

    Returns
    -------
    (low, high) : tuple of float
        ``(p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)`` with ``p = k/n`` and
        ``z`` the ``(1 + confidence)/2`` normal quantile; always inside [0, 1].
    """
    if n < 1 or not 0 <= k <= n:
        raise ValueError(f"wilson_interval needs 0 <= k <= n and n >= 1, got k={k}, n={n}")
    z = normal_quantile(0.5 + 0.5 * confidence)
    p = k / n
    z2 = z * z
    denom = 1.0 + z2 / n
    center = (p + z2 / (2.0 * n)) / denom
    half = z * math.sqrt(p * (1.0 - p) / n + z2 / (4.0 * n * n)) / denom
    # the bounds at k = 0 and k = n are exactly 0 and 1 (not 1 - 1 ulp)
    lo = 0.0 if k == 0 else max(0.0, center - half)
    hi = 1.0 if k == n else min(1.0, center + half)
    return lo, hi


#: ``scipy.special.ndtri`` at the quantile levels every campaign asks for (0.975: the
#: two-sided 95 % intervals), so that a campaign whose other statistics need no special
#: function does not import scipy.special (0.15-0.2 s); ``tests/test_stats.py`` pins each
#: to ndtri's own value.
NORMAL_QUANTILES = {0.975: 1.959963984540054}


def normal_quantile(q: float) -> float:
    """The standard normal quantile at ``q``: ``scipy.stats.norm.ppf(q)``, which is
    ``scipy.special.ndtri(q)`` bit for bit (from :data:`NORMAL_QUANTILES` when there)."""
    z = NORMAL_QUANTILES.get(q)
    if z is None:
        from scipy.special import ndtri

        z = float(ndtri(q))
    return z


def quantile_summary(values: np.ndarray, probs=QUANTILES) -> dict:
    """Count, mean and quantiles of the finite entries of ``values``.

    Non-finite entries (a metric that does not exist for that run, stored as NaN) are
    left out; ``count`` says how many were used.  Quantiles use numpy's default (linear)
    interpolation.  The keys are ``count``, ``mean``, ``min``, ``max`` and ``q05``,
    ``q25``, ``q50``, ``q75``, ``q95`` (``None`` when there is no finite value).
    """
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    out: dict = {"count": int(v.size)}
    if v.size == 0:
        out.update({"mean": None, "min": None, "max": None})
        out.update({f"q{round(100 * q):02d}": None for q in probs})
        return out
    out["mean"] = _num(np.mean(v))
    out["min"] = _num(v.min())
    out["max"] = _num(v.max())
    qs = np.quantile(v, probs)
    out.update({f"q{round(100 * q):02d}": _num(x) for q, x in zip(probs, qs, strict=True)})
    return out


def n_resamples_for(n: int) -> int:
    """Bootstrap resamples used for ``n`` pairs: 2000, fewer above 10,000 pairs (at least
    500) so that one interval costs at most ~2e7 resampled values."""
    return 2000 if n <= 10_000 else max(500, int(2e7 // n))


def paired_mean_difference(a: np.ndarray, b: np.ndarray, rng: np.random.Generator,
                           confidence: float = 0.95) -> dict:
    """Mean of the paired differences ``a - b`` with a bootstrap confidence interval.

    Parameters
    ----------
    a, b : ndarray, shape (n,)
        The same metric for the same samples under two controllers; pairs where either is
        not finite are left out.
    rng : numpy.random.Generator
        Seeded generator for :func:`bootstrap_mean_ci` (reproducible intervals).
    confidence : float
        Two-sided confidence level.

    Returns
    -------
    dict
        ``pairs`` (number used), ``mean`` (mean of a - b, in the metric's unit), ``ci``
        ``[low, high]`` (``None`` with fewer than 2 pairs; ``[mean, mean]`` when every
        difference is the same), ``method`` (``BCa`` up to :data:`BCA_MAX_PAIRS` pairs,
        else ``percentile``) and ``n_resamples``.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    ok = np.isfinite(a) & np.isfinite(b)
    d = a[ok] - b[ok]
    n = int(d.size)
    method = "BCa" if n <= BCA_MAX_PAIRS else "percentile"
    R = n_resamples_for(n)
    out = {"pairs": n, "mean": None, "ci": None, "method": method, "n_resamples": R}
    if n == 0:
        return out
    mean = float(np.mean(d))
    out["mean"] = _num(mean)
    if n < 2:
        return out
    if np.all(d == d[0]):
        out["ci"] = [out["mean"], out["mean"]]
        return out
    batch = max(1, int(4e6 // n))
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        lo, hi = bootstrap_mean_ci(d, R, batch, confidence, method, rng)
    out["ci"] = [_num(lo), _num(hi)]
    return out


def bootstrap_mean_ci(d: np.ndarray, n_resamples: int, batch: int, confidence: float,
                      method: str, rng: np.random.Generator) -> tuple[float, float]:
    """Two-sided bootstrap confidence interval of the mean of ``d``.

    The same numbers as ``scipy.stats.bootstrap((d,), np.mean, n_resamples=n_resamples,
    batch=batch, vectorized=True, confidence_level=confidence, method=method, rng=rng)
    .confidence_interval`` (scipy 1.17; pinned by ``tests/test_stats.py``), without
    importing :mod:`scipy.stats`: resamples of ``rng.integers(0, n, (batch, n))`` rows,
    their means, then the percentile interval or the bias-corrected and accelerated
    (BCa) one (Efron & Tibshirani 1993, eqs. 14.14-14.15: z0 from the share of resampled
    means below the mean, the acceleration from the jackknife means), read off the sorted
    resampled means by linear interpolation (Hyndman & Fan's type 7).

    Parameters
    ----------
    d : ndarray, shape (n,)
        Finite values, n >= 2.
    n_resamples, batch : int
        Resamples, drawn ``batch`` at a time (the batching fixes the draws' order).
    confidence : float
        Two-sided confidence level, in (0, 1).
    method : {"BCa", "percentile"}
    rng : numpy.random.Generator
        Advanced by the draws.

    Returns
    -------
    (low, high) : tuple of float
        NaN where BCa is undefined (a degenerate bootstrap distribution).
    """
    from scipy.special import ndtr, ndtri

    d = np.asarray(d, dtype=float)
    n = d.shape[-1]
    theta_b = []
    for k in range(0, n_resamples, batch):
        i = rng.integers(0, n, size=(min(batch, n_resamples - k), n), dtype=np.int64)
        theta_b.append(np.mean(d[..., i], axis=-1))
    theta_b = np.concatenate(theta_b, axis=-1)
    alpha = (1 - confidence) / 2
    if method.lower() == "bca":
        theta_hat = np.expand_dims(np.mean(d, axis=-1), axis=-1)
        below = np.count_nonzero(theta_b < theta_hat, axis=-1) + np.count_nonzero(
            theta_b <= theta_hat, axis=-1)
        z0 = ndtri(np.asarray(np.asarray(below).astype(theta_hat.dtype)
                              / (2 * theta_b.shape[-1]), dtype=theta_hat.dtype))
        # the acceleration from the jackknife means: row r of a block leaves out
        # observation k + r (the same blocks as scipy, so the same sums)
        theta_i = []
        for k in range(0, n, batch):
            rows = min(batch, n - k)
            keep = np.ones((rows, n), dtype=bool)
            np.fill_diagonal(keep[:, k:k + rows], False)
            idx = np.broadcast_to(np.arange(n), (rows, n))[keep].reshape((rows, n - 1))
            theta_i.append(np.mean(d[..., idx], axis=-1))
        theta_i = np.concatenate(theta_i, axis=-1)
        nj = float(theta_i.shape[-1])
        U = (nj - 1) * (np.mean(theta_i, axis=-1, keepdims=True) - theta_i)
        num = np.sum(U**3, axis=-1) / nj**3
        den = np.sum(U**2, axis=-1) / nj**2
        a_hat = 1 / 6 * sum([num]) / sum([den])**(3 / 2)
        z_alpha = float(ndtri(alpha))
        num1 = z0 + z_alpha
        num2 = z0 + -z_alpha
        p = np.stack((ndtr(z0 + num1 / (1 - a_hat * num1)),
                      ndtr(z0 + num2 / (1 - a_hat * num2))), axis=-1)
    else:
        a = np.asarray(alpha, dtype=theta_b.dtype)
        p = np.stack((a, 1 - a), axis=-1)
    return tuple(float(v) for v in _quantile_linear(theta_b, p))


def _quantile_linear(x: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Quantiles ``p`` of the 1-d ``x`` by linear interpolation between order statistics
    (``scipy.stats.quantile(x, p)``'s default, Hyndman & Fan type 7, with its operations);
    NaN for a ``p`` outside [0, 1] or NaN."""
    y = np.sort(x, axis=-1)
    n = np.asarray([y.shape[-1]], dtype=y.dtype)
    bad = (p > 1) | (p < 0) | np.isnan(p)
    p = np.where(bad, 0.5, p)
    jg = p * n + (1 - p)
    jp1 = jg // 1
    j = jp1 - 1
    g = jg % 1
    g = np.where(j < 0, 0.0, g)
    j = np.clip(j, 0., n - 1)
    jp1 = np.clip(jp1, 0., n - 1)
    res = (1 - g) * y[j.astype(np.int64)] + g * y[jp1.astype(np.int64)]
    return np.where(bad, np.nan, res)


def violation_table(va: np.ndarray, vb: np.ndarray) -> dict:
    """Paired binary outcomes of two controllers on the same samples.

    Parameters
    ----------
    va, vb : ndarray of bool, shape (n,)
        Outcome (e.g. "left the rail") of A and of B on each sample.

    Returns
    -------
    dict
        ``both``, ``only_a``, ``only_b``, ``neither`` (counts) and ``mcnemar_p``: the
        two-sided exact McNemar p-value (binomial test of ``only_a`` out of ``only_a +
        only_b`` against 1/2; 1.0 when there is no discordant pair).
    """
    va = np.asarray(va, dtype=bool)
    vb = np.asarray(vb, dtype=bool)
    only_a = int(np.sum(va & ~vb))
    only_b = int(np.sum(~va & vb))
    disc = only_a + only_b
    p = 1.0 if disc == 0 else binom_two_sided_p(only_a, disc)
    return {"both": int(np.sum(va & vb)), "only_a": only_a, "only_b": only_b,
            "neither": int(np.sum(~va & ~vb)), "mcnemar_p": min(1.0, p)}


def spearman(x: np.ndarray, y: np.ndarray) -> float | None:
    """Spearman's rho between ``x`` and ``y`` over the pairs where both are finite
    (``None`` with fewer than 3 pairs or a constant input)."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 3 or np.all(x[ok] == x[ok][0]) or np.all(y[ok] == y[ok][0]):
        return None
    # scipy.stats.spearmanr's steps: average ranks column by column, then np.corrcoef
    ranked = np.apply_along_axis(_average_ranks, 0, np.column_stack((x[ok], y[ok])))
    return _num(np.corrcoef(ranked, rowvar=False)[1, 0])


def _average_ranks(v: np.ndarray) -> np.ndarray:
    """Ranks 1..n of ``v``, ties given the mean of their ranks (``scipy.stats.rankdata``'s
    default): exact halves, so the same floats whatever the sort."""
    order = np.argsort(v, kind="mergesort")
    s = v[order]
    start = np.flatnonzero(np.concatenate(([True], s[1:] != s[:-1])))
    count = np.diff(start, append=s.size)
    ranks = np.empty(v.size, dtype=float)
    ranks[order] = np.repeat(start + (count + 1) / 2.0, count)
    return ranks


def binom_two_sided_p(k: int, n: int, p: float = 0.5) -> float:
    """Two-sided exact binomial test p-value of ``k`` successes in ``n`` trials.

    ``scipy.stats.binomtest(k, n, p).pvalue`` (scipy 1.17; pinned by
    ``tests/test_stats.py``): the probability of every outcome no more likely than ``k``
    (relative slack 1e-7), found by scipy's binary search on the far side of the mode,
    with the binomial pmf, cdf and sf of :mod:`scipy.special` (the ufuncs behind
    ``scipy.stats.binom``).  Falls back to :func:`scipy.stats.binomtest` when those
    ufuncs are missing (another scipy).
    """
    try:
        from scipy.special._ufuncs import _binom_cdf, _binom_pmf, _binom_sf
    except ImportError:  # pragma: no cover - another scipy: the slow, same answer
        from scipy.stats import binomtest

        return float(binomtest(k, n, p).pvalue)

    def pmf(x):  # rv_discrete.pmf: 0 off the support 0..n
        return 0.0 if not 0 <= x <= n else float(
            np.clip(_binom_pmf(float(x), float(n), p), 0, 1))

    def cdf(x):  # rv_discrete.cdf: 0 below the support, 1 from n on
        x = math.floor(x)
        return 0.0 if x < 0 else 1.0 if x >= n else float(
            np.clip(_binom_cdf(float(x), float(n), p), 0, 1))

    def sf(x):  # rv_discrete.sf: 1 below the support, 0 from n on
        x = math.floor(x)
        return 1.0 if x < 0 else 0.0 if x >= n else float(
            np.clip(_binom_sf(float(x), float(n), p), 0, 1))

    def search(a, d, lo, hi):  # scipy.stats._binomtest._binary_search_for_binom_tst
        while lo < hi:
            mid = lo + (hi - lo) // 2
            midval = a(mid)
            if midval < d:
                lo = mid + 1
            elif midval > d:
                hi = mid - 1
            else:
                return mid
        return lo if a(lo) <= d else lo - 1

    d = pmf(k)
    rerr = 1 + 1e-7
    if k == p * n:
        return 1.0
    if k < p * n:
        ix = search(lambda x1: -pmf(x1), -d * rerr, float(math.ceil(p * n)), n)
        y = n - ix + int(d * rerr == pmf(ix))
        pval = cdf(k) + sf(n - y)
    else:
        ix = search(pmf, d * rerr, 0, float(math.floor(p * n)))
        y = ix + 1
        pval = cdf(y - 1) + sf(k - 1)
    return min(1.0, pval)
