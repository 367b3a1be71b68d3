"""Runtime boot: ``SearchRuntime.from_bundle`` to the first command, cold and warm cache.

The default job's config (campus) is exported as a bundle (``get_jax.runtime.bundle``,
CPU). Then, each in a fresh process: ``from_bundle`` (which turns on the persistent compilation
cache in a folder it is given, compiles every point bucket: ``warmup``) and one synchronous
``step`` on a recorded first observation of the simulator, to its command. The first process
starts with an empty cache folder (cold), the second with the cache the first left (warm).

Reference: none (absolute seconds). ``ours_ms`` = [cold, warm] ms. Details: ``cold_s``,
``warm_s`` (bar: warm <= 5 s), each process's ``warmup`` (bucket pairs, seconds) and its
``first_step_s``.

Run: ``.venv/bin/python -m benchmarks.bench_runtime_boot [--keep DIR]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from benchmarks.common import ROOT, setup, write_result
from get_jax.testing import compose_search

_CHILD = r"""
import json, sys, time
t_import = time.perf_counter()
import numpy as np
from pathlib import Path
bdir, cache, obs_path = sys.argv[1:4]
t0 = time.perf_counter()
from get_jax.runtime.loop import SearchRuntime
from get_jax.search.strategy import SearchTask
from get_jax.types import Observation, Pose
z = np.load(obs_path, allow_pickle=False)
meta = json.loads(str(z["meta"]))
obs = Observation(float(meta["time_s"]), Pose(z["position_m"], float(meta["yaw_rad"])),
                  z["points_world"], z["panorama_rgb"], z["panorama_mask"])
task = SearchTask(meta["target_class"], meta["instance_name"], meta["description"],
                  float(meta["size_m"]), meta["target_noun"])
t1 = time.perf_counter()
rt = SearchRuntime.from_bundle(bdir, task, cache_dir=cache, runtime={"synchronous": True})
t2 = time.perf_counter()
cmd = rt.step(obs)
t3 = time.perf_counter()
out = {"boot_s": t3 - t1, "from_bundle_s": t2 - t1, "first_step_s": t3 - t2,
       "import_s": t1 - t0, "warmup": rt.status()["warmup"], "reason": cmd.reason}
print("RESULT " + json.dumps(out))
"""


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="campus")
    ap.add_argument("--keep", default=None, help="keep the bundle and cache in this folder")
    ap.add_argument("overrides", nargs="*", help="extra Hydra overrides")
    args = ap.parse_args(argv)
    setup()
    from get_jax.runtime import bundle as B
    from get_jax.sim.runner import build_episode, search_task

    cfg = compose_search([f"scene={args.scene}", *args.overrides], fast=False)
    tmp = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="bench_boot_"))
    tmp.mkdir(parents=True, exist_ok=True)
    bdir = tmp / "bundle"
    if not (bdir / "manifest.json").exists():
        B.export_bundle(cfg, bdir, B.world_from_config(cfg), platforms=("cpu",))
    ep = build_episode(cfg, 0)
    obs = ep.reset(0)
    task = search_task(ep)
    meta = {"time_s": obs.time_s, "yaw_rad": obs.pose.yaw_rad, **dataclasses.asdict(task)}
    np.savez(tmp / "obs.npz", position_m=obs.pose.position_m, points_world=obs.points_world,
             panorama_rgb=obs.panorama_rgb, panorama_mask=obs.panorama_mask,
             meta=json.dumps(meta))  # fmt: skip
    cache = tmp / "cache"
    runs = []
    for _ in ("cold", "warm"):
        p = subprocess.run(
            [sys.executable, "-c", _CHILD, str(bdir), str(cache), str(tmp / "obs.npz")],
            cwd=ROOT, capture_output=True, text=True, check=False,
        )  # fmt: skip
        line = [x for x in p.stdout.splitlines() if x.startswith("RESULT ")]
        if p.returncode != 0 or not line:
            raise RuntimeError(f"boot process failed ({p.returncode}): {p.stderr[-3000:]}")
        runs.append(json.loads(line[-1][len("RESULT ") :]))
    cold, warm = runs
    return write_result(
        "runtime_boot",
        [1000.0 * cold["boot_s"], 1000.0 * warm["boot_s"]],
        None,
        None,
        bar="warm boot (from_bundle to the first command) <= 5 s",
        passed=warm["boot_s"] <= 5.0,
        scene=args.scene,
        cold_s=cold["boot_s"],
        warm_s=warm["boot_s"],
        cold=cold,
        warm=warm,
        bundle=str(bdir),
    )


if __name__ == "__main__":
    main()
