"""The map stack shared by GET and every baseline: perception -> octomap -> roadmap -> ESDF.

Per observation (:meth:`MapStack.integrate`, DESIGN §3) the host validates and pads the scan
and sets up the octomap's rays in float64 (``octomap.prepare_scan``), then steps 1-7 run as
**one jitted map step** (``search.mapstep.map_step`` over a ``MapState`` pytree: the octomap, the
roadmap with its PRNG key, the ESDF window, the global 2-D grid and the local window, all on the
device). The simulator's episodes, the robot runtime's mapping thread and the bundle's runtime
all come through here. ``search.map.time_stages`` (or replaced single-stage kernels without a
replaced ``map_step``, below) runs the same stages as a chain of separately jitted kernels
instead, each timed (the paper's Table 3: ``label_points_ms``, ``segment_stats_ms``,
``octomap_ms``, ``projection_ms``, ``roadmap_ms``, ``esdf_ms``); the maps are the same bit for
bit (``tests/search/test_mapstep.py``). The one step's records hold ``map_prepare_ms`` (host)
and ``map_step_ms`` (the step, to its results).

1. **Perception.** The LiDAR points (world frame) are padded to a bucket size (``point_buckets``)
   with a valid mask so nothing recompiles per scan, and labelled through the panorama's semantic
   mask (``perception.panorama.label_points``, pixel-level alignment with ``T_world_camera``).
2. **Segment inputs** of this scan, *before* the roadmap learns from it: the Evaluator's
   map-side advisory inputs (``dout.segment_inputs.scan_inputs``: the per-segment nearest
   obstacle ``d_i``, ``S_cover``/``S_overlap``, the world directions ``theta_i``) and the class
   histogram per segment (``segment_class_histogram``) (:class:`SegmentObservation`).
3. **Octomap.** The labelled scan is integrated (``SemanticOctoMap.insert``; the shell pads to its
   own buckets). With ``scan_stride > 1`` only every k-th scan is integrated (the decision inputs
   above are still computed from every scan).
4. **Local grid.** The obstacle projection of the robot's height band ``band_m`` over a window of
   ``local_window_m`` around the robot (``octomap_query.obstacle_map``), at the octomap resolution.
   Its origin is snapped so that it tiles the global grid exactly.
5. **Global grid.** A 2-D raster of the whole world at ``global_resolution_m`` (= the roadmap's
   explored raster lattice) holding {-1 unknown, 0 free, 1 occupied}; the window is written into
   it (each global cell: occupied if any window cell is, else free if any is, else unknown).
6. **Roadmap** (``Roadmap.update`` on the local grid) and the explored fraction.
7. **ESDF** window (``EsdfMap.update``, rebuilt once the robot moved ``rebuild_distance_m`` or on
   request, e.g. after a blocked motion).

Sizing from the world (derived values, explicit). The map stack sets these fields of other
config groups, and only these; :attr:`MapStack.derived` lists each one whose effective value
differs from its group's config (logged once at INFO), with the config value and why:

- ``octomap.spec.resolution_m`` <- ``search.map.octomap_resolution_m`` when set (an explicit
  override of the octomap group);
- ``octomap.spec.origin_m`` / ``extent_m`` <- the world rectangle the runner hands in (a robot
  knows the area it may search) plus ``margin_m``, ``z_range_m``, snapped to the global grid;
- ``octomap.spec.window_blocks`` <- the ray cut ``octomap.params.max_range_m`` (40 m if none);
- ``octomap.spec.capacity_blocks`` <- ``search.map.octomap_capacity_blocks`` (else the
  group's), capped at the blocks of the extent;
- ``octomap.spec.n_classes`` <- the scene's classes;
- ``esdf.spec.resolution_m`` / ``size_cells`` <- the octomap resolution and ``local_window_m``
  (the ESDF window is cut from the local grid);
- ``roadmap.spec.explored_size_cells`` / ``explored_resolution_m`` <- the extent at
  ``global_resolution_m`` (the explored raster is the global grid's lattice).

Everything else (perception, the params of every group) comes from the config groups as is.

Replaceable kernels. ``MapStack(..., kernels={...})`` swaps the per-cycle kernels for
callables with the same signatures (the robot runtime passes ``get_jax.runtime.bundle``'s
``jax.export``-ed ones); keys of :data:`KERNEL_NAMES`, absent keys keep the in-process kernel:
``map_step`` (as ``search.mapstep.map_step(spec, params, state, scan) -> (state, info)``, the
state donated; with it the map stack runs this step, not the chain) and ``esdf_refresh`` (as
``search.mapstep.esdf_refresh``, the forced rebuild of :meth:`MapStack.rebuild_esdf`), and the
single stages of the chain: ``label_points``, ``segment_obstacle_distance``,
``segment_class_histogram`` (as in ``perception.panorama``), ``octomap_insert`` (as the unbound
``SemanticOctoMap.insert``), ``esdf_update`` (as the unbound ``EsdfMap.update``),
``segment_areas`` (as ``dout.segment_inputs.segment_areas``), ``roadmap_update`` (as the
unbound ``Roadmap.update``) and ``obstacle_map`` (``(octomap state, center_xy_m (2,) float32) ->
Grid2D``, the local window of step 4). Keys of :data:`OTHER_KERNELS` are accepted and left to
their users: a bundle's advisory ``evaluate``, the trajectory refinement ``refine`` and local
target ``select_local_target`` (``search.factory.make_agent`` hands them to the motion planner
and GET's reasoning search) and the task map's GMM kernels (``memory.store.KERNEL_NAMES``,
handed to the task-map store).

Grids are indexed ``[ix, iy]`` (axis 0 = world x); a cell's centre is
``origin_xy_m + (index + 0.5) * resolution_m``.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import functools
import logging
import math
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from get_jax.config import config_dict
from get_jax.dout import segment_inputs
from get_jax.dout.advisory import AdvisoryInputs
from get_jax.geometry import finite_xy
from get_jax.mapping import esdf as esdf_mod
from get_jax.mapping import octomap as om
from get_jax.mapping import octomap_query as oq
from get_jax.mapping import roadmap as rm
from get_jax.mapping.grid2d import FREE, OCCUPIED, UNKNOWN, Grid2D
from get_jax.memory.store import KERNEL_NAMES as TASK_MAP_KERNELS
from get_jax.perception import panorama as pano
from get_jax.search import mapstep
from get_jax.types import Observation, Pose

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class MapStackConfig:
    """Knobs of the map stack (``configs/search/*.yaml``, node ``map``)."""

    band_m: tuple[float, float] = (0.3, 1.3)  # robot height band (world z, base at z = 0)
    octomap_resolution_m: float | None = None  # override the octomap config's resolution
    octomap_capacity_blocks: int | None = None  # override its block pool (else min(config, extent))
    local_window_m: float = 40.0  # side of the local obstacle window / ESDF window
    global_resolution_m: float = 0.2  # global 2-D grid (= roadmap explored raster), m
    scan_stride: int = 1  # integrate every k-th scan into the octomap
    point_buckets: tuple[int, ...] = (4096, 8192, 16384, 32768, 65536)  # perception padding
    margin_m: float = 2.0  # octomap margin around the world rectangle
    z_range_m: tuple[float, float] = (-1.6, 8.0)  # octomap height range (world z)
    # True: run the map step's stages as separately jitted kernels, each timed (the paper's
    # Table 3 module times); same maps bit for bit, slower. False: one jitted map step.
    time_stages: bool = False

    @staticmethod
    def from_config(cfg: Mapping[str, Any] | None) -> MapStackConfig:
        cfg = config_dict(MapStackConfig, cfg, "search.map")
        for k in ("band_m", "point_buckets", "z_range_m"):
            if k in cfg:
                cfg[k] = tuple(cfg[k])
        return MapStackConfig(**cfg)


@dataclasses.dataclass(frozen=True)
class SegmentObservation:
    """The per-segment inputs of one scan (host NumPy), the DoUT evaluator's and proposer's.
    The advisory inputs are also attributes (``segments.segment_yaw_rad``)."""

    advisory: AdvisoryInputs  # (N,) float32 each: obstacle_distance_m (d_i, +inf: none),
    # cover_area_m2, overlap_area_m2 (explored before this scan), segment_yaw_rad (theta_i)
    class_histogram: np.ndarray  # (N, K) float32, pixel fraction of class k in segment D_i

    def __getattr__(self, name: str) -> Any:
        advisory = self.__dict__.get("advisory")
        if advisory is None or name not in advisory:
            raise AttributeError(name)
        return advisory[name]


KERNEL_NAMES = (
    "map_step",
    "esdf_refresh",
    "label_points",
    "segment_obstacle_distance",
    "segment_class_histogram",
    "octomap_insert",
    "esdf_update",
    "obstacle_map",
    "segment_areas",
    "roadmap_update",
)
# bundle kernels the map stack does not run (module docstring)
OTHER_KERNELS = ("evaluate", "refine", "select_local_target", *TASK_MAP_KERNELS)


def _bucket(n: int, buckets: Sequence[int]) -> int:
    for b in buckets:
        if n <= b:
            return int(b)
    raise ValueError(f"scan of {n} points is larger than the largest bucket {buckets[-1]}")


_WHY = {
    "octomap.spec.resolution_m": "search.map.octomap_resolution_m",
    "octomap.spec.origin_m": "the world rectangle + search.map.margin_m / z_range_m",
    "octomap.spec.extent_m": "the world rectangle + search.map.margin_m / z_range_m",
    "octomap.spec.window_blocks": "the ray cut octomap.params.max_range_m",
    "octomap.spec.capacity_blocks": "search.map.octomap_capacity_blocks, capped at the extent",
    "octomap.spec.n_classes": "the scene's classes",
    "esdf.spec.resolution_m": "the octomap resolution (cut from the local grid)",
    "esdf.spec.size_cells": "search.map.local_window_m at the octomap resolution",
    "roadmap.spec.explored_size_cells": "the octomap extent at search.map.global_resolution_m",
    "roadmap.spec.explored_resolution_m": "search.map.global_resolution_m",
}


def _derived_fields(groups: Mapping[str, tuple[Any, Any]]) -> dict[str, dict[str, Any]]:
    """``{"group.spec.field": {config, effective, why}}`` for every field that differs."""
    out = {}
    for prefix, (cfg_spec, eff) in groups.items():
        for f in dataclasses.fields(eff):
            a, b = getattr(cfg_spec, f.name), getattr(eff, f.name)
            if a != b:
                key = f"{prefix}.{f.name}"
                out[key] = {"config": a, "effective": b, "why": _WHY.get(key, "derived")}
    return out


def _snap_down(x: float, step: float) -> float:
    return math.floor(x / step + 1e-9) * step


class MapStack:
    """All maps of one robot in one world (see the module docstring).

    Args:
      cfg: the composed config (needs ``octomap``, ``esdf``, ``roadmap``, ``perception`` nodes;
        ``search.map`` optional).
      class_names: the K semantic classes (index = label).
      world_origin_xy_m, world_size_xy_m: the world rectangle, m.
      kernels: replacements of the per-cycle kernels (module docstring); None: in-process.
    """

    def __init__(
        self,
        cfg: Mapping[str, Any],
        class_names: Sequence[str],
        world_origin_xy_m: Sequence[float],
        world_size_xy_m: Sequence[float],
        seed: int = 0,
        kernels: Mapping[str, Callable] | None = None,
    ):
        kernels = dict(kernels or {})
        unknown = sorted(set(kernels) - set(KERNEL_NAMES) - set(OTHER_KERNELS))
        if unknown:
            raise ValueError(f"unknown MapStack kernels {unknown}; expected {list(KERNEL_NAMES)}")
        self._label_points = kernels.get("label_points", pano.label_points)
        self._segment_obstacle_distance = kernels.get(
            "segment_obstacle_distance", pano.segment_obstacle_distance
        )
        self._segment_class_histogram = kernels.get(
            "segment_class_histogram", pano.segment_class_histogram
        )
        self._octomap_insert = kernels.get("octomap_insert", om.SemanticOctoMap.insert)
        self._esdf_update = kernels.get("esdf_update", esdf_mod.EsdfMap.update)
        self._segment_areas = kernels.get("segment_areas", segment_inputs.segment_areas)
        self._roadmap_update = kernels.get("roadmap_update", rm.Roadmap.update)
        search_cfg = cfg.get("search", {}) or {}
        self.config = MapStackConfig.from_config(search_cfg.get("map"))
        c = self.config
        self.class_names = tuple(class_names)
        self.world_origin_xy_m = np.asarray(world_origin_xy_m, np.float64)
        self.world_size_xy_m = np.asarray(world_size_xy_m, np.float64)
        # perception
        pcfg = pano.config_from_dict(cfg["perception"])
        self.pano_params = pcfg.params
        self.camera = pcfg.camera
        self.n_segments = pcfg.spec.n_segments
        self.pano_spec: pano.PanoramaSpec | None = None  # from the first mask's shape
        self.T_world_camera: np.ndarray | None = None  # (4, 4) the last panorama's camera pose
        # octomap fitted to the world
        ospec, oparams = om.config_to_spec_params(cfg["octomap"])
        res = float(c.octomap_resolution_m or ospec.resolution_m)
        g = float(c.global_resolution_m)
        if abs(g / res - round(g / res)) > 1e-6 or round(g / res) < 1:
            raise ValueError(
                f"global_resolution_m {g} must be a whole multiple of the octomap resolution {res}"
            )
        self.factor = int(round(g / res))
        lo = self.world_origin_xy_m - c.margin_m
        origin = (_snap_down(lo[0], g), _snap_down(lo[1], g), _snap_down(c.z_range_m[0], res))
        extent = (
            float(self.world_size_xy_m[0] + 2 * c.margin_m + g),
            float(self.world_size_xy_m[1] + 2 * c.margin_m + g),
            float(c.z_range_m[1] - origin[2]),
        )
        max_range = float(oparams.max_range_m) if oparams.max_range_m > 0 else 40.0
        edge = res * om.BLOCK
        wxy = int(math.ceil(2 * max_range / edge)) + 2
        spec0 = dataclasses.replace(
            ospec, resolution_m=res, origin_m=origin, extent_m=extent, n_classes=len(class_names)
        )
        nb = spec0.n_blocks
        self.octomap_spec = dataclasses.replace(
            spec0,
            # +1 in z: the scan window keeps one voxel of slack above the top voxel
            window_blocks=(min(wxy, nb[0] + 1), min(wxy, nb[1] + 1), nb[2] + 1),
            capacity_blocks=int(
                min(c.octomap_capacity_blocks or ospec.capacity_blocks, nb[0] * nb[1] * nb[2])
            ),
        )
        self.octomap = om.SemanticOctoMap(self.octomap_spec, oparams)
        self.resolution_m = res
        # local window (cells of the octomap lattice), a multiple of the global factor
        side = int(round(c.local_window_m / res / self.factor)) * self.factor
        self.local_shape = (side, side)
        # ESDF window on the local grid
        espec, eparams = esdf_mod.config_to_spec_params(cfg["esdf"])
        self.esdf = esdf_mod.EsdfMap(
            dataclasses.replace(espec, resolution_m=res, size_cells=self.local_shape), eparams
        )
        ospec_cfg = ospec
        # roadmap + explored raster on the global lattice
        rspec, rparams = rm.config_to_spec_params(cfg["roadmap"])
        self.global_origin_xy_m = np.array(origin[:2], np.float64)
        gshape = (
            int(math.ceil(extent[0] / g - 1e-9)),
            int(math.ceil(extent[1] / g - 1e-9)),
        )
        rspec_cfg = rspec
        rspec = dataclasses.replace(rspec, explored_size_cells=gshape, explored_resolution_m=g)
        self.roadmap = rm.Roadmap(rspec, rparams, self.global_origin_xy_m, seed=seed)
        self.derived = _derived_fields(
            {"octomap.spec": (ospec_cfg, self.octomap_spec), "esdf.spec": (espec, self.esdf.spec),
             "roadmap.spec": (rspec_cfg, self.roadmap.spec)},
        )  # fmt: skip
        if self.derived:
            log.info("map stack: derived config values %s",
                     {k: v["effective"] for k, v in self.derived.items()})  # fmt: skip
        self._global_dev = jnp.full(gshape, UNKNOWN, jnp.int8)  # the global grid (device)
        self._global_host: np.ndarray | None = None  # its host copy, made on demand
        self.global_resolution_m = g
        self.band_m = (float(c.band_m[0]), float(c.band_m[1]))
        self._band_z = np.asarray(self.band_m, np.float32)
        self.local: Grid2D | None = None
        self.segments: SegmentObservation | None = None
        self.n_scans = 0
        self.n_scans_refused = 0  # scans the octomap refused (block pool full): not integrated
        self.timings_ms: dict[str, float] = {}
        # The jitted closures capture the values they use, not self: a closure holding the map
        # stack would put it in a reference cycle, freed only by a full cyclic collection (a
        # 30-seed campus job then grew from 2 to 11 GB resident).
        map_spec, map_params = self.octomap_spec, self.octomap.params
        band, local_shape = self.band_m, self.local_shape
        self._obstacle_jit = kernels.get("obstacle_map") or jax.jit(
            lambda state, center: oq.obstacle_map(
                map_spec, map_params, state, band, center, local_shape
            )
        )
        self._label_full: Any = None
        self._labels_cache: tuple[int, Grid2D] | None = None
        # The one map step (search.mapstep), a bundle's when it gives one; replaced single-stage
        # kernels without a replaced map_step run the chain of them.
        self._step_kernels = {k: kernels[k] for k in ("map_step", "esdf_refresh") if k in kernels}
        chain_kernels = set(kernels) - set(OTHER_KERNELS) - set(self._step_kernels)
        self._chain = (bool(chain_kernels) and "map_step" not in kernels) or bool(c.time_stages)
        self._local_dev = (jnp.full(self.local_shape, UNKNOWN, jnp.int8), jnp.zeros(2, jnp.float32))
        self.params = mapstep.step_params(oparams, self.pano_params, rparams, eparams, self._band_z)
        self._step_fns: tuple[Any, Callable, Callable] | None = None
        self._frac_jit = jax.jit(mapstep.explored_fraction)
        self.last_buckets = (0, 0)  # (point bucket, octomap ray bucket) of the last map step
        self.octomap_lock: Any = contextlib.nullcontext()  # held by readers of a shared octomap
        self._is_snapshot = False

    # ------------------------------------------------------------------ geometry
    @property
    def n_classes(self) -> int:
        return len(self.class_names)

    def class_id(self, name: str) -> int:
        return self.class_names.index(name) if name in self.class_names else -1

    @property
    def global_values(self) -> np.ndarray:
        """The global 2-D grid's values (host NumPy int8 {-1, 0, 1}; copied from the device
        once per scan, on first use). Read-only: the map step owns the grid."""
        if self._global_host is None:
            self._global_host = np.asarray(jax.device_get(self._global_dev))
            self._global_host.flags.writeable = False
        return self._global_host

    def set_global_values(self, values: np.ndarray) -> None:
        """Replace the global 2-D grid (GX, GY) int8 {-1, 0, 1} (a prior map, a test layout);
        the next scans integrate on top of it. ValueError on a wrong shape or value."""
        v = np.asarray(values)
        if v.shape != self.global_shape:
            raise ValueError(f"global grid must be {self.global_shape}, got {v.shape}")
        if not np.isin(v, (UNKNOWN, FREE, OCCUPIED)).all():
            raise ValueError("global grid values must be -1 (unknown), 0 (free) or 1 (occupied)")
        self._global_dev = jnp.asarray(v, jnp.int8)
        self._global_host = None

    @property
    def global_shape(self) -> tuple[int, int]:
        """(GX, GY) cells of the global 2-D grid (no host copy)."""
        return tuple(int(v) for v in self._global_dev.shape)

    def global_grid(self) -> Grid2D:
        """The global 2-D grid as a Grid2D (NumPy values, int8 {-1, 0, 1})."""
        return Grid2D(self.global_values, self.global_origin_xy_m, self.global_resolution_m)

    def world_to_global_cell(self, xy_m: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy_m, np.float64)
        return np.floor((xy - self.global_origin_xy_m) / self.global_resolution_m).astype(np.int64)

    def global_cell_to_world(self, cells: np.ndarray) -> np.ndarray:
        return self.global_origin_xy_m + (np.asarray(cells) + 0.5) * self.global_resolution_m

    def inside_world(self, xy_m: np.ndarray) -> bool:
        xy = np.asarray(xy_m, np.float64)
        lo, hi = self.world_origin_xy_m, self.world_origin_xy_m + self.world_size_xy_m
        return bool(np.all(xy >= lo) and np.all(xy < hi))

    def _local_center(self, robot_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(centre to pass to obstacle_map, map cell of the window's corner), corner snapped to
        a multiple of the global factor relative to the octomap origin (which is global-aligned)."""
        o = np.asarray(self.octomap_spec.origin_m[:2], np.float64)
        r, f = self.resolution_m, self.factor
        cell = np.floor((robot_xy - o) / r).astype(np.int64)
        half = np.array(self.local_shape) // 2
        cell0 = ((cell - half) // f) * f
        center = o + (cell0 + half + 0.5) * r
        return center, cell0

    # ------------------------------------------------------------------ the cycle
    def _pano_spec(self, mask: np.ndarray) -> pano.PanoramaSpec:
        h, w = mask.shape
        if self.pano_spec is None or (self.pano_spec.height_px, self.pano_spec.width_px) != (h, w):
            self.pano_spec = pano.PanoramaSpec(width_px=int(w), height_px=int(h),
                                               n_segments=self.n_segments)  # fmt: skip
        return self.pano_spec

    def lidar_origin_world(self, position_m: np.ndarray, yaw_rad: float) -> np.ndarray:
        T = np.asarray(self.camera.T_body_lidar, np.float64)
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        off = T[:3, 3]
        return np.array(
            [
                position_m[0] + c * off[0] - s * off[1],
                position_m[1] + s * off[0] + c * off[1],
                position_m[2] + off[2],
            ]
        )

    def _host_scan(self, obs: Observation) -> tuple:
        """(position (3,) float64, yaw, panorama spec, finite points (n, 3), n, points padded
        to their bucket (P, 3) float32, valid (P,), T_world_camera (4, 4)) of one observation;
        sets ``T_world_camera``. ValueError on a non-finite pose."""
        pos = np.asarray(obs.pose.position_m, np.float64)
        yaw = float(obs.pose.yaw_rad)
        if pos.shape != (3,) or not np.all(np.isfinite(pos)) or not math.isfinite(yaw):
            raise ValueError(f"observation pose must be finite, got {pos}, {yaw}")
        spec = self._pano_spec(np.asarray(obs.panorama_mask))
        pts = np.asarray(obs.points_world, np.float32).reshape(-1, 3)
        finite = np.all(np.isfinite(pts), axis=1)
        pts = pts[finite]
        n = pts.shape[0]
        p = _bucket(max(n, 1), self.config.point_buckets)
        pad = np.zeros((p, 3), np.float32)
        pad[:n] = pts
        valid = np.zeros(p, bool)
        valid[:n] = True
        T = obs.T_world_camera
        if T is None:
            T = pano.camera_pose_world(self.camera, jnp.asarray(pos, jnp.float32), yaw)
        T = jnp.asarray(T, jnp.float32)
        self.T_world_camera = np.asarray(T, np.float64)  # (4, 4) this panorama's camera pose
        return pos, yaw, spec, pts, n, pad, valid, T

    def _prepare(self, obs: Observation, octomap: bool | None = None) -> dict[str, Any]:
        """Host side of one observation: validation, padding, the panorama spec and pose.
        ``octomap``: whether the scan goes into the octomap (None: every ``scan_stride``-th
        scan with points; the warm-up forces it off to compile a scan without rays)."""
        pos, yaw, spec, pts, n, pad, valid, T = self._host_scan(obs)
        if octomap is None:
            octomap = self.n_scans % max(1, self.config.scan_stride) == 0
        integrate = bool(octomap) and n > 0
        return {"pos": pos, "yaw": yaw, "spec": spec, "pts": pts, "n": n, "pad": pad,
                "valid": valid, "T": T, "integrate": integrate}  # fmt: skip

    def _step_spec(self, pano_spec: pano.PanoramaSpec) -> mapstep.MapStepSpec:
        return mapstep.MapStepSpec(
            octomap=self.octomap_spec, pano=pano_spec, roadmap=self.roadmap.spec,
            esdf=self.esdf.spec, band_m=self.band_m, local_shape=self.local_shape,
            factor=self.factor, n_classes=self.n_classes,
            n_candidates=self.roadmap.n_candidates,
        )  # fmt: skip

    def _steps(self, pano_spec: pano.PanoramaSpec) -> tuple[Callable, Callable]:
        """(jitted map step, jitted ESDF refresh) for this panorama size (built once)."""
        if self._step_fns is None or self._step_fns[0] != pano_spec:
            spec = self._step_spec(pano_spec)
            step_k, refresh_k = (self._step_kernels.get(k) for k in ("map_step", "esdf_refresh"))
            if step_k is not None:  # a bundle's exported step: (spec, params, state, scan)
                step = functools.partial(step_k, spec)
            else:
                step = mapstep.make_map_step(spec, donate=True)
            if refresh_k is not None:
                refresh = functools.partial(refresh_k, spec)
            else:
                refresh = functools.partial(jax.jit(mapstep.esdf_refresh, static_argnums=0), spec)
            self._step_fns = (pano_spec, step, refresh)
        return self._step_fns[1], self._step_fns[2]

    def map_state(self) -> mapstep.MapState:
        """The maps as one :class:`~get_jax.search.mapstep.MapState` pytree (device arrays)."""
        return mapstep.MapState(
            octomap=self.octomap.state,
            roadmap=self.roadmap.state,
            key=self.roadmap._key,
            esdf=self.esdf.window,
            global_grid=self._global_dev,
            local_values=self._local_dev[0],
            local_origin_xy_m=self._local_dev[1],
        )

    def _set_state(self, st: mapstep.MapState) -> None:
        """Adopt a MapState (the holders' views follow; host copies are made on demand)."""
        self.octomap.state = st.octomap
        self.roadmap.state = st.roadmap
        self.roadmap._key = st.key
        self._set_2d(st)

    def _set_2d(self, st: mapstep.MapState) -> None:
        """Adopt the ESDF window, the global grid and the local window of ``st``."""
        self.esdf.window = st.esdf
        self._global_dev = st.global_grid
        self._global_host = None
        self._local_dev = (st.local_values, st.local_origin_xy_m)
        vals, origin = jax.device_get((st.local_values, st.local_origin_xy_m))
        self.local = Grid2D(np.asarray(vals), np.asarray(origin, np.float64), self.resolution_m)

    def _scan_input(self, prep: dict[str, Any], force_esdf: bool = False) -> mapstep.ScanInput:
        rays = order = None
        if prep.get("integrate"):
            origin = self.lidar_origin_world(prep["pos"], prep["yaw"])
            rays, _, order = om.prepare_scan(self.octomap_spec, self.octomap.params, prep["pts"],
                                             origin, return_order=True)  # fmt: skip
        center, cell0 = self._local_center(prep["pos"][:2])
        return mapstep.ScanInput(
            rays=rays,
            order=order,
            points=prep["pad"],
            valid=prep["valid"],
            mask=np.asarray(prep["mask"], np.int32),
            T_world_camera=prep["T"],
            position_m=np.asarray(prep["pos"], np.float32),
            yaw_rad=np.float32(prep["yaw"]),
            local_center_xy_m=np.asarray(center, np.float32),
            global_cell0=np.asarray(cell0 // self.factor, np.int32),
            force_esdf=np.bool_(force_esdf),
        )

    def integrate(self, obs: Observation) -> SegmentObservation:
        """Run steps 1-7 of the module docstring for one observation (one jitted
        :func:`~get_jax.search.mapstep.map_step`; with replaced kernels the chain of them);
        returns this scan's per-segment inputs (also kept as ``self.segments``)."""
        return self._integrate(obs)

    def _integrate(self, obs: Observation, octomap: bool | None = None) -> SegmentObservation:
        if self._is_snapshot:
            raise RuntimeError("a map snapshot does not integrate scans (its live map does)")
        if self._chain:
            return self._integrate_chain(obs)
        t0 = time.perf_counter()
        tm = self.timings_ms
        tm.clear()
        prep = self._prepare(obs, octomap)
        prep["mask"] = obs.panorama_mask
        scan = self._scan_input(prep)
        self.last_buckets = (len(prep["pad"]), 0 if scan.rays is None else scan.rays.real.shape[1])
        t1 = time.perf_counter()
        tm["map_prepare_ms"] = (t1 - t0) * 1e3  # host: validation, padding, float64 ray set-up
        step, _ = self._steps(prep["spec"])
        st, info = step(self.params, self.map_state(), scan)
        keys = ("class_histogram", "obstacle_distance_m", "cover_area_m2", "overlap_area_m2",
                "segment_yaw_rad", "octomap_error")  # fmt: skip
        got = jax.device_get({k: info[k] for k in keys})
        t2 = time.perf_counter()
        tm["map_step_ms"] = (t2 - t1) * 1e3  # the one jitted step (device), to its results
        self._set_state(st)
        if prep["integrate"] and int(got["octomap_error"]):
            msg = om.error_message(self.octomap_spec, int(got["octomap_error"]),
                                   int(info["n_touched_blocks"]))  # fmt: skip
            self._note_refused(msg)
        self.n_scans += 1
        advisory = AdvisoryInputs.of(
            obstacle_distance_m=np.asarray(got["obstacle_distance_m"], np.float32),
            cover_area_m2=np.asarray(got["cover_area_m2"], np.float32),
            overlap_area_m2=np.asarray(got["overlap_area_m2"], np.float32),
            segment_yaw_rad=np.asarray(got["segment_yaw_rad"], np.float32),
        )
        self.segments = SegmentObservation(advisory, np.asarray(got["class_histogram"], np.float32))
        tm["perception_ms"] = (time.perf_counter() - t0) * 1e3  # the whole map step, host too
        self._labels_cache = None
        return self.segments

    def _note_refused(self, why: str) -> None:
        self.n_scans_refused += 1
        if self.n_scans_refused == 1:
            log.warning("octomap: %s; the search goes on without this scan's update "
                        "(counted as octomap_scans_refused)", why)  # fmt: skip

    def _integrate_chain(self, obs: Observation) -> SegmentObservation:
        """Steps 1-7 as a chain of separately jitted (replaceable) kernels: the path of a map
        stack built with ``kernels`` (a bundle's exported ones). Same results as the map step."""
        t0 = time.perf_counter()
        tm = self.timings_ms
        pos, yaw, spec, pts, n, pad, valid, T = self._host_scan(obs)
        mask = jnp.asarray(obs.panorama_mask, jnp.int32)
        labels = self._label_points(spec, T, pad, valid, mask, self.pano_params)
        labels.block_until_ready()  # the paper's Table 3 times labelling on its own
        t_label = time.perf_counter()
        tm["label_points_ms"] = (t_label - t0) * 1e3
        hist = self._segment_class_histogram(spec, mask, self.n_classes)
        advisory = segment_inputs.scan_inputs(
            spec, self.pano_params, self.roadmap, pos, yaw, pad, valid, self._band_z,
            self._segment_obstacle_distance, self._segment_areas,
        )  # fmt: skip
        hist, labels = jax.device_get((hist, labels))
        self.segments = SegmentObservation(advisory, np.asarray(hist, np.float32))
        t1 = time.perf_counter()
        tm["segment_stats_ms"] = (t1 - t_label) * 1e3  # per segment: class histograms, d_i, areas
        tm["perception_ms"] = (t1 - t0) * 1e3
        if self.n_scans % max(1, self.config.scan_stride) == 0 and n > 0:
            origin = self.lidar_origin_world(pos, yaw)
            try:
                self._octomap_insert(self.octomap, pts, origin, np.asarray(labels[:n], np.int32))
            except om.OctoMapError as exc:  # refused whole: the map is as it was
                self._note_refused(str(exc))
        self.n_scans += 1
        t2 = time.perf_counter()
        tm["octomap_ms"] = (t2 - t1) * 1e3
        self.refresh_local(pos[:2])
        t3 = time.perf_counter()
        tm["projection_ms"] = (t3 - t2) * 1e3
        self._roadmap_update(self.roadmap, self.local, pos[:2])
        t4 = time.perf_counter()
        tm["roadmap_ms"] = (t4 - t3) * 1e3
        self._esdf_update(self.esdf, self.local, pos[:2])
        tm["esdf_ms"] = (time.perf_counter() - t4) * 1e3
        self._labels_cache = None
        return self.segments

    def refresh_local(self, robot_xy_m: np.ndarray) -> Grid2D:
        """Re-project the local window around ``robot_xy_m`` and write it into the global grid."""
        center, cell0 = self._local_center(np.asarray(robot_xy_m, np.float64))
        g = self._obstacle_jit(self.octomap.state, jnp.asarray(center, jnp.float32))
        vals = np.asarray(g.values)
        self.local = Grid2D(vals, np.asarray(g.origin_xy_m, np.float64), self.resolution_m)
        f = self.factor
        if f > 1:
            sx, sy = vals.shape[0] // f, vals.shape[1] // f
            v = vals[: sx * f, : sy * f].reshape(sx, f, sy, f)
            occ = (v == OCCUPIED).any(axis=(1, 3))
            fre = (v == FREE).any(axis=(1, 3))
            coarse = np.where(occ, OCCUPIED, np.where(fre, FREE, UNKNOWN)).astype(np.int8)
        else:
            coarse = vals
        gc0 = cell0 // f  # octomap origin == global origin, so cells line up
        glob = np.array(self.global_values)
        gx, gy = glob.shape
        x0, y0 = max(gc0[0], 0), max(gc0[1], 0)
        x1 = min(gc0[0] + coarse.shape[0], gx)
        y1 = min(gc0[1] + coarse.shape[1], gy)
        if x1 > x0 and y1 > y0:
            src = coarse[x0 - gc0[0] : x1 - gc0[0], y0 - gc0[1] : y1 - gc0[1]]
            dst = glob[x0:x1, y0:y1]
            # keep what the window does not know (its unknown cells) from earlier scans
            glob[x0:x1, y0:y1] = np.where(src == UNKNOWN, dst, src)
        self._global_dev = jnp.asarray(glob)
        self._global_host = None
        self._local_dev = (jnp.asarray(vals), jnp.asarray(g.origin_xy_m, jnp.float32))
        return self.local

    def rebuild_esdf(self, robot_xy_m: np.ndarray) -> None:
        """Force a fresh projection and ESDF (dynamic obstacles, a blocked robot)."""
        if not self._chain and self.pano_spec is not None:
            xy = finite_xy(robot_xy_m)
            center, cell0 = self._local_center(xy)
            _, refresh = self._steps(self.pano_spec)
            scan = mapstep.ScanInput(
                rays=None, order=None, points=np.zeros((1, 3), np.float32),
                valid=np.zeros(1, bool), mask=np.zeros((1, 1), np.int32),
                T_world_camera=np.eye(4, dtype=np.float32),
                position_m=np.asarray([xy[0], xy[1], 0.0], np.float32), yaw_rad=np.float32(0),
                local_center_xy_m=np.asarray(center, np.float32),
                global_cell0=np.asarray(cell0 // self.factor, np.int32),
                force_esdf=np.bool_(True),
            )  # fmt: skip
            with self.octomap_lock:  # the octomap may be a live map's (a snapshot's reader)
                st = refresh(self.params, self.map_state(), scan)
            self._set_2d(st)
            return
        self.refresh_local(robot_xy_m)
        self._esdf_update(self.esdf, self.local, np.asarray(robot_xy_m, np.float64), force=True)

    def warmup_scans(self) -> list[tuple[int, int]]:
        """The (point bucket, octomap ray bucket) pairs a scan can need: every point bucket
        with every ray bucket its used rays can fall in, and ray bucket 0 (the octomap skipped)
        for an empty scan (the smallest point bucket) or, with ``scan_stride`` > 1, for every
        point bucket."""
        pairs, rb = [], list(self.octomap_spec.buckets)
        buckets = [int(p) for p in self.config.point_buckets]
        for p in buckets:
            if p == min(buckets) or self.config.scan_stride > 1:
                pairs.append((int(p), 0))
            for i, b in enumerate(rb):
                if (rb[i - 1] if i else 0) < p:
                    pairs.append((int(p), int(b)))
        return pairs

    def warmup(self, panorama_hw: tuple[int, int]) -> dict[str, Any]:
        """Compile (or load from the persistent cache) the map step for every bucket pair of
        :meth:`warmup_scans` and the ESDF refresh, by integrating synthetic scans into a copy
        of the maps; the maps are as they were afterwards. ``panorama_hw`` (H, W) of the masks.
        Returns ``{"pairs": [...], "seconds": s}``."""
        t0 = time.perf_counter()
        h, w = (int(v) for v in panorama_hw)
        saved_state = jax.block_until_ready(
            jax.tree.map(lambda x: jnp.array(x, copy=True), self.map_state())
        )
        saved = (self.n_scans, self.n_scans_refused, self.segments, self.T_world_camera,
                 self.local, dict(self.timings_ms), self.last_buckets)  # fmt: skip
        lo = self.world_origin_xy_m
        center = lo + 0.5 * self.world_size_xy_m
        pose = Pose(np.array([center[0], center[1], 0.0]), 0.0)
        sensor = self.lidar_origin_world(pose.position_m, 0.0).astype(np.float32)
        rng = np.random.default_rng(0)
        pairs = self.warmup_scans()
        try:
            for p, b in pairs:
                # p points (point bucket p), m of them rays (ray bucket b: m in (b', b], m <= p,
                # see warmup_scans); the other p - m lie at the sensor, which casts no ray.
                # b == 0: a scan that skips the octomap (scan_stride, or no points).
                m = min(p, b) if b else p
                az = rng.uniform(-np.pi, np.pi, m)
                r = rng.uniform(2.0, 6.0, m)
                ring = np.stack([center[0] + r * np.cos(az), center[1] + r * np.sin(az),
                                 rng.uniform(0.0, 2.0, m)], -1).astype(np.float32)  # fmt: skip
                pts = np.concatenate([ring, np.repeat(sensor[None], p - m, 0)])
                obs = Observation(
                    time_s=0.0, pose=pose, points_world=pts,
                    panorama_rgb=np.zeros((h, w, 3), np.uint8),
                    panorama_mask=np.zeros((h, w), np.int32),
                )  # fmt: skip
                self._integrate(obs, octomap=b > 0)
                if not self._chain and self.last_buckets != (p, b):
                    raise RuntimeError(f"warmup: a synthetic scan for the bucket pair {(p, b)} "
                                       f"ran as {self.last_buckets}")  # fmt: skip
                if p == self.config.point_buckets[0] and b == 0:
                    self.rebuild_esdf(center)
        finally:
            self._set_state(saved_state)
            (self.n_scans, self.n_scans_refused, self.segments, self.T_world_camera, self.local,
             self.timings_ms, self.last_buckets) = saved  # fmt: skip
            self._labels_cache = None
        return {"pairs": pairs, "seconds": time.perf_counter() - t0}

    def snapshot(self, octomap_lock: Any) -> MapStack:
        """A consistent copy of the maps for a reader on another thread (the robot runtime's
        decision worker) while this map stack goes on integrating scans.

        Call it while no scan is being integrated (under the lock the integrating thread
        holds, ``octomap_lock``). The copy has its own device copies of the roadmap (and its
        PRNG key), the ESDF window, the global grid and the local window, and this scan's
        per-segment inputs and camera pose; it shares the octomap holder (its block pool is
        too large to copy per decision) and reads it under ``octomap_lock``, so an octomap
        query (the label map) may see a few scans more than the 2-D maps. The copy must not
        ``integrate``."""

        def dup(tree: Any) -> Any:
            return jax.block_until_ready(jax.tree.map(lambda x: jnp.array(x, copy=True), tree))

        snap = copy.copy(self)
        snap.roadmap = copy.copy(self.roadmap)
        snap.roadmap.state, snap.roadmap._key = dup((self.roadmap.state, self.roadmap._key))
        snap.esdf = copy.copy(self.esdf)
        snap.esdf.window = dup(self.esdf.window)
        snap._global_dev, snap._local_dev = dup((self._global_dev, self._local_dev))
        snap.timings_ms = dict(self.timings_ms)
        snap._labels_cache = None
        snap.octomap_lock = octomap_lock
        snap._is_snapshot = True
        return snap

    # ------------------------------------------------------------------ queries
    def explored_fraction(self) -> float:
        """Explored share of the known-free global cells (roadmap explored raster)."""
        return float(self._frac_jit(self.map_state()))

    def explored_area_m2(self) -> float:
        """Area of the roadmap's explored raster, m²."""
        n = int(np.count_nonzero(np.asarray(self.roadmap.state.explored)))
        return n * self.global_resolution_m**2

    def unexplored_regions(self, min_area_m2: float = 4.0, max_regions: int = 64) -> dict:
        return rm.unexplored_regions(
            self.roadmap.spec, self.roadmap.state, self.global_values == FREE, min_area_m2,
            max_regions,
        )  # fmt: skip

    def label_grid(self) -> Grid2D:
        """Top-down label map of the whole octomap (class of the highest occupied voxel, -1
        none), at the octomap resolution; cached until the next scan."""
        if self._labels_cache is not None and self._labels_cache[0] == self.n_scans:
            return self._labels_cache[1]
        if self._label_full is None:
            spec, params = self.octomap_spec, self.octomap.params  # not self (see __init__)
            self._label_full = jax.jit(lambda state: oq.label_map(spec, params, state))
        with self.octomap_lock:  # a snapshot reads its live map's octomap
            g = self._label_full(self.octomap.state)
            grid = Grid2D(np.asarray(g.values), np.asarray(g.origin_xy_m, np.float64),
                          g.resolution_m)  # fmt: skip
        self._labels_cache = (self.n_scans, grid)
        return grid

    def labelled_regions(self, class_name: str, min_cells: int = 4) -> list[oq.Region]:
        """Connected regions of the top-down label map carrying ``class_name`` (largest first)."""
        k = self.class_id(class_name)
        if k < 0:
            return []
        return oq.labelled_regions(self.label_grid(), k, min_cells=min_cells)

    def clearance_grid(self) -> Grid2D:
        """The ESDF window as a Grid2D of distances (m) for ``LocalTargetPlanner``."""
        w = self.esdf.window
        return Grid2D(w.distance_m, w.origin_xy_m, self.esdf.spec.resolution_m)

    def local_jax(self) -> Grid2D:
        """The local window with device arrays (for jitted consumers)."""
        assert self.local is not None, "integrate() an observation first"
        return Grid2D(
            jnp.asarray(self.local.values),
            jnp.asarray(self.local.origin_xy_m, jnp.float32),
            self.resolution_m,
        )
