"""Crash-safe file writes: temporary file in the same folder, fsync, rename, fsync the folder.

A reader sees either the previous file or the complete new one, never a half-written file.

**Temporary files.** The data goes first to ``.<name>.<pid>.atomic-<random>.tmp`` beside the
target (``pid``: the writing process). A failed write removes it; a process killed between
creating it and the rename cannot, and leaves it behind. Every later
:func:`atomic_write_bytes` to the same path first removes such leftovers whose process is no
longer running (:func:`remove_stale_temp_files`, which callers that never save again may run
themselves). A temporary file of a process that is still alive is left alone: it may be a save
in progress. Nothing reads these files; loaders only open the target path.
"""

from __future__ import annotations

import os
import re
import tempfile
from pathlib import Path

_TMP_SUFFIX = ".tmp"


def _tmp_prefix(name: str, pid: int) -> str:
    return f".{name}.{pid}.atomic-"


def _tmp_pattern(name: str) -> re.Pattern[str]:
    return re.compile(
        rf"^\.{re.escape(name)}\.(\d+)\.atomic-[A-Za-z0-9_]+{re.escape(_TMP_SUFFIX)}$"
    )


def _pid_alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


def remove_stale_temp_files(path: str | os.PathLike[str]) -> list[Path]:
    """Remove the temporary files that killed saves to ``path`` left behind (module docstring);
    returns the paths removed. Temporary files of running processes (this one included) stay."""
    path = Path(path)
    pattern = _tmp_pattern(path.name)
    removed = []
    try:
        entries = list(os.scandir(path.parent))
    except OSError:
        return removed
    me = os.getpid()
    for entry in entries:
        m = pattern.match(entry.name)
        if m is None or not entry.is_file(follow_symlinks=False):
            continue
        pid = int(m.group(1))
        if pid == me or _pid_alive(pid):
            continue
        try:
            os.unlink(entry.path)
        except FileNotFoundError:  # another process cleaned it first
            continue
        removed.append(Path(entry.path))
    return removed


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically. On any failure the previous file is left intact.
    Stale temporary files of earlier killed saves to ``path`` are removed first."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temp_files(path)
    fd, tmp_name = tempfile.mkstemp(
        prefix=_tmp_prefix(path.name, os.getpid()), suffix=_TMP_SUFFIX, dir=path.parent
    )
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        _replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)
    return path


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """UTF-8 text version of :func:`atomic_write_bytes`."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def _replace(src: Path, dst: Path) -> None:
    # A separate function so tests can simulate a crash between write and rename.
    os.replace(src, dst)


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
