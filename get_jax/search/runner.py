"""Runs search episodes against the simulator and writes their metrics and pictures.

This is the only module of ``get_jax.search`` that imports the simulator (DESIGN §2).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from get_jax.sim.camera import CameraSpec
from get_jax.sim.detector import DetectorSpec
from get_jax.sim.episode import Episode, LatencySpec
from get_jax.sim.lidar import LidarSpec
from get_jax.sim.robot import RobotSpec
from get_jax.sim.scene import generate
from get_jax.sim.scene_spec import SceneSpec


def build_episode(cfg: Mapping[str, Any], seed: int) -> Episode:
    """An :class:`~get_jax.sim.episode.Episode` from the composed config's ``scene`` and
    ``sensor.{lidar,camera,detector,robot,latency}`` nodes; the world is generated from
    ``seed``. ``run.time_budget_s`` (if set) overrides the scene's budget."""
    scene_cfg = dict(cfg["scene"])
    budget = (cfg.get("run") or {}).get("time_budget_s")
    if budget is not None:
        scene_cfg["time_budget_s"] = float(budget)
    scene = generate(SceneSpec.from_config(scene_cfg), int(seed))
    sensor = cfg["sensor"]
    rob = dict(sensor["robot"])
    max_coll = int(rob.pop("max_collisions", 0))
    explore_r = float(rob.pop("explore_radius_m", 15.0))
    return Episode(
        scene,
        lidar=LidarSpec.from_config(dict(sensor["lidar"])),
        camera=CameraSpec.from_config(dict(sensor["camera"])),
        detector=DetectorSpec.from_config(dict(sensor["detector"])),
        robot=RobotSpec.from_config(rob),
        latency=LatencySpec.from_config(dict(sensor["latency"])),
        max_collisions=max_coll,
        explore_radius_m=explore_r,
    )
