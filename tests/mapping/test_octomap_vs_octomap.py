"""The occupancy update against OctoMap itself (pyoctomap, same sensor model)."""

from __future__ import annotations

import bz2

import numpy as np
import pytest
from _octomap_ref import compare, octomap_tree, octomap_voxels, our_voxels

from get_jax.mapping import octomap as om
from get_jax.sim.analytic import demo_scene, scan


def _real_spec(res: float) -> om.OctoMapSpec:
    # The real scan spans about x 0..27 m, y -15..16 m, z -1..10 m: a campus-sized map with a
    # taller extent than the campus's 8 m.
    fine = res < 0.07
    return om.OctoMapSpec(
        resolution_m=res,
        origin_m=(-160.0, -105.0, -2.0),
        extent_m=(320.0, 210.0, 13.0),
        n_classes=1,
        capacity_blocks=24000 if fine else 4096,
        window_blocks=(72, 80, 30) if fine else (40, 44, 16),
        max_blocks_per_scan=24576 if fine else 4096,
        buckets=(131072,),
    )


@pytest.mark.slow
@pytest.mark.parametrize("res", [0.1, 0.05])
@pytest.mark.parametrize("max_range", [-1.0, 10.0])
def test_real_scan_matches_octomap(shared_data, res, max_range):
    pts = np.loadtxt(bz2.open(shared_data / "octomap_scan.dat.bz2"))
    assert pts.shape == (88206, 3)
    spec = _real_spec(res)
    params = om.OctoMapParams(max_range_m=max_range)
    m = om.SemanticOctoMap(spec, params)
    m.insert(pts, np.zeros(3))
    tree = octomap_tree(params, res)
    tree.insertPointCloud(pts, np.zeros(3), max_range)
    ref, ours = octomap_voxels(tree, spec), our_voxels(spec, params, m.state)
    c = compare(ref, ours)
    assert c["occ_ref"] > 10000
    assert c["occ_sym_diff"] == 0, c
    # Rays ending exactly on a voxel face are the only known cause of free-set differences;
    # on this scan (float32 points, float64 keys as OctoMap) we measured none at both ranges
    # and resolutions.
    assert c["free_sym_diff"] <= 10, c
    assert c["max_abs_log_odds_diff"] <= 1e-5, c


def test_moving_scans_log_odds_match_octomap():
    """12 scans from moving, non-grid-aligned origins: every voxel's log-odds within 1e-5."""
    scene = demo_scene()
    spec = om.OctoMapSpec(
        resolution_m=0.2,
        origin_m=(-24.0, -20.0, -1.0),
        extent_m=(48.0, 40.0, 9.6),
        n_classes=len(scene.class_names),
        capacity_blocks=4096,
        window_blocks=(24, 24, 6),
        max_blocks_per_scan=4096,
        buckets=(4096, 8192),
    )
    params = om.OctoMapParams(max_range_m=12.0)
    m = om.SemanticOctoMap(spec, params)
    tree = octomap_tree(params, spec.resolution_m)
    rng = np.random.default_rng(1)
    for i in range(12):
        origin = np.array([-7.0 + 1.13 * i, -2.0 + 0.37 * i, 1.2 + 0.05 * i]) + rng.uniform(
            -0.05, 0.05, 3
        )
        pts, lab = scan(scene, origin, n_az=120, n_el=16, max_range_m=20.0, yaw_rad=0.1 * i)
        pts = pts.astype(np.float32)
        m.insert(pts, origin, lab)
        tree.insertPointCloud(
            pts.astype(np.float64), origin.astype(np.float32).astype(np.float64), 12.0
        )
    ref, ours = octomap_voxels(tree, spec), our_voxels(spec, params, m.state)
    c = compare(ref, ours)
    assert c["known_sym_diff"] == 0, c
    assert c["max_abs_log_odds_diff"] <= 1e-5, c
    assert c["occ_ref"] > 500 and c["occ_sym_diff"] == 0, c


@pytest.mark.parametrize("max_range", [-1.0, 9.0])
def test_scans_crossing_the_map_border_match_octomap_inside(max_range):
    """Rays leaving the map are clipped at its border: inside the map every voxel is exactly
    OctoMap's (its tree has no edge), the ends outside are no hits."""
    scene = demo_scene()
    # A 12.8 x 9.6 x 3.2 m map inside the 40 x 30 m yard: most rays leave it, through every face
    # (the roofs and trees reach 6.5 m, the ground lies 1.2 m below the sensors).
    spec = om.OctoMapSpec(
        resolution_m=0.2,
        origin_m=(-8.0, -4.0, -0.2),
        extent_m=(12.8, 9.6, 3.2),
        n_classes=len(scene.class_names),
        capacity_blocks=2048,
        window_blocks=(8, 6, 2),
        max_blocks_per_scan=2048,
        buckets=(4096, 8192),
    )
    params = om.OctoMapParams(max_range_m=max_range)
    m = om.SemanticOctoMap(spec, params)
    tree = octomap_tree(params, spec.resolution_m)
    n_outside = 0
    for i in range(6):
        origin = np.array([-6.9 + 2.3 * i, -3.1 + 1.2 * i, 0.9 + 0.37 * i])
        pts, lab = scan(scene, origin, n_az=180, n_el=24, max_range_m=30.0, yaw_rad=0.2 * i)
        pts = pts.astype(np.float32)
        n_outside += m.insert(pts, origin, lab).n_outside
        o = origin.astype(np.float32).astype(np.float64)
        tree.insertPointCloud(pts.astype(np.float64), o, max_range)
    assert n_outside > 5000
    ref, ours = octomap_voxels(tree, spec), our_voxels(spec, params, m.state)
    c = compare(ref, ours)
    assert c["n_ref"] > 20000 and c["occ_ref"] > 500, c
    assert c["known_sym_diff"] == 0, c
    assert c["occ_sym_diff"] == 0 and c["free_sym_diff"] == 0, c
    assert c["max_abs_log_odds_diff"] == 0.0, c
