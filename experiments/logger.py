"""Experiment logging, chosen by the ``logger`` config group (``configs/logger/``).

- ``none`` (default): every method does nothing.
- ``wandb_offline``: ``wandb.init(mode="offline", dir=run_dir, config=resolved_config)``; the run
  folder ``<run_dir>/wandb/offline-run-*/`` is written without any network traffic: the binary
  log ``run-*.wandb`` (config, metrics, summary; upload it with ``wandb sync``) and
  ``files/resolved_config.yaml``, a plain copy of the config.
- ``wandb``: online; needs ``WANDB_API_KEY`` in the environment and fails at start-up without it.

Each Hydra job (one per multirun point) calls :func:`make_logger` once and so gets its own run,
with the job's resolved config attached; jobs of one sweep share the sweep folder's name as
their wandb group. Results files stay the source of truth: the logger only mirrors them.

Usage in a ``@hydra.main`` script::

    resolved = OmegaConf.to_container(cfg, resolve=True)
    run_dir = HydraConfig.get().runtime.output_dir
    with make_logger(cfg.logger, run_dir, resolved) as log:
        log.log({"path_length_m": 12.3}, step=0)
        log.summary({"success_rate": 1.0})
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

import yaml

from get_jax.io import atomic_write_text

KINDS = ("none", "wandb_offline", "wandb")


class Logger(Protocol):
    """What experiment scripts log through."""

    def log(self, metrics: Mapping[str, Any], step: int | None = None) -> None:
        """Scalars (or wandb media) at an integer step (episode, iteration)."""

    def log_table(self, key: str, columns: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
        """A table of ``rows`` under ``key`` (e.g. a paper table)."""

    def summary(self, metrics: Mapping[str, Any]) -> None:
        """Final values of the run (shown once per run, not per step)."""

    def log_image(self, key: str, path: str | os.PathLike[str], step: int | None = None,
                  caption: str | None = None) -> None:  # fmt: skip
        """A picture file (e.g. an episode's top-down PNG) under ``key``."""

    def log_files(self, name: str, kind: str, paths: Sequence[str | os.PathLike[str]]) -> None:
        """The run's result files as one artifact ``name`` of type ``kind``."""

    def close(self) -> None:
        """Finish the run; safe to call twice."""


class NullLogger:
    """``logger=none``: accepts everything, does nothing."""

    def log(self, metrics: Mapping[str, Any], step: int | None = None) -> None:
        pass

    def log_table(self, key: str, columns: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
        pass

    def summary(self, metrics: Mapping[str, Any]) -> None:
        pass

    def log_image(self, key: str, path: str | os.PathLike[str], step: int | None = None,
                  caption: str | None = None) -> None:  # fmt: skip
        pass

    def log_files(self, name: str, kind: str, paths: Sequence[str | os.PathLike[str]]) -> None:
        pass

    def close(self) -> None:
        pass

    def __enter__(self) -> NullLogger:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class WandbLogger:
    """A wandb run (``wandb_offline`` or ``wandb``); see :func:`make_logger`."""

    def __init__(self, run: Any) -> None:
        self.run = run  # wandb.sdk.wandb_run.Run
        self._closed = False

    @property
    def run_dir(self) -> Path:
        """The run's own folder (``.../wandb/offline-run-*`` or ``.../wandb/run-*``)."""
        return Path(self.run.dir).parent

    def log(self, metrics: Mapping[str, Any], step: int | None = None) -> None:
        self.run.log(dict(metrics), step=step)

    def log_table(self, key: str, columns: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
        import wandb

        self.run.log({key: wandb.Table(columns=list(columns), data=[list(r) for r in rows])})

    def summary(self, metrics: Mapping[str, Any]) -> None:
        self.run.summary.update(dict(metrics))

    def log_image(self, key: str, path: str | os.PathLike[str], step: int | None = None,
                  caption: str | None = None) -> None:  # fmt: skip
        import wandb

        self.run.log({key: wandb.Image(str(path), caption=caption)}, step=step)

    def log_files(self, name: str, kind: str, paths: Sequence[str | os.PathLike[str]]) -> None:
        import wandb

        art = wandb.Artifact(re.sub(r"[^\w.-]", "_", name)[:120], type=kind)
        for p in paths:
            if Path(p).is_file():
                art.add_file(str(p))
        self.run.log_artifact(art)

    def close(self, exit_code: int = 0) -> None:
        if self._closed:
            return
        self._closed = True
        import wandb

        self.run.finish(exit_code=exit_code)
        # finish() leaves the log in the wandb service's buffers until the process exits; a
        # joblib worker lives on after its job (and may be killed), so flush it now.
        wandb.teardown(exit_code)

    def __enter__(self) -> WandbLogger:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        self.close(0 if exc_type is None else 1)


def _get(cfg: Any, key: str, default: Any = None) -> Any:
    if cfg is None:
        return default
    if isinstance(cfg, Mapping):
        return cfg.get(key, default)
    return getattr(cfg, key, default)


def _hydra_names() -> tuple[str | None, str | None]:
    """(group, name) from the running Hydra job: the sweep (its folder's name, or
    ``GET_JOB_GROUP`` that experiments.paper sets to the experiment) and the job's swept values
    (``method=get,scene=campus``; the job number where nothing is swept)."""
    from experiments.progress import job_label

    try:
        from hydra.core.hydra_config import HydraConfig
        from hydra.types import RunMode

        hc = HydraConfig.get()
    except (ImportError, ValueError):  # ValueError: no Hydra job running
        return os.environ.get("GET_JOB_GROUP"), None
    label = job_label()
    if hc.mode == RunMode.MULTIRUN:
        return Path(hc.sweep.dir).name, label or f"{hc.job.name}-{hc.job.num}"
    return os.environ.get("GET_JOB_GROUP"), label or Path(hc.runtime.output_dir).name


def make_logger(
    cfg_logger: Any, run_dir: str | os.PathLike[str], resolved_config: Mapping[str, Any]
) -> NullLogger | WandbLogger:
    """The logger that ``cfg_logger`` (a ``configs/logger/*.yaml`` node, or None) asks for.

    ``run_dir`` is the job's output folder (wandb writes ``run_dir/wandb/``);
    ``resolved_config`` (a plain dict, e.g. ``OmegaConf.to_container(cfg, resolve=True)``) is
    attached to the run. Raises ``ValueError`` for an unknown kind and ``RuntimeError`` when
    ``wandb`` (online) has no ``WANDB_API_KEY``.
    """
    kind = _get(cfg_logger, "kind", "none")
    if kind not in KINDS:
        raise ValueError(f"logger.kind must be one of {KINDS}, got {kind!r}")
    if kind == "none":
        return NullLogger()
    if kind == "wandb" and not os.environ.get("WANDB_API_KEY"):
        raise RuntimeError(
            "logger=wandb logs online and needs WANDB_API_KEY in the environment; set it, or "
            "use logger=wandb_offline and upload later with `wandb sync <run_dir>/wandb/...`"
        )
    import wandb

    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    group, name = _hydra_names()
    settings = wandb.Settings(
        console="off",  # the job's own log file already has stdout
        silent=True,
        disable_git=True,
        save_code=False,
        x_disable_stats=True,  # no system-metrics sampler thread in every job
        x_disable_machine_info=True,
    )
    tags = _get(cfg_logger, "tags") or ()
    run = wandb.init(
        mode="offline" if kind == "wandb_offline" else "online",
        dir=str(run_dir),
        config=dict(resolved_config),
        project=_get(cfg_logger, "project") or "get_jax",
        entity=_get(cfg_logger, "entity"),
        group=_get(cfg_logger, "group") or group,
        name=_get(cfg_logger, "name") or name or run_dir.name,
        tags=list(tags),
        notes=_get(cfg_logger, "notes"),
        reinit="finish_previous",
        settings=settings,
    )
    # wandb keeps the config inside its binary .wandb log; a plain copy beside it is readable
    # without wandb (and is uploaded with the run's files by `wandb sync`).
    atomic_write_text(
        Path(run.dir) / "resolved_config.yaml",
        yaml.safe_dump(dict(resolved_config), sort_keys=False),
    )
    return WandbLogger(run)


DECISION_COLUMNS = ("episode", "decision", "time_s", "mode", "goal_x_m", "goal_y_m",
                    "cosine_similarity", "kendall_tau", "tau_ranked_to_oracle", "model_calls",
                    "cycle_ms")  # fmt: skip


def decision_rows(path: Path, episode: str) -> list[list[Any]]:
    """One table row per decision record of a ``decisions_<seed>_<k>.jsonl`` file."""
    import json

    rows = []
    for line in path.read_text().splitlines():
        if not line.strip():
            continue
        d = json.loads(line)
        dout = d.get("dout") or (d.get("reasoning") or {}).get("dout") or {}
        goal = d.get("goal_xy_m") or [None, None]
        rows.append([episode, d.get("decision"), d.get("time_s"), d.get("mode"), goal[0],
                     goal[1], dout.get("cosine_similarity"), dout.get("kendall_tau"),
                     (d.get("oracle") or {}).get("tau_ranked"), dout.get("calls"),
                     (d.get("wall_ms") or {}).get("cycle_ms")])  # fmt: skip
    return rows


def log_search_run(logger: Logger, summary: Mapping[str, Any], output_dir: Path) -> None:
    """Mirror a search job's results: per episode its scalars and its top-down picture, one
    table of every decision, the summary's scalars, and the result files as an artifact."""
    records = list(summary.get("records", []))
    out = Path(output_dir)
    rows: list[list[Any]] = []
    for i, rec in enumerate(records):
        logger.log({k: v for k, v in rec.items() if isinstance(v, int | float)}, step=i)
        seed, k = rec.get("seed", 0), rec.get("episode", 0)
        png = out / f"episode_{seed}_{k}.png"
        if png.is_file():
            logger.log_image("episode", png, step=i, caption=str(rec.get("label", png.stem)))
        dec = out / f"decisions_{seed}_{k}.jsonl"
        if dec.is_file():
            rows += decision_rows(dec, str(rec.get("label", f"seed{seed}/ep{k}")))
    if rows:
        logger.log_table("decisions", DECISION_COLUMNS, rows)
    logger.summary({k: v for k, v in summary.items() if isinstance(v, int | float)})
    files = [out / "episodes.jsonl", out / "summary.json", *sorted(out.glob("decisions_*.jsonl")),
             *sorted(out.glob("task_maps_seed*.json"))]  # fmt: skip
    logger.log_files(f"results-{out.name}", "search-results", files)


def log_learning_run(logger: Logger, summary: Mapping[str, Any], out_dir: Path) -> None:
    """Mirror an ``experiments.dout_learning`` job: its curves per decision, the plots, the
    summary's numbers and its files as an artifact."""
    import csv

    out = Path(out_dir)
    curve = out / "learning_curve.csv"
    if curve.is_file():
        with curve.open(newline="") as f:
            rows = list(csv.DictReader(f))
        if rows:
            cols = list(rows[0])
            logger.log_table("learning_curve", cols, [[r[c] for c in cols] for r in rows])
    for name in ("learning_curve", "calls_per_task"):
        if (out / f"{name}.png").is_file():
            logger.log_image(name, out / f"{name}.png")
    flat: dict[str, Any] = {}
    for key in ("calls_per_decision_last_fifth", "tasks_to_convergence"):
        for k, v in (summary.get(key) or {}).items():
            if isinstance(v, int | float):
                flat[f"{key}/{k}"] = v
    for v, c in (summary.get("curves") or {}).items():
        flat.update({f"curves/{v}/{k}": x for k, x in c.items() if isinstance(x, int | float)})
    logger.summary(flat)
    files = [p for p in sorted(out.iterdir()) if p.suffix in (".csv", ".json", ".jsonl")]
    logger.log_files(f"learning-{out.name}", "dout-learning", files)
