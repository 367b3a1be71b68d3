"""NumPy ports of the Evaluator's equations (paper appendix "Criteria Design Details"): the
independent references of the evaluator, rescore and recorded-figure tests and of
``benchmarks/bench_evaluator_batched.py``. Written from the paper, not from the library: no
``get_jax`` import.

    C_s,i = max(0, d_safe - d_i)^2, C_r,i = S_overlap / S_cover (0 where S_cover <= 0),
    C_d,i = 1 - cos(theta_i - theta_(t-1)), C_i = l1 Order(i) + l2 C_s,i + l3 C_r,i + l4 C_d,i

sorted ascending, ties by the Proposer's order; a segment with a NaN (or -inf distance, or
non-finite area, direction or previous heading) input scores +inf.
"""

from __future__ import annotations

import numpy as np

PAPER_WEIGHTS = (2.5, 10.0, 3.0, 1.5)  # l1..l4
PAPER_D_SAFE_M = 1.0


def numpy_criteria(
    d_safe_m: float | np.ndarray,
    obstacle_distance_m: np.ndarray,
    cover_area_m2: np.ndarray,
    overlap_area_m2: np.ndarray,
    segment_yaw_rad: np.ndarray,
    prev_heading_rad: float | np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(C_s, C_r, C_d, bad) in float64, broadcast over leading axes (``prev_heading_rad`` has
    one value per decision: shape (...,) against (..., N))."""
    d = np.asarray(obstacle_distance_m, np.float64)
    cover = np.asarray(cover_area_m2, np.float64)
    overlap = np.asarray(overlap_area_m2, np.float64)
    th = np.asarray(segment_yaw_rad, np.float64)
    prev = np.asarray(prev_heading_rad, np.float64)[..., None]
    with np.errstate(invalid="ignore", divide="ignore"):
        c_s = np.maximum(0.0, d_safe_m - d) ** 2
        c_r = np.where(cover > 0, overlap / np.where(cover > 0, cover, 1.0), 0.0)
        c_d = 1.0 - np.cos(th - prev)
    bad = (
        np.isnan(d)
        | (d == -np.inf)
        | ~np.isfinite(cover)
        | ~np.isfinite(overlap)
        | ~np.isfinite(th)
        | ~np.isfinite(prev)
    )
    return c_s, c_r, c_d, bad


def numpy_reference_scores(
    weights: tuple[float, float, float, float],
    d_safe_m: float | np.ndarray,
    order: np.ndarray,
    obstacle_distance_m: np.ndarray,
    cover_area_m2: np.ndarray,
    overlap_area_m2: np.ndarray,
    segment_yaw_rad: np.ndarray,
    prev_heading_rad: float | np.ndarray,
) -> np.ndarray:
    """Eq. merge_criteria in float64, broadcast over leading axes; invalid segments +inf."""
    l1, l2, l3, l4 = weights
    c_s, c_r, c_d, bad = numpy_criteria(
        d_safe_m, obstacle_distance_m, cover_area_m2, overlap_area_m2, segment_yaw_rad,
        prev_heading_rad,
    )  # fmt: skip
    with np.errstate(invalid="ignore"):
        c = l1 * np.asarray(order, np.float64) + l2 * c_s + l3 * c_r + l4 * c_d
    c = np.where(bad, np.inf, c)
    return np.where(np.isfinite(c), c, np.inf)


def numpy_reference_ranking(scores: np.ndarray, order: np.ndarray) -> np.ndarray:
    """Ascending by score, ties by Order (the tie rule)."""
    return np.lexsort((np.asarray(order), np.asarray(scores)), axis=-1)
