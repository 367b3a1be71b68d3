"""The logger config group and experiments/logger.py (wandb offline writes a run, no network)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from experiments.logger import NullLogger, WandbLogger, make_logger

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def _compose(option: str):
    # No primary config: the group is checked on its own, whatever config.yaml's defaults hold.
    with initialize_config_dir(str(CONFIGS), version_base="1.3"):
        return compose(config_name=None, overrides=[f"+logger={option}"]).logger


@pytest.fixture
def offline_env(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """wandb state kept under tmp_path; any attempt to reach a server would hit a closed port."""
    for var in ("WANDB_API_KEY", "WANDB_MODE", "WANDB_DIR", "WANDB_RUN_ID", "WANDB_RESUME"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("WANDB_BASE_URL", "http://127.0.0.1:9")
    for var in ("WANDB_CONFIG_DIR", "WANDB_CACHE_DIR", "WANDB_DATA_DIR", "WANDB_ARTIFACT_DIR"):
        monkeypatch.setenv(var, str(tmp_path / "wandb_home" / var.lower()))
    monkeypatch.setenv("WANDB_DISABLE_CODE", "true")
    monkeypatch.setenv("WANDB_SILENT", "true")
    return tmp_path


def test_every_option_composes() -> None:
    kinds = {opt: _compose(opt).kind for opt in ("none", "wandb_offline", "wandb")}
    assert kinds == {"none": "none", "wandb_offline": "wandb_offline", "wandb": "wandb"}


def test_none_does_nothing(tmp_path: Path) -> None:
    log = make_logger(_compose("none"), tmp_path / "run", {"a": 1})
    assert isinstance(log, NullLogger)
    log.log({"x": 1.0}, step=0)
    log.log_table("t", ["a"], [[1]])
    log.summary({"x": 1.0})
    log.close()
    assert not (tmp_path / "run").exists()  # writes nothing
    assert isinstance(make_logger(None, tmp_path, {}), NullLogger)


def test_bad_kind_and_online_without_key(offline_env: Path) -> None:
    with pytest.raises(ValueError, match="logger.kind"):
        make_logger({"kind": "tensorboard"}, offline_env, {})
    with pytest.raises(RuntimeError, match="WANDB_API_KEY"):
        make_logger(_compose("wandb"), offline_env / "run", {"a": 1})
    assert not (offline_env / "run").exists()


def test_offline_writes_a_run_folder_with_the_config(offline_env: Path) -> None:
    resolved = {"seed": 7, "planner": {"w_order": 0.5}, "tag": "unit"}
    cfg = OmegaConf.merge(_compose("wandb_offline"), {"name": "unit-run", "tags": ["t1"]})
    with make_logger(cfg, offline_env / "run", resolved) as log:
        assert isinstance(log, WandbLogger)
        for step in range(3):
            log.log({"path_length_m": 10.0 + step}, step=step)
        log.log_table("table1", ["method", "spl"], [["get", 0.9], ["greedy", 0.5]])
        log.summary({"success_rate": 0.75})
        run_dir = log.run_dir
    runs = sorted((offline_env / "run" / "wandb").glob("offline-run-*"))
    assert runs == [run_dir] and run_dir.is_dir()
    config = yaml.safe_load((run_dir / "files" / "resolved_config.yaml").read_text())
    assert config == resolved
    (log_file,) = run_dir.glob("run-*.wandb")  # the offline log `wandb sync` uploads
    raw = log_file.read_bytes()
    assert b'{"w_order":0.5}' in raw and b"success_rate" in raw  # config and summary recorded
    assert (run_dir / "files" / "media" / "table").is_dir()


def _offline_run(root: Path) -> Path:
    (run,) = sorted((root / "wandb").glob("offline-run-*"))
    return run


def test_search_job_logs_pictures_a_decision_table_and_its_files(offline_env: Path) -> None:
    from experiments.search import run
    from get_jax.testing import FAST_SEARCH_OVERRIDES

    overrides = [*FAST_SEARCH_OVERRIDES, "run.png=true", "run.time_budget_s=8",
                 "logger=wandb_offline", "logger.name='method=get,scene=small'"]  # fmt: skip
    with initialize_config_dir(str(CONFIGS), version_base="1.3"):
        cfg = compose("config", overrides=overrides)
    out = offline_env / "job"
    summary = run(cfg, out)
    assert summary["records"] and (out / "episode_0_0.png").is_file()
    wb = _offline_run(out)
    media = wb / "files" / "media"
    assert list((media / "images").glob("episode_*.png"))  # the episode's picture
    assert list((media / "table").glob("decisions_*.table.json"))  # one row per decision
    raw = next(wb.glob("run-*.wandb")).read_bytes()
    assert b"results-job" in raw and b"search-results" in raw  # the files as an artifact
    assert b"method=get,scene=small" in raw  # the run is named by its swept values


def test_dout_learning_has_the_logger_option(offline_env: Path) -> None:
    import os
    import subprocess
    import sys

    root = CONFIGS.parent
    out = offline_env / "learn"
    env = dict(os.environ, PYTHONPATH=str(root))
    cmd = [
        sys.executable,
        "-m",
        "experiments.dout_learning",
        f"out_dir={out}",
        "logger=wandb_offline",
        "sequence.num_tasks=2",
        "sequence.decisions_per_task=2",
    ]
    proc = subprocess.run(cmd, cwd=offline_env, env=env, capture_output=True, text=True,
                          timeout=300, check=False)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    wb = _offline_run(out)
    assert list((wb / "files" / "media" / "images").glob("learning_curve_*.png"))
    assert list((wb / "files" / "media" / "table").glob("learning_curve_*.table.json"))
    assert b"dout-learning" in next(wb.glob("run-*.wandb")).read_bytes()
