"""Every option of every config group composes with the root config of the main job, checks
against its schema (get_jax.schemas) and builds its objects; YAML files hold only values that
differ from the schema's defaults; bad values end the main job at start-up (exit 2, one line)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import yaml
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from get_jax import schemas
from get_jax.config import ConfigError

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
# Groups selected by the root config's defaults list; sensor is mounted five times (one file per
# mount point: configs/sensor/<mount>.yaml).
GROUPS = [
    "scene", "method", "proposer", "evaluator", "octomap", "esdf", "roadmap", "perception",
    "planner", "memory", "tsp", "search", "logger",
]  # fmt: skip
SENSORS = ["lidar", "camera", "detector", "robot", "latency"]
CASES = [(g, p.stem) for g in GROUPS for p in sorted((CONFIGS / g).glob("*.yaml"))]


def _compose(overrides=()):
    with initialize_config_dir(str(CONFIGS), version_base="1.3"):
        return compose(config_name="config", overrides=list(overrides))


def _build_objects(cfg, group: str) -> list:
    """Every library object the group's node configures, through its own from_config."""
    from get_jax.dout.evaluator import Evaluator
    from get_jax.dout.factory import make_proposer
    from get_jax.dout.loop import LoopConfig
    from get_jax.mapping import esdf, octomap, roadmap
    from get_jax.memory.store import TaskMapStore
    from get_jax.perception.panorama import config_from_dict
    from get_jax.planning.local_target import LocalTargetPlanner
    from get_jax.planning.trajectory import TrajectoryRefiner
    from get_jax.planning.tsp import TSPConfig
    from get_jax.search.agent import AgentConfig
    from get_jax.search.baselines import BASELINES
    from get_jax.search.candidates import CandidateConfig
    from get_jax.search.get import GetConfig
    from get_jax.search.mapstack import MapStackConfig
    from get_jax.search.motion import MotionConfig
    from get_jax.sim.scene_spec import SceneSpec

    node = OmegaConf.to_container(cfg[group], resolve=True)
    if group == "scene":
        return [SceneSpec.from_config(node)]
    if group == "method":
        if node["name"] == "get":
            return [GetConfig.from_config(node)]
        return [BASELINES[node["name"]].config_class.from_config(node)]
    if group == "proposer":
        if node["kind"] == "oracle":
            return [schemas.check_group("proposer", node)]  # built per world by the simulator
        if node["kind"] == "replay":
            import tempfile

            node = {**node, "cassette": tempfile.mkstemp(suffix=".jsonl")[1]}
        if node.get("api_key_env"):
            node = {**node, "api_key_env": None}  # no key in CI
        return [make_proposer(node), LoopConfig.from_config(node)]
    if group == "evaluator":
        return [Evaluator.from_config(node)]
    if group == "octomap":
        return list(octomap.config_to_spec_params(node))
    if group == "esdf":
        return list(esdf.config_to_spec_params(node))
    if group == "roadmap":
        return list(roadmap.config_to_spec_params(node))
    if group == "perception":
        return [config_from_dict(node)]
    if group == "planner":
        espec, _ = esdf.config_to_spec_params(OmegaConf.to_container(cfg.esdf, resolve=True))
        return [LocalTargetPlanner.from_config(node["local_target"]),
                TrajectoryRefiner.from_config(node["trajectory"], espec)]  # fmt: skip
    if group == "memory":
        return [TaskMapStore.from_config({**node, "path": None})]
    if group == "tsp":
        return [TSPConfig(**node)]
    if group == "search":
        return [MapStackConfig.from_config(node["map"]), MotionConfig.from_config(node["motion"]),
                CandidateConfig.from_config(node["candidates"]),
                AgentConfig.from_config(node["agent"])]  # fmt: skip
    if group == "logger":
        return [schemas.check_group("logger", node)]
    raise AssertionError(group)


@pytest.mark.parametrize(("group", "option"), CASES, ids=[f"{g}={o}" for g, o in CASES])
def test_option_composes_checks_and_builds(group, option):
    cfg = _compose([f"{group}={option}"])
    checked = schemas.check(cfg)
    assert set(checked) == set(schemas.MAIN_GROUPS)
    objects = _build_objects(cfg, group)
    assert objects and all(o is not None for o in objects)


def test_sensor_mounts_build():
    from get_jax.sim.runner import build_episode

    cfg = OmegaConf.to_container(_compose(["scene=small"]), resolve=True)
    episode = build_episode(cfg, 0)
    assert episode.lidar.points_per_scan == cfg["sensor"]["lidar"]["points_per_scan"]
    assert episode.detector.identify_range_m == cfg["sensor"]["detector"]["identify_range_m"]


def test_every_group_folder_is_covered():
    skip = {"hydra", "sensor", "experiment", "ablate", "export"}  # ablate: experiment overrides
    folders = {p.name for p in CONFIGS.iterdir() if p.is_dir()} - skip
    assert folders <= set(GROUPS), folders - set(GROUPS)


# ------------------------------------------------------------------ one place per value
def _default(cls, name):
    f = {f.name: f for f in dataclasses.fields(cls)}[name]
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return dataclasses.MISSING


def _same(a, b) -> bool:
    from get_jax.config import _plain

    a, b = _plain(a), _plain(b)
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b
    if isinstance(a, int | float) and isinstance(b, int | float):
        return float(a) == float(b)
    return a == b


def _duplicates(node: dict, cls: type, path: str) -> list[str]:
    out = []
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for k, v in node.items():
        if k == "defaults":
            continue
        assert k in fields, f"{path}.{k} is not a key of {cls.__name__}"
        t = fields[k].type
        if dataclasses.is_dataclass(t) and isinstance(v, dict):
            out += _duplicates(v, t, f"{path}.{k}")
        elif _same(_default(cls, k), v):
            out.append(f"{path}.{k}={v!r}")
    return out


def _yaml_files():
    for g in GROUPS:
        for p in sorted((CONFIGS / g).glob("*.yaml")):
            node = yaml.safe_load(p.read_text()) or {}
            option = [d for d in node.get("defaults", []) if str(d).startswith("schema_")]
            if option:  # method / proposer: the option's schema_<name|kind>
                key = "name" if g == "method" else "kind"
                node_for = {key: option[0].removeprefix("schema_")}
                yield p, schemas.schema(g, node_for), node
            else:
                yield p, schemas.schema(g, node), node
    sensor = {f.name: f.type for f in dataclasses.fields(schemas.schema("sensor"))}
    for mount in SENSORS:
        p = CONFIGS / "sensor" / f"{mount}.yaml"
        yield p, sensor[mount], yaml.safe_load(p.read_text()) or {}
    root = CONFIGS / "config.yaml"  # the main job's own values (interpolations are references)
    for g, node in (yaml.safe_load(root.read_text()) or {}).items():
        if g in schemas.GROUPS and isinstance(node, dict) and g not in ("method", "proposer"):
            yield root, schemas.schema(g, node), node


def test_yaml_files_hold_only_values_that_differ_from_the_schema_defaults():
    dups = []
    for p, cls, node in _yaml_files():
        dups += [f"{p.relative_to(CONFIGS)}: {d}" for d in _duplicates(node, cls, p.parent.name)]
    assert not dups, "YAML values equal to their schema default (one place per value):\n" + (
        "\n".join(dups)
    )


def test_a_changed_schema_default_reaches_the_composed_config(monkeypatch):
    """The composed value of every key a YAML file leaves out comes from the schema: change a
    default per group and the main job's config follows (nothing in YAML disagrees)."""
    from hydra.core.config_store import ConfigStore

    from get_jax.config import schema_of

    probes = {"tsp": ("iterations", 41), "search": ("agent.stuck_repeats", 4),
              "evaluator": ("w_turn", 1.75), "memory": ("params.fade_rate", 0.31),
              "planner": ("trajectory.spec.n_iterations", 39)}  # fmt: skip
    cs = ConfigStore.instance()
    for group, (key, value) in probes.items():
        node = OmegaConf.structured(schema_of(schemas.schema(group)))
        OmegaConf.update(node, key, value)
        cs.store(group=group, name="schema", node=node)
    try:
        cfg = _compose()
        for group, (key, value) in probes.items():
            assert OmegaConf.select(cfg, f"{group}.{key}") == value, (group, key)
    finally:
        schemas.register()
    assert _compose().tsp.iterations == 40


# ------------------------------------------------------------------ bad input at start-up
BAD = [
    ("+evaluator.w_saftey=0", r"unknown key evaluator\.w_saftey \(valid: \[.*'w_safety'"),
    ("evaluator.w_saftey=0", r"unknown key evaluator\.w_saftey \(valid: \[.*'w_safety'"),
    ("evaluator.w_safety=-1", r"evaluator\.w_safety=-1\.0: must be >= 0"),
    ("evaluator.d_safe_m=-1", r"evaluator\.d_safe_m=-1\.0: must be >= 0"),
    ("evaluator.w_turn=nan", r"evaluator\.w_turn=nan: must be finite"),
    ("search.map.octomap_resolution_m=0", r"search\.map\.octomap_resolution_m=0\.0: must be > 0"),
    ("proposer.max_retries=-1", r"unknown key proposer\.max_retries \(valid: "),
    ("evaluator.w_order=abc", r"evaluator\.w_order=abc: .*could not be converted to Float"),
    ("run.episodes=0", r"run\.episodes=0: must be > 0"),
    ("+search.agent.foo=1", r"unknown key search\.agent\.foo \(valid: \["),
    ("octomap.spec.capacity_blocks=0", r"octomap\.spec\.capacity_blocks=0: must be > 0"),
    ("octomap.spec.capacity_pages=0", r"octomap\.spec\.capacity_pages=0: must be > 0"),
    ("tsp.restarts=0", r"tsp\.restarts=0: must be > 0"),
    ("sensor.robot.radius_m=-0.1", r"sensor\.robot\.radius_m=-0\.1: must be > 0"),
]


@pytest.mark.parametrize(("override", "message"), BAD, ids=[b[0] for b in BAD])
def test_bad_values_end_the_main_job_at_start_up(override, message, capsys, tmp_path):
    from experiments.startup import precheck

    with pytest.raises(SystemExit) as e:
        precheck("get-search", str(CONFIGS), "config", [override, f"hydra.run.dir={tmp_path}/x"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith("get-search: "), err
    import re

    assert re.search(message, err), err
    assert not (tmp_path / "x").exists()  # nothing written


@pytest.mark.parametrize(
    "override",
    ["proposer.max_retries=-1", "proposer.timeout_s=0", "proposer.image.width=0",
     "proposer.image.format=gif"],
)  # fmt: skip
def test_bad_real_model_profile_values(override):
    cfg = _compose(["proposer=ollama", override])
    key = override.split("=")[0]
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        schemas.check(cfg)


def test_good_configs_pass_and_a_plain_dict_checks_without_hydra():
    cfg = _compose(["proposer=ollama", "method=frontier_tsp"])
    plain = OmegaConf.to_container(cfg, resolve=True)
    out = schemas.check(plain)  # a bundle's stored config: no Hydra needed
    assert out["method"].max_viewpoints == plain["method"]["max_viewpoints"]
    plain["evaluator"]["w_safety"] = -1.0
    with pytest.raises(ConfigError, match=r"evaluator\.w_safety=-1\.0: must be >= 0"):
        schemas.check(plain)
    assert np.isinf(schemas.check_group("esdf", plain["esdf"]).params.max_distance_m)
