"""The per-segment inputs of a decision, built from the sensors and maps (decision side).

The one place that turns a scan, the panorama's segments and the maps into the
:class:`~get_jax.dout.advisory.AdvisoryInputs` of the Evaluator's table (DESIGN §3): the map
stack calls :func:`scan_inputs` once per scan (before the roadmap learns from it), the reasoning
search adds the previous heading (:func:`previous_heading`, :func:`heading_of`) and the decision
loop the Proposer's order. The mapping layer knows nothing of segments: the roadmap exposes its
explored raster as plain arrays (``RoadmapState.explored``, ``explored_origin_xy_m``) and keeps
the raster's and the scan's settings in its config group (``RoadmapSpec.area_window_cells``,
``azimuth_bins``, ``explored_resolution_m``; ``RoadmapParams.min_range_m``, ``max_range_m``,
``band_z_min_m``, ``band_z_max_m``), which the kernels here read.

- **Scan coverage** (:func:`scan_free_ranges`): per world-azimuth bin (``spec.azimuth_bins``
  bins of ``2 pi / B`` starting at azimuth -pi) the free horizontal range of the current scan:
  the nearest return in the robot's height band ``[band_z_min_m, band_z_max_m]`` (relative to
  the base z), else the farthest return of any height, capped at ``params.max_range_m``; 0 where
  the bin got no return. Returns nearer than ``params.min_range_m`` (the robot itself) and
  non-finite or masked points are ignored; an empty scan covers nothing.
- **Per-segment areas** (:func:`segment_areas_kernel`, paper "Repeated Exploration Criteria"):
  over a square window of ``spec.area_window_cells`` explored cells centred (to the cell) on the
  robot, a cell is covered when its centre's distance to the robot is below its bin's free range;
  S_cover_i / S_overlap_i (m²) are the covered / covered-and-explored cell areas whose centre's
  azimuth relative to the heading falls in segment i (``panorama.segment_of_azimuth``). Call it
  *before* this scan's roadmap update so that S_overlap is "explored before this scan";
  C_r,i = S_overlap_i / S_cover_i (``advisory.repeat_ratio``, 0 where S_cover_i = 0).
- **The scan's inputs** (:func:`scan_inputs`): d_i (``panorama.segment_obstacle_distance``),
  S_cover, S_overlap and theta_i (``panorama.segment_directions_world``) as host NumPy.
- **The previous heading** theta_(t-1): the direction the previous decision set off in, the
  current yaw before the first decision (then C_d favours going straight on).

Bad input: a non-finite pose gives zero areas in the kernel (the shell raises ``ValueError``);
non-finite or masked points are dropped; wrong shapes raise ``ValueError``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from get_jax.dout.advisory import AdvisoryInputs
from get_jax.mapping.roadmap import Roadmap, RoadmapParams, RoadmapSpec
from get_jax.perception import panorama

_PI = float(np.pi)


def _azimuth_bin(spec: RoadmapSpec, az: jax.Array) -> jax.Array:
    b = jnp.floor((az + _PI) * (spec.azimuth_bins / (2 * _PI))).astype(jnp.int32)
    return jnp.clip(b, 0, spec.azimuth_bins - 1)


def scan_free_ranges(
    spec: RoadmapSpec,
    params: RoadmapParams,
    robot_xyz_m: jax.Array,
    points_world: jax.Array,
    valid: jax.Array | None = None,
) -> jax.Array:
    """(B,) float32 free horizontal range (m) per world-azimuth bin of one scan (module doc).

    ``robot_xyz_m``: (3,) base position; ``points_world``: (P, 3), P >= 0; ``valid``: (P,) mask.
    """
    points_world = jnp.asarray(points_world, jnp.float32)
    if points_world.ndim != 2 or points_world.shape[-1] != 3:
        raise ValueError(f"points_world must have shape (P, 3), got {points_world.shape}")
    robot = jnp.asarray(robot_xyz_m, jnp.float32)
    if robot.shape != (3,):
        raise ValueError(f"robot_xyz_m must have shape (3,), got {robot.shape}")
    if valid is not None and jnp.shape(valid) != points_world.shape[:1]:
        raise ValueError(f"valid must have shape ({points_world.shape[0]},)")
    d = points_world - robot
    r = jnp.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])
    ok = jnp.all(jnp.isfinite(d), -1) & (r >= params.min_range_m)
    if valid is not None:
        ok = ok & jnp.asarray(valid, bool)
    band = (d[:, 2] >= params.band_z_min_m) & (d[:, 2] <= params.band_z_max_m)
    b = _azimuth_bin(spec, panorama.atan2(d[:, 1], d[:, 0]))
    b = jnp.where(ok, b, spec.azimuth_bins)
    r = jnp.minimum(jnp.where(ok, r, 0.0), params.max_range_m)
    farthest = jnp.zeros(spec.azimuth_bins, jnp.float32).at[b].max(r, mode="drop")
    nearest_obstacle = (
        jnp.full(spec.azimuth_bins, jnp.inf, jnp.float32)
        .at[jnp.where(band, b, spec.azimuth_bins)]
        .min(r, mode="drop")
    )
    return jnp.minimum(farthest, nearest_obstacle)


def area_window_origin_cells(
    spec: RoadmapSpec, explored_origin_xy_m: jax.Array, robot_xy_m: jax.Array
) -> jax.Array:
    """(2,) int32 explored-raster index of the area window's cell (0, 0)."""
    c = jnp.floor((robot_xy_m - explored_origin_xy_m) / spec.explored_resolution_m)
    return c.astype(jnp.int32) - spec.area_window_cells // 2


def segment_areas_kernel(
    spec: RoadmapSpec,
    pano_spec: panorama.PanoramaSpec,
    explored: jax.Array,
    explored_origin_xy_m: jax.Array,
    free_range_m: jax.Array,
    robot_xy_m: jax.Array,
    yaw_rad: jax.Array,
) -> tuple[jax.Array, jax.Array]:
    """Per-segment (S_cover, S_overlap), each (N,) float32 m² (paper: C_r,i inputs).

    ``explored``: (X, Y) bool, the roadmap's explored raster (``spec.explored_size_cells`` at
    ``spec.explored_resolution_m``, cell (0, 0)'s corner at ``explored_origin_xy_m`` (2,));
    ``free_range_m``: (B,) from :func:`scan_free_ranges`; ``robot_xy_m`` (2,), ``yaw_rad`` ().
    A non-finite pose gives zeros.
    """
    free_range_m = jnp.asarray(free_range_m, jnp.float32)
    if free_range_m.shape != (spec.azimuth_bins,):
        raise ValueError(f"free_range_m must have shape ({spec.azimuth_bins},)")
    gx, gy = spec.explored_size_cells
    if tuple(np.shape(explored)) != (gx, gy):
        raise ValueError(f"explored must have shape {(gx, gy)}, got {np.shape(explored)}")
    origin = jnp.asarray(explored_origin_xy_m, jnp.float32)
    robot = jnp.asarray(robot_xy_m, jnp.float32)
    yaw = jnp.asarray(yaw_rad, jnp.float32)
    finite = jnp.all(jnp.isfinite(robot)) & jnp.isfinite(yaw)
    robot = jnp.where(finite, robot, origin)
    yaw = jnp.where(finite, yaw, 0.0)
    res = spec.explored_resolution_m
    w = spec.area_window_cells
    c0 = area_window_origin_cells(spec, origin, robot)
    ix = c0[0] + jnp.arange(w, dtype=jnp.int32)
    iy = c0[1] + jnp.arange(w, dtype=jnp.int32)
    cx = origin[0] + (ix.astype(jnp.float32) + 0.5) * res - robot[0]
    cy = origin[1] + (iy.astype(jnp.float32) + 0.5) * res - robot[1]
    dx = jnp.broadcast_to(cx[:, None], (w, w))
    dy = jnp.broadcast_to(cy[None, :], (w, w))
    rho = jnp.sqrt(dx * dx + dy * dy)
    az = panorama.atan2(dy, dx)
    covered = (rho < free_range_m[_azimuth_bin(spec, az)]) & finite
    inx = (ix >= 0) & (ix < gx)
    iny = (iy >= 0) & (iy < gy)
    ex = jnp.asarray(explored, bool)[jnp.clip(ix, 0, gx - 1)][:, jnp.clip(iy, 0, gy - 1)]
    ex = ex & inx[:, None] & iny[None, :]
    seg = panorama.segment_of_azimuth(pano_spec, az - yaw)
    n = pano_spec.n_segments
    # one scatter-add over codes 2 seg + explored (measured: 8x faster than a one-hot sum)
    code = jnp.where(covered & (seg >= 0), 2 * seg + ex.astype(jnp.int32), 2 * n)
    counts = jnp.zeros(2 * n + 1, jnp.int32).at[code.ravel()].add(1)[: 2 * n].reshape(n, 2)
    cell_area = jnp.float32(res * res)
    cov = (counts[:, 0] + counts[:, 1]).astype(jnp.float32)
    ovl = counts[:, 1].astype(jnp.float32)
    return cov * cell_area, ovl * cell_area


scan_free_ranges_jit = jax.jit(scan_free_ranges, static_argnums=0)
segment_areas_jit = jax.jit(segment_areas_kernel, static_argnums=(0, 1))


def segment_areas(
    roadmap: Roadmap,
    pano_spec: panorama.PanoramaSpec,
    robot_xyz_m: Any,
    yaw_rad: float,
    points_world: Any,
    valid: Any = None,
) -> tuple[jax.Array, jax.Array]:
    """(S_cover, S_overlap) (N,) m² of this scan against ``roadmap``'s explored raster before
    it (the map stack's replaceable ``segment_areas`` kernel; a bundle's has this signature)."""
    robot = np.asarray(robot_xyz_m, np.float64)
    if robot.shape != (3,) or not np.all(np.isfinite(robot)) or not np.isfinite(yaw_rad):
        raise ValueError(f"robot pose must be a finite (3,) and yaw, got {robot}, {yaw_rad}")
    pts = jnp.asarray(points_world, jnp.float32).reshape(-1, 3)
    ranges = scan_free_ranges_jit(
        roadmap.spec,
        roadmap.params,
        jnp.asarray(robot, jnp.float32),
        pts,
        None if valid is None else jnp.asarray(valid, bool),
    )
    return segment_areas_jit(
        roadmap.spec,
        pano_spec,
        roadmap.state.explored,
        roadmap.state.explored_origin_xy_m,
        ranges,
        jnp.asarray(robot[:2], jnp.float32),
        jnp.float32(yaw_rad),
    )


def scan_inputs(
    pano_spec: panorama.PanoramaSpec,
    pano_params: Any,
    roadmap: Roadmap,
    position_m: np.ndarray,
    yaw_rad: float,
    points_world: Any,
    valid: Any,
    band_z_m: Any,
    obstacle_distance: Callable[..., Any] = panorama.segment_obstacle_distance,
    areas: Callable[..., Any] = segment_areas,
) -> AdvisoryInputs:
    """The map-side advisory inputs of one scan (host NumPy float32, (N,) each): d_i, S_cover,
    S_overlap (against the roadmap before this scan) and theta_i (world frame).

    ``position_m`` (3,) and ``yaw_rad``: the robot's pose; ``points_world`` (P, 3) with ``valid``
    (P,) padded to a bucket; ``band_z_m`` (2,) the height band of d_i. ``obstacle_distance`` and
    ``areas`` are replaceable (the map stack passes a bundle's exported kernels)."""
    pos = np.asarray(position_m, np.float64)
    d_i = obstacle_distance(
        pano_spec,
        pano_params,
        jnp.asarray(pos[:2], jnp.float32),
        jnp.float32(yaw_rad),
        points_world,
        valid,
        jnp.asarray(band_z_m),
    )
    cover, overlap = areas(roadmap, pano_spec, pos, yaw_rad, points_world, valid)
    theta = panorama.segment_directions_world(pano_spec, jnp.float32(yaw_rad))
    d_i, cover, overlap, theta = jax.device_get((d_i, cover, overlap, theta))
    return AdvisoryInputs.of(
        obstacle_distance_m=np.asarray(d_i, np.float32),
        cover_area_m2=np.asarray(cover, np.float32),
        overlap_area_m2=np.asarray(overlap, np.float32),
        segment_yaw_rad=np.asarray(theta, np.float32),
    )


def previous_heading(last_heading_rad: float | None, yaw_rad: float) -> float:
    """theta_(t-1) for this decision: the heading the previous decision set off in, or the
    current yaw before the first decision (then C_d favours going straight on)."""
    return float(yaw_rad if last_heading_rad is None else last_heading_rad)


def heading_of(segment_yaw_rad: np.ndarray, segment: int, angle_offset_rad: float = 0.0) -> float:
    """The heading a decision sets off in: segment ``segment``'s centre direction plus the local
    target's offset from it, wrapped to (-pi, pi] (the next decision's theta_(t-1))."""
    th = float(segment_yaw_rad[segment]) + float(angle_offset_rad)
    return math.atan2(math.sin(th), math.cos(th))
