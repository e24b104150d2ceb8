"""Atomic file writes: a file is either its old self or the whole new one, never half written.

Each write goes to a temporary file in the target's folder, which is fsynced, renamed over the
target, and then the folder is fsynced too (so the rename itself survives a power cut). A writer
that fails leaves the old file as it was and no temporary file behind.

Standard library only: the drivers, calibration and robots use it as well as the learning side.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["atomic_path", "fsync_dir", "fsync_file", "write_bytes_atomic", "write_json_atomic",
           "write_text_atomic"]


def _read_umask() -> int:
    # mkstemp makes 0600 files; the written file gets the mode open() would have given it. The
    # umask is read from /proc (setting it to read it back would race with other threads).
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    return 0o022


_FILE_MODE = 0o666 & ~_read_umask()


def fsync_file(path: str | os.PathLike) -> None:
    """Flush a closed file's contents to disk (for files written by name, e.g. by cv2.imwrite)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_dir(path: str | os.PathLike) -> None:
    """Make renames and new entries in the folder ``path`` durable, not just the files' contents."""
    if os.name != "posix":  # folders cannot be opened (nor need to be synced) elsewhere
        return
    fsync_file(path)


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path`` to write by name; on success it becomes ``path``.

    For writers that need a file name (``np.save``, ``cv2.imwrite``, a mesh exporter): the
    temporary name ends in ``path``'s own suffix, so writers that choose the format by it work.
    Missing parent folders are created. If the block raises, the temporary file is removed and
    ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=f".tmp{path.suffix}")
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        os.chmod(tmp, _FILE_MODE)
        fsync_file(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` whole or not at all; return the path."""
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise TypeError(f"{path}: need bytes to write, got {type(data).__name__}")
    path = Path(path)
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        f.write(data)
    return path


def write_text_atomic(path: str | os.PathLike, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` whole or not at all; return the path."""
    if not isinstance(text, str):
        raise TypeError(f"{path}: need text to write, got {type(text).__name__}")
    return write_bytes_atomic(path, text.encode(encoding))


def write_json_atomic(path: str | os.PathLike, obj, indent: int | None = 2, allow_nan: bool = True) -> Path:
    """Write ``obj`` as JSON (and a final newline) to ``path`` whole or not at all; return the path.

    The object is serialised before anything is written: one that JSON cannot hold raises and
    touches no file.
    """
    return write_text_atomic(path, json.dumps(obj, indent=indent, allow_nan=allow_nan) + "\n")
