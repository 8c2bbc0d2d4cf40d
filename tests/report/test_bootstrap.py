"""bootstrap_ci: against a loop over resamples, against the normal interval
of a large sample, on a skewed sample whose interval is known exactly, and
its degenerate cases; and the interval summarize reports over runs."""

import math

import numpy as np
import pytest

from dmarl_jax.report import metrics as M


def quantile(sorted_values, q):
    """The q-quantile of sorted values, interpolating linearly between the order statistics at
    positions floor(h) and floor(h) + 1, h = (n - 1) q (the usual sample quantile)."""
    n = len(sorted_values)
    h = (n - 1) * q
    i = math.floor(h)
    if i + 1 >= n:
        return sorted_values[n - 1]
    return sorted_values[i] + (h - i) * (sorted_values[i + 1] - sorted_values[i])


def loop_ci(x, n_boot, level, seed):
    """Percentile bootstrap: resample b is row b of the [n_boot, n] indices drawn uniformly from
    0..n-1 by numpy's default_rng(seed); its mean is one bootstrap mean; the interval is the
    (1 - level) / 2 and (1 + level) / 2 quantiles of the n_boot means."""
    n = len(x)
    idx = np.random.default_rng(seed).integers(0, n, size=(n_boot, n))
    means = []
    for b in range(n_boot):
        total = 0.0
        for j in range(n):
            total += float(x[idx[b, j]])
        means.append(total / n)
    means.sort()
    return quantile(means, (1 - level) / 2), quantile(means, (1 + level) / 2)


@pytest.mark.parametrize("n, n_boot, level, seed", [(37, 500, 0.9, 3), (5, 300, 0.95, 0), (120, 200, 0.5, 11)])
def test_matches_a_loop_over_resamples(n, n_boot, level, seed):
    x = np.random.default_rng(100 + n).exponential(3.0, size=n)
    lo, hi = M.bootstrap_ci(x, n_boot=n_boot, level=level, seed=seed)
    want_lo, want_hi = loop_ci(x, n_boot, level, seed)
    assert lo == pytest.approx(want_lo, rel=1e-12) and hi == pytest.approx(want_hi, rel=1e-12)
    assert lo < hi


def test_default_resamples_and_seed():
    x = np.random.default_rng(5).normal(size=30)
    assert M.bootstrap_ci(x) == pytest.approx(loop_ci(x, 2000, 0.95, 0), rel=1e-12)
    assert M.bootstrap_ci(x, seed=1) == pytest.approx(loop_ci(x, 2000, 0.95, 1), rel=1e-12)
    assert M.bootstrap_ci(x, seed=1) != M.bootstrap_ci(x, seed=0)


@pytest.mark.parametrize("level, z", [(0.95, 1.959964), (0.5, 0.6744898)])
@pytest.mark.parametrize("n_boot, tol", [(2000, 0.25), (20000, 0.1)])
def test_normal_sample_gives_the_normal_interval(level, z, n_boot, tol):
    # The bootstrap means of a sample x of n = 100 have mean x.mean() and standard deviation
    # se = x.std() / sqrt(n) (ddof 0) exactly, and are very nearly normal for a normal sample, so the
    # interval is x.mean() +/- z se. The Monte Carlo error of an endpoint, the p-quantile of n_boot
    # means, is about sqrt(p (1 - p) / n_boot) / phi(z) se: 0.06 se for p = 0.025 and 2,000 resamples,
    # 0.02 se for 20,000; tol is four of those or more. Averaging over the wrong axis of the
    # [n_boot, n] resamples would shrink the half-width by sqrt(n / n_boot) (an error of 1.5 se).
    for data_seed in range(3):
        x = np.random.default_rng(data_seed).normal(10.0, 2.0, size=100)
        se = x.std() / math.sqrt(x.size)
        lo, hi = M.bootstrap_ci(x, n_boot=n_boot, level=level, seed=data_seed)
        assert abs(lo - (x.mean() - z * se)) < tol * se
        assert abs(hi - (x.mean() + z * se)) < tol * se


def test_skewed_sample_interval_is_known_exactly():
    # x = nine 0s and one 10: a bootstrap mean is the number of times the 10 is drawn, Binomial(10, 0.1).
    # P(0) = 0.349 > 0.025, so the 2.5% quantile is 0. P(<= 2) = 0.930 and P(<= 3) = 0.987: the 97.5%
    # quantile of 2,000 means, order statistics 1949 and 1950, lies among the 3s (about 1860 +/- 11
    # means are <= 2 and 1974 +/- 5 are <= 3): 3. Means averaged over resamples instead (each about 1)
    # would give an interval around 1.
    x = np.array([0.0] * 9 + [10.0])
    for seed in range(3):
        assert M.bootstrap_ci(x, seed=seed) == (0.0, 3.0)


def test_degenerate_samples():
    # A constant sample: every resample mean is the constant, the interval has zero width.
    assert M.bootstrap_ci(np.full(17, 7.0)) == (7.0, 7.0)
    lo, hi = M.bootstrap_ci(np.full(9, 0.1))
    assert lo == hi and lo == pytest.approx(0.1)
    # One value: every resample is that value.
    assert M.bootstrap_ci(np.array([42.0])) == (42.0, 42.0)
    assert M.bootstrap_ci(np.array([3])) == (3.0, 3.0)  # integer episodes, as summarize passes
    # Empty: (nan, nan).
    lo, hi = M.bootstrap_ci(np.array([]))
    assert math.isnan(lo) and math.isnan(hi)
    lo, hi = M.bootstrap_ci(np.array([], dtype=np.int64))
    assert math.isnan(lo) and math.isnan(hi)
    # The endpoints are Python floats.
    assert all(type(v) is float for v in M.bootstrap_ci(np.arange(5)))


def test_summarize_bootstraps_the_converged_runs_only():
    K = 20
    # success_thereafter (min_tail 5): nine runs succeed throughout (0), one from episode 10 (10), one
    # never. The converged episodes are nine 0s and one 10, the skewed sample above: (0, 3). The run
    # that never converged (-1) is not among them.
    success = np.zeros((11, K), bool)
    success[:9] = True
    success[9, 10:] = True
    s = M.summarize(success, np.where(success, 20, 400), "success_thereafter")
    assert (s["ci_low"], s["ci_high"]) == (0.0, 3.0)
    assert s["mean"] == pytest.approx(1.0) and s["converged"] == pytest.approx(10 / 11)
    # Runs in another order: the same statistics.
    s2 = M.summarize(success[::-1], np.where(success[::-1], 20, 400), "success_thereafter")
    assert (s2["ci_low"], s2["ci_high"]) == (0.0, 3.0)
    # No run converged: the interval is (nan, nan).
    none = M.summarize(np.zeros((4, K), bool), np.full((4, K), 400), "success_thereafter")
    assert math.isnan(none["ci_low"]) and math.isnan(none["ci_high"])
