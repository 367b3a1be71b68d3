"""``frontier_nearest``: go to the nearest reachable frontier cluster (after Yamauchi 1997).

Follows "A frontier-based approach for autonomous exploration" (Yamauchi, CIRA 1997): detect
the frontier cells (known free next to unknown) on the 2-D map, group them into connected
regions, and drive to the region nearest by path length; on arrival (or when the region is
gone) detect again. Here the map is the agent's shared global grid (projected from the
semantic octomap; see :mod:`~get_jax.search.baselines.frontiers`), the target point of a region
is its *viewpoint* (its cell nearest the region's centroid outside the inflated obstacles,
where Yamauchi used the centroid itself), and the path length is the A* length on the shared
planner's inflated grid. How it differs from the original: an evidence grid from sonar there,
the octomap projection here; regions below a size threshold and unobservable regions (a reached
viewpoint whose frontier did not clear) are skipped (:class:`~.common.FrontierStrategy`); the
robot may plan through unknown space. It ignores semantics, like the original.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from get_jax.search.baselines.common import FrontierStrategy, FrontierStrategyConfig, lazy_best
from get_jax.search.baselines.frontiers import Frontiers
from get_jax.search.strategy import StepContext


@dataclasses.dataclass(frozen=True)
class FrontierNearestConfig(FrontierStrategyConfig):
    """``configs/method/frontier_nearest.yaml``."""

    name: str = "frontier_nearest"


class FrontierNearest(FrontierStrategy):
    """Nearest frontier cluster by A* path length (module docstring)."""

    config_class = FrontierNearestConfig

    def select(self, ctx: StepContext, fr: Frontiers) -> tuple[np.ndarray | None, dict]:
        ok = np.flatnonzero(self.allowed(fr.viewpoint_xy_m))
        if len(ok) == 0:
            return None, {"candidates": 0}
        robot = np.asarray(ctx.pose_xy_yaw[:2], np.float64)
        pts = fr.viewpoint_xy_m[ok]
        best, cost, costs = lazy_best(
            robot, pts, lambda i, c: c, lambda p: self.path_cost_m(ctx, robot, p),
            self.config.max_path_queries,
        )  # fmt: skip
        for i, c in costs.items():
            if not np.isfinite(c):
                self._blacklist(pts[i])
        info = {"candidates": int(len(ok)), "queries": len(costs)}
        if best is None:
            return None, info
        info["path_m"] = round(float(cost), 2)
        info["cluster_cells"] = int(fr.size_cells[ok[best]])
        return pts[best], info
