"""ROS 2 bag I/O for observations (``rosbags``: pure Python, no ROS install needed).

One :class:`~get_jax.types.Observation` is stored as up to five messages, all with the same
header stamp (``time_s`` in integer nanoseconds):

- ``/get/odom``, ``nav_msgs/msg/Odometry``: the base pose, yaw as a quaternion about +z;
  ``frame_id`` = world frame, ``child_frame_id`` = base frame; twist and covariances zero;
- ``/get/panorama/rgb``, ``sensor_msgs/msg/Image``: the ``rgb8`` equirectangular panorama;
- ``/get/panorama/mask``, ``sensor_msgs/msg/Image``: class ids, ``32SC1`` (or ``mono16``,
  where -1 is stored as 65535);
- ``/get/detections``, ``get_jax_msgs/msg/DetectionArray``: the detector reports (a custom
  type; rosbag2 v9 stores its definition in the bag, so rosbags reads it without ROS);
- ``/get/points``, ``sensor_msgs/msg/PointCloud2``: x, y, z float32, world frame.

All names are :class:`BagTopics` defaults. Storage is ``sqlite3`` (``.db3``, the ROS 2 Humble
default) or ``mcap``; rosbag2 format version 9, Humble message definitions. ``T_world_camera``
is not stored (read back as None). Messages are written odometry, images, detections, cloud,
each with log time = header stamp.

**Sync rule (reading).** Messages are processed in bag (log-time) order; messages that share a
log time are processed auxiliary-first, cloud last, so ties never depend on storage order. Each
accepted point cloud with header stamp ``t`` becomes one observation, paired with the *latest*
accepted odometry, RGB panorama and mask whose header stamps lie in ``[t - tolerance, t]``
(default tolerance 0.1 s), looked up among the messages already read (the last 256 odometry
and 16 images per topic are kept). Detections pair by the
same rule and are optional: none in the window gives ``detections=()``. A cloud with no
odometry, panorama or mask in its window is skipped with the reason recorded. One auxiliary
message may serve several clouds.

**Bad input (reading) never raises**; each case is recorded in the :class:`BagReadReport`:

- undecodable CDR, wrong point fields (missing x/y/z, not FLOAT32/FLOAT64, count != 1, field
  past ``point_step``), inconsistent ``row_step``/``point_step``/data length, cloud not in the
  world frame, image encoding not ``rgb8``/``bgr8`` (panorama) or ``32SC1``/``16SC1``/
  ``mono16``/``16UC1`` (mask), image data length != ``height * step``, odometry with a
  non-finite position or non-unit quaternion: the message is skipped with a reason;
- NaN/Inf points: dropped from the cloud and counted (``nonfinite_points_dropped``);
- time going backwards: a message whose header stamp is earlier than the last accepted one on
  the same topic is skipped ("time went backwards"); an equal stamp is skipped as a duplicate;
- a mask whose size differs from its paired panorama: the cloud is skipped;
- a configured topic absent from the bag (or carrying another message type): nothing is
  yielded and the topic is listed in ``missing_topics`` (the detections topic is optional);
- an empty bag yields nothing.

A bag that does not exist or cannot be opened raises :class:`BagError`.
"""

from __future__ import annotations

import bisect
import collections
import dataclasses
import functools
import math
import os
import shutil
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any, Literal

import numpy as np
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from get_jax.io import _fsync_dir
from get_jax.types import Detection, Observation, Pose

__all__ = [
    "BagError",
    "BagReadReport",
    "BagTopics",
    "BagWriter",
    "MalformedMessage",
    "SkippedMessage",
    "cloud_msg",
    "detections_msg",
    "image_msg",
    "iter_observations",
    "odometry_msg",
    "parse_cloud",
    "parse_detections",
    "parse_mask",
    "parse_odometry",
    "parse_rgb",
    "read_observations",
    "write_observations",
]

CLOUD_TYPE = "sensor_msgs/msg/PointCloud2"
IMAGE_TYPE = "sensor_msgs/msg/Image"
ODOM_TYPE = "nav_msgs/msg/Odometry"
DETECTIONS_TYPE = "get_jax_msgs/msg/DetectionArray"
_DETECTION_TYPE = "get_jax_msgs/msg/Detection"

_DETECTION_MSG = """\
string class_name
geometry_msgs/Point position
float64 range_m
string instance_id
float64 half_width_m
"""
_DETECTION_ARRAY_MSG = """\
std_msgs/Header header
get_jax_msgs/Detection[] detections
"""

_FLOAT32 = 7  # sensor_msgs/PointField.FLOAT32
_FLOAT64 = 8  # sensor_msgs/PointField.FLOAT64
_NS_PER_S = 1_000_000_000
# Accepted auxiliary messages kept per topic for pairing: enough for odometry at 200 Hz and
# images at 10 Hz to cover a cloud logged up to ~1 s after its stamp, without holding many
# panoramas in memory.
_HISTORY = {"odom": 256, "rgb": 16, "mask": 16, "det": 64}


class BagError(RuntimeError):
    """The bag itself is unusable (absent, unreadable, or cannot be written)."""


class MalformedMessage(ValueError):
    """One message cannot be turned into observation data; the text says why."""


@dataclasses.dataclass(frozen=True)
class BagTopics:
    """Topic names and frame ids (YAML keys equal these field names)."""

    points: str = "/get/points"  # sensor_msgs/PointCloud2, world-frame points
    panorama_rgb: str = "/get/panorama/rgb"  # sensor_msgs/Image rgb8
    panorama_mask: str = "/get/panorama/mask"  # sensor_msgs/Image 32SC1 class ids
    odometry: str = "/get/odom"  # nav_msgs/Odometry base pose
    detections: str = "/get/detections"  # get_jax_msgs/DetectionArray (optional on read)
    world_frame: str = "map"  # frame_id of the clouds and the odometry
    base_frame: str = "base_link"  # child_frame_id of the odometry
    camera_frame: str = "panorama"  # frame_id of the panorama images


@dataclasses.dataclass(frozen=True)
class SkippedMessage:
    """One message that did not contribute to an observation."""

    topic: str
    stamp_ns: int  # header stamp when decodable, else the bag's log time
    reason: str


@dataclasses.dataclass
class BagReadReport:
    """What reading a bag did: counts and every skipped message with its reason."""

    observations: int = 0  # observations yielded
    messages_read: dict[str, int] = dataclasses.field(default_factory=dict)  # per topic
    skipped: list[SkippedMessage] = dataclasses.field(default_factory=list)
    nonfinite_points_dropped: int = 0  # NaN/Inf points removed from the clouds
    missing_topics: list[str] = dataclasses.field(default_factory=list)  # required, absent

    def reasons(self) -> collections.Counter[str]:
        """Skip reasons without their numbers, counted (for logs and tests)."""
        return collections.Counter(s.reason.split(":")[0] for s in self.skipped)


@functools.lru_cache(maxsize=1)
def _typestore() -> Any:
    store = get_typestore(Stores.ROS2_HUMBLE)
    types = {}
    types.update(get_types_from_msg(_DETECTION_MSG, _DETECTION_TYPE))
    types.update(get_types_from_msg(_DETECTION_ARRAY_MSG, DETECTIONS_TYPE))
    store.register(types)
    return store


# ----------------------------------------------------------------------------- messages out


def _time_ns(time_s: float) -> int:
    if not math.isfinite(time_s):
        raise ValueError(f"observation time_s must be finite, got {time_s}")
    return round(time_s * _NS_PER_S)


def _header(stamp_ns: int, frame_id: str) -> Any:
    t = _typestore().types
    sec, nanosec = divmod(stamp_ns, _NS_PER_S)
    return t["std_msgs/msg/Header"](
        stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec), frame_id=frame_id
    )


def cloud_msg(points_world: np.ndarray, stamp_ns: int, frame_id: str) -> Any:
    """``sensor_msgs/PointCloud2`` with x, y, z float32 little-endian, ``point_step`` 12."""
    pts = np.asarray(points_world)
    if pts.ndim != 2 or pts.shape[1] != 3 or pts.dtype != np.float32:
        raise ValueError(f"points_world must be (N, 3) float32, got {pts.shape} {pts.dtype}")
    t = _typestore().types
    fields = [
        t["sensor_msgs/msg/PointField"](name=n, offset=4 * i, datatype=_FLOAT32, count=1)
        for i, n in enumerate("xyz")
    ]
    data = np.frombuffer(np.ascontiguousarray(pts, dtype="<f4").tobytes(), dtype=np.uint8)
    return t[CLOUD_TYPE](
        header=_header(stamp_ns, frame_id),
        height=1,
        width=pts.shape[0],
        fields=fields,
        is_bigendian=False,
        point_step=12,
        row_step=12 * pts.shape[0],
        data=data,
        is_dense=bool(np.isfinite(pts).all()),
    )


def image_msg(image: np.ndarray, stamp_ns: int, frame_id: str, encoding: str) -> Any:
    """``sensor_msgs/Image``: ``rgb8`` from (H, W, 3) uint8; ``32SC1``/``mono16`` from (H, W)
    int32 class ids (``mono16`` stores -1 as 65535 and needs ids in [-1, 65534])."""
    img = np.asarray(image)
    if encoding == "rgb8":
        if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
            raise ValueError(f"panorama_rgb must be (H, W, 3) uint8, got {img.shape} {img.dtype}")
        raw = np.ascontiguousarray(img)
    elif encoding in ("32SC1", "mono16"):
        if img.ndim != 2 or img.dtype != np.int32:
            raise ValueError(f"panorama_mask must be (H, W) int32, got {img.shape} {img.dtype}")
        if encoding == "32SC1":
            raw = np.ascontiguousarray(img, dtype="<i4")
        else:
            if img.size and (img.min() < -1 or img.max() > 65534):
                raise ValueError("mono16 mask needs class ids in [-1, 65534]")
            raw = np.ascontiguousarray(np.where(img < 0, 65535, img), dtype="<u2")
    else:
        raise ValueError(f"unsupported image encoding {encoding!r} for writing")
    h, w = img.shape[:2]
    step = raw.nbytes // h if h else 0
    return _typestore().types[IMAGE_TYPE](
        header=_header(stamp_ns, frame_id),
        height=h,
        width=w,
        encoding=encoding,
        is_bigendian=0,
        step=step,
        data=np.frombuffer(raw.tobytes(), dtype=np.uint8),
    )


def odometry_msg(pose: Pose, stamp_ns: int, world_frame: str, base_frame: str) -> Any:
    """``nav_msgs/Odometry`` pose; yaw as the quaternion ``(0, 0, sin(yaw/2), cos(yaw/2))``."""
    pos = np.asarray(pose.position_m, dtype=np.float64)
    if pos.shape != (3,) or not np.isfinite(pos).all() or not math.isfinite(pose.yaw_rad):
        raise ValueError(f"pose must have a finite (3,) position and yaw, got {pose}")
    t = _typestore().types
    g = "geometry_msgs/msg/"
    half = 0.5 * float(pose.yaw_rad)
    geo_pose = t[g + "Pose"](
        position=t[g + "Point"](x=float(pos[0]), y=float(pos[1]), z=float(pos[2])),
        orientation=t[g + "Quaternion"](x=0.0, y=0.0, z=math.sin(half), w=math.cos(half)),
    )
    zero3 = t[g + "Vector3"](x=0.0, y=0.0, z=0.0)
    return t[ODOM_TYPE](
        header=_header(stamp_ns, world_frame),
        child_frame_id=base_frame,
        pose=t[g + "PoseWithCovariance"](pose=geo_pose, covariance=np.zeros(36)),
        twist=t[g + "TwistWithCovariance"](
            twist=t[g + "Twist"](linear=zero3, angular=zero3), covariance=np.zeros(36)
        ),
    )


def detections_msg(detections: Iterable[Detection], stamp_ns: int, frame_id: str) -> Any:
    """``get_jax_msgs/DetectionArray``; ``instance_id`` None is stored as ``""``."""
    t = _typestore().types
    items = []
    for d in detections:
        p = np.asarray(d.position_world_m, dtype=np.float64)
        items.append(
            t[_DETECTION_TYPE](
                class_name=d.class_name,
                position=t["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=float(p[2])),
                range_m=float(d.range_m),
                instance_id=d.instance_id or "",
                half_width_m=float(d.half_width_m),
            )
        )
    return t[DETECTIONS_TYPE](header=_header(stamp_ns, frame_id), detections=items)


# ----------------------------------------------------------------------------- messages in


def _stamp_ns(msg: Any) -> int:
    return int(msg.header.stamp.sec) * _NS_PER_S + int(msg.header.stamp.nanosec)


def parse_cloud(msg: Any, world_frame: str) -> tuple[np.ndarray, int]:
    """``PointCloud2`` -> ``(points_world (N, 3) float32 finite, nonfinite points dropped)``.

    Raises :class:`MalformedMessage` on wrong fields, steps, sizes or frame.
    """
    if msg.header.frame_id != world_frame:
        raise MalformedMessage(f"cloud frame: {msg.header.frame_id!r} is not {world_frame!r}")
    fields = {f.name: f for f in msg.fields}
    order = ">" if msg.is_bigendian else "<"
    formats, offsets = [], []
    for name in "xyz":
        f = fields.get(name)
        if f is None:
            raise MalformedMessage(f"cloud fields: no {name!r} field (have {sorted(fields)})")
        if f.datatype not in (_FLOAT32, _FLOAT64) or f.count != 1:
            raise MalformedMessage(
                f"cloud fields: {name!r} has datatype {f.datatype} count {f.count}, "
                "want FLOAT32/FLOAT64 count 1"
            )
        size = 4 if f.datatype == _FLOAT32 else 8
        if f.offset + size > msg.point_step:
            raise MalformedMessage(
                f"cloud point_step: field {name!r} at {f.offset}+{size} > {msg.point_step}"
            )
        formats.append(f"{order}f{size}")
        offsets.append(f.offset)
    h, w, step, row = int(msg.height), int(msg.width), int(msg.point_step), int(msg.row_step)
    data = np.asarray(msg.data, dtype=np.uint8)
    if row < w * step or data.size != h * row:
        raise MalformedMessage(
            f"cloud size: {data.size} bytes for height {h} width {w} point_step {step} "
            f"row_step {row}"
        )
    if h * w == 0:
        return np.zeros((0, 3), np.float32), 0
    rows = np.ascontiguousarray(data.reshape(h, row)[:, : w * step])
    dtype = np.dtype(
        {"names": list("xyz"), "formats": formats, "offsets": offsets, "itemsize": step}
    )
    rec = rows.view(dtype).reshape(-1)
    pts = np.stack([rec[n].astype(np.float32) for n in "xyz"], axis=-1)
    finite = np.isfinite(pts).all(axis=1)
    return np.ascontiguousarray(pts[finite]), int(pts.shape[0] - finite.sum())


def _image_pixels(msg: Any, dtype: str, channels: int) -> np.ndarray:
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    item = np.dtype(dtype).itemsize * channels
    data = np.asarray(msg.data, dtype=np.uint8)
    if step < w * item or data.size != h * step:
        raise MalformedMessage(
            f"image size: {data.size} bytes for {h}x{w} {msg.encoding} with step {step}"
        )
    order = ">" if msg.is_bigendian else "<"
    rows = np.ascontiguousarray(data.reshape(h, step)[:, : w * item])
    pix = rows.view(np.dtype(dtype).newbyteorder(order) if item > channels else dtype)
    return pix.reshape(h, w, channels) if channels > 1 else pix.reshape(h, w)


def parse_rgb(msg: Any) -> np.ndarray:
    """``Image`` ``rgb8``/``bgr8`` -> (H, W, 3) uint8 RGB."""
    if msg.encoding == "rgb8":
        return _image_pixels(msg, "u1", 3).copy()
    if msg.encoding == "bgr8":
        return np.ascontiguousarray(_image_pixels(msg, "u1", 3)[..., ::-1])
    raise MalformedMessage(f"image encoding: panorama {msg.encoding!r}, want rgb8 or bgr8")


def parse_mask(msg: Any) -> np.ndarray:
    """``Image`` ``32SC1``/``16SC1`` or ``mono16``/``16UC1`` (65535 = -1) -> (H, W) int32."""
    if msg.encoding == "32SC1":
        return _image_pixels(msg, "i4", 1).astype(np.int32)
    if msg.encoding == "16SC1":
        return _image_pixels(msg, "i2", 1).astype(np.int32)
    if msg.encoding in ("mono16", "16UC1"):
        m = _image_pixels(msg, "u2", 1).astype(np.int32)
        return np.where(m == 65535, -1, m).astype(np.int32)
    raise MalformedMessage(f"image encoding: mask {msg.encoding!r}, want 32SC1 or mono16")


def parse_odometry(msg: Any, world_frame: str) -> Pose:
    """``Odometry`` -> :class:`Pose`; yaw wrapped into (-pi, pi] from the full quaternion."""
    if msg.header.frame_id != world_frame:
        raise MalformedMessage(f"odometry frame: {msg.header.frame_id!r} is not {world_frame!r}")
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    pos = np.array([p.x, p.y, p.z], dtype=np.float64)
    quat = np.array([q.x, q.y, q.z, q.w], dtype=np.float64)
    if not (np.isfinite(pos).all() and np.isfinite(quat).all()):
        raise MalformedMessage("odometry values: non-finite position or orientation")
    norm = float(np.linalg.norm(quat))
    if abs(norm - 1.0) > 1e-3:
        raise MalformedMessage(f"odometry quaternion: norm {norm:.6g} is not 1")
    x, y, z, w = quat / norm
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return Pose(position_m=pos, yaw_rad=yaw)


def parse_detections(msg: Any) -> tuple[Detection, ...]:
    """``DetectionArray`` -> tuple of :class:`Detection` (``""`` instance id -> None)."""
    out = []
    for d in msg.detections:
        pos = np.array([d.position.x, d.position.y, d.position.z], dtype=np.float64)
        out.append(Detection(d.class_name, pos, float(d.range_m), d.instance_id or None,
                             float(d.half_width_m)))  # fmt: skip
    return tuple(out)


# ----------------------------------------------------------------------------- writing


class BagWriter:
    """Streams observations into a new ROS 2 bag; the bag appears only when closed cleanly.

    It is written in a hidden temporary folder beside ``bag_path`` and renamed into place on
    :meth:`close`, so a crash leaves no half-written bag. Use as a context manager; an
    exception inside the block discards the bag. Times must strictly increase.
    """

    def __init__(
        self,
        bag_path: str | os.PathLike[str],
        topics: BagTopics | None = None,
        *,
        storage: Literal["sqlite3", "mcap"] = "sqlite3",
        mask_encoding: Literal["32SC1", "mono16"] = "32SC1",
        write_detections: bool = True,
    ) -> None:
        self.path = Path(bag_path)
        self.topics = topics or BagTopics()
        if storage not in ("sqlite3", "mcap"):
            raise ValueError(f"storage must be 'sqlite3' or 'mcap', got {storage!r}")
        if mask_encoding not in ("32SC1", "mono16"):
            raise ValueError(f"mask_encoding must be '32SC1' or 'mono16', got {mask_encoding!r}")
        if self.path.exists():
            raise BagError(f"{self.path} exists already; not overwriting a bag")
        self.mask_encoding = mask_encoding
        self.write_detections = write_detections
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = Path(tempfile.mkdtemp(prefix=f".{self.path.name}.", dir=self.path.parent))
        plugin = StoragePlugin.SQLITE3 if storage == "sqlite3" else StoragePlugin.MCAP
        self._writer = Writer(self._tmp / self.path.name, version=9, storage_plugin=plugin)
        self._writer.open()
        store = _typestore()
        tp = self.topics
        self._conns = {
            "odom": self._writer.add_connection(tp.odometry, ODOM_TYPE, typestore=store),
            "rgb": self._writer.add_connection(tp.panorama_rgb, IMAGE_TYPE, typestore=store),
            "mask": self._writer.add_connection(tp.panorama_mask, IMAGE_TYPE, typestore=store),
            "points": self._writer.add_connection(tp.points, CLOUD_TYPE, typestore=store),
        }
        if write_detections:
            self._conns["det"] = self._writer.add_connection(
                tp.detections, DETECTIONS_TYPE, typestore=store
            )
        self._last_ns: int | None = None
        self._closed = False

    def write(self, obs: Observation) -> None:
        """Append one observation (all its messages at header stamp = log time = ``time_s``)."""
        if self._closed:
            raise BagError(f"bag writer for {self.path} is closed")
        ns = _time_ns(obs.time_s)
        if self._last_ns is not None and ns <= self._last_ns:
            raise ValueError(
                f"observation time {obs.time_s} s does not increase (last {self._last_ns} ns)"
            )
        rgb, mask = np.asarray(obs.panorama_rgb), np.asarray(obs.panorama_mask)
        if rgb.shape[:2] != mask.shape:
            raise ValueError(f"panorama_mask {mask.shape} does not match rgb {rgb.shape[:2]}")
        tp = self.topics
        msgs = [
            ("odom", ODOM_TYPE, odometry_msg(obs.pose, ns, tp.world_frame, tp.base_frame)),
            ("rgb", IMAGE_TYPE, image_msg(rgb, ns, tp.camera_frame, "rgb8")),
            ("mask", IMAGE_TYPE, image_msg(mask, ns, tp.camera_frame, self.mask_encoding)),
        ]
        if self.write_detections:
            msgs.append(
                ("det", DETECTIONS_TYPE, detections_msg(obs.detections, ns, tp.world_frame))
            )
        msgs.append(("points", CLOUD_TYPE, cloud_msg(obs.points_world, ns, tp.world_frame)))
        raws = [(k, _typestore().serialize_cdr(m, typ)) for k, typ, m in msgs]
        for key, raw in raws:
            self._writer.write(self._conns[key], ns, raw)
        self._last_ns = ns

    def close(self) -> Path:
        """Finish the bag and move it to ``bag_path``; returns that path."""
        if self._closed:
            return self.path
        self._closed = True
        try:
            self._writer.close()
            os.rename(self._tmp / self.path.name, self.path)
            _fsync_dir(self.path.parent)
        finally:
            shutil.rmtree(self._tmp, ignore_errors=True)
        return self.path

    def abort(self) -> None:
        """Discard the bag being written."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.abort()
        finally:
            shutil.rmtree(self._tmp, ignore_errors=True)

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def write_observations(
    bag_path: str | os.PathLike[str],
    observations: Iterable[Observation],
    topics: BagTopics | None = None,
    *,
    storage: Literal["sqlite3", "mcap"] = "sqlite3",
    mask_encoding: Literal["32SC1", "mono16"] = "32SC1",
) -> Path:
    """Write ``observations`` (times strictly increasing) as a new ROS 2 bag at ``bag_path``."""
    with BagWriter(bag_path, topics, storage=storage, mask_encoding=mask_encoding) as w:
        for obs in observations:
            w.write(obs)
    return w.path


# ----------------------------------------------------------------------------- reading


class _History:
    """Accepted messages of one auxiliary topic, stamps strictly increasing."""

    def __init__(self, maxlen: int) -> None:
        self.stamps: collections.deque[int] = collections.deque(maxlen=maxlen)
        self.values: collections.deque[Any] = collections.deque(maxlen=maxlen)

    def add(self, stamp_ns: int, value: Any) -> None:
        self.stamps.append(stamp_ns)
        self.values.append(value)

    def latest(self, t_ns: int, tol_ns: int) -> Any | None:
        i = bisect.bisect_right(self.stamps, t_ns) - 1
        if i < 0 or self.stamps[i] < t_ns - tol_ns:
            return None
        return self.values[i]


def iter_observations(
    bag_path: str | os.PathLike[str],
    topics: BagTopics | None = None,
    *,
    sync_tolerance_s: float = 0.1,
    report: BagReadReport | None = None,
) -> Iterator[Observation]:
    """Yield the bag's observations in time order (see the module docstring for the rules).

    ``report``, when given, is filled while iterating (skips, counts, missing topics).
    Raises :class:`BagError` (on the first ``next``) only when the bag cannot be opened.
    """
    tp = topics or BagTopics()
    rep = report if report is not None else BagReadReport()
    tol_ns = round(sync_tolerance_s * _NS_PER_S)
    if tol_ns < 0:
        raise ValueError(f"sync_tolerance_s must be >= 0, got {sync_tolerance_s}")
    path = Path(bag_path)
    if not path.exists():
        raise BagError(f"bag {path} does not exist")
    try:
        reader = Reader(path)
        reader.open()
    except Exception as e:  # rosbags raises several types for unusable bags
        raise BagError(f"cannot open bag {path}: {e}") from e
    try:
        yield from _read(reader, tp, tol_ns, rep)
    finally:
        reader.close()


def _read(reader: Reader, tp: BagTopics, tol_ns: int, rep: BagReadReport) -> Iterator[Observation]:
    wanted = {
        tp.odometry: ("odom", ODOM_TYPE, True),
        tp.panorama_rgb: ("rgb", IMAGE_TYPE, True),
        tp.panorama_mask: ("mask", IMAGE_TYPE, True),
        tp.detections: ("det", DETECTIONS_TYPE, False),
        tp.points: ("points", CLOUD_TYPE, True),
    }
    conns, kind_of = [], {}
    for topic, (kind, msgtype, required) in wanted.items():
        cs = [c for c in reader.connections if c.topic == topic and c.msgtype == msgtype]
        if cs:
            conns.extend(cs)
            kind_of.update({c.id: (kind, msgtype) for c in cs})
        elif required:
            rep.missing_topics.append(topic)
    if rep.missing_topics:
        return
    store = _typestore()
    hist = {k: _History(n) for k, n in _HISTORY.items()}
    last_ns: dict[str, int] = {}

    def accept(topic: str, kind: str, msgtype: str, log_ns: int, raw: bytes) -> Any:
        rep.messages_read[topic] = rep.messages_read.get(topic, 0) + 1
        try:
            msg = store.deserialize_cdr(raw, msgtype)
            stamp = _stamp_ns(msg)
        except Exception as e:  # malformed CDR: any decoder error
            rep.skipped.append(SkippedMessage(topic, log_ns, f"undecodable: {e}"))
            return None
        prev = last_ns.get(topic)
        if prev is not None and stamp <= prev:
            why = "duplicate stamp" if stamp == prev else "time went backwards"
            rep.skipped.append(SkippedMessage(topic, stamp, f"{why}: {stamp} after {prev} ns"))
            return None
        try:
            if kind == "points":
                value = parse_cloud(msg, tp.world_frame)
            elif kind == "odom":
                value = parse_odometry(msg, tp.world_frame)
            elif kind == "rgb":
                value = parse_rgb(msg)
            elif kind == "mask":
                value = parse_mask(msg)
            else:
                value = parse_detections(msg)
        except MalformedMessage as e:
            rep.skipped.append(SkippedMessage(topic, stamp, str(e)))
            return None
        last_ns[topic] = stamp
        return stamp, value

    def pair(stamp: int, points: np.ndarray) -> Observation | None:
        pose = hist["odom"].latest(stamp, tol_ns)
        rgb = hist["rgb"].latest(stamp, tol_ns)
        mask = hist["mask"].latest(stamp, tol_ns)
        for name, v in (("odometry", pose), ("panorama", rgb), ("mask", mask)):
            if v is None:
                rep.skipped.append(SkippedMessage(tp.points, stamp, f"no {name} in sync window"))
                return None
        if rgb.shape[:2] != mask.shape:
            reason = f"mask size: {mask.shape} does not match panorama {rgb.shape[:2]}"
            rep.skipped.append(SkippedMessage(tp.points, stamp, reason))
            return None
        dets = hist["det"].latest(stamp, tol_ns)
        return Observation(
            time_s=stamp / _NS_PER_S,
            pose=pose,
            points_world=points,
            panorama_rgb=rgb,
            panorama_mask=mask,
            detections=dets if dets is not None else (),
        )

    def flush(group: list[tuple[Any, int, bytes]]) -> Iterator[Observation]:
        clouds = []
        for conn, log_ns, raw in group:
            kind, msgtype = kind_of[conn.id]
            got = accept(conn.topic, kind, msgtype, log_ns, raw)
            if got is None:
                continue
            if kind == "points":
                clouds.append(got)
            else:
                hist[kind].add(*got)
        for stamp, (points, dropped) in clouds:
            rep.nonfinite_points_dropped += dropped
            obs = pair(stamp, points)
            if obs is not None:
                rep.observations += 1
                yield obs

    group: list[tuple[Any, int, bytes]] = []
    for conn, log_ns, raw in reader.messages(connections=conns):
        if group and log_ns != group[0][1]:
            yield from flush(group)
            group = []
        group.append((conn, log_ns, raw))
    if group:
        yield from flush(group)


def read_observations(
    bag_path: str | os.PathLike[str],
    topics: BagTopics | None = None,
    *,
    sync_tolerance_s: float = 0.1,
) -> tuple[list[Observation], BagReadReport]:
    """All observations of a bag, and the report of what was skipped."""
    report = BagReadReport()
    obs = list(
        iter_observations(bag_path, topics, sync_tolerance_s=sync_tolerance_s, report=report)
    )
    return obs, report
