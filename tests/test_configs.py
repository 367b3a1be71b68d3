"""Every option of every config group composes with the root config of the main job."""

from __future__ import annotations

from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
# Groups selected by the root config's defaults list (sensor is mounted five times: its options
# are checked in tests/sim/test_worlds.py).
GROUPS = [
    "scene", "method", "proposer", "evaluator", "octomap", "esdf", "roadmap", "perception",
    "planner", "memory", "tsp", "search", "logger",
]  # fmt: skip
CASES = [(g, p.stem) for g in GROUPS for p in sorted((CONFIGS / g).glob("*.yaml"))]


@pytest.mark.parametrize(("group", "option"), CASES, ids=[f"{g}={o}" for g, o in CASES])
def test_option_composes_with_root_config(group, option):
    with initialize_config_dir(str(CONFIGS), version_base="1.3"):
        cfg = compose(config_name="config", overrides=[f"{group}={option}"])
    node = OmegaConf.to_container(cfg[group], resolve=True)
    assert isinstance(node, dict) and node


def test_every_group_folder_is_covered():
    skip = {"hydra", "sensor", "experiment"}
    folders = {p.name for p in CONFIGS.iterdir() if p.is_dir()} - skip
    assert folders <= set(GROUPS), folders - set(GROUPS)
