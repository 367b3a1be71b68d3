"""Reference helpers for the octomap tests: OctoMap (pyoctomap) leaves expanded to voxels."""

from __future__ import annotations

import numpy as np

from get_jax.mapping import octomap as om
from get_jax.mapping.octomap_query import export_voxels


def octomap_tree(params: om.OctoMapParams, resolution_m: float):
    """A pyoctomap OcTree with the same sensor model as ``params``."""
    import pyoctomap

    t = pyoctomap.OcTree(resolution_m)
    t.setProbHit(params.prob_hit)
    t.setProbMiss(params.prob_miss)
    t.setClampingThresMin(params.clamp_min)
    t.setClampingThresMax(params.clamp_max)
    return t


def encode(keys: np.ndarray) -> np.ndarray:
    """(N, 3) non-negative voxel keys (< 2^20) -> (N,) int64 codes."""
    k = np.asarray(keys, np.int64)
    return (k[:, 0] << 40) | (k[:, 1] << 20) | k[:, 2]


def octomap_voxels(tree, spec: om.OctoMapSpec) -> tuple[np.ndarray, np.ndarray]:
    """Every OctoMap leaf expanded to voxels (a pruned leaf of size 2^d voxels covers 8^d),
    those inside the map's extent only (OctoMap's tree has no edge).

    Returns ``(codes (N,) int64 sorted, log_odds (N,) float32)`` in map voxel keys.
    """
    res = spec.resolution_m
    corner, size, val = [], [], []
    for leaf in tree.begin_leafs():
        s = leaf.getSize()
        c = leaf.getCoordinate()
        corner.append((c[0] - s / 2, c[1] - s / 2, c[2] - s / 2))
        size.append(s)
        val.append(leaf.current_node.getLogOdds())
    k0 = np.round(np.asarray(corner) / res).astype(np.int64) - spec.origin_key
    n = np.round(np.asarray(size) / res).astype(np.int64)
    val = np.asarray(val, np.float32)
    codes, vals = [], []
    for side in np.unique(n):
        sel = n == side
        g = np.stack(np.meshgrid(*[np.arange(side)] * 3, indexing="ij"), -1).reshape(-1, 3)
        keys = (k0[sel][:, None, :] + g[None]).reshape(-1, 3)
        inside = np.all((keys >= 0) & (keys < np.asarray(spec.n_voxels)), axis=1)
        codes.append(encode(keys[inside]))
        vals.append(np.repeat(val[sel], len(g))[inside])
    codes, vals = np.concatenate(codes), np.concatenate(vals)
    order = np.argsort(codes)
    return codes[order], vals[order]


def our_voxels(spec, params, state) -> tuple[np.ndarray, np.ndarray]:
    keys, lo, _ = export_voxels(spec, params, state)
    codes = encode(keys)
    order = np.argsort(codes)
    return codes[order], lo[order]


def compare(ref, ours) -> dict[str, float]:
    (cr, vr), (co, vo) = ref, ours
    occ_r, occ_o = cr[vr > 0], co[vo > 0]
    free_r, free_o = cr[vr <= 0], co[vo <= 0]
    common, ir, io = np.intersect1d(cr, co, assume_unique=True, return_indices=True)
    return {
        "n_ref": len(cr),
        "n_ours": len(co),
        "occ_ref": len(occ_r),
        "occ_sym_diff": len(np.setxor1d(occ_r, occ_o, assume_unique=True)),
        "free_ref": len(free_r),
        "free_sym_diff": len(np.setxor1d(free_r, free_o, assume_unique=True)),
        "known_sym_diff": len(np.setxor1d(cr, co, assume_unique=True)),
        "max_abs_log_odds_diff": float(np.max(np.abs(vr[ir] - vo[io]))) if len(common) else 0.0,
    }
