"""The small interface the learning side acts through: a robot it observes and commands, a
human it watches demonstrate, and a robot that watches a person at its table with its camera.

``lfp/`` types against these and nothing else of a backend: any object with these methods will
do (``lfp_baxter.drivers.driver_interface.RobotDriver`` is the one every backend implements; a test double is another).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Protocol, runtime_checkable

import numpy as np

from lfp_baxter.core.grid import Action, Cell, Grid, HumanMove
from lfp_baxter.core.types import ActionOutcome, Observation, TableSighting

__all__ = ["Demonstrator", "Robot", "TableWatcher"]


@runtime_checkable
class Robot(Protocol):
    """What Algorithm 1 and data collection need of a robot."""

    grid: Grid

    @property
    def puck_cell(self) -> Cell:
        """The cell the camera last saw the puck in (after the last action), or where it was reset."""

    def observe(self) -> Observation:
        """The overhead image (robot arm removed), its capture time and the joint state."""

    def perform(self, action: Action | str) -> ActionOutcome:
        """Move the puck one cell; the outcome is the cell the camera sees it in afterwards."""

    def reset_puck(self, cell: Cell) -> None:
        """Put the puck at ``cell``."""

    def background(self) -> np.ndarray:
        """The empty scene as this robot's images show it (its room, measured at calibration)."""

    def describe(self) -> dict:
        """What produced the data: backend, mode and camera."""

    def recover(self) -> None:
        """Back from a fault to active, or raise the backend's error."""


class Demonstrator(ABC):
    """The human who demonstrates a task by moving the puck, one move per step, in view.

    The camera is the robot's; the images keep the human's arm (the paper does not remove it).
    """

    @abstractmethod
    def start(self, cell: Cell) -> None:
        """The human takes the puck at ``cell``."""

    @abstractmethod
    def move(self, action: HumanMove) -> ActionOutcome:
        """The human moves the puck: one cell, or (a task whose human moves otherwise) a
        diagonal step or two cells at once (a move off the grid is blocked)."""

    @abstractmethod
    def observe(self) -> Observation:
        """The overhead image with the human's arm in view."""

    @abstractmethod
    def observe_withdrawn(self) -> Observation:
        """The overhead image after the human has drawn the hand back out of view, the puck left
        where the hand put it; the hand then takes the puck again. These frames show the scene as
        the robot's arm-removed images do, which the expert predictors can train on beside the
        paper's frames (``lfp train --human-arm``)."""

    @abstractmethod
    def finish(self) -> None:
        """The human lets go and steps out of view."""


@runtime_checkable
class TableWatcher(Protocol):
    """A robot whose camera watches a person demonstrate at its table: what a recorder of
    demonstrations from the camera alone needs (``lfp_baxter.lfp.datasets.camera_demonstrations``). It is never told
    when the person moves; it only looks."""

    grid: Grid

    def clear_view(self) -> None:
        """Swing the arm clear of the camera's view (and of the person's hand), and wait there."""

    def watch_table(self) -> TableSighting:
        """Look once: the robot's image, how much differs from the empty scene and from the last
        look's frame, whether a hand is in view, and where the puck is seen."""

    def background(self) -> np.ndarray:
        """The empty scene as this robot's images show it."""

    def describe(self) -> dict:
        """What produced the data: backend, mode and camera."""
