"""Search episodes: ``reset(seed, task, start)`` and ``step(command) -> Observation``.

Time. Simulated time advances with motion. One ``step`` is one decision cycle: the observation
handed out at time ``t`` is what the agent decides on; its decision takes the cycle latency
``L`` (the latency model, paper Table 3: segmentation 1850 ms, semantic match 6.9 ms, network
43 ms, model response 528 ms, trajectory 8.6 ms). During ``[t, t + L]`` the robot keeps
following the *previous* command, as the real robot does while it reasons; the new command
takes over at ``t + L``, when the next observation is captured. A time-parameterised
trajectory is tracked in absolute time (``Command.t0_s``), so an agent that knows its latency
starts its trajectory at ``t + L``.

Success: the episode ends in success once the target has been identified by the detector and
the robot is within ``success_radius_m`` of it. It ends in failure when the time budget is spent
(``failure_cause``: ``"target_never_seen"`` or ``"seen_not_reached"``) or when ``max_collisions``
(if > 0) is reached (``"collision"``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np

from get_jax.config import config_dict
from get_jax.pytree import spec_dataclass
from get_jax.sim.camera import CameraSpec, PanoramaCamera
from get_jax.sim.detector import DetectorSpec, detect
from get_jax.sim.lidar import LidarSpec, lidar_scan
from get_jax.sim.metrics import ExploredArea, shortest_path_length_m, traversable
from get_jax.sim.robot import Robot, RobotSpec, RobotState
from get_jax.sim.scene import Scene, Task
from get_jax.sim.scene_spec import load_yaml_config
from get_jax.types import Command, Observation, Pose

START_GROUND = ("sidewalk", "lawn", "parking", "ground", "corridor", "walkway")


@spec_dataclass
class LatencySpec:
    """Latency model (``configs/sensor/latency.yaml``), defaults = paper Table 3."""

    segmentation_ms: float = 1850.0  # panoramic segmentation
    semantic_match_ms: float = 6.9  # labelling the point cloud from the panorama
    network_ms: float = 43.0  # round trip to the language model
    model_response_ms: float = 528.0  # language-model response
    trajectory_ms: float = 8.6  # trajectory optimisation
    jitter_fraction: float = 0.0  # each part scaled by 1 + U(-j, j) per cycle (0 = fixed)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            if getattr(self, f.name) < 0:
                raise ValueError(f"LatencySpec.{f.name} must be >= 0")
        if self.jitter_fraction >= 1:
            raise ValueError("jitter_fraction must be < 1")

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> LatencySpec:
        cfg = config_dict(cls, cfg, "latency config")
        return cls(**dict(cfg))

    def parts_ms(self, model_calls: int = 1) -> dict[str, float]:
        """The parts of one cycle; the network round trip and the model's response are charged
        once per model call (a re-ask after a format error, DoT's four roles)."""
        if model_calls < 0:
            raise ValueError(f"model_calls must be >= 0, got {model_calls}")
        parts = {
            "segmentation_ms": self.segmentation_ms,
            "semantic_match_ms": self.semantic_match_ms,
            "trajectory_ms": self.trajectory_ms,
        }
        if model_calls:
            parts.update(network_ms=model_calls * self.network_ms,
                         model_response_ms=model_calls * self.model_response_ms)  # fmt: skip
        return parts

    def cycle_ms(self, model_calls: int = 1, rng: np.random.Generator | None = None) -> float:
        """Latency of one decision cycle with ``model_calls`` language-model calls."""
        parts = np.array(list(self.parts_ms(model_calls).values()))
        if self.jitter_fraction > 0 and rng is not None:
            parts = parts * (
                1 + rng.uniform(-self.jitter_fraction, self.jitter_fraction, parts.size)
            )
        return float(parts.sum())


@dataclasses.dataclass
class EpisodeInfo:
    """Ground truth and metrics of the running episode (DESIGN §5)."""

    task: Task
    start_pose: np.ndarray  # (3,) x, y, yaw
    shortest_path_m: float  # geodesic start -> success disc, for SPL
    time_s: float = 0.0
    path_length_m: float = 0.0
    collisions: int = 0  # contact episodes, static + moving
    collisions_static: int = 0  # of which with static geometry (blocked steps, not drive-through)
    n_steps: int = 0
    target_seen: bool = False  # in view at some observation (identified or not)
    target_identified: bool = False
    first_seen_s: float | None = None
    identified_s: float | None = None
    done: bool = False
    success: bool = False
    failure_cause: str = ""  # "", "target_never_seen", "seen_not_reached", "collision"
    explored_fraction: float = 0.0
    explored_history: list = dataclasses.field(default_factory=list)  # [(time_s, fraction)]
    path_xy_m: list = dataclasses.field(default_factory=list)  # poses at each control tick

    def spl_term(self) -> float:
        p, ell = self.path_length_m, self.shortest_path_m
        return float(ell / max(p, ell, 1e-12)) if self.success else 0.0

    def summary(self) -> dict[str, Any]:
        return {
            "target": self.task.instance_name,
            "target_tag": self.task.tag,
            "success": self.success,
            "failure_cause": self.failure_cause,
            "time_s": self.time_s,
            "path_length_m": self.path_length_m,
            "shortest_path_m": self.shortest_path_m,
            "spl": self.spl_term(),
            "collisions": self.collisions,
            "collisions_static": self.collisions_static,
            "collisions_moving": self.collisions - self.collisions_static,
            "n_steps": self.n_steps,
            "target_seen": self.target_seen,
            "first_seen_s": self.first_seen_s,
            "identified_s": self.identified_s,
            "explored_fraction": self.explored_fraction,
        }


def _check_command(cmd: Command) -> None:
    if not isinstance(cmd, Command):
        raise TypeError(f"step() needs a get_jax.types.Command, got {type(cmd).__name__}")
    if not (np.isfinite(cmd.v_mps) and np.isfinite(cmd.omega_radps)):
        raise ValueError(f"command velocities must be finite, got {cmd.v_mps}, {cmd.omega_radps}")
    if cmd.trajectory_xy_m is not None:
        traj = np.asarray(cmd.trajectory_xy_m)
        if traj.ndim != 2 or traj.shape[1] != 2 or traj.shape[0] < 1:
            raise ValueError(f"trajectory_xy_m must be (K, 2) with K >= 1, got {traj.shape}")
        if not np.all(np.isfinite(traj)):
            raise ValueError("trajectory_xy_m holds non-finite values")
        if not (np.isfinite(cmd.t0_s) and cmd.dt_s > 0):
            raise ValueError(
                f"trajectory needs a finite t0_s and dt_s > 0, got {cmd.t0_s}, {cmd.dt_s}"
            )


class Episode:
    """One robot in one scene. Not thread-safe; deterministic from the reset seed."""

    def __init__(
        self,
        scene: Scene,
        lidar: LidarSpec | None = None,
        camera: CameraSpec | None = None,
        detector: DetectorSpec | None = None,
        robot: RobotSpec | None = None,
        latency: LatencySpec | None = None,
        max_collisions: int = 0,
        explore_radius_m: float = 15.0,
    ):
        self.scene = scene
        self.lidar = lidar or LidarSpec()
        self.camera_spec = camera or CameraSpec()
        self.detector = detector or DetectorSpec()
        if scene.spec.identify_range_m > 0:  # the scene's own reading distance (door signs)
            self.detector = dataclasses.replace(
                self.detector, identify_range_m=scene.spec.identify_range_m
            )
        self.robot_spec = robot or RobotSpec()
        self.latency = latency or LatencySpec()
        self.max_collisions = int(max_collisions)
        self.explore_radius_m = float(explore_radius_m)
        self.camera = PanoramaCamera(self.camera_spec, scene.class_names)
        self.robot = Robot(self.robot_spec, scene)
        self.info: EpisodeInfo | None = None
        self.last_scan = None
        self.last_frame = None

    # -- set-up ---------------------------------------------------------------------------
    def _resolve_task(self, task: Task | str | None, rng: np.random.Generator) -> Task:
        if task is None:
            return self.scene.sample_task(rng)
        if isinstance(task, str):
            return self.scene.task(task)
        if task.class_name not in self.scene.class_names:
            raise ValueError(
                f"task class {task.class_name!r} is not a class of scene "
                f"{self.scene.spec.scene!r}: {list(self.scene.class_names)}"
            )
        return task

    def _check_start(self, start: np.ndarray) -> np.ndarray:
        start = np.asarray(start, np.float64).reshape(-1)
        if start.shape[0] == 2:
            start = np.array([start[0], start[1], 0.0])
        if start.shape != (3,) or not np.all(np.isfinite(start)):
            raise ValueError(f"start must be finite (x, y[, yaw]), got {start}")
        w = self.scene.world
        sx, sy = w.size_m
        if not (0 <= start[0] < sx and 0 <= start[1] < sy):
            raise ValueError(f"start {tuple(start[:2])} is outside the {sx} x {sy} m world")
        c = w.world_to_cell(start[:2])
        if self.scene.obstacle_grid(self.robot_spec.height_m)[c[0], c[1]]:
            raise ValueError(
                f"start {tuple(start[:2])} is inside an obstacle "
                f"({w.class_names[w.top_class()[c[0], c[1]]]})"
            )
        if not self.scene.is_free(start[:2], self.robot_spec.radius_m, self.robot_spec.height_m):
            raise ValueError(
                f"start {tuple(start[:2])} is too close to an obstacle for a robot "
                f"of radius {self.robot_spec.radius_m} m"
            )
        return start

    def _sample_start(self, rng: np.random.Generator, task: Task) -> np.ndarray:
        w = self.scene.world
        free = traversable(self.scene, self.robot_spec.radius_m + 0.2, self.robot_spec.height_m)
        ok_ground = np.isin(
            w.ground_class, [w.class_names.index(c) for c in START_GROUND if c in w.class_names]
        )
        cand = np.argwhere(free & ok_ground)
        xs, ys = w.cell_centres()
        pts = np.stack([xs[cand[:, 0]], ys[cand[:, 1]]], -1)
        far = np.hypot(*(pts - task.position_world_m[:2]).T) >= self.scene.spec.min_start_distance_m
        pts = pts[far]
        if len(pts) == 0:
            raise ValueError("no free start cell far enough from the target")
        for _ in range(20):
            p = pts[rng.integers(len(pts))]
            start = np.array([p[0], p[1], rng.uniform(-np.pi, np.pi)])
            if np.isfinite(self._shortest(start, task)):
                return start
        raise ValueError("could not find a start from which the target is reachable")

    def _shortest(self, start: np.ndarray, task: Task) -> float:
        return shortest_path_length_m(
            self.scene,
            start[:2],
            task.position_world_m[:2],
            self.scene.spec.success_radius_m,
            self.robot_spec.radius_m,
            self.robot_spec.height_m,
        )

    def reset(
        self, seed: int, task: Task | str | None = None, start: np.ndarray | None = None
    ) -> Observation:
        """Start an episode: ``task`` (a Task, an instance name, or None = drawn from the
        scene's prior with ``seed``) and ``start`` ((x, y[, yaw]), or None = random free start
        at least ``min_start_distance_m`` from the target)."""
        self.seed = int(seed)
        self.rng = np.random.default_rng([self.seed, 31])
        t = self._resolve_task(task, self.rng)
        s = self._check_start(start) if start is not None else self._sample_start(self.rng, t)
        self.state = RobotState(float(s[0]), float(s[1]), float(s[2]))
        self.active: Command | None = None
        self.time_s = 0.0
        self.scan_index = 0
        self.explored = ExploredArea.create(
            self.scene, self.robot_spec.radius_m, explore_radius_m=self.explore_radius_m
        )
        self.info = EpisodeInfo(task=t, start_pose=s.copy(), shortest_path_m=self._shortest(s, t))
        self.info.path_xy_m.append(s.copy())
        return self._observe()

    # -- stepping -------------------------------------------------------------------------
    def step(
        self, command: Command, latency_ms: float | None = None, model_calls: int = 1
    ) -> Observation:
        """Advance one decision cycle (see module doc) and return the next observation.

        ``latency_ms`` overrides the model's cycle latency (e.g. a measured one); otherwise the
        latency model charges ``model_calls`` network round trips and model responses (0: a
        cycle without a model call).
        """
        if self.info is None:
            raise RuntimeError("call reset() before step()")
        if self.info.done:
            raise RuntimeError("the episode is over; call reset()")
        _check_command(command)
        lat = (
            self.latency.cycle_ms(int(model_calls), self.rng)
            if latency_ms is None
            else float(latency_ms)
        )
        if not (np.isfinite(lat) and lat > 0):
            raise ValueError(f"latency_ms must be positive and finite, got {latency_ms}")
        dur = lat / 1000.0
        self.state, length, coll, trace = self.robot.advance(
            self.state, self.active, self.time_s, dur
        )
        self.active = command
        self.time_s += dur
        inf = self.info
        inf.path_length_m += length
        inf.collisions += coll
        inf.collisions_static += self.robot.last_static_collisions
        inf.n_steps += 1
        inf.path_xy_m.extend(trace)
        obs = self._observe()
        pos = np.array([self.state.x_m, self.state.y_m])
        near = np.hypot(*(pos - inf.task.position_world_m[:2])) <= self.scene.spec.success_radius_m
        if inf.target_identified and near:
            inf.done, inf.success = True, True
        elif self.max_collisions > 0 and inf.collisions >= self.max_collisions:
            inf.done, inf.failure_cause = True, "collision"
        elif self.time_s >= self.scene.spec.time_budget_s:
            inf.done = True
            inf.failure_cause = "seen_not_reached" if inf.target_seen else "target_never_seen"
        return obs

    def _observe(self) -> Observation:
        pose = self.state.pose()
        t = self.time_s
        scan = lidar_scan(self.lidar, self.scene, pose, t, self.scan_index, self.seed)
        frame = self.camera.render(self.scene, pose, t, self.scan_index, self.seed)
        self.scan_index += 1
        dets, dinfo = detect(self.detector, frame, self.scene, self.info.task)
        inf = self.info
        inf.time_s = t
        if dinfo["target_visible"] and not inf.target_seen:
            inf.target_seen, inf.first_seen_s = True, t
        if dinfo["target_identified"] and not inf.target_identified:
            inf.target_identified, inf.identified_s = True, t
        inf.explored_fraction = self.explored.observe(pose[:2], t)
        inf.explored_history = self.explored.history
        self.last_scan, self.last_frame = scan, frame
        return Observation(
            time_s=t,
            pose=Pose(position_m=np.array([pose[0], pose[1], 0.0]), yaw_rad=float(pose[2])),
            points_world=scan.points_world,
            panorama_rgb=frame.rgb,
            panorama_mask=frame.mask,
            detections=dets,
            T_world_camera=frame.T_world_camera,
        )


def _plain(cfg: Any) -> dict[str, Any]:
    try:
        from omegaconf import DictConfig, OmegaConf

        if isinstance(cfg, DictConfig):
            return OmegaConf.to_container(cfg, resolve=True)  # type: ignore[return-value]
    except ImportError:  # pragma: no cover
        pass
    return dict(cfg)


def episode_from_config(
    scene_cfg: Mapping[str, Any] | Scene, sensor_cfg: Mapping[str, Any], seed: int = 0
) -> Episode:
    """An Episode from a scene node (``configs/scene/*``, or a generated Scene) and a sensor
    node with ``lidar``, ``camera``, ``detector``, ``latency``, ``robot`` children
    (``configs/sensor/sim.yaml``). ``seed`` is the world seed."""
    from get_jax.sim.scene import generate
    from get_jax.sim.scene_spec import SceneSpec

    sensor = _plain(sensor_cfg)
    missing = {"lidar", "camera", "detector", "latency", "robot"} - set(sensor)
    if missing:
        raise ValueError(f"sensor config lacks {sorted(missing)} (use configs/sensor/sim.yaml)")
    scene = (
        scene_cfg
        if isinstance(scene_cfg, Scene)
        else generate(SceneSpec.from_config(_plain(scene_cfg)), seed)
    )
    rob_cfg = dict(sensor["robot"])
    max_coll = int(rob_cfg.pop("max_collisions", 0))
    explore_r = float(rob_cfg.pop("explore_radius_m", 15.0))
    return Episode(
        scene,
        lidar=LidarSpec.from_config(sensor["lidar"]),
        camera=CameraSpec.from_config(sensor["camera"]),
        detector=DetectorSpec.from_config(sensor["detector"]),
        robot=RobotSpec.from_config(rob_cfg),
        latency=LatencySpec.from_config(sensor["latency"]),
        max_collisions=max_coll,
        explore_radius_m=explore_r,
    )


def make_episode(scene: Scene | str = "campus", seed: int = 0, **scene_overrides: Any) -> Episode:
    """An Episode from ``configs/scene/<scene>.yaml`` and the ``configs/sensor`` files (no Hydra
    needed); ``seed`` is the world seed."""
    from get_jax.sim.scene_spec import load_scene_spec

    sensor = {
        k: load_yaml_config("sensor", k)
        for k in ("lidar", "camera", "detector", "latency", "robot")
    }
    if isinstance(scene, str):
        scene_node: Any = load_scene_spec(scene, **scene_overrides)
        from get_jax.sim.scene import generate

        scene = generate(scene_node, seed)
    return episode_from_config(scene, sensor, seed)
