import json

import pytest

from get_jax.dout.evaluator import Evaluator
from get_jax.dout.loop import LoopConfig, dout_decide
from get_jax.dout.protocol import FeedbackMemory
from get_jax.dout.replay import CassetteMiss, ReplayProposer
from get_jax.dout.sequence import synthetic_sequence
from get_jax.dout.simulated import SimulatedProposer, SimulatedProposerConfig


def run(proposer, seq):
    ev, mem = Evaluator(), FeedbackMemory()
    return [
        dout_decide(
            proposer, ev, seq.task(t), seq.observation(t), seq.segments(t), mem, LoopConfig()
        ).record
        for t in range(seq.num_decisions)
    ]


def strip(rec):
    d = rec.to_dict()
    for k in ("latency_ms", "evaluator_latency_ms", "proposer_latency_ms", "proposer"):
        d.pop(k)
    for a in d["attempts"]:
        a.pop("latency_ms")
    return d


def test_record_then_replay_exactly(tmp_path):
    seq = synthetic_sequence(5, 3, 5)
    cassette = tmp_path / "c.jsonl"
    inner = SimulatedProposer(SimulatedProposerConfig(seed=3, format_error_rate=0.4))
    recorded = run(ReplayProposer(cassette, mode="record", inner=inner), seq)
    lines = cassette.read_text().splitlines()
    assert len(lines) == sum(r.calls for r in recorded)
    assert all(len(json.loads(x)["key"]) == 64 for x in lines)
    replayed = run(ReplayProposer(cassette, mode="replay"), seq)
    assert [strip(r) for r in recorded] == [strip(r) for r in replayed]
    # attempt latencies are the recorded ones, not re-measured
    assert recorded[0].attempts[0]["latency_ms"] == replayed[0].attempts[0]["latency_ms"]


def test_divergent_run_misses(tmp_path):
    seq = synthetic_sequence(5, 1, 2)
    cassette = tmp_path / "c.jsonl"
    run(ReplayProposer(cassette, mode="record", inner=SimulatedProposer()), seq)
    other = synthetic_sequence(6, 1, 2)
    with pytest.raises(CassetteMiss):
        run(ReplayProposer(cassette), other)
    recs = run(ReplayProposer(cassette, on_miss="fallback"), other)
    assert all(r.fallback_reason == "proposer_error:cassette_miss" for r in recs)


def test_bad_cassettes(tmp_path):
    with pytest.raises(FileNotFoundError):
        ReplayProposer(tmp_path / "none.jsonl")
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"key": "a", "n": 0, "reply": {}}\nnot json\n')
    with pytest.raises(ValueError, match="line 2"):
        ReplayProposer(bad)
    with pytest.raises(ValueError):
        ReplayProposer(bad, mode="record")


def test_replay_profile_instantiates(tmp_path):
    from pathlib import Path

    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from get_jax.dout.factory import make_proposer

    seq = synthetic_sequence(5, 1, 2)
    cassette = tmp_path / "c.jsonl"
    run(ReplayProposer(cassette, mode="record", inner=SimulatedProposer()), seq)
    configs = Path(__file__).resolve().parents[2] / "configs"
    with initialize_config_dir(str(configs), version_base=None):
        cfg = compose(
            config_name=None, overrides=["+proposer=replay", f"proposer.cassette={cassette}"]
        )
    p = make_proposer(OmegaConf.to_container(cfg.proposer, resolve=True))
    assert isinstance(p, ReplayProposer) and p.mode == "replay"
    assert len(run(p, seq)) == 2
