"""Atomic writes and folder swaps: the old file or folder or the whole new one, never half of it,
and no temporary left over."""

import json
import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from lfp_baxter.core.atomic_files import (atomic_folder, atomic_path, exchange_folders, partial_folders,
                                          write_bytes_atomic, write_json_atomic, write_text_atomic)


def _names(folder):
    return sorted(p.name for p in folder.iterdir())


def test_each_writer_writes_the_whole_content(tmp_path):
    data = os.urandom(3 << 20)  # several write calls' worth
    assert write_bytes_atomic(tmp_path / "blob.bin", data) == tmp_path / "blob.bin"
    assert (tmp_path / "blob.bin").read_bytes() == data
    write_text_atomic(tmp_path / "note.txt", "grüße\n")
    assert (tmp_path / "note.txt").read_text(encoding="utf-8") == "grüße\n"
    write_json_atomic(tmp_path / "figures.json", {"success": 0.95, "rows": [1, 2]})
    assert json.loads((tmp_path / "figures.json").read_text()) == {"success": 0.95, "rows": [1, 2]}
    assert _names(tmp_path) == ["blob.bin", "figures.json", "note.txt"]


def test_a_failing_writer_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "metrics.json"
    write_text_atomic(target, "old")
    with pytest.raises(RuntimeError, match="killed mid-write"):
        with atomic_path(target) as tmp:
            tmp.write_text("half of the new")
            raise RuntimeError("killed mid-write")
    assert target.read_text() == "old"
    assert _names(tmp_path) == ["metrics.json"]


def test_what_json_cannot_hold_touches_no_file(tmp_path):
    target = tmp_path / "summary.json"
    write_json_atomic(target, {"a": 1})
    with pytest.raises(TypeError):
        write_json_atomic(target, {"a": object()})
    with pytest.raises(ValueError):
        write_json_atomic(target, {"a": float("nan")}, allow_nan=False)
    with pytest.raises(TypeError, match="need bytes"):
        write_bytes_atomic(target, "text")  # type: ignore[arg-type]
    assert json.loads(target.read_text()) == {"a": 1} and _names(tmp_path) == ["summary.json"]


def test_writers_by_name_get_the_targets_suffix(tmp_path):
    # cv2.imwrite and np.save choose the format (or add a suffix) by the name they are given.
    with atomic_path(tmp_path / "frame.png") as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".png" and tmp.name.startswith(".")
        tmp.write_bytes(b"png")
    assert (tmp_path / "frame.png").read_bytes() == b"png"


def test_missing_folders_are_created_and_the_mode_is_not_mkstemps(tmp_path):
    target = tmp_path / "a" / "b" / "report.md"
    write_text_atomic(target, "# report\n")
    assert target.read_text() == "# report\n"
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~umask  # as open() makes it, not 0600


def test_a_parent_that_is_a_file_is_a_clear_error(tmp_path):
    (tmp_path / "taken").write_text("a file")
    with pytest.raises(OSError) as error:
        write_text_atomic(tmp_path / "taken" / "summary.json", "{}")
    assert "taken" in str(error.value)


# ------------------------------------------------------------------------------------------------
# Folders

OLD = {"a.txt": b"old a", "sub/b.txt": b"old b"}
NEW = {"a.txt": b"new a", "sub/b.txt": b"new b", "sub/c.txt": b"new c", "deeper/x/d.bin": bytes(range(256))}

# A child that builds NEW over OLD and is killed (os._exit: no cleanup, as a power cut) just before
# the Nth file-system step the swap takes: an fsync, a rename, or a removal.
_KILLED_CHILD = """
import os, shutil, sys
from pathlib import Path
from lfp_baxter.core import atomic_files

path, kill_at, mode, new = Path(sys.argv[1]), int(sys.argv[2]), sys.argv[3], eval(sys.argv[4])
steps = 0

def killed_at_step(function):
    def step(*args, **kwargs):
        global steps
        steps += 1
        if steps > kill_at:
            os._exit(17)
        return function(*args, **kwargs)
    return step

if mode == "move aside":
    atomic_files.exchange_folders = lambda a, b: False
with atomic_files.atomic_folder(path) as partial:
    for name, data in new.items():
        (partial / name).parent.mkdir(parents=True, exist_ok=True)
        (partial / name).write_bytes(data)
    for name in ("fsync", "rename", "unlink", "rmdir"):
        setattr(os, name, killed_at_step(getattr(os, name)))
    shutil.rmtree = killed_at_step(shutil.rmtree)
print("done")
"""


def _contents(folder: Path) -> dict:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def _write(folder: Path, files: dict) -> None:
    for name, data in files.items():
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_bytes(data)


def _can_exchange(tmp_path) -> bool:
    (tmp_path / "probe-a").mkdir()
    (tmp_path / "probe-b").mkdir()
    (tmp_path / "probe-a" / "in-a").touch()
    try:
        return exchange_folders(tmp_path / "probe-a", tmp_path / "probe-b") and (tmp_path / "probe-b" / "in-a").exists()
    finally:
        for probe in ("probe-a", "probe-b"):
            for p in (tmp_path / probe).iterdir():
                p.unlink()
            (tmp_path / probe).rmdir()


@pytest.mark.parametrize("mode", ["exchange", "move aside"])
def test_a_folder_swap_killed_at_any_step_leaves_the_old_or_the_new_folder_whole(tmp_path, mode):
    if mode == "exchange" and not _can_exchange(tmp_path):
        pytest.skip("this system or file system cannot exchange two folders in one step")
    outcomes = []
    for kill_at in range(100):
        run = tmp_path / f"run-{kill_at}"
        path = run / "dataset"
        _write(path, OLD)
        child = subprocess.run([sys.executable, "-c", _KILLED_CHILD, str(path), str(kill_at), mode, repr(NEW)],
                               capture_output=True, text=True, timeout=60)
        finished = child.stdout.strip() == "done"
        assert finished or child.returncode == 17, child.stderr
        leftovers = partial_folders(run, "dataset")
        assert sorted(p.name for p in run.iterdir()) == sorted(["dataset"] * path.exists() + [p.name for p in leftovers])
        if path.exists():
            outcomes.append("old" if _contents(path) == OLD else "new")
            assert _contents(path) in (OLD, NEW), f"killed before step {kill_at}: a mixed folder"
        else:
            # Only without the exchange, between the two renames: both whole beside the name.
            assert mode == "move aside", f"killed before step {kill_at}: no folder at its name"
            whole = sorted("new" if _contents(p) == NEW else "old" if _contents(p / "dataset") == OLD else "part"
                           for p in leftovers)  # the old one moved aside into .partial-dataset-old-*/dataset
            assert whole == ["new", "old"], f"killed before step {kill_at}: {whole}"
            outcomes.append("neither")
        if finished:
            assert outcomes[-1] == "new" and leftovers == []
            break
    else:
        pytest.fail("the swap never finished")
    # the kills fell before, inside and after the swap
    assert outcomes[0] == "old" and "new" in outcomes[:-1], outcomes


def test_a_failing_builder_leaves_the_old_folder_and_no_partial(tmp_path):
    path = tmp_path / "calibration"
    _write(path, OLD)
    with pytest.raises(RuntimeError, match="camera lost"):
        with atomic_folder(path) as partial:
            _write(partial, NEW)
            raise RuntimeError("camera lost")
    assert _contents(path) == OLD and _names(tmp_path) == ["calibration"]


def test_a_first_folder_is_made_with_its_parents_and_replaced_whole(tmp_path):
    path = tmp_path / "a" / "b" / "episode"
    with atomic_folder(path) as partial:
        assert partial.parent == path.parent and partial.name.startswith(".partial-episode-")
        _write(partial, OLD)
    with atomic_folder(path) as partial:
        _write(partial, NEW)
    assert _contents(path) == NEW and _names(path.parent) == ["episode"]


def test_partial_folders_are_what_a_killed_writer_left(tmp_path):
    for name in (".partial-x-abc", ".partial-x-old-def", ".partial-xy-ghi", "x"):
        (tmp_path / name).mkdir()
    (tmp_path / ".partial-x-file").touch()  # a file is no folder being built
    assert [p.name for p in partial_folders(tmp_path, "x")] == [".partial-x-abc", ".partial-x-old-def"]
    assert len(partial_folders(tmp_path)) == 3 and partial_folders(tmp_path / "missing") == []
