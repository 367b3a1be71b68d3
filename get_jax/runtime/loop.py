"""The robot control loop: :class:`SearchRuntime` wraps a :class:`~get_jax.search.agent.SearchAgent`
so that the robot's control thread never waits for the map update or the model.

``runtime.step(observation) -> Command`` is the control-loop call. It validates the observation,
hands it to the mapping thread and returns at once with the *current* command.

**The mapping thread** (``RuntimeConfig.mapping_thread``, asynchronous mode) integrates every
accepted scan, in arrival order, into the live maps (``self.maps``, a ``MapStack``) with the one
jitted map step (``search.mapstep``), at the sensor's rate, while the model thinks; it keeps the
newest local window for the watchdog and hands the newest integrated observation to the
decision worker. A queue longer than ``map_queue`` drops its oldest scan (``map_dropped``).

**The decision worker.** One daemon thread runs the decision cycle (``SearchAgent.act``: the
strategy and its proposer calls, motion planning) on the newest integrated observation and a
consistent snapshot of the maps (``MapStack.snapshot``, handed to the agent with
``SearchAgent.use_maps``). The hand-off is a single slot, *latest wins*: an observation that
arrives while a decision runs replaces any older one still waiting (counted as
``dropped_stale``), so the worker always decides on the freshest data. Without the mapping
thread the worker's cycle also integrates the observation it decides on (the scans in between
are not mapped). Each finished decision publishes its command (a
time-indexed trajectory, :func:`get_jax.search.motion.reference_at`: the robot's tracker follows
it in absolute time while the next decision runs), its record, and a copy of the local obstacle
window it was planned on. The proposer's per-decision wall budget is the proposer config's
``decision_budget_s`` (``dout.loop.LoopConfig``; ``RuntimeConfig.decision_budget_s`` overrides
it); the decision loop falls back to the Evaluator's default order when the budget runs out.
A finished decision whose trajectory has already ended is counted (``stale_plans``) and served
as a stop (watchdog ``plan_ended``), never as ``running``.

**The watchdog** runs on every ``step`` / :meth:`~SearchRuntime.current_command` /
:meth:`~SearchRuntime.status` call, with ``now`` from the runtime's clock (the time base of
``Observation.time_s``: ROS time on a robot). It trips when

- ``sensor_stale``: no fresh (accepted) observation for ``sensor_timeout_s``;
- ``decision_stalled``: the running decision started more than ``decision_timeout_s`` ago (a
  model that hangs past its budget, a stuck kernel), or no decision has finished within
  ``decision_timeout_s`` of the first observation;
- ``fault``: the last decision raised (``status()["error"]`` says what happened; the robot is
  stopped, the maps are kept and the next observation is decided; a decision that succeeds
  clears it), or a worker thread died (until :meth:`~SearchRuntime.reset`, which restarts it);
- ``plan_ended``: the last decision's trajectory is over.

While tripped (except for ``fault`` and ``plan_ended``, which always stop) it *keeps* the last
command if it is still safe: a trajectory whose reference lies ahead of ``now`` (its last
sample is later than ``now``) and whose remaining samples all lie on known-free cells of the
newest local obstacle window (with the mapping thread: the last integrated scan's; else the
window that trajectory was planned on). Otherwise it
returns a stop command (``Command.stop``; velocity commands such as the recovery back-off are
never kept). The returned command's ``reason`` starts with ``watchdog keep (<why>)`` or
``watchdog stop (<why>)``. Before the first decision has finished the runtime returns a stop
command (``reason`` ``"starting: no decision yet"``); the first decision also compiles the
kernels, so the robot stands still for that long.

**Bad input** never reaches the maps. ``step`` rejects (and counts, with the reason in
``status()["last_reject"]``) an observation that is not an :class:`~get_jax.types.Observation`,
whose ``time_s`` is not finite, is earlier than the last accepted one ("time went backwards") or
equal to it ("duplicate time"), or stamped more than ``future_skew_s`` ahead of the clock
("stamped in the future": it does not move the runtime's time), whose pose is not a finite (3,)
position and finite yaw or puts the LiDAR outside the map ("pose outside the map"), whose
points are not (N, 3), whose panorama is not (H, W, 3) uint8 with an (H, W) integer mask of class
ids in ``[-1, K-1]``, or whose ``T_world_camera`` is not a finite (4, 4). A rejected observation
changes nothing; the call returns the current command (under the watchdog's rules);
``runtime.n_rejected`` / ``runtime.last_reject`` read the count and reason cheaply. Masked, not
rejected: non-finite LiDAR points (dropped by the map stack; counted in ``nonfinite_points``),
detections with a non-finite position or range (dropped; ``bad_detections``) and scans larger
than the largest point bucket (subsampled evenly to it; ``subsampled``).

**Synchronous mode** (``RuntimeConfig.synchronous``): every accepted observation runs the
decision cycle inline and ``step`` returns exactly what ``SearchAgent.act`` returned;
deterministic, for bag replay and tests. An exception of the cycle is recorded and re-raised
(``fault`` until the next decision succeeds).
Without a clock the synchronous runtime's ``now`` is the last accepted observation's time.

**Shutdown.** :meth:`~SearchRuntime.close` (or leaving the ``with`` block) stops the worker and
joins it for at most ``shutdown_timeout_s``; a worker stuck in a model call is left behind (it
is a daemon thread, so the process can still exit, and its late result is discarded) and
``status()["shutdown"]`` records that. ``close`` is idempotent; after it ``step`` returns stop
commands (``reason`` ``"closed"``).

This module imports neither the simulator nor Hydra nor the experiments.
"""

from __future__ import annotations

import collections
import dataclasses
import math
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from get_jax.config import config_dict
from get_jax.mapping import octomap as om
from get_jax.mapping.grid2d import FREE
from get_jax.search.motion import reference_at
from get_jax.search.strategy import SearchTask
from get_jax.types import Command, Detection, Observation

__all__ = [
    "RuntimeConfig",
    "RuntimeStateError",
    "SearchRuntime",
    "SimulatedClock",
    "bundle_cache_dir",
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
    # an observation stamped more than this ahead of the runtime's clock is rejected, s
    future_skew_s: float = 0.5
    mapping_thread: bool = True  # asynchronous: a mapping thread integrates every scan
    map_queue: int = 64  # scans waiting for the mapping thread at most (older: dropped)

    def __post_init__(self) -> None:
        if int(self.map_queue) < 1:
            raise ValueError(f"runtime.map_queue must be >= 1, got {self.map_queue}")
        for name in ("sensor_timeout_s", "decision_margin_s", "shutdown_timeout_s",
                     "future_skew_s"):  # fmt: skip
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


class SimulatedClock:
    """A clock in simulated time running at wall rate: ``now = start_s + (wall - wall0)``.

    For a runtime fed by a simulator in real time (observation stamps start near 0, far from
    the default ``time.time`` clock): ``SearchRuntime(..., clock=SimulatedClock(obs.time_s))``.
    """

    def __init__(self, start_s: float = 0.0):
        self.start_s = float(start_s)
        self._t0 = time.monotonic()

    def __call__(self) -> float:
        return self.start_s + (time.monotonic() - self._t0)


def bundle_cache_dir(path: str | Path, manifest: Mapping[str, Any] | None = None) -> Path:
    """The persistent compilation cache folder of a bundle: ``<default cache>/bundles/<bundle
    folder name>-<manifest checksum, 12 hex>`` (a bundle is never written to; another export
    gets another folder)."""
    from get_jax.jax_setup import default_cache_dir
    from get_jax.runtime.bundle import manifest_checksum, verify_bundle

    p = Path(path)
    m = manifest if manifest is not None else verify_bundle(p)
    return default_cache_dir() / "bundles" / f"{p.resolve().name}-{manifest_checksum(m)[:12]}"


def _local_snapshot(agent: Any) -> tuple[np.ndarray, np.ndarray, float] | None:
    """(values (X, Y) int8 copy, origin (2,) float64, resolution_m) of the agent's local window."""
    return _local_snapshot_of(agent.maps)


def _plan_ended(cmd: Command | None, now_s: float) -> bool:
    """A trajectory command whose last sample is not later than ``now_s``."""
    if cmd is None or cmd.stop or cmd.trajectory_xy_m is None or len(cmd.trajectory_xy_m) == 0:
        return False
    return not cmd.t0_s + cmd.dt_s * (len(cmd.trajectory_xy_m) - 1) > now_s


def _local_snapshot_of(maps: Any) -> tuple[np.ndarray, np.ndarray, float] | None:
    g = getattr(maps, "local", None)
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
        warmup: bool = True,
        cache_dir: str | Path | None = None,
        **kwargs: Any,
    ) -> SearchRuntime:
        """From an export bundle folder (``get-export``): its resolved config, world, task
        maps and exported kernels; no Hydra, no experiment code. The bundle's task maps are
        read; with ``task_map_path`` they are copied there first (if that file does not exist
        yet) and the runtime saves its successes there, else they stay in memory (a bundle is
        never written to). Raises ``get_jax.runtime.bundle.BundleError`` for a bad bundle.

        Boot: JAX's persistent compilation cache is turned on in the folder the bundle names
        (:func:`bundle_cache_dir`, or ``cache_dir``; if this process already has a cache, that
        one is kept), and with ``warmup`` the map step of every (point bucket, octomap ray
        bucket) pair is compiled (or loaded compiled) before the runtime is returned
        (:meth:`warmup`)."""
        from get_jax.jax_setup import enable_compilation_cache
        from get_jax.memory.store import TaskMapStore
        from get_jax.runtime.bundle import load_bundle, verify_bundle

        manifest = verify_bundle(Path(path))
        want = Path(cache_dir) if cache_dir is not None else bundle_cache_dir(path, manifest)
        try:
            enable_compilation_cache(want)
        except RuntimeError:  # this process already has a cache (tests, an embedding app)
            pass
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
        rt = cls.from_config(b.config, b.world, task, store=store, kernels=b.kernels, **kwargs)
        if warmup:
            rt.warmup()
        return rt

    def warmup(self, panorama_hw: tuple[int, int] | None = None) -> dict[str, Any]:
        """Compile (or load from the persistent cache) the map step of every bucket pair
        (``MapStack.warmup``) so that no live scan stalls on a compile; the maps are unchanged.
        ``panorama_hw`` (H, W) of the masks (default: the config's ``sensor.camera``, else
        ``perception.spec``). Returns ``{"pairs", "seconds"}``; ``status()["warmup"]`` keeps it.
        Call it before the first observation (it holds the mapping lock)."""
        if panorama_hw is None:
            cfg = self.config_dict or {}
            cam = (cfg.get("sensor") or {}).get("camera") or {}
            spec = (cfg.get("perception") or {}).get("spec") or {}
            src = cam if "height_px" in cam else spec
            if "height_px" not in src:
                raise ValueError("warmup: pass panorama_hw (the config names no panorama size)")
            panorama_hw = (int(src["height_px"]), int(src["width_px"]))
        with self._agent_lock, self._map_lock:
            out = self.maps.warmup(panorama_hw)
        self._warmup = {"pairs": [list(p) for p in out["pairs"]], "seconds": out["seconds"]}
        return dict(self._warmup)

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
        self._map_lock = threading.Lock()  # held while the live maps integrate a scan
        self._closing = False
        self._closed = False
        self._thread: threading.Thread | None = None
        self._map_thread: threading.Thread | None = None
        self._shutdown: dict[str, Any] | None = None
        self._episode = 0  # reset() count: an observation taken before a reset is not decided
        # The live maps: the mapping thread integrates every scan into them; each decision
        # runs on a snapshot (MapStack.snapshot). Without the mapping thread the decision
        # cycle integrates the observation it decides on (the agent's own maps).
        self.maps = agent.maps
        self._mapping = (
            not self.synchronous and bool(rcfg.mapping_thread) and hasattr(self.maps, "snapshot")
        )
        self.map_latencies_s: collections.deque[float] = collections.deque(maxlen=4096)
        self._map_queue: collections.deque[tuple[Observation, float]] = collections.deque()
        self._warmup: dict[str, Any] | None = None
        self._reset_state()
        self.agent.reset(task)
        self.task = task
        self._start_threads()

    def _start_threads(self) -> bool:
        """Start the decision worker (and the mapping thread) where they are not alive;
        returns whether one was (re)started."""
        if self.synchronous:
            return False
        started = False
        if self._thread is None or not self._thread.is_alive():
            self._thread = threading.Thread(
                target=self._worker, name="get-jax-decision", daemon=True
            )
            self._thread.start()
            started = True
        if self._mapping and (self._map_thread is None or not self._map_thread.is_alive()):
            self._map_thread = threading.Thread(
                target=self._map_worker, name="get-jax-mapping", daemon=True
            )
            self._map_thread.start()
            started = True
        return started

    def _reset_state(self) -> None:
        self._pending: Observation | None = None
        self._map_queue.clear()
        self._last_time_s: float | None = None  # last accepted observation time
        self._first_time_s: float | None = None  # first accepted observation (sensor time)
        self._first_now: float | None = None  # clock when it arrived
        self._in_flight_since: float | None = None  # clock when the running decision began
        self._command: Command | None = None  # last decision's command
        self._grid: tuple[np.ndarray, np.ndarray, float] | None = None
        self._last_decision_time_s: float | None = None  # observation time of the last decision
        self._last_decision_now: float | None = None
        self._error: str | None = None  # the last decision error (kept for the report)
        self._fault = False  # the last decision raised: stop until one succeeds
        self._dead: str | None = None  # a worker thread died (reset restarts it)
        self._last_reject: str | None = None
        self._last_map_error: str | None = None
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
            "subsampled": 0,
            "integrated": 0,
            "map_dropped": 0,
            "map_errors": 0,
            "stale_plans": 0,
            "worker_restarts": 0,
        }

    def _now(self) -> float:
        if self._clock is not None:
            return float(self._clock())
        if self.synchronous:
            return self._last_time_s if self._last_time_s is not None else 0.0
        return time.time()

    @property
    def n_rejected(self) -> int:
        """Observations rejected so far (cheap: no lock, no status dict; see ``last_reject``)."""
        return self.counters["rejected"]

    @property
    def last_reject(self) -> str | None:
        """Why the last rejected observation was rejected."""
        return self._last_reject

    # ------------------------------------------------------------------ validation
    def _max_points(self) -> int | None:
        """The largest scan the maps take (None: maps without buckets, e.g. a test double)."""
        maps = self.maps
        if not hasattr(maps, "octomap_spec"):
            return None
        return int(min(max(maps.config.point_buckets), max(maps.octomap_spec.buckets)))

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
        if hasattr(self.maps, "octomap_spec"):  # the LiDAR must lie inside the map
            try:
                om.check_origin(
                    self.maps.octomap_spec, self.maps.lidar_origin_world(pos, float(pose.yaw_rad))
                )
            except ValueError as e:
                return None, f"pose outside the map: {e}"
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
        k = len(self.maps.class_names)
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
        if self._clock is not None or not self.synchronous:
            now = self._now()
            if t > now + self.config.future_skew_s:
                return None, (
                    f"stamped in the future: {t!r} s is {t - now:.3f} s ahead of the runtime "
                    f"clock (future_skew_s={self.config.future_skew_s})"
                )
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
        finite = np.all(np.isfinite(pts), axis=1)
        n_finite = int(finite.sum())
        cap = self._max_points()
        over = cap is not None and n_finite > cap
        with self._cond:
            self.counters["nonfinite_points"] += int(pts.shape[0] - n_finite)
            self.counters["bad_detections"] += n_bad
            self.counters["subsampled"] += int(over)
        if n_bad:
            obs = dataclasses.replace(obs, detections=good)
        if over:  # evenly over the scan (its azimuth order), down to the largest bucket
            keep = pts[finite][np.linspace(0, n_finite - 1, cap).round().astype(np.int64)]
            obs = dataclasses.replace(obs, points_world=keep)
        return obs, ""

    # ------------------------------------------------------------------ the cycle
    def _decide(self, obs: Observation) -> tuple[Command, dict[str, Any], Any]:
        if self._mapping:  # decide on a consistent snapshot of the live maps
            with self._map_lock:
                snap = self.maps.snapshot(self._map_lock)
            self.agent.use_maps(snap)
            cmd = self.agent.act(obs, integrate=False)
        else:
            cmd = self.agent.act(obs)
        rec = self.agent.records[-1]
        return cmd, decision_summary(rec, cmd), _local_snapshot(self.agent)

    def _publish(self, obs: Observation, cmd: Command, summary: dict, grid: Any) -> None:
        self._command = cmd
        if not self._mapping:  # else the mapping thread keeps the newest map there
            self._grid = grid
        self._last_decision_time_s = float(obs.time_s)
        self._last_decision_now = self._now()
        self.decisions.append(summary)
        self.counters["decisions"] += 1
        self._fault = False
        if _plan_ended(cmd, self._last_decision_now):
            self.counters["stale_plans"] += 1  # served as a stop (watchdog "plan_ended")

    def _fail(self, err: BaseException) -> None:
        """A decision raised (call under ``_cond``): stop the robot, report, try the next one."""
        self._error = f"{type(err).__name__}: {err}"
        self._fault = True
        self.counters["errors"] += 1

    def _worker(self) -> None:
        try:
            self._worker_loop()
        except BaseException as e:  # noqa: BLE001 - the worker died: reported, reset restarts it
            with self._cond:
                self._in_flight_since = None
                self._dead = f"decision worker died: {type(e).__name__}: {e}"
                self._fault = True

    def _worker_loop(self) -> None:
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
            except Exception as e:  # noqa: BLE001 - reported; the next observation tries again
                err = e
            with self._cond:
                self._in_flight_since = None
                if self._closing:
                    return  # a late result after close() is discarded
                if stale:
                    continue
                if err is not None:
                    self._fail(err)
                    continue
                self._publish(obs, cmd, summary, grid)

    def _map_worker(self) -> None:
        """The mapping thread: every accepted scan into the live maps, in order."""
        try:
            while True:
                with self._cond:
                    while not self._map_queue and not self._closing:
                        self._cond.wait()
                    if self._closing:
                        return
                    obs, t_arrival = self._map_queue.popleft()
                    episode = self._episode
                err = None
                try:
                    with self._map_lock:
                        self.maps.integrate(obs)
                        grid = _local_snapshot_of(self.maps)
                except Exception as e:  # noqa: BLE001 - counted; the next scan goes on
                    err = e
                with self._cond:
                    if self._closing:
                        return
                    if err is not None:
                        self.counters["map_errors"] += 1
                        self._last_map_error = f"{type(err).__name__}: {err}"
                        continue
                    self.counters["integrated"] += 1
                    self.map_latencies_s.append(time.perf_counter() - t_arrival)
                    self._grid = grid  # the watchdog checks against the newest map
                    if episode == self._episode:
                        if self._pending is not None:
                            self.counters["dropped_stale"] += 1
                        self._pending = obs  # the decision worker takes the newest one
                        self._cond.notify_all()
        except BaseException as e:  # noqa: BLE001 - the thread died: reported, reset restarts it
            with self._cond:
                self._dead = f"mapping thread died: {type(e).__name__}: {e}"
                self._fault = True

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
            if obs is None:
                self.counters["rejected"] += 1
                self._last_reject = why
                return self._current_locked()
            self.counters["accepted"] += 1
            self._last_time_s = float(obs.time_s)
            if self._first_time_s is None:
                self._first_time_s, self._first_now = float(obs.time_s), self._now()
            if self._mapping:  # every scan to the mapping thread, in order
                if len(self._map_queue) >= self.config.map_queue:
                    self._map_queue.popleft()
                    self.counters["map_dropped"] += 1
                self._map_queue.append((obs, time.perf_counter()))
                self._cond.notify_all()
                return self._current_locked()
            if not self.synchronous:
                if self._pending is not None:
                    self.counters["dropped_stale"] += 1
                self._pending = obs
                self._cond.notify_all()
                return self._current_locked()
        with self._agent_lock:  # synchronous: the cycle inline
            try:
                cmd, summary, grid = self._decide(obs)
            except Exception as e:
                with self._cond:
                    self._fail(e)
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
        if why in ("fault", "plan_ended"):  # never keep: stop
            ok, not_ok = False, (self._dead or self._error or "") if why == "fault" else not_ok
        if ok:
            self.counters["watchdog_keep"] += int(count)
            self._watchdog = {"state": why, "action": "keep", "reason": why}
            return dataclasses.replace(cmd, reason=f"watchdog keep ({why}): {cmd.reason}")
        self.counters["watchdog_stop"] += int(count)
        self._watchdog = {"state": why, "action": "stop", "reason": f"{why}; {not_ok}"}
        return Command(time_s=now, stop=True, reason=f"watchdog stop ({why}): {not_ok}")

    def _trip_reason(self, now: float) -> str:
        if self._fault or self._dead is not None:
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
        if _plan_ended(self._command, now):
            return "plan_ended"  # its trajectory is over: not "running"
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
            elif self._fault or self._dead is not None:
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
                "error": self._dead or self._error,
                "last_map_error": self._last_map_error,
                "mapping_thread": self._mapping,
                "warmup": self._warmup,
                "map_queue": len(self._map_queue),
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
                self._error = error  # reported until the next decision error; no fault
                self.counters = counters
                self.decisions = decisions
                self.agent.reset(task)
                self.task = task
                if self._start_threads():  # a dead worker (or mapping thread) runs again
                    self.counters["worker_restarts"] += 1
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
        if self._map_thread is not None:
            left = self.config.shutdown_timeout_s - (time.monotonic() - t0)
            self._map_thread.join(timeout=max(left, 0.0))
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
