"""Recorded episodes on disk: one folder per episode, PNG frames plus a JSON manifest.

Layout::

    ROOT/<episode name>/manifest.json
    ROOT/<episode name>/frame_0000.png, frame_0001.png, ...
    ROOT/<episode name>/withdrawn_0000.png, ...   (demonstrations: the human's hand drawn back)
    ROOT/<episode name>/background.png            (the empty scene of the room it was recorded in)

An episode is written into a hidden ``ROOT/.partial-<name>-<random>`` folder and renamed into
place only once its frames and then its manifest (written last) are fsynced, so a folder is
complete exactly when its manifest parses, has the current ``FORMAT_VERSION`` and names frame
files that exist.
A killed writer leaves only ``.partial-*`` folders, which ``discard_partials`` removes.
Images in memory are RGB uint8 arrays of shape (H, W, 3).
"""

from __future__ import annotations

import json
import math
import os
import shutil
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Sequence

import numpy as np

from lfp_baxter.core.atomic_files import atomic_folder, fsync_file, partial_folders
from lfp_baxter.core.grid import Cell, HumanMove, parse_move
from lfp_baxter.core.json_files import read_json_object
from lfp_baxter.lfp.tasks.catalogue import EpisodeSpec, check_episode_name

FORMAT_VERSION = 2  # 2: demonstrations also hold frames with the human's hand withdrawn
MANIFEST = "manifest.json"
BACKGROUND = "background.png"

_REQUIRED_KEYS = (
    "format_version", "name", "task", "kind", "split", "action", "cells", "actions",
    "frames", "withdrawn_frames", "timestamps", "image_size", "camera", "source", "created_utc",
)


class EpisodeFormatError(ValueError):
    """An episode on disk is missing, incomplete, of another format version, or corrupt."""


def frame_file_name(index: int) -> str:
    return f"frame_{index:04d}.png"


def withdrawn_frame_file_name(index: int) -> str:
    return f"withdrawn_{index:04d}.png"


@dataclass
class Episode:
    """A complete episode on disk; frames are read from their PNG files on demand."""

    path: Path
    manifest: dict

    @property
    def name(self) -> str:
        return self.manifest["name"]

    @property
    def task(self) -> str:
        return self.manifest["task"]

    @property
    def kind(self) -> str:
        return self.manifest["kind"]

    @property
    def split(self) -> str:
        return self.manifest["split"]

    @property
    def cells(self) -> tuple[Cell, ...]:
        return tuple(Cell.from_sequence(c) for c in self.manifest["cells"])

    @property
    def actions(self) -> tuple[HumanMove, ...]:
        return tuple(parse_move(a) for a in self.manifest["actions"])

    @property
    def timestamps(self) -> tuple[float, ...]:
        return tuple(float(t) for t in self.manifest["timestamps"])

    @property
    def image_size(self) -> tuple[int, int]:
        height, width = self.manifest["image_size"]
        return int(height), int(width)

    def __len__(self) -> int:
        return len(self.manifest["frames"])

    @property
    def has_withdrawn_frames(self) -> bool:
        return bool(self.manifest["withdrawn_frames"])

    def frame(self, index: int, withdrawn: bool = False) -> np.ndarray:
        """Frame ``index`` as an RGB uint8 array of shape (H, W, 3); with ``withdrawn``, the frame
        taken after the human withdrew the hand (demonstrations only)."""
        if withdrawn and not self.has_withdrawn_frames:
            raise EpisodeFormatError(f"{self.path}: this episode has no frames with the hand withdrawn")
        import cv2  # here, not at import: the CLI (lfp bridge on a robot's workstation) imports this module

        path = self.path / self.manifest["withdrawn_frames" if withdrawn else "frames"][index]
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise EpisodeFormatError(f"{path}: frame file is missing or not a readable image")
        if bgr.shape[:2] != self.image_size:
            raise EpisodeFormatError(
                f"{path}: frame is {bgr.shape[0]}x{bgr.shape[1]}, manifest says "
                f"{self.image_size[0]}x{self.image_size[1]}"
            )
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)

    def frames(self, withdrawn: bool = False) -> np.ndarray:
        """All frames (or all frames with the hand withdrawn) as one (T, H, W, 3) RGB uint8 array."""
        return np.stack([self.frame(i, withdrawn) for i in range(len(self))])

    @property
    def has_background(self) -> bool:
        return bool(self.manifest.get("background"))

    def background(self) -> np.ndarray:
        """The empty scene of the room the episode was recorded in, as its frames show it (the
        robot's calibration background; ``lfp_baxter.lfp.observation.room_light`` maps the frames into the training room's
        light with it)."""
        if not self.has_background:
            raise EpisodeFormatError(f"{self.path}: this episode has no background of its room; record it "
                                     f"again with lfp collect")
        import cv2  # here, not at import: as in frame()

        path = self.path / self.manifest["background"]
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if bgr is None or bgr.shape[:2] != self.image_size:
            raise EpisodeFormatError(f"{path}: missing, unreadable or not of the frames' size")
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


class EpisodeStore:
    """The episodes under one root folder."""

    def __init__(self, root: Path | str) -> None:
        self.root = Path(root)

    def path(self, name: str) -> Path:
        return self.root / check_episode_name(name)

    def complete(self, name: str) -> bool:
        try:
            self._read_manifest(self.path(name))
        except EpisodeFormatError:
            return False
        return True

    def names(self) -> list[str]:
        """Names of the complete episodes, sorted."""
        if not self.root.is_dir():
            return []
        return sorted(
            p.name for p in self.root.iterdir()
            if p.is_dir() and not p.name.startswith(".") and self.complete(p.name)
        )

    def load(self, name: str) -> Episode:
        path = self.path(name)
        return Episode(path=path, manifest=self._read_manifest(path))

    def write(
        self,
        spec: EpisodeSpec,
        frames: Sequence[np.ndarray],
        timestamps: Sequence[float],
        camera: dict,
        source: dict,
        withdrawn_frames: Sequence[np.ndarray] = (),
        background: np.ndarray | None = None,
        room: dict | None = None,
    ) -> Path:
        """Write one episode atomically, replacing any episode of that name; return its folder.

        ``withdrawn_frames``: one per frame, taken after the human withdrew the hand; required
        exactly for the specs that ask for them (demonstrations). ``background``: the empty scene
        of the room, as the frames show it (the driver's ``background()``). ``room``: the random room
        it was recorded in (``lfp collect --randomise-rooms``; plain data), None for the driver's own world."""
        final = self.path(spec.name)
        _check_episode_data(spec, frames, timestamps)
        if spec.withdrawn_frames and len(withdrawn_frames) != len(frames):
            raise ValueError(f"episode {spec.name}: {len(withdrawn_frames)} frames with the hand withdrawn "
                             f"for {len(frames)} frames; a demonstration needs one per frame")
        if not spec.withdrawn_frames and len(withdrawn_frames):
            raise ValueError(f"episode {spec.name}: a {spec.kind} episode has no frames with the hand withdrawn")
        if len(withdrawn_frames):
            _check_frames(spec, withdrawn_frames, frames[0].shape, "frame with the hand withdrawn")
        if background is not None:
            _check_frames(spec, [background], frames[0].shape, "background")
        manifest = {
            "format_version": FORMAT_VERSION,
            "name": spec.name,
            "task": spec.task,
            "kind": spec.kind,
            "split": spec.split,
            "action": spec.action,
            "cells": [c.as_list() for c in spec.cells],
            "actions": [a.value for a in spec.actions],
            "frames": [frame_file_name(i) for i in range(len(frames))],
            "withdrawn_frames": [withdrawn_frame_file_name(i) for i in range(len(withdrawn_frames))],
            "timestamps": [float(t) for t in timestamps],
            "background": BACKGROUND if background is not None else None,
            "image_size": list(frames[0].shape[:2]),
            "camera": camera,
            "source": source,
            "room": room,
            "created_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        }
        # Serialise first so a camera/source dict that JSON cannot hold fails before any I/O.
        manifest_text = json.dumps(manifest, indent=2, allow_nan=False)
        import cv2  # here, not at import: as in frame()

        with atomic_folder(final) as partial:
            for file_name, frame in [*zip(manifest["frames"], frames),
                                     *zip(manifest["withdrawn_frames"], withdrawn_frames),
                                     *([(BACKGROUND, background)] if background is not None else [])]:
                bgr = cv2.cvtColor(frame, cv2.COLOR_RGB2BGR)
                if not cv2.imwrite(str(partial / file_name), bgr):
                    raise OSError(f"{partial / file_name}: cv2.imwrite failed")
                fsync_file(partial / file_name)  # every frame is on disk before the manifest says so
            with open(partial / MANIFEST, "w", encoding="utf-8") as f:
                f.write(manifest_text)
                f.flush()
                os.fsync(f.fileno())
        return final

    def discard_partials(self) -> int:
        """Remove ``.partial-*`` folders left by killed writers; return how many."""
        partials = partial_folders(self.root)
        for p in partials:
            shutil.rmtree(p)
        return len(partials)

    @staticmethod
    def _read_manifest(path: Path) -> dict:
        """The manifest of the complete episode at ``path``, else an EpisodeFormatError."""
        manifest_path = path / MANIFEST
        if not path.is_dir():
            raise EpisodeFormatError(f"{path}: no such episode folder")
        if not manifest_path.is_file():
            raise EpisodeFormatError(f"{manifest_path}: missing (episode incomplete)")
        manifest = read_json_object(manifest_path, EpisodeFormatError, f"{manifest_path}: manifest")
        if manifest.get("format_version") != FORMAT_VERSION:
            raise EpisodeFormatError(
                f"{manifest_path}: format_version {manifest.get('format_version')!r}, "
                f"this code reads {FORMAT_VERSION}"
            )
        missing = [k for k in _REQUIRED_KEYS if k not in manifest]
        if missing:
            raise EpisodeFormatError(f"{manifest_path}: missing keys {', '.join(missing)}")
        if manifest["name"] != path.name:
            raise EpisodeFormatError(f"{manifest_path}: names episode {manifest['name']!r}")
        counts = {k: len(manifest[k]) for k in ("frames", "cells", "timestamps")}
        if len(set(counts.values())) != 1 or counts["cells"] != len(manifest["actions"]) + 1:
            raise EpisodeFormatError(
                f"{manifest_path}: inconsistent lengths {counts}, "
                f"actions {len(manifest['actions'])}"
            )
        if manifest["withdrawn_frames"] and len(manifest["withdrawn_frames"]) != counts["frames"]:
            raise EpisodeFormatError(
                f"{manifest_path}: {len(manifest['withdrawn_frames'])} frames with the hand withdrawn "
                f"for {counts['frames']} frames")
        for file_name in manifest["frames"] + manifest["withdrawn_frames"] + \
                ([manifest["background"]] if manifest.get("background") else []):
            if not (path / file_name).is_file():
                raise EpisodeFormatError(f"{path / file_name}: frame file missing")
        return manifest


def load_episodes(root: Path | str, names: Sequence[str] | None = None) -> list[Episode]:
    """Load the named episodes under ``root`` (default: every complete one, sorted by name)."""
    store = EpisodeStore(root)
    return [store.load(name) for name in (store.names() if names is None else names)]


def _check_episode_data(
    spec: EpisodeSpec, frames: Sequence[np.ndarray], timestamps: Sequence[float]
) -> None:
    if not len(frames) == len(spec.cells) == len(timestamps):
        raise ValueError(
            f"episode {spec.name}: {len(frames)} frames, {len(spec.cells)} cells and "
            f"{len(timestamps)} timestamps; they must be equal"
        )
    _check_frames(spec, frames, None, "frame")
    values = [float(t) for t in timestamps]
    for i, t in enumerate(values):
        if not math.isfinite(t):
            raise ValueError(f"episode {spec.name}: timestamp {i} is {t}, not finite")
        if i and t < values[i - 1]:
            raise ValueError(
                f"episode {spec.name}: timestamp {i} ({t}) is before timestamp {i - 1}"
            )


def _check_frames(spec: EpisodeSpec, frames: Sequence[np.ndarray], shape, what: str) -> None:
    for i, frame in enumerate(frames):
        if not isinstance(frame, np.ndarray):
            raise ValueError(
                f"episode {spec.name}: {what} {i} is a {type(frame).__name__}, need a numpy array"
            )
        if frame.dtype != np.uint8 or frame.ndim != 3 or frame.shape[2] != 3:
            raise ValueError(
                f"episode {spec.name}: {what} {i} is a {frame.dtype} array of shape {frame.shape}, "
                "need uint8 HxWx3"
            )
        if shape is None:
            shape = frame.shape
        elif frame.shape != shape:
            raise ValueError(
                f"episode {spec.name}: {what} {i} has shape {frame.shape}, frame 0 {shape}"
            )
