"""Report statistics against hand-computed cases."""

from __future__ import annotations

import numpy as np
import pytest

from experiments.stats import goal_shares, paired_difference, wilson_interval


def test_wilson_interval_of_8_of_10():
    lo, hi = wilson_interval(8, 10)  # z = 1.96: by hand (0.4902, 0.9433)
    assert lo == pytest.approx(0.49016, abs=1e-4) and hi == pytest.approx(0.94332, abs=1e-4)
    assert wilson_interval(0, 5)[0] == 0.0 and wilson_interval(5, 5)[1] == 1.0
    assert np.isnan(wilson_interval(0, 0)).all()
    with pytest.raises(ValueError, match="0 <= k <= n"):
        wilson_interval(6, 5)


def test_paired_difference_of_two_pairs_spans_the_two_differences():
    """Two pairs with differences 2 and 6: the bootstrap means are 2, 4 or 6 with probabilities
    1/4, 1/2, 1/4, so the 95 % percentile interval is [2, 6] and the mean 4."""
    d = paired_difference([12.0, 26.0], [10.0, 20.0], method="percentile", n_resamples=20_000)
    assert d.mean == 4.0 and d.low == pytest.approx(2.0) and d.high == pytest.approx(6.0)
    assert d.n == 2 and d.a_shorter == 0 and d.excludes_zero


def test_paired_difference_is_paired_and_deterministic():
    rng = np.random.default_rng(0)
    b = rng.normal(500.0, 200.0, 30)  # seed-to-seed spread far larger than the effect
    a = b - 20.0 + rng.normal(0.0, 5.0, 30)
    d = paired_difference(a, b)
    assert d.high < 0 and d.excludes_zero and d.a_shorter == 30  # paired: clearly shorter
    assert d == paired_difference(a, b)  # fixed seed
    same = paired_difference(b, b)
    assert (same.mean, same.low, same.high) == (0.0, 0.0, 0.0) and not same.excludes_zero
    with pytest.raises(ValueError, match="finite"):
        paired_difference([1.0, np.nan], [1.0, 2.0])
    with pytest.raises(ValueError, match="one length"):
        paired_difference([1.0, 2.0], [1.0])


def test_goal_shares_count_the_cycles_before_the_target_is_identified():
    recs = [{"mode": "reasoning", "goal_source": "dout"}] * 3 + [
        {"mode": "reasoning", "goal_source": "experienced"},
        {"mode": "recovery"},
        {"mode": "coverage", "goal_source": "coverage:stall:no_local_target"},
        {"mode": "approach", "approach": "identified"},
        {"mode": "reasoning", "goal_source": "dout"},
    ]
    counts, n = goal_shares(recs)
    assert n == 6 and counts["dout"] == 3 and counts["recovery"] == 1
    assert counts["coverage:stall:no_local_target"] == 1
