"""The map demo job end to end: Hydra compose in-process and the real entry point."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
from hydra import compose, initialize_config_dir

from experiments import map_demo
from get_jax.mapping import octomap_io

ROOT = Path(__file__).resolve().parents[2]
SMALL = ["demo.n_scans=3", "demo.lidar.n_az=240", "demo.lidar.n_el=12"]


def test_config_composes_and_instantiates():
    with initialize_config_dir(str(ROOT / "configs"), version_base="1.3"):
        cfg = compose(config_name="map_demo")
        campus = compose(config_name="map_demo", overrides=["octomap=campus"])
    from omegaconf import OmegaConf

    from get_jax.mapping import octomap as om

    for c in (cfg, campus):
        spec, params = om.config_to_spec_params(OmegaConf.to_container(c.octomap))
        assert spec.n_blocks[0] > 0 and params.prob_hit == 0.7
    spec, _ = om.config_to_spec_params(OmegaConf.to_container(campus.octomap))
    assert spec.extent_m[0] >= 320 and spec.extent_m[1] >= 210 and spec.extent_m[2] >= 8
    assert spec.capacity_blocks * spec.bytes_per_block < 2e9


def test_demo_writes_stats_png_and_map(tmp_path):
    with initialize_config_dir(str(ROOT / "configs"), version_base="1.3"):
        cfg = compose(config_name="map_demo", overrides=SMALL)
    stats = map_demo.run(cfg, tmp_path)
    saved = json.loads((tmp_path / "map_stats.json").read_text())
    assert saved["n_scans"] == 3 and saved["occupied_voxels"] > 1000
    assert saved["free_voxels"] > saved["occupied_voxels"]
    per_class = saved["occupied_voxels_per_class"]
    assert per_class["ground"] > 0 and per_class["building"] > 0 and per_class["vehicle"] > 0
    png = (tmp_path / "map_topdown.png").read_bytes()
    assert png.startswith(b"\x89PNG") and len(png) > 10_000
    spec, params, state = octomap_io.load(tmp_path / "map.gjo")
    assert int(state.n_scans) == 3
    assert stats["outputs"]["png"].endswith("map_topdown.png")
    assert np.isfinite(saved["insert_ms_median_warm"])


def test_entry_point_runs(tmp_path):
    env = dict(os.environ, GET_JAX_CACHE_DIR=str(ROOT / ".jax_cache" / "tests"))
    out = subprocess.run(
        [sys.executable, "-m", "experiments.map_demo", f"hydra.run.dir={tmp_path}", *SMALL],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert "map_stats.json" in out.stdout and (tmp_path / "map_topdown.png").is_file()
