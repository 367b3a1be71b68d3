"""Persistent task probability maps: GMM layers keyed by class name, saved after every success.

:class:`TaskMapStore` is the host-side shell around :mod:`get_jax.memory.gmm`: it validates
inputs, keeps one layer per target class (stacked along a leading axis, in the order the classes
were first seen), runs the jitted kernels, and saves the whole map after every change with
:func:`get_jax.io.atomic_write_bytes` (temporary file, fsync, rename), so a crash leaves either
the previous file or the new one.

File format (JSON, UTF-8)::

    {"schema": "get_jax.task_maps", "schema_version": 1,
     "spec": {"capacity": M, "dim": k, "overflow": ..., "merge_rule": ...},
     "classes": {"<name>": {"weight": [M], "mean_m": [M][k], "cov_m2": [M][k][k],
                            "valid": [M], "n_updates": int, "n_overflow": int}, ...},
     "sha256": "<hex digest of the canonical JSON of every other key>"}

Every float32 value round-trips exactly (JSON holds its float64 expansion). Loading checks the
schema and version, the checksum, the spec, and every layer (:func:`gmm.check_gmm`); any problem
raises :class:`TaskMapFileError` naming the file and the problem.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from get_jax.io import atomic_write_bytes
from get_jax.memory import gmm as G

SCHEMA = "get_jax.task_maps"
SCHEMA_VERSION = 1
_LAYER_KEYS = ("weight", "mean_m", "cov_m2", "valid", "n_updates", "n_overflow")

log = logging.getLogger(__name__)


class TaskMapFileError(ValueError):
    """A task-map file that cannot be loaded: corrupt, truncated, or of another schema."""


@dataclasses.dataclass(frozen=True)
class TaskMaps:
    """A snapshot of every layer (host-side value)."""

    spec: G.GMMSpec
    class_names: tuple[str, ...]  # layer l holds class class_names[l]
    layers: G.GMM  # stacked: weight (L, M), mean_m (L, M, k), ...; L = len(class_names)


def _canonical(body: Mapping[str, Any]) -> bytes:
    return json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()


def encode(maps: TaskMaps) -> bytes:
    """Serialise ``maps`` to the file format (bytes)."""
    classes = {}
    for i, name in enumerate(maps.class_names):
        layer = jax.tree.map(lambda a, i=i: np.asarray(a[i]), maps.layers)
        valid = layer.valid.astype(bool)
        eye = np.broadcast_to(np.eye(maps.spec.dim, dtype=np.float32), layer.cov_m2.shape)
        classes[name] = {  # invalid slots are written as (0, 0, I): stale values never persist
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
        "classes": classes,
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
    if version != SCHEMA_VERSION:
        newer = isinstance(version, int) and version > SCHEMA_VERSION
        hint = " (written by a newer get_jax)" if newer else ""
        raise fail(f"schema_version {version!r} is not supported{hint}; expected {SCHEMA_VERSION}")
    missing = {"spec", "classes", "sha256"} - doc.keys()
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
    classes = doc["classes"]
    if not isinstance(classes, dict):
        raise fail("'classes' is not an object")
    layers = []
    for name, entry in classes.items():
        if not isinstance(entry, dict) or set(entry) != set(_LAYER_KEYS):
            raise fail(f"class {name!r}: expected keys {sorted(_LAYER_KEYS)}")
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
            raise fail(f"class {name!r}: malformed arrays: {e}") from None
        try:
            G.check_gmm(stored, layer, where=f"class {name!r}")
        except ValueError as e:
            raise fail(str(e)) from None
        layers.append(layer)
    return TaskMaps(spec=stored, class_names=tuple(classes), layers=_stack(stored, layers))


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
    """Task probability maps keyed by class name; saves after every change when ``path`` is set.

    ``TaskMapStore(spec, params, path)`` loads ``path`` if it exists (refusing a corrupt file
    with :class:`TaskMapFileError` rather than starting over silently), else starts empty.
    """

    def __init__(
        self,
        spec: G.GMMSpec,
        params: G.GMMParams,
        path: str | os.PathLike[str] | None = None,
    ):
        params.check()
        self.spec = spec
        self.params = params
        self.path = Path(path) if path is not None else None
        self._names: list[str] = []
        self._layers = G.empty(spec, n_layers=0)
        if self.path is not None and self.path.exists():
            maps = load_task_maps(self.path, spec)
            self._names = list(maps.class_names)
            self._layers = maps.layers

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> TaskMapStore:
        """From the ``memory`` config group: ``spec``, ``params`` and ``path`` (may be null)."""
        return cls(G.GMMSpec(**cfg["spec"]), G.GMMParams(**cfg["params"]), cfg.get("path"))

    # ------------------------------------------------------------------ queries
    @property
    def class_names(self) -> tuple[str, ...]:
        return tuple(self._names)

    def __contains__(self, class_name: str) -> bool:
        return class_name in self._names

    def snapshot(self) -> TaskMaps:
        """All layers, stacked (for vmapped kernels)."""
        return TaskMaps(self.spec, self.class_names, self._layers)

    def layer(self, class_name: str) -> G.GMM | None:
        """The layer of ``class_name``, or ``None`` if it was never found."""
        if class_name not in self._names:
            return None
        i = self._names.index(class_name)
        return jax.tree.map(lambda a: a[i], self._layers)

    def targets(self, class_name: str) -> tuple[np.ndarray, np.ndarray]:
        """Valid components of a class as TSP targets: ``(means (m, k), weights (m,))``.

        Heaviest first; empty arrays when the class has no layer.
        """
        layer = self.layer(class_name)
        if layer is None:
            return np.zeros((0, self.spec.dim), np.float32), np.zeros((0,), np.float32)
        valid = np.asarray(layer.valid)
        w = np.asarray(layer.weight)[valid]
        order = np.argsort(-w, kind="stable")
        return np.asarray(layer.mean_m)[valid][order], w[order]

    def log_density(self, class_name: str, points_m: np.ndarray) -> np.ndarray:
        """(N,) log p(x) of ``points_m`` (N, k) under a class's layer (``-inf`` if none)."""
        pts = self._points(points_m, "points_m")
        layer = self.layer(class_name)
        if layer is None:
            return np.full(pts.shape[0], -np.inf, np.float32)
        return np.asarray(G.log_density_jit(layer, jnp.asarray(pts)))

    # ------------------------------------------------------------------ updates
    def record_success(self, class_name: str, position_m: np.ndarray, size_m: float) -> G.GMM:
        """The target of ``class_name`` was found at ``position_m`` (k,): update, then save."""
        self._check_name(class_name)
        p = np.asarray(position_m, np.float64)
        if p.shape != (self.spec.dim,) or not np.all(np.isfinite(p)):
            raise ValueError(
                f"position_m must be {self.spec.dim} finite numbers, got {position_m!r}"
            )
        if not (np.isfinite(size_m) and size_m >= 0):
            raise ValueError(f"size_m must be finite and >= 0, got {size_m!r}")
        names, layers = list(self._names), self._layers
        if class_name not in names:
            names.append(class_name)
            layers = jax.tree.map(
                lambda a, b: jnp.concatenate([a, b[None]]), layers, G.empty(self.spec)
            )
        i = names.index(class_name)
        old = jax.tree.map(lambda a: a[i], layers)
        new = G.add_observation_jit(
            self.spec, self.params, old, jnp.asarray(p, jnp.float32), jnp.float32(size_m)
        )
        if int(new.n_overflow) > int(old.n_overflow):
            rule = self.spec.overflow.replace("_", " ")
            log.warning(
                "task map %r is full (%d components): %s (overflow #%d)",
                class_name,
                self.spec.capacity,
                rule,
                int(new.n_overflow),
            )
        self._commit(names, layers, i, new)
        return new

    def record_empty_search(
        self, class_name: str, points_m: np.ndarray, radius_m: float
    ) -> np.ndarray:
        """Fade the components of ``class_name`` within ``radius_m`` of the searched points.

        Returns the (M,) bool mask of faded components (all False when the class is unknown).
        Saves when anything changed.
        """
        pts = self._points(points_m, "points_m", finite=False)  # NaN rows are ignored
        if not (np.isfinite(radius_m) and radius_m >= 0):
            raise ValueError(f"radius_m must be finite and >= 0, got {radius_m!r}")
        if class_name not in self._names:
            return np.zeros(self.spec.capacity, bool)
        i = self._names.index(class_name)
        old = jax.tree.map(lambda a: a[i], self._layers)
        searched = G.searched_components_jit(old, jnp.asarray(pts), jnp.float32(radius_m))
        mask = np.asarray(searched)
        if mask.any():
            faded = G.fade_jit(self.spec, self.params, old, searched)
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
    def _check_name(class_name: str) -> None:
        if not isinstance(class_name, str) or not class_name:
            raise ValueError(f"class_name must be a non-empty string, got {class_name!r}")
