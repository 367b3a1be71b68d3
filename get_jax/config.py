"""One schema per config group: frozen dataclasses, their valid ranges, and how configs become
objects with errors that name the key.

Every config group (``configs/<group>/*.yaml``) has one schema: a frozen dataclass whose fields
are the group's keys, typed, with defaults, and whose numeric fields may carry a valid range
(:func:`bounded`). The same dataclass is what the library uses, so a value lives in one place:
the YAML files hold only what differs from the schema's defaults.

- :func:`schema_of` derives the mutable twin Hydra's ConfigStore needs (OmegaConf cannot compose
  frozen dataclasses); :mod:`get_jax.schemas` registers one per group, so Hydra checks keys and
  types while composing (``evaluator.w_order=abc`` names the key and the type).
- :func:`unknown_keys` finds keys a structured node does not declare: Hydra lets ``+key=value``
  add them to a structured node; they are refused at start-up with the valid keys.
- :func:`build` turns a mapping (a composed node, or the plain dict a bundle stores: the runtime
  needs no Hydra) into the frozen dataclass: unknown keys, wrong types and out-of-range values
  (negative weights, distances, retries, timeouts; zero resolutions, counts, budgets; NaN or
  Inf) raise :class:`ConfigError` naming the key (``group.key=value: must be > 0``).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import types
import typing
from collections.abc import Mapping, Sequence
from typing import Any

MISSING = "???"  # OmegaConf's marker of a value that must be given


class ConfigError(ValueError):
    """A config value that cannot work, named by its full key."""


@dataclasses.dataclass(frozen=True)
class Range:
    """Valid values of a numeric field: ``gt < x``, ``ge <= x``, ``x < lt``, ``x <= le``; finite
    unless ``finite=False`` (then ``+inf`` is allowed, never NaN)."""

    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    finite: bool = True

    def problem(self, x: float) -> str | None:
        if isinstance(x, bool) or not isinstance(x, int | float):
            return None
        if math.isnan(x) or (self.finite and math.isinf(x)):
            return "must be finite" if self.finite else "must not be NaN"
        for op, v in ((">", self.gt), (">=", self.ge), ("<", self.lt), ("<=", self.le)):
            if v is not None and not {">": x > v, ">=": x >= v, "<": x < v, "<=": x <= v}[op]:
                return "must be " + self.text()
        return None

    def text(self) -> str:
        parts = []
        if self.gt is not None:
            parts.append(f"> {self.gt:g}")
        if self.ge is not None:
            parts.append(f">= {self.ge:g}")
        if self.lt is not None:
            parts.append(f"< {self.lt:g}")
        if self.le is not None:
            parts.append(f"<= {self.le:g}")
        return " and ".join(parts) or "finite"


def bounded(default: Any = dataclasses.MISSING, **limits: Any) -> Any:
    """A dataclass field with a valid range (:class:`Range` keywords), checked by :func:`build`
    and :func:`check_ranges`."""
    return dataclasses.field(default=default, metadata={"range": Range(**limits)})


def positive(default: Any = dataclasses.MISSING, finite: bool = True) -> Any:
    """A field that must be > 0 (distances, resolutions, counts, budgets)."""
    return bounded(default, gt=0, finite=finite)


def nonneg(default: Any = dataclasses.MISSING, finite: bool = True) -> Any:
    """A field that must be >= 0 (weights, retries, optional distances where 0 = off)."""
    return bounded(default, ge=0, finite=finite)


def unit(default: Any = dataclasses.MISSING) -> Any:
    """A field in [0, 1] (probabilities, fractions)."""
    return bounded(default, ge=0, le=1)


# ---------------------------------------------------------------------------- types
@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _strip_optional(t: Any) -> tuple[Any, bool]:
    origin = typing.get_origin(t)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(t) if a is not type(None)]
        if len(args) == 1 and len(typing.get_args(t)) == 2:
            return args[0], True
    return t, False


def _omegaconf_type(t: Any) -> Any:
    """The annotation OmegaConf accepts for ``t`` (Mapping -> dict, Sequence -> list, tuples ->
    lists; nested dataclasses -> their schema)."""
    inner, optional = _strip_optional(t)
    origin = typing.get_origin(inner)
    args = typing.get_args(inner)
    if origin is typing.Literal:  # OmegaConf has no Literal: the values' type (build checks)
        out: Any = type(args[0]) if len({type(a) for a in args}) == 1 else Any
    elif dataclasses.is_dataclass(inner):
        out = schema_of(inner)
    elif origin in (tuple, list, Sequence, typing.Sequence) or inner in (tuple, list):
        elem = args[0] if args else Any
        out = list[_omegaconf_type(elem)] if elem is not Ellipsis else list[Any]
    elif origin in (dict, Mapping, typing.Mapping) or inner in (dict,):
        out = dict[str, _omegaconf_type(args[1])] if len(args) == 2 else dict[str, Any]
    else:
        out = inner
    return out | None if optional else out


@functools.cache
def schema_of(cls: type) -> type:
    """The mutable twin of the frozen dataclass ``cls`` that Hydra's ConfigStore takes (same
    fields and defaults; nested dataclasses become their twins; tuples become lists)."""
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    hints = _hints(cls)
    fields = []
    for f in dataclasses.fields(cls):
        t = _omegaconf_type(hints[f.name])
        if f.default is not dataclasses.MISSING:
            d = f.default
        elif f.default_factory is not dataclasses.MISSING:
            d = f.default_factory()
        else:
            fields.append((f.name, t, dataclasses.field(default=MISSING)))
            continue
        value = _plain(d)
        if isinstance(value, list | dict) or dataclasses.is_dataclass(value):
            fields.append((f.name, t, dataclasses.field(default_factory=_factory(t, value))))
        else:
            fields.append((f.name, t, dataclasses.field(default=value)))
    twin = dataclasses.make_dataclass(cls.__name__, fields)
    publish(twin, cls.__module__, f"{cls.__qualname__.replace('.', '_')}__hydra")
    return twin


def publish(cls: type, module: str, name: str) -> type:
    """Make a generated class importable as ``module.name`` so pickling (Hydra's joblib and
    submitit launchers ship the ConfigStore to their workers) refers to it instead of copying
    it by value (a copy breaks the dataclass ``MISSING`` sentinel)."""
    import sys

    mod = sys.modules.get(module)
    cls.__module__ = module
    if mod is not None:
        base, k = name, 1
        while getattr(mod, name, cls) is not cls:
            k += 1
            name = f"{base}{k}"
        setattr(mod, name, cls)
        cls.__qualname__ = name
    return cls


def _factory(t: Any, value: Any):
    inner, _ = _strip_optional(t)
    if dataclasses.is_dataclass(inner) and isinstance(value, dict):
        return lambda: _twin_instance(inner, value)
    return lambda: _copy(value)


def _twin_instance(twin: type, value: dict) -> Any:
    """An instance of the twin ``twin`` from a nested dict (nested twins built too)."""
    hints = typing.get_type_hints(twin)
    kw = {}
    for k, v in value.items():
        inner, _ = _strip_optional(hints.get(k, Any))
        kw[k] = (
            _twin_instance(inner, v)
            if dataclasses.is_dataclass(inner) and isinstance(v, dict)
            else _copy(v)
        )
    return twin(**kw)


def _copy(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _copy(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_copy(v) for v in x]
    return x


def _plain(x: Any) -> Any:
    """Dataclasses as dicts, tuples as lists (what OmegaConf stores)."""
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {f.name: _plain(getattr(x, f.name)) for f in dataclasses.fields(x)}
    if isinstance(x, tuple | list):
        return [_plain(v) for v in x]
    if isinstance(x, Mapping):
        return {str(k): _plain(v) for k, v in x.items()}
    return x


# ---------------------------------------------------------------------------- building
def _as_mapping(cfg: Any) -> dict[str, Any]:
    try:
        from omegaconf import DictConfig, OmegaConf

        if isinstance(cfg, DictConfig):
            return OmegaConf.to_container(cfg, resolve=True)
    except ImportError:  # pragma: no cover - the runtime may run without omegaconf
        pass
    if cfg is None:
        return {}
    if not isinstance(cfg, Mapping):
        raise ConfigError(f"expected a mapping, got {type(cfg).__name__}")
    return dict(cfg)


def _convert(t: Any, v: Any, key: str) -> Any:
    inner, optional = _strip_optional(t)
    if v is None:
        if optional or inner is Any:
            return None
        raise ConfigError(f"{key}: must be given (null is not allowed)")
    if v == MISSING:
        raise ConfigError(f"{key}: must be given (it has no default)")
    origin = typing.get_origin(inner)
    args = typing.get_args(inner)
    if dataclasses.is_dataclass(inner):
        return v if isinstance(v, inner) else build(inner, v, key)
    if inner is Any:
        return v
    if inner is bool:
        if not isinstance(v, bool):
            raise ConfigError(f"{key}={v!r}: must be true or false")
        return v
    if inner is int:
        if isinstance(v, bool) or not isinstance(v, int):
            if isinstance(v, float) and v.is_integer():
                return int(v)
            raise ConfigError(f"{key}={v!r}: must be an integer")
        return v
    if inner is float:
        if isinstance(v, bool) or not isinstance(v, int | float):
            special = {".inf": math.inf, "inf": math.inf, "-.inf": -math.inf, "-inf": -math.inf}
            if isinstance(v, str) and v.strip().lower() in special:
                return special[v.strip().lower()]  # YAML's infinity left as a string
            raise ConfigError(f"{key}={v!r}: must be a number")
        return float(v)
    if inner is str:
        if not isinstance(v, str):
            raise ConfigError(f"{key}={v!r}: must be a string")
        return v
    if origin in (tuple, list, Sequence, typing.Sequence) or inner in (tuple, list):
        if isinstance(v, str | bytes) or not isinstance(v, Sequence):
            raise ConfigError(f"{key}={v!r}: must be a list")
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(v) != len(args):
                raise ConfigError(f"{key}={list(v)!r}: must have {len(args)} items")
            items = zip(args, v, strict=True)
            return tuple(_convert(a, x, f"{key}[{i}]") for i, (a, x) in enumerate(items))
        elem = args[0] if args else Any
        out = [_convert(elem, x, f"{key}[{i}]") for i, x in enumerate(v)]
        return tuple(out) if (origin is tuple or inner is tuple) else out
    if origin in (dict, Mapping, typing.Mapping) or inner is dict:
        if not isinstance(v, Mapping):
            raise ConfigError(f"{key}={v!r}: must be a mapping")
        vt = args[1] if len(args) == 2 else Any
        return {str(k): _convert(vt, x, f"{key}.{k}") for k, x in v.items()}
    if typing.get_origin(inner) is typing.Literal:
        if v not in args:
            raise ConfigError(f"{key}={v!r}: must be one of {list(args)}")
        return v
    return v


def build(cls: type, cfg: Any, where: str) -> Any:
    """The frozen dataclass ``cls`` from ``cfg`` (a mapping; missing keys take the defaults).

    Raises :class:`ConfigError` naming ``where.key`` for an unknown key (with the valid ones), a
    wrong type, a missing required value or a value out of its :func:`bounded` range."""
    data = _as_mapping(cfg)
    hints = _hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise ConfigError(f"unknown {where} keys {unknown}; valid keys: {sorted(names)}")
    kw = {}
    for f in dataclasses.fields(cls):
        key = f"{where}.{f.name}"
        if f.name in data:
            kw[f.name] = _convert(hints[f.name], data[f.name], key)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(f"{key}: must be given (it has no default)")
    try:
        obj = cls(**kw)
    except ConfigError:
        raise
    except (TypeError, ValueError) as e:
        raise ConfigError(f"{where}: {e}") from None
    check_ranges(obj, where)
    return obj


def check_ranges(obj: Any, where: str) -> None:
    """Raise :class:`ConfigError` for the first field of ``obj`` outside its range (and, for
    every float field, NaN; ``+inf`` only where its range allows it)."""
    hints = _hints(type(obj))
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        rng = f.metadata.get("range")
        key = f"{where}.{f.name}"
        if rng is not None:
            for i, x in enumerate(v if isinstance(v, tuple | list) else (v,)):
                p = rng.problem(x)
                if p is not None:
                    item = f"{key}[{i}]" if isinstance(v, tuple | list) else key
                    raise ConfigError(f"{item}={x!r}: {p}")
        elif isinstance(v, float) and math.isnan(v):
            raise ConfigError(f"{key}=nan: must not be NaN")
        inner, _ = _strip_optional(hints[f.name])
        if dataclasses.is_dataclass(inner) and dataclasses.is_dataclass(v):
            check_ranges(v, key)


def config_dict(cls: type, cfg: Mapping[str, Any] | None, section: str) -> dict[str, Any]:
    """``cfg`` as a plain dict whose keys are all fields of dataclass ``cls``.

    Raises :class:`ConfigError` (``unknown <section> keys [...]; valid keys: [...]``) for any
    other key, so a typo in a config file fails at start-up instead of being ignored.
    """
    cfg = _as_mapping(cfg)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(cfg) - names
    if unknown:
        raise ConfigError(f"unknown {section} keys {sorted(unknown)}; valid keys: {sorted(names)}")
    return cfg


def unknown_keys(node: Any, where: str = "") -> list[str]:
    """Keys of a composed config that its structured schema does not declare (``+key=value``
    overrides add them), as ``"<full key> (valid: [...])"``; recurses into structured nodes."""
    from omegaconf import DictConfig, OmegaConf

    out: list[str] = []
    if not isinstance(node, DictConfig):
        return out
    t = OmegaConf.get_type(node)
    fields = {f.name for f in dataclasses.fields(t)} if dataclasses.is_dataclass(t) else None
    for k in node.keys():
        full = f"{where}.{k}" if where else str(k)
        if fields is not None and k not in fields:
            out.append(f"{full} (valid: {sorted(fields)})")
            continue
        child = node._get_node(k)
        if isinstance(child, DictConfig):
            out.extend(unknown_keys(child, full))
    return out
