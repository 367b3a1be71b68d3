"""Driving to unidentified detections of the target class, so the detector can identify them.

The detector names only the target; every other object of its class is reported as "a vehicle"
("a door") up to its detection range. :class:`CandidateApproach` is the rule that drives to
them: the nearest unvisited *static* detection (seen at the same place, within ``static_m``,
the previous time the rule looked: moving vehicles are not chased) within ``max_range_m`` is the
candidate; it is kept until the robot comes within ``visit_radius_m`` of it or it was pursued
for ``max_decisions`` decisions (given up), and a candidate is visited once reached, given up,
unreachable, or left by a recovery. Detections seen up close and not identified
(``StepContext.checked_now_xy_m``) count as visited.

The baselines, which have no reasoning, use it before their frontier choice. GET does not: it
was measured as an addition to GET and not kept (``docs/experiments.md``, "Tried and not kept").
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from get_jax.config import config_dict
from get_jax.search import checked as checked_mod
from get_jax.search.strategy import APPROACH, RECOVERY, Decision, StepContext


@dataclasses.dataclass(frozen=True)
class CandidateConfig:
    """``configs/search/*.yaml`` node ``candidates``."""

    max_range_m: float = 80.0  # detections farther than this are not candidates
    visit_radius_m: float = 15.0  # a candidate this close to a visited point is done
    static_m: float = 1.0  # seen within this of the previous look = not moving
    max_decisions: int = 50  # a candidate pursued this long is given up

    def __post_init__(self) -> None:
        bad = [f"{f.name}={getattr(self, f.name)!r}" for f in dataclasses.fields(self)
               if not getattr(self, f.name) > 0]  # fmt: skip
        if bad:
            raise ValueError(f"search.candidates: {', '.join(bad)}: each must be > 0")

    @staticmethod
    def from_config(cfg: Mapping[str, Any] | None) -> CandidateConfig:
        return CandidateConfig(**config_dict(CandidateConfig, cfg, "search.candidates"))


class CandidateApproach:
    """See the module docstring. ``reset`` per episode, ``observe`` every cycle, ``choose``
    when the method would drive to a candidate."""

    def __init__(self, config: CandidateConfig, target_class: str = ""):
        self.config = config
        self.target_class = target_class
        self.reset(target_class)

    def reset(self, target_class: str) -> None:
        self.target_class = target_class
        self.visited = np.zeros((0, 2))  # (V, 2) checked candidate positions, world m
        self.candidate_xy_m: np.ndarray | None = None
        self.age = 0  # decisions the current candidate has been pursued
        self.prev_detections: list[np.ndarray] = []

    def _visit(self, p: np.ndarray) -> None:
        self.visited = np.concatenate([self.visited, np.asarray(p, np.float64)[None, :2]], 0)

    def is_visited(self, p: np.ndarray, radius_m: float) -> bool:
        return checked_mod.is_checked(p, self.visited, radius_m)

    def observe(self, ctx: StepContext) -> None:
        """Detections checked this cycle (seen up close, not the target) are visited."""
        for p in np.reshape(ctx.checked_now_xy_m, (-1, 2)):
            if not self.is_visited(p, 1.0):
                self._visit(p)

    def drop(self) -> None:
        """The current candidate is left (no path, a recovery): visited, not chosen again."""
        if self.candidate_xy_m is not None:
            self._visit(self.candidate_xy_m)
        self.candidate_xy_m = None

    def on_interrupted(self, mode: str) -> None:
        if mode == RECOVERY:
            self.drop()

    def on_unreachable(self, mode: str) -> None:
        if mode == APPROACH:
            self.drop()

    def choose(
        self, ctx: StepContext, accept: Callable[[np.ndarray], bool] | None = None
    ) -> np.ndarray | None:
        """The candidate of this cycle (2,) world m, or None (module docstring); ``accept``
        may refuse a new one."""
        c = self.config
        obs = ctx.observation
        xy = np.asarray(ctx.pose_xy_yaw[:2], np.float64)
        dets = [
            np.asarray(d.position_world_m[:2], np.float64)
            for d in obs.detections
            if d.class_name == self.target_class and d.instance_id is None
        ]
        prev, self.prev_detections = self.prev_detections, dets
        near = checked_mod.near_mask(np.reshape(dets, (-1, 2)), prev, c.static_m)
        static = [p for p, s in zip(dets, near, strict=True) if s]
        if self.candidate_xy_m is not None:
            self.age += 1
            if (
                np.hypot(*(self.candidate_xy_m - xy)) <= c.visit_radius_m
                or self.age > c.max_decisions
            ):
                self._visit(self.candidate_xy_m)
                self.candidate_xy_m = None
            else:
                return self.candidate_xy_m
        best, best_r = None, math.inf
        for p in static:
            r = float(np.hypot(*(p - xy)))
            if r > c.max_range_m or r >= best_r or self.is_visited(p, c.visit_radius_m):
                continue
            if accept is not None and not accept(p):
                continue
            best, best_r = p, r
        self.age = 0
        self.candidate_xy_m = best
        return best

    def decision(
        self, ctx: StepContext, accept: Callable[[np.ndarray], bool] | None = None
    ) -> Decision | None:
        """An approach decision to this cycle's candidate, or None."""
        cand = self.choose(ctx, accept)
        if cand is None:
            return None
        return Decision(mode=APPROACH, goal_xy_m=cand, final_goal=True,
                        record={"approach": "candidate"})  # fmt: skip
