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
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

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
    "label_points_ms": "panorama labelling",
    "segment_stats_ms": "semantic match",
    "model_ms": "model response",
    "trajectory_ms": "trajectory optimisation",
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
    kind: str  # "missing" | "partial" | "bad file" | "no data"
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
    """(scene, method, variant) -> runs; every seen scene x seen (method, variant) is a cell."""
    by: dict[tuple[str, str, str], list[RunData]] = {}
    mv: set[tuple[str, str]] = set()
    scenes: set[str] = set()
    for r in runs:
        s, m = _scene_of(r), _method_of(r)
        if s is None or m is None:
            continue
        by.setdefault((s, m, r.variant), []).append(r)
        mv.add((m, r.variant))
        scenes.add(s)
    order = {m: i for i, m in enumerate(_method_order(m for m, _ in mv))}
    out = {}
    for s in _scene_order(scenes):
        for m, v in sorted(mv, key=lambda x: (order[x[0]], x[1])):
            out[(s, m, v)] = by.get((s, m, v), [])
    return out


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


def table_repeated_search(runs: list[RunData]) -> list[dict[str, Any]]:
    """Paper Table 2: episodes with index >= 1, split by ``change_task`` (same / changed)."""
    rows = []
    repeated = [r for r in runs if _is_repeated(r)]
    for (scene, method, variant), rs in _cells(repeated).items():
        row: dict[str, Any] = {"scene": scene, "method": method, "variant": variant}
        notes = []
        for part, changed in (("same", False), ("changed", True)):
            eps = [
                e
                for r in rs
                for e in r.episodes
                if int(e["episode"]) >= 1 and bool(e.get("change_task", False)) == changed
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
                ("missing: " if len(notes) == 2 else "partial: ")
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
                r = next((r for r in rows
                          if r["scene"] == s and _label(r["method"], r["variant"]) == col), None)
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


def _md_table(header: list[str], rows: list[list[Any]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in rows:
        lines.append("| " + " | ".join(_fmt(x).replace("|", "\\|") for x in r) + " |")
    return "\n".join(lines)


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


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``python -m experiments.report <dirs...> --out <dir>``."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("paths", nargs="+", help="run, multirun or dout_learning folders")
    ap.add_argument("--out", required=True, help="folder for report.md, CSVs and PNGs")
    ap.add_argument("--timing-skip", type=int, default=TIMING_SKIP,
                    help="decisions left out at the start of each episode in Table 3")  # fmt: skip
    ap.add_argument("--allow-missing", action="store_true",
                    help="exit 0 even when runs are missing, partial or unreadable")  # fmt: skip
    args = ap.parse_args(argv)
    rep = build_report(args.paths, args.out, timing_skip=args.timing_skip)
    print(f"report: {rep.files['report']}")
    print(f"{len(rep.runs)} search runs, {len(rep.learning)} learning folders, "
          f"{len(rep.rescore)} rescore folders")  # fmt: skip
    return exit_status(rep.problems, bool(rep.runs or rep.learning or rep.rescore),
                       args.allow_missing)  # fmt: skip


def exit_status(problems: Sequence[Problem], any_data: bool, allow_missing: bool) -> int:
    """The command's exit status: 1 without any data, 2 with missing, partial or unreadable
    inputs (each printed to stderr) unless ``allow_missing``, else 0."""
    for p in problems:
        print(f"  {p.kind}: {p.path}: {p.message}", file=sys.stderr)
    if not any_data:
        return 1
    if problems and not allow_missing:
        print(f"report: {len(problems)} missing, partial or unreadable inputs (listed above); "
              "--allow-missing to accept them", file=sys.stderr)  # fmt: skip
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
