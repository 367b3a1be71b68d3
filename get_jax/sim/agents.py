"""Moving agents: pedestrians on sidewalk loops, vehicles on road-lane loops.

Every agent follows a closed rectangular *lane loop* ``(x0, y0, x1, y1)`` at constant speed, so
its pose is a pure function of time (no integration, no drift, deterministic). A loop around a
city block, offset into the road, is a lane (clockwise loops give right-hand traffic); offset into
the sidewalk it is a footpath. A degenerate loop (``y0 == y1``) walks a corridor back and forth.

Agents are rendered and ray cast as analytic primitives: pedestrians are vertical cylinders,
vehicles yawed boxes (see :mod:`get_jax.sim.raycast`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from get_jax.sim.raycast import PRIM_BOX, PRIM_CYLINDER

KIND_PEDESTRIAN, KIND_VEHICLE = 0, 1


@dataclasses.dataclass(frozen=True)
class AgentSet:
    """A fixed set of moving agents, each on its own lane loop."""

    kind: np.ndarray  # (A,) int8, KIND_PEDESTRIAN | KIND_VEHICLE
    lane_rect_m: np.ndarray  # (A, 4) float64, loop rectangle x0, y0, x1, y1 (world)
    clockwise: np.ndarray  # (A,) bool, direction around the loop
    s0_m: np.ndarray  # (A,) float64, arc position at t = 0
    speed_mps: np.ndarray  # (A,) float64
    half_size_m: np.ndarray  # (A, 2) float64, box half length/width, or (radius, radius)
    height_m: np.ndarray  # (A,) float64
    class_id: np.ndarray  # (A,) int32
    instance_id: np.ndarray  # (A,) int32

    @property
    def n(self) -> int:
        return int(self.kind.shape[0])

    @staticmethod
    def empty() -> AgentSet:
        z = np.zeros(0)
        return AgentSet(
            np.zeros(0, np.int8),
            np.zeros((0, 4)),
            np.zeros(0, bool),
            z,
            z,
            np.zeros((0, 2)),
            z,
            np.zeros(0, np.int32),
            np.zeros(0, np.int32),
        )

    def poses(self, time_s: float) -> np.ndarray:
        """(A, 3) ``(x_m, y_m, yaw_rad)`` of every agent at ``time_s``."""
        x0, y0, x1, y1 = self.lane_rect_m.T
        w, h = x1 - x0, y1 - y0
        per = 2.0 * (w + h)
        s = np.mod(self.s0_m + self.speed_mps * float(time_s), np.maximum(per, 1e-9))
        s = np.where(self.clockwise, s, per - s)
        # clockwise: top edge east, right edge south, bottom edge west, left edge north
        e1, e2, e3 = w, w + h, 2 * w + h
        x = np.select([s < e1, s < e2, s < e3], [x0 + s, x1, x1 - (s - e2)], x0)
        y = np.select([s < e1, s < e2, s < e3], [y1, y1 - (s - e1), y0], y0 + (s - e3))
        yaw = np.select([s < e1, s < e2, s < e3], [0.0, -np.pi / 2, np.pi], np.pi / 2)
        yaw = np.where(self.clockwise, yaw, yaw + np.pi)
        yaw = (yaw + np.pi) % (2 * np.pi) - np.pi
        return np.stack([x, y, yaw], axis=-1)

    def primitives(self, time_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Ray-casting primitives at ``time_s``: ``(geom (A, 8), class (A,), instance (A,))``."""
        p = self.poses(time_s)
        geom = np.zeros((self.n, 8))
        geom[:, 0] = np.where(self.kind == KIND_VEHICLE, PRIM_BOX, PRIM_CYLINDER)
        geom[:, 1:4] = p
        geom[:, 4:6] = self.half_size_m
        geom[:, 6] = 0.0
        geom[:, 7] = self.height_m
        return geom, self.class_id.astype(np.int32), self.instance_id.astype(np.int32)

    def footprint_corners(self, time_s: float) -> np.ndarray:
        """(A, 4, 2) footprint corners (a cylinder's bounding square) at ``time_s``."""
        p = self.poses(time_s)
        c, s = np.cos(p[:, 2]), np.sin(p[:, 2])
        hx, hy = self.half_size_m[:, 0], self.half_size_m[:, 1]
        out = np.zeros((self.n, 4, 2))
        for k, (a, b) in enumerate([(1, 1), (-1, 1), (-1, -1), (1, -1)]):
            lx, ly = a * hx, b * hy
            out[:, k, 0] = p[:, 0] + c * lx - s * ly
            out[:, k, 1] = p[:, 1] + s * lx + c * ly
        return out

    def distance_to(self, time_s: float, xy_m: np.ndarray) -> np.ndarray:
        """(A,) distance from the point ``xy_m`` to each agent's footprint (0 inside)."""
        p = self.poses(time_s)
        d = np.asarray(xy_m, np.float64)[:2] - p[:, :2]
        c, s = np.cos(p[:, 2]), np.sin(p[:, 2])
        lx = c * d[:, 0] + s * d[:, 1]
        ly = -s * d[:, 0] + c * d[:, 1]
        hx, hy = self.half_size_m[:, 0], self.half_size_m[:, 1]
        box = np.hypot(np.maximum(np.abs(lx) - hx, 0), np.maximum(np.abs(ly) - hy, 0))
        cyl = np.maximum(np.hypot(d[:, 0], d[:, 1]) - hx, 0)
        return np.where(self.kind == KIND_VEHICLE, box, cyl)


def concat(sets: list[AgentSet]) -> AgentSet:
    sets = [s for s in sets if s.n] or [AgentSet.empty()]
    return AgentSet(
        *[np.concatenate([getattr(s, f.name) for s in sets]) for f in dataclasses.fields(AgentSet)]
    )


def make_agents(
    rng: np.random.Generator,
    kind: int,
    lanes: np.ndarray,
    n: int,
    speed_range: tuple[float, float],
    half_size: tuple[float, float],
    height: float,
    class_id: int,
    first_instance: int,
    clockwise: bool | None,
) -> AgentSet:
    """``n`` agents spread over ``lanes`` (L, 4) with random arc offsets and speeds.

    ``clockwise=None`` draws the direction per agent (pedestrians); vehicles keep one direction
    and one speed per lane, with offsets spread so they never overlap one another.
    """
    if n == 0 or len(lanes) == 0:
        return AgentSet.empty()
    lanes = np.asarray(lanes, np.float64)
    lane_idx = rng.integers(0, len(lanes), n)
    rect = lanes[lane_idx]
    per = 2.0 * ((rect[:, 2] - rect[:, 0]) + (rect[:, 3] - rect[:, 1]))
    if clockwise is None:
        cw = rng.random(n) < 0.5
        speed = rng.uniform(*speed_range, n)
        s0 = rng.random(n) * per
    else:
        cw = np.full(n, clockwise)
        lane_speed = rng.uniform(*speed_range, len(lanes))
        speed = lane_speed[lane_idx]
        s0 = np.zeros(n)
        for li in np.unique(lane_idx):
            members = np.nonzero(lane_idx == li)[0]
            phase = rng.random()
            s0[members] = (phase + np.arange(len(members)) / len(members)) * per[members]
    return AgentSet(
        kind=np.full(n, kind, np.int8),
        lane_rect_m=rect,
        clockwise=cw,
        s0_m=s0,
        speed_mps=speed,
        half_size_m=np.tile(np.asarray(half_size, np.float64), (n, 1)),
        height_m=np.full(n, height, np.float64),
        class_id=np.full(n, class_id, np.int32),
        instance_id=np.arange(first_instance, first_instance + n, dtype=np.int32),
    )
