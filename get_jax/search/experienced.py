"""Experienced search: a TSP tour over where targets were found before (paper "Experienced
Search", DESIGN §4.5).

Targets of the tour (``T_0`` = the robot):

- **Task map** (the task's target has a layer in the ``memory.store.TaskMapStore``: it was found
  before): ``T_i`` = the means of
  the Gaussian components, and the open tour minimises Eq. (1)
  ``sum d(T_i, T_j) (1 - beta pi_j)`` (``planning.tsp.experienced_tour``), heavier components
  pulled forward.
- **Semantic map** (no layer for this target, but the octomap holds regions labelled with the
  target's class, e.g.
  from a previous episode in the same world): ``T_i`` = the centroids of the ``max_regions``
  largest regions, and the tour
  minimises Eq. (2) ``sum d(T_i, T_j)`` (``planning.tsp.plain_tour``).

``d`` is the A* distance on the global grid (``MotionPlanner.distance_matrix_m``); targets the
robot cannot reach are left out. The tour's targets are checked on the way: any target the robot
comes within ``visit_radius_m`` of counts as searched (not only the current one), and a searched,
empty task-map target fades (``TaskMapStore.record_empty_search`` within ``fade_radius_m``, saved
atomically). When every target is searched without success the tour is over
(:meth:`ExperiencedSearch.decide` returns None) and the caller switches to reasoning search.
"""

from __future__ import annotations

import numpy as np

from get_jax.memory.store import TaskMapStore
from get_jax.planning.tsp import TSPConfig, experienced_tour, plain_tour
from get_jax.search.strategy import EXPERIENCED, Decision, StepContext

TASK_MAP = "task_map"
SEMANTIC_MAP = "semantic_map"


class ExperiencedSearch:
    """One tour per episode (see the module docstring)."""

    def __init__(
        self,
        store: TaskMapStore | None,
        tsp: TSPConfig | None = None,
        visit_radius_m: float = 6.0,
        fade_radius_m: float = 6.0,
        min_region_cells: int = 4,
        max_regions: int = 12,
    ):
        self.store = store
        self.tsp = tsp if tsp is not None else TSPConfig()
        self.visit_radius_m = float(visit_radius_m)
        self.fade_radius_m = float(fade_radius_m)
        self.min_region_cells = int(min_region_cells)
        self.max_regions = int(max_regions)
        self.reset()

    def reset(self) -> None:
        self.planned = False
        self.source: str | None = None
        self.targets_xyz = np.zeros((0, 3))  # (n, 3) tour targets in visiting order
        self.weights = np.zeros(0)  # (n,) pi_j (task map) or region areas (semantic map)
        self.searched = np.zeros(0, bool)
        self.faded: list[list[float]] = []
        self.tour_cost = 0.0

    def candidates(
        self, ctx: StepContext, allow_regions: bool
    ) -> tuple[str | None, np.ndarray, np.ndarray]:
        """``(source, targets (n, 3), weights (n,))`` before ordering."""
        cls, target = ctx.task.target_class, ctx.task.instance_name
        if self.store is not None and target in self.store:
            means, w = self.store.components(target)
            if len(means):
                return TASK_MAP, np.asarray(means, np.float64), np.asarray(w, np.float64)
        if allow_regions:
            regions = ctx.maps.labelled_regions(cls, self.min_region_cells)[: self.max_regions]
            if regions:
                xy = np.array([r.centroid_xy_m for r in regions], np.float64)
                xyz = np.concatenate([xy, np.zeros((len(xy), 1))], 1)
                return SEMANTIC_MAP, xyz, np.array([r.area_m2 for r in regions])
        return None, np.zeros((0, 3)), np.zeros(0)

    def plan(self, ctx: StepContext, allow_regions: bool) -> bool:
        """Build the tour (once per episode); False when there is nothing to tour."""
        self.planned = True
        source, xyz, w = self.candidates(ctx, allow_regions)
        if source is None:
            return False
        robot = np.asarray(ctx.pose_xy_yaw[:2], np.float64)
        pts = np.concatenate([robot[None], xyz[:, :2]], 0)
        dist = ctx.motion.distance_matrix_m(pts, ctx.time_s, snap_m=self.visit_radius_m)
        ok = np.isfinite(dist[0, 1:])
        if not ok.any():
            return False
        keep = np.concatenate([[True], ok])
        dist, xyz, w = dist[np.ix_(keep, keep)], xyz[ok], w[ok]
        if source == TASK_MAP:
            wn = w / max(w.sum(), 1e-12)
            tour = experienced_tour(
                dist, np.clip(wn, 0.0, 1.0 / max(self.tsp.beta, 1e-9)), self.tsp
            )
        else:
            tour = plain_tour(dist, self.tsp)
        order = np.asarray(tour.order[1:], np.int64) - 1
        self.source = source
        self.targets_xyz = xyz[order]
        self.weights = w[order]
        self.searched = np.zeros(len(order), bool)
        self.tour_cost = float(tour.cost)
        return True

    @property
    def active(self) -> bool:
        return self.planned and self.source is not None and not bool(np.all(self.searched))

    def check_on_the_way(self, ctx: StepContext) -> None:
        robot = np.asarray(ctx.pose_xy_yaw[:2], np.float64)
        near = np.hypot(*(self.targets_xyz[:, :2] - robot).T) <= self.visit_radius_m
        new = near & ~self.searched
        if not new.any():
            return
        self.searched |= new
        if self.source == TASK_MAP and self.store is not None:
            pts = self.targets_xyz[new]
            self.store.record_empty_search(ctx.task.instance_name, pts, self.fade_radius_m)
            self.faded.extend(pts.tolist())

    def skip_current(self) -> None:
        """The current target cannot be reached: leave it (not faded)."""
        idx = np.flatnonzero(~self.searched)
        if len(idx):
            self.searched[idx[0]] = True

    def decide(self, ctx: StepContext) -> Decision | None:
        """The next unsearched tour target, or None when the tour is over."""
        if not self.planned or self.source is None:
            return None
        self.check_on_the_way(ctx)
        idx = np.flatnonzero(~self.searched)
        if len(idx) == 0:
            return None
        i = int(idx[0])
        return Decision(
            mode=EXPERIENCED,
            goal_xy_m=self.targets_xyz[i, :2].copy(),
            final_goal=True,
            record={
                "experienced": {
                    "source": self.source,
                    "target_index": i,
                    "n_targets": int(len(self.searched)),
                    "n_searched": int(self.searched.sum()),
                    "weight": float(self.weights[i]),
                }
            },
        )

    def summary(self) -> dict:
        return {
            "source": self.source,
            "n_targets": int(len(self.searched)),
            "n_searched": int(self.searched.sum()),
            "targets_xy_m": self.targets_xyz[:, :2].tolist(),
            "tour_cost": self.tour_cost,
            "faded_xy_m": [p[:2] for p in self.faded],
        }
