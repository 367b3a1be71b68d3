"""Advisory criteria and the Evaluator's ranking (paper appendix "Criteria Design Details").

For a decision with N segments ``D_0..D_(N-1)`` (``D_0`` at the panorama's left edge, behind the
robot round its left; ``D_(N-1)/2`` holds the heading; ``D_(N-1)`` at the right edge), the
Evaluator scores each segment ``i`` with Eq. ``merge_criteria``::

    C_s,i = max(0, d_safe - d_i)^2                 safety
    C_r,i = S_overlap,i / S_cover,i                repeated exploration (0 where S_cover,i <= 0)
    C_d,i = 1 - cos(theta_i - theta_(t-1))         direction change
    C_i   = l1 * Order(i) + l2 * C_s,i + l3 * C_r,i + l4 * C_d,i

``Order(i)`` is the 0-based position of ``D_i`` in the Proposer's list. Paper symbols map to
readable names once, here: ``w_order`` is l1, ``w_safety`` l2, ``w_revisit`` l3, ``w_turn`` l4.
Sorting ``C`` ascending gives the ranked list ``D*`` and sorted scores ``C*``.

Ties are broken deterministically by the Proposer's order (equal scores keep the Proposer's
preference), which is a strict order because ``Order`` is a permutation.

Non-finite inputs: ``d_i = +inf`` (no obstacle in the sector) is valid and costs nothing. A NaN in
any of a segment's inputs (or ``-inf`` distance, or a NaN previous heading, which affects every
segment) marks that segment *invalid*: its score is ``+inf`` and it is ranked last (invalid
segments among themselves by the Proposer's order), and the ``invalid`` mask is returned. The
kernels never reorder silently; the shell (:class:`Evaluator`) raises a ``ValueError`` naming the
bad inputs unless ``nan_policy="last"``.

Kernels are pure (no jit of their own). ``evaluate`` is the jitted single-decision entry;
``score_batch`` / ``rank_batch`` / ``top1_batch`` vmap over decisions and weight vectors
(``params`` with a leading weight axis W, inputs with a leading decision axis T).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from get_jax.mapping.roadmap import repeat_ratio
from get_jax.pytree import pytree_dataclass, spec_dataclass


@spec_dataclass
class EvaluatorSpec:
    """Static shape of the evaluator."""

    num_segments: int = 11  # N, odd so the heading lies in D_(N-1)/2


@pytree_dataclass
class EvaluatorParams:
    """Weights of Eq. merge_criteria and the safety distance (sweepable, never recompiles)."""

    w_order: jax.Array  # () float32, l1, weight of Order(i)
    w_safety: jax.Array  # () float32, l2, weight of C_s
    w_revisit: jax.Array  # () float32, l3, weight of C_r
    w_turn: jax.Array  # () float32, l4, weight of C_d
    d_safe_m: jax.Array  # () float32, safety distance d_safe, metres

    @staticmethod
    def create(
        w_order: float = 2.5,
        w_safety: float = 10.0,
        w_revisit: float = 3.0,
        w_turn: float = 1.5,
        d_safe_m: float = 1.0,
    ) -> EvaluatorParams:
        """Scalar params (paper defaults). Non-finite values are refused."""
        vals = dict(
            w_order=w_order,
            w_safety=w_safety,
            w_revisit=w_revisit,
            w_turn=w_turn,
            d_safe_m=d_safe_m,
        )
        for k, v in vals.items():
            if not np.isfinite(v):
                raise ValueError(f"EvaluatorParams.{k} must be finite, got {v!r}")
        return EvaluatorParams(**{k: jnp.asarray(v, jnp.float32) for k, v in vals.items()})

    @staticmethod
    def from_config(cfg: Mapping[str, Any]) -> EvaluatorParams:
        """From ``configs/evaluator/*.yaml`` (keys equal the field names; others ignored)."""
        keys = ("w_order", "w_safety", "w_revisit", "w_turn", "d_safe_m")
        return EvaluatorParams.create(**{k: float(cfg[k]) for k in keys if k in cfg})

    @staticmethod
    def stack(weights: np.ndarray, d_safe_m: float | np.ndarray = 1.0) -> EvaluatorParams:
        """W weight vectors ``(W, 4)`` = (l1, l2, l3, l4) -> params with a leading axis W."""
        w = np.asarray(weights, np.float32)
        if w.ndim != 2 or w.shape[1] != 4:
            raise ValueError(f"weights must be (W, 4), got {w.shape}")
        d = np.broadcast_to(np.asarray(d_safe_m, np.float32), (w.shape[0],))
        if not (np.isfinite(w).all() and np.isfinite(d).all()):
            raise ValueError("weights and d_safe_m must be finite")
        return EvaluatorParams(
            w_order=jnp.asarray(w[:, 0]),
            w_safety=jnp.asarray(w[:, 1]),
            w_revisit=jnp.asarray(w[:, 2]),
            w_turn=jnp.asarray(w[:, 3]),
            d_safe_m=jnp.asarray(d),
        )


@pytree_dataclass
class AdvisoryInputs:
    """Per-decision inputs of the advisory criteria (leading axes T allowed in batched calls).

    Sources (never recomputed here): ``obstacle_distance_m`` from
    ``perception.panorama.segment_obstacle_distance``, ``segment_yaw_rad`` from
    ``perception.panorama.segment_directions_world``, ``cover_area_m2`` / ``overlap_area_m2``
    from ``mapping.roadmap``.
    """

    order: jax.Array  # (N,) int32, Order(i): position of D_i in the Proposer's list
    obstacle_distance_m: jax.Array  # (N,) float32, d_i nearest obstacle in sector i, m (+inf: none)
    cover_area_m2: jax.Array  # (N,) float32, S_cover: LiDAR-covered free area of sector i, m^2
    overlap_area_m2: jax.Array  # (N,) float32, S_overlap: its part already explored, m^2
    segment_yaw_rad: jax.Array  # (N,) float32, theta_i centre direction of D_i, world frame
    prev_heading_rad: jax.Array  # () float32, theta_(t-1) movement direction at t-1, world frame


@pytree_dataclass
class AdvisoryTerms:
    """Per-segment criteria and the merged score (kernel output)."""

    safety: jax.Array  # (N,) float32, C_s
    revisit: jax.Array  # (N,) float32, C_r
    turn: jax.Array  # (N,) float32, C_d
    score: jax.Array  # (N,) float32, C_i (+inf where invalid)
    invalid: jax.Array  # (N,) bool, a non-finite input made this segment's score undefined


@pytree_dataclass
class Ranking:
    """The Evaluator's ranked list D* and sorted scores C*."""

    ranking: jax.Array  # (N,) int32, D*: segment indices, best first
    sorted_scores: jax.Array  # (N,) float32, C*: scores of D* (ascending; +inf for invalid)
    terms: AdvisoryTerms


def _criteria(params: EvaluatorParams, inputs: AdvisoryInputs) -> AdvisoryTerms:
    d = inputs.obstacle_distance_m
    gap = jnp.maximum(0.0, params.d_safe_m - d)
    c_s = gap * gap
    cover = inputs.cover_area_m2
    overlap = inputs.overlap_area_m2
    c_r = repeat_ratio(overlap, cover)  # the roadmap's own definition (0 where S_cover = 0)
    c_d = 1.0 - jnp.cos(inputs.segment_yaw_rad - inputs.prev_heading_rad)
    order = inputs.order.astype(jnp.float32)
    score = (
        params.w_order * order
        + params.w_safety * c_s
        + params.w_revisit * c_r
        + params.w_turn * c_d
    )
    invalid = (
        jnp.isnan(d)
        | (d == -jnp.inf)
        | ~jnp.isfinite(cover)
        | ~jnp.isfinite(overlap)
        | ~jnp.isfinite(inputs.segment_yaw_rad)
        | ~jnp.isfinite(inputs.prev_heading_rad)
        | ~jnp.isfinite(score)
    )
    score = jnp.where(invalid, jnp.inf, score)
    c_s = jnp.where(invalid, jnp.nan, c_s)
    c_r = jnp.where(invalid, jnp.nan, c_r)
    c_d = jnp.where(invalid, jnp.nan, c_d)
    return AdvisoryTerms(safety=c_s, revisit=c_r, turn=c_d, score=score, invalid=invalid)


def score_kernel(
    spec: EvaluatorSpec, params: EvaluatorParams, inputs: AdvisoryInputs
) -> AdvisoryTerms:
    """Advisory criteria and merged score C (N,) of one decision (Eq. merge_criteria)."""
    del spec
    return _criteria(params, inputs)


def rank_kernel(spec: EvaluatorSpec, params: EvaluatorParams, inputs: AdvisoryInputs) -> Ranking:
    """Score one decision and sort ascending: D* (N,), C* (N,), ties by the Proposer's order."""
    terms = score_kernel(spec, params, inputs)
    # Primary key score (+inf last), secondary key Order(i): a strict total order.
    ranking = jnp.lexsort((inputs.order, terms.score)).astype(jnp.int32)
    return Ranking(ranking=ranking, sorted_scores=terms.score[ranking], terms=terms)


def _precedes(score: jax.Array, order: jax.Array, i: int, j: int) -> jax.Array:
    """Segment j comes before segment i in D* (score, then Proposer order)."""
    return (score[j] < score[i]) | ((score[j] == score[i]) & (order[j] < order[i]))


def top1_kernel(spec: EvaluatorSpec, params: EvaluatorParams, inputs: AdvisoryInputs) -> jax.Array:
    """D*_0 only (the direction the robot takes), same tie rule as :func:`rank_kernel`. () int32.

    An unrolled pass over the N segments (elementwise under vmap; XLA's CPU reductions over
    11 candidates are slow, DESIGN section 7).
    """
    terms = score_kernel(spec, params, inputs)
    score, order = terms.score, inputs.order
    best_s, best_o, best_i = score[0], order[0], jnp.int32(0)
    for i in range(1, spec.num_segments):
        better = (score[i] < best_s) | ((score[i] == best_s) & (order[i] < best_o))
        best_s = jnp.where(better, score[i], best_s)
        best_o = jnp.where(better, order[i], best_o)
        best_i = jnp.where(better, jnp.int32(i), best_i)
    return best_i


def rank_by_counting_kernel(
    spec: EvaluatorSpec, params: EvaluatorParams, inputs: AdvisoryInputs
) -> jax.Array:
    """D* (N,) int32 like :func:`rank_kernel`, by counting predecessors (N^2 elementwise
    comparisons, no sort): fast when vmapped over many decisions and weights."""
    terms = score_kernel(spec, params, inputs)
    n = spec.num_segments
    score, order = terms.score, inputs.order
    pos = []
    for i in range(n):
        c = jnp.int32(0)
        for j in range(n):
            if j != i:
                c = c + _precedes(score, order, i, j).astype(jnp.int32)
        pos.append(c)
    ranking = []
    for k in range(n):
        r = jnp.int32(0)
        for i in range(n):
            r = r + jnp.where(pos[i] == k, jnp.int32(i), jnp.int32(0))
        ranking.append(r)
    return jnp.stack(ranking)


_DECISIONS = AdvisoryInputs(0, 0, 0, 0, 0, 0)
_WEIGHTS = EvaluatorParams(0, 0, 0, 0, 0)


def _over_weights_and_decisions(kernel):
    over_t = jax.vmap(kernel, in_axes=(None, None, _DECISIONS))
    return jax.vmap(over_t, in_axes=(None, _WEIGHTS, None))


def score_batch_kernel(
    spec: EvaluatorSpec, params: EvaluatorParams, inputs: AdvisoryInputs
) -> jax.Array:
    """Scores (W, T, N) for W weight vectors x T decisions (params (W,), inputs (T, N))."""
    return _over_weights_and_decisions(lambda s, p, x: score_kernel(s, p, x).score)(
        spec, params, inputs
    )


def rank_batch_kernel(
    spec: EvaluatorSpec, params: EvaluatorParams, inputs: AdvisoryInputs
) -> jax.Array:
    """D* (W, T, N) int32 for W weight vectors x T decisions."""
    return _over_weights_and_decisions(rank_by_counting_kernel)(spec, params, inputs)


def top1_batch_kernel(
    spec: EvaluatorSpec, params: EvaluatorParams, inputs: AdvisoryInputs
) -> jax.Array:
    """D*_0 (W, T) int32 for W weight vectors x T decisions (what the ablation sweeps need)."""
    return _over_weights_and_decisions(top1_kernel)(spec, params, inputs)


evaluate = jax.jit(rank_kernel)
score_batch = jax.jit(score_batch_kernel)
rank_batch = jax.jit(rank_batch_kernel)
top1_batch = jax.jit(top1_batch_kernel)


def order_from_propositions(propositions: np.ndarray | list[int]) -> np.ndarray:
    """Proposer's list D (segment indices, best first) -> Order (N,) int32 (its inverse)."""
    d = np.asarray(propositions, np.int64)
    n = d.shape[-1]
    if not np.array_equal(np.sort(d, axis=-1), np.broadcast_to(np.arange(n), d.shape)):
        raise ValueError(f"propositions must be a permutation of 0..{n - 1}, got {d.tolist()}")
    order = np.empty_like(d)
    np.put_along_axis(order, d, np.broadcast_to(np.arange(n), d.shape), axis=-1)
    return order.astype(np.int32)


@dataclasses.dataclass(frozen=True)
class Evaluation:
    """Host-side result of one decision (NumPy)."""

    ranking: np.ndarray  # (N,) int64, D*
    sorted_scores: np.ndarray  # (N,) float64, C*
    scores: np.ndarray  # (N,) float64, C_i per segment index
    safety: np.ndarray  # (N,) float64, C_s
    revisit: np.ndarray  # (N,) float64, C_r
    turn: np.ndarray  # (N,) float64, C_d
    invalid: np.ndarray  # (N,) bool

    def to_dict(self) -> dict[str, Any]:
        def clean(a: np.ndarray) -> list[Any]:
            return [None if not np.isfinite(x) else float(x) for x in a.tolist()]

        return {
            "ranking": [int(i) for i in self.ranking],
            "sorted_scores": clean(self.sorted_scores),
            "scores": clean(self.scores),
            "safety": clean(self.safety),
            "revisit": clean(self.revisit),
            "turn": clean(self.turn),
            "invalid": [int(i) for i in np.flatnonzero(self.invalid)],
        }


class Evaluator:
    """Shell around :data:`evaluate`: validates inputs, applies the NaN policy, returns NumPy.

    ``nan_policy="raise"`` (default): a non-finite input (NaN anywhere; +-inf anywhere except a
    +inf obstacle distance, which means "no obstacle") raises ``ValueError`` naming the field and
    the segments. ``"last"``: those segments are ranked last and reported in
    ``Evaluation.invalid``.
    """

    def __init__(
        self,
        spec: EvaluatorSpec | None = None,
        params: EvaluatorParams | None = None,
        nan_policy: str = "raise",
    ):
        if nan_policy not in ("raise", "last"):
            raise ValueError(f"nan_policy must be 'raise' or 'last', got {nan_policy!r}")
        self.spec = spec or EvaluatorSpec()
        self.params = params or EvaluatorParams.create()
        self.nan_policy = nan_policy

    @staticmethod
    def from_config(cfg: Mapping[str, Any]) -> Evaluator:
        spec = EvaluatorSpec(num_segments=int(cfg.get("num_segments", 11)))
        return Evaluator(
            spec, EvaluatorParams.from_config(cfg), str(cfg.get("nan_policy", "raise"))
        )

    def make_inputs(
        self,
        propositions: np.ndarray | list[int],
        obstacle_distance_m: np.ndarray,
        cover_area_m2: np.ndarray,
        overlap_area_m2: np.ndarray,
        segment_yaw_rad: np.ndarray,
        prev_heading_rad: float,
    ) -> AdvisoryInputs:
        """Validate shapes and build :class:`AdvisoryInputs` from the Proposer's list D."""
        n = self.spec.num_segments
        arrays = {
            "obstacle_distance_m": obstacle_distance_m,
            "cover_area_m2": cover_area_m2,
            "overlap_area_m2": overlap_area_m2,
            "segment_yaw_rad": segment_yaw_rad,
        }
        out = {}
        for k, v in arrays.items():
            a = np.asarray(v, np.float32)
            if a.shape != (n,):
                raise ValueError(f"{k} must have shape ({n},), got {a.shape}")
            out[k] = jnp.asarray(a)
        order = order_from_propositions(propositions)
        if order.shape != (n,):
            raise ValueError(f"propositions must name {n} segments, got {order.shape[0]}")
        bad: dict[str, list[int]] = {}
        for k, v in arrays.items():
            a = np.asarray(v, np.float64)
            # +inf distance means "no obstacle in the sector" and is valid; nothing else is.
            ok = ~np.isnan(a) & (a != -np.inf) if k == "obstacle_distance_m" else np.isfinite(a)
            if not ok.all():
                bad[k] = np.flatnonzero(~ok).tolist()
        if not np.isfinite(prev_heading_rad):
            bad["prev_heading_rad"] = list(range(n))
        if bad and self.nan_policy == "raise":
            raise ValueError(f"non-finite evaluator inputs (field: segment indices): {bad}")
        return AdvisoryInputs(
            order=jnp.asarray(order),
            prev_heading_rad=jnp.asarray(prev_heading_rad, jnp.float32),
            **out,
        )

    def evaluate(self, inputs: AdvisoryInputs) -> Evaluation:
        r = jax.device_get(evaluate(self.spec, self.params, inputs))
        t = r.terms
        return Evaluation(
            ranking=np.asarray(r.ranking, np.int64),
            sorted_scores=np.asarray(r.sorted_scores, np.float64),
            scores=np.asarray(t.score, np.float64),
            safety=np.asarray(t.safety, np.float64),
            revisit=np.asarray(t.revisit, np.float64),
            turn=np.asarray(t.turn, np.float64),
            invalid=np.asarray(t.invalid, bool),
        )


def numpy_reference_scores(
    weights: tuple[float, float, float, float],
    d_safe_m: float,
    order: np.ndarray,
    obstacle_distance_m: np.ndarray,
    cover_area_m2: np.ndarray,
    overlap_area_m2: np.ndarray,
    segment_yaw_rad: np.ndarray,
    prev_heading_rad: float | np.ndarray,
) -> np.ndarray:
    """NumPy port of Eq. merge_criteria in float64 (the tests' and benchmark's reference).

    Broadcasts over leading axes. Non-finite scores (NaN inputs) become +inf.
    """
    l1, l2, l3, l4 = weights
    d = np.asarray(obstacle_distance_m, np.float64)
    cover = np.asarray(cover_area_m2, np.float64)
    overlap = np.asarray(overlap_area_m2, np.float64)
    th = np.asarray(segment_yaw_rad, np.float64)
    prev = np.asarray(prev_heading_rad, np.float64)[..., None]  # (..., 1) against (..., N)
    with np.errstate(invalid="ignore", divide="ignore"):
        c_s = np.maximum(0.0, d_safe_m - d) ** 2
        c_r = np.where(cover > 0, overlap / np.where(cover > 0, cover, 1.0), 0.0)
        c_d = 1.0 - np.cos(th - prev)
        c = l1 * np.asarray(order, np.float64) + l2 * c_s + l3 * c_r + l4 * c_d
    bad = (
        np.isnan(d)
        | (d == -np.inf)
        | ~np.isfinite(cover)
        | ~np.isfinite(overlap)
        | ~np.isfinite(th)
        | ~np.isfinite(prev)
    )
    c = np.where(bad, np.inf, c)
    return np.where(np.isfinite(c), c, np.inf)


def numpy_reference_ranking(scores: np.ndarray, order: np.ndarray) -> np.ndarray:
    """Ascending by score, ties by Order (NumPy port of the tie rule)."""
    return np.lexsort((np.asarray(order), np.asarray(scores)), axis=-1)
