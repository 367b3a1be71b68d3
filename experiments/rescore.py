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
sequence whose number of decisions differs from its records' is refused, naming both files.

All T decisions of all runs are pooled and re-scored under W weight vectors
(l1..l4 = ``w_order, w_safety, w_revisit, w_turn`` of Eq. merge_criteria, ``d_safe_m`` fixed)
with the batched evaluator (:func:`get_jax.dout.evaluator.top1_batch_kernel`, vmapped over
weights x decisions, unrolled over segments) and the metrics reduced over decisions, in ONE
jitted call (:data:`rescore_batch`). The call is chunked over weights only when
``W_chunk * T * N`` would exceed ``--max-elements`` (default 2^27: 10^4 weights x 1,200
decisions in one call; XLA fuses the per-segment work into (W, T) arrays: 10^4 x 1,000 raised
the process's peak memory by about 0.4 GB, compilation included); the last chunk is padded so
every chunk reuses one compilation.

Weight vectors (``--weights W``, default 10^4), in this order:

- row 0, kind ``paper``: the reference weights (``--reference``, default the paper's
  2.5, 10.0, 3.0, 1.5, configs/evaluator/paper.yaml);
- rows 1-4, kinds ``off_order``, ``off_safety``, ``off_revisit``, ``off_turn``: the reference
  with that one term switched off (its weight 0);
- the rest, kind ``dirichlet``: Dirichlet(1, 1, 1, 1) samples (uniform over the simplex of
  relative weights) scaled to the reference's sum; the top-1 choice only depends on the weights'
  direction, so this covers every trade-off. ``--sampler grid`` instead takes the full grid of
  ``--levels`` values per weight, ``linspace(0, 2 * reference_i, levels)`` (kind ``grid``;
  ``--weights`` is then ignored: W = 5 + levels^4).

Metrics per weight vector w (means over the pooled decisions; segment indices 0..N-1; D*_0(w)
is the top of the Evaluator's ranking under w, ties broken by the Proposer's order):

- ``changed_vs_reference``: fraction of decisions where D*_0(w) differs from D*_0 under the
  reference weights (how often the direction taken would change);
- ``agree_recorded``: fraction where D*_0(w) equals the recorded D*_0 (1.0 for the reference
  row when the runs were recorded with the reference weights: a consistency check);
- ``agree_executed``: the same against the executed segment, over decisions with a local target
  (null when there are none);
- ``mean_rank_order``, ``mean_rank_safety``, ``mean_rank_revisit``, ``mean_rank_turn``: mean
  rank of the chosen segment D*_0(w) under each criterion alone (Order(i), C_s, C_r, C_d with the
  reference d_safe_m); rank = number of segments with a strictly smaller criterion value
  (0 = best, ties share the best rank; NaN criteria of invalid segments count as worst). Low
  ``mean_rank_order`` = the choice follows the Proposer; low ``mean_rank_safety`` = it keeps
  clear of obstacles; and so on;
- ``reference_choice_rank``: mean position of the reference's D*_0 in D*(w) (0 = it stays the
  top; the Proposer's order breaks ties), from the same float32 criteria as the Evaluator's
  scores (an exact near-tie, within float32 rounding, may order differently from the Evaluator).

Outputs in ``--out`` (written atomically):

- ``rescore.csv``: one row per weight vector: ``index, kind, w_order, w_safety, w_revisit,
  w_turn``, then the metrics above (empty cell = null);
- ``rescore.json``: ``format_version`` (1), ``reference`` {w_order, w_safety, w_revisit, w_turn,
  d_safe_m}, ``num_weights``, ``num_decisions``, ``num_segments``, ``sampler``, ``seed``,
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
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from get_jax.dout.evaluator import (
    AdvisoryInputs,
    EvaluatorParams,
    EvaluatorSpec,
    order_from_propositions,
    score_kernel,
    top1_batch_kernel,
    top1_kernel,
)
from get_jax.dout.sequence import DecisionSequence
from get_jax.io import atomic_write_text

FORMAT_VERSION = 1
PAPER_WEIGHTS = (2.5, 10.0, 3.0, 1.5)  # l1..l4, configs/evaluator/paper.yaml
WEIGHT_NAMES = ("w_order", "w_safety", "w_revisit", "w_turn")
TERMS = ("order", "safety", "revisit", "turn")
METRICS = (
    "changed_vs_reference",
    "agree_recorded",
    "agree_executed",
    "mean_rank_order",
    "mean_rank_safety",
    "mean_rank_revisit",
    "mean_rank_turn",
    "reference_choice_rank",
)
METRIC_DOC = {
    "changed_vs_reference": "fraction of decisions where D*_0(w) != D*_0(reference weights)",
    "agree_recorded": "fraction of decisions where D*_0(w) == the recorded D*_0",
    "agree_executed": "fraction of decisions with a local target where D*_0(w) == the executed "
    "segment (null: no such decision)",
    "mean_rank_order": "mean Order(D*_0(w)): its position in the Proposer's list D (0 = first)",
    "mean_rank_safety": "mean rank of D*_0(w) by C_s alone (0 = safest; ties share the best rank)",
    "mean_rank_revisit": "mean rank of D*_0(w) by C_r alone (0 = least explored)",
    "mean_rank_turn": "mean rank of D*_0(w) by C_d alone (0 = smallest direction change)",
    "reference_choice_rank": "mean position of the reference's D*_0 in D*(w) (0 = still first)",
}
DEFAULT_MAX_ELEMENTS = 1 << 27


# ------------------------------------------------------------------------------ loading


@dataclasses.dataclass(frozen=True)
class RecordedDecisions:
    """T pooled reasoning decisions of N segments (NumPy)."""

    order: np.ndarray  # (T, N) int32, Order(i) of the Proposer's list D the Evaluator scored
    obstacle_distance_m: np.ndarray  # (T, N) float32, d_i, m (+inf: no obstacle)
    cover_area_m2: np.ndarray  # (T, N) float32, S_cover, m^2
    overlap_area_m2: np.ndarray  # (T, N) float32, S_overlap, m^2
    segment_yaw_rad: np.ndarray  # (T, N) float32, theta_i, world frame
    prev_heading_rad: np.ndarray  # (T,) float32, theta_(t-1), world frame
    recorded_top: np.ndarray  # (T,) int32, recorded D*_0
    executed: np.ndarray  # (T,) int32, segment of the executed local target, -1: none
    sources: tuple[dict[str, Any], ...]  # per sequence: files, decisions, recorded weights

    @property
    def num_decisions(self) -> int:
        return int(self.order.shape[0])

    @property
    def num_segments(self) -> int:
        return int(self.order.shape[1])

    def advisory_inputs(self) -> AdvisoryInputs:
        """The evaluator's batched inputs (leading axis T)."""
        return AdvisoryInputs(
            order=jnp.asarray(self.order),
            obstacle_distance_m=jnp.asarray(self.obstacle_distance_m),
            cover_area_m2=jnp.asarray(self.cover_area_m2),
            overlap_area_m2=jnp.asarray(self.overlap_area_m2),
            segment_yaw_rad=jnp.asarray(self.segment_yaw_rad),
            prev_heading_rad=jnp.asarray(self.prev_heading_rad),
        )


def _recorded_weights(run_dir: Path) -> dict[str, float] | None:
    """The evaluator weights of the Hydra job in ``run_dir`` (``.hydra/config.yaml``), if any."""
    import yaml

    p = run_dir / ".hydra" / "config.yaml"
    if not p.is_file():
        return None
    ev = (yaml.safe_load(p.read_text()) or {}).get("evaluator") or {}
    out = {}
    for k in (*WEIGHT_NAMES, "d_safe_m"):
        v = ev.get(k)
        if isinstance(v, int | float):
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
        "obstacle_distance_m": np.asarray(seq.obstacle_distance_m, np.float32),
        "cover_area_m2": np.asarray(seq.cover_area_m2, np.float32),
        "overlap_area_m2": np.asarray(seq.overlap_area_m2, np.float32),
        "segment_yaw_rad": np.asarray(seq.segment_yaw_rad, np.float32),
        "prev_heading_rad": np.asarray(seq.prev_heading_rad, np.float32),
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
    cat = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    return RecordedDecisions(**cat, sources=tuple(sources))


# ------------------------------------------------------------------------------ weights


def weight_vectors(
    num: int = 10_000,
    sampler: str = "dirichlet",
    seed: int = 0,
    reference: Sequence[float] = PAPER_WEIGHTS,
    levels: int = 10,
) -> tuple[np.ndarray, list[str]]:
    """(W, 4) float32 weight vectors (l1..l4) and their kinds (module docstring)."""
    ref = np.asarray(reference, np.float64)
    if ref.shape != (4,) or not np.isfinite(ref).all() or (ref < 0).any():
        raise ValueError(f"reference weights must be 4 finite values >= 0, got {reference!r}")
    named = [ref]
    kinds = ["paper"]
    for i, term in enumerate(TERMS):
        w = ref.copy()
        w[i] = 0.0
        named.append(w)
        kinds.append(f"off_{term}")
    if sampler == "dirichlet":
        if num < len(named):
            raise ValueError(f"--weights must be >= {len(named)} (the named vectors), got {num}")
        rng = np.random.default_rng(seed)
        extra = rng.dirichlet(np.ones(4), size=num - len(named)) * max(ref.sum(), 1.0)
    elif sampler == "grid":
        if levels < 2:
            raise ValueError(f"--levels must be >= 2, got {levels}")
        axes = [np.linspace(0.0, 2.0 * r if r > 0 else 1.0, levels) for r in ref]
        extra = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 4)
    else:
        raise ValueError(f"sampler must be 'dirichlet' or 'grid', got {sampler!r}")
    kinds += [sampler] * len(extra)
    return np.concatenate([np.stack(named), extra]).astype(np.float32), kinds


# ------------------------------------------------------------------------------ kernel


def _criterion_ranks(values: jax.Array) -> jax.Array:
    """(N,) values -> (N,) int32 ranks: how many are strictly smaller (NaN counts as worst)."""
    v = jnp.where(jnp.isnan(values), jnp.inf, values)
    return jnp.sum(v[None, :] < v[:, None], axis=1).astype(jnp.int32)


def rescore_kernel(
    spec: EvaluatorSpec,
    params: EvaluatorParams,
    reference: EvaluatorParams,
    inputs: AdvisoryInputs,
    recorded_top: jax.Array,
    executed: jax.Array,
) -> jax.Array:
    """Metric counts (W, 8) int32 of W weight vectors summed over T decisions (columns in the
    order of :data:`METRICS`; the metric is the count / T, ``agree_executed``'s count / the
    number of decisions with a local target, done exactly on the host by :func:`rescore`).

    params: leading axis W; reference: scalar params; inputs: leading axis T; recorded_top (T,)
    int32; executed (T,) int32 (-1: no local target). The criterion ranks and the scores of
    ``reference_choice_rank`` use the reference's ``d_safe_m``.
    """
    n = spec.num_segments
    top = top1_batch_kernel(spec, params, inputs)  # (W, T) D*_0(w)
    ref_top = jax.vmap(top1_kernel, in_axes=(None, None, 0))(spec, reference, inputs)  # (T,)
    terms = jax.vmap(score_kernel, in_axes=(None, None, 0))(spec, reference, inputs)
    seg = jnp.arange(n, dtype=jnp.int32)[None, :]  # (1, N)
    # table[t, i, m]: metric m's count if segment i were the choice at decision t (T, N, 7)
    table = jnp.stack(
        [
            seg != ref_top[:, None],
            seg == recorded_top[:, None],
            (seg == executed[:, None]) & (executed[:, None] >= 0),
            inputs.order,
            jax.vmap(_criterion_ranks)(terms.safety),
            jax.vmap(_criterion_ranks)(terms.revisit),
            jax.vmap(_criterion_ranks)(terms.turn),
        ],
        axis=-1,
    ).astype(jnp.int32)
    # The 7 small counts of a (decision, segment) packed into one int32 (3 flag bits, then
    # 4 ranks of `bits` bits), selected for the chosen segment in ONE elementwise pass over
    # (W, T) unrolled over N, then unpacked and summed over decisions (exact integer sums).
    # One pass per metric, or a gather, was 3-10x slower on XLA's CPU backend.
    shift, mask = _packing(n)
    packed = jnp.sum(table << shift[:7], axis=-1)  # (T, N)
    picked = sum(jnp.where(top == i, packed[None, :, i], jnp.int32(0)) for i in range(n))
    # 8th count: segments ahead of the reference's choice r in D*(w) (score, then Order), with
    # C_i(w) = l1*Order + l2*C_s + l3*C_r + l4*C_d from the weight-independent criteria.
    crit = [inputs.order.astype(jnp.float32), terms.safety, terms.revisit, terms.turn]
    lam = [params.w_order, params.w_safety, params.w_revisit, params.w_turn]  # (W,) each

    def score(i: int | None) -> jax.Array:  # (W, T); i None: the reference's choice r
        def pick(c: jax.Array) -> jax.Array:
            return (c[:, i] if i is not None else c[jnp.arange(c.shape[0]), ref_top])[None, :]

        s = sum(w[:, None] * pick(c) for w, c in zip(lam, crit, strict=True))
        return jnp.where(pick(terms.invalid), jnp.inf, s)

    s_ref = score(None)
    o_ref = inputs.order[jnp.arange(inputs.order.shape[0]), ref_top][None, :]
    ahead = sum(
        (
            ((s_i < s_ref) | ((s_i == s_ref) & (inputs.order[None, :, i] < o_ref)))
            & (ref_top != i)[None, :]
        ).astype(jnp.int32)
        for i, s_i in ((i, score(i)) for i in range(n))
    )
    ahead = jnp.where(top == ref_top[None, :], 0, ahead)  # the Evaluator's top: 0 by definition
    picked = picked + (ahead << shift[7])
    return jnp.sum((picked[..., None] >> shift) & mask, axis=1)  # (W, 8) int32


def _packing(n: int) -> tuple[jax.Array, jax.Array]:
    """Bit shifts and masks (8,) int32 packing 3 flags and 5 ranks in 0..n-1 into an int32."""
    bits = max(1, (n - 1).bit_length())
    if 3 + 5 * bits > 31:
        raise ValueError(f"num_segments {n} is too large to re-score (at most 32)")
    shifts = [0, 1, 2] + [3 + k * bits for k in range(5)]
    masks = [1, 1, 1] + [(1 << bits) - 1] * 5
    return jnp.asarray(shifts, jnp.int32), jnp.asarray(masks, jnp.int32)


rescore_batch = jax.jit(rescore_kernel)


@dataclasses.dataclass(frozen=True)
class RescoreResult:
    """Metrics per weight vector and how they were computed."""

    weights: np.ndarray  # (W, 4) float32, l1..l4
    kinds: list[str]  # W kinds: paper, off_<term>, dirichlet | grid
    metrics: np.ndarray  # (W, 8) float64, columns METRICS (NaN = null)
    batched_call_ms: float  # wall time of the jitted call(s), first call: compilation included
    chunks: int  # jitted calls made (1 unless W * T * N > max_elements)
    chunk_weights: int  # weight vectors per call


def rescore(
    decisions: RecordedDecisions,
    weights: np.ndarray,
    kinds: list[str],
    reference: Sequence[float] = PAPER_WEIGHTS,
    d_safe_m: float = 1.0,
    max_elements: int = DEFAULT_MAX_ELEMENTS,
) -> RescoreResult:
    """Re-score every decision under every weight vector (one jitted call unless chunked)."""
    w = np.asarray(weights, np.float32)
    t, n = decisions.order.shape
    if t == 0:
        raise ValueError("no decisions to re-score")
    spec = EvaluatorSpec(num_segments=n)
    ref = EvaluatorParams.create(*map(float, reference), d_safe_m=float(d_safe_m))
    inputs = decisions.advisory_inputs()
    rec = jnp.asarray(decisions.recorded_top)
    exe = jnp.asarray(decisions.executed)
    chunk = int(max(1, min(len(w), max_elements // max(1, t * n))))
    n_chunks = math.ceil(len(w) / chunk)
    pad = n_chunks * chunk - len(w)
    w_pad = np.concatenate([w, np.repeat(w[-1:], pad, axis=0)]) if pad else w
    t0 = time.perf_counter()
    outs = []
    for c in range(n_chunks):
        p = EvaluatorParams.stack(w_pad[c * chunk : (c + 1) * chunk], d_safe_m)
        outs.append(rescore_batch(spec, p, ref, inputs, rec, exe))
    counts = np.concatenate([np.asarray(jax.block_until_ready(o)) for o in outs])[: len(w)]
    ms = (time.perf_counter() - t0) * 1e3
    n_exe = int(np.sum(decisions.executed >= 0))
    denom = np.full(len(METRICS), float(t))
    denom[METRICS.index("agree_executed")] = n_exe if n_exe else np.nan
    metrics = counts.astype(np.float64) / denom[None, :]
    return RescoreResult(w, list(kinds), metrics, ms, n_chunks, chunk)


# ------------------------------------------------------------------------------ outputs


def _num(x: float) -> float | None:
    return None if not math.isfinite(x) else float(x)


def _row(result: RescoreResult, i: int) -> dict[str, Any]:
    row: dict[str, Any] = {"index": i, "kind": result.kinds[i]}
    row.update({k: float(v) for k, v in zip(WEIGHT_NAMES, result.weights[i], strict=True)})
    row.update({k: _num(v) for k, v in zip(METRICS, result.metrics[i], strict=True)})
    return row


def write_outputs(
    out_dir: str | Path,
    decisions: RecordedDecisions,
    result: RescoreResult,
    reference: Sequence[float] = PAPER_WEIGHTS,
    d_safe_m: float = 1.0,
    sampler: str = "dirichlet",
    seed: int = 0,
) -> dict[str, Path]:
    """Write ``rescore.csv`` and ``rescore.json`` (module docstring); returns their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO()
    fields = ["index", "kind", *WEIGHT_NAMES, *METRICS]
    writer = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
    writer.writeheader()
    for i in range(len(result.kinds)):
        writer.writerow({k: ("" if v is None else v) for k, v in _row(result, i).items()})
    csv_path = atomic_write_text(out / "rescore.csv", buf.getvalue())
    summary = {}
    for j, m in enumerate(METRICS):
        col = result.metrics[:, j]
        col = col[np.isfinite(col)]
        summary[m] = (
            {"min": float(col.min()), "mean": float(col.mean()), "max": float(col.max())}
            if col.size
            else None
        )
    doc = {
        "format_version": FORMAT_VERSION,
        "reference": {
            **dict(zip(WEIGHT_NAMES, map(float, reference), strict=True)),
            "d_safe_m": float(d_safe_m),
        },
        "num_weights": len(result.kinds),
        "num_decisions": decisions.num_decisions,
        "num_segments": decisions.num_segments,
        "sampler": sampler,
        "seed": int(seed),
        "named": [
            _row(result, i) for i, k in enumerate(result.kinds) if k not in ("dirichlet", "grid")
        ],
        "summary": summary,
        "metrics": METRIC_DOC,
        "sources": list(decisions.sources),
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


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(
        prog="python -m experiments.rescore",
        description="Re-score recorded GET decisions under many Evaluator weight vectors.",
    )
    ap.add_argument("runs", nargs="+", help="run or multirun folders (searched recursively)")
    ap.add_argument("--out", required=True, help="folder for rescore.csv and rescore.json")
    ap.add_argument("--weights", type=int, default=10_000, help="W (dirichlet sampler)")
    ap.add_argument("--sampler", choices=("dirichlet", "grid"), default="dirichlet")
    ap.add_argument("--levels", type=int, default=10, help="values per weight (grid sampler)")
    ap.add_argument("--seed", type=int, default=0, help="Dirichlet sampling seed")
    ap.add_argument("--reference", type=_floats, default=PAPER_WEIGHTS,
                    help="reference l1,l2,l3,l4 (default: the paper's 2.5,10,3,1.5)")  # fmt: skip
    ap.add_argument("--d-safe-m", type=float, default=1.0, help="d_safe of C_s, metres")
    ap.add_argument("--max-elements", type=int, default=DEFAULT_MAX_ELEMENTS,
                    help="chunk over weights when W*T*N exceeds this")  # fmt: skip
    args = ap.parse_args(argv)
    if len(args.reference) != 4:
        ap.error(f"--reference needs 4 values, got {len(args.reference)}")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    """The CLI (module docstring); returns the exit status (2: bad input, named on stderr)."""
    args = parse_args(argv)
    try:
        decisions = load_decisions(args.runs)
        weights, kinds = weight_vectors(
            args.weights, args.sampler, args.seed, args.reference, args.levels
        )
    except (ValueError, FileNotFoundError) as e:
        print(f"rescore: {e}", file=sys.stderr)
        return 2
    result = rescore(decisions, weights, kinds, args.reference, args.d_safe_m, args.max_elements)
    paths = write_outputs(
        args.out, decisions, result, args.reference, args.d_safe_m, args.sampler, args.seed
    )
    print(
        f"re-scored {decisions.num_decisions} decisions from {len(decisions.sources)} "
        f"sequences under {len(kinds)} weight vectors in {result.batched_call_ms:.0f} ms "
        f"({result.chunks} jitted call{'s' if result.chunks > 1 else ''})"
    )
    for i, k in enumerate(kinds[:5]):
        m = dict(zip(METRICS, result.metrics[i], strict=True))
        print(f"  {k:12s} changed {m['changed_vs_reference']:.3f}  agree_recorded "
              f"{m['agree_recorded']:.3f}")  # fmt: skip
    print(f"wrote {paths['csv']} and {paths['json']}")
    return 0


if __name__ == "__main__":
    from get_jax.jax_setup import enable_compilation_cache

    enable_compilation_cache()
    sys.exit(main())
