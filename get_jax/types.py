"""Plain data types exchanged between the robot (or the simulator) and the agent.

This module is neutral: the agent never imports the simulator, the runtime needs no simulator,
and these types hold NumPy arrays only (no JAX), so they cross process and thread boundaries.
Frames: ``*_world`` is the world frame (z up); yaw is counter-clockwise from +x.
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class Pose:
    """Robot base pose in the world frame."""

    position_m: np.ndarray  # (3,) float64, base position in the world frame
    yaw_rad: float  # heading, counter-clockwise from +x

    def as_se2(self) -> np.ndarray:
        """(3,) ``(x_m, y_m, yaw_rad)``."""
        return np.array([self.position_m[0], self.position_m[1], self.yaw_rad])


@dataclasses.dataclass(frozen=True)
class Detection:
    """One detector report from the panorama.

    ``instance_id`` is set only when the object is *identified* (the target itself, in view,
    unoccluded and within identification range); otherwise only the generic class is known.
    """

    class_name: str  # generic class, e.g. "vehicle", "door"
    position_world_m: np.ndarray  # (3,) float64, estimated object position
    range_m: float  # distance from the sensor
    instance_id: str | None = None  # e.g. "vehicle-17", "A-105" when identified
    half_width_m: float = 0.0  # half the horizontal extent of the visible surface (0: unknown)


@dataclasses.dataclass(frozen=True)
class Observation:
    """What the sensors hand to the agent once per cycle."""

    time_s: float  # sensor time of the scan
    pose: Pose
    points_world: np.ndarray  # (N, 3) float32, LiDAR points in the world frame (finite only)
    panorama_rgb: np.ndarray  # (H, W, 3) uint8, equirectangular, heading at the centre column
    panorama_mask: np.ndarray  # (H, W) int32, semantic class id per pixel (-1 unknown)
    detections: tuple[Detection, ...] = ()
    T_world_camera: np.ndarray | None = None  # (4, 4) camera pose at capture, if not default


@dataclasses.dataclass(frozen=True)
class Command:
    """What the agent asks the base to do until the next command.

    ``trajectory_xy_m`` is a time-parameterised reference ``(K, 2)`` sampled every ``dt_s`` from
    ``t0_s``; a base without a tracker may use ``v_mps``/``omega_radps`` directly.
    """

    time_s: float
    v_mps: float = 0.0
    omega_radps: float = 0.0
    trajectory_xy_m: np.ndarray | None = None  # (K, 2) float64 reference positions
    t0_s: float = 0.0
    dt_s: float = 0.1
    stop: bool = False  # True: brake to a standstill (no safe plan, watchdog, or done)
    reason: str = ""  # why the command is what it is (mode, fallback, watchdog)
