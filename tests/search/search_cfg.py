"""The composed runner config of the search tests (small scene, fast sensors)."""

from __future__ import annotations

from pathlib import Path

from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from get_jax.testing import FAST_SEARCH_OVERRIDES

CONFIGS = Path(__file__).resolve().parents[2] / "configs"

FAST = list(FAST_SEARCH_OVERRIDES)


def compose_search(overrides: list[str] | None = None) -> dict:
    with initialize_config_dir(config_dir=str(CONFIGS), version_base="1.3"):
        cfg = compose(config_name="config", overrides=FAST + list(overrides or []))
    return OmegaConf.to_container(cfg, resolve=True)
