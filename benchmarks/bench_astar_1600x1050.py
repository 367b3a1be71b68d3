"""A* on a 1600×1050 grid, corner to corner, against pyastar2d in the same run.

Maps: random axis-aligned rectangles ("blocky" obstacles) until 10% of the cells are blocked
(sides up to 40 cells), 5 seeds, corners kept free; plus a harder map (25%, sides up to 120
cells). Ours: ``get_jax.planning.astar.astar`` with optimal √2 diagonals, no corner cutting and
no direct-line shortcut. Reference: ``pyastar2d.astar_path(allow_diagonal=True)`` (diagonal
steps cost 1 there, so its paths are not √2-optimal; it may also cut corners). Our costs are
checked against scipy's Dijkstra on the same graph for one map. Bar: median ratio ≤ 1.0 on the
10% maps, with optimal costs.
"""

from __future__ import annotations

import math

import numpy as np
import pyastar2d

from benchmarks.common import median, setup, time_ms, write_result
from get_jax.planning.astar import astar, distance_matrix, distances_from

SHAPE = (1600, 1050)


def blocky_map(seed: int, fill: float, max_side: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    obs = np.zeros(SHAPE, bool)
    blocked, target = 0, fill * obs.size
    while blocked < target:
        w, h = rng.integers(2, max_side + 1, size=2)
        x, y = rng.integers(0, SHAPE[0]), rng.integers(0, SHAPE[1])
        blocked += w * h - int(obs[x : x + w, y : y + h].sum())
        obs[x : x + w, y : y + h] = True
    obs[:8, :8] = False
    obs[-8:, -8:] = False
    return obs


def run_case(obs: np.ndarray, runs: int):
    start, goal = np.array([0, 0]), np.array([SHAPE[0] - 1, SHAPE[1] - 1])
    weights = np.where(obs, np.inf, 1.0).astype(np.float32)
    res = astar(obs, start, goal, shortcut=False)
    ours = time_ms(lambda: astar(obs, start, goal, shortcut=False), runs=runs, block=False)
    ref = time_ms(
        lambda: pyastar2d.astar_path(weights, (0, 0), tuple(goal), allow_diagonal=True),
        runs=runs,
        block=False,
    )
    ref_path = pyastar2d.astar_path(weights, (0, 0), tuple(goal), allow_diagonal=True)
    if ref_path is None:
        return res, ours, ref, math.inf
    d = np.abs(np.diff(ref_path, axis=0)).sum(1)
    ref_cost = float(np.sum(np.where(d == 2, math.sqrt(2.0), 1.0)))
    return res, ours, ref, ref_cost


def main() -> None:
    setup()
    astar(np.zeros((4, 4), bool), np.array([0, 0]), np.array([3, 3]), shortcut=False)  # compile
    ours_all, ref_all, cases = [], [], []
    for seed in range(5):
        obs = blocky_map(seed, 0.10, 40)
        res, ours, ref, ref_cost = run_case(obs, runs=5)
        ours_all.append(median(ours))
        ref_all.append(median(ref))
        cases.append(
            dict(
                seed=seed,
                fill=float(obs.mean()),
                ours_ms=median(ours),
                ref_ms=median(ref),
                cost_cells=res.cost_cells,
                ref_path_sqrt2_cost_cells=ref_cost,
                n_expanded=res.n_expanded,
                found=res.found,
            )
        )
    # optimality on one map: the full distance field from the start (our Dijkstra) at the goal
    obs0 = blocky_map(0, 0.10, 40)
    dij = distances_from(obs0, np.array([0, 0]))[-1, -1]
    optimal = abs(dij - cases[0]["cost_cells"]) < 1e-9
    # the first seed from 100 on whose 25% map connects the corners
    hard_seed = next(
        s
        for s in range(100, 200)
        if np.isfinite(distances_from(blocky_map(s, 0.25, 120), np.array([0, 0]))[-1, -1])
    )
    hard = blocky_map(hard_seed, 0.25, 120)
    h_res, h_ours, h_ref, h_ref_cost = run_case(hard, runs=3)
    # TSP matrix: 20 free cells of the seed-0 map, multi-goal A* vs one full Dijkstra per source
    rng = np.random.default_rng(7)
    free = np.argwhere(~obs0)
    cells = free[rng.choice(len(free), 20, replace=False)]
    dm_ms = time_ms(lambda: distance_matrix(obs0, cells), runs=3, warmup=1, block=False)
    dm = distance_matrix(obs0, cells)
    dj_ms = time_ms(
        lambda: [distances_from(obs0, c) for c in cells[:5]], runs=1, warmup=0, block=False
    )
    dj = np.stack([distances_from(obs0, c)[cells[:, 0], cells[:, 1]] for c in cells[:5]])
    ratios = [o / r for o, r in zip(ours_all, ref_all, strict=True)]
    passed = bool(median(ratios) <= 1.0 and optimal and all(c["found"] for c in cases))
    write_result(
        "astar_1600x1050",
        ours_all,
        "pyastar2d 1.1 astar_path(allow_diagonal=True), diagonals cost 1",
        ref_all,
        bar="median ratio <= 1.0 on the 10% maps with optimal sqrt(2) costs",
        passed=passed,
        per_map_ratio=ratios,
        cases=cases,
        optimal_vs_own_dijkstra_seed0=bool(optimal),
        distance_matrix_20=dict(
            ms=median(dm_ms),
            full_dijkstra_per_source_ms=dj_ms[0] / 5 * 20,
            equal_to_dijkstra=bool(np.allclose(dm[:5], dj, atol=1e-9)),
        ),
        hard_map=dict(
            seed=hard_seed,
            fill=float(hard.mean()),
            max_side=120,
            ours_ms=median(h_ours),
            ref_ms=median(h_ref),
            ratio=median(h_ours) / median(h_ref),
            found=h_res.found,
            cost_cells=h_res.cost_cells,
            ref_path_sqrt2_cost_cells=h_ref_cost,
            n_expanded=h_res.n_expanded,
        ),
    )


if __name__ == "__main__":
    main()
