"""Agent-level behaviour on the small scene: stuck recovery, blocked replanning, the target."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from get_jax.search.runner import build_agent, build_episode, search_task
from get_jax.search.strategy import RECOVERY
from get_jax.types import Detection


@pytest.fixture(scope="module")
def setup(fast_cfg):
    ep = build_episode(fast_cfg, seed=0)
    agent = build_agent(fast_cfg, ep, None)
    return ep, agent


def _start(ep, agent):
    obs = ep.reset(0)
    agent.reset(search_task(ep.info.task))
    return obs


def test_stuck_robot_backs_off_and_avoids_the_direction(setup, monkeypatch):
    ep, agent = setup
    obs = _start(ep, agent)
    obs = ep.step(agent.act(obs), llm=agent.last_llm)
    monkeypatch.setattr(agent.monitor, "update", lambda *a, **k: (False, True))
    cmd = agent.act(obs)
    assert agent.last_mode == RECOVERY and cmd.v_mps < 0 and cmd.trajectory_xy_m is None
    assert agent.n_recoveries == 1
    assert agent.maps.n_segments // 2 in agent.blocked
    monkeypatch.undo()
    obs = ep.step(cmd, llm=agent.last_llm)
    agent.act(obs)  # next decision: not looping in recovery, the blocked segment is passed on
    assert agent.last_mode != RECOVERY


def test_blocked_robot_rebuilds_the_esdf(setup, monkeypatch):
    ep, agent = setup
    obs = _start(ep, agent)
    obs = ep.step(agent.act(obs), llm=agent.last_llm)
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


def test_approaching_a_candidate_drops_the_strategys_committed_target(setup, monkeypatch):
    ep, agent = setup
    obs = _start(ep, agent)
    agent.strategy.committed_goal = obs.pose.position_m[:2] + np.array([6.0, 0.0])
    cand = obs.pose.position_m[:2] + np.array([0.0, 8.0])
    monkeypatch.setattr(agent, "_candidate", lambda *a, **k: cand.copy())
    agent.act(obs)
    assert agent.last_mode == "approach" and agent.strategy.committed_goal is None


def _with_detections(obs, class_name, *xy_m):
    """``obs`` showing unidentified detections of ``class_name`` at the points ``xy_m``."""
    robot = obs.pose.position_m[:2]
    dets = tuple(Detection(class_name, np.array([*p, 0.7]), float(np.hypot(*(p - robot))), None)
                 for p in map(np.asarray, xy_m))  # fmt: skip
    return type(obs)(**{**obs.__dict__, "detections": dets})


def test_a_candidate_is_a_static_detection_within_the_range_and_a_moving_one_is_not(setup):
    ep, agent = setup
    obs = _start(ep, agent)
    xy, cls = obs.pose.position_m[:2], agent.task.target_class
    rng = agent.config.candidate_max_range_m
    assert rng >= 80.0  # the detector's detect_range_m: whatever static vehicle it reports
    static, far = xy + [0.75 * rng, 0.0], xy + [rng + 5.0, 0.0]
    moving = xy + [0.0, 20.0]  # nearer than the static one
    assert agent._candidate(_with_detections(obs, cls, static, far, moving), xy) is None  # once
    seen_again = _with_detections(obs, cls, static + [0.3, 0.0], far, moving + [5.0, 0.0])
    assert np.allclose(agent._candidate(seen_again, xy), static + [0.3, 0.0])
    obs = _start(ep, agent)
    only_far = _with_detections(obs, cls, far)
    assert agent._candidate(only_far, xy) is None and agent._candidate(only_far, xy) is None


def test_a_candidate_not_reached_in_time_is_given_up(setup):
    ep, agent = setup
    obs = _start(ep, agent)
    xy, cls = obs.pose.position_m[:2], agent.task.target_class
    there = _with_detections(obs, cls, xy + [60.0, 0.0])
    assert agent._candidate(there, xy) is None  # seen once
    assert agent._candidate(there, xy) is not None  # seen again: chosen
    for _ in range(agent.config.candidate_max_decisions):
        assert agent._candidate(there, xy) is not None  # still pursued
    assert agent._candidate(there, xy) is None  # given up: visited, not chosen again
    assert agent._is_visited(xy + [60.0, 0.0], 1.0) and agent._candidate(there, xy) is None


def test_remembered_candidates_are_chosen_out_of_view_until_visited(setup, monkeypatch):
    ep, agent = setup
    obs = _start(ep, agent)
    monkeypatch.setattr(agent, "config", replace(agent.config, candidate_memory=True))
    xy, cls = obs.pose.position_m[:2], agent.task.target_class
    near, far = xy + [20.0, 0.0], xy + [-50.0, 0.0]
    both = _with_detections(obs, cls, near, far)
    assert agent._candidate(both, xy) is None  # seen once
    assert np.allclose(agent._candidate(both, xy), near)  # static: the nearer one
    agent._visit(near)  # reached (or checked): the next is the remembered far one, not in view
    agent.candidate_xy_m = None
    assert np.allclose(agent._candidate(_with_detections(obs, cls), xy), far)
    assert len(agent.pending_xy_m) == 1  # the visited one is forgotten
    agent._visit(far)
    agent.candidate_xy_m = None
    assert agent._candidate(_with_detections(obs, cls), xy) is None
    assert len(agent.pending_xy_m) == 0


def test_a_remembered_candidate_not_seen_for_candidate_memory_s_is_forgotten(setup, monkeypatch):
    ep, agent = setup
    obs = _start(ep, agent)
    monkeypatch.setattr(
        agent, "config", replace(agent.config, candidate_memory=True, candidate_memory_s=30.0)
    )
    xy, cls = obs.pose.position_m[:2], agent.task.target_class
    near, far = xy + [20.0, 0.0], xy + [-50.0, 0.0]

    def at(t, *p):
        return type(obs)(**{**_with_detections(obs, cls, *p).__dict__, "time_s": t})

    agent._candidate(at(0.0, near, far), xy)
    assert np.allclose(agent._candidate(at(2.0, near, far), xy), near)
    agent._visit(near)
    agent.candidate_xy_m = None
    assert np.allclose(agent._candidate(at(32.0), xy), far)  # seen 30 s ago: still remembered
    agent.candidate_xy_m = None
    assert agent._candidate(at(32.5), xy) is None  # 30.5 s: forgotten
    assert len(agent.pending_xy_m) == 0 and len(agent.pending_seen_s) == 0


def test_without_memory_a_candidate_out_of_view_is_not_chosen(setup):
    ep, agent = setup
    obs = _start(ep, agent)
    assert not agent.config.candidate_memory  # the default
    xy, cls = obs.pose.position_m[:2], agent.task.target_class
    near, far = xy + [20.0, 0.0], xy + [-50.0, 0.0]
    both = _with_detections(obs, cls, near, far)
    agent._candidate(both, xy)
    assert np.allclose(agent._candidate(both, xy), near)
    agent._visit(near)
    agent.candidate_xy_m = None
    assert agent._candidate(_with_detections(obs, cls), xy) is None
