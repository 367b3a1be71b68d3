"""The jax.export bundle (get_jax.runtime.bundle): exported kernels equal the in-process ones
bit for bit, an agent on the bundle's kernels decides as the default one, the loader runs
without Hydra, and damaged or incompatible bundles are refused."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from get_jax.dout import evaluator as ev
from get_jax.dout import segment_inputs as si
from get_jax.mapping import esdf as esdf_mod
from get_jax.mapping import octomap as om
from get_jax.mapping import octomap_query as oq
from get_jax.mapping.grid2d import Grid2D
from get_jax.perception import panorama as pano
from get_jax.planning import trajectory as traj
from get_jax.runtime import bundle as B

ROOT = Path(__file__).resolve().parents[2]
from get_jax.testing import compose_search  # noqa: E402

# two point buckets and two octomap buckets keep the export and the compiles small
SMALL = ["search.map.point_buckets=[4096,8192]", "octomap.spec.buckets=[4096,16384]"]
BUCKETS = (4096, 8192)
OCTO_BUCKETS = (4096, 16384)


@pytest.fixture(scope="module")
def cfg() -> dict:
    return compose_search(SMALL)


@pytest.fixture(scope="module")
def bundle_dir(cfg, tmp_path_factory) -> Path:
    world = B.world_from_config(cfg)
    return B.export_bundle(cfg, tmp_path_factory.mktemp("b") / "bundle", world)


@pytest.fixture(scope="module")
def bundle(bundle_dir) -> B.Bundle:
    return B.load_bundle(bundle_dir)


@pytest.fixture(scope="module")
def maps(cfg):
    from get_jax.search.mapstack import MapStack

    w = B.world_from_config(cfg)
    return MapStack(cfg, w["class_names"], w["origin_xy_m"], w["size_m"])


def _rewrite_manifest(path: Path, checksum: bool = True, **changes) -> None:
    m = json.loads((path / B.MANIFEST).read_text())
    m.update(changes)
    if checksum:
        m["manifest_sha256"] = B.manifest_checksum(m)
    (path / B.MANIFEST).write_text(json.dumps(m))


def test_manifest_lists_versions_platforms_shapes_and_checksums(bundle, bundle_dir, cfg):
    m = bundle.manifest
    assert m["platforms"] == ["cpu", "cuda"] and m["point_buckets"] == list(BUCKETS)
    assert m["octomap_buckets"] == list(OCTO_BUCKETS)
    assert m["jax_version"] == jax.__version__ and m["get_jax_version"]
    assert m["manifest_sha256"] == B.manifest_checksum(m)
    names = {e["kernel"] for e in m["kernels"].values()}
    assert names == set(B.EXPORTS) and set(bundle.kernels) == set(B.KERNELS)
    for stem, e in m["kernels"].items():
        if e["kernel"] == "refine":  # one export per platform (bundle._planner_exports)
            assert stem == f"refine@{e['platforms'][0]}" and len(e["platforms"]) == 1, stem
        else:
            assert e["platforms"] == ["cpu", "cuda"], stem  # cross-lowered for cuda on this CPU
        assert e["in"] and e["out"] and e["file"] in m["files"]
    assert {"refine@cpu", "refine@cuda"} <= set(m["kernels"])
    assert m["kernels"]["gmm_log_density__4096"]["in"][-1] == {"shape": [4096, 3],
                                                               "dtype": "float32"}  # fmt: skip
    lp = m["kernels"]["label_points__8192"]
    assert lp["in"][1] == {"shape": [8192, 3], "dtype": "float32"}
    assert lp["out"] == [{"shape": [8192], "dtype": "int32"}]
    assert m["kernels"]["octomap_insert__16384"]["x64"]
    assert {"config.json", "world.json"} <= set(m["files"])
    assert bundle.config == json.loads(json.dumps(cfg))
    assert bundle.world["size_m"] == [80.0, 50.0] and bundle.task_maps_path is None
    assert not any(p.name.startswith(".") for p in bundle_dir.parent.iterdir())  # no temp left


@pytest.mark.parametrize("p", BUCKETS)
def test_perception_kernels_equal_in_process(bundle, maps, p):
    k = bundle.kernels
    spec = k["label_points"].__self__.pano_spec
    rng = np.random.default_rng(p)
    n = p - 123
    pts = np.zeros((p, 3), np.float32)
    pts[:n] = rng.uniform([-30, -30, -1], [30, 30, 6], (n, 3)).astype(np.float32)
    pts[5] = np.nan
    valid = np.arange(p) < n
    mask = jnp.asarray(rng.integers(-1, 10, (spec.height_px, spec.width_px)), jnp.int32)
    T = pano.camera_pose_world(maps.camera, jnp.asarray([3.0, -2.0, 0.0], jnp.float32), 0.7)
    params = maps.pano_params
    want = pano.label_points(spec, T, pts, valid, mask, params)
    got = k["label_points"](spec, T, pts, valid, mask, params)
    assert np.array_equal(np.asarray(got), np.asarray(want))  # exact
    assert (np.asarray(got) >= 0).sum() > n // 4
    args = (jnp.asarray([3.0, -2.0], jnp.float32), jnp.float32(0.7), pts, valid,
            jnp.asarray([0.3, 1.3], jnp.float32))  # fmt: skip
    want = pano.segment_obstacle_distance(spec, params, *args)
    got = k["segment_obstacle_distance"](spec, params, *args)
    assert np.array_equal(np.asarray(got), np.asarray(want))
    assert np.isfinite(np.asarray(got)).any()
    if p == BUCKETS[0]:
        want = pano.segment_class_histogram(spec, mask, 10)
        got = k["segment_class_histogram"](spec, mask, 10)
        assert np.array_equal(np.asarray(got), np.asarray(want))
        with pytest.raises(ValueError, match="buckets"):
            k["label_points"](spec, T, pts[:100], valid[:100], mask, params)
        other = pano.PanoramaSpec(width_px=spec.width_px * 2, height_px=spec.height_px,
                                  n_segments=spec.n_segments)  # fmt: skip
        with pytest.raises(ValueError, match="PanoramaSpec"):
            k["segment_class_histogram"](other, jnp.zeros((spec.height_px, 2 * spec.width_px),
                                                          jnp.int32), 10)  # fmt: skip


def test_roadmap_kernels_equal_in_process(bundle, maps, cfg):
    from get_jax.mapping import roadmap as rm

    k = bundle.kernels
    spec = k["label_points"].__self__.pano_spec
    rspec, rparams = maps.roadmap.spec, maps.roadmap.params
    origin = maps.global_origin_xy_m
    a, b = (rm.Roadmap(rspec, rparams, origin, seed=3) for _ in range(2))
    rng = np.random.default_rng(11)
    values = rng.choice(np.array([-1, 0, 0, 0, 0, 1], np.int8), maps.local_shape)
    grid = Grid2D(values, np.array([10.0, 5.0]), maps.resolution_m)
    robot = np.array([30.0, 25.0, 0.0])
    for _ in range(2):
        sa = a.update(grid, robot[:2])
        sb = k["roadmap_update"](b, grid, robot[:2])
        for x, y in zip(jax.tree.leaves(sb), jax.tree.leaves(sa), strict=True):
            assert np.array_equal(np.asarray(x), np.asarray(y))
        assert np.array_equal(np.asarray(b._key), np.asarray(a._key))
        robot = robot + np.array([2.5, 0.5, 0.0])
    assert int(b.state.n_nodes) > 2 and np.asarray(b.state.explored).any()
    for p in BUCKETS:
        pts = np.zeros((p, 3), np.float32)
        n = p - 77
        pts[:n] = (robot + rng.uniform([-20, -20, -0.5], [20, 20, 2.0], (n, 3))).astype(np.float32)
        valid = np.arange(p) < n
        want = si.segment_areas(a, spec, robot, 0.4, pts, valid)
        got = k["segment_areas"](b, spec, robot, 0.4, pts, valid)
        for x, y in zip(got, want, strict=True):
            assert np.array_equal(np.asarray(x), np.asarray(y))
        assert float(np.asarray(got[1]).sum()) > 0  # part of the scan is explored already


def test_evaluator_and_esdf_equal_in_process(bundle, maps, cfg):
    k = bundle.kernels
    evaluator = ev.Evaluator.from_config(dict(cfg["evaluator"]))
    rng = np.random.default_rng(3)
    n = evaluator.spec.num_segments
    d = rng.uniform(0.2, 5.0, n).astype(np.float32)
    d[2] = np.inf
    cover = rng.uniform(1, 50, n).astype(np.float32)
    inputs = evaluator.make_inputs(
        rng.permutation(n), obstacle_distance_m=d, cover_area_m2=cover,
        overlap_area_m2=cover * 0.4, segment_yaw_rad=rng.uniform(-3, 3, n), prev_heading_rad=0.3,
    )  # fmt: skip
    want = jax.device_get(ev.evaluate(evaluator.spec, evaluator.params, inputs))
    got = jax.device_get(k["evaluate"](evaluator.spec, evaluator.params, inputs))
    for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(want), strict=True):
        assert np.array_equal(a, b, equal_nan=True)
    assert type(got) is ev.Ranking
    assert bundle.manifest["specs"]["evaluator"]["criteria"] == list(evaluator.spec.names)
    with pytest.raises(ValueError, match="advisory inputs missing"):
        k["evaluate"](evaluator.spec, evaluator.params,
                      ev.AdvisoryInputs({"order": inputs.order}))  # fmt: skip
    # ESDF window: the map stack's spec on a random local grid
    shape = maps.local_shape
    values = rng.choice(np.array([-1, 0, 0, 0, 1], np.int8), shape)
    grid = Grid2D(values, np.array([-10.0, -12.0]), maps.resolution_m)
    a = esdf_mod.EsdfMap(maps.esdf.spec, maps.esdf.params)
    b = esdf_mod.EsdfMap(maps.esdf.spec, maps.esdf.params)
    wa, ra = a.update(grid, np.array([-5.0, -4.0]))
    wb, rb = k["esdf_update"](b, grid, np.array([-5.0, -4.0]))
    assert ra and rb and b.window is wb
    for x, y in zip(jax.tree.leaves(wb), jax.tree.leaves(wa), strict=True):
        assert np.array_equal(np.asarray(x), np.asarray(y), equal_nan=True)
    assert k["esdf_update"](b, grid, np.array([-5.1, -4.0]))[1] is False  # no rebuild needed


def _same(got, want) -> None:
    """Equal pytrees, leaf by leaf, bit for bit (NaN = NaN)."""
    assert jax.tree.structure(got) == jax.tree.structure(want)
    for x, y in zip(jax.tree.leaves(got), jax.tree.leaves(want), strict=True):
        x, y = np.asarray(x), np.asarray(y)
        assert x.dtype == y.dtype and x.shape == y.shape
        assert np.array_equal(x, y, equal_nan=True)


def _planner_world(maps, rng):
    """A local grid with a wall east of the robot at its centre, and its ESDF window."""
    robot = np.array([30.0, 25.0])
    values = np.zeros(maps.local_shape, np.int8)
    res = maps.resolution_m
    c = np.array(maps.local_shape) // 2
    wall = slice(int(c[0] + 3 / res), int(c[0] + 3.6 / res))
    values[wall, int(c[1] - 3 / res) : int(c[1] + 3 / res)] = 1
    grid = Grid2D(values, robot - c * res, res)
    esdf = esdf_mod.EsdfMap(maps.esdf.spec, maps.esdf.params)
    window, _ = esdf.update(grid, robot)
    return robot, grid, window


def test_planner_kernels_equal_in_process(bundle, maps, cfg):
    """The bundle's trajectory refinement and local target give the in-process results bit for
    bit, on a free path, one through a wall, non-finite inputs, and blocked or empty rankings."""
    from get_jax.planning import local_target as lt
    from get_jax.planning import trajectory as traj

    k = bundle.kernels
    rng = np.random.default_rng(21)
    robot, grid, window = _planner_world(maps, rng)
    tcfg = cfg["planner"]["trajectory"]
    ref = traj.TrajectoryRefiner.from_config(tcfg, maps.esdf.spec)
    exp = traj.TrajectoryRefiner.from_config(tcfg, maps.esdf.spec, kernel=k["refine"])
    assert exp._refine == k["refine"] and ref._refine is traj.refine
    statuses = set()
    for goal in ([0.0, 7.0], [8.0, 0.5], [-5.0, -5.0]):  # free, through the wall, free
        path = np.stack([robot, robot + 0.5 * np.asarray(goal), robot + np.asarray(goal)])
        a, b = ref.refine(path, window), exp.refine(path, window)
        assert dataclasses.asdict(a).keys() == dataclasses.asdict(b).keys()
        for key, x in dataclasses.asdict(a).items():
            assert np.array_equal(np.asarray(dataclasses.asdict(b)[key]), np.asarray(x)), key
        statuses.add(a.status)
    assert 0 in statuses and len(statuses) > 1  # a valid curve and a flagged one
    q0, dt, goal = traj.initial_control_points(
        np.stack([robot, robot + [0.0, 5.0]]), ref.spec.n_control, 0.3, 0.8, None
    )
    q0 = q0.astype(np.float32)
    q0[7] = np.nan
    args = (ref.spec, ref.params, maps.esdf.spec, window, q0, np.float32(dt),
            goal.astype(np.float32))  # fmt: skip
    got = k["refine"](*args)
    _same(got, jax.device_get(traj.refine(*args)))
    assert int(got.status) & traj.NON_FINITE and type(got) is traj.TrajectoryResult
    with pytest.raises(ValueError, match="TrajectorySpec"):
        k["refine"](dataclasses.replace(ref.spec, n_iterations=3), *args[1:])
    # local target: the map stack's window and the ESDF clearance
    planner = lt.LocalTargetPlanner.from_config(cfg["planner"]["local_target"])
    spec, params = planner.spec, planner.params
    n = maps.n_segments
    theta = np.linspace(-np.pi, np.pi, n, endpoint=False).astype(np.float32)
    clear = Grid2D(window.distance_m, window.origin_xy_m, maps.esdf.spec.resolution_m)
    pose = np.array([robot[0], robot[1], 0.3], np.float32)
    ranked = rng.permutation(n)
    cases = [
        (ranked, grid),
        (np.where(np.arange(n) < 3, -1, ranked), grid),  # invalid entries skipped
        (np.full(n, -1), grid),  # no directions
        (ranked, Grid2D(np.ones_like(grid.values), grid.origin_xy_m, grid.resolution_m)),  # blocked
    ]
    reasons = []
    for r, known in cases:
        want = lt.select_local_target(spec, params, r, theta, pose, known, clear)
        got = k["select_local_target"](spec, params, r, theta, pose, known, clear)
        _same(got, jax.device_get(want))
        reasons.append(int(got.reason))
    assert reasons == [lt.OK, lt.OK, lt.NO_DIRECTIONS, lt.NO_TARGET]
    shell = lt.LocalTargetPlanner(spec, params, kernel=k["select_local_target"])
    assert shell._select == k["select_local_target"]
    a, b = planner.select(ranked, theta, pose, grid, clear), shell.select(ranked, theta, pose,
                                                                         grid, clear)  # fmt: skip
    assert a.found and a.segment == b.segment
    assert np.array_equal(a.target_xy_m, b.target_xy_m)
    coarse = Grid2D(grid.values, grid.origin_xy_m, 2 * grid.resolution_m)
    with pytest.raises(ValueError, match="known grid resolution"):
        k["select_local_target"](spec, params, ranked, theta, pose, coarse, clear)


def _gmm_layers(spec, params, rng):
    """An empty layer, one with 3 of its capacity's components, and a full one."""
    from get_jax.memory import gmm as G

    layers = {"empty": G.empty(spec)}
    g = G.empty(spec)
    for i in range(spec.capacity + 4):
        pos = np.array([(i % 6) * 7.0 - 20, (i // 6) * 7.0 - 20, 0.5], np.float32)
        g = G.add_observation_jit(spec, params, g, pos + rng.normal(0, 0.1, 3).astype(np.float32),
                                  jnp.float32(1.5))  # fmt: skip
        if i == 2:
            layers["three"] = g
    layers["full"] = g
    return layers


def test_task_map_kernels_equal_in_process(bundle, cfg):
    """The bundle's GMM kernels give the in-process results bit for bit on layers with no
    component, fewer than the capacity and a full one, for point counts below, between and
    above the buckets (the largest runs in pieces)."""
    from get_jax.memory import gmm as G

    k = bundle.kernels
    spec = G.GMMSpec(**cfg["memory"]["spec"])
    params = G.GMMParams(**cfg["memory"]["params"])
    assert bundle.manifest["specs"]["gmm"] == dataclasses.asdict(spec)
    assert bundle.manifest["gmm_point_buckets"] == list(B.GMM_POINT_BUCKETS)
    rng = np.random.default_rng(8)
    layers = _gmm_layers(spec, params, rng)
    assert [int(G.n_components(g)) for g in layers.values()] == [0, 3, spec.capacity]
    assert int(layers["full"].n_overflow) > 0
    big = B.GMM_POINT_BUCKETS[-1]
    for name, layer in layers.items():
        pos = jnp.asarray([1.0, -2.0, 0.5], jnp.float32)
        want = G.add_observation_jit(spec, params, layer, pos, jnp.float32(2.0))
        _same(k["gmm_add_observation"](spec, params, layer, pos, jnp.float32(2.0)), want)
        means = np.asarray(layer.mean_m)[np.asarray(layer.valid)]
        hits = 0
        for n in (0, 5, B.GMM_POINT_BUCKETS[0] + 1, big + 100):
            pts = rng.uniform(-25, 25, (n, 3)).astype(np.float32)
            if n:
                pts[0] = np.nan
                m = min(len(means), n - 1, 2)
                pts[n - m :] = means[:m] + 0.5  # searched near two components (last piece)
            want = G.searched_components_jit(layer, jnp.asarray(pts), jnp.float32(1.5))
            got = k["gmm_searched_components"](layer, pts, jnp.float32(1.5))
            _same(got, want)
            hits += int(np.asarray(got).sum())
            _same(k["gmm_fade"](spec, params, layer, got),
                  G.fade_jit(spec, params, layer, want))  # fmt: skip
            want = G.log_density_jit(layer, jnp.asarray(pts))
            got = k["gmm_log_density"](layer, pts)
            _same(got, want)
            if n > 1:  # -inf everywhere on the empty layer, finite on the others (row 0 is NaN)
                assert np.isfinite(np.asarray(got)[1:]).all() == (name != "empty")
        assert (hits > 0) == (name != "empty")
    with pytest.raises(ValueError, match="GMMSpec"):
        k["gmm_fade"](dataclasses.replace(spec, overflow="evict_weakest"), params,
                      layers["three"], np.zeros(spec.capacity, bool))  # fmt: skip


def test_task_map_store_on_bundle_kernels_equals_the_default(bundle, cfg, tmp_path):
    from get_jax.memory import gmm as G
    from get_jax.memory.store import KERNEL_NAMES, TaskMapStore

    mem = dict(cfg["memory"])
    a = TaskMapStore.from_config({**mem, "path": str(tmp_path / "a.json")})
    b = TaskMapStore.from_config({**mem, "path": str(tmp_path / "b.json")}, kernels=bundle.kernels)
    assert all(b.kernels[n] == bundle.kernels[n] for n in KERNEL_NAMES)
    assert a.kernels["gmm_fade"] is G.fade_jit
    for s in (a, b):
        for i, xyz in enumerate(([3.0, 4.0, 0.5], [3.2, 4.1, 0.5], [-10.0, 2.0, 0.4])):
            s.record_success("vehicle-17", np.array(xyz), 2.0 + i)
        s.record_success("A-105", np.array([1.0, 1.0, 1.0]), 1.0)
    masks = [s.record_empty_search("vehicle-17", np.array([[3.0, 4.0, 0.5]]), 2.0) for s in (a, b)]
    assert np.array_equal(*masks) and masks[0].any()
    pts = np.random.default_rng(2).uniform(-12, 12, (300, 3))
    assert np.array_equal(a.log_density("vehicle-17", pts), b.log_density("vehicle-17", pts))
    _same(b.snapshot().layers, a.snapshot().layers)
    assert (tmp_path / "a.json").read_bytes() == (tmp_path / "b.json").read_bytes()


def _scan(rng, origin, n):
    az = rng.uniform(-np.pi, np.pi, n)
    el = rng.uniform(-0.4, 0.3, n)
    r = rng.uniform(2.0, 25.0, n)
    d = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], 1)
    pts = (origin + r[:, None] * d).astype(np.float32)
    return pts, rng.integers(-1, 10, n).astype(np.int32)


def test_octomap_insert_and_projection_equal_in_process(bundle, maps):
    k = bundle.kernels
    spec, params = maps.octomap_spec, maps.octomap.params
    a, b = om.SemanticOctoMap(spec, params), om.SemanticOctoMap(spec, params)
    rng = np.random.default_rng(7)
    origin = np.array([30.0, 20.0, 0.45])
    for n in (3000, 9000):  # one scan per octomap bucket (4096, 16384)
        pts, lab = _scan(rng, origin, n)
        ia = a.insert(pts, origin, lab)
        ib = k["octomap_insert"](b, pts, origin, lab)
        assert ia == ib and ib.bucket in OCTO_BUCKETS
        for x, y in zip(jax.tree.leaves(b.state), jax.tree.leaves(a.state), strict=True):
            assert np.array_equal(np.asarray(x), np.asarray(y), equal_nan=True)
        assert b.last_aux == a.last_aux
        origin = origin + np.array([4.0, 1.0, 0.0])
    assert int(b.state.n_scans) == 2 and int(b.state.n_free) < spec.capacity_blocks
    center = jnp.asarray([31.0, 19.0], jnp.float32)
    want = jax.jit(lambda s, c: oq.obstacle_map(spec, params, s, maps.band_m, c, maps.local_shape))(
        a.state, center
    )
    got = k["obstacle_map"](b.state, center)
    assert np.array_equal(np.asarray(got.values), np.asarray(want.values))
    assert np.array_equal(np.asarray(got.origin_xy_m), np.asarray(want.origin_xy_m))
    assert got.resolution_m == want.resolution_m
    assert (np.asarray(got.values) == 1).any()
    with pytest.raises(ValueError, match="OctoMapSpec"):
        import dataclasses

        other = om.SemanticOctoMap(dataclasses.replace(spec, chunk_rays=256), params)
        k["octomap_insert"](other, pts, origin, lab)


def _untimed(x):
    """A decision record without its wall-clock fields (``*_ms``, latencies)."""
    if isinstance(x, dict):
        return {
            k: _untimed(v) for k, v in x.items() if not k.endswith("_ms") and "latency" not in k
        }
    if isinstance(x, list | tuple):
        return [_untimed(v) for v in x]
    return x


def test_agent_on_bundle_kernels_decides_as_the_default(bundle, cfg, tmp_path):
    from get_jax.memory.store import TaskMapStore
    from get_jax.search.factory import make_agent
    from get_jax.sim.runner import build_episode, search_task

    def run(kernels, conf, name):
        ep = build_episode(cfg, 0)
        store = TaskMapStore.from_config({**dict(cfg["memory"]), "path": str(tmp_path / name)})
        w = ep.scene.world
        agent = make_agent(
            conf, ep.scene.class_names, w.origin_xy_m, w.size_m, store, seed=0,
            identify_range_m=float(ep.detector.identify_range_m),
            success_radius_m=float(ep.scene.spec.success_radius_m), kernels=kernels,
        )  # fmt: skip
        obs = ep.reset(0)
        agent.reset(search_task(ep))
        cmds = []
        for _ in range(4):
            cmd = agent.act(obs)
            cmds.append(cmd)
            obs = ep.step(cmd, model_calls=agent.last_model_calls)
        recs = [_untimed(r) for r in agent.records]
        return cmds, recs, agent

    calls = {"refine": 0, "select_local_target": 0}

    def counted(name):
        def call(*args, **kwargs):
            calls[name] += 1
            return bundle.kernels[name](*args, **kwargs)

        return call

    c0, r0, a0 = run(None, cfg, "a.json")
    kernels = {**bundle.kernels, **{n: counted(n) for n in calls}}
    c1, r1, a1 = run(kernels, bundle.config, "b.json")
    assert a1.motion.refiner._refine is kernels["refine"]
    assert a1.strategy.reasoning.local_target._select is kernels["select_local_target"]
    assert a1.store.kernels["gmm_add_observation"] == bundle.kernels["gmm_add_observation"]
    assert calls["refine"] > 0 and calls["select_local_target"] > 0  # they ran in the 4 steps
    assert a0.motion.refiner._refine is traj.refine
    assert a1.maps._label_points == bundle.kernels["label_points"]
    assert not a1.maps._chain  # the bundle's one map step runs (not the chain of its stages)
    assert a1.maps._step_kernels["map_step"] == bundle.kernels["map_step"]
    assert json.dumps(r1, default=str) == json.dumps(r0, default=str)
    for x, y in zip(c1, c0, strict=True):
        assert (x.v_mps, x.omega_radps, x.stop, x.reason) == (y.v_mps, y.omega_radps, y.stop,
                                                               y.reason)  # fmt: skip
        assert (x.trajectory_xy_m is None) == (y.trajectory_xy_m is None)
        if x.trajectory_xy_m is not None:
            assert np.array_equal(x.trajectory_xy_m, y.trajectory_xy_m)
    for x, y in zip(jax.tree.leaves(a1.maps.octomap.state), jax.tree.leaves(a0.maps.octomap.state),
                    strict=True):  # fmt: skip
        assert np.array_equal(np.asarray(x), np.asarray(y), equal_nan=True)
    assert int(a1.maps.octomap.state.n_scans) == 4
    for a in (a0, a1):  # the task map's update on the bundle's kernel
        assert a.record_success(np.array([12.0, 8.0, 0.5]), 2.0)
    _same(a1.store.snapshot().layers, a0.store.snapshot().layers)


def test_loads_in_a_fresh_process_without_hydra_or_experiments(bundle_dir):
    script = textwrap.dedent(
        f"""
        import sys
        import numpy as np
        from get_jax.runtime.bundle import load_bundle
        b = load_bundle({str(bundle_dir)!r})
        k = b.kernels["label_points"]
        spec = k.__self__.pano_spec
        pts = np.ones((4096, 3), np.float32) * 3
        mask = np.full((spec.height_px, spec.width_px), 4, np.int32)
        labels = k(spec, np.eye(4, dtype=np.float32), pts, None, mask)
        assert int(np.asarray(labels)[0]) == 4, labels
        bad = sorted(m for m in sys.modules if m.split(".")[0] in ("hydra", "experiments"))
        assert not bad, bad
        print("ok", b.platform)
        """
    )
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    r = subprocess.run([sys.executable, "-c", script], cwd=ROOT, env=env, capture_output=True,
                       text=True, timeout=300)  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.strip() == "ok cpu"


def test_damaged_or_incompatible_bundles_are_refused(bundle_dir, tmp_path):
    def copy(name):
        return Path(shutil.copytree(bundle_dir, tmp_path / name))

    with pytest.raises(B.BundleError, match="not found"):
        B.load_bundle(tmp_path / "nothing")
    p = copy("flip")
    f = p / "kernels" / "label_points__4096.jaxexport"
    data = bytearray(f.read_bytes())
    data[len(data) // 2] ^= 1
    f.write_bytes(bytes(data))
    with pytest.raises(B.BundleError, match=r"bad checksum of kernels/label_points__4096"):
        B.load_bundle(p)
    p = copy("missing")
    (p / "world.json").unlink()
    with pytest.raises(B.BundleError, match=r"missing files \['world.json'\]"):
        B.load_bundle(p)
    p = copy("nomanifest")
    (p / B.MANIFEST).unlink()
    with pytest.raises(B.BundleError, match="missing manifest"):
        B.load_bundle(p)
    p = copy("edited")
    _rewrite_manifest(p, checksum=False, point_buckets=[1])
    with pytest.raises(B.BundleError, match="bad checksum of manifest.json"):
        B.load_bundle(p)
    p = copy("version")
    _rewrite_manifest(p, get_jax_version="0.2.0")
    with pytest.raises(B.BundleError, match="made by get_jax 0.2.0.*major.minor must match"):
        B.load_bundle(p)
    p = copy("patch")
    _rewrite_manifest(p, get_jax_version="0.1.7")  # a patch release is compatible
    assert B.load_bundle(p).platform == "cpu"
    p = copy("serialisation")
    _rewrite_manifest(p, calling_convention_versions=[99])
    with pytest.raises(B.BundleError, match="serialisation .calling convention. version 99"):
        B.load_bundle(p)
    p = copy("outside")
    m = json.loads((p / B.MANIFEST).read_text())
    _rewrite_manifest(p, files={**m["files"], "../x.json": "0" * 64})
    with pytest.raises(B.BundleError, match="outside the bundle"):
        B.load_bundle(p)
    p = copy("malformed")
    _rewrite_manifest(p, specs={})
    with pytest.raises(B.BundleError, match="malformed manifest.json"):
        B.load_bundle(p)
    p = copy("cpuonly")
    _rewrite_manifest(p, platforms=["cpu"])
    with pytest.raises(B.BundleError, match="platform 'cuda' is not in the bundle"):
        B.load_bundle(p, platform="cuda")
    with pytest.raises(B.BundleError, match="'rocm' is not in the bundle"):
        B.load_bundle(bundle_dir, platform="rocm")
    if not any(d.platform == "gpu" for d in jax.devices()):
        with pytest.raises(B.BundleError, match="'cuda' has no device in this process"):
            B.load_bundle(bundle_dir, platform="cuda")


def test_a_bundle_lacking_a_kernel_or_of_an_older_format_is_refused(bundle_dir, tmp_path):
    p = Path(shutil.copytree(bundle_dir, tmp_path / "lacking"))
    m = json.loads((p / B.MANIFEST).read_text())
    new = ("refine", "select_local_target", "gmm_log_density", "gmm_add_observation",
           "gmm_searched_components", "gmm_fade")  # fmt: skip
    assert set(new) <= set(B.EXPORTS)
    for name in new:
        drop = {stem for stem, e in m["kernels"].items() if e["kernel"] == name}
        assert drop, name
        kernels = {s: e for s, e in m["kernels"].items() if s not in drop}
        files = {f: d for f, d in m["files"].items() if Path(f).stem not in drop}
        _rewrite_manifest(p, kernels=kernels, files=files)
        with pytest.raises(B.BundleError, match=rf"lacks exported functions \['{name}'\]"):
            B.load_bundle(p)
    old = B.FORMAT_VERSION - 1  # 4: the octomap state's dense index
    _rewrite_manifest(p, **{k: m[k] for k in ("kernels", "files")}, format_version=old)
    with pytest.raises(
        B.BundleError, match=f"format version {old}, this get_jax reads {B.FORMAT_VERSION}"
    ):
        B.load_bundle(p)
    _rewrite_manifest(p, format_version=B.FORMAT_VERSION)
    assert B.load_bundle(p).platform == "cpu"


def test_from_bundle_runs_the_bundles_planner_and_task_map_kernels(bundle_dir):
    from get_jax.memory.store import KERNEL_NAMES
    from get_jax.runtime.loop import SearchRuntime
    from get_jax.search.strategy import SearchTask

    task = SearchTask(target_class="vehicle", instance_name="vehicle-17", size_m=4.5)
    with SearchRuntime.from_bundle(bundle_dir, task, warmup=False,
                                   runtime={"synchronous": True}) as rt:  # fmt: skip
        agent = rt.agent
        owner = agent.maps._step_kernels["map_step"].__self__  # the bundle's kernels
        assert isinstance(owner, B._Kernels)
        used = {
            "refine": agent.motion.refiner._refine,
            "select_local_target": agent.strategy.reasoning.local_target._select,
            **{n: agent.store.kernels[n] for n in KERNEL_NAMES},
        }
        for name, fn in used.items():
            assert fn.__self__ is owner and fn.__func__ is getattr(B._Kernels, name), name


def test_export_is_atomic_and_refuses_to_clobber(cfg, bundle_dir, tmp_path, monkeypatch):
    world = B.world_from_config(cfg)
    before = sorted(p.name for p in bundle_dir.rglob("*"))
    with pytest.raises(B.BundleError, match="exists"):
        B.export_bundle(cfg, bundle_dir, world)
    assert sorted(p.name for p in bundle_dir.rglob("*")) == before
    with pytest.raises(ValueError, match="world.size_m"):
        B.export_bundle(cfg, tmp_path / "bad", {**world, "size_m": [80.0, -1.0]})
    with pytest.raises(B.BundleError, match="task maps"):
        B.export_bundle(cfg, tmp_path / "bad", world, task_maps_path=tmp_path / "none.json")

    def crash(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(B, "_move_into_place", crash)
    out = tmp_path / "half"
    with pytest.raises(OSError, match="disk full"):
        B.export_bundle(cfg, out, world, platforms=("cpu",))
    assert list(tmp_path.iterdir()) == []  # neither the bundle nor its temporary folder


def test_get_export_main_writes_a_bundle(tmp_path):
    tm = tmp_path / "task_maps.json"
    tm.write_text('{"classes": {}}\n')
    out = tmp_path / "bundle"
    args = [f"export.out={out}", *SMALL, "sensor.camera.width_px=360",
            "sensor.camera.height_px=180", "scene=small", "export.platforms=[cpu]",
            f"export.task_maps={tm}",
            f"hydra.run.dir={tmp_path / 'hydra'}", "hydra.output_subdir=null"]  # fmt: skip
    # as the console script does: the module imported (not __main__), then main()
    code = "import sys; sys.argv[0] = 'get-export'; from experiments.export import main; main()"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, "-c", code, *args], cwd=tmp_path, capture_output=True,
                       text=True, timeout=300, env=env)  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    assert f"bundle: {out}" in r.stdout and "label_points: buckets [4096, 8192]" in r.stdout
    b = B.load_bundle(out)
    assert b.manifest["platforms"] == ["cpu"] and b.task_maps_path == out / "task_maps.json"
    assert b.task_maps_path.read_text() == tm.read_text()
    assert "export" not in b.config and b.config["scene"]["scene"] == "small"
    assert b.world["size_m"] == [80.0, 50.0]
    with pytest.raises(B.BundleError, match="not in the bundle"):
        B.load_bundle(out, platform="cuda")
    again = [sys.executable, "-c", code, f"export.out={out}", "scene=small"]
    r = subprocess.run(again, cwd=tmp_path, capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 2 and "exists" in r.stderr  # no silent overwrite


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ([], "get-export: export.out: must be given (it has no default)"),
        (["export.out=b", "export.platforms=[gpu]"],
         "get-export: export.platforms[0]='gpu': must be one of ['cpu', 'cuda', 'rocm', 'tpu']"),
        (["export.out=b", "export.oot=c"], "get-export: unknown key export.oot (valid: ['out', "),
        (["export.out=b", "export.overwrite=maybe"], "get-export: export.overwrite=maybe: "),
    ],
)  # fmt: skip
def test_get_export_checks_its_typed_group_at_start_up(tmp_path, args, message):
    """The ``export`` group is typed (ExportConfig): a missing ``out``, an unknown platform or
    key, a non-boolean ``overwrite`` end get-export with exit 2 and one line, writing nothing."""
    code = "import sys; sys.argv[0] = 'get-export'; from experiments.export import main; main()"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, "-c", code, *args], cwd=tmp_path, capture_output=True,
                       text=True, timeout=120, env=env)  # fmt: skip
    assert r.returncode == 2, r.stderr[-2000:]
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("get-export:")]
    assert len(lines) == 1 and lines[0].startswith(message), r.stderr[-2000:]
    assert list(tmp_path.iterdir()) == []  # nothing written (no run folder, no bundle)


def test_get_export_help_lists_the_export_group():
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, "-m", "experiments.export", "--help"], cwd=ROOT,
                       capture_output=True, text=True, timeout=120, env=env)  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    block = r.stdout[r.stdout.index("\nexport:\n") :]
    for key in ("out: ???", "platforms:", "world: null", "task_maps: null", "overwrite: false"):
        assert key in block.split("\n\n")[0], block[:400]


def test_map_step_export_equals_in_process_and_the_chain_of_exports(bundle, cfg):
    """The bundle's map step gives the in-process step's maps bit for bit, and so does the
    chain of the bundle's single-stage kernels (a map stack given only those)."""
    from get_jax.search.mapstack import MapStack
    from get_jax.search.mapstep import INFO_KEYS
    from get_jax.sim.runner import build_episode
    from get_jax.types import Command

    ep = build_episode(cfg, 0)
    obs = ep.reset(0)
    w = ep.scene.world
    singles = {k: v for k, v in bundle.kernels.items() if k not in ("map_step", "esdf_refresh")}
    stacks = [MapStack(cfg, ep.scene.class_names, w.origin_xy_m, w.size_m, kernels=k)
              for k in (None, bundle.kernels, singles)]  # fmt: skip
    assert [m._chain for m in stacks] == [False, False, True]
    for i in range(3):
        for m in stacks:
            m.integrate(obs)
        if i == 1:
            for m in stacks:
                m.rebuild_esdf(obs.pose.as_se2()[:2])
        ref = [np.asarray(x) for x in jax.tree.leaves(stacks[0].map_state())]
        for m in stacks[1:]:
            got = [np.asarray(x) for x in jax.tree.leaves(m.map_state())]
            for x, y in zip(got, ref, strict=True):
                assert np.array_equal(x, y, equal_nan=True)
            assert np.array_equal(m.segments.class_histogram, stacks[0].segments.class_histogram)
        obs = ep.step(Command(time_s=obs.time_s, stop=True))
    spec = stacks[1]._step_spec(stacks[1].pano_spec)
    prep = stacks[1]._prepare(obs)
    prep["mask"] = obs.panorama_mask
    scan = stacks[1]._scan_input(prep)
    _, info = bundle.kernels["map_step"](spec, stacks[1].params, stacks[1].map_state(), scan)
    assert tuple(sorted(info)) == INFO_KEYS
    odd = dataclasses.replace(scan, points=np.zeros((7, 3), np.float32), valid=np.ones(7, bool))
    with pytest.raises(ValueError, match=r"no export for 7 points"):  # no such bucket pair
        bundle.kernels["map_step"](spec, stacks[1].params, stacks[1].map_state(), odd)
