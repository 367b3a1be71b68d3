"""Persistence: bit-exact round trip, version, atomic write, clear errors naming the file."""

from __future__ import annotations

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
