"""panorama_label_points: label 20,000 LiDAR points against a 2048 x 1024 semantic mask.

Bar: <= 1.5 ms median (issue 22; the paper's Table 3 reports 6.87 ms for "semantic match" on a
Jetson Orin NX; that figure is in ``details``). There is no library peer, so the same-run
reference is a straightforward NumPy implementation of the same projection (float32,
vectorised); the ratio is ours / NumPy. Labels of both are compared (agreement fraction in
``details``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from benchmarks.common import median, setup, time_ms, write_result
from get_jax.geometry import make_transform, rpy_to_rotation3
from get_jax.perception import panorama as pn

N_POINTS = 20_000
W, H = 2048, 1024
PAPER_MS = 6.87


def numpy_label_points(T_world_camera, points_world, mask, params):
    """Reference: the plain NumPy projection of each point into the mask."""
    W_, H_ = mask.shape[1], mask.shape[0]
    R, t = T_world_camera[:3, :3], T_world_camera[:3, 3]
    p = (points_world - t) @ R
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    rng = np.sqrt(x * x + y * y + z * z)
    az = np.arctan2(y, x)
    el = np.arctan2(z, np.hypot(x, y))
    u = (np.pi - az) * (W_ / (2 * np.pi))
    v = (np.pi / 2 - el) * (H_ / np.pi)
    col = np.clip(np.floor(u), 0, W_ - 1).astype(np.int64) % W_
    row = np.clip(np.floor(v), 0, H_ - 1).astype(np.int64)
    ok = np.isfinite(p).all(axis=1) & (rng >= params.min_range_m) & (rng <= params.max_range_m)
    ok &= (el >= params.min_elevation_rad) & (el <= params.max_elevation_rad)
    return np.where(ok, mask[row, col], -1).astype(np.int32)


def main() -> None:
    setup()
    rng = np.random.default_rng(0)
    spec = pn.PanoramaSpec(width_px=W, height_px=H, n_segments=11)
    params = pn.PanoramaParams()
    # Mid-360-like scan around a robot at (120, 80) heading 0.7 rad
    az = rng.uniform(-np.pi, np.pi, N_POINTS)
    el = rng.uniform(np.deg2rad(-7), np.deg2rad(52), N_POINTS)
    r = rng.uniform(0.5, 60.0, N_POINTS)
    T = np.asarray(
        make_transform(rpy_to_rotation3(0.01, -0.02, 0.7), np.array([120.0, 80.0, 0.6])),
        np.float32,
    )
    d = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], -1)
    pts = ((r[:, None] * d) @ T[:3, :3].T + T[:3, 3]).astype(np.float32)
    mask = rng.integers(-1, 20, size=(H, W)).astype(np.int32)
    valid = np.ones(N_POINTS, bool)

    T_d, pts_d, valid_d, mask_d = (jax.device_put(a) for a in (T, pts, valid, mask))
    ours = time_ms(lambda: pn.label_points(spec, T_d, pts_d, valid_d, mask_d, params), runs=51)
    ours_host_in = time_ms(lambda: pn.label_points(spec, T, pts, valid, mask_d, params), runs=21)
    ref = time_ms(lambda: numpy_label_points(T, pts, mask, params), runs=21, block=False)

    # the other per-segment kernels on the same data, for the record (no bar)
    pos, z_band = jnp.asarray([120.0, 80.0]), jnp.asarray([0.1, 1.5])
    obstacle = time_ms(
        lambda: pn.segment_obstacle_distance(spec, params, pos, 0.7, pts_d, valid_d, z_band),
        runs=21,
    )
    hist = time_ms(lambda: pn.segment_class_histogram(spec, mask_d, 20), runs=11)

    a = np.asarray(pn.label_points(spec, T_d, pts_d, valid_d, mask_d, params))
    b = numpy_label_points(T, pts, mask, params)
    agree = float(np.mean(a == b))
    ours_med = median(ours)
    write_result(
        "panorama_label_points",
        ours,
        "NumPy float32 implementation of the same projection (same run); "
        "paper Table 3 semantic match: 6.87 ms",
        ref,
        bar="<= 1.5 ms median (issue 22)",
        passed=ours_med <= 1.5,
        n_points=N_POINTS,
        mask_shape=[H, W],
        paper_semantic_match_ms=PAPER_MS,
        ratio_to_paper=ours_med / PAPER_MS,
        ours_points_from_host_median_ms=median(ours_host_in),
        label_agreement_with_numpy=agree,
        segment_obstacle_distance_20k_median_ms=median(obstacle),
        segment_class_histogram_2048x1024_k20_median_ms=median(hist),
        jax_devices=[str(x) for x in jax.devices()],
        dtype=str(jnp.float32.dtype),
    )


if __name__ == "__main__":
    main()
