"""Test-suite set-up: a private compilation cache, markers, and the shared reference data."""

from __future__ import annotations

from pathlib import Path

import jax
import pytest

import get_jax.schemas  # noqa: F401  (registers the config groups' schemas with Hydra)
from get_jax.jax_setup import enable_compilation_cache

ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = ROOT.parent / "shared" / "data"

enable_compilation_cache(ROOT / ".jax_cache" / "tests")


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data`` beside the project; tests that need it skip where it is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"reference data folder {SHARED_DATA} is absent")
    return SHARED_DATA


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if jax.default_backend() == "gpu":
        return
    skip_gpu = pytest.mark.skip(reason="needs a GPU (jax.default_backend() is not 'gpu')")
    for item in items:
        if "gpu" in item.keywords:
            item.add_marker(skip_gpu)
