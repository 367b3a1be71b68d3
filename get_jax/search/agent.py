"""The search agent: ``act(observation) -> Command`` over a pluggable :class:`Strategy`.

:class:`SearchAgent` runs one decision cycle per observation (DESIGN §3), the parts every method
shares:

1. the map stack integrates the observation (perception, octomap, roadmap, ESDF), and the
   unidentified detections of the target class seen up close (within ``checked_range_m``) are
   kept as checked: not the target (``checked_xy_m``, shown to the strategy);
2. blocked / stuck checks (``motion.StuckMonitor``): a blocked robot rebuilds the ESDF and
   replans; a stuck one backs off (mode ``recovery``) and the strategy avoids that direction;
   ``stuck_repeats`` recoveries at one place are a loop: the goal is given up, or the
   identified target is approached from another side;
3. the target: once the detector identifies the task's instance the agent plans to it (mode
   ``approach``) and holds still inside ``success_radius_m``;
4. otherwise the strategy decides (a goal or a command and its mode, :class:`Strategy`);
5. the shared motion planner turns the goal into a refined trajectory command;
6. the cycle is recorded.

``act`` is :meth:`SearchAgent.choose` (steps 1-4), :meth:`SearchAgent.execute` (5) and
:meth:`SearchAgent.record` (6). Per-decision records (``SearchAgent.records``) are plain
JSON-serialisable dicts.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from get_jax.config import config_dict
from get_jax.memory.store import TaskMapStore
from get_jax.search import checked as checked_mod
from get_jax.search.mapstack import MapStack
from get_jax.search.motion import MotionPlanner, StuckMonitor, reference_at
from get_jax.search.strategy import (
    APPROACH,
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
    checked_range_m: float = 16.0  # unidentified detections this close are checked (not it)
    checked_merge_m: float = 2.0  # a checked detection this close to a checked one is that one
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
            "checked_range_m",
            "checked_merge_m",
            "success_radius_m",
            "goal_snap_final_m",
            "stuck_repeat_radius_m",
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
    ):
        self.maps = maps
        self.motion = motion
        self.strategy = strategy
        self.config = config
        self.store = store
        self.monitor = StuckMonitor(motion.config)
        self.task: SearchTask | None = None

    # ------------------------------------------------------------------ episode
    def use_maps(self, maps: Any) -> None:
        """Decide on ``maps`` from now on (the robot runtime hands each decision a snapshot of
        its live maps): the motion planner follows; strategies read ``StepContext.maps``."""
        self.maps = maps
        self.motion.maps = maps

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
        self.checked_xy_m = np.zeros((0, 2))  # (C, 2) detections seen up close, not the target
        self.blocked: dict[int, int] = {}  # segment -> decisions left
        self.records: list[dict[str, Any]] = []
        self.last_llm = False
        self.last_model_calls = 0  # model calls of the last cycle (the latency model charges each)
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
        self.strategy.on_unreachable(mode)
        return {"mode": mode, "action": "goal_skipped"}

    def _note_checked(self, obs: Observation, xy: np.ndarray) -> np.ndarray:
        """Unidentified detections of the target class within ``checked_range_m`` are not the
        target: kept in ``checked_xy_m`` unless within ``checked_merge_m`` of one already there
        (the same object seen again; its surface mean moves with the view point). Returns this
        cycle's such detections (K, 2)."""
        c = self.config
        now = []
        for d in obs.detections:
            if d.class_name != self.task.target_class or d.instance_id is not None:
                continue
            p = np.asarray(d.position_world_m[:2], np.float64)
            if np.hypot(*(p - xy)) > c.checked_range_m:
                continue
            now.append(p)
            if not checked_mod.is_checked(p, self.checked_xy_m, c.checked_merge_m):
                self.checked_xy_m = np.concatenate([self.checked_xy_m, p[None]], 0)
        return np.reshape(np.asarray(now, np.float64), (-1, 2))

    def _heading_segment(self) -> int:
        """The segment holding the heading, D_(N-1)/2 (the robot backs off along it)."""
        return self.maps.n_segments // 2

    # ------------------------------------------------------------------ the cycle
    def act(self, obs: Observation, integrate: bool = True) -> Command:
        """One decision cycle (module docstring). Sets ``last_llm``, ``last_model_calls`` and
        ``last_mode``. ``integrate=False``: ``obs`` is already in the maps (the robot runtime's
        mapping thread integrated it), the cycle decides on them as they are."""
        assert self.task is not None, "reset(task) first"
        t_start = time.perf_counter()
        self.motion.timings_ms = {}
        ctx, decision, flags = self.choose(obs, integrate=integrate)
        t_decide = time.perf_counter()
        cmd, plan_info = self.execute(ctx, decision)
        self.record(ctx, decision, cmd, plan_info, flags,
                    {"decide_ms": (t_decide - t_start) * 1e3,
                     "cycle_ms": (time.perf_counter() - t_start) * 1e3})  # fmt: skip
        return cmd

    def choose(
        self, obs: Observation, integrate: bool = True
    ) -> tuple[StepContext, Decision, dict[str, bool]]:
        """Steps 1-4: integrate the observation, then this cycle's decision (recovery, the
        identified target, or the strategy's). Returns ``(ctx, decision, {blocked, stuck})``."""
        cycle_s = 2.4 if self.last_time_s is None else max(obs.time_s - self.last_time_s, 0.05)
        expected = 0.0
        if self.last_time_s is not None and self.prev_command is not None:
            a = reference_at(self.prev_command, self.last_time_s)
            b = reference_at(self.prev_command, obs.time_s)
            if a is not None and b is not None:
                expected = float(np.hypot(*(b - a)))
        if integrate:
            self.maps.integrate(obs)
        pose = obs.pose.as_se2().astype(np.float64)
        xy = pose[:2]
        blocked, stuck = self.monitor.update(xy, expected, self.last_mode not in ("", RECOVERY))
        if blocked:
            self.maps.rebuild_esdf(xy)
            self.n_blocked_replans += 1
        self.locate_target(obs)
        checked_now = self._note_checked(obs, xy)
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
            checked_now_xy_m=checked_now,
        )
        self.strategy.observe(ctx)
        c = self.config
        flags = {"blocked": bool(blocked), "stuck": bool(stuck)}
        if stuck and not (
            self.target_xy_m is not None
            and np.hypot(*(self.target_xy_m - xy)) <= 0.5 * c.success_radius_m
        ):
            self.n_recoveries += 1
            seg = self._heading_segment()
            self.blocked[seg] = self.motion.config.block_cycles
            back = self.motion.recovery_command(obs.time_s, pose)
            rec: dict[str, Any] = {"blocked_segment": seg}
            loop = self._recovery_loop(xy)
            if loop is not None:
                rec["loop"] = loop
            self.strategy.on_interrupted(RECOVERY)
            return ctx, Decision(mode=RECOVERY, command=back, record={"recovery": rec}), flags
        if self.target_xy_m is not None and c.approach_on_identified:
            via = self.approach_via_xy_m
            if via is not None and np.hypot(*(via - xy)) <= 1.0:  # reached: the target again
                via = self.approach_via_xy_m = None
            if via is not None:
                decision = Decision(mode=APPROACH, goal_xy_m=via.copy(), record={"approach": "via"})
            else:
                decision = Decision(mode=APPROACH, goal_xy_m=self.target_xy_m.copy(),
                                    final_goal=True, record={"approach": "identified"})  # fmt: skip
            self.strategy.on_interrupted(APPROACH)
            return ctx, decision, flags
        return ctx, self.strategy.decide(ctx), flags

    def execute(self, ctx: StepContext, decision: Decision) -> tuple[Command, dict[str, Any]]:
        """Step 5: the decision's command, or the motion planner's for its goal; returns
        ``(command, plan record)``. No path to the goal tells the strategy
        (``on_unreachable``)."""
        pose, t = ctx.pose_xy_yaw, ctx.time_s
        plan_info: dict[str, Any] = {}
        if decision.command is not None:
            cmd = decision.command
            self.motion.last_command = cmd
        elif decision.goal_xy_m is not None:
            if decision.record.get("approach") == "identified":
                plan = self.motion.plan_to_disc(pose, decision.goal_xy_m, self.approach_radius_m,
                                                t, ctx.cycle_s, decision.mode)  # fmt: skip
                if plan.reason == "at goal":  # inside the disc but not yet successful: closer
                    self.approach_radius_m = max(0.6, self.approach_radius_m - 0.4)
            else:
                snap = self.config.goal_snap_final_m if decision.final_goal else 3.0
                plan = self.motion.plan(pose, decision.goal_xy_m, t, ctx.cycle_s,
                                        decision.mode, snap)  # fmt: skip
            cmd = plan.command
            plan_info = {"found": plan.found, "reason": plan.reason,
                         "path_length_m": plan.path_length_m if plan.found else None,
                         "trajectory_valid": plan.trajectory_valid,
                         "problems": list(plan.problems)}  # fmt: skip
            if not plan.found:
                if decision.record.get("approach") == "via":
                    self.approach_via_xy_m = None
                self.strategy.on_unreachable(decision.mode)
        else:
            cmd = self.motion.stop(t, decision.mode + ":no goal")
        return cmd, plan_info

    def record(
        self,
        ctx: StepContext,
        decision: Decision,
        cmd: Command,
        plan_info: dict[str, Any],
        flags: dict[str, bool],
        wall_ms: dict[str, float],
    ) -> None:
        """Step 6: usage counters and this cycle's record (``records``)."""
        self.prev_command = self.motion.last_command if decision.command is None else cmd
        self.last_time_s = ctx.time_s
        self.last_llm = bool(decision.llm)
        self.last_model_calls = int(decision.calls)
        self.last_mode = decision.mode
        u = self.usage
        u["calls"] += decision.calls
        u["retries"] += decision.retries
        u["prompt_tokens"] += decision.prompt_tokens
        u["completion_tokens"] += decision.completion_tokens
        u["proposer_latency_ms"] += decision.proposer_latency_ms
        u["decisions_llm"] += int(decision.llm)
        self.records.append(
            {
                "decision": self.decision_index,
                "time_s": ctx.time_s,
                "pose": ctx.pose_xy_yaw.tolist(),
                "mode": decision.mode,
                "goal_xy_m": None
                if decision.goal_xy_m is None
                else list(map(float, decision.goal_xy_m)),
                "llm": bool(decision.llm),
                **flags,
                "plan": plan_info,
                "wall_ms": {
                    **{k: round(v, 2) for k, v in self.maps.timings_ms.items()},
                    **{k: round(v, 2) for k, v in self.motion.timings_ms.items()},
                    **_dout_ms(decision.record),
                    **{k: round(v, 2) for k, v in wall_ms.items()},
                },
                **decision.record,
            }
        )
        self.decision_index += 1

    def record_success(self, target_xyz_m: np.ndarray, size_m: float) -> bool:
        """After a successful episode: update and (atomically) save the task map's layer of this
        target (keyed by the task's instance name)."""
        if self.store is None or not self.strategy.update_task_map:
            return False
        self.store.record_success(self.task.instance_name, np.asarray(target_xyz_m, np.float64),
                                  float(size_m))  # fmt: skip
        return True
