"""Record the experiment's episodes through a driver: human demonstrations and robot primitives.

Works with any backend of the driver interface. Each episode is written whole (atomically) by the
episode store, so an interrupted collect leaves only complete episodes, and a rerun resumes by
skipping them; an episode that no longer fits its spec or the driver (another format, other
cells, another backend or image size) is recorded again, with a message saying why.

With :class:`Rooms` (``lfp collect --randomise-rooms``) every episode is recorded in a room of its
own: a driver opened for that episode's room, which calibrates its camera and takes its background
in that room as it connects; the room (plain data) is kept in the episode's manifest, and a kept
episode recorded in another room than the one asked for (or in a room when none is asked for, or
none when one is) is recorded again.

With :class:`lfp_baxter.lfp.datasets.camera_demonstrations.CameraDemonstrations` (``lfp collect --demonstrator camera``,
the default for a robot without the simulation's human) each demonstration is watched from the
camera stream alone, a person moving the puck on their own time; the rest is the same.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Iterable

from tqdm import tqdm

from lfp_baxter.core.robot import Robot
from lfp_baxter.lfp.datasets.episodes import EpisodeFormatError, EpisodeStore
from lfp_baxter.lfp.tasks.catalogue import DEMONSTRATION, EpisodeSpec, all_episodes

CAMERA_DEMONSTRATOR = "camera: lfp/datasets/camera_demonstrations.py"  # a source's demonstrator, watched from the camera


class CollectError(RuntimeError):
    """An episode could not be recorded as specified (the puck went somewhere else)."""


@dataclass
class CollectReport:
    recorded: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    stale: dict[str, str] = field(default_factory=dict)  # name -> why it was recorded again
    discarded_partials: int = 0
    seconds: float = 0.0
    room_connect_s: list[float] = field(default_factory=list)  # per room driver: how long it took to connect


@dataclass(frozen=True)
class Rooms:
    """Each episode in a room of its own. The composition root (``lfp_baxter.lfp.app.cli``) hands in both: the
    learning side never sees the simulation, only the rooms as plain data."""

    room_for: Callable[[str], dict]  # episode name -> its room (JSON-able plain data)
    open_driver: Callable[[dict], Robot]  # a configured, not yet connected driver in that room

    def room(self, name: str) -> dict:
        """The episode's room as its manifest will hold it (through JSON: lists, not tuples)."""
        return json.loads(json.dumps(self.room_for(name), allow_nan=False))


def record_episode(driver: Robot, spec: EpisodeSpec, recorder=None, camera=None, number: int = 1, total: int = 1):
    """Run one episode on ``driver``: (frames, timestamps, frames with the hand withdrawn).
    Demonstrations use the human; they also capture a frame with the hand withdrawn after each
    frame, where the spec asks for it (primitives: an empty list). With ``camera`` (a
    :class:`lfp_baxter.lfp.datasets.camera_demonstrations.CameraDemonstrations`) a demonstration is watched from the
    camera instead, a person moving on their own time (episode ``number`` of ``total``).

    ``recorder`` (a :class:`lfp_baxter.lfp.evaluation.loop_recording.LoopRecorder` attached to ``driver``) logs each frame's
    step: the driver logs the frame and the arm, this the action and the cell."""
    if spec.kind == DEMONSTRATION and camera is not None:
        return camera.record(driver, spec, number, total, recorder)
    if recorder is not None:
        recorder.begin_trajectory(f"{spec.kind} {spec.name} from {spec.start}")
    withdrawn = None
    if spec.kind == DEMONSTRATION:
        human = driver.human_demonstrator()
        human.start(spec.start)
        observe, move, finish = human.observe, human.move, human.finish
        withdrawn = human.observe_withdrawn if spec.withdrawn_frames else None
    else:
        driver.reset_puck(spec.start)
        observe, move, finish = driver.observe, driver.perform, None
    withdrawn_frames = []

    def capture():
        observation = observe()
        if withdrawn is not None:
            withdrawn_frames.append(withdrawn().image)
        return observation

    try:
        if recorder is not None:
            recorder.next_step()
        observation = capture()
        frames, stamps = [observation.image], [observation.stamp]
        if recorder is not None:
            recorder.log_episode_step(spec.name, 0, None, spec.start)
        for action, expected in zip(spec.actions, spec.cells[1:]):
            if recorder is not None:
                recorder.next_step()
            outcome = move(action)
            if outcome.cell != expected:
                raise CollectError(
                    f"{spec.name}: {action.value} from {outcome.start} ended in {outcome.cell}, "
                    f"expected {expected}")
            observation = capture()
            frames.append(observation.image)
            stamps.append(observation.stamp)
            if recorder is not None:
                recorder.log_episode_step(spec.name, len(frames) - 1, action, outcome.cell)
    finally:
        if finish is not None:
            finish()
    return frames, stamps, withdrawn_frames


#: What a kept episode's ``source`` must share with the driver's description to be reused.
SOURCE_KEYS = ("backend", "motion", "robot_in_images")


def stale_reason(store: EpisodeStore, spec: EpisodeSpec, description: dict, room: dict | None = None) -> str | None:
    """Why the episode of ``spec`` in ``store`` cannot be kept (None: it can).

    It must be complete in this format, hold the spec's cells, actions and frames (with the
    hand withdrawn where the spec asks for them), come from a source like ``description``
    (the same backend, motion and robot removal, images of the same size), and have been
    recorded in ``room`` (None: the driver's own world, no random room)."""
    try:
        episode = store.load(spec.name)
    except EpisodeFormatError as error:
        return str(error)
    manifest = episode.manifest
    if tuple(episode.cells) != spec.cells or tuple(episode.actions) != spec.actions:
        return "its cells or actions differ from the episode's spec"
    if (manifest["kind"], manifest["task"], manifest["split"], manifest["action"]) != \
            (spec.kind, spec.task, spec.split, spec.action):
        return "its kind, task, split or action differs from the episode's spec"
    if not episode.has_background:
        return "it has no background of the room it was recorded in"
    if episode.has_withdrawn_frames != spec.withdrawn_frames:
        return "it lacks the frames with the hand withdrawn" if spec.withdrawn_frames else \
            "it has frames with the hand withdrawn that the spec does not ask for"
    source = manifest.get("source", {})
    for key in SOURCE_KEYS:
        if source.get(key) != description.get(key):
            return f"it was recorded with {key} {source.get(key)!r}, the driver has {description.get(key)!r}"
    camera = description.get("camera", {})
    size = [camera.get("height"), camera.get("width")]
    if None not in size and list(episode.image_size) != size:
        return f"its images are {episode.image_size[0]}x{episode.image_size[1]}, the camera's {size[0]}x{size[1]}"
    recorded = manifest.get("room")
    if recorded != room:
        if room is None:
            return "it was recorded in a random room, none is asked for"
        if recorded is None:
            return f"it was recorded without a random room, one is asked for (room seed {room.get('seed')})"
        return (f"it was recorded in another room (room seed {recorded.get('seed')}), "
                f"this one is asked for (room seed {room.get('seed')})")
    return None


@contextmanager
def _episode_driver(driver: Robot, rooms: Rooms | None, room: dict | None, recorder, report: CollectReport):
    """The driver to record one episode with: ``driver``, or a fresh one connected in ``room``."""
    if rooms is None:
        yield driver
        return
    started = time.perf_counter()
    with rooms.open_driver(room) as room_driver:
        report.room_connect_s.append(time.perf_counter() - started)
        if recorder is not None:
            recorder.attach(room_driver)
        try:
            yield room_driver
        finally:
            if recorder is not None:
                room_driver.attach_recorder(None)


def collect(driver: Robot, store: EpisodeStore, episodes: Iterable[EpisodeSpec] | None = None,
            progress: bool = True, recorder=None, rooms: Rooms | None = None, camera=None) -> CollectReport:
    """Record every episode in ``episodes`` (default: all of the protocol's) not yet in ``store``
    (and, with ``recorder``, into a Rerun recording as they are recorded). With ``rooms`` each
    is recorded through a driver of its own room (``driver`` then only describes the source).
    With ``camera`` (a :class:`lfp_baxter.lfp.datasets.camera_demonstrations.CameraDemonstrations`) the
    demonstrations are watched from the camera stream, a person at the table moving the puck."""
    if camera is not None and rooms is not None:
        raise ValueError("demonstrations watched by the camera are recorded at a real table, not in random sim rooms")
    started = time.perf_counter()
    report = CollectReport(discarded_partials=store.discard_partials())
    specs = list(all_episodes() if episodes is None else episodes)
    description = driver.describe()
    todo = []
    asked = {spec.name: rooms.room(spec.name) if rooms is not None else None for spec in specs}
    for spec in specs:
        if not store.path(spec.name).exists():
            todo.append(spec)
            continue
        reason = stale_reason(store, spec, description, asked[spec.name])
        if reason is None:
            report.skipped.append(spec.name)
        else:
            report.stale[spec.name] = reason
            print(f"collect: recording {spec.name} again: {reason}", file=sys.stderr, flush=True)
            todo.append(spec)
    # Redrawn in place on a terminal; in a log, a line every 30 s.
    bar = tqdm(total=sum(len(s.cells) for s in todo), unit="frame", desc="collect", disable=not progress,
               mininterval=1.0 if sys.stderr.isatty() else 30.0)
    demonstrations = [spec.name for spec in todo if spec.kind == DEMONSTRATION]
    try:
        for spec in todo:
            bar.set_postfix_str(spec.name)
            room = asked[spec.name]
            with _episode_driver(driver, rooms, room, recorder, report) as episode_driver:
                number = demonstrations.index(spec.name) + 1 if spec.name in demonstrations else 1
                frames, stamps, withdrawn = record_episode(episode_driver, spec, recorder, camera, number,
                                                           len(demonstrations))
                source = description if rooms is None else episode_driver.describe()
                if camera is not None and spec.kind == DEMONSTRATION:
                    source = {**source, "demonstrator": CAMERA_DEMONSTRATOR}
                store.write(spec, frames, stamps, camera=source.get("camera", {}), source=source,
                            withdrawn_frames=withdrawn, background=episode_driver.background(), room=room)
            report.recorded.append(spec.name)
            bar.update(len(frames))
    finally:
        bar.close()
    report.seconds = time.perf_counter() - started
    return report
