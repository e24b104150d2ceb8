"""The LeRobotDataset v3.0 layout this package writes and reads: the folder's files, the columns
of its parquet files and their schemas, and ``info.json``'s features::

    DATASET/meta/info.json                              codebase_version "v3.0", fps, features, totals
    DATASET/meta/tasks.parquet                          task (the index) -> task_index
    DATASET/meta/stats.json                             min/max/mean/std/count/quantiles per feature
    DATASET/meta/episodes/chunk-000/file-000.parquet    one row per episode: its rows, files, tasks
    DATASET/data/chunk-000/file-000.parquet             one row per frame (one row group per episode)
"""

from __future__ import annotations

import json
from collections.abc import Sequence

import pyarrow as pa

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


def tasks_table(tasks: Sequence[str]) -> pa.Table:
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


EPISODES_SCHEMA = pa.schema([
    ("episode_index", pa.int64()), ("tasks", pa.list_(pa.string())), ("length", pa.int64()),
    ("data/chunk_index", pa.int64()), ("data/file_index", pa.int64()),
    ("dataset_from_index", pa.int64()), ("dataset_to_index", pa.int64()),
    ("meta/episodes/chunk_index", pa.int64()), ("meta/episodes/file_index", pa.int64()),
    (NAME_COLUMN, pa.string()), (MANIFEST_COLUMN, pa.string()), (BACKGROUND_COLUMN, pa.binary()),
])


def episodes_schema(row: dict) -> pa.Schema:
    stats = [pa.field(k, pa.list_(pa.int64() if k.endswith("/count") else pa.float64()))
             for k in row if k.startswith("stats/")]
    return pa.schema([*EPISODES_SCHEMA, *stats])
