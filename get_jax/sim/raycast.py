"""Exact ray casting in a :class:`~get_jax.sim.worlds.ColumnWorld` plus moving primitives.

Rays are cast in *columns*: every ray of a column shares one azimuth and has its own slope
``tan(elevation)``. One 2-D DDA walks the column's cells front to back (horizontal distance
``d``), and each height interval of a cell is tested against all the column's rays at once: the
rays that meet ``[lo, hi]`` inside the cell are exactly those whose slope lies in
``[min_d (lo - z0) / d, max_d (hi - z0) / d]`` over the cell's ``[d_enter, d_exit]``, found by
binary search in the sorted slopes. A panorama column and a LiDAR azimuth line are such columns,
so a 720x360 panorama costs 720 walks, not 259,200. The walk is hierarchical: coarse blocks with
no interval top above the lowest ray still open are skipped whole, and a column stops once every
ray is done (hit, below the ground, above the world's highest top, or out of range).

Ground (``z = 0``) hits are analytic; moving primitives (vertical cylinders and yawed boxes with
a z range) are intersected exactly per column afterwards, with a depth test. Results are exact
for the ray through each (azimuth, slope): no fixed-step marching.

This is compiled host code (numba), like A*: a sequential, branchy walk per ray that JAX on a
CPU does badly (DESIGN §7); the simulator stands in for the robot and is never exported.
"""

from __future__ import annotations

import numba
import numpy as np

FACE_SIDE, FACE_TOP, FACE_BOTTOM, FACE_GROUND = 0, 1, 2, 3
PRIM_CYLINDER, PRIM_BOX = 0, 1
_EPS = 1e-6


@numba.njit(cache=True, inline="always")
def _hit_distance(s, z0, d_en, d_ex, lo, hi):
    """Horizontal distance where the ray ``z = z0 + d * s`` enters ``[lo, hi]`` in
    ``[d_en, d_ex]``, and the face; ``(inf, -1)`` if it does not."""
    z_en = z0 + d_en * s
    if z_en >= lo and z_en <= hi:
        return d_en, FACE_SIDE
    if z_en > hi:
        if s >= 0.0:
            return np.inf, -1
        d = (hi - z0) / s
        if d <= d_ex:
            return d, FACE_TOP
        return np.inf, -1
    if s <= 0.0:
        return np.inf, -1
    d = (lo - z0) / s
    if d <= d_ex:
        return d, FACE_BOTTOM
    return np.inf, -1


@numba.njit(cache=True, inline="always")
def _test_interval(
    c,
    slopes,
    r_lo,
    z0,
    d_en,
    d_ex,
    lo,
    hi,
    cls,
    inst,
    max_range2,
    out_d,
    out_cls,
    out_inst,
    out_face,
):
    n_rows = slopes.shape[1]
    de = max(d_en, _EPS)
    a = lo - z0
    b = hi - z0
    t_min = a / d_ex if a >= 0.0 else a / de
    t_max = b / de if b >= 0.0 else b / d_ex
    if t_max < slopes[c, r_lo] or t_min > slopes[c, n_rows - 1]:
        return
    r0 = np.searchsorted(slopes[c, r_lo:], t_min) + r_lo
    r = r0
    while r < n_rows:
        s = slopes[c, r]
        if s > t_max:
            break
        d, face = _hit_distance(s, z0, d_en, d_ex, lo, hi)
        if d < out_d[c, r] and d * d * (1.0 + s * s) <= max_range2:
            out_d[c, r] = d
            out_cls[c, r] = cls
            out_inst[c, r] = inst
            out_face[c, r] = face
        r += 1


def _cast_columns(
    origin,  # (3,) float64 world xyz of the sensor
    azimuth,  # (C,) float64 world azimuth of each column, rad
    slopes,  # (C, R) float64 tan(elevation) per ray, ascending along R
    max_range_m,  # float, 3-D range limit
    world_origin,  # (2,) float64
    resolution,  # float
    ground_class,  # (nx, ny) int16
    ground_inst,  # (nx, ny) int32
    cell_start,  # (nx*ny+1,) int32
    iv_lo,
    iv_hi,  # (M,) float32
    iv_class,  # (M,) int16
    iv_inst,  # (M,) int32
    block_cells,  # int
    block_top,  # (bx, by) float32
    world_top,  # float
    prim_geom,  # (P, 8) float64: kind, cx, cy, yaw, half_x (radius), half_y, z_lo, z_hi
    prim_class,  # (P,) int32
    prim_inst,  # (P,) int32
    out_d,  # (C, R) float64 horizontal hit distance (inf = no hit), written
    out_cls,  # (C, R) int32 class (-1 none), written
    out_inst,  # (C, R) int32 instance (-1 none), written
    out_face,  # (C, R) int8 face kind (-1 none), written
):
    n_cols, n_rows = slopes.shape
    nx, ny = ground_class.shape
    ox, oy, oz = origin[0], origin[1], origin[2]
    gx0, gy0 = world_origin[0], world_origin[1]
    max_range2 = max_range_m * max_range_m
    bsz = block_cells * resolution
    for c in numba.prange(n_cols):
        for r in range(n_rows):
            out_d[c, r] = np.inf
            out_cls[c, r] = -1
            out_inst[c, r] = -1
            out_face[c, r] = -1
        ux = np.cos(azimuth[c])
        uy = np.sin(azimuth[c])
        # snap near-axis directions: a tiny component would crawl along a cell boundary
        if abs(ux) < 1e-9:
            ux = 0.0
            uy = 1.0 if uy > 0.0 else -1.0
        elif abs(uy) < 1e-9:
            uy = 0.0
            ux = 1.0 if ux > 0.0 else -1.0
        # horizontal extent of the walk: map box and range
        t_end = max_range_m
        t_start = 0.0
        px = ox - gx0
        py = oy - gy0
        wx = nx * resolution
        wy = ny * resolution
        # clip the 2-D ray to the map box [0, wx] x [0, wy]
        if abs(ux) > 1e-12:
            ta = (0.0 - px) / ux
            tb = (wx - px) / ux
            t_start = max(t_start, min(ta, tb))
            t_end = min(t_end, max(ta, tb))
        elif px < 0.0 or px >= wx:
            t_end = -1.0
        if abs(uy) > 1e-12:
            ta = (0.0 - py) / uy
            tb = (wy - py) / uy
            t_start = max(t_start, min(ta, tb))
            t_end = min(t_end, max(ta, tb))
        elif py < 0.0 or py >= wy:
            t_end = -1.0
        r_lo = 0  # lowest ray still open
        g = 0  # rays [0, g) are below the ground by now
        t = t_start
        while t < t_end:
            # rays whose ground hit lies before t are done; skip filled rays at the bottom
            while g < n_rows and slopes[c, g] < 0.0 and oz / (-slopes[c, g]) < t:
                g += 1
            if r_lo < g:
                r_lo = g
            while r_lo < n_rows and out_d[c, r_lo] < np.inf:
                r_lo += 1
            if r_lo >= n_rows:
                break
            s_lo = slopes[c, r_lo]
            if s_lo > 0.0 and oz + t * s_lo > world_top:
                break
            # current cell (probed just ahead; every pass advances t by at least _EPS)
            t_probe = t + _EPS
            qx = px + t_probe * ux
            qy = py + t_probe * uy
            ix = int(np.floor(qx / resolution))
            iy = int(np.floor(qy / resolution))
            if ix < 0 or iy < 0 or ix >= nx or iy >= ny:
                break
            # block skip
            bi = ix // block_cells
            bj = iy // block_cells
            top = block_top[bi, bj]
            # exit of the block box
            if ux > 0.0:
                tbx = ((bi + 1) * bsz - px) / ux
            elif ux < 0.0:
                tbx = (bi * bsz - px) / ux
            else:
                tbx = np.inf
            if uy > 0.0:
                tby = ((bj + 1) * bsz - py) / uy
            elif uy < 0.0:
                tby = (bj * bsz - py) / uy
            else:
                tby = np.inf
            t_bexit = min(tbx, tby, t_end)
            z_min = oz + (t if s_lo >= 0.0 else t_bexit) * s_lo
            if top < 0.0 or z_min > top:
                t = max(t_bexit, t_probe)
                continue
            # fine DDA inside the block
            if ux > 0.0:
                tdx = resolution / ux
                tmx = ((ix + 1) * resolution - px) / ux
                sx = 1
            elif ux < 0.0:
                tdx = -resolution / ux
                tmx = (ix * resolution - px) / ux
                sx = -1
            else:
                tdx = np.inf
                tmx = np.inf
                sx = 0
            if uy > 0.0:
                tdy = resolution / uy
                tmy = ((iy + 1) * resolution - py) / uy
                sy = 1
            elif uy < 0.0:
                tdy = -resolution / uy
                tmy = (iy * resolution - py) / uy
                sy = -1
            else:
                tdy = np.inf
                tmy = np.inf
                sy = 0
            tmx = max(tmx, t)
            tmy = max(tmy, t)
            while True:
                t_ex = min(tmx, tmy, t_end)
                cell = ix * ny + iy
                k0 = cell_start[cell]
                k1 = cell_start[cell + 1]
                for k in range(k0, k1):
                    _test_interval(
                        c,
                        slopes,
                        r_lo,
                        oz,
                        t,
                        t_ex,
                        iv_lo[k],
                        iv_hi[k],
                        iv_class[k],
                        iv_inst[k],
                        max_range2,
                        out_d,
                        out_cls,
                        out_inst,
                        out_face,
                    )
                t = t_ex
                if t >= t_end:
                    break
                if tmx < tmy:
                    ix += sx
                    tmx += tdx
                else:
                    iy += sy
                    tmy += tdy
                if ix < 0 or iy < 0 or ix >= nx or iy >= ny:
                    t = t_end
                    break
                if ix // block_cells != bi or iy // block_cells != bj:
                    break
            if t < t_probe:
                t = t_probe
        # ground
        for r in range(n_rows):
            s = slopes[c, r]
            if s >= 0.0 or out_d[c, r] < np.inf:
                continue
            d = oz / (-s)
            if d * d * (1.0 + s * s) > max_range2:
                continue
            gx = int(np.floor((px + d * ux) / resolution))
            gy = int(np.floor((py + d * uy) / resolution))
            if gx < 0 or gy < 0 or gx >= nx or gy >= ny:
                continue
            out_d[c, r] = d
            out_cls[c, r] = ground_class[gx, gy]
            out_inst[c, r] = ground_inst[gx, gy]
            out_face[c, r] = FACE_GROUND
        # moving primitives, exact footprint intersection + depth test
        for p in range(prim_geom.shape[0]):
            kind = prim_geom[p, 0]
            cx = prim_geom[p, 1] - ox
            cy = prim_geom[p, 2] - oy
            if kind == PRIM_CYLINDER:
                rad = prim_geom[p, 4]
                bq = cx * ux + cy * uy
                cq = cx * cx + cy * cy - rad * rad
                disc = bq * bq - cq
                if disc <= 0.0 or cq <= 0.0:
                    continue
                sq = np.sqrt(disc)
                d_en = bq - sq
                d_ex = bq + sq
            else:
                cyaw = np.cos(prim_geom[p, 3])
                syaw = np.sin(prim_geom[p, 3])
                # ray origin and direction in the box frame
                lx = -(cx * cyaw + cy * syaw)
                ly = -(-cx * syaw + cy * cyaw)
                vx = ux * cyaw + uy * syaw
                vy = -ux * syaw + uy * cyaw
                hx = prim_geom[p, 4]
                hy = prim_geom[p, 5]
                if abs(lx) <= hx and abs(ly) <= hy:
                    continue
                d_en = -np.inf
                d_ex = np.inf
                if abs(vx) > 1e-12:
                    ta = (-hx - lx) / vx
                    tb = (hx - lx) / vx
                    d_en = max(d_en, min(ta, tb))
                    d_ex = min(d_ex, max(ta, tb))
                elif abs(lx) > hx:
                    continue
                if abs(vy) > 1e-12:
                    ta = (-hy - ly) / vy
                    tb = (hy - ly) / vy
                    d_en = max(d_en, min(ta, tb))
                    d_ex = min(d_ex, max(ta, tb))
                elif abs(ly) > hy:
                    continue
                if d_en >= d_ex:
                    continue
            if d_ex <= 0.0 or d_en <= 0.0 or d_en > max_range_m:
                continue
            _test_interval(
                c,
                slopes,
                0,
                oz,
                d_en,
                d_ex,
                prim_geom[p, 6],
                prim_geom[p, 7],
                prim_class[p],
                prim_inst[p],
                max_range2,
                out_d,
                out_cls,
                out_inst,
                out_face,
            )


# Serial by default: on this 2-core machine the threaded version was 4-10x slower per call (the
# columns are short; thread start-up dominates). ``threads=True`` uses numba's pool.
cast_columns = numba.njit(cache=True)(_cast_columns)
cast_columns_threaded = numba.njit(cache=True, parallel=True)(_cast_columns)


def empty_primitives() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return np.zeros((0, 8)), np.zeros(0, np.int32), np.zeros(0, np.int32)


def cast(world, origin, azimuth, slopes, max_range_m, prims=None, threads: bool = False):
    """Cast the rays ``(azimuth[c], slopes[c, r])`` from ``origin`` in ``world``.

    Args:
      world: a :class:`~get_jax.sim.worlds.ColumnWorld`.
      origin: (3,) sensor position, world frame.
      azimuth: (C,) world azimuth per column, rad.
      slopes: (C, R) ``tan(elevation)`` per ray, ascending along R (finite).
      max_range_m: 3-D range limit.
      prims: optional ``(geom (P, 8), class (P,), instance (P,))`` moving primitives.
      threads: run the columns on numba's thread pool (serial by default).

    Returns:
      ``(d_h, cls, inst, face)``, each (C, R): horizontal hit distance in m (inf = no hit),
      class id (-1), instance id (-1) and face kind (-1). The hit point is
      ``origin + d_h * (cos az, sin az, slope)``.
    """
    azimuth = np.ascontiguousarray(azimuth, np.float64)
    slopes = np.ascontiguousarray(slopes, np.float64)
    if slopes.ndim != 2 or slopes.shape[0] != azimuth.shape[0]:
        raise ValueError(f"slopes must be (C, R) with C = {azimuth.shape[0]}, got {slopes.shape}")
    if not np.all(np.isfinite(slopes)) or np.any(np.diff(slopes, axis=1) < 0):
        raise ValueError("slopes must be finite and ascending along each column")
    if prims is None:
        prims = empty_primitives()
    geom, pcls, pinst = prims
    c, r = slopes.shape
    out_d = np.empty((c, r), np.float64)
    out_cls = np.empty((c, r), np.int32)
    out_inst = np.empty((c, r), np.int32)
    out_face = np.empty((c, r), np.int8)
    (cast_columns_threaded if threads else cast_columns)(
        np.asarray(origin, np.float64),
        azimuth,
        slopes,
        float(max_range_m),
        np.asarray(world.origin_xy_m, np.float64),
        float(world.resolution_m),
        world.ground_class,
        world.ground_inst,
        world.cell_start,
        world.iv_lo_m,
        world.iv_hi_m,
        world.iv_class,
        world.iv_inst,
        int(world.block_cells),
        world.block_top_m,
        float(world.top_m),
        np.ascontiguousarray(geom, np.float64).reshape(-1, 8),
        np.ascontiguousarray(pcls, np.int32),
        np.ascontiguousarray(pinst, np.int32),
        out_d,
        out_cls,
        out_inst,
        out_face,
    )
    return out_d, out_cls, out_inst, out_face


@numba.njit(cache=True, inline="always")
def _mix64(x):
    x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return x ^ (x >> np.uint64(31))


@numba.njit(cache=True)
def lidar_points(
    d,
    cls,
    inst,
    azimuth,
    slopes,
    origin,
    noise_m,
    min_range,
    max_range,
    n,
    keep_misses,
    out_pts,
    out_cls,
    out_inst,
):
    """Hits of the first ``n`` rays (column-major) to world points; returns the point count.

    ``noise_m`` (n,) is added to each ray's 3-D range. Misses (and returns outside
    ``[min_range, max_range]`` after noise) are dropped, or written as +inf rows when
    ``keep_misses``.
    """
    n_rows = d.shape[1]
    k = 0
    for i in range(n):
        c = i // n_rows
        r = i - c * n_rows
        dh = d[c, r]
        s = slopes[c, r]
        ok = dh < np.inf
        if ok:
            norm = np.sqrt(1.0 + s * s)
            rng3 = dh * norm + noise_m[i]
            ok = rng3 >= min_range and rng3 <= max_range
            dh = rng3 / norm
        if ok:
            out_pts[k, 0] = origin[0] + dh * np.cos(azimuth[c])
            out_pts[k, 1] = origin[1] + dh * np.sin(azimuth[c])
            out_pts[k, 2] = origin[2] + dh * s
            out_cls[k] = cls[c, r]
            out_inst[k] = inst[c, r]
            k += 1
        elif keep_misses:
            out_pts[k, 0] = np.inf
            out_pts[k, 1] = np.inf
            out_pts[k, 2] = np.inf
            out_cls[k] = -1
            out_inst[k] = -1
            k += 1
    return k


@numba.njit(cache=True)
def shade_panorama(
    d,
    cls,
    inst,
    face,
    azimuth,
    slopes,
    origin,
    colors,
    sky,
    haze_range,
    noise_rate,
    noise_tile,
    salt,
    n_classes,
    out_rgb,
    out_mask,
    out_mask_true,
    out_inst,
    out_range,
    out_pts,
):
    """Cast results ``(W, R ascending)`` to image arrays ``(H = R, W)``, row 0 = top.

    Colour: class colour x per-instance tint x face shade, hazed toward the sky colour with
    distance. Noise: per object (instance, or a ``noise_tile`` tile of unnamed ground), flip to
    another class with probability ``noise_rate`` (hash of the object key and ``salt``).
    """
    n_cols, n_rows = d.shape
    cos_az = np.cos(azimuth)
    sin_az = np.sin(azimuth)
    for v in range(n_rows):
        r = n_rows - 1 - v
        for c in range(n_cols):
            ca = cos_az[c]
            sa = sin_az[c]
            dh = d[c, r]
            if not dh < np.inf:
                for ch in range(3):
                    out_rgb[v, c, ch] = np.uint8(sky[v, ch])
                out_mask[v, c] = -1
                out_mask_true[v, c] = -1
                out_inst[v, c] = -1
                out_range[v, c] = np.inf
                out_pts[v, c, 0] = np.nan
                out_pts[v, c, 1] = np.nan
                out_pts[v, c, 2] = np.nan
                continue
            s = slopes[c, r]
            rng3 = dh * np.sqrt(1.0 + s * s)
            px = origin[0] + dh * ca
            py = origin[1] + dh * sa
            pz = origin[2] + dh * s
            k = cls[c, r]
            ii = inst[c, r]
            fc = face[c, r]
            shade = 1.0
            if fc == FACE_SIDE:
                shade = 0.82
            elif fc == FACE_BOTTOM:
                shade = 0.6
            elif fc == FACE_GROUND:
                shade = 0.95
            if ii >= 0:
                shade *= 0.9 + 0.2 * ((ii * 2654435761) % 1000) / 1000.0
            hz = np.exp(-rng3 / haze_range)
            for ch in range(3):
                val = hz * colors[k, ch] * shade + (1.0 - hz) * sky[v, ch]
                out_rgb[v, c, ch] = np.uint8(min(max(val, 0.0), 255.0))
            label = k
            if noise_rate > 0.0 and n_classes > 1:
                if ii >= 0:
                    key = np.uint64(ii)
                else:
                    tx = np.int64(np.floor(px / noise_tile)) & 0xFFFF
                    ty = np.int64(np.floor(py / noise_tile)) & 0xFFFF
                    key = np.uint64((1 << 40) + (np.int64(k) << 32) + (tx << 16) + ty)
                h = _mix64(key ^ _mix64(salt))
                u = np.float64(h >> np.uint64(11)) / 9007199254740992.0
                if u < noise_rate:
                    h2 = _mix64(h + np.uint64(0x9E3779B97F4A7C15))
                    label = (k + 1 + np.int64(h2 % np.uint64(n_classes - 1))) % n_classes
            out_mask[v, c] = label
            out_mask_true[v, c] = k
            out_inst[v, c] = ii
            out_range[v, c] = rng3
            out_pts[v, c, 0] = px
            out_pts[v, c, 1] = py
            out_pts[v, c, 2] = pz
