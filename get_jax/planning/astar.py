"""Optimal grid search on the 2-D obstacle map: A*, one-source distance fields, TSP matrices.

Graph. Cells of a boolean obstacle raster ``obstacles[ix, iy]`` (axis 0 = world x, axis 1 =
world y; ``True`` = blocked; outside the raster counts as blocked). Each free cell links to its
8 neighbours: straight steps cost 1, diagonal steps cost √2 (in cells). No corner cutting: a
diagonal step ``(x, y) -> (x+dx, y+dy)`` needs both side cells ``(x+dx, y)`` and ``(x, y+dy)``
free (``corner_rule="strict"``, the default: the step's segment then touches free cells only,
so a path never passes between two blocked cells nor grazes one). ``corner_rule="between"``
forbids the diagonal only when both side cells are blocked (the step never passes *between*
two blocked cells but may touch one at a corner).

Exact costs. Path costs are kept as integer counts ``(a, b)`` of straight and diagonal steps
(``cost = a + b·√2``). Since √2 is irrational, two costs are equal exactly when their counts
are, so the float64 heap key computed from the counts ties exactly where the true costs tie,
and ties in f are broken towards the smaller heuristic (deeper node). On an open 1600×1050 map
this expands a few thousand nodes where float-accumulated costs expand hundreds of thousands
(DESIGN §7).

Heuristic. Octile distance ``(max - min) + min·√2`` of ``(|dx|, |dy|)``: admissible and
consistent on this graph (removing edges only raises true costs), so every closed node is final.

Direct line (the paper's "direct path"). When ``shortcut=True`` and the straight segment from
the start cell's centre to the goal cell's centre is *free* — every cell of its supercover
(all cells whose closed square the segment touches, including both side cells where it passes
exactly through a cell corner) is free — the result is that segment: ``path_cells`` holds the
two end cells, ``shortcut=True``, and ``cost_cells`` is its Euclidean length (shorter than the
graph optimum). Otherwise ``path_cells`` lists every cell of an optimal 8-connected path and
``cost_cells`` is its graph cost.

Why numba, not JAX. A* and Dijkstra are branchy, sequential work (one heap pop at a time, data-
dependent neighbour pushes). JAX on the CPU has to express that as a ``while_loop`` over whole-
array updates and ran 7–200× slower than compiled code; scipy's csgraph Dijkstra cannot use a
heuristic and must build an explicit sparse graph. numba compiles the loop to native code on
x86 and on the robot's ARM (Jetson), needs no C toolchain, and ``cache=True`` keeps the
compiled code on disk so warm processes do not recompile. This is host-side code (NumPy in,
NumPy out), called from the runtime/simulator shell, never from inside a jitted kernel.
"""

from __future__ import annotations

import dataclasses
import math
import threading

import numba
import numpy as np
from scipy import ndimage

from get_jax.mapping.grid2d import OCCUPIED, UNKNOWN, Grid2D

SQRT2 = math.sqrt(2.0)

_DX = np.array([1, -1, 0, 0, 1, 1, -1, -1], dtype=np.int64)
_DY = np.array([0, 0, 1, -1, 1, -1, 1, -1], dtype=np.int64)

_CORNER_RULES = {"strict": 0, "between": 1}

_CLOSED = -2
_UNSEEN = -1


# ----------------------------------------------------------------------------------------------
# numba kernels (flat C-order index ``ix * Y + iy``)
# ----------------------------------------------------------------------------------------------


@numba.njit(cache=True, inline="always")
def _sift_up(hn, hf, hh, pos, i):
    node = hn[i]
    f = hf[i]
    h = hh[i]
    while i > 0:
        p = (i - 1) >> 1
        if f < hf[p] or (f == hf[p] and h < hh[p]):
            hn[i] = hn[p]
            hf[i] = hf[p]
            hh[i] = hh[p]
            pos[hn[i]] = i
            i = p
        else:
            break
    hn[i] = node
    hf[i] = f
    hh[i] = h
    pos[node] = i


@numba.njit(cache=True, inline="always")
def _sift_down(hn, hf, hh, pos, i, size):
    node = hn[i]
    f = hf[i]
    h = hh[i]
    while True:
        c = 2 * i + 1
        if c >= size:
            break
        r = c + 1
        if r < size and (hf[r] < hf[c] or (hf[r] == hf[c] and hh[r] < hh[c])):
            c = r
        if hf[c] < f or (hf[c] == f and hh[c] < h):
            hn[i] = hn[c]
            hf[i] = hf[c]
            hh[i] = hh[c]
            pos[hn[i]] = i
            i = c
        else:
            break
    hn[i] = node
    hf[i] = f
    hh[i] = h
    pos[node] = i


@numba.njit(cache=True, inline="always")
def _step_ok(free, nx_, ny_, x, y, dx, dy, rule):
    """Whether the 8-neighbour step (x, y) -> (x+dx, y+dy) is an edge (both ends in bounds)."""
    x2 = x + dx
    y2 = y + dy
    if x2 < 0 or x2 >= nx_ or y2 < 0 or y2 >= ny_:
        return False
    if not free[x2 * ny_ + y2]:
        return False
    if dx != 0 and dy != 0:
        a = free[x2 * ny_ + y]
        b = free[x * ny_ + y2]
        if rule == 0:
            return a and b
        return a or b
    return True


@numba.njit(cache=True)
def _astar_kernel(free, nx_, ny_, sx, sy, gx, gy, rule, ws, gen):
    """A* from (sx, sy) to (gx, gy). Returns (path (K, 2) int64 or empty, a, b, n_expanded).

    ``ws`` is the reusable workspace (see ``_Workspace``); ``gen`` this search's stamp.
    """
    stamp, pos, ga, gb, parent, hn, hf, hh, _ = ws
    s = sx * ny_ + sy
    goal = gx * ny_ + gy
    stamp[s] = gen
    ga[s] = 0
    gb[s] = 0
    parent[s] = s
    ddx = abs(sx - gx)
    ddy = abs(sy - gy)
    mn = min(ddx, ddy)
    h0 = (max(ddx, ddy) - mn) + mn * SQRT2
    hn[0] = s
    hf[0] = h0
    hh[0] = h0
    pos[s] = 0
    size = 1
    expanded = 0
    found = False
    while size > 0:
        cur = hn[0]
        pos[cur] = _CLOSED
        size -= 1
        if size > 0:
            hn[0] = hn[size]
            hf[0] = hf[size]
            hh[0] = hh[size]
            pos[hn[0]] = 0
            _sift_down(hn, hf, hh, pos, 0, size)
        expanded += 1
        if cur == goal:
            found = True
            break
        x = cur // ny_
        y = cur - x * ny_
        ca = ga[cur]
        cb = gb[cur]
        for k in range(8):
            dx = _DX[k]
            dy = _DY[k]
            if not _step_ok(free, nx_, ny_, x, y, dx, dy, rule):
                continue
            x2 = x + dx
            y2 = y + dy
            nb = x2 * ny_ + y2
            if stamp[nb] != gen:
                stamp[nb] = gen
                p = _UNSEEN
            else:
                p = pos[nb]
                if p == _CLOSED:
                    continue
            if k < 4:
                na = ca + 1
                nbb = cb
            else:
                na = ca
                nbb = cb + 1
            gval = na + nbb * SQRT2
            if p >= 0:
                if gval >= ga[nb] + gb[nb] * SQRT2:
                    continue
            ddx = abs(x2 - gx)
            ddy = abs(y2 - gy)
            mn = min(ddx, ddy)
            ha = max(ddx, ddy) - mn
            f = (na + ha) + (nbb + mn) * SQRT2
            h = ha + mn * SQRT2
            ga[nb] = na
            gb[nb] = nbb
            parent[nb] = cur
            if p >= 0:
                hf[p] = f
                hh[p] = h
                _sift_up(hn, hf, hh, pos, p)
            else:
                hn[size] = nb
                hf[size] = f
                hh[size] = h
                _sift_up(hn, hf, hh, pos, size)
                size += 1
    if not found:
        return np.empty((0, 2), dtype=np.int64), -1, -1, expanded
    k = 1
    c = goal
    while c != s:
        c = parent[c]
        k += 1
    path = np.empty((k, 2), dtype=np.int64)
    c = goal
    for i in range(k - 1, -1, -1):
        path[i, 0] = c // ny_
        path[i, 1] = c - (c // ny_) * ny_
        c = parent[c]
    return path, ga[goal], gb[goal], expanded


@numba.njit(cache=True)
def _dijkstra_kernel(free, nx_, ny_, s, targets, stop_at_targets, rule, ws, gen, dist):
    """Dijkstra from flat cell s, writing graph distances of closed cells into ``dist`` (n,).

    ``dist`` must hold +inf where the caller wants "not reached". With ``stop_at_targets`` only
    the targets' (flat indices) entries are written and the search ends once all are closed.
    """
    stamp, pos, ga, gb, parent, hn, hf, hh, mark = ws
    remaining = 0
    for t in targets:
        if mark[t] != gen:
            mark[t] = gen
            remaining += 1
    stamp[s] = gen
    ga[s] = 0
    gb[s] = 0
    hn[0] = s
    hf[0] = 0.0
    hh[0] = 0.0
    pos[s] = 0
    size = 1
    while size > 0:
        cur = hn[0]
        pos[cur] = _CLOSED
        if not stop_at_targets or mark[cur] == gen:
            dist[cur] = ga[cur] + gb[cur] * SQRT2
        size -= 1
        if size > 0:
            hn[0] = hn[size]
            hf[0] = hf[size]
            hh[0] = hh[size]
            pos[hn[0]] = 0
            _sift_down(hn, hf, hh, pos, 0, size)
        if mark[cur] == gen:
            remaining -= 1
            if stop_at_targets and remaining == 0:
                break
        x = cur // ny_
        y = cur - x * ny_
        ca = ga[cur]
        cb = gb[cur]
        for k in range(8):
            dx = _DX[k]
            dy = _DY[k]
            if not _step_ok(free, nx_, ny_, x, y, dx, dy, rule):
                continue
            nb = (x + dx) * ny_ + (y + dy)
            if stamp[nb] != gen:
                stamp[nb] = gen
                p = _UNSEEN
            else:
                p = pos[nb]
                if p == _CLOSED:
                    continue
            if k < 4:
                na = ca + 1
                nbb = cb
            else:
                na = ca
                nbb = cb + 1
            gval = na + nbb * SQRT2
            if p >= 0 and gval >= hf[p]:
                continue
            ga[nb] = na
            gb[nb] = nbb
            if p >= 0:
                hf[p] = gval
                _sift_up(hn, hf, hh, pos, p)
            else:
                hn[size] = nb
                hf[size] = gval
                hh[size] = 0.0
                _sift_up(hn, hf, hh, pos, size)
                size += 1


@numba.njit(cache=True)
def _multi_goal_kernel(free, nx_, ny_, sx, sy, tx, ty, rule, ws, gen, out):
    """Optimal distances from (sx, sy) to the targets (tx, ty) (m,), written into ``out`` (m,).

    One search for all targets: A* towards each target in turn (nearest by octile first); before
    each, the open list is re-keyed with the new target's heuristic and re-heapified. Closed
    cells keep their g (optimal under any consistent heuristic), so no work is repeated and a
    target closed on the way costs nothing. Unreached targets keep ``out``'s value.
    """
    stamp, pos, ga, gb, parent, hn, hf, hh, _ = ws
    m = tx.shape[0]
    order = np.argsort(np.maximum(np.abs(tx - sx), np.abs(ty - sy)))
    s = sx * ny_ + sy
    stamp[s] = gen
    ga[s] = 0
    gb[s] = 0
    hn[0] = s
    pos[s] = 0
    size = 1
    for oi in range(m):
        j = order[oi]
        gx = tx[j]
        gy = ty[j]
        goal = gx * ny_ + gy
        if stamp[goal] == gen and pos[goal] == _CLOSED:
            out[j] = ga[goal] + gb[goal] * SQRT2
            continue
        for k in range(size):  # re-key the open list for this target
            node = hn[k]
            x = node // ny_
            y = node - x * ny_
            ddx = abs(x - gx)
            ddy = abs(y - gy)
            mn = min(ddx, ddy)
            ha = max(ddx, ddy) - mn
            hf[k] = (ga[node] + ha) + (gb[node] + mn) * SQRT2
            hh[k] = ha + mn * SQRT2
        for k in range((size >> 1) - 1, -1, -1):
            _sift_down(hn, hf, hh, pos, k, size)
        found = False
        while size > 0:
            cur = hn[0]
            pos[cur] = _CLOSED
            size -= 1
            if size > 0:
                hn[0] = hn[size]
                hf[0] = hf[size]
                hh[0] = hh[size]
                pos[hn[0]] = 0
                _sift_down(hn, hf, hh, pos, 0, size)
            x = cur // ny_
            y = cur - x * ny_
            ca = ga[cur]
            cb = gb[cur]
            for k in range(8):
                dx = _DX[k]
                dy = _DY[k]
                if not _step_ok(free, nx_, ny_, x, y, dx, dy, rule):
                    continue
                x2 = x + dx
                y2 = y + dy
                nb = x2 * ny_ + y2
                if stamp[nb] != gen:
                    stamp[nb] = gen
                    p = _UNSEEN
                else:
                    p = pos[nb]
                    if p == _CLOSED:
                        continue
                if k < 4:
                    na = ca + 1
                    nbb = cb
                else:
                    na = ca
                    nbb = cb + 1
                if p >= 0 and na + nbb * SQRT2 >= ga[nb] + gb[nb] * SQRT2:
                    continue
                ddx = abs(x2 - gx)
                ddy = abs(y2 - gy)
                mn = min(ddx, ddy)
                ha = max(ddx, ddy) - mn
                ga[nb] = na
                gb[nb] = nbb
                if p >= 0:
                    hf[p] = (na + ha) + (nbb + mn) * SQRT2
                    hh[p] = ha + mn * SQRT2
                    _sift_up(hn, hf, hh, pos, p)
                else:
                    hn[size] = nb
                    hf[size] = (na + ha) + (nbb + mn) * SQRT2
                    hh[size] = ha + mn * SQRT2
                    _sift_up(hn, hf, hh, pos, size)
                    size += 1
            if cur == goal:
                found = True
                break
        if found:
            out[j] = ga[goal] + gb[goal] * SQRT2
        elif size == 0:
            # everything reachable is closed: remaining targets are known or unreachable
            for oj in range(oi + 1, m):
                jj = order[oj]
                t = tx[jj] * ny_ + ty[jj]
                if stamp[t] == gen and pos[t] == _CLOSED:
                    out[jj] = ga[t] + gb[t] * SQRT2
            break


@numba.njit(cache=True)
def _supercover_kernel(x0, y0, x1, y1):
    """Cells whose closed square the segment between cell centres (x0,y0)-(x1,y1) touches."""
    nx_ = abs(x1 - x0)
    ny_ = abs(y1 - y0)
    sx = 1 if x1 > x0 else -1
    sy = 1 if y1 > y0 else -1
    out = np.empty((2 * (nx_ + ny_) + 1, 2), dtype=np.int64)
    x = x0
    y = y0
    out[0, 0] = x
    out[0, 1] = y
    k = 1
    ix = 0
    iy = 0
    while ix < nx_ or iy < ny_:
        d = (2 * ix + 1) * ny_ - (2 * iy + 1) * nx_
        if d == 0:
            out[k, 0] = x + sx
            out[k, 1] = y
            out[k + 1, 0] = x
            out[k + 1, 1] = y + sy
            k += 2
            x += sx
            y += sy
            ix += 1
            iy += 1
        elif d < 0:
            x += sx
            ix += 1
        else:
            y += sy
            iy += 1
        out[k, 0] = x
        out[k, 1] = y
        k += 1
    return out[:k]


@numba.njit(cache=True)
def _segment_free_kernel(free, nx_, ny_, x0, y0, x1, y1):
    cells = _supercover_kernel(x0, y0, x1, y1)
    for i in range(cells.shape[0]):
        x = cells[i, 0]
        y = cells[i, 1]
        if x < 0 or x >= nx_ or y < 0 or y >= ny_ or not free[x * ny_ + y]:
            return False
    return True


# ----------------------------------------------------------------------------------------------
# public API (cells)
# ----------------------------------------------------------------------------------------------


class _Workspace(threading.local):
    """Per-thread search arrays reused across queries, so a query touches only what it visits.

    Fresh multi-megabyte arrays per query cost more than the search itself on open maps
    (page faults of ``np.full`` on 1.7 M cells). A cell's entries are valid only where
    ``stamp == gen`` (this search's number), so nothing is cleared between searches.
    """

    def __init__(self) -> None:
        self.n = -1
        self.gen = 0
        self.arrays: tuple = ()

    def get(self, n: int) -> tuple[tuple, int]:
        if n > self.n or self.gen >= 2**30:
            i32, f64 = np.int32, np.float64
            self.arrays = (
                np.zeros(n, i32),  # stamp
                np.empty(n, i32),  # pos: heap slot, or _CLOSED
                np.empty(n, i32),  # ga: straight steps of g
                np.empty(n, i32),  # gb: diagonal steps of g
                np.empty(n, i32),  # parent (A*)
                np.empty(n, i32),  # heap: node
                np.empty(n, f64),  # heap: f
                np.empty(n, f64),  # heap: h (tie-break)
                np.zeros(n, i32),  # mark: target of this search (Dijkstra)
            )
            self.n, self.gen = n, 0
        self.gen += 1
        return self.arrays, self.gen


_WS = _Workspace()


@dataclasses.dataclass(frozen=True)
class AstarResult:
    """Outcome of one grid search (cells; see the module docstring for the graph)."""

    found: bool  # a path exists (or the direct line is free)
    cost_cells: float  # length of ``path_cells`` in cells; +inf when not found
    path_cells: np.ndarray  # (K, 2) int64 [ix, iy], start first; (0, 2) when not found
    reason: str  # "ok", "direct line", or why no path was found
    shortcut: bool = False  # path is the direct segment start -> goal (K = 2, or 1 if equal)
    n_expanded: int = 0  # nodes closed by the search (0 for the direct line)


def _free_flat(obstacles: np.ndarray) -> np.ndarray:
    obstacles = np.asarray(obstacles)
    if obstacles.ndim != 2:
        raise ValueError(f"obstacles must be a 2-D (X, Y) array, got shape {obstacles.shape}")
    if obstacles.dtype != np.bool_:
        raise ValueError(f"obstacles must be bool (True = blocked), got dtype {obstacles.dtype}")
    if obstacles.size >= 2**31 - 1:
        raise ValueError(f"grid {obstacles.shape} too large for int32 cell indices")
    return np.ascontiguousarray(~obstacles).ravel()


def _cell(c: np.ndarray, name: str) -> tuple[int, int]:
    c = np.asarray(c)
    if c.shape != (2,) or not np.issubdtype(c.dtype, np.integer):
        raise ValueError(f"{name} must be a (2,) integer cell index [ix, iy], got {c!r}")
    return int(c[0]), int(c[1])


def _rule(corner_rule: str) -> int:
    if corner_rule not in _CORNER_RULES:
        raise ValueError(f"corner_rule must be one of {sorted(_CORNER_RULES)}, got {corner_rule!r}")
    return _CORNER_RULES[corner_rule]


def _blocked_reason(obstacles: np.ndarray, c: tuple[int, int], name: str) -> str | None:
    nx_, ny_ = obstacles.shape
    if not (0 <= c[0] < nx_ and 0 <= c[1] < ny_):
        return f"{name} {c} is outside the {nx_}x{ny_} grid"
    if obstacles[c]:
        return f"{name} {c} is inside an obstacle"
    return None


def _not_found(reason: str, n_expanded: int = 0) -> AstarResult:
    return AstarResult(False, math.inf, np.zeros((0, 2), np.int64), reason, False, n_expanded)


def supercover_cells(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(K, 2) int64 cells whose closed square the segment between the centres of a and b touches.

    Ordered from a to b. Where the segment passes exactly through a cell corner both side cells
    are included (the definition of "free segment" used by the direct-line shortcut).
    """
    (x0, y0), (x1, y1) = _cell(a, "a"), _cell(b, "b")
    return _supercover_kernel(x0, y0, x1, y1)


def segment_free(obstacles: np.ndarray, a: np.ndarray, b: np.ndarray) -> bool:
    """Whether every supercover cell of the segment a -> b (cell centres) is in bounds and free."""
    free = _free_flat(obstacles)
    nx_, ny_ = np.shape(obstacles)
    (x0, y0), (x1, y1) = _cell(a, "a"), _cell(b, "b")
    return bool(_segment_free_kernel(free, nx_, ny_, x0, y0, x1, y1))


def astar(
    obstacles: np.ndarray,
    start: np.ndarray,
    goal: np.ndarray,
    *,
    shortcut: bool = True,
    corner_rule: str = "strict",
) -> AstarResult:
    """Optimal 8-connected path from ``start`` to ``goal`` (cells ``[ix, iy]``).

    Args:
      obstacles: (X, Y) bool, True = blocked (inflate first with ``inflate_obstacles``).
      start, goal: (2,) int cell indices.
      shortcut: return the direct segment when it is free (see the module docstring).
      corner_rule: "strict" (default) or "between", see the module docstring.

    Returns an ``AstarResult``; a start or goal outside the grid or inside an obstacle, or an
    unreachable goal, gives ``found=False`` with the reason.
    """
    free = _free_flat(obstacles)
    obstacles = np.asarray(obstacles)
    rule = _rule(corner_rule)
    s, g = _cell(start, "start"), _cell(goal, "goal")
    for c, name in ((s, "start"), (g, "goal")):
        why = _blocked_reason(obstacles, c, name)
        if why:
            return _not_found(why)
    nx_, ny_ = obstacles.shape
    if s == g:
        return AstarResult(True, 0.0, np.array([s], np.int64), "ok", False, 0)
    if shortcut and _segment_free_kernel(free, nx_, ny_, s[0], s[1], g[0], g[1]):
        cost = math.hypot(g[0] - s[0], g[1] - s[1])
        return AstarResult(True, cost, np.array([s, g], np.int64), "direct line", True, 0)
    ws, gen = _WS.get(nx_ * ny_)
    path, a, b, expanded = _astar_kernel(free, nx_, ny_, s[0], s[1], g[0], g[1], rule, ws, gen)
    if a < 0:
        return _not_found(f"goal {g} is unreachable from start {s}", int(expanded))
    return AstarResult(True, a + b * SQRT2, path, "ok", False, int(expanded))


def distances_from(
    obstacles: np.ndarray, source: np.ndarray, *, corner_rule: str = "strict"
) -> np.ndarray:
    """(X, Y) float64 graph distance (cells) from ``source`` to every cell; +inf if unreachable.

    Obstacle cells are +inf; a source outside the grid or inside an obstacle gives all +inf.
    """
    free = _free_flat(obstacles)
    obstacles = np.asarray(obstacles)
    s = _cell(source, "source")
    rule = _rule(corner_rule)
    nx_, ny_ = obstacles.shape
    if _blocked_reason(obstacles, s, "source"):
        return np.full((nx_, ny_), np.inf)
    dist = np.full(nx_ * ny_, np.inf)
    ws, gen = _WS.get(nx_ * ny_)
    src = s[0] * ny_ + s[1]
    _dijkstra_kernel(free, nx_, ny_, src, np.zeros(0, np.int64), False, rule, ws, gen, dist)
    return dist.reshape(nx_, ny_)


def distance_matrix(
    obstacles: np.ndarray, cells: np.ndarray, *, corner_rule: str = "strict"
) -> np.ndarray:
    """(n, n) float64 graph distances (cells) between ``cells`` (n, 2) int; +inf if unreachable.

    One search per source (not n² searches), and only towards the cells after it in the list
    (the graph is undirected and the costs exact, so ``d(i, j) = d(j, i)``). Each search is a
    multi-goal A*: towards the nearest remaining target first, re-keying its open list for the
    next, never re-expanding a closed cell (much less work than a full Dijkstra when the cells
    are not spread over the whole map). Rows and columns of cells outside the grid or inside an
    obstacle are +inf (diagonal too); the matrix is exactly symmetric.
    """
    free = _free_flat(obstacles)
    obstacles = np.asarray(obstacles)
    cells = np.asarray(cells)
    if cells.ndim != 2 or cells.shape[1] != 2 or not np.issubdtype(cells.dtype, np.integer):
        raise ValueError(f"cells must be an (n, 2) integer array, got {cells.shape} {cells.dtype}")
    nx_, ny_ = obstacles.shape
    n = cells.shape[0]
    ok = np.array(
        [_blocked_reason(obstacles, (int(c[0]), int(c[1])), "cell") is None for c in cells],
        dtype=bool,
    )
    out = np.full((n, n), np.inf)
    rule = _rule(corner_rule)
    idx = np.flatnonzero(ok)
    cx = cells[:, 0].astype(np.int64)
    cy = cells[:, 1].astype(np.int64)
    for a, i in enumerate(idx):
        out[i, i] = 0.0
        rest = idx[a + 1 :]
        if rest.size == 0:
            continue
        row = np.full(rest.size, np.inf)
        ws, gen = _WS.get(nx_ * ny_)
        _multi_goal_kernel(free, nx_, ny_, cx[i], cy[i], cx[rest], cy[rest], rule, ws, gen, row)
        out[i, rest] = row
        out[rest, i] = row
    return out


def inflate_obstacles(obstacles: np.ndarray, radius_cells: float) -> np.ndarray:
    """(X, Y) bool: cells whose centre lies within ``radius_cells`` of an obstacle cell's centre.

    ``radius_cells <= 0`` returns a copy of the obstacles. Exact Euclidean distance (scipy EDT).
    """
    obstacles = np.asarray(obstacles)
    if obstacles.ndim != 2 or obstacles.dtype != np.bool_:
        raise ValueError(
            f"obstacles must be a 2-D bool array, got {obstacles.shape} {obstacles.dtype}"
        )
    if not np.isfinite(radius_cells):
        raise ValueError(f"radius_cells must be finite, got {radius_cells}")
    if radius_cells <= 0 or not obstacles.any():
        return obstacles.copy()
    return ndimage.distance_transform_edt(~obstacles) <= radius_cells


# ----------------------------------------------------------------------------------------------
# metric wrappers (Grid2D, world coordinates)
# ----------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class WorldPath:
    """An ``AstarResult`` placed in the world."""

    found: bool  # a path exists
    cost_m: float  # path length in metres (+inf when not found)
    path_xy_m: np.ndarray  # (K, 2) float64 world positions of the path cells' centres
    path_cells: np.ndarray  # (K, 2) int64 [ix, iy] in the grid
    reason: str  # "ok", "direct line", or why no path was found
    shortcut: bool = False  # path is the direct segment


def grid_obstacles(
    grid: Grid2D, *, unknown_is_obstacle: bool = False, inflate_radius_m: float = 0.0
) -> np.ndarray:
    """(X, Y) bool obstacle raster from a Grid2D of {-1 unknown, 0 free, 1 occupied} codes.

    Occupied cells (and unknown ones when ``unknown_is_obstacle``) are blocked, then inflated by
    ``inflate_radius_m`` (the robot radius) measured between cell centres.
    """
    values = np.asarray(grid.values)
    obstacles = values == OCCUPIED
    if unknown_is_obstacle:
        obstacles |= values == UNKNOWN
    return inflate_obstacles(obstacles, inflate_radius_m / grid.resolution_m)


def _world_cell(grid: Grid2D, xy: np.ndarray, name: str) -> np.ndarray:
    xy = np.asarray(xy, dtype=np.float64)
    if xy.shape != (2,) or not np.all(np.isfinite(xy)):
        raise ValueError(f"{name} must be a finite (2,) world position in metres, got {xy!r}")
    origin = np.asarray(grid.origin_xy_m, dtype=np.float64)
    return np.floor((xy - origin) / grid.resolution_m).astype(np.int64)


def astar_world(
    grid: Grid2D,
    start_xy_m: np.ndarray,
    goal_xy_m: np.ndarray,
    *,
    obstacles: np.ndarray | None = None,
    unknown_is_obstacle: bool = False,
    inflate_radius_m: float = 0.0,
    shortcut: bool = True,
    corner_rule: str = "strict",
) -> WorldPath:
    """A* between two world points on a Grid2D (cell containing each point).

    ``obstacles`` (X, Y) bool overrides the raster derived by ``grid_obstacles`` (pass a
    pre-inflated raster to avoid re-inflating on every query).
    """
    if obstacles is None:
        obstacles = grid_obstacles(
            grid, unknown_is_obstacle=unknown_is_obstacle, inflate_radius_m=inflate_radius_m
        )
    s = _world_cell(grid, start_xy_m, "start_xy_m")
    g = _world_cell(grid, goal_xy_m, "goal_xy_m")
    r = astar(obstacles, s, g, shortcut=shortcut, corner_rule=corner_rule)
    origin = np.asarray(grid.origin_xy_m, dtype=np.float64)
    xy = origin + (r.path_cells + 0.5) * grid.resolution_m
    return WorldPath(
        r.found, r.cost_cells * grid.resolution_m, xy, r.path_cells, r.reason, r.shortcut
    )


def distance_matrix_world(
    grid: Grid2D,
    points_xy_m: np.ndarray,
    *,
    obstacles: np.ndarray | None = None,
    unknown_is_obstacle: bool = False,
    inflate_radius_m: float = 0.0,
    corner_rule: str = "strict",
) -> np.ndarray:
    """(n, n) float64 graph distances in metres between world points (n, 2); +inf unreachable."""
    if obstacles is None:
        obstacles = grid_obstacles(
            grid, unknown_is_obstacle=unknown_is_obstacle, inflate_radius_m=inflate_radius_m
        )
    pts = np.asarray(points_xy_m, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or not np.all(np.isfinite(pts)):
        raise ValueError(f"points_xy_m must be a finite (n, 2) array, got shape {pts.shape}")
    origin = np.asarray(grid.origin_xy_m, dtype=np.float64)
    cells = np.floor((pts - origin) / grid.resolution_m).astype(np.int64)
    return distance_matrix(obstacles, cells, corner_rule=corner_rule) * grid.resolution_m
