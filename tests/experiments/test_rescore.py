"""experiments/rescore.py: recorded decisions re-scored under many weights in one batched call,
checked against a NumPy port of the Evaluator (float64 scores, lexsort tie rule)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from experiments import rescore as rs
from get_jax.dout.evaluator import (
    Evaluator,
    EvaluatorParams,
    EvaluatorSpec,
    order_from_propositions,
)
from get_jax.dout.sequence import synthetic_sequence
from tests.dout._evaluator_ref import (
    numpy_criteria,
    numpy_reference_ranking,
    numpy_reference_scores,
)

T_PER_RUN = 12


def _write_run(run_dir: Path, seed: int, weights=rs.PAPER_WEIGHTS) -> dict[str, np.ndarray]:
    """A fake recorded GET run: a synthetic sequence plus decision records whose D* comes from
    the real Evaluator under ``weights``; some records are non-reasoning (no dout), some are
    reasoning decisions nested under a coverage record (a stall took over)."""
    run_dir.mkdir(parents=True, exist_ok=True)
    seq = synthetic_sequence(seed=seed, num_tasks=1, decisions_per_task=T_PER_RUN)
    rng = np.random.default_rng(seed)
    ev = Evaluator(params=EvaluatorParams.create(*weights))
    lines, used, executed = [], [], []
    for t in range(seq.num_decisions):
        d = rng.permutation(11).tolist()
        e = ev.evaluate(ev.make_inputs(d, seq.segments(t)))
        found = t % 4 != 3
        seg = int(e.ranking[t % 2]) if found else None  # sometimes the 2nd-ranked segment
        rec = {
            "decision": 2 * t,
            "mode": "reasoning",
            "dout": {"used_order": d, "propositions": d, "evaluation": e.to_dict()},
            "local_target": {"found": found, "segment": seg},
        }
        lines.append(json.dumps({"decision": 2 * t + 1, "mode": "approach"}))
        if t % 5 == 4:  # a stall overrode this reasoning decision with coverage: not executed
            rec = {"decision": 2 * t, "mode": "coverage", "reasoning": rec}
            seg = None
        lines.append(json.dumps(rec))
        used.append(d)
        executed.append(-1 if seg is None else seg)
    seq.save(run_dir / f"sequence_{seed}_0.npz")
    (run_dir / f"decisions_{seed}_0.jsonl").write_text("\n".join(lines) + "\n")
    return {"used": np.asarray(used), "executed": np.asarray(executed)}


def _numpy_metrics(dec: rs.RecordedDecisions, w: np.ndarray, d_safe: float = 1.0) -> np.ndarray:
    """The module's metrics for one weight vector, from the NumPy port."""
    x = dict(
        order=dec.order,
        obstacle_distance_m=dec.obstacle_distance_m,
        cover_area_m2=dec.cover_area_m2,
        overlap_area_m2=dec.overlap_area_m2,
        segment_yaw_rad=dec.segment_yaw_rad,
        prev_heading_rad=dec.prev_heading_rad,
    )

    def top(weights):
        s = numpy_reference_scores(tuple(weights), d_safe, **x)
        return s, numpy_reference_ranking(s, dec.order)

    _, r_w = top(w)
    _, r_ref = top(rs.PAPER_WEIGHTS)
    chosen, ref_top = r_w[:, 0], r_ref[:, 0]
    t = np.arange(len(chosen))
    c_s, c_r, c_d, _ = numpy_criteria(d_safe, **{k: v for k, v in x.items() if k != "order"})
    pos_ref = np.argmax(r_w == ref_top[:, None], axis=1)
    ranks = [dec.order[t, chosen]]
    for c in (c_s, c_r, c_d):
        ranks.append(np.sum(c < c[t, chosen][:, None], axis=1))
    has = dec.executed >= 0
    return np.array(
        [
            np.mean(chosen != ref_top),
            np.mean(chosen == dec.recorded_top),
            np.mean(chosen[has] == dec.executed[has]),
            *[np.mean(r) for r in ranks],
            np.mean(pos_ref),
        ]
    )


def test_metrics_match_numpy_port_and_reference_reproduces_records(tmp_path: Path) -> None:
    truth = [_write_run(tmp_path / "sweep" / str(i), seed=i) for i in range(2)]
    dec = rs.load_decisions([tmp_path / "sweep"])
    assert dec.num_decisions == 2 * T_PER_RUN and dec.num_segments == 11
    assert len(dec.sources) == 2
    np.testing.assert_array_equal(
        dec.order, order_from_propositions(np.concatenate([t["used"] for t in truth]))
    )
    np.testing.assert_array_equal(dec.executed, np.concatenate([t["executed"] for t in truth]))

    weights, kinds = rs.weight_vectors(64, seed=3)
    assert kinds[:5] == ["paper", "off_order", "off_safety", "off_revisit", "off_turn"]
    np.testing.assert_array_equal(weights[0], rs.PAPER_WEIGHTS)
    assert weights[2, 1] == 0 and weights[2, 0] == 2.5
    res = rs.rescore(dec, weights, kinds)
    assert res.chunks == 1 and res.metrics.shape == (64, len(rs.METRICS))
    paper = dict(zip(rs.METRICS, res.metrics[0], strict=True))
    assert paper["changed_vs_reference"] == 0.0
    assert paper["agree_recorded"] == 1.0  # the recorded D*_0 reproduced bit for bit
    assert paper["reference_choice_rank"] == 0.0
    for i in range(64):
        np.testing.assert_allclose(
            res.metrics[i], _numpy_metrics(dec, weights[i]), atol=1e-6, err_msg=kinds[i]
        )


def test_chunked_calls_give_the_same_metrics(tmp_path: Path) -> None:
    _write_run(tmp_path / "run", seed=5)
    dec = rs.load_decisions([tmp_path / "run"])
    weights, kinds = rs.weight_vectors(23, seed=1)
    whole = rs.rescore(dec, weights, kinds)
    chunked = rs.rescore(dec, weights, kinds, max_elements=7 * dec.num_decisions * 11)
    assert chunked.chunks == 4 and chunked.chunk_weights == 7  # 23 -> 4 x 7, last one padded
    np.testing.assert_array_equal(whole.metrics, chunked.metrics)


def test_cli_writes_csv_and_json(tmp_path: Path) -> None:
    _write_run(tmp_path / "a", seed=0)
    _write_run(tmp_path / "b", seed=1, weights=(2.5, 0.0, 3.0, 1.5))  # recorded without C_s
    (tmp_path / "a" / ".hydra").mkdir()
    (tmp_path / "a" / ".hydra" / "config.yaml").write_text(
        "evaluator:\n  w_order: 2.5\n  w_safety: 10.0\n  w_revisit: 3.0\n  w_turn: 1.5\n"
    )
    out = tmp_path / "out"
    argv = [str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(out), "--weights", "200"]
    assert rs.main(argv) == 0
    rows = list(csv.DictReader((out / "rescore.csv").open()))
    assert len(rows) == 200 and rows[0]["kind"] == "paper" and rows[5]["kind"] == "dirichlet"
    assert set(rows[0]) == {"index", "kind", *rs.WEIGHT_NAMES, *rs.METRICS}
    doc = json.loads((out / "rescore.json").read_text())
    assert doc["format_version"] == 1 and doc["num_weights"] == 200
    assert doc["num_decisions"] == 2 * T_PER_RUN
    assert [r["kind"] for r in doc["named"]] == [
        "paper", "off_order", "off_safety", "off_revisit", "off_turn",
    ]  # fmt: skip
    assert set(doc["metrics"]) == set(rs.METRICS) and set(doc["summary"]) == set(rs.METRICS)
    assert doc["sources"][0]["recorded_weights"]["w_safety"] == 10.0
    assert doc["sources"][1]["recorded_weights"] is None
    assert doc["timing"]["chunks"] == 1 and doc["timing"]["batched_call_ms"] > 0
    # run b was recorded with C_s off: the off_safety row reproduces its half of the records
    off_safety = doc["named"][2]
    assert off_safety["agree_recorded"] >= 0.5


def test_grid_sampler_covers_zero_and_twice_the_reference() -> None:
    w, kinds = rs.weight_vectors(sampler="grid", levels=3)
    assert len(w) == 5 + 3**4 and kinds[-1] == "grid"
    assert np.allclose(w[-1], 2 * np.asarray(rs.PAPER_WEIGHTS)) and (w[5] == 0).all()


def test_bad_inputs_are_named(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="no sequence_"):
        rs.load_decisions([tmp_path])
    with pytest.raises(FileNotFoundError, match="does not exist"):
        rs.load_decisions([tmp_path / "missing"])
    _write_run(tmp_path / "r", seed=0)
    dec_file = tmp_path / "r" / "decisions_0_0.jsonl"
    lines = dec_file.read_text().splitlines()
    dec_file.write_text("\n".join(lines[:-2]) + "\n")  # one reasoning record fewer
    with pytest.raises(ValueError, match="do not belong together"):
        rs.load_decisions([tmp_path / "r"])
    dec_file.unlink()
    with pytest.raises(FileNotFoundError, match="no decision records"):
        rs.load_decisions([tmp_path / "r"])
    with pytest.raises(ValueError, match="sampler"):
        rs.weight_vectors(10, sampler="sobol")
    with pytest.raises(ValueError, match="reference"):
        rs.weight_vectors(10, reference=(1.0, float("nan"), 0.0, 0.0))
    assert rs.main([str(tmp_path / "missing"), "--out", str(tmp_path / "o")]) == 2


def test_one_trace_for_new_weights_and_for_the_padded_last_chunk(tmp_path: Path, monkeypatch):
    import jax

    from get_jax.testing import TraceCounter

    _write_run(tmp_path / "run", seed=2)
    dec = rs.load_decisions([tmp_path / "run"])
    counter = TraceCounter(rs.rescore_weights_kernel)
    monkeypatch.setattr(rs, "rescore_weights", jax.jit(counter))
    limit = 8 * dec.num_decisions * 11
    for seed in (0, 1):  # new weight values, 3 chunks of 8 (the last one padded): one trace
        w, k = rs.weight_vectors(20, seed=seed)
        assert rs.rescore(dec, w, k, max_elements=limit).chunks == 3
    assert counter.count == 1


def test_one_call_composition_equals_prepare_then_weights(tmp_path: Path) -> None:
    import jax.numpy as jnp

    _write_run(tmp_path / "run", seed=3)
    dec = rs.load_decisions([tmp_path / "run"])
    spec = EvaluatorSpec(11)
    ref = EvaluatorParams.create(*rs.PAPER_WEIGHTS)
    x = dec.advisory_inputs()
    rec, exe = jnp.asarray(dec.recorded_top), jnp.asarray(dec.executed)
    w, _ = rs.weight_vectors(17, seed=2)
    p = EvaluatorParams.stack(w)
    one = np.asarray(rs.rescore_batch(spec, p, ref, x, rec, exe))
    two = np.asarray(rs.rescore_weights(spec, p, x, rs.rescore_prepare(spec, ref, x, rec, exe)))
    np.testing.assert_array_equal(one, two)
    assert one.shape == (17, len(rs.METRICS)) and one[0, 0] == 0  # the paper row: unchanged


def test_pooling_runs_recorded_under_different_weights_is_refused_unless_told(
    tmp_path: Path, caplog: pytest.LogCaptureFixture, capsys: pytest.CaptureFixture
) -> None:
    paper_w, no_safety = (2.5, 10.0, 3.0, 1.5), (2.5, 0.0, 3.0, 1.5)
    for name, seed, w in (("a", 0, paper_w), ("b", 1, no_safety)):
        _write_run(tmp_path / name, seed=seed, weights=w)
        (tmp_path / name / ".hydra").mkdir()
        (tmp_path / name / ".hydra" / "config.yaml").write_text(
            "evaluator:\n"
            + "".join(f"  {k}: {v}\n" for k, v in zip(rs.WEIGHT_NAMES, w, strict=True))
        )
    out = tmp_path / "out"
    both = [str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(out), "--weights", "20"]
    assert rs.main(both) == 2  # refused: it says which runs were recorded under which weights
    err = capsys.readouterr().err
    assert "2 different weight vectors" in err and "--pool-weights" in err
    assert str(tmp_path / "b") in err and "w_safety': 0.0" in err
    assert not out.exists()  # nothing written
    with caplog.at_level("WARNING", logger="experiments.rescore"):
        assert rs.main([*both, "--pool-weights"]) == 0
    assert "2 different weight vectors" in caplog.text and "w_safety': 0.0" in caplog.text
    doc = json.loads((out / "rescore.json").read_text())
    groups = doc["by_recorded_weights"]
    assert [g["recorded_weights"]["w_safety"] for g in groups] == [10.0, 0.0]
    assert [g["decisions"] for g in groups] == [T_PER_RUN, T_PER_RUN]
    named = [{r["kind"]: r for r in g["named"]} for g in groups]
    # within each group the row of its own recorded weights reproduces every record
    assert named[0]["paper"]["agree_recorded"] == 1.0
    assert named[1]["off_safety"]["agree_recorded"] == 1.0
    # the pool's figure is their mean over decisions
    pooled = doc["named"][0]["agree_recorded"]
    assert pooled == pytest.approx((1.0 + named[1]["paper"]["agree_recorded"]) / 2)
    caplog.clear()
    with caplog.at_level("WARNING", logger="experiments.rescore"):
        assert rs.main([str(tmp_path / "a"), "--out", str(out), "--weights", "20"]) == 0
    assert "different weight vectors" not in caplog.text
    assert json.loads((out / "rescore.json").read_text())["by_recorded_weights"] is None
