"""What the Proposer is shown as already looked at: the objects checked from close by.

The detector only names the target; every other object of its class is "a vehicle". An object
of the target class seen within the checked range and not identified is *not* the target
(``SearchAgent`` keeps its position in ``checked_xy_m``). A language model that sees the same
parked cars in every picture keeps ranking their direction first (our campus runs: GET wandered
in its first parking lot for most of the budget); a person marks the cars already looked at.
So, before the Proposer ranks the panorama, the pixels of checked objects are marked:

- the class histogram gets one more class, ``checked_<target class>`` (e.g. ``checked_vehicle``),
  and the target class's pixel share in a segment is split between the two in proportion to the
  checked pixels (:func:`split_histogram`). The simulated proposer's relevance of an unlisted
  class is 0, so a segment whose cars were all checked is ranked like one without cars;
- the image sent to a vision-language model has the checked pixels painted grey
  (:func:`paint_checked`; the prompt says what grey means).

Which pixels belong to a detection. The mask knows classes, not instances, so each visible
detection claims the columns within its angular half-width ``atan(half_width_m / range)``
around its azimuth, plus one column (``Detection.half_width_m``, the detector's box; a detector
that does not report it gets ``half_size_m``), nearest detection first, as the nearer object
hides the farther one; and
the target-class pixels of the columns claimed by a checked detection are checked
(:func:`checked_columns`). Elevation is not used: a farther unchecked car seen above a nearer
checked one in the same columns counts as checked.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from get_jax.types import Detection

CHECKED_PREFIX = "checked_"
CHECKED_GREY = (128, 128, 128)  # RGB of checked pixels in the image for a vision-language model


def checked_class_name(target_class: str) -> str:
    """The histogram class of checked objects of ``target_class`` (e.g. ``checked_vehicle``)."""
    return CHECKED_PREFIX + target_class


def is_checked(xy_m: np.ndarray, checked_xy_m: np.ndarray, match_m: float) -> bool:
    """Whether ``xy_m`` (2,) lies within ``match_m`` of a checked position ``(C, 2)``
    (``near_mask`` for one point)."""
    return bool(near_mask(np.asarray(xy_m)[:2], checked_xy_m, match_m)[0])


def near_mask(xy_m: np.ndarray, others_xy_m: np.ndarray, radius_m: float) -> np.ndarray:
    """(N,) bool: whether each of the points ``(N, 2)`` lies within ``radius_m`` of one of
    ``others_xy_m`` ``(M, 2)``."""
    xy, others = _points_2d(xy_m, "xy_m"), _points_2d(others_xy_m, "others_xy_m")
    if len(xy) == 0 or len(others) == 0:
        return np.zeros(len(xy), bool)
    d2 = np.sum((xy[:, None, :] - others[None]) ** 2, axis=-1)
    return d2.min(axis=1) <= radius_m * radius_m


def _points_2d(xy_m: np.ndarray, name: str) -> np.ndarray:
    """``xy_m`` as (N, 2) float64: a single (2,) point is (1, 2), an empty input (0, 2)."""
    a = np.asarray(xy_m, np.float64)
    if a.size == 0:
        return a.reshape(0, 2)
    a = np.atleast_2d(a)
    if a.ndim != 2 or a.shape[1] != 2:
        raise ValueError(f"{name} must be (N, 2) world points, got shape {a.shape}")
    return a


def checked_columns(
    width_px: int,
    T_world_camera: np.ndarray,
    detections: Sequence[Detection],
    target_class: str,
    checked_xy_m: np.ndarray,
    half_size_m: float,
    match_m: float,
) -> np.ndarray:
    """(W,) bool: the panorama columns whose nearest claiming detection of ``target_class`` is
    checked (module docstring). ``T_world_camera`` (4, 4) is the camera pose of the panorama;
    ``half_size_m`` the half width of detections without one; identified detections (the
    target) are never checked."""
    T = np.asarray(T_world_camera, np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ValueError(f"T_world_camera must be a finite (4, 4) transform, got {T.shape}")
    if half_size_m <= 0 or match_m <= 0:
        raise ValueError(f"need half_size_m > 0 and match_m > 0, got {half_size_m}, {match_m}")
    W = int(width_px)
    owner_range = np.full(W, np.inf)
    owner_checked = np.zeros(W, bool)
    az_col = np.pi - (np.arange(W) + 0.5) * (2 * np.pi / W)  # column centre azimuths (rad)
    R, t = T[:3, :3], T[:3, 3]
    for d in detections:
        if d.class_name != target_class:
            continue
        p = np.asarray(d.position_world_m, np.float64)
        if p.shape[0] < 2 or not np.all(np.isfinite(p)):
            continue
        if p.shape[0] == 2:
            p = np.array([p[0], p[1], t[2]])
        pc = R.T @ (p[:3] - t)
        r_xy = float(np.hypot(pc[0], pc[1]))
        if r_xy < 1e-6:
            continue
        az = float(np.arctan2(pc[1], pc[0]))
        hw = float(d.half_width_m) if d.half_width_m > 0 else half_size_m
        half = float(np.arctan2(hw, r_xy)) + 2 * np.pi / W
        dist = np.abs(np.angle(np.exp(1j * (az_col - az))))
        claim = (dist <= half) & (r_xy < owner_range)
        if not claim.any():
            continue
        checked = d.instance_id is None and is_checked(p[:2], checked_xy_m, match_m)
        owner_range[claim] = r_xy
        owner_checked[claim] = checked
    return owner_checked


def split_histogram(
    class_histogram: np.ndarray,
    mask: np.ndarray,
    column_segment: np.ndarray,
    columns_checked: np.ndarray,
    class_id: int,
) -> np.ndarray:
    """(N, K+1): ``class_histogram`` (N, K) with one more column, the checked share of class
    ``class_id``, moved out of that class's column in proportion to its checked pixels per
    segment. ``mask`` (H, W) class ids, ``column_segment`` (W,) segment of every column."""
    hist = np.asarray(class_histogram, np.float32)
    n, k = hist.shape
    if not 0 <= class_id < k:
        raise ValueError(f"class_id {class_id} outside the histogram's {k} classes")
    mask = np.asarray(mask)
    seg = np.asarray(column_segment, np.int64)
    cols = np.asarray(columns_checked, bool)
    if mask.ndim != 2 or seg.shape != (mask.shape[1],) or cols.shape != seg.shape:
        raise ValueError(
            f"mask (H, W), column_segment (W,) and columns_checked (W,) must agree, got "
            f"{mask.shape}, {seg.shape}, {cols.shape}"
        )
    of_class = (mask == class_id).sum(axis=0)  # (W,) class pixels per column
    total = np.bincount(seg, weights=of_class, minlength=n)[:n]
    checked = np.bincount(seg, weights=of_class * cols, minlength=n)[:n]
    share = np.where(total > 0, checked / np.maximum(total, 1), 0.0).astype(np.float32)
    out = np.concatenate([hist, np.zeros((n, 1), np.float32)], axis=1)
    out[:, k] = hist[:, class_id] * share
    out[:, class_id] = hist[:, class_id] - out[:, k]
    return out


def _at_image_pixels(grid: np.ndarray, image_hw: tuple[int, int]) -> np.ndarray:
    """``grid`` (h, w) sampled at every pixel of an (H', W') image (nearest cell)."""
    g = np.asarray(grid)
    hi, wi = image_hw
    return g[(np.arange(hi) * g.shape[0]) // hi][:, (np.arange(wi) * g.shape[1]) // wi]


def paint_checked(
    rgb: np.ndarray, mask: np.ndarray, columns_checked: np.ndarray, class_id: int
) -> np.ndarray:
    """A copy of ``rgb`` (H', W', 3) uint8 with the checked pixels of ``class_id`` grey. The
    mask (H, W) may be coarser than the image: it is sampled at each image pixel."""
    rgb = np.asarray(rgb)
    hw = rgb.shape[:2]
    cols = np.asarray(columns_checked, bool)[None, :]
    sel = (_at_image_pixels(mask, hw) == class_id) & _at_image_pixels(cols, hw)
    out = rgb.copy()
    out[sel] = CHECKED_GREY
    return out
