"""Panoramic camera: conventions, LiDAR cross-check through the perception module, noise."""

from __future__ import annotations

import numpy as np
import pytest

from get_jax.perception import panorama as pano
from get_jax.sim.agents import AgentSet
from get_jax.sim.camera import CameraSpec, PanoramaCamera
from get_jax.sim.lidar import LidarSpec, lidar_scan
from get_jax.sim.scene import Scene
from get_jax.sim.scene_spec import SceneSpec
from get_jax.sim.worlds import WorldBuilder

NAMES = ("ground", "wall", "vehicle", "pedestrian", "roof")


def _box_scene():
    b = WorldBuilder("test", 0, NAMES, (40.0, 40.0), 0.2)
    b.solid_rect(28.0, 18.0, 30.0, 22.0, 0.0, 3.0, "wall", b.add_instance("w", "wall", (29, 20), 4))
    b.solid_rect(
        18.0, 26.0, 22.0, 28.0, 0.0, 1.5, "vehicle", b.add_instance("v", "vehicle", (20, 27), 4)
    )
    spec = SceneSpec(scene="small", class_names=NAMES, target_class="vehicle")
    return Scene(spec, b.build(), AgentSet.empty(), (), ("ground",))


def test_heading_at_centre_and_left_is_left():
    scene = _box_scene()
    cam = PanoramaCamera(CameraSpec(width_px=360, height_px=180, noise_rate=0.0), NAMES)
    # robot at (20, 20) facing +x: the wall is ahead, the vehicle (at +y) on the left
    f = cam.render(scene, np.array([20.0, 20.0, 0.0]), 0.0)
    h, w = f.mask.shape
    row = h // 2 + 2  # just below the horizon
    assert f.mask[row, w // 2] == 1  # wall straight ahead
    assert f.mask[row + 2, w // 4] == 2  # vehicle at azimuth +90 deg = left quarter
    assert f.mask[0, 0] == -1  # sky at the top
    assert f.mask[-1, w // 2] == 0  # ground below
    assert f.rgb.dtype == np.uint8 and f.rgb.shape == (h, w, 3)
    # turning the robot by +90 deg brings the vehicle to the centre
    g = cam.render(scene, np.array([20.0, 20.0, np.pi / 2]), 0.0)
    assert g.mask[row + 2, w // 2] == 2


def test_pixel_rays_are_the_perception_modules():
    spec = CameraSpec(width_px=64, height_px=32, camera_xyz_m=(0.0, 0.0, 0.6))
    cam = PanoramaCamera(spec, NAMES)
    rays = np.asarray(pano.pixel_center_rays(spec.panorama_spec()), np.float64)
    az = np.arctan2(rays[16, :, 1], rays[16, :, 0])
    np.testing.assert_allclose(np.cos(cam.az_rel - az), 1.0, atol=1e-9)
    el = np.arctan2(rays[:, 5, 2], np.hypot(rays[:, 5, 0], rays[:, 5, 1]))
    np.testing.assert_allclose(np.tan(el)[::-1], cam.slopes_asc[0], rtol=1e-5, atol=1e-6)


def test_lidar_labels_match_panorama_through_perception(small_scene):
    """Projected LiDAR points carry the panorama's label for >= 99% of points off edges."""
    cam_spec = CameraSpec(width_px=720, height_px=360, noise_rate=0.0)
    cam = PanoramaCamera(cam_spec, small_scene.class_names)
    lid = LidarSpec(range_noise_std_m=0.0, points_per_scan=8000)
    checked = 0
    agree = 0
    for k, pose in enumerate([np.array([40.0, 25.0, 1.0]), np.array([11.2, 30.0, -0.5])]):
        t = 4.0 + k
        scan = lidar_scan(lid, small_scene, pose, t, k, 0)
        frame = cam.render(small_scene, pose, t, k, 0)
        labels = np.asarray(
            pano.label_points(
                cam_spec.panorama_spec(),
                frame.T_world_camera.astype(np.float32),
                scan.points_world,
                None,
                frame.mask_true,
            )
        )
        u, v, _, valid = pano.world_to_pixel(
            cam_spec.panorama_spec(), frame.T_world_camera, scan.points_world
        )
        col, row = pano.pixel_indices(cam_spec.panorama_spec(), u, v)
        col, row = np.asarray(col), np.asarray(row)
        m = frame.mask_true
        pad = np.pad(m, 2, mode="edge")
        pad = np.concatenate([pad[:, -4:-2], pad[:, 2:-2], pad[:, 2:4]], 1)  # wrap columns
        same = np.ones_like(m, bool)
        for dv in range(-2, 3):
            for du in range(-2, 3):
                same &= pad[2 + dv : 2 + dv + m.shape[0], 2 + du : 2 + du + m.shape[1]] == m
        interior = np.asarray(valid) & same[row, col]
        checked += interior.sum()
        agree += (labels[interior] == scan.labels[interior]).sum()
    assert checked > 3000
    assert agree / checked >= 0.99


def test_noise_is_per_object_and_seeded(small_scene):
    spec = CameraSpec(width_px=360, height_px=180, noise_rate=0.3)
    cam = PanoramaCamera(spec, small_scene.class_names)
    pose = np.array([12.0, 5.0, 0.3])
    flips = []
    for frame_index in range(6):
        f = cam.render(small_scene, pose, 2.0, frame_index, 3)
        again = cam.render(small_scene, pose, 2.0, frame_index, 3)
        np.testing.assert_array_equal(f.mask, again.mask)
        wrong = f.mask != f.mask_true
        assert np.all(f.mask[f.mask_true < 0] == -1)  # sky stays sky
        for i in np.unique(f.instance[f.instance >= 0]):
            px = f.instance == i
            assert wrong[px].all() or not wrong[px].any()  # an object flips as a whole
            flips.append(bool(wrong[px].any()))
    assert len(flips) > 30
    assert 0.15 < np.mean(flips) < 0.45  # rate 0.3 per object and frame
    clean = PanoramaCamera(
        CameraSpec(width_px=360, height_px=180, noise_rate=0.0), small_scene.class_names
    ).render(small_scene, pose, 2.0)
    np.testing.assert_array_equal(clean.mask, clean.mask_true)


@pytest.mark.parametrize(
    "bad",
    [
        {"width_px": 0},
        {"noise_rate": 2.0},
        {"max_range_m": -1.0},
        {"camera_xyz_m": (0, 0, -1.0)},
        {"foo": 1},
    ],
)
def test_bad_camera_config(bad):
    with pytest.raises(ValueError):
        CameraSpec.from_config(bad)
