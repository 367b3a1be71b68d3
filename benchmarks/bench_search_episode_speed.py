"""Search-episode speed: simulated seconds per wall second over a whole GET episode.

The measured episode runs the default job (``configs/config.yaml``: GET, simulated
proposer, the paper's weights) in a scene (default: campus; ``--scene small`` for a quick run).
Compile time is excluded: a short warm-up episode in the same world first compiles the kernels
and their buckets, and any XLA backend compile that still happens during the measured episode
(``jax.monitoring``'s backend-compile events) is subtracted from its wall time.

Reference: real time (1 simulated second per wall second). ``ours_ms`` = wall ms per simulated
second (one value per measured episode), so ``ratio`` = 1 / speed-up; the bar is a speed-up of
at least 25x (ratio <= 0.04). Details hold, per episode, the per-stage mean cycle times
(``mean_stage_ms``: the decision records' ``wall_ms``, e.g. ``map_prepare_ms`` the host ray
set-up, ``map_step_ms`` the one jitted map step, ``perception_ms`` both, ``astar_ms``,
``trajectory_ms``, ``evaluator_ms``, ``decide_ms``, ``cycle_ms``), the simulator's share
(``sim_step_ms_est``: wall per decision not inside the agent's cycle), the map step's bucket
pairs and the path length (the same episode must give the same path).

Run: ``.venv/bin/python -m benchmarks.bench_search_episode_speed [--scene campus] [--seeds 0]``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import jax.monitoring
import numpy as np

from benchmarks.common import setup, write_result
from get_jax.testing import compose_search

_COMPILE_S = [0.0]


def _listener(event: str, duration_s: float, **_: object) -> None:
    if event == "/jax/core/compile/backend_compile_duration":
        _COMPILE_S[0] += float(duration_s)


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="campus")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--warmup-budget-s", type=float, default=60.0)
    ap.add_argument("overrides", nargs="*", help="extra Hydra overrides")
    args = ap.parse_args(argv)
    setup()
    jax.monitoring.register_event_duration_secs_listener(_listener)
    from get_jax.memory.store import TaskMapStore
    from get_jax.sim.runner import build_agent, build_episode, run_episode

    cfg = compose_search([f"scene={args.scene}", *args.overrides], fast=False)
    ours_ms, details = [], []
    for seed in args.seeds:
        warm_cfg = {**cfg, "run": {**cfg["run"], "time_budget_s": args.warmup_budget_s}}
        with tempfile.TemporaryDirectory() as tmp:
            store = TaskMapStore.from_config({**cfg["memory"], "path": str(Path(tmp) / "tm.json")})
            # warm-up: a short episode in the same world (same kernels, buckets and shapes)
            warm = build_episode(warm_cfg, seed)
            run_episode(warm, build_agent(cfg, warm, store, seed=seed), seed)
            ep = build_episode(cfg, seed)
            agent = build_agent(cfg, ep, store, seed=seed)
            _COMPILE_S[0] = 0.0
            t0 = time.perf_counter()
            rec = run_episode(ep, agent, seed)
            wall = time.perf_counter() - t0
        compile_s = _COMPILE_S[0]
        net = max(wall - compile_s, 1e-9)
        speed = rec["time_s"] / net
        ours_ms.append(1000.0 * net / rec["time_s"])
        stages = {}  # mean ms per cycle (a module that did not run in a cycle counts 0 there)
        for key in sorted({k for r in agent.records for k in r["wall_ms"]}):
            stages[key] = float(np.mean([r["wall_ms"].get(key, 0.0) for r in agent.records]))
        details.append(
            {
                "seed": seed,
                "sim_s": rec["time_s"],
                "wall_s": wall,
                "compile_s_excluded": compile_s,
                "speed_x": speed,
                "decisions": rec["decisions"],
                "success": rec["success"],
                "path_length_m": rec["path_length_m"],
                "mean_stage_ms": stages,
                "sim_step_ms_est": 1000.0 * net / rec["decisions"] - stages["cycle_ms"],
                "wall_ms_per_sim_s": 1000.0 * net / rec["time_s"],
            }
        )
    ratio = float(np.median(ours_ms)) / 1000.0
    return write_result(
        "search_episode_speed",
        ours_ms,
        "real time (1000 ms wall per simulated second)",
        [1000.0],
        bar="speed-up >= 25x real time (ratio <= 0.04), compile excluded",
        passed=ratio <= 0.04,
        scene=args.scene,
        speed_x=[d["speed_x"] for d in details],
        episodes=details,
    )


if __name__ == "__main__":
    main()
