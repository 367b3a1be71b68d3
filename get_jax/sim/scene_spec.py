"""Scene configuration (``configs/scene/*.yaml``): one static Spec per scene generator.

YAML keys equal the field names, so ``SceneSpec.from_config(cfg)`` (or ``SceneSpec(**cfg)``
with tuples) works. Validation happens at construction and raises ``ValueError`` naming the bad
field.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from get_jax.config import config_dict
from get_jax.pytree import spec_dataclass

CAMPUS_CLASSES = (
    "ground",
    "road",
    "sidewalk",
    "lawn",
    "parking",
    "building",
    "roof",
    "vehicle",
    "pedestrian",
    "tree",
)
BUILDINGS_CLASSES = (
    "ground",
    "lawn",
    "corridor",
    "walkway",
    "floor",
    "wall",
    "roof",
    "pillar",
    "door",
    "door_sign",
    "tree",
    "pedestrian",
    "sign_building_A",
    "sign_building_B",
    "sign_building_C",
    "sign_building_D",
)


def _tuplify(x: Any) -> Any:
    if isinstance(x, str):
        return x
    if isinstance(x, Mapping):
        return tuple((str(k), _tuplify(v)) for k, v in x.items())
    try:
        return tuple(_tuplify(v) for v in x)
    except TypeError:
        return x


@spec_dataclass
class SceneSpec:
    """Static description of a procedural scene (campus, buildings, small)."""

    scene: str = "campus"  # generator: "campus" | "buildings" | "small"
    size_x_m: float = 320.0  # world extent along x
    size_y_m: float = 210.0  # world extent along y
    resolution_m: float = 0.2  # column-map cell side
    block_cells: int = 8  # coarse DDA block side, cells
    class_names: tuple[str, ...] = CAMPUS_CLASSES  # class id -> name
    # campus layout
    road_width_m: float = 10.0  # carriageway incl. 2 m roadside parking strips
    sidewalk_width_m: float = 2.5  # ring inside every block
    block_size_range_m: tuple[float, float] = (60.0, 110.0)  # road spacing range
    building_height_range_m: tuple[float, float] = (6.0, 24.0)
    parking_fraction: float = 0.3  # share of lots that are parking areas
    lawn_fraction: float = 0.25  # share of lots that are lawns with trees
    parking_occupancy: float = 0.6  # fraction of stalls with a parked vehicle
    n_roadside_vehicles: int = 12  # vehicles parked along roads
    vehicle_size_m: tuple[float, float, float] = (4.5, 1.8, 1.5)  # length, width, height
    # buildings layout
    n_buildings: int = 4  # buildings A.. (the scene has exactly 4: A-D)
    building_depth_m: float = 28.0  # building extent across the corridor
    corridor_width_m: float = 3.0
    room_width_range_m: tuple[float, float] = (7.0, 9.5)
    wall_height_m: float = 3.2
    walkway_width_m: float = 4.0
    door_width_m: float = 1.2
    # moving agents
    n_pedestrians: int = 30
    n_moving_vehicles: int = 20
    pedestrian_speed_range_mps: tuple[float, float] = (0.8, 1.5)
    vehicle_speed_range_mps: tuple[float, float] = (2.5, 6.0)
    pedestrian_radius_m: float = 0.3
    pedestrian_height_m: float = 1.7
    # targets
    target_class: str = "vehicle"  # class of the searchable instances
    target_noun: str = ""  # what a task calls the target ("classroom"; "" = target_class)
    target_prior: tuple[tuple[str, float], ...] = (("parking", 0.85), ("roadside", 0.15))
    n_trees: int = 80  # trees placed on lawns
    identify_class: str = ""  # class whose pixels identify the target ("" = target_class)
    identify_range_m: float = 0.0  # > 0: overrides the detector's identification range
    # episode
    time_budget_s: float = 1500.0  # an episode ends (failure) after this much simulated time
    success_radius_m: float = 3.0  # success: within this distance of the identified target
    min_start_distance_m: float = 40.0  # random starts lie at least this far from the target

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, _tuplify(getattr(self, f.name)))
        for name in (
            "size_x_m",
            "size_y_m",
            "resolution_m",
            "road_width_m",
            "sidewalk_width_m",
            "building_depth_m",
            "corridor_width_m",
            "wall_height_m",
            "walkway_width_m",
            "door_width_m",
            "pedestrian_radius_m",
            "pedestrian_height_m",
        ):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and v > 0):
                raise ValueError(f"scene {self.scene!r}: {name} must be a positive size, got {v!r}")
        for name in ("n_pedestrians", "n_moving_vehicles", "n_roadside_vehicles", "n_trees"):
            if getattr(self, name) < 0:
                raise ValueError(f"scene {self.scene!r}: {name} must be >= 0")
        if self.block_cells < 1:
            raise ValueError("block_cells must be >= 1")
        for name in (
            "block_size_range_m",
            "building_height_range_m",
            "room_width_range_m",
            "pedestrian_speed_range_mps",
            "vehicle_speed_range_mps",
        ):
            lo, hi = getattr(self, name)
            if not (0 < lo <= hi):
                raise ValueError(f"scene {self.scene!r}: {name} needs 0 < lo <= hi, got {lo, hi}")
        if any(v <= 0 for v in self.vehicle_size_m) or len(self.vehicle_size_m) != 3:
            raise ValueError(f"vehicle_size_m must be 3 positive sizes, got {self.vehicle_size_m}")
        for name in ("parking_fraction", "lawn_fraction", "parking_occupancy"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must lie in [0, 1]")
        if len(set(self.class_names)) != len(self.class_names):
            raise ValueError(f"class_names has duplicates: {self.class_names}")
        if self.target_class not in self.class_names:
            raise ValueError(
                f"scene {self.scene!r}: target_class {self.target_class!r} is not one of its "
                f"classes {list(self.class_names)}"
            )
        if self.identify_class and self.identify_class not in self.class_names:
            raise ValueError(
                f"scene {self.scene!r}: identify_class {self.identify_class!r} is not one of its "
                f"classes {list(self.class_names)}"
            )
        for name in ("time_budget_s", "success_radius_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"scene {self.scene!r}: {name} must be positive")
        if self.identify_range_m < 0:
            raise ValueError("identify_range_m must be >= 0 (0 = the detector's default)")
        if self.min_start_distance_m < 0:
            raise ValueError("min_start_distance_m must be >= 0")
        if any(w < 0 for _, w in self.target_prior) or sum(w for _, w in self.target_prior) <= 0:
            raise ValueError(f"target_prior needs non-negative weights, got {self.target_prior}")

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> SceneSpec:
        """Build from a (Hydra/OmegaConf or plain) mapping; unknown keys are an error."""
        try:
            from omegaconf import DictConfig, OmegaConf

            if isinstance(cfg, DictConfig):
                cfg = OmegaConf.to_container(cfg, resolve=True)  # type: ignore[assignment]
        except ImportError:  # pragma: no cover
            pass
        cfg = config_dict(cls, cfg, "scene config")
        return cls(**dict(cfg))

    def prior(self) -> dict[str, float]:
        return dict(self.target_prior)


CONFIG_DIR = Path(__file__).resolve().parents[2] / "configs"


def load_yaml_config(group: str, name: str) -> dict[str, Any]:
    """``configs/<group>/<name>.yaml`` as a plain dict (no Hydra needed)."""
    import yaml

    path = CONFIG_DIR / group / f"{name}.yaml"
    if not path.is_file():
        options = sorted(p.stem for p in (CONFIG_DIR / group).glob("*.yaml"))
        raise FileNotFoundError(f"no config {path}; {group} options are {options}")
    return yaml.safe_load(path.read_text()) or {}


def load_scene_spec(name: str, **overrides: Any) -> SceneSpec:
    """The SceneSpec of ``configs/scene/<name>.yaml`` with field overrides."""
    cfg = load_yaml_config("scene", name)
    cfg.update(overrides)
    return SceneSpec.from_config(cfg)
