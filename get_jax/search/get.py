"""GET (the paper's method): experienced search, reasoning search (DoUT), coverage fallback.

:class:`GetStrategy` chooses GET's goals before the target is identified (the agent handles the
identified target, stuck recovery and motion for every method alike, ``search.agent``):
experienced search first (task map Eq. (1), else labelled regions of a kept octomap Eq. (2)),
then reasoning search (DoUT), with the coverage fallback when the explored fraction passes
``coverage_threshold``, or reasoning stalls: no reachable local target for ``stall_decisions``,
or less than ``stall_min_gain_m2_per_m`` newly mapped area per metre over the last
``stall_window_m`` driven (wandering over mapped ground).
With ``approach_candidates`` an unidentified detection of the target class is driven to first
(``search.candidates``, the baselines' rule), except while a task-map tour runs.
Semantic context (``candidate_context_pattern``, e.g. ``sign_building_{instance_prefix}``): a
detection nearest to another instance's context region (building C's sign, for classroom A-105)
is not approached, and the target's own context region, once mapped, is driven to before the
next DoUT decision (``context_goal``).
"""

from __future__ import annotations

import dataclasses
import fnmatch
from collections.abc import Mapping
from typing import Any

import numpy as np

from get_jax.config import config_dict
from get_jax.memory.store import TaskMapStore
from get_jax.planning.local_target import continuous_movement_distance
from get_jax.search import checked as checked_mod
from get_jax.search.candidates import CandidateApproach, CandidateConfig
from get_jax.search.coverage import CoverageSearch
from get_jax.search.experienced import ExperiencedSearch
from get_jax.search.mapstack import MapStack
from get_jax.search.progress import ExplorationProgress
from get_jax.search.reasoning import ReasoningSearch
from get_jax.search.strategy import (
    APPROACH,
    REASONING,
    Decision,
    SearchTask,
    StepContext,
    StrategyBase,
)


@dataclasses.dataclass(frozen=True)
class GetConfig:
    """``configs/method/get.yaml``."""

    name: str = "get"
    experienced: bool = True
    reasoning: bool = True
    coverage_fallback: bool = True
    coverage_threshold: float = 0.85
    stall_decisions: int = 3
    coverage_min_area_m2: float = 6.0
    coverage_max_regions: int = 12
    coverage_visit_radius_m: float = 4.0
    experienced_visit_radius_m: float = 6.0
    experienced_min_region_cells: int = 4
    experienced_max_regions: int = 12
    fade_radius_m: float = 6.0
    update_task_map: bool = True
    approach_candidates: bool = True  # drive to unidentified detections first (search.candidates)
    commit_distance_m: float = 2.5  # keep the local target until this close (0: decide every cycle)
    recommit_after_interrupt: bool = True  # an approach or recovery drops the committed target
    # Exploration progress of reasoning search, read per metre driven so that 3 m corridors and
    # open campus are judged alike: over the last stall_window_m driven, fewer than
    # stall_min_gain_m2_per_m of newly mapped area (maps.known_area_m2) per metre = stall (the
    # robot wanders over mapped ground) -> the coverage tour covers stall_coverage_legs regions.
    # The same window's revisit share (get_jax.search.progress): at least stall_max_revisit_share
    # of it driven through stall_cell_m path cells first entered more than stall_revisit_after_m
    # of driving earlier = stall too (loops over the same roads, junctions and corridors; a
    # share above 1 switches it off).
    stall_window_m: float = 40.0
    stall_min_gain_m2_per_m: float = 2.0
    stall_cell_m: float = 5.0
    stall_revisit_after_m: float = 30.0
    stall_max_revisit_share: float = 0.7
    stall_coverage_legs: int = 1
    # Semantic context of candidates: a detection of the target class whose nearest context
    # region (the semantic octomap's regions of the classes matching the pattern with
    # "{instance_prefix}" -> "*") names another instance prefix is not approached, e.g. a door
    # nearest to building C's sign when the task is classroom A-105. "" switches this off.
    candidate_context_pattern: str = ""
    candidate_context_min_cells: int = 10  # context regions smaller than this are label noise
    candidate_context_radius_m: float = 60.0  # context regions farther than this are ignored
    # The target's own context region (e.g. building A's sign for classroom A-105), once in the
    # semantic octomap, is driven to before reasoning goes on (the paper's Fig. 5c: "turning
    # around and moving toward Building A"); reached within context_reached_m.
    context_goal: bool = True
    context_goal_min_cells: int = 3
    context_reached_m: float = 12.0
    # The Proposer is shown which objects of the target class were already checked (seen up
    # close, not the target): get_jax.search.checked. A detection within checked_match_m of a
    # checked position is that object.
    mark_checked: bool = True
    mark_searched_m: float = 20.0  # ground within this of the path is shown searched (0: off)
    checked_match_m: float = 2.5
    # A stall first sends the robot to the nearest region of the semantic octomap labelled with
    # the target class (at least unchecked_min_cells cells) that no point of its path came within
    # unchecked_seen_m of and no checked object lies within checked_match_m of: cars seen by the
    # LiDAR far off and not looked at since (Eq. (2)'s labelled regions, inside the episode);
    # reached within unchecked_visit_m. Only when there is none does the coverage leg follow.
    stall_unchecked_goal: bool = True
    unchecked_min_cells: int = 10
    unchecked_seen_m: float = 12.0
    unchecked_visit_m: float = 8.0

    @staticmethod
    def from_config(cfg: Mapping[str, Any]) -> GetConfig:
        cfg = config_dict(GetConfig, cfg, "method")
        return GetConfig(**cfg)


class GetStrategy(StrategyBase):
    """GET's mode logic (module docstring). Modes: experienced, reasoning, coverage."""

    def __init__(
        self,
        config: GetConfig,
        reasoning: ReasoningSearch | None,
        experienced: ExperiencedSearch | None,
        coverage: CoverageSearch,
        store: TaskMapStore | None = None,
        candidates: CandidateApproach | None = None,
    ):
        self.config = config
        self.name = config.name
        self.update_task_map = config.update_task_map
        self.candidates = candidates if config.approach_candidates else None
        self.reasoning = reasoning
        self.experienced = experienced
        self.coverage = coverage
        self.store = store
        self.task: SearchTask | None = None

    def reset(self, task: SearchTask, maps: MapStack) -> None:
        self.task = task
        self.prior_map = maps.n_scans > 0  # the octomap holds earlier episodes
        self.stalls = 0
        self.committed_goal: np.ndarray | None = None
        self.context_reached: list[np.ndarray] = []  # context regions reached or unreachable
        self.context_target: np.ndarray | None = None
        self.path_xy_m = np.zeros((0, 2))  # the robot's path, a point every 2 m
        self.unchecked_goals: list[np.ndarray] = []  # unchecked regions sent to (done or not)
        c = self.config
        self.progress = ExplorationProgress(c.stall_window_m, c.stall_min_gain_m2_per_m,
                                            c.stall_cell_m, c.stall_revisit_after_m,
                                            c.stall_max_revisit_share)  # fmt: skip
        self.experienced_done = not (self.config.experienced and self.experienced is not None)
        if self.experienced is not None:
            self.experienced.reset()
        self.coverage.reset()
        if self.reasoning is not None:
            self.reasoning.reset(task)
        if self.candidates is not None:
            self.candidates.reset(task.target_class)

    def _coverage(self, ctx: StepContext, trigger: str, legs: int | None) -> Decision | None:
        if not self.config.coverage_fallback:
            return None
        if not self.coverage.start(ctx, trigger, legs):
            return None
        return self.coverage.decide(ctx)

    def _context_regions(self, ctx: StepContext) -> list[tuple[bool, np.ndarray]]:
        """(is the target's context, centroid (2,)) of the context regions (cached per scan)."""
        key = ctx.maps.n_scans
        if getattr(self, "_context_key", None) == key:
            return self._context_cache
        pat = self.config.candidate_context_pattern
        prefix = (self.task.instance_name or "").split("-")[0].strip().lower()
        own = pat.replace("{instance_prefix}", prefix).lower()
        glob = pat.replace("{instance_prefix}", "*").lower()
        out: list[tuple[bool, np.ndarray]] = []
        for name in ctx.maps.class_names:
            if not fnmatch.fnmatchcase(name.lower(), glob):
                continue
            for r in ctx.maps.labelled_regions(name, self.config.candidate_context_min_cells):
                out.append((name.lower() == own, np.asarray(r.centroid_xy_m, np.float64)))
        self._context_key, self._context_cache = key, out
        return out

    def _context_goal(self, ctx: StepContext) -> np.ndarray | None:
        """The largest unreached region of the target's own context class (None: none known)."""
        cfg = self.config
        if not (cfg.context_goal and cfg.candidate_context_pattern and self.task.instance_name):
            return None
        prefix = self.task.instance_name.split("-")[0].strip().lower()
        own = cfg.candidate_context_pattern.replace("{instance_prefix}", prefix).lower()
        names = [n for n in ctx.maps.class_names if n.lower() == own]
        if not names:
            return None
        xy = np.asarray(ctx.pose_xy_yaw[:2], np.float64)
        for r in ctx.maps.labelled_regions(names[0], cfg.context_goal_min_cells):
            c = np.asarray(r.centroid_xy_m, np.float64)
            if any(np.hypot(*(c - q)) <= cfg.context_reached_m for q in self.context_reached):
                continue
            if np.hypot(*(c - xy)) <= cfg.context_reached_m:
                self.context_reached.append(c)
                continue
            return c
        return None

    def _context_demoted(self, ctx: StepContext) -> frozenset[int]:
        """Segments whose point at the local-target distance lies in another instance's context
        (``accept_candidate`` false): DoUT's D* lists them last, as blocked segments are. None
        when every segment would be (deep inside another building, the order is kept)."""
        if not self.config.candidate_context_pattern or self.reasoning is None:
            return frozenset()
        seg = getattr(ctx.maps, "segments", None)
        if seg is None:
            return frozenset()
        r = float(continuous_movement_distance(self.reasoning.local_target.params))
        xy = np.asarray(ctx.pose_xy_yaw[:2], np.float64)
        out = set()
        for i, th in enumerate(np.asarray(seg.segment_yaw_rad, np.float64)):
            if not self.accept_candidate(ctx, xy + r * np.array([np.cos(th), np.sin(th)])):
                out.add(i)
        return frozenset() if len(out) == len(seg.segment_yaw_rad) else frozenset(out)

    def accept_candidate(self, ctx: StepContext, xy_m: np.ndarray) -> bool:
        """False when the candidate's nearest context region (``candidate_context_pattern``)
        within ``candidate_context_radius_m`` belongs to another instance prefix."""
        if not self.config.candidate_context_pattern or not self.task.instance_name:
            return True
        best, best_d = True, self.config.candidate_context_radius_m
        for own, c in self._context_regions(ctx):
            d = float(np.hypot(*(c - np.asarray(xy_m)[:2])))
            if d < best_d:
                best, best_d = own, d
        return best

    def suppress_candidates(self, ctx: StepContext) -> bool:
        """While a task-map tour runs the agent does not chase other detections (a semantic-map
        tour does: its regions are such detections)."""
        if self.experienced_done:
            return False
        if not self.experienced.planned:
            self.experienced.plan(ctx, allow_regions=self.prior_map)
        return self.experienced.active and self.experienced.source == "task_map"

    def observe(self, ctx: StepContext) -> None:
        """Every cycle, whatever the mode (the agent calls it): the path for the stall rule and
        the unchecked regions."""
        self.progress.update(ctx.pose_xy_yaw[:2])
        xy = np.asarray(ctx.pose_xy_yaw[:2], np.float64)
        if len(self.path_xy_m) == 0 or np.hypot(*(self.path_xy_m[-1] - xy)) >= 2.0:
            self.path_xy_m = np.concatenate([self.path_xy_m, xy[None]], 0)
        if self.reasoning is not None:
            self.reasoning.observe(ctx)
        if self.candidates is not None:
            self.candidates.observe(ctx)

    def _unchecked_goal(self, ctx: StepContext) -> np.ndarray | None:
        """The nearest unchecked region of the target class (``stall_unchecked_goal``), or None."""
        c = self.config
        xy = np.asarray(ctx.pose_xy_yaw[:2], np.float64)
        best, best_d = None, np.inf
        for r in ctx.maps.labelled_regions(self.task.target_class, c.unchecked_min_cells):
            p = np.asarray(r.centroid_xy_m, np.float64)
            d = float(np.hypot(*(p - xy)))
            if d >= best_d or d <= c.unchecked_seen_m:
                continue
            if checked_mod.is_checked(p, self.path_xy_m, c.unchecked_seen_m):
                continue  # looked at from the path
            if checked_mod.is_checked(p, ctx.checked_xy_m, c.checked_match_m):
                continue
            if checked_mod.is_checked(p, np.reshape(self.unchecked_goals, (-1, 2)),
                                      c.unchecked_visit_m):  # fmt: skip
                continue  # sent there already
            if not self.accept_candidate(ctx, p):
                continue  # another instance's context (a door of another building)
            best, best_d = p, d
        return best

    def decide(self, ctx: StepContext) -> Decision:
        if self.candidates is not None and not self.suppress_candidates(ctx):
            d = self.candidates.decision(ctx, lambda p: self.accept_candidate(ctx, p))
            if d is not None:
                self.on_interrupted(APPROACH)
                return d
        d = self._decide(ctx)
        if d.mode != REASONING:
            # the committed local target holds only while reasoning drives: after a tour or
            # coverage leg (a stall's too, whose reasoning target was not taken) the next
            # reasoning cycle decides afresh instead of driving back to where it was chosen
            self.committed_goal = None
        return d

    def _decide(self, ctx: StepContext) -> Decision:
        cfg = self.config
        if not self.experienced_done:
            exp = self.experienced
            if not exp.planned:
                exp.plan(ctx, allow_regions=self.prior_map)
            d = exp.decide(ctx)
            if d is not None:
                return d
            self.experienced_done = True
        if self.coverage.active:
            d = self.coverage.decide(ctx)
            if d is not None:
                return d
        if self.config.coverage_fallback and self.reasoning is not None:
            frac = ctx.maps.explored_fraction()
            if frac >= self.config.coverage_threshold:
                d = self._coverage(ctx, "explored_fraction", None)
                if d is not None:
                    d.record["explored_fraction"] = frac
                    return d
        if self.reasoning is None:
            d = self._coverage(ctx, "coverage_only", None)
            return d if d is not None else Decision(mode="coverage")
        cg = self._context_goal(ctx)
        self.context_target = cg
        if cg is not None:
            self.committed_goal = None  # decide afresh once the context region is reached
            return Decision(mode=REASONING, goal_xy_m=cg.copy(), final_goal=True,
                            record={"context_goal": cg.tolist()})  # fmt: skip
        g = self.committed_goal
        if g is not None and self.config.commit_distance_m > 0 and not ctx.blocked_segments:
            if np.hypot(*(g - ctx.pose_xy_yaw[:2])) > self.config.commit_distance_m:
                return Decision(mode=REASONING, goal_xy_m=g.copy(), record={"committed": True})
        demoted = self._context_demoted(ctx)
        d = self.reasoning.decide(
            dataclasses.replace(ctx, blocked_segments=ctx.blocked_segments | demoted)
            if demoted
            else ctx
        )
        if demoted:
            d.record["context_demoted"] = sorted(demoted)
        self.committed_goal = None if d.goal_xy_m is None else np.asarray(d.goal_xy_m).copy()
        self.stalls = 0 if d.goal_xy_m is not None else self.stalls + 1
        self.progress.record(ctx.maps.known_area_m2())
        wandering, measured = self.progress.wandering()
        d.record.update(measured)
        if self.stalls >= cfg.stall_decisions or wandering:
            trigger = "stall:no_local_target" if self.stalls else "stall:no_progress"
            goal = self._unchecked_goal(ctx) if cfg.stall_unchecked_goal else None
            if goal is not None and cfg.coverage_fallback:
                self.unchecked_goals.append(goal)
                why = f"{trigger}:unchecked_{self.task.target_class}"
                self.coverage.start_points(goal[None], why, cfg.unchecked_visit_m)
                c = self.coverage.decide(ctx)
            else:
                c = self._coverage(ctx, trigger, cfg.stall_coverage_legs)
            self.stalls = 0
            self.progress.reset_window()
            if c is not None:
                c.llm, c.calls, c.retries = d.llm, d.calls, d.retries
                c.prompt_tokens, c.completion_tokens = d.prompt_tokens, d.completion_tokens
                c.record["reasoning"] = d.record
                return c
        return d

    def summary(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "coverage": {"tours": self.coverage.n_tours, "regions_covered": self.coverage.n_covered}
        }
        if self.experienced is not None and self.experienced.source is not None:
            out["experienced"] = self.experienced.summary()
        return out

    def decision_sequence(self, class_names: tuple[str, ...], source: str) -> Any:
        return None if self.reasoning is None else self.reasoning.sequence(class_names, source)

    def on_interrupted(self, mode: str) -> None:
        """The agent drove this cycle for its own reason (``mode``: approach, recovery): the
        committed local target was chosen from a pose left behind (an approach takes the robot
        tens of metres away), so the next reasoning cycle decides afresh instead of driving back
        to it (``recommit_after_interrupt``)."""
        if self.candidates is not None:
            self.candidates.on_interrupted(mode)
        if self.config.recommit_after_interrupt:
            self.committed_goal = None

    def on_unreachable(self, mode: str) -> None:
        """The motion planner found no path to this mode's goal: skip that target."""
        if self.candidates is not None:
            self.candidates.on_unreachable(mode)
        self.committed_goal = None
        if mode == REASONING and self.context_target is not None:
            self.context_reached.append(self.context_target)  # unreachable: give it up
            self.context_target = None
        if mode == "experienced" and self.experienced is not None:
            self.experienced.skip_current()
        elif mode == "coverage":
            self.coverage.skip_current()


def build_get(
    cfg: Mapping[str, Any],
    store: TaskMapStore | None,
    candidates: CandidateConfig,
    proposer: Any = None,
    identify_range_m: float | None = None,
) -> GetStrategy:
    """GET from the composed root config (``method``, ``proposer``, ``evaluator``, ``planner``,
    ``perception``, ``tsp`` nodes). ``proposer`` (default: built from ``cfg['proposer']``) is
    used only with ``method.reasoning``; ``identify_range_m`` (the detector's) caps the
    searched-ground radius ``mark_searched_m``: ground farther than a target can be identified
    at is not searched."""
    from get_jax.dout.evaluator import Evaluator
    from get_jax.dout.factory import make_proposer
    from get_jax.dout.loop import LoopConfig
    from get_jax.perception.panorama import config_from_dict
    from get_jax.planning.local_target import LocalTargetPlanner
    from get_jax.planning.tsp import TSPConfig

    gcfg = GetConfig.from_config(cfg["method"])
    if identify_range_m is not None:
        gcfg = dataclasses.replace(
            gcfg, mark_searched_m=min(gcfg.mark_searched_m, float(identify_range_m))
        )
    tsp = TSPConfig(**dict(cfg.get("tsp") or {}))
    reasoning = None
    if gcfg.reasoning:
        pcfg = dict(cfg["proposer"])
        proposer = proposer if proposer is not None else make_proposer(pcfg)
        perception = config_from_dict(cfg["perception"])
        reasoning = ReasoningSearch(
            proposer,
            Evaluator.from_config(dict(cfg["evaluator"])),
            LocalTargetPlanner.from_config(cfg["planner"]["local_target"]),
            LoopConfig.from_config(pcfg),
            send_image=pcfg.get("kind") == "openai",
            render_cfg=perception.render,
            mark_checked=gcfg.mark_checked,
            checked_match_m=gcfg.checked_match_m,
            mark_searched_m=gcfg.mark_searched_m,
            searched_max_range_m=perception.params.max_range_m,
        )
    experienced = ExperiencedSearch(
        store, tsp, gcfg.experienced_visit_radius_m, gcfg.fade_radius_m,
        gcfg.experienced_min_region_cells, gcfg.experienced_max_regions,
    )  # fmt: skip
    coverage = CoverageSearch(
        tsp, gcfg.coverage_visit_radius_m, gcfg.coverage_min_area_m2, gcfg.coverage_max_regions
    )
    return GetStrategy(gcfg, reasoning, experienced, coverage, store, CandidateApproach(candidates))
