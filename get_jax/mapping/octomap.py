"""Semantic occupancy octomap: OctoMap-exact Bayesian occupancy plus class log-odds (DESIGN 4.1).

Occupancy follows OctoMap (Hornung et al. 2013) voxel for voxel. Per scan every voxel is
updated at most once: a voxel holding a ray's end point is a *hit*, a voxel a ray passes through
is a *miss*, and a hit wins over a miss. The update is ``L <- clip(L + l, L_min, L_max)`` with
``l = logit(p_hit)`` or ``logit(p_miss)`` (float32, as OctoMap stores it); a voxel is occupied
when ``L > 0``. A ray longer than ``max_range_m`` is cut there and marks free space only.
Traversal is OctoMap's Amanatides-Woo stepping, with OctoMap's float32/float64 arithmetic.

Semantics follow Asgharivaskasi & Atanasov (semantic OcTree, T-RO 2023): each voxel keeps K
class log-odds ``h`` relative to "free", stored as int8 in units of ``class_unit_logodds``. A hit
with label k does ``h_k += class_hit_step`` and ``h_j -= class_other_step`` (j != k); a miss does
``h -= class_miss_step`` for every class; an unlabelled hit (-1) leaves ``h``; all clamped to
``[class_min, class_max]``. The label is ``argmax h`` and the class probabilities are
``softmax(h * class_unit_logodds)`` (they sum to 1). When several points of one scan end in one
voxel the voxel takes the largest label among them (labelled points win over unlabelled ones).

Storage (sparse): a fixed-capacity pool of blocks of 8x8x8 voxels, found through a two-level
index. Per voxel: 4 bytes (float32 occupancy log-odds, NaN = unknown) plus K bytes (int8 class
log-odds), i.e. ``512 * (4 + K)`` bytes per allocated block (:attr:`OctoMapSpec.bytes_per_block`,
its key and free-stack entry included). The index: a dense int32 top index over *superblocks*
of 8x8x8 blocks (4 bytes per superblock of the extent, -1 = no page) and a fixed-capacity pool
of *pages*, one per superblock holding an observed block, each the 512 int32 entries of its
blocks: pool slot, ``UNKNOWN`` or ``PRUNED`` (:attr:`OctoMapSpec.bytes_per_page` = 2 KiB).
Index memory in use therefore grows with the observed region, not with the extent
(:func:`block_slots` reads both levels). Pages are allocated inside jit, bump-style, and never
freed; blocks are allocated from a free-slot stack; a block whose every voxel is clamped free
(``L == L_min`` and every ``h == class_min``) is pruned: its slot goes back to the stack and its
index entry becomes ``PRUNED``; every query answers for it exactly as for the stored block
(lossless, like OctoMap's pruning).

Voxel keys: map voxel ``k = floor(p / resolution) - origin_key`` with the floor taken in float64
exactly as OctoMap's ``coordToKey``; the map grid is OctoMap's grid shifted by whole voxels, so
``origin_m`` must be a multiple of the resolution. Voxel ``(vx, vy, vz)`` of a block sits at
offset ``vx * 64 + vy * 8 + vz`` in the block's 512 values; block ``(bx, by, bz)`` of a
superblock at the same offset in its page (coordinates modulo 8).

Layout of the work per scan: the host (:func:`prepare_scan`, NumPy) validates the points,
computes keys and OctoMap's ray set-up in IEEE float64 (XLA on the CPU contracts ``a*b+c`` into
FMA and turns ``x/y`` into ``x*(1/y)``, which would change the traversal), sorts rays by length
and pads them to a bucket size. The kernel (:func:`insert_rays_kernel`, jitted and float64
inside) steps chunks of rays over a voxel-linear per-scan window around the scan, marking
misses and hits, then allocates, updates and prunes the touched blocks. :class:`SemanticOctoMap`
is the thin shell that does both, holds the state and turns state flags into errors.

The map has an edge, OctoMap's tree has none: a ray whose end lies outside the map is clipped
at the border. Its voxels inside the map are integrated exactly as OctoMap integrates them (same
ray set-up from the true end, traversal stopped half a voxel past the map's exit) and its end is
no hit. Only ends OctoMap cannot address either (beyond its +-32768-voxel key range) are dropped.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from get_jax.pytree import pytree_dataclass, spec_dataclass

BLOCK = 8  # voxels per block edge
BLOCK_VOXELS = BLOCK**3
SUPER = 8  # blocks per superblock edge (one page of the index per superblock)
PAGE_BLOCKS = SUPER**3
_SUPER_BITS = SUPER.bit_length() - 1  # block -> superblock by a shift (SUPER a power of 2)
UNKNOWN_BLOCK = -1  # index value: block never observed
PRUNED_BLOCK = -2  # index value: every voxel clamped free (pruned, no pool slot)
NO_PAGE = -1  # top index value: no block of the superblock observed (no page)
OCTOMAP_KEY_OFFSET = 32768  # OctoMap's tree_max_val at depth 16

ERR_CAPACITY = 1  # the block pool ran out of free slots: nothing of the scan was applied
ERR_BLOCKS_PER_SCAN = 2  # the scan touched more than max_blocks_per_scan blocks: not applied
ERR_TRAVERSAL = 4  # internal: a ray outran its step bound (never expected): not applied
ERR_PAGES = 8  # the index's page pool ran out of pages: nothing of the scan was applied

_DBL_MAX = float(np.finfo(np.float64).max)


@spec_dataclass
class OctoMapSpec:
    """Static layout of the map (shapes, capacities)."""

    resolution_m: float = 0.1  # voxel edge length
    origin_m: tuple[float, float, float] = (-160.0, -105.0, -2.0)  # world corner of voxel (0,0,0)
    extent_m: tuple[float, float, float] = (320.0, 210.0, 8.0)  # size covered (rounded up)
    n_classes: int = 8  # K, number of semantic classes
    capacity_blocks: int = 65536  # block pool size (each 512 * (4 + K) bytes)
    # Index page pool size (each 512 * 4 bytes), used up to one page per superblock of the
    # extent (pool_pages): 4096 pages (8 MiB) index 2M blocks, any map up to 4096 superblocks
    # (the campus at 0.1 m has 3,300) whole.
    capacity_pages: int = 4096
    window_blocks: tuple[int, int, int] = (48, 48, 16)  # per-scan window (blocks per axis)
    max_blocks_per_scan: int = 32768  # most blocks one scan may touch
    buckets: tuple[int, ...] = (4096, 16384, 65536, 131072)  # scan sizes padded to (ascending)
    chunk_rays: int = 512  # rays stepped together (divides every bucket)
    # Touched blocks updated together. The kernel's temporaries (the window plus a group's
    # block copies) should stay under 32 MB: glibc's malloc then reuses them between calls,
    # above it maps fresh pages every call (real scan: 8,800 page faults, +20 ms at 1024).
    group_blocks: int = 512
    prune: bool = True  # prune blocks that are uniformly clamped free (lossless)
    unroll: int = 1  # traversal steps per loop turn (one scatter per turn)

    def __post_init__(self) -> None:
        if self.resolution_m <= 0:
            raise ValueError(f"resolution_m must be > 0, got {self.resolution_m}")
        snapped = np.round(np.asarray(self.origin_m) / self.resolution_m) * self.resolution_m
        if np.any(np.abs(snapped - np.asarray(self.origin_m)) > 1e-6):
            raise ValueError(f"origin_m {self.origin_m} must be a multiple of resolution_m")
        if not 1 <= self.n_classes <= 250:
            raise ValueError(f"n_classes must be in 1..250, got {self.n_classes}")
        if any(b % self.chunk_rays for b in self.buckets) or list(self.buckets) != sorted(
            self.buckets
        ):
            raise ValueError("buckets must be ascending multiples of chunk_rays")
        if self.max_blocks_per_scan % self.group_blocks:
            raise ValueError("max_blocks_per_scan must be a multiple of group_blocks")

    @property
    def origin_key(self) -> np.ndarray:
        """(3,) int64 OctoMap key (minus 32768) of the map's voxel (0, 0, 0)."""
        return np.round(np.asarray(self.origin_m) / self.resolution_m).astype(np.int64)

    @property
    def n_blocks(self) -> tuple[int, int, int]:
        """Blocks per axis of the extent."""
        edge = self.resolution_m * BLOCK
        return tuple(int(math.ceil(e / edge - 1e-9)) for e in self.extent_m)

    @property
    def n_voxels(self) -> tuple[int, int, int]:
        return tuple(n * BLOCK for n in self.n_blocks)

    @property
    def n_superblocks(self) -> tuple[int, int, int]:
        """Superblocks per axis of the top index (the last ones reach past the extent)."""
        return tuple(-(-n // SUPER) for n in self.n_blocks)

    @property
    def pool_pages(self) -> int:
        """Pages in the index's page pool: ``capacity_pages``, at most one per superblock."""
        return min(self.capacity_pages, math.prod(self.n_superblocks))

    @property
    def bytes_per_block(self) -> int:
        """Bytes of one pool block: voxels, block key, free-stack entry."""
        return BLOCK_VOXELS * (4 + self.n_classes) + 3 * 4 + 4

    @property
    def bytes_per_page(self) -> int:
        """Bytes of one index page (int32 entries of a superblock's blocks)."""
        return PAGE_BLOCKS * 4


@pytree_dataclass
class OctoMapParams:
    """Sensor-model numbers (can be swept without recompiling the kernel)."""

    prob_hit: float = 0.7  # p_hit of a voxel holding an end point
    prob_miss: float = 0.4  # p_miss of a voxel a ray passes
    clamp_min: float = 0.1192  # lower clamping probability
    clamp_max: float = 0.971  # upper clamping probability
    max_range_m: float = -1.0  # rays longer than this mark free space only (< 0: unlimited)
    class_hit_step: int = 3  # h_k increase for a hit labelled k (int8 units)
    class_other_step: int = 1  # h_j decrease (j != k) for a hit labelled k
    class_miss_step: int = 2  # decrease of every h_j on a miss
    class_min: int = -10  # lower clamp of h (int8 units)
    class_max: int = 10  # upper clamp of h
    class_unit_logodds: float = 0.25  # log-odds of one int8 unit of h


def logodds_f32(p: float) -> np.float32:
    """OctoMap's ``logodds``: ``float(log(p / (1 - p)))`` computed in double."""
    return np.float32(np.log(np.float64(p) / (1.0 - np.float64(p))))


def occupancy_logodds(params: OctoMapParams) -> dict[str, np.float32]:
    """``hit``, ``miss``, ``min``, ``max`` log-odds (float32) from the probabilities."""
    return {
        "hit": logodds_f32(params.prob_hit),
        "miss": logodds_f32(params.prob_miss),
        "min": logodds_f32(params.clamp_min),
        "max": logodds_f32(params.clamp_max),
    }


@pytree_dataclass
class OctoMapState:
    """The map. ``C`` = capacity_blocks, ``K`` = n_classes, ``(SX, SY, SZ)`` = n_superblocks,
    ``Q`` = pool_pages. Read the index through :func:`block_slots`."""

    top_index: jax.Array  # (SX, SY, SZ) int32, page of each superblock, NO_PAGE = none
    pages: jax.Array  # (Q, 512) int32, pool slot of each block, UNKNOWN_BLOCK or PRUNED_BLOCK;
    # entries [n_pages, Q) unused (all UNKNOWN_BLOCK)
    n_pages: jax.Array  # () int32, pages in use (allocated bump-style, never freed)
    log_odds: jax.Array  # (C, 512) float32, occupancy log-odds per voxel, NaN = unknown
    class_logodds: jax.Array  # (C, 512, K) int8, class log-odds vs free, class_unit_logodds units
    block_key: jax.Array  # (C, 3) int32, block coordinates held by each slot, -1 for a free slot
    free_slots: jax.Array  # (C,) int32, stack of free slots; entries [0, n_free) are free
    n_free: jax.Array  # () int32, free slots left
    error: jax.Array  # () int32, ERR_* bit flags of the last insert (0: applied)
    n_scans: jax.Array  # () int32, scans applied
    pruned_log_odds: jax.Array  # () float32, log-odds every voxel of a pruned block holds (L_min)


@pytree_dataclass
class PreparedRays:
    """One scan's rays after host set-up, sorted by step count, padded to a bucket size P.

    Packed in two row-major arrays, one row per quantity (one host->device copy each, rows
    contiguous for the kernel's chunks); the properties unpack them.
    """

    key_origin: jax.Array  # (3,) int32, map voxel key of the sensor origin
    window_block0: jax.Array  # (3,) int32, map block coordinates of the window's corner
    real: jax.Array  # (7, P) float64: OctoMap's tMax (3), tDelta (3) at the start, stop_m
    ints: jax.Array  # (8, P) int32: end voxel key (3), step -1/0/1 (3), hit label, flags

    @property
    def t_max(self):  # (3, P) float64, metres along the ray
        return self.real[0:3]

    @property
    def t_delta(self):  # (3, P) float64
        return self.real[3:6]

    @property
    def stop_m(self):  # (P,) float64, traversal limit: the ray's float32 length, or for a ray
        # leaving the map the distance to the map's exit plus half a voxel, if shorter
        return self.real[6]

    @property
    def key_end(self):  # (3, P) int32, map voxel key of each ray's (cut) end, clipped to the map
        return self.ints[0:3]

    @property
    def step(self):  # (3, P) int32
        return self.ints[3:6]

    @property
    def label(self):  # (P,) int32, class of the hit (-1: none)
        return self.ints[6]

    @property
    def trace(self):  # (P,) bool, the ray has free voxels to trace (origin voxel != end voxel)
        return (self.ints[7] & 1) != 0

    @property
    def hit(self):  # (P,) bool, the end voxel is a hit (within max range and inside the map)
        return (self.ints[7] & 2) != 0

    @property
    def end_inside(self):  # (P,) bool, the (cut) end lies inside the map (else clipped)
        return (self.ints[7] & 4) != 0


def prepared_rays_shapes(bucket: int) -> list[tuple[tuple[int, ...], Any]]:
    """(shape, dtype) of each PreparedRays leaf for scans padded to ``bucket`` rays."""
    return [((3,), np.int32), ((3,), np.int32), ((7, bucket), np.float64), ((8, bucket), np.int32)]


def init_state(spec: OctoMapSpec, params: OctoMapParams | None = None) -> OctoMapState:
    """An empty map (every block unknown, every slot and page free)."""
    c, k = spec.capacity_blocks, spec.n_classes
    params = params if params is not None else OctoMapParams()
    return OctoMapState(
        top_index=jnp.full(spec.n_superblocks, NO_PAGE, jnp.int32),
        pages=jnp.full((spec.pool_pages, PAGE_BLOCKS), UNKNOWN_BLOCK, jnp.int32),
        n_pages=jnp.asarray(0, jnp.int32),
        log_odds=jnp.full((c, BLOCK_VOXELS), jnp.nan, jnp.float32),
        class_logodds=jnp.zeros((c, BLOCK_VOXELS, k), jnp.int8),
        block_key=jnp.full((c, 3), -1, jnp.int32),
        free_slots=jnp.arange(c - 1, -1, -1, dtype=jnp.int32),
        n_free=jnp.asarray(c, jnp.int32),
        error=jnp.asarray(0, jnp.int32),
        n_scans=jnp.asarray(0, jnp.int32),
        pruned_log_odds=jnp.asarray(logodds_f32(params.clamp_min), jnp.float32),
    )


def page_entries(top_index: jax.Array, block_keys: jax.Array) -> jax.Array:
    """(...,) int32 position in ``pages.reshape(-1)`` of the index entry of each block of
    ``block_keys`` (..., 3) int32 map block coordinates; -1 where its superblock has no page
    (never observed, or outside the map)."""
    # Per axis, on (...,) arrays, flat gathers promised in bounds: XLA's CPU ops over a
    # length-3 axis, its 3-D gathers and its bounds-checked gathers ran 2-4x slower (200k
    # look-ups).
    b, top_index = jnp.asarray(block_keys, jnp.int32), jnp.asarray(top_index)
    x, y, z = b[..., 0], b[..., 1], b[..., 2]
    sx, sy, sz = x >> _SUPER_BITS, y >> _SUPER_BITS, z >> _SUPER_BITS  # floor, negatives too
    n = top_index.shape
    u = lambda a: a.astype(jnp.uint32)  # noqa: E731  (a negative a is a large unsigned one)
    inside = (u(sx) < n[0]) & (u(sy) < n[1]) & (u(sz) < n[2])
    flat = jnp.where(inside, (sx * n[1] + sy) * n[2] + sz, 0)
    page = jnp.where(inside, top_index.reshape(-1).at[flat].get(mode="promise_in_bounds"), NO_PAGE)
    r = SUPER - 1
    off = ((x & r) * SUPER + (y & r)) * SUPER + (z & r)
    return jnp.where(page >= 0, page * PAGE_BLOCKS + off, -1)


def block_slots(state: OctoMapState, block_keys: jax.Array) -> jax.Array:
    """(...,) int32 index value of each block of ``block_keys`` (..., 3) int32 map block
    coordinates, through both levels: pool slot, UNKNOWN_BLOCK (also outside the map) or
    PRUNED_BLOCK."""
    e = page_entries(state.top_index, block_keys)
    slot = state.pages.reshape(-1).at[jnp.maximum(e, 0)].get(mode="promise_in_bounds")
    return jnp.where(e >= 0, slot, UNKNOWN_BLOCK)


def page_blocks(top_index: Any, pages: Any) -> tuple[np.ndarray, np.ndarray]:
    """*Host*: every entry of every page in use, page by page: ``(block_keys (n, 3) int64 map
    block coordinates, entries (n,) int32)``, ``n = 512 * pages in use``; ``pages`` may hold
    just the pages in use. Blocks past the extent (in the last superblocks) are included."""
    top = np.asarray(top_index)
    sb = np.argwhere(top >= 0)
    ids = top[tuple(sb.T)]
    g = np.stack(np.unravel_index(np.arange(PAGE_BLOCKS), (SUPER,) * 3), -1)
    keys = (sb[:, None, :] * SUPER + g[None]).reshape(-1, 3)
    return keys, np.asarray(pages)[ids].reshape(-1)


def config_to_spec_params(cfg: Any) -> tuple[OctoMapSpec, OctoMapParams]:
    """``(OctoMapSpec, OctoMapParams)`` from a mapping with ``spec`` and ``params`` entries
    (``configs/octomap/*.yaml``); lists become tuples; unknown keys raise TypeError."""
    spec = dict(cfg["spec"])
    for k in ("origin_m", "extent_m", "window_blocks", "buckets"):
        if k in spec:
            spec[k] = tuple(spec[k])
    return OctoMapSpec(**spec), OctoMapParams(**dict(cfg.get("params", {}) or {}))


# --------------------------------------------------------------------------- host set-up


@dataclasses.dataclass(frozen=True)
class ScanInfo:
    """What :func:`prepare_scan` kept and dropped (counts of input points)."""

    n_points: int
    n_used: int  # rays integrated (hit and/or free space), the clipped ones included
    n_masked: int  # valid=False
    n_nonfinite: int  # NaN or +-Inf coordinate
    n_zero_length: int  # point equal to the sensor origin
    n_outside: int  # used, but the (cut) end lies outside the map: clipped at its border, no hit
    n_truncated: int  # used, longer than max_range_m: cut there, free space only
    bucket: int
    n_unaddressable: int = 0  # end beyond OctoMap's key range (+-32768 voxels): dropped whole


def _keys_f64(spec: OctoMapSpec, coords_f32: np.ndarray) -> np.ndarray:
    """OctoMap ``coordToKey`` in float64, then shifted to map keys (int64)."""
    res_factor = 1.0 / np.float64(spec.resolution_m)
    k = np.floor(res_factor * coords_f32.astype(np.float64))
    return k.astype(np.int64) - spec.origin_key


def _aligned_empty(shape: tuple[int, ...], dtype) -> np.ndarray:
    """An uninitialised array whose data is 64-byte aligned: JAX's CPU client then uses it in
    place instead of copying it (a 7 MB ray array cost 10-30 ms to copy)."""
    dtype = np.dtype(dtype)
    n = int(np.prod(shape)) * dtype.itemsize
    raw = np.empty(n + 64, np.uint8)
    off = -raw.ctypes.data % 64
    return raw[off : off + n].view(dtype).reshape(shape)


def check_origin(spec: OctoMapSpec, origin_world: Any) -> np.ndarray:
    """(3,) float32 sensor origin, or ValueError when it is not finite or outside the map."""
    o = np.asarray(origin_world, np.float64).reshape(-1)
    if o.shape != (3,) or not np.all(np.isfinite(o)):
        raise ValueError(f"sensor origin must be 3 finite numbers, got {origin_world!r}")
    o32 = o.astype(np.float32)
    key = _keys_f64(spec, o32[None])[0]
    if np.any(key < 0) or np.any(key >= np.asarray(spec.n_voxels)):
        lo = np.asarray(spec.origin_m)
        hi = lo + np.asarray(spec.n_voxels) * spec.resolution_m
        raise ValueError(f"sensor origin {o.tolist()} lies outside the map [{lo}, {hi})")
    return o32


def prepare_scan(
    spec: OctoMapSpec,
    params: OctoMapParams,
    points_world: Any,
    origin_world: Any,
    labels: Any = None,
    valid: Any = None,
    return_order: bool = False,
) -> tuple[PreparedRays, ScanInfo] | tuple[PreparedRays, ScanInfo, np.ndarray]:
    """Validate a scan and set up OctoMap's rays (NumPy, IEEE float32/float64 as OctoMap).

    Args: points_world (P, 3) metres (taken as float32, as OctoMap's point3d), origin_world (3,),
    labels (P,) int32 in -1..K-1 or None, valid (P,) bool or None. Points that are masked,
    NaN/Inf or equal to the origin are dropped, and so are those OctoMap itself cannot address
    (an end beyond its +-32768-voxel key range). A ray whose (cut) end lies outside the map is
    clipped at the map's border: the voxels it passes inside the map are integrated as free,
    exactly as OctoMap's unbounded tree would integrate them, and its end is no hit. Counts are
    in the returned ScanInfo. Raises ValueError for a bad origin, bad shapes, labels out of
    range, a scan larger than the largest bucket, or one wider than the window.

    With ``return_order`` it also returns ``order`` (bucket,) int32: the input point of each
    padded ray (-1 for padding), so that labels computed later (inside a jitted step,
    :func:`with_labels`) can be put on the rays without a host round trip.
    """
    # Huge and non-finite coordinates are masked explicitly; silence NumPy's warnings about them.
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        rays, info, order = _prepare_scan(spec, params, points_world, origin_world, labels, valid)
    return (rays, info, order) if return_order else (rays, info)


def with_labels(rays: PreparedRays, order: jax.Array, labels: jax.Array) -> PreparedRays:
    """``rays`` with the hit label of each ray taken from ``labels`` (P,) int32 of the input
    points (``order`` from ``prepare_scan(..., return_order=True)``; -1 for padding rays).
    Traceable; labels must lie in -1..K-1 (``perception.panorama.label_points`` output)."""
    lab = jnp.where(order >= 0, labels[jnp.maximum(order, 0)], -1).astype(jnp.int32)
    return dataclasses.replace(rays, ints=rays.ints.at[6].set(lab))


def _prepare_scan(spec, params, points_world, origin_world, labels, valid):
    o = check_origin(spec, origin_world)
    pts = np.asarray(points_world)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points_world must have shape (P, 3), got {pts.shape}")
    n = pts.shape[0]
    lab = np.full(n, -1, np.int32) if labels is None else np.asarray(labels).astype(np.int32)
    if lab.shape != (n,):
        raise ValueError(f"labels must have shape ({n},), got {lab.shape}")
    if np.any((lab < -1) | (lab >= spec.n_classes)):
        raise ValueError(f"labels must lie in -1..{spec.n_classes - 1}")
    ok = np.ones(n, bool) if valid is None else np.asarray(valid, bool).reshape(-1).copy()
    if ok.shape != (n,):
        raise ValueError(f"valid must have shape ({n},), got {ok.shape}")
    if n > spec.buckets[-1]:
        raise ValueError(f"scan of {n} points exceeds the largest bucket {spec.buckets[-1]}")
    n_masked = int(n - ok.sum())
    # Rows of contiguous float32 coordinates (x, y, z), as OctoMap's point3d. Work is done
    # row-wise: NumPy reductions over a length-3 axis cost more than the arithmetic.
    p = np.array(pts.T, dtype=np.float32, order="C")
    finite = np.isfinite(p[0]) & np.isfinite(p[1]) & np.isfinite(p[2])
    n_nonfinite = int((ok & ~finite).sum())
    ok &= finite
    d = p - o[:, None]  # float32, as OctoMap's (p - origin)
    norm = np.sqrt((d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).astype(np.float64))  # no FMA
    zero = ok & (norm == 0)
    ok &= ~zero
    max_range = float(params.max_range_m)
    cut = ok & (norm > max_range) if max_range >= 0 else np.zeros(n, bool)
    if cut.any():
        # OctoMap: new_end = origin + direction.normalized() * (float) maxrange, in float32.
        c = np.flatnonzero(cut)
        p[:, c] = o[:, None] + (d[:, c] / norm[c].astype(np.float32)) * np.float32(max_range)
    # OctoMap's coordToKeyChecked in float64 (before any integer conversion can overflow).
    octo = np.floor((1.0 / np.float64(spec.resolution_m)) * p.astype(np.float64))
    within = (octo >= -OCTOMAP_KEY_OFFSET) & (octo < OCTOMAP_KEY_OFFSET)
    addressable = within[0] & within[1] & within[2]
    n_unaddressable = int((ok & ~addressable).sum())
    ok &= addressable
    octo[:, ~ok] = 0
    key_e = octo.astype(np.int32) - spec.origin_key.astype(np.int32)[:, None]  # (3, n) map keys
    nv = np.asarray(spec.n_voxels, np.int32)[:, None]
    key_c = np.clip(key_e, 0, nv - 1)  # the end clipped into the map (the window's extent)
    is_in = key_c == key_e
    inside = is_in[0] & is_in[1] & is_in[2]
    key_o = _keys_f64(spec, o[None])[0].astype(np.int32)
    dk = np.abs(key_c - key_o[:, None])
    n_steps = dk[0] + dk[1] + dk[2]  # L1 steps to the (clipped) end voxel

    # Used rays sorted by step count (a stable radix sort on small ints), padding rays first.
    sel = np.flatnonzero(ok)
    m = len(sel)
    steps = n_steps[sel]
    sel = sel[np.argsort(steps.astype(np.int16 if m and steps.max() < 32767 else np.int32),
                         kind="stable")]  # fmt: skip
    p, key_c, inside, cut = p[:, sel], key_c[:, sel], inside[sel], cut[sel]
    trace = (n_steps[sel] > 0) | ~inside  # OctoMap traces unless origin voxel == end voxel
    hit = inside & ~cut
    n_outside, n_truncated = int(m - inside.sum()), int(cut.sum())

    bucket = next(b for b in spec.buckets if b >= m)
    # Window of blocks around every voxel the scan can touch (one voxel of slack per side,
    # clipped to the map: voxels outside it are never stored).
    if m:
        lo = np.maximum(np.minimum(key_c.min(1), key_o) - 1, 0)
        hi = np.minimum(np.maximum(key_c.max(1), key_o) + 1, nv[:, 0] - 1)
    else:
        lo = hi = key_o
    b_lo, b_hi = np.floor_divide(lo, BLOCK), np.floor_divide(hi, BLOCK)
    span = b_hi - b_lo + 1
    if np.any(span > np.asarray(spec.window_blocks)):
        raise ValueError(
            f"scan spans {span.tolist()} blocks, more than window_blocks "
            f"{list(spec.window_blocks)}; set a max_range_m or enlarge window_blocks"
        )

    # OctoMap computeRayKeys set-up (only meaningful where trace), written into the rows of
    # the padded arrays.
    pad = bucket - m
    real = _aligned_empty((7, bucket), np.float64)
    ints = _aligned_empty((8, bucket), np.int32)
    real[:, :pad] = _DBL_MAX
    real[6, :pad] = 0.0
    ints[:, :pad] = 0
    ints[6, :pad] = -1
    t_max, t_delta, stop = real[0:3, pad:], real[3:6, pad:], real[6, pad:]
    de = p - o[:, None]  # float32
    length = np.sqrt((de[0] * de[0] + de[1] * de[1] + de[2] * de[2]).astype(np.float64))
    length = length.astype(np.float32)  # (float) direction.norm()
    direction = de / np.where(trace, length, np.float32(1.0))  # float32, Vector3::operator/=
    step = np.sign(direction).astype(np.int32)
    res = np.float64(spec.resolution_m)
    border = (key_o + spec.origin_key + 0.5) * res  # keyToCoord, in double
    half = np.float32(step * res * 0.5).astype(np.float64)  # (float)(step * res * 0.5)
    o64 = o.astype(np.float64)[:, None]
    moving = step != 0
    dir64 = np.where(moving, direction, np.float32(1.0)).astype(np.float64)
    np.divide(border[:, None] + half - o64, dir64, out=t_max)
    np.divide(res, np.abs(dir64), out=t_delta)
    t_max[~moving] = _DBL_MAX
    t_delta[~moving] = _DBL_MAX
    stop[:] = length
    if n_outside:
        # Stop half a voxel past the map's exit: every voxel inside is passed as OctoMap
        # passes it, at most one voxel outside (dropped), and the end's own test is kept
        # wherever the end lies within that half voxel.
        out = np.flatnonzero(~inside)
        lo_m = spec.origin_key.astype(np.float64)[:, None] * res
        hi_m = (spec.origin_key + nv[:, 0]).astype(np.float64)[:, None] * res
        s = step[:, out]
        face = np.where(s > 0, hi_m, lo_m)
        t_exit = np.where(s != 0, (face - o64) / dir64[:, out], np.inf).min(0)
        stop[out] = np.minimum(stop[out], t_exit + 0.5 * res)
    ints[0:3, pad:] = key_c
    ints[3:6, pad:] = step
    ints[6, pad:] = lab[sel]
    ints[7, pad:] = trace | (hit << 1) | (inside << 2)
    order = np.full(bucket, -1, np.int32)
    order[pad:] = sel
    rays = PreparedRays(
        key_origin=key_o,
        window_block0=b_lo.astype(np.int32),
        real=real,
        ints=ints,
    )
    info = ScanInfo(
        n_points=n,
        n_used=m,
        n_masked=n_masked,
        n_nonfinite=n_nonfinite,
        n_zero_length=int(zero.sum()),
        n_outside=n_outside,
        n_truncated=n_truncated,
        bucket=bucket,
        n_unaddressable=n_unaddressable,
    )
    return rays, info, order


# --------------------------------------------------------------------------- kernel


def _padded_window(spec: OctoMapSpec) -> tuple[int, int, int]:
    """Voxels per axis of the traversal window: its blocks plus padding (x, y: one voxel per
    side; z: eight, so that every block's z-rows are aligned 8-byte words)."""
    wb = spec.window_blocks
    return wb[0] * BLOCK + 2, wb[1] * BLOCK + 2, (wb[2] + 2) * BLOCK


def trace_window(spec: OctoMapSpec, rays: PreparedRays) -> tuple[jax.Array, jax.Array]:
    """Per-scan marks over the window: 0 untouched, 1 miss, 2 unlabelled hit, 3 + k hit with k.

    Returns ``(marks, unfinished)``: marks a flat uint8 array over the voxel-linear padded
    window (:func:`_padded_window`, x-major, z fastest), ``unfinished`` a bool that is True if a
    ray did not end within its step bound (never expected; the scan is then refused).

    Rays are stepped in chunks of ``chunk_rays`` (sorted by step count, so a chunk's rays end
    together). A traversal stays within one voxel of the box spanned by its origin and
    (clipped) end voxels: each step moves one voxel further (in L1) from the origin, so a ray
    takes at most ``|end - origin|_1 + 3`` steps, the fixed trip count of its chunk; a clipped
    ray stops within one voxel past the map (see :func:`prepare_scan`), inside the padding. A
    step is therefore one index add, and the loop body is a few fused ops on (chunk,) arrays:
    XLA on the CPU runs each op of a loop body as its own task (about 1 us each), which set
    the design (measured on the real scan: 50 ms against 270 ms with per-axis keys and a
    bounds test per step).
    """
    px, py, pz = _padded_window(spec)
    size = px * py * pz
    strides = jnp.asarray([py * pz, pz, 1], jnp.int32)
    base = rays.window_block0 * BLOCK - jnp.asarray([1, 1, BLOCK], jnp.int32)

    def lin(key):  # (3, ...) map keys -> (...) window offsets
        r = key - base.reshape((3,) + (1,) * (key.ndim - 1))
        return r[0] * strides[0] + r[1] * strides[1] + r[2]

    w_end = jnp.where(rays.end_inside, lin(rays.key_end), -1)  # -1: never reached (clipped)
    w_step = rays.step * strides[:, None]  # (3, P) int32 index step per axis
    c = spec.chunk_rays
    n_chunks = rays.real.shape[1] // c
    dk = jnp.abs(rays.key_end - rays.key_origin[:, None])
    bound = jnp.where(rays.trace, dk[0] + dk[1] + dk[2] + 3, 0)
    trips = bound.reshape(n_chunks, c).max(1)
    one = jnp.uint8(1)
    axes = jnp.arange(3)[:, None]

    def chunk(i, carry):
        win, unfinished = carry
        real = lax.dynamic_slice_in_dim(rays.real, i * c, c, axis=1)
        t, dt, stop = real[0:3], real[3:6], real[6]  # (3, c), (3, c), (c,)
        s0, s1, s2 = lax.dynamic_slice_in_dim(w_step, i * c, c, axis=1)
        end = lax.dynamic_slice_in_dim(w_end, i * c, c)
        active = lax.dynamic_slice_in_dim(rays.trace, i * c, c)
        w = jnp.broadcast_to(lin(rays.key_origin), (c,))
        win = win.at[jnp.where(active, w, size)].set(one, mode="drop")

        def body(_, st):
            w, t, active, win = st
            # OctoMap: dim = t0 < t1 ? (t0 < t2 ? 0 : 2) : (t1 < t2 ? 1 : 2)
            a01 = t[0] < t[1]
            d0 = a01 & (t[0] < t[2])
            d1 = ~a01 & (t[1] < t[2])
            dim = jnp.where(d0, 0, jnp.where(d1, 1, 2))
            t = jnp.where((dim == axes) & active, t + dt, t)
            w = jnp.where(active, w + jnp.where(d0, s0, jnp.where(d1, s1, s2)), w)
            # reached the end voxel, or past the (clipped) length: done, not marked
            tmin = jnp.minimum(jnp.minimum(t[0], t[1]), t[2])
            active &= (w != end) & (tmin <= stop)
            win = win.at[jnp.where(active, w, size)].set(one, mode="drop")
            return w, t, active, win

        w, t, active, win = lax.fori_loop(0, trips[i], body, (w, t, active, win))
        return win, unfinished | jnp.any(active)

    win, unfinished = lax.fori_loop(
        0, n_chunks, chunk, (jnp.zeros((size,), jnp.uint8), jnp.bool_(False))
    )
    hit_val = jnp.where(rays.label >= 0, rays.label + 3, 2).astype(jnp.uint8)
    win = win.at[jnp.where(rays.hit, w_end, size)].max(hit_val, mode="drop")
    return win, unfinished


def _rows_reduce(a: jax.Array, op) -> jax.Array:
    """(R,) reduction of a (R, N) array along its rows by the elementwise ``op``: halving
    while N is even, then a fold over the few columns left. XLA's CPU row reductions over
    short rows ran 3-10x slower than elementwise ops (measured on (36864, 512) uint8)."""
    while a.shape[1] > 1 and a.shape[1] % 2 == 0:
        h = a.shape[1] // 2
        a = op(a[:, :h], a[:, h:])
    r = a[:, 0]
    for j in range(1, a.shape[1]):
        r = op(r, a[:, j])
    return r


def _touched_blocks(spec: OctoMapSpec, win: jax.Array) -> jax.Array:
    """(prod(window_blocks),) bool, block-major: the window blocks holding a mark."""
    wb = spec.window_blocks
    px, py, pz = _padded_window(spec)
    v = win.reshape(px, py, pz)[1:-1, 1:-1]  # x, y padding dropped; z padding kept (aligned)
    for rows in (wb[0], wb[0] * wb[1]):  # max over a block's 8 x-voxels, then its 8 y-voxels
        v = v.reshape(rows, BLOCK, -1)
        while v.shape[1] > 1:
            h = v.shape[1] // 2
            v = jnp.maximum(v[:, :h], v[:, h:])
    v = lax.bitcast_convert_type(v.reshape(wb[0] * wb[1], pz // BLOCK, BLOCK), jnp.uint64)
    return (v[:, 1:-1] != 0).reshape(-1)


def _block_marks(spec: OctoMapSpec, win: jax.Array, tidx: jax.Array) -> jax.Array:
    """(G, 512) uint8 marks of the window blocks with block-major indices ``tidx`` (G,)."""
    wb = spec.window_blocks
    win3 = win.reshape(_padded_window(spec))
    b = jnp.stack([tidx // (wb[1] * wb[2]), (tidx // wb[2]) % wb[1], tidx % wb[2]], axis=1)
    corner = b * BLOCK + jnp.asarray([1, 1, BLOCK], jnp.int32)
    cut = jax.vmap(lambda c: lax.dynamic_slice(win3, (c[0], c[1], c[2]), (BLOCK,) * 3))
    return cut(corner).reshape(-1, BLOCK_VOXELS)


def _update_blocks(spec, params, lo, l_old, c_old, marks):
    """New (G, 512) log-odds and (G, 512, K) class log-odds of blocks from their marks."""
    miss, hit = marks == 1, marks >= 2
    upd = jnp.where(hit, lo["hit"], jnp.where(miss, lo["miss"], jnp.float32(0)))
    base = jnp.where(jnp.isnan(l_old), jnp.float32(0), l_old)
    l_new = jnp.clip(base + upd, lo["min"], lo["max"])  # float32 add then clamp, as OctoMap
    l_new = jnp.where(marks > 0, l_new, l_old)

    k = spec.n_classes
    lab = marks.astype(jnp.int32) - 3  # class of a labelled hit, else < 0
    is_k = lab[..., None] == jnp.arange(k, dtype=jnp.int32)
    labelled = (lab >= 0)[..., None]
    dc = jnp.where(
        labelled,
        jnp.where(is_k, params.class_hit_step, -params.class_other_step),
        jnp.where(miss[..., None], -params.class_miss_step, 0),
    )
    c_new = jnp.clip(c_old.astype(jnp.int32) + dc, params.class_min, params.class_max)
    return l_new, c_new.astype(jnp.int8)


def insert_rays_kernel(
    spec: OctoMapSpec, params: OctoMapParams, state: OctoMapState, rays: PreparedRays
) -> tuple[OctoMapState, dict[str, jax.Array]]:
    """Integrate one prepared scan (pure; jit it under ``jax.enable_x64(True)``).

    Implements OctoMap's once-per-scan update (hit over miss, clamped log-odds) and the
    semantic class update of the module docstring. If the pool lacks free slots, the index
    lacks free pages or the scan touches more than ``max_blocks_per_scan`` blocks, nothing is
    applied and ``state.error`` carries ``ERR_CAPACITY`` / ``ERR_PAGES`` /
    ``ERR_BLOCKS_PER_SCAN`` (``ERR_TRAVERSAL`` flags a ray that outran its step bound, an
    internal error never seen). Returns ``(state, aux)`` with aux ``n_touched_blocks``,
    ``n_new_blocks``, ``n_pruned_blocks`` (int32 scalars).
    """
    if not jax.config.jax_enable_x64:
        raise RuntimeError("insert_rays_kernel needs float64: trace it under jax.enable_x64(True)")
    lo = {
        "hit": _logodds_jnp(params.prob_hit),
        "miss": _logodds_jnp(params.prob_miss),
        "min": _logodds_jnp(params.clamp_min),
        "max": _logodds_jnp(params.clamp_max),
    }
    c_min = jnp.asarray(params.class_min).astype(jnp.int8)
    win, unfinished = trace_window(spec, rays)
    wb = tuple(int(w) for w in spec.window_blocks)
    nb = jnp.asarray(spec.n_blocks, jnp.int32)
    t_cap, g = spec.max_blocks_per_scan, spec.group_blocks

    touched = _touched_blocks(spec, win)
    n_touched = jnp.sum(touched, dtype=jnp.int32)
    tidx = jnp.nonzero(touched, size=t_cap, fill_value=0)[0].astype(jnp.int32)
    tvalid = jnp.arange(t_cap) < n_touched
    bkey = rays.window_block0 + jnp.stack(
        [tidx // (wb[1] * wb[2]), (tidx // wb[2]) % wb[1], tidx % wb[2]], axis=1
    )
    tvalid &= jnp.all((bkey >= 0) & (bkey < nb), axis=1)
    slot0 = jnp.where(tvalid, block_slots(state, bkey), 0)
    need = tvalid & (slot0 < 0)
    n_new = jnp.sum(need, dtype=jnp.int32)

    # A page for each superblock with touched blocks but none: touched blocks lie in the
    # window, so their superblocks lie in a static box of ws from sb0; new pages are numbered
    # on from n_pages in the box's order.
    ws = tuple(-(-(w + SUPER - 1) // SUPER) for w in wb)
    sb0 = rays.window_block0 // SUPER
    rel = bkey // SUPER - sb0
    rel_flat = (rel[:, 0] * ws[1] + rel[:, 1]) * ws[2] + rel[:, 2]
    n_ws = ws[0] * ws[1] * ws[2]
    has = jnp.zeros((n_ws,), jnp.bool_).at[jnp.where(tvalid, rel_flat, n_ws)].set(True, mode="drop")
    j = jnp.arange(n_ws, dtype=jnp.int32)
    sb = sb0 + jnp.stack([j // (ws[1] * ws[2]), (j // ws[2]) % ws[1], j % ws[2]], axis=1)
    n_sb = jnp.asarray(spec.n_superblocks, jnp.int32)
    sb_flat = (sb[:, 0] * n_sb[1] + sb[:, 1]) * n_sb[2] + sb[:, 2]
    top_flat = state.top_index.reshape(-1)
    new_page = has & (top_flat[jnp.clip(sb_flat, 0, top_flat.shape[0] - 1)] == NO_PAGE)
    n_new_pages = jnp.sum(new_page, dtype=jnp.int32)
    ok = (
        (n_touched <= t_cap)
        & (n_new <= state.n_free)
        & (n_new_pages <= spec.pool_pages - state.n_pages)
        & ~unfinished
    )
    page_id = state.n_pages + jnp.cumsum(new_page, dtype=jnp.int32) - 1
    top_flat = top_flat.at[jnp.where(new_page & ok, sb_flat, top_flat.shape[0])].set(
        page_id, mode="drop"
    )
    top_index = top_flat.reshape(state.top_index.shape)
    entry = page_entries(top_index, bkey)

    pos = jnp.cumsum(need, dtype=jnp.int32) - 1
    popped = state.free_slots[jnp.clip(state.n_free - 1 - pos, 0, spec.capacity_blocks - 1)]
    slot = jnp.where(need, popped, slot0)
    apply = tvalid & ok
    n_groups = jnp.where(ok, (n_touched + g - 1) // g, 0)
    cap = spec.capacity_blocks
    free_base = state.n_free - n_new

    def group(i, carry):
        log_odds, class_lo, block_key, free_slots, pages_flat, n_pruned = carry
        sl = lambda a: lax.dynamic_slice_in_dim(a, i * g, g)  # noqa: E731
        s, s0, on, bk, en, ti = sl(slot), sl(slot0), sl(apply), sl(bkey), sl(entry), sl(tidx)
        marks = _block_marks(spec, win, ti)
        l_old = jnp.where(
            (s0 == PRUNED_BLOCK)[:, None],
            lo["min"],
            jnp.where((s0 == UNKNOWN_BLOCK)[:, None], jnp.float32(jnp.nan), log_odds[s]),
        )
        c_old = jnp.where(
            (s0 == PRUNED_BLOCK)[:, None, None],
            c_min,
            jnp.where((s0 == UNKNOWN_BLOCK)[:, None, None], jnp.int8(0), class_lo[s]),
        )
        l_new, c_new = _update_blocks(spec, params, lo, l_old, c_old, marks)
        prune = on & _rows_reduce(l_new == lo["min"], jnp.logical_and)
        prune &= _rows_reduce((c_new == c_min).reshape(g, -1), jnp.logical_and) & spec.prune
        keep = on & ~prune
        # A freed slot is cleared (NaN / 0), so the state stays canonical (save/load exact).
        w = jnp.where(on, s, cap)
        log_odds = log_odds.at[w].set(
            jnp.where(keep[:, None], l_new, jnp.float32(jnp.nan)), mode="drop"
        )
        class_lo = class_lo.at[w].set(jnp.where(keep[:, None, None], c_new, 0), mode="drop")
        block_key = block_key.at[jnp.where(on, s, cap)].set(
            jnp.where(keep[:, None], bk, -1), mode="drop"
        )
        ppos = n_pruned + jnp.cumsum(prune, dtype=jnp.int32) - 1
        free_slots = free_slots.at[jnp.where(prune, free_base + ppos, cap)].set(s, mode="drop")
        pages_flat = pages_flat.at[jnp.where(on, en, pages_flat.shape[0])].set(
            jnp.where(prune, PRUNED_BLOCK, s), mode="drop"
        )
        n_pruned = n_pruned + jnp.sum(prune, dtype=jnp.int32)
        return log_odds, class_lo, block_key, free_slots, pages_flat, n_pruned

    carry = (
        state.log_odds,
        state.class_logodds,
        state.block_key,
        state.free_slots,
        state.pages.reshape(-1),
        jnp.int32(0),
    )
    log_odds, class_lo, block_key, free_slots, pages_flat, n_pruned = lax.fori_loop(
        0, n_groups, group, carry
    )
    error = (
        jnp.where(n_touched > t_cap, ERR_BLOCKS_PER_SCAN, 0)
        | jnp.where(n_new > state.n_free, ERR_CAPACITY, 0)
        | jnp.where(unfinished, ERR_TRAVERSAL, 0)
        | jnp.where(n_new_pages > spec.pool_pages - state.n_pages, ERR_PAGES, 0)
    )
    new_state = OctoMapState(
        top_index=top_index,
        pages=pages_flat.reshape(state.pages.shape),
        n_pages=jnp.where(ok, state.n_pages + n_new_pages, state.n_pages).astype(jnp.int32),
        log_odds=log_odds,
        class_logodds=class_lo,
        block_key=block_key,
        free_slots=free_slots,
        n_free=jnp.where(ok, free_base + n_pruned, state.n_free).astype(jnp.int32),
        error=error.astype(jnp.int32),
        n_scans=state.n_scans + ok.astype(jnp.int32),
        pruned_log_odds=jnp.where(ok, lo["min"], state.pruned_log_odds),
    )
    aux = {
        "n_touched_blocks": n_touched,
        "n_new_blocks": jnp.where(ok, n_new, 0),
        "n_pruned_blocks": n_pruned,
    }
    return new_state, aux


def _logodds_jnp(p: jax.Array) -> jax.Array:
    """OctoMap's logodds in float64, stored as float32."""
    p = jnp.asarray(p, jnp.float64)
    return jnp.log(p / (1.0 - p)).astype(jnp.float32)


# --------------------------------------------------------------------------- shell


def _insert_impl(spec, params, state, rays):
    return insert_rays_kernel(spec, params, state, rays)


_insert_jit = jax.jit(_insert_impl, static_argnums=0, donate_argnums=2)


class OctoMapError(RuntimeError):
    """The map refused a scan (block or page capacity, per-scan limits); the map is unchanged."""


def insert_scan(
    spec: OctoMapSpec,
    params: OctoMapParams,
    state: OctoMapState,
    points_world: Any,
    origin_world: Any,
    labels: Any = None,
    valid: Any = None,
) -> tuple[OctoMapState, ScanInfo, dict[str, int]]:
    """Jitted entry: validate, pad to a bucket, integrate. ``state`` is donated (do not reuse).

    Returns ``(new_state, info, aux)``. Raises ValueError for bad input (see
    :func:`prepare_scan`) and :class:`OctoMapError` when the block or page pool is full or the
    scan touches too many blocks; in that case nothing was applied and ``exc.state`` holds the
    unchanged map.
    """
    rays, info = prepare_scan(spec, params, points_world, origin_world, labels, valid)
    params64 = _params_f64(params)
    with jax.enable_x64(True):
        new_state, aux = _insert_jit(spec, params64, state, rays)
    err = int(new_state.error)
    if err:
        exc = OctoMapError(error_message(spec, err, int(aux["n_touched_blocks"])))
        exc.state = new_state
        raise exc
    return new_state, info, {k: int(v) for k, v in aux.items()}


def error_message(spec: OctoMapSpec, err: int, n_touched_blocks: int) -> str:
    """Why a scan was refused, from the kernel's ``state.error`` flags."""
    reasons = []
    if err & ERR_CAPACITY:
        reasons.append(
            f"block pool exhausted ({spec.capacity_blocks} blocks): raise capacity_blocks"
        )
    if err & ERR_PAGES:
        reasons.append(
            f"index page pool exhausted ({spec.pool_pages} pages of {PAGE_BLOCKS} blocks): "
            "raise capacity_pages"
        )
    if err & ERR_BLOCKS_PER_SCAN:
        reasons.append(
            f"scan touched {n_touched_blocks} blocks, more than "
            f"max_blocks_per_scan={spec.max_blocks_per_scan}"
        )
    if err & ERR_TRAVERSAL:
        reasons.append("internal error: a ray outran its traversal step bound")
    return "scan not integrated: " + "; ".join(reasons)


def _params_f64(params: OctoMapParams) -> OctoMapParams:
    """Params as NumPy scalars with fixed dtypes, so jit sees the same avals every call."""
    f = {
        "prob_hit",
        "prob_miss",
        "clamp_min",
        "clamp_max",
        "max_range_m",
        "class_unit_logodds",
    }
    return OctoMapParams(
        **{
            k.name: (np.float64 if k.name in f else np.int32)(getattr(params, k.name))
            for k in dataclasses.fields(params)
        }
    )


class SemanticOctoMap:
    """Thin stateful shell around the pure kernels: holds spec, params and state.

    ``m = SemanticOctoMap(spec, params); m.insert(points_world, origin_world, labels)``.
    A refused scan raises and leaves ``m.state`` as it was.
    """

    def __init__(self, spec: OctoMapSpec, params: OctoMapParams | None = None, state=None):
        self.spec = spec
        self.params = params if params is not None else OctoMapParams()
        self.state = state if state is not None else init_state(spec, self.params)

    def insert(self, points_world, origin_world, labels=None, valid=None) -> ScanInfo:
        try:
            self.state, info, self.last_aux = insert_scan(
                self.spec, self.params, self.state, points_world, origin_world, labels, valid
            )
        except OctoMapError as exc:
            self.state = exc.state
            raise
        return info
