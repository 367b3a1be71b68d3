"""B-spline trajectory refinement on the ESDF (paper: "Search Trajectory Refinement").

After Zhou et al. 2019 (Fast-Planner, "Robust and efficient quadrotor trajectory generation"),
in 2-D for a ground robot.

Curve. A uniform cubic B-spline with ``n`` control points ``Q_0..Q_{n-1}`` (world xy, m) and
knot span ``dt_s``; it has ``n - 3`` segments and lasts ``T = (n - 3) · dt_s``. On segment
``i`` with ``u ∈ [0, 1]``::

    p(u)  = [(1-u)³, 3u³-6u²+4, -3u³+3u²+3u+1, u³] / 6        · [Q_i, Q_i+1, Q_i+2, Q_i+3]
    p'(u) = [-(1-u)², 3u²-4u, -3u²+2u+1, u²] / (2 dt)
    p''(u)= [1-u, 3u-2, 1-3u, u] / dt²
    jerk_i = (Q_i+3 - 3 Q_i+2 + 3 Q_i+1 - Q_i) / dt³            (constant on the segment)

Cost (Fast-Planner's terms; ``S`` samples per segment, sums over samples weighted by dt/S
approximate time integrals)::

    J = w_smooth   · Σ_i |jerk_i|² dt                                          smoothness
      + w_collision· Σ_s max(0, d_safe + margin - d(p_s))² dt/S                collision
      + w_feasible · Σ_s [ max(0, |v_s|² - v_max²)² + max(0, |a_s|² - a_max²)²
                         + max(0, ω_s² - ω_max²)² ] dt/S                      feasibility
      + w_endpoint · |p(T) - goal|²                                            endpoint

``d`` is the ESDF's signed, bilinear distance (``get_jax.mapping.esdf.esdf_distance``), ``d_safe``
the safety distance (1 m), ``margin`` (0.1 m) keeps feasible curves off its edge, and
``ω = (v × a) / (|v|² + v_eps²)`` is the yaw rate of a robot whose heading follows its
velocity (regularised near standstill, where a unicycle turns in place).
The first three control points are fixed: they encode the start position, velocity and zero
acceleration (``p(0) = Q_1``, ``v(0) = (Q_2 - Q_0) / (2 dt)``).

Optimiser. L-BFGS for a fixed ``spec.n_iterations`` inside one jit (a gradient-norm stop never
fires on these hinge costs; DESIGN §7): directions from ``optax.scale_by_lbfgs`` (the
preconditioner inside ``optax.lbfgs``), steps 1, 1/2, 1/4, ... (at most ``linesearch_steps``
evaluations) until Armijo decrease, else the step is dropped; a direction that is not a descent
direction (the costs are not convex) restarts the memory from steepest descent. Non-finite trial
points are rejected. ``optax.lbfgs`` with its zoom (strong Wolfe) line search is the same-run
reference in ``benchmarks/bench_trajectory_refine.py``, with scipy's L-BFGS-B as a check of the
final cost.

Time re-allocation. Scaling time by ``k`` (``dt -> k dt``) scales v by 1/k, a by 1/k² and ω by
1/k; ``k = max(1, v/v_max, sqrt(a/a_max), ω/ω_max)`` over dense samples (at most
``max_time_scale``) makes the whole curve feasible exactly. The start velocity is scaled too.

Validation (on ``spec.n_check`` samples per segment of the final curve) sets bits of ``status``:
``START_IN_OBSTACLE`` (d(p(0)) ≤ 0), ``COLLISION`` (min d < ``collision_distance_m``, the
robot radius), ``UNSAFE`` (min d < ``safety_distance_m``), ``DYNAMICS`` (a limit still exceeded
after re-allocation), ``NON_FINITE`` (NaN/Inf anywhere: the initial control points are
returned), ``OUTSIDE_WINDOW`` (a sample left the ESDF window). ``valid = (status == 0)``: an
infeasible trajectory is flagged, never returned as valid.

``refine_kernel`` is pure and jittable; ``refine`` is its jitted entry; ``TrajectoryRefiner`` is
the host shell that fits the initial control points to an A* path and returns Python values (it
runs ``refine``, or a replacement with its signature such as an export bundle's ``refine``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax

from get_jax.mapping.esdf import EsdfSpec, EsdfWindow, distance_strips, esdf_distance
from get_jax.pytree import pytree_dataclass, spec_dataclass

START_IN_OBSTACLE = 1
COLLISION = 2
UNSAFE = 4
DYNAMICS = 8
NON_FINITE = 16
OUTSIDE_WINDOW = 32
STATUS_NAMES = {
    START_IN_OBSTACLE: "start inside an obstacle",
    COLLISION: "collision (closer than the robot radius)",
    UNSAFE: "closer than the safety distance",
    DYNAMICS: "dynamic limits exceeded after time re-allocation",
    NON_FINITE: "non-finite values",
    OUTSIDE_WINDOW: "leaves the ESDF window",
}
N_FIXED = 3  # control points fixed by the start state


def status_text(status: int) -> list[str]:
    """Names of the bits set in ``status`` (empty when valid)."""
    return [name for bit, name in STATUS_NAMES.items() if status & bit]


@spec_dataclass
class TrajectorySpec:
    """Static sizes: control points, samples, iterations."""

    n_control: int = 30  # n, control points (n - 3 segments)
    n_samples: int = 4  # S, cost samples per segment
    n_check: int = 10  # validation samples per segment
    n_iterations: int = 40  # L-BFGS iterations (fixed; no early stop)
    memory_size: int = 10  # L-BFGS history
    linesearch_steps: int = 6  # most line-search evaluations per iteration

    def __post_init__(self) -> None:
        if self.n_control < N_FIXED + 2:
            raise ValueError(f"n_control must be >= {N_FIXED + 2}, got {self.n_control}")
        if min(self.n_samples, self.n_check, self.n_iterations, self.memory_size) < 1:
            raise ValueError(f"sample counts and iterations must be >= 1, got {self}")


@pytree_dataclass
class TrajectoryParams:
    """Weights and limits (sweepable without recompiling)."""

    w_smooth: Any = 1.0  # () weight of the jerk integral
    w_collision: Any = 200.0  # () weight of the safety-distance hinge
    w_feasible: Any = 50.0  # () weight of the v / a / yaw-rate hinges
    w_endpoint: Any = 20.0  # () weight of |p(T) - goal|², 1/m²
    safety_distance_m: Any = 1.0  # () d_safe, m
    # () the collision hinge acts below d_safe + margin, m: the squared hinge's gradient vanishes
    # at its knee, so without a margin feasible curves settled a few cm inside d_safe (UNSAFE)
    safety_margin_m: Any = 0.1
    collision_distance_m: Any = 0.4  # () robot radius: closer is a collision, m
    v_max_mps: Any = 1.0  # () speed limit, m/s
    a_max_mps2: Any = 1.0  # () acceleration limit, m/s²
    yaw_rate_max_radps: Any = 1.0  # () yaw-rate limit, rad/s
    v_eps_mps: Any = 0.1  # () speed regularising ω near standstill, m/s
    max_time_scale: Any = 4.0  # () largest time re-allocation factor k


@pytree_dataclass
class TrajectoryResult:
    """A refined, validated trajectory."""

    control_points: jax.Array  # (n, 2) float32, world xy, m
    dt_s: jax.Array  # () float32, knot span after time re-allocation, s
    time_scale: jax.Array  # () float32, re-allocation factor k applied to the input dt
    status: jax.Array  # () int32, bit flags (module docstring); 0 = valid
    valid: jax.Array  # () bool, status == 0
    cost_initial: jax.Array  # () float32, J at the initial control points
    cost_final: jax.Array  # () float32, J after optimisation (before re-allocation)
    min_distance_m: jax.Array  # () float32, smallest ESDF distance along the curve
    max_speed_mps: jax.Array  # () float32
    max_accel_mps2: jax.Array  # () float32
    max_yaw_rate_radps: jax.Array  # () float32 (where speed > v_eps)


# ----------------------------------------------------------------------------------------------
# B-spline basis


def _tap_weights(per_segment: int) -> np.ndarray:
    """(3, 4, S + 1) weights of Q_i..Q_i+3 for p, dp/du, d²p/du² at u = k / S, k = 0..S."""
    u = np.arange(per_segment + 1, dtype=np.float64) / per_segment
    p = np.stack([(1 - u) ** 3, 3 * u**3 - 6 * u**2 + 4, -3 * u**3 + 3 * u**2 + 3 * u + 1, u**3])
    d1 = np.stack([-((1 - u) ** 2), 3 * u**2 - 4 * u, -3 * u**2 + 2 * u + 1, u**2])
    d2 = np.stack([1 - u, 3 * u - 2, 1 - 3 * u, u])
    return np.stack([p / 6.0, d1 / 2.0, d2]).astype(np.float32)


def evaluate(control_points: jax.Array, dt_s: jax.Array, per_segment: int):
    """Sample the curve: ((M, 2) position m, (M, 2) velocity m/s, (M, 2) accel m/s²), M=(n-3)S+1.

    Samples are at ``t = (i + k/S) dt`` for segment i and k = 0..S-1, plus the end ``t = T``.
    Written as four broadcast taps (no matmul) so XLA fuses it into one loop on the CPU.
    """
    q = control_points
    n_seg = q.shape[0] - 3
    w = jnp.asarray(_tap_weights(per_segment))  # (3, 4, S + 1)
    taps = jnp.stack([q[k : k + n_seg] for k in range(4)])  # (4, n_seg, 2)
    out = sum(
        w[:, k, None, :, None] * taps[k][None, :, None, :] for k in range(4)
    )  # (3, n_seg, S + 1, 2)
    body = out[:, :, :per_segment].reshape(3, n_seg * per_segment, 2)
    samples = jnp.concatenate([body, out[:, -1:, per_segment]], 1)  # (3, M, 2)
    return samples[0], samples[1] / dt_s, samples[2] / dt_s**2


def _yaw_rate(v: jax.Array, a: jax.Array, v_eps: jax.Array) -> jax.Array:
    cross = v[:, 0] * a[:, 1] - v[:, 1] * a[:, 0]
    return cross / (jnp.sum(v * v, -1) + v_eps**2)


def _hinge2(x: jax.Array) -> jax.Array:
    return jnp.square(jnp.maximum(x, 0.0))


def trajectory_cost(
    spec: TrajectorySpec,
    params: TrajectoryParams,
    esdf_spec: EsdfSpec,
    window: EsdfWindow,
    control_points: jax.Array,
    dt_s: jax.Array,
    goal_xy_m: jax.Array,
    strips: tuple[jax.Array, ...] | None = None,
) -> jax.Array:
    """() float32: the cost J of the module docstring for (n, 2) control points.

    ``strips``: optional ``esdf.distance_strips(esdf_spec, window)``, cut once outside a loop
    of evaluations (same value)."""
    q = control_points
    jerk = (q[3:] - 3 * q[2:-1] + 3 * q[1:-2] - q[:-3]) / dt_s**3
    smooth = jnp.sum(jerk * jerk) * dt_s
    pos, vel, acc = evaluate(q, dt_s, spec.n_samples)
    w_sample = dt_s / spec.n_samples
    d = esdf_distance(esdf_spec, window, pos, strips)
    d_target = params.safety_distance_m + params.safety_margin_m
    collision = jnp.sum(_hinge2(d_target - d)) * w_sample
    v2 = jnp.sum(vel * vel, -1)
    a2 = jnp.sum(acc * acc, -1)
    om = _yaw_rate(vel, acc, params.v_eps_mps)
    feasible = (
        _hinge2(v2 - params.v_max_mps**2)
        + _hinge2(a2 - params.a_max_mps2**2)
        + _hinge2(om * om - params.yaw_rate_max_radps**2)
    )
    feasible = jnp.sum(feasible) * w_sample
    end = jnp.sum(jnp.square(pos[-1] - goal_xy_m))
    return (
        params.w_smooth * smooth
        + params.w_collision * collision
        + params.w_feasible * feasible
        + params.w_endpoint * end
    )


def _limits(spec, params, esdf_spec, window, q, dt):
    pos, vel, acc = evaluate(q, dt, spec.n_check)
    d = esdf_distance(esdf_spec, window, pos)
    speed = jnp.sqrt(jnp.sum(vel * vel, -1))
    accel = jnp.sqrt(jnp.sum(acc * acc, -1))
    cross = vel[:, 0] * acc[:, 1] - vel[:, 1] * acc[:, 0]
    moving = speed > params.v_eps_mps
    om = jnp.where(moving, jnp.abs(cross) / jnp.where(moving, speed * speed, 1.0), 0.0)
    res = esdf_spec.resolution_m
    size = jnp.array(esdf_spec.size_cells[:2], jnp.float32) * res
    rel = pos - window.origin_xy_m
    inside = jnp.all((rel >= 0) & (rel <= size), -1) & window.valid
    return d, jnp.max(speed), jnp.max(accel), jnp.max(om), jnp.all(inside), pos


def _optimise_backtracking(spec: TrajectorySpec, fun, x0: jax.Array):
    """L-BFGS directions (optax) + backtracking Armijo search. Returns (x, f(x), f(x0))."""
    value_and_grad = jax.value_and_grad(fun)
    lbfgs = optax.scale_by_lbfgs(memory_size=spec.memory_size)
    f0, g0 = value_and_grad(x0)

    def step(_, carry):
        x, f, g, state = carry
        g = jnp.where(jnp.isfinite(g), g, 0.0)
        p, new_state = lbfgs.update(g, state, x)
        p = -p
        slope = jnp.sum(g * p)
        descent = slope < 0.0
        # not a descent direction (the hinge costs are not convex): restart from steepest descent
        g_norm = jnp.sqrt(jnp.sum(g * g))
        p = jnp.where(descent, p, -g / jnp.maximum(g_norm, 1.0))
        slope = jnp.where(descent, slope, -jnp.sum(g * g) / jnp.maximum(g_norm, 1.0))
        new_state = jax.tree.map(lambda a, b: jnp.where(descent, a, b), new_state, lbfgs.init(x))

        def cond(c):
            i, alpha, fa, _ = c
            return (i < spec.linesearch_steps) & ~(fa <= f + 1e-4 * alpha * slope)

        def body(c):
            i, alpha, _, _ = c
            alpha = jnp.where(i == 0, 1.0, 0.5 * alpha)
            fa, ga = value_and_grad(x + alpha * p)
            return i + 1, alpha, jnp.where(jnp.isfinite(fa), fa, jnp.inf), ga

        init = (jnp.int32(0), jnp.float32(1.0), jnp.float32(jnp.inf), g)
        _, alpha, fa, ga = jax.lax.while_loop(cond, body, init)
        take = fa < f
        x = jnp.where(take, x + alpha * p, x)
        g = jnp.where(take, ga, g)
        f = jnp.where(take, fa, f)
        return x, f, g, new_state

    x, f, _, _ = jax.lax.fori_loop(0, spec.n_iterations, step, (x0, f0, g0, lbfgs.init(x0)))
    return x, f, f0


def refine_kernel(
    spec: TrajectorySpec,
    params: TrajectoryParams,
    esdf_spec: EsdfSpec,
    window: EsdfWindow,
    init_control_points: jax.Array,
    dt_s: jax.Array,
    goal_xy_m: jax.Array,
) -> TrajectoryResult:
    """Optimise, re-allocate time, validate (module docstring).

    Args:
      init_control_points: (n, 2) world xy, m (``initial_control_points`` fits them to a path;
        the first three encode the start state and stay fixed).
      dt_s: () knot span of the initial curve, s. goal_xy_m: (2,) endpoint target, m.
    """
    q0 = jnp.asarray(init_control_points, jnp.float32)
    if q0.shape != (spec.n_control, 2):
        raise ValueError(f"control points must have shape ({spec.n_control}, 2), got {q0.shape}")
    dt = jnp.asarray(dt_s, jnp.float32)
    goal = jnp.asarray(goal_xy_m, jnp.float32)
    fixed = q0[:N_FIXED]
    strips = distance_strips(esdf_spec, window)

    def fun(free: jax.Array) -> jax.Array:
        q = jnp.concatenate([fixed, free], 0)
        return trajectory_cost(spec, params, esdf_spec, window, q, dt, goal, strips)

    x0 = q0[N_FIXED:]
    inputs_finite = jnp.all(jnp.isfinite(q0)) & jnp.isfinite(dt) & jnp.all(jnp.isfinite(goal))
    x, cost, f0 = _optimise_backtracking(spec, fun, x0)
    cost0 = f0
    q = jnp.concatenate([fixed, x], 0)
    finite = inputs_finite & jnp.all(jnp.isfinite(q)) & jnp.isfinite(cost)
    q = jnp.where(finite, q, jnp.where(jnp.isfinite(q0), q0, 0.0))
    dt = jnp.where(inputs_finite & (dt > 0), dt, 1.0)

    # time re-allocation by k is exact: v / k, a / k², ω / k on the same geometry
    d, vmax, amax, ommax, inside, pos = _limits(spec, params, esdf_spec, window, q, dt)
    need = jnp.maximum(
        jnp.maximum(vmax / params.v_max_mps, jnp.sqrt(amax / params.a_max_mps2)),
        ommax / params.yaw_rate_max_radps,
    )
    k = jnp.clip(need * 1.0001, 1.0, params.max_time_scale)
    k = jnp.where(jnp.isfinite(k), k, 1.0)
    dt_new = dt * k
    vmax, amax, ommax = vmax / k, amax / (k * k), ommax / k
    d_start = esdf_distance(esdf_spec, window, q[1][None])[0]
    min_d = jnp.min(d)
    tol = 1e-4
    dyn_bad = (
        (vmax > params.v_max_mps * (1 + tol))
        | (amax > params.a_max_mps2 * (1 + tol))
        | (ommax > params.yaw_rate_max_radps * (1 + tol))
    )
    status = (
        jnp.where(d_start <= 0.0, START_IN_OBSTACLE, 0)
        | jnp.where(min_d < params.collision_distance_m, COLLISION, 0)
        | jnp.where(min_d < params.safety_distance_m, UNSAFE, 0)
        | jnp.where(dyn_bad, DYNAMICS, 0)
        | jnp.where(finite & jnp.all(jnp.isfinite(pos)), 0, NON_FINITE)
        | jnp.where(inside, 0, OUTSIDE_WINDOW)
    ).astype(jnp.int32)
    nan0 = lambda v: jnp.where(jnp.isfinite(v), v, 0.0).astype(jnp.float32)  # noqa: E731
    return TrajectoryResult(
        control_points=q,
        dt_s=dt_new,
        time_scale=k,
        status=status,
        valid=status == 0,
        cost_initial=nan0(cost0),
        cost_final=nan0(cost),
        min_distance_m=nan0(min_d),
        max_speed_mps=nan0(vmax),
        max_accel_mps2=nan0(amax),
        max_yaw_rate_radps=nan0(ommax),
    )


refine = jax.jit(refine_kernel, static_argnums=(0, 2))


# ----------------------------------------------------------------------------------------------
# Host side: fitting a path, sampling, shell


def initial_control_points(
    path_xy_m: np.ndarray,
    n_control: int,
    knot_spacing_m: float,
    v_nominal_mps: float,
    start_velocity_mps: np.ndarray | None = None,
) -> tuple[np.ndarray, float, np.ndarray]:
    """Fit ``n_control`` control points to a polyline (e.g. an A* path in world metres).

    The curve covers the first ``L = min(path length, (n - 3) · knot_spacing_m)`` metres of the
    path (a receding horizon), with control points spaced ``h = L / (n - 3)`` along it at
    ``dt = h / v_nominal``. The first three points give ``p(0) = path[0]``, zero acceleration,
    and ``v(0)`` = ``start_velocity_mps`` (default: v_nominal along the path), so the curve
    starts where the robot is. Returns ``(control_points (n, 2), dt_s, goal_xy_m (2,))`` where
    the goal is the path point at arc length L.
    """
    path = np.asarray(path_xy_m, np.float64)
    if path.ndim != 2 or path.shape[1] != 2 or path.shape[0] < 1 or not np.isfinite(path).all():
        raise ValueError(f"path_xy_m must be a finite (K >= 1, 2) array, got {path.shape}")
    if not (knot_spacing_m > 0 and v_nominal_mps > 0):
        raise ValueError("knot_spacing_m and v_nominal_mps must be > 0")
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 1e-9])
    path = path[keep]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    n_seg = n_control - 3
    length = min(float(s[-1]), n_seg * knot_spacing_m)
    if length <= 1e-9:  # degenerate: stand still for one knot span per segment
        q = np.repeat(path[:1], n_control, axis=0)
        return q, knot_spacing_m / v_nominal_mps, path[0].copy()
    h = length / n_seg
    dt = h / v_nominal_mps

    def at(arc: np.ndarray) -> np.ndarray:
        return np.stack([np.interp(arc, s, path[:, 0]), np.interp(arc, s, path[:, 1])], -1)

    arcs = h * (np.arange(n_control) - 1.0)  # Q_i at arc (i-1)h: p(knot j) = path(j h)
    q = at(np.clip(arcs, 0.0, s[-1]))
    end_dir = at(np.array([length]))[0] - at(np.array([max(length - h, 0.0)]))[0]
    end_dir /= max(np.linalg.norm(end_dir), 1e-12)
    beyond = arcs > length
    q[beyond] = at(np.array([length]))[0] + np.outer(arcs[beyond] - length, end_dir)
    if start_velocity_mps is None:
        first = q[2] - q[1]
        v0 = first / max(np.linalg.norm(first), 1e-12) * v_nominal_mps
    else:
        v0 = np.asarray(start_velocity_mps, np.float64)
        if v0.shape != (2,) or not np.isfinite(v0).all():
            raise ValueError(f"start_velocity_mps must be a finite (2,), got {v0!r}")
    q[1] = path[0]
    q[0] = path[0] - v0 * dt
    q[2] = path[0] + v0 * dt
    return q, dt, at(np.array([length]))[0]


def sample_positions(control_points: np.ndarray, dt_s: float, sample_dt_s: float) -> np.ndarray:
    """(K, 2) positions every ``sample_dt_s`` from t = 0 to T (for ``types.Command``)."""
    q = np.asarray(control_points, np.float64)
    n_seg = q.shape[0] - 3
    t = np.arange(0.0, n_seg * dt_s + 1e-9, sample_dt_s)
    i = np.minimum((t / dt_s).astype(int), n_seg - 1)
    u = t / dt_s - i
    w = np.stack([(1 - u) ** 3, 3 * u**3 - 6 * u**2 + 4, -3 * u**3 + 3 * u**2 + 3 * u + 1,
                  u**3], -1) / 6.0  # fmt: skip
    return np.einsum("kj,kjd->kd", w, q[i[:, None] + np.arange(4)])


@dataclasses.dataclass(frozen=True)
class RefinedTrajectory:
    """Python view of a ``TrajectoryResult``."""

    valid: bool
    status: int
    problems: list[str]  # names of the status bits set (empty when valid)
    control_points: np.ndarray  # (n, 2) float64, m
    dt_s: float
    duration_s: float
    time_scale: float
    min_distance_m: float
    max_speed_mps: float
    max_accel_mps2: float
    max_yaw_rate_radps: float
    cost_initial: float
    cost_final: float


class TrajectoryRefiner:
    """Shell: fit a path, refine on the ESDF window, return a ``RefinedTrajectory``.

    ``kernel`` replaces the jitted :data:`refine` (same signature, e.g. a bundle's exported
    ``refine``); None: the in-process one."""

    def __init__(
        self,
        spec: TrajectorySpec,
        params: TrajectoryParams,
        esdf_spec: EsdfSpec,
        knot_spacing_m: float = 0.3,
        v_nominal_mps: float = 0.8,
        kernel: Callable[..., TrajectoryResult] | None = None,
    ):
        if esdf_spec.ndim != 2:
            raise ValueError("trajectory refinement needs a 2-D ESDF window")
        self.spec, self.params, self.esdf_spec = spec, params, esdf_spec
        self.knot_spacing_m, self.v_nominal_mps = float(knot_spacing_m), float(v_nominal_mps)
        self._refine = refine if kernel is None else kernel

    @classmethod
    def from_config(
        cls, cfg: Any, esdf_spec: EsdfSpec, kernel: Callable[..., TrajectoryResult] | None = None
    ) -> TrajectoryRefiner:
        """From the ``trajectory`` node of ``configs/planner/*.yaml``."""
        spec = TrajectorySpec(**dict(cfg["spec"]))
        params = TrajectoryParams(**{k: float(v) for k, v in dict(cfg["params"]).items()})
        return cls(
            spec, params, esdf_spec, float(cfg["knot_spacing_m"]), float(cfg["v_nominal_mps"]),
            kernel,
        )  # fmt: skip

    def refine(
        self,
        path_xy_m: np.ndarray,
        window: EsdfWindow,
        start_velocity_mps: np.ndarray | None = None,
    ) -> RefinedTrajectory:
        q0, dt, goal = initial_control_points(
            path_xy_m, self.spec.n_control, self.knot_spacing_m, self.v_nominal_mps,
            start_velocity_mps,
        )  # fmt: skip
        r = jax.device_get(
            self._refine(self.spec, self.params, self.esdf_spec, window, q0.astype(np.float32),
                         np.float32(dt), goal.astype(np.float32))
        )  # fmt: skip
        status = int(r.status)
        return RefinedTrajectory(
            valid=bool(r.valid),
            status=status,
            problems=status_text(status),
            control_points=np.asarray(r.control_points, np.float64),
            dt_s=float(r.dt_s),
            duration_s=float(r.dt_s) * (self.spec.n_control - 3),
            time_scale=float(r.time_scale),
            min_distance_m=float(r.min_distance_m),
            max_speed_mps=float(r.max_speed_mps),
            max_accel_mps2=float(r.max_accel_mps2),
            max_yaw_rate_radps=float(r.max_yaw_rate_radps),
            cost_initial=float(r.cost_initial),
            cost_final=float(r.cost_final),
        )
