"""Changes of the simulated room *during* a run: what each one has done by a given frame.

A change over time (``light-ramp``, ``light-step``, ``flicker``, ``camera-knock``, ``shadow``,
``object-drop``; the syntax is in ``perturbations``) is a function of the robot's frames or of
simulated time, and of nothing else: the same in every process of a run, nothing random.

The clock: a *frame* is one call of the sim hardware's ``camera_frame()`` after the driver
connected and calibrated (the calibration's own captures of the empty scene are renders of their
own and do not count; nor do the test oracle's ``render()``); the first frame is frame 0, and
each call counts, a frame served again unchanged too. A moment written ``Ns`` is N seconds of
simulated time since that first frame. The world changes only at frames: a frame shows the room
as it is at that frame's count and simulated time.

This module is pure (no MuJoCo): :func:`room_at` folds the changes into a :class:`RoomState`;
``changing_world`` makes the compiled scene show it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["CameraKnock", "Change", "Flicker", "LightRamp", "LightStep", "Moment", "ObjectDrop", "RoomState",
           "Shadow", "room_at"]


@dataclass(frozen=True)
class Moment:
    """A count of frames, or (``seconds``) of simulated seconds since the first frame."""

    value: float
    seconds: bool = False

    def of(self, frame: int, seconds: float) -> float:
        """Where the clock this moment is counted on stands."""
        return seconds if self.seconds else float(frame)

    def __str__(self) -> str:
        return f"{self.value:g} s of simulated time" if self.seconds else f"{self.value:g} frames"

    def point(self) -> str:
        """The moment as a point in time: ``frame 40``, ``30 s of simulated time``."""
        return f"{self.value:g} s of simulated time" if self.seconds else f"frame {self.value:g}"


@dataclass(frozen=True)
class RoomState:
    """What the changes have done by one frame: the drawn part (``drawn``) decides the image."""

    frame: int = -1  # the frame's count (-1: before the first frame)
    seconds: float = 0.0  # simulated seconds since the first frame
    light_factor: float = 1.0  # every light times this
    knocks: tuple[tuple, ...] = ()  # the camera knocks so far: (pixels, degrees, axis, image direction) each
    shadows: tuple[tuple[float, float], ...] = ()  # shadows on the table now: (depth D, progress 0..1) each
    dropped: bool = False  # the object is on the table

    @property
    def drawn(self) -> tuple:
        """Everything that changes the image (equal: the same image), the clock left out."""
        return (self.light_factor, self.knocks, self.shadows, self.dropped)


class Change:
    """One part of a perturbation that changes the room during the run; ``name``: its text."""

    name: str

    def fold(self, state: RoomState, frame: int, seconds: float) -> RoomState:
        raise NotImplementedError


def _replace(state: RoomState, **fields) -> RoomState:
    return RoomState(**{**state.__dict__, **fields})


@dataclass(frozen=True)
class LightRamp(Change):
    """Every light scaled from 1 to ``factor`` linearly over the first ``over``, then held."""

    name: str
    factor: float
    over: Moment

    def fold(self, state, frame, seconds):
        done = min(self.over.of(frame, seconds) / self.over.value, 1.0)
        return _replace(state, light_factor=state.light_factor * (1.0 + (self.factor - 1.0) * done))


@dataclass(frozen=True)
class LightStep(Change):
    """Every light times ``factor`` from ``start`` on (a lamp switched on or off)."""

    name: str
    factor: float
    start: Moment

    def fold(self, state, frame, seconds):
        if self.start.of(frame, seconds) < self.start.value:
            return state
        return _replace(state, light_factor=state.light_factor * self.factor)


@dataclass(frozen=True)
class Flicker(Change):
    """Every light times 1 + ``amplitude`` sin(2 pi t / ``period``)."""

    name: str
    amplitude: float
    period: Moment

    def fold(self, state, frame, seconds):
        phase = 2.0 * math.pi * self.period.of(frame, seconds) / self.period.value
        return _replace(state, light_factor=state.light_factor * (1.0 + self.amplitude * math.sin(phase)))


@dataclass(frozen=True)
class CameraKnock(Change):
    """At ``start`` the camera's mount is knocked: moved parallel to its image plane so the
    grid's centre moves ``pixels`` along ``image_direction`` (u right, v down; a unit vector),
    and turned ``degrees`` about ``axis`` (base frame) about its own position; and stays so."""

    name: str
    pixels: float
    degrees: float
    start: Moment
    axis: tuple[float, float, float]
    image_direction: tuple[float, float]

    def fold(self, state, frame, seconds):
        if self.start.of(frame, seconds) < self.start.value:
            return state
        return _replace(state, knocks=(*state.knocks, (self.pixels, self.degrees, self.axis, self.image_direction)))


@dataclass(frozen=True)
class Shadow(Change):
    """From ``start`` over ``over`` a shadow of depth ``depth`` passes across the table, then is gone."""

    name: str
    depth: float
    start: Moment
    over: Moment

    def fold(self, state, frame, seconds):
        progress = (self.start.of(frame, seconds) - self.start.value) / self.over.value
        if not 0.0 <= progress < 1.0:
            return state
        return _replace(state, shadows=(*state.shadows, (self.depth, progress)))


@dataclass(frozen=True)
class ObjectDrop(Change):
    """At ``start`` an object is put down beside the grid, and stays."""

    name: str
    start: Moment

    def fold(self, state, frame, seconds):
        if self.start.of(frame, seconds) < self.start.value:
            return state
        return _replace(state, dropped=True)


def room_at(changes, frame: int, seconds: float) -> RoomState:
    """The room at frame ``frame``, ``seconds`` of simulated time after the first frame."""
    state = RoomState(frame=frame, seconds=seconds)
    for change in changes:
        state = change.fold(state, frame, seconds)
    return state
