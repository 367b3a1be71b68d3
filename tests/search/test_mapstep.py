"""The one map step (``search.mapstep.map_step``) equals the chain of separately jitted kernels
it replaced, bit for bit, on a recorded scan sequence (every map: octomap, roadmap and its PRNG
key, ESDF window, global grid, local window, and the per-segment outputs)."""

from __future__ import annotations

import dataclasses

import jax
import numpy as np
import pytest

from get_jax.mapping.grid2d import UNKNOWN
from get_jax.search import mapstep
from get_jax.search.mapstack import MapStack
from get_jax.sim.runner import build_episode
from get_jax.types import Command


def _drive(ep, obs, k: int) -> Command:
    """A fixed trajectory command: ahead, turning a little (the scans move through the map)."""
    p = obs.pose.as_se2().astype(np.float64)
    t = obs.time_s + 0.25 * np.arange(12)
    yaw = p[2] + 0.15 * (k % 3 - 1) * np.arange(12) * 0.25
    traj = p[:2] + np.cumsum(0.25 * np.stack([np.cos(yaw), np.sin(yaw)], -1), 0)
    return Command(time_s=obs.time_s, trajectory_xy_m=traj, t0_s=float(t[0]), dt_s=0.25)


@pytest.fixture(scope="module")
def recorded(fast_cfg):
    """Seven observations of the small scene along a drive (a recorded scan sequence)."""
    ep = build_episode(fast_cfg, seed=0)
    obs = ep.reset(0)
    seq = [obs]
    for k in range(6):
        obs = ep.step(_drive(ep, obs, k))
        seq.append(obs)
    return ep, seq


def _leaves(maps: MapStack) -> list[np.ndarray]:
    return [np.asarray(x) for x in jax.tree.leaves(maps.map_state())]


def test_map_step_equals_the_kernel_chain_bit_for_bit(fast_cfg, recorded):
    ep, seq = recorded
    w = ep.scene.world
    step = MapStack(fast_cfg, ep.scene.class_names, w.origin_xy_m, w.size_m, seed=3)
    chain = MapStack(fast_cfg, ep.scene.class_names, w.origin_xy_m, w.size_m, seed=3)
    chain._chain = True  # the reference: the chain of separately jitted kernels
    assert not step._chain
    for i, obs in enumerate(seq):
        a, b = step.integrate(obs), chain.integrate(obs)
        if i == 3:  # a blocked robot: forced re-projection and ESDF rebuild
            xy = obs.pose.as_se2()[:2]
            step.rebuild_esdf(xy)
            chain.rebuild_esdf(xy)
        for name in ("obstacle_distance_m", "cover_area_m2", "overlap_area_m2",
                     "segment_yaw_rad"):  # fmt: skip
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
        np.testing.assert_array_equal(a.class_histogram, b.class_histogram)
        for x, y in zip(_leaves(step), _leaves(chain), strict=True):
            assert x.dtype == y.dtype and x.shape == y.shape
            np.testing.assert_array_equal(x, y, err_msg=f"scan {i}")
        assert step._global_host is None  # no host copy of the grid until asked for
        np.testing.assert_array_equal(step.global_values, chain.global_values)
        assert step.global_shape == step.global_values.shape
        np.testing.assert_array_equal(step.local.values, chain.local.values)
        np.testing.assert_array_equal(step.local.origin_xy_m, chain.local.origin_xy_m)
        assert step.explored_fraction() == chain.explored_fraction()
    assert int(step.octomap.state.n_scans) == len(seq)
    assert (step.global_values != UNKNOWN).sum() > 1000


def test_map_step_is_pure_and_compiles_once(fast_cfg, recorded):
    """The step is a pure function of (params, state, scan): run twice from the same state it
    gives the same new state; the map stack compiles it once for a steady bucket."""
    ep, seq = recorded
    w = ep.scene.world
    maps = MapStack(fast_cfg, ep.scene.class_names, w.origin_xy_m, w.size_m)
    maps.integrate(seq[0])
    step, _ = maps._steps(maps.pano_spec)
    prep = maps._prepare(seq[1])
    prep["mask"] = seq[1].panorama_mask
    scan = maps._scan_input(prep)
    nodonate = mapstep.make_map_step(maps._step_spec(maps.pano_spec), donate=False)
    s0 = maps.map_state()
    s1, i1 = nodonate(maps.params, s0, scan)
    s2, i2 = nodonate(maps.params, s0, scan)
    for x, y in zip(jax.tree.leaves((s1, i1)), jax.tree.leaves((s2, i2)), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    # jit's cache is shared by every map stack of this spec (earlier tests may have filled it):
    # count what this stack adds, then show a second stack of the same spec compiles nothing
    n0 = step.jitted._cache_size()
    seen = {maps.last_buckets}
    for obs in seq[1:5]:
        maps.integrate(obs)
        seen.add(maps.last_buckets)
    n1 = step.jitted._cache_size()
    assert n1 - n0 <= len(seen)  # at most one compile per (points, rays) bucket pair
    again = MapStack(fast_cfg, ep.scene.class_names, w.origin_xy_m, w.size_m)
    for obs in seq[:5]:
        again.integrate(obs)
    assert step.jitted._cache_size() == n1  # the same bucket pairs: no new compile


def test_skipped_and_empty_scans_leave_the_octomap(fast_cfg, recorded):
    """An empty scan (or one the stride skips) does not touch the octomap but still updates
    the 2-D maps; a scan of only non-finite points is empty."""
    ep, seq = recorded
    w = ep.scene.world
    maps = MapStack(fast_cfg, ep.scene.class_names, w.origin_xy_m, w.size_m)
    maps.integrate(seq[0])
    before = np.asarray(maps.octomap.state.log_odds).copy()
    import dataclasses

    bad = dataclasses.replace(seq[1], points_world=np.full((50, 3), np.nan, np.float32))
    seg = maps.integrate(bad)
    np.testing.assert_array_equal(np.asarray(maps.octomap.state.log_odds), before)
    assert seg.obstacle_distance_m.shape == (maps.n_segments,)
    assert np.all(np.isinf(seg.obstacle_distance_m))  # no point: no obstacle in any sector
    assert maps.n_scans == 2 and maps.n_scans_refused == 0


def test_warmup_compiles_every_bucket_pair_and_leaves_the_maps(fast_cfg, recorded):
    """``MapStack.warmup`` integrates a synthetic scan of every (point bucket, ray bucket) pair
    into a copy of the maps: afterwards no live scan compiles, and the maps are as before."""
    ep, seq = recorded
    w = ep.scene.world
    search, octo = fast_cfg["search"], fast_cfg["octomap"]
    cfg = {
        **fast_cfg,
        "search": {**search, "map": {**search["map"], "point_buckets": [4096, 8192]}},
        "octomap": {**octo, "spec": {**octo["spec"], "buckets": [4096, 16384]}},
    }
    every = MapStack(cfg, ep.scene.class_names, w.origin_xy_m, w.size_m)
    # the octomap takes every scan: ray bucket 0 only for an empty scan (the smallest bucket)
    assert every.config.scan_stride == 1
    assert every.warmup_scans() == [(4096, 0), (4096, 4096), (8192, 4096), (8192, 16384)]
    cfg["search"]["map"]["scan_stride"] = 2  # every other scan skips the octomap: (p, 0) too
    maps = MapStack(cfg, ep.scene.class_names, w.origin_xy_m, w.size_m)
    ref = MapStack(cfg, ep.scene.class_names, w.origin_xy_m, w.size_m)
    hw = np.asarray(seq[0].panorama_mask).shape
    maps.integrate(seq[0])
    ref.integrate(seq[0])
    first = maps.last_buckets
    step, _ = maps._steps(maps.pano_spec)
    n0 = step.jitted._cache_size()  # (jit's cache is shared by the map stacks of one spec)
    out = maps.warmup(hw)
    assert out["pairs"] == [(4096, 0), (4096, 4096), (8192, 0), (8192, 4096), (8192, 16384)]
    for x, y in zip(_leaves(maps), _leaves(ref), strict=True):
        np.testing.assert_array_equal(x, y)  # the maps are as they were
    assert maps.n_scans == 1 and maps.segments is not None and maps.last_buckets == first
    n = step.jitted._cache_size()
    assert first in out["pairs"] and n - n0 == len(out["pairs"]) - 1  # each other pair once
    # live scans of other pairs: a scan the octomap skips (scan_stride), two scans' points in
    # one (8192 points, 16384 rays), and that scan skipped by the octomap (8192 points, no rays)
    big = dataclasses.replace(
        seq[2], points_world=np.concatenate([seq[2].points_world, seq[1].points_world])
    )
    assert 4096 < len(big.points_world) <= 8192
    live = [(seq[1], None), (big, None), (big, False)]
    got = []
    for obs, octo in live:  # no new compile, the same maps as without the warm-up
        maps._integrate(obs, octomap=octo)
        ref._integrate(obs, octomap=octo)
        got.append(maps.last_buckets)
        assert step.jitted._cache_size() == n
    assert got[1:] == [(8192, 16384), (8192, 0)]
    for x, y in zip(_leaves(maps), _leaves(ref), strict=True):
        np.testing.assert_array_equal(x, y)
