"""get_jax: GET (Goal-directed Exploration and Targeting) as jit-compiled JAX kernels.

Kernels are pure functions ``f(spec, params, state, inputs) -> state | (state, aux)`` over
pytrees (see ``get_jax.pytree``); only the runtime and experiment shells do I/O, logging and
model calls.
"""

__version__ = "0.1.0"
