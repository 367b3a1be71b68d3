"""The schema machinery (get_jax.config): building frozen dataclasses with errors that name the
key, range checks, the Hydra twin of a schema, and unknown keys added with ``+``."""

from __future__ import annotations

import dataclasses
import math

import pytest
from omegaconf import OmegaConf

from get_jax.config import (
    ConfigError,
    bounded,
    build,
    config_dict,
    nonneg,
    positive,
    schema_of,
    unit,
    unknown_keys,
)


@dataclasses.dataclass(frozen=True)
class Inner:
    radius_m: float = positive(2.0)
    share: float = unit(0.5)
    budget_s: float = positive(math.inf, finite=False)


@dataclasses.dataclass(frozen=True)
class Outer:
    name: str = "x"
    retries: int = nonneg(2)
    weights: tuple[float, ...] = (1.0, 2.0)
    band_m: tuple[float, float] = (0.3, 1.3)
    inner: Inner = Inner()
    table: dict[str, dict[str, float]] = dataclasses.field(default_factory=lambda: {"a": {"b": 1}})
    limit: float | None = None
    level: int = bounded(3, ge=1, le=5)


def test_build_takes_defaults_converts_and_nests():
    o = build(Outer, {"weights": [3, 4], "inner": {"share": 1}, "limit": 2}, "demo")
    assert o.weights == (3.0, 4.0) and isinstance(o.weights, tuple)
    assert o.inner == Inner(share=1.0) and o.limit == 2.0 and o.table == {"a": {"b": 1.0}}
    assert build(Outer, None, "demo") == Outer()
    assert build(Outer, {"inner": {"budget_s": ".inf"}}, "demo").inner.budget_s == math.inf


@pytest.mark.parametrize(
    "cfg, message",
    [
        ({"retries": -1}, r"demo\.retries=-1: must be >= 0"),
        ({"inner": {"radius_m": 0}}, r"demo\.inner\.radius_m=0\.0: must be > 0"),
        ({"inner": {"share": 1.5}}, r"demo\.inner\.share=1\.5: must be >= 0 and <= 1"),
        ({"inner": {"radius_m": float("nan")}}, r"demo\.inner\.radius_m=nan: must be finite"),
        ({"inner": {"radius_m": math.inf}}, r"demo\.inner\.radius_m=inf: must be finite"),
        ({"level": 9}, r"demo\.level=9: must be >= 1 and <= 5"),
        ({"retries": "abc"}, r"demo\.retries='abc': must be an integer"),
        ({"weights": [1, "x"]}, r"demo\.weights\[1\]='x': must be a number"),
        ({"band_m": [1.0]}, r"demo\.band_m=\[1\.0\]: must have 2 items"),
        ({"name": None}, r"demo\.name: must be given"),
        ({"retries": True}, r"demo\.retries=True: must be an integer"),
        ({"inner": {"radus_m": 1}}, r"unknown demo\.inner keys \['radus_m'\]; valid keys"),
        ({"wieghts": [1]}, r"unknown demo keys \['wieghts'\]; valid keys: \['band_m'"),
    ],
)
def test_build_names_the_bad_key(cfg, message):
    with pytest.raises(ConfigError, match=message):
        build(Outer, cfg, "demo")


def test_config_dict_names_section_key_and_the_valid_ones():
    assert config_dict(Inner, {"share": 0.1}, "demo") == {"share": 0.1}
    assert config_dict(Inner, None, "demo") == {}
    with pytest.raises(ValueError, match=r"unknown demo keys \['sare'\]; valid keys: \['budget_s'"):
        config_dict(Inner, {"sare": 2.0}, "demo")


def test_the_hydra_twin_has_the_same_keys_and_defaults_and_flags_added_keys():
    node = OmegaConf.structured(schema_of(Outer))
    assert OmegaConf.to_container(node) == {
        "name": "x", "retries": 2, "weights": [1.0, 2.0], "band_m": [0.3, 1.3],
        "inner": {"radius_m": 2.0, "share": 0.5, "budget_s": math.inf},
        "table": {"a": {"b": 1.0}}, "limit": None, "level": 3,
    }  # fmt: skip
    assert build(Outer, node, "demo") == Outer()
    with pytest.raises(Exception, match="retries"):
        node.retries = "abc"  # OmegaConf checks the type while composing
    assert unknown_keys(node) == []
    OmegaConf.set_struct(node, False)
    OmegaConf.set_struct(node.inner, False)
    node.inner.radus_m = 1.0  # what `+demo.inner.radus_m=1` does
    node.extra = 2
    assert unknown_keys(node, "demo") == [
        "demo.inner.radus_m (valid: ['budget_s', 'radius_m', 'share'])",
        "demo.extra (valid: ['band_m', 'inner', 'level', 'limit', 'name', 'retries', 'table',"
        " 'weights'])",
    ]
