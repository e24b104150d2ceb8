"""Training material for the six predictors: which episodes feed which network, cut into windows.

The paper trains one expert predictor per task (on that task's human demonstrations) and one
predictor per robot action (on that action's primitive runs), on sequences of nt = 5 frames. An
expert is named after its task: the paper's two, or any task file's (``lfp_baxter.lfp.tasks.catalogue.get_task``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from lfp_baxter.lfp.datasets.episodes import Episode, EpisodeStore
from lfp_baxter.core.grid import ACTIONS
from lfp_baxter.lfp.tasks.catalogue import TASKS, TRAIN, VAL, EpisodeSpec, demonstration_episodes, get_task, primitive_episodes
from lfp_baxter.lfp.observation.puck_colour import COLOUR_TOLERANCE, puck_colour_at
from lfp_baxter.lfp.observation.room_light import RoomError, RoomReference, check_normalisation
from lfp_baxter.lfp.observation.grid_view import GridView

ACTION_PREDICTORS: tuple[str, ...] = tuple(a.value for a in ACTIONS)
#: The paper's six networks: one expert per task, then one per action (ACTIONS order).
PREDICTORS: tuple[str, ...] = (*TASKS, *ACTION_PREDICTORS)


def predictors_for(tasks) -> tuple[str, ...]:
    """The networks the policy needs for ``tasks`` (names or Tasks): their experts, then the four
    action predictors."""
    return (*(get_task(t).name for t in tasks), *ACTION_PREDICTORS)


def is_expert(predictor: str) -> bool:
    return predictor not in ACTION_PREDICTORS


def predictor_episodes(predictor: str, split: str) -> tuple[EpisodeSpec, ...]:
    """The episodes a predictor trains (``TRAIN``) or is validated (``VAL``) on."""
    if is_expert(predictor):
        try:
            get_task(predictor)
        except ValueError:
            raise ValueError(f"unknown predictor {predictor!r}: neither an action ({', '.join(ACTION_PREDICTORS)}) "
                             "nor a known task (give a task file with --task)") from None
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


#: How the experts' training material treats the human's arm: ``keep`` the paper's frames, arm in
#: view; ``remove`` the frames taken with the hand withdrawn (what the robot's arm-removed images
#: look like); ``both`` the windows of each.
HUMAN_ARM_OPTIONS: tuple[str, ...] = ("keep", "remove", "both")
#: What ``lfp train`` and ``lfp reproduce`` train the experts on; the others are the ablation's
#: (lfp_baxter.lfp.experimental.options).
PRODUCT_HUMAN_ARM = "both"


@dataclass(frozen=True)
class EpisodeViews:
    """One episode's frames through the grid view, (T, 3, H, W), and (demonstrations) the frames
    with the hand withdrawn."""

    frames: np.ndarray
    withdrawn: np.ndarray | None = None


def training_room(store: EpisodeStore, height: int, width: int, method: str) -> RoomReference | None:
    """The room the networks learn in (:mod:`lfp_baxter.lfp.observation.room_light`): the per-pixel median of the background
    views of every episode in ``store`` that has one, so every predictor trained from one data
    folder shares it (however the predictors are split over processes). None: no episode has a
    background and ``method`` is "none".

    With a normalisation, also the training puck's colour (:mod:`lfp_baxter.lfp.observation.puck_colour`): measured in
    each episode's first view (the hand withdrawn, where the episode has such frames), mapped
    into the room's light, at the cell the episode starts in. Episodes recorded with pucks of
    different shades (``lfp collect --randomise-rooms``) have no one training colour: then None,
    and the policy leaves every puck as it is."""
    check_normalisation(method)
    backgrounds, firsts = [], []
    for name in store.names():
        episode = store.load(name)
        if episode.has_background:
            view = GridView.from_camera(episode.manifest["camera"], height, width)
            backgrounds.append(view(episode.background()))
            firsts.append((view(episode.frame(0, withdrawn=episode.has_withdrawn_frames)), episode.cells[0]))
    if not backgrounds:
        if method == "none":
            return None
        raise RoomError(f"no episode in {store.root} holds a background of its room (normalisation {method!r}): "
                        f"record them again with lfp collect, or train with --normalise none")
    room = RoomReference.from_backgrounds(method, backgrounds)
    if method == "none":
        return room
    samples = [(room.normaliser(background)(first), cell) for background, (first, cell) in zip(backgrounds, firsts)]
    colours = np.stack([puck_colour_at(view, room.background, cell) for view, cell in samples])
    spread = np.percentile(colours, 90, axis=0) - np.percentile(colours, 10, axis=0)
    if spread.max() > COLOUR_TOLERANCE:
        return room
    return dataclasses.replace(room, puck_colour=np.median(colours, axis=0))


def load_views(store: EpisodeStore, names, height: int, width: int,
               room: RoomReference | None = None) -> dict[str, EpisodeViews]:
    """Each episode's frames seen through the grid view; with ``room``, mapped from the light of
    the room each was recorded in into the room's (by the episode's own background)."""
    views = {}
    for name in names:
        episode: Episode = store.load(name)
        view = GridView.from_camera(episode.manifest["camera"], height, width)
        frames = view.many(episode.frames())
        withdrawn = view.many(episode.frames(withdrawn=True)) if episode.has_withdrawn_frames else None
        if room is not None and room.method != "none":
            normalise = room.normaliser(view(episode.background()))
            frames, withdrawn = normalise(frames), None if withdrawn is None else normalise(withdrawn)
        views[name] = EpisodeViews(frames, withdrawn)
    return views


def build_sequences(views: dict[str, EpisodeViews], predictor: str, split: str, length: int,
                    human_arm: str = "keep") -> SequenceSet:
    """The predictor's windows of ``length`` frames for ``split``; an expert's as ``human_arm`` says
    (the action predictors' episodes have no human in them, so it does not apply to them)."""
    if human_arm not in HUMAN_ARM_OPTIONS:
        raise ValueError(f"unknown human-arm option {human_arm!r}; expected one of {', '.join(HUMAN_ARM_OPTIONS)}")
    names = tuple(spec.name for spec in predictor_episodes(predictor, split))
    missing = [n for n in names if n not in views]
    if missing:
        raise ValueError(f"{predictor} {split}: episodes not collected: {', '.join(missing)}")
    streams = ("frames",) if not is_expert(predictor) or human_arm == "keep" else \
        ("withdrawn",) if human_arm == "remove" else ("frames", "withdrawn")
    cut = []
    for stream in streams:
        for name in names:
            frames = getattr(views[name], stream)
            if frames is None:
                raise ValueError(f"{predictor} {split}: episode {name} has no frames with the hand withdrawn "
                                 f"(human-arm option {human_arm!r}); record it again with lfp collect")
            cut.append(windows(frames, length))
    return SequenceSet(predictor, split, np.concatenate(cut), names)
