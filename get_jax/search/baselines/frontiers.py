"""Frontier detection on the shared 2-D global grid, used by three of the baselines.

A *frontier cell* (Yamauchi 1997) is a known-free cell with an unknown 4-neighbour. On the map
stack's global grid (int8 ``{-1 unknown, 0 free, 1 occupied}``, indexed ``[ix, iy]``, cell
centre ``origin_xy_m + (index + 0.5) * resolution_m``) two kinds of unknown cell are not worth
visiting and are ignored:

- cells outside the world rectangle shrunk by ``border_m`` (the robot knows the area it may
  search; beyond it nothing is ever observed, so frontiers there would never clear);
- small unknown holes inside known space (8-connected unknown components of fewer than
  ``min_unknown_cells`` cells: gaps between the LiDAR's rays, not unexplored space).

Frontier cells are grouped into 8-connected *clusters*; clusters of fewer than
``min_cluster_cells`` cells are dropped. With ``split_m`` each cluster is further cut by a square
tiling of that side (long frontiers give several candidates, FAEL/TARE-style viewpoints). Each
(sub)cluster gets:

- its size and centroid;
- a *viewpoint*: the cluster's cell nearest to the centroid among those outside the motion
  planner's inflated obstacles (``obstacles``; clusters with no such cell are dropped);
- an information gain: the unknown (worth-visiting) cells within a square of half-side
  ``gain_radius_m`` around the viewpoint (a summed-area table, O(1) per query).

Everything is vectorised NumPy / ``scipy.ndimage`` on the host (label, dilation, bincount); a
1700 x 1100 global grid takes a few tens of milliseconds.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np
import scipy.ndimage as ndi

from get_jax.config import config_dict
from get_jax.mapping.grid2d import FREE, UNKNOWN

_FOUR = ndi.generate_binary_structure(2, 1)
_EIGHT = np.ones((3, 3), bool)


@dataclasses.dataclass(frozen=True)
class FrontierConfig:
    """Frontier extraction knobs (node ``frontier`` of the baselines' method configs)."""

    min_unknown_cells: int = 50  # unknown components smaller than this are holes, not space
    min_cluster_cells: int = 5  # frontier clusters smaller than this are dropped
    border_m: float = 1.0  # unknown cells this close to the world edge (or beyond) are ignored
    gain_radius_m: float = 6.0  # information gain: unknown cells within this (square) radius
    split_m: float = 0.0  # > 0: cut clusters by square tiles of this side (viewpoint sampling)

    def __post_init__(self) -> None:
        if self.min_unknown_cells < 1 or self.min_cluster_cells < 1:
            raise ValueError(
                "FrontierConfig.min_unknown_cells and min_cluster_cells must be >= 1, got "
                f"{self.min_unknown_cells}, {self.min_cluster_cells}"
            )
        for name in ("border_m", "gain_radius_m", "split_m"):
            v = float(getattr(self, name))
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"FrontierConfig.{name} must be finite and >= 0, got {v}")

    @staticmethod
    def from_config(cfg: Mapping[str, Any] | None) -> FrontierConfig:
        cfg = config_dict(FrontierConfig, cfg, "frontier")
        return FrontierConfig(**cfg)


@dataclasses.dataclass(frozen=True)
class Frontiers:
    """The frontier clusters of one grid (C clusters, after filtering)."""

    mask: np.ndarray  # (X, Y) bool, frontier cells (before cluster-size filtering)
    labels: np.ndarray  # (X, Y) int32, 0 = none, c + 1 = cluster c of the lists below
    size_cells: np.ndarray  # (C,) int64, frontier cells per cluster
    centroid_xy_m: np.ndarray  # (C, 2) float64 world, mean of the cluster's cell centres
    viewpoint_cell: np.ndarray  # (C, 2) int64 [ix, iy], the viewpoint's grid cell
    viewpoint_xy_m: np.ndarray  # (C, 2) float64 world, the viewpoint cell's centre
    gain_cells: np.ndarray  # (C,) int64, worth-visiting unknown cells around the viewpoint
    unknown: np.ndarray  # (X, Y) bool, the unknown cells that count (see the module docstring)
    origin_xy_m: np.ndarray  # (2,) float64 world corner of cell (0, 0)
    resolution_m: float  # cell edge, m

    @property
    def n(self) -> int:
        return int(self.size_cells.shape[0])

    def cells_near(self, xy_m: np.ndarray, radius_m: float) -> int:
        """Frontier cells (of kept clusters) within ``radius_m`` of world ``xy_m``."""
        return int(_count_in_disc(self.labels > 0, self.origin_xy_m, self.resolution_m,
                                  np.asarray(xy_m, np.float64), radius_m))  # fmt: skip


def _count_in_disc(mask: np.ndarray, origin: np.ndarray, res: float, xy: np.ndarray, r: float):
    c = np.floor((xy - origin) / res).astype(np.int64)
    k = int(np.ceil(r / res))
    x0, x1 = max(c[0] - k, 0), min(c[0] + k + 1, mask.shape[0])
    y0, y1 = max(c[1] - k, 0), min(c[1] + k + 1, mask.shape[1])
    if x0 >= x1 or y0 >= y1:
        return 0
    ix, iy = np.nonzero(mask[x0:x1, y0:y1])
    d = np.hypot(ix + x0 - c[0], iy + y0 - c[1])
    return int(np.sum(d <= r / res))


def summed_area(mask: np.ndarray) -> np.ndarray:
    """(X+1, Y+1) int64 summed-area table of a 2-D array (``box_sum`` queries it)."""
    s = np.zeros((mask.shape[0] + 1, mask.shape[1] + 1), np.int64)
    np.cumsum(np.cumsum(mask, axis=0, dtype=np.int64), axis=1, out=s[1:, 1:])
    return s


def box_sum(table: np.ndarray, cells: np.ndarray, half_cells: int) -> np.ndarray:
    """(n,) sums of the table's array over squares of half-side ``half_cells`` around
    ``cells`` (n, 2) (clipped to the array)."""
    cells = np.asarray(cells, np.int64).reshape(-1, 2)
    nx, ny = table.shape[0] - 1, table.shape[1] - 1
    x0 = np.clip(cells[:, 0] - half_cells, 0, nx)
    x1 = np.clip(cells[:, 0] + half_cells + 1, 0, nx)
    y0 = np.clip(cells[:, 1] - half_cells, 0, ny)
    y1 = np.clip(cells[:, 1] + half_cells + 1, 0, ny)
    return table[x1, y1] - table[x0, y1] - table[x1, y0] + table[x0, y0]


def worth_visiting_unknown(
    values: np.ndarray,
    origin_xy_m: np.ndarray,
    resolution_m: float,
    world_lo_xy_m: np.ndarray,
    world_hi_xy_m: np.ndarray,
    config: FrontierConfig,
) -> np.ndarray:
    """(X, Y) bool: unknown cells inside the shrunk world that belong to a large component."""
    nx, ny = values.shape
    o = np.asarray(origin_xy_m, np.float64)
    cx = o[0] + (np.arange(nx) + 0.5) * resolution_m
    cy = o[1] + (np.arange(ny) + 0.5) * resolution_m
    b = config.border_m
    lo, hi = np.asarray(world_lo_xy_m, np.float64), np.asarray(world_hi_xy_m, np.float64)
    inx = (cx >= lo[0] + b) & (cx < hi[0] - b)
    iny = (cy >= lo[1] + b) & (cy < hi[1] - b)
    unknown = (values == UNKNOWN) & inx[:, None] & iny[None, :]
    if config.min_unknown_cells > 1 and unknown.any():
        lab, n = ndi.label(unknown, structure=_EIGHT)
        sizes = np.bincount(lab.ravel(), minlength=n + 1)
        sizes[0] = 0
        unknown = (sizes >= config.min_unknown_cells)[lab]
    return unknown


def extract_frontiers(
    values: np.ndarray,
    origin_xy_m: np.ndarray,
    resolution_m: float,
    world_lo_xy_m: np.ndarray,
    world_hi_xy_m: np.ndarray,
    config: FrontierConfig = FrontierConfig(),
    obstacles: np.ndarray | None = None,
) -> Frontiers:
    """Frontier clusters of a {-1, 0, 1} grid (see the module docstring).

    Args:
      values: (X, Y) int8 grid codes.
      origin_xy_m, resolution_m: the grid's world corner and cell edge.
      world_lo_xy_m, world_hi_xy_m: (2,) the world rectangle (the searchable area).
      config: thresholds; ``config.split_m`` > 0 cuts clusters into tiles.
      obstacles: (X, Y) bool, the planner's inflated obstacles (viewpoints avoid them); None:
        every frontier cell may be a viewpoint.
    """
    values = np.asarray(values)
    if values.ndim != 2:
        raise ValueError(f"values must be a 2-D grid, got shape {values.shape}")
    if obstacles is not None and np.shape(obstacles) != values.shape:
        raise ValueError(f"obstacles {np.shape(obstacles)} must match the grid {values.shape}")
    if not (np.isfinite(resolution_m) and resolution_m > 0):
        raise ValueError(f"resolution_m must be > 0, got {resolution_m}")
    origin = np.asarray(origin_xy_m, np.float64)
    res = float(resolution_m)
    unknown = worth_visiting_unknown(values, origin, res, world_lo_xy_m, world_hi_xy_m, config)
    mask = (values == FREE) & ndi.binary_dilation(unknown, structure=_FOUR)
    lab, n = ndi.label(mask, structure=_EIGHT)
    empty = Frontiers(
        mask=mask, labels=np.zeros(values.shape, np.int32), size_cells=np.zeros(0, np.int64),
        centroid_xy_m=np.zeros((0, 2)), viewpoint_cell=np.zeros((0, 2), np.int64),
        viewpoint_xy_m=np.zeros((0, 2)), gain_cells=np.zeros(0, np.int64), unknown=unknown,
        origin_xy_m=origin, resolution_m=res,
    )  # fmt: skip
    if n == 0:
        return empty
    ix, iy = np.nonzero(lab)
    comp = lab[ix, iy].astype(np.int64) - 1
    sizes = np.bincount(comp, minlength=n)
    keep = sizes[comp] >= config.min_cluster_cells
    ix, iy, comp = ix[keep], iy[keep], comp[keep]
    if ix.size == 0:
        return empty
    if config.split_m > 0:
        t = max(1, int(round(config.split_m / res)))
        tx, ty = ix // t, iy // t
        key = (comp * (values.shape[0] // t + 1) + tx) * (values.shape[1] // t + 1) + ty
    else:
        key = comp
    uniq, group = np.unique(key, return_inverse=True)
    g = len(uniq)
    cnt = np.bincount(group, minlength=g)
    mx = np.bincount(group, weights=ix, minlength=g) / cnt
    my = np.bincount(group, weights=iy, minlength=g) / cnt
    d2 = (ix - mx[group]) ** 2 + (iy - my[group]) ** 2
    if obstacles is not None:
        d2 = np.where(np.asarray(obstacles, bool)[ix, iy], np.inf, d2)
    order = np.lexsort((d2, group))
    first = order[np.r_[0, np.flatnonzero(np.diff(group[order])) + 1]]
    ok = np.isfinite(d2[first])
    first = first[ok]
    gid = np.flatnonzero(ok)
    vp = np.stack([ix[first], iy[first]], -1).astype(np.int64)
    relabel = np.zeros(g, np.int32)
    relabel[gid] = np.arange(1, len(gid) + 1, dtype=np.int32)
    labels = np.zeros(values.shape, np.int32)
    labels[ix, iy] = relabel[group]
    half = int(round(config.gain_radius_m / res))
    gain = box_sum(summed_area(unknown), vp, half)
    return Frontiers(
        mask=mask,
        labels=labels,
        size_cells=cnt[gid].astype(np.int64),
        centroid_xy_m=origin + (np.stack([mx[gid], my[gid]], -1) + 0.5) * res,
        viewpoint_cell=vp,
        viewpoint_xy_m=origin + (vp + 0.5) * res,
        gain_cells=gain.astype(np.int64),
        unknown=unknown,
        origin_xy_m=origin,
        resolution_m=res,
    )
