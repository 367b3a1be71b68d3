import os

import pytest

from get_jax import io


def test_atomic_write_round_trip(tmp_path):
    p = tmp_path / "a" / "f.bin"
    io.atomic_write_bytes(p, b"hello")
    assert p.read_bytes() == b"hello"
    io.atomic_write_text(p, "second")
    assert p.read_text() == "second"
    assert [q.name for q in p.parent.iterdir()] == ["f.bin"]


def test_crash_before_rename_keeps_previous_file(tmp_path, monkeypatch):
    p = tmp_path / "f.bin"
    io.atomic_write_bytes(p, b"old")

    def crash(src, dst):
        raise OSError("simulated crash between write and rename")

    monkeypatch.setattr(io, "_replace", crash)
    with pytest.raises(OSError, match="simulated crash"):
        io.atomic_write_bytes(p, b"new")
    assert p.read_bytes() == b"old"
    assert os.listdir(tmp_path) == ["f.bin"]
