import numpy as np
import pytest
import scipy.stats
from hypothesis import given, settings
from hypothesis import strategies as st

from get_jax.dout.metrics import cosine_similarity, kendall_tau


def test_paper_example_values():
    d = [4, 5, 6, 7, 3, 8, 9, 10, 2, 1, 0]
    d_star = [4, 5, 6, 3, 7, 8, 2, 9, 1, 0, 10]
    a, b = np.array(d, float), np.array(d_star, float)
    assert cosine_similarity(d, d_star) == pytest.approx(
        a @ b / np.linalg.norm(a) / np.linalg.norm(b)
    )
    assert cosine_similarity(d, d) == pytest.approx(1.0)
    assert cosine_similarity(list(range(11)), list(range(11))[::-1]) == pytest.approx(165 / 385)


@settings(deadline=None, max_examples=60)
@given(st.permutations(list(range(11))), st.permutations(list(range(11))))
def test_kendall_matches_scipy(a, b):
    pos_a = np.argsort(a)
    pos_b = np.argsort(b)
    ref = scipy.stats.kendalltau(pos_a, pos_b).statistic
    assert kendall_tau(a, b) == pytest.approx(ref)


def test_bad_inputs():
    with pytest.raises(ValueError):
        kendall_tau([0, 1, 2], [0, 1, 3])
    with pytest.raises(ValueError):
        cosine_similarity([0, 1], [0, 1, 2])
