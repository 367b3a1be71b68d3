"""One simulated 20,000-point LiDAR scan in the campus, moving agents included.

Ours: ``get_jax.sim.lidar.lidar_scan`` (Mid-360 pattern, exact column ray casting in the 2.5-D
campus map plus the ~50 moving primitives, range noise, world-frame points), one core. Timed
over 10 random free poses of the 320 m x 210 m campus (seed 0), agents at a different time per
call. Reference: there is no library peer; the reference figure is the bar itself (10 ms, issue
4), so ``ratio`` = ours / bar. Bar: median <= 10 ms.
"""

from __future__ import annotations

import itertools

import numpy as np

from benchmarks.common import median, setup, time_ms, write_result
from benchmarks.sim_common import scene_and_poses
from get_jax.sim.lidar import LidarSpec, lidar_scan

BAR_MS = 10.0


def main() -> None:
    setup()
    scene, poses = scene_and_poses("campus", 0, 10)
    spec = LidarSpec(points_per_scan=20000)
    lidar_scan(spec, scene, poses[0], 0.0)  # compile / load the numba cache
    counter = itertools.count()
    n_points = []

    def one():
        k = next(counter)
        scan = lidar_scan(spec, scene, poses[k % len(poses)], 0.1 * k, k, 0)
        n_points.append(len(scan.points_world))
        return None

    ours = time_ms(one, runs=50, warmup=5, block=False)
    ok = median(ours) <= BAR_MS
    write_result(
        "sim_lidar_scan",
        ours,
        "bar figure (no library peer): 10 ms",
        [BAR_MS],
        bar="median <= 10 ms",
        passed=ok,
        rays_per_scan=spec.points_per_scan,
        mean_points_returned=float(np.mean(n_points)),
        moving_agents=int(scene.agents.n),
        n_poses=len(poses),
        threads=1,
    )


if __name__ == "__main__":
    main()
