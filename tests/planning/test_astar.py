"""A* / Dijkstra against scipy's csgraph on the same 8-connected, no-corner-cutting graph."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse.csgraph import dijkstra

from get_jax.mapping.grid2d import FREE, OCCUPIED, UNKNOWN, Grid2D
from get_jax.planning import astar as A

STEPS = [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)]


def reference_graph(obstacles: np.ndarray, corner_rule: str = "strict") -> sp.csr_matrix:
    """The search graph built independently as a scipy sparse matrix (edge weights 1 / √2)."""
    nx, ny = obstacles.shape
    free = np.pad(~obstacles, 1)  # a blocked frame: out of bounds is blocked
    x, y = np.mgrid[1 : nx + 1, 1 : ny + 1]
    rows, cols, w = [], [], []
    for dx, dy in STEPS:
        ok = free[x, y] & free[x + dx, y + dy]
        if dx and dy:
            a, b = free[x + dx, y], free[x, y + dy]
            ok &= (a & b) if corner_rule == "strict" else (a | b)
        src = ((x - 1) * ny + (y - 1))[ok]
        rows.append(src)
        cols.append(src + dx * ny + dy)
        w.append(np.full(src.size, math.sqrt(2.0) if dx and dy else 1.0))
    rows, cols, w = map(np.concatenate, (rows, cols, w))
    return sp.csr_matrix((w, (rows, cols)), shape=(nx * ny, nx * ny))


def blocky_map(rng: np.random.Generator, shape, fill: float, max_side: int) -> np.ndarray:
    obs = np.zeros(shape, bool)
    while obs.mean() < fill:
        w, h = rng.integers(1, max_side + 1, size=2)
        x, y = rng.integers(0, shape[0]), rng.integers(0, shape[1])
        obs[x : x + w, y : y + h] = True
    return obs


def path_cost(path: np.ndarray) -> float:
    d = np.abs(np.diff(path, axis=0))
    return float(np.sum(np.where(d.sum(1) == 2, math.sqrt(2.0), 1.0)))


def check_path_valid(obstacles: np.ndarray, path: np.ndarray, corner_rule: str = "strict"):
    assert not obstacles[path[:, 0], path[:, 1]].any()
    for (x, y), (x2, y2) in zip(path[:-1], path[1:], strict=True):
        dx, dy = x2 - x, y2 - y
        assert max(abs(dx), abs(dy)) == 1
        if dx and dy:
            a, b = not obstacles[x2, y], not obstacles[x, y2]
            assert (a and b) if corner_rule == "strict" else (a or b)


@pytest.mark.parametrize("corner_rule", ["strict", "between"])
@pytest.mark.parametrize("seed", range(6))
def test_astar_cost_equals_scipy_dijkstra(seed, corner_rule):
    rng = np.random.default_rng(seed)
    shape = (int(rng.integers(20, 45)), int(rng.integers(20, 45)))
    obs = blocky_map(rng, shape, fill=[0.1, 0.25, 0.4][seed % 3], max_side=6)
    ref = dijkstra(reference_graph(obs, corner_rule), indices=[0])[0].reshape(shape)
    free_cells = np.argwhere(~obs)
    for _ in range(8):
        s, g = free_cells[rng.integers(len(free_cells), size=2)]
        src = dijkstra(reference_graph(obs, corner_rule), indices=[s[0] * shape[1] + s[1]])[0]
        r = A.astar(obs, s, g, shortcut=False, corner_rule=corner_rule)
        want = src[g[0] * shape[1] + g[1]]
        if np.isinf(want):
            assert not r.found and "unreachable" in r.reason
            continue
        assert r.found and r.reason == "ok"
        assert r.cost_cells == pytest.approx(want, abs=1e-9)
        assert tuple(r.path_cells[0]) == tuple(s) and tuple(r.path_cells[-1]) == tuple(g)
        check_path_valid(obs, r.path_cells, corner_rule)
        assert path_cost(r.path_cells) == pytest.approx(r.cost_cells, abs=1e-9)
    # one-source distance field against the full reference row
    s0 = free_cells[0]
    d = A.distances_from(obs, s0, corner_rule=corner_rule)
    ref = dijkstra(reference_graph(obs, corner_rule), indices=[s0[0] * shape[1] + s0[1]])[0]
    ref = ref.reshape(shape)
    ref[obs] = np.inf
    np.testing.assert_allclose(d, ref, atol=1e-9)


def test_distance_matrix_equals_dijkstra():
    rng = np.random.default_rng(11)
    obs = blocky_map(rng, (40, 30), 0.2, 5)
    free_cells = np.argwhere(~obs)
    cells = free_cells[rng.choice(len(free_cells), 7, replace=False)]
    cells = np.concatenate([cells, [[0, 0]] if obs[0, 0] else [[-1, 0]], [[100, 3]]])
    m = A.distance_matrix(obs, cells)
    g = reference_graph(obs)
    for i, c in enumerate(cells[:7]):
        ref = dijkstra(g, indices=[c[0] * 30 + c[1]])[0]
        np.testing.assert_allclose(m[i, :7], ref[cells[:7, 0] * 30 + cells[:7, 1]], atol=1e-9)
    assert np.all(np.isinf(m[7:])) and np.all(np.isinf(m[:, 7:]))
    np.testing.assert_allclose(m[:7, :7], m[:7, :7].T, atol=1e-9)


def real_map_slice(path, z_lo_m: float = 0.2, z_hi_m: float = 1.2) -> np.ndarray:
    """(X, Y) bool: cells of the octree's resolution covered by an occupied leaf in a z band."""
    pyoctomap = pytest.importorskip("pyoctomap")
    tree = pyoctomap.OcTree(str(path).encode())
    res = tree.getResolution()
    boxes = []
    for leaf in tree.begin_leafs():
        if tree.isNodeOccupied(leaf):
            c, h = np.asarray(leaf.getCoordinate(), np.float64), leaf.getSize() / 2
            if c[2] + h > z_lo_m and c[2] - h < z_hi_m:
                boxes.append((c[0] - h, c[1] - h, c[0] + h, c[1] + h))
    boxes = np.asarray(boxes)
    lo = boxes[:, :2].min(0)
    i0 = np.round((boxes[:, :2] - lo) / res).astype(int)
    i1 = np.round((boxes[:, 2:] - lo) / res).astype(int)
    obs = np.zeros(tuple(i1.max(0)), bool)
    for (a, b), (c, d) in zip(i0, i1, strict=True):
        obs[a:c, b:d] = True
    return obs


@pytest.mark.parametrize("seed", range(4))
def test_multi_goal_distance_matrix_on_split_maps(seed):
    rng = np.random.default_rng(100 + seed)
    obs = blocky_map(rng, (45, 35), 0.25, 7)
    obs[:, 17] = True  # a wall splits the map: pairs across it are unreachable
    obs[int(rng.integers(0, 45)), 17] = seed % 2 == 0  # sometimes a one-cell gap
    free_cells = np.argwhere(~obs)
    cells = free_cells[rng.choice(len(free_cells), 14, replace=False)]
    cells = np.concatenate([cells, cells[:2]])  # duplicates
    m = A.distance_matrix(obs, cells)
    g = reference_graph(obs)
    ref = dijkstra(g, indices=cells[:, 0] * 35 + cells[:, 1])[:, cells[:, 0] * 35 + cells[:, 1]]
    np.testing.assert_allclose(m, ref, atol=1e-9)
    assert np.array_equal(m, m.T) and np.isinf(m).any() == np.isinf(ref).any()


def test_real_map_slice(shared_data):
    obs = real_map_slice(shared_data / "octomap_geb079.bt")
    assert obs.shape[0] > 300 and obs.shape[1] > 100  # the whole 39 m x 15 m corridor floor
    assert 0.01 < obs.mean() < 0.5
    graph = reference_graph(obs)
    ny = obs.shape[1]
    free_cells = np.argwhere(~obs)
    rng = np.random.default_rng(3)
    n_found = 0
    for _ in range(10):
        s, g = free_cells[rng.integers(len(free_cells), size=2)]
        want = dijkstra(graph, indices=[s[0] * ny + s[1]])[0][g[0] * ny + g[1]]
        r = A.astar(obs, s, g, shortcut=False)
        if np.isinf(want):
            assert not r.found
        else:
            n_found += 1
            assert r.cost_cells == pytest.approx(want, abs=1e-9)
            check_path_valid(obs, r.path_cells)
    assert n_found >= 3
    cells = free_cells[rng.choice(len(free_cells), 6, replace=False)]
    flat = cells[:, 0] * ny + cells[:, 1]
    np.testing.assert_allclose(
        A.distance_matrix(obs, cells), dijkstra(graph, indices=flat)[:, flat], atol=1e-9
    )


def test_edge_cases_have_reasons():
    obs = np.zeros((10, 10), bool)
    obs[5, :] = True  # a wall splits the map
    r = A.astar(obs, np.array([0, 0]), np.array([9, 9]))
    assert not r.found and "unreachable" in r.reason and np.isinf(r.cost_cells)
    assert r.path_cells.shape == (0, 2)
    r = A.astar(obs, np.array([5, 3]), np.array([0, 0]))
    assert not r.found and "start" in r.reason and "obstacle" in r.reason
    r = A.astar(obs, np.array([0, 0]), np.array([5, 1]))
    assert not r.found and "goal" in r.reason and "obstacle" in r.reason
    r = A.astar(obs, np.array([-1, 0]), np.array([0, 0]))
    assert not r.found and "outside" in r.reason
    r = A.astar(obs, np.array([0, 0]), np.array([0, 10]))
    assert not r.found and "outside" in r.reason
    r = A.astar(obs, np.array([2, 2]), np.array([2, 2]))
    assert r.found and r.cost_cells == 0.0 and r.path_cells.shape == (1, 2)
    with pytest.raises(ValueError, match="bool"):
        A.astar(obs.astype(np.uint8), np.array([0, 0]), np.array([1, 1]))
    with pytest.raises(ValueError, match="start"):
        A.astar(obs, np.array([0.5, 0]), np.array([1, 1]))
    with pytest.raises(ValueError, match="corner_rule"):
        A.astar(obs, np.array([0, 0]), np.array([1, 1]), corner_rule="cut")
    assert np.all(np.isinf(A.distances_from(obs, np.array([5, 5]))))


def test_no_corner_cutting():
    obs = np.zeros((2, 2), bool)
    obs[1, 0] = obs[0, 1] = True  # two blocked cells touching at a corner
    assert not A.astar(obs, np.array([0, 0]), np.array([1, 1]), shortcut=False).found
    assert not A.astar(obs, np.array([0, 0]), np.array([1, 1])).found  # supercover blocked too
    r = A.astar(obs, np.array([0, 0]), np.array([1, 1]), corner_rule="between")
    assert not r.found  # passing between two blocked cells is never allowed
    obs[0, 1] = False  # one blocked side: strict forbids the diagonal, "between" allows it
    r = A.astar(obs, np.array([0, 0]), np.array([1, 1]), shortcut=False)
    assert r.found and r.cost_cells == 2.0
    r = A.astar(obs, np.array([0, 0]), np.array([1, 1]), shortcut=False, corner_rule="between")
    assert r.found and r.cost_cells == pytest.approx(math.sqrt(2.0))


def test_direct_line_shortcut():
    obs = np.zeros((30, 20), bool)
    r = A.astar(obs, np.array([1, 1]), np.array([25, 9]))
    assert r.found and r.shortcut and r.reason == "direct line"
    assert r.cost_cells == pytest.approx(math.hypot(24, 8))
    assert r.path_cells.tolist() == [[1, 1], [25, 9]]
    obs[13, 5] = True  # on the segment (13, 5) lies on the line y = 1 + (x - 1) / 3
    r = A.astar(obs, np.array([1, 1]), np.array([25, 9]))
    assert r.found and not r.shortcut and r.cost_cells > math.hypot(24, 8)


def _touches(cell, a, b) -> bool:
    """Exact: does the segment a-b (cell centres) touch the closed unit square of ``cell``?"""
    (x0, y0), (x1, y1) = map(Fraction, a), map(Fraction, b)
    lo_t, hi_t = Fraction(0), Fraction(1)
    for p0, p1, c in ((x0, x1, cell[0]), (y0, y1, cell[1])):
        lo, hi = Fraction(c) - Fraction(1, 2), Fraction(c) + Fraction(1, 2)
        d = p1 - p0
        if d == 0:
            if not lo <= p0 <= hi:
                return False
            continue
        t0, t1 = (lo - p0) / d, (hi - p0) / d
        lo_t, hi_t = max(lo_t, min(t0, t1)), min(hi_t, max(t0, t1))
    return lo_t <= hi_t


@settings(deadline=None, max_examples=60)
@given(st.lists(st.integers(-6, 6), min_size=4, max_size=4))
def test_supercover_is_exact(v):
    a, b = np.array(v[:2]), np.array(v[2:])
    got = {tuple(c) for c in A.supercover_cells(a, b).tolist()}
    lo, hi = np.minimum(a, b) - 1, np.maximum(a, b) + 1
    want = {
        (x, y)
        for x in range(lo[0], hi[0] + 1)
        for y in range(lo[1], hi[1] + 1)
        if _touches((x, y), a.tolist(), b.tolist())
    }
    assert got == want


def test_inflation_and_world_wrappers():
    obs = np.zeros((21, 21), bool)
    obs[10, 10] = True
    inf = A.inflate_obstacles(obs, 2.0)
    x, y = np.mgrid[:21, :21]
    np.testing.assert_array_equal(inf, np.hypot(x - 10, y - 10) <= 2.0)
    np.testing.assert_array_equal(A.inflate_obstacles(obs, 0.0), obs)
    assert not A.inflate_obstacles(np.zeros((3, 3), bool), 1.0).any()

    values = np.full((21, 21), FREE, np.int8)
    values[10, 10] = OCCUPIED
    values[0, :] = UNKNOWN
    grid = Grid2D(values=values, origin_xy_m=np.array([-1.0, 2.0], np.float32), resolution_m=0.5)
    o = A.grid_obstacles(grid, inflate_radius_m=1.0)
    np.testing.assert_array_equal(o, inf)
    assert A.grid_obstacles(grid, unknown_is_obstacle=True)[0].all()
    start = np.array([-1.0 + 1.25, 2.0 + 5.25])  # cell (2, 10)
    goal = np.array([-1.0 + 9.25, 2.0 + 5.25])  # cell (18, 10)
    p = A.astar_world(grid, start, goal, inflate_radius_m=1.0)
    assert p.found and not p.shortcut
    assert p.path_cells[0].tolist() == [2, 10] and p.path_cells[-1].tolist() == [18, 10]
    np.testing.assert_allclose(p.path_xy_m[0], start)
    r = A.astar(o, np.array([2, 10]), np.array([18, 10]))
    assert p.cost_m == pytest.approx(r.cost_cells * 0.5)
    m = A.distance_matrix_world(grid, np.stack([start, goal]), obstacles=o)
    assert m[0, 1] == pytest.approx(
        A.astar(o, np.array([2, 10]), np.array([18, 10]), shortcut=False).cost_cells * 0.5
    )
    with pytest.raises(ValueError, match="start_xy_m"):
        A.astar_world(grid, np.array([np.nan, 0.0]), goal)


def test_config_node_drives_astar_world():
    from pathlib import Path

    from hydra import compose, initialize_config_dir

    root = Path(__file__).resolve().parents[2]
    with initialize_config_dir(str(root / "configs"), version_base=None):
        node = compose(config_name=None, overrides=["+planner=default"]).planner
    values = np.zeros((40, 40), np.int8)
    values[20, 5:35] = OCCUPIED
    grid = Grid2D(values=values, origin_xy_m=np.zeros(2, np.float32), resolution_m=0.1)
    p = A.astar_world(
        grid, np.array([0.55, 2.05]), np.array([3.55, 2.05]), inflate_radius_m=0.4, **node.astar
    )  # the main job's inflation: search.motion.inflate_radius_m
    assert p.found and not p.shortcut
    inflated = A.grid_obstacles(grid, inflate_radius_m=0.4)
    assert not inflated[p.path_cells[:, 0], p.path_cells[:, 1]].any()
    assert inflated[20, 1] and inflated[20, 38] and not inflated[20, 0]


@settings(deadline=None, max_examples=40)
@given(
    st.integers(0, 2**31 - 1),
    st.integers(2, 9),
    st.integers(2, 9),
    st.floats(0.0, 0.6),
    st.sampled_from(["strict", "between"]),
    st.booleans(),
)
def test_astar_property_small_maps(seed, nx, ny, fill, corner_rule, shortcut):
    rng = np.random.default_rng(seed)
    obs = rng.random((nx, ny)) < fill
    s, g = rng.integers(0, [nx, ny]), rng.integers(0, [nx, ny])
    r = A.astar(obs, s, g, shortcut=shortcut, corner_rule=corner_rule)
    if obs[tuple(s)] or obs[tuple(g)]:
        assert not r.found and "obstacle" in r.reason
        return
    want = dijkstra(reference_graph(obs, corner_rule), indices=[s[0] * ny + s[1]])[0]
    want = want[g[0] * ny + g[1]]
    assert r.found == np.isfinite(want)
    if not r.found:
        assert np.isinf(r.cost_cells) and r.path_cells.shape == (0, 2)
    elif r.shortcut:
        cells = A.supercover_cells(s, g)
        assert not obs[cells[:, 0], cells[:, 1]].any()
        assert r.cost_cells == pytest.approx(math.hypot(*(g - s))) and r.cost_cells <= want + 1e-9
    else:
        assert r.cost_cells == pytest.approx(want, abs=1e-9)
        check_path_valid(obs, r.path_cells, corner_rule)
