"""The composed runner config of the search tests (small scene, fast sensors)."""

from __future__ import annotations

from pathlib import Path

from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

CONFIGS = Path(__file__).resolve().parents[2] / "configs"

# Small, fast settings: the small scene, a sparser LiDAR and a smaller panorama.
FAST = [
    "scene=small",
    "sensor.lidar.points_per_scan=8000",
    "sensor.camera.width_px=360",
    "sensor.camera.height_px=180",
    "run.png=false",
]


def compose_search(overrides: list[str] | None = None) -> dict:
    with initialize_config_dir(config_dir=str(CONFIGS), version_base="1.3"):
        cfg = compose(config_name="config", overrides=FAST + list(overrides or []))
    return OmegaConf.to_container(cfg, resolve=True)
