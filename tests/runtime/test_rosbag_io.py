"""ROS 2 bag I/O: round trip, sync rule, every documented bad-input case, what a recorded bag
holds (topics, types, QoS, REP 105 frames, vision_msgs detections) and compression."""

from __future__ import annotations

import dataclasses
import math
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from rosbags.interfaces import QosDurability, QosReliability
from rosbags.rosbag2 import Reader, Writer

from get_jax.runtime import rosbag_io as rb
from get_jax.types import Detection, Observation, Pose

TP = rb.BagTopics()
S = 1_000_000_000


def _obs(i: int, rng: np.random.Generator, n_points: int = 40, hw=(6, 12)) -> Observation:
    dets = (
        (
            Detection("vehicle", rng.normal(size=3), 3.5, "vehicle-17", 1.25),
            Detection("door", np.ones(3), 1.0),
        )
        if i % 2
        else ()
    )
    return Observation(
        time_s=1.0 + 0.25 * i,
        pose=Pose(rng.normal(size=3) * 10, float(rng.uniform(-math.pi, math.pi))),
        points_world=(rng.normal(size=(n_points, 3)) * 5).astype(np.float32),
        panorama_rgb=rng.integers(0, 256, (*hw, 3), dtype=np.uint8),
        panorama_mask=rng.integers(-1, 9, hw).astype(np.int32),
        detections=dets,
    )


def _assert_same(a: Observation, b: Observation) -> None:
    assert abs(a.time_s - b.time_s) <= 1e-9
    np.testing.assert_array_equal(a.pose.position_m, b.pose.position_m)
    dyaw = (a.pose.yaw_rad - b.pose.yaw_rad + math.pi) % (2 * math.pi) - math.pi
    assert abs(dyaw) < 1e-12
    assert b.points_world.dtype == np.float32 and b.points_world.shape == a.points_world.shape
    assert a.points_world.tobytes() == b.points_world.tobytes()  # bit-exact
    assert b.panorama_rgb.dtype == np.uint8 and b.panorama_mask.dtype == np.int32
    np.testing.assert_array_equal(a.panorama_rgb, b.panorama_rgb)
    np.testing.assert_array_equal(a.panorama_mask, b.panorama_mask)
    assert len(a.detections) == len(b.detections)
    for da, db in zip(a.detections, b.detections, strict=True):
        assert (da.class_name, da.instance_id, da.half_width_m) == (
            db.class_name,
            db.instance_id,
            db.half_width_m,
        )
        np.testing.assert_array_equal(da.position_world_m, db.position_world_m)
        # Detection3D has no range: the reader measures it from the paired pose
        want = math.dist(db.position_world_m, b.pose.position_m)
        assert math.isclose(db.range_m, want, rel_tol=1e-12)


@pytest.mark.parametrize(
    ("storage", "mask_encoding"), [("sqlite3", "32SC1"), ("mcap", "32SC1"), ("sqlite3", "mono16")]
)
def test_round_trip_exact(tmp_path: Path, storage: str, mask_encoding: str) -> None:
    rng = np.random.default_rng(0)
    obs = [_obs(i, rng) for i in range(5)]
    obs.append(dataclasses.replace(_obs(5, rng, n_points=0), pose=Pose(np.zeros(3), 4.0)))
    path = rb.write_observations(tmp_path / "ep", obs, storage=storage, mask_encoding=mask_encoding)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ep"]  # no temp folder left behind
    back, report = rb.read_observations(path)
    assert len(back) == len(obs) == report.observations
    assert report.skipped == [] and report.nonfinite_points_dropped == 0
    for a, b in zip(obs, back, strict=True):
        _assert_same(a, b)
    assert math.isclose(back[-1].pose.yaw_rad, 4.0 - 2 * math.pi)  # yaw comes back wrapped


def test_custom_topics_and_frames(tmp_path: Path) -> None:
    tp = rb.BagTopics(points="/lidar", odometry="/odom", world_frame="world", base_frame="base")
    obs = [_obs(i, np.random.default_rng(i)) for i in range(2)]
    rb.write_observations(tmp_path / "b", obs, tp)
    back, _ = rb.read_observations(tmp_path / "b", tp)
    assert len(back) == 2
    _, report = rb.read_observations(tmp_path / "b")  # default topics: not there
    assert set(report.missing_topics) == {"/get/points", "/get/odom"}


# ---------------------------------------------------------------- hand-made bags


def _bag(path: Path, messages: list[tuple[str, str, object, int]]) -> Path:
    """Write (topic, msgtype, message or raw bytes, log time ns) as given, no checks."""
    store = rb._typestore()
    w = Writer(path, version=9)
    w.open()
    conns = {}
    for topic, msgtype, _, _ in messages:
        if topic not in conns:
            conns[topic] = w.add_connection(topic, msgtype, typestore=store)
    for topic, msgtype, msg, log_ns in messages:
        raw = msg if isinstance(msg, bytes) else store.serialize_cdr(msg, msgtype)
        w.write(conns[topic], log_ns, raw)
    w.close()
    return path


def _aux(obs: Observation, ns: int) -> list[tuple[str, str, object, int]]:
    return [
        (TP.odometry, rb.ODOM_TYPE, rb.odometry_msg(obs.pose, ns, "map", "base_link"), ns),
        (TP.panorama_rgb, rb.IMAGE_TYPE, rb.image_msg(obs.panorama_rgb, ns, "p", "rgb8"), ns),
        (TP.panorama_mask, rb.IMAGE_TYPE, rb.image_msg(obs.panorama_mask, ns, "p", "32SC1"), ns),
    ]


def _cloud(points: np.ndarray, ns: int, frame: str = "map") -> tuple[str, str, object, int]:
    return (TP.points, rb.CLOUD_TYPE, rb.cloud_msg(points, ns, frame), ns)


def _episode(n: int, seed: int = 0) -> list[tuple[Observation, int]]:
    rng = np.random.default_rng(seed)
    return [(o, rb._time_ns(o.time_s)) for o in (_obs(i, rng) for i in range(n))]


def test_malformed_clouds_are_skipped_with_reasons(tmp_path: Path) -> None:
    (o0, t0), (o1, t1) = _episode(2)
    good = rb.cloud_msg(o0.points_world, t0, "map")
    f = good.fields
    int_x = dataclasses.replace(f[0], datatype=5)
    far_z = dataclasses.replace(f[2], offset=10)
    bad = {
        "no z": dataclasses.replace(good, fields=f[:2]),
        "int x": dataclasses.replace(good, fields=[int_x, f[1], f[2]]),
        "z past point_step": dataclasses.replace(good, fields=[f[0], f[1], far_z]),
        "short data": dataclasses.replace(good, data=good.data[:-1]),
        "row_step": dataclasses.replace(good, row_step=good.row_step - 12),
        "frame": dataclasses.replace(good, header=rb._header(t0, "base_link")),
    }
    msgs = _aux(o0, t0)
    for k, msg in enumerate(bad.values()):
        msg = dataclasses.replace(msg, header=rb._header(t0 + k, msg.header.frame_id))
        msgs.append((TP.points, rb.CLOUD_TYPE, msg, t0 + k))
    msgs.append((TP.points, rb.CLOUD_TYPE, b"\x00\x01\x00\x00\x07", t0 + 50))  # not CDR
    msgs += [*_aux(o1, t1), _cloud(o1.points_world, t1)]
    back, report = rb.read_observations(_bag(tmp_path / "b", msgs))
    assert len(back) == 1 and back[0].points_world.tobytes() == o1.points_world.tobytes()
    assert report.reasons() == {
        "cloud fields": 2,
        "cloud point_step": 1,
        "cloud size": 2,
        "cloud frame": 1,
        "undecodable": 1,
    }
    assert all(s.topic == TP.points for s in report.skipped)


def test_padded_big_endian_and_float64_clouds_are_read(tmp_path: Path) -> None:
    (o0, t0), (o1, t1), (o2, t2) = _episode(3)
    pts = o0.points_world
    t = rb._typestore().types
    pf = t["sensor_msgs/msg/PointField"]

    def cloud(rec: np.ndarray, fields, ns: int, big: bool, row_pad: int = 0):
        raw = rec.tobytes()
        row = len(raw) + row_pad
        data = np.frombuffer(raw + b"\xee" * row_pad, dtype=np.uint8)
        return t[rb.CLOUD_TYPE](
            header=rb._header(ns, "map"), height=1, width=len(rec), fields=fields,
            is_bigendian=big, point_step=rec.dtype.itemsize, row_step=row, data=data,
            is_dense=True,
        )  # fmt: skip

    # 20-byte points: z, intensity, x, y (float32, big-endian), plus row padding
    be = np.dtype({"names": ["z", "i", "x", "y"], "formats": [">f4"] * 4, "offsets": [0, 4, 8, 12],
                   "itemsize": 20})  # fmt: skip
    rec = np.zeros(len(pts), be)
    rec["x"], rec["y"], rec["z"] = pts[:, 0], pts[:, 1], pts[:, 2]
    f_be = [
        pf(name=n, offset=o, datatype=7, count=1)
        for n, o in zip("zixy", (0, 4, 8, 12), strict=True)
    ]
    # float64 little-endian
    d64 = np.dtype({"names": list("xyz"), "formats": ["<f8"] * 3, "offsets": [0, 8, 16]})
    rec64 = np.zeros(len(pts), d64)
    rec64["x"], rec64["y"], rec64["z"] = pts[:, 0], pts[:, 1], pts[:, 2]
    f64 = [pf(name=n, offset=8 * k, datatype=8, count=1) for k, n in enumerate("xyz")]
    msgs = [*_aux(o0, t0), (TP.points, rb.CLOUD_TYPE, cloud(rec, f_be, t0, True, 3), t0)]
    msgs += [*_aux(o1, t1), (TP.points, rb.CLOUD_TYPE, cloud(rec64, f64, t1, False), t1)]
    back, report = rb.read_observations(_bag(tmp_path / "b", msgs))
    assert report.skipped == [] and len(back) == 2
    for b in back:
        assert b.points_world.tobytes() == pts.tobytes()


def test_nonfinite_points_are_dropped_and_counted(tmp_path: Path) -> None:
    (o0, t0), (o1, t1) = _episode(2)
    p0 = o0.points_world.copy()
    p0[[1, 4], 0], p0[7, 2], p0[9] = np.nan, np.inf, -np.inf
    p1 = np.full((3, 3), np.nan, np.float32)
    msgs = [*_aux(o0, t0), _cloud(p0, t0), *_aux(o1, t1), _cloud(p1, t1)]
    back, report = rb.read_observations(_bag(tmp_path / "b", msgs))
    assert report.nonfinite_points_dropped == 4 + 3 and report.skipped == []
    keep = np.isfinite(p0).all(axis=1)
    assert back[0].points_world.tobytes() == p0[keep].tobytes()
    assert back[1].points_world.shape == (0, 3)
    assert all(np.isfinite(b.points_world).all() for b in back)


def test_malformed_images_and_odometry_are_skipped(tmp_path: Path) -> None:
    ep = _episode(5)
    msgs = []
    for k, (o, t) in enumerate(ep):
        odom, rgb, mask = (m for _, _, m, _ in _aux(o, t))
        if k == 0:  # odometry with a non-unit quaternion
            q = dataclasses.replace(odom.pose.pose.orientation, w=2.0)
            pose = dataclasses.replace(odom.pose.pose, orientation=q)
            odom = dataclasses.replace(odom, pose=dataclasses.replace(odom.pose, pose=pose))
        elif k == 1:  # panorama in an unsupported encoding
            rgb = dataclasses.replace(rgb, encoding="yuv422")
        elif k == 2:  # mask data shorter than height * step
            mask = dataclasses.replace(mask, data=mask.data[:-4])
        elif k == 3:  # a valid 16-bit mask, but not the panorama's size
            mask = rb.image_msg(np.zeros((3, 4), np.int32), t, "p", "mono16")
        msgs += [
            (TP.odometry, rb.ODOM_TYPE, odom, t),
            (TP.panorama_rgb, rb.IMAGE_TYPE, rgb, t),
            (TP.panorama_mask, rb.IMAGE_TYPE, mask, t),
            _cloud(o.points_world, t),
        ]
    rep = rb.BagReadReport()
    back = list(rb.iter_observations(_bag(tmp_path / "b", msgs), sync_tolerance_s=0.01, report=rep))
    assert [b.time_s for b in back] == [ep[4][0].time_s]
    assert rep.reasons() == {
        "odometry quaternion": 1,
        "image encoding": 1,
        "image size": 1,
        "no odometry in sync window": 1,
        "no panorama in sync window": 1,
        "no mask in sync window": 1,
        "mask size": 1,
    }


def test_time_going_backwards_is_dropped(tmp_path: Path) -> None:
    ep = _episode(4)
    (o0, t0), (o1, t1), (o2, t2), (o3, t3) = ep
    msgs = [*_aux(o0, t0), _cloud(o0.points_world, t0)]
    msgs += [*_aux(o2, t2), _cloud(o2.points_world, t2)]
    # logged later, stamped earlier: the cloud and its aux go back in time
    late = t2 + 1
    msgs += [(tp, ty, m, late) for tp, ty, m, _ in [*_aux(o1, t1), _cloud(o1.points_world, t1)]]
    msgs += [(tp, ty, m, late + 1) for tp, ty, m, _ in [_cloud(o2.points_world, t2)]]  # duplicate
    msgs += [*_aux(o3, t3), _cloud(o3.points_world, t3)]
    back, report = rb.read_observations(_bag(tmp_path / "b", msgs))
    assert [b.time_s for b in back] == [o0.time_s, o2.time_s, o3.time_s]
    assert report.reasons() == {"time went backwards": 4, "duplicate stamp": 1}
    times = [b.time_s for b in back]
    assert times == sorted(times)


def test_sync_rule_latest_at_or_before_within_tolerance(tmp_path: Path) -> None:
    (o0, t0), (o1, _) = _episode(2)
    cloud = _cloud(o0.points_world, t0)
    # a second odometry stamped after the cloud must not be used; ties are order-independent
    after = (TP.odometry, rb.ODOM_TYPE, rb.odometry_msg(o1.pose, t0 + 5, "map", "b"), t0 + 5)
    early = [(tp, ty, m, t0 - 60_000_000) for tp, ty, m, _ in _aux(o0, t0 - 60_000_000)]
    msgs_tie = [cloud, *_aux(o0, t0), after]  # cloud logged before its aux at the same time
    back, rep = rb.read_observations(_bag(tmp_path / "tie", msgs_tie))
    assert len(back) == 1 and rep.skipped == []
    np.testing.assert_array_equal(back[0].pose.position_m, o0.pose.position_m)
    # aux 60 ms before the cloud: inside a 0.1 s window, outside a 0.05 s one
    path = _bag(tmp_path / "early", [*early, cloud])
    assert len(rb.read_observations(path, sync_tolerance_s=0.1)[0]) == 1
    back, rep = rb.read_observations(path, sync_tolerance_s=0.05)
    assert back == [] and rep.reasons() == {"no odometry in sync window": 1}
    assert rb.read_observations(path)[0][0].detections == ()  # no detections topic: ()


def test_empty_and_missing_topics(tmp_path: Path) -> None:
    store = rb._typestore()
    w = Writer(tmp_path / "empty", version=9)
    w.open()
    required = [
        (TP.points, rb.CLOUD_TYPE),
        (TP.odometry, rb.ODOM_TYPE),
        (TP.panorama_rgb, rb.IMAGE_TYPE),
        (TP.panorama_mask, rb.IMAGE_TYPE),
    ]
    for topic, typ in required:
        w.add_connection(topic, typ, typestore=store)
    w.close()
    back, rep = rb.read_observations(tmp_path / "empty")
    assert back == [] and rep.skipped == [] and rep.missing_topics == []

    (o0, t0), _ = _episode(2)
    no_mask = [m for m in _aux(o0, t0) if m[0] != TP.panorama_mask] + [_cloud(o0.points_world, t0)]
    back, rep = rb.read_observations(_bag(tmp_path / "nomask", no_mask))
    assert back == [] and rep.missing_topics == [TP.panorama_mask]
    # the right topic name with the wrong type counts as missing
    wrong = [*_aux(o0, t0), (TP.points, rb.IMAGE_TYPE, _aux(o0, t0)[1][2], t0)]
    back, rep = rb.read_observations(_bag(tmp_path / "wrongtype", wrong))
    assert back == [] and rep.missing_topics == [TP.points]

    with pytest.raises(rb.BagError, match="does not exist"):
        rb.read_observations(tmp_path / "nope")
    (tmp_path / "junk").mkdir()
    with pytest.raises(rb.BagError, match="cannot open"):
        rb.read_observations(tmp_path / "junk")


def test_writer_refuses_bad_input_and_leaves_no_half_bag(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    o0, o1 = _obs(0, rng), _obs(1, rng)
    with pytest.raises(ValueError, match="does not increase"):
        rb.write_observations(tmp_path / "b", [o1, o0])
    bad_pts = dataclasses.replace(o0, points_world=o0.points_world.astype(np.float64))
    with pytest.raises(ValueError, match="float32"):
        rb.write_observations(tmp_path / "b", [bad_pts])
    bad_mask = dataclasses.replace(o0, panorama_mask=o0.panorama_mask[:, :-1])
    with pytest.raises(ValueError, match="does not match"):
        rb.write_observations(tmp_path / "b", [bad_mask])
    assert list(tmp_path.iterdir()) == []  # nothing half-written, no temp folders
    rb.write_observations(tmp_path / "b", [o0])
    with pytest.raises(rb.BagError, match="exists"):
        rb.write_observations(tmp_path / "b", [o0])


def test_bgr8_and_row_padded_images_are_read(tmp_path: Path) -> None:
    (o0, t0), _ = _episode(2)
    rgb, mask = o0.panorama_rgb, o0.panorama_mask
    h, w = mask.shape
    t = rb._typestore().types
    bgr = np.zeros((h, w * 3 + 5), np.uint8)  # 5 padding bytes per row
    bgr[:, : w * 3] = rgb[..., ::-1].reshape(h, -1)
    img = t[rb.IMAGE_TYPE](
        header=rb._header(t0, "p"), height=h, width=w, encoding="bgr8", is_bigendian=0,
        step=w * 3 + 5, data=bgr.reshape(-1),
    )  # fmt: skip
    m16 = np.where(mask < 0, 65535, mask).astype(">u2")  # big-endian mono16
    mimg = t[rb.IMAGE_TYPE](
        header=rb._header(t0, "p"), height=h, width=w, encoding="mono16", is_bigendian=1,
        step=w * 2, data=np.frombuffer(m16.tobytes(), np.uint8),
    )  # fmt: skip
    msgs = [
        _aux(o0, t0)[0],
        (TP.panorama_rgb, rb.IMAGE_TYPE, img, t0),
        (TP.panorama_mask, rb.IMAGE_TYPE, mimg, t0),
        _cloud(o0.points_world, t0),
    ]
    back, report = rb.read_observations(_bag(tmp_path / "b", msgs))
    assert report.skipped == [] and len(back) == 1
    np.testing.assert_array_equal(back[0].panorama_rgb, rgb)
    np.testing.assert_array_equal(back[0].panorama_mask, mask)


@settings(deadline=None, max_examples=15, suppress_health_check=[HealthCheck.too_slow])
@given(
    hnp.arrays(
        np.float32,
        st.tuples(st.integers(0, 30), st.just(3)),
        elements=st.floats(width=32, allow_nan=True, allow_infinity=True),
    )
)
def test_any_cloud_reads_back_as_its_finite_points(points: np.ndarray) -> None:
    (o0, t0), _ = _episode(2)
    with tempfile.TemporaryDirectory() as d:
        back, report = rb.read_observations(
            _bag(Path(d) / "b", [*_aux(o0, t0), _cloud(points, t0)])
        )
    keep = np.isfinite(points).all(axis=1)
    assert report.nonfinite_points_dropped == int((~keep).sum())
    assert len(back) == 1 and back[0].points_world.tobytes() == points[keep].tobytes()


# ---------------------------------------------------------------- what a recorded bag holds
# Read back with rosbags' own reader and a typestore of its own (not rb._typestore), so these
# check the bag as any ROS 2 tool sees it.

EXTRINSICS = {
    "lidar": np.array([[1.0, 0, 0, 0.1], [0, 1, 0, 0], [0, 0, 1, 0.45], [0, 0, 0, 1]]),
    "panorama": np.array(
        [[0.0, -1, 0, 0.1], [1, 0, 0, 0.02], [0, 0, 1, 0.6], [0, 0, 0, 1]]
    ),  # yawed a quarter turn
}


def _humble():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def _messages(path: Path) -> dict[str, list[tuple[int, object]]]:
    """topic -> [(log ns, message)], decoded with the bag's own message definitions."""
    from rosbags.typesys import get_types_from_msg

    store = _humble()
    out: dict[str, list] = {}
    with Reader(path) as reader:
        for c in reader.connections:
            if c.msgtype not in store.types:
                store.register(get_types_from_msg(c.msgdef.data, c.msgtype))
        for c, t, raw in reader.messages():
            out.setdefault(c.topic, []).append((t, store.deserialize_cdr(raw, c.msgtype)))
    return out


def _matrix(tr) -> np.ndarray:
    x, y, z, w = tr.rotation.x, tr.rotation.y, tr.rotation.z, tr.rotation.w
    T = np.eye(4)
    T[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    T[:3, 3] = tr.translation.x, tr.translation.y, tr.translation.z
    return T


def _pose_T(pose: Pose) -> np.ndarray:
    c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = pose.position_m
    return T


def test_bag_topics_types_and_qos_as_rosbags_reads_them(tmp_path: Path) -> None:
    rng = np.random.default_rng(4)
    obs = [_obs(i, rng) for i in range(3)]
    rb.write_observations(tmp_path / "b", obs, T_base_sensors=EXTRINSICS)
    with Reader(tmp_path / "b") as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        counts = {c.topic: c.msgcount for c in reader.connections}
        qos = {c.topic: c.ext.offered_qos_profiles[0] for c in reader.connections}
    assert types == {
        "/get/points": "sensor_msgs/msg/PointCloud2",
        "/get/odom": "nav_msgs/msg/Odometry",
        "/get/panorama/rgb": "sensor_msgs/msg/Image",
        "/get/panorama/mask": "sensor_msgs/msg/Image",
        "/get/detections": "vision_msgs/msg/Detection3DArray",
        "/tf": "tf2_msgs/msg/TFMessage",
        "/tf_static": "tf2_msgs/msg/TFMessage",
        "/clock": "rosgraph_msgs/msg/Clock",
    }
    assert counts == {t: (1 if t == "/tf_static" else 3) for t in types}
    assert qos["/tf_static"].durability == QosDurability.TRANSIENT_LOCAL
    assert (qos["/tf_static"].depth, qos["/tf"].depth) == (1, 100)
    assert qos["/tf"].durability == QosDurability.VOLATILE
    assert qos["/clock"].reliability == QosReliability.BEST_EFFORT
    assert qos["/get/points"].reliability == QosReliability.RELIABLE


@pytest.mark.parametrize("offset", [False, True])
def test_tf_chain_tf_static_and_clock(tmp_path: Path, offset: bool) -> None:
    """REP 105: map -> odom -> base_link on /tf composes to the odometry pose; /tf_static holds
    base_link -> each sensor frame as configured; /clock ticks with the stamps."""
    rng = np.random.default_rng(5)
    obs = [_obs(i, rng) for i in range(4)]
    T_map_odom = np.eye(4)
    if offset:  # odom drifted 3 m and 0.4 rad from map
        c, s = math.cos(0.4), math.sin(0.4)
        T_map_odom[:2, :2] = [[c, -s], [s, c]]
        T_map_odom[:3, 3] = [3.0, -1.0, 0.0]
    rb.write_observations(
        tmp_path / "b", obs, T_base_sensors=EXTRINSICS, T_map_odom=T_map_odom if offset else None
    )
    msgs = _messages(tmp_path / "b")
    stamps = [rb._time_ns(o.time_s) for o in obs]
    assert [t for t, _ in msgs["/tf"]] == stamps
    for o, (t, m) in zip(obs, msgs["/tf"], strict=True):
        assert [(x.header.frame_id, x.child_frame_id) for x in m.transforms] == [
            ("map", "odom"),
            ("odom", "base_link"),
        ]
        assert all(x.header.stamp.sec * S + x.header.stamp.nanosec == t for x in m.transforms)
        map_odom, odom_base = (_matrix(x.transform) for x in m.transforms)
        np.testing.assert_allclose(map_odom, T_map_odom, atol=1e-12)
        np.testing.assert_allclose(map_odom @ odom_base, _pose_T(o.pose), atol=1e-9)
        if not offset:  # odom == map: odom -> base_link is the odometry's own pose, exactly
            odom = next(m2 for t2, m2 in msgs["/get/odom"] if t2 == t).pose.pose
            tr = m.transforms[1].transform
            assert (tr.rotation.z, tr.rotation.w) == (odom.orientation.z, odom.orientation.w)
            assert tr.translation.x == odom.position.x and tr.translation.z == odom.position.z
    ((t_static, static),) = msgs["/tf_static"]
    assert t_static == stamps[0]
    got = {x.child_frame_id: (x.header.frame_id, _matrix(x.transform)) for x in static.transforms}
    assert set(got) == {"lidar", "panorama"}
    for frame, (parent, T) in got.items():
        assert parent == "base_link"
        np.testing.assert_allclose(T, EXTRINSICS[frame], atol=1e-12)
    clock = [(t, m.clock.sec * S + m.clock.nanosec) for t, m in msgs["/clock"]]
    assert clock == list(zip(stamps, stamps, strict=True))
    # the images carry the camera frame that /tf_static connects to base_link
    assert {m.header.frame_id for _, m in msgs["/get/panorama/rgb"]} == {"panorama"}


def test_detections_are_vision_msgs_detection3d(tmp_path: Path) -> None:
    """Written as vision_msgs/Detection3DArray (4.1 definitions, stored in the bag), decoded
    here from the bag's own definition, and read back by the reader."""
    rng = np.random.default_rng(6)
    o = _obs(1, rng)  # two detections: one identified with a box, one generic without
    rb.write_observations(tmp_path / "b", [o])
    with Reader(tmp_path / "b") as reader:
        (conn,) = [c for c in reader.connections if c.topic == "/get/detections"]
    # the upstream fields (ros-perception/vision_msgs 4.1.1, ros2 branch), in order
    for line in (
        "std_msgs/Header header\nvision_msgs/Detection3D[] detections",
        "MSG: vision_msgs/Detection3D\nstd_msgs/Header header\n"
        "vision_msgs/ObjectHypothesisWithPose[] results\nvision_msgs/BoundingBox3D bbox\nstring id",
        "MSG: vision_msgs/ObjectHypothesisWithPose\nvision_msgs/ObjectHypothesis hypothesis\n"
        "geometry_msgs/PoseWithCovariance pose",
        "MSG: vision_msgs/ObjectHypothesis\nstring class_id\nfloat64 score",
        "MSG: vision_msgs/BoundingBox3D\ngeometry_msgs/Pose center\ngeometry_msgs/Vector3 size",
    ):
        assert line in conn.msgdef.data
    ((_, arr),) = _messages(tmp_path / "b")["/get/detections"]
    assert arr.header.frame_id == "map" and len(arr.detections) == 2
    for d, want in zip(arr.detections, o.detections, strict=True):
        (h,) = d.results
        assert (h.hypothesis.class_id, h.hypothesis.score, d.id) == (
            want.class_name,
            1.0,
            want.instance_id or "",
        )
        c = d.bbox.center.position
        np.testing.assert_array_equal([c.x, c.y, c.z], want.position_world_m)
        p = h.pose.pose.position
        np.testing.assert_array_equal([p.x, p.y, p.z], want.position_world_m)
        assert (d.bbox.size.x, d.bbox.size.y) == (2 * want.half_width_m, 2 * want.half_width_m)
    ((back,), report) = rb.read_observations(tmp_path / "b")
    assert report.skipped == [] and [d.instance_id for d in back.detections] == ["vehicle-17", None]
    assert [d.half_width_m for d in back.detections] == [1.25, 0.0]


def _det3d(
    results: list[tuple[str, float]], xyz, size=(0.0, 0.0), frame: str = "", ident: str = ""
):
    t = rb._typestore().types
    g, v = "geometry_msgs/msg/", "vision_msgs/msg/"
    point = t[g + "Point"](x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2]))
    pose = t[g + "Pose"](
        position=point, orientation=t[g + "Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)
    )
    hyps = [
        t[v + "ObjectHypothesisWithPose"](
            hypothesis=t[v + "ObjectHypothesis"](class_id=c, score=s),
            pose=t[g + "PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
        )
        for c, s in results
    ]
    return t[v + "Detection3D"](
        header=rb._header(0, frame),
        results=hyps,
        bbox=t[v + "BoundingBox3D"](
            center=pose, size=t[g + "Vector3"](x=float(size[0]), y=float(size[1]), z=2.0)
        ),
        id=ident,
    )


def test_detection3d_arrays_from_another_detector(tmp_path: Path) -> None:
    (o0, t0), (o1, t1), (o2, t2) = _episode(3)
    t = rb._typestore().types
    several = t[rb.DETECTIONS_TYPE](
        header=rb._header(t0, "map"),
        detections=[
            _det3d([("tree", 0.2), ("vehicle", 0.9), ("door", 0.5)], (4.0, 3.0, 1.0), (3.0, 1.0)),
            _det3d([("door", 0.7)], (1.0, 2.0, 0.5), frame="map", ident="door-3"),
        ],
    )
    other_frame = t[rb.DETECTIONS_TYPE](
        header=rb._header(t1, "camera"), detections=[_det3d([("door", 1.0)], (1, 1, 1))]
    )
    no_class = t[rb.DETECTIONS_TYPE](
        header=rb._header(t2, "map"), detections=[_det3d([], (1, 1, 1))]
    )
    msgs = []
    for (o, ns), det in zip(
        ((o0, t0), (o1, t1), (o2, t2)), (several, other_frame, no_class), strict=True
    ):
        msgs += [*_aux(o, ns), (TP.detections, rb.DETECTIONS_TYPE, det, ns)]
        msgs.append(_cloud(o.points_world, ns))
    back, report = rb.read_observations(_bag(tmp_path / "b", msgs), sync_tolerance_s=0.01)
    assert len(back) == 3
    d0, d1 = back[0].detections
    assert (d0.class_name, d0.instance_id, d0.half_width_m) == ("vehicle", None, 1.5)
    assert (d1.class_name, d1.instance_id, d1.half_width_m) == ("door", "door-3", 0.0)
    assert d0.range_m == pytest.approx(math.dist([4.0, 3.0, 1.0], o0.pose.position_m))
    assert back[1].detections == () and back[2].detections == ()  # their arrays were skipped
    assert report.reasons() == {"detections frame": 1, "detections results": 1}


def test_detections_of_another_type_are_named_not_read(tmp_path: Path) -> None:
    """The old private get_jax_msgs/DetectionArray (or any other type) on the detections topic
    is not decoded: the report says so, and the observations carry no detections."""
    from rosbags.typesys import get_types_from_msg

    store = rb._typestore()
    store.register(get_types_from_msg("string class_name\n", "get_jax_msgs/msg/Legacy"))
    (o0, t0), _ = _episode(2)
    legacy = store.types["get_jax_msgs/msg/Legacy"](class_name="vehicle")
    msgs = [*_aux(o0, t0), (TP.detections, "get_jax_msgs/msg/Legacy", legacy, t0)]
    back, report = rb.read_observations(_bag(tmp_path / "b", [*msgs, _cloud(o0.points_world, t0)]))
    assert len(back) == 1 and back[0].detections == ()
    assert report.notes == [
        "topic /get/detections not read: type get_jax_msgs/msg/Legacy, "
        "want vision_msgs/msg/Detection3DArray"
    ]


# ---------------------------------------------------------------- compression


@pytest.mark.parametrize(
    ("storage", "compression", "suffix"),
    [
        ("sqlite3", "message", ".db3"),
        ("sqlite3", "file", ".db3.zstd"),
        ("mcap", "message", ".mcap"),
        ("mcap", "file", ".mcap.zstd"),
        ("mcap", "storage", ".mcap"),
    ],
)
def test_compressed_bag_reads_back_identically(
    tmp_path: Path, storage: str, compression: str, suffix: str
) -> None:
    rng = np.random.default_rng(7)
    obs = [_obs(i, rng, n_points=300, hw=(16, 32)) for i in range(6)]
    plain = rb.write_observations(
        tmp_path / "plain", obs, storage=storage, T_base_sensors=EXTRINSICS
    )
    packed = rb.write_observations(
        tmp_path / "z", obs, storage=storage, compression=compression, T_base_sensors=EXTRINSICS
    )
    files = sorted(p.name for p in packed.iterdir())
    assert files == sorted(["metadata.yaml", "z" + suffix])
    with Reader(plain) as a, Reader(packed) as b:  # rosbags decompresses: the same messages
        # rosbag2's metadata: per message or per file zstd; MCAP chunk compression is not in it
        assert (b.compression_mode or None) == (None if compression == "storage" else compression)
        assert (b.compression_format or None) == (None if compression == "storage" else "zstd")
        raw_a = [(c.topic, t, bytes(r)) for c, t, r in a.messages()]
        raw_b = [(c.topic, t, bytes(r)) for c, t, r in b.messages()]
    assert raw_a == raw_b and len(raw_a) == 6 * 7 + 1
    if compression != "file":  # the bytes on disk are compressed, not the plain ones
        data = next(p for p in packed.iterdir() if p.suffix != ".yaml").read_bytes()
        assert raw_a[-1][2] not in data
    back_a, rep_a = rb.read_observations(plain)
    back_b, rep_b = rb.read_observations(packed)
    assert rep_b.complete and rep_b.skipped == [] and len(back_b) == len(obs)
    for a, b in zip(back_a, back_b, strict=True):
        _assert_same(a, b)
        assert a.pose.yaw_rad == b.pose.yaw_rad


def test_writer_options_are_checked(tmp_path: Path) -> None:
    o = _obs(0, np.random.default_rng(8))
    with pytest.raises(ValueError, match="needs storage 'mcap'"):
        rb.BagWriter(tmp_path / "a", compression="storage")
    with pytest.raises(ValueError, match="compression must be"):
        rb.BagWriter(tmp_path / "a", compression="lz4")
    skew = np.eye(4)
    skew[0, 1] = 0.5
    with pytest.raises(ValueError, match=r"T_base_sensors\['lidar'\] is not a rigid"):
        rb.BagWriter(tmp_path / "a", T_base_sensors={"lidar": skew})
    with pytest.raises(ValueError, match="T_map_odom must be a finite"):
        rb.BagWriter(tmp_path / "a", T_map_odom=np.eye(3))
    assert list(tmp_path.iterdir()) == []  # nothing created by a refused writer
    rb.write_observations(tmp_path / "a", [o], storage="mcap", compression="storage")
    assert len(rb.read_observations(tmp_path / "a")[0]) == 1


def test_a_parser_failing_unexpectedly_skips_only_that_message(tmp_path: Path, monkeypatch) -> None:
    """Bad input never aborts the read: an error no parser anticipated (here injected into the
    panorama parser for one stamp) skips that message as invalid."""
    (o0, t0), (o1, t1) = _episode(2)
    msgs = [*_aux(o0, t0), _cloud(o0.points_world, t0), *_aux(o1, t1), _cloud(o1.points_world, t1)]
    path = _bag(tmp_path / "b", msgs)
    real = rb.parse_rgb

    def flaky(msg):
        if rb._stamp_ns(msg) == t0:
            raise OverflowError("injected")
        return real(msg)

    monkeypatch.setattr(rb, "parse_rgb", flaky)
    back, report = rb.read_observations(path)
    assert [o.time_s for o in back] == [o1.time_s]
    assert [(s.topic, s.stamp_ns, s.reason) for s in report.skipped] == [
        (TP.panorama_rgb, t0, "invalid: OverflowError: injected"),
        (TP.points, t0, "no panorama in sync window"),
    ]
