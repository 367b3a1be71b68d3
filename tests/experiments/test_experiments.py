"""The experiment configs (configs/experiment/): each composes with its primary config and holds
only overrides, and a tiny version of each runs end to end through its entry point: the small
scene with fast sensors, one seed, a short time budget, 2 sweep points through joblib (2 jobs)."""

from __future__ import annotations

import csv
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
from get_jax.testing import FAST_SEARCH_OVERRIDES  # noqa: E402

FAST = list(FAST_SEARCH_OVERRIDES)


METHODS = ["get", "frontier_nearest", "frontier_tsp", "hierarchical_coverage", "semantic_frontier"]
SEARCH = {  # experiment -> (primary config, module)
    "first_search": ("config", "experiments.search"),
    "first_search_heldout": ("config", "experiments.search"),
    "repeated_search_same": ("config", "experiments.search"),
    "repeated_search_changed": ("config", "experiments.search"),
    "module_timing": ("config", "experiments.search"),
    "ablation_weights": ("config", "experiments.search"),
    "gmm_fading": ("config", "experiments.search"),
    "proposer_ladder": ("config", "experiments.search"),
    "ablation_additions": ("config", "experiments.search"),
    "dout_vs_dot": ("dout_learning", "experiments.dout_learning"),
    "proposer_learning": ("dout_learning", "experiments.dout_learning"),
}


def _compose(name: str, *overrides: str):
    primary = SEARCH[name][0]
    with initialize_config_dir(str(CONFIGS), version_base="1.3"):
        return compose(primary, overrides=[f"+experiment={name}", *overrides],
                       return_hydra_config=True)  # fmt: skip


def _sweep(cfg) -> dict[str, list[str]]:
    params = OmegaConf.to_container(cfg.hydra.sweeper.params, resolve=False)
    return {k: str(v).split(",") for k, v in params.items()}


def test_every_experiment_file_is_tested() -> None:
    assert {p.stem for p in (CONFIGS / "experiment").glob("*.yaml")} == set(SEARCH)


@pytest.mark.parametrize("name", sorted(SEARCH))
def test_experiment_holds_only_overrides_and_documents_its_command(name: str) -> None:
    text = (CONFIGS / "experiment" / f"{name}.yaml").read_text()
    assert text.startswith("# @package _global_\n")
    primary, module = SEARCH[name]
    assert f"python -m {module} -m +experiment={name}" in text  # the exact command line
    assert "Writes " in text and "Small version" in text
    body = yaml.safe_load(text)
    with initialize_config_dir(str(CONFIGS), version_base="1.3"):
        base = compose(primary)
    assert set(body) - {"defaults", "hydra"} <= set(base), "a key the primary config lacks"
    for entry in body.get("defaults", []):  # overrides of the primary's groups, or another
        if isinstance(entry, str):  # experiment this one extends
            assert (CONFIGS / "experiment" / f"{entry}.yaml").is_file(), entry
            continue
        ((key, _),) = entry.items()
        assert key.startswith("override /"), entry


def test_table_experiments_compose() -> None:
    cfg = _compose("first_search")
    assert _sweep(cfg) == {"method": METHODS, "scene": ["campus", "buildings"]}
    assert list(cfg.run.seeds) == list(range(30)) and cfg.run.episodes == 1
    held = _compose("first_search_heldout")  # the same table on seeds no choice was made on
    assert _sweep(held) == _sweep(cfg) and list(held.run.seeds) == list(range(100, 130))
    assert held.run.episodes == 1 and not held.run.change_task
    assert "first_search_heldout" in str(held.hydra.sweep.dir)
    for name, change in (("repeated_search_same", False), ("repeated_search_changed", True)):
        cfg = _compose(name)
        assert _sweep(cfg) == {"method": METHODS, "scene": ["campus", "buildings"]}
        assert cfg.run.episodes >= 4 and cfg.run.keep_map and cfg.run.change_task is change
        assert len(cfg.run.seeds) == 10
    cfg = _compose("module_timing")
    assert cfg.method.name == "get" and _sweep(cfg) == {"scene": ["campus", "buildings"]}
    assert cfg.hydra.launcher.n_jobs == 1
    # a run.seeds override gives the small version; the command line replaces a sweep
    assert list(_compose("first_search", "run.seeds=[0,1]").run.seeds) == [0, 1]


def test_ablation_and_fading_compose() -> None:
    cfg = _compose("ablation_weights")
    sweep = _sweep(cfg)
    paper = {"evaluator.w_order": "2.5", "evaluator.w_safety": "10.0",
             "evaluator.w_revisit": "3.0", "evaluator.w_turn": "1.5"}  # fmt: skip
    for key, value in paper.items():  # each term at the paper's value or switched off
        assert sweep[key] == [value, "0.0"]
        assert float(OmegaConf.select(cfg, key)) == float(value)  # unswept: the paper's
    assert cfg.method.name == "get" and cfg.run.episodes == 1
    cfg = _compose("gmm_fading")
    assert _sweep(cfg)["memory.params.fade_rate"] == ["0.0", "0.3", "0.9"]
    assert cfg.memory.params.fade_rate == 0.3  # configs/memory/default.yaml
    assert cfg.run.move_target and not cfg.run.change_task and cfg.run.episodes >= 4
    assert cfg.run.move_from_episode == 1 and cfg.run.move_min_distance_m > 0
    assert cfg.method.name == "get" and _sweep(cfg)["scene"] == ["campus"]


def test_ladder_and_additions_compose() -> None:
    cfg = _compose("proposer_ladder")
    rungs = ["random", "heading", "simulated", "oracle"]
    assert _sweep(cfg) == {"proposer": rungs, "scene": ["campus", "buildings"]}
    for rung in rungs:  # every rung is a proposer profile
        assert (CONFIGS / "proposer" / f"{rung}.yaml").is_file()
    assert cfg.method.name == "get" and list(cfg.run.seeds) == list(range(30))
    cfg = _compose("ablation_additions")
    toggles = _sweep(cfg)["+ablate"]
    assert toggles[0] == "none" and len(set(toggles)) == len(toggles)
    assert {p.stem for p in (CONFIGS / "ablate").glob("*.yaml")} == set(toggles)
    for toggle in toggles:  # each toggle composes and changes GET's config (none: nothing)
        with initialize_config_dir(str(CONFIGS), version_base="1.3"):
            base = compose("config", overrides=["method=get"])
            changed = compose("config", overrides=["method=get", f"+ablate={toggle}"])
        differs = OmegaConf.to_container(base) != OmegaConf.to_container(changed)
        assert differs is (toggle != "none"), toggle
    assert list(cfg.run.seeds) == list(range(30))


def test_dout_experiments_compose_against_dout_learning() -> None:
    cfg = _compose("dout_vs_dot")
    assert cfg.dot is True and list(cfg.variants) == ["learning_on"]
    assert _sweep(cfg) == {"sequence.scene": ["campus", "buildings"]}
    cfg = _compose("proposer_learning")
    assert _sweep(cfg) == {
        "proposer.score_noise": ["0.05", "0.1", "0.3"],
        "proposer.learning_rate": ["0.3", "1.0"],
    }
    assert list(cfg.variants) == ["learning_on", "learning_off"]
    assert cfg.proposer.kind == "simulated"
    for name in ("dout_vs_dot", "proposer_learning"):
        cfg = _compose(name)
        assert (
            OmegaConf.to_container(cfg, resolve=False)["out_dir"] == "${hydra:runtime.output_dir}"
        )
        assert "${out_dir}" not in str(cfg.hydra.run.dir)  # no cycle with out_dir
        assert cfg.hydra.launcher._target_.endswith("JoblibLauncher")


# ------------------------------------------------------------------------------ tiny runs

TINY = {  # experiment -> overrides giving 2 sweep points
    "first_search": ["method=get,frontier_nearest", "run.time_budget_s=15"],
    "repeated_search_same": ["method=get,frontier_nearest", "run.episodes=2",
                             "run.time_budget_s=8"],
    "repeated_search_changed": ["method=get,frontier_nearest", "run.episodes=2",
                                "run.time_budget_s=8"],
    "module_timing": ["run.seeds=[0],[1]", "run.time_budget_s=8"],
    "ablation_weights": ["evaluator.w_order=2.5", "evaluator.w_safety=10.0,0.0",
                         "evaluator.w_revisit=3.0", "evaluator.w_turn=1.5",
                         "run.time_budget_s=8"],
    "gmm_fading": ["run.episodes=2", "memory.params.fade_rate=0.0,0.9", "run.time_budget_s=8",
                   "run.move_min_distance_m=5.0"],  # the small scene's parking places
    "proposer_ladder": ["proposer=heading,oracle", "scene=small", "run.oracle_tau=true",
                        "run.time_budget_s=8"],
    "ablation_additions": ["+ablate=none,mark_checked", "scene=small", "run.time_budget_s=8"],
    "dout_vs_dot": ["sequence.num_tasks=2", "sequence.decisions_per_task=2"],
    "proposer_learning": ["sequence.num_tasks=2", "sequence.decisions_per_task=2",
                          "proposer.score_noise=0.05,0.3", "proposer.learning_rate=1.0"],
}  # fmt: skip


def _tiny(tmp_path: Path, name: str) -> list[Path]:
    sweep = tmp_path / name
    module = SEARCH[name][1]
    fast = [*FAST, "run.seeds=[0]"] if module == "experiments.search" else []
    env = dict(os.environ, GET_JAX_CACHE_DIR=str(ROOT / ".jax_cache" / "tests"))
    env.pop("OPENAI_API_KEY", None)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    cmd = [sys.executable, "-m", module, "-m", f"+experiment={name}", *fast, *TINY[name],
           f"hydra.sweep.dir={sweep}", "hydra.launcher.n_jobs=2"]  # fmt: skip
    proc = subprocess.run(
        cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300, check=False
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    jobs = sorted(p for p in sweep.iterdir() if p.is_dir())
    assert [j.name for j in jobs] == ["0", "1"]
    for job in jobs:  # through joblib, with 2 jobs at a time
        hyd = yaml.safe_load((job / ".hydra" / "hydra.yaml").read_text())["hydra"]
        assert hyd["runtime"]["choices"]["hydra/launcher"] == "joblib"
        assert hyd["launcher"]["n_jobs"] == 2
    return jobs


def _overrides(job: Path) -> list[str]:
    return yaml.safe_load((job / ".hydra" / "overrides.yaml").read_text())


def _episodes(job: Path) -> list[dict]:
    return [json.loads(x) for x in (job / "episodes.jsonl").read_text().splitlines()]


def test_tiny_first_search_and_rescore_of_its_decisions(tmp_path: Path) -> None:
    jobs = _tiny(tmp_path, "first_search")
    methods = {json.loads((j / "summary.json").read_text())["method"]: j for j in jobs}
    assert set(methods) == {"get", "frontier_nearest"}
    for job in jobs:
        (rec,) = _episodes(job)
        assert rec["scene"] == "small" and rec["episode"] == 0 and rec["decisions"] > 0
    assert list(methods["get"].glob("sequence_0_0.npz"))
    from experiments import rescore

    out = tmp_path / "rescore"
    assert rescore.main([str(tmp_path / "first_search"), "--out", str(out), "--weights", "50"]) == 0
    doc = json.loads((out / "rescore.json").read_text())
    paper = doc["named"][0]
    assert paper["kind"] == "paper" and paper["agree_recorded"] == 1.0  # recorded D*_0 reproduced
    assert doc["num_decisions"] >= 1 and len(doc["sources"]) == 1


@pytest.mark.parametrize("name", ["repeated_search_same", "repeated_search_changed"])
def test_tiny_repeated_search(tmp_path: Path, name: str) -> None:
    for job in _tiny(tmp_path, name):
        recs = _episodes(job)
        assert [r["episode"] for r in recs] == [0, 1]
        change = name.endswith("changed")
        assert all(r["change_task"] is change for r in recs)
        if not change:  # same task: the first episode's target and start
            assert recs[0]["task"] == recs[1]["task"]
            assert recs[0]["start_pose"] == recs[1]["start_pose"]
        summary = json.loads((job / "summary.json").read_text())
        assert set(summary["by_episode_index"]) == {"0", "1"}


def test_tiny_module_timing(tmp_path: Path) -> None:
    keys = {"label_points_ms", "perception_ms", "octomap_ms", "esdf_ms", "astar_ms",
            "trajectory_ms", "model_ms", "evaluator_ms", "cycle_ms"}  # fmt: skip
    seeds = set()
    for job in _tiny(tmp_path, "module_timing"):
        (rec,) = _episodes(job)
        assert rec["method"] == "get"
        seeds.add(rec["seed"])
        first = json.loads((job / f"decisions_{rec['seed']}_0.jsonl").read_text().splitlines()[0])
        assert keys <= set(first["wall_ms"])
    assert seeds == {0, 1}


def test_tiny_ablation_weights(tmp_path: Path) -> None:
    w_safety = set()
    for job in _tiny(tmp_path, "ablation_weights"):
        assert _episodes(job)[0]["method"] == "get"
        ov = dict(o.split("=", 1) for o in _overrides(job))
        w_safety.add(float(ov["evaluator.w_safety"]))
        # the recorded D* came from this job's weights
        dec = [json.loads(x) for x in (job / "decisions_0_0.jsonl").read_text().splitlines()]
        assert any("dout" in d for d in dec)
    assert w_safety == {0.0, 10.0}


def test_tiny_gmm_fading(tmp_path: Path) -> None:
    fades = set()
    for job in _tiny(tmp_path, "gmm_fading"):
        ov = dict(o.split("=", 1) for o in _overrides(job))
        fades.add(float(ov["memory.params.fade_rate"]))
        recs = _episodes(job)
        assert [r["episode"] for r in recs] == [0, 1] and all(r["move_target"] for r in recs)
        assert [r["target_moved"] for r in recs] == [False, True]
        assert (
            recs[0]["task"] == recs[1]["task"] and recs[0]["target_xy_m"] != recs[1]["target_xy_m"]
        )
    assert fades == {0.0, 0.9}


def test_tiny_proposer_ladder(tmp_path: Path) -> None:
    rungs = set()
    for job in _tiny(tmp_path, "proposer_ladder"):
        rungs.add(dict(o.split("=", 1) for o in _overrides(job))["proposer"])
        dec = [json.loads(x) for x in (job / "decisions_0_0.jsonl").read_text().splitlines()]
        douts = [d for d in dec if "dout" in d]
        assert douts and all(-1.0 <= d["oracle"]["tau_ranked"] <= 1.0 for d in douts)
    assert rungs == {"heading", "oracle"}


def test_tiny_ablation_additions(tmp_path: Path) -> None:
    toggles = set()
    for job in _tiny(tmp_path, "ablation_additions"):
        toggles.add(dict(o.split("=", 1) for o in _overrides(job))["+ablate"])
        assert _episodes(job)[0]["method"] == "get"
    assert toggles == {"none", "mark_checked"}


def test_tiny_dout_vs_dot(tmp_path: Path) -> None:
    scenes = set()
    for job in _tiny(tmp_path, "dout_vs_dot"):
        summary = json.loads((job / "summary.json").read_text())
        assert "tasks_to_convergence" in summary
        rows = list(csv.DictReader((job / "calls_per_task.csv").open()))
        assert len(rows) == 2 and float(rows[0]["dot"]) >= 1
        assert (job / "records_dot.jsonl").is_file() and (job / "sequence.npz").is_file()
        scenes.add(dict(o.split("=", 1) for o in _overrides(job))["sequence.scene"])
    assert scenes == {"campus", "buildings"}


def test_tiny_proposer_learning(tmp_path: Path) -> None:
    noise = set()
    for job in _tiny(tmp_path, "proposer_learning"):
        rows = list(csv.DictReader((job / "learning_curve.csv").open()))
        assert {r["variant"] for r in rows} == {"learning_on", "learning_off"}
        assert len(rows) == 2 * 4  # 2 variants x 2 tasks x 2 decisions
        noise.add(float(dict(o.split("=", 1) for o in _overrides(job))["proposer.score_noise"]))
        assert (job / "learning_curve.png").read_bytes().startswith(b"\x89PNG")
    assert noise == {0.05, 0.3}
