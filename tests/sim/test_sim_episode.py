"""Episodes: reset/step API, latency-driven time, determinism, success, failures, bad input."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from get_jax.planning.astar import astar
from get_jax.sim.camera import CameraSpec
from get_jax.sim.episode import Episode, LatencySpec, make_episode
from get_jax.sim.lidar import LidarSpec
from get_jax.sim.metrics import traversable
from get_jax.sim.scene import Task
from get_jax.types import Command, Observation

CAM = CameraSpec(width_px=360, height_px=180)
LID = LidarSpec(points_per_scan=4000, n_elevation_lines=20)


def _episode(scene, **kw):
    return Episode(scene, lidar=LID, camera=CAM, **kw)


def test_reset_and_step_types(small_scene):
    ep = _episode(small_scene)
    obs = ep.reset(0)
    assert isinstance(obs, Observation) and obs.time_s == 0.0
    assert obs.points_world.dtype == np.float32 and obs.points_world.shape[1] == 3
    assert np.all(np.isfinite(obs.points_world)) and len(obs.points_world) > 100
    assert obs.panorama_rgb.shape == (180, 360, 3) and obs.panorama_rgb.dtype == np.uint8
    assert obs.panorama_mask.shape == (180, 360) and obs.panorama_mask.dtype == np.int32
    assert obs.T_world_camera.shape == (4, 4)
    assert obs.pose.position_m.shape == (3,)
    info = ep.info
    assert np.isfinite(info.shortest_path_m) and info.shortest_path_m > 0
    obs1 = ep.step(Command(time_s=0.0, v_mps=1.0))
    # Table 3 cycle: 1850 + 6.9 + 43 + 528 + 8.6 ms
    assert obs1.time_s == pytest.approx(2.4365)
    # the first command only takes over after the decision latency: no motion yet
    np.testing.assert_allclose(obs1.pose.as_se2(), obs.pose.as_se2())
    obs2 = ep.step(Command(time_s=obs1.time_s, v_mps=0.0), model_calls=0)
    assert obs2.time_s == pytest.approx(2.4365 + 1.8655)
    assert ep.info.path_length_m > 0.5 or ep.info.collisions > 0  # the robot moved meanwhile


def test_episode_is_deterministic(small_scene):
    runs = []
    for _ in range(2):
        ep = _episode(small_scene)
        obs = [ep.reset(4)]
        for k in range(3):
            obs.append(ep.step(Command(time_s=obs[-1].time_s, v_mps=0.8, omega_radps=0.3 * k)))
        runs.append(obs)
    for a, b in zip(*runs, strict=True):
        np.testing.assert_array_equal(a.points_world, b.points_world)
        np.testing.assert_array_equal(a.panorama_mask, b.panorama_mask)
        np.testing.assert_array_equal(a.pose.as_se2(), b.pose.as_se2())


def _drive_to_target(ep, obs, max_steps=60):
    """A simple oracle agent: A* on the ground-truth map, trajectory at 0.9 m/s."""
    scene = ep.scene
    w = scene.world
    free = traversable(scene, ep.robot_spec.radius_m + 0.35)
    goal = ep.info.task.position_world_m[:2]
    cand = np.argwhere(free)
    xs, ys = w.cell_centres()
    cxy = np.stack([xs[cand[:, 0]], ys[cand[:, 1]]], -1)
    g = cand[np.argmin(np.hypot(*(cxy - goal).T))]
    for _ in range(max_steps):
        if ep.info.done:
            break
        s = cand[np.argmin(np.hypot(*(cxy - obs.pose.position_m[:2]).T))]
        res = astar(~free, s.astype(np.int64), g.astype(np.int64), shortcut=False)
        assert res.found, res.reason
        pts = np.stack([xs[res.path_cells[:, 0]], ys[res.path_cells[:, 1]]], -1)
        seg = np.hypot(*np.diff(pts, axis=0).T)
        s_arc = np.concatenate([[0], np.cumsum(seg)])
        t0 = obs.time_s  # the robot keeps moving during the latency: reference already running
        tq = np.arange(0.0, s_arc[-1] / 0.9 + 0.1, 0.1)
        traj = np.stack([np.interp(tq * 0.9, s_arc, pts[:, k]) for k in range(2)], -1)
        obs = ep.step(Command(time_s=obs.time_s, trajectory_xy_m=traj, t0_s=t0, dt_s=0.1))
    return obs


def test_oracle_reaches_the_target(small_scene):
    ep = _episode(small_scene)
    obs = ep.reset(1)
    _drive_to_target(ep, obs)
    info = ep.info
    assert info.done and info.success, info.summary()
    assert info.target_identified and info.target_seen
    assert info.path_length_m >= info.shortest_path_m * 0.95
    assert 0.0 < info.spl_term() <= 1.0
    assert info.explored_fraction > 0.05
    fr = [f for _, f in info.explored_history]
    assert all(b >= a for a, b in zip(fr, fr[1:], strict=False))
    summary = info.summary()
    assert summary["success"] and summary["failure_cause"] == ""


def test_a_moved_target_is_found_at_its_new_place_under_its_own_name(small_scene):
    """Scene.moved_task keeps the name and tag, takes another candidate's place; the oracle
    drive identifies the moved target there, and the detector reports the task's name."""
    ep = _episode(small_scene)
    ep.reset(1)  # test_oracle_reaches_the_target's task and start
    task, start = ep.info.task, ep.info.start_pose
    moved = small_scene.moved_task(task, 0)
    assert (moved.instance_name, moved.tag, moved.class_name) == (
        task.instance_name, task.tag, task.class_name)  # fmt: skip
    assert moved.instance_id != task.instance_id
    other = small_scene.world.instances[moved.instance_id]
    assert other.name != task.instance_name
    assert np.allclose(moved.position_world_m, other.position_world_m)
    assert dict(small_scene.target_candidates)[moved.instance_id] == task.tag
    assert small_scene.moved_task(task, 0).instance_id == moved.instance_id  # seeded
    obs = ep.reset(1, task=moved, start=start)
    obs = _drive_to_target(ep, obs, max_steps=120)
    assert ep.info.success, ep.info.summary()
    names = {d.instance_id for d in obs.detections if d.instance_id is not None}
    assert names == {task.instance_name}
    lone = dataclasses.replace(small_scene, target_candidates=((task.instance_id, task.tag),))
    with pytest.raises(ValueError, match="cannot move"):
        lone.moved_task(task, 0)
    # a least distance: every draw keeps it, and one no candidate meets is refused
    far = [small_scene.moved_task(task, r, min_distance_m=10.0) for r in range(8)]
    gap = [np.linalg.norm((m.position_world_m - task.position_world_m)[:2]) for m in far]
    assert min(gap) >= 10.0
    with pytest.raises(ValueError, match="at least 10000.0 m"):
        small_scene.moved_task(task, 0, min_distance_m=1e4)


def test_timeout_failure_cause(small_scene):
    spec = dataclasses.replace(small_scene.spec, time_budget_s=5.0)
    scene = dataclasses.replace(small_scene, spec=spec)
    ep = _episode(scene)
    obs = ep.reset(2)
    while not ep.info.done:
        obs = ep.step(Command(time_s=obs.time_s, stop=True))
    assert not ep.info.success
    assert ep.info.failure_cause in ("target_never_seen", "seen_not_reached")
    with pytest.raises(RuntimeError, match="over"):
        ep.step(Command(time_s=obs.time_s))


def test_collision_limit_ends_episode(small_scene):
    ep = _episode(small_scene, max_collisions=1)
    w = small_scene.world
    # start next to a building wall, facing it
    cells = np.argwhere(w.top_class() == w.class_id("roof"))
    xs, ys = w.cell_centres()
    c = cells[np.argmin(cells[:, 0])]
    start = np.array([xs[c[0]] - 1.0, ys[c[1]], 0.0])
    obs = ep.reset(0, start=start)
    for _ in range(4):
        if ep.info.done:
            break
        obs = ep.step(Command(time_s=obs.time_s, v_mps=1.0))
    assert ep.info.done and ep.info.failure_cause == "collision"


def test_bad_starts_and_tasks(small_scene):
    ep = _episode(small_scene)
    w = small_scene.world
    cell = np.argwhere(w.top_class() == w.class_id("roof"))[0]
    xs, ys = w.cell_centres()
    with pytest.raises(ValueError, match="inside an obstacle"):
        ep.reset(0, start=(xs[cell[0]], ys[cell[1]], 0.0))
    with pytest.raises(ValueError, match="outside"):
        ep.reset(0, start=(-5.0, 3.0))
    with pytest.raises(ValueError, match="finite"):
        ep.reset(0, start=(np.nan, 3.0))
    with pytest.raises(KeyError, match="no instance"):
        ep.reset(0, task="vehicle-9999")
    with pytest.raises(ValueError, match="not a searchable target"):
        ep.reset(0, task="pedestrian-0")
    with pytest.raises(ValueError, match="not a class of scene"):
        ep.reset(0, task=Task("A-105", "classroom", np.zeros(3), 8.0, 0))
    with pytest.raises(RuntimeError, match="reset"):
        _episode(small_scene).step(Command(time_s=0.0))
    ep.reset(0)
    with pytest.raises(ValueError, match="latency"):
        ep.step(Command(time_s=0.0), latency_ms=-1.0)
    with pytest.raises(ValueError, match="non-finite"):
        ep.step(Command(time_s=0.0, trajectory_xy_m=np.array([[1.0, np.nan]])))
    with pytest.raises(ValueError, match="dt_s"):
        ep.step(Command(time_s=0.0, trajectory_xy_m=np.zeros((3, 2)), dt_s=0.0))
    with pytest.raises(TypeError):
        ep.step((1.0, 0.0))
    ep.step(Command(time_s=0.0, v_mps=0.5))  # a bad command left the episode intact


def test_latency_model():
    lat = LatencySpec()
    assert lat.cycle_ms() == pytest.approx(1850 + 6.9 + 43 + 528 + 8.6)
    assert lat.cycle_ms(model_calls=0) == pytest.approx(1850 + 6.9 + 8.6)
    assert lat.cycle_ms(model_calls=4) == pytest.approx(1850 + 6.9 + 4 * (43 + 528) + 8.6)  # DoT
    with pytest.raises(ValueError, match="model_calls"):
        lat.cycle_ms(model_calls=-1)
    j = LatencySpec(jitter_fraction=0.2)
    vals = [j.cycle_ms(rng=np.random.default_rng(k)) for k in range(20)]
    assert min(vals) >= 0.8 * 2436.5 and max(vals) <= 1.2 * 2436.5 and np.std(vals) > 0
    with pytest.raises(ValueError):
        LatencySpec(segmentation_ms=-1.0)


@pytest.mark.parametrize("name", ["small", "buildings"])
def test_make_episode_from_configs(name):
    ep = make_episode(name, 0)
    obs = ep.reset(3)
    assert obs.panorama_rgb.shape == (360, 720, 3)
    assert ep.info.task.class_name == ep.scene.spec.target_class
