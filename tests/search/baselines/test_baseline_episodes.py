"""Every baseline's method config composes, and a short episode of each in the small scene
(low sensor rates, 40 s of simulated time) runs through the shared agent to the end.

The episodes are short (not to success) to keep the suite fast: a full 300 s small-scene
episode takes 25-55 s of wall time per baseline on this machine.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from get_jax.search.baselines import BASELINES, build_baseline
from get_jax.search.mapstack import MapStack
from get_jax.search.motion import MotionConfig, MotionPlanner
from get_jax.search.strategy import FRONTIER, SearchTask
from get_jax.sim.runner import build_episode

CONFIGS = Path(__file__).resolve().parents[3] / "configs"
FAST = [
    "scene=small",
    "sensor.lidar.points_per_scan=4000",
    "sensor.camera.width_px=240",
    "sensor.camera.height_px=120",
    "run.png=false",
    "run.time_budget_s=40",
]


def _compose(method: str) -> dict:
    with initialize_config_dir(config_dir=str(CONFIGS), version_base="1.3"):
        cfg = compose(config_name="config", overrides=FAST + [f"method={method}"])
    return OmegaConf.to_container(cfg, resolve=True)


@pytest.mark.parametrize("method", sorted(BASELINES))
def test_method_config_composes(method):
    cfg = _compose(method)
    assert cfg["method"]["name"] == method
    s = build_baseline(cfg["method"], cfg)
    assert s.name == method and type(s) is BASELINES[method]
    # every YAML key is a config field (from_config refuses unknown keys), values as written
    for k, v in cfg["method"].items():
        if k != "frontier":
            got = getattr(s.config, k)
            got = dict(got) if isinstance(v, dict) else list(got) if isinstance(v, list) else got
            assert got == v, k


def test_short_episode_of_each_baseline():
    agent_mod = pytest.importorskip("get_jax.search.agent")
    cfg = _compose("frontier_nearest")
    acfg = dict(cfg["search"]["agent"])
    ep = build_episode(cfg, seed=1)
    w = ep.scene.world
    for method in sorted(BASELINES):
        mcfg = _compose(method)
        obs = ep.reset(1)
        maps = MapStack(mcfg, ep.scene.class_names, w.origin_xy_m, w.size_m)
        motion = MotionPlanner(MotionConfig.from_config(mcfg["search"]["motion"]),
                               mcfg["planner"], maps)  # fmt: skip
        # approach_candidates off: the frontier choice drives (vehicles are everywhere here)
        strategy = build_baseline({**mcfg["method"], "approach_candidates": False}, mcfg)
        agent = agent_mod.SearchAgent(maps, motion, strategy,
                                      agent_mod.AgentConfig.from_config(acfg))  # fmt: skip
        t = ep.info.task
        agent.reset(SearchTask(target_class=t.class_name, instance_name=t.instance_name))
        n = 0
        while not ep.info.done and n < 60:
            obs = ep.step(agent.act(obs), model_calls=agent.last_model_calls)
            n += 1
        info = ep.info
        assert info.done, method
        assert not any(r["llm"] for r in agent.records)
        frontier = [r for r in agent.records if r["mode"] == FRONTIER]
        goals = [r for r in frontier if r["goal_xy_m"] is not None]
        assert len(goals) >= len(frontier) // 2, method
        assert any(method in r for r in frontier), method
        assert info.path_length_m > 5.0, (method, info.summary())
        assert np.isfinite(info.path_length_m)
        json.dumps(agent.records)  # records are JSON-serialisable
