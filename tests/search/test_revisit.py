"""C_r on searched ground (get_jax.search.revisit) against analytic scenes, and bad input."""

from __future__ import annotations

import numpy as np
import pytest

from get_jax.mapping.grid2d import FREE, OCCUPIED, UNKNOWN
from get_jax.search.checked import SearchedArea
from get_jax.search.revisit import OldSearchedArea, searched_segment_areas

RES = 0.2
ORIGIN = np.array([-50.0, -50.0])
N_SEG = 4
THETA = np.array([0.0, np.pi / 2, np.pi, -np.pi / 2])  # east, north, west, south (90 deg each)


def _world(code=FREE) -> np.ndarray:
    return np.full((500, 500), code, np.int8)  # 100 m x 100 m around the origin


def _area(points=(), radius_m=5.0) -> SearchedArea:
    a = SearchedArea(ORIGIN, np.array([100.0, 100.0]), radius_m, resolution_m=RES)
    for p in points:
        a.add(np.asarray(p, np.float64))
    return a


def _areas(grid, searched, xy=(0.0, 0.0), max_range_m=20.0, rays=64):
    return searched_segment_areas(THETA, np.asarray(xy), grid, ORIGIN, RES, searched,
                                  max_range_m, rays)  # fmt: skip


def test_open_ground_covers_a_quarter_disc_per_segment_and_nothing_overlaps():
    cover, overlap = _areas(_world(), _area())
    np.testing.assert_allclose(cover, np.pi * 20.0**2 / 4, rtol=1e-3)
    np.testing.assert_array_equal(overlap, 0.0)


def test_a_searched_disc_ahead_overlaps_only_its_segment_by_its_area():
    # ground searched around (12, 0): a 5 m disc, wholly inside the east segment's quarter
    cover, overlap = _areas(_world(), _area([(12.0, 0.0)]))
    assert overlap[0] == pytest.approx(np.pi * 5.0**2, rel=0.05)  # raster and ray sampling
    np.testing.assert_array_equal(overlap[1:], 0.0)
    c_r = overlap / cover
    assert c_r[0] == pytest.approx(25.0 / 100.0, rel=0.05)  # disc area / quarter-disc area


def test_a_wall_ends_the_covered_free_space():
    grid = _world()
    grid[int((10.0 - ORIGIN[0]) / RES) :, :] = OCCUPIED  # a wall at x = 10 m, solid behind
    cover, _ = _areas(grid, _area())
    assert cover[0] == pytest.approx(100.0, rel=0.03)  # east: the triangle |y| <= x <= 10 m
    assert cover[2] == pytest.approx(np.pi * 400.0 / 4, rel=1e-3)  # west: untouched


def test_unknown_ground_is_not_covered():
    assert not _areas(_world(UNKNOWN), _area())[0].any()
    grid = _world(UNKNOWN)
    c = (np.argwhere(np.ones(grid.shape, bool)) + 0.5) * RES + ORIGIN  # cell centres
    inside = (np.hypot(*c.T) <= 10.0).reshape(grid.shape)
    grid[inside] = FREE  # only a 10 m disc around the robot is known
    cover, _ = _areas(grid, _area())
    np.testing.assert_allclose(cover, np.pi * 100.0 / 4, rtol=0.03)


def test_old_searched_ground_holds_only_the_path_driven_more_than_after_m_ago():
    old = OldSearchedArea(_area(radius_m=10.0), after_m=10.0)
    for x in np.arange(0.0, 25.0, 1.0):  # 24 m east
        old.add(np.array([x, 0.0]))
    # poses up to x = 14 (10 m behind x = 24) are in; the disc of x = 14 reaches x = 24
    assert old.contains(np.array([[14.0, 9.0], [-9.0, 0.0]])).all()
    assert not old.contains(np.array([[24.5, 0.0], [24.0, 9.9]])).any()
    # so the robot at x = 24 sees its old path behind it (west), not its recent one
    cover, overlap = _areas(_world(), old, xy=(24.0, 0.0))
    assert overlap[2] > 0.5 * cover[2] and overlap[0] == 0.0


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="after_m"):
        OldSearchedArea(_area(), after_m=0.0)
    with pytest.raises(ValueError, match="finite"):
        OldSearchedArea(_area(), after_m=1.0).add(np.array([np.nan, 0.0]))
    with pytest.raises(ValueError, match="theta_world_rad"):
        searched_segment_areas(np.array([np.nan]), np.zeros(2), _world(), ORIGIN, RES, _area(),
                               20.0)  # fmt: skip
    with pytest.raises(ValueError, match="robot_xy_m"):
        searched_segment_areas(THETA, np.array([np.inf, 0.0]), _world(), ORIGIN, RES, _area(),
                               20.0)  # fmt: skip
    with pytest.raises(ValueError, match="max_range_m"):
        _areas(_world(), _area(), max_range_m=0.0)


def test_the_evaluator_gets_c_r_on_the_ground_searched_earlier():
    """With ``revisit_searched_after_m`` the Evaluator's (S_cover, S_overlap) are the searched
    ground's, not the roadmap band's; the decision sequence keeps what the Evaluator saw."""
    from search_cfg import compose_search

    from get_jax.sim.runner import build_agent, build_episode, search_task

    cfg = compose_search(
        [
            "method.revisit_searched_after_m=3.0",
            "method.mark_searched_m=6.0",
            "method.commit_distance_m=0",
            "method.approach_candidates=false",
            "search.agent.approach_on_identified=false",
        ]
    )  # a DoUT decision every cycle, no approaches
    ep = build_episode(cfg, seed=0)
    agent = build_agent(cfg, ep, None)
    obs = ep.reset(0)
    agent.reset(search_task(ep.info.task))
    reasoning = agent.strategy.reasoning
    for _ in range(8):
        obs = ep.step(agent.act(obs), llm=agent.last_llm)
    old = reasoning.searched_old
    assert old is not None and old.odometer_m > 3.0  # the robot drove past after_m
    assert len(reasoning.rows) > 0
    row = reasoning.rows[-1]
    assert row["overlap_area_m2"].sum() > 0  # ground it passed is searched-earlier ground
    assert np.all(row["overlap_area_m2"] <= row["cover_area_m2"] + 1e-3)
    seg = agent.maps.segments
    assert not np.allclose(row["cover_area_m2"], seg.cover_area_m2)  # not the roadmap's
    # the Evaluator's C_r of the last DoUT decision is this row's S_overlap / S_cover
    last = [r for r in agent.records if "dout" in r][-1]
    c_r = np.asarray(last["dout"]["evaluation"]["revisit"])
    cov = row["cover_area_m2"] > 0
    np.testing.assert_allclose(c_r[cov], (row["overlap_area_m2"] / row["cover_area_m2"])[cov],
                               atol=1e-5)  # fmt: skip
    seq = reasoning.sequence(tuple(agent.maps.class_names), "test")
    np.testing.assert_array_equal(seq.overlap_area_m2[-1], row["overlap_area_m2"])
    with pytest.raises(ValueError, match="mark_searched_m"):
        build_agent(compose_search(["method.revisit_searched_after_m=3.0",
                                    "method.mark_searched_m=0"]), ep, None)  # fmt: skip
