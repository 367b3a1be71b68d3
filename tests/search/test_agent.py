"""Agent-level behaviour on the small scene: stuck recovery, blocked replanning, the target."""

from __future__ import annotations

import numpy as np
import pytest

from get_jax.search.strategy import RECOVERY
from get_jax.sim.runner import build_agent, build_episode, search_task
from get_jax.types import Detection


@pytest.fixture(scope="module")
def setup(fast_cfg):
    ep = build_episode(fast_cfg, seed=0)
    agent = build_agent(fast_cfg, ep, None)
    return ep, agent


def _start(ep, agent):
    obs = ep.reset(0)
    agent.reset(search_task(ep))
    return obs


def test_stuck_robot_backs_off_and_avoids_the_direction(setup, monkeypatch):
    ep, agent = setup
    obs = _start(ep, agent)
    obs = ep.step(agent.act(obs), model_calls=agent.last_model_calls)
    monkeypatch.setattr(agent.monitor, "update", lambda *a, **k: (False, True))
    cmd = agent.act(obs)
    assert agent.last_mode == RECOVERY and cmd.v_mps < 0 and cmd.trajectory_xy_m is None
    assert agent.n_recoveries == 1
    assert agent.maps.n_segments // 2 in agent.blocked
    monkeypatch.undo()
    obs = ep.step(cmd, model_calls=agent.last_model_calls)
    agent.act(obs)  # next decision: not looping in recovery, the blocked segment is passed on
    assert agent.last_mode != RECOVERY


def test_blocked_robot_rebuilds_the_esdf(setup, monkeypatch):
    ep, agent = setup
    obs = _start(ep, agent)
    obs = ep.step(agent.act(obs), model_calls=agent.last_model_calls)
    calls = []
    orig = agent.maps.rebuild_esdf
    monkeypatch.setattr(agent.maps, "rebuild_esdf", lambda xy: calls.append(xy) or orig(xy))
    monkeypatch.setattr(agent.monitor, "update", lambda *a, **k: (True, False))
    agent.act(obs)
    assert len(calls) == 1 and agent.n_blocked_replans == 1
    w = agent.maps.esdf.window
    assert np.hypot(*(np.asarray(w.center_xy_m) - obs.pose.position_m[:2])) < 0.5


def test_identified_target_is_approached(setup):
    ep, agent = setup
    obs = _start(ep, agent)
    task = ep.info.task
    det = Detection(task.class_name, task.position_world_m, 5.0, task.instance_name)
    obs = type(obs)(**{**obs.__dict__, "detections": (det,)})
    cmd = agent.act(obs)
    assert agent.last_mode == "approach" and agent.target_xy_m is not None
    assert np.hypot(*(agent.target_xy_m - task.position_world_m[:2])) < 0.25 * task.size_m + 1e-6
    assert cmd.trajectory_xy_m is not None
    end = cmd.trajectory_xy_m[-1]
    start = obs.pose.position_m[:2]
    d0 = np.hypot(*(start - task.position_world_m[:2]))
    assert np.hypot(*(end - task.position_world_m[:2])) < d0  # it heads for the target


def _recover_in_place(agent, obs, monkeypatch, n):
    """``n`` times: one ordinary decision, then a stuck one (the robot does not move)."""
    for _ in range(n):
        monkeypatch.setattr(agent.monitor, "update", lambda *a, **k: (False, False))
        agent.act(obs)
        mode = agent.last_mode
        monkeypatch.setattr(agent.monitor, "update", lambda *a, **k: (False, True))
        agent.act(obs)
        assert agent.last_mode == RECOVERY
    return mode


def test_a_loop_of_recoveries_gives_the_goal_up(setup, monkeypatch):
    """Three recoveries at one place (stuck_repeats) are a loop: the strategy is told the goal
    it keeps returning to is unreachable, once; the count starts afresh after."""
    ep, agent = setup
    obs = _start(ep, agent)
    skipped = []
    monkeypatch.setattr(agent.strategy, "on_unreachable", skipped.append, raising=False)
    mode = _recover_in_place(agent, obs, monkeypatch, 2)
    assert skipped == [] and agent.n_recovery_loops == 0
    mode = _recover_in_place(agent, obs, monkeypatch, 1)
    assert skipped == [mode] and agent.n_recovery_loops == 1
    assert agent.records[-1]["recovery"]["loop"] == {"mode": mode, "action": "goal_skipped"}
    _recover_in_place(agent, obs, monkeypatch, 2)
    assert len(skipped) == 1


def test_a_loop_of_recoveries_on_the_target_approaches_it_from_another_side(setup, monkeypatch):
    ep, agent = setup
    obs = _start(ep, agent)
    task = ep.info.task
    det = Detection(task.class_name, task.position_world_m, 5.0, task.instance_name)
    obs = type(obs)(**{**obs.__dict__, "detections": (det,)})
    assert _recover_in_place(agent, obs, monkeypatch, 3) == "approach"
    via = agent.approach_via_xy_m
    assert via is not None
    r = agent.config.success_radius_m - 0.7
    assert np.hypot(*(via - agent.target_xy_m)) == pytest.approx(r)
    away = obs.pose.position_m[:2] - agent.target_xy_m
    assert abs(np.dot(via - agent.target_xy_m, away)) < 1e-6 * r * np.hypot(*away)  # 90 deg on
    monkeypatch.setattr(agent.monitor, "update", lambda *a, **k: (False, False))
    agent.act(obs)
    assert agent.last_mode == "approach" and agent.records[-1]["approach"] == "via"
