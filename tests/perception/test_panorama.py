"""Panorama geometry, segments, point labelling, per-segment kernels and their bad inputs."""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from get_jax.geometry import make_transform, pose_to_transform, rpy_to_rotation3
from get_jax.perception import panorama as pn
from get_jax.testing import TraceCounter

ROOT = Path(__file__).resolve().parents[2]
SPEC = pn.PanoramaSpec(width_px=360, height_px=180, n_segments=11)


def circ_diff(a, b, period):
    d = np.mod(np.asarray(a, np.float64) - np.asarray(b, np.float64) + period / 2, period)
    return np.abs(d - period / 2)


# ---------------------------------------------------------------------------- spec and segments


@pytest.mark.parametrize("n", [2, 4, 10, 12])
def test_even_n_refused_with_reason(n):
    with pytest.raises(ValueError, match="junction of the two middle segments"):
        pn.PanoramaSpec(width_px=64, height_px=32, n_segments=n)


def test_bad_spec_values_refused():
    with pytest.raises(ValueError):
        pn.PanoramaSpec(width_px=0, height_px=32)
    with pytest.raises(ValueError):
        pn.PanoramaSpec(width_px=5, height_px=32, n_segments=11)
    with pytest.raises(TypeError):
        pn.PanoramaSpec(width_px=64.0, height_px=32)


def test_segment_center_azimuths_and_heading_segment():
    az = np.asarray(pn.segment_center_azimuths(SPEC))
    n = SPEC.n_segments
    np.testing.assert_allclose(az, np.pi - (np.arange(n) + 0.5) * 2 * np.pi / n, atol=1e-6)
    assert az[(n - 1) // 2] == 0.0
    assert az[0] > 2.5 and az[-1] < -2.5  # D_0 and D_(N-1) point behind, left then right
    assert int(pn.segment_of_azimuth(SPEC, 0.0)) == (n - 1) // 2
    assert int(pn.segment_of_azimuth(SPEC, 0.5 * np.pi)) < (n - 1) // 2  # left is left of centre


def test_segment_directions_world():
    yaw = 0.7
    theta = np.asarray(pn.segment_directions_world(SPEC, yaw))
    expect = np.asarray(pn.segment_center_azimuths(SPEC)) + yaw
    assert np.all(circ_diff(theta, expect, 2 * np.pi) < 1e-6)
    assert np.all((theta >= -np.pi) & (theta < np.pi))
    seg = pn.segment_of_world_yaw(SPEC, yaw, theta)
    np.testing.assert_array_equal(np.asarray(seg), np.arange(SPEC.n_segments))


@pytest.mark.parametrize("w,n", [(360, 11), (2048, 11), (2448, 11), (100, 3), (37, 7), (11, 11)])
def test_segment_columns_partition_and_membership(w, n):
    spec = pn.PanoramaSpec(width_px=w, height_px=8, n_segments=n)
    cols = pn.segment_columns(spec)
    assert cols[0, 0] == 0 and cols[-1, 1] == w
    np.testing.assert_array_equal(cols[1:, 0], cols[:-1, 1])
    assert np.all(cols[:, 1] > cols[:, 0])
    per_col = pn.column_segments(spec)
    for i, (a, b) in enumerate(cols):
        assert np.all(per_col[a:b] == i)
    # integer columns, float centres and centre azimuths agree everywhere
    c = np.arange(w)
    np.testing.assert_array_equal(np.asarray(pn.segment_of_pixel(spec, jnp.asarray(c))), per_col)
    np.testing.assert_array_equal(
        np.asarray(pn.segment_of_pixel(spec, jnp.asarray(c + 0.5, jnp.float32))), per_col
    )
    az = np.pi - (c + 0.5) * 2 * np.pi / w
    np.testing.assert_array_equal(
        np.asarray(pn.segment_of_azimuth(spec, jnp.asarray(az, jnp.float32))), per_col
    )
    # the heading (centre of the image) is in the middle segment
    assert per_col[w // 2] == (n - 1) // 2


def test_segment_of_azimuth_wraps_and_marks_nonfinite():
    az = jnp.asarray([np.pi, -np.pi, 3 * np.pi, 2 * np.pi, np.nan, np.inf], jnp.float32)
    seg = np.asarray(pn.segment_of_azimuth(SPEC, az))
    assert seg[0] == 0 and seg[1] == 0 and seg[2] == 0
    assert seg[3] == 5
    assert seg[4] == -1 and seg[5] == -1


def test_segment_of_points_pose_and_transform_agree():
    rng = np.random.default_rng(0)
    pts = rng.uniform(-20, 20, size=(500, 3)).astype(np.float32)
    pose = np.array([1.0, -2.0, 0.9], np.float32)
    T = pose_to_transform(jnp.array([1.0, -2.0, 0.3]), 0.9)
    a = np.asarray(pn.segment_of_points(SPEC, pose, pts))
    b = np.asarray(pn.segment_of_points(SPEC, T, pts))
    rel = pts[:, :2] - pose[:2]
    az = np.arctan2(rel[:, 1], rel[:, 0]) - pose[2]
    expect = np.floor(np.mod(np.pi - az, 2 * np.pi) * SPEC.n_segments / (2 * np.pi)).astype(int)
    # away from borders, all three agree
    frac = np.mod(np.pi - az, 2 * np.pi) * SPEC.n_segments / (2 * np.pi)
    safe = np.abs(frac - np.round(frac)) > 1e-4
    np.testing.assert_array_equal(a[safe], expect[safe])
    np.testing.assert_array_equal(b[safe], expect[safe])
    bad = pts.copy()
    bad[:3] = [np.nan, 0, 0]
    assert np.all(np.asarray(pn.segment_of_points(SPEC, pose, bad))[:3] == -1)
    assert np.all(np.asarray(pn.segment_of_points(SPEC, pose * np.nan, pts)) == -1)
    with pytest.raises(ValueError, match="pose_or_T"):
        pn.segment_of_points(SPEC, np.zeros(4), pts)


# ---------------------------------------------------------------------------------- projection


@settings(deadline=None, max_examples=40)
@given(st.integers(0, 2**31 - 1))
def test_atan2_matches_numpy(seed):
    rng = np.random.default_rng(seed)
    x = (rng.normal(size=500) * 10.0 ** rng.uniform(-6, 6, size=500)).astype(np.float32)
    y = (rng.normal(size=500) * 10.0 ** rng.uniform(-6, 6, size=500)).astype(np.float32)
    got = np.asarray(pn.atan2(jnp.asarray(y), jnp.asarray(x)))
    np.testing.assert_allclose(got, np.arctan2(y.astype(np.float64), x), rtol=0, atol=4e-7)


def test_atan2_special_values():
    inf, nan = np.inf, np.nan
    y = np.float32([0, -0.0, 0, -0.0, 1, -1, 0, inf, -inf, inf, 1, nan, 0])
    x = np.float32([1, 1, -1, -1, 0, 0, 0, 1, 1, inf, -inf, 1, nan])
    got = np.asarray(pn.atan2(jnp.asarray(y), jnp.asarray(x)))
    np.testing.assert_allclose(got, np.arctan2(y, x), atol=1e-6)
    assert np.signbit(got[3]) and got[3] == np.float32(-np.pi)  # the seam keeps its side


def test_pixel_to_ray_conventions():
    spec = pn.PanoramaSpec(width_px=400, height_px=200, n_segments=11)
    ray = np.asarray(pn.pixel_to_ray(spec, jnp.float32(200.0), jnp.float32(100.0)))
    np.testing.assert_allclose(ray, [1, 0, 0], atol=1e-6)  # centre = heading
    ray = np.asarray(pn.pixel_to_ray(spec, jnp.float32(100.0), jnp.float32(100.0)))
    np.testing.assert_allclose(ray, [0, 1, 0], atol=1e-6)  # left quarter = robot's left
    ray = np.asarray(pn.pixel_to_ray(spec, jnp.float32(0.0), jnp.float32(100.0)))
    np.testing.assert_allclose(ray, [-1, 0, 0], atol=1e-6)  # edge = behind
    np.testing.assert_allclose(np.asarray(pn.pixel_to_ray(spec, 0.0, 0.0)), [0, 0, 1], atol=1e-7)
    np.testing.assert_allclose(np.asarray(pn.pixel_to_ray(spec, 0.0, 200.0)), [0, 0, -1], atol=1e-7)
    # integer indices are pixel centres
    a = np.asarray(pn.pixel_to_ray(spec, jnp.int32(3), jnp.int32(7)))
    b = np.asarray(pn.pixel_to_ray(spec, jnp.float32(3.5), jnp.float32(7.5)))
    np.testing.assert_array_equal(a, b)
    rays = np.asarray(pn.pixel_center_rays(spec))
    assert rays.shape == (200, 400, 3)
    np.testing.assert_allclose(np.linalg.norm(rays, axis=-1), 1.0, atol=1e-6)
    np.testing.assert_array_equal(rays[7, 3], a)


def test_pixel_center_rays_round_trip_exact_pixels():
    spec = pn.PanoramaSpec(width_px=2048, height_px=1024, n_segments=11)
    u, v = pn.ray_to_pixel(spec, pn.pixel_center_rays(spec))
    col, row = pn.pixel_indices(spec, u, v)
    np.testing.assert_array_equal(np.asarray(col), np.broadcast_to(np.arange(2048), (1024, 2048)))
    np.testing.assert_array_equal(
        np.asarray(row), np.broadcast_to(np.arange(1024)[:, None], (1024, 2048))
    )


W_H = st.sampled_from([(360, 180), (2048, 1024), (2448, 1224), (37, 19)])


@settings(deadline=None, max_examples=60)
@given(W_H, st.floats(0.0, 1.0), st.floats(0.0, 1.0))
def test_pixel_ray_pixel_round_trip(wh, fu, fv):
    w, h = wh
    spec = pn.PanoramaSpec(width_px=w, height_px=h, n_segments=11)
    u, v = np.float32(fu * w), np.float32(fv * h)
    ray = pn.pixel_to_ray(spec, u, v)
    assert abs(float(jnp.linalg.norm(ray)) - 1.0) < 1e-6
    u2, v2 = pn.ray_to_pixel(spec, ray)
    assert abs(float(v2) - float(v)) < 1e-2
    if 1e-3 < v < h - 1e-3:  # at the poles (and within float32 reach of them) u is undefined
        assert circ_diff(float(u2), float(u), w) < 1e-2


SEAM_AND_POLES = st.one_of(
    st.floats(-np.pi, np.pi),
    st.sampled_from([np.pi, -np.pi, np.nextafter(np.pi, 0), np.nextafter(-np.pi, 0), 0.0]),
)


@settings(deadline=None, max_examples=60)
@given(
    W_H,
    SEAM_AND_POLES,
    st.one_of(
        st.floats(-np.pi / 2, np.pi / 2), st.sampled_from([np.pi / 2 - 1e-4, -np.pi / 2 + 1e-4])
    ),
    st.floats(0.3, 80.0),
    st.floats(-np.pi, np.pi),
)
def test_point_pixel_ray_round_trip(wh, az, el, r, yaw):
    w, h = wh
    spec = pn.PanoramaSpec(width_px=w, height_px=h, n_segments=11)
    T = np.asarray(
        make_transform(rpy_to_rotation3(0.05, -0.1, yaw), np.array([3.0, -4.0, 1.2])), np.float64
    )
    d_cam = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    p_world = (T[:3, :3] @ (r * d_cam) + T[:3, 3]).astype(np.float32)[None]
    u, v, rng, ok = pn.world_to_pixel(spec, jnp.asarray(T, jnp.float32), p_world)
    assert bool(ok[0])
    assert abs(float(rng[0]) - r) < 1e-4 * (1 + r)
    assert 0.0 <= float(u[0]) < w and 0.0 <= float(v[0]) <= h
    ray = np.asarray(pn.pixel_to_ray(spec, u[0], v[0]), np.float64)
    ray = ray / np.linalg.norm(ray)
    # angle between the rays with atan2(|a x b|, a . b): arccos of a dot product near 1 turns the
    # float32 ray's norm error (~6e-8) into a false angle of sqrt(2 * 6e-8) ~ 3e-4 rad
    err_rad = np.arctan2(np.linalg.norm(np.cross(ray, d_cam)), ray @ d_cam)
    assert err_rad < 1e-2 * np.pi / h + 2e-4


def test_segment_of_points_matches_label_columns():
    spec = pn.PanoramaSpec(width_px=720, height_px=360, n_segments=11)
    rng = np.random.default_rng(3)
    pts = rng.uniform(-30, 30, size=(2000, 3)).astype(np.float32)
    T = jnp.asarray(make_transform(rpy_to_rotation3(0.0, 0.0, -2.5), np.array([1.0, 2.0, 0.5])))
    u, v, _, ok = pn.world_to_pixel(spec, T, pts)
    seg_pix = np.asarray(pn.segment_of_pixel(spec, pn.pixel_indices(spec, u, v)[0]))
    seg_pts = np.asarray(pn.segment_of_points(spec, T, pts))
    x = np.asarray(u) * 11 / 720  # distance from a border in segment units
    safe = np.asarray(ok) & (np.abs(x - np.round(x)) > 0.01)
    np.testing.assert_array_equal(seg_pix[safe], seg_pts[safe])
    assert pn.segment_of_points(spec, T, np.zeros((0, 3), np.float32)).shape == (0,)


def test_documented_nan_outputs():
    assert np.all(np.isnan(np.asarray(pn.segment_directions_world(SPEC, np.float32(np.nan)))))
    assert np.all(np.isnan(np.asarray(pn.pixel_to_ray(SPEC, np.float32(np.nan), 1.0))))
    u, v = pn.ray_to_pixel(SPEC, jnp.asarray([np.nan, 0.0, 1.0], jnp.float32))
    assert np.isnan(float(u)) and np.isnan(float(v))


def test_world_to_pixel_marks_bad_points_and_poses():
    T = jnp.asarray(pose_to_transform(jnp.array([0.0, 0.0, 1.0]), 0.0))
    pts = jnp.asarray(
        [[1, 0, 1], [np.nan, 0, 0], [np.inf, 0, 0], [0, 0, 1], [0, 2, 1]], jnp.float32
    )
    u, v, r, ok = pn.world_to_pixel(SPEC, T, pts)
    np.testing.assert_array_equal(np.asarray(ok), [True, False, False, False, True])
    assert np.all(np.isfinite(np.asarray(u))) and np.all(np.isfinite(np.asarray(r)))
    assert float(u[0]) == pytest.approx(180.0) and float(u[4]) == pytest.approx(90.0)
    _, _, _, ok = pn.world_to_pixel(SPEC, T.at[0, 3].set(jnp.nan), pts)
    assert not np.any(np.asarray(ok))


# ----------------------------------------------------------------------------------- labelling


def synthetic_mask(spec):
    """Labels known per direction: class = 8 * (azimuth octant) + elevation band (0..3)."""
    cols = np.arange(spec.width_px) + 0.5
    rows = np.arange(spec.height_px) + 0.5
    az = np.pi - cols * 2 * np.pi / spec.width_px
    el = np.pi / 2 - rows * np.pi / spec.height_px
    octant = np.floor(np.mod(az, 2 * np.pi) / (np.pi / 4)).astype(int)  # 0..7
    band = np.clip(np.floor((el + np.pi / 2) / (np.pi / 4)), 0, 3).astype(int)
    return (band[:, None] * 8 + octant[None, :]).astype(np.int32)


def true_label(az, el):
    octant = np.floor(np.mod(az, 2 * np.pi) / (np.pi / 4)).astype(int)
    band = np.clip(np.floor((el + np.pi / 2) / (np.pi / 4)), 0, 3).astype(int)
    return band * 8 + octant


def test_label_points_on_synthetic_panorama():
    spec = pn.PanoramaSpec(width_px=720, height_px=360, n_segments=11)
    mask = jnp.asarray(synthetic_mask(spec))
    rng = np.random.default_rng(1)
    n = 4000
    az = rng.uniform(-np.pi, np.pi, n)
    el = rng.uniform(-1.4, 1.4, n)
    r = rng.uniform(1, 50, n)
    yaw = 2.0
    T = np.asarray(make_transform(rpy_to_rotation3(0.0, 0.0, yaw), np.array([10.0, 5.0, 0.6])))
    d = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], -1)
    pts = (r[:, None] * d) @ T[:3, :3].T + T[:3, 3]
    labels = np.asarray(
        pn.label_points(
            spec, jnp.asarray(T, jnp.float32), jnp.asarray(pts, jnp.float32), None, mask
        )
    )
    expect = true_label(az, el)
    # pixel-level alignment: points more than 1e-3 px from a pixel border read their own pixel
    u = (np.pi - az) * spec.width_px / (2 * np.pi)
    v = (np.pi / 2 - el) * spec.height_px / np.pi
    inner = (np.abs(u - np.round(u)) > 1e-3) & (np.abs(v - np.round(v)) > 1e-3)
    want_pixel = np.asarray(mask)[np.floor(v).astype(int), np.floor(u).astype(int) % 720]
    np.testing.assert_array_equal(labels[inner], want_pixel[inner])
    # and direction-level: the label equals the analytic label away from class borders
    assert np.mean(labels == expect) > 0.99


def test_label_points_seam_poles_range_and_valid():
    spec = pn.PanoramaSpec(width_px=360, height_px=180, n_segments=11)
    mask = np.arange(360, dtype=np.int32)[None, :].repeat(180, 0)  # label = column
    T = jnp.eye(4, dtype=jnp.float32)
    eps = 1e-3
    pts = np.array(
        [
            [-10, eps, 0],  # just left of behind: column 0
            [-10, -eps, 0],  # just right of behind: column 359
            [10, 0, 0],  # heading: column 180
            [0, 0, 10],  # zenith pole: unknown
            [1e-3, 0, -10],  # next to the nadir: unknown (elevation limit)
            [0.05, 0, 0],  # nearer than min_range_m: unknown
            [500, 0, 0],  # beyond max_range_m: unknown
            [0, 10, 0],  # left: column 90
            [0, 10, 0],  # same point, but padding (valid False)
        ],
        np.float32,
    )
    valid = np.ones(len(pts), bool)
    valid[-1] = False
    labels = np.asarray(pn.label_points(spec, T, pts, valid, mask))
    np.testing.assert_array_equal(labels, [0, 359, 180, -1, -1, -1, -1, 90, -1])
    params = pn.PanoramaParams(max_range_m=1000.0, min_range_m=0.0)
    labels = np.asarray(pn.label_points(spec, T, pts, valid, mask, params))
    assert labels[5] == 180 and labels[6] == 180


def test_label_points_bad_input():
    spec = pn.PanoramaSpec(width_px=64, height_px=32, n_segments=11)
    mask = np.zeros((32, 64), np.int32)
    T = jnp.eye(4, dtype=jnp.float32)
    pts = np.array([[1, 0, 0], [np.nan, 0, 0], [np.inf, 1, 0], [-np.inf, 0, 0]], np.float32)
    np.testing.assert_array_equal(
        np.asarray(pn.label_points(spec, T, pts, None, mask)), [0, -1, -1, -1]
    )
    # NaN / Inf pose: everything masked out (documented), never a garbage label
    for bad in (np.nan, np.inf):
        labels = pn.label_points(spec, T.at[1, 3].set(bad), pts, None, mask)
        np.testing.assert_array_equal(np.asarray(labels), [-1, -1, -1, -1])
    # empty point set
    empty = pn.label_points(spec, T, np.zeros((0, 3), np.float32), None, mask)
    assert empty.shape == (0,) and empty.dtype == jnp.int32
    # wrong mask shape / dtype, wrong points shape
    with pytest.raises(ValueError, match="mask must have shape"):
        pn.label_points(spec, T, pts, None, mask.T)
    with pytest.raises(ValueError, match="mask must have shape"):
        pn.label_points(spec, T, pts, None, mask[None])
    with pytest.raises(TypeError, match="integer class ids"):
        pn.label_points(spec, T, pts, None, mask.astype(np.float32))
    with pytest.raises(ValueError, match=r"points_world must have shape \(P, 3\)"):
        pn.label_points(spec, T, pts[:, :2], None, mask)
    with pytest.raises(ValueError, match="valid must have shape"):
        pn.label_points(spec, T, pts, np.ones(3, bool), mask)


@settings(deadline=None, max_examples=25)
@given(st.integers(0, 2**31 - 1), st.floats(0.0, 0.5))
def test_label_points_property_bad_values_never_leak(seed, bad_frac):
    spec = pn.PanoramaSpec(width_px=64, height_px=32, n_segments=11)
    rng = np.random.default_rng(seed)
    mask = rng.integers(0, 7, size=(32, 64)).astype(np.int32)
    pts = rng.normal(scale=20, size=(128, 3)).astype(np.float32)
    bad = rng.random(pts.shape) < bad_frac / 3
    pts[bad] = rng.choice([np.nan, np.inf, -np.inf], size=int(bad.sum()))
    valid = rng.random(128) > 0.1
    T = jnp.asarray(pose_to_transform(jnp.asarray(rng.normal(size=3)), rng.uniform(-4, 4)))
    labels = np.asarray(pn.label_points(spec, T, pts, valid, mask))
    assert labels.dtype == np.int32 and labels.shape == (128,)
    assert np.all(labels[~valid] == -1)
    assert np.all(labels[bad.any(axis=1)] == -1)
    assert np.all((labels >= -1) & (labels < 7))


def test_label_points_does_not_recompile_across_values():
    spec = pn.PanoramaSpec(width_px=64, height_px=32, n_segments=11)
    counter = TraceCounter(pn.label_points_kernel)
    f = jax.jit(counter)
    rng = np.random.default_rng(0)
    for k in range(3):
        pts = rng.normal(size=(100, 3)).astype(np.float32)
        T = np.asarray(pose_to_transform(jnp.array([k, 0.0, 0.0]), 0.1 * k), np.float32)
        mask = rng.integers(-1, 5, size=(32, 64)).astype(np.int32)
        f(spec, T, pts, np.ones(100, bool), mask, pn.PanoramaParams(max_range_m=float(k + 1)))
    assert counter.count == 1


# ---------------------------------------------------------------------- per-segment kernels


def test_segment_obstacle_distance():
    spec = pn.PanoramaSpec(width_px=360, height_px=180, n_segments=11)
    params = pn.PanoramaParams()
    yaw = 1.0
    pos = np.array([5.0, -3.0], np.float32)
    centres = np.asarray(pn.segment_center_azimuths(spec)) + yaw
    dists = np.arange(1, 12, dtype=np.float32)
    pts = [
        [*(pos + d * np.array([np.cos(a), np.sin(a)])), 0.5]
        for a, d in zip(centres, dists, strict=True)
    ]
    # a farther point in the same sector does not win; points outside the band do not count
    pts += [[*(pos + 20 * np.array([np.cos(centres[0]), np.sin(centres[0])])), 0.5]]
    pts += [[*(pos + 0.5 * np.array([np.cos(centres[3]), np.sin(centres[3])])), 3.0]]
    pts += [[*(pos + 0.1 * np.array([np.cos(centres[4]), np.sin(centres[4])])), 0.5]]  # body
    pts += [[np.nan, 0, 0.5], [np.inf, np.inf, 0.5]]
    pts = np.asarray(pts, np.float32)
    z_band = np.array([0.1, 1.5], np.float32)
    d = np.asarray(pn.segment_obstacle_distance(spec, params, pos, yaw, pts, None, z_band))
    np.testing.assert_allclose(d, dists, rtol=1e-5)
    # removing sector 2's point leaves +inf there
    valid = np.ones(len(pts), bool)
    valid[2] = False
    d = np.asarray(pn.segment_obstacle_distance(spec, params, pos, yaw, pts, valid, z_band))
    assert np.isinf(d[2]) and np.isfinite(np.delete(d, 2)).all()
    # empty cloud, non-finite pose: all +inf
    d = pn.segment_obstacle_distance(
        spec, params, pos, yaw, np.zeros((0, 3), np.float32), None, z_band
    )
    assert d.shape == (11,) and np.all(np.isinf(np.asarray(d)))
    d = pn.segment_obstacle_distance(spec, params, pos * np.nan, yaw, pts, None, z_band)
    assert np.all(np.isinf(np.asarray(d)))
    d = pn.segment_obstacle_distance(spec, params, pos, np.float32(np.nan), pts, None, z_band)
    assert np.all(np.isinf(np.asarray(d)))


def test_segment_class_histogram():
    spec = pn.PanoramaSpec(width_px=110, height_px=40, n_segments=11)  # 10 columns a segment
    mask = np.full((40, 110), -1, np.int32)
    mask[:, :10] = 2  # D_0 all class 2
    mask[20:, 50:60] = 1  # D_5 bottom half class 1, top half unknown
    mask[:, 100:105] = 0  # D_10 half class 0
    mask[:, 105:] = 7  # out of range class id: counts as no class
    h = np.asarray(pn.segment_class_histogram(spec, mask, 3))
    assert h.shape == (11, 3)
    np.testing.assert_allclose(h[0], [0, 0, 1])
    np.testing.assert_allclose(h[5], [0, 0.5, 0])
    np.testing.assert_allclose(h[10], [0.5, 0, 0])
    assert np.all(h[1:5] == 0)
    counts = np.asarray(pn.segment_class_histogram(spec, mask, 3, normalize=False))
    assert counts[5, 1] == 200
    # lower hemisphere only: D_5 is all class 1
    h = np.asarray(pn.segment_class_histogram(spec, mask, 3, elevation_band_rad=(-1.6, 0.0)))
    np.testing.assert_allclose(h[5], [0, 1, 0])
    with pytest.raises(ValueError, match="mask must have shape"):
        pn.segment_class_histogram(spec, mask[:, :100], 3)
    with pytest.raises(TypeError, match="integer"):
        pn.segment_class_histogram(spec, mask.astype(np.float64), 3)
    with pytest.raises(ValueError, match="elevation band"):
        pn.segment_class_histogram(spec, mask, 3, elevation_band_rad=(0.001, 0.002))


# ------------------------------------------------------------------------------------- config


def test_config_composes_and_builds():
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(ROOT / "configs"), version_base=None):
        node = compose(config_name=None, overrides=["+perception=default"]).perception
    pc = pn.config_from_dict(node)
    assert pc.spec == pn.PanoramaSpec(width_px=2048, height_px=1024, n_segments=11)
    assert pc.render.fmt in ("jpeg", "png")
    T = np.asarray(pc.camera.T_body_camera)
    np.testing.assert_allclose(T[:3, 3], [0.0, 0.0, 0.6], atol=1e-6)
    T_wc = np.asarray(pn.camera_pose_world(pc.camera, jnp.array([1.0, 2.0, 0.0]), np.pi / 2))
    np.testing.assert_allclose(T_wc[:3, 3], [1.0, 2.0, 0.6], atol=1e-6)
    np.testing.assert_allclose(T_wc[:3, 0], [0.0, 1.0, 0.0], atol=1e-6)  # camera x = heading


def test_segment_class_rows_counts_the_rows_a_class_spans_per_segment():
    """Against a direct NumPy count on a random mask (ids -1..K, K and -1 ignored)."""
    spec = pn.PanoramaSpec(width_px=64, height_px=20, n_segments=11)
    rng = np.random.default_rng(3)
    k = 4
    mask = rng.integers(-1, k + 1, size=(20, 64)).astype(np.int32)
    mask[:, 5:9] = np.where(rng.random((20, 4)) < 0.9, -1, 2)
    got = np.asarray(pn.segment_class_rows(spec, mask, k))
    seg = np.asarray(pn.column_segments(spec))
    want = np.array([[np.any(mask[:, seg == i] == c, axis=1).sum() for c in range(k)]
                     for i in range(11)])  # fmt: skip
    np.testing.assert_array_equal(got, want)
    assert got.dtype == np.int32 and got.max() <= 20
