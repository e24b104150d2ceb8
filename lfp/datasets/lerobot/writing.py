"""Export: a folder of episodes written as a LeRobotDataset v3.0 folder (``export_lerobot``)."""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from lfp_baxter.core.atomic_files import atomic_folder, fsync_file
from lfp_baxter.core.grid import ACTIONS, parse_move
from lfp_baxter.lfp.datasets.episodes import MANIFEST, EpisodeFormatError, load_episodes
from lfp_baxter.lfp.datasets.lerobot.layout import (
    ACTION, ACTION_INDEX, BACKGROUND_COLUMN, CAPTURE_TIME, CHUNKS_SIZE, CODEBASE_VERSION, DATA_FILES_SIZE_IN_MB,
    DATA_PATH, DATA_SCHEMA, DEFAULT_FPS, DONE, EPISODES_PATH, IMAGE, IMAGE_WITHDRAWN, INFO_PATH, MANIFEST_COLUMN,
    NAME_COLUMN, PNG_SIGNATURE, ROBOT_TYPE, STATE, STATS_PATH, TASKS_PATH, VIDEO_FILES_SIZE_IN_MB, episodes_schema,
    features, task_string, tasks_table)
from lfp_baxter.lfp.datasets.lerobot.out_folder import check_out, discard_leftovers
from lfp_baxter.lfp.datasets.lerobot.stats import IMAGE_STATS_FRAMES, EpisodeStats, stats_columns


@dataclass(frozen=True)
class ExportSummary:
    path: Path
    episodes: int
    frames: int
    tasks: tuple[str, ...]
    data_files: int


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
    check_out(out, overwrite, "dataset", data)
    sizes = {tuple(e.image_size) for e in episodes}
    if len(sizes) != 1:
        raise ValueError(f"{data}: episodes of several image sizes {sorted(sizes)}; a LeRobot dataset's "
                         f"image feature has one shape: export them separately (--task)")
    episodes = _export_order(episodes)
    task_list = sorted({task_string(e.manifest) for e in episodes})
    task_index = {t: i for i, t in enumerate(task_list)}
    say = progress or (lambda _line: None)

    image_stride = max(1, math.ceil(sum(len(e) for e in episodes) / IMAGE_STATS_FRAMES))  # ~100 frames
    discard_leftovers(out, say)
    with atomic_folder(out) as partial:
        stats, data_files, episode_rows, total = EpisodeStats(image_stride), _DataFiles(partial), [], 0
        for number, episode in enumerate(episodes):
            task = task_string(episode.manifest)
            table = _episode_rows(episode, number, total, task_index[task], fps)
            chunk_index, file_index = data_files.write(table)
            episode_rows.append({**_episode_row(episode, number, task, total, chunk_index, file_index),
                                 **stats_columns(stats.episode(table))})
            total += len(episode)
            say(f"lfp export: {number + 1}/{len(episodes)} {episode.name} ({len(episode)} frames)")
        data_files.close()

        _write_parquet(pa.Table.from_pylist(episode_rows, schema=episodes_schema(episode_rows[0])),
                       partial / EPISODES_PATH.format(chunk_index=0, file_index=0))
        _write_parquet(tasks_table(task_list), partial / TASKS_PATH)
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
