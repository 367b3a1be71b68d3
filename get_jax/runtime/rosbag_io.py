"""ROS 2 bag I/O for observations (``rosbags``: pure Python, no ROS install needed).

**What a bag holds.** One :class:`~get_jax.types.Observation` is stored as these messages, all
with the same header stamp and log time (``time_s`` in integer nanoseconds), written in this
order (topic names and frame ids are :class:`BagTopics` fields):

- ``/get/odom``, ``nav_msgs/msg/Odometry``: the base pose in the world frame ``map`` (a
  localised pose), ``child_frame_id`` ``base_link``, yaw as the quaternion
  ``(0, 0, sin(yaw/2), cos(yaw/2))``; twist and covariances zero;
- ``/tf``, ``tf2_msgs/msg/TFMessage``: the REP 105 chain ``map -> odom`` (identity, or the
  writer's ``T_map_odom``) and ``odom -> base_link`` (the pose, composed with it);
- ``/clock``, ``rosgraph_msgs/msg/Clock``: the stamp;
- ``/get/panorama/rgb``, ``sensor_msgs/msg/Image``: the ``rgb8`` equirectangular panorama,
  ``frame_id`` the camera frame (``panorama``);
- ``/get/panorama/mask``, ``sensor_msgs/msg/Image``: class ids, ``32SC1`` (or ``mono16``,
  where -1 is stored as 65535), same frame;
- ``/get/detections``, ``vision_msgs/msg/Detection3DArray`` (vision_msgs 4.1, the Humble
  release; its types are registered with the rosbags typestore and their definitions stored in
  the bag): one ``Detection3D`` per detection, in ``map``: ``results[0].hypothesis.class_id`` the
  class, ``score`` 1.0, ``results[0].pose.pose.position`` and ``bbox.center.position`` the
  position, ``bbox.size`` ``(2 * half_width_m, 2 * half_width_m, 0)`` (0 = unknown), ``id`` the
  instance id (``""`` = not identified). ``Detection3D`` has no range field: the reader sets
  ``range_m`` to the distance from the paired odometry position to the detection;
- ``/get/points``, ``sensor_msgs/msg/PointCloud2``: x, y, z float32, world frame ``map``.

Once, before the first observation: ``/tf_static`` (``tf2_msgs/msg/TFMessage``, QoS
transient-local depth 1, as ``tf2_ros`` latches it) with ``base_link -> <sensor>`` for each
frame of the writer's ``T_base_sensors`` (the configured extrinsics, e.g. the LiDAR frame
``lidar`` and the camera frame ``panorama``). ``/tf`` is reliable depth 100 and ``/clock`` best
effort depth 1, as ROS publishes them. ``T_world_camera`` is not stored (read back as None).

Storage is ``sqlite3`` (``.db3``, the Humble default) or ``mcap``, rosbag2 format version 9.
**Compression** (:class:`BagWriter` ``compression``, off by default, always zstd, the one
format rosbags writes): ``"message"`` (each message) or ``"file"`` (the whole storage file,
``.db3.zstd`` / ``.mcap.zstd``) for both storages, ``"storage"`` (MCAP chunk compression) for
mcap only. A compressed bag reads back to the same observations bit for bit.

**Sync rule (reading).** Messages are processed in log-time order (ties in storage order);
messages that share a log time are processed auxiliary-first, cloud last, so ties never depend
on storage order. Each accepted point cloud with header stamp ``t`` becomes one observation,
paired with the *latest* accepted odometry, RGB panorama and mask whose header stamps lie in
``[t - tolerance, t]`` (default tolerance 0.1 s), looked up among the messages already read
(the last 256 odometry and 16 images per topic are kept). Detections pair by the same rule and
are optional: none in the window gives ``detections=()``. A cloud with no odometry, panorama or
mask in its window is skipped with the reason recorded. One auxiliary message may serve several
clouds. ``/tf``, ``/tf_static`` and ``/clock`` are not read.

**Bad messages (reading) never raise**; each is recorded in the :class:`BagReadReport`:

- undecodable CDR, wrong point fields (missing x/y/z, not FLOAT32/FLOAT64, count != 1, field
  past ``point_step``), inconsistent ``row_step``/``point_step``/data length, cloud, odometry
  or detections not in the world frame, a detection without a class hypothesis, image encoding
  not ``rgb8``/``bgr8`` (panorama) or ``32SC1``/``16SC1``/``mono16``/``16UC1`` (mask), image
  data length != ``height * step``, odometry with a non-finite position or non-unit quaternion:
  the message is skipped with a reason (any other error while parsing one message is skipped
  as ``invalid``);
- NaN/Inf points: dropped from the cloud and counted (``nonfinite_points_dropped``);
- time going backwards: a message whose header stamp is earlier than the last accepted one on
  the same topic is skipped ("time went backwards"); an equal stamp is skipped as a duplicate;
- a mask whose size differs from its paired panorama: the cloud is skipped;
- a configured topic absent from the bag, or carrying another message type or another
  definition of it (RIHS01 type hash, where the bag records one): nothing is yielded and the
  topic is listed in ``missing_topics`` (the detections topic is optional: it is then only
  named in ``notes``);
- an empty bag yields nothing.

**Damaged bags.** The reader indexes every storage file itself (sqlite3 through the standard
library, read-only; MCAP record by record) so that a damaged file gives what it still holds:

- a bag that cannot be opened at all (not there, not a bag, an unreadable first storage file:
  bad sqlite header or schema, bad MCAP magic or header) raises :class:`BagError` naming the
  file and what is wrong;
- a truncated or corrupt file (a truncated ``.db3`` or ``.mcap``, a torn zstd file, a broken
  sqlite page, an MCAP record whose length runs past the end) is read up to the damage: the
  messages before it are replayed and :attr:`BagReadReport.stopped` (a :class:`BagDamage`)
  says in which file, where (byte offset, or sqlite row) and why reading stopped. For a
  truncated MCAP file the complete message records of a partly written chunk are recovered too;
- damage that the reader can step over is listed in ``damage`` (or ``skipped``) and reading
  goes on: an MCAP chunk whose checksum or decompression fails (its messages are lost), an
  sqlite row whose data pages are broken in a file of full length (``skipped`` as
  ``unreadable``; in a truncated file the rest lies past the end too, and reading stops there),
  a message that fails to decompress;
- a bag folder without ``metadata.yaml`` (a killed recorder leaves one) or with an unreadable
  one: its storage files are read in name order, said in ``notes``.

Neither format checksums the message bytes: sqlite has no checksums, and rosbags writes MCAP
chunks without one. A flipped byte inside a message's payload is found only when it breaks the
message (it then shows as undecodable or malformed); inside image or point data it is not found.
"""

from __future__ import annotations

import bisect
import collections
import dataclasses
import functools
import logging
import math
import os
import re
import shutil
import sqlite3
import struct
import sys
import tempfile
import urllib.parse
import zlib
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any, Literal

import numpy as np
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from get_jax.io import _fsync_dir
from get_jax.types import Detection, Observation, Pose

if sys.version_info >= (3, 14):  # the zstd module rosbags itself uses
    from compression import zstd
else:  # pragma: no cover
    from backports import zstd

__all__ = [
    "BagDamage",
    "BagError",
    "BagReadReport",
    "BagTopics",
    "BagWriter",
    "MalformedMessage",
    "RejectedObservation",
    "SkippedMessage",
    "clock_msg",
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
    "tf_msg",
    "write_observations",
]

CLOUD_TYPE = "sensor_msgs/msg/PointCloud2"
IMAGE_TYPE = "sensor_msgs/msg/Image"
ODOM_TYPE = "nav_msgs/msg/Odometry"
DETECTIONS_TYPE = "vision_msgs/msg/Detection3DArray"
TF_TYPE = "tf2_msgs/msg/TFMessage"
CLOCK_TYPE = "rosgraph_msgs/msg/Clock"

# vision_msgs 4.1.1 (ros-perception/vision_msgs, branch ros2: the Humble release), the fields
# of each .msg file (the comments left out; they are not part of the type).
_VISION_MSGS = {
    "vision_msgs/msg/ObjectHypothesis": "string class_id\nfloat64 score\n",
    "vision_msgs/msg/ObjectHypothesisWithPose": (
        "vision_msgs/ObjectHypothesis hypothesis\ngeometry_msgs/PoseWithCovariance pose\n"
    ),
    "vision_msgs/msg/BoundingBox3D": "geometry_msgs/Pose center\ngeometry_msgs/Vector3 size\n",
    "vision_msgs/msg/Detection3D": (
        "std_msgs/Header header\nvision_msgs/ObjectHypothesisWithPose[] results\n"
        "vision_msgs/BoundingBox3D bbox\nstring id\n"
    ),
    "vision_msgs/msg/Detection3DArray": (
        "std_msgs/Header header\nvision_msgs/Detection3D[] detections\n"
    ),
}

_FLOAT32 = 7  # sensor_msgs/PointField.FLOAT32
_FLOAT64 = 8  # sensor_msgs/PointField.FLOAT64
_NS_PER_S = 1_000_000_000
# Accepted auxiliary messages kept per topic for pairing: enough for odometry at 200 Hz and
# images at 10 Hz to cover a cloud logged up to ~1 s after its stamp, without holding many
# panoramas in memory.
_HISTORY = {"odom": 256, "rgb": 16, "mask": 16, "det": 64}
_ZSTD_MAGIC = b"\x28\xb5\x2f\xfd"  # a CDR message starts with 00 0x: never this
_log = logging.getLogger(__name__)


def _qos(depth: int, reliable: bool, transient_local: bool) -> Qos:
    zero = QosTime(0, 0)  # rmw's "unspecified": the default (infinite)
    return Qos(
        history=QosHistory.KEEP_LAST,
        depth=depth,
        reliability=QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
        durability=QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE,
        deadline=zero,
        lifespan=zero,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=zero,
        avoid_ros_namespace_conventions=False,
    )


# Offered QoS recorded per topic: tf2_ros's StaticBroadcasterQoS / DynamicBroadcasterQoS,
# rclcpp's ClockQoS, and the default publisher profile (reliable, depth 10) for the sensors.
_QOS_TF_STATIC = _qos(1, reliable=True, transient_local=True)
_QOS_TF = _qos(100, reliable=True, transient_local=False)
_QOS_CLOCK = _qos(1, reliable=False, transient_local=False)
_QOS_SENSOR = _qos(10, reliable=True, transient_local=False)


class BagError(RuntimeError):
    """The bag itself is unusable (absent, not a bag, cannot be opened or written)."""


class MalformedMessage(ValueError):
    """One message cannot be turned into observation data; the text says why."""


@dataclasses.dataclass(frozen=True)
class BagTopics:
    """Topic names and frame ids (YAML keys equal these field names)."""

    points: str = "/get/points"  # sensor_msgs/PointCloud2, world-frame points
    panorama_rgb: str = "/get/panorama/rgb"  # sensor_msgs/Image rgb8
    panorama_mask: str = "/get/panorama/mask"  # sensor_msgs/Image 32SC1 class ids
    odometry: str = "/get/odom"  # nav_msgs/Odometry base pose in the world frame
    detections: str = "/get/detections"  # vision_msgs/Detection3DArray (optional on read)
    tf: str = "/tf"  # tf2_msgs/TFMessage: world -> odom -> base (written, not read)
    tf_static: str = "/tf_static"  # tf2_msgs/TFMessage: base -> sensors (written, not read)
    clock: str = "/clock"  # rosgraph_msgs/Clock (written, not read)
    world_frame: str = "map"  # frame_id of the clouds, the odometry and the detections
    odom_frame: str = "odom"  # REP 105 odometry frame (on /tf)
    base_frame: str = "base_link"  # child_frame_id of the odometry
    lidar_frame: str = "lidar"  # the LiDAR's frame (on /tf_static)
    camera_frame: str = "panorama"  # frame_id of the panorama images (on /tf_static)


@dataclasses.dataclass(frozen=True)
class SkippedMessage:
    """One message that did not contribute to an observation."""

    topic: str
    stamp_ns: int  # header stamp when decodable, else the bag's log time
    reason: str


@dataclasses.dataclass(frozen=True)
class RejectedObservation:
    """An observation the runtime refused during replay (``SearchRuntime.step``)."""

    stamp_ns: int  # the cloud's header stamp
    reason: str  # the runtime's ``status()["last_reject"]``


@dataclasses.dataclass(frozen=True)
class BagDamage:
    """Where and why reading a damaged bag stopped before its end."""

    file: str  # the storage file
    where: str  # e.g. "byte 1834563 of 1851011", "message row 199"
    reason: str  # what is wrong there
    messages_before: int  # messages of the read topics taken from this file before the damage

    def __str__(self) -> str:
        return f"{self.file}: stopped at {self.where}: {self.reason}"


@dataclasses.dataclass
class BagReadReport:
    """What reading a bag did: counts, every skipped message with its reason, and damage."""

    observations: int = 0  # observations yielded
    messages_read: dict[str, int] = dataclasses.field(default_factory=dict)  # per topic
    skipped: list[SkippedMessage] = dataclasses.field(default_factory=list)
    nonfinite_points_dropped: int = 0  # NaN/Inf points removed from the clouds
    missing_topics: list[str] = dataclasses.field(default_factory=list)  # required, absent
    stopped: BagDamage | None = None  # reading ended at damage before the end of the bag
    damage: list[str] = dataclasses.field(default_factory=list)  # damage read past
    notes: list[str] = dataclasses.field(default_factory=list)  # how the bag was read
    rejected: list[RejectedObservation] = dataclasses.field(default_factory=list)  # by replay

    @property
    def complete(self) -> bool:
        """True when the whole bag was read without damage."""
        return self.stopped is None and not self.damage

    def reasons(self) -> collections.Counter[str]:
        """Skip reasons without their numbers, counted (for logs and tests)."""
        return collections.Counter(s.reason.split(":")[0] for s in self.skipped)


@functools.lru_cache(maxsize=1)
def _typestore() -> Any:
    store = get_typestore(Stores.ROS2_HUMBLE)
    types = {}
    for name, text in _VISION_MSGS.items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


# ----------------------------------------------------------------------------- messages out


def _time_ns(time_s: float) -> int:
    if not math.isfinite(time_s):
        raise ValueError(f"observation time_s must be finite, got {time_s}")
    return round(time_s * _NS_PER_S)


def _stamp(stamp_ns: int) -> Any:
    sec, nanosec = divmod(stamp_ns, _NS_PER_S)
    return _typestore().types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)


def _header(stamp_ns: int, frame_id: str) -> Any:
    return _typestore().types["std_msgs/msg/Header"](stamp=_stamp(stamp_ns), frame_id=frame_id)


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


def _yaw_quaternion(yaw_rad: float) -> tuple[float, float, float, float]:
    half = 0.5 * float(yaw_rad)
    return 0.0, 0.0, math.sin(half), math.cos(half)


def _check_pose(pose: Pose) -> np.ndarray:
    pos = np.asarray(pose.position_m, dtype=np.float64)
    if pos.shape != (3,) or not np.isfinite(pos).all() or not math.isfinite(pose.yaw_rad):
        raise ValueError(f"pose must have a finite (3,) position and yaw, got {pose}")
    return pos


def odometry_msg(pose: Pose, stamp_ns: int, world_frame: str, base_frame: str) -> Any:
    """``nav_msgs/Odometry`` pose; yaw as the quaternion ``(0, 0, sin(yaw/2), cos(yaw/2))``."""
    pos = _check_pose(pose)
    t = _typestore().types
    g = "geometry_msgs/msg/"
    qx, qy, qz, qw = _yaw_quaternion(pose.yaw_rad)
    geo_pose = t[g + "Pose"](
        position=t[g + "Point"](x=float(pos[0]), y=float(pos[1]), z=float(pos[2])),
        orientation=t[g + "Quaternion"](x=qx, y=qy, z=qz, w=qw),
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


def _rigid(T: Any, name: str) -> np.ndarray:
    """``T`` as a finite (4, 4) float64 rigid transform, or ValueError naming ``name``."""
    M = np.asarray(T, dtype=np.float64)
    if M.shape != (4, 4) or not np.isfinite(M).all():
        raise ValueError(f"{name} must be a finite (4, 4) transform, got shape {M.shape}")
    R = M[:3, :3]
    if (
        not np.allclose(M[3], [0.0, 0.0, 0.0, 1.0])
        or not np.allclose(R @ R.T, np.eye(3), atol=1e-6)
        or np.linalg.det(R) < 0
    ):
        raise ValueError(f"{name} is not a rigid transform (rotation and translation)")
    return M


def _quaternion(R: np.ndarray) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation matrix (Shepperd's method: the largest diagonal term)."""
    m = R
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(1.0 + tr)
        w, x, y, z = (
            0.25 * s,
            (m[2, 1] - m[1, 2]) / s,
            (m[0, 2] - m[2, 0]) / s,
            (m[1, 0] - m[0, 1]) / s,
        )
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        w, x, y, z = (
            (m[2, 1] - m[1, 2]) / s,
            0.25 * s,
            (m[0, 1] + m[1, 0]) / s,
            (m[0, 2] + m[2, 0]) / s,
        )
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        w, x, y, z = (
            (m[0, 2] - m[2, 0]) / s,
            (m[0, 1] + m[1, 0]) / s,
            0.25 * s,
            (m[1, 2] + m[2, 1]) / s,
        )
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        w, x, y, z = (
            (m[1, 0] - m[0, 1]) / s,
            (m[0, 2] + m[2, 0]) / s,
            (m[1, 2] + m[2, 1]) / s,
            0.25 * s,
        )
    return float(x), float(y), float(z), float(w)  # fmt: skip


def _transform_stamped(
    T: np.ndarray, stamp_ns: int, parent: str, child: str, quat: tuple | None = None
) -> Any:
    t = _typestore().types
    g = "geometry_msgs/msg/"
    qx, qy, qz, qw = _quaternion(T[:3, :3]) if quat is None else quat
    return t[g + "TransformStamped"](
        header=_header(stamp_ns, parent),
        child_frame_id=child,
        transform=t[g + "Transform"](
            translation=t[g + "Vector3"](x=float(T[0, 3]), y=float(T[1, 3]), z=float(T[2, 3])),
            rotation=t[g + "Quaternion"](x=qx, y=qy, z=qz, w=qw),
        ),
    )


def tf_msg(transforms: Iterable[tuple[str, str, Any]], stamp_ns: int) -> Any:
    """``tf2_msgs/TFMessage`` of ``(parent, child, T_parent_child (4, 4))`` transforms."""
    items = [
        _transform_stamped(_rigid(T, f"T_{parent}_{child}"), stamp_ns, parent, child)
        for parent, child, T in transforms
    ]
    return _typestore().types[TF_TYPE](transforms=items)


def clock_msg(stamp_ns: int) -> Any:
    """``rosgraph_msgs/Clock`` at ``stamp_ns``."""
    return _typestore().types[CLOCK_TYPE](clock=_stamp(stamp_ns))


def _pose_matrix(pose: Pose) -> np.ndarray:
    """(4, 4) float64 ``T_world_base``, its rotation from the same quaternion as the odometry."""
    pos = _check_pose(pose)
    x, y, z, w = _yaw_quaternion(pose.yaw_rad)
    T = np.eye(4)
    T[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    T[:3, 3] = pos
    return T


def _half_width(size_x: float, size_y: float) -> float:
    """``Detection.half_width_m`` from a box's horizontal size (half the larger side)."""
    return 0.5 * max(float(size_x), float(size_y))


def detections_msg(detections: Iterable[Detection], stamp_ns: int, frame_id: str) -> Any:
    """``vision_msgs/Detection3DArray`` (module docstring); ``instance_id`` None is ``""``,
    ``range_m`` is not stored."""
    t = _typestore().types
    g = "geometry_msgs/msg/"
    v = "vision_msgs/msg/"
    items = []
    for d in detections:
        p = np.asarray(d.position_world_m, dtype=np.float64).reshape(3)
        point = t[g + "Point"](x=float(p[0]), y=float(p[1]), z=float(p[2]))
        identity = t[g + "Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)
        hypothesis = t[v + "ObjectHypothesisWithPose"](
            hypothesis=t[v + "ObjectHypothesis"](class_id=str(d.class_name), score=1.0),
            pose=t[g + "PoseWithCovariance"](
                pose=t[g + "Pose"](position=point, orientation=identity), covariance=np.zeros(36)
            ),
        )
        side = 2.0 * float(d.half_width_m)
        items.append(
            t[v + "Detection3D"](
                header=_header(stamp_ns, frame_id),
                results=[hypothesis],
                bbox=t[v + "BoundingBox3D"](
                    center=t[g + "Pose"](position=point, orientation=identity),
                    size=t[g + "Vector3"](x=side, y=side, z=0.0),
                ),
                id=d.instance_id or "",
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


@dataclasses.dataclass(frozen=True)
class _Det:
    """A detection before pairing (its range needs the pose)."""

    class_name: str
    position_world_m: np.ndarray  # (3,) float64
    instance_id: str | None
    half_width_m: float

    def with_range(self, from_position_m: np.ndarray) -> Detection:
        p = self.position_world_m
        rng = float(np.linalg.norm(p - np.asarray(from_position_m, np.float64)))
        return Detection(self.class_name, p.copy(), rng, self.instance_id, self.half_width_m)


def _parse_detections(msg: Any, world_frame: str) -> tuple[_Det, ...]:
    if msg.header.frame_id != world_frame:
        raise MalformedMessage(f"detections frame: {msg.header.frame_id!r} is not {world_frame!r}")
    out = []
    for k, d in enumerate(msg.detections):
        if d.header.frame_id not in ("", world_frame):
            raise MalformedMessage(
                f"detections frame: detection {k} in {d.header.frame_id!r}, not {world_frame!r}"
            )
        if not d.results:
            raise MalformedMessage(f"detections results: detection {k} has no class hypothesis")
        scores = np.array([r.hypothesis.score for r in d.results], np.float64)
        best = d.results[int(np.argmax(np.nan_to_num(scores, nan=-np.inf)))]
        c, s = d.bbox.center.position, d.bbox.size
        pos = np.array([c.x, c.y, c.z], dtype=np.float64)
        out.append(_Det(str(best.hypothesis.class_id), pos, d.id or None, _half_width(s.x, s.y)))
    return tuple(out)


def parse_detections(
    msg: Any, world_frame: str, from_position_m: np.ndarray
) -> tuple[Detection, ...]:
    """``Detection3DArray`` -> tuple of :class:`Detection`: the class of the best-scoring
    hypothesis, the box centre as the position, half the larger horizontal box side as
    ``half_width_m``, ``id`` ``""`` -> None, and ``range_m`` the distance from
    ``from_position_m`` (3,) (the robot's position). Raises :class:`MalformedMessage` for a
    frame other than ``world_frame`` or a detection without a hypothesis."""
    return tuple(d.with_range(from_position_m) for d in _parse_detections(msg, world_frame))


# ----------------------------------------------------------------------------- writing

Compression = Literal["none", "message", "file", "storage"]
_COMPRESSION = {
    "message": CompressionMode.MESSAGE,
    "file": CompressionMode.FILE,
    "storage": CompressionMode.STORAGE,
}


class BagWriter:
    """Streams observations into a new ROS 2 bag; the bag appears only when closed cleanly.

    It is written in a hidden temporary folder beside ``bag_path`` (``.<name>.<random>``) and
    renamed into place on :meth:`close`, so a crash leaves no half-written bag at ``bag_path``
    (the partial recording stays in that folder; :func:`read_observations` reads it up to where
    it ends). Use as a context manager; an exception inside the block discards the bag. Times
    must strictly increase.

    Args:
      bag_path: the bag folder to create (must not exist).
      topics: topic names and frame ids.
      storage: ``"sqlite3"`` or ``"mcap"``.
      mask_encoding: ``"32SC1"`` or ``"mono16"``.
      write_detections: write the detections topic.
      compression: ``"none"`` (default), ``"message"``, ``"file"``, or ``"storage"`` (mcap only);
        zstd (module docstring).
      T_base_sensors: ``{sensor frame: (4, 4) T_base_sensor}``, the extrinsics written once on
        ``/tf_static`` as ``base_frame -> sensor frame``; None: no ``/tf_static``.
      T_map_odom: (4, 4) ``world_frame -> odom_frame`` on ``/tf``; None: identity.
    """

    def __init__(
        self,
        bag_path: str | os.PathLike[str],
        topics: BagTopics | None = None,
        *,
        storage: Literal["sqlite3", "mcap"] = "sqlite3",
        mask_encoding: Literal["32SC1", "mono16"] = "32SC1",
        write_detections: bool = True,
        compression: Compression = "none",
        T_base_sensors: Mapping[str, Any] | None = None,
        T_map_odom: Any = None,
    ) -> None:
        self.path = Path(bag_path)
        self.topics = tp = topics or BagTopics()
        if storage not in ("sqlite3", "mcap"):
            raise ValueError(f"storage must be 'sqlite3' or 'mcap', got {storage!r}")
        if mask_encoding not in ("32SC1", "mono16"):
            raise ValueError(f"mask_encoding must be '32SC1' or 'mono16', got {mask_encoding!r}")
        if compression not in ("none", *_COMPRESSION):
            raise ValueError(
                f"compression must be 'none', 'message', 'file' or 'storage', got {compression!r}"
            )
        if compression == "storage" and storage != "mcap":
            raise ValueError("compression 'storage' (chunk compression) needs storage 'mcap'")
        self.static = [
            (tp.base_frame, str(frame), _rigid(T, f"T_base_sensors[{frame!r}]"))
            for frame, T in (T_base_sensors or {}).items()
        ]
        self.T_map_odom = np.eye(4) if T_map_odom is None else _rigid(T_map_odom, "T_map_odom")
        self._T_odom_map = np.linalg.inv(self.T_map_odom)
        self._odom_is_map = bool(np.array_equal(self.T_map_odom, np.eye(4)))
        if self.path.exists():
            raise BagError(f"{self.path} exists already; not overwriting a bag")
        self.storage, self.compression = storage, compression
        self.mask_encoding = mask_encoding
        self.write_detections = write_detections
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = Path(tempfile.mkdtemp(prefix=f".{self.path.name}.", dir=self.path.parent))
        plugin = StoragePlugin.SQLITE3 if storage == "sqlite3" else StoragePlugin.MCAP
        try:
            self._writer = Writer(self._tmp / self.path.name, version=9, storage_plugin=plugin)
            if compression != "none":
                self._writer.set_compression(_COMPRESSION[compression], CompressionFormat.ZSTD)
            self._writer.open()
            store = _typestore()
            specs = [
                ("odom", tp.odometry, ODOM_TYPE, _QOS_SENSOR),
                ("tf", tp.tf, TF_TYPE, _QOS_TF),
                ("clock", tp.clock, CLOCK_TYPE, _QOS_CLOCK),
                ("rgb", tp.panorama_rgb, IMAGE_TYPE, _QOS_SENSOR),
                ("mask", tp.panorama_mask, IMAGE_TYPE, _QOS_SENSOR),
                ("points", tp.points, CLOUD_TYPE, _QOS_SENSOR),
            ]
            if write_detections:
                specs.append(("det", tp.detections, DETECTIONS_TYPE, _QOS_SENSOR))
            if self.static:
                specs.append(("tf_static", tp.tf_static, TF_TYPE, _QOS_TF_STATIC))
            self._conns = {
                key: self._writer.add_connection(
                    topic, msgtype, typestore=store, offered_qos_profiles=[qos]
                )
                for key, topic, msgtype, qos in specs
            }
        except Exception as e:
            shutil.rmtree(self._tmp, ignore_errors=True)
            raise BagError(f"cannot create bag {self.path}: {e}") from e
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
        T_odom_base = self._T_odom_map @ _pose_matrix(obs.pose)
        # with map -> odom the identity, odom -> base_link is the odometry's pose exactly
        quat = _yaw_quaternion(obs.pose.yaw_rad) if self._odom_is_map else None
        tf = _typestore().types[TF_TYPE](
            transforms=[
                _transform_stamped(self.T_map_odom, ns, tp.world_frame, tp.odom_frame),
                _transform_stamped(T_odom_base, ns, tp.odom_frame, tp.base_frame, quat),
            ]
        )
        msgs = []
        if self._last_ns is None and self.static:
            msgs.append(("tf_static", TF_TYPE, tf_msg(self.static, ns)))
        msgs += [
            ("odom", ODOM_TYPE, odometry_msg(obs.pose, ns, tp.world_frame, tp.base_frame)),
            ("tf", TF_TYPE, tf),
            ("clock", CLOCK_TYPE, clock_msg(ns)),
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
    **writer_options: Any,
) -> Path:
    """Write ``observations`` (times strictly increasing) as a new ROS 2 bag at ``bag_path``;
    ``writer_options`` are :class:`BagWriter`'s (``storage``, ``compression``, ...)."""
    with BagWriter(bag_path, topics, **writer_options) as w:
        for obs in observations:
            w.write(obs)
    return w.path


# ----------------------------------------------------------------------------- storage


@dataclasses.dataclass(frozen=True)
class _Conn:
    """A topic of the bag (one per topic and message type, across its files)."""

    topic: str
    msgtype: str
    digest: str  # RIHS01 type hash recorded by the bag, "" if none


class _Stop(Exception):
    """Damage that ends reading a file: where and why."""

    def __init__(self, where: str, reason: str) -> None:
        super().__init__(where, reason)
        self.where, self.reason = where, reason


class _Index:
    """What indexing a storage file found: its topics and message locations, in file order."""

    def __init__(self) -> None:
        self.topics: dict[int, tuple[str, str, str]] = {}  # id -> (topic, msgtype, digest)
        self.entries: list[tuple[int, int, int, Any]] = []  # (log ns, order, topic id, locator)
        self.stop: _Stop | None = None
        self.damage: list[str] = []
        self.notes: list[str] = []


def _sqlite_truncation(path: Path) -> str:
    """ "truncated: ..." when the file is shorter than its header says, else ""."""
    try:
        with path.open("rb") as f:
            head = f.read(100)
            size = os.fstat(f.fileno()).st_size
    except OSError:
        return ""
    if len(head) < 100 or not head.startswith(b"SQLite format 3\0"):
        return ""
    (page,) = struct.unpack(">H", head[16:18])
    page = 65536 if page == 1 else page
    counter, pages, valid_for = (struct.unpack(">I", head[k : k + 4])[0] for k in (24, 28, 92))
    want = page * pages
    if counter != valid_for or size >= want:
        return ""
    return f"truncated: the file has {size} of its {want} bytes"


class _SqliteFile:
    """A rosbag2 sqlite3 file, read-only through the standard library. ``writable_schema``
    lets sqlite open a truncated file (it then reads the pages that are there)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.truncated = _sqlite_truncation(path)
        uri = f"file:{urllib.parse.quote(str(path.resolve()))}?mode=ro&immutable=1"
        try:
            self.db = sqlite3.connect(uri, uri=True, check_same_thread=False)
            self.db.execute("PRAGMA writable_schema=ON")
            tables = {r[0] for r in self.db.execute("SELECT name FROM sqlite_master")}
            if not {"messages", "topics"} <= tables:
                raise BagError(f"{path}: not a rosbag2 sqlite3 file (no messages/topics tables)")
            cols = {r[1] for r in self.db.execute("PRAGMA table_info(topics)")}
            digest = "type_description_hash" if "type_description_hash" in cols else "''"
            rows = self.db.execute(f"SELECT id, name, type, {digest} FROM topics")
            self.topics = {int(i): (str(n), str(t), str(h or "")) for i, n, t, h in rows}
        except sqlite3.Error as e:
            self.close()
            raise BagError(f"{path}: cannot open the sqlite3 storage: {e}") from e

    def index(self, wanted: set[int]) -> _Index:
        """The rows of the ``wanted`` topics in insertion (recording) order, up to damage."""
        idx = _Index()
        idx.topics = self.topics
        ids = sorted(wanted & set(idx.topics))
        if not ids:
            return idx
        marks = ",".join("?" * len(ids))
        rows = f"SELECT id, topic_id, timestamp FROM messages WHERE topic_id IN ({marks})"
        last = None

        def take(rowid: int, tid: int, ts: Any) -> None:
            nonlocal last
            last = rowid
            if not isinstance(ts, int) or tid not in idx.topics:
                idx.damage.append(f"{self.path}: message row {rowid} is corrupt: skipped")
            else:
                idx.entries.append((ts, len(idx.entries), tid, rowid))

        try:
            for row in self.db.execute(rows + " ORDER BY id", ids):
                take(*row)
        except sqlite3.Error:
            # Python's sqlite3 steps one row ahead, so the row before the damage was dropped
            # with the error: go on one row at a time (LIMIT 1 never steps past its row).
            try:
                while True:
                    after = -(2**63) if last is None else last
                    q = rows + " AND id > ? ORDER BY id LIMIT 1"
                    row = self.db.execute(q, [*ids, after]).fetchone()
                    if row is None:
                        break
                    take(*row)
            except sqlite3.Error as e:
                where = (
                    "the first message row" if last is None else f"the row after message row {last}"
                )
                idx.stop = _Stop(where, f"sqlite: {e} ({self.truncated or 'corrupt'})")
        return idx

    def data(self, rowid: int) -> bytes:
        row = self.db.execute("SELECT data FROM messages WHERE id = ?", (rowid,)).fetchone()
        if row is None or not isinstance(row[0], bytes):
            raise sqlite3.DatabaseError("no data in the row")
        return row[0]

    def close(self) -> None:
        db = getattr(self, "db", None)
        if db is not None:
            db.close()
            self.db = None


_MCAP_MAGIC = b"\x89MCAP0\r\n"


def _mcap_string(b: bytes, pos: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", b, pos)
    end = pos + 4 + n
    if end > len(b):
        raise ValueError("string past the record")
    return b[pos + 4 : end].decode("utf-8"), end


def _decompress(compression: str, data: bytes, size: int | None) -> bytes:
    """A chunk's records; ``size`` None: ``data`` is cut short, give what it holds."""
    if compression == "":
        return data if size is None else data[:size]
    if compression == "zstd":
        return zstd.ZstdDecompressor().decompress(data) if size is None else zstd.decompress(data)
    if compression == "lz4":
        import lz4.frame  # a rosbags dependency, as zstd

        return lz4.frame.LZ4FrameDecompressor().decompress(data) if size is None else (
            lz4.frame.decompress(data)
        )  # fmt: skip
    raise ValueError(f"unsupported chunk compression {compression!r}")


class _McapFile:
    """An MCAP file read record by record (the format's specification), so a file without its
    footer and summary (truncated, or a killed recorder's) is read up to where it ends. The
    whole file is indexed once, at opening (every channel, every message's place)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        try:
            self.f = path.open("rb")
            self.size = os.fstat(self.f.fileno()).st_size
            head = self.f.read(8 + 9)
        except OSError as e:
            raise BagError(f"{path}: cannot open the mcap storage: {e}") from e
        if head[:8] != _MCAP_MAGIC:
            self.close()
            raise BagError(f"{path}: not an MCAP file (bad magic {head[:8]!r})")
        if len(head) < 17 or head[8] != 0x01:
            self.close()
            raise BagError(f"{path}: MCAP header record missing or truncated")
        self._chunks: list[tuple[int, int, str, int | None]] = []  # (start, length, comp, size)
        self._cache: tuple[int, bytes] | None = None
        self._schemas: dict[int, str] = {}
        self._order = 0
        self._index = _Index()
        self._scan()

    @property
    def topics(self) -> dict[int, tuple[str, str, str]]:
        return self._index.topics

    def index(self, wanted: set[int]) -> _Index:
        idx = self._index
        out = _Index()
        out.topics, out.stop, out.notes = idx.topics, idx.stop, idx.notes
        out.entries = [e for e in idx.entries if e[2] in wanted]
        orphans = sum(e[2] not in idx.topics for e in idx.entries)
        out.damage = idx.damage + (
            [f"{self.path}: {orphans} messages on channels whose records were lost: not read"]
            if orphans
            else []
        )
        return out

    def _read(self, pos: int, n: int) -> bytes:
        self.f.seek(pos)
        return self.f.read(n)

    def _records(self, buf: bytes, base: int, chunk: int | None) -> str:
        """Index the records in ``buf`` (file offset ``base``, or in chunk ``chunk``); returns
        "" or why the records end early."""
        idx, p = self._index, 0
        while p < len(buf):
            if p + 9 > len(buf):
                return f"record header at byte {p} of {len(buf)} cut short"
            op, n = buf[p], struct.unpack_from("<Q", buf, p + 1)[0]
            body = p + 9
            if body + n > len(buf):
                return f"record 0x{op:02x} at byte {p} needs {n} bytes, {len(buf) - body} left"
            rec = buf[body : body + n]
            try:
                if op == 0x03:  # schema: its name is the message type
                    (sid,) = struct.unpack_from("<H", rec, 0)
                    self._schemas[sid], _ = _mcap_string(rec, 2)
                elif op == 0x04:  # channel
                    cid, sid = struct.unpack_from("<HH", rec, 0)
                    topic, q = _mcap_string(rec, 4)
                    encoding, _ = _mcap_string(rec, q)
                    if encoding != "cdr":
                        idx.notes.append(f"{self.path}: topic {topic} is {encoding!r}, not cdr")
                    else:
                        idx.topics[cid] = (topic, self._schemas.get(sid, ""), "")
                elif op == 0x05:  # message
                    if n < 22:
                        raise ValueError(f"message record of {n} bytes")
                    cid, _, log_ns = struct.unpack_from("<HIQ", rec, 0)
                    start = body + 22 if chunk is not None else base + body + 22
                    idx.entries.append((log_ns, self._order, cid, (chunk, start, n - 22)))
                    self._order += 1
            except (ValueError, struct.error, UnicodeDecodeError) as e:
                at = f"byte {base + p}" if chunk is None else f"byte {p} of chunk {chunk}"
                idx.damage.append(f"{self.path}: record 0x{op:02x} at {at}: {e}; skipped")
            p = body + n
        return ""

    def _chunk(self, pos: int, n: int, left: int) -> bool:
        """Index the chunk record at ``pos``; False when reading must stop there."""
        idx = self._index
        data = self._read(pos + 9, min(n, left))
        try:
            _, _, usize, crc = struct.unpack_from("<QQQI", data, 0)
            comp, q = _mcap_string(data, 28)
            (clen,) = struct.unpack_from("<Q", data, q)
        except (struct.error, ValueError, UnicodeDecodeError):
            why = "truncated" if n > left else "corrupt"
            idx.stop = _Stop(f"byte {pos} of {self.size}", f"chunk header {why}")
            return False
        comp_data = data[q + 8 : q + 8 + clen]
        cut_short = n > left
        if not cut_short and len(comp_data) != clen:
            idx.damage.append(
                f"{self.path}: chunk at byte {pos}: compressed size {clen} runs past its "
                "record: its messages are lost"
            )
            return True
        try:
            raw = _decompress(comp, comp_data, None if cut_short else usize)
            if not cut_short and len(raw) != usize:
                raise ValueError(f"{len(raw)} bytes decompressed, want {usize}")
            if not cut_short and crc and zlib.crc32(raw) != crc:
                raise ValueError("checksum mismatch")
        except Exception as e:  # zstd / lz4 / ours: all mean the chunk is unreadable
            if cut_short:
                idx.stop = _Stop(f"byte {pos} of {self.size}", f"truncated chunk: {e}")
                return False
            idx.damage.append(f"{self.path}: chunk at byte {pos}: {e}: its messages are lost")
            return True
        k = len(self._chunks)
        self._chunks.append((pos + 9 + q + 8, len(comp_data), comp, None if cut_short else usize))
        cut = self._records(raw, 0, k)
        if cut_short:
            idx.stop = _Stop(
                f"byte {self.size} (end of file) in the chunk at byte {pos}",
                f"truncated (or a corrupt length): the chunk needs {n} bytes, {left} left; "
                "its complete messages were read",
            )
            return False
        if cut:
            idx.damage.append(f"{self.path}: chunk at byte {pos}: {cut}; the rest is lost")
        return True

    def _scan(self) -> None:
        idx, pos = self._index, 8
        while True:
            if pos == self.size:
                idx.stop = _Stop(f"byte {pos} (end of file)", "no data end record: truncated")
                return
            head = self._read(pos, 9)
            if len(head) < 9:
                idx.stop = _Stop(f"byte {pos} of {self.size}", "record header cut short: truncated")
                return
            op, n = head[0], struct.unpack_from("<Q", head, 1)[0]
            left = self.size - pos - 9
            if op in (0x0F, 0x02):  # data end (or a footer without one): the data are read
                break
            if op == 0x06:
                if not self._chunk(pos, n, left):
                    return
            elif n > left:
                idx.stop = _Stop(
                    f"byte {pos} of {self.size}",
                    f"record 0x{op:02x} needs {n} bytes, {left} left: truncated or corrupt",
                )
                return
            elif op in (0x03, 0x04, 0x05):
                self._records(self._read(pos, 9 + n), pos, None)
            pos += 9 + n
        footer = self._read(self.size - 8 - 29, 29 + 8)
        if (
            len(footer) != 37
            or footer[-8:] != _MCAP_MAGIC
            or footer[:9] != b"\x02" + bytes([20, 0, 0, 0, 0, 0, 0, 0])
        ):
            idx.notes.append(
                f"{self.path}: no MCAP footer after the data end record (truncated after the "
                "data; every message was read)"
            )
            return
        # The summary repeats the schemas and channels: they name the topics of messages whose
        # own channel records were lost (rosbags writes those into the first chunk).
        start, end = struct.unpack_from("<QQ", footer, 9)
        if 8 < start < self.size - 37:
            stop = end if start < end <= self.size - 37 else self.size - 37
            known = dict(idx.topics)
            self._records(self._read(start, stop - start), start, None)
            idx.topics.update(known)  # the data section's records win

    def data(self, loc: tuple[int | None, int, int]) -> bytes:
        chunk, off, n = loc
        if chunk is None:
            return self._read(off, n)
        if self._cache is None or self._cache[0] != chunk:
            start, clen, comp, usize = self._chunks[chunk]
            self._cache = (chunk, _decompress(comp, self._read(start, clen), usize))
        return self._cache[1][off : off + n]

    def close(self) -> None:
        f = getattr(self, "f", None)
        if f is not None:
            f.close()
            self.f = None


def _storage_files(path: Path, rep: BagReadReport) -> list[Path]:
    """The storage files of a bag folder (metadata.yaml order) or the one file given."""
    if path.is_file():
        return [path]
    meta = path / "metadata.yaml"
    if meta.exists():
        try:
            from ruamel.yaml import YAML  # a rosbags dependency

            info = YAML(typ="safe").load(meta.read_text())["rosbag2_bagfile_information"]
            names = [Path(str(p)).name for p in info["relative_file_paths"]]
            if not names:
                raise ValueError("no relative_file_paths")
            return [path / n for n in names]
        except Exception as e:
            rep.notes.append(f"{meta}: unreadable ({e}); reading the storage files found")
    else:
        rep.notes.append(f"{path}: no metadata.yaml; reading the storage files found")

    def key(p: Path) -> tuple[str, int, str]:
        m = re.match(r"^(.*?)(?:_(\d+))?\.(db3|mcap)(\.zstd)?$", p.name)
        return (m.group(1), int(m.group(2) or 0), p.name) if m else (p.name, 0, p.name)

    found = [p for p in path.iterdir() if re.search(r"\.(db3|mcap)(\.zstd)?$", p.name)]
    return sorted(found, key=key)


class _Bag:
    """The storage files of a bag, opened one at a time, and their messages (module
    docstring: damaged files)."""

    def __init__(self, path: Path, rep: BagReadReport) -> None:
        self.path, self.rep = path, rep
        if not path.exists():
            raise BagError(f"bag {path} does not exist")
        try:
            self.files = _storage_files(path, rep)
        except OSError as e:
            raise BagError(f"cannot open bag {path}: {e}") from e
        if not self.files:
            raise BagError(f"cannot open bag {path}: no metadata.yaml and no .db3 or .mcap file")
        self._tmp = tempfile.TemporaryDirectory(prefix="get_jax_bag_")
        try:
            self.first = self._open(self.files[0], first=True)
        except BaseException:
            self._tmp.cleanup()
            raise
        self.connections = self._connections(self.first)

    def _open(self, f: Path, first: bool) -> _SqliteFile | _McapFile | None:
        """The storage of file ``f``: BagError for the first file, else None (and the read
        stops there)."""
        try:
            if not f.exists():
                raise BagError(f"{f}: storage file missing")
            src, torn = f, ""
            if f.suffix == ".zstd":
                src = Path(self._tmp.name) / f.stem
                torn = self._unzstd(f, src)
            try:
                if src.suffix == ".db3":
                    return _SqliteFile(src)
                if src.suffix == ".mcap":
                    return _McapFile(src)
            except BagError as e:
                if src == f:
                    raise
                why = str(e).removeprefix(str(src) + ": ")
                raise BagError(f"{f} (decompressed{', ' + torn if torn else ''}): {why}") from e
            raise BagError(f"{f}: unknown storage (want .db3 or .mcap)")
        except BagError as e:
            if first:
                raise BagError(f"cannot open bag {self.path}: {e}") from e
            self.rep.stopped = BagDamage(str(f), "the file's start", str(e), 0)
            return None

    def _unzstd(self, src: Path, dst: Path) -> str:
        """Decompress a file-compressed storage file; a torn stream gives what it holds.
        Returns "" or what was wrong with the stream (also listed in the report's damage)."""
        d = zstd.ZstdDecompressor()
        done, torn = 0, ""
        try:
            with src.open("rb") as fin, dst.open("wb") as fout:
                while chunk := fin.read(1 << 20):
                    done += len(chunk)
                    fout.write(d.decompress(chunk))
                    if d.eof:
                        break
        except zstd.ZstdError as e:
            torn = f"zstd data corrupt after {done} compressed bytes: {e}"
        except OSError as e:
            raise BagError(f"{src}: cannot decompress: {e}") from e
        if not torn and not d.eof:
            torn = f"zstd stream ends early, after {done} compressed bytes"
        if torn:
            self.rep.damage.append(
                f"{src}: {torn}: the decompressed {dst.name} is read up to there"
            )
        return torn

    def _connections(self, storage: _SqliteFile | _McapFile) -> list[_Conn]:
        return list(dict.fromkeys(_Conn(*t) for t in storage.topics.values()))

    def messages(self, conns: list[_Conn]) -> Iterator[tuple[_Conn, int, bytes]]:
        """``(connection, log ns, raw CDR)`` of ``conns`` in each file's log-time order."""
        want = {(c.topic, c.msgtype): c for c in conns}
        for k, f in enumerate(self.files):
            storage = self.first if k == 0 else self._open(f, first=False)
            if storage is None:
                return
            try:
                ids = {i for i, (n, t, _) in storage.topics.items() if (n, t) in want}
                idx = storage.index(ids)
                self.rep.damage.extend(idx.damage)
                self.rep.notes.extend(idx.notes)
                taken = 0
                for log_ns, _, tid, loc in sorted(idx.entries, key=lambda e: (e[0], e[1])):
                    topic, msgtype, _ = idx.topics[tid]
                    try:
                        raw = storage.data(loc)
                    except (sqlite3.Error, OSError, ValueError) as e:
                        if getattr(storage, "truncated", ""):  # the rest lies past the end too
                            idx.stop = _Stop(
                                f"message row {loc}", f"data unreadable ({e}): {storage.truncated}"
                            )
                            break
                        self.rep.skipped.append(SkippedMessage(topic, log_ns, f"unreadable: {e}"))
                        continue
                    if raw[:4] == _ZSTD_MAGIC:  # message compression
                        try:
                            raw = zstd.decompress(raw)
                        except zstd.ZstdError as e:
                            reason = f"undecompressable: {e}"
                            self.rep.skipped.append(SkippedMessage(topic, log_ns, reason))
                            continue
                    taken += 1
                    yield want[(topic, msgtype)], log_ns, raw
                if idx.stop is not None:
                    where = idx.stop.where + (
                        " of the decompressed file" if f.suffix == ".zstd" else ""
                    )
                    self.rep.stopped = BagDamage(str(f), where, idx.stop.reason, taken)
                    return
            finally:
                if k > 0:
                    storage.close()

    def close(self) -> None:
        self.first.close()
        self._tmp.cleanup()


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

    ``report``, when given, is filled while iterating (skips, counts, missing topics, where a
    damaged bag stopped). Raises :class:`BagError` (on the first ``next``) only when the bag
    cannot be opened; damage found later ends the iteration and is recorded in the report (and
    logged as a warning).
    """
    tp = topics or BagTopics()
    rep = report if report is not None else BagReadReport()
    tol_ns = round(sync_tolerance_s * _NS_PER_S)
    if tol_ns < 0:
        raise ValueError(f"sync_tolerance_s must be >= 0, got {sync_tolerance_s}")
    bag = _Bag(Path(bag_path), rep)
    try:
        yield from _read(bag, tp, tol_ns, rep)
    finally:
        bag.close()
    if rep.stopped is not None:
        _log.warning("bag %s read only up to damage: %s", bag_path, rep.stopped)


def _read(bag: _Bag, tp: BagTopics, tol_ns: int, rep: BagReadReport) -> Iterator[Observation]:
    wanted = {
        tp.odometry: ("odom", ODOM_TYPE, True),
        tp.panorama_rgb: ("rgb", IMAGE_TYPE, True),
        tp.panorama_mask: ("mask", IMAGE_TYPE, True),
        tp.detections: ("det", DETECTIONS_TYPE, False),
        tp.points: ("points", CLOUD_TYPE, True),
    }
    store = _typestore()
    conns, kind_of = [], {}
    for topic, (kind, msgtype, required) in wanted.items():
        cs = [c for c in bag.connections if c.topic == topic]
        ok = [c for c in cs if c.msgtype == msgtype]
        why = ""
        if not ok and cs:
            why = f"type {cs[0].msgtype}, want {msgtype}"
        elif ok and ok[0].digest and ok[0].digest != store.hash_rihs01(msgtype):
            why = f"another definition of {msgtype} (type hash {ok[0].digest})"
            ok = []
        if ok:
            conns.append(ok[0])
            kind_of[(topic, msgtype)] = kind
            continue
        if why:
            rep.notes.append(f"topic {topic} not read: {why}")
        if required:
            rep.missing_topics.append(topic)
    if rep.missing_topics:
        for _ in bag.messages([]):  # (nothing to read: only records damage in the report)
            pass
        return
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
                value = _parse_detections(msg, tp.world_frame)
        except MalformedMessage as e:
            rep.skipped.append(SkippedMessage(topic, stamp, str(e)))
            return None
        except Exception as e:  # values no parser anticipated: never abort the read
            rep.skipped.append(SkippedMessage(topic, stamp, f"invalid: {type(e).__name__}: {e}"))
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
        dets = hist["det"].latest(stamp, tol_ns) or ()
        return Observation(
            time_s=stamp / _NS_PER_S,
            pose=pose,
            points_world=points,
            panorama_rgb=rgb,
            panorama_mask=mask,
            detections=tuple(d.with_range(pose.position_m) for d in dets),
        )

    def flush(group: list[tuple[_Conn, int, bytes]]) -> Iterator[Observation]:
        clouds = []
        for conn, log_ns, raw in group:
            kind = kind_of[(conn.topic, conn.msgtype)]
            got = accept(conn.topic, kind, conn.msgtype, log_ns, raw)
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

    group: list[tuple[_Conn, int, bytes]] = []
    for conn, log_ns, raw in bag.messages(conns):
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
    """All observations of a bag, and the report of what was skipped (or where damage
    stopped the read)."""
    report = BagReadReport()
    obs = list(
        iter_observations(bag_path, topics, sync_tolerance_s=sync_tolerance_s, report=report)
    )
    return obs, report
