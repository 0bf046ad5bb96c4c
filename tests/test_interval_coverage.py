"""The report's per-task intervals cover what they claim: simulated on normal data, the 95%
interval of :func:`runs.curate.stats.mean_interval` holds the true mean in 93-97% of 2000
data sets at 3, 5 and 10 seeds (a percentile bootstrap holds it about 75% of the time at 3)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from runs.curate import stats

DRAWS = 2000


@pytest.mark.parametrize("n", [3, 5, 10])
def test_the_mean_interval_covers_95_percent_of_normal_data_sets(n):
    rng = np.random.default_rng(20261225 + n)
    true_mean, sd = 3.0, 2.0
    covered = 0
    for values in rng.normal(true_mean, sd, size=(DRAWS, n)):
        e = stats.mean_interval(values.tolist())
        assert e.lo is not None and e.hi is not None
        covered += e.lo <= true_mean <= e.hi
    assert 0.93 <= covered / DRAWS <= 0.97, (n, covered / DRAWS)


def test_the_paired_difference_covers_95_percent_too():
    rng = np.random.default_rng(7)
    covered = 0
    for a, b in zip(rng.normal(1.0, 1.0, size=(DRAWS, 3)), rng.normal(0.0, 1.0, size=(DRAWS, 3))):
        e = stats.paired_difference(dict(enumerate(a)), dict(enumerate(b)))
        assert e.lo is not None and e.hi is not None
        covered += e.lo <= 1.0 <= e.hi
    assert 0.93 <= covered / DRAWS <= 0.97


def test_the_interval_is_students_t_on_fixed_numbers():
    # mean 2, sd 1 over 3 values: half-width t(0.975, 2) / sqrt(3) = 4.302653 / 1.732051
    e = stats.mean_interval([1.0, 2.0, 3.0])
    half = 4.302652729911275 / math.sqrt(3)
    assert e.point == pytest.approx(2.0) and e.n == 3
    assert (e.lo, e.hi) == pytest.approx((2.0 - half, 2.0 + half), rel=1e-9)


def test_one_value_has_no_interval_and_two_have_a_wide_one():
    assert stats.mean_interval([4.0]) == stats.Estimate(4.0, None, None, 1)
    e = stats.mean_interval([1.0, 3.0])  # t(0.975, 1) = 12.706: sd sqrt(2), half 12.706
    assert (e.lo, e.hi) == pytest.approx((2.0 - 12.7062047, 2.0 + 12.7062047))


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_a_value_that_is_not_finite_is_refused(bad):
    with pytest.raises(ValueError, match="not finite"):
        stats.mean_interval([1.0, bad, 2.0])


def test_the_curve_band_is_the_t_interval_of_each_trial():
    curves = np.array([[1.0, 10.0], [2.0, 10.0], [3.0, 13.0]])
    mean, lo, hi = stats.curve_band(curves)
    for j in range(2):
        e = stats.mean_interval(curves[:, j].tolist())
        assert (mean[j], lo[j], hi[j]) == pytest.approx((e.point, e.lo, e.hi))


def test_seeds_to_decide_is_the_first_count_whose_interval_fits():
    values = [1.0, 2.0, 3.0]  # mean 2, sd 1
    n = stats.seeds_to_decide(values, margin=3.0)  # the interval must stay within 1 of 2
    assert n is not None
    assert stats.t_quantile(n) / math.sqrt(n) < 1.0 <= stats.t_quantile(n - 1) / math.sqrt(n - 1)
    assert stats.seeds_to_decide(values, margin=2.0) is None  # the mean sits on the margin
    assert stats.seeds_to_decide([1.0, 2.0, 3.0], margin=3.0, slack=1.0) is None
    assert stats.seeds_to_decide([5.0], margin=1.0) is None  # one seed: no spread
    assert stats.seeds_to_decide([1.0, 100.0], margin=52.0) == stats.MAX_SEEDS + 1
