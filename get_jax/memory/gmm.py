"""Task probability map: one Gaussian mixture per target class (paper appendix "Task Prob. Map").

A layer is a GMM with a fixed capacity ``M`` of components and a ``valid`` mask, so every kernel
has static shapes; layers of several classes stack along a leading axis and ``vmap`` over it.
Paper symbols: ``weight`` is π_i, ``mean_m`` μ_i, ``cov_m2`` Σ_i, ``dim`` is k; positions are in
the world frame (metres).

Update on success at ``p`` with object size ``s`` (:func:`add_observation`):

1. add ``G_new = {π_new = 1/(m+1), μ_new = p, Σ_new = σ² I}`` with ``σ² = sigma_sq_per_size_m · s``
   (m = number of valid components, σ² floored at ``cov_floor_m2``);
2. merge if ``‖μ_new − μ_i‖ < σ_new + σ_i`` (moment-preserving, exactly the paper's equations)::

       μ' = (π_i μ_i + π_new μ_new) / (π_i + π_new)
       Σ' = π_i/(π_i+π_new) (Σ_i + (μ_i−μ')(μ_i−μ')ᵀ)
            + π_new/(π_i+π_new) (Σ_new + (μ_new−μ')(μ_new−μ')ᵀ)
       π' = π_i + π_new,   G_new dropped.

   ``σ_i`` of a full covariance is its RMS standard deviation ``sqrt(trace(Σ_i)/k)`` (equal to σ
   for the paper's isotropic components). With several candidates one is merged, chosen by
   ``merge_rule``: ``"nearest"`` (smallest ``‖μ_new − μ_i‖``, the default) or ``"heaviest"``
   (largest π_i);
3. normalise: ``π_j ← π_j / Σ_k π_k`` over the valid components.

Beyond the paper:

- **Overflow.** With all ``M`` slots valid and no merge candidate, ``overflow`` decides:
  ``"merge_closest"`` merges the closest pair (by mean distance) among the M components plus
  ``G_new`` (the same moment-preserving merge); ``"evict_weakest"`` replaces the existing
  component of least weight by ``G_new``. Either way ``n_overflow`` counts it (never silent).
- **Fading** (:func:`fade`). A component whose region was searched and found empty keeps
  ``(1 − fade_rate)`` of its weight before renormalisation; components whose normalised weight
  falls below ``prune_weight`` are dropped (the heaviest is always kept). Weights are relative:
  fading every component alike changes nothing.
- **Regularisation.** Every covariance keeps its eigenvalues ≥ ``cov_floor_m2`` (σ² of a new
  component is floored; a merged covariance whose smallest eigenvalue fell below the floor, which
  exact arithmetic never does, is clamped), so the density stays finite.

Log-density (:func:`log_density`) ``log p(x) = log Σ_i π_i N(x | μ_i, Σ_i)`` uses a Cholesky
factor per component and a stable log-sum-exp; an empty layer gives ``-inf`` for every point.

Kernels are pure ``f(spec, params, state, inputs)``; ``*_jit`` are the jitted entries. Host-side
:func:`check_gmm` validates a layer (used on load and by the store).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from get_jax.pytree import pytree_dataclass, spec_dataclass

OVERFLOW_RULES = ("merge_closest", "evict_weakest")
MERGE_RULES = ("nearest", "heaviest")


@spec_dataclass
class GMMSpec:
    """Static shape and mode of a task-map layer."""

    capacity: int = 32  # M, components per layer
    dim: int = 3  # k, spatial dimension of the positions (world frame)
    overflow: str = "merge_closest"  # "merge_closest" | "evict_weakest", when all M slots are used
    merge_rule: str = "nearest"  # "nearest" | "heaviest", which candidate G_new merges into

    def __post_init__(self) -> None:
        if self.capacity < 2:
            raise ValueError(f"GMMSpec.capacity must be >= 2, got {self.capacity}")
        if self.dim < 1:
            raise ValueError(f"GMMSpec.dim must be >= 1, got {self.dim}")
        if self.overflow not in OVERFLOW_RULES:
            raise ValueError(f"GMMSpec.overflow must be one of {OVERFLOW_RULES}: {self.overflow!r}")
        if self.merge_rule not in MERGE_RULES:
            raise ValueError(
                f"GMMSpec.merge_rule must be one of {MERGE_RULES}: {self.merge_rule!r}"
            )


@pytree_dataclass
class GMMParams:
    """Dynamic update parameters (swept without recompiling)."""

    sigma_sq_per_size_m: float = 0.25  # σ² = this · object size; m² per m of size
    cov_floor_m2: float = 1e-4  # smallest covariance eigenvalue, m²
    fade_rate: float = 0.3  # fraction of weight a searched-and-empty component loses
    prune_weight: float = 0.01  # faded components below this normalised weight are dropped

    def check(self) -> None:
        """Raise ``ValueError`` on values that would break the invariants (host-side)."""
        if not (np.isfinite(self.sigma_sq_per_size_m) and self.sigma_sq_per_size_m > 0):
            raise ValueError(f"sigma_sq_per_size_m must be > 0, got {self.sigma_sq_per_size_m}")
        if not (np.isfinite(self.cov_floor_m2) and self.cov_floor_m2 > 0):
            raise ValueError(f"cov_floor_m2 must be > 0, got {self.cov_floor_m2}")
        if not 0.0 <= self.fade_rate < 1.0:
            raise ValueError(f"fade_rate must be in [0, 1), got {self.fade_rate}")
        if not 0.0 <= self.prune_weight < 1.0:
            raise ValueError(f"prune_weight must be in [0, 1), got {self.prune_weight}")


@pytree_dataclass
class GMM:
    """One task-map layer (or a stack of layers with a leading axis L)."""

    weight: jax.Array  # (M,) float32, π_i; sums to 1 over valid slots, 0 on invalid ones
    mean_m: jax.Array  # (M, k) float32, μ_i, world frame, metres
    cov_m2: jax.Array  # (M, k, k) float32, Σ_i, symmetric positive definite, m²
    valid: jax.Array  # (M,) bool, slot holds a component
    n_updates: jax.Array  # () int32, successes recorded
    n_overflow: jax.Array  # () int32, updates that found every slot full (merged or evicted)


def empty(spec: GMMSpec, n_layers: int | None = None) -> GMM:
    """An empty layer, or ``n_layers`` stacked empty layers (leading axis)."""
    lead = () if n_layers is None else (n_layers,)
    m, k = spec.capacity, spec.dim
    eye = jnp.broadcast_to(jnp.eye(k, dtype=jnp.float32), (*lead, m, k, k))
    return GMM(
        weight=jnp.zeros((*lead, m), jnp.float32),
        mean_m=jnp.zeros((*lead, m, k), jnp.float32),
        cov_m2=jnp.array(eye),
        valid=jnp.zeros((*lead, m), bool),
        n_updates=jnp.zeros(lead, jnp.int32),
        n_overflow=jnp.zeros(lead, jnp.int32),
    )


def n_components(gmm: GMM) -> jax.Array:
    """() int32 (or (L,)), the number of valid components m."""
    return jnp.sum(gmm.valid, axis=-1, dtype=jnp.int32)


def merge_moments(
    w_a: jax.Array,
    mu_a: jax.Array,
    cov_a: jax.Array,
    w_b: jax.Array,
    mu_b: jax.Array,
    cov_b: jax.Array,
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """The paper's moment-preserving merge of two weighted Gaussians -> ``(π', μ', Σ')``."""
    w = w_a + w_b
    fa, fb = w_a / w, w_b / w
    mu = (w_a * mu_a + w_b * mu_b) / w
    da, db = mu_a - mu, mu_b - mu
    cov = fa * (cov_a + jnp.outer(da, da)) + fb * (cov_b + jnp.outer(db, db))
    return w, mu, cov


def _regularise(cov: jax.Array, floor: jax.Array) -> jax.Array:
    cov = 0.5 * (cov + cov.T)
    lam, vec = jnp.linalg.eigh(cov)
    clamped = (vec * jnp.maximum(lam, floor)) @ vec.T
    return jnp.where(jnp.min(lam) < floor, clamped, cov)


def _normalise(weight: jax.Array, valid: jax.Array) -> jax.Array:
    w = jnp.where(valid, weight, 0.0)
    total = jnp.sum(w)
    return jnp.where(total > 0, w / jnp.where(total > 0, total, 1.0), 0.0)


def _rms_sigma(cov: jax.Array) -> jax.Array:
    k = cov.shape[-1]
    return jnp.sqrt(jnp.trace(cov, axis1=-2, axis2=-1) / k)


def add_observation(
    spec: GMMSpec, params: GMMParams, gmm: GMM, position_m: jax.Array, size_m: jax.Array
) -> GMM:
    """Record a success: the target was found at ``position_m`` (k,) with object size ``size_m``.

    Add, merge (or overflow) and normalise as the module docstring states. One layer; vmap over
    stacked layers. Inputs must be finite with ``size_m >= 0`` (the shells check).
    """
    m_cap = spec.capacity
    p = jnp.asarray(position_m, jnp.float32)
    floor = jnp.asarray(params.cov_floor_m2, jnp.float32)
    valid = gmm.valid
    m = jnp.sum(valid, dtype=jnp.int32)
    sigma2 = jnp.maximum(jnp.asarray(params.sigma_sq_per_size_m * size_m, jnp.float32), floor)
    w_new = 1.0 / (m + 1).astype(jnp.float32)
    cov_new = sigma2 * jnp.eye(spec.dim, dtype=jnp.float32)

    dist = jnp.linalg.norm(gmm.mean_m - p, axis=-1)
    cand = valid & (dist < jnp.sqrt(sigma2) + _rms_sigma(gmm.cov_m2))
    has_cand = jnp.any(cand)
    if spec.merge_rule == "nearest":
        i_cand = jnp.argmin(jnp.where(cand, dist, jnp.inf))
    else:
        i_cand = jnp.argmax(jnp.where(cand, gmm.weight, -jnp.inf))
    full = m >= m_cap
    overflow = full & ~has_cand

    # Overflow candidates: the closest pair among the M components plus G_new (index M).
    mu_ext = jnp.concatenate([gmm.mean_m, p[None]], axis=0)
    valid_ext = jnp.concatenate([valid, jnp.ones((1,), bool)])
    pair = jnp.linalg.norm(mu_ext[:, None] - mu_ext[None, :], axis=-1)
    upper = jnp.triu(jnp.ones((m_cap + 1, m_cap + 1), bool), k=1)
    pair = jnp.where(upper & valid_ext[:, None] & valid_ext[None, :], pair, jnp.inf)
    flat = jnp.argmin(pair)
    pa, pb = flat // (m_cap + 1), flat % (m_cap + 1)  # pa < pb
    i_weak = jnp.argmin(jnp.where(valid, gmm.weight, jnp.inf))
    i_free = jnp.argmin(valid)

    if spec.overflow == "merge_closest":
        slot_a = jnp.where(has_cand, i_cand, jnp.where(full, pa, i_free))
        b_is_new = ~overflow | (pb == m_cap)
        plain_add = ~has_cand & ~full
    else:
        slot_a = jnp.where(has_cand, i_cand, jnp.where(full, i_weak, i_free))
        b_is_new = jnp.array(True)
        plain_add = ~has_cand
    pb_safe = jnp.minimum(pb, m_cap - 1)
    w_b = jnp.where(b_is_new, w_new, gmm.weight[pb_safe])
    mu_b = jnp.where(b_is_new, p, gmm.mean_m[pb_safe])
    cov_b = jnp.where(b_is_new, cov_new, gmm.cov_m2[pb_safe])
    w_m, mu_m, cov_m = merge_moments(
        gmm.weight[slot_a], gmm.mean_m[slot_a], gmm.cov_m2[slot_a], w_b, mu_b, cov_b
    )
    cov_m = _regularise(cov_m, floor)
    w_a = jnp.where(plain_add, w_new, w_m)
    mu_a = jnp.where(plain_add, p, mu_m)
    cov_a = jnp.where(plain_add, cov_new, cov_m)

    weight = gmm.weight.at[slot_a].set(w_a)
    mean = gmm.mean_m.at[slot_a].set(mu_a)
    cov = gmm.cov_m2.at[slot_a].set(cov_a)
    valid = valid.at[slot_a].set(True)
    # merge_closest of two existing components frees slot pb for G_new.
    write_b = ~b_is_new
    weight = jnp.where(write_b, weight.at[pb_safe].set(w_new), weight)
    mean = jnp.where(write_b, mean.at[pb_safe].set(p), mean)
    cov = jnp.where(write_b, cov.at[pb_safe].set(cov_new), cov)

    return GMM(
        weight=_normalise(weight, valid),
        mean_m=mean,
        cov_m2=cov,
        valid=valid,
        n_updates=gmm.n_updates + 1,
        n_overflow=gmm.n_overflow + overflow.astype(jnp.int32),
    )


def fade(spec: GMMSpec, params: GMMParams, gmm: GMM, searched: jax.Array) -> GMM:
    """Fade: searched-and-empty components (``searched`` (M,) bool) keep ``1 − fade_rate``.

    Their weight is scaled, then: normalise, drop components below ``prune_weight`` (keeping the
    heaviest) and normalise again.
    """
    del spec
    hit = searched & gmm.valid
    w = jnp.where(hit, gmm.weight * (1.0 - params.fade_rate), gmm.weight)
    w = _normalise(w, gmm.valid)
    keep = gmm.valid & (w >= params.prune_weight)
    heaviest = jnp.argmax(jnp.where(gmm.valid, w, -jnp.inf))
    keep = keep | (gmm.valid & (jnp.arange(w.shape[0]) == heaviest))
    return dataclasses.replace(gmm, weight=_normalise(w, keep), valid=keep)


def searched_components(gmm: GMM, points_m: jax.Array, radius_m: jax.Array) -> jax.Array:
    """(M,) bool: valid components whose mean lies within ``radius_m`` of any of ``points_m``.

    ``points_m`` (P, k) world positions that were searched (e.g. the robot's viewpoints, or the
    explored cells); rows with a NaN are ignored.
    """
    d2 = jnp.sum((gmm.mean_m[:, None, :] - points_m[None, :, :]) ** 2, axis=-1)
    d2 = jnp.where(jnp.isnan(d2), jnp.inf, d2)
    return gmm.valid & jnp.any(d2 <= radius_m**2, axis=-1)


def log_density(gmm: GMM, points_m: jax.Array, chunk: int = 32768) -> jax.Array:
    """``log p(x) = log Σ_i π_i N(x | μ_i, Σ_i)`` (paper Eq. probability) -> (N,).

    The result has the points' dtype (at least float32).
    ``points_m`` (N, k) world positions. Per component ``z = L⁻¹ (x − μ)`` with ``Σ = L Lᵀ`` and
    ``log N = −½‖z‖² − ½ k log 2π − Σ log L_dd``; the sum over components is a log-sum-exp with
    the maximum subtracted. ``x − μ`` is formed per component (no expanded quadratic form), so
    float32 keeps the relative precision of the differences (float32 results then agree with a
    float64 reference to ~1e-6 relative: within 1e-4 absolute wherever ``log p ≳ −100``). Float64
    points (inside ``jax.enable_x64(True)``) compute in float64. Points are processed ``chunk``
    at a time. Empty layer -> ``-inf``.
    """
    n, k = points_m.shape
    x = jnp.asarray(points_m)
    dtype = jnp.promote_types(x.dtype, jnp.float32)
    x = x.astype(dtype)
    eye = jnp.broadcast_to(jnp.eye(k, dtype=dtype), gmm.cov_m2.shape)
    valid3 = gmm.valid[:, None, None]
    chol = jnp.linalg.cholesky(jnp.where(valid3, gmm.cov_m2.astype(dtype), eye))  # (M, k, k)
    inv_l = jax.lax.linalg.triangular_solve(chol, eye, left_side=True, lower=True)
    log_det_half = jnp.sum(jnp.log(jnp.diagonal(chol, axis1=-2, axis2=-1)), axis=-1)
    w = gmm.weight.astype(dtype)
    log_w = jnp.where(gmm.valid, jnp.log(jnp.where(gmm.valid, w, 1.0)), -jnp.inf)
    const = log_w - log_det_half - 0.5 * k * math.log(2.0 * math.pi)  # (M,)
    const = jnp.where(gmm.valid, const, -jnp.inf)
    mu = jnp.where(gmm.valid[:, None], gmm.mean_m.astype(dtype), 0.0)  # invalid slots: inert

    def block(xb: jax.Array) -> jax.Array:
        d = [xb[:, j : j + 1] - mu[None, :, j] for j in range(k)]  # k × (B, M)
        maha = 0.0
        for r in range(k):
            z = inv_l[None, :, r, 0] * d[0]
            for c in range(1, r + 1):
                z = z + inv_l[None, :, r, c] * d[c]
            maha = maha + z * z
        logp = const[None, :] - 0.5 * maha
        top = jnp.max(logp, axis=-1)
        safe = jnp.where(jnp.isfinite(top), top, 0.0)
        s = jnp.sum(jnp.exp(logp - safe[:, None]), axis=-1)
        return jnp.where(jnp.isfinite(top), safe + jnp.log(s), -jnp.inf)

    if n <= chunk:
        return block(x)
    n_blocks = -(-n // chunk)
    pad = n_blocks * chunk - n
    xp = jnp.concatenate([x, jnp.zeros((pad, k), x.dtype)]) if pad else x
    out = jax.lax.map(block, xp.reshape(n_blocks, chunk, k))
    return out.reshape(-1)[:n]


add_observation_jit = jax.jit(add_observation)
fade_jit = jax.jit(fade)
searched_components_jit = jax.jit(searched_components)
log_density_jit = jax.jit(log_density, static_argnames=("chunk",))


def check_gmm(spec: GMMSpec, gmm: GMM, where: str = "GMM layer", atol: float = 1e-4) -> None:
    """Host-side validation of one layer; raises ``ValueError`` naming ``where`` and the problem.

    Checks shapes and dtypes against ``spec``, finite values, weights ≥ 0 summing to 1 over the
    valid slots (or an empty layer), and symmetric positive definite covariances.
    """
    m, k = spec.capacity, spec.dim
    w = np.asarray(gmm.weight)
    mu = np.asarray(gmm.mean_m)
    cov = np.asarray(gmm.cov_m2)
    valid = np.asarray(gmm.valid)
    expect = {"weight": (m,), "mean_m": (m, k), "cov_m2": (m, k, k), "valid": (m,)}
    for name, arr in (("weight", w), ("mean_m", mu), ("cov_m2", cov), ("valid", valid)):
        if arr.shape != expect[name]:
            raise ValueError(f"{where}: {name} has shape {arr.shape}, expected {expect[name]}")
    if valid.dtype != np.bool_:
        raise ValueError(f"{where}: valid must be bool, got {valid.dtype}")
    for name in ("n_updates", "n_overflow"):
        v = np.asarray(getattr(gmm, name))
        if v.shape != () or not np.issubdtype(v.dtype, np.integer) or v < 0:
            raise ValueError(f"{where}: {name} must be a non-negative integer scalar, got {v!r}")
    for name, arr in (("weight", w), ("mean_m", mu), ("cov_m2", cov)):
        if not np.all(np.isfinite(arr[valid])):
            raise ValueError(f"{where}: {name} has non-finite values in valid components")
    if np.any(w < 0):
        raise ValueError(f"{where}: negative weights")
    if np.any(w[~valid] != 0):
        raise ValueError(f"{where}: invalid slots must have weight 0")
    if valid.any() and abs(float(w[valid].sum()) - 1.0) > atol:
        raise ValueError(f"{where}: weights sum to {w[valid].sum():.6g}, expected 1")
    for i in np.flatnonzero(valid):
        c = cov[i].astype(np.float64)
        if not np.allclose(c, c.T, rtol=1e-5, atol=1e-7):
            raise ValueError(f"{where}: covariance of component {i} is not symmetric")
        if np.linalg.eigvalsh(c).min() <= 0:
            raise ValueError(f"{where}: covariance of component {i} is not positive definite")
