"""Save and load the semantic octomap (host code).

File layout (little-endian)::

    b"GJOCTOMAP\\n"            magic
    uint32 version            FORMAT_VERSION
    uint64 header_len         then the UTF-8 JSON header (spec, params, array table)
    raw arrays                index, the used pool slots only, the free-slot stack, scalars
    uint32 crc32              over everything before it

Only pool slots in use are stored; free slots are canonical (NaN log-odds, zero classes, as
the insert leaves them), so a load rebuilds the state bit for bit. The write is atomic
(:func:`get_jax.io.atomic_write_bytes`): a failed save leaves the previous file intact. A
truncated, corrupt or foreign file raises :class:`OctoMapFileError` naming the file.
"""

from __future__ import annotations

import dataclasses
import json
import os
import struct
import zlib
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from get_jax.io import atomic_write_bytes
from get_jax.mapping.octomap import OctoMapParams, OctoMapSpec, OctoMapState

MAGIC = b"GJOCTOMAP\n"
FORMAT_VERSION = 1


class OctoMapFileError(ValueError):
    """An octomap file is unreadable: truncated, corrupt, foreign or of another version."""


def _spec_to_json(spec: OctoMapSpec) -> dict:
    return {f.name: getattr(spec, f.name) for f in dataclasses.fields(spec)}


def _spec_from_json(d: dict) -> OctoMapSpec:
    tuples = {"origin_m", "extent_m", "window_blocks", "buckets"}
    return OctoMapSpec(**{k: tuple(v) if k in tuples else v for k, v in d.items()})


def encode_map(spec: OctoMapSpec, params: OctoMapParams, state: OctoMapState) -> bytes:
    """The file's bytes for a map."""
    block_key = np.asarray(state.block_key)
    used = np.flatnonzero(block_key[:, 0] >= 0).astype(np.int32)
    arrays = {
        "index": np.asarray(state.index),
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
    """Write the map to ``path`` atomically (temporary file, fsync, rename)."""
    return atomic_write_bytes(path, encode_map(spec, params, state))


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
        header = json.loads(body[fixed : fixed + header_len].decode("utf-8"))
        spec = _spec_from_json(header["spec"])
        params = OctoMapParams(**header["params"])
        raw = body[fixed + header_len :]
        if len(raw) != header["nbytes"]:
            raise ValueError("payload size")
        a = {}
        for t in header["arrays"]:
            dt = np.dtype(t["dtype"])
            n = int(np.prod(t["shape"], dtype=np.int64)) * dt.itemsize
            a[t["name"]] = np.frombuffer(raw, dt, count=n // dt.itemsize, offset=t["offset"])
            a[t["name"]] = a[t["name"]].reshape(t["shape"])
    except (ValueError, KeyError, TypeError) as exc:
        raise fail(f"bad header or payload: {exc}") from exc
    if tuple(a["index"].shape) != spec.n_blocks:
        raise fail("index shape does not match the spec")
    c, k = spec.capacity_blocks, spec.n_classes
    log_odds = np.full((c, 512), np.nan, np.float32)
    class_lo = np.zeros((c, 512, k), np.int8)
    block_key = np.full((c, 3), -1, np.int32)
    used = a["used_slots"]
    log_odds[used], class_lo[used], block_key[used] = (
        a["log_odds"],
        a["class_logodds"],
        a["block_key"],
    )
    state = OctoMapState(
        index=jnp.asarray(a["index"]),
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
