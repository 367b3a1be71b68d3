"""Sparse roadmap of traversed free space and the explored-area raster.

Paper, "Repeated Exploration Criteria" (after FAEL, Huang et al. 2023): a sparse roadmap is built
over the obstacle-free space the robot has traversed; the area it encloses estimates the explored
region, and each direction segment D_i is penalised by ``C_r,i = S_overlap / S_cover`` with
``S_cover`` the LiDAR-covered free area in sector i of the current scan and ``S_overlap`` its part
already explored before that scan.

Pieces (all kernels pure; jitted entries at the bottom):

- **Roadmap** (``RoadmapState``): fixed-capacity nodes (``spec.max_nodes``) and undirected edges
  (``spec.max_edges``) with valid masks. ``update_roadmap_kernel`` inserts, per call, a node at
  the robot's pose when it is ``params.node_spacing_m`` from every node (else the nearest node
  becomes the current one), linked to the previous path node (traversed, so no collision
  check) and to up to ``spec.neighbors`` nearest nodes within ``spec.max_edge_length_m`` whose
  straight segment is collision-free on the 2-D map (sampled at ``spec.edge_samples`` points;
  occupied cells, and unknown ones when ``spec.unknown_is_obstacle``, block). Then it inserts
  candidate nodes in observed free space (``sample_free_candidates``): a candidate is kept when
  its cell is known free, it is ``node_spacing_m`` from every node and at least one
  collision-free edge joins it to the roadmap (the roadmap stays connected). When a capacity is
  reached further nodes/edges are dropped and ``overflow`` is set.
- **Explored raster** (``RoadmapState.explored``, ``spec.explored_size_cells`` at
  ``spec.explored_resolution_m``, indexed ``[ix, iy]``, cell centre
  ``explored_origin_xy_m + (i + 0.5) * res``): the explored estimate is the set of cells within
  ``spec.explored_radius_m`` of a roadmap edge or node (the band swept along the roadmap; with
  nodes ``node_spacing_m`` apart and a radius at least half that spacing it contains the area
  enclosed by the roadmap's edges). It is painted as nodes and edges are added.
- **Per-segment areas** (S_cover, S_overlap of C_r) are the decision side's
  (``get_jax.dout.segment_inputs``): it reads the explored raster as plain arrays
  (``RoadmapState.explored``, ``explored_origin_xy_m``) and the settings kept here in the
  roadmap's config group (``area_window_cells``, ``azimuth_bins``; the scan's ``min_range_m``,
  ``max_range_m``, ``band_z_min_m``, ``band_z_max_m``). This module knows nothing of segments.
- **Unexplored regions** (``unexplored_regions``, host side): connected components (8-connected)
  of known-free, unexplored raster cells with their centroids and areas, largest first, for the
  coverage fallback; ``explored_fraction`` is the explored share of the known-free cells.

Bad input: non-finite poses or candidates are masked (no node, no edge; documented above);
wrong shapes raise ValueError. The ``Roadmap`` shell raises ValueError for a non-finite pose.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from get_jax.geometry import finite_xy
from get_jax.mapping.grid2d import FREE, OCCUPIED, UNKNOWN, Grid2D
from get_jax.pytree import pytree_dataclass, spec_dataclass

_PI = float(np.pi)


@spec_dataclass
class RoadmapSpec:
    """Static capacities and raster layout."""

    max_nodes: int = 2048  # node capacity
    max_edges: int = 8192  # undirected edge capacity
    neighbors: int = 6  # nearest nodes tried for new edges per inserted node
    max_edge_length_m: float = 3.0  # longest edge, m (fixes the paint patch size)
    edge_samples: int = 32  # collision samples along an edge (endpoints included)
    unknown_is_obstacle: bool = False  # unknown cells block edges
    explored_size_cells: tuple[int, int] = (1600, 1050)  # (X, Y) explored raster cells
    explored_resolution_m: float = 0.2  # explored raster cell edge, m
    explored_radius_m: float = 2.0  # explored band half-width around edges/nodes, m
    area_window_cells: int = 200  # side of the square per-segment-area window, cells (read by
    # dout.segment_inputs)
    azimuth_bins: int = 720  # bins of the scan's free-range profile (dout.segment_inputs)

    def __post_init__(self) -> None:
        size = tuple(int(s) for s in self.explored_size_cells)
        if len(size) != 2 or min(size) < 1:
            raise ValueError(f"RoadmapSpec.explored_size_cells must be (X, Y) >= 1, got {size}")
        object.__setattr__(self, "explored_size_cells", size)
        for name in (
            "max_nodes",
            "max_edges",
            "neighbors",
            "edge_samples",
            "area_window_cells",
            "azimuth_bins",
        ):
            if int(getattr(self, name)) < (2 if name == "edge_samples" else 1):
                raise ValueError(f"RoadmapSpec.{name} must be positive, got {getattr(self, name)}")
            object.__setattr__(self, name, int(getattr(self, name)))
        for name in ("max_edge_length_m", "explored_resolution_m", "explored_radius_m"):
            v = float(getattr(self, name))
            if not (v > 0 and math.isfinite(v)):
                raise ValueError(f"RoadmapSpec.{name} must be > 0, got {v}")
            object.__setattr__(self, name, v)
        object.__setattr__(self, "unknown_is_obstacle", bool(self.unknown_is_obstacle))

    @property
    def patch_cells(self) -> int:
        """Side of the square raster patch that holds one painted edge band."""
        n = (
            math.ceil(
                (self.max_edge_length_m + 2 * self.explored_radius_m) / self.explored_resolution_m
            )
            + 2
        )
        return int(min(n, *self.explored_size_cells))


@pytree_dataclass
class RoadmapParams:
    """Sweepable thresholds."""

    node_spacing_m: Any = 1.0  # () float32, min distance between nodes, m
    sample_radius_m: Any = 4.0  # () float32, free-space candidates within this radius, m
    min_range_m: Any = 0.3  # () float32, returns nearer (horizontally) are the robot, m
    max_range_m: Any = 20.0  # () float32, free-range cap of the scan, m
    band_z_min_m: Any = 0.1  # () float32, obstacle band bottom above the base z, m
    band_z_max_m: Any = 1.5  # () float32, obstacle band top above the base z, m


@pytree_dataclass
class RoadmapState:
    """Roadmap graph and explored raster."""

    nodes_xy_m: jax.Array  # (max_nodes, 2) float32, world xy of the nodes, m
    node_valid: jax.Array  # (max_nodes,) bool
    n_nodes: jax.Array  # () int32, nodes used (valid ones are a prefix)
    edges: jax.Array  # (max_edges, 2) int32, node indices (i < j), -1 when unused
    edge_valid: jax.Array  # (max_edges,) bool
    n_edges: jax.Array  # () int32, edges used (a prefix)
    current_node: jax.Array  # () int32, node at the robot's last pose, -1 before the first
    explored: jax.Array  # (X, Y) bool, explored raster
    explored_origin_xy_m: jax.Array  # (2,) float32, world xy of the corner of raster cell (0, 0)
    overflow: jax.Array  # () bool, a node or edge was dropped for lack of capacity


def init_roadmap(spec: RoadmapSpec, explored_origin_xy_m: Any) -> RoadmapState:
    """Empty roadmap whose explored raster starts at ``explored_origin_xy_m`` (2,) world m."""
    origin = jnp.asarray(explored_origin_xy_m, jnp.float32)
    if origin.shape != (2,) or not bool(jnp.all(jnp.isfinite(origin))):
        raise ValueError(f"explored_origin_xy_m must be a finite (2,), got {origin}")
    return RoadmapState(
        nodes_xy_m=jnp.zeros((spec.max_nodes, 2), jnp.float32),
        node_valid=jnp.zeros(spec.max_nodes, bool),
        n_nodes=jnp.zeros((), jnp.int32),
        edges=jnp.full((spec.max_edges, 2), -1, jnp.int32),
        edge_valid=jnp.zeros(spec.max_edges, bool),
        n_edges=jnp.zeros((), jnp.int32),
        current_node=jnp.full((), -1, jnp.int32),
        explored=jnp.zeros(spec.explored_size_cells, bool),
        explored_origin_xy_m=origin,
        overflow=jnp.zeros((), bool),
    )


# ---------------------------------------------------------------------------------------------
# Map lookups and painting


def _cell_values(grid: Grid2D, xy: jax.Array) -> jax.Array:
    """(..., 2) world points -> (...,) int32 grid values, UNKNOWN outside the grid."""
    cells = jnp.floor((xy - grid.origin_xy_m) / grid.resolution_m).astype(jnp.int32)
    gx, gy = grid.values.shape
    inside = (cells[..., 0] >= 0) & (cells[..., 0] < gx) & (cells[..., 1] >= 0)
    inside = inside & (cells[..., 1] < gy)
    v = grid.values[jnp.clip(cells[..., 0], 0, gx - 1), jnp.clip(cells[..., 1], 0, gy - 1)]
    v = v.astype(jnp.int32)
    return jnp.where(inside, v, UNKNOWN)


def _blocked(spec: RoadmapSpec, grid: Grid2D, xy: jax.Array) -> jax.Array:
    v = _cell_values(grid, xy)
    return (v == OCCUPIED) | ((v == UNKNOWN) & spec.unknown_is_obstacle)


def segment_collision_free(
    spec: RoadmapSpec, grid: Grid2D, a: jax.Array, b: jax.Array
) -> jax.Array:
    """() bool: the segment a->b ((2,) world m) has no blocked cell at its sample points."""
    t = jnp.linspace(0.0, 1.0, spec.edge_samples, dtype=jnp.float32)[:, None]
    pts = a[None, :] * (1.0 - t) + b[None, :] * t
    return ~jnp.any(_blocked(spec, grid, pts))


def _paint_band(
    spec: RoadmapSpec,
    state: RoadmapState,
    explored: jax.Array,
    a: jax.Array,
    b: jax.Array,
    ok: jax.Array,
) -> jax.Array:
    """OR into ``explored`` the cells whose centre is within explored_radius_m of segment a-b."""
    res = spec.explored_resolution_m
    p = spec.patch_cells
    gx, gy = spec.explored_size_cells
    mid = 0.5 * (a + b)
    c = jnp.floor((mid - state.explored_origin_xy_m) / res).astype(jnp.int32) - p // 2
    c = jnp.stack([jnp.clip(c[0], 0, gx - p), jnp.clip(c[1], 0, gy - p)])
    idx = jnp.arange(p, dtype=jnp.float32)
    cx = state.explored_origin_xy_m[0] + (c[0].astype(jnp.float32) + idx + 0.5) * res
    cy = state.explored_origin_xy_m[1] + (c[1].astype(jnp.float32) + idx + 0.5) * res
    q = jnp.stack(jnp.meshgrid(cx, cy, indexing="ij"), -1)  # (p, p, 2)
    ab = b - a
    denom = jnp.maximum(jnp.dot(ab, ab), 1e-12)
    s = jnp.clip(jnp.sum((q - a) * ab, -1) / denom, 0.0, 1.0)
    d2 = jnp.sum((q - (a + s[..., None] * ab)) ** 2, -1)
    band = (d2 <= spec.explored_radius_m**2) & ok
    patch = jax.lax.dynamic_slice(explored, (c[0], c[1]), (p, p))
    return jax.lax.dynamic_update_slice(explored, patch | band, (c[0], c[1]))


# ---------------------------------------------------------------------------------------------
# Insertion


def _add_edges(
    spec: RoadmapSpec, state: RoadmapState, pairs: jax.Array, ok: jax.Array
) -> tuple[RoadmapState, jax.Array]:
    """Append the ``ok`` rows of ``pairs`` (K, 2). Returns (state, added (K,) bool)."""
    pairs = jnp.sort(pairs, axis=-1)
    pos = state.n_edges + jnp.cumsum(ok.astype(jnp.int32)) - 1
    added = ok & (pos < spec.max_edges)
    slot = jnp.where(added, pos, spec.max_edges)  # out of range: dropped by the scatter
    edges = state.edges.at[slot].set(pairs, mode="drop")
    edge_valid = state.edge_valid.at[slot].set(True, mode="drop")
    n_edges = jnp.minimum(state.n_edges + jnp.sum(ok), spec.max_edges).astype(jnp.int32)
    overflow = state.overflow | jnp.any(ok & ~added)
    state = dataclasses.replace(
        state, edges=edges, edge_valid=edge_valid, n_edges=n_edges, overflow=overflow
    )
    return state, added


def _insert(
    spec: RoadmapSpec,
    params: RoadmapParams,
    state: RoadmapState,
    grid: Grid2D,
    xy: jax.Array,
    ok: jax.Array,
    on_path: bool,
) -> RoadmapState:
    """Insert one node candidate; on the path it also becomes the current node."""
    ok = ok & jnp.all(jnp.isfinite(xy))
    xy = jnp.where(ok, xy, 0.0)
    d = jnp.linalg.norm(state.nodes_xy_m - xy, axis=-1)
    d = jnp.where(state.node_valid, d, jnp.inf)
    nearest = jnp.argmin(d).astype(jnp.int32)
    far = d[nearest] >= params.node_spacing_m  # also True with no node at all
    k = min(spec.neighbors, spec.max_nodes)
    neg, nbr = jax.lax.top_k(-d, k)
    nbr_d = -neg
    nbr = nbr.astype(jnp.int32)
    new_idx = state.n_nodes
    has_room = new_idx < spec.max_nodes
    wants_new = ok & far & (on_path | (_cell_values(grid, xy) == FREE))
    make = wants_new & has_room
    reach = (nbr_d <= spec.max_edge_length_m) & jnp.isfinite(nbr_d)
    free = jax.vmap(lambda q: segment_collision_free(spec, grid, xy, q))(state.nodes_xy_m[nbr])
    knn_ok = make & reach & free
    if on_path:
        prev = state.current_node
        here = jnp.where(make, new_idx, nearest)
        prev_xy = state.nodes_xy_m[jnp.maximum(prev, 0)]
        link_len = jnp.linalg.norm(prev_xy - state.nodes_xy_m[nearest])
        link_len = jnp.where(make, jnp.linalg.norm(prev_xy - xy), link_len)
        exists = jnp.any(
            state.edge_valid
            & (
                (state.edges[:, 0] == jnp.minimum(prev, here))
                & (state.edges[:, 1] == jnp.maximum(prev, here))
            )
        )
        link_ok = ok & (prev >= 0) & (prev != here) & (make | ~far)
        link_ok = link_ok & (link_len <= spec.max_edge_length_m) & ~exists
        # the path link is added once, below; a path node is kept even when it links to
        # nothing (the first pose, a jump)
        knn_ok = knn_ok & (nbr != prev)
    else:
        here = new_idx
        make = make & jnp.any(knn_ok)
        knn_ok = knn_ok & make
        prev = jnp.int32(-1)
        link_ok = jnp.zeros((), bool)
    overflow = state.overflow | (wants_new & ~has_room)
    nodes = state.nodes_xy_m.at[jnp.where(make, new_idx, spec.max_nodes)].set(xy, mode="drop")
    node_valid = state.node_valid.at[jnp.where(make, new_idx, spec.max_nodes)].set(
        True, mode="drop"
    )
    state = dataclasses.replace(
        state,
        nodes_xy_m=nodes,
        node_valid=node_valid,
        n_nodes=state.n_nodes + make.astype(jnp.int32),
        overflow=overflow,
    )
    pairs = jnp.concatenate(
        [
            jnp.stack([jnp.full((k,), new_idx), nbr], -1),
            jnp.stack([jnp.maximum(prev, 0), here])[None],
        ]
    )
    state, added = _add_edges(spec, state, pairs, jnp.concatenate([knn_ok, link_ok[None]]))
    # paint the new edges' bands, and the node's disc
    ends = state.nodes_xy_m[pairs]  # (k+1, 2, 2)
    explored = state.explored
    for e in range(k + 1):
        explored = _paint_band(spec, state, explored, ends[e, 0], ends[e, 1], added[e])
    explored = _paint_band(spec, state, explored, xy, xy, make)
    current = state.current_node
    if on_path:
        current = jnp.where(ok & (make | ~far), here, current)
    return dataclasses.replace(state, explored=explored, current_node=current)


def update_roadmap_kernel(
    spec: RoadmapSpec,
    params: RoadmapParams,
    state: RoadmapState,
    grid: Grid2D,
    robot_xy_m: jax.Array,
    candidates_xy_m: jax.Array,
    candidates_valid: jax.Array,
) -> RoadmapState:
    """Insert the robot's pose (path node) then free-space candidates (C, 2) with mask (C,).

    ``grid``: the 2-D map (values {-1, 0, 1}) that edges are checked on; any resolution. A
    non-finite pose or candidate is skipped (documented mask).
    """
    robot_xy_m = jnp.asarray(robot_xy_m, jnp.float32)
    candidates_xy_m = jnp.asarray(candidates_xy_m, jnp.float32)
    if robot_xy_m.shape != (2,):
        raise ValueError(f"robot_xy_m must have shape (2,), got {robot_xy_m.shape}")
    if candidates_xy_m.ndim != 2 or candidates_xy_m.shape[-1] != 2:
        raise ValueError(f"candidates_xy_m must have shape (C, 2), got {candidates_xy_m.shape}")
    if candidates_valid.shape != candidates_xy_m.shape[:1]:
        raise ValueError("candidates_valid must have shape (C,) matching candidates_xy_m")
    state = _insert(spec, params, state, grid, robot_xy_m, jnp.ones((), bool), on_path=True)

    def step(s: RoadmapState, c: tuple[jax.Array, jax.Array]) -> tuple[RoadmapState, None]:
        return _insert(spec, params, s, grid, c[0], c[1], on_path=False), None

    state, _ = jax.lax.scan(step, state, (candidates_xy_m, jnp.asarray(candidates_valid, bool)))
    return state


def sample_free_candidates(
    spec: RoadmapSpec,
    params: RoadmapParams,
    grid: Grid2D,
    robot_xy_m: jax.Array,
    key: jax.Array,
    n: int,
) -> tuple[jax.Array, jax.Array]:
    """(n, 2) points uniform in the disc of ``sample_radius_m`` around the robot, and (n,) mask
    of those on known-free cells (all False for a non-finite pose)."""
    k1, k2 = jax.random.split(key)
    r = params.sample_radius_m * jnp.sqrt(jax.random.uniform(k1, (n,)))
    a = jax.random.uniform(k2, (n,), minval=-_PI, maxval=_PI)
    pts = jnp.asarray(robot_xy_m, jnp.float32) + jnp.stack([r * jnp.cos(a), r * jnp.sin(a)], -1)
    ok = jnp.all(jnp.isfinite(pts), -1) & (_cell_values(grid, pts) == FREE)
    return pts, ok


# ---------------------------------------------------------------------------------------------
# Explored fraction and unexplored regions


def grid_on_explored_lattice(spec: RoadmapSpec, state: RoadmapState, grid: Grid2D) -> jax.Array:
    """(X, Y) int32 values of ``grid`` at the explored raster's cell centres (UNKNOWN outside)."""
    res = spec.explored_resolution_m
    gx, gy = spec.explored_size_cells
    cx = state.explored_origin_xy_m[0] + (jnp.arange(gx, dtype=jnp.float32) + 0.5) * res
    cy = state.explored_origin_xy_m[1] + (jnp.arange(gy, dtype=jnp.float32) + 0.5) * res
    q = jnp.stack(jnp.meshgrid(cx, cy, indexing="ij"), -1)
    return _cell_values(grid, q)


def explored_fraction(state: RoadmapState, known_free: jax.Array) -> jax.Array:
    """() float32 share of known-free raster cells (``known_free`` (X, Y) bool) that are explored;
    0 with no known-free cell."""
    n_free = jnp.sum(known_free)
    n = jnp.sum(known_free & state.explored)
    return jnp.where(n_free > 0, n / jnp.maximum(n_free, 1), 0.0).astype(jnp.float32)


def unexplored_regions(
    spec: RoadmapSpec,
    state: RoadmapState,
    known_free: Any,
    min_area_m2: float = 4.0,
    max_regions: int = 64,
) -> dict[str, np.ndarray]:
    """Host side: 8-connected components of known-free, unexplored cells (coverage fallback).

    Returns NumPy arrays, largest region first, at most ``max_regions``:
    ``centroid_xy_m`` (R, 2) world m (mean of the cell centres; may lie outside a non-convex
    region), ``area_m2`` (R,), ``n_cells`` (R,), and ``labels`` (X, Y) int32 (0 = none, r + 1 =
    region r of the returned list, -1 = a dropped small or surplus region).
    """
    import scipy.ndimage as ndi

    free = np.asarray(known_free, bool)
    if free.shape != spec.explored_size_cells:
        raise ValueError(f"known_free must have shape {spec.explored_size_cells}, got {free.shape}")
    mask = free & ~np.asarray(state.explored, bool)
    labels, n = ndi.label(mask, structure=np.ones((3, 3), bool))
    res = spec.explored_resolution_m
    if n == 0:
        return {
            "centroid_xy_m": np.zeros((0, 2)),
            "area_m2": np.zeros(0),
            "n_cells": np.zeros(0, np.int64),
            "labels": np.zeros(free.shape, np.int32),
        }
    counts = np.bincount(labels.ravel(), minlength=n + 1)[1:]
    ix, iy = np.nonzero(labels)
    lab = labels[ix, iy] - 1
    sx = np.bincount(lab, weights=ix, minlength=n)
    sy = np.bincount(lab, weights=iy, minlength=n)
    origin = np.asarray(state.explored_origin_xy_m, np.float64)
    centroid = origin + (np.stack([sx, sy], -1) / counts[:, None] + 0.5) * res
    area = counts * res * res
    order = np.argsort(-counts, kind="stable")
    order = order[area[order] >= min_area_m2][:max_regions]
    relabel = np.full(n + 1, -1, np.int32)
    relabel[0] = 0
    relabel[order + 1] = np.arange(1, len(order) + 1, dtype=np.int32)
    return {
        "centroid_xy_m": centroid[order],
        "area_m2": area[order],
        "n_cells": counts[order],
        "labels": relabel[labels],
    }


# ---------------------------------------------------------------------------------------------
# Thin shell

# ``update_roadmap`` donates its ``state`` argument (the raster is not copied): do not reuse it.
update_roadmap = jax.jit(update_roadmap_kernel, static_argnums=0, donate_argnums=2)
sample_free_candidates_jit = jax.jit(sample_free_candidates, static_argnums=(0, 5))


def config_to_spec_params(cfg: Any) -> tuple[RoadmapSpec, RoadmapParams]:
    """``configs/roadmap/*.yaml`` (``spec:`` / ``params:``) -> (RoadmapSpec, RoadmapParams)."""
    spec_cfg = dict(cfg["spec"])
    spec_cfg["explored_size_cells"] = tuple(spec_cfg["explored_size_cells"])
    params_cfg = {k: float(v) for k, v in dict(cfg["params"]).items()}
    return RoadmapSpec(**spec_cfg), RoadmapParams(**params_cfg)


class Roadmap:
    """Host-side holder: validates inputs, keeps the state, runs one update per scan."""

    def __init__(
        self,
        spec: RoadmapSpec,
        params: RoadmapParams,
        explored_origin_xy_m: Any,
        n_candidates: int = 32,
        seed: int = 0,
    ):
        self.spec = spec
        self.params = params
        self.state = init_roadmap(spec, explored_origin_xy_m)
        self.n_candidates = int(n_candidates)
        self._key = jax.random.PRNGKey(seed)

    def update(self, grid: Grid2D, robot_xy_m: Any) -> RoadmapState:
        robot = jnp.asarray(finite_xy(robot_xy_m), jnp.float32)
        self._key, sub = jax.random.split(self._key)
        cand, ok = sample_free_candidates_jit(
            self.spec, self.params, grid, robot, sub, self.n_candidates
        )
        self.state = update_roadmap(self.spec, self.params, self.state, grid, robot, cand, ok)
        return self.state
