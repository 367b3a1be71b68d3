"""Persistence: bit-exact round trip, version, atomic write and its leftovers, clear errors
naming the file and the field (truncated, corrupt, foreign, inconsistent header)."""

from __future__ import annotations

import json
import struct
import subprocess
import sys
import zlib

import numpy as np
import pytest

from get_jax import io as gio
from get_jax.mapping import octomap as om
from get_jax.mapping import octomap_io
from get_jax.sim.analytic import demo_scene, scan


def _map():
    spec = om.OctoMapSpec(
        resolution_m=0.2,
        origin_m=(-24.0, -20.0, -1.0),
        extent_m=(48.0, 40.0, 9.6),
        n_classes=5,
        capacity_blocks=2048,
        window_blocks=(24, 24, 6),
        max_blocks_per_scan=2048,
        buckets=(4096,),
    )
    m = om.SemanticOctoMap(spec, om.OctoMapParams(max_range_m=12.0, class_hit_step=4))
    for i in range(3):
        o = np.array([0.3 * i, -0.2 * i, 1.4])
        pts, lab = scan(demo_scene(), o, n_az=90, n_el=12, max_range_m=20.0)
        m.insert(pts, o, lab)
    return m


def _arrays(state):
    return {k: np.asarray(v) for k, v in vars(state).items()}


def test_round_trip_is_bit_exact(tmp_path):
    m = _map()
    path = octomap_io.save(tmp_path / "map.gjo", m.spec, m.params, m.state)
    spec, params, state = octomap_io.load(path)
    assert spec == m.spec
    assert params == om.OctoMapParams(max_range_m=12.0, class_hit_step=4)
    a, b = _arrays(m.state), _arrays(state)
    for k in a:
        assert a[k].dtype == b[k].dtype, k
        assert a[k].tobytes() == b[k].tobytes(), k
    # The loaded map keeps integrating.
    m2 = om.SemanticOctoMap(spec, params, state)
    pts, lab = scan(demo_scene(), np.array([1.0, 1.0, 1.4]), n_az=30, n_el=4)
    m2.insert(pts, [1.0, 1.0, 1.4], lab)


def test_truncated_and_corrupt_files_fail_naming_the_file(tmp_path):
    m = _map()
    path = octomap_io.save(tmp_path / "map.gjo", m.spec, m.params, m.state)
    data = path.read_bytes()
    bad = tmp_path / "truncated.gjo"
    bad.write_bytes(data[: len(data) // 2])
    with pytest.raises(octomap_io.OctoMapFileError, match="truncated.gjo"):
        octomap_io.load(bad)
    flipped = bytearray(data)
    flipped[len(data) // 3] ^= 0xFF
    bad2 = tmp_path / "corrupt.gjo"
    bad2.write_bytes(bytes(flipped))
    with pytest.raises(octomap_io.OctoMapFileError, match="corrupt.gjo"):
        octomap_io.load(bad2)
    bad3 = tmp_path / "foreign.gjo"
    bad3.write_bytes(b"hello world" * 10)
    with pytest.raises(octomap_io.OctoMapFileError, match="foreign.gjo"):
        octomap_io.load(bad3)
    with pytest.raises(octomap_io.OctoMapFileError, match="missing.gjo"):
        octomap_io.load(tmp_path / "missing.gjo")


def test_other_version_is_refused(tmp_path):
    m = _map()
    data = bytearray(octomap_io.encode_map(m.spec, m.params, m.state))
    n = len(octomap_io.MAGIC)
    data[n : n + 4] = (octomap_io.FORMAT_VERSION + 1).to_bytes(4, "little")
    p = tmp_path / "v2.gjo"
    p.write_bytes(bytes(data))
    with pytest.raises(octomap_io.OctoMapFileError, match="version"):
        octomap_io.load(p)


def test_failed_save_leaves_previous_file_intact(tmp_path, monkeypatch):
    m = _map()
    path = octomap_io.save(tmp_path / "map.gjo", m.spec, m.params, m.state)
    before = path.read_bytes()
    pts, lab = scan(demo_scene(), np.array([2.0, 2.0, 1.4]), n_az=60, n_el=8)
    m.insert(pts, [2.0, 2.0, 1.4], lab)

    def crash(src, dst):
        raise OSError("simulated crash before rename")

    monkeypatch.setattr(gio, "_replace", crash)
    with pytest.raises(OSError, match="simulated"):
        octomap_io.save(path, m.spec, m.params, m.state)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["map.gjo"]
    octomap_io.load(path)


# ------------------------------------------------------------------ inconsistent headers
# The file layout (module docstring), rebuilt here independently of encode_map: a header that
# contradicts itself or its payload is written with a *valid* checksum.

_FIXED = len(octomap_io.MAGIC) + 12


def _split(data: bytes) -> tuple[dict, bytearray]:
    (header_len,) = struct.unpack("<Q", data[len(octomap_io.MAGIC) + 4 : _FIXED])
    header = json.loads(data[_FIXED : _FIXED + header_len])
    return header, bytearray(data[_FIXED + header_len : -4])


def _join(header: dict, payload: bytes, header_len: int | None = None) -> bytes:
    h = json.dumps(header).encode()
    n = len(h) if header_len is None else header_len
    body = octomap_io.MAGIC + struct.pack("<IQ", octomap_io.FORMAT_VERSION, n) + h + payload
    return body + struct.pack("<I", zlib.crc32(body))


def _entry(header: dict, name: str) -> dict:
    return next(t for t in header["arrays"] if t["name"] == name)


def _view(header: dict, payload: bytearray, name: str) -> np.ndarray:
    t = _entry(header, name)
    n = int(np.prod(t["shape"], dtype=np.int64))
    return np.frombuffer(payload, t["dtype"], count=n, offset=t["offset"]).reshape(t["shape"])


@pytest.fixture(scope="module")
def saved():
    m = _map()
    data = octomap_io.encode_map(m.spec, m.params, m.state)
    header, payload = _split(data)
    assert _join(header, payload) == data  # the layout above is the file's
    return m, data


def _set(header: dict, payload: bytearray, name: str, index, value) -> None:
    t = _entry(header, name)
    a = np.frombuffer(payload, t["dtype"], count=int(np.prod(t["shape"])), offset=t["offset"])
    a = a.reshape(t["shape"]).copy()
    a[index] = value
    payload[t["offset"] : t["offset"] + a.nbytes] = a.tobytes()


def _inconsistent(saved):
    """(field named in the error, how to break header/payload) for several fields."""
    m, _ = saved
    n_used = int(np.count_nonzero(np.asarray(m.state.block_key)[:, 0] >= 0))
    cap = m.spec.capacity_blocks
    n_pages = int(m.state.n_pages)

    def shape(name, s):
        return lambda h, p: _entry(h, name).__setitem__("shape", s)

    def spec(key, v):
        return lambda h, p: h["spec"].__setitem__(key, v)

    def first_unused(h, p):
        return int(np.setdiff1d(np.arange(cap), _view(h, p, "used_slots"))[0])

    def page_entry(h, p):  # (page, entry) of the index entry of the first used slot's block
        e = int(om.page_entries(_view(h, p, "top_index"), _view(h, p, "block_key")[0]))
        return divmod(e, om.PAGE_BLOCKS)

    def no_page(h, p):  # a superblock without a page
        return tuple(np.argwhere(_view(h, p, "top_index") == om.NO_PAGE)[0])

    return {
        "log_odds rows": ("arrays[log_odds].shape", shape("log_odds", [n_used - 1, 512])),
        "class rows": ("arrays[class_logodds].shape", shape("class_logodds", [n_used, 512, 4])),
        "used count": ("arrays[used_slots].shape", shape("used_slots", [cap + 1])),
        "top index shape": ("arrays[top_index].shape", shape("top_index", [4, 4, 2])),
        "pages rows": ("arrays[pages].shape", shape("pages", [m.spec.pool_pages + 1, 512])),
        "capacity": ("arrays[free_slots].shape", spec("capacity_blocks", cap * 2)),
        "n_classes": ("arrays[class_logodds].shape", spec("n_classes", 6)),
        "extent": ("arrays[top_index].shape", spec("extent_m", [48.0, 40.0, 19.2])),
        "spec type": ("spec.capacity_blocks", spec("capacity_blocks", "2048")),
        "page capacity type": ("spec.capacity_pages", spec("capacity_pages", 1.5)),
        "spec key": ("spec", spec("colour", 3)),
        "dtype": ("arrays[log_odds].dtype", lambda h, p: _entry(h, "log_odds").update(dtype="<f8")),
        "offset": (
            "arrays[block_key].offset",
            lambda h, p: _entry(h, "block_key").update(offset=0),
        ),
        "nbytes": ("nbytes", lambda h, p: h.update(nbytes=h["nbytes"] + 4)),
        "no array": ("arrays", lambda h, p: h["arrays"].pop()),
        "params": ("params.prob_hit", lambda h, p: h["params"].update(prob_hit=None)),
        "slot out of range": (
            "used_slots",
            lambda h, p: _set(h, p, "used_slots", -1, cap + 7),
        ),
        "index to unused": (
            "pages",
            lambda h, p: _set(h, p, "pages", page_entry(h, p), first_unused(h, p)),
        ),
        "index bad value": ("pages", lambda h, p: _set(h, p, "pages", (0, 0), -7)),
        # entry 7 of a page: block (0, 0, 7) of its superblock, past the extent's 6 z-blocks
        "index past extent": ("pages", lambda h, p: _set(h, p, "pages", (0, 7), -2)),
        "page held twice": (
            "top_index",
            lambda h, p: _set(h, p, "top_index", no_page(h, p), 0),
        ),
        "n_pages": ("n_pages", lambda h, p: _set(h, p, "n_pages", (), n_pages + 1)),
        "n_free": ("n_free", lambda h, p: _set(h, p, "n_free", (), cap - n_used + 1)),
        "free stack": (
            "free_slots",
            lambda h, p: _set(h, p, "free_slots", 0, int(_view(h, p, "used_slots")[0])),
        ),
        "block_key": ("block_key", lambda h, p: _set(h, p, "block_key", (0, 2), 6)),
    }


@pytest.mark.parametrize(
    "case",
    [
        "log_odds rows", "class rows", "used count", "top index shape", "pages rows", "capacity",
        "n_classes", "extent", "spec type", "page capacity type", "spec key", "dtype", "offset",
        "nbytes", "no array", "params", "slot out of range", "index to unused",
        "index bad value", "index past extent", "page held twice", "n_pages", "n_free",
        "free stack", "block_key",
    ],
)  # fmt: skip
def test_inconsistent_header_with_valid_checksum_names_the_field(tmp_path, saved, case):
    field, breaks = _inconsistent(saved)[case]
    header, payload = _split(saved[1])
    breaks(header, payload)
    path = tmp_path / "bad.gjo"
    path.write_bytes(_join(header, bytes(payload)))
    with pytest.raises(octomap_io.OctoMapFileError) as err:
        octomap_io.load(path)
    msg = str(err.value)
    assert msg.startswith(f"{path}: inconsistent ") and f": {field}: " in msg, msg


def test_header_length_past_the_payload_is_refused(tmp_path, saved):
    header, payload = _split(saved[1])
    path = tmp_path / "long.gjo"
    path.write_bytes(_join(header, bytes(payload), header_len=10**9))
    with pytest.raises(
        octomap_io.OctoMapFileError, match=r"long\.gjo: inconsistent header: header_len"
    ):
        octomap_io.load(path)


def test_every_single_table_edit_is_refused_cleanly(tmp_path, saved):
    """Every array-table entry's dtype, shape and offset, each nudged (checksum valid): the loader
    refuses every one with OctoMapFileError, never an IndexError/ValueError from numpy."""
    m, data = saved
    header0, payload = _split(data)
    edits = []
    for k, t in enumerate(header0["arrays"]):
        edits += [(k, "offset", t["offset"] + d) for d in (-8, -1, 1, 8)]
        edits += [(k, "shape", t["shape"] + [1]), (k, "shape", t["shape"][:-1])]
        edits += [
            (k, "shape", [s + 1 for s in t["shape"]]),
            (k, "dtype", "<i8"),
            (k, "dtype", "|u1"),
        ]
    for k, key, value in edits:
        if header0["arrays"][k][key] == value:
            continue  # ([][:-1]: not an edit)
        header = json.loads(json.dumps(header0))
        header["arrays"][k][key] = value
        with pytest.raises(octomap_io.OctoMapFileError, match="inconsistent header"):
            octomap_io.decode_map(_join(header, bytes(payload)), "edited")


def test_killed_save_leftover_is_never_read_and_the_next_save_removes_it(tmp_path):
    """A save killed mid-write leaves ``.map.gjo.<pid>.atomic-*.tmp`` (get_jax.io): here such
    a file, half of the new map, of a process that has exited. ``load`` reads the old map; the
    next save removes the leftover."""
    m = _map()
    path = octomap_io.save(tmp_path / "map.gjo", m.spec, m.params, m.state)
    old = path.read_bytes()
    pts, lab = scan(demo_scene(), np.array([2.0, 2.0, 1.4]), n_az=60, n_el=8)
    m.insert(pts, [2.0, 2.0, 1.4], lab)
    new = octomap_io.encode_map(m.spec, m.params, m.state)
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait(timeout=60)
    leftover = tmp_path / f".map.gjo.{dead.pid}.atomic-k1ll3d.tmp"
    leftover.write_bytes(new[: len(new) // 2])
    spec, params, state = octomap_io.load(path)
    assert path.read_bytes() == old and int(state.n_scans) == 3
    octomap_io.save(path, m.spec, m.params, m.state)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["map.gjo"]
    assert path.read_bytes() == new and int(octomap_io.load(path)[2].n_scans) == 4
