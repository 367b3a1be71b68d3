"""The per-segment inputs of the Evaluator built from the scan and the roadmap's explored raster
(``get_jax.dout.segment_inputs``): S_cover / S_overlap against analytic scenes, the scan's free
ranges, the scan's advisory inputs and the previous heading. The area assertions are those the
roadmap's tests made before the kernel moved here, unchanged."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from get_jax.dout import segment_inputs as si
from get_jax.dout.advisory import repeat_ratio
from get_jax.mapping import roadmap as rm
from get_jax.mapping.grid2d import FREE, OCCUPIED, Grid2D
from get_jax.perception import panorama
from get_jax.perception.panorama import PanoramaParams, PanoramaSpec

PANO = PanoramaSpec(width_px=352, height_px=176, n_segments=11)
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


def drive(spec, params, grid, xs, y):
    state = rm.init_roadmap(spec, jnp.zeros(2))
    for x in xs:
        state = rm.update_roadmap(
            spec, params, state, grid, jnp.array([x, y]), jnp.zeros((0, 2)), jnp.zeros(0, bool)
        )
    return state


def corridor_scan(robot_xy: np.ndarray, half_width: float = 2.0) -> np.ndarray:
    """One return per azimuth bin on the corridor walls, at band height."""
    b = np.arange(SPEC.azimuth_bins)
    az = -np.pi + (b + 0.5) * 2 * np.pi / SPEC.azimuth_bins
    s = np.abs(np.sin(az))
    r = np.where(s > 1e-6, half_width / np.maximum(s, 1e-6), 1e3)
    r = np.minimum(r, 30.0)
    pts = np.stack([robot_xy[0] + r * np.cos(az), robot_xy[1] + r * np.sin(az), 0.5 + 0 * r], -1)
    return pts.astype(np.float32)


def areas(spec, state, ranges, robot, yaw):
    return si.segment_areas_jit(
        spec, PANO, state.explored, state.explored_origin_xy_m, ranges, robot, yaw
    )


def test_corridor_west_explored_east_not() -> None:
    grid = corridor_grid()
    state = drive(SPEC, PARAMS, grid, np.arange(2.0, 22.01, 0.5), 5.0)
    robot = np.array([22.0, 5.0], np.float32)
    ranges = si.scan_free_ranges_jit(
        SPEC, PARAMS, jnp.array([22.0, 5.0, 0.0]), jnp.asarray(corridor_scan(robot))
    )
    cover, overlap = areas(SPEC, state, ranges, jnp.asarray(robot), 0.0)
    ratio = np.asarray(repeat_ratio(overlap, cover))
    cover = np.asarray(cover)
    assert cover.sum() == pytest.approx(
        2 * 4.0 * 20.0, rel=0.05
    )  # corridor 4 m wide, 20 m each way
    west = [0, 10]  # D_0, D_(N-1) point behind (west); the heading (east) is D_5
    assert np.all(ratio[west] > 0.95)
    assert ratio[5] < 0.25


def test_segment_areas_analytic_disc_and_half_plane() -> None:
    spec = rm.RoadmapSpec(
        max_nodes=8,
        max_edges=8,
        explored_size_cells=(200, 200),
        explored_resolution_m=0.1,
        area_window_cells=160,
    )
    state = rm.init_roadmap(spec, jnp.zeros(2))
    robot = jnp.array([10.0, 10.0])
    radius = 5.0
    ranges = jnp.full(spec.azimuth_bins, radius)
    cover, overlap = areas(spec, state, ranges, robot, 0.3)
    seg_area = np.pi * radius**2 / 11
    np.testing.assert_allclose(np.asarray(cover), seg_area, rtol=0.03)
    assert np.all(np.asarray(overlap) == 0.0)
    # explored = west half-plane x < 10 m: overlap per segment = the segment's share of |az| > 90°
    explored = np.zeros((200, 200), bool)
    explored[:100] = True
    state = rm.RoadmapState(**{**state.__dict__, "explored": jnp.asarray(explored)})
    yaw = 0.3
    cover, overlap = areas(spec, state, ranges, robot, yaw)
    az = np.linspace(-np.pi, np.pi, 200001)[:-1]
    rel = (az - yaw + np.pi) % (2 * np.pi) - np.pi
    seg = np.floor(((np.pi - rel) % (2 * np.pi)) * 11 / (2 * np.pi)).astype(int) % 11
    west = np.abs(az) > np.pi / 2
    share = np.array([west[seg == i].mean() for i in range(11)])
    np.testing.assert_allclose(np.asarray(overlap), share * seg_area, atol=0.04 * seg_area)


def test_bad_poses_and_points() -> None:
    grid = corridor_grid()
    state = drive(SPEC, PARAMS, grid, [2.0, 3.0], 5.0)
    robot = jnp.array([10.0, 5.0, 0.0])
    pts = jnp.asarray(corridor_scan(np.array([10.0, 5.0])))
    clean = si.scan_free_ranges_jit(SPEC, PARAMS, robot, pts)
    junk = jnp.array([[np.nan, 1, 1], [np.inf, 5, 0.5], [11, 5, np.nan], [10.5, 5.0, 0.5]])
    dirty = si.scan_free_ranges_jit(
        SPEC,
        PARAMS,
        robot,
        jnp.concatenate([pts, junk]),
        jnp.concatenate([jnp.ones(len(pts), bool), jnp.array([True, True, True, False])]),
    )
    np.testing.assert_array_equal(np.asarray(dirty), np.asarray(clean))
    # empty scan: nothing covered, C_r defined as 0
    empty = si.scan_free_ranges_jit(SPEC, PARAMS, robot, jnp.zeros((0, 3)))
    assert np.all(np.asarray(empty) == 0.0)
    cover, overlap = areas(SPEC, state, empty, robot[:2], 0.0)
    assert np.all(np.asarray(cover) == 0) and np.all(np.asarray(repeat_ratio(overlap, cover)) == 0)
    # non-finite pose in the area kernel: zeros
    cover, _ = areas(SPEC, state, clean, jnp.array([np.nan, 5.0]), 0.0)
    assert np.all(np.asarray(cover) == 0)
    cover, _ = areas(SPEC, state, clean, robot[:2], np.inf)
    assert np.all(np.asarray(cover) == 0)
    with pytest.raises(ValueError, match="points_world"):
        si.scan_free_ranges(SPEC, PARAMS, robot, jnp.zeros((5, 2)))
    with pytest.raises(ValueError, match="free_range_m"):
        si.segment_areas_kernel(
            SPEC, PANO, state.explored, state.explored_origin_xy_m, jnp.zeros(7), robot[:2], 0.0
        )
    with pytest.raises(ValueError, match="explored must have shape"):
        si.segment_areas_kernel(
            SPEC, PANO, state.explored[:10], state.explored_origin_xy_m, clean, robot[:2], 0.0
        )


def test_shell_against_the_roadmap_holder() -> None:
    grid = corridor_grid()
    road = rm.Roadmap(SPEC, PARAMS, [0.0, 0.0], n_candidates=16)
    for x in np.arange(2.0, 6.0, 0.5):
        road.update(grid, [x, 5.0])
    cover, overlap = si.segment_areas(
        road, PANO, [6.0, 5.0, 0.0], 0.0, corridor_scan(np.array([6.0, 5.0]))
    )
    assert np.asarray(cover).sum() > 0
    assert np.all(np.asarray(overlap) <= np.asarray(cover) + 1e-6)
    with pytest.raises(ValueError, match="finite"):
        si.segment_areas(road, PANO, [np.inf, 5.0, 0.0], 0.0, np.zeros((0, 3)))


def test_scan_inputs_assemble_the_map_side_advisory_inputs() -> None:
    grid = corridor_grid()
    road = rm.Roadmap(SPEC, PARAMS, [0.0, 0.0], n_candidates=16)
    for x in np.arange(2.0, 8.0, 0.5):
        road.update(grid, [x, 5.0])
    pos, yaw = np.array([8.0, 5.0, 0.0]), 0.2
    pts = corridor_scan(pos[:2])
    valid = np.ones(len(pts), bool)
    band = np.array([0.3, 1.3], np.float32)
    x = si.scan_inputs(PANO, PanoramaParams(), road, pos, yaw, pts, valid, band)
    assert x.names == ("obstacle_distance_m", "cover_area_m2", "overlap_area_m2",
                       "segment_yaw_rad")  # fmt: skip
    assert all(isinstance(v, np.ndarray) and v.shape == (11,) for v in x.values.values())
    cover, overlap = si.segment_areas(road, PANO, pos, yaw, pts, valid)
    np.testing.assert_array_equal(x.cover_area_m2, np.asarray(cover))
    np.testing.assert_array_equal(x.overlap_area_m2, np.asarray(overlap))
    theta = panorama.segment_directions_world(PANO, jnp.float32(yaw))
    np.testing.assert_array_equal(x.segment_yaw_rad, np.asarray(theta))
    d = panorama.segment_obstacle_distance(
        PANO, PanoramaParams(), jnp.asarray(pos[:2], jnp.float32), jnp.float32(yaw), pts, valid,
        jnp.asarray(band),
    )  # fmt: skip
    np.testing.assert_array_equal(x.obstacle_distance_m, np.asarray(d))
    # D_5 holds the heading (yaw +- pi/11): its nearest wall point is 2 m aside at yaw + pi/11
    assert x.obstacle_distance_m[5] == pytest.approx(2.0 / np.sin(yaw + np.pi / 11), rel=0.01)


def test_previous_heading_and_heading_of_a_choice() -> None:
    assert si.previous_heading(None, 0.7) == 0.7  # the first decision: straight on
    assert si.previous_heading(-1.2, 0.7) == -1.2
    theta = np.array([3.0, 0.0, -3.0], np.float32)
    assert si.heading_of(theta, 0, 0.5) == pytest.approx(3.5 - 2 * np.pi)  # wrapped
    assert si.heading_of(theta, 1) == 0.0
