"""Builds a :class:`~get_jax.search.agent.SearchAgent` from a composed config, without the
simulator: the simulated episodes (``get_jax.sim.runner``) and the robot runtime
(``get_jax.runtime``) share it.

The config is the main job's (``configs/config.yaml`` composed, or the plain dict a bundle
stores): groups ``method``, ``proposer``, ``evaluator``, ``planner``, ``perception``, ``tsp``,
``search`` and whatever :class:`~get_jax.search.mapstack.MapStack` reads.

Methods are registered in :data:`METHODS` by their ``method.name``: GET
(:func:`get_jax.search.get.build_get`) and the baselines (``get_jax.search.baselines``), each a
builder ``(cfg, store, candidates, proposer, identify_range_m, kernels) -> Strategy``
(``kernels``: replacements of its kernels, e.g. a bundle's ``select_local_target``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from get_jax.dout.factory import make_proposer
from get_jax.memory.store import TaskMapStore
from get_jax.search import baselines
from get_jax.search.agent import AgentConfig, SearchAgent
from get_jax.search.candidates import CandidateConfig
from get_jax.search.get import build_get
from get_jax.search.mapstack import MapStack
from get_jax.search.motion import MotionConfig, MotionPlanner
from get_jax.search.strategy import Strategy

Builder = Callable[..., Strategy]


def _baseline(name: str) -> Builder:
    def build(cfg, store, candidates, proposer=None, identify_range_m=None, kernels=None):
        del store, proposer, identify_range_m, kernels  # no task map, no model, no local target
        return baselines.build_baseline(dict(cfg["method"]), cfg, candidates)

    return build


METHODS: dict[str, Builder] = {
    "get": build_get,
    **{name: _baseline(name) for name in baselines.BASELINES},
}


def method_name(cfg: Mapping[str, Any]) -> str:
    """The configured method's name; ``ValueError`` naming the known ones if it is unknown."""
    name = dict(cfg["method"]).get("name", "get")
    if name not in METHODS:
        raise ValueError(f"unknown method {name!r}; expected one of {sorted(METHODS)}")
    return name


def uses_proposer(cfg: Mapping[str, Any]) -> bool:
    """Whether the configured method calls the Proposer (GET with reasoning search)."""
    method = dict(cfg["method"])
    return method_name(cfg) == "get" and bool(method.get("reasoning", True))


def make_proposer_checked(cfg: Mapping[str, Any]):
    """The configured proposer, built at start-up so a missing API key fails before any
    episode (``ProposerConfigError`` with the variable's name)."""
    return make_proposer(dict(cfg["proposer"]))


def candidate_config(cfg: Mapping[str, Any], identify_range_m: float | None) -> CandidateConfig:
    """``search.candidates``, its visit radius capped at 0.75 x the detector's identification
    range: a candidate counts as visited only well inside the range its identity is read at."""
    c = CandidateConfig.from_config((cfg.get("search") or {}).get("candidates"))
    if identify_range_m is None:
        return c
    return dataclasses.replace(
        c, visit_radius_m=min(c.visit_radius_m, 0.75 * float(identify_range_m))
    )


def make_strategy(
    cfg: Mapping[str, Any],
    store: TaskMapStore | None,
    proposer: Any = None,
    identify_range_m: float | None = None,
    kernels: Mapping[str, Callable] | None = None,
) -> Strategy:
    """The ``method`` config's strategy from :data:`METHODS` (``kernels``: see
    :func:`make_agent`)."""
    build = METHODS[method_name(cfg)]
    c = candidate_config(cfg, identify_range_m)
    return build(cfg, store, c, proposer, identify_range_m, kernels=kernels)


def make_agent(
    cfg: Mapping[str, Any],
    class_names: Sequence[str],
    origin_xy_m: Any,
    size_m: Any,
    store: TaskMapStore | None,
    proposer: Any = None,
    seed: int = 0,
    identify_range_m: float | None = None,
    success_radius_m: float | None = None,
    kernels: Mapping[str, Callable] | None = None,
) -> SearchAgent:
    """A :class:`SearchAgent` whose maps cover the rectangle ``origin_xy_m`` (2,) + ``size_m``
    (2,) in world metres.

    ``identify_range_m`` is the detector's identification range as the robot knows it: a
    detection counts as checked (``search.agent.checked_range_m``, capped at 0.8 x the range),
    and a candidate as visited, only well inside it (door signs are read at 4 m, vehicles at
    8 m). ``success_radius_m`` overrides ``search.agent``'s.

    ``kernels`` (e.g. a bundle's ``Bundle.kernels``) replaces the per-cycle kernels: the map
    stack's (``MapStack``), the trajectory refinement ``refine`` (the motion planner's), the
    local target ``select_local_target`` (GET's reasoning search) and the task map's GMM
    kernels (``memory.store.KERNEL_NAMES``: ``store`` runs them from then on); an absent key
    keeps the in-process kernel."""
    origin = np.asarray(origin_xy_m, np.float64)
    size = np.asarray(size_m, np.float64)
    maps = MapStack(cfg, tuple(class_names), origin, size, seed=seed, kernels=kernels)
    scfg = cfg.get("search") or {}
    motion = MotionPlanner(
        MotionConfig.from_config(scfg.get("motion")), cfg["planner"], maps, kernels=kernels
    )
    if store is not None and kernels is not None:
        store.use_kernels(kernels)
    strategy = make_strategy(cfg, store, proposer, identify_range_m, kernels=kernels)
    acfg = AgentConfig.from_config(scfg.get("agent"))
    if success_radius_m is not None:
        acfg = dataclasses.replace(acfg, success_radius_m=float(success_radius_m))
    if identify_range_m is not None:
        acfg = dataclasses.replace(
            acfg, checked_range_m=min(acfg.checked_range_m, 0.8 * float(identify_range_m))
        )
    return SearchAgent(maps, motion, strategy, acfg, store)
