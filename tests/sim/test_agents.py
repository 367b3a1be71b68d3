"""Moving agents stay on their lanes (roads, sidewalks, corridors) and never enter buildings."""

from __future__ import annotations

import numpy as np
import pytest

from get_jax.sim.agents import KIND_PEDESTRIAN, KIND_VEHICLE
from get_jax.sim.scene import generate
from get_jax.sim.scene_spec import load_scene_spec


def _footprint_cells(scene, t):
    """Ground classes and obstacle flags under every agent's footprint (sampled points)."""
    w = scene.world
    ag = scene.agents
    p = ag.poses(t)
    out = []
    for k in range(ag.n):
        hx, hy = ag.half_size_m[k]
        lx, ly = np.meshgrid(np.linspace(-hx, hx, 5), np.linspace(-hy, hy, 5))
        c, s = np.cos(p[k, 2]), np.sin(p[k, 2])
        xy = np.stack([p[k, 0] + c * lx - s * ly, p[k, 1] + s * lx + c * ly], -1).reshape(-1, 2)
        if ag.kind[k] == KIND_PEDESTRIAN:
            xy = xy[np.hypot(*(xy - p[k, :2]).T) <= hx + 1e-9]
        cells = w.world_to_cell(xy)
        assert np.all((cells >= 0) & (cells < np.array(w.shape))), "agent left the map"
        out.append(
            (
                ag.kind[k],
                w.ground_class[cells[:, 0], cells[:, 1]],
                scene.obstacle_grid(2.0)[cells[:, 0], cells[:, 1]],
            )
        )
    return out


@pytest.mark.parametrize("name", ["small", "campus"])
def test_campus_agents_on_lanes(name):
    scene = generate(load_scene_spec(name), 2)
    w = scene.world
    road, sidewalk = w.class_id("road"), w.class_id("sidewalk")
    assert (scene.agents.kind == KIND_VEHICLE).any() and (
        scene.agents.kind == KIND_PEDESTRIAN
    ).any()
    for t in np.linspace(0.0, 300.0, 13):
        for kind, ground, blocked in _footprint_cells(scene, t):
            assert not blocked.any(), "agent inside static geometry"
            expect = road if kind == KIND_VEHICLE else sidewalk
            assert np.all(ground == expect)


def test_building_pedestrians_stay_in_corridors():
    scene = generate(load_scene_spec("buildings"), 0)
    corridor = scene.world.class_id("corridor")
    for t in np.linspace(0.0, 200.0, 9):
        for _, ground, blocked in _footprint_cells(scene, t):
            assert not blocked.any()
            assert np.all(ground == corridor)


def test_agents_move_and_are_deterministic(small_scene):
    a = small_scene.agents.poses(0.0)
    b = small_scene.agents.poses(5.0)
    speeds = np.hypot(*(b[:, :2] - a[:, :2]).T) / 5.0
    assert np.all(speeds > 0.1)
    assert np.all(speeds <= small_scene.agents.speed_mps + 1e-9)
    np.testing.assert_array_equal(small_scene.agents.poses(5.0), b)


def test_vehicles_on_one_lane_never_overlap():
    scene = generate(load_scene_spec("campus"), 0)
    ag = scene.agents
    veh = np.flatnonzero(ag.kind == KIND_VEHICLE)
    for t in np.linspace(0, 120, 7):
        p = ag.poses(t)[veh]
        d = np.hypot(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1])
        same_lane = np.all(ag.lane_rect_m[veh][:, None] == ag.lane_rect_m[veh][None], -1)
        np.fill_diagonal(same_lane, False)
        assert np.all(d[same_lane] > 4.5)
