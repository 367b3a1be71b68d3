"""LiDAR ranges against the analytic ray caster (plane, box, cylinder, roof slab), noise zeroed."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from get_jax.sim import analytic
from get_jax.sim.agents import KIND_PEDESTRIAN, KIND_VEHICLE, AgentSet
from get_jax.sim.lidar import LidarSpec, lidar_scan, scan_pattern
from get_jax.sim.raycast import PRIM_BOX, PRIM_CYLINDER, cast
from get_jax.sim.scene import Scene
from get_jax.sim.scene_spec import SceneSpec
from get_jax.sim.worlds import WorldBuilder

NAMES = ("ground", "wall", "vehicle", "pedestrian", "roof")
ORIGIN = np.array([20.0, 20.0, 0.45])


def _rays(n_az=180, n_el=24, el=(-7.0, 52.0)):
    az = 2 * np.pi * (np.arange(n_az) + 0.37) / n_az
    slopes = np.tile(np.tan(np.deg2rad(np.linspace(*el, n_el))), (n_az, 1))
    return az, slopes


def _dirs(az, slopes):
    el = np.arctan(slopes)
    a = np.broadcast_to(az[:, None], slopes.shape)
    return np.stack([np.cos(el) * np.cos(a), np.cos(el) * np.sin(a), np.sin(el)], -1).reshape(-1, 3)


def _compare(world, ref_scene, prims=None, max_range=40.0, tol=1e-6):
    az, slopes = _rays()
    d, cls, _, _ = cast(world, ORIGIN, az, slopes, max_range, prims)
    rng = (d * np.sqrt(1 + slopes**2)).reshape(-1)
    ref_rng, ref_lab = analytic.cast_rays(ref_scene, ORIGIN, _dirs(az, slopes), max_range)
    hit = np.isfinite(ref_rng)
    np.testing.assert_array_equal(np.isfinite(rng), hit)
    np.testing.assert_allclose(rng[hit], ref_rng[hit], rtol=0, atol=tol)
    np.testing.assert_array_equal(cls.reshape(-1)[hit], ref_lab[hit])
    return hit.sum()


def _builder():
    return WorldBuilder("test", 0, NAMES, (40.0, 40.0), 0.2)


def test_plane():
    w = _builder().build()
    ref = analytic.make_scene(class_names=NAMES)
    assert _compare(w, ref) > 0


def test_box_and_roof_slab():
    b = _builder()
    b.solid_rect(26.0, 14.0, 28.0, 24.0, 0.0, 3.0, "wall")  # x 26..28, y 14..24
    b.solid_rect(10.0, 10.0, 16.0, 30.0, 2.8, 3.1, "roof")  # a roof slab on no walls
    w = b.build()
    ref = analytic.make_scene(
        boxes=[
            ((26.0, 14.0, 0.0), (28.0, 24.0, 3.0), 1),
            ((10.0, 10.0, 2.8), (16.0, 30.0, 3.1), 4),
        ],
        class_names=NAMES,
    )
    assert _compare(w, ref) > 100


def test_moving_cylinder_and_box_primitives():
    w = _builder().build()
    geom = np.array(
        [
            [
                PRIM_CYLINDER,
                24.0,
                21.0,
                0.0,
                0.3,
                0.3,
                0.0,
                1.7,
            ],
            [PRIM_BOX, 15.0, 17.0, 0.0, 2.25, 0.9, 0.0, 1.5],
        ]
    )
    prims = (geom, np.array([3, 2], np.int32), np.array([0, 1], np.int32))
    ref = analytic.make_scene(
        boxes=[((12.75, 16.1, 0.0), (17.25, 17.9, 1.5), 2)],
        cylinders=[((24.0, 21.0, 0.3), (0.0, 1.7), 3)],
        class_names=NAMES,
    )
    assert _compare(w, ref, prims) > 20


def test_yawed_box_primitive_is_rotated_box():
    """A box primitive at yaw 90 deg equals the axis-aligned box with swapped extents."""
    w = _builder().build()
    g = np.array([[PRIM_BOX, 15.0, 17.0, np.pi / 2, 2.25, 0.9, 0.0, 1.5]])
    prims = (g, np.array([2], np.int32), np.array([0], np.int32))
    ref = analytic.make_scene(
        boxes=[((14.1, 14.75, 0.0), (15.9, 19.25, 1.5), 2)], class_names=NAMES
    )
    _compare(w, ref, prims, tol=1e-6)


def test_static_disk_within_a_cell():
    b = _builder()
    b.solid_disk(25.0, 20.0, 1.0, 0.0, 2.0, "wall")
    w = b.build()
    az, slopes = _rays()
    d, _, _, _ = cast(w, ORIGIN, az, slopes, 40.0)
    rng = (d * np.sqrt(1 + slopes**2)).reshape(-1)
    ref = analytic.make_scene(cylinders=[((25.0, 20.0, 1.0), (0.0, 2.0), 1)], class_names=NAMES)
    ref_rng, ref_lab = analytic.cast_rays(ref, ORIGIN, _dirs(az, slopes), 40.0)
    both = np.isfinite(rng) & (ref_lab == 1)
    assert both.sum() > 10
    assert np.max(np.abs(rng[both] - ref_rng[both])) < 0.3  # rasterised at 0.2 m


def _scene_of(world, agents=None):
    spec = SceneSpec(scene="small", class_names=NAMES, target_class="vehicle")
    return Scene(spec, world, agents or AgentSet.empty(), (), ("ground",))


def test_lidar_scan_points_on_the_plane_and_fov():
    spec = LidarSpec(range_noise_std_m=0.0, points_per_scan=4000, n_elevation_lines=20)
    scene = _scene_of(_builder().build())
    scan = lidar_scan(spec, scene, np.array([20.0, 20.0, 0.3]), 0.0)
    assert scan.points_world.dtype == np.float32 and np.all(np.isfinite(scan.points_world))
    np.testing.assert_allclose(scan.points_world[:, 2], 0.0, atol=1e-5)
    d = scan.points_world.astype(np.float64) - scan.origin_world_m
    el = np.degrees(np.arctan2(d[:, 2], np.hypot(d[:, 0], d[:, 1])))
    assert el.min() >= -7.0 - 1e-3 and el.max() < 0
    # elevation pattern spans the field of view
    _, slopes = scan_pattern(spec, 3, 0)
    e = np.degrees(np.arctan(slopes))
    assert e.min() >= -7.0 and e.max() <= 52.0 and e.max() > 50.0


def test_ros_style_inf_keeps_misses():
    spec = LidarSpec(
        range_noise_std_m=0.0, points_per_scan=1000, n_elevation_lines=10, ros_style_inf=True
    )
    scan = lidar_scan(spec, _scene_of(_builder().build()), np.array([20.0, 20.0, 0.0]), 0.0)
    assert scan.points_world.shape == (1000, 3)
    miss = ~np.all(np.isfinite(scan.points_world), axis=1)
    assert miss.any() and np.all(np.isposinf(scan.points_world[miss]))
    assert np.all(scan.labels[miss] == -1)


def test_range_noise_is_seeded_and_bounded():
    spec = LidarSpec(range_noise_std_m=0.05, points_per_scan=2000, n_elevation_lines=20)
    scene = _scene_of(_builder().build())
    a = lidar_scan(spec, scene, np.array([20.0, 20.0, 0.0]), 0.0, 1, 5)
    b = lidar_scan(spec, scene, np.array([20.0, 20.0, 0.0]), 0.0, 1, 5)
    np.testing.assert_array_equal(a.points_world, b.points_world)
    assert np.abs(a.points_world[:, 2]).max() < 0.05 * 6 * np.sin(np.deg2rad(7.0)) + 1e-3


@pytest.mark.parametrize("kind", [KIND_PEDESTRIAN, KIND_VEHICLE])
def test_agents_seen_by_lidar(kind):
    agents = AgentSet(
        kind=np.array([kind], np.int8),
        lane_rect_m=np.array([[24.0, 20.0, 30.0, 20.0]]),
        clockwise=np.array([True]),
        s0_m=np.zeros(1),
        speed_mps=np.zeros(1),
        half_size_m=np.array([[0.3, 0.3]] if kind == KIND_PEDESTRIAN else [[2.25, 0.9]]),
        height_m=np.array([1.6]),
        class_id=np.array([3 if kind == KIND_PEDESTRIAN else 2], np.int32),
        instance_id=np.array([0], np.int32),
    )
    scene = _scene_of(_builder().build(), agents)
    spec = LidarSpec(range_noise_std_m=0.0)
    scan = lidar_scan(spec, scene, np.array([20.0, 20.0, 0.0]), 0.0)
    assert np.sum(scan.labels == agents.class_id[0]) > 5


@settings(deadline=None, max_examples=25, derandomize=True)
@given(
    boxes=st.lists(
        st.tuples(
            st.integers(0, 190),
            st.integers(0, 190),
            st.integers(1, 30),
            st.integers(1, 30),
            st.sampled_from([0.0, 0.4, 2.8]),
            st.floats(0.3, 8.0),
        ),
        min_size=1,
        max_size=6,
    ),
    ox=st.sampled_from([20.0, 20.1, 19.93, 16.0, 8.0]),
    oy=st.sampled_from([20.0, 20.1, 3.2, 12.8, 31.7]),
    oz=st.sampled_from([0.3, 0.45, 1.6]),
    phase=st.sampled_from([0.0, 0.25, 0.37]),
)
def test_random_boxes_match_analytic(boxes, ox, oy, oz, phase):
    """Cell-aligned boxes (some floating, like roofs) from origins on cell and block borders,
    azimuths along the axes included: exact agreement with the analytic caster."""
    b = _builder()
    ref_boxes = []
    for ix, iy, w, h, lo, height in boxes:
        x0, y0 = ix * 0.2, iy * 0.2
        x1, y1 = min(x0 + w * 0.2, 40.0), min(y0 + h * 0.2, 40.0)
        if b.count[b.rect_slices(x0, y0, x1, y1)].max() >= 3:
            continue
        b.solid_rect(x0, y0, x1, y1, lo, lo + height, "wall")
        ref_boxes.append(((x0, y0, lo), (x1, y1, lo + height), 1))
    o = np.array([ox, oy, oz])
    ref = analytic.make_scene(boxes=ref_boxes, class_names=NAMES)
    if np.isfinite(analytic.cast_rays(ref, o, np.array([[0.0, 0.0, 1.0]]))[0][0]):
        o_inside = analytic.cast_rays(ref, o, np.array([[0.0, 0.0, 1.0]]))[0][0] == 0.0
        if o_inside:
            return  # origin inside a solid: not a sensor pose
    w = b.build()
    az = 2 * np.pi * (np.arange(64) + phase) / 64
    slopes = np.tile(np.tan(np.deg2rad(np.linspace(-30.0, 60.0, 16))), (64, 1))
    d, cls, _, _ = cast(w, o, az, slopes, 60.0)
    rng = (d * np.sqrt(1 + slopes**2)).reshape(-1)
    ref_rng, ref_lab = analytic.cast_rays(ref, o, _dirs(az, slopes), 60.0)
    # the map ends at its border, the analytic ground does not: the range along each unit
    # direction at which the ray leaves the 40 m x 40 m map
    end = _dirs(az, slopes)
    t_border = np.min(
        np.where(
            end[:, :2] > 0,
            (40.0 - o[:2]) / np.where(end[:, :2] > 0, end[:, :2], 1),
            np.where(end[:, :2] < 0, -o[:2] / np.where(end[:, :2] < 0, end[:, :2], 1), np.inf),
        ),
        axis=1,
    )
    inside = ref_rng < t_border - 1e-6
    np.testing.assert_array_equal(np.isfinite(rng[inside]), np.isfinite(ref_rng[inside]))
    hit = inside & np.isfinite(ref_rng)
    np.testing.assert_allclose(rng[hit], ref_rng[hit], rtol=0, atol=1e-6)
    np.testing.assert_array_equal(cls.reshape(-1)[hit], ref_lab[hit])


@pytest.mark.parametrize(
    "bad",
    [
        {"points_per_scan": 0},
        {"min_elevation_deg": 10.0, "max_elevation_deg": 5.0},
        {"max_range_m": -1.0},
        {"range_noise_std_m": -0.1},
        {"lidar_xyz_m": (0.0, 0.0, -0.2)},
        {"beams": 16},
    ],
)
def test_bad_lidar_config(bad):
    with pytest.raises(ValueError):
        LidarSpec.from_config(bad)
