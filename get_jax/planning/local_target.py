"""Local-target selection: the paper's "Search Path Generation Rules" (appendix).

Given the ranked directions D* (segment indices, best first) from DoUT, pick one world point for
the planner:

1. **Top-ranked direction.** Directions are tried in rank order; the first that yields a
   candidate is chosen ("if D* fails the criteria below, the next best-ranked direction in D* is
   selected as the new D*").
2. **Reachability.** A candidate is a *known-free* cell (``Grid2D`` code ``FREE``) whose
   clearance — distance to the nearest occupied cell, read from a clearance raster at the
   candidate's cell — exceeds ``robot_radius_m``. In addition the straight ray from the robot
   to the candidate crosses no known-occupied cell (``require_line_of_sight``; unknown cells
   may be crossed) so the direction itself "leads to" the cell rather than to a room behind a
   wall.
3. **Continuous movement.** Candidates lie near the segment's centre direction θ_i (angular
   offsets within ``±angle_tolerance_rad``, default half a segment) at ranges up to the
   continuous-movement distance ``d* = clip(v_max_mps · decision_latency_s, min_distance_m,
   max_distance_m)`` (the robot keeps moving through the next reasoning cycle). Among the valid
   candidates of a direction the one minimising
   ``(d* - r) / d* + angle_weight · |δ| / angle_tolerance_rad`` is taken: as far as possible up to
   d* (the farthest reachable point when the known map ends earlier), as central as possible.
4. **All blocked.** When no ranked direction has a candidate the result has ``found = False``
   and ``reason = NO_TARGET`` (or ``NO_DIRECTIONS`` when the ranked list is empty), with the
   target set to the robot's position and no NaN.

Sampling. Each direction is sampled on ``n_angular`` rays (offsets evenly spread over
``[-tol, +tol]``, the centre ray first when ``n_angular`` is odd) and ``n_radial`` ranges
``r_k = d* · k / n_radial`` (k = 1..n_radial); ranges below ``min_distance_m`` are only used for
the line-of-sight test. Choose ``n_radial`` so the range step ``d* / n_radial`` is at most the
grid resolution, or thin walls may be missed by the line-of-sight test.

Grids. ``known`` holds int8 codes {-1 unknown, 0 free, 1 occupied}, indexed ``[ix, iy]``, cell
centre ``origin_xy_m + (index + 0.5) · resolution_m``. ``clearance`` holds float32 metres with
its own placement (e.g. the ESDF window: ``Grid2D(window.distance_m, window.origin_xy_m,
spec.resolution_m)``); cells outside either raster are not candidates.

``select_local_target_kernel`` is pure and jittable; ``select_local_target`` is its jitted entry
and ``LocalTargetPlanner`` a thin shell that validates inputs, runs ``select_local_target`` (or a
replacement with its signature such as an export bundle's ``select_local_target``) and returns
Python values.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from get_jax.mapping.grid2d import FREE, OCCUPIED, Grid2D, in_bounds, world_to_cell
from get_jax.pytree import pytree_dataclass, spec_dataclass

OK = 0  # a target was found
NO_TARGET = 1  # every ranked direction is blocked
NO_DIRECTIONS = 2  # the ranked list holds no valid segment index
REASONS = {
    OK: "ok",
    NO_TARGET: "all ranked directions blocked",
    NO_DIRECTIONS: "no ranked directions",
}


@spec_dataclass
class LocalTargetSpec:
    """Static sampling of the candidates."""

    n_angular: int = 9  # rays per direction over [-tol, +tol] (odd: the centre ray is exact)
    n_radial: int = 64  # ranges per ray, r_k = d* k / n_radial, k = 1..n_radial
    require_line_of_sight: bool = True  # the ray robot -> candidate crosses no occupied cell

    def __post_init__(self) -> None:
        if self.n_angular < 1 or self.n_radial < 1:
            raise ValueError(f"n_angular and n_radial must be >= 1, got {self}")


@pytree_dataclass
class LocalTargetParams:
    """Distances and tolerances (sweepable)."""

    robot_radius_m: Any = 0.4  # () float32, required clearance of the target cell, m
    v_max_mps: Any = 1.0  # () float32, cruise speed, m/s
    decision_latency_s: Any = 6.0  # () float32, expected time of one reasoning cycle, s
    min_distance_m: Any = 1.0  # () float32, nearest acceptable target range, m
    max_distance_m: Any = 8.0  # () float32, farthest target range, m
    angle_tolerance_rad: Any = 0.2856  # () float32, max |offset| from θ_i (pi/11: half a segment)
    angle_weight: Any = 1.0  # () float32, weight of the angular offset in the choice


@pytree_dataclass
class LocalTarget:
    """Result of one selection (arrays; see ``LocalTargetPlanner`` for Python values)."""

    found: jax.Array  # () bool
    reason: jax.Array  # () int32, OK / NO_TARGET / NO_DIRECTIONS
    target_xy_m: jax.Array  # (2,) float32, world; the robot's position when not found
    rank: jax.Array  # () int32, position in the ranked list of the chosen direction (-1: none)
    segment: jax.Array  # () int32, chosen segment index i (-1: none)
    distance_m: jax.Array  # () float32, range of the target from the robot (0 when not found)
    angle_offset_rad: jax.Array  # () float32, target bearing minus θ_i
    direction_ok: jax.Array  # (N,) bool, per rank position: the direction has a candidate


def continuous_movement_distance(params: LocalTargetParams) -> jax.Array:
    """d* = clip(v_max · latency, min_distance_m, max_distance_m), m."""
    d = jnp.asarray(params.v_max_mps, jnp.float32) * params.decision_latency_s
    return jnp.clip(d, params.min_distance_m, params.max_distance_m)


def _angular_offsets(spec: LocalTargetSpec) -> np.ndarray:
    """(n_angular,) fractions of the tolerance in [-1, 1], ordered centre first."""
    if spec.n_angular == 1:
        return np.zeros(1, np.float32)
    f = np.linspace(-1.0, 1.0, spec.n_angular, dtype=np.float32)
    return f[np.argsort(np.abs(f), kind="stable")]


def _lookup(grid: Grid2D, points: jax.Array, fill: Any) -> tuple[jax.Array, jax.Array]:
    cells = world_to_cell(grid, points)
    inside = in_bounds(grid, cells)
    nx, ny = grid.values.shape[:2]
    ix = jnp.clip(cells[..., 0], 0, nx - 1)
    iy = jnp.clip(cells[..., 1], 0, ny - 1)
    return jnp.where(inside, grid.values[ix, iy], fill), inside


def select_local_target_kernel(
    spec: LocalTargetSpec,
    params: LocalTargetParams,
    ranked: jax.Array,
    theta_world_rad: jax.Array,
    pose_xy_yaw: jax.Array,
    known: Grid2D,
    clearance: Grid2D,
) -> LocalTarget:
    """Apply the local-target rules (module docstring).

    Args:
      ranked: (N,) int, segment indices best first (D*); entries < 0 or >= N are ignored.
      theta_world_rad: (N,) float, world yaw θ_i of each segment's centre, indexed by segment
        (``perception.panorama.segment_directions_world``).
      pose_xy_yaw: (3,) robot pose (x_m, y_m, yaw_rad), world.
      known: Grid2D of int8 codes {-1, 0, 1}. clearance: Grid2D of float distances, m.
    """
    ranked = jnp.asarray(ranked, jnp.int32)
    theta = jnp.asarray(theta_world_rad, jnp.float32)
    n = theta.shape[0]
    pose = jnp.asarray(pose_xy_yaw, jnp.float32)
    seg_ok = (ranked >= 0) & (ranked < n)
    seg = jnp.clip(ranked, 0, n - 1)
    tol = jnp.asarray(params.angle_tolerance_rad, jnp.float32)
    d_star = continuous_movement_distance(params)
    frac = jnp.asarray(_angular_offsets(spec))
    offsets = frac * tol  # (A,)
    radii = d_star * jnp.arange(1, spec.n_radial + 1, dtype=jnp.float32) / spec.n_radial  # (R,)
    bearing = theta[seg][:, None] + offsets[None, :]  # (N, A)
    unit = jnp.stack([jnp.cos(bearing), jnp.sin(bearing)], -1)  # (N, A, 2)
    pts = pose[:2] + unit[:, :, None, :] * radii[None, None, :, None]  # (N, A, R, 2)

    codes, inside = _lookup(known, pts, OCCUPIED)
    clear, inside_c = _lookup(clearance, pts, -jnp.inf)
    ok = inside & inside_c & (codes == FREE) & (clear > params.robot_radius_m)
    ok &= radii >= params.min_distance_m
    if spec.require_line_of_sight:
        occ = inside & (codes == OCCUPIED)
        blocked = jnp.cumsum(occ.astype(jnp.int32), axis=-1) > 0
        ok &= ~blocked
    ok &= seg_ok[:, None, None]

    cost = (d_star - radii)[None, None, :] / d_star + params.angle_weight * jnp.abs(frac)[
        None, :, None
    ]
    cost = jnp.where(ok, cost, jnp.inf)  # (N, A, R)
    flat = cost.reshape(n, -1)
    direction_ok = jnp.any(ok.reshape(n, -1), axis=-1)
    rank = jnp.argmax(direction_ok)
    found = direction_ok[rank]
    best = jnp.argmin(flat[rank])
    ia, ir = best // spec.n_radial, best % spec.n_radial
    target = jnp.where(found, pts[rank, ia, ir], pose[:2])
    reason = jnp.where(found, OK, jnp.where(jnp.any(seg_ok), NO_TARGET, NO_DIRECTIONS))
    return LocalTarget(
        found=found,
        reason=reason.astype(jnp.int32),
        target_xy_m=target,
        rank=jnp.where(found, rank, -1).astype(jnp.int32),
        segment=jnp.where(found, seg[rank], -1).astype(jnp.int32),
        distance_m=jnp.where(found, radii[ir], 0.0),
        angle_offset_rad=jnp.where(found, offsets[ia], 0.0),
        direction_ok=direction_ok,
    )


select_local_target = jax.jit(select_local_target_kernel, static_argnums=0)


@dataclasses.dataclass(frozen=True)
class LocalTargetChoice:
    """Python view of a ``LocalTarget``."""

    found: bool
    reason: str  # "ok", "all ranked directions blocked", "no ranked directions"
    target_xy_m: np.ndarray  # (2,) float64, world
    rank: int  # position in the ranked list (-1: none)
    segment: int  # segment index (-1: none)
    distance_m: float
    angle_offset_rad: float
    direction_ok: np.ndarray  # (N,) bool per rank position


class LocalTargetPlanner:
    """Shell: validates inputs, calls the jitted kernel, returns a ``LocalTargetChoice``.

    ``kernel`` replaces the jitted :data:`select_local_target` (same signature, e.g. a bundle's
    exported ``select_local_target``); None: the in-process one."""

    def __init__(
        self,
        spec: LocalTargetSpec,
        params: LocalTargetParams,
        kernel: Callable[..., LocalTarget] | None = None,
    ):
        self.spec = spec
        self.params = params
        self._select = select_local_target if kernel is None else kernel

    @classmethod
    def from_config(
        cls, cfg: Any, kernel: Callable[..., LocalTarget] | None = None
    ) -> LocalTargetPlanner:
        """From the ``local_target`` node of ``configs/planner/*.yaml`` (``spec`` / ``params``)."""
        spec = LocalTargetSpec(**dict(cfg["spec"]))
        params = LocalTargetParams(**{k: float(v) for k, v in dict(cfg["params"]).items()})
        return cls(spec, params, kernel)

    def select(
        self,
        ranked: np.ndarray,
        theta_world_rad: np.ndarray,
        pose_xy_yaw: np.ndarray,
        known: Grid2D,
        clearance: Grid2D,
    ) -> LocalTargetChoice:
        ranked = np.asarray(ranked)
        theta = np.asarray(theta_world_rad, np.float32)
        pose = np.asarray(pose_xy_yaw, np.float32)
        if ranked.ndim != 1 or not np.issubdtype(ranked.dtype, np.integer):
            raise ValueError(
                f"ranked must be a 1-D integer array, got {ranked.shape} {ranked.dtype}"
            )
        if theta.shape != ranked.shape or not np.all(np.isfinite(theta)):
            raise ValueError(
                f"theta_world_rad must be finite with the shape of ranked {ranked.shape}, "
                f"got {theta.shape}"
            )
        if pose.shape != (3,) or not np.all(np.isfinite(pose)):
            raise ValueError(f"pose_xy_yaw must be a finite (3,) (x, y, yaw), got {pose!r}")
        if np.ndim(known.values) != 2 or np.ndim(clearance.values) != 2:
            raise ValueError("known and clearance must be 2-D Grid2D rasters")
        r = jax.device_get(
            self._select(self.spec, self.params, ranked, theta, pose, known, clearance)
        )
        return LocalTargetChoice(
            found=bool(r.found),
            reason=REASONS[int(r.reason)],
            target_xy_m=np.asarray(r.target_xy_m, np.float64),
            rank=int(r.rank),
            segment=int(r.segment),
            distance_m=float(r.distance_m),
            angle_offset_rad=float(r.angle_offset_rad),
            direction_ok=np.asarray(r.direction_ok),
        )
