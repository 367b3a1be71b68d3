"""Robot limits, trajectory tracking and collisions."""

from __future__ import annotations

import numpy as np
import pytest

from get_jax.sim.agents import AgentSet
from get_jax.sim.robot import Robot, RobotSpec, RobotState
from get_jax.sim.scene import Scene
from get_jax.sim.scene_spec import SceneSpec
from get_jax.sim.worlds import WorldBuilder
from get_jax.types import Command

NAMES = ("ground", "wall", "vehicle", "pedestrian")


def _scene(agents=None):
    b = WorldBuilder("test", 0, NAMES, (40.0, 40.0), 0.2)
    b.solid_rect(30.0, 0.0, 31.0, 40.0, 0.0, 3.0, "wall")
    spec = SceneSpec(scene="small", class_names=NAMES, target_class="vehicle")
    return Scene(spec, b.build(), agents or AgentSet.empty(), (), ("ground",))


def _run(robot, cmd, seconds, start=(10.0, 20.0, 0.0)):
    st = RobotState(*start)
    poses = []
    t = 0.0
    coll = 0
    robot.static_total = 0
    for _ in range(int(seconds / 0.5)):
        st, _, c, trace = robot.advance(st, cmd, t, 0.5)
        coll += c
        robot.static_total += robot.last_static_collisions
        t += 0.5
        poses.extend(trace)
    return st, np.array(poses), coll


def test_limits_respected():
    spec = RobotSpec()
    robot = Robot(spec, _scene())
    st = RobotState(10.0, 20.0, 0.0)
    prev_v = 0.0
    t = 0.0
    for _ in range(40):
        st, _, _, _ = robot.advance(st, Command(time_s=t, v_mps=5.0, omega_radps=-4.0), t, 0.05)
        assert abs(st.v_mps) <= spec.max_speed_mps + 1e-12
        assert abs(st.omega_radps) <= spec.max_omega_radps + 1e-12
        assert abs(st.v_mps - prev_v) <= spec.max_accel_mps2 * 0.05 + 1e-12
        prev_v = st.v_mps
        t += 0.05
    assert st.v_mps == pytest.approx(1.0) and st.omega_radps == pytest.approx(-1.0)


def test_tracks_a_straight_trajectory():
    robot = Robot(RobotSpec(), _scene())
    ts = np.arange(0, 12.0, 0.1)
    traj = np.stack([10.0 + 0.8 * ts, 20.0 + 0.5 * np.sin(ts / 3)], -1)
    cmd = Command(time_s=0.0, trajectory_xy_m=traj, t0_s=0.0, dt_s=0.1)
    st, poses, coll = _run(robot, cmd, 14.0, start=(10.0, 20.0, 0.3))
    assert coll == 0
    assert np.hypot(st.x_m - traj[-1, 0], st.y_m - traj[-1, 1]) < 0.3
    v = np.hypot(*np.diff(poses[:, :2], axis=0).T) / 0.05
    assert v.max() <= 1.0 + 1e-9


def test_a_trajectory_starting_behind_the_robot_is_followed_forward():
    """A new reference that starts 1.5 m behind a robot driving at 0.8 m/s (planned from where
    the robot was): the tracker re-synchronises to the path ahead instead of turning back."""
    robot = Robot(RobotSpec(), _scene())
    ts = np.arange(0, 15.0, 0.1)
    traj = np.stack([8.5 + 0.8 * ts, np.full_like(ts, 20.0)], -1)
    cmd = Command(time_s=0.0, trajectory_xy_m=traj, t0_s=0.0, dt_s=0.1)
    st = RobotState(10.0, 20.0, 0.0, v_mps=0.8)
    poses = []
    for k in range(20):
        st, _, _, trace = robot.advance(st, cmd, 0.5 * k, 0.5)
        poses.extend(trace)
    poses = np.array(poses)
    assert np.abs(poses[:, 2]).max() < 0.2  # never turned around
    assert np.all(np.diff(poses[:, 0]) >= -1e-9)  # never drove back
    assert st.x_m > 17.0  # ~8 m on in 10 s


def test_collision_with_a_wall_is_detected_and_stops():
    robot = Robot(RobotSpec(radius_m=0.35), _scene())
    st, poses, coll = _run(robot, Command(time_s=0.0, v_mps=1.0), 30.0, start=(20.0, 20.0, 0.0))
    assert coll == 1  # one contact, however long the robot pushes
    assert robot.static_total == 1  # with static geometry
    assert st.x_m < 30.0 - 0.35 + 1e-6 and st.x_m > 29.0  # stopped at the wall, not through
    assert np.all(poses[:, 0] < 30.0)


def test_collision_with_a_moving_agent():
    agents = AgentSet(
        kind=np.array([0], np.int8),
        lane_rect_m=np.array([[15.0, 10.0, 15.0, 30.0]]),
        clockwise=np.array([True]),
        s0_m=np.array([0.0]),
        speed_mps=np.array([1.0]),
        half_size_m=np.array([[0.3, 0.3]]),
        height_m=np.array([1.7]),
        class_id=np.array([3], np.int32),
        instance_id=np.array([0], np.int32),
    )
    robot = Robot(RobotSpec(), _scene(agents))
    _, _, coll = _run(robot, Command(time_s=0.0, stop=True), 60.0, start=(15.0, 20.0, 0.0))
    assert coll >= 1
    assert robot.static_total == 0  # every contact was with the moving agent


class _AlwaysChecksAgents(Robot):
    def agents_may_reach(self, state, t0, duration_s):
        return True


def test_skipping_far_agents_changes_nothing():
    """``agents_may_reach`` only skips checks that cannot change a step: driven against a robot
    that checks every agent every tick, with fast vehicles (yaw jumps at the loop corners) and
    pedestrians crossing its way, the poses, lengths and collision counts are identical, and
    both far and near intervals occur."""
    rng = np.random.default_rng(3)
    n = 24
    x0, y0 = rng.uniform(2.0, 20.0, n), rng.uniform(2.0, 30.0, n)
    kind = (rng.random(n) < 0.5).astype(np.int8)
    agents = AgentSet(
        kind=kind,
        lane_rect_m=np.stack([x0, y0, x0 + rng.uniform(0, 8, n), y0 + rng.uniform(0, 8, n)], -1),
        clockwise=rng.random(n) < 0.5,
        s0_m=rng.uniform(0, 20, n),
        speed_mps=np.where(kind == 1, rng.uniform(3.0, 8.0, n), rng.uniform(0.5, 1.5, n)),
        half_size_m=np.where(kind[:, None] == 1, [2.2, 0.9], [0.3, 0.3]),
        height_m=np.full(n, 1.6),
        class_id=np.where(kind == 1, 2, 3).astype(np.int32),
        instance_id=np.arange(n, dtype=np.int32),
    )
    scene = _scene(agents)
    fast, full = Robot(RobotSpec(), scene), _AlwaysChecksAgents(RobotSpec(), scene)
    a = b = RobotState(25.0, 35.0, -2.0)
    skipped = near = 0
    for k in range(200):
        t = 1.3 * k
        cmd = Command(time_s=t, v_mps=float(rng.uniform(-0.3, 1.0)),
                      omega_radps=float(rng.uniform(-1.0, 1.0)))  # fmt: skip
        if fast.agents_may_reach(a, t, 1.3):
            near += 1
        else:
            skipped += 1
        a, len_a, coll_a, trace_a = fast.advance(a, cmd, t, 1.3)
        b, len_b, coll_b, trace_b = full.advance(b, cmd, t, 1.3)
        assert (len_a, coll_a, fast.last_static_collisions) == (
            len_b, coll_b, full.last_static_collisions)  # fmt: skip
        np.testing.assert_array_equal(np.array(trace_a), np.array(trace_b))
    assert skipped > 10 and near > 10


@pytest.mark.parametrize(
    "bad", [{"radius_m": -0.1}, {"max_speed_mps": 0.0}, {"k_x": -1.0}, {"wheels": 2}]
)
def test_bad_robot_config(bad):
    with pytest.raises(ValueError):
        RobotSpec.from_config(bad)
