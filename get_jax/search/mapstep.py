"""One map step per scan: ``map_step(spec, params, state, scan) -> (state, info)`` (DESIGN §4.9).

The whole per-scan map update of the map stack as one pure function over a :class:`MapState`
pytree, jitted once by its caller (:func:`make_map_step`): the map stack
(``search.mapstack.MapStack.integrate``), and through it the simulator's episodes, the robot
runtime's mapping thread and the bundle, all run this one step.

What one step does, in this order (the order of the chain of separately jitted kernels it
replaces, which ``tests/search/test_mapstep.py`` keeps as its reference, bit for bit):

1. label the padded LiDAR points through the panorama's semantic mask
   (``perception.panorama.label_points_kernel``);
2. the scan's per-segment inputs against the maps *before* this scan: the class histogram of
   the mask, the nearest obstacle d_i, S_cover / S_overlap on the roadmap's explored raster and
   the segments' world directions (``dout.segment_inputs``);
3. integrate the labelled rays into the octomap (``mapping.octomap.insert_rays_kernel``; a
   refused scan leaves the map as it was and sets ``octomap.error``); the labels are put on the
   host-prepared rays inside the step (``octomap.with_labels``), so no labels go back to the host;
4. project the robot's height band over the local window (``octomap_query.obstacle_map``) and
   write it into the global 2-D grid (each global cell: occupied if any window cell is, else
   free if any is, else what the grid knew before);
5. roadmap update on the local window with candidates drawn from the state's PRNG key;
6. rebuild the ESDF window when ``esdf.needs_rebuild`` says so (or ``scan.force_esdf``).

Only the float64 ray set-up that OctoMap-exactness needs stays on the host
(``octomap.prepare_scan``: IEEE float64 without FMA contraction, a sort); the caller passes its
result in :class:`ScanInput`. Float64 is needed only inside the octomap kernel: the step is
traced under ``jax.enable_x64(True)`` (:func:`make_map_step` does it) and every other stage is
traced with x64 off, so its dtypes are those of the separate kernels.

``scan.rays = None`` skips step 3 (a scan the stride skips, or an empty scan). A separate
:func:`esdf_refresh` re-projects the window and force-rebuilds the ESDF (a blocked robot).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from get_jax.dout import segment_inputs
from get_jax.mapping import esdf as esdf_mod
from get_jax.mapping import octomap as om
from get_jax.mapping import octomap_query as oq
from get_jax.mapping import roadmap as rm
from get_jax.mapping.grid2d import FREE, OCCUPIED, UNKNOWN, Grid2D
from get_jax.perception import panorama as pano
from get_jax.pytree import pytree_dataclass, spec_dataclass

INFO_KEYS = (
    "class_histogram",
    "cover_area_m2",
    "esdf_rebuilt",
    "explored_fraction",
    "n_new_blocks",
    "n_pruned_blocks",
    "n_touched_blocks",
    "obstacle_distance_m",
    "octomap_error",
    "octomap_integrated",
    "overlap_area_m2",
    "segment_yaw_rad",
)  # map_step's info keys (sorted: the order of its leaves)

__all__ = [
    "INFO_KEYS",
    "MapState",
    "MapStepParams",
    "MapStepSpec",
    "ScanInput",
    "esdf_refresh",
    "explored_fraction",
    "make_map_step",
    "map_step",
    "step_params",
]


@spec_dataclass
class MapStepSpec:
    """Static layout of one map step (shapes, band, window)."""

    octomap: om.OctoMapSpec
    pano: pano.PanoramaSpec
    roadmap: rm.RoadmapSpec
    esdf: esdf_mod.EsdfSpec
    band_m: tuple[float, float]  # robot height band of the obstacle projection (world z)
    local_shape: tuple[int, int]  # local window cells (octomap lattice)
    factor: int  # global grid cell = factor x factor local cells
    n_classes: int  # K
    n_candidates: int  # roadmap free-space candidates per scan


@pytree_dataclass
class MapStepParams:
    """Numbers of the step's kernels (each leaf a NumPy scalar of fixed dtype, see
    :func:`step_params`, so jit sees the same avals every call)."""

    octomap: om.OctoMapParams  # float64 / int32 leaves (the kernel runs in float64)
    pano: pano.PanoramaParams  # float32 leaves
    roadmap: rm.RoadmapParams  # float32 leaves
    esdf: esdf_mod.EsdfParams  # float32 leaves
    band_z_m: jax.Array  # (2,) float32, height band of d_i


@pytree_dataclass
class MapState:
    """Every map of one robot (device arrays)."""

    octomap: om.OctoMapState
    roadmap: rm.RoadmapState  # graph and the explored raster (the explored area)
    key: jax.Array  # (2,) uint32, PRNG key of the roadmap's candidates
    esdf: esdf_mod.EsdfWindow
    global_grid: jax.Array  # (GX, GY) int8 {-1 unknown, 0 free, 1 occupied}
    local_values: jax.Array  # (X, Y) int8, the last local obstacle window
    local_origin_xy_m: jax.Array  # (2,) float32, its corner


@pytree_dataclass
class ScanInput:
    """One scan as the step takes it (host-prepared, device-ready)."""

    rays: om.PreparedRays | None  # octomap rays (None: no octomap update this scan)
    order: jax.Array | None  # (B,) int32 point of each ray (-1 padding), see prepare_scan
    points: jax.Array  # (P, 3) float32 padded world points
    valid: jax.Array  # (P,) bool
    mask: jax.Array  # (H, W) int32 panorama class ids
    T_world_camera: jax.Array  # (4, 4) float32
    position_m: jax.Array  # (3,) float32 robot base
    yaw_rad: jax.Array  # () float32
    local_center_xy_m: jax.Array  # (2,) float32, centre handed to obstacle_map
    global_cell0: jax.Array  # (2,) int32, global cell of the local window's corner
    force_esdf: jax.Array  # () bool


def _leaves_as(tree: Any, float_dtype: Any) -> Any:
    def conv(x: Any) -> Any:
        if isinstance(x, bool | np.bool_):
            return np.bool_(x)
        if isinstance(x, int | np.integer):
            return np.int32(x)
        return np.asarray(x, float_dtype)[()] if np.ndim(x) == 0 else np.asarray(x, float_dtype)

    return jax.tree.map(conv, tree)


def step_params(
    octomap_params: om.OctoMapParams,
    pano_params: pano.PanoramaParams,
    roadmap_params: rm.RoadmapParams,
    esdf_params: esdf_mod.EsdfParams,
    band_z_m: Any,
) -> MapStepParams:
    """The step's params with fixed leaf dtypes (octomap float64, the rest float32)."""
    return MapStepParams(
        octomap=om._params_f64(octomap_params),
        pano=_leaves_as(pano_params, np.float32),
        roadmap=_leaves_as(roadmap_params, np.float32),
        esdf=_leaves_as(esdf_params, np.float32),
        band_z_m=np.asarray(band_z_m, np.float32),
    )


def _write_global(spec: MapStepSpec, grid: jax.Array, local: jax.Array, cell0: jax.Array):
    """The local window's coarse cells written into the global grid (unknown keeps the grid)."""
    f = spec.factor
    if f > 1:
        sx, sy = local.shape[0] // f, local.shape[1] // f
        v = local[: sx * f, : sy * f].reshape(sx, f, sy, f)
        occ = (v == OCCUPIED).any(axis=(1, 3))
        fre = (v == FREE).any(axis=(1, 3))
        coarse = jnp.where(occ, OCCUPIED, jnp.where(fre, FREE, UNKNOWN)).astype(jnp.int8)
    else:
        coarse = local
    gx, gy = grid.shape
    ix = cell0[0] + jnp.arange(coarse.shape[0], dtype=jnp.int32)
    iy = cell0[1] + jnp.arange(coarse.shape[1], dtype=jnp.int32)
    okx, oky = (ix >= 0) & (ix < gx), (iy >= 0) & (iy < gy)
    dst = grid[jnp.clip(ix, 0, gx - 1)][:, jnp.clip(iy, 0, gy - 1)]
    new = jnp.where(coarse == UNKNOWN, dst, coarse)
    # out-of-grid rows/columns go to an index past the end (dropped, never wrapped)
    wx, wy = jnp.where(okx, ix, gx), jnp.where(oky, iy, gy)
    return grid.at[wx[:, None], wy[None, :]].set(new, mode="drop")


def _project(spec: MapStepSpec, params: MapStepParams, state: MapState, scan: ScanInput):
    g = oq.obstacle_map(
        spec.octomap, params.octomap, state.octomap, spec.band_m, scan.local_center_xy_m,
        spec.local_shape,
    )  # fmt: skip
    grid = _write_global(spec, state.global_grid, g.values, scan.global_cell0)
    return Grid2D(g.values, g.origin_xy_m, spec.octomap.resolution_m), grid


def map_step(
    spec: MapStepSpec, params: MapStepParams, state: MapState, scan: ScanInput
) -> tuple[MapState, dict[str, Any]]:
    """One scan through every map (module docstring). Pure; trace under ``enable_x64(True)``.

    Returns ``(new_state, info)``; info holds (device arrays) ``class_histogram`` (N, K),
    ``obstacle_distance_m``, ``cover_area_m2``, ``overlap_area_m2``, ``segment_yaw_rad`` (N,)
    each, ``octomap_error`` () int32 (0: integrated or skipped), ``octomap_integrated`` ()
    bool, ``esdf_rebuilt`` () bool, ``explored_fraction`` () float32 and the octomap kernel's
    counts ``n_touched_blocks``, ``n_new_blocks``, ``n_pruned_blocks``.
    """
    with jax.enable_x64(False):
        ps, pp = spec.pano, params.pano
        labels = pano.label_points_kernel(ps, scan.T_world_camera, scan.points, scan.valid,
                                          scan.mask, pp)  # fmt: skip
        hist = pano.segment_class_histogram_kernel(ps, scan.mask, spec.n_classes)
        d_i = pano.segment_obstacle_distance_kernel(
            ps, pp, scan.position_m[:2], scan.yaw_rad, scan.points, scan.valid, params.band_z_m
        )
        ranges = segment_inputs.scan_free_ranges(
            spec.roadmap, params.roadmap, scan.position_m, scan.points, scan.valid
        )
        cover, overlap = segment_inputs.segment_areas_kernel(
            spec.roadmap, ps, state.roadmap.explored, state.roadmap.explored_origin_xy_m,
            ranges, scan.position_m[:2], scan.yaw_rad,
        )  # fmt: skip
        theta = pano.segment_directions_world(ps, scan.yaw_rad)
    zero = jnp.zeros((), jnp.int32)
    if scan.rays is not None:
        rays = om.with_labels(scan.rays, scan.order, labels)
        octo, aux = om.insert_rays_kernel(spec.octomap, params.octomap, state.octomap, rays)
        err = octo.error
    else:
        octo, aux = state.octomap, {k: zero for k in ("n_touched_blocks", "n_new_blocks",
                                                       "n_pruned_blocks")}  # fmt: skip
        err = zero
    with jax.enable_x64(False):
        state = dataclasses.replace(state, octomap=octo)
        local, grid = _project(spec, params, state, scan)
        robot = scan.position_m[:2]
        key, sub = jax.random.split(state.key)
        cand, ok = rm.sample_free_candidates(
            spec.roadmap, params.roadmap, local, robot, sub, spec.n_candidates
        )
        road = rm.update_roadmap_kernel(
            spec.roadmap, params.roadmap, state.roadmap, local, robot, cand, ok
        )
        rebuild = esdf_mod.needs_rebuild(params.esdf, state.esdf, robot, scan.force_esdf)
        window = lax.cond(
            rebuild,
            lambda: esdf_mod.build_esdf(spec.esdf, params.esdf, local, robot),
            lambda: state.esdf,
        )
        known_free = grid == FREE
        frac = rm.explored_fraction(road, known_free)
    new_state = MapState(
        octomap=octo,
        roadmap=road,
        key=key,
        esdf=window,
        global_grid=grid,
        local_values=local.values,
        local_origin_xy_m=local.origin_xy_m,
    )
    info = {
        "class_histogram": hist,
        "obstacle_distance_m": d_i,
        "cover_area_m2": cover,
        "overlap_area_m2": overlap,
        "segment_yaw_rad": theta,
        "octomap_error": err,
        "octomap_integrated": (err == 0) & (scan.rays is not None),
        "esdf_rebuilt": rebuild,
        "explored_fraction": frac,
        **aux,
    }
    return new_state, info


def esdf_refresh(
    spec: MapStepSpec, params: MapStepParams, state: MapState, scan: ScanInput
) -> MapState:
    """Re-project the local window (written into the global grid) and force-rebuild the ESDF
    around ``scan.position_m`` (a blocked robot: dynamic obstacles enter at once). Only the
    pose and window fields of ``scan`` are read; the returned state's octomap, roadmap and key
    are those passed in (the caller keeps its own)."""
    local, grid = _project(spec, params, state, scan)
    window = esdf_mod.build_esdf(spec.esdf, params.esdf, local, scan.position_m[:2])
    return dataclasses.replace(
        state, esdf=window, global_grid=grid, local_values=local.values,
        local_origin_xy_m=local.origin_xy_m,
    )  # fmt: skip


def explored_fraction(state: MapState) -> jax.Array:
    """() float32 explored share of the known-free global cells (on the device)."""
    return rm.explored_fraction(state.roadmap, state.global_grid == FREE)


def make_map_step(spec: MapStepSpec, donate: bool = True):
    """``step(params, state, scan) -> (state, info)``: :func:`map_step` jitted once, traced
    and run under ``enable_x64(True)``. With ``donate`` the state's buffers are donated (the
    octomap pool is not copied per scan): do not reuse the state passed in."""
    jitted = jax.jit(map_step, static_argnums=0, donate_argnums=(2,) if donate else ())

    def step(params: MapStepParams, state: MapState, scan: ScanInput):
        with jax.enable_x64(True):
            return jitted(spec, params, state, scan)

    step.jitted = jitted  # type: ignore[attr-defined]
    return step
