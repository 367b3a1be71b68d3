"""Ground truth for the metrics of DESIGN §5: geodesic shortest path (SPL), explored fraction.

Traversability: a cell is traversable when the robot's disc fits there (static clearance
``>= radius_m``, :meth:`Scene.clearance_map`). The shortest path is the 8-connected grid geodesic
(√2 diagonals, no corner cutting) of :mod:`get_jax.planning.astar` from the start cell to the
nearest traversable cell within ``success_radius_m`` of the target, in metres.

Explored fraction: the share of traversable area the robot has *seen*: coarse cells
(``explore_cell_m``) within ``explore_radius_m`` of an observation pose and in 2-D line of sight
of it (static obstacles block), over all traversable coarse cells.

SPL (Anderson et al. 2018, as the paper uses it): ``S * l / max(p, l)`` per episode, averaged.
"""

from __future__ import annotations

import dataclasses

import numba
import numpy as np

from get_jax.planning.astar import distances_from


def traversable(scene, radius_m: float, height_m: float = 1.2) -> np.ndarray:
    """(nx, ny) bool: the robot's disc fits at the cell centre."""
    return scene.clearance_map(height_m) >= radius_m


def shortest_path_length_m(
    scene,
    start_xy_m: np.ndarray,
    goal_xy_m: np.ndarray,
    goal_radius_m: float,
    radius_m: float,
    height_m: float = 1.2,
) -> float:
    """Geodesic length (m) from ``start_xy_m`` to within ``goal_radius_m`` of ``goal_xy_m``.

    ``inf`` when no traversable cell of the goal disc is reachable; 0 when the start is in it.
    """
    w = scene.world
    free = traversable(scene, radius_m, height_m)
    s = w.world_to_cell(np.asarray(start_xy_m, np.float64)[:2])
    nx, ny = w.shape
    if not (0 <= s[0] < nx and 0 <= s[1] < ny) or not free[s[0], s[1]]:
        raise ValueError(
            f"start {tuple(start_xy_m)} is not traversable for a robot of radius {radius_m} m"
        )
    g = np.asarray(goal_xy_m, np.float64)[:2]
    if np.hypot(*(np.asarray(start_xy_m)[:2] - g)) <= goal_radius_m:
        return 0.0
    dist = distances_from(~free, s.astype(np.int64))
    xs, ys = w.cell_centres()
    k = int(np.ceil(goal_radius_m / w.resolution_m)) + 1
    c = w.world_to_cell(g)
    i0, i1 = max(c[0] - k, 0), min(c[0] + k + 1, nx)
    j0, j1 = max(c[1] - k, 0), min(c[1] + k + 1, ny)
    if i0 >= i1 or j0 >= j1:
        return float("inf")
    dx = xs[i0:i1][:, None] - g[0]
    dy = ys[j0:j1][None, :] - g[1]
    inside = dx * dx + dy * dy <= goal_radius_m**2
    sub = np.where(inside, dist[i0:i1, j0:j1], np.inf)
    return float(sub.min() * w.resolution_m)


def spl(success: np.ndarray, shortest_m: np.ndarray, path_m: np.ndarray) -> float:
    """Mean of ``S * l / max(p, l)`` over episodes."""
    s = np.asarray(success, np.float64)
    ell = np.asarray(shortest_m, np.float64)
    p = np.asarray(path_m, np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        v = np.where(s > 0, ell / np.maximum(np.maximum(p, ell), 1e-12), 0.0)
    return float(np.mean(v)) if v.size else float("nan")


@numba.njit(cache=True)
def _mark_visible(blocked, seen, ci, cj, radius_cells, n_dirs):
    nx, ny = blocked.shape
    n_new = 0
    for k in range(n_dirs):
        a = 2.0 * np.pi * k / n_dirs
        dx, dy = np.cos(a), np.sin(a)
        t = 0.0
        while t <= radius_cells:
            i = int(np.floor(ci + 0.5 + t * dx))
            j = int(np.floor(cj + 0.5 + t * dy))
            if i < 0 or j < 0 or i >= nx or j >= ny or blocked[i, j]:
                break
            if not seen[i, j]:
                seen[i, j] = True
                n_new += 1
            t += 0.5
    return n_new


@dataclasses.dataclass
class ExploredArea:
    """Accumulates the ground-truth explored area (see module doc)."""

    traversable_coarse: np.ndarray  # (X, Y) bool, mostly-traversable coarse cells
    blocked_coarse: np.ndarray  # (X, Y) bool, coarse cells with a static obstacle
    seen: np.ndarray  # (X, Y) bool
    cell_m: float
    radius_m: float
    history: list  # [(time_s, fraction)]

    @staticmethod
    def create(scene, radius_m: float, cell_m: float = 1.0, explore_radius_m: float = 15.0):
        w = scene.world
        f = max(1, int(round(cell_m / w.resolution_m)))
        free = traversable(scene, radius_m)
        obst = scene.obstacle_grid()
        nx, ny = w.shape
        X, Y = nx // f, ny // f
        fr = free[: X * f, : Y * f].reshape(X, f, Y, f).mean(axis=(1, 3))
        ob = obst[: X * f, : Y * f].reshape(X, f, Y, f).mean(axis=(1, 3))
        return ExploredArea(
            fr > 0.5, ob > 0.5, np.zeros((X, Y), bool), f * w.resolution_m, explore_radius_m, []
        )

    def observe(self, xy_m: np.ndarray, time_s: float) -> float:
        ci = int(np.floor(xy_m[0] / self.cell_m))
        cj = int(np.floor(xy_m[1] / self.cell_m))
        r = self.radius_m / self.cell_m
        _mark_visible(self.blocked_coarse, self.seen, ci, cj, r, int(max(64, 8 * r)))
        frac = self.fraction()
        self.history.append((float(time_s), frac))
        return frac

    def fraction(self) -> float:
        total = int(self.traversable_coarse.sum())
        return float((self.seen & self.traversable_coarse).sum() / total) if total else 0.0
