"""Insert kernel: semantic update rule, bad input, buckets/recompiles, capacity, pruning."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from get_jax.mapping import octomap as om
from get_jax.mapping import octomap_query as q
from get_jax.sim.analytic import demo_scene, make_scene, scan
from get_jax.testing import TraceCounter

K = 5


def small_spec(**kw) -> om.OctoMapSpec:
    d = dict(
        resolution_m=0.2,
        origin_m=(-24.0, -20.0, -1.0),
        extent_m=(48.0, 40.0, 9.6),
        n_classes=K,
        capacity_blocks=4096,
        window_blocks=(24, 24, 6),
        max_blocks_per_scan=4096,
        buckets=(1024, 4096, 8192),
    )
    d.update(kw)
    return om.OctoMapSpec(**d)


def state_arrays(state) -> dict[str, np.ndarray]:
    return {k: np.asarray(v).copy() for k, v in vars(state).items()}


def assert_same_state(a, b, skip=()):
    a = a if isinstance(a, dict) else state_arrays(a)
    b = b if isinstance(b, dict) else state_arrays(b)
    for k in a:
        if k not in skip:
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def demo_scan(i=0, n_az=90, n_el=12, **kw):
    origin = np.array([-3.0 + 0.71 * i, 0.33 * i, 1.3])
    pts, lab = scan(demo_scene(), origin, n_az=n_az, n_el=n_el, max_range_m=15.0, **kw)
    return pts.astype(np.float32), lab, origin


# ------------------------------------------------------------------ semantic update rule


def reference_update(params, lo, l_old, c_old, marks):
    """NumPy port of the per-voxel rule (module docstring of octomap.py)."""
    l_new = l_old.copy()
    c_new = c_old.astype(np.int64).copy()
    for i in np.ndindex(marks.shape):
        m = marks[i]
        if m == 0:
            continue
        base = 0.0 if np.isnan(l_old[i]) else l_old[i]
        u = lo["hit"] if m >= 2 else lo["miss"]
        l_new[i] = np.clip(np.float32(base) + np.float32(u), lo["min"], lo["max"])
        if m == 1:
            c_new[i] -= params.class_miss_step
        elif m >= 3:
            d = np.full(K, -params.class_other_step)
            d[m - 3] = params.class_hit_step
            c_new[i] += d
    c_new = np.clip(c_new, params.class_min, params.class_max).astype(np.int8)
    return l_new.astype(np.float32), c_new


@settings(deadline=None, max_examples=15)
@given(st.integers(0, 2**31 - 1))
def test_block_update_matches_numpy_reference(seed):
    rng = np.random.default_rng(seed)
    params = om.OctoMapParams()
    lo = om.occupancy_logodds(params)
    g = 4
    marks = rng.integers(0, K + 3, size=(g, 512)).astype(np.uint8)
    l_old = rng.uniform(-2.0, 3.5, size=(g, 512)).astype(np.float32)
    l_old[rng.random((g, 512)) < 0.3] = np.nan
    c_old = rng.integers(-10, 11, size=(g, 512, K)).astype(np.int8)
    spec = small_spec()
    l_new, c_new = om._update_blocks(
        spec, params, {k: jnp.float32(v) for k, v in lo.items()}, l_old, c_old, marks
    )
    l_ref, c_ref = reference_update(params, lo, l_old, c_old, marks)
    np.testing.assert_array_equal(np.asarray(l_new), l_ref)
    np.testing.assert_array_equal(np.asarray(c_new), c_ref)


def _sphere_targets(n, radius, rng):
    """Well-separated target points on a sphere (distinct voxels, no ray crosses another)."""
    az = np.linspace(0, 2 * np.pi, n, endpoint=False) + 0.05
    el = np.where(np.arange(n) % 2 == 0, 0.25, -0.25)
    d = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], -1)
    return d * radius


def test_noisy_labels_converge_to_majority_and_match_reference():
    spec = small_spec()
    params = om.OctoMapParams()
    m = om.SemanticOctoMap(spec, params)
    rng = np.random.default_rng(3)
    origin = np.array([0.13, -0.07, 1.11])
    n = 12
    targets = origin + _sphere_targets(n, 4.0, rng)
    majority = rng.integers(0, K, n)
    h_ref = np.zeros((n, K), np.int64)
    for _ in range(40):
        seen = rng.random(n) < 0.8
        noisy = rng.random(n) < 0.3
        lab = np.where(noisy, rng.integers(-1, K, n), majority)
        m.insert(targets[seen], origin, lab[seen])
        for i in np.flatnonzero(seen):
            if lab[i] >= 0:
                d = np.full(K, -params.class_other_step)
                d[lab[i]] = params.class_hit_step
                h_ref[i] = np.clip(h_ref[i] + d, params.class_min, params.class_max)
    keys, _ = q.world_to_key(spec, targets)
    _, h = q.lookup_keys(spec, params, m.state, keys)
    np.testing.assert_array_equal(np.asarray(h), h_ref)
    labels = np.asarray(q.label_at(spec, params, m.state, targets))
    np.testing.assert_array_equal(labels, majority)
    p = np.asarray(q.class_probabilities_at(spec, params, m.state, targets))
    np.testing.assert_allclose(p.sum(-1), 1.0, rtol=1e-6)
    # The origin voxel is missed once per scan: every class at the floor, occupancy free.
    _, h0 = q.lookup_keys(spec, params, m.state, q.world_to_key(spec, origin[None])[0])
    assert np.all(np.asarray(h0) == params.class_min)
    assert int(q.occupancy_at(spec, params, m.state, origin[None])[0]) == 0


def test_hit_wins_over_miss_once_per_scan():
    """Two rays through one voxel, one ending in it: one hit, counted once."""
    spec = small_spec()
    params = om.OctoMapParams()
    m = om.SemanticOctoMap(spec, params)
    origin = np.array([0.1, 0.1, 1.1])
    p_end = np.array([1.1, 0.1, 1.1])
    pts = np.stack([p_end, p_end + [2.0, 0, 0], p_end + [0.02, 0.01, 0.0]])
    m.insert(pts, origin)
    lo = om.occupancy_logodds(params)
    got = float(q.log_odds_at(spec, params, m.state, p_end[None])[0])
    assert got == lo["hit"]
    mid = float(q.log_odds_at(spec, params, m.state, np.array([[0.5, 0.1, 1.1]]))[0])
    assert mid == lo["miss"]


# ------------------------------------------------------------------ bad input


BAD_POINTS = {
    "nan": [np.nan, 1.0, 1.0],
    "pos_inf": [np.inf, 0.0, 1.0],
    "neg_inf": [1.0, -np.inf, 1.0],
    "huge": [1e30, 1e30, 1.0],  # beyond OctoMap's key range: OctoMap drops it too
    "neg_huge": [-1e30, 2.0, 1.0],
}


@pytest.mark.parametrize("case", sorted(BAD_POINTS) + ["zero_length", "masked"])
def test_bad_points_are_dropped_and_change_nothing_else(case):
    spec = small_spec()
    params = om.OctoMapParams()
    pts, lab, origin = demo_scan()
    if case == "zero_length":
        bad = origin.astype(np.float32)[None].repeat(3, 0)
    elif case == "masked":
        bad = np.array([[5.0, 5.0, 1.0]] * 3, np.float32)
    else:
        bad = np.array([BAD_POINTS[case]] * 3, np.float32)
    mixed = np.concatenate([pts[:50], bad, pts[50:]])
    mixed_lab = np.concatenate([lab[:50], [1, 2, 3], lab[50:]])
    valid = np.ones(len(mixed), bool)
    if case == "masked":
        valid[50:53] = False
    a = om.SemanticOctoMap(spec, params)
    info = a.insert(mixed, origin, mixed_lab, valid)
    b = om.SemanticOctoMap(spec, params)
    b.insert(pts, origin, lab)
    assert info.n_used == len(pts)
    assert_same_state(a.state, b.state)
    assert np.all(
        np.isfinite(np.asarray(a.state.log_odds)) | np.isnan(np.asarray(a.state.log_odds))
    )


def test_ray_leaving_the_map_marks_its_free_space_inside_and_no_hit():
    """Clipped at the border (issue 20): free inside the map, no hit, nothing outside stored."""
    spec = small_spec(window_blocks=(30, 26, 6))
    params = om.OctoMapParams()
    origin = np.array([-3.0, 0.0, 1.3])
    end = np.array([[30.0, 0.0, 1.3], [-3.0, 0.0, 40.0]], np.float32)  # out through x, z
    m = om.SemanticOctoMap(spec, params)
    info = m.insert(end, origin, np.array([2, 3]))
    assert (info.n_used, info.n_outside, info.n_unaddressable) == (2, 2, 0)
    lo = om.occupancy_logodds(params)
    # voxel centres from the origin's voxel to the map's faces (x < 24 m, z < 8.6 m)
    along_x = np.stack([-2.9 + 0.2 * np.arange(135), np.full(135, 0.1), np.full(135, 1.3)], -1)
    along_z = np.stack([np.full(37, -2.9), np.full(37, 0.1), 1.3 + 0.2 * np.arange(37)], -1)
    for p in (along_x, along_z):
        np.testing.assert_array_equal(q.log_odds_at(spec, params, m.state, p), lo["miss"])
    occ = np.asarray(q.occupancy_at(spec, params, m.state, along_x))
    assert np.all(occ == 0)
    keys, _, _ = q.export_voxels(spec, params, m.state)
    assert len(keys) == 135 + 37 - 1  # the origin voxel is on both rays
    # Far beyond OctoMap's +-32768-voxel range (6553.6 m at 0.2 m) OctoMap drops the ray.
    info = om.SemanticOctoMap(spec, params).insert(np.array([[7000.0, 0, 1.3]]), origin)
    assert (info.n_used, info.n_unaddressable) == (0, 1)


def test_empty_scan_changes_nothing():
    spec = small_spec()
    params = om.OctoMapParams()
    m = om.SemanticOctoMap(spec, params)
    pts, lab, origin = demo_scan()
    m.insert(pts, origin, lab)
    before = state_arrays(m.state)
    info = m.insert(np.zeros((0, 3), np.float32), origin)
    assert info.n_used == 0
    assert_same_state(before, m.state, skip=("n_scans",))


@pytest.mark.parametrize(
    "origin", [[np.nan, 0, 1], [0, np.inf, 1], [30.0, 0.0, 1.0], [0, 0, -5.0], [1e30, 0, 0]]
)
def test_bad_origin_is_refused_and_map_untouched(origin):
    spec = small_spec()
    m = om.SemanticOctoMap(spec)
    pts, lab, o = demo_scan()
    m.insert(pts, o, lab)
    before = state_arrays(m.state)
    with pytest.raises(ValueError, match="origin"):
        m.insert(pts, origin, lab)
    assert_same_state(before, m.state)


def test_bad_labels_and_shapes_are_refused():
    m = om.SemanticOctoMap(small_spec())
    pts, lab, o = demo_scan()
    with pytest.raises(ValueError, match="labels"):
        m.insert(pts, o, np.full(len(pts), K))
    with pytest.raises(ValueError, match="shape"):
        m.insert(pts[:, :2], o)
    with pytest.raises(ValueError, match="bucket"):
        m.insert(np.zeros((9000, 3), np.float32) + [1.0, 1.0, 1.0], o)


def test_scans_within_a_bucket_do_not_recompile():
    spec = small_spec()
    params = om._params_f64(om.OctoMapParams(max_range_m=12.0))
    counter = TraceCounter(om.insert_rays_kernel)
    f = jax.jit(counter, static_argnums=0, donate_argnums=2)
    state = om.init_state(spec)
    sizes = set()
    for i, n in enumerate([1100, 2000, 3900]):
        pts, lab, origin = demo_scan(i, n_az=180, n_el=24)
        rays, info = om.prepare_scan(spec, params, pts[:n], origin, lab[:n])
        sizes.add(info.bucket)
        with jax.enable_x64(True):
            state, _ = f(spec, params, state, rays)
    assert sizes == {4096}
    assert counter.count == 1
    before = om._insert_jit._cache_size()
    m = om.SemanticOctoMap(spec, om.OctoMapParams(max_range_m=12.0))
    for i, n in enumerate([1500, 2500, 3000]):
        pts, lab, origin = demo_scan(i, n_az=180, n_el=24)
        m.insert(pts[:n], origin, lab[:n])
    assert om._insert_jit._cache_size() - before <= 1


# ------------------------------------------------------------------ capacity


def test_capacity_exhausted_raises_and_keeps_map():
    spec = small_spec(capacity_blocks=40)
    m = om.SemanticOctoMap(spec)
    pts, lab, origin = demo_scan()
    m.insert(pts[:3], origin, lab[:3])
    before = state_arrays(m.state)
    with pytest.raises(om.OctoMapError, match="pool exhausted"):
        m.insert(pts, origin, lab)
    assert_same_state(before, m.state, skip=("error",))
    assert int(m.state.error) == om.ERR_CAPACITY


def test_page_pool_exhausted_raises_and_keeps_map():
    """A pool of index pages just large enough for a first scan refuses a wider one whole."""
    pts, lab, origin = demo_scan()
    probe = om.SemanticOctoMap(small_spec())
    probe.insert(pts[:3], origin, lab[:3])
    n_first = int(probe.state.n_pages)
    probe.insert(pts, origin, lab)
    assert 0 < n_first < int(probe.state.n_pages)
    spec = small_spec(capacity_pages=n_first)
    assert spec.pool_pages == n_first
    m = om.SemanticOctoMap(spec)
    m.insert(pts[:3], origin, lab[:3])
    before = state_arrays(m.state)
    with pytest.raises(om.OctoMapError, match="page pool exhausted") as exc:
        m.insert(pts, origin, lab)
    assert int(m.state.error) == om.ERR_PAGES
    assert exc.value.state is m.state
    assert_same_state(before, m.state, skip=("error",))
    # ... and keeps integrating scans that fit.
    m.insert(pts[:3], origin, lab[:3])
    assert int(m.state.n_scans) == 2 and int(m.state.n_pages) == n_first


def test_too_many_blocks_per_scan_raises_and_keeps_map():
    spec = small_spec(max_blocks_per_scan=64, group_blocks=64)
    m = om.SemanticOctoMap(spec)
    pts, lab, origin = demo_scan()
    with pytest.raises(om.OctoMapError, match="max_blocks_per_scan"):
        m.insert(pts, origin, lab)
    assert int(m.state.n_free) == spec.capacity_blocks
    assert np.all(q.dense_index(spec, m.state) == om.UNKNOWN_BLOCK)


def test_window_too_small_is_refused():
    spec = small_spec(window_blocks=(4, 4, 4))
    m = om.SemanticOctoMap(spec)
    pts, lab, origin = demo_scan()
    with pytest.raises(ValueError, match="window_blocks"):
        m.insert(pts, origin, lab)


# ------------------------------------------------------------------ pruning


def test_pruning_is_lossless():
    """Same scans with and without pruning: every voxel and every query answers the same."""
    params = om.OctoMapParams(max_range_m=6.0)
    # A ceiling so upward rays return and the air near the sensor is traversed densely.
    room = make_scene(
        boxes=[((-30, -30, 3.0), (30, 30, 3.5), 1), ((2.1, -1.3, 0), (3.3, 1.1, 1.9), 2)],
        cylinders=[((-1.9, 0.7, 0.3), (0.0, 2.5), 3)],
        class_names=("ground", "ceiling", "box", "pillar"),
    )
    maps = {}
    for prune in (True, False):
        spec = small_spec(prune=prune)
        m = om.SemanticOctoMap(spec, params)
        for i in range(8):
            origin = np.array([0.03 + 0.21 * (i % 3), -0.11 * (i % 2), 1.17])
            pts, lab = scan(room, origin, 180, 45, -1.45, 1.45, max_range_m=30.0, yaw_rad=0.01 * i)
            m.insert(pts, origin, lab)
        maps[prune] = (spec, m)
    (sp, mp), (su, mu) = maps[True], maps[False]
    n_pruned = int(np.sum(q.dense_index(sp, mp.state) == om.PRUNED_BLOCK))
    assert n_pruned >= 2
    assert int(mp.state.n_free) > int(mu.state.n_free)
    kp, lp, hp = q.export_voxels(sp, params, mp.state)
    ku, lu, hu = q.export_voxels(su, params, mu.state)
    op, ou = np.lexsort(kp.T), np.lexsort(ku.T)
    np.testing.assert_array_equal(kp[op], ku[ou])
    np.testing.assert_array_equal(lp[op], lu[ou])
    np.testing.assert_array_equal(hp[op], hu[ou])
    rng = np.random.default_rng(0)
    pts = rng.uniform([-10, -10, -1], [10, 10, 6], size=(5000, 3)).astype(np.float32)
    for fn in (q.log_odds_at, q.occupancy_at, q.label_at, q.class_probabilities_at):
        np.testing.assert_array_equal(fn(sp, params, mp.state, pts), fn(su, params, mu.state, pts))
    for fn in (q.obstacle_map, q.known_free_map):
        np.testing.assert_array_equal(
            fn(sp, params, mp.state, (0.1, 1.5)).values, fn(su, params, mu.state, (0.1, 1.5)).values
        )
    np.testing.assert_array_equal(
        q.label_map(sp, params, mp.state).values, q.label_map(su, params, mu.state).values
    )
    for f in (2, 8):
        np.testing.assert_array_equal(
            q.max_logodds_at(sp, params, mp.state, pts, f),
            q.max_logodds_at(su, params, mu.state, pts, f),
        )


def test_window_as_tall_as_the_map_takes_scans_touching_top_and_bottom():
    """The window's one-voxel slack is clipped to the map, so window z = map z suffices."""
    spec = small_spec(window_blocks=(24, 24, 6))
    assert spec.n_blocks[2] == 6
    m = om.SemanticOctoMap(spec)
    origin = np.array([0.1, 0.1, 4.0])
    pts = np.array([[3.0, 0.5, -0.95], [2.0, -1.0, 8.55], [4.0, 4.0, 1.0]], np.float32)
    info = m.insert(pts, origin)
    assert info.n_used == 3
    occ = q.occupancy_at(spec, om.OctoMapParams(), m.state, pts)
    np.testing.assert_array_equal(occ, [1, 1, 1])
