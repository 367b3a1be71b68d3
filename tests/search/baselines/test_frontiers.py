"""Frontier extraction on constructed grids with known frontiers, and the lazy path search."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from get_jax.mapping.grid2d import FREE, OCCUPIED, UNKNOWN
from get_jax.search.baselines.common import lazy_best
from get_jax.search.baselines.frontiers import (
    FrontierConfig,
    box_sum,
    extract_frontiers,
    summed_area,
)

RES = 0.5
ORIGIN = np.array([-2.0, -2.0])
LO, HI = np.array([0.0, 0.0]), np.array([40.0, 30.0])


def _grid():
    """Unknown world; a free room x in [10, 20), y in [10, 20) walled except two gaps; a
    single-cell unknown hole inside it; free cells beyond the world edge."""
    shape = (int(44 / RES), int(34 / RES))
    v = np.full(shape, UNKNOWN, np.int8)
    c = lambda x: int(round((x - ORIGIN[0]) / RES))  # noqa: E731
    r = lambda y: int(round((y - ORIGIN[1]) / RES))  # noqa: E731
    v[c(10) : c(20), r(10) : r(20)] = FREE
    v[c(10) : c(20), r(10)] = OCCUPIED
    v[c(10) : c(20), r(20) - 1] = OCCUPIED
    v[c(10), r(10) : r(20)] = OCCUPIED
    v[c(20) - 1, r(10) : r(20)] = OCCUPIED
    v[c(20) - 1, r(14) : r(17)] = FREE  # east gap: 3 m -> 6 cells
    v[c(10), r(12) : r(13)] = FREE  # west gap: 0.5 m -> 2 cells (below min_cluster_cells)
    v[c(15), r(15)] = UNKNOWN  # a ray gap inside the room
    v[0:2, :] = FREE  # free cells outside the world (x < 0) next to unknown outside it
    return v


def _brute(values, unknown):
    nx, ny = values.shape
    out = np.zeros_like(unknown)
    for i in range(nx):
        for j in range(ny):
            if values[i, j] != FREE:
                continue
            for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                a, b = i + di, j + dj
                if 0 <= a < nx and 0 <= b < ny and unknown[a, b]:
                    out[i, j] = True
    return out


def test_known_frontiers_of_a_room():
    v = _grid()
    fr = extract_frontiers(v, ORIGIN, RES, LO, HI, FrontierConfig(min_cluster_cells=4))
    # the hole and the outside of the world are not worth visiting
    assert not fr.unknown[int((15 - ORIGIN[0]) / RES), int((15 - ORIGIN[1]) / RES)]
    assert not fr.unknown[:6].any()
    assert np.array_equal(fr.mask, _brute(v, fr.unknown))
    # only the east gap survives the cluster-size filter: one cluster of 6 cells at x = 19.75
    assert fr.n == 1
    assert fr.size_cells.tolist() == [6]
    assert np.allclose(fr.centroid_xy_m[0], [19.75, 15.5])
    vp = fr.viewpoint_xy_m[0]
    assert abs(vp[0] - 19.75) < 1e-9 and 14.0 < vp[1] < 17.0
    assert fr.labels[tuple(fr.viewpoint_cell[0])] == 1
    # gain: the unknown cells in the square around the viewpoint (brute force)
    half = int(round(6.0 / RES))
    cx, cy = fr.viewpoint_cell[0]
    ref = fr.unknown[max(cx - half, 0) : cx + half + 1, max(cy - half, 0) : cy + half + 1].sum()
    assert fr.gain_cells[0] == ref > 0
    # with a lower size threshold the west gap (2 cells) is a second cluster
    fr2 = extract_frontiers(v, ORIGIN, RES, LO, HI, FrontierConfig(min_cluster_cells=2))
    assert fr2.n == 2
    assert sorted(fr2.size_cells.tolist()) == [2, 6]


def test_small_hole_threshold_and_split():
    v = _grid()
    # treating every unknown component as space makes the hole a frontier too
    cfg = FrontierConfig(min_unknown_cells=1, min_cluster_cells=4)
    fr = extract_frontiers(v, ORIGIN, RES, LO, HI, cfg)
    assert fr.n == 2
    # splitting the east gap (3 m) by 1 m tiles gives 3 viewpoints of 2 cells
    fr3 = extract_frontiers(v, ORIGIN, RES, LO, HI, FrontierConfig(min_cluster_cells=4,
                                                                     split_m=1.0))  # fmt: skip
    assert fr3.n == 3 and fr3.size_cells.tolist() == [2, 2, 2]
    assert np.all(fr3.labels[tuple(fr3.viewpoint_cell.T)] == np.arange(1, 4))


def test_viewpoints_avoid_inflated_obstacles():
    v = _grid()
    obstacles = np.zeros(v.shape, bool)
    fr = extract_frontiers(v, ORIGIN, RES, LO, HI, FrontierConfig(min_cluster_cells=4))
    obstacles[tuple(fr.viewpoint_cell[0])] = True
    fr2 = extract_frontiers(v, ORIGIN, RES, LO, HI, FrontierConfig(min_cluster_cells=4),
                            obstacles=obstacles)  # fmt: skip
    assert fr2.n == 1 and not np.array_equal(fr2.viewpoint_cell[0], fr.viewpoint_cell[0])
    assert not obstacles[tuple(fr2.viewpoint_cell[0])]
    # every cell of the cluster blocked: no viewpoint, no cluster
    fr3 = extract_frontiers(v, ORIGIN, RES, LO, HI, FrontierConfig(min_cluster_cells=4),
                            obstacles=fr.labels > 0)  # fmt: skip
    assert fr3.n == 0 and not (fr3.labels > 0).any()


def test_empty_and_bad_inputs():
    v = np.full((20, 20), FREE, np.int8)
    fr = extract_frontiers(v, ORIGIN, RES, LO, HI)
    assert fr.n == 0 and fr.viewpoint_xy_m.shape == (0, 2)
    with pytest.raises(ValueError, match="2-D"):
        extract_frontiers(np.zeros(5, np.int8), ORIGIN, RES, LO, HI)
    with pytest.raises(ValueError, match="obstacles"):
        extract_frontiers(v, ORIGIN, RES, LO, HI, obstacles=np.zeros((3, 3), bool))
    with pytest.raises(ValueError, match="resolution"):
        extract_frontiers(v, ORIGIN, 0.0, LO, HI)
    with pytest.raises(ValueError, match="min_cluster_cells"):
        FrontierConfig(min_cluster_cells=0)
    with pytest.raises(ValueError, match="unknown frontier keys"):
        FrontierConfig.from_config({"radius": 1})


def test_box_sum_matches_slicing():
    rng = np.random.default_rng(0)
    m = rng.random((17, 23)) < 0.3
    t = summed_area(m)
    cells = np.array([[0, 0], [8, 11], [16, 22], [3, 20]])
    got = box_sum(t, cells, 3)
    ref = [m[max(x - 3, 0) : x + 4, max(y - 3, 0) : y + 4].sum() for x, y in cells]
    assert got.tolist() == ref


@settings(deadline=None, max_examples=40)
@given(
    n=st.integers(1, 12),
    seed=st.integers(0, 10_000),
    weighted=st.booleans(),
)
def test_lazy_best_is_exact(n, seed, weighted):
    """With enough queries lazy_best returns the brute-force optimum (score monotone in cost)."""
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-20, 20, (n, 2))
    detour = rng.uniform(1.0, 3.0, n)
    detour[rng.random(n) < 0.2] = np.inf  # unreachable
    value = rng.uniform(0.1, 5.0, n)
    eu = np.hypot(*pts.T)
    cost = {tuple(p): eu[i] * detour[i] for i, p in enumerate(pts)}

    def score(i, c):
        return -value[i] / (c + 1.0) if weighted else c

    best, v, costs = lazy_best(np.zeros(2), pts, score, lambda p: cost[tuple(p)], 100)
    full = np.array([score(np.array([i]), np.array([eu[i] * detour[i]]))[0] for i in range(n)])
    if not np.isfinite(detour).any():
        assert best is None and v == math.inf
    else:
        assert best is not None and math.isclose(v, float(np.min(full[np.isfinite(detour)])))
    assert all(math.isclose(c, eu[i] * detour[i]) or math.isinf(c) for i, c in costs.items())
    # a query budget is respected
    _, _, c1 = lazy_best(np.zeros(2), pts, score, lambda p: cost[tuple(p)], 1)
    assert len(c1) == 1
