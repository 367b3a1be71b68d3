"""Small real results for the report and notebook tests (session-scoped, built once).

``results`` (a folder) holds:

- ``single/get_same``: GET, 1 seed x 2 episodes, same task (Table 1 episode 0, Table 2 same task);
- ``single/fn_changed``: frontier_nearest, 1 seed x 2 episodes, ``run.change_task`` (Table 2
  changed task);
- ``ablation``: a Hydra multirun folder over ``evaluator.w_turn=0,1.5`` (GET, 1 episode each),
  laid out as Hydra's basic sweeper writes it (``multirun.yaml``, job folders ``0/``, ``1/`` with
  ``.hydra/{config,overrides}.yaml``), each job's outputs produced by the real runner;
- ``learning``: an ``experiments/dout_learning.py`` folder (4 tasks x 3 decisions);
- ``rescore``: ``experiments/rescore.py`` over the GET runs' recorded decisions (200 weights).

Episodes run on the small scene with fast sensors (``get_jax.testing.FAST_SEARCH_OVERRIDES``)
and a short time budget, in this process: about 30-60 s on the 2-core machine, compile included.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import pytest
import yaml
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = ROOT / "configs"
FAST = [
    "scene=small",
    "sensor.lidar.points_per_scan=8000",
    "sensor.camera.width_px=360",
    "sensor.camera.height_px=180",
    "run.png=false",
    "run.time_budget_s=40",
]
BASIC_SWEEPER = "hydra._internal.core_plugins.basic_sweeper.BasicSweeper"
ABLATION_SWEEP = ["method=get", "evaluator.w_turn=0,1.5"]
ABLATION_JOBS = [["method=get", "evaluator.w_turn=0"], ["method=get", "evaluator.w_turn=1.5"]]


def _compose(overrides: list[str]):
    with initialize_config_dir(config_dir=str(CONFIGS), version_base="1.3"):
        return compose(config_name="config", overrides=FAST + overrides)


def _run(overrides: list[str], out: Path) -> dict:
    from get_jax.sim.runner import run_from_config

    cfg = _compose(overrides)
    return run_from_config(OmegaConf.to_container(cfg, resolve=True), out)


def _hydra_job(sweep: Path, num: int, overrides: list[str]) -> Path:
    """One job folder as Hydra's launcher leaves it, with the real runner's outputs."""
    job = sweep / str(num)
    (job / ".hydra").mkdir(parents=True)
    cfg = _compose(overrides)
    (job / ".hydra" / "config.yaml").write_text(OmegaConf.to_yaml(cfg))
    (job / ".hydra" / "overrides.yaml").write_text(yaml.safe_dump(FAST + overrides))
    _run(overrides, job)
    return job


def make_results(root: Path) -> Path:
    """Build the folder described in the module docstring under ``root``; returns ``root``."""
    _run(["method=get", "run.episodes=2"], root / "single" / "get_same")
    _run(
        ["method=frontier_nearest", "run.episodes=2", "run.change_task=true"],
        root / "single" / "fn_changed",
    )
    sweep = root / "ablation"
    sweep.mkdir(parents=True)
    multirun = {
        "hydra": {
            "mode": "MULTIRUN",
            "sweeper": {"_target_": BASIC_SWEEPER, "max_batch_size": None, "params": None},
            "sweep": {"dir": str(sweep), "subdir": "${hydra.job.num}"},
            "overrides": {"hydra": ["hydra.mode=MULTIRUN"], "task": FAST + ABLATION_SWEEP},
        }
    }
    (sweep / "multirun.yaml").write_text(yaml.safe_dump(multirun))
    for i, job in enumerate(ABLATION_JOBS):
        _hydra_job(sweep, i, job)
    from experiments.dout_learning import run_learning

    with initialize_config_dir(str(CONFIGS), version_base=None):
        lcfg = compose(
            config_name="dout_learning",
            overrides=[
                f"out_dir={root / 'learning'}",
                "sequence.num_tasks=4",
                "sequence.decisions_per_task=3",
            ],
        )
    (root / "learning").mkdir(parents=True)
    run_learning(OmegaConf.to_container(lcfg, resolve=True))
    from experiments.rescore import main as rescore_main

    gets = [str(root / "single" / "get_same"), str(sweep)]
    # the ablation sweep records under several weights: pooled on purpose (the report reads it)
    argv = [*gets, "--out", str(root / "rescore"), "--weights", "200", "--pool-weights"]
    assert rescore_main(argv) == 0
    return root


def make_results_once(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The session's results folder, built by the first caller (the report tests here and
    tests/test_notebooks.py share it)."""
    root = tmp_path_factory.getbasetemp() / "report_results"
    if not (root / ".complete").is_file():
        shutil.rmtree(root, ignore_errors=True)
        make_results(root)
        (root / ".complete").write_text("")
    return root


@pytest.fixture(scope="session")
def results(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Small real results (module docstring); read-only: copy before changing them."""
    return make_results_once(tmp_path_factory)


if __name__ == "__main__":  # build the folder by hand: python tests/experiments/conftest.py DIR
    make_results(Path(sys.argv[1]))
