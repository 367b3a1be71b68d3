"""Target detector over the simulated panorama (ground-truth instance buffer).

It reports the target *instance* only when the target is in view (at least ``min_pixels`` of
its pixels visible, i.e. unoccluded), and its identifying part (``identify_class``: the vehicle
itself, or the classroom's door sign) is within ``identify_range_m``. Every other visible object
of the target's class, and the target seen from farther away, is reported with the generic class
only ("a vehicle", "a door"), up to ``detect_range_m``. Positions are the mean of the visible
surface points (an estimate, not the ground truth); ``half_width_m`` is the largest horizontal
distance of a visible point from it (a bounding box's half width).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from get_jax.config import config_dict
from get_jax.pytree import spec_dataclass
from get_jax.types import Detection


@spec_dataclass
class DetectorSpec:
    """Detector model (keys of ``configs/sensor/camera.yaml``'s ``detector`` node)."""

    identify_range_m: float = 8.0  # the instance is identified only this close
    detect_range_m: float = 80.0  # generic detections up to this range
    min_pixels: int = 4  # visible pixels needed for a detection

    def __post_init__(self) -> None:
        if not (0 < self.identify_range_m <= self.detect_range_m):
            raise ValueError("need 0 < identify_range_m <= detect_range_m")
        if self.min_pixels < 1:
            raise ValueError("min_pixels must be >= 1")

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> DetectorSpec:
        cfg = config_dict(cls, cfg, "detector config")
        return cls(**dict(cfg))


def detect(spec: DetectorSpec, frame, scene, task) -> tuple[tuple[Detection, ...], dict]:
    """Detections in one :class:`~get_jax.sim.camera.PanoramaFrame`, plus ground-truth info
    ``{"target_visible": bool, "target_identified": bool, "target_range_m": float}``."""
    world = scene.world
    n_inst = len(world.instances)
    inst_class = np.array([i.class_id for i in world.instances] + [-1], np.int64)
    target_cls = world.class_id(task.class_name)
    ident_name = scene.spec.identify_class or task.class_name
    ident_cls = world.class_id(ident_name)
    inst = frame.instance.ravel()
    valid = inst >= 0
    ids = np.where(valid, inst, n_inst)
    of_class = inst_class[ids] == target_cls
    sel = np.flatnonzero(of_class)
    info = {"target_visible": False, "target_identified": False, "target_range_m": float("inf")}
    if sel.size == 0:
        return (), info
    rng = frame.range_m.ravel()[sel]
    pts = frame.points_world.reshape(-1, 3)[sel].astype(np.float64)
    who = inst[sel]
    uniq, inv, counts = np.unique(who, return_inverse=True, return_counts=True)
    min_rng = np.full(uniq.size, np.inf)
    np.minimum.at(min_rng, inv, rng)
    mean = np.stack([np.bincount(inv, pts[:, k]) for k in range(3)], -1) / counts[:, None]
    half_width = np.zeros(uniq.size)  # farthest visible point from the mean, horizontally
    np.maximum.at(half_width, inv, np.hypot(*(pts[:, :2] - mean[inv, :2]).T))
    is_ident_part = frame.mask_true.ravel()[sel] == ident_cls
    dets = []
    for j, iid in enumerate(uniq):
        if counts[j] < spec.min_pixels or min_rng[j] > spec.detect_range_m:
            continue
        ident = False
        if iid == task.instance_id:
            info["target_visible"] = True
            info["target_range_m"] = float(min_rng[j])
            part = (inv == j) & is_ident_part
            if part.sum() >= spec.min_pixels and rng[part].min() <= spec.identify_range_m:
                ident = True
                info["target_identified"] = True
        dets.append(
            Detection(
                class_name=task.class_name,
                position_world_m=mean[j],
                range_m=float(min_rng[j]),
                instance_id=task.instance_name if ident else None,  # a moved target's name
                half_width_m=float(half_width[j]),
            )
        )
    dets.sort(key=lambda d: d.range_m)
    return tuple(dets), info
