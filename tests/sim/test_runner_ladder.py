"""The proposer ladder through the runner: the oracle is built per world from the ground truth,
every DoUT decision records its agreement with the oracle, and the heading rung calls no model."""

from __future__ import annotations

import json

import pytest

from get_jax.sim.runner import run_from_config
from get_jax.testing import compose_search


@pytest.mark.parametrize("rung", ["oracle", "heading"])
def test_a_rung_runs_and_records_its_agreement_with_the_oracle(tmp_path, rung):
    cfg = compose_search([f"proposer={rung}", "run.time_budget_s=60", "run.record_sequence=false"])
    s = run_from_config(cfg, tmp_path)
    rec = s["records"][0]
    decisions = [json.loads(x) for x in (tmp_path / "decisions_0_0.jsonl").read_text().splitlines()]
    dout = [d for d in decisions if "dout" in d]
    assert dout and all("oracle" in d for d in dout)
    assert all(-1.0 <= d["oracle"]["tau_ranked"] <= 1.0 for d in dout)
    assert sorted(dout[0]["oracle"]["ranking"]) == list(range(11))
    if rung == "oracle":  # its own list is the oracle's ranking at the same pose
        assert all(d["oracle"]["tau_proposer"] == 1.0 for d in dout)
        assert rec["model_calls"] == sum(d["dout"]["calls"] for d in dout) > 0
    else:
        assert rec["model_calls"] == 0
