"""Queries against brute-force NumPy answers on a dense copy of the map."""

from __future__ import annotations

import collections
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from get_jax.mapping import octomap as om
from get_jax.mapping import octomap_query as q
from get_jax.mapping.grid2d import FREE, OCCUPIED, UNKNOWN, Grid2D
from get_jax.sim.analytic import demo_scene, scan

K = 5
BAND = (0.1, 1.5)


@pytest.fixture(scope="module")
def world():
    spec = om.OctoMapSpec(
        resolution_m=0.2,
        origin_m=(-24.0, -20.0, -1.0),
        extent_m=(48.0, 40.0, 9.6),
        n_classes=K,
        capacity_blocks=4096,
        window_blocks=(24, 24, 6),
        max_blocks_per_scan=4096,
        buckets=(8192,),
    )
    params = om.OctoMapParams(max_range_m=14.0)
    m = om.SemanticOctoMap(spec, params)
    for i in range(6):
        o = np.array([-4.0 + 1.7 * i, -1.0 + 0.4 * i, 1.3])
        pts, lab = scan(demo_scene(), o, n_az=180, n_el=24, max_range_m=25.0, yaw_rad=0.07 * i)
        m.insert(pts, o, lab)
    keys, lo, h = q.export_voxels(spec, params, m.state)
    dense_lo = np.full(spec.n_voxels, np.nan, np.float32)
    dense_h = np.zeros((*spec.n_voxels, K), np.int8)
    dense_lo[tuple(keys.T)] = lo
    dense_h[tuple(keys.T)] = h
    return spec, params, m.state, dense_lo, dense_h


def _keys(spec, pts):
    return np.floor((pts - np.asarray(spec.origin_m)) / spec.resolution_m).astype(int)


def test_point_queries(world):
    spec, params, state, dlo, dh = world
    rng = np.random.default_rng(0)
    keys = rng.integers(0, spec.n_voxels, size=(4000, 3))
    occ_keys = np.argwhere(dlo > 0)
    keys = np.concatenate([keys, occ_keys[rng.choice(len(occ_keys), 2000)]])
    pts = np.asarray(spec.origin_m) + (keys + 0.5) * spec.resolution_m
    pts = np.concatenate([pts, [[100.0, 0, 0], [np.nan, 0, 0]]]).astype(np.float32)
    lo_ref = np.concatenate([dlo[tuple(keys.T)], [np.nan, np.nan]])
    h_ref = np.concatenate([dh[tuple(keys.T)], np.zeros((2, K), np.int8)])
    np.testing.assert_array_equal(q.log_odds_at(spec, params, state, pts), lo_ref)
    occ_ref = np.where(np.isnan(lo_ref), UNKNOWN, np.where(lo_ref > 0, OCCUPIED, FREE))
    np.testing.assert_array_equal(q.occupancy_at(spec, params, state, pts), occ_ref)
    lab_ref = np.where(lo_ref > 0, np.argmax(h_ref, -1), -1)
    np.testing.assert_array_equal(q.label_at(spec, params, state, pts), lab_ref)
    z = h_ref * params.class_unit_logodds
    p_ref = np.exp(z - z.max(-1, keepdims=True))
    p_ref /= p_ref.sum(-1, keepdims=True)
    np.testing.assert_allclose(q.class_probabilities_at(spec, params, state, pts), p_ref, 1e-6)
    pr = q.occupancy_probability_at(spec, params, state, pts)
    np.testing.assert_allclose(pr, 1 / (1 + np.exp(-np.nan_to_num(lo_ref))), rtol=1e-6)
    for f in (2, 4, 8):
        x, y, z = (n // f for n in spec.n_voxels)
        pooled = np.where(np.isnan(dlo), -np.inf, dlo).reshape(x, f, y, f, z, f).max((1, 3, 5))
        pooled = np.where(np.isneginf(pooled), np.nan, pooled)
        ref = pooled[tuple((keys // f).T)]
        got = q.max_logodds_at(spec, params, state, pts[: len(keys)], f)
        np.testing.assert_array_equal(got, np.asarray(ref, np.float32))


def _brute_cast(dlo, spec, o, d, max_range):
    """March in steps of res/200 and report the first sample inside an occupied voxel."""
    ts = np.arange(0.0, max_range, spec.resolution_m / 200)
    p = o[None] + ts[:, None] * d[None]
    k = _keys(spec, p)
    inside = np.all((k >= 0) & (k < np.asarray(spec.n_voxels)), 1)
    occ = np.zeros(len(ts), bool)
    occ[inside] = dlo[tuple(k[inside].T)] > 0
    i = np.argmax(occ)
    return (True, ts[i], k[i]) if occ[i] else (False, np.inf, None)


def test_cast_ray(world):
    spec, params, state, dlo, _ = world
    rng = np.random.default_rng(1)
    o = np.array([0.37, 0.21, 1.23])
    d = rng.normal(size=(300, 3))
    d[:, 2] = -np.abs(d[:, 2]) * 0.3
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    max_range = 12.0
    steps = int(np.ceil(np.sqrt(3) * max_range / spec.resolution_m)) + 3
    f = jax.jit(q.cast_ray, static_argnums=(0, 5, 6))
    hit, rng_m, key = f(spec, params, state, o, d, max_range, steps)
    hit, rng_m, key = map(np.asarray, (hit, rng_m, key))
    agree = 0
    for i in range(len(d)):
        h_ref, t_ref, k_ref = _brute_cast(dlo, spec, o, d[i], max_range)
        if h_ref == hit[i] and (
            not h_ref or (abs(t_ref - rng_m[i]) < 0.002 and (k_ref == key[i]).all())
        ):
            agree += 1
    assert hit.sum() > 100
    # Only rays grazing a voxel edge or corner (missed by the sampled march) may differ.
    assert agree >= len(d) - 3


def _band_idx(spec, band):
    zc = spec.origin_m[2] + (np.arange(spec.n_voxels[2]) + 0.5) * spec.resolution_m
    return (zc >= band[0]) & (zc <= band[1])


def test_projections_full_extent(world):
    spec, params, state, dlo, dh = world
    b = _band_idx(spec, BAND)
    col = dlo[:, :, b]
    known, occ = ~np.isnan(col), col > 0
    obst = np.where(occ.any(-1), OCCUPIED, np.where(known.any(-1), FREE, UNKNOWN))
    free = np.where(occ.any(-1), OCCUPIED, np.where((known & ~occ).all(-1), FREE, UNKNOWN))
    g = q.obstacle_map(spec, params, state, BAND)
    assert isinstance(g, Grid2D) and g.values.shape == spec.n_voxels[:2]
    np.testing.assert_allclose(g.origin_xy_m, spec.origin_m[:2])
    np.testing.assert_array_equal(g.values, obst)
    np.testing.assert_array_equal(q.known_free_map(spec, params, state, BAND).values, free)
    assert (obst == OCCUPIED).sum() > 100 and (free == FREE).sum() > 1000
    # Top-down labels over the whole height.
    occ3 = dlo > 0
    top = spec.n_voxels[2] - 1 - np.argmax(occ3[:, :, ::-1], axis=-1)
    ix, iy = np.indices(spec.n_voxels[:2])
    lab = np.argmax(dh[ix, iy, top], -1)
    lab_ref = np.where(occ3.any(-1), lab, -1)
    lm = q.label_map(spec, params, state)
    np.testing.assert_array_equal(lm.values, lab_ref)
    assert len(np.unique(lab_ref)) >= 4


def test_projection_windows_match_full_extent(world):
    spec, params, state, _, _ = world
    full = np.asarray(q.obstacle_map(spec, params, state, BAND).values)
    full_lab = np.asarray(q.label_map(spec, params, state).values)
    fn = jax.jit(q.obstacle_map, static_argnums=(0, 3, 5))
    for center in ([1.03, -2.71], [-23.5, 19.0], [0.0, 0.0]):
        shape = (61, 40)
        g = fn(spec, params, state, BAND, np.asarray(center, np.float32), shape)
        c0 = np.floor((np.asarray(center) - spec.origin_m[:2]) / spec.resolution_m).astype(int)
        c0 -= np.array(shape) // 2
        ref = np.full(shape, UNKNOWN, np.int8)
        lab_ref = np.full(shape, -1)
        for i in range(shape[0]):
            for j in range(shape[1]):
                x, y = c0[0] + i, c0[1] + j
                if 0 <= x < full.shape[0] and 0 <= y < full.shape[1]:
                    ref[i, j] = full[x, y]
                    lab_ref[i, j] = full_lab[x, y]
        np.testing.assert_array_equal(g.values, ref)
        np.testing.assert_allclose(g.origin_xy_m, spec.origin_m[:2] + c0 * spec.resolution_m)
        lw = q.label_map(spec, params, state, None, np.asarray(center, np.float32), shape)
        np.testing.assert_array_equal(lw.values, lab_ref)


def _bfs_regions(mask, connectivity):
    seen = np.zeros_like(mask)
    nbrs = [(a, b) for a in (-1, 0, 1) for b in (-1, 0, 1) if (a, b) != (0, 0)]
    if connectivity == 4:
        nbrs = [(a, b) for a, b in nbrs if abs(a) + abs(b) == 1]
    out = []
    for start in zip(*np.nonzero(mask), strict=True):
        if seen[start]:
            continue
        seen[start] = True
        dq, cells = collections.deque([start]), []
        while dq:
            c = dq.popleft()
            cells.append(c)
            for a, b in nbrs:
                n = (c[0] + a, c[1] + b)
                if 0 <= n[0] < mask.shape[0] and 0 <= n[1] < mask.shape[1]:
                    if mask[n] and not seen[n]:
                        seen[n] = True
                        dq.append(n)
        out.append(np.asarray(cells))
    return out


@pytest.mark.parametrize("connectivity", [4, 8])
def test_labelled_regions(world, connectivity):
    spec, params, state, _, _ = world
    lm = q.label_map(spec, params, state)
    for cls in (2, 3):
        regions = q.labelled_regions(lm, cls, connectivity=connectivity)
        ref = _bfs_regions(np.asarray(lm.values) == cls, connectivity)
        assert len(regions) == len(ref) > 0
        ref_stats = sorted(
            (len(c), *(spec.origin_m[:2] + (c.mean(0) + 0.5) * spec.resolution_m)) for c in ref
        )
        got = sorted((r.n_cells, *r.centroid_xy_m) for r in regions)
        np.testing.assert_allclose(got, ref_stats, atol=1e-9)
        assert all(r.class_id == cls for r in regions)
        assert regions[0].n_cells == max(len(c) for c in ref)


def test_max_pool_levels():
    rng = np.random.default_rng(2)
    v = rng.choice([UNKNOWN, FREE, OCCUPIED], size=(13, 10), p=[0.3, 0.65, 0.05]).astype(np.int8)
    g = Grid2D(v, np.array([1.0, -2.0], np.float32), 0.1)
    levels = q.coarse_levels(g, 3)
    assert [lv.values.shape for lv in levels] == [(13, 10), (7, 5), (4, 3)]
    for lv, f in zip(levels[1:], (2, 4), strict=True):
        assert lv.resolution_m == pytest.approx(0.1 * f)
        for i in range(lv.values.shape[0]):
            for j in range(lv.values.shape[1]):
                tile = v[i * f : (i + 1) * f, j * f : (j + 1) * f]
                full = tile.size == f * f
                want = (
                    OCCUPIED
                    if (tile == OCCUPIED).any()
                    else UNKNOWN
                    if (tile == UNKNOWN).any() or not full
                    else FREE
                )
                assert lv.values[i, j] == want


# ------------------------------------------------------------------ two-level index


def _pack_index(dense: np.ndarray, rng) -> tuple[np.ndarray, np.ndarray]:
    """NumPy reference of the index layout (octomap module docstring): a page per superblock
    of 8^3 blocks holding a non-unknown block, in random page order, entry
    ``(bx % 8) * 64 + (by % 8) * 8 + bz % 8``. Returns ``(top_index, pages in use)``."""
    n_sb = [-(-n // 8) for n in dense.shape]
    padded = np.full([8 * n for n in n_sb], om.UNKNOWN_BLOCK, np.int32)
    padded[tuple(slice(0, n) for n in dense.shape)] = dense
    tiles = padded.reshape(n_sb[0], 8, n_sb[1], 8, n_sb[2], 8).transpose(0, 2, 4, 1, 3, 5)
    tiles = tiles.reshape(*n_sb, 512)
    observed = np.argwhere(np.any(tiles != om.UNKNOWN_BLOCK, axis=-1))
    observed = observed[rng.permutation(len(observed))]
    top = np.full(n_sb, om.NO_PAGE, np.int32)
    top[tuple(observed.T)] = np.arange(len(observed))
    return top, tiles[tuple(observed.T)]


@settings(deadline=None, max_examples=10)
@given(st.integers(0, 2**31 - 1), st.sampled_from([(19, 9, 5), (8, 16, 3), (30, 25, 6)]))
def test_two_level_lookup_equals_the_dense_view(seed, n_blocks):
    """A random sparse index (slots, PRUNED, UNKNOWN) packed into pages by a NumPy reference:
    block_slots answers every block as the dense array (UNKNOWN outside the map), and
    dense_index rebuilds it."""
    rng = np.random.default_rng(seed)
    spec = om.OctoMapSpec(
        resolution_m=0.2,
        origin_m=(0.0, 0.0, 0.0),
        extent_m=tuple(n * 1.6 for n in n_blocks),
        n_classes=2,
        capacity_blocks=64,
    )
    assert spec.n_blocks == n_blocks
    dense = np.full(n_blocks, om.UNKNOWN_BLOCK, np.int32)
    cells = rng.choice(dense.size, size=rng.integers(0, 60), replace=False)
    vals = rng.permutation(dense.size)[: len(cells)].astype(np.int32)
    dense.reshape(-1)[cells] = np.where(rng.random(len(cells)) < 0.3, om.PRUNED_BLOCK, vals)
    top, used = _pack_index(dense, rng)
    state = om.init_state(spec)
    pages = np.asarray(state.pages).copy()
    pages[: len(used)] = used
    state = dataclasses.replace(
        state, top_index=jnp.asarray(top), pages=jnp.asarray(pages), n_pages=jnp.int32(len(used))
    )
    every = np.argwhere(np.ones(n_blocks, bool))
    outside = np.array([[-1, 0, 0], [0, -9, 2], [n_blocks[0], 0, 0], [0, 0, n_blocks[2]],
                        [8 * spec.n_superblocks[0], 0, 0], [4, 3, 99]])  # fmt: skip
    keys = np.concatenate([every, outside]).astype(np.int32)
    want = np.concatenate([dense[tuple(every.T)], np.full(len(outside), om.UNKNOWN_BLOCK)])
    np.testing.assert_array_equal(np.asarray(om.block_slots(state, keys)), want)
    np.testing.assert_array_equal(q.dense_index(spec, state), dense)
