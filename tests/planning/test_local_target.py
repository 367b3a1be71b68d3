"""Local-target rules on constructed maps: one test per rule, all blocked, and the shell."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import jax
import numpy as np
import pytest
from scipy import ndimage

from get_jax.mapping.grid2d import FREE, OCCUPIED, UNKNOWN, Grid2D
from get_jax.perception.panorama import PanoramaSpec, segment_directions_world
from get_jax.planning import local_target as LT
from get_jax.testing import TraceCounter

RES = 0.1
N = 11
ROOT = Path(__file__).resolve().parents[2]


def make_maps(values: np.ndarray, origin=(-10.0, -10.0)):
    """known Grid2D and its clearance raster (scipy EDT to the nearest occupied cell, m)."""
    occ = values == OCCUPIED
    dist = ndimage.distance_transform_edt(~occ) * RES if occ.any() else np.full(values.shape, 1e3)
    origin = np.asarray(origin, np.float32)
    known = Grid2D(values=values.astype(np.int8), origin_xy_m=origin, resolution_m=RES)
    clear = Grid2D(values=dist.astype(np.float32), origin_xy_m=origin, resolution_m=RES)
    return known, clear


def thetas(yaw=0.0):
    return np.asarray(segment_directions_world(PanoramaSpec(360, 180, N), yaw))


def planner(**kw):
    return LT.LocalTargetPlanner(LT.LocalTargetSpec(), LT.LocalTargetParams(**kw))


def world_mask(pred):
    x, y = np.meshgrid(
        -10 + (np.arange(200) + 0.5) * RES, -10 + (np.arange(200) + 0.5) * RES, indexing="ij"
    )
    return pred(x, y)


POSE = np.array([0.05, 0.05, 0.0])  # the centre of cell (100, 100)
HEAD = (N - 1) // 2  # segment holding the heading (+x)
LEFT = HEAD - 3  # 3 segments to the left, ~98 deg


def ranked(*first):
    rest = [i for i in range(N) if i not in first]
    return np.array(list(first) + rest)


def test_top_ranked_direction_in_open_space():
    known, clear = make_maps(np.full((200, 200), FREE))
    p = planner()
    th = thetas()
    r = p.select(ranked(LEFT, HEAD), th, POSE, known, clear)
    assert r.found and r.reason == "ok" and r.rank == 0 and r.segment == LEFT
    assert r.distance_m == pytest.approx(6.0)  # d* = v_max * latency
    assert r.angle_offset_rad == 0.0
    want = POSE[:2] + 6.0 * np.array([np.cos(th[LEFT]), np.sin(th[LEFT])])
    np.testing.assert_allclose(r.target_xy_m, want, atol=1e-5)
    assert r.direction_ok.all()


def test_continuous_movement_distance_and_bounds():
    known, clear = make_maps(np.full((200, 200), FREE))
    th = thetas()
    r = planner(v_max_mps=0.5, decision_latency_s=4.0).select(ranked(HEAD), th, POSE, known, clear)
    assert r.distance_m == pytest.approx(2.0)
    r = planner(v_max_mps=1.0, decision_latency_s=30.0).select(ranked(HEAD), th, POSE, known, clear)
    assert r.distance_m == pytest.approx(8.0)  # max_distance_m
    # the known map ends 3 m ahead: the target is the farthest known-free cell on the centre ray
    values = np.full((200, 200), FREE, np.int8)
    values[world_mask(lambda x, y: x > 3.0)] = UNKNOWN
    known, clear = make_maps(values)
    r = planner().select(ranked(HEAD), th, POSE, known, clear)
    assert r.found and r.segment == HEAD and 2.8 < r.distance_m <= 3.0
    assert r.angle_offset_rad == 0.0


def test_near_the_centre_direction():
    # a pillar on the centre ray at 4 m: an off-centre ray (within the tolerance) reaches d*
    values = np.full((200, 200), FREE, np.int8)
    values[world_mask(lambda x, y: (np.abs(x - 4.0) < 0.15) & (np.abs(y) < 0.15))] = OCCUPIED
    known, clear = make_maps(values)
    r = planner(robot_radius_m=0.2).select(ranked(HEAD), thetas(), POSE, known, clear)
    assert r.found and r.segment == HEAD
    assert r.distance_m == pytest.approx(6.0)
    assert 0 < abs(r.angle_offset_rad) <= 0.2856 / 2 + 1e-6  # the nearest offsets clear it
    # with a heavy angle weight the centre ray is kept, stopping short of the pillar
    r = planner(robot_radius_m=0.2, angle_weight=50.0).select(
        ranked(HEAD), thetas(), POSE, known, clear
    )
    assert r.angle_offset_rad == 0.0 and 1.0 <= r.distance_m < 3.85


def test_reachability_free_cell_with_clearance():
    th = thetas()
    # top direction: ahead only unknown space -> not known-free -> the next direction
    values = np.full((200, 200), FREE, np.int8)
    values[world_mask(lambda x, y: x > 0.5)] = UNKNOWN
    known, clear = make_maps(values)
    r = planner().select(ranked(HEAD, LEFT), th, POSE, known, clear)
    assert r.found and r.rank == 1 and r.segment == LEFT
    assert not r.direction_ok[0]
    # top direction: a corridor of free cells narrower than the robot -> clearance too small
    values = np.full((200, 200), FREE, np.int8)
    corridor = world_mask(lambda x, y: (x > 0.5) & (np.abs(y) >= 0.35) & (np.abs(y) < 3.5))
    values[corridor] = OCCUPIED
    known, clear = make_maps(values)
    r = planner(robot_radius_m=0.4).select(ranked(HEAD, LEFT), th, POSE, known, clear)
    assert r.found and r.rank == 1 and r.segment == LEFT
    r = planner(robot_radius_m=0.2).select(ranked(HEAD, LEFT), th, POSE, known, clear)
    assert r.found and r.rank == 0 and r.segment == HEAD  # a smaller robot fits
    cell = np.floor((r.target_xy_m - known.origin_xy_m) / RES).astype(int)
    assert values[tuple(cell)] == FREE and clear.values[tuple(cell)] > 0.2


def test_line_of_sight_wall_then_next_direction():
    th = thetas()
    values = np.full((200, 200), FREE, np.int8)
    values[world_mask(lambda x, y: (np.abs(x - 1.5) < 0.1) & (np.abs(y) < 4.0))] = OCCUPIED
    known, clear = make_maps(values)
    r = planner().select(ranked(HEAD, LEFT), th, POSE, known, clear)
    assert r.found and r.rank == 1 and r.segment == LEFT  # free space behind the wall ignored
    spec = LT.LocalTargetSpec(require_line_of_sight=False)
    r = LT.LocalTargetPlanner(spec, LT.LocalTargetParams()).select(
        ranked(HEAD, LEFT), th, POSE, known, clear
    )
    assert r.found and r.rank == 0  # without the rule the cell behind the wall is taken
    assert r.target_xy_m[0] > 1.6


def test_all_blocked_gives_no_target():
    values = np.full((200, 200), FREE, np.int8)
    values[world_mask(lambda x, y: np.abs(np.hypot(x, y) - 0.8) < 0.1)] = OCCUPIED  # a ring
    known, clear = make_maps(values)
    r = planner().select(ranked(HEAD), thetas(), POSE, known, clear)
    assert not r.found and r.reason == "all ranked directions blocked"
    assert r.rank == -1 and r.segment == -1 and r.distance_m == 0.0
    np.testing.assert_allclose(r.target_xy_m, POSE[:2], atol=1e-6)
    assert not r.direction_ok.any() and np.all(np.isfinite(r.target_xy_m))
    # robot off the map entirely: nothing inside, still no NaN
    r = planner().select(ranked(HEAD), thetas(), np.array([100.0, 100.0, 0.0]), known, clear)
    assert not r.found and np.all(np.isfinite(r.target_xy_m))


def test_no_directions_and_ignored_entries():
    known, clear = make_maps(np.full((200, 200), FREE))
    r = planner().select(np.full(N, -1), thetas(), POSE, known, clear)
    assert not r.found and r.reason == "no ranked directions"
    bad = np.full(N, -1)
    bad[1] = LEFT  # rank 0 is padding: the first valid entry wins
    r = planner().select(bad, thetas(), POSE, known, clear)
    assert r.found and r.rank == 1 and r.segment == LEFT


def test_bad_inputs():
    known, clear = make_maps(np.full((20, 20), FREE))
    p = planner()
    with pytest.raises(ValueError, match="ranked"):
        p.select(np.zeros(N, float), thetas(), POSE, known, clear)
    with pytest.raises(ValueError, match="theta"):
        p.select(ranked(HEAD), np.full(N, np.nan), POSE, known, clear)
    with pytest.raises(ValueError, match="pose"):
        p.select(ranked(HEAD), thetas(), np.array([0.0, np.inf, 0.0]), known, clear)


def test_no_recompile_across_params():
    known, clear = make_maps(np.full((50, 50), FREE), origin=(-2.5, -2.5))
    counter = TraceCounter(LT.select_local_target_kernel)
    f = jax.jit(counter, static_argnums=0)
    spec = LT.LocalTargetSpec()
    for lat in (2.0, 3.0, 4.0):
        out = f(
            spec,
            LT.LocalTargetParams(decision_latency_s=lat),
            ranked(HEAD),
            thetas(),
            POSE,
            known,
            clear,
        )
        jax.block_until_ready(out)
    assert counter.count == 1


def test_config_composes():
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(str(ROOT / "configs"), version_base=None):
        node = compose(config_name=None, overrides=["+planner=default"]).planner
    p = LT.LocalTargetPlanner.from_config(node.local_target)
    assert p.params.robot_radius_m == 0.4 and p.spec.n_radial == 64
    assert dataclasses.asdict(p.spec).keys() == node.local_target.spec.keys()


def test_clearance_from_the_esdf_window():
    """H3's ESDF window works as the clearance raster (same cell-centre distance convention)."""
    from get_jax.mapping import esdf as E

    values = np.full((200, 200), FREE, np.int8)
    corridor = world_mask(lambda x, y: (x > 0.5) & (np.abs(y) >= 0.35) & (np.abs(y) < 3.5))
    values[corridor] = OCCUPIED
    known, clear = make_maps(values)
    spec = E.EsdfSpec(size_cells=(200, 200), resolution_m=RES, unknown_is_obstacle=False)
    win = E.build_esdf_jit(spec, E.EsdfParams(), known, np.array([0.0, 0.0], np.float32))
    esdf_clear = Grid2D(values=win.distance_m, origin_xy_m=win.origin_xy_m, resolution_m=RES)
    free = values == FREE  # the ESDF is signed: negative inside obstacles
    np.testing.assert_allclose(np.asarray(win.distance_m)[free], clear.values[free], atol=1e-4)
    th = thetas()
    for radius, rank in ((0.4, 1), (0.2, 0)):
        r = planner(robot_radius_m=radius).select(ranked(HEAD, LEFT), th, POSE, known, esdf_clear)
        assert r.found and r.rank == rank
