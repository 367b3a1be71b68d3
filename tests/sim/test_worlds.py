"""World generation: determinism, structure, semi-open geometry, configs and bad configs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from get_jax.sim.camera import CameraSpec, PanoramaCamera
from get_jax.sim.lidar import LidarSpec, lidar_scan
from get_jax.sim.scene import generate
from get_jax.sim.scene_spec import SceneSpec, load_scene_spec

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def test_same_seed_same_world_and_sensors(small_scene):
    again = generate(load_scene_spec("small"), 0)
    assert again.world.fingerprint() == small_scene.world.fingerprint()
    other = generate(load_scene_spec("small"), 1)
    assert other.world.fingerprint() != small_scene.world.fingerprint()
    pose = np.array([12.0, 5.0, 0.3])
    spec = LidarSpec(points_per_scan=3000, n_elevation_lines=30)
    a = lidar_scan(spec, small_scene, pose, 3.0, 2, 7)
    b = lidar_scan(spec, again, pose, 3.0, 2, 7)
    np.testing.assert_array_equal(a.points_world, b.points_world)
    cam = PanoramaCamera(CameraSpec(width_px=96, height_px=48), small_scene.class_names)
    f1 = cam.render(small_scene, pose, 3.0, 4, 7)
    f2 = cam.render(again, pose, 3.0, 4, 7)
    np.testing.assert_array_equal(f1.rgb, f2.rgb)
    np.testing.assert_array_equal(f1.mask, f2.mask)


def test_small_world_has_the_campus_parts(small_scene):
    w = small_scene.world
    names = set(w.class_names[c] for c in np.unique(w.top_class()))
    assert {"road", "sidewalk", "vehicle"} <= names
    assert small_scene.agents.n == 6
    assert len(small_scene.target_candidates) > 0
    task = small_scene.sample_task(0)
    assert task.class_name == "vehicle" and task.size_m == pytest.approx(4.5)
    assert task.instance_name.startswith("vehicle-")


@pytest.mark.parametrize("name", ["campus", "buildings"])
def test_full_scenes_generate(name):
    sc = generate(load_scene_spec(name), 3)
    w = sc.world
    assert w.size_m == pytest.approx((sc.spec.size_x_m, sc.spec.size_y_m))
    assert sc.class_names == tuple(load_scene_spec(name).class_names)
    t = sc.sample_task(1)
    assert t.class_name == sc.spec.target_class
    if name == "buildings":
        assert t.instance_name[0] in "ABCD" and t.instance_name[1] == "-"
        # semi-open: roof slabs over corridors and walkways with free space below
        roof = w.class_id("roof")
        cell = np.repeat(np.arange(w.shape[0] * w.shape[1]), np.diff(w.cell_start))
        roofed = np.zeros(w.shape[0] * w.shape[1], bool)
        roofed[cell[w.iv_class == roof]] = True
        free = ~sc.obstacle_grid().ravel()
        assert (roofed & free).sum() > 1000
        for letter in "ABCD":
            assert (w.top_class() == w.class_id(f"sign_building_{letter}")).any()
        assert (w.iv_class == w.class_id("door_sign")).sum() > 0
    else:
        tags = {tag for _, tag in sc.target_candidates}
        assert tags == {"parking", "roadside"}


def test_target_prior_shapes_tasks(small_scene):
    tags = [small_scene.sample_task(s).tag for s in range(200)]
    share = np.mean([t == "parking" for t in tags])
    assert 0.75 < share < 0.95  # prior 0.85


@pytest.mark.parametrize(
    "override, match",
    [
        ({"size_x_m": -5.0}, "size_x_m"),
        ({"resolution_m": 0.0}, "resolution_m"),
        ({"road_width_m": -1.0}, "road_width_m"),
        ({"target_class": "spaceship"}, "target_class"),
        ({"identify_class": "spaceship"}, "identify_class"),
        ({"building_height_range_m": [10.0, 5.0]}, "building_height_range_m"),
        ({"vehicle_size_m": [4.5, -1.8, 1.5]}, "vehicle_size_m"),
        ({"n_pedestrians": -1}, "n_pedestrians"),
        ({"parking_occupancy": 1.5}, "parking_occupancy"),
        ({"no_such_key": 1}, "unknown scene config keys"),
    ],
)
def test_bad_scene_configs_are_clear(override, match):
    with pytest.raises(ValueError, match=match):
        load_scene_spec("small", **override)


def test_scene_missing_a_class_it_paints():
    names = [c for c in load_scene_spec("small").class_names if c != "sidewalk"]
    spec = load_scene_spec("small", class_names=names)
    with pytest.raises(ValueError, match="sidewalk"):
        generate(spec, 0)


def test_unknown_generator():
    with pytest.raises(ValueError, match="unknown scene generator"):
        generate(SceneSpec(scene="moon"), 0)


@pytest.mark.parametrize("group", ["scene", "sensor"])
def test_every_config_composes_with_hydra(group):
    from hydra import compose, initialize_config_dir

    from get_jax.sim.camera import CameraSpec
    from get_jax.sim.detector import DetectorSpec
    from get_jax.sim.episode import LatencySpec
    from get_jax.sim.robot import RobotSpec

    options = sorted(p.stem for p in (CONFIGS / group).glob("*.yaml"))
    assert options
    builders = {
        "lidar": LidarSpec.from_config,
        "camera": CameraSpec.from_config,
        "detector": DetectorSpec.from_config,
        "latency": LatencySpec.from_config,
        "robot": lambda c: RobotSpec.from_config(
            {k: v for k, v in c.items() if k not in ("max_collisions", "explore_radius_m")}
        ),
    }
    with initialize_config_dir(str(CONFIGS), version_base=None):
        for opt in options:
            cfg = compose(config_name=None, overrides=[f"+{group}={opt}"])
            node = dict(cfg[group])
            if group == "scene":
                # Hydra composes what the Hydra-free loader reads (YAML over SceneSpec defaults)
                assert SceneSpec.from_config(cfg[group]) == load_scene_spec(opt)
            elif opt == "sim":
                from get_jax.sim.episode import episode_from_config
                from get_jax.sim.scene import generate

                ep = episode_from_config(generate(load_scene_spec("small"), 0), cfg[group])
                lidar = LidarSpec.from_config(cfg[group]["lidar"])
                assert ep.lidar.points_per_scan == lidar.points_per_scan
            else:
                builders[opt](node)
