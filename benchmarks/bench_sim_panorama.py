"""One simulated 720x360 panorama (RGB + semantic mask) in the campus, moving agents included.

Ours: ``get_jax.sim.camera.PanoramaCamera.render`` (pixel rays of get_jax.perception.panorama,
exact column ray casting: one 2-D walk per image column, 150 m range; shading, haze, structured
segmentation noise, instance and range buffers), one core. Timed over 10 random free poses of
the campus (seed 0). Reference: no library peer; the reference figure is the bar (40 ms, issue
4), so ``ratio`` = ours / bar. Bar: median <= 40 ms.
"""

from __future__ import annotations

import itertools

from benchmarks.common import median, setup, time_ms, write_result
from benchmarks.sim_common import scene_and_poses
from get_jax.sim.camera import CameraSpec, PanoramaCamera

BAR_MS = 40.0


def main() -> None:
    setup()
    scene, poses = scene_and_poses("campus", 0, 10)
    spec = CameraSpec(width_px=720, height_px=360)
    cam = PanoramaCamera(spec, scene.class_names)
    cam.render(scene, poses[0], 0.0)  # compile / load the numba cache
    counter = itertools.count()

    def one():
        k = next(counter)
        cam.render(scene, poses[k % len(poses)], 0.1 * k, k, 0)

    ours = time_ms(one, runs=30, warmup=3, block=False)
    write_result(
        "sim_panorama",
        ours,
        "bar figure (no library peer): 40 ms",
        [BAR_MS],
        bar="median <= 40 ms",
        passed=median(ours) <= BAR_MS,
        width_px=spec.width_px,
        height_px=spec.height_px,
        max_range_m=spec.max_range_m,
        moving_agents=int(scene.agents.n),
        n_poses=len(poses),
        threads=1,
    )


if __name__ == "__main__":
    main()
