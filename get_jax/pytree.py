"""Pytree conventions: ``*Spec`` (static, hashable), ``*Params`` (dynamic), ``*State`` (per tick).

All three are frozen dataclasses registered with ``jax.tree_util.register_dataclass``:

- ``@spec_dataclass``: every field is static (a meta field). A Spec fixes shapes, capacities and
  control flow, is hashable, and can be passed straight through ``jax.jit`` as an argument with
  no leaves.
- ``@pytree_dataclass``: fields are leaves unless declared with ``static_field()``. Use it for
  Params (swept or vmapped without recompiling) and State (changes every tick).

Update with ``dataclasses.replace``.
"""

from __future__ import annotations

import dataclasses
from typing import Any, TypeVar

import jax

T = TypeVar("T")


def static_field(**kwargs: Any) -> Any:
    """A dataclass field that is static (part of the treedef, not a leaf)."""
    metadata = dict(kwargs.pop("metadata", {}) or {})
    metadata["static"] = True
    return dataclasses.field(metadata=metadata, **kwargs)


def pytree_dataclass(cls: type[T]) -> type[T]:
    """Frozen dataclass whose fields are pytree leaves, except those marked ``static_field()``."""
    cls = dataclasses.dataclass(frozen=True)(cls)
    fields = dataclasses.fields(cls)
    meta = [f.name for f in fields if f.metadata.get("static", False)]
    data = [f.name for f in fields if not f.metadata.get("static", False)]
    return jax.tree_util.register_dataclass(cls, data_fields=data, meta_fields=meta)


def spec_dataclass(cls: type[T]) -> type[T]:
    """Frozen, hashable dataclass with only static fields (a pytree with no leaves)."""
    cls = dataclasses.dataclass(frozen=True)(cls)
    meta = [f.name for f in dataclasses.fields(cls)]
    return jax.tree_util.register_dataclass(cls, data_fields=[], meta_fields=meta)
