"""Shared fixtures of the search tests."""

from __future__ import annotations

import pytest

from get_jax.testing import compose_search


@pytest.fixture(scope="module")
def fast_cfg() -> dict:
    return compose_search()
