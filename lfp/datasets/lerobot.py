"""The episodes as a LeRobotDataset v3.0 folder, and back: demonstrations other tools can read.

``export_lerobot`` writes a folder of episodes (``lfp_baxter.lfp.datasets.episodes``, docs/data_format.md) in the
layout of Hugging Face LeRobot's ``LeRobotDataset`` v3.0 (its ``lerobot.datasets`` package)::

    DATASET/meta/info.json                              codebase_version "v3.0", fps, features, totals
    DATASET/meta/tasks.parquet                          task (the index) -> task_index
    DATASET/meta/stats.json                             min/max/mean/std/count/quantiles per feature
    DATASET/meta/episodes/chunk-000/file-000.parquet    one row per episode: its rows, files, tasks
    DATASET/data/chunk-000/file-000.parquet             one row per frame (one row group per episode)

The frames stay lossless: the image features are of dtype ``image``, stored in the data parquet as
the Hugging Face ``datasets`` Image struct ``{bytes, path}`` holding each frame's PNG file as it
is on disk (no mp4, no re-encoding). ``import_lerobot`` reads such a folder back into episodes
with byte-identical PNG files and manifest: each episode's ``manifest.json`` travels verbatim in
the episodes parquet (``lfp/manifest``) and is checked on import against the frames' columns.

The mapping (docs/data_format.md, "LeRobotDataset v3"), for frame ``t`` of an episode:

* ``observation.image``: the frame; ``observation.image_withdrawn``: the frame with the human's
  hand drawn back (demonstrations), the frame itself for the robot's primitives (no hand there).
* ``observation.state``: the puck's cell ``[x, y]`` seen in the frame (float32).
* ``action``: the move made after the frame as the cell delta ``[dx, dy]`` (float32; any human
  move, diagonal or several cells, fits), ``[0, 0]`` on the last frame; ``action.index``: its
  index in ``lfp_baxter.core.grid.ACTIONS`` (up, down, left, right: the Discrete(4) action), -1 where the move
  is none of the four or on the last frame; ``next.done``: true on the last frame.
* ``observation.capture_time``: the driver's capture time of the frame (float64 seconds, the
  manifest's ``timestamps``); ``timestamp`` is LeRobot's nominal ``frame_index / fps``.
* the task: ``"<task>: human demonstration"`` or ``"primitive <action>: the robot pushes the
  puck <action>"``; ``splits``: the train episodes first, then the validation ones.

pyarrow, numpy and OpenCV (to decode the frames sampled for the statistics) only: neither LeRobot,
pandas nor ``datasets`` is needed.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import struct
import sys
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from lfp_baxter.core.atomic_files import fsync_dir, fsync_file
from lfp_baxter.core.grid import ACTIONS, move_of, parse_move
from lfp_baxter.lfp.datasets.episodes import MANIFEST, EpisodeFormatError, EpisodeStore, load_episodes
from lfp_baxter.lfp.tasks.catalogue import check_episode_name

__all__ = ["CODEBASE_VERSION", "DEFAULT_FPS", "ExportSummary", "LeRobotFormatError", "export_lerobot",
           "import_lerobot", "task_string"]

CODEBASE_VERSION = "v3.0"
DEFAULT_FPS = 1  # one frame per grid step; the real capture times are in observation.capture_time
CHUNKS_SIZE = 1000  # LeRobot's default: files per chunk folder
DATA_FILES_SIZE_IN_MB = 100  # LeRobot's default: a data file is closed once it reaches this size
VIDEO_FILES_SIZE_IN_MB = 200
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
INFO_PATH = "meta/info.json"
STATS_PATH = "meta/stats.json"
TASKS_PATH = "meta/tasks.parquet"
QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)  # LeRobot's, as q01 ... q99 in stats.json
IMAGE_STATS_FRAMES = 100  # about how many frames the image statistics are taken from
ROBOT_TYPE = "baxter"

IMAGE = "observation.image"
IMAGE_WITHDRAWN = "observation.image_withdrawn"
STATE = "observation.state"
CAPTURE_TIME = "observation.capture_time"
ACTION = "action"
ACTION_INDEX = "action.index"
DONE = "next.done"
MANIFEST_COLUMN = "lfp/manifest"  # the episode's manifest.json text, verbatim
BACKGROUND_COLUMN = "lfp/background"  # its background.png bytes, or null
NAME_COLUMN = "lfp/name"

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_IMAGE_TYPE = pa.struct([("bytes", pa.binary()), ("path", pa.string())])  # datasets.Image()
_PAIR = pa.list_(pa.float32(), 2)  # datasets.Sequence(length=2, Value("float32"))


class LeRobotFormatError(ValueError):
    """A folder is not a LeRobotDataset v3.0 this module reads, or lacks a file it names."""


@dataclass(frozen=True)
class ExportSummary:
    path: Path
    episodes: int
    frames: int
    tasks: tuple[str, ...]
    data_files: int


def task_string(manifest: dict) -> str:
    """The natural-language task LeRobot keeps for an episode: its task and whether a human
    demonstrated it or the robot ran a primitive."""
    if manifest["kind"] == "primitive":
        return f"primitive {manifest['action']}: the robot pushes the puck {manifest['action']}"
    return f"{manifest['task']}: human demonstration"


def features(image_size: tuple[int, int]) -> dict[str, dict]:
    """``info.json``'s features: dtype, shape and names of every column of the data parquet."""
    height, width = image_size
    image = {"dtype": "image", "shape": [height, width, 3], "names": ["height", "width", "channels"]}
    scalar = {"shape": [1], "names": None}
    return {
        IMAGE: dict(image),
        IMAGE_WITHDRAWN: dict(image),
        STATE: {"dtype": "float32", "shape": [2], "names": ["x", "y"]},
        CAPTURE_TIME: {"dtype": "float64", **scalar},
        ACTION: {"dtype": "float32", "shape": [2], "names": ["dx", "dy"]},
        ACTION_INDEX: {"dtype": "int64", **scalar},
        DONE: {"dtype": "bool", **scalar},
        "timestamp": {"dtype": "float32", **scalar},
        "frame_index": {"dtype": "int64", **scalar},
        "episode_index": {"dtype": "int64", **scalar},
        "index": {"dtype": "int64", **scalar},
        "task_index": {"dtype": "int64", **scalar},
    }


_DATA_SCHEMA_FIELDS = [
    (IMAGE, _IMAGE_TYPE), (IMAGE_WITHDRAWN, _IMAGE_TYPE), (STATE, _PAIR), (CAPTURE_TIME, pa.float64()),
    (ACTION, _PAIR), (ACTION_INDEX, pa.int64()), (DONE, pa.bool_()), ("timestamp", pa.float32()),
    ("frame_index", pa.int64()), ("episode_index", pa.int64()), ("index", pa.int64()),
    ("task_index", pa.int64()),
]


def _hf_features_metadata() -> bytes:
    # What `datasets` writes into a parquet file's metadata, so that it (and tools built on it)
    # decode the image columns as images without being told the features.
    value = {"_type": "Value"}
    hf = {IMAGE: {"_type": "Image"}, IMAGE_WITHDRAWN: {"_type": "Image"},
          STATE: {"_type": "Sequence", "feature": {**value, "dtype": "float32"}, "length": 2},
          CAPTURE_TIME: {**value, "dtype": "float64"},
          ACTION: {"_type": "Sequence", "feature": {**value, "dtype": "float32"}, "length": 2},
          ACTION_INDEX: {**value, "dtype": "int64"}, DONE: {**value, "dtype": "bool"},
          "timestamp": {**value, "dtype": "float32"}}
    hf.update({k: {**value, "dtype": "int64"} for k in ("frame_index", "episode_index", "index", "task_index")})
    return json.dumps({"info": {"features": hf}}).encode()


DATA_SCHEMA = pa.schema(_DATA_SCHEMA_FIELDS, metadata={b"huggingface": _hf_features_metadata()})


def _tasks_table(tasks: Sequence[str]) -> pa.Table:
    # LeRobot writes a pandas frame indexed by the task text (index name "task"); the pandas
    # metadata makes pandas.read_parquet give that index back, as LeRobot's load_tasks expects.
    pandas_meta = {
        "index_columns": ["task"],
        "column_indexes": [{"name": None, "field_name": None, "pandas_type": "unicode", "numpy_type": "object",
                            "metadata": {"encoding": "UTF-8"}}],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64",
             "metadata": None},
            {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object",
             "metadata": None},
        ],
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.2.3",
    }
    schema = pa.schema([("task_index", pa.int64()), ("task", pa.string())],
                       metadata={b"pandas": json.dumps(pandas_meta).encode()})
    return pa.table({"task_index": list(range(len(tasks))), "task": list(tasks)}, schema=schema)


# ----------------------------------------------------------------------------------------------
# Export


def _read_bytes(path: Path) -> bytes:
    data = path.read_bytes()
    if not data.startswith(PNG_SIGNATURE):
        raise EpisodeFormatError(f"{path}: not a PNG file")
    return data


def _episode_rows(episode, episode_index: int, first_index: int, task_index: int, fps: int) -> pa.Table:
    manifest = episode.manifest
    n = len(episode)
    frames = [_read_bytes(episode.path / f) for f in manifest["frames"]]
    withdrawn = ([_read_bytes(episode.path / f) for f in manifest["withdrawn_frames"]]
                 if manifest["withdrawn_frames"] else frames)
    moves = [parse_move(a) for a in manifest["actions"]]
    deltas = [list(m.delta) for m in moves] + [[0, 0]]
    action_index = [ACTIONS.index(m) if m in ACTIONS else -1 for m in moves] + [-1]
    columns = {
        IMAGE: [{"bytes": b, "path": None} for b in frames],
        IMAGE_WITHDRAWN: [{"bytes": b, "path": None} for b in withdrawn],
        STATE: [[float(x), float(y)] for x, y in manifest["cells"]],
        CAPTURE_TIME: [float(t) for t in manifest["timestamps"]],
        ACTION: deltas,
        ACTION_INDEX: action_index,
        DONE: [i == n - 1 for i in range(n)],
        "timestamp": [i / fps for i in range(n)],
        "frame_index": list(range(n)),
        "episode_index": [episode_index] * n,
        "index": list(range(first_index, first_index + n)),
        "task_index": [task_index] * n,
    }
    return pa.table(columns, schema=DATA_SCHEMA)


def _export_order(episodes: list) -> list:
    # LeRobot's splits are episode index ranges: the training episodes first, then validation.
    return sorted(episodes, key=lambda e: (e.split != "train", e.name))


STAT_NAMES = ("min", "max", "mean", "std", *(f"q{int(round(q * 100)):02d}" for q in QUANTILES), "count")
NUMERIC = (STATE, ACTION, CAPTURE_TIME, ACTION_INDEX, DONE, "timestamp", "frame_index", "episode_index", "index",
           "task_index")


def feature_stats(values: np.ndarray, image: bool) -> dict[str, np.ndarray]:
    """LeRobot's statistics of one feature's rows (N, ...): min, max, mean, std, q01 ... q99 per
    dimension and the count of rows; for images (N, H, W, 3) in [0, 1], per channel, shaped (3, 1, 1)."""
    flat = values.reshape(-1, 3) if image else values.reshape(len(values), -1).astype(np.float64)
    stats = {"min": flat.min(0), "max": flat.max(0), "mean": flat.mean(0), "std": flat.std(0)}
    quantiles = np.quantile(flat, QUANTILES, axis=0)  # one partition for all of them
    stats.update({name: q for name, q in zip(STAT_NAMES[4:-1], quantiles)})
    shape = (3, 1, 1) if image else (flat.shape[1],)
    stats = {k: v.reshape(shape) for k, v in stats.items()}
    stats["count"] = np.array([len(values)])
    return stats


class _Stats:
    """Each episode's statistics (the episodes index's ``stats/<feature>/<stat>`` columns, which
    LeRobot's dataset tools merge and split with) and the whole dataset's (``meta/stats.json``),
    from the same rows; images from the sampled frames only."""

    def __init__(self, image_stride: int) -> None:
        self.image_stride = image_stride
        self.rows: dict[str, list[np.ndarray]] = {}

    def episode(self, table: pa.Table) -> dict[str, dict[str, np.ndarray]]:
        values = {key: np.asarray(table.column(key).to_pylist(), dtype=np.float64) for key in NUMERIC}
        # Decoding every PNG would dominate the export: the images' statistics come from every
        # image_stride-th frame of each episode (its first among them).
        sampled = range(0, table.num_rows, self.image_stride)
        for key in (IMAGE, IMAGE_WITHDRAWN):
            column = table.column(key)
            values[key] = np.stack([_image_sample(column[i].as_py()["bytes"]) for i in sampled])
        for key, rows in values.items():
            self.rows.setdefault(key, []).append(rows)
        return {key: feature_stats(rows, key in (IMAGE, IMAGE_WITHDRAWN)) for key, rows in values.items()}

    def dataset(self) -> dict[str, dict[str, list]]:
        return {key: {k: v.tolist() for k, v in feature_stats(np.concatenate(parts), key in (IMAGE, IMAGE_WITHDRAWN)).items()}
                for key, parts in self.rows.items()}


def _stats_columns(stats: dict[str, dict[str, np.ndarray]]) -> dict[str, list]:
    # Flat, as LeRobot's flatten_dict names them; images' (3, 1, 1) as 3 values, which its tools reshape.
    return {f"stats/{key}/{name}": value.reshape(-1).tolist() for key, entry in stats.items()
            for name, value in entry.items()}


def _image_sample(png: bytes) -> np.ndarray:
    import cv2

    bgr = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    return bgr[::8, ::8, ::-1] / 255.0  # every 8th pixel is plenty for a mean and spread


def export_lerobot(data: Path | str, out: Path | str, tasks: Sequence[str] | None = None,
                   fps: int = DEFAULT_FPS, overwrite: bool = False,
                   progress: Callable[[str], None] | None = None) -> ExportSummary:
    """Write the episodes under ``data`` (those whose manifest task is in ``tasks``, e.g.
    ``["movetopos", "primitive"]``; default all) as a LeRobotDataset v3.0 folder ``out``.

    The folder is assembled beside ``out`` and renamed into place at the end: a failed or killed
    export leaves no half dataset. An ``out`` that exists is replaced only with ``overwrite``."""
    data, out = Path(data), Path(out)
    if fps <= 0:
        raise ValueError(f"--fps must be positive, got {fps}")
    episodes = _load_for_export(data, tasks)
    _check_out(out, overwrite, "dataset", data)
    sizes = {tuple(e.image_size) for e in episodes}
    if len(sizes) != 1:
        raise ValueError(f"{data}: episodes of several image sizes {sorted(sizes)}; a LeRobot dataset's "
                         f"image feature has one shape: export them separately (--task)")
    episodes = _export_order(episodes)
    task_list = sorted({task_string(e.manifest) for e in episodes})
    task_index = {t: i for i, t in enumerate(task_list)}
    say = progress or (lambda _line: None)

    image_stride = max(1, math.ceil(sum(len(e) for e in episodes) / IMAGE_STATS_FRAMES))  # ~100 frames
    partial = _partial_beside(out, say)
    try:
        stats, data_files, episode_rows, total = _Stats(image_stride), _DataFiles(partial), [], 0
        for number, episode in enumerate(episodes):
            task = task_string(episode.manifest)
            table = _episode_rows(episode, number, total, task_index[task], fps)
            chunk_index, file_index = data_files.write(table)
            episode_rows.append({**_episode_row(episode, number, task, total, chunk_index, file_index),
                                 **_stats_columns(stats.episode(table))})
            total += len(episode)
            say(f"lfp export: {number + 1}/{len(episodes)} {episode.name} ({len(episode)} frames)")
        data_files.close()

        _write_parquet(pa.Table.from_pylist(episode_rows, schema=_episodes_schema(episode_rows[0])),
                       partial / EPISODES_PATH.format(chunk_index=0, file_index=0))
        _write_parquet(_tasks_table(task_list), partial / TASKS_PATH)
        n_train = sum(e.split == "train" for e in episodes)
        splits = {"train": f"0:{n_train}"}
        if n_train < len(episodes):
            splits["val"] = f"{n_train}:{len(episodes)}"
        info = {
            "codebase_version": CODEBASE_VERSION,
            "robot_type": ROBOT_TYPE,
            "total_episodes": len(episodes),
            "total_frames": total,
            "total_tasks": len(task_list),
            "chunks_size": CHUNKS_SIZE,
            "data_files_size_in_mb": DATA_FILES_SIZE_IN_MB,
            "video_files_size_in_mb": VIDEO_FILES_SIZE_IN_MB,
            "fps": fps,
            "splits": splits,
            "data_path": DATA_PATH,
            "video_path": None,
            "features": features(next(iter(sizes))),
        }
        _write_json(partial / INFO_PATH, info)
        _write_json(partial / STATS_PATH, stats.dataset())
        _move_into_place(partial, out)
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        raise
    return ExportSummary(out, len(episodes), total, tuple(task_list), data_files.count)


class _DataFiles:
    """The data parquet files, written as LeRobot writes them: episode after episode, one row group
    each, an episode never split; the next file once one reaches DATA_FILES_SIZE_IN_MB, the next
    chunk folder after CHUNKS_SIZE files."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.chunk_index = self.file_index = self.count = 0
        self.writer: pq.ParquetWriter | None = None
        self.bytes = 0

    def _path(self) -> Path:
        return self.root / DATA_PATH.format(chunk_index=self.chunk_index, file_index=self.file_index)

    def write(self, table: pa.Table) -> tuple[int, int]:
        """Write one episode's rows; return the (chunk, file) index it went to."""
        if self.writer is not None and self.bytes + table.nbytes >= DATA_FILES_SIZE_IN_MB * 1024 * 1024:
            self.close()
            self.file_index += 1
            if self.file_index == CHUNKS_SIZE:
                self.chunk_index, self.file_index = self.chunk_index + 1, 0
        if self.writer is None:
            self._path().parent.mkdir(parents=True, exist_ok=True)
            self.writer, self.bytes = pq.ParquetWriter(self._path(), DATA_SCHEMA, compression="snappy"), 0
            self.count += 1
        self.writer.write_table(table)
        self.bytes += table.nbytes
        return self.chunk_index, self.file_index

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
            fsync_file(self._path())
            self.writer = None


_EPISODES_SCHEMA = pa.schema([
    ("episode_index", pa.int64()), ("tasks", pa.list_(pa.string())), ("length", pa.int64()),
    ("data/chunk_index", pa.int64()), ("data/file_index", pa.int64()),
    ("dataset_from_index", pa.int64()), ("dataset_to_index", pa.int64()),
    ("meta/episodes/chunk_index", pa.int64()), ("meta/episodes/file_index", pa.int64()),
    (NAME_COLUMN, pa.string()), (MANIFEST_COLUMN, pa.string()), (BACKGROUND_COLUMN, pa.binary()),
])


def _episodes_schema(row: dict) -> pa.Schema:
    stats = [pa.field(k, pa.list_(pa.int64() if k.endswith("/count") else pa.float64()))
             for k in row if k.startswith("stats/")]
    return pa.schema([*_EPISODES_SCHEMA, *stats])


def _episode_row(episode, number: int, task: str, first: int, chunk_index: int, file_index: int) -> dict:
    manifest = episode.manifest
    background = _read_bytes(episode.path / manifest["background"]) if manifest.get("background") else None
    return {
        "episode_index": number, "tasks": [task], "length": len(episode),
        "data/chunk_index": chunk_index, "data/file_index": file_index,
        "dataset_from_index": first, "dataset_to_index": first + len(episode),
        "meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0,
        NAME_COLUMN: episode.name,
        MANIFEST_COLUMN: (episode.path / MANIFEST).read_text(encoding="utf-8"),
        BACKGROUND_COLUMN: background,
    }


def _load_for_export(data: Path, tasks: Sequence[str] | None) -> list:
    if not data.is_dir():
        raise ValueError(f"--data {data}: no such folder of episodes")
    episodes = load_episodes(data)
    if not episodes:
        raise ValueError(f"--data {data}: no complete episodes there (lfp collect writes them)")
    if tasks:
        wanted = set(tasks)
        known = sorted({e.task for e in episodes})
        unknown = sorted(wanted - set(known))
        if unknown:
            raise ValueError(f"--task {', '.join(unknown)}: no episodes of it in {data} "
                             f"(it holds: {', '.join(known)})")
        episodes = [e for e in episodes if e.task in wanted]
    return episodes


# ----------------------------------------------------------------------------------------------
# Import


def import_lerobot(dataset: Path | str, out: Path | str, overwrite: bool = False,
                   progress: Callable[[str], None] | None = None) -> list[str]:
    """Read a LeRobotDataset v3.0 folder that ``export_lerobot`` wrote back into episodes under
    ``out``; return their names. Frames and manifests come back byte for byte, after each is
    checked against the frames' columns. ``out`` is assembled beside itself and renamed into place."""
    dataset, out = Path(dataset), Path(out)
    info = _read_info(dataset)
    episodes = _read_parquet(dataset, EPISODES_PATH.format(chunk_index=0, file_index=0), "episodes index")
    extra = sorted(p.relative_to(dataset).as_posix() for p in (dataset / "meta" / "episodes").glob("*/*.parquet"))
    if len(extra) != 1:
        raise LeRobotFormatError(f"{dataset}: episodes index in {len(extra)} files ({', '.join(extra)}); "
                                 "lfp export writes one")
    if MANIFEST_COLUMN not in episodes.column_names:
        raise LeRobotFormatError(f"{dataset}: its episodes carry no {MANIFEST_COLUMN} column: not written by "
                                 "lfp export, and a LeRobot dataset alone lacks the grid cells and camera an "
                                 "episode needs")
    _check_columns(dataset, EPISODES_PATH.format(chunk_index=0, file_index=0), episodes, _EPISODES_SCHEMA.names)
    if episodes.num_rows != info["total_episodes"]:
        raise LeRobotFormatError(f"{dataset / INFO_PATH}: total_episodes {info['total_episodes']}, the "
                                 f"episodes index holds {episodes.num_rows}")
    _check_out(out, overwrite, "episodes", dataset)
    say = progress or (lambda _line: None)
    rows = episodes.to_pylist()
    names = []
    partial = _partial_beside(out, say)
    try:
        tables: dict[tuple[int, int], pa.Table] = {}
        for number, row in enumerate(rows):
            key = (row["data/chunk_index"], row["data/file_index"])
            if key not in tables:
                relative = info["data_path"].format(chunk_index=key[0], file_index=key[1])
                tables = {key: _read_parquet(dataset, relative, "data file")}  # one file in memory at a time
                _check_columns(dataset, relative, tables[key], DATA_SCHEMA.names)
            name = _import_episode(dataset, tables[key], row, partial)
            names.append(name)
            say(f"lfp import: {number + 1}/{len(rows)} {name} ({row['length']} frames)")
        if len(set(names)) != len(names):
            raise LeRobotFormatError(f"{dataset}: an episode name appears twice in {MANIFEST_COLUMN}")
        store = EpisodeStore(partial)
        for name in names:  # the project's own reader accepts every episode before it is in place
            store.load(name)
        _move_into_place(partial, out)
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        raise
    return names


def _import_episode(dataset: Path, table: pa.Table, row: dict, partial: Path) -> str:
    where = f"{dataset}: episode {row['episode_index']}"
    try:
        manifest = json.loads(row[MANIFEST_COLUMN])
        name = manifest["name"]
    except (TypeError, json.JSONDecodeError, KeyError) as e:
        raise LeRobotFormatError(f"{where}: {MANIFEST_COLUMN} is not an episode manifest: {e}") from None
    where = f"{where} ({name})"
    start, stop = row["dataset_from_index"], row["dataset_to_index"]
    index = table.column("index").to_numpy()
    mask = (index >= start) & (index < stop)
    rows = table.filter(pa.array(mask))
    frames = rows.to_pydict()
    n = rows.num_rows
    if n != stop - start or n != row["length"] or frames["episode_index"] != [row["episode_index"]] * n \
            or frames["frame_index"] != list(range(n)):
        raise LeRobotFormatError(f"{where}: rows {start}:{stop} of its data file do not hold its {row['length']} "
                                 "frames in order")
    cells = [[int(v) for v in s] for s in frames[STATE]]
    try:
        moves = [move_of(int(dx), int(dy)).value for dx, dy in frames[ACTION][:-1]]
    except (TypeError, ValueError) as e:
        raise LeRobotFormatError(f"{where}: {ACTION} holds a move that is none: {e}") from None
    problems = []
    if cells != manifest.get("cells"):
        problems.append(f"{STATE} differs from the manifest's cells")
    if moves != manifest.get("actions"):
        problems.append(f"{ACTION} differs from the manifest's actions")
    if frames[CAPTURE_TIME] != manifest.get("timestamps"):
        problems.append(f"{CAPTURE_TIME} differs from the manifest's timestamps")
    if len(manifest.get("frames", ())) != n:
        problems.append(f"the manifest names {len(manifest.get('frames', ()))} frames")
    if problems:
        raise LeRobotFormatError(f"{where}: {'; '.join(problems)}")
    try:  # names from the dataset become paths: plain file names only, nothing like ../
        for file_name in [name, *manifest["frames"], *manifest["withdrawn_frames"],
                          *([manifest["background"]] if manifest.get("background") else [])]:
            check_episode_name(file_name)
    except (KeyError, TypeError, ValueError) as e:
        raise LeRobotFormatError(f"{where}: its manifest names a file badly: {e}") from None
    folder = partial / name
    try:
        folder.mkdir()
    except (FileExistsError, OSError) as e:
        raise LeRobotFormatError(f"{where}: cannot make its folder: {e}") from None
    image_size = tuple(manifest["image_size"])
    files = list(zip(manifest["frames"], frames[IMAGE]))
    files += list(zip(manifest["withdrawn_frames"], frames[IMAGE_WITHDRAWN]))
    for file_name, image in files:
        _write_png(folder / file_name, image and image.get("bytes"), image_size, where)
    if manifest.get("background"):
        _write_png(folder / manifest["background"], row[BACKGROUND_COLUMN], image_size, where)
    with open(folder / MANIFEST, "w", encoding="utf-8") as f:  # written last, as lfp_baxter.lfp.datasets.episodes does
        f.write(row[MANIFEST_COLUMN])
        f.flush()
        os.fsync(f.fileno())
    fsync_dir(folder)
    return name


def _write_png(path: Path, data: bytes | None, image_size: tuple[int, int], where: str) -> None:
    if not data or not data.startswith(PNG_SIGNATURE) or len(data) < 24:
        raise LeRobotFormatError(f"{where}: {path.name} is not a PNG image in the dataset")
    width, height = struct.unpack(">II", data[16:24])  # the IHDR chunk, first after the signature
    if (height, width) != image_size:
        raise LeRobotFormatError(f"{where}: {path.name} is {height}x{width}, its manifest says "
                                 f"{image_size[0]}x{image_size[1]}")
    path.write_bytes(data)
    fsync_file(path)


def _read_info(dataset: Path) -> dict:
    if not dataset.is_dir():
        raise LeRobotFormatError(f"--data {dataset}: no such folder")
    path = dataset / INFO_PATH
    if not path.is_file():
        raise LeRobotFormatError(f"{path}: missing: {dataset} is not a LeRobot dataset")
    try:
        info = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise LeRobotFormatError(f"{path}: unreadable: {e}") from None
    if not isinstance(info, dict):
        raise LeRobotFormatError(f"{path}: not a JSON object")
    version = info.get("codebase_version")
    if version != CODEBASE_VERSION:
        raise LeRobotFormatError(f"{path}: codebase_version {version!r}; this reads LeRobotDataset "
                                 f"{CODEBASE_VERSION} only (LeRobot's convert_dataset_v21_to_v30 converts a v2.1 one)")
    missing = [k for k in ("fps", "features", "total_episodes", "total_frames", "data_path") if k not in info]
    if missing:
        raise LeRobotFormatError(f"{path}: missing keys {', '.join(missing)}")
    expected = {k: v["dtype"] for k, v in features((1, 1)).items()}
    given = {k: v.get("dtype") for k, v in info["features"].items() if isinstance(v, dict)}
    wrong = sorted(k for k, dtype in expected.items() if given.get(k) != dtype)
    if wrong:
        raise LeRobotFormatError(f"{path}: features {', '.join(wrong)} missing or of another dtype "
                                 f"(expected {', '.join(f'{k}: {expected[k]}' for k in wrong)})")
    return info


def _read_parquet(dataset: Path, relative: str, what: str) -> pa.Table:
    path = dataset / relative
    if not path.is_file():
        raise LeRobotFormatError(f"{path}: missing ({what} of the dataset)")
    try:
        return pq.read_table(path)
    except (OSError, pa.ArrowException) as e:
        raise LeRobotFormatError(f"{path}: unreadable {what}: {e}") from None


def _check_columns(dataset: Path, relative: str, table: pa.Table, names: Sequence[str]) -> None:
    missing = [n for n in names if n not in table.column_names]
    if missing:
        raise LeRobotFormatError(f"{dataset / relative}: missing columns {', '.join(missing)}")


# ----------------------------------------------------------------------------------------------
# Files


def _check_out(out: Path, overwrite: bool, what: str, source: Path) -> None:
    # Replacing --out must never remove what is being read.
    out_full, source_full = out.resolve(), source.resolve()
    if out_full == source_full or out_full in source_full.parents or source_full in out_full.parents:
        raise ValueError(f"--out {out}: the same folder as --data {source}, or one holding the other; "
                         f"write the {what} elsewhere")
    for existing in (out, *out.parents):
        if existing.exists():
            if not existing.is_dir():
                raise ValueError(f"--out {out}: {existing} is a file, not a folder")
            break
    if out.exists() and any(out.iterdir()) and not overwrite:
        raise ValueError(f"--out {out}: exists and is not empty; give --overwrite to replace it "
                         f"with the {what}")


def _partial_beside(out: Path, say: Callable[[str], None]) -> Path:
    """A new hidden folder beside ``out`` to assemble it in; those a killed run left are removed."""
    out.parent.mkdir(parents=True, exist_ok=True)
    left = [p for p in out.parent.glob(f".partial-{out.name}-*") if p.is_dir()]
    for path in left:
        shutil.rmtree(path)
    if left:
        say(f"removed {len(left)} partial folder(s) of {out.name} that an interrupted run left")
    return Path(tempfile.mkdtemp(prefix=f".partial-{out.name}-", dir=out.parent))


def _move_into_place(partial: Path, out: Path) -> None:
    # A folder cannot be renamed over a non-empty one: the old one is moved aside first, so a crash
    # in between leaves only hidden .partial-* folders beside ``out``.
    for path in sorted(partial.rglob("*"), reverse=True):
        if path.is_dir():
            fsync_dir(path)
    fsync_dir(partial)
    old = None
    if out.exists():
        old = Path(tempfile.mkdtemp(prefix=f".partial-{out.name}-old-", dir=out.parent))
        os.rename(out, old / out.name)
    os.rename(partial, out)
    fsync_dir(out.parent)
    if old is not None:
        shutil.rmtree(old)


def _write_parquet(table: pa.Table, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, path, compression="snappy")
    fsync_file(path)


def _write_json(path: Path, obj) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(obj, indent=4, allow_nan=False) + "\n"
    with open(path, "w", encoding="utf-8") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())


def print_progress(line: str) -> None:
    print(line, file=sys.stderr, flush=True)
