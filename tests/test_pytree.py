import dataclasses

import jax
import jax.numpy as jnp

from get_jax.pytree import pytree_dataclass, spec_dataclass, static_field
from get_jax.testing import TraceCounter


@spec_dataclass
class DemoSpec:
    n: int = 3


@pytree_dataclass
class DemoState:
    x: jax.Array
    mode: str = static_field(default="a")


def test_spec_is_hashable_leafless_pytree():
    assert jax.tree_util.tree_leaves(DemoSpec()) == []
    assert hash(DemoSpec(4)) == hash(DemoSpec(4))


def test_state_leaves_and_static_fields():
    s = DemoState(jnp.ones(2))
    leaves, treedef = jax.tree_util.tree_flatten(s)
    assert len(leaves) == 1
    assert jax.tree_util.tree_unflatten(treedef, leaves).mode == "a"
    s2 = dataclasses.replace(s, x=jnp.zeros(2))
    assert float(s2.x.sum()) == 0.0


def test_spec_through_jit_recompiles_only_on_new_spec():
    def kernel(spec, state):
        return dataclasses.replace(state, x=state.x * spec.n)

    counter = TraceCounter(kernel)
    f = jax.jit(counter)
    f(DemoSpec(2), DemoState(jnp.ones(2)))
    f(DemoSpec(2), DemoState(jnp.arange(2, dtype=jnp.float32)))
    assert counter.count == 1
    out = f(DemoSpec(3), DemoState(jnp.ones(2)))
    assert counter.count == 2
    assert float(out.x[0]) == 3.0
