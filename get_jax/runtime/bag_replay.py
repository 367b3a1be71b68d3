"""Record an episode through the runtime as a ROS 2 bag, and replay a bag through a runtime.

**Recording** (:func:`record_episode_bag`). A simulated episode (anything with the simulator's
``Episode`` interface: ``step(command, model_calls=...) -> Observation`` and ``info.done``)
runs through a *synchronous* :class:`~get_jax.runtime.loop.SearchRuntime`. Every observation
is written with :mod:`~get_jax.runtime.rosbag_io` (PointCloud2, Image, Odometry,
Detection3DArray, ``/tf``, ``/clock``, and ``/tf_static`` from the config's sensor extrinsics,
:func:`sensor_transforms`) as the simulator gave it, and handed to the runtime in the form the
bag gives it back (:func:`bag_observation`: one write-read round trip; a second one would not be
a no-op, since the quaternion round trip of the yaw can move it by one ulp). The decisions
(:func:`~get_jax.runtime.loop.decision_summary`: goal, mode, ranking D*, plan, the full command)
go to a JSONL file beside the bag
(``<bag>.decisions.jsonl``), the task and any caller metadata to ``<bag>.meta.json``.
:func:`record_sim_episode` does all of it from a main-job config (it imports the simulator,
lazily; this module does not).

**Replay** (:func:`replay_bag`) reads the bag with :func:`rosbag_io.iter_observations` and steps a
fresh synchronous runtime (built with the same config, world, task and seed) on each observation.

**Same decisions, exactly.** The live run decides on the observation *as the bag holds it*, so
the replay sees bit-identical inputs and (the kernels being deterministic on one machine, the
simulated proposer seeded) produces the same decisions, compared exactly, floats included. What
the bag changes, and :func:`bag_observation` applies to the live run: ``time_s`` is rounded to
whole nanoseconds (header stamps); the yaw goes through the odometry quaternion
``(0, 0, sin(yaw/2), cos(yaw/2))`` and back (``atan2``: a few 1e-16 rad, wrapped into
(-pi, pi]); ``T_world_camera`` is not stored (None: the map stack uses the configured camera
mount); non-finite points are dropped (the reader drops them); an empty ``instance_id`` reads as
None; a detection's ``range_m`` becomes the distance from the (round-tripped) pose's position to
the detection, since ``Detection3D`` has no range field (the agent does not use the range).
Points stay float32 and images uint8 / int32, bit for bit. A live run on the simulator's raw
observations would differ from the replay by these (tiny) amounts, and the agent's discrete
choices (A* cells, rankings) can flip on them, so the recorder does not do that.

**Bad bags.** Malformed messages, NaN points and time going backwards are handled by the reader
as :mod:`~get_jax.runtime.rosbag_io` documents (skipped with a reason, or dropped and counted, in
the :class:`~get_jax.runtime.rosbag_io.BagReadReport` that ``replay_bag`` fills); a damaged bag
(truncated, corrupt) replays up to the damage and the report's ``stopped`` says where and why; a
bag that cannot be opened raises ``rosbag_io.BagError``. Whatever reaches the runtime is checked
again by ``SearchRuntime.step``: an observation it rejects (e.g. mask class ids outside the
config's classes) changes nothing, replay goes on, and the rejection is listed in the report's
``rejected`` with the runtime's reason.
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

import numpy as np

from get_jax.geometry import rpy_to_rotation3
from get_jax.io import atomic_write_text
from get_jax.runtime import rosbag_io as rb
from get_jax.runtime.loop import SearchRuntime
from get_jax.types import Observation

__all__ = [
    "RecordedEpisode",
    "bag_observation",
    "decisions_path_for",
    "meta_path_for",
    "read_decisions",
    "record_episode_bag",
    "record_sim_episode",
    "replay_bag",
    "runtime_for_recording",
    "sensor_transforms",
    "write_decisions",
]


@dataclasses.dataclass(frozen=True)
class RecordedEpisode:
    """What :func:`record_episode_bag` wrote."""

    bag_path: Path  # the ROS 2 bag folder
    decisions_path: Path  # JSONL, one decision_summary per line
    meta_path: Path  # JSON: task, runtime counters, caller metadata
    decisions: list[dict[str, Any]]  # the live decisions (as in the JSONL)
    observations: int  # observations written to the bag


def decisions_path_for(bag_path: str | os.PathLike[str]) -> Path:
    """``<bag>.decisions.jsonl`` beside the bag folder."""
    p = Path(bag_path)
    return p.with_name(p.name + ".decisions.jsonl")


def meta_path_for(bag_path: str | os.PathLike[str]) -> Path:
    """``<bag>.meta.json`` beside the bag folder."""
    p = Path(bag_path)
    return p.with_name(p.name + ".meta.json")


def sensor_transforms(
    camera_cfg: Mapping[str, Any], topics: rb.BagTopics | None = None
) -> dict[str, np.ndarray]:
    """``{lidar frame: T_base_lidar, camera frame: T_base_camera}`` (4, 4) float64 from the
    ``perception.camera`` config node (``lidar_xyz_m``, ``lidar_rpy_rad``,
    ``lidar_camera_xyz_m``, ``lidar_camera_rpy_rad``; ``T_base_camera = T_base_lidar @
    T_lidar_camera``, as ``perception.panorama.camera_params_from_config``), for the bag's
    ``/tf_static``."""
    tp = topics or rb.BagTopics()

    def transform(xyz: Any, rpy: Any) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = rpy_to_rotation3(*map(float, rpy))
        T[:3, 3] = np.asarray(xyz, np.float64)
        return T

    T_base_lidar = transform(camera_cfg["lidar_xyz_m"], camera_cfg["lidar_rpy_rad"])
    T_lidar_camera = transform(camera_cfg["lidar_camera_xyz_m"], camera_cfg["lidar_camera_rpy_rad"])
    return {tp.lidar_frame: T_base_lidar, tp.camera_frame: T_base_lidar @ T_lidar_camera}


def bag_observation(obs: Observation, topics: rb.BagTopics | None = None) -> Observation:
    """``obs`` exactly as writing it to a bag and reading it back gives it (module docstring):
    time in whole nanoseconds, yaw through the quaternion, finite float32 points, no
    ``T_world_camera``, empty instance ids as None, detection ranges from the pose."""
    tp = topics or rb.BagTopics()
    if not np.isfinite(obs.time_s):
        raise ValueError(f"observation time_s must be finite, got {obs.time_s}")
    ns = round(float(obs.time_s) * 1_000_000_000)
    pose = rb.parse_odometry(rb.odometry_msg(obs.pose, ns, tp.world_frame, tp.base_frame),
                             tp.world_frame)  # fmt: skip
    pts = np.asarray(obs.points_world, np.float32).reshape(-1, 3)
    pts = np.ascontiguousarray(pts[np.all(np.isfinite(pts), axis=1)])
    dets = rb.parse_detections(
        rb.detections_msg(obs.detections, ns, tp.world_frame), tp.world_frame, pose.position_m
    )
    return Observation(
        time_s=ns / 1_000_000_000,
        pose=pose,
        points_world=pts,
        panorama_rgb=np.ascontiguousarray(obs.panorama_rgb, np.uint8),
        panorama_mask=np.ascontiguousarray(obs.panorama_mask, np.int32),
        detections=dets,
        T_world_camera=None,
    )


def _jsonable(x: Any) -> Any:
    return json.loads(
        json.dumps(x, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))
    )


def write_decisions(path: str | os.PathLike[str], decisions: list[dict[str, Any]]) -> Path:
    """The decisions as JSONL (atomically)."""
    return atomic_write_text(
        Path(path), "".join(json.dumps(_jsonable(d)) + "\n" for d in decisions)
    )


def read_decisions(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The decisions of a JSONL file written by :func:`write_decisions`."""
    lines = Path(path).read_text().splitlines()
    return [json.loads(line) for line in lines if line.strip()]


def _require_synchronous(runtime: SearchRuntime, what: str) -> None:
    if not runtime.synchronous:
        raise ValueError(
            f"{what} needs a synchronous runtime (RuntimeConfig(synchronous=True)): an "
            "asynchronous one drops observations by timing, so its decisions are not reproducible"
        )


def record_episode_bag(
    episode: Any,
    runtime: SearchRuntime,
    bag_path: str | os.PathLike[str],
    first_observation: Observation,
    *,
    max_decisions: int | None = None,
    topics: rb.BagTopics | None = None,
    storage: Literal["sqlite3", "mcap"] = "sqlite3",
    compression: rb.Compression = "none",
    T_base_sensors: Mapping[str, Any] | None = None,
    meta: Mapping[str, Any] | None = None,
) -> RecordedEpisode:
    """Run ``episode`` (already reset; ``first_observation`` is what ``reset`` returned) through
    the synchronous ``runtime`` until the episode is done or ``max_decisions`` decisions were
    made, writing the bag (no half-written bag on error), the decisions JSONL and the meta JSON
    (module docstring). The runtime is left open. ``storage`` and ``compression`` are
    :class:`~get_jax.runtime.rosbag_io.BagWriter`'s; ``T_base_sensors`` (the ``/tf_static``
    extrinsics) defaults to :func:`sensor_transforms` of the runtime config's
    ``perception.camera``."""
    _require_synchronous(runtime, "record_episode_bag")
    if T_base_sensors is None:
        cfg = getattr(runtime, "config_dict", None) or {}
        camera = (cfg.get("perception") or {}).get("camera")
        if camera is None:
            raise ValueError(
                "record_episode_bag: the runtime has no perception.camera config; pass "
                "T_base_sensors (the sensor extrinsics for /tf_static)"
            )
        T_base_sensors = sensor_transforms(camera, topics)
    bag = Path(bag_path)
    n0 = len(runtime.decisions)
    n_obs = 0
    obs = first_observation
    with rb.BagWriter(
        bag, topics, storage=storage, compression=compression, T_base_sensors=T_base_sensors
    ) as writer:
        while not episode.info.done:
            if max_decisions is not None and len(runtime.decisions) - n0 >= max_decisions:
                break
            writer.write(obs)  # as the simulator gave it: the reader applies one round trip
            n_obs += 1
            cmd = runtime.step(bag_observation(obs, topics))  # ... and so does the live run
            obs = episode.step(cmd, model_calls=runtime.agent.last_model_calls)
    decisions = [dict(d) for d in runtime.decisions[n0:]]
    dpath = write_decisions(decisions_path_for(bag), decisions)
    task = runtime.task
    body = {
        "task": None if task is None else dataclasses.asdict(task),
        "observations": n_obs,
        "decisions": len(decisions),
        "runtime_counters": runtime.status()["counters"],
        "meta": dict(meta or {}),
    }
    mpath = atomic_write_text(meta_path_for(bag), json.dumps(_jsonable(body), indent=2))
    return RecordedEpisode(bag, dpath, mpath, read_decisions(dpath), n_obs)


def replay_bag(
    bag_path: str | os.PathLike[str],
    runtime: SearchRuntime,
    *,
    topics: rb.BagTopics | None = None,
    sync_tolerance_s: float = 0.1,
    report: rb.BagReadReport | None = None,
) -> list[dict[str, Any]]:
    """Step the (fresh, synchronous) ``runtime`` on every observation of the bag; returns the
    decisions it made, JSON-normalised like the recorded JSONL. ``report`` (optional) is filled
    with what the reader skipped or dropped, where a damaged bag stopped, and the observations
    the runtime rejected (``report.rejected``; replay goes on after them). Raises
    ``rosbag_io.BagError`` for a bag that cannot be opened."""
    _require_synchronous(runtime, "replay_bag")
    rep = report if report is not None else rb.BagReadReport()
    n0 = len(runtime.decisions)
    rejected = None
    for obs in rb.iter_observations(
        bag_path, topics, sync_tolerance_s=sync_tolerance_s, report=rep
    ):
        if rejected is None:  # (read once the bag is open)
            rejected = runtime.n_rejected
        runtime.step(obs)
        if runtime.n_rejected > rejected:  # the cheap counter, not status() every step
            rejected = runtime.n_rejected
            ns = round(obs.time_s * 1_000_000_000)
            rep.rejected.append(rb.RejectedObservation(ns, str(runtime.last_reject)))
    return _jsonable([dict(d) for d in runtime.decisions[n0:]])


def record_sim_episode(
    cfg: Mapping[str, Any],
    seed: int,
    bag_path: str | os.PathLike[str],
    *,
    max_decisions: int | None = None,
    storage: Literal["sqlite3", "mcap"] = "sqlite3",
    compression: rb.Compression = "none",
) -> RecordedEpisode:
    """Record one simulated episode of the resolved main-job config ``cfg`` (world, task and
    start drawn from ``seed``, as the runner does) through a synchronous runtime. The meta JSON
    holds the seed and the world, so :func:`runtime_for_recording` can rebuild the runtime."""
    from get_jax.sim.runner import build_episode, search_task  # imports the simulator

    episode = build_episode(cfg, int(seed))
    obs = episode.reset(int(seed))
    world = _world_of(episode)
    task = search_task(episode)
    with SearchRuntime.from_config(cfg, world, task, runtime={"synchronous": True},
                                   seed=int(seed)) as rt:  # fmt: skip
        return record_episode_bag(
            episode, rt, bag_path, obs, max_decisions=max_decisions, storage=storage,
            compression=compression,
            meta={"seed": int(seed), "world": world,
                  "success": bool(episode.info.success), "done": bool(episode.info.done)},
        )  # fmt: skip


def _world_of(episode: Any) -> dict[str, Any]:
    w = episode.scene.world
    return {
        "origin_xy_m": [float(v) for v in w.origin_xy_m],
        "size_m": [float(v) for v in w.size_m],
        "class_names": list(episode.scene.class_names),
        "identify_range_m": float(episode.detector.identify_range_m),
        "success_radius_m": float(episode.scene.spec.success_radius_m),
    }


def runtime_for_recording(
    cfg: Mapping[str, Any], bag_path: str | os.PathLike[str], **kwargs: Any
) -> SearchRuntime:
    """A fresh synchronous runtime for replaying a :func:`record_sim_episode` bag: the world,
    task and seed from its meta JSON, the config ``cfg`` (the one it was recorded with)."""
    from get_jax.search.strategy import SearchTask

    body = json.loads(meta_path_for(bag_path).read_text())
    meta = body.get("meta") or {}
    if "world" not in meta or body.get("task") is None:
        raise ValueError(f"{meta_path_for(bag_path)} has no world or task (not a sim recording)")
    kwargs.setdefault("runtime", {"synchronous": True})
    kwargs.setdefault("seed", int(meta.get("seed", 0)))
    return SearchRuntime.from_config(cfg, meta["world"], SearchTask(**body["task"]), **kwargs)
