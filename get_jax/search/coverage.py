"""Coverage fallback: a TSP tour over the roadmap's unexplored regions, FAEL-style (DESIGN §4.5).

Reasoning search alone does not guarantee coverage. Once the explored fraction passes the
configured threshold, or reasoning stalls (no reachable local target for a few decisions), the
agent tours the unexplored regions: 8-connected components of known-free cells not yet inside
the roadmap's explored band (``mapping.roadmap.unexplored_regions``, at least ``min_area_m2``,
the ``max_regions`` largest). Each region is represented by its cell nearest to the centroid
(the centroid of a non-convex region may lie outside it); the open tour from the robot over them
minimises the A* length (Eq. (2) costs, ``planning.tsp.plain_tour``). A region is covered once
the robot comes within ``visit_radius_m`` of its point or the explored raster covers that point.

:meth:`CoverageSearch.decide` returns None when the tour is done (or there is nothing to cover);
``legs`` bounds how many regions one activation covers (a stall covers one region, then the
agent goes back to reasoning search; the explored-fraction trigger tours them all).

A point given up (:meth:`CoverageSearch.skip_current`: no path, or a loop of recoveries there)
stays given up for the episode: a later tour leaves out the regions whose point lies within
``visit_radius_m`` of it. Without this the explored-fraction trigger, which plans a new tour
whenever none is active, sent the robot back to the region it had just given up (campus seed 4
at ``coverage_threshold=0.2``: from t = 170 s to the end at one spot beside a 0.4 m obstacle,
13 m from the region, with 48 loops). A point reached (the robot came within its radius) is
left out of later tours the same way: a region the robot drove to and that is still not inside
the explored band (the band is 2 m wide, the lot beside it stays "unexplored") keeps its point,
and every stall sent the robot back to it (campus seed 24 at 80 m candidates: the same point
(202, 12) eight times from t = 1010 s to the end of the budget).
"""

from __future__ import annotations

import numpy as np

from get_jax.planning.tsp import TSPConfig, plain_tour
from get_jax.search.checked import near_mask
from get_jax.search.strategy import COVERAGE, Decision, StepContext


class CoverageSearch:
    """See the module docstring."""

    def __init__(
        self,
        tsp: TSPConfig | None = None,
        visit_radius_m: float = 4.0,
        min_area_m2: float = 6.0,
        max_regions: int = 12,
    ):
        self.tsp = tsp if tsp is not None else TSPConfig()
        self.visit_radius_m = float(visit_radius_m)
        self.min_area_m2 = float(min_area_m2)
        self.max_regions = int(max_regions)
        self.reset()

    def reset(self) -> None:
        self.points = np.zeros((0, 2))
        self.radius_m = np.zeros(0)  # (P,) a point counts as covered this close
        self.done = np.zeros(0, bool)
        self.legs_left = 0
        self.trigger = ""
        self.n_tours = 0
        self.n_covered = 0
        self.given_up_xy_m = np.zeros((0, 2))  # (G, 2) points skipped this episode, world m
        self.reached_xy_m = np.zeros((0, 2))  # (R, 2) points the robot came within reach of

    @property
    def active(self) -> bool:
        return self.legs_left > 0 and not bool(np.all(self.done))

    def start(
        self,
        ctx: StepContext,
        trigger: str,
        legs: int | None = None,
    ) -> bool:
        """Plan a tour over the current unexplored regions whose points lie farther than
        ``visit_radius_m`` from the robot (straight line) and not within ``visit_radius_m`` of
        a point given up or reached before (module docstring); False when there are none."""
        maps = ctx.maps
        reg = maps.unexplored_regions(self.min_area_m2, self.max_regions)
        n = len(reg["area_m2"])
        if n == 0:
            self.legs_left = 0
            return False
        labels = reg["labels"]
        pts = []
        for r in range(n):
            cells = np.argwhere(labels == r + 1)
            xy = maps.global_cell_to_world(cells)
            k = int(np.argmin(np.hypot(*(xy - reg["centroid_xy_m"][r]).T)))
            pts.append(xy[k])
        pts = np.asarray(pts, np.float64)
        robot = np.asarray(ctx.pose_xy_yaw[:2], np.float64)
        far = np.hypot(*(pts - robot).T) > self.visit_radius_m
        left_out = np.concatenate([self.given_up_xy_m, self.reached_xy_m], 0)
        cand = far & ~near_mask(pts, left_out, self.visit_radius_m)  # A* only to these
        pts = pts[cand]
        if len(pts) == 0:
            self.legs_left = 0
            return False
        dist = ctx.motion.distance_matrix_m(np.concatenate([robot[None], pts], 0), ctx.time_s)
        ok = np.isfinite(dist[0, 1:])
        if not ok.any():
            self.legs_left = 0
            return False
        keep = np.concatenate([[True], ok])
        tour = plain_tour(dist[np.ix_(keep, keep)], self.tsp)
        order = np.asarray(tour.order[1:]) - 1
        self._begin(pts[ok][order], self.visit_radius_m, trigger, legs)
        return True

    def _begin(self, pts: np.ndarray, radius_m: float, trigger: str, legs: int | None) -> None:
        self.points = pts
        self.radius_m = np.full(len(pts), float(radius_m))
        self.done = np.zeros(len(pts), bool)
        self.legs_left = len(pts) if legs is None else int(legs)
        self.trigger = trigger
        self.n_tours += 1

    def skip_current(self) -> None:
        """Give the current point up, for the rest of the episode (module docstring)."""
        idx = np.flatnonzero(~self.done)
        if len(idx):
            self.done[idx[0]] = True
            self.legs_left -= 1
            self.given_up_xy_m = np.concatenate([self.given_up_xy_m, self.points[idx[:1]]], 0)

    def decide(self, ctx: StepContext) -> Decision | None:
        if not self.active:
            return None
        robot = np.asarray(ctx.pose_xy_yaw[:2], np.float64)
        explored = ctx.maps.roadmap.state.explored
        cells = ctx.maps.world_to_global_cell(self.points)
        gx, gy = ctx.maps.global_shape
        inside = (cells[:, 0] >= 0) & (cells[:, 0] < gx) & (cells[:, 1] >= 0) & (cells[:, 1] < gy)
        ex = np.zeros(len(self.points), bool)
        if inside.any():
            e = np.asarray(explored)
            ex[inside] = e[cells[inside, 0], cells[inside, 1]]
        near = np.hypot(*(self.points - robot).T) <= self.radius_m
        new = (near | ex) & ~self.done
        if new.any():
            reached = near & ~self.done
            self.reached_xy_m = np.concatenate([self.reached_xy_m, self.points[reached]], 0)
            self.done |= new
            self.n_covered += int(new.sum())
            self.legs_left -= int(new.sum())
        idx = np.flatnonzero(~self.done)
        if len(idx) == 0 or self.legs_left <= 0:
            self.legs_left = 0
            return None
        i = int(idx[0])
        return Decision(
            mode=COVERAGE,
            goal_xy_m=self.points[i].copy(),
            final_goal=True,
            record={
                "coverage": {
                    "trigger": self.trigger,
                    "region": i,
                    "n_regions": int(len(self.points)),
                    "n_done": int(self.done.sum()),
                }
            },
        )
