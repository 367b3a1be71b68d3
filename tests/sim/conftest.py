"""Shared fixtures of the simulator tests: the tiny CI world (configs/scene/small.yaml)."""

from __future__ import annotations

import pytest

from get_jax.sim.scene import generate
from get_jax.sim.scene_spec import load_scene_spec


@pytest.fixture(scope="session")
def small_scene():
    return generate(load_scene_spec("small"), 0)
