"""Equirectangular panorama geometry, direction segments, point labelling and per-segment kernels.

Frames. The camera (and the robot body) frame has x forward (the heading), y left, z up. The
azimuth of a direction relative to the heading is ``az = atan2(y, x)`` (positive = left) and its
elevation ``el = atan2(z, hypot(x, y))`` (positive = up).

Image. A W x H equirectangular image covers the whole sphere. The heading is at the centre of
the image; the image's left is the robot's left, so the column coordinate grows as the azimuth
decreases; elevation runs from +90 deg at the top row to -90 deg at the bottom row::

     u = 0            u = W/4           u = W/2           u = 3W/4           u = W
     az = +pi         az = +pi/2        az = 0            az = -pi/2         az = -pi
     (behind)         (left)            (heading)         (right)            (behind)
  v=0  +-----------------+-----------------+-----------------+-----------------+  el = +90 deg
       |                                   |                                   |
  v=H/2| . . . . . . . . . . . . . . . . . ^ . . . . . . . . . . . . . . . . . |  el = 0
       |                                   |                                   |
  v=H  +-----------------+-----------------+-----------------+-----------------+  el = -90 deg
       |  D_0  |  D_1  | ... | D_(N-1)/2 (holds the heading) | ... | D_(N-1) |

Continuous image coordinates. ``(u, v)`` are floats; pixel (column c, row r) covers
``[c, c+1) x [r, r+1)`` and its centre is ``(c + 0.5, r + 0.5)``; the integer pixel of a
coordinate is ``floor``. So ``u = (pi - az) * W / (2 pi)`` and ``v = (pi/2 - el) * H / pi``.
For even W the heading (u = W/2) is the border between columns W/2 - 1 and W/2.
The seam (az = +-pi, directly behind) is the left and right image edge; ``u`` is wrapped into
``[0, W)``. At the poles (el = +-90 deg) the azimuth is undefined; a pole ray maps to
``u = W/2``, and labelling excludes elevations outside the configured limits.

Segments (paper, Reasoning Search). The panorama is split into N segments of equal azimuth,
numbered left to right in the image: D_0 at the left edge (behind, coming round the robot's
left), D_(N-1)/2 contains the heading, D_(N-1) at the right edge (behind). Segment i's centre
azimuth relative to the heading is ``pi - (i + 0.5) * 2 pi / N`` and its world direction
``theta_i = yaw + pi - (i + 0.5) * 2 pi / N`` (wrapped). N must be odd (N = 2k + 1, k >= 1): with
even N the heading would fall on the junction of the two middle segments D_(N/2-1) and D_(N/2)
and the robot could oscillate between them. Column c belongs to the segment that holds its
centre: ``i = floor((c + 0.5) * N / W)``, computed in exact integer arithmetic; since N is odd no
pixel centre lies on a segment border.

Kernels here are pure functions (no ``jax.jit`` of their own); the jitted entries at the bottom
(``label_points``, ``segment_obstacle_distance``, ``segment_class_histogram``) are what the
runtime calls. Specs are static (hashable, no leaves) and can be passed straight through jit.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from get_jax.geometry import make_transform, pose_to_transform, rpy_to_rotation3, wrap_angle
from get_jax.pytree import pytree_dataclass, spec_dataclass

PI = float(np.pi)
TWO_PI = 2.0 * PI

EVEN_N_REASON = (
    "n_segments must be odd (N = 2k + 1, k >= 1): with even N the robot's heading falls on the "
    "junction of the two middle segments D_(N/2-1) and D_(N/2), which can make the decision "
    "oscillate between them (paper, Reasoning Search)"
)


@spec_dataclass
class PanoramaSpec:
    """Static shape of the panorama and its segmentation."""

    width_px: int  # W, image columns (azimuth +pi at column 0 to -pi at column W)
    height_px: int  # H, image rows (elevation +90 deg at row 0 to -90 deg at row H)
    n_segments: int = 11  # N, odd, number of equal-azimuth direction segments D_0..D_(N-1)

    def __post_init__(self) -> None:
        for name in ("width_px", "height_px", "n_segments"):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool):
                raise TypeError(f"PanoramaSpec.{name} must be an int, got {value!r}")
        if self.width_px < 1 or self.height_px < 1:
            raise ValueError(
                f"PanoramaSpec needs a positive image size, got {self.width_px}x{self.height_px}"
            )
        if self.n_segments % 2 == 0 or self.n_segments < 3:
            raise ValueError(f"{EVEN_N_REASON}; got n_segments={self.n_segments}")
        if self.width_px < self.n_segments:
            raise ValueError(
                f"width_px={self.width_px} is smaller than n_segments={self.n_segments}: "
                "every segment needs at least one column"
            )


@pytree_dataclass
class PanoramaParams:
    """Dynamic limits for point labelling and the per-segment obstacle distance."""

    min_range_m: jax.Array | float = 0.2  # () float32, m, points nearer the camera: unknown
    max_range_m: jax.Array | float = 100.0  # () float32, m, points farther: unknown
    min_elevation_rad: jax.Array | float = -1.5533  # () rad, camera frame, below: unknown
    max_elevation_rad: jax.Array | float = 1.5533  # () rad, camera frame, above: unknown (pole)
    obstacle_min_range_m: jax.Array | float = 0.3  # () m, horizontal, nearer points = robot body


@pytree_dataclass
class CameraParams:
    """Sensor extrinsics on the robot body (body frame: x forward, y left, z up, at the base)."""

    T_body_lidar: jax.Array  # (4, 4) float32, LiDAR pose in the body frame
    T_body_camera: jax.Array  # (4, 4) float32, camera pose in the body frame


@dataclasses.dataclass(frozen=True)
class RenderConfig:
    """Host-side settings of the image sent to the vision-language model."""

    out_width_px: int = 1536  # width of the encoded image
    out_height_px: int = 768  # height of the encoded image
    fmt: str = "jpeg"  # "jpeg" or "png"
    quality: int = 90  # JPEG quality 0..100 (PNG: compression level 0..9 = quality // 11)


@dataclasses.dataclass(frozen=True)
class PanoramaConfig:
    """Everything ``configs/perception/<option>.yaml`` holds, as typed objects."""

    spec: PanoramaSpec
    params: PanoramaParams
    camera: CameraParams
    render: RenderConfig


def camera_params_from_config(cfg: Mapping[str, Any]) -> CameraParams:
    """``CameraParams`` from the ``camera`` node of the perception config.

    Keys: ``lidar_xyz_m``, ``lidar_rpy_rad``, ``lidar_camera_xyz_m``, ``lidar_camera_rpy_rad``.

    ``lidar_*`` is the LiDAR's pose in the body frame (T_body_lidar); ``lidar_camera_*`` the
    camera's pose in the LiDAR frame (T_lidar_camera, the camera-from-LiDAR extrinsics), so
    ``T_body_camera = T_body_lidar @ T_lidar_camera``. Angles are roll, pitch, yaw (rad).
    """
    T_body_lidar = np.asarray(
        make_transform(
            rpy_to_rotation3(*map(float, cfg["lidar_rpy_rad"])),
            np.asarray(cfg["lidar_xyz_m"], np.float64),
        )
    )
    T_lidar_camera = np.asarray(
        make_transform(
            rpy_to_rotation3(*map(float, cfg["lidar_camera_rpy_rad"])),
            np.asarray(cfg["lidar_camera_xyz_m"], np.float64),
        )
    )
    T_body_camera = T_body_lidar @ T_lidar_camera
    return CameraParams(
        T_body_lidar=jnp.asarray(T_body_lidar, jnp.float32),
        T_body_camera=jnp.asarray(T_body_camera, jnp.float32),
    )


def config_from_dict(cfg: Mapping[str, Any]) -> PanoramaConfig:
    """Build the typed config from the ``perception`` Hydra node (or a plain dict)."""
    return PanoramaConfig(
        spec=PanoramaSpec(**{k: int(v) for k, v in dict(cfg["spec"]).items()}),
        params=PanoramaParams(**{k: float(v) for k, v in dict(cfg["params"]).items()}),
        camera=camera_params_from_config(cfg["camera"]),
        render=RenderConfig(**dict(cfg["render"])),
    )


def camera_pose_world(camera: CameraParams, position_m: jax.Array, yaw_rad: jax.Array) -> jax.Array:
    """(4, 4) ``T_world_camera`` of a ground robot with its base at ``position_m`` (3,)."""
    return pose_to_transform(position_m, yaw_rad) @ camera.T_body_camera


# ----------------------------------------------------------------------------------------------
# Projection
# ----------------------------------------------------------------------------------------------


def _as_float(x: Any) -> jax.Array:
    x = jnp.asarray(x)
    return x if jnp.issubdtype(x.dtype, jnp.floating) else x.astype(jnp.float32)


def pixel_to_ray(spec: PanoramaSpec, u: jax.Array, v: jax.Array) -> jax.Array:
    """Unit rays (..., 3) in the camera frame for image coordinates ``u``, ``v`` (broadcast).

    Float ``u``, ``v`` are continuous coordinates (pixel centre at ``c + 0.5``; non-finite ones
    give NaN rays). Integer arrays
    are pixel indices and their centres are used, so ``pixel_to_ray(spec, cols, rows)`` with
    integer index grids gives each pixel's centre ray. ``cos(el)`` is computed as
    ``sin(pi * min(v, H - v) / H)``, so it is >= 0 and exactly 0 at the poles.
    """
    u_int = jnp.issubdtype(jnp.asarray(u).dtype, jnp.integer)
    v_int = jnp.issubdtype(jnp.asarray(v).dtype, jnp.integer)
    u = _as_float(u) + (0.5 if u_int else 0.0)
    v = _as_float(v) + (0.5 if v_int else 0.0)
    u, v = jnp.broadcast_arrays(u, v)
    W, H = spec.width_px, spec.height_px
    az = PI - u * (TWO_PI / W)
    el = (H * 0.5 - v) * (PI / H)
    cos_el = jnp.sin(jnp.minimum(v, H - v) * (PI / H))
    ray = jnp.stack([cos_el * jnp.cos(az), cos_el * jnp.sin(az), jnp.sin(el)], axis=-1)
    finite = jnp.isfinite(u) & jnp.isfinite(v)
    return jnp.where(finite[..., None], ray, jnp.nan)


def pixel_center_rays(spec: PanoramaSpec) -> jax.Array:
    """(H, W, 3) float32 unit rays through every pixel centre, indexed ``[row, col]``.

    Same values as ``pixel_to_ray`` on the integer index grids, computed separably (the
    trigonometry once per row and once per column, then products).
    """
    W, H = spec.width_px, spec.height_px
    u = jnp.arange(W, dtype=jnp.float32) + 0.5
    v = jnp.arange(H, dtype=jnp.float32) + 0.5
    az = PI - u * (TWO_PI / W)
    cos_el = jnp.sin(jnp.minimum(v, H - v) * (PI / H))[:, None]
    sin_el = jnp.sin((H * 0.5 - v) * (PI / H))[:, None]
    x = cos_el * jnp.cos(az)[None, :]
    y = cos_el * jnp.sin(az)[None, :]
    return jnp.stack([x, y, jnp.broadcast_to(sin_el, (H, W))], axis=-1)


_TAN_PI_8 = 0.41421356237309503


def atan2(y: jax.Array, x: jax.Array) -> jax.Array:
    """``arctan2(y, x)`` from multiplies, one division and selects (vectorises on the CPU).

    XLA's CPU ``atan2`` runs element by element (about 25 ns each); this range-reduced odd
    polynomial (Cephes ``atanf`` coefficients) is about 4x faster, with a maximum error of
    3e-7 rad against float64 ``numpy.arctan2`` (measured), the same as XLA's float32 one.
    Signs follow ``arctan2``: the result is in [-pi, pi], ``atan2(-0., -1) = -pi``, and
    ``atan2(0, 0) = 0``. Non-finite inputs give NaN (or a finite angle for a single infinity).
    """
    ax, ay = jnp.abs(x), jnp.abs(y)
    hi, lo = jnp.maximum(ax, ay), jnp.minimum(ax, ay)
    safe = hi > 0
    a = jnp.where(safe, lo / jnp.where(safe, hi, 1.0), 0.0)
    a = jnp.where(jnp.isinf(hi), jnp.where(jnp.isinf(lo), 1.0, 0.0), a)
    big = a > _TAN_PI_8
    t = jnp.where(big, (a - 1.0) / (a + 1.0), a)
    z = t * t
    p = ((8.05374449538e-2 * z - 1.38776856032e-1) * z + 1.99777106478e-1) * z - 3.33329491539e-1
    r = p * z * t + t
    r = jnp.where(big, r + PI / 4, r)
    r = jnp.where(ay > ax, PI / 2 - r, r)
    r = jnp.where(x < 0, PI - r, r)
    r = jnp.where(jnp.signbit(y), -r, r)
    return jnp.where(jnp.isnan(x) | jnp.isnan(y), jnp.nan, r)


def azimuth_elevation(rays_camera: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Azimuth in [-pi, pi] (positive left) and elevation in [-pi/2, pi/2] of (..., 3) vectors."""
    x, y, z = rays_camera[..., 0], rays_camera[..., 1], rays_camera[..., 2]
    return atan2(y, x), atan2(z, jnp.sqrt(x * x + y * y))


def ray_to_pixel(spec: PanoramaSpec, rays_camera: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Continuous image coordinates ``(u, v)`` of (..., 3) camera-frame directions (any length).

    ``u`` is wrapped into [0, W) (the seam az = +-pi is u = 0), ``v`` lies in [0, H]. A zero
    vector maps to the image centre and a non-finite one to NaN: use ``world_to_pixel``, which
    returns a ``valid`` flag, for data that may hold either.
    """
    az, el = azimuth_elevation(rays_camera)
    W, H = spec.width_px, spec.height_px
    u = (PI - az) * (W / TWO_PI)
    u = jnp.where(u >= W, u - W, u)
    u = jnp.clip(u, 0.0, W)
    v = jnp.clip((PI * 0.5 - el) * (H / PI), 0.0, float(H))
    return u, v


def pixel_indices(spec: PanoramaSpec, u: jax.Array, v: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Integer ``(col, row)`` of continuous coordinates (floor, clipped into the image), int32."""
    col = jnp.clip(jnp.floor(u), 0, spec.width_px - 1).astype(jnp.int32)
    row = jnp.clip(jnp.floor(v), 0, spec.height_px - 1).astype(jnp.int32)
    return col, row


def points_to_camera(T_world_camera: jax.Array, points_world: jax.Array) -> jax.Array:
    """(..., 3) world points in the camera frame: ``R^T (p - t)``.

    Written as nine multiply-adds rather than a (P, 3) @ (3, 3) matmul: XLA's CPU dot for such a
    skinny product is a separate, slow kernel, the elementwise form fuses with the projection.
    """
    R = T_world_camera[:3, :3]
    d = points_world - T_world_camera[:3, 3]
    dx, dy, dz = d[..., 0], d[..., 1], d[..., 2]
    cols = [dx * R[0, k] + dy * R[1, k] + dz * R[2, k] for k in range(3)]
    return jnp.stack(cols, axis=-1)


def world_to_pixel(
    spec: PanoramaSpec, T_world_camera: jax.Array, points_world: jax.Array
) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """Project (P, 3) world points through the camera pose ``T_world_camera`` (4, 4).

    Returns ``(u, v, range_m, valid)``: continuous image coordinates (P,), the distance from the
    camera centre (P,) in metres, and ``valid`` (P,) bool, False for non-finite points or poses
    and points at the camera centre (where ``u``, ``v`` are meaningless). Invalid entries of
    ``u``, ``v`` and ``range_m`` are set to 0.
    """
    p_cam = points_to_camera(jnp.asarray(T_world_camera, jnp.float32), _as_float(points_world))
    range_m = jnp.sqrt(jnp.sum(p_cam * p_cam, axis=-1))
    valid = jnp.all(jnp.isfinite(p_cam), axis=-1) & (range_m > 0.0)
    p_cam = jnp.where(valid[..., None], p_cam, jnp.array([1.0, 0.0, 0.0], p_cam.dtype))
    u, v = ray_to_pixel(spec, p_cam)
    zero = jnp.zeros_like(range_m)
    return (
        jnp.where(valid, u, zero),
        jnp.where(valid, v, zero),
        jnp.where(valid, range_m, zero),
        valid,
    )


# ----------------------------------------------------------------------------------------------
# Segments
# ----------------------------------------------------------------------------------------------


def segment_center_azimuths(spec: PanoramaSpec) -> jax.Array:
    """(N,) float32 centre azimuth of each segment relative to the heading (rad, + = left)."""
    n = spec.n_segments
    i = np.arange(n, dtype=np.float64)
    return jnp.asarray((n - 1 - 2 * i) * (np.pi / n), jnp.float32)  # D_(N-1)/2 is exactly 0


def segment_directions_world(spec: PanoramaSpec, yaw_rad: jax.Array) -> jax.Array:
    """(..., N) world yaw theta_i in [-pi, pi) of each segment's centre for heading ``yaw_rad``.

    A non-finite heading gives NaN directions (there is no direction to give); the evaluator's
    shell refuses such a pose before calling.
    """
    yaw = jnp.asarray(yaw_rad, jnp.float32)[..., None]
    return wrap_angle(yaw + segment_center_azimuths(spec))


def segment_of_azimuth(spec: PanoramaSpec, az_rel_rad: jax.Array) -> jax.Array:
    """Segment index (int32) of azimuths relative to the heading (any real value; wrapped).

    Non-finite azimuths give -1. Azimuth exactly +-pi (behind) belongs to D_0.
    """
    az = _as_float(az_rel_rad)
    n = spec.n_segments
    x = jnp.mod(PI - az, TWO_PI) * (n / TWO_PI)
    seg = jnp.floor(x).astype(jnp.int32)
    seg = jnp.clip(jnp.where(seg >= n, seg - n, seg), 0, n - 1)
    return jnp.where(jnp.isfinite(az), seg, -1)


def segment_of_world_yaw(
    spec: PanoramaSpec, yaw_rad: jax.Array, direction_rad: jax.Array
) -> jax.Array:
    """Segment index (int32) of a world-frame direction for a robot heading ``yaw_rad``."""
    return segment_of_azimuth(spec, _as_float(direction_rad) - _as_float(yaw_rad))


def segment_of_pixel(spec: PanoramaSpec, u: jax.Array) -> jax.Array:
    """Segment index (int32) of image columns.

    Integer ``u`` are column indices, exact: ``((2u + 1) N) // (2W)``. Float ``u`` are continuous
    coordinates: ``floor(u N / W)``, wrapped. Non-finite floats give -1.
    """
    u = jnp.asarray(u)
    W, n = spec.width_px, spec.n_segments
    if jnp.issubdtype(u.dtype, jnp.integer):
        col = jnp.mod(u.astype(jnp.int32), W)
        return ((2 * col + 1) * n) // (2 * W)
    x = jnp.mod(u, W) * (n / W)
    seg = jnp.clip(jnp.floor(x), 0, n - 1).astype(jnp.int32)
    return jnp.where(jnp.isfinite(u), seg, -1)


def segment_columns(spec: PanoramaSpec) -> np.ndarray:
    """(N, 2) int32 NumPy ``[start, end)`` columns of each segment (static, exact integers)."""
    W, n = spec.width_px, spec.n_segments
    i = np.arange(n + 1, dtype=np.int64)
    bounds = (2 * i * W + n - 1) // (2 * n)  # first column whose centre has (c + .5) N / W >= i
    return np.stack([bounds[:-1], bounds[1:]], axis=-1).astype(np.int32)


def column_segments(spec: PanoramaSpec) -> np.ndarray:
    """(W,) int32 NumPy segment index of every column."""
    c = np.arange(spec.width_px, dtype=np.int64)
    return ((2 * c + 1) * spec.n_segments // (2 * spec.width_px)).astype(np.int32)


def _frame_azimuths(pose_or_T: jax.Array, points_world: jax.Array) -> jax.Array:
    """Azimuth of points in the frame given by an SE(2) pose (3,) or a (4, 4) ``T_world_frame``."""
    pose_or_T = _as_float(pose_or_T)
    points_world = _as_float(points_world)
    if pose_or_T.shape == (3,):
        d = points_world[..., :2] - pose_or_T[:2]
        return atan2(d[..., 1], d[..., 0]) - pose_or_T[2]
    if pose_or_T.shape == (4, 4):
        p = points_to_camera(pose_or_T, points_world)
        return atan2(p[..., 1], p[..., 0])
    raise ValueError(
        f"pose_or_T must be an SE(2) pose (3,) = (x_m, y_m, yaw_rad) or a (4, 4) transform, "
        f"got shape {pose_or_T.shape}"
    )


def segment_of_points(
    spec: PanoramaSpec, pose_or_T: jax.Array, points_world: jax.Array
) -> jax.Array:
    """(P,) int32 segment of (P, 3) world points seen from a pose (3,) or ``T_world_frame`` (4, 4).

    The sector is by horizontal azimuth in that frame; non-finite points or poses give -1.
    """
    return segment_of_azimuth(spec, _frame_azimuths(pose_or_T, points_world))


# ----------------------------------------------------------------------------------------------
# Labelling and per-segment kernels
# ----------------------------------------------------------------------------------------------


def _check_mask(spec: PanoramaSpec, mask: jax.Array) -> None:
    shape = tuple(mask.shape)
    if shape != (spec.height_px, spec.width_px):
        raise ValueError(
            f"mask must have shape (H, W) = ({spec.height_px}, {spec.width_px}) of the "
            f"PanoramaSpec, got {shape}"
        )
    if not jnp.issubdtype(mask.dtype, jnp.integer):
        raise TypeError(f"mask must hold integer class ids (int32, -1 unknown), got {mask.dtype}")


def _check_points(points_world: jax.Array, valid: jax.Array | None) -> None:
    if points_world.ndim != 2 or points_world.shape[-1] != 3:
        raise ValueError(f"points_world must have shape (P, 3), got {tuple(points_world.shape)}")
    if valid is not None and tuple(valid.shape) != tuple(points_world.shape[:1]):
        raise ValueError(
            f"valid must have shape (P,) = ({points_world.shape[0]},), got {tuple(valid.shape)}"
        )


def label_points_kernel(
    spec: PanoramaSpec,
    T_world_camera: jax.Array,
    points_world: jax.Array,
    valid: jax.Array | None,
    mask: jax.Array,
    params: PanoramaParams | None = None,
) -> jax.Array:
    """Semantic label of each LiDAR point read from the panorama's mask (pixel-level alignment).

    Args:
      spec: the panorama geometry.
      T_world_camera: (4, 4) camera pose at capture.
      points_world: (P, 3) float32 points in the world frame.
      valid: (P,) bool padding mask (or None: all points).
      mask: (H, W) integer class ids, indexed ``[row, col]``, -1 unknown.
      params: range and elevation limits (None: ``PanoramaParams()`` defaults).

    Returns:
      (P,) int32 labels; -1 (unknown) for invalid or non-finite points, a non-finite pose,
      points outside ``[min_range_m, max_range_m]`` from the camera, and points whose elevation
      lies outside ``[min_elevation_rad, max_elevation_rad]`` (the poles, where the azimuth and
      hence the column are undefined). The seam wraps, so no azimuth falls off the image.
    Raises (at trace time): ValueError / TypeError for a mask or point array of the wrong shape
    or dtype.
    """
    params = PanoramaParams() if params is None else params
    mask = jnp.asarray(mask)
    points_world = jnp.asarray(points_world)
    valid = None if valid is None else jnp.asarray(valid)
    _check_mask(spec, mask)
    _check_points(points_world, valid)
    # world_to_pixel's arithmetic on (P,) coordinate arrays (no (P, 3) intermediates: XLA's CPU
    # reductions over a length-3 axis are slow), bit-identical labels.
    T = jnp.asarray(T_world_camera, jnp.float32)
    d = _as_float(points_world) - T[:3, 3]
    x, y, z = (d[:, 0] * T[0, k] + d[:, 1] * T[1, k] + d[:, 2] * T[2, k] for k in range(3))
    range_m = jnp.sqrt(jnp.sum(jnp.stack([x * x, y * y, z * z]), axis=0))
    ok = jnp.isfinite(x) & jnp.isfinite(y) & jnp.isfinite(z) & (range_m > 0.0)
    x, y, z = jnp.where(ok, x, 1.0), jnp.where(ok, y, 0.0), jnp.where(ok, z, 0.0)
    u, v = ray_to_pixel(spec, jnp.stack([x, y, z], axis=-1))
    el = (PI * 0.5) - v * (PI / spec.height_px)
    ok = ok & (range_m >= params.min_range_m) & (range_m <= params.max_range_m)
    ok = ok & (el >= params.min_elevation_rad) & (el <= params.max_elevation_rad)
    if valid is not None:
        ok = ok & valid.astype(bool)
    col, row = pixel_indices(spec, u, v)
    n_px = spec.width_px * spec.height_px
    flat = jnp.where(ok, row * spec.width_px + col, n_px)  # n_px: unknown (-1)

    def read(flat):
        return mask.reshape(-1).at[flat].get(mode="fill", fill_value=-1).astype(jnp.int32)

    # A non-finite pose labels nothing. The cond is also a fusion boundary: fused into the
    # gather, the projection ran as a scalar loop, 2.5x slower (0.9 -> 0.35 ms for 20k points).
    pose_ok = jnp.all(jnp.isfinite(T))
    return lax.cond(pose_ok, read, lambda f: jnp.full(f.shape, -1, jnp.int32), flat)


def segment_obstacle_distance_kernel(
    spec: PanoramaSpec,
    params: PanoramaParams,
    position_xy: jax.Array,
    yaw_rad: jax.Array,
    points_world: jax.Array,
    valid: jax.Array | None,
    z_band: jax.Array,
) -> jax.Array:
    """(N,) float32 nearest obstacle distance d_i in each segment's sector (paper safety input).

    The current point cloud (P, 3) world frame is divided into the N segment sectors by the
    horizontal azimuth of ``point - position_xy`` relative to ``yaw_rad``. A point counts as an
    obstacle when it is valid, finite, its world z lies in ``z_band = (z_min_m, z_max_m)`` (the
    robot's height band) and its horizontal distance is >= ``params.obstacle_min_range_m`` (nearer
    returns are the robot itself). d_i is the smallest horizontal distance (m) in sector i;
    a sector with no obstacle point gives +inf (so ``C_s,i = max(0, d_safe - d_i)^2 = 0``). A
    non-finite pose gives +inf everywhere (every point masked out).
    """
    points_world = _as_float(points_world)
    valid = None if valid is None else jnp.asarray(valid)
    _check_points(points_world, valid)
    position_xy = _as_float(position_xy)
    z_band = _as_float(z_band)
    d = points_world[:, :2] - position_xy[:2]
    dist = jnp.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])
    az = atan2(d[:, 1], d[:, 0]) - _as_float(yaw_rad)
    seg = segment_of_azimuth(spec, az)
    z = points_world[:, 2]
    ok = jnp.isfinite(dist) & (seg >= 0) & (z >= z_band[0]) & (z <= z_band[1])
    ok = ok & (dist >= params.obstacle_min_range_m)
    if valid is not None:
        ok = ok & valid.astype(bool)
    dist = jnp.where(ok, dist, jnp.inf)
    seg = jnp.where(ok, seg, 0)
    return jnp.full((spec.n_segments,), jnp.inf, jnp.float32).at[seg].min(dist.astype(jnp.float32))


def elevation_band_rows(
    spec: PanoramaSpec, elevation_band_rad: tuple[float, float]
) -> tuple[int, int]:
    """``[row_start, row_end)`` of the rows whose centres lie in ``[el_min, el_max]`` (static)."""
    lo, hi = float(elevation_band_rad[0]), float(elevation_band_rad[1])
    if not (np.isfinite(lo) and np.isfinite(hi)) or lo > hi:
        raise ValueError(f"elevation_band_rad must be finite (min, max), got {elevation_band_rad}")
    H = spec.height_px
    centres = PI * 0.5 - (np.arange(H) + 0.5) * (PI / H)
    rows = np.nonzero((centres >= lo) & (centres <= hi))[0]
    if rows.size == 0:
        raise ValueError(f"no image row has its centre in elevation band {elevation_band_rad}")
    return int(rows[0]), int(rows[-1]) + 1


def segment_class_histogram_kernel(
    spec: PanoramaSpec,
    mask: jax.Array,
    n_classes: int,
    elevation_band_rad: tuple[float, float] | None = None,
    normalize: bool = True,
) -> jax.Array:
    """(N, K) share of each class among each segment's pixels (or counts with ``normalize=False``).

    ``mask`` (H, W) integer class ids; ids outside ``0..K-1`` (e.g. -1 unknown) count as pixels
    of the segment but of no class, so a row sums to the segment's known fraction (<= 1).
    ``elevation_band_rad = (el_min, el_max)`` (static) restricts to rows whose centres lie in it.
    """
    mask = jnp.asarray(mask)
    _check_mask(spec, mask)
    if n_classes < 1:
        raise ValueError(f"n_classes must be >= 1, got {n_classes}")
    r0, r1 = (
        (0, spec.height_px)
        if elevation_band_rad is None
        else elevation_band_rows(spec, elevation_band_rad)
    )
    band = mask[r0:r1].astype(jnp.int32)
    col_seg = jnp.asarray(column_segments(spec))
    known = (band >= 0) & (band < n_classes)
    flat = jnp.where(known, col_seg[None, :] * n_classes + band, spec.n_segments * n_classes)
    counts = jnp.bincount(flat.ravel(), length=spec.n_segments * n_classes + 1)
    counts = counts[:-1].reshape(spec.n_segments, n_classes).astype(jnp.float32)
    if not normalize:
        return counts
    cols = segment_columns(spec)
    pixels = jnp.asarray((cols[:, 1] - cols[:, 0]) * (r1 - r0), jnp.float32)
    return counts / pixels[:, None]


def segment_class_rows_kernel(spec: PanoramaSpec, mask: jax.Array, n_classes: int) -> jax.Array:
    """(N, K) int32: the number of pixel rows of ``mask`` (H, W) in which class k shows within
    segment i's columns: the apparent height of what the class shows there (a sign's rows tell a
    reader whether its text is legible). Ids outside ``0..K-1`` are ignored."""
    mask = jnp.asarray(mask)
    _check_mask(spec, mask)
    if n_classes < 1:
        raise ValueError(f"n_classes must be >= 1, got {n_classes}")
    m = mask.astype(jnp.int32)
    h, n = spec.height_px, spec.n_segments
    col_seg = jnp.asarray(column_segments(spec))
    known = (m >= 0) & (m < n_classes)
    row = jnp.arange(h, dtype=jnp.int32)[:, None]
    flat = jnp.where(known, (row * n + col_seg[None, :]) * n_classes + m, h * n * n_classes)
    counts = jnp.bincount(flat.ravel(), length=h * n * n_classes + 1)[:-1]
    return (counts.reshape(h, n, n_classes) > 0).sum(axis=0).astype(jnp.int32)


label_points = jax.jit(label_points_kernel)
segment_obstacle_distance = jax.jit(segment_obstacle_distance_kernel)
segment_class_histogram = jax.jit(
    segment_class_histogram_kernel, static_argnames=("n_classes", "elevation_band_rad", "normalize")
)
segment_class_rows = jax.jit(segment_class_rows_kernel, static_argnums=(0, 2))
