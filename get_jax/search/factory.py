"""Builds a :class:`~get_jax.search.agent.SearchAgent` from a composed config, without the
simulator: the runner (simulated episodes) and the robot runtime (``get_jax.runtime``) share it.

The config is the main job's (``configs/config.yaml`` composed, or the plain dict a bundle
stores): groups ``method``, ``proposer``, ``evaluator``, ``planner``, ``perception``, ``tsp``,
``search`` and whatever :class:`~get_jax.search.mapstack.MapStack` reads.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from get_jax.dout.evaluator import Evaluator
from get_jax.dout.factory import make_proposer
from get_jax.dout.loop import LoopConfig
from get_jax.memory.store import TaskMapStore
from get_jax.planning.local_target import LocalTargetPlanner
from get_jax.planning.tsp import TSPConfig
from get_jax.search.agent import AgentConfig, GetConfig, GetStrategy, SearchAgent
from get_jax.search.coverage import CoverageSearch
from get_jax.search.experienced import ExperiencedSearch
from get_jax.search.mapstack import MapStack
from get_jax.search.motion import MotionConfig, MotionPlanner
from get_jax.search.reasoning import ReasoningSearch
from get_jax.search.strategy import Strategy


def make_proposer_checked(cfg: Mapping[str, Any]):
    """The configured proposer, built at start-up so a missing API key fails before any
    episode (``ProposerConfigError`` with the variable's name)."""
    return make_proposer(dict(cfg["proposer"]))


def make_strategy(
    cfg: Mapping[str, Any],
    maps: MapStack,
    store: TaskMapStore | None,
    proposer: Any = None,
    identify_range_m: float | None = None,
) -> Strategy:
    """The ``method`` config's strategy: ``get`` here, anything else from
    ``get_jax.search.baselines.make_baseline(name, cfg, maps, store)``. ``identify_range_m``
    (the detector's) caps GET's searched-ground radius ``mark_searched_m``: ground farther
    than a target can be identified at is not searched."""
    method = dict(cfg["method"])
    name = method.get("name", "get")
    tsp = TSPConfig(**dict(cfg.get("tsp") or {}))
    if name != "get":
        from get_jax.search import baselines

        factory = getattr(baselines, "make_baseline", None)
        if factory is None:
            raise ValueError(
                f"unknown method {name!r}: get_jax.search.baselines has no baselines yet"
            )
        return factory(name, cfg, maps, store)
    gcfg = GetConfig.from_config(method)
    if identify_range_m is not None:
        gcfg = dataclasses.replace(
            gcfg, mark_searched_m=min(gcfg.mark_searched_m, float(identify_range_m))
        )
    reasoning = None
    if gcfg.reasoning:
        proposer = proposer if proposer is not None else make_proposer_checked(cfg)
        pcfg = dict(cfg["proposer"])
        send_image = pcfg.get("kind") == "openai"
        from get_jax.perception.panorama import config_from_dict

        perception = config_from_dict(cfg["perception"])
        reasoning = ReasoningSearch(
            proposer,
            Evaluator.from_config(dict(cfg["evaluator"])),
            LocalTargetPlanner.from_config(cfg["planner"]["local_target"]),
            LoopConfig.from_config(pcfg),
            send_image=send_image,
            render_cfg=perception.render,
            mark_checked=gcfg.mark_checked,
            checked_match_m=gcfg.checked_match_m,
            mark_searched_m=gcfg.mark_searched_m,
            mark_moving_m=gcfg.mark_moving_m,
            searched_max_range_m=perception.params.max_range_m,
            revisit_searched_after_m=gcfg.revisit_searched_after_m,
            revisit_max_range_m=gcfg.revisit_max_range_m,
        )
    experienced = ExperiencedSearch(
        store, tsp, gcfg.experienced_visit_radius_m, gcfg.fade_radius_m,
        gcfg.experienced_min_region_cells, gcfg.experienced_max_regions,
    )  # fmt: skip
    coverage = CoverageSearch(
        tsp, gcfg.coverage_visit_radius_m, gcfg.coverage_min_area_m2, gcfg.coverage_max_regions
    )
    return GetStrategy(gcfg, reasoning, experienced, coverage, store)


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
    detection counts as checked, and a candidate as visited, only well inside it (door signs are
    read at 4 m, vehicles at 8 m). ``success_radius_m`` overrides ``search.agent``'s.
    ``kernels`` replaces the map stack's per-cycle kernels (``MapStack``; e.g. a bundle's)."""
    origin = np.asarray(origin_xy_m, np.float64)
    size = np.asarray(size_m, np.float64)
    maps = MapStack(cfg, tuple(class_names), origin, size, seed=seed, kernels=kernels)
    scfg = cfg.get("search") or {}
    motion = MotionPlanner(MotionConfig.from_config(scfg.get("motion")), cfg["planner"], maps)
    strategy = make_strategy(cfg, maps, store, proposer, identify_range_m)
    acfg = AgentConfig.from_config(scfg.get("agent"))
    if success_radius_m is not None:
        acfg = dataclasses.replace(acfg, success_radius_m=float(success_radius_m))
    if identify_range_m is not None:
        ident = float(identify_range_m)
        acfg = dataclasses.replace(
            acfg,
            candidate_checked_range_m=min(acfg.candidate_checked_range_m, 0.8 * ident),
            candidate_visit_radius_m=min(acfg.candidate_visit_radius_m, 0.75 * ident),
        )
    update = bool(dict(cfg["method"]).get("update_task_map", True))
    return SearchAgent(maps, motion, strategy, acfg, store, update_task_map=update)
