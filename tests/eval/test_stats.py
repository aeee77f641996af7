"""Bootstrap aggregates and paired differences."""

import numpy as np

from lwbc.eval.stats import bootstrap_mean_ci, paired_difference


def test_ci_brackets_the_mean_and_is_deterministic() -> None:
    """Same values, same interval: the fixed seed makes summaries reproducible."""
    x = np.random.default_rng(1).normal(size=50)
    a, b = bootstrap_mean_ci(x), bootstrap_mean_ci(x)
    assert a == b
    assert a.ci_low < a.mean < a.ci_high and a.n == 50


def test_constant_values_give_a_zero_width_interval() -> None:
    """No spread, no uncertainty."""
    agg = bootstrap_mean_ci([0.7] * 10)
    assert agg.ci_low == agg.mean == agg.ci_high == 0.7


def test_nan_values_are_dropped() -> None:
    """An undefined metric of one episode must not poison the aggregate."""
    agg = bootstrap_mean_ci([1.0, float("nan"), 3.0])
    assert agg.mean == 2.0 and agg.n == 2
    assert bootstrap_mean_ci([]).to_dict()["mean"] is None


def test_paired_difference_removes_shared_spread() -> None:
    """b = a + 0.1 everywhere: the difference is exactly -0.1 with no width, unlike the unpaired CIs."""
    a = np.random.default_rng(2).uniform(size=30)
    diff = paired_difference(a, a + 0.1)
    assert np.isclose(diff.mean, -0.1) and np.isclose(diff.ci_low, -0.1) and np.isclose(diff.ci_high, -0.1)
    single = bootstrap_mean_ci(a)
    assert single.ci_high - single.ci_low > 0.05
