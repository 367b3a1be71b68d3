"""Exact signed Euclidean distance field (ESDF) in a fixed-size window around the robot.

DESIGN §4.6: a window of ``spec.size_cells`` cells (2-D ``(X, Y)``, optionally 3-D ``(X, Y, Z)``)
centred on the robot, cut from the obstacle projection of the map and rebuilt once the robot has
moved ``params.rebuild_distance_m`` (or on request) so that new dynamic obstacles enter.

Conventions
-----------
- Grids are indexed ``[ix, iy(, iz)]``; axis 0 = world x, axis 1 = world y (axis 2 = world z).
  Cell ``i`` has its centre at ``origin + (i + 0.5) * resolution_m``.
- ``distance_m`` is signed: in a free cell it is ``+`` the distance from the cell centre to the
  nearest obstacle cell centre; in an obstacle cell it is ``-`` the distance to the nearest free
  cell centre. This is exactly ``res * (edt(free) - edt(obstacle))`` with
  ``scipy.ndimage.distance_transform_edt`` (the reference the tests compare against).
- Unknown cells (and cells of the window that lie outside the source grid) are obstacles when
  ``spec.unknown_is_obstacle`` and free otherwise.
- Defined results for degenerate windows: every distance is clipped to
  ``±min(params.max_distance_m, window diagonal)``. A window with no obstacle is therefore
  ``+diagonal`` everywhere (no obstacle within the window), an all-obstacle window ``-diagonal``
  everywhere. For real maps the diagonal clip never changes a value.
- Queries outside the window (or at non-finite points, or on a window that is not ``valid``)
  return ``window.outside_distance_m`` with zero gradient.

Algorithm (DESIGN §7)
---------------------
Separable exact EDT in int32 squared cell units: a sequential scan along the longest axis gives the
1-D distance to the nearest target cell; then, along each remaining axis, a windowed min-plus
``D²(y) = min_k g²(y ± k) + k²`` over offsets ``k = 1, 2, ...`` with the exact early stop
``k² ≥ max D²`` (no later offset can improve any cell). Nearly empty windows would be that
loop's worst case (it runs to the window size), so when at most 16 slices along the axis hold a
target the min-plus is done by brute force over those slices instead (also exact; chosen at run
time with ``lax.cond``). ``params.max_distance_m`` also bounds the loop.
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from get_jax.geometry import finite_xy
from get_jax.mapping.grid2d import OCCUPIED, UNKNOWN, Grid2D
from get_jax.pytree import pytree_dataclass, spec_dataclass

_UNROLL = 8  # min-plus offsets per while-loop iteration (measured: 4-8 are best on the CPU)
_SPARSE_SITES = 16  # at most this many target slices along an axis: brute-force min-plus


@spec_dataclass
class EsdfSpec:
    """Static window layout."""

    size_cells: tuple[int, ...] = (400, 400)  # (X, Y) or (X, Y, Z) cells of the window
    resolution_m: float = 0.1  # cell edge length, m (must equal the source grid's)
    unknown_is_obstacle: bool = True  # unknown cells count as obstacles (else as free)

    def __post_init__(self) -> None:
        size = tuple(int(s) for s in self.size_cells)
        if len(size) not in (2, 3):
            raise ValueError(f"EsdfSpec.size_cells must have 2 or 3 entries, got {size}")
        if min(size) < 2:
            raise ValueError(f"EsdfSpec.size_cells must be >= 2 along every axis, got {size}")
        if sum(size) > 20000:
            raise ValueError(f"EsdfSpec.size_cells {size} too large for int32 squared distances")
        if not (self.resolution_m > 0 and math.isfinite(self.resolution_m)):
            raise ValueError(f"EsdfSpec.resolution_m must be > 0, got {self.resolution_m}")
        object.__setattr__(self, "size_cells", size)
        object.__setattr__(self, "resolution_m", float(self.resolution_m))
        object.__setattr__(self, "unknown_is_obstacle", bool(self.unknown_is_obstacle))

    @property
    def ndim(self) -> int:
        return len(self.size_cells)

    @property
    def diagonal_m(self) -> float:
        """Largest distance between two cell centres of the window."""
        return self.resolution_m * math.sqrt(sum((s - 1) ** 2 for s in self.size_cells))


@pytree_dataclass
class EsdfParams:
    """Sweepable settings (no recompilation when changed)."""

    rebuild_distance_m: Any = 2.0  # () float32, rebuild once the robot is this far from the centre
    outside_distance_m: Any = 0.0  # () float32, distance returned outside the window
    max_distance_m: Any = float("inf")  # () float32, |distance| clip (inf = exact everywhere)


@pytree_dataclass
class EsdfWindow:
    """One built window."""

    distance_m: jax.Array  # (X, Y) or (X, Y, Z) float32, signed distance, m
    origin_xy_m: jax.Array  # (2,) float32, world xy of the corner of cell (0, 0), m
    origin_z_m: jax.Array  # () float32, world z of the window floor (3-D only; 0 in 2-D), m
    center_xy_m: jax.Array  # (2,) float32, world xy of the robot when the window was built, m
    valid: jax.Array  # () bool, built from a finite centre (False: every query is "outside")
    outside_distance_m: jax.Array  # () float32, value of queries outside the window, m


def empty_window(spec: EsdfSpec, params: EsdfParams) -> EsdfWindow:
    """An invalid window (every query returns the outside value; ``needs_rebuild`` is True)."""
    out = jnp.asarray(params.outside_distance_m, jnp.float32)
    return EsdfWindow(
        distance_m=jnp.full(spec.size_cells, out, jnp.float32),
        origin_xy_m=jnp.zeros(2, jnp.float32),
        origin_z_m=jnp.zeros((), jnp.float32),
        center_xy_m=jnp.zeros(2, jnp.float32),
        valid=jnp.zeros((), bool),
        outside_distance_m=out,
    )


# ---------------------------------------------------------------------------------------------
# Exact squared EDT (int32, cell units)


def _scan_1d(target: jax.Array, cap: int) -> jax.Array:
    """(L, ...) bool -> (L, ...) int32: distance along axis 0 to the nearest target, capped."""
    cap_i = jnp.int32(cap)

    def step(carry: jax.Array, rows: tuple[jax.Array, jax.Array]) -> tuple[jax.Array, jax.Array]:
        fwd_row, bwd_row = rows
        carry = jnp.where(jnp.stack([fwd_row, bwd_row]), 0, jnp.minimum(carry + 1, cap_i))
        return carry, carry

    init = jnp.full((2,) + target.shape[1:], cap_i, jnp.int32)
    _, out = lax.scan(step, init, (target, target[::-1]))
    return jnp.minimum(out[:, 0], out[::-1, 1])


def _min_plus_sparse(sq: jax.Array, axis: int, cap_sq: int, pad_value: int) -> jax.Array:
    """``D²(i) = min_j sq(j) + (i - j)²`` over the at most ``_SPARSE_SITES`` slices ``j`` along
    ``axis`` holding a finite (< cap²) value; exact when there are no more such slices."""
    n = sq.shape[axis]
    others = tuple(a for a in range(sq.ndim) if a != axis)
    has_site = jnp.any(sq < cap_sq, axis=others)
    k = min(_SPARSE_SITES, n)
    (sites,) = jnp.nonzero(has_site, size=k, fill_value=0)
    site_ok = jnp.arange(k) < jnp.sum(has_site)
    shape = [1] * sq.ndim
    shape[axis] = n
    i = jnp.arange(n, dtype=jnp.int32).reshape(shape)
    best = jnp.full(sq.shape, pad_value, jnp.int32)
    for j in range(k):
        col = jnp.where(site_ok[j], jnp.take(sq, sites[j], axis=axis), pad_value)
        off = i - sites[j].astype(jnp.int32)
        best = jnp.minimum(best, jnp.expand_dims(col, axis) + off * off)
    return best


def _min_plus(sq: jax.Array, axis: int, pad_value: int, stop_sq: jax.Array) -> jax.Array:
    """``D²(i) = min_k sq(i+k) + k²`` along ``axis``, exact early stop at ``k² >= max D²``."""
    n = sq.shape[axis]
    pad_width = [(0, 0)] * sq.ndim
    pad_width[axis] = (n + _UNROLL, n + _UNROLL)
    padded = jnp.pad(sq, pad_width, constant_values=pad_value)
    base = n + _UNROLL

    def cond(state: tuple[jax.Array, jax.Array]) -> jax.Array:
        k, best = state
        return (k < n) & (k * k < jnp.max(best)) & (k.astype(jnp.float32) ** 2 <= stop_sq)

    def body(state: tuple[jax.Array, jax.Array]) -> tuple[jax.Array, jax.Array]:
        k, best = state
        for j in range(_UNROLL):
            kk = k + j
            up = lax.dynamic_slice_in_dim(padded, base + kk, n, axis=axis)
            down = lax.dynamic_slice_in_dim(padded, base - kk, n, axis=axis)
            best = jnp.minimum(best, jnp.minimum(up, down) + kk * kk)
        return k + _UNROLL, best

    _, best = lax.while_loop(cond, body, (jnp.int32(1), sq))
    return best


def squared_edt_cells(target: jax.Array, stop_cells: jax.Array | float = jnp.inf) -> jax.Array:
    """Exact squared Euclidean distance (int32, cells²) from every cell to the nearest target.

    ``target``: (X, Y[, Z]) bool. Cells whose nearest target lies farther than ``stop_cells``
    may get any value above ``stop_cells²`` (truncation); with no target at all every value is
    at least ``(sum(shape))²``. Equals ``scipy.ndimage.distance_transform_edt(~target)**2``.
    """
    shape = target.shape
    cap = int(sum(shape))  # > any in-window distance
    pad_value = 2 * cap * cap  # > any candidate
    scan_axis = int(np.argmax(shape))
    t = jnp.moveaxis(target, scan_axis, 0)
    g = _scan_1d(t, cap)
    sq = g * g
    stop_sq = jnp.asarray(stop_cells, jnp.float32) ** 2
    for axis in range(1, len(shape)):
        # few slices holding a target (nearly empty windows, the loop's worst case): brute force
        others = tuple(a for a in range(len(shape)) if a != axis)
        n_sites = jnp.sum(jnp.any(sq < cap * cap, axis=others))
        sq = jax.lax.cond(
            n_sites <= _SPARSE_SITES,
            lambda x, a=axis: _min_plus_sparse(x, a, cap * cap, pad_value),
            lambda x, a=axis: _min_plus(x, a, pad_value, stop_sq),
            sq,
        )
    return jnp.moveaxis(sq, 0, scan_axis)


def signed_distance_cells(obstacle: jax.Array, clip_cells: jax.Array) -> jax.Array:
    """(X, Y[, Z]) bool obstacles -> float32 signed distance in cells, clipped to ±clip_cells."""
    d_free = jnp.sqrt(squared_edt_cells(obstacle, clip_cells).astype(jnp.float32))
    d_obst = jnp.sqrt(squared_edt_cells(~obstacle, clip_cells).astype(jnp.float32))
    return jnp.minimum(d_free, clip_cells) - jnp.minimum(d_obst, clip_cells)


# ---------------------------------------------------------------------------------------------
# Building the window


def build_esdf_from_mask(
    spec: EsdfSpec,
    params: EsdfParams,
    obstacle: jax.Array,
    origin_m: jax.Array,
    center_xy_m: jax.Array,
) -> EsdfWindow:
    """Window from an obstacle mask already cut to the window.

    ``obstacle``: ``spec.size_cells`` bool. ``origin_m``: (2,) or (3,) world corner of cell 0.
    ``center_xy_m``: (2,) robot position (for the rebuild policy). A non-finite origin or centre
    gives ``valid = False`` (documented mask: all queries then return the outside value).
    """
    if tuple(obstacle.shape) != spec.size_cells:
        raise ValueError(
            f"obstacle mask shape {obstacle.shape} != spec.size_cells {spec.size_cells}"
        )
    origin_m = jnp.asarray(origin_m, jnp.float32)
    if origin_m.shape != (spec.ndim,):
        raise ValueError(f"origin_m must have shape ({spec.ndim},), got {origin_m.shape}")
    center_xy_m = jnp.asarray(center_xy_m, jnp.float32)
    if center_xy_m.shape != (2,):
        raise ValueError(f"center_xy_m must have shape (2,), got {center_xy_m.shape}")
    valid = jnp.all(jnp.isfinite(origin_m)) & jnp.all(jnp.isfinite(center_xy_m))
    res = spec.resolution_m
    clip_cells = jnp.minimum(
        jnp.asarray(params.max_distance_m, jnp.float32) / res, spec.diagonal_m / res
    )
    d = signed_distance_cells(jnp.asarray(obstacle, bool), clip_cells) * jnp.float32(res)
    out = jnp.asarray(params.outside_distance_m, jnp.float32)
    zero = jnp.zeros((), jnp.float32)
    return EsdfWindow(
        distance_m=jnp.where(valid, d, out),
        origin_xy_m=jnp.where(valid, origin_m[:2], 0.0),
        origin_z_m=jnp.where(valid, origin_m[2], zero) if spec.ndim == 3 else zero,
        center_xy_m=jnp.where(valid, center_xy_m, 0.0),
        valid=valid,
        outside_distance_m=out,
    )


def window_origin_cells(spec: EsdfSpec, grid: Grid2D, center_xy_m: jax.Array) -> jax.Array:
    """(2,) int32 grid index of the window's cell (0, 0) for a window centred at ``center_xy_m``."""
    half = jnp.array([s // 2 for s in spec.size_cells[:2]], jnp.int32)
    cell = jnp.floor((center_xy_m - grid.origin_xy_m) / grid.resolution_m).astype(jnp.int32)
    return cell - half


def build_esdf(
    spec: EsdfSpec, params: EsdfParams, grid: Grid2D, center_xy_m: jax.Array
) -> EsdfWindow:
    """2-D window of ``spec.size_cells`` centred (to the cell) on ``center_xy_m``, cut from grid.

    ``grid``: Grid2D with values int {-1 unknown, 0 free, 1 occupied} (or bool, True =
    obstacle) and ``grid.resolution_m == spec.resolution_m``. Window cells outside the grid are
    unknown. The window origin is snapped to the grid's cell lattice. A non-finite
    ``center_xy_m`` gives an invalid window (see ``build_esdf_from_mask``).
    """
    if spec.ndim != 2:
        raise ValueError("build_esdf cuts 2-D windows; use build_esdf_from_mask for 3-D")
    if not math.isclose(grid.resolution_m, spec.resolution_m, rel_tol=1e-6):
        raise ValueError(
            f"grid resolution {grid.resolution_m} m != EsdfSpec.resolution_m {spec.resolution_m} m"
        )
    if grid.values.ndim != 2:
        raise ValueError(f"grid.values must be 2-D (X, Y), got shape {grid.values.shape}")
    center_xy_m = jnp.asarray(center_xy_m, jnp.float32)
    if center_xy_m.shape != (2,):
        raise ValueError(f"center_xy_m must have shape (2,), got {center_xy_m.shape}")
    finite = jnp.all(jnp.isfinite(center_xy_m))
    safe_center = jnp.where(finite, center_xy_m, grid.origin_xy_m)
    start = window_origin_cells(spec, grid, safe_center)
    gx, gy = grid.values.shape
    ix = start[0] + jnp.arange(spec.size_cells[0], dtype=jnp.int32)
    iy = start[1] + jnp.arange(spec.size_cells[1], dtype=jnp.int32)
    inside = ((ix >= 0) & (ix < gx))[:, None] & ((iy >= 0) & (iy < gy))[None, :]
    vals = grid.values[jnp.clip(ix, 0, gx - 1)][:, jnp.clip(iy, 0, gy - 1)]
    if vals.dtype == jnp.bool_:
        known_obstacle = vals
        unknown = jnp.zeros_like(vals)
    else:
        known_obstacle = vals == OCCUPIED
        unknown = vals == UNKNOWN
    unknown = unknown | ~inside
    known_obstacle = known_obstacle & inside
    obstacle = known_obstacle | unknown if spec.unknown_is_obstacle else known_obstacle
    origin = grid.origin_xy_m + start.astype(jnp.float32) * jnp.float32(grid.resolution_m)
    origin = jnp.where(finite, origin, jnp.nan)
    return build_esdf_from_mask(spec, params, obstacle, origin, center_xy_m)


def needs_rebuild(
    params: EsdfParams, window: EsdfWindow, robot_xy_m: jax.Array, force: jax.Array | bool = False
) -> jax.Array:
    """() bool: rebuild on request, when the window is invalid, or once the robot moved
    ``params.rebuild_distance_m`` from the window's centre. A non-finite ``robot_xy_m`` never
    asks for a rebuild (there is no pose to centre on)."""
    robot_xy_m = jnp.asarray(robot_xy_m, jnp.float32)
    finite = jnp.all(jnp.isfinite(robot_xy_m))
    moved = jnp.linalg.norm(robot_xy_m - window.center_xy_m) >= params.rebuild_distance_m
    return finite & (jnp.asarray(force, bool) | ~window.valid | moved)


# ---------------------------------------------------------------------------------------------
# Queries


# XLA on the CPU splits a gather fusion whose operands exceed 512 KiB in all over two threads,
# however few values it reads; in a loop of small steps (trajectory refinement) the hand-offs
# cost more than the gathers. ``distance_strips`` cuts the grid into strips of at most 448 KiB
# (room for the fusion's other operands).
_GATHER_SPLIT_BYTES = 448 * 1024


def _interp_one(spec: EsdfSpec, window: EsdfWindow, point: jax.Array, strips=None) -> jax.Array:
    """Bi/trilinear distance at one point ((2,) or (3,) world, m)."""
    nd = spec.ndim
    res = jnp.float32(spec.resolution_m)
    origin = window.origin_xy_m if nd == 2 else jnp.append(window.origin_xy_m, window.origin_z_m)
    size = jnp.array(spec.size_cells, jnp.float32)
    rel = point - origin
    inside = window.valid & jnp.all(jnp.isfinite(point))
    inside = inside & jnp.all((rel >= 0) & (rel <= size * res))
    rel = jnp.where(inside, rel, 0.5 * res)  # keep the untaken branch finite for jax.grad
    u = jnp.clip(rel / res - 0.5, 0.0, size - 1.0)  # continuous cell-centre coordinates
    i0 = jnp.clip(jnp.floor(u), 0.0, size - 2.0)
    t = u - i0
    i0 = i0.astype(jnp.int32)
    # One 2^nd patch per point (under vmap: a single gather, not one per corner).
    if strips is None:
        patch = lax.dynamic_slice(window.distance_m, tuple(i0[a] for a in range(nd)), (2,) * nd)
    else:
        step = strips[0].shape[0] - 1  # strip k holds rows [k * step, k * step + step + 1)
        k_of = jnp.minimum(i0[0] // step, len(strips) - 1)
        patch = None
        for k, strip in enumerate(strips):
            start = (jnp.clip(i0[0] - k * step, 0, strip.shape[0] - 2),) + tuple(i0[1:])
            pk = lax.dynamic_slice(strip, start, (2,) * nd)
            patch = pk if patch is None else jnp.where(k_of == k, pk, patch)
    value = jnp.zeros((), jnp.float32)
    for corner in range(2**nd):
        bits = [(corner >> a) & 1 for a in range(nd)]
        w = jnp.prod(jnp.stack([t[a] if b else 1.0 - t[a] for a, b in enumerate(bits)]))
        value = value + w * patch[tuple(bits)]
    return jnp.where(inside, value, window.outside_distance_m)


def distance_strips(spec: EsdfSpec, window: EsdfWindow) -> tuple[jax.Array, ...]:
    """The window's distance grid cut along x into strips of at most 448 KiB that overlap by
    one row, for ``esdf_distance(..., strips=...)`` (same values; see ``_GATHER_SPLIT_BYTES``).
    Cut them once, outside a loop of lookups."""
    d = window.distance_m
    row_bytes = int(np.prod(d.shape[1:])) * d.dtype.itemsize
    rows = max(3, _GATHER_SPLIT_BYTES // row_bytes)  # rows per strip (step + 1)
    n = d.shape[0]
    if rows >= n:
        return (d,)
    step = rows - 1
    return tuple(d[k : min(k + rows, n)] for k in range(0, n - 1, step))


def esdf_distance(
    spec: EsdfSpec, window: EsdfWindow, points_m: jax.Array, strips=None
) -> jax.Array:
    """(P, 2) (or (P, 3) for a 3-D window) world points, m -> (P,) float32 signed distance, m.

    Bilinear (trilinear) between cell centres; in the outer half cell the value is held at the
    border cells' (clamped). Outside the window, at non-finite points or on an invalid window:
    ``window.outside_distance_m``. Differentiable with ``jax.grad`` (zero gradient outside).
    ``strips``: optional ``distance_strips(spec, window)`` (identical results).
    """
    points_m = jnp.asarray(points_m, jnp.float32)
    if points_m.ndim != 2 or points_m.shape[-1] != spec.ndim:
        raise ValueError(f"points must have shape (P, {spec.ndim}), got {points_m.shape}")
    return jax.vmap(lambda p: _interp_one(spec, window, p, strips))(points_m)


def esdf_distance_and_gradient(
    spec: EsdfSpec, window: EsdfWindow, points_m: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """(P, D) points -> ((P,) distance m, (P, D) gradient m/m) of ``esdf_distance``."""
    points_m = jnp.asarray(points_m, jnp.float32)
    if points_m.ndim != 2 or points_m.shape[-1] != spec.ndim:
        raise ValueError(f"points must have shape (P, {spec.ndim}), got {points_m.shape}")
    return jax.vmap(jax.value_and_grad(lambda p: _interp_one(spec, window, p)))(points_m)


# ---------------------------------------------------------------------------------------------
# Thin shell

build_esdf_jit = jax.jit(build_esdf, static_argnums=0)
build_esdf_from_mask_jit = jax.jit(build_esdf_from_mask, static_argnums=0)
esdf_distance_jit = jax.jit(esdf_distance, static_argnums=0)
esdf_distance_and_gradient_jit = jax.jit(esdf_distance_and_gradient, static_argnums=0)


def config_to_spec_params(cfg: Any) -> tuple[EsdfSpec, EsdfParams]:
    """``configs/esdf/*.yaml`` (``spec:`` and ``params:`` blocks) -> (EsdfSpec, EsdfParams)."""
    spec_cfg = dict(cfg["spec"])
    spec_cfg["size_cells"] = tuple(spec_cfg["size_cells"])
    params_cfg = {k: float(v) for k, v in dict(cfg["params"]).items()}
    return EsdfSpec(**spec_cfg), EsdfParams(**params_cfg)


class EsdfMap:
    """Host-side holder: validates inputs and rebuilds the window when the policy says so."""

    def __init__(self, spec: EsdfSpec, params: EsdfParams):
        self.spec = spec
        self.params = params
        self.window = empty_window(spec, params)

    def update(self, grid: Grid2D, robot_xy_m: Any, force: bool = False) -> tuple[EsdfWindow, bool]:
        """Rebuild around ``robot_xy_m`` if needed. Returns (window, rebuilt).

        Raises ValueError for a non-finite or mis-shaped pose or a grid of another resolution.
        """
        robot = finite_xy(robot_xy_m)
        if not np.all(np.isfinite(np.asarray(grid.origin_xy_m))):
            raise ValueError("grid.origin_xy_m must be finite")
        if not bool(needs_rebuild(self.params, self.window, robot, force)):
            return self.window, False
        self.window = build_esdf_jit(self.spec, self.params, grid, jnp.asarray(robot, jnp.float32))
        return self.window, True

    def distance(self, points_m: Any) -> jax.Array:
        return esdf_distance_jit(self.spec, self.window, jnp.asarray(points_m, jnp.float32))

    def distance_and_gradient(self, points_m: Any) -> tuple[jax.Array, jax.Array]:
        return esdf_distance_and_gradient_jit(
            self.spec, self.window, jnp.asarray(points_m, jnp.float32)
        )


__all__ = [
    "EsdfMap",
    "EsdfParams",
    "EsdfSpec",
    "EsdfWindow",
    "build_esdf",
    "build_esdf_from_mask",
    "build_esdf_jit",
    "config_to_spec_params",
    "empty_window",
    "esdf_distance",
    "esdf_distance_and_gradient",
    "needs_rebuild",
    "signed_distance_cells",
    "squared_edt_cells",
]
