"""The export bundle: the per-cycle kernels serialised with ``jax.export``, plus the resolved
config, the world rectangle, the task maps and a manifest (issue 8 §4).

Layout of a bundle folder::

  manifest.json                      versions, platforms, buckets, specs, kernel shapes, sha256s
  config.json                        the resolved main-job config (a plain dict)
  world.json                         {origin_xy_m, size_m, class_names, identify_range_m,
                                      success_radius_m}
  task_maps.json                     a copy of the task-map store (only if one was given)
  kernels/<name>__<bucket>.jaxexport one serialised ``jax.export.Exported`` per kernel and bucket
                                     (``<name>.jaxexport`` for kernels without point input;
                                     ``<name>@<platform>.jaxexport`` for one exported per platform)

Exported kernels (their call signatures in :attr:`Bundle.kernels` equal the in-process
functions they replace, so ``make_agent(..., kernels=bundle.kernels)`` runs on them; see
``get_jax.search.mapstack``):

- ``map_step`` (per (point bucket, ray bucket) pair, ``MapStack.warmup_scans``; the manifest's
  ``bucket`` is :func:`step_bucket` = points x 10^6 + rays) as
  ``search.mapstep.map_step(spec, params, state, scan) -> (state, info)``: the one map step the
  map stack runs per scan (float64 inside, the state donated). With it in the kernels the map
  stack runs the bundle's step; the per-stage kernels below stay exported for callers of the
  single stages (and a map stack given only those runs them as a chain);
- ``esdf_refresh`` as ``search.mapstep.esdf_refresh`` (a blocked robot's forced rebuild);
- ``label_points`` (per ``search.map.point_buckets``) as ``perception.panorama.label_points``;
- ``segment_obstacle_distance`` (per point bucket) as ``panorama.segment_obstacle_distance``;
- ``segment_class_histogram`` as ``panorama.segment_class_histogram`` (K = the world's classes);
- ``octomap_insert`` (per ``octomap.spec.buckets``, float64 inside, state pytree in and out) as
  the unbound ``SemanticOctoMap.insert(octomap, points_world, origin_world, labels, valid)``;
  the host ray set-up (``octomap.prepare_scan``, NumPy) runs in-process; the map's state is
  donated, as in-process (``octomap.state`` is replaced, the old arrays are invalid);
- ``esdf_update`` (the ESDF window build) as the unbound ``EsdfMap.update(esdf_map, grid,
  robot_xy_m, force)``; the rebuild test (``esdf.needs_rebuild``) runs in-process;
- ``obstacle_map``: ``(octomap state, center_xy_m (2,)) -> Grid2D``, the map stack's local
  obstacle window (octomap params and height band baked in from the config);
- ``segment_areas`` as ``dout.segment_inputs.segment_areas(roadmap, pano_spec, robot_xyz_m,
  yaw_rad, points_world, valid)`` (S_cover, S_overlap; exports ``scan_free_ranges`` per point
  bucket and ``segment_areas``, which takes the roadmap's explored raster);
- ``roadmap_update`` as the unbound ``Roadmap.update(roadmap, grid, robot_xy_m)`` (exports
  ``roadmap_candidates`` and ``roadmap_insert``; the key split runs in-process, the state is
  donated);
- ``evaluate`` as ``dout.evaluator.evaluate(spec, params, inputs) -> Ranking`` (the advisory
  evaluator's scoring and ranking, Eq. merge_criteria); its arguments follow the config's
  criteria table (the weights ``w (C,)``, the criteria's parameters, one array per input of
  ``advisory.table_inputs``); the manifest names the criteria, resolved in the registry on
  load.
- ``refine`` as ``planning.trajectory.refine(spec, params, esdf_spec, window,
  init_control_points (n_control, 2), dt_s, goal_xy_m (2,)) -> TrajectoryResult`` (the B-spline
  refinement on the ESDF window, the map stack's ``EsdfSpec``); exported once per platform
  (``refine@cpu``, ``refine@cuda``): lowered for several platforms at once, its L-BFGS dot
  products sit in per-platform branches and cpu computes other bits than the in-process jit;
- ``select_local_target`` as ``planning.local_target.select_local_target(spec, params, ranked
  (N,), theta_world_rad (N,), pose_xy_yaw (3,), known, clearance) -> LocalTarget`` (N = the
  panorama's segments; ``known`` the local window, int8 codes of the map stack's local shape
  and resolution; ``clearance`` the ESDF window's distances at its resolution; ranked as
  int32);
- the task map's GMM kernels on one layer of ``memory.spec.capacity`` slots (the layer's valid
  mask marks its components, so any count from 0 to the capacity runs on the one export):
  ``gmm_add_observation`` as ``memory.gmm.add_observation_jit(spec, params, gmm, position_m,
  size_m)``, ``gmm_fade`` as ``gmm.fade_jit(spec, params, gmm, searched)``,
  ``gmm_searched_components`` (per :data:`GMM_POINT_BUCKETS`) as
  ``gmm.searched_components_jit(gmm, points_m, radius_m)`` (the points padded with NaN rows,
  which it ignores) and ``gmm_log_density`` (per :data:`GMM_POINT_BUCKETS`) as
  ``gmm.log_density_jit(gmm, points_m)`` (float32; the points padded to a bucket, results
  cut back); more points than the largest bucket run in pieces of it. The manifest's
  ``specs.gmm`` is the store's ``GMMSpec``.

``search.factory.make_agent(..., kernels=bundle.kernels)`` hands the map stack its kernels,
the motion planner ``refine``, GET's reasoning search ``select_local_target`` and the task-map
store the ``gmm_*`` kernels; :meth:`SearchRuntime.from_bundle
<get_jax.runtime.loop.SearchRuntime.from_bundle>` builds its agent so. A bundle lacking any of
:data:`EXPORTS` is refused naming the missing ones.

Specs (and the grids' resolutions) are baked into each exported function (a call with
another spec raises ``ValueError`` naming both); Params and inputs are arguments, so swept
weights need no re-export. Point inputs must have a bucket's length (``jax.export`` rejects a
symbolic dimension of 0, hence fixed buckets with a validity mask). The exported functions
take and return flat tuples of arrays; the wrappers rebuild the pytrees from ``get_jax``'s own
dataclasses, which is why the major.minor version of ``get_jax`` must match.

Serialisation is for ``platforms`` (default cpu and cuda; cross-lowering for cuda works on a
CPU-only machine). :func:`load_bundle` needs neither Hydra nor the experiment code, checks the
format version (:data:`FORMAT_VERSION`), the other versions, every file's sha256 and the
manifest's own checksum, and refuses anything off with a :class:`BundleError`.
:func:`export_bundle` builds in a temporary folder beside ``out_dir`` and renames it into
place: a reader never sees a half-written bundle.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import os
import re
import shutil
import time
import typing
import uuid
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import jaxlib
import numpy as np
from jax import export as jax_export

import get_jax
from get_jax.dout import evaluator as ev
from get_jax.dout import segment_inputs as si
from get_jax.geometry import finite_xy
from get_jax.io import atomic_write_bytes
from get_jax.mapping import esdf as esdf_mod
from get_jax.mapping import octomap as om
from get_jax.mapping import octomap_query as oq
from get_jax.mapping import roadmap as rm
from get_jax.mapping.grid2d import Grid2D
from get_jax.memory import gmm as G
from get_jax.memory.store import KERNEL_NAMES as TASK_MAP_KERNELS
from get_jax.perception import panorama as pano
from get_jax.planning import local_target as lt
from get_jax.planning import trajectory as traj
from get_jax.search import mapstep
from get_jax.search.mapstack import KERNEL_NAMES, OTHER_KERNELS

FORMAT = "get_jax.bundle"
# the version of the bundle's layout and of its exports' argument lists: load_bundle refuses any
# other by name (5: the octomap state's two-level index; a bundle without refine,
# select_local_target and the gmm_* kernels is older than 4)
FORMAT_VERSION = 5
MANIFEST = "manifest.json"
KERNEL_DIR = "kernels"
# the callables of Bundle.kernels: the map stack's per-cycle kernels, the evaluator's, the
# planner's and the task map's (mapstack.OTHER_KERNELS)
KERNELS = KERNEL_NAMES + OTHER_KERNELS
EXPORTS = (  # the exported functions behind them (files kernels/<export>[__<bucket>])
    "map_step",
    "esdf_refresh",
    "label_points",
    "segment_obstacle_distance",
    "segment_class_histogram",
    "octomap_insert",
    "esdf_update",
    "obstacle_map",
    "scan_free_ranges",
    "segment_areas",
    "roadmap_candidates",
    "roadmap_insert",
    "evaluate",
    "refine",
    "select_local_target",
    *TASK_MAP_KERNELS,
)
# point buckets of gmm_log_density and gmm_searched_components (larger inputs run in pieces of
# the largest); the component axis is the layer's capacity (GMMSpec.capacity, a valid mask)
GMM_POINT_BUCKETS = (64, 4096)
OCTOMAP_AUX = ("n_touched_blocks", "n_new_blocks", "n_pruned_blocks")
DEFAULT_PLATFORMS = ("cpu", "cuda")
Platform = typing.Literal["cpu", "cuda", "rocm", "tpu"]  # jax.export's lowering platforms
_F32 = jnp.float32


@dataclasses.dataclass(frozen=True, kw_only=True)
class ExportConfig:
    """``export``: the options of ``get-export`` (``configs/get_export.yaml``); paths are
    relative to the directory ``get-export`` was started in."""

    out: str  # the bundle folder (required; written atomically)
    platforms: tuple[Platform, ...] = DEFAULT_PLATFORMS  # lowering platforms (distinct)
    world: str | None = None  # world JSON (check_world); null: the scene's rectangle
    task_maps: str | None = None  # a task-map store (task_maps.json) to copy into the bundle
    overwrite: bool = False  # replace an existing bundle folder (export_bundle checks the rest)


class BundleError(RuntimeError):
    """A bundle that cannot be used: missing files, bad checksum, incompatible version,
    platform not in the bundle, or an export that could not be written."""


@dataclasses.dataclass(frozen=True)
class Bundle:
    """A loaded bundle (:func:`load_bundle`)."""

    path: Path  # the bundle folder
    manifest: dict  # manifest.json
    config: dict  # the resolved main-job config (config.json)
    world: dict  # origin_xy_m [x, y], size_m [sx, sy], class_names, identify/success radii
    task_maps_path: Path | None  # task_maps.json inside the bundle, or None
    kernels: dict[str, Callable]  # name -> callable with the in-process signature (module doc)
    platform: str = "cpu"  # the platform the kernels run on


# ------------------------------------------------------------------------------ helpers


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _canonical(obj: Any) -> bytes:
    return json.dumps(obj, sort_keys=True, separators=(",", ":")).encode("utf-8")


def manifest_checksum(manifest: Mapping[str, Any]) -> str:
    """sha256 of the manifest's canonical JSON without its ``manifest_sha256`` entry."""
    return _sha256(_canonical({k: v for k, v in manifest.items() if k != "manifest_sha256"}))


def _major_minor(version: str) -> tuple[int, int]:
    m = re.match(r"^(\d+)\.(\d+)", str(version))
    if m is None:
        raise BundleError(f"unreadable version {version!r}")
    return int(m.group(1)), int(m.group(2))


def _spec_to_dict(spec: Any) -> dict:
    return {f.name: getattr(spec, f.name) for f in dataclasses.fields(spec)}


def _spec_from_dict(cls: type, d: Mapping[str, Any]) -> Any:
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


def _aval_list(avals: Sequence[Any]) -> list[dict]:
    return [{"shape": [int(s) for s in a.shape], "dtype": str(a.dtype)} for a in avals]


def _sds(shape: Sequence[int], dtype: Any) -> jax.ShapeDtypeStruct:
    return jax.ShapeDtypeStruct(tuple(int(s) for s in shape), jnp.dtype(dtype))


def _leaf_sds(tree: Any) -> list[jax.ShapeDtypeStruct]:
    return [_sds(np.shape(x), np.asarray(x).dtype) for x in jax.tree.leaves(tree)]


def _f32_leaves(tree: Any) -> list[np.ndarray]:
    return [np.asarray(x, np.float32) for x in jax.tree.leaves(tree)]


def _file_name(kernel: str, bucket: int | None, platform: str | None = None) -> str:
    stem = kernel if bucket is None else f"{kernel}__{int(bucket)}"
    return f"{KERNEL_DIR}/{stem}{'' if platform is None else '@' + platform}.jaxexport"


def _panorama_px(cfg: Mapping[str, Any]) -> tuple[int, int]:
    """(W, H) of the panorama masks: the ``sensor.camera`` the masks come from when the config
    has one, else ``perception.spec``."""
    cam = ((cfg.get("sensor") or {}).get("camera")) or {}
    if "width_px" in cam and "height_px" in cam:
        return int(cam["width_px"]), int(cam["height_px"])
    spec = cfg["perception"]["spec"]
    return int(spec["width_px"]), int(spec["height_px"])


def _plain_config(cfg: Any) -> dict:
    """A plain, JSON-serialisable dict of the (resolved) config."""
    try:  # a DictConfig from Hydra; omegaconf is only needed on the export side
        from omegaconf import DictConfig, OmegaConf

        if isinstance(cfg, DictConfig):
            cfg = OmegaConf.to_container(cfg, resolve=True)
    except ImportError:  # pragma: no cover
        pass
    if not isinstance(cfg, Mapping):
        raise BundleError(f"cfg must be a mapping (the resolved config), got {type(cfg).__name__}")
    try:
        return json.loads(json.dumps(cfg))
    except (TypeError, ValueError) as exc:
        raise BundleError(f"the config is not JSON-serialisable: {exc}") from exc


def check_world(world: Mapping[str, Any]) -> dict:
    """The world rectangle as a plain dict, or ValueError naming the bad entry."""
    w = dict(world)
    missing = [k for k in ("origin_xy_m", "size_m", "class_names") if k not in w]
    if missing:
        raise ValueError(f"world lacks {missing}; needs origin_xy_m, size_m, class_names")
    origin = [float(x) for x in np.asarray(w["origin_xy_m"], np.float64).reshape(-1)]
    size = [float(x) for x in np.asarray(w["size_m"], np.float64).reshape(-1)]
    if len(origin) != 2 or not all(math.isfinite(x) for x in origin):
        raise ValueError(f"world.origin_xy_m must be 2 finite numbers, got {w['origin_xy_m']!r}")
    if len(size) != 2 or not all(math.isfinite(x) and x > 0 for x in size):
        raise ValueError(f"world.size_m must be 2 positive numbers, got {w['size_m']!r}")
    names = [str(n) for n in w["class_names"]]
    if not names or len(set(names)) != len(names):
        raise ValueError(f"world.class_names must be distinct and non-empty, got {names}")
    out = {"origin_xy_m": origin, "size_m": size, "class_names": names}
    for k in ("identify_range_m", "success_radius_m"):
        v = w.get(k)
        if v is not None and not (math.isfinite(float(v)) and float(v) > 0):
            raise ValueError(f"world.{k} must be a positive number or None, got {v!r}")
        out[k] = None if v is None else float(v)
    extra = sorted(set(w) - set(out))
    if extra:
        raise ValueError(f"unknown world keys {extra}")
    return out


def world_from_config(cfg: Mapping[str, Any]) -> dict:
    """The world rectangle of the config's simulated scene (the sim's worlds start at the
    origin): ``scene.size_x_m``/``size_y_m``, ``scene.class_names``, the detector's
    identification range and the scene's success radius."""
    scene = cfg["scene"]
    det = (cfg.get("sensor") or {}).get("detector") or {}
    return check_world(
        {
            "origin_xy_m": [0.0, 0.0],
            "size_m": [float(scene["size_x_m"]), float(scene["size_y_m"])],
            "class_names": list(scene["class_names"]),
            "identify_range_m": det.get("identify_range_m"),
            "success_radius_m": scene.get("success_radius_m"),
        }
    )


# ------------------------------------------------------------------------------ export


@dataclasses.dataclass(frozen=True)
class _KernelExport:
    name: str
    bucket: int | None
    fn: Callable  # flat arrays -> tuple of arrays
    args: list[jax.ShapeDtypeStruct]
    x64: bool = False
    donate: tuple[int, ...] = ()  # argument indices the caller gives up (a state updated in place)
    # one export per platform: a multi-platform lowering of it computes other bits on cpu
    per_platform: bool = False


def _kernel_exports(maps: Any, evaluator: ev.Evaluator, pano_spec: pano.PanoramaSpec) -> list:
    """What to export, built from a :class:`~get_jax.search.mapstack.MapStack` (its specs and
    params are exactly the runtime's)."""
    out: list[_KernelExport] = []
    pp = maps.pano_params
    pdef = jax.tree.structure(pp)
    n_pp = pdef.num_leaves
    pp_sds = [_sds((), _F32)] * n_pp
    h, w = pano_spec.height_px, pano_spec.width_px
    for p in maps.config.point_buckets:

        def label(T, pts, valid, mask, *leaves):
            params = jax.tree.unflatten(pdef, leaves)
            return (pano.label_points_kernel(pano_spec, T, pts, valid, mask, params),)

        def obstacle(*args):
            params = jax.tree.unflatten(pdef, args[:n_pp])
            pos, yaw, pts, valid, band = args[n_pp:]
            d = pano.segment_obstacle_distance_kernel(pano_spec, params, pos, yaw, pts, valid, band)
            return (d,)

        pts = [_sds((p, 3), _F32), _sds((p,), jnp.bool_)]
        out.append(
            _KernelExport(
                "label_points", p, label,
                [_sds((4, 4), _F32), *pts, _sds((h, w), jnp.int32), *pp_sds],
            )
        )  # fmt: skip
        out.append(
            _KernelExport(
                "segment_obstacle_distance", p, obstacle,
                [*pp_sds, _sds((2,), _F32), _sds((), _F32), *pts, _sds((2,), _F32)],
            )
        )  # fmt: skip
    k = maps.n_classes
    out.append(
        _KernelExport(
            "segment_class_histogram",
            None,
            lambda mask: (pano.segment_class_histogram_kernel(pano_spec, mask, k),),
            [_sds((h, w), jnp.int32)],
        )
    )
    # octomap insertion (float64 inside, as the in-process shell)
    ospec = maps.octomap_spec
    params64 = om._params_f64(maps.octomap.params)
    odef = jax.tree.structure(params64)
    with jax.enable_x64(True):
        state_sds = jax.eval_shape(lambda: om.init_state(ospec, maps.octomap.params))
    sdef = jax.tree.structure(state_sds)
    o_sds = _leaf_sds(params64)
    s_sds = [_sds(x.shape, x.dtype) for x in jax.tree.leaves(state_sds)]
    n_o, n_s = len(o_sds), len(s_sds)
    for b in ospec.buckets:

        def insert(*args):
            params = jax.tree.unflatten(odef, args[:n_o])
            state = jax.tree.unflatten(sdef, args[n_o : n_o + n_s])
            rays = om.PreparedRays(*args[n_o + n_s :])
            new_state, aux = om.insert_rays_kernel(ospec, params, state, rays)
            return (*jax.tree.leaves(new_state), *(aux[a] for a in OCTOMAP_AUX))

        r_sds = [_sds(shape, dtype) for shape, dtype in om.prepared_rays_shapes(b)]
        out.append(
            _KernelExport(
                "octomap_insert", b, insert, [*o_sds, *s_sds, *r_sds], True,
                tuple(range(n_o, n_o + n_s)),
            )
        )  # fmt: skip
    # the local obstacle window (the map stack's projection; params and band baked in)
    oparams, band, shape = maps.octomap.params, maps.band_m, maps.local_shape

    def project(*args):
        state = jax.tree.unflatten(sdef, args[:n_s])
        g = oq.obstacle_map(ospec, oparams, state, band, args[n_s], shape)
        return (g.values, g.origin_xy_m)

    out.append(_KernelExport("obstacle_map", None, project, [*s_sds, _sds((2,), _F32)]))
    # the roadmap: per-segment areas and the per-scan update
    road = maps.roadmap
    rspec, rparams = road.spec, road.params
    rdef = jax.tree.structure(rparams)
    n_r = rdef.num_leaves
    r_p = [_sds((), _F32)] * n_r
    rsdef = jax.tree.structure(road.state)
    rs_sds = _leaf_sds(road.state)
    n_rs = len(rs_sds)
    for p in maps.config.point_buckets:

        def free_ranges(*args):
            params = jax.tree.unflatten(rdef, args[:n_r])
            return (si.scan_free_ranges(rspec, params, *args[n_r:]),)

        out.append(
            _KernelExport(
                "scan_free_ranges", p, free_ranges,
                [*r_p, _sds((3,), _F32), _sds((p, 3), _F32), _sds((p,), jnp.bool_)],
            )
        )  # fmt: skip

    def areas(*args):
        return si.segment_areas_kernel(rspec, pano_spec, *args)

    out.append(
        _KernelExport(
            "segment_areas", None, areas,
            [_sds(rspec.explored_size_cells, jnp.bool_), _sds((2,), _F32),
             _sds((rspec.azimuth_bins,), _F32), _sds((2,), _F32), _sds((), _F32)],
        )
    )  # fmt: skip
    res, n_cand = maps.resolution_m, road.n_candidates
    g_sds = [_sds(maps.local_shape, jnp.int8), _sds((2,), _F32)]
    key_sds = _leaf_sds(road._key)

    def candidates(*args):
        params = jax.tree.unflatten(rdef, args[:n_r])
        values, origin, robot, key = args[n_r:]
        grid = Grid2D(values, origin, res)
        return rm.sample_free_candidates(rspec, params, grid, robot, key, n_cand)

    out.append(
        _KernelExport(
            "roadmap_candidates", None, candidates, [*r_p, *g_sds, _sds((2,), _F32), *key_sds]
        )
    )

    def road_insert(*args):
        params = jax.tree.unflatten(rdef, args[:n_r])
        state = jax.tree.unflatten(rsdef, args[n_r : n_r + n_rs])
        values, origin, robot, cand, ok = args[n_r + n_rs :]
        grid = Grid2D(values, origin, res)
        return tuple(
            jax.tree.leaves(rm.update_roadmap_kernel(rspec, params, state, grid, robot, cand, ok))
        )

    out.append(
        _KernelExport(
            "roadmap_insert", None, road_insert,
            [*r_p, *rs_sds, *g_sds, _sds((2,), _F32), _sds((n_cand, 2), _F32),
             _sds((n_cand,), jnp.bool_)],
            donate=tuple(range(n_r, n_r + n_rs)),
        )
    )  # fmt: skip
    # the ESDF window build
    espec, eparams = maps.esdf.spec, maps.esdf.params
    edef = jax.tree.structure(eparams)
    n_e = edef.num_leaves

    def esdf_build(*args):
        params = jax.tree.unflatten(edef, args[:n_e])
        values, origin, center = args[n_e:]
        grid = Grid2D(values, origin, espec.resolution_m)
        return tuple(jax.tree.leaves(esdf_mod.build_esdf(espec, params, grid, center)))

    out.append(
        _KernelExport(
            "esdf_update", None, esdf_build,
            [_sds((), _F32)] * n_e
            + [_sds(espec.size_cells, jnp.int8), _sds((2,), _F32), _sds((2,), _F32)],
        )
    )  # fmt: skip
    # the advisory evaluator (signature from its criteria table)
    espec_ev = evaluator.spec
    vdef, v_sds = _evaluator_params_def(espec_ev)
    n_v = vdef.num_leaves
    idef, i_sds = _advisory_inputs_def(espec_ev)

    def evaluate(*args):
        params = jax.tree.unflatten(vdef, args[:n_v])
        inputs = jax.tree.unflatten(idef, args[n_v:])
        return tuple(jax.tree.leaves(ev.rank_kernel(espec_ev, params, inputs)))

    out.append(_KernelExport("evaluate", None, evaluate, v_sds + i_sds))
    out += _map_step_exports(maps, pano_spec)
    return out


def step_bucket(point_bucket: int, ray_bucket: int) -> int:
    """The manifest's ``bucket`` of a map-step export: point bucket x 10^6 + ray bucket."""
    if not 0 <= int(ray_bucket) < 1_000_000:
        raise ValueError(f"octomap ray bucket {ray_bucket} does not fit a map-step bucket (< 10^6)")
    return int(point_bucket) * 1_000_000 + int(ray_bucket)


def _scan_sds(p: int, b: int, h: int, w: int) -> mapstep.ScanInput:
    rays = None
    if b:
        rays = om.PreparedRays(*(_sds(s, d) for s, d in om.prepared_rays_shapes(b)))
    return mapstep.ScanInput(
        rays=rays, order=_sds((b,), jnp.int32) if b else None, points=_sds((p, 3), _F32),
        valid=_sds((p,), jnp.bool_), mask=_sds((h, w), jnp.int32),
        T_world_camera=_sds((4, 4), _F32), position_m=_sds((3,), _F32), yaw_rad=_sds((), _F32),
        local_center_xy_m=_sds((2,), _F32), global_cell0=_sds((2,), jnp.int32),
        force_esdf=_sds((), jnp.bool_),
    )  # fmt: skip


def _map_step_exports(maps: Any, pano_spec: pano.PanoramaSpec) -> list:
    """The one map step per (point bucket, ray bucket) pair (``MapStack.warmup_scans``; float64
    inside, the state donated) and the ESDF refresh."""
    out = []
    spec = maps._step_spec(pano_spec)
    params = maps.params
    pdef, p_sds = jax.tree.structure(params), _leaf_sds(params)
    state = maps.map_state()
    sdef, s_sds = jax.tree.structure(state), _leaf_sds(state)
    n_p, n_s = len(p_sds), len(s_sds)
    h, w = pano_spec.height_px, pano_spec.width_px
    for p, b in maps.warmup_scans():
        scan = _scan_sds(p, b, h, w)
        cdef = jax.tree.structure(scan)

        def step(*args, cdef=cdef):
            prm = jax.tree.unflatten(pdef, args[:n_p])
            st = jax.tree.unflatten(sdef, args[n_p : n_p + n_s])
            sc = jax.tree.unflatten(cdef, args[n_p + n_s :])
            new, info = mapstep.map_step(spec, prm, st, sc)
            return (*jax.tree.leaves(new), *(info[k] for k in mapstep.INFO_KEYS))

        out.append(
            _KernelExport(
                "map_step", step_bucket(p, b), step, [*p_sds, *s_sds, *jax.tree.leaves(scan)],
                True, tuple(range(n_p, n_p + n_s)),
            )
        )  # fmt: skip
    scan = _scan_sds(1, 0, 1, 1)
    cdef = jax.tree.structure(scan)

    def refresh(*args):
        prm = jax.tree.unflatten(pdef, args[:n_p])
        st = jax.tree.unflatten(sdef, args[n_p : n_p + n_s])
        sc = jax.tree.unflatten(cdef, args[n_p + n_s :])
        return tuple(jax.tree.leaves(mapstep.esdf_refresh(spec, prm, st, sc)))

    out.append(
        _KernelExport("esdf_refresh", None, refresh, [*p_sds, *s_sds, *jax.tree.leaves(scan)])
    )
    return out


def _planner_exports(
    refiner: traj.TrajectoryRefiner, planner: lt.LocalTargetPlanner, maps: Any, n_segments: int
) -> list:
    """The trajectory refinement and the local-target selection, from the shells the runtime
    builds (``TrajectoryRefiner`` on the map stack's ESDF spec, ``LocalTargetPlanner``): their
    specs and the grids' resolutions baked in, params, windows and grids as arguments."""
    out = []
    espec, tspec = maps.esdf.spec, refiner.spec
    tdef = jax.tree.structure(refiner.params)
    n_t = tdef.num_leaves
    window = jax.eval_shape(lambda: esdf_mod.empty_window(espec, maps.esdf.params))
    wdef, w_sds = jax.tree.structure(window), jax.tree.leaves(window)
    n_w = len(w_sds)

    def refine(*args):
        params = jax.tree.unflatten(tdef, args[:n_t])
        win = jax.tree.unflatten(wdef, args[n_t : n_t + n_w])
        q0, dt, goal = args[n_t + n_w :]
        return tuple(jax.tree.leaves(traj.refine_kernel(tspec, params, espec, win, q0, dt, goal)))

    out.append(
        _KernelExport(
            "refine", None, refine,
            [_sds((), _F32)] * n_t + w_sds
            + [_sds((tspec.n_control, 2), _F32), _sds((), _F32), _sds((2,), _F32)],
            per_platform=True,  # L-BFGS's dots: a platform case around each changes cpu's bits
        )
    )  # fmt: skip
    lspec = planner.spec
    ldef = jax.tree.structure(planner.params)
    n_l = ldef.num_leaves
    res_known, res_clear = maps.resolution_m, espec.resolution_m

    def select(*args):
        params = jax.tree.unflatten(ldef, args[:n_l])
        ranked, theta, pose, known, known_origin, clear, clear_origin = args[n_l:]
        r = lt.select_local_target_kernel(
            lspec, params, ranked, theta, pose, Grid2D(known, known_origin, res_known),
            Grid2D(clear, clear_origin, res_clear),
        )  # fmt: skip
        return tuple(jax.tree.leaves(r))

    n = int(n_segments)
    out.append(
        _KernelExport(
            "select_local_target", None, select,
            [_sds((), _F32)] * n_l
            + [_sds((n,), jnp.int32), _sds((n,), _F32), _sds((3,), _F32),
               _sds(maps.local_shape, jnp.int8), _sds((2,), _F32),
               _sds(espec.size_cells, _F32), _sds((2,), _F32)],
        )
    )  # fmt: skip
    return out


def _task_map_exports(spec: G.GMMSpec, params: G.GMMParams) -> list:
    """The task map's GMM kernels on one layer of ``spec.capacity`` slots (the valid mask marks
    the components, so any count from 0 to the capacity fits): the update and the fading once,
    the searched-components test and the log-density per :data:`GMM_POINT_BUCKETS`."""
    out = []
    pdef = jax.tree.structure(params)
    n_p = pdef.num_leaves
    p_sds = [_sds((), _F32)] * n_p
    layer = jax.eval_shape(lambda: G.empty(spec))
    gdef, g_sds = jax.tree.structure(layer), jax.tree.leaves(layer)
    n_g = len(g_sds)
    k, m = spec.dim, spec.capacity

    def add(*args):
        prm = jax.tree.unflatten(pdef, args[:n_p])
        gmm = jax.tree.unflatten(gdef, args[n_p : n_p + n_g])
        pos, size = args[n_p + n_g :]
        return tuple(jax.tree.leaves(G.add_observation(spec, prm, gmm, pos, size)))

    def fade(*args):
        prm = jax.tree.unflatten(pdef, args[:n_p])
        gmm = jax.tree.unflatten(gdef, args[n_p : n_p + n_g])
        return tuple(jax.tree.leaves(G.fade(spec, prm, gmm, args[n_p + n_g])))

    out.append(
        _KernelExport(
            "gmm_add_observation", None, add, [*p_sds, *g_sds, _sds((k,), _F32), _sds((), _F32)]
        )
    )
    out.append(_KernelExport("gmm_fade", None, fade, [*p_sds, *g_sds, _sds((m,), jnp.bool_)]))

    def searched(*args):
        gmm = jax.tree.unflatten(gdef, args[:n_g])
        return (G.searched_components(gmm, *args[n_g:]),)

    def density(*args):
        gmm = jax.tree.unflatten(gdef, args[:n_g])
        return (G.log_density(gmm, args[n_g]),)

    for p in GMM_POINT_BUCKETS:
        out.append(
            _KernelExport(
                "gmm_searched_components", p, searched, [*g_sds, _sds((p, k), _F32), _sds((), _F32)]
            )
        )
        out.append(_KernelExport("gmm_log_density", p, density, [*g_sds, _sds((p, k), _F32)]))
    return out


def _evaluator_params_def(spec: ev.EvaluatorSpec) -> tuple[Any, list[jax.ShapeDtypeStruct]]:
    ex = jax.eval_shape(lambda: ev.EvaluatorParams.create(criteria=spec.criteria))
    return jax.tree.structure(ex), jax.tree.leaves(ex)


def _advisory_inputs_def(spec: ev.EvaluatorSpec) -> tuple[Any, list[jax.ShapeDtypeStruct]]:
    n = spec.num_segments
    ex = ev.AdvisoryInputs({f.name: _sds(f.shape(n), f.dtype) for f in spec.inputs})
    return jax.tree.structure(ex), jax.tree.leaves(ex)


def _dataclass_def(cls: type) -> Any:
    """The treedef of a pytree dataclass whose fields are all leaves."""
    return jax.tree.structure(cls(**{f.name: 0 for f in dataclasses.fields(cls)}))


def _write_json(path: Path, obj: Any) -> bytes:
    data = (json.dumps(obj, indent=2, sort_keys=True) + "\n").encode("utf-8")
    atomic_write_bytes(path, data)
    return data


def export_bundle(
    cfg: Mapping,
    out_dir: Path,
    world: Mapping,
    task_maps_path: Path | None = None,
    platforms: Sequence[str] = DEFAULT_PLATFORMS,
    *,
    overwrite: bool = False,
    panorama_px: tuple[int, int] | None = None,
) -> Path:
    """Export the runtime's per-cycle kernels and the config into the bundle folder ``out_dir``.

    Args:
      cfg: the resolved main-job config (``configs/config.yaml`` composed; DictConfig or dict).
      out_dir: the bundle folder to create (its parent is created if needed).
      world: ``{origin_xy_m: [x, y], size_m: [sx, sy], class_names: [...], identify_range_m,
        success_radius_m}`` (world metres; see :func:`world_from_config`).
      task_maps_path: a task-map store (``task_maps.json``) to copy in, or None.
      platforms: ``jax.export`` lowering platforms (``cpu``, ``cuda``, ``rocm``, ``tpu``).
      overwrite: replace an existing ``out_dir`` (else BundleError).
      panorama_px: (W, H) of the panorama masks (default: ``sensor.camera``, else
        ``perception.spec``).

    Returns the bundle folder. Raises BundleError (existing folder, missing task maps, an export
    failure) or ValueError (bad world); nothing is left behind on failure.
    """
    from get_jax.search.mapstack import MapStack  # export side only

    t_start = time.perf_counter()
    out_dir = Path(out_dir)
    cfg = _plain_config(cfg)
    world = check_world(world)
    platforms = tuple(str(p) for p in platforms)
    if not platforms or len(set(platforms)) != len(platforms):
        raise BundleError(f"platforms must be distinct and non-empty, got {platforms}")
    if out_dir.exists() and not overwrite:
        raise BundleError(f"{out_dir} exists; pass overwrite=True to replace it")
    if task_maps_path is not None and not Path(task_maps_path).is_file():
        raise BundleError(f"task maps {task_maps_path} not found")
    maps = MapStack(cfg, world["class_names"], world["origin_xy_m"], world["size_m"])
    w_px, h_px = panorama_px if panorama_px is not None else _panorama_px(cfg)
    pano_spec = pano.PanoramaSpec(width_px=w_px, height_px=h_px, n_segments=maps.n_segments)
    evaluator = ev.Evaluator.from_config(dict(cfg["evaluator"]))
    if evaluator.spec.num_segments != pano_spec.n_segments:
        raise BundleError(
            f"evaluator.num_segments {evaluator.spec.num_segments} != perception n_segments "
            f"{pano_spec.n_segments}"
        )
    refiner = traj.TrajectoryRefiner.from_config(cfg["planner"]["trajectory"], maps.esdf.spec)
    planner = lt.LocalTargetPlanner.from_config(cfg["planner"]["local_target"])
    gspec = G.GMMSpec(**dict(cfg["memory"]["spec"]))
    gparams = G.GMMParams(**dict(cfg["memory"]["params"]))
    exports = [
        *_kernel_exports(maps, evaluator, pano_spec),
        *_planner_exports(refiner, planner, maps, pano_spec.n_segments),
        *_task_map_exports(gspec, gparams),
    ]
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_dir.parent / f".{out_dir.name}.tmp-{uuid.uuid4().hex[:8]}"
    tmp.mkdir()
    try:
        files: dict[str, str] = {}
        kernels: dict[str, dict] = {}
        ccv = set()
        for k, plats in (
            (e, plats)
            for e in exports
            for plats in (
                [(p,) for p in platforms] if e.per_platform and len(platforms) > 1 else [platforms]
            )
        ):
            try:
                with jax.enable_x64(k.x64):
                    exp = jax_export.export(jax.jit(k.fn), platforms=plats)(*k.args)
            except Exception as exc:  # noqa: BLE001 - re-raised with the kernel's name
                raise BundleError(f"exporting {k.name} (bucket {k.bucket}) failed: {exc}") from exc
            data = bytes(exp.serialize())
            rel = _file_name(k.name, k.bucket, plats[0] if plats != platforms else None)
            atomic_write_bytes(tmp / rel, data)
            files[rel] = _sha256(data)
            ccv.add(int(exp.calling_convention_version))
            kernels[Path(rel).stem] = {
                "kernel": k.name,
                "bucket": k.bucket,
                "file": rel,
                "x64": k.x64,
                "donate_argnums": list(k.donate),
                "platforms": list(exp.platforms),
                "calling_convention_version": int(exp.calling_convention_version),
                "in": _aval_list(exp.in_avals),
                "out": _aval_list(exp.out_avals),
            }
        files["config.json"] = _sha256(_write_json(tmp / "config.json", cfg))
        files["world.json"] = _sha256(_write_json(tmp / "world.json", world))
        if task_maps_path is not None:
            data = Path(task_maps_path).read_bytes()
            atomic_write_bytes(tmp / "task_maps.json", data)
            files["task_maps.json"] = _sha256(data)
        manifest = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "get_jax_version": get_jax.__version__,
            "jax_version": jax.__version__,
            "jaxlib_version": jaxlib.__version__,
            "calling_convention_versions": sorted(ccv),
            "platforms": list(platforms),
            "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "export_s": None,
            "point_buckets": [int(b) for b in maps.config.point_buckets],
            "octomap_buckets": [int(b) for b in maps.octomap_spec.buckets],
            "gmm_point_buckets": list(GMM_POINT_BUCKETS),
            "specs": {
                "panorama": _spec_to_dict(pano_spec),
                "octomap": _spec_to_dict(maps.octomap_spec),
                "esdf": _spec_to_dict(maps.esdf.spec),
                "roadmap": _spec_to_dict(maps.roadmap.spec),
                "evaluator": evaluator.spec.to_dict(),
                "trajectory": _spec_to_dict(refiner.spec),
                "local_target": _spec_to_dict(planner.spec),
                "gmm": _spec_to_dict(gspec),
            },
            "n_classes": maps.n_classes,
            "band_m": list(maps.band_m),
            "local_shape": list(maps.local_shape),
            "local_resolution_m": float(maps.resolution_m),
            "roadmap_candidates": int(maps.roadmap.n_candidates),
            "kernels": kernels,
            "files": files,
        }
        manifest["export_s"] = round(time.perf_counter() - t_start, 3)
        manifest["manifest_sha256"] = manifest_checksum(manifest)
        _write_json(tmp / MANIFEST, manifest)
        _move_into_place(tmp, out_dir, overwrite)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out_dir


def _move_into_place(tmp: Path, out_dir: Path, overwrite: bool) -> None:
    old = None
    if out_dir.exists():
        if not overwrite:
            raise BundleError(f"{out_dir} appeared while exporting; not replaced")
        old = out_dir.parent / f".{out_dir.name}.old-{uuid.uuid4().hex[:8]}"
        os.rename(out_dir, old)
    try:
        os.rename(tmp, out_dir)
    except BaseException:
        if old is not None:
            os.rename(old, out_dir)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    try:
        fd = os.open(out_dir.parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    except OSError:
        pass


# ------------------------------------------------------------------------------ load


def _platform_device(platform: str | None) -> tuple[str, Any]:
    """(bundle platform name, a jax device of it in this process)."""
    if platform is None:
        backend = jax.default_backend()
        candidates = ("cuda", "rocm") if backend == "gpu" else (backend,)
    else:
        candidates = (str(platform),)
    for name in candidates:
        try:
            devices = jax.devices(name)
        except RuntimeError:
            continue
        if devices:
            return name, devices[0]
    return candidates[0], None


class _Kernels:
    """The exported functions of one bundle, by (kernel, bucket), jitted once each."""

    def __init__(
        self,
        manifest: Mapping,
        exported: dict[tuple[str, int | None], Any],
        donate: dict[tuple[str, int | None], tuple[int, ...]],
        device: Any,
    ):
        self.manifest = manifest
        self.device = device
        self._fns = {
            key: jax.jit(e.call, donate_argnums=donate.get(key, ())) for key, e in exported.items()
        }
        self._exported = exported
        specs = manifest["specs"]
        self.pano_spec = _spec_from_dict(pano.PanoramaSpec, specs["panorama"])
        self.octomap_spec = _spec_from_dict(om.OctoMapSpec, specs["octomap"])
        self.esdf_spec = _spec_from_dict(esdf_mod.EsdfSpec, specs["esdf"])
        self.evaluator_spec = ev.EvaluatorSpec.from_dict(specs["evaluator"])
        self.roadmap_spec = _spec_from_dict(rm.RoadmapSpec, specs["roadmap"])
        self.trajectory_spec = _spec_from_dict(traj.TrajectorySpec, specs["trajectory"])
        self.local_target_spec = _spec_from_dict(lt.LocalTargetSpec, specs["local_target"])
        self.gmm_spec = _spec_from_dict(G.GMMSpec, specs["gmm"])
        self._result_defs = {
            name: _dataclass_def(cls)
            for name, cls in (("refine", traj.TrajectoryResult),
                              ("select_local_target", lt.LocalTarget), ("gmm", G.GMM))
        }  # fmt: skip
        self.local_shape = tuple(int(s) for s in manifest["local_shape"])
        self.local_resolution_m = float(manifest["local_resolution_m"])
        self.n_candidates = int(manifest["roadmap_candidates"])
        self.n_classes = int(manifest["n_classes"])
        with jax.enable_x64(True):
            state = jax.eval_shape(lambda: om.init_state(self.octomap_spec))
        self._state_def = jax.tree.structure(state)
        self._n_state = self._state_def.num_leaves
        self._window_def = jax.tree.structure(
            jax.eval_shape(lambda: esdf_mod.empty_window(self.esdf_spec, esdf_mod.EsdfParams()))
        )
        pdef, p_sds = _evaluator_params_def(self.evaluator_spec)
        idef, i_sds = _advisory_inputs_def(self.evaluator_spec)
        self._evaluate_defs = (pdef, idef)
        self._ranking_def = jax.tree.structure(
            jax.eval_shape(
                lambda p, i: ev.rank_kernel(self.evaluator_spec, p, i),
                jax.tree.unflatten(pdef, p_sds),
                jax.tree.unflatten(idef, i_sds),
            )
        )

    # -------------------------------------------------------------- plumbing
    def buckets(self, name: str) -> list[int]:
        return sorted(b for (k, b) in self._fns if k == name and b is not None)

    def _fn(self, name: str, bucket: int | None) -> Callable:
        fn = self._fns.get((name, bucket))
        if fn is None:
            raise ValueError(
                f"bundle kernel {name}: no export for {bucket} points; the bundle has buckets "
                f"{self.buckets(name)} (pad the input to one of them, or re-export)"
            )
        return fn

    def _call(self, name: str, bucket: int | None, args: Sequence[Any], x64: bool = False):
        fn = self._fn(name, bucket)
        exp = self._exported[(name, bucket)]
        arrs = []
        for i, (a, aval) in enumerate(zip(args, exp.in_avals, strict=True)):
            # device arrays stay where they are (the octomap state is large); host data is cast
            x = a if isinstance(a, jax.Array) else np.asarray(a)
            if tuple(x.shape) != tuple(aval.shape):
                raise ValueError(
                    f"bundle kernel {name}: argument {i} has shape {tuple(x.shape)}, "
                    f"the export needs {tuple(aval.shape)}"
                )
            if x.dtype != aval.dtype:
                x = x.astype(aval.dtype)
            arrs.append(x)
        with jax.enable_x64(x64), jax.default_device(self.device):
            return fn(*arrs)

    def _check(self, name: str, what: str, got: Any, want: Any) -> None:
        if got != want:
            raise ValueError(f"bundle kernel {name}: {what} {got} differs from the bundle's {want}")

    # -------------------------------------------------------------- the kernels
    def _check_step_spec(self, name: str, spec: mapstep.MapStepSpec) -> None:
        for what, got, want in (("PanoramaSpec", spec.pano, self.pano_spec),
                                ("OctoMapSpec", spec.octomap, self.octomap_spec),
                                ("RoadmapSpec", spec.roadmap, self.roadmap_spec),
                                ("EsdfSpec", spec.esdf, self.esdf_spec)):  # fmt: skip
            self._check(name, what, got, want)

    def map_step(self, spec, params, state, scan):
        """``search.mapstep.map_step(spec, params, state, scan) -> (state, info)`` on the
        export of the scan's (point bucket, ray bucket); the state is donated."""
        self._check_step_spec("map_step", spec)
        p = int(np.shape(scan.points)[0])
        b = 0 if scan.rays is None else int(np.shape(scan.rays.real)[1])
        if ("map_step", step_bucket(p, b)) not in self._fns:
            have = [(x // 1_000_000, x % 1_000_000) for x in self.buckets("map_step")]
            raise ValueError(
                f"bundle kernel map_step: no export for {p} points and {b} octomap rays; the "
                f"bundle has the (points, rays) bucket pairs {have} (re-export with buckets that "
                f"cover the scan)"
            )
        leaves = jax.tree.leaves((params, state, scan))
        out = self._call("map_step", step_bucket(p, b), leaves, x64=True)
        sdef = jax.tree.structure(state)
        n = sdef.num_leaves
        return jax.tree.unflatten(sdef, out[:n]), dict(zip(mapstep.INFO_KEYS, out[n:], strict=True))

    def esdf_refresh(self, spec, params, state, scan):
        """``search.mapstep.esdf_refresh`` (the forced re-projection and ESDF rebuild)."""
        self._check_step_spec("esdf_refresh", spec)
        small = dataclasses.replace(
            scan, points=np.zeros((1, 3), np.float32), valid=np.zeros(1, bool),
            mask=np.zeros((1, 1), np.int32), rays=None, order=None,
        )  # fmt: skip
        out = self._call("esdf_refresh", None, jax.tree.leaves((params, state, small)))
        return jax.tree.unflatten(jax.tree.structure(state), out)

    def label_points(self, spec, T_world_camera, points_world, valid, mask, params=None):
        self._check("label_points", "PanoramaSpec", spec, self.pano_spec)
        params = pano.PanoramaParams() if params is None else params
        pts = np.asarray(points_world, np.float32)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ValueError(f"points_world must have shape (P, 3), got {pts.shape}")
        valid = np.ones(pts.shape[0], bool) if valid is None else np.asarray(valid, bool)
        mask = np.asarray(mask)
        if not np.issubdtype(mask.dtype, np.integer):
            raise TypeError(f"mask must hold integer class ids, got {mask.dtype}")
        (labels,) = self._call(
            "label_points", pts.shape[0],
            [T_world_camera, pts, valid, mask, *_f32_leaves(params)],
        )  # fmt: skip
        return labels

    def segment_obstacle_distance(self, spec, params, position_xy, yaw_rad, points_world, valid,
                                  z_band):  # fmt: skip
        self._check("segment_obstacle_distance", "PanoramaSpec", spec, self.pano_spec)
        pts = np.asarray(points_world, np.float32)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ValueError(f"points_world must have shape (P, 3), got {pts.shape}")
        valid = np.ones(pts.shape[0], bool) if valid is None else np.asarray(valid, bool)
        pos = np.asarray(position_xy, np.float32)[:2]
        (d,) = self._call(
            "segment_obstacle_distance", pts.shape[0],
            [*_f32_leaves(params), pos, yaw_rad, pts, valid, z_band],
        )  # fmt: skip
        return d

    def segment_class_histogram(self, spec, mask, n_classes, elevation_band_rad=None,
                                normalize=True):  # fmt: skip
        name = "segment_class_histogram"
        self._check(name, "PanoramaSpec", spec, self.pano_spec)
        self._check(name, "n_classes", int(n_classes), self.n_classes)
        self._check(name, "elevation_band_rad", elevation_band_rad, None)
        self._check(name, "normalize", bool(normalize), True)
        mask = np.asarray(mask)
        if not np.issubdtype(mask.dtype, np.integer):
            raise TypeError(f"mask must hold integer class ids, got {mask.dtype}")
        (hist,) = self._call(name, None, [mask])
        return hist

    def octomap_insert(self, octomap, points_world, origin_world, labels=None, valid=None):
        name = "octomap_insert"
        spec = octomap.spec
        self._check(name, "OctoMapSpec", spec, self.octomap_spec)
        rays, info = om.prepare_scan(spec, octomap.params, points_world, origin_world, labels,
                                     valid)  # fmt: skip
        args = [
            *jax.tree.leaves(om._params_f64(octomap.params)),
            *jax.tree.leaves(octomap.state),
            *jax.tree.leaves(rays),
        ]
        out = self._call(name, info.bucket, args, x64=True)
        new_state = jax.tree.unflatten(self._state_def, out[: self._n_state])
        aux = dict(zip(OCTOMAP_AUX, out[self._n_state :], strict=True))
        err = int(new_state.error)
        if err:
            octomap.state = new_state
            exc = om.OctoMapError(om.error_message(spec, err, int(aux["n_touched_blocks"])))
            exc.state = new_state
            raise exc
        octomap.state = new_state
        octomap.last_aux = {k: int(v) for k, v in aux.items()}
        return info

    def obstacle_map(self, state, center_xy_m) -> Grid2D:
        values, origin = self._call(
            "obstacle_map", None, [*jax.tree.leaves(state), np.asarray(center_xy_m, np.float32)]
        )
        return Grid2D(
            values=values, origin_xy_m=origin, resolution_m=self.octomap_spec.resolution_m
        )

    def esdf_update(self, esdf_map, grid, robot_xy_m, force=False):
        name = "esdf_update"
        self._check(name, "EsdfSpec", esdf_map.spec, self.esdf_spec)
        robot = finite_xy(robot_xy_m)
        if not np.all(np.isfinite(np.asarray(grid.origin_xy_m))):
            raise ValueError("grid.origin_xy_m must be finite")
        if not math.isclose(grid.resolution_m, self.esdf_spec.resolution_m, rel_tol=1e-6):
            raise ValueError(
                f"grid resolution {grid.resolution_m} m != EsdfSpec.resolution_m "
                f"{self.esdf_spec.resolution_m} m"
            )
        values = np.asarray(grid.values)
        if values.dtype != np.int8:
            raise TypeError(f"bundle kernel {name}: grid values must be int8, got {values.dtype}")
        if not bool(esdf_mod.needs_rebuild(esdf_map.params, esdf_map.window, robot, force)):
            return esdf_map.window, False
        out = self._call(
            name, None,
            [*_f32_leaves(esdf_map.params), values, np.asarray(grid.origin_xy_m, np.float32),
             robot.astype(np.float32)],
        )  # fmt: skip
        esdf_map.window = jax.tree.unflatten(self._window_def, out)
        return esdf_map.window, True

    def segment_areas(self, roadmap, pano_spec, robot_xyz_m, yaw_rad, points_world, valid=None):
        name = "segment_areas"
        self._check(name, "RoadmapSpec", roadmap.spec, self.roadmap_spec)
        self._check(name, "PanoramaSpec", pano_spec, self.pano_spec)
        robot = np.asarray(robot_xyz_m, np.float64)
        if robot.shape != (3,) or not np.all(np.isfinite(robot)) or not np.isfinite(yaw_rad):
            raise ValueError(f"robot pose must be a finite (3,) and yaw, got {robot}, {yaw_rad}")
        pts = np.asarray(points_world, np.float32).reshape(-1, 3)
        valid = np.ones(pts.shape[0], bool) if valid is None else np.asarray(valid, bool)
        (ranges,) = self._call(
            "scan_free_ranges", pts.shape[0],
            [*_f32_leaves(roadmap.params), robot.astype(np.float32), pts, valid],
        )  # fmt: skip
        cover, overlap = self._call(
            name, None,
            [roadmap.state.explored, roadmap.state.explored_origin_xy_m, ranges,
             robot[:2].astype(np.float32), np.float32(yaw_rad)],
        )  # fmt: skip
        return cover, overlap

    def roadmap_update(self, roadmap, grid, robot_xy_m):
        name = "roadmap_update"
        self._check(name, "RoadmapSpec", roadmap.spec, self.roadmap_spec)
        self._check(name, "n_candidates", roadmap.n_candidates, self.n_candidates)
        robot = finite_xy(robot_xy_m)
        if not math.isclose(grid.resolution_m, self.local_resolution_m, rel_tol=1e-6):
            raise ValueError(
                f"bundle kernel {name}: grid resolution {grid.resolution_m} m differs from the "
                f"bundle's {self.local_resolution_m} m"
            )
        values = np.asarray(grid.values)
        if values.dtype != np.int8:
            raise TypeError(f"bundle kernel {name}: grid values must be int8, got {values.dtype}")
        robot32 = robot.astype(np.float32)
        origin = np.asarray(grid.origin_xy_m, np.float32)
        p = _f32_leaves(roadmap.params)
        roadmap._key, sub = jax.random.split(roadmap._key)  # as Roadmap.update
        cand, ok = self._call("roadmap_candidates", None, [*p, values, origin, robot32, sub])
        sdef = jax.tree.structure(roadmap.state)
        out = self._call(
            "roadmap_insert", None,
            [*p, *jax.tree.leaves(roadmap.state), values, origin, robot32, cand, ok],
        )  # fmt: skip
        roadmap.state = jax.tree.unflatten(sdef, out)
        return roadmap.state

    def evaluate(self, spec, params, inputs):
        self._check("evaluate", "EvaluatorSpec", spec, self.evaluator_spec)
        pdef, idef = self._evaluate_defs
        if jax.tree.structure(params) != pdef:
            raise ValueError(
                f"bundle kernel evaluate: params for the criteria {tuple(params.names)}, the "
                f"bundle's are {self.evaluator_spec.names}"
            )
        names = [f.name for f in self.evaluator_spec.inputs]
        inputs = inputs.select(names)  # the inputs the bundle's criteria read (ValueError: missing)
        out = self._call("evaluate", None, [*jax.tree.leaves(params), *jax.tree.leaves(inputs)])
        return jax.tree.unflatten(self._ranking_def, out)

    def refine(self, spec, params, esdf_spec, window, init_control_points, dt_s, goal_xy_m):
        """``planning.trajectory.refine`` (the B-spline refinement on the ESDF window)."""
        self._check("refine", "TrajectorySpec", spec, self.trajectory_spec)
        self._check("refine", "EsdfSpec", esdf_spec, self.esdf_spec)
        out = self._call(
            "refine", None,
            [*_f32_leaves(params), *jax.tree.leaves(window), init_control_points, dt_s, goal_xy_m],
        )  # fmt: skip
        return jax.tree.unflatten(self._result_defs["refine"], out)

    def select_local_target(self, spec, params, ranked, theta_world_rad, pose_xy_yaw, known,
                            clearance):  # fmt: skip
        """``planning.local_target.select_local_target`` (the grids at the bundle's local and
        ESDF resolutions; ranked as int32)."""
        name = "select_local_target"
        self._check(name, "LocalTargetSpec", spec, self.local_target_spec)
        for what, grid, res in (("known", known, self.local_resolution_m),
                                ("clearance", clearance, self.esdf_spec.resolution_m)):  # fmt: skip
            if not math.isclose(grid.resolution_m, res, rel_tol=1e-6):
                raise ValueError(
                    f"bundle kernel {name}: {what} grid resolution {grid.resolution_m} m differs "
                    f"from the bundle's {res} m"
                )
        out = self._call(
            name, None,
            [*_f32_leaves(params), ranked, theta_world_rad, pose_xy_yaw, known.values,
             known.origin_xy_m, clearance.values, clearance.origin_xy_m],
        )  # fmt: skip
        return jax.tree.unflatten(self._result_defs[name], out)

    def gmm_add_observation(self, spec, params, gmm, position_m, size_m):
        """``memory.gmm.add_observation_jit`` on one layer."""
        name = "gmm_add_observation"
        self._check(name, "GMMSpec", spec, self.gmm_spec)
        args = [*_f32_leaves(params), *jax.tree.leaves(gmm), position_m, size_m]
        return jax.tree.unflatten(self._result_defs["gmm"], self._call(name, None, args))

    def gmm_fade(self, spec, params, gmm, searched):
        """``memory.gmm.fade_jit`` on one layer."""
        self._check("gmm_fade", "GMMSpec", spec, self.gmm_spec)
        args = [*_f32_leaves(params), *jax.tree.leaves(gmm), searched]
        return jax.tree.unflatten(self._result_defs["gmm"], self._call("gmm_fade", None, args))

    def _point_pieces(self, name: str, points_m: Any, fill: float) -> list[tuple[int, np.ndarray]]:
        """(bucket, points padded to it with ``fill``) pieces of ``points_m`` (P, k): one piece in
        the smallest bucket that holds them, else pieces of the largest bucket."""
        pts = np.asarray(points_m, np.float32)
        if pts.ndim != 2:
            raise ValueError(f"bundle kernel {name}: points must be (P, k), got {pts.shape}")
        buckets = self.buckets(name)
        big = buckets[-1]
        out = []
        for start in range(0, max(pts.shape[0], 1), big):
            piece = pts[start : start + big]
            b = next(x for x in buckets if x >= piece.shape[0])
            pad = np.full((b - piece.shape[0], pts.shape[1]), fill, np.float32)
            out.append((b, np.concatenate([piece, pad])))
        return out

    def gmm_searched_components(self, gmm, points_m, radius_m):
        """``memory.gmm.searched_components_jit``: the points padded with NaN rows (ignored) to
        a bucket, or run in pieces of the largest whose masks are or-ed."""
        name = "gmm_searched_components"
        leaves = jax.tree.leaves(gmm)
        masks = [
            self._call(name, b, [*leaves, x, radius_m])[0]
            for b, x in self._point_pieces(name, points_m, np.nan)
        ]
        return functools.reduce(jnp.logical_or, masks)

    def gmm_log_density(self, gmm, points_m, chunk=32768):
        """``memory.gmm.log_density_jit`` (float32): the points padded to a bucket, or run in
        pieces of the largest (``chunk`` has no effect; each point's value is its own)."""
        del chunk
        name = "gmm_log_density"
        n = int(np.shape(points_m)[0])
        leaves = jax.tree.leaves(gmm)
        parts = [
            self._call(name, b, [*leaves, x])[0] for b, x in self._point_pieces(name, points_m, 0.0)
        ]
        return (parts[0] if len(parts) == 1 else jnp.concatenate(parts))[:n]

    def as_dict(self) -> dict[str, Callable]:
        return {name: getattr(self, name) for name in KERNELS}


def _read_json(path: Path, what: str) -> Any:
    try:
        return json.loads(path.read_bytes())
    except FileNotFoundError:
        raise BundleError(f"bundle {path.parent}: missing {what} {path.name}") from None
    except (OSError, ValueError) as exc:
        raise BundleError(f"bundle {path.parent}: unreadable {path.name}: {exc}") from exc


def verify_bundle(path: Path) -> dict:
    """The bundle's manifest after every check except the platform's (BundleError on failure):
    format, manifest checksum, get_jax major.minor, jax serialisation (calling convention)
    version, and each listed file's presence and sha256."""
    path = Path(path)
    if not path.is_dir():
        raise BundleError(f"bundle {path} not found (not a folder)")
    manifest = _read_json(path / MANIFEST, "manifest")
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        raise BundleError(f"bundle {path}: {MANIFEST} is not a {FORMAT} manifest")
    if manifest.get("manifest_sha256") != manifest_checksum(manifest):
        raise BundleError(f"bundle {path}: bad checksum of {MANIFEST} (it was edited or damaged)")
    if manifest.get("format_version") != FORMAT_VERSION:
        raise BundleError(
            f"bundle {path}: format version {manifest.get('format_version')}, this get_jax reads "
            f"{FORMAT_VERSION}"
        )
    theirs, ours = manifest.get("get_jax_version", "?"), get_jax.__version__
    if _major_minor(theirs) != _major_minor(ours):
        raise BundleError(
            f"bundle {path}: made by get_jax {theirs}, this is get_jax {ours}; major.minor must "
            "match: re-export the bundle with this version (get-export)"
        )
    lo = jax_export.minimum_supported_calling_convention_version
    hi = jax_export.maximum_supported_calling_convention_version
    for v in manifest.get("calling_convention_versions", []):
        if not lo <= int(v) <= hi:
            raise BundleError(
                f"bundle {path}: jax.export serialisation (calling convention) version {v} is "
                f"not supported by this jax {jax.__version__} (supports {lo}..{hi}; the bundle "
                f"was made with jax {manifest.get('jax_version')}): re-export it"
            )
    files = manifest.get("files")
    if not isinstance(files, dict) or not files or MANIFEST in files:
        raise BundleError(f"bundle {path}: {MANIFEST} lists no files")
    for rel in files:
        parts = Path(rel).parts
        if Path(rel).is_absolute() or ".." in parts or not parts:
            raise BundleError(f"bundle {path}: {MANIFEST} names a file outside the bundle: {rel}")
    kernels = manifest.get("kernels")
    if not isinstance(kernels, dict) or not kernels:
        raise BundleError(f"bundle {path}: {MANIFEST} lists no kernels")
    unlisted = sorted(
        str(e.get("file")) for e in kernels.values() if not isinstance(e, dict) or
        e.get("file") not in files
    )  # fmt: skip
    if unlisted:
        raise BundleError(f"bundle {path}: kernel files without a checksum: {unlisted}")
    missing = sorted(rel for rel in files if not (path / rel).is_file())
    if missing:
        raise BundleError(f"bundle {path}: missing files {missing}")
    for rel, digest in sorted(files.items()):
        if _sha256((path / rel).read_bytes()) != digest:
            raise BundleError(f"bundle {path}: bad checksum of {rel} (changed since export)")
    return manifest


def load_bundle(path: Path, platform: str | None = None) -> Bundle:
    """Load a bundle for ``platform`` (``cpu``, ``cuda``, ...; None: this process's default
    backend). Needs neither Hydra nor the experiment code.

    Raises BundleError: missing folder or files, bad checksum (of any file or the manifest),
    incompatible get_jax major.minor or jax serialisation version, a platform the bundle was not
    exported for or that this process lacks.
    """
    path = Path(path)
    manifest = verify_bundle(path)
    try:
        return _load(path, manifest, platform)
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise BundleError(f"bundle {path}: malformed {MANIFEST}: {exc!r}") from exc


def _load(path: Path, manifest: dict, platform: str | None) -> Bundle:
    name, device = _platform_device(platform)
    if name not in manifest["platforms"]:
        raise BundleError(
            f"bundle {path}: platform {name!r} is not in the bundle (exported for "
            f"{manifest['platforms']}): re-export with platforms including {name!r}"
        )
    if device is None:
        raise BundleError(f"bundle {path}: platform {name!r} has no device in this process")
    exported: dict[tuple[str, int | None], Any] = {}
    donate: dict[tuple[str, int | None], tuple[int, ...]] = {}
    # each (kernel, bucket) from the file exported for this platform (alone or with others)
    entries: dict[tuple[str, int | None], dict] = {}
    for entry in manifest["kernels"].values():
        b = entry["bucket"]
        key = (entry["kernel"], None if b is None else int(b))
        if key not in entries or name in entry["platforms"]:
            entries[key] = entry
    for entry in entries.values():
        try:
            exp = jax_export.deserialize(bytearray((path / entry["file"]).read_bytes()))
        except Exception as exc:  # noqa: BLE001 - any deserialisation failure is the bundle's
            raise BundleError(f"bundle {path}: cannot deserialise {entry['file']}: {exc}") from exc
        if name not in exp.platforms:
            raise BundleError(f"bundle {path}: {entry['file']} lacks platform {name!r}")
        b = entry["bucket"]
        key = (entry["kernel"], None if b is None else int(b))
        exported[key] = exp
        donate[key] = tuple(int(i) for i in entry.get("donate_argnums", ()))
    absent = sorted(set(EXPORTS) - {k for k, _ in exported})
    if absent:
        raise BundleError(f"bundle {path}: the manifest lacks exported functions {absent}")
    kernels = _Kernels(manifest, exported, donate, device)
    config = _read_json(path / "config.json", "config")
    world = _read_json(path / "world.json", "world")
    tm = path / "task_maps.json"
    return Bundle(
        path=path,
        manifest=manifest,
        config=config,
        world=world,
        task_maps_path=tm if "task_maps.json" in manifest["files"] else None,
        kernels=kernels.as_dict(),
        platform=name,
    )


def summary(manifest: Mapping[str, Any]) -> str:
    """A few lines describing a bundle's manifest (for ``get-export``)."""
    ks: dict[str, list] = {}
    for e in manifest["kernels"].values():
        ks.setdefault(e["kernel"], []).append(e["bucket"])
    lines = [
        f"get_jax {manifest['get_jax_version']}, jax {manifest['jax_version']}, platforms "
        f"{', '.join(manifest['platforms'])}, calling convention "
        f"{manifest['calling_convention_versions']}",
        f"point buckets {manifest['point_buckets']}, octomap buckets "
        f"{manifest['octomap_buckets']}, {len(manifest['files'])} files, exported in "
        f"{manifest['export_s']} s",
    ]
    for k, bs in ks.items():
        b = sorted(x for x in bs if x is not None)
        if k == "map_step":  # (point bucket, ray bucket) pairs (step_bucket)
            b = [f"{x // 1_000_000}/{x % 1_000_000}" for x in b]
            lines.append(f"  {k}: points/rays buckets {b}")
            continue
        one = "one export per platform" if len(bs) > 1 else "one export"  # refine@<platform>
        lines.append(f"  {k}: {'buckets ' + str(b) if b else one}")
    lines.append(f"manifest sha256 {manifest['manifest_sha256']}")
    return "\n".join(lines)


__all__ = [
    "Bundle",
    "BundleError",
    "EXPORTS",
    "ExportConfig",
    "KERNELS",
    "check_world",
    "step_bucket",
    "export_bundle",
    "load_bundle",
    "manifest_checksum",
    "summary",
    "verify_bundle",
    "world_from_config",
]
