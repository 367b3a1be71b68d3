"""Real-scan insertion into the campus-scale sparse octomap vs OctoMap's insertPointCloud.

The real 88,206-point scan (``../shared/data/octomap_scan.dat.bz2``, sensor at the origin) at
0.1 m, unlimited range (the bar) and max range 10 m, into a fresh map each run: the campus map of
``configs/octomap/campus.yaml`` (320 m x 210 m at 0.1 m, K = 10 classes, the semantic update
included) made taller (-2..14 m) because the scan reaches 10 m. Reference: pyoctomap's
``insertPointCloud`` into a fresh OcTree, same points and parameters, in the same process.
Also reports whether the result is exact (occupied set, known set, log-odds) and the bytes per
known voxel: ours in use (blocks in use + the index: its dense top index over superblocks and
its pages in use) and allocated (the whole state: the pools of ``capacity_blocks`` blocks and
``pool_pages`` pages included), OctoMap's by its own ``memoryUsage()`` (node bytes) and
measured (the growth of glibc's heap in use while a fresh tree takes the scan: its nodes as
allocated).

    .venv/bin/python -m benchmarks.bench_octomap_insert_real_scan
"""

from __future__ import annotations

import bz2
import ctypes
import gc
import time

import jax
import numpy as np
import yaml

from benchmarks.common import ROOT, SHARED_DATA, median, setup, write_result
from get_jax.mapping import octomap as om
from get_jax.mapping import octomap_query as q

RUNS, WARMUP = 7, 2


def _spec() -> tuple[om.OctoMapSpec, om.OctoMapParams]:
    cfg = yaml.safe_load((ROOT / "configs" / "octomap" / "campus.yaml").read_text())
    cfg["spec"].update(
        origin_m=[-160.0, -105.0, -2.0],
        extent_m=[320.0, 210.0, 16.0],
        window_blocks=[48, 48, 16],  # 38.4 x 38.4 x 12.8 m: the real scan spans 27 x 32 x 11 m
        capacity_blocks=40000,
        buckets=[131072],
    )
    return om.config_to_spec_params(cfg)


def _octomap_tree(params, res):
    import pyoctomap

    t = pyoctomap.OcTree(res)
    t.setProbHit(params.prob_hit)
    t.setProbMiss(params.prob_miss)
    t.setClampingThresMin(params.clamp_min)
    t.setClampingThresMax(params.clamp_max)
    return t


def _heap_in_use() -> int | None:
    """Bytes glibc's malloc holds for the process (mallinfo2), None off glibc."""

    class _MallInfo2(ctypes.Structure):
        _fields_ = [
            (n, ctypes.c_size_t)
            for n in ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks",
                      "uordblks", "fordblks", "keepcost")
        ]  # fmt: skip

    try:
        libc = ctypes.CDLL("libc.so.6")
        libc.mallinfo2.restype = _MallInfo2
    except (OSError, AttributeError):
        return None
    m = libc.mallinfo2()
    return int(m.uordblks + m.hblkhd)


def _octomap_heap_bytes(params, res, pts, origin, max_range) -> int | None:
    """Heap growth while a fresh OcTree takes the scan (the tree's nodes as allocated)."""
    gc.collect()
    h0 = _heap_in_use()
    tree = _octomap_tree(params, res)
    tree.insertPointCloud(pts, origin, max_range)
    h1 = _heap_in_use()
    del tree
    return None if h0 is None or h1 is None else h1 - h0


def _octomap_known(tree, spec):
    codes, vals = [], []
    res = spec.resolution_m
    for leaf in tree.begin_leafs():
        s = leaf.getSize()
        c = np.asarray(leaf.getCoordinate())
        n = int(round(s / res))
        k0 = np.round((c - s / 2) / res).astype(np.int64) - spec.origin_key
        g = np.stack(np.meshgrid(*[np.arange(n)] * 3, indexing="ij"), -1).reshape(-1, 3) + k0
        codes.append((g[:, 0] << 40) | (g[:, 1] << 20) | g[:, 2])
        vals.append(np.full(len(g), leaf.current_node.getLogOdds(), np.float32))
    codes, vals = np.concatenate(codes), np.concatenate(vals)
    o = np.argsort(codes)
    return codes[o], vals[o]


def _case(pts, max_range):
    spec, params = _spec()
    params = om.OctoMapParams(**{**vars(params), "max_range_m": max_range})
    origin = np.zeros(3)

    def ours_once():
        state = om.init_state(spec, params)
        jax.block_until_ready(state)
        t0 = time.perf_counter()
        state, info, aux = om.insert_scan(spec, params, state, pts, origin)
        jax.block_until_ready(state)
        return (time.perf_counter() - t0) * 1e3, state, aux

    def ref_once():
        tree = _octomap_tree(params, spec.resolution_m)
        t0 = time.perf_counter()
        tree.insertPointCloud(pts, origin, max_range)
        return (time.perf_counter() - t0) * 1e3, tree

    for _ in range(WARMUP):
        ours_once()
        ref_once()
    ours_ms, ref_ms = [], []
    for _ in range(RUNS):  # interleaved, so machine load hits both alike
        t, state, aux = ours_once()
        ours_ms.append(t)
        t, tree = ref_once()
        ref_ms.append(t)

    keys, lo, _ = q.export_voxels(spec, params, state)
    ours_codes = (keys[:, 0] << 40) | (keys[:, 1] << 20) | keys[:, 2]
    oo = np.argsort(ours_codes)
    ours_codes, lo = ours_codes[oo], lo[oo]
    ref_codes, ref_lo = _octomap_known(tree, spec)
    same_known = np.array_equal(ours_codes, ref_codes)
    exact = bool(same_known and np.array_equal(lo, ref_lo))
    occ_diff = len(np.setxor1d(ours_codes[lo > 0], ref_codes[ref_lo > 0]))
    free_diff = len(np.setxor1d(ours_codes[lo <= 0], ref_codes[ref_lo <= 0]))
    n_blocks = spec.capacity_blocks - int(state.n_free)
    n_pages = int(state.n_pages)
    top_index_bytes = int(np.asarray(state.top_index).nbytes)
    page_bytes = n_pages * spec.bytes_per_page
    index_bytes = top_index_bytes + page_bytes
    used_bytes = n_blocks * spec.bytes_per_block + index_bytes
    allocated = sum(int(np.asarray(v).nbytes) for v in vars(state).values())
    heap = _octomap_heap_bytes(params, spec.resolution_m, pts, origin, max_range)
    n_known = len(lo)
    return {
        "ours_ms": ours_ms,
        "ref_ms": ref_ms,
        "ratio": median(ours_ms) / median(ref_ms),
        "exact_log_odds": exact,
        "occupied_sym_diff": occ_diff,
        "free_sym_diff": free_diff,
        "occupied_voxels": int((lo > 0).sum()),
        "known_voxels": int(len(lo)),
        "blocks_touched": int(aux["n_touched_blocks"]),
        "ours_bytes_used": used_bytes,
        "ours_bytes_per_known_voxel": used_bytes / n_known,
        "ours_block_bytes_per_known_voxel": n_blocks * spec.bytes_per_block / n_known,
        "ours_index_bytes_per_known_voxel": index_bytes / n_known,
        "ours_index_bytes": index_bytes,
        "ours_top_index_bytes": top_index_bytes,
        "ours_page_bytes": page_bytes,
        "ours_pages_in_use": n_pages,
        "ours_bytes_allocated": allocated,
        "ours_allocated_bytes_per_known_voxel": allocated / n_known,
        "octomap_memory_usage_bytes": int(tree.memoryUsage()),
        "octomap_bytes_per_known_voxel": tree.memoryUsage() / len(ref_lo),
        "octomap_heap_bytes": heap,
        "octomap_heap_bytes_per_known_voxel": None if heap is None else heap / len(ref_lo),
        "bytes_per_known_voxel_vs_octomap_memory_usage": used_bytes
        / n_known
        / (tree.memoryUsage() / len(ref_lo)),
        "bytes_per_known_voxel_vs_octomap_heap": None
        if heap is None
        else used_bytes / n_known / (heap / len(ref_lo)),
        "n_classes": spec.n_classes,
    }


def main() -> None:
    setup()
    pts = np.loadtxt(bz2.open(SHARED_DATA / "octomap_scan.dat.bz2"))
    unlimited = _case(pts, -1.0)
    ten = _case(pts, 10.0)
    bar = 0.15
    write_result(
        "octomap_insert_real_scan",
        unlimited["ours_ms"],
        "pyoctomap OcTree.insertPointCloud (OctoMap 1.10, 1 thread)",
        unlimited["ref_ms"],
        bar=f"ratio <= {bar} at 0.1 m, unlimited range, exact result",
        passed=bool(unlimited["ratio"] <= bar and unlimited["exact_log_odds"]),
        n_points=len(pts),
        memory_bar="bytes per known voxel in use <= 2x OctoMap's (issue 22; unlimited range)",
        memory_within_2x_of_octomap_memory_usage=bool(
            unlimited["bytes_per_known_voxel_vs_octomap_memory_usage"] <= 2.0
        ),
        memory_within_2x_of_octomap_heap=None
        if unlimited["bytes_per_known_voxel_vs_octomap_heap"] is None
        else bool(unlimited["bytes_per_known_voxel_vs_octomap_heap"] <= 2.0),
        resolution_m=0.1,
        map="campus 320 x 210 m at 0.1 m (z -2..14 m), sparse blocks, K=10",
        runs=RUNS,
        warmup=WARMUP,
        unlimited_range={k: v for k, v in unlimited.items() if k not in ("ours_ms", "ref_ms")},
        max_range_10m={
            **{k: v for k, v in ten.items() if k not in ("ours_ms", "ref_ms")},
            "ours_median_ms": median(ten["ours_ms"]),
            "reference_median_ms": median(ten["ref_ms"]),
            "ours_ms": ten["ours_ms"],
            "reference_ms": ten["ref_ms"],
        },
        jax_devices=[str(d) for d in jax.devices()],
    )


if __name__ == "__main__":
    main()
