"""The map stack shared by GET and every baseline: perception -> octomap -> roadmap -> ESDF.

Per observation (:meth:`MapStack.integrate`, DESIGN §3):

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

Sizing from the world. The octomap's ``origin_m``/``extent_m`` and the roadmap's explored raster
are fitted to the world rectangle the runner hands in (a robot knows the area it may search);
the octomap's ``window_blocks`` is sized to the ray cut ``max_range_m``; the ESDF window takes
the octomap resolution and ``local_window_m``. Everything else comes from the config groups.

Replaceable kernels. ``MapStack(..., kernels={...})`` swaps the per-cycle kernels for
callables with the same signatures (the robot runtime passes ``get_jax.runtime.bundle``'s
``jax.export``-ed ones); keys of :data:`KERNEL_NAMES`, absent keys keep the in-process kernel:
``label_points``, ``segment_obstacle_distance``, ``segment_class_histogram`` (as in
``perception.panorama``), ``octomap_insert`` (as the unbound ``SemanticOctoMap.insert``),
``esdf_update`` (as the unbound ``EsdfMap.update``), ``segment_areas`` (as
``dout.segment_inputs.segment_areas``), ``roadmap_update`` (as the unbound ``Roadmap.update``)
and ``obstacle_map``
(``(octomap state, center_xy_m (2,) float32) -> Grid2D``, the local window of step 4). Keys of
:data:`OTHER_KERNELS` (a bundle's advisory ``evaluate``) are accepted and left to their users.

Grids are indexed ``[ix, iy]`` (axis 0 = world x); a cell's centre is
``origin_xy_m + (index + 0.5) * resolution_m``.
"""

from __future__ import annotations

import dataclasses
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
from get_jax.mapping import esdf as esdf_mod
from get_jax.mapping import octomap as om
from get_jax.mapping import octomap_query as oq
from get_jax.mapping import roadmap as rm
from get_jax.mapping.grid2d import FREE, OCCUPIED, UNKNOWN, Grid2D
from get_jax.perception import panorama as pano
from get_jax.types import Observation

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
    "label_points",
    "segment_obstacle_distance",
    "segment_class_histogram",
    "octomap_insert",
    "esdf_update",
    "obstacle_map",
    "segment_areas",
    "roadmap_update",
)
OTHER_KERNELS = ("evaluate",)  # bundle kernels the map stack does not run


def _bucket(n: int, buckets: Sequence[int]) -> int:
    for b in buckets:
        if n <= b:
            return int(b)
    raise ValueError(f"scan of {n} points is larger than the largest bucket {buckets[-1]}")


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
        # roadmap + explored raster on the global lattice
        rspec, rparams = rm.config_to_spec_params(cfg["roadmap"])
        self.global_origin_xy_m = np.array(origin[:2], np.float64)
        gshape = (
            int(math.ceil(extent[0] / g - 1e-9)),
            int(math.ceil(extent[1] / g - 1e-9)),
        )
        rspec = dataclasses.replace(rspec, explored_size_cells=gshape, explored_resolution_m=g)
        self.roadmap = rm.Roadmap(rspec, rparams, self.global_origin_xy_m, seed=seed)
        self.global_values = np.full(gshape, UNKNOWN, np.int8)
        self.global_resolution_m = g
        self.band_m = (float(c.band_m[0]), float(c.band_m[1]))
        self._band_z = np.asarray(self.band_m, np.float32)
        self.local: Grid2D | None = None
        self.segments: SegmentObservation | None = None
        self.n_scans = 0
        self.n_scans_refused = 0  # scans the octomap refused (block pool full): not integrated
        self.timings_ms: dict[str, float] = {}
        self._obstacle_jit = kernels.get("obstacle_map") or jax.jit(
            lambda state, center: oq.obstacle_map(
                self.octomap_spec, self.octomap.params, state, self.band_m, center, self.local_shape
            )
        )
        self._label_full: Any = None
        self._labels_cache: tuple[int, Grid2D] | None = None

    # ------------------------------------------------------------------ geometry
    @property
    def n_classes(self) -> int:
        return len(self.class_names)

    def class_id(self, name: str) -> int:
        return self.class_names.index(name) if name in self.class_names else -1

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

    def integrate(self, obs: Observation) -> SegmentObservation:
        """Run steps 1-7 of the module docstring for one observation; returns this scan's
        per-segment inputs (also kept as ``self.segments``)."""
        t0 = time.perf_counter()
        tm = self.timings_ms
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
        tm["segment_stats_ms"] = (t1 - t_label) * 1e3  # semantic match: histograms, d_i, areas
        tm["perception_ms"] = (t1 - t0) * 1e3
        if self.n_scans % max(1, self.config.scan_stride) == 0 and n > 0:
            origin = self.lidar_origin_world(pos, yaw)
            try:
                self._octomap_insert(self.octomap, pts, origin, np.asarray(labels[:n], np.int32))
            except om.OctoMapError as exc:  # refused whole: the map is as it was
                self.n_scans_refused += 1
                if self.n_scans_refused == 1:
                    log.warning("octomap: %s; the search goes on without this scan's update "
                                "(counted as octomap_scans_refused)", exc)  # fmt: skip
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
        gx, gy = self.global_values.shape
        x0, y0 = max(gc0[0], 0), max(gc0[1], 0)
        x1 = min(gc0[0] + coarse.shape[0], gx)
        y1 = min(gc0[1] + coarse.shape[1], gy)
        if x1 > x0 and y1 > y0:
            src = coarse[x0 - gc0[0] : x1 - gc0[0], y0 - gc0[1] : y1 - gc0[1]]
            dst = self.global_values[x0:x1, y0:y1]
            # keep what the window does not know (its unknown cells) from earlier scans
            self.global_values[x0:x1, y0:y1] = np.where(src == UNKNOWN, dst, src)
        return self.local

    def rebuild_esdf(self, robot_xy_m: np.ndarray) -> None:
        """Force a fresh projection and ESDF (dynamic obstacles, a blocked robot)."""
        self.refresh_local(robot_xy_m)
        self._esdf_update(self.esdf, self.local, np.asarray(robot_xy_m, np.float64), force=True)

    # ------------------------------------------------------------------ queries
    def explored_fraction(self) -> float:
        """Explored share of the known-free global cells (roadmap explored raster)."""
        known_free = jnp.asarray(self.global_values == FREE)
        return float(rm.explored_fraction(self.roadmap.state, known_free))

    def explored_area_m2(self) -> float:
        """Area of the roadmap's explored raster, m²."""
        n = int(np.count_nonzero(np.asarray(self.roadmap.state.explored)))
        return n * self.global_resolution_m**2

    def known_area_m2(self) -> float:
        """Area of the global 2-D grid's known (free or occupied) cells, m²: what the LiDAR has
        mapped so far (driving over mapped ground adds nothing)."""
        return int(np.count_nonzero(self.global_values != UNKNOWN)) * self.global_resolution_m**2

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
            self._label_full = jax.jit(
                lambda state: oq.label_map(self.octomap_spec, self.octomap.params, state)
            )
        g = self._label_full(self.octomap.state)
        grid = Grid2D(np.asarray(g.values), np.asarray(g.origin_xy_m, np.float64), g.resolution_m)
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
