"""``hierarchical_coverage``: a local detailed tour joined to a global coarse subspace tour
(after TARE, Cao et al. 2021).

Follows "TARE: A Hierarchical Framework for Efficiently Exploring Complex 3D Environments"
(Cao et al., RSS 2021). The world is divided into square *subspaces* of ``subspace_m``; a
subspace is *exploring* when it holds frontier viewpoints, *explored* when it holds known cells
but no viewpoint, *unknown* otherwise. Each cycle that needs a plan:

1. **Global (coarse).** The exploring subspaces outside the local window, each represented by
   its viewpoint nearest its centre, are ordered by an open tour from the robot
   (``planning.tsp.plain_tour``) over coarse distances: shortest paths on the shared sparse
   roadmap (nodes and edges of ``MapStack.roadmap``; each point joins its nearest node by a
   straight line; the straight line where the roadmap does not connect them).
2. **Local (detailed).** Inside a window of side ``local_window_m`` around the robot, frontier
   viewpoints every ``frontier.split_m`` (at most ``local_max_viewpoints``, nearest first) are
   ordered by a tour over exact A* distances on the planner's inflated global grid; the tour
   starts at the robot and *ends at the global tour's first subspace* (leaving that end node is
   priced prohibitively, so the open tour must finish there): the local tour is connected to
   the global one.
3. The goal is the local tour's first viewpoint, or the first global subspace when the window
   holds none. The plan is redone when that goal is explored or reached (and every
   ``replan_s`` when that is > 0; off by default, periodic replans made tours flip direction).

How it differs from TARE: TARE plans in 3-D with a viewpoint set-cover of the uncovered
surfaces in the local horizon and a dense local roadmap; here viewpoints are 2-D frontier
viewpoints of the shared projection (coverage of frontiers, not of surfaces), the local paths
are the shared grid A*, and the global distances use the shared sparse roadmap (traversed
space), not a separate graph.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from get_jax.mapping.grid2d import UNKNOWN
from get_jax.planning.tsp import plain_tour
from get_jax.search.baselines.common import FrontierStrategy, FrontierStrategyConfig, world_rect
from get_jax.search.baselines.frontiers import FrontierConfig, Frontiers, box_sum, summed_area
from get_jax.search.strategy import StepContext

_BIG = 1e9  # leaving the tour's end node (finite so Held–Karp stays exact)


@dataclasses.dataclass(frozen=True)
class HierarchicalCoverageConfig(FrontierStrategyConfig):
    """``configs/method/hierarchical_coverage.yaml``."""

    name: str = "hierarchical_coverage"
    frontier: FrontierConfig = FrontierConfig(split_m=4.0)
    local_window_m: float = 30.0  # side of the local planning window around the robot
    local_max_viewpoints: int = 10  # viewpoints in the detailed local tour
    subspace_m: float = 16.0  # side of a global subspace
    global_max_subspaces: int = 24  # exploring subspaces in the coarse global tour (nearest)
    replan_s: float = 0.0  # > 0: also replan this often, s (0: only when the goal is done)


def roadmap_distances(maps, points_xy_m: np.ndarray) -> np.ndarray:
    """(n, n) coarse distances: shortest paths on the sparse roadmap between the points'
    nearest nodes plus the straight joins; the straight line where the roadmap does not
    connect them (or has no edge yet)."""
    pts = np.asarray(points_xy_m, np.float64).reshape(-1, 2)
    eu = np.hypot(pts[:, None, 0] - pts[None, :, 0], pts[:, None, 1] - pts[None, :, 1])
    st = maps.roadmap.state
    nn = int(st.n_nodes)
    ne = int(st.n_edges)
    if nn < 2 or ne < 1:
        return eu
    nodes = np.asarray(st.nodes_xy_m, np.float64)[:nn]
    nvalid = np.asarray(st.node_valid)[:nn]
    e = np.asarray(st.edges)[:ne]
    ev = np.asarray(st.edge_valid)[:ne] & (e[:, 0] >= 0) & (e[:, 1] >= 0)
    e = e[ev]
    w = np.hypot(*(nodes[e[:, 0]] - nodes[e[:, 1]]).T) + 1e-6
    graph = sp.coo_matrix((w, (e[:, 0], e[:, 1])), shape=(nn, nn)).tocsr()
    dn = np.hypot(pts[:, None, 0] - nodes[None, :, 0], pts[:, None, 1] - nodes[None, :, 1])
    dn[:, ~nvalid] = np.inf
    near = np.argmin(dn, axis=1)
    join = dn[np.arange(len(pts)), near]
    uniq, inv = np.unique(near, return_inverse=True)
    g = dijkstra(graph, directed=False, indices=uniq)[:, uniq]
    road = g[inv][:, inv] + join[:, None] + join[None, :]
    d = np.where(np.isfinite(road), road, eu)
    np.fill_diagonal(d, 0.0)
    return d


class HierarchicalCoverage(FrontierStrategy):
    """Local detailed tour + global coarse subspace tour (module docstring)."""

    config_class = HierarchicalCoverageConfig

    def reset(self, task, maps) -> None:
        super().reset(task, maps)
        self.plan_time_s = -np.inf
        self.local_tour_xy_m = np.zeros((0, 2))
        self.global_tour_xy_m = np.zeros((0, 2))
        self.n_plans = 0

    def replan_due(self, ctx: StepContext, fr: Frontiers) -> bool:
        if self.config.replan_s <= 0:
            return False
        return ctx.time_s - self.plan_time_s >= self.config.replan_s

    def subspace_status(self, ctx: StepContext, pts: np.ndarray) -> dict:
        """Counts of exploring / explored / unknown subspaces and each point's subspace id."""
        maps = ctx.maps
        lo, hi = world_rect(maps)
        s = self.config.subspace_m
        shape = np.maximum(np.ceil((hi - lo) / s).astype(np.int64), 1)
        ij = np.clip(np.floor((pts - lo) / s).astype(np.int64), 0, shape - 1)
        sid = ij[:, 0] * shape[1] + ij[:, 1]
        exploring = np.zeros(int(shape.prod()), bool)
        exploring[sid] = True
        ij_all = np.stack(np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing="ij"), -1)
        centres = lo + (ij_all.reshape(-1, 2) + 0.5) * s
        cells = maps.world_to_global_cell(centres)
        half = int(round(0.5 * s / maps.global_resolution_m))
        known = box_sum(summed_area(maps.global_values != UNKNOWN), cells, half) > 0
        return {
            "sid": sid,
            "centres": centres,
            "n_exploring": int(exploring.sum()),
            "n_explored": int((known & ~exploring).sum()),
            "n_unknown": int((~known & ~exploring).sum()),
        }

    def select(self, ctx: StepContext, fr: Frontiers) -> tuple[np.ndarray | None, dict]:
        c = self.config
        robot = np.asarray(ctx.pose_xy_yaw[:2], np.float64)
        pts = fr.viewpoint_xy_m[self.allowed(fr.viewpoint_xy_m)]
        pts = pts[np.hypot(*(pts - robot).T) > c.reach_radius_m]
        if len(pts) == 0:
            self.local_tour_xy_m = self.global_tour_xy_m = np.zeros((0, 2))
            return None, {"candidates": 0}
        st = self.subspace_status(ctx, pts)
        local = np.all(np.abs(pts - robot) <= 0.5 * c.local_window_m, axis=1)
        # global: one representative per exploring subspace outside the window
        gpts = pts[~local]
        gsid = st["sid"][~local]
        reps = np.zeros((0, 2))
        if len(gpts):
            d = np.hypot(*(gpts - st["centres"][gsid]).T)
            order = np.lexsort((d, gsid))
            first = order[np.r_[0, np.flatnonzero(np.diff(gsid[order])) + 1]]
            reps = gpts[first]
            reps = reps[np.argsort(np.hypot(*(reps - robot).T), kind="stable")]
            reps = reps[: c.global_max_subspaces]
        if len(reps):
            dg = roadmap_distances(ctx.maps, np.concatenate([robot[None], reps], 0))
            gt = plain_tour(dg, self.tsp)
            self.global_tour_xy_m = reps[np.asarray(gt.order[1:]) - 1]
        else:
            self.global_tour_xy_m = np.zeros((0, 2))
        # local: detailed tour ending at the first global subspace
        lpts = pts[local]
        lpts = lpts[np.argsort(np.hypot(*(lpts - robot).T), kind="stable")]
        lpts = lpts[: c.local_max_viewpoints]
        info = {"local_viewpoints": int(len(lpts)), "global_subspaces": int(len(reps)),
                "exploring": st["n_exploring"], "explored": st["n_explored"],
                "unknown": st["n_unknown"]}  # fmt: skip
        self.plan_time_s = ctx.time_s
        self.n_plans += 1
        if len(lpts):
            dl = self.distance_matrix_m(ctx, np.concatenate([robot[None], lpts], 0))
            reach = np.isfinite(dl[0, 1:])
            for p in lpts[~reach]:
                self._blacklist(p)
            lpts, dl = lpts[reach], dl[np.ix_(np.r_[True, reach], np.r_[True, reach])]
            if len(lpts):
                if len(self.global_tour_xy_m):
                    exit_xy = self.global_tour_xy_m[0]
                    n = len(lpts) + 1
                    cost = np.full((n + 1, n + 1), _BIG)
                    cost[:n, :n] = np.where(np.isfinite(dl), dl, _BIG)
                    allp = np.concatenate([robot[None], lpts], 0)
                    cost[:n, n] = roadmap_distances(
                        ctx.maps, np.concatenate([allp, exit_xy[None]], 0)
                    )[:n, n]
                    cost[n, n] = 0.0
                    tour = plain_tour(cost, self.tsp)
                    order = [k for k in np.asarray(tour.order[1:]) if k != n]
                else:
                    tour = plain_tour(np.where(np.isfinite(dl), dl, _BIG), self.tsp)
                    order = list(np.asarray(tour.order[1:]))
                self.local_tour_xy_m = lpts[np.asarray(order, np.int64) - 1]
                info["local_tour_cost_m"] = round(float(tour.cost), 2)
                return self.local_tour_xy_m[0], info
        self.local_tour_xy_m = np.zeros((0, 2))
        if len(self.global_tour_xy_m):
            info["goal_from"] = "global"
            return self.global_tour_xy_m[0], info
        return None, info
