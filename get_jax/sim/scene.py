"""A generated scene: static world + moving agents + searchable targets, and the task type.

``generate(spec, seed)`` dispatches on ``spec.scene`` (``campus``, ``buildings``, ``small``) and
is deterministic: the same spec and seed give the same scene, bit for bit
(``scene.world.fingerprint()``).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from get_jax.sim.agents import AgentSet
from get_jax.sim.scene_spec import SceneSpec
from get_jax.sim.worlds import ColumnWorld


@dataclasses.dataclass(frozen=True)
class Task:
    """What to find: one named instance (the detector identifies it only up close)."""

    instance_name: str  # e.g. "vehicle-17", "A-105"
    class_name: str  # generic class, e.g. "vehicle", "door"
    position_world_m: np.ndarray  # (3,) float64, ground-truth position (goal point)
    size_m: float  # object size, feeds the task map's sigma^2
    instance_id: int  # index into the world's instances
    tag: str = ""  # prior category it was drawn from ("parking", "roadside", "A", ...)


@dataclasses.dataclass(frozen=True)
class Scene:
    spec: SceneSpec
    world: ColumnWorld
    agents: AgentSet
    target_candidates: tuple[tuple[int, str], ...]  # (instance id, prior tag) of each target
    robot_ground_classes: tuple[str, ...]  # floor classes the robot may drive on

    @property
    def class_names(self) -> tuple[str, ...]:
        return self.world.class_names

    @property
    def target_class(self) -> str:
        return self.spec.target_class

    def task(self, instance_name: str) -> Task:
        """The task of finding the named instance (it must be a target candidate)."""
        inst = self.world.instance_by_name(instance_name)
        tags = dict(self.target_candidates)
        if inst.instance_id not in tags:
            raise ValueError(
                f"{instance_name!r} is not a searchable target of scene {self.spec.scene!r}"
            )
        cls = self.class_names[inst.class_id]
        if cls != self.spec.target_class:
            raise ValueError(
                f"target {instance_name!r} has class {cls!r}, not the scene's "
                f"target class {self.spec.target_class!r}"
            )
        return Task(
            instance_name=inst.name,
            class_name=cls,
            position_world_m=np.array(inst.position_world_m, np.float64),
            size_m=inst.size_m,
            instance_id=inst.instance_id,
            tag=tags[inst.instance_id],
        )

    def sample_task(self, rng: np.random.Generator | int) -> Task:
        """Draw a target from the scene's prior: a tag by ``target_prior``, then uniformly."""
        rng = np.random.default_rng(rng)
        prior = self.spec.prior()
        tags = sorted({t for _, t in self.target_candidates})
        weights = np.array([prior.get(t, 0.0) for t in tags])
        if not self.target_candidates:
            raise ValueError(f"scene {self.spec.scene!r} has no target candidates")
        if weights.sum() <= 0:
            raise ValueError(f"target_prior {prior} gives no weight to the tags {tags}")
        tag = tags[rng.choice(len(tags), p=weights / weights.sum())]
        ids = [i for i, t in self.target_candidates if t == tag]
        return self.task(self.world.instances[ids[rng.integers(len(ids))]].name)

    def moved_task(
        self, task: Task, rng: np.random.Generator | int, min_distance_m: float = 0.0
    ) -> Task:
        """``task``'s target moved: it trades places with another target candidate of the same
        prior tag (a vehicle parked elsewhere in its kind of place) at least ``min_distance_m``
        from it, drawn uniformly with ``rng``. The name stays the task's; the place, size and
        instance become the other's (the two objects swap, so the world's geometry is
        unchanged)."""
        rng = np.random.default_rng(rng)
        here = np.asarray(task.position_world_m, np.float64)[:2]

        def far_enough(i: int) -> bool:
            there = np.asarray(self.world.instances[i].position_world_m, np.float64)[:2]
            return bool(np.linalg.norm(there - here) >= min_distance_m)

        others = [
            i
            for i, t in self.target_candidates
            if t == task.tag and i != task.instance_id and far_enough(i)
        ]
        if not others:
            raise ValueError(
                f"target {task.instance_name!r} cannot move: scene {self.spec.scene!r} has no "
                f"other target candidate with its tag {task.tag!r} at least {min_distance_m} m "
                "from it"
            )
        inst = self.world.instances[others[rng.integers(len(others))]]
        return dataclasses.replace(
            task,
            position_world_m=np.array(inst.position_world_m, np.float64),
            size_m=inst.size_m,
            instance_id=inst.instance_id,
        )

    def obstacle_grid(self, height_m: float = 1.2) -> np.ndarray:
        """(nx, ny) bool: static geometry in the robot's height band ``[0.05, height_m]``."""
        cache = self.__dict__.setdefault("_obstacles", {})
        if height_m not in cache:
            cache[height_m] = self.world.occupancy_band(0.05, height_m)
        return cache[height_m]

    def clearance_map(self, height_m: float = 1.2) -> np.ndarray:
        """(nx, ny) float32: distance (m) from each cell centre to the nearest obstacle cell's
        boundary (cell-centre EDT minus half a cell; 0 inside obstacles and off the map)."""
        cache = self.__dict__.setdefault("_clearance", {})
        if height_m not in cache:
            from scipy.ndimage import distance_transform_edt

            obst = self.obstacle_grid(height_m)
            pad = np.pad(~obst, 1, constant_values=False)  # outside the map blocks
            r = self.world.resolution_m
            d = distance_transform_edt(pad)[1:-1, 1:-1] * r - 0.5 * r
            cache[height_m] = np.maximum(d, 0.0).astype(np.float32)
        return cache[height_m]

    def is_free(self, xy_m: np.ndarray, radius_m: float, height_m: float = 1.2) -> bool:
        """True when a disc of ``radius_m`` at ``xy_m`` clears the static obstacles."""
        w = self.world
        c = w.world_to_cell(np.asarray(xy_m, np.float64)[:2])
        nx, ny = w.shape
        if not (0 <= c[0] < nx and 0 <= c[1] < ny):
            return False
        return bool(self.clearance_map(height_m)[c[0], c[1]] >= radius_m)


def generate(spec: SceneSpec, seed: int = 0) -> Scene:
    """Generate the scene ``spec.scene`` from ``seed`` (deterministic)."""
    if spec.scene == "campus":
        from get_jax.sim.campus import generate_campus

        return generate_campus(spec, int(seed))
    if spec.scene == "buildings":
        from get_jax.sim.buildings import generate_buildings

        return generate_buildings(spec, int(seed))
    if spec.scene == "small":
        from get_jax.sim.campus import generate_campus

        return generate_campus(spec, int(seed))
    raise ValueError(f"unknown scene generator {spec.scene!r} (campus, buildings, small)")
