"""A 2-D metric raster: the exchange type between the octomap's projections and the local maps.

Grids are indexed ``[ix, iy]`` (axis 0 = world x, axis 1 = world y). Cell ``(ix, iy)`` covers
``origin_xy_m + [ix, iy] * resolution_m`` to ``... + resolution_m``; its centre is
``origin_xy_m + ([ix, iy] + 0.5) * resolution_m``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from get_jax.pytree import pytree_dataclass, static_field

UNKNOWN = -1
FREE = 0
OCCUPIED = 1


@pytree_dataclass
class Grid2D:
    """A raster with its placement in the world."""

    values: jax.Array  # (X, Y) any dtype, e.g. int8 {-1 unknown, 0 free, 1 occupied}
    origin_xy_m: jax.Array  # (2,) float32, world position of the corner of cell (0, 0)
    resolution_m: float = static_field(default=0.1)  # cell edge length


def world_to_cell(grid: Grid2D, xy_world: jax.Array) -> jax.Array:
    """(..., 2) world points -> (..., 2) int32 cell indices (may lie outside the grid)."""
    return jnp.floor((xy_world - grid.origin_xy_m) / grid.resolution_m).astype(jnp.int32)


def cell_to_world(grid: Grid2D, cells: jax.Array) -> jax.Array:
    """(..., 2) cell indices -> (..., 2) float32 world positions of the cell centres."""
    return grid.origin_xy_m + (cells.astype(jnp.float32) + 0.5) * grid.resolution_m


def in_bounds(grid: Grid2D, cells: jax.Array) -> jax.Array:
    """(..., 2) cell indices -> (...,) bool, inside the raster."""
    shape = jnp.array(grid.values.shape[:2])
    return jnp.all((cells >= 0) & (cells < shape), axis=-1)
