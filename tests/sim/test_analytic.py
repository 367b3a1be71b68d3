"""Analytic scenes: known distances to plane, box and cylinder; NumPy and JAX agree."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from get_jax.sim.analytic import cast_rays, demo_scene, make_scene, scan

NAMES = ("ground", "box", "cyl")


def _scene():
    return make_scene(
        boxes=[((2.0, -1.0, 0.0), (3.0, 1.0, 2.0), 1)],
        cylinders=[((-5.0, 0.0, 0.5), (0.0, 3.0), 2)],
        ground_z_m=-0.5,
        class_names=NAMES,
    )


def test_known_ranges():
    s = _scene()
    o = np.array([0.0, 0.0, 1.0])
    dirs = np.array(
        [[1, 0, 0], [-1, 0, 0], [0, 0, -1], [0, 0, 1], [1, 0, -1]],
        np.float64,
    )
    rng, lab = cast_rays(s, o, dirs, max_range_m=100.0)
    np.testing.assert_allclose(rng[:4], [2.0, 4.5, 1.5, np.inf])
    assert list(lab[:4]) == [1, 2, 0, -1]
    # Diagonal down reaches the ground (z=-0.5) at x=1.5, before the box face at x=2.
    np.testing.assert_allclose(rng[4], 1.5 * np.sqrt(2.0))
    assert lab[4] == 0
    # Straight down onto the cylinder's top cap (z=3) from 2 m above it.
    rng, lab = cast_rays(s, np.array([-4.8, 0.1, 5.0]), np.array([[0.0, 0.0, -1.0]]))
    np.testing.assert_allclose(rng, [2.0])
    assert lab[0] == 2


def test_max_range_and_inside():
    s = _scene()
    rng, lab = cast_rays(s, np.zeros(3) + [0, 0, 1.0], np.array([[1.0, 0, 0]]), max_range_m=1.5)
    assert np.isinf(rng[0]) and lab[0] == -1
    rng, lab = cast_rays(s, np.array([2.5, 0.0, 1.0]), np.array([[1.0, 0, 0]]))
    assert rng[0] == 0.0 and lab[0] == 1


def test_numpy_and_jax_agree():
    s = demo_scene()
    rng_ = np.random.default_rng(0)
    dirs = rng_.normal(size=(500, 3))
    o = np.array([0.3, -0.7, 1.2])
    r_np, l_np = cast_rays(s, o, dirs, 40.0)
    r_j, l_j = cast_rays(s, jnp.asarray(o, jnp.float32), jnp.asarray(dirs, jnp.float32), 40.0)
    finite = np.isfinite(r_np)
    assert finite.sum() > 200
    np.testing.assert_allclose(np.asarray(r_j)[finite], r_np[finite], rtol=1e-4, atol=1e-4)
    assert (np.asarray(l_j) == l_np).mean() > 0.99


def test_scan_points_lie_on_surfaces():
    s = demo_scene()
    pts, lab = scan(s, np.array([0.0, 0.0, 1.5]), n_az=90, n_el=8)
    assert len(pts) == len(lab) > 100
    ground = lab == 0
    np.testing.assert_allclose(pts[ground, 2], 0.0, atol=1e-9)


def test_bad_scene_refused():
    with pytest.raises(ValueError):
        make_scene(boxes=[((0, 0, 0), (0, 1, 1), 0)])
    with pytest.raises(ValueError):
        make_scene(boxes=[((0, 0, 0), (1, 1, 1), 5)])
