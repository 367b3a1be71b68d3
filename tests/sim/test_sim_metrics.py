"""Ground-truth metrics (shortest path for SPL, explored fraction, SPL), detector, pictures."""

from __future__ import annotations

import numpy as np
import pytest

from get_jax.sim.agents import AgentSet
from get_jax.sim.camera import CameraSpec, PanoramaCamera
from get_jax.sim.detector import DetectorSpec, detect
from get_jax.sim.metrics import ExploredArea, shortest_path_length_m, spl
from get_jax.sim.render import main as render_main
from get_jax.sim.scene import Scene, Task
from get_jax.sim.scene_spec import SceneSpec
from get_jax.sim.worlds import WorldBuilder

NAMES = ("ground", "wall", "vehicle")


def _scene(wall=True):
    b = WorldBuilder("test", 0, NAMES, (40.0, 40.0), 0.2)
    if wall:
        b.solid_rect(19.0, 0.0, 21.0, 30.0, 0.0, 3.0, "wall")
    iid = b.add_instance("vehicle-0", "vehicle", (30.0, 10.0, 0.75), 4.5)
    b.solid_rect(27.75, 9.1, 32.25, 10.9, 0.0, 1.5, "vehicle", iid)
    spec = SceneSpec(
        scene="small", class_names=NAMES, target_class="vehicle", identify_class="vehicle"
    )
    return Scene(spec, b.build(), AgentSet.empty(), ((iid, "parking"),), ("ground",))


def test_shortest_path_open_and_around_a_wall():
    open_ = shortest_path_length_m(_scene(False), (5.0, 10.0), (30.0, 10.0), 3.0, 0.35)
    # straight line to the disc edge, on the grid (8-connected <= 1.0824 x Euclidean)
    assert 22.0 - 0.3 <= open_ <= 22.0 * 1.0824 + 0.3
    around = shortest_path_length_m(_scene(True), (5.0, 10.0), (30.0, 10.0), 3.0, 0.35)
    # Euclidean detour over the wall's inflated top corners, to the goal disc's edge
    detour = np.hypot(13.65, 20.35) + 2.7 + np.hypot(8.65, 20.35) - 3.0
    assert detour - 0.5 <= around <= detour * 1.0824 + 0.5
    assert shortest_path_length_m(_scene(), (29.0, 13.0), (30.0, 10.0), 3.5, 0.35) == 0.0
    with pytest.raises(ValueError, match="not traversable"):
        shortest_path_length_m(_scene(), (20.0, 10.0), (30.0, 10.0), 3.0, 0.35)


def test_explored_fraction_grows_and_walls_block():
    sc = _scene(True)
    ex = ExploredArea.create(sc, 0.35, explore_radius_m=15.0)
    f1 = ex.observe(np.array([10.0, 10.0]), 0.0)
    assert 0.0 < f1 < 0.5
    assert not ex.seen[25, 10]  # behind the wall
    f2 = ex.observe(np.array([10.0, 35.0]), 1.0)
    f3 = ex.observe(np.array([30.0, 20.0]), 2.0)
    assert f1 < f2 < f3 <= 1.0
    assert [h[1] for h in ex.history] == [f1, f2, f3]


def test_spl():
    assert spl([1, 0, 1], [10.0, 5.0, 8.0], [20.0, 3.0, 8.0]) == pytest.approx((0.5 + 0 + 1) / 3)


def test_detector_identifies_only_up_close():
    sc = _scene(False)
    task = sc.task("vehicle-0")
    assert isinstance(task, Task) and task.size_m == 4.5
    cam = PanoramaCamera(CameraSpec(width_px=720, height_px=360, noise_rate=0.0), NAMES)
    spec = DetectorSpec(identify_range_m=8.0, detect_range_m=40.0)
    far = detect(spec, cam.render(sc, np.array([10.0, 10.0, 0.0]), 0.0), sc, task)
    assert far[1]["target_visible"] and not far[1]["target_identified"]
    assert len(far[0]) == 1 and far[0][0].instance_id is None and far[0][0].class_name == "vehicle"
    near = detect(spec, cam.render(sc, np.array([24.0, 10.0, 0.0]), 0.0), sc, task)
    assert near[1]["target_identified"] and near[0][0].instance_id == "vehicle-0"
    assert np.hypot(*(near[0][0].position_world_m[:2] - [30.0, 10.0])) < 3.0
    # its box: seen end-on, about the 1.8 m wide end face; never more than half the diagonal
    assert 0.7 < near[0][0].half_width_m < 0.5 * np.hypot(4.5, 1.8)
    hidden = _scene(True)
    occl = detect(spec, cam.render(hidden, np.array([15.0, 10.0, 0.0]), 0.0), hidden, task)
    assert not occl[1]["target_visible"] and occl[0] == ()


def test_render_cli_writes_a_small_png(tmp_path):
    out = tmp_path / "small.png"
    assert (
        render_main(["--scene", "small", "--seed", "0", "--pixel", "0.2", "--out", str(out)]) == 0
    )
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) < 150_000
