"""Simulated 360-degree LiDAR like the Livox Mid-360 (360 deg x -7..52 deg, ~20k points at 10 Hz).

Scan pattern: ``n_columns x n_elevation_lines`` rays (``n_columns = ceil(points_per_scan /
n_elevation_lines)``, the first ``points_per_scan`` kept). Each scan shifts the column azimuths by
a golden-ratio phase and jitters every ray's elevation inside its stratum (seeded per scan), so
successive scans cover the field of view non-repetitively, as the Mid-360 does. The sensor is
level (roll = pitch = 0); rays are cast exactly by :mod:`get_jax.sim.raycast`.

Output: world-frame points of the rays that hit something within ``[min_range_m, max_range_m]``,
with Gaussian range noise; misses are dropped, or kept as ``+inf`` rows when ``ros_style_inf``.
Per-point ground-truth class and instance labels come along for tests only.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np

from get_jax.config import config_dict
from get_jax.pytree import spec_dataclass
from get_jax.sim.raycast import cast, lidar_points

GOLDEN = 0.6180339887498949


@spec_dataclass
class LidarSpec:
    """LiDAR model (``configs/sensor/lidar.yaml``)."""

    points_per_scan: int = 20000  # rays per scan (Mid-360 full rate ~ 20k at 10 Hz)
    n_elevation_lines: int = 40  # rays per azimuth column
    min_elevation_deg: float = -7.0  # field of view, sensor frame
    max_elevation_deg: float = 52.0
    min_range_m: float = 0.1  # nearer returns are dropped
    max_range_m: float = 40.0  # Mid-360: 40 m at 10 % reflectivity
    range_noise_std_m: float = 0.02  # Gaussian range noise (0 = exact)
    rate_hz: float = 10.0  # scans per second
    ros_style_inf: bool = False  # keep misses as +inf rows (ROS PointCloud2 style)
    lidar_xyz_m: tuple[float, float, float] = (0.0, 0.0, 0.45)  # mount in the body frame
    lidar_yaw_rad: float = 0.0  # mount yaw in the body frame

    def __post_init__(self) -> None:
        object.__setattr__(self, "lidar_xyz_m", tuple(float(v) for v in self.lidar_xyz_m))
        if self.points_per_scan < 1 or self.n_elevation_lines < 1:
            raise ValueError("points_per_scan and n_elevation_lines must be >= 1")
        if not -90.0 < self.min_elevation_deg < self.max_elevation_deg < 90.0:
            raise ValueError("need -90 < min_elevation_deg < max_elevation_deg < 90")
        if not 0.0 <= self.min_range_m < self.max_range_m:
            raise ValueError(
                f"need 0 <= min_range_m < max_range_m, got {self.min_range_m}, {self.max_range_m}"
            )
        if self.range_noise_std_m < 0 or self.rate_hz <= 0:
            raise ValueError("range_noise_std_m must be >= 0 and rate_hz > 0")
        if self.lidar_xyz_m[2] <= 0:
            raise ValueError("the LiDAR must sit above the ground (lidar_xyz_m[2] > 0)")

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> LidarSpec:
        cfg = config_dict(cls, cfg, "lidar config")
        return cls(**dict(cfg))

    @property
    def n_columns(self) -> int:
        return -(-self.points_per_scan // self.n_elevation_lines)


@dataclasses.dataclass(frozen=True)
class LidarScan:
    points_world: np.ndarray  # (N, 3) float32, world frame (finite; +inf rows in ROS mode)
    labels: np.ndarray  # (N,) int32 ground-truth class (-1 miss), for tests only
    instances: np.ndarray  # (N,) int32 ground-truth instance (-1 none), for tests only
    origin_world_m: np.ndarray  # (3,) float64 sensor position
    time_s: float


def scan_pattern(spec: LidarSpec, scan_index: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Sensor-frame azimuths (C,) and ascending slopes ``tan(elevation)`` (C, R) of one scan."""
    rng = np.random.default_rng([int(seed), int(scan_index), 7])
    c, r = spec.n_columns, spec.n_elevation_lines
    phase = (scan_index * GOLDEN) % 1.0
    az = 2 * np.pi * (np.arange(c) + phase) / c
    lo, hi = np.deg2rad(spec.min_elevation_deg), np.deg2rad(spec.max_elevation_deg)
    el = lo + (np.arange(r)[None, :] + rng.random((c, r))) * ((hi - lo) / r)
    return az, np.tan(el)


def lidar_scan(
    spec: LidarSpec,
    scene,
    pose_xy_yaw: np.ndarray,
    time_s: float,
    scan_index: int = 0,
    seed: int = 0,
) -> LidarScan:
    """One scan from the robot at ``pose_xy_yaw = (x, y, yaw)``, agents at ``time_s``."""
    x, y, yaw = (float(v) for v in pose_xy_yaw)
    mx, my, mz = spec.lidar_xyz_m
    c, s = np.cos(yaw), np.sin(yaw)
    origin = np.array([x + c * mx - s * my, y + s * mx + c * my, mz])
    az_s, slopes = scan_pattern(spec, scan_index, seed)
    az = az_s + yaw + spec.lidar_yaw_rad
    prims = scene.agents.primitives(time_s)
    d, cls, inst, _ = cast(scene.world, origin, az, slopes, spec.max_range_m, prims)
    n = spec.points_per_scan
    if spec.range_noise_std_m > 0:
        noise = np.random.default_rng([int(seed), int(scan_index), 11]).normal(
            0.0, spec.range_noise_std_m, n
        )
    else:
        noise = np.zeros(n)
    pts = np.empty((n, 3), np.float32)
    labels = np.empty(n, np.int32)
    insts = np.empty(n, np.int32)
    k = lidar_points(
        d,
        cls,
        inst,
        az,
        slopes,
        origin,
        noise,
        spec.min_range_m,
        spec.max_range_m,
        n,
        spec.ros_style_inf,
        pts,
        labels,
        insts,
    )
    return LidarScan(pts[:k], labels[:k], insts[:k], origin, float(time_s))
