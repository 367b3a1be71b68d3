"""``semantic_frontier``: frontiers weighted by observed target-related semantics (after Sem,
Papatheodorou et al. 2023).

Follows "Finding Things in the Unknown: Semantic Object-Centric Exploration with an MAV"
(Papatheodorou et al., ICRA 2023), which biases frontier exploration towards the semantic
classes of interest already seen in its semantic map. Each frontier viewpoint (clusters cut
into tiles of ``frontier.split_m``, :mod:`~get_jax.search.baselines.frontiers`) gets the utility

    U = G · (1 + semantic_weight · S) / (L + cost_offset_m)

with G the information gain (worth-visiting unknown cells within ``frontier.gain_radius_m``),
L the A* path length on the shared planner's inflated grid, and S the target-related semantics
near the viewpoint: the area (m²) of cells of the shared semantic octomap's top-down label map
(``octomap_query.label_map``: class of the highest occupied voxel within ``semantic_band_m``, so
that roofs do not hide what is under them; null: the whole height, ``MapStack.label_grid``)
carrying a class related to the
task's target class (``related_classes[target_class]``; the target class itself when it has no
entry) within a square of half-side ``semantic_radius_m``, divided by ``semantic_area_m2``. The
robot drives to the viewpoint of highest utility (found exactly with few A* queries: the
straight line bounds L from below, :func:`~.common.lazy_best`) and keeps it while it is alive
(:class:`~.common.FrontierStrategy`).

How it differs from Sem: Sem runs on an MAV with a 3-D multi-resolution semantic map, object
instance-level completeness and a sampling planner; here the semantics are the shared 2-D label
projection of the octomap, the gain is 2-D unknown area, and the planner is the shared grid A*.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import jax
import numpy as np

from get_jax.mapping import octomap_query as oq
from get_jax.mapping.grid2d import Grid2D
from get_jax.search.baselines.common import FrontierStrategy, FrontierStrategyConfig, lazy_best
from get_jax.search.baselines.frontiers import FrontierConfig, Frontiers, box_sum, summed_area
from get_jax.search.strategy import StepContext


@dataclasses.dataclass(frozen=True)
class SemanticFrontierConfig(FrontierStrategyConfig):
    """``configs/method/semantic_frontier.yaml``."""

    name: str = "semantic_frontier"
    frontier: FrontierConfig = FrontierConfig(split_m=6.0)
    semantic_weight: float = 4.0  # weight of S against the plain gain
    semantic_radius_m: float = 8.0  # half-side of the square in which S is counted
    semantic_area_m2: float = 10.0  # S = related area / this
    cost_offset_m: float = 2.0  # keeps U finite at zero path length
    related_classes: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    max_path_queries: int = 12
    semantic_band_m: tuple[float, float] | None = (0.0, 3.0)  # label-map height band (world z)


class SemanticFrontier(FrontierStrategy):
    """Frontier utility with semantic weighting (module docstring)."""

    config_class = SemanticFrontierConfig

    def reset(self, task, maps) -> None:
        super().reset(task, maps)
        if getattr(self, "_label_maps", None) is not maps:
            self._label_maps, self._label_jit, self._label_cache = maps, None, None

    def label_grid(self, ctx: StepContext) -> Grid2D:
        """Top-down label map of the shared octomap in ``semantic_band_m`` (cached per scan)."""
        maps = ctx.maps
        band = self.config.semantic_band_m
        if band is None:
            return maps.label_grid()
        if self._label_cache is not None and self._label_cache[0] == maps.n_scans:
            return self._label_cache[1]
        if self._label_jit is None:
            spec, params = maps.octomap_spec, maps.octomap.params
            b = (float(band[0]), float(band[1]))
            self._label_jit = jax.jit(lambda state: oq.label_map(spec, params, state, b))
        g = self._label_jit(maps.octomap.state)
        grid = Grid2D(np.asarray(g.values), np.asarray(g.origin_xy_m, np.float64), g.resolution_m)
        self._label_cache = (maps.n_scans, grid)
        return grid

    def related_ids(self, ctx: StepContext) -> list[int]:
        cls = self.task.target_class
        names = list(dict(self.config.related_classes).get(cls, [cls]))
        ids = [ctx.maps.class_id(n) for n in names]
        return [i for i in ids if i >= 0]

    def semantic_area_m2(self, ctx: StepContext, points_xy_m: np.ndarray) -> np.ndarray:
        """(n,) m² of target-related labels around each point (module docstring)."""
        ids = self.related_ids(ctx)
        if not ids or len(points_xy_m) == 0:
            return np.zeros(len(points_xy_m))
        grid = self.label_grid(ctx)
        related = np.isin(np.asarray(grid.values), ids)
        if not related.any():
            return np.zeros(len(points_xy_m))
        res = float(grid.resolution_m)
        o = np.asarray(grid.origin_xy_m, np.float64)
        cells = np.floor((np.asarray(points_xy_m, np.float64) - o) / res).astype(np.int64)
        half = int(round(self.config.semantic_radius_m / res))
        return box_sum(summed_area(related), cells, half) * res * res

    def select(self, ctx: StepContext, fr: Frontiers) -> tuple[np.ndarray | None, dict]:
        c = self.config
        robot = np.asarray(ctx.pose_xy_yaw[:2], np.float64)
        ok = np.flatnonzero(self.allowed(fr.viewpoint_xy_m))
        pts = fr.viewpoint_xy_m[ok]
        far = np.hypot(*(pts - robot).T) > c.reach_radius_m
        ok, pts = ok[far], pts[far]
        if len(pts) == 0:
            return None, {"candidates": 0}
        gain = fr.gain_cells[ok].astype(np.float64)
        sem = self.semantic_area_m2(ctx, pts) / c.semantic_area_m2
        value = gain * (1.0 + c.semantic_weight * sem)
        best, score, costs = lazy_best(
            robot, pts, lambda i, L: -value[i] / (L + c.cost_offset_m),
            lambda p: self.path_cost_m(ctx, robot, p), c.max_path_queries,
        )  # fmt: skip
        for i, cost in costs.items():
            if not np.isfinite(cost):
                self._blacklist(pts[i])
        info = {"candidates": int(len(pts)), "queries": len(costs),
                "semantic_candidates": int(np.sum(sem > 0))}  # fmt: skip
        if best is None:
            return None, info
        info.update(utility=round(-float(score), 3), gain=int(gain[best]),
                    semantic=round(float(sem[best]), 3), path_m=round(costs[best], 2))  # fmt: skip
        return pts[best], info
