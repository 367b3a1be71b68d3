"""B-spline trajectory refinement: 30 control points on a 400×400 ESDF, warm jit.

Scenes: 5 random 40 m × 40 m windows (0.1 m) with blocky obstacles; the initial path is an A*
path on the map inflated by 0.4 m from the window centre to a local target ~8 m away (the
horizon is 27 × 0.3 m). Ours: ``get_jax.planning.trajectory.refine`` (40 L-BFGS iterations
with the backtracking line search, time re-allocation and validation, in one jit). Same-run
reference: ``optax.lbfgs`` with its zoom (strong Wolfe) line search, 40 iterations on the same
cost in one jit (the optimisation only: no time re-allocation or validation). Also reported:
the final cost of scipy's L-BFGS-B (40 iterations) on the same cost, as a check of optimisation
quality, and both medians again in a child process pinned to one core
(``details.pinned_one_core``). Bar: ≤ 2 ms median with the default threads (the paper reports
8.64 ms per refinement on a Jetson Orin NX), and every case valid or one where no valid
trajectory exists, with the reason in ``cases[i].no_valid_trajectory``.

Why a case can have no valid trajectory: ``valid`` includes keeping the safety distance (1 m),
and the scenes do not guarantee room for it (the goal area is cleared for only 0.6 m, the A*
path is planned with the robot radius, 0.4 m). Each case reports the ESDF clearance of the
start and of the local goal, and the best clearance of any route between them through the
grid (the largest c with both in one 8-connected component of cells with distance >= c), once
within 2 m of the A* path (its passage: the refinement is local and keeps to it) and once over
the whole window. A goal or start inside the safety distance, or a passage whose clearance is
below it, admits no valid trajectory for this path.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax
from scipy import ndimage, optimize

from benchmarks.common import median, setup, time_ms, write_result
from get_jax.mapping import esdf as E
from get_jax.planning import trajectory as T
from get_jax.planning.astar import astar, inflate_obstacles

RES = 0.1
SIZE = (400, 400)
PAPER_MS = 8.64
PASSAGE_M = 2.0  # cells within this distance of the A* path make up its passage


def best_clearance(distance: np.ndarray, a: np.ndarray, b: np.ndarray, allowed=None) -> float:
    """Largest c such that cells a and b lie in one 8-connected component of the cells with
    ``distance >= c`` (and ``allowed``): the clearance of the best grid route between them."""
    d = np.where(allowed, distance, -np.inf) if allowed is not None else distance
    eight = np.ones((3, 3), bool)

    def joined(c: float) -> bool:
        lab, _ = ndimage.label(d >= c, structure=eight)
        return bool(lab[tuple(a)]) and lab[tuple(a)] == lab[tuple(b)]

    hi = float(min(d[tuple(a)], d[tuple(b)]))
    if not np.isfinite(hi) or joined(hi):
        return hi
    lo = float(np.min(distance)) - 1.0  # every allowed cell qualifies
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if joined(mid) else (lo, mid)
    return lo


def why_no_valid(params, status: int, d_start: float, start_slope: float, d_goal: float,
                 passage: float, anywhere: float) -> str | None:  # fmt: skip
    """The reason no valid trajectory exists for this case, or None if one may exist.

    ``start_slope``: d(ESDF)/ds along the fixed start velocity (m/m)."""
    if status & ~T.UNSAFE:  # only a missed safety distance can be explained by the map
        return None
    d_safe = float(params.safety_distance_m)
    inside = f"m from an obstacle, inside the {d_safe} m safety distance"
    if d_goal < d_safe:
        return f"the local goal lies {d_goal:.2f} {inside}"
    if d_start < d_safe:
        return f"the start lies {d_start:.2f} {inside}"
    if d_start - d_safe < 1e-5 and start_slope < 0:
        return (
            f"the start lies at the safety distance ({d_start:.3f} m) and its fixed start "
            f"velocity heads closer (clearance slope {start_slope:.2f} m/m): p(t) enters it at once"
        )
    if passage < d_safe:
        why = (
            f"the A* path's passage has at most {passage:.2f} m clearance (< {d_safe} m safety "
            f"distance) between start and local goal"
        )
        if anywhere >= d_safe:
            why += (
                f"; a route with {anywhere:.2f} m exists elsewhere, which the refinement "
                "(local, around its initial path) does not take"
            )
        return why
    return None


def scene(seed: int):
    rng = np.random.default_rng(seed)
    obs = np.zeros(SIZE, bool)
    while obs.mean() < 0.12:
        x, y = rng.integers(0, SIZE[0], size=2)
        w, h = rng.integers(5, 40, size=2)
        obs[x : x + w, y : y + h] = True
    c = SIZE[0] // 2
    obs[c - 10 : c + 10, c - 10 : c + 10] = False
    ang = rng.uniform(-np.pi, np.pi)
    goal = np.array([c + 80 * np.cos(ang), c + 80 * np.sin(ang)]).astype(int)
    obs[goal[0] - 6 : goal[0] + 6, goal[1] - 6 : goal[1] + 6] = False
    return obs, np.array([c, c]), goal


def measure() -> tuple[list[float], list[float], list[dict]]:
    """(ours ms, reference ms, per-scene details) over the 5 scenes."""
    es = E.EsdfSpec(size_cells=SIZE, resolution_m=RES)
    spec, params = T.TrajectorySpec(), T.TrajectoryParams()
    refiner = T.TrajectoryRefiner(spec, params, es)
    ours, ref, cases = [], [], []
    seed = 0
    while len(cases) < 5:
        obs, s, g = scene(seed)
        seed += 1
        a = astar(inflate_obstacles(obs, 4.0), s, g)
        if not a.found:
            continue
        win = E.build_esdf_from_mask_jit(
            es, E.EsdfParams(), jnp.asarray(obs), jnp.zeros(2), jnp.asarray(s * RES, jnp.float32)
        )
        path = (a.path_cells + 0.5) * RES
        q0, dt, goal = T.initial_control_points(path, spec.n_control, 0.3, 0.8)
        args = (spec, params, es, win, jnp.asarray(q0, jnp.float32), jnp.float32(dt),
                jnp.asarray(goal, jnp.float32))  # fmt: skip
        t_ours = time_ms(lambda args=args: T.refine(*args), runs=15, warmup=2)
        r = jax.device_get(T.refine(*args))
        t_shell = time_ms(lambda path=path, win=win: refiner.refine(path, win), runs=7, block=False)

        fixed = jnp.asarray(q0[: T.N_FIXED], jnp.float32)
        x0 = jnp.asarray(q0[T.N_FIXED :], jnp.float32)

        def cost(x, win=win, fixed=fixed, dt=dt, goal=goal):
            q = jnp.concatenate([fixed, x.reshape(-1, 2)], 0)
            return T.trajectory_cost(spec, params, es, win, q, dt, goal)

        zoom = optax_zoom(spec, cost)
        t_ref = time_ms(lambda zoom=zoom, x0=x0: zoom(x0), runs=15, warmup=2)
        zoom_cost = float(zoom(x0)[1])

        vg = jax.jit(jax.value_and_grad(lambda x, cost=cost: cost(x)))

        def fun64(x, vg=vg):
            return tuple(np.asarray(v, np.float64) for v in vg(jnp.asarray(x, jnp.float32)))

        sr = optimize.minimize(
            fun64,
            np.asarray(x0, np.float64).reshape(-1), jac=True, method="L-BFGS-B",
            options=dict(maxiter=spec.n_iterations),
        )  # fmt: skip
        ours += t_ours
        ref += t_ref
        grid = np.asarray(win.distance_m)
        origin = np.asarray(win.origin_xy_m, np.float64)
        cell = lambda xy, origin=origin: np.floor((np.asarray(xy) - origin) / RES).astype(int)  # noqa: E731
        c_start, c_goal = cell(path[0]), cell(goal)
        d_start, d_goal = float(grid[tuple(c_start)]), float(grid[tuple(c_goal)])
        on_path = np.zeros(SIZE, bool)
        on_path[tuple(a.path_cells.T)] = True
        passage_cells = ndimage.distance_transform_edt(~on_path) * RES <= PASSAGE_M
        passage = best_clearance(grid, c_start, c_goal, passage_cells)
        anywhere = best_clearance(grid, c_start, c_goal)
        v0 = (q0[2] - q0[0]) / (2 * dt)  # the fixed start velocity p'(0)
        start = jnp.asarray(path[:1], jnp.float32)
        grad = np.asarray(E.esdf_distance_and_gradient(es, win, start)[1][0])
        slope = float(grad @ v0 / max(np.linalg.norm(v0), 1e-12))
        why = None
        if not bool(r.valid):
            why = why_no_valid(params, int(r.status), d_start, slope, d_goal, passage, anywhere)
        cases.append(
            dict(seed=seed - 1, ours_ms=median(t_ours), shell_ms=median(t_shell),
                 ref_ms=median(t_ref), valid=bool(r.valid),
                 collision_free=not bool(int(r.status) & (T.COLLISION | T.START_IN_OBSTACLE)),
                 problems=T.status_text(int(r.status)),
                 no_valid_trajectory=why,
                 explained=bool(r.valid) or why is not None,
                 start_clearance_m=d_start, start_clearance_slope=slope, goal_clearance_m=d_goal,
                 passage_clearance_m=passage, best_clearance_m=anywhere,
                 cost_initial=float(r.cost_initial), cost_final=float(r.cost_final),
                 optax_zoom_cost_final=zoom_cost, scipy_lbfgsb_cost_final=float(sr.fun),
                 min_distance_m=float(r.min_distance_m), time_scale=float(r.time_scale))
        )  # fmt: skip
    return ours, ref, cases


def optax_zoom(spec: T.TrajectorySpec, cost):
    """The reference optimiser: jitted ``x0 -> (x, cost(x))`` by ``optax.lbfgs`` with its zoom
    line search (same memory, iterations and line-search cap as ours); non-finite steps are
    rejected as ours are."""
    opt = optax.lbfgs(
        memory_size=spec.memory_size,
        linesearch=optax.scale_by_zoom_linesearch(max_linesearch_steps=spec.linesearch_steps),
    )
    value_and_grad = optax.value_and_grad_from_state(cost)

    def step(_, carry):
        x, state = carry
        value, grad = value_and_grad(x, state=state)
        grad = jnp.where(jnp.isfinite(grad), grad, 0.0)
        updates, new_state = opt.update(grad, state, x, value=value, grad=grad, value_fn=cost)
        new_x = optax.apply_updates(x, updates)
        ok = jnp.all(jnp.isfinite(new_x))
        state = jax.tree.map(lambda a, b: jnp.where(ok, a, b), new_state, state)
        return jnp.where(ok, new_x, x), state

    @jax.jit
    def run(x0):
        x, _ = jax.lax.fori_loop(0, spec.n_iterations, step, (x0, opt.init(x0)))
        return x, cost(x)

    return run


def pinned_medians() -> dict:
    """Ours / reference medians in a child process pinned to one core (DESIGN §7: small-op
    loops can run faster on one core than on the default thread pool; measure both)."""
    out = subprocess.run(
        [sys.executable, "-m", "benchmarks.bench_trajectory_refine", "--pinned-child"],
        capture_output=True, text=True, check=True, cwd=Path(__file__).resolve().parents[1],
    )  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    if "--pinned-child" in sys.argv:  # before JAX starts its threads: they inherit the mask
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    setup()
    if "--pinned-child" in sys.argv:
        ours, ref, _ = measure()
        print(json.dumps(dict(ours_median_ms=median(ours), reference_median_ms=median(ref))))
        return
    ours, ref, cases = measure()
    pinned = pinned_medians()
    ours_med = median(ours)
    explained = all(c["explained"] for c in cases)
    write_result(
        "trajectory_refine",
        ours,
        "optax.lbfgs with its zoom line search on the same cost (optimisation only)",
        ref,
        bar="<= 2 ms median (paper: 8.64 ms on a Jetson Orin NX); every case valid or "
        "shown to have no valid trajectory",
        passed=bool(ours_med <= 2.0 and explained),
        n_valid=sum(c["valid"] for c in cases),
        n_without_valid_trajectory=sum(c["no_valid_trajectory"] is not None for c in cases),
        all_cases_valid_or_explained=explained,
        paper_ms=PAPER_MS,
        ratio_to_paper=ours_med / PAPER_MS,
        n_control=T.TrajectorySpec().n_control,
        n_iterations=T.TrajectorySpec().n_iterations,
        esdf_cells=list(SIZE),
        cases=cases,
        pinned_one_core=pinned,
    )


if __name__ == "__main__":
    main()
