"""Mode switches of GET, the experienced tour (Eq. 1 order, fading) and the coverage trigger,
on stub maps and planners (no simulator)."""

from __future__ import annotations

import dataclasses
import types

import numpy as np

from get_jax.memory.gmm import GMMParams, GMMSpec
from get_jax.memory.store import TaskMapStore
from get_jax.planning.tsp import TSPConfig, experienced_tour
from get_jax.search.coverage import CoverageSearch
from get_jax.search.experienced import SEMANTIC_MAP, TASK_MAP, ExperiencedSearch
from get_jax.search.get import GetConfig, GetStrategy
from get_jax.search.strategy import (
    COVERAGE,
    EXPERIENCED,
    REASONING,
    Decision,
    SearchTask,
    StepContext,
    Strategy,
)

TASK = SearchTask(target_class="vehicle", instance_name="vehicle-1", size_m=4.5)


class StubMotion:
    """Euclidean distances instead of A*."""

    def distance_matrix_m(self, pts, time_s=None, snap_m=3.0):
        p = np.asarray(pts, np.float64)
        return np.hypot(*(p[:, None, :] - p[None, :, :]).transpose(2, 0, 1))


class StubMaps:
    def __init__(self, regions=(), explored_fraction=0.1, n_scans=0):
        self.regions = list(regions)
        self.frac = explored_fraction
        self.n_scans = n_scans
        self.area = 0.0
        self.global_values = np.zeros((50, 50), np.int8)
        self.global_shape = self.global_values.shape
        self.roadmap = types.SimpleNamespace(
            state=types.SimpleNamespace(explored=np.zeros((50, 50), bool))
        )

    def labelled_regions(self, cls, min_cells=4):
        return self.regions

    def explored_fraction(self):
        return self.frac

    def explored_area_m2(self):
        return self.area

    def unexplored_regions(self, min_area_m2, max_regions):
        labels = np.zeros((50, 50), np.int32)
        labels[40:45, 40:45] = 1
        labels[5:8, 40:45] = 2
        return {
            "centroid_xy_m": np.array([[42.5, 42.5], [6.5, 42.5]]),
            "area_m2": np.array([25.0, 15.0]),
            "labels": labels,
        }

    def global_cell_to_world(self, cells):
        return np.asarray(cells) + 0.5

    def world_to_global_cell(self, xy):
        return np.floor(np.asarray(xy)).astype(np.int64)


def ctx(maps, xy=(0.0, 0.0), i=0):
    return StepContext(
        observation=None, maps=maps, motion=StubMotion(), task=TASK,
        pose_xy_yaw=np.array([xy[0], xy[1], 0.0]), time_s=float(i), cycle_s=2.4, decision_index=i,
    )  # fmt: skip


class StubReasoning:
    def __init__(self, goals, chosen_revisit=None):
        self.goals = list(goals)
        self.calls = 0
        self.chosen_revisit = chosen_revisit  # C_r of the chosen direction, put in the record

    def reset(self, task):
        pass

    def decide(self, c):
        self.calls += 1
        g = self.goals.pop(0) if self.goals else None
        rec = {} if self.chosen_revisit is None else {"chosen_revisit": self.chosen_revisit}
        return Decision(mode=REASONING, goal_xy_m=None if g is None else np.asarray(g, float),
                        llm=True, calls=1, record=rec)  # fmt: skip


def gcfg(
    experienced=True,
    stall_decisions=3,
    coverage_threshold=0.85,
) -> GetConfig:
    """A GetConfig with the nested groups set from flat test arguments."""
    g = GetConfig()
    return dataclasses.replace(
        g,
        experienced=dataclasses.replace(g.experienced, enabled=experienced),
        coverage=dataclasses.replace(g.coverage, stall_decisions=stall_decisions,
                                     threshold=coverage_threshold),
    )  # fmt: skip


def store_with(tmp_path, points):
    s = TaskMapStore(GMMSpec(capacity=8), GMMParams(), tmp_path / "tm.json")
    for p in points:
        s.record_success("vehicle-1", np.asarray(p, np.float64), 1.0)
    return s


def test_get_is_a_strategy():
    g = GetStrategy(GetConfig(), None, None, CoverageSearch())
    assert isinstance(g, Strategy)


def test_experienced_tour_follows_eq1_and_fades(tmp_path):
    pts = [(30.0, 0.0, 0.0), (10.0, 0.0, 0.0), (10.0, 0.0, 0.0), (20.0, 5.0, 0.0)]
    store = store_with(tmp_path, pts)
    exp = ExperiencedSearch(store, TSPConfig(), visit_radius_m=2.0, fade_radius_m=2.0)
    maps = StubMaps()
    assert exp.plan(ctx(maps), allow_regions=False)
    assert exp.source == TASK_MAP
    means, w = store.components("vehicle-1")
    # reference: the Eq. (1) tour on the same distances
    all_pts = np.concatenate([[[0.0, 0.0]], means[:, :2]], 0)
    ref = experienced_tour(StubMotion().distance_matrix_m(all_pts), w / w.sum(), TSPConfig())
    np.testing.assert_allclose(exp.targets_xyz[:, :2], means[np.asarray(ref.order[1:]) - 1, :2])
    first = exp.decide(ctx(maps))
    assert first.mode == EXPERIENCED
    w_before = dict(zip(map(tuple, np.round(means[:, :2], 3)), w, strict=True))
    # reaching the first target without finding anything fades that component
    d = exp.decide(ctx(maps, xy=first.goal_xy_m))
    assert exp.searched[0]
    means2, w2 = store.components("vehicle-1")
    w_after = dict(zip(map(tuple, np.round(means2[:, :2], 3)), w2, strict=True))
    key = tuple(np.round(first.goal_xy_m, 3))
    assert w_after.get(key, 0.0) < w_before[key]
    assert d is None or not np.allclose(d.goal_xy_m, first.goal_xy_m)
    # visiting everything ends the tour
    for p in exp.targets_xyz:
        exp.decide(ctx(maps, xy=p[:2]))
    assert exp.decide(ctx(maps)) is None and not exp.active


def test_experienced_from_semantic_regions():
    regions = [types.SimpleNamespace(centroid_xy_m=(5.0, 5.0), area_m2=10.0),
               types.SimpleNamespace(centroid_xy_m=(1.0, 1.0), area_m2=4.0)]  # fmt: skip
    exp = ExperiencedSearch(None, TSPConfig())
    maps = StubMaps(regions=regions)
    assert not exp.plan(ctx(maps), allow_regions=False)  # a fresh map: no Eq. (2) tour
    exp.reset()
    assert exp.plan(ctx(maps), allow_regions=True)
    assert exp.source == SEMANTIC_MAP
    np.testing.assert_allclose(exp.targets_xyz[:, :2], [[1.0, 1.0], [5.0, 5.0]])  # nearest first


def test_get_switches_experienced_then_reasoning(tmp_path):
    store = store_with(tmp_path, [(8.0, 0.0, 0.0)])
    exp = ExperiencedSearch(store, TSPConfig(), visit_radius_m=2.0)
    reasoning = StubReasoning([(1.0, 1.0)] * 10)
    g = GetStrategy(GetConfig(), reasoning, exp, CoverageSearch(), store)
    maps = StubMaps()
    g.reset(TASK, maps)
    assert g.decide(ctx(maps)).mode == EXPERIENCED
    assert reasoning.calls == 0
    d = g.decide(ctx(maps, xy=(8.0, 0.0)))  # tour target checked, empty -> reasoning search
    assert d.mode == REASONING and reasoning.calls == 1


def test_every_goal_names_its_source():
    """Records say which mode or addition chose the goal (the shares the issue reports)."""
    reasoning = StubReasoning([(10.0, 0.0), (12.0, 0.0), None, None, None])
    g = GetStrategy(gcfg(experienced=False, stall_decisions=3),
                    reasoning, None, CoverageSearch(min_area_m2=1.0))  # fmt: skip
    maps = StubMaps()
    g.reset(TASK, maps)
    srcs = [g.decide(ctx(maps, xy=xy)).record["goal_source"]
            for xy in ((0.0, 0.0), (3.0, 0.0), (9.0, 0.0), (9.0, 0.0), (9.0, 0.0))]  # fmt: skip
    assert srcs == ["dout", "dout", "dout", "dout", "coverage:stall:no_local_target"]
    assert reasoning.calls == 5  # a DoUT decision every cycle (the paper's flow)


def test_stall_triggers_coverage_then_back_to_reasoning():
    reasoning = StubReasoning([None] * 3 + [(1.0, 0.0)] * 5)
    cov = CoverageSearch(TSPConfig(), visit_radius_m=2.0, min_area_m2=1.0)
    g = GetStrategy(gcfg(experienced=False, stall_decisions=3), reasoning, None, cov)
    maps = StubMaps()
    g.reset(TASK, maps)
    modes = [g.decide(ctx(maps)).mode for _ in range(3)]
    assert modes == [REASONING, REASONING, COVERAGE]
    assert cov.trigger == "stall:no_local_target"
    goal = cov.decide(ctx(maps)).goal_xy_m
    d = g.decide(ctx(maps, xy=goal))  # one region covered: back to reasoning search
    assert d.mode == REASONING


def test_reasoning_with_local_targets_never_stalls_and_the_explored_threshold_tours():
    """DoUT decisions that keep finding local targets go on however long they take (no stall
    rule beyond the paper's); the explored-fraction trigger tours every region."""
    reasoning = StubReasoning([(1.0, 0.0)] * 20)
    g = GetStrategy(gcfg(experienced=False), reasoning, None, CoverageSearch(min_area_m2=1.0))
    maps = StubMaps()
    g.reset(TASK, maps)
    modes = []
    for i in range(20):  # 1 m per decision over mapped ground
        c = ctx(maps, xy=(float(i), 0.0))
        g.observe(c)  # the agent calls it every cycle
        modes.append(g.decide(c).mode)
    assert modes == [REASONING] * 20 and g.coverage.n_tours == 0
    g2 = GetStrategy(gcfg(experienced=False, coverage_threshold=0.5), StubReasoning([]), None,
                     CoverageSearch(min_area_m2=1.0))  # fmt: skip
    maps2 = StubMaps(explored_fraction=0.9)
    g2.reset(TASK, maps2)
    d = g2.decide(ctx(maps2))
    assert d.mode == COVERAGE and g2.coverage.trigger == "explored_fraction"
    assert g2.coverage.legs_left == 2  # the threshold trigger tours every region


def test_a_region_given_up_is_left_out_of_every_later_tour():
    """The explored-fraction trigger plans a new tour whenever none is active: once the first
    tour ends, the region given up (no path there) is left out of the next one, so with the
    other region reached no tour is left to plan and reasoning goes on; a new episode forgets
    what was given up."""
    g = GetStrategy(gcfg(experienced=False, coverage_threshold=0.5), StubReasoning([]), None,
                    CoverageSearch(min_area_m2=1.0, visit_radius_m=2.0))  # fmt: skip
    maps = StubMaps(explored_fraction=0.9)
    g.reset(TASK, maps)
    robot = (30.0, 42.5)  # nearer (42.5, 42.5) than (6.5, 42.5)
    assert np.allclose(g.decide(ctx(maps, xy=robot)).goal_xy_m, [42.5, 42.5])
    g.on_unreachable(COVERAGE)
    assert np.allclose(g.decide(ctx(maps, xy=robot)).goal_xy_m, [6.5, 42.5])
    assert g.coverage.given_up_xy_m.tolist() == [[42.5, 42.5]]
    d = g.decide(ctx(maps, xy=(6.5, 42.5)))  # reached: the tour ends and no new one starts
    assert d.mode == REASONING and g.coverage.n_tours == 1
    g.reset(TASK, maps)
    assert np.allclose(g.decide(ctx(maps, xy=robot)).goal_xy_m, [42.5, 42.5])


def test_a_region_reached_is_left_out_of_later_tours():
    """A region the robot drove to but whose point the explored band does not cover stays in the
    map's unexplored regions; once reached it is left out of every later tour of the episode, so
    the next stall goes to the other region, and the one after has nothing to tour."""
    cov = CoverageSearch(TSPConfig(), visit_radius_m=2.0, min_area_m2=1.0)
    maps = StubMaps()
    robot = (30.0, 42.5)
    assert cov.start(ctx(maps, xy=robot), "stall", legs=1)
    assert np.allclose(cov.decide(ctx(maps, xy=robot)).goal_xy_m, [42.5, 42.5])
    assert cov.decide(ctx(maps, xy=(41.5, 42.5))) is None  # reached; the explored raster is empty
    assert cov.reached_xy_m.tolist() == [[42.5, 42.5]]
    assert cov.start(ctx(maps, xy=robot), "stall", legs=1)  # from where the first began
    assert np.allclose(cov.points, [[6.5, 42.5]])
    assert cov.decide(ctx(maps, xy=(6.5, 41.0))) is None
    assert not cov.start(ctx(maps, xy=robot), "stall", legs=1)
    cov.reset()  # a new episode
    assert cov.start(ctx(maps, xy=robot), "stall", legs=1) and len(cov.points) == 2


def test_after_a_stalls_coverage_leg_reasoning_decides_afresh():
    """The stalled decision's local target is not taken: once the leg ends, the next reasoning
    cycle asks the model again instead of driving back to where the robot stalled (which
    stalled again: buildings seed 1 went back and forth for its last 150 s)."""
    cfg = gcfg(experienced=False, stall_decisions=3)
    goals = [None] * 3 + [(float(i) + 2.0, 0.0) for i in range(10)]
    reasoning = StubReasoning(goals)
    cov = CoverageSearch(visit_radius_m=2.0, min_area_m2=1.0)
    g = GetStrategy(cfg, reasoning, None, cov)
    maps = StubMaps()
    g.reset(TASK, maps)
    i, d = 0, None
    while d is None or d.mode != COVERAGE:  # three decisions without a local target: a stall
        c = ctx(maps, xy=(float(i), 0.0), i=i)
        g.observe(c)
        d = g.decide(c)
        i += 1
    calls = reasoning.calls
    leg_end = d.goal_xy_m
    d = g.decide(ctx(maps, xy=leg_end, i=i))  # the leg's region reached: reasoning again
    assert d.mode == REASONING and reasoning.calls == calls + 1 and d.llm
    np.testing.assert_allclose(d.goal_xy_m, goals[calls])  # a new target, not the stalled one
