"""Small helpers for the test suite that the library's users may also want (trace counting, fast
search settings)."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any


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
