import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from get_jax import geometry as g

finite = st.floats(-1e3, 1e3, allow_nan=False)


@settings(deadline=None, max_examples=50)
@given(finite)
def test_wrap_angle_range_and_equivalence(a):
    w = float(g.wrap_angle(np.float64(a)))
    assert -np.pi <= w < np.pi
    assert np.isclose(np.cos(w), np.cos(a), atol=1e-9) and np.isclose(
        np.sin(w), np.sin(a), atol=1e-9
    )


@settings(deadline=None, max_examples=30)
@given(finite, finite, st.floats(-np.pi, np.pi), finite, finite)
def test_se2_round_trip(x, y, yaw, px, py):
    pose = np.array([x, y, yaw])
    p = np.array([px, py])
    back = g.se2_inverse_apply(pose, g.se2_apply(pose, p))
    np.testing.assert_allclose(
        np.asarray(back), p, atol=1e-6 * (1 + abs(x) + abs(y) + abs(px) + abs(py))
    )


def test_transform_inverse():
    T = g.make_transform(g.rpy_to_rotation3(0.1, -0.2, 0.7), np.array([1.0, 2.0, 3.0]))
    pts = np.random.default_rng(0).normal(size=(5, 3))
    back = g.transform_points(g.invert_transform(T), g.transform_points(T, pts))
    np.testing.assert_allclose(np.asarray(back), pts, atol=1e-5)
