"""Frames and angles shared by every module.

Conventions: the world frame is ENU-like with z up; yaw is measured counter-clockwise from +x
in radians; a 2-D pose is ``(x_m, y_m, yaw_rad)``; ``T_a_b`` is a (4, 4) homogeneous transform
taking points in frame b to frame a. Functions work on NumPy or JAX arrays (they use ``jnp``)
and broadcast over leading dimensions.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

TWO_PI = 2.0 * np.pi


def wrap_angle(angle_rad: jax.Array) -> jax.Array:
    """Wrap angles to [-pi, pi)."""
    return (angle_rad + np.pi) % TWO_PI - np.pi


def angle_diff(a_rad: jax.Array, b_rad: jax.Array) -> jax.Array:
    """Signed smallest difference ``a - b`` in [-pi, pi)."""
    return wrap_angle(a_rad - b_rad)


def rot2d(yaw_rad: jax.Array) -> jax.Array:
    """(..., 2, 2) rotation matrices for yaw angles."""
    c, s = jnp.cos(yaw_rad), jnp.sin(yaw_rad)
    return jnp.stack([jnp.stack([c, -s], -1), jnp.stack([s, c], -1)], -2)


def se2_apply(pose: jax.Array, points_local: jax.Array) -> jax.Array:
    """Map (..., 2) points from the frame of ``pose = (x, y, yaw)`` to the world frame."""
    pose = jnp.asarray(pose)
    return jnp.einsum("...ij,...j->...i", rot2d(pose[..., 2]), points_local) + pose[..., :2]


def se2_inverse_apply(pose: jax.Array, points_world: jax.Array) -> jax.Array:
    """Map (..., 2) world points into the frame of ``pose = (x, y, yaw)``."""
    pose = jnp.asarray(pose)
    d = points_world - pose[..., :2]
    return jnp.einsum("...ji,...j->...i", rot2d(pose[..., 2]), d)


def yaw_to_rotation3(yaw_rad: jax.Array) -> jax.Array:
    """(..., 3, 3) rotation about +z."""
    c, s = jnp.cos(yaw_rad), jnp.sin(yaw_rad)
    z, o = jnp.zeros_like(c), jnp.ones_like(c)
    return jnp.stack(
        [jnp.stack([c, -s, z], -1), jnp.stack([s, c, z], -1), jnp.stack([z, z, o], -1)], -2
    )


def rpy_to_rotation3(roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """(3, 3) rotation ``Rz(yaw) @ Ry(pitch) @ Rx(roll)`` (NumPy, for configs)."""
    cr, sr = np.cos(roll_rad), np.sin(roll_rad)
    cp, sp = np.cos(pitch_rad), np.sin(pitch_rad)
    cy, sy = np.cos(yaw_rad), np.sin(yaw_rad)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def make_transform(rotation: jax.Array, translation: jax.Array) -> jax.Array:
    """(4, 4) homogeneous transform from a (3, 3) rotation and a (3,) translation."""
    top = jnp.concatenate([jnp.asarray(rotation), jnp.asarray(translation)[:, None]], axis=1)
    return jnp.concatenate([top, jnp.array([[0.0, 0.0, 0.0, 1.0]], dtype=top.dtype)], axis=0)


def pose_to_transform(position_m: jax.Array, yaw_rad: jax.Array) -> jax.Array:
    """(4, 4) ``T_world_body`` of a ground robot at ``position_m`` (3,), heading ``yaw_rad``."""
    return make_transform(yaw_to_rotation3(jnp.asarray(yaw_rad)), jnp.asarray(position_m))


def invert_transform(T_a_b: jax.Array) -> jax.Array:
    """Inverse of a rigid (4, 4) transform: ``T_b_a``."""
    R, t = T_a_b[:3, :3], T_a_b[:3, 3]
    return make_transform(R.T, -R.T @ t)


def transform_points(T_a_b: jax.Array, points_b: jax.Array) -> jax.Array:
    """Apply a (4, 4) transform to (..., 3) points."""
    return points_b @ T_a_b[:3, :3].T + T_a_b[:3, 3]


def finite_xy(value, name: str = "robot_xy_m") -> np.ndarray:
    """``value`` as a finite (2,) float64 world position; ValueError naming ``name`` otherwise."""
    xy = np.asarray(value, np.float64)
    if xy.shape != (2,):
        raise ValueError(f"{name} must have shape (2,), got {xy.shape}")
    if not np.all(np.isfinite(xy)):
        raise ValueError(f"{name} must be finite, got {xy.tolist()}")
    return xy
