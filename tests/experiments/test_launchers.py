"""The Hydra launcher configs (configs/hydra/launcher/): each composes, and tiny 2-job multiruns
go through joblib and through submitit's local executor (ray: where the extra is installed)."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = ROOT / "configs"
HERE = Path(__file__).resolve().parent
TINY_JOB = HERE / "tiny_job.py"
SEARCHPATH = f"hydra.searchpath=[file://{CONFIGS}]"

TARGETS = {
    "joblib": "hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher",
    "submitit_local": "hydra_plugins.hydra_submitit_launcher.submitit_launcher.LocalLauncher",
    "slurm": "hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher",
    "ray": "hydra_plugins.hydra_ray_launcher.ray_launcher.RayLauncher",
}


RAY_MISSING = (
    importlib.util.find_spec("hydra_plugins.hydra_ray_launcher") is None
    or importlib.util.find_spec("ray") is None
)
NO_RAY = pytest.mark.skipif(
    RAY_MISSING, reason="the optional `ray` extra (hydra-ray-launcher, ray) is not installed"
)


@pytest.mark.parametrize(
    "option", [pytest.param(o, marks=NO_RAY) if o == "ray" else o for o in sorted(TARGETS)]
)
def test_launcher_config_composes(option: str) -> None:
    with initialize_config_dir(str(HERE / "conf"), version_base="1.3"):
        cfg = compose(
            "tiny", overrides=[SEARCHPATH, f"hydra/launcher={option}"], return_hydra_config=True
        )
    launcher = OmegaConf.to_container(cfg.hydra.launcher, resolve=False)
    assert launcher["_target_"] == TARGETS[option]
    ours = CONFIGS / "hydra" / "launcher" / f"{option}.yaml"
    if not ours.is_file():  # the plugin's own config (joblib, ray): no file of ours shadows it
        return
    on_disk = yaml.safe_load(ours.read_text())
    on_disk.pop("defaults", None)  # the plugin's schema it extends
    for key, value in on_disk.items():  # our file, not the plugin's defaults, was used
        assert launcher[key] == value, key
    assert set(launcher) >= set(on_disk)


def test_no_launcher_config_triggers_hydra_s_deprecated_schema_matching() -> None:
    """A config file named like a plugin's ConfigStore node is matched against it, which Hydra
    1.1+ warns about (automatic schema matching, deprecated): none of ours does."""
    import warnings

    from hydra.core.config_store import ConfigStore

    with initialize_config_dir(str(CONFIGS), version_base="1.3"):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            compose("config", return_hydra_config=True)
    assert not [w for w in caught if "schema_matching" in str(w.message)]
    stored = set(ConfigStore.instance().repo["hydra"]["launcher"])
    ours = {p.name for p in (CONFIGS / "hydra" / "launcher").glob("*.yaml")}  # slurm.yaml
    assert not ours & stored


def _multirun(tmp_path: Path, *overrides: str, timeout_s: float = 120) -> Path:
    sweep = tmp_path / "sweep"
    env = dict(os.environ)
    for var in ("WANDB_API_KEY", "WANDB_MODE", "WANDB_DIR", "WANDB_RUN_ID"):
        env.pop(var, None)
    env["WANDB_BASE_URL"] = "http://127.0.0.1:9"  # a closed port: any traffic would fail
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    for var in ("WANDB_CONFIG_DIR", "WANDB_CACHE_DIR", "WANDB_DATA_DIR"):
        env[var] = str(tmp_path / "wandb_home" / var.lower())
    cmd = [sys.executable, str(TINY_JOB), "--multirun", "x=3,4", f"hydra.sweep.dir={sweep}"]
    proc = subprocess.run(
        [*cmd, SEARCHPATH, *overrides],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout_s,
        check=False,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return sweep


def _results(sweep: Path) -> dict[int, dict]:
    results = [json.loads(p.read_text()) for p in sorted(sweep.glob("*/result.json"))]
    return {r["x"]: r for r in results}


def test_joblib_two_jobs_each_with_its_own_wandb_run(tmp_path: Path) -> None:
    sweep = _multirun(
        tmp_path, "hydra/launcher=joblib", "hydra.launcher.n_jobs=2", "+logger=wandb_offline"
    )
    results = _results(sweep)
    assert sorted(results) == [3, 4]
    assert [results[x]["y"] for x in (3, 4)] == [9.0, 16.0]
    assert {r["launcher"] for r in results.values()} == {"joblib"}
    for job in ("0", "1"):  # each job: its own run, with its own resolved config
        (run,) = (sweep / job / "wandb").glob("offline-run-*")
        config = yaml.safe_load((run / "files" / "resolved_config.yaml").read_text())
        assert config["x"] == (3 if job == "0" else 4)
        assert config["logger"]["kind"] == "wandb_offline"
        # the run is named by the job's swept values (experiments.progress.job_label)
        assert f"x={config['x']}".encode() in next(run.glob("run-*.wandb")).read_bytes()


def test_submitit_local_executor_runs_two_jobs(tmp_path: Path) -> None:
    sweep = _multirun(tmp_path, "hydra/launcher=submitit_local", "hydra.launcher.timeout_min=5")
    results = _results(sweep)
    assert sorted(results) == [3, 4] and results[4]["y"] == 16.0
    assert {r["launcher"] for r in results.values()} == {"submitit_local"}
    assert list((sweep / ".submitit").glob("*/*_result.pkl"))  # went through submitit


@NO_RAY
def test_ray_local_instance_runs_two_jobs(tmp_path: Path) -> None:
    sweep = _multirun(tmp_path, "hydra/launcher=ray", timeout_s=300)
    assert sorted(_results(sweep)) == [3, 4]
