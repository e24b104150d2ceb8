"""Demonstrations watched by the camera while the room's light changes: each frame is kept as the
room the episode keeps shows it (``lfp_baxter.lfp.datasets.camera_demonstrations``)."""

import numpy as np
import pytest

from lfp_baxter.core.grid import GRID, Cell
from lfp_baxter.core.types import JointState, Observation, TableSighting
from lfp_baxter.lfp.datasets.camera_demonstrations import CameraDemonstrations, WatchSettings, into_room
from lfp_baxter.lfp.tasks.catalogue import get_episode

DEMO = "movetopos-demo-val-01-x12y4"  # (12, 4) right, right, up x 4 to (14, 8)
SHAPE = (24, 32, 3)
STILL = JointState((), np.zeros(0), np.zeros(0), 0.0)


def _room(level: int) -> np.ndarray:
    table = np.full(SHAPE, level, np.uint8)
    table[:, ::8] = min(2 * level, 255)  # grid lines
    return table


def _seen(room: np.ndarray, cell: Cell, hand: bool) -> np.ndarray:
    """The room with the puck (a dark square at the cell's column) and maybe a hand."""
    image = room.copy()
    image[2:5, cell.x:cell.x + 3] = (room[2:5, cell.x:cell.x + 3] * 0.1).astype(np.uint8)
    if hand:
        image[10:20] = 200
    return image


class _ScriptedTable:
    """A ``TableWatcher`` whose person puts the puck on each of ``cells`` in turn, holds it, draws
    the hand back; its room brightens to ``lamp`` (an empty scene) once ``lamp_after`` frames are done."""

    grid = GRID

    def __init__(self, cells, lamp: np.ndarray | None = None, lamp_after: int = 0) -> None:
        self.room = _room(100)
        self.looks = []
        for i, cell in enumerate(cells):
            self.looks += [(cell, True, i)] * 2 + [(cell, False, i)] * 2
        self.lamp, self.lamp_after, self.stamp = lamp, lamp_after, 0.0

    def clear_view(self) -> None:
        pass

    def watch_table(self) -> TableSighting:
        cell, hand, frame = self.looks.pop(0)
        if self.lamp is not None and frame >= self.lamp_after:
            self.room = self.lamp
        self.stamp += 0.1
        image = _seen(self.room, cell, hand)
        return TableSighting(Observation(image, self.stamp, STILL), changed_px=5000 if hand else 9, moved_px=0,
                             hand_in_view=hand, puck_cell=None if hand else cell, puck_xy=None, puck_detail="")

    def background(self) -> np.ndarray:
        return self.room

    def describe(self) -> dict:
        return {}


def _record(watcher):
    camera = CameraDemonstrations(WatchSettings(look_period_s=0.0, timeout_s=5.0), say=lambda _: None)
    return camera.record(watcher, get_episode(DEMO))


def test_in_an_unchanged_room_the_frames_are_kept_as_seen():
    spec = get_episode(DEMO)
    watcher = _ScriptedTable(spec.cells)
    frames, _, withdrawn = _record(watcher)
    for frame, cell in zip(withdrawn, spec.cells):
        assert np.array_equal(frame, _seen(watcher.room, cell, hand=False))
    assert np.array_equal(frames[0], _seen(watcher.room, spec.cells[0], hand=True))


def test_frames_seen_before_a_lamp_came_on_are_kept_in_the_room_as_it_is_then():
    spec = get_episode(DEMO)
    lamp = _room(125)  # +25%
    frames, _, withdrawn = _record(_ScriptedTable(spec.cells, lamp, lamp_after=3))
    for i, (frame, cell) in enumerate(zip(withdrawn, spec.cells)):
        expected = _seen(lamp, cell, hand=False).astype(int)
        assert np.abs(frame.astype(int) - expected).max() <= 1, f"frame {i}"  # rounding
    # the table and puck of a frame with the hand in view, too (this fake hand is not lit by the room)
    assert np.abs(frames[0][:10].astype(int) - _seen(lamp, spec.cells[0], hand=True)[:10]).max() <= 1


def test_into_room_maps_by_the_light_then_and_now():
    then, now = _room(100), _room(70)
    frame = _seen(then, Cell(3, 0), hand=False)
    assert into_room(frame, then, then) is frame
    assert into_room(frame, then, then.copy()) is frame
    mapped = into_room(frame, then, now)
    assert np.abs(mapped.astype(int) - _seen(now, Cell(3, 0), hand=False)).max() <= 1
    with pytest.raises(ValueError, match="backgrounds"):
        into_room(frame, then, now[:10])
