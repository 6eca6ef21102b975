"""The campaign statistics without scipy.stats give scipy.stats's numbers bit for bit.

antiswing.stats (and the Latin hypercube of antiswing.campaign) write out the few pieces
of scipy.stats a campaign uses, so that a campaign does not pay scipy.stats's import
(0.8-2.4 s).  Each is pinned here against scipy.stats itself (importing it is fine in a
test): exact equality of the floats, not a tolerance, because the campaign files must not
change by a bit.
"""

from __future__ import annotations

import subprocess
import sys
import warnings

import numpy as np
import pytest
from scipy import stats
from scipy.stats import qmc

from antiswing.campaign import latin_hypercube
from antiswing.stats import (
    binom_two_sided_p,
    bootstrap_mean_ci,
    paired_mean_difference,
    spearman,
    violation_table,
    wilson_interval,
)


def test_binomial_test_equals_scipy_for_every_k_up_to_n_150_and_at_random_large_n():
    cases = [(k, n) for n in range(1, 151) for k in range(n + 1)]
    rng = np.random.default_rng(5)
    for n in rng.integers(151, 20_000, 40):
        cases += [(int(k), int(n)) for k in rng.integers(0, n + 1, 4)]
        cases += [(0, int(n)), (int(n), int(n)), (int(n) // 2, int(n))]
    mismatches = [(k, n) for k, n in cases
                  if binom_two_sided_p(k, n) != float(stats.binomtest(k, n, 0.5).pvalue)]
    assert mismatches == []


def test_mcnemar_p_is_scipys_binomial_test_on_the_discordant_pairs():
    rng = np.random.default_rng(11)
    va, vb = rng.random(500) < 0.3, rng.random(500) < 0.2
    t = violation_table(va, vb)
    disc = t["only_a"] + t["only_b"]
    assert disc > 0
    assert t["mcnemar_p"] == min(1.0, float(stats.binomtest(t["only_a"], disc, 0.5).pvalue))


@pytest.mark.parametrize("case", range(40))
def test_bootstrap_interval_equals_scipy_bootstrap(case):
    rng = np.random.default_rng(case)
    n = int(rng.choice([2, 3, 4, 9, 40, 333, 2500, 5200]))
    d = rng.normal(size=n) * float(rng.choice([1e-6, 1.0, 1e4])) + float(rng.normal())
    if case % 4 == 0:
        d = np.round(d, 1)  # ties, and resampled means equal to the mean
    method = "BCa" if n <= 5000 else "percentile"
    if case % 6 == 1:
        method = "percentile"
    R = int(rng.choice([50, 999, 2000]))
    batch = max(1, int(4e6 // n)) if case % 3 else max(1, R // 3)  # several batches too
    conf = float(rng.choice([0.9, 0.95, 0.99]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = stats.bootstrap((d,), np.mean, n_resamples=R, batch=batch, vectorized=True,
                              confidence_level=conf, method=method,
                              rng=np.random.default_rng(1000 + case))
        ours = bootstrap_mean_ci(d, R, batch, conf, method, np.random.default_rng(1000 + case))
    want = (float(ref.confidence_interval.low), float(ref.confidence_interval.high))
    assert np.array_equal(np.array(ours), np.array(want), equal_nan=True), (ours, want)


def test_paired_mean_difference_ci_is_scipys_bootstrap_of_the_differences():
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=300), rng.normal(size=300)
    a[::17] = np.nan  # left out, as the pairs where a metric does not exist
    got = paired_mean_difference(a, b, np.random.default_rng(8))
    ok = np.isfinite(a) & np.isfinite(b)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = stats.bootstrap((a[ok] - b[ok],), np.mean, n_resamples=2000,
                              batch=max(1, int(4e6 // ok.sum())), vectorized=True,
                              method="BCa", rng=np.random.default_rng(8))
    assert got["ci"] == [float(ref.confidence_interval.low),
                         float(ref.confidence_interval.high)]
    assert got["pairs"] == int(ok.sum())


@pytest.mark.parametrize("case", range(60))
def test_spearman_equals_scipy(case):
    rng = np.random.default_rng(case)
    n = int(rng.integers(3, 600))
    x = rng.normal(size=n)
    y = float(rng.normal()) * x + rng.normal(size=n)
    if case % 3 == 0:  # ties in both
        x, y = np.round(x, 1), np.round(y)
    assert spearman(x, y) == float(stats.spearmanr(x, y).statistic)


@pytest.mark.parametrize("confidence", [0.5, 0.8, 0.9, 0.95, 0.99, 0.999])
def test_wilson_z_is_scipys_normal_quantile(confidence):
    # the interval from the normal quantile of scipy.stats, written out here
    z = float(stats.norm.ppf(0.5 + 0.5 * confidence))
    for k, n in [(0, 1), (1, 1), (3, 20), (0, 2000), (17, 2000), (2000, 2000)]:
        p, z2 = k / n, z * z
        denom = 1.0 + z2 / n
        center = (p + z2 / (2.0 * n)) / denom
        half = z * np.sqrt(p * (1.0 - p) / n + z2 / (4.0 * n * n)) / denom
        lo = 0.0 if k == 0 else max(0.0, center - half)
        hi = 1.0 if k == n else min(1.0, center + half)
        assert wilson_interval(k, n, confidence) == (lo, hi)


def test_tabulated_normal_quantiles_are_ndtris():
    from scipy.special import ndtri

    from antiswing.stats import NORMAL_QUANTILES, normal_quantile

    assert 0.5 + 0.5 * 0.95 in NORMAL_QUANTILES  # the key the 95 % intervals look up
    for q, z in NORMAL_QUANTILES.items():
        assert z == float(ndtri(q)) == float(stats.norm.ppf(q))
    assert normal_quantile(0.9) == float(stats.norm.ppf(0.9))


@pytest.mark.parametrize("d,n", [(1, 1), (1, 2), (2, 7), (3, 100), (6, 2000)])
def test_latin_hypercube_equals_scipy_qmc(d, n):
    for seed in range(5):
        ours, theirs = (np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(3,)))
                        for _ in range(2))
        assert (latin_hypercube(d, n, ours).tobytes()
                == qmc.LatinHypercube(d=d, rng=theirs).random(n).tobytes())


def test_a_campaign_does_not_import_scipy_stats_pandas_or_matplotlib_in_its_process(tmp_path):
    """The statistics and the Latin hypercube design run without scipy.stats, the chunk
    read-back without pandas; the figures are drawn in a child process."""
    code = (
        "import sys\n"
        "from antiswing.campaign import build_spec, run_campaign\n"
        "spec = build_spec('exp1', n=3, controllers='adaptive,smc',\n"
        "                  vary=('plant.payload_mass=0.5:2',), sampler='lhs', seed=1,\n"
        "                  overrides={}, t_final=0.5)\n"
        f"run_campaign(spec, {str(tmp_path / 'c')!r}, progress=False)\n"
        "print(sorted(m for m in ('scipy.stats', 'pandas', 'matplotlib')\n"
        "             if m in sys.modules))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip().splitlines()[-1] == "[]"
    assert (tmp_path / "c" / "figures" / "ecdf.png").stat().st_size > 10_000
    assert (tmp_path / "c" / "figures" / "violation_map.png").stat().st_size > 10_000
