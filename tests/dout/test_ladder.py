"""The language-free rungs of the proposer ladder: valid, seeded, charged as documented."""

from __future__ import annotations

import pytest

from get_jax.dout.criteria import default_order, parse_propositions
from get_jax.dout.factory import make_proposer
from get_jax.dout.protocol import FeedbackMemory, ProposerObservation, Task

TASK = Task("vehicle", "Find the target vehicle vehicle-1.", "vehicle-1")


def _lists(p, n=20):
    out = []
    for i in range(n):
        r = p.propose(TASK, ProposerObservation(11, decision_id=i), FeedbackMemory())
        parsed = parse_propositions(r.text, 11)
        assert parsed.ok, r.text
        out.append((parsed.propositions, r.calls))
    return out


def test_random_is_a_valid_uniform_ranking_seeded_and_charged_one_call():
    a = _lists(make_proposer({"kind": "random", "name": "random", "seed": 3}), 200)
    b = _lists(make_proposer({"kind": "random", "name": "random", "seed": 3}), 200)
    c = _lists(make_proposer({"kind": "random", "name": "random", "seed": 4}), 200)
    assert a == b and a != c and all(calls == 1 for _, calls in a)
    firsts = [d[0] for d, _ in a]
    counts = [firsts.count(i) for i in range(11)]
    assert min(counts) >= 5 and max(counts) <= 40  # uniform: about 18 each of 200
    assert len({d for d, _ in a}) == 200


def test_heading_is_the_default_order_without_a_model_call():
    out = _lists(make_proposer({"kind": "heading", "name": "heading"}), 3)
    assert all(d == default_order(11) and calls == 0 for d, calls in out)


def test_the_factory_names_what_is_wrong():
    with pytest.raises(ValueError, match="only in simulated episodes"):
        make_proposer({"kind": "oracle", "name": "oracle"})
    with pytest.raises(ValueError, match="unknown proposer keys"):
        make_proposer({"kind": "random", "name": "random", "sed": 1})
    with pytest.raises(ValueError, match="unknown proposer kind 'vlm'"):
        make_proposer({"kind": "vlm"})
