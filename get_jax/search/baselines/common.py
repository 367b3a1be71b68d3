"""What the frontier baselines share: config, goal bookkeeping, path-cost queries.

Every baseline is a :class:`~get_jax.search.strategy.Strategy` on the agent's shared map stack
and motion planner (the agent handles the identified target, stuck recovery and motion for
every method alike). The baselines have no reasoning: before their frontier choice they drive to
unidentified detections of the target class (``approach_candidates``, the rule of
:mod:`get_jax.search.candidates`, parameters in ``search.candidates``), so the detector can
identify them. :class:`FrontierStrategy` adds the goal bookkeeping the frontier methods have in
common:

- a goal (a frontier viewpoint) is kept while it is *alive*: not reached (``reach_radius_m``),
  frontier cells still within ``keep_radius_m`` of it, held for less than ``max_goal_s``, and
  no replanning is due (subclasses: e.g. a tour's first viewpoint explored);
- a reached goal whose frontier did not clear, a goal held too long, and a goal the motion
  planner cannot reach (the agent's ``on_unreachable`` hook) are *blacklisted*: frontier
  viewpoints within ``blacklist_radius_m`` of a blacklisted point are not chosen again (cells
  that the sensor cannot observe from the free space would otherwise be chased for ever);
- when no candidate is left but points are blacklisted, the blacklist is cleared once per
  ``retry_s`` (revisit), else the robot holds still (the world is explored).

Path costs are A* lengths on the planner's inflated global grid
(``MotionPlanner.distance_matrix_m``: the same raster and corner rule as the motion itself).
Queries are evaluated lazily, best Euclidean bound first (:func:`lazy_best`): the path length is
never shorter than the straight line, so the search stops once no remaining bound can beat the
best evaluated score (exact), or after ``max_path_queries`` A* queries.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from get_jax.planning.tsp import TSPConfig
from get_jax.search.baselines.frontiers import FrontierConfig, Frontiers, extract_frontiers
from get_jax.search.candidates import CandidateApproach, CandidateConfig
from get_jax.search.mapstack import MapStack
from get_jax.search.strategy import FRONTIER, Decision, SearchTask, StepContext, StrategyBase


@dataclasses.dataclass(frozen=True)
class FrontierStrategyConfig:
    """Keys shared by the baselines' method configs (``configs/method/<name>.yaml``)."""

    name: str = "frontier"
    frontier: FrontierConfig = FrontierConfig()  # node ``frontier``
    reach_radius_m: float = 1.5  # a goal this close is reached
    keep_radius_m: float = 2.0  # a goal stays alive while frontier cells are this close
    blacklist_radius_m: float = 3.0  # viewpoints this close to a blacklisted point are skipped
    max_goal_s: float = 60.0  # a goal held this long is given up (blacklisted)
    max_path_queries: int = 8  # A* queries per decision (lazy_best)
    retry_s: float = 30.0  # with nothing left, clear the blacklist at most this often
    update_task_map: bool = False  # baselines do not feed the task map
    approach_candidates: bool = True  # drive to unidentified detections first (search.candidates)

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]):
        cfg = dict(cfg)
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(cfg) - names
        if unknown:
            raise ValueError(
                f"unknown method keys {sorted(unknown)} for {cls.__name__}; "
                f"expected {sorted(names)}"
            )
        if "frontier" in cfg:
            cfg["frontier"] = FrontierConfig.from_config(cfg["frontier"])
        for f in dataclasses.fields(cls):
            if f.name in cfg and isinstance(cfg[f.name], list):
                cfg[f.name] = tuple(cfg[f.name])
        out = cls(**cfg)
        for f in dataclasses.fields(cls):
            v = getattr(out, f.name)
            if isinstance(v, float) and not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{cls.__name__}.{f.name} must be finite and >= 0, got {v}")
        return out


def world_rect(maps: MapStack) -> tuple[np.ndarray, np.ndarray]:
    lo = np.asarray(maps.world_origin_xy_m, np.float64)
    return lo, lo + np.asarray(maps.world_size_xy_m, np.float64)


def lazy_best(
    start_xy_m: np.ndarray,
    points_xy_m: np.ndarray,
    score: Callable[[np.ndarray, np.ndarray], np.ndarray],
    path_cost: Callable[[np.ndarray], float],
    max_queries: int,
) -> tuple[int | None, float, dict[int, float]]:
    """The point minimising ``score(indices, cost_m)``, cost = path length.

    ``score`` must be non-decreasing in the cost, so ``score(i, euclid_i)`` bounds it from
    below. Returns ``(best index or None, its score, {index: path cost of every query})``.
    """
    pts = np.asarray(points_xy_m, np.float64).reshape(-1, 2)
    if len(pts) == 0:
        return None, math.inf, {}
    idx = np.arange(len(pts))
    eu = np.hypot(*(pts - np.asarray(start_xy_m, np.float64)).T)
    bound = np.asarray(score(idx, eu), np.float64)
    best, best_v, costs = None, math.inf, {}
    for i in np.argsort(bound, kind="stable"):
        if bound[i] >= best_v or len(costs) >= max_queries:
            break
        c = float(path_cost(pts[i]))
        costs[int(i)] = c
        if math.isfinite(c):
            v = float(score(np.array([i]), np.array([c]))[0])
            if v < best_v:
                best, best_v = int(i), v
    return best, best_v, costs


class FrontierStrategy(StrategyBase):
    """Base of the frontier baselines (module docstring). Subclasses implement ``select``."""

    config_class = FrontierStrategyConfig

    def __init__(
        self,
        config: FrontierStrategyConfig,
        tsp: TSPConfig | None = None,
        candidates: CandidateConfig | None = None,
    ):
        self.config = config
        self.tsp = tsp or TSPConfig()  # the tour solvers' settings (frontier_tsp, hierarchical)
        self.name = config.name
        self.update_task_map = config.update_task_map
        self.candidates = (
            CandidateApproach(candidates or CandidateConfig()) if config.approach_candidates
            else None
        )  # fmt: skip
        self.task: SearchTask | None = None

    # ------------------------------------------------------------------ episode
    def reset(self, task: SearchTask, maps: MapStack) -> None:
        self.task = task
        self.blacklist: list[np.ndarray] = []
        self.goal: np.ndarray | None = None
        self.goal_since_s = 0.0
        self.last_retry_s = -math.inf
        self._cache: tuple[Any, Frontiers] | None = None
        self.n_selections = 0
        self.n_blacklisted = 0
        if self.candidates is not None:
            self.candidates.reset(task.target_class)

    def observe(self, ctx: StepContext) -> None:
        if self.candidates is not None:
            self.candidates.observe(ctx)

    def on_interrupted(self, mode: str) -> None:
        if self.candidates is not None:
            self.candidates.on_interrupted(mode)

    def on_unreachable(self, mode: str) -> None:
        """The motion planner found no path to the current goal: blacklist it."""
        if self.candidates is not None:
            self.candidates.on_unreachable(mode)
        if self.goal is not None:
            self._blacklist(self.goal)
            self.goal = None

    # ------------------------------------------------------------------ helpers
    def _blacklist(self, xy: np.ndarray) -> None:
        self.blacklist.append(np.asarray(xy, np.float64).copy())
        self.n_blacklisted += 1

    def frontiers(self, ctx: StepContext) -> Frontiers:
        """This scan's frontiers (cached per scan)."""
        maps = ctx.maps
        key = (maps.n_scans, ctx.decision_index, ctx.time_s)
        if self._cache is None or self._cache[0] != key:
            lo, hi = world_rect(maps)
            fr = extract_frontiers(
                maps.global_values, maps.global_origin_xy_m, maps.global_resolution_m, lo, hi,
                self.config.frontier, obstacles=ctx.motion.global_obstacles(ctx.time_s),
            )  # fmt: skip
            self._cache = (key, fr)
        return self._cache[1]

    def allowed(self, points_xy_m: np.ndarray) -> np.ndarray:
        """(n,) bool: points farther than ``blacklist_radius_m`` from every blacklisted one."""
        pts = np.asarray(points_xy_m, np.float64).reshape(-1, 2)
        if not self.blacklist or len(pts) == 0:
            return np.ones(len(pts), bool)
        bl = np.asarray(self.blacklist)
        d = np.hypot(pts[:, None, 0] - bl[None, :, 0], pts[:, None, 1] - bl[None, :, 1])
        return np.all(d > self.config.blacklist_radius_m, axis=1)

    def path_cost_m(self, ctx: StepContext, start_xy_m: np.ndarray, goal_xy_m: np.ndarray):
        """A* length on the planner's inflated global grid (inf when unreachable)."""
        pts = np.stack([np.asarray(start_xy_m, np.float64), np.asarray(goal_xy_m, np.float64)])
        return float(ctx.motion.distance_matrix_m(pts, ctx.time_s)[0, 1])

    def distance_matrix_m(self, ctx: StepContext, points_xy_m: np.ndarray) -> np.ndarray:
        return ctx.motion.distance_matrix_m(np.asarray(points_xy_m, np.float64), ctx.time_s)

    def goal_alive(self, ctx: StepContext, fr: Frontiers) -> bool:
        """Keep the current goal (module docstring); blacklists a reached or stale one."""
        if self.goal is None:
            return False
        c = self.config
        robot = np.asarray(ctx.pose_xy_yaw[:2], np.float64)
        frontier_left = fr.cells_near(self.goal, c.keep_radius_m) > 0
        reached = float(np.hypot(*(self.goal - robot))) <= c.reach_radius_m
        stale = ctx.time_s - self.goal_since_s > c.max_goal_s
        if reached or stale:
            if frontier_left or stale:
                self._blacklist(self.goal)
            self.goal = None
            return False
        if not frontier_left:
            self.goal = None
            return False
        return not self.replan_due(ctx, fr)

    def replan_due(self, ctx: StepContext, fr: Frontiers) -> bool:
        """Subclasses: replan although the goal is alive (default never)."""
        return False

    def select(self, ctx: StepContext, fr: Frontiers) -> tuple[np.ndarray | None, dict]:
        """Subclasses: the next goal (or None) and a JSON-serialisable record."""
        raise NotImplementedError

    # ------------------------------------------------------------------ the cycle
    def decide(self, ctx: StepContext) -> Decision:
        if self.candidates is not None:
            d = self.candidates.decision(ctx)
            if d is not None:
                return d
        t0 = time.perf_counter()
        fr = self.frontiers(ctx)
        rec: dict[str, Any] = {"n_frontiers": fr.n, "n_blacklisted": len(self.blacklist)}
        rec["frontier_ms"] = round((time.perf_counter() - t0) * 1e3, 2)
        if self.goal_alive(ctx, fr):
            rec["kept"] = True
            return Decision(mode=FRONTIER, goal_xy_m=self.goal.copy(), record={self.name: rec})
        goal, info = self.select(ctx, fr)
        if (
            goal is None
            and self.blacklist
            and ctx.time_s - self.last_retry_s >= self.config.retry_s
        ):
            self.blacklist = []
            self.last_retry_s = ctx.time_s
            rec["blacklist_cleared"] = True
            goal, info = self.select(ctx, fr)
        rec.update(info)
        rec["select_ms"] = round((time.perf_counter() - t0) * 1e3 - rec["frontier_ms"], 2)
        if goal is None:
            self.goal = None
            rec["goal"] = None
            return Decision(mode=FRONTIER, record={self.name: rec})
        self.goal = np.asarray(goal, np.float64).copy()
        self.goal_since_s = ctx.time_s
        self.n_selections += 1
        rec["goal"] = [float(self.goal[0]), float(self.goal[1])]
        return Decision(mode=FRONTIER, goal_xy_m=self.goal.copy(), record={self.name: rec})
