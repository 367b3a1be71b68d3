"""DoUT Evaluator: batched advisory scoring for ablation sweeps, and one decision's latency.

Batch: W = 10^4 weight vectors (l1..l4 and d_safe per vector) x T = 10^3 recorded decisions x
N = 11 segments = 1.1e8 segment scorings of Eq. merge_criteria in one jitted call, output
(W, T, N) float32. Ours: ``evaluator.score_batch_into``, which writes the scores into a donated
output buffer reused from call to call (a sweep over weight chunks, or repeated sweeps); the same
kernel with a fresh output (``score_batch``) is reported beside it: on the CPU, XLA's fresh
440 MB output costs ~0.3-0.5 s of page faults (4 KiB pages; NumPy asks the kernel for huge pages)
against ~0.1 s of scoring. There is no library peer; the reference is a NumPy port of the same
equations in the same run (float32, vectorised, the weight-independent C_r and C_d computed once
per decision, then the weighted sum per weight chunk of 500, a fresh output per call). Also
reported: the top-1 choice per (weight, decision) (``top1_batch``, what a sweep keeps) and the
full ranking D* (``rank_batch``) on a 10^3-weight slice.

Latency: one 11-segment decision (``evaluator.evaluate``: scores, sort, D*, C*) with a warm jit,
median of 500 calls, against the NumPy port (float64) of the paper's equations
(``tests/dout/_evaluator_ref.py``: scores + lexsort); the shell (``Evaluator.make_inputs`` and
``Evaluator.evaluate``, host NumPy in and out, one packed transfer) is reported beside it.

Bars: >= 1e7 segment scorings per second; <= 0.2 ms median per decision (jitted entry).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from benchmarks.common import median, setup, time_ms, write_result
from get_jax.dout.advisory import AdvisoryInputs
from get_jax.dout.evaluator import (
    Evaluator,
    EvaluatorParams,
    EvaluatorSpec,
    evaluate,
    order_from_propositions,
    rank_batch,
    score_batch,
    score_batch_into,
    top1_batch,
)
from tests.dout._evaluator_ref import numpy_reference_ranking, numpy_reference_scores

W, T, N = 10_000, 1_000, 11


def make_batch(rng: np.random.Generator, t: int, n: int) -> dict[str, np.ndarray]:
    props = np.stack([rng.permutation(n) for _ in range(t)])
    cover = rng.uniform(1.0, 30.0, (t, n)).astype(np.float32)
    return {
        "order": order_from_propositions(props),
        "obstacle_distance_m": rng.uniform(0.0, 4.0, (t, n)).astype(np.float32),
        "cover_area_m2": cover,
        "overlap_area_m2": (cover * rng.uniform(0, 1, (t, n))).astype(np.float32),
        "segment_yaw_rad": rng.uniform(-np.pi, np.pi, (t, n)).astype(np.float32),
        "prev_heading_rad": rng.uniform(-np.pi, np.pi, t).astype(np.float32),
    }


def numpy_batch(weights: np.ndarray, d_safe: np.ndarray, x: dict[str, np.ndarray]) -> np.ndarray:
    """(W, T, N) float32 scores: the NumPy port, vectorised, chunked over weights."""
    cover, overlap = x["cover_area_m2"], x["overlap_area_m2"]
    c_r = np.where(cover > 0, overlap / np.where(cover > 0, cover, 1), 0).astype(np.float32)
    c_d = (1 - np.cos(x["segment_yaw_rad"] - x["prev_heading_rad"][:, None])).astype(np.float32)
    order = x["order"].astype(np.float32)
    d = x["obstacle_distance_m"]
    out = np.empty((weights.shape[0], *d.shape), np.float32)
    for s in range(0, weights.shape[0], 500):
        w = weights[s : s + 500, :, None, None]
        gap = np.maximum(0, d_safe[s : s + 500, None, None] - d[None])
        out[s : s + 500] = w[:, 0] * order + w[:, 1] * gap * gap + w[:, 2] * c_r + w[:, 3] * c_d
    return out


def main() -> None:
    setup()
    rng = np.random.default_rng(0)
    spec = EvaluatorSpec(N)
    x_np = make_batch(rng, T, N)
    inputs = AdvisoryInputs({k: jnp.asarray(v) for k, v in x_np.items()})
    weights = rng.uniform(0.0, 12.0, (W, 4)).astype(np.float32)
    d_safe = rng.uniform(0.5, 1.5, W).astype(np.float32)
    params = EvaluatorParams.stack(weights, d_safe_m=d_safe)

    # --- batched scoring ----------------------------------------------------------------
    buf = {"out": jnp.zeros((W, T, N), jnp.float32)}

    def into() -> jax.Array:
        buf["out"] = score_batch_into(spec, params, inputs, buf["out"])
        return buf["out"]

    ours = time_ms(into, runs=5, warmup=1)
    fresh = time_ms(lambda: score_batch(spec, params, inputs), runs=5, warmup=1)
    ref = time_ms(lambda: numpy_batch(weights, d_safe, x_np), runs=3, warmup=1, block=False)
    got = np.asarray(into())
    want = numpy_batch(weights, d_safe, x_np)
    max_rel = float(np.max(np.abs(got - want) / (1 + np.abs(want))))
    same_fresh = bool(np.array_equal(np.asarray(score_batch(spec, params, inputs)), got))
    scorings = W * T * N
    rate = scorings / (median(ours) / 1e3)
    ref_rate = scorings / (median(ref) / 1e3)
    top1 = time_ms(lambda: top1_batch(spec, params, inputs), runs=5, warmup=1)
    order_k = np.broadcast_to(x_np["order"], got[:100].shape)  # first 100 weight vectors
    top1_same = bool(
        np.array_equal(
            np.asarray(top1_batch(spec, params, inputs))[:100],
            numpy_reference_ranking(got[:100], order_k)[..., 0],
        )
    )
    del got, want
    buf.clear()
    p_small = jax.tree.map(lambda a: a[:1000], params)
    ranks = time_ms(lambda: rank_batch(spec, p_small, inputs), runs=3, warmup=1)
    write_result(
        "evaluator_batched",
        ours,
        "NumPy port of Eq. merge_criteria (float32, vectorised, chunked, fresh output)",
        ref,
        bar=">= 1e7 segment scorings/s",
        passed=rate >= 1e7,
        batch={"weights": W, "decisions": T, "segments": N},
        ours_what="score_batch_into: scores written into a donated (W, T, N) buffer, reused",
        segment_scorings_per_s=rate,
        reference_segment_scorings_per_s=ref_rate,
        scorings_ratio_ref_over_ours=ref_rate / rate,
        max_rel_diff_vs_numpy=max_rel,
        fresh_output_ms=median(fresh),
        fresh_output_segment_scorings_per_s=scorings / (median(fresh) / 1e3),
        fresh_output_ratio_vs_reference=median(fresh) / median(ref),
        fresh_output_bit_identical=same_fresh,
        top1_batch_ms=median(top1),
        top1_segment_scorings_per_s=scorings / (median(top1) / 1e3),
        top1_equals_first_of_sorted_scores_100_weights=top1_same,
        rank_batch_1000_weights_ms=median(ranks),
        rank_batch_segment_rankings_per_s=1000 * T * N / (median(ranks) / 1e3),
    )

    # --- one decision -------------------------------------------------------------------
    single = jax.tree.map(lambda a: a[0], inputs)
    p1 = EvaluatorParams.create()
    lat = time_ms(lambda: evaluate(spec, p1, single), runs=500, warmup=20)
    ev = Evaluator(spec, p1)
    xs = {k: v[0] for k, v in x_np.items()}
    host = AdvisoryInputs({k: v for k, v in xs.items() if k != "order"})
    props = np.argsort(xs["order"])

    def shell() -> np.ndarray:
        return ev.evaluate(ev.make_inputs(props, host)).ranking

    shell_ms = time_ms(shell, runs=500, warmup=20, block=False)

    def np_decision() -> np.ndarray:
        c = numpy_reference_scores(
            (2.5, 10.0, 3.0, 1.5),
            1.0,
            xs["order"],
            xs["obstacle_distance_m"],
            xs["cover_area_m2"],
            xs["overlap_area_m2"],
            xs["segment_yaw_rad"],
            xs["prev_heading_rad"],
        )
        return numpy_reference_ranking(c, xs["order"])

    ref1 = time_ms(np_decision, runs=500, warmup=20, block=False)
    agree = np.asarray(evaluate(spec, p1, single).ranking).tolist() == np_decision().tolist()
    write_result(
        "evaluator_decision_latency",
        lat,
        "NumPy port (float64) of one decision: scores + lexsort",
        ref1,
        bar="<= 0.2 ms median (warm jit)",
        passed=median(lat) <= 0.2,
        shell_median_ms=median(shell_ms),
        shell_ratio_vs_reference=median(shell_ms) / median(ref1),
        shell_what="Evaluator.make_inputs (validation) + Evaluator.evaluate, NumPy in and out",
        ranking_agrees_with_numpy=agree,
        shell_agrees_with_numpy=shell().tolist() == np_decision().tolist(),
    )


if __name__ == "__main__":
    main()
