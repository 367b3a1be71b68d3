"""Atomic writes: round trip, a crash before the rename, and the temporary files a killed save
leaves behind (removed by the next save to the same path, never while their process lives)."""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from get_jax import io

ROOT = Path(__file__).resolve().parents[1]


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


def _killed_save(path: Path, data: bytes, stage: str) -> int:
    """Run ``atomic_write_bytes(path, data)`` in a child process that dies (``os._exit``, no
    clean-up runs) at ``stage``: "rename" (written and fsynced, not renamed) or "write" (half the
    data written). Returns the child's pid."""
    script = textwrap.dedent(
        f"""
        import os
        from get_jax import io
        if {stage!r} == "rename":
            io._replace = lambda src, dst: os._exit(17)
        else:
            real_fdopen = os.fdopen
            class Half:
                def __init__(self, f): self.f = f
                def __enter__(self): return self
                def __exit__(self, *a): return False
                def write(self, b):
                    self.f.write(b[: len(b) // 2]); self.f.flush(); os._exit(17)
            os.fdopen = lambda fd, mode: Half(real_fdopen(fd, mode))
        print(os.getpid(), flush=True)
        io.atomic_write_bytes({str(path)!r}, {data!r})
        """
    )
    out = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, timeout=60)
    assert out.returncode == 17, out.stderr.decode()
    return int(out.stdout.split()[0])


@pytest.mark.parametrize("stage", ["rename", "write"])
def test_killed_save_leaves_old_file_and_next_save_removes_its_temp(tmp_path, stage):
    p = tmp_path / "f.bin"
    io.atomic_write_bytes(p, b"old" * 1000)
    pid = _killed_save(p, b"new" * 1000, stage)
    left = [q for q in tmp_path.iterdir() if q.name != "f.bin"]
    assert len(left) == 1 and left[0].name.startswith(f".f.bin.{pid}.") and left[0].suffix == ".tmp"
    want = b"new" * 1000 if stage == "rename" else (b"new" * 1000)[:1500]
    assert left[0].read_bytes() == want  # what the killed process had written ...
    assert p.read_bytes() == b"old" * 1000  # ... while a reader still sees the whole old file
    io.atomic_write_bytes(p, b"third")
    assert sorted(q.name for q in tmp_path.iterdir()) == ["f.bin"]
    assert p.read_bytes() == b"third"


def test_temp_files_of_live_processes_and_other_files_are_kept(tmp_path):
    p = tmp_path / "f.bin"
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        dead = subprocess.Popen([sys.executable, "-c", "pass"])
        dead.wait(timeout=60)
        names = {
            "live": f".f.bin.{sleeper.pid}.atomic-abc123_x.tmp",  # a save in progress elsewhere
            "mine": f".f.bin.{os.getpid()}.atomic-zz9.tmp",  # this process's (another thread)
            "dead": f".f.bin.{dead.pid}.atomic-q1w2e3.tmp",  # a killed save
            "other file": f".f.bin.old.{dead.pid}.atomic-q1w2e3.tmp",  # of "f.bin.old"
            "not ours": ".f.bin.tmp",
        }
        for n in names.values():
            (tmp_path / n).write_bytes(b"partial")
        removed = io.remove_stale_temp_files(p)
        assert removed == [tmp_path / names["dead"]]
        left = {q.name for q in tmp_path.iterdir()}
        assert left == set(names.values()) - {names["dead"]}
    finally:
        sleeper.kill()
        sleeper.wait(timeout=60)
    io.atomic_write_bytes(p, b"x")  # the sleeper is gone now: its file is stale too
    assert {q.name for q in tmp_path.iterdir()} == {
        "f.bin",
        names["mine"],
        names["other file"],
        names["not ours"],
    }
