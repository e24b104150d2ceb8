import json

import cv2
import numpy as np
import pytest

from lfp_baxter.lfp.datasets.episodes import (
    FORMAT_VERSION,
    Episode,
    EpisodeFormatError,
    EpisodeStore,
    load_episodes,
)
from lfp_baxter.core.grid import Action, Cell
from lfp_baxter.lfp.tasks.catalogue import EpisodeSpec, get_episode

H, W = 12, 16
CAMERA = {
    "intrinsics": [[100.0, 0.0, 8.0], [0.0, 100.0, 6.0], [0.0, 0.0, 1.0]],
    "pose": [0, 0, 1],
}
SOURCE = {"driver": "synthetic", "mode": "test"}


def make_spec(name="primitive-right-train-row2", moves=3):
    cells = tuple(Cell(x, 2) for x in range(moves + 1))
    actions = (Action.RIGHT,) * moves
    return EpisodeSpec(name, "primitive", "primitive", "right", "train", cells, actions)


def make_frames(n, seed=0):
    # Random colours in every channel, so an RGB/BGR mix-up would show.
    rng = np.random.default_rng(seed)
    return [rng.integers(0, 256, size=(H, W, 3), dtype=np.uint8) for _ in range(n)]


def timestamps(n):
    return [0.25 * i for i in range(n)]


def write(store, spec=None, frames=None, times=None):
    spec = spec or make_spec()
    frames = make_frames(len(spec.cells)) if frames is None else frames
    times = timestamps(len(spec.cells)) if times is None else times
    return store.write(spec, frames, times, CAMERA, SOURCE)


def test_round_trip(tmp_path):
    store = EpisodeStore(tmp_path)
    spec = get_episode("movetopos-demo-val-01-x12y4")
    frames = make_frames(len(spec.cells))
    withdrawn = make_frames(len(spec.cells), seed=5)
    times = [1.5 + 0.1 * i for i in range(len(spec.cells))]
    path = store.write(spec, frames, times, CAMERA, SOURCE, withdrawn_frames=withdrawn)

    assert path == tmp_path / spec.name
    assert store.complete(spec.name)
    assert store.names() == [spec.name]
    episode = store.load(spec.name)
    assert isinstance(episode, Episode)
    assert (episode.name, episode.task, episode.kind, episode.split) == (
        spec.name, "movetopos", "demonstration", "val")
    assert episode.cells == spec.cells
    assert episode.actions == spec.actions
    assert episode.timestamps == tuple(times)
    assert episode.image_size == (H, W)
    assert len(episode) == len(frames)
    np.testing.assert_array_equal(episode.frames(), np.stack(frames))
    np.testing.assert_array_equal(episode.frame(2), frames[2])
    assert episode.frame(0).dtype == np.uint8
    assert episode.has_withdrawn_frames
    np.testing.assert_array_equal(episode.frames(withdrawn=True), np.stack(withdrawn))

    manifest = json.loads((path / "manifest.json").read_text())
    assert manifest["format_version"] == FORMAT_VERSION
    assert manifest["action"] is None
    assert manifest["cells"][0] == [12, 4]
    assert manifest["actions"][0] == "right"
    assert manifest["frames"][:2] == ["frame_0000.png", "frame_0001.png"]
    assert manifest["withdrawn_frames"][:2] == ["withdrawn_0000.png", "withdrawn_0001.png"]
    assert manifest["image_size"] == [H, W]
    assert manifest["camera"] == CAMERA and manifest["source"] == SOURCE
    assert manifest["created_utc"]
    assert sorted(p.name for p in tmp_path.iterdir()) == [spec.name]  # nothing left over


def test_demonstrations_need_a_frame_with_the_hand_withdrawn_for_every_frame(tmp_path):
    store = EpisodeStore(tmp_path)
    demo = get_episode("movetopos-demo-val-01-x12y4")
    n = len(demo.cells)
    with pytest.raises(ValueError, match="6 frames with the hand withdrawn for 7 frames"):
        store.write(demo, make_frames(n), timestamps(n), CAMERA, SOURCE, withdrawn_frames=make_frames(n - 1))
    with pytest.raises(ValueError, match="a primitive episode has no frames with the hand withdrawn"):
        store.write(make_spec(), make_frames(4), timestamps(4), CAMERA, SOURCE, withdrawn_frames=make_frames(4))
    assert store.names() == []
    primitive = store.load(write(store).name)
    assert not primitive.has_withdrawn_frames
    with pytest.raises(EpisodeFormatError, match="no frames with the hand withdrawn"):
        primitive.frame(0, withdrawn=True)


def test_a_missing_frame_with_the_hand_withdrawn_makes_the_episode_incomplete(tmp_path):
    store = EpisodeStore(tmp_path)
    demo = get_episode("movetopos-demo-val-01-x12y4")
    n = len(demo.cells)
    path = store.write(demo, make_frames(n), timestamps(n), CAMERA, SOURCE, withdrawn_frames=make_frames(n))
    (path / "withdrawn_0003.png").unlink()
    assert not store.complete(demo.name)


def test_frames_are_stored_as_rgb_pngs(tmp_path):
    frame = np.zeros((H, W, 3), np.uint8)
    frame[..., 0] = 255  # pure red
    spec = make_spec(moves=1)
    path = write(EpisodeStore(tmp_path), spec, [frame, frame])
    bgr = cv2.imread(str(path / "frame_0000.png"))
    assert bgr[0, 0].tolist() == [0, 0, 255]


def test_load_episodes(tmp_path):
    store = EpisodeStore(tmp_path)
    write(store, make_spec("b-episode"))
    write(store, make_spec("a-episode"))
    (tmp_path / "c-incomplete").mkdir()
    assert [e.name for e in load_episodes(tmp_path)] == ["a-episode", "b-episode"]
    assert [e.name for e in load_episodes(tmp_path, ["b-episode"])] == ["b-episode"]
    with pytest.raises(EpisodeFormatError, match="c-incomplete"):
        load_episodes(tmp_path, ["c-incomplete"])


def test_empty_or_missing_root(tmp_path):
    store = EpisodeStore(tmp_path / "nowhere")
    assert store.names() == []
    assert store.discard_partials() == 0
    assert not store.complete("anything")


def test_folder_without_manifest_is_incomplete(tmp_path):
    store = EpisodeStore(tmp_path)
    path = write(store)
    (path / "manifest.json").unlink()
    assert not store.complete(path.name)
    assert store.names() == []
    with pytest.raises(EpisodeFormatError, match="manifest.json"):
        store.load(path.name)


def test_failure_during_write_leaves_nothing(tmp_path, monkeypatch):
    store = EpisodeStore(tmp_path)
    real_imwrite = cv2.imwrite
    calls = []

    def failing_imwrite(path, image):
        calls.append(path)
        if len(calls) == 3:
            raise OSError("disk full")
        return real_imwrite(path, image)

    monkeypatch.setattr(cv2, "imwrite", failing_imwrite)
    with pytest.raises(OSError, match="disk full"):
        write(store)
    assert len(calls) == 3
    assert list(tmp_path.iterdir()) == []


def test_imwrite_returning_false_is_an_error(tmp_path, monkeypatch):
    monkeypatch.setattr(cv2, "imwrite", lambda path, image: False)
    with pytest.raises(OSError, match="imwrite failed"):
        write(EpisodeStore(tmp_path))
    assert list(tmp_path.iterdir()) == []


def test_failed_rewrite_keeps_the_old_episode(tmp_path, monkeypatch):
    store = EpisodeStore(tmp_path)
    old_frames = make_frames(4, seed=1)
    write(store, frames=old_frames)
    monkeypatch.setattr(cv2, "imwrite", lambda path, image: False)
    with pytest.raises(OSError):
        write(store, frames=make_frames(4, seed=2))
    kept = store.load("primitive-right-train-row2").frames()
    np.testing.assert_array_equal(kept, np.stack(old_frames))
    assert [p.name for p in tmp_path.iterdir()] == ["primitive-right-train-row2"]


def test_unserialisable_camera_fails_before_writing(tmp_path):
    store = EpisodeStore(tmp_path)
    spec = make_spec()
    with pytest.raises(TypeError):
        store.write(spec, make_frames(4), timestamps(4), {"pose": object()}, SOURCE)
    assert not tmp_path.exists() or list(tmp_path.iterdir()) == []


def test_discard_partials(tmp_path):
    store = EpisodeStore(tmp_path)
    path = write(store)
    for leftover in (".partial-x-abc", ".partial-y-old-def"):
        (tmp_path / leftover).mkdir()
        (tmp_path / leftover / "frame_0000.png").write_bytes(b"junk")
    assert store.names() == [path.name]
    assert store.discard_partials() == 2
    assert store.discard_partials() == 0
    assert [p.name for p in tmp_path.iterdir()] == [path.name]
    assert store.complete(path.name)


def test_rewrite_replaces_episode(tmp_path):
    store = EpisodeStore(tmp_path)
    write(store, frames=make_frames(4, seed=1))
    (tmp_path / "primitive-right-train-row2" / "stale.txt").write_text("from the old run")
    new_frames = make_frames(4, seed=2)
    path = write(store, frames=new_frames, times=[10.0, 11.0, 12.0, 13.0])
    episode = store.load(path.name)
    np.testing.assert_array_equal(episode.frames(), np.stack(new_frames))
    assert episode.timestamps == (10.0, 11.0, 12.0, 13.0)
    assert not (path / "stale.txt").exists()
    assert [p.name for p in tmp_path.iterdir()] == [path.name]


def test_rewrite_replaces_incomplete_folder(tmp_path):
    store = EpisodeStore(tmp_path)
    (tmp_path / "primitive-right-train-row2").mkdir()
    (tmp_path / "primitive-right-train-row2" / "frame_0000.png").write_bytes(b"half")
    path = write(store)
    assert store.complete(path.name)


def _edit_manifest(path, **changes):
    manifest = json.loads((path / "manifest.json").read_text())
    manifest.update(changes)
    (path / "manifest.json").write_text(json.dumps(manifest))


def test_other_format_version_is_rejected(tmp_path):
    store = EpisodeStore(tmp_path)
    path = write(store)
    _edit_manifest(path, format_version=FORMAT_VERSION + 1)
    assert not store.complete(path.name)
    assert store.names() == []
    with pytest.raises(EpisodeFormatError, match="format_version") as info:
        store.load(path.name)
    assert str(path) in str(info.value)


def test_corrupt_manifest_is_rejected(tmp_path):
    store = EpisodeStore(tmp_path)
    path = write(store)
    (path / "manifest.json").write_text('{"format_version": 1, ')
    assert not store.complete(path.name)
    with pytest.raises(EpisodeFormatError, match="manifest: unreadable"):
        store.load(path.name)


def test_manifest_with_inconsistent_lengths_is_rejected(tmp_path):
    store = EpisodeStore(tmp_path)
    path = write(store)
    _edit_manifest(path, timestamps=[0.0, 1.0])
    with pytest.raises(EpisodeFormatError, match="inconsistent lengths"):
        store.load(path.name)


def test_missing_episode(tmp_path):
    with pytest.raises(EpisodeFormatError, match="no such episode"):
        EpisodeStore(tmp_path).load("primitive-up-val-col7")


def test_missing_frame(tmp_path):
    store = EpisodeStore(tmp_path)
    path = write(store)
    (path / "frame_0002.png").unlink()
    assert not store.complete(path.name)
    with pytest.raises(EpisodeFormatError, match="frame_0002.png"):
        store.load(path.name)


def test_corrupt_frame(tmp_path):
    store = EpisodeStore(tmp_path)
    path = write(store)
    (path / "frame_0001.png").write_bytes(b"not a png")
    episode = store.load(path.name)  # frames are read on demand
    episode.frame(0)
    with pytest.raises(EpisodeFormatError, match="frame_0001.png"):
        episode.frame(1)
    with pytest.raises(EpisodeFormatError):
        episode.frames()


def test_frame_of_wrong_size(tmp_path):
    store = EpisodeStore(tmp_path)
    path = write(store)
    cv2.imwrite(str(path / "frame_0001.png"), np.zeros((H + 1, W, 3), np.uint8))
    with pytest.raises(EpisodeFormatError, match="manifest says 12x16"):
        store.load(path.name).frame(1)


@pytest.mark.parametrize("frames, times, message", [
    (make_frames(3), timestamps(4), "3 frames, 4 cells and 4 timestamps"),
    (make_frames(4), timestamps(5), "4 frames, 4 cells and 5 timestamps"),
    (make_frames(3) + [np.zeros((H, W + 1, 3), np.uint8)], timestamps(4), "frame 3 has shape"),
    (make_frames(3) + [np.zeros((H, W, 3), np.float32)], timestamps(4), "frame 3 is a float32"),
    (make_frames(3) + [np.zeros((H, W), np.uint8)], timestamps(4), "frame 3 is a uint8 array"),
    (make_frames(3) + [[[0, 0, 0]]], timestamps(4), "frame 3 is a list, need a numpy array"),
    (make_frames(4), [0.0, 1.0, float("nan"), 3.0], "timestamp 2 is nan"),
    (make_frames(4), [0.0, float("inf"), 2.0, 3.0], "timestamp 1 is inf"),
    (make_frames(4), [0.0, 2.0, 1.0, 3.0], r"timestamp 2 \(1.0\) is before"),
])
def test_invalid_data_is_rejected_before_writing(tmp_path, frames, times, message):
    store = EpisodeStore(tmp_path)
    with pytest.raises(ValueError, match=message):
        store.write(make_spec(), frames, times, CAMERA, SOURCE)
    assert not tmp_path.exists() or list(tmp_path.iterdir()) == []


def test_equal_timestamps_are_allowed(tmp_path):
    store = EpisodeStore(tmp_path)
    path = write(store, times=[0.0, 0.0, 1.0, 1.0])
    assert store.load(path.name).timestamps == (0.0, 0.0, 1.0, 1.0)


def test_unsafe_names_are_refused(tmp_path):
    store = EpisodeStore(tmp_path)
    for bad in ("../outside", ".partial-x", "a/b"):
        with pytest.raises(ValueError, match="bad episode name"):
            store.load(bad)


def test_every_frame_is_on_disk_before_the_manifest(tmp_path, monkeypatch):
    import os
    from pathlib import Path

    if not Path("/proc/self/fd").is_dir():
        pytest.skip("needs /proc to name the synced files")
    synced = []
    real_fsync = os.fsync

    def recording_fsync(fd):
        synced.append(Path(os.readlink(f"/proc/self/fd/{fd}")))
        real_fsync(fd)

    monkeypatch.setattr(os, "fsync", recording_fsync)
    spec = get_episode("movetopos-demo-val-01-x12y4")
    frames = make_frames(len(spec.cells))
    store = EpisodeStore(tmp_path)
    store.write(spec, frames, timestamps(len(spec.cells)), CAMERA, SOURCE, withdrawn_frames=make_frames(len(frames), 1))
    names = [p.name for p in synced]
    manifest = json.loads((tmp_path / spec.name / "manifest.json").read_text())
    frame_files = {*manifest["frames"], *manifest["withdrawn_frames"]}
    assert len(frame_files) == 2 * len(frames)
    assert frame_files <= set(names[:names.index("manifest.json")])  # every frame, before the manifest
    assert synced[-1] == tmp_path  # and the rename into place last
