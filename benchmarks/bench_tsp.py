"""Open asymmetric TSP: Held–Karp at n = 12 and the local search at n = 30, against OR-Tools.

- n = 12 exact: our Held–Karp vs OR-Tools' default search (reference time, same instance).
  Bar: median ≤ 2 ms.
- n = 30 heuristic, 10 random asymmetric instances (even: uniform costs in [1, 100]; odd:
  Eq. tsp1 costs ``d·(1 − β π_j)`` over random points with Dirichlet weights, β = 0.9): our local
  search with the default ``TSPConfig`` vs OR-Tools guided local search given 200 ms. Bar: median
  ≤ 10 ms and a cost no worse than OR-Tools' on at least 9 of 10 instances.

``python -m benchmarks.bench_tsp``
"""

from __future__ import annotations

import statistics
import time

import numpy as np
from ortools.constraint_solver import pywrapcp, routing_enums_pb2

from benchmarks.common import median, setup, time_ms, write_result
from get_jax.planning import tsp as T


def ortools_open_tour(c: np.ndarray, time_limit_ms: int | None, scale: float = 1e4) -> np.ndarray:
    """OR-Tools open tour from node 0 (ends at a zero-cost dummy node). GLS when time-limited."""
    n1 = c.shape[0]
    mgr = pywrapcp.RoutingIndexManager(n1 + 1, 1, [0], [n1])
    routing = pywrapcp.RoutingModel(mgr)
    ci = np.zeros((n1 + 1, n1 + 1), np.int64)
    ci[:n1, :n1] = np.round(c * scale).astype(np.int64)
    routing.SetArcCostEvaluatorOfAllVehicles(routing.RegisterTransitMatrix(ci.tolist()))
    p = pywrapcp.DefaultRoutingSearchParameters()
    p.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    if time_limit_ms is not None:
        p.local_search_metaheuristic = (
            routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
        )
        p.time_limit.FromMilliseconds(time_limit_ms)
    sol = routing.SolveWithParameters(p)
    idx, order = routing.Start(0), []
    while not routing.IsEnd(idx):
        order.append(mgr.IndexToNode(idx))
        idx = sol.Value(routing.NextVar(idx))
    return np.array(order)


def instance(rng: np.random.Generator, n: int, kind: str) -> np.ndarray:
    if kind == "uniform":
        return rng.uniform(1.0, 100.0, (n + 1, n + 1))
    xy = rng.uniform(0.0, 100.0, (n + 1, 2))
    d = np.linalg.norm(xy[:, None] - xy[None], axis=-1)
    return T.experienced_costs(d, rng.dirichlet(np.ones(n)), beta=0.9)


def main() -> None:
    setup()
    rng = np.random.default_rng(2026)
    cfg = T.TSPConfig()

    c12 = instance(rng, 12, "uniform")
    hk_ms = time_ms(lambda: T.solve_open_tour(c12, cfg), runs=21, warmup=3, block=False)
    hk = T.solve_open_tour(c12, cfg)
    ort_ms = time_ms(lambda: ortools_open_tour(c12, None), runs=21, warmup=2, block=False)
    ort12 = T.tour_cost(c12, ortools_open_tour(c12, None))

    per_instance = []
    for k in range(10):
        c = instance(rng, 30, "uniform" if k % 2 == 0 else "tsp1")
        times = time_ms(lambda c=c: T.solve_open_tour(c, cfg), runs=5, warmup=1, block=False)
        ours = T.solve_open_tour(c, cfg).cost
        t0 = time.perf_counter()
        ref = T.tour_cost(c, ortools_open_tour(c, 200))
        ref_wall = (time.perf_counter() - t0) * 1e3
        per_instance.append(
            {
                "kind": "uniform" if k % 2 == 0 else "tsp1",
                "ours_median_ms": median(times),
                "ours_cost": ours,
                "ortools_gls_200ms_cost": ref,
                "ortools_wall_ms": ref_wall,
                "gap_vs_ortools": ours / ref - 1.0,
                "no_worse": ours <= ref * (1 + 1e-9),
            }
        )
    n30_median = statistics.median(r["ours_median_ms"] for r in per_instance)
    no_worse = sum(r["no_worse"] for r in per_instance)
    passed = median(hk_ms) <= 2.0 and n30_median <= 10.0 and no_worse >= 9
    write_result(
        "tsp",
        hk_ms,
        "OR-Tools default search, n=12 (same instance)",
        ort_ms,
        bar="n=12 exact <= 2 ms median; n=30 <= 10 ms median, no worse than OR-Tools GLS 200 ms "
        "on >= 9/10",
        passed=passed,
        n12_ours_cost=hk.cost,
        n12_ortools_default_cost=ort12,
        n30_median_ms=n30_median,
        n30_no_worse_count=no_worse,
        n30_max_gap=max(r["gap_vs_ortools"] for r in per_instance),
        n30_instances=per_instance,
        config=vars(cfg),
    )
    print(
        f"[bench] tsp n=30: median {n30_median:.2f} ms, no worse than OR-Tools GLS 200 ms on "
        f"{no_worse}/10, gaps {[round(r['gap_vs_ortools'], 4) for r in per_instance]}"
    )


if __name__ == "__main__":
    main()
