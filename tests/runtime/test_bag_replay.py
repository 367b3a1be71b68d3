"""Bag replay through the runtime: a simulated episode recorded as a ROS 2 bag replays to the
same decisions, also through malformed messages, NaN points and time going backwards."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from rosbags.rosbag2 import Reader, Writer

from get_jax.runtime import bag_replay as br
from get_jax.runtime import rosbag_io as rb
from get_jax.runtime.loop import SearchRuntime
from get_jax.testing import FAST_SEARCH_OVERRIDES

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
FAST = list(FAST_SEARCH_OVERRIDES)
N_DECISIONS = 8
TP = rb.BagTopics()


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    with initialize_config_dir(config_dir=str(CONFIGS), version_base="1.3"):
        cfg = OmegaConf.to_container(compose(config_name="config", overrides=FAST), resolve=True)
    bag = tmp_path_factory.mktemp("bags") / "episode"
    rec = br.record_sim_episode(cfg, 0, bag, max_decisions=N_DECISIONS)
    return cfg, rec


def test_recording_writes_bag_decisions_and_meta(recorded):
    cfg, rec = recorded
    assert rec.bag_path.is_dir() and rec.observations == N_DECISIONS
    assert len(rec.decisions) == N_DECISIONS
    assert br.read_decisions(rec.decisions_path) == rec.decisions
    meta = json.loads(rec.meta_path.read_text())
    assert meta["task"]["instance_name"] and meta["meta"]["seed"] == 0
    assert meta["runtime_counters"]["rejected"] == 0
    d = rec.decisions[0]
    assert {"mode", "goal_xy_m", "ranking", "command", "plan"} <= set(d)
    assert any(x["ranking"] is not None for x in rec.decisions)  # a reasoning decision (D*)
    obs, report = rb.read_observations(rec.bag_path)
    assert len(obs) == N_DECISIONS and report.skipped == []
    assert [o.time_s for o in obs] == [x["time_s"] for x in rec.decisions]


def test_replay_gives_the_same_decisions(recorded):
    cfg, rec = recorded
    with br.runtime_for_recording(cfg, rec.bag_path) as rt:
        report = rb.BagReadReport()
        replayed = br.replay_bag(rec.bag_path, rt, report=report)
    assert report.observations == N_DECISIONS and report.skipped == []
    assert replayed == rec.decisions  # exact, floats included (see bag_replay docstring)


def _write_raw(path: Path, messages: list[tuple[str, str, object, int]]) -> Path:
    """(topic, msgtype, message or raw CDR bytes, log time ns), written as given."""
    store = rb._typestore()
    w = Writer(path, version=9)
    w.open()
    conns = {}
    for topic, msgtype, msg, log_ns in messages:
        if topic not in conns:
            conns[topic] = w.add_connection(topic, msgtype, typestore=store)
        raw = msg if isinstance(msg, bytes | memoryview) else store.serialize_cdr(msg, msgtype)
        w.write(conns[topic], log_ns, bytes(raw))
    w.close()
    return path


def _observation_messages(o, ns: int, points: np.ndarray | None = None):
    return [
        (TP.odometry, rb.ODOM_TYPE, rb.odometry_msg(o.pose, ns, "map", "base_link"), ns),
        (TP.panorama_rgb, rb.IMAGE_TYPE, rb.image_msg(o.panorama_rgb, ns, "pano", "rgb8"), ns),
        (TP.panorama_mask, rb.IMAGE_TYPE,
         rb.image_msg(o.panorama_mask, ns, "pano", "32SC1"), ns),
        (TP.detections, rb.DETECTIONS_TYPE, rb.detections_msg(o.detections, ns, "map"), ns),
        (TP.points, rb.CLOUD_TYPE,
         rb.cloud_msg(o.points_world if points is None else points, ns, "map"), ns),
    ]  # fmt: skip


def test_replay_through_bad_messages_keeps_the_decisions(recorded, tmp_path):
    cfg, rec = recorded
    obs, _ = rb.read_observations(rec.bag_path)
    store = rb._typestore()
    with Reader(rec.bag_path) as reader:  # the recorded messages, copied byte for byte
        clean = [(c.topic, c.msgtype, raw, t) for c, t, raw in reader.messages()]
    msgs, k = [], -1
    for topic, typ, raw, t in clean:
        if topic != TP.points:
            msgs.append((topic, typ, raw, t))
            continue
        k += 1
        if k == 1:  # NaN points: dropped by the reader and counted
            msg = store.deserialize_cdr(raw, typ)
            pts, _ = rb.parse_cloud(msg, "map")
            pts = np.concatenate([pts, np.full((9, 3), np.nan, np.float32)])
            msgs.append((topic, typ, rb.cloud_msg(pts, t, "map"), t))
        else:
            msgs.append((topic, typ, raw, t))
        if k == 2:  # a malformed cloud (its z field lies past point_step)
            bad = rb.cloud_msg(obs[k].points_world, t + 1_000_000, "map")
            f = list(bad.fields)
            f[2] = dataclasses.replace(f[2], offset=12)
            msgs.append((topic, typ, dataclasses.replace(bad, fields=f), t + 1_000_000))
        if k == 3:  # a whole observation stamped half a second in the past
            for m in _observation_messages(obs[k], t - 500_000_000):
                msgs.append((*m[:3], t + 2_000_000))
    dirty = _write_raw(tmp_path / "dirty", msgs)
    report = rb.BagReadReport()
    with br.runtime_for_recording(cfg, rec.bag_path) as rt:
        replayed = br.replay_bag(dirty, rt, report=report)
        assert rt.status()["counters"]["rejected"] == 0
    reasons = report.reasons()
    assert report.nonfinite_points_dropped == 9
    assert reasons["cloud point_step"] == 1
    assert reasons["time went backwards"] == 5  # odometry, both images, detections, cloud
    assert report.observations == N_DECISIONS
    assert replayed == rec.decisions


def test_replay_needs_a_synchronous_runtime_and_a_bag(recorded, tmp_path):
    cfg, rec = recorded
    rt = SearchRuntime.__new__(SearchRuntime)
    rt.synchronous, rt.decisions = False, []
    with pytest.raises(ValueError, match="synchronous"):
        br.replay_bag(rec.bag_path, rt)
    rt.synchronous = True
    with pytest.raises(rb.BagError, match="does not exist"):
        br.replay_bag(tmp_path / "nope", rt)


def test_bag_observation_is_what_the_bag_gives_back(recorded, tmp_path):
    _, rec = recorded
    obs, _ = rb.read_observations(rec.bag_path)
    rng = np.random.default_rng(1)
    small = dataclasses.replace(obs[0], points_world=obs[0].points_world[:50],
                                T_world_camera=np.eye(4))  # fmt: skip
    raw = [
        dataclasses.replace(
            small,
            time_s=float(k + rng.uniform(0.0, 0.999)),
            pose=dataclasses.replace(small.pose, yaw_rad=float(rng.uniform(-7.0, 7.0))),
        )
        for k in range(60)
    ]
    back, _ = rb.read_observations(rb.write_observations(tmp_path / "many", raw))
    assert len(back) == len(raw)
    for o, r in zip(raw, back, strict=True):
        b = br.bag_observation(o)
        assert b.time_s == r.time_s and b.pose.yaw_rad == r.pose.yaw_rad
        assert b.T_world_camera is None and r.T_world_camera is None
        np.testing.assert_array_equal(b.pose.position_m, r.pose.position_m)
        assert b.points_world.tobytes() == r.points_world.tobytes()
        assert [(d.class_name, d.instance_id, d.range_m) for d in b.detections] == [
            (d.class_name, d.instance_id, d.range_m) for d in r.detections
        ]
