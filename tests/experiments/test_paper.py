"""experiments/paper.py: every experiment's sweep expanded at its documented size into stable
job folders, a tiny run that resumes (finished jobs kept, a partial job's finished seeds kept),
the dry run, a partial job resumed only with the config that wrote it,
and the results page it ends with."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from experiments import paper
from experiments.report import git_commit
from get_jax.testing import FAST_SEARCH_OVERRIDES

ROOT = Path(__file__).resolve().parents[2]

SIZES = {  # experiment -> jobs at the documented size (the product of its sweep)
    "first_search": 10, "first_search_heldout": 10, "repeated_search_same": 10,
    "repeated_search_changed": 10,
    "module_timing": 2, "dout_vs_dot": 2, "proposer_learning": 6, "ablation_weights": 32,
    "gmm_fading": 3, "proposer_ladder": 8, "ablation_additions": 6,
}  # fmt: skip


def test_every_experiment_is_planned_at_its_documented_size(tmp_path: Path) -> None:
    known = paper.experiments()
    assert set(known) == set(SIZES)
    assert list(known)[:5] == ["first_search", "first_search_heldout", "repeated_search_same",
                               "repeated_search_changed", "module_timing"]  # fmt: skip
    assert known["dout_vs_dot"] == "dout_learning" and known["first_search"] == "search"
    for name, module in known.items():
        jobs, multirun = paper.plan(name, module, tmp_path)
        assert len(jobs) == SIZES[name], name
        assert len({j.folder for j in jobs}) == len(jobs)  # one stable folder per point
        assert all(j.folder.parent == tmp_path / name for j in jobs)
        assert all(j.overrides[0] == f"+experiment={name}" for j in jobs)
        assert all(j.state() == "missing" for j in jobs)
        assert multirun["hydra"]["overrides"]["task"] == [f"+experiment={name}"]
    jobs, _ = paper.plan("ablation_weights", "search", tmp_path)
    assert jobs[0].folder.name == "w_order=2.5,w_safety=10.0,w_revisit=3.0,w_turn=1.5,scene=campus"
    jobs, _ = paper.plan("ablation_additions", "search", tmp_path)
    assert jobs[0].overrides[1] == "+ablate=none" and jobs[0].label == "ablate=none,scene=campus"


def test_extra_overrides_replace_a_sweep_and_fix_the_rest(tmp_path: Path) -> None:
    jobs, multirun = paper.plan("first_search", "search", tmp_path,
                                ["run.seeds=[0]", "method=get,frontier_tsp", "scene=small",
                                 "hydra.launcher.n_jobs=2"])  # fmt: skip
    assert [j.label for j in jobs] == ["method=get", "method=frontier_tsp"]
    assert jobs[0].overrides == ("+experiment=first_search", "method=get", "scene=small",
                                 "run.seeds=[0]")  # fmt: skip
    assert multirun["hydra"]["sweeper"]["params"]["method"] == "get,frontier_tsp"


def _paper(tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, GET_JAX_CACHE_DIR=str(ROOT / ".jax_cache" / "tests"))
    env.pop("OPENAI_API_KEY", None)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    tiny = [*FAST_SEARCH_OVERRIDES, "run.seeds=[0]", "run.time_budget_s=8",
            "method=get,frontier_nearest"]  # fmt: skip
    cmd = [sys.executable, "-m", "experiments.paper", "--root", str(tmp_path / "paper"),
           "--results", str(tmp_path / "docs" / "results.md"), "--only", "first_search", *args,
           "--", *tiny]  # fmt: skip
    return subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=400, check=False)  # fmt: skip


def test_tiny_run_resumes_and_ends_with_the_results_page(tmp_path: Path) -> None:
    proc = _paper(tmp_path, "--dry-run")
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "first_search: 2 jobs: 2 missing" in proc.stdout and "2 jobs to run" in proc.stdout
    assert not (tmp_path / "paper").exists()  # a dry run writes nothing
    proc = _paper(tmp_path)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    sweep = tmp_path / "paper" / "first_search"
    get, fn = sweep / "method=get", sweep / "method=frontier_nearest"
    for job in (get, fn):
        assert json.loads((job / paper.DONE).read_text())["overrides"][0] == (
            "+experiment=first_search"
        )
        assert (job / "summary.json").is_file()
    commit = json.loads((get / paper.DONE).read_text())["commit"]  # what the job ran at
    assert commit == git_commit(ROOT)
    assert "job 1 of 2" in proc.stderr and "remaining" in proc.stderr
    log = (get / "search.log").read_text()  # progress lines are in the job's own log
    assert "[first_search[method=get]] job 1 of 2: episode 1 of 1" in log and "remaining" in log
    results = (tmp_path / "docs" / "results.md").read_text()
    assert "- Commit: `" in results and "- Machine: " in results
    assert "python -m experiments.paper" in results
    assert "| `first_search` | Table 1 | 2/2 |" in results and f"| `{commit}` | ok |" in results
    assert "path (m) paper" in results and "Paired differences against GET" in results
    bars = tmp_path / "docs" / "results" / "bars_first_search.png"
    assert bars.read_bytes()[:4] == b"\x89PNG"
    assert "Nothing missing" in results

    out_get = (get / "paper_job.out").stat().st_mtime_ns
    fn_episode = (fn / "decisions_0_0.jsonl").stat().st_mtime_ns
    (fn / paper.DONE).unlink()  # as if the job had been stopped after its last episode
    proc = _paper(tmp_path, "--dry-run")
    assert "2 jobs: 1 done, 1 partial" in proc.stdout and "1 jobs to run" in proc.stdout
    proc = _paper(tmp_path, "--no-report")
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "job 1 of 1: first_search [method=frontier_nearest] resumed" in proc.stderr
    assert (get / "paper_job.out").stat().st_mtime_ns == out_get  # the finished job was kept
    done = json.loads((fn / paper.DONE).read_text())
    assert done["resumed"] is True and done["commits"] == [git_commit(ROOT)]
    assert len((fn / paper.SITTINGS).read_text().splitlines()) == 2
    assert (fn / "decisions_0_0.jsonl").stat().st_mtime_ns == fn_episode  # its seed was kept
    assert "1 episodes kept from an earlier sitting" in (fn / "search.log").read_text()
    sittings = [x for x in (fn / "paper_job.out").read_text().splitlines() if x.startswith("$ ")]
    assert len(sittings) == 2  # both sittings' output kept
    assert "run.resume=true" in sittings[1] and "run.resume" not in sittings[0]
    multirun = yaml.safe_load((sweep / "multirun.yaml").read_text())
    assert multirun["hydra"]["sweeper"]["params"]["method"] == "get,frontier_nearest"


def test_a_partial_job_resumes_only_with_the_config_that_wrote_it(tmp_path: Path) -> None:
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    (job,) = [j for j in paper.plan("repeated_search_same", "search", tmp_path)[0]
              if j.label == "method=get,scene=campus"]  # fmt: skip
    assert not paper.resumable(job)  # no folder
    job.folder.mkdir(parents=True)
    (job.folder / "episodes.jsonl").write_text("")
    assert not paper.resumable(job)  # no config that wrote it
    with initialize_config_dir(str(paper.CONFIGS), version_base="1.3"):
        cfg = compose("config", overrides=list(job.overrides))
    (job.folder / ".hydra").mkdir()
    old = job.folder / ".hydra" / "config.yaml"
    cfg = OmegaConf.create(OmegaConf.to_container(cfg))  # as written: plain, untyped
    del cfg.run["move_target"]  # a key added to the schema since, at its default
    OmegaConf.save(cfg, old)
    assert paper.resumable(job)
    cfg.run.resume = True  # an earlier sitting that itself resumed
    OmegaConf.save(cfg, old)
    assert paper.resumable(job)
    cfg.run.time_budget_s = 60.0
    OmegaConf.save(cfg, old)
    assert not paper.resumable(job)
    old.write_text("run: [")
    assert not paper.resumable(job)


def test_a_done_job_written_with_another_config_is_stale(tmp_path: Path) -> None:
    """A done marker with the job's overrides is not enough: a search job whose folder's config
    differs from the job's own today (the experiment's config changed since) is stale, and one
    whose config matches, or that has none, is done; the results page lists the stale one."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from experiments.report import stale_jobs

    (job,) = [j for j in paper.plan("gmm_fading", "search", tmp_path)[0]
              if j.label == "fade_rate=0.3"]  # fmt: skip
    job.folder.mkdir(parents=True)
    (job.folder / paper.DONE).write_text(json.dumps({"overrides": list(job.overrides)}))
    assert job.state() == "done"  # no config written: nothing says otherwise
    with initialize_config_dir(str(paper.CONFIGS), version_base="1.3"):
        cfg = compose("config", overrides=list(job.overrides))
    (job.folder / ".hydra").mkdir()
    cfg = OmegaConf.create(OmegaConf.to_container(cfg))
    OmegaConf.save(cfg, job.folder / ".hydra" / "config.yaml")
    assert job.state() == "done" and paper.written_config_differs(job) == []
    assert stale_jobs(tmp_path / "gmm_fading") == []
    cfg.run.seeds, cfg.run.episodes = [0, 1, 2, 3, 4], 5  # the experiment as it was
    OmegaConf.save(cfg, job.folder / ".hydra" / "config.yaml")
    assert job.state() == "stale" and paper.written_config_differs(job) == ["run"]
    (problem,) = stale_jobs(tmp_path / "gmm_fading")  # the results page lists it
    assert problem.kind == "stale" and problem.path == str(job.folder)
    assert "written with another run config" in problem.message


def test_a_key_deleted_since_reads_as_absent_only_at_its_retired_value(tmp_path: Path) -> None:
    """A written config holding a deleted key (``paper.RETIRED_KEYS``) at the value that behaved
    as today's code reads as today's config; at another value its group differs. A done job
    whose overrides no longer compose (its ``+ablate`` option deleted) is listed as stale."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from experiments.report import stale_jobs

    key, value = next(iter(paper.RETIRED_KEYS.items()))
    group = key.split(".", 1)[0]
    (job,) = [j for j in paper.plan("ablation_additions", "search", tmp_path)[0]
              if j.label == "ablate=none,scene=campus"]  # fmt: skip
    with initialize_config_dir(str(paper.CONFIGS), version_base="1.3"):
        cfg = compose("config", overrides=list(job.overrides))
    cfg = OmegaConf.create(OmegaConf.to_container(cfg))
    OmegaConf.update(cfg, key, value, force_add=True)  # as a sitting before the deletion wrote it
    (job.folder / ".hydra").mkdir(parents=True)
    (job.folder / paper.DONE).write_text(json.dumps({"overrides": list(job.overrides)}))
    OmegaConf.save(cfg, job.folder / ".hydra" / "config.yaml")
    assert paper.written_config_differs(job) == [] and job.state() == "done"
    OmegaConf.update(cfg, key, not value)  # the deleted behaviour switched on
    OmegaConf.save(cfg, job.folder / ".hydra" / "config.yaml")
    assert paper.written_config_differs(job) == [group] and job.state() == "stale"
    written = OmegaConf.load(job.folder / ".hydra" / "config.yaml")
    assert OmegaConf.select(written, key) is (not value)  # the file itself is not rewritten
    gone = tmp_path / "ablation_additions" / "ablate=deleted_toggle,scene=campus"
    (gone / ".hydra").mkdir(parents=True)
    OmegaConf.save(cfg, gone / ".hydra" / "config.yaml")
    (gone / paper.DONE).write_text(
        json.dumps({"overrides": ["+experiment=ablation_additions", "+ablate=deleted_toggle"]})
    )
    problems = {p.path: p for p in stale_jobs(tmp_path / "ablation_additions")}
    assert set(problems) == {str(job.folder), str(gone)}
    assert "no longer has this job" in problems[str(gone)].message
    assert "+ablate=deleted_toggle" in problems[str(gone)].message


def test_progress_of_a_resumed_job_counts_the_kept_episodes() -> None:
    """28 of 40 episodes kept: the next finished one is episode 29 of 40, and the time left is
    the time per episode run here times the 11 still to run."""
    from experiments.progress import Progress

    prog = Progress(40)
    prog.keep(28)
    prog.t0 -= 60.0  # one episode took a minute
    line = prog.line("seed 7", finished=True)
    assert "episode 29 of 40, seed 7" in line
    assert prog.remaining_s() == pytest.approx(60.0 * 11, rel=0.01)


def test_the_page_lists_every_sitting_s_commit(tmp_path: Path) -> None:
    """A job run in one sitting at `a`, and one resumed at `c` after a sitting at `b`."""
    from experiments.report import _run_commits

    for job, done in (("j1", {"commit": "a"}), ("j2", {"commit": "c", "commits": ["b", "c"]})):
        (tmp_path / job).mkdir()
        (tmp_path / job / paper.DONE).write_text(json.dumps(done))
    assert _run_commits(tmp_path) == "`a`, `b`, `c`"
