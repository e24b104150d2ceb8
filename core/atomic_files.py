"""Atomic file writes and folder swaps: a file or folder is either its old self or the whole new
one, never half written.

Each write goes to a temporary file in the target's folder, which is fsynced, renamed over the
target, and then the folder is fsynced too (so the rename itself survives a power cut). A writer
that fails leaves the old file as it was and no temporary file behind.

A folder (an episode, a dataset, a camera calibration) is built in a hidden
``.partial-<name>-<random>`` folder beside it (``atomic_folder``), fsynced, and swapped into
place (``swap_folder``). A folder cannot be renamed over a non-empty one: on Linux the two are
exchanged in one step (``renameat2``'s ``RENAME_EXCHANGE``), so a kill at any point leaves the
old folder or the new one whole at its name; elsewhere the old one is first moved aside, and a
kill between the two renames leaves both whole in ``.partial-*`` folders but none at the name.
What a killed writer leaves is found by ``partial_folders``.

Standard library only: the drivers, calibration and robots use it as well as the learning side.
"""

from __future__ import annotations

import ctypes
import errno
import json
import os
import shutil
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["PARTIAL_PREFIX", "atomic_folder", "atomic_path", "exchange_folders", "fsync_dir", "fsync_file",
           "partial_folders", "swap_folder", "write_bytes_atomic", "write_json_atomic", "write_text_atomic"]

PARTIAL_PREFIX = ".partial-"  # a folder being built, or one a killed swap left: ".partial-<name>-<random>"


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


# ------------------------------------------------------------------------------------------------
# Folders


def _load_renameat2():
    if sys.platform != "linux":
        return None
    try:
        function = ctypes.CDLL(None, use_errno=True).renameat2  # glibc 2.28 and later
    except (OSError, AttributeError):
        return None
    function.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    function.restype = ctypes.c_int
    return function


_RENAMEAT2 = _load_renameat2()
_AT_FDCWD = -100  # <fcntl.h>: paths relative to the working folder
_RENAME_EXCHANGE = 2  # <linux/fs.h>


def exchange_folders(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """Swap the entries ``a`` and ``b`` (of one file system) in one step; False, with nothing
    moved, where the system or the file system cannot."""
    if _RENAMEAT2 is None:
        return False
    if _RENAMEAT2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP):
        return False
    raise OSError(code, os.strerror(code), os.fspath(a), None, os.fspath(b))


def partial_folders(parent: str | os.PathLike, name: str | None = None) -> list[Path]:
    """The ``.partial-*`` folders in ``parent`` (of the folder ``name`` only, if given): folders
    being built, or left by a killed writer."""
    parent = Path(parent)
    if not parent.is_dir():
        return []
    prefix = PARTIAL_PREFIX if name is None else f"{PARTIAL_PREFIX}{name}-"
    return sorted(p for p in parent.iterdir() if p.name.startswith(prefix) and p.is_dir())


def swap_folder(partial: str | os.PathLike, path: str | os.PathLike) -> None:
    """Put the complete folder ``partial`` (beside ``path``) at ``path``, replacing what was there.

    Every folder in ``partial`` is fsynced first (its files are the writer's to fsync), the swap
    itself after (see the module docstring); the old folder is removed last.
    """
    partial, path = Path(partial), Path(path)
    for folder, _, _ in os.walk(partial, topdown=False):
        fsync_dir(folder)
    if not path.exists():
        os.rename(partial, path)
        fsync_dir(path.parent)
        return
    if exchange_folders(partial, path):
        old = partial  # the old folder now has the partial's name
    else:
        old = Path(tempfile.mkdtemp(prefix=f"{PARTIAL_PREFIX}{path.name}-old-", dir=path.parent))
        os.rename(path, old / path.name)
        try:
            os.rename(partial, path)
        except BaseException:
            os.rename(old / path.name, path)  # the old one back at its name
            raise
    fsync_dir(path.parent)
    # The new folder is in place: an old one that will not go is a leftover partial, not a failure.
    shutil.rmtree(old, ignore_errors=True)


@contextmanager
def atomic_folder(path: str | os.PathLike) -> Iterator[Path]:
    """Yield an empty ``.partial-*`` folder beside ``path`` to build the new folder in; when the
    block ends it replaces ``path`` whole (``swap_folder``). If the block raises, the partial
    folder is removed and ``path`` is left as it was. Missing parent folders are created."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = Path(tempfile.mkdtemp(prefix=f"{PARTIAL_PREFIX}{path.name}-", dir=path.parent))
    try:
        yield partial
        swap_folder(partial, path)
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        raise
