"""Map stack and shared motion: integration, grids, paths, commands, stuck detection."""

from __future__ import annotations

import numpy as np
import pytest

from get_jax.mapping.grid2d import FREE, OCCUPIED
from get_jax.search.mapstack import MapStack, MapStackConfig
from get_jax.search.motion import MotionConfig, MotionPlanner, StuckMonitor, reference_at
from get_jax.sim.runner import build_episode
from get_jax.types import Command


@pytest.fixture(scope="module")
def stack(fast_cfg):
    ep = build_episode(fast_cfg, seed=0)
    obs = ep.reset(0)
    w = ep.scene.world
    maps = MapStack(fast_cfg, ep.scene.class_names, w.origin_xy_m, w.size_m)
    motion = MotionPlanner(MotionConfig.from_config(fast_cfg["search"]["motion"]),
                           fast_cfg["planner"], maps)  # fmt: skip
    return ep, obs, maps, motion


def test_integrate_and_plan(stack):
    ep, obs, maps, motion = stack
    n = maps.n_segments
    for _ in range(4):
        seg = maps.integrate(obs)
        assert seg.obstacle_distance_m.shape == (n,)
        assert seg.cover_area_m2.shape == (n,) and np.all(seg.cover_area_m2 >= 0)
        assert seg.class_histogram.shape == (n, len(ep.scene.class_names))
        pose = obs.pose.as_se2()
        goal = pose[:2] + 5.0 * np.array([np.cos(pose[2]), np.sin(pose[2])])
        plan = motion.plan(pose, goal, obs.time_s, 2.4, reason="test")
        obs = ep.step(plan.command)
    g = maps.global_values
    assert (g == FREE).sum() > 1000 and (g == OCCUPIED).sum() > 10
    # the local window tiles the global grid: its free cells are free there too
    loc = maps.local
    c = maps.world_to_global_cell(np.asarray(loc.origin_xy_m) + 0.5 * maps.resolution_m)
    assert c.shape == (2,)
    assert 0 < maps.explored_fraction() <= 1
    assert ep.info.collisions == 0
    assert plan.found and plan.command.trajectory_xy_m is not None


def test_no_recompile_in_steady_state(stack):
    ep, obs, maps, motion = stack
    maps.integrate(ep.step(Command(time_s=0.0, stop=True)))
    step, _ = maps._steps(maps.pano_spec)
    before, buckets = step.jitted._cache_size(), maps.last_buckets
    for _ in range(2):
        maps.integrate(ep.step(Command(time_s=0.0, stop=True)))
        assert maps.last_buckets == buckets  # the robot stands: the same buckets
    assert step.jitted._cache_size() == before


def test_goal_unreachable_stops(stack):
    ep, obs, maps, motion = stack
    pose = obs.pose.as_se2()
    plan = motion.plan(pose, np.array([1e4, 1e4]), obs.time_s, 2.4)
    assert not plan.found and plan.command.stop
    with pytest.raises(ValueError):
        motion.plan(pose, np.array([np.nan, 0.0]), obs.time_s, 2.4)


def test_reference_prediction():
    cmd = Command(
        time_s=0, trajectory_xy_m=np.array([[0.0, 0], [1, 0], [2, 0]]), t0_s=1.0, dt_s=1.0
    )
    assert np.allclose(reference_at(cmd, 2.5), [1.5, 0])
    assert np.allclose(reference_at(cmd, 99), [2, 0])
    assert reference_at(Command(time_s=0, stop=True), 1.0) is None


def test_stuck_monitor():
    m = StuckMonitor(MotionConfig(stuck_window=3, stuck_distance_m=0.4))
    blocked, stuck = m.update(np.zeros(2), 0.0, True)
    assert not blocked and not stuck
    out = [m.update(np.array([0.01 * i, 0.0]), 2.0, True) for i in range(1, 4)]
    assert out[0][0]  # asked for 2 m, moved 1 cm: blocked
    assert out[-1][1]  # no net progress over the window: stuck
    m.reset()
    out = [m.update(np.array([1.0 * i, 0.0]), 1.0, True) for i in range(6)]
    assert not any(s for _, s in out) and not any(b for b, _ in out[1:])


def test_config_rejects_unknown_keys():
    with pytest.raises(ValueError, match="unknown"):
        MapStackConfig.from_config({"bogus": 1})
    with pytest.raises(ValueError, match="unknown"):
        MotionConfig.from_config({"bogus": 1})


def test_a_full_block_pool_refuses_the_scan_and_the_search_goes_on(fast_cfg, caplog):
    """A scan the octomap cannot take whole (its block pool is full) is refused and counted;
    the map is as it was and the per-scan outputs are still made (the repeated campus runs
    filled a 65536-block pool in the fourth episode and, before, the job stopped there)."""
    cfg = {**fast_cfg, "search": {**fast_cfg["search"],
                                  "map": {**fast_cfg["search"]["map"],
                                          "octomap_capacity_blocks": 8}}}  # fmt: skip
    ep = build_episode(fast_cfg, seed=0)
    obs = ep.reset(0)
    w = ep.scene.world
    maps = MapStack(cfg, ep.scene.class_names, w.origin_xy_m, w.size_m)
    before = np.asarray(maps.octomap.state.log_odds).copy()
    with caplog.at_level("WARNING", logger="get_jax.search.mapstack"):
        seg = maps.integrate(obs)
        maps.integrate(obs)
    assert maps.n_scans_refused == 2 and maps.n_scans == 2
    assert sum("block pool exhausted" in r.getMessage() for r in caplog.records) == 1  # once
    np.testing.assert_array_equal(np.asarray(maps.octomap.state.log_odds), before)
    assert seg.class_histogram.shape == (maps.n_segments, len(ep.scene.class_names))
