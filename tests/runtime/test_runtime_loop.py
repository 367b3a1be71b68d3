"""SearchRuntime on a real small world: non-blocking steps with a hanging model, the watchdog,
shutdown, bad input, and the synchronous mode against ``SearchAgent.act``."""

from __future__ import annotations

import dataclasses
import threading
import time
import types
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from get_jax.dout.factory import make_proposer
from get_jax.mapping.grid2d import FREE, OCCUPIED, UNKNOWN
from get_jax.memory.store import TaskMapStore
from get_jax.runtime.loop import (
    RuntimeConfig,
    RuntimeStateError,
    SearchRuntime,
    decision_summary,
    trajectory_still_safe,
)
from get_jax.search.strategy import SearchTask
from get_jax.sim.runner import build_agent, build_episode, search_task
from get_jax.testing import FAST_SEARCH_OVERRIDES
from get_jax.types import Command, Detection, Observation, Pose

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
FAST = list(FAST_SEARCH_OVERRIDES)
N_STEPS = 6


def _cfg(extra: tuple[str, ...] = ()) -> dict:
    with initialize_config_dir(config_dir=str(CONFIGS), version_base="1.3"):
        cfg = compose(config_name="config", overrides=FAST + list(extra))
    return OmegaConf.to_container(cfg, resolve=True)


def _store(cfg: dict) -> TaskMapStore:
    return TaskMapStore.from_config({**cfg["memory"], "path": None})


class Clock:
    """A settable clock in sensor time."""

    def __init__(self, t: float = 0.0):
        self.t = t

    def __call__(self) -> float:
        return self.t


class GatedProposer:
    """Wraps a proposer; its first call blocks until ``release`` is set (at most 10 s)."""

    def __init__(self, inner):
        self.inner = inner
        self.name = inner.name
        self.entered = threading.Event()
        self.release = threading.Event()
        self.finished = threading.Event()
        self.calls = 0

    def propose(self, task, observation, memory, deadline=None):
        self.calls += 1
        if self.calls == 1:
            self.entered.set()
            self.release.wait(10.0)
            self.finished.set()
        return self.inner.propose(task, observation, memory, deadline)


def _wait(pred, timeout_s: float = 180.0) -> bool:
    t0 = time.monotonic()
    while not pred():
        if time.monotonic() - t0 > timeout_s:
            return False
        time.sleep(0.02)
    return True


@pytest.fixture(scope="module")
def live():
    """A live episode of the plain agent: its observations, commands and records."""
    cfg = _cfg()
    ep = build_episode(cfg, seed=0)
    agent = build_agent(cfg, ep, _store(cfg))
    obs = ep.reset(0)
    task = search_task(ep)
    agent.reset(task)
    observations, commands = [], []
    for _ in range(N_STEPS):
        cmd = agent.act(obs)
        observations.append(obs)
        commands.append(cmd)
        obs = ep.step(cmd, model_calls=agent.last_model_calls)
    observations.append(obs)  # one more, never decided on by the live agent
    return {"cfg": cfg, "ep": ep, "task": task, "obs": observations, "cmds": commands,
            "records": list(agent.records)}  # fmt: skip


def _world(ep) -> dict:
    w = ep.scene.world
    return {
        "origin_xy_m": w.origin_xy_m,
        "size_m": w.size_m,
        "class_names": ep.scene.class_names,
        "identify_range_m": float(ep.detector.identify_range_m),
        "success_radius_m": float(ep.scene.spec.success_radius_m),
    }


def test_synchronous_mode_equals_agent_act_and_rejects_bad_input(live):
    cfg, ep = live["cfg"], live["ep"]
    rt = SearchRuntime.from_config(cfg, _world(ep), live["task"], store=_store(cfg),
                                   runtime={"synchronous": True})  # fmt: skip
    obs = live["obs"]
    o1 = obs[1]
    nan_pose = dataclasses.replace(o1, pose=dataclasses.replace(o1.pose, yaw_rad=float("nan")))
    bad = [
        ("not an Observation", "hello"),
        ("pose not finite", nan_pose),
        ("time_s not finite", dataclasses.replace(o1, time_s=float("inf"))),
        ("points_world must be", dataclasses.replace(o1, points_world=np.zeros((5, 2)))),
        ("panorama_mask must be", dataclasses.replace(o1, panorama_mask=o1.panorama_mask[:-1])),
        ("panorama_mask class ids", dataclasses.replace(o1, panorama_mask=o1.panorama_mask + 99)),
        ("panorama_rgb must be", dataclasses.replace(o1, panorama_rgb=o1.panorama_rgb[..., 0])),
        ("T_world_camera", dataclasses.replace(o1, T_world_camera=np.full((4, 4), np.nan))),
    ]
    n_rejected = 0
    try:
        for k in range(N_STEPS):
            o = obs[k]
            if k == 2:  # masked, not rejected: NaN points and a NaN detection are dropped
                pts = np.concatenate([o.points_world, np.full((7, 3), np.nan, np.float32)])
                det = Detection("vehicle", np.array([np.nan, 0.0, 0.0]), 3.0)
                o = dataclasses.replace(o, points_world=pts, detections=o.detections + (det,))
            cmd = rt.step(o)
            ref = live["cmds"][k]
            assert decision_summary(live["records"][k], ref) == rt.decisions[-1]
            assert cmd.reason == ref.reason and cmd.stop == ref.stop
            if ref.trajectory_xy_m is not None:
                np.testing.assert_array_equal(cmd.trajectory_xy_m, ref.trajectory_xy_m)
            if k == 1:  # bad input between decisions: rejected, the last command kept
                n_scans = rt.agent.maps.n_scans
                for why, b in bad:
                    assert rt.step(b) is cmd
                    n_rejected += 1
                    assert rt.status()["last_reject"].startswith(why), rt.status()["last_reject"]
                assert rt.step(obs[0]) is cmd  # time went backwards
                assert rt.status()["last_reject"].startswith("time went backwards")
                assert rt.step(obs[1]) is cmd  # the same time again
                assert rt.status()["last_reject"].startswith("duplicate time")
                n_rejected += 2
                assert rt.agent.maps.n_scans == n_scans  # no map update
        st = rt.status()
        assert st["counters"]["rejected"] == n_rejected
        assert st["counters"]["decisions"] == N_STEPS
        assert st["counters"]["nonfinite_points"] == 7 and st["counters"]["bad_detections"] == 1
        assert st["mode"] == "running" and st["synchronous"]
        assert any(d["ranking"] is not None for d in rt.decisions)  # a reasoning decision
    finally:
        rt.close()
    assert rt.step(obs[N_STEPS]).stop and rt.status()["mode"] == "closed"


def test_hanging_model_does_not_block_step_and_shutdown_does_not_hang(live):
    cfg, ep, obs = live["cfg"], live["ep"], live["obs"]
    gate = GatedProposer(make_proposer(cfg["proposer"]))
    clock = Clock(obs[0].time_s)
    rt = SearchRuntime.from_config(
        cfg, _world(ep), live["task"], store=_store(cfg), proposer=gate, clock=clock,
        runtime=RuntimeConfig(decision_timeout_s=8.0, sensor_timeout_s=1e6,
                              shutdown_timeout_s=0.3, decision_budget_s=2.0),
    )  # fmt: skip
    try:
        assert rt.agent.strategy.reasoning.loop_config.decision_budget_s == 2.0  # the override
        assert rt.status()["decision_budget_s"] == 2.0
        cmd = rt.step(obs[0])
        assert cmd.stop and cmd.reason.startswith("starting")
        assert gate.entered.wait(180.0), "the first decision never reached the model"
        for k in (1, 2):  # the model hangs: steps return at once, the newest observation wins
            clock.t = obs[k].time_s
            cmd = rt.step(obs[k])
            assert not gate.finished.is_set()
            assert cmd.stop and cmd.reason.startswith("starting")
        # ... while the mapping thread integrates every scan beside the hanging decision
        assert _wait(lambda: rt.counters["integrated"] == 3, 120.0)
        assert rt.maps.n_scans == 3 and rt.agent.maps is not rt.maps  # it decides on a snapshot
        st = rt.status()
        assert st["counters"]["dropped_stale"] == 1 and st["counters"]["decisions"] == 0
        assert st["decision_in_flight_s"] is not None and st["mode"] == "starting"
        clock.t = obs[0].time_s + 9.0  # past decision_timeout_s
        cmd = rt.current_command()
        assert cmd.stop and "decision_stalled" in cmd.reason
        st = rt.status()
        assert st["mode"] == "watchdog_stop" and st["watchdog"]["state"] == "decision_stalled"
        shut = rt.close()  # the model is still hanging
        assert not gate.finished.is_set()
        assert shut["abandoned"] and not shut["joined"]
        assert rt.close() == shut and rt.status()["shutdown"] == shut  # idempotent
        assert rt.step(obs[3]).reason == "closed"
    finally:
        gate.release.set()
        rt.close()
    rt._thread.join(30.0)
    assert not rt._thread.is_alive()  # the worker ends once the model returns
    assert rt.decisions == []  # its late result was discarded


def test_watchdog_stops_when_sensors_stall_and_close_joins(live):
    cfg, ep, obs = live["cfg"], live["ep"], live["obs"]
    clock = Clock(obs[0].time_s)
    with SearchRuntime.from_config(
        cfg, _world(ep), live["task"], store=_store(cfg), clock=clock,
        runtime={"sensor_timeout_s": 1.0, "decision_timeout_s": 600.0},
    ) as rt:  # fmt: skip
        rt.step(obs[0])
        assert _wait(lambda: rt.counters["decisions"] == 1)
        cmd = rt.current_command()
        assert rt.decisions[0] == decision_summary(live["records"][0], live["cmds"][0])
        assert cmd.trajectory_xy_m is not None and rt.status()["mode"] == "running"
        traj_end = cmd.t0_s + cmd.dt_s * (len(cmd.trajectory_xy_m) - 1)
        # sensors stall while the trajectory still runs: kept only if it is safe
        clock.t = obs[0].time_s + 1.5
        assert clock.t < traj_end
        ok, _ = trajectory_still_safe(cmd, clock.t, rt._grid)
        kept = rt.current_command()
        assert kept.stop != ok and "sensor_stale" in kept.reason
        if ok:
            np.testing.assert_array_equal(kept.trajectory_xy_m, cmd.trajectory_xy_m)
        # ... and past its end: stop
        clock.t = traj_end + 0.5
        stop = rt.current_command()
        assert stop.stop and stop.reason == "watchdog stop (sensor_stale): trajectory ended"
        st = rt.status()
        assert st["mode"] == "watchdog_stop" and st["watchdog"]["state"] == "sensor_stale"
        assert st["counters"]["watchdog_stop"] >= 1
        # a fresh observation clears it (its decision is still running: the old command)
        clock.t = obs[1].time_s
        rt.step(obs[1])
        assert rt.status()["watchdog"]["state"] == "ok"
        assert _wait(lambda: rt.counters["decisions"] == 2)
    shut = rt.status()["shutdown"]
    assert shut["joined"] and not shut["abandoned"]
    assert not rt._thread.is_alive()


def test_trajectory_still_safe_rules():
    values = np.full((20, 20), FREE, np.int8)
    grid = (values, np.zeros(2), 0.5)  # cells [ix, iy], centre (i + 0.5) * 0.5 m
    traj = np.stack([np.linspace(1.0, 8.0, 15), np.full(15, 2.0)], -1)
    cmd = Command(time_s=0.0, trajectory_xy_m=traj, t0_s=1.0, dt_s=0.5)  # ends at 8 s
    assert trajectory_still_safe(cmd, 2.0, grid) == (True, "")
    assert trajectory_still_safe(cmd, 8.0, grid) == (False, "trajectory ended")
    ahead = values.copy()
    ahead[14, 4] = OCCUPIED  # x = 7.25 m, y = 2.25 m: on the path, still ahead at 5 s
    assert trajectory_still_safe(cmd, 5.0, (ahead, np.zeros(2), 0.5)) == (False, "not known-free")
    behind = values.copy()
    behind[2, 4] = UNKNOWN  # x = 1.25 m: already passed at 5 s
    assert trajectory_still_safe(cmd, 5.0, (behind, np.zeros(2), 0.5)) == (True, "")
    far = Command(time_s=0.0, trajectory_xy_m=traj + [0.0, 9.0], t0_s=1.0, dt_s=0.5)
    assert trajectory_still_safe(far, 2.0, grid) == (False, "leaves the map window")
    assert trajectory_still_safe(Command(0.0, v_mps=-0.3), 0.0, grid)[0] is False
    assert trajectory_still_safe(cmd, 2.0, None) == (False, "no map")


def test_runtime_config_is_checked():
    with pytest.raises(ValueError, match="unknown runtime keys"):
        RuntimeConfig.from_config({"sensor_timeout": 1.0})
    with pytest.raises(ValueError, match="sensor_timeout_s"):
        RuntimeConfig(sensor_timeout_s=float("nan"))
    with pytest.raises(ValueError, match="decision_budget_s"):
        RuntimeConfig(decision_budget_s=0.0)


def test_from_bundle_decides_as_the_in_process_runtime(tmp_path):
    from get_jax.mapping import octomap as om
    from get_jax.runtime import bundle as B

    # two point buckets and two octomap buckets keep the export small (as tests/runtime/test_bundle)
    cfg = _cfg(("search.map.point_buckets=[4096,8192]", "octomap.spec.buckets=[4096,16384]"))
    world = B.world_from_config(cfg)
    bdir = B.export_bundle(cfg, tmp_path / "bundle", world, platforms=("cpu",))
    ep = build_episode(cfg, seed=0)
    obs = ep.reset(0)
    task = search_task(ep)
    sync = {"synchronous": True}
    with (
        SearchRuntime.from_config(cfg, world, task, runtime=sync) as a,
        SearchRuntime.from_bundle(bdir, task, runtime=sync) as b,
    ):
        assert b.agent.maps._octomap_insert is not om.SemanticOctoMap.insert  # exported kernels
        assert "map_step" in b.maps._step_kernels and not b.maps._chain  # the bundle's step
        owner = b.maps._step_kernels["map_step"].__self__  # the bundle's kernels
        assert b.agent.motion.refiner._refine.__self__ is owner  # its trajectory refinement,
        assert b.agent.strategy.reasoning.local_target._select.__self__ is owner  # local target
        assert all(f.__self__ is owner for f in b.agent.store.kernels.values())  # and GMM kernels
        assert b.status()["warmup"]["pairs"]  # from_bundle compiled every bucket up front
        for _ in range(3):
            ca = a.step(obs)
            cb = b.step(obs)
            assert cb.reason == ca.reason
            obs = ep.step(ca, model_calls=a.agent.last_model_calls)
        assert b.decisions == a.decisions
        assert b.agent.store.path is None  # the bundle is never written to


def test_from_bundle_refuses_a_bad_bundle(tmp_path, live):
    from get_jax.runtime.bundle import BundleError

    with pytest.raises(BundleError):
        SearchRuntime.from_bundle(tmp_path / "no_bundle", live["task"])
    (tmp_path / "fake").mkdir()
    (tmp_path / "fake" / "manifest.json").write_text("{}")
    with pytest.raises(BundleError):
        SearchRuntime.from_bundle(tmp_path / "fake", live["task"])


# ---------------------------------------------------------------- a stand-in agent (no maps)


class FakeAgent:
    """Just enough of SearchAgent for the runtime: ``act`` is the given function."""

    def __init__(self, act):
        self.strategy = types.SimpleNamespace(reasoning=None)
        self.maps = types.SimpleNamespace(class_names=("a", "b"), local=None)
        self.records: list[dict] = []
        self.tasks: list[SearchTask] = []
        self.last_mode = ""
        self._act = act

    def reset(self, task):
        self.tasks.append(task)

    def act(self, obs):
        return self._act(self, obs)


def _tiny(t: float) -> Observation:
    return Observation(t, Pose(np.zeros(3), 0.0), np.zeros((0, 3), np.float32),
                       np.zeros((2, 4, 3), np.uint8), np.zeros((2, 4), np.int32))  # fmt: skip


def _hold(agent, obs):
    agent.records.append({"decision": len(agent.records), "time_s": obs.time_s,
                          "pose": [0.0, 0.0, 0.0], "mode": "coverage"})  # fmt: skip
    return Command(time_s=obs.time_s, stop=True, reason="coverage:no goal")


def _boom(agent, obs):
    raise FloatingPointError("kernel exploded")


TASK = SearchTask("vehicle", "vehicle-1")


def _boom_once(agent, obs):
    if not getattr(agent, "exploded", False):
        agent.exploded = True
        raise FloatingPointError("kernel exploded")
    return _hold(agent, obs)


def _trajectory(agent, obs):
    _hold(agent, obs)
    traj = np.stack([np.linspace(0.0, 2.0, 5), np.zeros(5)], -1)
    return Command(time_s=obs.time_s, trajectory_xy_m=traj, t0_s=obs.time_s, dt_s=0.5)


def test_a_failing_decision_stops_the_robot_and_the_next_observation_tries_again():
    clock = Clock(0.0)
    agent = FakeAgent(_boom_once)
    rt = SearchRuntime.from_agent(agent, TASK, clock=clock)
    rt.step(_tiny(0.0))
    assert _wait(lambda: rt.status()["mode"] == "fault", 10.0)
    st = rt.status()
    assert st["error"] == "FloatingPointError: kernel exploded" and st["counters"]["errors"] == 1
    cmd = rt.current_command()
    assert cmd.stop and cmd.reason.startswith("watchdog stop (fault)")
    clock.t = 0.5
    rt.step(_tiny(0.5))  # accepted: the next observation is decided
    assert rt.n_rejected == 0
    assert _wait(lambda: rt.counters["decisions"] == 1, 10.0)
    assert rt.status()["mode"] == "running" and rt.current_command().reason == "coverage:no goal"
    assert rt.status()["error"] == "FloatingPointError: kernel exploded"  # still reported
    assert rt.close()["joined"]
    sync = SearchRuntime.from_agent(FakeAgent(_boom_once), TASK, runtime={"synchronous": True})
    with pytest.raises(FloatingPointError, match="kernel exploded"):
        sync.step(_tiny(0.0))
    assert sync.status()["mode"] == "fault"
    assert sync.step(_tiny(1.0)).reason == "coverage:no goal"  # and the next one decides
    assert sync.status()["mode"] == "running"


def test_reset_restarts_a_dead_worker():
    def die(agent, obs):
        if not agent.records:
            agent.records.append({})
            raise SystemExit("worker killed")
        agent.records.clear()
        return _hold(agent, obs)

    clock = Clock(0.0)
    rt = SearchRuntime.from_agent(FakeAgent(die), TASK, clock=clock)
    try:
        rt.step(_tiny(0.0))
        assert _wait(lambda: not rt._thread.is_alive(), 10.0)
        st = rt.status()
        assert st["mode"] == "fault" and st["error"].startswith("decision worker died: SystemExit")
        assert rt.current_command().stop
        rt.reset(TASK)
        assert rt._thread.is_alive() and rt.counters["worker_restarts"] == 1
        assert rt.status()["mode"] == "starting"
        clock.t = 1.0
        rt.step(_tiny(1.0))
        assert _wait(lambda: rt.counters["decisions"] == 1, 10.0)
        assert rt.status()["mode"] == "running"
    finally:
        rt.close()


def test_a_future_stamp_is_rejected_and_does_not_move_the_clock():
    clock = Clock(10.0)
    rt = SearchRuntime.from_agent(
        FakeAgent(_hold), TASK, clock=clock, runtime={"sensor_timeout_s": 1.0, "future_skew_s": 0.5}
    )
    try:
        rt.step(_tiny(10.0))
        assert _wait(lambda: rt.counters["decisions"] == 1, 10.0)
        rt.step(_tiny(10.0 + 3600.0))  # one hour ahead
        assert rt.n_rejected == 1 and rt.last_reject.startswith("stamped in the future")
        assert rt.status()["last_observation_time_s"] == 10.0  # the clock did not move
        clock.t = 10.4
        rt.step(_tiny(10.8))  # within the skew: accepted
        clock.t = 10.9
        rt.step(_tiny(10.9))  # correctly stamped ones go on being accepted
        assert rt.n_rejected == 1 and rt.counters["accepted"] == 3
        clock.t = 13.0  # ... and the sensor watchdog still trips
        assert "sensor_stale" in rt.current_command().reason
    finally:
        rt.close()


def test_a_finished_plan_whose_trajectory_ended_is_not_running():
    clock = Clock(0.0)

    def late(agent, obs):
        cmd = _trajectory(agent, obs)
        clock.t = obs.time_s + 5.0  # the decision took longer than its trajectory lasts
        return cmd

    rt = SearchRuntime.from_agent(FakeAgent(late), TASK, clock=clock,
                                  runtime={"sensor_timeout_s": 1e6})  # fmt: skip
    try:
        rt.step(_tiny(0.0))
        assert _wait(lambda: rt.counters["decisions"] == 1, 10.0)
        cmd = rt.current_command()
        assert cmd.stop and cmd.reason.startswith("watchdog stop (plan_ended)")
        st = rt.status()
        assert st["mode"] == "watchdog_stop" and st["counters"]["stale_plans"] == 1
    finally:
        rt.close()
    fresh = SearchRuntime.from_agent(FakeAgent(_trajectory), TASK, clock=Clock(0.0))
    try:
        fresh.step(_tiny(0.0))
        assert _wait(lambda: fresh.counters["decisions"] == 1, 10.0)
        assert fresh.status()["mode"] == "running"  # a plan still running is served
        assert fresh.counters["stale_plans"] == 0
    finally:
        fresh.close()


def test_an_oversized_scan_is_subsampled_and_a_pose_outside_the_map_rejected(live):
    cfg, ep, obs = live["cfg"], live["ep"], live["obs"]
    rt = SearchRuntime.from_config(cfg, _world(ep), live["task"], store=_store(cfg),
                                   runtime={"synchronous": True})  # fmt: skip
    try:
        o = obs[0]
        cap = max(rt.maps.config.point_buckets)
        reps = -(-(cap + 100) // len(o.points_world))
        big = dataclasses.replace(o, points_world=np.tile(o.points_world, (reps, 1)))
        assert len(big.points_world) > cap
        cmd = rt.step(big)
        assert rt.counters["subsampled"] == 1 and rt.counters["decisions"] == 1
        assert rt.maps.n_scans == 1 and not cmd.reason.startswith("watchdog")
        far = dataclasses.replace(obs[1], pose=dataclasses.replace(obs[1].pose,
                                  position_m=np.array([1e5, 0.0, 0.0])))  # fmt: skip
        assert rt.step(far) is cmd
        assert rt.n_rejected == 1 and rt.last_reject.startswith("pose outside the map")
        assert rt.maps.n_scans == 1
        rt.step(obs[1])  # the next good one goes on
        assert rt.counters["decisions"] == 2 and rt.status()["mode"] == "running"
    finally:
        rt.close()


def test_reset_waits_for_the_running_decision():
    entered, release = threading.Event(), threading.Event()

    def slow(agent, obs):
        entered.set()
        release.wait(10.0)
        return _hold(agent, obs)

    agent = FakeAgent(slow)
    clock = Clock(5.0)  # (an observation stamped ahead of the clock would be rejected)
    rt = SearchRuntime.from_agent(agent, TASK, clock=clock)
    try:
        rt.step(_tiny(5.0))
        assert entered.wait(10.0)
        with pytest.raises(RuntimeStateError, match="stalled"):
            rt.reset(SearchTask("vehicle", "vehicle-2"), timeout_s=0.1)
        release.set()
        assert _wait(lambda: rt.counters["decisions"] == 1, 10.0)
        task2 = SearchTask("vehicle", "vehicle-2")
        rt.reset(task2)
        assert agent.tasks[-1] is task2 and rt.task is task2
        assert rt.status()["mode"] == "starting"
        clock.t = 0.0
        assert rt.step(_tiny(0.0)).reason.startswith("starting")  # the new episode's clock
        assert _wait(lambda: rt.counters["decisions"] == 2, 10.0)
        assert rt.current_command().reason == "coverage:no goal"
    finally:
        release.set()
        rt.close()
    with pytest.raises(RuntimeStateError, match="closed"):
        rt.reset(task2)
