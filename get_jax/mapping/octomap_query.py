"""Queries on the semantic octomap: point look-ups, ray casts, 2-D projections, regions, levels.

All functions here are pure and jit-compatible (float32, no float64 needed) unless marked
*host*. World points map to voxels by ``floor((p - origin_m) / resolution_m)`` in float32 (a
point within float32 rounding of a voxel face may fall on either side). Voxels outside the map
answer as unknown. Pruned blocks answer exactly as the clamped-free voxels they stand for.

2-D results are :class:`~get_jax.mapping.grid2d.Grid2D` rasters indexed ``[ix, iy]`` (axis 0 =
world x, axis 1 = world y) at the map resolution; cell ``(ix, iy)`` has its centre at
``origin_xy_m + ([ix, iy] + 0.5) * resolution_m``. A height band ``(z_min_m, z_max_m)`` holds the
voxels whose centre z lies in ``[z_min_m, z_max_m]``; it is static (it fixes loop bounds).
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from get_jax.mapping.grid2d import FREE, OCCUPIED, UNKNOWN, Grid2D
from get_jax.mapping.octomap import (
    BLOCK,
    BLOCK_VOXELS,
    PRUNED_BLOCK,
    UNKNOWN_BLOCK,
    OctoMapParams,
    OctoMapSpec,
    OctoMapState,
    block_slots,
    page_blocks,
)


def world_to_key(spec: OctoMapSpec, points_world: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(N, 3) world points -> ((N, 3) int32 map voxel keys, (N,) bool inside the map)."""
    # per axis: XLA's CPU ops on a minor axis of 3 made log_odds_at 2x slower (200k points)
    p = jnp.asarray(points_world, jnp.float32)
    o = np.asarray(spec.origin_m, np.float32)
    k = [jnp.floor((p[..., a] - o[a]) / spec.resolution_m) for a in range(3)]
    inside = functools.reduce(
        jnp.logical_and,
        [(k[a] >= 0) & (k[a] < spec.n_voxels[a]) & jnp.isfinite(p[..., a]) for a in range(3)],
    )
    return jnp.stack([jnp.where(inside, ka, 0).astype(jnp.int32) for ka in k], axis=-1), inside


def key_to_world(spec: OctoMapSpec, keys: jax.Array) -> jax.Array:
    """(N, 3) map voxel keys -> (N, 3) float32 voxel centres in the world frame."""
    o = jnp.asarray(spec.origin_m, jnp.float32)
    return o + (jnp.asarray(keys, jnp.float32) + 0.5) * spec.resolution_m


def lookup_keys(
    spec: OctoMapSpec, params: OctoMapParams, state: OctoMapState, keys: jax.Array, inside=None
) -> tuple[jax.Array, jax.Array]:
    """Voxel values at (N, 3) int32 keys: ((N,) float32 log-odds, NaN = unknown; (N, K) int8 h)."""
    keys = jnp.asarray(keys, jnp.int32)
    if inside is None:
        inside = jnp.all((keys >= 0) & (keys < jnp.asarray(spec.n_voxels)), axis=-1)
    # per axis: XLA's CPU ops on a minor axis of 3 ran 3x slower (200k keys)
    x, y, z = keys[..., 0], keys[..., 1], keys[..., 2]
    slot = block_slots(state, jnp.stack([x >> 3, y >> 3, z >> 3], axis=-1))
    slot = jnp.where(inside, slot, UNKNOWN_BLOCK)
    off = (x & 7) * 64 + (y & 7) * 8 + (z & 7)
    s = jnp.maximum(slot, 0)
    lo = state.log_odds[s, off]
    h = state.class_logodds[s, off]
    c_min = jnp.asarray(params.class_min).astype(jnp.int8)
    lo = jnp.where(slot >= 0, lo, jnp.where(slot == PRUNED_BLOCK, state.pruned_log_odds, jnp.nan))
    h = jnp.where(
        (slot >= 0)[..., None], h, jnp.where((slot == PRUNED_BLOCK)[..., None], c_min, 0)
    ).astype(jnp.int8)
    return lo, h


def log_odds_at(spec, params, state, points_world) -> jax.Array:
    """(N,) float32 occupancy log-odds at world points (NaN where unknown or outside)."""
    keys, inside = world_to_key(spec, points_world)
    return lookup_keys(spec, params, state, keys, inside)[0]


def occupancy_at(spec, params, state, points_world) -> jax.Array:
    """(N,) int8: OCCUPIED (log-odds > 0), FREE (known, <= 0) or UNKNOWN, at world points."""
    lo = log_odds_at(spec, params, state, points_world)
    return jnp.where(jnp.isnan(lo), UNKNOWN, jnp.where(lo > 0, OCCUPIED, FREE)).astype(jnp.int8)


def occupancy_probability_at(spec, params, state, points_world) -> jax.Array:
    """(N,) float32 occupancy probability ``1 / (1 + exp(-L))`` (0.5 where unknown)."""
    lo = log_odds_at(spec, params, state, points_world)
    return jax.nn.sigmoid(jnp.where(jnp.isnan(lo), 0.0, lo))


def class_probabilities_at(spec, params, state, points_world) -> jax.Array:
    """(N, K) float32 ``softmax(h * class_unit_logodds)`` (uniform where unknown); rows sum to 1."""
    keys, inside = world_to_key(spec, points_world)
    _, h = lookup_keys(spec, params, state, keys, inside)
    return jax.nn.softmax(h.astype(jnp.float32) * params.class_unit_logodds, axis=-1)


def label_at(spec, params, state, points_world) -> jax.Array:
    """(N,) int32 ``argmax h`` at occupied voxels (lowest class on ties), -1 elsewhere."""
    keys, inside = world_to_key(spec, points_world)
    lo, h = lookup_keys(spec, params, state, keys, inside)
    return jnp.where(lo > 0, jnp.argmax(h, axis=-1), -1).astype(jnp.int32)


def cast_ray(
    spec: OctoMapSpec,
    params: OctoMapParams,
    state: OctoMapState,
    origins_world: jax.Array,
    dirs: jax.Array,
    max_range_m: float,
    max_steps: int,
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """First occupied voxel along each ray (Amanatides-Woo in float32, ``max_steps`` static).

    Args: origins_world (N, 3) or (3,), dirs (N, 3) (any length, normalised here), max_range_m,
    max_steps >= the voxels a ray may pass (e.g. ``ceil(sqrt(3) * max_range_m / res) + 3``).
    Returns ``(hit (N,) bool, range_m (N,) float32, key (N, 3) int32)``: range is the distance
    at which the ray enters the hit voxel (0 when it starts in one); ``inf`` and the last voxel
    where nothing occupied lies within ``max_range_m`` or the ray leaves the map.
    """
    d = jnp.asarray(dirs, jnp.float32)
    d = d / jnp.linalg.norm(d, axis=-1, keepdims=True)
    o = jnp.broadcast_to(jnp.asarray(origins_world, jnp.float32), d.shape)
    key, inside = world_to_key(spec, o)
    res = spec.resolution_m
    step = jnp.sign(d).astype(jnp.int32)
    origin = jnp.asarray(spec.origin_m, jnp.float32)
    border = origin + (key.astype(jnp.float32) + (step > 0)) * res
    safe = jnp.where(step != 0, d, 1.0)
    t_max = jnp.where(step != 0, (border - o) / safe, jnp.inf)
    t_delta = jnp.where(step != 0, res / jnp.abs(safe), jnp.inf)

    def occupied(k, on):
        lo, _ = lookup_keys(spec, params, state, k, on)
        return on & (lo > 0)

    hit0 = occupied(key, inside)
    init = (key, t_max, jnp.zeros(d.shape[:-1]), hit0, inside & ~hit0)

    def body(_, s):
        key, t_max, t_enter, hit, active = s
        dim = jnp.argmin(t_max, axis=-1)
        pick = (dim[..., None] == jnp.arange(3)) & active[..., None]
        t_new = jnp.take_along_axis(t_max, dim[..., None], -1)[..., 0]
        key = key + jnp.where(pick, step, 0)
        t_max = jnp.where(pick, t_max + t_delta, t_max)
        t_enter = jnp.where(active, t_new, t_enter)
        in_map = jnp.all((key >= 0) & (key < jnp.asarray(spec.n_voxels)), axis=-1)
        active = active & (t_new <= max_range_m) & in_map
        hit_now = occupied(key, active)
        return key, t_max, t_enter, hit | hit_now, active & ~hit_now

    key, _, t_enter, hit, _ = lax.fori_loop(0, max_steps, body, init)
    return hit, jnp.where(hit, t_enter, jnp.inf), key


# --------------------------------------------------------------------------- 2-D projections


@dataclasses.dataclass(frozen=True)
class _Band:
    z0: int  # first voxel z (inclusive)
    z1: int  # last voxel z (exclusive)


def _band(spec: OctoMapSpec, band_m: tuple[float, float]) -> _Band:
    z_min, z_max = float(band_m[0]), float(band_m[1])
    if not z_max >= z_min:
        raise ValueError(f"height band {band_m} needs z_max >= z_min")
    oz, r = spec.origin_m[2], spec.resolution_m
    z0 = max(0, math.ceil((z_min - oz) / r - 0.5))
    z1 = min(spec.n_voxels[2], math.floor((z_max - oz) / r - 0.5) + 1)
    return _Band(z0, max(z0, z1))


def _columns(spec, params, state, band: _Band, cell0, shape_cells, want_labels):
    """Band statistics per cell of a window of the map's x/y cells.

    cell0 (2,) int32 map cell of the window's corner (traced); shape_cells static (X, Y).
    Returns dict of (X, Y) arrays: occ (any occupied), known (any known), free (all known free),
    label (class of the highest occupied voxel, -1 none).
    """
    nx, ny = shape_cells
    zb0, zb1 = band.z0 // BLOCK, max(band.z0 // BLOCK + 1, -(-band.z1 // BLOCK))
    nzb = zb1 - zb0
    b0 = cell0 >> 3
    off = cell0 & 7
    wbx, wby = -(-(nx + 7) // BLOCK), -(-(ny + 7) // BLOCK)
    zv = jnp.arange(zb0 * BLOCK, zb1 * BLOCK)
    in_band = (zv >= band.z0) & (zv < band.z1)
    lo_min = state.pruned_log_odds
    c_min = jnp.asarray(params.class_min).astype(jnp.int8)
    k = spec.n_classes

    def strip(i):
        bkeys = jnp.stack(
            jnp.broadcast_arrays(
                b0[0] + i, (b0[1] + jnp.arange(wby))[:, None], jnp.arange(zb0, zb1)[None, :]
            ),
            axis=-1,
        )
        slot = block_slots(state, bkeys)  # (wby, nzb), UNKNOWN_BLOCK outside the map
        s = jnp.maximum(slot, 0)
        lo = state.log_odds[s]  # (wby, nzb, 512)
        lo = jnp.where(
            (slot >= 0)[..., None],
            lo,
            jnp.where((slot == PRUNED_BLOCK)[..., None], lo_min, jnp.nan),
        )
        # (wby, nzb, 8x, 8y, 8z) -> (8x, wby*8y, nzb*8z)
        lo = lo.reshape(wby, nzb, 8, 8, 8).transpose(2, 0, 3, 1, 4).reshape(8, wby * 8, nzb * 8)
        known = ~jnp.isnan(lo) & in_band
        occ = known & (lo > 0)
        out = {
            "occ": jnp.any(occ, -1),
            "known": jnp.any(known, -1),
            "free": jnp.all(jnp.where(in_band, known & ~occ, True), -1) & (band.z1 > band.z0),
        }
        if want_labels:
            top = jnp.argmax(jnp.where(occ, zv, -1), axis=-1)  # (8, wby*8) voxel z rel zb0
            zt = top  # index into zv
            cx = jnp.arange(8)[:, None]
            cy = jnp.arange(wby * 8)[None, :]
            sl = slot[cy // 8, zt // 8]
            offv = cx * 64 + (cy % 8) * 8 + zt % 8
            h = state.class_logodds[jnp.maximum(sl, 0), offv]  # (8, wby*8, K)
            h = jnp.where(
                (sl >= 0)[..., None], h, jnp.where((sl == PRUNED_BLOCK)[..., None], c_min, 0)
            )
            lab = jnp.argmax(h, axis=-1) if k > 1 else jnp.zeros(h.shape[:-1], jnp.int32)
            out["label"] = jnp.where(out["occ"], lab, -1).astype(jnp.int32)
        return out

    cols = lax.map(strip, jnp.arange(wbx))  # each (wbx, 8, wby*8)
    cols = {n: a.reshape(wbx * 8, wby * 8) for n, a in cols.items()}
    return {n: lax.dynamic_slice(a, (off[0], off[1]), (nx, ny)) for n, a in cols.items()}


def _window_cells(spec, center_xy_m, shape_cells):
    if center_xy_m is None:
        return jnp.zeros(2, jnp.int32), tuple(spec.n_voxels[:2])
    c = jnp.asarray(center_xy_m, jnp.float32)
    cell = jnp.floor((c - jnp.asarray(spec.origin_m[:2], jnp.float32)) / spec.resolution_m)
    cell0 = cell.astype(jnp.int32) - jnp.asarray([shape_cells[0] // 2, shape_cells[1] // 2])
    return cell0, tuple(int(s) for s in shape_cells)


def _grid(spec, cell0, values) -> Grid2D:
    o = jnp.asarray(spec.origin_m[:2], jnp.float32) + cell0.astype(jnp.float32) * spec.resolution_m
    return Grid2D(values=values, origin_xy_m=o, resolution_m=spec.resolution_m)


def obstacle_map(
    spec, params, state, band_m: tuple[float, float], center_xy_m=None, shape_cells=None
) -> Grid2D:
    """Obstacles of a ground robot in a height band, over the full extent or a window.

    int8 cell = OCCUPIED if any voxel of the column in the band is occupied, else FREE if any
    is known, else UNKNOWN. With ``center_xy_m`` (2,) and static ``shape_cells`` (X, Y) the
    window's cell ``(X // 2, Y // 2)`` contains the centre; cells beyond the map are UNKNOWN.
    """
    cell0, shape = _window_cells(spec, center_xy_m, shape_cells)
    c = _columns(spec, params, state, _band(spec, band_m), cell0, shape, False)
    v = jnp.where(c["occ"], OCCUPIED, jnp.where(c["known"], FREE, UNKNOWN)).astype(jnp.int8)
    return _grid(spec, cell0, v)


def known_free_map(
    spec, params, state, band_m: tuple[float, float], center_xy_m=None, shape_cells=None
) -> Grid2D:
    """int8 cell = FREE only if every voxel of the band is known free; OCCUPIED if any is
    occupied; else UNKNOWN (window arguments as :func:`obstacle_map`)."""
    cell0, shape = _window_cells(spec, center_xy_m, shape_cells)
    c = _columns(spec, params, state, _band(spec, band_m), cell0, shape, False)
    v = jnp.where(c["occ"], OCCUPIED, jnp.where(c["free"], FREE, UNKNOWN)).astype(jnp.int8)
    return _grid(spec, cell0, v)


def label_map(
    spec,
    params,
    state,
    band_m: tuple[float, float] | None = None,
    center_xy_m=None,
    shape_cells=None,
) -> Grid2D:
    """Top-down int32 label map: class of the highest occupied voxel of each column within the
    band (default: the whole height), -1 where none (window arguments as :func:`obstacle_map`)."""
    if band_m is None:
        band_m = (spec.origin_m[2], spec.origin_m[2] + spec.n_voxels[2] * spec.resolution_m)
    cell0, shape = _window_cells(spec, center_xy_m, shape_cells)
    c = _columns(spec, params, state, _band(spec, band_m), cell0, shape, True)
    return _grid(spec, cell0, c["label"])


# --------------------------------------------------------------------------- regions, levels


@dataclasses.dataclass(frozen=True)
class Region:
    """A connected set of cells carrying one class."""

    class_id: int
    centroid_xy_m: tuple[float, float]  # mean of the cell centres, world frame
    n_cells: int
    area_m2: float


def labelled_regions(
    labels: Grid2D, class_id: int, min_cells: int = 1, connectivity: int = 8
) -> list[Region]:
    """*Host*: 4- or 8-connected components of ``labels.values == class_id`` with centroid and
    size, largest first (ties: lowest first cell in row-major [ix, iy] order)."""
    from scipy import ndimage

    if connectivity not in (4, 8):
        raise ValueError("connectivity must be 4 or 8")
    mask = np.asarray(labels.values) == class_id
    structure = np.ones((3, 3), bool) if connectivity == 8 else None
    comp, n = ndimage.label(mask, structure=structure)
    if n == 0:
        return []
    idx = np.arange(1, n + 1)
    sizes = ndimage.sum_labels(mask, comp, idx).astype(int)
    com = np.asarray(ndimage.center_of_mass(mask, comp, idx), np.float64).reshape(n, 2)
    first = ndimage.minimum(np.arange(mask.size).reshape(mask.shape), comp, idx)
    o = np.asarray(labels.origin_xy_m, np.float64)
    r = labels.resolution_m
    out = [
        Region(
            int(class_id), tuple((o + (com[i] + 0.5) * r).tolist()), int(sizes[i]), sizes[i] * r * r
        )
        for i in np.lexsort((first, -sizes))
        if sizes[i] >= min_cells
    ]
    return out


def max_pool_grid(grid: Grid2D, factor: int) -> Grid2D:
    """Coarser int8 occupancy raster: each ``factor x factor`` tile takes OCCUPIED if any cell
    is, else UNKNOWN if any is, else FREE (conservative). Edges are padded with UNKNOWN."""
    v = jnp.asarray(grid.values)
    nx, ny = v.shape
    px, py = -nx % factor, -ny % factor
    rank = jnp.where(v == OCCUPIED, 2, jnp.where(v == UNKNOWN, 1, 0)).astype(jnp.int8)
    rank = jnp.pad(rank, ((0, px), (0, py)), constant_values=1)
    rank = rank.reshape((nx + px) // factor, factor, (ny + py) // factor, factor).max(axis=(1, 3))
    out = jnp.where(rank == 2, OCCUPIED, jnp.where(rank == 1, UNKNOWN, FREE)).astype(jnp.int8)
    return Grid2D(values=out, origin_xy_m=grid.origin_xy_m, resolution_m=grid.resolution_m * factor)


def coarse_levels(grid: Grid2D, n_levels: int) -> list[Grid2D]:
    """``[grid, max_pool(grid, 2), max_pool(grid, 4), ...]``, ``n_levels`` rasters in all."""
    return [grid] + [max_pool_grid(grid, 2**i) for i in range(1, n_levels)]


def max_logodds_at(spec, params, state, points_world, factor: int) -> jax.Array:
    """(N,) float32 max log-odds over the aligned ``factor^3`` voxel cube holding each point
    (factor in 1, 2, 4, 8; NaN when all unknown): the max-pooled 3-D level for coarse checks."""
    if factor not in (1, 2, 4, 8):
        raise ValueError("factor must be 1, 2, 4 or 8")
    keys, inside = world_to_key(spec, points_world)
    k0 = (keys // factor) * factor
    g = jnp.stack(jnp.meshgrid(*[jnp.arange(factor)] * 3, indexing="ij"), -1).reshape(-1, 3)
    kk = k0[:, None, :] + g[None]
    lo, _ = lookup_keys(spec, params, state, kk.reshape(-1, 3), jnp.repeat(inside, g.shape[0]))
    lo = lo.reshape(-1, g.shape[0])
    return jnp.where(
        jnp.all(jnp.isnan(lo), -1), jnp.nan, jnp.nanmax(jnp.where(jnp.isnan(lo), -jnp.inf, lo), -1)
    )


def known_voxel_count(spec: OctoMapSpec, params: OctoMapParams, state: OctoMapState) -> jax.Array:
    """() int64-safe int32 count of known voxels (pruned blocks count 512 each)."""
    stored = jnp.sum(~jnp.isnan(state.log_odds) & (state.block_key[:, :1] >= 0), dtype=jnp.int32)
    pruned = jnp.sum(state.pages == PRUNED_BLOCK, dtype=jnp.int32) * BLOCK_VOXELS
    return stored + pruned


def _index_entries(spec: OctoMapSpec, state: OctoMapState) -> tuple[np.ndarray, np.ndarray]:
    """*Host*: ``(block_keys (n, 3) int64, entries (n,) int32)`` of every block inside the map
    that has a page entry, in row-major block order."""
    keys, entries = page_blocks(state.top_index, state.pages)
    keep = np.all(keys < np.asarray(spec.n_blocks), axis=1)
    keys, entries = keys[keep], entries[keep]
    order = np.lexsort(keys.T[::-1])
    return keys[order], entries[order]


def dense_index(spec: OctoMapSpec, state: OctoMapState) -> np.ndarray:
    """*Host*: the index as one dense (BX, BY, BZ) int32 array over ``spec.n_blocks`` (pool
    slot, UNKNOWN_BLOCK or PRUNED_BLOCK per block), for tests and debugging."""
    keys, entries = _index_entries(spec, state)
    index = np.full(spec.n_blocks, UNKNOWN_BLOCK, np.int32)
    index[tuple(keys.T)] = entries
    return index


def export_voxels(
    spec: OctoMapSpec, params: OctoMapParams, state: OctoMapState
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """*Host*: every known voxel, pruned blocks expanded.

    Returns ``(keys (N, 3) int64 map voxel keys, log_odds (N,) float32, h (N, K) int8)``.
    """
    lo_pool, h_pool = np.asarray(state.log_odds), np.asarray(state.class_logodds)
    g = np.stack(np.meshgrid(*[np.arange(BLOCK)] * 3, indexing="ij"), -1).reshape(-1, 3)
    blocks, slots = _index_entries(spec, state)
    blocks, slots = blocks[slots != UNKNOWN_BLOCK], slots[slots != UNKNOWN_BLOCK]
    n = len(blocks)
    lo = np.empty((n, BLOCK_VOXELS), np.float32)
    h = np.empty((n, BLOCK_VOXELS, spec.n_classes), np.int8)
    stored = slots >= 0
    lo[stored], h[stored] = lo_pool[slots[stored]], h_pool[slots[stored]]
    lo[~stored] = np.float32(state.pruned_log_odds)
    h[~stored] = np.int8(params.class_min)
    keys = (blocks[:, None, :] * BLOCK + g[None]).reshape(-1, 3)
    lo, h = lo.reshape(-1), h.reshape(-1, spec.n_classes)
    known = ~np.isnan(lo)
    return keys[known], lo[known], h[known]


__all__ = [
    "dense_index",
    "export_voxels",
    "Region",
    "cast_ray",
    "class_probabilities_at",
    "coarse_levels",
    "key_to_world",
    "known_free_map",
    "known_voxel_count",
    "label_at",
    "label_map",
    "labelled_regions",
    "log_odds_at",
    "lookup_keys",
    "max_logodds_at",
    "max_pool_grid",
    "obstacle_map",
    "occupancy_at",
    "occupancy_probability_at",
    "world_to_key",
]
