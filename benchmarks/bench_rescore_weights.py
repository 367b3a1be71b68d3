"""Re-scoring recorded decisions under 10^4 weight vectors: one batched call vs a loop.

Batch: W = 10^4 weight vectors (``experiments.rescore.weight_vectors``: the paper's, each term
off, Dirichlet samples) x T = 1,000 recorded decisions (a synthetic ``dout.sequence`` and random
Proposer lists) x N = 11 segments, every metric of ``experiments.rescore`` (D*_0 change vs the
paper, agreement with the recorded and executed choices, mean rank per criterion, position of
the paper's choice) as ``experiments.rescore.rescore`` computes them: one jitted call for the
weight-independent part (``rescore_prepare``) and ONE jitted call over all the weights
(``rescore_weights``), warm.

Reference, in the same run: a Python loop over the same weights calling the jitted kernel
one weight vector at a time (``rescore_batch``, W = 1 per call, same metrics, checked equal);
only the first ``LOOP_SUBSET`` weights are timed and the time is extrapolated linearly to 10^4
(said so in the result). Also reported: a loop over weights and decisions calling the
single-decision evaluator (``dout.evaluator.evaluate``, D* only, no metrics), timed on 2
weights x T decisions and extrapolated to 10^4 x T calls, i.e. what re-running the Evaluator
decision by decision costs.

Bar: the batched call is >= 20x faster than the per-weight loop (ratio <= 0.05).
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from benchmarks.common import median, setup, time_ms, write_result
from experiments.rescore import (
    PAPER_WEIGHTS,
    RecordedDecisions,
    rescore_batch,
    rescore_prepare,
    rescore_weights,
    weight_vectors,
)
from get_jax.dout.evaluator import (
    EvaluatorParams,
    EvaluatorSpec,
    evaluate,
    order_from_propositions,
    top1_batch,
)
from get_jax.dout.sequence import synthetic_sequence

W, T, N = 10_000, 1_000, 11
LOOP_SUBSET = 100  # weights timed in the per-weight loop (extrapolated to W)
DECISION_LOOP_WEIGHTS = 2  # weights timed in the per-decision loop (x T calls each)


def recorded(rng: np.random.Generator) -> RecordedDecisions:
    seq = synthetic_sequence(seed=0, num_tasks=10, decisions_per_task=T // 10)
    props = np.stack([rng.permutation(N) for _ in range(T)])
    order = order_from_propositions(props)
    x = jax.tree.map(jnp.asarray, seq.inputs.replace(order=order))
    paper = EvaluatorParams.stack(np.asarray([PAPER_WEIGHTS], np.float32))
    top = np.asarray(top1_batch(EvaluatorSpec(N), paper, x))[0].astype(np.int32)
    executed = np.where(rng.random(T) < 0.8, top, -1).astype(np.int32)
    return RecordedDecisions(
        order=order,
        inputs=seq.inputs,
        recorded_top=top,
        executed=executed,
        sources=(),
    )


def main() -> None:
    setup()
    rng = np.random.default_rng(0)
    spec = EvaluatorSpec(N)
    dec = recorded(rng)
    inputs = dec.advisory_inputs()
    rec, exe = jnp.asarray(dec.recorded_top), jnp.asarray(dec.executed)
    ref = EvaluatorParams.create(*PAPER_WEIGHTS)
    weights, _ = weight_vectors(W, seed=0)
    params = EvaluatorParams.stack(weights)

    def batched_call() -> jax.Array:
        prep = rescore_prepare(spec, ref, inputs, rec, exe)
        return rescore_weights(spec, params, inputs, prep)

    t0 = time.perf_counter()
    batched = np.asarray(jax.block_until_ready(batched_call()))
    first_call_ms = (time.perf_counter() - t0) * 1e3
    ours = time_ms(batched_call, runs=5, warmup=1)

    singles = [EvaluatorParams.stack(weights[i : i + 1]) for i in range(LOOP_SUBSET)]
    jax.block_until_ready(rescore_batch(spec, singles[0], ref, inputs, rec, exe))  # compile W=1
    looped: list[np.ndarray] = []

    def loop() -> None:
        looped.clear()
        for p in singles:
            looped.append(np.asarray(rescore_batch(spec, p, ref, inputs, rec, exe))[0])

    subset_ms = time_ms(loop, runs=3, warmup=1, block=False)
    loop_ms = [t * W / LOOP_SUBSET for t in subset_ms]  # extrapolated to W weight vectors
    same = bool(np.array_equal(np.stack(looped), batched[:LOOP_SUBSET]))

    one = [jax.tree.map(lambda a, t=t: a[t], inputs) for t in range(T)]
    p_rows = [EvaluatorParams.create(*map(float, weights[i])) for i in range(DECISION_LOOP_WEIGHTS)]
    jax.block_until_ready(evaluate(spec, p_rows[0], one[0]).ranking)

    def decision_loop() -> None:
        for p in p_rows:
            for x in one:
                np.asarray(evaluate(spec, p, x).ranking)

    dl_ms = time_ms(decision_loop, runs=1, warmup=0, block=False)
    dl_extrapolated_ms = median(dl_ms) * W / DECISION_LOOP_WEIGHTS

    ratio = median(ours) / median(loop_ms)
    write_result(
        "rescore_weights",
        ours,
        f"Python loop over the {W} weight vectors, one jitted call per vector (same kernel, "
        f"W=1); {LOOP_SUBSET} timed, extrapolated linearly",
        loop_ms,
        bar="batched >= 20x faster than the per-weight loop (ratio <= 0.05)",
        passed=ratio <= 0.05,
        batch={"weights": W, "decisions": T, "segments": N},
        first_call_ms_with_compile=first_call_ms,
        loop_subset_weights=LOOP_SUBSET,
        loop_subset_median_ms=median(subset_ms),
        loop_counts_equal_batched=same,
        per_decision_loop={
            "what": "evaluate() per (weight, decision), D* only, results to NumPy",
            "timed_calls": DECISION_LOOP_WEIGHTS * T,
            "timed_ms": median(dl_ms),
            "extrapolated_ms_for_all_weights": dl_extrapolated_ms,
            "speedup_of_batched": dl_extrapolated_ms / median(ours),
        },
        weight_decision_pairs_per_s=W * T / (median(ours) / 1e3),
    )


if __name__ == "__main__":
    main()
