"""GET (the paper's method): experienced search, reasoning search (DoUT), coverage fallback.

:class:`GetStrategy` chooses GET's goals before the target is identified (the agent handles the
identified target, stuck recovery and motion for every method alike, ``search.agent``). Every
goal comes from one of the paper's three modes:

1. **experienced** (``method.experienced``): a tour over the task map's components of this
   target, Eq. (1), else over the regions of a kept semantic octomap labelled with the target
   class, Eq. (2) (:mod:`~get_jax.search.experienced`); after it, reasoning search;
2. **reasoning** (``method.reasoning``): one DoUT decision per cycle, the Proposer's ranking
   re-ranked by the Evaluator, then the local-target rules (:mod:`~get_jax.search.reasoning`);
3. **coverage** (``method.coverage``): a tour over the roadmap's unexplored regions
   (:mod:`~get_jax.search.coverage`) once the explored fraction passes ``threshold`` (the
   paper's trigger), or when no direction has a reachable local target for ``stall_decisions``
   decisions in a row (one leg, then reasoning again),

GET's one addition beyond the paper (``method.additions``; what it measured is in
``docs/experiments.md``, "GET's additions") changes the Proposer's input, not the modes:

- ``mark_checked``: the Proposer is shown the objects of the target class already checked
  (:mod:`~get_jax.search.checked`).

Each decision's record names where its goal came from (``goal_source``): ``dout``,
``experienced`` or ``coverage:<trigger>``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import Any

from get_jax.config import config_dict
from get_jax.memory.store import TaskMapStore
from get_jax.search.candidates import CandidateConfig
from get_jax.search.coverage import CoverageSearch
from get_jax.search.experienced import ExperiencedSearch
from get_jax.search.mapstack import MapStack
from get_jax.search.reasoning import ReasoningSearch
from get_jax.search.strategy import (
    COVERAGE,
    EXPERIENCED,
    Decision,
    SearchTask,
    StepContext,
    StrategyBase,
)


def _section(cls: type, cfg: Mapping[str, Any] | None, where: str) -> Any:
    kw = config_dict(cls, cfg, where)
    return cls(**kw)


@dataclasses.dataclass(frozen=True)
class ExperiencedConfig:
    """``method.experienced``: the tour over earlier finds (paper "Experienced Search")."""

    enabled: bool = True
    visit_radius_m: float = 6.0  # a tour target counts as searched when the robot is this close
    fade_radius_m: float = 6.0  # task-map components within this of a searched, empty target fade
    min_region_cells: int = 4  # Eq. (2): smaller labelled regions are not toured
    max_regions: int = 12  # Eq. (2) tours the largest regions only


@dataclasses.dataclass(frozen=True)
class CoverageConfig:
    """``method.coverage``: the coverage fallback (paper "Limitations")."""

    enabled: bool = True
    threshold: float = 0.85  # explored fraction that switches to the coverage tour
    stall_decisions: int = 3  # decisions in a row without a reachable local target = one leg
    min_area_m2: float = 6.0  # unexplored regions smaller than this are not toured
    max_regions: int = 12
    visit_radius_m: float = 4.0  # a region counts as covered when the robot is this close


@dataclasses.dataclass(frozen=True)
class AdditionsConfig:
    """``method.additions``: behaviours beyond the paper, each one switch (module docstring)."""

    mark_checked: bool = True


@dataclasses.dataclass(frozen=True)
class GetConfig:
    """``configs/method/get.yaml``."""

    name: str = "get"
    reasoning: bool = True  # DoUT decisions (false: coverage only)
    update_task_map: bool = True  # after a success, record the target in the task map
    experienced: ExperiencedConfig = ExperiencedConfig()
    coverage: CoverageConfig = CoverageConfig()
    additions: AdditionsConfig = AdditionsConfig()

    @staticmethod
    def from_config(cfg: Mapping[str, Any]) -> GetConfig:
        kw = config_dict(GetConfig, cfg, "method")
        for key, cls in (("experienced", ExperiencedConfig), ("coverage", CoverageConfig),
                         ("additions", AdditionsConfig)):  # fmt: skip
            if key in kw and not isinstance(kw[key], cls):
                kw[key] = _section(cls, kw[key], f"method.{key}")
        return GetConfig(**kw)


CHECKED_MATCH_M = 2.5  # mark_checked: a detection this close to a checked position is that object


class GetStrategy(StrategyBase):
    """GET's mode logic (module docstring)."""

    def __init__(
        self,
        config: GetConfig,
        reasoning: ReasoningSearch | None,
        experienced: ExperiencedSearch | None,
        coverage: CoverageSearch,
        store: TaskMapStore | None = None,
    ):
        self.config = config
        self.name = config.name
        self.update_task_map = config.update_task_map
        self.reasoning = reasoning
        self.experienced = experienced
        self.coverage = coverage
        self.store = store
        self.task: SearchTask | None = None

    def reset(self, task: SearchTask, maps: MapStack) -> None:
        self.task = task
        self.prior_map = maps.n_scans > 0  # the octomap holds earlier episodes
        self.stalls = 0
        self.experienced_done = not (
            self.config.experienced.enabled and self.experienced is not None
        )
        if self.experienced is not None:
            self.experienced.reset()
        self.coverage.reset()
        if self.reasoning is not None:
            self.reasoning.reset(task)

    # ------------------------------------------------------------------ hooks
    def on_unreachable(self, mode: str) -> None:
        """The motion planner found no path to this mode's goal: skip that target."""
        if mode == EXPERIENCED and self.experienced is not None:
            self.experienced.skip_current()
        elif mode == COVERAGE:
            self.coverage.skip_current()

    def summary(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "coverage": {"tours": self.coverage.n_tours, "regions_covered": self.coverage.n_covered}
        }
        if self.experienced is not None and self.experienced.source is not None:
            out["experienced"] = self.experienced.summary()
        return out

    def decision_sequence(self, class_names: tuple[str, ...], source: str) -> Any:
        return None if self.reasoning is None else self.reasoning.sequence(class_names, source)

    # ------------------------------------------------------------------ the decision
    def _coverage(self, ctx: StepContext, trigger: str, legs: int | None) -> Decision | None:
        if not self.config.coverage.enabled or not self.coverage.start(ctx, trigger, legs):
            return None
        return _sourced(self.coverage.decide(ctx), f"coverage:{trigger}")

    def decide(self, ctx: StepContext) -> Decision:
        cfg = self.config
        if not self.experienced_done:
            exp = self.experienced
            if not exp.planned:
                exp.plan(ctx, allow_regions=self.prior_map)
            d = exp.decide(ctx)
            if d is not None:
                return _sourced(d, "experienced")
            self.experienced_done = True
        if self.coverage.active:
            d = self.coverage.decide(ctx)
            if d is not None:
                return _sourced(d, f"coverage:{self.coverage.trigger}")
        if self.reasoning is None:
            d = self._coverage(ctx, "coverage_only", None)
            return d if d is not None else Decision(mode=COVERAGE)
        frac = ctx.maps.explored_fraction()
        if cfg.coverage.enabled and frac >= cfg.coverage.threshold:
            d = self._coverage(ctx, "explored_fraction", None)
            if d is not None:
                d.record["explored_fraction"] = frac
                return d
        d = _sourced(self.reasoning.decide(ctx), "dout")
        self.stalls = 0 if d.goal_xy_m is not None else self.stalls + 1
        if self.stalls >= cfg.coverage.stall_decisions:
            self.stalls = 0
            c = self._coverage(ctx, "stall:no_local_target", 1)
            if c is not None:
                c.llm, c.calls, c.retries = d.llm, d.calls, d.retries
                c.prompt_tokens, c.completion_tokens = d.prompt_tokens, d.completion_tokens
                c.proposer_latency_ms = d.proposer_latency_ms
                c.record["reasoning"] = d.record
                return c
        return d


def _sourced(d: Decision | None, source: str) -> Decision | None:
    """``d`` with its goal's source recorded (``goal_source``)."""
    if d is not None:
        d.record["goal_source"] = source
    return d


def vlm_render_config(proposer: Any, default: Any) -> Any:
    """The image a real-model proposer is sent: its profile's ``image:`` settings (size, format,
    quality; ``configs/proposer/<name>.yaml``) as a ``perception.panorama.RenderConfig``; other
    proposers (no ``config.image``) keep ``default`` (``perception.render``)."""
    from get_jax.perception.panorama import RenderConfig

    image = getattr(getattr(proposer, "config", None), "image", None)
    if image is None:
        return default
    return RenderConfig(out_width_px=int(image.width), out_height_px=int(image.height),
                        fmt=str(image.format), quality=int(image.quality))  # fmt: skip


def build_get(
    cfg: Mapping[str, Any],
    store: TaskMapStore | None,
    candidates: CandidateConfig,
    proposer: Any = None,
    identify_range_m: float | None = None,
    kernels: Mapping[str, Callable] | None = None,
) -> GetStrategy:
    """GET from the composed root config (``method``, ``proposer``, ``evaluator``, ``planner``,
    ``perception``, ``tsp`` nodes). ``proposer`` (default: built from ``cfg['proposer']``) is
    used only with ``method.reasoning``; ``candidates`` and ``identify_range_m`` are part of the
    builders' signature (``search.factory``: the baselines' candidate rule), GET uses neither.
    ``kernels["select_local_target"]`` (e.g. a bundle's) replaces the in-process local-target
    selection."""
    from get_jax.dout.evaluator import Evaluator
    from get_jax.dout.factory import make_proposer
    from get_jax.dout.loop import LoopConfig
    from get_jax.perception.panorama import config_from_dict
    from get_jax.planning.local_target import LocalTargetPlanner
    from get_jax.planning.tsp import TSPConfig

    gcfg = GetConfig.from_config(cfg["method"])
    del candidates, identify_range_m
    add = gcfg.additions
    tsp = TSPConfig(**dict(cfg.get("tsp") or {}))
    reasoning = None
    if gcfg.reasoning:
        pcfg = dict(cfg["proposer"])
        proposer = proposer if proposer is not None else make_proposer(pcfg)
        perception = config_from_dict(cfg["perception"])
        render = vlm_render_config(proposer, perception.render)
        reasoning = ReasoningSearch(
            proposer,
            Evaluator.from_config(dict(cfg["evaluator"])),
            LocalTargetPlanner.from_config(
                cfg["planner"]["local_target"], (kernels or {}).get("select_local_target")
            ),
            LoopConfig.from_config(pcfg),
            send_image=pcfg.get("kind") == "openai" or render is not perception.render,
            render_cfg=render,
            mark_checked=add.mark_checked,
            checked_match_m=CHECKED_MATCH_M,
        )
    e, c = gcfg.experienced, gcfg.coverage
    experienced = ExperiencedSearch(store, tsp, e.visit_radius_m, e.fade_radius_m,
                                    e.min_region_cells, e.max_regions)  # fmt: skip
    coverage = CoverageSearch(tsp, c.visit_radius_m, c.min_area_m2, c.max_regions)
    return GetStrategy(gcfg, reasoning, experienced, coverage, store)
