"""Report: the paper's tables and figures from run and multirun folders.

    python -m experiments.report outputs/first_search outputs/repeated --out outputs/report
    python -m experiments.report multirun/2026-12-12/10-00-00 --out report --timing-skip 2

Importable as :func:`build_report` ``(paths, out_dir) -> Report``. It walks the given folders
and reads:

- search runs (``experiments/search.py`` / :func:`get_jax.sim.runner.run_from_config`):
  ``episodes.jsonl``, ``summary.json``, ``decisions_<seed>_<k>.jsonl``, with the Hydra
  ``.hydra/config.yaml`` where there is one (``run.seeds`` x ``run.episodes`` = the expected
  episode count);
- Hydra multirun folders (``multirun.yaml`` and job folders with ``.hydra/overrides.yaml``): the
  jobs are grouped by the keys the sweep varies; jobs the sweep asked for but that left no folder
  are reported;
- ``experiments/dout_learning.py`` folders (``summary.json``, ``learning_curve.csv``,
  ``calls_per_task.csv``), also as multirun jobs (the swept proposer profile is kept);
- ``experiments/rescore.py`` outputs (``rescore.json`` format_version 1, ``rescore.csv``).

Outputs in ``out_dir`` (all written atomically, :mod:`get_jax.io`):

- ``report.md``: every table below in Markdown, the plots, and a "Missing / partial" section;
- ``table1_first_search.csv`` (paper Table 1): first-time search (episode index 0), one column
  group per scene and method; path length and time mean / std, success rate, SPL;
- ``table2_repeated_search.csv`` (Table 2): episodes with index >= 1 of repeated runs, split by
  ``run.change_task`` into "same task" and "changed task";
- ``table3_module_timing.csv`` (Table 3): mean wall time per module from the decisions' ``wall_ms``
  (each module over the decisions that timed it; its first ``timing_skip`` values in each run
  folder are left out, as they include compilation; ``model_ms`` is never left out);
- ``ablation.csv`` / ``ablation_heatmap.png``: success and path per setting of the swept
  evaluator weights (λ1 ``w_order``, λ2 ``w_safety``, λ3 ``w_revisit``, λ4 ``w_turn``);
- ``learning.csv``, ``learning_curves.png``, ``calls_per_task.png``: DoUT learning folders;
- ``rescore.csv`` / ``rescore_weights.png``: re-scored decisions: the paper and term-off weight
  rows and the range over all W vectors; the change of the chosen direction against each
  term's relative weight;
- ``bars_first_search.png``: path length and time per method and scene, error bars = std;
- ``problems.csv``: every missing, partial or unreadable input, naming the file.

Every table CSV has a ``status`` column (``ok``, ``partial: ...`` or ``missing: ...``): a cell
without data is a row that says so, never a dropped row. Standard deviations are population
std (``ddof=0``), as in ``runner.summarise``. Runs with the same scene, method and variant (the
swept keys other than method / scene / seeds) are pooled. Table 1 takes the first episode
(index 0) of every run, counting one first-time episode per seed and start once (runs with
``run.episodes == 1`` first): a first-time search of a repeated run is the same search as the
first-search run of that seed.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import os
import re
import sys
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from experiments.page_sections import (
    KEPT_HEADER,
    MISSING_TITLE,
    SECTION_TITLES,
    experiment_of,
    read_page,
    split_sections,
)
from get_jax.dout import advisory as adv
from get_jax.io import atomic_write_bytes, atomic_write_text

__all__ = [
    "METHOD_LABELS",
    "SCENE_LABELS",
    "TIMING_KEYS",
    "TIMING_SKIP",
    "LearningData",
    "Problem",
    "Report",
    "RescoreData",
    "RunData",
    "build_report",
    "load_runs",
    "main",
    "weight_re",
]

# Paper column order (Table 1): FAEL, TARE, EFP, Sem, GET.
METHOD_LABELS = {
    "frontier_tsp": "frontier_tsp (FAEL)",
    "hierarchical_coverage": "hierarchical_coverage (TARE)",
    "frontier_nearest": "frontier_nearest (EFP)",
    "semantic_frontier": "semantic_frontier (Sem)",
    "get": "GET",
}
SCENE_LABELS = {"campus": "Scene 1 (campus)", "buildings": "Scene 2 (buildings)"}
# Table 3 columns: decisions' wall_ms key -> the paper's module name.
TIMING_KEYS = {
    # the one jitted map step per scan (labelling, octomap, roadmap, ESDF together); its stages
    # are timed one by one only with search.map.time_stages (the module_timing experiment)
    "map_step_ms": "map step",
    "label_points_ms": "panorama labelling",
    "segment_stats_ms": "segment statistics",  # per segment: class histogram, d_i, areas
    "model_ms": "model response",
    "trajectory_ms": "trajectory optimisation",
    "octomap_ms": "octomap",
    "roadmap_ms": "roadmap",
    "esdf_ms": "ESDF",
    "astar_ms": "A*",
    "evaluator_ms": "evaluator",
}
# Table 3 leaves out each module's first TIMING_SKIP timings in a run folder (one process): the
# first call of a jitted kernel includes its compilation (measured: only the run's first
# decision is slow; the second seed's first decision is not).
TIMING_SKIP = 2
EPISODE_KEYS = ("success", "path_length_m", "time_s", "spl", "method", "scene", "episode")
NUMERIC_KEYS = ("path_length_m", "time_s", "spl")
# Override keys that say which cell a job belongs to, not a variant of the method.
CELL_KEYS = {"method", "scene", "run.seeds", "run.episodes", "hydra.launcher.n_jobs"}


def weight_order() -> tuple[str, ...]:
    """The registered criteria's config keys in the paper's order: ``w_order`` (λ1),
    ``w_safety`` (λ2), ``w_revisit`` (λ3), ``w_turn`` (λ4), then their parameters."""
    crit = adv.registered()
    return (*adv.weight_keys(crit), *(k for k in adv.config_keys(crit) if not k.startswith("w_")))


def weight_labels() -> dict[str, str]:
    """Readable labels of the weight keys: ``w_order`` -> ``λ1 order``, ...; parameters keep
    their key (``d_safe_m``)."""
    keys = adv.weight_keys(adv.registered())
    out = {k: f"λ{i + 1} {k[2:]}" for i, k in enumerate(keys)}
    return {**out, **{k: k for k in weight_order() if k not in out}}


def paper_weights() -> dict[str, float]:
    """The paper's weights (the criteria table's defaults): ``{"w_order": 2.5, ...}``."""
    crit = adv.registered()
    return dict(zip(adv.weight_keys(crit), map(float, adv.default_weights(crit)), strict=True))


def bare_key(key: str) -> str:
    """An override key without its group path and ``+``: ``evaluator.w_turn`` -> ``w_turn``."""
    return key.lstrip("+~").rsplit(".", 1)[-1]


def _key_rank(key: str) -> tuple[int, str]:
    order = weight_order()
    b = bare_key(key)
    return (order.index(b) if b in order else len(order), key)


def ordered_keys(keys: Iterable[str]) -> list[str]:
    """Swept keys with the weights first, in λ1..λ4 order, the rest alphabetically."""
    return sorted(set(keys), key=_key_rank)


def setting_label(pairs: Iterable[tuple[str, str]] | str) -> str:
    """The swept values of a job, readably: ``λ1 order=2.5, λ4 turn=0, fade_rate=0.3``
    (weights by their λ label, other keys without their group path). Accepts ``k=v,k=v``."""
    if isinstance(pairs, str):
        pairs = [tuple(x.split("=", 1)) for x in _split_variant(pairs)]
    labels = weight_labels()
    items = sorted(pairs, key=lambda kv: _key_rank(kv[0]))
    return ", ".join(f"{labels.get(bare_key(k), bare_key(k))}={v}" for k, v in items)


def _split_variant(variant: str) -> list[str]:
    """``k=v,k=v`` split at the commas that start a new ``key=`` (values may hold commas)."""
    if not variant:
        return []
    return [x for x in re.split(r",(?=[+~\w.\-]+=)", variant) if "=" in x]


def weight_re() -> re.Pattern[str]:
    """Override keys that set an evaluator weight or criterion parameter: any ``evaluator.``
    key, or a bare config key of a registered criterion (``w_order``, ..., ``d_safe_m``)."""
    keys = sorted({k for c in adv.registered() for k in adv.config_keys((c,))})
    return re.compile(r"(^|\.)(evaluator\.|" + "|".join(map(re.escape, keys)) + ")")


@dataclass
class Problem:
    """One missing, partial or unreadable input."""

    path: str  # the file or folder
    kind: str  # "missing" | "partial" | "bad file" | "no data" | "stale"
    message: str  # what is wrong, for a person


@dataclass
class RunData:
    """One search run folder (a single run or one multirun job)."""

    path: Path  # the run folder
    episodes: list[dict[str, Any]] = field(default_factory=list)  # valid episodes.jsonl records
    summary: dict[str, Any] | None = None  # summary.json (None: absent or unreadable)
    config: dict[str, Any] | None = None  # .hydra/config.yaml (unresolved), if any
    overrides: dict[str, str] = field(default_factory=dict)  # .hydra/overrides.yaml key -> value
    swept: dict[str, str] = field(default_factory=dict)  # multirun: the swept keys' values
    sweep: Path | None = None  # the multirun folder this job belongs to
    expected_episodes: int | None = None  # run.seeds x run.episodes where known
    status: str = "ok"  # "ok" or "partial: ..." / "missing: ..."

    @property
    def variant(self) -> str:
        """The swept settings other than method / scene / seeds, as ``k=v,k=v`` ('' if none)."""
        keys = ordered_keys(k for k in self.swept if k not in CELL_KEYS)
        return ",".join(f"{k}={self.swept[k]}" for k in keys)

    @property
    def weights(self) -> dict[str, str]:
        """The swept evaluator weights (ablation sweeps)."""
        pattern = weight_re()
        return {k: v for k, v in self.swept.items() if pattern.search(k)}


@dataclass
class LearningData:
    """One ``experiments/dout_learning.py`` folder."""

    path: Path  # the folder
    summary: dict[str, Any]  # summary.json
    curve: list[dict[str, str]]  # learning_curve.csv rows
    calls: list[dict[str, str]]  # calls_per_task.csv rows
    swept: dict[str, str] = field(default_factory=dict)  # multirun job: the swept keys' values

    @property
    def label(self) -> str:
        """The swept setting (``k=v,...``) or the folder name."""
        return ",".join(f"{k}={v}" for k, v in sorted(self.swept.items())) or self.path.name


@dataclass
class RescoreData:
    """One ``experiments/rescore.py`` output folder. Its weight and metric columns come from
    its own ``rescore.json`` (the criteria table it was re-scored with)."""

    path: Path  # the folder
    meta: dict[str, Any]  # rescore.json
    rows: list[dict[str, str]]  # rescore.csv rows (one per weight vector)

    @property
    def weights(self) -> tuple[str, ...]:
        """The weight columns ``w_<name>``: from ``criteria``, or (files written before it) the
        ``w_*`` keys of ``reference``."""
        names = self.meta.get("criteria")
        if isinstance(names, list) and names:
            return tuple(f"w_{n}" for n in names)
        return tuple(
            str(k) for k in _mapping(self.meta.get("reference")) if str(k).startswith("w_")
        )

    @property
    def metrics(self) -> tuple[str, ...]:
        """The metric columns, in the file's order (its ``metrics`` definitions)."""
        doc = _mapping(self.meta.get("metrics")) or _mapping(self.meta.get("summary"))
        if doc:
            return tuple(str(k) for k in doc)
        ranks = tuple(f"mean_rank_{w[2:]}" for w in self.weights)
        return ("changed_vs_reference", "agree_recorded", "agree_executed", *ranks,
                "reference_choice_rank")  # fmt: skip


@dataclass
class Report:
    """What :func:`build_report` built."""

    out_dir: Path  # where the files are
    runs: list[RunData]  # search runs read
    learning: list[LearningData]  # dout_learning folders read
    rescore: list[RescoreData]  # rescore folders read
    tables: dict[str, list[dict[str, Any]]]  # table name -> rows (as in the CSVs)
    problems: list[Problem]  # missing / partial / unreadable inputs
    files: dict[str, Path]  # output name -> path
    markdown: str  # report.md's text


# ------------------------------------------------------------------------------- reading


def _read_json(path: Path, problems: list[Problem]) -> Any:
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        problems.append(Problem(str(path), "bad file", f"unreadable JSON: {e}"))
        return None


def _read_yaml(path: Path, problems: list[Problem]) -> Any:
    try:
        return yaml.safe_load(path.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as e:
        problems.append(Problem(str(path), "bad file", f"unreadable YAML: {e}"))
        return None


def _read_csv(path: Path, problems: list[Problem]) -> list[dict[str, str]] | None:
    try:
        with path.open(newline="") as f:
            return list(csv.DictReader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        problems.append(Problem(str(path), "bad file", f"unreadable CSV: {e}"))
        return None


def _read_episodes(path: Path, problems: list[Problem]) -> list[dict[str, Any]]:
    """Valid records of an episodes.jsonl; every bad line is reported with its number."""
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as e:
        problems.append(Problem(str(path), "bad file", f"cannot read: {e}"))
        return []
    out = []
    for i, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except json.JSONDecodeError as e:
            problems.append(Problem(f"{path}:{i}", "bad file", f"line {i}: unreadable JSON: {e}"))
            continue
        if not isinstance(rec, dict):
            problems.append(Problem(f"{path}:{i}", "bad file", f"line {i}: not a JSON object"))
            continue
        lacking = [k for k in EPISODE_KEYS if k not in rec]
        if lacking:
            msg = f"line {i}: not an episode record (no {', '.join(lacking)})"
            problems.append(Problem(f"{path}:{i}", "bad file", msg))
            continue
        wrong = [k for k in NUMERIC_KEYS if not _is_number(rec[k])]
        if not isinstance(rec["episode"], int) or isinstance(rec["episode"], bool):
            wrong.insert(0, "episode")
        if wrong:
            msg = f"line {i}: wrong type for {', '.join(wrong)} (numbers expected)"
            problems.append(Problem(f"{path}:{i}", "bad file", msg))
            continue
        out.append(rec)
    return out


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def _parse_overrides(lines: Iterable[str]) -> dict[str, str]:
    """``key -> value`` of Hydra override strings (values normalised by Hydra's parser)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    parser = OverridesParser.create()
    out = {}
    for ov in parser.parse_overrides([str(x) for x in lines]):
        if ov.is_sweep_override():
            out[ov.key_or_group] = ",".join(ov.sweep_string_iterator())
        else:
            out[ov.key_or_group] = ov.get_value_element_as_str()
    return out


def _expected_jobs(multirun: dict[str, Any]) -> list[dict[str, str]] | None:
    """The jobs a basic-sweeper multirun asked for (None where that cannot be worked out)."""
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.override_parser.overrides_parser import OverridesParser

    try:
        hyd = multirun.get("hydra") or {}
        sweeper = hyd.get("sweeper") or {}
        if "basic_sweeper" not in str(sweeper.get("_target_", "basic_sweeper")):
            return None
        args = [f"{k}={v}" for k, v in (sweeper.get("params") or {}).items()]
        args += list((hyd.get("overrides") or {}).get("task") or [])
        parsed = OverridesParser.create().parse_overrides(args)
        (batch,) = BasicSweeper.split_arguments(parsed, None)
        return [_parse_overrides(job) for job in batch]
    except Exception:  # noqa: BLE001 - any sweep syntax we cannot expand: no expectation
        return None


def _expected_episodes(config: dict[str, Any] | None) -> int | None:
    run = (config or {}).get("run") or {}
    if not isinstance(run, dict):
        return None
    try:
        seeds = run.get("seeds") or [0]
        return len(list(seeds)) * int(run.get("episodes", 1))
    except (TypeError, ValueError):
        return None


def _is_learning(folder: Path, names: set[str]) -> bool:
    return "learning_curve.csv" in names or "calls_per_task.csv" in names


def _is_search(folder: Path, names: set[str]) -> bool:
    if "episodes.jsonl" in names:
        return True
    if "summary.json" in names and not _is_learning(folder, names):
        return True
    return False


def _is_crashed_search(folder: Path, names: set[str]) -> bool:
    """A Hydra run folder of the search job (its config has ``method`` and ``run``) that left
    neither episodes.jsonl nor summary.json: reported as a missing run."""
    cfg = folder / ".hydra" / "config.yaml"
    if not cfg.is_file() or "episodes.jsonl" in names or "summary.json" in names:
        return False
    try:
        data = yaml.safe_load(cfg.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return True  # unreadable: _load_run names the file
    return isinstance(data, dict) and "method" in data and "run" in data


def _load_run(folder: Path, problems: list[Problem]) -> RunData:
    run = RunData(path=folder)
    hydra_dir = folder / ".hydra"
    if (hydra_dir / "config.yaml").is_file():
        cfg = _read_yaml(hydra_dir / "config.yaml", problems)
        run.config = cfg if isinstance(cfg, dict) else None
        run.expected_episodes = _expected_episodes(run.config)
    if (hydra_dir / "overrides.yaml").is_file():
        ovs = _read_yaml(hydra_dir / "overrides.yaml", problems)
        try:
            run.overrides = _parse_overrides(ovs or [])
        except Exception as e:  # noqa: BLE001 - Hydra's parser raises several kinds
            problems.append(Problem(str(hydra_dir / "overrides.yaml"), "bad file", str(e)))
    ep_path = folder / "episodes.jsonl"
    if ep_path.is_file():
        run.episodes = _read_episodes(ep_path, problems)
    else:
        run.status = "missing: no episodes.jsonl"
        problems.append(Problem(str(folder), "missing", "no episodes.jsonl (the run left no data)"))
    sm_path = folder / "summary.json"
    if sm_path.is_file():
        sm = _read_json(sm_path, problems)
        if sm is not None and not (isinstance(sm, dict) and "method" in sm and "scene" in sm):
            problems.append(Problem(str(sm_path), "bad file", "not a search summary (no method)"))
            sm = None
        run.summary = sm
    elif ep_path.is_file():
        run.status = "partial: no summary.json (unfinished run)"
        problems.append(Problem(str(folder), "partial", "no summary.json: the run did not finish"))
    n = len(run.episodes)
    if run.expected_episodes is not None and ep_path.is_file() and n < run.expected_episodes:
        run.status = f"partial: {n} of {run.expected_episodes} episodes"
        msg = f"{n} of {run.expected_episodes} episodes (run.seeds x run.episodes)"
        problems.append(Problem(str(folder), "partial", msg))
    elif (
        run.summary is not None
        and _is_number(run.summary.get("episodes"))
        and (n < run.summary["episodes"])
    ):
        run.status = f"partial: {n} of {run.summary['episodes']} episodes readable"
        msg = (
            f"episodes.jsonl has {n} readable records, summary.json says {run.summary['episodes']}"
        )
        problems.append(Problem(str(folder), "partial", msg))
    for rec in run.episodes:
        dec = folder / f"decisions_{rec.get('seed', 0)}_{rec['episode']}.jsonl"
        if not dec.is_file():
            msg = f"no {dec.name} for episode seed {rec.get('seed')} / {rec['episode']}"
            problems.append(Problem(str(folder), "partial", msg + " (Table 3 lacks it)"))
    return run


def _load_learning(folder: Path, problems: list[Problem]) -> LearningData | None:
    sm = (
        _read_json(folder / "summary.json", problems)
        if (folder / "summary.json").is_file()
        else None
    )
    if sm is not None and not (isinstance(sm, dict) and isinstance(sm.get("curves"), dict)):
        msg = "not a dout_learning summary (no 'curves' mapping)"
        problems.append(Problem(str(folder / "summary.json"), "bad file", msg))
        sm = None
    curve = calls = None
    if (folder / "learning_curve.csv").is_file():
        curve = _read_csv(folder / "learning_curve.csv", problems)
        need = {"variant", "decision", "cosine_similarity", "kendall_tau"}
        if curve is not None and curve and not need <= set(curve[0]):
            lacking = ", ".join(sorted(need - set(curve[0])))
            problems.append(
                Problem(str(folder / "learning_curve.csv"), "bad file", f"no {lacking}")
            )
            curve = None
    else:
        problems.append(Problem(str(folder), "partial", "no learning_curve.csv"))
    if (folder / "calls_per_task.csv").is_file():
        calls = _read_csv(folder / "calls_per_task.csv", problems)
        if calls is not None and calls and "task" not in calls[0]:
            problems.append(Problem(str(folder / "calls_per_task.csv"), "bad file", "no task"))
            calls = None
    else:
        problems.append(Problem(str(folder), "partial", "no calls_per_task.csv"))
    if not (folder / "summary.json").is_file():
        problems.append(Problem(str(folder), "partial", "no summary.json: the run did not finish"))
    if sm is None and curve is None and calls is None:
        return None
    return LearningData(folder, sm or {}, curve or [], calls or [])


def _load_rescore(folder: Path, problems: list[Problem]) -> RescoreData | None:
    meta = _read_json(folder / "rescore.json", problems)
    if meta is None:
        return None
    if not isinstance(meta, dict) or meta.get("format_version") != 1:
        got = meta.get("format_version") if isinstance(meta, dict) else type(meta).__name__
        msg = f"not a rescore.json of format_version 1 (got {got!r})"
        problems.append(Problem(str(folder / "rescore.json"), "bad file", msg))
        return None
    rows: list[dict[str, str]] = []
    needs = ("kind", *RescoreData(folder, meta, []).weights, "changed_vs_reference")
    if (folder / "rescore.csv").is_file():
        rows = _read_csv(folder / "rescore.csv", problems) or []
        if rows and not set(needs) <= set(rows[0]):
            lacking = ", ".join(k for k in needs if k not in rows[0])
            problems.append(Problem(str(folder / "rescore.csv"), "bad file", f"no {lacking}"))
            rows = []
    else:
        problems.append(Problem(str(folder), "partial", "no rescore.csv (only the named rows)"))
    n = meta.get("num_weights")
    if rows and isinstance(n, int) and len(rows) != n:
        msg = f"rescore.csv has {len(rows)} rows, rescore.json says {n} weight vectors"
        problems.append(Problem(str(folder), "partial", msg))
    return RescoreData(folder, meta, rows)


def _walk(root: Path) -> Iterable[tuple[Path, set[str], set[str]]]:
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = sorted(
            d for d in dirnames if not d.startswith(".") and d not in ("wandb", "__pycache__")
        )
        yield Path(dirpath), set(filenames), set(dirnames)


def load_runs(
    paths: Sequence[str | os.PathLike[str]],
) -> tuple[list[RunData], list[LearningData], list[RescoreData], list[Problem]]:
    """Find and read every search run, multirun job, DoUT learning and rescore folder under
    ``paths``: ``(runs, learning, rescore, problems)``."""
    problems: list[Problem] = []
    runs: list[RunData] = []
    learning: list[LearningData] = []
    rescore: list[RescoreData] = []
    seen: set[Path] = set()
    for p in paths:
        root = Path(p)
        if not root.is_dir():
            problems.append(Problem(str(root), "missing", "not a folder"))
            continue
        found = 0
        for folder, files, _ in _walk(root):
            folder = folder.resolve()
            if folder in seen:
                continue
            if "rescore.json" in files:
                seen.add(folder)
                rs = _load_rescore(folder, problems)
                if rs is not None:
                    rescore.append(rs)
                found += 1
            elif "multirun.yaml" in files:
                seen.add(folder)
                found += _load_multirun(folder, runs, learning, problems, seen)
            elif _is_learning(folder, files):
                seen.add(folder)
                data = _load_learning(folder, problems)
                if data is not None:
                    learning.append(data)
                    found += 1
            elif _is_search(folder, files) or _is_crashed_search(folder, files):
                seen.add(folder)
                runs.append(_load_run(folder, problems))
                found += 1
        if not found:
            msg = "no run, multirun, learning or rescore folder"
            problems.append(Problem(str(root), "no data", msg))
    return runs, learning, rescore, problems


def _load_multirun(
    sweep: Path,
    runs: list[RunData],
    learning: list[LearningData],
    problems: list[Problem],
    seen: set[Path],
) -> int:
    """Read a multirun folder's jobs (search or learning); a job the sweep asked for without a
    folder is reported (and, for search sweeps, kept as an empty "missing" run)."""
    mr = _read_yaml(sweep / "multirun.yaml", problems)
    expected = _expected_jobs(mr) if isinstance(mr, dict) else None
    jobs: list[RunData] = []
    learn_jobs: list[tuple[LearningData, dict[str, str]]] = []
    for folder, files, _dirs in _walk(sweep):
        if folder == sweep or not (folder / ".hydra" / "overrides.yaml").is_file():
            continue
        seen.add(folder.resolve())
        if _is_learning(folder, files):
            data = _load_learning(folder, problems)
            if data is not None:
                ovs = _read_yaml(folder / ".hydra" / "overrides.yaml", problems) or []
                try:
                    learn_jobs.append((data, _parse_overrides(ovs)))
                except Exception:  # noqa: BLE001 - unparsable overrides: no setting shown
                    learn_jobs.append((data, {}))
            continue
        jobs.append(_load_run(folder, problems))
    all_keys = [j.overrides for j in jobs] + [o for _, o in learn_jobs]
    src = expected if expected is not None else all_keys
    swept = sorted({k for e in src for k in e if len({x.get(k) for x in src}) > 1})
    for j in jobs:
        j.sweep = sweep
        j.swept = {k: j.overrides.get(k, "") for k in swept}
    for data, o in learn_jobs:
        data.swept = {k: o.get(k, "") for k in swept}
        learning.append(data)
    if expected is not None:
        have = [{k: o.get(k) for k in swept} for o in all_keys]
        for e in expected:
            want = {k: e.get(k) for k in swept}
            if want in have:
                continue
            desc = ", ".join(f"{k}={v}" for k, v in want.items())
            problems.append(Problem(str(sweep), "missing", f"job {desc}: no job folder"))
            if learn_jobs and not jobs:
                continue
            ghost = RunData(path=sweep / "<missing job>", overrides=e, sweep=sweep)
            ghost.swept = want
            ghost.status = "missing: no job folder"
            jobs.append(ghost)
    runs.extend(jobs)
    return max(1, len(jobs) + len(learn_jobs))


# ------------------------------------------------------------------------------- tables


def _stats(xs: Iterable[Any]) -> tuple[float | None, float | None, int]:
    a = np.asarray([float(x) for x in xs if x is not None and math.isfinite(float(x))], float)
    if a.size == 0:
        return None, None, 0
    return float(a.mean()), float(a.std()), int(a.size)


def _method_of(run: RunData) -> str | None:
    for src in (run.summary or {}, run.overrides, *(run.episodes[:1])):
        if src.get("method"):
            return str(src["method"])
    if run.config and isinstance(run.config.get("method"), dict):
        return run.config["method"].get("name")
    return None


def _scene_of(run: RunData) -> str | None:
    for src in (run.summary or {}, run.overrides, *(run.episodes[:1])):
        if src.get("scene"):
            return str(src["scene"])
    if run.config and isinstance(run.config.get("scene"), dict):
        return run.config["scene"].get("scene")
    return None


def _method_order(methods: Iterable[str]) -> list[str]:
    order = list(METHOD_LABELS)
    return sorted(set(methods), key=lambda m: (order.index(m) if m in order else len(order), m))


def _scene_order(scenes: Iterable[str]) -> list[str]:
    order = list(SCENE_LABELS)
    return sorted(set(scenes), key=lambda s: (order.index(s) if s in order else len(order), s))


def _label(method: str, variant: str) -> str:
    base = METHOD_LABELS.get(method, method)
    return f"{base} [{setting_label(variant)}]" if variant else base


def _cells(runs: list[RunData]) -> dict[tuple[str, str, str], list[RunData]]:
    """(scene, method, variant) -> runs. Within one sweep (a multirun folder; the single runs
    together) every seen scene x seen (method, variant) is a cell, so a hole in it is a row
    without data; a sweep over one scene has no cells in the scenes of another."""
    by: dict[tuple[str, str, str], list[RunData]] = {}
    mv: dict[Path | None, set[tuple[str, str]]] = {}
    scenes: dict[Path | None, set[str]] = {}
    for r in runs:
        s, m = _scene_of(r), _method_of(r)
        if s is None or m is None:
            continue
        by.setdefault((s, m, r.variant), []).append(r)
        mv.setdefault(r.sweep, set()).add((m, r.variant))
        scenes.setdefault(r.sweep, set()).add(s)
    keys = {(s, m, v) for k in mv for s in scenes[k] for m, v in mv[k]}
    s_rank = {s: i for i, s in enumerate(_scene_order(s for s, _, _ in keys))}
    m_rank = {m: i for i, m in enumerate(_method_order(m for _, m, _ in keys))}
    ordered = sorted(keys, key=lambda k: (s_rank[k[0]], m_rank[k[1]], k[2]))
    return {k: by.get(k, []) for k in ordered}


def _cell_status(runs: list[RunData], n: int, what: str) -> str:
    notes = sorted({r.status.split(": ", 1)[-1] for r in runs if r.status != "ok"})
    if n == 0:
        return f"missing: no {what}" + (f" ({'; '.join(notes)})" if notes else "")
    if notes:
        return "partial: " + "; ".join(notes)
    return "ok"


def table_first_search(runs: list[RunData]) -> list[dict[str, Any]]:
    """Paper Table 1: one row per (scene, method, variant) over first-time (index 0) episodes."""
    rows = []
    for (scene, method, variant), rs in _cells(runs).items():
        eps, keys, dup = [], set(), 0
        for r in sorted(rs, key=_is_repeated):  # first-search runs first
            for e in r.episodes:
                if int(e["episode"]) != 0:
                    continue
                start = tuple(round(float(x), 3) for x in e.get("start_pose") or ())
                key = (e.get("seed"), e.get("task"), start)
                if key in keys:
                    dup += 1
                    continue
                keys.add(key)
                eps.append(e)
        pm, ps, _ = _stats(e["path_length_m"] for e in eps)
        tm, ts, _ = _stats(e["time_s"] for e in eps)
        expected = [r.expected_episodes for r in rs]
        rows.append(
            {
                "scene": scene,
                "method": method,
                "variant": variant,
                "episodes": len(eps),
                "path_length_avg_m": pm,
                "path_length_std_m": ps,
                "time_avg_s": tm,
                "time_std_s": ts,
                "success_rate": float(np.mean([bool(e["success"]) for e in eps])) if eps else None,
                "spl": _stats(e["spl"] for e in eps)[0],
                "runs": len([r for r in rs if not r.status.startswith("missing: no job")]),
                "expected_runs_episodes": sum(x for x in expected if x) if all(expected) else None,
                "duplicates_left_out": dup,
                "status": _cell_status(rs, len(eps), "first-time episodes"),
            }
        )
    return rows


def _moves_target(run: RunData) -> bool:
    """A run whose target moves between episodes (``run.move_target``, from its config, else
    from its records)."""
    cfg_run = (run.config or {}).get("run") or {}
    if "move_target" in cfg_run:
        return bool(cfg_run["move_target"])
    return any(e.get("move_target", False) for e in run.episodes)


def _is_repeated(run: RunData) -> bool:
    """A run with ``run.episodes > 1`` (from its config, else from its records)."""
    cfg_run = (run.config or {}).get("run") or {}
    try:
        if int(cfg_run.get("episodes", 1)) > 1:
            return True
    except (TypeError, ValueError):
        pass
    if "run.episodes" in run.overrides:
        try:
            return int(run.overrides["run.episodes"]) > 1
        except ValueError:
            pass
    return any(int(e["episode"]) >= 1 for e in run.episodes)


def table_repeated_search(
    runs: list[RunData], parts: Sequence[str] = ("same", "changed")
) -> list[dict[str, Any]]:
    """Paper Table 2: episodes with index >= 1, split by ``change_task`` (``parts``: same /
    changed; a cell's status speaks of those parts only). Episodes of a moved target
    (``move_target``: the fading experiment) are neither, so its runs have no rows."""
    rows = []
    repeated = [r for r in runs if _is_repeated(r) and not _moves_target(r)]
    for (scene, method, variant), rs in _cells(repeated).items():
        row: dict[str, Any] = {"scene": scene, "method": method, "variant": variant}
        notes = []
        for part in parts:
            changed = part == "changed"
            eps = [
                e
                for r in rs
                for e in r.episodes
                if int(e["episode"]) >= 1
                and bool(e.get("change_task", False)) == changed
                and not e.get("move_target", False)
            ]
            pm, ps, _ = _stats(e["path_length_m"] for e in eps)
            tm, ts, _ = _stats(e["time_s"] for e in eps)
            row.update(
                {
                    f"{part}_episodes": len(eps),
                    f"{part}_path_length_avg_m": pm,
                    f"{part}_path_length_std_m": ps,
                    f"{part}_time_avg_s": tm,
                    f"{part}_time_std_s": ts,
                    f"{part}_success_rate": float(np.mean([bool(e["success"]) for e in eps]))
                    if eps
                    else None,
                }
            )
            if not eps:
                notes.append(f"no {part}-task repeated episodes")
        st = _cell_status(rs, 1, "")
        if notes:
            st = (
                ("missing: " if len(notes) == len(parts) else "partial: ")
                + "; ".join(notes)
                + ("" if st == "ok" else f"; {st.split(': ', 1)[-1]}")
            )
        row["status"] = st
        rows.append(row)
    return rows


def _decision_rows(
    run: RunData, rec: dict[str, Any], problems: list[Problem] | None = None
) -> list[dict[str, Any]] | None:
    """The records of an episode's decisions file; None (reported, unless absent: _load_run
    reports that) where it cannot be read."""
    path = run.path / f"decisions_{rec.get('seed', 0)}_{rec['episode']}.jsonl"
    if not path.is_file():
        return None
    out = []
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        if problems is not None:
            problems.append(Problem(str(path), "bad file", f"cannot read: {e}"))
        return None
    for i, line in enumerate(text.splitlines(), 1):
        if line.strip():
            try:
                d = json.loads(line)
            except json.JSONDecodeError as e:
                if problems is not None:
                    msg = f"line {i}: unreadable JSON: {e} (Table 3 leaves the file out)"
                    problems.append(Problem(f"{path}:{i}", "bad file", msg))
                return None
            if isinstance(d, dict):
                out.append(d)
    return out


def table_module_timing(
    runs: list[RunData], timing_skip: int = TIMING_SKIP, problems: list[Problem] | None = None
) -> list[dict[str, Any]]:
    """Paper Table 3: mean ``wall_ms`` per module per (scene, method, variant).

    A module's mean is over the decisions that timed it (``model_ms`` / ``evaluator_ms``: the
    decisions that ran DoUT). The first ``timing_skip`` values of each module in each run folder
    (one process: they include compilation) are left out, except ``model_ms`` (the proposer's
    host-side latency, never compiled)."""
    rows = []
    for (scene, method, variant), rs in _cells(runs).items():
        vals: dict[str, list[float]] = {k: [] for k in TIMING_KEYS}
        first: dict[str, list[float]] = {k: [] for k in TIMING_KEYS}  # the skipped timings
        n_dec, lacking = 0, 0
        for r in rs:
            seen = dict.fromkeys(TIMING_KEYS, 0)
            for rec in r.episodes:
                decs = _decision_rows(r, rec, problems)
                if decs is None:
                    lacking += 1
                    continue
                for d in decs:
                    w = d.get("wall_ms")
                    if not isinstance(w, dict):
                        continue
                    n_dec += 1
                    for k in TIMING_KEYS:
                        if not isinstance(w.get(k), int | float):
                            continue
                        seen[k] += 1
                        if k == "model_ms" or seen[k] > timing_skip:
                            vals[k].append(float(w[k]))
                        else:
                            first[k].append(float(w[k]))
        row: dict[str, Any] = {"scene": scene, "method": method, "variant": variant}
        with_compile = [k for k in TIMING_KEYS if not vals[k] and first[k]]
        for k in TIMING_KEYS:
            row[k] = _stats(vals[k] or first[k])[0]
        row["decisions"] = n_dec
        row["model_decisions"] = len(vals["model_ms"])
        st = _cell_status(rs, n_dec, "decisions with wall_ms")
        if lacking and n_dec:
            st = f"partial: {lacking} episodes without a readable decisions file"
        if with_compile and n_dec:
            note = (f"{', '.join(TIMING_KEYS[k] for k in with_compile)}: at most {timing_skip} "
                    "timings per run, compilation included")  # fmt: skip
            st = f"partial: {note}" if st == "ok" else f"{st}; {note}"
        row["status"] = st
        rows.append(row)
    return rows


def table_ablation(runs: list[RunData]) -> list[dict[str, Any]]:
    """Success and path per setting of the swept evaluator weights (multiruns over weights)."""
    groups: dict[tuple[str, str, str, tuple[tuple[str, str], ...]], list[RunData]] = {}
    for r in runs:
        if not r.weights:
            continue
        key = (
            str(r.sweep),
            _scene_of(r) or "?",
            _method_of(r) or "?",
            tuple((k, r.weights[k]) for k in ordered_keys(r.weights)),
        )
        groups.setdefault(key, []).append(r)
    rows = []
    paper = paper_weights()
    for (sweep, scene, method, weights), rs in sorted(
        groups.items(), key=lambda kv: (kv[0][:3], [_weight_value(v) for _, v in kv[0][3]])
    ):
        eps = [e for r in rs for e in r.episodes]
        pm, ps, _ = _stats(e["path_length_m"] for e in eps)
        tm, ts, _ = _stats(e["time_s"] for e in eps)
        rows.append(
            {
                "sweep": sweep,
                "scene": scene,
                "method": method,
                "setting": ",".join(f"{k}={v}" for k, v in weights),
                "label": setting_label(weights),
                "paper_weights": all(
                    bare_key(k) not in paper or _weight_value(v) == paper[bare_key(k)]
                    for k, v in weights
                ),
                **{k: v for k, v in weights},
                "episodes": len(eps),
                "success_rate": float(np.mean([bool(e["success"]) for e in eps])) if eps else None,
                "path_length_avg_m": pm,
                "path_length_std_m": ps,
                "time_avg_s": tm,
                "time_std_s": ts,
                "spl": _stats(e["spl"] for e in eps)[0],
                "status": _cell_status(rs, len(eps), "episodes"),
            }
        )
    return rows


def table_term_changes(runs: list[RunData], problems: list[Problem]) -> list[dict[str, Any]]:
    """How often switching each Evaluator term off changes GET's chosen direction, per scene:
    the DoUT decisions recorded by the complete GET runs among ``runs``, re-scored under the
    paper's weights and each term off (``experiments.rescore``: the same criteria, no new
    episodes). A scene whose runs cannot be re-scored (no sequences, several recorded weight
    vectors) becomes a problem and no row."""
    from experiments import rescore as rs

    by_scene: dict[str, list[Path]] = {}
    for r in runs:
        if _method_of(r) == "get" and r.status == "ok":
            by_scene.setdefault(_scene_of(r) or "?", []).append(r.path)
    rows = []
    for scene in _scene_order(by_scene):
        paths = by_scene[scene]
        try:
            decisions = rs.load_decisions(paths)
            recorded = [g for g in rs.recorded_weight_groups(decisions)
                        if g["recorded_weights"] is not None]  # fmt: skip
            if len(recorded) > 1:
                raise ValueError(f"recorded under {len(recorded)} weight vectors")
            weights, kinds = rs.weight_vectors(1 + len(rs.CRITERIA))  # paper + each term off
            result = rs.rescore(decisions, weights, kinds)
        except (ValueError, FileNotFoundError) as e:
            problems.append(Problem(str(paths[0]), "bad file", f"re-scoring {scene}: {e}"))
            continue
        named = {k: dict(zip(result.metric_names, result.metrics[i], strict=True))
                 for i, k in enumerate(kinds)}  # fmt: skip
        changed = {k: float(named[k]["changed_vs_reference"]) for k in kinds[1:]}
        agree = float(named["paper"]["agree_recorded"])
        rows.append({"scene": scene, "decisions": decisions.num_decisions,
                     "agree_recorded": agree, **changed})  # fmt: skip
    return rows


PAPER_MODES = ("dout", "experienced", "coverage")  # GET's goal sources the paper describes


def _paper_mode_cycles(counts: Mapping[str, int]) -> int:
    """The cycles among ``counts`` (goal source -> cycles) whose goal is one of PAPER_MODES."""
    return sum(v for k, v in counts.items() if k.split(":")[0] in PAPER_MODES)


def table_goal_shares(runs: list[RunData], problems: list[Problem]) -> list[dict[str, Any]]:
    """Where GET's goals came from before the target was identified, per scene: the decision
    cycles of the first-time episodes of the complete GET runs among ``runs``, counted by
    :func:`experiments.stats.goal_shares` (``dout``, ``experienced``, ``coverage:<trigger>``, or
    the shared ``recovery``). ``paper_modes`` is
    the share of the paper's three modes (issue 19: at least 90 %), pooled over the cycles,
    and ``min_episode_paper_modes`` its lowest value in one episode. Episodes without a
    readable decisions file are problems."""
    from collections import Counter

    from experiments.stats import goal_shares

    by_scene: dict[str, list[tuple[Counter, int]]] = {}
    for r in runs:
        if _method_of(r) != "get" or r.status != "ok":
            continue
        for e in r.episodes:
            if int(e["episode"]) != 0:
                continue
            recs = _decision_rows(r, e, problems)
            if recs is None:
                problems.append(Problem(str(r.path), "missing", f"goal sources: no decisions "
                                        f"of seed {e.get('seed')}"))  # fmt: skip
                continue
            by_scene.setdefault(_scene_of(r) or "?", []).append(goal_shares(recs))
    rows = []
    for scene in _scene_order(by_scene):
        eps = by_scene[scene]
        total: Counter = sum((c for c, _ in eps), Counter())
        n = sum(total.values())
        paper = _paper_mode_cycles(total)
        per_ep = [_paper_mode_cycles(c) / m for c, m in eps if m]
        rows.append({"scene": scene, "episodes": len(eps), "cycles": n,
                     "paper_modes": paper / n if n else None,
                     "min_episode_paper_modes": min(per_ep) if per_ep else None,
                     "shares": {k: v / n for k, v in total.most_common()}})  # fmt: skip
    return rows


def _md_goal_shares(rows: list[dict[str, Any]]) -> str:
    if not rows:
        return "_No complete GET runs with decision records._"
    sources = list(dict.fromkeys(k for r in rows for k in r["shares"]))
    body = [[SCENE_LABELS.get(r["scene"], r["scene"]), r["episodes"], r["cycles"],
             _fmt(r["paper_modes"], 3), _fmt(r["min_episode_paper_modes"], 3),
             *(_fmt(r["shares"].get(k, 0.0), 3) for k in sources)] for r in rows]  # fmt: skip
    return _md_table(["Scene", "episodes", "cycles", "paper's modes", "lowest episode",
                      *sources], body)  # fmt: skip


def _weight_value(v: str) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _mapping(x: Any) -> dict[str, Any]:
    return x if isinstance(x, dict) else {}


def table_learning(learning: list[LearningData]) -> list[dict[str, Any]]:
    """DoUT learning folders: early / late similarity, calls and tasks to convergence."""
    rows = []
    for ld in learning:
        curves = _mapping(ld.summary.get("curves"))
        conv = _mapping(ld.summary.get("tasks_to_convergence"))
        calls = _mapping(ld.summary.get("calls_per_decision_last_fifth"))
        variants = sorted(set(curves) | {r["variant"] for r in ld.curve})
        for v in variants:
            c = _mapping(curves.get(v))
            rows.append(
                {
                    "folder": str(ld.path),
                    "setting": ld.label,
                    "proposer": _mapping(ld.summary.get("proposer")).get("name"),
                    "variant": v,
                    "cosine_first_fifth": c.get("cosine_first_fifth"),
                    "cosine_last_fifth": c.get("cosine_last_fifth"),
                    "tau_first_fifth": c.get("tau_first_fifth"),
                    "tau_last_fifth": c.get("tau_last_fifth"),
                    "calls_last_fifth": calls.get(f"dout_{v}"),
                    "tasks_to_convergence": conv.get(f"dout_{v}"),
                    "dot_calls_last_fifth": calls.get("dot"),
                    "dot_tasks_to_convergence": conv.get("dot"),
                    "status": "ok" if c else "partial: no summary.json curves",
                }
            )
    return rows


def _rescore_weights(rescore: Iterable[RescoreData]) -> list[str]:
    """The weight columns of all the rescore folders, in order of first appearance."""
    return list(dict.fromkeys(k for rd in rescore for k in rd.weights))


def table_rescore(rescore: list[RescoreData]) -> list[dict[str, Any]]:
    """Re-scored decisions: the paper and term-off rows of each rescore folder, then the
    min / mean / max of every metric over all its weight vectors."""
    rows = []
    for rd in rescore:
        base = {"folder": str(rd.path), "decisions": rd.meta.get("num_decisions"),
                "weights": rd.meta.get("num_weights")}  # fmt: skip
        named_rows = [n for n in rd.meta.get("named") or [] if isinstance(n, dict)]
        for named in named_rows:
            row = {**base, "kind": named.get("kind")}
            row.update({k: named.get(k) for k in (*rd.weights, *rd.metrics)})
            rows.append({**row, "status": "ok"})
        summ = _mapping(rd.meta.get("summary"))
        for stat in ("min", "mean", "max"):
            row = {**base, "kind": f"{stat} over all weights", **dict.fromkeys(rd.weights)}
            row.update({k: _mapping(summ.get(k)).get(stat) for k in rd.metrics})
            rows.append({**row, "status": "ok" if summ else "partial: no summary"})
        if not named_rows and not summ:
            rows.append({**base, "kind": None, "status": "missing: no named rows or summary"})
    return rows


# ------------------------------------------------------------------------------- comparisons


def _pick(rule: str) -> Any:
    """Episodes a comparison uses: ``first`` (index 0), ``repeated`` (index >= 1), ``moved``
    (those that search for a moved target, ``target_moved``: the fading experiment), ``all``."""
    if rule == "first":
        return lambda e: int(e["episode"]) == 0
    if rule == "repeated":
        return lambda e: int(e["episode"]) >= 1
    if rule == "moved":
        return lambda e: bool(e.get("target_moved", False))
    return lambda e: True


def _cell_episodes(rs: list[RunData], keep: Any) -> dict[tuple[Any, int], dict[str, Any]]:
    """(seed, episode index) -> episode record of a cell's runs (the first one seen kept)."""
    out: dict[tuple[Any, int], dict[str, Any]] = {}
    for r in rs:
        for e in r.episodes:
            if keep(e):
                out.setdefault((e.get("seed"), int(e["episode"])), e)
    return out


def success_text(k: int, n: int) -> str:
    """``k/n [lo, hi]``: a success count with its 95 % Wilson interval."""
    from experiments.stats import wilson_interval

    if n == 0:
        return "–"
    lo, hi = wilson_interval(k, n)
    return f"{k}/{n} [{lo:.2f}, {hi:.2f}]"


@dataclass(frozen=True)
class _Against:
    """One cell set against its scene's reference cell (:func:`_against_reference`)."""

    cell: tuple[str, str, str]  # (scene, method, variant)
    reference: tuple[str, str] | None  # the reference's (method, variant); None: the scene has none
    runs: list[RunData]
    ref_runs: list[RunData]
    eps: dict[tuple[Any, int], dict[str, Any]]  # the cell's kept episodes by (seed, index)
    ref_eps: dict[tuple[Any, int], dict[str, Any]]
    pairs: list[tuple[Any, int]]  # the (seed, index) both have, sorted


def _against_reference(runs: list[RunData], is_reference: Any, keep: Any) -> Iterator[_Against]:
    """Every (scene, method, variant) cell other than its scene's reference cell (the first for
    which ``is_reference(method, variant)`` holds), with both sides' episodes that ``keep``
    accepts and the (seed, episode index) pairs they share: the same world, start and target."""
    cells = _cells(runs)
    for scene in dict.fromkeys(s for s, _, _ in cells):
        ref = next(((m, v) for s, m, v in cells if s == scene and is_reference(m, v)), None)
        ref_runs = cells[(scene, *ref)] if ref else []
        ref_eps = _cell_episodes(ref_runs, keep)
        for (s, m, v), rs in cells.items():
            if s != scene or (m, v) == ref:
                continue
            eps = _cell_episodes(rs, keep)
            pairs = sorted(set(eps) & set(ref_eps), key=str)
            yield _Against((s, m, v), ref, rs, ref_runs, eps, ref_eps, pairs)


def paired_comparisons(
    runs: list[RunData], is_reference: Any, episodes: str = "first", n_resamples: int = 10_000
) -> list[dict[str, Any]]:
    """Every (scene, method, variant) cell against the reference cell of its scene (the one for
    which ``is_reference(method, variant)`` holds), over the episodes both have on the same
    (seed, episode index): the same world, start and target. Per cell: success with its Wilson
    interval (all its episodes), and the paired mean differences ``cell - reference`` of path
    length, time and success (0/1) with their bootstrap intervals
    (:func:`experiments.stats.paired_difference`, 95 %, BCa, fixed seed)."""
    from experiments.stats import paired_difference

    rows = []
    for c in _against_reference(runs, is_reference, _pick(episodes)):
        (scene, m, v), ref, eps, ref_eps, pairs = c.cell, c.reference, c.eps, c.ref_eps, c.pairs
        k = sum(bool(e["success"]) for e in eps.values())
        row: dict[str, Any] = {
            "scene": scene, "method": m, "variant": v, "label": _label(m, v),
            "reference": _label(*ref) if ref else None,
            "episodes": len(eps), "successes": k, "success": success_text(k, len(eps)),
        }  # fmt: skip
        row["pairs"] = len(pairs)
        for key, name in (("path_length_m", "path"), ("time_s", "time"),
                          ("success", "success")):  # fmt: skip
            a = [float(eps[x][key]) for x in pairs]
            b = [float(ref_eps[x][key]) for x in pairs]
            d = paired_difference(a, b, n_resamples=n_resamples) if pairs else None
            ci = d is not None and d.n >= 2  # one pair: a difference, no interval
            row[f"{name}_diff"] = None if d is None else d.mean
            row[f"{name}_low"] = d.low if ci else None
            row[f"{name}_high"] = d.high if ci else None
            row[f"{name}_excludes_zero"] = d.excludes_zero if ci else None
        if not ref:
            row["status"] = "missing: no reference cell in this scene"
        elif not pairs:
            row["status"] = "missing: no episodes on the reference's seeds"
        else:
            row["status"] = _cell_status(c.runs + c.ref_runs, len(pairs), "pairs")
        rows.append(row)
    return rows


def _interval(row: dict[str, Any], name: str, digits: int = 1) -> str:
    if row.get(f"{name}_diff") is None:
        return "–"
    f = f"{{:+.{digits}f}}"
    if row.get(f"{name}_low") is None:
        return f"{f.format(row[f'{name}_diff'])} (1 pair: no interval)"
    star = " *" if row.get(f"{name}_excludes_zero") else ""
    return (f"{f.format(row[f'{name}_diff'])} [{f.format(row[f'{name}_low'])}, "
            f"{f.format(row[f'{name}_high'])}]{star}")  # fmt: skip


def md_comparisons(rows: list[dict[str, Any]], what: str = "") -> str:
    """A paired-difference table (``cell - reference``; * = the 95 % interval excludes 0)."""
    if not rows:
        return "_No cells to compare._"
    header = ["Scene", what or "Cell", "vs", "success [Wilson 95 %]", "pairs",
              "Δ path (m) [95 %]", "Δ time (s) [95 %]", "Δ success [95 %]", "Status"]  # fmt: skip
    body = [[SCENE_LABELS.get(r["scene"], r["scene"]), r["label"], r["reference"], r["success"],
             r["pairs"], _interval(r, "path"), _interval(r, "time"), _interval(r, "success", 2),
             r["status"]] for r in rows]  # fmt: skip
    return _md_table(header, body)


def table_ladder(runs: list[RunData], problems: list[Problem] | None = None) -> list[dict]:
    """The proposer ladder per (scene, rung): success (Wilson), mean path, and the mean Kendall
    tau to the oracle's ranking over the DoUT decisions (each decision record's ``oracle``:
    ``tau_proposer`` for the Proposer's D, ``tau_ranked`` for the Evaluator's D*)."""
    rows = []
    for (scene, method, variant), rs in _cells(runs).items():
        eps = [e for r in rs for e in r.episodes]
        taus: dict[str, list[float]] = {"tau_proposer": [], "tau_ranked": []}
        for r in rs:
            for e in r.episodes:
                for d in _decision_rows(r, e, problems) or []:
                    orc = d.get("oracle")
                    if isinstance(orc, dict):
                        for k in taus:
                            if _is_number(orc.get(k)):
                                taus[k].append(float(orc[k]))
        k = sum(bool(e["success"]) for e in eps)
        pm, ps, _ = _stats(e["path_length_m"] for e in eps)
        tm, ts, _ = _stats(e["time_s"] for e in eps)
        rows.append({
            "scene": scene, "method": method, "variant": variant, "label": _label(method, variant),
            "rung": _swept_value(variant, "proposer"),
            "episodes": len(eps), "successes": k, "success": success_text(k, len(eps)),
            "path_length_avg_m": pm, "path_length_std_m": ps, "time_avg_s": tm, "time_std_s": ts,
            "spl": _stats(e["spl"] for e in eps)[0],
            "tau_proposer_to_oracle": _stats(taus["tau_proposer"])[0],
            "tau_ranked_to_oracle": _stats(taus["tau_ranked"])[0],
            "dout_decisions": len(taus["tau_ranked"]),
            "status": _cell_status(rs, len(eps), "episodes"),
        })  # fmt: skip
    return rows


def remembered_old_places(runs: list[RunData]) -> tuple[int, int]:
    """``(remembered, seeds)``: of the runs' seeds whose target moves (``target_moved``), how
    many found it at its old place in an episode before the move, so that the task map holds
    that place. Only these seeds' tours can visit the old place, and fading acts only on a
    remembered place searched and found empty."""
    remembered = seeds = 0
    for r in runs:
        by_seed: dict[Any, list[dict[str, Any]]] = {}
        for e in r.episodes:
            by_seed.setdefault(e.get("seed"), []).append(e)
        for eps in by_seed.values():
            if any(e.get("target_moved", False) for e in eps):
                seeds += 1
                remembered += any(
                    bool(e["success"]) for e in eps if not e.get("target_moved", False)
                )
    return remembered, seeds


def tours_against(
    runs: list[RunData], is_reference: Any, episodes: str = "repeated"
) -> list[dict[str, Any]]:
    """Per cell against its scene's reference cell, over the episodes both have (``episodes``,
    a :func:`_pick` rule): how many tours of experienced search differ
    (``experienced.targets_xy_m``, the targets in visiting order, to 1 cm), how many tour
    targets each side faded, and in how many of the cell's episodes the tour faded part of its
    targets, not all, with a later episode of the seed to follow. Task-map weights are
    relative, so fading every target of a tour alike changes nothing: only such a partial fade
    can change a later tour, and equal tours mean equal episodes."""

    def tour(e: dict[str, Any]) -> list[tuple[float, ...]]:
        xy = (e.get("experienced") or {}).get("targets_xy_m") or []
        return [tuple(round(float(c), 2) for c in p) for p in xy]

    def faded(eps: dict[Any, dict[str, Any]], pairs: list[Any]) -> int:
        return sum(len((eps[x].get("experienced") or {}).get("faded_xy_m") or []) for x in pairs)

    def partial(eps: dict[Any, dict[str, Any]]) -> int:
        n = 0
        for (seed, k), e in eps.items():
            ex = e.get("experienced") or {}
            f, t = len(ex.get("faded_xy_m") or []), len(ex.get("targets_xy_m") or [])
            n += 0 < f < t and (seed, k + 1) in eps
        return n

    rows = []
    for c in _against_reference(runs, is_reference, _pick(episodes)):
        (scene, m, v), ref, eps, ref_eps, pairs = c.cell, c.reference, c.eps, c.ref_eps, c.pairs
        if ref is not None:
            rows.append(
                {
                    "scene": scene,
                    "label": _label(m, v),
                    "reference": _label(*ref),
                    "pairs": len(pairs),
                    "tours_differ": sum(tour(eps[x]) != tour(ref_eps[x]) for x in pairs),
                    "faded": faded(eps, pairs),
                    "faded_reference": faded(ref_eps, pairs),
                    "partial_fades": partial(eps),
                }
            )
    return rows


def _md_tour_discount(runs: list[RunData]) -> str:
    """How far task-map weights can move a tour (Eq. (1), with the runs' ``tsp.beta``): each
    leg to a remembered place costs ``d (1 - β π)``, between ``1 - β`` and 1 times ``d``."""
    betas = sorted({float(b) for r in runs if (b := ((r.config or {}).get("tsp") or {}).get(
        "beta")) is not None})  # fmt: skip
    if len(betas) != 1 or not 0.0 < betas[0] < 1.0:
        return ""
    b = betas[0]
    return (f"Eq. (1) scales each leg of a tour by (1 − β π) of its end, between 1 − β and 1 "
            f"(β = `tsp.beta` = {b:g} here): weights change a leg's cost by at most a factor "
            f"1/(1 − β) = {1.0 / (1.0 - b):.1f}, so fading can reorder a tour only where its "
            "orders' distances are that close; elsewhere it acts by dropping a place below "
            "`memory.params.prune_weight`.")  # fmt: skip


def _md_fading_tours(rows: list[dict[str, Any]]) -> list[str]:
    """The :func:`tours_against` table, and what it allows: with no partial fade before a later
    episode in any cell, fading cannot change an episode in these runs, whatever its rate."""
    if not rows:
        return ["_No pairs._"]
    body = [[r["label"], r["pairs"], r["tours_differ"], f"{r['faded']} / {r['faded_reference']}",
             r["partial_fades"]] for r in rows]  # fmt: skip
    out = [_md_table(["Fade rate", "pairs", "tours that differ",
                      "tour targets faded (this / none)",
                      "partial fades before a later episode"], body)]  # fmt: skip
    if not any(r["partial_fades"] for r in rows):
        out += ["", "No tour faded part of its targets before a later episode, so in these runs "
                "fading cannot change an episode, whatever its rate: the experiment does not "
                "measure fading."]  # fmt: skip
    return out


def _swept_value(variant: str, key: str) -> str:
    """The value of swept ``key`` (bare name) in ``variant`` ('' if it is not swept)."""
    pairs = dict(x.split("=", 1) for x in _split_variant(variant))
    return next((v for k, v in pairs.items() if bare_key(k) == key), "")


def ladder_span(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Issue 19's check of the ladder per scene (:func:`table_ladder` rows): the oracle's mean
    path at most half of ``random``'s, and ``simulated``'s between them. A scene without the
    three rungs' paths gets ``None`` for both checks."""
    out = []
    for scene in dict.fromkeys(r["scene"] for r in rows):
        path = {r["rung"]: r["path_length_avg_m"] for r in rows if r["scene"] == scene}
        o, r, s = (path.get(k) for k in ("oracle", "random", "simulated"))
        have = None not in (o, r, s)
        out.append({
            "scene": scene, "oracle_m": o, "random_m": r, "simulated_m": s,
            "oracle_over_random": o / r if have and r > 0 else None,
            "oracle_at_most_half": (o <= 0.5 * r) if have else None,
            "simulated_between": (min(o, r) < s < max(o, r)) if have else None,
        })  # fmt: skip
    return out


def _md_ladder_span(span: list[dict[str, Any]]) -> list[str]:
    def yes(v: bool | None) -> str:
        return "–" if v is None else ("yes" if v else "**no**")

    body = [[SCENE_LABELS.get(x["scene"], x["scene"]), _fmt(x["oracle_m"], 1),
             _fmt(x["random_m"], 1), _fmt(x["oracle_over_random"], 2),
             yes(x["oracle_at_most_half"]), _fmt(x["simulated_m"], 1),
             yes(x["simulated_between"])] for x in span]  # fmt: skip
    header = ["Scene", "oracle path (m)", "random path (m)", "oracle / random", "≤ 0.5",
              "simulated path (m)", "simulated between"]  # fmt: skip
    return [_md_table(header, body)]


# ------------------------------------------------------------------------------- plots


def _png(fig: Any) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    return buf.getvalue()


def _figure(nrows: int = 1, ncols: int = 1, **kw: Any) -> Any:
    """``(figure, axes)`` like ``plt.subplots``, without pyplot: no global backend switch (a
    notebook's inline backend stays), nothing to close."""
    from matplotlib.figure import Figure

    sub = {k: kw.pop(k) for k in ("sharex", "sharey", "squeeze") if k in kw}
    fig = Figure(**kw)
    return fig, fig.subplots(nrows, ncols, **sub)


def _colours(n: int) -> list[Any]:
    """``n`` distinct colours (tab10 up to 10, tab20 up to 20, then a continuous map)."""
    from matplotlib import colormaps

    if n <= 10:
        return [colormaps["tab10"](i) for i in range(n)]
    if n <= 20:
        return [colormaps["tab20"](i) for i in range(n)]
    return [colormaps["viridis"](i / max(1, n - 1)) for i in range(n)]


def _legend_below(fig: Any, handles: list[Any], labels: list[str]) -> None:
    """A figure legend under the axes, in as many columns as fit: it never covers the data."""
    ncol = max(1, min(len(labels), 4 if max((len(x) for x in labels), default=0) > 24 else 6))
    fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 0.0), ncol=ncol,
               fontsize=7, frameon=False)  # fmt: skip


def plot_bars(rows: list[dict[str, Any]], title: str = "first-time search") -> bytes | None:
    """Path length and time per method and scene (mean, error bar = std); the legend under the
    axes, one colour per method."""
    scenes = list(dict.fromkeys(r["scene"] for r in rows))
    cols = list(dict.fromkeys(_label(r["method"], r["variant"]) for r in rows))
    if not rows:
        return None
    colours = _colours(len(cols))
    fig, axes = _figure(1, 2, figsize=(min(14.0, max(7.0, 0.5 * len(scenes) * len(cols) + 4)),
                                       3.6))  # fmt: skip
    width = 0.8 / max(1, len(cols))
    x = np.arange(len(scenes))
    handles = []
    for ax, (key, unit) in zip(axes, (("path_length", "m"), ("time", "s")), strict=True):
        handles = []
        for j, col in enumerate(cols):
            mean, std = [], []
            for s in scenes:
                r = next(
                    (
                        r
                        for r in rows
                        if r["scene"] == s and _label(r["method"], r["variant"]) == col
                    ),
                    None,
                )
                avg = None if r is None else r[f"{key}_avg_{unit}"]
                sd = None if r is None else r[f"{key}_std_{unit}"]
                mean.append(np.nan if avg is None else avg)
                std.append(0.0 if sd is None else sd)
            handles.append(ax.bar(x + (j - (len(cols) - 1) / 2) * width, mean, width, yerr=std,
                                  capsize=2, color=colours[j], label=col))  # fmt: skip
        ax.set_xticks(x, [SCENE_LABELS.get(s, s) for s in scenes])
        ax.set_ylabel(f"{key.replace('_', ' ')} ({unit})")
        ax.set_title(f"{title}: {key.replace('_', ' ')}")
    fig.tight_layout()
    _legend_below(fig, handles, cols)
    return _png(fig)


def _rolling(a: np.ndarray, n: int) -> np.ndarray:
    out = np.full(a.shape, np.nan)
    for i in range(len(a)):
        w = a[max(0, i - n + 1) : i + 1]
        w = w[np.isfinite(w)]
        if w.size:
            out[i] = w.mean()
    return out


def _num(x: Any) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return float("nan")


def plot_learning(
    learning: list[LearningData], smooth: int = 10
) -> tuple[bytes | None, bytes | None]:
    """(learning curves PNG, calls per task PNG): cosine / Kendall's tau over decisions per
    variant (rolling mean over ``smooth`` decisions), and model calls per task."""
    curves = calls = None
    if any(ld.curve for ld in learning):
        fig, axes = _figure(1, 2, figsize=(9, 3.4))
        for ld in learning:
            for v in dict.fromkeys(r["variant"] for r in ld.curve):
                rs = [r for r in ld.curve if r["variant"] == v]
                t = np.array([_num(r["decision"]) for r in rs])
                for ax, key in zip(axes, ("cosine_similarity", "kendall_tau"), strict=True):
                    y = _rolling(np.array([_num(r[key]) for r in rs]), smooth)
                    lbl = f"{v}" if len(learning) == 1 else f"{ld.label}: {v}"
                    ax.plot(t, y, label=lbl)
        for ax, key in zip(axes, ("cosine similarity", "Kendall's tau"), strict=True):
            ax.set_xlabel("decision")
            ax.set_ylabel(f"{key} (rolling mean)")
        axes[0].legend(fontsize=7)
        curves = _png(fig)
    if any(ld.calls for ld in learning):
        fig, ax = _figure(figsize=(5, 3.4))
        for ld in learning:
            cols = [c for c in ld.calls[0] if c != "task"] if ld.calls else []
            t = np.array([_num(r["task"]) for r in ld.calls])
            for c in cols:
                lbl = c if len(learning) == 1 else f"{ld.label}: {c}"
                ax.plot(t, [_num(r[c]) for r in ld.calls], marker="o", ms=3, label=lbl)
        ax.set_xlabel("task")
        ax.set_ylabel("model calls per decision")
        ax.legend(fontsize=7)
        calls = _png(fig)
    return curves, calls


def plot_rescore(rescore: list[RescoreData]) -> bytes | None:
    """``changed_vs_reference`` of every weight vector against each term's relative weight
    (w_i / sum w): which criterion moves the chosen direction."""
    pts = [r for rd in rescore for r in rd.rows]
    if not pts:
        return None
    keys = _rescore_weights(rescore)  # a criterion a folder's table lacks has weight 0 there
    w = np.array([[_num(r.get(k) or 0.0) for k in keys] for r in pts], dtype=float)
    rel = w / np.maximum(w.sum(axis=1, keepdims=True), 1e-12)
    y = np.array([_num(r["changed_vs_reference"]) for r in pts])
    named = np.array([r.get("kind") not in ("dirichlet", "grid") for r in pts])
    fig, axes = _figure(1, len(keys), figsize=(3.0 * len(keys), 3.0), sharey=True, squeeze=False)
    axes = axes[0]
    for j, ax in enumerate(axes):
        ax.scatter(rel[~named, j], y[~named], s=3, alpha=0.3, label="sampled")
        ax.scatter(rel[named, j], y[named], s=25, c="r", marker="x", label="paper / term off")
        ax.set_xlabel(f"{keys[j]} / sum")
    axes[0].set_ylabel("changed vs paper weights")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    return _png(fig)


def plot_ladder(rows: list[dict[str, Any]]) -> bytes | None:
    """Mean path length (with its std as an error bar) against the rung's mean Kendall tau of
    the Proposer's D to the oracle's ranking, one panel per scene, one labelled point per rung
    (:func:`table_ladder` rows)."""
    rows = [r for r in rows if r["tau_proposer_to_oracle"] is not None]
    if not rows:
        return None
    scenes = _scene_order(r["scene"] for r in rows)
    fig, axes = _figure(1, len(scenes), figsize=(4.6 * len(scenes), 3.6), squeeze=False)
    fig.suptitle("Path length against the rung's mean Kendall τ to the oracle (DoUT decisions)",
                 fontsize=9)  # fmt: skip
    for i, (ax, scene) in enumerate(zip(axes[0], scenes, strict=True)):
        for r in (r for r in rows if r["scene"] == scene):
            x, y = r["tau_proposer_to_oracle"], r["path_length_avg_m"]
            ax.errorbar(x, y, yerr=r["path_length_std_m"] or 0.0, fmt="o", capsize=3)
            ax.annotate(r["label"].removeprefix("GET [").removesuffix("]"), (x, y),
                        textcoords="offset points", xytext=(5, 5), fontsize=7)  # fmt: skip
        ax.set_title(SCENE_LABELS.get(scene, scene), fontsize=9)
        ax.set_xlabel("Kendall τ(D, oracle)")
        ax.set_xlim(-0.2, 1.35)  # τ in [-1, 1]; room for the labels at the right
        if i == 0:
            ax.set_ylabel("path length (m), mean ± std")
        ax.grid(alpha=0.3)
    return _png(fig)


def plot_ablation(rows: list[dict[str, Any]]) -> bytes | None:
    """Heat maps of the weight ablation: one row per weight setting (λ1..λ4 order), one column
    per scene; success rate on a fixed 0..1 scale and mean path length in metres, each with its
    colour bar; the paper's weights marked (a box and "paper" in the row label)."""
    if not rows:
        return None
    keys = list(dict.fromkeys((r["method"], r["setting"]) for r in rows))
    scenes = _scene_order(r["scene"] for r in rows)
    by = {(r["method"], r["setting"], r["scene"]): r for r in rows}
    one_method = len({m for m, _ in keys}) == 1
    label_of = {(r["method"], r["setting"]): r.get("label") or r["setting"] for r in rows}
    paper_row = {(r["method"], r["setting"]): bool(r.get("paper_weights")) for r in rows}
    ylabels = [("" if one_method else f"{m}: ") + label_of[(m, st)]
               + ("  (paper)" if paper_row[(m, st)] else "") for m, st in keys]  # fmt: skip
    panels = [("success_rate", "success rate", "viridis", (0.0, 1.0), "{:.2f}"),
              ("path_length_avg_m", "mean path (m), shorter is better", "viridis_r", None,
               "{:.0f}")]  # fmt: skip
    fig, axes = _figure(1, 2, figsize=(4.0 + 1.6 * len(scenes), 1.4 + 0.32 * len(keys)),
                        squeeze=False)  # fmt: skip
    from matplotlib.patches import Rectangle

    for ax, (metric, title, cmap, lim, fmt) in zip(axes[0], panels, strict=True):
        vals = np.array([[_num((by.get((m, st, sc)) or {}).get(metric)) for sc in scenes]
                         for m, st in keys])  # fmt: skip
        finite = vals[np.isfinite(vals)]
        lo, hi = lim if lim else ((finite.min(), finite.max()) if finite.size else (0.0, 1.0))
        if hi <= lo:
            hi = lo + 1.0
        im = ax.imshow(np.ma.masked_invalid(vals), cmap=cmap, vmin=lo, vmax=hi, aspect="auto")
        for i in range(vals.shape[0]):
            for j in range(vals.shape[1]):
                v = vals[i, j]
                txt = "–" if not np.isfinite(v) else fmt.format(v)
                dark = np.isfinite(v) and (v - lo) / (hi - lo) < 0.5
                dark = dark if cmap == "viridis" else not dark
                ax.text(j, i, txt, ha="center", va="center", fontsize=7,
                        color="w" if dark else "k")  # fmt: skip
        for i, k in enumerate(keys):
            if paper_row[k]:
                ax.add_patch(Rectangle((-0.5, i - 0.5), len(scenes), 1.0, fill=False,
                                       edgecolor="red", linewidth=2.0))  # fmt: skip
        ax.set_xticks(range(len(scenes)), [SCENE_LABELS.get(x, x) for x in scenes], fontsize=7)
        ax.set_yticks(range(len(keys)), ylabels if ax is axes[0][0] else [], fontsize=7)
        ax.set_title(title, fontsize=8)
        fig.colorbar(im, ax=ax, fraction=0.08, pad=0.03)
    fig.suptitle("ablation of the Evaluator weights (red box: the paper's weights)", fontsize=9)
    fig.tight_layout()
    return _png(fig)


# ------------------------------------------------------------------------------- output


def _fmt(x: Any, digits: int = 2) -> str:
    if x is None:
        return "–"
    if isinstance(x, bool):
        return str(x)
    if isinstance(x, float):
        return "–" if not math.isfinite(x) else f"{x:.{digits}f}"
    return str(x)


def _md_row(cells: list[Any]) -> str:
    return "| " + " | ".join(_fmt(x).replace("|", "\\|") for x in cells) + " |"


def _md_table(header: list[str], rows: list[list[Any]]) -> str:
    return "\n".join(["| " + " | ".join(header) + " |", "|" + "---|" * len(header),
                      *map(_md_row, rows)])  # fmt: skip


def _csv_text(rows: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    if rows:
        cols = list(dict.fromkeys(k for r in rows for k in r))
        w = csv.DictWriter(buf, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow({k: "" if r.get(k) is None else r.get(k) for k in cols})
    return buf.getvalue()


def _md_table1(rows: list[dict[str, Any]]) -> str:
    if not rows:
        return "_No search runs in the inputs._"
    cols = [(r["scene"], _label(r["method"], r["variant"])) for r in rows]
    header = ["", ""] + [f"{SCENE_LABELS.get(s, s)}: {m}" for s, m in cols]
    spec = [
        ("Path length (m)", "Avg", "path_length_avg_m"),
        ("", "Std", "path_length_std_m"),
        ("Time (s)", "Avg", "time_avg_s"),
        ("", "Std", "time_std_s"),
        ("Success rate", "", "success_rate"),
        ("SPL", "", "spl"),
        ("Episodes", "", "episodes"),
        ("Status", "", "status"),
    ]
    return _md_table(header, [[a, b, *[r[k] for r in rows]] for a, b, k in spec])


def _md_table2(rows: list[dict[str, Any]]) -> str:
    if not rows:
        return "_No search runs in the inputs._"
    header = ["Scene", "Method"]
    for part in ("Same task", "Changed task"):
        header += [f"{part}: path avg (m)", "path std", "time avg (s)", "time std", "n"]
    header.append("Status")
    body = []
    for r in rows:
        line = [SCENE_LABELS.get(r["scene"], r["scene"]), _label(r["method"], r["variant"])]
        for p in ("same", "changed"):
            line += [r[f"{p}_path_length_avg_m"], r[f"{p}_path_length_std_m"],
                     r[f"{p}_time_avg_s"], r[f"{p}_time_std_s"], r[f"{p}_episodes"]]  # fmt: skip
        body.append([*line, r["status"]])
    return _md_table(header, body)


def _md_table3(rows: list[dict[str, Any]]) -> str:
    if not rows:
        return "_No search runs in the inputs._"
    header = [
        "Scene",
        "Method",
        *[f"{v} (ms)" for v in TIMING_KEYS.values()],
        "decisions",
        "Status",
    ]
    body = [
        [
            SCENE_LABELS.get(r["scene"], r["scene"]),
            _label(r["method"], r["variant"]),
            *[r[k] for k in TIMING_KEYS],
            r["decisions"],
            r["status"],
        ]  # fmt: skip
        for r in rows
    ]
    return _md_table(header, body)


def _md_ablation(rows: list[dict[str, Any]]) -> str:
    if not rows:
        return "_No multirun over evaluator weights in the inputs._"
    header = ["Scene", "Method", "Setting", "episodes", "success", "path avg (m)", "path std",
              "time avg (s)", "SPL", "Status"]  # fmt: skip
    body = [
        [r["scene"], r["method"], r["label"] + (" (paper)" if r["paper_weights"] else ""),
         r["episodes"], r["success_rate"],
         r["path_length_avg_m"], r["path_length_std_m"], r["time_avg_s"], r["spl"], r["status"]]
        for r in rows
    ]  # fmt: skip
    return _md_table(header, body)


def _md_rescore(rows: list[dict[str, Any]]) -> str:
    if not rows:
        return "_No rescore outputs in the inputs._"
    weights = list(dict.fromkeys(k for r in rows for k in r if str(k).startswith("w_")))
    header = ["Folder", "Kind", *weights, "changed vs paper", "agree recorded",
              "agree executed", "ref. choice rank", "decisions", "Status"]  # fmt: skip
    body = [
        [Path(r["folder"]).name, r["kind"], *[r.get(k) for k in weights],
         r.get("changed_vs_reference"), r.get("agree_recorded"), r.get("agree_executed"),
         r.get("reference_choice_rank"), r["decisions"], r["status"]]
        for r in rows
    ]  # fmt: skip
    return _md_table(header, body)


def _md_learning(rows: list[dict[str, Any]]) -> str:
    if not rows:
        return "_No DoUT learning folders in the inputs._"
    header = ["Setting", "Proposer", "Variant", "cos first 1/5", "cos last 1/5", "tau first 1/5",
              "tau last 1/5", "calls last 1/5", "tasks to conv.", "DoT calls", "DoT tasks",
              "Status"]  # fmt: skip
    body = [
        [r["setting"], r["proposer"], r["variant"], r["cosine_first_fifth"],
         r["cosine_last_fifth"], r["tau_first_fifth"], r["tau_last_fifth"],
         r["calls_last_fifth"], r["tasks_to_convergence"], r["dot_calls_last_fifth"],
         r["dot_tasks_to_convergence"], r["status"]]
        for r in rows
    ]  # fmt: skip
    return _md_table(header, body)


def build_report(
    paths: Sequence[str | os.PathLike[str]],
    out_dir: str | os.PathLike[str],
    timing_skip: int = TIMING_SKIP,
) -> Report:
    """Read ``paths`` (run, multirun and learning folders), write the tables, plots and
    ``report.md`` into ``out_dir`` and return them. Missing, partial and unreadable inputs end up
    in ``Report.problems`` (and the Markdown and ``problems.csv``); the rest still builds."""
    out = Path(out_dir)
    runs, learning, rescore, problems = load_runs(paths)
    tables = {
        "table1_first_search": table_first_search(runs),
        "table2_repeated_search": table_repeated_search(runs),
        "table3_module_timing": table_module_timing(runs, timing_skip, problems),
        "ablation": table_ablation(runs),
        "learning": table_learning(learning),
        "rescore": table_rescore(rescore),
    }
    for name, rows in tables.items():
        for r in rows:
            if str(r["status"]).startswith("missing"):
                where = "/".join(str(r.get(k)) for k in ("scene", "method", "variant") if r.get(k))
                problems.append(Problem(where or name, "no data", f"{name}: {r['status']}"))
    files: dict[str, Path] = {}
    for name, rows in tables.items():
        files[name] = atomic_write_text(out / f"{name}.csv", _csv_text(rows))
    plots = {
        "bars_first_search": plot_bars(tables["table1_first_search"]),
        "ablation_heatmap": plot_ablation(tables["ablation"]),
    }
    plots["learning_curves"], plots["calls_per_task"] = plot_learning(learning)
    plots["rescore_weights"] = plot_rescore(rescore)
    for name, png in plots.items():
        if png is not None:
            files[name] = atomic_write_bytes(out / f"{name}.png", png)
    prob_rows = [{"path": p.path, "kind": p.kind, "message": p.message} for p in problems]
    files["problems"] = atomic_write_text(
        out / "problems.csv", _csv_text(prob_rows) or "path,kind,message\n"
    )
    md = [
        "# GET report",
        "",
        "Inputs: " + ", ".join(f"`{p}`" for p in paths),
        f"Search runs: {len(runs)}; DoUT learning folders: {len(learning)}; rescore folders: "
        f"{len(rescore)}. Std = population "
        f"std over episodes; Table 3 leaves out each module's first {timing_skip} timings of "
        "each run (compilation), except the model's.",
        "",
        "## Table 1: first-time search",
        "",
        _md_table1(tables["table1_first_search"]),
        "",
        "## Table 2: repeated search (episodes with index >= 1)",
        "",
        _md_table2(tables["table2_repeated_search"]),
        "",
        "## Table 3: mean time per module",
        "",
        _md_table3(tables["table3_module_timing"]),
        "",
        "## Ablation of the evaluator weights",
        "",
        _md_ablation(tables["ablation"]),
        "",
        "## DoUT learning",
        "",
        _md_learning(tables["learning"]),
        "",
        "## Re-scored decisions (weight vectors without new episodes)",
        "",
        _md_rescore(tables["rescore"]),
        "",
        "## Plots",
        "",
    ]
    md += [f"![{n}]({files[n].name})" for n in plots if n in files] or ["_No plots._"]
    md += ["", "## Missing / partial", ""]
    if problems:
        md.append(
            _md_table(["Path", "Kind", "Message"], [[p.path, p.kind, p.message] for p in problems])
        )
    else:
        md.append("Nothing missing: every run is complete.")
    text = "\n".join(md) + "\n"
    files["report"] = atomic_write_text(out / "report.md", text)
    return Report(out, runs, learning, rescore, tables, problems, files, text)


# ------------------------------------------------------------------------------- results page

# The paper's numbers (GET.tex), by (scene, method): (path avg, path std, time avg, time std).
PAPER_TABLE1 = {
    ("campus", "frontier_tsp"): (720.32, 48.43, 794.47, 40.89),
    ("campus", "hierarchical_coverage"): (852.53, 65.82, 999.06, 52.47),
    ("campus", "frontier_nearest"): (912.50, 49.24, 984.71, 41.63),
    ("campus", "semantic_frontier"): (521.81, 68.13, 581.34, 46.78),
    ("campus", "get"): (390.41, 15.39, 412.40, 10.58),
    ("buildings", "frontier_tsp"): (380.60, 23.15, 422.89, 18.34),
    ("buildings", "hierarchical_coverage"): (481.09, 26.07, 559.41, 21.92),
    ("buildings", "frontier_nearest"): (496.74, 34.29, 521.06, 27.65),
    ("buildings", "semantic_frontier"): (441.10, 29.98, 479.77, 24.33),
    ("buildings", "get"): (191.97, 8.08, 199.97, 6.78),
}
PAPER_TABLE2 = {  # "same" / "changed" task
    "same": {**PAPER_TABLE1, ("campus", "get"): (353.67, 5.36, 363.36, 4.72),
             ("buildings", "get"): (179.88, 3.91, 185.19, 3.15)},
    "changed": {
        ("campus", "frontier_tsp"): (593.80, 44.23, 650.15, 67.45),
        ("campus", "hierarchical_coverage"): (604.61, 57.56, 714.11, 52.67),
        ("campus", "frontier_nearest"): (561.59, 43.89, 610.42, 49.81),
        ("campus", "semantic_frontier"): (494.92, 55.61, 552.92, 58.28),
        ("campus", "get"): (378.58, 11.47, 383.70, 8.34),
        ("buildings", "frontier_tsp"): (451.40, 28.65, 497.86, 12.56),
        ("buildings", "hierarchical_coverage"): (404.49, 36.34, 470.34, 11.29),
        ("buildings", "frontier_nearest"): (613.20, 35.78, 647.75, 24.90),
        ("buildings", "semantic_frontier"): (710.72, 48.32, 757.44, 51.05),
        ("buildings", "get"): (186.19, 6.92, 193.95, 6.78),
    },
}  # fmt: skip
# Table 3: (paper module, paper ms, our wall_ms key or None, how this project has it).
PAPER_TABLE3 = (
    ("panoramic segmentation", 1850.47, None,
     "modelled: the simulator renders the semantic masks; no segmentation network runs (its "
     "latency enters the simulated time: `sensor.latency.segmentation_ms`)"),
    ("semantic match", 6.87, "label_points_ms", "run: LiDAR points labelled from the panorama"),
    ("network delay", 43.15, None, "modelled: `sensor.latency.network_ms`; no network"),
    ("GPT-4 response", 527.82, "model_ms",
     "modelled: the simulated proposer's host time is measured, a model's latency is "
     "`sensor.latency.model_response_ms` in the simulated time"),
    ("trajectory optimisation", 8.64, "trajectory_ms", "run: B-spline refinement (optax)"),
)  # fmt: skip
REAL_MODULES = ("label_points_ms", "segment_stats_ms", "octomap_ms", "roadmap_ms", "esdf_ms",
                "astar_ms", "trajectory_ms", "evaluator_ms")  # fmt: skip
# experiment -> (heading, what the paper has)
RESULT_SECTIONS = {
    "first_search": "Table 1",
    "first_search_heldout": "Table 1 (held-out seeds)",
    "repeated_search_same": "Table 2 (same task)",
    "repeated_search_changed": "Table 2 (changed task)",
    "module_timing": "Table 3",
    "dout_vs_dot": "Fig. 4 (DoUT vs DoT)",
    "proposer_learning": "Fig. 6 (learning curves), Fig. 5 (D alignment)",
    "ablation_weights": "(this project: λ ablation)",
    "gmm_fading": "(this project: task-map fading)",
    "proposer_ladder": "(this project: proposer ladder)",
    "ablation_additions": "(this project: GET's additions)",
}


@dataclass
class Results:
    """What :func:`build_results` wrote."""

    path: Path  # results.md
    markdown: str
    problems: list[Problem]
    files: dict[str, Path]


def git_commit(root: Path) -> str:
    """``<short sha>`` of ``root``'s checkout, ``+ uncommitted changes`` where dirty."""
    import subprocess

    try:
        sha = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, text=True,
                             capture_output=True, check=True).stdout.strip()  # fmt: skip
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=root, text=True, capture_output=True).stdout.strip()  # fmt: skip
    except (OSError, subprocess.CalledProcessError):
        return "unknown (not a git checkout)"
    return sha + (" + uncommitted changes" if dirty else "")


def machine_info() -> str:
    """One line: CPU model, cores, memory, OS, Python and JAX versions."""
    import platform

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem = ""
    try:
        kb = int(Path("/proc/meminfo").read_text().split("MemTotal:")[1].split()[0])
        mem = f", {kb / 2**20:.0f} GiB memory"
    except (OSError, IndexError, ValueError):
        pass
    try:
        from importlib.metadata import version

        jax_v = version("jax")
    except Exception:  # noqa: BLE001 - any metadata problem: say unknown
        jax_v = "?"
    return (f"{cpu}, {os.cpu_count()} cores{mem}, {platform.system()} {platform.release()}, "
            f"Python {platform.python_version()}, JAX {jax_v}")  # fmt: skip


def _under(path: str, root: Path) -> str:
    """``path`` as the page shows it: relative to the runs' ``root`` (the page is committed;
    a path of the machine it was made on says nothing elsewhere), else as given."""
    try:
        rel = Path(path).resolve().relative_to(root.resolve())
    except (ValueError, OSError):
        return path
    return str(Path(root.name) / rel)


def stale_jobs(folder: Path) -> list[Problem]:
    """The done search jobs under an experiment ``folder`` of ``experiments.paper`` whose
    config, as written (``.hydra/config.yaml``), differs from the one their own overrides (the
    ``.paper_done.json``'s) compose today: the experiment's config changed since they ran, so
    their episodes are not the experiment's any more (``experiments.paper --redo-stale``)."""
    from experiments import paper

    module = paper.experiments().get(folder.name)
    out = []
    for marker in sorted(folder.glob(f"*/{paper.DONE}")) if module == "search" else []:
        try:
            overrides = tuple(json.loads(marker.read_text()).get("overrides") or ())
        except (OSError, json.JSONDecodeError, AttributeError):
            continue  # an unreadable marker: experiments.paper runs the job again
        job = paper.Job(folder.name, module, overrides, (), marker.parent)
        try:
            differ = paper.written_config_differs(job)
        except ValueError as e:  # a job the experiment no longer has
            out.append(Problem(str(marker.parent), "stale", f"{e}: the experiment no longer "
                               "has this job; move its folder out of the root"))  # fmt: skip
            continue
        if differ:
            why = (
                f"written with another {', '.join(differ)} config than the experiment's "
                "today: rerun it (experiments.paper --redo-stale)"
            )
            out.append(Problem(str(marker.parent), "stale", why))
    return out


def _run_commits(folder: Path) -> str:
    """The commits the jobs under ``folder`` ran at (their ``.paper_done.json``: every sitting's
    of a resumed job), "–" if none says."""
    commits = set()
    for marker in folder.glob("*/.paper_done.json"):
        try:
            done = json.loads(marker.read_text())
            commits.update(done.get("commits") or [done.get("commit")])
        except (OSError, json.JSONDecodeError, AttributeError, TypeError):
            continue
    commits.discard(None)
    return ", ".join(f"`{c}`" for c in sorted(commits)) or "–"


def _seeds_of(runs: list[RunData], learning: list[LearningData]) -> str:
    seeds: set[Any] = set()
    for r in runs:
        seeds.update((r.config or {}).get("run", {}).get("seeds") or [])
    for ld in learning:
        cfg = _read_yaml(ld.path / ".hydra" / "config.yaml", []) if (
            ld.path / ".hydra" / "config.yaml").is_file() else None  # fmt: skip
        seq = (cfg or {}).get("sequence") or {}
        if isinstance(seq, dict) and seq.get("seed") is not None:
            seeds.add(f"sequence {seq['seed']}")
    nums = sorted(x for x in seeds if isinstance(x, int))
    words = sorted(str(x) for x in seeds if not isinstance(x, int))
    text = ""
    if nums:
        text = (f"{nums[0]}-{nums[-1]}" if nums == list(range(nums[0], nums[-1] + 1))
                and len(nums) > 2 else ",".join(map(str, nums)))  # fmt: skip
        text += f" ({len(nums)})"
    return ", ".join([x for x in (text, *words) if x]) or "–"


def _avg_std(avg: Any, std: Any, digits: int = 1) -> str:
    if avg is None:
        return "–"
    return f"{avg:.{digits}f} ± {std:.{digits}f}" if std is not None else f"{avg:.{digits}f}"


def _paper_cell(t: dict[tuple[str, str], tuple[float, ...]], scene: str, method: str, i: int
                ) -> str:  # fmt: skip
    v = t.get((scene, method))
    return "–" if v is None else f"{v[i]:.1f} ± {v[i + 1]:.1f}"


def _md_vs_paper(rows: list[dict[str, Any]], paper: dict, prefix: str = "") -> str:
    if not rows:
        return "_No runs._"
    header = ["Scene", "Method", "success [Wilson 95 %]", "path (m) ours", "path (m) paper",
              "time (s) ours", "time (s) paper", "n", "Status"]  # fmt: skip
    body = []
    for r in rows:
        n = r[f"{prefix}episodes"]
        rate = r[f"{prefix}success_rate"]
        k = round(rate * n) if rate is not None else 0
        body.append([SCENE_LABELS.get(r["scene"], r["scene"]), _label(r["method"], r["variant"]),
                     success_text(k, n),
                     _avg_std(r[f"{prefix}path_length_avg_m"], r[f"{prefix}path_length_std_m"]),
                     _paper_cell(paper, r["scene"], r["method"], 0),
                     _avg_std(r[f"{prefix}time_avg_s"], r[f"{prefix}time_std_s"]),
                     _paper_cell(paper, r["scene"], r["method"], 2), n, r["status"]])  # fmt: skip
    return _md_table(header, body)


def _is_paper_variant(variant: str) -> bool:
    paper = paper_weights()
    pairs = [x.split("=", 1) for x in _split_variant(variant)]
    return all(bare_key(k) not in paper or _weight_value(v) == paper[bare_key(k)]
               for k, v in pairs)  # fmt: skip


def _variant_is(key: str, value: str) -> Any:
    def pick(method: str, variant: str) -> bool:
        return _swept_value(variant, key) == value

    return pick


def _md_table3_vs_paper(rows: list[dict[str, Any]], latency: dict[str, Any]) -> list[str]:
    if not rows:
        return ["_No runs._"]
    scenes = [r for r in rows if r["method"] == "get"] or rows
    header = ["Paper module", "paper (ms)", *[f"ours, {SCENE_LABELS.get(r['scene'], r['scene'])}"
              " (ms)" for r in scenes], "in this project"]  # fmt: skip
    body = [[name, ms, *[r.get(key) if key else None for r in scenes], how]
            for name, ms, key, how in PAPER_TABLE3]  # fmt: skip
    out = [_md_table(header, body), "",
           "Modules this project runs for real (mean wall time per decision, ms; each module's "
           "first timings of a run, JAX compilation, left out):", ""]  # fmt: skip
    header = ["Module", *[SCENE_LABELS.get(r["scene"], r["scene"]) for r in scenes]]
    out.append(_md_table(header, [[TIMING_KEYS[k], *[r.get(k) for r in scenes]]
                                  for k in REAL_MODULES]))  # fmt: skip
    out += ["", "Status: " + "; ".join(f"{r['scene']}: {r['status']}" for r in scenes)]
    if latency:
        out += [
            "",
            "The simulated time charges the modelled modules from `configs/sensor/"
            "latency.yaml`: " + ", ".join(f"{k} = {v}" for k, v in latency.items()) + ".",
        ]
    return out


def _copy_png(src: Path, dst: Path, files: dict[str, Path], name: str) -> str | None:
    if not src.is_file():
        return None
    files[name] = atomic_write_bytes(dst, src.read_bytes())
    return name


def _put_png(png: bytes | None, fig_dir: Path, name: str, alt: str, files: dict[str, Path]
             ) -> list[str]:  # fmt: skip
    """Write ``png`` (if any) as ``fig_dir/<name>.png`` into ``files``; the page's image lines."""
    if png is None:
        return []
    files[name] = atomic_write_bytes(fig_dir / f"{name}.png", png)
    return [f"![{alt}]({fig_dir.name}/{name}.png)", ""]


def build_results(
    root: str | os.PathLike[str],
    results_md: str | os.PathLike[str],
    command: str,
    experiments: Sequence[str] | None = None,
    timing_skip: int = TIMING_SKIP,
    n_resamples: int = 10_000,
    keep_from: str | os.PathLike[str] | None = None,
) -> Results:
    """The results page: every experiment under ``root/<experiment>/`` (the layout
    ``experiments.paper`` writes) into ``results_md`` (Markdown) and its figures into
    ``<results_md's folder>/results/``: the commit, the command, the seeds and the machine,
    Tables 1-3 with the paper's numbers beside ours, DoUT vs DoT, the learning curves, the D
    alignment probe, trajectories, and this project's own experiments, with paired bootstrap
    intervals for every comparison on the same seeds and Wilson intervals for success.

    With ``keep_from`` (an earlier results page, :mod:`experiments.page_sections`), the
    experiments that have no folder under ``root`` or are not in ``experiments`` keep that
    page's overview row, section, figures and problems, listed with the page they came from;
    the page then covers every experiment (those neither built nor kept are "not run")."""
    root = Path(root)
    md_path = Path(results_md)
    fig_dir = md_path.parent / "results"
    rel = fig_dir.name
    selected = list(experiments) if experiments is not None else list(RESULT_SECTIONS)
    kept = {n: k for n, k in (read_page(keep_from) if keep_from else {}).items()
            if n not in selected or not (root / n).is_dir()}  # fmt: skip
    # with an earlier page the page covers every experiment: built here, kept, or "not run"
    names = [n for n in dict.fromkeys([*selected, *(RESULT_SECTIONS if keep_from else ())])
             if n not in kept]  # fmt: skip
    problems: list[Problem] = []
    files: dict[str, Path] = {}
    data: dict[str, tuple[list[RunData], list[LearningData]]] = {}
    overview = {n: k.overview_row for n, k in kept.items()}
    for name in names:
        folder = root / name
        if not folder.is_dir():
            problems.append(Problem(str(folder), "missing", f"{name}: not run"))
            data[name] = ([], [])
            overview[name] = _md_row([f"`{name}`", RESULT_SECTIONS.get(name, ""), "0", "–", "–",
                                      "not run"])  # fmt: skip
            continue
        runs, learning, _, probs = load_runs([folder])
        probs += stale_jobs(folder)
        problems += probs
        data[name] = (runs, learning)
        done = sum(r.status == "ok" for r in runs) + len(learning)
        total = len(runs) + len(learning) + sum("no job folder" in p.message for p in probs
                                                if not runs)  # fmt: skip
        overview[name] = _md_row([f"`{name}`", RESULT_SECTIONS.get(name, ""), f"{done}/{total}",
                                  _seeds_of(runs, learning), _run_commits(folder), "ok" if not
                                  probs else f"{len(probs)} problems (below)"])  # fmt: skip
    head = ["# Results", "",
          "Generated by `python -m experiments.report --paper` (run by `python -m "
          "experiments.paper`); do not edit by hand: rerun the command.", "",
          f"- Commit: `{git_commit(Path(__file__).resolve().parents[1])}`",
          f"- Command: `{command}`", f"- Runs: `{root}`",
          *([KEPT_HEADER, *(kept[n].kept_line() for n in RESULT_SECTIONS if n in kept)]
            if kept else []),
          f"- Machine: {machine_info()}",
          "- Statistics: mean ± population std over episodes; success as k/n with its 95 % "
          "Wilson interval; Δ = row − reference over the episodes both have on the same "
          "seed (same world, start and target), mean with its 95 % paired bootstrap interval "
          "(BCa, scipy.stats.bootstrap); * marks an interval that excludes 0.",
          "- The worlds are this project's procedural simulator, not the paper's scenes, and the "
          "Proposer is the simulated one unless a section says otherwise: the paper's numbers "
          "stand beside ours for the layout and the direction of each effect, not as targets.",
          "", _md_table(["Experiment", "Paper", "jobs done", "seeds", "run at commit",
                         "status"], []),
          *(overview[n] for n in dict.fromkeys([*RESULT_SECTIONS, *names]) if n in overview),
          ""]  # fmt: skip
    md: list[str] = []  # the sections of the experiments in ``names``

    def have(name: str) -> bool:
        return name in names

    for name in ("first_search", "first_search_heldout"):
        if not have(name):
            continue
        runs = data[name][0]
        rows = table_first_search(runs)
        md += [SECTION_TITLES[name], "", _md_vs_paper(rows, PAPER_TABLE1), "",
               "Paired differences against GET (negative Δ path: the row's method is shorter):",
               "", md_comparisons(paired_comparisons(runs, lambda m, v: m == "get", "first",
                                                     n_resamples), "Method"), ""]  # fmt: skip
        md += _put_png(plot_bars(rows), fig_dir, f"bars_{name}", "first-time search", files)
        md += ["GET's decision cycles before the target was identified, by where their goal came "
               "from (the decision records' `goal_source`; the paper's modes are DoUT, the "
               "experienced tour and the coverage tour; `recovery` is shared by every method):",
               "", _md_goal_shares(table_goal_shares(runs, problems)), ""]  # fmt: skip
        if name == "first_search":  # the trajectories once, from the design seeds' table
            pics = []
            for r in runs:
                m, sc = _method_of(r), _scene_of(r)
                if m in ("get", "frontier_tsp"):
                    pic = f"trajectory_first_{sc}_{m}"
                    if _copy_png(r.path / "episode_0_0.png", fig_dir / f"{pic}.png", files, pic):
                        pics.append(f"![{sc} {m} seed 0]({rel}/{pic}.png)")
            md += ["Search trajectories (paper Fig. 3 a, b; seed 0):", "",
                   *(pics or ["_none_"]), ""]  # fmt: skip
    for name, part in (("repeated_search_same", "same"), ("repeated_search_changed", "changed")):
        if not have(name):
            continue
        runs = data[name][0]
        rows = table_repeated_search(runs, (part,))
        md += [SECTION_TITLES[name], "",
               _md_vs_paper(rows, PAPER_TABLE2[part], f"{part}_"), "",
               "Paired differences against GET over the episodes k >= 1:", "",
               md_comparisons(paired_comparisons(runs, lambda m, v: m == "get", "repeated",
                                                 n_resamples), "Method"), ""]  # fmt: skip
        if part == "changed":
            pics = []
            for r in runs:
                if _method_of(r) == "get":
                    nm = f"trajectory_changed_{_scene_of(r)}_get"
                    if _copy_png(r.path / "episode_0_1.png", fig_dir / f"{nm}.png", files, nm):
                        pics.append(f"![{_scene_of(r)} GET experienced]({rel}/{nm}.png)")
            md += ["Experienced search, changed task (paper Fig. 3 c, d; seed 0, k = 1):", "",
                   *(pics or ["_none_"]), ""]  # fmt: skip
    if have("module_timing"):
        runs = data["module_timing"][0]
        rows = table_module_timing(runs, timing_skip, problems)
        latency = next((dict((r.config or {}).get("sensor", {}).get("latency") or {})
                        for r in runs if r.config), {})  # fmt: skip
        md += [SECTION_TITLES["module_timing"], "",
               "The simulator does not run the paper's panoramic segmentation network or a "
               "language model over a network: those rows are modelled (a latency charged to "
               "the simulated time), and the paper's figure is shown without one of ours. "
               "Everything else below is measured on the machine above.", "",
               *_md_table3_vs_paper(rows, latency), ""]  # fmt: skip
    if have("dout_vs_dot"):
        learning = data["dout_vs_dot"][1]
        body = []
        for ld in learning:
            calls = _mapping(ld.summary.get("calls_per_decision_last_fifth"))
            conv = _mapping(ld.summary.get("tasks_to_convergence"))
            body.append([ld.label, calls.get("dout_learning_on"), calls.get("dot"),
                         conv.get("dout_learning_on"), conv.get("dot")])  # fmt: skip
        md += [SECTION_TITLES["dout_vs_dot"], "",
               _md_table(["Setting", "DoUT calls/decision (last fifth)",
                          "DoT calls/decision (last fifth)", "DoUT tasks to convergence",
                          "DoT tasks to convergence"], body) if body else "_No runs._", "",
               "Paper: DoUT stabilises after 3-4 tasks at 1 call per reasoning cycle, DoT after "
               "10-11 tasks at 4 calls.", "",
               "**Not a measurement.** Both sides are simulated: DoUT's convergence follows from "
               "the simulated proposer's `learning_rate` and format-error model, DoT's from "
               "`dot_config` (`critique_learning_rate`, `format_learning`, the critic's "
               "acceptance threshold `accept_tau`, `max_critic_rounds`); the calls at "
               "convergence are 1 and 1 + critic + summarizer by construction. The comparison "
               "shows that the loops behave as specified, not how a language model learns.",
               ""]  # fmt: skip
        md += _put_png(plot_learning(learning)[1], fig_dir, "calls_per_task", "calls per task",
                       files)  # fmt: skip
    if have("proposer_learning"):
        learning = data["proposer_learning"][1]
        md += [SECTION_TITLES["proposer_learning"], "",
               _md_learning(table_learning(learning)), "",
               "Paper (real models): cosine similarity 0.61-0.67 at iteration 4, rising to "
               "0.75-0.91 (gains 0.17-0.26). Here the profiles are simulated proposers "
               "(`proposer.score_noise` x `proposer.learning_rate`): how fast a curve rises is "
               "set by its learning rate, so the curves show the feedback loop working, not a "
               "model's ability.", ""]  # fmt: skip
        md += _put_png(plot_learning(learning)[0], fig_dir, "learning_curves", "learning curves",
                       files)  # fmt: skip
        probe = next((ld for ld in learning if ld.summary.get("probe_first")), None)
        md += ["### D alignment on one panorama (paper Fig. 5)", ""]
        if probe is None:
            md += ["_No probe in the runs._", ""]
        else:
            first = probe.summary["probe_first"]
            body = [["before DoUT (decision 0)", first.get("D"), first.get("cosine_similarity")]]
            for v, pr in sorted(_mapping(probe.summary.get("probe")).items()):
                body.append([f"{v}, after {pr.get('decision')} decisions", pr.get("D"),
                             pr.get("cosine_similarity")])  # fmt: skip
            body.append(["Evaluator's D*", first.get("D_star"), None])
            md += [f"Profile `{probe.label}`:", "",
                   _md_table(["", "D", "cosine(D, D*)"], body), "",
                   "Paper: D = {4, 5, 6, 7, 3, 8, 9, 10, 2, 1, 0} before, {4, 5, 6, 3, 7, 8, 9, "
                   "2, 1, 0, 10} after 15 iterations, D* = {4, 5, 6, 3, 7, 8, 2, 9, 1, 0, 10}. "
                   "The simulated proposer moves towards D* at its learning rate (not a "
                   "measurement).", ""]  # fmt: skip
    if have("ablation_weights"):
        runs = data["ablation_weights"][0]
        rows = table_ablation(runs)
        term_rows = [(seeds, r) for seeds, n in (("design", "first_search"),
                                               ("held-out", "first_search_heldout"))
                   if have(n) for r in table_term_changes(data[n][0], problems)]  # fmt: skip
        labels = weight_labels()
        body = [[SCENE_LABELS.get(r["scene"], r["scene"]), seeds, r["decisions"],
                 r["agree_recorded"], *[r[k] for k in r if k.startswith("off_")]]
                for seeds, r in term_rows]  # fmt: skip
        changes = [r for _, r in term_rows]
        offs = [k for k in (changes[0] if changes else {}) if k.startswith("off_")]
        md += [SECTION_TITLES["ablation_weights"], "",
               "How often each term changes GET's direction: the DoUT decisions of Table 1's "
               "GET runs (design and held-out seeds), re-scored with the paper's weights and "
               "with each term switched off "
               "(`experiments.rescore`, no new episodes). A column is the fraction of decisions "
               "whose top direction D*_0 differs from the paper's weights'; 'agree recorded' "
               "(the paper's weights against the recorded D*_0) checks the re-scoring.", "",
               _md_table(["Scene", "Table 1 seeds", "decisions", "agree recorded",
                          *[f"{labels.get('w_' + k[4:], k)} off" for k in offs]], body)
               if body else "_No complete GET runs of Table 1 to re-score._", "",
               "Episodes with each weight at the paper's value or 0 (λ1 order (Order(i)), λ2 "
               "safety (C_s), λ3 revisit (C_r), λ4 turn (C_d)); first-time search.", "",
               _md_ablation(rows), "",
               "Paired differences against the paper's weights:", "",
               md_comparisons(paired_comparisons(runs, lambda m, v: _is_paper_variant(v),
                                                 "first", n_resamples), "Weights"), ""]  # fmt: skip
        md += _put_png(plot_ablation(rows), fig_dir, "ablation_heatmap", "ablation heat map",
                       files)  # fmt: skip
    if have("gmm_fading"):
        runs = data["gmm_fading"][0]
        known, seeds = remembered_old_places(runs)
        none = _variant_is("fade_rate", "0.0")
        md += [SECTION_TITLES["gmm_fading"], "",
               "Repeated search for a target whose place is out of date (`run.move_target`): "
               "every episode looks for the same target from the same start, and from episode "
               "`run.move_from_episode` on it stands at one other place of its tag, at least "
               "`run.move_min_distance_m` away. Each fade rate against none "
               "(`memory.params.fade_rate`), over the moved target's episodes:", "",
               md_comparisons(paired_comparisons(runs, none, "moved", n_resamples),
                              "Fade rate"),
               "", "Tours of experienced search against no fading, over the same episodes. A "
               "faded component loses weight (and is dropped below "
               "`memory.params.prune_weight`), so fading changes an episode only through a "
               "later tour's targets or order (Eq. (1)). The weights are relative: a tour that "
               "searches every remembered place without finding the target fades them all "
               "alike and changes nothing, and only a tour that fades part of its targets can "
               "change the next episode.", "",
               *_md_fading_tours(tours_against(runs, none, "moved")),
               *(["", x] if (x := _md_tour_discount(runs)) else []),
               "", f"Seeds whose target was found at its old place before it moved, so that "
               f"the task map remembers that place (over the fade rates' jobs): {known} of "
               f"{seeds}. Only their tours can visit the old place"
               + (": here none can, and the comparison does not measure fading." if seeds and
                  not known else "."), ""]  # fmt: skip
    if have("proposer_ladder"):
        runs = data["proposer_ladder"][0]
        ladder = table_ladder(runs, problems)
        body = [[SCENE_LABELS.get(r["scene"], r["scene"]), r["label"], r["success"],
                 _avg_std(r["path_length_avg_m"], r["path_length_std_m"]),
                 _avg_std(r["time_avg_s"], r["time_std_s"]), r["spl"],
                 r["tau_proposer_to_oracle"], r["tau_ranked_to_oracle"], r["dout_decisions"],
                 r["status"]] for r in ladder]  # fmt: skip
        md += [SECTION_TITLES["proposer_ladder"], "",
               "GET with each rung as its Proposer (random, heading-only, simulated, oracle = "
               "upper bound from the simulator's ground truth). Kendall τ to the oracle's "
               "ranking at the same pose, mean over DoUT decisions (each record's `oracle`). "
               "Path and time are over all episodes: a failed one ends at the scene's "
               "`time_budget_s`, so a rung that mostly fails has a path set by the budget.",
               "", _md_table(["Scene", "Rung", "success [Wilson 95 %]", "path (m)", "time (s)",
                              "SPL", "τ(D, oracle)", "τ(D*, oracle)", "DoUT decisions",
                              "Status"], body) if body else "_No runs._", "",
               "The span the ladder must show (issue 19): the oracle's mean path at most half "
               "of random's, simulated's between them.", "",
               *_md_ladder_span(ladder_span(ladder)), "",
               "Paired differences against the heading-only rung (no model: the Evaluator "
               "alone):", "",
               md_comparisons(paired_comparisons(runs, _variant_is("proposer", "heading"),
                                                 "first", n_resamples), "Rung"), ""]  # fmt: skip
        md += _put_png(plot_ladder(ladder), fig_dir, "ladder_path_vs_tau",
                       "path length against Kendall τ to the oracle", files)  # fmt: skip
    if have("ablation_additions"):
        runs = data["ablation_additions"][0]
        md += [SECTION_TITLES["ablation_additions"], "",
               "Each addition beyond the paper toggled in turn (`+ablate=<name>`, "
               "`configs/ablate/`: an addition that is on switched off, one that is off "
               "switched on) against GET as configured (`none`). An addition stays if it "
               "shortens the mean path with an interval that excludes 0 on at least one scene.",
               "",
               md_comparisons(paired_comparisons(runs, _variant_is("ablate", "none"), "first",
                                                 n_resamples), "Toggled"), ""]  # fmt: skip
    sections = split_sections("\n".join(md))
    for n, k in kept.items():
        sections[n] = k.section
        problems += [Problem(*row) for row in k.problems]
        for pic in re.findall(rf"\]\({re.escape(rel)}/([\w.-]+\.png)\)", k.section):
            src, dst = Path(keep_from).parent / rel / pic, fig_dir / pic  # type: ignore[arg-type]
            if src.is_file() and src.resolve() != dst.resolve():
                _copy_png(src, dst, files, pic[:-4])
    body = [sections[n] + "\n" for n in dict.fromkeys([*RESULT_SECTIONS, *names])
            if n in sections]  # fmt: skip
    rank = {n: i for i, n in enumerate(dict.fromkeys([*RESULT_SECTIONS, *names]))}
    problems.sort(key=lambda p: rank.get(experiment_of(p.path) or "", len(rank)))
    problem_rows = [[_under(p.path, root), p.kind, p.message] for p in problems]
    text = "\n".join([*head, *body, MISSING_TITLE, "",
                      _md_table(["Path", "Kind", "Message"], problem_rows) if problems
                      else "Nothing missing: every run is complete."]) + "\n"  # fmt: skip
    atomic_write_text(md_path, text)
    return Results(md_path, text, problems, files)


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``python -m experiments.report <dirs...> --out <dir>``."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("paths", nargs="*", help="run, multirun or dout_learning folders")
    ap.add_argument("--out", help="folder for report.md, CSVs and PNGs (with --paper: "
                    "default <paper>/report)")  # fmt: skip
    ap.add_argument(
        "--paper",
        metavar="ROOT",
        help="the results page over ROOT/<experiment>/ (experiments.paper's layout)",
    )
    ap.add_argument(
        "--results",
        default="docs/results.md",
        help="with --paper: the results page (its figures go to <folder>/results/)",
    )
    ap.add_argument("--experiments", help="with --paper: comma-separated experiments (default "
                    "all)")  # fmt: skip
    ap.add_argument("--command", help="with --paper: the command stated on the page")
    ap.add_argument("--keep-from", metavar="PAGE", help="with --paper: an earlier results "
                    "page; experiments without runs under ROOT keep its sections")  # fmt: skip
    ap.add_argument("--timing-skip", type=int, default=TIMING_SKIP,
                    help="decisions left out at the start of each episode in Table 3")  # fmt: skip
    ap.add_argument("--allow-missing", action="store_true",
                    help="exit 0 even when runs are missing, partial or unreadable")  # fmt: skip
    args = ap.parse_args(argv)
    if args.paper:
        names = args.experiments.split(",") if args.experiments else None
        cmd = args.command or "python -m experiments.report " + " ".join(
            sys.argv[1:] if argv is None else argv)  # fmt: skip
        if args.keep_from:
            try:
                read_page(args.keep_from)
            except (OSError, ValueError) as e:  # unreadable, or not a results page
                print(f"report: --keep-from: {e}", file=sys.stderr)
                return 1
        res = build_results(args.paper, args.results, cmd, names, args.timing_skip,
                            keep_from=args.keep_from)  # fmt: skip
        folders = [Path(args.paper) / n for n in (names or RESULT_SECTIONS)]
        rep = build_report(
            [f for f in folders if f.is_dir()] or [args.paper],
            args.out or Path(args.paper) / "report",
            args.timing_skip,
        )
        print(f"results: {res.path}")
        print(f"report: {rep.files['report']}")
        probs = list({(p.path, p.message): p for p in res.problems + rep.problems}.values())
        return exit_status(probs, bool(rep.runs or rep.learning), args.allow_missing)
    if not args.paths or not args.out:
        ap.error("give run folders and --out, or --paper ROOT")
    rep = build_report(args.paths, args.out, timing_skip=args.timing_skip)
    print(f"report: {rep.files['report']}")
    print(f"{len(rep.runs)} search runs, {len(rep.learning)} learning folders, "
          f"{len(rep.rescore)} rescore folders")  # fmt: skip
    return exit_status(rep.problems, bool(rep.runs or rep.learning or rep.rescore),
                       args.allow_missing)  # fmt: skip


def exit_status(problems: Sequence[Problem], any_data: bool, allow_missing: bool) -> int:
    """The command's exit status: 1 without any data, 2 with missing, partial, unreadable or
    stale inputs (each printed to stderr) unless ``allow_missing``, else 0."""
    for p in problems:
        print(f"  {p.kind}: {p.path}: {p.message}", file=sys.stderr)
    if not any_data:
        return 1
    if problems and not allow_missing:
        print(f"report: {len(problems)} missing, partial, unreadable or stale inputs (listed "
              "above); --allow-missing to accept them", file=sys.stderr)  # fmt: skip
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
