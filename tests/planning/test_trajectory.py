"""B-spline refinement: basis vs scipy, gradients vs finite differences, behaviour on scenes."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import interpolate, ndimage

from get_jax.mapping import esdf as E
from get_jax.planning import trajectory as T
from get_jax.planning.astar import astar, inflate_obstacles
from get_jax.testing import TraceCounter

RES = 0.1
SIZE = (120, 120)
ES = E.EsdfSpec(size_cells=SIZE, resolution_m=RES)
EP = E.EsdfParams()
ROOT = Path(__file__).resolve().parents[2]


def walled(obs=None) -> np.ndarray:
    o = np.zeros(SIZE, bool) if obs is None else obs
    o[:, :2] = o[:, -2:] = o[:2, :] = o[-2:, :] = True
    return o


def window(obs: np.ndarray) -> E.EsdfWindow:
    return E.build_esdf_from_mask_jit(ES, EP, jnp.asarray(obs), jnp.zeros(2), jnp.array([6.0, 6.0]))


def reference_distance(win: E.EsdfWindow, pts: np.ndarray) -> np.ndarray:
    """Independent bilinear lookup (scipy map_coordinates) of the window's distance raster."""
    u = (pts - np.asarray(win.origin_xy_m)) / RES - 0.5
    return ndimage.map_coordinates(np.asarray(win.distance_m), u.T, order=1, mode="nearest")


def dense(control_points: np.ndarray, dt: float, n: int = 40):
    """(position, velocity, acceleration, yaw rate) sampled with scipy's BSpline."""
    q = np.asarray(control_points, np.float64)
    k = 3
    knots = (np.arange(q.shape[0] + k + 1) - k) * dt
    spl = interpolate.BSpline(knots, q, k)
    t = np.linspace(0.0, (q.shape[0] - 3) * dt, n * (q.shape[0] - 3) + 1)
    p, v, a = spl(t), spl.derivative(1)(t), spl.derivative(2)(t)
    speed = np.linalg.norm(v, axis=1)
    om = np.abs(v[:, 0] * a[:, 1] - v[:, 1] * a[:, 0]) / np.maximum(speed, 1e-9) ** 2
    om[speed <= 0.1] = 0.0
    return p, speed, np.linalg.norm(a, axis=1), om


def refiner(**params) -> T.TrajectoryRefiner:
    spec = T.TrajectorySpec()
    return T.TrajectoryRefiner(spec, T.TrajectoryParams(**params), ES)


def test_basis_matches_scipy_bspline():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(12, 2))
    dt = 0.7
    pos, vel, acc = T.evaluate(jnp.asarray(q, jnp.float32), jnp.float32(dt), 5)
    knots = (np.arange(12 + 4) - 3) * dt
    spl = interpolate.BSpline(knots, q, 3)
    t = np.append(np.repeat(np.arange(9), 5) * dt + np.tile(np.arange(5) / 5, 9) * dt, 9 * dt)
    np.testing.assert_allclose(pos, spl(t), atol=1e-5)
    np.testing.assert_allclose(vel, spl.derivative(1)(t), atol=1e-4)
    np.testing.assert_allclose(acc, spl.derivative(2)(t), atol=1e-4)
    np.testing.assert_allclose(
        T.sample_positions(q, dt, 0.05), spl(np.arange(0, 9 * dt + 1e-9, 0.05)), atol=1e-9
    )


def test_cost_gradient_matches_finite_differences():
    # A linear distance field: its bilinear interpolation is exactly linear (no cell kinks), so
    # central differences are exact up to rounding; the curve violates every hinge somewhere.
    x, y = np.meshgrid(np.arange(SIZE[0]), np.arange(SIZE[1]), indexing="ij")
    field = (0.05 * x + 0.02 * y) * RES * 10 - 1.0
    win = E.EsdfWindow(
        distance_m=jnp.asarray(field, jnp.float32),
        origin_xy_m=jnp.zeros(2),
        origin_z_m=jnp.zeros(()),
        center_xy_m=jnp.zeros(2),
        valid=jnp.array(True),
        outside_distance_m=jnp.zeros(()),
    )
    rng = np.random.default_rng(1)
    spec = T.TrajectorySpec(n_control=10)
    params = T.TrajectoryParams(w_collision=5.0, w_feasible=3.0)
    q = np.cumsum(rng.uniform(0.2, 0.8, size=(10, 2)), axis=0) + 1.0
    q[4] += [0.5, -0.6]  # a kink: yaw-rate and acceleration violations
    with jax.enable_x64(True):
        f = jax.jit(
            lambda qq: T.trajectory_cost(spec, params, ES, win, qq, 0.4, jnp.array([6.0, 5.0]))
        )
        g = np.asarray(jax.grad(f)(jnp.asarray(q)))
        for _ in range(6):
            d = rng.normal(size=q.shape)
            eps = 1e-4
            fd = (float(f(jnp.asarray(q + eps * d))) - float(f(jnp.asarray(q - eps * d)))) / (
                2 * eps
            )
            assert np.sum(g * d) == pytest.approx(fd, rel=2e-3, abs=1e-3)
        fp = jax.jit(
            lambda prm, qq: T.trajectory_cost(spec, prm, ES, win, qq, 0.4, jnp.array([6.0, 5.0]))
        )
        names = ("w_smooth", "w_collision", "w_feasible", "w_endpoint")
        terms = {
            n: float(fp(dataclasses.replace(params, **{k: float(k == n) for k in names}), q))
            for n in names
        }
    assert all(v > 0 for v in terms.values()), terms  # every term is exercised


def test_straight_free_path_stays_straight():
    win = window(walled())
    r = refiner().refine(np.array([[2.0, 6.0], [10.0, 6.0]]), win)
    assert r.valid and r.problems == [] and r.time_scale == 1.0
    np.testing.assert_allclose(r.control_points[:, 1], 6.0, atol=1e-4)
    assert np.all(np.diff(r.control_points[:, 0]) > 0)
    assert r.cost_final <= r.cost_initial + 1e-6
    p, speed, acc, om = dense(r.control_points, r.dt_s)
    np.testing.assert_allclose(p[:, 1], 6.0, atol=1e-4)
    assert speed.max() <= 1.0 + 1e-4 and om.max() < 1e-3


def test_sharp_corner_smoothed_within_yaw_rate():
    win = window(walled())
    path = np.array([[2.0, 2.5], [6.0, 2.5], [6.0, 9.0]])  # a 90 degree A*-like corner
    q0, dt0, _ = T.initial_control_points(path, 30, 0.3, 0.8)
    assert dense(q0, dt0)[3].max() > 1.5  # the raw corner is far beyond the yaw-rate limit
    r = refiner().refine(path, win)
    assert r.valid, r.problems
    p, speed, acc, om = dense(r.control_points, r.dt_s)
    assert om.max() <= 1.0 + 1e-3 and speed.max() <= 1.0 + 1e-3 and acc.max() <= 1.0 + 1e-3
    assert r.max_yaw_rate_radps == pytest.approx(om.max(), abs=0.05)
    assert reference_distance(win, p).min() >= 1.0 - 1e-3
    np.testing.assert_allclose(p[0], path[0], atol=1e-5)  # starts at the robot


def test_path_past_obstacle_keeps_safety_distance_or_is_flagged():
    obs = walled()
    obs[50:70, 0:70] = True  # a wall from the bottom; the way round is above y = 7 m
    win = window(obs)
    res = []
    for inflate_cells in (0.0, 10.0):  # A* hugging the wall, then A* on a 1 m inflated map
        a = astar(inflate_obstacles(obs, inflate_cells), np.array([20, 20]), np.array([100, 20]))
        assert a.found
        r = refiner().refine((a.path_cells + 0.5) * RES, win)
        p = dense(r.control_points, r.dt_s)[0]
        d_min = reference_distance(win, p).min()
        if r.valid:
            assert d_min >= 1.0 - 2e-3
        else:
            assert (r.status & T.UNSAFE) and d_min < 1.0 + 2e-3
        assert r.min_distance_m == pytest.approx(d_min, abs=0.02)
        res.append(r)
    assert res[1].valid, res[1].problems  # with room, the refined trajectory is safe
    assert res[1].min_distance_m >= 1.0


@pytest.mark.parametrize("seed", range(5))
def test_valid_means_safe_and_feasible_on_random_maps(seed):
    """A valid trajectory passes an independent check; with 1 m of room it is valid."""
    rng = np.random.default_rng(seed)
    obs = walled()
    for _ in range(12):
        x, y = rng.integers(10, 110, size=2)
        w, h = rng.integers(3, 15, size=2)
        obs[x : x + w, y : y + h] = True
    obs[10:26, 10:26] = False
    obs[90:110, 90:110] = False
    win = window(obs)
    start, goal = np.array([18, 18]), np.array([100, 100])
    roomy = astar(inflate_obstacles(obs, 10.0), start, goal)  # 1 m of clearance exists
    a = roomy if roomy.found else astar(inflate_obstacles(obs, 4.0), start, goal)
    if not a.found:
        pytest.skip("random map without a path")
    r = refiner().refine((a.path_cells + 0.5) * RES, win)
    p, speed, acc, om = dense(r.control_points, r.dt_s)
    d = reference_distance(win, p)
    ok = d.min() >= 1.0 - 2e-3 and max(speed.max(), acc.max(), om.max()) <= 1.0 + 2e-3
    if roomy.found:
        assert r.valid, r.problems
    if r.valid:
        assert ok, (d.min(), speed.max(), acc.max(), om.max())
    else:
        assert r.status & T.UNSAFE and d.min() < 1.0 + 2e-3
        assert np.all(np.isfinite(r.control_points))


def test_start_inside_obstacle_is_flagged_without_nan():
    obs = walled()
    obs[15:30, 55:65] = True
    win = window(obs)
    r = refiner().refine(np.array([[2.0, 6.0], [9.0, 6.0]]), win)
    assert not r.valid and r.status & T.START_IN_OBSTACLE and r.status & T.COLLISION
    vals = [r.control_points, r.dt_s, r.min_distance_m, r.cost_final, r.max_yaw_rate_radps]
    assert all(np.all(np.isfinite(v)) for v in vals)


def test_time_reallocation_and_limits():
    win = window(walled())
    fast = T.TrajectoryRefiner(
        T.TrajectorySpec(), T.TrajectoryParams(w_feasible=0.0), ES, v_nominal_mps=2.0
    )
    r = fast.refine(np.array([[2.0, 6.0], [10.0, 6.0]]), win)
    assert r.valid and r.time_scale == pytest.approx(2.0, rel=1e-3)
    assert dense(r.control_points, r.dt_s)[1].max() <= 1.0 + 1e-4
    capped = T.TrajectoryRefiner(
        T.TrajectorySpec(),
        T.TrajectoryParams(w_feasible=0.0, max_time_scale=1.5),
        ES,
        v_nominal_mps=2.0,
    )
    r = capped.refine(np.array([[2.0, 6.0], [10.0, 6.0]]), win)
    assert not r.valid and r.status & T.DYNAMICS and r.time_scale == pytest.approx(1.5)


def test_non_finite_and_outside_window_are_flagged():
    win = window(walled())
    spec, params = T.TrajectorySpec(), T.TrajectoryParams()
    q0, dt, goal = T.initial_control_points(np.array([[2.0, 6.0], [9.0, 6.0]]), 30, 0.3, 0.8)
    q0[7] = np.nan
    r = T.refine(spec, params, ES, win, q0.astype(np.float32), np.float32(dt), goal)
    assert not bool(r.valid) and int(r.status) & T.NON_FINITE
    assert np.all(np.isfinite(np.asarray(r.control_points)))
    r = refiner().refine(np.array([[9.0, 6.0], [20.0, 6.0]]), window(np.zeros(SIZE, bool)))
    assert not r.valid and r.status & T.OUTSIDE_WINDOW
    with pytest.raises(ValueError, match="path_xy_m"):
        refiner().refine(np.array([[np.nan, 0.0]]), win)


def test_no_recompile_across_params():
    win = window(walled())
    counter = TraceCounter(T.refine_kernel)
    f = jax.jit(counter, static_argnums=(0, 2))
    q0, dt, goal = T.initial_control_points(np.array([[2.0, 6.0], [9.0, 6.0]]), 30, 0.3, 0.8)
    for d_safe in (0.5, 1.0):
        out = f(
            T.TrajectorySpec(),
            T.TrajectoryParams(safety_distance_m=d_safe),
            ES,
            win,
            q0.astype(np.float32),
            np.float32(dt),
            goal.astype(np.float32),
        )
        jax.block_until_ready(out)
    assert counter.count == 1


def test_config_composes():
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(str(ROOT / "configs"), version_base=None):
        node = compose(config_name=None, overrides=["+planner=default"]).planner
    r = T.TrajectoryRefiner.from_config(node.trajectory, ES)
    assert r.spec.n_control == 30 and r.params.safety_distance_m == 1.0
    with pytest.raises(TypeError, match="linesearch"):  # one line search, not an option
        T.TrajectorySpec(linesearch="zoom")
    assert r.params.v_max_mps == r.params.a_max_mps2 == r.params.yaw_rate_max_radps == 1.0
