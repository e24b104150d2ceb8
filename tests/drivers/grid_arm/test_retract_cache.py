"""The on-disk cache of retract points, shared by parallel drivers and by both backends."""

import numpy as np
import pytest

from lfp_baxter.drivers.grid_arm.motion.retract_cache import RetractCache
from lfp_baxter.core.grid import Cell
from lfp_baxter.robots.workspace import DEFAULT_WORKSPACE_FILE as WORKSPACE_FILE


def test_caches_of_parallel_drivers_merge_on_disk(tmp_path, monkeypatch):
    monkeypatch.setenv("LFP_CACHE_DIR", str(tmp_path))
    first, second = (RetractCache(WORKSPACE_FILE, "geometry", "check-v1") for _ in range(2))
    first.save({Cell(0, 0): np.zeros(3)})
    second.save({Cell(1, 0): np.ones(3)})  # another worker, which never saw (0, 0)
    merged = RetractCache(WORKSPACE_FILE, "geometry", "check-v1").load()
    assert set(merged) == {Cell(0, 0), Cell(1, 0)} and merged[Cell(1, 0)].tolist() == [1, 1, 1]
    assert [p.name for p in tmp_path.iterdir()] == [first.path.name]  # written atomically: no temporaries left


def test_keyed_by_what_the_choice_depends_on(tmp_path, monkeypatch):
    monkeypatch.setenv("LFP_CACHE_DIR", str(tmp_path))
    RetractCache(WORKSPACE_FILE, "geometry", "check-v1").save({Cell(0, 0): np.zeros(3)})
    assert RetractCache(WORKSPACE_FILE, "other geometry", "check-v1").load() == {}
    assert RetractCache(WORKSPACE_FILE, "geometry", "another-check").load() == {}
    # The calibrated camera the check projects through: a moved camera searches again.
    RetractCache(WORKSPACE_FILE, "geometry", "check-v1", "camera A").save({Cell(0, 0): np.zeros(3)})
    assert set(RetractCache(WORKSPACE_FILE, "geometry", "check-v1", "camera A").load()) == {Cell(0, 0)}
    assert RetractCache(WORKSPACE_FILE, "geometry", "check-v1", "camera B").load() == {}


def test_the_camera_key_rounds_a_recalibration_but_not_a_moved_camera(ws):
    from types import SimpleNamespace

    from lfp_baxter.calibration.camera.camera_pose import CameraPose, workspace_camera
    from lfp_baxter.calibration.perception.puck_visibility import PuckVisibility

    info, pose = workspace_camera(ws.camera)

    def key(position_shift_m):
        moved = CameraPose(pose.rotation_base_from_optical, pose.position + [position_shift_m, 0.0, 0.0])
        calibration = SimpleNamespace(info=info, pose=moved)
        return PuckVisibility(SimpleNamespace(margin_px=2), calibration, ws).cache_key()

    assert key(0.0) == key(0.0001)  # the same camera calibrated again, a tenth of a millimetre off
    assert key(0.0) != key(0.01)  # moved a centimetre


def test_a_damaged_file_means_searching_again(tmp_path, monkeypatch):
    monkeypatch.setenv("LFP_CACHE_DIR", str(tmp_path))
    cache = RetractCache(WORKSPACE_FILE, "geometry", "check-v1")
    cache.path.parent.mkdir(parents=True, exist_ok=True)
    cache.path.write_text("{not json")
    assert cache.load() == {}


def test_a_failed_save_keeps_what_was_on_disk(tmp_path, monkeypatch):
    monkeypatch.setenv("LFP_CACHE_DIR", str(tmp_path))
    cache = RetractCache(WORKSPACE_FILE, "geometry", "check-v1")
    cache.save({Cell(0, 0): np.zeros(3)})
    with pytest.raises(TypeError):
        cache.save({Cell(1, 0): np.array([object()])})  # not JSON: fails before the file is touched
    assert set(cache.load()) == {Cell(0, 0)} and [p.name for p in tmp_path.iterdir()] == [cache.path.name]
