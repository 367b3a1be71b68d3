"""Save and load the semantic octomap (host code).

File layout (little-endian)::

    b"GJOCTOMAP\\n"            magic
    uint32 version            FORMAT_VERSION
    uint64 header_len         then the UTF-8 JSON header (spec, params, array table, nbytes)
    raw arrays                top index, the pages in use, the used pool slots only, the
                              free-slot stack, scalars
    uint32 crc32              over everything before it

Only pool slots and index pages in use are stored; free slots and pages are canonical (NaN
log-odds, zero classes, all-UNKNOWN pages, as the insert leaves them), so a load rebuilds the
state bit for bit.

**Loading never returns a corrupted map.** :func:`load` / :func:`decode_map` raise
:class:`OctoMapFileError`, naming the file and what is wrong, for a missing, truncated, corrupt
(checksum) or foreign file, another format version, and for a header that contradicts itself or
the payload even when the checksum is valid (a file written by other code, or edited): the header
must be JSON with exactly ``spec``, ``params``, ``arrays`` and ``nbytes``; ``spec`` and ``params``
must build :class:`OctoMapSpec` / :class:`OctoMapParams` with values of the right types; the
array table must list each array once with the dtype and shape the spec implies (``top_index``:
``spec.n_superblocks``; ``pages``: at most ``spec.pool_pages`` rows of 512; ``log_odds``,
``class_logodds``, ``block_key``: one row per entry of ``used_slots``; ``free_slots``:
``capacity_blocks``; scalars: ``()``), stored back to back from offset 0 and filling ``nbytes`` =
the payload exactly. The arrays must then agree with each other: ``n_pages`` = the rows of
``pages``; ``top_index`` entries ``NO_PAGE`` or a page, each page held by exactly one
superblock; page entries a pool slot, ``UNKNOWN_BLOCK`` or ``PRUNED_BLOCK``, and
``UNKNOWN_BLOCK`` for the blocks past the extent; ``used_slots`` strictly increasing slot numbers
below ``capacity_blocks``; every used slot's ``block_key`` a block whose index entry points back
to it, and no other entry >= 0; ``n_free`` = ``capacity_blocks`` - the used slots, and
``free_slots[:n_free]`` exactly the slots not used; ``n_scans`` >= 0. The error text names the
field, e.g. ``map.gjo: inconsistent header: arrays[log_odds].shape: [12, 512],
want [458, 512] (one row per used slot)`` or ``map.gjo: inconsistent arrays: n_free: 7, want
capacity 2048 - 458 used = 1590``.

**Saving** is atomic (:func:`get_jax.io.atomic_write_bytes`: temporary file, fsync, rename): a
failed or killed save leaves the previous file intact, and the temporary file a killed save
leaves behind is removed by the next save to the same path (``get_jax.io`` docstring).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import struct
import zlib
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from get_jax.io import atomic_write_bytes
from get_jax.mapping.octomap import (
    BLOCK_VOXELS,
    NO_PAGE,
    PAGE_BLOCKS,
    PRUNED_BLOCK,
    UNKNOWN_BLOCK,
    OctoMapParams,
    OctoMapSpec,
    OctoMapState,
    init_state,
    page_blocks,
    page_entries,
)

MAGIC = b"GJOCTOMAP\n"
FORMAT_VERSION = 2  # 2: two-level index (top_index, pages, n_pages); 1: dense index

_SLOT_ARRAYS = ("log_odds", "class_logodds", "block_key")  # stored for the used slots only
_ARRAYS = (
    "top_index",
    "pages",
    "n_pages",
    "used_slots",
    *_SLOT_ARRAYS,
    "free_slots",
    "n_free",
    "error",
    "n_scans",
    "pruned_log_odds",
)
_TUPLES = {"origin_m", "extent_m", "window_blocks", "buckets"}


class OctoMapFileError(ValueError):
    """An octomap file is unreadable: missing, truncated, corrupt, foreign, of another version,
    or with a header that contradicts itself or its payload."""


def _spec_to_json(spec: OctoMapSpec) -> dict:
    return {f.name: getattr(spec, f.name) for f in dataclasses.fields(spec)}


def encode_map(spec: OctoMapSpec, params: OctoMapParams, state: OctoMapState) -> bytes:
    """The file's bytes for a map."""
    block_key = np.asarray(state.block_key)
    used = np.flatnonzero(block_key[:, 0] >= 0).astype(np.int32)
    arrays = {
        "top_index": np.asarray(state.top_index),
        "pages": np.asarray(state.pages)[: int(state.n_pages)],
        "n_pages": np.asarray(state.n_pages),
        "used_slots": used,
        "log_odds": np.asarray(state.log_odds)[used],
        "class_logodds": np.asarray(state.class_logodds)[used],
        "block_key": block_key[used],
        "free_slots": np.asarray(state.free_slots),
        "n_free": np.asarray(state.n_free),
        "error": np.asarray(state.error),
        "n_scans": np.asarray(state.n_scans),
        "pruned_log_odds": np.asarray(state.pruned_log_odds),
    }
    table, blobs, offset = [], [], 0
    for name, a in arrays.items():
        a = np.array(a, order="C")  # (ascontiguousarray would turn 0-d into 1-d)
        table.append({"name": name, "dtype": a.dtype.str, "shape": list(a.shape), "offset": offset})
        blobs.append(a.tobytes())
        offset += a.nbytes
    params_json = {
        f.name: np.asarray(getattr(params, f.name)).item() for f in dataclasses.fields(params)
    }
    header = json.dumps(
        {"spec": _spec_to_json(spec), "params": params_json, "arrays": table, "nbytes": offset}
    ).encode("utf-8")
    body = MAGIC + struct.pack("<IQ", FORMAT_VERSION, len(header)) + header + b"".join(blobs)
    return body + struct.pack("<I", zlib.crc32(body))


def save(
    path: str | os.PathLike[str], spec: OctoMapSpec, params: OctoMapParams, state: OctoMapState
) -> Path:
    """Write the map to ``path`` atomically (temporary file, fsync, rename; module docstring)."""
    return atomic_write_bytes(path, encode_map(spec, params, state))


class _Bad(Exception):
    """An inconsistency: the field, why, and whether the header or the arrays' values."""

    def __init__(self, field: str, why: str, what: str = "header") -> None:
        super().__init__(field, why)
        self.field, self.why, self.what = field, why, what


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v: Any) -> bool:
    return (_is_int(v) or isinstance(v, float)) and math.isfinite(v)


def _check_value(field: str, value: Any, default: Any) -> Any:
    """``value`` converted like the dataclass default ``default`` (JSON lists -> tuples)."""
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise _Bad(field, f"{value!r} is not a boolean")
        return value
    if isinstance(default, int):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if not _is_int(value):
            raise _Bad(field, f"{value!r} is not an integer")
        return value
    if isinstance(default, float):
        if not _is_number(value):
            raise _Bad(field, f"{value!r} is not a finite number")
        return float(value)
    if isinstance(default, tuple):
        if not isinstance(value, list) or not value:
            raise _Bad(field, f"{value!r} is not a non-empty list")
        if field != "spec.buckets" and len(value) != len(default):
            raise _Bad(field, f"has {len(value)} entries, want {len(default)}")
        return tuple(_check_value(f"{field}[{i}]", v, default[0]) for i, v in enumerate(value))
    return tuple(value) if isinstance(value, list) else value  # no default to check against


def _build(cls: type, field: str, d: Any) -> Any:
    if not isinstance(d, dict):
        raise _Bad(field, f"is {type(d).__name__}, want an object")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    if set(d) != set(fields):
        missing, extra = sorted(set(fields) - set(d)), sorted(set(d) - set(fields))
        raise _Bad(field, f"keys differ from {cls.__name__}: missing {missing}, unknown {extra}")
    kw = {k: _check_value(f"{field}.{k}", d[k], fields[k].default) for k in fields}
    try:
        return cls(**kw)
    except (ValueError, TypeError) as exc:
        raise _Bad(field, str(exc)) from exc


def _check_spec(spec: OctoMapSpec) -> None:
    if spec.capacity_blocks < 1:
        raise _Bad("spec.capacity_blocks", f"{spec.capacity_blocks} is not >= 1")
    if spec.capacity_pages < 1:
        raise _Bad("spec.capacity_pages", f"{spec.capacity_pages} is not >= 1")
    if not all(e > 0 for e in spec.extent_m):
        raise _Bad("spec.extent_m", f"{list(spec.extent_m)} is not positive")


def _rows(by_name: dict, name: str, ndim: int, want: str, cap: int, what: str) -> int:
    """The leading size of array ``name``'s stored shape, checked: ``ndim`` dimensions and at
    most ``cap`` rows."""
    shape = by_name[name]["shape"]
    if len(shape) != ndim:
        raise _Bad(f"arrays[{name}].shape", f"{shape}, want {want}")
    if shape[0] > cap:
        raise _Bad(f"arrays[{name}].shape", f"{shape[0]} {what} ({cap})")
    return shape[0]


def _expected(
    spec: OctoMapSpec, n_used: int, n_pages: int
) -> dict[str, tuple[np.dtype, tuple[int, ...]]]:
    """dtype and shape of each stored array (the state's, the slot arrays cut to ``n_used``,
    the pages to ``n_pages``)."""
    full = jax.eval_shape(lambda: init_state(spec))
    out = {}
    for name in _ARRAYS:
        if name == "used_slots":
            out[name] = (np.dtype(np.int32), (n_used,))
            continue
        s = getattr(full, name)
        shape = tuple(s.shape)
        if name in _SLOT_ARRAYS:
            shape = (n_used, *shape[1:])
        if name == "pages":
            shape = (n_pages, *shape[1:])
        out[name] = (np.dtype(s.dtype), shape)
    return out


def _array_table(header: dict, spec: OctoMapSpec, payload: bytes) -> dict[str, np.ndarray]:
    nbytes = header["nbytes"]
    if not _is_int(nbytes) or nbytes != len(payload):
        raise _Bad("nbytes", f"{nbytes!r}, but the payload holds {len(payload)} bytes")
    table = header["arrays"]
    if not isinstance(table, list) or not all(isinstance(t, dict) for t in table):
        raise _Bad("arrays", "is not a list of objects")
    names = [t.get("name") for t in table]
    if sorted(map(str, names)) != sorted(_ARRAYS) or len(names) != len(_ARRAYS):
        raise _Bad("arrays", f"names {names}, want each of {list(_ARRAYS)} once")
    by_name = {t["name"]: t for t in table}
    for t in table:
        if set(t) != {"name", "dtype", "shape", "offset"}:
            raise _Bad(f"arrays[{t['name']}]", f"keys {sorted(t)}, want dtype, name, offset, shape")
        shape = t["shape"]
        if not isinstance(shape, list) or not all(_is_int(n) and n >= 0 for n in shape):
            raise _Bad(f"arrays[{t['name']}].shape", f"{shape!r} is not a list of sizes >= 0")
    n_used = _rows(by_name, "used_slots", 1, "[n_used]", spec.capacity_blocks,
                   "used slots, more than spec.capacity_blocks")  # fmt: skip
    n_pages = _rows(by_name, "pages", 2, f"[n_pages, {PAGE_BLOCKS}]", spec.pool_pages,
                    "pages, more than the pool's spec.pool_pages")  # fmt: skip
    want = _expected(spec, n_used, n_pages)
    offset = 0
    out = {}
    for t in table:
        name = t["name"]
        dtype, shape = want[name]
        stored = dtype.newbyteorder("<")  # the file is little-endian
        if t["dtype"] != stored.str:
            raise _Bad(f"arrays[{name}].dtype", f"{t['dtype']!r}, want {stored.str!r}")
        if tuple(t["shape"]) != shape:
            why = {
                "top_index": "spec.n_superblocks",
                "pages": "one row per page in use",
                "free_slots": "spec.capacity_blocks",
            }.get(name, "one row per used slot" if name in _SLOT_ARRAYS else "a scalar")
            raise _Bad(f"arrays[{name}].shape", f"{t['shape']}, want {list(shape)} ({why})")
        if t["offset"] != offset:
            raise _Bad(
                f"arrays[{name}].offset",
                f"{t['offset']!r}, want {offset} (arrays stored back to back in table order)",
            )
        n = math.prod(shape) * dtype.itemsize
        if offset + n > len(payload):
            raise _Bad(f"arrays[{name}]", f"ends at byte {offset + n}, past nbytes {len(payload)}")
        raw = np.frombuffer(payload, stored, count=math.prod(shape), offset=offset)
        out[name] = raw.astype(dtype, copy=False).reshape(shape)
        offset += n
    if offset != len(payload):
        raise _Bad("nbytes", f"{len(payload)}, but the arrays fill {offset} bytes")
    return out


def _check_arrays(spec: OctoMapSpec, a: dict[str, np.ndarray]) -> None:
    def bad(field: str, why: str) -> _Bad:
        return _Bad(field, why, "arrays")

    c = spec.capacity_blocks
    used = a["used_slots"].astype(np.int64)
    if used.size and (used[0] < 0 or used[-1] >= c or np.any(np.diff(used) <= 0)):
        raise bad("used_slots", f"not strictly increasing slot numbers in [0, {c - 1}]")
    pages = a["pages"]
    n_pages = int(a["n_pages"])
    if n_pages != pages.shape[0]:
        raise bad("n_pages", f"{n_pages}, but {pages.shape[0]} pages are stored")
    top = a["top_index"].astype(np.int64)
    held = np.sort(top[top != NO_PAGE])
    if not np.array_equal(held, np.arange(n_pages)):
        raise bad("top_index", f"does not hold each of the {n_pages} pages once (else NO_PAGE)")
    keys, entries = page_blocks(top, pages)
    entries = entries.astype(np.int64)
    wrong = ~(
        (entries == UNKNOWN_BLOCK) | (entries == PRUNED_BLOCK) | (entries >= 0) & (entries < c)
    )
    if np.any(wrong):
        v = int(entries[wrong][0])
        raise bad("pages", f"hold {v}: neither a slot in [0, {c - 1}] nor UNKNOWN/PRUNED")
    past = np.any(keys >= np.asarray(spec.n_blocks), axis=1) & (entries != UNKNOWN_BLOCK)
    if np.any(past):
        raise bad("pages", f"hold a block past the extent {list(spec.n_blocks)} blocks")
    n_in_slots = int(np.count_nonzero(entries >= 0))
    if n_in_slots != used.size:
        raise bad(
            "pages", f"hold {n_in_slots} blocks in pool slots, but {used.size} slots are used"
        )
    key = a["block_key"].astype(np.int64)
    if used.size:
        if np.any(key < 0) or np.any(key >= np.asarray(spec.n_blocks, np.int64)):
            raise bad("block_key", f"a used slot's block lies outside {list(spec.n_blocks)}")
        e = np.asarray(page_entries(top.astype(np.int32), key.astype(np.int32)))
        if np.any(e < 0) or np.any(pages.reshape(-1)[np.maximum(e, 0)] != used):
            raise bad("pages", "do not point back to every used slot's block_key")
    n_free = int(a["n_free"])
    if n_free != c - used.size:
        raise bad("n_free", f"{n_free}, want capacity {c} - {used.size} used = {c - used.size}")
    free = a["free_slots"][:n_free].astype(np.int64)
    if np.any(free < 0) or np.any(free >= c):
        raise bad(
            "free_slots", f"the first n_free={n_free} entries hold slots outside [0, {c - 1}]"
        )
    mark = np.zeros(c, np.int64)
    np.add.at(mark, free, 1)
    mark[used] += 1
    if np.any(mark != 1):
        raise bad("free_slots", f"the first n_free={n_free} entries are not the unused slots")
    if int(a["n_scans"]) < 0:
        raise bad("n_scans", f"{int(a['n_scans'])} is negative")


def decode_map(data: bytes, name: str = "<bytes>"):
    """``(spec, params, state)`` from a file's bytes; OctoMapFileError names ``name``."""

    def fail(why: str) -> OctoMapFileError:
        return OctoMapFileError(f"{name}: not a readable octomap file ({why})")

    fixed = len(MAGIC) + 12
    if len(data) < fixed + 4 or not data.startswith(MAGIC):
        raise fail("bad magic or truncated")
    body, (crc,) = data[:-4], struct.unpack("<I", data[-4:])
    version, header_len = struct.unpack("<IQ", data[len(MAGIC) : fixed])
    if version != FORMAT_VERSION:
        raise fail(f"format version {version}, this code reads {FORMAT_VERSION}")
    if zlib.crc32(body) != crc:
        raise fail("checksum mismatch: truncated or corrupt")
    try:
        if header_len > len(body) - fixed:
            raise _Bad("header_len", f"{header_len}, but only {len(body) - fixed} bytes follow")
        try:
            header = json.loads(body[fixed : fixed + header_len].decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise _Bad("header", f"not UTF-8 JSON ({exc})") from exc
        keys = {"spec", "params", "arrays", "nbytes"}
        if not isinstance(header, dict) or set(header) != keys:
            got = sorted(header) if isinstance(header, dict) else type(header).__name__
            raise _Bad("header", f"keys {got}, want {sorted(keys)}")
        spec = _build(OctoMapSpec, "spec", header["spec"])
        _check_spec(spec)
        params = _build(OctoMapParams, "params", header["params"])
        a = _array_table(header, spec, body[fixed + header_len :])
        _check_arrays(spec, a)
    except _Bad as bad:
        raise OctoMapFileError(f"{name}: inconsistent {bad.what}: {bad.field}: {bad.why}") from None
    c, k = spec.capacity_blocks, spec.n_classes
    pages = np.full((spec.pool_pages, PAGE_BLOCKS), UNKNOWN_BLOCK, np.int32)
    pages[: len(a["pages"])] = a["pages"]
    log_odds = np.full((c, BLOCK_VOXELS), np.nan, np.float32)
    class_lo = np.zeros((c, BLOCK_VOXELS, k), np.int8)
    block_key = np.full((c, 3), -1, np.int32)
    used = a["used_slots"]
    log_odds[used], class_lo[used], block_key[used] = (
        a["log_odds"],
        a["class_logodds"],
        a["block_key"],
    )
    state = OctoMapState(
        top_index=jnp.asarray(a["top_index"]),
        pages=jnp.asarray(pages),
        n_pages=jnp.asarray(a["n_pages"]),
        log_odds=jnp.asarray(log_odds),
        class_logodds=jnp.asarray(class_lo),
        block_key=jnp.asarray(block_key),
        free_slots=jnp.asarray(a["free_slots"]),
        n_free=jnp.asarray(a["n_free"]),
        error=jnp.asarray(a["error"]),
        n_scans=jnp.asarray(a["n_scans"]),
        pruned_log_odds=jnp.asarray(a["pruned_log_odds"]),
    )
    return spec, params, state


def load(path: str | os.PathLike[str]):
    """``(spec, params, state)`` read from ``path``; OctoMapFileError if unreadable."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise OctoMapFileError(f"{path}: cannot read octomap file ({exc})") from exc
    return decode_map(data, str(path))
