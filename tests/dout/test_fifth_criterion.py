"""A fifth advisory criterion, declared here and nowhere in the library, is picked up by the
Evaluator's scoring (single and batched), the config, the decision sequences, the rescore tool
(its CLI included) and the report, with no edit of those modules: the criteria table is the one
place a criterion is declared (``get_jax.dout.advisory``)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from experiments import rescore as rs
from experiments.report import build_report
from get_jax.dout import advisory as adv
from get_jax.dout.advisory import Criterion, InputField, Parameter
from get_jax.dout.evaluator import (
    Evaluator,
    EvaluatorParams,
    EvaluatorSpec,
    evaluate,
    order_from_propositions,
    score_batch,
    top1_batch,
)
from get_jax.dout.sequence import DecisionSequence, synthetic_sequence
from tests.dout._evaluator_ref import (
    PAPER_WEIGHTS,
    numpy_criteria,
    numpy_reference_ranking,
    numpy_reference_scores,
)

N = 11
# C_w,i = max(0, width_min - free width of sector i): narrow passages cost; its own input and
# its own parameter.
FREE_WIDTH = InputField("free_width_m", doc="free width of sector i at 3 m, m")
WIDTH_MIN = Parameter("width_min_m", 1.5, "the width below which a sector costs, m")
NARROW = adv.register(
    Criterion(
        "narrow",
        "C_w",
        (FREE_WIDTH,),
        lambda p, x: jnp.maximum(0.0, p["width_min_m"] - x.free_width_m),
        2.0,
        params=(WIDTH_MIN,),
        doc="avoid narrow passages: max(0, width_min - w_i)",
    )
)
TABLE = (*adv.CRITERIA, NARROW)
WEIGHTS5 = (*PAPER_WEIGHTS, 2.0)


def numpy_scores5(weights, d_safe, width_min, order, x) -> np.ndarray:
    """The paper's four terms (the NumPy port) plus w_5 max(0, width_min - w_i), float64."""
    base = numpy_reference_scores(
        tuple(weights[:4]), d_safe, order, x["obstacle_distance_m"], x["cover_area_m2"],
        x["overlap_area_m2"], x["segment_yaw_rad"], x["prev_heading_rad"],
    )  # fmt: skip
    narrow = np.maximum(0.0, width_min - np.asarray(x["free_width_m"], np.float64))
    return base + weights[4] * narrow


def sequence5(seed: int, t: int) -> DecisionSequence:
    seq = synthetic_sequence(seed=seed, num_tasks=1, decisions_per_task=t)
    width = np.random.default_rng(seed).uniform(0.3, 4.0, (t, N)).astype(np.float32)
    return DecisionSequence(
        class_histogram=seq.class_histogram,
        inputs=seq.inputs.replace(free_width_m=width),
        task_index=seq.task_index,
        class_names=seq.class_names,
        tasks=seq.tasks,
    )


def test_the_table_derives_names_keys_and_inputs() -> None:
    assert adv.weight_keys(TABLE)[-1] == "w_narrow"
    assert adv.config_keys(TABLE) == ("w_order", "w_safety", "w_revisit", "w_turn", "w_narrow",
                                      "d_safe_m", "width_min_m")  # fmt: skip
    assert [f.name for f in adv.table_inputs(TABLE)][-1] == "free_width_m"
    assert rs.metric_names(TABLE)[3:-1] == tuple(f"mean_rank_{c.name}" for c in TABLE)
    assert adv.resolve(["order", "narrow"]) == (adv.ORDER, NARROW)


def test_scoring_config_and_record_pick_it_up() -> None:
    ev = Evaluator.from_config(
        {
            "num_segments": N,
            "criteria": [c.name for c in TABLE],
            "w_narrow": 4.0,
            "width_min_m": 2.0,
            "nan_policy": "raise",
        }  # fmt: skip
    )
    assert ev.spec.criteria == TABLE and float(ev.params.w_narrow) == 4.0
    assert float(ev.params.width_min_m) == 2.0 and float(ev.params.w_safety) == 10.0
    rng = np.random.default_rng(0)
    seq = sequence5(0, 6)
    for t in range(6):
        props = rng.permutation(N)
        e = ev.evaluate(ev.make_inputs(props, seq.segments(t)))
        x = {k: v[t] for k, v in seq.inputs.values.items()}
        order = order_from_propositions(props)
        want = numpy_scores5((*PAPER_WEIGHTS, 4.0), 1.0, 2.0, order, x)
        np.testing.assert_allclose(e.scores, want, rtol=1e-5, atol=1e-4)
        np.testing.assert_allclose(e.narrow, np.maximum(0, 2.0 - x["free_width_m"]), atol=1e-6)
        assert "narrow" in e.to_dict() and e.ranking[0] == numpy_reference_ranking(want, order)[0]
    with pytest.raises(ValueError, match="free_width_m"):
        ev.make_inputs(props, synthetic_sequence(0, 1, 1).segments(0))  # no widths recorded
    with pytest.raises(ValueError, match="width_min_m must be finite"):
        EvaluatorParams.create(criteria=TABLE, width_min_m=float("inf"))


def test_sequences_keep_the_new_input(tmp_path: Path) -> None:
    seq = sequence5(3, 4)
    back = DecisionSequence.load(seq.save(tmp_path / "s.npz"))
    np.testing.assert_array_equal(back.free_width_m, seq.free_width_m)
    assert back.inputs.names == seq.inputs.names


def test_batched_scores_and_top1_pick_it_up() -> None:
    rng = np.random.default_rng(1)
    seq = sequence5(1, 9)
    order = order_from_propositions(np.stack([rng.permutation(N) for _ in range(9)]))
    x = jax.tree.map(jnp.asarray, seq.inputs.replace(order=order))
    spec = EvaluatorSpec(N, TABLE)
    weights = rng.uniform(0, 8, (6, 5)).astype(np.float32)
    width_min = rng.uniform(0.5, 3.0, 6).astype(np.float32)
    params = EvaluatorParams.stack(weights, TABLE, width_min_m=width_min)
    scores = np.asarray(score_batch(spec, params, x))
    top = np.asarray(top1_batch(spec, params, x))
    xs = {k: np.asarray(v) for k, v in seq.inputs.values.items()}
    for a in range(6):
        want = numpy_scores5(weights[a], 1.0, width_min[a], order, xs)
        np.testing.assert_allclose(scores[a], want, rtol=1e-5, atol=1e-4)
        p = jax.tree.map(lambda v, a=a: v[a], params)
        for b in range(9):
            r = evaluate(spec, p, jax.tree.map(lambda v, b=b: v[b], x))
            np.testing.assert_array_equal(scores[a, b], r.scores)  # bit for bit
            assert top[a, b] == int(r.ranking[0])


def _write_run(run: Path, seed: int, t: int) -> None:
    """A recorded run of the five-criteria Evaluator: its sequence and decision records."""
    run.mkdir(parents=True)
    seq = sequence5(seed, t)
    seq.save(run / f"sequence_{seed}_0.npz")
    ev = Evaluator(EvaluatorSpec(N, TABLE))
    rng = np.random.default_rng(seed)
    lines = []
    for k in range(t):
        d = rng.permutation(N).tolist()
        e = ev.evaluate(ev.make_inputs(d, seq.segments(k)))
        rec = {"dout": {"used_order": d, "evaluation": e.to_dict()},
               "local_target": {"found": True, "segment": int(e.ranking[k % 2])}}  # fmt: skip
        lines.append(json.dumps(rec))
    (run / f"decisions_{seed}_0.jsonl").write_text("\n".join(lines) + "\n")


def test_rescore_cli_and_report_pick_it_up(tmp_path: Path) -> None:
    _write_run(tmp_path / "run", seed=4, t=10)
    out = tmp_path / "rescore"
    names = ",".join(c.name for c in TABLE)
    argv = [str(tmp_path / "run"), "--out", str(out), "--criteria", names, "--weights", "60",
            "--width-min-m", "1.5"]  # fmt: skip
    assert rs.main(argv) == 0
    rows = list(csv.DictReader((out / "rescore.csv").open()))
    assert list(rows[0])[2:7] == list(adv.weight_keys(TABLE)) and "mean_rank_narrow" in rows[0]
    assert [r["kind"] for r in rows[:6]] == ["paper", "off_order", "off_safety", "off_revisit",
                                             "off_turn", "off_narrow"]  # fmt: skip
    doc = json.loads((out / "rescore.json").read_text())
    assert doc["criteria"] == [c.name for c in TABLE]
    assert doc["reference"]["w_narrow"] == 2.0 and doc["reference"]["width_min_m"] == 1.5
    assert doc["named"][0]["agree_recorded"] == 1.0  # the recorded D*_0, bit for bit

    # every metric against a NumPy port of the five-term Evaluator
    dec = rs.load_decisions([tmp_path / "run"])
    xs = {k: np.asarray(v) for k, v in dec.inputs.values.items()}
    weights, kinds = rs.weight_vectors(60, criteria=TABLE)
    res = rs.rescore(dec, weights, kinds, criteria=TABLE)
    ref_s = numpy_scores5(WEIGHTS5, 1.0, 1.5, dec.order, xs)
    ref_top = numpy_reference_ranking(ref_s, dec.order)[:, 0]
    c_s, c_r, c_d, _ = numpy_criteria(1.0, *(xs[k] for k in ("obstacle_distance_m",
                                      "cover_area_m2", "overlap_area_m2", "segment_yaw_rad",
                                      "prev_heading_rad")))  # fmt: skip
    crit = [dec.order, c_s, c_r, c_d, np.maximum(0.0, 1.5 - xs["free_width_m"])]
    t = np.arange(dec.num_decisions)
    for i in range(len(weights)):
        s = numpy_scores5(weights[i], 1.0, 1.5, dec.order, xs)
        r = numpy_reference_ranking(s, dec.order)
        top = r[:, 0]
        ranks = [np.mean(np.sum(c < c[t, top][:, None], axis=1)) for c in crit]
        want = [np.mean(top != ref_top), np.mean(top == dec.recorded_top),
                np.mean(top == dec.executed), *ranks,
                np.mean(np.argmax(r == ref_top[:, None], axis=1))]  # fmt: skip
        np.testing.assert_allclose(res.metrics[i], want, atol=1e-9, err_msg=kinds[i])

    rep = build_report([out], tmp_path / "report")
    assert not rep.problems, rep.problems
    paper = rep.tables["rescore"][0]
    assert paper["kind"] == "paper" and paper["w_narrow"] == 2.0
    assert paper["mean_rank_narrow"] == doc["named"][0]["mean_rank_narrow"]
    assert "w_narrow" in rep.markdown
    assert rep.files["rescore_weights"].read_bytes()[:4] == b"\x89PNG"
    assert "w_narrow" in (tmp_path / "report" / "rescore.csv").read_text().splitlines()[0]
