"""The oracle proposer (the ladder's upper bound): it ranks by geodesic progress on the ground
truth, so behind a wall it points round the wall, not at the target; on a stub world."""

from __future__ import annotations

import types

import numpy as np
import pytest

from get_jax.dout.criteria import parse_propositions
from get_jax.dout.protocol import FeedbackMemory, ProposerObservation, Task
from get_jax.sim.oracle import OracleProposer


class StubWorld:
    origin_xy_m = np.zeros(2)
    resolution_m = 0.2

    def __init__(self, nx: int, ny: int):
        self.shape = (nx, ny)

    def world_to_cell(self, xy_m):
        return np.floor((np.asarray(xy_m) - self.origin_xy_m) / self.resolution_m).astype(np.int64)

    def cell_centres(self):
        nx, ny = self.shape
        return (np.arange(nx) + 0.5) * 0.2, (np.arange(ny) + 0.5) * 0.2


def _episode(clearance: np.ndarray, robot_xy_yaw, target_xy):
    """A stub episode on a 40 m x 40 m world whose clearance map is given (m)."""
    world = StubWorld(*clearance.shape)
    scene = types.SimpleNamespace(
        world=world,
        spec=types.SimpleNamespace(success_radius_m=3.0),
        clearance_map=lambda height_m=1.2: clearance,
    )
    x, y, yaw = robot_xy_yaw
    return types.SimpleNamespace(
        scene=scene,
        robot_spec=types.SimpleNamespace(radius_m=0.35, height_m=1.2),
        info=types.SimpleNamespace(task=types.SimpleNamespace(
            instance_name="vehicle-1", position_world_m=np.array([*target_xy, 0.0]))),
        state=types.SimpleNamespace(x_m=x, y_m=y, yaw_rad=yaw),
    )  # fmt: skip


def _segment_of(bearing_rad: float, yaw_rad: float, n: int = 11) -> int:
    rel = (bearing_rad - yaw_rad + np.pi) % (2 * np.pi) - np.pi  # + = left
    return int(np.clip(np.floor((np.pi - rel) / (2 * np.pi / n)), 0, n - 1))


def test_in_the_open_the_oracle_points_at_the_target():
    open_world = np.full((200, 200), 5.0, np.float32)
    ep = _episode(open_world, (10.0, 10.0, 0.3), (30.0, 25.0))
    oracle = OracleProposer(ep)
    order = oracle.ranking(11)
    want = _segment_of(np.arctan2(15.0, 20.0), 0.3)
    assert order[0] == want and sorted(order) == list(range(11))
    # the first leg runs straight at the target (to within the cell centres' rounding)
    bearing = oracle.path_bearing_rad(np.array([10.0, 10.0]))
    assert bearing == pytest.approx(np.arctan2(15.0, 20.0), abs=0.02)
    # the rest by angle from that leg: the segment behind is last or next to last
    assert order.index((want + 5) % 11) >= 9 or order.index((want + 6) % 11) >= 9


def test_behind_a_wall_the_oracle_points_round_it():
    """A wall x = 20 m from y = 0 to 32 m between the robot (10, 10) and the target (30, 10):
    the way round passes the wall's north end, so the top segment points there (66 deg), not
    east at the target."""
    c = np.full((200, 200), 5.0, np.float32)
    c[99:101, :160] = 0.0  # the wall's cells
    c[96:104, :164] = np.minimum(c[96:104, :164], 0.2)  # the robot does not fit beside it
    ep = _episode(c, (10.0, 10.0, 0.0), (30.0, 10.0))
    oracle = OracleProposer(ep)
    order = oracle.ranking(11)
    round_the_end = _segment_of(np.arctan2(32.8 - 10.0, 20.0 - 10.0), 0.0)
    east = _segment_of(0.0, 0.0)
    assert order[0] == round_the_end and order.index(east) >= 2
    assert oracle.path_bearing_rad(np.array([10.0, 10.0])) == pytest.approx(
        np.arctan2(32.8 - 10.0, 20.2 - 10.0), abs=0.06
    )


def test_the_reply_passes_the_mandatory_criteria_and_costs_one_call():
    ep = _episode(np.full((200, 200), 5.0, np.float32), (10.0, 10.0, 0.0), (30.0, 25.0))
    r = OracleProposer(ep).propose(Task("vehicle", "Find it."), ProposerObservation(11),
                                   FeedbackMemory())  # fmt: skip
    assert parse_propositions(r.text, 11).ok and r.calls == 1 and r.model == "oracle"


def test_a_target_with_no_free_cell_near_it_is_named():
    c = np.full((200, 200), 5.0, np.float32)
    c[125:175, 125:175] = 0.0  # the target's 3 m disc lies inside
    ep = _episode(c, (10.0, 10.0, 0.0), (30.0, 30.0))
    with pytest.raises(ValueError, match="vehicle-1: no traversable cell"):
        OracleProposer(ep).ranking(11)
    with pytest.raises(ValueError, match="horizon_m"):
        OracleProposer(ep, horizon_m=0.0)
