"""A test double of the robot for the learning side's tests: the sim's picture of every cell.

``PictureRobot`` implements ``lfp_baxter.core.robot.Robot`` with numpy alone: the puck sits in a cell, an
observation is the picture the simulation's camera took of the puck in that cell (recorded once,
with the same calibration, grid view and arm removal as the real driver), an action moves the
puck one cell on the grid. Tests of Algorithm 1 and of scoring run through it in a fraction of
the sim's time; the sim itself is tested through the real driver elsewhere.
"""

from __future__ import annotations

import numpy as np

from lfp_baxter.core.errors import CommandRefusedError
from lfp_baxter.core.grid import GRID, Action, Cell
from lfp_baxter.core.types import ActionOutcome, JointState, Observation

STEP_S = 2.0  # the clock's advance per action (the sim's arm takes about this long)


class PictureRobot:
    grid = GRID

    def __init__(self, pictures: dict[Cell, np.ndarray], description: dict, background: np.ndarray) -> None:
        missing = [cell for cell in GRID.cells() if cell not in pictures]
        if missing:
            raise ValueError(f"no picture of {len(missing)} cells, e.g. {missing[0]}")
        self.pictures, self.description, self._background = pictures, description, background
        self._cell, self._clock = Cell(0, 0), 0.0
        self.performed: list[Action] = []

    @classmethod
    def of(cls, driver) -> PictureRobot:
        """The pictures a connected sim driver's camera takes of the puck in every cell."""
        pictures = {}
        for cell in GRID.cells():
            driver.reset_puck(cell)
            pictures[cell] = driver.observe().image
        return cls(pictures, driver.describe(), driver.background())

    @property
    def puck_cell(self) -> Cell:
        return self._cell

    def observe(self) -> Observation:
        return Observation(image=self.pictures[self._cell].copy(), stamp=self._clock,
                           joint_state=JointState((), np.zeros(0), np.zeros(0), self._clock))

    def perform(self, action: Action | str) -> ActionOutcome:
        try:
            action = Action.parse(action)
        except ValueError as error:
            raise CommandRefusedError(str(error)) from None
        start = self._cell
        target, moved = GRID.step(start, action)
        if not moved:
            return ActionOutcome.off_the_grid(action, start)
        self._cell, self._clock = target, self._clock + STEP_S
        self.performed.append(action)
        return ActionOutcome(action, start, target, moved=True, duration_s=STEP_S)

    def reset_puck(self, cell: Cell) -> None:
        try:
            GRID.require(cell)
        except (TypeError, ValueError) as error:
            raise CommandRefusedError(str(error)) from None
        self._cell = cell

    def background(self) -> np.ndarray:
        return self._background.copy()

    def describe(self) -> dict:
        return dict(self.description)

    def recover(self) -> None:
        pass
