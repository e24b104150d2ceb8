"""``lfp export --format lerobot`` / ``lfp import``: the LeRobotDataset v3.0 layout, a byte-exact round
trip, Rerun's own LeRobot loader reading the folder, and clear errors on bad input."""

import filecmp
import json
import shutil

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from lfp_baxter.core.grid import ACTIONS, Action
from lfp_baxter.lfp.app.cli import main
from lfp_baxter.lfp.datasets.episodes import EpisodeStore, load_episodes
from lfp_baxter.lfp.datasets.lerobot import (
    LeRobotFormatError,
    export_lerobot,
    import_lerobot,
    task_string,
)
from lfp_baxter.lfp.tasks.catalogue import demonstration_episodes, get_episode

H, W = 24, 32
CAMERA = {"size": [H, W], "K": [[30.0, 0.0, 16.0], [0.0, 30.0, 12.0], [0.0, 0.0, 1.0]]}


def _images(rng, n):
    # Random colours in every channel: any decode, re-encode or RGB/BGR swap would show.
    return [rng.integers(0, 256, size=(H, W, 3), dtype=np.uint8) for _ in range(n)]


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """A few real episode folders (a demonstration, one with diagonal human moves, a primitive that
    pushes into the grid's edge), written by the project's own EpisodeStore, exported and imported once."""
    root = tmp_path_factory.mktemp("lerobot")
    store = EpisodeStore(root / "episodes")
    rng = np.random.default_rng(7)
    specs = [demonstration_episodes("movetopos")[4], demonstration_episodes("movetopos-diagonal")[0],
             get_episode("primitive-up-train-edge-col0")]
    for spec in specs:
        n = len(spec.cells)
        store.write(spec, _images(rng, n), [1.25 + 0.4 * i for i in range(n)], CAMERA,
                    {"backend": "test", "mode": "teleport"},
                    withdrawn_frames=_images(rng, n) if spec.withdrawn_frames else (),
                    background=_images(rng, 1)[0],
                    room={"version": 1, "seed": 3, "light": [1.1]} if spec.kind == "primitive" else None)
    summary = export_lerobot(root / "episodes", root / "dataset")
    names = import_lerobot(root / "dataset", root / "back")
    return root, summary, names


def _rows(path):
    return pq.read_table(path).to_pylist()


def test_round_trip_is_byte_identical(exported):
    root, summary, names = exported
    original = sorted(p.name for p in (root / "episodes").iterdir())
    assert sorted(names) == original and summary.episodes == 3
    for name in names:
        files = sorted(p.name for p in (root / "episodes" / name).iterdir())
        assert sorted(p.name for p in (root / "back" / name).iterdir()) == files
        match, mismatch, errors = filecmp.cmpfiles(root / "episodes" / name, root / "back" / name, files, shallow=False)
        assert (mismatch, errors) == ([], []) and len(match) == len(files)
    back = {e.name: e for e in load_episodes(root / "back")}
    for episode in load_episodes(root / "episodes"):
        assert back[episode.name].manifest == episode.manifest
        np.testing.assert_array_equal(back[episode.name].frames(), episode.frames())
    assert not [p for p in root.iterdir() if p.name.startswith(".partial-")]


def test_layout_is_lerobot_v3(exported):
    root, summary, _ = exported
    dataset = root / "dataset"
    info = json.loads((dataset / "meta/info.json").read_text())
    episodes = {e.name: e for e in load_episodes(root / "episodes")}
    total = sum(len(e) for e in episodes.values())
    assert info["codebase_version"] == "v3.0" and info["fps"] == 1 and info["video_path"] is None
    assert (info["total_episodes"], info["total_frames"], info["total_tasks"]) == (3, total, 3)
    assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    assert info["chunks_size"] == 1000 and info["splits"] == {"train": "0:2", "val": "2:3"}  # train first
    features = info["features"]
    assert features["observation.image"] == {"dtype": "image", "shape": [H, W, 3],
                                             "names": ["height", "width", "channels"]}
    assert features["observation.state"]["shape"] == [2] and features["action"]["names"] == ["dx", "dy"]
    for key in ("index", "episode_index", "frame_index", "task_index"):
        assert features[key] == {"dtype": "int64", "shape": [1], "names": None}

    data = pq.read_table(dataset / "data/chunk-000/file-000.parquet")
    assert set(data.column_names) == set(features)
    image_type = data.schema.field("observation.image").type
    assert image_type == pa.struct([("bytes", pa.binary()), ("path", pa.string())])  # datasets.Image()
    assert data.column("index").to_pylist() == list(range(total))
    hf = json.loads(data.schema.metadata[b"huggingface"])["info"]["features"]
    assert hf["observation.image"] == {"_type": "Image"}

    index = _rows(dataset / "meta/episodes/chunk-000/file-000.parquet")
    tasks = pq.read_table(dataset / "meta/tasks.parquet")
    assert json.loads(tasks.schema.metadata[b"pandas"])["index_columns"] == ["task"]
    task_of = dict(zip(tasks.column("task_index").to_pylist(), tasks.column("task").to_pylist()))
    rows = data.to_pylist()
    for entry in index:
        episode = episodes[entry["lfp/name"]]
        frames = rows[entry["dataset_from_index"]:entry["dataset_to_index"]]
        assert entry["length"] == len(frames) == len(episode)
        assert (entry["data/chunk_index"], entry["data/file_index"]) == (0, 0)
        assert entry["tasks"] == [task_of[frames[0]["task_index"]]] == [task_string(episode.manifest)]
        assert {f["episode_index"] for f in frames} == {entry["episode_index"]}
        assert [f["frame_index"] for f in frames] == list(range(len(episode)))
        assert [f["observation.state"] for f in frames] == [[float(x), float(y)] for x, y in episode.manifest["cells"]]
        assert [f["observation.capture_time"] for f in frames] == list(episode.timestamps)
        assert [f["timestamp"] for f in frames] == [float(i) for i in range(len(episode))]
        assert [f["next.done"] for f in frames] == [False] * (len(episode) - 1) + [True]
        assert frames[-1]["action"] == [0.0, 0.0] and frames[-1]["action.index"] == -1
        for frame, move in zip(frames, episode.actions):
            assert frame["action"] == [float(d) for d in move.delta]
            assert frame["action.index"] == (ACTIONS.index(move) if move in ACTIONS else -1)
        assert entry["stats/observation.state/count"] == [len(episode)] and len(entry["stats/observation.image/mean"]) == 3
        assert entry["stats/observation.state/min"] == np.min(episode.manifest["cells"], axis=0).tolist()
        first = (episode.path / episode.manifest["frames"][0]).read_bytes()
        assert frames[0]["observation.image"]["bytes"] == first
        if not episode.has_withdrawn_frames:  # a primitive: no hand, the frame itself
            assert frames[0]["observation.image_withdrawn"]["bytes"] == first
    demonstration = next(e for e in index if e["lfp/name"].startswith("movetopos-demo"))
    assert rows[demonstration["dataset_from_index"]]["action.index"] == ACTIONS.index(Action.RIGHT)
    diagonal = next(e for e in index if "diagonal" in e["lfp/name"])
    assert rows[diagonal["dataset_from_index"]]["action.index"] == -1  # up+right: no one action

    stats = json.loads((dataset / "meta/stats.json").read_text())
    assert np.array(stats["observation.image"]["mean"]).shape == (3, 1, 1)
    assert stats["observation.state"]["count"] == [total]
    assert set(stats["action"]) >= {"min", "max", "mean", "std", "count", "q01", "q50", "q99"}
    assert 0.4 < np.array(stats["observation.image"]["mean"]).mean() < 0.6  # uniform random pixels


def test_rerun_lerobot_loader_reads_the_frames(exported, tmp_path):
    import rerun as rr

    from lfp_baxter.core.recording import read_rows, summarise_recording

    root, summary, _ = exported
    recording = tmp_path / "dataset.rrd"
    stream = rr.RecordingStream("lfp-lerobot-test")
    stream.save(recording)
    stream.log_file_from_path(root / "dataset")  # Rerun's built-in LeRobot importer
    stream.flush()
    stream.disconnect()  # closes the file with its footer
    entities = summarise_recording(recording)
    assert entities["/observation.image"]["rows"] == summary.frames
    assert entities["/observation.image_withdrawn"]["rows"] == summary.frames
    assert entities["/observation.state"]["timelines"] == ["frame_index"]
    images = read_rows(recording, "observation.image")
    assert len({r["recording_id"] for r in images}) == 3  # one recording per episode
    index = _rows(root / "dataset/meta/episodes/chunk-000/file-000.parquet")
    first = next(e for e in index if e["episode_index"] == 0)
    episode = EpisodeStore(root / "episodes").load(first["lfp/name"])
    blobs = [bytes(np.asarray(r["EncodedImage:blob"][0], dtype=np.uint8)) for r in images
             if r["recording_id"] == "episode_0"]
    assert blobs == [(episode.path / f).read_bytes() for f in episode.manifest["frames"]]
    tasks = {r["TextDocument:text"][0] for r in read_rows(recording, "task")}
    assert tasks == set(summary.tasks)


def _copy(exported, tmp_path):
    root = exported[0]
    shutil.copytree(root / "dataset", tmp_path / "dataset")
    return tmp_path / "dataset"


def test_bad_input_is_named(exported, tmp_path):
    root = exported[0]
    with pytest.raises(LeRobotFormatError, match="no such folder"):
        import_lerobot(tmp_path / "nothing", tmp_path / "out")
    with pytest.raises(LeRobotFormatError, match="meta/info.json: missing"):
        import_lerobot(root / "episodes", tmp_path / "out")

    dataset = _copy(exported, tmp_path)
    info = json.loads((dataset / "meta/info.json").read_text())
    (dataset / "meta/info.json").write_text(json.dumps({**info, "codebase_version": "v2.1"}))
    with pytest.raises(LeRobotFormatError, match="codebase_version 'v2.1'"):
        import_lerobot(dataset, tmp_path / "out")
    (dataset / "meta/info.json").write_text(json.dumps(info))

    data_file = dataset / "data/chunk-000/file-000.parquet"
    data = pq.read_table(data_file)
    data_file.unlink()
    with pytest.raises(LeRobotFormatError, match=r"data/chunk-000/file-000.parquet: missing"):
        import_lerobot(dataset, tmp_path / "out")
    # A frame's cell edited in the data: the manifest no longer agrees, and nothing is written.
    states = data.column("observation.state").to_pylist()
    states[0] = [5.0, 5.0]
    pq.write_table(data.set_column(data.schema.get_field_index("observation.state"), "observation.state",
                                   pa.array(states, data.schema.field("observation.state").type)), data_file)
    with pytest.raises(LeRobotFormatError, match="observation.state differs from the manifest's cells"):
        import_lerobot(dataset, tmp_path / "out")
    assert not (tmp_path / "out").exists() and not list(tmp_path.glob(".partial-*"))

    pq.write_table(data, data_file)
    episodes_file = dataset / "meta/episodes/chunk-000/file-000.parquet"
    index = pq.read_table(episodes_file)
    manifests = index.column("lfp/manifest").to_pylist()
    manifests[0] = json.dumps({**json.loads(manifests[0]), "name": "../escaped"})
    pq.write_table(index.set_column(index.schema.get_field_index("lfp/manifest"), "lfp/manifest",
                                    pa.array(manifests)), episodes_file)
    with pytest.raises(LeRobotFormatError, match="its manifest names a file badly: bad episode name '../escaped'"):
        import_lerobot(dataset, tmp_path / "out")
    assert not (tmp_path / "escaped").exists()
    pq.write_table(pq.read_table(episodes_file).drop_columns(["lfp/manifest"]), episodes_file)
    with pytest.raises(LeRobotFormatError, match="no lfp/manifest column: not written by lfp export"):
        import_lerobot(dataset, tmp_path / "out")


def test_cli_export_filters_and_refuses_to_overwrite(exported, tmp_path, capsys):
    root = exported[0]
    out = tmp_path / "primitives"
    assert main(["export", "--format", "lerobot", "--data", str(root / "episodes"), "--out", str(out),
                 "--task", "primitive"]) == 0
    info = json.loads((out / "meta/info.json").read_text())
    assert info["total_episodes"] == 1 and "1 episodes" in capsys.readouterr().out
    assert main(["export", "--format", "lerobot", "--data", str(root / "episodes"), "--out", str(out)]) == 2
    assert "exists and is not empty; give --overwrite" in capsys.readouterr().err
    assert main(["export", "--format", "lerobot", "--data", str(root / "episodes"), "--out", str(out),
                 "--task", "centre"]) == 2
    assert "--task centre: no episodes of it" in capsys.readouterr().err
    assert main(["export", "--format", "lerobot", "--data", str(root / "episodes"),
                 "--out", str(root / "episodes" / "lerobot"), "--overwrite"]) == 2
    assert "the same folder as --data" in capsys.readouterr().err and (root / "episodes").is_dir()
    assert main(["import", "--format", "lerobot", "--data", str(out), "--out", str(tmp_path / "back")]) == 0
    assert EpisodeStore(tmp_path / "back").names() == ["primitive-up-train-edge-col0"]


def test_a_dataset_in_several_data_files_comes_back_whole(exported, tmp_path, monkeypatch):
    from lfp_baxter.lfp.datasets.lerobot import writing

    root = exported[0]
    monkeypatch.setattr(writing, "DATA_FILES_SIZE_IN_MB", 1e-6)  # every episode opens a new file
    summary = export_lerobot(root / "episodes", tmp_path / "dataset")
    files = sorted(p.name for p in (tmp_path / "dataset/data/chunk-000").iterdir())
    assert summary.data_files == 3 and files == ["file-000.parquet", "file-001.parquet", "file-002.parquet"]
    index = _rows(tmp_path / "dataset/meta/episodes/chunk-000/file-000.parquet")
    assert [e["data/file_index"] for e in index] == [0, 1, 2]
    assert [e["dataset_from_index"] for e in index] == [0, index[0]["length"], index[0]["length"] + index[1]["length"]]
    import_lerobot(tmp_path / "dataset", tmp_path / "back")
    for name in EpisodeStore(root / "episodes").names():
        assert not filecmp.dircmp(root / "episodes" / name, tmp_path / "back" / name).diff_files


def test_export_of_a_broken_episode_leaves_nothing(exported, tmp_path):
    root = exported[0]
    shutil.copytree(root / "episodes", tmp_path / "episodes")
    name = EpisodeStore(tmp_path / "episodes").names()[0]
    (tmp_path / "episodes" / name / "frame_0001.png").write_bytes(b"not a png")
    (tmp_path / ".partial-dataset-killed").mkdir()  # what a killed export leaves
    lines = []
    with pytest.raises(ValueError, match="frame_0001.png: not a PNG file"):
        export_lerobot(tmp_path / "episodes", tmp_path / "dataset", progress=lines.append)
    assert not (tmp_path / "dataset").exists() and not list(tmp_path.glob(".partial-*"))
    assert lines[0] == "removed 1 partial folder(s) of dataset that an interrupted run left"
