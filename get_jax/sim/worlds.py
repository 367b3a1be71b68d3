"""The common world representation: a 2.5-D column map with height intervals.

A world is a 2-D grid of square cells (indexed ``[ix, iy]``, axis 0 = world x, axis 1 = world
y; a cell's centre is ``origin_xy_m + (index + 0.5) * resolution_m``). Every cell has

- a *ground* class and instance (the floor at ``z = 0``: road, lawn, corridor, ...), and
- zero or more solid *height intervals* ``[lo_m, hi_m]`` (``0 <= lo < hi``), each with its own
  class and instance. Several intervals per cell make semi-open structures: a roof slab over a
  walkway, a door sign between two wall parts, a tree canopy above its trunk.

Intervals are stored sparsely (CSR): ``cell_start[c] : cell_start[c + 1]`` are the intervals of
flat cell ``c = ix * ny + iy``, sorted by ``lo``. A coarse level (``block_cells`` × ``block_cells``
cells) keeps the highest interval top per block so the ray caster skips empty space
(hierarchical DDA, DESIGN §7). Moving things (pedestrians, vehicles) are analytic primitives
kept apart, in :mod:`get_jax.sim.agents`.

Everything here is NumPy; the ray caster (:mod:`get_jax.sim.raycast`) is compiled host code.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

NO_CLASS = -1  # sky / nothing / unknown


@dataclasses.dataclass(frozen=True)
class Instance:
    """One named object of the world (a building, a parked vehicle, a classroom door...)."""

    instance_id: int  # index into ``ColumnWorld.instances``
    name: str  # e.g. "vehicle-17", "A-105", "building-3"
    class_id: int  # generic class of the object
    position_world_m: np.ndarray  # (3,) float64, representative point (centre, or door front)
    size_m: float  # object size (largest horizontal extent), feeds the task map's sigma^2


@dataclasses.dataclass(frozen=True)
class ColumnWorld:
    """A static world: ground classes plus sparse height intervals per cell (see module doc)."""

    scene: str  # "campus", "buildings", "small", ...
    seed: int  # generator seed
    class_names: tuple[str, ...]  # class id -> readable name (ids 0..K-1)
    origin_xy_m: np.ndarray  # (2,) float64, world xy of cell (0, 0)'s lower corner
    resolution_m: float  # cell side
    ground_class: np.ndarray  # (nx, ny) int16, floor class per cell
    ground_inst: np.ndarray  # (nx, ny) int32, floor instance per cell (-1 none)
    cell_start: np.ndarray  # (nx * ny + 1,) int32, CSR offsets into the interval arrays
    iv_lo_m: np.ndarray  # (M,) float32, interval bottoms, world z
    iv_hi_m: np.ndarray  # (M,) float32, interval tops, world z
    iv_class: np.ndarray  # (M,) int16, interval class
    iv_inst: np.ndarray  # (M,) int32, interval instance (-1 none)
    block_cells: int  # coarse block side in cells
    block_top_m: np.ndarray  # (bx, by) float32, max interval top per block (-1 if empty)
    instances: tuple[Instance, ...]  # named objects, indexed by instance id
    meta: dict  # scene-specific extras (roads, lanes, rooms, priors) for agents and tasks

    @property
    def shape(self) -> tuple[int, int]:
        return self.ground_class.shape  # type: ignore[return-value]

    @property
    def size_m(self) -> tuple[float, float]:
        nx, ny = self.shape
        return nx * self.resolution_m, ny * self.resolution_m

    @property
    def top_m(self) -> float:
        """Highest interval top in the world (0 if there is none)."""
        return float(max(self.block_top_m.max(), 0.0))

    def class_id(self, name: str) -> int:
        try:
            return self.class_names.index(name)
        except ValueError:
            raise KeyError(
                f"class {name!r} is not in scene {self.scene!r}; its classes are "
                f"{list(self.class_names)}"
            ) from None

    def instance_by_name(self, name: str) -> Instance:
        for inst in self.instances:
            if inst.name == name:
                return inst
        raise KeyError(f"no instance named {name!r} in scene {self.scene!r}")

    def world_to_cell(self, xy_m: np.ndarray) -> np.ndarray:
        """(..., 2) world xy -> (..., 2) int cell indices (may lie outside the grid)."""
        return np.floor((np.asarray(xy_m) - self.origin_xy_m) / self.resolution_m).astype(np.int64)

    def cell_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """(nx,), (ny,) world x and y of the cell centres."""
        nx, ny = self.shape
        xs = self.origin_xy_m[0] + (np.arange(nx) + 0.5) * self.resolution_m
        ys = self.origin_xy_m[1] + (np.arange(ny) + 0.5) * self.resolution_m
        return xs, ys

    def occupancy_band(self, z_lo_m: float, z_hi_m: float) -> np.ndarray:
        """(nx, ny) bool: some interval overlaps the height band ``[z_lo_m, z_hi_m]``."""
        nx, ny = self.shape
        overlap = (self.iv_lo_m <= z_hi_m) & (self.iv_hi_m >= z_lo_m)
        counts = np.add.reduceat(
            np.concatenate([overlap.astype(np.int32), [0]]), self.cell_start[:-1]
        )
        n_iv = np.diff(self.cell_start)
        counts = np.where(n_iv > 0, counts, 0)
        return (counts > 0).reshape(nx, ny)

    def top_class(self) -> np.ndarray:
        """(nx, ny) int: class of the highest interval per cell, else the ground class."""
        nx, ny = self.shape
        out = self.ground_class.astype(np.int32).ravel().copy()
        n_iv = np.diff(self.cell_start)
        has = n_iv > 0
        last = self.cell_start[1:] - 1
        out[has] = self.iv_class[last[has]]
        return out.reshape(nx, ny)

    def top_height_m(self) -> np.ndarray:
        """(nx, ny) float32: highest interval top per cell (0 where there is none)."""
        nx, ny = self.shape
        out = np.zeros(nx * ny, np.float32)
        n_iv = np.diff(self.cell_start)
        has = n_iv > 0
        if self.iv_hi_m.size:
            tops = np.maximum.reduceat(
                np.concatenate([self.iv_hi_m, [0.0]]).astype(np.float32), self.cell_start[:-1]
            )
            out[has] = tops[has]
        return out.reshape(nx, ny)

    def fingerprint(self) -> str:
        """A hash of every array: equal for equal worlds, bit for bit."""
        import hashlib

        h = hashlib.sha256()
        for a in (
            self.ground_class,
            self.ground_inst,
            self.cell_start,
            self.iv_lo_m,
            self.iv_hi_m,
            self.iv_class,
            self.iv_inst,
            self.block_top_m,
        ):
            h.update(np.ascontiguousarray(a).tobytes())
        for inst in self.instances:
            h.update(f"{inst.name}|{inst.class_id}|{inst.size_m!r}|".encode())
            h.update(np.asarray(inst.position_world_m, np.float64).tobytes())
        return h.hexdigest()


class WorldBuilder:
    """Paints ground and solid intervals into a dense layered raster, then packs a ColumnWorld.

    Shapes are given in world metres; a cell is painted when its centre lies inside the shape.
    """

    def __init__(
        self,
        scene: str,
        seed: int,
        class_names: Sequence[str],
        size_xy_m: tuple[float, float],
        resolution_m: float,
        max_layers: int = 4,
        block_cells: int = 8,
        default_ground: str = "ground",
    ):
        if resolution_m <= 0:
            raise ValueError(f"resolution_m must be positive, got {resolution_m}")
        if size_xy_m[0] <= 0 or size_xy_m[1] <= 0:
            raise ValueError(f"world size must be positive, got {size_xy_m}")
        if len(set(class_names)) != len(class_names):
            raise ValueError(f"class_names has duplicates: {list(class_names)}")
        self.scene, self.seed = scene, int(seed)
        self.class_names = tuple(str(c) for c in class_names)
        self.resolution_m = float(resolution_m)
        nx = int(round(size_xy_m[0] / resolution_m))
        ny = int(round(size_xy_m[1] / resolution_m))
        self.nx, self.ny, self.block_cells = nx, ny, int(block_cells)
        self.xs = (np.arange(nx) + 0.5) * resolution_m
        self.ys = (np.arange(ny) + 0.5) * resolution_m
        self.ground_class = np.full((nx, ny), self.cid(default_ground), np.int16)
        self.ground_inst = np.full((nx, ny), -1, np.int32)
        self.count = np.zeros((nx, ny), np.int8)
        k = int(max_layers)
        self.lo = np.zeros((nx, ny, k), np.float32)
        self.hi = np.zeros((nx, ny, k), np.float32)
        self.cls = np.zeros((nx, ny, k), np.int16)
        self.inst = np.full((nx, ny, k), -1, np.int32)
        self.instances: list[Instance] = []
        self.meta: dict = {}

    def cid(self, name: str) -> int:
        try:
            return self.class_names.index(name)
        except ValueError:
            raise ValueError(
                f"scene {self.scene!r} uses class {name!r}, which its class_names "
                f"{list(self.class_names)} do not declare"
            ) from None

    def add_instance(self, name: str, cls: str, position_m: Sequence[float], size_m: float) -> int:
        iid = len(self.instances)
        pos = np.zeros(3)
        pos[: len(position_m)] = position_m
        self.instances.append(Instance(iid, name, self.cid(cls), pos, float(size_m)))
        return iid

    # -- masks ---------------------------------------------------------------------------
    def rect_slices(self, x0: float, y0: float, x1: float, y1: float) -> tuple[slice, slice]:
        """Cells whose centre lies in ``[x0, x1) x [y0, y1)`` (rectangle ``x0, y0, x1, y1``)."""
        r = self.resolution_m
        i0 = max(int(np.ceil(x0 / r - 0.5)), 0)
        i1 = min(int(np.ceil(x1 / r - 0.5)), self.nx)
        j0 = max(int(np.ceil(y0 / r - 0.5)), 0)
        j1 = min(int(np.ceil(y1 / r - 0.5)), self.ny)
        return slice(i0, max(i0, i1)), slice(j0, max(j0, j1))

    def disk_mask(self, cx: float, cy: float, radius: float) -> tuple[slice, slice, np.ndarray]:
        sx, sy = self.rect_slices(cx - radius, cy - radius, cx + radius, cy + radius)
        dx = self.xs[sx][:, None] - cx
        dy = self.ys[sy][None, :] - cy
        return sx, sy, dx * dx + dy * dy <= radius * radius

    # -- painting -------------------------------------------------------------------------
    def ground_rect(self, x0, y0, x1, y1, cls: str, inst: int = -1) -> None:
        sx, sy = self.rect_slices(x0, y0, x1, y1)
        self.ground_class[sx, sy] = self.cid(cls)
        self.ground_inst[sx, sy] = inst

    def solid_rect(self, x0, y0, x1, y1, lo_m, hi_m, cls: str, inst: int = -1) -> None:
        sx, sy = self.rect_slices(x0, y0, x1, y1)
        mask = np.ones((sx.stop - sx.start, sy.stop - sy.start), bool)
        self._solid(sx, sy, mask, lo_m, hi_m, cls, inst)

    def solid_disk(self, cx, cy, radius, lo_m, hi_m, cls: str, inst: int = -1) -> None:
        sx, sy, mask = self.disk_mask(cx, cy, radius)
        self._solid(sx, sy, mask, lo_m, hi_m, cls, inst)

    def tree(self, name: str, x_m: float, y_m: float, rng: np.random.Generator) -> int:
        """A tree at (x, y): a 0.25 m trunk to 2.2-3 m and a 2 m canopy 3-5 m deep above it.

        Draws the trunk and canopy heights from ``rng`` (two uniforms); returns the instance id.
        """
        trunk_m = rng.uniform(2.2, 3.0)
        top_m = trunk_m + rng.uniform(3.0, 5.0)
        iid = self.add_instance(name, "tree", (x_m, y_m, top_m / 2), 4.0)
        self.solid_disk(x_m, y_m, 0.25, 0.0, trunk_m, "tree", iid)
        self.solid_disk(x_m, y_m, 2.0, trunk_m, top_m, "tree", iid)
        return iid

    def _solid(self, sx, sy, mask, lo_m, hi_m, cls, inst) -> None:
        if not (0.0 <= lo_m < hi_m):
            raise ValueError(f"interval needs 0 <= lo < hi, got [{lo_m}, {hi_m}]")
        if not mask.any():
            return
        cnt = self.count[sx, sy]
        k = self.lo.shape[2]
        if int(cnt[mask].max()) >= k:
            raise ValueError(f"more than {k} height intervals in one cell (scene {self.scene})")
        ii, jj = np.nonzero(mask)
        gi, gj = ii + sx.start, jj + sy.start
        slot = cnt[ii, jj].astype(np.int64)
        self.lo[gi, gj, slot] = lo_m
        self.hi[gi, gj, slot] = hi_m
        self.cls[gi, gj, slot] = self.cid(cls)
        self.inst[gi, gj, slot] = inst
        self.count[gi, gj] += 1

    def clear_rect(self, x0, y0, x1, y1) -> None:
        """Remove every interval in the rectangle (cut a doorway, an opening)."""
        sx, sy = self.rect_slices(x0, y0, x1, y1)
        self.count[sx, sy] = 0

    def free_rect(self, x0, y0, x1, y1) -> bool:
        sx, sy = self.rect_slices(x0, y0, x1, y1)
        return not bool(self.count[sx, sy].any())

    # -- packing --------------------------------------------------------------------------
    def build(self) -> ColumnWorld:
        nx, ny, k = self.lo.shape
        valid = np.arange(k)[None, None, :] < self.count[:, :, None]
        # sort each cell's intervals by lo (invalid slots last)
        key = np.where(valid, self.lo, np.inf)
        order = np.argsort(key, axis=2, kind="stable")
        lo = np.take_along_axis(self.lo, order, 2)[valid]
        hi = np.take_along_axis(self.hi, order, 2)[valid]
        cls = np.take_along_axis(self.cls, order, 2)[valid]
        inst = np.take_along_axis(self.inst, order, 2)[valid]
        counts = self.count.astype(np.int64).ravel()
        cell_start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
        b = self.block_cells
        bx, by = -(-nx // b), -(-ny // b)
        top = np.where(valid, self.hi, -1.0).max(axis=2)
        pad = np.full((bx * b, by * b), -1.0, np.float32)
        pad[:nx, :ny] = top
        block_top = pad.reshape(bx, b, by, b).max(axis=(1, 3)).astype(np.float32)
        return ColumnWorld(
            scene=self.scene,
            seed=self.seed,
            class_names=self.class_names,
            origin_xy_m=np.zeros(2),
            resolution_m=self.resolution_m,
            ground_class=self.ground_class.copy(),
            ground_inst=self.ground_inst.copy(),
            cell_start=cell_start,
            iv_lo_m=np.ascontiguousarray(lo, np.float32),
            iv_hi_m=np.ascontiguousarray(hi, np.float32),
            iv_class=np.ascontiguousarray(cls, np.int16),
            iv_inst=np.ascontiguousarray(inst, np.int32),
            block_cells=b,
            block_top_m=block_top,
            instances=tuple(self.instances),
            meta=self.meta,
        )
