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

* ``layout``: the v3.0 folder's files, columns, schemas and features;
* ``writing``: the export (``export_lerobot``);
* ``reading``: the import (``import_lerobot``);
* ``stats``: each episode's statistics and the dataset's;
* ``out_folder``: the folder either writes, swapped into place whole.
"""

from lfp_baxter.lfp.datasets.lerobot.layout import CODEBASE_VERSION, DEFAULT_FPS, LeRobotFormatError, task_string
from lfp_baxter.lfp.datasets.lerobot.out_folder import print_progress
from lfp_baxter.lfp.datasets.lerobot.reading import import_lerobot
from lfp_baxter.lfp.datasets.lerobot.writing import ExportSummary, export_lerobot

__all__ = ["CODEBASE_VERSION", "DEFAULT_FPS", "ExportSummary", "LeRobotFormatError", "export_lerobot",
           "import_lerobot", "print_progress", "task_string"]
