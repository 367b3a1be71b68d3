"""Simulated panoramic camera: equirectangular RGB + semantic mask, with structured noise.

Pixel geometry is :mod:`get_jax.perception.panorama`'s (``pixel_to_ray``: heading at the centre
column, image left = robot left, elevation +90 deg at the top row); each pixel's colour and label
are those of the first surface its centre ray meets (exact casting, :mod:`get_jax.sim.raycast`).
Every image column is one cast column, so a 720 x 360 panorama costs 720 column walks.

RGB: class colour, a small per-instance tint, face shading and distance haze; sky above.
Mask: class id per pixel, -1 for sky / beyond range. Segmentation noise (``noise_rate``) is
*structured per object*: in each frame an object (an instance, or for unnamed ground such as
roads a ``noise_tile_m`` tile of it) is mislabelled as a whole, to another class, with that
probability, so the map's Bayesian fusion has real work to do.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np

from get_jax.config import config_dict
from get_jax.pytree import spec_dataclass
from get_jax.sim.raycast import cast, shade_panorama
from get_jax.sim.render import class_colors


@spec_dataclass
class CameraSpec:
    """Panoramic camera model (``configs/sensor/camera.yaml``)."""

    width_px: int = 720  # equirectangular columns (paper camera: 2448 x 1224)
    height_px: int = 360  # rows
    n_segments: int = 11  # direction segments (perception PanoramaSpec)
    max_range_m: float = 150.0  # farther surfaces are haze / label -1
    camera_xyz_m: tuple[float, float, float] = (0.0, 0.0, 0.6)  # mount in the body frame
    camera_yaw_rad: float = 0.0  # mount yaw in the body frame
    noise_rate: float = 0.05  # probability an object is mislabelled in a frame
    noise_tile_m: float = 8.0  # tile size that makes unnamed ground regions "objects"
    haze_range_m: float = 200.0  # e-folding distance of the haze

    def __post_init__(self) -> None:
        object.__setattr__(self, "camera_xyz_m", tuple(float(v) for v in self.camera_xyz_m))
        if self.width_px < 1 or self.height_px < 1:
            raise ValueError(f"camera needs a positive size, got {self.width_px}x{self.height_px}")
        if self.max_range_m <= 0 or self.noise_tile_m <= 0 or self.haze_range_m <= 0:
            raise ValueError("max_range_m, noise_tile_m and haze_range_m must be positive")
        if not 0.0 <= self.noise_rate <= 1.0:
            raise ValueError(f"noise_rate must lie in [0, 1], got {self.noise_rate}")
        if self.camera_xyz_m[2] <= 0:
            raise ValueError("the camera must sit above the ground (camera_xyz_m[2] > 0)")

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> CameraSpec:
        cfg = config_dict(cls, cfg, "camera config")
        return cls(**dict(cfg))

    def panorama_spec(self):
        from get_jax.perception.panorama import PanoramaSpec

        return PanoramaSpec(self.width_px, self.height_px, self.n_segments)


@dataclasses.dataclass(frozen=True)
class PanoramaFrame:
    rgb: np.ndarray  # (H, W, 3) uint8
    mask: np.ndarray  # (H, W) int32 class id with segmentation noise (-1 sky)
    mask_true: np.ndarray  # (H, W) int32 ground-truth class id (-1 sky)
    instance: np.ndarray  # (H, W) int32 ground-truth instance id (-1 none)
    range_m: np.ndarray  # (H, W) float32 3-D distance to the surface (inf sky)
    points_world: np.ndarray  # (H, W, 3) float32 hit points (nan sky)
    T_world_camera: np.ndarray  # (4, 4) float64


class PanoramaCamera:
    """Renders panoramas of a scene; pixel rays come from the perception module once."""

    def __init__(self, spec: CameraSpec, class_names: tuple[str, ...]):
        from get_jax.perception.panorama import pixel_center_rays

        self.spec = spec
        rays = np.asarray(pixel_center_rays(spec.panorama_spec()), np.float64)  # (H, W, 3)
        mid = rays[spec.height_px // 2]
        self.az_rel = np.arctan2(mid[:, 1], mid[:, 0])  # (W,) azimuth per column, camera frame
        col = rays[:, spec.width_px // 2]
        horiz = np.hypot(col[:, 0], col[:, 1])
        slope = col[:, 2] / np.maximum(horiz, 1e-9)  # (H,) descending with the row
        self.slopes_asc = np.ascontiguousarray(np.tile(slope[::-1], (spec.width_px, 1)))
        self.colors = class_colors(class_names).astype(np.float64)
        self.n_classes = len(class_names)
        el = np.arctan(slope)
        t = np.clip((el / (np.pi / 2)), 0, 1)[:, None, None]
        sky = (1 - t) * np.array([200.0, 215.0, 235.0]) + t * np.array([90.0, 140.0, 210.0])
        self.sky_rows = np.ascontiguousarray(sky[:, 0, :], np.float64)  # (H, 3) RGB per row

    def camera_origin(self, pose_xy_yaw: np.ndarray) -> tuple[np.ndarray, float]:
        x, y, yaw = (float(v) for v in pose_xy_yaw)
        mx, my, mz = self.spec.camera_xyz_m
        c, s = np.cos(yaw), np.sin(yaw)
        return np.array(
            [x + c * mx - s * my, y + s * mx + c * my, mz]
        ), yaw + self.spec.camera_yaw_rad

    def render(
        self, scene, pose_xy_yaw: np.ndarray, time_s: float, frame_index: int = 0, seed: int = 0
    ) -> PanoramaFrame:
        sp = self.spec
        origin, cam_yaw = self.camera_origin(pose_xy_yaw)
        az = self.az_rel + cam_yaw
        prims = scene.agents.primitives(time_s)
        d, cls, inst, face = cast(scene.world, origin, az, self.slopes_asc, sp.max_range_m, prims)
        h, w = sp.height_px, sp.width_px
        rgb = np.empty((h, w, 3), np.uint8)
        mask = np.empty((h, w), np.int32)
        mask_true = np.empty((h, w), np.int32)
        inst_img = np.empty((h, w), np.int32)
        rng3 = np.empty((h, w), np.float32)
        pts = np.empty((h, w, 3), np.float32)
        salt = np.uint64((int(seed) * 1_000_003 + int(frame_index) * 7919 + 12345) % (1 << 63))
        shade_panorama(
            d,
            cls,
            inst,
            face,
            az,
            self.slopes_asc,
            origin,
            self.colors,
            self.sky_rows,
            sp.haze_range_m,
            sp.noise_rate,
            sp.noise_tile_m,
            salt,
            self.n_classes,
            rgb,
            mask,
            mask_true,
            inst_img,
            rng3,
            pts,
        )
        T = np.eye(4)
        c, s = np.cos(cam_yaw), np.sin(cam_yaw)
        T[:2, :2] = [[c, -s], [s, c]]
        T[:3, 3] = origin
        return PanoramaFrame(rgb, mask, mask_true, inst_img, rng3, pts, T)
