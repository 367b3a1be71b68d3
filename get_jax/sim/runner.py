"""Runs search episodes against the simulator and writes their metrics and pictures.

It joins the simulator and a search agent, a layer above both (DESIGN §2): the agent
(``get_jax.search``, which never imports ``get_jax.sim``) sees
:class:`~get_jax.types.Observation` and returns :class:`~get_jax.types.Command`.

Entry point for the main job: :func:`run_from_config` (``configs/config.yaml`` composed,
with groups ``scene``, ``sensor`` (lidar, camera, detector, robot, latency), ``method``,
``proposer``, ``evaluator``, ``octomap``, ``esdf``, ``roadmap``, ``perception``, ``planner``,
``memory``, ``tsp``, ``search`` and the ``run`` node). For each seed in ``run.seeds`` it
generates the world, draws (or takes) the task and start, and runs ``run.episodes`` episodes with
the same task and start (repeated search: with ``run.keep_map`` the octomap is kept, and after
each success the task map learns the target and is saved atomically). With ``run.change_task``
every episode after the first draws a new start and target from the scene's priors (the paper's
"changed task"), in the same world and with the same kept maps. With ``run.move_target`` every
episode looks for the same target from the same start, but from episode ``run.move_from_episode``
on the target has moved: it trades places with another target candidate of its prior tag, at
least ``run.move_min_distance_m`` away and drawn once per seed
(:meth:`~get_jax.sim.scene.Scene.moved_task`), and stays there, so the task map's memory of its
old place is out of date (the fading experiment).

Outputs in ``output_dir``:

- ``episodes.jsonl``: one record per episode (metrics of DESIGN §5: success, path length, time,
  SPL, collisions, failure cause, model calls / retries / tokens / latency, decisions, time per
  mode, explored fraction over time, planner and recovery counts, wall time and speed);
- ``summary.json``: mean/std per method and scene over the episodes, and where the files are;
- ``episode_<seed>_<k>.png``: the top-down picture (world, explored area, trajectory coloured by
  mode, decision points, task-map components shaded by weight, the target);
- ``decisions_<seed>_<k>.jsonl``: the per-decision records; ``sequence_<seed>_<k>.npz``: the
  reasoning decisions' inputs in the ``dout.sequence`` format;
- ``task_maps_seed<seed>.json``: the task maps of each world (or ``run.task_map_path``).

With ``run.resume`` a stopped run continues in its own folder: the seeds whose every episode is
in ``episodes.jsonl`` are kept as they are, and the others run from their first episode (their
task map file is deleted first). Seeds are independent (:func:`seed_proposer`), so the records
are those of an uninterrupted run; the caller vouches that the folder was written by the same
config (``experiments.paper`` compares the folder's ``.hydra/config.yaml`` with the job's).
"""

from __future__ import annotations

import json
import logging
import math
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

import get_jax.schemas  # noqa: F401 - registers the configs' schemas with Hydra (if installed)
from get_jax.dout.metrics import kendall_tau
from get_jax.io import atomic_write_bytes, atomic_write_text
from get_jax.memory.store import TaskMapStore
from get_jax.search.agent import SearchAgent
from get_jax.search.factory import make_agent, make_proposer_checked, uses_proposer
from get_jax.search.strategy import MODES, SearchTask
from get_jax.sim.camera import CameraSpec
from get_jax.sim.detector import DetectorSpec
from get_jax.sim.episode import Episode, LatencySpec
from get_jax.sim.lidar import LidarSpec
from get_jax.sim.oracle import OracleProposer
from get_jax.sim.robot import RobotSpec
from get_jax.sim.scene import generate
from get_jax.sim.scene_spec import SceneSpec

ProgressFn = Callable[[dict[str, Any]], None]
log = logging.getLogger(__name__)
__all__ = ["build_agent", "build_episode", "run_episode", "run_from_config", "search_task",
           "seed_proposer"]  # fmt: skip
CHANGED_TASK_SEED_STRIDE = 7919  # change_task / move_target: episode k draws with seed + k * this


def _plain(cfg: Any) -> dict:
    """A plain dict from a DictConfig or mapping (resolved)."""
    try:
        from omegaconf import DictConfig, OmegaConf

        if isinstance(cfg, DictConfig):
            return OmegaConf.to_container(cfg, resolve=True)
    except ImportError:  # pragma: no cover
        pass
    return json.loads(json.dumps(cfg, default=list)) if not isinstance(cfg, dict) else cfg


def build_episode(cfg: Mapping[str, Any], seed: int) -> Episode:
    """An :class:`~get_jax.sim.episode.Episode` from the composed config's ``scene`` and
    ``sensor.{lidar,camera,detector,robot,latency}`` nodes; the world is generated from
    ``seed``. ``run.time_budget_s`` (if set) overrides the scene's budget."""
    scene_cfg = dict(cfg["scene"])
    budget = (cfg.get("run") or {}).get("time_budget_s")
    if budget is not None:
        scene_cfg["time_budget_s"] = float(budget)
    scene = generate(SceneSpec.from_config(scene_cfg), int(seed))
    sensor = cfg["sensor"]
    rob = dict(sensor["robot"])
    max_coll = int(rob.pop("max_collisions", 0))
    explore_r = float(rob.pop("explore_radius_m", 15.0))
    return Episode(
        scene,
        lidar=LidarSpec.from_config(dict(sensor["lidar"])),
        camera=CameraSpec.from_config(dict(sensor["camera"])),
        detector=DetectorSpec.from_config(dict(sensor["detector"])),
        robot=RobotSpec.from_config(rob),
        latency=LatencySpec.from_config(dict(sensor["latency"])),
        max_collisions=max_coll,
        explore_radius_m=explore_r,
    )


def build_agent(
    cfg: Mapping[str, Any],
    episode: Episode,
    store: TaskMapStore | None,
    proposer: Any = None,
    seed: int = 0,
) -> SearchAgent:
    """A :class:`SearchAgent` for the episode's world (maps sized to its rectangle; the
    detector's identification range and the scene's success radius as the robot knows them)."""
    w = episode.scene.world
    return make_agent(
        cfg, episode.scene.class_names, w.origin_xy_m, w.size_m, store, proposer, seed,
        identify_range_m=float(episode.detector.identify_range_m),
        success_radius_m=float(episode.scene.spec.success_radius_m),
    )  # fmt: skip


SEEDED_KINDS = ("simulated", "random")  # proposers whose randomness is re-seeded per world
# proposers under which a seed's episodes do not depend on the seeds run before it (run.resume)
SEED_INDEPENDENT_KINDS = (*SEEDED_KINDS, "oracle", "heading")


def seed_proposer(cfg: Mapping[str, Any], seed: int, proposer: Any, episode: Episode) -> Any:
    """The proposer of one world: a fresh simulated (or random) proposer per world seed (its RNG
    from ``proposer.seed`` and the world seed), so an episode's result depends on its seed, not
    on the seeds run before it in the same job (the simulated one's in-context learning still
    carries across the episodes of one seed); the oracle (:mod:`get_jax.sim.oracle`, an upper
    bound) on this world's ground truth. Other kinds (a real model, a cassette) are kept."""
    pcfg = dict(cfg["proposer"])
    kind = pcfg.get("kind")
    if kind == "oracle":
        return OracleProposer(episode)
    if kind not in SEEDED_KINDS:
        return proposer
    pcfg["seed"] = int(pcfg.get("seed", 0)) * 1_000_003 + int(seed)
    return make_proposer_checked({**cfg, "proposer": pcfg})


def oracle_agreement(oracle: OracleProposer, record: dict[str, Any], n: int) -> dict[str, Any]:
    """Kendall's tau of a DoUT decision's lists to the oracle's ranking at the same pose: the
    Proposer's D (None where it gave none) and the Evaluator's D*."""
    ref = oracle.ranking(n)
    dout = record["dout"]
    d = dout.get("propositions")
    return {"ranking": ref, "tau_proposer": None if d is None else kendall_tau(d, ref),
            "tau_ranked": kendall_tau(dout["ranking"], ref)}  # fmt: skip


def search_task(episode: Episode) -> SearchTask:
    """The agent's view of the episode's task (no position), named as the scene names it
    (``target_noun``, e.g. "Find the target classroom A-105.")."""
    task = episode.info.task
    noun = episode.scene.spec.target_noun or task.class_name
    return SearchTask(
        target_class=task.class_name,
        instance_name=task.instance_name,
        description=f"Find the target {noun} {task.instance_name}.",
        size_m=float(task.size_m),
        target_noun=noun,
    )


def run_episode(
    episode: Episode,
    agent: SearchAgent,
    seed: int,
    task: Any = None,
    start: Any = None,
    progress: ProgressFn | None = None,
    progress_every: int = 10,
    label: str = "",
    draw_seed: int | None = None,
    oracle: OracleProposer | None = None,
) -> dict[str, Any]:
    """One episode: reset, ``act``/``step`` until done, then the metrics record (a dict).
    ``draw_seed`` (default ``seed``) draws the task and start when they are not given. With
    ``oracle`` every DoUT decision's record gets the oracle's ranking at its pose and the
    Kendall tau of D and D* to it (``oracle``; the ladder's diagnostic, never an input)."""
    obs = episode.reset(seed if draw_seed is None else int(draw_seed), task=task, start=start)
    info = episode.info
    agent.reset(search_task(episode))
    refused0 = agent.maps.n_scans_refused  # the map may be kept from earlier episodes
    mode_time = {m: 0.0 for m in MODES}
    wall0 = time.perf_counter()
    wall_after_warmup, sim_after_warmup = None, None
    n = 0
    while not info.done and n < agent.config.max_decisions:
        cmd = agent.act(obs)
        if oracle is not None and "dout" in agent.records[-1]:
            rec = agent.records[-1]
            rec["oracle"] = oracle_agreement(oracle, rec, agent.maps.n_segments)
        t_prev = obs.time_s
        obs = episode.step(cmd, model_calls=agent.last_model_calls)
        mode_time[agent.last_mode] = mode_time.get(agent.last_mode, 0.0) + (obs.time_s - t_prev)
        n += 1
        if n == 3:  # compile excluded: speed measured from the third cycle on
            wall_after_warmup, sim_after_warmup = time.perf_counter(), obs.time_s
        if progress is not None and (n % max(1, progress_every) == 0 or info.done):
            progress({"label": label, "decisions": n, "time_s": round(obs.time_s, 1),
                      "path_length_m": round(info.path_length_m, 1), "mode": agent.last_mode,
                      "explored_fraction": round(info.explored_fraction, 3),
                      "done": info.done})  # fmt: skip
    wall = time.perf_counter() - wall0
    if info.success and agent.target_xyz_m is None:
        # identified in the episode's last observation (in the buildings a door sign is read
        # within 4 m, about where the episode succeeds): the agent never acted on it
        agent.locate_target(obs)
    if info.success and agent.target_xyz_m is not None:
        agent.record_success(agent.target_xyz_m, info.task.size_m)
    rec = info.summary()
    u = agent.usage
    speed = None
    if wall_after_warmup is not None:
        dw = time.perf_counter() - wall_after_warmup
        speed = (obs.time_s - sim_after_warmup) / dw if dw > 0 else None
    rec.update(
        {
            "label": label,
            "seed": int(seed),
            "method": agent.strategy.name,
            "decisions": n,
            "model_calls": u["calls"],
            "retries": u["retries"],
            "prompt_tokens": u["prompt_tokens"],
            "completion_tokens": u["completion_tokens"],
            "proposer_latency_ms": u["proposer_latency_ms"],
            "decisions_with_model": u["decisions_llm"],
            "time_per_mode_s": {k: round(v, 3) for k, v in mode_time.items() if v > 0},
            "explored_history": [[float(t), float(f)] for t, f in info.explored_history],
            "blocked_replans": agent.n_blocked_replans,
            "recoveries": agent.n_recoveries,
            "recovery_loops": agent.n_recovery_loops,
            "octomap_scans_refused": agent.maps.n_scans_refused - refused0,
            "start_pose": info.start_pose.tolist(),
            "target_xy_m": info.task.position_world_m[:2].tolist(),
            "wall_s": wall,
            "sim_speed_x": speed,
            "mean_cycle_ms": float(np.mean([r["wall_ms"]["cycle_ms"] for r in agent.records]))
            if agent.records
            else None,
        }
    )
    rec.update(agent.strategy.summary())
    return rec


# ------------------------------------------------------------------------------- picture

MODE_BGR = {
    "reasoning": (0, 0, 230),
    "experienced": (200, 60, 0),
    "coverage": (0, 160, 0),
    "approach": (0, 200, 255),
    "recovery": (200, 0, 200),
    "frontier": (0, 120, 255),
}


def episode_picture(
    episode: Episode, agent: SearchAgent, store: TaskMapStore | None, pixel_m: float = 0.2
) -> np.ndarray:
    """(H, W, 3) uint8 RGB: world, explored area, trajectory by mode, decision points, task-map
    components (circles, darker = heavier), the target (red circle)."""
    import cv2

    from get_jax.sim.render import top_down

    info = episode.info
    img = top_down(episode.scene, info.time_s, info.task, None, pixel_m=pixel_m).astype(np.float32)
    h, wpx = img.shape[:2]
    w = episode.scene.world
    res = pixel_m

    def px(xy: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy, np.float64)
        u = (xy[..., 0] - w.origin_xy_m[0]) / res
        v = h - (xy[..., 1] - w.origin_xy_m[1]) / res
        return np.round(np.stack([u, v], -1)).astype(np.int32)

    # explored area: the agent's explored raster, brightened
    maps = agent.maps
    ex = np.asarray(maps.roadmap.state.explored)
    ix, iy = np.nonzero(ex)
    if len(ix):
        p = px(maps.global_cell_to_world(np.stack([ix, iy], -1)))
        ok = (p[:, 0] >= 0) & (p[:, 0] < wpx) & (p[:, 1] >= 0) & (p[:, 1] < h)
        p = p[ok]
        img[p[:, 1], p[:, 0]] = 0.55 * img[p[:, 1], p[:, 0]] + 0.45 * 255
    bgr = np.ascontiguousarray(np.clip(img, 0, 255).astype(np.uint8)[..., ::-1])
    # trajectory coloured by the mode active at each tick
    path = np.asarray(info.path_xy_m)
    recs = agent.records
    if len(path) > 1 and recs:
        times = np.array([r["time_s"] for r in recs])
        modes = [r["mode"] for r in recs]
        n_ticks = len(path)
        t_ticks = np.linspace(0.0, info.time_s, n_ticks)
        k = np.clip(np.searchsorted(times, t_ticks, side="right") - 1, 0, len(recs) - 1)
        pts = px(path[:, :2])
        for i in range(n_ticks - 1):
            col = MODE_BGR.get(modes[k[i]], (60, 60, 60))
            cv2.line(bgr, tuple(map(int, pts[i])), tuple(map(int, pts[i + 1])), col, 2)
        for r in recs:
            c = px(np.asarray(r["pose"][:2]))
            cv2.circle(bgr, (int(c[0]), int(c[1])), 2, (0, 0, 0), -1)
    # task-map components shaded by weight
    if store is not None and info.task.instance_name in store:
        means, wts = store.components(info.task.instance_name)
        wmax = max(float(np.max(wts)), 1e-9) if len(wts) else 1.0
        for m, wt in zip(means, wts, strict=True):
            c = px(np.asarray(m[:2]))
            shade = int(255 * (1.0 - 0.8 * float(wt) / wmax))
            cv2.circle(bgr, (int(c[0]), int(c[1])), max(3, int(3.0 / res)), (255, shade, shade), 2)
    c = px(info.task.position_world_m[:2])
    cv2.circle(bgr, (int(c[0]), int(c[1])), max(4, int(3.0 / res)), (0, 0, 255), 2)
    y = 18
    for m, col in MODE_BGR.items():
        cv2.putText(bgr, m, (8, y), cv2.FONT_HERSHEY_SIMPLEX, 0.5, col, 2)
        y += 18
    return np.ascontiguousarray(bgr[..., ::-1])


def save_png(path: Path, rgb: np.ndarray) -> Path:
    import cv2

    ok, buf = cv2.imencode(".png", np.ascontiguousarray(rgb[..., ::-1]))
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return atomic_write_bytes(path, buf.tobytes())


# ------------------------------------------------------------------------------- summary


def _stats(xs: list[float]) -> dict[str, float | None]:
    a = np.asarray([x for x in xs if x is not None and math.isfinite(x)], np.float64)
    if a.size == 0:
        return {"mean": None, "std": None, "n": 0}
    return {"mean": float(a.mean()), "std": float(a.std()), "n": int(a.size)}


def summarise(records: list[dict[str, Any]]) -> dict[str, Any]:
    """Mean and std of the DESIGN §5 metrics over episode records."""
    if not records:
        return {"episodes": 0}
    ok = [r for r in records if r["success"]]
    return {
        "episodes": len(records),
        "success_rate": len(ok) / len(records),
        "spl": float(np.mean([r["spl"] for r in records])),
        "path_length_m": _stats([r["path_length_m"] for r in records]),
        "path_length_success_m": _stats([r["path_length_m"] for r in ok]),
        "time_s": _stats([r["time_s"] for r in records]),
        "time_success_s": _stats([r["time_s"] for r in ok]),
        "collisions": int(sum(r["collisions"] for r in records)),
        "collisions_static": int(sum(r.get("collisions_static", 0) for r in records)),
        "collisions_moving": int(sum(r.get("collisions_moving", 0) for r in records)),
        "model_calls": _stats([r["model_calls"] for r in records]),
        "sim_speed_x": _stats([r["sim_speed_x"] for r in records]),
        "failure_causes": {
            c: sum(1 for r in records if r["failure_cause"] == c)
            for c in sorted({r["failure_cause"] for r in records if r["failure_cause"]})
        },
    }


def _episode_files(out: Path, seed: int, k: int) -> dict[str, Path]:
    """Episode ``k`` of ``seed``'s files in the output folder, by the summary's ``files`` kind:
    its decisions, its reasoning decisions' sequence and its picture."""
    return {
        "decisions": out / f"decisions_{seed}_{k}.jsonl",
        "sequences": out / f"sequence_{seed}_{k}.npz",
        "png": out / f"episode_{seed}_{k}.png",
    }


def _task_map_file(out: Path, seed: int) -> Path:
    """A seed's own task map file in the output folder (without ``run.task_map_path``)."""
    return out / f"task_maps_seed{seed}.json"


def _finished_seeds(
    cfg: Mapping[str, Any], jsonl: Path, seeds: list[int], n_eps: int
) -> dict[int, list[dict[str, Any]]]:
    """``run.resume``: ``seed -> its n_eps records`` of the seeds in ``jsonl`` with every episode
    recorded; the task map files of the other seeds are deleted (a stopped seed restarts from an
    empty memory). ValueError where resuming would not reproduce an uninterrupted run."""
    run = dict(cfg.get("run") or {})
    if run.get("task_map_path"):
        raise ValueError("run.resume: the seeds share run.task_map_path, so a stopped seed's "
                         "memory cannot be reset; leave it null")  # fmt: skip
    kind = dict(cfg["proposer"]).get("kind") if uses_proposer(cfg) else None
    if kind is not None and kind not in SEED_INDEPENDENT_KINDS:
        raise ValueError(f"run.resume: proposer kind {kind!r} carries over from one seed to the "
                         f"next; resuming needs one of {list(SEED_INDEPENDENT_KINDS)}")  # fmt: skip
    method, scene = dict(cfg["method"]).get("name", "get"), cfg["scene"]["scene"]
    by_seed: dict[int, dict[int, dict[str, Any]]] = {}
    lines = jsonl.read_text().splitlines() if jsonl.is_file() else []
    for i, line in enumerate(lines, 1):
        try:
            rec = json.loads(line)
            seed, k = int(rec["seed"]), int(rec["episode"])
        except (ValueError, KeyError, TypeError) as e:
            raise ValueError(f"run.resume: {jsonl} line {i} is not an episode record ({e})") from e
        if (rec.get("method"), rec.get("scene")) != (method, scene):
            got = f"method {rec.get('method')!r} in scene {rec.get('scene')!r}"
            raise ValueError(f"run.resume: {jsonl} line {i} is {got}, not {method!r} in {scene!r}")
        by_seed.setdefault(seed, {})[k] = rec
    kept = {s: [by_seed[s][k] for k in range(n_eps)] for s in seeds
            if set(by_seed.get(s, {})) == set(range(n_eps))}  # fmt: skip
    for s in seeds:
        if s not in kept:
            _task_map_file(jsonl.parent, s).unlink(missing_ok=True)
    log.info("run.resume: %d of %d seeds kept from %s", len(kept), len(seeds), jsonl)
    return kept


def _jsonable(x: Any) -> Any:
    return json.loads(
        json.dumps(x, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))
    )


def run_from_config(
    cfg: Any, output_dir: str | Path, progress: ProgressFn | None = None
) -> dict[str, Any]:
    """Run the episodes of a composed config (module docstring) and write the outputs.

    Returns the summary dict (also written to ``output_dir/summary.json``) with ``outputs``
    (paths) and ``episodes`` (the per-episode records). Raises at start-up, before any episode,
    for a proposer profile without its API key or a bad config.
    """
    cfg = _plain(cfg)
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    run = dict(cfg.get("run") or {})
    method = dict(cfg["method"]).get("name", "get")
    proposer = None
    if uses_proposer(cfg) and dict(cfg["proposer"]).get("kind") != "oracle":
        proposer = make_proposer_checked(cfg)  # fails here, not mid-episode, without a key
    seeds = list(run.get("seeds") or [0])
    n_eps = int(run.get("episodes", 1))
    keep_map = bool(run.get("keep_map", True))
    change_task = bool(run.get("change_task", False))
    if change_task and (run.get("task") is not None or run.get("start") is not None):
        raise ValueError("run.change_task draws every episode's task and start: "
                         "leave run.task and run.start null")  # fmt: skip
    move_target = bool(run.get("move_target", False))
    if move_target and change_task:
        raise ValueError("run.move_target keeps the task and moves its target; run.change_task "
                         "draws a new one: set one of them")  # fmt: skip
    move_from = int(run["move_from_episode"]) if move_target else n_eps
    if move_target and not 1 <= move_from < n_eps:
        raise ValueError(f"run.move_from_episode={move_from} must name one of episodes 1.."
                         f"{n_eps - 1} (run.episodes={n_eps}) for run.move_target")  # fmt: skip
    records: list[dict[str, Any]] = []
    files: dict[str, list[str]] = {"png": [], "decisions": [], "sequences": [], "task_maps": []}
    jsonl = out / "episodes.jsonl"
    kept = _finished_seeds(cfg, jsonl, seeds, n_eps) if run.get("resume") else {}
    if kept and progress is not None:
        progress({"kept_episodes": n_eps * len(kept)})
    for seed in seeds:
        if seed in kept:  # run.resume: this seed's episodes are on disk
            records.extend(kept[seed])
            for k in range(n_eps):
                for kind, path in _episode_files(out, seed, k).items():
                    if path.is_file():
                        files[kind].append(str(path))
            files["task_maps"].append(str(_task_map_file(out, seed)))
            continue
        episode = build_episode(cfg, int(seed))
        if uses_proposer(cfg):
            proposer = seed_proposer(cfg, int(seed), proposer, episode)
        oracle = (
            OracleProposer(episode) if run.get("oracle_tau", True) and uses_proposer(cfg) else None
        )
        tm_path = run.get("task_map_path") or _task_map_file(out, seed)
        mcfg = dict(cfg["memory"])
        store = TaskMapStore.from_config({**mcfg, "path": str(tm_path)})
        files["task_maps"].append(str(tm_path))
        agent = None
        task, start = run.get("task"), run.get("start")
        moved = None  # run.move_target: the target at its other place, drawn once per seed
        for k in range(n_eps):
            if agent is None or not keep_map:
                agent = build_agent(cfg, episode, store, proposer, seed=int(seed))
            label = f"{cfg['scene']['scene']}/{method}/seed{seed}/ep{k}"
            draw_k = int(seed) + CHANGED_TASK_SEED_STRIDE * k
            draw = draw_k if change_task else int(seed)
            if k >= move_from:  # run.move_target (move_from is n_eps without it)
                if moved is None:  # the earlier episodes' target, moved
                    moved = episode.scene.moved_task(
                        episode.info.task, draw_k, float(run["move_min_distance_m"])
                    )
                task = moved
            rec = run_episode(
                episode, agent, int(seed), task, start, progress,
                int(run.get("progress_every", 10)), label, draw_seed=draw, oracle=oracle,
            )  # fmt: skip
            rec["episode"] = k
            rec["scene"] = cfg["scene"]["scene"]
            rec["task"] = episode.info.task.instance_name
            rec["change_task"] = change_task
            rec["move_target"] = move_target
            rec["target_moved"] = k >= move_from
            if not change_task:  # repeated search: the first episode's task and start
                task = episode.info.task.instance_name
                start = episode.info.start_pose.tolist()
            records.append(_jsonable(rec))
            atomic_write_text(jsonl, "".join(json.dumps(r) + "\n" for r in records))
            ep_files = _episode_files(out, seed, k)
            dec_path = ep_files["decisions"]
            atomic_write_text(
                dec_path, "".join(json.dumps(_jsonable(r)) + "\n" for r in agent.records)
            )
            files["decisions"].append(str(dec_path))
            if run.get("record_sequence", True):
                seq = agent.strategy.decision_sequence(agent.maps.class_names,
                                                       f"search episode {label}")  # fmt: skip
                if seq is not None:
                    p = ep_files["sequences"]
                    seq.save(p)
                    files["sequences"].append(str(p))
            if run.get("png", True):
                p = ep_files["png"]
                save_png(p, episode_picture(episode, agent, store))
                files["png"].append(str(p))
    summary = {
        "method": method,
        "scene": cfg["scene"]["scene"],
        "proposer": dict(cfg["proposer"]).get("name"),
        **summarise(records),
        "outputs": {"dir": str(out), "episodes_jsonl": str(jsonl), **files},
    }
    by_episode = {}
    for k in range(n_eps):
        by_episode[str(k)] = summarise([r for r in records if r["episode"] == k])
    if n_eps > 1:
        summary["by_episode_index"] = by_episode
    atomic_write_text(out / "summary.json", json.dumps(_jsonable(summary), indent=2))
    summary["records"] = records
    return summary
