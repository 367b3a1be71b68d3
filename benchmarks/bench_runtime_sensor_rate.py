"""Runtime at the sensor's rate: scans integrated per second against the sensor rate while a
slow model thinks.

The robot runtime (``SearchRuntime``, asynchronous, with its mapping thread) is fed by the
simulator in real time: the default job's campus world and 20k-ray LiDAR, one observation every
``1 / rate`` s of wall time (the simulator advances the robot along the runtime's current command
by the same simulated time), for ``--sim-s`` simulated seconds. The model is the latency
model's cycle (``sensor.latency``: segmentation + network + response + trajectory, 2.4 s by
default) slept in wall time before each simulated proposer call. The clock is the simulator's
(its last frame's stamp plus the wall time since).

Reference: the sensor rate (``ours_ms`` = wall ms per integrated scan over the run, reference
= the sensor period), so ``ratio`` = sensor rate / integration rate (<= 1.05 when every scan is
integrated in time). Details: ``integrated_fraction`` (accepted scans integrated, bar >= 0.95),
``map_latency_ms_p50`` / ``_p99`` (arrival to integrated, bar p99 <= 200 ms),
``control_step_ms_p99`` (the ``step`` call, bar <= 1 ms), ``decisions``, ``late_ticks``
(frames the simulator produced late: the machine could not keep real time), and the counters.

Run: ``.venv/bin/python -m benchmarks.bench_runtime_sensor_rate [--sim-s 120] [--rate-hz 10]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from benchmarks.common import setup, write_result
from get_jax.testing import compose_search


class SlowProposer:
    """A proposer that takes ``delay_s`` of wall time per call (the latency model's cycle)."""

    def __init__(self, inner, delay_s: float):
        self.inner, self.delay_s, self.name = inner, float(delay_s), inner.name
        self.calls = 0

    def propose(self, task, observation, memory, deadline=None):
        self.calls += 1
        time.sleep(self.delay_s)
        return self.inner.propose(task, observation, memory, deadline)


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="campus")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--sim-s", type=float, default=120.0)
    ap.add_argument("--rate-hz", type=float, default=10.0)
    ap.add_argument("overrides", nargs="*", help="extra Hydra overrides")
    args = ap.parse_args(argv)
    setup()
    from get_jax.dout.factory import make_proposer
    from get_jax.memory.store import TaskMapStore
    from get_jax.runtime.loop import SearchRuntime
    from get_jax.sim.episode import LatencySpec
    from get_jax.sim.runner import build_agent, build_episode, search_task, seed_proposer

    cfg = compose_search([f"scene={args.scene}", *args.overrides], fast=False)
    ep = build_episode(cfg, args.seed)
    obs = ep.reset(args.seed)
    latency = LatencySpec.from_config(cfg["sensor"]["latency"])
    delay_s = latency.cycle_ms(1) / 1000.0
    inner = seed_proposer(cfg, args.seed, make_proposer(cfg["proposer"]), ep)
    proposer = SlowProposer(inner, delay_s)
    store = TaskMapStore.from_config({**cfg["memory"], "path": None})
    agent = build_agent(cfg, ep, store, proposer=proposer, seed=args.seed)
    frame = {"t": float(obs.time_s), "wall": time.monotonic()}

    def clock() -> float:  # the simulator's time, running at wall rate between its frames
        return frame["t"] + (time.monotonic() - frame["wall"])

    period = 1.0 / args.rate_hz
    rt = SearchRuntime.from_agent(
        agent, search_task(ep), clock=clock,
        runtime={"sensor_timeout_s": 1.0, "decision_timeout_s": 60.0},
    )  # fmt: skip
    t_w = time.perf_counter()
    wu = rt.warmup(panorama_hw=np.asarray(obs.panorama_mask).shape)
    warmup_s = time.perf_counter() - t_w
    # the first decision compiles the decision-side kernels: let it finish before timing
    frame.update(t=float(obs.time_s), wall=time.monotonic())
    rt.step(obs)
    while rt.counters["decisions"] < 1 and time.perf_counter() - t_w < 900:
        time.sleep(0.05)
    obs = ep.step(rt.current_command(), latency_ms=1000.0 * period)
    rt.reset(search_task(ep))  # a fresh clock for the measured run (the maps are kept)
    base = dict(rt.counters)
    n_ticks = int(round(args.sim_s * args.rate_hz))
    step_ms, late = [], 0
    t0 = time.monotonic()
    next_tick = t0
    for _ in range(n_ticks):
        frame.update(t=float(obs.time_s), wall=time.monotonic())
        s0 = time.perf_counter()
        cmd = rt.step(obs)
        step_ms.append((time.perf_counter() - s0) * 1e3)
        if ep.info.done:
            break
        obs = ep.step(cmd, latency_ms=1000.0 * period)
        next_tick += period
        wait = next_tick - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        else:
            late += 1
    wall = time.monotonic() - t0
    time.sleep(0.5)  # the last scan's integration
    c = {k: rt.counters[k] - base.get(k, 0) for k in rt.counters}
    lat = np.asarray(list(rt.map_latencies_s)[-max(c["integrated"], 1) :]) * 1e3
    rt.close()
    accepted = max(c["accepted"], 1)
    frac = c["integrated"] / accepted
    p50 = float(np.percentile(lat, 50)) if lat.size else float("nan")
    p99 = float(np.percentile(lat, 99)) if lat.size else float("nan")
    sp99 = float(np.percentile(step_ms, 99))
    per_scan_ms = 1000.0 * wall / max(c["integrated"], 1)
    return write_result(
        "runtime_sensor_rate",
        [per_scan_ms],
        f"sensor period ({args.rate_hz:g} Hz)",
        [1000.0 * period],
        bar="integrated_fraction >= 0.95, map_latency_ms_p99 <= 200, control_step_ms_p99 <= 1",
        passed=bool(frac >= 0.95 and p99 <= 200.0 and sp99 <= 1.0),
        scene=args.scene,
        sim_s=float(len(step_ms) * period),
        wall_s=wall,
        rate_hz=args.rate_hz,
        model_cycle_s=delay_s,
        integrated_fraction=frac,
        scans_integrated_per_s=c["integrated"] / wall,
        map_latency_ms_p50=p50,
        map_latency_ms_p99=p99,
        control_step_ms_p50=float(np.percentile(step_ms, 50)),
        control_step_ms_p99=sp99,
        decisions=c["decisions"],
        model_calls=proposer.calls,
        late_ticks=late,
        warmup=wu,
        warmup_s=warmup_s,
        counters=c,
        points_per_scan=int(np.asarray(obs.points_world).shape[0]),
    )


if __name__ == "__main__":
    main()
