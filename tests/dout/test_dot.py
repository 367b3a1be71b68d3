import inspect
import json

import numpy as np

from get_jax.dout.dot import (
    ChatDoTRoles,
    DoTConfig,
    SimulatedDoTConfig,
    SimulatedDoTRoles,
    dot_decide,
    tasks_to_convergence,
)
from get_jax.dout.evaluator import Evaluator
from get_jax.dout.loop import LoopConfig, dout_decide
from get_jax.dout.loopback import ChatServer, Scripted, completion
from get_jax.dout.openai_client import OpenAIProposer, OpenAIProposerConfig
from get_jax.dout.protocol import FeedbackMemory, ProposerObservation, Task
from get_jax.dout.sequence import synthetic_sequence, task_boundaries
from get_jax.dout.simulated import SimulatedProposer, SimulatedProposerConfig

N = 11
LIST = "{D4; D5; D6; D7; D3; D8; D9; D10; D2; D1; D0}"
TASK = Task("vehicle", "Find the target vehicle.")


def test_critic_has_no_map_access():
    params = inspect.signature(dot_decide).parameters
    assert "segments" not in params and list(params)[:3] == ["roles", "task", "observation"]


def test_converged_cycle_is_four_calls_and_records_serialise():
    cfg = SimulatedDoTConfig(
        proposer=SimulatedProposerConfig(learning=False, format_error_rate=0.0),
        accept_tau=-1.0,  # the Critic always accepts
    )
    roles = SimulatedDoTRoles(cfg)
    seq = synthetic_sequence(0, 1, 3)
    for t in range(3):
        rec = dot_decide(roles, seq.task(t), seq.observation(t))
        assert rec.calls == 4 and rec.calls_by_role == {"proposer": 2, "critic": 1, "summarizer": 1}
        assert rec.critic_accepted and sorted(rec.propositions) == list(range(N))
        json.dumps(rec.to_dict())


def test_rejections_cost_two_calls_each_and_are_bounded():
    cfg = SimulatedDoTConfig(
        proposer=SimulatedProposerConfig(learning=False, format_error_rate=0.0),
        accept_tau=2.0,  # never accepts
    )
    rec = dot_decide(
        SimulatedDoTRoles(cfg),
        TASK,
        synthetic_sequence(0, 1, 1).observation(0),
        DoTConfig(max_critic_rounds=3),
    )
    assert rec.calls == 1 + 2 * 3 + 1 and not rec.critic_accepted and rec.critic_rounds == 3


def test_dout_converges_in_fewer_tasks_and_calls_than_dot():
    dpt, n_tasks = 5, 16
    seq = synthetic_sequence(0, n_tasks, dpt)
    tasks = task_boundaries(dpt, seq.num_decisions)
    roles = SimulatedDoTRoles(
        SimulatedDoTConfig(proposer=SimulatedProposerConfig(seed=1, learning=False))
    )
    dot_calls = np.array(
        [dot_decide(roles, seq.task(t), seq.observation(t)).calls for t in range(seq.num_decisions)]
    )
    p, ev, mem = SimulatedProposer(SimulatedProposerConfig(seed=1)), Evaluator(), FeedbackMemory()
    dout_calls = np.array(
        [
            dout_decide(
                p, ev, seq.task(t), seq.observation(t), seq.segments(t), mem, LoopConfig()
            ).record.calls
            for t in range(seq.num_decisions)
        ]
    )
    k_dot = tasks_to_convergence(dot_calls, tasks, floor=4)
    k_dout = tasks_to_convergence(dout_calls, tasks, floor=1)
    assert k_dout < k_dot
    assert dout_calls[-20:].mean() < 1.1 and dot_calls[-20:].mean() >= 4.0
    assert dot_calls[:10].mean() > dot_calls[-20:].mean()
    assert roles.updates > 0


def test_tasks_to_convergence():
    calls = np.array([3, 3, 2, 1, 1, 1, 1, 1, 1, 1, 1, 1])
    tasks = np.repeat(np.arange(6), 2)
    assert tasks_to_convergence(calls, tasks, floor=1, window=1) == 3
    assert tasks_to_convergence(np.full(12, 3.0), tasks, floor=1) == 7


def test_chat_roles_make_separate_sequential_calls():
    script = [
        Scripted(body=completion("Proposal " + LIST)),
        Scripted(body=completion("VALID")),
        Scripted(body=completion("Verified " + LIST)),
        Scripted(body=completion("Final " + LIST)),
    ]
    with ChatServer(script) as srv:
        client = OpenAIProposer(
            OpenAIProposerConfig(base_url=srv.base_url, api_key_env=None, timeout_s=2.0)
        )
        roles = ChatDoTRoles(client)
        rec = dot_decide(roles, TASK, ProposerObservation(N, image=b"jpg"))
        texts = [r["json"]["messages"][0]["content"][0]["text"] for r in srv.requests]
    assert rec.calls == 4 and rec.critic_accepted and rec.propositions[0] == 4
    assert len(texts) == 4 and "Critic" in texts[1] and "Summarizer" in texts[3]
    assert all(r["json"]["messages"][0]["content"][1]["type"] == "image_url" for r in srv.requests)
