"""The oracle Proposer: the proposer-quality ladder's upper bound, with privileged information.

**An upper bound, never a method.** It ranks the panorama's segments from the simulator's ground
truth, which no robot has: the target's true position and the world's true free space. It is
labelled an upper bound wherever it appears, is never a default, and never enters a
GET-vs-baselines table. ``proposer=oracle`` exists only in simulated episodes
(:func:`get_jax.sim.runner.run_from_config` builds it per world); on a robot the factory refuses
it.

Ranking: once per target, the geodesic distance field to the target over the ground-truth
traversable cells (the SPL metric's grid and rules, :mod:`get_jax.sim.metrics`: 8-connected,
sqrt(2) diagonals, the robot's disc must fit), from the traversable cell nearest the target
within the success radius. Per decision, the true shortest path from the robot is read off the
field (steepest descent, up to ``horizon_m``) and shortened by line of sight: its first straight
leg is the farthest path point the robot sees in a straight traversable line, and its bearing
``theta*`` is the direction the shortest path leaves in (the grid's own path zig-zags within an
octant; the leg does not). Segments are listed by the angle between their centre and
``theta*``, nearest first (ties by the heading-first default order). With the target out of
reach the default order is given. Like a model, the oracle is charged one model call per reply.
"""

from __future__ import annotations

import time
from typing import Any

import numba
import numpy as np

from get_jax.dout.criteria import default_order, format_propositions
from get_jax.dout.protocol import FeedbackMemory, ProposerObservation, ProposerReply, Task
from get_jax.perception.panorama import PanoramaSpec, segment_center_azimuths
from get_jax.planning.astar import distances_from
from get_jax.sim.metrics import traversable


class OracleProposer:
    """See the module docstring. ``episode`` is the live simulated episode (its state and task
    are read at every decision)."""

    name = "oracle"

    def __init__(self, episode: Any, horizon_m: float = 60.0):
        if not horizon_m > 0:
            raise ValueError(f"need horizon_m > 0, got {horizon_m}")
        self.episode = episode
        self.horizon_m = float(horizon_m)  # the path is read this far (cells x resolution)
        scene, robot = episode.scene, episode.robot_spec
        self.free = traversable(scene, robot.radius_m, robot.height_m)  # (nx, ny) bool
        self._field_key: tuple | None = None
        self.field_m = np.zeros(0)  # (nx, ny) geodesic distance to the target, m (inf: none)

    # ------------------------------------------------------------------ ground truth
    def _field(self) -> np.ndarray:
        task = self.episode.info.task
        key = (task.instance_name, tuple(np.round(task.position_world_m[:2], 3)))
        if key != self._field_key:
            w = self.episode.scene.world
            goal = np.asarray(task.position_world_m[:2], np.float64)
            r = float(self.episode.scene.spec.success_radius_m)
            xs, ys = w.cell_centres()
            d2 = (xs[:, None] - goal[0]) ** 2 + (ys[None, :] - goal[1]) ** 2
            inside = self.free & (d2 <= r * r)
            if not inside.any():
                raise ValueError(f"target {task.instance_name}: no traversable cell within the "
                                 f"success radius {r} m of {goal.tolist()}")  # fmt: skip
            src = np.unravel_index(np.argmin(np.where(inside, d2, np.inf)), d2.shape)
            dist = distances_from(~self.free, np.asarray(src, np.int64))
            self.field_m, self._field_key = dist * w.resolution_m, key
        return self.field_m

    def path_bearing_rad(self, xy_m: np.ndarray) -> float | None:
        """World bearing of the first straight leg of the true shortest path from ``xy_m`` to
        the target (module docstring); None when the target cannot be reached from there."""
        field = self._field()
        w = self.episode.scene.world
        nx, ny = field.shape
        xy = np.asarray(xy_m, np.float64)[:2]
        c = w.world_to_cell(xy)
        if not (0 <= c[0] < nx and 0 <= c[1] < ny) or not np.isfinite(field[c[0], c[1]]):
            return None
        path = _descend(field, int(c[0]), int(c[1]), int(self.horizon_m / w.resolution_m) + 1)
        xs, ys = w.cell_centres()
        pts = np.stack([xs[path[:, 0]], ys[path[:, 1]]], -1)  # (P, 2) path cell centres
        t = np.linspace(0.0, 1.0, 64)
        seg = xy[None, None, :] + t[None, :, None] * (pts[:, None, :] - xy[None, None, :])
        cells = w.world_to_cell(seg.reshape(-1, 2)).reshape(len(pts), len(t), 2)
        ci, cj = np.clip(cells[..., 0], 0, nx - 1), np.clip(cells[..., 1], 0, ny - 1)
        seen = self.free[ci, cj].all(axis=1)  # (P,) the straight line to the point is free
        k = int(np.flatnonzero(seen)[-1]) if seen.any() else len(pts) - 1
        if k == 0 and len(pts) > 1:
            k = 1  # the robot's own cell: take the next one
        d = pts[k] - xy
        if np.hypot(*d) < 1e-9:
            return None
        return float(np.arctan2(d[1], d[0]))

    def ranking(self, num_segments: int) -> list[int]:
        """The oracle's list D for the robot's current pose (best first)."""
        st = self.episode.state
        default = list(default_order(num_segments))
        theta = self.path_bearing_rad(np.array([st.x_m, st.y_m]))
        if theta is None:
            return default
        centre = float(st.yaw_rad) + np.asarray(
            segment_center_azimuths(PanoramaSpec(num_segments, 1, num_segments)), np.float64
        )
        off = np.abs(np.angle(np.exp(1j * (centre - theta))))
        tie = np.empty(num_segments)
        tie[np.asarray(default)] = np.arange(num_segments)
        return [int(i) for i in np.lexsort((tie, np.round(off, 9)))]

    # ------------------------------------------------------------------ the protocol
    def propose(
        self,
        task: Task,
        observation: ProposerObservation,
        memory: FeedbackMemory,
        deadline: float | None = None,
    ) -> ProposerReply:
        del task, memory, deadline
        t0 = time.perf_counter()
        order = self.ranking(observation.num_segments)
        return ProposerReply(
            text=format_propositions(order),
            latency_ms=(time.perf_counter() - t0) * 1e3,
            calls=1,
            finish_reason="stop",
            model=self.name,
        )


@numba.njit(cache=True)
def _descend(field: np.ndarray, i: int, j: int, max_steps: int) -> np.ndarray:
    """(P, 2) int64 cells of the steepest-descent path on ``field`` from cell (i, j): each step
    to the 8-neighbour of the lowest value, until the value stops falling or ``max_steps``."""
    nx, ny = field.shape
    out = np.empty((max_steps + 1, 2), np.int64)
    out[0, 0], out[0, 1] = i, j
    n = 1
    for _ in range(max_steps):
        best, bi, bj = field[i, j], -1, -1
        for di in range(-1, 2):
            for dj in range(-1, 2):
                a, b = i + di, j + dj
                if (di or dj) and 0 <= a < nx and 0 <= b < ny and field[a, b] < best:
                    best, bi, bj = field[a, b], a, b
        if bi < 0:
            break
        i, j = bi, bj
        out[n, 0], out[n, 1] = i, j
        n += 1
    return out[:n]
