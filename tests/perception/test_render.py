"""The VLM image: size, format, and borders exactly where the segment geometry puts them."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from get_jax.perception import panorama as pn
from get_jax.perception import render as rd

SPEC = pn.PanoramaSpec(width_px=720, height_px=360, n_segments=11)
GREY = np.array([60, 90, 120], np.uint8)


def decode_rgb(data: bytes) -> np.ndarray:
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    assert img is not None
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def flat_panorama(spec):
    return np.broadcast_to(GREY, (spec.height_px, spec.width_px, 3)).copy()


@pytest.mark.parametrize("out_w,out_h,t", [(1100, 550, None), (550, 275, 1), (720, 360, 3)])
def test_png_borders_lie_on_segment_geometry(out_w, out_h, t):
    data = rd.render_for_vlm(flat_panorama(SPEC), SPEC, out_w, out_h, fmt="png", thickness_px=t)
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    img = decode_rgb(data)
    assert img.shape == (out_h, out_w, 3)
    t = rd.default_thickness_px(out_w) if t is None else t
    # the geometry: first column of each segment at the output width
    starts = pn.segment_columns(rd.output_spec(SPEC, out_w, out_h))[1:, 0]
    np.testing.assert_allclose(starts, np.arange(1, 11) * out_w / 11, atol=0.5)
    body = img[rd.label_box_height_px(out_h) + 1 :]
    is_border = np.all(body == rd.BORDER_RGB, axis=-1)  # (rows, cols)
    border_cols = np.nonzero(is_border.all(axis=0))[0]
    expect = np.concatenate([np.arange(s - (t + 1) // 2, s + t // 2) for s in starts])
    np.testing.assert_array_equal(border_cols, expect)
    # every other column below the labels is the untouched panorama
    other = np.setdiff1d(np.arange(out_w), expect)
    assert np.all(body[:, other] == GREY)


def test_labels_drawn_in_each_segment():
    out_w, out_h = 1100, 550
    img = decode_rgb(rd.render_for_vlm(flat_panorama(SPEC), SPEC, out_w, out_h, fmt="png"))
    box = img[: rd.label_box_height_px(out_h)]
    for a, b in pn.segment_columns(rd.output_spec(SPEC, out_w, out_h)):
        cx = (a + b) // 2
        patch = box[:, cx - 10 : cx + 10]
        assert np.any(np.all(patch == rd.LABEL_BOX_RGB, axis=-1))  # dark box
        assert np.any(patch.min(axis=-1) > 200)  # white text


def test_jpeg_size_and_border_colour():
    spec = pn.PanoramaSpec(width_px=2048, height_px=1024, n_segments=11)
    cfg = pn.RenderConfig(out_width_px=1536, out_height_px=768, fmt="jpeg", quality=90)
    data = rd.render_from_config(flat_panorama(spec), spec, cfg)
    assert data[:2] == b"\xff\xd8"
    img = decode_rgb(data).astype(int)
    assert img.shape == (768, 1536, 3)
    row = 500
    for lo, hi in rd.border_columns(spec, 1536, 768, rd.default_thickness_px(1536)):
        assert np.all(img[row, lo:hi, :2] > 200)  # yellow (JPEG chroma subsampling bleeds blue)
        mid = hi + 20
        assert np.abs(img[row, mid] - GREY).max() < 20


def test_heading_is_the_middle_label_and_image_keeps_left_right():
    # left half red, right half blue: after rendering D_0 is red, D_10 blue
    rgb = flat_panorama(SPEC)
    rgb[:, :360] = (200, 0, 0)
    rgb[:, 360:] = (0, 0, 200)
    img = decode_rgb(rd.render_for_vlm(rgb, SPEC, 720, 360, fmt="png"))
    assert tuple(img[200, 10]) == (200, 0, 0) and tuple(img[200, 710]) == (0, 0, 200)


def test_bad_input():
    rgb = flat_panorama(SPEC)
    with pytest.raises(ValueError, match="rgb must have shape"):
        rd.render_for_vlm(rgb[:, :-1], SPEC, 100, 50)
    with pytest.raises(ValueError, match="rgb must have shape"):
        rd.render_for_vlm(rgb[..., 0], SPEC, 100, 50)
    with pytest.raises(TypeError, match="uint8"):
        rd.render_for_vlm(rgb.astype(np.float32), SPEC, 100, 50)
    with pytest.raises(ValueError, match="fmt"):
        rd.render_for_vlm(rgb, SPEC, 100, 50, fmt="gif")
    with pytest.raises(ValueError, match="quality"):
        rd.render_for_vlm(rgb, SPEC, 100, 50, fmt="jpeg", quality=101)
    with pytest.raises(ValueError, match="too small"):
        rd.render_for_vlm(rgb, SPEC, 5, 50)
