"""Small analytic labelled scenes with an exact ray caster (NumPy float64 or JAX).

A scene is a ground plane ``z = ground_z_m``, axis-aligned boxes and vertical cylinders, each
with an integer class label ``0..K-1``. Ranges are exact up to floating point: ray/slab for boxes,
ray/quadric plus caps for cylinders, ray/plane for the ground. Rays that hit nothing within
``max_range_m`` return ``range_m = inf`` and ``label = -1``. A ray starting inside a solid hits it
at range 0.

Frames: everything is in the world frame (z up), metres.
"""

from __future__ import annotations

from types import ModuleType
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from get_jax.pytree import pytree_dataclass, static_field


@pytree_dataclass
class AnalyticScene:
    """A labelled scene of primitives (all arrays may be NumPy or JAX)."""

    box_min_m: Any  # (B, 3) float, box lower corners, world frame
    box_max_m: Any  # (B, 3) float, box upper corners, world frame
    box_label: Any  # (B,) int32 class labels
    cyl_xyr_m: Any  # (C, 3) float, cylinder axis x, y and radius, world frame
    cyl_z_m: Any  # (C, 2) float, cylinder bottom and top z
    cyl_label: Any  # (C,) int32 class labels
    ground_z_m: float = static_field(default=0.0)  # height of the ground plane
    ground_label: int = static_field(default=0)  # class label of the ground (-1: no ground)
    class_names: tuple[str, ...] = static_field(default=("ground",))  # index = class label


def make_scene(
    boxes: list[tuple[tuple[float, float, float], tuple[float, float, float], int]] = (),
    cylinders: list[tuple[tuple[float, float, float], tuple[float, float], int]] = (),
    ground_z_m: float = 0.0,
    ground_label: int = 0,
    class_names: tuple[str, ...] = ("ground",),
) -> AnalyticScene:
    """Build a scene from ``boxes = [(min_xyz, max_xyz, label)]`` and
    ``cylinders = [((x, y, radius), (z_bottom, z_top), label)]`` (NumPy float64 arrays)."""
    boxes, cylinders = list(boxes), list(cylinders)
    bmin = np.array([b[0] for b in boxes], np.float64).reshape(-1, 3)
    bmax = np.array([b[1] for b in boxes], np.float64).reshape(-1, 3)
    if np.any(bmax <= bmin):
        raise ValueError("every box needs max > min on all axes")
    cxyr = np.array([c[0] for c in cylinders], np.float64).reshape(-1, 3)
    cz = np.array([c[1] for c in cylinders], np.float64).reshape(-1, 2)
    if np.any(cxyr[:, 2] <= 0) or np.any(cz[:, 1] <= cz[:, 0]):
        raise ValueError("every cylinder needs radius > 0 and top > bottom")
    labels = [b[2] for b in boxes] + [c[2] for c in cylinders] + [ground_label]
    if any(lab < -1 or lab >= len(class_names) for lab in labels):
        raise ValueError(f"labels must lie in -1..{len(class_names) - 1} (class_names)")
    return AnalyticScene(
        box_min_m=bmin,
        box_max_m=bmax,
        box_label=np.array([b[2] for b in boxes], np.int32),
        cyl_xyr_m=cxyr,
        cyl_z_m=cz,
        cyl_label=np.array([c[2] for c in cylinders], np.int32),
        ground_z_m=float(ground_z_m),
        ground_label=int(ground_label),
        class_names=tuple(class_names),
    )


def demo_scene() -> AnalyticScene:
    """A 40 m x 30 m yard: ground, two buildings, three vehicles, four trees, a lamp post."""
    names = ("ground", "building", "vehicle", "tree", "pole")
    boxes = [
        ((4.0, 6.0, 0.0), (14.0, 13.0, 6.0), 1),
        ((-16.0, -12.0, 0.0), (-6.0, -4.0, 4.5), 1),
        ((6.3, -5.1, 0.0), (10.7, -3.3, 1.6), 2),
        ((-4.2, 7.7, 0.0), (-2.4, 12.1, 1.5), 2),
        ((12.1, -11.6, 0.0), (16.5, -9.8, 1.7), 2),
    ]
    cylinders = [
        ((-9.3, 5.2, 0.6), (0.0, 5.0), 3),
        ((-12.7, 9.1, 0.8), (0.0, 6.5), 3),
        ((17.4, 2.3, 0.5), (0.0, 4.0), 3),
        ((1.9, -12.4, 0.7), (0.0, 5.5), 3),
        ((2.5, 3.1, 0.12), (0.0, 4.0), 4),
    ]
    return make_scene(boxes, cylinders, ground_z_m=0.0, ground_label=0, class_names=names)


def _xp(*arrays: Any) -> ModuleType:
    return jnp if any(isinstance(a, jax.Array) for a in arrays) else np


def cast_rays(
    scene: AnalyticScene, origins_m: Any, dirs: Any, max_range_m: float = np.inf
) -> tuple[Any, Any]:
    """Exact first hits of rays ``origins_m + t * dirs`` (t in metres when ``dirs`` is unit).

    Args: origins_m (R, 3) or (3,), dirs (R, 3) (normalised here), max_range_m.
    Returns ``(range_m (R,), label (R,) int32)``: ``inf``/``-1`` where nothing is hit within
    ``max_range_m``. NumPy inputs compute in float64 with NumPy; any JAX input computes with jnp
    in the inputs' dtype (traceable, jit-compatible).
    """
    xp = _xp(origins_m, dirs, scene.box_min_m)
    dirs = xp.asarray(dirs)
    o = xp.broadcast_to(xp.asarray(origins_m, dtype=dirs.dtype), dirs.shape)
    d = dirs / xp.linalg.norm(dirs, axis=-1, keepdims=True)
    inf = xp.asarray(np.inf, dtype=d.dtype)
    best = xp.full(d.shape[:-1], np.inf, dtype=d.dtype)
    label = xp.full(d.shape[:-1], -1, dtype=np.int32)

    def take(best, label, t, lab):
        better = t < best
        return xp.where(better, t, best), xp.where(better, xp.asarray(lab, np.int32), label)

    # Ground plane (only from above, looking down).
    if scene.ground_label >= 0:
        gz = scene.ground_z_m
        dz_safe = xp.where(d[..., 2] < 0, d[..., 2], -1.0)
        t = xp.where((d[..., 2] < 0) & (o[..., 2] >= gz), (gz - o[..., 2]) / dz_safe, inf)
        best, label = take(best, label, t, scene.ground_label)

    # Boxes: slab test; t_enter clipped at 0 (origin inside -> range 0).
    bmin = xp.asarray(scene.box_min_m, dtype=d.dtype)
    bmax = xp.asarray(scene.box_max_m, dtype=d.dtype)
    for i in range(bmin.shape[0]):
        t_lo = xp.full(d.shape[:-1], -np.inf, dtype=d.dtype)
        t_hi = xp.full(d.shape[:-1], np.inf, dtype=d.dtype)
        for a in range(3):
            da, oa = d[..., a], o[..., a]
            nz = da != 0
            safe = xp.where(nz, da, 1.0)
            t1 = (bmin[i, a] - oa) / safe
            t2 = (bmax[i, a] - oa) / safe
            inside = (oa >= bmin[i, a]) & (oa <= bmax[i, a])
            lo = xp.where(nz, xp.minimum(t1, t2), xp.where(inside, -np.inf, np.inf))
            hi = xp.where(nz, xp.maximum(t1, t2), xp.where(inside, np.inf, -np.inf))
            t_lo, t_hi = xp.maximum(t_lo, lo), xp.minimum(t_hi, hi)
        hit = (t_lo <= t_hi) & (t_hi >= 0)
        best, label = take(
            best, label, xp.where(hit, xp.maximum(t_lo, 0.0), inf), scene.box_label[i]
        )

    # Vertical cylinders: side (quadratic in x, y) and the two caps.
    cxyr = xp.asarray(scene.cyl_xyr_m, dtype=d.dtype)
    cz = xp.asarray(scene.cyl_z_m, dtype=d.dtype)
    for i in range(cxyr.shape[0]):
        cx, cy, r = cxyr[i, 0], cxyr[i, 1], cxyr[i, 2]
        z0, z1 = cz[i, 0], cz[i, 1]
        px, py = o[..., 0] - cx, o[..., 1] - cy
        a = d[..., 0] ** 2 + d[..., 1] ** 2
        b = 2.0 * (px * d[..., 0] + py * d[..., 1])
        c = px**2 + py**2 - r**2
        disc = b * b - 4.0 * a * c
        ok = (a > 0) & (disc >= 0)
        a_safe = xp.where(ok, a, 1.0)
        ts = (-b - xp.sqrt(xp.where(ok, disc, 0.0))) / (2.0 * a_safe)
        zs = o[..., 2] + ts * d[..., 2]
        inside_xy = c <= 0
        t_side = xp.where(ok & (ts >= 0) & (zs >= z0) & (zs <= z1), ts, inf)
        # Origin inside the solid.
        inside = inside_xy & (o[..., 2] >= z0) & (o[..., 2] <= z1)
        t_side = xp.where(inside, 0.0, t_side)
        t_cyl = t_side
        for zc in (z0, z1):
            nz = d[..., 2] != 0
            tc = (zc - o[..., 2]) / xp.where(nz, d[..., 2], 1.0)
            qx, qy = px + tc * d[..., 0], py + tc * d[..., 1]
            okc = nz & (tc >= 0) & (qx**2 + qy**2 <= r**2)
            t_cyl = xp.minimum(t_cyl, xp.where(okc, tc, inf))
        best, label = take(best, label, t_cyl, scene.cyl_label[i])

    miss = best > max_range_m
    return xp.where(miss, inf, best), xp.where(miss, -1, label).astype(np.int32)


def lidar_directions(
    n_az: int, n_el: int, el_min_rad: float, el_max_rad: float, yaw_rad: float = 0.0
) -> np.ndarray:
    """(n_az * n_el, 3) unit directions of a spinning LiDAR: azimuths ``yaw + 2*pi*i/n_az``,
    elevations evenly spaced in ``[el_min_rad, el_max_rad]`` (float64)."""
    az = yaw_rad + 2.0 * np.pi * np.arange(n_az) / n_az
    el = np.linspace(el_min_rad, el_max_rad, n_el)
    az, el = np.meshgrid(az, el, indexing="ij")
    ce = np.cos(el)
    return np.stack([ce * np.cos(az), ce * np.sin(az), np.sin(el)], -1).reshape(-1, 3)


def scan(
    scene: AnalyticScene,
    origin_m: Any,
    n_az: int = 360,
    n_el: int = 32,
    el_min_rad: float = np.deg2rad(-25.0),
    el_max_rad: float = np.deg2rad(30.0),
    max_range_m: float = 30.0,
    yaw_rad: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """A LiDAR scan from ``origin_m`` (3,): the returns within ``max_range_m`` only.

    Returns ``(points_world (N, 3) float64, labels (N,) int32)`` (NumPy).
    """
    dirs = lidar_directions(n_az, n_el, el_min_rad, el_max_rad, yaw_rad)
    origin = np.asarray(origin_m, np.float64)
    rng, lab = cast_rays(scene, origin, dirs, max_range_m)
    keep = np.isfinite(rng)
    return origin + dirs[keep] * rng[keep, None], lab[keep]
