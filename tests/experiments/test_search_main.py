"""The main job (``make demo``, ``get-search``) end to end through its real entry point."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from hydra import compose, initialize_config_dir

ROOT = Path(__file__).resolve().parents[2]
FAST = [
    "scene=small",
    "sensor.lidar.points_per_scan=8000",
    "sensor.camera.width_px=360",
    "sensor.camera.height_px=180",
    "run.time_budget_s=120",
]


def _run(tmp_path: Path, *overrides: str, env_extra: dict | None = None):
    env = dict(os.environ, GET_JAX_CACHE_DIR=str(ROOT / ".jax_cache" / "tests"))
    env.pop("OPENAI_API_KEY", None)
    env.update(env_extra or {})
    return subprocess.run(
        [sys.executable, "-m", "experiments.search", f"hydra.run.dir={tmp_path}", *overrides],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )


def test_default_config_is_one_get_episode_in_the_campus():
    with initialize_config_dir(str(ROOT / "configs"), version_base="1.3"):
        cfg = compose(config_name="config")
    assert cfg.scene.scene == "campus" and cfg.method.name == "get"
    assert cfg.proposer.name == "simulated" and list(cfg.run.seeds) == [0]
    ev = cfg.evaluator
    weights = (ev.w_order, ev.w_safety, ev.w_revisit, ev.w_turn)
    assert weights == (2.5, 10.0, 3.0, 1.5) and ev.d_safe_m == 1.0
    assert cfg.logger.kind == "none"


def test_main_job_runs_an_episode_and_says_where_outputs_are(tmp_path):
    out = _run(tmp_path, *FAST)
    assert out.returncode == 0, out.stderr[-3000:]
    assert f"outputs in {tmp_path}" in out.stdout
    assert "decisions" in out.stdout  # progress lines
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["method"] == "get" and summary["scene"] == "small"
    rec = json.loads((tmp_path / "episodes.jsonl").read_text().splitlines()[0])
    assert rec["decisions"] > 0 and rec["path_length_m"] > 0
    assert (tmp_path / "episode_0_0.png").read_bytes().startswith(b"\x89PNG")


def test_real_proposer_without_key_fails_at_start_up(tmp_path):
    out = _run(tmp_path, *FAST, "proposer=gpt-4o-mini")
    assert out.returncode == 2
    assert "OPENAI_API_KEY" in out.stderr
    assert not (tmp_path / "episodes.jsonl").exists()


def test_console_script_finds_its_configs_from_any_directory(tmp_path):
    """``get-search`` (installed by pyproject) composes the configs outside the repository."""
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    exe = Path(sys.executable).parent / "get-search"
    if not exe.exists():
        exe = shutil.which("get-search")
    assert exe is not None, "get-search is not installed (pip install -e .)"
    out = subprocess.run(
        [str(exe), "--cfg", "job", "scene=small"], cwd=tmp_path, capture_output=True,
        text=True, timeout=120,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert "scene: small" in out.stdout
