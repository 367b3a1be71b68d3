"""What the Proposer is shown as already looked at: checked objects and searched ground.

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

Searched ground (``mark_searched_m``). Cars parked on ground the robot passed within the
identification range were in view there: a person does not walk back along the rows already
passed. :class:`SearchedArea` rasterises the discs of radius ``mark_searched_m`` around the
path. Every pixel below the horizon meets the flat ground at one point (:func:`ground_hits`; an
object's pixel meets it behind the object). The pixels, other than the target class's, whose
point lies on searched ground move to the histogram class ``searched``
(:func:`split_searched`, from a sample of every few pixels), and a VLM's image shows them
darkened (:func:`shade_searched`). The Proposer then ranks directions by what lies beyond.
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


# ----------------------------------------------------------------------------------------------
# Searched ground: the ground the robot has already looked at from up close

SEARCHED_CLASS = "searched"  # histogram class of pixels on searched ground
SEARCHED_SHADE = 0.4  # a VLM's image shows searched ground at this fraction of its brightness


class SearchedArea:
    """The ground within ``radius_m`` of the robot's path so far, on a raster of
    ``resolution_m`` cells over the world rectangle ``origin_xy_m`` + ``extent_xy_m``.

    Anything of the target class standing there was in view within that range (the
    identification range): a person searching a car park does not walk back to the rows already
    passed. :meth:`add` each pose as the robot drives; :meth:`contains` looks points up.
    """

    def __init__(
        self,
        origin_xy_m: np.ndarray,
        extent_xy_m: np.ndarray,
        radius_m: float,
        resolution_m: float = 1.0,
    ):
        o, e = np.asarray(origin_xy_m, np.float64), np.asarray(extent_xy_m, np.float64)
        if o.shape != (2,) or e.shape != (2,) or not (np.all(np.isfinite(o)) and np.all(e > 0)):
            raise ValueError(f"need a finite (2,) origin and a positive (2,) extent, got {o}, {e}")
        if not (radius_m > 0 and resolution_m > 0):
            raise ValueError(
                f"need radius_m > 0 and resolution_m > 0, got {radius_m}, {resolution_m}"
            )
        self.origin_xy_m, self.radius_m, self.resolution_m = o, float(radius_m), float(resolution_m)
        self.shape = tuple(int(n) for n in np.ceil(e / resolution_m))
        self.searched = np.zeros(self.shape, bool)  # [ix, iy]
        r = int(np.ceil(radius_m / resolution_m))
        di, dj = np.meshgrid(np.arange(-r, r + 1), np.arange(-r, r + 1), indexing="ij")
        disc = (di * di + dj * dj) * resolution_m**2 <= radius_m**2
        self._disc = np.stack([di[disc], dj[disc]], 1)  # (D, 2) cell offsets of the disc
        self._last: np.ndarray | None = None

    def add(self, xy_m: np.ndarray) -> None:
        """Mark the disc around ``xy_m`` (2,) searched (a no-op within a cell of the last)."""
        xy = np.asarray(xy_m, np.float64)[:2]
        if not np.all(np.isfinite(xy)):
            raise ValueError(f"pose must be finite, got {xy}")
        if self._last is not None and np.hypot(*(xy - self._last)) < self.resolution_m:
            return
        self._last = xy
        c = np.floor((xy - self.origin_xy_m) / self.resolution_m).astype(np.int64) + self._disc
        ok = (c >= 0).all(1) & (c < np.asarray(self.shape)).all(1)
        self.searched[c[ok, 0], c[ok, 1]] = True

    def contains(self, xy_m: np.ndarray) -> np.ndarray:
        """(M,) bool for points ``(M, 2)``: on searched ground (outside the raster: False)."""
        c = np.floor((np.asarray(xy_m, np.float64) - self.origin_xy_m) / self.resolution_m)
        ok = np.all(np.isfinite(c), 1) & (c >= 0).all(1) & (c < np.asarray(self.shape)).all(1)
        out = np.zeros(len(c), bool)
        ci = c[ok].astype(np.int64)
        out[ok] = self.searched[ci[:, 0], ci[:, 1]]
        return out


def ground_hits(
    rays_camera: np.ndarray, T_world_camera: np.ndarray, ground_z_m: float, max_range_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """Where pixel rays ``(M, 3)`` (camera frame) meet the flat ground ``z = ground_z_m``:
    ``(xy_m (M, 2), ok (M,))``; ``ok`` is False for rays at or above the horizon and for hits
    farther than ``max_range_m`` horizontally. A pixel of an object standing on the ground hits
    the ground behind it, so its point is at least as far as the object."""
    T = np.asarray(T_world_camera, np.float64)
    d = np.asarray(rays_camera, np.float64) @ T[:3, :3].T
    dz = d[:, 2]
    below = dz < -1e-6
    s = np.where(below, (ground_z_m - T[2, 3]) / np.where(below, dz, -1.0), 0.0)
    xy = T[:2, 3] + s[:, None] * d[:, :2]
    ok = below & (s > 0) & (s * np.hypot(d[:, 0], d[:, 1]) <= max_range_m)
    return xy, ok


def split_searched(
    class_histogram: np.ndarray,
    mask_ids: np.ndarray,
    pixel_segment: np.ndarray,
    pixel_searched: np.ndarray,
    keep_ids: Sequence[int] = (),
) -> np.ndarray:
    """(N, K+1): ``class_histogram`` (N, K) with one more column, the share of every class's
    pixels that lie on searched ground, moved out of that class's column per segment.
    ``mask_ids``, ``pixel_segment``, ``pixel_searched`` (M,) are a sample of the mask's pixels
    (class id, segment, searched); classes in ``keep_ids`` (the target class, whose objects are
    checked one by one) and columns beyond the mask's classes are not moved."""
    hist = np.asarray(class_histogram, np.float32)
    n, k = hist.shape
    ids = np.asarray(mask_ids, np.int64)
    seg = np.asarray(pixel_segment, np.int64)
    srch = np.asarray(pixel_searched, bool)
    if not (ids.shape == seg.shape == srch.shape and ids.ndim == 1):
        raise ValueError(
            f"pixel samples must be (M,) alike, got {ids.shape}, {seg.shape}, {srch.shape}"
        )
    use = (ids >= 0) & (ids < k) & (seg >= 0) & (seg < n)
    flat = seg[use] * k + ids[use]
    total = np.bincount(flat, minlength=n * k).reshape(n, k)
    done = np.bincount(flat, weights=srch[use], minlength=n * k).reshape(n, k)
    share = np.where(total > 0, done / np.maximum(total, 1), 0.0).astype(np.float32)
    for i in keep_ids:
        if 0 <= i < k:
            share[:, i] = 0.0
    moved = hist * share
    return np.concatenate([hist - moved, moved.sum(1, keepdims=True)], axis=1)


def shade_searched(rgb: np.ndarray, searched: np.ndarray) -> np.ndarray:
    """A copy of ``rgb`` (H', W', 3) uint8 with the pixels on searched ground darkened to
    ``SEARCHED_SHADE``; ``searched`` (h, w) bool may be coarser (sampled at each pixel)."""
    rgb = np.asarray(rgb)
    sel = _at_image_pixels(np.asarray(searched, bool), rgb.shape[:2])
    out = rgb.copy()
    out[sel] = (out[sel].astype(np.float32) * SEARCHED_SHADE).astype(np.uint8)
    return out
