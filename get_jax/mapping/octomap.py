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

Storage (two-level sparse): a dense int32 coarse index over blocks of 8x8x8 voxels and a
fixed-capacity pool of blocks. Per voxel: 4 bytes (float32 occupancy log-odds, NaN = unknown)
plus K bytes (int8 class log-odds), i.e. ``512 * (4 + K)`` bytes per allocated block, plus 4 bytes
of index per block of the extent. Blocks are allocated inside jit from a free-slot stack; a
block whose every voxel is clamped free (``L == L_min`` and every ``h == class_min``) is pruned:
its slot goes back to the stack and its index entry becomes ``PRUNED``; every query answers for
it exactly as for the stored block (lossless, like OctoMap's pruning).

Voxel keys: map voxel ``k = floor(p / resolution) - origin_key`` with the floor taken in float64
exactly as OctoMap's ``coordToKey``; the map grid is OctoMap's grid shifted by whole voxels, so
``origin_m`` must be a multiple of the resolution. Voxel ``(vx, vy, vz)`` of a block sits at
offset ``vx * 64 + vy * 8 + vz`` in the block's 512 values.

Layout of the work per scan: the host (:func:`prepare_scan`, NumPy) validates the points,
computes keys and OctoMap's ray set-up in IEEE float64 (XLA on the CPU contracts ``a*b+c`` into
FMA and turns ``x/y`` into ``x*(1/y)``, which would change the traversal), sorts rays by length
and pads them to a bucket size. The kernel (:func:`insert_rays_kernel`, jitted and float64
inside) steps chunks of rays, scatters miss/hit marks into a per-scan window of blocks around
the scan, then allocates, updates and prunes the touched blocks. :class:`SemanticOctoMap` is
the thin shell that does both, holds the state and turns state flags into errors.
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
UNKNOWN_BLOCK = -1  # index value: block never observed
PRUNED_BLOCK = -2  # index value: every voxel clamped free (pruned, no pool slot)
OCTOMAP_KEY_OFFSET = 32768  # OctoMap's tree_max_val at depth 16

ERR_CAPACITY = 1  # the block pool ran out of free slots: nothing of the scan was applied
ERR_BLOCKS_PER_SCAN = 2  # the scan touched more than max_blocks_per_scan blocks: not applied

_DBL_MAX = float(np.finfo(np.float64).max)


@spec_dataclass
class OctoMapSpec:
    """Static layout of the map (shapes, capacities)."""

    resolution_m: float = 0.1  # voxel edge length
    origin_m: tuple[float, float, float] = (-160.0, -105.0, -2.0)  # world corner of voxel (0,0,0)
    extent_m: tuple[float, float, float] = (320.0, 210.0, 8.0)  # size covered (rounded up)
    n_classes: int = 8  # K, number of semantic classes
    capacity_blocks: int = 65536  # block pool size (each 512 * (4 + K) bytes)
    window_blocks: tuple[int, int, int] = (48, 48, 16)  # per-scan window (blocks per axis)
    max_blocks_per_scan: int = 32768  # most blocks one scan may touch
    buckets: tuple[int, ...] = (4096, 16384, 65536, 131072)  # scan sizes padded to (ascending)
    chunk_rays: int = 512  # rays stepped together (divides every bucket)
    group_blocks: int = 1024  # touched blocks updated together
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
        """Blocks per axis of the coarse index."""
        edge = self.resolution_m * BLOCK
        return tuple(int(math.ceil(e / edge - 1e-9)) for e in self.extent_m)

    @property
    def n_voxels(self) -> tuple[int, int, int]:
        return tuple(n * BLOCK for n in self.n_blocks)

    @property
    def bytes_per_block(self) -> int:
        return BLOCK_VOXELS * (4 + self.n_classes) + 3 * 4 + 4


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
    """The map. ``C`` = capacity_blocks, ``K`` = n_classes, ``(BX, BY, BZ)`` = n_blocks."""

    index: jax.Array  # (BX, BY, BZ) int32, pool slot of each block, UNKNOWN_BLOCK or PRUNED_BLOCK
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

    Packed in two arrays (one host->device copy each); the properties unpack them.
    """

    key_origin: jax.Array  # (3,) int32, map voxel key of the sensor origin
    window_block0: jax.Array  # (3,) int32, map block coordinates of the window's corner
    real: jax.Array  # (P, 7) float64: OctoMap's tMax (3), tDelta (3) at the start, ray length
    ints: jax.Array  # (P, 8) int32: end voxel key (3), step -1/0/1 (3), hit label, flags

    @property
    def t_max(self):  # (P, 3) float64, metres along the ray
        return self.real[:, 0:3]

    @property
    def t_delta(self):  # (P, 3) float64
        return self.real[:, 3:6]

    @property
    def length_m(self):  # (P,) float64, ray length (a float32 value, as OctoMap uses)
        return self.real[:, 6]

    @property
    def key_end(self):  # (P, 3) int32, map voxel key of each ray's (possibly cut) end
        return self.ints[:, 0:3]

    @property
    def step(self):  # (P, 3) int32
        return self.ints[:, 3:6]

    @property
    def label(self):  # (P,) int32, class of the hit (-1: none)
        return self.ints[:, 6]

    @property
    def trace(self):  # (P,) bool, the ray has free voxels to trace (origin voxel != end voxel)
        return (self.ints[:, 7] & 1) != 0

    @property
    def hit(self):  # (P,) bool, the end voxel is a hit (valid ray within max range)
        return (self.ints[:, 7] & 2) != 0


def init_state(spec: OctoMapSpec, params: OctoMapParams | None = None) -> OctoMapState:
    """An empty map (every block unknown, every slot free)."""
    c, k = spec.capacity_blocks, spec.n_classes
    params = params if params is not None else OctoMapParams()
    return OctoMapState(
        index=jnp.full(spec.n_blocks, UNKNOWN_BLOCK, jnp.int32),
        log_odds=jnp.full((c, BLOCK_VOXELS), jnp.nan, jnp.float32),
        class_logodds=jnp.zeros((c, BLOCK_VOXELS, k), jnp.int8),
        block_key=jnp.full((c, 3), -1, jnp.int32),
        free_slots=jnp.arange(c - 1, -1, -1, dtype=jnp.int32),
        n_free=jnp.asarray(c, jnp.int32),
        error=jnp.asarray(0, jnp.int32),
        n_scans=jnp.asarray(0, jnp.int32),
        pruned_log_odds=jnp.asarray(logodds_f32(params.clamp_min), jnp.float32),
    )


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
    n_used: int
    n_masked: int  # valid=False
    n_nonfinite: int  # NaN or +-Inf coordinate
    n_zero_length: int  # point equal to the sensor origin
    n_outside: int  # end point (after max-range cut) outside the map extent
    n_truncated: int  # longer than max_range_m: free space only
    bucket: int


def _keys_f64(spec: OctoMapSpec, coords_f32: np.ndarray) -> np.ndarray:
    """OctoMap ``coordToKey`` in float64, then shifted to map keys (int64)."""
    res_factor = 1.0 / np.float64(spec.resolution_m)
    k = np.floor(res_factor * coords_f32.astype(np.float64))
    return k.astype(np.int64) - spec.origin_key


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
) -> tuple[PreparedRays, ScanInfo]:
    """Validate a scan and set up OctoMap's rays (NumPy, IEEE float32/float64 as OctoMap).

    Args: points_world (P, 3) metres (taken as float32, as OctoMap's point3d), origin_world (3,),
    labels (P,) int32 in -1..K-1 or None, valid (P,) bool or None. Points that are masked,
    NaN/Inf, equal to the origin, or whose (cut) end lies outside the map are dropped whole
    (counted in the returned ScanInfo). Raises ValueError for a bad origin, bad shapes, labels
    out of range, a scan larger than the largest bucket, or one wider than the window.
    """
    # Huge and non-finite coordinates are masked explicitly; silence NumPy's warnings about them.
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        return _prepare_scan(spec, params, points_world, origin_world, labels, valid)


def _prepare_scan(spec, params, points_world, origin_world, labels, valid):
    o = check_origin(spec, origin_world)
    pts = np.asarray(points_world)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points_world must have shape (P, 3), got {pts.shape}")
    n = pts.shape[0]
    with np.errstate(over="ignore", invalid="ignore"):
        pts = pts.astype(np.float32)
    lab = np.full(n, -1, np.int32) if labels is None else np.asarray(labels).astype(np.int32)
    if lab.shape != (n,):
        raise ValueError(f"labels must have shape ({n},), got {lab.shape}")
    if np.any((lab < -1) | (lab >= spec.n_classes)):
        raise ValueError(f"labels must lie in -1..{spec.n_classes - 1}")
    ok = np.ones(n, bool) if valid is None else np.asarray(valid, bool).reshape(-1).copy()
    if ok.shape != (n,):
        raise ValueError(f"valid must have shape ({n},), got {ok.shape}")
    n_masked = int(n - ok.sum())
    finite = np.all(np.isfinite(pts), axis=1)
    n_nonfinite = int((ok & ~finite).sum())
    ok &= finite
    pts = np.where(ok[:, None], pts, o[None])

    d = pts - o  # float32, as OctoMap's (p - origin)
    norm_sq = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2]  # float32, no FMA
    norm = np.sqrt(norm_sq.astype(np.float64))  # Vector3::norm() -> double
    zero = ok & (norm == 0)
    ok &= ~zero
    max_range = float(params.max_range_m)
    within = (max_range < 0) | (norm <= max_range)
    cut = ok & ~within
    # OctoMap: new_end = origin + direction.normalized() * (float) maxrange, in float32.
    with np.errstate(invalid="ignore", divide="ignore"):
        unit = d / np.where(norm > 0, norm, 1.0).astype(np.float32)[:, None]
        new_end = o + unit * np.float32(max_range)
    end = np.where(cut[:, None], new_end, pts).astype(np.float32)

    key_o = _keys_f64(spec, o[None])[0]
    key_e = _keys_f64(spec, end)
    inside = np.all((key_e >= 0) & (key_e < np.asarray(spec.n_voxels)), axis=1)
    n_outside = int((ok & ~inside).sum())
    ok &= inside
    hit = ok & within
    trace = ok & np.any(key_e != key_o, axis=1)

    n_used = int(ok.sum())
    bucket = next((b for b in spec.buckets if b >= n), None)
    if bucket is None:
        raise ValueError(f"scan of {n} points exceeds the largest bucket {spec.buckets[-1]}")

    # Window of blocks around every voxel the scan can touch (one voxel of slack per side).
    if n_used:
        # Slack clipped to the map: voxels outside it are never stored.
        lo = np.maximum(np.minimum(key_e[ok].min(0), key_o) - 1, 0)
        hi = np.minimum(np.maximum(key_e[ok].max(0), key_o) + 1, np.asarray(spec.n_voxels) - 1)
    else:
        lo = hi = key_o
    b_lo, b_hi = np.floor_divide(lo, BLOCK), np.floor_divide(hi, BLOCK)
    span = b_hi - b_lo + 1
    if np.any(span > np.asarray(spec.window_blocks)):
        raise ValueError(
            f"scan spans {span.tolist()} blocks, more than window_blocks "
            f"{list(spec.window_blocks)}; set a max_range_m or enlarge window_blocks"
        )

    # OctoMap computeRayKeys set-up (only meaningful where trace).
    de = end - o  # float32
    len_sq = de[:, 0] * de[:, 0] + de[:, 1] * de[:, 1] + de[:, 2] * de[:, 2]
    length = np.sqrt(len_sq.astype(np.float64)).astype(np.float32)  # (float) direction.norm()
    safe_len = np.where(trace, length, np.float32(1.0))
    direction = de / safe_len[:, None]  # float32 division, as Vector3::operator/=
    step = np.sign(direction).astype(np.int32)
    res = np.float64(spec.resolution_m)
    key_o_octo = key_o + spec.origin_key  # OctoMap key minus 32768
    border = (key_o_octo.astype(np.float64) + 0.5) * res  # keyToCoord
    half = np.float32(step * res * 0.5).astype(np.float64)  # (float)(step * res * 0.5)
    voxel_border = border[None, :] + half
    dir64 = direction.astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_max = np.where(step != 0, (voxel_border - np.float64(o)[None]) / dir64, _DBL_MAX)
        t_delta = np.where(step != 0, res / np.abs(dir64), _DBL_MAX)
    n_steps = np.where(trace, np.abs(key_e - key_o).sum(1), -1)

    # Stable radix sort on small ints; padding rays (no trace, no hit) go first.
    n_steps = n_steps.astype(np.int16 if n_steps.max(initial=0) < 32767 else np.int32)
    order = np.argsort(n_steps, kind="stable")
    pad = bucket - n
    real = np.empty((n, 7), np.float64)
    real[:, 0:3], real[:, 3:6], real[:, 6] = t_max, t_delta, length
    ints = np.empty((n, 8), np.int32)
    ints[:, 0:3], ints[:, 3:6], ints[:, 6] = key_e, step, lab
    ints[:, 7] = trace.astype(np.int32) | (hit.astype(np.int32) << 1)
    real_p = np.empty((bucket, 7), np.float64)
    ints_p = np.empty((bucket, 8), np.int32)
    real_p[:pad] = (_DBL_MAX,) * 6 + (0.0,)
    ints_p[:pad] = (0, 0, 0, 0, 0, 0, -1, 0)
    real_p[pad:] = real[order]
    ints_p[pad:] = ints[order]
    rays = PreparedRays(
        key_origin=key_o.astype(np.int32),
        window_block0=b_lo.astype(np.int32),
        real=real_p,
        ints=ints_p,
    )
    info = ScanInfo(
        n_points=n,
        n_used=n_used,
        n_masked=n_masked,
        n_nonfinite=n_nonfinite,
        n_zero_length=int(zero.sum()),
        n_outside=n_outside,
        n_truncated=int(cut.sum() - (cut & ~inside).sum()),
        bucket=bucket,
    )
    return rays, info


# --------------------------------------------------------------------------- kernel


def _window_index(spec: OctoMapSpec, rays: PreparedRays, key: jax.Array, on: jax.Array):
    """Flat block-major window offsets of (..., 3) map keys; masked-off keys map past the end."""
    wb = jnp.asarray(spec.window_blocks, jnp.int32)
    rel = key - rays.window_block0 * BLOCK
    b, v = rel >> 3, rel & 7
    inside = jnp.all((rel >= 0) & (b < wb), axis=-1)
    flat_b = (b[..., 0] * wb[1] + b[..., 1]) * wb[2] + b[..., 2]
    flat = flat_b * BLOCK_VOXELS + v[..., 0] * 64 + v[..., 1] * 8 + v[..., 2]
    size = int(np.prod(spec.window_blocks)) * BLOCK_VOXELS
    return jnp.where(on & inside, flat, size)


def trace_window(spec: OctoMapSpec, rays: PreparedRays) -> jax.Array:
    """Per-scan marks over the window: 0 untouched, 1 miss, 2 unlabelled hit, 3 + k hit with k.

    Returns a flat (prod(window_blocks) * 512,) uint8 array, block-major.
    """
    size = int(np.prod(spec.window_blocks)) * BLOCK_VOXELS
    c = spec.chunk_rays
    n_chunks = rays.real.shape[0] // c
    one = jnp.uint8(1)

    def chunk(i, win):
        chunk_rays = PreparedRays(
            rays.key_origin,
            rays.window_block0,
            lax.dynamic_slice_in_dim(rays.real, i * c, c),
            lax.dynamic_slice_in_dim(rays.ints, i * c, c),
        )
        key_end, t_delta, step = chunk_rays.key_end, chunk_rays.t_delta, chunk_rays.step
        length, active = chunk_rays.length_m, chunk_rays.trace
        cur = jnp.broadcast_to(rays.key_origin, (c, 3))
        win = win.at[_window_index(spec, rays, cur, active)].set(one, mode="drop")

        def cond(s):
            return jnp.any(s[2])

        def body(s):
            cur, t_max, active, win = s
            idx = []
            for _ in range(spec.unroll):  # several steps per loop turn, one scatter
                t0, t1, t2 = t_max[:, 0], t_max[:, 1], t_max[:, 2]
                dim = jnp.where(t0 < t1, jnp.where(t0 < t2, 0, 2), jnp.where(t1 < t2, 1, 2))
                pick = (dim[:, None] == jnp.arange(3)) & active[:, None]
                cur = cur + jnp.where(pick, step, 0)
                t_max = jnp.where(pick, t_max + t_delta, t_max)
                reached = jnp.all(cur == key_end, axis=1)
                too_far = jnp.min(t_max, axis=1) > length
                active = active & ~reached & ~too_far
                idx.append(_window_index(spec, rays, cur, active))
            win = win.at[jnp.concatenate(idx)].set(one, mode="drop")
            return cur, t_max, active, win

        return lax.while_loop(cond, body, (cur, chunk_rays.t_max, active, win))[3]

    win = lax.fori_loop(0, n_chunks, chunk, jnp.zeros((size,), jnp.uint8))
    hit_val = jnp.where(rays.label >= 0, rays.label + 3, 2).astype(jnp.uint8)
    return win.at[_window_index(spec, rays, rays.key_end, rays.hit)].max(hit_val, mode="drop")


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
    semantic class update of the module docstring. If the pool lacks free slots or the scan
    touches more than ``max_blocks_per_scan`` blocks, nothing is applied and ``state.error``
    carries ``ERR_CAPACITY`` / ``ERR_BLOCKS_PER_SCAN``. Returns ``(state, aux)`` with aux
    ``n_touched_blocks``, ``n_new_blocks``, ``n_pruned_blocks`` (int32 scalars).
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
    win = trace_window(spec, rays).reshape(-1, BLOCK_VOXELS)
    wb = tuple(int(w) for w in spec.window_blocks)
    nb = jnp.asarray(spec.n_blocks, jnp.int32)
    t_cap, g = spec.max_blocks_per_scan, spec.group_blocks

    touched = jnp.any(win != 0, axis=1)
    n_touched = jnp.sum(touched, dtype=jnp.int32)
    tidx = jnp.nonzero(touched, size=t_cap, fill_value=0)[0].astype(jnp.int32)
    tvalid = jnp.arange(t_cap) < n_touched
    bkey = rays.window_block0 + jnp.stack(
        [tidx // (wb[1] * wb[2]), (tidx // wb[2]) % wb[1], tidx % wb[2]], axis=1
    )
    tvalid &= jnp.all((bkey >= 0) & (bkey < nb), axis=1)
    bflat = (bkey[:, 0] * nb[1] + bkey[:, 1]) * nb[2] + bkey[:, 2]
    index_flat = state.index.reshape(-1)
    slot0 = jnp.where(tvalid, index_flat[jnp.clip(bflat, 0, index_flat.shape[0] - 1)], 0)
    need = tvalid & (slot0 < 0)
    n_new = jnp.sum(need, dtype=jnp.int32)
    ok = (n_touched <= t_cap) & (n_new <= state.n_free)
    pos = jnp.cumsum(need, dtype=jnp.int32) - 1
    popped = state.free_slots[jnp.clip(state.n_free - 1 - pos, 0, spec.capacity_blocks - 1)]
    slot = jnp.where(need, popped, slot0)
    apply = tvalid & ok
    n_groups = jnp.where(ok, (n_touched + g - 1) // g, 0)
    cap = spec.capacity_blocks
    free_base = state.n_free - n_new

    def group(i, carry):
        log_odds, class_lo, block_key, free_slots, index_flat, n_pruned = carry
        sl = lambda a: lax.dynamic_slice_in_dim(a, i * g, g)  # noqa: E731
        s, s0, on, bk, bf, ti = sl(slot), sl(slot0), sl(apply), sl(bkey), sl(bflat), sl(tidx)
        marks = win[ti]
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
        prune = on & jnp.all(l_new == lo["min"], axis=1)
        prune &= jnp.all(c_new == c_min, axis=(1, 2)) & spec.prune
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
        index_flat = index_flat.at[jnp.where(on, bf, index_flat.shape[0])].set(
            jnp.where(prune, PRUNED_BLOCK, s), mode="drop"
        )
        n_pruned = n_pruned + jnp.sum(prune, dtype=jnp.int32)
        return log_odds, class_lo, block_key, free_slots, index_flat, n_pruned

    carry = (
        state.log_odds,
        state.class_logodds,
        state.block_key,
        state.free_slots,
        index_flat,
        jnp.int32(0),
    )
    log_odds, class_lo, block_key, free_slots, index_flat, n_pruned = lax.fori_loop(
        0, n_groups, group, carry
    )
    error = jnp.where(n_touched > t_cap, ERR_BLOCKS_PER_SCAN, 0) | jnp.where(
        n_new > state.n_free, ERR_CAPACITY, 0
    )
    new_state = OctoMapState(
        index=index_flat.reshape(state.index.shape),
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
    """The map refused a scan (capacity or per-scan limits); the map is unchanged."""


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
    :func:`prepare_scan`) and :class:`OctoMapError` when the pool is full or the scan touches
    too many blocks; in that case nothing was applied and ``exc.state`` holds the unchanged map.
    """
    rays, info = prepare_scan(spec, params, points_world, origin_world, labels, valid)
    params64 = _params_f64(params)
    with jax.enable_x64(True):
        new_state, aux = _insert_jit(spec, params64, state, rays)
    err = int(new_state.error)
    if err:
        reasons = []
        if err & ERR_CAPACITY:
            reasons.append(
                f"block pool exhausted ({spec.capacity_blocks} blocks): raise capacity_blocks"
            )
        if err & ERR_BLOCKS_PER_SCAN:
            reasons.append(
                f"scan touched {int(aux['n_touched_blocks'])} blocks, more than "
                f"max_blocks_per_scan={spec.max_blocks_per_scan}"
            )
        exc = OctoMapError("scan not integrated: " + "; ".join(reasons))
        exc.state = new_state
        raise exc
    return new_state, info, {k: int(v) for k, v in aux.items()}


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
