"""Checked objects shown to the Proposer (get_jax.search.checked) and the agent's use of them."""

from __future__ import annotations

import numpy as np
import pytest

from get_jax.perception import panorama as pano
from get_jax.search import checked as ck
from get_jax.search import reasoning as reasoning_mod
from get_jax.sim.runner import build_agent, build_episode, search_task
from get_jax.testing import compose_search
from get_jax.types import Detection

W, H = 220, 20
EYE = np.eye(4)


def _az_columns(az_rad: float, half_width_m: float, range_m: float) -> np.ndarray:
    """Reference: the columns whose centre azimuth lies within the object's half angle (plus one
    column) of az_rad."""
    half_rad = np.arctan2(half_width_m, range_m) + 2 * np.pi / W
    az = np.pi - (np.arange(W) + 0.5) * 2 * np.pi / W
    return np.flatnonzero(np.abs(np.angle(np.exp(1j * (az - az_rad)))) <= half_rad)


def _det(x, y, ident=None, half_width_m=0.0):
    return Detection("vehicle", np.array([x, y, 0.0]), float(np.hypot(x, y)), ident, half_width_m)


def test_checked_detection_claims_its_angular_width():
    checked = np.array([[10.0, 0.0]])
    dets = (_det(10.0, 0.0), _det(0.0, 10.0))  # ahead (checked), left (not)
    cols = ck.checked_columns(W, EYE, dets, "vehicle", checked, 2.25, 2.5)
    np.testing.assert_array_equal(np.flatnonzero(cols), _az_columns(0.0, 2.25, 10.0))


def test_the_detectors_box_width_is_used_when_given():
    dets = (_det(0.0, -8.0, half_width_m=0.6),)  # right, a door 1.2 m wide
    cols = ck.checked_columns(W, EYE, dets, "vehicle", np.array([[0.0, -8.0]]), 2.25, 2.5)
    np.testing.assert_array_equal(np.flatnonzero(cols), _az_columns(-np.pi / 2, 0.6, 8.0))


def test_the_nearer_detection_owns_shared_columns():
    near_unchecked = (_det(5.0, 0.0), _det(20.0, 0.0))
    cols = ck.checked_columns(W, EYE, near_unchecked, "vehicle", np.array([[20.0, 0.0]]), 2.25, 2.5)
    assert not cols.any()  # the far checked car is hidden behind the near unchecked one
    cols = ck.checked_columns(W, EYE, near_unchecked, "vehicle", np.array([[5.0, 0.0]]), 2.25, 2.5)
    np.testing.assert_array_equal(np.flatnonzero(cols), _az_columns(0.0, 2.25, 5.0))


def test_camera_pose_and_identified_target():
    T = np.eye(4)
    T[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]  # heading +y
    T[:2, 3] = [3.0, 4.0]
    checked = np.array([[3.0, 14.0], [-7.0, 4.0]])
    dets = (_det(3.0, 14.0), _det(-7.0, 4.0, ident="vehicle-1"))  # ahead; left, the target
    cols = ck.checked_columns(W, T, dets, "vehicle", checked, 2.25, 2.5)
    np.testing.assert_array_equal(np.flatnonzero(cols), _az_columns(0.0, 2.25, 10.0))
    other = ck.checked_columns(W, EYE, (Detection("door", np.ones(3), 1.4),), "vehicle",
                               np.ones((1, 2)), 1.0, 2.5)  # fmt: skip
    assert not other.any()  # other classes are ignored


def test_split_histogram_equals_the_kernel_on_the_relabelled_mask():
    """Reference: relabel the checked pixels to class K and run the project's histogram kernel."""
    rng = np.random.default_rng(0)
    K, cls = 4, 2
    spec = pano.PanoramaSpec(width_px=W, height_px=H, n_segments=11)
    mask = rng.integers(-1, K, size=(H, W)).astype(np.int32)
    cols = rng.random(W) < 0.3
    hist = np.asarray(pano.segment_class_histogram(spec, mask, K))
    got = ck.split_histogram(hist, mask, pano.column_segments(spec), cols, cls)
    relabelled = np.where((mask == cls) & cols[None, :], K, mask)
    want = np.asarray(pano.segment_class_histogram(spec, relabelled, K + 1))
    np.testing.assert_allclose(got, want, atol=1e-6)
    none = ck.split_histogram(hist, mask, pano.column_segments(spec), np.zeros(W, bool), cls)
    np.testing.assert_array_equal(none[:, :K], hist)
    assert not none[:, K].any()


def test_paint_checked_on_a_finer_image():
    mask = np.zeros((H, W), np.int32)
    mask[5:10, 100:120] = 3
    cols = np.zeros(W, bool)
    cols[110:] = True
    rgb = np.full((2 * H, 2 * W, 3), 7, np.uint8)
    out = ck.paint_checked(rgb, mask, cols, 3)
    grey = np.all(out == ck.CHECKED_GREY, axis=-1)
    want = np.zeros((2 * H, 2 * W), bool)
    want[10:20, 220:240] = True
    np.testing.assert_array_equal(grey, want)
    assert np.all(rgb == 7)  # the input is not changed


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="T_world_camera"):
        ck.checked_columns(W, np.eye(3), (), "vehicle", np.zeros((0, 2)), 1.0, 1.0)
    with pytest.raises(ValueError, match="half_size_m"):
        ck.checked_columns(W, EYE, (), "vehicle", np.zeros((0, 2)), 0.0, 1.0)
    hist = np.zeros((11, 3), np.float32)
    seg = pano.column_segments(pano.PanoramaSpec(width_px=W, height_px=H, n_segments=11))
    with pytest.raises(ValueError, match="class_id 3"):
        ck.split_histogram(hist, np.zeros((H, W)), seg, np.zeros(W, bool), 3)
    with pytest.raises(ValueError, match="must agree"):
        ck.split_histogram(hist, np.zeros((H, W + 1)), seg, np.zeros(W, bool), 0)


def _agent_at_start(overrides):
    """(episode, agent, first observation, task) of the small scene's seed 0, reset."""
    cfg = compose_search(overrides)
    ep = build_episode(cfg, seed=0)
    agent = build_agent(cfg, ep, None)
    obs = ep.reset(0)
    task = search_task(ep)
    agent.reset(task)
    return ep, agent, obs, task


def _proposer_inputs(monkeypatch, agent) -> list:
    """The list the ``ProposerObservation`` of each of the agent's DoUT decisions is appended
    to."""
    seen = []
    proposer = agent.strategy.reasoning.proposer
    orig = proposer.propose
    monkeypatch.setattr(
        proposer, "propose", lambda t, o, m, **k: seen.append(o) or orig(t, o, m, **k)
    )
    return seen


def test_the_proposer_sees_the_objects_the_agent_checked(monkeypatch):
    """An unidentified detection of the target class close by is checked: the next DoUT
    decision's histogram moves its pixels to ``checked_<class>``; a far one is not checked."""
    _, agent, obs, task = _agent_at_start([])
    maps = agent.maps
    cls = task.target_class
    cid = maps.class_names.index(cls)
    pose = obs.pose.as_se2()
    ahead = pose[:2] + 3.0 * np.array([np.cos(pose[2]), np.sin(pose[2])])
    far = pose[:2] - 30.0 * np.array([np.cos(pose[2]), np.sin(pose[2])])
    mask = np.array(obs.panorama_mask)
    w = mask.shape[1]
    mask[mask.shape[0] // 2 :, w // 2 - 3 : w // 2 + 3] = cid  # the object's pixels, ahead
    dets = (
        Detection(cls, np.array([*ahead, 0.5]), 3.0),
        Detection(cls, np.array([*far, 0.5]), 30.0),
    )
    obs = type(obs)(**{**obs.__dict__, "panorama_mask": mask, "detections": dets})
    seen = _proposer_inputs(monkeypatch, agent)  # reason, do not approach
    agent.act(obs)
    assert len(agent.checked_xy_m) == 1
    np.testing.assert_allclose(agent.checked_xy_m[0], ahead)
    assert seen and seen[-1].class_names == (*maps.class_names, "checked_" + cls)
    hist = np.asarray(seen[-1].class_histogram)
    centre = maps.n_segments // 2
    assert hist[centre, -1] > 0 and hist[centre, cid] == 0
    np.testing.assert_allclose(hist[:, cid] + hist[:, -1], maps.segments.class_histogram[:, cid])
    assert agent.records[-1]["checked_columns"] > 0
    # a vision-language model gets the checked pixels grey
    images = []
    monkeypatch.setattr(reasoning_mod.pano_render, "render_for_vlm",
                        lambda rgb, *a: images.append(rgb) or b"")  # fmt: skip
    monkeypatch.setattr(agent.strategy.reasoning, "send_image", True)
    agent.act(obs)
    grey = np.all(images[-1] == ck.CHECKED_GREY, axis=-1)
    assert grey.any() and np.all(mask[grey] == cid)
    assert not np.all(obs.panorama_rgb == ck.CHECKED_GREY, axis=-1).any()  # a copy was painted


def test_near_mask_is_is_checked_for_many_points():
    rng = np.random.default_rng(3)
    xy, others = rng.uniform(0, 10, (40, 2)), rng.uniform(0, 10, (7, 2))
    want = [ck.is_checked(p, others, 1.5) for p in xy]
    np.testing.assert_array_equal(ck.near_mask(xy, others, 1.5), want)
    assert 0 < sum(want) < len(want)  # both answers occur
    assert ck.near_mask(np.zeros((0, 2)), others, 1.5).shape == (0,)
    assert not ck.near_mask(xy, np.zeros((0, 2)), 1.5).any()
    with pytest.raises(ValueError, match="others_xy_m"):
        ck.near_mask(xy, np.zeros((4, 3)), 1.5)  # (x, y, z) rows are not silently reshaped
