"""DoUT learning curves: the decision loop with the simulated proposer over a recorded sequence.

    python -m experiments.dout_learning                      # synthetic sequence, defaults
    python -m experiments.dout_learning sequence.path=run.npz out_dir=outputs/dout_run1
    python -m experiments.dout_learning proposer.score_noise=0.3 sequence.num_tasks=40
    python -m experiments.dout_learning proposer=gpt-4o-mini sequence.images=true  # a real VLM

For each variant (in-context learning on / off; for a real or replayed model "off" means no
Evaluator feedback in its prompt) it runs :func:`get_jax.dout.loop.dout_decide`
over every decision of the sequence (``get_jax/dout/sequence.py`` format; without
``sequence.path`` a procedural sequence is generated and saved beside the results, marked
synthetic) and writes into ``out_dir``:

- ``learning_curve.csv``: per decision and variant: task, cosine similarity and Kendall's tau
  between D and D* (paper definitions; empty on a fallback), calls, retries, fallback reason;
- ``learning_curve.png``: both metrics over decisions (rolling mean), learning on vs off
  (paper Fig. 6 shape);
- ``calls_per_task.csv`` / ``calls_per_task.png``: model calls per decision per task, DoUT vs the
  DoT baseline (paper Fig. 4 shape), with tasks to convergence;
- ``probe_propositions.csv`` (simulated proposer): one panorama (``probe_decision``) ranked by
  the proposer every ``probe_every`` decisions, with the Evaluator's D* (paper Fig. 5);
- ``records_<variant>.jsonl`` (DoUT) and ``records_dot.jsonl``: the full per-decision records;
- ``summary.json``: early/late means, tasks to convergence, the sequence's provenance.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from get_jax.dout.criteria import format_propositions
from get_jax.dout.dot import (
    ChatDoTRoles,
    DoTConfig,
    SimulatedDoTConfig,
    SimulatedDoTRoles,
    dot_decide,
    tasks_to_convergence,
)
from get_jax.dout.evaluator import Evaluator
from get_jax.dout.factory import make_proposer
from get_jax.dout.loop import LoopConfig, dout_decide
from get_jax.dout.metrics import cosine_similarity, kendall_tau
from get_jax.dout.protocol import FeedbackMemory
from get_jax.dout.sequence import DecisionSequence, synthetic_sequence, task_boundaries
from get_jax.dout.simulated import SimulatedProposer, SimulatedProposerConfig
from get_jax.io import atomic_write_bytes, atomic_write_text

# absolute, so the installed console script finds the configs from any directory
CONFIGS = str(Path(__file__).resolve().parents[1] / "configs")

VARIANTS = {"learning_on": True, "learning_off": False}


def _load_sequence(cfg: Mapping[str, Any], out_dir: Path) -> tuple[DecisionSequence, np.ndarray]:
    s = cfg["sequence"]
    if s.get("path"):
        seq = DecisionSequence.load(s["path"])
        dpt = int(s.get("decisions_per_task") or 0)
        # Tasks of a recorded sequence: its task_index changes mark task boundaries.
        if dpt > 0 and len(seq.tasks) == 1:
            tasks = task_boundaries(dpt, seq.num_decisions)
        else:
            tasks = np.concatenate([[0], np.cumsum(np.diff(seq.task_index) != 0)])
        return seq, tasks
    seq = synthetic_sequence(
        int(s["seed"]),
        int(s["num_tasks"]),
        int(s["decisions_per_task"]),
        str(s["scene"]),
        images=bool(s.get("images", False)),
    )
    seq.save(out_dir / "sequence.npz")
    return seq, task_boundaries(int(s["decisions_per_task"]), seq.num_decisions)


def _rolling(x: np.ndarray, w: int) -> np.ndarray:
    out = np.full(x.shape, np.nan)
    for i in range(len(x)):
        win = x[max(0, i - w + 1) : i + 1]
        if np.isfinite(win).any():
            out[i] = np.nanmean(win)
    return out


def _png(fig: Any) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120, bbox_inches="tight")
    return buf.getvalue()


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
    atomic_write_text(path, buf.getvalue())


def _make_proposer(
    cfg: Mapping[str, Any],
    kind: str,
    prop_cfg: SimulatedProposerConfig | None,
    mem_cfg: dict[str, Any],
    learning: bool,
) -> tuple[Any, FeedbackMemory]:
    """Simulated: its own learning switch. Any other profile (a real or replayed model):
    "learning off" means no Evaluator feedback in the prompt (memory of 0 rankings)."""
    if kind == "simulated":
        assert prop_cfg is not None
        return (
            SimulatedProposer(dataclasses.replace(prop_cfg, learning=learning)),
            FeedbackMemory(**mem_cfg),
        )
    mem = dict(mem_cfg)
    if not learning:
        mem["max_evaluations"] = 0
    return make_proposer(cfg["proposer"]), FeedbackMemory(**mem)


def _make_dot_roles(
    cfg: Mapping[str, Any], kind: str, prop_cfg: SimulatedProposerConfig | None
) -> Any:
    dc = dict(cfg.get("dot_config", {}))
    if kind == "simulated":
        assert prop_cfg is not None
        return SimulatedDoTRoles(
            SimulatedDoTConfig(
                proposer=dataclasses.replace(prop_cfg, learning=False),
                critique_learning_rate=float(dc.get("critique_learning_rate", 0.3)),
                format_learning=float(dc.get("format_learning", 0.85)),
                accept_tau=float(dc.get("accept_tau", 0.85)),
            )
        )
    if kind == "openai":
        return ChatDoTRoles(make_proposer(cfg["proposer"]))
    return None  # a replayed cassette holds DoUT replies only


def _probe(
    proposer: SimulatedProposer,
    evaluator: Evaluator,
    seq: DecisionSequence,
    t_probe: int,
    variant: str,
    decision: int,
) -> dict[str, Any]:
    """The paper's Fig. 5: the same panorama ranked after ``decision`` iterations, with D*."""
    d = proposer.ranking(seq.task(t_probe), seq.observation(t_probe))
    inputs = evaluator.make_inputs(d, seq.segments(t_probe))
    d_star = [int(i) for i in evaluator.evaluate(inputs).ranking]
    return {
        "variant": variant,
        "decision": decision,
        "D": format_propositions(d),
        "D_star": format_propositions(d_star),
        "cosine_similarity": cosine_similarity(d, d_star),
        "kendall_tau": kendall_tau(d, d_star),
    }


def run_learning(cfg: Mapping[str, Any]) -> dict[str, Any]:
    """Run the experiment described by ``cfg`` (the composed ``dout_learning`` config as a dict)."""
    out_dir = Path(cfg["out_dir"])
    out_dir.mkdir(parents=True, exist_ok=True)
    seq, tasks = _load_sequence(cfg, out_dir)
    simulated = cfg["proposer"].get("kind", "simulated") == "simulated"
    prop_cfg = SimulatedProposerConfig.from_config(cfg["proposer"]) if simulated else None
    evaluator = Evaluator.from_config(cfg["evaluator"])
    loop_cfg = LoopConfig.from_config(cfg.get("loop", {}))
    mem_cfg = dict(cfg.get("memory", {}))
    n_dec = seq.num_decisions

    kind = str(cfg["proposer"].get("kind", "simulated"))
    probe_every = int(cfg.get("probe_every", 5))
    probe_t = int(cfg.get("probe_decision", 0))
    rows: list[dict[str, Any]] = []
    probe_rows: list[dict[str, Any]] = []
    curves: dict[str, dict[str, np.ndarray]] = {}
    calls_by: dict[str, np.ndarray] = {}
    for variant in cfg.get("variants", list(VARIANTS)):
        if variant not in VARIANTS:
            raise ValueError(f"unknown variant {variant!r}; expected one of {list(VARIANTS)}")
        proposer, memory = _make_proposer(cfg, kind, prop_cfg, mem_cfg, VARIANTS[variant])
        recs = []
        for t in range(n_dec):
            if isinstance(proposer, SimulatedProposer) and t % probe_every == 0:
                probe_rows.append(_probe(proposer, evaluator, seq, probe_t, variant, t))
            res = dout_decide(
                proposer,
                evaluator,
                seq.task(t),
                seq.observation(t),
                seq.segments(t),
                memory,
                loop_cfg,
            )
            recs.append(res.record.to_dict())
        lines = "\n".join(json.dumps(r) for r in recs) + "\n"
        atomic_write_text(out_dir / f"records_{variant}.jsonl", lines)
        cos = np.array(
            [np.nan if r["cosine_similarity"] is None else r["cosine_similarity"] for r in recs]
        )
        tau = np.array([np.nan if r["kendall_tau"] is None else r["kendall_tau"] for r in recs])
        curves[variant] = {"cosine": cos, "tau": tau}
        calls_by[f"dout_{variant}"] = np.array([r["calls"] for r in recs], np.float64)
        for t, r in enumerate(recs):
            rows.append(
                {
                    "variant": variant,
                    "decision": t,
                    "task": int(tasks[t]),
                    "cosine_similarity": ""
                    if r["cosine_similarity"] is None
                    else r["cosine_similarity"],
                    "kendall_tau": "" if r["kendall_tau"] is None else r["kendall_tau"],
                    "calls": r["calls"],
                    "retries": r["retries"],
                    "fallback_reason": r["fallback_reason"] or "",
                }
            )

    _write_csv(out_dir / "learning_curve.csv", rows)

    if probe_rows:
        _write_csv(out_dir / "probe_propositions.csv", probe_rows)
    roles = _make_dot_roles(cfg, kind, prop_cfg) if cfg.get("dot", True) else None
    if roles is not None:
        dc = dict(cfg.get("dot_config", {}))
        dot_cfg = DoTConfig(
            max_critic_rounds=int(dc.get("max_critic_rounds", 3)),
            max_mandatory_retries=loop_cfg.max_mandatory_retries,
        )
        drecs = [
            dot_decide(roles, seq.task(t), seq.observation(t), dot_cfg).to_dict()
            for t in range(n_dec)
        ]
        atomic_write_text(
            out_dir / "records_dot.jsonl", "\n".join(json.dumps(r) for r in drecs) + "\n"
        )
        calls_by["dot"] = np.array([r["calls"] for r in drecs], np.float64)

    task_ids = np.unique(tasks)
    per_task = {k: [float(v[tasks == i].mean()) for i in task_ids] for k, v in calls_by.items()}
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["task", *per_task])
    for j, i in enumerate(task_ids):
        w.writerow([int(i) + 1, *[per_task[k][j] for k in per_task]])
    atomic_write_text(out_dir / "calls_per_task.csv", buf.getvalue())

    floors = {k: (4.0 if k == "dot" else 1.0) for k in calls_by}
    convergence = {k: tasks_to_convergence(v, tasks, floors[k]) for k, v in calls_by.items()}
    q = max(1, n_dec // 5)
    summary: dict[str, Any] = {
        "sequence": {
            "source": seq.source or str(cfg["sequence"].get("path")),
            "synthetic": seq.synthetic,
            "decisions": n_dec,
            "tasks": int(len(task_ids)),
        },
        "evaluator": evaluator.params.config(),
        "curves": {
            v: {
                f"{m}_{part}": float(np.nanmean(c[m][sl]))
                for m in ("cosine", "tau")
                for part, sl in (("first_fifth", slice(0, q)), ("last_fifth", slice(-q, None)))
            }
            for v, c in curves.items()
        },
        "calls_per_decision_last_fifth": {k: float(v[-q:].mean()) for k, v in calls_by.items()},
        "tasks_to_convergence": convergence,
        "proposer": {"kind": kind, "name": str(cfg["proposer"].get("name", kind))},
    }
    if probe_rows:
        summary["probe"] = {
            v: {k: r[k] for k in ("decision", "D", "D_star", "cosine_similarity")}
            for v in {r["variant"] for r in probe_rows}
            for r in [[x for x in probe_rows if x["variant"] == v][-1]]
        }
        summary["probe_first"] = {
            k: probe_rows[0][k] for k in ("decision", "D", "D_star", "cosine_similarity")
        }
    atomic_write_text(out_dir / "summary.json", json.dumps(summary, indent=2))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    smooth = int(cfg.get("smooth", 10))
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    for ax, (m, label) in zip(
        axes, (("cosine", "cosine similarity(D, D*)"), ("tau", "Kendall's tau(D, D*)")), strict=True
    ):
        for (v, c), color in zip(
            curves.items(), ("tab:blue", "tab:red", "tab:green"), strict=False
        ):
            ax.plot(c[m], ".", alpha=0.25, ms=3, color=color)
            ax.plot(
                _rolling(c[m], smooth),
                color=color,
                label=f"{v.replace('_', ' ')} (rolling {smooth})",
            )
        ax.set_xlabel("decision")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
    tag = " (synthetic sequence)" if seq.synthetic else ""
    fig.suptitle(f"DoUT with the simulated proposer{tag}")
    atomic_write_bytes(out_dir / "learning_curve.png", _png(fig))
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 3.8))
    for k, v in per_task.items():
        ax.plot(
            np.arange(1, len(v) + 1),
            v,
            marker="o",
            ms=3,
            label=f"{k} (converged at task {convergence[k]})",
        )
    ax.set_xlabel("task")
    ax.set_ylabel("model calls per decision")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    atomic_write_bytes(out_dir / "calls_per_task.png", _png(fig))
    plt.close(fig)
    return summary


def main() -> None:
    import hydra
    from omegaconf import DictConfig, OmegaConf

    from experiments.startup import check_or_exit, precheck

    groups = ("proposer", "evaluator", "loop")
    precheck("dout_learning", CONFIGS, "dout_learning", groups=groups)

    @hydra.main(config_path=CONFIGS, config_name="dout_learning", version_base=None)
    def _main(cfg: DictConfig) -> None:
        from experiments.logger import log_learning_run, make_logger

        check_or_exit("dout_learning", cfg, groups)
        resolved = OmegaConf.to_container(cfg, resolve=True)
        logger = make_logger(cfg.get("logger"), Path(cfg.out_dir), resolved)
        try:
            summary = run_learning(resolved)
            log_learning_run(logger, summary, Path(cfg.out_dir))
        finally:
            logger.close()
        print(json.dumps(summary, indent=2))
        print(f"wrote {Path(cfg.out_dir).resolve()}")

    _main()


if __name__ == "__main__":
    main()
