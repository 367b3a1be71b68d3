"""The Evaluator, the batched kernels, ``experiments.rescore`` and the report reproduce, to the
last bit, the figures recorded before the criteria table (``data/recorded_v1``, made by its
``make_fixture.py`` at commit 894b3f5): a sequence file of that format still loads, every
recorded evaluation is reproduced, and the rescore CSV, the report's rescore table and the
batched scores, rankings and top-1 choices are unchanged."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from experiments import rescore as rs
from experiments.report import build_report
from get_jax.dout.evaluator import (
    Evaluator,
    EvaluatorParams,
    EvaluatorSpec,
    order_from_propositions,
    rank_batch,
    score_batch,
    top1_batch,
)
from get_jax.dout.sequence import DecisionSequence

DATA = Path(__file__).resolve().parent / "data" / "recorded_v1"
RUN = DATA / "run"
EXPECTED = json.loads((DATA / "expected.json").read_text())


def _records() -> list[dict]:
    out = []
    for line in (RUN / "decisions_0_0.jsonl").read_text().splitlines():
        rec = json.loads(line)
        rec = rec.get("reasoning", rec)
        if "dout" in rec:
            out.append(rec["dout"])
    return out


def test_sequence_of_the_old_format_loads() -> None:
    seq = DecisionSequence.load(RUN / "sequence_0_0.npz")
    assert seq.num_decisions == 12 and seq.num_segments == 11
    assert np.all(seq.cover_area_m2[3, :2] == 0) and np.all(np.isinf(seq.obstacle_distance_m[8]))
    assert seq.segment_yaw_rad[5, 2] == seq.segment_yaw_rad[5, 3]


def test_recorded_evaluations_are_reproduced_exactly() -> None:
    seq = DecisionSequence.load(RUN / "sequence_0_0.npz")
    recs = _records()
    assert len(recs) == seq.num_decisions
    ev = Evaluator()
    for t, rec in enumerate(recs):
        e = ev.evaluate(ev.make_inputs(rec["used_order"], seq.segments(t)))
        assert e.to_dict() == rec["evaluation"], f"decision {t}"


@pytest.mark.parametrize("setting", sorted(EXPECTED["rescore"]))
def test_rescore_and_report_figures_are_unchanged(setting: str, tmp_path: Path) -> None:
    want = EXPECTED["rescore"][setting]
    out = tmp_path / "rescore"
    assert rs.main([str(RUN), "--out", str(out), *want["argv"]]) == 0
    csv_text = (out / "rescore.csv").read_text()
    assert hashlib.sha256(csv_text.encode()).hexdigest() == want["rescore_csv_sha256"]
    doc = json.loads((out / "rescore.json").read_text())
    assert doc["reference"] == want["reference"] and doc["num_weights"] == want["num_weights"]
    rep = build_report([out], tmp_path / "report")
    rows = [{k: v for k, v in r.items() if k != "folder"} for r in rep.tables["rescore"]]
    assert rows == want["report_rescore_rows"]


def test_batched_scores_rankings_and_top1_are_unchanged() -> None:
    want = EXPECTED["batched"]
    seq = DecisionSequence.load(RUN / "sequence_0_0.npz")
    order = order_from_propositions(np.asarray([r["used_order"] for r in _records()]))
    w = np.asarray(want["weights"], np.float32)
    params = EvaluatorParams.stack(w, d_safe_m=want["d_safe_m"])
    x = seq.inputs.replace(order=order)
    spec = EvaluatorSpec(11)
    scores = np.ascontiguousarray(np.asarray(score_batch(spec, params, x), "<f4"))
    assert list(scores.shape) == want["scores_shape"]
    assert hashlib.sha256(scores.tobytes()).hexdigest() == want["scores_f32_sha256"]
    assert np.asarray(rank_batch(spec, params, x)).tolist() == want["rank"]
    assert np.asarray(top1_batch(spec, params, x)).tolist() == want["top1"]
