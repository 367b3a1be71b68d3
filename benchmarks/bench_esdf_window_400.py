"""ESDF window: exact signed EDT vs scipy.ndimage.distance_transform_edt (signed), same run.

Bar (issue 3): a 400x400 window at 0.1 m with blocky obstacles (about 10 % occupied), median
ratio ours/scipy <= 0.5. Also reported (no bar): a nearly empty 400x400 window (one obstacle:
the early-stop loop's worst case, served by the brute-force sparse branch), 20 scattered
cells (more than the sparse branch takes: the loop), the nearly empty one with
``max_distance_m = 5`` (truncated), a 1600x1050 blocky window and a 3-D 200x200x20 blocky window.

``python -m benchmarks.bench_esdf_window_400``
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import scipy.ndimage as ndi

from benchmarks.common import setup, time_ms, write_result
from get_jax.mapping import esdf

RES = 0.1


def blocky(shape: tuple[int, ...], frac: float, rng: np.random.Generator) -> np.ndarray:
    """Axis-aligned boxes (0.2-1.6 m per side in xy) until ``frac`` of the cells are covered."""
    m = np.zeros(shape, bool)
    while m.mean() < frac:
        lo = [rng.integers(0, s) for s in shape]
        ext = [rng.integers(2, 16) for _ in shape[:2]] + [rng.integers(1, s + 1) for s in shape[2:]]
        m[tuple(slice(a, a + e) for a, e in zip(lo, ext, strict=True))] = True
    return m


def scipy_signed(obstacle: np.ndarray) -> np.ndarray:
    return RES * (ndi.distance_transform_edt(~obstacle) - ndi.distance_transform_edt(obstacle))


def case(name: str, obstacle: np.ndarray, params: esdf.EsdfParams, runs: int) -> dict:
    spec = esdf.EsdfSpec(size_cells=obstacle.shape, resolution_m=RES)
    mask = jnp.asarray(obstacle)
    origin = jnp.zeros(spec.ndim, jnp.float32)
    center = jnp.zeros(2, jnp.float32)

    def ours() -> jax.Array:
        return esdf.build_esdf_from_mask_jit(spec, params, mask, origin, center).distance_m

    got = np.asarray(ours())
    ref = scipy_signed(obstacle)
    clip = float(params.max_distance_m)
    err = float(np.max(np.abs(got - np.clip(ref, -clip, clip))))
    t_ours = time_ms(ours, runs=runs)
    t_ref = time_ms(lambda: scipy_signed(obstacle), runs=runs, block=False)
    med_o, med_r = float(np.median(t_ours)), float(np.median(t_ref))
    print(
        f"  {name}: ours {med_o:.2f} ms, scipy {med_r:.2f} ms, ratio {med_o / med_r:.3f}, "
        f"max |err| {err:.2e} m, occupied {obstacle.mean():.3f}"
    )
    return {
        "ours_ms": t_ours,
        "scipy_ms": t_ref,
        "ratio": med_o / med_r,
        "max_abs_err_m": err,
        "occupied_fraction": float(obstacle.mean()),
        "shape": list(obstacle.shape),
    }


def main() -> None:
    setup()
    rng = np.random.default_rng(0)
    exact = esdf.EsdfParams()
    main_obstacle = blocky((400, 400), 0.10, rng)
    nearly_empty = np.zeros((400, 400), bool)
    nearly_empty[3, 5] = True
    scattered = np.zeros((400, 400), bool)  # 20 single-cell obstacles: more than 16 sites
    scattered[rng.choice(400, 20, replace=False), rng.choice(400, 20, replace=False)] = True
    details = {
        "blocky_400": case("blocky 400x400", main_obstacle, exact, runs=21),
        "nearly_empty_400": case("nearly empty 400x400", nearly_empty, exact, runs=11),
        "scattered_20_400": case("20 scattered cells 400x400", scattered, exact, runs=11),
        "nearly_empty_400_truncated_5m": case(
            "nearly empty 400x400, max_distance_m=5",
            nearly_empty,
            esdf.EsdfParams(max_distance_m=5.0),
            runs=11,
        ),
        "blocky_1600x1050": case("blocky 1600x1050", blocky((1600, 1050), 0.10, rng), exact, 5),
        "blocky_3d_200x200x20": case(
            "blocky 3-D 200x200x20", blocky((200, 200, 20), 0.10, rng), exact, runs=5
        ),
    }
    main_case = details["blocky_400"]
    ok = main_case["ratio"] <= 0.5 and main_case["max_abs_err_m"] <= 1e-4
    write_result(
        "esdf_window_400",
        main_case["ours_ms"],
        "scipy.ndimage.distance_transform_edt (signed, float64)",
        main_case["scipy_ms"],
        bar="ratio <= 0.5 on 400x400 blocky (10 %), max |err| <= 1e-4 m",
        passed=bool(ok),
        **details,
    )


if __name__ == "__main__":
    main()
