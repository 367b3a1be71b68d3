"""Repeated exploration measured on searched ground: the Evaluator's C_r for object search.

The Evaluator's advisory criterion C_r = S_overlap / S_cover (paper "Advisory Criteria") says how
much of the free space a direction's scan covers was explored before. ``mapping.roadmap``
measures "explored" as a band of ``explored_radius_m`` (2 m) around the roadmap: a road the
robot drove along, seen by the LiDAR up to 20 m on each side, counts as explored only near its
centre line, so C_r stays near 0 (our campus runs: median 0.02 over the chosen directions) and
the Evaluator cannot tell a swept car park from new ground.

For object search, ground is explored once every object standing there was in view within the
identification range: the searched ground of ``checked.SearchedArea``. Around the robot's own
recent path everything is searched, so C_r counts only ground searched *earlier*
(:class:`OldSearchedArea`: the path driven more than ``after_m`` ago).
:func:`searched_segment_areas` gives (S_cover, S_overlap) per segment in m² from the global
grid: ``rays_per_segment`` rays across each segment's angular width, sampled at the grid's
resolution out to ``max_range_m``; a sample is covered when it is a known-free cell before the
ray's first occupied cell (the scan's free space), weighted by its polar area ``r dr dphi``; it
overlaps when it also lies on old searched ground.

Grids are ``Grid2D`` conventions: int8 codes {-1 unknown, 0 free, 1 occupied} indexed
``[ix, iy]``, cell centre ``origin_xy_m + (index + 0.5) · resolution_m``.
"""

from __future__ import annotations

import collections

import numpy as np

from get_jax.mapping.grid2d import FREE, OCCUPIED
from get_jax.search.checked import SearchedArea


class OldSearchedArea:
    """The searched ground of the path driven more than ``after_m`` ago: a pose joins the
    ``SearchedArea`` once the odometer has run ``after_m`` past it (:meth:`add` every pose)."""

    def __init__(self, area: SearchedArea, after_m: float):
        if not after_m > 0:
            raise ValueError(f"after_m must be > 0, got {after_m}")
        self.area, self.after_m = area, float(after_m)
        self.odometer_m = 0.0
        self._last: np.ndarray | None = None
        self._pending: collections.deque[tuple[float, np.ndarray]] = collections.deque()

    def add(self, xy_m: np.ndarray) -> None:
        xy = np.asarray(xy_m, np.float64)[:2]
        if not np.all(np.isfinite(xy)):
            raise ValueError(f"pose must be finite, got {xy}")
        if self._last is not None:
            self.odometer_m += float(np.hypot(*(xy - self._last)))
        self._last = xy
        self._pending.append((self.odometer_m, xy))
        while self._pending and self.odometer_m - self._pending[0][0] >= self.after_m:
            self.area.add(self._pending.popleft()[1])

    def contains(self, xy_m: np.ndarray) -> np.ndarray:
        """(M,) bool for points (M, 2)."""
        return self.area.contains(xy_m)


def searched_segment_areas(
    theta_world_rad: np.ndarray,
    robot_xy_m: np.ndarray,
    known_values: np.ndarray,
    origin_xy_m: np.ndarray,
    resolution_m: float,
    searched: OldSearchedArea | SearchedArea,
    max_range_m: float,
    rays_per_segment: int = 16,
) -> tuple[np.ndarray, np.ndarray]:
    """(S_cover, S_overlap), each (N,) float32 m² (module docstring).

    Args:
      theta_world_rad: (N,) world yaw of each segment's centre (segments 2 pi / N wide).
      robot_xy_m: (2,) world. known_values: (X, Y) int8 codes of the global grid.
      origin_xy_m: (2,) the grid's origin; resolution_m its cell size.
      searched: the ground counted as explored.
    """
    theta = np.asarray(theta_world_rad, np.float64)
    xy = np.asarray(robot_xy_m, np.float64)[:2]
    if theta.ndim != 1 or len(theta) == 0 or not np.all(np.isfinite(theta)):
        raise ValueError(f"theta_world_rad must be a finite (N,) array, got {theta!r}")
    if not np.all(np.isfinite(xy)):
        raise ValueError(f"robot_xy_m must be finite, got {xy}")
    if not (max_range_m > 0 and resolution_m > 0 and rays_per_segment >= 1):
        raise ValueError(
            f"need max_range_m > 0, resolution_m > 0, rays_per_segment >= 1; got {max_range_m},"
            f" {resolution_m}, {rays_per_segment}"
        )
    n = len(theta)
    width = 2 * np.pi / n
    frac = (np.arange(rays_per_segment) + 0.5) / rays_per_segment - 0.5
    phi = theta[:, None] + frac[None, :] * width  # (N, K)
    radii = (np.arange(int(round(max_range_m / resolution_m))) + 0.5) * resolution_m  # (R,)
    unit = np.stack([np.cos(phi), np.sin(phi)], -1)  # (N, K, 2)
    pts = xy + unit[:, :, None, :] * radii[:, None]  # (N, K, R, 2)
    c = np.floor((pts - np.asarray(origin_xy_m, np.float64)) / resolution_m).astype(np.int64)
    nx, ny = known_values.shape
    inside = (c[..., 0] >= 0) & (c[..., 0] < nx) & (c[..., 1] >= 0) & (c[..., 1] < ny)
    codes = np.full(pts.shape[:-1], OCCUPIED, np.int8)  # outside the grid: nothing seen
    codes[inside] = known_values[c[inside][:, 0], c[inside][:, 1]]
    covered = (np.cumsum(codes == OCCUPIED, axis=-1) == 0) & (codes == FREE)
    weight = radii * resolution_m * (width / rays_per_segment)  # (R,) polar area per sample
    old = np.zeros(covered.shape, bool)
    if covered.any():
        old[covered] = searched.contains(pts[covered])
    cover = (covered * weight).sum(axis=(1, 2))
    overlap = (old * weight).sum(axis=(1, 2))
    return cover.astype(np.float32), overlap.astype(np.float32)
