"""Small helpers for the test suite that the library's users may also want (trace counting, fast
search settings)."""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import get_jax.schemas  # noqa: F401  (the configs' schemas, before any compose)

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


class TraceCounter:
    """Wrap a function so each JAX trace of it is counted.

    ``counter = TraceCounter(kernel); f = jax.jit(counter); f(x); f(y); counter.count == 1``
    """

    def __init__(self, fn: Callable[..., Any]):
        self.fn = fn
        self.count = 0
        functools.update_wrapper(self, fn)

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        self.count += 1
        return self.fn(*args, **kwargs)


# Small, fast settings of the main job for tests: the small scene, a sparser LiDAR and a smaller
# panorama (a GET episode takes seconds). Hydra overrides of configs/config.yaml.
FAST_SEARCH_OVERRIDES = (
    "scene=small",
    "sensor.lidar.points_per_scan=8000",
    "sensor.camera.width_px=360",
    "sensor.camera.height_px=180",
    "run.png=false",
)


def compose_search(overrides: Sequence[str] = (), fast: bool = True) -> dict:
    """The main job's config (``configs/config.yaml``) composed with ``overrides`` (after
    :data:`FAST_SEARCH_OVERRIDES` when ``fast``), resolved to a plain dict."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    base = list(FAST_SEARCH_OVERRIDES) if fast else []
    with initialize_config_dir(config_dir=str(CONFIGS), version_base="1.3"):
        cfg = compose(config_name="config", overrides=base + list(overrides))
    return OmegaConf.to_container(cfg, resolve=True)
