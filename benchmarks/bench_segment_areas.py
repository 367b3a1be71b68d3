"""Per-segment S_cover / S_overlap (the C_r,i inputs) for an 11-segment, 40 m x 40 m window.

Bar (issue 3): ``segment_areas`` <= 2 ms median (default spec: 200 x 200 cells at 0.2 m);
the kernel is ``dout.segment_inputs.segment_areas_kernel`` over the roadmap's explored raster.
Reference (same run): the same computation in vectorised NumPy (float64), whose result must
match ours. Also reported: the window at 0.1 m (400 x 400 cells), the scan's free-range profile
from a 20,000-point scan, and both together.

``python -m benchmarks.bench_segment_areas``
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from benchmarks.common import setup, time_ms, write_result
from get_jax.dout import segment_inputs as si
from get_jax.mapping import roadmap as rm
from get_jax.perception.panorama import PanoramaSpec

PANO = PanoramaSpec(width_px=2048, height_px=1024, n_segments=11)


def numpy_areas(spec, state, free_range, robot, yaw) -> tuple[np.ndarray, np.ndarray]:
    res = spec.explored_resolution_m
    w = spec.area_window_cells
    origin = np.asarray(state.explored_origin_xy_m, np.float64)
    c0 = np.floor((robot - origin) / res).astype(int) - w // 2
    ix = c0[0] + np.arange(w)
    iy = c0[1] + np.arange(w)
    dx = (origin[0] + (ix + 0.5) * res - robot[0])[:, None] * np.ones((1, w))
    dy = (origin[1] + (iy + 0.5) * res - robot[1])[None, :] * np.ones((w, 1))
    rho = np.hypot(dx, dy)
    az = np.arctan2(dy, dx)
    b = np.clip(
        np.floor((az + np.pi) * spec.azimuth_bins / (2 * np.pi)).astype(int),
        0,
        spec.azimuth_bins - 1,
    )
    covered = rho < free_range[b]
    explored = np.asarray(state.explored)
    gx, gy = explored.shape
    ok = ((ix >= 0) & (ix < gx))[:, None] & ((iy >= 0) & (iy < gy))[None, :]
    ex = explored[np.clip(ix, 0, gx - 1)][:, np.clip(iy, 0, gy - 1)] & ok
    n = PANO.n_segments
    seg = np.floor(np.mod(np.pi - (az - yaw), 2 * np.pi) * n / (2 * np.pi)).astype(int) % n
    cover = np.bincount(seg[covered], minlength=n) * res * res
    overlap = np.bincount(seg[covered & ex], minlength=n) * res * res
    return cover, overlap


def run_case(res: float, rng: np.random.Generator) -> dict:
    w = int(round(40.0 / res))
    spec = rm.RoadmapSpec(
        explored_size_cells=(int(320 / res), int(210 / res)),
        explored_resolution_m=res,
        area_window_cells=w,
    )
    params = rm.RoadmapParams()
    state = rm.init_roadmap(spec, jnp.zeros(2))
    gx, gy = spec.explored_size_cells
    xx, yy = np.meshgrid(np.arange(gx), np.arange(gy), indexing="ij")
    explored = np.sin(xx * res / 7.0) + np.cos(yy * res / 5.0) > 0.3  # blobs of explored area
    state = rm.RoadmapState(**{**state.__dict__, "explored": jnp.asarray(explored)})
    robot = np.array([150.3, 100.7])
    yaw = 0.4
    # a 20,000-point scan: walls at random ranges per direction, some ground returns
    n = 20000
    az = rng.uniform(-np.pi, np.pi, n)
    r = 4.0 + 16.0 * (0.5 + 0.5 * np.sin(3 * az)) + rng.uniform(0, 2, n)
    z = np.where(rng.random(n) < 0.7, 0.8, 0.0)
    pts = np.stack([robot[0] + r * np.cos(az), robot[1] + r * np.sin(az), z], -1).astype(np.float32)
    robot3 = jnp.array([robot[0], robot[1], 0.0], jnp.float32)
    pts_j = jnp.asarray(pts)
    ranges = si.scan_free_ranges_jit(spec, params, robot3, pts_j)
    robot_j = jnp.asarray(robot, jnp.float32)
    yaw_j = jnp.float32(yaw)
    raster = (state.explored, state.explored_origin_xy_m)  # the roadmap's, as plain arrays

    def ours():
        return si.segment_areas_jit(spec, PANO, *raster, ranges, robot_j, yaw_j)

    def full():
        rg = si.scan_free_ranges_jit(spec, params, robot3, pts_j)
        return si.segment_areas_jit(spec, PANO, *raster, rg, robot_j, yaw_j)

    cover, overlap = (np.asarray(a) for a in ours())
    ranges_np = np.asarray(ranges, np.float64)
    ref_cover, ref_overlap = numpy_areas(
        spec, state, ranges_np, np.asarray(robot_j, np.float64), yaw
    )
    cell = res * res
    mismatch_cells = float(
        max(np.abs(cover - ref_cover).max(), np.abs(overlap - ref_overlap).max()) / cell
    )
    t_ours = time_ms(ours, runs=51, warmup=5)
    t_ref = time_ms(lambda: numpy_areas(spec, state, ranges_np, robot, yaw), runs=11, block=False)
    t_ranges = time_ms(lambda: si.scan_free_ranges_jit(spec, params, robot3, pts_j), runs=51)
    t_full = time_ms(full, runs=51)
    med = lambda xs: float(np.median(xs))  # noqa: E731
    print(
        f"  {w}x{w} cells at {res} m: areas {med(t_ours):.3f} ms, numpy {med(t_ref):.3f} ms, "
        f"free ranges (20k pts) {med(t_ranges):.3f} ms, both {med(t_full):.3f} ms, "
        f"max mismatch {mismatch_cells:.0f} cells, S_cover {cover.sum():.1f} m2"
    )
    return {
        "ours_ms": t_ours,
        "ref_ms": t_ref,
        "free_ranges_20k_ms": t_ranges,
        "areas_plus_free_ranges_ms": t_full,
        "max_mismatch_cells": mismatch_cells,
        "window_cells": w,
        "resolution_m": res,
        "s_cover_m2": cover.tolist(),
        "s_overlap_m2": overlap.tolist(),
    }


def main() -> None:
    setup()
    rng = np.random.default_rng(0)
    default = run_case(0.2, rng)
    fine = run_case(0.1, rng)
    ours_med = float(np.median(default["ours_ms"]))
    write_result(
        "segment_areas",
        default["ours_ms"],
        "same computation in NumPy (float64)",
        default["ref_ms"],
        bar="<= 2 ms median (11 segments, 40 m x 40 m window at 0.2 m)",
        passed=bool(ours_med <= 2.0),
        window_0p2m=default,
        window_0p1m=fine,
    )


if __name__ == "__main__":
    main()
