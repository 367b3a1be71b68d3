"""The Evaluator's advisory scoring and ranking (paper appendix "Criteria Design Details").

For a decision with N segments ``D_0..D_(N-1)`` (``D_0`` at the panorama's left edge, behind the
robot round its left; ``D_(N-1)/2`` holds the heading; ``D_(N-1)`` at the right edge), the
Evaluator scores each segment ``i`` with Eq. ``merge_criteria`` over the criteria table of its
spec (:mod:`get_jax.dout.advisory`; the paper's by default)::

    C_i = w_1 C_1,i + w_2 C_2,i + ... + w_C C_C,i      (float32, one summation: merge_scores)
        = l1 * Order(i) + l2 * C_s,i + l3 * C_r,i + l4 * C_d,i   for the paper's table

``w`` is one weight array ``(C,)`` in table order (``EvaluatorParams.w``; its config keys are
``w_<name>``: ``w_order`` is l1, ``w_safety`` l2, ``w_revisit`` l3, ``w_turn`` l4), with the
criteria's own parameters beside it (``d_safe_m``). Sorting ``C`` ascending gives the ranked
list ``D*`` and the sorted scores ``C*``.

Ties are broken deterministically by the Proposer's order (equal scores keep the Proposer's
preference), which is a strict order because ``Order`` is a permutation.

Non-finite inputs (validity rules per input in :mod:`~get_jax.dout.advisory`): ``d_i = +inf``
(no obstacle in the sector) is valid and costs nothing. A NaN in any of a segment's inputs (or
``-inf`` distance, or a NaN previous heading, which affects every segment) marks that segment
*invalid*: its score is ``+inf``, its criterion values NaN (Order(i), which reads only the
Proposer's list, stays defined: ``Criterion.masked``), and it is ranked last (invalid
segments among themselves by the Proposer's order); ``invalid`` is exactly ``scores == +inf``.
The kernels never reorder silently; the shell (:class:`Evaluator`) raises a ``ValueError``
naming the bad inputs unless ``nan_policy="last"``.

Kernels are pure (no jit of their own): :func:`criteria_kernel` ``(C, N)``, :func:`score_kernel`,
:func:`rank_kernel`, :func:`top1_kernel` for one decision; ``*_batch_kernel`` over W weight
vectors x T decisions (params with a leading axis W, inputs with a leading axis T). The batched
kernels compute the weight-independent criteria and the invalid mask once per decision (behind
an optimisation barrier, or passed in: :func:`fixed_terms_kernel`; XLA would otherwise
recompute e.g. the cosine of C_d for every weight) and the weighted sum per (weight, decision,
segment) in one elementwise pass; every path sums with :func:`merge_scores`, so the batched
scores, the single decision's and the shell's are bit-identical. Jitted entries at the bottom:
``evaluate``, ``score_batch`` (and ``score_batch_into``, which writes into a donated output
buffer: on the CPU a fresh 440 MB output costs more in page faults than the scoring itself),
``rank_batch``, ``top1_batch``, ``fixed_terms``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from get_jax.dout import advisory as adv
from get_jax.dout.advisory import CRITERIA, AdvisoryInputs, Criterion
from get_jax.pytree import pytree_dataclass, spec_dataclass, static_field

NAN_POLICIES = ("raise", "last")
SHELL_KEYS = ("num_segments", "nan_policy", "criteria")  # config keys besides weights, params


@spec_dataclass
class EvaluatorSpec:
    """Static shape and criteria table of the evaluator (changing either recompiles)."""

    num_segments: int = 11  # N, odd so the heading lies in D_(N-1)/2
    criteria: tuple[Criterion, ...] = CRITERIA  # the advisory criteria, in the order of w

    def __post_init__(self) -> None:
        n = self.num_segments
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise ValueError(f"EvaluatorSpec.num_segments must be a positive int, got {n!r}")
        object.__setattr__(self, "num_segments", int(n))
        object.__setattr__(self, "criteria", adv.check_table(self.criteria))

    @property
    def names(self) -> tuple[str, ...]:
        return adv.criterion_names(self.criteria)

    @property
    def inputs(self) -> tuple[adv.InputField, ...]:
        return adv.table_inputs(self.criteria)

    def to_dict(self) -> dict[str, Any]:
        """JSON form (criteria by name; :meth:`from_dict` resolves them in the registry)."""
        return {"num_segments": self.num_segments, "criteria": list(self.names)}

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> EvaluatorSpec:
        names = d.get("criteria")
        criteria = adv.resolve(names) if names is not None else CRITERIA
        return EvaluatorSpec(num_segments=int(d.get("num_segments", 11)), criteria=criteria)


def _finite(key: str, v: Any) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        raise ValueError(f"EvaluatorParams.{key} must be a number, got {v!r}") from None
    if not np.isfinite(x):
        raise ValueError(f"EvaluatorParams.{key} must be finite, got {v!r}")
    return x


@pytree_dataclass
class EvaluatorParams:
    """Weights of Eq. merge_criteria and the criteria's parameters (sweepable, never
    recompiles). Read a value by its config key: ``params.w_safety``, ``params.d_safe_m``."""

    w: jax.Array  # (C,) float32, weight per criterion in table order, >= 0 ((W, C) stacked)
    criterion_params: dict[str, jax.Array]  # name -> () float32 ((W,) stacked), e.g. d_safe_m
    names: tuple[str, ...] = static_field()  # the criteria names, the order of w

    @staticmethod
    def create(
        *weights: float, criteria: Sequence[Criterion] = CRITERIA, **values: float
    ) -> EvaluatorParams:
        """Scalar params: ``weights`` positionally in table order and/or ``values`` by config key
        (``w_<name>``, parameter names); the rest take the table's defaults (the paper's).
        Unknown keys, non-finite values and negative weights are refused, naming them."""
        criteria = adv.check_table(criteria)
        wkeys = adv.weight_keys(criteria)
        if len(weights) > len(wkeys):
            raise ValueError(f"{len(weights)} weights for the {len(wkeys)} criteria {wkeys}")
        both = sorted(set(wkeys[: len(weights)]) & set(values))
        if both:
            raise ValueError(f"weights given twice (positionally and as keys): {both}")
        vals = dict(zip(wkeys, weights, strict=False))
        vals.update(values)
        known = adv.config_keys(criteria)
        unknown = sorted(set(vals) - set(known))
        if unknown:
            raise ValueError(
                f"unknown evaluator keys {unknown} for the criteria "
                f"{adv.criterion_names(criteria)}; expected {list(known)}"
            )
        w = []
        for c in criteria:
            x = _finite(c.weight_key, vals.get(c.weight_key, c.default_weight))
            if x < 0:
                raise ValueError(f"EvaluatorParams.{c.weight_key} must be >= 0, got {x!r}")
            w.append(x)
        p = {q.name: _finite(q.name, vals.get(q.name, q.default)) for q in adv.parameters(criteria)}
        return EvaluatorParams(
            w=jnp.asarray(w, jnp.float32),
            criterion_params={k: jnp.asarray(v, jnp.float32) for k, v in p.items()},
            names=adv.criterion_names(criteria),
        )

    @staticmethod
    def from_config(
        cfg: Mapping[str, Any], criteria: Sequence[Criterion] | None = None
    ) -> EvaluatorParams:
        """From ``configs/evaluator/*.yaml``: the keys of the table's weights and parameters
        (``w_order``, ``w_safety``, ``w_revisit``, ``w_turn``, ``d_safe_m``), besides the shell's
        ``num_segments``, ``nan_policy`` and an optional ``criteria`` list of registered names.
        Any other key is refused (a typo such as ``w_savety`` fails at start-up)."""
        if criteria is None:
            criteria = adv.resolve(cfg["criteria"]) if cfg.get("criteria") else CRITERIA
        vals = {k: v for k, v in dict(cfg).items() if k not in SHELL_KEYS}
        return EvaluatorParams.create(criteria=criteria, **vals)

    @staticmethod
    def stack(
        weights: np.ndarray, criteria: Sequence[Criterion] = CRITERIA, **values: Any
    ) -> EvaluatorParams:
        """W weight vectors ``(W, C)`` (table order) -> params with a leading axis W; the
        criteria's parameters by name, each a scalar or ``(W,)`` (defaults: the table's)."""
        criteria = adv.check_table(criteria)
        w = np.asarray(weights, np.float32)
        c = len(criteria)
        if w.ndim != 2 or w.shape[1] != c:
            raise ValueError(
                f"weights must be (W, {c}) for the criteria "
                f"{adv.criterion_names(criteria)}, got {w.shape}"
            )
        if not np.isfinite(w).all():
            raise ValueError("weights must be finite")
        if (w < 0).any():
            bad = sorted({adv.weight_keys(criteria)[j] for j in np.nonzero(w < 0)[1]})
            raise ValueError(f"weights must be >= 0; negative values of {bad}")
        params = adv.parameters(criteria)
        unknown = sorted(set(values) - {q.name for q in params})
        if unknown:
            raise ValueError(
                f"unknown criterion parameters {unknown}; expected {[q.name for q in params]}"
            )
        out = {}
        for q in params:
            try:
                v = np.asarray(values.get(q.name, q.default), np.float32)
                v = np.broadcast_to(v, (len(w),))
            except ValueError:
                raise ValueError(f"{q.name} must be a scalar or ({len(w)},)") from None
            if not np.isfinite(v).all():
                raise ValueError(f"{q.name} must be finite")
            out[q.name] = jnp.asarray(v)
        return EvaluatorParams(jnp.asarray(w), out, adv.criterion_names(criteria))

    def __getattr__(self, name: str) -> Any:
        d = self.__dict__
        if "names" not in d or name.startswith("__"):
            raise AttributeError(name)
        if name.startswith("w_") and name[2:] in d["names"]:
            return d["w"][..., d["names"].index(name[2:])]
        if name in d["criterion_params"]:
            return d["criterion_params"][name]
        raise AttributeError(
            f"EvaluatorParams has no {name!r}; criteria {d['names']}, "
            f"parameters {sorted(d['criterion_params'])}"
        )

    def config(self) -> dict[str, float]:
        """Scalar params as their config dict (``{"w_order": 2.5, ..., "d_safe_m": 1.0}``)."""
        w = np.asarray(self.w, np.float64)
        if w.ndim != 1:
            raise ValueError("config() needs scalar params, these are stacked")
        out = {f"w_{n}": float(v) for n, v in zip(self.names, w, strict=True)}
        out.update({k: float(v) for k, v in self.criterion_params.items()})
        return out


@pytree_dataclass
class AdvisoryTerms:
    """Per-segment criteria and the merged score (kernel output)."""

    terms: jax.Array  # (C, N) float32, C_c,i in table order (NaN where invalid, but Order)
    score: jax.Array  # (N,) float32, C_i (+inf where invalid)

    @property
    def invalid(self) -> Any:
        """(N,) bool, a non-finite input made this segment's score undefined."""
        return self.score == np.inf


class Ranking(NamedTuple):
    """The Evaluator's ranked list D* and the scores it came from (the criteria themselves:
    :func:`score_kernel`). Two outputs, as each output of a jitted call costs ~4 us on the CPU,
    and a NamedTuple, which JAX rebuilds faster than a dataclass (~2 us a call)."""

    ranking: jax.Array  # (N,) int32, D*: segment indices, best first
    scores: jax.Array  # (N,) float32, C_i per segment index (+inf for invalid)

    @property
    def sorted_scores(self) -> Any:
        """(N,) float32, C*: the scores of D* (ascending; +inf for invalid)."""
        return self.scores[self.ranking]

    @property
    def invalid(self) -> Any:
        return self.scores == np.inf


# ---------------------------------------------------------------------------------------------
# Kernels


def _check(spec: EvaluatorSpec, params: EvaluatorParams, inputs: AdvisoryInputs) -> None:
    """Static checks (names and shapes, at trace time): errors name what was wrong."""
    if tuple(params.names) != spec.names:
        raise ValueError(
            f"params are for the criteria {tuple(params.names)}, the spec has {spec.names}"
        )
    missing = [f.name for f in spec.inputs if f.name not in inputs]
    if missing:
        raise ValueError(
            f"advisory inputs missing {missing} (the criteria {spec.names} read "
            f"{[f.name for f in spec.inputs]})"
        )
    n = spec.num_segments
    for f in spec.inputs:
        shape = tuple(np.shape(inputs[f.name]))
        want = f.shape(n)
        if shape[len(shape) - len(want) :] != want or len(shape) < len(want):
            raise ValueError(f"advisory input {f.name} must end in shape {want}, got {shape}")


def _own_params(c: Criterion, params: Mapping[str, jax.Array]) -> dict[str, jax.Array]:
    return {q.name: params[q.name] for q in c.params}


def _term(spec: EvaluatorSpec, c: Criterion, params: Mapping[str, jax.Array], x: AdvisoryInputs):
    v = jnp.asarray(c.fn(_own_params(c, params), x), jnp.float32)
    return jnp.broadcast_to(v, (spec.num_segments,))


def _invalid_inputs(spec: EvaluatorSpec, x: AdvisoryInputs) -> jax.Array:
    """(N,) bool: a segment with an input that breaks its validity rule."""
    bad = jnp.zeros(spec.num_segments, bool)
    for f in spec.inputs:
        if not f.integer:
            bad = bad | ~f.valid(jnp.asarray(x[f.name]))
    return bad


def merge_scores(w: Sequence[Any], terms: Sequence[Any], bad: Any) -> jax.Array:
    """C_i = sum_c w_c C_c,i (+inf where ``bad`` or not finite), the one summation every path
    uses (single decision, batched, rescore), written so that the compiler has exactly one way
    to fuse it.

    XLA on the CPU (and GPU) contracts ``a*b + c`` into an FMA; in ``w_0 C_0 + w_1 C_1`` it may
    fuse either product, and which one it picks depended on the surrounding fusion (the single
    and batched kernels differed by 1 ulp in 5% of the scores). So the first product is rounded
    on its own behind a select, ``s = where(bad, inf, w_1 C_1)``, and every later step
    ``s + w_c C_c`` (``c = 0, 2, 3, ...``) has one product to fuse: the same bits everywhere,
    and the bits of the evaluator before the criteria table (which fused that way).
    """
    if len(terms) == 1:
        s = jnp.where(bad, jnp.inf, w[0] * terms[0])
    else:
        s = jnp.where(bad, jnp.inf, w[1] * terms[1])
        for k in (0, *range(2, len(terms))):
            s = s + w[k] * terms[k]
    return jnp.where(bad | ~jnp.isfinite(s), jnp.inf, s)


def _split(spec: EvaluatorSpec) -> tuple[list[int], list[int]]:
    """Indices of the criteria without parameters (weight-independent) and with them."""
    fixed = [k for k, c in enumerate(spec.criteria) if not c.params]
    return fixed, [k for k, c in enumerate(spec.criteria) if c.params]


def _decision_terms(spec: EvaluatorSpec, x: AdvisoryInputs) -> tuple[list[jax.Array], jax.Array]:
    """The weight-independent criteria (N,) each and the invalid-input mask (N,) of one
    decision."""
    fixed, _ = _split(spec)
    return [_term(spec, spec.criteria[k], {}, x) for k in fixed], _invalid_inputs(spec, x)


def _computed_once(terms: list[jax.Array], bad: jax.Array) -> tuple[list[jax.Array], jax.Array]:
    """``terms`` stacked into one array and ``bad`` behind an optimisation barrier, so XLA
    materialises them once instead of fusing (recomputing) them into every weight's scores;
    as separate arrays XLA still fused C_d's cosine into the (W, T, N) pass (4x slower)."""
    if not terms:
        return [], lax.optimization_barrier(bad)
    stacked, bad = lax.optimization_barrier((jnp.stack(terms), bad))
    return [stacked[k] for k in range(len(terms))], bad


def _tuned_terms(
    spec: EvaluatorSpec, p: Mapping[str, jax.Array], x: AdvisoryInputs
) -> list[jax.Array]:
    """The criteria with parameters (N,) each of one decision under parameters ``p``."""
    _, tuned = _split(spec)
    return [_term(spec, spec.criteria[k], p, x) for k in tuned]


def _scores(
    spec: EvaluatorSpec,
    w: Sequence[jax.Array],
    once: list[jax.Array],
    each: list[jax.Array],
    bad: jax.Array,
) -> tuple[list[jax.Array], jax.Array]:
    """(terms in table order, score) from the weight-independent terms ``once``, the terms with
    parameters ``each`` and the weights ``w`` (one per criterion, broadcastable)."""
    fixed, tuned = _split(spec)
    terms: list[Any] = [None] * len(spec.criteria)
    for k, v in zip(fixed, once, strict=True):
        terms[k] = v
    for k, v in zip(tuned, each, strict=True):
        terms[k] = v
    return terms, merge_scores(w, terms, bad)


def criteria_kernel(
    spec: EvaluatorSpec, params: EvaluatorParams, inputs: AdvisoryInputs
) -> jax.Array:
    """Criterion values ``(C, N)`` float32 of one decision, rows in table order (raw: NaN
    inputs give whatever the criterion makes of them; :func:`score_kernel` masks them)."""
    _check(spec, params, inputs)
    return jnp.stack([_term(spec, c, params.criterion_params, inputs) for c in spec.criteria])


def score_kernel(
    spec: EvaluatorSpec, params: EvaluatorParams, inputs: AdvisoryInputs
) -> AdvisoryTerms:
    """Advisory criteria ``(C, N)`` and merged score C ``(N,)`` of one decision."""
    _check(spec, params, inputs)
    if np.ndim(params.w) != 1:
        raise ValueError(
            f"score_kernel needs one weight vector ({len(spec.criteria)},), got "
            f"{np.shape(params.w)} (the *_batch kernels take stacked params)"
        )
    once, bad = _decision_terms(spec, inputs)
    each = _tuned_terms(spec, params.criterion_params, inputs)
    w = [params.w[k] for k in range(len(spec.criteria))]
    terms, score = _scores(spec, w, once, each, bad)
    masked = np.asarray([c.masked for c in spec.criteria])[:, None]
    invalid = score == jnp.inf
    return AdvisoryTerms(
        terms=jnp.where(invalid[None, :] & masked, jnp.nan, jnp.stack(terms)), score=score
    )


def rank_kernel(spec: EvaluatorSpec, params: EvaluatorParams, inputs: AdvisoryInputs) -> Ranking:
    """Score one decision and sort ascending: D* (N,) and C (N,), ties by the Proposer's
    order."""
    score = score_kernel(spec, params, inputs).score
    return Ranking(ranking=_ranking(score, inputs.order), scores=score)


def _sort_key(score: jax.Array) -> jax.Array:
    """The score's bits mapped to an int32 that orders as the float does (``-0.0`` ties
    ``+0.0``, as in ``jnp.lexsort`` and NumPy; scores are never NaN)."""
    bits = lax.bitcast_convert_type(score, jnp.int32)
    return jnp.where(bits < 0, jnp.int32(-(2**31)) - bits, bits)


def _ranking(score: jax.Array, order: jax.Array) -> jax.Array:
    """D* (N,) int32: segments ascending by score, ties by Order (a strict total order).

    One sort of integer keys (:func:`_sort_key`, then Order): XLA's float sort comparator cost
    ~5 us more per decision on the CPU. (Ranking by counting predecessors in an (N, N)
    comparison and scattering the inverse permutation was faster still, but inside the shell's
    graph it returned a D* with a segment twice, for reasons not found; a sort cannot.)"""
    n = score.shape[-1]
    return lax.sort((_sort_key(score), order, jnp.arange(n, dtype=jnp.int32)), num_keys=2)[2]


def _ranking_and_sorted(score: jax.Array, order: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(D*, C*): :func:`_ranking` and the scores in that order, both from the sort's outputs."""
    n = score.shape[-1]
    out = lax.sort((_sort_key(score), order, jnp.arange(n, dtype=jnp.int32), score), num_keys=2)
    return out[2], out[3]


def _top1(n: int, score_at: Any, order_at: Any) -> jax.Array:
    """Index of the first segment under (score, order): an unrolled pass over the N segments
    (elementwise under batching; XLA's CPU reductions over 11 candidates are slow)."""
    best_s, best_o = score_at(0), order_at(0)
    best_i = jnp.zeros(jnp.shape(best_s), jnp.int32)
    for i in range(1, n):
        s, o = score_at(i), order_at(i)
        better = (s < best_s) | ((s == best_s) & (o < best_o))
        best_s = jnp.where(better, s, best_s)
        best_o = jnp.where(better, o, best_o)
        best_i = jnp.where(better, jnp.int32(i), best_i)
    return best_i


def top1_kernel(spec: EvaluatorSpec, params: EvaluatorParams, inputs: AdvisoryInputs) -> jax.Array:
    """D*_0 only (the direction the robot takes), same tie rule as :func:`rank_kernel`. () int32."""
    score = score_kernel(spec, params, inputs).score
    order = inputs.order
    return _top1(spec.num_segments, lambda i: score[i], lambda i: order[i])


def _rank_by_counting(n: int, score_at: Any, order_at: Any) -> jax.Array:
    """D* (..., N) int32 by counting predecessors (N^2 elementwise comparisons, no sort)."""
    pos = []
    for i in range(n):
        c = jnp.int32(0)
        for j in range(n):
            if j != i:
                ahead = (score_at(j) < score_at(i)) | (
                    (score_at(j) == score_at(i)) & (order_at(j) < order_at(i))
                )
                c = c + ahead.astype(jnp.int32)
        pos.append(c)
    ranking = []
    for k in range(n):
        r = jnp.int32(0)
        for i in range(n):
            r = r + jnp.where(pos[i] == k, jnp.int32(i), jnp.int32(0))
        ranking.append(r)
    return jnp.stack(ranking, axis=-1)


def rank_by_counting_kernel(
    spec: EvaluatorSpec, params: EvaluatorParams, inputs: AdvisoryInputs
) -> jax.Array:
    """D* (N,) int32 like :func:`rank_kernel`, by counting predecessors (no sort)."""
    score = score_kernel(spec, params, inputs).score
    order = inputs.order
    return _rank_by_counting(spec.num_segments, lambda i: score[i], lambda i: order[i])


def fixed_terms_kernel(spec: EvaluatorSpec, inputs: AdvisoryInputs) -> tuple[jax.Array, jax.Array]:
    """The weight-independent part of the batched scores of T decisions (inputs with a leading
    axis T): the criteria without parameters ``(F, T, N)`` float32 (in table order among them)
    and the invalid-input mask ``(T, N)`` bool. The batched kernels compute it themselves; a
    caller whose one jitted call would let XLA fuse it (C_d's cosine) into a large consumer
    computes it in a call of its own and passes it in (``fixed=``; ``experiments.rescore``)."""
    o, bad = jax.vmap(lambda x: _decision_terms(spec, x))(inputs)
    stacked = jnp.stack(o) if o else jnp.zeros((0, *bad.shape), jnp.float32)
    return stacked, bad


def batch_scores(
    spec: EvaluatorSpec,
    params: EvaluatorParams,
    inputs: AdvisoryInputs,
    fixed: tuple[jax.Array, jax.Array] | None = None,
):
    """Scores ``(W, T, N)`` float32 for W weight vectors x T decisions (params with a leading
    axis W, inputs with a leading axis T); equal bit for bit to :func:`score_kernel`'s.

    Criteria without parameters and the invalid mask are computed once per decision ``(T, N)``
    behind an optimisation barrier (:func:`_computed_once`; XLA would otherwise recompute e.g.
    C_d's cosine for every weight vector: 10x slower); criteria with parameters (C_s:
    ``d_safe_m`` may differ per weight vector) and the weighted sum are one elementwise
    expression over ``(W, T, N)`` that XLA fuses into its consumer (the output, or the
    per-segment passes of :func:`top1_batch_kernel`).
    """
    c = len(spec.criteria)
    w = params.w
    if w.ndim != 2:
        raise ValueError(f"batched params need weights (W, {c}), got {w.shape}")
    if np.ndim(inputs.order) != 2:
        raise ValueError(
            f"batched inputs need order (T, {spec.num_segments}), got {np.shape(inputs.order)}"
        )
    _check(spec, params, inputs)
    if fixed is None:
        once, bad = _computed_once(*jax.vmap(lambda x: _decision_terms(spec, x))(inputs))
    else:
        stacked, bad = fixed
        n_fixed = len(_split(spec)[0])
        t_n = np.shape(inputs.order)
        if tuple(stacked.shape) != (n_fixed, *t_n) or tuple(bad.shape) != t_n:
            raise ValueError(f"fixed terms must be ({n_fixed}, *{t_n}) and {t_n}, got "
                             f"{stacked.shape} and {bad.shape}")  # fmt: skip
        once = [stacked[k] for k in range(n_fixed)]
    each = jax.vmap(jax.vmap(lambda p, x: _tuned_terms(spec, p, x), (None, 0)), (0, None))(
        params.criterion_params, inputs
    )  # (W, T, N) each
    _, s = _scores(
        spec, [w[:, k, None, None] for k in range(c)], [v[None] for v in once], each, bad[None]
    )
    return s


def score_batch_kernel(
    spec: EvaluatorSpec, params: EvaluatorParams, inputs: AdvisoryInputs
) -> jax.Array:
    """Scores (W, T, N) for W weight vectors x T decisions (params (W,), inputs (T, N))."""
    return batch_scores(spec, params, inputs)


def score_batch_into_kernel(
    spec: EvaluatorSpec, params: EvaluatorParams, inputs: AdvisoryInputs, out: jax.Array
) -> jax.Array:
    """:func:`score_batch_kernel` written over ``out`` (W, T, N) float32 (jit it donating
    ``out``, as :data:`score_batch_into` does: the result then reuses out's memory)."""
    w, t, n = params.w.shape[0], np.shape(inputs.order)[0], spec.num_segments
    if tuple(out.shape) != (w, t, n) or out.dtype != jnp.float32:
        raise ValueError(f"out must be float32 ({w}, {t}, {n}), got {out.dtype} {out.shape}")
    return lax.dynamic_update_slice(out, batch_scores(spec, params, inputs), (0, 0, 0))


def rank_batch_kernel(
    spec: EvaluatorSpec, params: EvaluatorParams, inputs: AdvisoryInputs
) -> jax.Array:
    """D* (W, T, N) int32 for W weight vectors x T decisions (by counting, no sort)."""
    s = batch_scores(spec, params, inputs)
    order = inputs.order
    return _rank_by_counting(spec.num_segments, lambda i: s[..., i], lambda i: order[None, :, i])


def top1_batch_kernel(
    spec: EvaluatorSpec,
    params: EvaluatorParams,
    inputs: AdvisoryInputs,
    fixed: tuple[jax.Array, jax.Array] | None = None,
) -> jax.Array:
    """D*_0 (W, T) int32 for W weight vectors x T decisions (what the ablation sweeps need);
    ``fixed``: :func:`fixed_terms_kernel`'s result, if computed apart. (A segment-major copy
    of the terms, for contiguous per-segment rows, measured no faster.)"""
    s = batch_scores(spec, params, inputs, fixed)
    order = inputs.order
    return _top1(spec.num_segments, lambda i: s[..., i], lambda i: order[None, :, i])


def _packed_layout(spec: EvaluatorSpec) -> tuple[tuple[adv.InputField, ...], ...]:
    """The rows of the shell's packed input array: Order, the other per-segment inputs, then
    one row per per-decision input (its value repeated)."""
    rest = spec.inputs[1:]
    return (
        spec.inputs[:1],
        tuple(f for f in rest if f.per_segment),
        tuple(f for f in rest if not f.per_segment),
    )


def _evaluation_table(spec: EvaluatorSpec, params: EvaluatorParams, packed: jax.Array) -> jax.Array:
    """The shell's one-transfer form of :func:`rank_kernel`: one decision's inputs packed in one
    (F, N) float32 array (:func:`_packed_layout`; integers are exact below 2^24) -> one
    (C + 2, N) float32 array: rows D* (exact small integers), C* (the scores of D*), then the
    C criteria per segment index."""
    order, per_segment, per_decision = _packed_layout(spec)
    k = 1 + len(per_segment)
    x = {order[0].name: packed[0].astype(jnp.int32)}
    x.update({f.name: packed[1 + i].astype(f.dtype) for i, f in enumerate(per_segment)})
    x.update({f.name: packed[k + i, 0].astype(f.dtype) for i, f in enumerate(per_decision)})
    x = AdvisoryInputs(x)
    t = score_kernel(spec, params, x)
    # C* from the sort's output: taking C_i from the score instead let XLA recompute the score
    # in the output's fusion (3x slower)
    ranking, c_star = _ranking_and_sorted(t.score, x.order)
    return jnp.concatenate([ranking.astype(jnp.float32)[None], c_star[None], t.terms])


evaluate = jax.jit(rank_kernel)
score_batch = jax.jit(score_batch_kernel)
score_batch_into = jax.jit(score_batch_into_kernel, donate_argnums=3)
rank_batch = jax.jit(rank_batch_kernel)
top1_batch = jax.jit(top1_batch_kernel)
_evaluate_table = jax.jit(_evaluation_table)
fixed_terms = jax.jit(fixed_terms_kernel)


# ---------------------------------------------------------------------------------------------
# Host shell


def order_from_propositions(
    propositions: np.ndarray | Sequence[int], num_segments: int | None = None
) -> np.ndarray:
    """Proposer's list D (segment indices, best first; (..., N)) -> Order (..., N) int32 (its
    inverse). ``num_segments``: the N it must name (a ValueError otherwise)."""
    d = np.asarray(propositions)
    n = d.shape[-1] if d.ndim else 0
    if num_segments is not None and (d.ndim != 1 or n != num_segments):
        raise ValueError(f"propositions must name {num_segments} segments, got {d.tolist()}")
    if d.ndim == 1 and d.dtype.kind in "iu":
        order = np.full(n, -1, np.int32)
        ok = n > 0 and 0 <= d.min() and d.max() < n
        if ok:
            order[d] = np.arange(n, dtype=np.int32)
        if ok and order.min() >= 0:
            return order
        raise ValueError(f"propositions must be a permutation of 0..{n - 1}, got {d.tolist()}")
    d = d.astype(np.int64)
    if not np.array_equal(np.sort(d, axis=-1), np.broadcast_to(np.arange(n), d.shape)):
        raise ValueError(f"propositions must be a permutation of 0..{n - 1}, got {d.tolist()}")
    order = np.empty_like(d)
    np.put_along_axis(order, d, np.broadcast_to(np.arange(n), d.shape), axis=-1)
    return order.astype(np.int32)


def _clean(a: np.ndarray) -> list[Any]:
    return [None if not np.isfinite(x) else float(x) for x in a.tolist()]


@dataclasses.dataclass(frozen=True)
class Evaluation:
    """Host-side result of one decision (NumPy). A criterion's values are also attributes
    (``evaluation.safety``)."""

    ranking: np.ndarray  # (N,) int64, D*
    sorted_scores: np.ndarray  # (N,) float64, C*
    scores: np.ndarray  # (N,) float64, C_i per segment index
    terms: dict[str, np.ndarray]  # criterion name -> (N,) float64, C_c,i (NaN where invalid)
    invalid: np.ndarray  # (N,) bool
    recorded: tuple[str, ...] = ()  # the criteria to_dict writes (Criterion.recorded)

    def __getattr__(self, name: str) -> Any:
        terms = self.__dict__.get("terms")
        if terms is None or name not in terms:
            raise AttributeError(name)
        return terms[name]

    def to_dict(self) -> dict[str, Any]:
        return {
            "ranking": [int(i) for i in self.ranking],
            "sorted_scores": _clean(self.sorted_scores),
            "scores": _clean(self.scores),
            **{k: _clean(self.terms[k]) for k in self.recorded},
            "invalid": [int(i) for i in np.flatnonzero(self.invalid)],
        }


class Evaluator:
    """Shell around the kernels: validates inputs, applies the NaN policy, returns NumPy.

    ``nan_policy="raise"`` (default): an invalid input (NaN anywhere; +-inf anywhere except a
    +inf obstacle distance, which means "no obstacle") raises ``ValueError`` naming the input and
    the segments. ``"last"``: those segments are ranked last and reported in
    ``Evaluation.invalid``.
    """

    def __init__(
        self,
        spec: EvaluatorSpec | None = None,
        params: EvaluatorParams | None = None,
        nan_policy: str = "raise",
    ):
        if nan_policy not in NAN_POLICIES:
            raise ValueError(f"nan_policy must be one of {NAN_POLICIES}, got {nan_policy!r}")
        self.spec = spec or EvaluatorSpec()
        self.params = params or EvaluatorParams.create(criteria=self.spec.criteria)
        if tuple(self.params.names) != self.spec.names:
            raise ValueError(
                f"params are for the criteria {tuple(self.params.names)}, the spec "
                f"has {self.spec.names}"
            )
        if np.ndim(self.params.w) != 1:
            raise ValueError("the Evaluator needs scalar params (one weight vector)")
        self.nan_policy = nan_policy
        self._names = [f.name for f in self.spec.inputs]
        self._fields = self.spec.inputs[1:]  # all but Order
        _, per_segment, per_decision = _packed_layout(self.spec)
        self._rows = per_segment + per_decision  # packed rows 1.. (after Order)
        self._packed_shape = (1 + len(self._rows), self.spec.num_segments)
        self._recorded = tuple(c.name for c in self.spec.criteria if c.recorded)
        self._criteria_names = self.spec.names

    @staticmethod
    def from_config(
        cfg: Mapping[str, Any], criteria: Sequence[Criterion] | None = None
    ) -> Evaluator:
        """From ``configs/evaluator/*.yaml`` (see :meth:`EvaluatorParams.from_config`)."""
        if criteria is None:
            criteria = adv.resolve(cfg["criteria"]) if cfg.get("criteria") else CRITERIA
        spec = EvaluatorSpec(num_segments=int(cfg.get("num_segments", 11)), criteria=criteria)
        return Evaluator(
            spec, EvaluatorParams.from_config(cfg, criteria), str(cfg.get("nan_policy", "raise"))
        )

    def make_inputs(
        self,
        propositions: np.ndarray | Sequence[int],
        inputs: AdvisoryInputs | Mapping[str, Any] | None = None,
        **values: Any,
    ) -> AdvisoryInputs:
        """Validate and build the inputs of one decision from the Proposer's list D, the
        map-side ``inputs`` (inputs the table does not read are left out) and ``values`` by
        input name (each must be one the table reads). Host NumPy (float32 / int32), checked
        after the cast to float32."""
        n = self.spec.num_segments
        if values:
            unknown = sorted(set(values) - set(self._names))
            if unknown:
                raise ValueError(
                    f"{unknown} are not inputs of the criteria {self.spec.names}; "
                    f"expected {self._names[1:]}"
                )
        given = inputs.values if isinstance(inputs, AdvisoryInputs) else (inputs or {})
        if values:
            given = {**given, **values}
        missing = [k for k in self._names[1:] if k not in given]
        if missing:
            raise ValueError(
                f"evaluator inputs missing {missing} (the criteria "
                f"{self.spec.names} read {self._names[1:]})"
            )
        out: dict[str, Any] = {adv.ORDER_INPUT.name: order_from_propositions(propositions, n)}
        bad = False
        for f in self._fields:
            v = np.asarray(given[f.name], f.dtype)
            if v.shape != f.shape(n):
                raise ValueError(f"{f.name} must have shape {f.shape(n)}, got {v.shape}")
            out[f.name] = v
            if not f.integer:
                bad = bad or not (
                    np.isfinite(v).all() or (f.inf_ok and not (np.isnan(v) | (v == -np.inf)).any())
                )
        if bad and self.nan_policy == "raise":
            raise ValueError(
                f"non-finite evaluator inputs (field: segment indices): {self._bad(out)}"
            )
        return AdvisoryInputs(out)

    def _bad(self, x: Mapping[str, np.ndarray]) -> dict[str, list[int]]:
        n = self.spec.num_segments
        out = {}
        for f in self._fields:
            ok = f.valid(x[f.name])
            if not np.all(ok):
                out[f.name] = np.flatnonzero(~ok).tolist() if f.per_segment else list(range(n))
        return out

    def evaluate(self, inputs: AdvisoryInputs) -> Evaluation:
        """Score and rank one decision (inputs from :meth:`make_inputs`): one packed transfer
        in, one out."""
        x = inputs.values
        try:
            packed = np.empty(self._packed_shape, np.float32)
            packed[0] = x[adv.ORDER_INPUT.name]
            for i, f in enumerate(self._rows):
                packed[1 + i] = x[f.name]
        except KeyError:
            inputs.select(self._names)  # raises, naming what is missing
            raise
        table = np.asarray(_evaluate_table(self.spec, self.params, packed))
        ranking = table[0].astype(np.int64)
        sorted_scores = table[1].astype(np.float64)
        scores = np.empty_like(sorted_scores)
        scores[ranking] = sorted_scores
        terms = table[2:].astype(np.float64)
        return Evaluation(
            ranking=ranking,
            sorted_scores=sorted_scores,
            scores=scores,
            terms=dict(zip(self._criteria_names, terms, strict=True)),
            invalid=scores == np.inf,
            recorded=self._recorded,
        )
