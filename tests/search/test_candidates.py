"""The candidate rule (``get_jax.search.candidates``): static detections in range, give-up,
visited points; on a bare context (no simulator)."""

from __future__ import annotations

import types

import numpy as np
import pytest

from get_jax.search.candidates import CandidateApproach, CandidateConfig
from get_jax.search.strategy import APPROACH, RECOVERY, SearchTask, StepContext
from get_jax.types import Detection

TASK = SearchTask(target_class="vehicle", instance_name="vehicle-1", size_m=4.5)
ROBOT = np.array([10.0, 20.0])


def ctx(*xy_m, checked_now=(), cls="vehicle"):
    robot = ROBOT
    dets = tuple(Detection(cls, np.array([*p, 0.7]), float(np.hypot(*(np.asarray(p) - robot))),
                           None) for p in map(np.asarray, xy_m))  # fmt: skip
    return StepContext(
        observation=types.SimpleNamespace(detections=dets), maps=None, motion=None, task=TASK,
        pose_xy_yaw=np.array([*robot, 0.0]), time_s=0.0, cycle_s=2.4, decision_index=0,
        checked_now_xy_m=np.reshape(np.asarray(checked_now, np.float64), (-1, 2)),
    )  # fmt: skip


@pytest.fixture
def rule():
    return CandidateApproach(CandidateConfig(), "vehicle")


def test_a_candidate_is_a_static_detection_within_the_range_and_a_moving_one_is_not(rule):
    rng = rule.config.max_range_m
    static, far = ROBOT + [0.75 * rng, 0.0], ROBOT + [rng + 5.0, 0.0]
    moving = ROBOT + [0.0, 20.0]  # nearer than the static one
    assert rule.choose(ctx(static, far, moving)) is None  # seen once
    seen_again = ctx(static + [0.3, 0.0], far, moving + [5.0, 0.0])
    assert np.allclose(rule.choose(seen_again), static + [0.3, 0.0])
    rule.reset("vehicle")
    assert rule.choose(ctx(far)) is None and rule.choose(ctx(far)) is None
    assert rule.choose(ctx(static, cls="pedestrian")) is None  # another class


def test_a_candidate_not_reached_in_time_is_given_up(rule):
    there = ctx(ROBOT + [60.0, 0.0])
    assert rule.choose(there) is None  # seen once
    assert rule.choose(there) is not None  # seen again: chosen
    for _ in range(rule.config.max_decisions):
        assert rule.choose(there) is not None  # still pursued
    assert rule.choose(there) is None  # given up: visited, not chosen again
    assert rule.is_visited(ROBOT + [60.0, 0.0], 1.0) and rule.choose(there) is None


def test_checked_detections_are_visited_and_not_candidates(rule):
    p = ROBOT + [12.0, 0.0]
    rule.observe(ctx(checked_now=[p]))
    rule.choose(ctx(p))
    assert rule.choose(ctx(p)) is None and rule.is_visited(p, 1.0)


def test_a_recovery_or_no_path_leaves_the_candidate_for_good(rule):
    for mode, hook in ((RECOVERY, rule.on_interrupted), (APPROACH, rule.on_unreachable)):
        rule.reset("vehicle")
        p = ROBOT + [30.0, 5.0]
        rule.choose(ctx(p))
        assert rule.decision(ctx(p)).mode == APPROACH
        hook(mode)
        assert rule.candidate_xy_m is None and rule.choose(ctx(p)) is None
    rule.reset("vehicle")
    p = ROBOT + [30.0, 5.0]
    rule.choose(ctx(p))
    rule.choose(ctx(p))
    rule.on_interrupted(APPROACH)  # the identified target: the candidate stays
    assert rule.candidate_xy_m is not None


def test_bad_config_is_named():
    with pytest.raises(ValueError, match="max_range_m=0"):
        CandidateConfig(max_range_m=0)
    with pytest.raises(ValueError, match="unknown search.candidates keys"):
        CandidateConfig.from_config({"max_rang_m": 3})
