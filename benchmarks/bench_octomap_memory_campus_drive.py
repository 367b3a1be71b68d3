"""Memory of the campus-scale octomap over a synthetic 1 km drive, beside OctoMap's.

The robot drives 1 km along the roads of the generated campus (``configs/scene/campus.yaml``,
320 m x 210 m, seed 0) with the simulated Mid-360 LiDAR (``configs/sensor/lidar.yaml``, 20k
points per scan), one scan every ``STEP_M`` metres, labelled with the scene's ground-truth
classes. Map: ``configs/octomap/campus.yaml`` (0.1 m, K = 10, max range 30 m). Reference:
pyoctomap fed the same scans (same sensor model and max range). Reports the state's total bytes
(bar: <= 2 GB), the bytes in use (the blocks in use + the index: its top index and its pages in
use), known voxels, bytes per known voxel beside
OctoMap's ``memoryUsage()`` per known voxel, and per-scan insert times (ratio ours / OctoMap).
Rays leaving the map are clipped at its border (their free space inside is integrated, as
OctoMap's edgeless tree does); OctoMap's known voxels are counted in all and inside the map.

    .venv/bin/python -m benchmarks.bench_octomap_memory_campus_drive
"""

from __future__ import annotations

import time

import jax
import numpy as np
import yaml

from benchmarks.common import ROOT, median, setup, write_result
from get_jax.mapping import octomap as om
from get_jax.mapping import octomap_query as q

DRIVE_M = 1000.0
STEP_M = 2.5
LANE_OFFSET_M = 2.0
BAR_BYTES = 2e9


def drive_poses(roads_x, roads_y, length_m, step_m):
    """(N, 3) poses (x, y, yaw) every ``step_m`` along a serpentine over the road grid."""
    xs, ys = list(roads_x), list(roads_y)
    corners = [(xs[0], ys[0])]
    for j, y in enumerate(ys):
        x_end = xs[-1] if j % 2 == 0 else xs[0]
        corners.append((x_end, y))
        if j + 1 < len(ys):
            corners.append((x_end, ys[j + 1]))
    pts = np.asarray(corners, np.float64) + LANE_OFFSET_M * np.array([0.13, 0.29])
    seg = np.diff(pts, axis=0)
    seg_len = np.linalg.norm(seg, axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])
    s = np.arange(0.0, min(length_m, cum[-1]) + 1e-9, step_m)
    i = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1)
    xy = pts[i] + seg[i] * ((s - cum[i]) / seg_len[i])[:, None]
    yaw = np.arctan2(seg[i, 1], seg[i, 0])
    return np.column_stack([xy, yaw]), float(s[-1])


def _octomap_tree(params, res):
    import pyoctomap

    t = pyoctomap.OcTree(res)
    t.setProbHit(params.prob_hit)
    t.setProbMiss(params.prob_miss)
    t.setClampingThresMin(params.clamp_min)
    t.setClampingThresMax(params.clamp_max)
    return t


def main() -> None:
    setup()
    from get_jax.sim.lidar import LidarSpec, lidar_scan
    from get_jax.sim.scene import generate
    from get_jax.sim.scene_spec import load_scene_spec

    scene = generate(load_scene_spec("campus"), seed=0)
    lidar = LidarSpec.from_config(
        yaml.safe_load((ROOT / "configs" / "sensor" / "lidar.yaml").read_text())
    )
    cfg = yaml.safe_load((ROOT / "configs" / "octomap" / "campus.yaml").read_text())
    spec, params = om.config_to_spec_params(cfg)
    assert spec.n_classes == len(scene.class_names), (spec.n_classes, scene.class_names)
    poses, driven_m = drive_poses(
        scene.world.meta["roads_x_m"], scene.world.meta["roads_y_m"], DRIVE_M, STEP_M
    )

    m = om.SemanticOctoMap(spec, params)
    tree = _octomap_tree(params, spec.resolution_m)
    ours_ms, ref_ms, n_points, clipped, dropped = [], [], 0, 0, 0
    sim_s = 0.0
    for k, pose in enumerate(poses):
        t0 = time.perf_counter()
        s = lidar_scan(lidar, scene, pose, time_s=0.1 * k, scan_index=k, seed=0)
        sim_s += time.perf_counter() - t0
        pts = s.points_world
        t0 = time.perf_counter()
        info = m.insert(pts, s.origin_world_m, s.labels)
        jax.block_until_ready(m.state.log_odds)
        ours_ms.append((time.perf_counter() - t0) * 1e3)
        o = s.origin_world_m.astype(np.float32).astype(np.float64)
        t0 = time.perf_counter()
        tree.insertPointCloud(pts.astype(np.float64), o, params.max_range_m)
        ref_ms.append((time.perf_counter() - t0) * 1e3)
        n_points += len(pts)
        clipped += info.n_outside
        dropped += info.n_points - info.n_used
        if k % 50 == 0 or k == len(poses) - 1:
            print(
                f"scan {k + 1}/{len(poses)}: {len(pts)} points, ours {ours_ms[-1]:.0f} ms, "
                f"octomap {ref_ms[-1]:.0f} ms, blocks {spec.capacity_blocks - int(m.state.n_free)}",
                flush=True,
            )
    known = int(q.known_voxel_count(spec, params, m.state))
    n_blocks = spec.capacity_blocks - int(m.state.n_free)
    n_pruned = int(np.sum(np.asarray(m.state.pages) == om.PRUNED_BLOCK))
    state_bytes = sum(int(np.asarray(v).nbytes) for v in vars(m.state).values())
    n_pages = int(m.state.n_pages)
    top_index_bytes = int(np.asarray(m.state.top_index).nbytes)
    page_bytes = n_pages * spec.bytes_per_page
    used_bytes = n_blocks * spec.bytes_per_block + top_index_bytes + page_bytes
    t0 = time.perf_counter()
    ref_known, ref_known_inside = 0, 0
    res = spec.resolution_m
    lo_key = spec.origin_key
    hi_key = lo_key + np.asarray(spec.n_voxels)
    for leaf in tree.begin_leafs():
        n = round(leaf.getSize() / res)
        ref_known += n**3
        k0 = np.round((np.asarray(leaf.getCoordinate()) - leaf.getSize() / 2) / res).astype(int)
        span = np.minimum(k0 + n, hi_key) - np.maximum(k0, lo_key)
        ref_known_inside += int(np.prod(np.maximum(span, 0)))
    count_s = time.perf_counter() - t0
    ref_mem = int(tree.memoryUsage())
    passed = bool(state_bytes <= BAR_BYTES and int(m.state.error) == 0)
    warm = ours_ms[2:] if len(ours_ms) > 4 else ours_ms
    write_result(
        "octomap_memory_campus_drive",
        warm,
        "pyoctomap OcTree.insertPointCloud, same scans (per-scan time)",
        ref_ms[2:] if len(ref_ms) > 4 else ref_ms,
        bar=f"total map state <= {BAR_BYTES / 1e9:.0f} GB over a 1 km campus drive at 0.1 m",
        passed=passed,
        drive_m=driven_m,
        n_scans=len(poses),
        n_points=n_points,
        rays_clipped_at_map_border=clipped,
        points_dropped=dropped,
        resolution_m=spec.resolution_m,
        extent_m=list(spec.extent_m),
        n_classes=spec.n_classes,
        capacity_blocks=spec.capacity_blocks,
        blocks_in_use=n_blocks,
        blocks_pruned=n_pruned,
        state_bytes_total=state_bytes,
        bytes_in_use=used_bytes,
        top_index_bytes=top_index_bytes,
        page_bytes_in_use=page_bytes,
        pages_in_use=n_pages,
        pool_pages=spec.pool_pages,
        known_voxels=known,
        ours_bytes_per_known_voxel_in_use=used_bytes / max(known, 1),
        ours_bytes_per_known_voxel_total=state_bytes / max(known, 1),
        octomap_memory_usage_bytes=ref_mem,
        octomap_known_voxels=ref_known,
        octomap_known_voxels_inside_map=ref_known_inside,
        octomap_bytes_per_known_voxel=ref_mem / max(ref_known, 1),
        octomap_leaf_nodes=int(tree.getNumLeafNodes()),
        octomap_leaf_count_s=count_s,
        ours_total_insert_s=sum(ours_ms) / 1e3,
        reference_total_insert_s=sum(ref_ms) / 1e3,
        ours_ms_median_all=median(ours_ms),
        lidar_simulation_s=sim_s,
    )


if __name__ == "__main__":
    main()
