"""Every configured experiment at its documented size, resumable, then the results page.

    python -m experiments.paper                  # everything (hours to days), then the report
    python -m experiments.paper --dry-run               # what is done, missing or stale
    python -m experiments.paper --only first_search,module_timing
    python -m experiments.paper --jobs 2                # two jobs at a time
    python -m experiments.paper --no-report             # runs only
    python -m experiments.paper --report-only           # the results page from what is there
    python -m experiments.paper --root outputs/small --results outputs/small/results.md \\
        -- run.seeds=[0] scene=campus                   # a small version: extra overrides

The experiments are the files of ``configs/experiment/``; each file's header names its entry
point (``python -m experiments.<module> -m +experiment=<name>``). Its sweep
(``hydra.sweeper.params``) is expanded here the way Hydra's basic sweeper expands it (an extra
override of a swept key replaces that sweep, as on Hydra's command line) and every sweep point
runs as one Hydra job (``python -m experiments.<module> +experiment=<name> <point>``) in a
folder that depends only on the experiment and the point's swept values, not on the date:

    <root>/<experiment>/multirun.yaml                    the sweep (read by experiments.report)
    <root>/<experiment>/<k=v,k=v>/                       one job: its Hydra files and results
    <root>/<experiment>/<k=v,k=v>/.paper_done.json       written when the job finished cleanly
    <root>/<experiment>/<k=v,k=v>/paper_job.out          the job's stdout and stderr
    <root>/<experiment>/<k=v,k=v>/paper_sittings.jsonl   the commit each sitting ran at

A job is *done* when its ``.paper_done.json`` names the same overrides (the marker also records
the commit the job ran at, which the results page lists per experiment); done jobs are kept and
never rerun, so the command can be stopped and started again across sittings. A job folder
without the marker (a job that was stopped or failed) is cleared and run again, except a search
job whose folder's ``.hydra/config.yaml`` reads, with today's schemas, as the job's own config
(:func:`resumable`): it keeps its finished seeds (``run.resume``, see ``get_jax.sim.runner``)
and its marker says ``"resumed": true`` and lists every sitting's commit (``"commits"``). A
done job with other overrides (a small version run into the same root), or a done search job
whose folder's config no longer equals the job's own (an experiment's config changed since), is
*stale*: it is left alone and reported, and ``--redo-stale`` runs it again. Each job's log
(``<job>/<module>.log``) holds its progress lines, "job k of N" and the time remaining; this
command logs the same per job.

Then ``python -m experiments.report --paper <root> --results <results>`` writes the results page
(default ``docs/results.md``); the exit status is non-zero when a job failed or the report found
missing or partial runs (``--allow-missing`` accepts them). Where the page exists, it is passed as
``--keep-from``: an experiment left out by ``--only`` or without runs under the root keeps its
section from the page, which names the page it came from (runs need not outlive a machine; the
committed page does). ``--no-keep`` builds the page from the root alone.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import re
import shlex
import shutil
import subprocess
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import yaml

from experiments.progress import format_duration
from get_jax.io import atomic_write_text

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
DEFAULT_ROOT = Path("outputs/paper")
DONE = ".paper_done.json"
SITTINGS = "paper_sittings.jsonl"  # one line per sitting of a job: its commit, start, resumed
PRIMARY = {"search": "config", "dout_learning": "dout_learning"}
# the paper's tables and figures first, then this project's experiments (alphabetically)
ORDER = ("first_search", "first_search_heldout", "repeated_search_same",
         "repeated_search_changed", "module_timing", "dout_vs_dot",
         "proposer_learning")  # fmt: skip
# Keys deleted from the schemas since earlier sittings wrote their configs, each with the value
# that behaved as today's code does without it (the deleted addition switched off): a written
# config holding that value reads as if the key were absent, any other value makes its group
# differ (:func:`written_config_differs`), so a job run with the deleted behaviour is stale.
RETIRED_KEYS: dict[str, object] = {"method.additions.approach_candidates": False}
log = logging.getLogger("experiments.paper")


@dataclass(frozen=True)
class Job:
    """One sweep point of one experiment."""

    experiment: str
    module: str  # experiments.<module>
    overrides: tuple[str, ...]  # the job's task overrides (+experiment=..., the point, extras)
    swept: tuple[tuple[str, str], ...]  # the point's swept (key, value) pairs
    folder: Path  # <root>/<experiment>/<label>

    @property
    def label(self) -> str:
        return ",".join(f"{_bare(k)}={v}" for k, v in self.swept) or "single"

    def state(self) -> str:
        """``done``, ``stale`` (done with other overrides, or a search job whose folder's
        config differs from the job's own today: :func:`written_config_differs`), ``partial``
        or ``missing``."""
        marker = self.folder / DONE
        if marker.is_file():
            try:
                got = json.loads(marker.read_text()).get("overrides")
            except (OSError, json.JSONDecodeError):
                return "partial"
            if list(got or []) != list(self.overrides):
                return "stale"
            return "stale" if self.module == "search" and written_config_differs(self) else "done"
        return "partial" if self.folder.exists() else "missing"


def _bare(key: str) -> str:
    return key.lstrip("+~").rsplit(".", 1)[-1]


def experiments() -> dict[str, str]:
    """``name -> module`` of every ``configs/experiment/*.yaml`` (from its header's command)."""
    out = {}
    for path in sorted((CONFIGS / "experiment").glob("*.yaml")):
        m = re.search(rf"python -m experiments\.(\w+) -m \+experiment={path.stem}\b",
                      path.read_text())  # fmt: skip
        if m is None:
            raise ValueError(f"{path}: its header does not name `python -m experiments.<module> "
                             f"-m +experiment={path.stem}`")  # fmt: skip
        out[path.stem] = m.group(1)
    rank = {n: i for i, n in enumerate(ORDER)}
    return dict(sorted(out.items(), key=lambda kv: (rank.get(kv[0], len(rank)), kv[0])))


def _sweep_params(name: str, module: str) -> tuple[dict[str, str], int | None]:
    """The experiment's ``hydra.sweeper.params`` (key -> "a,b") and its launcher's n_jobs."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    with initialize_config_dir(str(CONFIGS), version_base="1.3"):
        cfg = compose(PRIMARY[module], overrides=[f"+experiment={name}"], return_hydra_config=True)
    params = OmegaConf.to_container(cfg.hydra.sweeper.params, resolve=False) or {}
    n_jobs = OmegaConf.select(cfg, "hydra.launcher.n_jobs", default=None)
    return {str(k): str(v) for k, v in params.items()}, n_jobs


def plan(name: str, module: str, root: Path, extra: Sequence[str] = ()) -> tuple[list[Job], dict]:
    """The jobs of experiment ``name`` under ``root`` with the ``extra`` overrides, and the
    ``multirun.yaml`` content that describes them to the report."""
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.override_parser.overrides_parser import OverridesParser

    params, _ = _sweep_params(name, module)
    parser = OverridesParser.create()
    fixed: list[str] = []
    for text in extra:
        (ov,) = parser.parse_overrides([text])
        key = ov.key_or_group
        if key.startswith("hydra."):
            continue  # a single job has no launcher; its run dir is the job folder
        match = next((k for k in params if k.lstrip("+") == key.lstrip("+")), None)
        if match is not None:
            params[match] = text.split("=", 1)[1]  # the command line replaces the sweep
        else:
            fixed.append(text)
    task = [f"+experiment={name}", *fixed]
    args = [f"{k}={v}" for k, v in params.items()]
    (batch,) = BasicSweeper.split_arguments(parser.parse_overrides(args), None)
    jobs = []
    for point in batch:
        swept = []
        for text in point:
            (ov,) = parser.parse_overrides([text])
            swept.append((ov.key_or_group if not text.startswith("+") else "+" + ov.key_or_group,
                          ov.get_value_element_as_str()))  # fmt: skip
        swept = [(k, v) for k, v in swept if len(params.get(k, "").split(",")) > 1] or swept
        label = ",".join(f"{_bare(k)}={v}" for k, v in swept) or "single"
        folder = root / name / re.sub(r"[^\w.=,+-]", "_", label)
        jobs.append(Job(name, module, (*task[:1], *point, *task[1:]), tuple(swept), folder))
    multirun = {"hydra": {
        "mode": "MULTIRUN",
        "sweeper": {"_target_": "hydra._internal.core_plugins.basic_sweeper.BasicSweeper",
                    "max_batch_size": None, "params": params},
        "sweep": {"dir": str(root / name), "subdir": "<k=v,k=v> (experiments.paper)"},
        "overrides": {"hydra": ["hydra.mode=MULTIRUN"], "task": task},
    }}  # fmt: skip
    return jobs, multirun


def _drop_retired(cfg) -> set[str]:
    """Delete the :data:`RETIRED_KEYS` from the written config ``cfg`` (an OmegaConf mapping);
    the groups where one held another value than its retired one."""
    from omegaconf import OmegaConf

    differ = set()
    for key, value in RETIRED_KEYS.items():
        parent, _, leaf = key.rpartition(".")
        node = OmegaConf.select(cfg, parent)
        if node is not None and leaf in node:
            if node[leaf] != value:
                differ.add(key.split(".", 1)[0])
            del node[leaf]
    return differ


def written_config_differs(job: Job) -> list[str] | None:
    """The config groups in which the config that wrote ``job``'s folder
    (``.hydra/config.yaml``), read by today's schemas (a key added since holds its default, a
    key deleted since reads as :data:`RETIRED_KEYS` says), differs from the job's own; ``None``
    when there is no such file or it does not read. ``ValueError`` when the job's overrides do
    not compose today (e.g. an ``+ablate`` option deleted since)."""
    old_path = job.folder / ".hydra" / "config.yaml"
    if not old_path.is_file():
        return None
    from hydra import compose, initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf import OmegaConf

    from get_jax.config import ConfigError
    from get_jax.schemas import check

    try:
        with initialize_config_dir(str(CONFIGS), version_base="1.3"):
            new = compose(PRIMARY[job.module], overrides=list(job.overrides))
    except HydraException as e:
        raise ValueError(f"its overrides ({' '.join(job.overrides)}) do not compose today: "
                         f"{' '.join(str(e).split())}") from None  # fmt: skip
    try:
        old = OmegaConf.load(old_path)
        old.run.resume = False  # the earlier sitting may itself have been a resumed one
        retired = _drop_retired(old)
        got, want = check(old), check(new)
    except (ConfigError, ValueError, AttributeError, yaml.YAMLError) as e:
        log.info("%s: its earlier config does not read (%s)", job.folder, e)
        return None
    return sorted(retired | {g for g in set(got) | set(want) if got.get(g) != want.get(g)})


def resumable(job: Job) -> bool:
    """Whether a partial search job can keep its finished seeds (``run.resume``): its folder
    holds episode records and the config that wrote them, and that config equals the job's own
    group by group (:func:`written_config_differs`)."""
    if job.module != "search" or not (job.folder / "episodes.jsonl").is_file():
        return False
    differ = written_config_differs(job)
    if differ is None:
        log.info("%s: no config of its earlier sitting reads; the job reruns", job.folder)
    elif differ:
        log.info("%s: written with other %s; the job reruns", job.folder, ", ".join(differ))
    return differ == []


def _sitting_commits(folder: Path) -> list[str]:
    """The commits of the sittings recorded in ``folder``'s :data:`SITTINGS`, oldest first."""
    out: list[str] = []
    path = folder / SITTINGS
    for line in path.read_text().splitlines() if path.is_file() else []:
        try:
            c = json.loads(line).get("commit")
        except (json.JSONDecodeError, AttributeError):
            continue
        if c and c not in out:
            out.append(c)
    return out


def _run_job(job: Job, k: int, n: int, resume: bool = False) -> tuple[int, float]:
    """Run one job in a subprocess; ``(exit status, wall s)``. Its folder is cleared first, or,
    with ``resume`` (:func:`resumable`), kept for ``run.resume`` to go on from."""
    if job.folder.exists() and not resume:
        shutil.rmtree(job.folder)
    job.folder.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", f"experiments.{job.module}", *job.overrides,
           *(["run.resume=true"] if resume else []), f"hydra.run.dir='{job.folder}'"]  # fmt: skip
    env = dict(os.environ, GET_JOB=f"{k}/{n}", GET_JOB_LABEL=f"{job.experiment}[{job.label}]",
               GET_JOB_GROUP=job.experiment)  # fmt: skip
    env["PYTHONPATH"] = os.pathsep.join(x for x in (str(ROOT), env.get("PYTHONPATH")) if x)
    from experiments.report import git_commit

    sitting = {"commit": git_commit(ROOT), "started": time.strftime("%Y-%m-%d %H:%M:%S"),
               "resumed": resume}  # fmt: skip
    with (job.folder / SITTINGS).open("a") as f:
        f.write(json.dumps(sitting) + "\n")
    t0 = time.monotonic()
    with (job.folder / "paper_job.out").open("a" if resume else "w") as out:  # keep its past
        out.write("$ " + shlex.join(cmd) + "\n")
        out.flush()
        rc = subprocess.run(cmd, cwd=ROOT, env=env, stdout=out, stderr=subprocess.STDOUT,
                            check=False).returncode  # fmt: skip
    wall = time.monotonic() - t0
    if rc == 0:
        done = {"overrides": list(job.overrides), "wall_s": round(wall, 1),
                "finished": time.strftime("%Y-%m-%d %H:%M:%S"),
                "commit": sitting["commit"], "resumed": resume,
                "commits": _sitting_commits(job.folder)}  # fmt: skip
        atomic_write_text(job.folder / DONE, json.dumps(done, indent=2))
    return rc, wall


def run_jobs(jobs: list[Job], parallel: int, resume: frozenset[Path] = frozenset()) -> list[Job]:
    """Run ``jobs`` (``parallel`` at a time; those whose folder is in ``resume`` go on from their
    finished seeds); logs "job k of N", elapsed and remaining time. Returns the jobs that failed."""
    n = len(jobs)
    t0 = time.monotonic()
    finished: list[float] = []
    failed: list[Job] = []

    def one(item: tuple[int, Job]) -> None:
        k, job = item
        again = job.folder in resume
        log.info("job %d of %d: %s [%s] %s", k, n, job.experiment, job.label,
                 "resumed from its finished seeds" if again else "started")  # fmt: skip
        rc, wall = _run_job(job, k, n, again)
        finished.append(wall)
        left = n - len(finished)
        remaining = sum(finished) / len(finished) * left / max(1, parallel)
        status = "done" if rc == 0 else f"FAILED (exit {rc}; see {job.folder / 'paper_job.out'})"
        log.info(
            "job %d of %d: %s [%s] %s in %s; elapsed %s, %d left, about %s remaining",
            k,
            n,
            job.experiment,
            job.label,
            status,
            format_duration(wall),
            format_duration(time.monotonic() - t0),
            left,
            format_duration(remaining),
        )
        if rc != 0:
            failed.append(job)

    with ThreadPoolExecutor(max_workers=max(1, parallel)) as pool:
        list(pool.map(one, enumerate(jobs, 1)))
    return failed


def main(argv: Sequence[str] | None = None) -> int:
    """Command line (module docstring)."""
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("overrides", nargs="*", help="extra Hydra overrides for every job (after --)")
    ap.add_argument("--root", type=Path, default=DEFAULT_ROOT,
                    help=f"where the runs go (default {DEFAULT_ROOT})")  # fmt: skip
    ap.add_argument("--only", help="comma-separated experiments (default: all)")
    ap.add_argument("--dry-run", action="store_true", help="list done / missing jobs; run nothing")
    ap.add_argument("--jobs", type=int, default=1, help="jobs at a time (default 1)")
    ap.add_argument("--redo-stale", action="store_true",
                    help="rerun done jobs whose overrides differ from this plan")  # fmt: skip
    ap.add_argument("--no-report", action="store_true", help="runs only")
    ap.add_argument("--report-only", action="store_true", help="the results page only")
    ap.add_argument("--results", default="docs/results.md", help="the results page")
    ap.add_argument("--allow-missing", action="store_true",
                    help="the report exits 0 with missing or partial runs")  # fmt: skip
    ap.add_argument("--no-keep", action="store_true", help="the page from the runs under ROOT "
                    "alone (default: experiments without runs there keep their sections from "
                    "the existing page)")  # fmt: skip
    args = ap.parse_args(argv)
    if not logging.getLogger().handlers:
        logging.basicConfig(level=logging.INFO, format="[%(asctime)s] %(message)s",
                            datefmt="%H:%M:%S")  # fmt: skip
    known = experiments()
    names = args.only.split(",") if args.only else list(known)
    unknown = [x for x in names if x not in known]
    if unknown:
        ap.error(f"unknown experiments {unknown}; configs/experiment/ has {sorted(known)}")
    todo: list[Job] = []
    stale = 0
    for name in names:
        jobs, multirun = plan(name, known[name], args.root, args.overrides)
        states = [j.state() for j in jobs]
        counts = {s: states.count(s) for s in ("done", "partial", "missing", "stale")}
        print(f"{name}: {len(jobs)} jobs: " + ", ".join(f"{v} {k}" for k, v in counts.items()
                                                       if v))  # fmt: skip
        for j, s in zip(jobs, states, strict=True):
            if args.dry_run and s != "done":
                print(f"  {s:8s} {j.folder}")
            if s in ("missing", "partial") or (s == "stale" and args.redo_stale):
                todo.append(j)
            stale += s == "stale" and not args.redo_stale
        if not args.dry_run and not args.report_only:
            (args.root / name).mkdir(parents=True, exist_ok=True)
            atomic_write_text(args.root / name / "multirun.yaml",
                              yaml.safe_dump(multirun, sort_keys=False))  # fmt: skip
    if stale:
        print(f"{stale} stale jobs (done with other overrides or config) kept; --redo-stale "
              "reruns them")  # fmt: skip
    if args.dry_run:
        print(f"{len(todo)} jobs to run")
        return 0
    failed: list[Job] = []
    if todo and not args.report_only:
        by_exp: dict[str, list[Job]] = {}
        for j in todo:
            by_exp.setdefault(j.experiment, []).append(j)
        order = [j for js in by_exp.values() for j in js]
        # experiments that ask for one job at a time (module_timing) run alone
        serial = {e for e in by_exp if _sweep_params(e, known[e])[1] == 1}
        # decided here, not in the pool's threads: Hydra's compose is not thread-safe
        again = frozenset(j.folder for j in order if j.state() == "partial" and resumable(j))
        failed += run_jobs([j for j in order if j.experiment in serial], 1, again)
        failed += run_jobs([j for j in order if j.experiment not in serial], args.jobs, again)
    rc = 1 if failed else 0
    if not args.no_report:
        from experiments import report

        cmd = "python -m experiments.paper " + shlex.join(sys.argv[1:] if argv is None else argv)
        rargs = ["--paper", str(args.root), "--results", args.results, "--command", cmd.strip(),
                 "--experiments", ",".join(names)]  # fmt: skip
        if not args.no_keep and Path(args.results).is_file():
            rargs += ["--keep-from", args.results]
        rc = max(rc, report.main(rargs + (["--allow-missing"] if args.allow_missing else [])))
    return rc


if __name__ == "__main__":
    raise SystemExit(main())
