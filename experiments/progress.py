"""Progress lines of the experiment scripts, through :mod:`logging` (so Hydra writes them into
each job's ``<job>/<script>.log`` as well as to the console).

- :func:`job_position`: this job's place in its sweep, ``(k, N)`` (1-based), from
  ``GET_JOB=k/N`` (set by ``experiments.paper``) or from the running Hydra multirun (its job
  number and the size of the sweep its basic sweeper expands); ``None`` for a single run.
- :func:`job_label`: the job's name with its swept values (``GET_JOB_LABEL``, else the Hydra
  job's overrides without ``+experiment``), e.g. ``method=get,scene=campus``.
- :class:`Progress`: counts finished units (episodes, weight chunks, report inputs) and logs
  ``[label] job k of N: episode i of M, <what>; elapsed 1m 05s, about 3m 10s remaining``.
"""

from __future__ import annotations

import logging
import os
import time
from typing import Any

log = logging.getLogger("experiments.progress")


def format_duration(seconds: float | None) -> str:
    """``3h 02m``, ``4m 05s``, ``12s`` (``?`` for None)."""
    if seconds is None:
        return "?"
    s = max(0, int(round(seconds)))
    if s >= 3600:
        return f"{s // 3600}h {s % 3600 // 60:02d}m"
    if s >= 60:
        return f"{s // 60}m {s % 60:02d}s"
    return f"{s}s"


def _hydra() -> Any:
    try:
        from hydra.core.hydra_config import HydraConfig

        return HydraConfig.get()
    except (ImportError, ValueError):  # ValueError: no Hydra job running
        return None


def sweep_size(hc: Any) -> int | None:
    """The number of jobs of the running basic-sweeper multirun: its ``multirun.yaml`` (written
    by the sweeper before any job starts) expanded as the sweeper expands it (the command line's
    sweeps replace the config's ``params``). None if that cannot be worked out."""
    try:
        from pathlib import Path

        import yaml
        from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
        from hydra.core.override_parser.overrides_parser import OverridesParser

        mr = yaml.safe_load((Path(hc.sweep.dir) / "multirun.yaml").read_text())["hydra"]
        args = [f"{k}={v}" for k, v in ((mr.get("sweeper") or {}).get("params") or {}).items()]
        args += list((mr.get("overrides") or {}).get("task") or [])
        parsed = OverridesParser.create().parse_overrides(args)
        return sum(len(b) for b in BasicSweeper.split_arguments(parsed, None))
    except Exception:  # noqa: BLE001 - any sweep we cannot expand: unknown
        return None


def job_position() -> tuple[int, int] | None:
    """``(k, N)`` of this job in its sweep (module docstring), or None."""
    env = os.environ.get("GET_JOB", "")
    if "/" in env:
        k, n = env.split("/", 1)
        if k.isdigit() and n.isdigit():
            return int(k), int(n)
    hc = _hydra()
    if hc is None:
        return None
    from hydra.types import RunMode

    if hc.mode != RunMode.MULTIRUN:
        return None
    n = sweep_size(hc)
    return int(hc.job.num) + 1, n if n else 0


def job_label() -> str:
    """The job's swept values (module docstring); '' outside a job."""
    if os.environ.get("GET_JOB_LABEL"):
        return os.environ["GET_JOB_LABEL"]
    hc = _hydra()
    if hc is None:
        return ""
    ovs = [str(x) for x in hc.overrides.task if not str(x).startswith("+experiment=")]
    keys = {str(k).lstrip("+") for k in (hc.sweeper.get("params") or {})}
    swept = [o for o in ovs if o.split("=", 1)[0].lstrip("+") in keys] or ovs
    return ",".join(o.lstrip("+").split(".")[-1] if "=" not in o else
                    f"{o.split('=', 1)[0].lstrip('+').rsplit('.', 1)[-1]}={o.split('=', 1)[1]}"
                    for o in swept)  # fmt: skip


class Progress:
    """Logs finished units of a job with elapsed and remaining time (module docstring)."""

    def __init__(self, total: int, unit: str = "episode", logger: logging.Logger | None = None):
        self.total = int(total)
        self.unit = unit
        self.done = 0
        self.kept = 0  # units an earlier sitting finished (a resumed job): counted, not timed
        self.t0 = time.perf_counter()
        self.log = logger or log
        pos = job_position()
        label = job_label()
        where = f"job {pos[0]} of {pos[1] or '?'}" if pos else ""
        self.prefix = " ".join(x for x in (f"[{label}]" if label else "", where) if x)

    def elapsed_s(self) -> float:
        return time.perf_counter() - self.t0

    def keep(self, n: int) -> None:
        """``n`` units were finished by an earlier sitting (a resumed job)."""
        self.kept = max(0, min(int(n), self.total))

    def remaining_s(self) -> float | None:
        """Mean time per unit finished here times the units left (None before the first)."""
        if self.done == 0:
            return None
        return self.elapsed_s() / self.done * max(0, self.total - self.kept - self.done)

    def line(self, what: str = "", finished: bool = False) -> str:
        """The progress line; ``finished`` counts one more unit first."""
        if finished:
            self.done += 1
        i = min(self.kept + self.done + (0 if finished else 1), self.total)
        head = f"{self.prefix}: " if self.prefix else ""
        text = (f"{head}{self.unit} {i} of {self.total}" + (f", {what}" if what else "")
                + f"; elapsed {format_duration(self.elapsed_s())}")  # fmt: skip
        if finished or self.done:
            text += f", about {format_duration(self.remaining_s())} remaining"
        return text

    def update(self, what: str = "", finished: bool = False) -> None:
        self.log.info(self.line(what, finished))
