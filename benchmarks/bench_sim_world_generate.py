"""Procedural world generation time, campus (320 x 210 m) and buildings (200 x 100 m), for the
record (no bar, no peer). ``ours_median_ms`` is the campus; the buildings figure is in details.
"""

from __future__ import annotations

from benchmarks.common import median, setup, time_ms, write_result
from get_jax.sim.scene import generate
from get_jax.sim.scene_spec import load_scene_spec


def main() -> None:
    setup()
    results = {}
    for name in ("campus", "buildings"):
        spec = load_scene_spec(name)
        seeds = iter(range(1000))
        results[name] = time_ms(
            lambda spec=spec, seeds=seeds: generate(spec, next(seeds)),
            runs=5,
            warmup=1,
            block=False,
        )
    sc = generate(load_scene_spec("campus"), 0)
    write_result(
        "sim_world_generate",
        results["campus"],
        None,
        None,
        bar=None,
        passed=None,
        buildings_median_ms=median(results["buildings"]),
        buildings_ms=results["buildings"],
        campus_cells=int(sc.world.shape[0] * sc.world.shape[1]),
        campus_intervals=int(sc.world.iv_lo_m.size),
        campus_instances=len(sc.world.instances),
    )


if __name__ == "__main__":
    main()
