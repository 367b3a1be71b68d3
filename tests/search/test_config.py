"""Runner start-up: config composition and clear failures before any episode."""

from __future__ import annotations

import pytest

from get_jax.dout.openai_client import ProposerConfigError
from get_jax.sim.runner import run_from_config
from get_jax.testing import compose_search


def test_default_config_composes():
    cfg = compose_search([])
    groups = "scene sensor method proposer evaluator octomap esdf roadmap perception planner"
    for group in (groups + " memory tsp search run").split():
        assert group in cfg, group
    assert cfg["method"]["name"] == "get"
    assert cfg["evaluator"]["w_order"] == 2.5 and cfg["evaluator"]["w_safety"] == 10.0


def test_openai_without_key_fails_at_start(tmp_path, monkeypatch):
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    cfg = compose_search(["proposer=gpt-4o"])
    with pytest.raises(ProposerConfigError, match="OPENAI_API_KEY"):
        run_from_config(cfg, tmp_path)
    assert not (tmp_path / "episodes.jsonl").exists()


def test_unknown_method_key_fails(tmp_path):
    cfg = compose_search(["+method.bogus=1", "run.png=false"])
    with pytest.raises(ValueError, match="bogus"):
        run_from_config(cfg, tmp_path)


@pytest.mark.parametrize("override", ["search.agent.checked_range_m=-1",
                                      "search.candidates.max_range_m=0",
                                      "search.agent.stuck_repeats=-2"])  # fmt: skip
def test_a_bad_agent_value_fails_at_start_and_names_it(tmp_path, override):
    cfg = compose_search([override, "run.png=false"])
    group, key = override.split("=")[0].rsplit(".", 1)
    with pytest.raises(ValueError, match=f"{group}: {key}="):
        run_from_config(cfg, tmp_path)
    assert not (tmp_path / "episodes.jsonl").exists()
