"""How this folder was made (run once at commit 894b3f5, before the criteria table, issue 21 §2).

    python tests/dout/data/recorded_v1/make_fixture.py

It writes, next to itself:

- ``run/sequence_0_0.npz``: a 12-decision ``DecisionSequence`` in the format of that commit
  (format_version 1), from ``synthetic_sequence(seed=11, num_tasks=2, decisions_per_task=6)``
  with three edits that exercise the Evaluator's special cases: decision 3 has S_cover = 0 on
  segments 0 and 1 (C_r = 0 by definition), decision 5 has identical inputs on segments 2 and 3
  (a tie when w_order = 0, broken by the Proposer's order), decision 8 has no obstacle at all
  (d_i = +inf);
- ``run/decisions_0_0.jsonl``: one reasoning record per decision (the Evaluator of that commit
  with the paper's weights; decisions 4 and 9 are fallbacks to the default order, decision 7 a
  reasoning decision overridden by coverage), interleaved with non-reasoning records;
- ``expected.json``: the figures of that commit: ``experiments.rescore`` on ``run/`` under two
  settings (metrics and the sha256 of ``rescore.csv``), the report's rescore table built from
  those outputs, and the batched kernels' scores, rankings and top-1 choices under six weight
  vectors (the scores as the sha256 of their little-endian float32 bytes).

``tests/dout/test_recorded_fixture.py`` checks that the code of today reproduces every figure.
The script uses the API of commit 894b3f5 and is kept as the record of how the files were made.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import tempfile
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from experiments import rescore as rs
from experiments.report import build_report
from get_jax.dout.criteria import default_order
from get_jax.dout.evaluator import (
    AdvisoryInputs,
    Evaluator,
    EvaluatorParams,
    EvaluatorSpec,
    order_from_propositions,
    rank_batch,
    score_batch,
    top1_batch,
)
from get_jax.dout.sequence import DecisionSequence, synthetic_sequence

HERE = Path(__file__).resolve().parent
N = 11
SEP = (",", ":")
SETTINGS = {
    "paper_dirichlet": "--weights 40 --seed 0".split(),
    "other_grid": "--sampler grid --levels 2 --reference 1.0,5.0,2.0,0.5 --d-safe-m 0.7".split(),
}


def make_sequence() -> DecisionSequence:
    seq = synthetic_sequence(seed=11, num_tasks=2, decisions_per_task=6)
    d = seq.obstacle_distance_m.copy()
    cover, overlap = seq.cover_area_m2.copy(), seq.overlap_area_m2.copy()
    yaw = seq.segment_yaw_rad.copy()
    cover[3, :2] = 0.0
    overlap[3, :2] = 0.0
    for a in (d, cover, overlap, yaw):
        a[5, 3] = a[5, 2]
    d[8, :] = np.inf
    return DecisionSequence(
        class_histogram=seq.class_histogram,
        obstacle_distance_m=d,
        cover_area_m2=cover,
        overlap_area_m2=overlap,
        segment_yaw_rad=yaw,
        prev_heading_rad=seq.prev_heading_rad,
        task_index=seq.task_index,
        class_names=seq.class_names,
        tasks=seq.tasks,
        synthetic=True,
        source=seq.source + "; edited by tests/dout/data/recorded_v1/make_fixture.py",
    )


def write_run(run: Path, seq: DecisionSequence) -> list[list[int]]:
    run.mkdir(parents=True, exist_ok=True)
    seq.save(run / "sequence_0_0.npz")
    rng = np.random.default_rng(5)
    ev = Evaluator()
    lines, used_all = [], []
    for t in range(seq.num_decisions):
        fallback = t in (4, 9)
        used = list(default_order(N)) if fallback else rng.permutation(N).tolist()
        s = seq.segments(t)
        e = ev.evaluate(
            ev.make_inputs(used, s.obstacle_distance_m, s.cover_area_m2, s.overlap_area_m2,
                           s.segment_yaw_rad, s.prev_heading_rad)
        )  # fmt: skip
        found = t % 4 != 2
        seg = int(e.ranking[t % 2]) if found else None
        rec = {
            "decision": 2 * t + 1,
            "mode": "reasoning",
            "dout": {
                "decision_id": t,
                "propositions": None if fallback else used,
                "used_order": used,
                "fallback_reason": "mandatory_retries_exhausted:format" if fallback else None,
                "evaluation": e.to_dict(),
                "ranking": [int(i) for i in e.ranking],
            },
            "local_target": {"found": found, "segment": seg},
        }
        if t == 7:
            rec = {"decision": 2 * t + 1, "mode": "coverage", "reasoning": rec}
        lines.append(json.dumps({"decision": 2 * t, "mode": "approach"}, separators=SEP))
        lines.append(json.dumps(rec, separators=SEP))
        used_all.append(used)
    (run / "decisions_0_0.jsonl").write_text("\n".join(lines) + "\n")
    return used_all


def rescore_figures(run: Path, tmp: Path) -> dict:
    out: dict = {}
    for name, extra in SETTINGS.items():
        dest = tmp / name
        assert rs.main([str(run), "--out", str(dest), *extra]) == 0
        doc = json.loads((dest / "rescore.json").read_text())
        csv_text = (dest / "rescore.csv").read_text()
        rep = build_report([dest], tmp / f"report_{name}")
        rows = [{k: v for k, v in r.items() if k != "folder"} for r in rep.tables["rescore"]]
        out[name] = {
            "argv": extra,
            "rescore_csv_sha256": hashlib.sha256(csv_text.encode()).hexdigest(),
            "reference": doc["reference"],
            "num_weights": doc["num_weights"],
            "report_rescore_rows": rows,
        }
    return out


def batched_figures(seq: DecisionSequence, used: list[list[int]]) -> dict:
    rng = np.random.default_rng(9)
    weights = rng.uniform(0.0, 8.0, (6, 4)).astype(np.float32)
    weights[1] = rs.PAPER_WEIGHTS
    weights[2, 0] = 0.0  # ties in decision 5
    d_safe = rng.uniform(0.5, 1.5, 6).astype(np.float32)
    params = EvaluatorParams.stack(weights, d_safe)
    x = AdvisoryInputs(
        order=jnp.asarray(order_from_propositions(np.asarray(used))),
        obstacle_distance_m=jnp.asarray(seq.obstacle_distance_m),
        cover_area_m2=jnp.asarray(seq.cover_area_m2),
        overlap_area_m2=jnp.asarray(seq.overlap_area_m2),
        segment_yaw_rad=jnp.asarray(seq.segment_yaw_rad),
        prev_heading_rad=jnp.asarray(seq.prev_heading_rad),
    )
    spec = EvaluatorSpec(N)
    scores = np.ascontiguousarray(np.asarray(score_batch(spec, params, x), "<f4"))
    return {
        "weights": weights.tolist(),
        "d_safe_m": d_safe.tolist(),
        "scores_shape": list(scores.shape),
        "scores_f32_sha256": hashlib.sha256(scores.tobytes()).hexdigest(),
        "scores_sum": float(np.sum(scores.astype(np.float64))),
        "rank": np.asarray(rank_batch(spec, params, x)).tolist(),
        "top1": np.asarray(top1_batch(spec, params, x)).tolist(),
    }


def main() -> None:
    run = HERE / "run"
    shutil.rmtree(run, ignore_errors=True)
    seq = make_sequence()
    used = write_run(run, seq)
    with tempfile.TemporaryDirectory() as tmp:
        figures = {
            "made_at_commit": "894b3f5",
            "rescore": rescore_figures(run, Path(tmp)),
            "batched": batched_figures(seq, used),
        }
    (HERE / "expected.json").write_text(json.dumps(figures, separators=SEP) + "\n")


if __name__ == "__main__":
    main()
