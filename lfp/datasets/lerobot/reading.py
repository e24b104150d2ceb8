"""Import: a LeRobotDataset v3.0 folder that ``export_lerobot`` wrote, read back into episodes
(``import_lerobot``), each checked against the frames' columns before it is written."""

from __future__ import annotations

import json
import os
import struct
from collections.abc import Callable, Sequence
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from lfp_baxter.core.atomic_files import atomic_folder, fsync_dir, fsync_file
from lfp_baxter.core.grid import move_of
from lfp_baxter.core.json_files import read_json_object
from lfp_baxter.lfp.datasets.episodes import MANIFEST, EpisodeStore
from lfp_baxter.lfp.datasets.lerobot.layout import (
    ACTION, BACKGROUND_COLUMN, CAPTURE_TIME, CODEBASE_VERSION, DATA_SCHEMA, EPISODES_PATH, EPISODES_SCHEMA, IMAGE,
    IMAGE_WITHDRAWN, INFO_PATH, MANIFEST_COLUMN, PNG_SIGNATURE, STATE, LeRobotFormatError, features)
from lfp_baxter.lfp.datasets.lerobot.out_folder import check_out, discard_leftovers
from lfp_baxter.lfp.tasks.catalogue import check_episode_name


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
    _check_columns(dataset, EPISODES_PATH.format(chunk_index=0, file_index=0), episodes, EPISODES_SCHEMA.names)
    if episodes.num_rows != info["total_episodes"]:
        raise LeRobotFormatError(f"{dataset / INFO_PATH}: total_episodes {info['total_episodes']}, the "
                                 f"episodes index holds {episodes.num_rows}")
    check_out(out, overwrite, "episodes", dataset)
    say = progress or (lambda _line: None)
    rows = episodes.to_pylist()
    names = []
    discard_leftovers(out, say)
    with atomic_folder(out) as partial:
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
    info = read_json_object(path, LeRobotFormatError)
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
