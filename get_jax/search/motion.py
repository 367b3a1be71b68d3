"""Motion shared by every method: goal -> direct line or A* -> trajectory refinement -> Command.

:meth:`MotionPlanner.plan` (DESIGN §3, paper "Search Trajectory Refinement"):

1. **Start.** The robot keeps following the previous command while the agent decides (the
   episode's latency model), so the new plan starts where the previous reference puts the robot
   when the new command takes over: ``t0 = observation time + cycle latency`` (the measured
   time between the last two observations). When the robot is far from that prediction (it
   was blocked) the plan starts at the robot.
2. **Path.** A goal inside the local window is planned on the local obstacle grid (octomap
   projection at the map resolution, inflated by ``inflate_radius_m``): the direct line when its
   supercover is free, else 8-connected A* (``planning.astar``). A far goal is planned on the
   global grid (recomputed at most every ``global_replan_s``), and the local plan goes to the
   global path's point ``waypoint_distance_m`` ahead. A start or goal inside an inflated obstacle
   is moved to the nearest free cell (start within 1.5 m, goal within 3 m), else no path.
3. **Trajectory.** The path is refined into a uniform cubic B-spline on the ESDF window
   (``planning.trajectory.TrajectoryRefiner``: smoothness, ESDF collision, dynamic limits).
   The result is used when its status has no COLLISION, START_IN_OBSTACLE, NON_FINITE or
   DYNAMICS bit; otherwise the (collision-free) A* polyline itself is the reference, at the
   nominal speed. The command is ``Command(trajectory_xy_m=..., t0_s=t0, dt_s=sample_dt_s)``.

Dynamic obstacles and stuck robots (:class:`StuckMonitor`). Each cycle compares the distance the
robot actually moved with what its previous reference asked for. A robot that moved less than a
quarter of it was *blocked* (a pedestrian, a car, a mapping error): the projection and the ESDF
are rebuilt at once (``MapStack.rebuild_esdf``) so the replan sees the obstacle. A robot whose
net displacement over ``stuck_window`` cycles with a goal is below ``stuck_distance_m`` is
*stuck*: the agent backs off (``recovery_command``: reverse at ``backoff_mps``) and the strategy
is told to avoid the blocked direction for ``block_cycles`` decisions, instead of looping.
"""

from __future__ import annotations

import collections
import dataclasses
import math
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from get_jax.config import config_dict
from get_jax.mapping.grid2d import Grid2D
from get_jax.planning import astar as A
from get_jax.planning.trajectory import (
    COLLISION,
    DYNAMICS,
    NON_FINITE,
    START_IN_OBSTACLE,
    TrajectoryRefiner,
    sample_positions,
)
from get_jax.search.mapstack import MapStack
from get_jax.types import Command

_REJECT = COLLISION | START_IN_OBSTACLE | NON_FINITE | DYNAMICS


@dataclasses.dataclass(frozen=True)
class MotionConfig:
    """``configs/search/*.yaml`` node ``motion``."""

    inflate_radius_m: float = 0.6  # A* obstacle inflation: robot radius 0.35 + cell size + margin
    sample_dt_s: float = 0.1  # reference sampling, s
    refine: bool = True  # B-spline refinement (False: the A* path at v_nominal)
    global_replan_s: float = 10.0  # inflated global grid recomputed at most this often, s
    waypoint_distance_m: float = 15.0  # far goals: local plan to this point of the global path
    goal_tolerance_m: float = 0.6  # a goal this close is reached
    stuck_window: int = 4  # cycles over which net progress is measured
    stuck_distance_m: float = 0.4  # net motion below this over the window (with goals) = stuck
    backoff_s: float = 2.0  # recovery reverse duration, s
    backoff_mps: float = 0.3  # recovery reverse speed
    block_cycles: int = 4  # decisions the blocked direction is avoided

    @staticmethod
    def from_config(cfg: Mapping[str, Any] | None) -> MotionConfig:
        cfg = config_dict(MotionConfig, cfg, "search.motion")
        return MotionConfig(**cfg)


@dataclasses.dataclass(frozen=True)
class MotionPlan:
    """The outcome of one :meth:`MotionPlanner.plan`."""

    command: Command
    found: bool  # a path to the goal (or waypoint) exists
    reason: str  # "direct line", "ok", "global", or why not
    path_xy_m: np.ndarray  # (K, 2) planned polyline, world m
    path_length_m: float  # length of path_xy_m (inf when not found)
    trajectory_valid: bool  # the refined B-spline was used
    problems: tuple[str, ...] = ()  # the refiner's status names (empty when valid)


def polyline_length(path: np.ndarray) -> float:
    p = np.asarray(path, np.float64)
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1))) if len(p) > 1 else 0.0


def resample_polyline(path: np.ndarray, speed_mps: float, dt_s: float, max_len_m: float):
    """(K, 2) positions every ``dt_s`` along ``path`` at ``speed_mps`` (up to ``max_len_m``)."""
    p = np.asarray(path, np.float64)
    if len(p) < 2:
        return p[:1].copy()
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    total = min(float(s[-1]), max_len_m)
    arc = np.arange(0.0, total + 1e-9, speed_mps * dt_s)
    if arc[-1] < total:
        arc = np.append(arc, total)
    return np.stack([np.interp(arc, s, p[:, 0]), np.interp(arc, s, p[:, 1])], -1)


def reference_at(cmd: Command | None, t_s: float) -> np.ndarray | None:
    """Where a trajectory command's reference is at ``t_s`` (clamped to its ends), or None."""
    if cmd is None or cmd.trajectory_xy_m is None or len(cmd.trajectory_xy_m) == 0:
        return None
    traj = np.asarray(cmd.trajectory_xy_m, np.float64)
    s = float(np.clip((t_s - cmd.t0_s) / cmd.dt_s, 0.0, len(traj) - 1))
    i = min(int(s), len(traj) - 2) if len(traj) > 1 else 0
    if len(traj) == 1:
        return traj[0].copy()
    f = s - i
    return traj[i] * (1 - f) + traj[i + 1] * f


def _nearest_free(obstacles: np.ndarray, cell: np.ndarray, radius_cells: int) -> np.ndarray | None:
    nx, ny = obstacles.shape
    cx, cy = int(cell[0]), int(cell[1])
    if 0 <= cx < nx and 0 <= cy < ny and not obstacles[cx, cy]:
        return np.array([cx, cy], np.int64)
    x0, x1 = max(cx - radius_cells, 0), min(cx + radius_cells + 1, nx)
    y0, y1 = max(cy - radius_cells, 0), min(cy + radius_cells + 1, ny)
    if x0 >= x1 or y0 >= y1:
        return None
    sub = obstacles[x0:x1, y0:y1]
    free = np.argwhere(~sub)
    if len(free) == 0:
        return None
    d = np.hypot(free[:, 0] + x0 - cx, free[:, 1] + y0 - cy)
    k = int(np.argmin(d))
    if d[k] > radius_cells:
        return None
    return np.array([free[k, 0] + x0, free[k, 1] + y0], np.int64)


def _nearest_reachable(dist: np.ndarray, cell: np.ndarray, radius_cells: int) -> np.ndarray | None:
    """The cell with a finite distance (reachable) nearest to ``cell`` within the radius."""
    nx, ny = dist.shape
    cx, cy = int(cell[0]), int(cell[1])
    x0, x1 = max(cx - radius_cells, 0), min(cx + radius_cells + 1, nx)
    y0, y1 = max(cy - radius_cells, 0), min(cy + radius_cells + 1, ny)
    if x0 >= x1 or y0 >= y1:
        return None
    ok = np.argwhere(np.isfinite(dist[x0:x1, y0:y1]))
    if len(ok) == 0:
        return None
    d = np.hypot(ok[:, 0] + x0 - cx, ok[:, 1] + y0 - cy)
    k = int(np.argmin(d))
    if d[k] > radius_cells:
        return None
    return np.array([ok[k, 0] + x0, ok[k, 1] + y0], np.int64)


class MotionPlanner:
    """Shared planner (see the module docstring). One per agent; ``reset`` per episode."""

    def __init__(
        self,
        config: MotionConfig,
        planner_cfg: Mapping[str, Any],
        maps: MapStack,
        kernels: Mapping[str, Callable] | None = None,
    ):
        self.config = config
        self.maps = maps
        acfg = dict(planner_cfg.get("astar", {}) or {})
        self.unknown_is_obstacle = bool(acfg.get("unknown_is_obstacle", False))
        self.corner_rule = str(acfg.get("corner_rule", "strict"))
        self.shortcut = bool(acfg.get("shortcut", True))
        refine = (kernels or {}).get("refine")  # e.g. a bundle's exported refinement
        self.refiner = TrajectoryRefiner.from_config(
            planner_cfg["trajectory"], maps.esdf.spec, kernel=refine
        )
        self.v_nominal_mps = self.refiner.v_nominal_mps
        self.robot_radius_m = float(
            planner_cfg["trajectory"]["params"].get("collision_distance_m", 0.4)
        )
        self.reset()

    def reset(self) -> None:
        self.last_command: Command | None = None
        self._local_key: tuple | None = None
        self._local_obs: np.ndarray | None = None
        self._global_obs: np.ndarray | None = None
        self._global_time_s = -math.inf
        self.n_plans = 0
        self.n_refined = 0
        self.timings_ms: dict[str, float] = {}  # this cycle's astar_ms, trajectory_ms

    def _add_ms(self, key: str, t0: float) -> None:
        self.timings_ms[key] = self.timings_ms.get(key, 0.0) + (time.perf_counter() - t0) * 1e3

    # ------------------------------------------------------------------ obstacle rasters
    def _inflate(self, grid: Grid2D) -> np.ndarray:
        return A.grid_obstacles(
            grid,
            unknown_is_obstacle=self.unknown_is_obstacle,
            inflate_radius_m=self.config.inflate_radius_m,
        )

    def local_obstacles(self) -> np.ndarray:
        """Inflated bool obstacles of the current local window (cached per scan)."""
        key = (self.maps.n_scans, id(self.maps.local))
        if self._local_key != key:
            self._local_obs = self._inflate(self.maps.local)
            self._local_key = key
        return self._local_obs

    def global_obstacles(self, time_s: float | None = None, force: bool = False) -> np.ndarray:
        """Inflated bool obstacles of the global grid (recomputed every ``global_replan_s``)."""
        t = self._global_time_s if time_s is None else time_s
        if (
            force
            or self._global_obs is None
            or t - self._global_time_s >= self.config.global_replan_s
        ):
            self._global_obs = self._inflate(self.maps.global_grid())
            self._global_time_s = t
        return self._global_obs

    # ------------------------------------------------------------------ paths
    def _grid_path(self, grid: Grid2D, obstacles: np.ndarray, start_xy, goal_xy, snap_m=3.0):
        o, r = np.asarray(grid.origin_xy_m, np.float64), grid.resolution_m
        s = np.floor((np.asarray(start_xy) - o) / r).astype(np.int64)
        g = np.floor((np.asarray(goal_xy) - o) / r).astype(np.int64)
        s2 = _nearest_free(obstacles, s, int(round(1.5 / r)))
        g2 = _nearest_free(obstacles, g, int(round(snap_m / r)))
        if s2 is None:
            return None, "start blocked"
        if g2 is None:
            return None, "goal blocked"
        res = A.astar(obstacles, s2, g2, shortcut=self.shortcut, corner_rule=self.corner_rule)
        if not res.found:  # the snapped goal may sit in a pocket: the nearest reachable cell
            dist = A.distances_from(obstacles, s2, corner_rule=self.corner_rule)
            g3 = _nearest_reachable(dist, g, int(round(snap_m / r)))
            if g3 is None:
                return None, res.reason
            res = A.astar(obstacles, s2, g3, shortcut=self.shortcut, corner_rule=self.corner_rule)
            if not res.found:
                return None, res.reason
        xy = o + (res.path_cells + 0.5) * r
        xy = np.concatenate([np.asarray(start_xy, np.float64)[None], xy[1:]], 0)
        if not np.array_equal(g2, g):
            pass  # the goal was moved to the nearest free cell; the path ends there
        return xy, res.reason

    def _in_local(self, xy: np.ndarray, margin_cells: int = 2) -> bool:
        g = self.maps.local
        c = np.floor((np.asarray(xy) - np.asarray(g.origin_xy_m)) / g.resolution_m)
        nx, ny = g.values.shape
        return bool(
            margin_cells <= c[0] < nx - margin_cells and margin_cells <= c[1] < ny - margin_cells
        )

    def path(
        self,
        start_xy: np.ndarray,
        goal_xy: np.ndarray,
        time_s: float | None = None,
        snap_m: float = 3.0,
    ):
        """``(path (K, 2) or None, reason)`` from ``start_xy`` to ``goal_xy`` (see step 2); a
        goal inside an inflated obstacle moves to the nearest free cell within ``snap_m``."""
        start_xy = np.asarray(start_xy, np.float64)
        goal_xy = np.asarray(goal_xy, np.float64)
        if self._in_local(goal_xy):
            p, why = self._grid_path(
                self.maps.local, self.local_obstacles(), start_xy, goal_xy, snap_m
            )
            if p is not None:
                return p, why
        gp, why = self._grid_path(
            self.maps.global_grid(), self.global_obstacles(time_s), start_xy, goal_xy, snap_m
        )
        if gp is None:
            return None, "global: " + why
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(gp, axis=0), axis=1))])
        k = int(np.searchsorted(s, self.config.waypoint_distance_m))
        if k >= len(gp) - 1:
            way = gp[-1]
        else:
            way = gp[k]
        if not self._in_local(way):
            return gp, "global"
        lp, _ = self._grid_path(self.maps.local, self.local_obstacles(), start_xy, way)
        if lp is None:
            return gp, "global"
        return np.concatenate([lp, gp[k + 1 :]], 0), "global"

    def path_length_m(self, start_xy: np.ndarray, goal_xy: np.ndarray) -> float:
        """A* length on the global grid (inf when unreachable)."""
        r = A.astar_world(
            self.maps.global_grid(), np.asarray(start_xy, np.float64),
            np.asarray(goal_xy, np.float64), obstacles=self.global_obstacles(),
            shortcut=self.shortcut, corner_rule=self.corner_rule,
        )  # fmt: skip
        return float(r.cost_m)

    def distance_matrix_m(
        self, points_xy_m: np.ndarray, time_s: float | None = None, snap_m: float = 3.0
    ) -> np.ndarray:
        """(n, n) A* distances on the global grid (points snapped to free cells within
        ``snap_m``)."""
        pts = np.asarray(points_xy_m, np.float64)
        grid = self.maps.global_grid()
        obs = self.global_obstacles(time_s)
        o, r = np.asarray(grid.origin_xy_m), grid.resolution_m
        cells0 = np.floor((pts - o) / r).astype(np.int64)
        s0 = _nearest_free(obs, cells0[0], int(round(1.5 / r)))
        if s0 is None:
            return np.full((len(pts), len(pts)), np.inf)
        reach = A.distances_from(obs, s0, corner_rule=self.corner_rule)
        snapped = [s0]
        for c in cells0[1:]:  # each target moves to the reachable cell nearest to it
            c2 = _nearest_reachable(reach, c, int(round(snap_m / r)))
            snapped.append(c if c2 is None else c2)
        cells = np.asarray(snapped, np.int64).reshape(-1, 2)
        return A.distance_matrix(obs, cells, corner_rule=self.corner_rule) * r

    # ------------------------------------------------------------------ commands
    def stop(self, time_s: float, reason: str) -> Command:
        cmd = Command(time_s=time_s, stop=True, reason=reason)
        self.last_command = cmd
        return cmd

    def plan_start(self, pose_xy_yaw: np.ndarray, time_s: float, cycle_s: float) -> np.ndarray:
        """Where the robot will be when the new command takes over (step 1)."""
        here = np.asarray(pose_xy_yaw[:2], np.float64)
        pred = reference_at(self.last_command, time_s + cycle_s)
        if pred is None or np.hypot(*(pred - here)) > 2.0:
            return here
        return pred

    def plan(
        self,
        pose_xy_yaw: np.ndarray,
        goal_xy_m: np.ndarray,
        time_s: float,
        cycle_s: float,
        reason: str = "",
        snap_m: float = 3.0,
    ) -> MotionPlan:
        """Plan from the robot to ``goal_xy_m`` and return the command (module docstring)."""
        self.n_plans += 1
        goal = np.asarray(goal_xy_m, np.float64)
        if goal.shape != (2,) or not np.all(np.isfinite(goal)):
            raise ValueError(f"goal_xy_m must be a finite (2,), got {goal_xy_m!r}")
        start = self.plan_start(pose_xy_yaw, time_s, cycle_s)
        if np.hypot(*(goal - start)) <= self.config.goal_tolerance_m:
            return MotionPlan(self.stop(time_s, reason + ":at goal"), True, "at goal",
                              start[None], 0.0, False)  # fmt: skip
        t_path = time.perf_counter()
        path, why = self.path(start, goal, time_s, snap_m)
        self._add_ms("astar_ms", t_path)
        return self._command(path, why, time_s, cycle_s, reason)

    def plan_to_disc(
        self,
        pose_xy_yaw: np.ndarray,
        center_xy_m: np.ndarray,
        radius_m: float,
        time_s: float,
        cycle_s: float,
        reason: str = "",
    ) -> MotionPlan:
        """Plan to the reachable local-window cell within ``radius_m`` of ``center_xy_m`` that
        is nearest to the robot by path length (e.g. beside an identified target, which is
        itself an obstacle). Tries the configured inflation, then the robot radius + 0.1 m."""
        self.n_plans += 1
        center = np.asarray(center_xy_m, np.float64)
        start = self.plan_start(pose_xy_yaw, time_s, cycle_s)
        if np.hypot(*(center - start)) <= radius_m:
            return MotionPlan(self.stop(time_s, reason + ":at goal"), True, "at goal",
                              start[None], 0.0, False)  # fmt: skip
        if not self._in_local(center):
            return self.plan(pose_xy_yaw, center, time_s, cycle_s, reason)
        grid = self.maps.local
        o, r = np.asarray(grid.origin_xy_m, np.float64), grid.resolution_m
        nx, ny = grid.values.shape
        xs = o[0] + (np.arange(nx) + 0.5) * r
        ys = o[1] + (np.arange(ny) + 0.5) * r
        disc = (xs[:, None] - center[0]) ** 2 + (ys[None, :] - center[1]) ** 2 <= radius_m**2
        t_path = time.perf_counter()
        for inflate in (self.config.inflate_radius_m, self.robot_radius_m + 0.1):
            obs = self.local_obstacles() if inflate == self.config.inflate_radius_m else (
                A.grid_obstacles(grid, unknown_is_obstacle=self.unknown_is_obstacle,
                                 inflate_radius_m=inflate))  # fmt: skip
            s = np.floor((start - o) / r).astype(np.int64)
            s2 = _nearest_free(obs, s, int(round(1.5 / r)))
            if s2 is None:
                continue
            dist = A.distances_from(obs, s2, corner_rule=self.corner_rule)
            cand = np.where(disc, dist, np.inf)
            k = int(np.argmin(cand))
            if not np.isfinite(cand.ravel()[k]):
                continue
            goal_cell = np.array(np.unravel_index(k, cand.shape), np.int64)
            res = A.astar(obs, s2, goal_cell, shortcut=self.shortcut, corner_rule=self.corner_rule)
            if not res.found:
                continue
            xy = o + (res.path_cells + 0.5) * r
            path = np.concatenate([start[None], xy[1:]], 0)
            self._add_ms("astar_ms", t_path)
            return self._command(path, res.reason, time_s, cycle_s, reason)
        self._add_ms("astar_ms", t_path)
        return self.plan(pose_xy_yaw, center, time_s, cycle_s, reason)

    def _command(self, path, why, time_s, cycle_s, reason) -> MotionPlan:
        t0 = time_s + cycle_s
        if path is None:
            return MotionPlan(self.stop(time_s, reason + ":no path"), False, why,
                              np.zeros((0, 2)), math.inf, False)  # fmt: skip
        length = polyline_length(path)
        traj, valid, problems = None, False, ()
        if self.config.refine and length > 0.3:
            t_refine = time.perf_counter()
            r = self.refiner.refine(path, self.maps.esdf.window)
            self._add_ms("trajectory_ms", t_refine)
            problems = tuple(r.problems)
            if not (r.status & _REJECT):
                traj = sample_positions(r.control_points, r.dt_s, self.config.sample_dt_s)
                valid = True
                self.n_refined += 1
        if traj is None:
            traj = resample_polyline(path, self.v_nominal_mps, self.config.sample_dt_s, 12.0)
        cmd = Command(
            time_s=time_s,
            trajectory_xy_m=traj,
            t0_s=t0,
            dt_s=self.config.sample_dt_s,
            reason=reason,
        )
        self.last_command = cmd
        return MotionPlan(cmd, True, why, path, length, valid, problems)

    def recovery_command(self, time_s: float, pose_xy_yaw: np.ndarray) -> Command:
        """Back off: reverse slowly (the base's ``v_mps`` mode) until the next command."""
        cmd = Command(
            time_s=time_s, v_mps=-abs(self.config.backoff_mps), omega_radps=0.0, reason="recovery"
        )
        self.last_command = cmd
        return cmd

    def expected_motion_m(self, t_from: float, t_to: float) -> float:
        """How far the last command's reference moves between two times (0 without one)."""
        a, b = reference_at(self.last_command, t_from), reference_at(self.last_command, t_to)
        if a is None or b is None:
            return 0.0
        return float(np.hypot(*(b - a)))


class StuckMonitor:
    """Blocked / stuck detection from the robot's motion against its commands."""

    def __init__(self, config: MotionConfig):
        self.config = config
        self.reset()

    def reset(self) -> None:
        self.history: collections.deque = collections.deque(
            maxlen=max(2, self.config.stuck_window + 1)
        )
        self.last_xy: np.ndarray | None = None
        self.n_blocked = 0
        self.n_stuck = 0

    def update(self, xy_m: np.ndarray, expected_m: float, had_goal: bool) -> tuple[bool, bool]:
        """Record one cycle; returns ``(blocked, stuck)``.

        ``expected_m``: how far the previous command wanted to move this cycle; blocked when
        the robot moved less than a quarter of it (and it wanted > 0.3 m).
        """
        xy = np.asarray(xy_m, np.float64)
        moved = 0.0 if self.last_xy is None else float(np.hypot(*(xy - self.last_xy)))
        self.last_xy = xy
        blocked = expected_m > 0.3 and moved < 0.25 * expected_m
        self.n_blocked += int(blocked)
        self.history.append((xy, had_goal))
        stuck = False
        w = self.config.stuck_window
        if len(self.history) > w and all(g for _, g in list(self.history)[-w:]):
            net = float(np.hypot(*(self.history[-1][0] - self.history[-1 - w][0])))
            stuck = net < self.config.stuck_distance_m
        if stuck:
            self.n_stuck += 1
            self.history.clear()
        return blocked, stuck
