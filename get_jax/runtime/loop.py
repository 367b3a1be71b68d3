"""The robot control loop: :class:`SearchRuntime` wraps a :class:`~get_jax.search.agent.SearchAgent`
so that the robot's control thread never waits for the map update or the model.

``runtime.step(observation) -> Command`` is the control-loop call. It validates the observation,
hands it to the decision worker and returns at once with the *current* command.

**The decision worker.** One daemon thread runs the decision cycle (``SearchAgent.act``:
perception, octomap, roadmap, ESDF, the strategy and its proposer calls, motion planning) on the
newest observation. The hand-off is a single slot, *latest wins*: an observation that arrives
while a decision runs replaces any older one still waiting (counted as ``dropped_stale``), so the
worker always decides on the freshest data. Each finished decision publishes its command (a
time-indexed trajectory, :func:`get_jax.search.motion.reference_at`: the robot's tracker follows
it in absolute time while the next decision runs), its record, and a copy of the local obstacle
window it was planned on. The proposer's per-decision wall budget is the proposer config's
``decision_budget_s`` (``dout.loop.LoopConfig``; ``RuntimeConfig.decision_budget_s`` overrides
it); the decision loop falls back to the Evaluator's default order when the budget runs out.

**The watchdog** runs on every ``step`` / :meth:`~SearchRuntime.current_command` /
:meth:`~SearchRuntime.status` call, with ``now`` from the runtime's clock (the time base of
``Observation.time_s``: ROS time on a robot). It trips when

- ``sensor_stale``: no fresh (accepted) observation for ``sensor_timeout_s``;
- ``decision_stalled``: the running decision started more than ``decision_timeout_s`` ago (a
  model that hangs past its budget, a stuck kernel), or no decision has finished within
  ``decision_timeout_s`` of the first observation;
- ``fault``: a decision raised (the agent is then in an unknown state and gets no more
  observations; ``status()["error"]`` says what happened).

While tripped it *keeps* the last command if it is still safe: a trajectory whose reference
lies ahead of ``now`` (its last sample is later than ``now``) and whose remaining samples all lie
on known-free cells of the local obstacle window that trajectory was planned on. Otherwise it
returns a stop command (``Command.stop``; velocity commands such as the recovery back-off are
never kept). The returned command's ``reason`` starts with ``watchdog keep (<why>)`` or
``watchdog stop (<why>)``. Before the first decision has finished the runtime returns a stop
command (``reason`` ``"starting: no decision yet"``); the first decision also compiles the
kernels, so the robot stands still for that long.

**Bad input** never reaches the maps. ``step`` rejects (and counts, with the reason in
``status()["last_reject"]``) an observation that is not an :class:`~get_jax.types.Observation`,
whose ``time_s`` is not finite, is earlier than the last accepted one ("time went backwards") or
equal to it ("duplicate time"), whose pose is not a finite (3,) position and finite yaw, whose
points are not (N, 3), whose panorama is not (H, W, 3) uint8 with an (H, W) integer mask of class
ids in ``[-1, K-1]``, or whose ``T_world_camera`` is not a finite (4, 4). A rejected observation
changes nothing; the call returns the current command (under the watchdog's rules). Masked, not
rejected: non-finite LiDAR points (dropped by the map stack; counted in ``nonfinite_points``)
and detections with a non-finite position or range (dropped; ``bad_detections``).

**Synchronous mode** (``RuntimeConfig.synchronous``): every accepted observation runs the
decision cycle inline and ``step`` returns exactly what ``SearchAgent.act`` returned;
deterministic, for bag replay and tests. An exception of the cycle is recorded and re-raised.
Without a clock the synchronous runtime's ``now`` is the last accepted observation's time.

**Shutdown.** :meth:`~SearchRuntime.close` (or leaving the ``with`` block) stops the worker and
joins it for at most ``shutdown_timeout_s``; a worker stuck in a model call is left behind (it
is a daemon thread, so the process can still exit, and its late result is discarded) and
``status()["shutdown"]`` records that. ``close`` is idempotent; after it ``step`` returns stop
commands (``reason`` ``"closed"``).

This module imports neither the simulator nor Hydra nor the experiments.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from get_jax.config import config_dict
from get_jax.mapping.grid2d import FREE
from get_jax.search.motion import reference_at
from get_jax.search.strategy import SearchTask
from get_jax.types import Command, Detection, Observation

__all__ = [
    "RuntimeConfig",
    "RuntimeStateError",
    "SearchRuntime",
    "decision_summary",
    "trajectory_still_safe",
]


class RuntimeStateError(RuntimeError):
    """The runtime cannot do what was asked (closed, or the worker is stalled on reset)."""


@dataclasses.dataclass(frozen=True)
class RuntimeConfig:
    """How the runtime runs the agent (an optional ``runtime`` node of the config)."""

    synchronous: bool = False  # True: run the decision cycle inline in step() (replay, tests)
    sensor_timeout_s: float = 1.0  # no fresh observation for this long: watchdog (sensor time)
    decision_timeout_s: float | None = None  # a decision running longer: watchdog; None: below
    decision_margin_s: float = 10.0  # default decision_timeout_s = budget (or 20 s) + this
    decision_budget_s: float | None = None  # proposer wall budget per decision; None: config's
    shutdown_timeout_s: float = 2.0  # close() waits this long for the worker, s (wall)

    def __post_init__(self) -> None:
        for name in ("sensor_timeout_s", "decision_margin_s", "shutdown_timeout_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"runtime.{name} must be finite and >= 0, got {v}")
        for name in ("decision_timeout_s", "decision_budget_s"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ValueError(f"runtime.{name} must be null or finite and > 0, got {v}")

    @staticmethod
    def from_config(cfg: Mapping[str, Any] | RuntimeConfig | None) -> RuntimeConfig:
        if isinstance(cfg, RuntimeConfig):
            return cfg
        return RuntimeConfig(**config_dict(RuntimeConfig, cfg, "runtime"))


# ----------------------------------------------------------------------------- helpers


def _local_snapshot(agent: Any) -> tuple[np.ndarray, np.ndarray, float] | None:
    """(values (X, Y) int8 copy, origin (2,) float64, resolution_m) of the agent's local window."""
    g = getattr(agent.maps, "local", None)
    if g is None:
        return None
    return (
        np.array(g.values, np.int8, copy=True),
        np.asarray(g.origin_xy_m, np.float64).copy(),
        float(g.resolution_m),
    )


def trajectory_still_safe(
    cmd: Command | None,
    now_s: float,
    grid: tuple[np.ndarray, np.ndarray, float] | None,
) -> tuple[bool, str]:
    """Whether the watchdog may keep ``cmd`` at ``now_s``: ``(ok, why not)``.

    ``cmd`` must be a trajectory command whose last sample (at ``t0_s + (K-1) dt_s``) is later
    than ``now_s``, and every remaining reference point (the point at ``now_s`` and the samples
    after it) must lie on a FREE cell of ``grid`` = ``(values [ix, iy] int8, origin_xy_m (2,),
    resolution_m)`` (cell centre ``origin + (index + 0.5) * resolution``); unknown, occupied and
    out-of-window cells are not known-free.
    """
    if cmd is None:
        return False, "no command"
    if cmd.stop or cmd.trajectory_xy_m is None or len(cmd.trajectory_xy_m) == 0:
        return False, "not a trajectory"
    traj = np.asarray(cmd.trajectory_xy_m, np.float64)
    times = cmd.t0_s + cmd.dt_s * np.arange(len(traj))
    if not times[-1] > now_s:
        return False, "trajectory ended"
    if grid is None:
        return False, "no map"
    here = reference_at(cmd, now_s)
    pts = np.concatenate([here[None], traj[times > now_s]], 0)
    values, origin, res = grid
    cells = np.floor((pts - origin) / res).astype(np.int64)
    nx, ny = values.shape
    inside = (cells[:, 0] >= 0) & (cells[:, 0] < nx) & (cells[:, 1] >= 0) & (cells[:, 1] < ny)
    if not inside.all():
        return False, "leaves the map window"
    if not np.all(values[cells[:, 0], cells[:, 1]] == FREE):
        return False, "not known-free"
    return True, ""


def _ranking(record: Mapping[str, Any]) -> list[int] | None:
    rec = record.get("dout") or (record.get("reasoning") or {}).get("dout")
    return None if not rec else [int(i) for i in rec["ranking"]]


def _command_dict(cmd: Command) -> dict[str, Any]:
    traj = cmd.trajectory_xy_m
    return {
        "time_s": float(cmd.time_s),
        "stop": bool(cmd.stop),
        "v_mps": float(cmd.v_mps),
        "omega_radps": float(cmd.omega_radps),
        "t0_s": float(cmd.t0_s),
        "dt_s": float(cmd.dt_s),
        "trajectory_xy_m": None if traj is None else np.asarray(traj, np.float64).tolist(),
        "reason": cmd.reason,
    }


def decision_summary(record: Mapping[str, Any], cmd: Command) -> dict[str, Any]:
    """The replay-comparable part of one decision: ``decision``, ``time_s``, ``pose``, ``mode``,
    ``goal_xy_m``, ``ranking`` (D*, reasoning decisions only, else None), ``llm``, ``plan``
    (found / reason / path length) and ``command`` (the full command as plain lists). No wall
    times. JSON round-trips it exactly (floats are written with ``repr``)."""
    plan = dict(record.get("plan") or {})
    return {
        "decision": int(record["decision"]),
        "time_s": float(record["time_s"]),
        "pose": [float(v) for v in record["pose"]],
        "mode": str(record["mode"]),
        "goal_xy_m": record.get("goal_xy_m"),
        "ranking": _ranking(record),
        "llm": bool(record.get("llm", False)),
        "plan": {k: plan.get(k) for k in ("found", "reason", "path_length_m")},
        "command": _command_dict(cmd),
    }


def _float_ok(x: Any) -> bool:
    try:
        return math.isfinite(float(x))
    except (TypeError, ValueError):
        return False


# ----------------------------------------------------------------------------- the runtime


class SearchRuntime:
    """The robot runtime (module docstring).

    Args:
      cfg: the resolved main-job config (a plain dict, e.g. a bundle's ``config``).
      class_names: the K semantic classes (index = label id of the panorama mask).
      origin_xy_m, size_m: the world rectangle the robot may search, (2,) each, world metres.
      task: what to search for (``SearchTask``); :meth:`reset` starts another.
      store: the task-map store; None: built from ``cfg["memory"]`` with ``task_map_path``
        (None: kept in memory, never saved).
      proposer: the model (None: built from ``cfg["proposer"]``).
      seed, identify_range_m, success_radius_m: as ``get_jax.search.factory.make_agent``.
      runtime: :class:`RuntimeConfig` (or its dict); None: ``cfg["runtime"]`` if present.
      clock: ``() -> now`` in the time base of ``Observation.time_s`` (default ``time.time``,
        ROS wall time; synchronous mode without a clock: the last observation's time).
      kernels: exported kernels replacing the in-process jitted ones (``from_bundle``).
    """

    def __init__(
        self,
        cfg: Mapping[str, Any],
        class_names: Sequence[str],
        origin_xy_m: Any,
        size_m: Any,
        task: SearchTask,
        *,
        store: Any = None,
        task_map_path: str | Path | None = None,
        proposer: Any = None,
        seed: int = 0,
        identify_range_m: float | None = None,
        success_radius_m: float | None = None,
        runtime: RuntimeConfig | Mapping[str, Any] | None = None,
        clock: Callable[[], float] | None = None,
        kernels: Mapping[str, Callable] | None = None,
    ):
        from get_jax.memory.store import TaskMapStore
        from get_jax.search.factory import make_agent

        rcfg = RuntimeConfig.from_config(runtime if runtime is not None else cfg.get("runtime"))
        cfg = dict(cfg)
        cfg.pop("runtime", None)
        if rcfg.decision_budget_s is not None and cfg.get("proposer") is not None:
            cfg["proposer"] = {**dict(cfg["proposer"]), "decision_budget_s": rcfg.decision_budget_s}
        if store is None:
            store = TaskMapStore.from_config({**dict(cfg["memory"]), "path": task_map_path})
        kw: dict[str, Any] = {}
        if kernels is not None:
            kw["kernels"] = kernels
        agent = make_agent(
            cfg, class_names, origin_xy_m, size_m, store, proposer, seed,
            identify_range_m=identify_range_m, success_radius_m=success_radius_m, **kw,
        )  # fmt: skip
        self._setup(agent, task, rcfg, clock)
        self.config_dict = cfg

    @classmethod
    def from_agent(
        cls,
        agent: Any,
        task: SearchTask,
        *,
        runtime: RuntimeConfig | Mapping[str, Any] | None = None,
        clock: Callable[[], float] | None = None,
    ) -> SearchRuntime:
        """Wrap an agent that is already built (e.g. ``sim.runner.build_agent``)."""
        self = cls.__new__(cls)
        self._setup(agent, task, RuntimeConfig.from_config(runtime), clock)
        self.config_dict = None
        return self

    @classmethod
    def from_config(
        cls,
        cfg: Mapping[str, Any],
        world: Mapping[str, Any],
        task: SearchTask,
        **kwargs: Any,
    ) -> SearchRuntime:
        """From a config and a world dict ``{origin_xy_m, size_m, class_names,
        identify_range_m?, success_radius_m?}`` (the bundle's ``world``)."""
        return cls(
            cfg, world["class_names"], world["origin_xy_m"], world["size_m"], task,
            identify_range_m=world.get("identify_range_m"),
            success_radius_m=world.get("success_radius_m"), **kwargs,
        )  # fmt: skip

    @classmethod
    def from_bundle(
        cls,
        path: str | Path,
        task: SearchTask,
        *,
        task_map_path: str | Path | None = None,
        **kwargs: Any,
    ) -> SearchRuntime:
        """From an export bundle folder (``get-export``): its resolved config, world, task
        maps and exported kernels; no Hydra, no experiment code. The bundle's task maps are
        read; with ``task_map_path`` they are copied there first (if that file does not exist
        yet) and the runtime saves its successes there, else they stay in memory (a bundle is
        never written to). Raises ``get_jax.runtime.bundle.BundleError`` for a bad bundle."""
        from get_jax.memory.store import TaskMapStore
        from get_jax.runtime.bundle import load_bundle

        b = load_bundle(path)
        mem = dict(b.config["memory"])
        src = b.task_maps_path
        if task_map_path is not None:
            dst = Path(task_map_path)
            if src is not None and not dst.exists():
                from get_jax.io import atomic_write_bytes

                atomic_write_bytes(dst, Path(src).read_bytes())
            store = TaskMapStore.from_config({**mem, "path": str(dst)})
        else:
            store = TaskMapStore.from_config({**mem, "path": None if src is None else str(src)})
            store.path = None  # loaded from the bundle, never saved into it
        return cls.from_config(b.config, b.world, task, store=store, kernels=b.kernels, **kwargs)

    # ------------------------------------------------------------------ set-up
    def _setup(self, agent: Any, task: SearchTask, rcfg: RuntimeConfig, clock) -> None:
        self.agent = agent
        self.config = rcfg
        self.synchronous = bool(rcfg.synchronous)
        self._clock = clock
        reasoning = getattr(agent.strategy, "reasoning", None)
        budget = None if reasoning is None else reasoning.loop_config.decision_budget_s
        self.decision_budget_s = budget
        self.decision_timeout_s = (
            rcfg.decision_timeout_s
            if rcfg.decision_timeout_s is not None
            else (budget if budget is not None else 20.0) + rcfg.decision_margin_s
        )
        self._cond = threading.Condition()
        self._agent_lock = threading.Lock()  # held by whoever runs agent.act / reset
        self._closing = False
        self._closed = False
        self._thread: threading.Thread | None = None
        self._shutdown: dict[str, Any] | None = None
        self._episode = 0  # reset() count: an observation taken before a reset is not decided
        self._reset_state()
        self.agent.reset(task)
        self.task = task
        if not self.synchronous:
            self._thread = threading.Thread(
                target=self._worker, name="get-jax-decision", daemon=True
            )
            self._thread.start()

    def _reset_state(self) -> None:
        self._pending: Observation | None = None
        self._last_time_s: float | None = None  # last accepted observation time
        self._first_time_s: float | None = None  # first accepted observation (sensor time)
        self._first_now: float | None = None  # clock when it arrived
        self._in_flight_since: float | None = None  # clock when the running decision began
        self._command: Command | None = None  # last decision's command
        self._grid: tuple[np.ndarray, np.ndarray, float] | None = None
        self._last_decision_time_s: float | None = None  # observation time of the last decision
        self._last_decision_now: float | None = None
        self._error: str | None = None
        self._last_reject: str | None = None
        self._watchdog = {"state": "ok", "action": "none", "reason": ""}
        self.decisions: list[dict[str, Any]] = []  # decision_summary per finished decision
        self.counters = {
            "steps": 0,
            "accepted": 0,
            "rejected": 0,
            "dropped_stale": 0,
            "decisions": 0,
            "watchdog_keep": 0,
            "watchdog_stop": 0,
            "nonfinite_points": 0,
            "bad_detections": 0,
            "errors": 0,
        }

    def _now(self) -> float:
        if self._clock is not None:
            return float(self._clock())
        if self.synchronous:
            return self._last_time_s if self._last_time_s is not None else 0.0
        return time.time()

    # ------------------------------------------------------------------ validation
    def _check(self, obs: Any) -> tuple[Observation | None, str]:
        """``(observation to use, "")`` or ``(None, why rejected)`` (module docstring)."""
        if not isinstance(obs, Observation):
            return None, f"not an Observation (got {type(obs).__name__})"
        if not _float_ok(obs.time_s):
            return None, f"time_s not finite: {obs.time_s!r}"
        pose = obs.pose
        try:
            pos = np.asarray(pose.position_m, np.float64)
            yaw_ok = _float_ok(pose.yaw_rad)
        except (AttributeError, TypeError, ValueError):
            return None, "pose: not a Pose"
        if pos.shape != (3,) or not np.all(np.isfinite(pos)) or not yaw_ok:
            return None, f"pose not finite (3,) + yaw: {pos.tolist()}, {pose.yaw_rad!r}"
        pts = np.asarray(obs.points_world)
        if pts.ndim != 2 or pts.shape[1] != 3 or pts.dtype.kind != "f":
            return None, f"points_world must be (N, 3) float, got {pts.shape} {pts.dtype}"
        rgb, mask = np.asarray(obs.panorama_rgb), np.asarray(obs.panorama_mask)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8 or rgb.size == 0:
            return None, f"panorama_rgb must be (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}"
        if mask.shape != rgb.shape[:2] or mask.dtype.kind not in "iu":
            return None, (
                f"panorama_mask must be (H, W) = {rgb.shape[:2]} integer, "
                f"got {mask.shape} {mask.dtype}"
            )
        k = len(self.agent.maps.class_names)
        lo, hi = int(mask.min()), int(mask.max())
        if lo < -1 or hi > k - 1:
            return None, f"panorama_mask class ids in [{lo}, {hi}], want [-1, {k - 1}]"
        T = obs.T_world_camera
        if T is not None:
            T = np.asarray(T)
            if T.shape != (4, 4) or not np.all(np.isfinite(T)):
                return None, f"T_world_camera must be a finite (4, 4), got {T.shape}"
        t = float(obs.time_s)
        last = self._last_time_s
        if last is not None and t < last:
            return None, f"time went backwards: {t!r} s after {last!r} s"
        if last is not None and t == last:
            return None, f"duplicate time: {t!r} s"
        good = tuple(
            d
            for d in obs.detections
            if isinstance(d, Detection)
            and np.asarray(d.position_world_m).shape == (3,)
            and np.all(np.isfinite(np.asarray(d.position_world_m, np.float64)))
            and _float_ok(d.range_m)
        )
        n_bad = len(obs.detections) - len(good)
        with self._cond:
            self.counters["nonfinite_points"] += int(np.sum(~np.all(np.isfinite(pts), axis=1)))
            self.counters["bad_detections"] += n_bad
        if n_bad:
            obs = dataclasses.replace(obs, detections=good)
        return obs, ""

    # ------------------------------------------------------------------ the cycle
    def _decide(self, obs: Observation) -> tuple[Command, dict[str, Any], Any]:
        cmd = self.agent.act(obs)
        rec = self.agent.records[-1]
        return cmd, decision_summary(rec, cmd), _local_snapshot(self.agent)

    def _publish(self, obs: Observation, cmd: Command, summary: dict, grid: Any) -> None:
        self._command = cmd
        self._grid = grid
        self._last_decision_time_s = float(obs.time_s)
        self._last_decision_now = self._now()
        self.decisions.append(summary)
        self.counters["decisions"] += 1

    def _worker(self) -> None:
        while True:
            with self._cond:
                while self._pending is None and not self._closing:
                    self._cond.wait()
                if self._closing:
                    return
                obs, self._pending = self._pending, None
                self._in_flight_since = self._now()
                episode = self._episode
            err, stale = None, False
            try:
                with self._agent_lock:
                    stale = episode != self._episode  # reset() ran in between: not this task's
                    if not stale:
                        cmd, summary, grid = self._decide(obs)
            except BaseException as e:  # noqa: BLE001 - recorded; the runtime goes to fault
                err = e
            with self._cond:
                self._in_flight_since = None
                if self._closing:
                    return  # a late result after close() is discarded
                if stale:
                    continue
                if err is not None:
                    self._error = f"{type(err).__name__}: {err}"
                    self.counters["errors"] += 1
                    return
                self._publish(obs, cmd, summary, grid)

    # ------------------------------------------------------------------ control calls
    def step(self, observation: Observation) -> Command:
        """Hand in the newest observation; returns the command to follow now (module
        docstring). Never waits for a decision unless ``synchronous``."""
        with self._cond:
            self.counters["steps"] += 1
            if self._closed:
                return Command(time_s=self._now(), stop=True, reason="closed")
        obs, why = self._check(observation)
        with self._cond:
            if obs is not None and self._error is not None:
                obs, why = None, "runtime fault: " + self._error
            if obs is None:
                self.counters["rejected"] += 1
                self._last_reject = why
                return self._current_locked()
            self.counters["accepted"] += 1
            self._last_time_s = float(obs.time_s)
            if self._first_time_s is None:
                self._first_time_s, self._first_now = float(obs.time_s), self._now()
            if not self.synchronous:
                if self._pending is not None:
                    self.counters["dropped_stale"] += 1
                self._pending = obs
                self._cond.notify_all()
                return self._current_locked()
        with self._agent_lock:  # synchronous: the cycle inline
            try:
                cmd, summary, grid = self._decide(obs)
            except BaseException as e:
                with self._cond:
                    self._error = f"{type(e).__name__}: {e}"
                    self.counters["errors"] += 1
                raise
        with self._cond:
            self._publish(obs, cmd, summary, grid)
            self._watchdog = {"state": "ok", "action": "none", "reason": ""}
        return cmd

    def current_command(self) -> Command:
        """The command to follow now without handing in an observation (e.g. a control loop
        running faster than the sensors); the watchdog applies."""
        with self._cond:
            if self._closed:
                return Command(time_s=self._now(), stop=True, reason="closed")
            return self._current_locked()

    def _current_locked(self, count: bool = True) -> Command:
        now = self._now()
        why = self._trip_reason(now)
        cmd = self._command
        if not why:
            self._watchdog = {"state": "ok", "action": "none", "reason": ""}
            if cmd is None:
                return Command(time_s=now, stop=True, reason="starting: no decision yet")
            return cmd
        ok, not_ok = trajectory_still_safe(cmd, now, self._grid)
        if ok:
            self.counters["watchdog_keep"] += int(count)
            self._watchdog = {"state": why, "action": "keep", "reason": why}
            return dataclasses.replace(cmd, reason=f"watchdog keep ({why}): {cmd.reason}")
        self.counters["watchdog_stop"] += int(count)
        self._watchdog = {"state": why, "action": "stop", "reason": f"{why}; {not_ok}"}
        return Command(time_s=now, stop=True, reason=f"watchdog stop ({why}): {not_ok}")

    def _trip_reason(self, now: float) -> str:
        if self._error is not None:
            return "fault"
        if self._last_time_s is None:
            return ""  # nothing seen yet: "starting" (stop), not a watchdog case
        if now - self._last_time_s > self.config.sensor_timeout_s:
            return "sensor_stale"
        if self._in_flight_since is not None:
            if now - self._in_flight_since > self.decision_timeout_s:
                return "decision_stalled"
        elif self._command is None and self._first_now is not None and not self.synchronous:
            if now - self._first_now > self.decision_timeout_s:
                return "decision_stalled"
        return ""

    def status(self) -> dict[str, Any]:
        """What the runtime is doing: ``mode`` (``starting``, ``running``, ``watchdog_keep``,
        ``watchdog_stop``, ``fault``, ``closed``), ``watchdog`` {state, action, reason},
        ``agent_mode`` (the strategy's last mode), ``last_observation_time_s``,
        ``last_decision_time_s`` (observation time of the last finished decision),
        ``decision_age_s`` and ``decision_in_flight_s`` (clock time), ``counters``,
        ``last_reject``, ``error``, ``shutdown``, ``decision_budget_s``,
        ``decision_timeout_s``, ``synchronous``."""
        with self._cond:
            now = self._now()
            if not self._closed:
                self._current_locked(count=False)
                wd = dict(self._watchdog)
            else:
                wd = {"state": "closed", "action": "stop", "reason": "closed"}
            if self._closed:
                mode = "closed"
            elif self._error is not None:
                mode = "fault"
            elif wd["action"] in ("keep", "stop"):
                mode = "watchdog_" + wd["action"]
            elif self._command is None:
                mode = "starting"
            else:
                mode = "running"
            return {
                "mode": mode,
                "synchronous": self.synchronous,
                "watchdog": wd,
                "agent_mode": getattr(self.agent, "last_mode", ""),
                "last_observation_time_s": self._last_time_s,
                "last_decision_time_s": self._last_decision_time_s,
                "decision_age_s": None
                if self._last_decision_now is None
                else now - self._last_decision_now,
                "decision_in_flight_s": None
                if self._in_flight_since is None
                else now - self._in_flight_since,
                "counters": dict(self.counters),
                "last_reject": self._last_reject,
                "error": self._error,
                "shutdown": None if self._shutdown is None else dict(self._shutdown),
                "decision_budget_s": self.decision_budget_s,
                "decision_timeout_s": self.decision_timeout_s,
            }

    # ------------------------------------------------------------------ episodes
    def reset(self, task: SearchTask, timeout_s: float | None = None) -> None:
        """Start a new task (the maps are kept). Waits for a running decision to finish (at
        most ``timeout_s``, default ``decision_timeout_s``); raises :class:`RuntimeStateError` when
        the worker is stalled or the runtime is closed."""
        if self._closed:
            raise RuntimeStateError("the runtime is closed")
        wait = self.decision_timeout_s if timeout_s is None else float(timeout_s)
        if not self._agent_lock.acquire(timeout=wait):
            raise RuntimeStateError(f"reset: the decision worker is stalled for more than {wait} s")
        try:
            with self._cond:
                decisions, counters, error = self.decisions, self.counters, self._error
                self._reset_state()
                self._episode += 1
                self._error = error
                self.counters = counters
                self.decisions = decisions
                self.agent.reset(task)
                self.task = task
        finally:
            self._agent_lock.release()

    def record_success(self, target_xyz_m: np.ndarray, size_m: float) -> bool:
        """After a successful search: update and save the task map (``SearchAgent``)."""
        with self._agent_lock:
            return self.agent.record_success(target_xyz_m, size_m)

    # ------------------------------------------------------------------ shutdown
    def close(self) -> dict[str, Any]:
        """Stop and join the worker (at most ``shutdown_timeout_s``); idempotent. Returns the
        shutdown record ``{joined, waited_s, abandoned}``."""
        with self._cond:
            if self._closed:
                return dict(self._shutdown)
            self._closing = True
            self._closed = True
            self._cond.notify_all()
        t0 = time.monotonic()
        th = self._thread
        if th is not None:
            th.join(timeout=self.config.shutdown_timeout_s)
        joined = th is None or not th.is_alive()
        rec = {
            "joined": joined,
            "waited_s": round(time.monotonic() - t0, 3),
            "abandoned": not joined,
            "note": "" if joined else "worker still in a decision (daemon thread left behind)",
        }
        with self._cond:
            self._shutdown = rec
        return dict(rec)

    @property
    def closed(self) -> bool:
        return self._closed

    def __enter__(self) -> SearchRuntime:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
