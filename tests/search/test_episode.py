"""A full GET episode in the small scene, then a repeated one that starts from the task map."""

from __future__ import annotations

import json

import numpy as np
import pytest

from get_jax.dout.sequence import DecisionSequence
from get_jax.memory.store import load_task_maps
from get_jax.sim.runner import run_from_config
from get_jax.testing import compose_search


@pytest.fixture(scope="module")
def two_episodes(tmp_path_factory):
    out = tmp_path_factory.mktemp("search_run")
    cfg = compose_search(["run.episodes=2", "run.png=true"])
    lines = []
    summary = run_from_config(cfg, out, progress=lines.append)
    return out, summary, lines


def test_first_episode_finds_the_target(two_episodes):
    out, summary, lines = two_episodes
    r0 = summary["records"][0]
    assert r0["success"], r0
    assert r0["failure_cause"] == ""
    assert 0 < r0["spl"] <= 1
    assert r0["path_length_m"] >= r0["shortest_path_m"] * 0.99
    assert r0["decisions"] > 5 and r0["time_s"] <= 300.0
    # the runner rounds each mode's time to 1 ms
    modes = r0["time_per_mode_s"]
    assert sum(modes.values()) == pytest.approx(r0["time_s"], abs=5e-4 * len(modes) + 1e-9)
    assert isinstance(r0["collisions"], int)
    assert r0["collisions_static"] + r0["collisions_moving"] == r0["collisions"]
    assert r0["explored_history"] and all(0 <= f <= 1 for _, f in r0["explored_history"])
    # progress lines carry simulated time, distance and decisions
    assert lines and {"time_s", "path_length_m", "decisions"} <= set(lines[-1])


def test_outputs_written(two_episodes):
    out, summary, _ = two_episodes
    recs = [json.loads(x) for x in (out / "episodes.jsonl").read_text().splitlines()]
    assert len(recs) == 2
    s = json.loads((out / "summary.json").read_text())
    assert s["episodes"] == 2 and s["outputs"]["dir"] == str(out)
    png = out / "episode_0_0.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    decisions = (out / "decisions_0_0.jsonl").read_text().splitlines()
    assert len(decisions) == recs[0]["decisions"]
    for p in summary["outputs"]["sequences"]:
        seq = DecisionSequence.load(p)
        assert seq.num_segments == 11 and not seq.synthetic


def test_task_map_learnt_and_repeated_search_uses_it(two_episodes):
    out, summary, _ = two_episodes
    r0, r1 = summary["records"]
    maps = load_task_maps(out / "task_maps_seed0.json")
    assert maps.target_names == (r0["task"],)  # one layer per search target
    layer = maps.layers
    valid = np.asarray(layer.valid)[0]
    means = np.asarray(layer.mean_m)[0][valid]
    d = np.hypot(*(means[:, :2] - np.asarray(r0["target_xy_m"])).T)
    assert d.min() < 3.0  # the component sits at the found target
    assert r1["time_per_mode_s"].get("experienced", 0) > 0
    assert r1["experienced"]["source"] == "task_map"
    assert r1["success"]
    # no longer than the first search, or within 35 % of the shortest path (the tour's A* runs
    # on the kept map and goes round the far side of the parked row: 1.30x measured)
    assert r1["path_length_m"] <= max(r0["path_length_m"], 1.35 * r1["shortest_path_m"])


def test_target_identified_in_the_last_observation_is_recorded(tmp_path):
    """Identified only within the success radius (as the buildings' 4 m door signs nearly are):
    the episode ends on the identifying observation, before the agent acts on it; the task map
    still learns the target. A success radius far beyond the identification range makes the
    first identifying observation the last one."""
    cfg = compose_search(["scene.success_radius_m=25.0", "run.png=false"])
    summary = run_from_config(cfg, tmp_path)
    r0 = summary["records"][0]
    assert r0["success"], r0
    maps = load_task_maps(tmp_path / "task_maps_seed0.json")
    assert maps.target_names == (r0["task"],)  # one layer per search target
    means = np.asarray(maps.layers.mean_m)[0][np.asarray(maps.layers.valid)[0]]
    assert np.hypot(*(means[:, :2] - np.asarray(r0["target_xy_m"])).T).min() < 3.0


def test_decision_records_time_each_module(two_episodes):
    """Decisions are timed per module (wall ms, finite, non-negative): the one map step as a
    whole by default (``map_prepare_ms`` on the host, ``map_step_ms`` the jitted step)."""
    out, _, _ = two_episodes
    recs = [json.loads(x) for x in (out / "decisions_0_0.jsonl").read_text().splitlines()]
    keys = set().union(*(r["wall_ms"] for r in recs))
    assert {"map_prepare_ms", "map_step_ms", "perception_ms", "astar_ms", "trajectory_ms",
            "model_ms", "evaluator_ms", "cycle_ms"} <= keys  # fmt: skip
    assert "label_points_ms" not in keys  # stages are timed only with search.map.time_stages
    for r in recs:
        assert all(np.isfinite(v) and v >= 0 for v in r["wall_ms"].values()), r["wall_ms"]
        assert r["wall_ms"]["map_step_ms"] <= r["wall_ms"]["perception_ms"] + 1e-6


def test_time_stages_times_the_paper_modules_with_the_same_maps(fast_cfg):
    """``search.map.time_stages``: the map step's stages run (and are timed) one by one, the
    paper's Table 3 modules; the maps are those of the one step (tests/search/test_mapstep)."""
    from get_jax.search.mapstack import MapStack
    from get_jax.sim.runner import build_episode

    ep = build_episode(fast_cfg, seed=0)
    obs = ep.reset(0)
    w = ep.scene.world
    timed_map = {**fast_cfg["search"]["map"], "time_stages": True}
    cfg = {**fast_cfg, "search": {**fast_cfg["search"], "map": timed_map}}
    timed = MapStack(cfg, ep.scene.class_names, w.origin_xy_m, w.size_m)
    timed.integrate(obs)
    tm = timed.timings_ms
    assert {"label_points_ms", "segment_stats_ms", "perception_ms", "octomap_ms",
            "projection_ms", "roadmap_ms", "esdf_ms"} <= set(tm)  # fmt: skip
    assert tm["label_points_ms"] <= tm["perception_ms"] + 1e-6


def test_changed_task_draws_a_new_start_and_target(tmp_path):
    cfg = compose_search(["run.episodes=2", "run.change_task=true", "run.time_budget_s=30"])
    summary = run_from_config(cfg, tmp_path)
    r0, r1 = summary["records"]
    assert r0["change_task"] and r1["change_task"]
    assert r0["start_pose"] != r1["start_pose"]
    assert (r0["task"], r0["target_xy_m"]) != (r1["task"], r1["target_xy_m"])


def test_moved_target_keeps_the_task_and_start_and_moves_the_target_once(tmp_path):
    """Episode 0 at the target's own place; from run.move_from_episode on at one other place,
    the same in every later episode and at least run.move_min_distance_m away."""
    cfg = compose_search(["run.episodes=3", "run.move_target=true", "run.time_budget_s=20",
                          "run.move_min_distance_m=8.0"])  # fmt: skip
    summary = run_from_config(cfg, tmp_path)
    r0, r1, r2 = summary["records"]
    assert all(r["move_target"] and not r["change_task"] for r in (r0, r1, r2))
    assert [r["target_moved"] for r in (r0, r1, r2)] == [False, True, True]
    assert r0["task"] == r1["task"] == r2["task"]
    assert r0["start_pose"] == r1["start_pose"] == r2["start_pose"]
    assert r1["target_xy_m"] == r2["target_xy_m"]
    assert np.linalg.norm(np.subtract(r1["target_xy_m"], r0["target_xy_m"])) >= 8.0
    with pytest.raises(ValueError, match="move_target"):
        run_from_config(compose_search(["run.move_target=true", "run.change_task=true"]),
                        tmp_path / "both")  # fmt: skip
    with pytest.raises(ValueError, match="move_from_episode=2 must name one of episodes 1..1"):
        run_from_config(compose_search(["run.move_target=true", "run.episodes=2",
                                        "run.move_from_episode=2"]), tmp_path / "late")  # fmt: skip


def test_changed_task_refuses_a_fixed_task(tmp_path):
    cfg = compose_search(["run.change_task=true", "run.task=vehicle-0"])
    with pytest.raises(ValueError, match="change_task"):
        run_from_config(cfg, tmp_path)


def test_the_simulated_proposer_is_seeded_per_world():
    """An episode's draws depend on its world seed, not on the seeds run before it."""
    from get_jax.search.factory import make_proposer_checked
    from get_jax.sim.runner import seed_proposer

    cfg = compose_search()
    p0 = make_proposer_checked(cfg)
    p0.rng.random(100)  # an earlier world used it
    a, b, c = (seed_proposer(cfg, s, p0, None) for s in (1, 1, 2))
    assert a is not p0 and b is not p0
    assert a.rng.random(4).tolist() == b.rng.random(4).tolist() != c.rng.random(4).tolist()


def test_a_finished_worlds_maps_are_freed_before_the_next_seed(tmp_path, monkeypatch):
    """A finished world's map stack is freed by reference counting, in no reference cycle
    (its jitted closures do not hold it), so it does not wait for a full cyclic collection.
    ``gc.get_objects`` lists tracked objects that are garbage but not yet collected, so it sees
    a world's maps that linger."""
    import gc

    from get_jax.search.mapstack import MapStack
    from get_jax.sim import runner

    alive = []
    real = runner.run_episode

    def counting(*args, **kwargs):
        alive.append(sum(isinstance(o, MapStack) for o in gc.get_objects()))
        return real(*args, **kwargs)

    monkeypatch.setattr(runner, "run_episode", counting)
    cfg = compose_search(["run.seeds=[0,1,2]", "run.time_budget_s=5", "run.png=false"])
    gc.disable()  # no cyclic collection at all: only reference counting frees
    try:
        run_from_config(cfg, tmp_path)
    finally:
        gc.enable()
    assert alive == [1, 1, 1]  # each seed's episode sees its own map stack only


_SAME_RUN_KEYS = ("seed", "episode", "task", "success", "failure_cause", "path_length_m",
                  "time_s", "decisions", "target_xy_m", "start_pose")  # fmt: skip


def test_resume_keeps_finished_seeds_and_reproduces_an_uninterrupted_run(tmp_path):
    import shutil

    over = ["run.seeds=[0,1]", "run.episodes=2", "run.time_budget_s=30", "run.png=false"]
    full = run_from_config(compose_search(over), tmp_path / "full")["records"]
    stopped = tmp_path / "stopped"  # as if stopped during seed 1's second episode
    shutil.copytree(tmp_path / "full", stopped)
    lines = (stopped / "episodes.jsonl").read_text().splitlines()
    (stopped / "episodes.jsonl").write_text("\n".join(lines[:3]) + "\n")
    (stopped / "task_maps_seed1.json").write_text("{not a task map")  # a stopped seed's memory
    seed0 = (stopped / "decisions_0_1.jsonl").stat().st_mtime_ns
    resumed = run_from_config(compose_search([*over, "run.resume=true"]), stopped)["records"]
    assert (stopped / "decisions_0_1.jsonl").stat().st_mtime_ns == seed0  # seed 0 not rerun
    assert [[r[k] for k in _SAME_RUN_KEYS] for r in resumed] == [
        [r[k] for k in _SAME_RUN_KEYS] for r in full
    ]
    assert len((stopped / "episodes.jsonl").read_text().splitlines()) == 4


def test_resume_refuses_what_it_cannot_reproduce(tmp_path):
    from get_jax.sim.runner import _finished_seeds

    cfg = compose_search(["run.resume=true"])
    jsonl = tmp_path / "episodes.jsonl"
    jsonl.write_text(json.dumps({"seed": 0, "episode": 0, "method": "frontier_nearest",
                                 "scene": cfg["scene"]["scene"]}) + "\n")  # fmt: skip
    with pytest.raises(ValueError, match="line 1 is method 'frontier_nearest'"):
        run_from_config(cfg, tmp_path)
    jsonl.write_text('{"seed": 0, "episode"\n')
    with pytest.raises(ValueError, match="line 1 is not an episode record"):
        run_from_config(cfg, tmp_path)
    shared = {**cfg, "run": {**cfg["run"], "task_map_path": str(tmp_path / "tm.json")}}
    with pytest.raises(ValueError, match="task_map_path"):
        _finished_seeds(shared, jsonl, [0], 1)
    real = {**cfg, "proposer": {**cfg["proposer"], "kind": "openai"}}
    with pytest.raises(ValueError, match="proposer kind 'openai'"):
        _finished_seeds(real, jsonl, [0], 1)
    assert jsonl.read_text() == '{"seed": 0, "episode"\n'  # nothing was overwritten
