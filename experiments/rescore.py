"""Re-score recorded decisions under many Evaluator weight vectors, with no new episodes.

    python -m experiments.rescore <run dir> [<run dir> ...] --out <dir>
    python -m experiments.rescore outputs/experiments/first_search/2026-12-12_14-00-00 \\
        --out outputs/rescore --weights 10000 --sampler dirichlet --seed 0

A plain argparse CLI (its inputs are run folders, not a composed config). Every run folder is
searched recursively for ``sequence_<seed>_<k>.npz`` (:class:`get_jax.dout.sequence.
DecisionSequence`: the advisory inputs of each GET reasoning decision) next to
``decisions_<seed>_<k>.jsonl`` (the agent's per-decision records). The Proposer's list D of
reasoning decision t is the ``dout.used_order`` of the t-th record that has a ``dout`` entry,
at its top level or under ``reasoning`` (a reasoning decision that a stall overrode with
coverage in the same cycle) (the list the Evaluator scored: the Proposer's accepted D, or the
default order after a fallback); the recorded choice is ``dout.evaluation.ranking[0]`` (D*_0 at
recording time) and the executed one ``local_target.segment`` (the segment the robot's local
target lies in; blocked directions may push it down D*; none when coverage took over). A
sequence whose number of decisions differs from its records' is refused, naming both files;
runs recorded under different Evaluator weights are refused (exit 2, naming each group's
weights and runs) unless ``--pool-weights`` is given.

All T decisions of all runs are pooled and re-scored under W weight vectors (one weight per
criterion of the Evaluator's table, ``get_jax.dout.advisory``: ``--criteria``, default the
paper's ``order, safety, revisit, turn``, so l1..l4 = ``w_order, w_safety, w_revisit, w_turn``
of Eq. merge_criteria; the criteria's parameters, ``d_safe_m``, fixed) with the batched
evaluator (:func:`get_jax.dout.evaluator.top1_batch_kernel`: the weight-independent criteria
once per decision, the weighted sum per weight and decision, unrolled over segments) and the
metrics reduced over decisions, in ONE jitted call over the weights (:data:`rescore_weights`,
after one call for everything weight-independent, :data:`rescore_prepare`). Every name below
(weights, kinds, metrics) comes from the table; a sequence must hold the inputs its criteria
read. The call is chunked over weights only when
``W_chunk * T * N`` would exceed ``--max-elements`` (default 2^27: 10^4 weights x 1,200
decisions in one call; XLA fuses the per-segment work into (W, T) arrays: 10^4 x 1,000 raised
the process's peak memory by about 0.4 GB, compilation included); the last chunk is padded so
every chunk reuses one compilation.

Weight vectors (``--weights W``, default 10^4), in this order:

- row 0, kind ``paper``: the reference weights (``--reference``, default the table's default
  weights: the paper's 2.5, 10.0, 3.0, 1.5, configs/evaluator/paper.yaml);
- rows 1..C, kinds ``off_<name>`` (``off_order``, ``off_safety``, ``off_revisit``,
  ``off_turn``): the reference with that one term switched off (its weight 0);
- the rest, kind ``dirichlet``: Dirichlet(1, ..., 1) samples (uniform over the simplex of
  relative weights) scaled to the reference's sum; the top-1 choice only depends on the weights'
  direction, so this covers every trade-off. ``--sampler grid`` instead takes the full grid of
  ``--levels`` values per weight, ``linspace(0, 2 * reference_i, levels)`` (kind ``grid``;
  ``--weights`` is then ignored: W = 1 + C + levels^C).

Metrics per weight vector w (means over the pooled decisions; segment indices 0..N-1; D*_0(w)
is the top of the Evaluator's ranking under w, ties broken by the Proposer's order):

- ``changed_vs_reference``: fraction of decisions where D*_0(w) differs from D*_0 under the
  reference weights (how often the direction taken would change);
- ``agree_recorded``: fraction where D*_0(w) equals the recorded D*_0 (1.0 for the reference
  row when the runs were recorded with the reference weights: a consistency check);
- ``agree_executed``: the same against the executed segment, over decisions with a local target
  (null when there are none);
- ``mean_rank_<name>`` per criterion (``mean_rank_order``, ``mean_rank_safety``,
  ``mean_rank_revisit``, ``mean_rank_turn``): mean rank of the chosen segment D*_0(w) under each
  criterion alone (Order(i), C_s, C_r, C_d with the reference parameters); rank = number of
  segments with a strictly smaller criterion value (0 = best, ties share the best rank; NaN
  criteria of invalid segments count as worst). Low ``mean_rank_order`` = the choice follows the
  Proposer; low ``mean_rank_safety`` = it keeps clear of obstacles; and so on;
- ``reference_choice_rank``: mean position of the reference's D*_0 in D*(w) (0 = it stays the
  top; the Proposer's order breaks ties), from the same float32 criteria and summation
  (``evaluator.merge_scores``) as the Evaluator's scores, so equal to them bit for bit.

Outputs in ``--out`` (written atomically):

- ``rescore.csv``: one row per weight vector: ``index, kind``, the weights ``w_<name>``, then
  the metrics above (empty cell = null);
- ``rescore.json``: ``format_version`` (1), ``criteria`` (the table's names), ``reference``
  {w_<name>..., the criteria's parameters}, ``num_weights``, ``num_decisions``,
  ``num_segments``, ``sampler``, ``seed``,
  ``named`` (the rows of kind paper/off_* with the CSV's fields), ``summary`` (min/mean/max of
  every metric over the weight vectors), ``metrics`` (these definitions), ``sources`` (per
  sequence: run_dir, sequence, decisions file, decisions, the run's recorded evaluator weights
  from ``.hydra/config.yaml`` or null), ``timing`` {batched_call_ms (first call, compilation
  included), chunks, chunk_weights}.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import io
import json
import logging
import math
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from get_jax.dout import advisory as adv
from get_jax.dout.advisory import CRITERIA, AdvisoryInputs, Criterion
from get_jax.dout.evaluator import (
    EvaluatorParams,
    EvaluatorSpec,
    fixed_terms_kernel,
    merge_scores,
    order_from_propositions,
    score_kernel,
    top1_batch_kernel,
    top1_kernel,
)
from get_jax.dout.sequence import DecisionSequence
from get_jax.io import atomic_write_text

log = logging.getLogger("experiments.rescore")

FORMAT_VERSION = 1
DEFAULT_MAX_ELEMENTS = 1 << 27
FLAG_METRICS = ("changed_vs_reference", "agree_recorded", "agree_executed")
FLAG_DOC = {
    "changed_vs_reference": "fraction of decisions where D*_0(w) != D*_0(reference weights)",
    "agree_recorded": "fraction of decisions where D*_0(w) == the recorded D*_0",
    "agree_executed": "fraction of decisions with a local target where D*_0(w) == the executed "
    "segment (null: no such decision)",
}
REFERENCE_RANK_DOC = "mean position of the reference's D*_0 in D*(w) (0 = still first)"


def metric_names(criteria: Sequence[Criterion] = CRITERIA) -> tuple[str, ...]:
    """The metrics of a table, in column order (module docstring)."""
    return (*FLAG_METRICS, *(f"mean_rank_{c.name}" for c in criteria), "reference_choice_rank")


def metric_doc(criteria: Sequence[Criterion] = CRITERIA) -> dict[str, str]:
    doc = dict(FLAG_DOC)
    for c in criteria:
        doc[f"mean_rank_{c.name}"] = (
            f"mean rank of D*_0(w) by {c.symbol} alone ({c.doc}; 0 = the smallest value, ties "
            "share the best rank)"
        )
    doc["reference_choice_rank"] = REFERENCE_RANK_DOC
    return doc


PAPER_WEIGHTS = adv.default_weights(CRITERIA)  # l1..l4, configs/evaluator/paper.yaml
WEIGHT_NAMES = adv.weight_keys(CRITERIA)
METRICS = metric_names(CRITERIA)


# ------------------------------------------------------------------------------ loading


@dataclasses.dataclass(frozen=True)
class RecordedDecisions:
    """T pooled reasoning decisions of N segments (NumPy). The advisory inputs are also
    attributes (``decisions.obstacle_distance_m``)."""

    order: np.ndarray  # (T, N) int32, Order(i) of the Proposer's list D the Evaluator scored
    inputs: AdvisoryInputs  # the sequences' advisory inputs, (T, N) or (T,) float32 each
    recorded_top: np.ndarray  # (T,) int32, recorded D*_0
    executed: np.ndarray  # (T,) int32, segment of the executed local target, -1: none
    sources: tuple[dict[str, Any], ...]  # per sequence: files, decisions, recorded weights

    def __getattr__(self, name: str) -> Any:
        inputs = self.__dict__.get("inputs")
        if inputs is None or name not in inputs:
            raise AttributeError(name)
        return inputs[name]

    @property
    def num_decisions(self) -> int:
        return int(self.order.shape[0])

    @property
    def num_segments(self) -> int:
        return int(self.order.shape[1])

    def advisory_inputs(self, criteria: Sequence[Criterion] = CRITERIA) -> AdvisoryInputs:
        """The evaluator's batched inputs (leading axis T) for the table ``criteria``."""
        names = [f.name for f in adv.table_inputs(criteria)[1:]]
        missing = [k for k in names if k not in self.inputs]
        if missing:
            raise ValueError(f"the recorded sequences hold no {missing} (the criteria "
                             f"{adv.criterion_names(criteria)} read them)")  # fmt: skip
        x = self.inputs.select(names).replace(order=self.order)
        return jax.tree.map(jnp.asarray, x)


def _recorded_weights(run_dir: Path) -> dict[str, float] | None:
    """The evaluator weights and parameters of the Hydra job in ``run_dir``
    (``.hydra/config.yaml``), if any."""
    import yaml

    p = run_dir / ".hydra" / "config.yaml"
    if not p.is_file():
        return None
    ev = (yaml.safe_load(p.read_text()) or {}).get("evaluator") or {}
    keys = {k for c in adv.registered() for k in adv.config_keys((c,))}
    out = {}
    for k, v in ev.items():
        if k in keys and isinstance(v, int | float) and not isinstance(v, bool):
            out[k] = float(v)
    return out or None


def _decision_rows(path: Path) -> list[dict[str, Any]]:
    """The reasoning decisions' records, in order: ``{"dout": ..., "local_target": ...,
    "executed": bool}``. A reasoning decision overridden in the same cycle (a stall that
    switched to coverage) is nested under the cycle record's ``reasoning`` key; its local
    target was not executed."""
    rows = []
    with open(path) as f:
        for line_no, line in enumerate(f, 1):
            if not line.strip():
                continue
            try:
                rec = json.loads(line)
            except json.JSONDecodeError as e:
                raise ValueError(f"{path}:{line_no}: not JSON ({e})") from e
            if rec.get("dout"):
                rows.append({**rec, "executed": True})
            elif isinstance(rec.get("reasoning"), dict) and rec["reasoning"].get("dout"):
                rows.append({**rec["reasoning"], "executed": False})
    return rows


def load_pair(sequence_path: Path, decisions_path: Path) -> dict[str, Any]:
    """One recorded episode: its sequence and the D, recorded and executed choices per decision."""
    seq = DecisionSequence.load(sequence_path)
    rows = _decision_rows(decisions_path)
    if len(rows) != seq.num_decisions:
        raise ValueError(
            f"{sequence_path} has {seq.num_decisions} decisions but {decisions_path} has "
            f"{len(rows)} records with a 'dout' entry: they do not belong together"
        )
    n = seq.num_segments
    orders, top, exe = [], [], []
    for i, rec in enumerate(rows):
        d = rec["dout"]
        used = d.get("used_order") or d.get("propositions")
        if used is None or len(used) != n:
            raise ValueError(f"{decisions_path}: reasoning record {i} has no {n}-segment D")
        try:
            orders.append(order_from_propositions(used))
        except ValueError as e:
            raise ValueError(f"{decisions_path}: reasoning record {i}: {e}") from e
        ranking = (d.get("evaluation") or {}).get("ranking") or d.get("ranking")
        if not ranking:
            raise ValueError(f"{decisions_path}: reasoning record {i} has no recorded ranking")
        top.append(int(ranking[0]))
        lt = rec.get("local_target") or {}
        seg = lt.get("segment")
        ok = rec["executed"] and lt.get("found") and seg is not None and 0 <= seg < n
        exe.append(int(seg) if ok else -1)
    return {
        "order": np.stack(orders).astype(np.int32),
        "inputs": {k: np.asarray(v, np.float32) for k, v in seq.inputs.values.items()},
        "recorded_top": np.asarray(top, np.int32),
        "executed": np.asarray(exe, np.int32),
    }


def find_pairs(run_dirs: Sequence[str | Path]) -> list[tuple[Path, Path]]:
    """(sequence_*.npz, decisions_*.jsonl) pairs under the run folders (recursive, sorted)."""
    pairs = []
    for d in run_dirs:
        root = Path(d)
        if not root.is_dir():
            raise FileNotFoundError(f"run folder {root} does not exist")
        for seq in sorted(root.rglob("sequence_*.npz")):
            suffix = seq.stem[len("sequence_") :]
            dec = seq.with_name(f"decisions_{suffix}.jsonl")
            if not dec.is_file():
                raise FileNotFoundError(f"{seq} has no decision records {dec.name} beside it")
            pairs.append((seq, dec))
    if not pairs:
        raise FileNotFoundError(
            f"no sequence_*.npz under {[str(d) for d in run_dirs]} (GET runs with "
            "run.record_sequence=true write them)"
        )
    return pairs


def load_decisions(run_dirs: Sequence[str | Path]) -> RecordedDecisions:
    """Every recorded reasoning decision under ``run_dirs``, pooled (see the module docstring)."""
    parts, sources = [], []
    for seq, dec in find_pairs(run_dirs):
        p = load_pair(seq, dec)
        if parts and p["order"].shape[1] != parts[0]["order"].shape[1]:
            raise ValueError(
                f"{seq} has {p['order'].shape[1]} segments, earlier sequences "
                f"{parts[0]['order'].shape[1]}: re-score them separately"
            )
        if parts and set(p["inputs"]) != set(parts[0]["inputs"]):
            raise ValueError(
                f"{seq} holds the advisory inputs {sorted(p['inputs'])}, earlier sequences "
                f"{sorted(parts[0]['inputs'])}: re-score them separately"
            )
        parts.append(p)
        sources.append(
            {
                "run_dir": str(seq.parent),
                "sequence": str(seq),
                "decisions_file": str(dec),
                "decisions": int(p["order"].shape[0]),
                "recorded_weights": _recorded_weights(seq.parent),
            }
        )
    cat = lambda k: np.concatenate([p[k] for p in parts])  # noqa: E731
    inputs = {k: np.concatenate([p["inputs"][k] for p in parts]) for k in parts[0]["inputs"]}
    return RecordedDecisions(
        order=cat("order"),
        inputs=AdvisoryInputs(inputs),
        recorded_top=cat("recorded_top"),
        executed=cat("executed"),
        sources=tuple(sources),
    )


def recorded_weight_groups(decisions: RecordedDecisions) -> list[dict[str, Any]]:
    """The pooled decisions grouped by the weights they were recorded under (each source's
    ``recorded_weights``; None where its run has no Hydra config), in order of first
    appearance: ``{"recorded_weights", "decisions", "index" (row indices), "sources"}``."""
    groups: dict[str, dict[str, Any]] = {}
    start = 0
    for src in decisions.sources:
        n = int(src["decisions"])
        key = json.dumps(src.get("recorded_weights"), sort_keys=True)
        g = groups.setdefault(key, {"recorded_weights": src.get("recorded_weights"),
                                    "index": [], "sources": []})  # fmt: skip
        g["index"].extend(range(start, start + n))
        g["sources"].append(src["run_dir"])
        start += n
    for g in groups.values():
        g["decisions"] = len(g["index"])
        g["sources"] = sorted(set(g["sources"]))
    return list(groups.values())


def subset(decisions: RecordedDecisions, index: Sequence[int]) -> RecordedDecisions:
    """The decisions at ``index`` (rows of the pool), sources not carried."""
    i = np.asarray(index, np.int64)
    vals = {k: np.asarray(decisions.inputs[k])[i] for k in decisions.inputs.values}
    return RecordedDecisions(decisions.order[i], AdvisoryInputs(vals), decisions.recorded_top[i],
                             decisions.executed[i], ())  # fmt: skip


def per_recorded_weights(
    decisions: RecordedDecisions,
    result: RescoreResult,
    groups: list[dict[str, Any]],
    max_elements: int = DEFAULT_MAX_ELEMENTS,
) -> list[dict[str, Any]]:
    """The paper and term-off rows' metrics re-computed over each group of decisions recorded
    under one weight vector (``agree_recorded`` is only a consistency check within a group)."""
    named = [i for i, k in enumerate(result.kinds) if k not in ("dirichlet", "grid")]
    out = []
    for g in groups:
        sub = rescore(subset(decisions, g["index"]), result.weights[named],
                      [result.kinds[i] for i in named], result.reference, result.params,
                      max_elements, result.criteria)  # fmt: skip
        rows = [_row(sub, j) for j in range(len(named))]
        out.append({"recorded_weights": g["recorded_weights"], "decisions": g["decisions"],
                    "sources": g["sources"], "named": rows})  # fmt: skip
    return out


# ------------------------------------------------------------------------------ weights


def weight_vectors(
    num: int = 10_000,
    sampler: str = "dirichlet",
    seed: int = 0,
    reference: Sequence[float] | None = None,
    levels: int = 10,
    criteria: Sequence[Criterion] = CRITERIA,
) -> tuple[np.ndarray, list[str]]:
    """(W, C) float32 weight vectors in table order and their kinds (module docstring);
    ``reference`` defaults to the table's default weights (the paper's)."""
    criteria = adv.check_table(criteria)
    c = len(criteria)
    if reference is None:
        reference = adv.default_weights(criteria)
    ref = np.asarray(reference, np.float64)
    if ref.shape != (c,) or not np.isfinite(ref).all() or (ref < 0).any():
        raise ValueError(f"reference weights must be {c} finite values >= 0 (one per criterion "
                         f"{adv.criterion_names(criteria)}), got {reference!r}")  # fmt: skip
    named = [ref]
    kinds = ["paper"]
    for i, crit in enumerate(criteria):
        w = ref.copy()
        w[i] = 0.0
        named.append(w)
        kinds.append(f"off_{crit.name}")
    if sampler == "dirichlet":
        if num < len(named):
            raise ValueError(f"--weights must be >= {len(named)} (the named vectors), got {num}")
        rng = np.random.default_rng(seed)
        extra = rng.dirichlet(np.ones(c), size=num - len(named)) * max(ref.sum(), 1.0)
    elif sampler == "grid":
        if levels < 2:
            raise ValueError(f"--levels must be >= 2, got {levels}")
        axes = [np.linspace(0.0, 2.0 * r if r > 0 else 1.0, levels) for r in ref]
        extra = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, c)
    else:
        raise ValueError(f"sampler must be 'dirichlet' or 'grid', got {sampler!r}")
    kinds += [sampler] * len(extra)
    return np.concatenate([np.stack(named), extra]).astype(np.float32), kinds


# ------------------------------------------------------------------------------ kernel


def _criterion_ranks(values: jax.Array) -> jax.Array:
    """(N,) values -> (N,) int32 ranks: how many are strictly smaller (NaN counts as worst)."""
    v = jnp.where(jnp.isnan(values), jnp.inf, values)
    return jnp.sum(v[None, :] < v[:, None], axis=1).astype(jnp.int32)


class RescorePrep(NamedTuple):
    """The weight-independent part of a re-scoring (arrays over T decisions of N segments),
    computed once per pooled set of decisions by :func:`rescore_prepare_kernel`."""

    fixed: tuple[jax.Array, jax.Array]  # evaluator.fixed_terms_kernel: (F, T, N), (T, N) bool
    ref_top: jax.Array  # (T,) int32, D*_0 under the reference weights
    packed: tuple[jax.Array, ...]  # (T, N) int32 each: the packed words of the per-segment
    # counts (3 flags, the C criterion ranks; _packing)
    crit: jax.Array  # (C, T, N) float32, the criteria under the reference's parameters
    ref_invalid: jax.Array  # (T, N) bool, invalid segments under the reference


def rescore_prepare_kernel(
    spec: EvaluatorSpec,
    reference: EvaluatorParams,
    inputs: AdvisoryInputs,
    recorded_top: jax.Array,
    executed: jax.Array,
) -> RescorePrep:
    """Everything of :func:`rescore_kernel` that does not depend on the weights, once: the
    weight-independent criteria, the reference's choice and criteria, and per (decision,
    segment) the packed counts (``table[t, i, m]``: metric m's count if segment i were the
    choice at decision t). Computed in a call of its own: inside the weights' call XLA fused
    C_d's cosine and the reference's scores into the (W, T) pass, for every weight (3x)."""
    n = spec.num_segments
    c = len(spec.criteria)
    ref_top = jax.vmap(top1_kernel, in_axes=(None, None, 0))(spec, reference, inputs)  # (T,)
    terms = jax.vmap(score_kernel, in_axes=(None, None, 0))(spec, reference, inputs)
    seg = jnp.arange(n, dtype=jnp.int32)[None, :]  # (1, N)
    table = jnp.stack(
        [
            seg != ref_top[:, None],
            seg == recorded_top[:, None],
            (seg == executed[:, None]) & (executed[:, None] >= 0),
            *(jax.vmap(_criterion_ranks)(terms.terms[:, k]) for k in range(c)),
        ],
        axis=-1,
    ).astype(jnp.int32)  # (T, N, 3 + C)
    fields = _packing(n, c)
    zero = jnp.zeros(table.shape[:2], jnp.int32)
    packed = tuple(
        sum((table[..., m] << sh for m, (w2, sh, _) in enumerate(fields[:-1]) if w2 == wd), zero)
        for wd in range(fields[-1][0] + 1)
    )
    return RescorePrep(
        fixed=fixed_terms_kernel(spec, inputs),
        ref_top=ref_top,
        packed=packed,
        crit=jnp.moveaxis(terms.terms, 1, 0),
        ref_invalid=terms.invalid,
    )


def rescore_weights_kernel(
    spec: EvaluatorSpec, params: EvaluatorParams, inputs: AdvisoryInputs, prep: RescorePrep
) -> jax.Array:
    """Metric counts (W, M) int32 of W weight vectors (params with a leading axis W) from the
    weight-independent :class:`RescorePrep` (see :func:`rescore_kernel`)."""
    n = spec.num_segments
    c = len(spec.criteria)
    top = top1_batch_kernel(spec, params, inputs, prep.fixed)  # (W, T) D*_0(w)
    ref_top = prep.ref_top
    fields = _packing(n, c)
    # The small counts of a (decision, segment) packed into int32 words (3 flag bits, then the
    # C + 1 ranks of `bits` bits; one word for up to 5 criteria at N = 11), selected for the
    # chosen segment in ONE elementwise pass over (W, T) unrolled over N, then unpacked and
    # summed over decisions (exact integer sums). One pass per metric, or a gather, was 3-10x
    # slower on XLA's CPU backend.
    picked = [
        sum(jnp.where(top == i, p[None, :, i], jnp.int32(0)) for i in range(n)) for p in prep.packed
    ]  # (W, T) each
    # last count: segments ahead of the reference's choice r in D*(w) (score, then Order), with
    # C_i(w) = sum_c w_c C_c,i from the criteria under the reference's parameters.
    lam = [params.w[:, k, None] for k in range(c)]  # (W, 1) each
    t_idx = jnp.arange(inputs.order.shape[0])

    def score(i: int | None) -> jax.Array:  # (W, T); i None: the reference's choice r
        def pick(v: jax.Array) -> jax.Array:
            return (v[:, i] if i is not None else v[t_idx, ref_top])[None, :]

        return merge_scores(lam, [pick(v) for v in prep.crit], pick(prep.ref_invalid))

    s_ref = score(None)
    o_ref = inputs.order[t_idx, ref_top][None, :]
    ahead = sum(
        (
            ((s_i < s_ref) | ((s_i == s_ref) & (inputs.order[None, :, i] < o_ref)))
            & (ref_top != i)[None, :]
        ).astype(jnp.int32)
        for i, s_i in ((i, score(i)) for i in range(n))
    )
    ahead = jnp.where(top == ref_top[None, :], 0, ahead)  # the Evaluator's top: 0 by definition
    wd, sh, _ = fields[-1]
    picked[wd] = picked[wd] + (ahead << sh)
    # Unpacked and summed over decisions in ONE variadic reduction, so the compiler computes
    # the choice pass once per (weight, decision): one reduction per metric recomputed it for
    # every metric (7x slower), as did one expression over a trailing metric axis (3x).
    counts = [(picked[wd] >> sh) & mask for wd, sh, mask in fields]  # (W, T) each
    zeros = tuple(jnp.int32(0) for _ in counts)

    def add(a: tuple[jax.Array, ...], b: tuple[jax.Array, ...]) -> tuple[jax.Array, ...]:
        return tuple(x + y for x, y in zip(a, b, strict=True))

    sums = lax.reduce(tuple(counts), zeros, add, (1,))
    return jnp.stack(sums, axis=-1)  # (W, M) int32


def rescore_kernel(
    spec: EvaluatorSpec,
    params: EvaluatorParams,
    reference: EvaluatorParams,
    inputs: AdvisoryInputs,
    recorded_top: jax.Array,
    executed: jax.Array,
) -> jax.Array:
    """Metric counts (W, M) int32 of W weight vectors summed over T decisions (columns in the
    order of :func:`metric_names`, M = 4 + C; the metric is the count / T, ``agree_executed``'s
    count / the number of decisions with a local target, done exactly on the host by
    :func:`rescore`).

    params: leading axis W; reference: scalar params; inputs: leading axis T; recorded_top (T,)
    int32; executed (T,) int32 (-1: no local target). The criterion ranks and the scores of
    ``reference_choice_rank`` use the reference's parameters. :func:`rescore` runs it as two
    jitted calls, :data:`rescore_prepare` once and :data:`rescore_weights` per chunk of weights
    (the same result; one call of this composition is 2x slower on the CPU).
    """
    prep = rescore_prepare_kernel(spec, reference, inputs, recorded_top, executed)
    return rescore_weights_kernel(spec, params, inputs, prep)


def _packing(n: int, num_criteria: int) -> list[tuple[int, int, int]]:
    """(word, shift, mask) of each count: 3 flag bits, then C + 1 ranks in 0..n-1, packed into
    as few int32 words (31 bits each) as fit."""
    bits = max(1, (n - 1).bit_length())
    if bits > 31:
        raise ValueError(f"num_segments {n} is too large to re-score")
    sizes = [1, 1, 1] + [bits] * (num_criteria + 1)
    out, word, used = [], 0, 0
    for size in sizes:
        if used + size > 31:
            word, used = word + 1, 0
        out.append((word, used, (1 << size) - 1))
        used += size
    return out


rescore_batch = jax.jit(rescore_kernel)
rescore_prepare = jax.jit(rescore_prepare_kernel)
rescore_weights = jax.jit(rescore_weights_kernel)


@dataclasses.dataclass(frozen=True)
class RescoreResult:
    """Metrics per weight vector and how they were computed."""

    weights: np.ndarray  # (W, C) float32, in table order
    kinds: list[str]  # W kinds: paper, off_<name>, dirichlet | grid
    metrics: np.ndarray  # (W, M) float64, columns metric_names(criteria) (NaN = null)
    batched_call_ms: float  # wall time of the jitted call(s), first call: compilation included
    chunks: int  # jitted calls made (1 unless W * T * N > max_elements)
    chunk_weights: int  # weight vectors per call
    criteria: tuple[Criterion, ...] = CRITERIA  # the table
    reference: tuple[float, ...] = PAPER_WEIGHTS  # (C,) the reference weights
    params: dict[str, float] = dataclasses.field(default_factory=dict)  # criteria's parameters

    @property
    def metric_names(self) -> tuple[str, ...]:
        return metric_names(self.criteria)


def rescore(
    decisions: RecordedDecisions,
    weights: np.ndarray,
    kinds: list[str],
    reference: Sequence[float] | None = None,
    params: Mapping[str, float] | None = None,
    max_elements: int = DEFAULT_MAX_ELEMENTS,
    criteria: Sequence[Criterion] = CRITERIA,
) -> RescoreResult:
    """Re-score every decision under every weight vector (one jitted call unless chunked).

    ``reference``: (C,) weights of the ``paper`` row (default the table's); ``params``: the
    criteria's parameters by name (``d_safe_m``; default the table's)."""
    criteria = adv.check_table(criteria)
    w = np.asarray(weights, np.float32)
    t, n = decisions.order.shape
    if t == 0:
        raise ValueError("no decisions to re-score")
    if reference is None:
        reference = adv.default_weights(criteria)
    reference = tuple(float(x) for x in reference)
    spec = EvaluatorSpec(num_segments=n, criteria=criteria)
    ref = EvaluatorParams.create(*reference, criteria=criteria, **dict(params or {}))
    p_used = {
        q.name: float((params or {}).get(q.name, q.default)) for q in adv.parameters(criteria)
    }
    inputs = decisions.advisory_inputs(criteria)
    rec = jnp.asarray(decisions.recorded_top)
    exe = jnp.asarray(decisions.executed)
    chunk = int(max(1, min(len(w), max_elements // max(1, t * n))))
    n_chunks = math.ceil(len(w) / chunk)
    pad = n_chunks * chunk - len(w)
    w_pad = np.concatenate([w, np.repeat(w[-1:], pad, axis=0)]) if pad else w
    t0 = time.perf_counter()
    prep = rescore_prepare(spec, ref, inputs, rec, exe)
    outs = []
    for k in range(n_chunks):
        p = EvaluatorParams.stack(w_pad[k * chunk : (k + 1) * chunk], criteria, **p_used)
        outs.append(rescore_weights(spec, p, inputs, prep))
    counts = np.concatenate([np.asarray(jax.block_until_ready(o)) for o in outs])[: len(w)]
    ms = (time.perf_counter() - t0) * 1e3
    names = metric_names(criteria)
    n_exe = int(np.sum(decisions.executed >= 0))
    denom = np.full(len(names), float(t))
    denom[names.index("agree_executed")] = n_exe if n_exe else np.nan
    metrics = counts.astype(np.float64) / denom[None, :]
    return RescoreResult(w, list(kinds), metrics, ms, n_chunks, chunk, criteria, reference, p_used)


# ------------------------------------------------------------------------------ outputs


def _num(x: float) -> float | None:
    return None if not math.isfinite(x) else float(x)


def _row(result: RescoreResult, i: int) -> dict[str, Any]:
    row: dict[str, Any] = {"index": i, "kind": result.kinds[i]}
    keys = adv.weight_keys(result.criteria)
    row.update({k: float(v) for k, v in zip(keys, result.weights[i], strict=True)})
    row.update({k: _num(v) for k, v in zip(result.metric_names, result.metrics[i], strict=True)})
    return row


def write_outputs(
    out_dir: str | Path,
    decisions: RecordedDecisions,
    result: RescoreResult,
    sampler: str = "dirichlet",
    seed: int = 0,
    by_recorded_weights: list[dict[str, Any]] | None = None,
) -> dict[str, Path]:
    """Write ``rescore.csv`` and ``rescore.json`` (module docstring); returns their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    names = result.metric_names
    wkeys = adv.weight_keys(result.criteria)
    buf = io.StringIO()
    fields = ["index", "kind", *wkeys, *names]
    writer = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
    writer.writeheader()
    for i in range(len(result.kinds)):
        writer.writerow({k: ("" if v is None else v) for k, v in _row(result, i).items()})
    csv_path = atomic_write_text(out / "rescore.csv", buf.getvalue())
    summary = {}
    for j, m in enumerate(names):
        col = result.metrics[:, j]
        col = col[np.isfinite(col)]
        summary[m] = (
            {"min": float(col.min()), "mean": float(col.mean()), "max": float(col.max())}
            if col.size
            else None
        )
    doc = {
        "format_version": FORMAT_VERSION,
        "criteria": list(adv.criterion_names(result.criteria)),
        "reference": {**dict(zip(wkeys, result.reference, strict=True)), **result.params},
        "num_weights": len(result.kinds),
        "num_decisions": decisions.num_decisions,
        "num_segments": decisions.num_segments,
        "sampler": sampler,
        "seed": int(seed),
        "named": [
            _row(result, i) for i, k in enumerate(result.kinds) if k not in ("dirichlet", "grid")
        ],
        "summary": summary,
        "metrics": metric_doc(result.criteria),
        "sources": list(decisions.sources),
        "by_recorded_weights": by_recorded_weights,
        "timing": {
            "batched_call_ms": result.batched_call_ms,
            "chunks": result.chunks,
            "chunk_weights": result.chunk_weights,
        },
    }
    json_path = atomic_write_text(out / "rescore.json", json.dumps(doc, indent=2))
    return {"csv": csv_path, "json": json_path}


# ------------------------------------------------------------------------------ CLI


def _floats(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(x) for x in text.split(","))
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from e


def _criteria_arg(text: str) -> tuple[Criterion, ...]:
    try:
        return adv.resolve(x.strip() for x in text.split(",") if x.strip())
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from e


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """The CLI's arguments; the criteria's parameters become options (``d_safe_m`` ->
    ``--d-safe-m``) of the table ``--criteria`` names."""
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--criteria", type=_criteria_arg, default=CRITERIA)
    known, _ = pre.parse_known_args(argv)
    criteria = known.criteria
    ap = argparse.ArgumentParser(
        prog="python -m experiments.rescore",
        description="Re-score recorded GET decisions under many Evaluator weight vectors.",
    )
    ap.add_argument("runs", nargs="+", help="run or multirun folders (searched recursively)")
    ap.add_argument("--out", required=True, help="folder for rescore.csv and rescore.json")
    ap.add_argument("--criteria", type=_criteria_arg, default=CRITERIA,
                    help="the Evaluator's criteria table, registered names in weight order "
                    f"(default: {','.join(adv.criterion_names(CRITERIA))})")  # fmt: skip
    ap.add_argument("--weights", type=int, default=10_000, help="W (dirichlet sampler)")
    ap.add_argument("--sampler", choices=("dirichlet", "grid"), default="dirichlet")
    ap.add_argument("--levels", type=int, default=10, help="values per weight (grid sampler)")
    ap.add_argument("--seed", type=int, default=0, help="Dirichlet sampling seed")
    ap.add_argument("--reference", type=_floats, default=adv.default_weights(criteria),
                    help="reference weights in table order (default: the table's, the "
                    "paper's 2.5,10,3,1.5)")  # fmt: skip
    for q in adv.parameters(criteria):
        ap.add_argument(f"--{q.name.replace('_', '-')}", dest=q.name, type=float,
                        default=q.default, help=q.doc)  # fmt: skip
    ap.add_argument("--max-elements", type=int, default=DEFAULT_MAX_ELEMENTS,
                    help="chunk over weights when W*T*N exceeds this")  # fmt: skip
    ap.add_argument("--pool-weights", action="store_true",
                    help="pool sequences recorded under different weights (refused without: "
                    "agree_recorded would mix them; rescore.json reports each group)")  # fmt: skip
    args = ap.parse_args(argv)
    if len(args.reference) != len(args.criteria):
        ap.error(f"--reference needs {len(args.criteria)} values, got {len(args.reference)}")
    args.params = {q.name: getattr(args, q.name) for q in adv.parameters(args.criteria)}
    return args


def main(argv: Sequence[str] | None = None) -> int:
    """The CLI (module docstring); returns the exit status (2: bad input, named on stderr)."""
    args = parse_args(argv)
    try:
        decisions = load_decisions(args.runs)
        weights, kinds = weight_vectors(
            args.weights, args.sampler, args.seed, args.reference, args.levels, args.criteria
        )
        decisions.advisory_inputs(args.criteria)
    except (ValueError, FileNotFoundError) as e:
        print(f"rescore: {e}", file=sys.stderr)
        return 2
    groups = recorded_weight_groups(decisions)
    desc = "; ".join(f"{g['decisions']} decisions under {g['recorded_weights']} "
                     f"({len(g['sources'])} runs: {', '.join(g['sources'][:3])}"
                     f"{', ...' if len(g['sources']) > 3 else ''})" for g in groups)  # fmt: skip
    known = [g for g in groups if g["recorded_weights"] is not None]  # None: no run config
    if len(known) > 1 and not args.pool_weights:
        print(f"rescore: the runs were recorded under {len(known)} different weight vectors "
              f"({desc}); rescore each group on its own, or pass --pool-weights to pool them "
              "(rescore.json then reports each group)", file=sys.stderr)  # fmt: skip
        return 2
    result = rescore(
        decisions, weights, kinds, args.reference, args.params, args.max_elements, args.criteria
    )
    by_weights = None
    if len(groups) > 1:
        log.warning("rescore: pooling decisions recorded under %d different weight vectors (%s):"
                    " agree_recorded of the pool mixes them; rescore.json's by_recorded_weights "
                    "reports each group", len(groups), desc)  # fmt: skip
        by_weights = per_recorded_weights(decisions, result, groups, args.max_elements)
    paths = write_outputs(args.out, decisions, result, args.sampler, args.seed, by_weights)
    print(
        f"re-scored {decisions.num_decisions} decisions from {len(decisions.sources)} "
        f"sequences under {len(kinds)} weight vectors in {result.batched_call_ms:.0f} ms "
        f"({result.chunks} jitted call{'s' if result.chunks > 1 else ''})"
    )
    for i, k in enumerate(kinds[: 1 + len(args.criteria)]):
        m = dict(zip(result.metric_names, result.metrics[i], strict=True))
        print(f"  {k:12s} changed {m['changed_vs_reference']:.3f}  agree_recorded "
              f"{m['agree_recorded']:.3f}")  # fmt: skip
    for g in by_weights or []:
        paper = g["named"][0]
        print(f"  recorded under {g['recorded_weights']}: {g['decisions']} decisions, paper row "
              f"agree_recorded {paper['agree_recorded']:.3f}")  # fmt: skip
    print(f"wrote {paths['csv']} and {paths['json']}")
    return 0


if __name__ == "__main__":
    from get_jax.jax_setup import enable_compilation_cache

    enable_compilation_cache()
    sys.exit(main())
