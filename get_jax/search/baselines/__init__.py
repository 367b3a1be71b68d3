"""Baseline search strategies on the agent's shared maps, planner, simulator and metrics.

Re-implementations of the strategy families GET is compared with (DESIGN §4.8), named after
what they do; each module's docstring says what it follows and how it differs:

- ``frontier_nearest`` (:class:`FrontierNearest`): the nearest frontier cluster (Yamauchi);
- ``frontier_tsp`` (:class:`FrontierTsp`): a TSP tour over frontier viewpoints (after FAEL);
- ``hierarchical_coverage`` (:class:`HierarchicalCoverage`): a local detailed tour joined to a
  global coarse subspace tour (after TARE);
- ``semantic_frontier`` (:class:`SemanticFrontier`): frontier utility weighted by observed
  target-related semantics (after Sem).

``build_baseline(method_cfg, cfg)`` makes one from its ``configs/method/<name>.yaml`` node (the
composed root config supplies ``tsp`` and ``search.candidates``); ``get_jax.search.factory``
registers them beside GET. They never import ``get_jax.sim``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from get_jax.planning.tsp import TSPConfig
from get_jax.search.baselines.common import FrontierStrategy, FrontierStrategyConfig, lazy_best
from get_jax.search.baselines.frontier_nearest import FrontierNearest, FrontierNearestConfig
from get_jax.search.baselines.frontier_tsp import FrontierTsp, FrontierTspConfig
from get_jax.search.baselines.frontiers import FrontierConfig, Frontiers, extract_frontiers
from get_jax.search.baselines.hierarchical_coverage import (
    HierarchicalCoverage,
    HierarchicalCoverageConfig,
)
from get_jax.search.baselines.semantic_frontier import SemanticFrontier, SemanticFrontierConfig
from get_jax.search.candidates import CandidateConfig

BASELINES: dict[str, type[FrontierStrategy]] = {
    "frontier_nearest": FrontierNearest,
    "frontier_tsp": FrontierTsp,
    "hierarchical_coverage": HierarchicalCoverage,
    "semantic_frontier": SemanticFrontier,
}


def build_baseline(
    method_cfg: Mapping[str, Any],
    cfg: Mapping[str, Any] | None = None,
    candidates: CandidateConfig | None = None,
) -> FrontierStrategy:
    """The baseline named by ``method_cfg["name"]`` (a ``configs/method/*.yaml`` node).

    ``cfg`` is the composed root config; its ``tsp`` node (``TSPConfig`` fields) configures the
    tour solvers, ``candidates`` (default: its ``search.candidates`` node) the candidate rule.
    Raises ``ValueError`` for an unknown name or unknown keys.
    """
    m = dict(method_cfg)
    name = m.get("name")
    if name not in BASELINES:
        raise ValueError(f"unknown baseline {name!r}; expected one of {sorted(BASELINES)}")
    cls = BASELINES[name]
    cfg = cfg or {}
    tsp = TSPConfig(**dict(cfg.get("tsp") or {}))
    if candidates is None:
        candidates = CandidateConfig.from_config((cfg.get("search") or {}).get("candidates"))
    return cls(cls.config_class.from_config(m), tsp, candidates)


__all__ = [
    "BASELINES",
    "FrontierConfig",
    "FrontierNearest",
    "FrontierNearestConfig",
    "FrontierStrategy",
    "FrontierStrategyConfig",
    "FrontierTsp",
    "FrontierTspConfig",
    "Frontiers",
    "HierarchicalCoverage",
    "HierarchicalCoverageConfig",
    "SemanticFrontier",
    "SemanticFrontierConfig",
    "build_baseline",
    "extract_frontiers",
    "lazy_best",
]
