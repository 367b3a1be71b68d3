"""notebooks/analysis.ipynb and notebooks/ablation.ipynb: committed without outputs, and both
execute (nbclient, the .venv's kernel, GET_SMOKE=1) on the small real results that
tests/experiments/conftest.py builds."""

from __future__ import annotations

import importlib.util
import json
import shutil
from pathlib import Path

import nbformat
import numpy as np
import pytest
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ("analysis", "ablation")


def _builder():
    spec = importlib.util.spec_from_file_location(
        "report_results_builder", ROOT / "tests" / "experiments" / "conftest.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="session")
def nb_results(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The report tests' results, copied, with a task map where the short episodes found no
    target (so the task-map cell draws something)."""
    src = _builder().make_results_once(tmp_path_factory)
    dst = tmp_path_factory.mktemp("nb") / "results"
    shutil.copytree(src, dst)
    run = dst / "single" / "get_same"
    if not list(run.glob("task_maps_seed*.json")):
        from hydra import compose, initialize_config_dir
        from omegaconf import OmegaConf

        from get_jax.memory.store import TaskMapStore

        with initialize_config_dir(str(ROOT / "configs"), version_base="1.3"):
            mem = OmegaConf.to_container(compose("config").memory, resolve=True)
        store = TaskMapStore.from_config({**mem, "path": str(run / "task_maps_seed0.json")})
        rec = json.loads((run / "episodes.jsonl").read_text().splitlines()[0])
        store.record_success("vehicle", np.array([*rec["target_xy_m"], 0.7]), 2.0)
        store.save()
    return dst


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_committed_without_outputs(name: str) -> None:
    nb = nbformat.read(ROOT / "notebooks" / f"{name}.ipynb", as_version=4)
    nbformat.validate(nb)
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert cell.outputs == [] and cell.execution_count is None, cell.source[:60]


def _execute(name: str, results: Path, out: Path, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setenv("GET_RESULTS", str(results))
    monkeypatch.setenv("GET_SMOKE", "1")
    monkeypatch.setenv("GET_REPORT_OUT", str(out))
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    nb = nbformat.read(ROOT / "notebooks" / f"{name}.ipynb", as_version=4)
    client = NotebookClient(
        nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(ROOT)}}
    )
    client.execute()  # raises CellExecutionError on any failing cell
    text, images = [], 0
    for cell in nb.cells:
        for o in cell.get("outputs", []):
            if o.output_type == "stream":
                text.append(o.text)
            data = o.get("data", {})
            text.append(data.get("text/markdown", ""))
            images += "image/png" in data
    return "".join(text), images


def test_analysis_notebook_executes(nb_results: Path, tmp_path, monkeypatch) -> None:
    text, images = _execute("analysis", nb_results, tmp_path / "out", monkeypatch)
    assert "4 search runs, 1 learning folders, 1 rescore folders, 0 problems" in text
    assert "## Table 1: first-time search" in text and "## Missing / partial" in text
    assert "showing 2" in text  # the smoke switch: two trajectory panels
    assert "1 task-map files; showing 1" in text
    assert images >= 6  # bars, learning curves, calls, trajectories, task map, explored
    assert (tmp_path / "out" / "report.md").is_file()


def test_ablation_notebook_executes(nb_results: Path, tmp_path, monkeypatch) -> None:
    text, images = _execute("ablation", nb_results, tmp_path / "out", monkeypatch)
    assert "2 weight settings, 1 rescore folders" in text
    assert "| small | get | evaluator.w_turn |" in text  # the on / off table
    assert "200 weight vectors" in text and "corr(w_turn / sum, changed)" in text
    assert images >= 3  # the one-weight bar chart, the report's heat map, the rescore hexbins


def test_make_notebooks_reads_a_relative_GET_RESULTS_and_writes_under_outputs(
    nb_results: Path, tmp_path, monkeypatch
) -> None:
    """``python -m experiments.notebooks`` (``make notebooks``) from another directory: a
    GET_RESULTS relative to the repository root is found, and nothing is written into
    notebooks/."""
    import os

    from experiments.notebooks import main

    before = sorted(p.name for p in (ROOT / "notebooks").iterdir())
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("GET_RESULTS", os.path.relpath(nb_results, ROOT))
    monkeypatch.setenv("GET_SMOKE", "1")
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    monkeypatch.delenv("GET_REPORT_OUT", raising=False)
    assert main(["analysis", "--out", "nb_out"]) == 0
    nb = nbformat.read(tmp_path / "nb_out" / "analysis.ipynb", as_version=4)
    text = "".join(o.get("text", "") for c in nb.cells for o in c.get("outputs", []))
    assert "4 search runs" in text  # found through the relative path
    assert (tmp_path / "nb_out" / "analysis_report" / "report.md").is_file()
    assert sorted(p.name for p in (ROOT / "notebooks").iterdir()) == before
