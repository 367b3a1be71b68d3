"""Persistent task probability maps: one GMM layer per search target, saved after every success.

The paper's task probability map has one GMM per search target ("each GMM corresponding to the
historical positions of a specific search target"): a layer is keyed by the target's name as
tasks name it (``vehicle-17``, ``A-105``), so a task for another vehicle finds no layer and
tours the semantic map's labelled regions (Eq. (2)) instead of the old vehicle's place (Eq. (1)).

:class:`TaskMapStore` is the host-side shell around :mod:`get_jax.memory.gmm`: it validates
inputs, keeps one layer per target (stacked along a leading axis, in the order the targets
were first found), runs the jitted kernels, and saves the whole map after every change with
:func:`get_jax.io.atomic_write_bytes` (temporary file, fsync, rename), so a crash leaves either
the previous file or the new one.

Replaceable kernels (keys of :data:`KERNEL_NAMES`; e.g. an export bundle's, see
``get_jax.runtime.bundle``), each with the signature of the jitted entry it replaces:
``gmm_log_density`` (``gmm.log_density_jit``), ``gmm_add_observation``
(``gmm.add_observation_jit``), ``gmm_searched_components`` (``gmm.searched_components_jit``)
and ``gmm_fade`` (``gmm.fade_jit``); an absent key keeps the in-process kernel.

File format (JSON, UTF-8)::

    {"schema": "get_jax.task_maps", "schema_version": 2,
     "spec": {"capacity": M, "dim": k, "overflow": ..., "merge_rule": ...},
     "targets": {"<name>": {"weight": [M], "mean_m": [M][k], "cov_m2": [M][k][k],
                            "valid": [M], "n_updates": int, "n_overflow": int}, ...},
     "sha256": "<hex digest of the canonical JSON of every other key>"}

Every float32 value round-trips exactly (JSON holds its float64 expansion). Loading checks the
schema and version, the checksum, the spec, and every layer (:func:`gmm.check_gmm`); any problem
raises :class:`TaskMapFileError` naming the file and the problem. Version 1 files (layers under
``"classes"``, keyed by class name) load with their layers kept under those names: nothing is
lost, and no task names a class, so they are not toured; the next save writes version 2.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from get_jax.io import atomic_write_bytes
from get_jax.memory import gmm as G

SCHEMA = "get_jax.task_maps"
SCHEMA_VERSION = 2
_LAYERS_KEY = {1: "classes", 2: "targets"}  # where each version keeps its layers
_LAYER_KEYS = ("weight", "mean_m", "cov_m2", "valid", "n_updates", "n_overflow")
# the replaceable kernels (module docstring) and the jitted entries they replace
_IN_PROCESS = {
    "gmm_log_density": G.log_density_jit,
    "gmm_add_observation": G.add_observation_jit,
    "gmm_searched_components": G.searched_components_jit,
    "gmm_fade": G.fade_jit,
}
KERNEL_NAMES = tuple(_IN_PROCESS)

log = logging.getLogger(__name__)


class TaskMapFileError(ValueError):
    """A task-map file that cannot be loaded: corrupt, truncated, or of another schema."""


@dataclasses.dataclass(frozen=True)
class TaskMaps:
    """A snapshot of every layer (host-side value)."""

    spec: G.GMMSpec
    target_names: tuple[str, ...]  # layer l holds target target_names[l]
    layers: G.GMM  # stacked: weight (L, M), mean_m (L, M, k), ...; L = len(target_names)


def _canonical(body: Mapping[str, Any]) -> bytes:
    return json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()


def encode(maps: TaskMaps) -> bytes:
    """Serialise ``maps`` to the file format (bytes)."""
    targets = {}
    for i, name in enumerate(maps.target_names):
        layer = jax.tree.map(lambda a, i=i: np.asarray(a[i]), maps.layers)
        valid = layer.valid.astype(bool)
        eye = np.broadcast_to(np.eye(maps.spec.dim, dtype=np.float32), layer.cov_m2.shape)
        targets[name] = {  # invalid slots are written as (0, 0, I): stale values never persist
            "weight": np.where(valid, layer.weight, 0).astype(np.float32).tolist(),
            "mean_m": np.where(valid[:, None], layer.mean_m, 0).astype(np.float32).tolist(),
            "cov_m2": np.where(valid[:, None, None], layer.cov_m2, eye).astype(np.float32).tolist(),
            "valid": valid.tolist(),
            "n_updates": int(layer.n_updates),
            "n_overflow": int(layer.n_overflow),
        }
    body = {
        "schema": SCHEMA,
        "schema_version": SCHEMA_VERSION,
        "spec": dataclasses.asdict(maps.spec),
        "targets": targets,
    }
    digest = hashlib.sha256(_canonical(body)).hexdigest()
    return json.dumps({**body, "sha256": digest}, indent=1, allow_nan=False).encode()


def decode(data: bytes, source: str = "<bytes>", spec: G.GMMSpec | None = None) -> TaskMaps:
    """Parse and validate the file format. ``spec``, if given, must equal the stored one."""

    def fail(problem: str) -> TaskMapFileError:
        return TaskMapFileError(f"task-map file {source}: {problem}")

    if not data:
        raise fail("file is empty")
    try:
        doc = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise fail(f"not valid JSON (truncated or corrupt): {e}") from None
    if not isinstance(doc, dict):
        raise fail("top level is not a JSON object")
    if doc.get("schema") != SCHEMA:
        raise fail(f"schema is {doc.get('schema')!r}, expected {SCHEMA!r}")
    version = doc.get("schema_version")
    if version not in _LAYERS_KEY:
        newer = isinstance(version, int) and version > SCHEMA_VERSION
        hint = " (written by a newer get_jax)" if newer else ""
        raise fail(f"schema_version {version!r} is not supported{hint}; expected "
                   f"{sorted(_LAYERS_KEY)}")  # fmt: skip
    key = _LAYERS_KEY[version]
    missing = {"spec", key, "sha256"} - doc.keys()
    if missing:
        raise fail(f"missing keys {sorted(missing)}")
    body = {k: v for k, v in doc.items() if k != "sha256"}
    try:
        digest = hashlib.sha256(_canonical(body)).hexdigest()
    except ValueError as e:
        raise fail(f"unreadable content: {e}") from None
    if digest != doc["sha256"]:
        raise fail("checksum mismatch: the content was altered or corrupted")
    try:
        stored = G.GMMSpec(**doc["spec"])
    except (TypeError, ValueError) as e:
        raise fail(f"bad spec {doc['spec']!r}: {e}") from None
    if spec is not None and stored != spec:
        raise fail(f"stored spec {stored} differs from the configured {spec}")
    entries = doc[key]
    if not isinstance(entries, dict):
        raise fail(f"{key!r} is not an object")
    layers = []
    for name, entry in entries.items():
        if not isinstance(entry, dict) or set(entry) != set(_LAYER_KEYS):
            raise fail(f"target {name!r}: expected keys {sorted(_LAYER_KEYS)}")
        try:
            layer = G.GMM(
                weight=np.asarray(entry["weight"], np.float32),
                mean_m=np.asarray(entry["mean_m"], np.float32),
                cov_m2=np.asarray(entry["cov_m2"], np.float32),
                valid=np.asarray(entry["valid"], bool),
                n_updates=np.asarray(entry["n_updates"], np.int32),
                n_overflow=np.asarray(entry["n_overflow"], np.int32),
            )
        except (TypeError, ValueError) as e:
            raise fail(f"target {name!r}: malformed arrays: {e}") from None
        try:
            G.check_gmm(stored, layer, where=f"target {name!r}")
        except ValueError as e:
            raise fail(str(e)) from None
        layers.append(layer)
    return TaskMaps(spec=stored, target_names=tuple(entries), layers=_stack(stored, layers))


def _stack(spec: G.GMMSpec, layers: list[G.GMM]) -> G.GMM:
    if not layers:
        return G.empty(spec, n_layers=0)
    return jax.tree.map(lambda *a: jnp.stack([jnp.asarray(x) for x in a]), *layers)


def save_task_maps(path: str | os.PathLike[str], maps: TaskMaps) -> Path:
    """Write ``maps`` to ``path`` atomically (the previous file survives any failure)."""
    return atomic_write_bytes(path, encode(maps))


def load_task_maps(path: str | os.PathLike[str], spec: G.GMMSpec | None = None) -> TaskMaps:
    """Read and validate a task-map file; raises :class:`TaskMapFileError` naming the file."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as e:
        raise TaskMapFileError(f"task-map file {path}: cannot read: {e}") from None
    return decode(data, str(path), spec)


class TaskMapStore:
    """Task probability maps keyed by target name; saves after every change when ``path`` is set.

    ``TaskMapStore(spec, params, path)`` loads ``path`` if it exists (refusing a corrupt file
    with :class:`TaskMapFileError` rather than starting over silently), else starts empty.
    ``kernels`` replaces the GMM kernels (module docstring; :meth:`use_kernels`).
    """

    def __init__(
        self,
        spec: G.GMMSpec,
        params: G.GMMParams,
        path: str | os.PathLike[str] | None = None,
        kernels: Mapping[str, Callable] | None = None,
    ):
        params.check()
        self.spec = spec
        self.params = params
        self.path = Path(path) if path is not None else None
        self.kernels: dict[str, Callable] = dict(_IN_PROCESS)
        self.use_kernels(kernels)
        self._names: list[str] = []
        self._layers = G.empty(spec, n_layers=0)
        if self.path is not None and self.path.exists():
            maps = load_task_maps(self.path, spec)
            self._names = list(maps.target_names)
            self._layers = maps.layers

    @classmethod
    def from_config(
        cls, cfg: Mapping[str, Any], kernels: Mapping[str, Callable] | None = None
    ) -> TaskMapStore:
        """From the ``memory`` config group: ``spec``, ``params`` and ``path`` (may be null)."""
        return cls(G.GMMSpec(**cfg["spec"]), G.GMMParams(**cfg["params"]), cfg.get("path"), kernels)

    def use_kernels(self, kernels: Mapping[str, Callable] | None) -> None:
        """Run the keys of :data:`KERNEL_NAMES` in ``kernels`` (other keys, e.g. the rest of a
        bundle's kernels, are ignored) instead of the current ones."""
        for name in KERNEL_NAMES:
            if kernels is not None and kernels.get(name) is not None:
                self.kernels[name] = kernels[name]

    # ------------------------------------------------------------------ queries
    @property
    def target_names(self) -> tuple[str, ...]:
        return tuple(self._names)

    def __contains__(self, target: str) -> bool:
        return target in self._names

    def snapshot(self) -> TaskMaps:
        """All layers, stacked (for vmapped kernels)."""
        return TaskMaps(self.spec, self.target_names, self._layers)

    def layer(self, target: str) -> G.GMM | None:
        """The layer of ``target``, or ``None`` if it was never found."""
        if target not in self._names:
            return None
        i = self._names.index(target)
        return jax.tree.map(lambda a: a[i], self._layers)

    def components(self, target: str) -> tuple[np.ndarray, np.ndarray]:
        """Valid components of a target as TSP targets: ``(means (m, k), weights (m,))``.

        Heaviest first; empty arrays when the target has no layer.
        """
        layer = self.layer(target)
        if layer is None:
            return np.zeros((0, self.spec.dim), np.float32), np.zeros((0,), np.float32)
        valid = np.asarray(layer.valid)
        w = np.asarray(layer.weight)[valid]
        order = np.argsort(-w, kind="stable")
        return np.asarray(layer.mean_m)[valid][order], w[order]

    def log_density(self, target: str, points_m: np.ndarray) -> np.ndarray:
        """(N,) log p(x) of ``points_m`` (N, k) under a target's layer (``-inf`` if none)."""
        pts = self._points(points_m, "points_m")
        layer = self.layer(target)
        if layer is None:
            return np.full(pts.shape[0], -np.inf, np.float32)
        return np.asarray(self.kernels["gmm_log_density"](layer, jnp.asarray(pts)))

    # ------------------------------------------------------------------ updates
    def record_success(self, target: str, position_m: np.ndarray, size_m: float) -> G.GMM:
        """Target ``target`` was found at ``position_m`` (k,): update, then save."""
        self._check_name(target)
        p = np.asarray(position_m, np.float64)
        if p.shape != (self.spec.dim,) or not np.all(np.isfinite(p)):
            raise ValueError(
                f"position_m must be {self.spec.dim} finite numbers, got {position_m!r}"
            )
        if not (np.isfinite(size_m) and size_m >= 0):
            raise ValueError(f"size_m must be finite and >= 0, got {size_m!r}")
        names, layers = list(self._names), self._layers
        if target not in names:
            names.append(target)
            layers = jax.tree.map(
                lambda a, b: jnp.concatenate([a, b[None]]), layers, G.empty(self.spec)
            )
        i = names.index(target)
        old = jax.tree.map(lambda a: a[i], layers)
        new = self.kernels["gmm_add_observation"](
            self.spec, self.params, old, jnp.asarray(p, jnp.float32), jnp.float32(size_m)
        )
        if int(new.n_overflow) > int(old.n_overflow):
            rule = self.spec.overflow.replace("_", " ")
            log.warning(
                "task map %r is full (%d components): %s (overflow #%d)",
                target,
                self.spec.capacity,
                rule,
                int(new.n_overflow),
            )
        self._commit(names, layers, i, new)
        return new

    def record_empty_search(self, target: str, points_m: np.ndarray, radius_m: float) -> np.ndarray:
        """Fade the components of ``target`` within ``radius_m`` of the searched points.

        Returns the (M,) bool mask of faded components (all False when the target is unknown).
        Saves when anything changed.
        """
        pts = self._points(points_m, "points_m", finite=False)  # NaN rows are ignored
        if not (np.isfinite(radius_m) and radius_m >= 0):
            raise ValueError(f"radius_m must be finite and >= 0, got {radius_m!r}")
        if target not in self._names:
            return np.zeros(self.spec.capacity, bool)
        i = self._names.index(target)
        old = jax.tree.map(lambda a: a[i], self._layers)
        searched = self.kernels["gmm_searched_components"](
            old, jnp.asarray(pts), jnp.float32(radius_m)
        )
        mask = np.asarray(searched)
        if mask.any():
            faded = self.kernels["gmm_fade"](self.spec, self.params, old, searched)
            self._commit(list(self._names), self._layers, i, faded)
        return mask

    def save(self) -> Path | None:
        """Write the maps to ``path`` (atomic); ``None`` without a path."""
        if self.path is None:
            return None
        return save_task_maps(self.path, self.snapshot())

    # ------------------------------------------------------------------ helpers
    def _commit(self, names: list[str], layers: G.GMM, i: int, layer: G.GMM) -> None:
        G.check_gmm(self.spec, layer, where=f"task map {names[i]!r} after update")
        layers = jax.tree.map(lambda a, b: a.at[i].set(b), layers, layer)
        if self.path is not None:  # save first: after a failed save memory still equals the file
            save_task_maps(self.path, TaskMaps(self.spec, tuple(names), layers))
        self._names, self._layers = names, layers

    def _points(self, points_m: np.ndarray, name: str, finite: bool = True) -> np.ndarray:
        pts = np.asarray(points_m, np.float32)
        if pts.ndim != 2 or pts.shape[1] != self.spec.dim:
            raise ValueError(f"{name} must have shape (N, {self.spec.dim}), got {pts.shape}")
        if finite and not np.all(np.isfinite(pts)):
            raise ValueError(f"{name} has non-finite values")
        return pts

    @staticmethod
    def _check_name(target: str) -> None:
        if not isinstance(target, str) or not target:
            raise ValueError(f"target must be a non-empty string, got {target!r}")
