"""LeRobot's statistics: each episode's (the episodes index's ``stats/<feature>/<stat>`` columns,
which LeRobot's dataset tools merge and split with) and the whole dataset's (``meta/stats.json``),
from the same rows; the images' from a sample of the frames, decoded with OpenCV.
"""

from __future__ import annotations

import cv2
import numpy as np
import pyarrow as pa

from lfp_baxter.lfp.datasets.lerobot.layout import (ACTION, ACTION_INDEX, CAPTURE_TIME, DONE, IMAGE, IMAGE_WITHDRAWN,
                                                    STATE)

QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)  # LeRobot's, as q01 ... q99 in stats.json
IMAGE_STATS_FRAMES = 100  # about how many frames the image statistics are taken from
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


class EpisodeStats:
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


def stats_columns(stats: dict[str, dict[str, np.ndarray]]) -> dict[str, list]:
    # Flat, as LeRobot's flatten_dict names them; images' (3, 1, 1) as 3 values, which its tools reshape.
    return {f"stats/{key}/{name}": value.reshape(-1).tolist() for key, entry in stats.items()
            for name, value in entry.items()}


def _image_sample(png: bytes) -> np.ndarray:
    bgr = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    return bgr[::8, ::8, ::-1] / 255.0  # every 8th pixel is plenty for a mean and spread
