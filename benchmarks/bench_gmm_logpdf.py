"""GMM log-density: 10⁶ points × 20 full-covariance 3-D components, against scikit-learn.

Both evaluate the same parameters on the same points in this run: ours is the jitted float32
kernel ``gmm.log_density`` (warm), the reference ``GaussianMixture.score_samples`` (float64).
Bar: ratio ≤ 0.1. Details add the float64 variant of our kernel (scoped ``jax.enable_x64``), the
accuracy against scikit-learn, and both pinned to one core (a child process under
``sched_setaffinity``; DESIGN §7 asks for one- vs two-thread figures).

``python -m benchmarks.bench_gmm_logpdf``
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np

N_POINTS, N_COMP, DIM = 1_000_000, 20, 3


def problem():
    rng = np.random.default_rng(2026)
    a = rng.normal(size=(N_COMP, DIM, DIM))
    cov = (a @ a.transpose(0, 2, 1) + 0.1 * np.eye(DIM)).astype(np.float32)
    w = rng.dirichlet(np.ones(N_COMP)).astype(np.float32)
    mu = rng.uniform(0.0, 100.0, (N_COMP, DIM)).astype(np.float32)
    x = rng.uniform(-10.0, 110.0, (N_POINTS, DIM)).astype(np.float32)
    return w, mu, cov, x


def sklearn_model(w, mu, cov):
    from sklearn.mixture import GaussianMixture
    from sklearn.mixture._gaussian_mixture import _compute_precision_cholesky

    sk = GaussianMixture(N_COMP, covariance_type="full")
    sk.weights_ = w.astype(np.float64)
    sk.means_ = mu.astype(np.float64)
    sk.covariances_ = cov.astype(np.float64)
    sk.precisions_cholesky_ = _compute_precision_cholesky(sk.covariances_, "full")
    return sk


def measure(runs: int, ref_runs: int) -> dict:
    import jax
    import jax.numpy as jnp

    from benchmarks.common import median, setup, time_ms
    from get_jax.memory import gmm as G

    setup()
    w, mu, cov, x = problem()
    g = G.GMM(
        weight=jnp.asarray(w),
        mean_m=jnp.asarray(mu),
        cov_m2=jnp.asarray(cov),
        valid=jnp.ones(N_COMP, bool),
        n_updates=jnp.int32(0),
        n_overflow=jnp.int32(0),
    )
    xj = jnp.asarray(x)
    ours_ms = time_ms(lambda: G.log_density_jit(g, xj), runs=runs, warmup=2)
    ours = np.asarray(G.log_density_jit(g, xj))
    with jax.enable_x64(True):
        x64 = jnp.asarray(x, jnp.float64)
        ours64_ms = time_ms(lambda: G.log_density_jit(g, x64), runs=runs, warmup=2)
        ours64 = np.asarray(G.log_density_jit(g, x64))
    sk = sklearn_model(w, mu, cov)
    ref_ms = time_ms(lambda: sk.score_samples(x), runs=ref_runs, warmup=1, block=False)
    ref = sk.score_samples(x)
    near = ref > -50.0
    # exact float64 reference on a subsample (differences per component, as in our kernel):
    # scikit-learn's own expanded form x·P − μ·P loses digits far from the components.
    from scipy.special import logsumexp

    sub = x[:: N_POINTS // 20000].astype(np.float64)
    comp = []
    for i in range(N_COMP):
        li = np.linalg.cholesky(cov[i].astype(np.float64))
        z = np.linalg.solve(li, (sub - mu[i].astype(np.float64)).T)
        comp.append(
            np.log(float(w[i]))
            - 0.5 * (z * z).sum(0)
            - np.log(np.diag(li)).sum()
            - 0.5 * DIM * np.log(2 * np.pi)
        )
    exact = logsumexp(np.stack(comp, 1), axis=1)
    idx = slice(None, None, N_POINTS // 20000)
    return {
        "ours_ms": ours_ms,
        "ref_ms": ref_ms,
        "ours_f64_median_ms": median(ours64_ms),
        "f32_max_abs_err_where_logp_gt_-50": float(np.abs(ours - ref)[near].max()),
        "f32_max_rel_err": float((np.abs(ours - ref) / np.abs(ref)).max()),
        "f64_max_abs_err": float(np.abs(ours64 - ref).max()),
        "subsample_f64_vs_exact_max_abs_err": float(np.abs(ours64[idx] - exact).max()),
        "subsample_sklearn_vs_exact_max_abs_err": float(np.abs(ref[idx] - exact).max()),
        "fraction_points_logp_gt_-50": float(near.mean()),
        "all_finite": bool(np.isfinite(ours).all()),
    }


def main() -> None:
    if "--child" in sys.argv:
        print("RESULT " + json.dumps(measure(runs=5, ref_runs=2)))
        return
    from benchmarks.common import median, write_result

    two = measure(runs=7, ref_runs=3)
    one = None
    if hasattr(os, "sched_setaffinity") and (os.cpu_count() or 1) > 1:
        code = "import os, runpy, sys; os.sched_setaffinity(0, {0}); sys.argv=['x', '--child']; "
        code += "runpy.run_module('benchmarks.bench_gmm_logpdf', run_name='__main__')"
        out = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, check=True
        ).stdout
        one = json.loads(next(ln for ln in out.splitlines() if ln.startswith("RESULT "))[7:])
    ratio = median(two["ours_ms"]) / median(two["ref_ms"])
    details = {k: v for k, v in two.items() if k not in ("ours_ms", "ref_ms")}
    if one is not None:
        details["one_core_ours_median_ms"] = median(one["ours_ms"])
        details["one_core_sklearn_median_ms"] = median(one["ref_ms"])
        details["one_core_ratio"] = median(one["ours_ms"]) / median(one["ref_ms"])
    write_result(
        "gmm_logpdf",
        two["ours_ms"],
        "sklearn GaussianMixture.score_samples (float64, same parameters)",
        two["ref_ms"],
        bar="ratio <= 0.1",
        passed=ratio <= 0.1 and two["all_finite"],
        n_points=N_POINTS,
        n_components=N_COMP,
        dim=DIM,
        **details,
    )
    print(f"[bench] gmm_logpdf details: {json.dumps(details)}")


if __name__ == "__main__":
    main()
