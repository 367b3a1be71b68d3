"""The language-free rungs of the proposer-quality ladder (``proposer=random``, ``heading``).

The ladder measures how much the quality of the reasoning moves the search: every rung is a real
:class:`~get_jax.dout.protocol.Proposer` behind the same protocol as the VLM client, and the
Evaluator re-ranks each one's list with the same advisory criteria.

- :class:`RandomProposer` (``proposer=random``): a uniformly random valid ranking (seeded). It
  stands for a model that understands nothing; like a model, it is charged one model call per
  reply (``calls=1``), so it decides at the rate a model-backed rung does.
- :class:`HeadingProposer` (``proposer=heading``): no model at all: the documented default order
  (the heading first, then outward; :func:`~get_jax.dout.criteria.default_order`), so the
  Evaluator's advisory criteria alone choose the direction (the language-free ablation). It
  makes no model call (``calls=0``): a cycle costs no model latency.

The upper rung, the oracle with the simulator's ground truth, is ``get_jax.sim.oracle``; the
simulated VLM is :mod:`get_jax.dout.simulated`.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from get_jax.config import config_dict
from get_jax.dout.criteria import default_order, format_propositions
from get_jax.dout.protocol import FeedbackMemory, ProposerObservation, ProposerReply, Task


@dataclasses.dataclass(frozen=True)
class LadderProposerConfig:
    """``configs/proposer/random.yaml`` / ``heading.yaml``."""

    kind: str
    name: str
    seed: int = 0  # random: the ranking stream (a world's episodes draw from one stream)

    @staticmethod
    def from_config(cfg: Mapping[str, Any]) -> LadderProposerConfig:
        return LadderProposerConfig(**config_dict(LadderProposerConfig, cfg, "proposer"))


def _reply(order: list[int] | tuple[int, ...], name: str, t0: float, calls: int) -> ProposerReply:
    return ProposerReply(
        text=format_propositions(order),
        latency_ms=(time.perf_counter() - t0) * 1e3,
        calls=calls,
        finish_reason="stop",
        model=name,
    )


class RandomProposer:
    """A uniformly random permutation of the N segments per decision (module docstring)."""

    def __init__(self, seed: int = 0, name: str = "random"):
        self.name = name
        self.rng = np.random.default_rng(seed)

    def propose(
        self,
        task: Task,
        observation: ProposerObservation,
        memory: FeedbackMemory,
        deadline: float | None = None,
    ) -> ProposerReply:
        del task, memory, deadline
        t0 = time.perf_counter()
        order = self.rng.permutation(observation.num_segments).tolist()
        return _reply(order, self.name, t0, calls=1)


class HeadingProposer:
    """The heading-first default order, no model (module docstring)."""

    def __init__(self, name: str = "heading"):
        self.name = name

    def propose(
        self,
        task: Task,
        observation: ProposerObservation,
        memory: FeedbackMemory,
        deadline: float | None = None,
    ) -> ProposerReply:
        del task, memory, deadline
        t0 = time.perf_counter()
        return _reply(default_order(observation.num_segments), self.name, t0, calls=0)
