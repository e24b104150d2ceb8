"""Atomic writes: the old file or the whole new one, never half of it, and no temporary left over."""

import json
import os
import stat

import pytest

from lfp_baxter.core.atomic_files import atomic_path, write_bytes_atomic, write_json_atomic, write_text_atomic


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
