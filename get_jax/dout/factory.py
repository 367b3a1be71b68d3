"""Build a proposer from a ``configs/proposer/<name>.yaml`` profile (``kind`` selects the class)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from get_jax.dout.prompts import PromptTemplate
from get_jax.dout.protocol import Proposer


def make_proposer(cfg: Mapping[str, Any], inner: Proposer | None = None) -> Proposer:
    """``kind``: ``simulated`` | ``openai`` | ``replay`` (``inner`` is what ``record`` wraps) |
    ``random`` | ``heading`` (the ladder's language-free rungs, :mod:`get_jax.dout.ladder`).
    ``oracle`` needs the simulator's ground truth: ``get_jax.sim.runner`` builds it."""
    kind = cfg.get("kind")
    if kind in ("random", "heading"):
        from get_jax.dout.ladder import HeadingProposer, LadderProposerConfig, RandomProposer

        c = LadderProposerConfig.from_config(cfg)
        return RandomProposer(c.seed, c.name) if kind == "random" else HeadingProposer(c.name)
    if kind == "oracle":
        raise ValueError(
            "proposer kind 'oracle' ranks by the simulator's ground truth: it exists only in "
            "simulated episodes (get_jax.sim.runner builds it per world), never on a robot"
        )
    template = PromptTemplate.load(str(cfg.get("prompt", "dout_v1")))
    if kind == "simulated":
        from get_jax.dout.simulated import SimulatedProposer, SimulatedProposerConfig

        return SimulatedProposer(
            SimulatedProposerConfig.from_config(cfg), template, str(cfg.get("name", "simulated"))
        )
    if kind == "openai":
        from get_jax.dout.openai_client import OpenAIProposer, OpenAIProposerConfig

        return OpenAIProposer(OpenAIProposerConfig.from_config(cfg), template)
    if kind == "replay":
        from get_jax.dout.replay import ReplayProposer

        return ReplayProposer(
            str(cfg["cassette"]),
            mode=str(cfg.get("mode", "replay")),
            inner=inner,
            template=template,
            on_miss=str(cfg.get("on_miss", "error")),
        )
    raise ValueError(
        f"unknown proposer kind {kind!r}; expected simulated, openai, replay, random, heading "
        "or oracle"
    )
