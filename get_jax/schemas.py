"""The schema of every config group (``configs/<group>/``), registered with Hydra's ConfigStore.

One schema per group: the library's own config dataclasses (``SceneSpec``, ``GetConfig``,
``OpenAIProposerConfig``, ``OctoMapSpec``, ...) give the keys, types and **defaults** (the one
place of every default value); this module adds the **valid ranges** and mirrors each class as
a checked twin (:func:`mirror`). The YAML files hold only the values that differ from these
defaults (``tests/test_configs.py`` fails on a YAML value equal to its default).

- :func:`register` stores the Hydra twins (:func:`get_jax.config.schema_of`) in the
  ConfigStore: ``main_schema`` (the main job's root, ``configs/config.yaml``),
  ``dout_learning_schema`` and one ``schema_<kind>`` per polymorphic option
  (``method/schema_get``, ``proposer/schema_openai``, ...). Hydra then checks keys and types
  while composing. It runs on import (no-op without Hydra: the runtime loads a bundle's plain
  config without it).
- :func:`check` validates a composed config (or the plain dict a bundle stores) group by group:
  unknown keys (``+key=value`` included) with the valid ones, wrong types, out-of-range values
  (negative weights, distances, retries, timeouts; zero resolutions, counts, budgets; NaN/Inf),
  each a :class:`~get_jax.config.ConfigError` naming the full key.

Range conventions of :func:`mirror`: every number is finite (``+inf`` only where the default
is ``+inf``); numbers are ``>= 0`` unless the field is listed in ``free`` (any sign: poses,
angles, log-odds bounds, seeds) or ``pos`` (``> 0``: resolutions, counts, budgets, timeouts).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import typing
from collections.abc import Mapping
from typing import Any

from get_jax.config import ConfigError, Range, build, publish, schema_of, unknown_keys

__all__ = ["GROUPS", "MAIN_GROUPS", "check", "check_group", "mirror", "register", "schema"]

_NUM = (int, float)


def _is_number_hint(t: Any) -> bool:
    return t in (int, float)


def _field_type(hint: Any, default: Any) -> Any:
    """The checked type of a library field: ``Any`` / ``jax.Array | float`` fields holding a
    number become ``float`` (``int`` for an int default), the rest stay."""
    if hint is Any or "Array" in str(hint):
        if isinstance(default, bool):
            return bool
        if isinstance(default, int):
            return int
        if isinstance(default, float):
            return float
        return Any
    return hint


def _elem(t: Any) -> Any:
    """The element type of a tuple/list hint (or the type itself)."""
    origin = typing.get_origin(t)
    inner = [a for a in typing.get_args(t) if a is not type(None) and a is not Ellipsis]
    if origin in (tuple, list) and inner:
        return inner[0]
    if origin in (typing.Union, __import__("types").UnionType) and len(inner) == 1:
        return _elem(inner[0])
    return t


@functools.cache
def _mirror(cls: type, pos: frozenset, free: frozenset, extra: tuple, drop: frozenset) -> type:
    hints = typing.get_type_hints(cls)
    fields = []
    for f in dataclasses.fields(cls):
        if f.name in drop:
            continue
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            default = dataclasses.MISSING
        t = TYPES.get(cls.__name__, {}).get(f.name) or _field_type(hints[f.name], default)
        if typing.get_origin(t) is dict and isinstance(default, tuple):
            default = dict(default)  # pairs as the mapping the YAML writes
        if dataclasses.is_dataclass(t):
            sub = mirror(t)
            fields.append((f.name, sub, _sub(sub)))
            continue
        meta = {}
        if _is_number_hint(_elem(t)) and f.name not in free:
            inf = isinstance(default, float) and math.isinf(default)
            meta["range"] = (
                Range(gt=0, finite=not inf) if f.name in pos else Range(ge=0, finite=not inf)
            )
        if isinstance(default, list | dict | tuple) or (
            dataclasses.is_dataclass(default) and not isinstance(default, type)
        ):
            fld = dataclasses.field(default_factory=lambda d=default: d, metadata=meta)
        elif default is dataclasses.MISSING:
            fld = dataclasses.field(metadata=meta)
        else:
            fld = dataclasses.field(default=default, metadata=meta)
        fields.append((f.name, t, fld))
    for name, t, fld in extra:
        fields.append((name, t, fld))
    out = dataclasses.make_dataclass(cls.__name__, fields, frozen=True, kw_only=True)
    publish(out, __name__, f"{cls.__name__}__schema")
    out.__doc__ = f"Checked schema of {cls.__module__}.{cls.__qualname__} (get_jax.schemas)."
    out.library_class = cls
    return out


# per-class range exceptions: fields > 0 ("pos") and fields of any sign ("free")
POS: dict[str, str] = {
    "SceneSpec": "size_x_m size_y_m resolution_m block_cells road_width_m time_budget_s"
    " success_radius_m",  # identify_range_m 0: the detector's
    "LidarSpec": "points_per_scan n_elevation_lines max_range_m rate_hz",
    "CameraSpec": "width_px height_px n_segments max_range_m noise_tile_m haze_range_m",
    "DetectorSpec": "identify_range_m detect_range_m min_pixels",
    "RobotSpec": "radius_m height_m max_speed_mps max_reverse_mps max_omega_radps max_accel_mps2"
    " max_alpha_radps2 control_dt_s k_x k_y k_yaw",
    "OctoMapSpec": "resolution_m capacity_blocks capacity_pages max_blocks_per_scan buckets"
    " chunk_rays group_blocks window_blocks extent_m",
    "EsdfSpec": "size_cells resolution_m",
    "EsdfParams": "max_distance_m",
    "RoadmapSpec": "max_nodes max_edges neighbors max_edge_length_m edge_samples"
    " explored_size_cells explored_resolution_m area_window_cells azimuth_bins",
    "RoadmapParams": "node_spacing_m sample_radius_m max_range_m",
    "PanoramaSpec": "width_px height_px n_segments",
    "PanoramaParams": "max_range_m",
    "RenderConfig": "out_width_px out_height_px",
    "ImageConfig": "width height",
    "LocalTargetSpec": "n_angular n_radial",
    "LocalTargetParams": "v_max_mps decision_latency_s max_distance_m",
    "TrajectorySpec": "n_control n_samples n_check n_iterations memory_size linesearch_steps",
    "TrajectoryParams": "v_max_mps a_max_mps2 yaw_rate_max_radps v_eps_mps max_time_scale",
    "GMMSpec": "capacity dim",
    "GMMParams": "sigma_sq_per_size_m cov_floor_m2",
    "TSPConfig": "restarts",
    "MapStackConfig": "octomap_resolution_m octomap_capacity_blocks local_window_m"
    " global_resolution_m scan_stride point_buckets",
    "MotionConfig": "sample_dt_s global_replan_s waypoint_distance_m goal_tolerance_m stuck_window",
    "CandidateConfig": "max_range_m visit_radius_m static_m max_decisions",
    "AgentConfig": "checked_range_m checked_merge_m success_radius_m goal_snap_final_m"
    " stuck_repeat_radius_m max_decisions",
    "ExperiencedConfig": "visit_radius_m fade_radius_m max_regions",
    "CoverageConfig": "max_regions visit_radius_m stall_decisions",
    "FrontierConfig": "min_unknown_cells min_cluster_cells",
    "FrontierNearestConfig": "reach_radius_m max_goal_s max_path_queries",
    "FrontierTspConfig": "reach_radius_m max_goal_s max_path_queries max_viewpoints",
    "HierarchicalCoverageConfig": "reach_radius_m max_goal_s max_path_queries local_window_m"
    " local_max_viewpoints subspace_m global_max_subspaces",
    "SemanticFrontierConfig": "reach_radius_m max_goal_s max_path_queries semantic_radius_m"
    " semantic_area_m2 cost_offset_m",
    "OpenAIProposerConfig": "timeout_s decision_budget_s max_tokens max_reply_chars",
    "SimulatedProposerConfig": "chars_per_token",
    "LoopConfig": "max_reply_chars decision_budget_s",
}
# config types where the library class converts another form (a YAML mapping -> pairs)
TYPES: dict[str, dict[str, Any]] = {
    "SceneSpec": {"target_prior": dict[str, float]},
    "ImageConfig": {"format": typing.Literal["jpeg", "png"],
                    "detail": typing.Literal["low", "high", "auto"]},
    "RenderConfig": {"fmt": typing.Literal["jpeg", "png"]},
}  # fmt: skip
FREE: dict[str, str] = {
    "SceneSpec": "",
    "LidarSpec": "min_elevation_deg max_elevation_deg lidar_xyz_m lidar_yaw_rad",
    "CameraSpec": "camera_xyz_m camera_yaw_rad",
    "OctoMapSpec": "origin_m",
    "OctoMapParams": "max_range_m class_min class_max",  # max_range_m -1: unlimited
    "PanoramaParams": "min_elevation_rad max_elevation_rad",
    "MapStackConfig": "band_m z_range_m",
    "SimulatedProposerConfig": "w0 seed",
    "OpenAIProposerConfig": "seed",
    "LadderProposerConfig": "seed",
    "TSPConfig": "seed",
    "SemanticFrontierConfig": "semantic_band_m",
}


def mirror(cls: type, extra: tuple = (), drop: tuple = ()) -> type:
    """The checked schema of the library dataclass ``cls``: same keys, types and defaults,
    plus the ranges of :data:`POS` / :data:`FREE` (module docstring); ``extra`` adds fields
    ``(name, type, dataclasses.field(...))``, ``drop`` removes some."""
    name = cls.__name__
    return _mirror(
        cls,
        frozenset(POS.get(name, "").split()),
        frozenset(FREE.get(name, "").split()),
        tuple(extra),
        frozenset(drop),
    )


def _sub(cls: type) -> Any:
    """A field holding the schema ``cls``: its defaults, or required where it has none."""
    try:
        cls()
    except TypeError:
        return dataclasses.field()
    return dataclasses.field(default_factory=cls)


def _node(name: str, doc: str, **fields: Any) -> type:
    """A schema dataclass of sub-nodes: ``fields`` maps a key to a schema class, or to
    ``(type, dataclasses.field(...))``."""
    spec = []
    for k, v in fields.items():
        if isinstance(v, type):
            spec.append((k, v, _sub(v)))
        else:
            spec.append((k, v[0], v[1]))
    out = dataclasses.make_dataclass(name, spec, frozen=True, kw_only=True)
    publish(out, __name__, name)
    out.__doc__ = doc
    return out


def _f(default: Any = dataclasses.MISSING, *, gt: float | None = None, ge: float | None = None,
       le: float | None = None) -> Any:  # fmt: skip
    meta = {"range": Range(gt=gt, ge=ge, le=le)} if (gt, ge, le) != (None, None, None) else {}
    if isinstance(default, list | dict):
        return dataclasses.field(default_factory=lambda: default, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


# ------------------------------------------------------------------------------ the groups
@functools.cache
def _groups() -> dict[str, Any]:
    from get_jax.dout.ladder import LadderProposerConfig
    from get_jax.dout.loop import LoopConfig
    from get_jax.dout.openai_client import OpenAIProposerConfig
    from get_jax.dout.simulated import SimulatedProposerConfig
    from get_jax.mapping.esdf import EsdfParams, EsdfSpec
    from get_jax.mapping.octomap import OctoMapParams, OctoMapSpec
    from get_jax.mapping.roadmap import RoadmapParams, RoadmapSpec
    from get_jax.memory.gmm import GMMParams, GMMSpec
    from get_jax.perception.panorama import PanoramaParams, PanoramaSpec, RenderConfig
    from get_jax.planning.local_target import LocalTargetParams, LocalTargetSpec
    from get_jax.planning.trajectory import TrajectoryParams, TrajectorySpec
    from get_jax.planning.tsp import TSPConfig
    from get_jax.runtime.bundle import ExportConfig
    from get_jax.search.agent import AgentConfig
    from get_jax.search.baselines.frontier_nearest import FrontierNearestConfig
    from get_jax.search.baselines.frontier_tsp import FrontierTspConfig
    from get_jax.search.baselines.hierarchical_coverage import HierarchicalCoverageConfig
    from get_jax.search.baselines.semantic_frontier import SemanticFrontierConfig
    from get_jax.search.candidates import CandidateConfig
    from get_jax.search.get import GetConfig
    from get_jax.search.mapstack import MapStackConfig
    from get_jax.search.motion import MotionConfig
    from get_jax.sim.camera import CameraSpec
    from get_jax.sim.detector import DetectorSpec
    from get_jax.sim.episode import LatencySpec
    from get_jax.sim.lidar import LidarSpec
    from get_jax.sim.robot import RobotSpec
    from get_jax.sim.scene_spec import SceneSpec

    xyz = tuple[float, float, float]
    robot = mirror(RobotSpec, extra=(
        ("max_collisions", int, _f(0, ge=0)),  # > 0: the episode fails after this many
        ("explore_radius_m", float, _f(15.0, gt=0)),  # ground-truth explored area radius
    ))  # fmt: skip
    sensor = _node(
        "SensorConfig", "``sensor.*``: the simulator's sensors and base (configs/sensor/).",
        lidar=mirror(LidarSpec), camera=mirror(CameraSpec), detector=mirror(DetectorSpec),
        robot=robot, latency=mirror(LatencySpec),
    )  # fmt: skip
    camera = _node(
        "PerceptionCamera", "``perception.camera``: T_body_lidar and T_lidar_camera (xyz, rpy).",
        lidar_xyz_m=(xyz, _f([0.0, 0.0, 0.45])), lidar_rpy_rad=(xyz, _f([0.0, 0.0, 0.0])),
        lidar_camera_xyz_m=(xyz, _f([0.0, 0.0, 0.15])),
        lidar_camera_rpy_rad=(xyz, _f([0.0, 0.0, 0.0])),
    )  # fmt: skip
    astar = _node(
        "AStarConfig", "``planner.astar`` (read by get_jax.search.motion.MotionPlanner; the "
        "obstacle inflation is ``search.motion.inflate_radius_m``).",
        unknown_is_obstacle=(bool, _f(False)), shortcut=(bool, _f(True)),
        corner_rule=(typing.Literal["strict", "loose"], _f("strict")),
    )  # fmt: skip
    planner = _node(
        "PlannerConfig", "``planner``: local target rules, A*, trajectory refinement.",
        astar=astar,
        local_target=_node("LocalTargetConfig", "``planner.local_target``",
                           spec=mirror(LocalTargetSpec), params=mirror(LocalTargetParams)),
        trajectory=_node("TrajectoryConfig", "``planner.trajectory``",
                         knot_spacing_m=(float, _f(0.3, gt=0)),
                         v_nominal_mps=(float, _f(0.8, gt=0)),
                         spec=mirror(TrajectorySpec), params=mirror(TrajectoryParams)),
    )  # fmt: skip
    groups: dict[str, Any] = {
        "scene": mirror(SceneSpec),
        "sensor": sensor,
        "evaluator": evaluator_schema(),
        "octomap": _node(
            "OctoMapConfig", "``octomap``", spec=mirror(OctoMapSpec), params=mirror(OctoMapParams)
        ),
        "esdf": _node("EsdfConfig", "``esdf``", spec=mirror(EsdfSpec), params=mirror(EsdfParams)),
        "roadmap": _node(
            "RoadmapConfig", "``roadmap``", spec=mirror(RoadmapSpec), params=mirror(RoadmapParams)
        ),
        "perception": _node(
            "PerceptionConfig",
            "``perception``",
            spec=mirror(PanoramaSpec),
            params=mirror(PanoramaParams),
            camera=camera,
            render=mirror(RenderConfig),
        ),
        "planner": planner,
        "memory": _node(
            "MemoryConfig",
            "``memory``: the task probability map and its file.",
            spec=mirror(GMMSpec),
            params=mirror(GMMParams),
            path=(str | None, _f(None)),
        ),
        "tsp": mirror(TSPConfig),
        "search": _node(
            "SearchConfig",
            "``search``: map stack, motion, candidates, agent.",
            map=mirror(MapStackConfig),
            motion=mirror(MotionConfig),
            candidates=mirror(CandidateConfig),
            agent=mirror(AgentConfig),
        ),
        "logger": LoggerConfig,
        "run": RunConfig,
        "loop": mirror(LoopConfig),
        "export": mirror(ExportConfig),
    }
    kind = ("kind", str, _f(dataclasses.MISSING))
    groups["method"] = {
        "get": mirror(GetConfig),
        "frontier_nearest": mirror(FrontierNearestConfig),
        "frontier_tsp": mirror(FrontierTspConfig),
        "hierarchical_coverage": mirror(HierarchicalCoverageConfig),
        "semantic_frontier": mirror(SemanticFrontierConfig),
    }
    sim = mirror(SimulatedProposerConfig, extra=(kind, ("name", str, _f("simulated"))))
    openai = mirror(OpenAIProposerConfig, extra=(kind,))
    ladder = mirror(LadderProposerConfig)
    groups["proposer"] = {
        "simulated": sim, "openai": openai, "random": ladder, "heading": ladder,
        "oracle": ladder, "replay": ReplayConfig,
    }  # fmt: skip
    return groups


@dataclasses.dataclass(frozen=True, kw_only=True)
class ReplayConfig:
    """``configs/proposer/replay.yaml``: a recorded cassette (get_jax.dout.replay)."""

    kind: str = "replay"
    name: str = "replay"
    mode: typing.Literal["replay", "record"] = "replay"
    cassette: str = "outputs/cassettes/dout.jsonl"
    on_miss: typing.Literal["error", "fallback"] = "error"
    prompt: str = "dout_v1"


@dataclasses.dataclass(frozen=True, kw_only=True)
class LoggerConfig:
    """``configs/logger/``: experiment logging (experiments/logger.py)."""

    kind: typing.Literal["none", "wandb", "wandb_offline"] = "none"
    project: str = "get_jax"
    entity: str | None = None  # wandb user or team; null = the account's default
    group: str | None = None  # null = the sweep folder's name in a multirun
    name: str | None = None  # null = "<job name>-<job number>" in a multirun
    tags: list[str] = dataclasses.field(default_factory=list)
    notes: str | None = None


@dataclasses.dataclass(frozen=True, kw_only=True)
class RunConfig:
    """``run``: what the main job runs (get_jax.sim.runner.run_from_config)."""

    seeds: tuple[int, ...] = (0,)  # one world + task per seed
    episodes: int = _f(1, gt=0)  # episodes per seed (same world, task and start)
    keep_map: bool = True  # repeated episodes start from the previous episode's octomap
    change_task: bool = False  # true: episodes after the first draw a new start and target
    move_target: bool = False  # true: every episode keeps the task and start, and from episode
    # move_from_episode on the target stands at one other place of its tag, drawn once per seed
    # at least move_min_distance_m from its own (Scene.moved_task): the task map's memory of
    # the old place is out of date
    move_from_episode: int = _f(1, gt=0)  # with move_target: the first episode of the moved target
    move_min_distance_m: float = _f(30.0, ge=0)  # with move_target: the new place's least
    # distance from the old (m), so that the old place's task-map component does not cover it
    task: str | None = None  # instance name (e.g. vehicle-3); null: drawn with the seed
    start: tuple[float, float, float] | None = None  # [x, y, yaw]; null: random free start
    time_budget_s: float | None = _f(None, gt=0)  # null: the scene's time_budget_s
    png: bool = True  # top-down picture per episode
    record_sequence: bool = True  # the decisions' inputs as a dout.sequence .npz per episode
    task_map_path: str | None = None  # null: <output_dir>/task_maps_seed<seed>.json
    progress_every: int = _f(10, gt=0)  # progress line every this many decisions
    oracle_tau: bool = True  # each DoUT record gets the oracle's ranking and Kendall tau
    resume: bool = False  # true: keep the seeds whose every episode an earlier, stopped run of
    # this config wrote to the output folder's episodes.jsonl; run the others from their first

    def __post_init__(self) -> None:
        if not self.seeds:
            raise ConfigError("run.seeds: must name at least one seed")


@functools.cache
def _evaluator_schema(names: tuple[str, ...] | None) -> type:
    from get_jax.dout import advisory as adv

    table = adv.resolve(names) if names else adv.CRITERIA
    fields = [
        ("num_segments", int, _f(11, gt=0)),
        ("nan_policy", typing.Literal["raise", "last"], _f("raise")),
        ("criteria", list[str] | None, _f(None)),
    ]
    for c in table:
        fields.append((c.weight_key, float, _f(c.default_weight, ge=0)))  # weights >= 0
    for q in adv.parameters(table):
        fields.append((q.name, float, _f(q.default, ge=0)))
    out = dataclasses.make_dataclass("EvaluatorConfig", fields, frozen=True, kw_only=True)
    publish(out, __name__, "EvaluatorConfig" + ("_" + "_".join(names) if names else ""))
    out.__doc__ = "``evaluator``: one weight w_<name> per criterion of the table, its parameters."
    return out


def evaluator_schema(criteria: Any = None) -> type:
    """The evaluator group's schema for the criteria table named by ``criteria`` (None: the
    default table, get_jax.dout.advisory.CRITERIA)."""
    return _evaluator_schema(tuple(str(c) for c in criteria) if criteria else None)


GROUPS = (
    "scene", "sensor", "method", "proposer", "evaluator", "octomap", "esdf", "roadmap",
    "perception", "planner", "memory", "tsp", "search", "logger", "run",
)  # fmt: skip
MAIN_GROUPS = GROUPS  # the main job's root (configs/config.yaml)
# groups the main root holds as null, set only by another entry point's root config:
# ``export`` by get-export (configs/get_export.yaml)
OPTIONAL_GROUPS = ("export",)
# groups whose options start with ``defaults: [schema, _self_]`` (complete when composed alone,
# ``+planner=default``); scene and sensor files are also read without Hydra
# (get_jax.sim.scene_spec.load_yaml_config, benchmarks): the root schema types them
SELF_TYPED = ("evaluator", "octomap", "esdf", "roadmap", "perception", "planner", "memory", "tsp",
              "search", "logger")  # fmt: skip


def schema(group: str, option: Mapping[str, Any] | None = None) -> type:
    """The schema of ``group``; for ``method`` / ``proposer`` that of ``option``'s
    ``name`` / ``kind``; for ``evaluator`` the table ``option.criteria`` names."""
    g = _groups()[group]
    option = option or {}
    if group == "evaluator":
        return evaluator_schema(option.get("criteria"))
    if isinstance(g, dict):
        key = "name" if group == "method" else "kind"
        which = option.get(key, "get" if group == "method" else None)
        if which not in g:
            raise ConfigError(f"{group}.{key}={which!r}: must be one of {sorted(g)}")
        return g[which]
    return g


def _plain(cfg: Any) -> Any:
    try:
        from omegaconf import DictConfig, ListConfig, OmegaConf

        if isinstance(cfg, DictConfig | ListConfig):
            return OmegaConf.to_container(cfg, resolve=True)
    except ImportError:  # pragma: no cover - the runtime may run without omegaconf
        pass
    return cfg


def check_group(group: str, node: Any) -> Any:
    """The checked schema object of one group's node (ConfigError naming the key)."""
    try:
        node = _plain(node)
    except Exception as e:  # an interpolation that does not resolve, a missing value
        raise ConfigError(f"{group}: {_one_line(e)}") from None
    if not isinstance(node, Mapping):
        raise ConfigError(f"{group}={node!r}: must be a mapping")
    return build(schema(group, node), node, group)


def check(cfg: Any, groups: tuple[str, ...] | None = None) -> dict[str, Any]:
    """Validate a composed config: keys Hydra let ``+`` add, then every group present (or
    ``groups``) against its schema. Returns ``{group: checked schema object}``; raises
    :class:`~get_jax.config.ConfigError` naming the first bad key."""
    try:
        from omegaconf import DictConfig

        if isinstance(cfg, DictConfig):
            extra = unknown_keys(cfg)
            if extra:
                raise ConfigError(f"unknown key {extra[0]}")
    except ImportError:  # pragma: no cover
        pass
    names = groups if groups is not None else tuple(g for g in GROUPS if g in cfg)
    names += tuple(g for g in OPTIONAL_GROUPS if cfg.get(g) is not None and g not in names)
    return {g: check_group(g, cfg[g]) for g in names}


def _one_line(e: BaseException) -> str:
    return " ".join(str(e).split())


# ------------------------------------------------------------------------------ ConfigStore
def _root(name: str, groups: Mapping[str, Any], optional: Mapping[str, Any] = {}) -> type:
    fields = [(g, t | None, dataclasses.field(default=None)) for g, t in optional.items()]
    for g, t in groups.items():
        if t is Any:
            fields.append((g, Any, dataclasses.field(default=None)))
        else:
            fields.append((g, t, _sub(t)))
    out = dataclasses.make_dataclass(name, fields, frozen=True, kw_only=True)
    return publish(out, __name__, name)


def register() -> bool:
    """Store the Hydra twins in the ConfigStore (module docstring). False without Hydra."""
    try:
        from hydra.core.config_store import ConfigStore
    except ImportError:  # pragma: no cover - the runtime runs without Hydra
        return False
    cs = ConfigStore.instance()
    g = _groups()
    typed = {k: g[k] for k in MAIN_GROUPS if k not in ("method", "proposer")}
    optional = {k: g[k] for k in OPTIONAL_GROUPS}
    root = _root("MainConfig", {**typed, "method": Any, "proposer": Any}, optional)
    cs.store(name="main_schema", node=schema_of(root))
    for group in ("method", "proposer"):
        for option, cls in g[group].items():
            cs.store(group=group, name=f"schema_{option}", node=schema_of(cls))
    for group in SELF_TYPED:
        cs.store(group=group, name="schema", node=schema_of(g[group]))
    return True


register()
