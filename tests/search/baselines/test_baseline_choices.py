"""Each baseline's choice on a constructed map is what its rule says.

The map stack is the agent's (built from the small-scene config); its global grid is replaced
by a constructed layout, so the shared motion planner's A* and the strategies see exactly it.
"""

from __future__ import annotations

import types

import numpy as np
import pytest

from get_jax.mapping.grid2d import FREE, OCCUPIED, UNKNOWN, Grid2D
from get_jax.search.baselines import (
    BASELINES,
    FrontierNearest,
    FrontierNearestConfig,
    FrontierTsp,
    FrontierTspConfig,
    HierarchicalCoverage,
    HierarchicalCoverageConfig,
    SemanticFrontier,
    SemanticFrontierConfig,
    build_baseline,
)
from get_jax.search.factory import make_strategy
from get_jax.search.mapstack import MapStack
from get_jax.search.motion import MotionConfig, MotionPlanner
from get_jax.search.strategy import FRONTIER, SearchTask, StepContext, Strategy

CLASSES = ("ground", "road", "sidewalk", "lawn", "parking", "building", "roof", "vehicle",
           "pedestrian", "tree")  # fmt: skip
TASK = SearchTask(target_class="vehicle", instance_name="vehicle-1")


@pytest.fixture(scope="module")
def stack(fast_cfg):
    maps = MapStack(fast_cfg, CLASSES, (0.0, 0.0), (80.0, 50.0))
    # the inflation is fixed here so the constructed doors stay passable whatever the config
    mcfg = {**fast_cfg["search"]["motion"], "inflate_radius_m": 0.6}
    motion = MotionPlanner(MotionConfig.from_config(mcfg), fast_cfg["planner"], maps)
    return maps, motion


class Layout:
    """Paint a global grid in world metres (cells ``[ix, iy]``)."""

    def __init__(self, maps: MapStack):
        self.maps = maps
        self.v = np.full(maps.global_values.shape, UNKNOWN, np.int8)

    def c(self, xy):
        return self.maps.world_to_global_cell(np.asarray(xy, np.float64))

    def rect(self, x0, x1, y0, y1, code):
        a, b = self.c((x0, y0)), self.c((x1, y1))
        self.v[a[0] : b[0], a[1] : b[1]] = code

    def room(self, x0, x1, y0, y1):
        """Free inside, a 0.4 m occupied wall ring."""
        self.rect(x0, x1, y0, y1, OCCUPIED)
        self.rect(x0 + 0.4, x1 - 0.4, y0 + 0.4, y1 - 0.4, FREE)


def _ctx(maps, motion, robot_xy, layout: Layout, t=0.0):
    maps.set_global_values(layout.v)
    motion.reset()
    no_detections = types.SimpleNamespace(detections=())
    return StepContext(observation=no_detections, maps=maps, motion=motion, task=TASK,
                       pose_xy_yaw=np.array([robot_xy[0], robot_xy[1], 0.0]), time_s=t,
                       cycle_s=1.0, decision_index=0)  # fmt: skip


def _decide(strategy, ctx):
    strategy.reset(TASK, ctx.maps)
    d = strategy.decide(ctx)
    assert d.mode == FRONTIER
    return d


def test_registry_and_protocol(fast_cfg):
    assert set(BASELINES) == {"frontier_nearest", "frontier_tsp", "hierarchical_coverage",
                              "semantic_frontier"}  # fmt: skip
    for name in BASELINES:
        s = build_baseline({"name": name}, fast_cfg)
        assert isinstance(s, Strategy) and s.name == name
    with pytest.raises(ValueError, match="unknown baseline"):
        build_baseline({"name": "nope"})
    with pytest.raises(ValueError, match="unknown method keys"):
        build_baseline({"name": "frontier_tsp", "max_viewpoint": 3})
    with pytest.raises(ValueError, match="must be finite"):
        build_baseline({"name": "frontier_nearest", "reach_radius_m": -1.0})


def _two_doors(maps):
    """Room x 10..50, y 10..40 split by an inner wall at x = 30 (open at the top).
    Door A (east wall, y 12..14) is near in a straight line but far by path from the robot at
    (28, 12); door B (west wall, y 35..37) is farther in a straight line but nearer by path."""
    L = Layout(maps)
    L.room(10, 50, 10, 40)
    L.rect(29.8, 30.2, 10, 36, OCCUPIED)
    L.rect(49.4, 50.0, 12, 14, FREE)  # door A
    L.rect(10.0, 10.6, 35, 37, FREE)  # door B
    return L


def test_nearest_picks_nearest_by_path_not_straight_line(stack):
    maps, motion = stack
    ctx = _ctx(maps, motion, (28.0, 12.0), _two_doors(maps))
    s = FrontierNearest(FrontierNearestConfig())
    d = _decide(s, ctx)
    fr = s.frontiers(ctx)
    assert fr.n == 2
    assert d.goal_xy_m[0] < 11.0 and 35.0 <= d.goal_xy_m[1] <= 37.0  # door B
    rec = d.record["frontier_nearest"]
    assert rec["path_m"] >= np.hypot(*(d.goal_xy_m - [28.0, 12.0])) - 1e-6
    # the goal is kept while alive; blacklisted once reached with its frontier left
    assert s.decide(ctx).record["frontier_nearest"].get("kept")
    at_b = _ctx(maps, motion, d.goal_xy_m + [0.5, 0.0], _two_doors(maps))
    d2 = s.decide(at_b)
    assert s.n_blacklisted == 1 and d2.goal_xy_m[0] > 49.0  # door A next
    # unreachable (planner hook): blacklisted, nothing left -> blacklist cleared and retried
    s.on_unreachable(FRONTIER)
    d3 = s.decide(at_b)
    assert d3.record["frontier_nearest"].get("blacklist_cleared") and d3.goal_xy_m is not None


def _corridor(maps, doors_x):
    """Corridor x 10..70, y 24..26, closed at both ends, 2 m doors in its north wall."""
    L = Layout(maps)
    L.room(10, 70, 23.6, 26.4)
    for x in doors_x:
        L.rect(x - 1.0, x + 1.0, 26.0, 26.4, FREE)
    return L


# door centres in the middle of 4 m viewpoint tiles (and away from 8 m tile edges)
DOORS = (36.0, 44.0, 48.0, 52.0, 60.0)


def test_tsp_tour_order_differs_from_nearest(stack):
    maps, motion = stack
    L = _corridor(maps, DOORS)
    robot = (41.0, 25.0)
    near = _decide(FrontierNearest(FrontierNearestConfig()), _ctx(maps, motion, robot, L))
    assert abs(near.goal_xy_m[0] - 44.0) < 1.0  # nearest door: 3 m east
    s = FrontierTsp(FrontierTspConfig())
    d = _decide(s, _ctx(maps, motion, robot, L))
    # open tour: west door first (5 m), then the east ones in order: 5 + 24 < 19 + 24
    assert abs(d.goal_xy_m[0] - 36.0) < 1.0
    assert np.allclose(np.round(s.tour_xy_m[:, 0]), DOORS, atol=1.0)
    rec = d.record["frontier_tsp"]
    assert rec["tour_exact"] and rec["reachable"] == len(DOORS)
    assert 29.0 <= rec["tour_cost_m"] <= 35.0
    # replan when the first viewpoint is explored: its door becomes a wall
    L2 = _corridor(maps, DOORS[1:])
    d2 = s.decide(_ctx(maps, motion, robot, L2, t=1.0))
    assert abs(d2.goal_xy_m[0] - 44.0) < 1.0 and not d2.record["frontier_tsp"].get("kept")


def test_hierarchical_local_tour_joins_global(stack):
    maps, motion = stack
    L = _corridor(maps, DOORS)
    robot = (41.0, 25.0)
    s = HierarchicalCoverage(HierarchicalCoverageConfig(local_window_m=30.0, subspace_m=16.0))
    d = _decide(s, _ctx(maps, motion, robot, L))
    rec = d.record["hierarchical_coverage"]
    # doors at 36..52 lie inside the +-15 m window; 60 is the global subspace
    assert rec["local_viewpoints"] == 4 and rec["global_subspaces"] == 1
    assert abs(s.global_tour_xy_m[0][0] - 60.0) < 1.0
    # the local tour ends towards the global one: west door first, east doors, then exit
    assert np.allclose(np.round(s.local_tour_xy_m[:, 0]), DOORS[:4], atol=1.0)
    assert abs(d.goal_xy_m[0] - 36.0) < 1.0
    assert rec["exploring"] >= 2 and rec["explored"] + rec["unknown"] >= 1
    # without local viewpoints the goal is the first global subspace
    L2 = _corridor(maps, (60.0,))
    d2 = _decide(s, _ctx(maps, motion, robot, L2))
    assert d2.record["hierarchical_coverage"]["goal_from"] == "global"
    assert abs(d2.goal_xy_m[0] - 60.0) < 1.0


def test_semantic_weight_pulls_towards_related_labels(stack, monkeypatch):
    maps, motion = stack
    L = Layout(maps)
    L.room(10, 70, 10, 40)
    L.rect(69.4, 70.0, 24.0, 26.0, FREE)  # door E: 25 m from the robot
    L.rect(10.0, 10.6, 24.0, 26.0, FREE)  # door W: 35 m
    robot = (45.0, 25.0)
    # a parking area seen just outside the west door
    lab = np.full(maps.global_values.shape, -1, np.int32)
    a, b = maps.world_to_global_cell((3.0, 18.0)), maps.world_to_global_cell((9.0, 32.0))
    lab[a[0] : b[0], a[1] : b[1]] = CLASSES.index("parking")
    grid = Grid2D(lab, maps.global_origin_xy_m, maps.global_resolution_m)
    monkeypatch.setattr(SemanticFrontier, "label_grid", lambda self, ctx: grid)
    plain = SemanticFrontier(
        SemanticFrontierConfig(semantic_weight=0.0, related_classes={"vehicle": ["parking"]})
    )
    d0 = _decide(plain, _ctx(maps, motion, robot, L))
    assert d0.goal_xy_m[0] > 69.0  # equal gains: the nearer door
    sem = SemanticFrontier(
        SemanticFrontierConfig(semantic_weight=4.0, related_classes={"vehicle": ["parking"]})
    )
    d1 = _decide(sem, _ctx(maps, motion, robot, L))
    r = d1.record["semantic_frontier"]
    assert d1.goal_xy_m[0] < 11.0 and r["semantic"] > 0 and r["semantic_candidates"] >= 1
    # unrelated labels do not count
    other = SemanticFrontier(SemanticFrontierConfig(related_classes={"vehicle": ["tree"]}))
    assert _decide(other, _ctx(maps, motion, robot, L)).goal_xy_m[0] > 69.0


def test_no_frontier_holds_still(stack):
    maps, motion = stack
    L = Layout(maps)
    L.room(10, 30, 10, 30)
    for name in BASELINES:
        d = _decide(build_baseline({"name": name}), _ctx(maps, motion, (20.0, 20.0), L))
        assert d.goal_xy_m is None and d.command is None


def test_the_factory_builds_every_baseline_from_its_registry(fast_cfg):
    cfg = dict(fast_cfg)
    for name in BASELINES:
        cfg["method"] = {"name": name}
        s = make_strategy(cfg, None)
        assert s.name == name and not s.update_task_map and s.candidates is not None
    cfg["method"] = {"name": "frontier_nope"}
    with pytest.raises(ValueError, match="unknown method 'frontier_nope'"):
        make_strategy(cfg, None)
