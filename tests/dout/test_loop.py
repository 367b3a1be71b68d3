import json

import numpy as np
import pytest

from get_jax.dout.advisory import AdvisoryInputs
from get_jax.dout.criteria import default_order
from get_jax.dout.evaluator import Evaluator
from get_jax.dout.loop import LoopConfig, dout_decide
from get_jax.dout.protocol import (
    TIMEOUT,
    TRUNCATED,
    FeedbackMemory,
    Proposer,
    ProposerFatal,
    ProposerObservation,
    ProposerReply,
    Task,
    Usage,
)

N = 11
GOOD = "{D4; D5; D6; D7; D3; D8; D9; D10; D2; D1; D0}"
TASK = Task("vehicle", "Find the target vehicle.")


class Scripted:
    """A proposer that replays a script and records the memory it was shown."""

    name = "scripted"

    def __init__(self, script):
        self.script = list(script)
        self.seen = []

    def propose(self, task, observation, memory, deadline=None):
        self.seen.append(memory.snapshot())
        item = self.script.pop(0)
        if isinstance(item, ProposerReply):
            return item
        return ProposerReply(text=item, usage=Usage(100, 20), latency_ms=1.0, prompt_version="t1")


def segs(d=None):
    return AdvisoryInputs.of(
        obstacle_distance_m=np.full(N, 5.0, np.float32) if d is None else d,
        cover_area_m2=np.full(N, 10.0, np.float32),
        overlap_area_m2=np.zeros(N, np.float32),
        segment_yaw_rad=np.linspace(np.pi, -np.pi, N, dtype=np.float32),
        prev_heading_rad=0.0,
    )


def decide(p, mem=None, cfg=None, d=None, decision_id=0):
    cfg = cfg or LoopConfig()
    mem = mem if mem is not None else FeedbackMemory()
    obs = ProposerObservation(N, decision_id=decision_id)
    return dout_decide(p, Evaluator(), TASK, obs, segs(d), mem, cfg), mem


def test_protocol_is_runtime_checkable():
    assert isinstance(Scripted([]), Proposer)


def test_valid_reply_first_time():
    res, mem = decide(Scripted([GOOD]))
    rec = res.record
    assert rec.retries == 0 and rec.calls == 1 and rec.fallback_reason is None
    assert rec.propositions == [4, 5, 6, 7, 3, 8, 9, 10, 2, 1, 0]
    assert rec.ranking == res.ranking.tolist()
    assert rec.prompt_version == "t1" and rec.prompt_tokens == 100 and rec.completion_tokens == 20
    assert rec.cosine_similarity is not None and rec.kendall_tau is not None
    assert len(mem.evaluations) == 1 and mem.evaluations[0].ranking == tuple(rec.ranking)
    json.dumps(rec.to_dict())  # plain, serialisable


def test_retries_with_separate_feedback_then_accepts():
    p = Scripted(["D4 D5", "{D4; D5; D6}", GOOD])
    res, mem = decide(p)
    rec = res.record
    assert rec.retries == 2 and rec.calls == 3 and rec.fallback_reason is None
    assert p.seen[0]["mandatory"] == []
    assert "No proposition list" in p.seen[1]["mandatory"][-1]
    assert "3 items" in p.seen[2]["mandatory"][-1]
    assert [a["parsed"]["ok"] for a in rec.attempts] == [False, False, True]
    assert list(mem.mandatory) == []  # cleared once a reply passed


def test_retries_exhausted_fall_back_to_default_order():
    p = Scripted(["nope"] * 3)
    res, _ = decide(p, cfg=LoopConfig(max_mandatory_retries=2))
    rec = res.record
    assert rec.calls == 3 and rec.retries == 2
    assert rec.fallback_reason == "mandatory_retries_exhausted:format"
    assert rec.used_order == list(default_order(N)) and rec.propositions is None
    assert rec.cosine_similarity is None
    assert sorted(rec.ranking) == list(range(N))


def test_transport_fault_falls_back_at_once_with_reason():
    p = Scripted([ProposerReply(text=None, error=TIMEOUT, calls=3)])
    res, mem = decide(p)
    assert res.record.fallback_reason == "proposer_error:timeout" and res.record.calls == 3
    assert mem.evaluations[0].proposed is None


def test_truncated_text_is_judged_by_mandatory_criteria():
    p = Scripted([ProposerReply(text="{D4; D5; D6", error=TRUNCATED), GOOD])
    res, _ = decide(p)
    assert res.record.retries == 1 and res.record.fallback_reason is None


def test_budget_exhausted():
    res, _ = decide(Scripted([GOOD]), cfg=LoopConfig(decision_budget_s=0.0))
    assert res.record.fallback_reason == "budget_exhausted" and res.record.calls == 0


def test_memory_is_bounded_and_fed_back():
    mem = FeedbackMemory(max_evaluations=2, max_mandatory=1)
    p = Scripted([GOOD] * 5)
    for t in range(5):
        decide(p, mem=mem, decision_id=t)
    assert [e.decision_id for e in mem.evaluations] == [3, 4]
    assert [e["decision_id"] for e in p.seen[-1]["evaluations"]] == [2, 3]


def test_evaluator_reorders_unsafe_first_choice():
    d = np.full(N, 5.0, np.float32)
    d[4] = 0.1  # the Proposer's first choice is next to an obstacle
    res, _ = decide(Scripted([GOOD]), d=d)
    assert res.ranking[0] != 4 and res.record.evaluation["safety"][4] == pytest.approx(0.81)


def test_nan_inputs_raise_clearly():
    d = np.full(N, 5.0, np.float32)
    d[2] = np.nan
    with pytest.raises(ValueError, match="obstacle_distance_m"):
        decide(Scripted([GOOD]), d=d)


class Broken:
    name = "broken"

    def propose(self, task, observation, memory, deadline=None):
        raise RuntimeError("bug in the proposer")


def test_proposer_exception_falls_back_unless_fatal():
    res, _ = decide(Broken())
    assert res.record.fallback_reason == "proposer_error:proposer_exception"
    assert "bug in the proposer" in res.record.attempts[0]["error_detail"]
    with pytest.raises(RuntimeError):
        decide(Broken(), cfg=LoopConfig(catch_proposer_exceptions=False))

    class Fatal:
        name = "fatal"

        def propose(self, task, observation, memory, deadline=None):
            raise ProposerFatal("diverged")

    with pytest.raises(ProposerFatal):
        decide(Fatal())
