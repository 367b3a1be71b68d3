"""Damaged bags: truncated and corrupt .db3 and .mcap files are read up to the damage, with the
report saying where and why; a bag that cannot be opened raises BagError naming the file.

The expectations come from the files themselves, not from the reader: which sqlite pages hold
each message row (walked here from the documented sqlite file format), and at which byte each
MCAP message record ends (its bytes found in the file, as rosbags' reader returns them)."""

from __future__ import annotations

import math
import shutil
import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import Reader

from get_jax.runtime import rosbag_io as rb
from get_jax.types import Detection, Observation, Pose

WANTED = {"/get/points", "/get/odom", "/get/panorama/rgb", "/get/panorama/mask", "/get/detections"}
N_OBS = 40


def _obs(i: int, rng: np.random.Generator) -> Observation:
    return Observation(
        time_s=10.0 + 0.1 * i,
        pose=Pose(rng.normal(size=3) * 5, float(rng.uniform(-math.pi, math.pi))),
        points_world=rng.normal(size=(2000, 3)).astype(np.float32),
        panorama_rgb=rng.integers(0, 256, (36, 72, 3), dtype=np.uint8),
        panorama_mask=rng.integers(-1, 6, (36, 72)).astype(np.int32),
        detections=(Detection("vehicle", rng.normal(size=3), 2.0, None, 0.5),),
    )


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    """One recording as .db3 and as .mcap, and what rosbags reads from each."""
    root = tmp_path_factory.mktemp("intact")
    rng = np.random.default_rng(0)
    obs = [_obs(i, rng) for i in range(N_OBS)]
    out = {}
    for storage in ("sqlite3", "mcap"):
        path = rb.write_observations(
            root / storage, obs, storage=storage, T_base_sensors={"lidar": np.eye(4)}
        )
        back, report = rb.read_observations(path)
        assert len(back) == N_OBS and report.complete
        with Reader(path) as reader:
            raws = [(c.topic, t, bytes(r)) for c, t, r in reader.messages()]
        out[storage] = (path, back, raws)
    return out


def _copy(src: Path, dst: Path, edit) -> Path:
    shutil.copytree(src, dst)
    (f,) = [p for p in dst.iterdir() if p.name != "metadata.yaml"]
    f.write_bytes(edit(bytearray(f.read_bytes())))
    return dst


def _assert_prefix(back: list[Observation], intact: list[Observation]) -> None:
    assert len(back) <= len(intact)
    for a, b in zip(back, intact, strict=False):
        assert a.time_s == b.time_s and a.pose.yaw_rad == b.pose.yaw_rad
        assert a.points_world.tobytes() == b.points_world.tobytes()
        assert a.panorama_rgb.tobytes() == b.panorama_rgb.tobytes()
        assert a.panorama_mask.tobytes() == b.panorama_mask.tobytes()


# ---------------------------------------------------------------- the sqlite file format


def _varint(b: bytes, p: int) -> tuple[int, int]:
    v = 0
    for k in range(8):
        c = b[p + k]
        v = (v << 7) | (c & 0x7F)
        if c < 0x80:
            return v, p + k + 1
    return (v << 8) | b[p + 8], p + 9


def _sqlite_rows(db: Path) -> tuple[dict[int, tuple[list[int], list[int]]], dict[int, int], int]:
    """For the messages table of an intact file: rowid -> (the b-tree pages from the root down
    to the row's leaf, the row's overflow chain), rowid -> topic id, and the page size. From
    https://www.sqlite.org/fileformat2.html (b-tree pages, cell formats, overflow pages)."""
    data = db.read_bytes()
    ps = int.from_bytes(data[16:18], "big") or 65536
    usable = ps - data[20]
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    (root,) = con.execute("SELECT rootpage FROM sqlite_master WHERE name = 'messages'").fetchone()
    topic = dict(con.execute("SELECT id, topic_id FROM messages"))
    con.close()
    max_local, min_local = usable - 35, (usable - 12) * 32 // 255 - 23
    rows: dict[int, tuple[list[int], list[int]]] = {}

    def walk(page: int, above: list[int]) -> None:
        off = (page - 1) * ps
        h = off + (100 if page == 1 else 0)
        kind, n = data[h], int.from_bytes(data[h + 3 : h + 5], "big")
        head = 12 if kind == 0x05 else 8
        cells = [
            int.from_bytes(data[h + head + 2 * i : h + head + 2 * i + 2], "big") for i in range(n)
        ]
        if kind == 0x05:  # interior table page: left children, then the right-most pointer
            for c in cells:
                walk(int.from_bytes(data[off + c : off + c + 4], "big"), [*above, page])
            walk(int.from_bytes(data[h + 8 : h + 12], "big"), [*above, page])
            return
        assert kind == 0x0D, kind  # leaf table page
        for c in cells:
            size, p = _varint(data, off + c)
            rowid, p = _varint(data, p)
            overflow = []
            if size > max_local:
                k = min_local + (size - min_local) % (usable - 4)
                local = k if k <= max_local else min_local
                nxt = int.from_bytes(data[p + local : p + local + 4], "big")
                while nxt:
                    overflow.append(nxt)
                    nxt = int.from_bytes(data[(nxt - 1) * ps : (nxt - 1) * ps + 4], "big")
            rows[rowid] = ([*above, page], overflow)

    walk(root, [])
    return rows, topic, ps


def _expected_sqlite_read(db: Path, lost_pages: set[int]) -> tuple[int, int, bool]:
    """``(wanted messages read, clouds read, whether reading stops)`` when ``lost_pages`` are
    missing or broken: the reader indexes rows in rowid order until a row's b-tree pages are
    lost, then reads the wanted rows' data in that order, stopping (truncated file) at the
    first row whose overflow pages are lost."""
    rows, topic, _ = _sqlite_rows(db)
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    names = dict(con.execute("SELECT id, name FROM topics"))
    con.close()
    order = sorted(rows)
    stop = next((k for k, r in enumerate(order) if set(rows[r][0]) & lost_pages), len(order))
    n = clouds = 0
    for r in order[:stop]:
        name = names[topic[r]]
        if name not in WANTED:
            continue
        if set(rows[r][1]) & lost_pages:
            return n, clouds, True
        n += 1
        clouds += name == "/get/points"
    return n, clouds, stop < len(order)


def test_truncated_db3_replays_up_to_the_damage(bags, tmp_path):
    path, intact, _ = bags["sqlite3"]
    db = path / "sqlite3.db3"
    size = db.stat().st_size
    rows, _, ps = _sqlite_rows(db)
    cut = int(size * 0.99) // ps * ps  # 1 % off, at a page boundary
    lost = set(range(cut // ps + 1, size // ps + 1))
    n_msgs, n_clouds, stops = _expected_sqlite_read(db, lost)
    assert stops and 0 < n_clouds < N_OBS  # the cut does lose messages
    bad = _copy(path, tmp_path / "cut", lambda b: b[:cut])
    back, report = rb.read_observations(bad)
    assert sum(report.messages_read.values()) == n_msgs
    assert len(back) == report.observations == n_clouds
    _assert_prefix(back, intact)
    stop = report.stopped
    assert stop is not None and stop.file == str(bad / "sqlite3.db3")
    assert stop.messages_before == n_msgs
    assert f"truncated: the file has {cut} of its {size} bytes" in stop.reason
    assert str(stop).startswith(f"{bad / 'sqlite3.db3'}: stopped at ")


def test_truncated_mcap_replays_up_to_the_damage(bags, tmp_path):
    """Cut 1 % off the end: the complete message records before the cut are read, including
    those of the chunk the cut runs through."""
    path, intact, raws = bags["mcap"]
    data = (path / "mcap.mcap").read_bytes()
    cut = int(len(data) * 0.99)
    ends, pos = [], 0
    for topic, _, raw in raws:  # uncompressed chunks: each message's bytes appear as written
        pos = data.index(raw, pos)
        ends.append((topic, pos + len(raw)))
    kept = [t for t, end in ends if end <= cut and t in WANTED]
    n_clouds = kept.count("/get/points")
    assert 0 < n_clouds < N_OBS
    bad = _copy(path, tmp_path / "cut", lambda b: b[:cut])
    back, report = rb.read_observations(bad)
    assert sum(report.messages_read.values()) == len(kept)
    assert {t: kept.count(t) for t in set(kept)} == report.messages_read
    assert len(back) == n_clouds
    _assert_prefix(back, intact)
    stop = report.stopped
    assert stop is not None and stop.file == str(bad / "mcap.mcap")
    assert stop.where.startswith(f"byte {cut} (end of file) in the chunk at byte ")
    assert stop.reason.startswith("truncated (or a corrupt length): the chunk needs ")
    with pytest.raises(Exception, match="magic"):  # rosbags itself cannot open it at all
        with Reader(bad):
            pass


@pytest.mark.parametrize(("storage", "compression"), [("mcap", "storage"), ("sqlite3", "file")])
def test_truncated_compressed_bag_replays_up_to_the_damage(bags, tmp_path, storage, compression):
    _, intact, _ = bags[storage]
    rng = np.random.default_rng(0)
    obs = [_obs(i, rng) for i in range(N_OBS)]
    path = rb.write_observations(tmp_path / "z", obs, storage=storage, compression=compression)
    (f,) = [p for p in path.iterdir() if p.name != "metadata.yaml"]
    f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    back, report = rb.read_observations(path)
    assert 0 < len(back) < N_OBS
    _assert_prefix(back, intact)
    assert report.stopped is not None and report.stopped.file == str(f)
    if compression == "file":
        assert report.damage == [
            f"{f}: zstd stream ends early, after {f.stat().st_size} compressed bytes: "
            "the decompressed z.db3 is read up to there"
        ]
        assert "of the decompressed file" in report.stopped.where
        assert "truncated: the file has" in report.stopped.reason


# ---------------------------------------------------------------- flipped bytes in a .db3


def _flip(offsets):
    def edit(b: bytearray) -> bytes:
        for o in offsets:
            b[o] ^= 0xFF
        return bytes(b)

    return edit


def test_corrupt_db3_header_or_schema_is_a_bag_error(bags, tmp_path):
    """Byte 0 (the "SQLite format 3" magic) or the page-1 b-tree header (byte 100): nothing
    can be read, BagError names the file and what sqlite says (no apsw/sqlite3 exception)."""
    path, _, _ = bags["sqlite3"]
    for offset, why in ((0, "file is not a database"), (100, "malformed")):
        bad = _copy(path, tmp_path / f"flip{offset}", _flip([offset]))
        with pytest.raises(rb.BagError) as err:
            rb.read_observations(bad)
        msg = str(err.value)
        assert msg.startswith(f"cannot open bag {bad}: {bad / 'sqlite3.db3'}: ") and why in msg


def test_corrupt_db3_leaf_page_stops_there(bags, tmp_path):
    """A broken b-tree leaf in the middle: the rows before it are replayed, the report says
    which row reading stopped after; no raw sqlite exception."""
    path, intact, _ = bags["sqlite3"]
    db = path / "sqlite3.db3"
    rows, _, ps = _sqlite_rows(db)
    leaf_of = {r: btree[-1] for r, (btree, _) in rows.items()}
    leaves = sorted(set(leaf_of.values()))
    assert len(leaves) > 10
    leaf = leaves[len(leaves) // 2]
    n_msgs, n_clouds, stops = _expected_sqlite_read(db, {leaf})
    assert stops and 0 < n_clouds < N_OBS
    bad = _copy(path, tmp_path / "leaf", _flip([(leaf - 1) * ps]))  # its page-type byte
    back, report = rb.read_observations(bad)
    assert sum(report.messages_read.values()) == n_msgs and len(back) == n_clouds
    _assert_prefix(back, intact)
    last_before = max(r for r, p in leaf_of.items() if p < leaf)
    assert report.stopped.where == f"the row after message row {last_before}"
    assert report.stopped.reason == "sqlite: database disk image is malformed (corrupt)"


def test_corrupt_db3_overflow_page_skips_that_message(bags, tmp_path):
    """A broken overflow chain inside a point cloud's data: that message is skipped as
    unreadable, its observation is lost, reading goes on (the file is not truncated)."""
    path, intact, _ = bags["sqlite3"]
    db = path / "sqlite3.db3"
    rows, topic, ps = _sqlite_rows(db)
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    cloud_id = con.execute("SELECT id FROM topics WHERE name = '/get/points'").fetchone()[0]
    con.close()
    victim = sorted(r for r in rows if topic[r] == cloud_id)[N_OBS // 2]
    overflow = rows[victim][1]
    assert len(overflow) >= 3  # the second overflow page points on to a third
    # the second byte of its next-page number: now a page far past the end of the file
    bad = _copy(path, tmp_path / "ovf", _flip([(overflow[1] - 1) * ps + 1]))
    back, report = rb.read_observations(bad)
    assert report.stopped is None and report.reasons() == {"unreadable": 1}
    (skip,) = report.skipped
    assert skip.topic == "/get/points" and skip.stamp_ns == rb._time_ns(intact[N_OBS // 2].time_s)
    assert [o.time_s for o in back] == [o.time_s for k, o in enumerate(intact) if k != N_OBS // 2]


def test_flipped_payload_byte_is_not_detectable(bags, tmp_path):
    """sqlite keeps no checksums: a flipped byte inside image data reads back as a different
    pixel (the documented limit), and nothing else changes."""
    path, intact, raws = bags["sqlite3"]
    db = path / "sqlite3.db3"
    data = db.read_bytes()
    rgb = [r for t, _, r in raws if t == "/get/panorama/rgb"][7]
    at = data.index(rgb[-600:])  # inside the pixels, away from the CDR header
    bad = _copy(path, tmp_path / "pixel", _flip([at + 100]))
    back, report = rb.read_observations(bad)
    assert report.complete and report.skipped == [] and len(back) == N_OBS
    diff = [k for k, (a, b) in enumerate(zip(back, intact, strict=True))
            if a.panorama_rgb.tobytes() != b.panorama_rgb.tobytes()]  # fmt: skip
    assert diff == [7]


# ---------------------------------------------------------------- corrupt MCAP chunks


def _chunks(data: bytes) -> list[tuple[int, int]]:
    """(offset, record length) of each chunk record, walking the MCAP records (spec)."""
    out, pos = [], 8
    while pos < len(data) - 8:
        op, n = data[pos], int.from_bytes(data[pos + 1 : pos + 9], "little")
        if op == 0x06:
            out.append((pos, n))
        if op == 0x0F:
            break
        pos += 9 + n
    return out


def test_corrupt_mcap_chunk_is_skipped_and_reading_goes_on(tmp_path):
    rng = np.random.default_rng(0)
    obs = [_obs(i, rng) for i in range(N_OBS)]
    path = rb.write_observations(tmp_path / "z", obs, storage="mcap", compression="storage")
    f = path / "z.mcap"
    data = f.read_bytes()
    intact, _ = rb.read_observations(path)
    chunks = _chunks(data)
    assert len(chunks) >= 2
    pos = chunks[0][0]
    b = bytearray(data)
    # the zstd frame's magic number: op, length (9), 3 times u64 + u32, "zstd", u64 (44)
    assert data[pos + 53 : pos + 57] == b"\x28\xb5\x2f\xfd"
    b[pos + 53] ^= 0xFF
    f.write_bytes(bytes(b))
    back, report = rb.read_observations(path)
    (damage,) = report.damage
    assert damage.startswith(f"{f}: chunk at byte {pos}: ") and "messages are lost" in damage
    assert report.stopped is None
    # the second chunk's observations are all there, exactly
    assert back and back[-1].time_s == obs[-1].time_s
    by_time = {o.time_s: o for o in obs}
    for o in back:
        assert o.points_world.tobytes() == by_time[o.time_s].points_world.tobytes()
    assert len(back) < N_OBS  # the first chunk's were lost
    # a chunk record whose length runs past the end of the file ends the read there: its own
    # messages are still read (it looks like a truncated file), the next chunk's are not
    b = bytearray(data)
    b[pos + 8] = 0x7F  # the first chunk length's most significant byte
    f.write_bytes(bytes(b))
    back2, report = rb.read_observations(path)
    assert report.stopped.where == f"byte {len(data)} (end of file) in the chunk at byte {pos}"
    assert report.stopped.reason.startswith("truncated (or a corrupt length): the chunk needs")
    _assert_prefix(back2, intact)
    assert len(back2) < N_OBS


# ---------------------------------------------------------------- bags that cannot be opened


def test_unopenable_bags_raise_bag_error_naming_the_file(bags, tmp_path):
    path, _, _ = bags["mcap"]
    bad = _copy(path, tmp_path / "magic", _flip([1]))
    with pytest.raises(rb.BagError, match=r"mcap\.mcap: not an MCAP file \(bad magic"):
        rb.read_observations(bad)
    empty = _copy(path, tmp_path / "empty", lambda b: b"")
    with pytest.raises(rb.BagError, match=r"cannot open bag .*empty: .*mcap\.mcap: not an MCAP"):
        rb.read_observations(empty)
    (tmp_path / "junk").mkdir()
    with pytest.raises(rb.BagError, match="no metadata.yaml and no .db3 or .mcap file"):
        rb.read_observations(tmp_path / "junk")


def test_bag_folder_without_metadata_is_read_from_its_storage_file(bags, tmp_path):
    """A killed recorder leaves no metadata.yaml: the storage file is read, and the report
    says how."""
    for storage, (path, intact, _) in bags.items():
        dst = tmp_path / storage
        shutil.copytree(path, dst)
        (dst / "metadata.yaml").unlink()
        back, report = rb.read_observations(dst)
        assert len(back) == N_OBS and report.stopped is None
        assert report.notes == [f"{dst}: no metadata.yaml; reading the storage files found"]
        _assert_prefix(back, intact)
        (dst / "metadata.yaml").write_text("{not yaml: [")
        back, report = rb.read_observations(dst)
        assert len(back) == N_OBS and "metadata.yaml: unreadable" in report.notes[0]


def test_killed_mcap_recording_is_read_from_its_hidden_folder(bags, tmp_path):
    """A recorder process killed mid-recording (os._exit: nothing flushed, nothing closed)
    leaves its bag in BagWriter's hidden folder, without metadata.yaml or an MCAP footer: the
    chunks it had written are read back."""
    _, intact, _ = bags["mcap"]
    script = textwrap.dedent(
        f"""
        import os, sys
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        import numpy as np
        from test_rosbag_damage import N_OBS, _obs
        from get_jax.runtime import rosbag_io as rb
        rng = np.random.default_rng(0)
        w = rb.BagWriter({str(tmp_path / "ep")!r}, storage="mcap")
        for i in range(N_OBS):
            w.write(_obs(i, rng))
        os._exit(9)
        """
    )
    root = Path(__file__).resolve().parents[2]
    done = subprocess.run([sys.executable, "-c", script], cwd=root, timeout=120)
    assert done.returncode == 9 and not (tmp_path / "ep").exists()
    (hidden,) = tmp_path.glob(".ep.*")
    back, report = rb.read_observations(hidden / "ep")
    assert 0 < len(back) < N_OBS
    _assert_prefix(back, intact)
    assert report.notes == [f"{hidden / 'ep'}: no metadata.yaml; reading the storage files found"]
    assert report.stopped.reason == "no data end record: truncated"
