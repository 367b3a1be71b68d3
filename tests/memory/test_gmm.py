"""GMM task-map layers against a NumPy port of the paper's equations and scikit-learn."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from get_jax.memory import gmm as G
from get_jax.testing import TraceCounter


# ---------------------------------------------------------------- NumPy port (float64)
def np_add(spec, params, comps, p, size):
    """Paper update on a list of (π, μ, Σ); overflow rules as documented. Returns (comps, ovf)."""
    p = np.asarray(p, np.float64)
    m = len(comps)
    sigma2 = max(params.sigma_sq_per_size_m * size, params.cov_floor_m2)
    new = (1.0 / (m + 1), p, sigma2 * np.eye(spec.dim))

    def merge(a, b):
        wa, ma, ca = a
        wb, mb, cb = b
        w = wa + wb
        mu = (wa * ma + wb * mb) / w
        cov = wa / w * (ca + np.outer(ma - mu, ma - mu)) + wb / w * (
            cb + np.outer(mb - mu, mb - mu)
        )
        return (w, mu, cov)

    d = [np.linalg.norm(c[1] - p) for c in comps]
    cand = [
        i
        for i, c in enumerate(comps)
        if d[i] < np.sqrt(sigma2) + np.sqrt(np.trace(c[2]) / spec.dim)
    ]
    overflow = False
    comps = list(comps)
    if cand:
        if spec.merge_rule == "nearest":
            i = min(cand, key=lambda j: d[j])
        else:
            i = max(cand, key=lambda j: comps[j][0])
        comps[i] = merge(comps[i], new)
    elif m < spec.capacity:
        comps.append(new)
    else:
        overflow = True
        if spec.overflow == "evict_weakest":
            i = min(range(m), key=lambda j: comps[j][0])
            comps[i] = new
        else:
            ext = comps + [new]
            best = None
            for a in range(len(ext)):
                for b in range(a + 1, len(ext)):
                    dd = np.linalg.norm(ext[a][1] - ext[b][1])
                    if best is None or dd < best[0]:
                        best = (dd, a, b)
            _, a, b = best
            comps[a] = merge(ext[a], ext[b])
            if b < m:
                comps[b] = new
    total = sum(c[0] for c in comps)
    return [(c[0] / total, c[1], c[2]) for c in comps], overflow


def layer_as_list(g):
    """Valid components in slot order, as float64 (π, μ, Σ)."""
    out = []
    for i in np.flatnonzero(np.asarray(g.valid)):
        out.append(
            (
                float(g.weight[i]),
                np.asarray(g.mean_m[i], np.float64),
                np.asarray(g.cov_m2[i], np.float64),
            )
        )
    return out


# ---------------------------------------------------------------- tests
@pytest.mark.parametrize(
    "overflow,merge_rule",
    [("merge_closest", "nearest"), ("evict_weakest", "nearest"), ("merge_closest", "heaviest")],
)
def test_matches_numpy_port_over_random_sequences(overflow, merge_rule):
    spec = G.GMMSpec(capacity=6, dim=3, overflow=overflow, merge_rule=merge_rule)
    params = G.GMMParams(sigma_sq_per_size_m=0.5, cov_floor_m2=1e-4)
    rng = np.random.default_rng(1)
    for _ in range(4):
        g = G.empty(spec)
        comps: list = []
        n_ovf = 0
        # clustered positions so that merges, plain adds and overflow all happen
        centres = rng.uniform(0, 20, (9, 3))
        for _ in range(25):
            p = (centres[rng.integers(9)] + rng.normal(0, 0.6, 3)).astype(np.float32)
            size = np.float32(rng.uniform(0.2, 2.0))
            g = G.add_observation_jit(spec, params, g, p, size)
            comps, ovf = np_add(spec, params, comps, p, float(size))
            n_ovf += ovf
            got = layer_as_list(g)
            assert len(got) == len(comps)
            for (wg, mg, cg), (we, me, ce) in zip(got, comps, strict=True):
                np.testing.assert_allclose(wg, we, rtol=1e-4, atol=1e-6)
                np.testing.assert_allclose(mg, me, rtol=1e-5, atol=1e-4)
                np.testing.assert_allclose(cg, ce, rtol=1e-4, atol=1e-5)
            G.check_gmm(spec, g)
        assert int(g.n_overflow) == n_ovf
        assert int(g.n_updates) == 25
        assert n_ovf > 0  # the sequences reach capacity


def test_merge_preserves_first_and_second_moments():
    rng = np.random.default_rng(2)
    for _ in range(20):
        wa, wb = rng.uniform(0.05, 1.0, 2)
        ma, mb = rng.normal(0, 3, (2, 3))
        a, b = rng.normal(size=(2, 3, 3))
        ca, cb = a @ a.T + 0.1 * np.eye(3), b @ b.T + 0.1 * np.eye(3)
        w, mu, cov = G.merge_moments(
            *(jnp.asarray(v, jnp.float32) for v in (wa, ma, ca, wb, mb, cb))
        )
        # first moment: total mass and mass-weighted mean
        np.testing.assert_allclose(float(w), wa + wb, rtol=1e-6)
        np.testing.assert_allclose(
            np.asarray(mu) * float(w), wa * ma + wb * mb, rtol=1e-5, atol=1e-5
        )
        # second moment E[x xᵀ] of the mixture of the two equals that of the merged Gaussian
        second = (wa * (ca + np.outer(ma, ma)) + wb * (cb + np.outer(mb, mb))) / (wa + wb)
        mu64, cov64 = np.asarray(mu, np.float64), np.asarray(cov, np.float64)
        np.testing.assert_allclose(cov64 + np.outer(mu64, mu64), second, rtol=1e-4, atol=1e-4)


@settings(deadline=None, max_examples=15)
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(1, 30),
    overflow=st.sampled_from(G.OVERFLOW_RULES),
)
def test_weights_sum_to_one_and_covariances_stay_pd(seed, n, overflow):
    spec = G.GMMSpec(capacity=4, dim=2, overflow=overflow)
    params = G.GMMParams(sigma_sq_per_size_m=0.3, cov_floor_m2=1e-3)
    rng = np.random.default_rng(seed)
    g = G.empty(spec)
    for _ in range(n):
        p = rng.uniform(-5, 5, 2).astype(np.float32)
        g = G.add_observation_jit(spec, params, g, p, np.float32(rng.uniform(0, 1)))
        w = np.asarray(g.weight)
        assert abs(w[np.asarray(g.valid)].sum() - 1.0) < 1e-5
        assert np.all(w[~np.asarray(g.valid)] == 0)
        G.check_gmm(spec, g)
        assert np.linalg.eigvalsh(np.asarray(g.cov_m2)[np.asarray(g.valid)]).min() >= 0.99e-3
    g = G.fade_jit(spec, params, g, jnp.asarray(rng.random(4) < 0.5))
    G.check_gmm(spec, g)


def test_first_observation_has_weight_one_and_isotropic_sigma():
    spec = G.GMMSpec(capacity=4, dim=3)
    params = G.GMMParams(sigma_sq_per_size_m=0.5)
    g = G.add_observation_jit(spec, params, G.empty(spec), np.array([1.0, 2.0, 3.0]), 2.0)
    assert int(G.n_components(g)) == 1
    i = int(np.argmax(np.asarray(g.valid)))
    assert float(g.weight[i]) == 1.0
    np.testing.assert_allclose(np.asarray(g.cov_m2[i]), 1.0 * np.eye(3), rtol=1e-6)
    # size 0: σ² is floored so the density stays finite
    g0 = G.add_observation_jit(spec, params, G.empty(spec), np.zeros(3), 0.0)
    assert np.isfinite(np.asarray(G.log_density_jit(g0, jnp.zeros((2, 3))))).all()


def test_overflow_counts_and_keeps_the_new_observation():
    for rule in G.OVERFLOW_RULES:
        spec = G.GMMSpec(capacity=3, dim=2, overflow=rule)
        params = G.GMMParams(sigma_sq_per_size_m=0.01)
        g = G.empty(spec)
        for x in (0.0, 10.0, 20.0, 30.0):
            g = G.add_observation_jit(spec, params, g, np.array([x, 0.0]), 1.0)
        assert int(g.n_overflow) == 1 and int(G.n_components(g)) == 3
        means = np.asarray(g.mean_m)[np.asarray(g.valid)]
        assert np.any(np.all(np.isclose(means, [30.0, 0.0]), axis=1)), rule


def test_fading_lowers_searched_weight_and_prunes():
    spec = G.GMMSpec(capacity=4, dim=2)
    params = G.GMMParams(sigma_sq_per_size_m=0.01, fade_rate=0.5, prune_weight=0.05)
    g = G.empty(spec)
    for x in (0.0, 10.0):
        g = G.add_observation_jit(spec, params, g, np.array([x, 0.0]), 1.0)
    searched = G.searched_components_jit(g, jnp.array([[0.5, 0.0], [np.nan, 0.0]]), 1.0)
    assert searched.sum() == 1
    i = int(np.argmax(np.asarray(searched)))
    before = float(g.weight[i])
    g2 = G.fade_jit(spec, params, g, searched)
    assert float(g2.weight[i]) < before
    # paper weights after two adds: [2/3, 1/3]; fading halves 2/3 -> renormalised 1/2
    np.testing.assert_allclose(before, 2 / 3, rtol=1e-6)
    np.testing.assert_allclose(float(g2.weight[i]), 0.5, rtol=1e-6)
    for _ in range(6):
        g2 = G.fade_jit(spec, params, g2, searched)
    assert not bool(g2.valid[i]) and int(G.n_components(g2)) == 1
    np.testing.assert_allclose(float(np.asarray(g2.weight).sum()), 1.0, rtol=1e-6)
    # a lone component is never pruned
    g3 = G.fade_jit(spec, params, g2, g2.valid)
    assert int(G.n_components(g3)) == 1


def _random_full_gmm(rng, m, k, scale):
    a = rng.normal(size=(m, k, k))
    cov = (a @ a.transpose(0, 2, 1) + 0.05 * np.eye(k)).astype(np.float32)
    w = rng.dirichlet(np.ones(m)).astype(np.float32)
    mu = rng.uniform(0, scale, (m, k)).astype(np.float32)
    valid = np.ones(m, bool)
    return G.GMM(
        weight=jnp.asarray(w),
        mean_m=jnp.asarray(mu),
        cov_m2=jnp.asarray(cov),
        valid=jnp.asarray(valid),
        n_updates=jnp.int32(0),
        n_overflow=jnp.int32(0),
    )


def _sklearn(g):
    from sklearn.mixture import GaussianMixture
    from sklearn.mixture._gaussian_mixture import _compute_precision_cholesky

    v = np.asarray(g.valid)
    sk = GaussianMixture(int(v.sum()), covariance_type="full")
    sk.weights_ = np.asarray(g.weight, np.float64)[v]
    sk.means_ = np.asarray(g.mean_m, np.float64)[v]
    sk.covariances_ = np.asarray(g.cov_m2, np.float64)[v]
    sk.precisions_cholesky_ = _compute_precision_cholesky(sk.covariances_, "full")
    return sk


@pytest.mark.parametrize("k", [2, 3])
def test_log_density_matches_sklearn(k):
    rng = np.random.default_rng(3)
    g = _random_full_gmm(rng, 7, k, 30.0)
    # three invalid padding slots must not change anything
    pad = lambda a, v: jnp.concatenate([a, jnp.full((3, *a.shape[1:]), v, a.dtype)])
    gp = dataclasses.replace(
        g,
        weight=pad(g.weight, 0.0),
        mean_m=pad(g.mean_m, 0.0),
        cov_m2=jnp.concatenate([g.cov_m2, jnp.broadcast_to(jnp.eye(k), (3, k, k))]),
        valid=pad(g.valid, False),
    )
    sk = _sklearn(g)
    near = sk.sample(3000)[0].astype(np.float32)  # where the density matters
    box = rng.uniform(-5, 35, (3000, k)).astype(np.float32)
    for x in (near, box):
        ref = sk.score_samples(x)
        got = np.asarray(G.log_density_jit(gp, jnp.asarray(x), chunk=1024))  # several chunks
        m = ref > -50
        np.testing.assert_allclose(got[m], ref[m], atol=1e-4, rtol=0)
        np.testing.assert_allclose(got, ref, rtol=5e-6, atol=1e-4)
    # float64 inside a scoped x64 block: within 1e-4 everywhere
    with jax.enable_x64(True):
        got64 = np.asarray(G.log_density_jit(gp, jnp.asarray(box, jnp.float64)))
    assert got64.dtype == np.float64
    np.testing.assert_allclose(got64, sk.score_samples(box), atol=1e-4, rtol=0)


def test_log_density_empty_layer_is_minus_inf_not_nan():
    spec = G.GMMSpec(capacity=4, dim=3)
    out = np.asarray(G.log_density_jit(G.empty(spec), jnp.zeros((5, 3))))
    assert np.all(out == -np.inf)
    # garbage in invalid slots (zero / NaN covariance and mean) must not leak into the density
    g = G.add_observation_jit(spec, G.GMMParams(), G.empty(spec), np.ones(3), 1.0)
    j = int(np.argmin(np.asarray(g.valid)))
    junk = dataclasses.replace(
        g, cov_m2=g.cov_m2.at[j].set(0.0), mean_m=g.mean_m.at[j].set(jnp.nan)
    )
    pts = jnp.asarray(np.random.default_rng(0).uniform(0, 2, (6, 3)), jnp.float32)
    np.testing.assert_array_equal(
        np.asarray(G.log_density_jit(junk, pts)), np.asarray(G.log_density_jit(g, pts))
    )


def test_stacked_layers_vmap_and_no_recompile():
    spec = G.GMMSpec(capacity=5, dim=3)
    params = G.GMMParams()
    layers = G.empty(spec, n_layers=3)
    counter = TraceCounter(G.add_observation)
    step = jax.jit(jax.vmap(counter, in_axes=(None, None, 0, 0, 0)))
    rng = np.random.default_rng(4)
    for _ in range(4):
        layers = step(
            spec,
            params,
            layers,
            jnp.asarray(rng.uniform(0, 10, (3, 3)), jnp.float32),
            jnp.asarray(rng.uniform(0, 1, 3), jnp.float32),
        )
    assert counter.count == 1
    np.testing.assert_allclose(np.asarray(layers.weight).sum(axis=1), 1.0, rtol=1e-6)
    pts = jnp.zeros((4, 3))
    lp = jax.vmap(G.log_density, in_axes=(0, None))(layers, pts)
    assert lp.shape == (3, 4)


def test_spec_and_params_reject_bad_values():
    with pytest.raises(ValueError, match="overflow"):
        G.GMMSpec(overflow="drop")
    with pytest.raises(ValueError, match="merge_rule"):
        G.GMMSpec(merge_rule="first")
    with pytest.raises(ValueError, match="fade_rate"):
        G.GMMParams(fade_rate=1.5).check()


def test_check_gmm_names_the_problem():
    spec = G.GMMSpec(capacity=3, dim=2)
    g = G.add_observation_jit(spec, G.GMMParams(), G.empty(spec), np.zeros(2), 1.0)
    G.check_gmm(spec, g)
    bad = dataclasses.replace(g, weight=g.weight * 2)
    with pytest.raises(ValueError, match="sum to 2"):
        G.check_gmm(spec, bad, where="layer 'chair'")
    bad = dataclasses.replace(g, cov_m2=-g.cov_m2)
    with pytest.raises(ValueError, match="positive definite"):
        G.check_gmm(spec, bad)
    bad = dataclasses.replace(g, mean_m=g.mean_m.at[0].set(jnp.nan))
    with pytest.raises(ValueError, match="non-finite"):
        G.check_gmm(spec, bad)
