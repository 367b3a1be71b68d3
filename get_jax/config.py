"""Building dataclasses from config mappings (Hydra nodes or dicts) with a clear error."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any


def config_dict(cls: type, cfg: Mapping[str, Any] | None, section: str) -> dict[str, Any]:
    """``cfg`` as a plain dict whose keys are all fields of dataclass ``cls``.

    Raises ``ValueError("unknown <section> keys [...]; expected [...]")`` for any other key, so a
    typo in a config file fails at start-up instead of being ignored.
    """
    cfg = dict(cfg or {})
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(cfg) - names
    if unknown:
        raise ValueError(f"unknown {section} keys {sorted(unknown)}; expected {sorted(names)}")
    return cfg
