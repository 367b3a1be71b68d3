from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from get_jax.dout import advisory as adv
from get_jax.dout.advisory import AdvisoryInputs
from get_jax.dout.evaluator import (
    Evaluator,
    EvaluatorParams,
    EvaluatorSpec,
    evaluate,
    order_from_propositions,
    rank_batch,
    rank_batch_kernel,
    rank_kernel,
    score_batch,
    score_batch_into,
    score_kernel,
    top1_batch,
)
from get_jax.testing import TraceCounter
from tests.dout._evaluator_ref import numpy_reference_ranking, numpy_reference_scores

CONFIGS = Path(__file__).resolve().parents[2] / "configs"

N = 11
SPEC = EvaluatorSpec(N)
PAPER = (2.5, 10.0, 3.0, 1.5)


def random_inputs(rng, n=N, t=None):
    shape = (n,) if t is None else (t, n)
    d = rng.uniform(0.0, 3.0, shape)
    cover = rng.uniform(0.0, 30.0, shape)
    cover = np.where(rng.random(shape) < 0.1, 0.0, cover)
    overlap = cover * rng.uniform(0.0, 1.0, shape)
    yaw = rng.uniform(-np.pi, np.pi, shape)
    prev = rng.uniform(-np.pi, np.pi, shape[:-1])
    props = np.stack([rng.permutation(n) for _ in range(1 if t is None else t)])
    order = order_from_propositions(props)
    if t is None:
        order = order[0]
    return order, d, cover, overlap, yaw, prev


def to_inputs(order, d, cover, overlap, yaw, prev):
    f = lambda a: jnp.asarray(np.asarray(a, np.float32))  # noqa: E731
    return AdvisoryInputs.of(
        order=jnp.asarray(order, jnp.int32),
        obstacle_distance_m=f(d),
        cover_area_m2=f(cover),
        overlap_area_m2=f(overlap),
        segment_yaw_rad=f(yaw),
        prev_heading_rad=f(prev),
    )


def map_side(d, cover, overlap, yaw, prev):
    """The inputs the map stack and the decision loop hand the Evaluator (all but Order)."""
    return AdvisoryInputs.of(
        obstacle_distance_m=d,
        cover_area_m2=cover,
        overlap_area_m2=overlap,
        segment_yaw_rad=yaw,
        prev_heading_rad=prev,
    )


def test_paper_config_loads_with_readable_names():
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(str(CONFIGS), version_base=None):
        cfg = compose(config_name=None, overrides=["+evaluator=paper"])
    ev = Evaluator.from_config(cfg.evaluator)
    p = ev.params
    got = (float(p.w_order), float(p.w_safety), float(p.w_revisit), float(p.w_turn))
    assert got == PAPER and tuple(np.asarray(p.w).tolist()) == PAPER
    assert float(p.d_safe_m) == 1.0
    assert ev.spec.names == ("order", "safety", "revisit", "turn")
    # the config's keys are the table's, no more, no fewer
    keys = set(cfg.evaluator) - {"num_segments", "nan_policy", "criteria"}  # shell keys
    assert keys == set(adv.config_keys(adv.CRITERIA))
    assert p.config() == dict(zip(adv.config_keys(adv.CRITERIA), (*PAPER, 1.0), strict=True))
    assert adv.default_weights(adv.CRITERIA) == PAPER and adv.D_SAFE.default == 1.0
    # the ablation sweeps' overrides still work
    with initialize_config_dir(str(CONFIGS), version_base=None):
        off = compose(config_name=None, overrides=["+evaluator=paper", "evaluator.w_safety=0"])
    assert float(Evaluator.from_config(off.evaluator).params.w_safety) == 0.0


def test_hand_computed_decision():
    # Proposer D = 0..10 (Order(i) = i); segment 1 is 0.5 m from an obstacle; segment 2 fully
    # explored; heading theta_(t-1) = theta_5.
    n = N
    d = np.full(n, 5.0)
    d[1] = 0.5
    cover = np.full(n, 10.0)
    overlap = np.zeros(n)
    overlap[2] = 10.0
    yaw = np.zeros(n)
    yaw[0] = np.pi
    ev = Evaluator()
    r = ev.evaluate(ev.make_inputs(list(range(n)), map_side(d, cover, overlap, yaw, 0.0)))
    expected = 2.5 * np.arange(n, dtype=float)
    expected[1] += 10.0 * 0.25
    expected[2] += 3.0
    expected[0] += 1.5 * 2.0
    np.testing.assert_allclose(r.scores, expected, rtol=1e-6)
    assert r.ranking.tolist() == np.lexsort((np.arange(n), expected)).tolist()
    np.testing.assert_allclose(r.sorted_scores, np.sort(expected), rtol=1e-6)
    assert r.safety[1] == 0.25 and r.revisit[2] == 1.0 and r.turn[0] == 2.0
    assert list(r.to_dict()) == ["ranking", "sorted_scores", "scores", "safety", "revisit", "turn",
                                 "invalid"]  # fmt: skip


@settings(deadline=None, max_examples=40)
@given(seed=st.integers(0, 2**31 - 1), w=st.tuples(*[st.floats(0.0, 20.0)] * 4))
def test_matches_numpy_port(seed, w):
    rng = np.random.default_rng(seed)
    order, d, cover, overlap, yaw, prev = random_inputs(rng)
    params = EvaluatorParams.create(*w, d_safe_m=1.0)
    r = jax.device_get(rank_kernel(SPEC, params, to_inputs(order, d, cover, overlap, yaw, prev)))
    f32 = lambda a: np.asarray(a, np.float32).astype(np.float64)  # noqa: E731
    ref = numpy_reference_scores(
        w, 1.0, order, f32(d), f32(cover), f32(overlap), f32(yaw), f32(prev)
    )
    np.testing.assert_allclose(r.scores, ref, rtol=1e-5, atol=1e-4)
    # JAX's ranking sorts the reference scores (up to float32 rounding).
    assert np.all(np.diff(ref[r.ranking]) >= -1e-3)
    assert sorted(r.ranking.tolist()) == list(range(N))


@settings(deadline=None, max_examples=30)
@given(seed=st.integers(0, 2**31 - 1), n_tied=st.integers(2, N))
def test_ties_broken_by_proposer_order(seed, n_tied):
    rng = np.random.default_rng(seed)
    order = order_from_propositions(rng.permutation(N))
    # w_order = 0 and identical inputs on a subset -> exactly equal scores there.
    d = rng.uniform(0, 2, N)
    cover = rng.uniform(1, 10, N)
    overlap = cover * rng.uniform(0, 1, N)
    yaw = rng.uniform(-3, 3, N)
    tied = rng.choice(N, n_tied, replace=False)
    d[tied], cover[tied], overlap[tied], yaw[tied] = (
        d[tied[0]],
        cover[tied[0]],
        overlap[tied[0]],
        yaw[tied[0]],
    )
    params = EvaluatorParams.create(0.0, 10.0, 3.0, 1.5)
    r = jax.device_get(rank_kernel(SPEC, params, to_inputs(order, d, cover, overlap, yaw, 0.3)))
    pos = {int(s): k for k, s in enumerate(r.ranking)}
    tied_sorted = sorted(tied.tolist(), key=lambda i: order[i])
    assert [pos[i] for i in tied_sorted] == sorted(pos[i] for i in tied_sorted)
    ref = numpy_reference_ranking(np.asarray(r.scores), order)
    assert r.ranking.tolist() == ref.tolist()


@settings(deadline=None, max_examples=30)
@given(
    seed=st.integers(0, 2**31 - 1),
    k=st.integers(1, 4),
    field=st.sampled_from(
        ["obstacle_distance_m", "cover_area_m2", "overlap_area_m2", "segment_yaw_rad"]
    ),
)
def test_nan_is_ranked_last_explicitly_never_silently(seed, k, field):
    rng = np.random.default_rng(seed)
    order, d, cover, overlap, yaw, prev = random_inputs(rng)
    clean = to_inputs(order, d, cover, overlap, yaw, prev)
    bad_idx = rng.choice(N, k, replace=False)
    arr = np.asarray(getattr(clean, field)).copy()
    arr[bad_idx] = np.nan
    dirty = clean.replace(**{field: jnp.asarray(arr)})
    params = EvaluatorParams.create()
    r0 = jax.device_get(rank_kernel(SPEC, params, clean))
    r1 = jax.device_get(rank_kernel(SPEC, params, dirty))
    assert set(np.flatnonzero(r1.invalid).tolist()) == set(bad_idx.tolist())
    # criteria NaN on invalid segments, but Order (the Proposer's list) stays defined
    t1 = jax.device_get(score_kernel(SPEC, params, dirty))
    assert np.all(np.isnan(t1.terms[1:, bad_idx])) and np.all(t1.terms[0] == order)
    np.testing.assert_array_equal(t1.score, r1.scores)
    assert set(r1.ranking[-k:].tolist()) == set(bad_idx.tolist())
    assert np.all(np.isinf(r1.sorted_scores[-k:]))
    # The valid segments keep their relative order.
    keep = [i for i in r0.ranking.tolist() if i not in set(bad_idx.tolist())]
    assert r1.ranking[:-k].tolist() == keep
    # The shell raises by default, naming the field.
    ev = Evaluator()
    vals = {
        f: np.asarray(getattr(clean, f))
        for f in ["obstacle_distance_m", "cover_area_m2", "overlap_area_m2", "segment_yaw_rad"]
    }
    vals[field] = arr
    props = np.argsort(order)
    with pytest.raises(ValueError, match=field):
        ev.make_inputs(props, prev_heading_rad=float(prev), **vals)
    ev_last = Evaluator(nan_policy="last")
    res = ev_last.evaluate(ev_last.make_inputs(props, prev_heading_rad=float(prev), **vals))
    assert res.to_dict()["invalid"] == sorted(bad_idx.tolist())
    assert res.ranking.tolist() == np.asarray(r1.ranking).tolist()


def test_inf_distance_means_no_obstacle_and_nan_heading_invalidates_all():
    rng = np.random.default_rng(0)
    order, d, cover, overlap, yaw, prev = random_inputs(rng)
    d[3] = np.inf
    r = jax.device_get(
        rank_kernel(SPEC, EvaluatorParams.create(), to_inputs(order, d, cover, overlap, yaw, prev))
    )
    t = jax.device_get(
        score_kernel(SPEC, EvaluatorParams.create(), to_inputs(order, d, cover, overlap, yaw, prev))
    )
    assert not r.invalid.any() and t.terms[1, 3] == 0.0
    r = jax.device_get(
        rank_kernel(
            SPEC, EvaluatorParams.create(), to_inputs(order, d, cover, overlap, yaw, np.nan)
        )
    )
    assert r.invalid.all()
    assert r.ranking.tolist() == np.argsort(order).tolist()  # all last, then by Proposer order


def test_changing_weights_never_recompiles():
    counter = TraceCounter(rank_kernel)
    f = jax.jit(counter)
    inputs = to_inputs(*random_inputs(np.random.default_rng(1)))
    for w in [(2.5, 10, 3, 1.5), (0, 0, 0, 0), (1, 2, 3, 4)]:
        for ds in (0.5, 1.0, 2.0):
            jax.block_until_ready(f(SPEC, EvaluatorParams.create(*w, d_safe_m=ds), inputs))
    assert counter.count == 1
    counter_b = TraceCounter(rank_batch_kernel)
    fb = jax.jit(counter_b)
    rng = np.random.default_rng(3)
    x = to_inputs(*random_inputs(rng, t=4))
    for _ in range(3):
        p = EvaluatorParams.stack(rng.uniform(0, 5, (6, 4)), d_safe_m=rng.uniform(0.5, 2))
        jax.block_until_ready(fb(SPEC, p, x))
    assert counter_b.count == 1


def test_batched_over_weights_and_decisions_matches_single():
    rng = np.random.default_rng(2)
    t, w = 7, 5
    order, d, cover, overlap, yaw, prev = random_inputs(rng, t=t)
    d[1, 3] = np.nan  # an invalid segment ranks last in the batched kernels too
    d[2, :4] = 0.5  # equal scores when w_order = 0 below: ties by Proposer order
    yaw[2, :4] = yaw[2, 0]
    cover[2, :4], overlap[2, :4] = cover[2, 0], overlap[2, 0]
    inputs = to_inputs(order, d, cover, overlap, yaw, prev)
    weights = rng.uniform(0, 10, (w, 4))
    weights[0, 0] = 0.0
    params = EvaluatorParams.stack(weights, d_safe_m=rng.uniform(0.5, 2.0, w))
    scores = np.asarray(score_batch(SPEC, params, inputs))
    ranks = np.asarray(rank_batch(SPEC, params, inputs))
    top1 = np.asarray(top1_batch(SPEC, params, inputs))
    assert scores.shape == (w, t, N) and ranks.shape == (w, t, N) and top1.shape == (w, t)
    for a in range(w):
        p = jax.tree.map(lambda x, a=a: x[a], params)
        for b in range(t):
            x = jax.tree.map(lambda v, b=b: v[b], inputs)
            r = evaluate(SPEC, p, x)
            # the batched scores are the (jitted) single-decision kernel's, bit for bit
            np.testing.assert_array_equal(scores[a, b], r.scores)
            assert ranks[a, b].tolist() == np.asarray(r.ranking).tolist()
            assert top1[a, b] == int(r.ranking[0])
    ref = numpy_reference_scores(
        tuple(weights.T[:, :, None, None]),
        np.asarray(params.d_safe_m)[:, None, None],
        order,
        d,
        cover,
        overlap,
        yaw,
        prev,
    )
    np.testing.assert_allclose(scores, ref, rtol=1e-4, atol=1e-3)
    assert np.all(ranks[:, 1, -1] == 3) and np.all(np.isinf(scores[:, 1, 3]))


def test_bad_shapes_and_params_are_refused():
    ev = Evaluator()
    ok = dict(
        obstacle_distance_m=np.full(N, np.inf),
        cover_area_m2=np.ones(N),
        overlap_area_m2=np.ones(N),
        segment_yaw_rad=np.zeros(N),
    )
    ev.make_inputs(list(range(N)), prev_heading_rad=0.0, **ok)  # +inf distance is fine
    for k in ("cover_area_m2", "overlap_area_m2", "segment_yaw_rad"):
        bad = dict(ok)
        bad[k] = np.where(np.arange(N) == 2, np.inf, ok[k])
        with pytest.raises(ValueError, match=k):
            ev.make_inputs(list(range(N)), prev_heading_rad=0.0, **bad)
    with pytest.raises(ValueError, match="prev_heading_rad"):
        ev.make_inputs(list(range(N)), prev_heading_rad=float("nan"), **ok)
    with pytest.raises(ValueError, match="obstacle_distance_m"):
        ev.make_inputs(list(range(N)), map_side(np.zeros(3), *ok_rest(ok), 0.0))
    with pytest.raises(ValueError, match="permutation"):
        ev.make_inputs([0] * N, prev_heading_rad=0.0, **ok)
    with pytest.raises(ValueError, match=r"missing \['prev_heading_rad'\]"):
        ev.make_inputs(list(range(N)), **ok)
    with pytest.raises(ValueError, match="obstacle_distance_mm"):
        ev.make_inputs(list(range(N)), prev_heading_rad=0.0, obstacle_distance_mm=1, **ok)
    with pytest.raises(ValueError, match="finite"):
        EvaluatorParams.create(w_order=float("nan"))
    with pytest.raises(ValueError, match="w_turn must be >= 0"):
        EvaluatorParams.create(w_turn=-1.0)
    with pytest.raises(ValueError, match="negative values of \\['w_revisit'\\]"):
        EvaluatorParams.stack(np.array([[1.0, 1.0, -0.5, 1.0]]))
    with pytest.raises(ValueError, match=r"\(W, 4\)"):
        EvaluatorParams.stack(np.ones((3, 5)))
    with pytest.raises(ValueError, match="w_savety"):
        EvaluatorParams.from_config({"w_savety": 1.0})
    with pytest.raises(ValueError, match="unknown advisory criterion 'width'"):
        Evaluator.from_config({"criteria": ["order", "width"]})
    with pytest.raises(ValueError, match="unknown advisory criterion"):
        adv.resolve(["safety", "nope"])
    with pytest.raises(ValueError, match="more than once"):
        EvaluatorSpec(criteria=(adv.ORDER, adv.SAFETY, adv.SAFETY))
    with pytest.raises(ValueError, match="empty"):
        EvaluatorSpec(criteria=())
    with pytest.raises(ValueError, match="params are for the criteria"):
        Evaluator(EvaluatorSpec(criteria=adv.CRITERIA[:2]), EvaluatorParams.create())
    with pytest.raises(ValueError, match="params are for the criteria"):
        score_kernel(EvaluatorSpec(criteria=adv.CRITERIA[:3]), EvaluatorParams.create(), None)
    x = to_inputs(*random_inputs(np.random.default_rng(0)))
    with pytest.raises(ValueError, match=r"missing \['segment_yaw_rad'\]"):
        rank_kernel(SPEC, EvaluatorParams.create(), AdvisoryInputs(
            {k: v for k, v in x.values.items() if k != "segment_yaw_rad"}))  # fmt: skip
    with pytest.raises(ValueError, match="cover_area_m2 must end in shape"):
        rank_kernel(SPEC, EvaluatorParams.create(), x.replace(cover_area_m2=jnp.ones(7)))
    with pytest.raises(ValueError, match="nan_policy"):
        Evaluator(nan_policy="ignore")
    with pytest.raises(ValueError, match="num_segments"):
        EvaluatorSpec(num_segments=0)


def ok_rest(ok):
    return ok["cover_area_m2"], ok["overlap_area_m2"], ok["segment_yaw_rad"]


def test_score_batch_into_writes_the_same_scores_into_the_donated_buffer():
    rng = np.random.default_rng(4)
    x = to_inputs(*random_inputs(rng, t=9))
    params = EvaluatorParams.stack(rng.uniform(0, 10, (5, 4)), d_safe_m=rng.uniform(0.5, 2, 5))
    want = np.asarray(score_batch(SPEC, params, x))
    out = score_batch_into(SPEC, params, x, jnp.full((5, 9, N), -1.0, jnp.float32))
    np.testing.assert_array_equal(np.asarray(out), want)
    out = score_batch_into(SPEC, params, x, out)  # the buffer is reused call after call
    np.testing.assert_array_equal(np.asarray(out), want)
    with pytest.raises(ValueError, match="out must be float32"):
        score_batch_into(SPEC, params, x, jnp.zeros((5, 9, N - 1), jnp.float32))


def test_spec_round_trips_through_its_dict_by_criterion_names():
    spec = EvaluatorSpec(11)
    d = spec.to_dict()
    assert d == {"num_segments": 11, "criteria": ["order", "safety", "revisit", "turn"]}
    assert EvaluatorSpec.from_dict(d) == spec and hash(EvaluatorSpec.from_dict(d)) == hash(spec)
    assert EvaluatorSpec.from_dict({"num_segments": 11}) == spec  # manifests written before


@settings(deadline=None, max_examples=40)
@given(
    seed=st.integers(0, 2**31 - 1),
    values=st.lists(
        st.sampled_from([0.0, -0.0, 1.5, -1.5, 3.0, np.inf, 1e-30, -1e-30, 7.25]),
        min_size=N,
        max_size=N,
    ),
)
def test_ranking_orders_scores_as_numpy_does(seed, values):
    # the sort key of D*: negative, zero (of either sign), tiny, equal and infinite scores
    from get_jax.dout.evaluator import _ranking

    order = order_from_propositions(np.random.default_rng(seed).permutation(N))
    scores = np.asarray(values, np.float32)
    got = np.asarray(jax.jit(_ranking)(jnp.asarray(scores), jnp.asarray(order)))
    assert got.tolist() == numpy_reference_ranking(scores, order).tolist()


@settings(deadline=None, max_examples=40)
@given(seed=st.integers(0, 2**31 - 1), n_nan=st.integers(0, 3), w0=st.sampled_from([0.0, 2.5]))
def test_shell_jitted_entry_and_batch_agree_bit_for_bit(seed, n_nan, w0):
    # the shell (packed transfer, C* from the sort), evaluate (D*, C_i) and score_batch: the
    # same scores and D*, including NaN (ranked last) and equal-input segments (ties)
    rng = np.random.default_rng(seed)
    order, d, cover, overlap, yaw, prev = random_inputs(rng)
    d[rng.choice(N, n_nan, replace=False)] = np.nan
    d[:3], cover[:3], overlap[:3], yaw[:3] = d[0], cover[0], overlap[0], yaw[0]
    params = EvaluatorParams.create(w0, 10.0, 3.0, 1.5)
    ev = Evaluator(SPEC, params, nan_policy="last")
    e = ev.evaluate(ev.make_inputs(np.argsort(order), map_side(d, cover, overlap, yaw, prev)))
    x = to_inputs(order, d, cover, overlap, yaw, prev)
    r = jax.device_get(evaluate(SPEC, params, x))
    np.testing.assert_array_equal(e.scores, np.asarray(r.scores, np.float64))
    assert e.ranking.tolist() == np.asarray(r.ranking).tolist()
    np.testing.assert_array_equal(e.sorted_scores, e.scores[e.ranking])
    batch = jax.tree.map(lambda a: a[None], x)
    s = np.asarray(score_batch(SPEC, EvaluatorParams.stack(np.asarray(params.w)[None]), batch))
    np.testing.assert_array_equal(s[0, 0], np.asarray(r.scores))
    assert e.ranking.tolist() == numpy_reference_ranking(e.scores, order).tolist()
