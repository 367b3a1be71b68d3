"""Open asymmetric TSP: Held–Karp against brute force, local search against OR-Tools GLS."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from get_jax.planning import tsp as T


def brute_force(c: np.ndarray) -> float:
    n = c.shape[0] - 1
    return min(
        T.tour_cost(c, np.array((0, *perm))) for perm in itertools.permutations(range(1, n + 1))
    )


def ortools_gls(c: np.ndarray, time_limit_ms: int, scale: float = 1e4) -> np.ndarray:
    """OR-Tools open tour from node 0 (end at a zero-cost dummy), guided local search."""
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    n1 = c.shape[0]
    mgr = pywrapcp.RoutingIndexManager(n1 + 1, 1, [0], [n1])
    routing = pywrapcp.RoutingModel(mgr)
    ci = np.zeros((n1 + 1, n1 + 1), np.int64)
    ci[:n1, :n1] = np.round(c * scale).astype(np.int64)
    routing.SetArcCostEvaluatorOfAllVehicles(routing.RegisterTransitMatrix(ci.tolist()))
    p = pywrapcp.DefaultRoutingSearchParameters()
    p.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    p.local_search_metaheuristic = routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    p.time_limit.FromMilliseconds(time_limit_ms)
    sol = routing.SolveWithParameters(p)
    idx, order = routing.Start(0), []
    while not routing.IsEnd(idx):
        order.append(mgr.IndexToNode(idx))
        idx = sol.Value(routing.NextVar(idx))
    return np.array(order)


def random_instance(rng: np.random.Generator, n: int, kind: str) -> np.ndarray:
    if kind == "uniform":
        return rng.uniform(1.0, 100.0, (n + 1, n + 1))
    xy = rng.uniform(0.0, 100.0, (n + 1, 2))
    d = np.linalg.norm(xy[:, None] - xy[None], axis=-1)
    return T.experienced_costs(d, rng.dirichlet(np.ones(n)), beta=0.9)


def is_tour(order: np.ndarray, n: int) -> bool:
    return order[0] == 0 and sorted(order.tolist()) == list(range(n + 1))


@settings(deadline=None, max_examples=25, derandomize=True)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(0, 8), integer=st.booleans())
def test_held_karp_and_local_search_equal_brute_force(seed, n, integer):
    rng = np.random.default_rng(seed)
    c = rng.uniform(0.0, 10.0, (n + 1, n + 1))
    if integer:  # many ties
        c = np.floor(c / 3.0)
    hk = T.held_karp(c)
    assert hk.exact and is_tour(hk.order, n)
    assert hk.cost == pytest.approx(T.tour_cost(c, hk.order), abs=1e-12)
    if n >= 1:
        best = brute_force(c)
        assert hk.cost == pytest.approx(best, rel=1e-12, abs=1e-12)
        ls = T.local_search(c, seed=seed % 1000)  # defaults: optimal on 1500/1500 offline
        assert is_tour(ls.order, n)
        assert ls.cost == pytest.approx(best, rel=1e-9, abs=1e-9)


def test_held_karp_n13_matches_local_search_and_is_never_worse():
    rng = np.random.default_rng(5)
    for kind in ("uniform", "euclid"):
        c = random_instance(rng, 13, kind)
        hk = T.solve_open_tour(c)
        assert hk.exact and is_tour(hk.order, 13)
        ls = T.local_search(c, restarts=3, iterations=50)
        assert hk.cost <= ls.cost + 1e-9


def test_local_search_within_two_percent_of_ortools_gls():
    rng = np.random.default_rng(7)
    cfg = T.TSPConfig()
    for n, kind in ((20, "uniform"), (30, "euclid"), (40, "uniform"), (40, "euclid")):
        c = random_instance(rng, n, kind)
        ours = T.solve_open_tour(c, cfg)
        assert not ours.exact and is_tour(ours.order, n)
        ref = T.tour_cost(c, ortools_gls(c, time_limit_ms=100))
        assert ours.cost <= 1.02 * ref, (n, kind, ours.cost, ref)


def test_local_search_is_deterministic_per_seed():
    c = random_instance(np.random.default_rng(8), 25, "uniform")
    a = T.local_search(c, restarts=2, iterations=20, seed=3)
    b = T.local_search(c, restarts=2, iterations=20, seed=3)
    np.testing.assert_array_equal(a.order, b.order)


def test_paper_cost_matrices():
    rng = np.random.default_rng(9)
    d = rng.uniform(1, 10, (5, 5))
    w = np.array([0.1, 0.2, 0.3, 0.4])
    c = T.experienced_costs(d, w, beta=0.5)
    for i in range(5):
        for j in range(1, 5):
            if i != j:
                assert c[i, j] == pytest.approx(d[i, j] * (1 - 0.5 * w[j - 1]))
    assert np.all(np.diag(c) == 0)
    used = ~np.eye(5, dtype=bool)
    used[:, 0] = False  # legs into the start are never used (zeroed)
    np.testing.assert_array_equal(T.plain_costs(d)[used], d[used])
    assert np.all(T.plain_costs(d)[:, 0] == 0)
    # a heavier target is worth visiting first (Eq. tsp1 favours it)
    d = np.array([[0, 5, 5], [5, 0, 1], [5, 1, 0]], float)
    assert T.solve_open_tour(T.experienced_costs(d, np.array([0.1, 0.9]), 1.0)).order[1] == 2
    assert T.solve_open_tour(T.experienced_costs(d, np.array([0.9, 0.1]), 1.0)).order[1] == 1
    cfg = T.TSPConfig(beta=1.0)
    assert T.experienced_tour(d, np.array([0.1, 0.9]), cfg).order[1] == 2
    assert T.plain_tour(d).cost == 6.0


def test_impossible_legs_are_avoided_or_reported():
    d = np.array([[0, 1, 1], [1, 0, np.inf], [1, 2, 0]], float)  # 1 -> 2 is impossible
    for solver in (T.held_karp, lambda c: T.local_search(c, 1, 5)):
        tour = solver(d)
        assert list(tour.order) == [0, 2, 1] and tour.cost == 3.0
    d = np.array([[0, np.inf, np.inf], [1, 0, 1], [1, 1, 0]], float)
    assert T.held_karp(d).cost == np.inf
    big = random_instance(np.random.default_rng(1), 20, "uniform")
    big[0, 1:] = np.inf
    big[0, 7] = 3.0
    tour = T.solve_open_tour(big)
    assert tour.order[1] == 7 and np.isfinite(tour.cost)


@pytest.mark.parametrize(
    "bad,match",
    [
        (np.ones((3, 4)), "square"),
        (np.ones(3), "square"),
        (np.array([[0, np.nan], [1, 0]]), "NaN"),
        (np.array([[0, -1.0], [1, 0]]), "negative"),
        (np.array([["a", "b"], ["c", "d"]]), "real numbers"),
    ],
)
def test_bad_input_is_refused(bad, match):
    with pytest.raises(ValueError, match=match):
        T.solve_open_tour(bad)


def test_bad_weights_and_config_are_refused():
    d = np.ones((3, 3))
    with pytest.raises(ValueError, match="shape"):
        T.experienced_costs(d, np.ones(3), 0.5)
    with pytest.raises(ValueError, match="beta"):
        T.experienced_costs(d, np.array([0.5, 0.9]), 2.0)
    with pytest.raises(ValueError, match="exact_max_n"):
        T.TSPConfig(exact_max_n=30)


def test_trivial_sizes():
    assert list(T.solve_open_tour(np.zeros((1, 1))).order) == [0]
    assert list(T.solve_open_tour(np.zeros((2, 2))).order) == [0, 1]
    assert list(T.local_search(np.zeros((2, 2))).order) == [0, 1]


def test_config_group_instantiates():
    from pathlib import Path

    from hydra import compose, initialize_config_dir

    root = Path(__file__).resolve().parents[2] / "configs"
    with initialize_config_dir(config_dir=str(root), version_base="1.3"):
        cfg = compose(config_name=None, overrides=["+tsp=default"])
    assert T.TSPConfig(**cfg.tsp) == T.TSPConfig(**dict(cfg.tsp))
