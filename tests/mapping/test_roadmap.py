"""Sparse roadmap, explored raster, unexplored regions (the per-segment areas of C_r built on
the explored raster: tests/dout/test_segment_inputs.py)."""

from __future__ import annotations

from pathlib import Path

import hydra
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from get_jax.mapping import roadmap as rm
from get_jax.mapping.grid2d import FREE, OCCUPIED, UNKNOWN, Grid2D
from get_jax.testing import TraceCounter

ROOT = Path(__file__).resolve().parents[2]
SPEC = rm.RoadmapSpec(
    max_nodes=128,
    max_edges=512,
    explored_size_cells=(200, 50),
    explored_resolution_m=0.2,
    explored_radius_m=2.0,
    area_window_cells=200,
)
PARAMS = rm.RoadmapParams()


def corridor_grid() -> Grid2D:
    """40 m x 10 m at 0.1 m; free corridor 3 m < y < 7 m, walls elsewhere."""
    values = np.full((400, 100), OCCUPIED, np.int8)
    values[:, 30:70] = FREE
    return Grid2D(values=jnp.asarray(values), origin_xy_m=jnp.zeros(2), resolution_m=0.1)


def drive(spec, params, grid, xs, y, state=None, cands=None):
    state = rm.init_roadmap(spec, jnp.zeros(2)) if state is None else state
    if cands is None:
        cands = (jnp.zeros((0, 2)), jnp.zeros(0, bool))
    for x in xs:
        state = rm.update_roadmap(spec, params, state, grid, jnp.array([x, y]), *cands)
    return state


def check_graph(state: rm.RoadmapState, grid_values: np.ndarray, spacing: float) -> None:
    n = int(state.n_nodes)
    nodes = np.asarray(state.nodes_xy_m)[:n]
    assert np.all(np.asarray(state.node_valid)[:n]) and not np.any(np.asarray(state.node_valid)[n:])
    d = np.linalg.norm(nodes[:, None] - nodes[None], axis=-1) + np.eye(n) * 1e9
    assert d.min() >= spacing - 1e-5
    m = int(state.n_edges)
    edges = np.asarray(state.edges)[:m]
    assert np.all(np.asarray(state.edge_valid)[:m])
    assert np.all((edges >= 0) & (edges < n)) and np.all(edges[:, 0] < edges[:, 1])
    assert len({tuple(e) for e in edges}) == m  # no duplicates
    for i, j in edges:  # dense check that no edge crosses an occupied cell
        t = np.linspace(0, 1, 400)[:, None]
        p = nodes[i] * (1 - t) + nodes[j] * t
        c = np.floor(p / 0.1).astype(int)
        assert not np.any(grid_values[c[:, 0], c[:, 1]] == OCCUPIED)


def test_corridor_west_explored_east_not() -> None:
    grid = corridor_grid()
    state = drive(SPEC, PARAMS, grid, np.arange(2.0, 22.01, 0.5), 5.0)
    check_graph(state, np.asarray(grid.values), 1.0)
    assert int(state.n_nodes) == 21 and int(state.n_edges) >= 20
    # explored fraction of the corridor's free cells: the band along x in [2, 22] plus two
    # half-discs of radius 2 m at the ends, over the 40 m x 4 m corridor (the per-segment
    # areas of this corridor: tests/dout/test_segment_inputs.py)
    known = np.asarray(rm.grid_on_explored_lattice(SPEC, state, grid)) == FREE
    frac = float(rm.explored_fraction(state, jnp.asarray(known)))
    assert frac == pytest.approx((80.0 + 4 * np.pi) / 160.0, abs=0.01)


def test_roadmap_knows_nothing_of_panorama_segments() -> None:
    import subprocess
    import sys

    code = (
        "import sys, get_jax.mapping.roadmap; "
        "print(sorted(m for m in sys.modules if m.startswith(('get_jax.perception', "
        "'get_jax.dout'))))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
    assert not hasattr(rm, "segment_areas") and not hasattr(rm.Roadmap, "segment_areas")


def test_free_candidates_need_a_collision_free_link() -> None:
    values = np.full((200, 200), FREE, np.int8)
    values[50, :] = OCCUPIED  # wall at x = 5.0 .. 5.1 m
    grid = Grid2D(values=jnp.asarray(values), origin_xy_m=jnp.zeros(2), resolution_m=0.1)
    spec = rm.RoadmapSpec(max_nodes=64, max_edges=256, explored_size_cells=(100, 100))
    state = drive(spec, PARAMS, grid, [4.0], 10.0)
    cands = jnp.array(
        [[6.0, 10.0], [6.5, 11.0], [3.0, 10.0], [4.0, 12.0], [np.nan, 10.0], [3.0, np.inf]]
    )
    state = rm.update_roadmap(
        spec, PARAMS, state, grid, jnp.array([4.0, 10.0]), cands, jnp.ones(6, bool)
    )
    nodes = np.asarray(state.nodes_xy_m)[: int(state.n_nodes)]
    assert np.all(nodes[:, 0] < 5.0)  # nothing behind the wall
    assert int(state.n_nodes) == 3  # the pose, (3, 10) and (4, 12)
    check_graph(state, values, 1.0)


def test_capacity_overflow_is_flagged_not_corrupting() -> None:
    grid = corridor_grid()
    spec = rm.RoadmapSpec(max_nodes=4, max_edges=3, explored_size_cells=(200, 50))
    state = drive(spec, PARAMS, grid, np.arange(2.0, 12.0, 1.0), 5.0)
    assert int(state.n_nodes) == 4 and int(state.n_edges) == 3 and bool(state.overflow)
    check_graph(state, np.asarray(grid.values), 1.0)


def test_revisit_reuses_nodes_and_links_once() -> None:
    grid = corridor_grid()
    out = drive(SPEC, PARAMS, grid, np.arange(2.0, 8.01, 1.0), 5.0)
    # a line of 7 nodes 1 m apart, each linked to the nodes within max_edge_length_m = 3 m
    assert int(out.n_nodes) == 7 and int(out.n_edges) == 6 + 5 + 4
    back = drive(SPEC, PARAMS, grid, np.arange(7.6, 1.99, -0.7), 5.0, state=out)
    assert int(back.n_nodes) == 7 and int(back.n_edges) == 15
    check_graph(back, np.asarray(grid.values), 1.0)
    assert int(back.current_node) == 0


def test_bad_poses_and_points_are_masked() -> None:
    grid = corridor_grid()
    state = drive(SPEC, PARAMS, grid, [2.0, 3.0], 5.0)
    before = jax.tree.map(np.asarray, state)
    for bad in ([np.nan, 5.0], [np.inf, 5.0]):
        after = rm.update_roadmap(
            SPEC,
            PARAMS,
            jax.tree.map(jnp.asarray, before),
            grid,
            jnp.array(bad),
            jnp.zeros((0, 2)),
            jnp.zeros(0, bool),
        )
        for a, b in zip(jax.tree.leaves(after), jax.tree.leaves(before), strict=True):
            np.testing.assert_array_equal(np.asarray(a), b)
    robot = jnp.array([10.0, 5.0, 0.0])
    with pytest.raises(ValueError, match="candidates"):
        rm.update_roadmap_kernel(
            SPEC, PARAMS, state, grid, robot[:2], jnp.zeros((3, 3)), jnp.ones(3, bool)
        )


def test_shell_validates_and_runs() -> None:
    grid = corridor_grid()
    shell = rm.Roadmap(SPEC, PARAMS, [0.0, 0.0], n_candidates=16)
    for x in np.arange(2.0, 6.0, 0.5):
        shell.update(grid, [x, 5.0])
    check_graph(shell.state, np.asarray(grid.values), 1.0)
    assert int(shell.state.n_nodes) >= 4
    with pytest.raises(ValueError, match="finite"):
        shell.update(grid, [np.nan, 5.0])
    with pytest.raises(ValueError, match="shape"):
        shell.update(grid, [1.0, 2.0, 3.0])


def test_unexplored_regions_and_fraction() -> None:
    spec = rm.RoadmapSpec(
        max_nodes=8, max_edges=8, explored_size_cells=(50, 40), explored_resolution_m=0.5
    )
    state = rm.init_roadmap(spec, jnp.array([-5.0, 0.0]))
    free = np.zeros((50, 40), bool)
    free[0:10, 0:10] = True  # 5 m x 5 m: explored part below, remainder 10 x 6 cells
    free[30:50, 20:40] = True  # 10 m x 10 m, unexplored
    free[25, 5] = True  # a one-cell region (below min area)
    explored = np.zeros((50, 40), bool)
    explored[0:10, 0:4] = True
    state = rm.RoadmapState(**{**state.__dict__, "explored": jnp.asarray(explored)})
    out = rm.unexplored_regions(spec, state, free, min_area_m2=1.0)
    np.testing.assert_allclose(out["area_m2"], [100.0, 15.0])
    np.testing.assert_allclose(out["centroid_xy_m"][0], [-5.0 + 40 * 0.5 / 1, 15.0], atol=1e-9)
    np.testing.assert_allclose(out["centroid_xy_m"][1], [-5.0 + 2.5, 3.5], atol=1e-9)
    assert out["labels"][25, 5] == -1 and out["labels"][0, 0] == 0 and out["labels"][40, 30] == 1
    frac = float(rm.explored_fraction(state, jnp.asarray(free)))
    assert frac == pytest.approx(40 / (100 + 400 + 1))
    assert float(rm.explored_fraction(state, jnp.zeros((50, 40), bool))) == 0.0
    none = rm.unexplored_regions(spec, state, np.zeros((50, 40), bool))
    assert none["area_m2"].shape == (0,)
    with pytest.raises(ValueError, match="known_free"):
        rm.unexplored_regions(spec, state, np.zeros((5, 5), bool))


def test_unknown_mode_blocks_edges() -> None:
    values = np.full((100, 100), FREE, np.int8)
    values[52, :] = UNKNOWN  # a line of unknown cells at x = 5.2 m
    grid = Grid2D(values=jnp.asarray(values), origin_xy_m=jnp.zeros(2), resolution_m=0.1)
    for unknown_is_obstacle, expect_edges in ((False, 1), (True, 0)):
        spec = rm.RoadmapSpec(
            max_nodes=8,
            max_edges=8,
            explored_size_cells=(50, 50),
            unknown_is_obstacle=unknown_is_obstacle,
        )
        state = drive(spec, PARAMS, grid, [4.5], 5.0)
        state = rm.update_roadmap(
            spec,
            PARAMS,
            state,
            grid,
            jnp.array([4.5, 5.0]),
            jnp.array([[6.5, 5.0]]),
            jnp.ones(1, bool),
        )
        assert int(state.n_edges) == expect_edges


def test_no_recompile_across_scans_and_params() -> None:
    grid = corridor_grid()
    counter = TraceCounter(rm.update_roadmap_kernel)
    f = jax.jit(counter, static_argnums=0)
    state = rm.init_roadmap(SPEC, jnp.zeros(2))
    for i, x in enumerate([2.0, 3.0, 4.5]):
        params = rm.RoadmapParams(node_spacing_m=1.0 + 0.1 * i)
        state = f(
            SPEC, params, state, grid, jnp.array([x, 5.0]), jnp.zeros((4, 2)), jnp.zeros(4, bool)
        )
    assert counter.count == 1


def test_bad_spec() -> None:
    with pytest.raises(ValueError, match="explored_size_cells"):
        rm.RoadmapSpec(explored_size_cells=(10,))
    with pytest.raises(ValueError, match="max_edge_length_m"):
        rm.RoadmapSpec(max_edge_length_m=0.0)
    with pytest.raises(ValueError, match="explored_origin"):
        rm.init_roadmap(SPEC, [np.nan, 0.0])


def test_config_group_instantiates() -> None:
    with hydra.initialize_config_dir(str(ROOT / "configs"), version_base=None):
        node = hydra.compose(config_name=None, overrides=["+roadmap=default"]).roadmap
    spec, params = rm.config_to_spec_params(node)
    assert spec.max_nodes > 0 and params.node_spacing_m > 0


@settings(deadline=None, max_examples=10)
@given(
    seed=st.integers(0, 2**31 - 1),
    bad=st.sampled_from([np.nan, np.inf, -np.inf]),
)
def test_invariants_under_random_motion_and_bad_values(seed: int, bad: float) -> None:
    rng = np.random.default_rng(seed)
    values = np.where(rng.random((100, 100)) < 0.05, OCCUPIED, FREE).astype(np.int8)
    grid = Grid2D(values=jnp.asarray(values), origin_xy_m=jnp.zeros(2), resolution_m=0.1)
    spec = rm.RoadmapSpec(max_nodes=16, max_edges=24, explored_size_cells=(50, 50))
    state = rm.init_roadmap(spec, jnp.zeros(2))
    pos = np.array([5.0, 5.0])
    for _ in range(8):
        pos = np.clip(pos + rng.normal(0, 0.8, 2), 0.5, 9.5)
        robot = np.where(rng.random(2) < 0.15, bad, pos)
        cands = rng.uniform(0, 10, (6, 2))
        cands[rng.random((6, 2)) < 0.2] = bad
        state = rm.update_roadmap(
            spec,
            PARAMS,
            state,
            grid,
            jnp.asarray(robot, jnp.float32),
            jnp.asarray(cands, jnp.float32),
            jnp.asarray(rng.random(6) < 0.8),
        )
    n = int(state.n_nodes)
    assert np.all(np.isfinite(np.asarray(state.nodes_xy_m)[:n]))
    assert int(state.n_edges) <= spec.max_edges and n <= spec.max_nodes
    m = int(state.n_edges)
    edges = np.asarray(state.edges)[:m]
    assert np.all((edges >= 0) & (edges < n))
    nodes = np.asarray(state.nodes_xy_m)[:n]
    d = np.linalg.norm(nodes[:, None] - nodes[None], axis=-1) + np.eye(n) * 1e9
    assert n < 2 or d.min() >= 1.0 - 1e-5
