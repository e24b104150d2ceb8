"""Training material for the six predictors: which episodes feed which network, cut into windows.

The paper trains one expert predictor per task (on that task's human demonstrations) and one
predictor per robot action (on that action's primitive runs), on sequences of nt = 5 frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lfp.episodes import Episode, EpisodeStore
from lfp.grid import ACTIONS
from lfp.tasks import TASKS, TRAIN, VAL, EpisodeSpec, demonstration_episodes, primitive_episodes
from lfp.view import GridView

#: The six networks: one expert per task, then one per action (ACTIONS order).
PREDICTORS: tuple[str, ...] = (*TASKS, *(a.value for a in ACTIONS))


def is_expert(predictor: str) -> bool:
    return predictor in TASKS


def predictor_episodes(predictor: str, split: str) -> tuple[EpisodeSpec, ...]:
    """The episodes a predictor trains (``TRAIN``) or is validated (``VAL``) on."""
    if predictor not in PREDICTORS:
        raise ValueError(f"unknown predictor {predictor!r}; expected one of: {', '.join(PREDICTORS)}")
    if split not in (TRAIN, VAL):
        raise ValueError(f"split must be {TRAIN!r} or {VAL!r}, got {split!r}")
    specs = demonstration_episodes(predictor) if is_expert(predictor) else primitive_episodes(predictor)
    return tuple(s for s in specs if s.split == split)


def windows(frames: np.ndarray, length: int) -> np.ndarray:
    """Every run of ``length`` consecutive frames: (T, C, H, W) -> (T - length + 1, length, C, H, W)."""
    if length < 2:
        raise ValueError(f"a window needs at least 2 frames, got {length}")
    count = len(frames) - length + 1
    if count <= 0:
        return np.empty((0, length, *frames.shape[1:]), dtype=frames.dtype)
    return np.stack([frames[i : i + length] for i in range(count)])


@dataclass(frozen=True)
class SequenceSet:
    """Windows of one length for one predictor and split, as float32 arrays in [0, 1]."""

    predictor: str
    split: str
    sequences: np.ndarray  # (N, nt, C, H, W)
    episodes: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.sequences)


def load_views(store: EpisodeStore, names, height: int, width: int) -> dict[str, np.ndarray]:
    """Each episode's frames seen through the grid view: name -> (T, 3, height, width)."""
    views = {}
    for name in names:
        episode: Episode = store.load(name)
        view = GridView.from_camera(episode.manifest["camera"], height, width)
        views[name] = view.many(episode.frames())
    return views


def build_sequences(views: dict[str, np.ndarray], predictor: str, split: str, length: int) -> SequenceSet:
    names = tuple(spec.name for spec in predictor_episodes(predictor, split))
    missing = [n for n in names if n not in views]
    if missing:
        raise ValueError(f"{predictor} {split}: episodes not collected: {', '.join(missing)}")
    cut = [windows(views[n], length) for n in names]
    return SequenceSet(predictor, split, np.concatenate(cut), names)
