import jax.numpy as jnp
import numpy as np

from get_jax.mapping.grid2d import Grid2D, cell_to_world, in_bounds, world_to_cell


def test_cell_world_round_trip_and_bounds():
    g = Grid2D(jnp.zeros((4, 3), jnp.int8), jnp.array([-1.0, 2.0]), 0.5)
    cells = jnp.array([[0, 0], [3, 2], [4, 0], [-1, 1]])
    np.testing.assert_array_equal(world_to_cell(g, cell_to_world(g, cells)), cells)
    np.testing.assert_array_equal(in_bounds(g, cells), [True, True, False, False])
    np.testing.assert_allclose(cell_to_world(g, jnp.array([0, 0])), [-0.75, 2.25])
