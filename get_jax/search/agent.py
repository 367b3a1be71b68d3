"""The search agent: ``act(observation) -> Command`` over a pluggable :class:`Strategy`.

:class:`SearchAgent` runs one decision cycle per observation (DESIGN §3):

1. the map stack integrates the observation (perception, octomap, roadmap, ESDF);
2. blocked / stuck checks (``motion.StuckMonitor``): a blocked robot rebuilds the ESDF and
   replans; a stuck one backs off (mode ``recovery``) and the strategy avoids that direction;
   ``stuck_repeats`` recoveries at one place are a loop: the goal is given up, or the
   identified target is approached from another side;
3. the target: once the detector identifies the task's instance the agent plans to it (mode
   ``approach``) and holds still inside ``success_radius_m``; with
   ``approach_candidates`` an unidentified detection of the target class within
   ``candidate_max_range_m`` is driven to first, so the detector can identify it (every method
   shares this, so the comparison stays fair);
4. otherwise the strategy decides (a goal or a command and its mode);
5. the shared motion planner turns the goal into a refined trajectory command.

:class:`GetStrategy` is GET: experienced search first (task map Eq. (1), else labelled regions
of a kept octomap Eq. (2)), then reasoning search (DoUT), with the coverage fallback when the
explored fraction passes ``coverage_threshold``, or reasoning stalls: no reachable local target
for ``stall_decisions``, or less than ``stall_min_gain_m2_per_m`` newly mapped area per metre
over the last ``stall_window_m`` driven (wandering over mapped ground).
Semantic context (``candidate_context_pattern``, e.g. ``sign_building_{instance_prefix}``): a
detection nearest to another instance's context region (building C's sign, for classroom A-105)
is not approached, and the target's own context region, once mapped, is driven to before the
next DoUT decision (``context_goal``).

Per-decision records (``SearchAgent.records``) are plain JSON-serialisable dicts.
"""

from __future__ import annotations

import dataclasses
import fnmatch
import math
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from get_jax.config import config_dict
from get_jax.memory.store import TaskMapStore
from get_jax.planning.local_target import continuous_movement_distance
from get_jax.search import checked as checked_mod
from get_jax.search.coverage import CoverageSearch
from get_jax.search.experienced import ExperiencedSearch
from get_jax.search.mapstack import MapStack
from get_jax.search.motion import MotionPlanner, StuckMonitor, reference_at
from get_jax.search.progress import ExplorationProgress
from get_jax.search.reasoning import ReasoningSearch
from get_jax.search.strategy import (
    APPROACH,
    REASONING,
    RECOVERY,
    Decision,
    SearchTask,
    StepContext,
    Strategy,
)
from get_jax.types import Command, Observation


@dataclasses.dataclass(frozen=True)
class AgentConfig:
    """``configs/search/*.yaml`` node ``agent``."""

    approach_on_identified: bool = True  # plan to the target once identified
    approach_candidates: bool = True  # drive to unidentified detections of the target class
    candidate_max_range_m: float = 80.0  # candidates farther than this are ignored
    candidate_visit_radius_m: float = 5.0  # a candidate this close to a visited point is done
    candidate_checked_range_m: float = 6.5  # detections this close, not identified, are done
    candidate_static_m: float = 1.0  # seen within this of a previous detection = not moving
    checked_merge_m: float = 2.0  # a checked detection this close to a checked one is that one
    candidate_max_decisions: int = 50  # a candidate pursued this long is given up
    # remember every static detection of the target class until it is visited: the next
    # candidate is the nearest remembered one, in view or not (false: only those in view now)
    candidate_memory: bool = False
    candidate_memory_s: float = math.inf  # a remembered candidate not seen for this long is dropped
    success_radius_m: float = 3.0  # hold still within this of the identified target
    goal_snap_final_m: float = 6.0  # tour goals inside obstacles move to a free cell this near
    # A loop of recoveries: the stuck_repeats-th recovery in a row within stuck_repeat_radius_m
    # of the first gives the goal up (the strategy's on_unreachable: the tour target, coverage
    # region or frontier is skipped) or, on the identified target, approaches it from a quarter
    # turn around (the estimate is refined from the new views). 0 switches this off.
    stuck_repeats: int = 3
    stuck_repeat_radius_m: float = 1.5
    max_decisions: int = 100000

    def __post_init__(self) -> None:
        positive = (
            "candidate_max_range_m",
            "candidate_visit_radius_m",
            "candidate_checked_range_m",
            "candidate_static_m",
            "checked_merge_m",
            "candidate_memory_s",
            "success_radius_m",
            "goal_snap_final_m",
            "stuck_repeat_radius_m",
            "candidate_max_decisions",
            "max_decisions",
        )
        bad = [f"{k}={getattr(self, k)!r}" for k in positive if not getattr(self, k) > 0]
        if self.stuck_repeats < 0:
            bad.append(f"stuck_repeats={self.stuck_repeats!r}")
        if bad:
            raise ValueError(
                f"search.agent: {', '.join(bad)}: each must be > 0 (stuck_repeats >= 0)"
            )

    @staticmethod
    def from_config(cfg: Mapping[str, Any] | None) -> AgentConfig:
        cfg = config_dict(AgentConfig, cfg, "search.agent")
        return AgentConfig(**cfg)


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
    # a stall's legs start at the unexplored region of the largest area per metre of path,
    # area / (d + stall_gain_offset_m) (false, the default: the tour's nearest region;
    # configs/method/get.yaml says what it measured)
    stall_coverage_by_gain: bool = False
    stall_gain_offset_m: float = 10.0
    # Revisiting: stall_revisit_decisions DoUT decisions in a row whose chosen direction has
    # C_r >= stall_revisit_cr (its LiDAR-covered free space already explored: every direction
    # the Evaluator let through leads back over explored ground) = stall. 0 switches it off
    # (the default: configs/method/get.yaml says what it measured).
    stall_revisit_decisions: int = 0
    stall_revisit_cr: float = 0.9
    # ... answered by covering a region beyond the Evaluator's area window (its C_r said the
    # nearer ground is explored): regions nearer than this (m, straight line) are not toured
    stall_coverage_min_distance_m: float = 25.0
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
    # a detection of the target class farther than this from every one of the previous cycle
    # is moving, not the parked target: shown checked too (m; 0 = off)
    mark_moving_m: float = 0.0
    # the Evaluator's C_r on the ground searched more than this far back along the path (m;
    # 0 = on the roadmap's explored band), over the scan's free space out to revisit_max_range_m
    # (get_jax.search.revisit)
    revisit_searched_after_m: float = 0.0
    revisit_max_range_m: float = 20.0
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
    # Search progress: stall_no_check_m driven (m, 0 = off) without checking one more object of
    # the target class (SearchAgent.checked_xy_m) is a stall too (stall:no_new_checks), however
    # much new ground the LiDAR maps on the way: across lawns and along empty roads. Off: at 50 m
    # the campus' stall legs bounced between the lawn and the checked lot (configs/method/get.yaml)
    stall_no_check_m: float = 0.0

    @staticmethod
    def from_config(cfg: Mapping[str, Any]) -> GetConfig:
        cfg = config_dict(GetConfig, cfg, "method")
        return GetConfig(**cfg)


class GetStrategy:
    """GET's mode logic (module docstring). Modes: experienced, reasoning, coverage."""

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
        self.reasoning = reasoning
        self.experienced = experienced
        self.coverage = coverage
        self.store = store
        self.task: SearchTask | None = None

    def reset(self, task: SearchTask, maps: MapStack) -> None:
        self.task = task
        self.prior_map = maps.n_scans > 0  # the octomap holds earlier episodes
        self.stalls = 0
        self.revisits = 0  # DoUT decisions in a row into explored directions (C_r >= threshold)
        self.committed_goal: np.ndarray | None = None
        self.context_reached: list[np.ndarray] = []  # context regions reached or unreachable
        self.context_target: np.ndarray | None = None
        self.path_xy_m = np.zeros((0, 2))  # the robot's path, a point every 2 m
        self.driven_m = 0.0  # odometer of the episode (straight lines between cycles)
        self.n_checked = 0  # objects checked so far ...
        self.checked_at_m = 0.0  # ... and the odometer when the last was (or the rule fired)
        self.last_xy_m: np.ndarray | None = None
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

    def _coverage(
        self,
        ctx: StepContext,
        trigger: str,
        legs: int | None,
        min_distance_m: float = 0.0,
        by_gain: bool = False,
    ) -> Decision | None:
        c = self.config
        if not c.coverage_fallback:
            return None
        if not self.coverage.start(ctx, trigger, legs, min_distance_m, by_gain,
                                   c.stall_gain_offset_m):  # fmt: skip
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
        if self.last_xy_m is not None:
            self.driven_m += float(np.hypot(*(xy - self.last_xy_m)))
        self.last_xy_m = xy
        if len(ctx.checked_xy_m) > self.n_checked:
            self.n_checked, self.checked_at_m = len(ctx.checked_xy_m), self.driven_m
        if len(self.path_xy_m) == 0 or np.hypot(*(self.path_xy_m[-1] - xy)) >= 2.0:
            self.path_xy_m = np.concatenate([self.path_xy_m, xy[None]], 0)
        if self.reasoning is not None:
            self.reasoning.observe(ctx)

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
        cr = d.record.get("chosen_revisit")
        self.revisits = self.revisits + 1 if cr is not None and cr >= cfg.stall_revisit_cr else 0
        self.progress.record(ctx.maps.known_area_m2())
        wandering, measured = self.progress.wandering()
        d.record.update(measured)
        revisiting = 0 < cfg.stall_revisit_decisions <= self.revisits
        no_checks = 0 < cfg.stall_no_check_m <= self.driven_m - self.checked_at_m
        if self.stalls >= cfg.stall_decisions or wandering or revisiting or no_checks:
            trigger = ("stall:no_local_target" if self.stalls else
                       "stall:revisiting" if revisiting else
                       "stall:no_progress" if wandering else "stall:no_new_checks")  # fmt: skip
            self.checked_at_m = self.driven_m
            self.revisits = 0
            far = cfg.stall_coverage_min_distance_m if revisiting else 0.0
            goal = self._unchecked_goal(ctx) if cfg.stall_unchecked_goal else None
            if goal is not None and cfg.coverage_fallback:
                self.unchecked_goals.append(goal)
                why = f"{trigger}:unchecked_{self.task.target_class}"
                self.coverage.start_points(goal[None], why, cfg.unchecked_visit_m)
                c = self.coverage.decide(ctx)
            else:
                c = self._coverage(ctx, trigger, cfg.stall_coverage_legs, far,
                                   cfg.stall_coverage_by_gain)  # fmt: skip
            self.stalls = 0
            self.progress.reset_window()
            if c is not None:
                c.llm, c.calls, c.retries = d.llm, d.calls, d.retries
                c.prompt_tokens, c.completion_tokens = d.prompt_tokens, d.completion_tokens
                c.record["reasoning"] = d.record
                return c
        return d

    def on_success(self, ctx: StepContext, target_xy_m: np.ndarray) -> None:
        pass  # the task map is updated by the agent (shared by every method)

    def on_interrupted(self, mode: str) -> None:
        """The agent drove this cycle for its own reason (``mode``: approach, recovery): the
        committed local target was chosen from a pose left behind (an approach takes the robot
        tens of metres away), so the next reasoning cycle decides afresh instead of driving back
        to it (``recommit_after_interrupt``)."""
        if self.config.recommit_after_interrupt:
            self.committed_goal = None

    def on_unreachable(self, mode: str) -> None:
        """The motion planner found no path to this mode's goal: skip that target."""
        self.committed_goal = None
        if mode == REASONING and self.context_target is not None:
            self.context_reached.append(self.context_target)  # unreachable: give it up
            self.context_target = None
        if mode == "experienced" and self.experienced is not None:
            self.experienced.skip_current()
        elif mode == "coverage":
            self.coverage.skip_current()


def _dout_ms(record: Mapping[str, Any]) -> dict[str, float]:
    """The model and evaluator wall times of a reasoning decision's DoUT record (ms)."""
    rec = record.get("dout") or (record.get("reasoning") or {}).get("dout")
    if not rec:
        return {}
    return {"model_ms": round(float(rec.get("proposer_latency_ms", 0.0)), 2),
            "evaluator_ms": round(float(rec.get("evaluator_latency_ms", 0.0)), 2)}  # fmt: skip


class SearchAgent:
    """One robot's search (module docstring). ``reset(task)`` per episode, ``act`` per cycle."""

    def __init__(
        self,
        maps: MapStack,
        motion: MotionPlanner,
        strategy: Strategy,
        config: AgentConfig = AgentConfig(),
        store: TaskMapStore | None = None,
        update_task_map: bool = True,
    ):
        self.maps = maps
        self.motion = motion
        self.strategy = strategy
        self.config = config
        self.store = store
        self.update_task_map = update_task_map
        self.monitor = StuckMonitor(motion.config)
        self.task: SearchTask | None = None

    # ------------------------------------------------------------------ episode
    def reset(self, task: SearchTask) -> None:
        self.task = task
        self.motion.reset()
        self.monitor.reset()
        self.strategy.reset(task, self.maps)
        self.decision_index = 0
        self.last_time_s: float | None = None
        self.prev_command: Command | None = None  # the command the robot followed last cycle
        self.target_xy_m: np.ndarray | None = None
        self.target_xyz_m: np.ndarray | None = None
        self.approach_radius_m = self._first_approach_radius_m()
        self.visited = np.zeros((0, 2))  # (V, 2) checked candidate positions, world m
        self.checked_xy_m = np.zeros((0, 2))  # (C, 2) detections seen up close, not the target
        self.candidate_xy_m: np.ndarray | None = None
        self.candidate_age = 0
        self.prev_detections: list[np.ndarray] = []
        self.pending_xy_m = np.zeros((0, 2))  # (P, 2) remembered candidates (candidate_memory)
        self.pending_seen_s = np.zeros(0)  # (P,) when each was last seen, simulated s
        self.blocked: dict[int, int] = {}  # segment -> decisions left
        self.records: list[dict[str, Any]] = []
        self.last_llm = False
        self.last_mode = ""
        self.usage = {"calls": 0, "retries": 0, "prompt_tokens": 0, "completion_tokens": 0,
                      "proposer_latency_ms": 0.0, "decisions_llm": 0}  # fmt: skip
        self.n_blocked_replans = 0
        self.n_recoveries = 0
        self.n_recovery_loops = 0
        self.stuck_site_xy_m: np.ndarray | None = None  # where this run of recoveries began
        self.stuck_count = 0  # recoveries in a row within stuck_repeat_radius_m of that site
        self.approach_via_xy_m: np.ndarray | None = None  # beside the target, a quarter turn on

    # ------------------------------------------------------------------ helpers
    def locate_target(self, obs: Observation) -> None:
        """The identified target's centre, estimated from the detection (the mean of its visible
        surface) pushed ``0.2 * size_m`` further along the line of sight."""
        robot = np.asarray(obs.pose.position_m[:2], np.float64)
        for d in obs.detections:
            if d.instance_id is not None and d.instance_id == self.task.instance_name:
                p = np.asarray(d.position_world_m, np.float64)
                ray = p[:2] - robot
                ray = ray / max(float(np.hypot(*ray)), 1e-9)
                p = p.copy()
                p[:2] += 0.2 * self.task.size_m * ray
                if self.target_xy_m is None:
                    self.approach_radius_m = self._first_approach_radius_m()
                self.target_xyz_m = p
                self.target_xy_m = p[:2].copy()

    def _first_approach_radius_m(self) -> float:
        """The disc around the identified target first planned to (inside the success radius)."""
        return max(self.config.success_radius_m - 0.7, 0.6)

    def _recovery_loop(self, xy: np.ndarray) -> dict[str, Any] | None:
        """Count this recovery; on a loop (``stuck_repeats`` at one place), leave the goal
        the robot keeps returning to and say what was done (None: no loop)."""
        c = self.config
        if c.stuck_repeats <= 0:
            return None
        site = self.stuck_site_xy_m
        if site is not None and np.hypot(*(xy - site)) <= c.stuck_repeat_radius_m:
            self.stuck_count += 1
        else:
            self.stuck_site_xy_m, self.stuck_count = xy.copy(), 1
        if self.stuck_count < c.stuck_repeats:
            return None
        self.stuck_site_xy_m, self.stuck_count = None, 0
        self.n_recovery_loops += 1
        mode = self.last_mode
        if mode == APPROACH and self.target_xy_m is not None:
            away = xy - self.target_xy_m
            th = math.atan2(away[1], away[0]) + 0.5 * math.pi
            r = self._first_approach_radius_m()
            self.approach_via_xy_m = self.target_xy_m + r * np.array([math.cos(th), math.sin(th)])
            self.approach_radius_m = r
            return {"mode": mode, "action": "approach_via",
                    "via_xy_m": self.approach_via_xy_m.tolist()}  # fmt: skip
        hook = getattr(self.strategy, "on_unreachable", None)
        if hook is not None:
            hook(mode)
        return {"mode": mode, "action": "goal_skipped"}

    def _interrupt(self, mode: str) -> None:
        """Tell the strategy that this cycle's motion is the agent's own (optional hook)."""
        hook = getattr(self.strategy, "on_interrupted", None)
        if hook is not None:
            hook(mode)

    def _visit(self, p: np.ndarray) -> None:
        self.visited = np.concatenate([self.visited, np.asarray(p, np.float64)[None, :2]], 0)

    def _is_visited(self, p: np.ndarray, radius_m: float) -> bool:
        return checked_mod.is_checked(p, self.visited, radius_m)

    def _candidate(
        self, obs: Observation, xy: np.ndarray, ctx: StepContext | None = None
    ) -> np.ndarray | None:
        """The nearest unvisited, *static* detection of the target class (seen at the same place,
        within ``candidate_static_m``, in the previous observation too: moving vehicles are not
        chased), that the strategy accepts (``accept_candidate``, e.g. GET's semantic context); a
        candidate pursued for ``candidate_max_decisions`` is given up. With ``candidate_memory``
        the static detections of every cycle are remembered and chosen from (``_remember``)."""
        c = self.config
        r_vis = c.candidate_visit_radius_m
        dets = [
            np.asarray(d.position_world_m[:2], np.float64)
            for d in obs.detections
            if d.class_name == self.task.target_class and d.instance_id is None
        ]
        prev, self.prev_detections = self.prev_detections, dets
        near = checked_mod.near_mask(np.reshape(dets, (-1, 2)), prev, c.candidate_static_m)
        static = [p for p, s in zip(dets, near, strict=True) if s]
        if c.candidate_memory:
            static = self._remember(static, r_vis, float(obs.time_s))
        if self.candidate_xy_m is not None:
            self.candidate_age += 1
            if (
                np.hypot(*(self.candidate_xy_m - xy)) <= r_vis
                or self.candidate_age > c.candidate_max_decisions
            ):
                self._visit(self.candidate_xy_m)
                self.candidate_xy_m = None
            else:
                return self.candidate_xy_m
        best, best_r = None, math.inf
        accept = getattr(self.strategy, "accept_candidate", None)
        for p in static:
            r = float(np.hypot(*(p - xy)))
            if r > c.candidate_max_range_m or r >= best_r:
                continue
            if self._is_visited(p, r_vis):
                continue
            if accept is not None and ctx is not None and not accept(ctx, p):
                continue
            best, best_r = p, r
        self.candidate_age = 0
        self.candidate_xy_m = best
        return best

    def _remember(
        self, static: list[np.ndarray], visited_m: float, time_s: float
    ) -> list[np.ndarray]:
        """``candidate_memory``: the remembered candidates (each a static detection of the target
        class; one seen again within ``checked_merge_m`` takes its new position and time) less
        those within ``visited_m`` of a visited point and those last seen more than
        ``candidate_memory_s`` ago."""
        drop = checked_mod.near_mask(self.pending_xy_m, self.visited, visited_m)
        drop |= time_s - self.pending_seen_s > self.config.candidate_memory_s
        keep, seen = list(self.pending_xy_m[~drop]), list(self.pending_seen_s[~drop])
        for p in static:
            d = np.hypot(*(np.reshape(keep, (-1, 2)) - p).T)
            if d.size and d.min() <= self.config.checked_merge_m:
                i = int(np.argmin(d))
                keep[i], seen[i] = p, time_s
            else:
                keep.append(p)
                seen.append(time_s)
        self.pending_xy_m = np.reshape(np.asarray(keep, np.float64), (-1, 2))
        self.pending_seen_s = np.asarray(seen, np.float64)
        return keep

    def _note_checked(self, obs: Observation, xy: np.ndarray) -> None:
        """Unidentified detections of the target class within ``candidate_checked_range_m`` are
        not the target: visited (as candidates), and kept in ``checked_xy_m`` unless within
        ``checked_merge_m`` of one already there (the same object seen again; its surface
        mean moves with the view point)."""
        c = self.config
        for d in obs.detections:
            if d.class_name != self.task.target_class or d.instance_id is not None:
                continue
            p = np.asarray(d.position_world_m[:2], np.float64)
            if np.hypot(*(p - xy)) > c.candidate_checked_range_m:
                continue
            if not self._is_visited(p, 1.0):
                self._visit(p)
            if not checked_mod.is_checked(p, self.checked_xy_m, c.checked_merge_m):
                self.checked_xy_m = np.concatenate([self.checked_xy_m, p[None]], 0)

    def _heading_segment(self) -> int:
        """The segment holding the heading, D_(N-1)/2 (the robot backs off along it)."""
        return self.maps.n_segments // 2

    # ------------------------------------------------------------------ the cycle
    def act(self, obs: Observation) -> Command:
        """One decision cycle (module docstring). Sets ``last_llm`` and ``last_mode``."""
        assert self.task is not None, "reset(task) first"
        t_start = time.perf_counter()
        self.motion.timings_ms = {}
        cycle_s = 2.4 if self.last_time_s is None else max(obs.time_s - self.last_time_s, 0.05)
        expected = 0.0
        if self.last_time_s is not None and self.prev_command is not None:
            a = reference_at(self.prev_command, self.last_time_s)
            b = reference_at(self.prev_command, obs.time_s)
            if a is not None and b is not None:
                expected = float(np.hypot(*(b - a)))
        self.maps.integrate(obs)
        pose = obs.pose.as_se2().astype(np.float64)
        xy = pose[:2]
        blocked, stuck = self.monitor.update(xy, expected, self.last_mode not in ("", RECOVERY))
        if blocked:
            self.maps.rebuild_esdf(xy)
            self.n_blocked_replans += 1
        self.locate_target(obs)
        self._note_checked(obs, xy)
        self.blocked = {s: n - 1 for s, n in self.blocked.items() if n > 1}
        ctx = StepContext(
            observation=obs,
            maps=self.maps,
            motion=self.motion,
            task=self.task,
            pose_xy_yaw=pose,
            time_s=float(obs.time_s),
            cycle_s=float(cycle_s),
            decision_index=self.decision_index,
            blocked_segments=frozenset(self.blocked),
            checked_xy_m=self.checked_xy_m,
        )
        observe = getattr(self.strategy, "observe", None)
        if observe is not None:
            observe(ctx)
        decision: Decision
        c = self.config
        if stuck and not (
            self.target_xy_m is not None
            and np.hypot(*(self.target_xy_m - xy)) <= 0.5 * c.success_radius_m
        ):
            self.n_recoveries += 1
            seg = self._heading_segment()
            self.blocked[seg] = self.motion.config.block_cycles
            if self.candidate_xy_m is not None:
                self._visit(self.candidate_xy_m)
            self.candidate_xy_m = None
            back = self.motion.recovery_command(obs.time_s, pose)
            rec: dict[str, Any] = {"blocked_segment": seg}
            loop = self._recovery_loop(xy)
            if loop is not None:
                rec["loop"] = loop
            decision = Decision(mode=RECOVERY, command=back, record={"recovery": rec})
            self._interrupt(RECOVERY)
        elif self.target_xy_m is not None and c.approach_on_identified:
            via = self.approach_via_xy_m
            if via is not None and np.hypot(*(via - xy)) <= 1.0:  # reached: the target again
                via = self.approach_via_xy_m = None
            if via is not None:
                decision = Decision(mode=APPROACH, goal_xy_m=via.copy(), record={"approach": "via"})
            else:
                decision = Decision(mode=APPROACH, goal_xy_m=self.target_xy_m.copy(),
                                    final_goal=True, record={"approach": "identified"})  # fmt: skip
            self._interrupt(APPROACH)
        else:
            suppress = getattr(self.strategy, "suppress_candidates", None)
            use = c.approach_candidates and not (suppress is not None and suppress(ctx))
            cand = self._candidate(obs, xy, ctx) if use else None
            if cand is not None:
                decision = Decision(mode=APPROACH, goal_xy_m=cand, final_goal=True,
                                    record={"approach": "candidate"})  # fmt: skip
                self._interrupt(APPROACH)
            else:
                decision = self.strategy.decide(ctx)
        t_decide = time.perf_counter()
        plan_info: dict[str, Any] = {}
        if decision.command is not None:
            cmd = decision.command
            self.motion.last_command = cmd
        elif decision.goal_xy_m is not None:
            if decision.record.get("approach") == "identified":
                plan = self.motion.plan_to_disc(pose, decision.goal_xy_m, self.approach_radius_m,
                                                obs.time_s, cycle_s, decision.mode)  # fmt: skip
                if plan.reason == "at goal":  # inside the disc but not yet successful: closer
                    self.approach_radius_m = max(0.6, self.approach_radius_m - 0.4)
            else:
                snap = self.config.goal_snap_final_m if decision.final_goal else 3.0
                plan = self.motion.plan(pose, decision.goal_xy_m, obs.time_s, cycle_s,
                                        decision.mode, snap)  # fmt: skip
            cmd = plan.command
            plan_info = {"found": plan.found, "reason": plan.reason,
                         "path_length_m": plan.path_length_m if plan.found else None,
                         "trajectory_valid": plan.trajectory_valid,
                         "problems": list(plan.problems)}  # fmt: skip
            if not plan.found:
                if decision.record.get("approach") == "via":
                    self.approach_via_xy_m = None
                if decision.mode == APPROACH and self.candidate_xy_m is not None:
                    self._visit(self.candidate_xy_m)
                    self.candidate_xy_m = None
                hook = getattr(self.strategy, "on_unreachable", None)
                if hook is not None:
                    hook(decision.mode)
        else:
            cmd = self.motion.stop(obs.time_s, decision.mode + ":no goal")
        self.prev_command = self.motion.last_command if decision.command is None else cmd
        self.last_time_s = float(obs.time_s)
        self.last_llm = bool(decision.llm)
        self.last_mode = decision.mode
        u = self.usage
        u["calls"] += decision.calls
        u["retries"] += decision.retries
        u["prompt_tokens"] += decision.prompt_tokens
        u["completion_tokens"] += decision.completion_tokens
        u["proposer_latency_ms"] += decision.proposer_latency_ms
        u["decisions_llm"] += int(decision.llm)
        t_end = time.perf_counter()
        self.records.append(
            {
                "decision": self.decision_index,
                "time_s": float(obs.time_s),
                "pose": pose.tolist(),
                "mode": decision.mode,
                "goal_xy_m": None
                if decision.goal_xy_m is None
                else list(map(float, decision.goal_xy_m)),
                "llm": bool(decision.llm),
                "blocked": bool(blocked),
                "stuck": bool(stuck),
                "plan": plan_info,
                "wall_ms": {
                    **{k: round(v, 2) for k, v in self.maps.timings_ms.items()},
                    **{k: round(v, 2) for k, v in self.motion.timings_ms.items()},
                    **_dout_ms(decision.record),
                    "decide_ms": round((t_decide - t_start) * 1e3, 2),
                    "cycle_ms": round((t_end - t_start) * 1e3, 2),
                },  # fmt: skip
                **decision.record,
            }
        )
        self.decision_index += 1
        return cmd

    def record_success(self, target_xyz_m: np.ndarray, size_m: float) -> bool:
        """After a successful episode: update and (atomically) save the task map."""
        if self.store is None or not self.update_task_map:
            return False
        self.store.record_success(self.task.target_class, np.asarray(target_xyz_m, np.float64),
                                  float(size_m))  # fmt: skip
        return True
