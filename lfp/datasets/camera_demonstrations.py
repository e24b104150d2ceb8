"""Human demonstrations recorded from the camera stream alone: a person at the table, watched.

The simulation's demonstrator (``Demonstrator``) is told each move and says when it is done. A
person at a real table is not: they move when they are ready, and the recorder sees it only in
the camera's frames (``lfp_baxter.core.robot.TableWatcher.watch_table``: the robot's image, how much of it
differs from the empty scene of the robot's calibration and from the frame before, and where the
puck is seen). It is never told when a move happens. For each frame of an episode:

1. **The hand in view, still.** The person puts the puck on a cell and holds it there a moment:
   the frame is kept when the scene has been still (nothing moved between ``still_looks``
   consecutive looks) with a hand in view (more changed from the empty scene than a puck alone).
   While the hand stays in view, a later still frame replaces it: the frame kept is the hand's
   last still moment before it is drawn back.
2. **The hand withdrawn, still.** The hand leaves the view and the scene is still again: that
   frame is the frame with the hand withdrawn (docs/data_format.md), and the puck is located in it
   (``lfp_baxter.calibration.perception.puck_locator``, through the watcher): its cell is the frame's cell.
3. **The move labelled and checked.** From the cell before to this one, on the grid of
   ``lfp_baxter.core.grid`` (``move_between``: up, down, left, right, or for a task whose human moves
   otherwise its ``+``-joined primitives). A move the task's human cannot make (a jump of more
   than one cell on the paper's tasks), or one the task's rule does not make from that cell, is
   rejected, the operator told why and asked to put the puck back; nothing of it is kept.

The operator is told on the terminal what to do next and what was seen, throughout ("episode 3/20
movetopos-demo-train-02-x6y3, frame 1/9: put the puck on (6, 3) ...", "saw the puck move (6, 3) ->
(7, 3): right", "move rejected: ..."). The episode is written whole by ``lfp_baxter.lfp.datasets.collect`` once its last
frame is seen (atomically: an interrupted recording leaves nothing of that episode, and the next
run records it again from its start; episodes already written are kept).

**The room's light as it was then.** A light that changes while the person demonstrates (a lamp
switched on, the daylight fading) changes every frame's pixels, and the episode keeps one
background of its room (the one its frames are mapped by for training, taken once the episode is
done). The robot keeps its background current (``background()``: the room as it is now), so each
kept frame is mapped from the room as it was when it was seen into the room as it is at the end,
per pixel and channel (``into_room``: frame x background now / background then, what the camera
sees being light times reflectance); a frame seen in the same room is kept as it is.

The frames are the robot's images (``observe()``: its own arm removed, lens distortion undone) with
the arm swung clear of the view (``clear_view``), which is what the simulation's demonstrator
stores too; in the simulation they are the same pixels (``tests/integration/test_camera_demonstrations.py``).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from lfp_baxter.core.grid import Cell, move_between, primitives_of
from lfp_baxter.core.robot import TableWatcher
from lfp_baxter.core.types import TableSighting
from lfp_baxter.lfp.datasets.collect import CollectError
from lfp_baxter.lfp.tasks.catalogue import EpisodeSpec, get_task

__all__ = ["CameraDemonstrations", "WatchSettings", "into_room", "rejection"]

@dataclass(frozen=True)
class WatchSettings:
    """How the recorder watches. ``timeout_s``: give up (``CollectError``) when no frame of the
    episode has been kept for this long (None: wait as long as it takes)."""

    look_period_s: float = 0.05  # the least time between two looks
    still_looks: int = 2  # consecutive looks that must show the same scene for it to be still
    still_px: int = 40  # pixels that may change between two looks of a still scene (flicker)
    remind_s: float = 20.0  # say what is awaited again after this long without progress
    timeout_s: float | None = None

    def __post_init__(self) -> None:
        if self.still_looks < 2 or int(self.still_looks) != self.still_looks:
            raise ValueError(f"still_looks must be a whole number >= 2, got {self.still_looks!r}")
        if self.look_period_s < 0 or self.still_px < 0 or self.remind_s <= 0:
            raise ValueError("look_period_s and still_px must be >= 0, remind_s > 0")
        if self.timeout_s is not None and not self.timeout_s > 0:
            raise ValueError(f"timeout_s must be positive or None, got {self.timeout_s!r}")


def rejection(task, before: Cell, after: Cell, expected: Cell) -> str | None:
    """Why the move ``before`` -> ``after`` does not belong in a demonstration of ``task`` whose
    next cell is ``expected`` (None: it does)."""
    seen = move_between(before, after)
    if seen not in task.human_moves:
        cells = len(primitives_of(seen))
        what = (f"a jump of {cells} cells from {before} to {after} ({seen.value})" if cells > 1 else
                f"{seen.value} from {before} to {after}")
        allowed = ", ".join(sorted(m.value for m in task.human_moves))
        return f"{what} is not a move of task {task.name}'s human ({allowed}): move the puck one step at a time"
    rule = task.expert_move(before)
    if rule is not None and seen != rule:
        return (f"task {task.name}'s rule moves the puck {rule.value} from {before}, not {seen.value} "
                f"({before} -> {after})")
    if after != expected:
        return f"this demonstration goes from {before} to {expected}, not to {after}"
    return None


class CameraDemonstrations:
    """Records demonstrations of a person at the table through a ``TableWatcher``'s looks.
    ``say``: how the operator is told (default: a line on stderr, above any progress bar)."""

    def __init__(self, settings: WatchSettings | None = None, say: Callable[[str], None] | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.settings = settings or WatchSettings()
        self.say = say or _say
        self.clock = clock

    def record(self, watcher: TableWatcher, spec: EpisodeSpec, number: int = 1, total: int = 1,
               recorder=None) -> tuple[list[np.ndarray], list[float], list[np.ndarray]]:
        """Watch one demonstration of ``spec`` (episode ``number`` of ``total``): its frames with
        the hand in view, their stamps, and the frames with the hand withdrawn."""
        if not isinstance(watcher, TableWatcher):
            raise TypeError(f"{type(watcher).__name__} cannot watch its table (no watch_table): "
                            "demonstrations from the camera need a robot with a calibrated camera")
        task = get_task(spec.task)
        length = len(spec.cells)
        frames: list[np.ndarray] = []
        stamps: list[float] = []
        withdrawn: list[np.ndarray] = []
        rooms: list[tuple[np.ndarray, np.ndarray]] = []  # each frame's room then (hand, withdrawn)
        back_to: Cell | None = None  # after a rejected move: the cell the puck must go back to
        head = f"episode {number}/{total} {spec.name}"

        def where() -> str:
            return f"{head}, frame {len(frames) + 1}/{length}"

        def instruction() -> str:
            if back_to is not None:
                return f"{where()}: put the puck back on {back_to}, hold it a moment, then draw your hand back"
            if not frames:
                return f"{where()}: put the puck on {spec.start}, hold it there a moment, then draw your hand back"
            before, after = spec.cells[len(frames) - 1], spec.cells[len(frames)]
            return (f"{where()}: move the puck {move_between(before, after).value} to {after}, "
                    f"hold it a moment, then draw your hand back")

        watcher.clear_view()
        if recorder is not None:
            recorder.begin_trajectory(f"demonstration {spec.name} from {spec.start}, watched by the camera")
        self.say(instruction())
        for (hand, hand_room), (away, away_room) in self._moves(watcher, instruction, spec.name):
            cell = away.puck_cell
            if cell is None:
                self.say(f"{where()}: the hand is out of view but the puck is not seen on the grid "
                         f"({away.puck_detail}); {instruction().split(': ', 1)[1]}")
                continue
            if back_to is not None:
                if cell != back_to:
                    self.say(f"{where()}: the puck is on {cell}, not back on {back_to}; put it back on {back_to}")
                    continue
                back_to = None
                self.say(f"{where()}: the puck is back on {cell}")
                self.say(instruction())
                continue
            if not frames:
                if cell != spec.start:
                    self.say(f"{where()}: saw the puck put on {cell}, this demonstration starts on {spec.start}; "
                             f"put it on {spec.start}")
                    continue
                self.say(f"{where()}: saw the puck put on {cell}")
            else:
                before = spec.cells[len(frames) - 1]
                if cell == before:
                    self.say(f"{where()}: saw no move, the puck is still on {cell}")
                    self.say(instruction())
                    continue
                reason = rejection(task, before, cell, spec.cells[len(frames)])
                if reason is not None:
                    back_to = before
                    self.say(f"{where()}: move rejected: {reason}; put the puck back on {before}")
                    continue
                self.say(f"{where()}: saw the puck move {before} -> {cell}: {move_between(before, cell).value}")
            frames.append(hand.observation.image)
            stamps.append(hand.observation.stamp)
            withdrawn.append(away.observation.image)
            rooms.append((hand_room, away_room))
            if recorder is not None:
                recorder.next_step()
                action = None if len(frames) == 1 else move_between(spec.cells[len(frames) - 2], cell)
                recorder.log_episode_step(spec.name, len(frames) - 1, action, cell)
            if len(frames) == length:
                self.say(f"{head}: done, {length} frames")
                now = watcher.background()  # the room the episode keeps
                return ([into_room(f, then, now) for f, (then, _) in zip(frames, rooms)], stamps,
                        [into_room(f, then, now) for f, (_, then) in zip(withdrawn, rooms)])
            self.say(instruction())
        raise AssertionError("unreachable: the watch ends only by a timeout")

    def _moves(self, watcher: TableWatcher, instruction: Callable[[], str],
               name: str) -> Iterator[tuple[tuple[TableSighting, np.ndarray], tuple[TableSighting, np.ndarray]]]:
        """Each time the hand has been withdrawn and the scene is still again: (the last still look
        with the hand in view before, that look), each with the background as it was then (the
        room's light), for as long as the caller takes them."""
        s = self.settings
        still = 0  # consecutive looks with nothing moved
        last_hand: tuple[TableSighting, np.ndarray] | None = None
        settled = True  # the hand-free still scene has been handled (or none was seen yet)
        progress = reminded = self.clock()
        while True:
            started = self.clock()
            sighting = watcher.watch_table()
            room = watcher.background()  # the room as this look saw it (the same array while it stays)
            still = still + 1 if 0 <= sighting.moved_px <= s.still_px else 0
            is_still = still >= s.still_looks - 1
            if sighting.hand_in_view:
                settled = False
                if is_still:
                    last_hand = (sighting, room)
            elif is_still and not settled:
                settled = True
                if last_hand is None:
                    self.say("the scene changed without a hand held still in it: hold the puck still a moment "
                             "before drawing your hand back")
                else:
                    pair, last_hand = (last_hand, (sighting, room)), None
                    yield pair
                    progress = reminded = self.clock()
            now = self.clock()
            if s.timeout_s is not None and now - progress > s.timeout_s:
                raise CollectError(f"{name}: nothing seen to record for {s.timeout_s:g} s (waiting for: "
                                   f"{instruction()})")
            if now - reminded > s.remind_s:
                reminded = now
                self.say(f"still waiting: {instruction()}")
            pause = s.look_period_s - (self.clock() - started)
            if pause > 0:
                time.sleep(pause)


def into_room(frame: np.ndarray, then: np.ndarray, now: np.ndarray) -> np.ndarray:
    """``frame``, seen when the empty scene was ``then``, as the room ``now`` shows it: per pixel
    and channel frame x now / then (H x W x 3 uint8 each); ``frame`` itself where the room is the same."""
    if then is now or np.array_equal(then, now):
        return frame
    if not (frame.shape == then.shape == now.shape):
        raise ValueError(f"a {frame.shape} frame with backgrounds {then.shape} then and {now.shape} now")
    gain = now.astype(np.float32) / np.maximum(then, 1).astype(np.float32)
    return np.clip(np.rint(frame * gain), 0, 255).astype(np.uint8)


def _say(message: str) -> None:
    tqdm.write(message, file=sys.stderr)
    sys.stderr.flush()
