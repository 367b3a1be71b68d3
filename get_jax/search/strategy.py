"""The small interface every search method implements (GET and the baselines).

A method is a :class:`Strategy`. Once per decision cycle the agent
(:class:`~get_jax.search.agent.SearchAgent`) integrates the observation into the shared map
stack (:class:`~get_jax.search.mapstack.MapStack`), handles the parts every method shares (the
identified target, stuck recovery, motion), and calls ``strategy.decide(ctx)`` with a
:class:`StepContext`. The strategy returns a :class:`Decision`: a world goal for the shared
motion planner (:class:`~get_jax.search.motion.MotionPlanner`: A* or the direct line, trajectory
refinement on the ESDF) or, rarely, a ready :class:`~get_jax.types.Command`, together with the
name of the mode it is in (for the metrics and the picture) and whether it called a language
model this cycle (for the latency model).

What a strategy receives (``StepContext``):

- ``maps``: the map stack after this scan (octomap, roadmap and explored raster, ESDF window,
  local and global 2-D grids, per-segment inputs of this scan; see ``MapStack``);
- ``pose_xy_yaw`` (3,) world ``(x_m, y_m, yaw_rad)``, ``time_s``, ``cycle_s`` (the measured time
  between the last two observations: the decision latency);
- ``observation``: the raw :class:`~get_jax.types.Observation` (panorama, detections);
- ``task``: the :class:`SearchTask` (target class and instance; never the target's position);
- ``motion``: the shared planner (strategies may query path lengths, ``motion.path_length_m``);
- ``blocked_segments``: segments stuck recovery asks to avoid for a while;
- ``checked_xy_m`` (C, 2): world positions of objects of the target class seen up close and not
  identified, i.e. checked and not the target (``get_jax.search.checked``);
  ``checked_now_xy_m`` (K, 2) those of this cycle's detections.

Strategies never import ``get_jax.sim`` (DESIGN §2): all they know arrives through the context.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from get_jax.types import Command, Observation

if TYPE_CHECKING:  # pragma: no cover
    from get_jax.search.mapstack import MapStack
    from get_jax.search.motion import MotionPlanner

# Mode names used in records, metrics and the picture.
REASONING = "reasoning"
EXPERIENCED = "experienced"
COVERAGE = "coverage"
APPROACH = "approach"  # the target (or a candidate) is seen: drive to it
RECOVERY = "recovery"  # stuck: back off, then another direction
FRONTIER = "frontier"  # baselines
MODES = (REASONING, EXPERIENCED, COVERAGE, APPROACH, RECOVERY, FRONTIER)


@dataclasses.dataclass(frozen=True)
class SearchTask:
    """What to find, as the agent knows it (no ground-truth position)."""

    target_class: str  # generic class, e.g. "vehicle" (a class of the map's class list)
    instance_name: str  # e.g. "vehicle-17", "A-105": what the detector reports once identified
    description: str = ""  # the prompt text, e.g. "Find the target vehicle vehicle-17."
    size_m: float = 1.0  # object size (the task map's sigma^2 grows with it)
    target_noun: str = ""  # what the task calls the target, e.g. "classroom" ("" = the class)

    @property
    def noun(self) -> str:
        return self.target_noun or self.target_class


@dataclasses.dataclass
class StepContext:
    """Everything a strategy may use in one decision cycle (see the module docstring)."""

    observation: Observation
    maps: MapStack
    motion: MotionPlanner
    task: SearchTask
    pose_xy_yaw: np.ndarray  # (3,) float64 world (x_m, y_m, yaw_rad)
    time_s: float  # observation time, s
    cycle_s: float  # measured decision-cycle latency, s (time between the last observations)
    decision_index: int  # running index of the agent's decisions
    blocked_segments: frozenset[int] = frozenset()  # segments recovery asks to avoid
    checked_xy_m: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 2)))
    checked_now_xy_m: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 2)))


@dataclasses.dataclass
class Decision:
    """A strategy's answer for one cycle.

    Exactly one of ``goal_xy_m`` (planned by the shared motion planner) or ``command`` (sent
    as is) is normally set; with neither the robot holds still (``Command(stop=True)``).
    ``llm`` says a language model was called (the episode charges its latency); ``calls``,
    ``retries``, ``tokens`` count model usage; ``record`` is a JSON-serialisable dict of the
    decision's inputs and outputs (written to the episode's JSONL).
    """

    mode: str
    goal_xy_m: np.ndarray | None = None  # (2,) world goal
    command: Command | None = None
    llm: bool = False
    calls: int = 0
    retries: int = 0
    prompt_tokens: int = 0
    completion_tokens: int = 0
    proposer_latency_ms: float = 0.0
    final_goal: bool = False  # the goal is the end point (stop there), not a waypoint
    record: dict[str, Any] = dataclasses.field(default_factory=dict)


@runtime_checkable
class Strategy(Protocol):
    """A search method: every hook the agent calls (:class:`StrategyBase` gives no-op defaults).

    Per episode ``reset``; per cycle ``observe`` (always, whatever the agent does this cycle) and,
    when the agent leaves the choice to the method, ``decide``; ``on_interrupted`` when the agent
    drives for its own reason this cycle (recovery, the identified target); ``on_unreachable`` when
    the motion planner finds no path to the goal of a decision of mode ``mode``.
    ``update_task_map``: after a success the agent records the target in the task map.
    """

    name: str
    update_task_map: bool

    def reset(self, task: SearchTask, maps: MapStack) -> None:
        """A new episode in ``maps`` (which may hold a previous episode's map)."""
        ...

    def observe(self, ctx: StepContext) -> None:
        """Every cycle, before the agent chooses (bookkeeping of the path, detections, ...)."""
        ...

    def decide(self, ctx: StepContext) -> Decision:
        """The goal (or command) of this cycle and the mode that chose it."""
        ...

    def on_interrupted(self, mode: str) -> None:
        """The agent drove this cycle for its own reason (``mode``: recovery, approach)."""
        ...

    def on_unreachable(self, mode: str) -> None:
        """No path to the goal of this cycle's decision of mode ``mode``."""
        ...

    def summary(self) -> dict[str, Any]:
        """JSON-serialisable per-episode facts of the method (merged into its episode record)."""
        ...

    def decision_sequence(self, class_names: tuple[str, ...], source: str) -> Any:
        """This episode's model decisions as a ``dout.sequence.DecisionSequence`` (or None)."""
        ...


class StrategyBase:
    """No-op defaults of the optional hooks of :class:`Strategy`."""

    name = "strategy"
    update_task_map = False

    def observe(self, ctx: StepContext) -> None:
        pass

    def on_interrupted(self, mode: str) -> None:
        pass

    def on_unreachable(self, mode: str) -> None:
        pass

    def summary(self) -> dict[str, Any]:
        return {}

    def decision_sequence(self, class_names: tuple[str, ...], source: str) -> Any:
        return None
