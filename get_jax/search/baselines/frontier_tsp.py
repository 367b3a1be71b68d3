"""``frontier_tsp``: a TSP tour over frontier viewpoints (after FAEL, Huang et al. 2023).

Follows "FAEL: Fast Autonomous Exploration for Large-scale Environments with a Mobile Robot"
(Huang et al., RA-L 2023): frontiers are clustered, a viewpoint is sampled per cluster, the
distances between the robot and the viewpoints are path lengths over the map, and the robot
follows the open tour from its position that visits every viewpoint at least cost (a TSP); the
tour is replanned once its first viewpoint is explored (its frontier cleared) or reached
(``replan_s`` > 0 also replans periodically: measured in the buildings scene, a 20 s period made
the tour flip between the two ends of a corridor of viewpoints, so it is off by default).
Here clusters are cut into tiles of ``frontier.split_m`` (one viewpoint each,
:mod:`~get_jax.search.baselines.frontiers`), the ``max_viewpoints`` nearest (straight line) are
toured, distances are A* lengths on the shared planner's inflated global grid
(``MotionPlanner.distance_matrix_m``, one multi-goal search per source), and the tour is
``planning.tsp.plain_tour`` (Held–Karp up to ``tsp.exact_max_n`` viewpoints, local search
beyond). How it differs from FAEL: FAEL measures distances on its sparse topological roadmap and
scores viewpoints by information gain inside the tour cost; here the tour minimises path length
only, on the same grid A* the motion uses (the shared roadmap still drives the explored-area
metrics), and unobservable viewpoints are blacklisted (:class:`~.common.FrontierStrategy`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from get_jax.planning.tsp import plain_tour
from get_jax.search.baselines.common import FrontierStrategy, FrontierStrategyConfig
from get_jax.search.baselines.frontiers import FrontierConfig, Frontiers
from get_jax.search.strategy import StepContext


@dataclasses.dataclass(frozen=True)
class FrontierTspConfig(FrontierStrategyConfig):
    """``configs/method/frontier_tsp.yaml``."""

    name: str = "frontier_tsp"
    frontier: FrontierConfig = FrontierConfig(split_m=8.0)
    max_viewpoints: int = 16  # the nearest viewpoints (straight line) in one tour
    replan_s: float = 0.0  # > 0: also replan this often, s (0: only when the goal is done)


class FrontierTsp(FrontierStrategy):
    """Open TSP tour over frontier viewpoints, first viewpoint as the goal (module docstring)."""

    config_class = FrontierTspConfig

    def reset(self, task, maps) -> None:
        super().reset(task, maps)
        self.tour_xy_m = np.zeros((0, 2))
        self.tour_time_s = -np.inf
        self.n_tours = 0

    def replan_due(self, ctx: StepContext, fr: Frontiers) -> bool:
        if self.config.replan_s <= 0:
            return False
        return ctx.time_s - self.tour_time_s >= self.config.replan_s

    def select(self, ctx: StepContext, fr: Frontiers) -> tuple[np.ndarray | None, dict]:
        ok = np.flatnonzero(self.allowed(fr.viewpoint_xy_m))
        robot = np.asarray(ctx.pose_xy_yaw[:2], np.float64)
        pts = fr.viewpoint_xy_m[ok]
        far = np.hypot(*(pts - robot).T) > self.config.reach_radius_m
        pts = pts[far]
        if len(pts) == 0:
            self.tour_xy_m = np.zeros((0, 2))
            return None, {"candidates": 0}
        eu = np.hypot(*(pts - robot).T)
        pts = pts[np.argsort(eu, kind="stable")[: self.config.max_viewpoints]]
        dist = self.distance_matrix_m(ctx, np.concatenate([robot[None], pts], 0))
        reach = np.isfinite(dist[0, 1:])
        for p in pts[~reach]:
            self._blacklist(p)
        if not reach.any():
            self.tour_xy_m = np.zeros((0, 2))
            return None, {"candidates": int(len(pts)), "reachable": 0}
        keep = np.concatenate([[True], reach])
        tour = plain_tour(dist[np.ix_(keep, keep)], self.tsp)
        self.tour_xy_m = pts[reach][np.asarray(tour.order[1:]) - 1]
        self.tour_time_s = ctx.time_s
        self.n_tours += 1
        info = {
            "candidates": int(len(pts)),
            "reachable": int(reach.sum()),
            "tour_cost_m": round(float(tour.cost), 2),
            "tour_exact": bool(tour.exact),
        }
        return self.tour_xy_m[0], info
