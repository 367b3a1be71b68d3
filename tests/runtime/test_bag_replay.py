"""Bag replay through the runtime: a simulated episode recorded as a ROS 2 bag replays to the
same decisions, also through malformed messages, NaN points and time going backwards, from a
compressed bag, and up to the damage of a truncated one; rejected observations are reported."""

from __future__ import annotations

import dataclasses
import json
import shutil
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


# ---------------------------------------------------------------- frames, damage, rejections


def test_recorded_bag_carries_rep105_frames_from_the_config(recorded):
    """Read with rosbags' own reader: /tf_static holds base_link -> lidar and -> panorama from
    the config's perception.camera extrinsics; /tf and /clock one per observation."""
    cfg, rec = recorded
    cam = cfg["perception"]["camera"]
    store = rb._typestore()
    with Reader(rec.bag_path) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        msgs = {}
        for c, _, raw in reader.messages():
            msgs.setdefault(c.topic, []).append(store.deserialize_cdr(raw, c.msgtype))
    assert types["/tf_static"] == types["/tf"] == "tf2_msgs/msg/TFMessage"
    assert types["/get/detections"] == "vision_msgs/msg/Detection3DArray"
    assert len(msgs["/tf"]) == len(msgs["/clock"]) == N_DECISIONS
    ((static),) = msgs["/tf_static"]
    (lidar, camera) = sorted(static.transforms, key=lambda x: x.child_frame_id)
    assert (lidar.header.frame_id, lidar.child_frame_id) == ("base_link", "lidar")
    assert (camera.header.frame_id, camera.child_frame_id) == ("base_link", "panorama")
    lt, ct = lidar.transform.translation, camera.transform.translation
    assert [lt.x, lt.y, lt.z] == pytest.approx(cam["lidar_xyz_m"])
    want = np.add(cam["lidar_xyz_m"], cam["lidar_camera_xyz_m"])  # rotations are zero here
    assert [ct.x, ct.y, ct.z] == pytest.approx(want.tolist())
    chains = {
        tuple((x.header.frame_id, x.child_frame_id) for x in m.transforms) for m in msgs["/tf"]
    }
    assert chains == {(("map", "odom"), ("odom", "base_link"))}


def _truncate_db3(src: Path, dst: Path, keep: float) -> Path:
    shutil.copytree(src, dst)
    (db,) = dst.glob("*.db3")
    db.write_bytes(db.read_bytes()[: int(db.stat().st_size * keep)])
    return db


def test_truncated_recording_replays_up_to_the_damage(recorded, tmp_path):
    cfg, rec = recorded
    db = _truncate_db3(rec.bag_path, tmp_path / "cut", 0.9)  # a tenth: inside the messages
    report = rb.BagReadReport()
    with br.runtime_for_recording(cfg, rec.bag_path) as rt:
        replayed = br.replay_bag(tmp_path / "cut", rt, report=report)
    k = report.observations
    assert 0 < k < N_DECISIONS
    assert replayed == rec.decisions[:k]  # the decisions before the damage, exactly
    assert report.stopped is not None and report.stopped.file == str(db)
    assert "truncated: the file has" in report.stopped.reason


def test_corrupt_recording_never_raises_a_raw_sqlite_error(recorded, tmp_path):
    """The first byte of the sqlite pages at 25, 50 and 75 % of the .db3 flipped (a b-tree
    page's type, or an overflow page's next-page number): replay reads what it can and reports
    the damage (once a raw apsw.CorruptError); the magic flipped: BagError naming the file."""
    cfg, rec = recorded
    (db,) = rec.bag_path.glob("*.db3")
    data = db.read_bytes()
    page = int.from_bytes(data[16:18], "big")
    for at in [0] + [int(len(data) * f) // page * page for f in (0.25, 0.5, 0.75)]:
        dst = tmp_path / f"flip{at}"
        shutil.copytree(rec.bag_path, dst)
        b = bytearray(data)
        b[at] ^= 0xFF
        (dst / db.name).write_bytes(bytes(b))
        report = rb.BagReadReport()
        with br.runtime_for_recording(cfg, rec.bag_path) as rt:
            if at == 0:
                with pytest.raises(rb.BagError) as err:
                    br.replay_bag(dst, rt, report=report)
                assert str(err.value) == (
                    f"cannot open bag {dst}: {dst / db.name}: cannot open the sqlite3 storage: "
                    "file is not a database"
                )
                continue
            replayed = br.replay_bag(dst, rt, report=report)
        assert len(replayed) == report.observations
        kind = data[at]  # the page's first byte (sqlite file format)
        if kind in (0x05, 0x0D):  # a table b-tree page: reading stops at it
            assert report.stopped is not None and report.stopped.file == str(dst / db.name)
            assert replayed == rec.decisions[: len(replayed)] and len(replayed) < N_DECISIONS
        elif kind in (0x02, 0x0A):  # the timestamp index, which the reader does not use
            assert report.complete and replayed == rec.decisions
        else:  # an overflow page (its next-page number starts with 0): one message lost
            assert kind == 0 and report.stopped is None and len(replayed) < N_DECISIONS
            assert report.reasons() == {"unreadable": 1}


def test_rejected_observation_is_in_the_report_and_replay_goes_on(recorded, tmp_path):
    """A mask with class ids the config does not have passes the bag reader, is rejected by
    the runtime, and replay carries on with the next observation."""
    cfg, rec = recorded
    obs, _ = rb.read_observations(rec.bag_path)
    k_bad = 3
    t_bad = round(obs[k_bad].time_s * 1e9)
    with Reader(rec.bag_path) as reader:
        clean = [(c.topic, c.msgtype, raw, t) for c, t, raw in reader.messages()]
    n_classes = len(json.loads(rec.meta_path.read_text())["meta"]["world"]["class_names"])
    msgs = []
    for topic, typ, raw, t in clean:
        if topic == TP.panorama_mask and t == t_bad:
            bad = np.full_like(obs[k_bad].panorama_mask, n_classes + 4)
            raw = rb.image_msg(bad, t, "panorama", "32SC1")
        msgs.append((topic, typ, raw, t))
    report = rb.BagReadReport()
    with br.runtime_for_recording(cfg, rec.bag_path) as rt:
        replayed = br.replay_bag(_write_raw(tmp_path / "bad", msgs), rt, report=report)
    assert report.observations == N_DECISIONS and report.skipped == []
    assert report.rejected == [
        rb.RejectedObservation(
            t_bad,
            f"panorama_mask class ids in [{n_classes + 4}, {n_classes + 4}], "
            f"want [-1, {n_classes - 1}]",
        )
    ]
    assert len(replayed) == N_DECISIONS - 1
    assert replayed[:k_bad] == rec.decisions[:k_bad]


def test_compressed_recording_replays_identically(recorded, tmp_path):
    """The same episode recorded into an mcap bag with zstd chunks: the same live decisions,
    and its replay gives them again."""
    cfg, rec = recorded
    bag = tmp_path / "episode_z"
    rec_z = br.record_sim_episode(
        cfg, 0, bag, max_decisions=N_DECISIONS, storage="mcap", compression="storage"
    )
    assert rec_z.decisions == rec.decisions
    assert sorted(p.name for p in bag.iterdir()) == ["episode_z.mcap", "metadata.yaml"]
    with br.runtime_for_recording(cfg, bag) as rt:
        report = rb.BagReadReport()
        replayed = br.replay_bag(bag, rt, report=report)
    assert report.complete and report.skipped == []
    assert replayed == rec.decisions
