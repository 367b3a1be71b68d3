"""Open asymmetric TSP tours from a fixed start (paper "Experienced Search", Eqs. tsp1 and tsp2).

Nodes are ``0..n``: node 0 is the robot position T_0, nodes ``1..n`` the targets T_1..T_n. A tour
starts at node 0, visits every target once and ends at the last target (open: no return leg).
``costs[i, j]`` is the cost of the leg i -> j, asymmetric in general; the diagonal and column 0
are never used (the validated copies set them to 0). ``+inf`` marks an impossible leg (e.g.
unreachable by A*): the solvers avoid it where any tour can, and report ``cost = inf``
otherwise. NaN, negative costs and non-square matrices are refused with a ``ValueError``.

Cost matrices for the paper's two objectives, from an A* distance matrix ``d`` (n+1, n+1):

- :func:`experienced_costs` (Eq. tsp1, task-map targets): ``costs[i, j] = d[i, j] · (1 − β π_j)``
  with π_j the weight of the Gaussian component behind target j;
- :func:`plain_costs` (Eq. tsp2, targets from the semantic map): ``costs = d``.

Solvers (:func:`solve_open_tour` picks one):

- :func:`held_karp`: exact dynamic programme over subsets, O(2ⁿ n²), for ``n <= exact_max_n``
  (13 by default: 2¹³·13 states, about 1-3 ms).
- :func:`local_search`: iterated local search for larger n. Each restart builds a greedy tour
  (the first by nearest neighbour, later ones picking one of the three nearest at random), then
  repeats: descend with asymmetric-safe moves
  until none improves — segment exchange (the orientation-preserving 3-opt move, which contains
  Or-opt), Or-opt of 1–3 nodes reversed, and 2-opt segment reversal with the reversed cost read
  from prefix sums (so it is exact for asymmetric costs) — then kick the best tour with a random
  segment exchange (a double bridge). Deterministic for a given ``seed``.

Why numba: the search is branchy, sequential work on small arrays, which JAX on a CPU does badly
(DESIGN §7) and plain Python does slowly. numba compiles it with LLVM on x86 and on ARM (the
robot is a Jetson), is already a run-time dependency for A*, and its on-disk cache
(``cache=True``) removes the compile after the first run. OR-Tools is used only by the tests and
benchmarks, as the reference.
"""

from __future__ import annotations

import dataclasses
import math

import numba
import numpy as np


@dataclasses.dataclass(frozen=True)
class TSPConfig:
    """Solver settings (``configs/tsp/default.yaml``; keys equal the field names)."""

    beta: float = 0.5  # β of Eq. tsp1, weight of the component probability (0 <= β π_j <= 1)
    exact_max_n: int = 13  # Held–Karp for n targets <= this, local search beyond
    restarts: int = 2  # local-search restarts (the first from nearest neighbour)
    iterations: int = 40  # kicks (perturbation + descent) per restart
    seed: int = 0  # seed of the local search's random kicks and restarts

    def __post_init__(self) -> None:
        if not 0 <= self.exact_max_n <= 16:
            raise ValueError(
                f"exact_max_n must be in [0, 16] (memory 2^n·n), got {self.exact_max_n}"
            )
        if self.restarts < 1 or self.iterations < 0:
            raise ValueError(
                f"restarts must be >= 1 and iterations >= 0, got {self.restarts}, {self.iterations}"
            )
        if not (math.isfinite(self.beta) and self.beta >= 0):
            raise ValueError(f"beta must be finite and >= 0, got {self.beta}")


@dataclasses.dataclass(frozen=True)
class Tour:
    """An open tour from node 0."""

    order: np.ndarray  # (n+1,) int64, node indices in visiting order, order[0] == 0
    cost: float  # sum of costs over the n legs (inf if it needs an impossible leg)
    exact: bool  # True when Held–Karp proved it optimal


def check_costs(costs: np.ndarray, name: str = "costs") -> np.ndarray:
    """Validate a cost matrix and return it as float64 (a copy). Raises ``ValueError``."""
    c = np.asarray(costs)
    if c.ndim != 2 or c.shape[0] != c.shape[1]:
        raise ValueError(f"{name} must be a square (n+1, n+1) matrix, got shape {c.shape}")
    if c.shape[0] < 1:
        raise ValueError(f"{name} must include the start node 0, got shape {c.shape}")
    if not np.issubdtype(c.dtype, np.number) or np.issubdtype(c.dtype, np.complexfloating):
        raise ValueError(f"{name} must be real numbers, got dtype {c.dtype}")
    c = c.astype(np.float64, copy=True)
    off = ~np.eye(c.shape[0], dtype=bool)
    off[:, 0] = False  # legs into the start are never used
    bad = np.isnan(c) & off
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise ValueError(f"{name} has {bad.sum()} NaN entries, e.g. [{i}, {j}]")
    neg = (c < 0) & off
    if neg.any():
        i, j = np.argwhere(neg)[0]
        raise ValueError(f"{name} has {neg.sum()} negative entries, e.g. [{i}, {j}] = {c[i, j]}")
    c[~off] = 0.0
    return c


def plain_costs(dist_m: np.ndarray) -> np.ndarray:
    """Eq. tsp2: ``costs = d`` for an (n+1, n+1) distance matrix (validated float64 copy)."""
    return check_costs(dist_m, "dist_m")


def experienced_costs(dist_m: np.ndarray, weight: np.ndarray, beta: float) -> np.ndarray:
    """Eq. tsp1: ``costs[i, j] = d[i, j] · (1 − β π_j)``; ``weight`` (n,) is π_1..π_n.

    Requires ``0 <= β π_j <= 1`` so costs stay non-negative.
    """
    d = check_costs(dist_m, "dist_m")
    w = np.asarray(weight, np.float64)
    if w.shape != (d.shape[0] - 1,):
        raise ValueError(f"weight must have shape ({d.shape[0] - 1},) for dist_m {d.shape}")
    scale = beta * w
    if not np.all(np.isfinite(scale)) or np.any(scale < 0) or np.any(scale > 1):
        raise ValueError(f"need 0 <= beta·weight <= 1, got beta={beta}, weight={w}")
    factor = np.concatenate([[1.0], 1.0 - scale])
    with np.errstate(invalid="ignore"):
        c = d * factor[None, :]
    c[np.isnan(c)] = 0.0  # inf · 0 (β π_j = 1 on an impossible leg): the diagonal only, or free
    return c


def tour_cost(costs: np.ndarray, order: np.ndarray) -> float:
    """Sum of ``costs[order[t], order[t+1]]`` over the legs of an open tour."""
    o = np.asarray(order)
    return float(np.sum(np.asarray(costs, np.float64)[o[:-1], o[1:]]))


def _check_order(order: np.ndarray, n_nodes: int) -> None:
    if order[0] != 0 or sorted(order.tolist()) != list(range(n_nodes)):
        raise AssertionError(f"internal error: not a tour from 0: {order}")  # pragma: no cover


def _finite_costs(c: np.ndarray) -> np.ndarray:
    """Replace +inf legs by a penalty larger than any finite tour, for the search only."""
    inf = np.isinf(c)
    if not inf.any():
        return c
    finite_max = float(c[~inf].max()) if (~inf).any() else 0.0
    out = c.copy()
    out[inf] = (finite_max + 1.0) * (c.shape[0] + 1) * 4.0
    return out


# ---------------------------------------------------------------------------- Held–Karp
@numba.njit(cache=True)
def _held_karp_nb(c: np.ndarray) -> tuple[np.ndarray, float]:
    # dp[mask, k]: cheapest path from node 0 through the targets in mask, ending at target k
    # (bit k of mask); inf where k is not in mask, so the min over j needs no membership test.
    n = c.shape[0] - 1
    full = (1 << n) - 1
    ct = np.ascontiguousarray(c[1:, 1:].T)  # ct[k, j] = cost of target j -> target k
    dp = np.full((1 << n, n), np.inf)
    for k in range(n):
        dp[1 << k, k] = c[0, k + 1]
    for mask in range(1, full + 1):
        if mask & (mask - 1) == 0:
            continue
        for k in range(n):
            if not (mask >> k) & 1:
                continue
            prev = dp[mask ^ (1 << k)]
            row = ct[k]
            v = np.inf
            for j in range(n):
                x = prev[j] + row[j]
                if x < v:
                    v = x
            dp[mask, k] = v
    order = np.zeros(n + 1, np.int64)
    mask = full
    k = 0
    best = np.inf
    for j in range(n):
        if dp[full, j] < best:
            best = dp[full, j]
            k = j
    for t in range(n, 1, -1):  # walk back: the j whose relaxation produced dp[mask, k]
        order[t] = k + 1
        prev = dp[mask ^ (1 << k)]
        target = dp[mask, k]
        jb = -1
        for j in range(n):
            if prev[j] + ct[k, j] == target:
                jb = j
                break
        mask ^= 1 << k
        k = jb
    order[1] = k + 1
    return order, best


def held_karp(costs: np.ndarray) -> Tour:
    """Optimal open tour from node 0 by Held–Karp DP (n targets <= 16)."""
    c = check_costs(costs)
    n = c.shape[0] - 1
    if n > 16:
        raise ValueError(f"held_karp: n = {n} targets is too many (2^n states); use local_search")
    if n == 0:
        return Tour(order=np.zeros(1, np.int64), cost=0.0, exact=True)
    order, _ = _held_karp_nb(_finite_costs(c))
    _check_order(order, n + 1)
    return Tour(order=order, cost=tour_cost(c, order), exact=True)


# ---------------------------------------------------------------------------- local search
# The path p has L = n + 2 entries: p[0] = 0 (start), p[1..n] the targets, p[L-1] = n + 1, a
# dummy end node with zero cost from every node, so an open tour is a path with fixed ends.


@numba.njit(cache=True)
def _path_cost(c: np.ndarray, p: np.ndarray) -> float:
    s = 0.0
    for t in range(p.shape[0] - 1):
        s += c[p[t], p[t + 1]]
    return s


@numba.njit(cache=True)
def _prefix(c: np.ndarray, p: np.ndarray, fwd: np.ndarray, bwd: np.ndarray) -> None:
    fwd[0] = 0.0
    bwd[0] = 0.0
    for t in range(p.shape[0] - 1):
        fwd[t + 1] = fwd[t] + c[p[t], p[t + 1]]
        bwd[t + 1] = bwd[t] + c[p[t + 1], p[t]]


@numba.njit(cache=True)
def _exchange(p: np.ndarray, i: int, j: int, k: int, tmp: np.ndarray) -> None:
    """p[i..j] and p[j+1..k] swap places (orientation kept)."""
    m = 0
    for t in range(j + 1, k + 1):
        tmp[m] = p[t]
        m += 1
    for t in range(i, j + 1):
        tmp[m] = p[t]
        m += 1
    for t in range(m):
        p[i + t] = tmp[t]


@numba.njit(cache=True)
def _reverse(p: np.ndarray, i: int, j: int) -> None:
    while i < j:
        p[i], p[j] = p[j], p[i]
        i += 1
        j -= 1


@numba.njit(cache=True)
def _descend(c: np.ndarray, p: np.ndarray, fwd: np.ndarray, bwd: np.ndarray, tmp: np.ndarray):
    """Descend until no move improves by more than a relative 1e-12 (first improvement; after a
    move the scan resumes at the same first position instead of starting over)."""
    L = p.shape[0]
    eps = 1e-12 * (1.0 + _path_cost(c, p))
    improved = True
    while improved:
        improved = False
        # segment exchange: a | p[i..j] | p[j+1..k] | b  ->  a | p[j+1..k] | p[i..j] | b
        i = 1
        while i < L - 2:
            found = False
            a = p[i - 1]
            for j in range(i, L - 2):
                pj = p[j]
                d_ij = c[a, p[j + 1]] - c[a, p[i]] - c[pj, p[j + 1]]
                for k in range(j + 1, L - 1):
                    delta = d_ij + c[p[k], p[i]] + c[pj, p[k + 1]] - c[p[k], p[k + 1]]
                    if delta < -eps:
                        _exchange(p, i, j, k, tmp)
                        found = True
                        break
                if found:
                    break
            if found:
                improved = True
            else:
                i += 1
        # 2-opt: reverse p[i..j], the reversed internal cost from prefix sums
        _prefix(c, p, fwd, bwd)
        i = 1
        while i < L - 2:
            found = False
            for j in range(i + 1, L - 1):
                delta = (
                    c[p[i - 1], p[j]]
                    + c[p[i], p[j + 1]]
                    - c[p[i - 1], p[i]]
                    - c[p[j], p[j + 1]]
                    + (bwd[j] - bwd[i])
                    - (fwd[j] - fwd[i])
                )
                if delta < -eps:
                    _reverse(p, i, j)
                    _prefix(c, p, fwd, bwd)
                    found = True
                    break
            if found:
                improved = True
            else:
                i += 1
        # Or-opt reversed: move p[s..e] (1-3 nodes) reversed between p[g] and p[g+1]
        s = 1
        while s < L - 1:
            found = False
            for e in range(s, min(s + 3, L - 1)):
                rem = c[p[s - 1], p[e + 1]] - c[p[s - 1], p[s]] - c[p[e], p[e + 1]]
                inner = (bwd[e] - bwd[s]) - (fwd[e] - fwd[s])
                for g in range(0, L - 1):
                    if g >= s - 1 and g <= e:
                        continue
                    delta = rem + inner + c[p[g], p[e]] + c[p[s], p[g + 1]] - c[p[g], p[g + 1]]
                    if delta < -eps:
                        _reverse(p, s, e)
                        if g < s:
                            _exchange(p, g + 1, s - 1, e, tmp)
                        else:
                            _exchange(p, s, e, g, tmp)
                        _prefix(c, p, fwd, bwd)
                        found = True
                        break
                if found:
                    break
            if found:
                improved = True
            else:
                s += 1


@numba.njit(cache=True)
def _local_search_nb(c: np.ndarray, restarts: int, iterations: int, seed: int):
    n = c.shape[0] - 1
    L = n + 2
    # extended matrix: node n+1 is the dummy end (zero cost into it)
    ce = np.zeros((n + 2, n + 2))
    ce[: n + 1, : n + 1] = c
    np.random.seed(seed)  # noqa: NPY002 (numba supports only the legacy generator)
    fwd = np.zeros(L)
    bwd = np.zeros(L)
    tmp = np.zeros(L, np.int64)
    best = np.zeros(L, np.int64)
    best_cost = np.inf
    cur = np.zeros(L, np.int64)
    trial = np.zeros(L, np.int64)
    for r in range(restarts):
        cur[0] = 0
        cur[L - 1] = n + 1
        # greedy construction: the nearest unvisited target (restart 0), or one of the three
        # nearest at random (later restarts), so every descent starts from a good tour
        used = np.zeros(n + 1, np.bool_)
        used[0] = True
        last = 0
        for t in range(1, n + 1):
            b0, b1, b2 = -1, -1, -1
            for v in range(1, n + 1):
                if used[v]:
                    continue
                cv = ce[last, v]
                if b0 < 0 or cv < ce[last, b0]:
                    b0, b1, b2 = v, b0, b1
                elif b1 < 0 or cv < ce[last, b1]:
                    b1, b2 = v, b1
                elif b2 < 0 or cv < ce[last, b2]:
                    b2 = v
            nxt = b0
            if r > 0:
                u = np.random.randint(3)  # noqa: NPY002
                if u == 1 and b1 >= 0:
                    nxt = b1
                elif u == 2 and b2 >= 0:
                    nxt = b2
            cur[t] = nxt
            used[nxt] = True
            last = nxt
        _descend(ce, cur, fwd, bwd, tmp)
        cur_cost = _path_cost(ce, cur)
        for it in range(iterations):
            trial[:] = cur
            # kick: one random segment exchange (double bridge), two on odd iterations
            for _k in range(1 + (it & 1) if n >= 2 else 0):
                cuts = np.sort(np.random.choice(n + 1, 3, replace=False))  # noqa: NPY002
                _exchange(trial, cuts[0] + 1, cuts[1], cuts[2], tmp)  # 1 <= i <= j < k <= n
            _descend(ce, trial, fwd, bwd, tmp)
            t_cost = _path_cost(ce, trial)
            if t_cost <= cur_cost:
                cur[:] = trial
                cur_cost = t_cost
        if cur_cost < best_cost:
            best_cost = cur_cost
            best[:] = cur
    return best[: n + 1].copy(), best_cost


def local_search(costs: np.ndarray, restarts: int = 2, iterations: int = 40, seed: int = 0) -> Tour:
    """Iterated local search for an open tour from node 0 (any n); deterministic per ``seed``."""
    c = check_costs(costs)
    n = c.shape[0] - 1
    if n <= 1:
        order = np.arange(n + 1, dtype=np.int64)
        return Tour(order=order, cost=tour_cost(c, order), exact=True)
    order, _ = _local_search_nb(_finite_costs(c), int(restarts), int(iterations), int(seed))
    _check_order(order, n + 1)
    return Tour(order=order, cost=tour_cost(c, order), exact=False)


def experienced_tour(
    dist_m: np.ndarray, weight: np.ndarray, config: TSPConfig | None = None
) -> Tour:
    """Eq. tsp1 tour over task-map targets: ``solve_open_tour(experienced_costs(d, π, β))``."""
    cfg = config or TSPConfig()
    return solve_open_tour(experienced_costs(dist_m, weight, cfg.beta), cfg)


def plain_tour(dist_m: np.ndarray, config: TSPConfig | None = None) -> Tour:
    """Eq. tsp2 tour over semantic-map targets: ``solve_open_tour(d)``."""
    return solve_open_tour(plain_costs(dist_m), config)


def solve_open_tour(costs: np.ndarray, config: TSPConfig | None = None) -> Tour:
    """Best open tour from node 0: Held–Karp for n <= ``exact_max_n``, else local search."""
    cfg = config or TSPConfig()
    c = check_costs(costs)
    if c.shape[0] - 1 <= cfg.exact_max_n:
        return held_karp(c)
    return local_search(c, cfg.restarts, cfg.iterations, cfg.seed)
