"""Shared set-up of the simulator benchmarks: the campus scene and representative robot poses."""

from __future__ import annotations

import numpy as np

from get_jax.sim.metrics import traversable
from get_jax.sim.scene import generate
from get_jax.sim.scene_spec import load_scene_spec

POSE_GROUND = ("road", "sidewalk", "lawn", "parking", "ground", "corridor", "walkway")


def scene_and_poses(name: str = "campus", seed: int = 0, n_poses: int = 10):
    """The scene and ``n_poses`` random (x, y, yaw) poses on free ground (seeded)."""
    scene = generate(load_scene_spec(name), seed)
    w = scene.world
    free = traversable(scene, 0.5)
    ground = np.isin(w.ground_class, [w.class_id(c) for c in POSE_GROUND if c in w.class_names])
    cells = np.argwhere(free & ground)
    rng = np.random.default_rng(123)
    pick = cells[rng.choice(len(cells), n_poses, replace=False)]
    xs, ys = w.cell_centres()
    poses = np.stack([xs[pick[:, 0]], ys[pick[:, 1]], rng.uniform(-np.pi, np.pi, n_poses)], -1)
    return scene, poses
