"""The panorama as the vision-language model sees it: segment borders and labels D_0..D_(N-1).

Host-side (NumPy + OpenCV), not a JAX kernel. The image is resized to the configured size, the
border between segments D_(i-1) and D_i is a filled vertical band of ``thickness_px`` columns
``[s_i - ceil(t/2), s_i + floor(t/2))`` where ``s_i`` is segment i's first column *at the output
width* (``panorama.segment_columns`` of the output-sized spec), and each segment's label "D<i>"
is written centred in its columns on a dark box at the top. The seam (the left and right edges,
behind the robot) gets no border: it is the image edge. Output is JPEG or PNG bytes.
"""

from __future__ import annotations

import cv2
import numpy as np

from get_jax.perception.panorama import PanoramaSpec, RenderConfig, segment_columns

BORDER_RGB = (255, 255, 0)  # yellow borders
LABEL_RGB = (255, 255, 255)  # white label text
LABEL_BOX_RGB = (0, 0, 0)  # on a black box


def output_spec(spec: PanoramaSpec, out_width_px: int, out_height_px: int) -> PanoramaSpec:
    """The segment geometry at the output size (same N)."""
    return PanoramaSpec(width_px=out_width_px, height_px=out_height_px, n_segments=spec.n_segments)


def default_thickness_px(out_width_px: int) -> int:
    """Border width: 2 px per 1000 output columns, at least 1."""
    return max(1, round(2 * out_width_px / 1000))


def border_columns(
    spec: PanoramaSpec, out_width_px: int, out_height_px: int, thickness_px: int
) -> np.ndarray:
    """(N-1, 2) ``[start, end)`` output columns of the borders between D_(i-1) and D_i."""
    starts = segment_columns(output_spec(spec, out_width_px, out_height_px))[1:, 0].astype(int)
    lo = starts - (thickness_px + 1) // 2
    hi = starts + thickness_px // 2
    return np.stack([np.maximum(lo, 0), np.minimum(hi, out_width_px)], axis=-1)


def label_box_height_px(out_height_px: int) -> int:
    """Rows at the top taken by the label boxes."""
    return max(12, round(out_height_px * 0.06))


def draw_segments(
    rgb: np.ndarray, spec: PanoramaSpec, thickness_px: int | None = None
) -> np.ndarray:
    """Copy of an (h, w, 3) uint8 RGB image (already at output size) with borders and labels."""
    h, w = rgb.shape[:2]
    out_spec = output_spec(spec, w, h)
    t = default_thickness_px(w) if thickness_px is None else int(thickness_px)
    img = np.ascontiguousarray(rgb).copy()
    for lo, hi in border_columns(spec, w, h, t):
        cv2.rectangle(img, (int(lo), 0), (int(hi) - 1, h - 1), BORDER_RGB, thickness=cv2.FILLED)
    box_h = label_box_height_px(h)
    font = cv2.FONT_HERSHEY_SIMPLEX
    scale = box_h / 30.0
    text_thickness = max(1, round(box_h / 15))
    for i, (a, b) in enumerate(segment_columns(out_spec)):
        text = f"D{i}"
        (tw, th), base = cv2.getTextSize(text, font, scale, text_thickness)
        cx = (int(a) + int(b)) // 2
        x0, x1 = cx - tw // 2 - 3, cx + (tw + 1) // 2 + 3
        cv2.rectangle(img, (x0, 0), (x1, box_h - 1), LABEL_BOX_RGB, thickness=cv2.FILLED)
        y = (box_h + th) // 2
        cv2.putText(
            img, text, (cx - tw // 2, y), font, scale, LABEL_RGB, text_thickness, cv2.LINE_AA
        )
    return img


def encode_image(rgb: np.ndarray, fmt: str = "jpeg", quality: int = 90) -> bytes:
    """JPEG (quality 0..100) or PNG (compression ``min(9, quality // 11)``) bytes of RGB."""
    fmt = fmt.lower()
    if fmt in ("jpeg", "jpg"):
        if not 0 <= int(quality) <= 100:
            raise ValueError(f"JPEG quality must be in 0..100, got {quality}")
        ext, flags = ".jpg", [cv2.IMWRITE_JPEG_QUALITY, int(quality)]
    elif fmt == "png":
        ext, flags = ".png", [cv2.IMWRITE_PNG_COMPRESSION, min(9, max(0, int(quality) // 11))]
    else:
        raise ValueError(f"fmt must be 'jpeg' or 'png', got {fmt!r}")
    ok, buf = cv2.imencode(ext, cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), flags)
    if not ok:
        raise RuntimeError(f"OpenCV failed to encode a {rgb.shape} image as {fmt}")
    return buf.tobytes()


def render_for_vlm(
    rgb: np.ndarray,
    spec: PanoramaSpec,
    out_width_px: int,
    out_height_px: int,
    fmt: str = "jpeg",
    quality: int = 90,
    thickness_px: int | None = None,
) -> bytes:
    """Encoded panorama (H, W, 3) uint8 RGB with segment borders and labels D_0..D_(N-1).

    ``rgb`` must match ``spec`` (``(height_px, width_px, 3)``, uint8, heading at the centre
    column). The image is resized to ``out_width_px x out_height_px`` (area interpolation when
    shrinking, linear when enlarging) before drawing, so borders are crisp at the output size.
    Raises ValueError / TypeError for an image of the wrong shape or dtype, a bad size or format.
    """
    rgb = np.asarray(rgb)
    if rgb.shape != (spec.height_px, spec.width_px, 3):
        raise ValueError(
            f"rgb must have shape (H, W, 3) = ({spec.height_px}, {spec.width_px}, 3) of the "
            f"PanoramaSpec, got {rgb.shape}"
        )
    if rgb.dtype != np.uint8:
        raise TypeError(f"rgb must be uint8, got {rgb.dtype}")
    out_width_px, out_height_px = int(out_width_px), int(out_height_px)
    if out_height_px < 1 or out_width_px < spec.n_segments:
        raise ValueError(
            f"output size {out_width_px}x{out_height_px} is too small for "
            f"{spec.n_segments} segments"
        )
    shrink = out_width_px * out_height_px < spec.width_px * spec.height_px
    interp = cv2.INTER_AREA if shrink else cv2.INTER_LINEAR
    small = cv2.resize(rgb, (out_width_px, out_height_px), interpolation=interp)
    return encode_image(draw_segments(small, spec, thickness_px), fmt, quality)


def render_from_config(rgb: np.ndarray, spec: PanoramaSpec, cfg: RenderConfig) -> bytes:
    """``render_for_vlm`` with the sizes, format and quality of the perception config."""
    return render_for_vlm(rgb, spec, cfg.out_width_px, cfg.out_height_px, cfg.fmt, cfg.quality)
